//! The interfaces of the rendering methods: [`Renderer`], which every method implements
//! (render a scene, get an image back), and [`GpuRenderer`], which the GPU methods implement
//! (prepare a frame, then record it into a caller's texture view on the caller's device).
//! [`crate::gpu::Offscreen`] turns any [`GpuRenderer`] into a [`Renderer`].

#![cfg_attr(
    not(feature = "gpu"),
    allow(
        rustdoc::broken_intra_doc_links,
        reason = "the docs name the GPU interface"
    )
)]

use std::time::Duration;

use crate::error::{Error, Result};
use crate::format::{CompositePath, TargetFormat};
#[cfg(feature = "gpu")]
use crate::gpu::GpuContext;
use crate::image::Image;
use crate::scene::classification::ClassificationDecision;
use crate::scene::Scene;

/// The rendering methods.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// The f64 CPU ray integrator, the ground truth.
    Reference,
    /// The GPU ray caster (image order).
    Raycast,
    /// Axis-aligned slicing: three stacks of 2D textures.
    AxisAligned,
    /// View-aligned slicing: one 3D texture, proxy polygons every frame.
    ViewAligned,
}

impl Method {
    /// Every method, reference first.
    pub const ALL: [Method; 4] = [
        Method::Reference,
        Method::Raycast,
        Method::AxisAligned,
        Method::ViewAligned,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Reference => "reference",
            Method::Raycast => "raycast",
            Method::AxisAligned => "axis",
            Method::ViewAligned => "view",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "method",
                    format!("unknown method {s:?}; use reference, raycast, axis or view"),
                )
            })
    }
}

/// The most samples along one ray a frame may ask for (box diagonal / sample distance).
pub const MAX_SAMPLES_PER_RAY: f64 = 65536.0;

/// What to render: image size and sample distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSpec {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// World-unit distance between samples (ray casters) or slices (slicing); `None` is
    /// [`Scene::default_sample_distance`].
    pub sample_distance: Option<f64>,
}

impl FrameSpec {
    /// A frame of `width x height` at the default sample distance.
    pub fn new(width: u32, height: u32) -> FrameSpec {
        FrameSpec {
            width,
            height,
            sample_distance: None,
        }
    }

    /// Returns the spec with a sample distance.
    pub fn with_sample_distance(mut self, d: f64) -> FrameSpec {
        self.sample_distance = Some(d);
        self
    }

    /// The sample distance for `scene`, checked: finite, positive, and at most
    /// [`MAX_SAMPLES_PER_RAY`] samples across the box diagonal.
    pub fn sample_distance(&self, scene: &Scene) -> Result<f64> {
        let d = self
            .sample_distance
            .unwrap_or_else(|| scene.default_sample_distance());
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::param(
                "sample-distance",
                format!("{d} must be finite and positive"),
            ));
        }
        let diag = 2.0 * scene.volume().bounding_radius();
        if diag / d > MAX_SAMPLES_PER_RAY {
            return Err(Error::param(
                "sample-distance",
                format!(
                    "{d} would take {:.0} samples across the box diagonal {diag}; the limit is {MAX_SAMPLES_PER_RAY}",
                    diag / d
                ),
            ));
        }
        Ok(d)
    }
}

/// How long a frame took.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTiming {
    /// GPU time between the first and last command, from timestamp queries.
    pub gpu: Option<Duration>,
    /// Wall time from submit until the GPU finished.
    pub wall: Duration,
}

impl FrameTiming {
    /// The GPU time if measured, else the wall time.
    pub fn best(&self) -> Duration {
        self.gpu.unwrap_or(self.wall)
    }
}

