//! The viewer's state that needs no window: render settings, the orbit trackball, frame times.

use std::collections::VecDeque;
use std::sync::{Arc, Weak};
use std::time::Duration;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::gpu::TargetFormat;
use crate::methods::{AllOptions, MethodConfig};
use crate::quality::{Choice, Quality};
use crate::render::{FrameSpec, Method};
use crate::scene::camera::{Camera, Projection};
use crate::scene::classification::ClassificationChoice;
use crate::scene::clip::ClipPlane;
use crate::scene::mode::{Isosurface, RenderMode};
use crate::scene::optics::Light;
use crate::scene::optics::{OpacityCorrection, Termination};
use crate::scene::preintegration::Classification;
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::{Volume, VoxelBox};
use crate::scene::Scene;

/// The GPU methods the viewer offers; the CPU reference is far too slow to be interactive.
pub const VIEWER_METHODS: [Method; 3] = [Method::Raycast, Method::AxisAligned, Method::ViewAligned];

/// What the control panel sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The rendering method (one of [`VIEWER_METHODS`]).
    pub method: Method,
    /// Framebuffer format the volume is composited into.
    pub format: TargetFormat,
    /// Sample (ray casters) or slice (slicers) distance in units of the smallest voxel spacing:
    /// the step of every frame without a quality target, and where a target is refused.
    pub sample_distance_voxels: f64,
    /// A quality target as a PSNR in dB over a unit range (RMSE `10^(-dB / 20)` per channel of
    /// premultiplied RGBA against the f64 reference; `None`, the default: off). While it is
    /// set, the step, the classification and early termination of the frames are chosen for
    /// the selected method by `volslice::quality::Chooser` ([`Aimed`], [`AimState`]).
    pub target_psnr_db: Option<f64>,
    /// Axis-aligned: two-slice interpolation between layers.
    pub interpolation: bool,
    /// Opacity correction for the real distance along each ray (`Auto`), or none (`Off`).
    pub opacity_correction: bool,
    /// Gradient shading with the default headlight.
    pub shading: bool,
    /// Early termination at the threshold that follows the step ([`Termination::Auto`]): the
    /// ray caster stops rays, the slicers composite front to back and cull.
    pub early_termination: bool,
    /// Empty-space skipping (every GPU method).
    pub empty_space_skipping: bool,
    /// Classification (every GPU method): chosen per scene (`Auto`), or fixed.
    pub classification: ClassificationChoice,
    /// While the camera moves, the sample distance is multiplied by this (1: no quality drop).
    /// Opacity correction uses the real distance, so brightness holds across the change.
    pub interaction_factor: f64,
    /// What the rays' samples become ([`RenderMode`]).
    pub mode: ViewerMode,
    /// The isosurface value in data units, in [`ViewerMode::Isosurface`] (`None`: the middle of
    /// the volume's value range).
    pub iso_value: Option<f64>,
    /// The panel's clipping plane ([`ClipControl`]; off by default).
    pub clip: ClipControl,
    /// The crop box in voxels of the whole volume ([`Scene::with_crop`]; `None`: the whole
    /// volume). Applied only when it changes, since a new region re-uploads its voxels.
    pub crop: Option<VoxelBox>,
}

/// The panel's one clipping plane: its normal by azimuth and elevation in the world frame (the
/// camera's convention with the world axes: azimuth 0, elevation 0 is +Z, azimuth 90 is +X,
/// elevation 90 is +Y), its offset along the normal, and which side is kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipControl {
    /// Whether the plane cuts the scene.
    pub enabled: bool,
    /// Azimuth of the normal in degrees (about +Y, from +Z toward +X).
    pub azimuth_deg: f64,
    /// Elevation of the normal in degrees (toward +Y), in `[-90, 90]`.
    pub elevation_deg: f64,
    /// The plane's signed distance from the world origin (the whole volume's centre) along the
    /// normal, in world units; the panel's slider spans the whole volume's bounding radius.
    pub offset: f64,
    /// Keeps the other side: `n . p >= offset` instead of `n . p <= offset`.
    pub flip: bool,
}

impl Default for ClipControl {
    fn default() -> Self {
        ClipControl {
            enabled: false,
            azimuth_deg: 90.0,
            elevation_deg: 0.0,
            offset: 0.0,
            flip: false,
        }
    }
}

impl ClipControl {
    /// The control with its normal along `n` (world frame; azimuth and elevation as the
    /// normal's direction, the offset and the rest kept). Refused: a zero or non-finite `n`.
    pub fn with_normal(self, n: DVec3) -> Result<ClipControl> {
        let len = n.length();
        if !(n.is_finite() && len > 0.0) {
            return Err(Error::param(
                "clip normal",
                format!("{},{},{} must be finite and non-zero", n.x, n.y, n.z),
            ));
        }
        let n = n / len;
        Ok(ClipControl {
            azimuth_deg: n.x.atan2(n.z).to_degrees(),
            elevation_deg: n.y.clamp(-1.0, 1.0).asin().to_degrees(),
            ..self
        })
    }

