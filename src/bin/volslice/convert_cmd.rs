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
    use volslice::VoxelBox;
    // Read a slab at a time (read_volume_window), so that a volume larger than memory
    // converts in bounded memory.
    let source = volslice::io::Source {
        raw: a.raw.as_deref(),
        series: None,
    };
    let info = source
        .info(&a.input)
        .with_context(|| format!("reading {}", a.input.display()))?;
    let read =
        |w: VoxelBox| -> volslice::Result<volslice::Volume> { source.read_window(&a.input, w) };
    let labels = match a.labels {
        crate::args::LabelsArg::On => true,
        crate::args::LabelsArg::Off => false,
        // Decided on the first slab of up to 64 slices (the volume need not fit in memory).
        crate::args::LabelsArg::Auto => {
            let [nx, ny, nz] = info.dims;
            let first = read(VoxelBox {
                lo: [0, 0, 0],
                hi: [nx, ny, nz.min(64)],
            })?;
            let slab = volslice::Volume::new(first.held().dims(), info.spacing, first.into_data())?;
            looks_like_labels(&slab)
        }
    };
    let kind = if labels {
        VolumeKind::Labels
    } else {
        VolumeKind::Scalar
    };
    if info.orientation.is_some() {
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
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {percent}% of {len} voxels, {eta} left")
            .expect("a valid template"),
    );
    let info = volslice::io::write_ome_zarr_from(
        &info,
        kind,
        |w| read(w).map(volslice::Volume::into_data),
        &a.output,
        options,
        |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
    )?;
    bar.finish_and_clear();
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
