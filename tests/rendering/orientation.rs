//! Patient orientation: the readers' world-from-voxel transforms, the anatomical views, and
//! every method rendering an oriented (oblique, mirrored) volume where an independent
//! projection says it should be.
//!
//! The independent projection: each voxel whose transfer-function opacity is above zero is
//! placed in RAS+ millimetres by the file's own matrix (the sform the test wrote, or the
//! shared files' sform read here with the `nifti` crate), and projected by the anterior view's
//! definition written out here (image right = the patient's left, -x; image up = superior, +z;
//! the fitted orthographic height = the box's diagonal), with no camera code of volslice's.

use std::sync::Arc;

use crate::common::fixtures::{data_path, ANISO_VOX, MRI_HEAD};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::nifti::Nii;
use crate::common::tolerance::{comparison_format, tolerance, Metric};
use crate::common::Renderers;

use glam::{DMat3, DMat4, DVec3, DVec4};
use volslice::methods::MethodConfig;
use volslice::{
    Camera, ControlPoint, FrameSpec, Image, Method, Projection, Scene, TransferFunction, View,
    Volume,
};

/// A u8 NIfTI header of `dims` voxels of `spacing`, `pixdim[0]` (the qform's qfac) `qfac`, no
/// orientation yet.
fn u8_nii(dims: [u16; 3], qfac: f32, spacing: [f64; 3]) -> Nii {
    let mut nii = Nii::new(2, 8);
    nii.dim = [
        3,
        dims[0] as i16,
        dims[1] as i16,
        dims[2] as i16,
        1,
        1,
        1,
        1,
    ];
    nii.pixdim = [
        qfac,
        spacing[0] as f32,
        spacing[1] as f32,
        spacing[2] as f32,
        1.0,
        1.0,
        1.0,
        1.0,
    ];
    nii
}

/// A rotation by `deg` degrees about `axis`.
fn rotation(axis: DVec3, deg: f64) -> DMat3 {
    DMat3::from_axis_angle(axis.normalize(), deg.to_radians())
}

/// The synthetic patient: 28 x 22 x 18 u8 voxels of 2 x 2.5 x 3 mm holding a big ball (the
/// head) and a small one (a marker) off to one side and up, so that neither a mirror nor a
/// flip maps it onto itself.
fn patient() -> (Vec<u8>, [u16; 3], [f64; 3]) {
    let dims = [28u16, 22, 18];
    let spacing = [2.0, 2.5, 3.0];
    let mut data = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = DVec3::new(i as f64, j as f64, k as f64) * DVec3::from_array(spacing);
                let head = p.distance(DVec3::new(26.0, 27.0, 24.0)) < 16.0;
                let marker = p.distance(DVec3::new(46.0, 44.0, 40.0)) < 7.0;
                data.push(if marker {
                    250
                } else if head {
                    160
                } else {
                    0
                });
            }
        }
    }
    (data, dims, spacing)
}

/// The sform of the synthetic patient: voxel axes rotated 35 degrees about (1, 2, 0.5), the
/// first reversed (a mirror, as in files stored in radiological order), and an origin far
/// from zero.
fn oblique_sform(spacing: [f64; 3]) -> DMat4 {
    let r = rotation(DVec3::new(1.0, 2.0, 0.5), 35.0)
        * DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
    let m = r * DMat3::from_diagonal(DVec3::from_array(spacing));
    DMat4::from_cols(
        m.x_axis.extend(0.0),
        m.y_axis.extend(0.0),
        m.z_axis.extend(0.0),
        DVec4::new(-87.5, 120.25, -40.0, 1.0),
    )
}

fn sform_rows(m: DMat4) -> [[f32; 4]; 3] {
    let r = m.transpose().to_cols_array_2d();
    [0, 1, 2].map(|i| r[i].map(|x| x as f32))
}

fn write_tmp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("volslice-orientation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // One file per call: the backends' trials run in parallel threads and would otherwise
    // read each other's half-written file.
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let p = dir.join(format!("{n}-{name}"));
    std::fs::write(&p, bytes).unwrap();
    p
}

