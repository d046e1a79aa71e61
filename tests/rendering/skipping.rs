//! Empty-space skipping and occlusion culling of both slicers against the same slicer with
//! them off: skipping changes no pixel beyond f32 rounding, culling no pixel by more than
//! `1 - threshold` per channel (the ray caster's early-termination bound). Every view of
//! `cameras`, on every backend present (hardware blending on Vulkan, shader compositing on GL).

use crate::common::fixtures::cameras;
use crate::common::harness::{gpu, note, Backend, Test};
use crate::common::Renderers;

use std::sync::Arc;

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::measure::sweep::bone_only;
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer, Compositing};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Light, Method, Renderer, Scene, TransferFunction};

/// What a slicer is switched to.
#[derive(Clone, Copy, Debug)]
struct Cull {
    skipping: bool,
    termination: Option<f32>,
    per_pass: Option<u32>,
    brick: Option<u32>,
}

const NONE: Cull = Cull {
    skipping: false,
    termination: None,
    per_pass: None,
    brick: None,
};

/// Renders with `c`; view-aligned slicing without an explicit run length takes the one it has
/// with skipping on, so that skipping on and off differ only in skipping.
fn render(
    kept: &mut Renderers,
    ctx: &GpuContext,
    method: Method,
    c: Cull,
    scene: &Scene,
    spec: &FrameSpec,
) -> Image {
    let format = TargetFormat::Rgba32Float.into();
    let c = match (method, c.per_pass) {
        (Method::ViewAligned, None) => Cull {
            per_pass: Some(volslice::gpu::composite::default_slices_per_pass(
                method,
                TargetFormat::Rgba32Float.composite_path(ctx),
                true,
                false,
            )),
            ..c
        },
        _ => c,
    };
    let make = || -> Box<dyn Renderer> {
        match method {
            Method::ViewAligned => Box::new(
                ViewAlignedRenderer::new(
                    ctx,
                    ViewAlignedOptions {
                        format,
                        slices_per_pass: c.per_pass,
                        empty_space_skipping: c.skipping,
                        early_termination: c.termination.into(),
                        brick_size: c.brick,
                        ..ViewAlignedOptions::default()
                    },
                )
                .unwrap(),
            ),
            _ => Box::new(
                AxisAlignedRenderer::new(
                    ctx,
                    AxisAlignedOptions {
                        format,
                        slices_per_pass: c.per_pass,
                        empty_space_skipping: c.skipping,
                        early_termination: c.termination.into(),
                        brick_size: c.brick,
                        ..AxisAlignedOptions::default()
                    },
                )
                .unwrap(),
            ),
        }
    };
    kept.get((method, c), make)
        .render(scene, spec)
        .unwrap()
        .image
}

fn max_diff(a: &Image, b: &Image) -> (f64, usize) {
    let d = crate::common::diff(a, b);
    (d.max, d.at)
}

/// The scenes: the CT phantom under its own transfer function and under bone only (most
/// bricks empty), and the sphere.
fn scenes(n: u32) -> Vec<(&'static str, Arc<volslice::Volume>, TransferFunction)> {
    let ct = Arc::new(Phantom::Ct.volume(n).unwrap());
    let sphere = Arc::new(Phantom::Sphere.volume(n).unwrap());
    vec![
        ("ct", ct.clone(), Phantom::Ct.transfer_function()),
        ("ct bone", ct, bone_only().unwrap()),
        ("sphere", sphere, Phantom::Sphere.transfer_function()),
    ]
}

