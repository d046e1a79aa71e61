//! Axis-aligned slicing, the lecture's first object-order method.
//!
//! The volume is held as up to three *stacks* of 2D textures (2D texture arrays), one per
//! principal axis. A frame draws the stack whose axis is most nearly parallel to the viewing
//! direction as quads spanning the box, blended in visibility order. Each slice samples the two
//! layers around it bilinearly and mixes them by its fractional position (the two-slice,
//! "multi-texture" trilinear interpolation), so slices need not sit on layers.
//!
//! # Stacks: lazy, built on the GPU, least recently used dropped
//!
//! A stack is built only when a frame needs it, on the GPU from the 3D volume texture: one
//! render pass per array layer whose fragments copy voxels with `textureLoad`
//! (`shaders/axis_stack_build.wgsl`). Rendering into the layers works for every volume format
//! on every backend (storage textures would not: `R16Float` and `R8Unorm` have no storage
//! access in core WebGPU), so there is no CPU transpose path. By default the renderer keeps at
//! most two stacks ([`AxisAlignedOptions::max_resident_stacks`]): a fixed view holds one, and
//! a view rocking across a switching angle does not rebuild on every frame. The 3D texture is
//! freed once the stack is built ([`AxisAlignedOptions::keep_volume_texture`] = false): the
//! scene only needs the stack, and a later stack re-uploads the volume from the scene for the
//! time of its build. [`Renderer::gpu_memory_bytes`] counts everything held (stacks, the 3D
//! texture if kept, the transfer-function table, buffers, the render target).
//!
//! # Which stack, in which order
//!
//! The stack is chosen by the largest absolute component of the *selection direction*
//! ([`selection_direction`]): `forward` under orthographic projection (every ray has it), and
//! the direction from the eye to the volume centre under perspective (the ray through the
//! middle of the volume, which for the orbit camera aimed at the centre is `forward` again).
//! Slices are cut from the face where that direction enters the box, in segments of the sample
//! distance along the axis (the last one shortened), each drawn at its segment's midpoint;
//! this is the reference's placement for rays parallel to the axis. They are drawn back to
//! front: under orthographic projection by the sign of the axis component, under perspective
//! by decreasing distance from the eye along the axis (which also orders slices correctly
//! when the eye is inside the volume, since a ray moves monotonically along the axis).
//! [`Stack`] can force a stack at any angle, up to a slice seen edge-on: there a quad covers
//! no pixel and a segment's length is capped at the box diagonal, so nothing is NaN.
//!
//! # Several slices per fragment
//!
//! With [`AxisAlignedOptions::slices_per_pass`] > 1, and always where the device cannot blend
//! the target format, each pass draws the box's screen footprint once and each fragment
//! composites a run of consecutive slices of the list in f32 ([`crate::gpu::composite`]): it
//! intersects its pixel's ray with each slice plane (what rasterising the slice's quad
//! interpolates) and skips the intersections outside the box or before the near plane (what
//! the quad's edges and clipping skip). Cross-fading needs a blended format.
//!
//! # Popping at the switching angle, and the cross-fade
//!
//! Where two components of the selection direction are equal (45 degrees between the x and z
//! axes at elevation 0, for instance) the renderer switches from one stack to the other in one
//! frame. Both stacks are wrong there in different ways: the slices are 45 degrees off the
//! view, rays cross them `1 / cos 45 = 1.41` times farther apart than the slice spacing, and
//! the sample positions along each ray jump from one lattice to the other, so the image
//! changes abruptly ("pops"). Opacity correction keeps the overall opacity right on both
//! sides; what remains is the resampling difference, strongest on thin, high-frequency
//! structure. Measured on a 32^3 Marschner-Lobb phantom at 48x48 between azimuth 44.9 and
//! 45.1 degrees: the image changes by 4.9e-3 on average (0.14 at worst), while the reference
//! changes by 1.4e-3 (`tests/axis_aligned.rs`, `popping_at_the_switching_angle`).
//!
//! [`AxisAlignedOptions::crossfade_deg`] draws both stacks inside a band around the switch
//! and mixes the two images, weights meeting at one half on the switch
//! ([`crossfade_weight`]): the second image goes to an offscreen texture and is blended over
//! the first with a blend constant. With a 10 degree band the change over those 0.2 degrees
//! drops to 9.8e-4 (0.032 at worst), at twice the slices inside the band and one extra
//! frame-sized texture.

use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use glam::DVec3;

use crate::error::{Error, Result};
use crate::gpu::composite::{self, PingPong, Program, Resolve};
use crate::gpu::resources::{
    linear_clamp_sampler, sampler_entry, texture_entry, uniform_buffer, uniform_entry,
};
use crate::gpu::{
    CompositePath, FormatChoice, GpuContext, GpuTimer, GpuVolume, SceneBinding, SceneUniforms,
    Target, TargetFormat, VolumeFormat,
};
use crate::render::{Frame, FrameSpec, FrameStats, Method, Renderer};
use crate::scene::camera::CameraFrame;
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// Which stack to draw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Stack {
    /// The stack most nearly facing the viewer (largest component of
    /// [`selection_direction`]).
    #[default]
    Auto,
    /// Layers perpendicular to x.
    X,
    /// Layers perpendicular to y.
    Y,
    /// Layers perpendicular to z.
    Z,
}

impl Stack {
    /// The three stacks.
    pub const AXES: [Stack; 3] = [Stack::X, Stack::Y, Stack::Z];

    /// The axis index (0 = x, 1 = y, 2 = z), `None` for [`Stack::Auto`].
    pub fn axis(self) -> Option<usize> {
        match self {
            Stack::Auto => None,
            Stack::X => Some(0),
            Stack::Y => Some(1),
            Stack::Z => Some(2),
        }
    }

    fn from_axis(a: usize) -> Stack {
        Stack::AXES[a.min(2)]
    }

    /// The stack chosen for a selection direction: its largest absolute component (ties go to
    /// the lower axis, so the choice is deterministic).
    pub fn for_direction(dir: DVec3) -> Stack {
        let d = dir.abs();
        if d.x >= d.y && d.x >= d.z {
            Stack::X
        } else if d.y >= d.z {
            Stack::Y
        } else {
            Stack::Z
        }
    }
}

/// How a slice's opacity accounts for the real distance between consecutive slices along a
/// ray (the lecture's opacity correction).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum OpacityCorrection {
    /// [`OpacityCorrection::PerSlice`] under orthographic projection (exact there: every ray
    /// has the same direction), [`OpacityCorrection::PerFragment`] under perspective.
    #[default]
    Auto,
    /// The segment length is the slice spacing itself; rays at an angle come out too
    /// transparent by the factor `|cos theta|` in the exponent.
    Off,
    /// Segment length `spacing / |cos theta|`, theta between the selection direction and the
    /// stack axis.
    PerSlice,
    /// Segment length `spacing / |dot(ray dir, axis)|` for each fragment's own ray.
    PerFragment,
}

