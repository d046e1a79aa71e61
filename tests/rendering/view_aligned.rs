//! View-aligned slicing against the f64 CPU reference, on every backend present.
//!
//! What the error is made of: slicing samples each ray where it meets the planes (a lattice
//! anchored at the box, `s` apart along `forward`), the reference at the midpoints of segments
//! of length `h` measured from each ray's entry point. The two sample sets differ by up to
//! `h / 2` along each ray, so even at `s = h` they differ by a first-order term in `h`; both
//! converge to the same integral, so against a reference at a fine step the slicing error
//! falls as the slices get denser. On top come f32 arithmetic, the 4096-entry LUT, the volume
//! format (r32float on Vulkan, r16float on GL) and blending into the target format.

use crate::common::fixtures::constant_box;
use crate::common::harness::{gpu, note, Backend, Test};
use crate::common::tolerance::{tolerance, Metric};

use glam::DVec3;
use volslice::gpu::{GpuContext, TargetFormat};
use volslice::methods::reference::{ray_box, render_reference};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::optics::OpacityCorrection;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Method, Renderer, Scene};

/// The most accurate target: rgba32float on every backend, blended by the hardware on Vulkan
/// and composited in the shader on GL (which cannot blend it).
const FORMAT: TargetFormat = TargetFormat::Rgba32Float;

/// Bound on what blending into `format` adds over `slices` slices along a ray.
fn blend_bound(format: TargetFormat, slices: f64) -> f32 {
    tolerance(Method::ViewAligned, format, Metric::Blending { slices }).max as f32
}

fn slicer(ctx: &GpuContext, format: TargetFormat, correction: bool) -> ViewAlignedRenderer {
    ViewAlignedRenderer::new(
        ctx,
        ViewAlignedOptions {
            format: format.into(),
            opacity_correction: if correction {
                OpacityCorrection::Auto
            } else {
                OpacityCorrection::Off
            },
            // Culling's bounded error (1 - T, tests/rendering/skipping.rs) is left out: these bounds
            // are slicing's and rounding's.
            early_termination: volslice::scene::optics::Termination::Off,
            ..ViewAlignedOptions::default()
        },
    )
    .unwrap()
}

/// Max and mean of |a - b| over all channels and pixels, and the pixel of the max.
fn diff(a: &Image, b: &Image) -> (f32, f32, usize) {
    let d = crate::common::diff(a, b);
    (d.max as f32, d.mean as f32, d.at)
}

/// A box of constant extinction: every ray's fragments add up to its length inside the box,
/// so slicing is exact wherever a ray meets at least one plane, at any angle, in both
/// projections, and with the camera inside the box.
fn constant_box_is_exact_at_any_angle(backend: &Backend) {
    let test = "constant_box_is_exact_at_any_angle";
    let s = 0.5;
    let spec = FrameSpec::new(48, 40).with_sample_distance(s);
    let mut scene = constant_box(24, 0.05);
    let cams = [
        Camera::orbit(0.0, 0.0),
        Camera::orbit(45.0, 35.264),
        Camera::orbit(31.0, -17.0),
        Camera::orbit(-120.0, 60.0).with_perspective(60.0),
        Camera::orbit(10.0, 5.0)
            .with_perspective(100.0)
            .with_distance(30.0),
        // Inside the box, near plane 0.5 voxel in front of the eye.
        Camera {
            near: Some(0.5),
            ..Camera::orbit(20.0, 10.0)
                .with_perspective(90.0)
                .with_distance(4.0)
        },
    ];
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = FORMAT;
    let mut va = slicer(ctx, format, true);
    for cam in cams {
        scene.camera = cam;
        let frame = va.render(&scene, &spec).unwrap();
        let reference = render_reference(&scene, &spec).unwrap();
        let camf = scene.camera_frame(spec.width, spec.height).unwrap();
        let (bmin, bmax) = (scene.volume().box_min(), scene.volume().box_max());
        let mut worst = 0.0f32;
        let mut worst_short = 0.0f32;
        for y in 0..spec.height {
            for x in 0..spec.width {
                let ray = camf.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let len = ray_box(&ray, bmin, bmax).map_or(0.0, |(a, b)| b - a.max(0.0));
                let (p, q) = (frame.image.get(x, y), reference.get(x, y));
                let d = (0..4).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max);
                // A ray shorter than two slabs may pass between planes (nothing drawn).
                if len >= 2.0 * s {
                    worst = worst.max(d);
                } else {
                    worst_short = worst_short.max(d);
                }
            }
        }
        note!(
            "{test}: {name} {}: {cam:?}: max error {worst:.2e} (rays >= 2 slabs), {worst_short:.2e} (shorter)",
            format.name()
        );
        // Measured max 2.7e-6 (rgba32float, Vulkan; 1e-5 leaves 4x) and 8.6e-3 (rgba16float,
        // GL, under the derived 2.1e-2 for the 85 slices of the box diagonal).
        let diag = 2.0 * scene.volume().bounding_radius();
        let tol = blend_bound(format, diag / s + 2.0);
        assert!(worst <= tol, "{name}: {cam:?}: {worst} > {tol}");
        // A ray shorter than 2 slabs loses at most the opacity of 2 slabs, 1-(0.95)^(2s).
        assert!(worst_short <= 0.051 + tol, "{name}: {cam:?}: {worst_short}");
        assert_eq!(
            frame.stats.slices,
            Some(va.geometry().slices().len() as u32)
        );
    }
}

