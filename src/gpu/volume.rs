//! The volume on the GPU: one 3D texture ([`GpuVolume`]), uploaded slab by slab so that wgpu's
//! staging memory stays bounded, and the slot a renderer holds it by ([`VolumeSlot`], shared
//! through the context's uploads).

use crate::error::{Error, Result};
use crate::gpu::resources::{linear_clamp_sampler, texture_3d_descriptor};
use crate::gpu::GpuContext;
use crate::gpu::VolumeFormat;
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// The most encoded bytes one `write_texture` call of [`GpuVolume::new`] uploads (one z-slice
/// at least).
pub(crate) const UPLOAD_SLAB_BYTES: u64 = 64 << 20;

pub(crate) use crate::error::try_reserve;

/// `e` with the size of the volume texture that could not be allocated (wgpu's out-of-memory
/// error is a fixed text).
fn with_bytes(e: Error, dims: [u32; 3], format: VolumeFormat) -> Error {
    match e {
        Error::Gpu { during, message } => {
            let bytes = dims.iter().map(|&d| u64::from(d)).product::<u64>() * format.bytes();
            Error::Gpu {
                during,
                message: format!(
                    "{message} (a {}x{}x{} {format:?} texture of {bytes} bytes)",
                    dims[0], dims[1], dims[2]
                ),
            }
        }
        e => e,
    }
}

/// Writes the 3D `texture` of `dims` texels in `format` a slab of `slab` z-slices at a time,
/// each slab's bytes made by `encode(z range, out)` into the reused `out`, submitting and
/// waiting after each so that wgpu's staging copy of a slab is freed before the next one
/// (otherwise every slab's copy is held until the next submission).
pub(crate) fn write_slabs(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    (dims, format, slab): ([u32; 3], VolumeFormat, u32),
    during: &'static str,
    out: &mut Vec<u8>,
    mut encode: impl FnMut(std::ops::Range<u32>, &mut Vec<u8>) -> Result<()>,
) -> Result<()> {
    let row_bytes = u64::from(dims[0]) * format.bytes();
    let mut z = 0;
    while z < dims[2] {
        let z1 = (z + slab.max(1)).min(dims[2]);
        encode(z..z1, out)?;
        ctx.scoped(during, || {
            ctx.queue().write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: 0, z },
                    aspect: wgpu::TextureAspect::All,
                },
                out,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_bytes as u32),
                    rows_per_image: Some(dims[1]),
                },
                wgpu::Extent3d {
                    width: dims[0],
                    height: dims[1],
                    depth_or_array_layers: z1 - z,
                },
            );
            Ok(())
        })?;
        ctx.queue().submit([]);
        ctx.wait()?;
        z = z1;
    }
    Ok(())
}

/// The volume as a 3D texture of normalised values (`(v - lo) / (hi - lo)`), trilinear,
/// clamp-to-edge.
#[derive(Debug)]
pub struct GpuVolume {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    sampler: wgpu::Sampler,
    format: VolumeFormat,
    dims: [u32; 3],
}

impl GpuVolume {
    /// Uploads a volume. Fails with a clear error when it exceeds the device's 3D limit (checked
    /// before anything is allocated) or when memory runs out.
    ///
    /// The volume is encoded and written 64 MiB at a time (whole z-slices) through
    /// one reused buffer, so no full-size copy of it exists on the CPU.
    pub fn new(ctx: &GpuContext, volume: &Volume, format: VolumeFormat) -> Result<GpuVolume> {
        GpuVolume::upload(ctx, volume, format, UPLOAD_SLAB_BYTES)
    }