    /// The unit normal of [`ClipControl::azimuth_deg`] and [`ClipControl::elevation_deg`]
    /// (before [`ClipControl::flip`]).
    pub fn normal(&self) -> DVec3 {
        let (az, el) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos())
    }

    /// The plane the scene gets (`None` while disabled): keeps `n . p <= offset`, or with
    /// [`ClipControl::flip`] the other side. Refused: non-finite angles or offset.
    pub fn plane(&self) -> Result<Option<ClipPlane>> {
        if !self.enabled {
            return Ok(None);
        }
        for (name, v) in [
            ("clip azimuth", self.azimuth_deg),
            ("clip elevation", self.elevation_deg),
            ("clip offset", self.offset),
        ] {
            if !v.is_finite() {
                return Err(Error::param(name, format!("{v} is not finite")));
            }
        }
        let sign = if self.flip { -1.0 } else { 1.0 };
        ClipPlane::new(sign * self.normal(), sign * self.offset).map(Some)
    }
}

/// The rendering modes the viewer offers: [`RenderMode`] without its values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ViewerMode {
    /// Compositing.
    #[default]
    Composite,
    /// Maximum intensity projection.
    Maximum,
    /// Minimum intensity projection.
    Minimum,
    /// The mean along each ray.
    Average,
    /// One isosurface ([`Settings::iso_value`]).
    Isosurface,
}

impl ViewerMode {
    /// Every mode, in the menu's order.
    pub const ALL: [ViewerMode; 5] = [
        ViewerMode::Composite,
        ViewerMode::Maximum,
        ViewerMode::Minimum,
        ViewerMode::Average,
        ViewerMode::Isosurface,
    ];

    /// The command line's name (`--mode`).
    pub fn name(self) -> &'static str {
        crate::scene::mode::MODE_NAMES[self as usize]
    }

    /// The viewer's mode for a scene's, with an isosurface's first value.
    pub fn of(mode: &RenderMode) -> (ViewerMode, Option<f64>) {
        match mode {
            RenderMode::Composite => (ViewerMode::Composite, None),
            RenderMode::Maximum => (ViewerMode::Maximum, None),
            RenderMode::Minimum => (ViewerMode::Minimum, None),
            RenderMode::Average => (ViewerMode::Average, None),
            RenderMode::Isosurface(iso) => (ViewerMode::Isosurface, iso.values().first().copied()),
        }
    }
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            method: Method::Raycast,
            // What `--format auto` resolves to: composited in the shader where the device
            // cannot blend it.
            format: TargetFormat::Rgba32Float,
            sample_distance_voxels: 0.5,
            target_psnr_db: None,
            interpolation: true,
            opacity_correction: true,
            shading: false,
            early_termination: true,
            empty_space_skipping: true,
            classification: ClassificationChoice::Auto,
            interaction_factor: 2.0,
            mode: ViewerMode::Composite,
            iso_value: None,
            clip: ClipControl::default(),
            crop: None,
        }
    }
}

impl Settings {
    /// Checks the values a user can set.
    pub fn validate(&self) -> Result<()> {
        if !VIEWER_METHODS.contains(&self.method) {
            return Err(Error::param(
                "method",
                format!(
                    "{} is not interactive; use raycast, axis or view",
                    self.method.name()
                ),
            ));
        }
        if !(self.sample_distance_voxels.is_finite() && self.sample_distance_voxels > 0.0) {
            return Err(Error::param(
                "sample distance",
                format!("{} voxels must be positive", self.sample_distance_voxels),
            ));
        }
        if !(self.interaction_factor.is_finite() && self.interaction_factor >= 1.0) {
            return Err(Error::param(
                "interaction factor",
                format!("{} must be at least 1", self.interaction_factor),
            ));
        }
        self.target_rmse()?;
        Ok(())
    }

    /// The quality target as an RMSE ([`Settings::target_psnr_db`] through
    /// [`Quality::target_psnr`]; `None` while off). Refused: a PSNR outside the range the
    /// chooser accepts, or not finite.
    pub fn target_rmse(&self) -> Result<Option<f64>> {
        match self.target_psnr_db {
            None => Ok(None),
            Some(db) => Ok(Quality::target_psnr(db)?.target()),
        }
    }

    /// The methods and classifications a quality target chooses among for `scene`: the
    /// selected method, and the classifications the setting leaves
    /// ([`crate::quality::candidates`], as `volslice render --target-psnr --method M` takes
    /// them) that the scene allows (a label map or an overlay is post-classified only).
    /// Refused before any probe, with the reason: a mode other than composite, and
    /// axis-aligned slicing without the two-slice interpolation (its error does not fall with
    /// the step).
    pub fn aim_candidates(&self, scene: &Scene) -> Result<(Vec<Method>, Vec<Classification>)> {
        if self.mode != ViewerMode::Composite {
            return Err(Error::param(
                "target-psnr",
                format!(
                    "the {} mode has no error to aim at (composite only): the frames take the \
                     explicit sample distance",
                    self.mode.name()
                ),
            ));
        }
        if let Some(why) = crate::quality::not_convergent(&self.options(), self.method) {
            return Err(Error::param(
                "target-psnr",
                format!("{why}; turn the interpolation on"),
            ));
        }
        let (methods, mut classifications) =
            crate::quality::candidates(Some(self.method), self.classification)?;
        classifications.retain(|&c| crate::scene::labels::check_scene(scene, c.into()).is_ok());
        if classifications.is_empty() {
            crate::scene::labels::check_scene(scene, self.classification)?;
            return Err(Error::param(
                "classification",
                "no classification can aim at this scene",
            ));
        }
        Ok((methods, classifications))
    }

