//! Measurements of every slicing artifact the lecture names, each against a reference rendered
//! in the same test: the f64 CPU integrator (`reference::render_reference`) at a fine step,
//! unless a test says otherwise.
//!
//! Each test prints its table (run with `--nocapture`), then asserts a bound or a trend whose
//! origin is written next to it. Everything runs into rgba32float with an r32float volume, on
//! each backend that blends and filters float32 (here Vulkan, lavapipe), so what is measured
//! is the method and not the framebuffer; the framebuffer test compares the three target
//! formats on purpose. A backend without float32 blending and
//! filtering (GL) has these trials ignored.
//!
//! Errors are in units of full intensity on premultiplied RGBA (`metrics::compare`): `rmse` is
//! over the RGB channels, `alpha` the signed or absolute error of accumulated opacity.

use crate::common::fixtures::phantom_scene;
use crate::common::harness::{gpu, note, Backend, Test};
use crate::common::Renderers;

use std::sync::Arc;

use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::measure::metrics::{compare, compare_all, Mask};
use volslice::methods::axis_aligned::{
    AxisAlignedOptions, AxisAlignedRenderer, OpacityCorrection, SliceSpacing, Stack,
};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::render_reference;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, ControlPoint, FrameSpec, Image, Renderer, Scene, TransferFunction};

const SIZE: u32 = 48;

/// The lecture's classification: each sample through the transfer function (the default,
/// `auto`, would pre-integrate some of these phantoms; tests/rendering/preintegration.rs measures that).
const POST: volslice::scene::classification::ClassificationChoice =
    volslice::scene::classification::ClassificationChoice::PostClassified;

/// What every measurement here needs: rgba32float blended by the hardware and r32float
/// volumes filtered (Vulkan on lavapipe has both, wgpu's GL backend neither).
fn float32_blending_and_filtering(ctx: &GpuContext) -> bool {
    TargetFormat::Rgba32Float.blendable(ctx) && ctx.has(wgpu::Features::FLOAT32_FILTERABLE)
}

/// The three GPU methods.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Gpu {
    Raycast,
    Axis,
    View,
}

impl Gpu {
    const ALL: [Gpu; 3] = [Gpu::Raycast, Gpu::Axis, Gpu::View];

    fn name(self) -> &'static str {
        match self {
            Gpu::Raycast => "raycast",
            Gpu::Axis => "axis",
            Gpu::View => "view",
        }
    }
}

/// A renderer of `m` into `format`, every optimisation that changes the image off (no early
/// termination), post-classified, defaults otherwise.
fn renderer(ctx: &GpuContext, m: Gpu, format: TargetFormat) -> Box<dyn Renderer> {
    match m {
        Gpu::Raycast => {
            let mut o = RaycastOptions::reference(format);
            o.volume_format = Some(VolumeFormat::R32Float);
            o.classification = POST;
            Box::new(RaycastRenderer::new(ctx, o).unwrap())
        }
        Gpu::Axis => Box::new(axis(
            ctx,
            AxisAlignedOptions {
                format: format.into(),
                // The artifacts of slicing itself: culling's bounded error (1 - T,
                // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                early_termination: volslice::scene::optics::Termination::Off,
                classification: POST,
                ..Default::default()
            },
        )),
        Gpu::View => Box::new(
            ViewAlignedRenderer::new(
                ctx,
                ViewAlignedOptions {
                    format: format.into(),
                    opacity_correction: OpacityCorrection::Auto,
                    volume_format: Some(VolumeFormat::R32Float),
                    // The lecture's method, one polygon and one blend per plane: what these
                    // artifacts (framebuffer precision above all) are measured for.
                    slices_per_pass: Some(1),
                    empty_space_skipping: false,
                    early_termination: volslice::scene::optics::Termination::Off,
                    brick_size: None,
                    classification: POST,
                    ..ViewAlignedOptions::default()
                },
            )
            .unwrap(),
        ),
    }
}

fn axis(ctx: &GpuContext, o: AxisAlignedOptions) -> AxisAlignedRenderer {
    AxisAlignedRenderer::new(ctx, o).unwrap()
}

fn render(r: &mut dyn Renderer, scene: &Scene, spec: &FrameSpec) -> Image {
    let img = r.render(scene, spec).unwrap().image;
    assert!(img.is_finite(), "{:?}: NaN or infinite pixels", r.method());
    img
}

