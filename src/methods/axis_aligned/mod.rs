//! Axis-aligned slicing, the lecture's first object-order method.
//!
//! The volume is held as up to three *stacks* of 2D textures (2D texture arrays), one per
//! principal axis. A frame draws the stack whose axis is most nearly parallel to the viewing
//! direction as quads spanning the box, blended in visibility order. Each slice samples the two
//! layers around it bilinearly and mixes them by its fractional position (the two-slice,
//! "multi-texture" trilinear interpolation), so slices need not sit on layers.
//!
//! # Stacks: lazy, built on the GPU, least recently used dropped
//!
//! A stack is built only when a frame needs it, on the GPU from the 3D volume texture: one
//! render pass per array layer whose fragments copy voxels with `textureLoad`
//! (`shaders/axis_stack_build.wgsl`). Rendering into the layers works for every volume format
//! on every backend (storage textures would not: `R16Float` and `R8Unorm` have no storage
//! access in core WebGPU), so there is no CPU transpose path. By default the renderer keeps at
//! most two stacks ([`AxisAlignedOptions::max_resident_stacks`], `stacks.rs`): a fixed view holds one, and
//! a view rocking across a switching angle does not rebuild on every frame. The 3D texture is
//! freed once the stack is built ([`AxisAlignedOptions::keep_volume_texture`] = false): the
//! scene only needs the stack, and a later stack re-uploads the volume from the scene for the
//! time of its build. A build is submitted, not waited for: the frame that samples the stack
//! is submitted after it on the same queue. [`GpuRenderer::gpu_memory_bytes`] counts everything held (stacks, the 3D
//! texture if kept, the transfer-function table, buffers, the render target).
//!
//! # Which stack, in which order
//!
//! The stack is chosen by the largest absolute component of the *selection direction*
//! ([`selection_direction`]): `forward` under orthographic projection (every ray has it), and
//! the direction from the eye to the volume centre under perspective (the ray through the
//! middle of the volume, which for the orbit camera aimed at the centre is `forward` again).
//! Slices are cut from the face where that direction enters the box, in segments of the sample
//! distance along the axis (the last one shortened), each drawn at its segment's midpoint;
//! this is the reference's placement for rays parallel to the axis. They are drawn back to
//! front: under orthographic projection by the sign of the axis component, under perspective
//! by decreasing distance from the eye along the axis (which also orders slices correctly
//! when the eye is inside the volume, since a ray moves monotonically along the axis).
//! [`Stack`] can force a stack (an [`Axis`]) at any angle, up to a slice seen edge-on: there a quad covers
//! no pixel and a segment's length is capped at the box diagonal, so nothing is NaN.
//!
//! # Several slices per fragment
//!
//! With [`AxisAlignedOptions::slices_per_pass`] > 1, and always where the device cannot blend
//! the target format, each pass draws the box's screen footprint once and each fragment
//! composites a run of consecutive slices of the list in f32 ([`crate::gpu::composite`]): it
//! intersects its pixel's ray with each slice plane (what rasterising the slice's quad
//! interpolates) and skips the intersections outside the box or before the near plane (what
//! the quad's edges and clipping skip). Cross-fading needs a blended format.
//!
//! # Popping at the switching angle, and the cross-fade
//!
//! Where two components of the selection direction are equal (45 degrees between the x and z
//! axes at elevation 0, for instance) the renderer switches from one stack to the other in one
//! frame. Both stacks are wrong there in different ways: the slices are 45 degrees off the
//! view, rays cross them `1 / cos 45 = 1.41` times farther apart than the slice spacing, and
//! the sample positions along each ray jump from one lattice to the other, so the image
//! changes abruptly ("pops"). Opacity correction keeps the overall opacity right on both
//! sides; what remains is the resampling difference, strongest on thin, high-frequency
//! structure. Measured on a 32^3 Marschner-Lobb phantom at 48x48 between azimuth 44.9 and
//! 45.1 degrees: the image changes by 4.9e-3 on average (0.14 at worst), while the reference
//! changes by 1.4e-3 (`tests/rendering/axis_aligned.rs`, `popping_at_the_switching_angle`).
//!
//! [`AxisAlignedOptions::crossfade_deg`] draws both stacks inside a band around the switch
//! and mixes the two images, weights meeting at one half on the switch
//! ([`crossfade_weight`]): the second image goes to an offscreen texture and is blended over
//! the first with a blend constant. With a 10 degree band the change over those 0.2 degrees
//! drops to 9.8e-4 (0.032 at worst), at twice the slices inside the band and one extra
//! frame-sized texture.

