//! Precision by default: at the options a user gets without flags, every GPU method converges
//! on a real MRI head (oriented, cut at its faces) at oblique anatomical and axis views on every
//! backend, early termination costs nothing measurable at any step, the lecture's sampling-rate
//! claims show for the textbook slice placement, and compositing several slices per fragment
//! (the path where the device cannot blend rgba32float) changes nothing but rounding.
//!
//! PSNR is over premultiplied RGBA against the f64 reference at the finest step
//! (`Metrics::psnr_rgba`). Run with `--nocapture` for the tables. The references on the head
//! are rendered once per binary and shared by the backends' trials.

use crate::common::fixtures::{mri_head, MRI_HEAD};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::Renderers;

use std::sync::{Arc, OnceLock};

use volslice::methods::axis_aligned::{AxisAlignedOptions, SliceSpacing};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Scene, View};

fn voxel(scene: &Scene) -> f64 {
    scene.volume().spacing().min_element()
}

fn psnr(img: &volslice::Image, reference: &volslice::Image) -> f64 {
    volslice::measure::metrics::compare_all(img, reference)
        .expect("same size")
        .psnr_rgba()
}

/// The least PSNR every GPU method must reach at 0.1 voxel with the default options on the
/// head (the acceptance: 85 dB on Vulkan, 80 dB on GL). Vulkan blends rgba32float in
/// hardware; GL composites it in the shader (two f32 images, "over" in f32). Measured with
/// exact end pieces and termination following the step: 93-98 dB on both, the ray caster 128
/// dB (its samples at 0.1 voxel are the reference's own).
fn floor_db(backend: &str) -> f64 {
    if backend == "gl" {
        80.0
    } else {
        85.0
    }
}

/// The head at oblique views: one anatomical (anterior, the default for an oriented volume),
/// two of the world axes (60/30 crosses the axis-aligned stack's sides most obliquely). Its data
/// touches four of its six box faces, so rays enter and leave through tissue.
const HEAD_VIEWS: [(&str, View, f64, f64); 3] = [
    ("anterior 33/12", View::Auto, 33.0, 12.0),
    ("axes 60/30", View::Axes, 60.0, 30.0),
    ("axes -40/25", View::Axes, -40.0, 25.0),
];

/// A rendered reference: the view's index, the step's bits, the scene and its image.
type HeadReference = (usize, u64, &'static (Scene, volslice::Image));

/// The head at `HEAD_VIEWS[i]` and its f64 reference at `step` voxels, rendered once per
/// binary and shared by the backends' trials.
fn head_reference(i: usize, step: f64) -> &'static (Scene, volslice::Image) {
    static REFS: OnceLock<std::sync::Mutex<Vec<HeadReference>>> = OnceLock::new();
    let refs = REFS.get_or_init(Default::default);
    let mut refs = refs.lock().unwrap();
    if let Some(r) = refs.iter().find(|r| r.0 == i && r.1 == step.to_bits()) {
        return r.2;
    }
    let (_, view, az, el) = HEAD_VIEWS[i];
    let scene = mri_head(Camera::orbit(az, el).with_view(view));
    let spec = FrameSpec::new(128, 128).with_sample_distance(step * voxel(&scene));
    let reference = ReferenceRenderer::new()
        .render_image(&scene, &spec)
        .unwrap();
    let r: &'static _ = Box::leak(Box::new((scene, reference)));
    refs.push((i, step.to_bits(), r));
    r
}

/// PSNR of each GPU method at its defaults (and `config`'s changes) at `steps` voxels against
/// the reference at `reference_step`, on the head at view `i`; with the frames' resolved
/// summary. The renderer is `config`'s in `kept` (built the first time: the trials keep one
/// per configuration across the views, as its first frame compiles its pipelines).
fn head_psnr(
    ctx: &volslice::gpu::GpuContext,
    kept: &mut Renderers,
    config: MethodConfig,
    i: usize,
    steps: &[f64],
    reference_step: f64,
) -> (Vec<f64>, String, String) {
    let (scene, reference) = head_reference(i, reference_step);
    let r = kept.get(config, || config.renderer(Some(ctx)).unwrap());
    let mut row = Vec::new();
    let (mut label, mut resolved) = (String::new(), String::new());
    for &s in steps {
        let spec = FrameSpec::new(128, 128).with_sample_distance(s * voxel(scene));
        let frame = r.render(scene, &spec).unwrap();
        label = frame.stats.format_label();
        resolved = frame.stats.resolved_summary();
        row.push(psnr(&frame.image, reference));
    }
    (row, label, resolved)
}

const GPU_METHODS: [Method; 3] = [Method::AxisAligned, Method::ViewAligned, Method::Raycast];

