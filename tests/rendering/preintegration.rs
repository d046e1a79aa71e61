//! Pre-integrated classification: each GPU method against the CPU reference's pre-integrated
//! mode at the same step (the bounds of post-classification), skipping exact under it, and the
//! slicers exact on a z-layered slab where the scalar is linear between voxel centres.

use crate::common::fixtures::{cameras, phantom_scene};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::{comparison_format, tolerance, Metric};

use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::pixel_ray;
use volslice::methods::reference::{ReferenceOptions, ReferenceRenderer};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::scene::preintegration::{slab, table_size, Classification, PreintegrationTable};
use volslice::{
    Camera, FrameSpec, Image, Light, Method, Renderer, ScalarData, Scene, TransferFunction, Volume,
};

const PRE: Classification = Classification::PreIntegrated;

fn reference(scene: &Scene, spec: &FrameSpec, classification: Classification) -> Image {
    ReferenceRenderer::with_options(ReferenceOptions {
        classification: classification.into(),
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
        // u8 data for shading, as tests/rendering/raycast.rs shades: on GL the R16Float volume then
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
            classification: PRE.into(),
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
            let d = crate::common::diff(&got, &want);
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
            tol.check(format!("{name} {view}, at pixel {}", d.at), d.max);
        }
    }
}

fn raycast_skipping_changes_no_pixel(b: &Backend) {
    let (format, volume) = formats(&b.ctx);
    let rounding = tolerance(Method::Raycast, format, Metric::Rounding);
    // With jitter too: the lattice's phase shifts per pixel, and the leaps must land on it.
    for jitter in [false, true] {
        raycast_skipping_is_exact(b, format, volume, rounding.max, jitter);
    }
}

fn raycast_skipping_is_exact(
    b: &Backend,
    format: TargetFormat,
    volume: VolumeFormat,
    rounding: f64,
    jitter: bool,
) {
    let opts = |skip| RaycastOptions {
        classification: PRE.into(),
        volume_format: Some(volume),
        empty_space_skipping: skip,
        jitter,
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
            let d = crate::common::diff(&a, &c);
            assert!(a.pixels().iter().any(|p| p[3] > 0.05), "{view}: empty");
            assert!(
                d.max <= rounding,
                "{view} h={h} jitter {jitter}: {} at {}",
                d.max,
                d.at
            );
        }
    }
}

/// The issue's claim on the CPU: against the post-classified reference at a fine step (0.02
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

/// Both slicers, post-classified and pre-integrated, each against the CPU reference with the
/// same classification at the same step.
fn slicers_match_the_preintegrated_reference(b: &Backend) {
    for method in [Method::ViewAligned, Method::AxisAligned] {
        slicer_matches_the_preintegrated_reference(b, method);
    }
}

/// One view of [`slicer_matches_the_preintegrated_reference`]: the scene's name, the view's,
/// the step, the scene and its frame, and the CPU reference pre-integrated and post-classified.
struct SlicerCase {
    name: &'static str,
    view: &'static str,
    s: f64,
    scene: Scene,
    spec: FrameSpec,
    pre: Image,
    post: Image,
}

/// The cases of [`slicer_matches_the_preintegrated_reference`]: every scene of [`scenes`] at
/// every view of `cameras` at steps 0.5 and 1.5, with both references. They depend on neither
/// the slicer nor the backend, so they are rendered once per binary and shared by both
/// slicers and both backends' trials (each rendered them twice, once per slicer, before).
fn slicer_cases() -> &'static [SlicerCase] {
    static CASES: std::sync::OnceLock<Vec<SlicerCase>> = std::sync::OnceLock::new();
    CASES.get_or_init(|| {
        let mut cases = Vec::new();
        for (name, scene) in scenes() {
            for (view, cam) in cameras(scene.volume().bounding_radius()) {
                let scene = scene.clone().with_camera(cam);
                for s in [0.5, 1.5] {
                    let spec = FrameSpec::new(24, 24).with_sample_distance(s);
                    let pre = reference(&scene, &spec, PRE);
                    let post = reference(&scene, &spec, Classification::PostClassified);
                    cases.push(SlicerCase {
                        name,
                        view,
                        s,
                        scene: scene.clone(),
                        spec,
                        pre,
                        post,
                    });
                }
            }
        }
        cases
    })
}

