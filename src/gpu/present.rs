//! From a linear premultiplied image to a view (`shaders/present.wgsl`): the copy by which a
//! frame composited in a renderer's own format reaches a caller's view of another format, and
//! [`DisplayPass`], which shows such an image (over a background, sRGB-encoded) in a window
//! texture or an 8-bit image.

use crate::error::Result;
use crate::gpu::pipeline::{flag, F32Bits, Overrides, PipelineCache, PipelineDesc};
use crate::gpu::resources::texture_entry;
use crate::gpu::GpuContext;

const SHADER: &str = "present.wgsl";

/// What a source image holds: f32 bit patterns in `rgba32uint`, or a float format.
fn holds_bits(format: wgpu::TextureFormat) -> bool {
    format == wgpu::TextureFormat::Rgba32Uint
}

/// The shader module, the two source layouts (group 2: bits at binding 0, float at binding 1)
/// and their pipeline layouts.
#[derive(Debug)]
struct Sources {
    module: wgpu::ShaderModule,
    /// Index 0: bits, 1: float.
    groups: [wgpu::BindGroupLayout; 2],
    layouts: [wgpu::PipelineLayout; 2],
}

impl Sources {
    fn new(ctx: &GpuContext, bits_layout: &wgpu::BindGroupLayout) -> Sources {
        let device = ctx.device();
        let float_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volslice present source (float)"),
            entries: &[texture_entry(
                1,
                wgpu::ShaderStages::FRAGMENT,
                wgpu::TextureViewDimension::D2,
                wgpu::TextureSampleType::Float { filterable: false },
            )],
        });
        let groups = [bits_layout.clone(), float_layout];
        let layouts = std::array::from_fn(|i| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice present"),
                // Group 0 is the common prelude's, unused here.
                bind_group_layouts: &[None, None, Some(&groups[i])],
                immediate_size: 0,
            })
        });
        Sources {
            module: crate::shaders::module(device, SHADER),
            groups,
            layouts,
        }
    }

    fn index(source_format: wgpu::TextureFormat) -> usize {
        if holds_bits(source_format) {
            0
        } else {
            1
        }
    }

    /// Bind group 2 reading `view` (of `format`).
    fn group(
        &self,
        ctx: &GpuContext,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
    ) -> wgpu::BindGroup {
        let i = Sources::index(format);
        ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("volslice present source"),
            layout: &self.groups[i],
            entries: &[wgpu::BindGroupEntry {
                binding: if i == 0 { 0 } else { 1 },
                resource: wgpu::BindingResource::TextureView(view),
            }],
        })
    }
}

/// A full-screen pass prepared for one source and one view format.
#[derive(Debug)]
pub(crate) struct PreparedCopy {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
}

impl PreparedCopy {
    /// Records the pass into `view` (cleared first).
    pub(crate) fn record(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) {
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "volslice present",
            view,
            wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
        );
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(2, &self.group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// Copies an image (bits or float) into a view of any format, value for value: the last step
/// of a frame composited in a renderer's own images.
#[derive(Debug)]
pub(crate) struct Resolve {
    sources: Sources,
    pipelines: PipelineCache,
}

impl Resolve {
    /// `bits_layout` is the layout of bind group 2 that reads an `rgba32uint` image at binding
    /// 0 (the shader-compositing images' read layout, so their bind groups serve here too).
    pub(crate) fn new(ctx: &GpuContext, bits_layout: &wgpu::BindGroupLayout) -> Resolve {
        Resolve {
            sources: Sources::new(ctx, bits_layout),
            pipelines: PipelineCache::default(),
        }
    }

    /// The copy of `source` (a view of `source_format`) into views of `view_format`.
    pub(crate) fn prepare(
        &mut self,
        ctx: &GpuContext,
        (source, source_format): (&wgpu::TextureView, wgpu::TextureFormat),
        view_format: wgpu::TextureFormat,
    ) -> Result<PreparedCopy> {
        let group = self.sources.group(ctx, source, source_format);
        let pipeline = self.pipeline(ctx, source_format, view_format)?;
        Ok(PreparedCopy { pipeline, group })
    }

    /// The copy from an existing bind group of the bits layout (a shader-compositing image).
    pub(crate) fn prepare_bits(
        &mut self,
        ctx: &GpuContext,
        group: &wgpu::BindGroup,
        view_format: wgpu::TextureFormat,
    ) -> Result<PreparedCopy> {
        let pipeline = self.pipeline(ctx, wgpu::TextureFormat::Rgba32Uint, view_format)?;
        Ok(PreparedCopy {
            pipeline,
            group: group.clone(),
        })
    }

    fn pipeline(
        &mut self,
        ctx: &GpuContext,
        source_format: wgpu::TextureFormat,
        view_format: wgpu::TextureFormat,
    ) -> Result<wgpu::RenderPipeline> {
        let i = Sources::index(source_format);
        let base = if i == 0 {
            "fs_copy_from_bits"
        } else {
            "fs_copy_from_float"
        };
        let fragment = crate::gpu::fragment_entry(base, view_format);
        self.pipelines.get(
            ctx,
            &PipelineDesc::bufferless(
                "volslice resolve",
                &self.sources.layouts[i],
                &self.sources.module,
                ("vs_present", &fragment),
                view_format,
            ),
        )
    }
}

/// What the display pass compiles in (present.wgsl's `override` constants; the copies read
/// none of them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct DisplayOverrides {
    /// `BG_R`, `BG_G`, `BG_B`: the linear background colour.
    background: [F32Bits; 3],
    /// `SRGB_ENCODE`: encode sRGB in the shader (a unorm view).
    srgb_encode: bool,
}

impl Overrides for DisplayOverrides {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        let [r, g, b] = self.background.map(|c| f64::from(c.get()));
        vec![
            ("BG_R", r),
            ("BG_G", g),
            ("BG_B", b),
            ("SRGB_ENCODE", flag(self.srgb_encode)),
        ]
    }
}

