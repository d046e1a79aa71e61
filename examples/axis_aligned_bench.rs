//! Axis-aligned slicing benchmark: median GPU frame time and the memory held.
//!
//! ```text
//! cargo run --release --example axis_aligned_bench            # 512x512, 256^3 sphere
//! cargo run --release --example axis_aligned_bench -- --smoke # tiny, to keep it from rotting
//! cargo run --release --example axis_aligned_bench -- --n 128 --size 256 --frames 5 --u8
//! ```
//!
//! Honours `WGPU_BACKEND` (vulkan, gl). GPU time comes from timestamp queries around the slice
//! pass (wall time where the adapter has none); the slice list's CPU time is reported apart.
//! Stack builds happen before the first timed frame and are reported on their own.

use std::time::Duration;

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer, SliceSpacing};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Renderer, Scene};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn mib(b: u64) -> f64 {
    b as f64 / (1024.0 * 1024.0)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| args.iter().any(|a| a == name);
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<u32>().ok())
    };
    let (n, size, frames) = if flag("--smoke") {
        (32, 64, 3)
    } else {
        (
            value("--n").unwrap_or(256),
            value("--size").unwrap_or(512),
            value("--frames").unwrap_or(9),
        )
    };
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let p = Phantom::Sphere;
    // --u8: the phantom quantised to bytes (an R8Unorm stack, a quarter of the memory).
    let (volume, tf) = if flag("--u8") {
        (p.volume_u8(n)?, p.transfer_function_u8(n)?)
    } else {
        (p.volume(n)?, p.transfer_function())
    };
    let scene = Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 20.0));
    println!(
        "volume {n}^3 {}, image {size}x{size}, median of {frames} frames",
        p.name()
    );

    let formats: Vec<TargetFormat> = [TargetFormat::Rgba16Float, TargetFormat::Rgba32Float]
        .into_iter()
        .filter(|f| f.blendable(&ctx))
        .collect();
    for format in formats {
        for (label, spacing, h) in [
            (
                "sample distance 0.5 voxel",
                SliceSpacing::SampleDistance,
                None,
            ),
            ("one slice per layer", SliceSpacing::Layers, None),
        ] {
            let opts = AxisAlignedOptions {
                format: format.into(),
                slice_spacing: spacing,
                ..Default::default()
            };
            let mut r = AxisAlignedRenderer::new(&ctx, opts)?;
            let spec = FrameSpec {
                width: size,
                height: size,
                sample_distance: h,
            };
            // Warm-up: builds the stack and the pipelines.
            let first = r.render(&scene, &spec)?;
            let build = r.last_build_time().unwrap_or_default();
            let mut gpu = Vec::new();
            let mut geo = Vec::new();
            for _ in 0..frames {
                let f = r.render(&scene, &spec)?;
                gpu.push(f.stats.timing.best());
                geo.push(f.stats.geometry_cpu.unwrap_or_default());
            }
            println!(
                "{:12} {label:26}: {} slices, median GPU {:7.1} ms, slice list {:5.3} ms, stack \
                 build {:6.1} ms ({:?} stack); holds {:.1} MiB",
                format.name(),
                first.stats.slices.unwrap_or(0),
                median(gpu).as_secs_f64() * 1e3,
                median(geo).as_secs_f64() * 1e3,
                build.as_secs_f64() * 1e3,
                r.volume_format(),
                mib(r.gpu_memory_bytes()),
            );
        }
    }

    // Memory: one stack for a fixed view; all three once the view has faced every axis.
    let opts = AxisAlignedOptions {
        max_resident_stacks: 3,
        ..Default::default()
    };
    let mut r = AxisAlignedRenderer::new(&ctx, opts)?;
    let spec = FrameSpec::new(size, size).with_sample_distance(1.0);
    let mut scene = scene;
    r.render(&scene, &spec)?;
    let one = r.gpu_memory_bytes();
    let stack = r.stack_bytes(scene.volume());
    for cam in [Camera::orbit(80.0, 5.0), Camera::orbit(10.0, 80.0)] {
        scene.camera = cam;
        r.render(&scene, &spec)?;
    }
    let three = r.gpu_memory_bytes();
    println!(
        "memory: one stack {:.1} MiB; renderer with one stack {:.1} MiB, with three {:.1} MiB \
         (3D texture freed after builds; target and TF table included)",
        mib(stack),
        mib(one),
        mib(three)
    );
    Ok(())
}
