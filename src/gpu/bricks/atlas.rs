//! View-aligned slicing's atlas: the bricks a frame may read packed into one 3D texture, with a
//! page table per brick.

use super::*;

/// Mirrors `struct VolumeAtlas` in `shaders/volume3d.wgsl` (layout checked by
/// `tests/rendering/shaders.rs`): where the atlas holds each brick.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct AtlasUniforms {
    /// xyz: voxels of a brick's core along each axis (the last brick may be shorter); w unused.
    pub core: [f32; 4],
    /// xyz: the last brick index along each axis (the page table's last texel); w unused.
    pub last: [f32; 4],
    /// xyz: one over the atlas texture's texels (powers of two, exact); w unused.
    pub inv_atlas: [f32; 4],
}

/// Where an atlas puts its slots: `slot` texels per brick (core plus a voxel of apron on each
/// side), a grid of them, mirrored on the bricks' own grid or packed, and its texels.
struct AtlasPlan {
    slot: [u32; 3],
    grid: [u64; 3],
    mirror: bool,
    texels: u64,
}

impl AtlasPlan {
    /// The atlas for the bricks `in_use` of `layout` on a device of `max_side` texels per
    /// side of a 3D texture.
    fn new(max_side: u32, layout: &BrickLayout, in_use: &[bool]) -> Result<AtlasPlan> {
        let top = 1u32 << (31 - max_side.max(1).leading_zeros());
        let core = layout.core;
        let slot = core.map(|c| c + 2);
        let count = in_use.iter().filter(|&&u| u).count().max(1) as u64;
        let fit = |a: usize| u64::from(top / slot[a]);
        if (0..3).any(|a| fit(a) == 0) {
            return Err(Error::DeviceLimit {
                what: "a brick's slot in the volume atlas".into(),
                needed: format!("{}x{}x{} texels", slot[0], slot[1], slot[2]),
                allowed: format!("max_texture_dimension_3d = {max_side}"),
            });
        }
        // Packed: the slot grid whose power-of-two atlas is smallest. Mirrored: with every
        // brick in use and the grid of bricks fitting as a grid of slots, each brick in the
        // slot of its own index, so that a slot lies near its brick's place in the volume and
        // the atlas's coordinates round about as the volume's would.
        let counts = layout.counts();
        let all = in_use.iter().all(|&u| u);
        let texels_of = |grid: [u64; 3]| -> u64 {
            (0..3)
                .map(|a| (grid[a] * u64::from(slot[a])).next_power_of_two())
                .product()
        };
        let mut best: Option<([u64; 3], u64)> = None;
        for ax in 1..=fit(0).min(count) {
            for ay in 1..=fit(1).min(count.div_ceil(ax)) {
                let az = count.div_ceil(ax * ay);
                if az > fit(2) {
                    continue;
                }
                let grid = [ax, ay, az];
                let texels = texels_of(grid);
                if best.is_none_or(|(_, t)| texels < t) {
                    best = Some((grid, texels));
                }
            }
        }
        // Mirrored where it costs at most twice the packed atlas (small volumes; a large one
        // packs: 1024^3 in 128-voxel slots mirrored would take 32 GiB against 8 GiB).
        let mirror_grid = counts.map(u64::from);
        let mirror = all
            && (0..3).all(|a| mirror_grid[a] <= fit(a))
            && best.is_none_or(|(_, t)| texels_of(mirror_grid) <= 2 * t);
        if mirror {
            best = Some((mirror_grid, texels_of(mirror_grid)));
        }
        let Some((grid, texels)) = best else {
            return Err(Error::DeviceLimit {
                what: "the volume atlas".into(),
                needed: format!(
                    "{count} slots of {}x{}x{} texels",
                    slot[0], slot[1], slot[2]
                ),
                allowed: format!("max_texture_dimension_3d = {max_side} per side"),
            });
        };
        Ok(AtlasPlan {
            slot,
            grid,
            mirror,
            texels,
        })
    }
}

/// Bytes the atlas of the bricks `in_use` of `layout` takes in `format` on `ctx`'s device.
pub(crate) fn atlas_bytes(
    ctx: &crate::gpu::GpuContext,
    layout: &BrickLayout,
    in_use: &[bool],
    format: crate::gpu::VolumeFormat,
) -> Result<u64> {
    let plan = AtlasPlan::new(ctx.limits().max_texture_dimension_3d, layout, in_use)?;
    Ok(plan.texels * format.bytes())
}

