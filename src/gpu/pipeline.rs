//! Render pipelines: one description for every pipeline volslice creates, and one keyed cache
//! that every renderer keeps its pipelines in.
//!
//! A renderer's pipelines differ only in what is compiled into them: the entry points, the
//! target format, the blend state, the vertex layout and topology, and the WGSL `override`
//! constants (llvmpipe runs both sides of a branch under a mask, so optional work, such as
//! shading, is compiled out rather than branched over). [`PipelineDesc`] names all of these;
//! [`PipelineCache`] creates each distinct one once, keyed on exactly those fields.
//!
//! The override constants are typed: each shader program has one [`Overrides`] struct (the ray
//! caster's, the slicers', the present pass's...), hashable, so that the cache keys on it and
//! the compiler checks every use; its `constants` is the one place where the WGSL names are
//! spelt, and each struct's unit test ([`check_overrides`]) holds those names to the shader's
//! `override` declarations, both ways.

use std::collections::HashMap;
use std::fmt::Debug;
use std::hash::Hash;

use crate::error::Result;
use crate::gpu::GpuContext;

/// The values of one shader program's WGSL `override` constants, as a typed key.
pub(crate) trait Overrides: Clone + Debug + Eq + Hash {
    /// Each constant's WGSL name and value (`bool` as 0 or 1).
    fn constants(&self) -> Vec<(&'static str, f64)>;
}

/// A program without override constants.
impl Overrides for () {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// An `f32` override value in a key: its bits, so that the key can be hashed and compared
/// (the same bits compile the same pipeline).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct F32Bits(u32);

impl F32Bits {
    pub(crate) fn new(value: f32) -> F32Bits {
        F32Bits(value.to_bits())
    }

    pub(crate) fn get(self) -> f32 {
        f32::from_bits(self.0)
    }
}

/// The `TERMINATION` constant of the slicers' compositing (composite.wgsl): the opacity
/// `1 - T` at which a ray stops; 2.0 (never reached) where termination is off.
pub(crate) fn termination_constant(threshold: Option<F32Bits>) -> f64 {
    threshold.map_or(2.0, |t| f64::from(t.get()))
}

/// `shaders/modes.wgsl`'s override constants, which every method that draws the rendering
/// modes compiles in: `MODE`, `ISO_REFINE`, `LABELS` and `OVERLAY`. The default is composite (no mode code runs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub(crate) struct ModeOverrides {
    /// `MODE`: [`crate::scene::mode::RenderMode::pipeline_constant`].
    pub(crate) mode: u32,
    /// `ISO_REFINE`: the isosurfaces' [`crate::scene::mode::Isosurface::refinement`] (0 in the other modes).
    pub(crate) iso_refine: u32,
    /// `LABELS`: the volume is a label map, sampled by the winning label
    /// ([`crate::scene::labels`]) and classified by the nearest table entry.
    pub(crate) labels: bool,
    /// `OVERLAY`: a segmentation is drawn over the volume ([`crate::scene::overlay`]).
    pub(crate) overlay: bool,
}

impl ModeOverrides {
    /// The constants of `scene`'s mode.
    pub(crate) fn of(scene: &crate::scene::Scene) -> ModeOverrides {
        let mode = scene.mode();
        ModeOverrides {
            mode: mode.pipeline_constant(),
            iso_refine: mode.isosurface().map_or(0, |iso| iso.refinement),
            labels: scene.volume().is_labels(),
            overlay: scene.overlay().is_some(),
        }
    }

    /// Whether the mode is composite.
    pub(crate) fn composite(self) -> bool {
        self.mode == 0
    }

    /// The four constants, for an [`Overrides::constants`].
    pub(crate) fn constants(self) -> [(&'static str, f64); 4] {
        [
            ("MODE", f64::from(self.mode)),
            ("ISO_REFINE", f64::from(self.iso_refine)),
            ("LABELS", flag(self.labels)),
            ("OVERLAY", flag(self.overlay)),
        ]
    }
}

/// `on` as a WGSL `bool` override value.
pub(crate) fn flag(on: bool) -> f64 {
    if on {
        1.0
    } else {
        0.0
    }
}

/// Everything that defines one render pipeline of a renderer: both stages from one module,
/// one colour target, and the module's override constants `O`.
#[derive(Clone, Debug)]
pub(crate) struct PipelineDesc<'a, O = ()> {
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
    pub(crate) overrides: O,
    /// The stencil test, where the pass has a stencil attachment (`gpu::culling`).
    pub(crate) stencil: Option<StencilUse>,
    /// Faces not drawn.
    pub(crate) cull: Option<wgpu::Face>,
    /// No colour target (a pass that writes only the stencil).
    pub(crate) no_target: bool,
}

impl<'a> PipelineDesc<'a> {
    /// A pipeline that draws without vertex buffers (full-screen triangles, quads generated
    /// from the vertex index) into `format`, unblended, no constants (see
    /// [`PipelineDesc::overrides`]).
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
            overrides: (),
            stencil: None,
            cull: None,
            no_target: false,
        }
    }

    /// Returns the description compiled with `overrides`.
    pub(crate) fn overrides<O: Overrides>(self, overrides: O) -> PipelineDesc<'a, O> {
        PipelineDesc {
            label: self.label,
            layout: self.layout,
            module: self.module,
            vertex: self.vertex,
            fragment: self.fragment,
            buffers: self.buffers,
            topology: self.topology,
            format: self.format,
            blend: self.blend,
            overrides,
            stencil: self.stencil,
            cull: self.cull,
            no_target: self.no_target,
        }
    }
}

