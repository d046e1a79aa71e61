//! `mpirun -np N volslice render --distributed` (feature `mpi`): the image composited from N
//! ranks equals the single-process image of the same scene within 1e-5 per channel
//! (rgba32float) for every GPU method, at orthographic, perspective and inside-the-volume
//! cameras, for 1 to 4 ranks; with early termination on, within its bound; and a rank that
//! fails makes every rank stop with a message naming it, never a hang. Ignored (visibly)
//! where `mpirun` is missing.

mod common;

use common::harness::{self, gpu, note, Backend};

use std::path::Path;
use std::process::{Command, Output};

use volslice::measure::metrics::compare_all;
use volslice::scene::phantom::Phantom;
use volslice::Image;

/// The bound of the issue: the ranks take the single process's samples in its order; the
/// composite is associated differently (partial images joined by "over"), and the ranks draw
/// their parts through bricks where one process uses one texture (measured up to 6.8e-6 in
/// tests/rendering/bricking.rs): f32 rounding.
const DISTRIBUTED_MAX: f64 = 1e-5;

/// A hang fails the test instead of stalling CI.
const TIMEOUT_S: &str = "180";

const N: u32 = 48;

fn mpirun_available() -> bool {
    Command::new("mpirun")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// `mpirun -np ranks volslice render --distributed args`, or the plain `volslice render args`
/// for `ranks` 0, on backend `backend`, with `env` set for every rank.
fn run(ranks: u32, backend: &str, args: &[String], env: &[(&str, &str)]) -> Output {
    let exe = env!("CARGO_BIN_EXE_volslice");
    let mut cmd = Command::new("timeout");
    cmd.arg(TIMEOUT_S);
    if ranks > 0 {
        // --tag-output: mpirun forwards each rank's lines whole, prefixed with its rank.
        cmd.args([
            "mpirun",
            "--oversubscribe",
            "--tag-output",
            "-np",
            &ranks.to_string(),
        ]);
        for (k, _) in env.iter().chain(&[("WGPU_BACKEND", "")]) {
            cmd.args(["-x", k]);
        }
        cmd.args([exe, "render", "--distributed"]);
    } else {
        cmd.args([exe, "render"]);
    }
    cmd.args(args)
        .env("WGPU_BACKEND", backend)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("timeout and mpirun run")
}

fn rendered(out: &Output, path: &Path, what: &str) -> Image {
    assert!(
        out.status.success(),
        "{what} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    volslice::io::output::read_exr(path).unwrap()
}

/// The largest difference of any channel (as tests/rendering/bricking.rs measures it).
fn max_diff(a: &Image, b: &Image) -> f64 {
    let m = compare_all(a, b).unwrap();
    m.max_abs_color.max(m.max_abs_alpha)
}

/// The scene's flags: the CT phantom, 48x48, rgba32float, a camera.
fn scene_args(method: &str, camera: &[&str], extra: &[&str], out: &Path) -> Vec<String> {
    let mut a: Vec<String> = [
        "--phantom",
        "ct",
        "--phantom-size",
        &N.to_string(),
        "--size",
        "48x48",
        "--format",
        "rgba32float",
        "--method",
        method,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.extend(camera.iter().chain(extra).map(|s| s.to_string()));
    a.push("--out".into());
    a.push(out.display().to_string());
    a
}

fn cameras() -> Vec<(&'static str, Vec<String>)> {
    let inside = format!("{}", 0.3 * Phantom::Ct.volume(N).unwrap().bounding_radius());
    vec![
        ("orthographic", vec![]),
        (
            "perspective",
            vec!["--projection".into(), "perspective".into()],
        ),
        (
            "inside",
            vec![
                "--projection".into(),
                "perspective".into(),
                "--fov".into(),
                "70".into(),
                "--distance".into(),
                inside,
            ],
        ),
    ]
}

fn require_mpirun() {
    if !mpirun_available() {
        harness::ignore("mpirun not found (apt-get install openmpi-bin libopenmpi-dev)");
    }
}

fn distributed_equals_single_process(b: &Backend) {
    require_mpirun();
    let dir = tempfile::tempdir().unwrap();
    let mut worst = 0f64;
    let mut failures = Vec::new();
    for method in ["raycast", "view", "axis"] {
        for (view, camera) in cameras() {
            let camera: Vec<&str> = camera.iter().map(String::as_str).collect();
            let extra = ["--early-termination", "off", "--brick-size", "16"];
            let single = dir.path().join("single.exr");
            let one = rendered(
                &run(
                    0,
                    b.name,
                    &scene_args(method, &camera, &extra[..2], &single),
                    &[],
                ),
                &single,
                "the single process",
            );
            let mut line = format!("{}: {method} {view}:", b.name);
            for ranks in 1..=4 {
                let path = dir.path().join(format!("d{ranks}.exr"));
                let image = rendered(
                    &run(
                        ranks,
                        b.name,
                        &scene_args(method, &camera, &extra, &path),
                        &[],
                    ),
                    &path,
                    &format!("{ranks} ranks"),
                );
                let d = max_diff(&one, &image);
                worst = worst.max(d);
                line += &format!(" {ranks} ranks {d:.1e}");
                if d > DISTRIBUTED_MAX {
                    failures.push(format!("{method} {view} {ranks} ranks: {d:.2e}"));
                }
            }
            note!("{line}");
        }
    }
    note!(
        "{}: every method, 3 cameras, 1-4 ranks: max {worst:.2e} (bound {DISTRIBUTED_MAX:.0e})",
        b.name
    );
    assert!(failures.is_empty(), "{failures:#?}");
}

fn early_termination_stays_within_its_bound(b: &Backend) {
    require_mpirun();
    let dir = tempfile::tempdir().unwrap();
    // Each rank stops at T = 0.999 on its own part's opacity: the image errs from the
    // unterminated one by at most (1 - T) (1 + (1 - T) + ...) per channel, the single process
    // by at most 1 - T, so the two differ by at most about 2 (1 - T).
    let bound = 2.0 * (1.0 - 0.999) * 1.01;
    for method in ["raycast", "view", "axis"] {
        let single = dir.path().join("single.exr");
        let path = dir.path().join("d.exr");
        let one = rendered(
            &run(0, b.name, &scene_args(method, &[], &[], &single), &[]),
            &single,
            "the single process",
        );
        let image = rendered(
            &run(
                3,
                b.name,
                &scene_args(method, &[], &["--brick-size", "16"], &path),
                &[],
            ),
            &path,
            "3 ranks",
        );
        let d = max_diff(&one, &image);
        note!(
            "{}: {method}, early termination 0.999, 3 ranks: {d:.2e} (bound {bound:.1e})",
            b.name
        );
        assert!(d <= bound, "{method}: {d:.2e}");
    }
}

fn a_failing_rank_stops_every_rank(b: &Backend) {
    require_mpirun();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.exr");
    for (ranks, fault, failed) in [(4, "2:read", "rank 2 of 4"), (3, "1:render", "rank 1 of 3")] {
        let out = run(
            ranks,
            b.name,
            &scene_args("raycast", &[], &["--brick-size", "16"], &path),
            &[("VOLSLICE_FAULT", fault)],
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{fault}: exit {}", out.status);
        assert_ne!(
            out.status.code(),
            Some(124),
            "{fault}: timed out (a hang):\n{stderr}"
        );
        for r in 0..ranks {
            let line = stderr
                .lines()
                .find(|l| l.contains(&format!("rank {r} of {ranks} stops")))
                .unwrap_or_else(|| panic!("{fault}: rank {r} said nothing:\n{stderr}"));
            assert!(
                line.contains(failed) && line.contains("injected"),
                "{fault}: rank {r}: {line}"
            );
        }
        note!(
            "{}: {fault}: every rank of {ranks} stopped: {}",
            b.name,
            stderr
                .lines()
                .find(|l| l.contains("rank 0 of"))
                .unwrap_or("")
        );
    }
    // A file no rank can open: each names itself.
    let mut args = scene_args("raycast", &[], &[], &path);
    let at = args.iter().position(|a| a == "--phantom").unwrap();
    args.splice(
        at..at + 4,
        ["--volume".to_string(), "/nonexistent/head.nii".to_string()],
    );
    let out = run(2, b.name, &args, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && out.status.code() != Some(124),
        "{stderr}"
    );
    for r in 0..2 {
        assert!(
            stderr.contains(&format!("rank {r} of 2 stops"))
                && stderr.contains("/nonexistent/head.nii"),
            "rank {r}:\n{stderr}"
        );
    }
    // What a part does not draw yet is refused by name, not dropped.
    for (extra, word) in [
        (&["--mode", "mip"][..], "--mode mip"),
        (&["--clip", "0,0,1,0"][..], "--clip"),
        (&["--crop", "0:8,:,:"][..], "--crop"),
    ] {
        let out = run(2, b.name, &scene_args("raycast", &[], extra, &path), &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && out.status.code() != Some(124),
            "{extra:?}: {stderr}"
        );
        assert!(
            stderr.contains("rank 0 of 2 stops") && stderr.contains(word),
            "{extra:?}:\n{stderr}"
        );
    }
}

/// A u16 raw volume of 32x32x96 voxels (a blob, so that the default transfer function has
/// something to show) and its `--raw` spec.
fn raw_volume(dir: &Path) -> (std::path::PathBuf, String, Vec<u8>) {
    let dims = [32u32, 32, 96];
    let mut bytes = Vec::new();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let d = ((f64::from(i) - 15.5).powi(2)
                    + (f64::from(j) - 15.5).powi(2)
                    + ((f64::from(k) - 47.5) / 3.0).powi(2))
                .sqrt();
                let v = (3000.0 - 180.0 * d).max(0.0) as u16 + (i + 2 * j + 3 * k) as u16;
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let path = dir.join("blob.raw");
    std::fs::write(&path, &bytes).unwrap();
    (path, "32x32x96:u16:1x1x0.5".to_string(), bytes)
}

/// The scene's flags for a raw file (its default transfer function: from the whole volume's
/// histogram on every rank, as one process chooses it).
fn raw_args(path: &Path, spec: &str, method: &str, out: &Path) -> Vec<String> {
    [
        "--volume",
        &path.display().to_string(),
        "--raw",
        spec,
        "--size",
        "40x40",
        "--format",
        "rgba32float",
        "--early-termination",
        "off",
        "--method",
        method,
        "--out",
        &out.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn a_file_read_in_parts_equals_one_process(b: &Backend) {
    require_mpirun();
    let dir = tempfile::tempdir().unwrap();
    let (file, spec, _) = raw_volume(dir.path());
    for method in ["raycast", "view", "axis"] {
        let single = dir.path().join("single.exr");
        let one = rendered(
            &run(0, b.name, &raw_args(&file, &spec, method, &single), &[]),
            &single,
            "the single process",
        );
        let path = dir.path().join("d.exr");
        let mut args = raw_args(&file, &spec, method, &path);
        args.extend(["--brick-size".to_string(), "16".to_string()]);
        let image = rendered(&run(3, b.name, &args, &[]), &path, "3 ranks");
        let d = max_diff(&one, &image);
        let alpha: f64 = one.pixels().iter().map(|p| f64::from(p[3])).sum();
        note!(
            "{}: {method}, a raw file read window by window on 3 ranks: {d:.2e}",
            b.name
        );
        assert!(alpha > 20.0, "{method}: the blob shows");
        assert!(d <= DISTRIBUTED_MAX, "{method}: {d:.2e}");
    }
}

fn a_rank_whose_part_is_missing_stops_every_rank(b: &Backend) {
    require_mpirun();
    let dir = tempfile::tempdir().unwrap();
    let (_, spec, bytes) = raw_volume(dir.path());
    // The last 4 of 96 slices cut off: only the last z-slab's rank reads them (the kd-tree and
    // the statistics' slabs both cut z, the long axis, into 4).
    let cut = dir.path().join("cut.raw");
    std::fs::write(&cut, &bytes[..bytes.len() - 4 * 32 * 32 * 2]).unwrap();
    let path = dir.path().join("x.exr");
    let mut args = raw_args(&cut, &spec, "raycast", &path);
    args.extend(["--brick-size".to_string(), "16".to_string()]);
    let out = run(4, b.name, &args, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && out.status.code() != Some(124),
        "{stderr}"
    );
    for r in 0..4 {
        let line = stderr
            .lines()
            .find(|l| l.contains(&format!("rank {r} of 4 stops")))
            .unwrap_or_else(|| panic!("rank {r} said nothing:\n{stderr}"));
        assert!(
            line.contains("rank 3 of 4:")
                && line.contains("cut.raw")
                && !line.contains("rank 0 of 4:"),
            "rank {r}: {line}"
        );
    }
    note!(
        "{}: a file cut short: {}",
        b.name,
        stderr
            .lines()
            .find(|l| l.contains("rank 0 of 4 stops"))
            .unwrap_or("")
    );
}

fn main() -> std::process::ExitCode {
    harness::run(vec![
        gpu!(distributed_equals_single_process),
        gpu!(early_termination_stays_within_its_bound),
        gpu!(a_failing_rank_stops_every_rank),
        gpu!(a_file_read_in_parts_equals_one_process),
        gpu!(a_rank_whose_part_is_missing_stops_every_rank),
    ])
}
