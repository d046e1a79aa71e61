//! `volslice inspect`: what a volume file holds and how volslice will place and store it.

use std::path::PathBuf;

use clap::Args;
use volslice::gpu::VolumeFormat;
use volslice::io::DicomSeries;
use volslice::methods::estimate_bytes;
use volslice::scene::histogram::Histogram;
use volslice::scene::transfer::presets::{self, Choice};
use volslice::{Method, Volume};

/// The GPU methods, in the order `inspect` lists their memory.
const GPU_METHODS: [Method; 3] = [Method::Raycast, Method::ViewAligned, Method::AxisAligned];

/// Arguments of `volslice inspect`.
#[derive(Args, Debug)]
pub(crate) struct InspectArgs {
    /// The volume: .nrrd, .nhdr, .nii, .nii.gz, a DICOM series (a folder of its files, or one
    /// .dcm file), or a raw brick with --raw.
    pub(crate) path: PathBuf,
    /// Describes a raw file: DIMS:TYPE:SPACING[:ENDIAN], e.g. 256x256x128:u16:1x1x2:little.
    #[arg(long)]
    pub(crate) raw: Option<String>,
    /// The DICOM series to read from a folder holding several: its index as listed here (from
    /// 1) or its SeriesInstanceUID; by default the largest.
    #[arg(long, conflicts_with = "raw")]
    pub(crate) series: Option<String>,
    /// Print JSON (keys in docs/CONVENTIONS.md, "Patient orientation") instead of text.
    #[arg(long)]
    pub(crate) json: bool,
    /// Do not open a GPU to find the volume format `--volume-format auto` picks there.
    #[arg(long)]
    pub(crate) no_gpu: bool,
}

/// The quantiles the histogram summary lists.
const QUANTILES: [f64; 9] = [0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.995, 1.0];

/// Bins of the histogram the summary is computed from (for f32; integers get one per value):
/// the default transfer function's, so the summary shows the percentiles it was placed by.
const BINS: usize = presets::HISTOGRAM_BINS;