/// The order slices are composited in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Compositing {
    /// Farthest slice first, premultiplied "over" (blend One, OneMinusSrcAlpha).
    #[default]
    BackToFront,
    /// Nearest slice first, the lecture's second recurrence (blend OneMinusDstAlpha, One).
    FrontToBack,
}

/// Where slices go along the stack axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SliceSpacing {
    /// Spaced by the frame's sample distance ([`FrameSpec::sample_distance`], by default the
    /// scene's), cut from the face where the view enters the box; what the other methods use,
    /// so frames compare at equal sample distance.
    #[default]
    SampleDistance,
    /// One slice per layer at the voxel centres, each standing for one voxel of depth (the
    /// lecture's basic method); the frame's sample distance is ignored.
    Layers,
}

/// Options of the [`AxisAlignedRenderer`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisAlignedOptions {
    /// Framebuffer format composited into by [`Renderer::render`] ([`FormatChoice::Auto`]:
    /// `rgba32float`, composited in the shader where the device cannot blend it).
    pub format: FormatChoice,
    /// Slices composited per fragment ([`crate::gpu::composite`]); `None` is
    /// [`crate::gpu::composite::default_slices_per_pass`]: 1 where the hardware blends the
    /// format, 64 where the shader composites. 1 draws one quad per slice (the textbook
    /// method); more draw the box's footprint once per run of slices, each fragment
    /// compositing its run in f32.
    pub slices_per_pass: Option<u32>,
    /// Which stack to draw.
    pub stack: Stack,
    /// Slice placement.
    pub slice_spacing: SliceSpacing,
    /// Two-slice interpolation between layers; off, each slice takes its nearest layer.
    pub interpolation: bool,
    /// Opacity correction.
    pub opacity_correction: OpacityCorrection,
    /// Compositing order.
    pub compositing: Compositing,
    /// Most stacks held at once, 1 to 3 (least recently used dropped first).
    pub max_resident_stacks: usize,
    /// Keep the 3D volume texture after building a stack: later stacks build without an
    /// upload, at the cost of holding the volume twice.
    pub keep_volume_texture: bool,
    /// Cross-fade between the two stacks over a band of this many degrees centred on the
    /// switching angle (`None`: switch in one frame). Inside the band both stacks are drawn
    /// and mixed by weights that meet at one half on the switch; see the module docs.
    /// Applies to [`Stack::Auto`] only and needs `max_resident_stacks >= 2`.
    pub crossfade_deg: Option<f64>,
}

impl Default for AxisAlignedOptions {
    fn default() -> Self {
        AxisAlignedOptions {
            format: FormatChoice::Auto,
            slices_per_pass: None,
            stack: Stack::Auto,
            slice_spacing: SliceSpacing::SampleDistance,
            interpolation: true,
            opacity_correction: OpacityCorrection::Auto,
            compositing: Compositing::BackToFront,
            max_resident_stacks: 2,
            keep_volume_texture: false,
            crossfade_deg: None,
        }
    }
}

/// The direction that decides the stack: `forward` under orthographic projection, the unit
/// vector from the eye to the volume centre (the origin) under perspective, or `forward` when
/// the eye sits at the centre.
pub fn selection_direction(cam: &CameraFrame) -> DVec3 {
    if cam.perspective {
        let d = -cam.eye;
        if d.length() > 1e-12 * (1.0 + cam.near) {
            return d.normalize();
        }
    }
    cam.view_dir()
}

/// Mirrors `struct Build` in `shaders/axis_stack_build.wgsl` (layout checked by
/// `tests/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct BuildUniforms {
    pub(crate) axes: [u32; 4],
}

/// Mirrors `struct Slicing` in `shaders/axis_aligned.wgsl` (layout checked by
/// `tests/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SlicingUniforms {
    pub(crate) axes: [u32; 4],
    pub(crate) params: [f32; 4],
    pub(crate) ray0: [f32; 4],
    pub(crate) ray_dx: [f32; 4],
    pub(crate) ray_dy: [f32; 4],
    pub(crate) passes: [f32; 4],
}

/// One slice as the vertex shader reads it: axis coordinate, layer coordinate, segment length.
type SliceInstance = [f32; 4];

