//! The error estimate without the reference (issue 38, `measure::estimate`): within 2x of the
//! true error (against the f64 reference at an eighth of the step) for a smooth field on every
//! GPU method, and for a label map (the aliasing case) on the reference.

use crate::common::harness::{cpu, gpu, note, Backend, Test};

use volslice::measure::estimate::{estimate_error, rms_difference};
use volslice::methods::reference::ReferenceRenderer;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Renderer, Scene};

fn check(name: &str, r: &mut dyn Renderer, scene: &Scene, h: f64) {
    let spec = FrameSpec::new(40, 40).with_sample_distance(h);
    let (frame, e) = estimate_error(r, scene, &spec).unwrap();
    let truth = ReferenceRenderer::new()
        .render(scene, &spec.with_sample_distance(h / 8.0))
        .unwrap()
        .image;
    let true_rmse = rms_difference(&frame.image, &truth);
    let ratio = e.rmse / true_rmse;
    note!(
        "{name}: estimate {:.2e}, true {true_rmse:.2e} ({ratio:.2}x; order {:.2}, step correlation {:.2})",
        e.rmse,
        e.order,
        e.step_correlation
    );
    assert!(
        true_rmse > 1e-4,
        "{name}: true error {true_rmse}: the test cannot fail"
    );
    assert!(
        (0.5..=2.0).contains(&ratio),
        "{name}: estimate {} is {ratio:.2}x the true {true_rmse} (the issue's bound: 2x)",
        e.rmse
    );
}

fn smooth_field_on_every_gpu_method(backend: &Backend) {
    let p = Phantom::MarschnerLobb;
    let scene = Scene::new(p.volume(32).unwrap(), p.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0));
    for (name, mut r) in crate::common::fixtures::default_gpu_methods(&backend.ctx) {
        check(&format!("{} {name}", backend.name), r.as_mut(), &scene, 1.0);
    }
}

fn label_map_on_the_reference() {
    let scene = crate::common::fixtures::label_map_scene(48, Camera::orbit(30.0, 20.0));
    let h = 0.5 * scene.volume().min_spacing();
    check(
        "reference, label map",
        &mut ReferenceRenderer::new(),
        &scene,
        h,
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(smooth_field_on_every_gpu_method),
        cpu!(label_map_on_the_reference),
    ]
}
