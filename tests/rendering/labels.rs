//! Label maps (issue 34): sampled by the winning label on every method, the reference first,
//! so that no pixel shows a label that does not occur along its ray.

use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::Bound;

use glam::DVec3;
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::{ray_box, ReferenceRenderer};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::labels::{LabelEntry, LabelTable, VolumeKind};
use volslice::{Camera, FrameSpec, Image, Renderer, ScalarData, Scene, Volume};

const N: u32 = 32;

/// A ball of radius 12 voxels in a 32^3 u8 volume, label 1 for x < 16 and label 3 beyond
/// (touching along the plane x = 16 and both touching the background 0 at the sphere), and a
/// cube of label 2 at a corner, voxels [2, 7)^3: trilinear filtering reads 2 along the 1/3
/// plane and the 3/0 sphere, where no voxel is 2.
fn two_labels() -> Volume {
    let mut data = vec![0u8; (N * N * N) as usize];
    for k in 0..N {
        for j in 0..N {
            for i in 0..N {
                let p =
                    DVec3::new(f64::from(i), f64::from(j), f64::from(k)) + 0.5 - f64::from(N) / 2.0;
                let v = if p.length() < 12.0 {
                    if i < 16 {
                        1
                    } else {
                        3
                    }
                } else if (2..7).contains(&i) && (2..7).contains(&j) && (2..7).contains(&k) {
                    2
                } else {
                    0
                };
                data[(i + N * (j + N * k)) as usize] = v;
            }
        }
    }
    Volume::new([N; 3], [1.0; 3], ScalarData::U8(data)).unwrap()
}

/// Label 1 red, 2 green, 3 blue (0 transparent): a pixel's green is label 2's alone.
fn table() -> LabelTable {
    let e = |value, color| LabelEntry {
        value,
        name: None,
        color,
        opacity: 0.4,
        visible: true,
    };
    LabelTable::new(vec![
        e(1, [1.0, 0.0, 0.0]),
        e(2, [0.0, 1.0, 0.0]),
        e(3, [0.0, 0.0, 1.0]),
    ])
    .unwrap()
}

pub(crate) fn scene(kind: VolumeKind, camera: Camera) -> Scene {
    let v = two_labels().with_kind(kind).unwrap();
    Scene::new(v, table().transfer_function().unwrap()).with_camera(camera)
}

/// The pixels whose ray passes within 1.5 voxels of the label-2 cube (where green belongs).
pub(crate) fn near_label_two(scene: &Scene, size: u32) -> Vec<bool> {
    let cam = scene.camera_frame(size, size).unwrap();
    let half = f64::from(N) / 2.0;
    let lo = DVec3::splat(2.0 - half - 1.5);
    let hi = DVec3::splat(7.0 - half + 1.5);
    (0..size * size)
        .map(|i| {
            let ray = cam.ray(f64::from(i % size) + 0.5, f64::from(i / size) + 0.5);
            ray_box(&ray, lo, hi).is_some()
        })
        .collect()
}

/// (pixels showing label 2's green away from label 2, largest such green, pixels showing
/// red or blue).
pub(crate) fn false_green(image: &Image, near: &[bool]) -> (usize, f32, usize) {
    let mut count = 0;
    let mut worst = 0f32;
    let mut coloured = 0;
    for (p, &n) in image.pixels().iter().zip(near) {
        if p[0] > 0.05 || p[2] > 0.05 {
            coloured += 1;
        }
        if !n && p[1] > 1e-6 {
            count += 1;
            worst = worst.max(p[1]);
        }
    }
    (count, worst, coloured)
}

fn cameras() -> Vec<(&'static str, Camera)> {
    vec![
        ("ortho 30/20", Camera::orbit(30.0, 20.0)),
        ("ortho 90/0", Camera::orbit(90.0, 0.0)),
        (
            "persp -40/30",
            Camera::orbit(-40.0, 30.0).with_perspective(40.0),
        ),
    ]
}