    /// [`GpuVolume::new`] with slabs of at most `slab_bytes` encoded bytes (one slice at least).
    pub(crate) fn upload(
        ctx: &GpuContext,
        volume: &Volume,
        format: VolumeFormat,
        slab_bytes: u64,
    ) -> Result<GpuVolume> {
        let dims = volume.dims();
        ctx.check_3d("the volume's 3D texture", dims)?;
        let row_bytes = u64::from(dims[0]) * format.bytes();
        let slice_bytes = row_bytes * u64::from(dims[1]);
        let slab_slices = (slab_bytes / slice_bytes).clamp(1, u64::from(dims[2])) as u32;
        let mut bytes = Vec::new();
        try_reserve(
            &mut bytes,
            slice_bytes * u64::from(slab_slices),
            "the volume's upload buffer",
        )?;
        // Tests read the texture back.
        let usage = wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_DST
            | if cfg!(test) {
                wgpu::TextureUsages::COPY_SRC
            } else {
                wgpu::TextureUsages::empty()
            };
        let texture = ctx
            .scoped("uploading the volume", || {
                Ok(ctx.device().create_texture(&texture_3d_descriptor(
                    "volslice volume",
                    dims,
                    format.wgpu(),
                    usage,
                )))
            })
            .map_err(|e| with_bytes(e, dims, format))?;
        write_slabs(
            ctx,
            &texture,
            (dims, format, slab_slices),
            "uploading the volume",
            &mut bytes,
            |z, out| format.encode_slices(volume, z, out),
        )?;
        let view = texture.create_view(&Default::default());
        let sampler = linear_clamp_sampler(ctx);
        Ok(GpuVolume {
            texture,
            view,
            sampler,
            format,
            dims,
        })
    }

    /// The texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// A 3D view of it.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// A trilinear, clamp-to-edge sampler.
    pub fn sampler(&self) -> &wgpu::Sampler {
        &self.sampler
    }

    /// The storage format.
    pub fn format(&self) -> VolumeFormat {
        self.format
    }

    /// Voxel counts.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Bytes held on the GPU.
    pub fn memory_bytes(&self) -> u64 {
        self.dims.iter().map(|&d| u64::from(d)).product::<u64>() * self.format.bytes()
    }
}

/// The GPU copy of a scene's volume that a renderer holds: re-fetched only when the scene's
/// volume (its `Arc`) or the wanted format changes, from the context's shared uploads
/// ([`GpuContext::upload_volume`]).
#[derive(Debug)]
pub(crate) struct VolumeSlot {
    source: std::sync::Weak<Volume>,
    gpu: std::sync::Arc<GpuVolume>,
}

impl VolumeSlot {
    /// Makes `slot` hold `scene`'s volume in `format`; returns true when it changed (the
    /// renderer's bind groups and derived data must follow).
    pub(crate) fn sync(
        slot: &mut Option<VolumeSlot>,
        ctx: &GpuContext,
        scene: &Scene,
        format: VolumeFormat,
    ) -> Result<bool> {
        let arc = scene.volume_arc();
        let current = slot.as_ref().is_some_and(|s| {
            s.gpu.format() == format && std::ptr::eq(s.source.as_ptr(), std::sync::Arc::as_ptr(arc))
        });
        if current {
            return Ok(false);
        }
        // Let go of the old texture before the new one is allocated.
        *slot = None;
        *slot = Some(VolumeSlot {
            source: std::sync::Arc::downgrade(arc),
            gpu: ctx.upload_volume(arc, format)?,
        });
        Ok(true)
    }

