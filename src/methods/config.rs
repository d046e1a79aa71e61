//! [`MethodConfig`]: a method and its options, the one place renderers are built from.

use crate::error::{Error, Result};
use crate::gpu::GpuRenderer;
use crate::gpu::{ContextOptions, FormatChoice, GpuContext, Offscreen};
use crate::render::{BoxedRenderer, Method, Renderer};
use crate::scene::classification::ClassificationChoice;
use crate::scene::optics::{OpacityCorrection, Termination};

use super::axis_aligned::{AxisAlignedOptions, AxisAlignedSlicer};
use super::raycast::{RaycastOptions, Raycaster};
use super::reference::{ReferenceOptions, ReferenceRenderer};
use super::view_aligned::{ViewAlignedOptions, ViewAlignedSlicer};

/// A method with its options: what a renderer is built from.
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// use volslice::methods::MethodConfig;
/// use volslice::Method;
/// let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
/// let mut config = MethodConfig::default_for(Method::ViewAligned);
/// if let MethodConfig::ViewAligned(o) = &mut config {
///     o.slices_per_pass = Some(1);
/// }
/// let renderer = config.renderer(Some(&ctx))?;
/// # Ok(()) }
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MethodConfig {
    /// The f64 CPU reference.
    Reference(ReferenceOptions),
    /// The GPU ray caster.
    Raycast(RaycastOptions),
    /// Axis-aligned slicing.
    AxisAligned(AxisAlignedOptions),
    /// View-aligned slicing.
    ViewAligned(ViewAlignedOptions),
}

impl MethodConfig {
    /// `method` with its default options.
    pub fn default_for(method: Method) -> MethodConfig {
        match method {
            Method::Reference => MethodConfig::Reference(ReferenceOptions::default()),
            Method::Raycast => MethodConfig::Raycast(RaycastOptions::default()),
            Method::AxisAligned => MethodConfig::AxisAligned(AxisAlignedOptions::default()),
            Method::ViewAligned => MethodConfig::ViewAligned(ViewAlignedOptions::default()),
        }
    }

    /// The method.
    pub fn method(&self) -> Method {
        match self {
            MethodConfig::Reference(_) => Method::Reference,
            MethodConfig::Raycast(_) => Method::Raycast,
            MethodConfig::AxisAligned(_) => Method::AxisAligned,
            MethodConfig::ViewAligned(_) => Method::ViewAligned,
        }
    }

    /// The framebuffer format of a GPU method (`None` for the reference).
    pub fn format(&self) -> Option<FormatChoice> {
        match self {
            MethodConfig::Reference(_) => None,
            MethodConfig::Raycast(o) => Some(o.format),
            MethodConfig::AxisAligned(o) => Some(o.format),
            MethodConfig::ViewAligned(o) => Some(o.format),
        }
    }

    /// Returns the config with framebuffer format `format` (the reference keeps f64).
    pub fn with_format(mut self, format: impl Into<FormatChoice>) -> MethodConfig {
        let f = format.into();
        match &mut self {
            MethodConfig::Reference(_) => {}
            MethodConfig::Raycast(o) => o.format = f,
            MethodConfig::AxisAligned(o) => o.format = f,
            MethodConfig::ViewAligned(o) => o.format = f,
        }
        self
    }

    /// Returns the config with opacity correction `c` (the reference integrates exactly).
    pub fn with_opacity_correction(mut self, c: OpacityCorrection) -> MethodConfig {
        match &mut self {
            MethodConfig::Reference(_) => {}
            MethodConfig::Raycast(o) => o.opacity_correction = c,
            MethodConfig::AxisAligned(o) => o.opacity_correction = c,
            MethodConfig::ViewAligned(o) => o.opacity_correction = c,
        }
        self
    }

    /// Returns the config with `slices_per_pass` for the slicers (the others have none).
    pub fn with_slices_per_pass(mut self, n: Option<u32>) -> MethodConfig {
        match &mut self {
            MethodConfig::AxisAligned(o) => o.slices_per_pass = n,
            MethodConfig::ViewAligned(o) => o.slices_per_pass = n,
            MethodConfig::Reference(_) | MethodConfig::Raycast(_) => {}
        }
        self
    }

    /// Returns the config with early termination `t` (`Auto`, `Off`, `At(T)`, or an
    /// `Option<f32>`: `None` off) for the GPU methods:
    /// the ray caster stops rays there, the slicers composite front to back and cull.
    pub fn with_early_termination(mut self, t: impl Into<Termination>) -> MethodConfig {
        let t = t.into();
        match &mut self {
            MethodConfig::Reference(_) => {}
            MethodConfig::Raycast(o) => o.early_termination = t,
            MethodConfig::AxisAligned(o) => o.early_termination = t,
            MethodConfig::ViewAligned(o) => o.early_termination = t,
        }
        self
    }

