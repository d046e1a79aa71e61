//! View-aligned slicing (object order): one 3D texture, proxy polygons perpendicular to the
//! viewing direction rebuilt on the CPU every frame ([`crate::methods::proxy`]), drawn back to front and
//! composited by the blending hardware (premultiplied "over": source factor One, destination
//! factor OneMinusSrcAlpha, for colour and alpha alike).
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

use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use glam::{DVec3, Vec3};

use crate::error::{Error, Result};
use crate::gpu::composite::{self, PingPong, Program, Resolve};
use crate::gpu::{
    CompositePath, FormatChoice, GpuContext, GpuTimer, GpuVolume, SceneBinding, SceneUniforms,
    Target, TargetFormat, VolumeFormat,
};
use crate::methods::proxy::{ProxyGeometry, SliceSetup};
use crate::render::{Frame, FrameSpec, FrameStats, Method, Renderer};
use crate::scene::camera::CameraFrame;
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
    /// Format of the target [`Renderer::render`] draws into ([`FormatChoice::Auto`]:
    /// `rgba32float`, composited in the shader where the device cannot blend it).
    pub format: FormatChoice,
    /// Planes composited per fragment ([`crate::gpu::composite`]); `None` is
    /// [`composite::default_slices_per_pass`] (64). 1 draws one proxy polygon per plane (the
    /// textbook method); more draw the box's footprint once per run of planes, and each
    /// fragment composites its run in f32 registers: the same samples, 1.5-1.9x faster on
    /// lavapipe at 64.
    pub slices_per_pass: Option<u32>,
    /// Correct each fragment's opacity for the ray's real length through its slab,
    /// `s / cos(phi)`; `false` uses `s` for every ray (wrong away from the image centre under
    /// perspective; kept to show the error it makes).
    pub opacity_correction: bool,
    /// How the volume is stored; `None` is [`VolumeFormat::best`].
    pub volume_format: Option<VolumeFormat>,
}

impl Default for ViewAlignedOptions {
    /// Opacity correction on, the most precise target, the best volume format.
    fn default() -> Self {
        ViewAlignedOptions {
            format: FormatChoice::Auto,
            slices_per_pass: None,
            opacity_correction: true,
            volume_format: None,
        }
    }
}

/// Mirrors `struct ViewAligned` in `shaders/view_aligned.wgsl` (layout checked by
/// `tests/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ViewAlignedUniforms {
    /// Plane spacing, lattice anchor depth, opacity-correction flag, unused.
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
        correction: bool,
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
            params: [
                spacing as f32,
                anchor as f32,
                if correction { 1.0 } else { 0.0 },
                0.0,
            ],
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

struct VolumeState {
    source: Weak<Volume>,
    gpu: GpuVolume,
    bind_group: wgpu::BindGroup,
}

/// Pipelines are keyed on what selects compiled-in code: target format, shading,
/// perspective, program.
type PipelineKey = (wgpu::TextureFormat, bool, bool, Program);

/// The view-aligned slicer ([`Method::ViewAligned`]); see the [module docs](self).
pub struct ViewAlignedRenderer {
    ctx: GpuContext,
    options: ViewAlignedOptions,
    /// `options.format` resolved on the device, and how slices composite into it.
    format: TargetFormat,
    composite: CompositePath,
    shader: wgpu::ShaderModule,
    volume_layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    prev_layout: wgpu::BindGroupLayout,
    shader_pipeline_layout: wgpu::PipelineLayout,
    pipelines: Vec<(PipelineKey, wgpu::RenderPipeline)>,
    resolve: Resolve,
    /// Whether the prepared frame uses a perspective projection (set by `prepare`).
    perspective: bool,
    va_buffer: wgpu::Buffer,
    scene_binding: SceneBinding,
    volume: Option<VolumeState>,
    geometry: ProxyGeometry,
    vertices: Vec<[f32; 4]>,
    vertex_buffer: Option<wgpu::Buffer>,
    vertex_count: u32,
    footprint_buffer: Option<wgpu::Buffer>,
    footprint_count: u32,
    /// Draw passes of the prepared frame (one per plane, or one per run of planes).
    passes: u32,
    geometry_cpu: Duration,
    target: Option<Target>,
    ping_pong: Option<PingPong>,
    timer: GpuTimer,
}