    /// Every method's options as the panel sets them (what a quality target's probes render
    /// with, `volslice::quality::Chooser`'s base).
    pub fn options(&self) -> AllOptions {
        let mut o = AllOptions::default();
        o.axis_aligned.interpolation = self.interpolation;
        for m in VIEWER_METHODS {
            match self.configure(o.config(m)) {
                MethodConfig::Reference(r) => o.reference = r,
                MethodConfig::Raycast(r) => o.raycast = r,
                MethodConfig::AxisAligned(a) => o.axis_aligned = a,
                MethodConfig::ViewAligned(v) => o.view_aligned = v,
            }
        }
        o
    }

    /// `c` with the panel's format, opacity correction, early termination, skipping and
    /// classification.
    fn configure(&self, c: MethodConfig) -> MethodConfig {
        let correction = if self.opacity_correction {
            OpacityCorrection::Auto
        } else {
            OpacityCorrection::Off
        };
        c.with_format(self.format)
            .with_opacity_correction(correction)
            .with_early_termination(if self.early_termination {
                Termination::Auto
            } else {
                Termination::Off
            })
            .with_empty_space_skipping(self.empty_space_skipping)
            .with_classification(self.classification)
    }

    /// The method and options the renderer is built with (the ones a renderer fixes at
    /// construction); the rest are the library's defaults.
    pub fn config(&self) -> MethodConfig {
        self.options().config(self.method)
    }

    /// The configuration of a frame: [`Settings::config`], with the classification and the
    /// early termination of `aimed` where it is a choice for the selected method.
    pub fn frame_config(&self, aimed: Option<&Aimed>) -> MethodConfig {
        match aimed.filter(|a| a.method == self.method) {
            None => self.config(),
            Some(a) => self
                .config()
                .with_early_termination(Termination::At(a.termination))
                .with_classification(a.classification),
        }
    }

    /// World-unit sample distance for `scene`, coarser by [`Settings::interaction_factor`]
    /// while `interacting`.
    pub fn sample_distance(&self, scene: &Scene, interacting: bool) -> f64 {
        self.frame_sample_distance(scene, interacting, None)
    }

    /// The step of a frame in voxels: `aimed`'s where it is a choice for the selected method,
    /// else [`Settings::sample_distance_voxels`].
    pub fn step_voxels(&self, aimed: Option<&Aimed>) -> f64 {
        aimed
            .filter(|a| a.method == self.method)
            .map_or(self.sample_distance_voxels, |a| a.step_voxels)
    }

    /// World-unit sample distance of a frame of `scene`: [`Settings::step_voxels`], coarser by
    /// [`Settings::interaction_factor`] while `interacting` (with a choice, the relaxed target
    /// of [`Aimed::relaxed_error`]: no probe while the camera moves).
    pub fn frame_sample_distance(
        &self,
        scene: &Scene,
        interacting: bool,
        aimed: Option<&Aimed>,
    ) -> f64 {
        let d = self.step_voxels(aimed) * scene.volume().min_spacing();
        if interacting {
            d * self.interaction_factor
        } else {
            d
        }
    }

    /// The frame spec of a `width x height` view.
    pub fn frame_spec(
        &self,
        scene: &Scene,
        width: u32,
        height: u32,
        interacting: bool,
    ) -> FrameSpec {
        FrameSpec::new(width, height).with_sample_distance(self.sample_distance(scene, interacting))
    }

    /// The rendering mode for `scene` (its isosurface value defaults to the middle of the
    /// whole volume's value range, so that a crop does not move it).
    pub fn render_mode(&self, scene: &Scene) -> Result<RenderMode> {
        Ok(match self.mode {
            ViewerMode::Composite => RenderMode::Composite,
            ViewerMode::Maximum => RenderMode::Maximum,
            ViewerMode::Minimum => RenderMode::Minimum,
            ViewerMode::Average => RenderMode::Average,
            ViewerMode::Isosurface => {
                let (lo, hi) = scene.whole_volume().value_range();
                let v = self.iso_value.unwrap_or(0.5 * (lo + hi));
                RenderMode::Isosurface(Isosurface::new(&[v])?)
            }
        })
    }

    /// Applies the scene-side settings (shading, the rendering mode, the clipping plane and
    /// the crop) to `scene`. The crop is applied only when its region differs from the
    /// scene's (a new region re-uploads the region's voxels); the plane only when it changed.
    /// On an error the scene keeps what it had for the failing setting.
    pub fn apply_to_scene(&self, scene: &mut Scene) -> Result<()> {
        let want = self.shading.then(Light::default);
        if scene.light() != want {
            scene.set_light(want);
        }
        let mode = self.render_mode(scene)?;
        if *scene.mode() != mode {
            scene.set_mode(mode);
        }
        let dims = scene.whole_volume().dims();
        let crop = self.crop.filter(|c| !c.is_whole(dims));
        if scene.crop() != crop {
            let region = crop.unwrap_or(VoxelBox::whole(dims));
            *scene = scene.clone().with_crop(region)?;
        }
        let planes: Vec<ClipPlane> = self.clip.plane()?.into_iter().collect();
        if scene.clip_planes() != planes.as_slice() {
            *scene = scene.clone().with_clip_planes(planes)?;
        }
        Ok(())
    }