/// The reference: no false label at any view or step; with plain trilinear filtering of the
/// same volume and table, label 2's green fringes the 1/3 plane and the 3/0 sphere.
fn reference_shows_no_false_label() {
    let size = 40;
    for (view, cam) in cameras() {
        for h in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(size, size).with_sample_distance(h);
            let labels = scene(VolumeKind::Labels, cam);
            let near = near_label_two(&labels, size);
            let image = ReferenceRenderer::new()
                .render(&labels, &spec)
                .unwrap()
                .image;
            let (count, worst, coloured) = false_green(&image, &near);
            let trilinear = ReferenceRenderer::new()
                .render(&scene(VolumeKind::Scalar, cam), &spec)
                .unwrap()
                .image;
            let (t_count, t_worst, _) = false_green(&trilinear, &near);
            note!(
                "reference {view} at {h} voxel: labels: {count} false-green pixels (max {worst:.1e}), {coloured} coloured; trilinear: {t_count} (max {t_worst:.2})"
            );
            assert!(
                coloured > 200,
                "{view} {h}: only {coloured} coloured pixels"
            );
            assert_eq!(count, 0, "{view} {h}: false label 2 (max green {worst})");
            assert!(
                t_count > 20 && t_worst > 0.05,
                "{view} {h}: trilinear shows no fringe ({t_count}, {t_worst}): the test cannot fail"
            );
        }
    }
}

fn methods(backend: &Backend) -> Vec<(&'static str, Box<dyn Renderer>)> {
    crate::common::fixtures::default_gpu_methods(&backend.ctx)
}

/// Every GPU method at its defaults: no false label at any view or step, and near the
/// reference at the same step (RMS over RGBA; the ray caster samples where the reference does,
/// 2e-6 at 0.25 voxel; the slicers' lattices differ, and a label boundary is a step in colour,
/// which two lattices resolve to first order: 1.8e-2 h at most, largest differences 0.4 h).
fn gpu_methods_show_no_false_label(backend: &Backend) {
    let size = 40;
    let mut methods = methods(backend);
    for (view, cam) in cameras() {
        // The scene, and its reference at each step, once for the three methods (they depend
        // on neither).
        let labels = scene(VolumeKind::Labels, cam);
        let near = near_label_two(&labels, size);
        for h in [1.0, 0.5, 0.25] {
            let spec = FrameSpec::new(size, size).with_sample_distance(h);
            let reference = ReferenceRenderer::new()
                .render(&labels, &spec)
                .unwrap()
                .image;
            for (name, r) in &mut methods {
                let image = r.render(&labels, &spec).unwrap().image;
                let (count, worst, coloured) = false_green(&image, &near);
                let d = crate::common::diff(&image, &reference);
                note!(
                    "{} {name} {view} at {h} voxel: {count} false-green pixels (max {worst:.1e}), {coloured} coloured; against the reference rms {:.2e} max {:.2e}",
                    backend.name,
                    d.rms,
                    d.max
                );
                assert!(
                    coloured > 200,
                    "{name} {view} {h}: only {coloured} coloured pixels"
                );
                assert_eq!(
                    count, 0,
                    "{name} {view} {h}: false label 2 (max green {worst})"
                );
                Bound {
                    max: 2.5e-2 * h,
                    reason:
                        "a label boundary is a colour step, which two lattices resolve to first \
                             order (measured: 1.8e-2 h at most, view-aligned at 30/20)",
                }
                .check(
                    format!("{} {name} {view} {h} labels rms", backend.name),
                    d.rms,
                );
            }
        }
    }
}