impl std::fmt::Debug for ViewAlignedRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewAlignedRenderer")
            .field("options", &self.options)
            .field("format", &self.format)
            .field("composite", &self.composite)
            .field("slices", &self.geometry.slices().len())
            .field("gpu_memory_bytes", &self.gpu_memory_bytes())
            .finish()
    }
}

impl ViewAlignedRenderer {
    /// A view-aligned slicer on `ctx`. Fails when `options.slices_per_pass` is 0 or the
    /// device cannot filter `options.volume_format`.
    pub fn new(ctx: &GpuContext, options: ViewAlignedOptions) -> Result<ViewAlignedRenderer> {
        if options.slices_per_pass == Some(0) {
            return Err(Error::param(
                "slices-per-pass",
                "0: at least one slice per pass",
            ));
        }
        crate::gpu::resources::check_volume_format(ctx, options.volume_format)?;
        let format = options.format.resolve(ctx);
        let composite = format.composite_path(ctx);
        let device = ctx.device();
        ctx.scoped("creating the view-aligned slicer", || {
            let shader = crate::shaders::module(device, SHADER);
            let scene_binding = SceneBinding::new(ctx)?;
            let volume_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice view-aligned"),
                entries: &crate::gpu::resources::volume3d_layout_entries(std::mem::size_of::<
                    ViewAlignedUniforms,
                >()),
            });
            let prev_layout = composite::prev_image_layout(device);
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
                Some(&prev_layout),
            ]);
            let resolve = Resolve::new(device, &prev_layout);
            let va_buffer = crate::gpu::resources::uniform_buffer(
                device,
                "volslice view-aligned params",
                std::mem::size_of::<ViewAlignedUniforms>(),
            );
            Ok(ViewAlignedRenderer {
                ctx: ctx.clone(),
                options,
                format,
                composite,
                shader,
                volume_layout,
                pipeline_layout,
                prev_layout,
                shader_pipeline_layout,
                pipelines: Vec::new(),
                resolve,
                perspective: false,
                va_buffer,
                scene_binding,
                volume: None,
                geometry: ProxyGeometry::new(),
                vertices: Vec::new(),
                vertex_buffer: None,
                vertex_count: 0,
                footprint_buffer: None,
                footprint_count: 0,
                passes: 0,
                geometry_cpu: Duration::ZERO,
                target: None,
                ping_pong: None,
                timer: GpuTimer::new(ctx),
            })
        })
    }

    /// The options it was created with.
    pub fn options(&self) -> &ViewAlignedOptions {
        &self.options
    }

    /// The framebuffer format [`Renderer::render`] composites into (`options.format`
    /// resolved).
    pub fn format(&self) -> TargetFormat {
        self.format
    }

    /// How slices composite into [`ViewAlignedRenderer::format`] on this device.
    pub fn composite_path(&self) -> CompositePath {
        self.composite
    }

    /// Planes composited per fragment.
    pub fn slices_per_pass(&self) -> u32 {
        self.options.slices_per_pass.unwrap_or_else(|| {
            composite::default_slices_per_pass(Method::ViewAligned, self.composite)
        })
    }

    /// The proxy geometry of the last frame.
    pub fn geometry(&self) -> &ProxyGeometry {
        &self.geometry
    }

    /// CPU time the last frame spent on proxy geometry (cutting the box and writing the f32
    /// triangle list).
    pub fn geometry_cpu(&self) -> Duration {
        self.geometry_cpu
    }

    fn program(&self) -> Program {
        Program::choose(self.composite, self.slices_per_pass())
    }

    /// Records the slicing of `scene` into `view` (of `format`, `spec.width x spec.height`
    /// pixels) on `encoder`, replacing its contents with premultiplied RGBA. Rebuilds the proxy
    /// geometry and uploads whatever changed (volume, transfer function, vertices, uniforms)
    /// through the queue, so submit `encoder` before the next call. Where the renderer's
    /// format composites in the shader, the frame is composited in its own images and copied
    /// into `view` at the end.
    pub fn encode(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
    ) -> Result<()> {
        self.prepare(scene, spec)?;
        let shaded = scene.light().is_some();
        let program = self.program();
        if program == Program::PassShader {
            self.ensure_pipeline(wgpu::TextureFormat::Rgba32Uint, shaded, program)?;
            let ctx = self.ctx.clone();
            self.resolve.ensure(&ctx, &self.shader, format)?;
            let mut slot = self.ping_pong.take();
            let result = PingPong::encode_into(
                &mut slot,
                &ctx,
                &self.prev_layout,
                &self.resolve,
                (spec.width, spec.height),
                "recording the view-aligned slices",
                encoder,
                (view, format),
                |enc, pp| self.record_shader(enc, pp, shaded),
            );
            self.ping_pong = slot;
            return result;
        }
        self.ensure_pipeline(format, shaded, program)?;
        let ctx = self.ctx.clone();
        ctx.scoped("recording the view-aligned slices", || {
            self.record(encoder, view, format, shaded);
            Ok(())
        })
    }

    fn prepare(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<()> {
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let setup =
            SliceSetup::for_sample_distance(scene.volume(), &cam, spec.sample_distance(scene)?);
        let s = setup.spacing;
        self.perspective = cam.perspective;
        let program = self.program();
        let start = Instant::now();
        self.geometry.build(&setup)?;
        let mut footprint = Vec::new();
        let per_pass = self.slices_per_pass();
        // Lattice indices of the planes: the slices are farthest (lowest k) first.
        let slices = self.geometry.slices();
        let (k_first, k_end) = match (slices.first(), slices.last()) {
            (Some(a), Some(b)) => (a.index, b.index + 1),
            _ => (0, 0),
        };
        if program == Program::Slice {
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
            footprint = composite::footprint(&cam, scene.volume());
            self.passes = if footprint.is_empty() {
                0
            } else {
                (k_end - k_first).div_ceil(per_pass)
            };
        }
        self.geometry_cpu = start.elapsed();
        let count = u32::try_from(self.vertices.len())
            .map_err(|_| Error::param("sample-distance", "too many proxy vertices"))?;
        let ctx = self.ctx.clone();
        ctx.scoped("uploading the view-aligned slicer's inputs", || {
            self.ensure_volume(scene)?;
            let q = ctx.queue();
            composite::write_vertices(
                &ctx,
                &mut self.vertex_buffer,
                "volslice view-aligned vertices",
                bytemuck::cast_slice(&self.vertices),
            );
            self.vertex_count = count;
            composite::write_vertices(
                &ctx,
                &mut self.footprint_buffer,
                "volslice view-aligned footprint",
                bytemuck::cast_slice(&footprint),
            );
            self.footprint_count = footprint.len() as u32;
            let mut uniforms = ViewAlignedUniforms::new(
                &cam,
                scene.volume(),
                s,
                self.geometry.far_depth(),
                self.options.opacity_correction,
            );
            uniforms.passes = [k_first as f32, per_pass as f32, k_end as f32, 0.0];
            self.scene_binding
                .write(&ctx, scene, &SceneUniforms::new(scene, &cam, s));
            q.write_buffer(&self.va_buffer, 0, bytemuck::bytes_of(&uniforms));
            Ok(())
        })
    }

    fn ensure_volume(&mut self, scene: &Scene) -> Result<()> {
        let arc = scene.volume_arc();
        if let Some(vs) = &self.volume {
            if vs.source.ptr_eq(&Arc::downgrade(arc)) {
                return Ok(());
            }
        }
        self.volume = None;
        let ctx = &self.ctx;
        let volume: &Volume = arc;
        let format = self
            .options
            .volume_format
            .unwrap_or_else(|| VolumeFormat::best(ctx, volume));
        let gpu = GpuVolume::new(ctx, volume, format)?;
        let bind_group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("volslice view-aligned volume"),
            layout: &self.volume_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: self.va_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(gpu.view()),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(gpu.sampler()),
                },
            ],
        });
        self.volume = Some(VolumeState {
            source: Arc::downgrade(arc),
            gpu,
            bind_group,
        });
        Ok(())
    }

    fn ensure_pipeline(
        &mut self,
        format: wgpu::TextureFormat,
        shaded: bool,
        program: Program,
    ) -> Result<()> {
        let key = (format, shaded, self.perspective, program);
        if self.pipelines.iter().any(|(k, _)| *k == key) {
            return Ok(());
        }
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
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
        let (vertex, fragment, buffers, layout, blend) = match program {
            Program::Slice => (
                "vs_slice",
                "fs_slice",
                &slice_layout,
                &self.pipeline_layout,
                Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
            ),
            Program::Pass => (
                "vs_pass",
                "fs_pass",
                &pass_layout,
                &self.pipeline_layout,
                Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
            ),
            Program::PassShader => (
                "vs_pass",
                "fs_pass_shader",
                &pass_layout,
                &self.shader_pipeline_layout,
                None,
            ),
        };
        let ctx = self.ctx.clone();
        let pipeline = ctx.scoped("creating the view-aligned pipeline", || {
            Ok(ctx
                .device()
                .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some("volslice view-aligned"),
                    layout: Some(layout),
                    vertex: wgpu::VertexState {
                        module: &self.shader,
                        entry_point: Some(vertex),
                        compilation_options: Default::default(),
                        buffers,
                    },
                    primitive: wgpu::PrimitiveState {
                        topology: wgpu::PrimitiveTopology::TriangleList,
                        cull_mode: None,
                        ..Default::default()
                    },
                    depth_stencil: None,
                    multisample: wgpu::MultisampleState::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: &self.shader,
                        entry_point: Some(fragment),
                        // llvmpipe runs both sides of a branch under a mask, so the shading
                        // code (6 extra fetches) cost unshaded frames 2x until it was compiled
                        // out through this override.
                        compilation_options: wgpu::PipelineCompilationOptions {
                            constants: &[
                                ("SHADING", flag(shaded)),
                                ("PERSPECTIVE", flag(self.perspective)),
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
        self.pipelines.push((key, pipeline));
        Ok(())
    }

    fn pipeline(&self, format: wgpu::TextureFormat, shaded: bool) -> Option<&wgpu::RenderPipeline> {
        let key = (format, shaded, self.perspective, self.program());
        self.pipelines
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, p)| p)
    }

    /// Hardware-blended frame: one polygon per plane, or the footprint once per pass.
    fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        shaded: bool,
    ) {
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "volslice view-aligned",
            view,
            wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
        );
        let (Some(vs), Some(pipeline)) = (&self.volume, self.pipeline(format, shaded)) else {
            return;
        };
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, self.scene_binding.group(), &[]);
        pass.set_bind_group(1, &vs.bind_group, &[]);
        match self.program() {
            Program::Slice => {
                let Some(vb) = &self.vertex_buffer else {
                    return;
                };
                if self.vertex_count == 0 {
                    return;
                }
                pass.set_vertex_buffer(0, vb.slice(..u64::from(self.vertex_count) * VERTEX_BYTES));
                pass.draw(0..self.vertex_count, 0..1);
            }
            _ => {
                let Some(fb) = &self.footprint_buffer else {
                    return;
                };
                if self.footprint_count == 0 || self.passes == 0 {
                    return;
                }
                let bytes = u64::from(self.footprint_count) * composite::FOOTPRINT_VERTEX_BYTES;
                pass.set_vertex_buffer(0, fb.slice(..bytes));
                pass.draw(0..self.footprint_count, 0..self.passes);
            }
        }
    }

    /// Shader-composited frame into `pp`; returns the index of the image with the result.
    fn record_shader(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pp: &PingPong,
        shaded: bool,
    ) -> usize {
        let parts = (
            &self.volume,
            self.pipeline(wgpu::TextureFormat::Rgba32Uint, shaded),
            &self.footprint_buffer,
        );
        let (Some(vs), Some(pipeline), Some(fb)) = parts else {
            return pp.record(encoder, "volslice view-aligned", 0, |_, _| {});
        };
        let passes = if self.footprint_count == 0 {
            0
        } else {
            self.passes
        };
        let bytes = u64::from(self.footprint_count) * composite::FOOTPRINT_VERTEX_BYTES;
        pp.record(encoder, "volslice view-aligned", passes, |pass, i| {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, self.scene_binding.group(), &[]);
            pass.set_bind_group(1, &vs.bind_group, &[]);
            pass.set_vertex_buffer(0, fb.slice(..bytes));
            pass.draw(0..self.footprint_count, i..i + 1);
        })
    }

    fn stats(&self, timing: crate::gpu::FrameTiming) -> FrameStats {
        FrameStats {
            timing,
            geometry_cpu: Some(self.geometry_cpu),
            slices: Some(self.geometry.slices().len() as u32),
            gpu_memory_bytes: self.gpu_memory_bytes(),
            format: Some(self.format),
            composite: Some(self.composite),
            passes: Some(self.passes),
        }
    }
}

