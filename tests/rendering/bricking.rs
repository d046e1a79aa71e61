//! Volumes split into bricks (`volslice::gpu::bricks`): the layout covers every voxel once and
//! orders the bricks front to back for every ray; the bricked ray caster equals the one-texture
//! ray caster within f32 rounding at every view of `cameras` (defaults, reference options,
//! pre-integrated, shaded, jittered); a volume past the adapter's 3D limit renders and matches
//! the f64 reference; a memory budget leaves empty bricks out and refuses what does not fit.

use crate::common::fixtures::{
    axis_aligned_into, bricks_of, cameras, phantom_scene, raycast_into, view_aligned_into,
};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::{tolerance, Metric};
use crate::common::Renderers;

use std::sync::Arc;

use glam::DVec3;
use volslice::gpu::bricks::{BrickLayout, Bricking};
use volslice::gpu::{TargetFormat, VolumeFormat};
use volslice::measure::metrics::compare_all;
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::scene::preintegration::Classification;
use volslice::scene::transfer::ControlPoint;
use volslice::scene::volume::ScalarData;
use volslice::{Camera, FrameSpec, Light, Method, Renderer, Scene, TransferFunction, Volume};

fn layout_covers_every_voxel_once() {
    for (dims, core, apron) in [
        ([48, 48, 48], [16, 16, 16], [2, 2, 2]),
        ([45, 38, 52], [20, 20, 20], [3, 2, 4]),
        ([100, 7, 9], [28, 8, 2], [2, 2, 2]),
    ] {
        let layout = BrickLayout::grid(dims, core, [apron[0], apron[1], apron[2]]).unwrap();
        let mut count = vec![0u8; dims.iter().map(|&d| d as usize).product()];
        for b in layout.bricks() {
            for a in 0..3 {
                assert!(b.hi[a] > b.lo[a] && b.hi[a] - b.lo[a] <= core[a], "{b:?}");
                if b.split(a) {
                    let used = b.hi[a] - b.lo[a] + 2 * apron[a];
                    assert!(b.texels()[a] >= used && b.texels()[a] < 2 * used);
                    assert!(b.texels()[a].is_power_of_two());
                } else {
                    assert_eq!((b.lo[a], b.hi[a], b.texels()[a]), (0, dims[a], dims[a]));
                }
            }
            for z in b.lo[2]..b.hi[2] {
                for y in b.lo[1]..b.hi[1] {
                    for x in b.lo[0]..b.hi[0] {
                        let i = x as usize
                            + dims[0] as usize * (y as usize + dims[1] as usize * z as usize);
                        count[i] += 1;
                    }
                }
            }
        }
        assert!(count.iter().all(|&c| c == 1), "{dims:?} / {core:?}");
        note!(
            "{dims:?} in cores of {core:?}: {:?} bricks",
            layout.counts()
        );
    }
}

/// A sort-last part without a brick size is drawn as one brick: its core is the part, its
/// texture the part and the apron (no power of two: it is the only brick drawn), the bricks
/// around it reach the volume's faces and are outside the part; a part that is the volume is
/// one texture, a brick size keeps the grid, and a part whose brick would exceed the budget
/// or the device falls back to the grid the budget asks for (the bricks beside it, never
/// uploaded, do not count).
fn plan_draws_a_part_as_one_brick() {
    use volslice::VoxelBox;
    let none = Bricking::default();
    let apron = [3; 3];
    let part = VoxelBox {
        lo: [0, 16, 40],
        hi: [96, 80, 96],
    };
    let layout = BrickLayout::plan([96, 96, 96], apron, 2048, 2, &none, Some(part)).unwrap();
    assert_eq!(layout.counts(), [1, 3, 2]);
    let inside: Vec<_> = layout
        .bricks()
        .filter(|b| part.contains_box(&VoxelBox { lo: b.lo, hi: b.hi }))
        .collect();
    assert_eq!(inside.len(), 1);
    let b = inside[0];
    assert_eq!((b.lo, b.hi), (part.lo, part.hi));
    assert_eq!(b.texels(), [96, 64 + 6, 56 + 6]);
    let covered: u64 = layout
        .bricks()
        .map(|b| {
            (0..3)
                .map(|a| u64::from(b.hi[a] - b.lo[a]))
                .product::<u64>()
        })
        .sum();
    assert_eq!(covered, 96 * 96 * 96, "the bricks tile the volume");
    let whole = VoxelBox::whole([96; 3]);
    assert!(
        BrickLayout::plan([96; 3], apron, 2048, 2, &none, Some(whole))
            .unwrap()
            .is_single()
    );
    let forced = Bricking {
        brick_size: Some(32),
        ..Bricking::default()
    };
    let grid = BrickLayout::plan([96; 3], apron, 2048, 2, &forced, Some(part)).unwrap();
    assert_eq!(grid.counts(), [3, 3, 3]);
    let tight = Bricking {
        memory_budget: Some(100_000),
        ..Bricking::default()
    };
    let budgeted = BrickLayout::plan([96; 3], apron, 2048, 2, &tight, Some(part)).unwrap();
    assert!(budgeted.len() > 6, "{:?}", budgeted.counts());
    // The budget holds the part's brick (96 x 96 x 22 texels, 396 KiB) but not the brick
    // beside it, which is never uploaded: the part is still one brick.
    let slab = VoxelBox {
        lo: [0, 0, 80],
        hi: [96, 96, 96],
    };
    let room = Bricking {
        memory_budget: Some(500_000),
        ..Bricking::default()
    };
    let one = BrickLayout::plan([96; 3], apron, 2048, 2, &room, Some(slab)).unwrap();
    assert_eq!(one.counts(), [1, 1, 2]);
}