mod crossfade;
mod frame;
mod pipelines;
mod slices;
mod stacks;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::gpu::composite::{Compositor, Program};
use crate::gpu::resources::linear_clamp_sampler;
use crate::gpu::{
    CompositePath, FormatChoice, GpuContext, Offscreen, SceneBinding, SceneUniforms, TargetFormat,
    VolumeFormat,
};
use crate::gpu::{GpuMethod, GpuRenderer};
use crate::render::{EncodeStats, FrameSpec, Method};
use crate::scene::classification::{
    ClassificationCache, ClassificationChoice, ClassificationDecision, StepModel,
};
pub use crate::scene::optics::OpacityCorrection;
use crate::scene::optics::Termination;
use crate::scene::preintegration::{self, Classification};
use crate::scene::volume::Volume;
use crate::scene::Scene;

pub use crossfade::crossfade_weight;
pub use slices::selection_direction;
#[cfg(feature = "measure")]
pub(crate) use slices::slice_list;
pub(crate) use slices::SlicingUniforms;
pub(crate) use stacks::BuildUniforms;

use crate::methods::skipping::{self, OccupancyCache, WorldBox};
use crossfade::{Crossfade, PreparedFade};
use pipelines::SlicePipelines;
use slices::PassBuffers;
use stacks::Stacks;

/// A principal axis of the volume: the normal of one stack's layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Layers perpendicular to x.
    X,
    /// Layers perpendicular to y.
    Y,
    /// Layers perpendicular to z.
    Z,
}

impl Axis {
    /// The three axes.
    pub const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

    /// 0 for x, 1 for y, 2 for z.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }

    /// The axis of `dir`'s largest absolute component (ties go to the lower axis, so the
    /// choice is deterministic): the stack most nearly facing a view along `dir`.
    pub fn of_direction(dir: DVec3) -> Axis {
        let d = dir.abs();
        if d.x >= d.y && d.x >= d.z {
            Axis::X
        } else if d.y >= d.z {
            Axis::Y
        } else {
            Axis::Z
        }
    }

    /// The volume axes along a layer's width and height.
    pub fn layer_axes(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        }
    }
}

/// Which stack to draw: chosen per frame, or one axis whatever the view.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Stack {
    /// The stack most nearly facing the viewer ([`Axis::of_direction`] of
    /// [`selection_direction`]).
    #[default]
    Auto,
    /// Layers perpendicular to x.
    X,
    /// Layers perpendicular to y.
    Y,
    /// Layers perpendicular to z.
    Z,
}

impl Stack {
    /// The fixed axis, `None` for [`Stack::Auto`].
    pub fn axis(self) -> Option<Axis> {
        match self {
            Stack::Auto => None,
            Stack::X => Some(Axis::X),
            Stack::Y => Some(Axis::Y),
            Stack::Z => Some(Axis::Z),
        }
    }
}

impl From<Axis> for Stack {
    fn from(a: Axis) -> Stack {
        match a {
            Axis::X => Stack::X,
            Axis::Y => Stack::Y,
            Axis::Z => Stack::Z,
        }
    }
}

/// The order slices are composited in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Compositing {
    /// Front to back with early termination (which needs it), back to front without.
    #[default]
    Auto,
    /// Farthest slice first, premultiplied "over" (blend One, OneMinusSrcAlpha).
    BackToFront,
    /// Nearest slice first, the lecture's second recurrence (blend OneMinusDstAlpha, One).
    FrontToBack,
}

impl Compositing {
    /// The order for frames with early termination `termination` (`Auto` resolved).
    pub fn resolve(self, termination: Termination) -> Compositing {
        match (self, termination.is_on()) {
            (Compositing::Auto, true) => Compositing::FrontToBack,
            (Compositing::Auto, false) => Compositing::BackToFront,
            (c, _) => c,
        }
    }
}

