//! The GPU methods' interface: [`GpuRenderer`] (prepare a frame of a scene, then record it
//! into a texture view the caller owns, on the device of a [`GpuContext`] that may be the
//! application's own) and [`GpuMethod`] (a renderer built from its options, what
//! [`crate::gpu::Offscreen`] builds). The wgpu-free vocabulary they speak (`Method`,
//! `FrameSpec`, `EncodeStats`) is [`crate::render`]'s.

use crate::error::{Error, Result};
use crate::format::{CompositePath, TargetFormat};
use crate::gpu::GpuContext;
use crate::render::{EncodeStats, FrameSpec, Method};
use crate::scene::classification::{
    ClassificationCache, ClassificationChoice, ClassificationDecision, StepModel,
};
use crate::scene::optics::Termination;
use crate::scene::Scene;

/// A GPU rendering method: prepares a frame of a scene, then records it into a texture view
/// the caller owns, on the device and queue of its [`GpuContext`] (which may be the
/// application's own, [`GpuContext::from_parts`]).
///
/// A frame is two calls:
/// 1. [`GpuRenderer::prepare`] uploads what changed since the last frame (the volume, the
///    transfer function, stacks or brick occupancy, geometry, uniforms) through the queue and
///    creates the pipelines for the view's format. It may submit work of its own (an
///    axis-aligned stack build) but does not wait for the GPU, except while a new volume is
///    uploaded (slab by slab, so that wgpu's staging memory stays bounded) and while the ray
///    caster streams bricks through a memory budget (it draws the frame's first groups of
///    bricks there, waiting for each before the next group's uploads).
/// 2. [`GpuRenderer::encode`] records the frame into `view`, replacing its contents with
///    linear premultiplied RGBA. It never blocks and writes nothing through the queue.
///
/// Submit the encoder before preparing the next frame with the same renderer: the queue
/// writes of `prepare` land before the next submission.
///
/// Slices are composited in the renderer's own format ([`GpuRenderer::format`], by default
/// `rgba32float`): where the view has another format, the frame is composited in an image of
/// the renderer's and copied into the view at the end, so the view's format rounds the
/// result once, not every slice. The ray caster writes each pixel once and draws into the
/// view directly.
pub trait GpuRenderer {
    /// Which method this is.
    fn method(&self) -> Method;

    /// The context it renders on.
    fn context(&self) -> &GpuContext;

    /// The format the frame is composited in (its options' format resolved on the device).
    fn format(&self) -> TargetFormat;

    /// How slices are composited into [`GpuRenderer::format`] (`None` for the ray caster,
    /// which writes each pixel once).
    fn composite_path(&self) -> Option<CompositePath>;

    /// Prepares a `spec.width x spec.height` frame of `scene` for a view of `view_format`.
    fn prepare(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats>;

    /// Records the prepared frame into `view` (of the format and size given to
    /// [`GpuRenderer::prepare`]). An encode without a matching prepare is an error, never a
    /// blank frame.
    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()>;

    /// GPU memory held right now, in bytes (the caller's view excluded).
    fn gpu_memory_bytes(&self) -> u64;

    /// Counts the fragments of the following frames (fragment shader invocations, measured
    /// by a pipeline-statistics query where the device has one) or stops; returns whether
    /// it can count. The ray caster runs one fragment per pixel and does not count.
    fn set_fragment_counting(&mut self, on: bool) -> bool {
        !on
    }

    /// The fragment shader invocations of the last submitted frame's slices (skipped and
    /// culled fragments are not run, so not counted), once the frame has completed; `None`
    /// when not counting.
    fn fragment_count(&self) -> Result<Option<u64>> {
        Ok(None)
    }
}

/// A GPU renderer built from its own options: what [`crate::gpu::Offscreen::new`] builds.
pub trait GpuMethod: GpuRenderer + Sized {
    /// Its options.
    type Options;
    /// The renderer on `ctx`.
    fn create(ctx: &GpuContext, options: Self::Options) -> Result<Self>;
}

/// A frame's classification and early-termination threshold, resolved from a method's
/// options for `scene`: in composite mode its `auto` choices (`choice` at `step` under
/// `model`; `termination` for the sample distance `h`); the other modes neither classify
/// segments nor accumulate opacity, so they are post-classified without termination; a label
/// map is post-classified (refused in another mode or pre-integrated by name:
/// [`crate::scene::labels::check_scene`]).
pub(crate) fn resolve_frame(
    classifier: &mut ClassificationCache,
    (choice, termination): (ClassificationChoice, Termination),
    scene: &Scene,
    (step, model): (f64, StepModel),
    h: f64,
) -> Result<(ClassificationDecision, Option<f32>)> {
    crate::scene::labels::check_scene(scene, choice)?;
    let post = crate::scene::preintegration::Classification::PostClassified;
    if *scene.mode() != crate::scene::mode::RenderMode::Composite {
        return Ok((ClassificationDecision::fixed(post), None));
    }
    let threshold = termination.threshold(h / scene.volume().min_spacing());
    if scene.volume().is_labels() || scene.overlay().is_some() {
        return Ok((ClassificationDecision::fixed(post), threshold));
    }
    Ok((classifier.resolve(choice, scene, step, model), threshold))
}

/// Refuses a scene in a mode other than composite that `method` would draw `how` (streamed
/// bricks, a part of a distributed frame, a cross-fade), where only compositing is
/// implemented; `Ok` for composite scenes.
pub(crate) fn composite_only(method: Method, scene: &Scene, how: &str) -> Result<()> {
    let mode = scene.mode();
    if *mode == crate::scene::mode::RenderMode::Composite {
        return Ok(());
    }
    Err(Error::Unsupported(format!(
        "{} draws --mode {} from one volume texture (or stack) only, not {how}, where only \
         composite is implemented",
        method.name(),
        mode.name()
    )))
}

/// The error of an [`GpuRenderer::encode`] whose frame was not prepared (or whose
/// preparation failed): the renderer has nothing to draw.
pub(crate) fn not_prepared(method: Method) -> Error {
    Error::Gpu {
        during: "recording a frame",
        message: format!(
            "the {} renderer has no prepared frame for this view: call prepare (with this \
             view's format and size) before encode",
            method.name()
        ),
    }
}

/// A boxed renderer ([`crate::methods::MethodConfig::gpu_renderer`]) is a renderer, so that
/// [`crate::gpu::Offscreen`] can own one chosen at run time.
impl<R: GpuRenderer + ?Sized> GpuRenderer for Box<R> {
    fn method(&self) -> Method {
        (**self).method()
    }
    fn context(&self) -> &GpuContext {
        (**self).context()
    }
    fn format(&self) -> TargetFormat {
        (**self).format()
    }
    fn composite_path(&self) -> Option<CompositePath> {
        (**self).composite_path()
    }
    fn prepare(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        (**self).prepare(scene, spec, view_format)
    }
    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()> {
        (**self).encode(encoder, view)
    }
    fn gpu_memory_bytes(&self) -> u64 {
        (**self).gpu_memory_bytes()
    }
    fn set_fragment_counting(&mut self, on: bool) -> bool {
        (**self).set_fragment_counting(on)
    }
    fn fragment_count(&self) -> Result<Option<u64>> {
        (**self).fragment_count()
    }
}