/// Bricked label maps equal one texture: the winning label reads its 8 voxels through the
/// same sampling function as every sample (the ray caster's and view-aligned slicing's
/// bricks, axis-aligned slicing's stack split into several arrays), so the image is the same.
fn bricked_label_maps_equal_one_texture(backend: &Backend) {
    let ctx = &backend.ctx;
    let labels = scene(VolumeKind::Labels, Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(32, 32);
    type Pair = (&'static str, Box<dyn Renderer>, Box<dyn Renderer>);
    let mut pairs: Vec<Pair> = Vec::new();
    let mut rc = RaycastOptions::default();
    let plain: Box<dyn Renderer> = Box::new(RaycastRenderer::new(ctx, rc).unwrap());
    rc.bricking.brick_size = Some(8);
    pairs.push((
        "raycast",
        plain,
        Box::new(RaycastRenderer::new(ctx, rc).unwrap()),
    ));
    let mut va = ViewAlignedOptions::default();
    let plain: Box<dyn Renderer> = Box::new(ViewAlignedRenderer::new(ctx, va).unwrap());
    va.bricking.brick_size = Some(8);
    pairs.push((
        "view",
        plain,
        Box::new(ViewAlignedRenderer::new(ctx, va).unwrap()),
    ));
    let mut ax = AxisAlignedOptions::default();
    let plain: Box<dyn Renderer> = Box::new(AxisAlignedRenderer::new(ctx, ax).unwrap());
    ax.bricking.brick_size = Some(8);
    pairs.push((
        "axis",
        plain,
        Box::new(AxisAlignedRenderer::new(ctx, ax).unwrap()),
    ));
    for (name, mut a, mut b) in pairs {
        let one = a.render(&labels, &spec).unwrap().image;
        let bricked = b.render(&labels, &spec).unwrap().image;
        let d = crate::common::diff(&one, &bricked).max;
        note!(
            "{} {name}: label map bricked vs one texture: max {d:.2e}",
            backend.name
        );
        Bound {
            max: 1e-6,
            reason: "the same samples through bricks (rounding of the brick-local coordinates)",
        }
        .check(format!("{} {name} bricked labels", backend.name), d);
    }
}

/// A label map shades by its boundary's normal: where labels 1 and 3 meet at the plane
/// x = 16, the gradient the reference shades with is along x (the winning label's
/// indicator, smooth across the boundary), whatever the point's y and z.
fn label_boundary_normal_is_the_plane_normal() {
    let v = two_labels().with_kind(VolumeKind::Labels).unwrap();
    for (y, z) in [(0.0, 0.0), (3.3, -2.1), (-5.0, 4.7)] {
        for x in [-0.4, -0.1, 0.0, 0.25] {
            let p = DVec3::new(x, y, z);
            let g = v.gradient(p);
            let off_axis = (g.y.powi(2) + g.z.powi(2)).sqrt();
            assert!(
                g.x.abs() > 0.1 && off_axis < 1e-12 * g.x.abs(),
                "{p}: gradient {g}"
            );
        }
    }
}

/// Shaded label maps on every GPU method at its defaults against the reference at the same
/// step: the boundary normal (the winning label's indicator gradient) is the same function on
/// the CPU and in the shaders (the ray caster within f32 rounding; the slicers within the
/// unshaded label bound, 2.5e-2 h).
fn shaded_label_maps_match_the_reference(backend: &Backend) {
    let size = 40;
    let h = 0.5;
    let spec = FrameSpec::new(size, size).with_sample_distance(h);
    let mut methods = methods(backend);
    for (view, cam) in cameras() {
        // The scene and its references once for the three methods.
        let labels = scene(VolumeKind::Labels, cam).with_light(Some(volslice::Light::default()));
        let reference = ReferenceRenderer::new()
            .render(&labels, &spec)
            .unwrap()
            .image;
        let unshaded = ReferenceRenderer::new()
            .render(&labels.clone().with_light(None), &spec)
            .unwrap()
            .image;
        let shading = crate::common::diff(&reference, &unshaded).max;
        assert!(shading > 0.1, "{view}: shading changes only {shading}");
        for (name, r) in &mut methods {
            let image = r.render(&labels, &spec).unwrap().image;
            let d = crate::common::diff(&image, &reference);
            note!(
                "{} {name} {view} shaded labels at {h}: rms {:.2e} max {:.2e}",
                backend.name,
                d.rms,
                d.max
            );
            let bound = if *name == "raycast" {
                Bound {
                    max: 1e-4,
                    reason: "the same samples and normals in f32",
                }
            } else {
                Bound {
                    max: 2.5e-2 * h,
                    reason: "a label boundary is a colour step, resolved to first order by \
                             two lattices (the unshaded bound)",
                }
            };
            bound.check(
                format!("{} {name} {view} shaded labels rms", backend.name),
                d.rms,
            );
        }
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(label_boundary_normal_is_the_plane_normal),
        gpu!(shaded_label_maps_match_the_reference),
        cpu!(reference_shows_no_false_label),
        gpu!(gpu_methods_show_no_false_label),
        gpu!(bricked_label_maps_equal_one_texture),
    ]
}