    /// The texture.
    pub(crate) fn gpu(&self) -> &GpuVolume {
        &self.gpu
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::ContextOptions;
    use crate::scene::volume::ScalarData;

    /// Issue 19, item 1: a size that cannot be allocated is an error naming the bytes, not an
    /// abort (neither call allocates: one is refused by the allocator, one by `usize`).
    #[test]
    fn absurd_allocation_is_an_error_naming_the_bytes() {
        for bytes in [1u64 << 62, u64::MAX] {
            let mut v: Vec<f32> = Vec::new();
            let err = try_reserve(&mut v, bytes, "the volume's upload buffer").unwrap_err();
            let msg = err.to_string();
            assert!(matches!(err, Error::OutOfMemory { .. }), "{err:?}");
            assert!(msg.contains(&bytes.to_string()), "{msg}");
            assert!(msg.contains("upload buffer"), "{msg}");
            assert_eq!(v.capacity(), 0);
        }
    }

    fn test_volume() -> Volume {
        let dims = [64, 3, 7];
        let n = 64 * 3 * 7;
        let data = (0..n).map(|i| ((i * 7919) % 65521) as u16).collect();
        Volume::new(dims, [1.0, 0.5, 2.0], ScalarData::U16(data)).unwrap()
    }

    /// The texture's bytes, x fastest, unpadded.
    fn read_back(ctx: &GpuContext, v: &GpuVolume) -> Vec<u8> {
        let [nx, ny, nz] = v.dims();
        let row = nx * v.format().bytes() as u32;
        let padded = row.div_ceil(256) * 256;
        let buffer = ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("test readback"),
            size: u64::from(padded * ny * nz),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            v.texture().as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(ny),
                },
            },
            wgpu::Extent3d {
                width: nx,
                height: ny,
                depth_or_array_layers: nz,
            },
        );
        ctx.queue().submit([enc.finish()]);
        let out = {
            let mapped = ctx.map_read(buffer.slice(..)).unwrap();
            mapped
                .chunks_exact(padded as usize)
                .flat_map(|r| r[..row as usize].to_vec())
                .collect()
        };
        buffer.unmap();
        out
    }

    /// Issue 19, item 1: a volume uploaded in several slabs of z-slices (one slice each, three
    /// with a short last one) holds exactly the bytes of a one-slab upload and of the full
    /// encoding, on every backend present. Issue 16: the integer formats' textures hold the
    /// data's codes (u16 in R16Unorm, u8 in R8Unorm), read back as they were written.
    #[test]
    fn slab_upload_matches_one_slab_bit_for_bit() {
        let u16_volume = test_volume();
        let u8_volume = {
            let n = 64 * 3 * 7;
            let data = (0..n).map(|i| ((i * 7919) % 256) as u8).collect();
            Volume::new([64, 3, 7], [1.0, 0.5, 2.0], ScalarData::U8(data)).unwrap()
        };
        for (name, backends) in [
            ("vulkan", wgpu::Backends::VULKAN),
            ("gl", wgpu::Backends::GL),
        ] {
            let opts = ContextOptions {
                backends: Some(backends),
                adapter_name: None,
                validation: Some(true),
            };
            let ctx = match GpuContext::new(&opts) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("SKIPPED: slab_upload_matches_one_slab_bit_for_bit: {name}: {e}");
                    continue;
                }
            };
            for format in VolumeFormat::ALL {
                if format.check(&ctx).is_err() && format != VolumeFormat::R32Float {
                    eprintln!("SKIPPED: {name} {format:?}: not on this adapter");
                    continue;
                }
                let volume = if format == VolumeFormat::R8Unorm {
                    &u8_volume
                } else {
                    &u16_volume
                };
                let full = format.encode(volume).unwrap();
                let codes: Vec<u8> = match volume.data() {
                    ScalarData::U8(d) => d.clone(),
                    ScalarData::U16(d) => d.iter().flat_map(|c| c.to_le_bytes()).collect(),
                    _ => unreachable!("the two test volumes"),
                };
                if matches!(format, VolumeFormat::R8Unorm | VolumeFormat::R16Unorm) {
                    assert_eq!(full, codes, "{format:?} holds the codes");
                }
                let slice = 64 * 3 * format.bytes();
                let one = read_back(
                    &ctx,
                    &GpuVolume::upload(&ctx, volume, format, u64::MAX).unwrap(),
                );
                assert_eq!(one, full, "{name} {format:?}: one slab");
                for slab in [1, 3 * slice] {
                    let v = GpuVolume::upload(&ctx, volume, format, slab).unwrap();
                    assert!(
                        read_back(&ctx, &v) == one,
                        "{name} {format:?}: slabs of {slab} bytes"
                    );
                }
            }
        }
    }
}
