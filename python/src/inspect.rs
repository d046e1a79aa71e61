//! `volslice.inspect`: what a volume file holds, as `volslice inspect --json` prints it.
//!
//! The command's report lives in the binary (`src/bin/volslice/inspect_cmd.rs`), out of the
//! library's reach; this builds the same JSON from the same library calls, key for key (keep
//! in sync with `Report::json` there; `tests/test_files.py` compares the two).

use std::path::{Path, PathBuf};

use pyo3::prelude::*;
use serde_json::{json, Map, Value};
use volslice::gpu::{GpuContext, VolumeFormat};
use volslice::methods::estimate_bytes;
use volslice::scene::histogram::Histogram;
use volslice::scene::labels::{label_counts, looks_like_labels, LabelTable, MAX_LABEL_SPAN};
use volslice::scene::transfer::presets::{self, Choice};
use volslice::{Method, Volume};

use crate::errors::IntoPy;
use crate::volume::read_any;

/// The GPU methods, in the order `inspect` lists their memory.
const GPU_METHODS: [Method; 3] = [Method::Raycast, Method::ViewAligned, Method::AxisAligned];

/// The quantiles the histogram summary lists.
const QUANTILES: [f64; 9] = [0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.995, 1.0];

struct Report<'a> {
    volume: &'a Volume,
    histogram: Histogram,
    default_tf: Choice,
    auto_format: Option<Result<(VolumeFormat, String), String>>,
    labels: (bool, Option<Vec<(i64, u64)>>),
    segments: Option<LabelTable>,
    series: Option<(Vec<volslice::io::DicomSeries>, usize)>,
}

impl Report<'_> {
    fn formats(&self) -> Vec<VolumeFormat> {
        VolumeFormat::ALL
            .into_iter()
            .filter(|f| *f == VolumeFormat::R16Float || f.exact_for(self.volume))
            .collect()
    }

    fn memory_json(&self) -> Value {
        let dims = self.volume.dims();
        let formats: Map<String, Value> = self
            .formats()
            .into_iter()
            .map(|f| {
                let per: Map<String, Value> = GPU_METHODS
                    .iter()
                    .map(|&m| {
                        let e = estimate_bytes(dims, f, m);
                        (
                            m.name().to_string(),
                            json!({"total": e.total(), "peak": e.peak}),
                        )
                    })
                    .collect();
                (f.name().to_string(), per.into())
            })
            .collect();
        let (auto, adapter) = match &self.auto_format {
            Some(Ok((f, a))) => (f.name().into(), a.clone().into()),
            _ => (Value::Null, Value::Null),
        };
        json!({"auto_format": auto, "adapter": adapter, "formats": formats})
    }

    fn matrix(&self) -> [[f64; 4]; 4] {
        let m = self
            .volume
            .world_from_voxel()
            .transpose()
            .to_cols_array_2d();
        m.map(|row| row.map(|x| if x == 0.0 { 0.0 } else { x }))
    }

    fn segment_name(&self, value: i64) -> Option<&str> {
        self.segments
            .as_ref()?
            .entries()
            .iter()
            .find(|e| e.value == value)?
            .name
            .as_deref()
    }

    fn json(&self, path: &Path) -> Value {
        let v = self.volume;
        let (lo, hi) = v.value_range();
        let o = v.orientation_or_axes();
        let quantiles: Map<String, Value> = QUANTILES
            .iter()
            .map(|&q| (format!("{}", q * 100.0), self.histogram.quantile(q).into()))
            .collect();
        json!({
            "file": path.display().to_string(),
            "dims": v.dims(),
            "voxels": v.voxel_count(),
            "spacing": v.spacing().to_array(),
            "extent": v.extent().to_array(),
            "scalar_type": v.data().scalar_type().name(),
            "bytes": v.data_bytes(),
            "value_range": [lo, hi],
            "frame": "RAS",
            "oriented": v.orientation().is_some(),
            "orientation": o.axis_code(),
            "world_from_voxel": self.matrix(),
            "histogram": {
                "bins": self.histogram.counts.len(),
                "exact": self.histogram.integer,
                "bin_width": self.histogram.bin_width(),
                "percentiles": quantiles,
            },
            "default_transfer_function": if self.labels.0 {
                "labels"
            } else {
                match self.default_tf {
                    Choice::Ct => "ct",
                    Choice::Mri { .. } => "mri",
                }
            },
            "label_map": self.labels.0,
            "labels": self.labels.1.as_ref().map(|c| {
                c.iter()
                    .map(|&(value, voxels)| {
                        json!({"value": value, "voxels": voxels, "name": self.segment_name(value)})
                    })
                    .collect::<Vec<_>>()
            }),
            "gpu_memory": self.memory_json(),
            // The CLI lists an OME-Zarr store's levels here; this build reads no OME-Zarr
            // (feature `zarr` is off for the package), so the key is always null.
            "ome_zarr": serde_json::Value::Null,
            "dicom_series": self.series.as_ref().map(|(list, chosen)| {
                list.iter()
                    .enumerate()
                    .map(|(n, s)| {
                        json!({
                            "index": s.index,
                            "uid": s.uid,
                            "modality": s.modality,
                            "description": s.description,
                            "files": s.files,
                            "slices": s.slices,
                            "rows": s.rows,
                            "columns": s.columns,
                            "read": n == *chosen,
                        })
                    })
                    .collect::<Vec<_>>()
            }),
        })
    }
}

fn report_json(
    path: &Path,
    raw: Option<&str>,
    series: Option<&str>,
    gpu: bool,
) -> volslice::Result<String> {
    let volume = read_any(path, raw, series)?;
    let histogram = Histogram::of_values(&volume, presets::HISTOGRAM_BINS);
    let mut report = Report {
        volume: &volume,
        default_tf: presets::choose(&volume, &histogram),
        histogram,
        auto_format: None,
        segments: volslice::io::read_segment_table(path)?,
        series: None,
        labels: (
            looks_like_labels(&volume),
            label_counts(&volume, MAX_LABEL_SPAN as usize + 1),
        ),
    };
    report.labels.0 |= report.segments.is_some();
    if raw.is_none() {
        report.series = match volslice::io::list_dicom_series(path) {
            Ok(list) => {
                let chosen = volslice::io::choose_dicom_series(path, &list, series)?;
                Some((list, chosen))
            }
            Err(_) if !path.is_dir() => None,
            Err(e) => return Err(e),
        };
    }
    if gpu {
        report.auto_format = Some(
            GpuContext::new(&Default::default())
                .map(|ctx| {
                    (
                        VolumeFormat::best(&ctx, &volume),
                        ctx.describe()
                            .lines()
                            .next()
                            .unwrap_or_default()
                            .to_string(),
                    )
                })
                .map_err(|e| e.to_string()),
        );
    }
    Ok(serde_json::to_string(&report.json(path)).unwrap_or_default())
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