/// What a renderer measured about one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// GPU and wall time of the frame's GPU work (zero GPU time for the CPU reference).
    pub timing: FrameTiming,
    /// CPU time spent on proxy geometry, for slicing methods.
    pub geometry_cpu: Option<Duration>,
    /// Slices drawn, for slicing methods.
    pub slices: Option<u32>,
    /// GPU memory the renderer holds after the frame, in bytes.
    pub gpu_memory_bytes: u64,
    /// The framebuffer format the frame was composited into (`None` for the CPU reference,
    /// which keeps f64 until the image is stored as f32).
    pub format: Option<TargetFormat>,
    /// How the slices were composited: by the blending hardware or in the shader (`None`
    /// for the ray casters and the reference, which write each pixel once).
    pub composite: Option<CompositePath>,
    /// Draw passes of the frame's slices, for slicing methods (slices / passes = slices
    /// composited per fragment).
    pub passes: Option<u32>,
    /// Fragments the slices ran, measured by the GPU, where counting was turned on
    /// ([`GpuRenderer::set_fragment_counting`]) and the device can count.
    pub fragments: Option<u64>,
    /// Bricks drawn, where the volume is split into bricks; `None` for one texture.
    pub bricks: Option<u32>,
    /// The classification the frame used and, where it was chosen (`auto`), why.
    pub classification: Option<ClassificationDecision>,
    /// The early-termination threshold the frame used (`None`: every ray to its end).
    pub termination: Option<f32>,
}

impl FrameStats {
    /// What the frame resolved from `auto` options, in one line: the classification and
    /// why, and the early-termination threshold, e.g. `classification post (auto: ...);
    /// termination 0.99999`.
    pub fn resolved_summary(&self) -> String {
        let c = self
            .classification
            .map_or_else(|| "-".to_string(), |d| d.reason());
        let t = self
            .termination
            .map_or_else(|| "off".to_string(), |t| t.to_string());
        format!("classification {c}; termination {t}")
    }

    /// The format as a table shows it: `rgba32float`, `rgba32float/shader` where the shader
    /// composited (no hardware blending), `f64` for the CPU reference.
    pub fn format_label(&self) -> String {
        match (self.format, self.composite) {
            (None, _) => "f64".into(),
            (Some(f), Some(CompositePath::Shader)) => format!("{}/shader", f.name()),
            (Some(f), _) => f.name().into(),
        }
    }
}

/// A rendered frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Linear premultiplied RGBA, alpha = accumulated opacity.
    pub image: Image,
    /// What was measured.
    pub stats: FrameStats,
}

/// A rendering method. The demo, the tests and the benchmarks all drive this interface.
pub trait Renderer {
    /// Which method this is.
    fn method(&self) -> Method;

    /// Renders the scene and reads the result back.
    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame>;

    /// GPU memory held right now, in bytes (0 for CPU renderers).
    fn gpu_memory_bytes(&self) -> u64 {
        0
    }

    /// Counts the fragments of the following frames into [`FrameStats::fragments`] (the
    /// slicers, on a device with pipeline-statistics queries), or stops; returns whether
    /// this renderer can count.
    fn set_fragment_counting(&mut self, on: bool) -> bool {
        !on
    }
}

/// What a GPU renderer prepared for one frame (the CPU side of [`FrameStats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EncodeStats {
    /// CPU time spent on proxy geometry or the slice list, for slicing methods.
    pub geometry_cpu: Option<Duration>,
    /// Slices drawn, for slicing methods (both stacks while axis-aligned slicing cross-fades).
    pub slices: Option<u32>,
    /// Draw passes of the slices, for slicing methods.
    pub passes: Option<u32>,
    /// Bricks drawn, where the volume is split into bricks (`gpu::bricks`); `None` for one
    /// texture.
    pub bricks: Option<u32>,
    /// The classification the frame uses and, where it was chosen (`auto`), why.
    pub classification: Option<ClassificationDecision>,
    /// The early-termination threshold the frame uses (`None`: every ray to its end).
    pub termination: Option<f32>,
}

#[cfg(feature = "gpu")]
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
#[cfg(feature = "gpu")]
pub trait GpuMethod: GpuRenderer + Sized {
    /// Its options.
    type Options;
    /// The renderer on `ctx`.
    fn create(ctx: &GpuContext, options: Self::Options) -> Result<Self>;
}

#[cfg(feature = "gpu")]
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
#[cfg(feature = "gpu")]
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
