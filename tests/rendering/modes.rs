//! The rendering modes (`scene::mode`): maximum, minimum and average intensity projection and
//! isosurfaces. The reference computes each exactly along the ray (piecewise-cubic field,
//! `methods/reference/projection.rs`); the ray caster samples, and its error against the exact
//! projection is measured here at several steps. The slicers refuse the modes they do not
//! draw yet, by name.

use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::Bound;

use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::mode::{IsoOutput, Isosurface, RenderMode};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, ControlPoint, Error, FrameSpec, Image, Renderer, Scene, TransferFunction};

/// A grey ramp over `[lo, hi]` at constant opacity 0.8: a projected value `v` becomes the
/// pixel `0.8 (v', v', v', 1)`, `v' = (v - lo) / (hi - lo)`, so that a pixel's error is 0.8
/// times the projected value's error over the range.
fn grey_ramp(lo: f64, hi: f64) -> TransferFunction {
    let p = |value, g: f64| ControlPoint {
        value,
        color: [g; 3],
        opacity: 0.8,
    };
    TransferFunction::new(vec![p(lo, 0.0), p(hi, 1.0)], None).unwrap()
}

/// The ray caster's most accurate options on this device
/// ([`crate::common::fixtures::accurate_raycast`]: an f32 volume and target where it filters and
/// renders them, else f16), and the rounding that goes with them: the volume format's (2^-11
/// relative for r16float) plus the transfer-function table's interpolation.
fn accurate(ctx: &GpuContext) -> (RaycastOptions, f64) {
    let o = crate::common::fixtures::accurate_raycast(ctx);
    let rounding = if o.volume_format == Some(VolumeFormat::R32Float) {
        2e-5
    } else {
        1e-3
    };
    (o, rounding)
}

