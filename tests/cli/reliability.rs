//! Reliability at the edges of the input: readers that must not hang on special files, messages
//! that stay readable, and output that is never half-written.

use crate::common::harness::{self, cpu, gpu, Backend, Test};

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use volslice::io::{read_nrrd, read_volume};
use volslice::{Error, Result, Volume};

/// Runs `f` on a thread and fails the test if it has not returned within 10 s (the bug these
/// tests guard against is a hang, which would otherwise hang the test run).
fn within_10s<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(10)) {
        Ok(v) => v,
        Err(_) => panic!("{what}: still running after 10 s (hang)"),
    }
}

fn format_error(r: Result<Volume>) -> String {
    match r {
        Ok(v) => panic!("expected an error, got a {:?} volume", v.dims()),
        Err(e @ Error::VolumeFormat { .. }) => e.to_string(),
        Err(e) => panic!("expected Error::VolumeFormat, got {e:?}"),
    }
}

/// A FIFO at `path`; the trial is ignored where `mkfifo` is missing or fails.
fn mkfifo(path: &Path) -> PathBuf {
    match std::process::Command::new("mkfifo").arg(path).status() {
        Ok(s) if s.success() => path.to_path_buf(),
        Ok(s) => harness::ignore(format!("mkfifo failed ({s})")),
        Err(e) => harness::ignore(format!("no mkfifo: {e}")),
    }
}

fn volume_path_that_is_a_fifo_is_refused_not_opened() {
    let dir = tempfile::tempdir().expect("temp dir");
    for name in ["vol.nii", "vol.nii.gz", "vol.nrrd"] {
        let fifo = mkfifo(&dir.path().join(name));
        let p = fifo.clone();
        let msg = format_error(within_10s(name, move || read_volume(&p)));
        assert!(msg.contains(name), "{msg}");
        assert!(msg.contains("not a regular file"), "{msg}");
        assert!(msg.contains("FIFO"), "{msg}");
    }
    let fifo = mkfifo(&dir.path().join("brick.raw"));
    let r = within_10s("raw", move || {
        volslice::io::read_raw(
            &fifo,
            [2, 2, 2],
            volslice::ScalarType::U8,
            [1.0; 3],
            volslice::io::Endian::Little,
        )
    });
    assert!(format_error(r).contains("not a regular file"));
}

fn detached_data_file_that_is_a_fifo_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    mkfifo(&dir.path().join("data.raw"));
    let h = dir.path().join("h.nhdr");
    std::fs::write(
        &h,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: data.raw\n",
    )
    .expect("write header");
    let msg = format_error(within_10s("fifo data file", move || read_nrrd(&h)));
    assert!(
        msg.contains("data.raw") && msg.contains("not a regular file"),
        "{msg}"
    );
}

fn detached_data_file_dev_zero_with_line_skip_is_refused() {
    if !Path::new("/dev/zero").exists() {
        harness::ignore("no /dev/zero");
    }
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, enc) in [("raw.nhdr", "raw"), ("gz.nhdr", "gzip")] {
        let h = dir.path().join(name);
        std::fs::write(
            &h,
            format!(
                "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: {enc}\n\
                 line skip: 3\ndata file: /dev/zero\n"
            ),
        )
        .expect("write header");
        let msg = format_error(within_10s(name, move || read_nrrd(&h)));
        assert!(
            msg.contains("/dev/zero") && msg.contains("not a regular file"),
            "{msg}"
        );
    }
}

/// `line skip` is bounded by the file's size: a data file with fewer lines than the skip is
/// refused, however the lines are spread.
fn line_skip_past_the_end_of_a_regular_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("d.raw"), [7u8; 8]).expect("write data");
    let h = dir.path().join("h.nhdr");
    std::fs::write(
        &h,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nline skip: 1000000\n\
         data file: d.raw\n",
    )
    .expect("write header");
    let msg = format_error(within_10s("line skip", move || read_nrrd(&h)));
    assert!(msg.contains("line skip"), "{msg}");
}

