//! The slice pipelines: layouts, and one pipeline per program, target format, compositing
//! order, shading and [`Variant`], created when a frame first needs it.

use crate::error::Result;
use crate::gpu::composite::{self, Program};
use crate::gpu::culling::StencilUse;
use crate::gpu::pipeline::{
    flag, termination_constant, F32Bits, ModeOverrides, Overrides, PipelineCache, PipelineDesc,
};
use crate::gpu::resources::{sampler_entry, texture_entry, uniform_entry};
use crate::gpu::{GpuContext, SceneBinding};
use crate::scene::optics::OpacityCorrection;

use super::slices::{SliceInstance, SlicingUniforms, Variant};
use super::Compositing;

/// What the slice pipelines compile in (axis_aligned.wgsl's `override` constants; `PARTS`
/// only in the split stacks' module).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) struct SliceOverrides {
    /// `SHADING`: the headlight's gradient fetches.
    shading: bool,
    /// `TWO_LAYERS`: the two-slice blend between adjacent layers.
    two_layers: bool,
    /// `OPACITY_CORRECTION`, resolved for the projection.
    opacity_correction: OpacityCorrection,
    /// `PERSPECTIVE`: passes of several slices rebuild each pixel's ray.
    perspective: bool,
    /// `PREINTEGRATED`: slabs between consecutive slices from the table.
    preintegrated: bool,
    /// `PREINT_LENGTHS`: the table holds several slab lengths.
    preint_lengths: bool,
    /// `FRONT_TO_BACK`: composite under, for early termination.
    front_to_back: bool,
    /// `TERMINATION`: the opacity at which a ray stops (`None`: never).
    termination: Option<F32Bits>,
    /// `PARTS`: the arrays a split stack is in (`None`: one array, the other module).
    parts: Option<u32>,
    /// `MODE` and `ISO_REFINE`.
    mode: ModeOverrides,
}

impl Overrides for SliceOverrides {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        let mut constants = vec![
            ("SHADING", flag(self.shading)),
            ("TWO_LAYERS", flag(self.two_layers)),
            (
                "OPACITY_CORRECTION",
                self.opacity_correction.pipeline_constant(),
            ),
            ("PERSPECTIVE", flag(self.perspective)),
            ("PREINTEGRATED", flag(self.preintegrated)),
            ("PREINT_LENGTHS", flag(self.preint_lengths)),
            ("FRONT_TO_BACK", flag(self.front_to_back)),
            ("TERMINATION", termination_constant(self.termination)),
        ];
        constants.extend(self.mode.constants());
        if let Some(parts) = self.parts {
            constants.push(("PARTS", f64::from(parts)));
        }
        constants
    }
}

#[derive(Debug)]
pub(super) struct SlicePipelines {
    pub(super) module: wgpu::ShaderModule,
    /// Bind group 1: uniforms, stack, sampler, slice list.
    slice_layout: wgpu::BindGroupLayout,
    /// The same for stacks split into several arrays, with `split_module`.
    split_module: wgpu::ShaderModule,
    split_layout: wgpu::BindGroupLayout,
    split_pipeline_layout: wgpu::PipelineLayout,
    split_shader_pipeline_layout: wgpu::PipelineLayout,
    pipeline_layout: wgpu::PipelineLayout,
    /// With group 2, the image so far, for shader compositing.
    shader_pipeline_layout: wgpu::PipelineLayout,
    cache: PipelineCache<SliceOverrides>,
}

