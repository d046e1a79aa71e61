//! `volslice compare` end to end: outputs exist, the reported numbers match a direct
//! computation through the library, bad arguments fail with a clear message.

mod common;

use std::process::Command;

use volslice::methods::{self, MethodOptions};
use volslice::phantom::Phantom;
use volslice::{metrics, Camera, FrameSpec, Method, Scene};

fn volslice() -> Command {
    Command::new(env!("CARGO_BIN_EXE_volslice"))
}

#[test]
fn compare_writes_sheet_and_table_that_match_the_library() {
    let test = "compare_writes_sheet_and_table_that_match_the_library";
    let Some(ctx) = common::context(test, "vulkan", wgpu::Backends::VULKAN)
        .or_else(|| common::context(test, "gl", wgpu::Backends::GL))
    else {
        return;
    };
    let backend = format!("{:?}", ctx.info().backend).to_lowercase();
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
        .args([
            "--sample-distance",
            "0.5",
            "--repeats",
            "1",
            "--format",
            "rgba16float",
        ])
        .args(["--azimuth", "30", "--elevation", "20"])
        .arg("--out")
        .arg(&sheet)
        .arg("--table")
        .arg(&table)
        .env("WGPU_BACKEND", &backend)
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
    let reference = methods::create(Method::Reference, None, &MethodOptions::default())
        .unwrap()
        .render(&scene, &spec)
        .unwrap();
    // The same options compare's ray-cast column used, --format rgba16float included (the
    // default is rgba32float since the format choice went in).
    let options = MethodOptions {
        early_termination: None,
        format: volslice::gpu::FormatChoice::Fixed(volslice::gpu::TargetFormat::Rgba16Float),
        ..MethodOptions::default()
    };
    let ray = methods::create(Method::Raycast, Some(&ctx), &options)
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

#[test]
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
    ] {
        let out = volslice().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}