fn plan_bricks_only_where_needed() {
    let none = Bricking::default();
    let apron = [2; 3];
    assert!(BrickLayout::plan([96, 96, 96], apron, 2048, 4, &none, None)
        .unwrap()
        .is_single());
    let long = BrickLayout::plan([3000, 96, 96], apron, 2048, 2, &none, None).unwrap();
    assert_eq!(long.counts(), [2, 1, 1], "the long axis alone is split");
    let texels: Vec<[u32; 3]> = long.bricks().map(|b| b.texels()).collect();
    assert_eq!(
        texels,
        [[2048, 96, 96], [1024, 96, 96]],
        "cores 2044 and 956"
    );
    let forced = Bricking {
        brick_size: Some(32),
        ..none
    };
    assert_eq!(
        BrickLayout::plan([64, 64, 40], apron, 2048, 4, &forced, None)
            .unwrap()
            .counts(),
        [2, 2, 2]
    );
    let e = BrickLayout::plan(
        [5000, 8, 8],
        apron,
        2048,
        4,
        &Bricking {
            brick_size: Some(2046),
            ..none
        },
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("4096 texels"), "{e}");
    // A brick size that covers the volume is one texture.
    let big = Bricking {
        brick_size: Some(128),
        ..none
    };
    assert!(BrickLayout::plan([64, 64, 40], apron, 2048, 4, &big, None)
        .unwrap()
        .is_single());
    // Over the budget: bricks small enough to leave empty ones out.
    let budget = Bricking {
        memory_budget: Some(1 << 20),
        ..none
    };
    let b = BrickLayout::plan([256, 256, 256], apron, 2048, 4, &budget, None).unwrap();
    assert!(!b.is_single() && b.len() >= 8, "{:?}", b.counts());
    // The bricks follow the budget: eight of them fit in it (issue 37: a budget under one
    // 128^3 brick was refused, asking for a smaller --brick-size).
    for budget_bytes in [1u64 << 20, 256 << 10] {
        let budget = Bricking {
            memory_budget: Some(budget_bytes),
            ..none
        };
        let b = BrickLayout::plan([256, 256, 256], apron, 2048, 4, &budget, None).unwrap();
        let brick = b.brick(0);
        let side = (brick.hi[0] - brick.lo[0] + 2 * apron[0]).next_power_of_two();
        assert!(
            8 * u64::from(side).pow(3) * 4 <= budget_bytes,
            "{budget_bytes} bytes: bricks of {side}^3 texels"
        );
    }
    for (bad, what) in [
        (
            Bricking {
                brick_size: Some(0),
                ..none
            },
            "brick-size",
        ),
        (
            Bricking {
                memory_budget: Some(0),
                ..none
            },
            "gpu-memory-budget",
        ),
    ] {
        let e = BrickLayout::plan([64; 3], apron, 2048, 4, &bad, None).unwrap_err();
        assert!(e.to_string().contains(what), "{e}");
    }
    let e = BrickLayout::plan([4000; 3], [1100; 3], 2048, 4, &none, None).unwrap_err();
    assert!(e.to_string().contains("max_texture_dimension_3d"), "{e}");
}

/// Along any ray, the bricks it passes through come in visibility order: checked by marching
/// rays of orthographic and perspective cameras (outside and inside the volume) in fine steps.
fn visibility_order_is_front_to_back_for_every_ray() {
    let dims = [45, 38, 52];
    let spacing = DVec3::new(1.0, 1.3, 0.8);
    let layout = BrickLayout::grid(dims, [10, 12, 9], [2; 3]).unwrap();
    let volume = Volume::new(
        dims,
        spacing.to_array(),
        ScalarData::U8(vec![0; dims.iter().map(|&d| d as usize).product()]),
    )
    .unwrap();
    let scene = Scene::new(volume, Phantom::Ct.transfer_function());
    let (bmin, bmax) = (scene.volume().box_min(), scene.volume().box_max());
    let radius = scene.volume().bounding_radius();
    let mut rays = 0;
    for (name, camera) in cameras(radius) {
        let cam = scene
            .clone()
            .with_camera(camera)
            .camera_frame(24, 24)
            .unwrap();
        let order = layout.visibility_order(&cam, bmin, spacing);
        let mut rank = vec![0; layout.len()];
        for (r, &i) in order.iter().enumerate() {
            rank[i] = r;
        }
        for py in 0..24 {
            for px in 0..24 {
                let ray = cam.ray(f64::from(px) + 0.5, f64::from(py) + 0.5);
                let mut last = None;
                let step = 0.05;
                for k in 0..(8.0 * radius / step) as usize {
                    let p = ray.origin + ray.dir * (k as f64 * step);
                    if p.cmplt(bmin).any() || p.cmpge(bmax).any() {
                        continue;
                    }
                    let v = (p - bmin) / spacing;
                    let b = (0..layout.len())
                        .find(|&i| {
                            let b = layout.brick(i);
                            (0..3).all(|a| v[a] >= f64::from(b.lo[a]) && v[a] < f64::from(b.hi[a]))
                        })
                        .unwrap();
                    if let Some(l) = last {
                        assert!(
                            rank[b] >= rank[l],
                            "{name}: pixel {px},{py} meets brick {b} after {l}"
                        );
                    }
                    last = Some(b);
                }
                rays += 1;
            }
        }
    }
    note!("{rays} rays checked");
}