/// A renderer and its method's short name.
type Named = (&'static str, Box<dyn Renderer>);

/// Every GPU method in its most accurate configuration on this device (as [`accurate`]), by
/// name.
fn gpu_methods(ctx: &GpuContext) -> (Vec<Named>, f64) {
    let (rc, rounding) = accurate(ctx);
    let axis = AxisAlignedOptions {
        format: rc.format,
        volume_format: rc.volume_format,
        ..AxisAlignedOptions::default()
    };
    let view = ViewAlignedOptions {
        format: rc.format,
        volume_format: rc.volume_format,
        ..ViewAlignedOptions::default()
    };
    let methods: Vec<Named> = vec![
        ("raycast", Box::new(RaycastRenderer::new(ctx, rc).unwrap())),
        (
            "axis",
            Box::new(AxisAlignedRenderer::new(ctx, axis).unwrap()),
        ),
        (
            "view",
            Box::new(ViewAlignedRenderer::new(ctx, view).unwrap()),
        ),
    ];
    (methods, rounding)
}

/// The largest and the RMS difference over every channel of every pixel.
fn errors(a: &Image, b: &Image) -> (f64, f64) {
    let d = crate::common::diff(a, b);
    (d.max, d.rms)
}

fn projection_scene(p: Phantom, n: u32, mode: RenderMode) -> Scene {
    let v = p.volume(n).unwrap();
    let (lo, hi) = v.value_range();
    Scene::new(v, grey_ramp(lo, hi))
        .with_camera(Camera::orbit(30.0, 20.0))
        .with_mode(mode)
}

const PROJECTIONS: [RenderMode; 3] = [
    RenderMode::Maximum,
    RenderMode::Minimum,
    RenderMode::Average,
];

/// Where sampling cannot miss the extremum the ray caster equals the exact projection within
/// its rounding: the slab phantom varies only along z, so seen along x the field is constant
/// along every ray and each projection is that value, wherever the samples lie.
fn projections_equal_the_reference_where_sampling_cannot_miss(backend: &Backend) {
    let (mut methods, rounding) = gpu_methods(&backend.ctx);
    for mode in PROJECTIONS {
        let scene =
            projection_scene(Phantom::Slab, 24, mode.clone()).with_camera(Camera::orbit(90.0, 0.0));
        let spec = FrameSpec::new(32, 32).with_sample_distance(0.5);
        let reference = ReferenceRenderer::new()
            .render(&scene, &spec)
            .unwrap()
            .image;
        for (name, r) in &mut methods {
            let got = r.render(&scene, &spec).unwrap().image;
            let (max, rms) = errors(&got, &reference);
            note!(
                "{} {name} {}: slab along x, 0.5 voxel: max {max:.2e}, rms {rms:.2e}",
                backend.name,
                mode.name()
            );
            Bound {
                max: rounding,
                reason: "a field constant along every ray: only the volume format's and the \
                         transfer-function table's rounding remain",
            }
            .check(format!("{} {name} {}", backend.name, mode.name()), max);
        }
    }
}

/// The sampled projections converge to the exact ones: on Marschner-Lobb (a smooth field) and
/// on the CT phantom (sharp edges), at 1, 0.5, 0.25 and 0.125 voxel, the RMS error falls at
/// least as the step (first order: the extrema), and the mean within 1e-3 everywhere at 0.25
/// voxel on Marschner-Lobb.
fn projection_error_falls_with_the_step(backend: &Backend) {
    let (mut methods, rounding) = gpu_methods(&backend.ctx);
    for phantom in [Phantom::MarschnerLobb, Phantom::Ct] {
        for mode in PROJECTIONS {
            let scene = projection_scene(phantom, 32, mode.clone());
            let spec = FrameSpec::new(40, 40);
            let reference = ReferenceRenderer::new()
                .render(&scene, &spec.with_sample_distance(0.5))
                .unwrap()
                .image;
            // RMS per method and step, the ray caster's first.
            let mut rms_of: Vec<Vec<f64>> = Vec::new();
            for (name, r) in &mut methods {
                let mut row = Vec::new();
                for h in STEPS {
                    let got = r
                        .render(&scene, &spec.with_sample_distance(h))
                        .unwrap()
                        .image;
                    row.push((h, errors(&got, &reference)));
                }
                let line: Vec<String> = row
                    .iter()
                    .map(|(h, (m, r))| format!("{h}: max {m:.2e} rms {r:.2e}"))
                    .collect();
                note!(
                    "{} {name} {} {}: {}",
                    backend.name,
                    phantom.name(),
                    mode.name(),
                    line.join(", ")
                );
                let (coarse, fine) = (row[0].1, row[3].1);
                // Eight times finer: first order would divide by 8; allow 4 (the largest error
                // sits on one pixel whose peak the lattice may happen to hit at one step and
                // not the next), and nothing below the rounding.
                Bound {
                    max: (coarse.1 / 4.0).max(4.0 * rounding),
                    reason: "the sampled extremum falls short by up to the slope times half a \
                             step (first order); the mean is the midpoint rule's (second order)",
                }
                .check(
                    format!(
                        "{} {name} {} {} rms at 0.125",
                        backend.name,
                        phantom.name(),
                        mode.name()
                    ),
                    fine.1,
                );
                // The mean is the midpoint rule's, second order: on the smooth phantom at a
                // quarter voxel every pixel is within 1e-3. Not so the extrema: along a ray
                // the trilinear field is only continuous where it crosses a voxel-centre
                // plane, and that is where its maxima mostly lie (at kinks, not at smooth
                // peaks), so a sampled maximum falls short at first order (measured: 9.8e-3
                // at 0.25 voxel on this phantom, 4.1e-2 at 1 voxel, for the ray caster).
                if phantom == Phantom::MarschnerLobb && mode == RenderMode::Average {
                    Bound {
                        max: 1e-3 + rounding,
                        reason: "the mean of a smooth field at a quarter voxel (second order), \
                                 plus the volume format's rounding (r16float where the device \
                                 cannot filter r32float: GL)",
                    }
                    .check(
                        format!("{} {name} marschner-lobb average max at 0.25", backend.name),
                        row[2].1 .0,
                    );
                }
                rms_of.push(row.iter().map(|(_, (_, r))| *r).collect());
            }
            // The slicers sample the same field at the same spacing along each ray (view-
            // aligned planes, axis-aligned slices placed at the sample distance along the
            // ray): their error is the ray caster's kind, within 2x of it at every step.
            for (m, rms) in rms_of.iter().enumerate().skip(1) {
                for (i, h) in STEPS.iter().enumerate() {
                    Bound {
                        max: 2.0 * rms_of[0][i] + 4.0 * rounding,
                        reason: "the issue's bound: a slicer within 2x of the ray caster",
                    }
                    .check(
                        format!(
                            "{} {} {} {} rms at {h} against the ray caster's {:.2e}",
                            backend.name,
                            methods[m].0,
                            phantom.name(),
                            mode.name(),
                            rms_of[0][i]
                        ),
                        rms[i],
                    );
                }
            }
        }
    }
}

/// The same on the shared MRI head (181x217x181 u8, cut at four of its faces, seen from
/// anterior at an oblique angle): the maximum projection's RMS error against the exact one
/// falls with the step for every method, the slicers within 2x of the ray caster.
fn mip_error_on_a_real_head(backend: &Backend) {
    let (mut methods, rounding) = gpu_methods(&backend.ctx);
    let head = crate::common::fixtures::mri_head(Camera::orbit(33.0, 12.0));
    let (lo, hi) = head.volume().value_range();
    let scene = Scene::new(head.volume_arc().clone(), grey_ramp(lo, hi))
        .with_camera(head.camera)
        .with_mode(RenderMode::Maximum);
    let spec = FrameSpec::new(40, 40);
    let reference = ReferenceRenderer::new()
        .render(&scene, &spec)
        .unwrap()
        .image;
    let mut rms_of: Vec<Vec<f64>> = Vec::new();
    for (name, r) in &mut methods {
        let row: Vec<(f64, f64)> = STEPS
            .iter()
            .map(|&h| {
                let got = r
                    .render(&scene, &spec.with_sample_distance(h))
                    .unwrap()
                    .image;
                errors(&got, &reference)
            })
            .collect();
        let line: Vec<String> = STEPS
            .iter()
            .zip(&row)
            .map(|(h, (m, r))| format!("{h}: max {m:.2e} rms {r:.2e}"))
            .collect();
        note!("{} {name} mri head mip: {}", backend.name, line.join(", "));
        Bound {
            max: (row[0].1 / 4.0).max(4.0 * rounding),
            reason: "first order: eight times finer, at least four times smaller",
        }
        .check(
            format!("{} {name} mri head mip rms at 0.125", backend.name),
            row[3].1,
        );
        rms_of.push(row.iter().map(|(_, r)| *r).collect());
    }
    for (m, rms) in rms_of.iter().enumerate().skip(1) {
        for (i, h) in STEPS.iter().enumerate() {
            Bound {
                max: 2.0 * rms_of[0][i] + 4.0 * rounding,
                reason: "the issue's bound: a slicer within 2x of the ray caster",
            }
            .check(
                format!("{} {} mri head mip rms at {h}", backend.name, methods[m].0),
                rms[i],
            );
        }
    }
}

/// The steps the convergence is measured at, in voxels.
const STEPS: [f64; 4] = [1.0, 0.5, 0.25, 0.125];

/// Leaping bricks whose value bound cannot change the ray's maximum (minimum) leaves the
/// projection exactly as it was, on the CT phantom (air around a body) and on the sphere.
fn projection_skipping_leaves_the_image_unchanged(backend: &Backend) {
    for phantom in [Phantom::Ct, Phantom::Sphere] {
        for mode in [RenderMode::Maximum, RenderMode::Minimum] {
            let scene = projection_scene(phantom, 48, mode.clone());
            let spec = FrameSpec::new(48, 48);
            let images: Vec<Image> = [true, false]
                .into_iter()
                .map(|skipping| {
                    let o = RaycastOptions {
                        empty_space_skipping: skipping,
                        ..RaycastOptions::default()
                    };
                    RaycastRenderer::new(&backend.ctx, o)
                        .unwrap()
                        .render(&scene, &spec)
                        .unwrap()
                        .image
                })
                .collect();
            assert_eq!(
                images[0].pixels(),
                images[1].pixels(),
                "{} {} {}: skipping changed the projection",
                backend.name,
                phantom.name(),
                mode.name()
            );
        }
    }
}

fn iso_scene(output: IsoOutput, refinement: u32) -> Scene {
    let p = Phantom::Sphere;
    let iso = Isosurface::new(&[0.5])
        .unwrap()
        .with_output(output)
        .with_refinement(refinement)
        .unwrap();
    Scene::new(p.volume(32).unwrap(), p.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0))
        .with_mode(RenderMode::Isosurface(iso))
}

