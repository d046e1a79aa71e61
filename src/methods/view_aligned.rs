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
use crate::gpu::volume::VolumeSlot;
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
/// `tests/shaders.rs`).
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
    pipelines: PipelineCache,
    va_buffer: wgpu::Buffer,
    /// The whole volume as the one brick (binding 4, `vbrick` in volume3d.wgsl).
    whole_volume: wgpu::Buffer,
    /// Bindings 5 and 6 where the volume is one texture.
    no_atlas: crate::gpu::bricks::NoAtlas,
    /// The volume's bricks where it is not one texture (then `volume` is `None`).
    atlas: Option<crate::gpu::bricks::GpuAtlas>,
    /// The volume drawn brick by brick, where even the atlas of the bricks a frame reads
    /// exceeds the memory budget (or the device), with the bricks a frame draws.
    frames: Option<(crate::gpu::bricks::BrickFrames, Vec<bool>)>,
    /// The prepared brick-by-brick frame's pipelines (into the ping-pong images, into the
    /// view).
    brick_prepared: Option<[wgpu::RenderPipeline; 2]>,
    scene_binding: SceneBinding,
    volume: Option<VolumeSlot>,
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
                atlas: None,
                scene_binding,
                volume: None,
                bind_group: None,
                geometry: ProxyGeometry::new(),
                vertices: Vec::new(),
                vertex_buffer: None,
                vertex_count: 0,
                passes: 0,
                geometry_cpu: Duration::ZERO,
                prepared: None,
                frames: None,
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
    fn volume_format(&self, volume: &Volume) -> VolumeFormat {
        VolumeFormat::resolve(self.options.volume_format, &self.ctx, volume)
    }

    /// The shortest and longest slab between two planes `s` apart along any ray of `cam`:
    /// `s` and `s / cos` of the ray at the image corner (per-fragment correction), or `s` for
    /// every ray (correction off).
    fn slab_lengths(&self, cam: &CameraFrame, s: f64) -> (f64, f64) {
        match self.options.opacity_correction {
            OpacityCorrection::Off | OpacityCorrection::PerSlice => (s, s),
            OpacityCorrection::Auto | OpacityCorrection::PerFragment => (s, s * cam.max_inv_cos()),
        }
    }

    /// The brick edge of the skipping's occupancy.
    fn brick(&self) -> u32 {
        self.options
            .brick_size
            .unwrap_or(skipping::DEFAULT_SLICER_BRICK)
    }

    fn build_geometry(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        cam: &CameraFrame,
    ) -> Result<f64> {
        let setup =
            SliceSetup::for_sample_distance(scene.volume(), cam, spec.sample_distance(scene)?);
        let start = Instant::now();
        self.geometry.build(&setup)?;
        let per_pass = self.slices_per_pass();
        // Lattice indices of the planes: the slices are farthest (lowest k) first.
        let slices = self.geometry.slices();
        let (k_first, k_end) = match (slices.first(), slices.last()) {
            (Some(a), Some(b)) => (a.index, b.index + 1),
            _ => (0, 0),
        };
        if self.compositor.stencil_mode() {
            self.vertices.clear();
            let lattice = PlaneLattice {
                forward: self.geometry.forward(),
                eye: cam.eye,
                anchor: self.geometry.far_depth(),
                spacing: setup.spacing,
                planes: k_first..k_end,
                per_unit: per_pass,
                front_to_back: self.options.early_termination.is_on(),
            };
            let whole = [skipping::whole_box(scene.volume())];
            let boxes: &[WorldBox] = if self.options.empty_space_skipping {
                let format = self.volume_format(scene.volume());
                let slab = self.decision.chosen.is_preintegrated().then(|| {
                    let tf = scene.transfer_function();
                    (
                        preintegration::table_size(tf, scene.volume().value_range()),
                        self.slab_lengths(cam, setup.spacing).1,
                    )
                });
                self.occupancy.boxes(scene, format, self.brick(), slab)?
            } else {
                &whole
            };
            let pairs = skipping::view_aligned_units(&lattice, boxes);
            let shader = self.compositor.path() == CompositePath::Shader;
            self.units = UnitBoxes::bucket(lattice.units(), &pairs, shader);
            self.passes = lattice.units() as u32;
        } else if self.compositor.program() == Program::Slice {
            // One pixel in world units: constant (orthographic) or proportional to depth.
            let px = 2.0 * cam.half_height / f64::from(spec.height);
            let grow = if cam.perspective {
                (0.0, POLYGON_GROW_PX * px)
            } else {
                (POLYGON_GROW_PX * px, 0.0)
            };
            self.geometry.write_triangles(grow, &mut self.vertices);
            self.passes = slices.len() as u32;
        } else {
            self.vertices.clear();
            self.passes = (k_end - k_first).div_ceil(per_pass);
        }
        self.vertex_count = u32::try_from(self.vertices.len())
            .map_err(|_| Error::param("sample-distance", "too many proxy vertices"))?;
        self.geometry_cpu = start.elapsed();
        let mut uniforms = ViewAlignedUniforms::new(
            cam,
            scene.volume(),
            setup.spacing,
            self.geometry.far_depth(),
        );
        uniforms.passes = [k_first as f32, per_pass as f32, k_end as f32, 0.0];
        if self.options.empty_space_skipping {
            uniforms.params[2] = self.brick() as f32;
        }
        self.ctx
            .queue()
            .write_buffer(&self.va_buffer, 0, bytemuck::bytes_of(&uniforms));
        Ok(setup.spacing)
    }

    fn sync_volume(&mut self, scene: &Scene, longest_slab: f64) -> Result<()> {
        let format = self.volume_format(scene.volume());
        let volume_changed = self.sync_storage(scene, format, longest_slab)?;
        let ctx = &self.ctx;
        // The skip distances of the classification build_geometry made (none without
        // skipping: one texel of distance 0, and the pipeline compiles leaps out).
        let generation = self
            .options
            .empty_space_skipping
            .then(|| self.occupancy.distances().2);
        let leaps_changed = self.leaps.as_ref().map(|l| l.1) != Some(generation.unwrap_or(0));
        if leaps_changed {
            let (distances, dims, _) = self.occupancy.distances();
            let dims = if generation.is_some() {
                dims
            } else {
                [1, 1, 1]
            };
            let texture = crate::gpu::resources::occupancy_texture(
                ctx,
                "volslice view-aligned skip distances",
                dims,
            );
            if generation.is_some() {
                crate::gpu::resources::write_3d(ctx, &texture, distances, dims);
            }
            self.leaps = Some((texture, generation.unwrap_or(0)));
        }
        if self.frames.is_some() {
            // Each brick binds its own group 1 (prepare).
            self.bind_group = None;
            return Ok(());
        }
        if !volume_changed && !leaps_changed && self.bind_group.is_some() {
            return Ok(());
        }
        let Some((leaps, _)) = &self.leaps else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let leaps_view = leaps.create_view(&Default::default());
        let (view, sampler, atlas_uniforms, page) = match (&self.volume, &self.atlas) {
            (Some(slot), _) => (
                slot.gpu().view(),
                slot.gpu().sampler(),
                &self.no_atlas.uniforms,
                &self.no_atlas.page_view,
            ),
            (None, Some(a)) => (a.view(), a.sampler(), a.uniforms(), a.page_view()),
            (None, None) => return Err(crate::gpu::not_prepared(Method::ViewAligned)),
        };
        self.bind_group = Some(crate::gpu::resources::volume3d_group(
            ctx,
            "volslice view-aligned volume",
            &self.volume_layout,
            crate::gpu::resources::Volume3dGroup {
                uniforms: &self.va_buffer,
                volume: (view, sampler),
                skip: &leaps_view,
                brick: &self.whole_volume,
                atlas: (atlas_uniforms, page),
            },
        ));
        Ok(())
    }

    /// Makes the volume one texture (`volume`), or an atlas of the bricks a frame may read
    /// (`atlas`) where it does not fit one, the budget, or `bricking` asks for bricks; true
    /// when what is bound changed.
    fn sync_storage(
        &mut self,
        scene: &Scene,
        format: VolumeFormat,
        longest_slab: f64,
    ) -> Result<bool> {
        let ctx = &self.ctx.clone();
        let volume = scene.volume();
        let layout = crate::gpu::bricks::BrickLayout::plan(
            volume.dims(),
            [1; 3],
            ctx.limits().max_texture_dimension_3d,
            format.bytes(),
            &self.options.bricking,
        )?;
        // A part (sort-last) is drawn brick by brick: only its bricks, from a clear image.
        if layout.is_single() {
            // A part needs bricks: refused here, naming why.
            crate::gpu::bricks::bricks_in_part(&layout, scene)?;
            self.frames = None;
            let was_atlas = self.atlas.take().is_some();
            self.options
                .bricking
                .check_single(volume.dims(), format.bytes())?;

            return Ok(VolumeSlot::sync(&mut self.volume, ctx, scene, format)? || was_atlas);
        }
        self.volume = None;
        // Post-classified with skipping: a brick no visible sample lies in or next to (the
        // gradient's reach) is left out. Pre-integrated slabs read both ends wherever they
        // lie, so every brick stays.
        let grid = self.occupancy.grid();
        let (distances, _, _) = self.occupancy.distances();
        let in_use = match grid {
            Some(g)
                if self.options.empty_space_skipping
                    && !self.decision.chosen.is_preintegrated() =>
            {
                crate::gpu::bricks::bricks_in_use(&layout, g, distances, 1)
            }
            _ => vec![true; layout.len()],
        };
        // Where the atlas would exceed the budget (or the device), frames are drawn brick by
        // brick, streaming through the budget.
        let budget = self.options.bricking.memory_budget;
        let atlas_fits = crate::gpu::bricks::atlas_bytes(ctx, &layout, &in_use, format)
            .is_ok_and(|bytes| budget.is_none_or(|b| bytes <= b));
        if !atlas_fits || scene.part().is_some() {
            self.atlas = None;
            // Pre-integrated slabs reach the farther plane from their front sample's brick.
            let apron = crate::gpu::occupancy::brick_apron(
                self.decision.chosen,
                longest_slab,
                volume.spacing(),
            );
            let layout = crate::gpu::bricks::BrickLayout::plan(
                volume.dims(),
                apron,
                ctx.limits().max_texture_dimension_3d,
                format.bytes(),
                &self.options.bricking,
            )?;
            let in_part = crate::gpu::bricks::bricks_in_part(&layout, scene)?;
            let in_use: Vec<bool> = match grid {
                Some(g) if self.options.empty_space_skipping => {
                    crate::gpu::bricks::bricks_in_use(&layout, g, distances, 0)
                }
                _ => vec![true; layout.len()],
            }
            .into_iter()
            .zip(in_part)
            .map(|(used, ours)| used && ours)
            .collect();
            let same = self
                .frames
                .as_ref()
                .is_some_and(|(f, _)| f.gpu.matches(scene.volume_arc(), format, &layout));
            if same {
                if let Some((_, used)) = &mut self.frames {
                    *used = in_use;
                }
                return Ok(false);
            }
            self.frames = None;
            self.frames = Some((
                crate::gpu::bricks::BrickFrames::new(crate::gpu::bricks::GpuBricks::new(
                    ctx,
                    scene.volume_arc(),
                    format,
                    layout,
                )),
                in_use,
            ));
            return Ok(true);
        }
        self.frames = None;
        if self
            .atlas
            .as_ref()
            .is_some_and(|a| a.matches(scene.volume_arc(), format, &layout, &in_use))
        {
            return Ok(false);
        }
        // A left-out brick's samples read a value of a skip-grid brick its core overlaps:
        // all of those are transparent under the transfer function.
        let fill: Vec<f32> = layout
            .bricks()
            .map(|b| match grid {
                Some(g) => {
                    let e = g.brick_size();
                    let [i, j, k] = [0, 1, 2].map(|a| (b.lo[a] / e).min(g.dims()[a] - 1));
                    g.range(i, j, k).0
                }
                None => 0.0,
            })
            .collect();
        self.atlas = None;
        self.atlas = Some(crate::gpu::bricks::GpuAtlas::new(
            ctx,
            scene.volume_arc(),
            format,
            layout,
            in_use,
            &fill,
            self.options.bricking.memory_budget,
        )?);
        Ok(true)
    }

    /// Prepares a brick-by-brick frame (`frames`): its pipelines, then the bricks drawn in
    /// visibility order, streaming through the budget. Returns the bricks drawn.
    fn prepare_bricks(
        &mut self,
        scene: &Scene,
        cam: &CameraFrame,
        view_format: wgpu::TextureFormat,
    ) -> Result<u32> {
        let footprint = [Some(composite::FOOTPRINT_LAYOUT)];
        let (shaded, perspective) = (scene.light().is_some(), cam.perspective);
        let preintegrated = self.decision.chosen.is_preintegrated();
        let correction = self.options.opacity_correction.pipeline_constant();
        let termination = self.threshold.map_or(2.0, f64::from);
        let desc = |vertex: &'static str, fragment: &str, format| {
            PipelineDesc::bufferless(
                "volslice view-aligned bricks",
                &self.shader_pipeline_layout,
                &self.shader,
                (vertex, fragment),
                format,
            )
            .flag("SHADING", shaded)
            .flag("PERSPECTIVE", perspective)
            .flag("BRICKED", true)
            .flag("PREINTEGRATED", preintegrated)
            .constant("OPACITY_CORRECTION", correction)
            .constant("TERMINATION", termination)
        };
        let between = self.pipelines.get(
            &self.ctx,
            &desc(
                "vs_footprint",
                "fs_brick_bits",
                wgpu::TextureFormat::Rgba32Uint,
            )
            .vertices(wgpu::PrimitiveTopology::TriangleList, &footprint),
        )?;
        let fragment = crate::gpu::fragment_entry("fs_brick", view_format);
        let last = self
            .pipelines
            .get(&self.ctx, &desc("vs_fullscreen", &fragment, view_format))?;
        let (Some((frames, in_use)), Some((leaps, _))) = (&mut self.frames, &self.leaps) else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let volume = scene.volume();
        let order: Vec<usize> = frames
            .gpu
            .layout()
            .visibility_order(cam, volume.box_min(), volume.spacing())
            .into_iter()
            .filter(|&i| in_use[i])
            .collect();
        let drawn = order.len() as u32;
        let leaps_view = leaps.create_view(&Default::default());
        let (ctx, layout, va) = (&self.ctx, &self.volume_layout, &self.va_buffer);
        let no_atlas = &self.no_atlas;
        frames.prepare(
            ctx,
            cam,
            volume,
            order,
            self.options.bricking.memory_budget,
            self.compositor.prev_layout(),
            &crate::gpu::bricks::BrickPipelines {
                between: &between,
                last: &last,
                scene: self.scene_binding.group(),
            },
            &mut |view, sampler, brick| {
                crate::gpu::resources::volume3d_group(
                    ctx,
                    "volslice view-aligned brick",
                    layout,
                    crate::gpu::resources::Volume3dGroup {
                        uniforms: va,
                        volume: (view, sampler),
                        skip: &leaps_view,
                        brick,
                        atlas: (&no_atlas.uniforms, &no_atlas.page_view),
                    },
                )
            },
        )?;
        self.brick_prepared = Some([between, last]);
        Ok(drawn)
    }

    /// What the last brick-by-brick frame streamed (nothing for one texture or the atlas).
    pub fn stream_stats(&self) -> crate::gpu::bricks::StreamStats {
        self.frames
            .as_ref()
            .map_or_else(Default::default, |(f, _)| f.stats())
    }

    fn pipeline(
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

impl GpuMethod for ViewAlignedSlicer {
    type Options = ViewAlignedOptions;
    fn create(ctx: &GpuContext, options: ViewAlignedOptions) -> Result<ViewAlignedSlicer> {
        ViewAlignedSlicer::new(ctx, options)
    }
}

impl GpuRenderer for ViewAlignedSlicer {
    fn method(&self) -> Method {
        Method::ViewAligned
    }

    fn context(&self) -> &GpuContext {
        &self.ctx
    }

    fn format(&self) -> TargetFormat {
        self.compositor.format()
    }

    fn composite_path(&self) -> Option<CompositePath> {
        Some(self.compositor.path())
    }

    fn set_fragment_counting(&mut self, on: bool) -> bool {
        self.compositor.set_counting(on)
    }

    fn fragment_count(&self) -> Result<Option<u64>> {
        self.compositor.fragment_count()
    }

    fn prepare(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        self.prepared = None;
        self.brick_prepared = None;
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let h = spec.sample_distance(scene)?;
        self.decision =
            self.classifier
                .resolve(self.options.classification, scene, h, StepModel::Along);
        self.threshold = self
            .options
            .early_termination
            .threshold(h / scene.volume().min_spacing());
        self.compositor
            .set_frame(self.decision.chosen.is_preintegrated(), self.threshold);
        let ctx = self.ctx.clone();
        ctx.scoped("preparing a view-aligned frame", || {
            let s = self.build_geometry(scene, spec, &cam)?;
            self.sync_volume(scene, self.slab_lengths(&cam, s).1)?;
            composite::write_vertices(
                &ctx,
                &mut self.vertex_buffer,
                "volslice view-aligned vertices",
                bytemuck::cast_slice(&self.vertices),
            );
            if self.compositor.stencil_mode() {
                composite::write_vertices(
                    &ctx,
                    &mut self.box_buffer,
                    "volslice view-aligned boxes",
                    bytemuck::cast_slice(&self.units.instances),
                );
            }
            let footprint = self
                .compositor
                .prepare(&ctx, &cam, scene.volume(), view_format)?;
            self.geometry_cpu += footprint;
            if self.compositor.program() != Program::Slice
                && !self.compositor.stencil_mode()
                && self.compositor.footprint_is_empty()
            {
                self.passes = 0;
            }
            let slabs = self
                .decision
                .chosen
                .is_preintegrated()
                .then(|| self.slab_lengths(&cam, s));
            self.scene_binding.write(
                &ctx,
                scene,
                &SceneUniforms::new(scene, &cam, s)
                    .for_format(self.volume_format(scene.volume()), scene.volume()),
                slabs,
            )?;
            if self.frames.is_some() {
                let bricks = self.prepare_bricks(scene, &cam, view_format)?;
                return Ok(EncodeStats {
                    geometry_cpu: Some(self.geometry_cpu),
                    slices: Some(self.geometry.slices().len() as u32),
                    passes: Some(bricks),
                    bricks: Some(bricks),
                    classification: Some(self.decision),
                    termination: self.threshold,
                });
            }
            self.prepared =
                Some(self.pipeline(scene.light().is_some(), cam.perspective, cam.mirrored)?);
            Ok(EncodeStats {
                geometry_cpu: Some(self.geometry_cpu),
                slices: Some(self.geometry.slices().len() as u32),
                passes: Some(self.passes),
                bricks: self.atlas.as_ref().map(|a| a.resident() as u32),
                classification: Some(self.decision),
                termination: self.threshold,
            })
        })
    }

    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()> {
        if let (Some((frames, _)), Some([between, last])) = (&self.frames, &self.brick_prepared) {
            return frames.encode(
                encoder,
                view,
                &crate::gpu::bricks::BrickPipelines {
                    between,
                    last,
                    scene: self.scene_binding.group(),
                },
            );
        }
        let (Some(pipeline), Some(group)) = (&self.prepared, &self.bind_group) else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let bind = |pass: &mut wgpu::RenderPass<'_>| {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, self.scene_binding.group(), &[]);
            pass.set_bind_group(1, group, &[]);
        };
        let label = "volslice view-aligned";
        if self.compositor.stencil_mode() {
            let Some(boxes) = &self.box_buffer else {
                return Err(crate::gpu::not_prepared(Method::ViewAligned));
            };
            let bytes = self.units.len() as u64 * skipping::BOX_INSTANCE_BYTES;
            return self.compositor.record_units(
                encoder,
                view,
                label,
                self.passes,
                |pass| {
                    bind(pass);
                    if bytes > 0 {
                        pass.set_vertex_buffer(0, boxes.slice(..bytes));
                    }
                },
                |pass, i| {
                    let first = i * composite::BOX_VERTICES;
                    for range in self.units.ranges[i as usize].clone() {
                        if !range.is_empty() {
                            pass.draw(first..first + composite::BOX_VERTICES, range);
                        }
                    }
                },
                |_, _| {},
            );
        }
        match self.compositor.program() {
            Program::PassShader => {
                self.compositor
                    .record_shader(encoder, view, label, self.passes, |pass, i| {
                        bind(pass);
                        self.compositor.draw_footprint(pass, i..i + 1);
                    })
            }
            Program::Pass => self.compositor.record_hardware(
                encoder,
                view,
                label,
                |pass| {
                    bind(pass);
                    self.compositor.draw_footprint(pass, 0..self.passes);
                },
                |_, _| {},
            ),
            Program::Slice => self.compositor.record_hardware(
                encoder,
                view,
                label,
                |pass| {
                    if let (Some(vb), true) = (&self.vertex_buffer, self.vertex_count > 0) {
                        bind(pass);
                        pass.set_vertex_buffer(
                            0,
                            vb.slice(..u64::from(self.vertex_count) * VERTEX_BYTES),
                        );
                        pass.draw(0..self.vertex_count, 0..1);
                    }
                },
                |_, _| {},
            ),
        }
    }

    /// Volume texture, transfer-function table, vertex buffers, compositing images and
    /// uniforms.
    fn gpu_memory_bytes(&self) -> u64 {
        let uniforms = std::mem::size_of::<ViewAlignedUniforms>() as u64;
        let volume = self.volume.as_ref().map_or(0, |v| v.gpu().memory_bytes())
            + self
                .atlas
                .as_ref()
                .map_or(0, crate::gpu::bricks::GpuAtlas::memory_bytes)
            + self.frames.as_ref().map_or(0, |(f, _)| f.memory_bytes());
        let vertices = self.vertex_buffer.as_ref().map_or(0, wgpu::Buffer::size)
            + self.box_buffer.as_ref().map_or(0, wgpu::Buffer::size);
        let leaps = self.leaps.as_ref().map_or(0, |(t, _)| {
            let d = t.size();
            u64::from(d.width) * u64::from(d.height) * u64::from(d.depth_or_array_layers)
        });
        self.scene_binding.memory_bytes()
            + volume
            + vertices
            + self.compositor.memory_bytes()
            + uniforms
            + leaps
    }
}