/// A clamped box of the volume encodes like the voxels it stands for.
fn encoded_box_clamps_to_the_edge() {
    let dims = [5, 4, 3];
    let data: Vec<u8> = (0..60).map(|i| (i * 4) as u8).collect();
    let v = Volume::new(dims, [1.0; 3], ScalarData::U8(data.clone())).unwrap();
    let mut out = Vec::new();
    VolumeFormat::R32Float
        .encode_box(&v, [-2, -1, 1], [9, 6, 4], &mut out)
        .unwrap();
    let got: Vec<f32> = out
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let (lo, hi) = v.value_range();
    for z in 0..4i64 {
        for y in 0..6i64 {
            for x in 0..9i64 {
                let c = |i: i64, n: u32| i.clamp(0, i64::from(n) - 1) as usize;
                let (vx, vy, vz) = (c(x - 2, 5), c(y - 1, 4), c(z + 1, 3));
                let want = ((f64::from(data[vx + 5 * (vy + 4 * vz)]) - lo) / (hi - lo)) as f32;
                assert_eq!(got[(x + 9 * (y + 6 * z)) as usize], want, "{x},{y},{z}");
            }
        }
    }
}

fn raycast(
    ctx: &volslice::gpu::GpuContext,
    o: RaycastOptions,
    scene: &Scene,
    spec: &FrameSpec,
) -> volslice::Frame {
    RaycastRenderer::new(ctx, o)
        .unwrap()
        .render(scene, spec)
        .unwrap()
}

fn view_aligned(
    ctx: &volslice::gpu::GpuContext,
    o: ViewAlignedOptions,
    scene: &Scene,
    spec: &FrameSpec,
) -> volslice::Frame {
    ViewAlignedRenderer::new(ctx, o)
        .unwrap()
        .render(scene, spec)
        .unwrap()
}

/// A frame of `scene` from the renderer of `config` kept in `kept` (built the first time):
/// the trials below render many views with a few options, and a renderer's first frame
/// compiles its pipelines (most of a second on the CPU drivers) where its later frames take
/// milliseconds.
fn kept_frame(
    kept: &mut Renderers,
    ctx: &volslice::gpu::GpuContext,
    config: MethodConfig,
    scene: &Scene,
    spec: &FrameSpec,
) -> volslice::Frame {
    kept.get(config, || config.renderer(Some(ctx)).unwrap())
        .render(scene, spec)
        .unwrap()
}

/// The bound for a bricked image against the one-texture image (the issue's): every sample
/// is taken at the same position, in the same order, from a brick texture whose coordinate
/// conversion rounds nothing (power-of-two sizes), so what is left is the rounding of the
/// sample position where the shader and the sampler compute it differently.
const BRICKED_MAX: f64 = 1e-5;

/// The largest channel difference of two images.
fn max_diff(a: &volslice::Image, b: &volslice::Image) -> f64 {
    let m = compare_all(a, b).unwrap();
    m.max_abs_color.max(m.max_abs_alpha)
}

fn bricked_raycast_equals_one_texture(b: &Backend) {
    let n = 40;
    let format = TargetFormat::Rgba32Float.into();
    let spec = FrameSpec::new(48, 48);
    let mut worst: f64 = 0.0;
    let mut kept = Renderers::default();
    let ct = phantom_scene(Phantom::Ct, n, Camera::default());
    for (name, camera) in cameras(ct.volume().bounding_radius()) {
        for (what, base, light) in [
            ("defaults", raycast_into(format), None),
            (
                "reference options",
                RaycastOptions::reference(TargetFormat::Rgba32Float),
                None,
            ),
            ("shaded", raycast_into(format), Some(Light::default())),
            (
                "pre-integrated shaded",
                RaycastOptions {
                    format,
                    classification: Classification::PreIntegrated.into(),
                    ..RaycastOptions::default()
                },
                Some(Light::default()),
            ),
            (
                "jitter",
                RaycastOptions {
                    format,
                    jitter: true,
                    ..RaycastOptions::default()
                },
                None,
            ),
        ] {
            let scene = ct.clone().with_camera(camera).with_light(light);
            let one = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::Raycast(base),
                &scene,
                &spec,
            );
            assert_eq!(one.stats.bricks, None);
            let bricked_opts = RaycastOptions {
                bricking: bricks_of(14),
                ..base
            };
            let bricked = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::Raycast(bricked_opts),
                &scene,
                &spec,
            );
            let drawn = bricked
                .stats
                .bricks
                .expect("bricked frames count their bricks");
            assert!((1..=27).contains(&drawn), "{drawn} of 27 bricks");
            let max = max_diff(&one.image, &bricked.image);
            worst = worst.max(max);
            note!("{name}, {what}: {drawn} bricks, max {max:.2e}");
            // The alpha sum guards against two blank images agreeing.
            let covered: f64 = one.image.pixels().iter().map(|p| f64::from(p[3])).sum();
            assert!(covered > 10.0, "{name}: the view shows the volume");
        }
    }
    note!(
        "{}: bricked vs one texture, worst max {worst:.2e} (bound {BRICKED_MAX:.0e})",
        b.name
    );
    assert!(
        worst <= BRICKED_MAX,
        "bricked differs by {worst:.2e} > {BRICKED_MAX:.0e}"
    );
}

