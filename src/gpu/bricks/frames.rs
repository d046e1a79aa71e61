//! Frames drawn brick by brick, streamed through a memory budget (the ray caster, and
//! view-aligned slicing past its atlas).

use super::*;

/// What streaming bricks through a memory budget did in the last frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Bricks drawn.
    pub bricks: u32,
    /// Bricks uploaded (not resident from an earlier frame or group).
    pub uploads: u32,
    /// Their bytes.
    pub uploaded_bytes: u64,
    /// Groups of bricks `prepare` drew and submitted before the last one (0 when every brick
    /// the frame needs fits the budget at once).
    pub submissions: u32,
}

/// The two images brick passes ping-pong between (f32 bit patterns), with the bind group
/// reading each (group 2 of a brick pass).
#[derive(Debug)]
struct Carry {
    images: [crate::gpu::Target; 2],
    reads: [wgpu::BindGroup; 2],
}

/// The pipelines of a bricked frame's passes: into the ping-pong images (drawing screen
/// footprints, `gpu::composite::FOOTPRINT_LAYOUT`), and into the view (the last brick, a
/// full-screen triangle); and the scene's bind group (group 0).
pub(crate) struct BrickPipelines<'a> {
    pub(crate) between: &'a wgpu::RenderPipeline,
    pub(crate) last: &'a wgpu::RenderPipeline,
    pub(crate) scene: &'a wgpu::BindGroup,
}

/// A volume drawn brick by brick (the ray caster; view-aligned slicing past what its atlas
/// may hold): the bricks and each one's group 1, the images the passes ping-pong between,
/// the bricks' screen footprints, and the streaming of bricks through a memory budget.
///
/// Pass i of a frame reads image (i + 1) % 2 and writes image i % 2, the last one the caller's
/// view; each pass continues each pixel's front-to-back composite from the image it reads.
/// Image i % 2 holds the result of pass i - 2, which differs from pass i - 1's only inside
/// brick i - 1's footprint, and from pass i's only inside brick i's: so a pass draws just
/// those two footprints over it.
#[derive(Debug)]
pub(crate) struct BrickFrames {
    pub(crate) gpu: GpuBricks,
    groups: Vec<Option<wgpu::BindGroup>>,
    carry: Option<Carry>,
    footprints: Option<wgpu::Buffer>,
    /// Each brick's footprint vertices, by the brick's place in the frame.
    ranges: Vec<std::ops::Range<u32>>,
    stats: StreamStats,
    /// The bricks `encode` draws (the frame's last group) and the frame's number of bricks.
    rest: Vec<usize>,
    total: usize,
}

impl BrickFrames {
    pub(crate) fn new(gpu: GpuBricks) -> BrickFrames {
        let n = gpu.layout().len();
        BrickFrames {
            gpu,
            groups: (0..n).map(|_| None).collect(),
            carry: None,
            footprints: None,
            ranges: Vec::new(),
            stats: StreamStats::default(),
            rest: Vec::new(),
            total: 0,
        }
    }

    /// What the last frame streamed.
    pub(crate) fn stats(&self) -> StreamStats {
        self.stats
    }

