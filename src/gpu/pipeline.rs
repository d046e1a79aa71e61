//! Render pipelines: one description for every pipeline volslice creates, and one keyed cache
//! that every renderer keeps its pipelines in.
//!
//! A renderer's pipelines differ only in what is compiled into them: the entry points, the
//! target format, the blend state, the vertex layout and topology, and the WGSL `override`
//! constants (llvmpipe runs both sides of a branch under a mask, so optional work, such as
//! shading, is compiled out rather than branched over). [`PipelineDesc`] names all of these;
//! [`PipelineCache`] creates each distinct one once, keyed on exactly those fields.

use std::collections::HashMap;

use crate::error::Result;
use crate::gpu::GpuContext;

/// Everything that defines one render pipeline of a renderer: both stages from one module,
/// one colour target.
#[derive(Clone, Debug)]
pub(crate) struct PipelineDesc<'a> {
    /// Debug label.
    pub(crate) label: &'static str,
    /// The pipeline layout (fixed per entry-point pair within a renderer).
    pub(crate) layout: &'a wgpu::PipelineLayout,
    /// The shader module holding both entry points.
    pub(crate) module: &'a wgpu::ShaderModule,
    /// Vertex entry point.
    pub(crate) vertex: &'static str,
    /// Fragment entry point (a `_bits` variant for `rgba32uint` targets, see
    /// [`crate::gpu::fragment_entry`]).
    pub(crate) fragment: String,
    /// Vertex buffer layouts (none for pipelines that generate their vertices).
    pub(crate) buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    /// Primitive topology.
    pub(crate) topology: wgpu::PrimitiveTopology,
    /// The colour target's format.
    pub(crate) format: wgpu::TextureFormat,
    /// The colour target's blend state (`None`: written, not blended).
    pub(crate) blend: Option<wgpu::BlendState>,
    /// Values of the WGSL `override` constants.
    pub(crate) constants: Vec<(&'static str, f64)>,
    /// The stencil test, where the pass has a stencil attachment (`gpu::culling`).
    pub(crate) stencil: Option<StencilUse>,
    /// Faces not drawn.
    pub(crate) cull: Option<wgpu::Face>,
    /// No colour target (a pass that writes only the stencil).
    pub(crate) no_target: bool,
}

impl<'a> PipelineDesc<'a> {
    /// A pipeline that draws without vertex buffers (full-screen triangles, quads generated
    /// from the vertex index) into `format`, unblended, no constants.
    pub(crate) fn bufferless(
        label: &'static str,
        layout: &'a wgpu::PipelineLayout,
        module: &'a wgpu::ShaderModule,
        (vertex, fragment): (&'static str, &str),
        format: wgpu::TextureFormat,
    ) -> PipelineDesc<'a> {
        PipelineDesc {
            label,
            layout,
            module,
            vertex,
            fragment: fragment.to_string(),
            buffers: &[],
            topology: wgpu::PrimitiveTopology::TriangleList,
            format,
            blend: None,
            constants: Vec::new(),
            stencil: None,
            cull: None,
            no_target: false,
        }
    }

    /// Returns the description with `blend`.
    pub(crate) fn blend(mut self, blend: Option<wgpu::BlendState>) -> Self {
        self.blend = blend;
        self
    }

    /// Returns the description with override `name` set to `value`.
    pub(crate) fn stencil(mut self, stencil: Option<StencilUse>) -> Self {
        self.stencil = stencil;
        self
    }

    pub(crate) fn cull(mut self, face: Option<wgpu::Face>) -> Self {
        self.cull = face;
        self
    }

    pub(crate) fn no_target(mut self) -> Self {
        self.no_target = true;
        self
    }

    pub(crate) fn constant(mut self, name: &'static str, value: f64) -> Self {
        self.constants.push((name, value));
        self
    }

    /// Returns the description with override `name` set to 1 (true) or 0 (false).
    pub(crate) fn flag(self, name: &'static str, on: bool) -> Self {
        self.constant(name, if on { 1.0 } else { 0.0 })
    }

    /// Returns the description drawing `topology` from `buffers`.
    pub(crate) fn vertices(
        mut self,
        topology: wgpu::PrimitiveTopology,
        buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    ) -> Self {
        self.topology = topology;
        self.buffers = buffers;
        self
    }

