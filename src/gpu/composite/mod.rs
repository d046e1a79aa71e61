//! Several slices per fragment, and compositing where the device cannot blend.
//!
//! A *slice pass* draws the box's screen footprint ([`footprint`]) once, and each fragment
//! composites a run of consecutive slices along its pixel's ray in f32 registers (the
//! `vs_pass`/`fs_pass` entry points of the slicers, `shaders/composite.wgsl`). Its sample
//! points, slab lengths and compositing order are those of one fragment per slice; what
//! changes is where the running image is rounded: once per pass instead of once per slice.
//!
//! The pass result reaches the image through one of two [`CompositePath`]s:
//!
//! - [`CompositePath::Hardware`]: blended "over" into the target like a single slice;
//! - [`CompositePath::Shader`]: for a format the device cannot blend (`rgba32float` without
//!   `FLOAT32_BLENDABLE`, e.g. wgpu's GL backend), two `rgba32uint`
//!   images of f32 bit patterns; pass `i` reads one and writes the composite into the other
//!   (the crate-internal `Compositor` records both paths).
//!   Every pass covers the same footprint, so pixels outside it stay cleared in both.
//!
//! [`CompositePath`]: crate::gpu::CompositePath
//! [`CompositePath::Hardware`]: crate::gpu::CompositePath::Hardware
//! [`CompositePath::Shader`]: crate::gpu::CompositePath::Shader

use glam::{DVec2, DVec3};

use std::ops::Range;

use crate::error::Result;
use crate::gpu::counter::FragmentCounter;
use crate::gpu::culling::{CullOptions, Culling, StencilUse};

/// Render passes one counted frame may have (one query each).
const MAX_COUNTED_PASSES: u32 = 4096;
use crate::gpu::present::{PreparedCopy, Resolve};
use crate::gpu::{CompositePath, GpuContext, Target, TargetFormat};
use crate::scene::camera::CameraFrame;
use crate::scene::volume::Volume;

mod footprint;
mod programs;

pub(crate) use crate::gpu::target::{prev_image_layout, read_group};
pub use footprint::{footprint, footprint_of_box};
pub use programs::default_slices_per_pass;
pub(crate) use programs::{
    blend_state, Program, BOX_INSTANCE_BYTES, BOX_LAYOUT, BOX_VERTICES, FOOTPRINT_LAYOUT,
    FOOTPRINT_VERTEX_BYTES,
};

/// The images of shader compositing, with a bind group reading each: two when the result is
/// copied into the view, one when the view itself (holding bit patterns) takes the other
/// image's place.
#[derive(Debug)]
struct PingPong {
    images: Vec<Target>,
    reads: Vec<wgpu::BindGroup>,
}

impl PingPong {
    fn new(
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        (width, height): (u32, u32),
        count: usize,
    ) -> Result<PingPong> {
        let images = (0..count)
            .map(|_| Target::new_bits(ctx, width, height))
            .collect::<Result<Vec<_>>>()?;
        let reads = images
            .iter()
            .map(|image| read_group(ctx, layout, image.view()))
            .collect();
        Ok(PingPong { images, reads })
    }

    fn fits(&self, size: (u32, u32), count: usize) -> bool {
        self.images.len() == count
            && self
                .images
                .first()
                .is_some_and(|i| (i.width(), i.height()) == size)
    }

