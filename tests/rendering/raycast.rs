//! The GPU ray caster against the f64 CPU reference, and its optimisations against itself.

use crate::common::fixtures::{accurate_raycast, cameras, data_path, ANISO_VOX};
use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::{comparison_format, tolerance, Bound, Metric};
use crate::common::Renderers;

use std::sync::Arc;

use volslice::gpu::GpuRenderer;
use volslice::gpu::{GpuContext, TargetFormat, VolumeFormat};
use volslice::methods::raycast::{
    skip_distances, BrickGrid, RaycastOptions, RaycastRenderer, MAX_SKIP_DISTANCE,
};
use volslice::methods::reference::ReferenceRenderer;
use volslice::scene::phantom::Phantom;
use volslice::{
    Camera, ControlPoint, Error, FrameSpec, Image, Light, Method, Renderer, Scene,
    TransferFunction, Volume,
};

/// Largest absolute difference over all channels (a NaN counts as infinite), and the pixel
/// where it is.
fn max_diff(a: &Image, b: &Image) -> (f32, usize) {
    let d = crate::common::diff(a, b);
    (d.max as f32, d.at)
}

/// The most accurate options each backend has for comparisons with the f64 reference
/// ([`accurate_raycast`]), and the tolerance that goes with them.
fn accurate(ctx: &GpuContext) -> (RaycastOptions, Bound) {
    let o = accurate_raycast(ctx);
    let format = o.format.resolve(ctx);
    (
        o,
        tolerance(Method::Raycast, format, Metric::AgainstReference),
    )
}

fn raycaster(ctx: &GpuContext, options: RaycastOptions) -> RaycastRenderer {
    RaycastRenderer::new(ctx, options).unwrap()
}

/// Renders `scene` with the reference and on `backend`, and checks the error. The ray caster
/// is the one kept in `kept` (the trials keep it across their scenes: its first frame
/// compiles its pipelines, most of a second on the CPU drivers).
fn check_against_reference(
    backend: &Backend,
    kept: &mut Renderers,
    label: &str,
    scene: &Scene,
    spec: &FrameSpec,
) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let reference = ReferenceRenderer::new().render(scene, spec).unwrap().image;
    let (options, tol) = accurate(ctx);
    let format = options.format;
    let rc = kept.get(options, || Box::new(raycaster(ctx, options)));
    let got = rc.render(scene, spec).unwrap().image;
    let (err, at) = max_diff(&got, &reference);
    note!(
        "{name} {}: {label}: max |gpu - reference| = {err:.2e} at pixel {at} (tolerance {:.0e})",
        format.name(),
        tol.max
    );
    tol.check(
        format!(
            "{name} {label}, at pixel {at}: gpu {:?} vs reference {:?}",
            got.pixels()[at],
            reference.pixels()[at]
        ),
        f64::from(err),
    );
}

fn matches_reference_on_phantoms(backend: &Backend) {
    let n = 32;
    let mut kept = Renderers::default();
    for p in Phantom::ALL {
        let volume = Arc::new(p.volume(n).unwrap());
        let radius = volume.bounding_radius();
        let tf = p.transfer_function();
        for (label, cam) in cameras(radius) {
            let scene = Scene::new(volume.clone(), tf.clone()).with_camera(cam);
            // A quarter voxel; 40 x 30 so that aspect and row padding are exercised.
            let spec = FrameSpec::new(40, 30).with_sample_distance(0.25);
            let label = format!("{p} {label}");
            check_against_reference(backend, &mut kept, &label, &scene, &spec);
        }
    }
}