/// The volume axes along a layer's width and height for stack axis `a`.
fn layer_axes(a: usize) -> (usize, usize) {
    match a {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

#[derive(Debug)]
struct StackTexture {
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    bytes: u64,
    last_used: u64,
}

/// Axis-aligned slicing on the GPU. See the [module documentation](self).
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
/// use volslice::{scene::phantom::Phantom, FrameSpec, Renderer, Scene};
/// let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
/// let p = Phantom::Sphere;
/// let scene = Scene::new(p.volume(64)?, p.transfer_function());
/// let mut r = AxisAlignedRenderer::new(&ctx, AxisAlignedOptions::default())?;
/// let frame = r.render(&scene, &FrameSpec::new(256, 256))?;
/// println!("{} slices from stack {:?}", frame.stats.slices.unwrap_or(0), r.last_stack());
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct AxisAlignedRenderer {
    ctx: GpuContext,
    options: AxisAlignedOptions,
    /// `options.format` resolved on the device, and how slices composite into it.
    format: TargetFormat,
    composite: CompositePath,
    slice_layout: wgpu::BindGroupLayout,
    slice_pipeline_layout: wgpu::PipelineLayout,
    build_layout: wgpu::BindGroupLayout,
    build_pipeline_layout: wgpu::PipelineLayout,
    slice_module: wgpu::ShaderModule,
    build_module: wgpu::ShaderModule,
    pipelines: Vec<(PipelineKey, wgpu::RenderPipeline)>,
    prev_layout: wgpu::BindGroupLayout,
    shader_pipeline_layout: wgpu::PipelineLayout,
    resolve: Resolve,
    footprint_buffer: Option<wgpu::Buffer>,
    footprint_count: u32,
    ping_pong: Option<PingPong>,
    /// Whether the frame being prepared is shaded: selects the pipeline with or without the
    /// shading code (set by `prepare`).
    shaded: bool,
    build_pipelines: Vec<(wgpu::TextureFormat, wgpu::RenderPipeline)>,
    sampler: wgpu::Sampler,
    scene_binding: SceneBinding,
    passes: [PassBuffers; 2],
    fade_layout: wgpu::BindGroupLayout,
    fade_pipeline_layout: wgpu::PipelineLayout,
    fade_pipelines: Vec<(wgpu::TextureFormat, wgpu::RenderPipeline)>,
    fade_target: Option<FadeTarget>,
    volume_key: Option<Weak<Volume>>,
    volume_format: VolumeFormat,
    source: Option<GpuVolume>,
    stacks: [Option<StackTexture>; 3],
    clock: u64,
    last_stack: Option<Stack>,
    last_build: Option<Duration>,
    target: Option<Target>,
    timer: GpuTimer,
}

/// Uniforms and slice list of one stack's pass (two passes when cross-fading).
#[derive(Debug)]
struct PassBuffers {
    slicing: wgpu::Buffer,
    instances: Option<(wgpu::Buffer, u64)>,
    /// The slice list as a texture (256 slices a row), for passes of several slices.
    list: Option<(wgpu::Texture, wgpu::TextureView)>,
    axis: usize,
    slices: u32,
    /// Draw passes: one per slice, or one per run of slices.
    draws: u32,
    variant: Variant,
}

/// Slices per row of the slice-list texture (`slice_list` in shaders/axis_aligned.wgsl).
const LIST_ROW: u32 = 256;

/// Pipelines are keyed on target format, compositing order, shading, variant and program.
type PipelineKey = (wgpu::TextureFormat, Compositing, bool, Variant, Program);

/// What a pass's fragment shader must do, compiled in per pipeline (WGSL overrides): llvmpipe
/// runs both sides of a branch under a mask, so an unused path still costs its fetches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Variant {
    /// Some slice lies between layers: the two-slice blend (two fetches) is needed.
    two_layers: bool,
    /// Opacity correction by each fragment's own ray (perspective per-fragment correction).
    per_fragment: bool,
    /// Perspective rays (passes of several slices rebuild each pixel's ray).
    perspective: bool,
}

/// The per-slice opacity correction: the segment `seg` along the axis over `c`, the |cosine|
/// between the view and the axis, capped at the box diagonal `diag` (no ray is longer inside
/// the box) so that a slice seen edge-on (c = 0) divides by nothing. In f32, as the shader's
/// per-fragment twin computes it.
fn per_slice_segment(seg: f32, c: f32, diag: f32) -> f32 {
    if c * diag > seg {
        seg / c
    } else {
        diag
    }
}

/// The offscreen image of the second stack while cross-fading.
#[derive(Debug)]
struct FadeTarget {
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    key: (wgpu::TextureFormat, u32, u32),
    bytes: u64,
}

/// What [`AxisAlignedRenderer::encode`] recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncodeStats {
    /// The stack drawn.
    pub stack: Stack,
    /// Slices drawn.
    pub slices: u32,
    /// Draw passes (one per slice, or one per run of slices; both stacks when cross-fading).
    pub passes: u32,
    /// CPU time spent computing the slice list.
    pub geometry_cpu: Duration,
    /// While cross-fading: the second stack and its weight (in `(0, 0.5]`; the first stack has
    /// `1 - weight`).
    pub crossfade: Option<(Stack, f64)>,
}

