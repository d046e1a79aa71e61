//! The cross-fade between two stacks around the switching angle: the weight, and the second
//! image blended over the first with a blend constant.

use glam::DVec3;

use crate::error::Result;
use crate::gpu::pipeline::{PipelineCache, PipelineDesc};
use crate::gpu::resources::texture_entry;
use crate::gpu::GpuContext;

use super::Axis;

/// The second stack and its weight when `dir` lies within `band_deg / 2` of a switching angle.
///
/// With `theta_a`, `theta_b` the angles between `dir` and the two axes closest to it, the
/// distance from the switch is `psi = (theta_b - theta_a) / 2` (for a rotation in the plane of
/// the two axes, the rotation angle past the switch); the second stack gets weight
/// `1/2 - psi / band`, which is 1/2 on the switch and 0 at the band's edge, so the image is
/// continuous across both.
pub fn crossfade_weight(dir: DVec3, band_deg: f64) -> Option<(Axis, f64)> {
    let d = dir.abs();
    let a = Axis::of_direction(dir).index();
    let b = (0..3)
        .filter(|&i| i != a)
        .max_by(|&i, &j| d[i].total_cmp(&d[j]).then(j.cmp(&i)))?;
    let len = d.length();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let angle = |c: f64| (c / len).clamp(0.0, 1.0).acos().to_degrees();
    let psi = 0.5 * (angle(d[b]) - angle(d[a]));
    (psi < 0.5 * band_deg).then(|| (Axis::ALL[b], 0.5 - psi / band_deg))
}

/// The offscreen image of the second stack and the pass that blends it over the first.
#[derive(Debug)]
pub(super) struct Crossfade {
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: PipelineCache,
    image: Option<FadeImage>,
}

#[derive(Debug)]
struct FadeImage {
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    group: wgpu::BindGroup,
    key: (wgpu::TextureFormat, u32, u32),
    bytes: u64,
}

/// A cross-fade prepared for one frame.
#[derive(Debug)]
pub(super) struct PreparedFade {
    pipeline: wgpu::RenderPipeline,
    weight: f64,
}

impl Crossfade {
    pub(super) fn new(ctx: &GpuContext) -> Crossfade {
        let device = ctx.device();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("axis-aligned cross-fade"),
            entries: &[texture_entry(
                3,
                wgpu::ShaderStages::FRAGMENT,
                wgpu::TextureViewDimension::D2,
                wgpu::TextureSampleType::Float { filterable: false },
            )],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("axis-aligned cross-fade"),
            bind_group_layouts: &[None, Some(&layout)],
            immediate_size: 0,
        });
        Crossfade {
            layout,
            pipeline_layout,
            pipelines: PipelineCache::default(),
            image: None,
        }
    }

    /// The fade pipeline for frames drawn in `format` and the second image of the frame's
    /// size, for `weight`.
    pub(super) fn prepare(
        &mut self,
        ctx: &GpuContext,
        module: &wgpu::ShaderModule,
        format: wgpu::TextureFormat,
        (width, height): (u32, u32),
        weight: f64,
    ) -> Result<PreparedFade> {
        let blend = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Constant,
            dst_factor: wgpu::BlendFactor::OneMinusConstant,
            operation: wgpu::BlendOperation::Add,
        };
        let desc = PipelineDesc::bufferless(
            "axis-aligned cross-fade",
            &self.pipeline_layout,
            module,
            ("vs_fade", "fs_fade"),
            format,
        )
        .blend(Some(wgpu::BlendState {
            color: blend,
            alpha: blend,
        }));
        let pipeline = self.pipelines.get(ctx, &desc)?;
        let key = (format, width, height);
        if self.image.as_ref().is_none_or(|t| t.key != key) {
            self.image = None;
            let texture = crate::gpu::resources::texture_2d(
                ctx,
                "axis-aligned cross-fade image",
                (width, height, 1),
                format,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )?;
            let view = texture.create_view(&Default::default());
            let group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("axis-aligned cross-fade"),
                layout: &self.layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&view),
                }],
            });
            let bytes = u64::from(width)
                * u64::from(height)
                * u64::from(format.block_copy_size(None).unwrap_or(16));
            self.image = Some(FadeImage {
                _texture: texture,
                view,
                group,
                key,
                bytes,
            });
        }
        Ok(PreparedFade { pipeline, weight })
    }

    /// Records the second stack (`draw` into a cleared pass on the fade image), then its blend
    /// over `frame`.
    pub(super) fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        frame: &wgpu::TextureView,
        fade: &PreparedFade,
        draw: impl FnOnce(&mut wgpu::RenderPass<'_>),
    ) {
        let Some(image) = &self.image else {
            return;
        };
        {
            let mut pass = crate::gpu::resources::color_pass(
                encoder,
                "axis-aligned slices, second stack",
                &image.view,
                wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
            );
            draw(&mut pass);
        }
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "axis-aligned cross-fade",
            frame,
            wgpu::LoadOp::Load,
        );
        pass.set_pipeline(&fade.pipeline);
        pass.set_bind_group(1, &image.group, &[]);
        let w = fade.weight;
        pass.set_blend_constant(wgpu::Color {
            r: w,
            g: w,
            b: w,
            a: w,
        });
        pass.draw(0..3, 0..1);
    }

    /// Bytes of the second image.
    pub(super) fn memory_bytes(&self) -> u64 {
        self.image.as_ref().map_or(0, |t| t.bytes)
    }
}
