//! Axis-aligned slicing against the f64 CPU reference, on every backend present.
//!
//! Each test composites into `tolerance::comparison_format`: rgba32float on Vulkan (lavapipe),
//! rgba16float on GL (llvmpipe, which cannot blend rgba32float). Errors are the largest absolute difference over all channels of all
//! pixels (premultiplied, so in units of full intensity), next to the mean.
//!
//! Early termination (occlusion culling, on by default) is off here: its bounded error
//! (1 - T per channel) is tested in tests/rendering/skipping.rs, and these bounds are rounding's.

use crate::common::fixtures::{phantom_scene, sphere_scene};
use crate::common::harness::{gpu, note, Backend, Test};
use crate::common::tolerance::{comparison_format, tolerance, Metric};
use crate::common::Renderers;

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::methods::axis_aligned::{
    Axis, AxisAlignedOptions, AxisAlignedRenderer, Compositing, OpacityCorrection, SliceSpacing,
    Stack,
};
use volslice::methods::reference::render_reference;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Method, Renderer, Scene};

/// Largest and mean absolute channel difference.
fn diff(a: &Image, b: &Image) -> (f64, f64) {
    let d = crate::common::diff(a, b);
    (d.max, d.mean)
}

fn render(ctx: &GpuContext, options: AxisAlignedOptions, scene: &Scene, spec: &FrameSpec) -> Image {
    render_kept(&mut Renderers::default(), ctx, options, scene, spec)
}

/// [`render`] with the renderer of `options` kept in `kept` (built the first time), for trials
/// that render several views with a few options: a renderer's first frame compiles its
/// pipelines (most of a second on the CPU drivers), its later frames take milliseconds.
fn render_kept(
    kept: &mut Renderers,
    ctx: &GpuContext,
    options: AxisAlignedOptions,
    scene: &Scene,
    spec: &FrameSpec,
) -> Image {
    let r = kept.get(options, || {
        Box::new(AxisAlignedRenderer::new(ctx, options).unwrap())
    });
    let f = r.render(scene, spec).unwrap();
    assert!(f.image.is_finite(), "NaN or infinite pixels");
    f.image
}

const SIZE: u32 = 48;

fn matches_reference_looking_down_an_axis(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    let opts = AxisAlignedOptions {
        format: format.into(),
        early_termination: volslice::scene::optics::Termination::Off,
        ..Default::default()
    };
    for light in [false, true] {
        // Azimuth 0, elevation 0: rays run along -z, the z stack faces them. With the
        // slice spacing equal to the reference's step, every slice sample is a reference
        // sample (same point, same segment length): the two-slice blend of two bilinear
        // layer samples is the trilinear field, so what differs is only f32 arithmetic,
        // the texture unit's 8-bit filter weights, the 4096-entry TF table and the
        // framebuffer.
        let scene = sphere_scene(32, Camera::orbit(0.0, 0.0), light);
        let spec = FrameSpec::new(SIZE, SIZE);
        let want = render_reference(&scene, &spec).unwrap();
        let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
        let got = r.render(&scene, &spec).unwrap();
        assert_eq!(r.last_stack(), Some(Axis::Z));
        assert_eq!(got.stats.slices, Some(64), "32 voxels at half a voxel");
        let (max, mean) = diff(&got.image, &want);
        note!("{name} 0 deg light={light}: max {max:.2e} mean {mean:.2e}");
        // Same sample points and segment lengths as the reference: only rounding (and the
        // shading's cancellation) is left; the table has the measurements.
        let bound = tolerance(
            Method::AxisAligned,
            format,
            Metric::AlongStackAxis { shaded: light },
        );
        bound.check(name, max);
    }
}

fn matches_reference_at_an_oblique_angle(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    let opts = AxisAlignedOptions {
        format: format.into(),
        early_termination: volslice::scene::optics::Termination::Off,
        ..Default::default()
    };
    let scene = sphere_scene(32, Camera::orbit(30.0, 20.0), false);
    let spec = FrameSpec::new(SIZE, SIZE);
    let want = render_reference(&scene, &spec).unwrap();
    let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
    let got = r.render(&scene, &spec).unwrap();
    assert_eq!(r.last_stack(), Some(Axis::Z));
    let (max, mean) = diff(&got.image, &want);
    note!("{name} oblique: max {max:.2e} mean {mean:.2e}");
    // At an angle the slices sample each ray 1/cos(theta) = 1.14 steps apart, on another
    // lattice than the reference's midpoints (the table has the measurements).
    let bound = tolerance(Method::AxisAligned, format, Metric::AgainstReference);
    bound.check(name, max);
}