/// The synthetic patient as a NIfTI file with the oblique, mirrored sform, and that sform
/// rounded to f32 as the file holds it.
fn oblique_patient() -> (Volume, DMat4) {
    let (data, dims, spacing) = patient();
    let m = oblique_sform(spacing);
    let rows = sform_rows(m);
    let nii = Nii {
        sform: Some(rows),
        ..u8_nii(dims, 1.0, spacing)
    };
    let path = write_tmp("oblique.nii", &nii.bytes(&data));
    let v = volslice::io::read_volume(&path).unwrap();
    let mut file = DMat4::IDENTITY;
    for (r, row) in rows.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            file.col_mut(c)[r] = f64::from(*x);
        }
    }
    (v, file)
}

/// Opaque above 100 (the balls), transparent below 50 (air).
fn patient_tf() -> TransferFunction {
    let p = |value, opacity| ControlPoint {
        value,
        color: [1.0, 0.9, 0.8],
        opacity,
    };
    TransferFunction::new(vec![p(50.0, 0.0), p(100.0, 0.8), p(255.0, 0.8)], None).unwrap()
}

/// The silhouette an anterior orthographic view of `volume` must show: each voxel with
/// opacity above `min_opacity`, placed by `world_from_voxel` (RAS+ mm) and projected with image right
/// = -x, image up = +z, the image centred on the box centre and `2 * radius` high.
fn anterior_silhouette(
    volume: &Volume,
    tf: &TransferFunction,
    world_from_voxel: DMat4,
    n: u32,
    min_opacity: f64,
) -> Vec<bool> {
    let [nx, ny, nz] = volume.dims();
    let centre = world_from_voxel.transform_point3(
        DVec3::new(f64::from(nx - 1), f64::from(ny - 1), f64::from(nz - 1)) * 0.5,
    );
    let height = volume.extent().length();
    let mut mask = vec![false; (n * n) as usize];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if tf.eval(volume.voxel(i, j, k)).1 <= min_opacity {
                    continue;
                }
                let p = world_from_voxel.transform_point3(DVec3::new(
                    f64::from(i),
                    f64::from(j),
                    f64::from(k),
                )) - centre;
                let (right, up) = (-p.x, p.z);
                let px = ((right / height + 0.5) * f64::from(n)).floor();
                let py = ((0.5 - up / height) * f64::from(n)).floor();
                if (0.0..f64::from(n)).contains(&px) && (0.0..f64::from(n)).contains(&py) {
                    mask[(py as u32 * n + px as u32) as usize] = true;
                }
            }
        }
    }
    mask
}

/// `mask` grown by `r` pixels (a square neighbourhood).
fn dilate(mask: &[bool], n: u32, r: i32) -> Vec<bool> {
    let n = n as i32;
    (0..n * n)
        .map(|at| {
            let (x, y) = (at % n, at / n);
            (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    (0..n).contains(&u) && (0..n).contains(&v) && mask[(v * n + u) as usize]
                })
            })
        })
        .collect()
}

/// How far a rendered silhouette (alpha above `ALPHA`) is from the expected one: the
/// fraction of the pixels of `core` (voxels clearly visible) the image leaves empty, and the
/// fraction of the image's opaque pixels more than `GROW` pixels from any pixel of `expected`
/// (voxels with any opacity).
fn silhouette_mismatch(image: &Image, core: &[bool], expected: &[bool], n: u32) -> (f64, f64) {
    // Voxel centres are points; the rendered field is trilinear, so its opaque region reaches
    // up to a voxel past them, and a voxel of 2-3 mm is 0.7-1 pixel here: two pixels of slack.
    const GROW: i32 = 2;
    const ALPHA: f32 = 0.05;
    let near = dilate(expected, n, GROW);
    let opaque: Vec<bool> = image.pixels().iter().map(|p| p[3] > ALPHA).collect();
    let reach = dilate(&opaque, n, 1);
    let core_count = core.iter().filter(|&&e| e).count().max(1);
    let missed = core.iter().zip(&reach).filter(|(&e, &o)| e && !o).count();
    let opaque_count = opaque.iter().filter(|&&o| o).count().max(1);
    let stray = opaque.iter().zip(&near).filter(|(&o, &e)| o && !e).count();
    (
        missed as f64 / core_count as f64,
        stray as f64 / opaque_count as f64,
    )
}

/// The most of either mismatch fraction accepted: the outline is one or two pixels wide and
/// the expected mask is made of points, so a correct image misses well under 1%; a mirrored,
/// flipped or rotated one misses a large part (checked below with the mirror image).
const MISMATCH: f64 = 0.03;