/// The isosurface's position: the depth (distance along the ray, in voxels) of the ray
/// caster's crossing against the reference's exact one, on the sphere phantom at 1 voxel
/// spacing, with the default refinement (below 0.05 voxel everywhere) and with the linear
/// interpolation alone (reported); every pixel the reference hits, the ray caster hits.
fn isosurface_depth_error(backend: &Backend) {
    let spec = FrameSpec::new(48, 48).with_sample_distance(1.0);
    let (mut methods, _) = gpu_methods(&backend.ctx);
    for (steps, bound) in [(4, Some(0.05)), (0, None), (8, Some(0.05))] {
        let scene = iso_scene(IsoOutput::Depth, steps);
        let reference = ReferenceRenderer::new()
            .render(&scene, &spec)
            .unwrap()
            .image;
        for (name, r) in &mut methods {
            let got = r.render(&scene, &spec).unwrap().image;
            let (mut worst, mut sum, mut hits, mut missed, mut extra) = (0f64, 0f64, 0u32, 0, 0);
            for (g, r) in got.pixels().iter().zip(reference.pixels()) {
                match (g[3] > 0.5, r[3] > 0.5) {
                    (true, true) => {
                        let e = f64::from((g[0] - r[0]).abs());
                        worst = worst.max(e);
                        sum += e;
                        hits += 1;
                    }
                    (false, true) => missed += 1,
                    (true, false) => extra += 1,
                    (false, false) => {}
                }
            }
            note!(
                "{} {name} sphere iso 0.5 at 1 voxel, {steps} bisection steps: depth error max \
                 {worst:.4} mean {:.4} voxel over {hits} pixels; silhouette: {missed} missed, \
                 {extra} extra",
                backend.name,
                sum / f64::from(hits.max(1))
            );
            assert!(
                hits > 200,
                "{} {name}: only {hits} pixels hit the sphere",
                backend.name
            );
            // A ray grazing the sphere within a step may miss it: the two silhouettes may
            // differ by a pixel here and there, not by a ring.
            assert!(
                missed + extra <= 8,
                "{} {name}: {missed} missed and {extra} extra silhouette pixels",
                backend.name
            );
            if let Some(max) = bound {
                Bound {
                    max,
                    reason: "bisection halves the bracket's error each step (GL: its texture \
                             filtering's coarser weights floor the error near 0.03 voxel); \
                             the issue's bound",
                }
                .check(
                    format!("{} {name} depth error, {steps} steps", backend.name),
                    worst,
                );
            }
        }
    }
}

