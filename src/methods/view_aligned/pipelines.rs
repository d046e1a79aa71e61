//! The frame's pipeline, specialised on what it draws.

use super::*;
use crate::gpu::pipeline::{flag, termination_constant, F32Bits, ModeOverrides, Overrides};

/// What view-aligned slicing's pipelines compile in (view_aligned.wgsl's `override`
/// constants): one key for the slices, their passes and the brick-by-brick frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) struct ViewAlignedOverrides {
    /// `SHADING`: the headlight's gradient fetches.
    pub(super) shading: bool,
    /// `PERSPECTIVE`: each fragment rebuilds its ray (passes of several slices).
    pub(super) perspective: bool,
    /// `ATLAS`: the volume's bricks packed in one texture.
    pub(super) atlas: bool,
    /// `BRICKED`: streamed bricks, one pass per brick.
    pub(super) bricked: bool,
    /// `OPACITY_CORRECTION`.
    pub(super) opacity_correction: OpacityCorrection,
    /// `FRONT_TO_BACK`: passes composite under, for early termination.
    pub(super) front_to_back: bool,
    /// `PREINTEGRATED`: slabs between slices from the pre-integration table.
    pub(super) preintegrated: bool,
    /// `LEAPS`: passes leap over empty bricks.
    pub(super) leaps: bool,
    /// `TERMINATION`: the opacity at which a ray stops (`None`: never).
    pub(super) termination: Option<F32Bits>,
    /// `MODE` and `ISO_REFINE`.
    pub(super) mode: ModeOverrides,
}

impl Overrides for ViewAlignedOverrides {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("SHADING", flag(self.shading)),
            ("PERSPECTIVE", flag(self.perspective)),
            ("ATLAS", flag(self.atlas)),
            ("BRICKED", flag(self.bricked)),
            (
                "OPACITY_CORRECTION",
                self.opacity_correction.pipeline_constant(),
            ),
            ("FRONT_TO_BACK", flag(self.front_to_back)),
            ("PREINTEGRATED", flag(self.preintegrated)),
            // One slab length: every slice is the same distance from the next.
            ("PREINT_LENGTHS", flag(false)),
            ("LEAPS", flag(self.leaps)),
            ("TERMINATION", termination_constant(self.termination)),
        ]
        .into_iter()
        .chain(self.mode.constants())
        .collect()
    }
}

impl ViewAlignedSlicer {
    pub(super) fn pipeline(
        &mut self,
        shaded: bool,
        perspective: bool,
        mirrored: bool,
        mode: ModeOverrides,
    ) -> Result<wgpu::RenderPipeline> {
        let slice_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: VERTEX_BYTES,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x4,
                offset: 0,
                shader_location: 0,
            }],
        })];
        let pass_layout = [Some(composite::FOOTPRINT_LAYOUT)];
        let box_layout = [Some(composite::BOX_LAYOUT)];
        let over = Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING);
        let front_to_back = self.options.early_termination.is_on();
        let stencil = self.compositor.stencil_use();
        let (vertex, fragment, buffers, layout, blend) = match self.compositor.program() {
            Program::Pass if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_stencil",
                &box_layout,
                &self.pipeline_layout,
                Some(composite::blend_state(front_to_back)),
            ),
            Program::PassShader if stencil.is_some() => (
                "vs_pass_box",
                "fs_pass_shader",
                &box_layout,
                &self.shader_pipeline_layout,
                None,
            ),
            Program::Slice => (
                "vs_slice",
                "fs_slice",
                &slice_layout,
                &self.pipeline_layout,
                over,
            ),
            Program::Pass => (
                "vs_pass",
                "fs_pass",
                &pass_layout,
                &self.pipeline_layout,
                over,
            ),
            Program::PassShader => (
                "vs_pass",
                "fs_pass_shader",
                &pass_layout,
                &self.shader_pipeline_layout,
                None,
            ),
        };
        let format = self.compositor.draw_format(&self.ctx);
        // llvmpipe runs both sides of a branch under a mask, so the shading code (6 extra
        // fetches) cost unshaded frames 2x until it was compiled out through this override.
        let desc = PipelineDesc::bufferless(
            "volslice view-aligned",
            layout,
            &self.shader,
            (vertex, fragment),
            format,
        )
        .vertices(wgpu::PrimitiveTopology::TriangleList, buffers)
        .blend(blend)
        .overrides(ViewAlignedOverrides {
            shading: shaded,
            perspective,
            atlas: self.store.atlas().is_some(),
            bricked: false,
            opacity_correction: self.options.opacity_correction,
            front_to_back,
            preintegrated: self.decision.chosen.is_preintegrated(),
            // Leaps follow the transfer function's opacity: compositing's alone.
            leaps: self.options.empty_space_skipping
                && self.compositor.program() != Program::Slice
                && mode.composite(),
            termination: self.threshold.map(F32Bits::new),
            mode,
        })
        .stencil(stencil)
        .cull(stencil.map(|_| box_back_faces(mirrored)));
        self.pipelines.get(&self.ctx, &desc)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overrides_set_every_constant_of_the_shader() {
        let off = ViewAlignedOverrides {
            shading: false,
            perspective: false,
            atlas: false,
            bricked: false,
            opacity_correction: OpacityCorrection::Off,
            front_to_back: false,
            preintegrated: false,
            leaps: false,
            termination: None,
            mode: ModeOverrides::default(),
        };
        let on = ViewAlignedOverrides {
            shading: true,
            perspective: true,
            atlas: true,
            bricked: true,
            opacity_correction: OpacityCorrection::PerFragment,
            front_to_back: true,
            preintegrated: true,
            leaps: true,
            termination: Some(F32Bits::new(0.99)),
            mode: ModeOverrides {
                mode: 4,
                iso_refine: 4,
                labels: true,
                overlay: true,
            },
        };
        crate::gpu::pipeline::check_overrides("view_aligned.wgsl", &[], &[off, on]);
    }
}
