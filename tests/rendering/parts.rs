//! Parts of a volume (`Scene::with_part`, sort-last rendering): every GPU method draws the
//! samples of one box of bricks from a transparent image, reading only a window of the volume
//! (the part and its apron); the parts' images composed by "over" in visibility order equal
//! the whole volume's image within f32 rounding, for slabs along each axis and at every view
//! of `cameras`.

use crate::common::fixtures::{cameras, phantom_scene};
use crate::common::harness::{cpu, gpu, note, Backend, Test};

use volslice::gpu::bricks::Bricking;
use volslice::gpu::TargetFormat;
use volslice::measure::metrics::compare_all;
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::classification::ClassificationDecision;
use volslice::scene::phantom::Phantom;
use volslice::scene::volume::VoxelBox;
use volslice::{FrameSpec, Image, Light, Renderer, Scene};

/// The bound of a composed image against the whole one: the same samples in the same order,
/// the composite associated differently ("over" of partial images instead of one running
/// sum): f32 rounding of a few hundred terms.
const PARTS_MAX: f64 = 1e-5;

/// View-aligned slicing, shaded: the whole image samples through its atlas (one pass per run
/// of planes), a part brick by brick (`fs_brick`), and the two paths' gradients differ at the
/// perspective camera inside the volume by up to 2.0e-5 post-classified and 4.1e-5
/// pre-integrated (what `auto` picks for the CT phantom: the slab's gradient at its midpoint,
/// read through either path; measured with and without skipping, the same for parts along
/// each axis: the paths, not the parts).
const VIEW_SHADED_MAX: f64 = 5e-5;

/// Cores of 16 voxels on a 48^3 phantom: 3 x 3 x 3 bricks.
const BRICK: u32 = 16;
const N: u32 = 48;

/// The largest difference of any channel (as tests/rendering/bricking.rs measures it).
fn max_diff(a: &Image, b: &Image) -> f64 {
    let m = compare_all(a, b).unwrap();
    m.max_abs_color.max(m.max_abs_alpha)
}

/// `front` over `back`, premultiplied, pixel by pixel (the compositor's `over`).
fn over(front: &Image, back: &Image) -> Image {
    let pixels = front
        .pixels()
        .iter()
        .zip(back.pixels())
        .map(|(&f, &b)| volslice::distributed::over(f, b))
        .collect();
    Image::from_pixels(front.width(), front.height(), pixels).unwrap()
}

/// The volume cut along `axis` at `cuts` (voxel planes on brick boundaries), front to back for
/// the scene's camera: the slab holding the eye first, then outwards (orthographic: along the
/// view direction).
fn slabs(scene: &Scene, axis: usize, cuts: &[u32], spec: &FrameSpec) -> Vec<VoxelBox> {
    let dims = scene.volume().dims();
    let mut bounds = vec![0];
    bounds.extend_from_slice(cuts);
    bounds.push(dims[axis]);
    let parts: Vec<VoxelBox> = bounds
        .windows(2)
        .map(|w| {
            let mut b = VoxelBox::whole(dims);
            b.lo[axis] = w[0];
            b.hi[axis] = w[1];
            b
        })
        .collect();
    let cam = scene.camera_frame(spec.width, spec.height).unwrap();
    let v = scene.volume();
    let key = |b: &VoxelBox| -> i64 {
        let voxel = |x: f64| (x - v.box_min()[axis]) / v.spacing()[axis];
        if cam.perspective {
            let e = voxel(cam.eye[axis]);
            if e < f64::from(b.lo[axis]) {
                i64::from(b.lo[axis])
            } else if e >= f64::from(b.hi[axis]) {
                i64::from(dims[axis] - b.hi[axis])
            } else {
                -1
            }
        } else if cam.forward[axis] >= 0.0 {
            i64::from(b.lo[axis])
        } else {
            -i64::from(b.lo[axis])
        }
    };
    let mut parts = parts;
    parts.sort_by_key(key);
    parts
}

/// Each part's image (a window of the volume holding the part and 4 voxels around it), composed
/// front to back. Every part carries the whole scene's classification (`decision`, from the
/// whole frame), as a distributed frame gives every rank the one it decided from all of them.
fn composed(
    render: &mut dyn FnMut(&Scene) -> Image,
    scene: &Scene,
    parts: &[VoxelBox],
    decision: ClassificationDecision,
) -> Image {
    let dims = scene.volume().dims();
    let mut acc: Option<Image> = None;
    for p in parts {
        let window = scene.volume().window(p.grown([4; 3], dims)).unwrap();
        let part = Scene::new(window, scene.transfer_function().clone())
            .with_camera(scene.camera)
            .with_light(scene.light())
            .with_part(*p)
            .unwrap()
            .with_classification(decision);
        let image = render(&part);
        acc = Some(match acc {
            None => image,
            Some(front) => over(&front, &image),
        });
    }
    acc.unwrap()
}