fn matches_reference_with_shading(backend: &Backend) {
    // u8 phantoms: on GL the R16Float volume then holds values within 2^-12 of the data's,
    // so gradients are not dominated by half-float noise where the field is flat (the f32
    // sphere's core measured 1e-2 on GL: shading amplifies noise in near-zero gradients).
    let n = 32;
    let mut kept = Renderers::default();
    for p in [Phantom::Sphere, Phantom::MarschnerLobb, Phantom::Ct] {
        let volume = Arc::new(p.volume_u8(n).unwrap());
        let radius = volume.bounding_radius();
        let tf = p.transfer_function_u8(n).unwrap();
        for (label, cam) in cameras(radius).into_iter().skip(1).step_by(2) {
            let scene = Scene::new(volume.clone(), tf.clone())
                .with_camera(cam)
                .with_light(Some(Light::default()));
            let spec = FrameSpec::new(32, 32).with_sample_distance(0.25);
            let label = format!("{p} shaded {label}");
            check_against_reference(backend, &mut kept, &label, &scene, &spec);
        }
    }
}

fn matches_reference_on_real_data(backend: &Backend) {
    let path = data_path(ANISO_VOX);
    // 58 x 58 x 24 voxels of 4 x 4 x 5 mm: small enough as it is, and anisotropic.
    let volume = Arc::new(volslice::io::read_volume(&path).unwrap());
    let (lo, hi) = volume.value_range();
    let tf = TransferFunction::ramp(lo + 0.15 * (hi - lo), hi, 0.3).unwrap();
    let radius = volume.bounding_radius();
    let h = 0.25 * volume.min_spacing();
    let mut kept = Renderers::default();
    for (label, cam) in cameras(radius) {
        for light in [None, Some(Light::default())] {
            let scene = Scene::new(volume.clone(), tf.clone())
                .with_camera(cam)
                .with_light(light);
            let spec = FrameSpec::new(36, 36).with_sample_distance(h);
            let label = format!("aniso_vox {label} shaded={}", light.is_some());
            check_against_reference(backend, &mut kept, &label, &scene, &spec);
        }
    }
}

/// The target each backend renders exactly-comparable images into, and the rounding of one
/// channel in it (for bounds that compare two images rendered separately).
fn exact_format(ctx: &GpuContext) -> (TargetFormat, f32) {
    let format = comparison_format(ctx);
    let rounding = tolerance(Method::Raycast, format, Metric::Rounding);
    (format, rounding.max as f32)
}

fn options(format: TargetFormat, skipping: bool, termination: Option<f32>) -> RaycastOptions {
    RaycastOptions {
        early_termination: termination.into(),
        empty_space_skipping: skipping,
        ..RaycastOptions::reference(format)
    }
}

/// A label map: label 0 everywhere but two boxes of labels 1 and 3, under a transfer function
/// that rises right above label 0 (0 transparent, 1 already visible), as label maps and many
/// MRI transfer functions do.
fn label_scene() -> Scene {
    let n = 24usize;
    let mut data = vec![0u8; n * n * n];
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let label = if (3..8).contains(&x) && (4..9).contains(&y) && (5..10).contains(&z) {
                    1
                } else if (15..20).contains(&x) && (14..21).contains(&y) && (13..17).contains(&z) {
                    3
                } else {
                    0
                };
                data[(z * n + y) * n + x] = label;
            }
        }
    }
    let volume = Volume::new(
        [n as u32; 3],
        [1.0, 1.0, 1.5],
        volslice::ScalarData::U8(data),
    )
    .unwrap();
    let point = |value, color, opacity| ControlPoint {
        value,
        color,
        opacity,
    };
    let tf = TransferFunction::new(
        vec![
            point(0.0, [0.0; 3], 0.0),
            point(1.0, [0.9, 0.3, 0.2], 0.4),
            point(3.0, [0.2, 0.5, 0.9], 0.8),
        ],
        None,
    )
    .unwrap();
    Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 20.0))
}

