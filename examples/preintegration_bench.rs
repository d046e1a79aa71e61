//! Pre-integrated classification against post-classification: the table's build time, and
//! RMSE against spacing for each GPU method on the CT phantom under a narrow opaque band and on
//! the MRI head, against the post-classified f64 reference at a fine step.
//!
//! ```text
//! cargo run --release --example preintegration_bench -- [--phantom-size 256] [--fine 0.05]
//!     [--error-size 128] [--size 512] [--scene ct|mri|both] [--methods raycast,view,axis]
//!     [--light]
//! ```

mod common;
use common::{num, value};

use std::sync::Arc;

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::measure::sweep;
use volslice::scene::phantom::Phantom;
use volslice::{FrameSpec, Method, Scene};

fn main() -> volslice::Result<()> {
    let n: u32 = num("--phantom-size", 256);
    let fine: f64 = num("--fine", 0.05);
    let es: u32 = num("--error-size", 128);
    let ts: u32 = num("--size", 512);
    let which = value("--scene").unwrap_or_else(|| "both".into());
    let light = std::env::args()
        .any(|a| a == "--light")
        .then(volslice::Light::default);
    let methods: Vec<Method> = value("--methods")
        .unwrap_or_else(|| "raycast,view,axis".into())
        .split(',')
        .map(|m| m.parse().expect("a method"))
        .collect();

    let ct = Scene::new(Arc::new(Phantom::Ct.volume(n)?), sweep::narrow_band()?);
    println!("table build (median of 11, CT narrow band over the phantom's range):");
    let range = ct.volume().value_range();
    for (size, levels, t) in sweep::table_build_times(
        ct.transfer_function(),
        range,
        1.0,
        &[(256, 1), (512, 1), (1024, 1), (512, 6)],
        11,
    )? {
        println!("  {size}^2 x {levels}: {:.2} ms", t.as_secs_f64() * 1e3);
    }

    let mut scenes = Vec::new();
    if which != "mri" {
        scenes.push((format!("ct phantom {n}^3, narrow band"), ct));
    }
    if which != "ct" {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/KmeansTest_T1UCharRaw.nii.gz");
        match volslice::io::read_volume(&path) {
            Ok(v) => {
                let v = Arc::new(v);
                let (lo, hi) = v.value_range();
                let tf = volslice::scene::transfer::presets::for_volume(&v);
                scenes.push(("mri head, mri preset".into(), Scene::new(v.clone(), tf)));
                for half in [0.04, 0.02] {
                    let band = sweep::band(lo + 0.4 * (hi - lo), half * (hi - lo), (lo, hi))?;
                    scenes.push((
                        format!("mri head, band at 0.4 +- {half} of the range"),
                        Scene::new(v.clone(), band),
                    ));
                }
            }
            Err(e) => println!("SKIPPED the MRI head: {e}"),
        }
    }
    let ctx = GpuContext::new(&Default::default())?;
    println!("adapter: {}", ctx.describe());
    let spacings = [0.25, 0.5, 1.0, 2.0, 4.0];
    for (name, scene) in &mut scenes {
        scene.set_light(light);
        let name = if light.is_some() {
            format!("{name}, shaded")
        } else {
            name.clone()
        };
        println!("\n{name}: RMSE (premultiplied RGB) against the post-classified reference at {fine} voxel, {es}x{es}; time at {ts}x{ts}");
        let ladder = sweep::classification_ladder(
            &ctx,
            scene,
            &methods,
            &spacings,
            fine,
            (es, es),
            &FrameSpec::new(ts, ts),
            TargetFormat::Rgba32Float,
            3,
        )?;
        println!("| method | classification | spacing (vox) | RMSE | ms |");
        println!("|---|---|---|---|---|");
        for p in &ladder {
            println!(
                "| {} | {} | {} | {:.3e} | {:.1} |",
                p.method.name(),
                p.classification.name(),
                p.spacing_vox,
                p.rmse,
                p.time.as_secs_f64() * 1e3
            );
        }
        for &m in &methods {
            for (s, e, pre) in sweep::spacing_at_equal_error(&ladder, m) {
                match pre {
                    Some((ps, pe)) => println!(
                        "  {}: post {s} vox ({e:.2e}) -> pre-integrated {ps} vox ({pe:.2e}): {:.2}x the spacing",
                        m.name(),
                        ps / s
                    ),
                    None => println!("  {}: post {s} vox ({e:.2e}): no pre-integrated spacing as close", m.name()),
                }
            }
        }
    }
    Ok(())
}
