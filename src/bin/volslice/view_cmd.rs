//! `volslice view`: the interactive viewer (cargo feature `viewer`).

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use volslice::gpu::FormatChoice;
use volslice::viewer::{self, Settings, ViewerOptions, VIEWER_METHODS};
use volslice::Method;

use crate::args::{parse_format, parse_size, SceneArgs};

/// Arguments of `volslice view`.
#[derive(Args, Debug)]
pub(crate) struct ViewArgs {
    /// A volume file to open (.nrrd, .nhdr, .nii, .nii.gz, .vti); the same as --volume.
    #[arg(conflicts_with_all = ["volume", "phantom"])]
    pub(crate) file: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Starting method: raycast, axis or view.
    #[arg(long, default_value = "raycast")]
    pub(crate) method: String,
    /// Framebuffer format: auto (rgba32float, composited in the shader where the device
    /// cannot blend it), rgba8unorm, rgba16float or rgba32float.
    #[arg(long, default_value = "auto")]
    pub(crate) format: String,
    /// Start with the panel's "aim at an error" on at this PSNR in dB over a unit range (RMSE
    /// = 10^(-dB/20): 40 dB is 1e-2; 12 to 100 dB): the step, classification and early
    /// termination of the selected method are chosen from probe frames (at most 128 pixels a
    /// side) and the device's cost model, calibrated on first use and cached as for `volslice
    /// render --target-psnr`; chosen again when the camera stops and when the target, method,
    /// transfer function, volume or clip and crop change. Composite mode only (another mode
    /// falls back to the explicit step, saying why).
    #[arg(long, value_name = "DB", allow_hyphen_values = true)]
    pub(crate) target_psnr: Option<f64>,
    /// For an OME-Zarr store: the most GPU memory, in MiB, the detail a still view reads may
    /// take beside the level shown whole (wgpu does not report an adapter's memory). A zoomed
    /// view reads the finest level whose window fits this and what the CPU memory budget
    /// leaves.
    #[arg(long, value_name = "MIB", default_value_t = volslice::viewer::DEFAULT_DETAIL_GPU_BUDGET >> 20)]
    pub(crate) gpu_memory_budget: u64,
    /// Window size WxH in pixels [default: 85% of the screen each way, at least 800x520
    /// where it has room].
    #[arg(long)]
    pub(crate) size: Option<String>,
    /// Self-test: drag the volume, switch the method, enable a clipping plane and a crop (and
    /// for a label map hide its first visible label), write a screenshot of the window to
    /// this PNG and exit (0 when the drag rotated, the switch took, and the cut, the crop and
    /// the hidden label each covered fewer pixels; with --target-psnr also when the last
    /// frame took the step chosen for the final scene, or the target was refused with a
    /// message).
    #[arg(long)]
    pub(crate) autotest: Option<PathBuf>,
}

pub(crate) fn run(mut a: ViewArgs) -> anyhow::Result<()> {
    if let Some(f) = a.file.take() {
        a.scene.volume = Some(f);
    }
    let method: Method = a.method.parse()?;
    if !VIEWER_METHODS.contains(&method) {
        bail!(
            "--method {}: the viewer offers raycast, axis and view",
            a.method
        );
    }
    let size = a.size.as_deref().map(parse_size).transpose()?;
    // Checked before the scene loads and the window opens.
    if let Some(db) = a.target_psnr {
        volslice::quality::Quality::target_psnr(db)?;
    }
    let loaded = a.scene.scene_for_view(size, false)?;
    let (scene, labels) = (loaded.scene, loaded.table);
    // An OME-Zarr store read by level of detail: still views refine from it.
    let lod = match (loaded.lod, a.scene.volume.as_ref()) {
        (Some(base), Some(path)) => Some(volslice::viewer::LodSource {
            store: volslice::io::lod::LodStore::open(path)?,
            selection: volslice::io::ZarrSelection {
                level: 0,
                time: a.scene.time.unwrap_or(0),
                channel: a.scene.channel.unwrap_or(0),
            },
            lod: a.scene.level_of_detail(false)?,
            base,
            gpu_budget: volslice::methods::budget_bytes("gpu-memory-budget", a.gpu_memory_budget)
                .with_context(|| format!("--gpu-memory-budget {}", a.gpu_memory_budget))?,
        }),
        _ => None,
    };
    eprintln!("volslice view: {}", SceneArgs::describe(&scene));
    let mut options = ViewerOptions::new(scene);
    // A label map's table, for the panel's Labels section (none where --tf replaced it: the
    // section then starts from the default table, the scene from --tf until the first edit).
    options.labels = labels;
    options.lod = lod;
    options.settings = Settings {
        method,
        format: match parse_format(&a.format)? {
            FormatChoice::Auto => Settings::default().format,
            FormatChoice::Fixed(f) => f,
        },
        shading: a.scene.shading,
        target_psnr_db: a.target_psnr,
        ..Settings::default()
    };
    // --mode and --iso start the viewer in that mode (its menu offers one isosurface: the
    // first value).
    let (mode, iso_value) = volslice::viewer::ViewerMode::of(options.scene.mode());
    options.settings.mode = mode;
    options.settings.iso_value = iso_value;
    // --clip (one plane: the panel's) and --crop start the panel's clip section there.
    options.settings = options.settings.with_scene(&options.scene)?;
    options.settings.validate()?;
    options.size = size;
    if let Some(p) = a.scene.volume.as_ref() {
        options.title = format!("volslice view - {}", p.display());
    }
    options.autotest = a.autotest;
    viewer::run(options)?;
    Ok(())
}
