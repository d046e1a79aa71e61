//! Overlays (issue 34): a segmentation on its own grid drawn over the image it segments, one
//! medium with it, on every method, its own affine honoured.

use std::sync::Arc;

use crate::common::fixtures::{constant_volume, data_path, one_point_tf, MRI_HEAD};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::Bound;

use volslice::methods::reference::{pixel_ray, ReferenceRenderer};
use volslice::scene::labels::{LabelEntry, LabelTable, VolumeKind};
use volslice::scene::orientation::Orientation;
use volslice::scene::overlay::Overlay;
use volslice::{Camera, FrameSpec, Image, Renderer, ScalarData, Scene, Volume, VoxelBox};

fn entry(value: i64, color: [f64; 3], opacity: f64) -> LabelEntry {
    LabelEntry {
        value,
        name: None,
        color,
        opacity,
        visible: true,
    }
}

/// A label map of `dims` (unit spacing, oriented as `orientation`, if given) whose voxel `(i, j, k)`
/// holds `f(i, j, k)`.
fn label_map(
    dims: [u32; 3],
    f: impl Fn(u32, u32, u32) -> u8,
    orientation: Option<Orientation>,
) -> Volume {
    let mut data = Vec::with_capacity(dims.iter().map(|&d| d as usize).product());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                data.push(f(i, j, k));
            }
        }
    }
    let v = Volume::new(dims, [1.0; 3], ScalarData::U8(data)).unwrap();
    let v = match orientation {
        Some(o) => v.with_orientation(o),
        None => v,
    };
    v.with_kind(VolumeKind::Labels).unwrap()
}

/// Three blobs in a 24^3 grid, away from its faces: label 1 (a ball), 2 and 3 (boxes, 3
/// touching 1).
fn blobs(i: u32, j: u32, k: u32) -> u8 {
    let p = [i, j, k].map(|v| f64::from(v) - 11.5);
    if p.iter().map(|v| v * v).sum::<f64>() < 36.0 {
        1
    } else if (4..9).contains(&i) && (15..20).contains(&j) && (5..19).contains(&k) {
        2
    } else if (12..20).contains(&i) && (4..9).contains(&j) && (8..16).contains(&k) {
        3
    } else {
        0
    }
}

fn blob_table() -> LabelTable {
    LabelTable::new(vec![
        entry(1, [1.0, 0.1, 0.1], 0.6),
        entry(2, [0.1, 1.0, 0.1], 0.4),
        entry(3, [0.1, 0.1, 1.0], 0.8),
    ])
    .unwrap()
}

/// A faint scalar image of 24^3 unit voxels (a ramp), oriented at `origin` with the RAS axes.
fn faint_image() -> Volume {
    let n = 24u32;
    let data = (0..n * n * n)
        .map(|i| (i % n) as f32 / (n - 1) as f32)
        .collect();
    Volume::new([n; 3], [1.0; 3], ScalarData::F32(data))
        .unwrap()
        .with_orientation(Orientation::from_ras(AXES, [10.0, -5.0, 3.0]).unwrap())
}

const AXES: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn faint_scene(overlay: Volume, camera: Camera) -> Scene {
    let tf = volslice::TransferFunction::new(
        vec![
            volslice::ControlPoint {
                value: 0.0,
                color: [0.8, 0.8, 0.8],
                opacity: 0.0,
            },
            volslice::ControlPoint {
                value: 1.0,
                color: [0.8, 0.8, 0.8],
                opacity: 0.05,
            },
        ],
        None,
    )
    .unwrap();
    Scene::new(faint_image(), tf)
        .with_overlay(Some(Overlay::new(overlay, blob_table()).unwrap()))
        .with_camera(camera)
}

/// The blobs on the image's own grid (same orientation).
fn blobs_on_image_grid() -> Volume {
    label_map(
        [24; 3],
        blobs,
        Some(Orientation::from_ras(AXES, [10.0, -5.0, 3.0]).unwrap()),
    )
}