/// Skipping on against off, at equal compositing order (back to front and front to back),
/// one slice and several per pass, two brick sizes: the same samples with the empty ones left
/// out. With either on, a slicer draws passes (of one slice or more) whose fragments find
/// their samples along their pixel's ray, so which box covered a pixel cannot change them:
/// the image is the same bit for bit (bound 0, measured 0). Axis-aligned slicing with both
/// off where the hardware blends draws the textbook quads instead, a different program (they
/// interpolate their coordinates and clip at the near plane): that pair is left out here;
/// tests/rendering/precision.rs compares quads with passes.
fn skipping_changes_no_pixel(backend: &Backend) {
    let test = "skipping_changes_no_pixel";
    let (name, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    let spec = FrameSpec::new(40, 32).with_sample_distance(0.04);
    let mut worst = 0.0f64;
    for (label, volume, tf) in scenes(32) {
        let radius = volume.bounding_radius();
        // Shaded on one scene only: a shaded scene is a pipeline of its own, compiled once per
        // renderer (the compiles, not the frames, are this trial's time on the CPU drivers).
        let light = (label == "sphere").then(Light::default);
        for (view, cam) in cameras(radius) {
            let scene = Scene::new(volume.clone(), tf.clone())
                .with_camera(cam)
                .with_light(light);
            for method in [Method::ViewAligned, Method::AxisAligned] {
                for (termination, per_pass, brick) in [
                    (None, None, None),
                    (Some(1.0), Some(1), Some(4)),
                    (None, Some(8), Some(8)),
                ] {
                    let off = Cull {
                        termination,
                        per_pass,
                        brick,
                        ..NONE
                    };
                    let on = Cull {
                        skipping: true,
                        ..off
                    };
                    let quads = method == Method::AxisAligned
                        && termination.is_none()
                        && per_pass.is_none()
                        && ctx.has(wgpu::Features::FLOAT32_BLENDABLE);
                    if quads {
                        continue;
                    }
                    let a = render(&mut kept, ctx, method, off, &scene, &spec);
                    let b = render(&mut kept, ctx, method, on, &scene, &spec);
                    let (d, at) = max_diff(&a, &b);
                    worst = worst.max(d);
                    note!(
                        "{test}: {name}: {} {label} {view} per-pass {per_pass:?} brick {brick:?} \
                         front-to-back {}: max diff {d:.1e}",
                        method.name(),
                        termination.is_some()
                    );
                    // Quads of one slice (axis-aligned, hardware blending, one slice a unit)
                    // interpolate their coordinates across each box: rounding of positions.
                    let quads = method == Method::AxisAligned
                        && per_pass.is_none_or(|k| k == 1)
                        && ctx.has(wgpu::Features::FLOAT32_BLENDABLE);
                    let bound = if quads { 1e-4 } else { 0.0 };
                    assert!(
                        d <= bound,
                        "{name} {} {label} {view}: {d} at pixel {at}",
                        method.name()
                    );
                }
            }
        }
    }
    note!("{test}: {name}: largest difference {worst:.1e}");
}

/// Culling at T against the same front-to-back frame without it (threshold 1 keeps every
/// fragment: alpha never exceeds 1): every pixel within 1 - T per channel, and the error is
/// really made (the scene is opaque enough that some pixels stop).
fn culling_stays_within_its_bound(backend: &Backend) {
    let test = "culling_stays_within_its_bound";
    let (name, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    let spec = FrameSpec::new(40, 32).with_sample_distance(0.03);
    let volume = Arc::new(Phantom::Ct.volume(32).unwrap());
    let radius = volume.bounding_radius();
    // One transfer function (its clones share a version: a kept renderer keeps what it
    // derived from it).
    let tf = Phantom::Ct.transfer_function();
    let (mut stopped, mut changed) = (0usize, 0usize);
    for (view, cam) in cameras(radius) {
        let scene = Scene::new(volume.clone(), tf.clone()).with_camera(cam);
        for method in [Method::ViewAligned, Method::AxisAligned] {
            for skipping in [false, true] {
                let full = Cull {
                    skipping,
                    termination: Some(1.0),
                    ..NONE
                };
                // The full composite once for both thresholds (the same renderer, scene and
                // spec: the same image).
                let a = render(&mut kept, ctx, method, full, &scene, &spec);
                for t in [0.9f32, 0.99] {
                    let culled = Cull {
                        termination: Some(t),
                        ..full
                    };
                    let b = render(&mut kept, ctx, method, culled, &scene, &spec);
                    let (d, at) = max_diff(&a, &b);
                    let opaque = a.pixels().iter().filter(|p| p[3] >= t).count();
                    note!(
                        "{test}: {name}: {} T={t} {view} skipping {skipping}: max diff {d:.2e} \
                         (bound {:.0e}), {opaque} pixels reach T",
                        method.name(),
                        1.0 - t
                    );
                    assert!(
                        d <= f64::from(1.0 - t) + 1e-6,
                        "{name} {} {view}: {d} at {at}",
                        method.name()
                    );
                    stopped += opaque;
                    changed += usize::from(d > 1e-5);
                }
            }
        }
    }
    // Culling really happened: pixels reached the threshold and frames changed by more than
    // rounding (otherwise the bound above would hold trivially).
    assert!(
        stopped > 0 && changed > 0,
        "{name}: {stopped} opaque pixels, {changed} frames changed"
    );
}

/// The defaults (skipping and culling on, front to back) against both off (back to front):
/// within the culling bound at the default threshold plus the rounding of the other order.
fn defaults_match_the_full_composite(backend: &Backend) {
    let test = "defaults_match_the_full_composite";
    let (name, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    let spec = FrameSpec::new(40, 32).with_sample_distance(0.04);
    for (label, volume, tf) in scenes(32) {
        // The default threshold follows the step in voxels.
        let auto = volslice::scene::optics::Termination::Auto;
        let t = auto
            .threshold(0.04 / volume.min_spacing())
            .expect("auto terminates");
        let scene = Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 20.0));
        for method in [Method::ViewAligned, Method::AxisAligned] {
            let default = match method {
                Method::ViewAligned => {
                    let o = ViewAlignedOptions::default();
                    (o.empty_space_skipping, o.early_termination)
                }
                _ => {
                    let o = AxisAlignedOptions::default();
                    assert_eq!(o.order(), Compositing::FrontToBack);
                    (o.empty_space_skipping, o.early_termination)
                }
            };
            assert_eq!(default, (true, auto), "{}", method.name());
            let on = Cull {
                skipping: true,
                termination: Some(t),
                ..NONE
            };
            let a = render(&mut kept, ctx, method, NONE, &scene, &spec);
            let b = render(&mut kept, ctx, method, on, &scene, &spec);
            let (d, at) = max_diff(&a, &b);
            note!(
                "{test}: {name}: {} {label}: max diff {d:.2e}",
                method.name()
            );
            assert!(
                d <= f64::from(1.0 - t) + 1e-5,
                "{name} {label}: {d} at {at}"
            );
        }
    }
}

/// The GPU's fragment counts: where the device has pipeline statistics, a scene the transfer
/// function makes wholly transparent rasterises fragments for every slice without skipping and
/// none with it, and turning counting off stops the counts; where the device has none,
/// counting is refused and no count is reported. (On lavapipe the counts include fragments the
/// stencil rejects, so on small scenes of overlapping boxes skipping can count more than
/// drawing every slice; the sweep's sparse scene at 256^3 counts 5x fewer.)
fn fragment_counts_follow_skipping(backend: &Backend) {
    let test = "fragment_counts_follow_skipping";
    let (name, ctx) = (backend.name, &backend.ctx);
    let spec = FrameSpec::new(48, 40);
    let volume = Arc::new(Phantom::Ct.volume(32).unwrap());
    let (lo, hi) = volume.value_range();
    let clear = |value| volslice::ControlPoint {
        value,
        color: [1.0; 3],
        opacity: 0.0,
    };
    let tf = TransferFunction::new(vec![clear(lo), clear(hi)], None).unwrap();
    let scene = Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 20.0));
    let can = ctx.has(wgpu::Features::PIPELINE_STATISTICS_QUERY);
    for method in [Method::ViewAligned, Method::AxisAligned] {
        let count = |skipping: bool| {
            // The same runs with and without (view-aligned takes longer ones with skipping).
            let per_pass = (method == Method::ViewAligned).then_some(64);
            let mut r = volslice::methods::MethodConfig::default_for(method)
                .with_early_termination(None)
                .with_empty_space_skipping(skipping)
                .with_slices_per_pass(per_pass)
                .renderer(Some(ctx))
                .unwrap();
            assert_eq!(r.set_fragment_counting(true), can, "{name}");
            let counted = r.render(&scene, &spec).unwrap().stats.fragments;
            r.set_fragment_counting(false);
            let after = r.render(&scene, &spec).unwrap().stats.fragments;
            assert_eq!(after, None, "{name}: counted after counting stopped");
            counted
        };
        let (plain, skipped) = (count(false), count(true));
        note!(
            "{test}: {name}: {}: fragments plain {plain:?}, with skipping {skipped:?}",
            method.name()
        );
        match (plain, skipped) {
            (Some(p), Some(s)) => assert!(p > 0 && s == 0, "{name} {}: {s} of {p}", method.name()),
            (None, None) => assert!(!can, "{name}: no count on a device that counts"),
            _ => panic!("{name}: counted once only: {plain:?} {skipped:?}"),
        }
    }
}

/// Options out of range are refused with the option's name.
fn bad_options_are_refused(backend: &Backend) {
    let ctx = &backend.ctx;
    for t in [0.0f32, -0.5, 1.5, f32::NAN] {
        let e = ViewAlignedRenderer::new(
            ctx,
            ViewAlignedOptions {
                early_termination: volslice::scene::optics::Termination::At(t),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("early-termination"), "{e}");
    }
    let e = AxisAlignedRenderer::new(
        ctx,
        AxisAlignedOptions {
            brick_size: Some(0),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("skip-brick-size"), "{e}");
    let e = AxisAlignedRenderer::new(
        ctx,
        AxisAlignedOptions {
            compositing: Compositing::BackToFront,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("early termination"), "{e}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(skipping_changes_no_pixel),
        gpu!(culling_stays_within_its_bound),
        gpu!(defaults_match_the_full_composite),
        gpu!(fragment_counts_follow_skipping),
        gpu!(bad_options_are_refused),
    ]
}
