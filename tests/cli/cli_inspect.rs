//! `volslice inspect FILE [--json]`: the keys docs/CONVENTIONS.md documents, with values computed here from
//! the file the test writes, and `--view` on the command line.

use crate::common::harness::{cpu, gpu, Backend, Test};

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
    // Key order is serde_json's map order (insertion order once a dependency enables
    // `preserve_order`, as zarrs does): compare as a set.
    let mut names: Vec<&str> = formats.keys().map(String::as_str).collect();
    names.sort_unstable();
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

/// A 24^3 u8 NRRD label map: 0 background, a block of label 4 and a block of label 7
/// touching it, as a segmentation tool writes one.
fn write_label_nrrd(dir: &std::path::Path, name: &str, header: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    let mut bytes = format!(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 24 24 24\nendian: little\n\
encoding: raw\nspacings: 1 1 1\n{header}\n"
    )
    .into_bytes();
    for k in 0..24 {
        for j in 0..24 {
            for i in 0..24 {
                let inside = (4..20).contains(&j) && (4..20).contains(&k);
                bytes.push(match i {
                    4..=11 if inside => 4,
                    12..=19 if inside => 7,
                    _ => 0,
                });
            }
        }
    }
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A label map is taken for one by default: `inspect` says so and lists its labels with their
/// voxel counts, `render` colours them (two distinct colours, the background hidden) on every
/// method; `--labels off` reads it as a scalar volume; a table file recolours it, and bad
/// tables and label flags are refused by name.
fn label_maps_are_detected_listed_and_coloured(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let path = write_label_nrrd(dir.path(), "labels.nrrd", "");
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
    assert_eq!(j["label_map"], true);
    assert_eq!(j["default_transfer_function"], "labels");
    assert_eq!(
        j["labels"],
        serde_json::json!([
            {"value": 0, "voxels": 24 * 24 * 24 - 2 * 8 * 16 * 16, "name": null},
            {"value": 4, "voxels": 8 * 16 * 16, "name": null},
            {"value": 7, "voxels": 8 * 16 * 16, "name": null},
        ])
    );
    let text = volslice()
        .args(["inspect", "--no-gpu"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("label map    yes") && text.contains("categorical"),
        "{text}"
    );
    let render = |extra: &[&str], method: &str| {
        let png = dir.path().join(format!("{}-{method}.png", backend.name));
        let out = volslice()
            .args([
                "render",
                "--method",
                method,
                "--size",
                "32x32",
                "--azimuth",
                "0",
            ])
            .args(["--elevation", "0", "--volume"])
            .arg(&path)
            .args(extra)
            .arg("--out")
            .arg(&png)
            .env("WGPU_BACKEND", backend.name)
            .output()
            .unwrap();
        (out, png)
    };
    for method in ["reference", "raycast", "axis", "view"] {
        let (out, png) = render(&[], method);
        assert!(
            out.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let img = image::open(&png).unwrap().to_rgba8();
        // Looking down -z at x: the left half label 4, the right half label 7.
        let left = img.get_pixel(12, 16).0;
        let right = img.get_pixel(20, 16).0;
        let corner = img.get_pixel(1, 1).0;
        assert!(
            left[3] > 100 && right[3] > 100,
            "{method}: {left:?} {right:?}"
        );
        assert_ne!(left[..3], right[..3], "{method}: one colour for two labels");
        assert!(
            corner[3] < 5 || corner[..3] == img.get_pixel(0, 0).0[..3],
            "{method}: {corner:?}"
        );
    }
    let table = dir.path().join("t.csv");
    std::fs::write(
        &table,
        "value,name,r,g,b,a\n4,left,1,0,0,1\n7,right,0,0,1,1\n",
    )
    .unwrap();
    let (out, png) = render(&["--labels-table", table.to_str().unwrap()], "raycast");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap().to_rgba8();
    let (l, r) = (img.get_pixel(12, 16).0, img.get_pixel(20, 16).0);
    assert!(
        l[0] > 200 && l[2] < 30 && r[2] > 200 && r[0] < 30,
        "{l:?} {r:?}"
    );
    for (flags, word) in [
        (
            vec!["--labels-table", "/nonexistent/t.csv"],
            "/nonexistent/t.csv",
        ),
        (
            vec!["--labels", "off", "--labels-table", table.to_str().unwrap()],
            "label map",
        ),
        (vec!["--mode", "mip"], "composite"),
        (vec!["--classification", "pre"], "post-classified"),
    ] {
        let (out, _) = render(&flags, "raycast");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flags:?} was accepted");
        assert!(err.contains(word), "{flags:?}: {err}");
        assert!(!err.contains("panicked"), "{flags:?}: {err}");
    }
    std::fs::write(&table, "value,name,r,g,b,a\n4,left,2,0,0,1\n").unwrap();
    let (out, _) = render(&["--labels-table", table.to_str().unwrap()], "raycast");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("labels-table"),
        "{err}"
    );

    // A 3D Slicer segmentation names and colours its segments in its header.
    let seg = write_label_nrrd(
        dir.path(),
        "head.seg.nrrd",
        "Segment0_ID:=Segment_1\nSegment0_Name:=left\nSegment0_Color:=1 0 0\n\
         Segment0_LabelValue:=4\nSegment0_Layer:=0\nSegment1_Name:=right\n\
         Segment1_Color:=0 0 1\nSegment1_LabelValue:=7\nSegment1_Layer:=0\n",
    );
    let out = volslice()
        .args(["inspect", "--json", "--no-gpu"])
        .arg(&seg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["label_map"], true);
    assert_eq!(j["labels"][1]["name"], "left");
    assert_eq!(j["labels"][2]["name"], "right");
    let png = dir.path().join(format!("{}-seg.png", backend.name));
    let out = volslice()
        .args([
            "render",
            "--method",
            "view",
            "--size",
            "32x32",
            "--azimuth",
            "0",
        ])
        .args(["--elevation", "0", "--volume"])
        .arg(&seg)
        .arg("--out")
        .arg(&png)
        .env("WGPU_BACKEND", backend.name)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap().to_rgba8();
    let (l, r) = (img.get_pixel(12, 16).0, img.get_pixel(20, 16).0);
    assert!(
        l[0] > 100 && l[2] < 30 && r[2] > 100 && r[0] < 30,
        "{l:?} {r:?}"
    );

    // The segmentation as an overlay over a faint grey image (the same grid read as a
    // scalar volume), on every method: its header's colours, left red and right blue.
    let tf = dir.path().join("faint.json");
    std::fs::write(
        &tf,
        r#"{"points": [[0, 0.5, 0.5, 0.5, 0.0], [7, 0.5, 0.5, 0.5, 0.02]]}"#,
    )
    .unwrap();
    let overlay = |method: &str, extra: &[&str]| {
        let png = dir
            .path()
            .join(format!("{}-overlay-{method}.png", backend.name));
        let out = volslice()
            .args(["render", "--method", method, "--size", "32x32"])
            .args(["--azimuth", "0", "--elevation", "0", "--labels", "off"])
            .arg("--volume")
            .arg(&seg)
            .arg("--tf")
            .arg(&tf)
            .arg("--overlay")
            .arg(&seg)
            .args(extra)
            .arg("--out")
            .arg(&png)
            .env("WGPU_BACKEND", backend.name)
            .output()
            .unwrap();
        (out, png)
    };
    for method in ["reference", "raycast", "axis", "view"] {
        let (out, png) = overlay(method, &[]);
        assert!(
            out.status.success(),
            "overlay {method}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let img = image::open(&png).unwrap().to_rgba8();
        let (l, r) = (img.get_pixel(12, 16).0, img.get_pixel(20, 16).0);
        assert!(
            l[0] > 100 && l[2] < 60 && r[2] > 100 && r[0] < 60,
            "overlay {method}: {l:?} {r:?}"
        );
    }
    for (flags, word) in [
        (vec!["--mode", "mip"], "composite"),
        (vec!["--classification", "pre"], "post-classified"),
        (
            vec!["--overlay-table", "/nonexistent/o.csv"],
            "/nonexistent/o.csv",
        ),
    ] {
        let (out, _) = overlay("raycast", &flags);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "overlay {flags:?} was accepted");
        assert!(err.contains(word), "overlay {flags:?}: {err}");
        assert!(!err.contains("panicked"), "overlay {flags:?}: {err}");
    }
}

/// The label-map phantom renders in distinct colours by default (taken for a label map,
/// the background hidden), and written to a file, `inspect --json` lists its labels.
fn label_map_phantom_is_coloured_and_listed(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("phantom.png");
    let out = volslice()
        .args(["render", "--phantom", "label-map", "--phantom-size", "64"])
        .args(["--method", "raycast", "--size", "96x96", "--out"])
        .arg(&png)
        .env("WGPU_BACKEND", backend.name)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap().to_rgba8();
    // Distinct hues among the well-covered pixels (quantised, so that blending is one hue).
    let mut hues = std::collections::BTreeSet::new();
    for p in img.pixels().filter(|p| p.0[3] > 200) {
        let [r, g, b, _] = p.0;
        let m = r.max(g).max(b).max(1) as u32;
        hues.insert([r, g, b].map(|c| (c as u32 * 4 / (m + 1)) as u8));
    }
    assert!(
        hues.len() >= 4,
        "only {} distinct colours: {hues:?}",
        hues.len()
    );

    let v = volslice::scene::phantom::Phantom::LabelMap
        .volume(64)
        .unwrap();
    let d = v.dims();
    let mut bytes = format!(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: {} {} {}\nencoding: raw\nspacings: 1 1 1.5\n\n",
        d[0], d[1], d[2]
    )
    .into_bytes();
    bytes.extend((0..v.voxel_count()).map(|i| v.data().get(i) as u8));
    let path = dir.path().join("phantom.nrrd");
    std::fs::write(&path, bytes).unwrap();
    let out = volslice()
        .args(["inspect", "--json", "--no-gpu"])
        .arg(&path)
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["label_map"], true, "{j}");
    let values: Vec<i64> = j["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["value"].as_i64().unwrap())
        .collect();
    assert_eq!(values, (0..=6).collect::<Vec<_>>());
}

/// `volslice convert` writes a multiscale OME-Zarr that `render` reads at any level; a level
/// past the store's and an existing output are refused by name.
fn convert_writes_an_ome_zarr_that_renders() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_label_nrrd(dir.path(), "labels.nrrd", "");
    let out = dir.path().join("labels.ome.zarr");
    let run = |args: &[&std::ffi::OsStr]| volslice().args(args).output().unwrap();
    let o = run(&[
        "convert".as_ref(),
        input.as_os_str(),
        out.as_os_str(),
        "--chunk".as_ref(),
        "8".as_ref(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // 24^3 in chunks of 8: levels of 24, 12 and 6 voxels a side; a label map.
    assert!(
        stdout.contains("level 2: [6, 6, 6]") && stdout.contains("label map"),
        "{stdout}"
    );
    let o = run(&[
        "inspect".as_ref(),
        "--json".as_ref(),
        "--no-gpu".as_ref(),
        out.as_os_str(),
    ]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["ome_zarr"]["version"], "0.5", "{j}");
    assert_eq!(j["ome_zarr"]["levels"].as_array().unwrap().len(), 3);
    assert_eq!(
        j["ome_zarr"]["levels"][2]["scale"],
        serde_json::json!([4.0, 4.0, 4.0])
    );
    assert_eq!(j["dims"], serde_json::json!([24, 24, 24]));
    for level in ["0", "2"] {
        let png = dir.path().join(format!("l{level}.png"));
        let o = run(&[
            "render".as_ref(),
            "--volume".as_ref(),
            out.as_os_str(),
            "--level".as_ref(),
            level.as_ref(),
            "--method".as_ref(),
            "reference".as_ref(),
            "--size".as_ref(),
            "16x16".as_ref(),
            "--out".as_ref(),
            png.as_os_str(),
        ]);
        assert!(
            o.status.success(),
            "level {level}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for (args, word) in [
        (
            vec![
                "render".as_ref(),
                "--volume".as_ref(),
                out.as_os_str(),
                "--level".as_ref(),
                "9".as_ref(),
            ],
            "level 9",
        ),
        (
            vec!["convert".as_ref(), input.as_os_str(), out.as_os_str()],
            "already exists",
        ),
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(word), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// `render` reads an OME-Zarr store without `--level` by level of detail: the level whose
/// voxel spans at most `--lod-error` pixels (`--stats` says which, and its window), a zoomed
/// view only its window, `--cpu-memory-budget` a coarser level where a finer one does not
/// fit, and bad values are refused by name.
fn render_reads_ome_zarr_by_level_of_detail() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_label_nrrd(dir.path(), "labels.nrrd", "");
    let out = dir.path().join("labels.ome.zarr");
    let run = |args: &[&str]| {
        volslice()
            .args(["render", "--volume"])
            .arg(&out)
            .args(["--method", "reference", "--out"])
            .arg(dir.path().join("x.png"))
            .arg("--stats")
            .arg(dir.path().join("x.json"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = volslice()
        .arg("convert")
        .arg(&input)
        .arg(&out)
        .args(["--chunk", "8"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lod = |args: &[&str]| -> serde_json::Value {
        let o = run(args);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let j: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("x.json")).unwrap()).unwrap();
        j["lod"].clone()
    };
    // Levels of 24, 12 and 6 voxels; the fitted box's diagonal spans the 16 px image: a
    // pixel covers 2.6 voxels of level 0, so level 1's voxel spans 0.77 px.
    let j = lod(&["--size", "16x16"]);
    assert_eq!(
        (j["level"].as_u64(), j["levels"].as_u64()),
        (Some(1), Some(3)),
        "{j}"
    );
    assert!(
        (j["voxel_px"].as_f64().unwrap() - 0.770).abs() < 0.01,
        "{j}"
    );
    assert_eq!(lod(&["--size", "16x16", "--lod-error", "0"])["level"], 0);
    assert_eq!(lod(&["--size", "16x16", "--lod-error", "4"])["level"], 2);
    // Zoomed in head-on (perspective from 20 voxels of the face): level 0, a window of it.
    let j = lod(&[
        "--size",
        "16x16",
        "--projection",
        "perspective",
        "--fov",
        "20",
        "--view",
        "axes",
        "--distance",
        "20",
    ]);
    assert_eq!(j["level"], 0, "{j}");
    let w = &j["window"];
    let side = w["hi"][0].as_u64().unwrap() - w["lo"][0].as_u64().unwrap();
    assert!(side < 24 && w["hi"][2].as_u64() == Some(24), "{j}");
    // A budget too small for a level is the library's test (tests/rendering/lod.rs): every
    // level here fits in the least budget the flag takes (1 MiB).
    for (args, word) in [
        (vec!["--lod-error", "nan"], "lod-error"),
        (vec!["--lod-error", "-1"], "lod-error"),
        (vec!["--cpu-memory-budget", "0"], "--cpu-memory-budget 0"),
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(word), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// `render --lod-levels`: a perspective view with depth of a 3-level store is drawn as parts
/// from two levels (`mixed`; `--stats` lists them), from one (`one`), and at the default
/// (`auto`) with an ample budget from one; a bad value is refused by name.
fn render_draws_parts_from_several_levels(backend: &Backend) {
    let dir = tempfile::tempdir().unwrap();
    let (raw, store) = (
        dir.path().join("ball.raw"),
        dir.path().join("ball.ome.zarr"),
    );
    let n = 128u32;
    let mut bytes = Vec::with_capacity((n * n * n * 2) as usize);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let p = [x, y, z].map(|v| (f64::from(v) + 0.5) / f64::from(n) - 0.5);
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                let v = if r < 0.45 {
                    (20000.0 + 10000.0 * (p[0] * 20.0).sin() * (p[1] * 15.0).cos()) as u16
                } else {
                    0
                };
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(&raw, bytes).unwrap();
    let o = volslice()
        .arg("convert")
        .arg(&raw)
        .arg(&store)
        .args([
            "--raw",
            "128x128x128:u16:1x1x1",
            "--chunk",
            "32",
            "--levels",
            "3",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let render = |extra: &[&str]| {
        let stats = dir.path().join("x.json");
        let o = volslice()
            .env("WGPU_BACKEND", backend.name)
            .args(["render", "--volume"])
            .arg(&store)
            .args([
                "--projection",
                "perspective",
                "--fov",
                "60",
                "--distance",
                "150",
            ])
            .args([
                "--azimuth",
                "30",
                "--elevation",
                "20",
                "--size",
                "64x64",
                "--out",
            ])
            .arg(dir.path().join("x.png"))
            .arg("--stats")
            .arg(&stats)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let json = o.status.success().then(|| {
            serde_json::from_slice::<serde_json::Value>(&std::fs::read(&stats).unwrap()).unwrap()
        });
        (json, err)
    };
    let (j, err) = render(&["--lod-levels", "mixed"]);
    let j = j.unwrap_or_else(|| panic!("{err}"));
    let parts = j["levels"]["parts"]
        .as_array()
        .unwrap_or_else(|| panic!("{j}"));
    let levels: Vec<u64> = parts.iter().map(|p| p["level"].as_u64().unwrap()).collect();
    assert!(
        levels.len() >= 2 && levels.contains(&0) && levels.contains(&1),
        "{levels:?}"
    );
    assert!(err.contains("levels: "), "{err}");
    assert_eq!(j["lod"]["level"], 0, "{j}");
    for (extra, what) in [(&["--lod-levels", "one"][..], "one"), (&[][..], "auto")] {
        let (j, err) = render(extra);
        let j = j.unwrap_or_else(|| panic!("{what}: {err}"));
        assert!(j["levels"].is_null(), "{what}: {j}");
        assert_eq!(j["lod"]["level"], 0, "{what}: {j}");
    }
    let (j, err) = render(&["--lod-levels", "some"]);
    assert!(j.is_none() && err.contains("--lod-levels"), "{err}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(convert_writes_an_ome_zarr_that_renders),
        cpu!(render_reads_ome_zarr_by_level_of_detail),
        gpu!(render_draws_parts_from_several_levels),
        gpu!(label_map_phantom_is_coloured_and_listed),
        gpu!(label_maps_are_detected_listed_and_coloured),
        cpu!(inspect_json_has_the_documented_keys),
        cpu!(inspect_and_view_errors_name_the_problem),
    ]
}