/// The bound for shaded images through the atlas: the headlight's normal is the gradient's
/// direction, which the atlas's rounding of the sample position (above) turns where the
/// gradient nearly vanishes; measured 1.8e-5 at most (one pixel, pre-integrated, whose
/// shading sits at slab midpoints); before slots mirrored the brick grid (positions up to 432
/// texels, 2^-15 rounding) it was 4.5e-3 head-on. A wrong brick or slot shows as 1e-2 and more.
const SHADED_MAX: f64 = 1e-4;

/// View-aligned slicing through the atlas against one texture. Each sample finds its brick's
/// slot, and the slot's position added to the sample's rounds to the atlas's precision (one
/// ulp of its coordinate: slots mirror the brick grid where every brick is held, so that is
/// about the volume's own), so the images are not bit for bit equal: unshaded within the
/// issue's 1e-5 (measured 5.1e-6 at most), shaded within SHADED_MAX.
fn bricked_view_aligned_equals_one_texture(b: &Backend) {
    let n = 40;
    let format = TargetFormat::Rgba32Float.into();
    let spec = FrameSpec::new(48, 48);
    let mut worst: f64 = 0.0;
    let mut worst_shaded: f64 = 0.0;
    let mut kept = Renderers::default();
    let ct = phantom_scene(Phantom::Ct, n, Camera::default());
    for (name, camera) in cameras(ct.volume().bounding_radius()) {
        for (what, base, light) in [
            ("defaults", view_aligned_into(format), None),
            (
                "no skipping or culling, one plane per fragment",
                ViewAlignedOptions {
                    format,
                    empty_space_skipping: false,
                    early_termination: volslice::scene::optics::Termination::Off,
                    slices_per_pass: Some(1),
                    ..ViewAlignedOptions::default()
                },
                None,
            ),
            (
                "pre-integrated",
                ViewAlignedOptions {
                    format,
                    classification: Classification::PreIntegrated.into(),
                    ..ViewAlignedOptions::default()
                },
                None,
            ),
            ("shaded", view_aligned_into(format), Some(Light::default())),
            (
                "pre-integrated shaded",
                ViewAlignedOptions {
                    format,
                    classification: Classification::PreIntegrated.into(),
                    ..ViewAlignedOptions::default()
                },
                Some(Light::default()),
            ),
        ] {
            let scene = ct.clone().with_camera(camera).with_light(light);
            let one = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::ViewAligned(base),
                &scene,
                &spec,
            );
            assert_eq!(one.stats.bricks, None);
            let bricked_opts = ViewAlignedOptions {
                bricking: bricks_of(14),
                ..base
            };
            let bricked = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::ViewAligned(bricked_opts),
                &scene,
                &spec,
            );
            let held = bricked.stats.bricks.expect("an atlas counts its bricks");
            assert!((1..=27).contains(&held), "{held} of 27 bricks");
            let max = max_diff(&one.image, &bricked.image);
            let slot = if light.is_some() {
                &mut worst_shaded
            } else {
                &mut worst
            };
            *slot = slot.max(max);
            note!("{name}, {what}: {held} bricks in the atlas, max {max:.2e}");
            let covered: f64 = one.image.pixels().iter().map(|p| f64::from(p[3])).sum();
            assert!(covered > 10.0, "{name}: the view shows the volume");
        }
    }
    note!(
        "{}: view-aligned through the atlas vs one texture, worst max {worst:.2e} unshaded \
         (bound {BRICKED_MAX:.0e}), {worst_shaded:.2e} shaded (bound {SHADED_MAX:.0e})",
        b.name
    );
    assert!(
        worst <= BRICKED_MAX,
        "bricked differs by {worst:.2e} > {BRICKED_MAX:.0e}"
    );
    assert!(
        worst_shaded <= SHADED_MAX,
        "bricked, shaded, differs by {worst_shaded:.2e} > {SHADED_MAX:.0e}"
    );
}