/// Where slices go along the stack axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SliceSpacing {
    /// Rays sample the frame's sample distance `h` ([`FrameSpec::sample_distance`], by
    /// default the scene's) apart, as with the other methods: slices `h |c|` apart along the
    /// axis, `c` the selection direction's component along it (at least `1/sqrt(3)`, the
    /// least a chosen stack has), cut from the face where the view enters the box. Under
    /// orthographic projection every ray then crosses the slices exactly `h` apart at any
    /// angle, so the sampling rate no longer changes with the view (the lecture's
    /// "inconsistent sampling rate", kept as [`SliceSpacing::AlongAxis`] to measure it):
    /// at azimuth 60, elevation 30 the slices `h` apart along the axis are `1.33 h` apart
    /// along every ray, 5 dB below view-aligned slicing at equal `h` on the T1 head.
    #[default]
    SampleDistance,
    /// Slices the frame's sample distance apart along the stack axis, `h / |c|` apart along
    /// the rays: the textbook placement, whose sampling rate changes with the view angle (up
    /// to `sqrt(3) h` at the diagonal).
    AlongAxis,
    /// One slice per layer at the voxel centres, each standing for one voxel of depth (the
    /// lecture's basic method); the frame's sample distance is ignored.
    Layers,
}

/// Options of axis-aligned slicing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisAlignedOptions {
    /// Framebuffer format the slices are composited in ([`FormatChoice::Auto`]:
    /// `rgba32float`, composited in the shader where the device cannot blend it).
    pub format: FormatChoice,
    /// Slices composited per fragment ([`crate::gpu::composite`]); `None` is
    /// [`crate::gpu::composite::default_slices_per_pass`]: 32 pre-integrated, else 1 where the hardware blends the
    /// format, 64 where the shader composites. 1 draws one quad per slice (the textbook
    /// method); more draw the box's footprint once per run of slices, each fragment
    /// compositing its run in f32.
    pub slices_per_pass: Option<u32>,
    /// Which stack to draw.
    pub stack: Stack,
    /// Slice placement.
    pub slice_spacing: SliceSpacing,
    /// Two-slice interpolation between layers; off, each slice takes its nearest layer.
    pub interpolation: bool,
    /// Opacity correction (`Auto`: per slice under orthographic projection, per fragment
    /// under perspective; see [`OpacityCorrection`]).
    pub opacity_correction: OpacityCorrection,
    /// Compositing order (`Auto`: front to back with early termination, back to front
    /// without; back to front with early termination is an error).
    pub compositing: Compositing,
    /// Most stacks held at once, 1 to 3 (least recently used dropped first).
    pub max_resident_stacks: usize,
    /// Keep the 3D volume texture after building a stack: later stacks build without an
    /// upload, at the cost of holding the volume twice.
    pub keep_volume_texture: bool,
    /// Cross-fade between the two stacks over a band of this many degrees centred on the
    /// switching angle (`None`: switch in one frame). Inside the band both stacks are drawn
    /// and mixed by weights that meet at one half on the switch; see the module docs.
    /// Applies to [`Stack::Auto`] only and needs `max_resident_stacks >= 2`.
    pub crossfade_deg: Option<f64>,
    /// Empty-space skipping: each slice (or pass) draws only the boxes of the bricks it
    /// crosses that the transfer function does not map to zero opacity
    /// ([`crate::methods::skipping`]); the image is unchanged.
    pub empty_space_skipping: bool,
    /// Occlusion culling at this alpha, in (0, 1]: slices composited front to back, and no
    /// fragment runs where the image so far is this opaque (`gpu::culling`; a pixel
    /// then differs from the full composite by at most `1 - alpha` per channel, as for the
    /// ray caster's early termination); by default (`Auto`) at a threshold that follows the
    /// square of the step ([`Termination::threshold`]). `Off`: every slice. Cross-fading
    /// frames draw their second stack without skipping or culling.
    pub early_termination: Termination,
    /// Brick edge (voxels) of the skipping's occupancy; `None` is
    /// [`crate::methods::skipping::DEFAULT_SLICER_BRICK`].
    pub brick_size: Option<u32>,
    /// Post-classified slices, or pre-integrated slabs between consecutive slices
    /// ([`crate::scene::preintegration`]); by default (`Auto`) whichever errs less on the
    /// scene at the step ([`crate::scene::classification`]).
    pub classification: ClassificationChoice,
    /// Stacks split into arrays of at most `brick_size` layers (and where they exceed the
    /// device's `max_texture_array_layers`), built on the CPU where the volume exceeds the 3D
    /// limit, held within `memory_budget`; see `stacks.rs`.
    pub bricking: crate::gpu::bricks::Bricking,
    /// How the stacks (and the 3D texture they are built from) store the volume; `None` is
    /// [`VolumeFormat::best`].
    pub volume_format: Option<VolumeFormat>,
}

