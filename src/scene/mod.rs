//! The scene: what is rendered, independent of how: the volume, the transfer function, the
//! camera, the optics they share (opacity correction, compositing, shading) and the built-in
//! phantoms.

pub mod camera;
pub mod classification;
pub mod clip;
pub mod histogram;
pub mod labels;
pub mod mode;
pub mod optics;
pub mod orientation;
pub mod overlay;
pub mod phantom;
pub mod preintegration;
pub mod transfer;
pub mod volume;

use std::sync::Arc;

use crate::error::Result;
use crate::scene::camera::{Camera, CameraFrame};
use crate::scene::classification::ClassificationDecision;
use crate::scene::clip::ClipPlane;
use crate::scene::mode::RenderMode;
use crate::scene::optics::Light;
use crate::scene::overlay::Overlay;
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::{Volume, VoxelBox};

/// A volume, its transfer function, the camera, an optional headlight and the rendering mode.
///
/// The volume is shared (`Arc`) so that several renderers and scenes can hold it without
/// copies; GPU renderers re-upload it only when the `Arc` changes.
#[derive(Clone, Debug)]
pub struct Scene {
    volume: Arc<Volume>,
    tf: TransferFunction,
    /// The camera.
    pub camera: Camera,
    light: Option<Light>,
    part: Option<VoxelBox>,
    classification: Option<ClassificationDecision>,
    mode: RenderMode,
    clip: Vec<ClipPlane>,
    crop: Option<Crop>,
    overlay: Option<Overlay>,
}

/// A cropped scene's box and the whole volume it was cut from.
#[derive(Clone, Debug)]
struct Crop {
    region: VoxelBox,
    whole: Arc<Volume>,
    /// For the window of a view ([`Scene::with_view_window`]): the box the image is of (the
    /// whole volume or the user's crop of it), whose centre decides what depends on the box
    /// rather than on the samples (the axis-aligned stack under perspective).
    of: Option<VoxelBox>,
}

impl Scene {
    /// A scene with the default camera and no shading.
    pub fn new(volume: impl Into<Arc<Volume>>, tf: TransferFunction) -> Scene {
        Scene {
            volume: volume.into(),
            tf,
            camera: Camera::default(),
            light: None,
            part: None,
            classification: None,
            mode: RenderMode::Composite,
            clip: Vec::new(),
            crop: None,
            overlay: None,
        }
    }

    /// Returns the scene drawing only the samples whose positions lie in `part` (a box of
    /// voxels, half-open: a face two parts share belongs to the far one; the volume's own
    /// faces reach past it), composited from a transparent image: one process's partial image
    /// in sort-last rendering, which composes with the other parts' images by "over" in
    /// visibility order into the whole scene's image. The GPU methods draw parts through
    /// bricks (`Bricking::brick_size`), whose cores must tile the part. Refused when `part` is
    /// empty or reaches past the volume or past the voxels it holds ([`Volume::window`]).
    pub fn with_part(mut self, part: VoxelBox) -> Result<Scene> {
        if let Some(crop) = &self.crop {
            return Err(crate::Error::param(
                "part",
                format!(
                    "the scene is cropped to {}: sort-last parts of a cropped scene are not supported",
                    crop.region
                ),
            ));
        }
        let dims = self.volume.dims();
        if part.is_empty() || !VoxelBox::whole(dims).contains_box(&part) {
            return Err(crate::Error::param(
                "part",
                format!("{part} is empty or reaches past the volume of {dims:?} voxels"),
            ));
        }
        if !self.volume.held().contains_box(&part) {
            return Err(crate::Error::param(
                "part",
                format!(
                    "{part} reaches past the voxels the volume holds ({})",
                    self.volume.held()
                ),
            ));
        }
        self.part = (!part.is_whole(dims)).then_some(part);
        Ok(self)
    }

    /// Returns the scene drawing `part` of `volume` in place of its own volume: one part of a
    /// frame drawn from several volumes of one box (the levels of a multiscale store, each
    /// part from its own: `methods::levels`), composited like [`Scene::with_part`]'s. Refused
    /// where `volume`'s box is not this scene's (its corner or extent differ by more than
    /// 1e-9 of the extent), and where [`Scene::with_part`] refuses.
    pub fn with_part_of(mut self, volume: Arc<Volume>, part: VoxelBox) -> Result<Scene> {
        let (a, b) = (self.volume.extent(), volume.extent());
        let tol = 1e-9 * a.max_element();
        if (a - b).abs().max_element() > tol
            || (self.volume.box_min() - volume.box_min())
                .abs()
                .max_element()
                > tol
        {
            return Err(crate::Error::param(
                "part",
                format!(
                    "a volume of extent {b} is not of the scene's box (extent {a}): parts of one \
                     frame share one box"
                ),
            ));
        }
        self.volume = volume;
        self.part = None;
        self.with_part(part)
    }