/// The same blobs stored rotated by 90 degrees about the z axis on a grid of their own: the
/// file's voxel `(i, j, k)` lies where the image's `(23 - j, i, k)` does, and holds its label.
fn blobs_rotated() -> Volume {
    let axes = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    label_map(
        [24; 3],
        |i, j, k| blobs(23 - j, i, k),
        Some(Orientation::from_ras(axes, [10.0 + 23.0, -5.0, 3.0]).unwrap()),
    )
}

/// One constant medium through the whole box, the overlay covering it: the head-on ray's
/// opacity is `1 - exp(-(s1 + s2) L)` and its colour the extinction-weighted mean, exactly.
fn reference_overlay_is_one_medium() {
    let n = 16;
    let (a1, a2) = (0.1, 0.3);
    let (c1, c2) = ([0.9, 0.6, 0.3], [0.0, 0.2, 1.0]);
    let image = constant_volume([n; 3], 0.5);
    // Neither oriented: the two boxes share their centre, so the overlay covers the image.
    let overlay = label_map([n; 3], |_, _, _| 1, None);
    let table = LabelTable::new(vec![entry(1, c2, a2)]).unwrap();
    let scene = Scene::new(image, one_point_tf(0.5, c1, a1, Some(1.0)))
        .with_overlay(Some(Overlay::new(overlay, table).unwrap()))
        .with_camera(Camera::orbit(0.0, 0.0));
    let spec = FrameSpec::new(9, 9).with_sample_distance(0.37);
    let image = ReferenceRenderer::new()
        .render(&scene, &spec)
        .unwrap()
        .image;
    let cam = scene.camera_frame(9, 9).unwrap();
    let ray = pixel_ray(&cam, 4, 4);
    assert!(ray.dir.z.abs() > 0.999_999, "head-on ray {:?}", ray.dir);
    let (s1, s2) = (-(1.0f64 - a1).ln(), -(1.0f64 - a2).ln());
    let alpha = 1.0 - (-(s1 + s2) * f64::from(n)).exp();
    let colour = [0, 1, 2].map(|i| (c1[i] * s1 + c2[i] * s2) / (s1 + s2) * alpha);
    let got = image.get(4, 4);
    note!("one medium: centre pixel {got:?}, closed form {colour:?} {alpha}");
    for i in 0..3 {
        assert!((f64::from(got[i]) - colour[i]).abs() < 1e-6, "{got:?}");
    }
    assert!((f64::from(got[3]) - alpha).abs() < 1e-6, "{got:?}");
}

/// The overlay's own affine: the blobs stored rotated on a grid of their own render as the
/// blobs on the image's grid, on the reference and every GPU method (the same samples
/// through a different map; f32 rounding of the map on the GPU).
fn rotated_overlay_equals_the_image_grid_one(backend: Option<&Backend>) {
    let cam = Camera::orbit(30.0, 20.0).with_perspective(40.0);
    let a = faint_scene(blobs_on_image_grid(), cam);
    let b = faint_scene(blobs_rotated(), cam);
    let spec = FrameSpec::new(48, 48).with_sample_distance(0.5);
    let mut methods: Vec<(&'static str, Box<dyn Renderer>)> = match backend {
        None => vec![("reference", Box::new(ReferenceRenderer::new()))],
        Some(b) => crate::common::fixtures::default_gpu_methods(&b.ctx),
    };
    let name = backend.map_or("cpu", |b| b.name);
    for (method, r) in &mut methods {
        let ia = r.render(&a, &spec).unwrap().image;
        let ib = r.render(&b, &spec).unwrap().image;
        let coloured = ia.pixels().iter().filter(|p| p[3] > 0.05).count();
        let d = crate::common::diff(&ia, &ib);
        note!(
            "{name} {method}: rotated overlay vs the image grid's: rms {:.2e} max {:.2e} ({coloured} pixels coloured)",
            d.rms,
            d.max
        );
        assert!(coloured > 300, "{method}: only {coloured} pixels coloured");
        Bound {
            max: 1e-5,
            reason: "the same winning labels through another affine map (rounding of the \
                     map: f64 on the CPU, f32 on the GPU; a tie between two labels may flip)",
        }
        .check(format!("{name} {method} rotated overlay rms"), d.rms);
    }
}

fn reference_rotated_overlay() {
    rotated_overlay_equals_the_image_grid_one(None);
}

