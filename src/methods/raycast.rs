//! The GPU ray caster (image order), also the GPU reference that slicing is measured against.
//!
//! Entry and exit come from an analytic ray-box intersection in the fragment shader, not the
//! two-pass back-face method: it needs no extra float target or pass, it is exact (no rasterised
//! position interpolation), and a camera inside the volume just starts its rays on the near plane.
//!
//! One full-screen triangle; each fragment rebuilds its ray from `scene.inv_view_proj` exactly
//! as [`CameraFrame::ray`](crate::CameraFrame::ray) does (pixel centres, y down, origin on the
//! near plane), cuts `[t0, t1]` into segments of the sample distance `h` (the last one
//! shortened), samples each at its midpoint, corrects opacity for the segment's length from the
//! extinction in the LUT, and composites front to back in f32. The output is premultiplied RGBA
//! written without blending, so the sample placement is that of the f64 CPU reference.
//!
//! Optimisations, each switchable in [`RaycastOptions`]:
//! - early ray termination once the accumulated opacity reaches a threshold `T`: a pixel that
//!   stops with opacity `A >= T` misses at most `(1 - A)` times the brightest emission behind it;
//! - empty-space skipping over a grid of bricks whose value ranges (with a one-voxel apron,
//!   so trilinear reads at the brick border are covered) are classified against the transfer
//!   function; each empty brick stores its Chebyshev distance `d` (in bricks) to the nearest
//!   visible one ([`skip_distances`]), so a ray in it leaps over the whole empty cube of
//!   `2d - 1` bricks around it in one step, to the first sample of its own lattice past the
//!   cube. The skipped samples are exactly those that contribute zero, so the image does not
//!   change;
//! - a jittered ray start (off by default), which trades banding for noise.
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! use volslice::scene::phantom::Phantom;
//! use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
//! use volslice::{FrameSpec, Renderer, Scene};
//! let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
//! let scene = Scene::new(Phantom::Ct.volume(64)?, Phantom::Ct.transfer_function());
//! let mut rc = RaycastRenderer::new(&ctx, RaycastOptions::default())?;
//! let frame = rc.render(&scene, &FrameSpec::new(256, 256))?;
//! println!("{:?} GPU, {} bytes", frame.stats.timing.gpu, frame.stats.gpu_memory_bytes);
//! # Ok(()) }
//! ```

use crate::error::{Error, Result};
pub use crate::gpu::bricks::StreamStats;
use crate::gpu::bricks::{BrickLayout, BrickPipelines, Bricking, StoragePlan, VolumeStore};
pub use crate::gpu::occupancy::{
    brick_apron, skip_distances, slab_apron, BrickGrid, MAX_SKIP_DISTANCE,
};
use crate::gpu::pipeline::{flag, ModeOverrides, Overrides, PipelineCache, PipelineDesc};
use crate::gpu::{
    CompositePath, FormatChoice, GpuContext, Offscreen, SceneBinding, SceneUniforms, Target,
    TargetFormat, VolumeFormat,
};
use crate::gpu::{GpuMethod, GpuRenderer};
use crate::render::{EncodeStats, FrameSpec, Method};
use crate::scene::classification::{
    ClassificationCache, ClassificationChoice, ClassificationDecision, StepModel,
};
use crate::scene::mode::RenderMode;
use crate::scene::optics::{OpacityCorrection, Termination};
use crate::scene::preintegration::{self, Classification};
use crate::scene::transfer::TfVersion;
use crate::scene::volume::Volume;
use crate::scene::Scene;

const SHADER: &str = "raycast.wgsl";

