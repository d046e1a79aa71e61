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
//!   `FLOAT32_BLENDABLE`, e.g. wgpu's GL backend), [`PingPong`] holds two `rgba32uint`
//!   images of f32 bit patterns; pass `i` reads one and writes the composite into the other.
//!   Every pass covers the same footprint, so pixels outside it stay cleared in both.
//!
//! [`CompositePath`]: crate::gpu::CompositePath
//! [`CompositePath::Hardware`]: crate::gpu::CompositePath::Hardware
//! [`CompositePath::Shader`]: crate::gpu::CompositePath::Shader

use glam::{DVec2, DVec3};

use crate::error::Result;
use crate::gpu::{FrameTiming, GpuContext, GpuTimer, Target};
use crate::image::Image;
use crate::scene::camera::CameraFrame;
use crate::scene::volume::Volume;

/// How far the footprint polygon is pushed outward, in pixels: rasterisers snap vertices to
/// 1/256 pixel, so half a pixel covers every pixel whose ray meets the box. Fragments of the
/// margin find no slice inside the box and add nothing.
const FOOTPRINT_GROW_PX: f64 = 0.5;

/// The box's footprint on the screen as a triangle list in NDC (x right, y up): the convex
/// hull of its eight projected corners, pushed outward by half a pixel. Where a corner lies
/// before the near plane (a camera inside or close to the box under perspective) it is the
/// full-screen triangle instead.
pub fn footprint(cam: &CameraFrame, volume: &Volume) -> Vec<[f32; 2]> {
    let (lo, hi) = (volume.box_min(), volume.box_max());
    let corners: [DVec3; 8] = std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 != 0 { hi.x } else { lo.x },
            if i & 2 != 0 { hi.y } else { lo.y },
            if i & 4 != 0 { hi.z } else { lo.z },
        )
    });
    let full = vec![[-1.0, -1.0], [3.0, -1.0], [-1.0, 3.0]];
    if cam.perspective
        && corners
            .iter()
            .any(|&c| (c - cam.eye).dot(cam.forward) <= cam.near * (1.0 + 1e-6))
    {
        return full;
    }
    let to_ndc = |p: DVec3| {
        let q = cam.project(p);
        DVec2::new(
            2.0 * q.x / f64::from(cam.width) - 1.0,
            1.0 - 2.0 * q.y / f64::from(cam.height),
        )
    };
    let points: Vec<DVec2> = corners.iter().map(|&c| to_ndc(c)).collect();
    if points.iter().any(|p| !p.is_finite()) {
        return full;
    }
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return Vec::new();
    }
    // Half a pixel in NDC along each screen axis.
    let px = DVec2::new(
        2.0 * FOOTPRINT_GROW_PX / f64::from(cam.width),
        2.0 * FOOTPRINT_GROW_PX / f64::from(cam.height),
    );
    let n = hull.len();
    let grown: Vec<DVec2> = (0..n)
        .map(|i| {
            // Miter offset of the two edges at vertex i (counter-clockwise hull: outward
            // normals point right of each edge), capped for sharp corners.
            let prev = hull[(i + n - 1) % n];
            let next = hull[(i + 1) % n];
            let p = hull[i];
            let out = |a: DVec2, b: DVec2| {
                let e = (b - a).normalize_or_zero();
                DVec2::new(e.y, -e.x)
            };
            let m = (out(prev, p) + out(p, next)).normalize_or_zero();
            let cos = m.dot(out(p, next)).max(0.25);
            p + m * px / cos
        })
        .collect();
    let mut tris = Vec::with_capacity(3 * (n - 2));
    for i in 1..n - 1 {
        for v in [grown[0], grown[i], grown[i + 1]] {
            tris.push([v.x as f32, v.y as f32]);
        }
    }
    tris
}

/// Counter-clockwise convex hull (Andrew's monotone chain), collinear points dropped.
fn convex_hull(mut p: Vec<DVec2>) -> Vec<DVec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &DVec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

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