/// Axis-aligned slicing with its stacks split into arrays of 14 layers: every layer read
/// picks its part, the texel coordinates within a layer are unchanged, so the images equal
/// those of one array per stack.
fn split_stacks_equal_one_array(b: &Backend) {
    let n = 40;
    let format = TargetFormat::Rgba32Float.into();
    let spec = FrameSpec::new(48, 48);
    let mut worst: f64 = 0.0;
    let mut kept = Renderers::default();
    let ct = phantom_scene(Phantom::Ct, n, Camera::default());
    for (name, camera) in cameras(ct.volume().bounding_radius()) {
        for (what, base, light) in [
            ("defaults", axis_aligned_into(format), None),
            ("shaded", axis_aligned_into(format), Some(Light::default())),
            (
                "pre-integrated, 8 slices per pass",
                AxisAlignedOptions {
                    format,
                    classification: Classification::PreIntegrated.into(),
                    slices_per_pass: Some(8),
                    ..AxisAlignedOptions::default()
                },
                None,
            ),
        ] {
            let scene = ct.clone().with_camera(camera).with_light(light);
            let one = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::AxisAligned(base),
                &scene,
                &spec,
            );
            let split = kept_frame(
                &mut kept,
                &b.ctx,
                MethodConfig::AxisAligned(AxisAlignedOptions {
                    bricking: bricks_of(14),
                    ..base
                }),
                &scene,
                &spec,
            );
            let max = max_diff(&one.image, &split.image);
            worst = worst.max(max);
            assert_eq!((one.stats.bricks, split.stats.bricks), (None, Some(3)));
            note!("{name}, {what}: stacks in 3 arrays, max {max:.2e}");
            let covered: f64 = one.image.pixels().iter().map(|p| f64::from(p[3])).sum();
            assert!(covered > 10.0, "{name}: the view shows the volume");
        }
    }
    note!(
        "{}: split stacks vs one array, worst max {worst:.2e} (bound {BRICKED_MAX:.0e})",
        b.name
    );
    assert!(worst <= BRICKED_MAX, "split stacks differ by {worst:.2e}");
}

fn axis_aligned(
    ctx: &volslice::gpu::GpuContext,
    o: AxisAlignedOptions,
    scene: &Scene,
    spec: &FrameSpec,
) -> volslice::Frame {
    AxisAlignedRenderer::new(ctx, o)
        .unwrap()
        .render(scene, spec)
        .unwrap()
}

/// A volume longer than the adapter's 3D limit (3000x24x24 on GL's 2048; limit + 52 elsewhere;
/// the 96x96 cross-section measured the same for the ray caster and view-aligned
/// slicing, and 5.9e-3 for axis-aligned slicing: its own sampling error at this view, over the
/// 5e-3 measured on small phantoms, as split stacks are bit for bit one array's)
/// renders with the ray caster, bricked automatically, and matches the f64 reference within
/// the bound of unbricked volumes. The slicers refuse it, naming the limit.
fn volume_past_the_3d_limit_renders(b: &Backend) {
    let max = b.ctx.limits().max_texture_dimension_3d;
    let nx = if max <= 2048 { 3000 } else { max + 52 };
    let dims = [nx, 24, 24];
    // A tube along x whose value varies along it, so every brick holds visible structure.
    let data: Vec<f32> = (0..24 * 24 * nx as usize)
        .map(|i| {
            let x = (i % nx as usize) as f64;
            let y = ((i / nx as usize) % 24) as f64 - 11.5;
            let z = (i / (nx as usize * 24)) as f64 - 11.5;
            let r = (y * y + z * z).sqrt();
            let wave = 0.5 + 0.5 * (x * 0.01).sin();
            ((10.0 - r).clamp(0.0, 1.0) * wave) as f32
        })
        .collect();
    let volume = Volume::new(dims, [1.0; 3], ScalarData::F32(data)).unwrap();
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    let tf = TransferFunction::new(
        vec![
            p(0.0, [0.0; 3], 0.0),
            p(0.3, [1.0, 0.5, 0.2], 0.02),
            p(1.0, [0.3, 0.7, 1.0], 0.05),
        ],
        Some(1.0),
    )
    .unwrap();
    // Down the tube from beyond its end, so that every ray crosses from one brick into the
    // other (cores 2044 and the rest on GL).
    let scene = Scene::new(Arc::new(volume), tf).with_camera(
        Camera::orbit(90.0, 25.0)
            .with_distance(1500.0)
            .with_perspective(20.0),
    );
    let spec = FrameSpec::new(64, 40).with_sample_distance(1.0);
    let format = volslice::gpu::FormatChoice::Auto;
    let frame = raycast(&b.ctx, raycast_into(format), &scene, &spec);
    let bricks = frame.stats.bricks.expect("the volume is bricked");
    assert!(bricks >= 2, "{bricks} bricks drawn");
    let reference = ReferenceRenderer::new()
        .render(&scene, &spec)
        .unwrap()
        .image;
    let m = compare_all(&reference, &frame.image).unwrap();
    let stored = frame.stats.format.unwrap();
    let bound = tolerance(
        Method::Raycast,
        if stored == TargetFormat::Rgba32Float
            && volslice::gpu::VolumeFormat::best(&b.ctx, scene.volume()) == VolumeFormat::R32Float
        {
            TargetFormat::Rgba32Float
        } else {
            TargetFormat::Rgba16Float
        },
        Metric::AgainstReference,
    );
    let worst = m.max_abs_color.max(m.max_abs_alpha);
    note!(
        "{}: {nx}x24x24 against a 3D limit of {max}: ray caster, {bricks} bricks, max \
         {worst:.2e} vs the f64 reference (bound {:.0e}: {})",
        b.name,
        bound.max,
        bound.reason
    );
    bound.check("ray caster, bricked", worst);
    let covered: f64 = reference.pixels().iter().map(|p| f64::from(p[3])).sum();
    assert!(covered > 20.0, "the view shows the tube ({covered})");
    // View-aligned slicing through the atlas: the bound tests/rendering/view_aligned.rs holds it to
    // against the reference at the same step (0.016 s^2, the sample-placement term, plus
    // blending over the planes a ray meets).
    let va = view_aligned(&b.ctx, ViewAlignedOptions::default(), &scene, &spec);
    let held = va.stats.bricks.expect("the volume is an atlas");
    let m = compare_all(&reference, &va.image).unwrap();
    let va_worst = m.max_abs_color.max(m.max_abs_alpha);
    let planes = 2.0 * scene.volume().bounding_radius() + 2.0;
    let va_bound = 0.016
        + tolerance(
            Method::ViewAligned,
            va.stats.format.unwrap(),
            Metric::Blending { slices: planes },
        )
        .max;
    note!(
        "{}: view-aligned, {held} bricks in the atlas, max {va_worst:.2e} vs the f64 reference \
         (bound {va_bound:.2e})",
        b.name
    );
    assert!(held >= 2, "{held} bricks");
    assert!(va_worst <= va_bound, "{va_worst:.2e} > {va_bound:.2e}");
    // Axis-aligned slicing: the x stack (more layers than one array holds) in two arrays,
    // built on the CPU.
    let aa = axis_aligned(&b.ctx, AxisAlignedOptions::default(), &scene, &spec);
    let m = compare_all(&reference, &aa.image).unwrap();
    let aa_worst = m.max_abs_color.max(m.max_abs_alpha);
    let aa_bound = tolerance(
        Method::AxisAligned,
        if aa.stats.format == Some(TargetFormat::Rgba32Float) && stored == TargetFormat::Rgba32Float
        {
            TargetFormat::Rgba32Float
        } else {
            TargetFormat::Rgba16Float
        },
        Metric::AgainstReference,
    );
    note!(
        "{}: axis-aligned, the stack in {:?} arrays, max {aa_worst:.2e} vs the f64 reference \
         (bound {:.0e}: {})",
        b.name,
        aa.stats.bricks,
        aa_bound.max,
        aa_bound.reason
    );
    assert!(aa.stats.bricks >= Some(2), "the x stack is split");
    aa_bound.check("axis-aligned, split stack", aa_worst);
}

