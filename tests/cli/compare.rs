//! `volslice compare` end to end: outputs exist, the reported numbers match a direct
//! computation through the library, bad arguments fail with a clear message.

use crate::common::harness::{cpu, gpu, Backend, Test};

use std::process::Command;

use volslice::measure::draw::{heat, Canvas, LogScale};
use volslice::methods::raycast::RaycastOptions;
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{measure::metrics, Camera, FrameSpec, Scene};

fn volslice() -> Command {
    Command::new(env!("CARGO_BIN_EXE_volslice"))
}

fn compare_writes_sheet_and_table_that_match_the_library(backend: &Backend) {
    let ctx = &backend.ctx;
    let backend = backend.name;
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("c.png");
    let table = dir.path().join("c.json");
    let out = volslice()
        .args([
            "compare",
            "--phantom",
            "sphere",
            "--phantom-size",
            "24",
            "--size",
            "40x32",
        ])
        .args(["--sample-distance", "0.5", "--repeats", "1"])
        .args(["--format", "rgba16float"])
        .args(["--azimuth", "30", "--elevation", "20"])
        .arg("--out")
        .arg(&sheet)
        .arg("--table")
        .arg(&table)
        .env("WGPU_BACKEND", backend)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "compare failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = image::open(&sheet).unwrap();
    assert!(
        png.width() >= 5 * 40 && png.height() >= 2 * 32,
        "sheet is {}x{}",
        png.width(),
        png.height()
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&table).unwrap()).unwrap();
    let rows = json["methods"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(names, ["reference", "raycast", "axis", "axis", "view"]);
    let formats: Vec<&str> = rows.iter().map(|r| r["format"].as_str().unwrap()).collect();
    assert_eq!(
        formats,
        [
            "f64",
            "rgba16float",
            "rgba16float",
            "rgba16float",
            "rgba16float"
        ]
    );
    let composites: Vec<Option<&str>> = rows.iter().map(|r| r["composite"].as_str()).collect();
    assert_eq!(
        composites,
        [
            None,
            None,
            Some("hardware"),
            Some("hardware"),
            Some("hardware")
        ],
        "rgba16float blends in hardware everywhere"
    );
    assert_eq!(
        rows[0]["rmse_rgb"].as_f64().unwrap(),
        0.0,
        "the reference against itself"
    );

    // The same scene through the library: the ray caster's reported error must be what a
    // direct computation gives. Both renders are deterministic, so the match is exact up to
    // the JSON's decimal round trip.
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(24).unwrap(), p.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(40, 32).with_sample_distance(0.5);
    let reference = MethodConfig::Reference(Default::default())
        .renderer(None)
        .unwrap()
        .render(&scene, &spec)
        .unwrap();
    // The same options compare's ray-cast column used, --format rgba16float included (the
    // default is rgba32float since the format choice went in).
    let options = MethodConfig::Raycast(RaycastOptions {
        early_termination: volslice::scene::optics::Termination::Off,
        format: volslice::gpu::FormatChoice::Fixed(volslice::gpu::TargetFormat::Rgba16Float),
        ..RaycastOptions::default()
    });
    let ray = options
        .renderer(Some(ctx))
        .unwrap()
        .render(&scene, &spec)
        .unwrap();
    let m = metrics::compare_all(&ray.image, &reference.image).unwrap();
    let reported = rows[1]["rmse_rgb"].as_f64().unwrap();
    assert!(
        (reported - m.rmse_color).abs() <= 1e-12 + 1e-9 * m.rmse_color,
        "reported {reported}, direct {}",
        m.rmse_color
    );
    let reported_max = rows[1]["max_rgb"].as_f64().unwrap();
    assert!((reported_max - m.max_abs_color).abs() <= 1e-12 + 1e-9 * m.max_abs_color);
    for r in rows {
        assert!(r["median_ms"].as_f64().unwrap() > 0.0, "{r}");
    }
}

