//! What the ray caster's optimisations buy: median GPU frame time with early ray termination
//! and empty-space skipping off and on (each alone and both), on an opaque and a sparse scene.
//!
//! ```text
//! cargo run --release --example raycast_bench            # 512x512, 256^3, median of 5
//! cargo run --release --example raycast_bench -- --quick  # 64x64, 32^3: a smoke run
//! ```
//!
//! Options: `--size N` (image N x N), `--n N` (phantom N^3), `--reps N`, `--step H` (sample
//! distance in voxels), `--volume-format r32float|r16float|r8unorm`, `--quick`. GPU time comes from timestamp queries where the adapter has
//! them (wall time otherwise, flagged). Each configuration gets one warm-up frame, then the
//! median of the repetitions. Each image is also compared with the unoptimised one, so the
//! table shows what each optimisation costs in accuracy (skipping: nothing).

use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use volslice::gpu::{ContextOptions, GpuContext, TargetFormat, VolumeFormat};
use volslice::measure::sweep::bone_only;
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer, DEFAULT_EARLY_TERMINATION};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Renderer, Scene};

struct Args {
    size: u32,
    n: u32,
    reps: usize,
    step: f64,
    volume_format: Option<VolumeFormat>,
}

fn volume_spacing(scene: &Scene) -> f64 {
    scene.volume().min_spacing()
}

fn parse_args() -> Result<Args> {
    let mut a = Args {
        size: 512,
        n: 256,
        reps: 5,
        step: 0.5,
        volume_format: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = |name: &str| -> Result<String> {
            it.next().with_context(|| format!("{name} needs a value"))
        };
        match flag.as_str() {
            "--size" => a.size = value("--size")?.parse()?,
            "--n" => a.n = value("--n")?.parse()?,
            "--reps" => a.reps = value("--reps")?.parse()?,
            "--step" => a.step = value("--step")?.parse()?,
            "--volume-format" => {
                a.volume_format = Some(match value("--volume-format")?.as_str() {
                    "r32float" => VolumeFormat::R32Float,
                    "r16float" => VolumeFormat::R16Float,
                    "r8unorm" => VolumeFormat::R8Unorm,
                    other => {
                        bail!("unknown volume format {other}; use r32float, r16float or r8unorm")
                    }
                })
            }
            "--quick" => {
                a.size = 64;
                a.n = 32;
                a.reps = 2;
            }
            other => bail!("unknown argument {other}; see the example's doc comment"),
        }
    }
    if a.reps == 0 {
        bail!("--reps must be at least 1");
    }
    Ok(a)
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn max_diff(a: &Image, b: &Image) -> f32 {
    a.pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f32::max)
}

fn main() -> Result<()> {
    let args = parse_args()?;
    let ctx = GpuContext::new(&ContextOptions::default())?;
    println!("device: {}", ctx.describe());
    let format = if TargetFormat::Rgba32Float.blendable(&ctx) {
        TargetFormat::Rgba32Float
    } else {
        TargetFormat::Rgba16Float
    };
    let volume = Arc::new(Phantom::Ct.volume(args.n)?);
    let camera = Camera::orbit(30.0, 20.0);
    let scenes = [
        (
            "opaque (CT, default TF: soft tissue and bone)",
            Scene::new(volume.clone(), Phantom::Ct.transfer_function()).with_camera(camera),
        ),
        (
            "sparse (CT, bone only)",
            Scene::new(volume, bone_only()?).with_camera(camera),
        ),
    ];
    // --step is in voxels (the smallest spacing); the frame spec takes world units.
    let voxel = volume_spacing(&scenes[0].1);
    let spec = FrameSpec::new(args.size, args.size).with_sample_distance(args.step * voxel);
    println!(
        "{}x{} pixels, {}^3 voxels, sample distance {} voxel, {} target, volume {}, median of {} after 1 warm-up",
        args.size,
        args.size,
        args.n,
        args.step,
        format.name(),
        args
            .volume_format
            .map_or("best format".to_string(), |f| format!("{f:?}")),
        args.reps
    );
    let t = DEFAULT_EARLY_TERMINATION;
    let configs = [
        ("none", None, false),
        ("early termination", Some(t), false),
        ("empty-space skipping", None, true),
        ("both", Some(t), true),
    ];
    for (scene_name, scene) in &scenes {
        let volume_format = args
            .volume_format
            .unwrap_or_else(|| VolumeFormat::best(&ctx, scene.volume()));
        let cover = {
            let grid =
                volslice::methods::raycast::BrickGrid::new(scene.volume(), volume_format, 8)?;
            let occ = grid.occupancy(scene.transfer_function(), scene.volume().value_range());
            occ.iter().filter(|&&o| o == 1).count() as f64 / occ.len() as f64
        };
        println!(
            "\n{scene_name}: {:.0}% of 8^3 bricks visible",
            100.0 * cover
        );
        println!(
            "  {:<22} {:>12} {:>12} {:>9} {:>14}",
            "optimisation", "median GPU", "median wall", "speedup", "max |diff|"
        );
        let mut baseline: Option<(Duration, Image)> = None;
        for (name, termination, skipping) in configs {
            let options = RaycastOptions {
                format: format.into(),
                early_termination: termination,
                empty_space_skipping: skipping,
                volume_format: Some(volume_format),
                ..RaycastOptions::default()
            };
            let mut rc = RaycastRenderer::new(&ctx, options)?;
            let first = rc.render(scene, &spec)?;
            let mut gpu = Vec::new();
            let mut wall = Vec::new();
            let mut timestamps = true;
            for _ in 0..args.reps {
                let f = rc.render(scene, &spec)?;
                timestamps &= f.stats.timing.gpu.is_some();
                gpu.push(f.stats.timing.best());
                wall.push(f.stats.timing.wall);
            }
            let (g, w) = (median(gpu), median(wall));
            let (speedup, diff) = match &baseline {
                Some((b, img)) => (
                    b.as_secs_f64() / g.as_secs_f64(),
                    max_diff(&first.image, img),
                ),
                None => (1.0, 0.0),
            };
            println!(
                "  {:<22} {:>9.1} ms{} {:>9.1} ms {:>8.2}x {:>14.2e}",
                name,
                g.as_secs_f64() * 1e3,
                if timestamps { "  " } else { "* " },
                w.as_secs_f64() * 1e3,
                speedup,
                diff
            );
            if baseline.is_none() {
                baseline = Some((g, first.image));
            }
        }
    }
    println!(
        "\nearly termination at opacity {t}; * = no timestamp queries, wall time shown as GPU time"
    );
    Ok(())
}
