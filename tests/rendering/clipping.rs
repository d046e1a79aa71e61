//! Clipping planes (`scene::clip`): the reference against the closed-form integral of the
//! clipped ray, every GPU method against the reference with no more error at the cut than
//! elsewhere (the ray caster) or within its own end-piece model (the slicers).

use crate::common::fixtures::{constant_box, data_path, MRI_HEAD};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::Bound;

use glam::DVec3;

use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::{ray_box, ReferenceRenderer};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::clip::ClipPlane;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Renderer, Scene};

/// An oblique plane through the box, off its centre.
fn oblique() -> ClipPlane {
    ClipPlane::new(DVec3::new(0.6, -0.3, 0.74), 1.3).unwrap()
}

/// A box of constant extinction `a` per unit length, 16^3, from 35/25, cut by `plane` or not:
/// each pixel's opacity is `1 - (1 - a)^L` for the length L of its ray inside the box and the
/// kept half-space, computed here from the slab method and the plane on its own. Returns the
/// scene, the opacities (24x24) and how many rays the plane cut.
fn constant_box_closed_form(a: f64, plane: Option<ClipPlane>) -> (Scene, Vec<f64>, usize) {
    let scene = constant_box(16, a)
        .with_camera(Camera::orbit(35.0, 25.0))
        .with_clip_planes(plane.into_iter().collect())
        .unwrap();
    let cam = scene.camera_frame(24, 24).unwrap();
    let (lo, hi) = (scene.volume().box_min(), scene.volume().box_max());
    let mut cut_pixels = 0;
    let mut want = Vec::new();
    for y in 0..24 {
        for x in 0..24 {
            let ray = cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let length = ray_box(&ray, lo, hi).map_or(0.0, |(t0, t1)| {
                let (mut t0, mut t1) = (t0.max(0.0), t1);
                let full = t1 - t0;
                if let Some(plane) = plane {
                    let (n, d) = (plane.normal(), plane.distance());
                    let t = (d - n.dot(ray.origin)) / n.dot(ray.dir);
                    if n.dot(ray.dir) > 0.0 {
                        t1 = t1.min(t);
                    } else {
                        t0 = t0.max(t);
                    }
                }
                if (t1 - t0).max(0.0) < full - 1e-9 {
                    cut_pixels += 1;
                }
                (t1 - t0).max(0.0)
            });
            want.push(1.0 - (1.0 - a).powf(length));
        }
    }
    (scene, want, cut_pixels)
}

/// The largest |alpha - closed form| of `r` on the constant box, cut or not.
fn constant_box_error(r: &mut dyn Renderer, scene: &Scene, want: &[f64], h: f64) -> f64 {
    let spec = FrameSpec::new(24, 24).with_sample_distance(h);
    let image = r.render(scene, &spec).unwrap().image;
    image
        .pixels()
        .iter()
        .zip(want)
        .map(|(p, w)| (f64::from(p[3]) - w).abs())
        .fold(0.0, f64::max)
}

/// The constant box cut by an oblique plane: the reference gives the closed form to f64
/// rounding, at any step.
fn reference_is_the_closed_form_of_the_clipped_ray() {
    let (scene, want, cut_pixels) = constant_box_closed_form(0.2, Some(oblique()));
    let worst = constant_box_error(&mut ReferenceRenderer::new(), &scene, &want, 0.7);
    note!("constant box cut obliquely: {cut_pixels} pixels cut, largest |alpha - closed form| {worst:.2e}");
    assert!(cut_pixels > 50, "the plane cuts only {cut_pixels} pixels");
    Bound {
        max: 1e-6,
        reason: "f32 storage of the image; the integral itself is exact for a constant field",
    }
    .check("reference against the clipped closed form", worst);
}

