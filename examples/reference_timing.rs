//! Times the CPU reference renderer: wall time of `ReferenceRenderer::render` per phantom,
//! median of several frames, at the default sample distance (half a voxel).
//!
//! ```text
//! cargo run --release --example reference_timing -- [size] [n] [frames]
//! ```
//! Defaults: 256x256 pixels, 64^3 voxels, 5 frames. With `--smoke`, one tiny frame per phantom
//! (keeps the example from rotting).

use std::time::Duration;

use volslice::methods::reference::ReferenceRenderer;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Light, Renderer, Scene};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let smoke = args.iter().any(|a| a == "--smoke");
    let nums: Vec<u32> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let (size, n, frames) = if smoke {
        (16, 16, 1)
    } else {
        (
            nums.first().copied().unwrap_or(256),
            nums.get(1).copied().unwrap_or(64),
            nums.get(2).copied().unwrap_or(5).max(1),
        )
    };
    println!(
        "reference renderer, {size}x{size} px, {n}^3 voxels, h = 0.5 voxel, {} threads, median of {frames}",
        rayon::current_num_threads()
    );
    for phantom in Phantom::ALL {
        for shaded in [false, true] {
            let scene = Scene::new(phantom.volume(n)?, phantom.transfer_function())
                .with_camera(Camera::orbit(30.0, 20.0))
                .with_light(shaded.then(Light::default));
            let mut r = ReferenceRenderer::new();
            let spec = FrameSpec::new(size, size);
            let mut times: Vec<Duration> = (0..frames)
                .map(|_| r.render(&scene, &spec).map(|f| f.stats.timing.wall))
                .collect::<Result<_, _>>()?;
            times.sort();
            let median = times[times.len() / 2];
            println!(
                "  {:<15} {:<8} median {:>8.1} ms  (min {:.1}, max {:.1})",
                phantom.name(),
                if shaded { "shaded" } else { "unshaded" },
                median.as_secs_f64() * 1e3,
                times[0].as_secs_f64() * 1e3,
                times[times.len() - 1].as_secs_f64() * 1e3,
            );
        }
    }
    Ok(())
}
