//! `volslice render --frames N --stats FILE.json`: the measurement contract. The JSON has every
//! key with values that agree with the library and the device, medians are medians of the
//! per-frame times it lists, and bad arguments fail before any rendering.

use crate::common::harness::{cpu, gpu, Backend, Test};

use std::path::Path;
use std::process::Command;

use volslice::gpu::TargetFormat;
use volslice::scene::phantom::Phantom;
use volslice::Scene;

fn volslice() -> Command {
    Command::new(env!("CARGO_BIN_EXE_volslice"))
}

/// Every key the stats JSON promises.
const KEYS: [&str; 29] = [
    "method",
    "mode",
    "crop",
    "clip_planes",
    "format",
    "composite",
    "backend",
    "adapter",
    "gpu_ms_median",
    "wall_ms_median",
    "frames",
    "slices",
    "passes",
    "bricks",
    "gpu_memory_bytes",
    "volume_format",
    "volume_data_bytes",
    "sample_distance",
    "classification",
    "size",
    "wall_ms",
    "gpu_ms",
    "warm_up_frames",
    "measured_rmse",
    "measured_note",
    "lod",
    "load_ms",
    "first_frame_ms",
    "peak_rss_bytes",
];

/// Runs `render` on the sphere phantom at 32x32 with `extra` arguments and returns the stats
/// JSON; panics with stderr when it fails.
fn render_stats(dir: &Path, backend: Option<&str>, extra: &[&str]) -> serde_json::Value {
    let stats = dir.join("x.json");
    let image = dir.join("x.png");
    let mut cmd = volslice();
    cmd.args(["render", "--phantom", "sphere", "--phantom-size", "16"])
        .args(["--size", "32x32"])
        .args(extra)
        .arg("--stats")
        .arg(&stats)
        .arg("--out")
        .arg(&image);
    if let Some(b) = backend {
        cmd.env("WGPU_BACKEND", b);
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "render {extra:?} failed: {err}");
    let png = image::open(&image).unwrap();
    assert_eq!((png.width(), png.height()), (32, 32));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    for k in KEYS {
        assert!(json.get(k).is_some(), "key {k:?} missing: {json}");
    }
    // The stderr summary line names the resolved format too.
    let label = json["format_label"].as_str().unwrap();
    assert!(
        err.lines()
            .any(|l| l.starts_with(json["method"].as_str().unwrap()) && l.contains(label)),
        "no summary line with {label}: {err}"
    );
    json
}

/// The per-frame times listed under `key` (N of them, each positive) and their median.
fn check_median(json: &serde_json::Value, key: &str, frames: usize) -> f64 {
    let each: Vec<f64> = json[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is not an array: {json}"))
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(each.len(), frames, "{key}: {json}");
    assert!(each.iter().all(|t| *t > 0.0), "{key}: {json}");
    let mut sorted = each.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let want = if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    };
    let got = json[format!("{key}_median")].as_f64().unwrap();
    assert!(
        (got - want).abs() <= 1e-5,
        "{key}_median {got}, want {want}"
    );
    got
}

fn default_sample_distance() -> f64 {
    let p = Phantom::Sphere;
    Scene::new(p.volume(16).unwrap(), p.transfer_function()).default_sample_distance()
}

