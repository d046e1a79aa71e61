//! Cropping and clipping timed on every GPU method: the CT phantom `n^3` rendered whole,
//! cropped to its central `(n/4)^3` (`Scene::with_crop`: the region rendered as a volume of
//! its own, in place) and cut by a plane keeping a quarter of it (`--clip`: bricks the plane
//! cuts away skipped), each at the defaults.
//!
//! ```text
//! cargo run --release --example crop_bench -- [--n 256] [--size 256] [--frames 7]
//! ```
//! Prints, per method, the median GPU time (wall time where the adapter has no timestamps) of
//! `--frames` frames after a warm-up, the GPU memory each frame's renderer held, and the
//! speed-ups; and checks that the cropped image equals the region rendered alone.

mod common;
use common::num;

use volslice::scene::clip::ClipPlane;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Renderer, Scene, VoxelBox};

/// Median frame time (ms), GPU memory (bytes) and the last image.
fn time(
    r: &mut dyn Renderer,
    scene: &Scene,
    spec: &FrameSpec,
    frames: u32,
) -> anyhow::Result<(f64, u64, volslice::Image)> {
    r.render(scene, spec)?;
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..frames {
        let f = r.render(scene, spec)?;
        times.push(f.stats.timing.best().as_secs_f64() * 1e3);
        last = Some((f.stats.gpu_memory_bytes, f.image));
    }
    times.sort_by(f64::total_cmp);
    let (memory, image) = last.expect("at least one frame");
    Ok((times[times.len() / 2], memory, image))
}

/// A renderer of the named GPU method at its defaults.
fn renderer(ctx: &volslice::gpu::GpuContext, name: &str) -> anyhow::Result<Box<dyn Renderer>> {
    let method: volslice::Method = name.parse()?;
    Ok(volslice::methods::MethodConfig::default_for(method).renderer(Some(ctx))?)
}

fn main() -> anyhow::Result<()> {
    let n = num("--n", 256);
    let size = num("--size", 256);
    let frames = num("--frames", 7).max(1);
    let p = Phantom::Ct;
    let volume = p.volume(n)?;
    // The camera fitted to the whole volume, written out.
    let r = volume.bounding_radius();
    let camera = Camera {
        distance: Some(2.0 * r),
        near: Some(1e-3 * r),
        projection: volslice::Projection::Orthographic {
            height: Some(2.0 * r),
        },
        ..Camera::orbit(30.0, 20.0)
    };
    let whole = Scene::new(volume, p.transfer_function()).with_camera(camera);
    let (q, c) = (n / 4, 3 * n / 8);
    let region = VoxelBox {
        lo: [c; 3],
        hi: [c + q; 3],
    };
    // The crop and the region alone from one place: an orthographic eye stands at most just
    // outside a volume's bounding sphere, the region's for the region alone, so both stand
    // twice the region's radius away (the same orthographic view as the whole volume's).
    let near_camera = Camera {
        distance: Some(2.0 * r / 4.0),
        ..camera
    };
    let cropped = whole.clone().with_crop(region)?.with_camera(near_camera);
    // The region alone, seen from the same place (its centre is the whole volume's).
    let alone =
        Scene::new(whole.volume().cropped(region)?, p.transfer_function()).with_camera(near_camera);
    // Keeps x + y <= -extent/4: about a quarter of the box's cross-section.
    let clipped = whole.clone().with_clip_planes(vec![ClipPlane::new(
        glam::DVec3::new(1.0, 1.0, 0.0),
        -0.25 * f64::from(n) * std::f64::consts::SQRT_2,
    )?])?;
    let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
    println!("adapter: {}", ctx.describe());
    println!(
        "CT phantom {n}^3, crop {region} ({q}^3), {size}x{size}, median of {frames} frames after a warm-up"
    );
    let spec = FrameSpec::new(size, size);
    let mib = |b: u64| b as f64 / (1024.0 * 1024.0);
    for name in ["raycast", "axis", "view"] {
        let make = || renderer(&ctx, name);
        let (t_whole, m_whole, _) = time(make()?.as_mut(), &whole, &spec, frames)?;
        let (t_crop, m_crop, img_crop) = time(make()?.as_mut(), &cropped, &spec, frames)?;
        let (_, _, img_alone) = time(make()?.as_mut(), &alone, &spec, 1)?;
        let (t_clip, _, _) = time(make()?.as_mut(), &clipped, &spec, frames)?;
        let d = img_crop
            .pixels()
            .iter()
            .zip(img_alone.pixels())
            .flat_map(|(a, b)| (0..4).map(move |i| (a[i] - b[i]).abs()))
            .fold(0f32, f32::max);
        println!(
            "{name:<8} whole {t_whole:8.2} ms {:7.1} MiB | crop {t_crop:7.2} ms {:6.1} MiB: {:5.1}x faster, max |crop - region alone| {d:.1e} | clip to a quarter {t_clip:7.2} ms: {:4.1}x faster",
            mib(m_whole),
            mib(m_crop),
            t_whole / t_crop,
            t_whole / t_clip,
        );
    }
    Ok(())
}