/// How the ray caster runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RaycastOptions {
    /// Format of the target [`crate::Renderer::render`] draws into ([`FormatChoice::Auto`]:
    /// `rgba32float`, stored as f32 bits where the device cannot render it).
    pub format: FormatChoice,
    /// Stop a ray once its opacity reaches a threshold: by default (`Auto`) one that follows
    /// the square of the step ([`Termination::threshold`]), or a fixed one; `Off` marches
    /// every ray to the end.
    pub early_termination: Termination,
    /// Skip segments inside bricks the transfer function makes fully transparent. Exact: the
    /// image is the same with and without it.
    pub empty_space_skipping: bool,
    /// Shift each ray's sample lattice by a per-pixel random fraction of the step.
    pub jitter: bool,
    /// Opacity correction: each segment's own length (`Auto`, `PerSlice` and `PerFragment`
    /// alike: the segments lie along each ray), or the sample distance for every segment
    /// (`Off`).
    pub opacity_correction: OpacityCorrection,
    /// Edge of an empty-space brick in voxels.
    pub brick_size: u32,
    /// The longest leap of empty-space skipping, as a Chebyshev distance in bricks
    /// ([`skip_distances`] are capped at it), in `1..=`[`MAX_SKIP_DISTANCE`]: 1 leaves one
    /// brick at a time (what skipping did before the distance field, kept to measure it),
    /// the default [`MAX_SKIP_DISTANCE`] clears the whole empty cube around the brick. The image
    /// is the same for every value.
    pub max_skip_distance: u8,
    /// How the volume is stored; `None` is [`VolumeFormat::best`].
    pub volume_format: Option<VolumeFormat>,
    /// Post-classified segments, or pre-integrated slabs between the same samples
    /// ([`crate::scene::preintegration`]); by default (`Auto`) whichever errs less on the
    /// scene at the step ([`crate::scene::classification`]).
    pub classification: ClassificationChoice,
    /// One 3D texture, or bricks where the volume does not fit one (or a memory budget);
    /// [`crate::gpu::bricks`].
    pub bricking: Bricking,
}

/// The fixed early-termination threshold of earlier versions and of `--early-termination
/// 0.999`: what it can drop, `(1 - T)` times the brightest emission (at most 1.2 with the
/// default headlight), is 1.2e-3, under half a step of an 8-bit display. The default is
/// [`Termination::Auto`], which is this threshold at one voxel and tighter below.
pub const DEFAULT_EARLY_TERMINATION: f32 = 0.999;

impl Default for RaycastOptions {
    /// Fast and visually exact: empty-space skipping on (it changes nothing) with the longest
    /// leaps, early termination following the step ([`Termination::Auto`]), no jitter, 8^3
    /// bricks, the most precise target.
    fn default() -> Self {
        RaycastOptions {
            format: FormatChoice::Auto,
            early_termination: Termination::Auto,
            empty_space_skipping: true,
            jitter: false,
            opacity_correction: OpacityCorrection::Auto,
            brick_size: 8,
            max_skip_distance: MAX_SKIP_DISTANCE,
            volume_format: None,
            classification: ClassificationChoice::Auto,
            bricking: Bricking::default(),
        }
    }
}

impl RaycastOptions {
    /// Every optimisation off, for measurements against the CPU reference: every ray is
    /// marched to its end, in `format`, post-classified as the reference is by default (so
    /// that its samples are the reference's own).
    pub fn reference(format: impl Into<FormatChoice>) -> RaycastOptions {
        RaycastOptions {
            format: format.into(),
            early_termination: Termination::Off,
            empty_space_skipping: false,
            jitter: false,
            classification: ClassificationChoice::PostClassified,
            ..RaycastOptions::default()
        }
    }

    fn check(&self) -> Result<()> {
        self.early_termination.check()?;
        if self.max_skip_distance == 0 {
            return Err(Error::param(
                "max-skip-distance",
                "0 bricks; 1 leaves one brick at a time",
            ));
        }
        self.bricking.check()?;
        if !(1..=256).contains(&self.brick_size) {
            return Err(Error::param(
                "skip-brick-size",
                format!("{} voxels must lie in 1..=256", self.brick_size),
            ));
        }
        Ok(())
    }
}

/// Mirrors `struct Raycast` in `shaders/raycast.wgsl` (layout checked by `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RaycastUniforms {
    /// Early-termination threshold (> 1: off), unused, unused, brick edge in voxels (jitter and
    /// skipping are the pipeline's `JITTER` and `SKIPPING` overrides).
    pub opts: [f32; 4],
    /// Bricks along x, y, z; w unused.
    pub bricks: [f32; 4],
}

/// What the occupancy texture was classified for: the transfer function, the value range,
/// for pre-integration the table size (the grid's apron is the slab's reach), the mode's
/// pipeline constant followed, in isosurface mode, by the normalised values (their bits): the
/// projections and the isosurfaces fill the texture with value bounds instead; and the
/// clipping planes ([`crate::scene::clip::planes_key`]), whose cut-away bricks are empty.
type OccupancyKey = (
    TfVersion,
    (f64, f64),
    Option<usize>,
    Vec<u32>,
    Vec<u64>,
    Option<crate::scene::overlay::OverlayKey>,
);

