//! The frame's pipeline, specialised on what it draws.

use super::*;

impl ViewAlignedSlicer {
    pub(super) fn pipeline(
        &mut self,
        shaded: bool,
        perspective: bool,
        mirrored: bool,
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
        .flag("SHADING", shaded)
        .flag("PERSPECTIVE", perspective)
        .flag("ATLAS", self.atlas.is_some())
        .constant(
            "OPACITY_CORRECTION",
            self.options.opacity_correction.pipeline_constant(),
        )
        .flag("FRONT_TO_BACK", front_to_back)
        .flag("PREINTEGRATED", self.decision.chosen.is_preintegrated())
        .flag(
            "LEAPS",
            self.options.empty_space_skipping && self.compositor.program() != Program::Slice,
        )
        .constant("TERMINATION", self.threshold.map_or(2.0, f64::from))
        .stencil(stencil)
        .cull(stencil.map(|_| box_back_faces(mirrored)));
        self.pipelines.get(&self.ctx, &desc)
    }
}