    /// Returns the config with classification `c` (the reference's pre-integrated mode
    /// integrates each slab exactly, without a table).
    pub fn with_classification(mut self, c: impl Into<ClassificationChoice>) -> MethodConfig {
        let c = c.into();
        match &mut self {
            MethodConfig::Reference(o) => o.classification = c,
            MethodConfig::Raycast(o) => o.classification = c,
            MethodConfig::AxisAligned(o) => o.classification = c,
            MethodConfig::ViewAligned(o) => o.classification = c,
        }
        self
    }

    /// Returns the config with empty-space skipping on or off for the GPU methods.
    pub fn with_empty_space_skipping(mut self, on: bool) -> MethodConfig {
        match &mut self {
            MethodConfig::Reference(_) => {}
            MethodConfig::Raycast(o) => o.empty_space_skipping = on,
            MethodConfig::AxisAligned(o) => o.empty_space_skipping = on,
            MethodConfig::ViewAligned(o) => o.empty_space_skipping = on,
        }
        self
    }

    /// The GPU renderer of a GPU method on `ctx`; the reference has none.
    pub fn gpu_renderer(&self, ctx: &GpuContext) -> Result<Box<dyn GpuRenderer>> {
        Ok(match self {
            MethodConfig::Reference(_) => {
                return Err(Error::param(
                    "method",
                    "the CPU reference does not draw on the GPU; use raycast, axis or view",
                ))
            }
            MethodConfig::Raycast(o) => Box::new(Raycaster::new(ctx, *o)?),
            MethodConfig::AxisAligned(o) => Box::new(AxisAlignedSlicer::new(ctx, *o)?),
            MethodConfig::ViewAligned(o) => Box::new(ViewAlignedSlicer::new(ctx, *o)?),
        })
    }

    /// The renderer: the CPU reference, or a GPU method behind an offscreen target
    /// ([`Offscreen`]); GPU methods need `ctx`.
    pub fn renderer(&self, ctx: Option<&GpuContext>) -> Result<Box<dyn Renderer>> {
        let r: Box<dyn Renderer> = self.boxed_renderer(ctx)?;
        Ok(r)
    }

    /// [`MethodConfig::renderer`] as a [`BoxedRenderer`]: one that moves between threads
    /// wherever wgpu's handles do (every target but the web), for holders that must be
    /// `Send` (a Python object, a worker).
    pub fn boxed_renderer(&self, ctx: Option<&GpuContext>) -> Result<BoxedRenderer> {
        if let MethodConfig::Reference(o) = self {
            return Ok(Box::new(ReferenceRenderer::with_options(*o)?));
        }
        let ctx = ctx.ok_or_else(|| {
            Error::param(
                "method",
                format!(
                    "{} runs on the GPU and needs a GpuContext",
                    self.method().name()
                ),
            )
        })?;
        Ok(match self {
            MethodConfig::Raycast(o) => Box::new(Offscreen::wrap(Raycaster::new(ctx, *o)?)),
            MethodConfig::AxisAligned(o) => {
                Box::new(Offscreen::wrap(AxisAlignedSlicer::new(ctx, *o)?))
            }
            MethodConfig::ViewAligned(o) => {
                Box::new(Offscreen::wrap(ViewAlignedSlicer::new(ctx, *o)?))
            }
            MethodConfig::Reference(o) => Box::new(ReferenceRenderer::with_options(*o)?),
        })
    }
}

/// The options of every method at once, as one command line sets them; each method's
/// [`MethodConfig`] is taken from it ([`AllOptions::config`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AllOptions {
    /// The CPU reference's.
    pub reference: ReferenceOptions,
    /// The ray caster's.
    pub raycast: RaycastOptions,
    /// Axis-aligned slicing's.
    pub axis_aligned: AxisAlignedOptions,
    /// View-aligned slicing's.
    pub view_aligned: ViewAlignedOptions,
}

impl Default for AllOptions {
    /// Every method's defaults, as a command line without flags sets them: the reference
    /// classifies as the GPU methods do (`auto`, where `ReferenceOptions::default` is the
    /// post-classified ground truth), so that a comparison measures each method against the
    /// exact integral of its own classification.
    fn default() -> AllOptions {
        AllOptions {
            reference: ReferenceOptions {
                classification: ClassificationChoice::Auto,
                ..ReferenceOptions::default()
            },
            raycast: RaycastOptions::default(),
            axis_aligned: AxisAlignedOptions::default(),
            view_aligned: ViewAlignedOptions::default(),
        }
    }
}

impl AllOptions {
    /// The configuration of `method`.
    pub fn config(&self, method: Method) -> MethodConfig {
        match method {
            Method::Reference => MethodConfig::Reference(self.reference),
            Method::Raycast => MethodConfig::Raycast(self.raycast),
            Method::AxisAligned => MethodConfig::AxisAligned(self.axis_aligned),
            Method::ViewAligned => MethodConfig::ViewAligned(self.view_aligned),
        }
    }
}

/// A GPU context when `method` needs one (honouring `WGPU_BACKEND` / `WGPU_ADAPTER_NAME`),
/// `None` for the CPU reference.
pub fn context_for(method: Method) -> Result<Option<GpuContext>> {
    match method {
        Method::Reference => Ok(None),
        _ => GpuContext::new(&ContextOptions::default()).map(Some),
    }
}