fn reference_stats_have_every_key() {
    let dir = tempfile::tempdir().unwrap();
    let j = render_stats(
        dir.path(),
        None,
        &["--method", "reference", "--frames", "3"],
    );
    assert_eq!(j["method"], "reference");
    assert_eq!(j["format"], "f64");
    assert_eq!(j["composite"], serde_json::Value::Null);
    assert_eq!(j["backend"], serde_json::Value::Null);
    assert_eq!(j["adapter"], serde_json::Value::Null);
    assert_eq!(j["gpu_ms_median"], serde_json::Value::Null);
    assert_eq!(j["gpu_ms"], serde_json::Value::Null);
    assert_eq!(j["slices"], serde_json::Value::Null);
    assert_eq!(j["passes"], serde_json::Value::Null);
    assert_eq!(j["frames"], 3);
    assert_eq!(j["warm_up_frames"], 1);
    assert_eq!(j["gpu_memory_bytes"], 0);
    assert_eq!(j["volume_format"], serde_json::Value::Null);
    assert_eq!(j["volume_data_bytes"], 16 * 16 * 16 * 4);
    assert_eq!(j["size"], serde_json::json!([32, 32]));
    assert_eq!(
        j["sample_distance"].as_f64(),
        Some(default_sample_distance())
    );
    check_median(&j, "wall_ms", 3);

    // An explicit sample distance is the one reported; an even count's median is the mean of
    // the middle two.
    let j = render_stats(
        dir.path(),
        None,
        &[
            "--method",
            "reference",
            "--frames",
            "4",
            "--sample-distance",
            "0.75",
        ],
    );
    assert_eq!(j["sample_distance"].as_f64(), Some(0.75));
    assert_eq!(j["frames"], 4);
    check_median(&j, "wall_ms", 4);
}

fn gpu_stats_have_every_key_on_each_backend(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    let dir = tempfile::tempdir().unwrap();
    let j = render_stats(
        dir.path(),
        Some(name),
        &["--method", "view", "--frames", "3"],
    );
    let info = ctx.info();
    assert_eq!(j["method"], "view", "{name}");
    assert_eq!(
        j["format"], "rgba32float",
        "{name}: the default resolves to it"
    );
    let composite = TargetFormat::Rgba32Float.composite_path(ctx).name();
    assert_eq!(j["composite"], composite, "{name}");
    let label = if composite == "shader" {
        "rgba32float/shader"
    } else {
        "rgba32float"
    };
    assert_eq!(j["format_label"], label, "{name}");
    assert_eq!(j["backend"], name);
    assert_eq!(j["adapter"].as_str(), Some(info.name.as_str()), "{name}");
    assert_eq!(j["frames"], 3, "{name}");
    assert_eq!(j["warm_up_frames"], 1, "{name}");
    assert_eq!(j["size"], serde_json::json!([32, 32]), "{name}");
    assert_eq!(
        j["sample_distance"].as_f64(),
        Some(default_sample_distance()),
        "{name}"
    );
    let slices = j["slices"]
        .as_u64()
        .unwrap_or_else(|| panic!("{name}: {j}"));
    let passes = j["passes"]
        .as_u64()
        .unwrap_or_else(|| panic!("{name}: {j}"));
    assert!(slices > 0 && (1..=slices).contains(&passes), "{name}: {j}");
    assert!(j["gpu_memory_bytes"].as_u64().unwrap() > 0, "{name}: {j}");
    // The f32 sphere: r32float where the device filters it, else r16float.
    let volume_format = if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
        "r32float"
    } else {
        "r16float"
    };
    assert_eq!(j["volume_format"], volume_format, "{name}: {j}");
    check_median(&j, "wall_ms", 3);
    let timestamps =
        ctx.has(wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS);
    if timestamps {
        check_median(&j, "gpu_ms", 3);
    } else {
        assert_eq!(j["gpu_ms_median"], serde_json::Value::Null, "{name}: {j}");
    }

    // A forced volume format is the one used, and one the data cannot take is refused.
    let j = render_stats(
        dir.path(),
        Some(name),
        &["--method", "raycast", "--volume-format", "f16"],
    );
    assert_eq!(j["volume_format"], "r16float", "{name}: {j}");
    let out = volslice()
        .args(["render", "--phantom", "sphere", "--phantom-size", "8"])
        .args([
            "--method",
            "raycast",
            "--volume-format",
            "r8",
            "--size",
            "8x8",
        ])
        .arg("--out")
        .arg(dir.path().join("r8.png"))
        .env("WGPU_BACKEND", name)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{name}: r8 for f32 data rendered");
    assert!(
        err.contains("r8") && err.contains("quantise"),
        "{name}: {err}"
    );

    // A ray caster draws no slices and composites nothing.
    let j = render_stats(dir.path(), Some(name), &["--method", "raycast"]);
    assert_eq!(j["format"], "rgba32float", "{name}");
    assert_eq!(j["composite"], serde_json::Value::Null, "{name}");
    assert_eq!(j["slices"], serde_json::Value::Null, "{name}");
    assert_eq!(j["passes"], serde_json::Value::Null, "{name}");
    assert_eq!(j["frames"], 1, "{name}");
    assert_eq!(j["warm_up_frames"], 1, "{name}: --stats always warms up");

    // A fixed format is the one reported.
    let j = render_stats(
        dir.path(),
        Some(name),
        &["--method", "view", "--format", "rgba16float"],
    );
    assert_eq!(j["format"], "rgba16float", "{name}");
    assert_eq!(j["composite"], "hardware", "{name}");
}

