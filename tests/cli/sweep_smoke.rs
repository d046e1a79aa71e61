//! The benchmark cannot rot: the quick sweep runs through the library on a 32^3 phantom at
//! 48x48 on every backend, and its CSV has the documented columns and finite numbers.

use crate::common::harness::{cpu, gpu, Backend, Test};

use volslice::measure::sweep::{self, SweepConfig, SweepScene, CSV_COLUMNS};
use volslice::scene::phantom::Phantom;
use volslice::Scene;

fn quick_sweep_writes_a_complete_csv(backend: &Backend) {
    let (backend, ctx) = (backend.name, &backend.ctx);
    let p = Phantom::Ct;
    let scene = Scene::new(p.volume(32).unwrap(), p.transfer_function());
    let scenes = [SweepScene::new("ct 32^3", scene)];
    let config = SweepConfig::quick();
    assert_eq!(config.time_size, (48, 48));
    let mut steps = 0;
    let result = sweep::run(ctx, &scenes, &config, &mut |p| {
        assert!(p.done < p.total, "{p:?}");
        steps += 1;
    })
    .unwrap();
    assert!(steps > 0, "{backend}: no progress reported");
    // Every format runs on every device now: one the device cannot blend composites in
    // the shader, so nothing is skipped.
    assert!(
        result.skipped.is_empty(),
        "{backend}: skipped {:?}",
        result.skipped
    );
    let formats = config.formats.len();
    let expected = formats * config.sample_distances_vox.len() * config.entries.len();
    assert_eq!(
        result.rows.len(),
        expected,
        "{backend}: {:?}",
        result.skipped
    );

    let csv = result.to_csv();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, CSV_COLUMNS, "{backend}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let body: Vec<Vec<String>> = lines.map(split_csv).collect();
    assert_eq!(body.len(), expected, "{backend}");
    for row in &body {
        assert_eq!(row.len(), header.len(), "{backend}: {row:?}");
        // Every row says how it classified (and why, where auto chose).
        let c = row[col("classification")].as_str();
        assert!(c == "post" || c == "preintegrated", "{backend}: {row:?}");
        assert!(
            !row[col("classification_reason")].is_empty(),
            "{backend}: {row:?}"
        );
        for name in [
            "sample_distance_vox",
            "median_ms",
            "median_wall_ms",
            "rmse_rgb",
            "max_rgb",
            "rmse_alpha",
            "max_alpha",
            "samples",
            "samples_per_s",
            "fill_ms",
            "fill_samples_per_s",
            "fill_ratio",
        ] {
            let v: f64 = row[col(name)]
                .parse()
                .unwrap_or_else(|e| panic!("{backend}: {name} = {:?}: {e}", row[col(name)]));
            // The fill-rate baseline blends by the hardware: NaN, and only then, for a
            // format this device composites in the shader.
            let format: volslice::gpu::TargetFormat = row[col("format")].parse().unwrap();
            if name.starts_with("fill") && !format.blendable(ctx) {
                assert!(v.is_nan(), "{backend}: {name} = {v} without a baseline");
                continue;
            }
            assert!(v.is_finite() && v >= 0.0, "{backend}: {name} = {v}");
        }
        // Every method draws something and is measured against a non-empty reference.
        let samples: f64 = row[col("samples")].parse().unwrap();
        assert!(samples > 0.0, "{backend}: {row:?}");
        let memory: u64 = row[col("gpu_memory_bytes")].parse().unwrap();
        assert!(memory > 0, "{backend}: {row:?}");
        let method = row[col("method")].as_str();
        if method == "axis" || method == "view" {
            let us: f64 = row[col("geometry_cpu_us")].parse().unwrap();
            assert!(us.is_finite() && us >= 0.0, "{backend}: {row:?}");
            let slices: u32 = row[col("slices")].parse().unwrap();
            assert!(slices > 0, "{backend}: {row:?}");
        }
    }
    // A 32^3 phantom at 48x48: every method's RMSE against the 0.25-voxel reference stays
    // well under 0.1 (measured on lavapipe: below 0.02 for all rows; the bound only catches
    // a broken pipeline, not accuracy, which the methods' own tests check).
    for r in &result.rows {
        assert!(
            r.metrics.rmse_color < 0.1,
            "{backend}: {} {:?}",
            r.label,
            r.metrics
        );
    }
    let plot = result.plot();
    assert!(plot.width() > 0 && plot.height() > 0);
    assert!(!result.markdown_tables().is_empty());
}

