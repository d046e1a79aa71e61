//! What a volume file holds and how volslice will place and store it: the report `volslice
//! inspect` prints (as text, or as JSON with `--json`) and `volslice.inspect` returns to Python,
//! built once here for both (feature `gpu`: it lists the GPU memory of each volume format).
//!
//! [`Report::read`] reads the file and gathers everything but the GPU's choice of format;
//! [`Report::pick_auto_format`] opens the default adapter for that; [`Report::json`] and
//! [`Report::text`] are the two forms (the JSON keys are documented in docs/CONVENTIONS.md,
//! "Patient orientation"). What a key needs a feature for is `null` without it: `ome_zarr`
//! without `zarr`, `dicom_series` without `dicom`.

use std::path::{Path, PathBuf};

use serde_json::{json, Map, Value};

use crate::gpu::{GpuContext, VolumeFormat};
#[cfg(feature = "dicom")]
use crate::io::DicomSeries;
use crate::methods::estimate_bytes;
use crate::scene::histogram::Histogram;
use crate::scene::labels::{label_counts, looks_like_labels, LabelTable, MAX_LABEL_SPAN};
use crate::scene::transfer::presets::{self, Choice};
use crate::{Method, Result, Volume};

/// The GPU methods, in the order `inspect` lists their memory.
const GPU_METHODS: [Method; 3] = [Method::Raycast, Method::ViewAligned, Method::AxisAligned];

/// The quantiles the histogram summary lists.
const QUANTILES: [f64; 9] = [0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.995, 1.0];

/// Bins of the histogram the summary is computed from (for f32; integers get one per value):
/// the default transfer function's, so the summary shows the percentiles it was placed by.
const BINS: usize = presets::HISTOGRAM_BINS;

/// Everything `inspect` reports about one volume file, computed once.
#[derive(Debug)]
pub struct Report {
    /// The file as the caller named it (the report's first line, and `file` in JSON).
    path: PathBuf,
    volume: Volume,
    histogram: Histogram,
    default_tf: Choice,
    /// The format `auto` picks on this machine's default adapter and the adapter, or why no
    /// adapter opened; `None` until [`Report::pick_auto_format`].
    auto_format: Option<std::result::Result<(VolumeFormat, String), String>>,
    /// Whether `--labels auto` takes the volume for a label map, and its distinct values with
    /// their voxel counts (where its samples are integers and at most `MAX_LABEL_SPAN + 1`
    /// distinct).
    labels: (bool, Option<Vec<(i64, u64)>>),
    /// The segments a 3D Slicer segmentation's header names.
    segments: Option<LabelTable>,
    /// A DICOM folder's series, and the position of the one read.
    #[cfg(feature = "dicom")]
    series: Option<(Vec<DicomSeries>, usize)>,
    /// An OME-Zarr store's metadata (its levels; level 0 is the volume described).
    #[cfg(feature = "zarr")]
    ome_zarr: Option<crate::io::OmeZarrInfo>,
    /// The level of an OME-Zarr store the volume is (and the values, histogram and labels
    /// are of): the finest whose samples fit in half the CPU memory budget's default and in
    /// [`crate::scene::volume::MAX_VOXELS`].
    zarr_level: Option<usize>,
}

/// The finest level of a store [`Report::read`] reads whole: within half of
/// [`crate::io::lod::default_cpu_budget`] and [`crate::scene::volume::MAX_VOXELS`] (the
/// coarsest where none is).
#[cfg(feature = "zarr")]
fn level_to_read(info: &crate::io::OmeZarrInfo) -> usize {
    let budget = crate::io::lod::default_cpu_budget() / 2;
    let n = info.axes.len();
    info.levels
        .iter()
        .position(|l| {
            // Saturating: the shape is the store's metadata, its product may pass u64.
            let voxels = l.shape[n.saturating_sub(3)..]
                .iter()
                .fold(1u64, |v, &d| v.saturating_mul(d));
            l.bytes <= budget && voxels <= crate::scene::volume::MAX_VOXELS
        })
        .unwrap_or(info.levels.len().saturating_sub(1))
}

/// The series of a DICOM folder or file and the position of the one read; `None` for other
/// formats.
#[cfg(feature = "dicom")]
fn dicom_series(path: &Path, series: Option<&str>) -> Result<Option<(Vec<DicomSeries>, usize)>> {
    let list = match crate::io::list_dicom_series(path) {
        Ok(list) => list,
        // A file of another format (the volume was read, so a folder is DICOM).
        Err(_) if !path.is_dir() => return Ok(None),
        Err(e) => return Err(e),
    };
    let chosen = crate::io::choose_dicom_series(path, &list, series)?;
    Ok(Some((list, chosen)))
}