fn a_fixed_view_holds_one_stack(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let opts = AxisAlignedOptions {
        format: TargetFormat::Rgba16Float.into(),
        early_termination: volslice::scene::optics::Termination::Off,
        ..Default::default()
    };
    let mut scene = sphere_scene(32, Camera::orbit(10.0, 5.0), false);
    let spec = FrameSpec::new(32, 32);
    let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
    let stack = r.stack_bytes(scene.volume());
    for _ in 0..3 {
        r.render(&scene, &spec).unwrap();
    }
    let held = r.resident_stacks();
    assert_eq!(held.len(), 1, "{name}: {held:?}");
    assert_eq!(held[0], (Axis::Z, stack));
    assert_eq!(
        r.volume_texture_bytes(),
        0,
        "the 3D texture is freed after the build"
    );
    let mem = r.gpu_memory_bytes();
    note!("{name}: one stack {stack} bytes, renderer holds {mem}");
    // One stack plus the TF table (64 KiB), the target and small buffers; a second stack
    // or the 3D texture would add another `stack`.
    assert!(
        mem >= stack && mem < stack + 96 * 1024,
        "{name}: {mem} vs stack {stack}"
    );

    // Turning to the x stack keeps the recently used z stack (two resident by default)...
    scene.camera = Camera::orbit(80.0, 5.0);
    r.render(&scene, &spec).unwrap();
    assert_eq!(r.last_stack(), Some(Axis::X));
    assert_eq!(r.resident_stacks().len(), 2);
    assert!(r.gpu_memory_bytes() >= 2 * stack);
    // ...and a third drops the least recently used.
    scene.camera = Camera::orbit(10.0, 80.0);
    r.render(&scene, &spec).unwrap();
    let axes: Vec<Axis> = r.resident_stacks().iter().map(|s| s.0).collect();
    assert_eq!(axes, vec![Axis::X, Axis::Y]);

    // A new volume releases every stack built from the old one.
    let scene2 = sphere_scene(16, Camera::orbit(10.0, 5.0), false);
    r.render(&scene2, &spec).unwrap();
    assert_eq!(
        r.resident_stacks(),
        vec![(Axis::Z, r.stack_bytes(scene2.volume()))]
    );
}

fn stacks_are_chosen_by_the_view_and_can_be_forced(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let spec = FrameSpec::new(32, 32);
    let mut r = AxisAlignedRenderer::new(ctx, AxisAlignedOptions::default()).unwrap();
    for (az, el, want) in [
        (0.0, 0.0, Axis::Z),
        (44.0, 0.0, Axis::Z),
        (46.0, 0.0, Axis::X),
        (180.0, 10.0, Axis::Z),
        (-90.0, 0.0, Axis::X),
        (0.0, 60.0, Axis::Y),
        (0.0, -90.0, Axis::Y),
    ] {
        let scene = sphere_scene(16, Camera::orbit(az, el), false);
        r.render(&scene, &spec).unwrap();
        assert_eq!(r.last_stack(), Some(want), "{name} az {az} el {el}");
    }
    // Forced stacks up to grazing: at 90 degrees every z slice is seen edge-on.
    let mut kept = Renderers::default();
    for az in [60.0, 85.0, 89.9, 90.0] {
        let scene = sphere_scene(16, Camera::orbit(az, 0.0), true);
        for correction in [OpacityCorrection::PerSlice, OpacityCorrection::PerFragment] {
            let opts = AxisAlignedOptions {
                stack: Stack::Z,
                opacity_correction: correction,
                early_termination: volslice::scene::optics::Termination::Off,
                ..Default::default()
            };
            let img = render_kept(&mut kept, ctx, opts, &scene, &spec);
            assert!(
                img.pixels().iter().all(|p| p[3] <= 1.0 + 1e-3),
                "{name} az {az}"
            );
        }
        let persp = sphere_scene(16, Camera::orbit(az, 0.0).with_perspective(40.0), true);
        let opts = AxisAlignedOptions {
            stack: Stack::Z,
            early_termination: volslice::scene::optics::Termination::Off,
            ..Default::default()
        };
        render_kept(&mut kept, ctx, opts, &persp, &spec);
    }
}