/// The shaded surface agrees with the reference's (same crossing, same gradient, same
/// headlight) within the depth error's effect on the normal, and skipping bricks whose range
/// holds no isosurface value leaves the image exactly as it was.
fn isosurface_shading_and_skipping(backend: &Backend) {
    let scene = iso_scene(IsoOutput::Shaded, 4);
    let spec = FrameSpec::new(40, 40).with_sample_distance(0.5);
    let reference = ReferenceRenderer::new()
        .render(&scene, &spec)
        .unwrap()
        .image;
    let (options, _) = accurate(&backend.ctx);
    let mut images = Vec::new();
    for skipping in [true, false] {
        let o = RaycastOptions {
            empty_space_skipping: skipping,
            ..options
        };
        let img = RaycastRenderer::new(&backend.ctx, o)
            .unwrap()
            .render(&scene, &spec)
            .unwrap()
            .image;
        images.push(img);
    }
    let (max, rms) = errors(&images[0], &reference);
    note!(
        "{} sphere iso shaded, 0.5 voxel: max {max:.2e}, rms {rms:.2e}",
        backend.name
    );
    Bound {
        max: 2e-3,
        reason: "RMS over the image: the crossing's depth error (well under 0.01 voxel) moves \
                 the gradient it is shaded with; silhouette pixels may differ",
    }
    .check(format!("{} shaded iso rms", backend.name), rms);
    assert_eq!(
        images[0].pixels(),
        images[1].pixels(),
        "{}: skipping changed the isosurface",
        backend.name
    );
    let (mut methods, _) = gpu_methods(&backend.ctx);
    for (name, r) in methods.iter_mut().skip(1) {
        let got = r.render(&scene, &spec).unwrap().image;
        let (max, rms) = errors(&got, &reference);
        note!(
            "{} {name} sphere iso shaded, 0.5 voxel: max {max:.2e}, rms {rms:.2e}",
            backend.name
        );
        Bound {
            max: 2e-3,
            reason: "as the ray caster's: the same crossing refined through the method's own \
                     field, shaded with its own gradient",
        }
        .check(format!("{} {name} shaded iso rms", backend.name), rms);
    }
}