/// Bricks whose voxels and apron are all label 0 sample exactly 0, which the table maps to its
/// first entry alone: transparent, so skipped, although the function is visible one label up.
fn all_zero_bricks_are_empty_under_a_function_rising_at_the_minimum() {
    let scene = label_scene();
    let volume = scene.volume();
    let grid = BrickGrid::new(volume, VolumeFormat::R32Float, 4).unwrap();
    let occ = grid.occupancy(scene.transfer_function(), volume.value_range());
    let [bx, by, bz] = grid.dims();
    let mut expected_empty = 0;
    for k in 0..bz {
        for j in 0..by {
            for i in 0..bx {
                let (mn, mx) = grid.range(i, j, k);
                let idx = (i + bx * (j + by * k)) as usize;
                if mx == 0.0 {
                    expected_empty += 1;
                    assert_eq!(
                        occ[idx], 0,
                        "all-zero brick ({i}, {j}, {k}) counted as occupied"
                    );
                }
                if mn > 0.0 || mx > 0.0 {
                    assert_eq!(
                        occ[idx], 1,
                        "brick ({i}, {j}, {k}) holds labels, range {mn}..{mx}"
                    );
                }
            }
        }
    }
    let empty = occ.iter().filter(|&&o| o == 0).count();
    note!("{empty} of {} bricks empty", occ.len());
    assert!(
        expected_empty > occ.len() / 2,
        "{expected_empty} of {}",
        occ.len()
    );
    assert_eq!(empty, expected_empty);
}

/// On that label map, skipping the empty bricks leaves the image as the full march makes it.
fn empty_space_skipping_is_exact_on_a_label_map(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, _) = exact_format(ctx);
    let scene = label_scene();
    let spec = FrameSpec::new(32, 24).with_sample_distance(0.5);
    let off = options(format, false, None);
    let on = RaycastOptions {
        empty_space_skipping: true,
        brick_size: 4,
        ..off
    };
    let a = raycaster(ctx, off).render(&scene, &spec).unwrap().image;
    let b = raycaster(ctx, on).render(&scene, &spec).unwrap().image;
    let (d, at) = max_diff(&a, &b);
    assert!(a.pixels().iter().any(|p| p[3] > 0.1), "{name}: empty image");
    assert!(d <= 1e-6, "{name}: {d} at {at}");
}

/// Skipping on against off at three brick sizes, on three phantoms, at every view of
/// `cameras`, shaded at every other view and jittered at every third (so that each of the four
/// combinations of shading and jitter occurs). The renderers are kept per options across the
/// phantoms and views (a renderer's first frame compiles its pipelines, most of a second on the
/// CPU drivers; its later frames take milliseconds), and the full march is rendered once per
/// view for the three brick sizes it is compared with.
fn empty_space_skipping_leaves_the_image_unchanged(backend: &Backend) {
    let test = "empty_space_skipping_leaves_the_image_unchanged";
    let n = 32;
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, _) = exact_format(ctx);
    let mut kept = Renderers::default();
    let bricks = [4, 5, 8];
    for p in [Phantom::Sphere, Phantom::MarschnerLobb, Phantom::Ct] {
        let volume = Arc::new(p.volume(n).unwrap());
        let radius = volume.bounding_radius();
        let mut most_empty = 0;
        let mut occupancy = Vec::new();
        for brick in bricks {
            let grid = BrickGrid::new(&volume, VolumeFormat::R16Float, brick).unwrap();
            let occ = grid.occupancy(&p.transfer_function(), volume.value_range());
            let empty = occ.iter().filter(|&&o| o == 0).count();
            most_empty = most_empty.max(empty);
            occupancy.push((empty, occ.len()));
        }
        // One transfer function (its clones share a version): a kept renderer keeps what it
        // derived from it.
        let tf = p.transfer_function();
        for (i, (label, cam)) in cameras(radius).into_iter().enumerate() {
            let light = (i % 2 == 1).then(Light::default);
            let jitter = i % 3 == 2;
            let scene = Scene::new(volume.clone(), tf.clone())
                .with_camera(cam)
                .with_light(light);
            let spec = FrameSpec::new(32, 24).with_sample_distance(0.4);
            let mut off = options(format, false, None);
            off.jitter = jitter;
            let a = kept
                .get(off, || Box::new(raycaster(ctx, off)))
                .render(&scene, &spec)
                .unwrap()
                .image;
            for (brick, (empty, total)) in bricks.into_iter().zip(&occupancy) {
                let on = RaycastOptions {
                    empty_space_skipping: true,
                    brick_size: brick,
                    ..off
                };
                let b = kept
                    .get(on, || Box::new(raycaster(ctx, on)))
                    .render(&scene, &spec)
                    .unwrap()
                    .image;
                let (d, at) = max_diff(&a, &b);
                note!(
                    "{test}: {name}: {p} brick {brick} ({empty}/{total} empty) {label} shaded={} jitter={jitter}: max diff {d:.1e}",
                    light.is_some()
                );
                // The samples taken are bit for bit those of the full march and the
                // skipped ones add exactly zero: measured 0 everywhere.
                assert!(d <= 1e-6, "{name} {p} {label}: {d} at {at}");
            }
        }
        // Not vacuous: every phantom has transparent bricks at some brick size.
        assert!(most_empty > 0, "{p}: no empty brick");
    }
}