    /// The part of the volume this scene draws (`None`: all of it); see [`Scene::with_part`].
    pub fn part(&self) -> Option<VoxelBox> {
        self.part
    }

    /// Returns the scene with its classification decided already: methods whose
    /// classification is `Auto` take this decision instead of estimating one from the volume
    /// they hold. A distributed frame decides once from every rank's data, so that every part
    /// is classified alike ([`crate::distributed::frame`]).
    pub fn with_classification(mut self, decision: ClassificationDecision) -> Scene {
        self.classification = Some(decision);
        self
    }

    /// The decided classification of [`Scene::with_classification`], if any.
    pub fn classification(&self) -> Option<ClassificationDecision> {
        self.classification
    }

    /// Returns the scene rendered in another mode ([`RenderMode`]; composite by default).
    pub fn with_mode(mut self, mode: RenderMode) -> Scene {
        self.mode = mode;
        self
    }

    /// The rendering mode.
    pub fn mode(&self) -> &RenderMode {
        &self.mode
    }

    /// Sets the rendering mode.
    pub fn set_mode(&mut self, mode: RenderMode) {
        self.mode = mode;
    }

    /// Returns the scene cut by clipping planes (world frame, at most
    /// [`clip::MAX_CLIP_PLANES`]; see [`clip`]), replacing any it had.
    pub fn with_clip_planes(mut self, planes: Vec<ClipPlane>) -> Result<Scene> {
        clip::check_planes(&planes)?;
        self.clip = planes;
        Ok(self)
    }

    /// The clipping planes, in the world frame.
    pub fn clip_planes(&self) -> &[ClipPlane] {
        &self.clip
    }

    /// The clipping planes in the box frame the renderers work in (a cropped scene's: centred
    /// on the crop).
    pub fn clip_planes_in_box_frame(&self) -> Vec<ClipPlane> {
        let r = self.volume.world_from_box();
        let centre = self.crop_centre();
        self.clip
            .iter()
            .map(|p| p.in_box_frame(r).moved_origin(centre))
            .collect()
    }

    /// Returns the scene cropped to `region` of the whole volume (voxels, half-open; the whole
    /// volume clears the crop): it renders [`Volume::cropped`], the region as a volume of its
    /// own, where it lies in the whole volume, seen by the camera fitted to the whole volume
    /// (cropping neither moves nor zooms the view). Every method and mode draws exactly what
    /// it would draw of that sub-volume alone: its faces get the box faces' exact end pieces
    /// and its samples near a face read the region's own voxels (clamp-to-edge), and the GPU
    /// methods hold only the region. Refused: an empty region, one past the volume, a volume
    /// that holds only a window, and a scene drawing one part ([`Scene::with_part`]).
    pub fn with_crop(mut self, region: VoxelBox) -> Result<Scene> {
        if self.part.is_some() {
            return Err(crate::Error::param(
                "crop",
                "the scene draws one part of a sort-last frame: crop the whole scene instead",
            ));
        }
        if self.crop() == Some(region) {
            return Ok(self);
        }
        let whole = self.crop.take().map_or(self.volume, |c| c.whole);
        if region.is_whole(whole.dims()) {
            self.volume = whole;
            return Ok(self);
        }
        self.volume = Arc::new(whole.cropped(region)?);
        self.crop = Some(Crop {
            region,
            whole,
            of: None,
        });
        Ok(self)
    }

