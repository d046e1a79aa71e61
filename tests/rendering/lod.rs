//! Level of detail for multiscale stores (`io::lod`): the level chosen for a view, the budget,
//! the window of it a view reads drawing what the whole level draws, and the error a coarser
//! level costs, measured against level 0.

use crate::common::fixtures::default_gpu_methods;
use crate::common::harness::{cpu, gpu, note, Backend, Test};

use std::sync::Arc;

use volslice::io::lod::{
    plan_levels, plan_view, read_ome_zarr_for_view, read_ome_zarr_levels_for_view, LevelOfDetail,
    MixLevels, PartOptions,
};
use volslice::io::{read_ome_zarr, write_ome_zarr, ZarrSelection, ZarrWriteOptions};
use volslice::measure::metrics::compare_all;
use volslice::methods::levels::{part_apron, part_options, LevelsRenderer};
use volslice::methods::AllOptions;
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Projection, Renderer, Scene};

/// The views a window is checked at: zoomed in under parallel projection, close perspective
/// from outside, and perspective from inside the volume (radius of the 64^3 phantom: 55.4).
fn zoomed_views() -> Vec<(&'static str, Camera)> {
    // Head-on: an oblique parallel view's window spans the box (a slanted prism's bounds).
    let mut ortho = Camera::orbit(0.0, 0.0);
    ortho.projection = Projection::Orthographic { height: Some(24.0) };
    vec![
        ("ortho zoomed 0,0", ortho),
        (
            "persp close 0,0",
            Camera::orbit(0.0, 0.0)
                .with_perspective(30.0)
                .with_distance(45.0),
        ),
        (
            "persp inside",
            Camera::orbit(20.0, 10.0)
                .with_perspective(70.0)
                .with_distance(15.0),
        ),
    ]
}

fn budget(bytes: u64) -> LevelOfDetail {
    LevelOfDetail {
        max_voxel_px: 1.0,
        cpu_budget: bytes,
        view_window: true,
    }
}

/// The level follows the voxel's size on screen, the budget makes it coarser (and says so),
/// no level within the budget is refused with what each needs, and a bad request is refused
/// by name.
fn lod_plan_follows_the_pixel_and_the_budget() {
    let levels = [[256, 256, 256], [128, 128, 128], [64, 64, 64], [32, 32, 32]];
    let radius = 0.5 * (3.0f64).sqrt() * 256.0;
    let fit = Camera::orbit(0.0, 0.0).frame(radius, 128, 128).unwrap();
    // A pixel spans 2 * 221.7 / 128 = 3.46 voxels of level 0: level 1's voxel 0.58 px.
    let plan = plan_view(&levels, [1.0; 3], 2, &fit, None, budget(1 << 30)).unwrap();
    assert_eq!(plan.level, 1, "{}", plan.describe());
    assert!(
        (plan.voxel_px - 2.0 / 3.464).abs() < 1e-3,
        "{}",
        plan.voxel_px
    );
    assert_eq!(plan.window, volslice::VoxelBox::whole([128; 3]));
    let coarse = LevelOfDetail {
        max_voxel_px: 2.0,
        ..budget(1 << 30)
    };
    assert_eq!(
        plan_view(&levels, [1.0; 3], 2, &fit, None, coarse)
            .unwrap()
            .level,
        2
    );
    let finest = LevelOfDetail {
        max_voxel_px: 0.0,
        ..budget(1 << 30)
    };
    assert_eq!(
        plan_view(&levels, [1.0; 3], 2, &fit, None, finest)
            .unwrap()
            .level,
        0
    );
    // Level 1 holds 4 MiB of u16: a 1 MiB budget takes level 2 (0.5 MiB) and says why.
    let tight = plan_view(&levels, [1.0; 3], 2, &fit, None, budget(1 << 20)).unwrap();
    assert_eq!(tight.level, 2);
    assert_eq!(tight.over_budget, Some((1, 4 << 20)));
    assert!(tight.describe().contains("over the CPU memory budget"));
    let e = plan_view(&levels, [1.0; 3], 2, &fit, None, budget(1 << 10)).unwrap_err();
    assert!(e.to_string().contains("level 3: 0.1 MiB"), "{e}");
    for bad in [f64::NAN, -1.0, f64::INFINITY] {
        let lod = LevelOfDetail {
            max_voxel_px: bad,
            ..budget(1 << 30)
        };
        let e = plan_view(&levels, [1.0; 3], 2, &fit, None, lod).unwrap_err();
        assert!(e.to_string().contains("lod-error"), "{e}");
    }
    let crop = volslice::VoxelBox {
        lo: [0; 3],
        hi: [300, 10, 10],
    };
    assert!(plan_view(&levels, [1.0; 3], 2, &fit, Some(crop), budget(1 << 30)).is_err());
    // Zoomed in 8x: level 0's voxel 2.3 px, so level 0, and only the view's window of it.
    let mut zoom = Camera::orbit(0.0, 0.0);
    zoom.projection = Projection::Orthographic {
        height: Some(2.0 * radius / 8.0),
    };
    let frame = zoom.frame(radius, 128, 128).unwrap();
    let plan = plan_view(&levels, [1.0; 3], 2, &frame, None, budget(1 << 30)).unwrap();
    assert_eq!(plan.level, 0);
    let w = plan.window;
    // The view is 55.4 voxels square about the centre; the window adds an apron of 2 and
    // spans z (the view looks down it).
    assert!(
        w.lo[0] >= 96 && w.hi[0] <= 160 && w.lo[1] >= 96 && w.hi[1] <= 160,
        "{w}"
    );
    assert_eq!((w.lo[2], w.hi[2]), (0, 256));
    // A budget below that window takes level 1's (4x fewer voxels), not the whole level.
    let small = plan_view(&levels, [1.0; 3], 2, &frame, None, budget(plan.bytes - 1)).unwrap();
    assert_eq!(small.level, 1);
    // Out of view: one voxel of the coarsest level.
    let mut away = Camera::orbit(0.0, 0.0);
    away.target = glam::DVec3::new(1e4, 0.0, 0.0);
    let frame = away.frame(radius, 128, 128).unwrap();
    let plan = plan_view(&levels, [1.0; 3], 2, &frame, None, budget(1 << 30)).unwrap();
    assert_eq!((plan.level, plan.window.voxel_count()), (3, 1));
}