/// The bricks a frame may read, packed with a one-voxel apron each into one 3D texture (the
/// atlas), and a page table with one texel per brick: where its slot starts (relative to the
/// brick, so that a volume texel position plus it is the atlas texel position), or for a
/// brick left out (no sample in it or next to it is visible) a value the transfer function
/// maps to zero opacity. Every sample finds its own brick, so the methods' sample positions,
/// order and compositing stay those of one texture.
#[derive(Debug)]
pub(crate) struct GpuAtlas {
    key: AtlasKey,
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    _page: wgpu::Texture,
    page_view: wgpu::TextureView,
    uniforms: wgpu::Buffer,
    sampler: wgpu::Sampler,
    bytes: u64,
    resident: usize,
}

/// What an atlas holds: the volume, its format, the layout and which bricks.
#[derive(Clone, Debug)]
pub(crate) struct AtlasKey {
    source: std::sync::Weak<crate::scene::volume::Volume>,
    format: crate::gpu::VolumeFormat,
    layout: BrickLayout,
    in_use: Vec<bool>,
}

impl GpuAtlas {
    /// True when it holds the bricks `in_use` of `volume` in `format` cut by `layout`.
    pub(crate) fn matches(
        &self,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: crate::gpu::VolumeFormat,
        layout: &BrickLayout,
        in_use: &[bool],
    ) -> bool {
        self.key.format == format
            && &self.key.layout == layout
            && self.key.in_use == in_use
            && std::ptr::eq(self.key.source.as_ptr(), std::sync::Arc::as_ptr(volume))
    }