impl Default for AxisAlignedOptions {
    fn default() -> Self {
        AxisAlignedOptions {
            format: FormatChoice::Auto,
            slices_per_pass: None,
            stack: Stack::Auto,
            slice_spacing: SliceSpacing::SampleDistance,
            interpolation: true,
            opacity_correction: OpacityCorrection::Auto,
            compositing: Compositing::Auto,
            max_resident_stacks: 2,
            keep_volume_texture: false,
            crossfade_deg: None,
            empty_space_skipping: true,
            early_termination: Termination::Auto,
            brick_size: None,
            classification: ClassificationChoice::Auto,
            bricking: crate::gpu::bricks::Bricking::default(),
            volume_format: None,
        }
    }
}

impl AxisAlignedOptions {
    /// The compositing order of every frame.
    pub fn order(&self) -> Compositing {
        self.compositing.resolve(self.early_termination)
    }

    fn check(&self) -> Result<()> {
        crate::methods::view_aligned::check_cull_options(self.early_termination, self.brick_size)?;
        self.bricking.check()?;
        if self.compositing == Compositing::BackToFront && self.early_termination.is_on() {
            return Err(Error::param(
                "compositing",
                "back to front cannot terminate early: turn early termination off \
                 (--early-termination off) or composite front to back (auto)",
            ));
        }
        if !(1..=3).contains(&self.max_resident_stacks) {
            return Err(Error::param(
                "max-resident-stacks",
                format!("{} must be 1, 2 or 3", self.max_resident_stacks),
            ));
        }
        if let Some(band) = self.crossfade_deg {
            if !(band > 0.0 && band <= 90.0) {
                return Err(Error::param(
                    "crossfade",
                    format!("{band} degrees is outside (0, 90]"),
                ));
            }
            if self.max_resident_stacks < 2 {
                return Err(Error::param(
                    "crossfade",
                    "cross-fading draws two stacks; max_resident_stacks must be at least 2",
                ));
            }
        }
        Ok(())
    }
}

/// Axis-aligned slicing on the GPU as a [`GpuRenderer`]. See the [module
/// documentation](self). [`AxisAlignedRenderer`] is the same behind an offscreen target.
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
/// use volslice::{scene::phantom::Phantom, FrameSpec, Renderer, Scene};
/// let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
/// let p = Phantom::Sphere;
/// let scene = Scene::new(p.volume(64)?, p.transfer_function());
/// let mut r = AxisAlignedRenderer::new(&ctx, AxisAlignedOptions::default())?;
/// let frame = r.render(&scene, &FrameSpec::new(256, 256))?;
/// println!("{} slices from stack {:?}", frame.stats.slices.unwrap_or(0), r.last_stack());
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct AxisAlignedSlicer {
    ctx: GpuContext,
    options: AxisAlignedOptions,
    compositor: Compositor,
    scene_binding: SceneBinding,
    pipelines: SlicePipelines,
    sampler: wgpu::Sampler,
    stacks: Stacks,
    /// The pass of the frame's stack, and of the second one while cross-fading.
    passes: [PassBuffers; 2],
    crossfade: Crossfade,
    volume_format: VolumeFormat,
    last_stack: Option<Axis>,
    last_crossfade: Option<(Axis, f64)>,
    prepared: Option<PreparedFrame>,
    /// Skipping: the occupied boxes of the scene.
    occupancy: OccupancyCache,
    /// `options.classification` resolved for the current scene and step.
    classifier: ClassificationCache,
    decision: ClassificationDecision,
}

/// The pipelines and bind groups of the prepared frame's passes, and its cross-fade.
#[derive(Debug)]
struct PreparedFrame {
    passes: Vec<(wgpu::RenderPipeline, wgpu::BindGroup)>,
    fade: Option<PreparedFade>,
}

/// Axis-aligned slicing drawing into its own target and reading each frame back.
pub type AxisAlignedRenderer = Offscreen<AxisAlignedSlicer>;