/// What the ray caster derives from the volume's storage: the brick grid and its occupancy
/// texture (the [`skip_distances`] of the bricks) for the current transfer function, and where
/// the volume is one texture, its group 1 (streamed bricks bind one group each).
#[derive(Debug)]
struct VolumeState {
    bricks: Option<BrickGrid>,
    occupancy: wgpu::Texture,
    occupancy_view: wgpu::TextureView,
    occupancy_key: Option<OccupancyKey>,
    /// The skip distances last written (empty without skipping): which volume bricks hold a
    /// visible sample.
    distances: Vec<u8>,
    single_group: Option<wgpu::BindGroup>,
}

/// What the ray caster's pipelines compile in (raycast.wgsl's `override` constants).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct RaycastOverrides {
    /// `SHADING`: the headlight's gradient fetches.
    shading: bool,
    /// `SKIPPING`: leaps over empty bricks.
    skipping: bool,
    /// `JITTER`: each ray's first sample offset by a per-pixel fraction of the step.
    jitter: bool,
    /// `PREINTEGRATED`: slabs between samples looked up in the pre-integration table.
    preintegrated: bool,
    /// `OPACITY_CORRECTION`.
    opacity_correction: OpacityCorrection,
    /// `BRICKED`: the volume in streamed bricks, one pass per brick.
    bricked: bool,
    /// `MODE` and `ISO_REFINE`.
    mode: ModeOverrides,
}

impl Overrides for RaycastOverrides {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("SHADING", flag(self.shading)),
            ("SKIPPING", flag(self.skipping)),
            ("JITTER", flag(self.jitter)),
            ("PREINTEGRATED", flag(self.preintegrated)),
            // One slab length: the ray caster's step is the same for every sample.
            ("PREINT_LENGTHS", flag(false)),
            (
                "OPACITY_CORRECTION",
                self.opacity_correction.pipeline_constant(),
            ),
            ("BRICKED", flag(self.bricked)),
            // Streamed bricks, each in its own texture: no atlas.
            ("ATLAS", flag(false)),
        ]
        .into_iter()
        .chain(self.mode.constants())
        .collect()
    }
}

/// The pipelines and bricks of the prepared frame.
#[derive(Debug)]
enum Prepared {
    Single(wgpu::RenderPipeline),
    Bricked {
        /// Into the ping-pong images (brick footprints), and into the view (the last brick).
        between: wgpu::RenderPipeline,
        last: wgpu::RenderPipeline,
    },
}

/// The GPU ray caster as a [`GpuRenderer`]; see the [module documentation](self).
/// [`RaycastRenderer`] is the same behind an offscreen target.
#[derive(Debug)]
pub struct Raycaster {
    ctx: GpuContext,
    options: RaycastOptions,
    /// `options.format` resolved on the device.
    format: TargetFormat,
    shader: wgpu::ShaderModule,
    volume_layout: wgpu::BindGroupLayout,
    carry_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: PipelineCache<RaycastOverrides>,
    raycast_buffer: wgpu::Buffer,
    /// The whole volume as the one brick (binding 4 of group 1 for one texture).
    whole_volume: wgpu::Buffer,
    /// Group 2 without bricks: a texel nothing reads.
    no_carry: (Target, wgpu::BindGroup),
    /// Bindings 5 and 6 of group 1 (the ray caster draws bricks one by one, not through an
    /// atlas).
    no_atlas: crate::gpu::bricks::NoAtlas,
    scene_binding: SceneBinding,
    /// One texture, or bricks drawn one by one ([`crate::gpu::bricks`]; no atlas).
    store: VolumeStore,
    state: Option<VolumeState>,
    prepared: Option<Prepared>,
    /// `options.classification` resolved for the current scene and step.
    classifier: ClassificationCache,
    decision: ClassificationDecision,
    /// `options.early_termination` resolved for the step.
    threshold: Option<f32>,
}

/// The GPU ray caster drawing into its own target and reading each frame back.
pub type RaycastRenderer = Offscreen<Raycaster>;