/// `mask` mirrored left to right (`horizontal`) or turned upside down.
fn flip(mask: &[bool], n: u32, horizontal: bool) -> Vec<bool> {
    (0..n * n)
        .map(|at| {
            let (x, y) = (at % n, at / n);
            let (x, y) = if horizontal {
                (n - 1 - x, y)
            } else {
                (x, n - 1 - y)
            };
            mask[(y * n + x) as usize]
        })
        .collect()
}

/// Renders `scene` with every method's defaults at `n x n`.
fn every_method(b: &Backend, scene: &Scene, n: u32) -> Vec<(Method, Image)> {
    [
        Method::Reference,
        Method::Raycast,
        Method::AxisAligned,
        Method::ViewAligned,
    ]
    .into_iter()
    .map(|m| {
        let ctx = (m != Method::Reference).then_some(&b.ctx);
        let mut r = MethodConfig::default_for(m).renderer(ctx).unwrap();
        (m, r.render(scene, &FrameSpec::new(n, n)).unwrap().image)
    })
    .collect()
}

fn check_anterior(
    b: &Backend,
    what: &str,
    scene: &Scene,
    world_from_voxel: DMat4,
    asymmetric: (bool, bool),
) {
    let n = 64;
    let (v, tf) = (scene.volume(), scene.transfer_function());
    let expected = anterior_silhouette(v, tf, world_from_voxel, n, 0.0);
    // Clearly visible: a ray through one such voxel alone reaches the image's alpha threshold.
    let core = anterior_silhouette(v, tf, world_from_voxel, n, 0.1);
    let area = core.iter().filter(|&&e| e).count();
    assert!(
        area > 100,
        "{what}: the expected silhouette covers {area} pixels"
    );
    for (m, image) in every_method(b, scene, n) {
        let (missed, stray) = silhouette_mismatch(&image, &core, &expected, n);
        note!(
            "{} {what} {m:?}: missed {missed:.4}, stray {stray:.4}",
            b.name
        );
        assert!(
            missed <= MISMATCH && stray <= MISMATCH,
            "{} {what} {m:?}: {missed:.4} of the expected silhouette missed, {stray:.4} of the \
             image outside it (bound {MISMATCH})",
            b.name
        );
        // The check can fail: the expectation turned upside down (where the silhouette is not
        // symmetric top to bottom, `asymmetric.0`) or mirrored (`asymmetric.1`) does not pass.
        let mut wrong = Vec::new();
        if asymmetric.0 {
            wrong.push((
                "upside down",
                flip(&core, n, false),
                flip(&expected, n, false),
            ));
        }
        if asymmetric.1 {
            wrong.push(("mirrored", flip(&core, n, true), flip(&expected, n, true)));
        }
        for (how, c, e) in wrong {
            let (mm, ms) = silhouette_mismatch(&image, &c, &e, n);
            assert!(
                mm.max(ms) > 4.0 * MISMATCH,
                "{what} {m:?} {how}: {mm:.3} {ms:.3}"
            );
        }
    }
}

/// The oblique, mirrored synthetic patient from the front, every method, against the
/// independent projection.
fn oblique_patient_renders_upright_from_the_front(b: &Backend) {
    let (v, file) = oblique_patient();
    assert!(v.orientation().unwrap().is_mirrored());
    let scene =
        Scene::new(Arc::new(v), patient_tf()).with_camera(Camera::anatomical(View::Anterior));
    check_anterior(b, "oblique patient", &scene, file, (true, true));
}

/// The sform of a shared NIfTI file, read with the `nifti` crate (not volslice's reader).
fn file_sform(path: &std::path::Path) -> DMat4 {
    let h = nifti::NiftiHeader::from_file(path).unwrap();
    assert!(
        h.sform_code > 0,
        "{}: the test expects an sform",
        path.display()
    );
    let rows = [h.srow_x, h.srow_y, h.srow_z];
    let mut m = DMat4::IDENTITY;
    for (r, row) in rows.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            m.col_mut(c)[r] = f64::from(*x);
        }
    }
    m
}

fn shared_mri_renders_upright_from_the_front(b: &Backend) {
    // The head with its neck is not symmetric top to bottom; the brain-only b0 image nearly
    // is (its upside-down silhouette misses only 3.6%), and neither is left to right.
    for (name, asymmetric) in [(MRI_HEAD, (true, false)), (ANISO_VOX, (false, false))] {
        let path = data_path(name);
        let v = volslice::io::read_volume(&path).unwrap();
        let tf = volslice::scene::transfer::presets::for_volume(&v);
        let scene = Scene::new(Arc::new(v), tf).with_camera(Camera::anatomical(View::Anterior));
        check_anterior(b, name, &scene, file_sform(&path), asymmetric);
    }
}