    /// Records `passes` passes between two images `a` and `b` (a view and the bind group
    /// reading it, each): `a` is cleared, pass 0 reads it and writes `b` (cleared), pass 1
    /// reads `b` and writes `a`, and so on; bind group 2 is set before `draw` is called. Every
    /// pass covers the same footprint, so the pixels it leaves stay cleared in both. Returns
    /// whether the result is in `b` (an odd number of passes).
    fn record(
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        passes: u32,
        [a, b]: [(&wgpu::TextureView, &wgpu::BindGroup); 2],
        counter: Option<&FragmentCounter>,
        mut draw: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
    ) -> bool {
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        drop(crate::gpu::resources::color_pass(
            encoder, label, a.0, clear,
        ));
        if passes == 0 {
            // Nothing drawn: `b` is cleared too, so either holds the (empty) result.
            drop(crate::gpu::resources::color_pass(
                encoder, label, b.0, clear,
            ));
        }
        for i in 0..passes {
            let (read, write) = if i % 2 == 0 { (a, b) } else { (b, a) };
            let load = if i == 0 { clear } else { wgpu::LoadOp::Load };
            let mut pass = crate::gpu::resources::color_pass(encoder, label, write.0, load);
            pass.set_bind_group(2, read.1, &[]);
            let begun = counter.is_some_and(|c| c.begin(&mut pass));
            draw(&mut pass, i);
            FragmentCounter::end(&mut pass, begun);
        }
        passes % 2 == 1
    }

    fn memory_bytes(&self) -> u64 {
        self.images.iter().map(Target::memory_bytes).sum()
    }
}

/// Slices per pass of a frame that is one pass of all its slices (more than any frame has, and
/// exact in f32, which the shaders' pass ranges are).
const ONE_PASS: u32 = 1 << 24;

/// How a slicer's frame reaches the caller's view: the composite path and fragment program
/// for the renderer's format, the box footprint its passes draw, the images it composites in
/// where the view cannot take the slices itself, and the copy into the view. Both slicers
/// record through it, so compositing is written once.
///
/// - Hardware path, view of the renderer's format: the slices are blended into the view.
/// - Hardware path, view of another format: they are blended into an image of the renderer's
///   format, copied into the view at the end.
/// - Shader path: passes ping-pong between two bit-pattern images; the last pass writes into
///   the view itself when it holds bit patterns (an offscreen `rgba32float` target on GL),
///   else the result is copied into it.
#[derive(Debug)]
pub(crate) struct Compositor {
    ctx: GpuContext,
    method: crate::render::Method,
    format: TargetFormat,
    path: CompositePath,
    per_pass: u32,
    /// The slices per pass asked for (`None`: [`default_slices_per_pass`] for the frame's
    /// classification) and whether skipping is on, for [`Compositor::set_frame`].
    requested_per_pass: Option<u32>,
    skipping: bool,
    prev_layout: wgpu::BindGroupLayout,
    resolve: Resolve,
    ping_pong: Option<PingPong>,
    staging: Option<Target>,
    footprint: Option<wgpu::Buffer>,
    footprint_count: u32,
    /// Skipping and culling: frames drawn in units through the stencil.
    culling: Option<Culling>,
    /// The culling set aside while frames are drawn in a mode other than composite.
    parked_culling: Option<Culling>,
    /// Fragment counting (pipeline statistics), where asked for and the device can.
    counter: Option<FragmentCounter>,
    prepared: Option<Prepared>,
}

/// The frame [`Compositor::prepare`] set up.
#[derive(Debug)]
struct Prepared {
    /// The copies into the view: from the staging image (index 0), or from ping-pong image
    /// 0 or 1; empty when the frame is drawn into the view itself.
    copies: Vec<PreparedCopy>,
    /// Culling on the hardware path: the staging image read by the occlusion check.
    staging_read: Option<wgpu::BindGroup>,
}