pub(crate) fn run(a: InspectArgs) -> anyhow::Result<()> {
    let volume = crate::args::read_volume(&a.path, a.raw.as_deref(), a.series.as_deref())?;
    let mut report = Report::of(&volume);
    report.segments = volslice::io::read_segment_table(&a.path)?;
    report.labels.0 |= report.segments.is_some();
    report.ome_zarr = volslice::io::read_ome_zarr_info(&a.path).ok();
    if report.ome_zarr.is_none() {
        report.series = dicom_series(&a)?;
    }
    if !a.no_gpu {
        // The format `--volume-format auto` picks depends on the device's measured filtering.
        report.auto_format = Some(
            volslice::gpu::GpuContext::new(&Default::default())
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
    let text = if a.json {
        serde_json::to_string_pretty(&report.json(&a.path))? + "\n"
    } else {
        report.text(&a.path)
    };
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // `volslice inspect ... | head` closes the pipe early: not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

/// The series of a DICOM folder or file and the position of the one read; `None` for other
/// formats.
fn dicom_series(a: &InspectArgs) -> anyhow::Result<Option<(Vec<DicomSeries>, usize)>> {
    if a.raw.is_some() {
        return Ok(None);
    }
    let list = match volslice::io::list_dicom_series(&a.path) {
        Ok(list) => list,
        // A file of another format (the volume was read, so a folder is DICOM).
        Err(_) if !a.path.is_dir() => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let chosen = volslice::io::choose_dicom_series(&a.path, &list, a.series.as_deref())?;
    Ok(Some((list, chosen)))
}

/// `x` to 7 significant digits, trailing zeros dropped (the f32 digits of most headers).
fn g(x: f64) -> String {
    let s = format!("{:.*e}", 6, x);
    let v: f64 = s.parse().unwrap_or(x);
    format!("{v}")
}

/// Everything `inspect` prints, computed once.
struct Report<'a> {
    volume: &'a Volume,
    histogram: Histogram,
    default_tf: Choice,
    /// The format `auto` picks on this machine's default adapter and the adapter, or why no
    /// adapter opened; `None` with `--no-gpu`.
    auto_format: Option<Result<(VolumeFormat, String), String>>,
    /// Whether `--labels auto` takes the volume for a label map, and its distinct values with
    /// their voxel counts (where its samples are integers and at most
    /// `labels::MAX_LABEL_SPAN + 1` distinct).
    labels: (bool, Option<Vec<(i64, u64)>>),
    /// The segments a 3D Slicer segmentation's header names.
    segments: Option<volslice::scene::labels::LabelTable>,
    /// A DICOM folder's series, and the position of the one read.
    series: Option<(Vec<DicomSeries>, usize)>,
    /// An OME-Zarr store's metadata (its levels; level 0 is the volume described).
    ome_zarr: Option<volslice::io::OmeZarrInfo>,
}

impl<'a> Report<'a> {
    fn of(volume: &'a Volume) -> Report<'a> {
        let histogram = Histogram::of_values(volume, BINS);
        Report {
            volume,
            default_tf: presets::choose(volume, &histogram),
            histogram,
            auto_format: None,
            segments: None,
            series: None,
            ome_zarr: None,
            labels: (
                volslice::scene::labels::looks_like_labels(volume),
                volslice::scene::labels::label_counts(
                    volume,
                    volslice::scene::labels::MAX_LABEL_SPAN as usize + 1,
                ),
            ),
        }
    }

    /// The formats that hold this volume without quantising it, and `f16` (which rounds, but
    /// every adapter filters it), most compact first.
    fn formats(&self) -> Vec<VolumeFormat> {
        VolumeFormat::ALL
            .into_iter()
            .filter(|f| *f == VolumeFormat::R16Float || f.exact_for(self.volume))
            .collect()
    }

    fn memory_json(&self) -> serde_json::Value {
        let dims = self.volume.dims();
        let formats: serde_json::Map<String, serde_json::Value> = self
            .formats()
            .into_iter()
            .map(|f| {
                let per: serde_json::Map<String, serde_json::Value> = GPU_METHODS
                    .iter()
                    .map(|&m| {
                        let e = estimate_bytes(dims, f, m);
                        (
                            m.name().to_string(),
                            serde_json::json!({"total": e.total(), "peak": e.peak}),
                        )
                    })
                    .collect();
                (f.name().to_string(), per.into())
            })
            .collect();
        let (auto, adapter) = match &self.auto_format {
            Some(Ok((f, a))) => (f.name().into(), a.clone().into()),
            _ => (serde_json::Value::Null, serde_json::Value::Null),
        };
        serde_json::json!({"auto_format": auto, "adapter": adapter, "formats": formats})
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

    fn json(&self, path: &std::path::Path) -> serde_json::Value {
        let v = self.volume;
        let (lo, hi) = v.value_range();
        let o = v.orientation_or_axes();
        let quantiles: serde_json::Map<String, serde_json::Value> = QUANTILES
            .iter()
            .map(|&q| (format!("{}", q * 100.0), self.histogram.quantile(q).into()))
            .collect();
        serde_json::json!({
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
                        serde_json::json!({"value": value, "voxels": voxels, "name": self.segment_name(value)})
                    })
                    .collect::<Vec<_>>()
            }),
            "gpu_memory": self.memory_json(),
            "ome_zarr": self.ome_zarr,
            "dicom_series": self.series.as_ref().map(|(list, chosen)| {
                list.iter()
                    .enumerate()
                    .map(|(n, s)| {
                        serde_json::json!({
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

    fn text(&self, path: &std::path::Path) -> String {
        use std::fmt::Write;
        let v = self.volume;
        let [nx, ny, nz] = v.dims();
        let s = v.spacing();
        let e = v.extent();
        let (lo, hi) = v.value_range();
        let t = v.data().scalar_type();
        let bytes = v.data_bytes();
        let mut out = String::new();
        let _ = writeln!(out, "{}", path.display());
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
        if let Some(z) = &self.ome_zarr {
            let axes: Vec<&str> = z.axes.iter().map(|a| a.name.as_str()).collect();
            let _ = writeln!(
                out,
                "  OME-Zarr     NGFF {} on Zarr v{}, axes {}, {} level{} (--level N reads one; level 0 below):",
                z.version,
                z.zarr_format,
                axes.join(" "),
                z.levels.len(),
                if z.levels.len() == 1 { "" } else { "s" }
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