/// Each GPU method on the oriented patient against the reference at its defaults' sample
/// distance, orthographic off the view's axes, perspective, and from inside: no worse than the
/// same method on the same voxels without an orientation seen from the same box-frame
/// direction (a rigid motion of the camera and the box together changes nothing but
/// rounding). Skipping and culling on (the defaults) exercise the stencil's box faces, which
/// wind the other way on screen under the mirror.
fn oriented_volume_is_as_accurate_as_a_plain_one(b: &Backend) {
    let (oriented, _) = oblique_patient();
    let plain = Volume::new(
        oriented.dims(),
        oriented.spacing().to_array(),
        oriented.data().clone(),
    )
    .unwrap();
    let format = comparison_format(&b.ctx);
    let cameras = [
        ("ortho", Camera::orbit(25.0, 15.0).with_view(View::Anterior)),
        (
            "perspective",
            Camera::orbit(-40.0, 30.0)
                .with_view(View::Left)
                .with_perspective(45.0),
        ),
        (
            "inside",
            Camera {
                distance: Some(5.0),
                projection: Projection::Perspective { fov_y_deg: 70.0 },
                ..Camera::orbit(10.0, -20.0).with_view(View::Superior)
            },
        ),
    ];
    let mut kept = Renderers::default();
    for (what, camera) in cameras {
        let a = Scene::new(Arc::new(oriented.clone()), patient_tf()).with_camera(camera);
        let frame = a.camera_frame(48, 48).unwrap();
        assert!(frame.mirrored);
        // The same box-frame view direction for the plain volume: the orbit angles of the
        // box-frame forward under View::Axes (up differs; the error statistic does not care).
        let f = frame.forward;
        let plain_camera = Camera {
            view: View::Axes,
            azimuth_deg: (-f.x).atan2(-f.z).to_degrees(),
            elevation_deg: (-f.y).asin().to_degrees(),
            ..camera
        };
        let p = Scene::new(Arc::new(plain.clone()), patient_tf()).with_camera(plain_camera);
        let spec = FrameSpec::new(48, 48);
        let reference = |s: &Scene| {
            MethodConfig::default_for(Method::Reference)
                .renderer(None)
                .unwrap()
                .render(s, &spec)
                .unwrap()
                .image
        };
        let (ra, rp) = (reference(&a), reference(&p));
        for m in [Method::Raycast, Method::AxisAligned, Method::ViewAligned] {
            let config = MethodConfig::default_for(m).with_format(format);
            // Kept across the views (a renderer's first frame compiles its pipelines).
            let r = kept.get(config, || config.renderer(Some(&b.ctx)).unwrap());
            let ea = crate::common::diff(&r.render(&a, &spec).unwrap().image, &ra).max;
            let ep = crate::common::diff(&r.render(&p, &spec).unwrap().image, &rp).max;
            let bound = 2.0 * ep
                + tolerance(Method::Raycast, format, Metric::Rounding)
                    .max
                    .max(1e-4);
            note!("{} {what} {m:?}: oriented {ea:.3e}, plain {ep:.3e}", b.name);
            assert!(
                ea <= bound,
                "{} {what} {m:?}: oriented max error {ea:.3e} against the reference, plain \
                 {ep:.3e} (bound {bound:.3e})",
                b.name
            );
        }
        assert!(
            ra.pixels().iter().any(|p| p[3] > 0.5),
            "{what}: the patient is in view"
        );
    }
}

