//! Numerical stability at the extremes, for every method: no panic, no error where the input is
//! valid, no NaN or infinite pixel, opacity within [0, 1], and every GPU method within a stated
//! bound of the f64 CPU reference rendered at the same sample distance. Inputs volslice must
//! refuse (NaN and infinite samples) are refused with an error, from memory and from files.
//!
//! Runs on every backend present: Vulkan (lavapipe) into rgba32float, GL (llvmpipe) into
//! rgba16float. Images are 32x32, volumes at most 32 voxels on a side.

use crate::common::fixtures::{constant_volume, one_point_tf};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::{comparison_format, tolerance, Metric};
use crate::common::Renderers;

use std::io::Write;

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::measure::metrics::compare_all;
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::render_reference;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::optics::{
    correct_opacity, correct_opacity_naive, extinction, segment_opacity, segment_opacity_f32,
};
use volslice::scene::phantom::Phantom;
use volslice::{
    Camera, ControlPoint, Error, FrameSpec, Image, Method, Renderer, ScalarData, Scene,
    TransferFunction, Volume,
};

const SIZE: u32 = 32;

/// The GPU methods' names, in the order of the bounds (raycast, axis, view).
const METHODS: [&str; 3] = ["raycast", "axis", "view"];

/// The GPU method `name` (one of [`METHODS`]), image-changing optimisations off.
fn renderer(ctx: &GpuContext, name: &str) -> Box<dyn Renderer> {
    let format = comparison_format(ctx);
    match name {
        "raycast" => {
            Box::new(RaycastRenderer::new(ctx, RaycastOptions::reference(format)).unwrap())
        }
        "axis" => Box::new(
            AxisAlignedRenderer::new(
                ctx,
                AxisAlignedOptions {
                    format: format.into(),
                    early_termination: volslice::scene::optics::Termination::Off,
                    ..Default::default()
                },
            )
            .unwrap(),
        ),
        "view" => Box::new(
            ViewAlignedRenderer::new(
                ctx,
                ViewAlignedOptions {
                    format: format.into(),
                    early_termination: volslice::scene::optics::Termination::Off,
                    ..Default::default()
                },
            )
            .unwrap(),
        ),
        _ => unreachable!("{name} is not one of {METHODS:?}"),
    }
}

/// The GPU methods, image-changing optimisations off, each a fresh renderer.
fn renderers(ctx: &GpuContext) -> Vec<(&'static str, Box<dyn Renderer>)> {
    METHODS.map(|name| (name, renderer(ctx, name))).into()
}

/// No NaN, no infinity, alpha in [0, 1] (a hair above 1 allowed for rounding), colour >= 0.
fn sane(img: &Image) -> Result<(), String> {
    for (i, p) in img.pixels().iter().enumerate() {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(format!("pixel {i} is {p:?}"));
        }
        if p[3] < -1e-6 || p[3] > 1.0 + 1e-3 || p[..3].iter().any(|c| *c < -1e-6) {
            return Err(format!("pixel {i} is {p:?}"));
        }
    }
    Ok(())
}

/// Largest absolute difference over all channels.
fn max_diff(a: &Image, b: &Image) -> f64 {
    let m = compare_all(a, b).unwrap();
    m.max_abs_color.max(m.max_abs_alpha)
}

