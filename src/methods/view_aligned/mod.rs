//! View-aligned slicing (object order): one 3D texture, proxy polygons perpendicular to the
//! viewing direction rebuilt on the CPU every frame ([`crate::methods::proxy`]), composited by
//! the blending hardware: back to front with premultiplied "over" (source factor One,
//! destination factor OneMinusSrcAlpha, for colour and alpha alike), or front to back with
//! "under" (OneMinusDstAlpha, One) when early termination culls
//! ([`ViewAlignedOptions::early_termination`], the default).
//!
//! **Skipping and culling** (both on by default, [`crate::methods::skipping`],
//! `gpu::culling`): each pass draws only the boxes of the visible bricks its planes
//! cross, and its fragments leap over the planes whose samples lie in transparent bricks along
//! their ray; the image is the same bit for bit. With culling, pixels already opaque to the
//! threshold run no more fragments.
//!
//! Each plane stands for the slab of depth `s` (the sample distance) around it. A fragment
//! samples the volume where its pixel's ray meets the plane (trilinear, post-classification
//! through the transfer-function table, optional headlight shading from central differences)
//! and takes the opacity of the ray's length inside that slab:
//!
//! - **opacity correction**: under perspective a ray crosses the slab obliquely, over
//!   `s / cos(phi)` with `cos(phi) = dot(ray, forward)`; the opacity is corrected per fragment
//!   for that length. [`ViewAlignedOptions::opacity_correction`] `= false` uses `s` for every
//!   ray instead, the textbook shortcut whose error grows toward the image corners;
//! - **partial slabs**: the nearest and the farthest plane a ray meets inside the box (or
//!   behind the near plane, for a camera inside the volume) also take the partial slabs
//!   beyond them, so the lengths of one ray's fragments add up to exactly its length inside
//!   the box: a box of constant extinction comes out exact at any angle, and the silhouette
//!   matches the reference up to the rays that meet no plane at all;
//! - **slop**: polygons are rasterised slightly enlarged and the fragment shader keeps only
//!   planes its pixel's ray (built exactly like [`CameraFrame::ray`](crate::CameraFrame::ray))
//!   meets inside the box.
//!
//! **Several planes per fragment** ([`ViewAlignedOptions::slices_per_pass`] > 1, and always
//! where the device cannot blend the target format): each pass draws the box's screen
//! footprint once and each fragment composites a run of consecutive planes along its ray in
//! f32, with the same plane depths, sample points and partial slabs as one fragment per plane
//! ([`crate::gpu::composite`]).
//!
//! A sample distance beyond the box's depth along the view is clamped to that depth
//! ([`SliceSetup::for_sample_distance`]): one plane through the middle rather than none.
//!
//! Planes nearer than the camera's near plane are not drawn, so a camera inside the volume
//! sees from the near plane on, like the ray casters; nothing behind the eye is drawn.
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
//! use volslice::{FrameSpec, Renderer};
//! # let scene: volslice::Scene = unimplemented!();
//! let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
//! let mut va = ViewAlignedRenderer::new(&ctx, ViewAlignedOptions::default())?;
//! let frame = va.render(&scene, &FrameSpec::new(256, 256))?;
//! println!("{:?} slices in {:?}", frame.stats.slices, frame.stats.timing.best());
//! # Ok(()) }
//! ```

use std::time::Duration;

use web_time::Instant;

use glam::{DVec3, Vec3};

use crate::error::{Error, Result};
use crate::gpu::composite::{self, Compositor, Program};
use crate::gpu::culling::{box_back_faces, CullOptions};
use crate::gpu::pipeline::{PipelineCache, PipelineDesc};
use crate::gpu::{
    CompositePath, FormatChoice, GpuContext, Offscreen, SceneBinding, SceneUniforms, TargetFormat,
    VolumeFormat,
};
use crate::gpu::{GpuMethod, GpuRenderer};
use crate::methods::proxy::{ProxyGeometry, SliceSetup};
use crate::methods::skipping::{self, OccupancyCache, PlaneLattice, UnitBoxes, WorldBox};
use crate::render::{EncodeStats, FrameSpec, Method};
use crate::scene::camera::CameraFrame;
use crate::scene::classification::{
    ClassificationCache, ClassificationChoice, ClassificationDecision, StepModel,
};
use crate::scene::optics::{OpacityCorrection, Termination};
use crate::scene::preintegration::{self, Classification};
use crate::scene::volume::Volume;
use crate::scene::Scene;

