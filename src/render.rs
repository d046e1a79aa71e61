//! The vocabulary every rendering method shares, without wgpu: [`Method`], [`FrameSpec`],
//! [`Frame`] and [`FrameStats`], and [`Renderer`], which every method implements (render a
//! scene, get an image back). The GPU methods' own interface, `gpu::GpuRenderer` (prepare a
//! frame, then record it into a caller's texture view on the caller's device), sits above
//! this in `gpu`, and `gpu::Offscreen` turns any of them into a [`Renderer`].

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
    /// [`MAX_SAMPLES_PER_RAY`] samples across the box diagonal. A distance longer than the
    /// diagonal is the diagonal: either samples each ray once over its whole chord (the same
    /// image), and past it f32 geometry and slab aprons would overflow (issue 37: 1e39 rendered
    /// an empty image).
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
        if d > diag {
            return Ok(diag);
        }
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

/// A boxed [`Renderer`] that is `Send` wherever wgpu's handles are (every target but the
/// web, whose GPU objects stay on one thread): [`MethodConfig::boxed_renderer`](crate::methods::MethodConfig::boxed_renderer).
#[cfg(not(target_arch = "wasm32"))]
pub type BoxedRenderer = Box<dyn Renderer + Send>;
/// A boxed [`Renderer`] (on the web, where GPU objects are not `Send`).
#[cfg(target_arch = "wasm32")]
pub type BoxedRenderer = Box<dyn Renderer>;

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