fn back_to_front_equals_front_to_back(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    let scene = sphere_scene(32, Camera::orbit(30.0, 20.0), true);
    let spec = FrameSpec::new(SIZE, SIZE);
    let mk = |compositing| AxisAlignedOptions {
        format: format.into(),
        compositing,
        early_termination: volslice::scene::optics::Termination::Off,
        ..Default::default()
    };
    let b2f = render(ctx, mk(Compositing::BackToFront), &scene, &spec);
    let f2b = render(ctx, mk(Compositing::FrontToBack), &scene, &spec);
    let (max, mean) = diff(&b2f, &f2b);
    note!("{name} b2f vs f2b: max {max:.2e} mean {mean:.2e}");
    let bound = tolerance(Method::AxisAligned, format, Metric::CompositingOrder);
    bound.check(name, max);
}

/// The slicing artifacts are post-classification's (the default, `auto`, pre-integrates
/// Marschner-Lobb: tests/rendering/preintegration.rs).
const POST: volslice::scene::classification::ClassificationChoice =
    volslice::scene::classification::ClassificationChoice::PostClassified;

fn interpolation_beats_nearest_layer_at_equal_slice_count(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    for (az, el) in [(0.0, 0.0), (30.0, 20.0)] {
        // Marschner-Lobb: a signal near the grid's Nyquist limit, where snapping a slice a
        // quarter voxel to its nearest layer shows (on the smooth ball the rgba16float
        // rounding on GL hides it).
        let p = Phantom::MarschnerLobb;
        let scene = phantom_scene(p, 32, Camera::orbit(az, el));
        let spec = FrameSpec::new(SIZE, SIZE);
        let want = render_reference(&scene, &spec).unwrap();
        let mk = |interpolation| AxisAlignedOptions {
            format: format.into(),
            interpolation,
            early_termination: volslice::scene::optics::Termination::Off,
            classification: POST,
            ..Default::default()
        };
        let on = diff(&render(ctx, mk(true), &scene, &spec), &want);
        let off = diff(&render(ctx, mk(false), &scene, &spec), &want);
        note!(
            "{name} az {az}: interpolation on max {:.2e} mean {:.2e}, off max {:.2e} mean {:.2e}",
            on.0,
            on.1,
            off.0,
            off.1
        );
        // Measured 2026-12, mean error on vs off: at 0 degrees 6.2e-7 vs 2.9e-3 on
        // lavapipe (on, the slices are the reference's samples) and 3.8e-4 vs 3.0e-3 on
        // llvmpipe GL (half floats); at 30/20 degrees 4.0e-3 vs 6.4e-3, the oblique
        // resampling error being common to both.
        let factor = if az == 0.0 { 5.0 } else { 1.3 };
        assert!(
            off.1 > factor * on.1,
            "{name} az {az}: on {on:?} off {off:?}"
        );
    }
}

/// (max, mean) error against the reference at the same step of the scene rendered with each
/// of two opacity corrections.
fn correction_errors(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    corrections: [OpacityCorrection; 2],
) -> [(f64, f64); 2] {
    let want = render_reference(scene, spec).unwrap();
    corrections.map(|opacity_correction| {
        let options = AxisAlignedOptions {
            format: comparison_format(ctx).into(),
            opacity_correction,
            early_termination: volslice::scene::optics::Termination::Off,
            ..Default::default()
        };
        diff(&render(ctx, options, scene, spec), &want)
    })
}