impl Renderer for ViewAlignedRenderer {
    fn method(&self) -> Method {
        Method::ViewAligned
    }

    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        self.prepare(scene, spec)?;
        let shaded = scene.light().is_some();
        let ctx = self.ctx.clone();
        if self.program() == Program::PassShader {
            self.ensure_pipeline(wgpu::TextureFormat::Rgba32Uint, shaded, Program::PassShader)?;
            let mut slot = self.ping_pong.take();
            let drawn = PingPong::render_frame(
                &mut slot,
                &ctx,
                &self.prev_layout,
                &self.timer,
                (spec.width, spec.height),
                "view-aligned slicing",
                |enc, pp| self.record_shader(enc, pp, shaded),
            );
            self.ping_pong = slot;
            let (image, timing) = drawn?;
            return Ok(Frame {
                image,
                stats: self.stats(timing),
            });
        }
        let format = self.format;
        let storage = crate::gpu::storage_format(&ctx, format);
        self.ensure_pipeline(storage, shaded, self.program())?;
        // The target leaves its slot for the frame, so that `record` can borrow `self`.
        let mut slot = self.target.take();
        let drawn = Target::render_frame(
            &mut slot,
            &ctx,
            &self.timer,
            (spec.width, spec.height),
            format,
            "view-aligned slicing",
            |enc, view, storage| self.record(enc, view, storage, shaded),
        );
        self.target = slot;
        let (image, timing) = drawn?;
        Ok(Frame {
            image,
            stats: self.stats(timing),
        })
    }

    /// Volume texture, transfer-function table, vertex buffers, render target(s) and uniforms.
    fn gpu_memory_bytes(&self) -> u64 {
        let uniforms = std::mem::size_of::<ViewAlignedUniforms>() as u64;
        let volume = self.volume.as_ref().map_or(0, |v| v.gpu.memory_bytes());
        let vertices = self.vertex_buffer.as_ref().map_or(0, wgpu::Buffer::size)
            + self.footprint_buffer.as_ref().map_or(0, wgpu::Buffer::size);
        let target = self.target.as_ref().map_or(0, Target::memory_bytes)
            + self.ping_pong.as_ref().map_or(0, PingPong::memory_bytes);
        self.scene_binding.memory_bytes() + volume + vertices + target + uniforms
    }
}