impl AxisAlignedRenderer {
    /// A renderer on `ctx`. Fails on options out of range or a target format the device cannot
    /// blend into.
    pub fn new(ctx: &GpuContext, options: AxisAlignedOptions) -> Result<AxisAlignedRenderer> {
        if !(1..=3).contains(&options.max_resident_stacks) {
            return Err(Error::param(
                "max-resident-stacks",
                format!("{} must be 1, 2 or 3", options.max_resident_stacks),
            ));
        }
        if let Some(band) = options.crossfade_deg {
            if !(band > 0.0 && band <= 90.0) {
                return Err(Error::param(
                    "crossfade",
                    format!("{band} degrees is outside (0, 90]"),
                ));
            }
            if options.max_resident_stacks < 2 {
                return Err(Error::param(
                    "crossfade",
                    "cross-fading draws two stacks; max_resident_stacks must be at least 2",
                ));
            }
        }
        if options.slices_per_pass == Some(0) {
            return Err(Error::param(
                "slices-per-pass",
                "0: at least one slice per pass",
            ));
        }
        let format = options.format.resolve(ctx);
        let composite = format.composite_path(ctx);
        if composite == CompositePath::Shader && options.crossfade_deg.is_some() {
            return Err(Error::param(
                "crossfade",
                format!(
                    "cross-fading mixes two blended images; this device cannot blend {} \
                     (composited in the shader here): use --format rgba16float with --crossfade",
                    format.name()
                ),
            ));
        }
        let ctx = ctx.clone();
        ctx.scoped("creating the axis-aligned renderer", || {
            let device = ctx.device();
            let scene_binding = SceneBinding::new(&ctx)?;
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
                        4,
                        wgpu::ShaderStages::FRAGMENT,
                        wgpu::TextureViewDimension::D2,
                        wgpu::TextureSampleType::Float { filterable: false },
                    ),
                ],
            });
            let build_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("axis-aligned stack build"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: true,
                            min_binding_size: wgpu::BufferSize::new(
                                std::mem::size_of::<BuildUniforms>() as u64,
                            ),
                        },
                        count: None,
                    },
                    texture_entry(
                        1,
                        wgpu::ShaderStages::FRAGMENT,
                        wgpu::TextureViewDimension::D3,
                        wgpu::TextureSampleType::Float { filterable: false },
                    ),
                ],
            });
            let slice_pipeline_layout =
                device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("axis-aligned slices"),
                    bind_group_layouts: &[Some(scene_binding.layout()), Some(&slice_layout)],
                    immediate_size: 0,
                });
            let prev_layout = composite::prev_image_layout(device);
            let shader_pipeline_layout =
                device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("axis-aligned slices, shader compositing"),
                    bind_group_layouts: &[
                        Some(scene_binding.layout()),
                        Some(&slice_layout),
                        Some(&prev_layout),
                    ],
                    immediate_size: 0,
                });
            let resolve = Resolve::new(device, &prev_layout);
            // Group 0 (the scene) is declared by common.wgsl but unused by the build shader.
            let build_pipeline_layout =
                device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("axis-aligned stack build"),
                    bind_group_layouts: &[None, Some(&build_layout)],
                    immediate_size: 0,
                });
            let slice_module = crate::shaders::module(device, "axis_aligned.wgsl");
            let build_module = crate::shaders::module(device, "axis_stack_build.wgsl");
            let sampler = linear_clamp_sampler(&ctx);
            let pass_buffers = || PassBuffers {
                slicing: uniform_buffer(
                    device,
                    "axis-aligned slicing uniforms",
                    std::mem::size_of::<SlicingUniforms>(),
                ),
                instances: None,
                list: None,
                axis: 2,
                slices: 0,
                draws: 0,
                variant: Variant::default(),
            };
            let passes = [pass_buffers(), pass_buffers()];
            let fade_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("axis-aligned cross-fade"),
                entries: &[texture_entry(
                    3,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                )],
            });
            let fade_pipeline_layout =
                device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("axis-aligned cross-fade"),
                    bind_group_layouts: &[None, Some(&fade_layout)],
                    immediate_size: 0,
                });
            let timer = GpuTimer::new(&ctx);
            Ok(AxisAlignedRenderer {
                ctx: ctx.clone(),
                options,
                format,
                composite,
                slice_layout,
                slice_pipeline_layout,
                build_layout,
                build_pipeline_layout,
                slice_module,
                build_module,
                pipelines: Vec::new(),
                prev_layout,
                shader_pipeline_layout,
                resolve,
                footprint_buffer: None,
                footprint_count: 0,
                ping_pong: None,
                shaded: false,
                build_pipelines: Vec::new(),
                sampler,
                scene_binding,
                passes,
                fade_layout,
                fade_pipeline_layout,
                fade_pipelines: Vec::new(),
                fade_target: None,
                volume_key: None,
                volume_format: VolumeFormat::R32Float,
                source: None,
                stacks: [None, None, None],
                clock: 0,
                last_stack: None,
                last_build: None,
                target: None,
                timer,
            })
        })
    }

    /// The options.
    pub fn options(&self) -> &AxisAlignedOptions {
        &self.options
    }

    /// The stack drawn by the last frame (`X`, `Y` or `Z`), `None` before the first.
    pub fn last_stack(&self) -> Option<Stack> {
        self.last_stack
    }

    /// The stacks held right now with the GPU bytes of each.
    pub fn resident_stacks(&self) -> Vec<(Stack, u64)> {
        self.stacks
            .iter()
            .enumerate()
            .filter_map(|(a, s)| s.as_ref().map(|s| (Stack::from_axis(a), s.bytes)))
            .collect()
    }

    /// Bytes one stack of `volume` takes on this device (every stack holds each voxel once).
    pub fn stack_bytes(&self, volume: &Volume) -> u64 {
        volume.voxel_count() as u64 * VolumeFormat::best(&self.ctx, volume).bytes()
    }

    /// Bytes of the 3D volume texture held (0 unless
    /// [`AxisAlignedOptions::keep_volume_texture`]).
    pub fn volume_texture_bytes(&self) -> u64 {
        self.source.as_ref().map_or(0, GpuVolume::memory_bytes)
    }

    /// GPU time (or wall time without timestamps) of the last stack build, upload included.
    pub fn last_build_time(&self) -> Option<Duration> {
        self.last_build
    }

    /// The stack format, as used for the current volume.
    pub fn volume_format(&self) -> VolumeFormat {
        self.volume_format
    }

    /// The framebuffer format [`Renderer::render`] composites into (`options.format`
    /// resolved).
    pub fn format(&self) -> TargetFormat {
        self.format
    }

    /// How slices composite into [`AxisAlignedRenderer::format`] on this device.
    pub fn composite_path(&self) -> CompositePath {
        self.composite
    }

    /// Slices composited per fragment.
    pub fn slices_per_pass(&self) -> u32 {
        self.options.slices_per_pass.unwrap_or_else(|| {
            composite::default_slices_per_pass(Method::AxisAligned, self.composite)
        })
    }

    fn program(&self) -> Program {
        Program::choose(self.composite, self.slices_per_pass())
    }

    /// Records one frame into `encoder`, drawing into `view` (of `format`, cleared first).
    /// Stacks the frame needs are built (and submitted) before it returns; the slice list and
    /// uniforms are written through the queue, so submit `encoder` before encoding the next
    /// frame with this renderer. Where the renderer's format composites in the shader, the
    /// frame is composited in its own images and copied into `view` at the end.
    pub fn encode(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        let ctx = self.ctx.clone();
        let stats = ctx.scoped("preparing an axis-aligned frame", || {
            self.prepare(scene, spec)
        })?;
        if self.program() == Program::PassShader {
            self.pipelines_for(wgpu::TextureFormat::Rgba32Uint, 1)?;
            self.resolve.ensure(&ctx, &self.slice_module, format)?;
            let mut slot = self.ping_pong.take();
            let result = PingPong::encode_into(
                &mut slot,
                &ctx,
                &self.prev_layout,
                &self.resolve,
                (spec.width, spec.height),
                "recording an axis-aligned frame",
                encoder,
                (view, format),
                |enc, pp| self.record_shader(enc, pp),
            );
            self.ping_pong = slot;
            return result.map(|()| stats);
        }
        self.pipelines_for(format, 1 + usize::from(stats.crossfade.is_some()))?;
        if stats.crossfade.is_some() {
            self.fade_resources(format, spec.width, spec.height)?;
        }
        ctx.scoped("recording an axis-aligned frame", || {
            self.record(encoder, view, format, &stats);
            Ok(())
        })?;
        Ok(stats)
    }

    fn prepare(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<EncodeStats> {
        self.shaded = scene.light().is_some();
        let h = spec.sample_distance(scene)?;
        let cam = scene.camera_frame(spec.width, spec.height)?;
        self.sync_volume(scene);
        let dir = selection_direction(&cam);
        let (stack, crossfade) = match (self.options.stack.axis(), self.options.crossfade_deg) {
            (Some(a), _) => (Stack::from_axis(a), None),
            (None, band) => (
                Stack::for_direction(dir),
                band.and_then(|b| crossfade_weight(dir, b)),
            ),
        };
        let a = stack.axis().unwrap_or(2);
        self.ensure_stack(scene, a)?;
        if let Some((b, _)) = crossfade {
            self.ensure_stack(scene, b.axis().unwrap_or(2))?;
        }
        self.scene_binding
            .write(&self.ctx, scene, &SceneUniforms::new(scene, &cam, h));
        let mut geometry_cpu = Duration::ZERO;
        let mut slices = 0;
        let mut draws = 0;
        let axes = std::iter::once(a).chain(crossfade.map(|(b, _)| b.axis().unwrap_or(2)));
        for (i, axis) in axes.enumerate() {
            let t0 = Instant::now();
            let list = self.slice_pass(scene, &cam, dir, axis, h);
            geometry_cpu += t0.elapsed();
            slices += list.len() as u32;
            self.write_pass(i, scene, &cam, dir, axis, list)?;
            draws += self.passes[i].draws;
        }
        if self.program() != Program::Slice {
            let t0 = Instant::now();
            let footprint = composite::footprint(&cam, scene.volume());
            geometry_cpu += t0.elapsed();
            composite::write_vertices(
                &self.ctx,
                &mut self.footprint_buffer,
                "axis-aligned footprint",
                bytemuck::cast_slice(&footprint),
            );
            self.footprint_count = footprint.len() as u32;
        }
        self.last_stack = Some(stack);
        Ok(EncodeStats {
            stack,
            slices,
            passes: draws,
            geometry_cpu,
            crossfade,
        })
    }

    /// The slices of one stack in drawing order.
    fn slice_pass(
        &self,
        scene: &Scene,
        cam: &CameraFrame,
        dir: DVec3,
        a: usize,
        h: f64,
    ) -> Vec<SliceInstance> {
        let mut slices = slice_list(scene.volume(), a, dir[a], h, self.options);
        let back_to_front = |s: &SliceInstance| -> f64 {
            let p = f64::from(s[0]);
            if cam.perspective {
                -(p - cam.eye[a]).abs()
            } else {
                -p * dir[a]
            }
        };
        slices.sort_by(|x, y| back_to_front(x).total_cmp(&back_to_front(y)));
        if self.options.compositing == Compositing::FrontToBack {
            slices.reverse();
        }
        slices
    }

    fn write_pass(
        &mut self,
        i: usize,
        scene: &Scene,
        cam: &CameraFrame,
        dir: DVec3,
        a: usize,
        mut slices: Vec<SliceInstance>,
    ) -> Result<()> {
        let volume = scene.volume();
        let (u, v) = layer_axes(a);
        // (per slice, per fragment): under orthographic projection every ray has the
        // selection direction, so the per-fragment correction is the per-slice one.
        let (per_slice, per_fragment) = match (self.options.opacity_correction, cam.perspective) {
            (OpacityCorrection::Off, _) => (false, false),
            (OpacityCorrection::PerSlice, _)
            | (OpacityCorrection::Auto | OpacityCorrection::PerFragment, false) => (true, false),
            (OpacityCorrection::PerFragment | OpacityCorrection::Auto, true) => (false, true),
        };
        let diag = volume.extent().length() as f32;
        if per_slice {
            let cos = dir[a].abs() as f32;
            for s in &mut slices {
                s[2] = per_slice_segment(s[2], cos, diag);
            }
        }
        let variant = Variant {
            two_layers: slices.iter().any(|s| s[1].fract() != 0.0),
            per_fragment,
            perspective: cam.perspective,
        };
        let per_pass = self.slices_per_pass();
        let program = self.program();
        let ctx = self.ctx.clone();
        let device = ctx.device();
        let queue = ctx.queue();
        let pass = &mut self.passes[i];
        let n = slices.len() as u32;
        let bytes = std::mem::size_of_val(slices.as_slice()) as u64;
        if pass.instances.as_ref().is_none_or(|(_, cap)| *cap < bytes) {
            let cap = bytes.next_power_of_two().max(256);
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("axis-aligned slices"),
                size: cap,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            pass.instances = Some((buffer, cap));
        }
        if let Some((buffer, _)) = &pass.instances {
            queue.write_buffer(buffer, 0, bytemuck::cast_slice(&slices));
        }
        // The same list as a texture for passes of several slices (one row of zeros when
        // unused, so that one bind group layout serves every program).
        let rows = n.div_ceil(LIST_ROW).max(1);
        let list_rows = pass.list.as_ref().map(|(t, _)| t.height());
        if list_rows.is_none_or(|r| r < rows) {
            let texture = ctx.scoped("creating the axis-aligned slice list", || {
                Ok(device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("axis-aligned slice list"),
                    size: wgpu::Extent3d {
                        width: LIST_ROW,
                        height: rows.next_power_of_two(),
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba32Float,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                }))
            })?;
            let view = texture.create_view(&Default::default());
            pass.list = Some((texture, view));
        }
        if let (Some((texture, _)), true) = (&pass.list, program != Program::Slice && n > 0) {
            let mut padded = slices.clone();
            padded.resize((rows * LIST_ROW) as usize, [0.0; 4]);
            queue.write_texture(
                texture.as_image_copy(),
                bytemuck::cast_slice(&padded),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(LIST_ROW * 16),
                    rows_per_image: Some(rows),
                },
                wgpu::Extent3d {
                    width: LIST_ROW,
                    height: rows,
                    depth_or_array_layers: 1,
                },
            );
        }
        let (r0, dx, dy) = cam.pixel_ray_affine();
        let v4 = |p: DVec3| [p.x as f32, p.y as f32, p.z as f32, 0.0];
        let slicing = SlicingUniforms {
            axes: [a as u32, u as u32, v as u32, volume.dims()[a]],
            params: [0.0, diag, 0.0, 0.0],
            ray0: v4(r0),
            ray_dx: v4(dx),
            ray_dy: v4(dy),
            passes: [0.0, per_pass as f32, n as f32, 0.0],
        };
        queue.write_buffer(&pass.slicing, 0, bytemuck::bytes_of(&slicing));
        pass.axis = a;
        pass.slices = n;
        pass.draws = if program == Program::Slice {
            n
        } else {
            n.div_ceil(per_pass)
        };
        pass.variant = variant;
        Ok(())
    }

    fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        stats: &EncodeStats,
    ) {
        self.record_pass(encoder, view, format, &self.passes[0]);
        let Some((_, weight)) = stats.crossfade else {
            return;
        };
        let fade = self.fade_target.as_ref();
        let pipeline = self.fade_pipelines.iter().find(|(f, _)| *f == format);
        let (Some(fade), Some((_, pipeline))) = (fade, pipeline) else {
            return;
        };
        self.record_pass(encoder, &fade.view, format, &self.passes[1]);
        let group = self
            .ctx
            .device()
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("axis-aligned cross-fade"),
                layout: &self.fade_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&fade.view),
                }],
            });
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "axis-aligned cross-fade",
            view,
            wgpu::LoadOp::Load,
        );
        pass.set_pipeline(pipeline);
        pass.set_bind_group(1, &group, &[]);
        pass.set_blend_constant(wgpu::Color {
            r: weight,
            g: weight,
            b: weight,
            a: weight,
        });
        pass.draw(0..3, 0..1);
    }

    /// Bind group 1 of a pass: its uniforms, stack, sampler and slice list.
    fn slice_group(&self, buffers: &PassBuffers) -> Option<wgpu::BindGroup> {
        let stack = self.stacks[buffers.axis].as_ref()?;
        let (_, list) = buffers.list.as_ref()?;
        Some(
            self.ctx
                .device()
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("axis-aligned slices"),
                    layout: &self.slice_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: buffers.slicing.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::TextureView(&stack.view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::Sampler(&self.sampler),
                        },
                        wgpu::BindGroupEntry {
                            binding: 4,
                            resource: wgpu::BindingResource::TextureView(list),
                        },
                    ],
                }),
        )
    }

    fn pipeline_for(
        &self,
        format: wgpu::TextureFormat,
        variant: Variant,
    ) -> Option<&wgpu::RenderPipeline> {
        let key = (
            format,
            self.options.compositing,
            self.shaded,
            variant,
            self.program(),
        );
        self.pipelines
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, p)| p)
    }

    /// A hardware-blended pass: one quad per slice, or the footprint once per run of slices.
    fn record_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        buffers: &PassBuffers,
    ) {
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "axis-aligned slices",
            view,
            wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
        );
        let pipeline = self.pipeline_for(format, buffers.variant);
        let (Some(pipeline), Some(group), Some((instances, _))) = (
            pipeline,
            self.slice_group(buffers),
            buffers.instances.as_ref(),
        ) else {
            return;
        };
        let n = buffers.slices;
        if n == 0 {
            return;
        }
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, self.scene_binding.group(), &[]);
        pass.set_bind_group(1, &group, &[]);
        if self.program() == Program::Slice {
            let bytes = u64::from(n) * std::mem::size_of::<SliceInstance>() as u64;
            pass.set_vertex_buffer(0, instances.slice(..bytes));
            pass.draw(0..4, 0..n);
        } else if let (Some(fb), true) = (&self.footprint_buffer, self.footprint_count > 0) {
            let bytes = u64::from(self.footprint_count) * composite::FOOTPRINT_VERTEX_BYTES;
            pass.set_vertex_buffer(0, fb.slice(..bytes));
            pass.draw(0..self.footprint_count, 0..buffers.draws);
        }
    }

    /// The first stack's passes composited in the shader into `pp`; returns the index of the
    /// image with the result.
    fn record_shader(&self, encoder: &mut wgpu::CommandEncoder, pp: &PingPong) -> usize {
        let buffers = &self.passes[0];
        let parts = (
            self.pipeline_for(wgpu::TextureFormat::Rgba32Uint, buffers.variant),
            self.slice_group(buffers),
            &self.footprint_buffer,
        );
        let (Some(pipeline), Some(group), Some(fb)) = parts else {
            return pp.record(encoder, "axis-aligned slices", 0, |_, _| {});
        };
        let draws = if self.footprint_count == 0 || buffers.slices == 0 {
            0
        } else {
            buffers.draws
        };
        let bytes = u64::from(self.footprint_count) * composite::FOOTPRINT_VERTEX_BYTES;
        pp.record(encoder, "axis-aligned slices", draws, |pass, i| {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, self.scene_binding.group(), &[]);
            pass.set_bind_group(1, &group, &[]);
            pass.set_vertex_buffer(0, fb.slice(..bytes));
            pass.draw(0..self.footprint_count, i..i + 1);
        })
    }

    /// The cross-fade pipeline for `format` and an offscreen image of the frame's size.
    fn fade_resources(
        &mut self,
        format: wgpu::TextureFormat,
        width: u32,
        height: u32,
    ) -> Result<()> {
        let ctx = self.ctx.clone();
        ctx.scoped("creating the axis-aligned cross-fade", || {
            let device = ctx.device();
            if !self.fade_pipelines.iter().any(|(f, _)| *f == format) {
                let blend = wgpu::BlendComponent {
                    src_factor: wgpu::BlendFactor::Constant,
                    dst_factor: wgpu::BlendFactor::OneMinusConstant,
                    operation: wgpu::BlendOperation::Add,
                };
                let p = crate::gpu::resources::BufferlessPipeline {
                    label: "axis-aligned cross-fade",
                    layout: &self.fade_pipeline_layout,
                    module: &self.slice_module,
                    vertex: "vs_fade",
                    fragment: "fs_fade",
                    format,
                    blend: Some(wgpu::BlendState {
                        color: blend,
                        alpha: blend,
                    }),
                    constants: &[],
                }
                .create(device);
                self.fade_pipelines.push((format, p));
            }
            let key = (format, width, height);
            if self.fade_target.as_ref().is_none_or(|t| t.key != key) {
                let texture = device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("axis-aligned cross-fade image"),
                    size: wgpu::Extent3d {
                        width,
                        height,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                });
                let view = texture.create_view(&Default::default());
                let bytes = u64::from(width)
                    * u64::from(height)
                    * u64::from(format.block_copy_size(None).unwrap_or(16));
                self.fade_target = Some(FadeTarget {
                    _texture: texture,
                    view,
                    key,
                    bytes,
                });
            }
            Ok(())
        })
    }

    /// Drops every stack and the 3D texture when the scene's volume is another one.
    fn sync_volume(&mut self, scene: &Scene) {
        let arc = scene.volume_arc();
        let same = self
            .volume_key
            .as_ref()
            .is_some_and(|w| std::ptr::eq(w.as_ptr(), Arc::as_ptr(arc)));
        if !same {
            self.stacks = [None, None, None];
            self.source = None;
            self.volume_key = Some(Arc::downgrade(arc));
            self.volume_format = VolumeFormat::best(&self.ctx, scene.volume());
        }
    }

    fn ensure_stack(&mut self, scene: &Scene, a: usize) -> Result<()> {
        self.clock += 1;
        if let Some(s) = &mut self.stacks[a] {
            s.last_used = self.clock;
            return Ok(());
        }
        let volume = scene.volume();
        let dims = volume.dims();
        let (u, v) = layer_axes(a);
        let (w, h, layers) = (dims[u], dims[v], dims[a]);
        let allocated = gl_safe_layer_count(&self.ctx, w, h, layers);
        let what = ["the x stack", "the y stack", "the z stack"][a];
        self.ctx.check_2d_array(what, w, h, allocated)?;
        // Make room first so the build's peak is one stack less.
        while self.stacks.iter().filter(|s| s.is_some()).count() >= self.options.max_resident_stacks
        {
            let oldest = (0..3)
                .filter(|&i| self.stacks[i].is_some())
                .min_by_key(|&i| self.stacks[i].as_ref().map_or(u64::MAX, |s| s.last_used));
            match oldest {
                Some(i) => self.stacks[i] = None,
                None => break,
            }
        }
        let t0 = Instant::now();
        let source = match self.source.take() {
            Some(s) => s,
            None => GpuVolume::new(&self.ctx, volume, self.volume_format)?,
        };
        let format = self.volume_format.wgpu();
        let build_pipeline = self.build_pipeline(format);
        let device = self.ctx.device();
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(what),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: allocated,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let align = u64::from(self.ctx.limits().min_uniform_buffer_offset_alignment);
        let stride = (std::mem::size_of::<BuildUniforms>() as u64).div_ceil(align) * align;
        let mut uniforms = Vec::new();
        crate::gpu::resources::try_reserve(
            &mut uniforms,
            stride * u64::from(layers),
            "the axis-aligned stack build's uniforms",
        )?;
        uniforms.resize((stride * u64::from(layers)) as usize, 0u8);
        for k in 0..layers {
            let b = BuildUniforms {
                axes: [a as u32, u as u32, v as u32, k],
            };
            let at = (stride * u64::from(k)) as usize;
            uniforms[at..at + std::mem::size_of::<BuildUniforms>()]
                .copy_from_slice(bytemuck::bytes_of(&b));
        }
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("axis-aligned build uniforms"),
            size: uniforms.len() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.ctx.queue().write_buffer(&buffer, 0, &uniforms);
        let source_view = source.texture().create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D3),
            ..Default::default()
        });
        let build_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("axis-aligned build"),
            layout: &self.build_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &buffer,
                        offset: 0,
                        size: wgpu::BufferSize::new(std::mem::size_of::<BuildUniforms>() as u64),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&source_view),
                },
            ],
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("axis-aligned stack build"),
        });
        for k in 0..layers {
            let layer_view = texture.create_view(&wgpu::TextureViewDescriptor {
                label: Some("axis-aligned stack layer"),
                dimension: Some(wgpu::TextureViewDimension::D2),
                base_array_layer: k,
                array_layer_count: Some(1),
                ..Default::default()
            });
            let mut pass = crate::gpu::resources::color_pass(
                &mut enc,
                "axis-aligned stack layer",
                &layer_view,
                wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
            );
            pass.set_pipeline(&build_pipeline);
            pass.set_bind_group(1, &build_group, &[(stride * u64::from(k)) as u32]);
            pass.draw(0..3, 0..1);
        }
        self.ctx.queue().submit([enc.finish()]);
        self.ctx.wait()?;
        self.last_build = Some(t0.elapsed());
        if self.options.keep_volume_texture {
            self.source = Some(source);
        }
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        self.stacks[a] = Some(StackTexture {
            _texture: texture,
            view,
            bytes: u64::from(w) * u64::from(h) * u64::from(allocated) * self.volume_format.bytes(),
            last_used: self.clock,
        });
        Ok(())
    }

    fn build_pipeline(&mut self, format: wgpu::TextureFormat) -> wgpu::RenderPipeline {
        if let Some((_, p)) = self.build_pipelines.iter().find(|(f, _)| *f == format) {
            return p.clone();
        }
        let p = crate::gpu::resources::BufferlessPipeline {
            label: "axis-aligned stack build",
            layout: &self.build_pipeline_layout,
            module: &self.build_module,
            vertex: "vs_build",
            fragment: "fs_build",
            format,
            blend: None,
            constants: &[],
        }
        .create(self.ctx.device());
        self.build_pipelines.push((format, p.clone()));
        p
    }

    /// The pipelines the prepared passes need (`passes` of them: 2 when cross-fading).
    fn pipelines_for(&mut self, format: wgpu::TextureFormat, passes: usize) -> Result<()> {
        for i in 0..passes.min(self.passes.len()) {
            self.pipeline(format, self.passes[i].variant)?;
        }
        Ok(())
    }

    fn pipeline(&mut self, format: wgpu::TextureFormat, variant: Variant) -> Result<()> {
        let program = self.program();
        let key = (
            format,
            self.options.compositing,
            self.shaded,
            variant,
            program,
        );
        if self.pipelines.iter().any(|(k, _)| *k == key) {
            return Ok(());
        }
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        let component = match self.options.compositing {
            Compositing::BackToFront => wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                operation: wgpu::BlendOperation::Add,
            },
            Compositing::FrontToBack => wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
        };
        let blend = Some(wgpu::BlendState {
            color: component,
            alpha: component,
        });
        let instance_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<SliceInstance>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4],
        })];
        let footprint_layout = [Some(composite::FOOTPRINT_LAYOUT)];
        let (vertex, fragment, buffers, topology, layout, blend) = match program {
            Program::Slice => (
                "vs_slice",
                "fs_slice",
                &instance_layout,
                wgpu::PrimitiveTopology::TriangleStrip,
                &self.slice_pipeline_layout,
                blend,
            ),
            Program::Pass => (
                "vs_pass",
                "fs_pass",
                &footprint_layout,
                wgpu::PrimitiveTopology::TriangleList,
                &self.slice_pipeline_layout,
                blend,
            ),
            Program::PassShader => (
                "vs_pass",
                "fs_pass_shader",
                &footprint_layout,
                wgpu::PrimitiveTopology::TriangleList,
                &self.shader_pipeline_layout,
                None,
            ),
        };
        let ctx = self.ctx.clone();
        let p = ctx.scoped("creating the axis-aligned pipeline", || {
            Ok(ctx
                .device()
                .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some("axis-aligned slices"),
                    layout: Some(layout),
                    vertex: wgpu::VertexState {
                        module: &self.slice_module,
                        entry_point: Some(vertex),
                        compilation_options: Default::default(),
                        buffers,
                    },
                    primitive: wgpu::PrimitiveState {
                        topology,
                        cull_mode: None,
                        ..Default::default()
                    },
                    depth_stencil: None,
                    multisample: wgpu::MultisampleState::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: &self.slice_module,
                        entry_point: Some(fragment),
                        // llvmpipe runs both sides of a branch under a mask: the 14 gradient
                        // fetches would cost unshaded frames too unless compiled out here, and
                        // so would the second layer and the per-fragment correction.
                        compilation_options: wgpu::PipelineCompilationOptions {
                            constants: &[
                                ("SHADING", flag(self.shaded)),
                                ("TWO_LAYERS", flag(variant.two_layers)),
                                ("PER_FRAGMENT", flag(variant.per_fragment)),
                                ("PERSPECTIVE", flag(variant.perspective)),
                                (
                                    "FRONT_TO_BACK",
                                    flag(self.options.compositing == Compositing::FrontToBack),
                                ),
                            ],
                            ..Default::default()
                        },
                        targets: &[Some(wgpu::ColorTargetState {
                            format,
                            blend,
                            write_mask: wgpu::ColorWrites::ALL,
                        })],
                    }),
                    multiview_mask: None,
                    cache: None,
                }))
        })?;
        self.pipelines.push((key, p));
        Ok(())
    }

    fn render_into(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        target: &Target,
    ) -> Result<(crate::image::Image, EncodeStats, crate::gpu::FrameTiming)> {
        let ctx = self.ctx.clone();
        let format = target.storage_format();
        let stats = ctx.scoped("preparing an axis-aligned frame", || {
            self.prepare(scene, spec)
        })?;
        self.pipelines_for(format, 1 + usize::from(stats.crossfade.is_some()))?;
        if stats.crossfade.is_some() {
            self.fade_resources(format, spec.width, spec.height)?;
        }
        let timing = ctx.scoped("drawing an axis-aligned frame", || {
            self.timer.submit(&ctx, |enc| {
                self.record(enc, target.view(), format, &stats);
                Ok(())
            })
        })?;
        let image = target.read(&ctx)?;
        Ok((image, stats, timing))
    }

    fn buffers_bytes(&self) -> u64 {
        self.passes
            .iter()
            .map(|p| {
                std::mem::size_of::<SlicingUniforms>() as u64
                    + p.instances.as_ref().map_or(0, |(_, cap)| *cap)
                    + p.list.as_ref().map_or(0, |(t, _)| {
                        u64::from(t.width()) * u64::from(t.height()) * 16
                    })
            })
            .sum::<u64>()
            + self.fade_target.as_ref().map_or(0, |t| t.bytes)
            + self.footprint_buffer.as_ref().map_or(0, wgpu::Buffer::size)
            + self.ping_pong.as_ref().map_or(0, PingPong::memory_bytes)
    }

    fn frame_stats(&self, stats: &EncodeStats, timing: crate::gpu::FrameTiming) -> FrameStats {
        FrameStats {
            timing,
            geometry_cpu: Some(stats.geometry_cpu),
            slices: Some(stats.slices),
            gpu_memory_bytes: self.gpu_memory_bytes(),
            format: Some(self.format),
            composite: Some(self.composite),
            passes: Some(stats.passes),
        }
    }
}