/// `x` to 7 significant digits, trailing zeros dropped (the f32 digits of most headers).
fn g(x: f64) -> String {
    let s = format!("{:.*e}", 6, x);
    let v: f64 = s.parse().unwrap_or(x);
    format!("{v}")
}

impl Report {
    /// Reads the volume at `path` and gathers its report: `raw` (a [`RawSpec`] string such as
    /// `256x256x128:u16:1x1x2:little`) reads a raw brick, `series` (an index from 1 or a
    /// SeriesInstanceUID) picks a DICOM folder's series, as `volslice inspect --raw` and
    /// `--series` do. The summary (histogram, default transfer function, label map, a
    /// segmentation's segment names, an OME-Zarr store's levels or a DICOM folder's series)
    /// is computed here; the format `--volume-format auto` picks is left out until
    /// [`Report::pick_auto_format`].
    ///
    /// [`RawSpec`]: crate::io::RawSpec
    pub fn read(path: impl AsRef<Path>, raw: Option<&str>, series: Option<&str>) -> Result<Report> {
        let path = path.as_ref();
        // An OME-Zarr store: its finest level that fits (level 0 may exceed memory).
        #[cfg(feature = "zarr")]
        let zarr_level = match (raw, series) {
            (None, None) if crate::io::is_ome_zarr(path) => {
                Some(level_to_read(&crate::io::read_ome_zarr_info(path)?))
            }
            _ => None,
        };
        #[cfg(not(feature = "zarr"))]
        let zarr_level: Option<usize> = None;
        let volume = match zarr_level {
            #[cfg(feature = "zarr")]
            Some(level) => crate::io::read_ome_zarr(
                path,
                crate::io::ZarrSelection {
                    level,
                    ..Default::default()
                },
            )?,
            _ => crate::io::Source { raw, series }.read(path)?,
        };
        let histogram = Histogram::of_values(&volume, BINS);
        let segments = crate::io::read_segment_table(path)?;
        let labels = (
            looks_like_labels(&volume) || segments.is_some(),
            label_counts(&volume, MAX_LABEL_SPAN as usize + 1),
        );
        #[cfg(feature = "zarr")]
        let ome_zarr = crate::io::read_ome_zarr_info(path).ok();
        #[cfg(feature = "zarr")]
        let is_zarr = ome_zarr.is_some();
        #[cfg(not(feature = "zarr"))]
        let is_zarr = false;
        #[cfg(feature = "dicom")]
        let series = match raw {
            Some(_) => None,
            None if is_zarr => None,
            None => dicom_series(path, series)?,
        };
        #[cfg(not(feature = "dicom"))]
        let _ = (is_zarr, series);
        Ok(Report {
            path: path.to_path_buf(),
            default_tf: presets::choose(&volume, &histogram),
            volume,
            histogram,
            auto_format: None,
            labels,
            segments,
            #[cfg(feature = "dicom")]
            series,
            #[cfg(feature = "zarr")]
            ome_zarr,
            zarr_level,
        })
    }

