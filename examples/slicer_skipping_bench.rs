//! Empty-space skipping and occlusion culling of both slicers, through
//! [`volslice::measure::sweep::slicer_skipping`], on the CT phantom with a bone-only (sparse)
//! and its own (opaque) transfer function: median GPU time of each configuration, the
//! fragments the GPU ran (pipeline statistics, where the device counts), the geometry time,
//! and the largest difference to the frame with neither.
//!
//! ```text
//! cargo run --release --example slicer_skipping_bench -- [--size 256] [--image 512]
//!     [--step 0.5,1] [--reps 5] [--method view,axis] [--scene sparse,opaque] [--per-pass N]
//! ```

use std::sync::Arc;

use anyhow::{bail, Context, Result};
use volslice::gpu::GpuContext;
use volslice::measure::sweep::{bone_only, slicer_skipping};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Scene};

fn list<T: std::str::FromStr>(s: &str) -> Result<Vec<T>>
where
    T::Err: std::fmt::Display,
{
    s.split(',')
        .map(|x| {
            x.trim()
                .parse::<T>()
                .map_err(|e| anyhow::anyhow!("{x:?}: {e}"))
        })
        .collect()
}

fn main() -> Result<()> {
    let mut size = 256u32;
    let mut image = 512u32;
    let mut steps = vec![0.5f64, 1.0];
    let mut reps = 5usize;
    let mut methods = vec![Method::ViewAligned, Method::AxisAligned];
    let mut scenes = vec!["sparse".to_string(), "opaque".to_string()];
    let mut per_pass: Option<u32> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut v = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--size" => size = v()?.parse()?,
            "--image" => image = v()?.parse()?,
            "--step" => steps = list(&v()?)?,
            "--reps" => reps = v()?.parse()?,
            "--method" => methods = list(&v()?)?,
            "--scene" => scenes = list(&v()?)?,
            "--per-pass" => per_pass = Some(v()?.parse()?),
            _ => bail!("unknown argument {a:?}"),
        }
    }
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let volume = Arc::new(Phantom::Ct.volume(size)?);
    let voxel = volume.min_spacing();
    for scene_name in &scenes {
        let tf = match scene_name.as_str() {
            "sparse" => bone_only()?,
            "opaque" => Phantom::Ct.transfer_function(),
            s => bail!("--scene {s:?}: sparse or opaque"),
        };
        let scene = Scene::new(volume.clone(), tf).with_camera(Camera::orbit(30.0, 20.0));
        for &step in &steps {
            let spec = FrameSpec::new(image, image).with_sample_distance(step * voxel);
            for &m in &methods {
                let config = MethodConfig::default_for(m).with_slices_per_pass(per_pass);
                let r = slicer_skipping(&ctx, &scene, &spec, config, reps)?;
                println!(
                    "\n{} on CT {size}^3 {scene_name} ({:.1}% of {}^3 bricks visible), {step} voxel, \
                     {image}x{image}, {}:",
                    m.name(),
                    r.visible_bricks * 100.0,
                    volslice::methods::skipping::DEFAULT_SLICER_BRICK,
                    r.format.name()
                );
                println!(
                    "| configuration | median ms | speedup | fragments | geometry us | max diff |"
                );
                let base = r.configs[0].1.as_secs_f64();
                for (i, (name, t, timed)) in r.configs.iter().enumerate() {
                    println!(
                        "| {name} | {:.1}{} | {:.2}x | {} | {} | {:.1e} |",
                        t.as_secs_f64() * 1e3,
                        if *timed { "" } else { " (wall)" },
                        base / t.as_secs_f64().max(1e-12),
                        r.fragments[i].map_or("-".into(), |f| format!("{:.3e}", f as f64)),
                        r.geometry[i]
                            .map_or("-".into(), |g| format!("{:.0}", g.as_secs_f64() * 1e6)),
                        r.diffs[i]
                    );
                }
            }
        }
    }
    Ok(())
}
