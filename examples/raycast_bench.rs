//! What the ray caster's optimisations buy: median GPU frame time with early ray termination
//! and empty-space skipping off and on (each alone and both), through
//! [`volslice::measure::sweep::skipping_speedup_with`], on the CT phantom with an opaque and a
//! sparse transfer function, or on any phantom with its own.
//!
//! ```text
//! cargo run --release --example raycast_bench            # 512x512, 256^3 CT, median of 5
//! cargo run --release --example raycast_bench -- --quick  # 64x64, 32^3: a smoke run
//! cargo run --release --example raycast_bench -- --phantom label-map --step 0.5,1,2 --reps 7
//! ```
//!
//! Options: `--phantom NAME` (default: the CT phantom twice, opaque and bone only), `--size N`
//! (image N x N), `--n N` (phantom size), `--reps N`, `--step H[,H...]` (sample distances in
//! world units, i.e. voxels of the smallest spacing), `--brick N` (brick edge in voxels),
//! `--volume-format r32float|r16float|r16unorm|r8unorm`, `--quick`. GPU time comes from timestamp
//! queries where the adapter has them (wall time otherwise, flagged). Each configuration gets
//! one warm-up frame, then the median of the repetitions. Each image is also compared with the
//! unoptimised one, so the table shows what each optimisation costs in accuracy (skipping:
//! nothing).

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use volslice::gpu::{ContextOptions, GpuContext, TargetFormat, VolumeFormat};
use volslice::measure::sweep::{bone_only, skipping_speedup_with};
use volslice::methods::raycast::{RaycastOptions, DEFAULT_EARLY_TERMINATION};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Scene};

struct Args {
    size: u32,
    n: u32,
    reps: usize,
    steps: Vec<f64>,
    brick: u32,
    phantom: Option<Phantom>,
    volume_format: Option<VolumeFormat>,
}

fn parse_args() -> Result<Args> {
    let mut a = Args {
        size: 512,
        n: 256,
        reps: 5,
        steps: vec![0.5],
        brick: RaycastOptions::default().brick_size,
        phantom: None,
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
            "--brick" => a.brick = value("--brick")?.parse()?,
            "--step" => {
                a.steps = value("--step")?
                    .split(',')
                    .map(|s| s.trim().parse())
                    .collect::<Result<_, _>>()?
            }
            "--phantom" => a.phantom = Some(value("--phantom")?.parse()?),
            "--volume-format" => {
                a.volume_format = Some(match value("--volume-format")?.as_str() {
                    "r32float" => VolumeFormat::R32Float,
                    "r16float" => VolumeFormat::R16Float,
                    "r16unorm" => VolumeFormat::R16Unorm,
                    "r8unorm" => VolumeFormat::R8Unorm,
                    other => {
                        bail!(
                            "unknown volume format {other}; use r32float, r16float, r16unorm \
                             or r8unorm"
                        )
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

fn main() -> Result<()> {
    let args = parse_args()?;
    let ctx = GpuContext::new(&ContextOptions::default())?;
    println!("device: {}", ctx.describe());
    let format = if TargetFormat::Rgba32Float.blendable(&ctx) {
        TargetFormat::Rgba32Float
    } else {
        TargetFormat::Rgba16Float
    };
    let camera = Camera::orbit(30.0, 20.0);
    let scenes = match args.phantom {
        None => {
            let volume = Arc::new(Phantom::Ct.volume(args.n)?);
            vec![
                (
                    "opaque (CT, default TF: soft tissue and bone)".to_string(),
                    Scene::new(volume.clone(), Phantom::Ct.transfer_function()).with_camera(camera),
                ),
                (
                    "sparse (CT, bone only)".to_string(),
                    Scene::new(volume, bone_only()?).with_camera(camera),
                ),
            ]
        }
        Some(p) => vec![(
            format!("{p}, its default TF"),
            Scene::new(p.volume(args.n)?, p.transfer_function()).with_camera(camera),
        )],
    };
    let base = RaycastOptions {
        format: format.into(),
        brick_size: args.brick,
        volume_format: args.volume_format,
        ..RaycastOptions::default()
    };
    for (scene_name, scene) in &scenes {
        let [x, y, z] = scene.volume().dims();
        // --step is in world units: voxels of the smallest spacing.
        let voxel = scene.volume().min_spacing();
        for &step in &args.steps {
            let spec = FrameSpec::new(args.size, args.size).with_sample_distance(step * voxel);
            let r = skipping_speedup_with(&ctx, scene, &spec, base, args.reps)?;
            println!(
                "\n{scene_name}: {x}x{y}x{z} voxels, {}x{} pixels, sample distance {step}, {} target, volume {}, {:.1}% of {}^3 bricks visible, median of {} after 1 warm-up",
                args.size,
                args.size,
                format.name(),
                args.volume_format
                    .map_or("best format".to_string(), |f| format!("{f:?}")),
                100.0 * r.visible_bricks,
                args.brick,
                args.reps
            );
            println!(
                "  {:<22} {:>12} {:>9} {:>14}",
                "optimisation", "median GPU", "speedup", "max |diff|"
            );
            let none = r.configs[0].1.as_secs_f64();
            for ((name, t, timed), diff) in r.configs.iter().zip(&r.diffs) {
                println!(
                    "  {:<22} {:>9.1} ms{} {:>8.2}x {:>14.2e}",
                    name,
                    t.as_secs_f64() * 1e3,
                    if *timed { "  " } else { "* " },
                    none / t.as_secs_f64().max(1e-12),
                    diff
                );
            }
        }
    }
    println!(
        "\nearly termination at opacity {DEFAULT_EARLY_TERMINATION}; * = no timestamp queries, wall time shown as GPU time"
    );
    Ok(())
}
