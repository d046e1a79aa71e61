//! The slice pipelines: layouts, and one pipeline per program, target format, compositing
//! order, shading and [`Variant`], created when a frame first needs it.

use crate::error::Result;
use crate::gpu::composite::{self, Program};
use crate::gpu::culling::StencilUse;
use crate::gpu::pipeline::{PipelineCache, PipelineDesc};
use crate::gpu::resources::{sampler_entry, texture_entry, uniform_entry};
use crate::gpu::{GpuContext, SceneBinding};

use super::slices::{SliceInstance, SlicingUniforms, Variant};
use super::Compositing;

#[derive(Debug)]
pub(super) struct SlicePipelines {
    pub(super) module: wgpu::ShaderModule,
    /// Bind group 1: uniforms, stack, sampler, slice list.
    pub(super) slice_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// With group 2, the image so far, for shader compositing.
    shader_pipeline_layout: wgpu::PipelineLayout,
    cache: PipelineCache,
}

impl SlicePipelines {
    pub(super) fn new(
        ctx: &GpuContext,
        scene_binding: &SceneBinding,
        prev_layout: &wgpu::BindGroupLayout,
    ) -> SlicePipelines {
        let device = ctx.device();
        let slice_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("axis-aligned slices"),
            entries: &[
                uniform_entry(
                    0,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    std::mem::size_of::<SlicingUniforms>(),
                ),
                texture_entry(
                    1,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: true },
                ),
                sampler_entry(2),
                texture_entry(
                    5,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: true },
                ),
                texture_entry(
                    6,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: true },
                ),
                texture_entry(
                    7,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: true },
                ),
                texture_entry(
                    4,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                ),
            ],
        });
        let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("axis-aligned slices"),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        let pipeline_layout = layout(&[Some(scene_binding.layout()), Some(&slice_layout)]);
        let shader_pipeline_layout = layout(&[
            Some(scene_binding.layout()),
            Some(&slice_layout),
            Some(prev_layout),
        ]);
        SlicePipelines {
            module: crate::shaders::module(device, "axis_aligned.wgsl"),
            slice_layout,
            pipeline_layout,
            shader_pipeline_layout,
            cache: PipelineCache::default(),
        }
    }

    /// The pipeline of `program` drawing into `format`.
    pub(super) fn get(
        &mut self,
        ctx: &GpuContext,
        (program, format): (Program, wgpu::TextureFormat),
        compositing: Compositing,
        shaded: bool,
        variant: Variant,
        (stencil, termination): (Option<StencilUse>, Option<f32>),
    ) -> Result<wgpu::RenderPipeline> {
        let blend = Some(composite::blend_state(
            compositing == Compositing::FrontToBack,
        ));
        let instance_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<SliceInstance>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        })];
        let footprint_layout = [Some(composite::FOOTPRINT_LAYOUT)];
        let box_layout = [Some(composite::BOX_LAYOUT)];
        let strip = wgpu::PrimitiveTopology::TriangleStrip;
        let list = wgpu::PrimitiveTopology::TriangleList;
        let (vertex, fragment, buffers, topology, layout, blend) = match program {
            Program::Slice if stencil.is_some() => (
                "vs_slice_box",
                "fs_slice_stencil",
                &box_layout,
                list,
                &self.pipeline_layout,
                blend,
            ),
            Program::Pass if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_stencil",
                &box_layout,
                list,
                &self.pipeline_layout,
                blend,
            ),
            Program::PassShader if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_shader",
                &box_layout,
                list,
                &self.shader_pipeline_layout,
                None,
            ),
            Program::Slice => (
                "vs_slice",
                "fs_slice",
                &instance_layout,
                strip,
                &self.pipeline_layout,
                blend,
            ),
            Program::Pass => (
                "vs_pass",
                "fs_pass",
                &footprint_layout,
                list,
                &self.pipeline_layout,
                blend,
            ),
            Program::PassShader => (
                "vs_pass",
                "fs_pass_shader",
                &footprint_layout,
                list,
                &self.shader_pipeline_layout,
                None,
            ),
        };
        // llvmpipe runs both sides of a branch under a mask: the 14 gradient fetches would
        // cost unshaded frames too unless compiled out here, and so would the second layer and
        // the per-fragment correction.
        let desc = PipelineDesc::bufferless(
            "axis-aligned slices",
            layout,
            &self.module,
            (vertex, fragment),
            format,
        )
        .vertices(topology, buffers)
        .blend(blend)
        .flag("SHADING", shaded)
        .flag("TWO_LAYERS", variant.two_layers)
        .constant("PARTS", f64::from(variant.parts.max(1)))
        .constant("OPACITY_CORRECTION", variant.correction.pipeline_constant())
        .flag("PERSPECTIVE", variant.perspective)
        .flag("PREINTEGRATED", variant.preintegrated)
        .flag("PREINT_LENGTHS", variant.preint_lengths)
        .flag("FRONT_TO_BACK", compositing == Compositing::FrontToBack)
        .constant("TERMINATION", termination.map_or(2.0, f64::from))
        .stencil(stencil)
        .cull(stencil.map(|_| wgpu::Face::Front));
        self.cache.get(ctx, &desc)
    }
}
