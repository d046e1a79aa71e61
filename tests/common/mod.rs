//! Shared test code: the harness (trials per backend, ignored where something is missing), the
//! tolerance table, fixtures, and image differences.
#![allow(dead_code, reason = "each test binary uses a different subset")]
#![allow(
    unused_imports,
    unused_macros,
    reason = "each test binary uses a different subset of the macros"
)]

pub(crate) mod fixtures;
pub(crate) mod harness;
pub(crate) mod nifti;
pub(crate) mod tolerance;
pub(crate) mod windows;

pub(crate) use harness::{cpu, gpu, note, Backend, Test};

/// Per-channel absolute differences of two same-size images.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Diff {
    /// The largest (a NaN in either image counts as infinite).
    pub(crate) max: f64,
    /// The mean over every channel of every pixel.
    pub(crate) mean: f64,
    /// The root mean square over every channel of every pixel.
    pub(crate) rms: f64,
    /// The pixel index (row-major) of the largest.
    pub(crate) at: usize,
}

/// The differences of `a` and `b`; panics when their sizes differ.
pub(crate) fn diff(a: &volslice::Image, b: &volslice::Image) -> Diff {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let mut out = Diff {
        max: 0.0,
        mean: 0.0,
        rms: 0.0,
        at: 0,
    };
    for (i, (p, q)) in a.pixels().iter().zip(b.pixels()).enumerate() {
        for (x, y) in p.iter().zip(q) {
            let d = (f64::from(*x) - f64::from(*y)).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            out.mean += d;
            out.rms += d * d;
            if d > out.max {
                out.max = d;
                out.at = i;
            }
        }
    }
    let n = (4 * a.pixels().len()).max(1) as f64;
    out.mean /= n;
    out.rms = (out.rms / n).sqrt();
    out
}

/// The error of a volume read that must fail, as text, checked to be a format error (which
/// names the file).
pub(crate) fn format_error(r: volslice::Result<volslice::Volume>) -> String {
    match r {
        Ok(v) => panic!("expected an error, got a {:?} volume", v.dims()),
        Err(e @ volslice::Error::VolumeFormat { .. }) => e.to_string(),
        Err(e) => panic!("expected Error::VolumeFormat, got {e:?}"),
    }
}

/// Asserts that an error message mentions each of `words` (ignoring case); the message shows
/// with the test's notes.
pub(crate) fn assert_mentions(msg: &str, words: &[&str]) {
    note!("{msg}");
    for w in words {
        assert!(
            msg.to_lowercase().contains(&w.to_lowercase()),
            "error message {msg:?} should mention {w:?}"
        );
    }
}

/// Renderers kept by what they were built with, so that a trial that renders many scenes with
/// a few configurations builds each configuration once. On the CPU drivers a renderer's first
/// frame compiles its pipelines (0.4 to 0.8 s on lavapipe) and its later frames take
/// milliseconds; a renderer re-uploads what a new scene changes, so one per configuration
/// tests the same code a viewer runs.
#[derive(Default)]
pub(crate) struct Renderers {
    kept: std::collections::HashMap<String, Box<dyn volslice::Renderer>>,
}

impl Renderers {
    /// The renderer kept for `key` (its configuration, printed by `Debug`), built by `make`
    /// the first time.
    pub(crate) fn get(
        &mut self,
        key: impl std::fmt::Debug,
        make: impl FnOnce() -> Box<dyn volslice::Renderer>,
    ) -> &mut dyn volslice::Renderer {
        self.kept
            .entry(format!("{key:?}"))
            .or_insert_with(make)
            .as_mut()
    }
}
