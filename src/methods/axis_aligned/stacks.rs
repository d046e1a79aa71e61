//! The three stacks of 2D textures: built lazily on the GPU from the 3D volume texture, at
//! most `max_resident` held, the least recently used dropped first.

use std::time::Duration;

use web_time::Instant;

use crate::error::Result;
use crate::gpu::pipeline::{PipelineCache, PipelineDesc};
use crate::gpu::resources::texture_entry;
use crate::gpu::volume::VolumeSlot;
use crate::gpu::{GpuContext, VolumeFormat};
use crate::scene::Scene;

use super::Axis;

/// Mirrors `struct Build` in `shaders/axis_stack_build.wgsl` (layout checked by
/// `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct BuildUniforms {
    pub(crate) axes: [u32; 4],
}

/// The most arrays one stack is split into (`stack` .. `stack3` in
/// `shaders/axis_aligned.wgsl`): a stack of more layers than the device allows in one array
/// (or than `--brick-size` asks for) is held as consecutive parts, and each layer read picks
/// its part.
pub(crate) const MAX_PARTS: usize = 4;

/// One part of a stack: layers `first..` of it in one 2D texture array.
#[derive(Debug)]
struct StackPart {
    first: u32,
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
}

/// One stack: 2D texture arrays whose layers are the volume's slices perpendicular to its
/// axis, in one part or a few ([`MAX_PARTS`]).
#[derive(Debug)]
pub(super) struct StackTexture {
    parts: Vec<StackPart>,
    pub(super) bytes: u64,
    last_used: u64,
}

impl StackTexture {
    /// The parts' views for bindings `stack`, `stack1` .. `stack3` (the last one repeated
    /// where there are fewer parts; the pipeline reads only as many as it has).
    pub(super) fn views(&self) -> [&wgpu::TextureView; MAX_PARTS] {
        let last = self.parts.len() - 1;
        [0, 1, 2, 3].map(|i| &self.parts[i.min(last)].view)
    }

    /// The number of parts.
    pub(super) fn part_count(&self) -> u32 {
        self.parts.len() as u32
    }

    /// The first layer of parts 1, 2, 3 (a layer past every part where there are fewer), as
    /// `Slicing.parts` holds them.
    pub(super) fn part_starts(&self) -> [f32; 4] {
        [1, 2, 3, 0].map(|i| match self.parts.get(i) {
            Some(p) if i > 0 => p.first as f32,
            _ if i > 0 => 1e9,
            _ => 0.0,
        })
    }
}

/// The stacks of the current volume and what builds them.
#[derive(Debug)]
pub(super) struct Stacks {
    ctx: GpuContext,
    max_resident: usize,
    keep_volume_texture: bool,
    build_layout: wgpu::BindGroupLayout,
    build_pipeline_layout: wgpu::PipelineLayout,
    build_module: wgpu::ShaderModule,
    pipelines: PipelineCache,
    /// The 3D texture the stacks are built from, while it is needed (or kept).
    source: Option<VolumeSlot>,
    /// The volume and format the stacks hold (compared by address, like every upload).
    volume: Option<(std::sync::Weak<crate::scene::volume::Volume>, VolumeFormat)>,
    stacks: [Option<StackTexture>; 3],
    clock: u64,
    last_build: Option<Duration>,
}