/// The sphere phantom in both projections, with and without shading: against the reference at
/// the same step, and against a fine reference, where the error must fall as slices get denser.
fn matches_reference_and_converges(backend: &Backend) {
    let test = "matches_reference_and_converges";
    let p = Phantom::Sphere;
    let volume = std::sync::Arc::new(p.volume(32).unwrap());
    let (w, h) = (48, 48);
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = FORMAT;
    let mut va = slicer(ctx, format, true);
    for (label, cam, light) in crate::common::fixtures::view_aligned_views() {
        let scene = Scene::new(volume.clone(), p.transfer_function())
            .with_camera(cam)
            .with_light(light);
        let fine =
            render_reference(&scene, &FrameSpec::new(w, h).with_sample_distance(0.0625)).unwrap();
        let mut means = vec![];
        for s in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(w, h).with_sample_distance(s);
            let img = va.render(&scene, &spec).unwrap().image;
            assert!(img.is_finite());
            let same = render_reference(&scene, &spec).unwrap();
            let (max_same, mean_same, at) = diff(&img, &same);
            let (max_fine, mean_fine, _) = diff(&img, &fine);
            let (ref_max, ref_mean, _) = diff(&same, &fine);
            note!(
                "{test}: {name} {} {label} s={s}: vs reference at h=s max {max_same:.2e} \
                 (pixel {at}) mean {mean_same:.2e}; vs fine reference max {max_fine:.2e} \
                 mean {mean_fine:.2e} (reference at h=s vs fine: max {ref_max:.2e} mean \
                 {ref_mean:.2e})",
                format.name()
            );
            // Measured on Vulkan rgba32float: max 7.8e-3 at s = 1, 2.4e-3 at s = 0.5,
            // 6.3e-4 at s = 0.25, about the reference's own error at h = s against the fine
            // one (the sample-placement term), falling as s^2; GL (rgba32float composited
            // in the shader) 7.5e-3, 2.4e-3, 6.7e-4 unshaded. Bound: 0.016 s^2 (1.6x to 2x
            // the measurement) plus the blending bound.
            let diag = 2.0 * volume.bounding_radius();
            let tol = (0.016 * s * s) as f32 + blend_bound(format, diag / s + 2.0);
            // GL filters no r32float, so its volume is R16Float: central differences of
            // 11-bit values move the headlight's normals, a floor that does not fall with s
            // (measured on llvmpipe: max 1.3e-2 to 1.5e-2 shaded, at every s; unshaded
            // the same as Vulkan).
            let volume_floor = if light.is_some() && !ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
                2e-2
            } else {
                0.0
            };
            let tol = tol + volume_floor;
            assert!(max_same <= tol, "{name} {label} s={s}: {max_same} > {tol}");
            means.push(mean_fine);
        }
        // Denser slices, smaller error against the converged integral.
        assert!(
            means[0] > means[1] && means[1] > means[2],
            "{name} {label}: mean errors vs fine {means:?} do not fall"
        );
    }
}

