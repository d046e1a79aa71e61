//! Does rendering to a requested error work (`volslice::quality`, issue 38)? For each scene,
//! view and target, the chooser picks a method, step, classification and early termination;
//! the chosen frame's true error (against the f64 reference at 1/256 voxel, an eighth of the
//! finest step the chooser probes: `quality::truth_step`) must be at most the
//! target and at least a quarter of it, and its frame time within 1.5x of the fastest
//! configuration that meets the target in an exhaustive sweep of method x step x
//! classification rendered in the same run (the sweep's early termination is the one the
//! chooser would take for the target at each step, so both sides terminate alike). The ratio
//! is of the chosen configuration and the sweep's fastest timed again in alternation, so that
//! a shared machine's load falls on both alike.
//!
//! ```text
//! cargo run --release --example target_error -- [--size 160] [--n 64] [--quick] [--scene NAME]
//! ```
//! Scenes: the CT phantom under its own (translucent) transfer function and under a narrow
//! band, the Marschner-Lobb phantom, the label-map phantom as a label map, and (when
//! `../shared/data` has it) the MRI head under its preset and a narrow band; views orthographic
//! 30/20 and perspective 90/0; and the anisotropic brain (`aniso_vox.nii.gz`, 4 x 4 x 5 mm)
//! under its preset at oblique views (35/25, orthographic and perspective); targets 1e-2, 3e-3, 1e-3 and 3e-4. Prints one row per case and
//! the totals; times are wall medians of 3 frames after a warm-up on this machine's adapter.
//! The cost model is calibrated (or read from the cache) first, and its cost printed.

mod common;
use common::{flag, num};

use std::time::Instant;

use volslice::gpu::GpuContext;
use volslice::measure::estimate::rms_difference;
use volslice::measure::sweep::{band, narrow_band};
use volslice::methods::AllOptions;
use volslice::quality::{termination_for, Chooser, CostModel, CLASSIFICATIONS, METHODS};
use volslice::scene::classification::ClassificationDecision;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Method, Renderer, Scene};

/// The steps of the exhaustive sweep, in voxels: 2^(k/2) from 4 down to 1/16.
fn sweep_steps() -> Vec<f64> {
    (0..=12)
        .map(|k| 4.0 * 2f64.powf(-0.5 * f64::from(k)))
        .collect()
}

/// Wall median of 3 frames after a warm-up, and the last frame.
fn timed(r: &mut dyn Renderer, scene: &Scene, spec: &FrameSpec) -> anyhow::Result<(f64, Image)> {
    r.render(scene, spec)?;
    let mut t = Vec::new();
    let mut image = None;
    for _ in 0..3 {
        let f = r.render(scene, spec)?;
        t.push(f.stats.timing.wall.as_secs_f64() * 1e3);
        image = Some(f.image);
    }
    t.sort_by(f64::total_cmp);
    Ok((t[1], image.expect("three frames")))
}

