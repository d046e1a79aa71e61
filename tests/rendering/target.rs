//! Rendering to a requested error (issue 38, `volslice::quality`): the chosen frame's true
//! error against the f64 reference lies in [target / 4, target]; the choice follows the cost
//! model; what cannot be done is refused by name; the cost model's cache is keyed by device.
//! The cost models here are written by hand (a calibration takes 10-30 s on the CPU drivers;
//! `examples/target_error.rs` calibrates and measures the whole trade).

use crate::common::fixtures::{cost_model, label_map_scene};
use crate::common::harness::{cpu, gpu, note, Backend, Test};

use volslice::methods::AllOptions;
use volslice::quality::{Chooser, CostModel, Quality, CLASSIFICATIONS, METHODS};
use volslice::scene::phantom::Phantom;
use volslice::scene::preintegration::Classification;
use volslice::{Camera, FrameSpec, Method, Scene};

/// The hand-written model in which `cheap` costs a tenth of the rest.
fn model(ctx: &volslice::gpu::GpuContext, cheap: (Method, Classification)) -> CostModel {
    cost_model(ctx, |m, c| (m, c) == cheap)
}

fn scene() -> Scene {
    let p = Phantom::Ct;
    Scene::new(p.volume(32).unwrap(), p.transfer_function()).with_camera(Camera::orbit(30.0, 20.0))
}

/// For two targets, the frame rendered as chosen (the cheap candidate of the model) has a
/// true RMSE in [target / 4, target]: the estimate aims at half the target, and is within 2x
/// of the truth (docs/RESULTS.md). The truth is `quality::measure_error`'s: the reference at
/// 1/16 voxel or an eighth of the chosen step, with its own automatic classification.
fn chosen_frame_meets_the_target(backend: &Backend) {
    let ctx = &backend.ctx;
    let scene = scene();
    let spec = FrameSpec::new(40, 40);
    let voxel = scene.volume().min_spacing();
    for (target, cheap) in [
        (3e-3, (Method::ViewAligned, Classification::PostClassified)),
        (1e-3, (Method::Raycast, Classification::PreIntegrated)),
    ] {
        let mut chooser = Chooser::new(ctx, model(ctx, cheap), AllOptions::default());
        let choice = chooser
            .choose(&scene, &spec, target, &METHODS, &CLASSIFICATIONS)
            .unwrap();
        let b = choice.best().clone();
        assert_eq!(
            (b.method, b.classification),
            cheap,
            "{}",
            choice.explain(voxel)
        );
        let frame = chooser
            .renderer_for(&choice)
            .unwrap()
            .render(&choice.scene(&scene), &choice.spec(&spec))
            .unwrap();
        // The truth: the reference at 1/16 voxel or an eighth of the chosen step.
        let e = volslice::quality::measure_error(&scene, &frame.image, b.sample_distance).unwrap();
        note!(
            "{}: target {target:.0e}: {} {} at {:.3} voxel, T {}: estimated {:.2e}, true {e:.2e} ({:.2}x the target)",
            backend.name,
            b.method.name(),
            b.classification.name(),
            b.sample_distance / voxel,
            b.termination,
            b.estimate.unwrap().rmse,
            e / target
        );
        assert!(
            e <= target && e >= 0.25 * target,
            "{}: true RMSE {e:.2e} outside [{:.1e}, {target:.0e}]\n{}",
            backend.name,
            0.25 * target,
            choice.explain(voxel)
        );
        // A finer target takes a finer step than the default's error allows.
        assert!(b.termination > 0.99 && b.termination < 1.0);
    }
}