/// Under a memory budget below the whole texture, the volume is bricked and only the bricks
/// with visible samples are uploaded; a budget they do not fit is refused, naming both sizes.
fn memory_budget_leaves_empty_bricks_out(b: &Backend) {
    let n = 96;
    // A ball in one corner of an empty volume: a few bricks of 64 hold it.
    let data: Vec<f32> = (0..n * n * n)
        .map(|i| {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let d = [x, y, z].map(|c| f64::from(c) - 20.0);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            (12.0 - r).clamp(0.0, 1.0) as f32
        })
        .collect();
    let volume = Volume::new([n; 3], [1.0; 3], ScalarData::F32(data)).unwrap();
    let scene = Scene::new(
        Arc::new(volume),
        TransferFunction::ramp(0.2, 1.0, 0.3).unwrap(),
    )
    .with_camera(Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(48, 48);
    let format = TargetFormat::Rgba32Float.into();
    let base = raycast_into(format);
    let one = raycast(&b.ctx, base, &scene, &spec);
    let whole = u64::from(n).pow(3) * VolumeFormat::best(&b.ctx, scene.volume()).bytes();
    let unlimited = raycast(
        &b.ctx,
        RaycastOptions {
            bricking: bricks_of(28),
            ..base
        },
        &scene,
        &spec,
    );
    note!(
        "no budget: {:?} bricks, {} bytes; whole {whole}",
        unlimited.stats.bricks,
        unlimited.stats.gpu_memory_bytes
    );
    let budget = RaycastOptions {
        bricking: Bricking {
            brick_size: Some(28),
            memory_budget: Some(whole / 2),
        },
        ..base
    };
    let mut r = RaycastRenderer::new(&b.ctx, budget).unwrap();
    let frame = r.render(&scene, &spec).unwrap();
    let bricks = frame.stats.bricks.unwrap();
    let m = compare_all(&one.image, &frame.image).unwrap();
    note!(
        "{}: budget {whole} / 2: {bricks} of 64 bricks (28^3 + apron = 32^3) drawn, {} bytes on the GPU against {} with one texture; max diff {:.2e}",
        b.name,
        frame.stats.gpu_memory_bytes,
        one.stats.gpu_memory_bytes,
        m.max_abs_color.max(m.max_abs_alpha)
    );
    assert!(bricks < 64, "empty bricks are left out ({bricks} drawn)");
    assert!(
        frame.stats.gpu_memory_bytes < one.stats.gpu_memory_bytes,
        "fewer bytes than one texture"
    );
    assert!(m.max_abs_color.max(m.max_abs_alpha) <= BRICKED_MAX);
    let tight = RaycastOptions {
        bricking: Bricking {
            brick_size: Some(28),
            memory_budget: Some(whole / 200),
        },
        ..base
    };
    let e = RaycastRenderer::new(&b.ctx, tight)
        .unwrap()
        .render(&scene, &spec)
        .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("gpu-memory-budget") && text.contains("MiB"),
        "{text}"
    );
    // View-aligned slicing holds only the bricks in use (and their neighbours' reach) in its
    // atlas.
    let va_opts = ViewAlignedOptions {
        format,
        bricking: Bricking {
            brick_size: Some(30),
            memory_budget: Some(whole / 2),
        },
        ..ViewAlignedOptions::default()
    };
    let va_one = view_aligned(&b.ctx, view_aligned_into(format), &scene, &spec);
    let va = view_aligned(&b.ctx, va_opts, &scene, &spec);
    let held = va.stats.bricks.unwrap();
    let va_max = max_diff(&va_one.image, &va.image);
    note!(
        "{}: view-aligned: {held} of 64 bricks (30^3 + apron = 32^3) in the atlas, {} bytes on \
         the GPU against {} with one texture; max diff {va_max:.2e}",
        b.name,
        va.stats.gpu_memory_bytes,
        va_one.stats.gpu_memory_bytes
    );
    assert!(held < 64 && va.stats.gpu_memory_bytes < va_one.stats.gpu_memory_bytes);
    assert!(va_max <= BRICKED_MAX);
    // Axis-aligned slicing holds whole stacks: a budget below one stack is refused.
    let e = AxisAlignedRenderer::new(
        &b.ctx,
        AxisAlignedOptions {
            bricking: Bricking {
                memory_budget: Some(whole / 2),
                ..Bricking::default()
            },
            ..Default::default()
        },
    )
    .unwrap()
    .render(&scene, &spec)
    .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("stack needs") && text.contains("budget"),
        "{text}"
    );
}