    /// Returns the scene cropped to `region`, the window of the volume one view sees (every
    /// visible ray's samples and their neighbours inside it) of the image of `of` (the whole
    /// volume, or a region cropped as [`Scene::with_crop`] crops, holding `region`): it draws
    /// what the scene cropped to `of` draws (what depends on the box rather than on the samples,
    /// the axis-aligned stack under perspective, follows `of`), holding only `region`.
    /// [`crate::io::lod`] reads such windows.
    /// A volume that holds exactly `region` and is shared with nothing else gives its samples
    /// to the scene without a copy; [`Scene::whole_volume`] is then a stand-in holding one
    /// voxel (the whole's geometry and value range).
    pub fn with_view_window(mut self, region: VoxelBox, of: VoxelBox) -> Result<Scene> {
        if !of.contains_box(&region) {
            return Err(crate::Error::param(
                "window",
                format!("the window {region} reaches past the box {of} it is of"),
            ));
        }
        if self.part.is_some() || self.crop.is_some() {
            return Err(crate::Error::param(
                "window",
                "the scene draws a part or a crop already: give the window of the whole volume",
            ));
        }
        let whole = self.volume;
        if region.is_whole(whole.dims()) {
            self.volume = whole;
            return Ok(self);
        }
        // A volume holding just the window (and held nowhere else) gives its samples to the
        // crop, and a stand-in of one voxel keeps the whole's geometry and value range.
        let (cropped, whole) = match Arc::try_unwrap(whole) {
            Ok(w) if w.held() == region => {
                let one = VoxelBox {
                    lo: region.lo,
                    hi: region.lo.map(|v| v + 1),
                };
                let stand_in = Arc::new(w.window(one)?);
                (w.into_cropped(region)?, stand_in)
            }
            Ok(w) => (w.cropped(region)?, Arc::new(w)),
            Err(w) => (w.cropped(region)?, w),
        };
        self.volume = Arc::new(cropped);
        self.crop = Some(Crop {
            region,
            whole,
            of: Some(of),
        });
        Ok(self)
    }

    /// The point (in the box frame the renderers work in) whose direction from the eye
    /// decides what depends on the box: the box's centre, or for the window of a view
    /// ([`Scene::with_view_window`]) the centre of the box the image is of.
    pub fn slicing_centre(&self) -> glam::DVec3 {
        let (lo, hi) = self.slicing_box();
        0.5 * (lo + hi)
    }

    /// The box (its least and greatest corners, in the box frame the renderers work in) what
    /// depends on the box is placed by: the volume's box, or for the window of a view
    /// ([`Scene::with_view_window`]) the box the image is of (axis-aligned slices start at
    /// its faces, so that the window draws the slices the whole box would).
    pub fn slicing_box(&self) -> (glam::DVec3, glam::DVec3) {
        match &self.crop {
            Some(Crop {
                of: Some(of),
                whole,
                ..
            }) => {
                let lo = glam::DVec3::from_array(of.lo.map(f64::from));
                let hi = glam::DVec3::from_array(of.hi.map(f64::from));
                let at =
                    |v: glam::DVec3| whole.box_min() + v * whole.spacing() - self.crop_centre();
                (at(lo), at(hi))
            }
            _ => (self.volume.box_min(), self.volume.box_max()),
        }
    }

    /// The region the scene is cropped to, if any ([`Scene::with_crop`]).
    pub fn crop(&self) -> Option<VoxelBox> {
        self.crop.as_ref().map(|c| c.region)
    }

    /// The whole volume: the one a cropped scene was cut from, else [`Scene::volume`]. For
    /// the window of a view that held only the window ([`Scene::with_view_window`]): a
    /// stand-in of one voxel with the whole's geometry and value range.
    pub fn whole_volume(&self) -> &Volume {
        self.crop.as_ref().map_or(&self.volume, |c| &c.whole)
    }

    /// The centre of the crop's box in the whole volume's box frame (zero uncropped).
    fn crop_centre(&self) -> glam::DVec3 {
        self.crop.as_ref().map_or(glam::DVec3::ZERO, |c| {
            let lo = glam::DVec3::from_array(c.region.lo.map(f64::from));
            let hi = glam::DVec3::from_array(c.region.hi.map(f64::from));
            c.whole.box_min() + 0.5 * (lo + hi) * c.whole.spacing()
        })
    }

    /// Returns the scene with a segmentation drawn over its volume ([`overlay`]: one medium
    /// with the image, on every method), or without one (`None`).
    pub fn with_overlay(mut self, overlay: Option<Overlay>) -> Scene {
        self.overlay = overlay;
        self
    }

    /// The segmentation drawn over the volume, if any ([`Scene::with_overlay`]).
    pub fn overlay(&self) -> Option<&Overlay> {
        self.overlay.as_ref()
    }

