//! Offscreen render targets and their readback.

use crate::error::{Error, Result};
use crate::format::{CompositePath, FormatChoice, TargetFormat};
use crate::gpu::GpuContext;
use crate::image::Image;

/// An offscreen colour target that renderers draw into and tests read back.
///
/// Where the device cannot render into the format itself (`rgba32float` on wgpu's GL
/// backend), the texture is `rgba32uint` holding the f32 bit patterns: shaders write
/// `bitcast<vec4<u32>>` of their colour (the `_bits` fragment entry points, chosen by
/// [`fragment_entry`]) and the readback is byte for byte that of `rgba32float`.
#[derive(Debug)]
pub struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    format: TargetFormat,
    storage: wgpu::TextureFormat,
    width: u32,
    height: u32,
}

/// The texture format that holds `format` on `ctx`: the format itself where it is renderable,
/// `rgba32uint` (f32 bit patterns) for `rgba32float` where it is not.
pub fn storage_format(ctx: &GpuContext, format: TargetFormat) -> wgpu::TextureFormat {
    if format == TargetFormat::Rgba32Float && !format.renderable(ctx) {
        wgpu::TextureFormat::Rgba32Uint
    } else {
        format.wgpu()
    }
}

/// The fragment entry point `base` for a target stored as `storage`: `base` itself, or
/// `base_bits` (the same colour written as its f32 bit pattern) for `rgba32uint`.
pub fn fragment_entry(base: &'static str, storage: wgpu::TextureFormat) -> String {
    if storage == wgpu::TextureFormat::Rgba32Uint {
        format!("{base}_bits")
    } else {
        base.to_string()
    }
}

/// Bytes of the readback buffer of a `width x height` image of `bpp` bytes per pixel: rows
/// padded to wgpu's copy alignment.
pub(crate) fn readback_bytes(width: u32, height: u32, bpp: u32) -> u64 {
    let align = u64::from(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let unpadded = u64::from(width) * u64::from(bpp);
    unpadded.div_ceil(align) * align * u64::from(height)
}

impl Target {
    /// A `width x height` target in `format`.
    ///
    /// Refuses a size whose readback buffer (rows padded to 256 bytes) exceeds the device's
    /// `max_buffer_size`, before anything is rendered.
    pub fn new(ctx: &GpuContext, width: u32, height: u32, format: TargetFormat) -> Result<Target> {
        Target::with_storage(ctx, width, height, format, storage_format(ctx, format))
    }

    fn with_storage(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        format: TargetFormat,
        storage: wgpu::TextureFormat,
    ) -> Result<Target> {
        let max = ctx.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(Error::param(
                "size",
                format!("{width}x{height}: each side must be in 1..={max} on this device"),
            ));
        }
        // The image is read back through one buffer: refuse a size it cannot hold now, not
        // after the render.
        let readback = readback_bytes(width, height, format.bytes_per_pixel());
        let max_buffer = ctx.limits().max_buffer_size;
        if readback > max_buffer {
            return Err(Error::DeviceLimit {
                what: format!("reading back a {width}x{height} {} image", format.name()),
                needed: format!("a buffer of {readback} bytes"),
                allowed: format!("{max_buffer} bytes per buffer"),
            });
        }
        let texture = crate::gpu::resources::texture_2d(
            ctx,
            "volslice target",
            (width, height, 1),
            storage,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
        )?;
        let view = texture.create_view(&Default::default());
        Ok(Target {
            texture,
            view,
            format,
            storage,
            width,
            height,
        })
    }

    /// A `width x height` `rgba32float` image stored as f32 bit patterns in `rgba32uint`
    /// (renderable everywhere, never blended): the images of shader compositing.
    pub fn new_bits(ctx: &GpuContext, width: u32, height: u32) -> Result<Target> {
        Target::with_storage(
            ctx,
            width,
            height,
            TargetFormat::Rgba32Float,
            wgpu::TextureFormat::Rgba32Uint,
        )
    }

    /// The target in `slot`, (re)created when it is missing or differs in size or format:
    /// renderers keep one and reuse it across frames.
    pub fn ensure<'a>(
        slot: &'a mut Option<Target>,
        ctx: &GpuContext,
        width: u32,
        height: u32,
        format: TargetFormat,
    ) -> Result<&'a Target> {
        let stale = slot
            .as_ref()
            .is_none_or(|t| t.width != width || t.height != height || t.format != format);
        if stale {
            // Free the old one before allocating its successor.
            *slot = None;
        }
        match slot {
            Some(t) => Ok(t),
            None => Ok(slot.insert(Target::new(ctx, width, height, format)?)),
        }
    }

    /// The texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// A view of the whole texture.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// The format.
    pub fn format(&self) -> TargetFormat {
        self.format
    }

    /// The texture's own format: [`Target::format`]'s, or `rgba32uint` holding f32 bits.
    pub fn storage_format(&self) -> wgpu::TextureFormat {
        self.storage
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes the target holds on the GPU.
    pub fn memory_bytes(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height) * u64::from(self.format.bytes_per_pixel())
    }

    /// Copies the target back into an f32 image. Handles the 256-byte row alignment of
    /// buffer copies for any width. Blocks until the GPU is done: on the web, use
    /// [`Target::read_async`].
    pub fn read(&self, ctx: &GpuContext) -> Result<Image> {
        let (buffer, padded) = self.copy_out(ctx)?;
        let data = ctx.map_read(buffer.slice(..))?;
        let image = self.decode(&data, padded);
        drop(data);
        buffer.unmap();
        image
    }

    /// [`Target::read`] as a future, which is how the web reads pixels back (nothing may block
    /// there); on native it waits for the GPU as `read` does.
    pub async fn read_async(&self, ctx: &GpuContext) -> Result<Image> {
        let (buffer, padded) = self.copy_out(ctx)?;
        let data = ctx.map_read_async(buffer.slice(..)).await?;
        let image = self.decode(&data, padded);
        drop(data);
        buffer.unmap();
        image
    }

    /// Submits a copy of the target into a new mappable buffer; the buffer and its padded row
    /// length in bytes.
    fn copy_out(&self, ctx: &GpuContext) -> Result<(wgpu::Buffer, u32)> {
        let bpp = self.format.bytes_per_pixel();
        let unpadded = self.width * bpp;
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded = unpadded.div_ceil(align) * align;
        let device = ctx.device();
        ctx.settle_before_readback()?;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volslice readback"),
            size: u64::from(padded) * u64::from(self.height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        ctx.scoped("reading back the target", || {
            let mut enc = device.create_command_encoder(&Default::default());
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &self.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded),
                        rows_per_image: Some(self.height),
                    },
                },
                wgpu::Extent3d {
                    width: self.width,
                    height: self.height,
                    depth_or_array_layers: 1,
                },
            );
            ctx.queue().submit([enc.finish()]);
            Ok(())
        })?;
        Ok((buffer, padded))
    }

    /// The pixels of a buffer [`Target::copy_out`] filled, rows `padded` bytes apart.
    fn decode(&self, data: &[u8], padded: u32) -> Result<Image> {
        let unpadded = self.width * self.format.bytes_per_pixel();
        let mut pixels = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in data.chunks(padded as usize) {
            let row = &row[..unpadded as usize];
            match self.format {
                TargetFormat::Rgba8Unorm => pixels.extend(
                    row.chunks_exact(4)
                        .map(|p| [0, 1, 2, 3].map(|i| f32::from(p[i]) / 255.0)),
                ),
                TargetFormat::Rgba16Float => pixels.extend(row.chunks_exact(8).map(|p| {
                    [0, 1, 2, 3]
                        .map(|i| half::f16::from_le_bytes([p[2 * i], p[2 * i + 1]]).to_f32())
                })),
                TargetFormat::Rgba32Float => pixels.extend(row.chunks_exact(16).map(|p| {
                    [0, 1, 2, 3].map(|i| {
                        f32::from_le_bytes([p[4 * i], p[4 * i + 1], p[4 * i + 2], p[4 * i + 3]])
                    })
                })),
            }
        }
        Image::from_pixels(self.width, self.height, pixels)
            .ok_or_else(|| Error::Readback("pixel count mismatch".into()))
    }
}