impl Stacks {
    pub(super) fn new(ctx: &GpuContext, max_resident: usize, keep_volume_texture: bool) -> Stacks {
        let device = ctx.device();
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
        // Group 0 (the scene) is declared by common.wgsl but unused by the build shader.
        let build_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("axis-aligned stack build"),
                bind_group_layouts: &[None, Some(&build_layout)],
                immediate_size: 0,
            });
        Stacks {
            ctx: ctx.clone(),
            max_resident,
            keep_volume_texture,
            build_layout,
            build_pipeline_layout,
            build_module: crate::shaders::module(device, "axis_stack_build.wgsl"),
            pipelines: PipelineCache::default(),
            source: None,
            volume: None,
            stacks: [None, None, None],
            clock: 0,
            last_build: None,
        }
    }

    /// Drops every stack and the 3D texture when the scene's volume (or the format it is
    /// stored in) is another one.
    pub(super) fn sync(&mut self, scene: &Scene, format: VolumeFormat) {
        let arc = scene.volume_arc();
        let same = self.volume.as_ref().is_some_and(|(w, f)| {
            *f == format && std::ptr::eq(w.as_ptr(), std::sync::Arc::as_ptr(arc))
        });
        if !same {
            self.stacks = [None, None, None];
            self.source = None;
            self.volume = Some((std::sync::Arc::downgrade(arc), format));
        }
    }

    /// The stack along `axis`, if held.
    pub(super) fn get(&self, axis: Axis) -> Option<&StackTexture> {
        self.stacks[axis.index()].as_ref()
    }

    /// The stacks held with the GPU bytes of each.
    pub(super) fn resident(&self) -> Vec<(Axis, u64)> {
        Axis::ALL
            .into_iter()
            .filter_map(|a| self.get(a).map(|s| (a, s.bytes)))
            .collect()
    }

    /// Bytes held: the stacks and the 3D texture if kept.
    pub(super) fn memory_bytes(&self) -> u64 {
        self.stacks.iter().flatten().map(|s| s.bytes).sum::<u64>() + self.volume_texture_bytes()
    }

    /// Bytes of the 3D texture held.
    pub(super) fn volume_texture_bytes(&self) -> u64 {
        self.source.as_ref().map_or(0, |s| s.gpu().memory_bytes())
    }

    /// Wall time of the last build's recording and submission, upload included.
    pub(super) fn last_build(&self) -> Option<Duration> {
        self.last_build
    }

    /// Makes the stack along `axis` resident, building it on the GPU when it is not: the
    /// build is submitted now, not waited for (the frame that samples it is submitted after
    /// it, on the same queue).
    ///
    /// The stack is split into parts of at most `bricking.brick_size` layers (or the device's
    /// `max_texture_array_layers`); a volume past the device's 3D limit is built on the CPU,
    /// layer by layer, as no 3D texture of it can exist. Under `bricking.memory_budget` older
    /// stacks are dropped to make room, and a stack larger than the budget is refused.
    pub(super) fn ensure(
        &mut self,
        scene: &Scene,
        axis: Axis,
        format: VolumeFormat,
        bricking: &crate::gpu::bricks::Bricking,
    ) -> Result<()> {
        self.clock += 1;
        if let Some(s) = &mut self.stacks[axis.index()] {
            s.last_used = self.clock;
            return Ok(());
        }
        bricking.check()?;
        let dims = scene.volume().dims();
        let a = axis.index();
        let (u, v) = axis.layer_axes();
        let (w, h, layers) = (dims[u], dims[v], dims[a]);
        let what = ["the x stack", "the y stack", "the z stack"][a];
        let max_layers = self.ctx.limits().max_texture_array_layers.max(2);
        // One spare layer may be added on GL (gl_safe_array_layers).
        let per_part = bricking.brick_size.unwrap_or(u32::MAX).min(max_layers - 1);
        let count = layers.div_ceil(per_part);
        if count as usize > MAX_PARTS && per_part < max_layers - 1 {
            // The split is the brick size's, not the device's.
            return Err(crate::error::Error::param(
                "brick-size",
                format!(
                    "{per_part} cuts {what} of {layers} layers into {count} arrays; axis-aligned \
                     slicing reads at most {MAX_PARTS}: use a brick size of at least {} (or none)",
                    layers.div_ceil(MAX_PARTS as u32)
                ),
            ));
        }
        if count as usize > MAX_PARTS {
            return Err(crate::error::Error::DeviceLimit {
                what: what.to_string(),
                needed: format!(
                    "{layers} layers in at most {MAX_PARTS} arrays of {per_part} layers"
                ),
                allowed: format!("max_texture_array_layers = {max_layers}"),
            });
        }
        let parts: Vec<(u32, u32)> = (0..count)
            .map(|p| (p * per_part, (layers - p * per_part).min(per_part)))
            .collect();
        let allocated: Vec<u32> = parts
            .iter()
            .map(|&(_, n)| crate::gpu::resources::gl_safe_array_layers(&self.ctx, w, h, n))
            .collect();
        for &n in &allocated {
            self.ctx.check_2d_array(what, w, h, n)?;
        }
        let bytes = u64::from(w)
            * u64::from(h)
            * allocated.iter().map(|&n| u64::from(n)).sum::<u64>()
            * format.bytes();
        if let Some(budget) = bricking.memory_budget {
            if bytes > budget {
                return Err(crate::error::Error::param(
                    "gpu-memory-budget",
                    format!(
                        "{what} needs {}, above the budget of {}",
                        crate::gpu::bricks::mib(bytes),
                        crate::gpu::bricks::mib(budget)
                    ),
                ));
            }
        }
        // Make room first so the build's peak is one stack less.
        while self.stacks.iter().flatten().count() >= self.max_resident
            || bricking
                .memory_budget
                .is_some_and(|b| self.memory_bytes() + bytes > b && self.memory_bytes() > 0)
        {
            let oldest = Axis::ALL
                .into_iter()
                .filter_map(|x| self.get(x).map(|s| (x, s.last_used)))
                .min_by_key(|&(_, t)| t);
            match oldest {
                Some((x, _)) => self.stacks[x.index()] = None,
                None => break,
            }
        }
        let t0 = Instant::now();
        // Built by rendering where a 3D texture of the volume fits and the format is a render
        // target, else written by the queue.
        let fits_3d = format.renderable()
            && dims
                .iter()
                .all(|&d| d <= self.ctx.limits().max_texture_dimension_3d);
        let fill_usage = if fits_3d {
            wgpu::TextureUsages::RENDER_ATTACHMENT
        } else {
            wgpu::TextureUsages::COPY_DST
        };
        let textures = parts
            .iter()
            .zip(&allocated)
            .map(|(_, &n)| {
                crate::gpu::resources::texture_2d(
                    &self.ctx,
                    what,
                    (w, h, n),
                    format.wgpu(),
                    wgpu::TextureUsages::TEXTURE_BINDING | fill_usage,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        // The part and its layer for each layer of the stack.
        let place = |k: u32| {
            let p = (k / per_part) as usize;
            (p, k - parts[p].0)
        };
        if fits_3d {
            self.build_on_gpu(scene, format, axis, &textures, &place)?;
        } else {
            self.build_on_cpu(scene, format, axis, &textures, &place)?;
        }
        self.last_build = Some(t0.elapsed());
        if !self.keep_volume_texture {
            self.source = None;
        }
        let parts = parts
            .iter()
            .zip(textures)
            .map(|(&(first, _), texture)| StackPart {
                first,
                view: texture.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2Array),
                    ..Default::default()
                }),
                _texture: texture,
            })
            .collect();
        self.stacks[a] = Some(StackTexture {
            parts,
            bytes,
            last_used: self.clock,
        });
        Ok(())
    }

    /// Fills the stack's parts from the 3D texture on the GPU: one render pass per layer
    /// copying it with textureLoad. Submitted, not waited for.
    fn build_on_gpu(
        &mut self,
        scene: &Scene,
        format: VolumeFormat,
        axis: Axis,
        textures: &[wgpu::Texture],
        place: &dyn Fn(u32) -> (usize, u32),
    ) -> Result<()> {
        let dims = scene.volume().dims();
        let a = axis.index();
        let (u, v) = axis.layer_axes();
        let layers = dims[a];
        VolumeSlot::sync(&mut self.source, &self.ctx, scene, format)?;
        let Some(source) = &self.source else {
            return Err(crate::gpu::not_prepared(crate::render::Method::AxisAligned));
        };
        let build_pipeline = self.pipelines.get(
            &self.ctx,
            &PipelineDesc::bufferless(
                "axis-aligned stack build",
                &self.build_pipeline_layout,
                &self.build_module,
                ("vs_build", "fs_build"),
                format.wgpu(),
            ),
        )?;
        let device = self.ctx.device();
        let align = u64::from(self.ctx.limits().min_uniform_buffer_offset_alignment);
        let stride = (std::mem::size_of::<BuildUniforms>() as u64).div_ceil(align) * align;
        let mut uniforms = Vec::new();
        crate::gpu::volume::try_reserve(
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
        let source_view = source
            .gpu()
            .texture()
            .create_view(&wgpu::TextureViewDescriptor {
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
            let (p, layer) = place(k);
            let layer_view = textures[p].create_view(&wgpu::TextureViewDescriptor {
                label: Some("axis-aligned stack layer"),
                dimension: Some(wgpu::TextureViewDimension::D2),
                base_array_layer: layer,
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
        // Submitted, not waited for: the source texture and the uniforms stay alive in the
        // submission after they are dropped here.
        self.ctx.queue().submit([enc.finish()]);
        Ok(())
    }

    /// Fills the stack's parts on the CPU, layer by layer (the same normalisation and
    /// rounding as the 3D texture's upload), for a volume no 3D texture can hold.
    fn build_on_cpu(
        &mut self,
        scene: &Scene,
        format: VolumeFormat,
        axis: Axis,
        textures: &[wgpu::Texture],
        place: &dyn Fn(u32) -> (usize, u32),
    ) -> Result<()> {
        let volume = scene.volume();
        let dims = volume.dims();
        let a = axis.index();
        let (u, v) = axis.layer_axes();
        let mut data = Vec::new();
        let mut pending = 0u64;
        for k in 0..dims[a] {
            let mut origin = [0i64; 3];
            origin[a] = i64::from(k);
            let mut size = dims;
            size[a] = 1;
            format.encode_box(volume, origin, size, &mut data)?;
            let (p, layer) = place(k);
            self.ctx.queue().write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &textures[p],
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: 0,
                        y: 0,
                        z: layer,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                &data,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(dims[u] * format.bytes() as u32),
                    rows_per_image: Some(dims[v]),
                },
                wgpu::Extent3d {
                    width: dims[u],
                    height: dims[v],
                    depth_or_array_layers: 1,
                },
            );
            pending += data.len() as u64;
            // As GpuVolume::upload: free wgpu's staging copies every 64 MiB.
            if pending >= crate::gpu::volume::UPLOAD_SLAB_BYTES {
                self.ctx.queue().submit([]);
                self.ctx.wait()?;
                pending = 0;
            }
        }
        self.ctx.queue().submit([]);
        self.ctx.wait()
    }
}