impl Compositor {
    /// The compositor of a slicing `method` asked for `format` at `slices_per_pass` (`None`:
    /// [`default_slices_per_pass`]).
    pub(crate) fn new(
        ctx: &GpuContext,
        method: crate::render::Method,
        format: crate::gpu::FormatChoice,
        slices_per_pass: Option<u32>,
        cull: CullOptions,
        preintegrated: bool,
    ) -> Result<Compositor> {
        if slices_per_pass == Some(0) {
            return Err(crate::Error::param(
                "slices-per-pass",
                "0: at least one slice per pass",
            ));
        }
        let format = format.resolve(ctx);
        let path = format.composite_path(ctx);
        let prev_layout = prev_image_layout(ctx.device());
        let culling = cull.active().then(|| Culling::new(ctx, cull, &prev_layout));
        Ok(Compositor {
            ctx: ctx.clone(),
            method,
            format,
            path,
            per_pass: slices_per_pass.unwrap_or_else(|| {
                default_slices_per_pass(method, path, cull.skipping, preintegrated)
            }),
            requested_per_pass: slices_per_pass,
            skipping: cull.skipping,
            resolve: Resolve::new(ctx, &prev_layout),
            prev_layout,
            ping_pong: None,
            staging: None,
            footprint: None,
            footprint_count: 0,
            culling,
            parked_culling: None,
            counter: None,
            prepared: None,
        })
    }

    /// Sets what the next frame resolved: its classification (pre-integrated or not; the
    /// default slices per pass follow it) and its early-termination threshold (the occlusion
    /// check's; ignored without culling).
    ///
    /// A frame in a mode other than composite (`projection`: the projections and isosurfaces
    /// of [`crate::scene::mode`]) is one pass of every slice, each fragment reducing its
    /// pixel's samples itself, without the stencil: its skipping and culling follow opacity,
    /// which those modes do not accumulate. Its culling is set aside until a composite frame.
    pub(crate) fn set_frame(
        &mut self,
        preintegrated: bool,
        termination: Option<f32>,
        projection: bool,
    ) {
        if projection {
            if let Some(c) = self.culling.take() {
                self.parked_culling = Some(c);
            }
            self.per_pass = ONE_PASS;
            return;
        }
        if let Some(c) = self.parked_culling.take() {
            self.culling = Some(c);
        }
        self.per_pass = self.requested_per_pass.unwrap_or_else(|| {
            default_slices_per_pass(self.method, self.path, self.skipping, preintegrated)
        });
        if let Some(c) = &mut self.culling {
            c.set_threshold(termination);
        }
    }

    /// Counts the fragments of the following frames ([`crate::gpu::counter`]) or stops;
    /// returns whether the device can count.
    pub(crate) fn set_counting(&mut self, on: bool) -> bool {
        self.counter = if on {
            self.counter
                .take()
                .or_else(|| FragmentCounter::new(&self.ctx, MAX_COUNTED_PASSES))
        } else {
            None
        };
        !on || self.counter.is_some()
    }

    /// The fragment shader invocations of the last frame's slices, once it has completed;
    /// `None` when not counting (or the device cannot).
    pub(crate) fn fragment_count(&self) -> Result<Option<u64>> {
        match &self.counter {
            Some(c) => c.read(&self.ctx),
            None => Ok(None),
        }
    }

    /// Whether frames draw through the stencil (skipping or culling on).
    pub(crate) fn stencil_mode(&self) -> bool {
        self.culling.is_some()
    }

    /// The stencil test of the slice pipelines: `Some` in stencil mode.
    pub(crate) fn stencil_use(&self) -> Option<StencilUse> {
        self.culling.as_ref().map(|_| StencilUse::Units)
    }

    /// The format the frame is composited in.
    pub(crate) fn format(&self) -> TargetFormat {
        self.format
    }

    /// How slices composite into it.
    pub(crate) fn path(&self) -> CompositePath {
        self.path
    }

    /// Slices composited per fragment.
    pub(crate) fn slices_per_pass(&self) -> u32 {
        self.per_pass
    }

    /// The fragment program of every frame. View-aligned slicing in stencil mode runs passes
    /// even of one plane: its fragments find their samples along their pixel's ray, so which
    /// box covered a pixel cannot change them. Axis-aligned quads of one slice stay quads (2x
    /// cheaper per fragment on lavapipe than a pass of one slice): each box's part of the
    /// slice interpolates its texture coordinates, which rounds them differently per box
    /// (measured up to 1.1e-5 in colour), and tests the near plane in the shader rather than
    /// by clipping, so that no pixel depends on where a polygon was clipped.
    pub(crate) fn program(&self) -> Program {
        match Program::choose(self.path, self.per_pass) {
            Program::Slice
                if self.culling.is_some() && self.method == crate::render::Method::ViewAligned =>
            {
                Program::Pass
            }
            p => p,
        }
    }