impl<'a, O: Overrides> PipelineDesc<'a, O> {
    /// Returns the description with `blend`.
    pub(crate) fn blend(mut self, blend: Option<wgpu::BlendState>) -> Self {
        self.blend = blend;
        self
    }

    /// Returns the description with the stencil test `stencil`.
    pub(crate) fn stencil(mut self, stencil: Option<StencilUse>) -> Self {
        self.stencil = stencil;
        self
    }

    /// Returns the description culling `face`.
    pub(crate) fn cull(mut self, face: Option<wgpu::Face>) -> Self {
        self.cull = face;
        self
    }

    /// Returns the description without a colour target.
    pub(crate) fn no_target(mut self) -> Self {
        self.no_target = true;
        self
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
    fn key(&self) -> PipelineKey<O> {
        PipelineKey {
            vertex: self.vertex,
            fragment: self.fragment.clone(),
            topology: self.topology,
            format: self.format,
            blend: self.blend,
            overrides: self.overrides.clone(),
            stencil: self.stencil,
            cull: self.cull,
            no_target: self.no_target,
        }
    }

    /// Creates the pipeline (inside an error scope, so a bad description is an error).
    pub(crate) fn create(&self, ctx: &GpuContext) -> Result<wgpu::RenderPipeline> {
        let constants = self.overrides.constants();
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
                            constants: &constants,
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
                            constants: &constants,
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
struct PipelineKey<O> {
    vertex: &'static str,
    fragment: String,
    topology: wgpu::PrimitiveTopology,
    format: wgpu::TextureFormat,
    blend: Option<wgpu::BlendState>,
    overrides: O,
    stencil: Option<StencilUse>,
    cull: Option<wgpu::Face>,
    no_target: bool,
}

/// A renderer's pipelines, each created the first time a frame needs it.
///
/// The key is what a [`PipelineDesc`] compiles in; its layout, module and vertex layouts are
/// fixed per entry-point pair within one renderer, so one cache must not be shared between
/// renderers with different layouts.
#[derive(Debug)]
pub(crate) struct PipelineCache<O = ()> {
    pipelines: HashMap<PipelineKey<O>, wgpu::RenderPipeline>,
}

impl<O> Default for PipelineCache<O> {
    fn default() -> Self {
        PipelineCache {
            pipelines: HashMap::new(),
        }
    }
}

impl<O: Overrides> PipelineCache<O> {
    /// The pipeline `desc` describes, created now if it is new.
    pub(crate) fn get(
        &mut self,
        ctx: &GpuContext,
        desc: &PipelineDesc<'_, O>,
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

/// Checks an [`Overrides`] type against the shader it compiles: every name that `keys` set is
/// an `override` of the assembled `shader`, and every `override` of it is set by each key (no
/// WGSL default is left to apply unseen) except those in `not_read`, the prelude's constants
/// that this program's entry points never read. For the unit test beside each type.
#[cfg(test)]
pub(crate) fn check_overrides<O: Overrides>(shader: &str, not_read: &[&str], keys: &[O]) {
    let source = crate::shaders::assemble(shader).expect("a shader volslice ships");
    let declared: std::collections::BTreeSet<&str> = source
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("override "))
        .map(|rest| {
            rest.split(|c: char| c == ':' || c == '=' || c.is_whitespace())
                .next()
        })
        .map(|name| name.expect("override name"))
        .filter(|name| !not_read.contains(name))
        .collect();
    assert!(!keys.is_empty());
    for key in keys {
        let set: std::collections::BTreeSet<&str> =
            key.constants().iter().map(|&(name, _)| name).collect();
        assert_eq!(
            set, declared,
            "{key:?} should set exactly the overrides of {shader}"
        );
    }
}