fn bad_frames_and_stats_paths_fail_before_rendering() {
    let dir = tempfile::tempdir().unwrap();
    let image = dir.path().join("never.png");
    let missing = dir.path().join("no-such-folder").join("s.json");
    let missing = missing.to_str().unwrap();
    for (extra, needle) in [
        (vec!["--frames", "0"], "--frames 0"),
        (vec!["--frames", "10001"], "--frames 10001"),
        (vec!["--frames", "-3"], "--frames -3"),
        (vec!["--frames", "many"], "--frames"),
        (vec!["--stats", missing], "does not exist"),
        (
            vec!["--stats", "stats.txt"],
            "--stats stats.txt: use a .json file",
        ),
        // The slicers' skipping and culling flags (issue 14).
        (
            vec!["--compositing", "back-to-front"],
            "add --early-termination off",
        ),
        (vec!["--early-termination", "1.5"], "(0, 1]"),
        (vec!["--early-termination", "soon"], "--early-termination"),
        (vec!["--empty-space-skipping", "maybe"], "use on or off"),
        (vec!["--compositing", "sideways"], "--compositing"),
        // Pre-integration (issue 15).
        (
            vec!["--classification", "fancy"],
            "use auto, post or preintegrated",
        ),
        // Render to a requested error (issue 38).
        (vec!["--target-error", "0"], "target-error"),
        (vec!["--target-error", "1e-9"], "below"),
        (vec!["--target-psnr", "300"], "target-psnr"),
        (vec!["--explain"], "--explain explains"),
        (
            vec!["--target-error", "1e-3", "--sample-distance", "0.5"],
            "--sample-distance with a target",
        ),
        (
            vec!["--target-error", "1e-3"],
            "--method reference with a target",
        ),
        (
            vec!["--target-error", "1e-3", "--target-psnr", "40"],
            "cannot be used with",
        ),
        (
            vec!["--measure-error", "on"],
            "--measure-error on with --method reference",
        ),
        (vec!["--measure-error", "sometimes"], "--measure-error"),
    ] {
        let out = volslice()
            .args(["render", "--method", "reference"])
            .args(&extra)
            .arg("--out")
            .arg(&image)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} succeeded");
        assert!(err.contains(needle), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{extra:?} panicked: {err}");
        assert!(!image.exists(), "{extra:?} rendered before failing");
        assert!(
            !err.contains("scene:"),
            "{extra:?} loaded the scene first: {err}"
        );
    }
}

