//! The GPU ray caster against the f64 CPU reference, and its optimisations against itself.

mod common;

use std::sync::Arc;

use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::phantom::Phantom;
use volslice::raycast::{BrickGrid, RaycastOptions, RaycastRenderer};
use volslice::reference::ReferenceRenderer;
use volslice::{Camera, Error, FrameSpec, Image, Light, Renderer, Scene, TransferFunction, Volume};

/// Largest absolute difference over all channels, and the pixel where it is.
fn max_diff(a: &Image, b: &Image) -> (f32, usize) {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let mut worst = (0.0f32, 0);
    for (i, (p, q)) in a.pixels().iter().zip(b.pixels()).enumerate() {
        for c in 0..4 {
            let d = (p[c] - q[c]).abs();
            // NaN must fail, so compare with !(d <= worst).
            if !(d <= worst.0) {
                worst = (d, i);
            }
        }
    }
    worst
}

fn cameras(radius: f64) -> Vec<(&'static str, Camera)> {
    vec![
        ("ortho 0,0", Camera::orbit(0.0, 0.0)),
        ("ortho 30,20", Camera::orbit(30.0, 20.0)),
        ("ortho -125,-50", Camera::orbit(-125.0, -50.0)),
        (
            "persp 60,35",
            Camera::orbit(60.0, 35.0).with_perspective(40.0),
        ),
        (
            "persp inside",
            Camera::orbit(20.0, 10.0)
                .with_perspective(70.0)
                .with_distance(0.3 * radius),
        ),
        (
            "ortho inside",
            Camera::orbit(-40.0, 25.0).with_distance(0.2 * radius),
        ),
    ]
}

/// The most accurate options each backend has for comparisons with the f64 reference, and
/// the tolerance that goes with them.
fn accurate(ctx: &GpuContext) -> (RaycastOptions, f32) {
    if TargetFormat::Rgba32Float.check(ctx).is_ok() && ctx.has(wgpu::Features::FLOAT32_FILTERABLE)
    {
        let mut o = RaycastOptions::reference(TargetFormat::Rgba32Float);
        o.volume_format = Some(VolumeFormat::R32Float);
        // Measured on lavapipe: at most 1.2e-5 over every scene below (f32 rounding of ray
        // setup and filtering); the budget is the requirement.
        (o, 2e-3)
    } else {
        // GL (llvmpipe) renders no rgba32float and filters no r32float: rgba16float rounds a
        // channel in [0.5, 1) to 2^-12 = 2.4e-4, and R16Float volumes (11-bit mantissa) move
        // steep transfer functions (Marschner-Lobb's tent: 1.9e-3). R16Float even for u8 data:
        // llvmpipe filters R8Unorm with 8-bit weights, 1-2e-2 off. Measured at most 1.9e-3.
        let mut o = RaycastOptions::reference(TargetFormat::Rgba16Float);
        o.volume_format = Some(VolumeFormat::R16Float);
        (o, 4e-3)
    }
}

fn raycaster(ctx: &GpuContext, options: RaycastOptions) -> RaycastRenderer {
    RaycastRenderer::new(ctx, options).unwrap()
}

/// Renders `scene` with the reference and on every backend, and checks the error.
fn check_against_reference(test: &str, label: &str, scene: &Scene, spec: &FrameSpec) {
    let reference = ReferenceRenderer::new().render(scene, spec).unwrap().image;
    for (name, ctx) in common::contexts(test) {
        let (options, tol) = accurate(&ctx);
        let format = options.format;
        let mut rc = raycaster(&ctx, options);
        let got = rc.render(scene, spec).unwrap().image;
        let (err, at) = max_diff(&got, &reference);
        println!(
            "{test}: {name} {}: {label}: max |gpu - reference| = {err:.2e} at pixel {at} (tolerance {tol:.0e})",
            format.name()
        );
        assert!(
            err <= tol,
            "{name} {label}: {err} at pixel {at}: gpu {:?} vs reference {:?}",
            got.pixels()[at],
            reference.pixels()[at]
        );
    }
}

#[test]
fn matches_reference_on_phantoms() {
    let test = "matches_reference_on_phantoms";
    let n = 32;
    for p in Phantom::ALL {
        let volume = Arc::new(p.volume(n).unwrap());
        let radius = volume.bounding_radius();
        for (label, cam) in cameras(radius) {
            let scene = Scene::new(volume.clone(), p.transfer_function()).with_camera(cam);
            // A quarter voxel; 40 x 30 so that aspect and row padding are exercised.
            let spec = FrameSpec::new(40, 30).with_sample_distance(0.25);
            check_against_reference(test, &format!("{p} {label}"), &scene, &spec);
        }
    }
}

#[test]
fn matches_reference_with_shading() {
    let test = "matches_reference_with_shading";
    // u8 phantoms: on GL the R16Float volume then holds values within 2^-12 of the data's,
    // so gradients are not dominated by half-float noise where the field is flat (the f32
    // sphere's core measured 1e-2 on GL: shading amplifies noise in near-zero gradients).
    let n = 32;
    for p in [Phantom::Sphere, Phantom::MarschnerLobb, Phantom::Ct] {
        let volume = Arc::new(p.volume_u8(n).unwrap());
        let radius = volume.bounding_radius();
        for (label, cam) in cameras(radius).into_iter().skip(1).step_by(2) {
            let scene = Scene::new(volume.clone(), p.transfer_function_u8(n).unwrap())
                .with_camera(cam)
                .with_light(Some(Light::default()));
            let spec = FrameSpec::new(32, 32).with_sample_distance(0.25);
            check_against_reference(test, &format!("{p} shaded {label}"), &scene, &spec);
        }
    }
}

#[test]
fn matches_reference_on_real_data() {
    let test = "matches_reference_on_real_data";
    let Some(path) = common::shared_data("aniso_vox.nii.gz") else {
        common::skip(test, "../shared/data/aniso_vox.nii.gz is missing");
        return;
    };
    // 58 x 58 x 24 voxels of 4 x 4 x 5 mm: small enough as it is, and anisotropic.
    let volume = Arc::new(volslice::io::read_volume(&path).unwrap());
    let (lo, hi) = volume.value_range();
    let tf = TransferFunction::ramp(lo + 0.15 * (hi - lo), hi, 0.3).unwrap();
    let radius = volume.bounding_radius();
    let h = 0.25 * volume.min_spacing();
    for (label, cam) in cameras(radius) {
        for light in [None, Some(Light::default())] {
            let scene = Scene::new(volume.clone(), tf.clone())
                .with_camera(cam)
                .with_light(light);
            let spec = FrameSpec::new(36, 36).with_sample_distance(h);
            let label = format!("aniso_vox {label} shaded={}", light.is_some());
            check_against_reference(test, &label, &scene, &spec);
        }
    }
}

