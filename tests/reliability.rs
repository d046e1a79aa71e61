//! Regression tests for issue 19: readers that must not hang on special files, messages that
//! stay readable, and output that is never half-written.

mod common;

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

/// A FIFO at `path`, or `None` (after a visible skip) where `mkfifo` is missing.
fn mkfifo(test: &str, path: &Path) -> Option<PathBuf> {
    match std::process::Command::new("mkfifo").arg(path).status() {
        Ok(s) if s.success() => Some(path.to_path_buf()),
        Ok(s) => {
            common::skip(test, &format!("mkfifo failed ({s})"));
            None
        }
        Err(e) => {
            common::skip(test, &format!("no mkfifo: {e}"));
            None
        }
    }
}

#[test]
fn volume_path_that_is_a_fifo_is_refused_not_opened() {
    let test = "volume_path_that_is_a_fifo_is_refused_not_opened";
    let dir = tempfile::tempdir().expect("temp dir");
    for name in ["vol.nii", "vol.nii.gz", "vol.nrrd"] {
        let Some(fifo) = mkfifo(test, &dir.path().join(name)) else {
            return;
        };
        let p = fifo.clone();
        let msg = format_error(within_10s(name, move || read_volume(&p)));
        assert!(msg.contains(name), "{msg}");
        assert!(msg.contains("not a regular file"), "{msg}");
        assert!(msg.contains("FIFO"), "{msg}");
    }
    let Some(fifo) = mkfifo(test, &dir.path().join("brick.raw")) else {
        return;
    };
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

#[test]
fn detached_data_file_that_is_a_fifo_is_refused() {
    let test = "detached_data_file_that_is_a_fifo_is_refused";
    let dir = tempfile::tempdir().expect("temp dir");
    let Some(_) = mkfifo(test, &dir.path().join("data.raw")) else {
        return;
    };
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

#[test]
fn detached_data_file_dev_zero_with_line_skip_is_refused() {
    if !Path::new("/dev/zero").exists() {
        common::skip(
            "detached_data_file_dev_zero_with_line_skip_is_refused",
            "no /dev/zero",
        );
        return;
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
#[test]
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