fn parts_compose_to_the_whole_image(b: &Backend) {
    let format = TargetFormat::Rgba32Float.into();
    let spec = FrameSpec::new(40, 40);
    let bricking = Bricking {
        brick_size: Some(BRICK),
        ..Bricking::default()
    };
    let rc = RaycastOptions {
        format,
        bricking,
        early_termination: volslice::scene::optics::Termination::Off,
        ..RaycastOptions::default()
    };
    let va = ViewAlignedOptions {
        format,
        bricking,
        early_termination: volslice::scene::optics::Termination::Off,
        ..ViewAlignedOptions::default()
    };
    let aa = AxisAlignedOptions {
        format,
        bricking,
        early_termination: volslice::scene::optics::Termination::Off,
        ..AxisAlignedOptions::default()
    };
    let mut methods: Vec<(&str, Box<dyn Renderer>)> = vec![
        (
            "raycast",
            Box::new(RaycastRenderer::new(&b.ctx, rc).unwrap()),
        ),
        (
            "view",
            Box::new(ViewAlignedRenderer::new(&b.ctx, va).unwrap()),
        ),
        (
            "axis",
            Box::new(AxisAlignedRenderer::new(&b.ctx, aa).unwrap()),
        ),
    ];
    // One volume and transfer function for every view (clones share them: the renderers keep
    // what they derived from the whole volume between its frames).
    let ct = phantom_scene(Phantom::Ct, N, volslice::Camera::default());
    let radius = ct.volume().bounding_radius();
    let mut worst = [0f64; 3];
    let mut failures = Vec::new();
    for (view, camera) in cameras(radius) {
        for light in [None, Some(Light::default())] {
            let scene = ct.clone().with_camera(camera).with_light(light);
            for (m, (name, r)) in methods.iter_mut().enumerate() {
                let whole = r.render(&scene, &spec).unwrap();
                let decision = whole
                    .stats
                    .classification
                    .expect("a GPU frame's classification");
                let whole = whole.image;
                for (axis, cuts) in [(0, &[16u32, 32][..]), (1, &[32][..]), (2, &[16][..])] {
                    let parts = slabs(&scene, axis, cuts, &spec);
                    let image = composed(
                        &mut |s: &Scene| r.render(s, &spec).unwrap().image,
                        &scene,
                        &parts,
                        decision,
                    );
                    let d = max_diff(&whole, &image);
                    worst[m] = worst[m].max(d);
                    let bound = if *name == "view" && light.is_some() {
                        VIEW_SHADED_MAX
                    } else {
                        PARTS_MAX
                    };
                    if d > bound {
                        failures.push(format!(
                            "{name} {view} shaded {} axis {axis}: {d:.2e}",
                            light.is_some()
                        ));
                    }
                }
            }
        }
    }
    note!(
        "{}: CT 48^3, parts along x, y, z, six views, shaded and not: max ray caster {:.2e}, view-aligned {:.2e}, axis-aligned {:.2e} (bound {PARTS_MAX:.0e})",
        b.name, worst[0], worst[1], worst[2]
    );
    assert!(failures.is_empty(), "{failures:#?}");
}

fn windows_and_parts_are_checked() {
    let v = Phantom::Ct.volume(16).unwrap();
    let w = v
        .window(VoxelBox {
            lo: [0, 0, 4],
            hi: [16, 16, 12],
        })
        .unwrap();
    assert!(w.is_partial());
    assert_eq!(w.voxel_count(), 16 * 16 * 8);
    assert_eq!(w.voxel(3, 5, 7), v.voxel(3, 5, 7));
    assert_eq!(
        w.voxel(3, 5, 15),
        v.voxel(3, 5, 11),
        "outside: the nearest held voxel"
    );
    assert_eq!(w.value_range(), v.value_range());
    let err = v
        .window(VoxelBox {
            lo: [0, 0, 4],
            hi: [16, 16, 17],
        })
        .unwrap_err()
        .to_string();
    assert!(err.contains("not within"), "{err}");
    let tf = Phantom::Ct.transfer_function();
    let err = Scene::new(w, tf)
        .with_part(VoxelBox {
            lo: [0, 0, 0],
            hi: [16, 16, 8],
        })
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("reaches past the voxels the volume holds"),
        "{err}"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(windows_and_parts_are_checked),
        gpu!(parts_compose_to_the_whole_image),
    ]
}