const SHADER: &str = "view_aligned.wgsl";

/// How far every proxy polygon's edges are pushed outward before rasterisation, in pixels:
/// rasterisers snap vertices to 1/256 pixel (8 sub-pixel bits) and f32 rounding is far below
/// that, so a tenth of a pixel covers every pixel whose ray meets the exact polygon; the extra
/// fragments fail the shader's exact test and are discarded.
const POLYGON_GROW_PX: f64 = 0.1;

/// Bytes per vertex: xyz position, w the plane's lattice index.
const VERTEX_BYTES: u64 = 16;

/// How the view-aligned slicer runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewAlignedOptions {
    /// Format of the target [`crate::Renderer::render`] draws into ([`FormatChoice::Auto`]:
    /// `rgba32float`, composited in the shader where the device cannot blend it).
    pub format: FormatChoice,
    /// Planes composited per fragment ([`crate::gpu::composite`]); `None` is
    /// [`composite::default_slices_per_pass`] (256 with empty-space skipping, 64 without). 1
    /// draws one proxy polygon per plane (the textbook method); more draw the box's footprint
    /// (or the visible boxes) once per run of planes, and each fragment composites its run in
    /// f32 registers: the same samples, 1.5-1.9x faster on lavapipe at 64 without skipping.
    pub slices_per_pass: Option<u32>,
    /// Opacity correction: `Auto` (= `PerFragment`) corrects each fragment for its ray's real
    /// length through its slab, `s / cos(phi)`; `Off` (= `PerSlice`: the slab normal is the
    /// view direction) uses `s` for every ray, wrong away from the image centre under
    /// perspective (kept to show the error it makes).
    pub opacity_correction: OpacityCorrection,
    /// How the volume is stored; `None` is [`VolumeFormat::best`].
    pub volume_format: Option<VolumeFormat>,
    /// Empty-space skipping: each pass draws only the boxes of the bricks its planes cross
    /// that the transfer function does not map to zero opacity
    /// ([`crate::methods::skipping`]); the image is unchanged.
    pub empty_space_skipping: bool,
    /// Occlusion culling at this alpha, in (0, 1]: planes are composited front to back, and
    /// no fragment runs where the image so far is this opaque (`gpu::culling`; each
    /// pixel then differs from the full composite by at most `1 - alpha` per channel, as for
    /// the ray caster's early termination); by default (`Auto`) at a threshold that follows
    /// the square of the step ([`Termination::threshold`]). `Off`: back to front, every plane.
    pub early_termination: Termination,
    /// Brick edge (voxels) of the skipping's occupancy; `None` is
    /// [`crate::methods::skipping::DEFAULT_SLICER_BRICK`].
    pub brick_size: Option<u32>,
    /// Post-classified planes, or pre-integrated slabs between consecutive planes
    /// ([`crate::scene::preintegration`]); by default (`Auto`) whichever errs less on the
    /// scene at the step ([`crate::scene::classification`]).
    pub classification: ClassificationChoice,
    /// One 3D texture, or bricks packed into an atlas where the volume does not fit one (or
    /// a memory budget, or `brick_size` asks for it), or brick by brick, streamed, where the atlas
    /// would exceed the budget ([`crate::gpu::bricks`]).
    pub bricking: crate::gpu::bricks::Bricking,
}