/// One extreme case: the reference and every GPU method on `backend`, each sane and within
/// `bound` (per method: raycast, axis, view) of the reference at the same sample distance.
/// Returns the printed rows. The methods' renderers are kept in `kept` from case to case of a
/// trial, as a viewer keeps its renderer when the volume, camera or step changes: on the CPU
/// drivers a renderer's first frame compiles its pipelines (most of a second each), its later
/// frames take milliseconds; the first case of each trial is a fresh renderer's first frame.
fn case(
    backend: &Backend,
    kept: &mut Renderers,
    label: &str,
    scene: &Scene,
    spec: &FrameSpec,
    bound: [f64; 3],
) -> String {
    let (backend, ctx) = (backend.name, &backend.ctx);
    let reference =
        render_reference(scene, spec).unwrap_or_else(|e| panic!("{label}: reference: {e}"));
    sane(&reference).unwrap_or_else(|e| panic!("{label}: reference: {e}"));
    let mut out = String::new();
    let format = comparison_format(ctx);
    // Blending into rgba16float (GL) adds up to 2^-12 per blend over the slices of the
    // diagonal on top of the method's own error, and 4e-3 for its half-float rounding.
    let extra = if format == TargetFormat::Rgba32Float {
        0.0
    } else {
        let slices = 2.0 * scene.volume().bounding_radius() / spec.sample_distance(scene).unwrap();
        tolerance(Method::ViewAligned, format, Metric::Blending { slices }).max + 4e-3
    };
    for (i, name) in METHODS.into_iter().enumerate() {
        let frame = kept
            .get(name, || renderer(ctx, name))
            .render(scene, spec)
            .unwrap_or_else(|e| panic!("{label}: {backend} {name}: {e}"));
        sane(&frame.image).unwrap_or_else(|e| panic!("{label}: {backend} {name}: {e}"));
        let d = max_diff(&frame.image, &reference);
        let tol = bound[i] + extra;
        out += &format!(
            "  {label:<34} {backend:<6} {name:<8} max |diff| {d:>9.2e} (bound {tol:.1e})\n"
        );
        assert!(d <= tol, "{label}: {backend} {name}: {d} > {tol}\n{out}");
    }
    out
}

fn sphere_tf(max_opacity: f64, d0: Option<f64>) -> TransferFunction {
    TransferFunction::new(
        vec![
            ControlPoint {
                value: 0.0,
                color: [0.2, 0.4, 1.0],
                opacity: 0.0,
            },
            ControlPoint {
                value: 0.3,
                color: [1.0, 0.6, 0.3],
                opacity: 0.0,
            },
            ControlPoint {
                value: 1.0,
                color: [1.0, 1.0, 0.9],
                opacity: max_opacity,
            },
        ],
        d0,
    )
    .unwrap()
}

/// Bounds (raycast, axis, view) against the reference at the same sample distance on Vulkan
/// rgba32float. Measured 2026-12 on lavapipe over the ordinary cases below: raycast at most
/// 4e-6 (f32 and the LUT), axis 7.3e-3 and view 4.1e-3 (their sample lattices differ from the
/// reference's by up to half a step; the main diagonal is the worst). About 3x that.
const ORDINARY: [f64; 3] = [1e-4, 2e-2, 1.5e-2];

fn extreme_transfer_functions(backend: &Backend) {
    let test = "extreme_transfer_functions";
    let mut kept = Renderers::default();
    let sphere = std::sync::Arc::new(Phantom::Sphere.volume(16).unwrap());
    let spec = FrameSpec::new(SIZE, SIZE);
    let mut out = format!("{test}: sphere 16^3, 30/20 ortho, s = 0.5\n");
    for (label, tf, bound) in [
        // Opaque: the LUT caps the extinction at 64 / d0 (transfer::MAX_EXTINCTION), so a
        // half-voxel segment is opaque to f32 precision; measured view 1.05e-2 (which colour
        // the first opaque sample picks up depends on where the plane meets the ray).
        ("opacity 1", sphere_tf(1.0, Some(1.0)), ORDINARY),
        (
            "opacity 0.999999",
            sphere_tf(0.999_999, Some(1.0)),
            ORDINARY,
        ),
        // Nearly transparent: the expm1 series keeps the 5e-8 segment opacities; measured at
        // most 5.8e-9 on Vulkan.
        ("opacity 1e-7", sphere_tf(1e-7, Some(1.0)), [1e-6; 3]),
        ("opacity 0", sphere_tf(0.0, Some(1.0)), [0.0; 3]),
        // d0 = 1e-6: every sample with any opacity is opaque, so the image is the colour of
        // the first such sample, and slicing finds it up to half a step from where the
        // reference does (the TF's colour ramp makes that 0.2: measured axis 0.21, view 0.18).
        (
            "opacity unit distance 1e-6",
            sphere_tf(0.5, Some(1e-6)),
            [1e-4, 0.3, 0.3],
        ),
        // d0 = 1e6: sigma = 6.9e-7 per voxel; measured at most 3.3e-8.
        (
            "opacity unit distance 1e6",
            sphere_tf(0.5, Some(1e6)),
            [1e-6; 3],
        ),
    ] {
        let scene = Scene::new(sphere.clone(), tf).with_camera(Camera::orbit(30.0, 20.0));
        out += &case(backend, &mut kept, label, &scene, &spec, bound);
    }
    note!("{}", out.trim_end());
}