/// The sweep's mode axis: each mode other than composite is its own scene, named after it,
/// with every entry's rows measured against the reference in that mode.
fn sweep_modes_are_scenes_of_their_own(backend: &Backend) {
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(16).unwrap(), p.transfer_function());
    let scenes = [SweepScene::new("sphere", scene)];
    let config = SweepConfig {
        formats: vec![volslice::gpu::TargetFormat::Rgba32Float],
        sample_distances_vox: vec![1.0],
        modes: vec![
            volslice::scene::mode::RenderMode::Composite,
            volslice::scene::mode::RenderMode::Maximum,
            volslice::scene::mode::RenderMode::parse("iso", Some(&[0.5])).unwrap(),
        ],
        ..SweepConfig::quick()
    };
    let result = sweep::run(&backend.ctx, &scenes, &config, &mut |_| {}).unwrap();
    assert!(result.skipped.is_empty(), "{:?}", result.skipped);
    for name in ["sphere", "sphere (mip)", "sphere (iso 0.5)"] {
        let rows: Vec<_> = result.rows.iter().filter(|r| r.scene == name).collect();
        assert_eq!(rows.len(), config.entries.len(), "{} {name}", backend.name);
        // Each is measured against its own mode's reference: the methods agree with it.
        for r in rows {
            assert!(
                r.metrics.psnr_color > 25.0,
                "{} {name} {}: {}",
                backend.name,
                r.label,
                r.metrics.psnr_color
            );
        }
    }
}

fn proxy_timing_and_sample_counts() {
    let v = Phantom::Sphere.volume(32).unwrap();
    let scene = Scene::new(v, Phantom::Sphere.transfer_function());
    let cam = scene.camera_frame(48, 48).unwrap();
    let t = sweep::proxy_timing(scene.volume(), &cam, 1024, 3).unwrap();
    assert_eq!(t.slices, 1024);
    assert!(t.triangles >= 1024);
    // View-aligned slices cover the box's projection once per slab: their area summed over
    // the slices, times the spacing, is the box volume in pixel area x world depth, which is
    // what the ray steps count too (up to the per-ray rounding of ceil(chord / h)).
    let h = 0.5;
    let frags = sweep::view_fragments(&scene, &cam, h).unwrap();
    let steps = sweep::ray_steps(&scene, &cam, h);
    let axis = sweep::axis_fragments(&scene, &cam, h);
    assert!(frags > 0.0 && steps > 0.0 && axis > 0.0);
    let rel = (frags - steps).abs() / steps;
    assert!(rel < 0.1, "view {frags} vs ray {steps}");
}

fn split_csv(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// The fragment-cost ladder measures every rung, relative to its own first (constant-colour)
/// rung, with finite positive rates; nonsense sizes are refused with the parameter named.
fn fragment_ladder_measures_every_rung(backend: &Backend) {
    use volslice::gpu::TargetFormat;
    use volslice::measure::ladder::{self, FragmentLadder};
    let (backend, ctx) = (backend.name, &backend.ctx);
    let mut l = FragmentLadder::new(ctx, 8).unwrap();
    let rungs = l
        .measure(TargetFormat::Rgba8Unorm, 16, 16, 4, 0, 1)
        .unwrap();
    assert_eq!(rungs.len(), ladder::RUNGS.len(), "{backend}");
    assert_eq!(rungs[0].entry, "fs_constant");
    assert_eq!(rungs[0].ratio, 1.0, "{backend}");
    for r in &rungs {
        assert!(
            r.samples_per_s.is_finite() && r.samples_per_s > 0.0 && r.ratio > 0.0,
            "{backend}: {r:?}"
        );
    }
    assert!(ladder::ratio_of(&rungs, "fs_linear3d").is_some());
    let e = l
        .measure(TargetFormat::Rgba8Unorm, 16, 16, 0, 0, 1)
        .unwrap_err();
    assert!(e.to_string().contains("ladder slices"), "{e}");
    let e = FragmentLadder::new(ctx, 1).unwrap_err();
    assert!(e.to_string().contains("ladder volume"), "{e}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(sweep_modes_are_scenes_of_their_own),
        gpu!(quick_sweep_writes_a_complete_csv),
        cpu!(proxy_timing_and_sample_counts),
        gpu!(fragment_ladder_measures_every_rung),
    ]
}
