//! Pre-integrated classification: each GPU method against the CPU reference's pre-integrated
//! mode at the same step (the bounds of post-classification), skipping exact under it, and the
//! slicers exact on a z-layered slab where the scalar is linear between voxel centres.

mod common;

use common::fixtures::{cameras, phantom_scene};
use common::harness::{self, cpu, gpu, note, Backend};
use common::tolerance::{comparison_format, tolerance, Metric};

use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::{ReferenceOptions, ReferenceRenderer};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::scene::preintegration::Classification;
use volslice::{Camera, FrameSpec, Image, Light, Method, Renderer, Scene};

const PRE: Classification = Classification::PreIntegrated;

fn reference(scene: &Scene, spec: &FrameSpec, classification: Classification) -> Image {
    ReferenceRenderer::with_options(ReferenceOptions {
        classification,
        ..ReferenceOptions::default()
    })
    .unwrap()
    .render_image(scene, spec)
    .unwrap()
}

/// The comparison format and the most accurate volume format the device filters.
fn formats(ctx: &GpuContext) -> (TargetFormat, VolumeFormat) {
    if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
        let f = comparison_format(ctx);
        let v = if f == TargetFormat::Rgba32Float {
            VolumeFormat::R32Float
        } else {
            VolumeFormat::R16Float
        };
        (f, v)
    } else {
        (TargetFormat::Rgba16Float, VolumeFormat::R16Float)
    }
}

/// Scenes with sharp and smooth transfer functions, shaded and not.
fn scenes() -> Vec<(&'static str, Scene)> {
    vec![
        (
            "sphere",
            phantom_scene(Phantom::Sphere, 32, Camera::default()),
        ),
        // u8 data for shading, as tests/raycast.rs shades: on GL the R16Float volume then
        // holds it within 2^-12, so gradients where the field is flat are not half-float noise.
        (
            "sphere u8 lit",
            Scene::new(
                Phantom::Sphere.volume_u8(32).unwrap(),
                Phantom::Sphere.transfer_function_u8(32).unwrap(),
            )
            .with_light(Some(Light::default())),
        ),
        ("ct", phantom_scene(Phantom::Ct, 32, Camera::default())),
        (
            "marschner-lobb",
            phantom_scene(Phantom::MarschnerLobb, 32, Camera::default()),
        ),
    ]
}

fn raycast_matches_the_preintegrated_reference(b: &Backend) {
    let (format, volume) = formats(&b.ctx);
    let tol = tolerance(Method::Raycast, format, Metric::AgainstReference);
    let mut rc = RaycastRenderer::new(
        &b.ctx,
        RaycastOptions {
            classification: PRE,
            volume_format: Some(volume),
            ..RaycastOptions::reference(format)
        },
    )
    .unwrap();
    for (name, scene) in scenes() {
        for (view, cam) in cameras(scene.volume().bounding_radius())
            .into_iter()
            .step_by(2)
        {
            let scene = scene.clone().with_camera(cam);
            let spec = FrameSpec::new(24, 24).with_sample_distance(1.5);
            let want = reference(&scene, &spec, PRE);
            let got = rc.render(&scene, &spec).unwrap().image;
            let d = common::diff(&got, &want);
            note!(
                "{} {name} {view}: max {:.2e} mean {:.1e} (tolerance {:.0e})",
                b.name,
                d.max,
                d.mean,
                tol.max
            );
            assert!(
                want.pixels().iter().any(|p| p[3] > 0.05),
                "{name} {view}: empty"
            );
            assert!(
                d.max <= tol.max,
                "{name} {view}: {} at {} ({})",
                d.max,
                d.at,
                tol.reason
            );
        }
    }
}

fn raycast_skipping_changes_no_pixel(b: &Backend) {
    let (format, volume) = formats(&b.ctx);
    let rounding = tolerance(Method::Raycast, format, Metric::Rounding);
    let opts = |skip| RaycastOptions {
        classification: PRE,
        volume_format: Some(volume),
        empty_space_skipping: skip,
        ..RaycastOptions::reference(format)
    };
    let mut off = RaycastRenderer::new(&b.ctx, opts(false)).unwrap();
    let mut on = RaycastRenderer::new(&b.ctx, opts(true)).unwrap();
    let mut scene = phantom_scene(Phantom::Ct, 48, Camera::default());
    scene.set_transfer_function(volslice::measure::sweep::bone_only().unwrap());
    for (view, cam) in cameras(scene.volume().bounding_radius()) {
        let scene = scene.clone().with_camera(cam);
        for h in [0.5, 2.0, 5.0] {
            let spec = FrameSpec::new(32, 32).with_sample_distance(h);
            let a = off.render(&scene, &spec).unwrap().image;
            let c = on.render(&scene, &spec).unwrap().image;
            let d = common::diff(&a, &c);
            assert!(a.pixels().iter().any(|p| p[3] > 0.05), "{view}: empty");
            assert!(d.max <= rounding.max, "{view} h={h}: {} at {}", d.max, d.at);
        }
    }
}