fn extreme_slice_counts_and_views(backend: &Backend) {
    let test = "extreme_slice_counts_and_views";
    let mut kept = Renderers::default();
    let p = Phantom::Sphere;
    let volume = std::sync::Arc::new(p.volume(16).unwrap());
    let diag = 2.0 * volume.bounding_radius();
    let mut out = format!("{test}: sphere 16^3\n");
    let base = Scene::new(volume.clone(), p.transfer_function());
    // One slice for the whole box: only sanity is required of slicing. Axis-aligned draws one
    // quad whose segment is capped at the box diagonal (measured 0.96 off at 30/20, exact
    // along z); view-aligned draws the planes its lattice puts inside the box, none when the
    // spacing exceeds the box's depth along the view (1.0 off along z: nothing drawn).
    let one_slice = [1e-4, 1.0, 1.0];
    // Thousands of slices: f32 blending of 5e-4-opaque slices, measured at most 6.4e-5.
    let many = [1e-4, 5e-4, 5e-4];
    for (label, cam, s, bound) in [
        (
            "1 slice (s = diagonal)",
            Camera::orbit(30.0, 20.0),
            diag,
            one_slice,
        ),
        ("1 slice along z", Camera::orbit(0.0, 0.0), diag, one_slice),
        (
            "4096 slices along z",
            Camera::orbit(0.0, 0.0),
            16.0 / 4096.0,
            many,
        ),
        (
            "7000 slices oblique",
            Camera::orbit(30.0, 20.0),
            diag / 7000.0,
            many,
        ),
        (
            "grazing el 89.99",
            Camera::orbit(30.0, 89.99),
            0.5,
            ORDINARY,
        ),
        (
            "grazing el -89.99 persp",
            Camera::orbit(-60.0, -89.99).with_perspective(50.0),
            0.5,
            ORDINARY,
        ),
        ("along +z", Camera::orbit(0.0, 0.0), 0.5, ORDINARY),
        ("along -x", Camera::orbit(90.0, 0.0), 0.5, ORDINARY),
        ("along -y (el 90)", Camera::orbit(0.0, 90.0), 0.5, ORDINARY),
        (
            "along +y (el -90) persp",
            Camera::orbit(0.0, -90.0).with_perspective(60.0),
            0.5,
            ORDINARY,
        ),
        (
            "az 45 el 0 (switch)",
            Camera::orbit(45.0, 0.0),
            0.5,
            ORDINARY,
        ),
        (
            "main diagonal",
            Camera::orbit(45.0, 35.264_389_682_754_654),
            0.5,
            ORDINARY,
        ),
        (
            "main diagonal persp",
            Camera::orbit(-135.0, -35.264_389_682_754_654).with_perspective(60.0),
            0.5,
            ORDINARY,
        ),
    ] {
        let scene = base.clone().with_camera(cam);
        let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(s);
        out += &case(backend, &mut kept, label, &scene, &spec, bound);
    }
    note!("{}", out.trim_end());
}