/// The qform (quaternion, qfac, offset) gives the same transform as the sform it stands for,
/// and an sform wins over a qform.
fn nifti_qform_and_sform() {
    let (data, dims, spacing) = patient();
    // 90 degrees about z: quaternion (a, b, c, d) = (cos 45, 0, 0, sin 45); qfac -1 flips k.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let nii = Nii {
        qform: Some(([0.0, 0.0, h], [10.0, -20.0, 30.0])),
        ..u8_nii(dims, -1.0, spacing)
    };
    let v = volslice::io::read_volume(write_tmp("qform.nii", &nii.bytes(&data))).unwrap();
    let o = v.orientation().unwrap();
    let expected = DMat3::from_cols(DVec3::Y, -DVec3::X, -DVec3::Z);
    assert!(
        (o.axes() - expected)
            .to_cols_array()
            .iter()
            .all(|d| d.abs() < 1e-6),
        "{:?}",
        o.axes()
    );
    assert_eq!(o.origin(), DVec3::new(10.0, -20.0, 30.0));
    assert_eq!(o.axis_code(), "ALI");
    assert_eq!(v.spacing(), DVec3::from_array(spacing));

    // With an sform as well, the sform is used (and its column lengths are the spacing).
    let m = oblique_sform([1.5, 2.5, 3.5]);
    let nii = Nii {
        sform: Some(sform_rows(m)),
        ..nii
    };
    let v = volslice::io::read_volume(write_tmp("both.nii", &nii.bytes(&data))).unwrap();
    assert!(
        (v.spacing() - DVec3::new(1.5, 2.5, 3.5))
            .abs()
            .max_element()
            < 1e-5
    );
    let w = v.world_from_voxel();
    assert!(
        (w - m).to_cols_array().iter().all(|d| d.abs() < 1e-4),
        "{w:?} vs {m:?}"
    );

    // A sheared sform falls back to the qform.
    let mut rows = sform_rows(m);
    rows[0][1] += 1.0;
    let nii = Nii {
        sform: Some(rows),
        ..nii
    };
    let v = volslice::io::read_volume(write_tmp("sheared.nii", &nii.bytes(&data))).unwrap();
    assert_eq!(v.orientation().unwrap().axis_code(), "ALI");

    // No sform or qform code: no orientation, the grid as stored (today's behaviour).
    let nii = Nii {
        sform: None,
        qform: None,
        ..nii
    };
    let v = volslice::io::read_volume(write_tmp("plain.nii", &nii.bytes(&data))).unwrap();
    assert!(v.orientation().is_none());
    assert_eq!(v.orientation_or_axes().axis_code(), "RAS");
}

fn nrrd_space_directions() {
    let header = |space: &str, dirs: &str, origin: &str| {
        let mut h = format!(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 3 4\nencoding: raw\n{space}space directions: {dirs}\n{origin}\n"
        );
        h.extend(std::iter::repeat_n('\u{1}', 24));
        h
    };
    let read = |text: String| volslice::io::read_nrrd_bytes("t.nrrd", text.as_bytes());
    // LPS: x and y negated into RAS.
    let v = read(header(
        "space: left-posterior-superior\n",
        "(0,2,0) (-3,0,0) (0,0,4)",
        "space origin: (1,2,3)\n",
    ))
    .unwrap();
    let o = v.orientation().unwrap();
    assert_eq!(o.axes(), DMat3::from_cols(-DVec3::Y, DVec3::X, DVec3::Z));
    assert_eq!(o.origin(), DVec3::new(-1.0, -2.0, 3.0));
    assert_eq!(o.axis_code(), "PRS");
    assert_eq!(v.spacing(), DVec3::new(2.0, 3.0, 4.0));
    // RAS as written; no origin is the origin.
    let v = read(header("space: RAS\n", "(1,0,0) (0,1,0) (0,0,1)", "")).unwrap();
    assert_eq!(v.orientation().unwrap().origin(), DVec3::ZERO);
    // No patient frame: no orientation.
    let v = read(header(
        "space: scanner-xyz\n",
        "(1,0,0) (0,1,0) (0,0,1)",
        "",
    ))
    .unwrap();
    assert!(v.orientation().is_none());
    let v = read(header("", "(1,0,0) (0,1,0) (0,0,1)", "")).unwrap();
    assert!(v.orientation().is_none());
    // Sheared directions and a bad origin are refused with the field named.
    let e = read(header("space: LPS\n", "(1,0,0) (1,1,0) (0,0,1)", ""))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("space directions") && e.contains("sheared"),
        "{e}"
    );
    let e = read(header(
        "space: LPS\n",
        "(1,0,0) (0,1,0) (0,0,1)",
        "space origin: (1,2)\n",
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("space origin"), "{e}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(nifti_qform_and_sform),
        cpu!(nrrd_space_directions),
        gpu!(oblique_patient_renders_upright_from_the_front),
        gpu!(shared_mri_renders_upright_from_the_front)
            .needs_data(MRI_HEAD)
            .needs_data(ANISO_VOX),
        gpu!(oriented_volume_is_as_accurate_as_a_plain_one),
    ]
}