impl SlicePipelines {
    pub(super) fn new(
        ctx: &GpuContext,
        scene_binding: &SceneBinding,
        prev_layout: &wgpu::BindGroupLayout,
    ) -> SlicePipelines {
        let device = ctx.device();
        // Group 1: uniforms, the stack and its sampler, the slice list; split stacks add
        // their other arrays (5, 6, 7), so one-array stacks bind none of them.
        let group_layout = |split: bool| {
            let array = |binding| {
                texture_entry(
                    binding,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: true },
                )
            };
            let mut entries = vec![
                uniform_entry(
                    0,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    std::mem::size_of::<SlicingUniforms>(),
                ),
                array(1),
                sampler_entry(2),
                texture_entry(
                    4,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                ),
            ];
            if split {
                entries.extend([array(5), array(6), array(7)]);
            }
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("axis-aligned slices"),
                entries: &entries,
            })
        };
        let slice_layout = group_layout(false);
        let split_layout = group_layout(true);
        let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("axis-aligned slices"),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        let layouts = |group: &wgpu::BindGroupLayout| {
            [
                layout(&[Some(scene_binding.layout()), Some(group)]),
                layout(&[Some(scene_binding.layout()), Some(group), Some(prev_layout)]),
            ]
        };
        let [pipeline_layout, shader_pipeline_layout] = layouts(&slice_layout);
        let [split_pipeline_layout, split_shader_pipeline_layout] = layouts(&split_layout);
        SlicePipelines {
            module: crate::shaders::module(device, "axis_aligned.wgsl"),
            split_module: crate::shaders::module(device, "axis_aligned_split.wgsl"),
            slice_layout,
            split_layout,
            pipeline_layout,
            shader_pipeline_layout,
            split_pipeline_layout,
            split_shader_pipeline_layout,
            cache: PipelineCache::default(),
        }
    }

    /// Layout of group 1 for a stack in `parts` arrays.
    pub(super) fn group_layout(&self, parts: u32) -> &wgpu::BindGroupLayout {
        if parts > 1 {
            &self.split_layout
        } else {
            &self.slice_layout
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
        let split = variant.parts > 1;
        let (hw_layout, sh_layout, module) = if split {
            (
                &self.split_pipeline_layout,
                &self.split_shader_pipeline_layout,
                &self.split_module,
            )
        } else {
            (
                &self.pipeline_layout,
                &self.shader_pipeline_layout,
                &self.module,
            )
        };
        let box_layout = [Some(composite::BOX_LAYOUT)];
        let strip = wgpu::PrimitiveTopology::TriangleStrip;
        let list = wgpu::PrimitiveTopology::TriangleList;
        let (vertex, fragment, buffers, topology, layout, blend) = match program {
            Program::Slice if stencil.is_some() => (
                "vs_slice_box",
                "fs_slice_stencil",
                &box_layout,
                list,
                hw_layout,
                blend,
            ),
            Program::Pass if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_stencil",
                &box_layout,
                list,
                hw_layout,
                blend,
            ),
            Program::PassShader if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_shader",
                &box_layout,
                list,
                sh_layout,
                None,
            ),
            Program::Slice => (
                "vs_slice",
                "fs_slice",
                &instance_layout,
                strip,
                hw_layout,
                blend,
            ),
            Program::Pass => (
                "vs_pass",
                "fs_pass",
                &footprint_layout,
                list,
                hw_layout,
                blend,
            ),
            Program::PassShader => (
                "vs_pass",
                "fs_pass_shader",
                &footprint_layout,
                list,
                sh_layout,
                None,
            ),
        };
        // llvmpipe runs both sides of a branch under a mask: the 14 gradient fetches would
        // cost unshaded frames too unless compiled out here, and so would the second layer and
        // the per-fragment correction.
        let desc = PipelineDesc::bufferless(
            "axis-aligned slices",
            layout,
            module,
            (vertex, fragment),
            format,
        )
        .vertices(topology, buffers)
        .blend(blend)
        .overrides(SliceOverrides {
            shading: shaded,
            two_layers: variant.two_layers,
            opacity_correction: variant.correction,
            perspective: variant.perspective,
            preintegrated: variant.preintegrated,
            preint_lengths: variant.preint_lengths,
            front_to_back: compositing == Compositing::FrontToBack,
            termination: termination.map(F32Bits::new),
            parts: split.then_some(variant.parts),
            mode: variant.mode,
        })
        .stencil(stencil)
        .cull(stencil.map(|_| crate::gpu::culling::box_back_faces(variant.mirrored)));
        self.cache.get(ctx, &desc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overrides_set_every_constant_of_the_shaders() {
        let off = SliceOverrides {
            shading: false,
            two_layers: false,
            opacity_correction: OpacityCorrection::Off,
            perspective: false,
            preintegrated: false,
            preint_lengths: false,
            front_to_back: false,
            termination: None,
            parts: None,
            mode: ModeOverrides::default(),
        };
        let on = SliceOverrides {
            shading: true,
            two_layers: true,
            opacity_correction: OpacityCorrection::PerSlice,
            perspective: true,
            preintegrated: true,
            preint_lengths: true,
            front_to_back: true,
            termination: Some(F32Bits::new(0.99)),
            parts: None,
            mode: ModeOverrides {
                mode: 4,
                iso_refine: 4,
                labels: true,
                overlay: true,
            },
        };
        let check = crate::gpu::pipeline::check_overrides::<SliceOverrides>;
        check("axis_aligned.wgsl", &[], &[off, on]);
        let split = |k: SliceOverrides| SliceOverrides {
            parts: Some(3),
            ..k
        };
        check("axis_aligned_split.wgsl", &[], &[split(off), split(on)]);
    }
}