/// Every GPU method on the constant box, cut and uncut, against the closed form at 0.25 and
/// 0.1 voxel: the cut adds no error (the same bound as uncut: f32 geometry and compositing).
/// (Found by this test: axis-aligned slicing dropped a ray past a box corner whose 0.07-voxel
/// chord met no slice inside the box, 1.5e-2 of alpha, until its lone piece fell back to a
/// pass or a quad's margin.)
fn gpu_methods_are_the_closed_form_of_the_clipped_ray(backend: &Backend) {
    let (whole, want_whole, _) = constant_box_closed_form(0.2, None);
    let (cut, want_cut, _) = constant_box_closed_form(0.2, Some(oblique()));
    for (name, mut r) in methods(backend) {
        for h in [0.25, 0.1] {
            let uncut = constant_box_error(r.as_mut(), &whole, &want_whole, h);
            let clipped = constant_box_error(r.as_mut(), &cut, &want_cut, h);
            note!(
                "{} {name} constant box at {h} voxel: largest |alpha - closed form| uncut {uncut:.2e}, cut {clipped:.2e}",
                backend.name
            );
            Bound {
                max: 2.0 * uncut.max(1e-6),
                reason: "the uncut error (f32 geometry and compositing), doubled for rounding",
            }
            .check(
                format!("{} {name} constant box cut at {h}", backend.name),
                clipped,
            );
        }
    }
}

fn methods(backend: &Backend) -> Vec<(&'static str, Box<dyn Renderer>)> {
    crate::common::fixtures::default_gpu_methods(&backend.ctx)
}

/// On the slab phantom (smooth layers) cut by an oblique plane, at 0.25 and 0.1 voxel, every
/// method's largest error against the clipped reference stays within 2x of its error uncut
/// (measured at most 1.57x: axis-aligned at 0.1 voxel, 2.35e-4 against 1.50e-4, on Vulkan):
/// the ray caster places its lattice from the cut (the piece to the first sample is a segment
/// of its own length); the slicers' end slices stand for their own slabs, cut at the plane,
/// and the pieces beyond them are segments of their own classified at their midpoints; a ray
/// whose stretch between a face and the cut holds no slice (along the lines where the plane
/// meets the faces) takes it whole, classified at its midpoint. (Before these, a slicer's end
/// slice stood for the piece beyond it with its own sample, and such rays added nothing: the
/// largest error was first order, 1.7e-3 at 0.1 voxel against 3.1e-4 uncut.)
fn the_cut_adds_no_error(backend: &Backend) {
    use volslice::scene::classification::ClassificationDecision;
    use volslice::scene::preintegration::Classification;
    let p = Phantom::Slab;
    let auto = Scene::new(p.volume(32).unwrap(), p.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0));
    // The defaults (auto: post-classified here), and pre-integrated slabs, which the cut must
    // leave exact too.
    let pre = auto
        .clone()
        .with_classification(ClassificationDecision::fixed(Classification::PreIntegrated));
    // The scenes and their references, once for the three methods (they depend on neither):
    // the step, the scene uncut and cut, the classification, and the references.
    let cases: Vec<_> = [0.25, 0.1]
        .into_iter()
        .flat_map(|h| [(h, &auto), (h, &pre)])
        .zip(["auto", "pre", "auto", "pre"])
        .map(|((h, base), class)| {
            let cut = base.clone().with_clip_planes(vec![oblique()]).unwrap();
            let spec = FrameSpec::new(40, 40).with_sample_distance(h);
            let reference = |s: &Scene| ReferenceRenderer::new().render(s, &spec).unwrap().image;
            let references = (reference(base), reference(&cut));
            (h, base, cut, class, spec, references)
        })
        .collect();
    for (name, mut r) in methods(backend) {
        for (h, base, cut, class, spec, (base_ref, cut_ref)) in &cases {
            let (h, spec) = (*h, *spec);
            let name = format!("{name} ({class})");
            let err = |a: &Image, b: &Image| {
                let d = crate::common::diff(a, b);
                (d.max, d.rms)
            };
            let uncut = err(&r.render(base, &spec).unwrap().image, base_ref);
            let clipped = err(&r.render(cut, &spec).unwrap().image, cut_ref);
            note!(
                "{} {name} slab at {h} voxel: uncut max {:.2e} rms {:.2e}; cut obliquely max \
                 {:.2e} rms {:.2e}",
                backend.name,
                uncut.0,
                uncut.1,
                clipped.0,
                clipped.1
            );
            Bound {
                max: 2.0 * uncut.0 + 1e-5,
                reason: "the cut classified as the box faces are (see above)",
            }
            .check(
                format!("{} {name} cut at {h}, max", backend.name),
                clipped.0,
            );
        }
    }
}

