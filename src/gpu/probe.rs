//! The volume-format probe: how exactly this device filters each [`VolumeFormat`], measured
//! rather than assumed (llvmpipe filters 8-bit textures with 8-bit weights; a GPU may not).
//!
//! A 5x4x3 texture of pseudo-random codes (8-bit for `R8Unorm`, 16-bit for the others, the
//! float formats holding `code / 65535`) is sampled at 4096 pseudo-random positions with the
//! renderers' own sampler (trilinear, clamp-to-edge) and each sample compared with exact f64
//! trilinear interpolation of the codes. Random codes put neighbours up to the full range
//! apart, so the maximum is the worst case a sharp edge in a volume meets. The error is in
//! units of the texture's full range, which is the normalised value's range for a volume
//! whose values span the codes; [`VolumeFormat::best`] compares it with
//! [`FILTER_TOLERANCE`](super::volume_format::FILTER_TOLERANCE).

use crate::error::Result;
use crate::gpu::resources::{linear_clamp_sampler, texture_2d, texture_3d_descriptor};
use crate::gpu::{GpuContext, VolumeFormat};

/// What the probe measured for one format on one device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FormatProbe {
    /// The format.
    pub format: VolumeFormat,
    /// Largest error of a trilinear sample against exact f64 interpolation, in units of the
    /// texture's full range.
    pub max_error: f64,
    /// Root-mean-square error over the samples, same units.
    pub rms_error: f64,
}

const DIMS: [u32; 3] = [5, 4, 3];
const SIDE: u32 = 64;

/// A deterministic sequence (64-bit LCG, upper bits).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) as u32
    }
}

/// Exact trilinear interpolation of `values` (x fastest, `DIMS`) at texture coordinates `tc`,
/// clamp-to-edge, voxel centres at `(i + 0.5) / n`.
fn trilinear(values: &[f64], tc: [f32; 3]) -> f64 {
    let mut idx = [[0usize; 2]; 3];
    let mut w = [0f64; 3];
    for a in 0..3 {
        let n = f64::from(DIMS[a]);
        let p = (f64::from(tc[a]) * n - 0.5).clamp(0.0, n - 1.0);
        let i0 = p.floor();
        w[a] = p - i0;
        idx[a] = [i0 as usize, (i0 as usize + 1).min(DIMS[a] as usize - 1)];
    }
    let at =
        |x: usize, y: usize, z: usize| values[(z * DIMS[1] as usize + y) * DIMS[0] as usize + x];
    let mut out = 0.0;
    for (dz, wz) in [(0, 1.0 - w[2]), (1, w[2])] {
        for (dy, wy) in [(0, 1.0 - w[1]), (1, w[1])] {
            for (dx, wx) in [(0, 1.0 - w[0]), (1, w[0])] {
                out += wx * wy * wz * at(idx[0][dx], idx[1][dy], idx[2][dz]);
            }
        }
    }
    out
}