fn gpu_rotated_overlay(backend: &Backend) {
    rotated_overlay_equals_the_image_grid_one(Some(backend));
}

/// The MRI head's segmentation (intensity bands inside a box around the brain, labels 1..3)
/// stored as its bounding box of its own: its own origin, through `Volume::cropped`.
fn head_with_segmentation(camera: Camera) -> Scene {
    let v = volslice::io::read_volume(data_path(MRI_HEAD)).unwrap();
    let tf = volslice::scene::transfer::presets::for_volume(&v);
    let d = v.dims();
    let data: Vec<u8> = (0..v.voxel_count())
        .map(|i| {
            let (x, y, z) = (
                i as u32 % d[0],
                i as u32 / d[0] % d[1],
                i as u32 / (d[0] * d[1]),
            );
            let inside = [x, y, z]
                .iter()
                .zip(d)
                .all(|(&c, n)| c >= n / 4 && c < 3 * n / 4);
            match (inside, v.data().get(i)) {
                (false, _) => 0,
                (true, s) if s > 150.0 => 3,
                (true, s) if s > 110.0 => 2,
                (true, s) if s > 70.0 => 1,
                _ => 0,
            }
        })
        .collect();
    let seg = Volume::new(d, v.spacing().to_array(), ScalarData::U8(data))
        .unwrap()
        .with_orientation(*v.orientation().expect("the MRI head is oriented"))
        .with_kind(VolumeKind::Labels)
        .unwrap();
    let lo = d.map(|n| n / 4);
    let hi = d.map(|n| 3 * n / 4);
    let seg = seg.cropped(VoxelBox { lo, hi }).unwrap();
    let table = LabelTable::new(vec![
        entry(1, [1.0, 0.8, 0.1], 0.05),
        entry(2, [1.0, 0.1, 0.1], 0.3),
        entry(3, [0.1, 0.3, 1.0], 0.6),
    ])
    .unwrap();
    Scene::new(Arc::new(v), tf)
        .with_overlay(Some(Overlay::new(seg, table).unwrap()))
        .with_camera(camera)
}

/// A segmentation over the real MRI head on every GPU method at its defaults, against the
/// reference at the same step (0.5 voxel, 96x96), RMS over RGBA: the ray caster samples where
/// the reference does (f32 rounding, 1e-4); the slicers within the label maps' bound
/// (2.5e-2 h: a label boundary is a colour step, which two lattices resolve to first order;
/// tests/rendering/labels.rs). The PSNR of the head alone (post-classified, as overlays are)
/// is noted beside it.
fn overlay_on_the_head_within_the_usual_tolerance(backend: &Backend) {
    let cam = Camera::orbit(33.0, 12.0);
    let with = head_with_segmentation(cam);
    let without = with.clone().with_overlay(None);
    let h = 0.5;
    let spec = FrameSpec::new(96, 96).with_sample_distance(h);
    let post = volslice::scene::classification::ClassificationChoice::PostClassified;
    let reference = |s: &Scene| ReferenceRenderer::new().render(s, &spec).unwrap().image;
    let (ref_with, ref_without) = (reference(&with), reference(&without));
    let overlay_changes = crate::common::diff(&ref_with, &ref_without).max;
    assert!(
        overlay_changes > 0.1,
        "the overlay changes the reference by only {overlay_changes}: the test cannot fail"
    );
    for m in [
        volslice::Method::Raycast,
        volslice::Method::AxisAligned,
        volslice::Method::ViewAligned,
    ] {
        let config = volslice::methods::MethodConfig::default_for(m);
        let mut r = config.renderer(Some(&backend.ctx)).unwrap();
        let mut post_r = config
            .with_classification(post)
            .renderer(Some(&backend.ctx))
            .unwrap();
        let psnr = |got: &Image, reference: &Image| {
            volslice::measure::metrics::compare_all(got, reference)
                .unwrap()
                .psnr_rgba()
        };
        let alone = psnr(&post_r.render(&without, &spec).unwrap().image, &ref_without);
        let got = r.render(&with, &spec).unwrap().image;
        let d = crate::common::diff(&got, &ref_with);
        note!(
            "{} {}: MRI head at {h} voxel with the segmentation: rms {:.2e} max {:.2e}, PSNR {:.1} dB (the head alone, post: {alone:.1} dB)",
            backend.name,
            m.name(),
            d.rms,
            d.max,
            psnr(&got, &ref_with)
        );
        let bound = if m == volslice::Method::Raycast {
            Bound {
                max: 1e-4,
                reason: "the ray caster samples where the reference does (f32 rounding)",
            }
        } else {
            Bound {
                max: 2.5e-2 * h,
                reason: "a label boundary is a colour step, which two lattices resolve to \
                         first order (the label maps' bound)",
            }
        };
        bound.check(
            format!("{} {} overlay on the head rms", backend.name, m.name()),
            d.rms,
        );
    }
}