impl Default for ViewAlignedOptions {
    /// Opacity correction on, the most precise target, the best volume format, empty-space
    /// skipping and occlusion culling following the step ([`Termination::Auto`], as the ray
    /// caster), the classification chosen per scene.
    fn default() -> Self {
        ViewAlignedOptions {
            format: FormatChoice::Auto,
            slices_per_pass: None,
            opacity_correction: OpacityCorrection::Auto,
            volume_format: None,
            empty_space_skipping: true,
            early_termination: Termination::Auto,
            brick_size: None,
            classification: ClassificationChoice::Auto,
            bricking: crate::gpu::bricks::Bricking::default(),
        }
    }
}

impl ViewAlignedOptions {
    /// Skipping and culling as the compositor takes them; fails on a threshold outside (0, 1]
    /// or a zero brick size.
    fn cull_options(&self) -> Result<CullOptions> {
        check_cull_options(self.early_termination, self.brick_size)?;
        self.bricking.check()?;
        Ok(CullOptions {
            skipping: self.empty_space_skipping,
            termination: self.early_termination,
        })
    }
}

/// Checks an early-termination threshold and a brick size of a slicer's options.
pub(crate) fn check_cull_options(termination: Termination, brick: Option<u32>) -> Result<()> {
    termination.check()?;
    if brick == Some(0) {
        return Err(Error::param("skip-brick-size", "0 voxels"));
    }
    Ok(())
}

/// Mirrors `struct ViewAligned` in `shaders/view_aligned.wgsl` (layout checked by
/// `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ViewAlignedUniforms {
    /// Plane spacing, lattice anchor depth, brick edge in voxels of the skip distances (leaps
    /// inside passes; 0: none), unused.
    pub params: [f32; 4],
    /// The pixel's ray at framebuffer position (0, 0): its origin on the near plane in
    /// texture coordinates (orthographic) or its unnormalised world direction (perspective).
    pub ray0: [f32; 4],
    /// Change of `ray0` per pixel to the right.
    pub ray_dx: [f32; 4],
    /// Change of `ray0` per pixel down.
    pub ray_dy: [f32; 4],
    /// 1 / box size, the world-to-texture scale.
    pub inv_size: [f32; 4],
    /// Orthographic: the view direction in texture coordinates.
    pub dir_tex: [f32; 4],
    /// Orthographic: its reciprocal, a zero component replaced by 1e-30 first.
    pub inv_dir: [f32; 4],
    /// Passes of several planes: first plane, planes per pass, one past the last plane, unused.
    pub passes: [f32; 4],
}

impl ViewAlignedUniforms {
    /// The uniforms for planes `spacing` apart anchored at depth `anchor`, seen through `cam`.
    ///
    /// The pixel ray's terms are those of [`CameraFrame::ray`]: with `nx = 2 px / W - 1` and
    /// `ny = 1 - 2 py / H`, `across = right * nx * half_width + up * ny * half_height` is
    /// affine in `(px, py)`, and so are the orthographic origin `eye + across + forward * near`
    /// (mapped to texture coordinates) and the perspective direction `forward + across`.
    pub fn new(
        cam: &CameraFrame,
        volume: &Volume,
        spacing: f64,
        anchor: f64,
    ) -> ViewAlignedUniforms {
        let size = volume.extent();
        let to_tex = |p: DVec3| p / size;
        let (r0, dx, dy) = cam.pixel_ray_affine();
        let (ray0, dx, dy) = if cam.perspective {
            (r0, dx, dy)
        } else {
            (to_tex(r0 - volume.box_min()), to_tex(dx), to_tex(dy))
        };
        let dir = to_tex(cam.forward).as_vec3();
        let guarded = Vec3::select(dir.abs().cmplt(Vec3::splat(1e-30)), Vec3::splat(1e-30), dir);
        let v4 = |a: DVec3| [a.x as f32, a.y as f32, a.z as f32, 0.0];
        let f4 = |a: Vec3| [a.x, a.y, a.z, 0.0];
        ViewAlignedUniforms {
            params: [spacing as f32, anchor as f32, 0.0, 0.0],
            ray0: v4(ray0),
            ray_dx: v4(dx),
            ray_dy: v4(dy),
            inv_size: v4(size.recip()),
            dir_tex: f4(dir),
            inv_dir: f4(guarded.recip()),
            passes: [0.0; 4],
        }
    }
}