/// Probes every format the device can sample with filtering.
pub(crate) fn run(ctx: &GpuContext) -> Result<Vec<FormatProbe>> {
    let mut rng = Lcg(0x5eed_f0a7);
    let positions: Vec<[f32; 4]> = (0..SIDE * SIDE)
        .map(|_| {
            let mut c = || (rng.next() % (1 << 20)) as f32 / (1 << 20) as f32;
            [c(), c(), c(), 0.0]
        })
        .collect();
    let pos_tex = texture_2d(
        ctx,
        "volslice format probe positions",
        (SIDE, SIDE, 1),
        wgpu::TextureFormat::Rgba32Float,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    )?;
    ctx.queue().write_texture(
        pos_tex.as_image_copy(),
        bytemuck::cast_slice(&positions),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(SIDE * 16),
            rows_per_image: Some(SIDE),
        },
        wgpu::Extent3d {
            width: SIDE,
            height: SIDE,
            depth_or_array_layers: 1,
        },
    );
    let pos_view = pos_tex.create_view(&Default::default());
    let target = texture_2d(
        ctx,
        "volslice format probe target",
        (SIDE, SIDE, 1),
        wgpu::TextureFormat::R32Uint,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    )?;
    let target_view = target.create_view(&Default::default());
    let device = ctx.device();
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("volslice format probe"),
        entries: &[
            crate::gpu::resources::texture_entry(
                0,
                wgpu::ShaderStages::FRAGMENT,
                wgpu::TextureViewDimension::D2,
                wgpu::TextureSampleType::Float { filterable: false },
            ),
            crate::gpu::resources::texture_entry(
                1,
                wgpu::ShaderStages::FRAGMENT,
                wgpu::TextureViewDimension::D3,
                wgpu::TextureSampleType::Float { filterable: true },
            ),
            crate::gpu::resources::sampler_entry(2),
        ],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("volslice format probe"),
        bind_group_layouts: &[None, Some(&layout)],
        immediate_size: 0,
    });
    let module = crate::shaders::module(device, "format_probe.wgsl");
    let pipeline = crate::gpu::pipeline::PipelineDesc::bufferless(
        "volslice format probe",
        &pipeline_layout,
        &module,
        ("vs_probe", "fs_probe"),
        wgpu::TextureFormat::R32Uint,
    )
    .create(ctx)?;
    let sampler = linear_clamp_sampler(ctx);
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("volslice format probe readback"),
        size: u64::from(SIDE * SIDE * 4),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let texels = DIMS.iter().product::<u32>() as usize;
    let mut out = Vec::new();
    for format in VolumeFormat::ALL {
        if format.check(ctx).is_err() {
            continue;
        }
        let max = if format == VolumeFormat::R8Unorm {
            255u32
        } else {
            65535
        };
        let codes: Vec<u32> = (0..texels).map(|_| rng.next() % (max + 1)).collect();
        let values: Vec<f64> = codes
            .iter()
            .map(|&c| f64::from(c) / f64::from(max))
            .collect();
        let bytes: Vec<u8> = match format {
            VolumeFormat::R8Unorm => codes.iter().map(|&c| c as u8).collect(),
            VolumeFormat::R16Unorm => codes
                .iter()
                .flat_map(|&c| (c as u16).to_le_bytes())
                .collect(),
            VolumeFormat::R16Float => values
                .iter()
                .flat_map(|&v| half::f16::from_f64(v).to_le_bytes())
                .collect(),
            VolumeFormat::R32Float => values
                .iter()
                .flat_map(|&v| (v as f32).to_le_bytes())
                .collect(),
        };
        let tex = ctx.scoped("the volume-format probe", || {
            Ok(device.create_texture(&texture_3d_descriptor(
                "volslice format probe",
                DIMS,
                format.wgpu(),
                wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            )))
        })?;
        ctx.queue().write_texture(
            tex.as_image_copy(),
            &bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(DIMS[0] * format.bytes() as u32),
                rows_per_image: Some(DIMS[1]),
            },
            wgpu::Extent3d {
                width: DIMS[0],
                height: DIMS[1],
                depth_or_array_layers: DIMS[2],
            },
        );
        let view = tex.create_view(&Default::default());
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("volslice format probe"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&pos_view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        ctx.scoped("the volume-format probe", || {
            let mut enc = device.create_command_encoder(&Default::default());
            {
                let mut pass = crate::gpu::resources::color_pass(
                    &mut enc,
                    "volslice format probe",
                    &target_view,
                    wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                );
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(1, &group, &[]);
                pass.draw(0..3, 0..1);
            }
            enc.copy_texture_to_buffer(
                target.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(SIDE * 4),
                        rows_per_image: Some(SIDE),
                    },
                },
                wgpu::Extent3d {
                    width: SIDE,
                    height: SIDE,
                    depth_or_array_layers: 1,
                },
            );
            ctx.queue().submit([enc.finish()]);
            Ok(())
        })?;
        let got: Vec<f32> = {
            let mapped = ctx.map_read(readback.slice(..))?;
            mapped
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        };
        readback.unmap();
        let (mut max_error, mut sum) = (0f64, 0f64);
        for (p, &g) in positions.iter().zip(&got) {
            let e = (f64::from(g) - trilinear(&values, [p[0], p[1], p[2]])).abs();
            max_error = max_error.max(e);
            sum += e * e;
        }
        out.push(FormatProbe {
            format,
            max_error,
            rms_error: (sum / got.len() as f64).sqrt(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The host side of the probe: exact at the voxel centres, linear between them, clamped
    /// past the outermost centres.
    #[test]
    fn trilinear_is_exact_at_centres_and_clamps() {
        let values: Vec<f64> = (0..60).map(f64::from).collect();
        let c = |i: u32, n: u32| (i as f32 + 0.5) / n as f32;
        // The centres are f32 positions: exact to f32 rounding.
        let at = trilinear(&values, [c(2, 5), c(1, 4), c(2, 3)]);
        assert!((at - (2.0 + 5.0 + 40.0)).abs() < 1e-5, "{at}");
        assert_eq!(trilinear(&values, [0.0, 0.0, 0.0]), 0.0);
        assert_eq!(trilinear(&values, [1.0, 1.0, 1.0]), 59.0);
        let mid = trilinear(&values, [(c(0, 5) + c(1, 5)) / 2.0, c(0, 4), c(0, 3)]);
        assert!((mid - 0.5).abs() < 1e-6, "{mid}");
    }
}