impl Raycaster {
    /// A ray caster on `ctx`. Fails on bad options, or when the device cannot filter
    /// `options.volume_format`.
    pub fn new(ctx: &GpuContext, options: RaycastOptions) -> Result<Raycaster> {
        options.check()?;
        crate::gpu::volume_format::check_volume_format(ctx, options.volume_format)?;
        let device = ctx.device();
        ctx.scoped("creating the ray caster", || {
            let shader = crate::shaders::module(device, SHADER);
            let scene_binding = SceneBinding::new(ctx)?;
            let [v0, v1, v2, v4, v5, v6] = crate::gpu::resources::volume3d_layout_entries(
                std::mem::size_of::<RaycastUniforms>(),
            );
            let volume_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice raycast"),
                entries: &[
                    v0,
                    v1,
                    v2,
                    crate::gpu::resources::texture_entry(
                        3,
                        wgpu::ShaderStages::FRAGMENT,
                        wgpu::TextureViewDimension::D3,
                        wgpu::TextureSampleType::Uint,
                    ),
                    v4,
                    v5,
                    v6,
                ],
            });
            let carry_layout = crate::gpu::composite::prev_image_layout(device);
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice raycast"),
                bind_group_layouts: &[
                    Some(scene_binding.layout()),
                    Some(&volume_layout),
                    Some(&carry_layout),
                ],
                immediate_size: 0,
            });
            let raycast_buffer = crate::gpu::resources::uniform_buffer(
                device,
                "volslice raycast options",
                std::mem::size_of::<RaycastUniforms>(),
            );
            let texel = Target::new_bits(ctx, 1, 1)?;
            let no_carry_group =
                crate::gpu::composite::read_group(ctx, &carry_layout, texel.view());
            Ok(Raycaster {
                ctx: ctx.clone(),
                format: options.format.resolve(ctx),
                options,
                shader,
                volume_layout,
                carry_layout,
                pipeline_layout,
                pipelines: PipelineCache::default(),
                raycast_buffer,
                whole_volume: crate::gpu::bricks::identity_brick_buffer(ctx),
                no_carry: (texel, no_carry_group),
                no_atlas: crate::gpu::bricks::NoAtlas::new(ctx),
                scene_binding,
                store: VolumeStore::default(),
                state: None,
                prepared: None,
                classifier: ClassificationCache::default(),
                decision: ClassificationDecision::fixed(Classification::PostClassified),
                threshold: None,
            })
        })
    }

    /// What the last bricked frame uploaded and submitted.
    pub fn stream_stats(&self) -> StreamStats {
        self.store.stream_stats()
    }

    /// The options it was created with.
    pub fn options(&self) -> &RaycastOptions {
        &self.options
    }

    /// The brick grid of the current volume, when empty-space skipping is on and a volume has
    /// been rendered.
    pub fn brick_grid(&self) -> Option<&BrickGrid> {
        self.state.as_ref().and_then(|v| v.bricks.as_ref())
    }

    /// How the current volume is split into bricks ([`BrickLayout::is_single`] for one
    /// texture), once a volume has been rendered.
    pub fn brick_layout(&self) -> Option<BrickLayout> {
        self.store.layout()
    }

    /// The classification of the prepared frame (`options.classification` resolved).
    fn classification(&self) -> Classification {
        self.decision.chosen
    }

    /// Uploads what changed and returns the bricks to draw, front to back (`None` for one
    /// texture); [`Raycaster::stream`] uploads them.
    fn upload(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Option<Vec<usize>>> {
        let h = spec.sample_distance(scene)?;
        let mode = scene.mode();
        let o = &self.options;
        (self.decision, self.threshold) = crate::gpu::resolve_frame(
            &mut self.classifier,
            (o.classification, o.early_termination),
            scene,
            (h, StepModel::Along),
            h,
        )?;
        let iso = crate::gpu::scene_binding::iso_values_normalised(scene);
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let ctx = self.ctx.clone();
        ctx.scoped("uploading the ray caster's inputs", || {
            self.sync_volume(scene, h)?;
            let format = self.volume_format(scene.volume());
            let Some(vs) = self.state.as_mut() else {
                return Err(crate::gpu::not_prepared(Method::Raycast));
            };
            let mut bricks = [1.0; 4];
            if let Some(grid) = &vs.bricks {
                let tf = scene.transfer_function();
                let range = scene.volume().value_range();
                let preint = self
                    .decision
                    .chosen
                    .is_preintegrated()
                    .then(|| preintegration::table_size(tf, range));
                let planes = scene.clip_planes_in_box_frame();
                let mut mode_key = vec![mode.pipeline_constant()];
                mode_key.extend(iso.iter().map(|v| v.to_bits()));
                let clip = crate::scene::clip::planes_key(&planes);
                let overlay = crate::scene::overlay::occupancy_key(scene);
                let key = (tf.version(), range, preint, mode_key, clip, overlay);
                if vs.occupancy_key.as_ref() != Some(&key) {
                    let mut dist = match (mode, preint) {
                        (RenderMode::Isosurface(_), _) => {
                            skip_distances(&grid.occupancy_of_values(&iso), grid.dims())
                        }
                        // Bounds, not distances: a leap crosses one brick at a time.
                        (RenderMode::Maximum, _) => grid.value_bounds(true),
                        (RenderMode::Minimum, _) => grid.value_bounds(false),
                        (_, preint) => {
                            let mut occ = match preint {
                                None => grid.occupancy(tf, range),
                                Some(entries) => grid.occupancy_preintegrated(tf, range, entries),
                            };
                            grid.mark_overlay(&mut occ, scene);
                            // Bricks the clipping planes cut away: neither marched (the ray's
                            // interval excludes them) nor, streamed, uploaded.
                            grid.clear_cut_away(&mut occ, &planes, scene.volume());
                            skip_distances(&occ, grid.dims())
                        }
                    };
                    if !mode.is_projection() {
                        let cap = self.options.max_skip_distance;
                        dist.iter_mut().for_each(|d| *d = (*d).min(cap));
                    }
                    crate::gpu::resources::write_3d(&ctx, &vs.occupancy, &dist, grid.dims());
                    vs.distances = dist;
                    vs.occupancy_key = Some(key);
                }
                let d = grid.dims();
                bricks = [d[0] as f32, d[1] as f32, d[2] as f32, 0.0];
            }
            let o = &self.options;
            let uniforms = RaycastUniforms {
                opts: [self.threshold.unwrap_or(2.0), 0.0, 0.0, o.brick_size as f32],
                bricks,
            };
            self.scene_binding.write(
                &ctx,
                scene,
                &SceneUniforms::new(scene, &cam, h).for_format(format, scene.volume()),
                self.decision.chosen.is_preintegrated().then_some((h, h)),
            )?;
            ctx.queue()
                .write_buffer(&self.raycast_buffer, 0, bytemuck::bytes_of(&uniforms));
            let volume = scene.volume();
            // One texture (which the store refuses for a part): one pass.
            let Some(frames) = self.store.streamed() else {
                return Ok(None);
            };
            crate::gpu::composite_only(
                Method::Raycast,
                scene,
                "streamed bricks (a volume past the device's 3D texture limit or the memory \
                 budget, or a part of a distributed frame)",
            )?;
            let gpu = &frames.gpu;
            // Bricks whose core holds no sample the transfer function leaves visible are
            // neither drawn nor uploaded (with skipping on; each sample lies in one of the
            // skip grid's bricks its core overlaps, and a brick's pass reads only its own).
            let in_use = match &vs.bricks {
                Some(grid) => {
                    crate::gpu::bricks::bricks_in_use(gpu.layout(), grid, &vs.distances, 0)
                }
                None => vec![true; gpu.layout().len()],
            };
            let in_part = crate::gpu::bricks::bricks_in_part(gpu.layout(), scene)?;
            let order: Vec<usize> = gpu
                .layout()
                .visibility_order(&cam, volume.box_min(), volume.spacing())
                .into_iter()
                .filter(|&i| in_use[i] && in_part[i])
                .collect();
            Ok(Some(order))
        })
    }

    /// The volume format in use: the forced one, else [`VolumeFormat::best`].
    fn volume_format(&self, volume: &Volume) -> VolumeFormat {
        VolumeFormat::resolve(self.options.volume_format, &self.ctx, volume)
    }

    fn sync_volume(&mut self, scene: &Scene, h: f64) -> Result<()> {
        let format = self.volume_format(scene.volume());
        format.check_data(scene.volume())?;
        let ctx = &self.ctx;
        let volume: &Volume = scene.volume();
        let preintegrated = self.classification().is_preintegrated();
        // Pre-integrated slabs reach past their front sample's brick: the grid's apron follows.
        let apron = if preintegrated {
            slab_apron(h, volume.spacing())
        } else {
            [1; 3]
        };
        let plan = StoragePlan {
            format,
            bricking: &self.options.bricking,
            streamed_apron: brick_apron(self.classification(), h, volume.spacing()),
            atlas: None,
        };
        let changed = self.store.sync(ctx, scene, &plan)?;
        if !changed {
            if let Some(vs) = self.state.as_mut() {
                if let Some(grid) = vs.bricks.as_mut().filter(|g| g.apron() != apron) {
                    *grid = BrickGrid::with_apron(volume, format, self.options.brick_size, apron)?;
                    vs.occupancy_key = None;
                }
                return Ok(());
            }
        }
        // What was derived from the old storage goes first.
        self.state = None;
        let bricks = if self.options.empty_space_skipping {
            Some(BrickGrid::with_apron(
                volume,
                format,
                self.options.brick_size,
                apron,
            )?)
        } else {
            None
        };
        let occ_dims = bricks.as_ref().map_or([1, 1, 1], BrickGrid::dims);
        // Without bricks one texel of distance 0 (the pipeline compiles skipping out anyway);
        // with them, written when the transfer function is known.
        let occupancy =
            crate::gpu::resources::occupancy_texture(ctx, "volslice raycast occupancy", occ_dims);
        let occupancy_view = occupancy.create_view(&Default::default());
        let single_group = self.store.single().map(|gpu| {
            volume_group(
                ctx,
                &self.volume_layout,
                [&self.raycast_buffer, &self.whole_volume],
                gpu.view(),
                gpu.sampler(),
                &occupancy_view,
                &self.no_atlas,
            )
        });
        self.state = Some(VolumeState {
            bricks,
            occupancy,
            occupancy_view,
            occupancy_key: None,
            distances: Vec::new(),
            single_group,
        });
        Ok(())
    }
}