/// The claim on the CPU: against the post-classified reference at a fine step (0.02
/// voxels), on the CT phantom under a narrow opaque band, the pre-integrated reference at 4x
/// the step of the post-classified one is at least as close. Measured at 32^3 (RMSE of
/// premultiplied RGB): post 8.1e-2 at 0.5, pre-integrated 6.6e-2 at 2; post 4.1e-2 at 0.25,
/// pre-integrated 3.1e-2 at 1.
fn preintegration_follows_the_data_not_the_transfer_function() {
    let mut scene = phantom_scene(Phantom::Ct, 32, Camera::orbit(30.0, 20.0));
    scene.set_transfer_function(volslice::measure::sweep::narrow_band().unwrap());
    let spec = |h| FrameSpec::new(48, 48).with_sample_distance(h);
    let fine = reference(&scene, &spec(0.02), Classification::PostClassified);
    let rmse = |img: &Image| {
        volslice::measure::metrics::compare_all(img, &fine)
            .unwrap()
            .rmse_color
    };
    for h in [0.25, 0.5] {
        let post = rmse(&reference(&scene, &spec(h), Classification::PostClassified));
        let pre = rmse(&reference(&scene, &spec(4.0 * h), PRE));
        note!(
            "RMSE: post {post:.2e} at {h}, pre-integrated {pre:.2e} at {}",
            4.0 * h
        );
        assert!(pre <= post, "h {h}: pre {pre} post {post}");
    }
}

/// View-aligned slicing, post-classified and pre-integrated, each against the CPU reference
/// with the same classification at the same step.
fn view_aligned_matches_the_preintegrated_reference(b: &Backend) {
    let (format, volume) = formats(&b.ctx);
    let slicer = |classification| {
        ViewAlignedRenderer::new(
            &b.ctx,
            ViewAlignedOptions {
                format: format.into(),
                volume_format: Some(volume),
                empty_space_skipping: false,
                early_termination: None,
                classification,
                ..ViewAlignedOptions::default()
            },
        )
        .unwrap()
    };
    let mut pre = slicer(PRE);
    let mut post = slicer(Classification::PostClassified);
    let floor = tolerance(Method::Raycast, format, Metric::AgainstReference);
    for (name, scene) in scenes() {
        for (view, cam) in cameras(scene.volume().bounding_radius()) {
            let scene = scene.clone().with_camera(cam);
            for s in [0.5, 1.5] {
                let spec = FrameSpec::new(24, 24).with_sample_distance(s);
                let d_pre = common::diff(
                    &pre.render(&scene, &spec).unwrap().image,
                    &reference(&scene, &spec, PRE),
                );
                let d_post = common::diff(
                    &post.render(&scene, &spec).unwrap().image,
                    &reference(&scene, &spec, Classification::PostClassified),
                );
                note!(
                    "{} {name} {view} s={s}: pre max {:.2e} mean {:.1e}; post max {:.2e} mean {:.1e}",
                    b.name,
                    d_pre.max,
                    d_pre.mean,
                    d_post.max,
                    d_post.mean
                );
                // The slicer's planes and the reference's segment midpoints are different
                // lattices except head-on at a step that divides the box; both
                // classifications differ from their reference by that, and pre-integration
                // less (measured: max at most 1.4x post's, over these views and scenes, means
                // at most 1.1x; where the lattices coincide, the table's resolution, at most
                // 1.2e-3, under the ray caster's bound).
                let max = (2.0 * d_post.max).max(floor.max);
                let mean = 1.25 * d_post.mean + 1e-4;
                assert!(
                    d_pre.max <= max && d_pre.mean <= mean,
                    "{name} {view} s={s}: pre-integrated max {} mean {} against post-classified \
                     max {} mean {}",
                    d_pre.max,
                    d_pre.mean,
                    d_post.max,
                    d_post.mean
                );
            }
        }
    }
}

/// Skipping changes no pixel of a pre-integrated slicer beyond rounding, at every view and at
/// slabs shorter and longer than a brick (the occupancy then reaches farther).
fn slicer_skipping_changes_no_pixel(b: &Backend) {
    let ctx = &b.ctx;
    let mut scene = phantom_scene(Phantom::Ct, 48, Camera::default());
    scene.set_transfer_function(volslice::measure::sweep::bone_only().unwrap());
    for method in [Method::ViewAligned] {
        let path = TargetFormat::Rgba32Float.composite_path(ctx);
        let per_pass = volslice::gpu::composite::default_slices_per_pass(method, path, true);
        let config = |skip| {
            MethodConfig::default_for(method)
                .with_format(TargetFormat::Rgba32Float)
                .with_early_termination(None)
                .with_empty_space_skipping(skip)
                .with_slices_per_pass(Some(per_pass))
                .with_classification(PRE)
        };
        let mut off = config(false).renderer(Some(ctx)).unwrap();
        let mut on = config(true).renderer(Some(ctx)).unwrap();
        for (view, cam) in cameras(scene.volume().bounding_radius()) {
            let scene = scene.clone().with_camera(cam);
            for h in [0.5, 2.0, 9.0] {
                let spec = FrameSpec::new(32, 32).with_sample_distance(h);
                let a = off.render(&scene, &spec).unwrap().image;
                let c = on.render(&scene, &spec).unwrap().image;
                let d = common::diff(&a, &c);
                assert!(a.pixels().iter().any(|p| p[3] > 0.05), "{view}: empty");
                // Rounding only: the same planes and samples, leaps over zero slabs.
                assert!(
                    d.max <= 1e-6,
                    "{method:?} {view} h={h}: {} at {}",
                    d.max,
                    d.at
                );
            }
        }
    }
}

fn main() -> std::process::ExitCode {
    harness::run(vec![
        gpu!(raycast_matches_the_preintegrated_reference),
        gpu!(raycast_skipping_changes_no_pixel),
        gpu!(view_aligned_matches_the_preintegrated_reference),
        gpu!(slicer_skipping_changes_no_pixel),
        cpu!(preintegration_follows_the_data_not_the_transfer_function),
    ])
}