    /// The settings for a scene the viewer starts with: its clipping plane (the viewer has
    /// one: refused when the scene has more) and its crop taken into the panel.
    pub fn with_scene(self, scene: &Scene) -> Result<Settings> {
        let planes = scene.clip_planes();
        if planes.len() > 1 {
            return Err(Error::param(
                "clip",
                format!(
                    "{} planes: the viewer's panel has one clipping plane",
                    planes.len()
                ),
            ));
        }
        let clip = match planes.first() {
            Some(p) => ClipControl {
                enabled: true,
                offset: p.distance(),
                flip: false,
                ..self.clip.with_normal(p.normal())?
            },
            None => self.clip,
        };
        Ok(Settings {
            clip,
            crop: scene.crop(),
            ..self
        })
    }
}

/// An RMSE as a PSNR in dB over a unit range, `-20 log10(rmse)`.
pub fn psnr_db(rmse: f64) -> f64 {
    -20.0 * rmse.log10()
}

/// What a quality target chose for the frames ([`Settings::target_psnr_db`]): the chosen
/// candidate of a [`Choice`], as the panel shows it and the frames use it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aimed {
    /// The target RMSE.
    pub target: f64,
    /// The method it was chosen for (the selected one: a choice for another is not used).
    pub method: Method,
    /// The chosen classification.
    pub classification: Classification,
    /// The chosen step, in units of the smallest voxel spacing.
    pub step_voxels: f64,
    /// The chosen early-termination threshold.
    pub termination: f32,
    /// The estimated RMSE of a frame at the chosen step (about half the target).
    pub estimated_rmse: f64,
    /// The convergence order the estimate measured: the error goes as `step^order`.
    pub order: f64,
    /// The probe frames' size.
    pub probe_size: (u32, u32),
    /// Time spent rendering the probes.
    pub probe_time: Duration,
}

impl Aimed {
    /// The chosen candidate of `choice`, its step over `voxel` (the scene's smallest voxel
    /// spacing).
    pub fn from_choice(choice: &Choice, voxel: f64) -> Aimed {
        let b = choice.best();
        Aimed {
            target: choice.target,
            method: b.method,
            classification: b.classification,
            step_voxels: b.sample_distance / voxel,
            termination: b.termination,
            estimated_rmse: b.estimate.map_or(f64::NAN, |e| e.rmse),
            order: b
                .estimate
                .map_or(crate::measure::estimate::MIN_ORDER, |e| e.order),
            probe_size: choice.probe_size,
            probe_time: choice.probe_time,
        }
    }

    /// The error a frame at `factor` times the chosen step is estimated at: about
    /// `target * factor^order` (the error grows as the step to the order the probes measured).
    /// What the viewer's moving frames relax the target to, without probing.
    pub fn relaxed_error(&self, factor: f64) -> f64 {
        self.target * factor.max(1.0).powf(self.order)
    }
}

/// What a quality choice depends on: the settings that shape the image (the step, the
/// interaction factor and early termination left out: the target chooses those), the
/// transfer function, the volume and the trackball. When it changes, the viewer chooses again
/// ([`AimState`]).
#[derive(Clone, Debug)]
pub struct AimKey {
    settings: Settings,
    transfer: TransferFunction,
    volume: Weak<Volume>,
    orbit: Orbit,
}

impl AimKey {
    /// The key of `settings` on `scene` seen through `orbit`.
    pub fn new(settings: &Settings, scene: &Scene, orbit: &Orbit) -> AimKey {
        let neutral = Settings::default();
        AimKey {
            settings: Settings {
                sample_distance_voxels: neutral.sample_distance_voxels,
                interaction_factor: neutral.interaction_factor,
                early_termination: neutral.early_termination,
                ..*settings
            },
            transfer: scene.transfer_function().clone(),
            // Weak: the allocation outlives the volume, so a new volume never takes its
            // address and passes for the old one.
            volume: Arc::downgrade(scene.volume_arc()),
            orbit: *orbit,
        }
    }
}

impl PartialEq for AimKey {
    fn eq(&self, other: &AimKey) -> bool {
        self.settings == other.settings
            && self.transfer == other.transfer
            && Weak::ptr_eq(&self.volume, &other.volume)
            && self.orbit == other.orbit
    }
}

/// What the viewer does about the quality target this frame ([`AimState::next`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AimStep {
    /// Keep the last outcome (nothing changed, or the camera moves or a pointer is held).
    Keep,
    /// Something changed: say that a choice (and, the first time, a calibration) is coming
    /// and draw another frame, since the choice blocks the window.
    Announce,
    /// Draw the frame that shows the announcement (this frame's panel was laid out after the
    /// last one's announcement), then choose on the next.
    Wait,
    /// Choose now ([`AimState::finish`] with the outcome).
    Choose,
}

/// When the viewer chooses for its quality target: once for each [`AimKey`] it is asked
/// for, once nothing is held (the camera still and no pointer button down, so that a drag of
/// the camera, a slider or a control point is one choice when it ends), after a frame that
/// shows it is coming (the panel is laid out before a frame decides, so the announcement made
/// on one frame is on screen at the end of the next, and the choice is made on the third). A refusal is kept for its key like a choice: it is
/// not probed again until something changes.
#[derive(Clone, Debug, Default)]
pub struct AimState {
    made_for: Option<AimKey>,
    outcome: Option<std::result::Result<Aimed, String>>,
    /// Frames since the announcement of the choice to come (0: none pending).
    announced: u8,
}