/// A reader quoting file content escapes NUL, CR, escape and undecodable bytes.
fn messages_escape_control_and_binary_bytes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cases: [(&str, &[u8]); 3] = [
        (
            "nul.nrrd",
            b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\
              endian: li\0t\rtle\x1b[2J\n\n",
        ),
        ("bad-line.nrrd", b"NRRD0004\nno colon\r here\0\n\n"),
        ("binary.nrrd", b"NRRD0004\ntype: \xff\xfe\x01\n\n"),
    ];
    for (name, bytes) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).expect("write");
        let msg = format_error(read_nrrd(&p));
        assert!(msg.contains(name), "{msg:?}");
        assert!(
            !msg.chars().any(|c| c.is_control() || c == '\u{fffd}'),
            "{name}: raw control or binary bytes in {msg:?}"
        );
    }
    let p = dir.path().join("nul.nrrd");
    let msg = format_error(read_nrrd(&p));
    assert!(msg.contains(r"li\u{0}t\rtle\u{1b}[2j"), "{msg}");
}

/// An I/O cause is printed once, also by printers that walk the source chain
/// (anyhow's `{:#}`, which the CLI uses).
fn io_causes_do_not_repeat() {
    let dir = tempfile::tempdir().expect("temp dir");
    let e = volslice::io::read_raw(
        dir.path().join("absent.raw"),
        [1, 1, 1],
        volslice::ScalarType::U8,
        [1.0; 3],
        volslice::io::Endian::Little,
    )
    .expect_err("absent");
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    let chained = format!("{:#}", anyhow::Error::new(e));
    assert_eq!(chained.matches("os error 2").count(), 1, "{chained}");

    let e = volslice::io::output::write_image(
        &volslice::Image::new(1, 1),
        dir.path().join("no/such/dir/x.png"),
        [0.0; 3],
    )
    .expect_err("no folder");
    let chained = format!("{:#}", anyhow::Error::new(e));
    assert_eq!(chained.matches("os error").count(), 1, "{chained}");
}

fn volslice_cli() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_volslice"))
}

/// An unwritable `--out` is reported before the render, not after.
fn unwritable_out_is_refused_before_rendering() {
    let dir = tempfile::tempdir().expect("temp dir");
    let as_dir = dir.path().join("frame.png");
    std::fs::create_dir(&as_dir).expect("dir");
    let mut outs = vec![(as_dir.clone(), "directory")];
    if Path::new("/sys/kernel").is_dir() {
        outs.push((PathBuf::from("/sys/kernel/volslice-test.png"), "/sys"));
    }
    for (out, why) in outs {
        let run = volslice_cli()
            .args(["render", "--method", "reference", "--phantom", "sphere"])
            .args(["--phantom-size", "16", "--size", "16x16", "--out"])
            .arg(&out)
            .output()
            .expect("run volslice");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{why}: succeeded");
        assert!(err.contains("--out"), "{why}: {err}");
        assert!(!err.contains("scene:"), "{why}: rendered first: {err}");
        assert!(!err.contains("panicked"), "{why}: {err}");
    }
    let run = volslice_cli()
        .args(["compare", "--size", "16x16", "--out"])
        .arg(&as_dir)
        .arg("--table")
        .arg(dir.path().join("t.csv"))
        .output()
        .expect("run volslice");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "compare succeeded");
    assert!(
        err.contains("frame.png") && err.contains("directory"),
        "{err}"
    );
    assert!(!err.contains("scene:"), "compare rendered first: {err}");
}

/// A write that fails part-way (here EFBIG under `ulimit -f`) leaves the existing
/// image as it was and no temporary file.
fn failed_write_keeps_the_existing_image() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("frame.exr");
    std::fs::write(&out, b"the old image").expect("old file");
    let run = std::process::Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 1 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_volslice"))
        .args(["render", "--method", "reference", "--phantom", "sphere"])
        .args(["--phantom-size", "16", "--size", "256x256", "--out"])
        .arg(&out)
        .output()
        .expect("run sh");
    let err = String::from_utf8_lossy(&run.stderr);
    if err.contains("ulimit") {
        harness::ignore(format!("sh cannot set a file-size limit: {err}"));
    }
    assert!(
        !run.status.success(),
        "wrote past the file-size limit: {err}"
    );
    assert!(err.contains("frame.exr"), "{err}");
    assert!(!err.contains("decoding"), "{err}");
    assert_eq!(std::fs::read(&out).expect("old file"), b"the old image");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names.len(), 1, "temporary file left: {names:?}");
}