/// Bricks streamed through a budget that holds three of the eight a frame draws: the frame is
/// drawn in groups (each submitted before the next group's uploads take the room), equals the
/// one-texture image within rounding, keeps the bricks within the budget, and the next frame
/// of the same view finds the bricks it needs first still resident.
fn streaming_through_a_budget_equals_one_texture(b: &Backend) {
    let n = 96;
    let data: Vec<f32> = (0..n * n * n)
        .map(|i| {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            let d = [x, y, z].map(|c| f64::from(c) - 30.0);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            (20.0 - r).clamp(0.0, 1.0) as f32
        })
        .collect();
    let volume = Volume::new([n; 3], [1.0; 3], ScalarData::F32(data)).unwrap();
    let scene = Scene::new(
        Arc::new(volume),
        TransferFunction::ramp(0.2, 1.0, 0.3).unwrap(),
    )
    .with_camera(Camera::orbit(30.0, 20.0))
    .with_light(Some(Light::default()));
    let spec = FrameSpec::new(48, 48);
    let format = TargetFormat::Rgba32Float.into();
    let base = raycast_into(format);
    let one = raycast(&b.ctx, base, &scene, &spec);
    let brick_bytes = 32u64.pow(3) * VolumeFormat::best(&b.ctx, scene.volume()).bytes();
    let budget = 3 * brick_bytes + brick_bytes / 2;
    let mut r = volslice::gpu::Offscreen::<volslice::methods::raycast::Raycaster>::new(
        &b.ctx,
        RaycastOptions {
            bricking: Bricking {
                brick_size: Some(28),
                memory_budget: Some(budget),
            },
            ..base
        },
    )
    .unwrap();
    let first = r.render(&scene, &spec).unwrap();
    let s1 = r.renderer().stream_stats();
    let second = r.render(&scene, &spec).unwrap();
    let s2 = r.renderer().stream_stats();
    let max = max_diff(&one.image, &first.image).max(max_diff(&one.image, &second.image));
    note!(
        "{}: {} bricks through a budget of 3.5 bricks: frame 1 {s1:?}, frame 2 {s2:?}; max {max:.2e}",
        b.name,
        s1.bricks
    );
    assert_eq!(s1.bricks, 8, "the ball spans 2x2x2 bricks");
    assert!(s1.submissions >= 2 && s1.uploads == 8, "{s1:?}");
    // Each group fills the budget, so no brick survives into the next frame's first group:
    // a frame that needs more than the budget uploads every brick, every frame.
    assert_eq!(s2.uploads, 8, "{s2:?}");
    assert!(max <= BRICKED_MAX, "streamed differs by {max:.2e}");
    assert!(
        first.stats.gpu_memory_bytes < one.stats.gpu_memory_bytes,
        "{} bytes streamed against {} for one texture",
        first.stats.gpu_memory_bytes,
        one.stats.gpu_memory_bytes
    );
    // A budget the frame fits: nothing is submitted early, and the next frame uploads nothing.
    let mut fits = volslice::gpu::Offscreen::<volslice::methods::raycast::Raycaster>::new(
        &b.ctx,
        RaycastOptions {
            bricking: Bricking {
                brick_size: Some(28),
                memory_budget: Some(9 * brick_bytes),
            },
            ..base
        },
    )
    .unwrap();
    fits.render(&scene, &spec).unwrap();
    let f1 = fits.renderer().stream_stats();
    fits.render(&scene, &spec).unwrap();
    let f2 = fits.renderer().stream_stats();
    assert_eq!(
        (f1.uploads, f1.submissions, f2.uploads, f2.submissions),
        (8, 0, 0, 0)
    );
    // View-aligned slicing past what its atlas may hold: brick by brick on the plane lattice,
    // streamed the same way. Without early termination its samples, lengths and order are one
    // texture's (rounding apart); with it, the one texture's culling stops pixels within
    // 1 - T of where the bricks' per-sample termination does.
    for (termination, classification, bound) in [
        (None, Classification::PostClassified, BRICKED_MAX),
        (None, Classification::PreIntegrated, BRICKED_MAX),
        (Some(0.999), Classification::PostClassified, 1.001e-3),
    ] {
        let base = ViewAlignedOptions {
            format,
            early_termination: termination.into(),
            classification: classification.into(),
            ..ViewAlignedOptions::default()
        };
        let one = view_aligned(&b.ctx, base, &scene, &spec);
        let mut va =
            volslice::gpu::Offscreen::<volslice::methods::view_aligned::ViewAlignedSlicer>::new(
                &b.ctx,
                ViewAlignedOptions {
                    bricking: Bricking {
                        // Pre-integrated: an apron of 3 (a slab's reach), so cores of 26 for textures of 32.
                        brick_size: Some(if classification.is_preintegrated() {
                            26
                        } else {
                            28
                        }),
                        memory_budget: Some(budget),
                    },
                    ..base
                },
            )
            .unwrap();
        let frame = va.render(&scene, &spec).unwrap();
        let st = va.renderer().stream_stats();
        let max = max_diff(&one.image, &frame.image);
        note!(
            "{}: view-aligned, termination {termination:?}, {classification:?}, brick by brick through 3.5 bricks: {st:?}; max {max:.2e} (bound {bound:.1e})",
            b.name
        );
        // Pre-integrated skipping keeps the bricks a slab reaches from a visible one: more.
        assert!(st.submissions >= 1 && st.bricks >= 8, "{st:?}");
        assert!(max <= bound, "view-aligned streamed differs by {max:.2e}");
    }
    let covered: f64 = one.image.pixels().iter().map(|p| f64::from(p[3])).sum();
    assert!(covered > 10.0, "the view shows the ball");
}