/// A sample distance past the box diagonal is the diagonal (FrameSpec::sample_distance): one
/// sample over each ray's chord either way. At 1e39 (beyond f32) every method used to render an
/// empty image with success (issue 37); now each gives its image at the diagonal, which is not
/// empty.
fn sample_distance_past_the_diagonal(backend: &Backend) {
    let p = Phantom::Sphere;
    let volume = std::sync::Arc::new(p.volume(16).unwrap());
    let diag = 2.0 * volume.bounding_radius();
    let scene = Scene::new(volume, p.transfer_function()).with_camera(Camera::orbit(30.0, 20.0));
    for (name, mut r) in renderers(&backend.ctx) {
        for s in [1e39, 1e308] {
            let far = r
                .render(&scene, &FrameSpec::new(SIZE, SIZE).with_sample_distance(s))
                .unwrap();
            let at = r
                .render(
                    &scene,
                    &FrameSpec::new(SIZE, SIZE).with_sample_distance(diag),
                )
                .unwrap()
                .image;
            let covered = far.image.pixels().iter().filter(|p| p[3] > 1e-3).count();
            let d = max_diff(&far.image, &at);
            note!(
                "{} {name} at s = {s:e}: {covered} pixels covered, max |diff| to s = diagonal {d:.1e}",
                backend.name
            );
            assert!(covered > 10, "{name} at {s:e}: an empty image");
            assert!(d < 1e-6, "{name} at {s:e}: {d} off the diagonal's image");
        }
    }
}

/// An orthographic image does not depend on the eye's distance: at 1e9 (issue 37: every GPU
/// method drew nothing) each method draws what it draws at the fitted distance.
fn orthographic_eye_far_away(backend: &Backend) {
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(16).unwrap(), p.transfer_function());
    let fitted = scene.clone().with_camera(Camera::orbit(30.0, 20.0));
    let far = scene.with_camera(Camera::orbit(30.0, 20.0).with_distance(1e9));
    let spec = FrameSpec::new(SIZE, SIZE);
    for (name, mut r) in renderers(&backend.ctx) {
        let a = r.render(&fitted, &spec).unwrap().image;
        let b = r.render(&far, &spec).unwrap().image;
        let covered = b.pixels().iter().filter(|p| p[3] > 1e-3).count();
        let d = max_diff(&a, &b);
        note!(
            "{} {name}: orthographic eye at 1e9: {covered} pixels covered, max |diff| {d:.1e}",
            backend.name
        );
        assert!(covered > 10, "{name}: an empty image");
        assert!(d < 1e-5, "{name}: {d} off the fitted camera's image");
    }
}