/// Array layers to allocate for a stack of `layers` layers of `w x h`. wgpu's GL backend picks
/// the GL texture target from the layer count alone (wgpu issues 1574, 1614): one layer makes a
/// `TEXTURE_2D`, and square layers with a count divisible by 6 a cube map, and neither can be viewed
/// as the `D2Array` the slice shader samples (measured on llvmpipe: stacks of 1 layer came out
/// up to 0.35 off the reference). One spare layer, never read, avoids both; other backends get
/// exactly `layers`.
fn gl_safe_layer_count(ctx: &GpuContext, w: u32, h: u32, layers: u32) -> u32 {
    if ctx.info().backend != wgpu::Backend::Gl {
        return layers;
    }
    if layers == 1 || (w == h && layers % 6 == 0) {
        layers + 1
    } else {
        layers
    }
}

/// The second stack and its weight when `dir` lies within `band_deg / 2` of a switching angle.
///
/// With `theta_a`, `theta_b` the angles between `dir` and the two axes closest to it, the
/// distance from the switch is `psi = (theta_b - theta_a) / 2` (for a rotation in the plane of
/// the two axes, the rotation angle past the switch); the second stack gets weight
/// `1/2 - psi / band`, which is 1/2 on the switch and 0 at the band's edge, so the image is
/// continuous across both.
pub fn crossfade_weight(dir: DVec3, band_deg: f64) -> Option<(Stack, f64)> {
    let d = dir.abs();
    let a = Stack::for_direction(dir).axis().unwrap_or(2);
    let b = (0..3)
        .filter(|&i| i != a)
        .max_by(|&i, &j| d[i].total_cmp(&d[j]).then(j.cmp(&i)))?;
    let len = d.length();
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let angle = |c: f64| (c / len).clamp(0.0, 1.0).acos().to_degrees();
    let psi = 0.5 * (angle(d[b]) - angle(d[a]));
    (psi < 0.5 * band_deg).then(|| (Stack::from_axis(b), 0.5 - psi / band_deg))
}