/// The CT phantom at 64^3 written as a 3-level store (16^3 chunks) in a temporary folder.
fn ct_store() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ct.ome.zarr");
    let v = Phantom::Ct.volume(64).unwrap();
    let options = ZarrWriteOptions {
        chunk: 16,
        max_levels: 3,
    };
    write_ome_zarr(&v, &path, options).unwrap();
    (dir, path)
}

/// The store at `path` read for a 48x48 view through `camera` at `max_voxel_px`, as a scene
/// of `tf` seen from it, with what was read.
fn read_scene(
    path: &std::path::Path,
    camera: Camera,
    max_voxel_px: f64,
    tf: &volslice::TransferFunction,
) -> (Scene, volslice::io::lod::ViewPlan) {
    let lod = LevelOfDetail {
        max_voxel_px,
        ..budget(1 << 30)
    };
    let read = read_ome_zarr_for_view(path, ZarrSelection::default(), &camera, (48, 48), None, lod)
        .unwrap();
    let scene = read.plan.scene(read.volume, tf.clone()).unwrap();
    (scene.with_camera(camera), read.plan)
}

/// A window read for a view draws, on every GPU method at its defaults, what the whole level
/// draws: zoomed views read a fraction of the level, and the images agree to `WINDOW_MAX`
/// (the largest channel difference) for the ray caster and view-aligned slicing, and to
/// `AXIS_WINDOW_MAX` for axis-aligned slicing.
fn lod_window_draws_what_the_whole_level_draws(b: &Backend) {
    let (_dir, path) = ct_store();
    let tf = Phantom::Ct.transfer_function();
    let whole = read_ome_zarr(&path, ZarrSelection::default()).unwrap();
    let spec = FrameSpec::new(48, 48);
    let mut methods = default_gpu_methods(&b.ctx);
    let mut failures = Vec::new();
    for (view, camera) in zoomed_views() {
        let (windowed, plan) = read_scene(&path, camera, 0.0, &tf);
        let fraction = plan.window.voxel_count() as f64 / 64f64.powi(3);
        let tf_u = match tf.opacity_unit_distance() {
            Some(_) => tf.clone(),
            None => tf
                .clone()
                .with_opacity_unit_distance(Some(whole.min_spacing()))
                .unwrap(),
        };
        let full = Scene::new(whole.clone(), tf_u).with_camera(camera);
        assert!(windowed.crop().is_some(), "{view}: the whole level read");
        for (name, r) in methods.iter_mut() {
            let a = r.render(&full, &spec).unwrap().image;
            let w = r.render(&windowed, &spec).unwrap().image;
            let m = compare_all(&a, &w).unwrap();
            let d = m.max_abs_color.max(m.max_abs_alpha);
            note!(
                "{view} {name}: window {} ({:.0}% of the level), max diff {d:.2e}, psnr {:.1} dB",
                plan.window,
                100.0 * fraction,
                m.psnr_rgba()
            );
            let holds = match *name {
                "axis" => d <= AXIS_WINDOW_MAX,
                _ => d <= WINDOW_MAX,
            };
            if !holds {
                failures.push(format!("{view} {name}: {d:.2e}, {:.1} dB", m.psnr_rgba()));
            }
        }
        assert!(
            fraction < 0.75,
            "{view}: the window holds {fraction:.2} of the level"
        );
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// The ray caster's and view-aligned slicing's bound: the same samples, differently
/// rounded (f32 positions relative to another box centre). Measured on lavapipe and llvmpipe:
/// at most 7.8e-6 at these views.
const WINDOW_MAX: f64 = 5e-5;

/// Axis-aligned slicing's bound: its slices start at the faces of the box the image is of
/// (`Scene::slicing_box`), so a window draws the whole level's slices, but their positions
/// and segments are computed relative to the window's centre in f32, and the slices near a
/// window face the whole level would draw past it are dropped. Measured: 9.1e-5 at the
/// inside view (whose window ends at z = 49 of 64; 3.1e-2 before the cut started at the
/// image's box), 1.6e-6 where the window spans the slicing axis.
const AXIS_WINDOW_MAX: f64 = 2e-4;

/// A coarser level, where its voxel spans at most a pixel, against level 0: the error LOD
/// costs, measured (PSNR of premultiplied RGBA) and held to `LOD_MIN_PSNR`, and the same
/// opacity: the transfer function's opacities stay defined for level 0's voxels.
fn lod_level_error_against_level_zero(b: &Backend) {
    let (_dir, path) = ct_store();
    let tf = Phantom::Ct.transfer_function();
    let spec = FrameSpec::new(48, 48);
    let mut methods = default_gpu_methods(&b.ctx);
    let camera = Camera::orbit(30.0, 20.0);
    let scene_at = |max_voxel_px: f64| {
        let (scene, plan) = read_scene(&path, camera, max_voxel_px, &tf);
        (scene, plan.level)
    };
    let (full, l0) = scene_at(0.0);
    let (coarse, l1) = scene_at(1.0);
    assert_eq!((l0, l1), (0, 1), "a 48 px view of 64 voxels takes level 1");
    let mut failures = Vec::new();
    for (name, r) in methods.iter_mut() {
        let a = r.render(&full, &spec).unwrap().image;
        let c = r.render(&coarse, &spec).unwrap().image;
        let m = compare_all(&a, &c).unwrap();
        let mean_alpha = |i: &volslice::Image| {
            i.pixels().iter().map(|p| f64::from(p[3])).sum::<f64>() / i.pixels().len() as f64
        };
        let (fa, ca) = (mean_alpha(&a), mean_alpha(&c));
        note!(
            "{name}: level 1 against level 0: psnr {:.1} dB, rmse rgb {:.2e}, mean alpha {fa:.4} vs {ca:.4}",
            m.psnr_rgba(),
            m.rmse_color
        );
        if m.psnr_rgba() < LOD_MIN_PSNR || (fa - ca).abs() > 0.05 * fa {
            failures.push(format!(
                "{name}: {:.1} dB, alpha {fa:.4} vs {ca:.4}",
                m.psnr_rgba()
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// See [`lod_level_error_against_level_zero`].
const LOD_MIN_PSNR: f64 = 25.0;

/// Under perspective, parts of the view take their own levels: the near part level 0, parts
/// farther away coarser ones, fewer bytes than one level for all, the parts on their levels'
/// bricks and disjoint; parallel projection and `--lod-error 0` take one level.
fn lod_levels_plan_mixes_levels_by_depth() {
    let levels = [[256, 256, 256], [128, 128, 128], [64, 64, 64], [32, 32, 32]];
    let radius = 0.5 * (3.0f64).sqrt() * 256.0;
    let apron = |_: [f64; 3]| [3u32; 3];
    let mixed = PartOptions {
        mix: MixLevels::Always,
        brick: None,
        apron: &apron,
    };
    // 60 degrees at 128 px: a pixel spans 0.0090 x depth, so level 1's voxel (2) spans at
    // most 1 px from depth 222 on: the near face (depth 72) needs level 0 (1.54 px there),
    // the far quarter of the box (from depth 264) takes level 1.
    let camera = Camera::orbit(0.0, 0.0)
        .with_perspective(60.0)
        .with_distance(200.0);
    let frame = camera.frame(radius, 128, 128).unwrap();
    let plan = plan_levels(&levels, [1.0; 3], 2, &frame, budget(1 << 30), &mixed)
        .unwrap()
        .expect("a view with depth mixes levels");
    note!("{}", plan.describe());
    assert_eq!(plan.single.level, 0);
    assert_eq!(plan.parts[0].level, 0, "the nearest part is the finest");
    assert!(plan.parts.iter().any(|p| p.level > 0));
    assert!(
        plan.bytes < plan.single.bytes,
        "{} bytes in parts, {} for level 0 alone",
        plan.bytes,
        plan.single.bytes
    );
    let in_level0 = |p: &volslice::io::lod::LevelPart| {
        let f = 1u32 << p.level;
        volslice::VoxelBox {
            lo: p.part.lo.map(|v| v * f),
            hi: p.part.hi.map(|v| v * f),
        }
    };
    for (i, p) in plan.parts.iter().enumerate() {
        for a in 0..3 {
            assert_eq!(p.part.lo[a] % plan.brick, 0, "{:?}", p.part);
            assert!(p.part.hi[a] % plan.brick == 0 || p.part.hi[a] == p.dims[a]);
        }
        assert!(p.window.contains_box(&p.part));
        // Level 0 spans 1.54 px at the nearest point: no level is fine enough there.
        assert!(
            p.voxel_px <= 1.0 + 1e-9 || p.level == 0,
            "part {i}: {} px",
            p.voxel_px
        );
        for q in &plan.parts[i + 1..] {
            let (a, b) = (in_level0(p), in_level0(q));
            let overlap = (0..3).all(|x| a.lo[x] < b.hi[x] && b.lo[x] < a.hi[x]);
            assert!(!overlap, "{a} and {b} overlap");
        }
    }
    // Parallel projection: every voxel the same on screen, one level.
    let ortho = Camera::orbit(0.0, 0.0).frame(radius, 128, 128).unwrap();
    assert!(
        plan_levels(&levels, [1.0; 3], 2, &ortho, budget(1 << 30), &mixed)
            .unwrap()
            .is_none()
    );
    let finest = LevelOfDetail {
        max_voxel_px: 0.0,
        ..budget(1 << 30)
    };
    assert!(plan_levels(&levels, [1.0; 3], 2, &frame, finest, &mixed)
        .unwrap()
        .is_none());
    let zero = PartOptions {
        brick: Some(0),
        ..mixed
    };
    let e = plan_levels(&levels, [1.0; 3], 2, &frame, budget(1 << 30), &zero).unwrap_err();
    assert!(e.to_string().contains("brick-size"), "{e}");
    // `auto`: one level where it fits the budget at the detail the view needs; parts where
    // it does not, keeping that detail near the eye (one level would take level 1).
    let auto = PartOptions {
        mix: MixLevels::Auto,
        ..mixed
    };
    let ample = plan_levels(&levels, [1.0; 3], 2, &frame, budget(1 << 30), &auto).unwrap();
    assert!(ample.is_none());
    let tight = budget(plan.bytes);
    let plan = plan_levels(&levels, [1.0; 3], 2, &frame, tight, &auto)
        .unwrap()
        .expect("over the budget at level 0: parts");
    assert_eq!((plan.single.level, plan.parts[0].level), (1, 0));
    assert!(plan.bytes <= tight.cpu_budget);
}

/// The CT phantom at 128^3 as a 3-level store (levels 128, 64, 32; 32^3 chunks).
fn ct_store_128() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ct128.ome.zarr");
    let v = Phantom::Ct.volume(128).unwrap();
    let options = ZarrWriteOptions {
        chunk: 32,
        max_levels: 3,
    };
    write_ome_zarr(&v, &path, options).unwrap();
    (dir, path)
}

/// A frame of parts from several levels, on every GPU method at its defaults: drawn with
/// every part from level 0 it is the one-level frame of level 0 (to `PARTS_MAX`: the parts
/// sample the one lattice and compose by "over"; what differs is rounding, and early ray
/// termination, which a part applies to its own opacity: measured 9.8e-5 on both backends);
/// drawn from the levels the view takes, it holds fewer bytes than one level for the view and
/// its error against level 0 is held to `LOD_MIN_PSNR`, as a coarser level's is.
fn lod_levels_draw_what_one_level_draws(b: &Backend) {
    let (_dir, path) = ct_store_128();
    let tf = Phantom::Ct.transfer_function();
    let whole = Arc::new(read_ome_zarr(&path, ZarrSelection::default()).unwrap());
    let spec = FrameSpec::new(64, 64);
    // Radius 110.9: depths 40 to 260, level 0 to 2 at 64 px and 60 degrees.
    let camera = Camera::orbit(30.0, 20.0)
        .with_perspective(60.0)
        .with_distance(150.0);
    let read = read_ome_zarr_levels_for_view(
        &path,
        ZarrSelection::default(),
        &camera,
        (64, 64),
        budget(1 << 30),
        &PartOptions {
            mix: MixLevels::Always,
            brick: None,
            apron: &|s| part_apron(None, s),
        },
    )
    .unwrap()
    .expect("the view mixes levels");
    let plan = &read.plan;
    note!("{}", plan.describe());
    assert!(plan.bytes < plan.single.bytes);
    let unit_tf = read.scene(&tf).unwrap().transfer_function().clone();
    let full = Scene::new(whole.clone(), unit_tf).with_camera(camera);
    let mixed = read.parts();
    let level0: Vec<_> = plan
        .parts
        .iter()
        .map(|p| {
            let f = 1u32 << p.level;
            let part = volslice::VoxelBox {
                lo: p.part.lo.map(|v| v * f),
                hi: p.part.hi.map(|v| v * f),
            };
            (whole.clone(), part)
        })
        .collect();
    let options = part_options(AllOptions::default(), plan.brick).unwrap();
    let mut failures = Vec::new();
    for m in [Method::Raycast, Method::AxisAligned, Method::ViewAligned] {
        let name = m.name();
        let mut plain = MethodConfig::default_for(m).renderer(Some(&b.ctx)).unwrap();
        let one = plain.render(&full, &spec).unwrap().image;
        let inner = || options.config(m).renderer(Some(&b.ctx)).unwrap();
        let mut parts0 = LevelsRenderer::new(inner(), level0.clone()).unwrap();
        let p0 = parts0.render(&full, &spec).unwrap().image;
        let mut levels = LevelsRenderer::new(inner(), mixed.clone()).unwrap();
        let lv = levels.render(&full, &spec).unwrap().image;
        let d0 = compare_all(&one, &p0).unwrap();
        let dl = compare_all(&one, &lv).unwrap();
        let max0 = d0.max_abs_color.max(d0.max_abs_alpha);
        note!(
            "{name}: {} parts of level 0 vs one texture: max {max0:.2e}, psnr {:.1} dB; of their \
             levels vs level 0: psnr {:.1} dB",
            plan.parts.len(),
            d0.psnr_rgba(),
            dl.psnr_rgba()
        );
        if max0 > PARTS_MAX || dl.psnr_rgba() < LOD_MIN_PSNR {
            failures.push(format!(
                "{name}: max {max0:.2e}, levels {:.1} dB",
                dl.psnr_rgba()
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// See [`lod_levels_draw_what_one_level_draws`].
const PARTS_MAX: f64 = 5e-4;

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(lod_plan_follows_the_pixel_and_the_budget),
        gpu!(lod_window_draws_what_the_whole_level_draws),
        gpu!(lod_level_error_against_level_zero),
        cpu!(lod_levels_plan_mixes_levels_by_depth),
        gpu!(lod_levels_draw_what_one_level_draws),
    ]
}
