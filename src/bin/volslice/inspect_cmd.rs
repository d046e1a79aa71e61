//! `volslice inspect`: what a volume file holds and how volslice will place and store it (the
//! report itself is the library's, `volslice::inspect::Report`, which `volslice.inspect` in
//! Python returns too).

use std::path::PathBuf;

use clap::Args;
use volslice::inspect::Report;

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

pub(crate) fn run(a: InspectArgs) -> anyhow::Result<()> {
    let mut report = Report::read(&a.path, a.raw.as_deref(), a.series.as_deref())?;
    if !a.no_gpu {
        report.pick_auto_format();
    }
    let text = if a.json {
        serde_json::to_string_pretty(&report.json())? + "\n"
    } else {
        report.text()
    };
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        // `volslice inspect ... | head` closes the pipe early: not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}