/// The skip distances against brute force: for every brick, the smallest Chebyshev distance
/// to an occupied brick (capped), on random grids of several shapes and densities, a grid
/// without occupied bricks, one with all occupied, and one long enough to hit the cap.
fn skip_distances_match_brute_force() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rand = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let brute = |occ: &[u8], dims: [u32; 3]| -> Vec<u8> {
        let [nx, ny, nz] = dims.map(|d| d as i64);
        let occupied: Vec<[i64; 3]> = (0..nz)
            .flat_map(|z| (0..ny).flat_map(move |y| (0..nx).map(move |x| [x, y, z])))
            .filter(|&[x, y, z]| occ[(x + nx * (y + ny * z)) as usize] != 0)
            .collect();
        (0..nz)
            .flat_map(|z| (0..ny).flat_map(move |y| (0..nx).map(move |x| [x, y, z])))
            .map(|p| {
                let d = occupied
                    .iter()
                    .map(|q| (0..3).map(|a| (p[a] - q[a]).abs()).max().unwrap())
                    .min()
                    .unwrap_or(i64::MAX);
                d.min(i64::from(MAX_SKIP_DISTANCE)) as u8
            })
            .collect()
    };
    let mut cases: Vec<([u32; 3], Vec<u8>)> = Vec::new();
    for dims in [[1, 1, 1], [7, 1, 1], [5, 9, 3], [13, 11, 6], [32, 30, 12]] {
        let count = (dims[0] * dims[1] * dims[2]) as usize;
        for density in [0.0, 0.01, 0.05, 0.3, 1.0] {
            let occ = (0..count).map(|_| u8::from(rand() < density)).collect();
            cases.push((dims, occ));
        }
    }
    let mut long = vec![0u8; 300 * 2];
    long[0] = 1;
    cases.push(([300, 2, 1], long));
    let mut largest = 0;
    for (dims, occ) in &cases {
        let got = skip_distances(occ, *dims);
        let want = brute(occ, *dims);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g, w, "{dims:?}: brick {i}");
        }
        largest = largest.max(*got.iter().max().unwrap());
    }
    assert_eq!(largest, MAX_SKIP_DISTANCE, "the cap was never reached");
}