/// `--target-error` chooses by the cost model in the cache (written here by hand for this
/// adapter, so that the trial does not calibrate): view-aligned slicing costs a tenth of the
/// rest, so it is chosen; the stats name the choice, its estimate (at most the target) and
/// every candidate; `--method` restricts the choice.
fn target_error_chooses_by_the_cached_model(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    write_cost_model(&cache, backend);
    for (extra, method) in [(vec![], "view"), (vec!["--method", "raycast"], "raycast")] {
        let stats = dir.path().join("t.json");
        let out = volslice()
            .args(["render", "--phantom", "ct", "--phantom-size", "24"])
            .args(["--size", "32x32", "--target-error", "3e-3", "--explain"])
            .args(&extra)
            .arg("--stats")
            .arg(&stats)
            .arg("--out")
            .arg(dir.path().join("t.png"))
            .env("WGPU_BACKEND", backend.name)
            .env("VOLSLICE_CACHE_DIR", &cache)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{extra:?}: {err}");
        assert!(err.contains("cost model: cached in"), "{err}");
        assert!(err.contains("target RMSE 3.00e-3"), "{err}");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        assert_eq!(json["method"], method, "{json}");
        let t = &json["target"];
        assert_eq!(t["target_rmse"], 3e-3);
        assert!(t["estimated_rmse"].as_f64().unwrap() <= 3e-3, "{t}");
        // The reference of a 32x32 frame is cheap: --measure-error auto measured the frame
        // against it, within the target.
        assert_eq!(json["measured_note"], "measured", "{json}");
        let measured = json["measured_rmse"].as_f64().unwrap();
        assert!(measured > 0.0 && measured <= 3e-3, "{json}");
        assert!(err.contains("measured RMSE"), "{err}");
        let n = t["candidates"].as_array().unwrap().len();
        assert_eq!(n, if extra.is_empty() { 6 } else { 2 }, "{t}");
        assert_eq!(
            json["sample_distance"],
            t["candidates"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c["method"] == method
                    && c["meets"] == true
                    && c["predicted_ms"].is_number())
                .map(|c| c["sample_distance"].clone())
                .unwrap_or_default(),
            "{t}"
        );
    }
}

/// `--measure-error`: auto leaves a render without a target unmeasured and says so; on
/// measures it against the reference at 1/16 voxel (the sphere at the default half voxel
/// measured 2.5e-4 at 32x32 on both backends; 1e-2 is forty times that); off says
/// it was off.
fn measure_error_when_asked(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let name = Some(backend.name);
    let j = render_stats(dir.path(), name, &["--method", "raycast"]);
    assert_eq!(j["measured_rmse"], serde_json::Value::Null, "{j}");
    let note = j["measured_note"].as_str().unwrap();
    assert!(note.contains("auto measures with a target"), "{j}");
    let j = render_stats(
        dir.path(),
        name,
        &["--method", "raycast", "--measure-error", "on"],
    );
    let e = j["measured_rmse"].as_f64().unwrap();
    assert!(e > 0.0 && e < 1e-2, "{j}");
    assert_eq!(j["measured_reference_sample_distance"], 1.0 / 16.0, "{j}");
    assert!((j["measured_psnr_db"].as_f64().unwrap() + 20.0 * e.log10()).abs() < 1e-9);
    let j = render_stats(
        dir.path(),
        name,
        &["--method", "raycast", "--measure-error", "off"],
    );
    assert_eq!(j["measured_note"], "not measured: measure-error off", "{j}");
}

/// `compare --target-error`: every GPU entry at its own chosen step, measured against the
/// reference at 1/16 voxel or an eighth of the finest chosen step, each within the target; the entry without the two-slice blend
/// (whose error does not fall with the step) is left out, saying why.
fn compare_to_a_target(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    write_cost_model(&cache, backend);
    let out = volslice()
        .current_dir(dir.path())
        .args(["compare", "--phantom", "ct", "--phantom-size", "24"])
        .args([
            "--size",
            "32x32",
            "--repeats",
            "1",
            "--target-error",
            "3e-3",
        ])
        .args(["--table", "t.json"])
        .env("WGPU_BACKEND", backend.name)
        .env("VOLSLICE_CACHE_DIR", &cache)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("axis, no blend: left out") && err.contains("--interp off"),
        "{err}"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("t.json")).unwrap()).unwrap();
    let rows = json["methods"].as_array().unwrap();
    let gpu: Vec<_> = rows.iter().filter(|r| r["method"] != "reference").collect();
    assert_eq!(gpu.len(), 3, "{json}");
    // The reference at 1/16 voxel, or an eighth of the finest chosen step where finer.
    let finest = gpu
        .iter()
        .map(|r| r["sample_distance"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let want = (1.0f64 / 16.0).min(finest / 8.0);
    let got = json["reference_sample_distance"].as_f64().unwrap();
    assert!((got - want).abs() < 1e-12, "{got} {want}: {json}");
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("RMSE (RGBA)")).collect();
    assert_eq!(lines.len(), 3, "{text}");
    for l in lines {
        let ratio: f64 = l
            .rsplit_once(" (")
            .and_then(|(_, x)| x.split('x').next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("no ratio in {l:?}"));
        assert!((0.25..=1.0).contains(&ratio), "{l}");
    }
}