fn degenerate_volumes(backend: &Backend) {
    let test = "degenerate_volumes";
    let mut kept = Renderers::default();
    let mut out = format!("{test}\n");
    let ramp = |dims: [u32; 3]| {
        let n: usize = dims.iter().map(|&d| d as usize).product();
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::F32((0..n).map(|i| i as f32 / n as f32).collect()),
        )
        .unwrap()
    };
    let tf = TransferFunction::ramp(0.0, 1.0, 0.3).unwrap();
    // Boxes one voxel thin: slicing's partial segments at the faces are most of the ray, so
    // its placement error is large (measured up to 0.18 for a 1x1x1 box at 30/20). 0.25.
    let thin = [1e-4, 0.25, 0.25];
    for (label, volume, tf, bound) in [
        ("1x1x32 ramp", ramp([1, 1, 32]), tf.clone(), thin),
        ("32x32x1 ramp", ramp([32, 32, 1]), tf.clone(), thin),
        (
            "1x1x1",
            constant_volume([1, 1, 1], 0.5),
            one_point_tf(0.5, [1.0, 0.5, 0.2], 0.3, None),
            thin,
        ),
        // Constant: the value range is empty, the LUT holds one value; measured up to 5.6e-2
        // for axis at 100/-50 (segments at the side faces).
        (
            "constant 16^3",
            constant_volume([16; 3], 0.5),
            one_point_tf(0.5, [1.0, 0.5, 0.2], 0.1, None),
            [1e-4, 0.1, 0.1],
        ),
        (
            "constant 16^3 at 0",
            constant_volume([16; 3], 0.0),
            tf.clone(),
            [0.0; 3],
        ),
        // 48 square layers: a multiple of 6, which wgpu's GL backend made a cube map.
        (
            "sphere 48^3",
            Phantom::Sphere.volume(48).unwrap(),
            Phantom::Sphere.transfer_function(),
            ORDINARY,
        ),
    ] {
        let volume = std::sync::Arc::new(volume);
        for cam in [
            Camera::orbit(0.0, 0.0),
            Camera::orbit(30.0, 20.0),
            Camera::orbit(100.0, -50.0).with_perspective(40.0),
        ] {
            let scene = Scene::new(volume.clone(), tf.clone()).with_camera(cam);
            let l = format!("{label} {}/{}", cam.azimuth_deg, cam.elevation_deg);
            // Looking down z at the 1x1x32 box, the box edges fall 4.7e-4 px from the centres
            // of four pixels: the reference's rays miss them. The rasteriser (8 sub-pixel bits)
            // used to cover one with the axis-aligned quad (0.994 at pixel (15, 15)); the
            // slice shader now discards fragments outside the box, so the general bound holds.
            out += &case(
                backend,
                &mut kept,
                &l,
                &scene,
                &FrameSpec::new(SIZE, SIZE),
                bound,
            );
        }
    }
    // A sample distance beyond the box's depth along the view: view-aligned slicing used to
    // put no plane inside the box (an empty image, max error 0.29 here); its spacing is now the
    // depth, one plane through the middle whose fragments take each ray's whole chord, like
    // the reference's single segment. Looking down z at the one-voxel slab, that plane is
    // exactly the reference's sample: measured 1.2e-7 (view), 2.1e-7 (axis, one layer).
    let scene = Scene::new(std::sync::Arc::new(ramp([32, 32, 1])), tf.clone())
        .with_camera(Camera::orbit(0.0, 0.0));
    let spec = FrameSpec::new(SIZE, SIZE).with_sample_distance(4.0);
    out += &case(
        backend,
        &mut kept,
        "32x32x1 at 0/0, step 4 voxels",
        &scene,
        &spec,
        [1e-4, 1e-4, 1e-4],
    );
    note!("{}", out.trim_end());
}

fn camera_inside_and_on_the_surface(backend: &Backend) {
    let test = "camera_inside_and_on_the_surface";
    let mut kept = Renderers::default();
    let p = Phantom::Sphere;
    let volume = std::sync::Arc::new(p.volume(16).unwrap());
    let r = volume.bounding_radius();
    let base = Scene::new(volume.clone(), p.transfer_function());
    let mut out = format!("{test}: sphere 16^3 (box half extent 8)\n");
    // Measured: axis 1.4e-2 inside (ortho) and 8.0e-2 with the eye on a corner (perspective
    // rays fan out over 60 degrees from one stack), the others below 1e-2.
    let inside = [1e-4, 0.12, 2e-2];
    for (label, cam) in [
        (
            "inside, persp 70",
            Camera::orbit(20.0, 10.0)
                .with_perspective(70.0)
                .with_distance(0.3 * r),
        ),
        (
            "inside, ortho",
            Camera::orbit(-40.0, 25.0).with_distance(0.2 * r),
        ),
        (
            "at the centre, persp 90",
            Camera::orbit(10.0, 5.0)
                .with_perspective(90.0)
                .with_distance(0.0),
        ),
        (
            "on the +z face, persp 60",
            Camera::orbit(0.0, 0.0)
                .with_perspective(60.0)
                .with_distance(8.0),
        ),
        (
            "on the +z face, ortho",
            Camera::orbit(0.0, 0.0).with_distance(8.0),
        ),
        (
            "on the +x face, oblique persp",
            Camera {
                target: glam::DVec3::new(-4.0, 0.0, 0.0),
                ..Camera::orbit(90.0, 0.0)
                    .with_perspective(60.0)
                    .with_distance(12.0)
            },
        ),
        (
            "on a corner, persp 60",
            Camera::orbit(45.0, 35.264_389_682_754_654)
                .with_perspective(60.0)
                .with_distance(r),
        ),
    ] {
        let scene = base.clone().with_camera(cam);
        out += &case(
            backend,
            &mut kept,
            label,
            &scene,
            &FrameSpec::new(SIZE, SIZE),
            inside,
        );
    }
    note!("{}", out.trim_end());
}