/// The slices along axis `a`, from the face where the selection direction (axis component
/// `dir_a`) enters the box, as `[axis coordinate, layer coordinate, segment length, 0]`.
fn slice_list(
    volume: &Volume,
    a: usize,
    dir_a: f64,
    h: f64,
    options: AxisAlignedOptions,
) -> Vec<SliceInstance> {
    let n_layers = volume.dims()[a];
    let s = volume.spacing()[a];
    let lo = volume.box_min()[a];
    let hi = volume.box_max()[a];
    let last = f64::from(n_layers - 1);
    let layer = |p: f64| {
        let g = (p - lo) / s - 0.5;
        if options.interpolation {
            g
        } else {
            g.round().clamp(0.0, last)
        }
    };
    match options.slice_spacing {
        SliceSpacing::Layers => (0..n_layers)
            .map(|k| {
                let p = lo + (f64::from(k) + 0.5) * s;
                [p as f32, k as f32, s as f32, 0.0]
            })
            .collect(),
        SliceSpacing::SampleDistance => {
            let len = hi - lo;
            // A length within rounding of a whole number of steps is that many steps.
            let n = ((len / h) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
            let (start, step) = if dir_a < 0.0 { (hi, -1.0) } else { (lo, 1.0) };
            (0..n)
                .map(|j| {
                    let t0 = j as f64 * h;
                    let t1 = ((j + 1) as f64 * h).min(len);
                    let p = start + step * 0.5 * (t0 + t1);
                    [p as f32, layer(p) as f32, (t1 - t0) as f32, 0.0]
                })
                .collect()
        }
    }
}

impl Renderer for AxisAlignedRenderer {
    fn method(&self) -> Method {
        Method::AxisAligned
    }

    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        let ctx = self.ctx.clone();
        if self.program() == Program::PassShader {
            let stats = ctx.scoped("preparing an axis-aligned frame", || {
                self.prepare(scene, spec)
            })?;
            self.pipelines_for(wgpu::TextureFormat::Rgba32Uint, 1)?;
            let mut slot = self.ping_pong.take();
            let drawn = PingPong::render_frame(
                &mut slot,
                &ctx,
                &self.prev_layout,
                &self.timer,
                (spec.width, spec.height),
                "axis-aligned slicing",
                |enc, pp| self.record_shader(enc, pp),
            );
            self.ping_pong = slot;
            let (image, timing) = drawn?;
            return Ok(Frame {
                image,
                stats: self.frame_stats(&stats, timing),
            });
        }
        // The target leaves its slot for the frame, so that `render_into` can borrow `self`.
        let mut slot = self.target.take();
        let result = Target::ensure(&mut slot, &ctx, spec.width, spec.height, self.format)
            .and_then(|target| self.render_into(scene, spec, target));
        self.target = slot;
        let (image, stats, timing) = result?;
        Ok(Frame {
            image,
            stats: self.frame_stats(&stats, timing),
        })
    }

    fn gpu_memory_bytes(&self) -> u64 {
        self.stacks.iter().flatten().map(|s| s.bytes).sum::<u64>()
            + self.volume_texture_bytes()
            + self.scene_binding.memory_bytes()
            + self.buffers_bytes()
            + self.target.as_ref().map_or(0, Target::memory_bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stack_choice_follows_the_largest_component() {
        assert_eq!(Stack::for_direction(DVec3::new(0.0, 0.0, -1.0)), Stack::Z);
        assert_eq!(Stack::for_direction(DVec3::new(-0.8, 0.1, 0.5)), Stack::X);
        assert_eq!(Stack::for_direction(DVec3::new(0.1, -0.9, 0.3)), Stack::Y);
    }
}