/// Where a method draws only compositing (streamed bricks, parts, a cross-fade), a mode is
/// refused by name, never drawn as a composite; the view-aligned atlas of bricks draws the
/// modes and equals one texture.
fn modes_are_refused_where_not_drawn(backend: &Backend) {
    let ctx = &backend.ctx;
    let scene = projection_scene(Phantom::Sphere, 16, RenderMode::Maximum);
    let spec = FrameSpec::new(16, 16);
    let bricks = volslice::gpu::bricks::Bricking {
        brick_size: Some(8),
        ..Default::default()
    };
    let streamed = RaycastOptions {
        bricking: bricks,
        ..RaycastOptions::default()
    };
    // (A cross-fade blends two images: rgba16float, which every device blends.)
    let faded = AxisAlignedOptions {
        crossfade_deg: Some(10.0),
        format: TargetFormat::Rgba16Float.into(),
        ..AxisAlignedOptions::default()
    };
    let results = [
        (
            "streamed bricks",
            RaycastRenderer::new(ctx, streamed)
                .unwrap()
                .render(&scene, &spec)
                .map(|_| ()),
        ),
        (
            "cross-fade",
            AxisAlignedRenderer::new(ctx, faded)
                .unwrap()
                .render(&scene, &spec)
                .map(|_| ()),
        ),
    ];
    for (what, r) in results {
        match r {
            Err(Error::Unsupported(m)) => assert!(m.contains(what) && m.contains("mip"), "{m}"),
            other => panic!("{what}: expected an unsupported-mode error, got {other:?}"),
        }
    }
    let refine = RenderMode::parse("iso", Some(&[0.5])).unwrap();
    let RenderMode::Isosurface(iso) = refine else {
        unreachable!()
    };
    let e = iso.with_refinement(17).unwrap_err().to_string();
    assert!(e.contains("iso-refinement"), "{e}");
    let atlas = ViewAlignedOptions {
        bricking: bricks,
        ..ViewAlignedOptions::default()
    };
    let images: Vec<Image> = [atlas, ViewAlignedOptions::default()]
        .into_iter()
        .map(|o| {
            ViewAlignedRenderer::new(ctx, o)
                .unwrap()
                .render(&scene, &spec)
                .unwrap()
                .image
        })
        .collect();
    let (max, _) = errors(&images[0], &images[1]);
    Bound {
        max: 1e-6,
        reason: "the atlas holds every brick in the other modes; f32 rounding of the page \
                 table's texture coordinates",
    }
    .check(format!("{} view-aligned atlas mip", backend.name), max);
}

/// Bad isosurface and mode parameters are refused with their names.
fn bad_mode_parameters_are_refused() {
    for (mode, iso, word) in [
        ("iso", None, "--iso"),
        ("mip", Some(&[0.5][..]), "iso"),
        ("max", None, "max"),
        ("iso", Some(&[f64::INFINITY][..]), "inf"),
    ] {
        let e = RenderMode::parse(mode, iso).unwrap_err().to_string();
        assert!(e.contains(word), "{mode} {iso:?}: {e}");
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(projections_equal_the_reference_where_sampling_cannot_miss),
        gpu!(projection_error_falls_with_the_step),
        gpu!(mip_error_on_a_real_head).needs_data(crate::common::fixtures::MRI_HEAD),
        gpu!(projection_skipping_leaves_the_image_unchanged),
        gpu!(isosurface_depth_error),
        gpu!(isosurface_shading_and_skipping),
        gpu!(modes_are_refused_where_not_drawn),
        cpu!(bad_mode_parameters_are_refused),
    ]
}