/// Mean signed alpha error `got - want` over the pixels where `want` has alpha above 0.01.
fn alpha_bias(got: &Image, want: &Image) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (p, q) in got.pixels().iter().zip(want.pixels()) {
        if q[3] > 0.01 {
            sum += f64::from(p[3]) - f64::from(q[3]);
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// A table printed in one piece, so tests running in parallel do not interleave their rows.
struct Table(String);

impl Table {
    fn new(title: String) -> Table {
        Table(title + "\n")
    }
    fn row(&mut self, line: String) {
        self.0.push_str("  ");
        self.0.push_str(&line);
        self.0.push('\n');
    }
    fn print(&self) {
        note!("{}", self.0.trim_end());
    }
}

/// Convergence: for each method the error against a converged reference falls as the slices
/// or samples get denser.
fn convergence_with_sample_density(backend: &Backend) {
    let test = "convergence_with_sample_density";
    let ctx = &backend.ctx;
    let spec = |s: f64| FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
    let steps = [2.0, 1.0, 0.5, 0.25, 0.125];
    for (label, p, cam) in [
        (
            "sphere 30/20 ortho",
            Phantom::Sphere,
            Camera::orbit(30.0, 20.0),
        ),
        (
            "marschner-lobb 40/-25 persp 45",
            Phantom::MarschnerLobb,
            Camera::orbit(40.0, -25.0).with_perspective(45.0),
        ),
        // Data up to every face of the box: rays enter and leave through it, across the
        // axis-aligned stack's sides at 60/30.
        ("slab 60/30 ortho", Phantom::Slab, Camera::orbit(60.0, 30.0)),
    ] {
        let scene = phantom_scene(p, 32, cam);
        let fine = render_reference(&scene, &spec(1.0 / 32.0)).unwrap();
        let mut t = Table::new(format!(
            "{test}: {label}, 32^3, {SIZE}x{SIZE}: rgb rmse against the reference at h = 1/32"
        ));
        t.row(format!(
            "{:>8} {:>10} {:>10} {:>10} {:>10}",
            "s", "reference", "raycast", "axis", "view"
        ));
        let mut curves: Vec<(&str, Vec<f64>)> = vec![("reference", vec![])];
        curves.extend(Gpu::ALL.iter().map(|m| (m.name(), vec![])));
        let mut rs: Vec<_> = Gpu::ALL
            .iter()
            .map(|&m| renderer(ctx, m, TargetFormat::Rgba32Float))
            .collect();
        let mut floor = 0.0f64;
        for &s in &steps {
            let r = render_reference(&scene, &spec(s)).unwrap();
            curves[0].1.push(compare_all(&r, &fine).unwrap().rmse_color);
            for (i, rd) in rs.iter_mut().enumerate() {
                let img = render(rd.as_mut(), &scene, &spec(s));
                curves[i + 1]
                    .1
                    .push(compare_all(&img, &fine).unwrap().rmse_color);
                if Gpu::ALL[i] == Gpu::Raycast {
                    // Same sample placement as the reference: what is left is f32 arithmetic,
                    // the 4096-entry LUT and texture filtering, the noise of every GPU curve.
                    floor = floor.max(compare_all(&img, &r).unwrap().rmse_color);
                }
            }
            let row: Vec<String> = curves
                .iter()
                .map(|c| format!("{:>10.3e}", c.1[c.1.len() - 1]))
                .collect();
            t.row(format!("{s:>8} {}", row.join(" ")));
        }
        for (name, c) in &curves {
            let ratios: Vec<String> = c
                .windows(2)
                .map(|w| format!("{:.2}", w[0] / w[1]))
                .collect();
            t.row(format!(
                "{name}: error ratio per halving of s: {}; over all four: {:.0}",
                ratios.join(", "),
                c[0] / c[c.len() - 1]
            ));
        }
        t.row(format!(
            "GPU noise floor (raycast vs reference at equal h): {floor:.2e}"
        ));
        t.print();
        for (name, c) in &curves {
            for w in c.windows(2) {
                // Noise allowance: 5% of the previous error plus twice the GPU noise floor
                // (the ray caster's rmse against the CPU reference at the same step, measured
                // 2026-12 on lavapipe at most 4e-6 here): one halving of s cannot make a
                // method worse by more than its f32 rounding, which the floor measures.
                assert!(
                    w[1] <= 1.05 * w[0] + 2.0 * floor,
                    "{label} {name}: error rises from {:.3e} to {:.3e}: {c:?}",
                    w[0],
                    w[1]
                );
            }
            // Measured 2026-12 over the four halvings: reference, raycast and view fall
            // 150-310x (second order, the midpoint rule), axis 317x orthographic and 145x
            // under perspective (33x before its end pieces were exact: a ray entering through
            // a side face between two slices took a whole slab, first order); on the slab,
            // whose data fills the box, at 60/30: reference 364x, axis 331x, view 109x (its
            // partial slabs at the faces are sampled at the planes, not their midpoints). 20x
            // is below the slowest.
            assert!(
                c[0] > 20.0 * c[c.len() - 1],
                "{label} {name}: error falls too slowly: {c:?}"
            );
        }
    }
}

/// Inconsistent sampling rate of one axis-aligned stack as the view turns away from its
/// axis: error against the reference and the bias of accumulated opacity, with and without
/// opacity correction.
fn sampling_rate_of_one_stack_against_view_angle(backend: &Backend) {
    let test = "sampling_rate_of_one_stack_against_view_angle";
    let ctx = &backend.ctx;
    let volume = Arc::new(Phantom::Sphere.volume(32).unwrap());
    let s = 0.5;
    let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
    let mk = |c| {
        axis(
            ctx,
            AxisAlignedOptions {
                format: TargetFormat::Rgba32Float.into(),
                stack: Stack::Z,
                // The textbook placement, h apart along the axis: the sampling rate the
                // lecture calls inconsistent (the default spaces slices h apart along rays).
                slice_spacing: volslice::methods::axis_aligned::SliceSpacing::AlongAxis,
                opacity_correction: c,
                // The artifacts of slicing itself: culling's bounded error (1 - T,
                // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                early_termination: volslice::scene::optics::Termination::Off,
                classification: POST,
                ..Default::default()
            },
        )
    };
    let mut off = mk(OpacityCorrection::Off);
    let mut on = mk(OpacityCorrection::PerSlice);
    let mut t = Table::new(format!(
        "{test}: sphere 32^3, stack z forced, s = {s}, elevation 0, against the reference at h = 1/8; \
         bias = mean (alpha - reference alpha) where the reference alpha > 0.01"
    ));
    t.row(format!(
        "{:>6} {:>12} {:>12} {:>12} {:>12} {:>14}",
        "az", "rmse off", "bias off", "rmse on", "bias on", "1-cos(az)"
    ));
    let angles = [0.0, 10.0, 20.0, 30.0, 40.0, 45.0];
    let mut rows = vec![];
    for az in angles {
        let scene = Scene::new(volume.clone(), Phantom::Sphere.transfer_function())
            .with_camera(Camera::orbit(az, 0.0));
        let want = render_reference(
            &scene,
            &FrameSpec::new(SIZE, SIZE).with_sample_distance(0.125),
        )
        .unwrap();
        let a = render(&mut off, &scene, &spec);
        let b = render(&mut on, &scene, &spec);
        let row = [
            compare_all(&a, &want).unwrap().rmse_color,
            alpha_bias(&a, &want),
            compare_all(&b, &want).unwrap().rmse_color,
            alpha_bias(&b, &want),
        ];
        t.row(format!(
            "{az:>6} {:>12.3e} {:>12.3e} {:>12.3e} {:>12.3e} {:>14.3}",
            row[0],
            row[1],
            row[2],
            row[3],
            1.0 - f64::to_radians(az).cos()
        ));
        rows.push(row);
    }
    let last = rows[rows.len() - 1];
    let shrink_bias = last[1].abs() / last[3].abs().max(1e-6);
    let shrink_rmse = last[0] / last[2];
    t.row(format!(
        "at 45 deg, correction shrinks |bias| {shrink_bias:.0}x and rmse {shrink_rmse:.0}x"
    ));
    t.print();
    // Without correction every ray takes the opacity of s although it crosses s / cos(az) of
    // the volume per slice: the exponent is too small by the factor cos(az), so the error and
    // the (negative) bias grow monotonically with the angle and peak at 45 degrees, the
    // largest angle a stack is used at. Measured 2026-12 (lavapipe): bias -4.8e-5, -1.5e-3,
    // -5.8e-3, -1.4e-2, -2.6e-2, -3.5e-2; rmse 1.2e-4 .. 1.7e-2.
    for w in rows.windows(2) {
        assert!(w[1][0] > w[0][0] && w[1][1] < w[0][1], "{rows:?}");
    }
    // Corrected, the bias stays at the resampling level at every angle (measured |bias| at
    // most 8.3e-5, rmse at most 2.4e-4, at 45 degrees 5.7e-5 and 2.4e-4): 619x smaller
    // bias and 72x smaller rmse at 45 degrees. Asserted with a margin of 3x.
    assert!(shrink_bias > 200.0, "{rows:?}");
    assert!(shrink_rmse > 25.0, "{rows:?}");
    for r in &rows {
        assert!(r[3].abs() < 3e-4 && r[2] < 1e-3, "{rows:?}");
    }
}

/// Popping: the frame-to-frame change across the stack switch (azimuth 44.9 to 45.1
/// degrees) against the reference's own change over those 0.2 degrees.
fn popping_at_the_stack_switch(backend: &Backend) {
    let test = "popping_at_the_stack_switch";
    let ctx = &backend.ctx;
    let p = Phantom::MarschnerLobb;
    let volume = Arc::new(p.volume(32).unwrap());
    let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(0.5);
    let scene = |az: f64| {
        Scene::new(volume.clone(), p.transfer_function()).with_camera(Camera::orbit(az, 0.0))
    };
    let (a, b) = (scene(44.9), scene(45.1));
    let change = |x: &Image, y: &Image| {
        let m = compare_all(x, y).unwrap();
        (
            (3.0 * m.mean_abs_color + m.mean_abs_alpha) / 4.0,
            m.max_abs_color.max(m.max_abs_alpha),
        )
    };
    let ref_a = render_reference(&a, &spec).unwrap();
    let ref_b = render_reference(&b, &spec).unwrap();
    let truth = change(&ref_a, &ref_b);
    let mut t = Table::new(format!(
        "{test}: marschner-lobb 32^3, s = 0.5: change between azimuth 44.9 and 45.1 deg (mean abs, max abs over RGBA)"
    ));
    t.row(format!(
        "{:>22} {:>10} {:>10} {:>8}",
        "method", "mean", "max", "/ ref"
    ));
    t.row(format!(
        "{:>22} {:>10.3e} {:>10.3e} {:>8.2}",
        "reference", truth.0, truth.1, 1.0
    ));
    let mut pops = vec![];
    let mut methods: Vec<(String, Box<dyn Renderer>)> = Gpu::ALL
        .iter()
        .map(|&m| {
            (
                m.name().to_string(),
                renderer(ctx, m, TargetFormat::Rgba32Float),
            )
        })
        .collect();
    // The textbook placement, slices h apart along the axis (rays sample h / cos apart, a
    // different rate on either side of the switch), alone and cross-faded.
    let textbook = AxisAlignedOptions {
        format: TargetFormat::Rgba32Float.into(),
        slice_spacing: SliceSpacing::AlongAxis,
        early_termination: volslice::scene::optics::Termination::Off,
        classification: POST,
        ..Default::default()
    };
    methods.push(("axis, along-axis".into(), Box::new(axis(ctx, textbook))));
    methods.push((
        "axis, along-axis, 10 deg crossfade".into(),
        Box::new(axis(
            ctx,
            AxisAlignedOptions {
                format: TargetFormat::Rgba32Float.into(),
                slice_spacing: SliceSpacing::AlongAxis,
                crossfade_deg: Some(10.0),
                // The artifacts of slicing itself: culling's bounded error (1 - T,
                // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                early_termination: volslice::scene::optics::Termination::Off,
                classification: POST,
                ..Default::default()
            },
        )),
    ));
    for (name, r) in &mut methods {
        let x = render(r.as_mut(), &a, &spec);
        let y = render(r.as_mut(), &b, &spec);
        let c = change(&x, &y);
        t.row(format!(
            "{name:>22} {:>10.3e} {:>10.3e} {:>8.2}",
            c.0,
            c.1,
            c.0 / truth.0
        ));
        pops.push(c.0 / truth.0);
    }
    t.print();
    // Measured 2026-12 (lavapipe rgba32float), mean change: reference 1.41e-3 (max 2.9e-2),
    // raycast 1.41e-3 (1.00x), view 1.03e-3 (0.73x); axis-aligned along the axis 4.94e-3
    // (3.51x, max 0.142), cross-faded over 10 degrees 9.8e-4 (0.70x). The textbook switch swaps
    // one sample lattice for another whose rays sample at another rate, and pops; the ray
    // caster follows the reference's lattice; view-aligned slices turn with the view. The
    // default spacing (slices h cos apart, so that rays sample h apart on either side of the
    // switch, end pieces exact) pops 1.72x (2.43e-3, max 7.7e-2): the switch still swaps one
    // lattice for another, but of the same rate; the along-axis row is 2.94x with exact end
    // pieces (3.51x before them).
    let [rc, ax, va, textbook, fade] = [pops[0], pops[1], pops[2], pops[3], pops[4]];
    assert!(
        textbook > 2.5,
        "axis-aligned pop {textbook}x the reference's change"
    );
    assert!((0.8..1.25).contains(&rc), "raycast {rc}");
    assert!((0.5..1.5).contains(&va), "view-aligned {va}");
    assert!(
        ax < 0.7 * textbook,
        "default spacing {ax} vs along-axis {textbook}"
    );
    assert!(fade < 0.5 * textbook, "crossfade {fade} vs {textbook}");
}

/// Aliasing at slice edges: at oblique views the error concentrates in a band around the
/// silhouette, where rays cross the box's faces between slices.
fn error_at_the_silhouette(backend: &Backend) {
    let test = "error_at_the_silhouette";
    let ctx = &backend.ctx;
    let mut t = Table::new(format!(
        "{test}: slab phantom 32^3 (fills the box, so the silhouette is the box's edges, where \
         slices end), against the reference at h = 1/16; rgb rmse in the 2-px silhouette band \
         (reference alpha 0.05) vs the interior"
    ));
    t.row(format!(
        "{:>10} {:>4} {:>8} {:>11} {:>11} {:>7}",
        "view", "s", "method", "band", "interior", "ratio"
    ));
    let mut rows = vec![];
    // One renderer per method across the views and steps (a renderer's first frame compiles
    // its pipelines, most of a second on the CPU drivers; its later frames take milliseconds).
    let mut kept = Renderers::default();
    for (label, cam) in [
        ("30/20", Camera::orbit(30.0, 20.0)),
        ("40/35", Camera::orbit(40.0, 35.0)),
        (
            "-20/25 p40",
            Camera::orbit(-20.0, 25.0).with_perspective(40.0),
        ),
    ] {
        let scene = phantom_scene(Phantom::Slab, 32, cam);
        let fine = render_reference(
            &scene,
            &FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0 / 16.0),
        )
        .unwrap();
        let band = Mask::silhouette_band(&fine, 0.05, 2.0);
        let inner = Mask::interior(&fine, 0.05, 2.0);
        for s in [2.0, 1.0, 0.5] {
            let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
            let mut row = vec![];
            for m in Gpu::ALL {
                let r = kept.get(m, || renderer(ctx, m, TargetFormat::Rgba32Float));
                let img = render(r, &scene, &spec);
                let eb = compare(&img, &fine, &band).unwrap().rmse_color;
                let ei = compare(&img, &fine, &inner).unwrap().rmse_color;
                t.row(format!(
                    "{label:>10} {s:>4} {:>8} {eb:>11.3e} {ei:>11.3e} {:>7.1}",
                    m.name(),
                    eb / ei
                ));
                row.push((eb, ei));
            }
            rows.push((label, s, row));
        }
    }
    let view_ratios: Vec<f64> = rows.iter().map(|r| r.2[2].0 / r.2[2].1).collect();
    let mean_view = view_ratios.iter().sum::<f64>() / view_ratios.len() as f64;
    t.row(format!(
        "view-aligned band/interior ratio, mean over the 9 cases: {mean_view:.2}"
    ));
    t.print();
    // Measured 2026-12 (lavapipe): the ray caster's error is no larger at the silhouette than
    // inside (band/interior 0.4-1.5). View-aligned's is 0.9-6.5x larger there (mean 2.2): a
    // ray near the box's edge meets few planes, and where it meets one or none its pieces
    // are few and long. Since the slicers' end slices stand for their own slabs (cut at the
    // faces) and the pieces beyond are segments of their own classified at their midpoints,
    // and a ray meeting no plane takes its piece whole, their band errors fell 1.1-2.3x (view
    // at 30/20, s = 1: 1.90e-3 -> 8.24e-4, the ray caster's 8.03e-4) and their interior ones
    // too on this phantom, whose data reaches the faces (view at 30/20, s = 2: 7.30e-3 ->
    // 2.75e-3). The artifact that remains is the band's excess. For axis-aligned the edge
    // error is mixed with its oblique resampling error (ratio 0.7-6.0). Asserted: view's mean
    // ratio above 1.3, and its band error above the ray caster's in at least 7 of the 9 cases
    // (measured: all 9, the closest by 3%).
    let above = rows.iter().filter(|(_, _, r)| r[2].0 > r[0].0).count();
    assert!(
        above >= 7,
        "view band above the ray caster's in {above} of 9: {rows:?}"
    );
    assert!(mean_view > 1.3, "{view_ratios:?}");
}

/// The two-slice blend against snapping each slice to its nearest layer, at equal slice
/// counts.
fn two_slice_blend_against_nearest_layer(backend: &Backend) {
    let test = "two_slice_blend_against_nearest_layer";
    let ctx = &backend.ctx;
    let mut t = Table::new(format!(
        "{test}: axis-aligned, rgb rmse against the reference at h = 1/16"
    ));
    t.row(format!(
        "{:>16} {:>6} {:>7} {:>11} {:>11} {:>7}",
        "scene", "s", "slices", "blend", "nearest", "ratio"
    ));
    let mut curves = vec![];
    // One renderer per interpolation across the scenes and steps (its first frame compiles).
    let mut kept = Renderers::default();
    for (label, p, cam) in [
        ("ml 0/0", Phantom::MarschnerLobb, Camera::orbit(0.0, 0.0)),
        (
            "ml 30/20",
            Phantom::MarschnerLobb,
            Camera::orbit(30.0, 20.0),
        ),
        ("sphere 30/20", Phantom::Sphere, Camera::orbit(30.0, 20.0)),
    ] {
        let scene = phantom_scene(p, 32, cam);
        let fine = render_reference(
            &scene,
            &FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0 / 16.0),
        )
        .unwrap();
        for s in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
            let mut errs = vec![];
            let mut slices = 0;
            for interpolation in [true, false] {
                let o = AxisAlignedOptions {
                    format: TargetFormat::Rgba32Float.into(),
                    interpolation,
                    // h apart along the axis: at s = 1 every slice sits on a layer.
                    slice_spacing: SliceSpacing::AlongAxis,
                    // The artifacts of slicing itself: culling's bounded error (1 - T,
                    // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                    early_termination: volslice::scene::optics::Termination::Off,
                    classification: POST,
                    ..Default::default()
                };
                let r = kept.get(o, || Box::new(axis(ctx, o)));
                let f = r.render(&scene, &spec).unwrap();
                assert!(f.image.is_finite());
                slices = f.stats.slices.unwrap_or(0);
                errs.push(compare_all(&f.image, &fine).unwrap().rmse_color);
            }
            t.row(format!(
                "{label:>16} {s:>6} {slices:>7} {:>11.3e} {:>11.3e} {:>7.1}",
                errs[0],
                errs[1],
                errs[1] / errs[0]
            ));
            curves.push((label, s, errs[0], errs[1]));
        }
    }
    t.print();
    // Measured 2026-12 (lavapipe), blend vs nearest rmse: at s = 1 the slices sit on the
    // layers and the two are identical; at s = 0.5 nearest is 1.4-10x worse, at s = 0.25
    // 2.1-42x. Snapping stops converging (marschner-lobb 0/0: 6.0e-3 at every s; sphere
    // 1.4e-3 -> 1.7e-3), the blend falls 5-34x over the two halvings.
    for c in curves.chunks(3) {
        let (label, first, last) = (c[0].0, c[0], c[2]);
        assert_eq!(first.2, first.3, "{label}: at s = 1 both sample the layers");
        for &(_, s, blend, nearest) in &c[1..] {
            assert!(nearest > 1.3 * blend, "{label} s={s}: {blend} vs {nearest}");
        }
        assert!(
            first.2 > 4.0 * last.2,
            "{label}: the blend must converge: {c:?}"
        );
        assert!(first.3 < 3.0 * last.3, "{label}: snapping converged? {c:?}");
    }
}