/// The MRI head cut open by an oblique plane through tissue: every method's PSNR at 0.5 voxel
/// is within 2 dB of its uncut PSNR (no ridge along the cut), at 96x96. At 48x48 axis-aligned
/// slicing lost 2.2 dB (the f64 reference at the same step itself loses 4.9 dB of alpha PSNR
/// there: a cut exposes opaque tissue to the step's error, and a few pixels along it weigh
/// much in so small an image); at 96x96 it loses 0.4 dB.
fn head_cut_open_loses_no_accuracy(backend: &Backend) {
    let v = volslice::io::read_volume(data_path(MRI_HEAD)).unwrap();
    let tf = volslice::scene::transfer::presets::for_volume(&v);
    let base = Scene::new(v, tf).with_camera(Camera::orbit(33.0, 12.0));
    // Through the head's middle, tilted: keeps the half behind it (world frame, mm).
    let plane = ClipPlane::new(DVec3::new(0.3, 0.8, 0.5), 5.0).unwrap();
    let cut = base.clone().with_clip_planes(vec![plane]).unwrap();
    let spec = FrameSpec::new(96, 96).with_sample_distance(0.5);
    let fine = FrameSpec::new(96, 96).with_sample_distance(0.25);
    let reference = |s: &Scene| ReferenceRenderer::new().render(s, &fine).unwrap().image;
    let (ref_base, ref_cut) = (reference(&base), reference(&cut));
    for (name, mut r) in methods(backend) {
        let mut psnr = |s: &Scene, reference: &Image| {
            let got = r.render(s, &spec).unwrap().image;
            volslice::measure::metrics::compare_all(&got, reference)
                .unwrap()
                .psnr_rgba()
        };
        let (uncut, clipped) = (psnr(&base, &ref_base), psnr(&cut, &ref_cut));
        note!(
            "{} {name} MRI head at 0.5 voxel: PSNR uncut {uncut:.1} dB, cut open {clipped:.1} dB",
            backend.name
        );
        Bound {
            max: 2.0,
            reason: "no extra error at the cut (the issue's bound)",
        }
        .check(
            format!("{} {name} PSNR lost to the cut", backend.name),
            uncut - clipped,
        );
    }
}

/// Skipping knows the cut: bricks the planes cut away are neither drawn nor leapt into, and
/// the image is the one without skipping (axis-aligned quads: within the rounding of their
/// interpolated texture coordinates, as uncut).
fn skipping_with_a_cut_changes_no_pixel(backend: &Backend) {
    let ctx = &backend.ctx;
    let p = Phantom::Ct;
    let scene = Scene::new(p.volume(48).unwrap(), p.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0))
        .with_clip_planes(vec![
            ClipPlane::new(DVec3::new(0.2, 0.1, 1.0), -6.0).unwrap()
        ])
        .unwrap();
    let spec = FrameSpec::new(48, 48);
    let render = |r: &mut dyn Renderer| r.render(&scene, &spec).unwrap().image;
    let pairs: Vec<(&str, Image, Image, f64)> = vec![
        (
            "raycast",
            render(&mut RaycastRenderer::new(ctx, RaycastOptions::default()).unwrap()),
            render(
                &mut RaycastRenderer::new(
                    ctx,
                    RaycastOptions {
                        empty_space_skipping: false,
                        ..RaycastOptions::default()
                    },
                )
                .unwrap(),
            ),
            0.0,
        ),
        (
            "axis",
            render(&mut AxisAlignedRenderer::new(ctx, AxisAlignedOptions::default()).unwrap()),
            render(
                &mut AxisAlignedRenderer::new(
                    ctx,
                    AxisAlignedOptions {
                        empty_space_skipping: false,
                        ..AxisAlignedOptions::default()
                    },
                )
                .unwrap(),
            ),
            1e-4,
        ),
        (
            "view",
            render(&mut ViewAlignedRenderer::new(ctx, ViewAlignedOptions::default()).unwrap()),
            render(
                &mut ViewAlignedRenderer::new(
                    ctx,
                    ViewAlignedOptions {
                        empty_space_skipping: false,
                        ..ViewAlignedOptions::default()
                    },
                )
                .unwrap(),
            ),
            1e-6,
        ),
    ];
    for (name, on, off, max) in pairs {
        let d = crate::common::diff(&on, &off).max;
        note!(
            "{} {name}: skipping on vs off with a cut: max {d:.2e}",
            backend.name
        );
        Bound {
            max,
            reason: "skipping is exact; axis quads round their texture coordinates per box",
        }
        .check(format!("{} {name} skipping with a cut", backend.name), d);
    }
}