/// The check as it states it: `--brick-size 32` on a phantom (CT, 64^3, so 2 x 2 x 2
/// bricks) against one texture, every method at its defaults, shaded and not, at every view of
/// `cameras`.
fn brick_size_32_equals_one_texture_for_every_method(b: &Backend) {
    let n = 64;
    let format = TargetFormat::Rgba32Float.into();
    let spec = FrameSpec::new(48, 48);
    let bricking = bricks_of(32);
    let mut worst = [0f64; 3];
    let mut kept = Renderers::default();
    let ct = phantom_scene(Phantom::Ct, n, Camera::default());
    for (_, camera) in cameras(ct.volume().bounding_radius()) {
        for light in [None, Some(Light::default())] {
            let scene = ct.clone().with_camera(camera).with_light(light);
            let rc = |bricking| RaycastOptions {
                format,
                bricking,
                ..RaycastOptions::default()
            };
            let va = |bricking| ViewAlignedOptions {
                format,
                bricking,
                ..ViewAlignedOptions::default()
            };
            let aa = |bricking| AxisAlignedOptions {
                format,
                bricking,
                ..AxisAlignedOptions::default()
            };
            let (k, ctx) = (&mut kept, &b.ctx);
            let pairs = [
                (
                    kept_frame(
                        k,
                        ctx,
                        MethodConfig::Raycast(rc(Bricking::default())),
                        &scene,
                        &spec,
                    ),
                    kept_frame(k, ctx, MethodConfig::Raycast(rc(bricking)), &scene, &spec),
                ),
                (
                    kept_frame(
                        k,
                        ctx,
                        MethodConfig::ViewAligned(va(Bricking::default())),
                        &scene,
                        &spec,
                    ),
                    kept_frame(
                        k,
                        ctx,
                        MethodConfig::ViewAligned(va(bricking)),
                        &scene,
                        &spec,
                    ),
                ),
                (
                    kept_frame(
                        k,
                        ctx,
                        MethodConfig::AxisAligned(aa(Bricking::default())),
                        &scene,
                        &spec,
                    ),
                    kept_frame(
                        k,
                        ctx,
                        MethodConfig::AxisAligned(aa(bricking)),
                        &scene,
                        &spec,
                    ),
                ),
            ];
            for (m, (one, bricked)) in pairs.iter().enumerate() {
                assert!(bricked.stats.bricks.is_some(), "method {m} bricked");
                worst[m] = worst[m].max(max_diff(&one.image, &bricked.image));
            }
        }
    }
    note!(
        "{}: --brick-size 32 on CT 64^3, six views, shaded and not: ray caster {:.2e}, view-aligned {:.2e}, axis-aligned {:.2e} (bound {BRICKED_MAX:.0e})",
        b.name, worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&w| w <= BRICKED_MAX), "{worst:?}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(layout_covers_every_voxel_once),
        cpu!(plan_bricks_only_where_needed),
        cpu!(plan_draws_a_part_as_one_brick),
        cpu!(visibility_order_is_front_to_back_for_every_ray),
        cpu!(encoded_box_clamps_to_the_edge),
        gpu!(bricked_raycast_equals_one_texture),
        gpu!(bricked_view_aligned_equals_one_texture),
        gpu!(split_stacks_equal_one_array),
        gpu!(volume_past_the_3d_limit_renders),
        gpu!(memory_budget_leaves_empty_bricks_out),
        gpu!(streaming_through_a_budget_equals_one_texture),
        gpu!(brick_size_32_equals_one_texture_for_every_method),
    ]
}