/// Under a wide-FOV perspective, rays away from the image centre cross each slab over
/// `s / cos(phi)`. Without correction they get the opacity of `s`; the error grows with the
/// distance from the centre, and per-fragment correction removes it.
fn opacity_correction_removes_the_perspective_error(backend: &Backend) {
    let test = "opacity_correction_removes_the_perspective_error";
    let mut scene = constant_box(24, 0.04);
    scene.camera = Camera::orbit(0.0, 0.0)
        .with_perspective(100.0)
        .with_distance(14.0);
    let spec = FrameSpec::new(48, 48).with_sample_distance(0.5);
    let reference = render_reference(&scene, &spec).unwrap();
    let rings = 4;
    let ring_errors = |img: &Image| {
        let mut sum = vec![0.0f64; rings];
        let mut count = vec![0usize; rings];
        let (cx, cy) = (f64::from(spec.width) / 2.0, f64::from(spec.height) / 2.0);
        for y in 0..spec.height {
            for x in 0..spec.width {
                let r = ((f64::from(x) + 0.5 - cx).hypot(f64::from(y) + 0.5 - cy)) / cx;
                let ring = ((r * rings as f64) as usize).min(rings - 1);
                let (p, q) = (img.get(x, y), reference.get(x, y));
                if q[3] > 0.0 {
                    sum[ring] += f64::from((p[3] - q[3]).abs());
                    count[ring] += 1;
                }
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(s, &c)| s / c.max(1) as f64)
            .collect::<Vec<_>>()
    };
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = FORMAT;
    let on = ring_errors(
        &slicer(ctx, format, true)
            .render(&scene, &spec)
            .unwrap()
            .image,
    );
    let off = ring_errors(
        &slicer(ctx, format, false)
            .render(&scene, &spec)
            .unwrap()
            .image,
    );
    note!("{test}: {name} {}: mean alpha error by ring (centre first): corrected {on:.3?}, uncorrected {off:.3?}", format.name());
    // Uncorrected, alpha is 1-(1-a)^(L cos(phi)) instead of 1-(1-a)^L: near zero at the
    // centre, growing outward (measured 8e-3, 3.6e-2, 7.8e-2, 1.3e-1 by ring on both
    // backends). Corrected, every ring is at the blending floor (measured 1e-6 on Vulkan
    // rgba32float, up to 4.6e-3 on GL rgba16float; bound: blend_bound over the 85 slices
    // of the box diagonal).
    let floor = blend_bound(format, 85.0);
    for (r, e) in on.iter().enumerate() {
        assert!(*e <= f64::from(floor), "{name}: corrected ring {r}: {e}");
    }
    for r in 1..rings {
        assert!(
            off[r] > off[r - 1],
            "{name}: uncorrected error must grow outward: {off:?}"
        );
    }
    let worst_on = on.iter().copied().fold(0.0, f64::max);
    assert!(
        off[rings - 1] > 10.0 * worst_on,
        "{name}: {off:?} vs {on:?}"
    );
}

/// Camera inside the volume: slices nearer than the near plane are not drawn, nothing behind
/// the eye is, and the image matches the reference (which starts its rays on the near plane).
fn camera_inside_the_volume(backend: &Backend) {
    let test = "camera_inside_the_volume";
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(32).unwrap(), p.transfer_function()).with_camera(Camera {
        near: Some(1.0),
        ..Camera::orbit(25.0, 10.0)
            .with_perspective(80.0)
            .with_distance(6.0)
    });
    let spec = FrameSpec::new(40, 40).with_sample_distance(0.5);
    let reference = render_reference(&scene, &spec).unwrap();
    let cam = scene.camera_frame(40, 40).unwrap();
    assert!(
        scene.volume().box_min().cmplt(cam.eye).all()
            && cam.eye.cmplt(scene.volume().box_max()).all()
    );
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = FORMAT;
    let mut va = slicer(ctx, format, true);
    let frame = va.render(&scene, &spec).unwrap();
    for sl in va.geometry().slices() {
        assert!(
            sl.depth >= cam.near,
            "a slice at depth {} is nearer than near",
            sl.depth
        );
    }
    let nearest = va.geometry().slices().last().unwrap().depth;
    assert!(nearest < cam.near + 0.5, "{nearest}");
    let (max, mean, at) = diff(&frame.image, &reference);
    note!(
        "{test}: {name} {}: max {max:.2e} (pixel {at}) mean {mean:.2e}",
        format.name()
    );
    // Measured max 4.1e-5 on Vulkan rgba32float (the sphere's inside is smooth here, so
    // the placement term is small; 2e-4 leaves 5x) and 1.4e-3 on GL rgba16float (under
    // the blending bound for the at most 60 slices between near plane and box).
    let tol = 2e-4 + blend_bound(format, 60.0);
    assert!(max <= tol, "{name}: {max} > {tol}");
    // The whole field of view sees the inside of the sphere shell.
    assert!(frame.image.pixels().iter().all(|p| p[3] > 0.0));
}

fn stats_and_memory(backend: &Backend) {
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(16).unwrap(), p.transfer_function());
    let spec = FrameSpec::new(32, 24);
    let (name, ctx) = (backend.name, &backend.ctx);
    let format = FORMAT;
    let mut va = slicer(ctx, format, true);
    let frame = va.render(&scene, &spec).unwrap();
    let st = frame.stats;
    assert!(
        st.slices.unwrap() > 0 && st.geometry_cpu.is_some(),
        "{name}: {st:?}"
    );
    let voxel = va.options().volume_format.map_or(
        if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
            4
        } else {
            2
        },
        |f| f.bytes(),
    );
    let fixed = 16u64.pow(3) * voxel
        + 4096 * 16
        + 32 * 24
            * if format == TargetFormat::Rgba32Float {
                16
            } else {
                8
            };
    assert!(
        st.gpu_memory_bytes > fixed,
        "{name}: {} <= {fixed}",
        st.gpu_memory_bytes
    );
    assert!(
        st.gpu_memory_bytes < fixed + (1 << 20),
        "{name}: {}",
        st.gpu_memory_bytes
    );
    // An empty view (box behind the camera) renders transparent without error.
    let mut away = scene.clone();
    away.camera = Camera {
        target: DVec3::new(0.0, 0.0, 100.0),
        ..Camera::orbit(180.0, 0.0)
            .with_distance(1.0)
            .with_perspective(40.0)
    };
    let img = va.render(&away, &spec).unwrap().image;
    assert!(img.pixels().iter().all(|p| *p == [0.0; 4]), "{name}");
    assert_eq!(va.geometry().slices().len(), 0);
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(constant_box_is_exact_at_any_angle),
        gpu!(matches_reference_and_converges),
        gpu!(opacity_correction_removes_the_perspective_error),
        gpu!(camera_inside_the_volume),
        gpu!(stats_and_memory),
    ]
}
