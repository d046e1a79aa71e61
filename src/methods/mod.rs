//! One place that turns a [`Method`] and a flat set of options into a [`Renderer`], so the
//! command line, the comparison demo and the benchmarks build renderers the same way.

pub mod axis_aligned;
pub mod proxy;
pub mod raycast;
pub mod reference;
pub mod view_aligned;

use crate::error::{Error, Result};
use crate::gpu::{ContextOptions, FormatChoice, GpuContext};
use crate::methods::axis_aligned::{
    AxisAlignedOptions, AxisAlignedRenderer, Compositing, OpacityCorrection, Stack,
};
use crate::methods::raycast::{RaycastOptions, RaycastRenderer, DEFAULT_EARLY_TERMINATION};
use crate::methods::reference::ReferenceRenderer;
use crate::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use crate::render::{Method, Renderer};

/// The options of every method in one flat struct; each renderer takes the ones it knows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MethodOptions {
    /// GPU framebuffer format ([`FormatChoice::Auto`]: the most precise, `rgba32float`).
    pub format: FormatChoice,
    /// Slicing: slices composited per fragment (`None`: the default for the format's
    /// composite path, see [`crate::gpu::composite`]).
    pub slices_per_pass: Option<u32>,
    /// Ray casters: early-termination threshold (`None`: off).
    pub early_termination: Option<f32>,
    /// GPU ray caster: empty-space skipping.
    pub empty_space_skipping: bool,
    /// GPU ray caster: jittered ray starts.
    pub jitter: bool,
    /// Axis-aligned: the stack.
    pub stack: Stack,
    /// Axis-aligned: two-slice blend between layers.
    pub interpolation: bool,
    /// Slicing: opacity correction for the real distance along each ray.
    pub opacity_correction: bool,
    /// Axis-aligned: compositing order.
    pub compositing: Compositing,
    /// Axis-aligned: cross-fade the two nearest stacks over this band of view angles around
    /// the switch (degrees); `None` switches abruptly.
    pub crossfade_deg: Option<f64>,
}

impl Default for MethodOptions {
    fn default() -> Self {
        MethodOptions {
            format: FormatChoice::Auto,
            slices_per_pass: None,
            early_termination: Some(DEFAULT_EARLY_TERMINATION),
            empty_space_skipping: true,
            jitter: false,
            stack: Stack::Auto,
            interpolation: true,
            opacity_correction: true,
            compositing: Compositing::BackToFront,
            crossfade_deg: None,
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

/// Builds the renderer for `method`. GPU methods need `ctx`.
pub fn create(
    method: Method,
    ctx: Option<&GpuContext>,
    o: &MethodOptions,
) -> Result<Box<dyn Renderer>> {
    let need_ctx = || {
        ctx.ok_or_else(|| {
            Error::param(
                "method",
                format!("{} runs on the GPU and needs a GpuContext", method.name()),
            )
        })
    };
    Ok(match method {
        Method::Reference => Box::new(ReferenceRenderer::new()),
        Method::Raycast => Box::new(RaycastRenderer::new(
            need_ctx()?,
            RaycastOptions {
                format: o.format,
                early_termination: o.early_termination,
                empty_space_skipping: o.empty_space_skipping,
                jitter: o.jitter,
                ..RaycastOptions::default()
            },
        )?),
        Method::AxisAligned => Box::new(AxisAlignedRenderer::new(
            need_ctx()?,
            AxisAlignedOptions {
                format: o.format,
                slices_per_pass: o.slices_per_pass,
                stack: o.stack,
                interpolation: o.interpolation,
                opacity_correction: if o.opacity_correction {
                    OpacityCorrection::Auto
                } else {
                    OpacityCorrection::Off
                },
                compositing: o.compositing,
                crossfade_deg: o.crossfade_deg,
                ..AxisAlignedOptions::default()
            },
        )?),
        Method::ViewAligned => Box::new(ViewAlignedRenderer::new(
            need_ctx()?,
            ViewAlignedOptions {
                format: o.format,
                slices_per_pass: o.slices_per_pass,
                opacity_correction: o.opacity_correction,
                ..ViewAlignedOptions::default()
            },
        )?),
    })
}