/// The scenes and bounds the post-classified slicers are held to (tests/rendering/axis_aligned.rs,
/// tests/rendering/view_aligned.rs), with pre-integration on both sides.
fn slicers_meet_the_post_classified_bounds(b: &Backend) {
    let ctx = &b.ctx;
    let format = comparison_format(ctx);
    // Axis-aligned: the sphere at 30/20 degrees, the default step.
    let scene = phantom_scene(Phantom::Sphere, 32, Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(48, 48);
    let mut r = MethodConfig::default_for(Method::AxisAligned)
        .with_format(format)
        .with_early_termination(None)
        .with_classification(PRE)
        .renderer(Some(ctx))
        .unwrap();
    let d = crate::common::diff(
        &r.render(&scene, &spec).unwrap().image,
        &reference(&scene, &spec, PRE),
    );
    let bound = tolerance(Method::AxisAligned, format, Metric::AgainstReference);
    note!(
        "{} axis-aligned oblique: max {:.2e} mean {:.1e}",
        b.name,
        d.max,
        d.mean
    );
    bound.check("axis-aligned", d.max);
    // View-aligned: four views at three spacings, 0.016 s^2 plus the blending bound (and the
    // R16Float volume's floor for shading on GL).
    let mut va = MethodConfig::default_for(Method::ViewAligned)
        .with_format(TargetFormat::Rgba32Float)
        .with_early_termination(None)
        .with_empty_space_skipping(false)
        .with_classification(PRE)
        .renderer(Some(ctx))
        .unwrap();
    let volume = std::sync::Arc::new(Phantom::Sphere.volume(32).unwrap());
    let tf = Phantom::Sphere.transfer_function();
    for (label, cam, light) in crate::common::fixtures::view_aligned_views() {
        let scene = Scene::new(volume.clone(), tf.clone())
            .with_camera(cam)
            .with_light(light);
        for s in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(48, 48).with_sample_distance(s);
            let d = crate::common::diff(
                &va.render(&scene, &spec).unwrap().image,
                &reference(&scene, &spec, PRE),
            );
            let diag = 2.0 * volume.bounding_radius();
            let blend = tolerance(
                Method::ViewAligned,
                TargetFormat::Rgba32Float,
                Metric::Blending {
                    slices: diag / s + 2.0,
                },
            );
            let floor = if light.is_some() && !ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
                2e-2
            } else {
                0.0
            };
            let tol = 0.016 * s * s + blend.max + floor;
            note!(
                "{} view-aligned {label} s={s}: max {:.2e} (bound {tol:.1e})",
                b.name,
                d.max
            );
            assert!(
                d.max <= tol,
                "view-aligned {label} s={s}: {} > {tol}",
                d.max
            );
        }
    }
}

fn slicer_config(b: &Backend, method: Method, classification: Classification) -> MethodConfig {
    let (format, volume) = formats(&b.ctx);
    let mut config = MethodConfig::default_for(method)
        .with_format(format)
        .with_early_termination(None)
        .with_empty_space_skipping(false)
        .with_classification(classification);
    match &mut config {
        MethodConfig::ViewAligned(o) => o.volume_format = Some(volume),
        MethodConfig::AxisAligned(_) => {}
        _ => unreachable!("a slicer"),
    }
    config
}