    /// Packs the bricks `in_use` of `volume` (cut by `layout`, whose apron is ignored: slots
    /// have one voxel of apron) into an atlas that fits the device and `budget`; `fill[i]`
    /// is what the page table returns for a brick left out.
    pub(crate) fn new(
        ctx: &crate::gpu::GpuContext,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: crate::gpu::VolumeFormat,
        layout: BrickLayout,
        in_use: Vec<bool>,
        fill: &[f32],
        budget: Option<u64>,
    ) -> Result<GpuAtlas> {
        let AtlasPlan {
            slot,
            grid,
            mirror,
            texels,
        } = AtlasPlan::new(ctx.limits().max_texture_dimension_3d, &layout, &in_use)?;
        let core = layout.core;
        let counts = layout.counts();
        let count = in_use.iter().filter(|&&u| u).count().max(1) as u64;
        let bytes = texels * format.bytes();
        if let Some(b) = budget {
            if bytes > b {
                return Err(Error::param(
                    "gpu-memory-budget",
                    format!(
                        "the volume atlas of {count} bricks needs {}, above the budget of {}",
                        mib(bytes),
                        mib(b)
                    ),
                ));
            }
        }
        let dims = [0, 1, 2].map(|a| (grid[a] * u64::from(slot[a])).next_power_of_two() as u32);
        let texture = ctx.scoped("allocating the volume atlas", || {
            Ok(ctx
                .device()
                .create_texture(&crate::gpu::resources::texture_3d_descriptor(
                    "volslice volume atlas",
                    dims,
                    format.wgpu(),
                    wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                )))
        })?;
        let mut page = vec![[0f32; 4]; layout.len()];
        let mut data = Vec::new();
        let mut pending = 0u64;
        let mut resident = 0usize;
        for (i, b) in layout.bricks().enumerate() {
            if !in_use[i] {
                page[i] = [fill[i], 0.0, 0.0, 0.0];
                continue;
            }
            let s = resident as u64;
            let slot_index = if mirror {
                b.index.map(u64::from)
            } else {
                [
                    s % grid[0],
                    (s / grid[0]) % grid[1],
                    s / (grid[0] * grid[1]),
                ]
            };
            let at = [0, 1, 2].map(|a| slot_index[a] as u32 * slot[a]);
            let size = [0, 1, 2].map(|a| b.hi[a] - b.lo[a] + 2);
            let origin = [0, 1, 2].map(|a| i64::from(b.lo[a]) - 1);
            format.encode_box(volume, origin, size, &mut data)?;
            ctx.queue().write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d {
                        x: at[0],
                        y: at[1],
                        z: at[2],
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                &data,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(size[0] * format.bytes() as u32),
                    rows_per_image: Some(size[1]),
                },
                wgpu::Extent3d {
                    width: size[0],
                    height: size[1],
                    depth_or_array_layers: size[2],
                },
            );
            // Atlas texel of volume texel position p: p - (lo - 1) + at.
            page[i] = vec4([0, 1, 2].map(|a| at[a] as f32 - origin[a] as f32), 1.0);
            resident += 1;
            pending += data.len() as u64;
            // As GpuVolume::upload: free wgpu's staging copies every 64 MiB.
            if pending >= crate::gpu::volume::UPLOAD_SLAB_BYTES {
                ctx.queue().submit([]);
                ctx.wait()?;
                pending = 0;
            }
        }
        let page_texture =
            ctx.device()
                .create_texture(&crate::gpu::resources::texture_3d_descriptor(
                    "volslice page table",
                    counts,
                    wgpu::TextureFormat::Rgba32Float,
                    wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                ));
        ctx.queue().write_texture(
            page_texture.as_image_copy(),
            bytemuck::cast_slice(&page),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(counts[0] * 16),
                rows_per_image: Some(counts[1]),
            },
            wgpu::Extent3d {
                width: counts[0],
                height: counts[1],
                depth_or_array_layers: counts[2],
            },
        );
        ctx.queue().submit([]);
        ctx.wait()?;
        let uniforms = AtlasUniforms {
            core: [core[0] as f32, core[1] as f32, core[2] as f32, 0.0],
            last: vec4(counts.map(|c| (c - 1) as f32), 0.0),
            inv_atlas: vec4(dims.map(|d| 1.0 / d as f32), 0.0),
        };
        let buffer = crate::gpu::resources::uniform_buffer(
            ctx.device(),
            "volslice atlas",
            std::mem::size_of::<AtlasUniforms>(),
        );
        ctx.queue()
            .write_buffer(&buffer, 0, bytemuck::bytes_of(&uniforms));
        Ok(GpuAtlas {
            key: AtlasKey {
                source: std::sync::Arc::downgrade(volume),
                format,
                layout,
                in_use,
            },
            view: texture.create_view(&Default::default()),
            _texture: texture,
            page_view: page_texture.create_view(&Default::default()),
            _page: page_texture,
            uniforms: buffer,
            sampler: crate::gpu::resources::linear_clamp_sampler(ctx),
            bytes: bytes + page.len() as u64 * 16,
            resident,
        })
    }

    /// The atlas texture.
    pub(crate) fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Its trilinear, clamp-to-edge sampler.
    pub(crate) fn sampler(&self) -> &wgpu::Sampler {
        &self.sampler
    }

    /// The page table.
    pub(crate) fn page_view(&self) -> &wgpu::TextureView {
        &self.page_view
    }

    /// The [`AtlasUniforms`].
    pub(crate) fn uniforms(&self) -> &wgpu::Buffer {
        &self.uniforms
    }

    /// The layout whose bricks it holds.
    pub(crate) fn layout(&self) -> &BrickLayout {
        &self.key.layout
    }

    /// Bytes of the atlas and its page table.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.bytes
    }

    /// Bricks held.
    pub(crate) fn resident(&self) -> usize {
        self.resident
    }
}

/// Bindings 5 and 6 of a 3D-texture method's group 1 where the volume is no atlas: uniforms
/// and a one-texel page table nothing reads.
#[derive(Debug)]
pub(crate) struct NoAtlas {
    pub(crate) uniforms: wgpu::Buffer,
    _page: wgpu::Texture,
    pub(crate) page_view: wgpu::TextureView,
}

impl NoAtlas {
    pub(crate) fn new(ctx: &crate::gpu::GpuContext) -> NoAtlas {
        let uniforms = crate::gpu::resources::uniform_buffer(
            ctx.device(),
            "volslice no atlas",
            std::mem::size_of::<AtlasUniforms>(),
        );
        let page = ctx
            .device()
            .create_texture(&crate::gpu::resources::texture_3d_descriptor(
                "volslice no page table",
                [1, 1, 1],
                wgpu::TextureFormat::Rgba32Float,
                wgpu::TextureUsages::TEXTURE_BINDING,
            ));
        NoAtlas {
            uniforms,
            page_view: page.create_view(&Default::default()),
            _page: page,
        }
    }
}