/// Perspective sampling of planar view-aligned slices: at a 90 degree field of view, the
/// error by distance from the image centre, with and without per-fragment correction.
fn perspective_error_by_radius(backend: &Backend) {
    let test = "perspective_error_by_radius";
    let ctx = &backend.ctx;
    let cam = Camera::orbit(20.0, 15.0)
        .with_perspective(90.0)
        .with_distance(36.0);
    let scene = phantom_scene(Phantom::Slab, 32, cam);
    let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(0.5);
    let fine = render_reference(
        &scene,
        &FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0 / 16.0),
    )
    .unwrap();
    let c = [f64::from(SIZE) / 2.0; 2];
    let rings = [0.0, 6.0, 12.0, 18.0, 24.0, 34.0];
    let mut t = Table::new(format!(
        "{test}: slab 32^3, perspective 90 deg at distance 36, s = 0.5: mean relative error of optical depth -ln(1 - alpha) by radius (px), reference at h = 1/16"
    ));
    let mut header = format!("{:>22}", "method");
    for w in rings.windows(2) {
        header += &format!(" {:>10}", format!("{}-{}", w[0], w[1]));
    }
    t.row(header);
    let mut curves = vec![];
    let variants: Vec<(&str, Box<dyn Renderer>)> = vec![
        (
            "view corrected",
            renderer(ctx, Gpu::View, TargetFormat::Rgba32Float),
        ),
        (
            "view uncorrected",
            Box::new(
                ViewAlignedRenderer::new(
                    ctx,
                    ViewAlignedOptions {
                        format: TargetFormat::Rgba32Float.into(),
                        opacity_correction: OpacityCorrection::Off,
                        volume_format: Some(VolumeFormat::R32Float),
                        slices_per_pass: Some(1),
                        empty_space_skipping: false,
                        early_termination: volslice::scene::optics::Termination::Off,
                        brick_size: None,
                        classification: POST,
                        ..ViewAlignedOptions::default()
                    },
                )
                .unwrap(),
            ),
        ),
        (
            "axis per fragment",
            Box::new(axis(
                ctx,
                AxisAlignedOptions {
                    format: TargetFormat::Rgba32Float.into(),
                    opacity_correction: OpacityCorrection::PerFragment,
                    // The artifacts of slicing itself: culling's bounded error (1 - T,
                    // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                    early_termination: volslice::scene::optics::Termination::Off,
                    classification: POST,
                    ..Default::default()
                },
            )),
        ),
        (
            "axis per slice",
            Box::new(axis(
                ctx,
                AxisAlignedOptions {
                    format: TargetFormat::Rgba32Float.into(),
                    opacity_correction: OpacityCorrection::PerSlice,
                    // The artifacts of slicing itself: culling's bounded error (1 - T,
                    // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
                    early_termination: volslice::scene::optics::Termination::Off,
                    classification: POST,
                    ..Default::default()
                },
            )),
        ),
        (
            "raycast",
            renderer(ctx, Gpu::Raycast, TargetFormat::Rgba32Float),
        ),
    ];
    for (name, mut r) in variants {
        let img = render(r.as_mut(), &scene, &spec);
        let mut row = format!("{name:>22}");
        let mut curve = vec![];
        for w in rings.windows(2) {
            let mask = Mask::radial_band(SIZE, SIZE, c, w[0], w[1]);
            let e = optical_depth_error(&img, &fine, &mask);
            row += &format!(" {e:>10.3e}");
            curve.push(e);
        }
        t.row(row);
        curves.push((name, curve));
    }
    // Without correction a ray at angle phi to the view direction gets the opacity of s for
    // the s / cos(phi) it crosses: its optical depth is short by 1 - cos(phi).
    let mut row = format!("{:>22}", "mean 1 - cos(phi)");
    let mut predicted = vec![];
    for w in rings.windows(2) {
        let mask = Mask::radial_band(SIZE, SIZE, c, w[0], w[1]);
        let (mut sum, mut n) = (0.0, 0usize);
        for y in 0..SIZE {
            for x in 0..SIZE {
                if mask.get(x, y) {
                    let r = (f64::from(x) + 0.5 - c[0]).hypot(f64::from(y) + 0.5 - c[1]);
                    // tan(phi) = r / (SIZE / 2) at a 90 degree field of view.
                    sum += 1.0 - (r / c[0]).atan().cos();
                    n += 1;
                }
            }
        }
        predicted.push(sum / n as f64);
        row += &format!(" {:>10.3e}", sum / n as f64);
    }
    t.row(row);
    t.print();
    let get = |n: &str| curves.iter().find(|c| c.0 == n).unwrap().1.clone();
    let (on, off) = (get("view corrected"), get("view uncorrected"));
    let (frag, slice) = (get("axis per fragment"), get("axis per slice"));
    let rc = get("raycast");
    let last = rings.len() - 2;
    // Uncorrected view-aligned slicing follows the prediction ring by ring (within 30%: the
    // slab's rays are not all equally long) and grows outward; corrected it stays at the level of the
    // ray caster (sample placement only). Per-fragment correction does the same for the
    // axis-aligned stack, whose per-slice cosine is right only for the central ray.
    for i in 0..=last {
        assert!(
            (off[i] - predicted[i]).abs() < 0.3 * predicted[i] + 2e-3,
            "ring {i}: uncorrected {} vs predicted {}",
            off[i],
            predicted[i]
        );
    }
    assert!(off.windows(2).all(|w| w[1] > w[0]), "{off:?}");
    assert!(on[last] < 0.1 * off[last], "{on:?} vs {off:?}");
    // Measured 2026-12 (lavapipe): uncorrected 1.50e-2, 6.86e-2, 0.152, 0.234, 0.300 against
    // predicted 1.50e-2, 6.87e-2, 0.155, 0.249, 0.334; corrected at most 2.1e-3 (the ray
    // caster 5.6e-4); axis per slice up to 0.27, per fragment up to 9.9e-2.
    assert!(on.iter().all(|e| *e < 5e-3), "{on:?} vs raycast {rc:?}");
    assert!(frag[last] < 0.5 * slice[last], "{frag:?} vs {slice:?}");
}

