//! Descriptor helpers every GPU renderer shares: textures (2D arrays that survive wgpu's GL
//! heuristics, 3D), uniform buffers and layout entries, the 3D-texture methods' group 1, skip
//! distance textures, render passes.

use crate::error::Result;
use crate::gpu::GpuContext;

/// A linear, clamp-to-edge sampler.
pub(crate) fn linear_clamp_sampler(ctx: &GpuContext) -> wgpu::Sampler {
    ctx.device().create_sampler(&wgpu::SamplerDescriptor {
        label: Some("volslice linear clamp"),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Nearest,
        ..Default::default()
    })
}

/// Array layers to allocate for a 2D array of `layers` layers of `w x h` that shaders view as
/// `D2Array`. wgpu's GL backend picks the GL texture target from the layer count alone (wgpu
/// issues 1574, 1614; `get_info_from_desc` in wgpu-hal's `gles/mod.rs`): one layer makes a
/// `TEXTURE_2D`, and square layers with a count divisible by 6 a cube map (array), and
/// neither can be viewed as a `D2Array` (measured on llvmpipe: axis-aligned stacks of 1 layer
/// came out up to 0.35 off the reference; a pre-integration table of 12 slab lengths, 512^2
/// entries each, read as all zeros, a black image). One spare layer, never read, avoids both;
/// other backends get exactly `layers`.
pub(crate) fn gl_safe_array_layers(ctx: &GpuContext, w: u32, h: u32, layers: u32) -> u32 {
    if ctx.info().backend != wgpu::Backend::Gl {
        return layers;
    }
    if layers == 1 || (w == h && layers % 6 == 0) {
        layers + 1
    } else {
        layers
    }
}

/// A 2D texture (an array of `layers` when more than one), one mip level, created inside an
/// error scope so that a size the device refuses is an [`Error::Gpu`] naming `label`.
pub(crate) fn texture_2d(
    ctx: &GpuContext,
    label: &'static str,
    (width, height, layers): (u32, u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> Result<wgpu::Texture> {
    ctx.scoped(label, || {
        Ok(ctx.device().create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        }))
    })
}

/// The descriptor of a 3D texture of `dims` texels with one mip level, as every 3D texture
/// volslice makes (volumes, bricks, the atlas and its page table, skip distances).
pub(crate) fn texture_3d_descriptor(
    label: &str,
    dims: [u32; 3],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::TextureDescriptor<'_> {
    wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage,
        view_formats: &[],
    }
}

/// A uniform buffer of `size` bytes that the queue writes.
pub(crate) fn uniform_buffer(device: &wgpu::Device, label: &str, size: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A layout entry for a uniform buffer of at least `size` bytes.
pub(crate) fn uniform_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    size: usize,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(size as u64),
        },
        count: None,
    }
}

/// A layout entry for a single-sampled texture.
pub(crate) fn texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    view_dimension: wgpu::TextureViewDimension,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension,
            multisampled: false,
        },
        count: None,
    }
}

/// A layout entry for a filtering sampler in the fragment stage.
pub(crate) fn sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// Bind group 1 entries of the 3D-texture methods: the method's uniform buffer (both stages) of
/// `uniform_size` bytes at binding 0, and the volume texture and sampler that
/// `shaders/volume3d.wgsl` declares at bindings 1 and 2.
pub(crate) fn volume3d_layout_entries(uniform_size: usize) -> [wgpu::BindGroupLayoutEntry; 6] {
    [
        uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT, uniform_size),
        texture_entry(
            1,
            wgpu::ShaderStages::FRAGMENT,
            wgpu::TextureViewDimension::D3,
            wgpu::TextureSampleType::Float { filterable: true },
        ),
        sampler_entry(2),
        uniform_entry(
            4,
            wgpu::ShaderStages::FRAGMENT,
            std::mem::size_of::<crate::gpu::bricks::BrickUniforms>(),
        ),
        uniform_entry(
            5,
            wgpu::ShaderStages::FRAGMENT,
            std::mem::size_of::<crate::gpu::bricks::AtlasUniforms>(),
        ),
        texture_entry(
            6,
            wgpu::ShaderStages::FRAGMENT,
            wgpu::TextureViewDimension::D3,
            wgpu::TextureSampleType::Float { filterable: false },
        ),
    ]
}

/// What group 1 of a 3D-texture method binds (the layout of
/// [`volume3d_layout_entries`] plus the method's skip distances at binding 3).
pub(crate) struct Volume3dGroup<'a> {
    /// Binding 0: the method's uniforms.
    pub(crate) uniforms: &'a wgpu::Buffer,
    /// Bindings 1 and 2: the volume's (a brick's, the atlas's) texture and sampler.
    pub(crate) volume: (&'a wgpu::TextureView, &'a wgpu::Sampler),
    /// Binding 3: the skip distances.
    pub(crate) skip: &'a wgpu::TextureView,
    /// Binding 4: the brick's uniforms (`BrickUniforms`).
    pub(crate) brick: &'a wgpu::Buffer,
    /// Bindings 5 and 6: the atlas's uniforms and page table (or `NoAtlas`'s).
    pub(crate) atlas: (&'a wgpu::Buffer, &'a wgpu::TextureView),
}

/// Group 1 of a 3D-texture method's pass (the ray caster, view-aligned slicing).
pub(crate) fn volume3d_group(
    ctx: &GpuContext,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    g: Volume3dGroup<'_>,
) -> wgpu::BindGroup {
    let view = wgpu::BindingResource::TextureView;
    ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: g.uniforms.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: view(g.volume.0),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(g.volume.1),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: view(g.skip),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: g.brick.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: g.atlas.0.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: view(g.atlas.1),
            },
        ],
    })
}

/// A 3D `R8Uint` texture of `dims` texels for a brick grid's skip distances (one per brick,
/// x fastest): what the ray caster and view-aligned slicing leap by. wgpu zero-initialises it
/// (distance 0 everywhere: occupied, no leap) until [`write_3d`] fills it.
pub(crate) fn occupancy_texture(ctx: &GpuContext, label: &str, dims: [u32; 3]) -> wgpu::Texture {
    ctx.device().create_texture(&texture_3d_descriptor(
        label,
        dims,
        wgpu::TextureFormat::R8Uint,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    ))
}

/// Writes `bytes` (one per texel, x fastest) into the `R8Uint` 3D texture of `dims`.
pub(crate) fn write_3d(ctx: &GpuContext, texture: &wgpu::Texture, bytes: &[u8], dims: [u32; 3]) {
    ctx.queue().write_texture(
        texture.as_image_copy(),
        bytes,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(dims[0]),
            rows_per_image: Some(dims[1]),
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// A render pass into one colour target, `load`ed (cleared or kept) and stored: the only kind
/// of pass volslice records.
pub(crate) fn color_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Clears `view` and draws `instances` full-screen triangles (three vertices each, generated in
/// the vertex shader) with bind group 1 (group 0, the common prelude's, unused and left out of
/// the pipeline layout): the fill-rate baseline's and the ladder's draw.
#[cfg(feature = "measure")]
pub(crate) fn draw_fullscreen(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    pipeline: &wgpu::RenderPipeline,
    group: &wgpu::BindGroup,
    instances: u32,
) {
    let mut pass = color_pass(
        encoder,
        label,
        view,
        wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
    );
    pass.set_pipeline(pipeline);
    pass.set_bind_group(1, group, &[]);
    pass.draw(0..3, 0..instances);
}