fn slicer_matches_the_preintegrated_reference(b: &Backend, method: Method) {
    let (format, _) = formats(&b.ctx);
    let slicer = |c| slicer_config(b, method, c).renderer(Some(&b.ctx)).unwrap();
    let mut pre = slicer(PRE);
    let mut post = slicer(Classification::PostClassified);
    let floor = tolerance(Method::Raycast, format, Metric::AgainstReference);
    for case in slicer_cases() {
        let SlicerCase {
            name,
            view,
            s,
            scene,
            spec,
            ..
        } = case;
        let d_pre = crate::common::diff(&pre.render(scene, spec).unwrap().image, &case.pre);
        let d_post = crate::common::diff(&post.render(scene, spec).unwrap().image, &case.post);
        note!(
            "{} {method:?} {name} {view} s={s}: pre max {:.2e} mean {:.1e}; post max {:.2e} mean {:.1e}",
            b.name,
            d_pre.max,
            d_pre.mean,
            d_post.max,
            d_post.mean
        );
        // A net over many views and scenes (the bounds of post-classification are checked on
        // their own scenes by slicers_meet_the_post_classified_bounds): the slicers' samples
        // and the reference's segment midpoints are different lattices except head-on at a
        // step that divides the box, and both classifications differ from their reference by
        // that. Measured: pre-integrated max at most 2.3x the post-classified one (a shaded
        // camera inside the volume, one pixel), means at most 1.9x; where the lattices
        // coincide, the table's resolution, at most 1.2e-3, under the ray caster's bound.
        let max = (3.0 * d_post.max).max(floor.max);
        let mean = 2.0 * d_post.mean + 1e-4;
        assert!(
            d_pre.max <= max && d_pre.mean <= mean,
            "{method:?} {name} {view} s={s}: pre-integrated max {} mean {} against post-classified \
             max {} mean {}",
            d_pre.max,
            d_pre.mean,
            d_post.max,
            d_post.mean
        );
    }
}

/// Skipping changes no pixel of a pre-integrated slicer beyond rounding, at every view and at
/// slabs shorter and longer than a brick (the occupancy then reaches farther).
fn slicer_skipping_changes_no_pixel(b: &Backend) {
    let ctx = &b.ctx;
    let mut scene = phantom_scene(Phantom::Ct, 48, Camera::default());
    scene.set_transfer_function(volslice::measure::sweep::bone_only().unwrap());
    let path = TargetFormat::Rgba32Float.composite_path(ctx);
    let default = |m| volslice::gpu::composite::default_slices_per_pass(m, path, true, true);
    // The defaults (runs of planes or slices), and axis-aligned quads of one slice.
    for (method, per_pass) in [
        (Method::ViewAligned, default(Method::ViewAligned)),
        (Method::AxisAligned, default(Method::AxisAligned)),
        (Method::AxisAligned, 1),
    ] {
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
                let d = crate::common::diff(&a, &c);
                assert!(a.pixels().iter().any(|p| p[3] > 0.05), "{view}: empty");
                // Rounding only: the same planes and samples, leaps over zero slabs (quads find
                // their slice along the pixel's own ray, so they agree as runs do).
                let bound = 1e-6;
                assert!(
                    d.max <= bound,
                    "{method:?} x{per_pass} {view} h={h}: {} at {}",
                    d.max,
                    d.at
                );
            }
        }
    }
}

/// A z-layered slab: values `LAYERS[k]` on the voxel centres along z (multiples of 1/64, exact
/// in f16 and f32, spanning [0, 1] so that normalisation is the identity), constant across
/// x and y, under a band 0.1 wide (opacity 0.9 per voxel at its peak) that the values cross
/// several times, sometimes within one slab.
const LAYERS: [u32; 16] = [0, 19, 38, 58, 64, 45, 33, 31, 13, 32, 33, 51, 26, 35, 29, 0];

fn layered_slab() -> Scene {
    let (nx, ny) = (6usize, 6usize);
    let mut data = Vec::new();
    for &v in &LAYERS {
        data.extend(std::iter::repeat_n(v as f32 / 64.0, nx * ny));
    }
    let volume = Volume::new(
        [nx as u32, ny as u32, LAYERS.len() as u32],
        [1.0; 3],
        ScalarData::F32(data),
    )
    .unwrap();
    let tf = TransferFunction::from_json(
        r#"{"points": [[0, 0,0,0, 0], [0.45, 0.2,0.3,0.9, 0], [0.5, 1,0.8,0.2, 0.9],
            [0.55, 0.9,0.1,0.1, 0], [1, 0,0,0, 0]], "opacity_unit_distance": 1}"#,
    )
    .unwrap();
    Scene::new(volume, tf).with_camera(Camera::orbit(0.0, 0.0))
}