fn opacity_correction_removes_the_oblique_error(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    // 40 degrees off the z axis: rays cross slices 1/cos 40 = 1.31 times their spacing apart.
    let scene = sphere_scene(32, Camera::orbit(40.0, 0.0), false);
    let spec = FrameSpec::new(SIZE, SIZE);
    let [on, off] = correction_errors(
        ctx,
        &scene,
        &spec,
        [OpacityCorrection::Auto, OpacityCorrection::Off],
    );
    note!(
        "{name}: correction on max {:.2e} mean {:.2e}, off max {:.2e} mean {:.2e}",
        on.0,
        on.1,
        off.0,
        off.1
    );
    assert!(off.1 > 3.0 * on.1, "{name}: on {on:?} off {off:?}");
}

fn one_slice_per_layer(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let scene = sphere_scene(32, Camera::orbit(0.0, 0.0), false);
    let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0);
    let want = render_reference(&scene, &spec).unwrap();
    let opts = AxisAlignedOptions {
        format: comparison_format(ctx).into(),
        slice_spacing: SliceSpacing::Layers,
        early_termination: volslice::scene::optics::Termination::Off,
        ..Default::default()
    };
    let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
    let got = r.render(&scene, &FrameSpec::new(SIZE, SIZE)).unwrap();
    assert_eq!(got.stats.slices, Some(32));
    let (max, mean) = diff(&got.image, &want);
    note!("{name} layers vs reference at h = 1: max {max:.2e} mean {mean:.2e}");
    // Voxel-centre slices are the reference's samples at h = 1 looking down z; same bound as
    // the half-voxel case above.
    assert!(max < 4e-3, "{name}: {max}");
}

fn perspective_per_fragment_correction(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    // A wide field of view close to the box: rays at the image corners are up to ~40
    // degrees off the central ray, so one cosine per slice is wrong at the edges.
    let cam = Camera::orbit(20.0, 15.0)
        .with_perspective(70.0)
        .with_distance(40.0);
    let scene = sphere_scene(32, cam, false);
    let spec = FrameSpec::new(SIZE, SIZE);
    let [frag, slice] = correction_errors(
        ctx,
        &scene,
        &spec,
        [OpacityCorrection::PerFragment, OpacityCorrection::PerSlice],
    );
    note!(
        "{name} perspective: per fragment max {:.2e} mean {:.2e}, per slice max {:.2e} mean {:.2e}",
        frag.0,
        frag.1,
        slice.0,
        slice.1
    );
    assert!(frag.1 < slice.1, "{name}: {frag:?} vs {slice:?}");
}

fn popping_at_the_switching_angle(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    let opts = AxisAlignedOptions {
        format: format.into(),
        early_termination: volslice::scene::optics::Termination::Off,
        classification: POST,
        // The textbook placement, slices h apart along the axis, whose rays sample at another
        // rate on either side of the switch: the pop the lecture names (the default spacing
        // pops 1.7x less, tests/rendering/artifacts.rs).
        slice_spacing: SliceSpacing::AlongAxis,
        ..Default::default()
    };
    let p = Phantom::MarschnerLobb;
    let spec = FrameSpec::new(SIZE, SIZE);
    let frame = |az: f64| {
        let scene = phantom_scene(p, 32, Camera::orbit(az, 0.0));
        let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
        let img = r.render(&scene, &spec).unwrap().image;
        (
            img,
            r.last_stack(),
            render_reference(&scene, &spec).unwrap(),
        )
    };
    // Either side of the 45 degree switch between the z and x stacks.
    let (a, sa, ra) = frame(44.9);
    let (b, sb, rb) = frame(45.1);
    assert_eq!((sa, sb), (Some(Axis::Z), Some(Axis::X)));
    let pop = diff(&a, &b);
    let truth = diff(&ra, &rb);
    let err = diff(&a, &ra);
    note!(
        "{name}: pop between 44.9 and 45.1 deg max {:.2e} mean {:.2e}; reference moves max \
         {:.2e} mean {:.2e}; error at 44.9 max {:.2e} mean {:.2e}",
        pop.0,
        pop.1,
        truth.0,
        truth.1,
        err.0,
        err.1
    );
    // The pop is the two stacks' resampling errors, which differ: larger than what the
    // true image does over 0.2 degrees, bounded by the two errors together.
    assert!(pop.1 > 2.0 * truth.1, "{name}: {pop:?} vs {truth:?}");
    assert!(pop.0 <= 2.5 * err.0 + truth.0, "{name}: {pop:?} vs {err:?}");
}