/// Writes a cost model for `backend`'s adapter into `cache`, in which view-aligned slicing
/// costs a tenth of the rest per sample (`fixtures::cost_model`).
fn write_cost_model(cache: &Path, backend: &Backend) {
    let model = crate::common::fixtures::cost_model(&backend.ctx, |m, _| {
        m == volslice::Method::ViewAligned
    });
    crate::common::fixtures::write_cost_model(cache, &backend.ctx, &model);
}

/// `--classification preintegrated` renders with every method and says so in the stats; the
/// pre-integrated image differs from the post-classified one (a sphere at 2 voxels).
fn preintegrated_renders_with_every_method(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    for method in ["reference", "raycast", "axis", "view"] {
        if method == "reference" && backend.name != "vulkan" {
            continue;
        }
        let read = |c: &str| {
            let json = render_stats(
                dir.path(),
                Some(backend.name),
                &[
                    "--method",
                    method,
                    "--classification",
                    c,
                    "--sample-distance",
                    "2",
                ],
            );
            assert_eq!(json["classification"], c, "{method}");
            image::open(dir.path().join("x.png")).unwrap().to_rgba8()
        };
        let post = read("post");
        let pre = read("preintegrated");
        assert_ne!(post, pre, "{method}: pre-integration changed nothing");
    }
}

/// `--brick-size` splits the volume for every GPU method (the stats count the bricks, or the
/// arrays of the axis-aligned stack; the image is the one-texture image to within rounding),
/// and bad values fail before the scene loads.
fn brick_size_bricks_the_volume(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    for method in ["raycast", "view", "axis"] {
        let read = |extra: &[&str]| {
            let mut args = vec!["--method", method];
            args.extend_from_slice(extra);
            let json = render_stats(dir.path(), Some(backend.name), &args);
            let png = image::open(dir.path().join("x.png")).unwrap().to_rgba8();
            (json, png)
        };
        let (one, one_png) = read(&[]);
        assert!(one["bricks"].is_null(), "{method}: {one}");
        let (bricked, bricked_png) = read(&["--brick-size", "6"]);
        let n = bricked["bricks"].as_u64().unwrap_or(0);
        assert!(
            (2..=27).contains(&n),
            "{method}: {n} bricks of 16^3 in cores of 6"
        );
        // 8-bit PNGs of images within 1e-5 of each other: at most one code apart.
        let off = one_png
            .pixels()
            .zip(bricked_png.pixels())
            .map(|(a, b)| (0..4).map(|c| a[c].abs_diff(b[c])).max().unwrap_or(0))
            .max()
            .unwrap_or(0);
        assert!(off <= 1, "{method}: bricked PNG differs by {off} codes");
    }
    // Axis-aligned slicing reads at most 4 arrays per stack: a brick size that cuts more is
    // refused naming the smallest that works (16 layers in cores of 3: 6 arrays; 4 works).
    let out = volslice()
        .args([
            "render",
            "--phantom",
            "sphere",
            "--phantom-size",
            "16",
            "--size",
            "8x8",
        ])
        .args(["--method", "axis", "--brick-size", "3", "--out"])
        .arg(dir.path().join("c.png"))
        .env("WGPU_BACKEND", backend.name)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("brick-size") && err.contains("at least 4"),
        "{err}"
    );
    for bad in [["--brick-size", "0"], ["--gpu-memory-budget", "0"]] {
        let out = volslice()
            .args(["render", "--phantom", "sphere", "--out"])
            .arg(dir.path().join("b.png"))
            .args(bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(bad[0]),
            "{bad:?}: {err}"
        );
    }
}

