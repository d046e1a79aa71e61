//! `volslice inspect FILE [--json]`: the keys docs/CONVENTIONS.md documents, with values computed here from
//! the file the test writes, and `--view` on the command line.

use crate::common::harness::{cpu, Test};

use std::process::Command;

fn volslice() -> Command {
    Command::new(env!("CARGO_BIN_EXE_volslice"))
}

/// A 4 x 3 x 2 u16 NRRD in LPS with oblique-free but permuted, scaled axes and an origin.
fn write_nrrd() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("volslice-cli-inspect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("lps.nrrd");
    let mut bytes = b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\n\
encoding: raw\nspace: left-posterior-superior\n\
space directions: (0,0.5,0) (2,0,0) (0,0,-3)\nspace origin: (10,20,30)\n\n"
        .to_vec();
    // Values 0, 10, 20, ..., 230 in file order.
    for i in 0..24u16 {
        bytes.extend_from_slice(&(i * 10).to_le_bytes());
    }
    std::fs::write(&path, bytes).unwrap();
    path
}

fn inspect_json_has_the_documented_keys() {
    let path = write_nrrd();
    let out = volslice()
        .args(["inspect", "--json", "--no-gpu"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["dims"], serde_json::json!([4, 3, 2]));
    assert_eq!(j["spacing"], serde_json::json!([0.5, 2.0, 3.0]));
    assert_eq!(j["scalar_type"], "u16");
    assert_eq!(j["value_range"], serde_json::json!([0.0, 230.0]));
    assert_eq!(j["frame"], "RAS");
    assert_eq!(j["oriented"], true);
    // i along LPS +y (posterior: RAS -y), j along LPS +x (left: RAS -x), k along -z (inferior).
    assert_eq!(j["orientation"], "PLI");
    // Rows of world_from_voxel: LPS (x, y) negated into RAS, the spacing in the columns.
    let expected = [
        [0.0, -2.0, 0.0, -10.0],
        [-0.5, 0.0, 0.0, -20.0],
        [0.0, 0.0, -3.0, 30.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let m = &j["world_from_voxel"];
    for (r, row) in expected.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            let got = m[r][c].as_f64().unwrap();
            assert!(
                (got - x).abs() < 1e-12,
                "world_from_voxel[{r}][{c}] = {got}, not {x}"
            );
        }
    }
    // 24 values 0..230: exact order statistics.
    assert_eq!(j["histogram"]["exact"], true);
    assert_eq!(j["histogram"]["percentiles"]["50"], 110.0);
    assert_eq!(j["histogram"]["percentiles"]["100"], 230.0);
    assert_eq!(j["default_transfer_function"], "mri");
    // u16 values spanning 230 codes: r8 holds them exactly, as r16 and f32 do; f16 is listed
    // as the format every adapter filters.
    let formats = j["gpu_memory"]["formats"].as_object().unwrap();
    let names: Vec<&str> = formats.keys().map(String::as_str).collect();
    assert_eq!(names, ["f16", "f32", "r16", "r8"]);
    for (name, format) in volslice::gpu::VolumeFormat::ALL.map(|f| (f.name(), f)) {
        for m in [
            volslice::Method::Raycast,
            volslice::Method::ViewAligned,
            volslice::Method::AxisAligned,
        ] {
            let e = volslice::methods::estimate_bytes([4, 3, 2], format, m);
            assert_eq!(formats[name][m.name()]["total"], e.total(), "{name} {m:?}");
            assert_eq!(formats[name][m.name()]["peak"], e.peak, "{name} {m:?}");
        }
    }
    assert!(j["gpu_memory"]["auto_format"].is_null());

    let text = volslice().arg("inspect").arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("PLI in RAS+") && text.contains("4 x 3 x 2"),
        "{text}"
    );
}

fn inspect_and_view_errors_name_the_problem() {
    let out = volslice()
        .args(["inspect", "/nonexistent/head.nii.gz"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("head.nii.gz"), "{err}");
    let out = volslice()
        .args([
            "render",
            "--method",
            "reference",
            "--view",
            "front",
            "--size",
            "4x4",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("front") && err.contains("anterior, posterior"),
        "{err}"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(inspect_json_has_the_documented_keys),
        cpu!(inspect_and_view_errors_name_the_problem),
    ]
}