/// Restricted to one method and classification, the choice takes them; a label map has no
/// pre-integration, and says so in its refused candidates; MIP and an explicit step are
/// refused by name.
fn restrictions_and_refusals(backend: &Backend) {
    let ctx = &backend.ctx;
    let spec = FrameSpec::new(24, 24);
    let scene = scene();
    let mut chooser = Chooser::new(
        ctx,
        model(ctx, (Method::Raycast, Classification::PostClassified)),
        AllOptions::default(),
    );
    let c = chooser
        .choose(
            &scene,
            &spec,
            1e-2,
            &[Method::AxisAligned],
            &[Classification::PostClassified],
        )
        .unwrap();
    assert_eq!(c.candidates.len(), 1);
    assert_eq!(c.best().method, Method::AxisAligned);
    let mip = scene
        .clone()
        .with_mode(volslice::scene::mode::RenderMode::Maximum);
    let e = chooser
        .choose(&mip, &spec, 1e-2, &METHODS, &CLASSIFICATIONS)
        .unwrap_err()
        .to_string();
    assert!(e.contains("target-error") && e.contains("composite"), "{e}");
    let e = chooser
        .choose(
            &scene,
            &spec.with_sample_distance(0.5),
            1e-2,
            &METHODS,
            &CLASSIFICATIONS,
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("sample distance"), "{e}");
    // A label map: pre-integration refused, the post-classified candidates weighed.
    let labels = label_map_scene(32, Camera::orbit(30.0, 20.0));
    let c = chooser
        .choose(&labels, &spec, 1e-2, &[Method::Raycast], &CLASSIFICATIONS)
        .unwrap();
    let pre = c
        .candidates
        .iter()
        .find(|k| k.classification == Classification::PreIntegrated)
        .unwrap();
    assert!(pre.refused.is_some(), "{}", c.explain(1.0));
    assert_eq!(c.best().classification, Classification::PostClassified);
    // Axis-aligned slicing without the two-slice blend has an error the step does not
    // shrink: alone it is refused, saying why; beside another method it is left, saying why.
    let mut snapped = AllOptions::default();
    snapped.axis_aligned.interpolation = false;
    let mut chooser = Chooser::new(
        ctx,
        model(ctx, (Method::Raycast, Classification::PostClassified)),
        snapped,
    );
    let post = [Classification::PostClassified];
    let e = chooser
        .choose(&scene, &spec, 1e-2, &[Method::AxisAligned], &post)
        .unwrap_err()
        .to_string();
    assert!(e.contains("two-slice blend"), "{e}");
    let c = chooser
        .choose(
            &scene,
            &spec,
            1e-2,
            &[Method::AxisAligned, Method::Raycast],
            &post,
        )
        .unwrap();
    assert_eq!(c.best().method, Method::Raycast);
    let axis = c
        .candidates
        .iter()
        .find(|k| k.method == Method::AxisAligned)
        .unwrap();
    assert!(
        axis.refused
            .as_deref()
            .is_some_and(|r| r.contains("two-slice blend")),
        "{}",
        c.explain(1.0)
    );
}

/// A target below what the finest probe step reaches is refused with the best reachable
/// error: the label map's colour steps alias at every step (its error falls slowly), so 1e-5
/// at 24x24 is out of reach.
fn unreachable_target_says_what_is_reachable(backend: &Backend) {
    let ctx = &backend.ctx;
    let labels = label_map_scene(32, Camera::orbit(30.0, 20.0));
    let mut chooser = Chooser::new(
        ctx,
        model(ctx, (Method::Raycast, Classification::PostClassified)),
        AllOptions::default(),
    );
    let e = chooser
        .choose(
            &labels,
            &FrameSpec::new(24, 24),
            1e-5,
            &[Method::Raycast],
            &[Classification::PostClassified],
        )
        .unwrap_err()
        .to_string();
    note!("{}: {e}", backend.name);
    assert!(
        e.contains("cannot be reached") && e.contains("best estimated RMSE"),
        "{e}"
    );
}

/// The cache: a model written for this device is read back; one with another key is not.
fn the_cost_model_cache_is_keyed_by_device(backend: &Backend) {
    let ctx = &backend.ctx;
    let dir = tempfile::tempdir().unwrap();
    let m = model(ctx, (Method::Raycast, Classification::PostClassified));
    std::fs::write(
        CostModel::cache_file(dir.path(), ctx),
        serde_json::to_vec(&m).unwrap(),
    )
    .unwrap();
    assert_eq!(CostModel::cached(dir.path(), ctx), Some(m.clone()));
    let (loaded, source) = CostModel::load_or_calibrate_in(Some(dir.path()), ctx).unwrap();
    assert_eq!(loaded, m);
    assert!(matches!(source, volslice::quality::ModelSource::Cached(_)));
    let other = CostModel {
        key: format!("{} (another driver)", m.key),
        ..m.clone()
    };
    std::fs::write(
        CostModel::cache_file(dir.path(), ctx),
        serde_json::to_vec(&other).unwrap(),
    )
    .unwrap();
    assert_eq!(CostModel::cached(dir.path(), ctx), None);
    std::fs::write(CostModel::cache_file(dir.path(), ctx), b"{ not json").unwrap();
    assert_eq!(CostModel::cached(dir.path(), ctx), None);
}

/// Targets: PSNR converts, and out-of-range values are refused by name.
fn targets_are_checked() {
    assert_eq!(
        Quality::target_psnr(60.0).unwrap(),
        Quality::TargetError(1e-3)
    );
    for bad in [0.0, 1e-9, 2.0, f64::NAN] {
        let e = Quality::target_error(bad).unwrap_err().to_string();
        assert!(e.contains("target-error"), "{e}");
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(chosen_frame_meets_the_target),
        gpu!(restrictions_and_refusals),
        gpu!(unreachable_target_says_what_is_reachable),
        gpu!(the_cost_model_cache_is_keyed_by_device),
        cpu!(targets_are_checked),
    ]
}