impl AimState {
    /// What to do this frame for `now`, `held` while the camera moves or a pointer button is
    /// down.
    pub fn next(&mut self, now: &AimKey, held: bool) -> AimStep {
        if held || self.made_for.as_ref() == Some(now) {
            return AimStep::Keep;
        }
        self.announced = self.announced.saturating_add(1);
        match self.announced {
            1 => AimStep::Announce,
            2 => AimStep::Wait,
            _ => AimStep::Choose,
        }
    }

    /// Records the outcome of the choice made for `key`: the choice, or the refusal's message.
    pub fn finish(&mut self, key: AimKey, outcome: std::result::Result<Aimed, String>) {
        self.made_for = Some(key);
        self.outcome = Some(outcome);
        self.announced = 0;
    }

    /// The last choice, where it is one for `method`.
    pub fn aimed(&self, method: Method) -> Option<&Aimed> {
        match &self.outcome {
            Some(Ok(a)) if a.method == method => Some(a),
            _ => None,
        }
    }

    /// The last refusal's message, if the last outcome was one.
    pub fn refusal(&self) -> Option<&str> {
        match &self.outcome {
            Some(Err(e)) => Some(e),
            _ => None,
        }
    }

    /// Whether the last outcome was made for `key`.
    pub fn is_for(&self, key: &AimKey) -> bool {
        self.made_for.as_ref() == Some(key)
    }

    /// Whether a choice has been announced and not yet made.
    pub fn is_pending(&self) -> bool {
        self.announced > 0
    }
}

/// An orbit trackball: dragging turns azimuth and elevation, the wheel zooms, a secondary drag
/// pans the target in the image plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Azimuth in degrees.
    pub azimuth_deg: f64,
    /// Elevation in degrees, kept inside `[-89, 89]` so the image's up vector stays put.
    pub elevation_deg: f64,
    /// Magnification over the fitted view (> 0).
    pub zoom: f64,
    /// The point orbited and looked at.
    pub target: DVec3,
    /// Degrees per pixel of drag.
    pub degrees_per_pixel: f64,
}

/// Elevation limit of the trackball in degrees.
pub const MAX_ELEVATION_DEG: f64 = 89.0;

impl Orbit {
    /// The trackball starting from `camera`'s angles and target.
    pub fn from_camera(camera: &Camera) -> Orbit {
        Orbit {
            azimuth_deg: camera.azimuth_deg,
            elevation_deg: camera
                .elevation_deg
                .clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG),
            zoom: 1.0,
            target: camera.target,
            degrees_per_pixel: 0.4,
        }
    }

    /// A drag of `(dx, dy)` pixels (x right, y down): the volume follows the pointer.
    pub fn rotate(&mut self, dx: f64, dy: f64) {
        if !(dx.is_finite() && dy.is_finite()) {
            return;
        }
        self.azimuth_deg = (self.azimuth_deg - dx * self.degrees_per_pixel).rem_euclid(360.0);
        self.elevation_deg = (self.elevation_deg + dy * self.degrees_per_pixel)
            .clamp(-MAX_ELEVATION_DEG, MAX_ELEVATION_DEG);
    }

    /// Wheel zoom: `steps` > 0 magnifies, each step by 10 %.
    pub fn zoom_by(&mut self, steps: f64) {
        if steps.is_finite() {
            self.zoom = (self.zoom * 1.1f64.powf(steps)).clamp(0.05, 100.0);
        }
    }

    /// A pan of `(dx, dy)` pixels in a `height`-pixel view of `camera` (the camera as
    /// [`Orbit::camera`] made it): the point under the pointer stays under it.
    pub fn pan(&mut self, camera: &Camera, radius: f64, width: u32, height: u32, dx: f64, dy: f64) {
        let Ok(f) = camera.frame(radius, width.max(1), height.max(1)) else {
            return;
        };
        // World units per pixel at the target's depth.
        let depth = if f.perspective {
            (f.eye - camera.target).length()
        } else {
            1.0
        };
        let per_px = 2.0 * f.half_height * depth / f64::from(height.max(1));
        let shift = (-dx * f.right + dy * f.up) * per_px;
        if shift.is_finite() {
            self.target += shift;
        }
    }

    /// `base` (for the projection and near plane) turned, zoomed and panned by the trackball
    /// for a volume of bounding radius `radius` seen in a `width x height` view.
    pub fn camera(&self, base: &Camera, radius: f64, width: u32, height: u32) -> Camera {
        let mut c = Camera {
            azimuth_deg: self.azimuth_deg,
            elevation_deg: self.elevation_deg,
            target: self.target,
            ..*base
        };
        let aspect = f64::from(width.max(1)) / f64::from(height.max(1));
        match base.projection {
            Projection::Orthographic { height: h } => {
                let fit = h.unwrap_or(2.0 * radius / aspect.min(1.0));
                c.projection = Projection::Orthographic {
                    height: Some(fit / self.zoom),
                };
            }
            Projection::Perspective { .. } => {
                let fit = base
                    .frame(radius, width.max(1), height.max(1))
                    .map(|f| (f.eye - base.target).length())
                    .unwrap_or(4.0 * radius);
                c.distance = Some(fit / self.zoom);
            }
        }
        c
    }
}

/// The last frame times, as stats.js shows them.
#[derive(Clone, Debug)]
pub struct FrameTimes {
    times: VecDeque<Duration>,
    capacity: usize,
}