/// Bind group 1: the uniforms, the volume and its sampler, and the bricks' skip distances.
fn volume_layout_entries() -> Vec<wgpu::BindGroupLayoutEntry> {
    let mut entries =
        crate::gpu::resources::volume3d_layout_entries(std::mem::size_of::<ViewAlignedUniforms>())
            .to_vec();
    entries.push(crate::gpu::resources::texture_entry(
        3,
        wgpu::ShaderStages::FRAGMENT,
        wgpu::TextureViewDimension::D3,
        wgpu::TextureSampleType::Uint,
    ));
    entries
}

/// The view-aligned slicer as a [`GpuRenderer`] ([`Method::ViewAligned`]); see the
/// [module docs](self). [`ViewAlignedRenderer`] is the same behind an offscreen target.
#[derive(Debug)]
pub struct ViewAlignedSlicer {
    ctx: GpuContext,
    options: ViewAlignedOptions,
    compositor: Compositor,
    shader: wgpu::ShaderModule,
    volume_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    shader_pipeline_layout: wgpu::PipelineLayout,
    pipelines: PipelineCache<pipelines::ViewAlignedOverrides>,
    va_buffer: wgpu::Buffer,
    /// The whole volume as the one brick (binding 4, `vbrick` in volume3d.wgsl).
    whole_volume: wgpu::Buffer,
    /// Bindings 5 and 6 where the volume is one texture.
    no_atlas: crate::gpu::bricks::NoAtlas,
    /// One texture, the atlas of the bricks a frame reads, or the bricks drawn one by one
    /// where even that atlas exceeds the memory budget (or the device).
    store: crate::gpu::bricks::VolumeStore,
    /// The streamed bricks a frame draws (skipping and the part leave some out).
    streamed_in_use: Vec<bool>,
    /// The prepared brick-by-brick frame's pipelines (into the ping-pong images, into the
    /// view).
    brick_prepared: Option<[wgpu::RenderPipeline; 2]>,
    scene_binding: SceneBinding,
    bind_group: Option<wgpu::BindGroup>,
    geometry: ProxyGeometry,
    vertices: Vec<[f32; 4]>,
    vertex_buffer: Option<wgpu::Buffer>,
    vertex_count: u32,
    /// Draw passes of the prepared frame (one per plane, or one per run of planes).
    passes: u32,
    geometry_cpu: Duration,
    /// The pipeline of the prepared frame.
    prepared: Option<wgpu::RenderPipeline>,
    /// Stencil mode: the occupied boxes, each unit's boxes and their buffer.
    occupancy: OccupancyCache,
    units: UnitBoxes,
    box_buffer: Option<wgpu::Buffer>,
    /// Skipping: the bricks' skip distances (binding 3) and the classification they are of.
    leaps: Option<(wgpu::Texture, u64)>,
    /// `options.classification` resolved for the current scene and step.
    classifier: ClassificationCache,
    decision: ClassificationDecision,
    /// `options.early_termination` resolved for the step.
    threshold: Option<f32>,
}

/// The view-aligned slicer drawing into its own target and reading each frame back.
pub type ViewAlignedRenderer = Offscreen<ViewAlignedSlicer>;