/// Shows a linear premultiplied RGBA image, as every renderer produces: composited over an
/// opaque background colour, clamped to [0, 1] and sRGB-encoded (in the shader for a unorm
/// view, by the hardware for an `*Srgb` view), into a view of a displayable format
/// (`rgba8unorm`, `bgra8unorm`, their sRGB twins, or a float format). What the viewer shows
/// and what an application embedding volslice draws into its window.
///
/// ```no_run
/// # fn f(ctx: &volslice::gpu::GpuContext, frame: &volslice::gpu::Target,
/// #      window: &wgpu::TextureView, encoder: &mut wgpu::CommandEncoder) -> volslice::Result<()> {
/// use volslice::gpu::DisplayPass;
/// let mut display = DisplayPass::new(ctx, wgpu::TextureFormat::Bgra8UnormSrgb, [0.0; 3]);
/// display.encode(encoder, (frame.view(), frame.storage_format()), window)?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct DisplayPass {
    ctx: GpuContext,
    sources: Sources,
    pipelines: PipelineCache<DisplayOverrides>,
    view_format: wgpu::TextureFormat,
    background: [f32; 3],
}

impl DisplayPass {
    /// A display pass into views of `view_format` over the linear `background` colour.
    pub fn new(ctx: &GpuContext, view_format: wgpu::TextureFormat, background: [f32; 3]) -> Self {
        // The same bit-pattern source layout as shader compositing's image so far.
        let bits_layout = crate::gpu::target::prev_image_layout(ctx.device());
        DisplayPass {
            ctx: ctx.clone(),
            sources: Sources::new(ctx, &bits_layout),
            pipelines: PipelineCache::default(),
            view_format,
            background,
        }
    }

    /// The view format it draws into.
    pub fn view_format(&self) -> wgpu::TextureFormat {
        self.view_format
    }

    /// Records the display of `source` (a view of a linear premultiplied image and its
    /// texture format: a float format, or `rgba32uint` holding f32 bit patterns as
    /// [`crate::gpu::Target`] stores `rgba32float` where the device cannot render it) into
    /// `view`, which must be of [`DisplayPass::view_format`] and the source's size.
    pub fn encode(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        (source, source_format): (&wgpu::TextureView, wgpu::TextureFormat),
        view: &wgpu::TextureView,
    ) -> Result<()> {
        let i = Sources::index(source_format);
        let fragment = if i == 0 {
            "fs_display_from_bits"
        } else {
            "fs_display_from_float"
        };
        let desc = PipelineDesc::bufferless(
            "volslice display",
            &self.sources.layouts[i],
            &self.sources.module,
            ("vs_present", fragment),
            self.view_format,
        )
        .overrides(DisplayOverrides {
            background: self.background.map(F32Bits::new),
            srgb_encode: !self.view_format.is_srgb(),
        });
        let pipeline = self.pipelines.get(&self.ctx, &desc)?;
        let group = self.sources.group(&self.ctx, source, source_format);
        PreparedCopy { pipeline, group }.record(encoder, view);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// common.wgsl's classification constants, which no entry point of this shader reads.
    const CLASSIFICATION: &[&str] = &[
        "OPACITY_CORRECTION",
        "PREINTEGRATED",
        "PREINT_LENGTHS",
        "LABELS",
        "OVERLAY",
    ];

    #[test]
    fn the_display_overrides_set_every_constant_of_the_shader() {
        let key = |srgb_encode| DisplayOverrides {
            background: [0.1, 0.2, 0.3].map(F32Bits::new),
            srgb_encode,
        };
        crate::gpu::pipeline::check_overrides(
            "present.wgsl",
            CLASSIFICATION,
            &[key(false), key(true)],
        );
    }
}