impl FrameTimes {
    /// Keeps the last `capacity` frames (at least 1).
    pub fn new(capacity: usize) -> FrameTimes {
        FrameTimes {
            times: VecDeque::with_capacity(capacity.max(1)),
            capacity: capacity.max(1),
        }
    }

    /// Records one frame.
    pub fn push(&mut self, t: Duration) {
        if self.times.len() == self.capacity {
            self.times.pop_front();
        }
        self.times.push_back(t);
    }

    /// The frames kept, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = Duration> + '_ {
        self.times.iter().copied()
    }

    /// Frames kept.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The most recent frame.
    pub fn last(&self) -> Option<Duration> {
        self.times.back().copied()
    }

    /// The median of the frames kept (the mean of the middle two for an even count).
    pub fn median(&self) -> Option<Duration> {
        if self.times.is_empty() {
            return None;
        }
        let mut v: Vec<Duration> = self.times.iter().copied().collect();
        v.sort_unstable();
        let n = v.len();
        Some(if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2
        })
    }

    /// Forgets every frame (after a setting changes what a frame costs).
    pub fn clear(&mut self) {
        self.times.clear();
    }
}

pub use crate::scene::histogram::Histogram;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_odd_even_and_capacity() {
        let mut t = FrameTimes::new(3);
        assert_eq!(t.median(), None);
        for ms in [5, 1, 3, 100] {
            t.push(Duration::from_millis(ms));
        }
        assert_eq!(t.len(), 3);
        assert_eq!(t.median(), Some(Duration::from_millis(3)));
        t.clear();
        t.push(Duration::from_millis(2));
        t.push(Duration::from_millis(4));
        assert_eq!(t.median(), Some(Duration::from_millis(3)));
    }

    #[test]
    fn orbit_rotates_clamps_and_zooms() {
        let mut o = Orbit::from_camera(&Camera::orbit(0.0, 0.0));
        o.rotate(100.0, 0.0);
        assert!((o.azimuth_deg - 320.0).abs() < 1e-9);
        o.rotate(0.0, 1e6);
        assert_eq!(o.elevation_deg, MAX_ELEVATION_DEG);
        o.rotate(f64::NAN, 0.0);
        assert!((o.azimuth_deg - 320.0).abs() < 1e-9);
        let base = Camera::default();
        let c1 = o.camera(&base, 1.0, 100, 100);
        o.zoom_by(1.0);
        let c2 = o.camera(&base, 1.0, 100, 100);
        let h = |c: &Camera| match c.projection {
            Projection::Orthographic { height } => height.unwrap(),
            Projection::Perspective { .. } => unreachable!(),
        };
        assert!((h(&c1) / h(&c2) - 1.1).abs() < 1e-12);
    }

    #[test]
    fn pan_keeps_the_point_under_the_pointer() {
        for base in [
            Camera::orbit(30.0, 20.0),
            Camera::orbit(30.0, 20.0).with_perspective(40.0),
        ] {
            let mut o = Orbit::from_camera(&base);
            let c = o.camera(&base, 1.0, 200, 100);
            let before = c.frame(1.0, 200, 100).unwrap().project(DVec3::ZERO);
            o.pan(&c, 1.0, 200, 100, 10.0, -4.0);
            let after = o.camera(&base, 1.0, 200, 100).frame(1.0, 200, 100).unwrap();
            let p = after.project(DVec3::ZERO);
            assert!((p.x - before.x - 10.0).abs() < 1e-6, "{p:?} {before:?}");
            assert!((p.y - before.y + 4.0).abs() < 1e-6, "{p:?} {before:?}");
        }
    }

    #[test]
    fn clip_control_normals_presets_and_flip() {
        let c = ClipControl::default();
        assert_eq!(c.plane().unwrap(), None);
        let on = ClipControl {
            enabled: true,
            offset: 0.25,
            ..c
        };
        for n in [DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(0.3, -0.5, 0.8)] {
            let p = on.with_normal(n).unwrap().plane().unwrap().unwrap();
            assert!((p.normal() - n.normalize()).length() < 1e-12, "{n:?}");
            assert_eq!(p.distance(), 0.25);
        }
        let x = on.with_normal(DVec3::X).unwrap();
        assert!((x.azimuth_deg - 90.0).abs() < 1e-12 && x.elevation_deg.abs() < 1e-12);
        let flipped = ClipControl { flip: true, ..x }.plane().unwrap().unwrap();
        assert!((flipped.normal() + DVec3::X).length() < 1e-12);
        assert_eq!(flipped.distance(), -0.25);
        assert!(flipped.keeps(DVec3::new(0.5, 0.0, 0.0)));
        assert!(!flipped.keeps(DVec3::new(0.0, 0.0, 0.0)));
        let e = on.with_normal(DVec3::ZERO).unwrap_err().to_string();
        assert!(e.contains("clip normal"), "{e}");
        let bad = ClipControl {
            offset: f64::NAN,
            ..on
        };
        assert!(bad.plane().unwrap_err().to_string().contains("clip offset"));
    }

    #[test]
    fn settings_take_the_scene_clip_and_crop() {
        let v = crate::scene::phantom::Phantom::Sphere.volume(8).unwrap();
        let tf = crate::TransferFunction::ramp(0.0, 1.0, 0.5).unwrap();
        let crop = VoxelBox {
            lo: [1, 0, 2],
            hi: [7, 8, 8],
        };
        let plane = ClipPlane::new(DVec3::new(0.0, 2.0, 0.0), 0.5).unwrap();
        let scene = Scene::new(v, tf)
            .with_crop(crop)
            .unwrap()
            .with_clip_planes(vec![plane])
            .unwrap();
        let s = Settings::default().with_scene(&scene).unwrap();
        assert_eq!(s.crop, Some(crop));
        assert!(s.clip.enabled);
        let p = s.clip.plane().unwrap().unwrap();
        assert!((p.normal() - DVec3::Y).length() < 1e-12 && (p.distance() - 0.25).abs() < 1e-12);
        let two = scene.clone().with_clip_planes(vec![plane, plane]).unwrap();
        assert!(Settings::default().with_scene(&two).is_err());
        // Applying the defaults clears both.
        let mut cleared = scene;
        Settings::default().apply_to_scene(&mut cleared).unwrap();
        assert_eq!(cleared.crop(), None);
        assert!(cleared.clip_planes().is_empty());
    }

    fn sphere_scene() -> Scene {
        let v = crate::scene::phantom::Phantom::Sphere.volume(8).unwrap();
        Scene::new(v, crate::TransferFunction::ramp(0.0, 1.0, 0.5).unwrap())
    }

    fn aimed(method: Method) -> Aimed {
        Aimed {
            target: 1e-2,
            method,
            classification: Classification::PreIntegrated,
            step_voxels: 0.3,
            termination: 0.9999,
            estimated_rmse: 4e-3,
            order: 2.0,
            probe_size: (128, 96),
            probe_time: Duration::from_millis(40),
        }
    }

    /// The quality target is off by default; on, it is validated through
    /// `Quality::target_psnr`, naming the parameter.
    #[test]
    fn quality_target_is_off_by_default_and_validated() {
        let s = Settings::default();
        assert_eq!(s.target_psnr_db, None);
        assert_eq!(s.target_rmse().unwrap(), None);
        let on = Settings {
            target_psnr_db: Some(40.0),
            ..s
        };
        assert!(on.validate().is_ok());
        assert!((on.target_rmse().unwrap().unwrap() - 1e-2).abs() < 1e-15);
        for db in [300.0, 5.0, f64::NAN, f64::INFINITY] {
            let bad = Settings {
                target_psnr_db: Some(db),
                ..s
            };
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains("target-psnr"), "{db}: {e}");
        }
    }

    /// The candidates: the selected method alone, the classifications the setting and the
    /// scene leave (a label map: post-classified); refused by name before any probe: another
    /// mode, axis-aligned slicing without interpolation, a label map fixed pre-integrated.
    #[test]
    fn aim_candidates_follow_the_settings_and_the_scene() {
        let scene = sphere_scene();
        let s = Settings {
            target_psnr_db: Some(40.0),
            ..Settings::default()
        };
        let (m, c) = s.aim_candidates(&scene).unwrap();
        assert_eq!(m, [Method::Raycast]);
        assert_eq!(
            c,
            [
                Classification::PostClassified,
                Classification::PreIntegrated
            ]
        );
        let post = Settings {
            method: Method::ViewAligned,
            classification: ClassificationChoice::PostClassified,
            ..s
        };
        let (m, c) = post.aim_candidates(&scene).unwrap();
        assert_eq!(
            (m, c),
            (
                vec![Method::ViewAligned],
                vec![Classification::PostClassified]
            )
        );
        let mip = Settings {
            mode: ViewerMode::Maximum,
            ..s
        };
        let e = mip.aim_candidates(&scene).unwrap_err().to_string();
        assert!(e.contains("composite only"), "{e}");
        let snapped = Settings {
            method: Method::AxisAligned,
            interpolation: false,
            ..s
        };
        let e = snapped.aim_candidates(&scene).unwrap_err().to_string();
        assert!(e.contains("interpolation"), "{e}");

        use crate::scene::labels::VolumeKind;
        let p = crate::scene::phantom::Phantom::LabelMap;
        let labels = Scene::new(
            p.volume(16).unwrap().with_kind(VolumeKind::Labels).unwrap(),
            p.transfer_function(),
        );
        let (_, c) = s.aim_candidates(&labels).unwrap();
        assert_eq!(c, [Classification::PostClassified]);
        let pre = Settings {
            classification: ClassificationChoice::PreIntegrated,
            ..s
        };
        let e = pre.aim_candidates(&labels).unwrap_err().to_string();
        assert!(e.contains("post-classified"), "{e}");
    }

    /// A choice sets the frames' step, classification and termination (for its own method
    /// only); moving frames take its step times the interaction factor, whose error is
    /// about target * factor^order.
    #[test]
    fn a_choice_sets_the_frames_and_moving_relaxes_it() {
        let scene = sphere_scene();
        let voxel = scene.volume().min_spacing();
        let s = Settings {
            target_psnr_db: Some(40.0),
            interaction_factor: 2.0,
            ..Settings::default()
        };
        let a = aimed(Method::Raycast);
        assert!((s.frame_sample_distance(&scene, false, Some(&a)) - 0.3 * voxel).abs() < 1e-15);
        assert!((s.frame_sample_distance(&scene, true, Some(&a)) - 0.6 * voxel).abs() < 1e-15);
        assert!((a.relaxed_error(2.0) - 4e-2).abs() < 1e-15);
        assert!((a.relaxed_error(1.0) - 1e-2).abs() < 1e-15);
        assert!((psnr_db(a.relaxed_error(2.0)) - (40.0 - 40.0 * 2f64.log10())).abs() < 1e-9);
        let c = s.frame_config(Some(&a));
        assert_eq!(
            c,
            s.config()
                .with_early_termination(Termination::At(0.9999))
                .with_classification(Classification::PreIntegrated)
        );
        // A choice for another method is not used: the explicit step and options.
        let other = aimed(Method::ViewAligned);
        assert_eq!(s.step_voxels(Some(&other)), s.sample_distance_voxels);
        assert_eq!(s.frame_config(Some(&other)), s.config());
        assert_eq!(s.frame_config(None), s.config());
        // The probes' options are the frames' for every method.
        for m in VIEWER_METHODS {
            let t = Settings { method: m, ..s };
            assert_eq!(t.options().config(m), t.config());
        }
    }

    /// A choice is made once per change, after a frame announcing it, never while the camera
    /// moves or a pointer is held; a refusal is not probed again until something changes.
    #[test]
    fn choices_follow_the_changes_not_the_frames() {
        let scene = sphere_scene();
        let s = Settings {
            target_psnr_db: Some(40.0),
            ..Settings::default()
        };
        let orbit = Orbit::from_camera(&scene.camera);
        let k = AimKey::new(&s, &scene, &orbit);
        let mut st = AimState::default();
        assert_eq!(st.next(&k, false), AimStep::Announce);
        assert!(st.is_pending());
        assert_eq!(st.next(&k, false), AimStep::Wait);
        // Held in between: no choice yet, and none forgotten.
        assert_eq!(st.next(&k, true), AimStep::Keep);
        assert_eq!(st.next(&k, false), AimStep::Choose);
        st.finish(k.clone(), Ok(aimed(Method::Raycast)));
        assert!(st.is_for(&k) && !st.is_pending());
        for _ in 0..3 {
            assert_eq!(st.next(&k, false), AimStep::Keep);
        }
        assert!(st.aimed(Method::Raycast).is_some());
        assert!(st.aimed(Method::AxisAligned).is_none());
        // The step, the interaction factor and early termination are the choice's to set:
        // changing them chooses nothing.
        let same = Settings {
            sample_distance_voxels: 2.0,
            interaction_factor: 4.0,
            early_termination: false,
            ..s
        };
        assert_eq!(AimKey::new(&same, &scene, &orbit), k);
        // The camera moves: the last choice is kept; when it stops, one choice.
        let mut moved = orbit;
        moved.rotate(30.0, 0.0);
        let km = AimKey::new(&s, &scene, &moved);
        assert_ne!(km, k);
        assert_eq!(st.next(&km, true), AimStep::Keep);
        assert_eq!(st.next(&km, true), AimStep::Keep);
        assert!(st.aimed(Method::Raycast).is_some());
        assert_eq!(st.next(&km, false), AimStep::Announce);
        assert_eq!(st.next(&km, false), AimStep::Wait);
        assert_eq!(st.next(&km, false), AimStep::Choose);
        st.finish(km.clone(), Err("unreachable".into()));
        assert_eq!(st.refusal(), Some("unreachable"));
        assert!(st.aimed(Method::Raycast).is_none());
        assert_eq!(st.next(&km, false), AimStep::Keep);
        // The target, the method, the transfer function, the volume and the clip or crop each
        // choose again.
        let changes = [
            AimKey::new(
                &Settings {
                    target_psnr_db: Some(50.0),
                    ..s
                },
                &scene,
                &moved,
            ),
            AimKey::new(
                &Settings {
                    method: Method::ViewAligned,
                    ..s
                },
                &scene,
                &moved,
            ),
            AimKey::new(
                &Settings {
                    clip: ClipControl {
                        enabled: true,
                        ..ClipControl::default()
                    },
                    ..s
                },
                &scene,
                &moved,
            ),
            AimKey::new(
                &Settings {
                    crop: Some(VoxelBox {
                        lo: [0, 0, 0],
                        hi: [4, 8, 8],
                    }),
                    ..s
                },
                &scene,
                &moved,
            ),
            AimKey::new(
                &s,
                &{
                    let mut edited = scene.clone();
                    edited.set_transfer_function(
                        crate::TransferFunction::ramp(0.0, 1.0, 0.9).unwrap(),
                    );
                    edited
                },
                &moved,
            ),
            AimKey::new(&s, &sphere_scene(), &moved),
        ];
        for (i, c) in changes.iter().enumerate() {
            assert_ne!(c, &km, "change {i}");
            let mut st = st.clone();
            assert_eq!(st.next(c, false), AimStep::Announce, "change {i}");
        }
        // A clone of the scene shares its volume: no change.
        assert_eq!(AimKey::new(&s, &scene.clone(), &moved), km);
    }

    #[test]
    fn interaction_doubles_the_distance_and_settings_validate() {
        let v = crate::scene::phantom::Phantom::Sphere.volume(8).unwrap();
        let scene = Scene::new(v, crate::TransferFunction::ramp(0.0, 1.0, 0.5).unwrap());
        let s = Settings::default();
        let d = s.sample_distance(&scene, false);
        assert!((s.sample_distance(&scene, true) - 2.0 * d).abs() < 1e-15);
        assert!(s.validate().is_ok());
        let bad = Settings {
            method: Method::Reference,
            ..s
        };
        assert!(bad.validate().is_err());
    }
}
