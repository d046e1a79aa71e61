//! `volslice convert`: a volume file to a multiscale OME-Zarr store.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

/// Arguments of `volslice convert`.
#[derive(Args, Debug)]
pub(crate) struct ConvertArgs {
    /// The volume to convert: any file `--volume` reads (NRRD, NIfTI, VTI, DICOM, OME-Zarr),
    /// or a raw brick with --raw.
    pub(crate) input: PathBuf,
    /// The OME-Zarr store to write (a new folder, by convention `NAME.ome.zarr`): NGFF v0.5
    /// on Zarr v3, zstd-compressed chunks, one level per halving until the coarsest fits one
    /// chunk (2x2x2 means for scalars, the most common label for label maps).
    pub(crate) output: PathBuf,
    /// Describes a raw input: DIMS:TYPE:SPACING[:ENDIAN], e.g. 256x256x128:u16:1x1x2:little.
    #[arg(long)]
    pub(crate) raw: Option<String>,
    /// Chunk edge in voxels (cubes, cut at the edges).
    #[arg(long, default_value_t = 64)]
    pub(crate) chunk: u32,
    /// The most levels to write, the finest included.
    #[arg(long, default_value_t = 8)]
    pub(crate) levels: usize,
    /// Write the levels of a label map by the most common label (default: when the input is
    /// taken for a label map, as `--labels auto` decides).
    #[arg(long, value_enum, default_value_t = crate::args::LabelsArg::Auto)]
    pub(crate) labels: crate::args::LabelsArg,
}

pub(crate) fn run(a: ConvertArgs) -> anyhow::Result<()> {
    use volslice::scene::labels::{looks_like_labels, VolumeKind};
    let volume = crate::args::read_volume(&a.input, a.raw.as_deref(), None)
        .with_context(|| format!("reading {}", a.input.display()))?;
    let labels = match a.labels {
        crate::args::LabelsArg::On => true,
        crate::args::LabelsArg::Off => false,
        crate::args::LabelsArg::Auto => volume.is_labels() || looks_like_labels(&volume),
    };
    let kind = if labels {
        VolumeKind::Labels
    } else {
        VolumeKind::Scalar
    };
    let volume = volume.with_kind(kind)?;
    if volume.orientation().is_some() {
        log::warn!(
            "{}: its patient orientation is not written (OME-Zarr v0.5 has none), only its spacing",
            a.input.display()
        );
    }
    let options = volslice::io::ZarrWriteOptions {
        chunk: a.chunk,
        max_levels: a.levels,
    };
    let start = std::time::Instant::now();
    let info = volslice::io::write_ome_zarr(&volume, &a.output, options)?;
    for (i, l) in info.levels.iter().enumerate() {
        println!(
            "level {i}: {:?} voxels (z, y, x), chunks {:?}, scale {:?}, {} bytes of {}",
            l.shape, l.chunk_shape, l.scale, l.bytes, l.data_type
        );
    }
    println!(
        "wrote {} ({} levels{}) in {:.2} s",
        a.output.display(),
        info.levels.len(),
        if labels { ", label map" } else { "" },
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