/// Mean over `mask` of `|tau - tau_ref| / tau_ref` with `tau = -ln(1 - alpha)`, over pixels
/// whose reference alpha lies in (0.02, 0.98) (outside that, f32 alpha pins tau poorly).
fn optical_depth_error(img: &Image, reference: &Image, mask: &Mask) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..img.height() {
        for x in 0..img.width() {
            let r = f64::from(reference.get(x, y)[3]);
            if !mask.get(x, y) || !(0.02..0.98).contains(&r) {
                continue;
            }
            let a = f64::from(img.get(x, y)[3]).min(0.999_999);
            let tau_ref = -(-r).ln_1p();
            sum += ((-(-a).ln_1p()) - tau_ref).abs() / tau_ref;
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// "Colour and opacity slightly incorrect": accumulated opacity as the slice count changes,
/// with opacity correction and without it.
fn opacity_correction_keeps_opacity_across_slice_counts(backend: &Backend) {
    let test = "opacity_correction_keeps_opacity_across_slice_counts";
    let ctx = &backend.ctx;
    let p = Phantom::Sphere;
    let volume = Arc::new(p.volume(32).unwrap());
    let cam = Camera::orbit(30.0, 20.0);
    let steps = [2.0, 1.0, 0.5, 0.25, 0.125];
    let mut t = Table::new(format!(
        "{test}: sphere 32^3, 30/20 ortho: mean alpha over the ball (reference alpha > 0.01) by slice distance"
    ));
    t.row(format!(
        "{:>6} {:>10} {:>10} {:>10} {:>10} {:>12} {:>12}",
        "s", "reference", "view", "axis", "axis off", "view no-corr", "axis no-corr"
    ));
    let base = Scene::new(volume.clone(), p.transfer_function()).with_camera(cam);
    let fine = render_reference(
        &base,
        &FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0 / 16.0),
    )
    .unwrap();
    let mean_alpha = |img: &Image| {
        let (mut s, mut n) = (0.0, 0usize);
        for (p, q) in img.pixels().iter().zip(fine.pixels()) {
            if q[3] > 0.01 {
                s += f64::from(p[3]);
                n += 1;
            }
        }
        s / n as f64
    };
    let mut view = renderer(ctx, Gpu::View, TargetFormat::Rgba32Float);
    let mut ax = renderer(ctx, Gpu::Axis, TargetFormat::Rgba32Float);
    let mut ax_off = axis(
        ctx,
        AxisAlignedOptions {
            format: TargetFormat::Rgba32Float.into(),
            opacity_correction: OpacityCorrection::Off,
            // The artifacts of slicing itself: culling's bounded error (1 - T,
            // tests/rendering/skipping.rs) is left out, as the ray caster's early termination is.
            early_termination: volslice::scene::optics::Termination::Off,
            classification: POST,
            ..Default::default()
        },
    );
    let mut rows = vec![];
    for s in steps {
        let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
        // No correction at all: each slice takes the transfer function's opacity as it is, which
        // is what a scene whose opacity unit distance equals the slice distance renders.
        let mut naive = base.clone();
        naive.set_transfer_function(
            p.transfer_function()
                .with_opacity_unit_distance(Some(s))
                .unwrap(),
        );
        let r = mean_alpha(&render_reference(&base, &spec).unwrap());
        let v = mean_alpha(&render(view.as_mut(), &base, &spec));
        let a = mean_alpha(&render(ax.as_mut(), &base, &spec));
        let ao = mean_alpha(&render(&mut ax_off, &base, &spec));
        let vn = mean_alpha(&render(view.as_mut(), &naive, &spec));
        let an = mean_alpha(&render(ax.as_mut(), &naive, &spec));
        t.row(format!(
            "{s:>6} {r:>10.5} {v:>10.5} {a:>10.5} {ao:>10.5} {vn:>12.5} {an:>12.5}"
        ));
        rows.push([r, v, a, ao, vn, an]);
    }
    let converged = mean_alpha(&fine);
    t.row(format!("converged reference: {converged:.5}"));
    t.print();
    let spread = |i: usize| {
        let v: Vec<f64> = rows.iter().map(|r| r[i]).collect();
        v.iter().copied().fold(f64::MIN, f64::max) - v.iter().copied().fold(f64::MAX, f64::min)
    };
    // Measured 2026-12 (lavapipe): corrected, the mean opacity moves by at most 5.7e-4 from
    // s = 2 to s = 0.125 (view 0.84384 -> 0.84327, axis 0.84368 -> 0.84327, the reference
    // itself 1.2e-4), i.e. the remaining change is the integration error at s = 2. Bound 1e-3.
    for (i, name) in [(0, "reference"), (1, "view"), (2, "axis")] {
        assert!(spread(i) < 1e-3, "{name}: {rows:?}");
        assert!(
            (rows[rows.len() - 1][i] - converged).abs() < 1e-4,
            "{name}: {rows:?}"
        );
    }
    // Without correction for the slice distance the ball gets more opaque with every doubling
    // of the slices (measured 0.762, 0.843, 0.893, 0.925, 0.945: exact only at s = d0 = 1).
    for i in [4, 5] {
        assert!(
            rows.windows(2).all(|w| w[1][i] > w[0][i] + 0.01),
            "{rows:?}"
        );
        assert!(spread(i) > 0.1, "{rows:?}");
    }
    // Axis-aligned with the angle correction off is too transparent by the same amount at
    // every slice count (measured 0.8234-0.8237, 0.020 below): the cos(theta) of the view
    // angle, not the slice count, causes it.
    for r in &rows {
        assert!((r[0] - r[3] - 0.02).abs() < 5e-3, "{rows:?}");
    }
    assert!(spread(3) < 1e-3, "{rows:?}");
}

/// Framebuffer precision: a low-opacity transfer function composited over many slices into
/// rgba8unorm, rgba16float and rgba32float, against the f64 reference.
fn framebuffer_precision(backend: &Backend) {
    let test = "framebuffer_precision";
    let ctx = &backend.ctx;
    // A faint ball: opacity at most 0.02 per voxel, white.
    let volume = Arc::new(Phantom::Sphere.volume(32).unwrap());
    let tf = TransferFunction::new(
        vec![
            ControlPoint {
                value: 0.0,
                color: [1.0; 3],
                opacity: 0.0,
            },
            ControlPoint {
                value: 1.0,
                color: [1.0; 3],
                opacity: 0.02,
            },
        ],
        Some(1.0),
    )
    .unwrap();
    let scene = Scene::new(volume, tf).with_camera(Camera::orbit(0.0, 0.0));
    let fine = render_reference(
        &scene,
        &FrameSpec::new(SIZE, SIZE).with_sample_distance(1.0 / 64.0),
    )
    .unwrap();
    let mut t = Table::new(format!(
        "{test}: faint ball (opacity <= 0.02 per voxel), 32^3 seen along z, view-aligned: mean alpha bias / max |error| over RGBA vs the reference at h = 1/64"
    ));
    let mut header = format!("{:>7} {:>10}", "slices", "a/slice");
    for f in TargetFormat::ALL {
        header += &format!(" {:>24}", f.name());
    }
    header += &format!(" {:>12}", "raycast rgba8");
    t.row(header);
    let mut rows = vec![];
    // One renderer per method and format across the slice counts (its first frame compiles).
    let mut kept = Renderers::default();
    for slices in [64u32, 128, 256, 512, 1024, 2048, 4096] {
        let s = 32.0 / f64::from(slices);
        let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
        let per_slice = 1.0 - (1.0f64 - 0.02).powf(s);
        let mut row = format!("{slices:>7} {per_slice:>10.2e}");
        let mut r = vec![];
        for f in TargetFormat::ALL {
            let view = kept.get((Gpu::View, f), || renderer(ctx, Gpu::View, f));
            let img = render(view, &scene, &spec);
            let m = compare_all(&img, &fine).unwrap();
            let bias = alpha_bias(&img, &fine);
            let max = m.max_abs_color.max(m.max_abs_alpha);
            let brightest = img.pixels().iter().map(|p| p[3]).fold(0.0f32, f32::max);
            row += &format!(" {bias:>11.3e} / {max:>10.3e}");
            r.push((bias, max, brightest));
        }
        // The ray caster writes each pixel once: rgba8unorm costs it one rounding.
        let rc8_key = (Gpu::Raycast, TargetFormat::Rgba8Unorm);
        let img = render(
            kept.get(rc8_key, || renderer(ctx, rc8_key.0, rc8_key.1)),
            &scene,
            &spec,
        );
        let m = compare_all(&img, &fine).unwrap();
        let rc8 = m.max_abs_color.max(m.max_abs_alpha);
        row += &format!(" {rc8:>12.3e}");
        t.row(row);
        rows.push((slices, per_slice, r, rc8));
    }
    t.print();
    let display_step = 1.0 / 255.0;
    for (slices, per_slice, r, rc8) in &rows {
        let (b8, b16, b32) = (r[0], r[1], r[2]);
        // rgba32float holds every contribution: measured |bias| <= 5.7e-7, max <= 4.4e-6.
        assert!(b32.0.abs() < 1e-5 && b32.1 < 2e-5, "{slices}: {r:?}");
        // The ordering of the formats by worst error, at every slice count.
        assert!(b8.1 > b16.1 && b16.1 > b32.1, "{slices}: {r:?}");
        // rgba8unorm: once the largest per-slice opacity is below half a step (1/510), every
        // slice rounds to zero and the image stays empty (measured from 512 slices on,
        // bias -0.185 = the whole ball); just above (256 slices, 2.5e-3) each rounds up to
        // 1/255 and the ball comes out too opaque (bias +3.8e-2).
        if *per_slice < 0.5 * display_step {
            assert_eq!(b8.2, 0.0, "{slices}: rgba8unorm kept a contribution: {r:?}");
        } else {
            assert!(b8.2 > 0.0, "{slices}: {r:?}");
        }
        // rgba16float: each blend rounds to 11 bits, and increments below half an ulp of the
        // accumulated value are lost, so the ball loses opacity as slices multiply (measured
        // bias -1.8e-3 at 64 slices, -6.4e-3 at 256, -5.9e-2 at 4096); it passes one display
        // step (1/255) of mean bias between 128 and 256 slices.
        if *slices >= 256 {
            assert!(b16.0 < -display_step, "{slices}: {r:?}");
        }
        if *slices <= 128 {
            assert!(b16.0.abs() < display_step, "{slices}: {r:?}");
        }
        // The ray caster into rgba8unorm: one rounding, at most half a step plus its f32 error.
        assert!(*rc8 < 0.5 * display_step + 1e-4, "{slices}: {rc8}");
    }
    for w in rows.windows(2) {
        // rgba16float loses more with every doubling of the slices.
        assert!(w[1].2[1].0 < w[0].2[1].0, "{rows:?}");
    }
}

/// Label maps (issue 34): the rate of false-label pixels and the error at label boundaries,
/// per method, as label maps (the winning label) and as plain trilinear filtering of the same
/// map and table, at 1, 0.5 and 0.25 voxel, against the label-map reference at 1/8 voxel.
/// The scene (tests/rendering/labels.rs): a ball of labels 1 (red) and 3 (blue) touching,
/// label 2 (green) elsewhere; a false-label pixel shows green away from label 2; the boundary
/// band is the pixels where the reference shows both red and blue.
fn false_labels_and_boundary_error(backend: &Backend) {
    use crate::labels::{false_green, near_label_two, scene};
    use volslice::scene::labels::VolumeKind;
    let ctx = &backend.ctx;
    let mut t = Table::new(
        "false_labels_and_boundary_error: the two-label ball 32^3 at 30/20, 40x40; false-label \
         pixels (green away from label 2) per coloured pixel, and rgb rmse in the 1/3 boundary \
         band against the label reference at 1/8 voxel"
            .to_string(),
    );
    t.row(format!(
        "{:>9} {:>5} {:>10} {:>12} {:>12}",
        "sampling", "s", "method", "false/px", "band rmse"
    ));
    let cam = Camera::orbit(30.0, 20.0);
    let size = 40;
    let labels = scene(VolumeKind::Labels, cam);
    let near = near_label_two(&labels, size);
    let fine = render_reference(
        &labels,
        &FrameSpec::new(size, size).with_sample_distance(0.125),
    )
    .unwrap();
    let band: Vec<bool> = fine
        .pixels()
        .iter()
        .map(|p| p[0] > 0.02 && p[2] > 0.02)
        .collect();
    let band_rms = |img: &Image| {
        let (sum, n) = img
            .pixels()
            .iter()
            .zip(&fine.pixels().to_vec())
            .zip(&band)
            .filter(|(_, &b)| b)
            .fold((0f64, 0usize), |(s, n), ((a, b), _)| {
                let d: f64 = (0..3)
                    .map(|i| (f64::from(a[i]) - f64::from(b[i])).powi(2))
                    .sum();
                (s + d / 3.0, n + 1)
            });
        (sum / n.max(1) as f64).sqrt()
    };
    let mut worst_labels = 0f64;
    let mut least_trilinear = f64::INFINITY;
    // One renderer per method across both volumes and every step (its first frame compiles).
    let mut kept = Renderers::default();
    for (kind, sampling) in [
        (VolumeKind::Labels, "labels"),
        (VolumeKind::Scalar, "trilinear"),
    ] {
        let sc = scene(kind, cam);
        for h in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(size, size).with_sample_distance(h);
            let mut rows: Vec<(&str, Image)> =
                vec![("reference", render_reference(&sc, &spec).unwrap())];
            for m in Gpu::ALL {
                // The defaults (post-classified for labels; auto otherwise).
                let r = kept.get(m, || -> Box<dyn Renderer> {
                    match m {
                        Gpu::Raycast => {
                            Box::new(RaycastRenderer::new(ctx, RaycastOptions::default()).unwrap())
                        }
                        Gpu::Axis => Box::new(axis(ctx, AxisAlignedOptions::default())),
                        Gpu::View => Box::new(
                            ViewAlignedRenderer::new(ctx, ViewAlignedOptions::default()).unwrap(),
                        ),
                    }
                });
                rows.push((m.name(), render(r, &sc, &spec)));
            }
            for (name, img) in rows {
                let (count, _, coloured) = false_green(&img, &near);
                let rate = count as f64 / coloured.max(1) as f64;
                let e = band_rms(&img);
                t.row(format!(
                    "{sampling:>9} {h:>5} {name:>10} {rate:>12.3} {e:>12.3e}"
                ));
                if kind == VolumeKind::Labels {
                    worst_labels = worst_labels.max(rate);
                } else {
                    least_trilinear = least_trilinear.min(rate);
                }
            }
        }
    }
    t.print();
    note!(
        "false-label rate: labels at most {worst_labels}, trilinear at least {least_trilinear:.3}"
    );
    // Measured: 0 for every method and step as label maps; trilinear filtering of the same
    // map shows label 2 in 0.3-0.6 of the coloured pixels.
    assert_eq!(worst_labels, 0.0, "a label map showed a false label");
    assert!(
        least_trilinear > 0.1,
        "trilinear showed no fringe: {least_trilinear}"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    let float32 = |t: Test| {
        t.needs(
            "float32 blending and filtering",
            float32_blending_and_filtering,
        )
    };
    vec![
        float32(gpu!(convergence_with_sample_density)),
        float32(gpu!(sampling_rate_of_one_stack_against_view_angle)),
        float32(gpu!(popping_at_the_stack_switch)),
        float32(gpu!(error_at_the_silhouette)),
        float32(gpu!(two_slice_blend_against_nearest_layer)),
        float32(gpu!(perspective_error_by_radius)),
        float32(gpu!(opacity_correction_keeps_opacity_across_slice_counts)),
        float32(gpu!(framebuffer_precision)),
        float32(gpu!(false_labels_and_boundary_error)),
    ]
}