/// The bind group layout of group 2 of a shader-composited pass: the image so far.
pub(crate) fn prev_image_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("volslice image so far"),
        entries: &[crate::gpu::resources::texture_entry(
            0,
            wgpu::ShaderStages::FRAGMENT,
            wgpu::TextureViewDimension::D2,
            wgpu::TextureSampleType::Uint,
        )],
    })
}

/// Slices per pass when the options leave it open, for a slicing `method` whose target
/// composites by `path`. Measured on lavapipe and llvmpipe (docs/RESULTS.md, ARCHITECTURE.md):
/// - where the shader composites, 64 for both slicers: each pass reads and writes the whole
///   footprint, so fewer passes pay (view-aligned at 0.25 voxel, 512x512: 2342 ms at 1,
///   484 at 16, 416-469 at 64);
/// - where the hardware blends, 64 for view-aligned slicing, the same image 1.5-1.9x faster
///   than one polygon per plane (its per-fragment ray and box setup is then paid once per
///   run), and 1 for axis-aligned slicing, whose runs are 1.9x slower there (the layer index
///   varies inside the loop; one quad per slice keeps it constant per draw).
pub fn default_slices_per_pass(
    method: crate::render::Method,
    path: crate::gpu::CompositePath,
) -> u32 {
    use crate::gpu::CompositePath;
    use crate::render::Method;
    match (method, path) {
        (_, CompositePath::Shader) | (Method::ViewAligned, CompositePath::Hardware) => 64,
        (_, CompositePath::Hardware) => 1,
    }
}

/// The two images of shader compositing, with a bind group reading each.
#[derive(Debug)]
pub(crate) struct PingPong {
    images: [Target; 2],
    reads: [wgpu::BindGroup; 2],
}

impl PingPong {
    /// The pair in `slot`, (re)created for `width x height`.
    pub(crate) fn ensure<'a>(
        slot: &'a mut Option<PingPong>,
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        width: u32,
        height: u32,
    ) -> Result<&'a PingPong> {
        let stale = slot
            .as_ref()
            .is_none_or(|p| p.images[0].width() != width || p.images[0].height() != height);
        if stale {
            // Free the old pair before allocating its successor.
            *slot = None;
        }
        match slot {
            Some(p) => Ok(p),
            None => Ok(slot.insert(PingPong::new(ctx, layout, width, height)?)),
        }
    }

    fn new(
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        width: u32,
        height: u32,
    ) -> Result<PingPong> {
        let make = || Target::new_bits(ctx, width, height);
        let images = [make()?, make()?];
        let reads = std::array::from_fn(|i| {
            ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volslice image so far"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(images[i].view()),
                }],
            })
        });
        Ok(PingPong { images, reads })
    }

    /// Records `passes` passes: pass `i` reads image `i % 2` (bind group 2, set before
    /// `draw` is called) and renders into the other. Returns the index of the image holding
    /// the result. Both images start cleared.
    pub(crate) fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        passes: u32,
        mut draw: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
    ) -> usize {
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        drop(crate::gpu::resources::color_pass(
            encoder,
            label,
            self.images[0].view(),
            clear,
        ));
        for i in 0..passes {
            let read = (i % 2) as usize;
            let write = 1 - read;
            let load = if i == 0 { clear } else { wgpu::LoadOp::Load };
            let mut pass =
                crate::gpu::resources::color_pass(encoder, label, self.images[write].view(), load);
            pass.set_bind_group(2, &self.reads[read], &[]);
            draw(&mut pass, i);
        }
        (passes % 2) as usize
    }

    /// The bind group reading image `i`.
    pub(crate) fn read_group(&self, i: usize) -> &wgpu::BindGroup {
        &self.reads[i]
    }

    /// Bytes both images hold.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.images.iter().map(Target::memory_bytes).sum()
    }
}