/// A crop (`Scene::with_crop`) renders what the region alone renders, in place: the CT
/// phantom cropped off-centre and cut by a plane, under perspective, against the region as a
/// volume of its own whose camera looks at the same point from the same place (its target the
/// whole volume's centre; distance and near plane given, so that neither depends on the
/// bounding radius). The reference and every GPU method, each against itself.
fn crop_is_the_region_alone(backend: Option<&Backend>) {
    let p = Phantom::Ct;
    let whole = p.volume(40).unwrap();
    let region = volslice::VoxelBox {
        lo: [6, 10, 4],
        hi: [30, 36, 22],
    };
    // The region's centre in the whole volume's box (voxels of spacing 1, box centred).
    let centre = DVec3::new(18.0, 23.0, 13.0) - DVec3::splat(20.0);
    let camera = Camera {
        distance: Some(70.0),
        near: Some(0.5),
        ..Camera::orbit(35.0, 25.0).with_perspective(40.0)
    };
    let plane = ClipPlane::new(DVec3::new(0.4, -0.3, 0.8), 3.0).unwrap();
    let cropped = Scene::new(whole.clone(), p.transfer_function())
        .with_camera(camera)
        .with_clip_planes(vec![plane])
        .unwrap()
        .with_crop(region)
        .unwrap();
    assert_eq!(cropped.volume().dims(), [24, 26, 18]);
    assert_eq!(cropped.whole_volume().dims(), [40, 40, 40]);
    let alone = Scene::new(whole.cropped(region).unwrap(), p.transfer_function())
        .with_camera(Camera {
            target: -centre,
            ..camera
        })
        .with_clip_planes(vec![plane.moved_origin(centre)])
        .unwrap();
    let spec = FrameSpec::new(40, 40);
    let mut renderers: Vec<(&str, Box<dyn Renderer>, f64)> = match backend {
        None => vec![("reference", Box::new(ReferenceRenderer::new()), 1e-6)],
        Some(b) => methods(b)
            .into_iter()
            .map(|(name, r)| (name, r, 2e-4))
            .collect(),
    };
    let prefix = backend.map_or("cpu", |b| b.name);
    for (name, r, max) in &mut renderers {
        let a = r.render(&cropped, &spec).unwrap().image;
        let b = r.render(&alone, &spec).unwrap().image;
        let d = crate::common::diff(&a, &b);
        let covered = a.pixels().iter().filter(|p| p[3] > 0.01).count();
        note!(
            "{prefix} {name}: cropped vs the region alone: max {:.2e}, rms {:.2e}; {covered} pixels covered",
            d.max,
            d.rms
        );
        assert!(
            covered > 100,
            "{name}: the crop covers only {covered} pixels"
        );
        Bound {
            max: *max,
            reason: "the same sub-volume and rays; the camera placed by a translation in f64 \
                     (reference) or f32 (GPU geometry and positions)",
        }
        .check(format!("{prefix} {name} crop"), d.max);
    }
}

fn reference_crop_is_the_region_alone() {
    crop_is_the_region_alone(None);
}

fn gpu_crop_is_the_region_alone(backend: &Backend) {
    crop_is_the_region_alone(Some(backend));
}