/// NaN and infinite samples are refused when the volume is made, from memory and from files.
fn non_finite_data_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bad) in [
        ("NaN", f32::NAN),
        ("+inf", f32::INFINITY),
        ("-inf", f32::NEG_INFINITY),
    ] {
        let mut data = vec![0.25f32; 4 * 3 * 2];
        data[5] = bad;
        let e = Volume::new([4, 3, 2], [1.0; 3], ScalarData::F32(data.clone())).unwrap_err();
        assert!(matches!(e, Error::InvalidVolume(_)), "{name}: {e}");
        assert!(e.to_string().contains("sample 5"), "{name}: {e}");
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        // NRRD, attached raw samples.
        let nrrd = dir.path().join("bad.nrrd");
        let mut f = std::fs::File::create(&nrrd).unwrap();
        f.write_all(
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n\n",
        )
        .unwrap();
        f.write_all(&bytes).unwrap();
        drop(f);
        let e = volslice::io::read_volume(&nrrd).unwrap_err();
        note!("{name} in a NRRD file: {e}");
        assert!(e.to_string().contains("sample 5"), "{name}: {e}");
        // Raw brick.
        let raw = dir.path().join("bad.raw");
        std::fs::write(&raw, &bytes).unwrap();
        let e = volslice::io::read_raw(
            &raw,
            [4, 3, 2],
            volslice::ScalarType::F32,
            [1.0; 3],
            volslice::io::Endian::Little,
        )
        .unwrap_err();
        note!("{name} in a raw file: {e}");
        assert!(e.to_string().contains("sample 5"), "{name}: {e}");
        // The same files with the sample made finite load.
        let mut good = data.clone();
        good[5] = 0.5;
        let gb: Vec<u8> = good.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(&raw, &gb).unwrap();
        volslice::io::read_raw(
            &raw,
            [4, 3, 2],
            volslice::ScalarType::F32,
            [1.0; 3],
            volslice::io::Endian::Little,
        )
        .unwrap();
    }
}

/// The opacity-correction forms against each other: the stable f64 form, the textbook form,
/// the extinction form and its f32 twin (the WGSL form's CPU copy).
fn opacity_correction_forms_agree() {
    let mut out = String::from("opacity_correction_forms_agree: worst relative differences to correct_opacity (f64 stable)\n");
    let (mut worst_ext, mut worst_f32, mut worst_naive) = (0.0f64, 0.0f64, 0.0f64);
    for &a in &[1e-9, 1e-6, 1e-3, 0.02, 0.1, 0.5, 0.9, 0.999, 0.999_999] {
        for &r in &[1e-6, 1e-3, 0.0625, 0.5, 1.0, 2.0, 37.0, 1e3] {
            let stable = correct_opacity(a, r);
            let ext = segment_opacity(extinction(a, 1.0), r);
            let f32v = f64::from(segment_opacity_f32(extinction(a, 1.0) as f32, r as f32));
            let naive = correct_opacity_naive(a, r);
            let rel = |x: f64| ((x - stable) / stable).abs();
            worst_ext = worst_ext.max(rel(ext));
            worst_f32 = worst_f32.max(rel(f32v));
            // The textbook form is exact only where a r is not tiny: 1 - (1 - a)^r rounds
            // 1 - a to 1 + eps, an absolute error of about eps / (a r) relative.
            if a * r > 1e-6 {
                worst_naive = worst_naive.max(rel(naive));
            }
            out += &format!(
                "  a {a:<9e} r {r:<7e}: stable {stable:.6e} ext {:.1e} f32 {:.1e} naive {:.1e}\n",
                rel(ext),
                rel(f32v),
                rel(naive)
            );
        }
    }
    let naive_tiny = ((correct_opacity_naive(1e-9, 1e-3) - correct_opacity(1e-9, 1e-3))
        / correct_opacity(1e-9, 1e-3))
    .abs();
    out += &format!("  worst: extinction form {worst_ext:.1e}, f32 form {worst_f32:.1e}, naive (a r > 1e-6) {worst_naive:.1e}; naive at a = 1e-9, r = 1e-3: {naive_tiny:.1e}\n");
    note!("{}", out.trim_end());
    // Measured 2026-12: the extinction form is the stable form rearranged (0 difference); the
    // f32 form within 2.2e-7 (its documented error is about 5e-7); the textbook form within
    // 2.8e-8 where a r > 1e-6 and off by far more where a r is tiny.
    assert!(worst_ext < 1e-14, "{worst_ext}");
    assert!(worst_f32 < 5e-7, "{worst_f32}");
    assert!(worst_naive < 1e-7, "{worst_naive}");
    assert!(naive_tiny > 1e-6, "{naive_tiny}");
}

