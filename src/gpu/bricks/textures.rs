//! The ray caster's bricks: each brick's own 3D texture (core and apron), uploaded as a frame
//! needs it.

use super::*;

/// One brick's texture on the GPU.
#[derive(Debug)]
struct BrickTexture {
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    bytes: u64,
}

/// The bricks of one volume on the GPU, each uploaded the first time a frame draws it (so
/// the bricks a transfer function leaves empty are never uploaded) and evicted when a memory
/// budget needs the room, with their uniforms.
#[derive(Debug)]
pub(crate) struct GpuBricks {
    source: std::sync::Weak<crate::scene::volume::Volume>,
    format: crate::gpu::VolumeFormat,
    layout: BrickLayout,
    textures: Vec<Option<BrickTexture>>,
    uniforms: Vec<wgpu::Buffer>,
    sampler: wgpu::Sampler,
}

impl GpuBricks {
    /// The bricks of `volume` in `format` as `layout` cuts it, none uploaded yet.
    pub(crate) fn new(
        ctx: &crate::gpu::GpuContext,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: crate::gpu::VolumeFormat,
        layout: BrickLayout,
    ) -> GpuBricks {
        let dims = layout.dims();
        let uniforms = layout
            .bricks()
            .map(|b| {
                let buf = crate::gpu::resources::uniform_buffer(
                    ctx.device(),
                    "volslice brick",
                    std::mem::size_of::<BrickUniforms>(),
                );
                ctx.queue()
                    .write_buffer(&buf, 0, bytemuck::bytes_of(&b.uniforms(dims)));
                buf
            })
            .collect();
        GpuBricks {
            source: std::sync::Arc::downgrade(volume),
            format,
            textures: (0..layout.len()).map(|_| None).collect(),
            layout,
            uniforms,
            sampler: crate::gpu::resources::linear_clamp_sampler(ctx),
        }
    }

    /// True when these are the bricks of `volume` in `format` as `layout` cuts it.
    pub(crate) fn matches(
        &self,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: crate::gpu::VolumeFormat,
        layout: &BrickLayout,
    ) -> bool {
        self.format == format
            && &self.layout == layout
            && std::ptr::eq(self.source.as_ptr(), std::sync::Arc::as_ptr(volume))
    }

    /// The layout.
    pub(crate) fn layout(&self) -> &BrickLayout {
        &self.layout
    }

    /// Uploads brick `i` of `volume` unless it is resident; true when it was uploaded.
    pub(crate) fn ensure(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        volume: &crate::scene::volume::Volume,
        i: usize,
    ) -> Result<bool> {
        if self.textures[i].is_some() {
            return Ok(false);
        }
        let brick = self.layout.brick(i);
        let bytes = brick.texture_bytes(self.format.bytes());
        let texels = brick.texels();
        ctx.check_3d("a brick's 3D texture", texels)?;
        let format = self.format;
        let texture = ctx.scoped("uploading a brick", || {
            Ok(ctx
                .device()
                .create_texture(&crate::gpu::resources::texture_3d_descriptor(
                    "volslice brick",
                    texels,
                    format.wgpu(),
                    wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                )))
        })?;
        let slice_bytes = u64::from(texels[0]) * u64::from(texels[1]) * format.bytes();
        let slab =
            (crate::gpu::volume::UPLOAD_SLAB_BYTES / slice_bytes).clamp(1, u64::from(texels[2]));
        let origin = brick.origin();
        crate::gpu::volume::write_slabs(
            ctx,
            &texture,
            (texels, format, slab as u32),
            "uploading a brick",
            &mut Vec::new(),
            |z, out| {
                format.encode_box(
                    volume,
                    [origin[0], origin[1], origin[2] + i64::from(z.start)],
                    [texels[0], texels[1], z.end - z.start],
                    out,
                )
            },
        )?;
        let view = texture.create_view(&Default::default());
        self.textures[i] = Some(BrickTexture {
            _texture: texture,
            view,
            bytes,
        });
        Ok(true)
    }

    /// True when brick `i` is uploaded.
    pub(crate) fn is_resident(&self, i: usize) -> bool {
        self.textures[i].is_some()
    }

    /// Bytes brick `i`'s texture takes.
    pub(crate) fn brick_bytes(&self, i: usize) -> u64 {
        self.layout.brick(i).texture_bytes(self.format.bytes())
    }

    /// Drops brick `i`'s texture (freed once no submission uses it).
    pub(crate) fn evict(&mut self, i: usize) {
        self.textures[i] = None;
    }

    /// The resident bricks.
    pub(crate) fn resident(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.textures.len()).filter(|&i| self.textures[i].is_some())
    }

    /// Brick `i`'s texture view, once uploaded.
    pub(crate) fn view(&self, i: usize) -> Option<&wgpu::TextureView> {
        self.textures[i].as_ref().map(|t| &t.view)
    }

    /// Brick `i`'s uniforms ([`BrickUniforms`]).
    pub(crate) fn uniforms(&self, i: usize) -> &wgpu::Buffer {
        &self.uniforms[i]
    }

    /// The trilinear, clamp-to-edge sampler of every brick.
    pub(crate) fn sampler(&self) -> &wgpu::Sampler {
        &self.sampler
    }

    /// Bytes of the resident bricks' textures.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.textures.iter().flatten().map(|t| t.bytes).sum()
    }
}

/// A uniform buffer holding [`BrickUniforms::zeroed_identity`](crate::gpu::bricks::BrickUniforms):
/// binding 4 of a 3D-texture method's group 1 when the volume is one texture.
pub(crate) fn identity_brick_buffer(ctx: &crate::gpu::GpuContext) -> wgpu::Buffer {
    let buf = crate::gpu::resources::uniform_buffer(
        ctx.device(),
        "volslice whole volume",
        std::mem::size_of::<crate::gpu::bricks::BrickUniforms>(),
    );
    ctx.queue().write_buffer(
        &buf,
        0,
        bytemuck::bytes_of(&crate::gpu::bricks::BrickUniforms::zeroed_identity()),
    );
    buf
}