/// What the shader relies on, on the label-map phantom: a brick of skip distance `d` has only
/// transparent bricks (by `occupancy`) within Chebyshev distance `d - 1`, and the leaps are
/// longer than one brick on average (measured: 3.2 bricks at brick 4, 1.7 at brick 8, whose
/// grid is only 16 x 15 x 6 bricks here).
fn label_map_skip_distances_clear_only_transparent_bricks() {
    let p = Phantom::LabelMap;
    let volume = p.volume(128).unwrap();
    let range = volume.value_range();
    for brick in [4, 8] {
        let grid = BrickGrid::new(&volume, VolumeFormat::R8Unorm, brick).unwrap();
        let tf = p.transfer_function();
        let occ = grid.occupancy(&tf, range);
        let dist = grid.skip_distances(&tf, range);
        let [bx, by, bz] = grid.dims().map(|d| d as i64);
        let at = |x: i64, y: i64, z: i64| (x + bx * (y + by * z)) as usize;
        let mut total = 0u64;
        for z in 0..bz {
            for y in 0..by {
                for x in 0..bx {
                    let d = i64::from(dist[at(x, y, z)]);
                    assert_eq!(d == 0, occ[at(x, y, z)] != 0, "brick ({x}, {y}, {z})");
                    total += d as u64;
                    if d == 0 {
                        continue;
                    }
                    let r = d - 1;
                    for zz in (z - r).max(0)..=(z + r).min(bz - 1) {
                        for yy in (y - r).max(0)..=(y + r).min(by - 1) {
                            for xx in (x - r).max(0)..=(x + r).min(bx - 1) {
                                assert_eq!(
                                    occ[at(xx, yy, zz)],
                                    0,
                                    "brick ({x}, {y}, {z}) of distance {d} covers occupied ({xx}, {yy}, {zz})"
                                );
                            }
                        }
                    }
                }
            }
        }
        let empty = occ.iter().filter(|&&o| o == 0).count();
        let mean = total as f64 / empty as f64;
        note!(
            "label map 128, brick {brick}: {empty} of {} bricks empty, mean skip distance {mean:.1} bricks",
            occ.len()
        );
        assert!(mean > 1.5, "brick {brick}: mean skip distance {mean}");
    }
}

/// On the label-map phantom (transfer function rising right from label 0), skipping with the
/// distance field and with one-brick leaps leaves the image as the full march makes it, at
/// orthographic, perspective and camera-inside views, two sample distances, two brick sizes,
/// with and without jitter.
///
/// Bound 1e-6: the samples taken are those of the full march (their positions come from the
/// lattice index alone, by the same expressions) and each skipped one has opacity exactly 0,
/// so its weight is 0 and adds exactly nothing; the images are bit for bit equal unless the
/// compiler rounds the differently specialised pipelines differently, which is a few f32 ulps
/// of values <= 1 (ulp 6e-8). A wrongly skipped visible sample changes a pixel by its weight,
/// far more than 1e-6 except for interpolated values within ~1e-6 of label 0.
fn empty_space_leaps_are_exact_on_the_label_map_phantom(backend: &Backend) {
    let test = "empty_space_leaps_are_exact_on_the_label_map_phantom";
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, _) = exact_format(ctx);
    let p = Phantom::LabelMap;
    let volume = Arc::new(p.volume(64).unwrap());
    let radius = volume.bounding_radius();
    let mut visible = 0usize;
    // One renderer per options, kept across views and steps (its first frame compiles), and
    // one transfer function (its clones share a version: a renderer keeps what it derived).
    let mut kept = Renderers::default();
    let tf = p.transfer_function();
    for (i, (label, cam)) in cameras(radius).into_iter().enumerate() {
        let scene = Scene::new(volume.clone(), tf.clone()).with_camera(cam);
        for h in [0.5, 1.0] {
            let spec = FrameSpec::new(40, 32).with_sample_distance(h);
            let mut off = options(format, false, None);
            off.jitter = i % 2 == 1;
            let full = kept
                .get(off, || Box::new(raycaster(ctx, off)))
                .render(&scene, &spec)
                .unwrap()
                .image;
            visible += full.pixels().iter().filter(|p| p[3] > 0.05).count();
            for brick in [4, 8] {
                for leap in [MAX_SKIP_DISTANCE, 1] {
                    let on = RaycastOptions {
                        empty_space_skipping: true,
                        brick_size: brick,
                        max_skip_distance: leap,
                        ..off
                    };
                    let got = kept
                        .get(on, || Box::new(raycaster(ctx, on)))
                        .render(&scene, &spec)
                        .unwrap()
                        .image;
                    let (d, at) = max_diff(&full, &got);
                    note!(
                        "{test}: {name}: {label} h={h} jitter={} brick {brick} leaps <= {leap}: max diff {d:.1e}",
                        off.jitter
                    );
                    assert!(
                        d <= 1e-6,
                        "{name} {label} h={h} brick {brick} leap {leap}: {d} at pixel {at}: {:?} vs {:?}",
                        got.pixels()[at],
                        full.pixels()[at]
                    );
                }
            }
        }
    }
    // Not vacuous: the structures are seen.
    assert!(visible > 100, "{name}: {visible} visible pixels");
}