    /// Layout of bind group 2 of shader-composited passes (the image so far).
    pub(crate) fn prev_layout(&self) -> &wgpu::BindGroupLayout {
        &self.prev_layout
    }

    /// The texture format the slicer's pipelines draw into: `rgba32uint` bit patterns on the
    /// shader path, the renderer's format on the hardware path.
    pub(crate) fn draw_format(&self, ctx: &GpuContext) -> wgpu::TextureFormat {
        match self.path {
            CompositePath::Shader => wgpu::TextureFormat::Rgba32Uint,
            CompositePath::Hardware => crate::gpu::storage_format(ctx, self.format),
        }
    }

    /// Sets up a `size` frame for views of `view_format`: the footprint (for programs of
    /// several slices per fragment), the images and copies the frame needs. Returns the CPU
    /// time the footprint took.
    pub(crate) fn prepare(
        &mut self,
        ctx: &GpuContext,
        cam: &CameraFrame,
        volume: &Volume,
        view_format: wgpu::TextureFormat,
    ) -> Result<std::time::Duration> {
        self.prepared = None;
        let size = (cam.width, cam.height);
        let t0 = web_time::Instant::now();
        if self.program() != Program::Slice {
            let footprint = footprint(cam, volume);
            write_vertices(
                ctx,
                &mut self.footprint,
                "volslice footprint",
                bytemuck::cast_slice(&footprint),
            );
            self.footprint_count = footprint.len() as u32;
        }
        let geometry = t0.elapsed();
        let draw_format = self.draw_format(ctx);
        // The occlusion check reads the frame: it must be an image of ours.
        let read_frame = self
            .culling
            .as_ref()
            .is_some_and(|c| c.options().termination.is_on())
            && self.path == CompositePath::Hardware;
        let copies = match self.path {
            CompositePath::Hardware if view_format == draw_format && !read_frame => {
                self.staging = None;
                Vec::new()
            }
            CompositePath::Hardware => {
                let staging = Target::ensure(&mut self.staging, ctx, size.0, size.1, self.format)?;
                vec![self.resolve.prepare(
                    ctx,
                    (staging.view(), staging.storage_format()),
                    view_format,
                )?]
            }
            CompositePath::Shader => {
                // A view of bit patterns takes one image's place (it is read as well as
                // written); any other view gets the result copied in.
                let into_view = view_format == wgpu::TextureFormat::Rgba32Uint;
                let count = if into_view { 1 } else { 2 };
                if self.ping_pong.as_ref().is_none_or(|p| !p.fits(size, count)) {
                    // Free the old images before allocating their successors.
                    self.ping_pong = None;
                    self.ping_pong = Some(PingPong::new(ctx, &self.prev_layout, size, count)?);
                }
                match &self.ping_pong {
                    Some(pp) if !into_view => pp
                        .reads
                        .iter()
                        .map(|g| self.resolve.prepare_bits(ctx, g, view_format))
                        .collect::<Result<Vec<_>>>()?,
                    _ => Vec::new(),
                }
            }
        };
        let mut staging_read = None;
        if let Some(culling) = &mut self.culling {
            culling.prepare(ctx, size, draw_format, self.per_pass)?;
            if let (true, Some(staging)) = (read_frame, &self.staging) {
                staging_read = Some(ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("volslice occlusion image"),
                    layout: culling.image_layout(),
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(staging.view()),
                    }],
                }));
            }
        }
        self.prepared = Some(Prepared {
            copies,
            staging_read,
        });
        Ok(geometry)
    }

    fn prepared(&self) -> Result<&Prepared> {
        self.prepared
            .as_ref()
            .ok_or_else(|| crate::gpu::not_prepared(self.method))
    }

    /// The skeleton of a hardware-blended frame: `record` draws into the frame's image (the
    /// view, or the staging image) with the fragment counter of this frame (reset, and resolved
    /// after), then `after` with the encoder and that image (the cross-fade), then the copy
    /// into `view` where the frame had its own image.
    fn hardware_frame(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        record: impl FnOnce(
            &mut wgpu::CommandEncoder,
            &wgpu::TextureView,
            &Prepared,
            Option<&FragmentCounter>,
        ) -> Result<()>,
        after: impl FnOnce(&mut wgpu::CommandEncoder, &wgpu::TextureView),
    ) -> Result<()> {
        let prepared = self.prepared()?;
        let frame = match (&self.staging, prepared.copies.first()) {
            (Some(s), Some(_)) => s.view(),
            _ => view,
        };
        let counter = self.counter.as_ref();
        if let Some(c) = counter {
            c.reset();
        }
        record(encoder, frame, prepared, counter)?;
        if let Some(c) = counter {
            c.resolve(encoder);
        }
        after(encoder, frame);
        if let Some(copy) = prepared.copies.first() {
            copy.record(encoder, view);
        }
        Ok(())
    }

    /// The skeleton of a shader-composited frame ending in `view`: `record` ping-pongs between
    /// the two images it is given (each a view and the bind group reading it; the view itself
    /// is one of them when it holds bit patterns, placed so that the last of `passes` passes
    /// writes it) with the frame's fragment counter, and returns whether the result is in the
    /// second; otherwise that image is copied into `view`. A view of bit patterns
    /// (`rgba32uint`) is read as well as written, so its texture needs `TEXTURE_BINDING` as well
    /// as `RENDER_ATTACHMENT` ([`Target`] has both).
    fn shader_frame(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        passes: u32,
        record: impl FnOnce(
            &mut wgpu::CommandEncoder,
            [(&wgpu::TextureView, &wgpu::BindGroup); 2],
            Option<&FragmentCounter>,
        ) -> Result<bool>,
    ) -> Result<()> {
        let prepared = self.prepared()?;
        let pp = self
            .ping_pong
            .as_ref()
            .ok_or_else(|| crate::gpu::not_prepared(self.method))?;
        let image = |i: usize| (pp.images[i].view(), &pp.reads[i]);
        let counter = self.counter.as_ref();
        if let Some(c) = counter {
            c.reset();
        }
        let in_b = if prepared.copies.is_empty() {
            let group = read_group(&self.ctx, &self.prev_layout, view);
            let pair = if passes % 2 == 1 {
                [image(0), (view, &group)]
            } else {
                [(view, &group), image(0)]
            };
            record(encoder, pair, counter)?;
            None
        } else {
            Some(record(encoder, [image(0), image(1)], counter)?)
        };
        if let Some(c) = counter {
            c.resolve(encoder);
        }
        if let Some(in_b) = in_b {
            prepared.copies[usize::from(in_b)].record(encoder, view);
        }
        Ok(())
    }

    /// Records a hardware-blended frame: `draw` into a cleared pass on the frame's image (the
    /// view, or the staging image), then `after` with the encoder and that image (the
    /// cross-fade), then the copy into `view` where the frame had its own image.
    pub(crate) fn record_hardware(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        label: &str,
        draw: impl FnOnce(&mut wgpu::RenderPass<'_>),
        after: impl FnOnce(&mut wgpu::CommandEncoder, &wgpu::TextureView),
    ) -> Result<()> {
        self.hardware_frame(
            encoder,
            view,
            |encoder, frame, _, counter| {
                let mut pass = crate::gpu::resources::color_pass(
                    encoder,
                    label,
                    frame,
                    wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                );
                let begun = counter.is_some_and(|c| c.begin(&mut pass));
                draw(&mut pass);
                FragmentCounter::end(&mut pass, begun);
                Ok(())
            },
            after,
        )
    }

    /// Records a shader-composited frame of `passes` passes, `draw` recording pass `i` (bind
    /// group 2 is set), ending in `view` ([`Compositor::shader_frame`]).
    pub(crate) fn record_shader(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        label: &str,
        passes: u32,
        draw: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
    ) -> Result<()> {
        let passes = if self.footprint_count == 0 { 0 } else { passes };
        self.shader_frame(encoder, view, passes, |encoder, pair, counter| {
            Ok(PingPong::record(
                encoder, label, passes, pair, counter, draw,
            ))
        })
    }

    /// Records a frame of `units` units in stencil mode (`gpu::culling`) on either
    /// path, ending in `view`: `begin_pass` sets up each render pass (bind group 2, the image
    /// so far, is already set where the shader composites), `unit` draws unit `i`; `after` as
    /// for [`Compositor::record_hardware`] (hardware path only).
    #[expect(
        clippy::too_many_arguments,
        reason = "one frame: where it goes, its units, and the slicer's three closures"
    )]
    pub(crate) fn record_units(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        label: &str,
        units: u32,
        begin_pass: impl FnMut(&mut wgpu::RenderPass<'_>),
        unit: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
        after: impl FnOnce(&mut wgpu::CommandEncoder, &wgpu::TextureView),
    ) -> Result<()> {
        let culling = self
            .culling
            .as_ref()
            .ok_or_else(|| crate::gpu::not_prepared(self.method))?;
        if self.path == CompositePath::Hardware {
            return self.hardware_frame(
                encoder,
                view,
                |encoder, frame, prepared, counter| {
                    culling.record_hardware(
                        encoder,
                        label,
                        (frame, prepared.staging_read.as_ref()),
                        (units, counter),
                        begin_pass,
                        unit,
                    )
                },
                after,
            );
        }
        self.shader_frame(encoder, view, units, |encoder, pair, counter| {
            culling.record_shader(encoder, label, (units, counter), pair, begin_pass, unit)
        })
    }

    /// Whether the prepared footprint covers no pixel (the box is off screen): passes of
    /// several slices then draw nothing.
    pub(crate) fn footprint_is_empty(&self) -> bool {
        self.footprint_count == 0
    }

    /// Draws the footprint for `instances` (one instance per pass of slices).
    pub(crate) fn draw_footprint(&self, pass: &mut wgpu::RenderPass<'_>, instances: Range<u32>) {
        if let (Some(fb), true) = (&self.footprint, self.footprint_count > 0) {
            let bytes = u64::from(self.footprint_count) * FOOTPRINT_VERTEX_BYTES;
            pass.set_vertex_buffer(0, fb.slice(..bytes));
            pass.draw(0..self.footprint_count, instances);
        }
    }

    /// Bytes held: the images, the footprint buffer, the stencil image.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.culling
            .as_ref()
            .or(self.parked_culling.as_ref())
            .map_or(0, Culling::memory_bytes)
            + self.ping_pong.as_ref().map_or(0, PingPong::memory_bytes)
            + self.staging.as_ref().map_or(0, Target::memory_bytes)
            + self.footprint.as_ref().map_or(0, wgpu::Buffer::size)
    }
}

/// Writes `data` into the vertex buffer in `slot`, replacing it with a larger one (powers of
/// two, at least 4 KiB) when it is too small, so that a slowly rotating view does not
/// reallocate.
pub(crate) fn write_vertices(
    ctx: &GpuContext,
    slot: &mut Option<wgpu::Buffer>,
    label: &str,
    data: &[u8],
) {
    let bytes = data.len() as u64;
    if slot.as_ref().is_none_or(|b| b.size() < bytes) {
        let size = bytes.max(4096).next_power_of_two();
        *slot = None;
        *slot = Some(ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
    }
    if let (Some(buf), true) = (slot.as_ref(), bytes > 0) {
        ctx.queue().write_buffer(buf, 0, data);
    }
}
