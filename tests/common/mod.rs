//! Shared test helpers: GPU contexts per backend, visible skips.
#![allow(dead_code, reason = "each test binary uses a different subset")]

use volslice::gpu::{ContextOptions, GpuContext};

/// Prints a visible skip line. Tests that call this return early; the line is how a reader
/// (and CI's log) tells a skip from a pass.
pub(crate) fn skip(test: &str, why: &str) {
    use std::io::Write;
    // Straight to stderr, past libtest's output capture, so every run shows the skip; `.ci/run`
    // counts these lines and lists them after the test summary.
    let _ = writeln!(std::io::stderr(), "SKIPPED: {test}: {why}");
}

/// The backends to test on: each one present on this machine, or only the one named by
/// `WGPU_BACKEND`.
pub(crate) fn backends() -> Vec<(&'static str, wgpu::Backends)> {
    let all = [
        ("vulkan", wgpu::Backends::VULKAN),
        ("gl", wgpu::Backends::GL),
    ];
    match std::env::var("WGPU_BACKEND") {
        Ok(b) => all
            .into_iter()
            .filter(|(n, _)| b.to_lowercase().contains(n))
            .collect(),
        Err(_) => all.to_vec(),
    }
}

/// A context on one backend with validation on, or `None` (after a visible skip line) when the
/// backend has no adapter here. Set `VOLSLICE_REQUIRE_BACKENDS=vulkan,gl` to turn a missing
/// backend into a failure (CI does).
pub(crate) fn context(test: &str, name: &str, backends: wgpu::Backends) -> Option<GpuContext> {
    let opts = ContextOptions {
        backends: Some(backends),
        adapter_name: None,
        validation: Some(true),
    };
    match GpuContext::new(&opts) {
        Ok(ctx) => Some(ctx),
        Err(e) => {
            let required = std::env::var("VOLSLICE_REQUIRE_BACKENDS").unwrap_or_default();
            if required.split(',').any(|r| r.trim() == name) {
                panic!("{test}: backend {name} is required but unavailable: {e}");
            }
            skip(test, &format!("no {name} adapter: {e}"));
            None
        }
    }
}

/// Every available context, one per backend (skips are printed for the missing ones).
pub(crate) fn contexts(test: &str) -> Vec<(&'static str, GpuContext)> {
    backends()
        .into_iter()
        .filter_map(|(n, b)| context(test, n, b).map(|c| (n, c)))
        .collect()
}

/// `../shared/data/<name>` relative to the crate, if present.
pub(crate) fn shared_data(name: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(name);
    p.exists().then_some(p)
}

/// Per-channel absolute differences of two same-size images.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Diff {
    /// The largest (a NaN in either image counts as infinite).
    pub(crate) max: f64,
    /// The mean over every channel of every pixel.
    pub(crate) mean: f64,
    /// The pixel index (row-major) of the largest.
    pub(crate) at: usize,
}

/// The differences of `a` and `b`; panics when their sizes differ.
pub(crate) fn diff(a: &volslice::Image, b: &volslice::Image) -> Diff {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let mut out = Diff {
        max: 0.0,
        mean: 0.0,
        at: 0,
    };
    for (i, (p, q)) in a.pixels().iter().zip(b.pixels()).enumerate() {
        for (x, y) in p.iter().zip(q) {
            let d = (f64::from(*x) - f64::from(*y)).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            out.mean += d;
            if d > out.max {
                out.max = d;
                out.at = i;
            }
        }
    }
    out.mean /= (4 * a.pixels().len()).max(1) as f64;
    out
}