impl ViewAlignedSlicer {
    /// A view-aligned slicer on `ctx`. Fails when `options.slices_per_pass` is 0 or the
    /// device cannot filter `options.volume_format`.
    pub fn new(ctx: &GpuContext, options: ViewAlignedOptions) -> Result<ViewAlignedSlicer> {
        crate::gpu::volume_format::check_volume_format(ctx, options.volume_format)?;
        let cull = options.cull_options()?;
        let device = ctx.device();
        ctx.scoped("creating the view-aligned slicer", || {
            let compositor = Compositor::new(
                ctx,
                Method::ViewAligned,
                options.format,
                options.slices_per_pass,
                cull,
                options.classification == ClassificationChoice::PreIntegrated,
            )?;
            let shader = crate::shaders::module(device, SHADER);
            let scene_binding = SceneBinding::new(ctx)?;
            let volume_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice view-aligned"),
                entries: &volume_layout_entries(),
            });
            let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
                device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("volslice view-aligned"),
                    bind_group_layouts: groups,
                    immediate_size: 0,
                })
            };
            let pipeline_layout = layout(&[Some(scene_binding.layout()), Some(&volume_layout)]);
            let shader_pipeline_layout = layout(&[
                Some(scene_binding.layout()),
                Some(&volume_layout),
                Some(compositor.prev_layout()),
            ]);
            let va_buffer = crate::gpu::resources::uniform_buffer(
                device,
                "volslice view-aligned params",
                std::mem::size_of::<ViewAlignedUniforms>(),
            );
            Ok(ViewAlignedSlicer {
                ctx: ctx.clone(),
                options,
                compositor,
                shader,
                volume_layout,
                pipeline_layout,
                shader_pipeline_layout,
                pipelines: PipelineCache::default(),
                va_buffer,
                whole_volume: crate::gpu::bricks::identity_brick_buffer(ctx),
                no_atlas: crate::gpu::bricks::NoAtlas::new(ctx),
                store: Default::default(),
                streamed_in_use: Vec::new(),
                scene_binding,
                bind_group: None,
                geometry: ProxyGeometry::new(),
                vertices: Vec::new(),
                vertex_buffer: None,
                vertex_count: 0,
                passes: 0,
                geometry_cpu: Duration::ZERO,
                prepared: None,
                brick_prepared: None,
                occupancy: OccupancyCache::default(),
                units: UnitBoxes::default(),
                box_buffer: None,
                leaps: None,
                classifier: ClassificationCache::default(),
                decision: ClassificationDecision::fixed(Classification::PostClassified),
                threshold: None,
            })
        })
    }

    /// The options it was created with.
    pub fn options(&self) -> &ViewAlignedOptions {
        &self.options
    }

    /// Planes composited per fragment.
    pub fn slices_per_pass(&self) -> u32 {
        self.compositor.slices_per_pass()
    }

    /// Empty-space skipping: the occupied bricks and all bricks of the last classification
    /// (0 of 0 before a frame with skipping on).
    pub fn occupied_bricks(&self) -> (usize, usize) {
        self.occupancy.occupied_bricks()
    }

    /// The proxy geometry of the last frame.
    pub fn geometry(&self) -> &ProxyGeometry {
        &self.geometry
    }

    /// CPU time the last frame spent on proxy geometry (cutting the box and writing the f32
    /// triangle list, or the footprint).
    pub fn geometry_cpu(&self) -> Duration {
        self.geometry_cpu
    }

    /// How `volume` is stored: the options' format, or the best this device filters.
    pub(super) fn volume_format(&self, volume: &Volume) -> VolumeFormat {
        VolumeFormat::resolve(self.options.volume_format, &self.ctx, volume)
    }

    /// The shortest and longest slab between two planes `s` apart along any ray of `cam`:
    /// `s` and `s / cos` of the ray at the image corner (per-fragment correction), or `s` for
    /// every ray (correction off).
    pub(super) fn slab_lengths(&self, cam: &CameraFrame, s: f64) -> (f64, f64) {
        match self.options.opacity_correction {
            OpacityCorrection::Off | OpacityCorrection::PerSlice => (s, s),
            OpacityCorrection::Auto | OpacityCorrection::PerFragment => (s, s * cam.max_inv_cos()),
        }
    }

    /// The brick edge of the skipping's occupancy.
    pub(super) fn brick(&self) -> u32 {
        self.options
            .brick_size
            .unwrap_or(skipping::DEFAULT_SLICER_BRICK)
    }
}

mod geometry;
mod pipelines;
mod renderer;
mod storage;