    /// A point of the box frame the renderers work in (a cropped scene's: centred on the
    /// crop) to the overlay's own box frame, through the patient frame (each volume's
    /// orientation; [`overlay`]). `None` without an overlay.
    pub fn overlay_from_box(&self) -> Option<glam::DMat4> {
        let o = self.overlay.as_ref()?;
        let whole = self.whole_volume();
        let world_from_box = overlay::world_from_box_point(whole)
            * glam::DMat4::from_translation(self.crop_centre());
        Some(overlay::world_from_box_point(o.volume()).inverse() * world_from_box)
    }

    /// The volume's texture coordinates (`[0, 1]^3` over the box the renderers draw) to the
    /// overlay's, what the shaders sample the overlay by. `None` without an overlay.
    pub fn overlay_tex_from_tex(&self) -> Option<glam::DMat4> {
        let o = self.overlay.as_ref()?;
        Some(
            overlay::box_point_from_tex(o.volume()).inverse()
                * self.overlay_from_box()?
                * overlay::box_point_from_tex(&self.volume),
        )
    }

    /// Returns the scene with another camera.
    pub fn with_camera(mut self, camera: Camera) -> Scene {
        self.camera = camera;
        self
    }

    /// Returns the scene with a headlight (gradient shading) or without.
    pub fn with_light(mut self, light: Option<Light>) -> Scene {
        self.light = light;
        self
    }

    /// The volume the scene renders: the crop of the whole volume where the scene is cropped
    /// ([`Scene::with_crop`], [`Scene::whole_volume`]).
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// The shared handle of the volume (renderers compare it to know when to re-upload).
    pub fn volume_arc(&self) -> &Arc<Volume> {
        &self.volume
    }

    /// The transfer function.
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }

    /// Replaces the transfer function; one with the same points and opacity unit distance as
    /// the current one leaves it (and what the renderers derived from it) in place.
    pub fn set_transfer_function(&mut self, tf: TransferFunction) {
        if tf != self.tf {
            self.tf = tf;
        }
    }

    /// The headlight, if shading is on.
    pub fn light(&self) -> Option<Light> {
        self.light
    }

    /// The light the renderers shade with: the headlight, or in isosurface mode the default
    /// headlight where the scene has none (an unshaded surface is a flat silhouette).
    pub fn shading(&self) -> Option<Light> {
        match (&self.mode, self.light) {
            (RenderMode::Isosurface(_), None) => Some(Light::default()),
            (_, light) => light,
        }
    }

    /// Sets or clears the headlight.
    pub fn set_light(&mut self, light: Option<Light>) {
        self.light = light;
    }

    /// The length for which the transfer function's opacities are defined: its own
    /// `opacity_unit_distance`, or else the volume's smallest spacing.
    pub fn opacity_unit_distance(&self) -> f64 {
        self.tf
            .opacity_unit_distance()
            .unwrap_or_else(|| self.volume.min_spacing())
    }

    /// Half the smallest voxel spacing: the default sample distance.
    pub fn default_sample_distance(&self) -> f64 {
        0.5 * self.volume.min_spacing()
    }

    /// The camera resolved for this volume and an image size, in the box frame the renderers
    /// work in: its [`View::Auto`](crate::View::Auto) resolved for the volume, then carried
    /// from the world frame by the volume's orientation ([`CameraFrame::in_box_frame`]), and
    /// for a cropped scene moved to the crop's centre ([`CameraFrame::moved_origin`]).
    pub fn camera_frame(&self, width: u32, height: u32) -> Result<CameraFrame> {
        Ok(self
            .world_camera_frame(width, height)?
            .in_box_frame(self.volume.world_from_box())
            .moved_origin(self.crop_centre()))
    }

    /// The camera resolved for this volume and an image size in the world frame (the patient
    /// frame's axes centred on the whole volume), before [`Scene::camera_frame`] carries it
    /// into the box frame.
    pub fn world_camera_frame(&self, width: u32, height: u32) -> Result<CameraFrame> {
        self.resolved_camera()
            .frame(self.whole_volume().bounding_radius(), width, height)
    }

    /// The camera with its [`View::Auto`](crate::View::Auto) resolved for the volume (what a
    /// caller of [`Camera::frame`] that moves the camera in the world frame needs).
    pub fn resolved_camera(&self) -> Camera {
        let view = self
            .camera
            .view
            .resolve(self.volume.orientation().is_some());
        self.camera.with_view(view)
    }
}