/// On the z-layered slab seen head-on (rays along -z) with the spacing equal to the voxel
/// spacing, both slicers sample exactly the voxel centres, where the scalar along each ray is
/// linear between two samples: pre-integration is then exact but for its table. The exact
/// column is the composite of [`volslice::scene::preintegration::slab`] (f64) over the 15
/// slabs (the half voxels at the faces have value 0, transparent). The bound is the table's
/// resolution error, derived: the image is `B = sum_k C_k prod_{i<k} (1 - a_i)`, whose
/// derivatives are `dB/dC_k = prod (1 - a_i) <= 1` and `|dB/da_i| <= max colour behind <= 1`,
/// so errors `dC_k`, `da_k` of the slabs move it by at most `sum_k (|dC_k| + |da_k|)`, where
/// `dC_k`, `da_k` are the table's bilinear interpolation at the slab's two values against the
/// exact integral (computed here with the CPU twin of the shaders' lookup), plus f32
/// compositing (1e-5, the blending bound).
fn layered_slab_is_exact_but_for_the_table(b: &Backend) {
    let scene = layered_slab();
    let tf = scene.transfer_function();
    let value = |k: usize| f64::from(LAYERS[k]) / 64.0;
    let table = PreintegrationTable::build(tf, (0.0, 1.0), 1.0, table_size(tf, (0.0, 1.0)), &[1.0])
        .unwrap();
    let mut exact = volslice::scene::optics::FrontToBack::default();
    let mut bound = 1e-5;
    // Front to back: the camera looks down -z, so the last layer is nearest.
    for k in (0..LAYERS.len() - 1).rev() {
        let (front, back) = (value(k + 1), value(k));
        let (c, a) = slab(tf, 1.0, front, back, 1.0, 4096);
        let (tc, ta) = table.lookup(front, back, 1.0);
        let dc = (0..3).map(|i| (tc[i] - c[i]).abs()).fold(0.0, f64::max);
        bound += dc + (ta - a).abs();
        if a > 0.0 {
            exact.add(c.map(|ci| ci / a), a);
        }
    }
    assert!(
        exact.alpha > 0.5,
        "the band is crossed: alpha {}",
        exact.alpha
    );
    let spec = FrameSpec::new(12, 12).with_sample_distance(1.0);
    let cam = scene.camera_frame(12, 12).unwrap();
    let (bmin, bmax) = (scene.volume().box_min(), scene.volume().box_max());
    for method in [Method::ViewAligned, Method::AxisAligned] {
        let mut r = MethodConfig::default_for(method)
            .with_early_termination(None)
            .with_classification(PRE)
            .renderer(Some(&b.ctx))
            .unwrap();
        let img = r.render(&scene, &spec).unwrap().image;
        let mut worst: f64 = 0.0;
        let mut inside = 0;
        for y in 0..12 {
            for x in 0..12 {
                // Rays that cross the whole depth (not the footprint's edge pixels).
                let ray = pixel_ray(&cam, x, y);
                let o = ray.origin;
                if !(o.x > bmin.x + 0.1
                    && o.x < bmax.x - 0.1
                    && o.y > bmin.y + 0.1
                    && o.y < bmax.y - 0.1)
                {
                    continue;
                }
                inside += 1;
                let p = img.get(x, y);
                for (c, e) in p.iter().zip(exact.color) {
                    worst = worst.max((f64::from(*c) - e).abs());
                }
                worst = worst.max((f64::from(p[3]) - exact.alpha).abs());
            }
        }
        note!(
            "{} {method:?}: max {worst:.2e} over {inside} pixels, table bound {bound:.2e}",
            b.name
        );
        assert!(inside > 10, "{inside} pixels inside");
        assert!(worst <= bound, "{method:?}: {worst} > {bound}");
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(raycast_matches_the_preintegrated_reference),
        gpu!(raycast_skipping_changes_no_pixel),
        gpu!(slicers_match_the_preintegrated_reference),
        gpu!(slicers_meet_the_post_classified_bounds),
        gpu!(layered_slab_is_exact_but_for_the_table),
        gpu!(slicer_skipping_changes_no_pixel),
        cpu!(preintegration_follows_the_data_not_the_transfer_function),
    ]
}