fn crossfade_removes_the_pop(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = comparison_format(ctx);
    let p = Phantom::MarschnerLobb;
    let spec = FrameSpec::new(SIZE, SIZE);
    let frame = |az: f64, crossfade_deg| {
        let opts = AxisAlignedOptions {
            format: format.into(),
            crossfade_deg,
            early_termination: volslice::scene::optics::Termination::Off,
            classification: POST,
            // The textbook placement, slices h apart along the axis, whose rays sample at another
            // rate on either side of the switch: the pop the lecture names (the default spacing
            // pops 1.7x less, tests/rendering/artifacts.rs).
            slice_spacing: SliceSpacing::AlongAxis,
            ..Default::default()
        };
        let scene = phantom_scene(p, 32, Camera::orbit(az, 0.0));
        let mut r = AxisAlignedRenderer::new(ctx, opts).unwrap();
        let f = r.render(&scene, &spec).unwrap();
        assert!(f.image.is_finite());
        (
            f,
            r.resident_stacks().len(),
            render_reference(&scene, &spec).unwrap(),
        )
    };
    let (hard_a, _, ref_a) = frame(44.9, None);
    let (hard_b, _, ref_b) = frame(45.1, None);
    let truth = diff(&ref_a, &ref_b);
    let (soft_a, held, _) = frame(44.9, Some(10.0));
    let (soft_b, _, _) = frame(45.1, Some(10.0));
    assert_eq!(held, 2, "both stacks are drawn inside the band");
    assert_eq!(soft_a.stats.slices, Some(2 * hard_a.stats.slices.unwrap()));
    let hard = diff(&hard_a.image, &hard_b.image);
    let soft = diff(&soft_a.image, &soft_b.image);
    let err_hard = diff(&hard_a.image, &ref_a);
    let err_soft = diff(&soft_a.image, &ref_a);
    note!(
        "{name}: pop over 44.9..45.1 deg mean {:.2e} (max {:.2e}) without cross-fade, {:.2e} \
         ({:.2e}) with a 10 deg band; error vs reference at 44.9 mean {:.2e} vs {:.2e}",
        hard.1,
        hard.0,
        soft.1,
        soft.0,
        err_hard.1,
        err_soft.1
    );
    // The fade's weights move by 0.02 over the 0.2 degrees, so what is left of the pop is
    // about 2% of it plus the true change of the image. Measured 2026-12 (lavapipe and
    // llvmpipe alike): mean 4.1e-3 (max 0.12) without, 1.1e-3 (max 0.030) with, below the
    // reference's own change of 1.4e-3 over those 0.2 degrees; the error at 44.9 degrees
    // drops from 3.3e-3 to 2.6e-3 (the two stacks' errors partly cancel). Asserted: what is
    // left is within the reference's change plus a tenth of the pop, and under 0.3 of it.
    assert!(
        soft.1 < truth.1 + 0.1 * hard.1 && soft.1 < 0.3 * hard.1,
        "{name}: {soft:?} vs {hard:?} (reference {truth:?})"
    );
    // Outside the band the cross-fade changes nothing.
    let (plain, _, _) = frame(30.0, None);
    let (faded, held, _) = frame(30.0, Some(10.0));
    assert_eq!(held, 1);
    assert_eq!(diff(&plain.image, &faded.image).0, 0.0);
}