/// `--mode` and `--iso` reach every method and the stats say which mode ran; mode arguments
/// that do not fit together are refused before rendering, naming the flag.
fn modes_render_with_every_method(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    for method in ["reference", "raycast", "axis", "view"] {
        for (flags, mode) in [
            (&["--mode", "mip"][..], "mip"),
            (&["--mode", "average"][..], "average"),
            (
                &["--iso", "0.5", "--iso-output", "depth"][..],
                "iso 0.5 (depth)",
            ),
        ] {
            let mut args = vec!["--method", method];
            args.extend_from_slice(flags);
            let v = render_stats(dir.path(), Some(backend.name), &args);
            assert_eq!(v["mode"], mode, "{method} {flags:?}");
        }
    }
    for (flags, word) in [
        (&["--mode", "iso"][..], "--iso"),
        (&["--iso-output", "depth"][..], "--iso-output"),
        (&["--mode", "mip", "--iso", "0.5"][..], "iso"),
        (
            &["--iso", "0.5", "--iso-refinement", "17"][..],
            "iso-refinement",
        ),
        (&["--mode", "maximum"][..], "maximum"),
    ] {
        let out = volslice()
            .args([
                "render",
                "--phantom",
                "sphere",
                "--phantom-size",
                "8",
                "--size",
                "8x8",
            ])
            .args(flags)
            .arg("--out")
            .arg(dir.path().join("refused.png"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} was accepted");
        assert!(err.contains(word), "{flags:?}: {err}");
        assert!(!dir.path().join("refused.png").exists());
    }
}

/// `--crop` and `--clip` reach every method (the stats say what they cut) and bad ones are
/// refused before rendering, naming the flag.
fn crop_and_clip_render_with_every_method(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    for method in ["reference", "raycast", "axis", "view"] {
        let args = [
            "--method",
            method,
            "--crop",
            "2:14,:,4:",
            "--clip",
            "0,0,2,3",
        ];
        let v = render_stats(dir.path(), Some(backend.name), &args);
        assert_eq!(
            v["crop"],
            serde_json::json!([[2, 14], [0, 16], [4, 16]]),
            "{method}"
        );
        assert_eq!(
            v["clip_planes"],
            serde_json::json!([[0.0, 0.0, 1.0, 1.5]]),
            "{method}"
        );
    }
    for (flags, word) in [
        (&["--crop", "2:14,:"][..], "crop"),
        (&["--crop", "4:4,:,:"][..], "empty"),
        (&["--crop", ":,:,0:9"][..], "past its 8 voxels"),
        (&["--clip", "0,0,0,1"][..], "clip"),
    ] {
        let out = volslice()
            .args(["render", "--phantom", "sphere", "--phantom-size", "8"])
            .args(["--size", "8x8"])
            .args(flags)
            .arg("--out")
            .arg(dir.path().join("refused.png"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} was accepted");
        assert!(err.contains(word), "{flags:?}: {err}");
        assert!(!err.contains("panicked"), "{flags:?}: {err}");
        assert!(!dir.path().join("refused.png").exists());
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(modes_render_with_every_method),
        gpu!(crop_and_clip_render_with_every_method),
        cpu!(reference_stats_have_every_key),
        gpu!(gpu_stats_have_every_key_on_each_backend),
        cpu!(bad_frames_and_stats_paths_fail_before_rendering),
        gpu!(preintegrated_renders_with_every_method),
        gpu!(brick_size_bricks_the_volume),
        gpu!(target_error_chooses_by_the_cached_model),
        gpu!(compare_to_a_target),
        gpu!(measure_error_when_asked),
    ]
}