/// Capping: with shading on, a box of constant extinction (no gradient anywhere, so unlit)
/// cut by an oblique plane is lit by the plane's normal within one voxel inside the cut
/// (scene::clip::capped_gradient). Each pixel's closed form: the ray's interval inside the box
/// and the kept half-space, the part of it within the layer (an interval, the distance to the
/// plane being linear along the ray) with the shaded colour, the rest with the unlit one. The
/// reference at 0.1 voxel and every GPU method at 0.25 against it: the layer's inner edge is a
/// step in colour, which a step h resolves to first order (a sample's segment straddling it
/// takes one colour for both sides), so the bound is the step's share of the layer.
fn capping_lights_the_cut_face(backend: Option<&Backend>) {
    let a = 0.5;
    let plane = oblique();
    let light = volslice::Light::default();
    let scene = constant_box(16, a)
        .with_camera(Camera::orbit(35.0, 25.0))
        .with_light(Some(light))
        .with_clip_planes(vec![plane])
        .unwrap();
    let (size, h) = (32, if backend.is_some() { 0.25 } else { 0.1 });
    let cam = scene.camera_frame(size, size).unwrap();
    let (lo, hi) = (scene.volume().box_min(), scene.volume().box_max());
    let sigma = -(1.0f64 - a).ln();
    // Without a gradient a sample is lit as if it faced the light (optics::MIN_GRADIENT).
    let c = 0.9 * (light.ambient + light.diffuse) + light.specular;
    let (n, d) = (plane.normal(), plane.distance());
    let mut want = vec![(0.0, 0.0, false); (size * size) as usize];
    for y in 0..size {
        for x in 0..size {
            let ray = cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let Some((b0, b1)) = ray_box(&ray, lo, hi) else {
                continue;
            };
            let (mut t0, mut t1) = (b0.max(0.0), b1);
            let along = n.dot(ray.dir);
            let t_cut = (d - n.dot(ray.origin)) / along;
            if along > 0.0 {
                t1 = t1.min(t_cut);
            } else {
                t0 = t0.max(t_cut);
            }
            if t1 <= t0 {
                continue;
            }
            // inside(t) = d - n . p(t), linear: the layer is 0 <= inside <= 1.
            let inside = |t: f64| d - n.dot(ray.origin + ray.dir * t);
            let t_layer = (d - 1.0 - n.dot(ray.origin)) / along;
            let (ta, tb) = {
                let (u, v) = (t_cut.min(t_layer), t_cut.max(t_layer));
                (u.clamp(t0, t1), v.clamp(t0, t1))
            };
            let ndotl = along.abs();
            let lit = 0.9 * (light.ambient + light.diffuse * ndotl)
                + light.specular * ndotl.powf(light.shininess);
            let e = |len: f64| (-sigma * len).exp();
            let colour = c * (1.0 - e(ta - t0))
                + e(ta - t0) * lit * (1.0 - e(tb - ta))
                + e(tb - t0) * c * (1.0 - e(t1 - tb));
            let capped = tb > ta && inside(0.5 * (ta + tb)) >= 0.0;
            want[(y * size + x) as usize] = (colour, 1.0 - e(t1 - t0), capped);
        }
    }
    let capped_pixels = want.iter().filter(|w| w.2).count();
    assert!(
        capped_pixels > 100,
        "only {capped_pixels} pixels see the cut face"
    );
    let spec = FrameSpec::new(size, size).with_sample_distance(h);
    let mut renderers: Vec<(&str, Box<dyn Renderer>)> = match backend {
        None => vec![("reference", Box::new(ReferenceRenderer::new()))],
        Some(b) => methods(b),
    };
    let prefix = backend.map_or("cpu", |b| b.name);
    for (name, r) in &mut renderers {
        let image = r.render(&scene, &spec).unwrap().image;
        let (mut worst_cut, mut worst_rest) = (0f64, 0f64);
        for (p, w) in image.pixels().iter().zip(&want) {
            let e = (f64::from(p[0]) - w.0)
                .abs()
                .max((f64::from(p[3]) - w.1).abs());
            if w.2 {
                worst_cut = worst_cut.max(e);
            } else {
                worst_rest = worst_rest.max(e);
            }
        }
        note!(
            "{prefix} {name} capping at {h} voxel: {capped_pixels} pixels see the cut face; largest |error| there {worst_cut:.2e}, elsewhere {worst_rest:.2e}"
        );
        // A segment of length h straddling the layer's edge takes one colour for both
        // sides: at most sigma h |lit - c| of colour, sigma = 0.69, |lit - c| <= 1.1.
        Bound {
            max: 0.7 * 1.1 * h,
            reason: "the layer's edge is a colour step, resolved to first order in the step",
        }
        .check(
            format!("{prefix} {name} capping at the cut face"),
            worst_cut,
        );
    }
}

fn reference_caps_the_cut() {
    capping_lights_the_cut_face(None);
}

fn gpu_caps_the_cut(backend: &Backend) {
    capping_lights_the_cut_face(Some(backend));
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(reference_is_the_closed_form_of_the_clipped_ray),
        gpu!(gpu_methods_are_the_closed_form_of_the_clipped_ray),
        cpu!(reference_crop_is_the_region_alone),
        cpu!(reference_caps_the_cut),
        gpu!(gpu_caps_the_cut),
        gpu!(gpu_crop_is_the_region_alone),
        gpu!(the_cut_adds_no_error),
        gpu!(skipping_with_a_cut_changes_no_pixel),
        gpu!(head_cut_open_loses_no_accuracy).needs_data(MRI_HEAD),
    ]
}