/// At the defaults, every GPU method's PSNR on the real head rises from 1 to 0.5, 0.25 and 0.1
/// voxel at every view of `HEAD_VIEWS` and reaches the backend's floor at 0.1 voxel (against
/// the reference at 0.1 voxel), and axis-aligned slicing at 60/30 is within 3 dB of
/// view-aligned slicing at 0.25 and 0.1 voxel (it was 13-14 dB below before its end pieces
/// were exact and its slices h cos apart).
fn every_method_converges_at_the_defaults_on_a_real_head(backend: &Backend) {
    let steps = [1.0, 0.5, 0.25, 0.1];
    let (backend, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    for (i, (view, ..)) in HEAD_VIEWS.iter().enumerate() {
        let mut rows = Vec::new();
        for method in GPU_METHODS {
            let config = MethodConfig::default_for(method);
            let (row, label, resolved) = head_psnr(ctx, &mut kept, config, i, &steps, 0.1);
            note!(
                "{backend} {view} {} ({label}): {} ({resolved})",
                method.name(),
                row.iter()
                    .zip(steps)
                    .map(|(p, s)| format!("{s} vox {p:.1} dB"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            assert!(
                label.starts_with("rgba32float"),
                "{backend} {}: the default format resolved to {label}",
                method.name()
            );
            for w in row.windows(2) {
                assert!(
                    w[1] > w[0],
                    "{backend} {view} {}: PSNR must rise as the step shrinks: {row:?}",
                    method.name()
                );
            }
            let last = row[row.len() - 1];
            assert!(
                last >= floor_db(backend),
                "{backend} {view} {}: {last:.1} dB at 0.1 voxel, below {} dB",
                method.name(),
                floor_db(backend)
            );
            rows.push(row);
        }
        if *view == "axes 60/30" {
            for k in [2, 3] {
                assert!(
                    rows[0][k] >= rows[1][k] - 3.0,
                    "{backend} {view}: axis-aligned {:.1} dB against view-aligned {:.1} dB at \
                     {} voxel",
                    rows[0][k],
                    rows[1][k],
                    steps[k]
                );
            }
        }
    }
}

/// Second order on data that touches the box: from 0.5 to 0.25 and 0.125 voxel each halving
/// gains at least 5 dB for every GPU method at its defaults (6 dB is the midpoint rule's
/// second order; a first-order error at the faces gained 3 dB), against the reference at
/// 1/16 voxel; and early termination's default (`auto`: 1 - T follows the square of the
/// step) costs at most 0.5 dB against none at every one of those steps.
fn halvings_gain_and_termination_costs_nothing_measurable(backend: &Backend) {
    let steps = [0.5, 0.25, 0.125];
    let (backend, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    for i in [0, 1] {
        let view = HEAD_VIEWS[i].0;
        for method in GPU_METHODS {
            let config = MethodConfig::default_for(method);
            let (auto, _, resolved) = head_psnr(ctx, &mut kept, config, i, &steps, 0.0625);
            let off = head_psnr(
                ctx,
                &mut kept,
                config.with_early_termination(volslice::scene::optics::Termination::Off),
                i,
                &steps,
                0.0625,
            )
            .0;
            note!(
                "{backend} {view} {}: {auto:.1?} dB at {steps:?} voxel ({resolved}); \
                 termination off {off:.1?}",
                method.name()
            );
            for w in auto.windows(2) {
                assert!(
                    w[1] >= w[0] + 5.0,
                    "{backend} {view} {}: a halving gained {:.1} dB: {auto:?}",
                    method.name(),
                    w[1] - w[0]
                );
            }
            for (a, o) in auto.iter().zip(&off) {
                assert!(
                    a >= &(o - 0.5),
                    "{backend} {view} {}: termination auto {a:.2} dB against off {o:.2} dB",
                    method.name()
                );
            }
        }
    }
}

/// The lecture: axis-aligned stacks sample a ray at the slice spacing only head-on; at 45
/// degrees the samples along a ray are sqrt(2) further apart, so the error grows. View-aligned
/// planes keep the spacing at every angle, so its error changes less. That holds for the
/// textbook placement (`SliceSpacing::AlongAxis`, slices the sample distance apart along the
/// axis); the default places them `h cos` apart, so that rays sample `h` apart at every angle,
/// and axis-aligned slicing then loses no more than view-aligned slicing does. At the default
/// sample distance and options otherwise, on the MRI head (whose 2 x 2 x 3 mm voxels make 0
/// and 45 degrees about the y axis cross the same two in-plane axes).
fn the_lecture_sampling_claims_show_along_the_axis(backend: &Backend) {
    static SCENES: OnceLock<Vec<(Scene, volslice::Image)>> = OnceLock::new();
    let spec = FrameSpec::new(128, 128);
    let scenes = SCENES.get_or_init(|| {
        [0.0, 45.0]
            .into_iter()
            .map(|az| {
                let scene = mri_head(Camera::orbit(az, 0.0));
                let fine = spec.with_sample_distance(0.1 * voxel(&scene));
                let reference = ReferenceRenderer::new()
                    .render_image(&scene, &fine)
                    .unwrap();
                (scene, reference)
            })
            .collect()
    });
    let (backend, ctx) = (backend.name, &backend.ctx);
    let textbook = MethodConfig::AxisAligned(AxisAlignedOptions {
        slice_spacing: SliceSpacing::AlongAxis,
        ..AxisAlignedOptions::default()
    });
    let mut drop = Vec::new();
    for (label, config) in [
        ("axis along-axis", textbook),
        ("axis", MethodConfig::default_for(Method::AxisAligned)),
        ("view", MethodConfig::default_for(Method::ViewAligned)),
    ] {
        let mut r = config.renderer(Some(ctx)).unwrap();
        let p: Vec<f64> = scenes
            .iter()
            .map(|(sc, reference)| psnr(&r.render(sc, &spec).unwrap().image, reference))
            .collect();
        note!(
            "{backend} {label}: {:.1} dB at 0 degrees, {:.1} dB at 45 degrees",
            p[0],
            p[1]
        );
        drop.push(p[0] - p[1]);
    }
    let [textbook, axis, view] = [drop[0], drop[1], drop[2]];
    assert!(
        textbook > 0.0,
        "{backend}: axis-aligned along the axis must lose PSNR from 0 to 45 degrees (drop \
         {textbook:.2} dB)"
    );
    assert!(
        view < textbook,
        "{backend}: view-aligned must lose less than axis-aligned along the axis from 0 to 45 \
         degrees ({view:.2} dB against {textbook:.2} dB)"
    );
    assert!(
        axis < textbook && axis <= view + 1.0,
        "{backend}: at the default spacing axis-aligned must lose less than along the axis and \
         at most 1 dB more than view-aligned ({axis:.2} dB; along the axis {textbook:.2}, view \
         {view:.2})"
    );
}

/// Compositing k slices per fragment uses the same sample points, slab lengths and order as
/// one fragment per slice; what moves is where the running image is rounded, and how the
/// in-slice position is rounded: one fragment per slice evaluates its slice's map of the pixel
/// centre (the bound below dates from when it interpolated the position over a polygon whose
/// vertices the rasteriser snaps to 1/256 pixel), a run of slices intersects the pixel's ray
/// with each plane. On the CT phantom (opaque bone, faint tissue), orthographic,
/// perspective and from inside the volume, at 7 slices per pass (passes that end mid-run) and
/// at the default, against 1 (textbook):
/// - unshaded, every pixel within 5e-5 per channel: a 1/512-pixel shift moves a sample by
///   1.3e-3 voxel on this 48x40 view of 32^3 voxels, and the phantom's steepest ramp turns
///   that into ~1e-5 per slice (measured: at most 1.9e-5 on lavapipe and llvmpipe);
/// - shaded, the mean within 1e-6 and every pixel within 2e-3: the headlight switches shading
///   off below a gradient threshold, a discontinuity that those shifts can cross at a single
///   sample (measured: one pixel at 2.0e-4, the next at 2.9e-5).
fn runs_of_slices_per_fragment_change_only_rounding(backend: &Backend) {
    let p = Phantom::Ct;
    let volume = Arc::new(p.volume(32).unwrap());
    // One transfer function for every scene: its clones share a version, so a kept renderer
    // keeps what it derived from it (the pre-integration table of a view, a second or so on
    // the CPU, is rebuilt only where the view changes the slab lengths).
    let tf = p.transfer_function();
    let cameras = [
        ("ortho", Camera::orbit(30.0, 20.0)),
        (
            "perspective",
            Camera::orbit(-50.0, 35.0).with_perspective(40.0),
        ),
        (
            "inside",
            Camera::orbit(10.0, 5.0)
                .with_perspective(60.0)
                .with_distance(0.3),
        ),
    ];
    let spec = FrameSpec::new(48, 40);
    let (backend, ctx) = (backend.name, &backend.ctx);
    // One renderer per method and run length, kept across the views and shading (a renderer's
    // first frame compiles its pipelines, most of a second on the CPU drivers).
    let mut kept = Renderers::default();
    for method in [Method::AxisAligned, Method::ViewAligned] {
        for (name, cam) in &cameras {
            for shaded in [false, true] {
                let scene = Scene::new(volume.clone(), tf.clone())
                    .with_camera(*cam)
                    .with_light(shaded.then(volslice::Light::default));
                let mut image = |k: Option<u32>| {
                    // Rounding alone: culling's bounded error (tests/rendering/skipping.rs) would move
                    // with the check points, which depend on the run length.
                    let config = MethodConfig::default_for(method)
                        .with_slices_per_pass(k)
                        .with_early_termination(None);
                    kept.get(config, || config.renderer(Some(ctx)).unwrap())
                        .render(&scene, &spec)
                        .unwrap()
                };
                let one = image(Some(1));
                let what = format!(
                    "{backend} {} {name}{}",
                    method.name(),
                    if shaded { " shaded" } else { "" }
                );
                assert!(
                    one.image.pixels().iter().any(|px| px[3] > 0.5),
                    "{what}: the scene shows nothing"
                );
                for k in [Some(7), None] {
                    let other = image(k);
                    let d = crate::common::diff(&one.image, &other.image);
                    note!(
                        "{what}: {} vs 1 slice per pass ({}, {} passes): max {:.2e}, mean {:.2e}",
                        k.map_or("default".into(), |k| k.to_string()),
                        other.stats.format_label(),
                        other.stats.passes.unwrap_or(0),
                        d.max,
                        d.mean
                    );
                    let (max, mean) = if shaded { (2e-3, 1e-6) } else { (5e-5, 1e-6) };
                    assert!(
                        d.max <= max && d.mean <= mean,
                        "{what}: {k:?} slices per pass differ by {} (mean {}) at pixel {}",
                        d.max,
                        d.mean,
                        d.at
                    );
                }
            }
        }
    }
}

/// The footprint each pass rasterises must cover every pixel whose ray meets the box (else a
/// pass would leave pixels out, and under shader compositing the two images would disagree
/// there). Checked pixel by pixel against the f64 ray-box test at 64x48, for orthographic and
/// perspective views, an anisotropic box, a grazing view, and a camera close enough that a
/// corner lies before the near plane (the full-screen case).
fn the_pass_footprint_covers_every_ray_that_meets_the_box() {
    use volslice::gpu::composite::footprint;
    let volume = volslice::Volume::new(
        [24, 10, 17],
        [1.0, 2.5, 0.7],
        volslice::ScalarData::F32(vec![0.0; 24 * 10 * 17]),
    )
    .unwrap();
    let scene_for = |cam: Camera| {
        Scene::new(
            Arc::new(volume.clone()),
            Phantom::Sphere.transfer_function(),
        )
        .with_camera(cam)
    };
    let (w, h) = (64u32, 48u32);
    for (name, cam) in [
        ("ortho", Camera::orbit(30.0, 20.0)),
        ("ortho grazing", Camera::orbit(90.0, 0.0)),
        (
            "perspective",
            Camera::orbit(-40.0, 60.0).with_perspective(50.0),
        ),
        (
            "perspective close",
            Camera::orbit(10.0, 5.0)
                .with_perspective(70.0)
                .with_distance(12.0),
        ),
    ] {
        let scene = scene_for(cam);
        let frame = scene.camera_frame(w, h).unwrap();
        let tris = footprint(&frame, scene.volume());
        assert!(tris.len() >= 3 && tris.len() % 3 == 0, "{name}: {tris:?}");
        let inside = |x: f64, y: f64| {
            tris.chunks(3).any(|t| {
                let p = |i: usize| (f64::from(t[i][0]), f64::from(t[i][1]));
                let (a, b, c) = (p(0), p(1), p(2));
                let cross = |(x0, y0): (f64, f64), (x1, y1): (f64, f64)| {
                    (x1 - x0) * (y - y0) - (y1 - y0) * (x - x0)
                };
                let (d0, d1, d2) = (cross(a, b), cross(b, c), cross(c, a));
                (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
            })
        };
        let mut hits = 0;
        for py in 0..h {
            for px in 0..w {
                let (cx, cy) = (f64::from(px) + 0.5, f64::from(py) + 0.5);
                let ray = frame.ray(cx, cy);
                let meets = volslice::methods::reference::ray_box(
                    &ray,
                    scene.volume().box_min(),
                    scene.volume().box_max(),
                )
                .is_some_and(|(t0, t1)| t1 > t0.max(0.0));
                if meets {
                    hits += 1;
                    let (nx, ny) = (2.0 * cx / f64::from(w) - 1.0, 1.0 - 2.0 * cy / f64::from(h));
                    assert!(
                        inside(nx, ny),
                        "{name}: pixel ({px}, {py}) meets the box outside the footprint"
                    );
                }
            }
        }
        assert!(hits > 0, "{name}: no pixel meets the box");
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(every_method_converges_at_the_defaults_on_a_real_head).needs_data(MRI_HEAD),
        gpu!(halvings_gain_and_termination_costs_nothing_measurable).needs_data(MRI_HEAD),
        gpu!(the_lecture_sampling_claims_show_along_the_axis).needs_data(MRI_HEAD),
        gpu!(runs_of_slices_per_fragment_change_only_rounding),
        cpu!(the_pass_footprint_covers_every_ray_that_meets_the_box),
    ]
}
