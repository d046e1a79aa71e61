//! The fragment programs of the slicers' frames, their vertex layouts and blend states, and how
//! many slices a pass composites by default.

/// Which fragment program a slicer's frame runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Program {
    /// One polygon per slice, blended by the hardware (`fs_slice`).
    Slice,
    /// Runs of slices over the box's footprint, blended by the hardware (`fs_pass`).
    Pass,
    /// Runs of slices over the footprint, composited in the shader (`fs_pass_shader`,
    /// [`PingPong`]).
    PassShader,
}

impl Program {
    /// The program for a target that composites by `path` at `slices_per_pass`.
    pub(crate) fn choose(path: crate::gpu::CompositePath, slices_per_pass: u32) -> Program {
        use crate::gpu::CompositePath;
        match (path, slices_per_pass) {
            (CompositePath::Shader, _) => Program::PassShader,
            (CompositePath::Hardware, 1) => Program::Slice,
            (CompositePath::Hardware, _) => Program::Pass,
        }
    }
}

/// Bytes per footprint vertex (NDC xy, f32).
pub(crate) const FOOTPRINT_VERTEX_BYTES: u64 = 8;

/// The vertex layout of footprint triangles (`@location(0) ndc: vec2<f32>`).
pub(crate) const FOOTPRINT_LAYOUT: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: FOOTPRINT_VERTEX_BYTES,
    step_mode: wgpu::VertexStepMode::Vertex,
    attributes: &[wgpu::VertexAttribute {
        format: wgpu::VertexFormat::Float32x2,
        offset: 0,
        shader_location: 0,
    }],
};

/// Bytes per box instance of stencil mode: two `vec4<f32>`, the box's corners (with its unit
/// in the first's `w`; `BoxIn` in `shaders/composite.wgsl`, the slicers' `BoxInstance`).
pub(crate) const BOX_INSTANCE_BYTES: u64 = 32;

/// The vertex layout of box instances in stencil mode (`BoxIn` in `shaders/composite.wgsl`):
/// two `vec4<f32>` per instance.
pub(crate) const BOX_LAYOUT: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: BOX_INSTANCE_BYTES,
    step_mode: wgpu::VertexStepMode::Instance,
    attributes: &wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4],
};

/// Vertices of one box instance: 12 triangles (`box_corner` in `shaders/composite.wgsl`).
pub(crate) const BOX_VERTICES: u32 = 36;

/// Premultiplied compositing by the blending hardware: "over" (One, OneMinusSrcAlpha) back to
/// front, "under" (OneMinusDstAlpha, One) front to back, for colour and alpha alike.
pub(crate) fn blend_state(front_to_back: bool) -> wgpu::BlendState {
    let component = if front_to_back {
        wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        }
    } else {
        wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
            operation: wgpu::BlendOperation::Add,
        }
    };
    wgpu::BlendState {
        color: component,
        alpha: component,
    }
}

/// Slices per pass when the options leave it open, for a slicing `method` whose target
/// composites by `path`, with or without empty-space `skipping`. Measured on lavapipe and
/// llvmpipe (docs/RESULTS.md, ARCHITECTURE.md):
/// - where the shader composites, 64 for both slicers: each pass reads and writes the whole
///   footprint, so fewer passes pay (view-aligned at 0.25 voxel, 512x512: 2342 ms at 1,
///   484 at 16, 416-469 at 64);
/// - where the hardware blends, 64 for view-aligned slicing, the same image 1.5-1.9x faster
///   than one polygon per plane (its per-fragment ray and box setup is then paid once per
///   run), and 1 for axis-aligned slicing, whose runs are 1.9x slower there (the layer index
///   varies inside the loop; one quad per slice keeps it constant per draw);
/// - view-aligned slicing with skipping, 256 on either path: its fragments leap over the
///   transparent bricks along their ray, so longer runs skip more (CT phantom 256^3, 512x512,
///   skipping and culling on, bone only / whole CT at 0.5 and 1 voxel: 62 / 54 / 192 / 135 ms
///   at 64, 56 / 47 / 192 / 103 at 128, 45 / 29 / 150 / 86 at 256, 50 / 29 / 158 / 89 at 512);
/// - axis-aligned slicing pre-integrated, 32 on either path: a quad's fragment samples its
///   slice and the next one and evaluates the end pieces (under a branch llvmpipe runs for
///   every lane), where a run carries them once per fragment (MRI head, 512x512, defaults:
///   286-316 ms at 1, 165-210 at 16, 168-170 at 32, 258 at 64; CT phantom 571 ms at 1, 348 at
///   32).
pub fn default_slices_per_pass(
    method: crate::render::Method,
    path: crate::gpu::CompositePath,
    skipping: bool,
    preintegrated: bool,
) -> u32 {
    use crate::gpu::CompositePath;
    use crate::render::Method;
    match (method, path, skipping, preintegrated) {
        (Method::ViewAligned, _, true, _) => 256,
        (Method::AxisAligned, _, _, true) => 32,
        (_, CompositePath::Shader, _, _) | (Method::ViewAligned, CompositePath::Hardware, _, _) => {
            64
        }
        (_, CompositePath::Hardware, _, _) => 1,
    }
}