fn early_termination_stays_within_its_bound(backend: &Backend) {
    let test = "early_termination_stays_within_its_bound";
    let n = 32;
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, eps) = exact_format(ctx);
    // One renderer per options, kept across phantoms, lights, thresholds and views (its first
    // frame compiles); the full march of each view is rendered once for the three thresholds.
    let mut kept = Renderers::default();
    let spec = FrameSpec::new(32, 24).with_sample_distance(0.5);
    for p in [Phantom::Sphere, Phantom::Ct] {
        let volume = Arc::new(p.volume(n).unwrap());
        let radius = volume.bounding_radius();
        let tf = p.transfer_function();
        for light in [None, Some(Light::default())] {
            // Brightest emission behind the stop: TF colours are at most 1; the headlight
            // scales by ambient + diffuse and adds specular.
            let c_max = light.map_or(1.0, |l| (l.ambient + l.diffuse + l.specular) as f32);
            let views: Vec<(&str, Scene, Image)> = cameras(radius)
                .into_iter()
                .step_by(2)
                .map(|(label, cam)| {
                    let scene = Scene::new(volume.clone(), tf.clone())
                        .with_camera(cam)
                        .with_light(light);
                    let o = options(format, false, None);
                    let full = kept
                        .get(o, || Box::new(raycaster(ctx, o)))
                        .render(&scene, &spec)
                        .unwrap()
                        .image;
                    (label, scene, full)
                })
                .collect();
            for threshold in [0.5f32, 0.9, 0.99] {
                let mut changed = 0.0f32;
                for (label, scene, full) in &views {
                    let o = options(format, true, Some(threshold));
                    let cut = kept
                        .get(o, || Box::new(raycaster(ctx, o)))
                        .render(scene, &spec)
                        .unwrap()
                        .image;
                    let mut worst_ratio = 0.0f32;
                    for (i, (f, c)) in full.pixels().iter().zip(cut.pixels()).enumerate() {
                        // A ray that stopped has opacity A >= T; what it missed is at most
                        // (1 - A) times the brightest emission behind (per colour channel)
                        // and (1 - A) of opacity. A ray that did not stop is unchanged.
                        let left = (1.0 - c[3]).max(0.0);
                        for ch in 0..4 {
                            let bound = if ch == 3 { left } else { left * c_max };
                            let missed = f[ch] - c[ch];
                            changed = changed.max(missed.abs());
                            assert!(
                                missed >= -eps && missed <= bound + eps,
                                "{name} {p} T={threshold} {label} pixel {i} channel {ch}: full {f:?} cut {c:?}"
                            );
                            if bound > 0.0 {
                                worst_ratio = worst_ratio.max(missed / bound);
                            }
                            if c[3] < threshold - eps {
                                assert!(
                                    missed.abs() <= eps,
                                    "{name} {p} pixel {i}: changed without stopping"
                                );
                            }
                        }
                    }
                    note!(
                        "{test}: {name}: {p} T={threshold} shaded={} {label}: largest change {changed:.2e}, at most {:.0}% of its bound (1 - A) c_max",
                        light.is_some(),
                        100.0 * worst_ratio
                    );
                }
                // Not vacuous: termination changed something.
                assert!(
                    changed > 1e-4,
                    "{name} {p} T={threshold}: nothing terminated"
                );
            }
        }
    }
}

