//! The three stacks of 2D textures: built lazily on the GPU from the 3D volume texture, at
//! most `max_resident` held, the least recently used dropped first.

use std::time::{Duration, Instant};

use crate::error::Result;
use crate::gpu::pipeline::{PipelineCache, PipelineDesc};
use crate::gpu::resources::{texture_entry, VolumeSlot};
use crate::gpu::{GpuContext, VolumeFormat};
use crate::scene::Scene;

use super::Axis;

/// Mirrors `struct Build` in `shaders/axis_stack_build.wgsl` (layout checked by
/// `tests/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct BuildUniforms {
    pub(crate) axes: [u32; 4],
}

/// One stack: a 2D texture array whose layers are the volume's slices perpendicular to its
/// axis.
#[derive(Debug)]
pub(super) struct StackTexture {
    _texture: wgpu::Texture,
    pub(super) view: wgpu::TextureView,
    pub(super) bytes: u64,
    last_used: u64,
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
    pub(super) fn ensure(&mut self, scene: &Scene, axis: Axis, format: VolumeFormat) -> Result<()> {
        self.clock += 1;
        if let Some(s) = &mut self.stacks[axis.index()] {
            s.last_used = self.clock;
            return Ok(());
        }
        let dims = scene.volume().dims();
        let a = axis.index();
        let (u, v) = axis.layer_axes();
        let (w, h, layers) = (dims[u], dims[v], dims[a]);
        let allocated = gl_safe_layer_count(&self.ctx, w, h, layers);
        let what = ["the x stack", "the y stack", "the z stack"][a];
        self.ctx.check_2d_array(what, w, h, allocated)?;
        // Make room first so the build's peak is one stack less.
        while self.stacks.iter().flatten().count() >= self.max_resident {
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
        VolumeSlot::sync(&mut self.source, &self.ctx, scene, format)?;
        let Some(source) = &self.source else {
            return Err(crate::render::not_prepared(
                crate::render::Method::AxisAligned,
            ));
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
        let texture = crate::gpu::resources::texture_2d(
            &self.ctx,
            what,
            (w, h, allocated),
            format.wgpu(),
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::RENDER_ATTACHMENT,
        )?;
        let device = self.ctx.device();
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
        // Submitted, not waited for: the source texture and the uniforms stay alive in the
        // submission after they are dropped here.
        self.ctx.queue().submit([enc.finish()]);
        self.last_build = Some(t0.elapsed());
        if !self.keep_volume_texture {
            self.source = None;
        }
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        self.stacks[a] = Some(StackTexture {
            _texture: texture,
            view,
            bytes: u64::from(w) * u64::from(h) * u64::from(allocated) * format.bytes(),
            last_used: self.clock,
        });
        Ok(())
    }
}

/// Array layers to allocate for a stack of `layers` layers of `w x h`. wgpu's GL backend picks
/// the GL texture target from the layer count alone (wgpu issues 1574, 1614): one layer makes a
/// `TEXTURE_2D`, and square layers with a count divisible by 6 a cube map, and neither can be
/// viewed as the `D2Array` the slice shader samples (measured on llvmpipe: stacks of 1 layer
/// came out up to 0.35 off the reference). One spare layer, never read, avoids both; other
/// backends get exactly `layers`.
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
