//! The interactive viewer (cargo feature `viewer`): a winit window rendering through wgpu, with
//! an egui control panel, in the spirit of the lecture's dat.GUI + stats.js viewer.
//!
//! - Trackball: drag rotates (orbit: azimuth and elevation), the wheel zooms, a right, middle
//!   or shift drag pans the target.
//! - Live switching between the GPU methods (ray casting, axis- and view-aligned slicing);
//!   sample distance, interpolation, opacity correction, shading, early termination and
//!   empty-space skipping; the framebuffer format (formats the device cannot blend into are
//!   greyed out). The CPU reference is not offered: it takes seconds per frame.
//! - Clipping: one plane (off by default; its normal by azimuth and elevation or the x, y, z
//!   and facing-the-camera presets, its offset over the volume's bounding radius, a flip; a
//!   ctrl drag in the view moves it) and a crop box (a voxel range per axis, re-uploaded only
//!   when the region changes): [`Settings::clip`], [`Settings::crop`].
//! - A transfer-function editor: control points over a log histogram of the data. For a label
//!   map, a "Labels" section instead ([`LabelEditor`]): each label's visibility, colour
//!   (linear RGB) and opacity, applied as the categorical transfer function of the edited
//!   [`LabelTable`](crate::scene::labels::LabelTable); the mode is composite only.
//! - A frame-time readout: the last 120 frames as bars, the last frame and their median. The
//!   viewer waits for the GPU every frame, so a frame time is the GPU's work, not its queueing.
//! - Files open from the command line (`volslice view FILE`) or by drag and drop.
//! - An OME-Zarr store is read by level of detail: the scene holds the coarsest level fine
//!   enough for the fitted view, whole, and a still view that needs a finer level reads its
//!   window on a worker thread and draws it ([`Refiner`]: coarse while moving, full detail
//!   when still, within the CPU memory budget).
//! - F12 (or P) writes a PNG of the window, UI included.
//! - While the camera moves the sample distance grows by [`Settings::interaction_factor`]
//!   (2 by default) and the frame after it stops refines. Every renderer corrects opacity for
//!   the distance it actually uses, so brightness holds across the change (tested).
//! - A quality target beside the step ([`Settings::target_psnr_db`], off by default; `volslice
//!   view --target-psnr DB`): "aim at an error" in dB, and the step, classification and early
//!   termination of the selected method are chosen by [`crate::quality::Chooser`] with the
//!   device's cost model ([`crate::quality::CostModel::load_or_calibrate`]; the first use
//!   calibrates, said on the status line, and is cached). The panel shows the choice
//!   ([`Aimed`]: method, classification, step, termination, estimated RMSE, probe time) and
//!   the step slider the chosen step, read-only. The viewer has no worker: the probes run on
//!   the UI thread, once per change of what the choice depends on ([`AimKey`]: the target,
//!   the method and the other image settings, the transfer function, the volume, the clip and
//!   crop, the trackball), and only once nothing is held ([`AimState`]: the camera still, no
//!   pointer button down), so the refinement when the camera stops is a new choice. Moving
//!   frames do not probe: they take the chosen step times the interaction factor, an error
//!   of about `target * factor^order` ([`Aimed::relaxed_error`]), which the panel shows. A
//!   refusal (another mode, axis-aligned slicing without interpolation, a label map fixed
//!   pre-integrated, a target no step reaches) is shown in the panel, and the frames take the
//!   explicit step.
//!
//! Every frame goes the same way: egui lays out the UI and turns input into camera and setting
//! changes; [`VolumeView`] draws the volume with the method's `encode` into an offscreen target
//! of the chosen format and composites it over black into an sRGB-encoded `rgba8unorm` texture
//! that egui shows; egui paints the whole window into a frame texture of the surface's size,
//! which is copied to the surface (and read back for screenshots).

mod app;
mod controls;
mod detail;
mod labels;
mod tf_editor;
mod volume_view;

use std::path::PathBuf;

pub use controls::{
    psnr_db, AimKey, AimState, AimStep, Aimed, ClipControl, FrameTimes, Histogram, Orbit, Settings,
    ViewerMode, MAX_ELEVATION_DEG, VIEWER_METHODS,
};
pub use detail::{LodSource, Refinement, Refiner, DEFAULT_DETAIL_GPU_BUDGET};
pub use labels::LabelEditor;
pub use tf_editor::TfEditor;
pub use volume_view::{ViewFrame, VolumeView, BACKGROUND, DISPLAY_FORMAT};

use crate::error::Result;
use crate::scene::labels::LabelTable;
use crate::scene::Scene;

/// What the viewer starts with.
#[derive(Clone, Debug)]
pub struct ViewerOptions {
    /// The scene (its camera is the trackball's starting point).
    pub scene: Scene,
    /// The starting settings.
    pub settings: Settings,
    /// For a label map, the table its "Labels" section starts from (the one the scene's
    /// transfer function was made from); `None` takes [`LabelTable::default_for`] the volume.
    /// The scene's transfer function is kept until the first edit. Refused at start for a
    /// scalar volume.
    pub labels: Option<LabelTable>,
    /// Window size in physical pixels; `None` suits it to the screen ([`window_size_for`]).
    pub size: Option<(u32, u32)>,
    /// Window title.
    pub title: String,
    /// Self-test: after startup, drag the volume and switch the method through the viewer's
    /// input paths, write a screenshot of the window here, and return.
    pub autotest: Option<PathBuf>,
    /// wgpu validation; `None` is on in debug builds.
    pub validation: Option<bool>,
    /// The OME-Zarr store the scene's level was read from by level of detail: still views
    /// that need a finer level read its window ([`Refiner`]).
    pub lod: Option<LodSource>,
}

impl ViewerOptions {
    /// A window suited to the screen on `scene` with the default settings.
    pub fn new(scene: Scene) -> ViewerOptions {
        ViewerOptions {
            scene,
            settings: Settings::default(),
            labels: None,
            size: None,
            title: "volslice view".into(),
            autotest: None,
            validation: None,
            lod: None,
        }
    }
}

/// The window size the viewer opens at on a screen of `screen` physical pixels (`None`:
/// unknown): 85% of it each way, so that the panel and a large view fit with the desktop's
/// bars around them, at least 800x520 where the screen has room (the panel's 270 pixels and a
/// useful view), 1024x640 where the screen is unknown.
pub fn window_size_for(screen: Option<(u32, u32)>) -> (u32, u32) {
    let Some((sw, sh)) = screen.filter(|&(w, h)| w > 0 && h > 0) else {
        return (1024, 640);
    };
    let fit = |s: u32, min: u32| ((f64::from(s) * 0.85) as u32).max(min.min(s));
    (fit(sw, 800), fit(sh, 520))
}

/// Opens the window and runs until it closes (or the self-test ends). Needs a display
/// (X11; on Wayland through XWayland): fails with [`crate::Error::Window`] without one.
pub fn run(options: ViewerOptions) -> Result<()> {
    app::run(options)
}