fn main() -> anyhow::Result<()> {
    let size = num("--size", 160);
    let n = num("--n", 64);
    let quick = flag("--quick");
    let ctx = GpuContext::new(&Default::default())?;
    println!(
        "adapter: {}",
        ctx.describe().lines().next().unwrap_or_default()
    );
    let start = Instant::now();
    let (model, source) = CostModel::load_or_calibrate(&ctx)?;
    println!(
        "cost model: {source:?} in {:.2} s (calibration took {:.1} s)",
        start.elapsed().as_secs_f64(),
        model.calibration_s
    );
    for l in &model.lines {
        println!(
            "  {:<8} {:<14} {:7.2} ms + {:7.2} ms/Msample + {:7.2} ms/kslice (fit rms {:.0}%)",
            l.method,
            l.classification,
            l.a_ms,
            l.ms_per_msample,
            l.ms_per_kslice,
            100.0 * l.fit_rms
        );
    }

    let mut scenes: Vec<(String, Scene)> = Vec::new();
    let ct = Phantom::Ct.volume(n)?;
    scenes.push((
        format!("CT {n}^3"),
        Scene::new(ct.clone(), Phantom::Ct.transfer_function()),
    ));
    scenes.push((format!("CT {n}^3 band"), Scene::new(ct, narrow_band()?)));
    if !quick {
        let ml = Phantom::MarschnerLobb.volume(n)?;
        scenes.push((
            format!("ML {n}^3"),
            Scene::new(ml, Phantom::MarschnerLobb.transfer_function()),
        ));
        let v = Phantom::LabelMap.volume(n)?;
        let table = volslice::scene::labels::LabelTable::default_for(&v)?;
        let v = v.with_kind(volslice::scene::labels::VolumeKind::Labels)?;
        scenes.push((
            format!("labels {n}^3"),
            Scene::new(v, table.transfer_function()?),
        ));
    }
    let head = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/KmeansTest_T1UCharRaw.nii.gz");
    if head.exists() {
        let v = std::sync::Arc::new(volslice::io::read_volume(&head)?);
        let tf = volslice::scene::transfer::presets::for_volume(&v);
        scenes.push(("MRI head".into(), Scene::new(v.clone(), tf)));
        if !quick {
            let (lo, hi) = v.value_range();
            let c = lo + 0.38 * (hi - lo);
            let b = band(c, 0.03 * (hi - lo), (lo, hi))?;
            scenes.push(("MRI head band".into(), Scene::new(v, b)));
        }
    } else {
        println!("(../shared/data has no MRI head: left out)");
    }
    // The oriented anisotropic brain (4 x 4 x 5 mm), at oblique views (below).
    let aniso =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/aniso_vox.nii.gz");
    if aniso.exists() {
        let v = std::sync::Arc::new(volslice::io::read_volume(&aniso)?);
        let tf = volslice::scene::transfer::presets::for_volume(&v);
        scenes.push(("aniso brain".into(), Scene::new(v, tf)));
    } else {
        println!("(../shared/data has no aniso_vox.nii.gz: left out)");
    }
    let cameras = [
        ("ortho 30/20", Camera::orbit(30.0, 20.0)),
        (
            "persp 90/0",
            Camera::orbit(90.0, 0.0).with_perspective(40.0),
        ),
    ];
    // The anisotropic volume at an oblique view, neither along an axis nor a diagonal, where
    // its 5 mm axis is crossed at a slant.
    let oblique = [
        ("ortho 35/25", Camera::orbit(35.0, 25.0)),
        (
            "persp 35/25",
            Camera::orbit(35.0, 25.0).with_perspective(40.0),
        ),
    ];
    let targets = [1e-2, 3e-3, 1e-3, 3e-4];
    let spec = FrameSpec::new(size, size);
    let mut chooser = Chooser::new(&ctx, model.clone(), AllOptions::default());
    // The sweep's renderers, one per method and termination, kept apart from the chooser's.
    let mut sweepers = Chooser::new(&ctx, model, AllOptions::default());

    println!(
        "\n| scene | view | target | chosen | step (vox) | est. RMSE | true RMSE | true/target | ms | sweep best | its ms | ratio | choose s | model ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut cases, mut in_band, mut fast, mut est_within) = (0, 0, 0, 0);
    let mut misses = Vec::new();
    let mut model_ms = Vec::new();
    // --scene NAME: only the scenes whose label starts with NAME (e.g. "labels", "ML").
    let only: Option<String> = std::env::args().skip_while(|a| a != "--scene").nth(1);
    if let Some(o) = &only {
        scenes.retain(|(l, _)| l.starts_with(o.as_str()));
        anyhow::ensure!(
            !scenes.is_empty(),
            "--scene {o}: no scene's label starts with it"
        );
    }
    for (label, scene) in &scenes {
        let voxel = scene.volume().min_spacing();
        let views = if label.starts_with("aniso") {
            &oblique
        } else {
            &cameras
        };
        for (view, cam) in views {
            let scene = scene.clone().with_camera(*cam);
            let t0 = Instant::now();
            // The truth for the finest step compared (the chooser's smallest probe step, finer
            // than the sweep's): an eighth of it (quality::truth_step).
            let truth = volslice::quality::truth(
                &scene,
                spec.width,
                spec.height,
                volslice::quality::MIN_STEP_VOXELS * voxel,
            )?;
            eprintln!(
                "{label} {view}: reference in {:.1} s",
                t0.elapsed().as_secs_f64()
            );
            for &target in &targets {
                let t0 = Instant::now();
                let choice = match chooser.choose(&scene, &spec, target, &METHODS, &CLASSIFICATIONS)
                {
                    Ok(c) => c,
                    Err(e) => {
                        println!("| {label} | {view} | {target:.0e} | refused: {e} |");
                        misses.push(format!("{label} {view} {target:.0e}: refused: {e}"));
                        cases += 1;
                        continue;
                    }
                };
                let choose_s = t0.elapsed().as_secs_f64();
                model_ms.push(choice.model_time.as_secs_f64() * 1e3);
                let best = choice.best().clone();
                let (ms, image) = {
                    let r = chooser.renderer_for(&choice)?;
                    timed(r, &choice.scene(&scene), &choice.spec(&spec))?
                };
                let true_rmse = rms_difference(&image, &truth);
                let est = best.estimate.map_or(f64::NAN, |e| e.rmse);
                // The exhaustive sweep.
                let mut fastest: Option<(
                    String,
                    f64,
                    Method,
                    volslice::scene::preintegration::Classification,
                    f64,
                )> = None;
                for method in METHODS {
                    for c in CLASSIFICATIONS {
                        let fixed = scene
                            .clone()
                            .with_classification(ClassificationDecision::fixed(c));
                        if volslice::scene::labels::check_scene(&fixed, c.into()).is_err() {
                            continue;
                        }
                        for steps in sweep_steps() {
                            let h = steps * voxel;
                            let t = termination_for(target, steps);
                            let r = sweepers.renderer(method, t)?;
                            let Ok((ms, img)) = timed(r, &fixed, &spec.with_sample_distance(h))
                            else {
                                continue;
                            };
                            if rms_difference(&img, &truth) <= target
                                && fastest.as_ref().is_none_or(|f| ms < f.1)
                            {
                                fastest = Some((
                                    format!("{} {} {steps:.3}", method.name(), c.name()),
                                    ms,
                                    method,
                                    c,
                                    h,
                                ));
                            }
                        }
                    }
                }
                // The sweep's times and the chosen frame's were taken minutes apart on a
                // shared machine: the chosen configuration and the sweep's fastest are timed
                // again in alternation (7 rounds, medians), and the ratio is of those.
                let (ms, fastest) = match fastest {
                    Some((label, _, m, c, h)) => {
                        let best_scene = scene
                            .clone()
                            .with_classification(ClassificationDecision::fixed(c));
                        let best_spec = spec.with_sample_distance(h);
                        let t = termination_for(target, h / voxel);
                        let (chosen_scene, chosen_spec) =
                            (choice.scene(&scene), choice.spec(&spec));
                        let (mut a, mut b) = (Vec::new(), Vec::new());
                        for _ in 0..7 {
                            let r = chooser.renderer_for(&choice)?;
                            a.push(
                                r.render(&chosen_scene, &chosen_spec)?
                                    .stats
                                    .timing
                                    .wall
                                    .as_secs_f64()
                                    * 1e3,
                            );
                            let r = sweepers.renderer(m, t)?;
                            b.push(
                                r.render(&best_scene, &best_spec)?
                                    .stats
                                    .timing
                                    .wall
                                    .as_secs_f64()
                                    * 1e3,
                            );
                        }
                        a.sort_by(f64::total_cmp);
                        b.sort_by(f64::total_cmp);
                        (a[3], Some((label, b[3])))
                    }
                    None => (ms, None),
                };
                cases += 1;
                let ok_band = true_rmse <= target && true_rmse >= 0.25 * target;
                let ratio = fastest.as_ref().map_or(f64::NAN, |f| ms / f.1);
                let ok_fast = fastest.is_none() || ratio <= 1.5;
                let est_ok = (0.5..=2.0).contains(&(est / true_rmse));
                in_band += usize::from(ok_band);
                fast += usize::from(ok_fast);
                est_within += usize::from(est_ok);
                let chosen = format!(
                    "{} {} T={}",
                    best.method.name(),
                    best.classification.name(),
                    best.termination
                );
                if !(ok_band && ok_fast && est_ok) {
                    misses.push(format!(
                        "{label} {view} {target:.0e}: {chosen}: true {true_rmse:.2e}{}{}{}",
                        if ok_band {
                            ""
                        } else {
                            " (outside [target/4, target])"
                        },
                        if ok_fast {
                            String::new()
                        } else {
                            format!(" ({ratio:.2}x the sweep's fastest)")
                        },
                        if est_ok {
                            String::new()
                        } else {
                            format!(" (estimate {est:.2e} not within 2x)")
                        },
                    ));
                }
                println!(
                    "| {label} | {view} | {target:.0e} | {chosen} | {:.3} | {est:.2e} | {true_rmse:.2e} | {:.2} | {ms:.1} | {} | {} | {ratio:.2} | {choose_s:.1} | {:.3} |",
                    best.sample_distance / voxel,
                    true_rmse / target,
                    fastest.as_ref().map_or("none meets".into(), |f| f.0.clone()),
                    fastest.as_ref().map_or("-".into(), |f| format!("{:.1}", f.1)),
                    choice.model_time.as_secs_f64() * 1e3,
                );
            }
        }
    }
    model_ms.sort_by(f64::total_cmp);
    println!(
        "\n{cases} cases: true RMSE in [target/4, target] in {in_band}; frame time within 1.5x of the sweep's fastest in {fast}; estimate within 2x of the true error in {est_within}; the choice from the estimates and the cost model took at most {:.3} ms (median {:.3} ms)",
        model_ms.last().copied().unwrap_or(0.0),
        model_ms.get(model_ms.len() / 2).copied().unwrap_or(0.0)
    );
    for m in &misses {
        println!("  miss: {m}");
    }
    Ok(())
}