/// Points at -1e308 and 1e308 interpolate as they say (their difference overflows
/// f64), instead of evaluating to the first point's opacity everywhere.
fn transfer_function_with_extreme_points_interpolates() {
    let tf = volslice::TransferFunction::from_json(
        r#"{"points": [[-1e308, 0,0,0, 0], [1e308, 1,1,1, 1]]}"#,
    )
    .expect("finite, sorted points");
    for (v, want) in [(0.0, 0.5), (5e307, 0.75), (-5e307, 0.25), (1e308, 1.0)] {
        let (c, a) = tf.eval(v);
        assert!((a - want).abs() < 1e-9, "opacity at {v}: {a}, want {want}");
        assert!((c[0] - want).abs() < 1e-9, "red at {v}: {c:?}");
    }
    let lut = tf.lut(0.0, 255.0, 16, 1.0);
    assert!(lut.iter().all(|e| e[3] > 0.0), "{lut:?}");
    // Ordinary points keep their exact values.
    let tf = volslice::TransferFunction::from_json(r#"{"points": [[0, 0,0,0, 0], [3, 0,0,0, 1]]}"#)
        .expect("tf");
    assert_eq!(tf.eval(1.0).1, 1.0 / 3.0);
}

/// A size whose readback buffer exceeds the device's `max_buffer_size` is refused
/// when the target is made, before any rendering, with the size and the limit in the message.
fn readback_larger_than_max_buffer_is_refused_up_front(backend: &Backend) {
    use volslice::gpu::{Target, TargetFormat};
    let (name, ctx) = (backend.name, &backend.ctx);
    let limits = ctx.limits();
    let side = limits.max_texture_dimension_2d;
    // Rows of 16 bytes per pixel, already a multiple of 256 for these sides.
    let bytes = u64::from(side) * 16 * u64::from(side);
    if bytes <= limits.max_buffer_size {
        harness::ignore(format!("{name}: a {side}x{side} readback fits one buffer"));
    }
    let started = std::time::Instant::now();
    let err = Target::new(ctx, side, side, TargetFormat::Rgba32Float)
        .err()
        .unwrap_or_else(|| panic!("{name}: {side}x{side} rgba32float accepted"));
    let msg = err.to_string();
    assert!(
        matches!(err, volslice::Error::DeviceLimit { .. }),
        "{name}: {err:?}"
    );
    assert!(msg.contains(&bytes.to_string()), "{name}: {msg}");
    assert!(
        msg.contains(&limits.max_buffer_size.to_string()),
        "{name}: {msg}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{name}: slow refusal"
    );
}

/// A perspective field of view too narrow for f32 geometry (1e-3 degrees rendered an
/// empty image with view-aligned slicing) is refused with a message, not rendered empty.
fn too_narrow_fov_is_refused() {
    for fov in [1e-3, 1e-6, 0.009] {
        let err = volslice::Camera::default()
            .with_perspective(fov)
            .frame(1.0, 64, 64)
            .expect_err("too narrow");
        let msg = err.to_string();
        assert!(msg.contains("fov") && msg.contains("0.01"), "{fov}: {msg}");
    }
    assert!(volslice::Camera::default()
        .with_perspective(volslice::scene::camera::MIN_FOV_DEG)
        .frame(1.0, 64, 64)
        .is_ok());
}

/// A small raw u8 NRRD with `spacing_line` (a `spacings:` or `space directions:` line).
fn write_nrrd(dir: &Path, name: &str, spacing_line: &str) -> PathBuf {
    let mut bytes = format!(
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 8 8 8\n{spacing_line}\nencoding: raw\n\n"
    )
    .into_bytes();
    bytes.extend((0..512u32).map(|i| (i % 251) as u8));
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write nrrd");
    p
}

/// Spacings f32 cannot carry (the GPU methods rendered empty images where the
/// reference did not) are refused where the volume is made, naming the spacing and the range.
fn spacing_outside_the_f32_range_is_refused() {
    let data = || volslice::ScalarData::U8(vec![7; 512]);
    for (spacing, named) in [
        ([1e-45, 1.0, 1.0], "1e-45"),
        ([1.0, 1e150, 1.0], "1e150"),
        ([1.0, 1.0, 1e-160], "1e-160"),
        ([1e30; 3], "1e30"),
        ([1e-13; 3], "1e-13"),
        ([1e-6, 1.0, 1.0], "1e-6"),
    ] {
        let err = Volume::new([8; 3], spacing, data()).expect_err(named);
        let msg = err.to_string();
        assert!(matches!(err, Error::InvalidVolume(_)), "{named}: {err:?}");
        assert!(msg.contains(named), "{named}: {msg}");
        assert!(
            msg.contains("1e-12") || msg.contains("1e5"),
            "{named}: no range in {msg}"
        );
    }
    // The box extent (dims x spacing) is held to the same range.
    let msg = Volume::new([8; 3], [2e11; 3], data())
        .expect_err("extent 1.6e12")
        .to_string();
    assert!(msg.contains("extent") && msg.contains("1.6e12"), "{msg}");
    // The ends of the range, and a 1e-4 x 1 x 1 spacing, are accepted.
    for spacing in [[1e-12; 3], [1e11; 3], [1e-4, 1.0, 1.0]] {
        Volume::new([8; 3], spacing, data()).unwrap_or_else(|e| panic!("{spacing:?}: {e}"));
    }
    // Through the NRRD reader, `space directions` included, the message names the file.
    let dir = tempfile::tempdir().expect("temp dir");
    for (line, named) in [
        ("space directions: (1e-160,0,0) (0,1,0) (0,0,1)", "1e-160"),
        ("space directions: (1,0,0) (0,1e150,0) (0,0,1)", "1e150"),
        ("spacings: 1 1 1e-45", "1e-45"),
    ] {
        let p = write_nrrd(dir.path(), "tiny.nrrd", line);
        let msg = format_error(read_nrrd(&p));
        assert!(
            msg.contains("tiny.nrrd") && msg.contains(named),
            "{line}: {msg}"
        );
    }
}

/// Through the binary: `spacings: 1e-6 1 1` with `--sample-distance 1` (the
/// slicers rendered an empty image) is refused before rendering, with the spacing named.
fn cli_refuses_a_spacing_f32_cannot_carry() {
    let dir = tempfile::tempdir().expect("temp dir");
    let vol = write_nrrd(dir.path(), "thin.nrrd", "spacings: 1e-6 1 1");
    let out = dir.path().join("thin.png");
    for method in ["axis", "view"] {
        let run = volslice_cli()
            .args(["render", "--method", method, "--volume"])
            .arg(&vol)
            .args(["--sample-distance", "1", "--size", "16x16", "--out"])
            .arg(&out)
            .output()
            .expect("run volslice");
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{method}: rendered: {err}");
        assert!(
            err.contains("thin.nrrd") && err.contains("1e-6"),
            "{method}: {err}"
        );
        assert!(!err.contains("panicked"), "{method}: {err}");
        assert!(!out.exists(), "{method}: wrote an image");
    }
}

/// A `--tf` that is a FIFO is refused without opening it (it blocked in
/// `read_to_string`), and one over `MAX_JSON_BYTES` is refused without reading it all.
fn transfer_function_file_must_be_regular_and_bounded() {
    use volslice::scene::transfer::MAX_JSON_BYTES;
    let dir = tempfile::tempdir().expect("temp dir");
    let big = dir.path().join("big.json");
    let f = std::fs::File::create(&big).expect("create");
    f.set_len(MAX_JSON_BYTES + 1).expect("sparse file");
    let msg = volslice::TransferFunction::from_json_file(&big)
        .expect_err("too big")
        .to_string();
    assert!(msg.contains("big.json"), "{msg}");
    assert!(msg.contains(&(MAX_JSON_BYTES + 1).to_string()), "{msg}");
    assert!(msg.contains(&MAX_JSON_BYTES.to_string()), "{msg}");
    let ok = dir.path().join("ok.json");
    std::fs::write(&ok, r#"{"points": [[0, 0,0,0, 0], [1, 1,1,1, 1]]}"#).expect("write");
    volslice::TransferFunction::from_json_file(&ok).expect("a regular file reads");
    let fifo = mkfifo(&dir.path().join("tf.json"));
    let p = fifo.clone();
    let err = within_10s("from_json_file", move || {
        volslice::TransferFunction::from_json_file(&p)
    })
    .expect_err("a FIFO");
    let msg = err.to_string();
    assert!(
        msg.contains("tf.json") && msg.contains("not a regular file"),
        "{msg}"
    );
    assert!(msg.contains("transfer function"), "{msg}");
    let out = dir.path().join("x.png");
    let run = within_10s("volslice --tf fifo", move || {
        volslice_cli()
            .args(["render", "--method", "reference", "--phantom", "sphere"])
            .args(["--phantom-size", "8", "--size", "8x8", "--tf"])
            .arg(&fifo)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("run volslice")
    });
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{err}");
    assert!(err.contains("not a regular file"), "{err}");
}

/// Compare's sheet: `Canvas::save_png` writes a new file and renames it
/// into place (a hard link to the old file keeps the old bytes; the old code truncated and
/// rewrote the file in place), leaving no temporary file, and a failed save keeps the old file.
fn canvas_png_is_written_atomically() {
    let dir = tempfile::tempdir().expect("temp dir");
    let sheet = dir.path().join("sheet.png");
    std::fs::write(&sheet, b"the old sheet").expect("old file");
    let link = dir.path().join("link");
    std::fs::hard_link(&sheet, &link).expect("hard link");
    let canvas = volslice::measure::draw::Canvas::new(4, 3, [10, 20, 30]);
    canvas.save_png(&sheet).expect("save");
    assert_eq!(std::fs::read(&link).expect("link"), b"the old sheet");
    let img = image::open(&sheet).expect("a PNG").to_rgb8();
    assert_eq!(img.dimensions(), (4, 3));
    assert_eq!(img.get_pixel(3, 2).0, [10, 20, 30]);
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["link", "sheet.png"], "temporary file left");
    // A sheet that cannot be written (its parent is a file) fails and changes nothing.
    let err = canvas
        .save_png(link.join("sheet.png"))
        .expect_err("parent is a file");
    assert!(err.to_string().contains("sheet.png"), "{err}");
    assert_eq!(std::fs::read(&link).expect("link"), b"the old sheet");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(volume_path_that_is_a_fifo_is_refused_not_opened),
        cpu!(detached_data_file_that_is_a_fifo_is_refused),
        cpu!(detached_data_file_dev_zero_with_line_skip_is_refused),
        cpu!(line_skip_past_the_end_of_a_regular_file),
        cpu!(messages_escape_control_and_binary_bytes),
        cpu!(io_causes_do_not_repeat),
        cpu!(unwritable_out_is_refused_before_rendering),
        cpu!(failed_write_keeps_the_existing_image),
        cpu!(transfer_function_with_extreme_points_interpolates),
        gpu!(readback_larger_than_max_buffer_is_refused_up_front),
        cpu!(too_narrow_fov_is_refused),
        cpu!(spacing_outside_the_f32_range_is_refused),
        cpu!(cli_refuses_a_spacing_f32_cannot_carry),
        cpu!(transfer_function_file_must_be_regular_and_bounded),
        cpu!(canvas_png_is_written_atomically),
    ]
}
