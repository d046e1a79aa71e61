//! The fill-rate baseline: full-screen blended triangles of a trivial shader.

use super::*;

/// Mirrors `struct Fill` in `shaders/fill.wgsl` (layout checked by `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FillUniforms {
    pub(crate) color: [f32; 4],
}

/// The fill-rate baseline: `N` full-screen triangles of one constant premultiplied colour
/// (`shaders/fill.wgsl`), blended "over" (One, OneMinusSrcAlpha, like the slicers) into a
/// cleared target; every triangle covers every pixel once.
pub struct FillRate {
    ctx: GpuContext,
    shader: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    group: wgpu::BindGroup,
    _uniforms: wgpu::Buffer,
    pipelines: crate::gpu::pipeline::PipelineCache,
    target: Option<Target>,
    timer: GpuTimer,
}

impl std::fmt::Debug for FillRate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FillRate")
            .field("pipelines", &self.pipelines)
            .finish()
    }
}

impl FillRate {
    /// The baseline's resources on `ctx`.
    pub fn new(ctx: &GpuContext) -> Result<FillRate> {
        let d = ctx.device();
        ctx.scoped("creating the fill-rate baseline", || {
            let shader = crate::shaders::module(d, "fill.wgsl");
            let size = std::mem::size_of::<FillUniforms>();
            let fill_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice fill"),
                entries: &[uniform_entry(0, wgpu::ShaderStages::FRAGMENT, size)],
            });
            // Group 0 is the common prelude's, unused by fill.wgsl.
            let layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice fill"),
                bind_group_layouts: &[None, Some(&fill_layout)],
                immediate_size: 0,
            });
            let uniforms = uniform_buffer(d, "volslice fill colour", size);
            // A faint premultiplied grey: nothing saturates however many layers are drawn.
            let colour = FillUniforms {
                color: [1e-3, 1e-3, 1e-3, 2e-3],
            };
            ctx.queue()
                .write_buffer(&uniforms, 0, bytemuck::bytes_of(&colour));
            let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volslice fill"),
                layout: &fill_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                }],
            });
            Ok(FillRate {
                ctx: ctx.clone(),
                shader,
                layout,
                group,
                _uniforms: uniforms,
                pipelines: Default::default(),
                target: None,
                timer: GpuTimer::new(ctx),
            })
        })
    }

    fn pipeline(&mut self, format: wgpu::TextureFormat) -> Result<wgpu::RenderPipeline> {
        let desc = crate::gpu::pipeline::PipelineDesc::bufferless(
            "volslice fill",
            &self.layout,
            &self.shader,
            ("vs_fullscreen", "fs_fill"),
            format,
        )
        .blend(Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING));
        self.pipelines.get(&self.ctx, &desc)
    }

    /// Draws `triangles` full-screen triangles into a `width x height` target of `format`,
    /// `warmup` frames untimed and the median of `repeats`.
    pub fn measure(
        &mut self,
        format: TargetFormat,
        width: u32,
        height: u32,
        triangles: u32,
        warmup: usize,
        repeats: usize,
    ) -> Result<Baseline> {
        let pipeline = self.pipeline(format.wgpu())?;
        let target = Target::ensure(&mut self.target, &self.ctx, width, height, format)?;
        let ctx = &self.ctx;
        let (time, gpu_timed) =
            self.timer
                .median(ctx, "fill-rate baseline", warmup, repeats, |enc| {
                    crate::gpu::resources::draw_fullscreen(
                        enc,
                        "volslice fill",
                        target.view(),
                        &pipeline,
                        &self.group,
                        triangles,
                    );
                })?;
        Ok(Baseline {
            triangles,
            time,
            gpu_timed,
            samples_per_s: f64::from(width) * f64::from(height) * f64::from(triangles)
                / time.as_secs_f64().max(1e-12),
        })
    }
}