fn bad_arguments_fail_with_a_clear_message() {
    for (args, needle) in [
        (vec!["compare", "--size", "0x10"], "size"),
        (vec!["compare", "--phantom", "teapot"], "teapot"),
        (vec!["compare", "--table", "x.txt"], ".csv or .json"),
        (
            vec!["compare", "--out", "/tmp/sheet"],
            "--out /tmp/sheet: use a .png file",
        ),
        (vec!["render", "--method", "magic"], "unknown method"),
        (vec!["render", "--out", "x.jpg"], ".png or .exr"),
        (
            vec![
                "render",
                "--volume",
                "/nonexistent/file.nii.gz",
                "--out",
                "x.png",
            ],
            "/nonexistent/file.nii.gz",
        ),
        (
            vec!["render", "--early-termination", "2"],
            "early-termination",
        ),
        (vec!["compare", "--angles", "50..40:3"], "angles"),
        // Negative numbers are values, refused by their flag's own check (issue 37).
        (vec!["render", "--brick-size", "-1"], "--brick-size"),
        (
            vec!["render", "--gpu-memory-budget", "-5"],
            "--gpu-memory-budget",
        ),
        (
            vec!["render", "--slices-per-pass", "-1"],
            "--slices-per-pass",
        ),
        (
            vec!["render", "--distance", "-5", "--size", "8x8"],
            "distance",
        ),
        (
            vec![
                "render",
                "--method",
                "axis",
                "--crossfade",
                "-10",
                "--size",
                "8x8",
            ],
            "crossfade",
        ),
        (
            vec!["compare", "--sample-distance", "-1"],
            "sample-distance",
        ),
    ] {
        let out = volslice().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}

/// The CSV names each row's resolved format and compositing path, and the terminal table
/// shows the format label; at the default (auto) format that is rgba32float, composited in
/// the shader where the device cannot blend it.
fn compare_csv_and_table_name_the_resolved_format(backend: &Backend) {
    // At the default on every backend (shader-composited on GL), and at a fixed format.
    let (backend, ctx) = (backend.name, &backend.ctx);
    for format in ["auto", "rgba16float"] {
        check_csv_and_table(ctx, backend, format);
    }
}

fn check_csv_and_table(ctx: &volslice::gpu::GpuContext, backend: &str, format: &str) {
    let resolved = if format == "auto" {
        volslice::gpu::TargetFormat::Rgba32Float
    } else {
        volslice::gpu::TargetFormat::Rgba16Float
    };
    let composite = resolved.composite_path(ctx).name();
    let label = if composite == "shader" {
        format!("{}/shader", resolved.name())
    } else {
        resolved.name().to_string()
    };
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("c.csv");
    let out = volslice()
        .args(["compare", "--phantom", "sphere", "--phantom-size", "16"])
        .args([
            "--size",
            "24x24",
            "--sample-distance",
            "0.5",
            "--repeats",
            "1",
        ])
        .args(["--format", format])
        .arg("--out")
        .arg(dir.path().join("c.png"))
        .arg("--table")
        .arg(&table)
        .env("WGPU_BACKEND", backend)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{backend}: compare failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(&table).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no {name} column in {header:?}"))
    };
    let (method, fmt, comp) = (col("method"), col("format"), col("composite"));
    // The labels are quoted and may hold commas: split the fields after the label.
    let rows: Vec<Vec<String>> = lines
        .map(|l| {
            let (head, rest) = l.split_once(",\"").unwrap();
            let (label, tail) = rest.split_once("\",").unwrap();
            let mut f = vec![head.to_string(), label.to_string()];
            f.extend(tail.split(',').map(str::to_string));
            assert_eq!(f.len(), header.len(), "{l}");
            f
        })
        .collect();
    let got: Vec<(&str, &str, &str)> = rows
        .iter()
        .map(|r| (r[method].as_str(), r[fmt].as_str(), r[comp].as_str()))
        .collect();
    let f = resolved.name();
    assert_eq!(
        got,
        [
            ("reference", "f64", ""),
            ("raycast", f, ""),
            ("axis", f, composite),
            ("axis", f, composite),
            ("view", f, composite),
        ],
        "{backend}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut table_lines = stdout.lines();
    let head = table_lines.next().unwrap();
    assert!(head.split_whitespace().nth(1) == Some("format"), "{head}");
    let labels: Vec<&str> = table_lines
        .take(5)
        .map(|l| l[23..].split_whitespace().next().unwrap())
        .collect();
    // The ray caster writes each pixel once: no compositing path in its label.
    assert_eq!(labels, ["f64", f, &label, &label, &label], "{stdout}");
}

fn log_heat_map_separates_decades() {
    let s = LogScale::new(-5, -1).unwrap();
    assert_eq!(s.decades(), 4);
    let (small, big) = (s.colour(1e-3), s.colour(1e-1));
    let dist = small
        .iter()
        .zip(big)
        .map(|(a, b)| (f64::from(*a) - f64::from(b)).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(dist > 100.0, "1e-3 {small:?} and 1e-1 {big:?} look alike");
    // Visible, not black: on a linear map with full scale 1e-1 it would be 1% of the ramp.
    let brightness = |c: [u8; 3]| c.iter().map(|v| u32::from(*v)).sum::<u32>();
    assert!(brightness(small) > 200, "1e-3 is dark: {small:?}");
    assert_eq!(small, heat(0.5), "1e-3 is half way up 1e-5..1e-1");
    // Each decade brighter than the one below.
    let ramp: Vec<u32> = (-5..=-1)
        .map(|e| brightness(s.colour(10f32.powi(e))))
        .collect();
    assert!(ramp.windows(2).all(|w| w[0] < w[1]), "{ramp:?}");
    // Below the bottom decade: the bottom colour; above the top, inf and NaN: the top; 0: black.
    assert_eq!(s.colour(1e-9), heat(0.0));
    assert_eq!(s.colour(1e-5), heat(0.0));
    assert_eq!(s.colour(0.5), heat(1.0));
    assert_eq!(s.colour(f32::INFINITY), heat(1.0));
    assert_eq!(s.colour(f32::NAN), heat(1.0));
    assert_eq!(s.colour(0.0), [0, 0, 0]);
    assert_eq!(s.position(0.0), None);

    assert_eq!(LogScale::decades_up_to(0.03, 4), s);
    assert_eq!(
        LogScale::decades_up_to(0.5, 4),
        LogScale::new(-4, 0).unwrap()
    );
    assert_eq!(
        LogScale::decades_up_to(2e-7, 2),
        LogScale::new(-8, -6).unwrap()
    );
    assert_eq!(LogScale::decades_up_to(0.0, 4).decades(), 4);
    assert_eq!(LogScale::decades_up_to(f64::NAN, 4).decades(), 4);
    assert!(LogScale::new(-1, -1).is_none());
    assert!(LogScale::new(-1, -5).is_none());

    let mut c = Canvas::new(4, 1, [9, 9, 9]);
    c.paste_heat(&[0.0, 1e-5, 1e-3, 1e-1], 4, 0, 0, s);
    assert_eq!(
        [c.get(0, 0), c.get(1, 0), c.get(2, 0), c.get(3, 0)],
        [[0, 0, 0], heat(0.0), heat(0.5), heat(1.0)]
    );
}

fn colour_bar_draws_the_ramp_and_labels_every_decade() {
    let bg = [24, 24, 28];
    let white = [230, 230, 230];
    let s = LogScale::new(-5, -1).unwrap();
    let (x, y, w, h) = (40i64, 20i64, 241u32, 10u32);
    let mut c = Canvas::new(320, 60, bg);
    c.colour_bar(x, y, w, h, s, "err");
    assert_eq!(c.get(x as u32, y as u32 + 5), heat(0.0));
    assert_eq!(c.get(x as u32 + w / 2, y as u32 + 5), heat(0.5));
    assert_eq!(c.get(x as u32 + w - 1, y as u32 + 5), heat(1.0));
    // A tick and a label centred under each decade, as `Canvas::text` draws it.
    for (k, e) in (-5..=-1).enumerate() {
        let tx = x + (i64::from(w) - 1) * k as i64 / 4;
        assert_eq!(c.get(tx as u32, y as u32 + h + 1), white, "tick {e}");
        let t = LogScale::label(e);
        assert_eq!(t, format!("1e{e}"));
        let tw = i64::from(Canvas::text_width(&t, 1));
        let mut want = Canvas::new(320, 60, bg);
        want.text(tx - tw / 2, y + i64::from(h) + 5, &t, 1, white);
        let mut lit = 0;
        for j in 0..8 {
            for i in 0..tw {
                let (px, py) = ((tx - tw / 2 + i) as u32, (y + i64::from(h) + 5) as u32 + j);
                assert_eq!(c.get(px, py), want.get(px, py), "label {t} at ({px}, {py})");
                lit += u32::from(want.get(px, py) == white);
            }
        }
        assert!(lit > 10, "label {t} drew nothing");
    }

    // Too narrow for five labels: the two ends still show, the middle one does not.
    let mut c = Canvas::new(320, 60, bg);
    c.colour_bar(x, y, 61, h, s, "err");
    let label_row = |c: &Canvas, from: i64, to: i64| {
        (from..to)
            .any(|i| (0..8).any(|j| c.get(i as u32, (y + i64::from(h) + 5 + j) as u32) == white))
    };
    assert!(label_row(&c, x - 16, x + 16), "no 1e-5 label");
    assert!(label_row(&c, x + 60 - 16, x + 60 + 16), "no 1e-1 label");
    assert!(
        !label_row(&c, x + 30 - 3, x + 30 + 3),
        "labels crowd the middle"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(compare_writes_sheet_and_table_that_match_the_library),
        cpu!(bad_arguments_fail_with_a_clear_message),
        gpu!(compare_csv_and_table_name_the_resolved_format),
        cpu!(log_heat_map_separates_decades),
        cpu!(colour_bar_draws_the_ramp_and_labels_every_decade),
    ]
}