/// The end pieces: a box of constant extinction, anisotropic and filled to its faces, is
/// integrated exactly by any tiling of each ray's chord, so every way of drawing the slices
/// (quads, passes of several slices, along-axis spacing, perspective, the camera inside) must
/// match the reference, which is exact there, to rounding: a ray entering or leaving through a
/// face parallel to the stack axis between two slices gets its partial slab from the first or
/// last slice it meets. Before the end pieces, such rays took whole slabs (up to one slab's
/// opacity off, 0.03 here, on a band along the silhouette). Left out: rays whose chord is
/// shorter than the slabs are long along rays (at most sqrt(3) h), which may pass between two
/// slices' samples and meet none (a few pixels along the silhouette; view-aligned planes do
/// the same): measured up to one slab's opacity there, and counted.
fn a_constant_box_is_exact_from_every_view(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let dims = [24u32, 20, 14];
    let n = dims.iter().product::<u32>() as usize;
    let volume = std::sync::Arc::new(
        volslice::Volume::new(
            dims,
            [1.0, 1.5, 0.8],
            volslice::ScalarData::F32(vec![0.5; n]),
        )
        .unwrap(),
    );
    let opacity = 0.06;
    let point = |value| volslice::ControlPoint {
        value,
        color: [0.9, 0.6, 0.3],
        opacity,
    };
    let tf = volslice::TransferFunction::new(vec![point(0.0), point(1.0)], None).unwrap();
    // Extinction per world unit (the opacity is per smallest spacing, 0.8).
    let sigma = -(1.0f64 - opacity).ln() / 0.8;
    let cameras = [
        ("30/20", Camera::orbit(30.0, 20.0)),
        ("60/30", Camera::orbit(60.0, 30.0)),
        ("-40/-70", Camera::orbit(-40.0, -70.0)),
        (
            "perspective 20/35",
            Camera::orbit(20.0, 35.0).with_perspective(50.0),
        ),
        (
            "inside",
            Camera::orbit(10.0, 5.0)
                .with_perspective(70.0)
                .with_distance(3.0),
        ),
    ];
    let h = 0.7;
    let spec = FrameSpec::new(40, 36).with_sample_distance(h);
    let mut kept = Renderers::default();
    for (view, cam) in cameras {
        let scene = Scene::new(volume.clone(), tf.clone()).with_camera(cam);
        let want = render_reference(&scene, &spec).unwrap();
        // The reference's chord of each pixel, from its opacity.
        let long = |px: &[f32; 4]| -(1.0 - f64::from(px[3])).max(1e-12).ln() / sigma > 1.8 * h;
        for (what, spacing, per_pass) in [
            ("quads", SliceSpacing::SampleDistance, Some(1)),
            ("passes of 7", SliceSpacing::SampleDistance, Some(7)),
            ("along the axis", SliceSpacing::AlongAxis, None),
        ] {
            let opts = AxisAlignedOptions {
                format: TargetFormat::Rgba32Float.into(),
                early_termination: volslice::scene::optics::Termination::Off,
                classification: POST,
                slice_spacing: spacing,
                slices_per_pass: per_pass,
                ..Default::default()
            };
            let got = render_kept(&mut kept, ctx, opts, &scene, &spec);
            let (mut inner, mut short, mut shorts) = (0.0f64, 0.0f64, 0);
            for (g, w) in got.pixels().iter().zip(want.pixels()) {
                let d = (0..4)
                    .map(|k| f64::from((g[k] - w[k]).abs()))
                    .fold(0.0, f64::max);
                if long(w) {
                    inner = inner.max(d);
                } else if w[3] > 0.0 {
                    short = short.max(d);
                    shorts += 1;
                }
            }
            note!(
                "{name} {view} {what}: max {inner:.2e} where the chord is longer than 1.8 h; \
                 {shorts} pixels of shorter chords, max {short:.2e}"
            );
            // f32 ray setup and compositing of up to 60 slices, exact-length pieces: measured
            // at most 5.6e-6 on lavapipe and llvmpipe (perspective quads).
            assert!(inner < 1e-5, "{name} {view} {what}: max {inner:.2e}");
            // A chord shorter than a slab is at most one slab's opacity off.
            let slab = 1.0 - (-sigma * 1.8 * h).exp();
            assert!(
                short <= slab,
                "{name} {view} {what}: {short:.2e} > {slab:.2e}"
            );
        }
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(matches_reference_looking_down_an_axis),
        gpu!(matches_reference_at_an_oblique_angle),
        gpu!(a_fixed_view_holds_one_stack),
        gpu!(stacks_are_chosen_by_the_view_and_can_be_forced),
        gpu!(back_to_front_equals_front_to_back),
        gpu!(interpolation_beats_nearest_layer_at_equal_slice_count),
        gpu!(opacity_correction_removes_the_oblique_error),
        gpu!(one_slice_per_layer),
        gpu!(perspective_per_fragment_correction),
        gpu!(popping_at_the_switching_angle),
        gpu!(crossfade_removes_the_pop),
        gpu!(a_constant_box_is_exact_from_every_view),
    ]
}
