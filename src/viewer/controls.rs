//! The viewer's state that needs no window: render settings, the orbit trackball, frame times.

use std::collections::VecDeque;
use std::time::Duration;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::gpu::TargetFormat;
use crate::methods::{AllOptions, MethodConfig};
use crate::render::{FrameSpec, Method};
use crate::scene::camera::{Camera, Projection};
use crate::scene::classification::ClassificationChoice;
use crate::scene::clip::ClipPlane;
use crate::scene::mode::{Isosurface, RenderMode};
use crate::scene::optics::Light;
use crate::scene::optics::{OpacityCorrection, Termination};
use crate::scene::volume::VoxelBox;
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
    /// Sample (ray casters) or slice (slicers) distance in units of the smallest voxel spacing.
    pub sample_distance_voxels: f64,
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
        Ok(())
    }

    /// The method and options the renderer is built with (the ones a renderer fixes at
    /// construction); the rest are the library's defaults.
    pub fn config(&self) -> MethodConfig {
        let mut o = AllOptions::default();
        o.axis_aligned.interpolation = self.interpolation;
        let correction = if self.opacity_correction {
            OpacityCorrection::Auto
        } else {
            OpacityCorrection::Off
        };
        o.config(self.method)
            .with_format(self.format)
            .with_opacity_correction(correction)
            .with_early_termination(if self.early_termination {
                Termination::Auto
            } else {
                Termination::Off
            })
            .with_empty_space_skipping(self.empty_space_skipping)
            .with_classification(self.classification)
    }

    /// World-unit sample distance for `scene`, coarser by [`Settings::interaction_factor`]
    /// while `interacting`.
    pub fn sample_distance(&self, scene: &Scene, interacting: bool) -> f64 {
        let d = self.sample_distance_voxels * scene.volume().min_spacing();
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