fn caches_follow_the_scene(backend: &Backend) {
    let test = "caches_follow_the_scene";
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, _) = exact_format(ctx);
    let spec = FrameSpec::new(24, 24).with_sample_distance(0.5);
    let sphere = Scene::new(
        Phantom::Sphere.volume(24).unwrap(),
        Phantom::Sphere.transfer_function(),
    );
    let mut shifted = sphere.clone();
    // Opaque where the first one is transparent: a stale occupancy grid would skip it.
    shifted.set_transfer_function(
        TransferFunction::ramp(0.0, 0.3, 0.2)
            .unwrap()
            .with_opacity_unit_distance(Some(1.0))
            .unwrap(),
    );
    let ct = Scene::new(
        Phantom::Ct.volume(24).unwrap(),
        Phantom::Ct.transfer_function(),
    );
    let mut rc = raycaster(ctx, options(format, true, None));
    for (label, scene) in [
        ("sphere", &sphere),
        ("new tf", &shifted),
        ("new volume", &ct),
        ("sphere again", &sphere),
    ] {
        let got = rc.render(scene, &spec).unwrap().image;
        let want = raycaster(ctx, options(format, false, None))
            .render(scene, &spec)
            .unwrap()
            .image;
        let (d, at) = max_diff(&got, &want);
        note!("{test}: {name}: {label}: max diff to a fresh renderer {d:.1e}");
        assert!(d <= 1e-6, "{name} {label}: {d} at {at}");
    }
    let mem = rc.gpu_memory_bytes();
    let vol = 24u64.pow(3) * VolumeFormat::best(ctx, sphere.volume()).bytes();
    assert!(mem > vol + 24 * 24 * 8, "{name}: {mem} bytes");
}

fn encode_draws_into_an_external_view(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(24).unwrap(), p.transfer_function());
    let spec = FrameSpec::new(20, 12);
    // The view's format: the rendered image must then match bit for bit.
    let options = RaycastOptions {
        format: TargetFormat::Rgba16Float.into(),
        ..RaycastOptions::default()
    };
    let want = raycaster(ctx, options).render(&scene, &spec).unwrap().image;
    let target = volslice::gpu::Target::new(ctx, 20, 12, TargetFormat::Rgba16Float).unwrap();
    let mut rc = raycaster(ctx, options);
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    rc.prepare(&scene, &spec, wgpu::TextureFormat::Rgba16Float)
        .unwrap();
    rc.encode(&mut enc, target.view()).unwrap();
    ctx.queue().submit([enc.finish()]);
    let got = target.read(ctx).unwrap();
    let (d, _) = max_diff(&got, &want);
    assert!(d == 0.0, "{name}: {d}");
    assert!(
        got.pixels().iter().any(|p| p[3] > 0.1),
        "{name}: empty image"
    );
}

fn jitter_is_deterministic_and_stays_close(backend: &Backend) {
    let test = "jitter_is_deterministic_and_stays_close";
    let (name, ctx) = (backend.name, &backend.ctx);
    let (format, _) = exact_format(ctx);
    let p = Phantom::MarschnerLobb;
    let scene = Scene::new(p.volume(32).unwrap(), p.transfer_function());
    let spec = FrameSpec::new(32, 32).with_sample_distance(0.5);
    let plain = raycaster(ctx, options(format, false, None))
        .render(&scene, &spec)
        .unwrap()
        .image;
    let jittered = RaycastOptions {
        jitter: true,
        ..options(format, false, None)
    };
    let a = raycaster(ctx, jittered)
        .render(&scene, &spec)
        .unwrap()
        .image;
    let b = raycaster(ctx, jittered)
        .render(&scene, &spec)
        .unwrap()
        .image;
    assert_eq!(a, b, "{name}: jitter must depend on the pixel only");
    let (d, _) = max_diff(&a, &plain);
    let mean: f32 = a
        .pixels()
        .iter()
        .zip(plain.pixels())
        .map(|(x, y)| (x[3] - y[3]).abs())
        .sum::<f32>()
        / a.pixels().len() as f32;
    note!("{test}: {name}: jitter vs none: max {d:.2e}, mean alpha {mean:.2e}");
    // Half a step at 0.5 voxel moves samples by at most a quarter voxel.
    assert!(d > 1e-4 && d < 0.1, "{name}: {d}");
}