impl AxisAlignedSlicer {
    /// A renderer on `ctx`. Fails on options out of range, or cross-fading into a format the
    /// device cannot blend.
    pub fn new(ctx: &GpuContext, options: AxisAlignedOptions) -> Result<AxisAlignedSlicer> {
        options.check()?;
        crate::gpu::volume_format::check_volume_format(ctx, options.volume_format)?;
        let compositor = Compositor::new(
            ctx,
            Method::AxisAligned,
            options.format,
            options.slices_per_pass,
            crate::gpu::culling::CullOptions {
                skipping: options.empty_space_skipping,
                termination: options.early_termination,
            },
            options.classification == ClassificationChoice::PreIntegrated,
        )?;
        if compositor.path() == CompositePath::Shader && options.crossfade_deg.is_some() {
            return Err(Error::param(
                "crossfade",
                format!(
                    "cross-fading mixes two blended images; this device cannot blend {} \
                     (composited in the shader here): use --format rgba16float with --crossfade",
                    compositor.format().name()
                ),
            ));
        }
        ctx.scoped("creating the axis-aligned renderer", || {
            let scene_binding = SceneBinding::new(ctx)?;
            let pipelines = SlicePipelines::new(ctx, &scene_binding, compositor.prev_layout());
            Ok(AxisAlignedSlicer {
                ctx: ctx.clone(),
                options,
                compositor,
                pipelines,
                scene_binding,
                sampler: linear_clamp_sampler(ctx),
                stacks: Stacks::new(
                    ctx,
                    options.max_resident_stacks,
                    options.keep_volume_texture,
                ),
                passes: [PassBuffers::new(ctx), PassBuffers::new(ctx)],
                crossfade: Crossfade::new(ctx),
                volume_format: VolumeFormat::R32Float,
                last_stack: None,
                last_crossfade: None,
                prepared: None,
                occupancy: OccupancyCache::default(),
                classifier: ClassificationCache::default(),
                decision: ClassificationDecision::fixed(Classification::PostClassified),
            })
        })
    }

    /// The options.
    pub fn options(&self) -> &AxisAlignedOptions {
        &self.options
    }

    /// The stack drawn by the last frame, `None` before the first.
    pub fn last_stack(&self) -> Option<Axis> {
        self.last_stack
    }

    /// While the last frame cross-faded: the second stack and its weight (in `(0, 0.5]`; the
    /// first stack has `1 - weight`).
    pub fn last_crossfade(&self) -> Option<(Axis, f64)> {
        self.last_crossfade
    }

    /// How `volume` is stored: the options' format, or the best this device filters.
    fn format_for(&self, volume: &Volume) -> VolumeFormat {
        VolumeFormat::resolve(self.options.volume_format, &self.ctx, volume)
    }

    /// The stacks held right now with the GPU bytes of each.
    pub fn resident_stacks(&self) -> Vec<(Axis, u64)> {
        self.stacks.resident()
    }

    /// Bytes one stack of `volume` takes on this device (every stack holds each voxel once).
    pub fn stack_bytes(&self, volume: &Volume) -> u64 {
        volume.dims().iter().map(|&d| u64::from(d)).product::<u64>()
            * self.format_for(volume).bytes()
    }

    /// Bytes of the 3D volume texture held (0 unless
    /// [`AxisAlignedOptions::keep_volume_texture`]).
    pub fn volume_texture_bytes(&self) -> u64 {
        self.stacks.volume_texture_bytes()
    }

    /// Wall time the last stack build took to upload the volume (when it was not held) and
    /// record and submit the build; the GPU's share is in the next frame's time.
    pub fn last_build_time(&self) -> Option<std::time::Duration> {
        self.stacks.last_build()
    }

    /// The stack format, as used for the current volume.
    pub fn volume_format(&self) -> VolumeFormat {
        self.volume_format
    }

    /// Slices composited per fragment.
    pub fn slices_per_pass(&self) -> u32 {
        self.compositor.slices_per_pass()
    }

    /// Empty-space skipping: the occupied bricks and all bricks of the last classification
    /// (0 of 0 before a frame with skipping on).
    pub fn occupied_bricks(&self) -> (usize, usize) {
        self.occupancy.occupied_bricks()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stack_choice_follows_the_largest_component() {
        assert_eq!(Axis::of_direction(DVec3::new(0.0, 0.0, -1.0)), Axis::Z);
        assert_eq!(Axis::of_direction(DVec3::new(-0.8, 0.1, 0.5)), Axis::X);
        assert_eq!(Axis::of_direction(DVec3::new(0.1, -0.9, 0.3)), Axis::Y);
    }
}
