//! `volslice.inspect`: what a volume file holds, as `volslice inspect --json` prints it.
//!
//! The report is the library's (`volslice::inspect::Report`), the one the command line prints:
//! the same keys and values (`tests/test_api.py` compares the two). The package is built without
//! the `zarr` feature, so `ome_zarr` is always null here.

use std::path::{Path, PathBuf};

use pyo3::prelude::*;
use volslice::inspect::Report;

use crate::errors::IntoPy;

fn report_json(
    path: &Path,
    raw: Option<&str>,
    series: Option<&str>,
    gpu: bool,
) -> volslice::Result<String> {
    let mut report = Report::read(path, raw, series)?;
    if gpu {
        report.pick_auto_format();
    }
    Ok(serde_json::to_string(&report.json()).unwrap_or_default())
}

/// What a volume file holds and how volslice will place and store it: the dict `volslice
/// inspect --json PATH` prints (dims, voxels, spacing, extent, scalar_type, bytes,
/// value_range, frame, oriented, orientation, world_from_voxel, histogram,
/// default_transfer_function, label_map, labels, gpu_memory, dicom_series). `gpu=False` is
/// `--no-gpu` (no adapter opened: `gpu_memory.auto_format` is `None`); `raw` and `series` as
/// in `read`.
#[pyfunction]
#[pyo3(signature = (path, raw=None, series=None, gpu=true))]
pub fn inspect<'py>(
    py: Python<'py>,
    path: PathBuf,
    raw: Option<&str>,
    series: Option<&str>,
    gpu: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let text = py.detach(|| report_json(&path, raw, series, gpu)).py()?;
    py.import("json")?.call_method1("loads", (text,))
}