/// The WGSL opacity form through renders of a constant box with tiny opacity, against the f64
/// closed form `1 - (1 - a)^(L / d0)`.
fn wgsl_opacity_form_on_a_constant_box(backend: &Backend) {
    let test = "wgsl_opacity_form_on_a_constant_box";
    let mut out = format!("{test}: 16^3 box seen along z (L = 16, d0 = 1), s = 0.5: relative alpha error at the centre pixel\n");
    let (backend, ctx) = (backend.name, &backend.ctx);
    let mut kept = Renderers::default();
    for a in [1e-7, 1e-5, 1e-3, 0.1, 0.9] {
        let scene = Scene::new(
            constant_volume([16; 3], 0.5),
            one_point_tf(0.5, [1.0; 3], a, Some(1.0)),
        )
        .with_camera(Camera::orbit(0.0, 0.0));
        let exact = correct_opacity(a, 16.0);
        let spec = FrameSpec::new(SIZE, SIZE);
        let reference = render_reference(&scene, &spec).unwrap();
        let rel = |img: &Image| (f64::from(img.get(SIZE / 2, SIZE / 2)[3]) - exact).abs() / exact;
        out += &format!(
            "  {backend:<6} a {a:<6e} exact {exact:.6e} reference {:.1e}",
            rel(&reference)
        );
        // The image holds f32.
        assert!(rel(&reference) < 1e-7);
        let format = comparison_format(ctx);
        for name in METHODS {
            let img = kept
                .get(name, || renderer(ctx, name))
                .render(&scene, &spec)
                .unwrap()
                .image;
            sane(&img).unwrap();
            let e = rel(&img);
            out += &format!(" {name} {e:.1e}");
            if format == TargetFormat::Rgba32Float {
                // Measured at most 5.6e-7 (32 f32 blends); the naive 1 - exp(-x) in f32
                // would lose all of a = 1e-7 (x = 5e-8 per segment).
                assert!(e < 2e-6, "{backend} {name} a {a}: {e}");
            } else {
                // rgba16float: 32 blends rounded to 2^-12 at most each (and subnormal
                // halves flushed: a = 1e-7 is lost entirely on llvmpipe).
                let abs = e * exact;
                assert!(abs < 32.0 * 2f64.powi(-12), "{backend} {name} a {a}: {abs}");
            }
        }
        out += "\n";
    }
    note!("{}", out.trim_end());
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(extreme_transfer_functions),
        gpu!(extreme_slice_counts_and_views),
        gpu!(sample_distance_past_the_diagonal),
        gpu!(orthographic_eye_far_away),
        gpu!(degenerate_volumes),
        gpu!(camera_inside_and_on_the_surface),
        cpu!(non_finite_data_is_refused),
        cpu!(opacity_correction_forms_agree),
        gpu!(wgsl_opacity_form_on_a_constant_box),
    ]
}