    /// Bytes of the resident bricks and the ping-pong images.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.gpu.memory_bytes()
            + self.carry.as_ref().map_or(0, |c| {
                c.images
                    .iter()
                    .map(crate::gpu::Target::memory_bytes)
                    .sum::<u64>()
            })
    }

    /// Prepares a frame of the bricks `order` (front to back) seen through `cam`: the images
    /// and footprints, then the bricks made resident and drawn: all at once where they fit
    /// `budget` (then `encode` draws every one), else in groups that do, each drawn and
    /// submitted here and waited for before the next group's uploads take the room (evicting
    /// first bricks the frame does not draw, then the one it draws latest, counting the bricks
    /// already drawn as next frame's: Belady within the frame). `make_group` makes a brick's
    /// group 1 from its texture view and uniforms.
    #[expect(clippy::too_many_arguments, reason = "one bricked frame's inputs")]
    pub(crate) fn prepare(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        cam: &CameraFrame,
        volume: &crate::scene::volume::Volume,
        order: Vec<usize>,
        budget: Option<u64>,
        carry_layout: &wgpu::BindGroupLayout,
        pipelines: &BrickPipelines<'_>,
        make_group: &mut dyn FnMut(
            &wgpu::TextureView,
            &wgpu::Sampler,
            &wgpu::Buffer,
        ) -> wgpu::BindGroup,
    ) -> Result<()> {
        self.sync_carry(ctx, carry_layout, (cam.width, cam.height))?;
        self.write_footprints(ctx, cam, volume, &order);
        let mut stats = StreamStats {
            bricks: order.len() as u32,
            ..StreamStats::default()
        };
        let mut place = vec![usize::MAX; self.gpu.layout().len()];
        for (k, &b) in order.iter().enumerate() {
            place[b] = k;
        }
        let total = order.len();
        let mut i = 0;
        loop {
            let start = i;
            while i < total {
                let b = order[i];
                if !self.gpu.is_resident(b) {
                    let need = self.gpu.brick_bytes(b);
                    if let Some(budget) = budget {
                        let next_use = |r: usize| match place[r] {
                            usize::MAX => usize::MAX,
                            p if p >= i => p,
                            p => total + p,
                        };
                        while self.gpu.memory_bytes() + need > budget {
                            let victim = self
                                .gpu
                                .resident()
                                .filter(|&r| !(start..i).contains(&place[r]))
                                .max_by_key(|&r| next_use(r));
                            let Some(v) = victim else { break };
                            self.gpu.evict(v);
                            self.groups[v] = None;
                        }
                        if self.gpu.memory_bytes() + need > budget {
                            if i == start {
                                return Err(Error::param(
                                    "gpu-memory-budget",
                                    format!(
                                        "{} cannot hold one brick of {}: raise the budget or \
                                         use a smaller --brick-size",
                                        mib(budget),
                                        mib(need)
                                    ),
                                ));
                            }
                            break;
                        }
                    }
                    self.gpu.ensure(ctx, volume, b)?;
                    stats.uploads += 1;
                    stats.uploaded_bytes += need;
                }
                if self.groups[b].is_none() {
                    let Some(view) = self.gpu.view(b) else {
                        return Err(Error::Gpu {
                            during: "uploading a brick",
                            message: format!("brick {b} has no texture"),
                        });
                    };
                    self.groups[b] =
                        Some(make_group(view, self.gpu.sampler(), self.gpu.uniforms(b)));
                }
                i += 1;
            }
            if i == total {
                self.stats = stats;
                self.rest = order[start..].to_vec();
                self.total = total;
                return Ok(());
            }
            // Draw this group now, and wait, so that its bricks can make room.
            let mut encoder =
                ctx.device()
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("volslice bricks"),
                    });
            self.record(
                &mut encoder,
                &order[start..i],
                start,
                total,
                pipelines,
                None,
            )?;
            ctx.queue().submit([encoder.finish()]);
            ctx.wait()?;
            stats.submissions += 1;
        }
    }

    /// Records the prepared frame's last group into `view` (all of it where nothing was
    /// streamed).
    pub(crate) fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        pipelines: &BrickPipelines<'_>,
    ) -> Result<()> {
        if self.total == 0 {
            drop(crate::gpu::resources::color_pass(
                encoder,
                "volslice bricks",
                view,
                wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
            ));
            return Ok(());
        }
        let first = self.total - self.rest.len();
        self.record(
            encoder,
            &self.rest,
            first,
            self.total,
            pipelines,
            Some(view),
        )
    }

    /// Records passes `first..` of a frame of `total` bricks (`bricks`, in its order); the
    /// frame's last into `view`.
    fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        bricks: &[usize],
        first: usize,
        total: usize,
        p: &BrickPipelines<'_>,
        view: Option<&wgpu::TextureView>,
    ) -> Result<()> {
        let (Some(carry), Some(vertices)) = (&self.carry, &self.footprints) else {
            return Err(crate::gpu::not_prepared(crate::render::Method::Raycast));
        };
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        if first == 0 {
            for image in &carry.images {
                drop(crate::gpu::resources::color_pass(
                    encoder,
                    "volslice bricks",
                    image.view(),
                    clear,
                ));
            }
        }
        for (j, &b) in bricks.iter().enumerate() {
            let Some(group) = &self.groups[b] else {
                return Err(crate::gpu::not_prepared(crate::render::Method::Raycast));
            };
            let i = first + j;
            let last = i + 1 == total;
            let (target, load) = match view {
                Some(v) if last => (v, clear),
                _ => (carry.images[i % 2].view(), wgpu::LoadOp::Load),
            };
            let mut pass =
                crate::gpu::resources::color_pass(encoder, "volslice brick", target, load);
            pass.set_pipeline(if last { p.last } else { p.between });
            pass.set_bind_group(0, p.scene, &[]);
            pass.set_bind_group(1, group, &[]);
            pass.set_bind_group(2, &carry.reads[(i + 1) % 2], &[]);
            if last {
                pass.draw(0..3, 0..1);
            } else {
                pass.set_vertex_buffer(0, vertices.slice(..));
                for k in [Some(i), i.checked_sub(1)].into_iter().flatten() {
                    if !self.ranges[k].is_empty() {
                        pass.draw(self.ranges[k].clone(), 0..1);
                    }
                }
            }
        }
        Ok(())
    }

    /// The screen footprint of every brick of the frame, in its order.
    fn write_footprints(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        cam: &CameraFrame,
        volume: &crate::scene::volume::Volume,
        order: &[usize],
    ) {
        let (lo, spacing) = (volume.box_min(), volume.spacing());
        let mut vertices: Vec<[f32; 2]> = Vec::new();
        self.ranges.clear();
        for &b in order {
            let brick = self.gpu.layout().brick(b);
            let corner = |v: [u32; 3]| lo + DVec3::from_array(v.map(f64::from)) * spacing;
            let start = vertices.len() as u32;
            vertices.extend(crate::gpu::composite::footprint_of_box(
                cam,
                corner(brick.lo),
                corner(brick.hi),
            ));
            self.ranges.push(start..vertices.len() as u32);
        }
        crate::gpu::composite::write_vertices(
            ctx,
            &mut self.footprints,
            "volslice brick footprints",
            bytemuck::cast_slice(&vertices),
        );
    }

    /// The ping-pong images of a `size` frame.
    fn sync_carry(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        layout: &wgpu::BindGroupLayout,
        (width, height): (u32, u32),
    ) -> Result<()> {
        let fits = self
            .carry
            .as_ref()
            .is_some_and(|c| (c.images[0].width(), c.images[0].height()) == (width, height));
        if fits {
            return Ok(());
        }
        self.carry = None;
        let images = [
            crate::gpu::Target::new_bits(ctx, width, height)?,
            crate::gpu::Target::new_bits(ctx, width, height)?,
        ];
        let reads =
            [0, 1].map(|i| crate::gpu::composite::read_group(ctx, layout, images[i].view()));
        self.carry = Some(Carry { images, reads });
        Ok(())
    }
}