/// Skipping knows the overlay: with an image the transfer function leaves wholly transparent
/// where the blobs are, every method with skipping draws what it draws without.
fn skipping_keeps_the_overlay(backend: &Backend) {
    // The image is transparent below 0.9: only its last x columns show.
    let tf = volslice::TransferFunction::new(
        vec![
            volslice::ControlPoint {
                value: 0.9,
                color: [0.8, 0.8, 0.8],
                opacity: 0.0,
            },
            volslice::ControlPoint {
                value: 1.0,
                color: [0.8, 0.8, 0.8],
                opacity: 0.5,
            },
        ],
        None,
    )
    .unwrap();
    let scene = Scene::new(faint_image(), tf)
        .with_overlay(Some(
            Overlay::new(blobs_on_image_grid(), blob_table()).unwrap(),
        ))
        .with_camera(Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(40, 40);
    for m in [
        volslice::Method::Raycast,
        volslice::Method::AxisAligned,
        volslice::Method::ViewAligned,
    ] {
        let mut images = Vec::new();
        for skipping in [false, true] {
            let mut r = volslice::methods::MethodConfig::default_for(m)
                .with_empty_space_skipping(skipping)
                .renderer(Some(&backend.ctx))
                .unwrap();
            images.push(r.render(&scene, &spec).unwrap().image);
        }
        let blue = images[0].pixels().iter().filter(|p| p[2] > 0.1).count();
        let d = crate::common::diff(&images[0], &images[1]).max;
        note!(
            "{} {} with an overlay: skipping vs none max {d:.2e} ({blue} blue pixels)",
            backend.name,
            m.name()
        );
        assert!(blue > 20, "only {blue} pixels show label 3");
        Bound {
            max: 1e-4,
            reason: "skipping leaves out only bricks that the image and the overlay leave \
                     empty; rays that reach early termination's 0.9999 (label 1 behind label \
                     3) stop where their drawing unit does, which skipping changes: 1 - 0.9999 \
                     at most (measured: view-aligned 4.2e-5 on two such pixels, 0 elsewhere)",
        }
        .check(
            format!("{} {} skipping with an overlay", backend.name, m.name()),
            d,
        );
    }
}

/// What an overlay is not drawn with is refused by name.
fn overlay_refusals() {
    let scene = faint_scene(blobs_on_image_grid(), Camera::default());
    let spec = FrameSpec::new(8, 8);
    let mip = scene
        .clone()
        .with_mode(volslice::scene::mode::RenderMode::Maximum);
    let e = ReferenceRenderer::new()
        .render(&mip, &spec)
        .unwrap_err()
        .to_string();
    assert!(e.contains("overlay") && e.contains("composite"), "{e}");
    let options = volslice::methods::reference::ReferenceOptions {
        classification: volslice::scene::classification::ClassificationChoice::PreIntegrated,
        ..Default::default()
    };
    let e = ReferenceRenderer::with_options(options)
        .unwrap()
        .render(&scene, &spec)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("overlay") && e.contains("post-classified"),
        "{e}"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(reference_overlay_is_one_medium),
        cpu!(reference_rotated_overlay),
        gpu!(gpu_rotated_overlay),
        gpu!(overlay_on_the_head_within_the_usual_tolerance).needs_data(MRI_HEAD),
        gpu!(skipping_keeps_the_overlay),
        cpu!(overlay_refusals),
    ]
}