    /// What distinguishes this pipeline from the renderer's others.
    fn key(&self) -> PipelineKey {
        let mut constants: Vec<(&'static str, u64)> = self
            .constants
            .iter()
            .map(|&(n, v)| (n, v.to_bits()))
            .collect();
        constants.sort_unstable();
        PipelineKey {
            vertex: self.vertex,
            fragment: self.fragment.clone(),
            topology: self.topology,
            format: self.format,
            blend: self.blend,
            constants,
            stencil: self.stencil,
            cull: self.cull,
            no_target: self.no_target,
        }
    }

    /// Creates the pipeline (inside an error scope, so a bad description is an error).
    pub(crate) fn create(&self, ctx: &GpuContext) -> Result<wgpu::RenderPipeline> {
        let target = [Some(wgpu::ColorTargetState {
            format: self.format,
            blend: self.blend,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        ctx.scoped("creating a render pipeline", || {
            Ok(ctx
                .device()
                .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some(self.label),
                    layout: Some(self.layout),
                    vertex: wgpu::VertexState {
                        module: self.module,
                        entry_point: Some(self.vertex),
                        compilation_options: wgpu::PipelineCompilationOptions {
                            constants: &self.constants,
                            ..Default::default()
                        },
                        buffers: self.buffers,
                    },
                    primitive: wgpu::PrimitiveState {
                        topology: self.topology,
                        cull_mode: self.cull,
                        ..Default::default()
                    },
                    depth_stencil: self.stencil.map(StencilUse::state),
                    multisample: wgpu::MultisampleState::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: self.module,
                        entry_point: Some(&self.fragment),
                        compilation_options: wgpu::PipelineCompilationOptions {
                            constants: &self.constants,
                            ..Default::default()
                        },
                        targets: if self.no_target { &[] } else { &target },
                    }),
                    multiview_mask: None,
                    cache: None,
                }))
        })
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct PipelineKey {
    vertex: &'static str,
    fragment: String,
    topology: wgpu::PrimitiveTopology,
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
    constants: Vec<(&'static str, u64)>,
    stencil: Option<StencilUse>,
    cull: Option<wgpu::Face>,
    no_target: bool,
}

/// A renderer's pipelines, each created the first time a frame needs it.
///
/// The key is what a [`PipelineDesc`] compiles in; its layout, module and vertex layouts are
/// fixed per entry-point pair within one renderer, so one cache must not be shared between
/// renderers with different layouts.
#[derive(Debug, Default)]
pub(crate) struct PipelineCache {
    pipelines: HashMap<PipelineKey, wgpu::RenderPipeline>,
}

impl PipelineCache {
    /// The pipeline `desc` describes, created now if it is new.
    pub(crate) fn get(
        &mut self,
        ctx: &GpuContext,
        desc: &PipelineDesc<'_>,
    ) -> Result<wgpu::RenderPipeline> {
        let key = desc.key();
        if let Some(p) = self.pipelines.get(&key) {
            return Ok(p.clone());
        }
        let p = desc.create(ctx)?;
        self.pipelines.insert(key, p.clone());
        Ok(p)
    }
}

/// Which stencil test a pipeline runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum StencilUse {
    /// Slices: pass where the unit's reference exceeds the stored value, then store it.
    Units,
    /// The occlusion check: store the reference (255) wherever the fragment survives.
    Mark,
}

impl StencilUse {
    /// The depth-stencil state of a pipeline.
    pub(crate) fn state(self) -> wgpu::DepthStencilState {
        let compare = match self {
            StencilUse::Units => wgpu::CompareFunction::Greater,
            StencilUse::Mark => wgpu::CompareFunction::Always,
        };
        let face = wgpu::StencilFaceState {
            compare,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::Replace,
        };
        wgpu::DepthStencilState::stencil(
            STENCIL_FORMAT,
            wgpu::StencilState {
                front: face,
                back: face,
                read_mask: 0xff,
                write_mask: 0xff,
            },
        )
    }
}

/// The stencil attachment's format.
pub(crate) const STENCIL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Stencil8;