fn bad_options_are_refused(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let base = RaycastOptions::default();
    for o in [
        RaycastOptions {
            early_termination: volslice::scene::optics::Termination::At(0.0),
            ..base
        },
        RaycastOptions {
            early_termination: volslice::scene::optics::Termination::At(1.5),
            ..base
        },
        RaycastOptions {
            early_termination: volslice::scene::optics::Termination::At(f32::NAN),
            ..base
        },
        RaycastOptions {
            brick_size: 0,
            ..base
        },
        RaycastOptions {
            max_skip_distance: 0,
            ..base
        },
    ] {
        let e = RaycastRenderer::new(ctx, o).unwrap_err();
        assert!(
            matches!(e, Error::InvalidParameter { .. }),
            "{name} {o:?}: {e}"
        );
    }
    let mut rc = raycaster(ctx, base);
    let scene = Scene::new(
        Phantom::Sphere.volume(8).unwrap(),
        Phantom::Sphere.transfer_function(),
    );
    let e = rc
        .render(&scene, &FrameSpec::new(8, 8).with_sample_distance(-1.0))
        .unwrap_err();
    assert!(matches!(e, Error::InvalidParameter { .. }), "{e}");
    let e = rc.render(&scene, &FrameSpec::new(0, 8)).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter { .. }), "{e}");
}

fn brick_ranges_bound_every_trilinear_sample() {
    // CPU only: the apron claim the shader relies on. Positions up to half a voxel outside a
    // brick still read only voxels of its apron-extended range.
    let volume: Volume = Phantom::MarschnerLobb.volume(20).unwrap();
    let (lo, hi) = volume.value_range();
    for brick in [3, 4, 8] {
        let grid = BrickGrid::new(&volume, VolumeFormat::R32Float, brick).unwrap();
        let dims = grid.dims();
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20000 {
            let b = [0, 1, 2].map(|a| (rand() * f64::from(dims[a])) as u32);
            // Voxel coordinates (0 at the box corner) within half a voxel of the brick.
            let g = glam::DVec3::from_array([0, 1, 2].map(|a| {
                let start = f64::from(b[a] * brick) - 0.5;
                let end = (f64::from((b[a] + 1) * brick) + 0.5).min(20.0);
                (start + rand() * (end - start)).clamp(0.0, 20.0)
            }));
            let v = ((volume.sample(volume.box_min() + g) - lo) / (hi - lo)) as f32;
            let (mn, mx) = grid.range(b[0], b[1], b[2]);
            assert!(
                v >= mn - 1e-6 && v <= mx + 1e-6,
                "brick {b:?} at {g}: {v} outside [{mn}, {mx}]"
            );
        }
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(matches_reference_on_phantoms),
        gpu!(matches_reference_with_shading),
        gpu!(matches_reference_on_real_data).needs_data(ANISO_VOX),
        gpu!(empty_space_skipping_leaves_the_image_unchanged),
        cpu!(all_zero_bricks_are_empty_under_a_function_rising_at_the_minimum),
        gpu!(empty_space_skipping_is_exact_on_a_label_map),
        cpu!(skip_distances_match_brute_force),
        cpu!(label_map_skip_distances_clear_only_transparent_bricks),
        gpu!(empty_space_leaps_are_exact_on_the_label_map_phantom),
        gpu!(early_termination_stays_within_its_bound),
        gpu!(caches_follow_the_scene),
        gpu!(encode_draws_into_an_external_view),
        gpu!(jitter_is_deterministic_and_stays_close),
        gpu!(bad_options_are_refused),
        cpu!(brick_ranges_bound_every_trilinear_sample),
    ]
}
