//! View-aligned slicing benchmark: median GPU frame time, and the CPU time of the proxy
//! geometry on its own.
//!
//! ```text
//! cargo run --release --example view_aligned_bench            # 512x512, 256^3 sphere
//! cargo run --release --example view_aligned_bench -- --smoke # tiny, to keep it from rotting
//! cargo run --release --example view_aligned_bench -- --one    # rgba16float, 1 voxel only
//! ```
//!
//! Honours `WGPU_BACKEND` (vulkan, gl). GPU time comes from timestamp queries around the slice
//! pass (wall time where the adapter has none). The proxy geometry is timed twice: inside the
//! renderer's frames ([`FrameStats::geometry_cpu`](volslice::FrameStats), cutting the box and
//! writing the f32 triangle list), and alone for 1024 slices over many runs and orientations
//! (the target: under 200 microseconds in release).

use std::hint::black_box;
use std::time::{Duration, Instant};

use glam::DVec3;
use volslice::gpu::{GpuContext, TargetFormat};
use volslice::methods::proxy::{ProxyGeometry, SliceSetup};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Renderer, Scene};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The proxy geometry alone: 1024 slices through a unit cube, over `runs` orientations.
fn geometry_only(runs: usize) -> (Duration, Duration, usize) {
    let mut geo = ProxyGeometry::new();
    let mut tris = Vec::new();
    let mut cut = Vec::with_capacity(runs);
    let mut with_tris = Vec::with_capacity(runs);
    let mut slices = 0;
    for i in 0..runs {
        // Golden-angle spiral of view directions: generic and near-axis views alike.
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / runs as f64;
        let phi = i as f64 * 2.399_963_229_728_653;
        let r = (1.0 - z * z).sqrt();
        let f = DVec3::new(r * phi.cos(), r * phi.sin(), z);
        let range = f.x.abs() + f.y.abs() + f.z.abs(); // extent of the unit cube along f
        let setup = SliceSetup {
            box_min: DVec3::splat(-0.5),
            box_max: DVec3::splat(0.5),
            eye: -f * 3.0,
            forward: f,
            spacing: range / 1024.0,
            near: 1e-3,
            far: 10.0,
        };
        let t = Instant::now();
        geo.build(black_box(&setup)).ok();
        let t_cut = t.elapsed();
        geo.write_triangles((0.0, 1e-4), &mut tris);
        let t_all = t.elapsed();
        black_box(&tris);
        slices = slices.max(geo.slices().len());
        cut.push(t_cut);
        with_tris.push(t_all);
    }
    (median(cut), median(with_tris), slices)
}

fn main() -> anyhow::Result<()> {
    let smoke = std::env::args().any(|a| a == "--smoke");
    let one = std::env::args().any(|a| a == "--one");
    let (n, size, frames, runs) = if smoke {
        (32, 64, 3, 20)
    } else {
        (256, 512, 9, 2000)
    };

    let (cut, all, slices) = geometry_only(runs);
    println!(
        "proxy geometry, 1024 slices requested ({slices} at most), median of {runs} orientations: \
         cut {:.1} us, cut + f32 triangle list {:.1} us",
        us(cut),
        us(all)
    );

    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let p = Phantom::Sphere;
    let volume = p.volume(n)?;
    let scene = Scene::new(volume, p.transfer_function()).with_camera(Camera::orbit(30.0, 20.0));
    println!(
        "volume {n}^3 {}, image {size}x{size}, median of {frames} frames after a warm-up",
        p.name()
    );
    let formats: Vec<TargetFormat> = [TargetFormat::Rgba16Float, TargetFormat::Rgba32Float]
        .into_iter()
        .filter(|f| f.blendable(&ctx))
        .take(if one { 1 } else { 2 })
        .collect();
    for format in formats {
        for (label, h) in [("0.5 voxel", 0.5), ("1 voxel", 1.0)] {
            if one && h != 1.0 {
                continue;
            }
            let mut r = ViewAlignedRenderer::new(
                &ctx,
                ViewAlignedOptions {
                    format: format.into(),
                    ..Default::default()
                },
            )?;
            let spec = FrameSpec::new(size, size).with_sample_distance(h);
            let mut scene = scene.clone();
            r.render(&scene, &spec)?; // upload and pipeline creation
            let mut gpu = Vec::new();
            let mut geo = Vec::new();
            let mut stats = None;
            for i in 0..frames {
                // Rotate a little every frame so the geometry is really rebuilt.
                scene.camera.azimuth_deg = 30.0 + i as f64;
                let f = r.render(&scene, &spec)?;
                gpu.push(f.stats.timing.best());
                geo.push(f.stats.geometry_cpu.unwrap_or_default());
                stats = Some(f.stats);
            }
            let st = stats.unwrap_or_default();
            println!(
                "{} spacing {label}: {} slices, frame {:.1} ms ({}), geometry {:.1} us, \
                 GPU memory {:.1} MiB",
                format.name(),
                st.slices.unwrap_or(0),
                ms(median(gpu)),
                if st.timing.gpu.is_some() {
                    "GPU timestamps"
                } else {
                    "wall time"
                },
                us(median(geo)),
                st.gpu_memory_bytes as f64 / (1024.0 * 1024.0)
            );
        }
    }
    Ok(())
}