/// Group 1 of a pass: the ray caster's uniforms and the brick's (`buffers`), the volume's (or
/// brick's) texture and sampler, the skip distances.
fn volume_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    [options, brick]: [&wgpu::Buffer; 2],
    view: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
    occupancy: &wgpu::TextureView,
    no_atlas: &crate::gpu::bricks::NoAtlas,
) -> wgpu::BindGroup {
    crate::gpu::resources::volume3d_group(
        ctx,
        "volslice raycast volume",
        layout,
        crate::gpu::resources::Volume3dGroup {
            uniforms: options,
            volume: (view, sampler),
            skip: occupancy,
            brick,
            atlas: (&no_atlas.uniforms, &no_atlas.page_view),
        },
    )
}

impl GpuMethod for Raycaster {
    type Options = RaycastOptions;
    fn create(ctx: &GpuContext, options: RaycastOptions) -> Result<Raycaster> {
        Raycaster::new(ctx, options)
    }
}

impl GpuRenderer for Raycaster {
    fn method(&self) -> Method {
        Method::Raycast
    }

    fn context(&self) -> &GpuContext {
        &self.ctx
    }

    fn format(&self) -> TargetFormat {
        self.format
    }

    fn composite_path(&self) -> Option<CompositePath> {
        None
    }

    fn prepare(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        self.prepared = None;
        let order = self.upload(scene, spec)?;
        let o = &self.options;
        // llvmpipe runs both sides of a branch under a mask, so the shading code (6 extra
        // fetches) cost unshaded frames 2x until it was compiled out through this override;
        // skipping, jitter and bricks likewise.
        let mode = scene.mode();
        let overrides = RaycastOverrides {
            shading: scene.shading().is_some(),
            // Maximum and minimum projections leap bricks whose value bound cannot change what
            // the ray holds, isosurfaces bricks whose range holds no value; every sample counts
            // toward a mean.
            skipping: o.empty_space_skipping && *mode != RenderMode::Average,
            jitter: o.jitter,
            preintegrated: self.decision.chosen.is_preintegrated(),
            opacity_correction: o.opacity_correction,
            bricked: false,
            mode: ModeOverrides::of(scene),
        };
        let desc = |fragment: &str, format: wgpu::TextureFormat, bricked: bool| {
            PipelineDesc::bufferless(
                "volslice raycast",
                &self.pipeline_layout,
                &self.shader,
                ("vs_fullscreen", fragment),
                format,
            )
            .overrides(RaycastOverrides {
                bricked,
                ..overrides
            })
        };
        let fragment = crate::gpu::fragment_entry("fs_raycast", view_format);
        let Some(order) = order else {
            let pipeline = self
                .pipelines
                .get(&self.ctx, &desc(&fragment, view_format, false))?;
            self.prepared = Some(Prepared::Single(pipeline));
            return Ok(EncodeStats {
                classification: Some(self.decision),
                termination: self.threshold,
                ..EncodeStats::default()
            });
        };
        let footprint_layout = [Some(crate::gpu::composite::FOOTPRINT_LAYOUT)];
        let between = self.pipelines.get(
            &self.ctx,
            &PipelineDesc {
                vertex: "vs_footprint",
                ..desc("fs_raycast_bits", wgpu::TextureFormat::Rgba32Uint, true)
            }
            .vertices(wgpu::PrimitiveTopology::TriangleList, &footprint_layout),
        )?;
        let last = self
            .pipelines
            .get(&self.ctx, &desc(&fragment, view_format, true))?;
        let drawn = order.len() as u32;
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let (Some(vs), Some(frames)) = (self.state.as_ref(), self.store.streamed_mut()) else {
            return Err(crate::gpu::not_prepared(Method::Raycast));
        };
        let (ctx, layout, buffer) = (&self.ctx, &self.volume_layout, &self.raycast_buffer);
        let (occupancy, no_atlas) = (&vs.occupancy_view, &self.no_atlas);
        frames.prepare(
            ctx,
            &cam,
            scene.volume(),
            order,
            self.options.bricking.memory_budget,
            &self.carry_layout,
            &BrickPipelines {
                between: &between,
                last: &last,
                scene: self.scene_binding.group(),
            },
            &mut |view, sampler, brick| {
                volume_group(
                    ctx,
                    layout,
                    [buffer, brick],
                    view,
                    sampler,
                    occupancy,
                    no_atlas,
                )
            },
        )?;
        self.prepared = Some(Prepared::Bricked { between, last });
        Ok(EncodeStats {
            bricks: Some(drawn),
            classification: Some(self.decision),
            termination: self.threshold,
            ..EncodeStats::default()
        })
    }

    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()> {
        let (Some(prepared), Some(vs)) = (&self.prepared, &self.state) else {
            return Err(crate::gpu::not_prepared(Method::Raycast));
        };
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        match (prepared, &vs.single_group, self.store.streamed()) {
            (Prepared::Single(pipeline), Some(group), _) => {
                let mut pass =
                    crate::gpu::resources::color_pass(encoder, "volslice raycast", view, clear);
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, self.scene_binding.group(), &[]);
                pass.set_bind_group(1, group, &[]);
                pass.set_bind_group(2, &self.no_carry.1, &[]);
                pass.draw(0..3, 0..1);
            }
            (Prepared::Bricked { between, last }, _, Some(frames)) => {
                frames.encode(
                    encoder,
                    view,
                    &BrickPipelines {
                        between,
                        last,
                        scene: self.scene_binding.group(),
                    },
                )?;
            }
            _ => return Err(crate::gpu::not_prepared(Method::Raycast)),
        }
        Ok(())
    }

    /// Volume texture (or resident bricks and the images between them), transfer-function
    /// table, brick occupancy and uniforms.
    fn gpu_memory_bytes(&self) -> u64 {
        let uniforms = std::mem::size_of::<RaycastUniforms>() as u64;
        let volume = self.store.memory_bytes();
        let occupancy = self.state.as_ref().map_or(0, |v| {
            let d = v.occupancy.size();
            u64::from(d.width) * u64::from(d.height) * u64::from(d.depth_or_array_layers)
        });
        self.scene_binding.memory_bytes() + volume + occupancy + uniforms
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overrides_set_every_constant_of_the_shader() {
        let off = RaycastOverrides {
            shading: false,
            skipping: false,
            jitter: false,
            preintegrated: false,
            opacity_correction: OpacityCorrection::Off,
            bricked: false,
            mode: ModeOverrides::default(),
        };
        let on = RaycastOverrides {
            shading: true,
            skipping: true,
            jitter: true,
            preintegrated: true,
            opacity_correction: OpacityCorrection::PerFragment,
            bricked: true,
            mode: ModeOverrides {
                mode: 4,
                iso_refine: 4,
                labels: true,
                overlay: true,
            },
        };
        crate::gpu::pipeline::check_overrides("raycast.wgsl", &[], &[off, on]);
    }
}