    /// Opens the default adapter to find the volume format `--volume-format auto` picks there
    /// (it depends on the device's measured filtering), and records it with the adapter's
    /// name, or why no adapter opened. Without this call (`inspect --no-gpu`) the report has
    /// no `auto_format` (`null` in JSON).
    pub fn pick_auto_format(&mut self) {
        self.auto_format = Some(
            GpuContext::new(&Default::default())
                .map(|ctx| {
                    (
                        VolumeFormat::best(&ctx, &self.volume),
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

    /// The volume the report describes.
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// The formats that hold this volume without quantising it, and `f16` (which rounds, but
    /// every adapter filters it), most compact first.
    fn formats(&self) -> Vec<VolumeFormat> {
        VolumeFormat::ALL
            .into_iter()
            .filter(|f| *f == VolumeFormat::R16Float || f.exact_for(&self.volume))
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

    /// `world_from_voxel` as four rows.
    fn matrix(&self) -> [[f64; 4]; 4] {
        let m = self
            .volume
            .world_from_voxel()
            .transpose()
            .to_cols_array_2d();
        m.map(|row| row.map(|x| if x == 0.0 { 0.0 } else { x }))
    }

    /// The name the file gives label `value`, if any.
    fn segment_name(&self, value: i64) -> Option<&str> {
        self.segments
            .as_ref()?
            .entries()
            .iter()
            .find(|e| e.value == value)?
            .name
            .as_deref()
    }

    /// An OME-Zarr store's metadata as JSON; `null` for other files and without `zarr`.
    fn ome_zarr_json(&self) -> Value {
        #[cfg(feature = "zarr")]
        {
            serde_json::to_value(&self.ome_zarr).unwrap_or(Value::Null)
        }
        #[cfg(not(feature = "zarr"))]
        {
            Value::Null
        }
    }

    /// A DICOM folder's series as JSON; `null` for other files and without `dicom`.
    fn dicom_series_json(&self) -> Value {
        #[cfg(feature = "dicom")]
        {
            self.series
                .as_ref()
                .map(|(list, chosen)| {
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
                })
                .into()
        }
        #[cfg(not(feature = "dicom"))]
        {
            Value::Null
        }
    }

    /// The report as `volslice inspect --json` prints it (and `volslice.inspect` returns it):
    /// file, dims, voxels, spacing, extent, scalar_type, bytes, value_range, frame, oriented,
    /// orientation, world_from_voxel, histogram, default_transfer_function, label_map,
    /// labels, gpu_memory, ome_zarr, ome_zarr_level_read (the level the other keys describe:
    /// 0 unless level 0 is too large to read whole) and dicom_series.
    pub fn json(&self) -> Value {
        let v = &self.volume;
        let (lo, hi) = v.value_range();
        let o = v.orientation_or_axes();
        let quantiles: Map<String, Value> = QUANTILES
            .iter()
            .map(|&q| (format!("{}", q * 100.0), self.histogram.quantile(q).into()))
            .collect();
        json!({
            "file": self.path.display().to_string(),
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
            "ome_zarr": self.ome_zarr_json(),
            "ome_zarr_level_read": self.zarr_level,
            "dicom_series": self.dicom_series_json(),
        })
    }

    /// The report as `volslice inspect` prints it: lines for people, naming the command
    /// line's options where they change what is read or drawn.
    pub fn text(&self) -> String {
        use std::fmt::Write;
        let v = &self.volume;
        let [nx, ny, nz] = v.dims();
        let s = v.spacing();
        let e = v.extent();
        let (lo, hi) = v.value_range();
        let t = v.data().scalar_type();
        let bytes = v.data_bytes();
        let mut out = String::new();
        let _ = writeln!(out, "{}", self.path.display());
        #[cfg(feature = "dicom")]
        if let Some((list, chosen)) = &self.series {
            let _ = writeln!(
                out,
                "  DICOM series {} here, * read (--series N or --series UID picks one):",
                list.len()
            );
            for (n, s) in list.iter().enumerate() {
                let _ =
                    writeln!(
                    out,
                    "    {} {:>3}  {}  {}  \"{}\"  {} file{}, {} slices of {}x{} (Columns x Rows)",
                    if n == *chosen { "*" } else { " " },
                    s.index,
                    if s.uid.is_empty() { "(no SeriesInstanceUID)" } else { &s.uid },
                    if s.modality.is_empty() { "-" } else { &s.modality },
                    s.description,
                    s.files,
                    if s.files == 1 { "" } else { "s" },
                    s.slices,
                    s.columns,
                    s.rows
                );
            }
        }
        #[cfg(feature = "zarr")]
        if let Some(z) = &self.ome_zarr {
            let axes: Vec<&str> = z.axes.iter().map(|a| a.name.as_str()).collect();
            let _ = writeln!(
                out,
                "  OME-Zarr     NGFF {} on Zarr v{}, axes {}, {} level{} (--level N reads one; render reads by --lod-error; level {} below{}):",
                z.version,
                z.zarr_format,
                axes.join(" "),
                z.levels.len(),
                if z.levels.len() == 1 { "" } else { "s" },
                self.zarr_level.unwrap_or(0),
                if self.zarr_level.unwrap_or(0) > 0 {
                    ", the finest that fits in memory"
                } else {
                    ""
                }
            );
            for (i, l) in z.levels.iter().enumerate() {
                let _ = writeln!(
                    out,
                    "    {i}  `{}`  shape {:?}, chunks {:?}, scale {:?}, translation {:?}, {}, {:.1} MiB",
                    l.path,
                    l.shape,
                    l.chunk_shape,
                    l.scale,
                    l.translation,
                    l.data_type,
                    l.bytes as f64 / (1u64 << 20) as f64
                );
            }
        }
        let _ = writeln!(
            out,
            "  dims         {nx} x {ny} x {nz} ({} voxels), {} ({:.1} MiB)",
            v.voxel_count(),
            t.name(),
            bytes as f64 / (1u64 << 20) as f64
        );
        let _ = writeln!(out, "  values       {lo} .. {hi}");
        let _ = writeln!(
            out,
            "  spacing      {} x {} x {} (extent {} x {} x {})",
            g(s.x),
            g(s.y),
            g(s.z),
            g(e.x),
            g(e.y),
            g(e.z)
        );
        let o = v.orientation_or_axes();
        let _ = writeln!(
            out,
            "  orientation  {} in RAS+{}",
            o.axis_code(),
            if v.orientation().is_some() {
                ""
            } else {
                " (none in the file: the voxel axes are taken as R, A, S, centred on the box)"
            }
        );
        let _ = writeln!(out, "  world_from_voxel (voxel centres to RAS+ mm):");
        for row in self.matrix() {
            let _ = writeln!(
                out,
                "    [{:>12.5} {:>12.5} {:>12.5} {:>12.5} ]",
                row[0], row[1], row[2], row[3]
            );
        }
        let _ = write!(out, "  percentiles ");
        for q in QUANTILES {
            let _ = write!(out, " p{}={:.4}", q * 100.0, self.histogram.quantile(q));
        }
        if self.histogram.integer {
            let _ = writeln!(out, " (exact)");
        } else {
            let _ = writeln!(
                out,
                "\n               (from {BINS} bins of {:.4e}: each within one bin)",
                self.histogram.bin_width()
            );
        }
        match (&self.labels, v.voxel_count() as f64) {
            ((true, Some(counts)), n) => {
                let _ = writeln!(
                    out,
                    "  label map    yes (--labels auto): {} labels, voxels per label:",
                    counts.len()
                );
                for (value, voxels) in counts {
                    let _ = writeln!(
                        out,
                        "    {value:>8} {voxels:>12} ({:.2}%){}",
                        100.0 * *voxels as f64 / n,
                        self.segment_name(*value)
                            .map(|s| format!("  {s}"))
                            .unwrap_or_default()
                    );
                }
            }
            ((false, Some(counts)), _) => {
                let _ = writeln!(
                    out,
                    "  label map    no ({} distinct integer values; --labels on to take it for one)",
                    counts.len()
                );
            }
            _ => {}
        }
        let _ = writeln!(
            out,
            "  default transfer function: {}",
            match self.default_tf {
                _ if self.labels.0 => {
                    "categorical (distinct colours, the background hidden)".to_string()
                }
                Choice::Ct => "ct (values look like Hounsfield units)".to_string(),
                Choice::Mri { lo, hi } => format!(
                    "mri placed between p{} and p{} of the samples: {lo:.4} .. {hi:.4}",
                    presets::MRI_QUANTILES.0 * 100.0,
                    presets::MRI_QUANTILES.1 * 100.0
                ),
            }
        );
        let _ = writeln!(
            out,
            "  GPU memory between frames (volume, skipping grid, tables; framebuffers not \
             included), MiB:"
        );
        let _ = writeln!(
            out,
            "    {:<8} {}",
            "format",
            GPU_METHODS.map(|m| format!("{:>16}", m.name())).join("")
        );
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        for f in self.formats() {
            let cells: String = GPU_METHODS
                .iter()
                .map(|&m| {
                    let e = estimate_bytes(v.dims(), f, m);
                    format!(
                        "{:>10.2} {:>4.2}x",
                        mib(e.total()),
                        e.total() as f64 / bytes as f64
                    )
                })
                .collect();
            let _ = writeln!(out, "    {:<8} {cells}", f.name());
        }
        match &self.auto_format {
            Some(Ok((f, adapter))) => {
                let _ = writeln!(
                    out,
                    "    --volume-format auto picks {} on {adapter}",
                    f.name()
                );
            }
            Some(Err(e)) => {
                let _ = writeln!(out, "    --volume-format auto: no adapter here ({e})");
            }
            None => {}
        }
        out
    }
}

#[cfg(all(test, feature = "zarr"))]
mod tests {
    use crate::io::{OmeZarrAxis, OmeZarrInfo, OmeZarrLevel};

    fn level(side: u64) -> OmeZarrLevel {
        OmeZarrLevel {
            path: side.to_string(),
            shape: vec![side; 3],
            chunk_shape: vec![64; 3],
            scale: vec![1.0; 3],
            translation: vec![0.0; 3],
            data_type: "uint16".into(),
            bytes: side.pow(3) * 2,
        }
    }

    /// A level 0 past MAX_VOXELS (or the budget) gives way to the finest level that fits.
    #[test]
    fn inspect_reads_the_finest_level_that_fits() {
        let axis = |n: &str| OmeZarrAxis {
            name: n.into(),
            kind: "space".into(),
            unit: None,
        };
        let mut info = OmeZarrInfo {
            version: "0.5".into(),
            zarr_format: 3,
            name: None,
            axes: vec![axis("z"), axis("y"), axis("x")],
            levels: vec![level(64), level(32)],
        };
        assert_eq!(super::level_to_read(&info), 0);
        // 4096^3: 64 Gi voxels, past MAX_VOXELS whatever the memory.
        info.levels.insert(0, level(4096));
        assert_eq!(super::level_to_read(&info), 1);
    }
}