impl PingPong {
    /// One offscreen frame composited in the shader: the pair in `slot`
    /// ([`PingPong::ensure`]d), `record` encoding the passes between `timer`'s timestamps and
    /// returning the index of the image with the result, which is read back.
    pub(crate) fn render_frame(
        slot: &mut Option<PingPong>,
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        timer: &GpuTimer,
        (width, height): (u32, u32),
        during: &'static str,
        record: impl FnOnce(&mut wgpu::CommandEncoder, &PingPong) -> usize,
    ) -> Result<(Image, FrameTiming)> {
        let pp = PingPong::ensure(slot, ctx, layout, width, height)?;
        let mut result = 0;
        let timing = ctx.scoped(during, || {
            timer.submit(ctx, |enc| {
                result = record(enc, pp);
                Ok(())
            })
        })?;
        Ok((pp.images[result].read(ctx)?, timing))
    }
}

impl PingPong {
    /// One frame composited in the shader into a caller's `view` of `format`: the pair in
    /// `slot` ([`PingPong::ensure`]d), `record` encoding the passes and returning the index of
    /// the image with the result, which `resolve` (its pipeline for `format` already
    /// [`Resolve::ensure`]d) copies into `view`.
    #[allow(
        clippy::too_many_arguments,
        reason = "the twin of render_frame plus the view"
    )]
    pub(crate) fn encode_into(
        slot: &mut Option<PingPong>,
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        resolve: &Resolve,
        (width, height): (u32, u32),
        during: &'static str,
        encoder: &mut wgpu::CommandEncoder,
        (view, format): (&wgpu::TextureView, wgpu::TextureFormat),
        record: impl FnOnce(&mut wgpu::CommandEncoder, &PingPong) -> usize,
    ) -> Result<()> {
        let pp = PingPong::ensure(slot, ctx, layout, width, height)?;
        ctx.scoped(during, || {
            let i = record(encoder, pp);
            resolve.record(encoder, pp, i, view, format);
            Ok(())
        })
    }
}

/// Copies a shader-composited image into a caller's view of any format (`vs_resolve` and
/// `fs_resolve` in `shaders/composite.wgsl`), one pipeline per view format.
#[derive(Debug)]
pub(crate) struct Resolve {
    layout: wgpu::PipelineLayout,
    pipelines: Vec<(wgpu::TextureFormat, wgpu::RenderPipeline)>,
}

impl Resolve {
    /// The resolve pass's layout: group 2 is the image ([`prev_image_layout`]).
    pub(crate) fn new(device: &wgpu::Device, prev_layout: &wgpu::BindGroupLayout) -> Resolve {
        Resolve {
            layout: device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice resolve"),
                bind_group_layouts: &[None, None, Some(prev_layout)],
                immediate_size: 0,
            }),
            pipelines: Vec::new(),
        }
    }

    /// Creates the pipeline for views of `format` from `module` (a slicer's, which includes
    /// composite.wgsl) unless it exists.
    pub(crate) fn ensure(
        &mut self,
        ctx: &GpuContext,
        module: &wgpu::ShaderModule,
        format: wgpu::TextureFormat,
    ) -> Result<()> {
        if self.pipelines.iter().any(|(f, _)| *f == format) {
            return Ok(());
        }
        let fragment = crate::gpu::fragment_entry("fs_resolve", format);
        let p = ctx.scoped("creating the resolve pipeline", || {
            Ok(crate::gpu::resources::BufferlessPipeline {
                label: "volslice resolve",
                layout: &self.layout,
                module,
                vertex: "vs_resolve",
                fragment: &fragment,
                format,
                blend: None,
                constants: &[],
            }
            .create(ctx.device()))
        })?;
        self.pipelines.push((format, p));
        Ok(())
    }

    /// Records the copy of image `i` of `pp` into `view` (its pipeline [`Resolve::ensure`]d).
    pub(crate) fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pp: &PingPong,
        i: usize,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
    ) {
        let Some((_, pipeline)) = self.pipelines.iter().find(|(f, _)| *f == format) else {
            return;
        };
        let mut pass = crate::gpu::resources::color_pass(
            encoder,
            "volslice resolve",
            view,
            wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
        );
        pass.set_pipeline(pipeline);
        pass.set_bind_group(2, pp.read_group(i), &[]);
        pass.draw(0..3, 0..1);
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