/// What a device can do with each framebuffer format.
impl TargetFormat {
    /// How slices composite into this format on `ctx`: by the blending hardware where the
    /// device can blend it, else by the "over" operator in the fragment shader between two
    /// targets (only `rgba32float` lacks blending anywhere: `FLOAT32_BLENDABLE`).
    pub fn composite_path(self, ctx: &GpuContext) -> CompositePath {
        if self == TargetFormat::Rgba32Float && !ctx.has(wgpu::Features::FLOAT32_BLENDABLE) {
            CompositePath::Shader
        } else {
            CompositePath::Hardware
        }
    }

    /// Whether the blending hardware of `ctx` can composite into this format
    /// ([`CompositePath::Hardware`]).
    pub fn blendable(self, ctx: &GpuContext) -> bool {
        self.composite_path(ctx) == CompositePath::Hardware
    }

    /// Whether `ctx` can use this format as a render attachment itself; where it cannot
    /// (`rgba32float` on wgpu's GL backend), the target stores the f32 bit patterns in an
    /// `rgba32uint` texture instead (`gpu::Target::storage_format`).
    pub fn renderable(self, ctx: &GpuContext) -> bool {
        ctx.adapter()
            .get_texture_format_features(self.wgpu())
            .allowed_usages
            .contains(wgpu::TextureUsages::RENDER_ATTACHMENT)
    }
}

impl FormatChoice {
    /// The format this choice means on `ctx`.
    pub fn resolve(self, _ctx: &GpuContext) -> TargetFormat {
        match self {
            FormatChoice::Auto => TargetFormat::Rgba32Float,
            FormatChoice::Fixed(f) => f,
        }
    }
}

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

/// A bind group of the image-so-far layout reading `view`.
pub(crate) fn read_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    view: &wgpu::TextureView,
) -> wgpu::BindGroup {
    ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("volslice image so far"),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::TextureView(view),
        }],
    })
}
