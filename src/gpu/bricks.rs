//! Volumes past one texture: the volume split into bricks, each its own 3D texture with an
//! apron, rendered one after the other in visibility order.
//!
//! Every sample a method takes keeps its place on the global lattice (the ray caster's segment
//! midpoints from the box entry, ...) and belongs to the one brick whose *core* (a half-open
//! box of voxels; the bricks at the volume's faces reach to infinity there) holds its position.
//! A brick's pass takes exactly the samples of its core, reading them from its texture: the
//! core plus an apron of voxels on each side (two for trilinear reads and central-difference
//! gradients, more for pre-integrated slabs, whose back sample lies a step away), the apron
//! past the volume's faces holding the edge voxels, as a clamp-to-edge sampler reads them.
//! Each pass continues its pixels' compositing from the image the passes before it left (front
//! to back, early termination included), so a bricked frame composites the same samples in
//! the same order as one texture would: it differs only where the brick's texture coordinates
//! round differently (measured in `tests/bricking.rs`).
//!
//! [`BrickLayout::visibility_order`] orders the bricks front to back for every ray at once:
//! along a ray the brick index moves monotonically away from the eye's brick on each axis
//! (for parallel projection, along the direction), so the sum of those distances grows
//! strictly from brick to brick.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::scene::camera::CameraFrame;

/// How a GPU method stores the volume: one 3D texture where it fits, bricks where it does not
/// (the adapter's `max_texture_dimension_3d`, or the memory budget).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Bricking {
    /// Bricks of at most this many voxels per side (their cores; the apron comes on top), even
    /// where the volume fits one texture (`--brick-size`: for tests and to measure what
    /// bricking costs). `None`: bricks only where the volume needs them.
    pub brick_size: Option<u32>,
    /// The most GPU memory the volume's textures may take, in bytes (`--gpu-memory-budget`).
    /// `None`: no budget beyond the adapter's limits (wgpu 30 does not report how much memory
    /// an adapter has). A volume over the budget is bricked, and only the bricks the transfer
    /// function leaves visible are uploaded; when those exceed it too, the ray caster and
    /// view-aligned slicing stream them through it, brick by brick, and axis-aligned
    /// slicing, which holds whole stacks, fails with an error naming both sizes.
    pub memory_budget: Option<u64>,
}

impl Bricking {
    /// Refuses a volume of `dims` voxels held as one texture of `bytes_per_voxel` over the
    /// memory budget.
    pub(crate) fn check_single(&self, dims: [u32; 3], bytes_per_voxel: u64) -> Result<()> {
        let bytes = bytes_per_voxel * dims.iter().map(|&d| u64::from(d)).product::<u64>();
        match self.memory_budget {
            Some(b) if bytes > b => Err(Error::param(
                "gpu-memory-budget",
                format!(
                    "the volume's texture needs {}, above the budget of {}",
                    mib(bytes),
                    mib(b)
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Checks the values.
    pub fn check(&self) -> Result<()> {
        if self.brick_size == Some(0) {
            return Err(Error::param("brick-size", "0 voxels; use 1 or more"));
        }
        if self.memory_budget == Some(0) {
            return Err(Error::param("gpu-memory-budget", "0 bytes"));
        }
        Ok(())
    }
}

/// Texture edge of the bricks when a memory budget alone splits a volume that fits the
/// adapter (cores of 128 less the aprons): small enough that empty bricks can be left out,
/// large enough that a frame draws few passes.
const BUDGET_BRICK: u32 = 128;

/// How a volume of `dims` voxels is split: a grid of bricks, each with a core of at most
/// `core` voxels per axis (the last one along an axis may be shorter) and `apron` voxels on
/// each side.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BrickLayout {
    dims: [u32; 3],
    core: [u32; 3],
    counts: [u32; 3],
    apron: [u32; 3],
}

/// One brick of a [`BrickLayout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Brick {
    /// Position in the grid of bricks.
    pub index: [u32; 3],
    /// First voxel of the core along each axis.
    pub lo: [u32; 3],
    /// One past the last voxel of the core.
    pub hi: [u32; 3],
    /// Voxels of apron on each side of the core (0 along an axis that is not split).
    pub apron: [u32; 3],
    split: [bool; 3],
}

impl Brick {
    /// True along an axis the layout splits (more than one brick); along the others the
    /// brick spans the volume, without apron.
    pub fn split(&self, axis: usize) -> bool {
        self.split[axis]
    }

    /// Texels of the brick's texture along each axis. Along a split axis: core plus apron on
    /// both sides, rounded up to a power of two, so that converting coordinates to the
    /// brick's rounds nothing and a brick filters bit for bit like the whole texture (the
    /// texels past the apron hold the volume's voxels there, or its edge, and are never read).
    /// Along an axis that is not split: the volume's voxels, coordinates unchanged.
    pub fn texels(&self) -> [u32; 3] {
        [0, 1, 2].map(|a| {
            let used = self.hi[a] - self.lo[a] + 2 * self.apron[a];
            if self.split[a] {
                used.next_power_of_two()
            } else {
                used
            }
        })
    }

    /// The volume voxel of the texture's first texel (negative in the apron past a face).
    pub fn origin(&self) -> [i64; 3] {
        [0, 1, 2].map(|a| i64::from(self.lo[a]) - i64::from(self.apron[a]))
    }

    /// Bytes of the brick's texture at `bytes_per_voxel`.
    pub fn texture_bytes(&self, bytes_per_voxel: u64) -> u64 {
        self.texels().iter().map(|&t| u64::from(t)).product::<u64>() * bytes_per_voxel
    }

    /// What the shaders need of it for a volume of `dims` voxels (`struct VolumeBrick` in
    /// `shaders/volume3d.wgsl`).
    pub fn uniforms(&self, dims: [u32; 3]) -> BrickUniforms {
        let mut u = BrickUniforms::zeroed_identity();
        for (a, &d) in dims.iter().enumerate() {
            let n = f64::from(d);
            let t = f64::from(self.texels()[a]);
            // The same expression for a face shared by two bricks, so that both agree bit for
            // bit on which of them a sample on it belongs to.
            let face = |v: u32| (f64::from(v) / n) as f32;
            u.core_lo[a] = if self.lo[a] == 0 {
                -1e30
            } else {
                face(self.lo[a])
            };
            u.core_hi[a] = if self.hi[a] == d {
                1e30
            } else {
                face(self.hi[a])
            };
            if self.split[a] {
                u.origin[a] = (f64::from(self.lo[a]) - f64::from(self.apron[a])) as f32;
                u.inv_texels[a] = (1.0 / t) as f32;
            }
        }
        u
    }
}

/// Mirrors `struct VolumeBrick` in `shaders/volume3d.wgsl` (layout checked by
/// `tests/shaders.rs`): which samples a brick's pass takes and where its texture holds them.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BrickUniforms {
    /// xyz: the core's first face in the volume's texture coordinates (`-1e30` at the
    /// volume's own face); w unused.
    pub core_lo: [f32; 4],
    /// xyz: the core's far face (`1e30` at the volume's face); w unused.
    pub core_hi: [f32; 4],
    /// xyz: the volume texel at the brick texture's first texel (`lo - apron`), so that
    /// volume texture coordinates `tc` are `(tc * dims - origin) * inv_texels` in the brick's.
    pub origin: [f32; 4],
    /// xyz: one over the brick texture's texels (a power of two, exact); 0 along an axis
    /// that is not split, where coordinates stay as they are.
    pub inv_texels: [f32; 4],
}

impl BrickUniforms {
    /// The whole volume as one texture: every sample, coordinates unchanged.
    pub fn zeroed_identity() -> BrickUniforms {
        BrickUniforms {
            core_lo: [-1e30, -1e30, -1e30, 0.0],
            core_hi: [1e30, 1e30, 1e30, 0.0],
            origin: [0.0; 4],
            inv_texels: [0.0; 4],
        }
    }
}

impl BrickLayout {
    /// The whole volume as one texture, without apron.
    pub fn single(dims: [u32; 3]) -> BrickLayout {
        BrickLayout {
            dims,
            core: dims,
            counts: [1; 3],
            apron: [0; 3],
        }
    }

    /// A grid of bricks with cores of at most `core` voxels per axis and `apron` voxels on
    /// each side; one brick along an axis whose core covers it.
    pub fn grid(dims: [u32; 3], core: [u32; 3], apron: [u32; 3]) -> Result<BrickLayout> {
        if core.contains(&0) || dims.contains(&0) {
            return Err(Error::param(
                "brick-size",
                format!("{core:?} voxels for a volume of {dims:?}"),
            ));
        }
        let counts = [0, 1, 2].map(|a| dims[a].div_ceil(core[a]));
        if counts == [1; 3] {
            return Ok(BrickLayout::single(dims));
        }
        // Full cores (textures of a power of two when core + 2 apron is one), the last brick
        // along an axis shorter; an axis in one brick spans the volume without apron.
        Ok(BrickLayout {
            dims,
            core: [0, 1, 2].map(|a| if counts[a] == 1 { dims[a] } else { core[a] }),
            counts,
            apron: [0, 1, 2].map(|a| if counts[a] == 1 { 0 } else { apron[a] }),
        })
    }

    /// The layout a renderer uses for a volume of `dims` voxels stored at `bytes_per_voxel`
    /// on an adapter whose 3D textures hold at most `max_side` texels per axis: one texture
    /// where the volume fits and `bricking` asks for nothing else, else bricks with `apron`
    /// voxels on each side that fit `max_side` (and, under a memory budget, of at most 128
    /// voxels, so that empty ones can be left out).
    pub fn plan(
        dims: [u32; 3],
        apron: [u32; 3],
        max_side: u32,
        bytes_per_voxel: u64,
        bricking: &Bricking,
    ) -> Result<BrickLayout> {
        bricking.check()?;
        let fits = dims.iter().all(|&d| d <= max_side);
        let whole = dims.iter().map(|&d| u64::from(d)).product::<u64>() * bytes_per_voxel;
        let over_budget = bricking.memory_budget.is_some_and(|b| whole > b);
        // Textures of split axes are powers of two (Brick::texels): the largest that fits.
        let top = 1u32 << (31 - max_side.max(1).leading_zeros());
        let largest = [0, 1, 2].map(|a| top.saturating_sub(2 * apron[a]));
        if largest.contains(&0) {
            return Err(Error::DeviceLimit {
                what: "a brick of the volume".into(),
                needed: format!("an apron of {apron:?} voxels on each side"),
                allowed: format!("max_texture_dimension_3d = {max_side}"),
            });
        }
        let core = match bricking.brick_size {
            Some(b) => {
                let core = [0, 1, 2].map(|a| {
                    if b >= dims[a] && dims[a] <= max_side {
                        dims[a]
                    } else {
                        b
                    }
                });
                for a in 0..3 {
                    let texels = (core[a] + 2 * apron[a]).next_power_of_two();
                    if core[a] < dims[a] && texels > max_side {
                        return Err(Error::DeviceLimit {
                            what: format!("--brick-size {b}"),
                            needed: format!(
                                "{texels} texels per side (the core, an apron of {} on each \
                                 side, rounded up to a power of two)",
                                apron[a]
                            ),
                            allowed: format!("max_texture_dimension_3d = {max_side}"),
                        });
                    }
                }
                core
            }
            None if fits && !over_budget => return Ok(BrickLayout::single(dims)),
            None => [0, 1, 2].map(|a| {
                let most = if over_budget {
                    BUDGET_BRICK.min(top).saturating_sub(2 * apron[a]).max(1)
                } else {
                    largest[a]
                };
                if dims[a] <= max_side && dims[a] <= most {
                    dims[a]
                } else {
                    most
                }
            }),
        };
        let layout = BrickLayout::grid(dims, core, apron)?;
        if layout.is_single() && !fits {
            return Err(Error::DeviceLimit {
                what: "the volume's 3D texture".into(),
                needed: format!("{}x{}x{}", dims[0], dims[1], dims[2]),
                allowed: format!("max_texture_dimension_3d = {max_side}"),
            });
        }
        Ok(layout)
    }

    /// True when the volume is one texture.
    pub fn is_single(&self) -> bool {
        self.counts == [1; 3]
    }

    /// Number of bricks.
    pub fn len(&self) -> usize {
        self.counts.iter().map(|&c| c as usize).product()
    }

    /// Never: a layout has at least one brick.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Bricks along each axis.
    pub fn counts(&self) -> [u32; 3] {
        self.counts
    }

    /// The apron on each side, per axis.
    pub fn apron(&self) -> [u32; 3] {
        self.apron
    }

    /// The volume's voxels.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Brick `i` (x fastest).
    pub fn brick(&self, i: usize) -> Brick {
        let [cx, cy, _] = self.counts.map(|c| c as usize);
        let index = [i % cx, (i / cx) % cy, i / (cx * cy)].map(|v| v as u32);
        let lo = [0, 1, 2].map(|a| index[a] * self.core[a]);
        let hi = [0, 1, 2].map(|a| (lo[a] + self.core[a]).min(self.dims[a]));
        Brick {
            index,
            lo,
            hi,
            apron: self.apron,
            split: self.counts.map(|c| c > 1),
        }
    }

    /// Every brick, x fastest.
    pub fn bricks(&self) -> impl Iterator<Item = Brick> + '_ {
        (0..self.len()).map(|i| self.brick(i))
    }

    /// Bytes of all bricks' textures at `bytes_per_voxel`.
    pub fn texture_bytes(&self, bytes_per_voxel: u64) -> u64 {
        self.bricks()
            .map(|b| b.texture_bytes(bytes_per_voxel))
            .sum()
    }

    /// The bricks front to back for every ray of `cam` at once, over a volume whose box
    /// starts at `box_min` with voxels of `spacing` (see the [module documentation](self)).
    pub fn visibility_order(
        &self,
        cam: &CameraFrame,
        box_min: DVec3,
        spacing: DVec3,
    ) -> Vec<usize> {
        // Per axis, each brick index's distance from the eye's brick along the rays.
        let dist: [Vec<u32>; 3] = [0, 1, 2].map(|a| {
            let n = self.counts[a];
            if cam.perspective {
                let e = (cam.eye[a] - box_min[a]) / spacing[a] / f64::from(self.core[a]);
                let eb = e.floor().clamp(0.0, f64::from(n - 1)) as u32;
                (0..n).map(|b| b.abs_diff(eb)).collect()
            } else if cam.forward[a] > 0.0 {
                (0..n).collect()
            } else if cam.forward[a] < 0.0 {
                (0..n).map(|b| n - 1 - b).collect()
            } else {
                vec![0; n as usize]
            }
        });
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by_key(|&i| {
            let b = self.brick(i).index;
            (0..3).map(|a| dist[a][b[a] as usize]).sum::<u32>()
        });
        order
    }
}

/// `[x, y, z, w]`.
fn vec4(xyz: [f32; 3], w: f32) -> [f32; 4] {
    [xyz[0], xyz[1], xyz[2], w]
}

/// Bytes as a readable size.
pub(crate) fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
}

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
    format: super::VolumeFormat,
    layout: BrickLayout,
    textures: Vec<Option<BrickTexture>>,
    uniforms: Vec<wgpu::Buffer>,
    sampler: wgpu::Sampler,
}

impl GpuBricks {
    /// The bricks of `volume` in `format` as `layout` cuts it, none uploaded yet.
    pub(crate) fn new(
        ctx: &super::GpuContext,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: super::VolumeFormat,
        layout: BrickLayout,
    ) -> GpuBricks {
        let dims = layout.dims();
        let uniforms = layout
            .bricks()
            .map(|b| {
                let buf = super::resources::uniform_buffer(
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
            sampler: super::resources::linear_clamp_sampler(ctx),
        }
    }

    /// True when these are the bricks of `volume` in `format` as `layout` cuts it.
    pub(crate) fn matches(
        &self,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: super::VolumeFormat,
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
        ctx: &super::GpuContext,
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
                .create_texture(&super::resources::texture_3d_descriptor(
                    "volslice brick",
                    texels,
                    format.wgpu(),
                    wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                )))
        })?;
        let slice_bytes = u64::from(texels[0]) * u64::from(texels[1]) * format.bytes();
        let slab = (super::volume::UPLOAD_SLAB_BYTES / slice_bytes).clamp(1, u64::from(texels[2]));
        let origin = brick.origin();
        super::volume::write_slabs(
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

/// Per brick of `layout`, whether a brick of the skip grid (`grid`, with the skip
/// `distances` of its last classification) within `reach` voxels of the brick's core holds a
/// sample the transfer function may show (distance 0): `reach` 0 for the samples of the core
/// alone, 1 to cover the central differences of shading around visible samples.
pub(crate) fn bricks_in_use(
    layout: &BrickLayout,
    grid: &crate::gpu::occupancy::BrickGrid,
    distances: &[u8],
    reach: u32,
) -> Vec<bool> {
    let e = grid.brick_size();
    let g = grid.dims();
    layout
        .bricks()
        .map(|b| {
            let range = |a: usize| {
                (b.lo[a].saturating_sub(reach) / e)..=((b.hi[a] + reach - 1) / e).min(g[a] - 1)
            };
            range(2).any(|z| {
                range(1).any(|y| {
                    range(0).any(|x| {
                        let i =
                            x as usize + g[0] as usize * (y as usize + g[1] as usize * z as usize);
                        distances.get(i).is_none_or(|&d| d == 0)
                    })
                })
            })
        })
        .collect()
}

/// Per brick of `layout`, whether it is drawn for the scene's part (every brick without one):
/// a brick whose core lies in the part is, one outside is not. Refused where the part needs
/// bricks the layout does not have (one texture, or a brick across the part's face), or where
/// a drawn brick's texture (core and apron) reaches voxels the volume does not hold.
pub(crate) fn bricks_in_part(
    layout: &BrickLayout,
    scene: &crate::scene::Scene,
) -> Result<Vec<bool>> {
    let Some(part) = scene.part() else {
        return Ok(vec![true; layout.len()]);
    };
    if layout.is_single() {
        return Err(Error::param(
            "part",
            format!(
                "drawing {part} alone needs the volume in bricks whose cores tile it: set                  Bricking::brick_size (--brick-size)"
            ),
        ));
    }
    let held = scene.volume().held();
    let dims = layout.dims();
    layout
        .bricks()
        .map(|b| {
            let core = crate::scene::volume::VoxelBox { lo: b.lo, hi: b.hi };
            if part.contains_box(&core) {
                let reach = core.grown(b.apron, dims);
                if !held.contains_box(&reach) {
                    return Err(Error::param(
                        "part",
                        format!(
                            "brick {:?} of {part} reads {reach} (its core and apron), but the                              volume holds only {held}",
                            b.index
                        ),
                    ));
                }
                Ok(true)
            } else if (0..3).any(|a| core.hi[a] <= part.lo[a] || core.lo[a] >= part.hi[a]) {
                Ok(false)
            } else {
                Err(Error::param(
                    "part",
                    format!(
                        "{part} cuts brick {:?} (voxels {:?}..{:?}): a part's faces must lie on                          the bricks' boundaries",
                        b.index, b.lo, b.hi
                    ),
                ))
            }
        })
        .collect()
}

/// Refuses a scene whose part, grown by `apron` voxels (what its samples, gradients and slabs
/// read), reaches voxels the volume does not hold.
pub(crate) fn check_part_held(scene: &crate::scene::Scene, apron: [u32; 3]) -> Result<()> {
    let Some(part) = scene.part() else {
        return Ok(());
    };
    let (held, reach) = (
        scene.volume().held(),
        part.grown(apron, scene.volume().dims()),
    );
    if held.contains_box(&reach) {
        return Ok(());
    }
    Err(Error::param(
        "part",
        format!("{part} reads {reach} (an apron of {apron:?}), but the volume holds only {held}"),
    ))
}

/// Mirrors `struct VolumeAtlas` in `shaders/volume3d.wgsl` (layout checked by
/// `tests/shaders.rs`): where the atlas holds each brick.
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
    ctx: &super::GpuContext,
    layout: &BrickLayout,
    in_use: &[bool],
    format: super::VolumeFormat,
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
    format: super::VolumeFormat,
    layout: BrickLayout,
    in_use: Vec<bool>,
}

impl GpuAtlas {
    /// True when it holds the bricks `in_use` of `volume` in `format` cut by `layout`.
    pub(crate) fn matches(
        &self,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: super::VolumeFormat,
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
        ctx: &super::GpuContext,
        volume: &std::sync::Arc<crate::scene::volume::Volume>,
        format: super::VolumeFormat,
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
                .create_texture(&super::resources::texture_3d_descriptor(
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
            if pending >= super::volume::UPLOAD_SLAB_BYTES {
                ctx.queue().submit([]);
                ctx.wait()?;
                pending = 0;
            }
        }
        let page_texture = ctx
            .device()
            .create_texture(&super::resources::texture_3d_descriptor(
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
        let buffer = super::resources::uniform_buffer(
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
            sampler: super::resources::linear_clamp_sampler(ctx),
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
    pub(crate) fn new(ctx: &super::GpuContext) -> NoAtlas {
        let uniforms = super::resources::uniform_buffer(
            ctx.device(),
            "volslice no atlas",
            std::mem::size_of::<AtlasUniforms>(),
        );
        let page = ctx
            .device()
            .create_texture(&super::resources::texture_3d_descriptor(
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
    images: [super::Target; 2],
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
                    .map(super::Target::memory_bytes)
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
        ctx: &super::GpuContext,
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
            drop(super::resources::color_pass(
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
                drop(super::resources::color_pass(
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
            let mut pass = super::resources::color_pass(encoder, "volslice brick", target, load);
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
        ctx: &super::GpuContext,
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
            vertices.extend(super::composite::footprint_of_box(
                cam,
                corner(brick.lo),
                corner(brick.hi),
            ));
            self.ranges.push(start..vertices.len() as u32);
        }
        super::composite::write_vertices(
            ctx,
            &mut self.footprints,
            "volslice brick footprints",
            bytemuck::cast_slice(&vertices),
        );
    }

    /// The ping-pong images of a `size` frame.
    fn sync_carry(
        &mut self,
        ctx: &super::GpuContext,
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
            super::Target::new_bits(ctx, width, height)?,
            super::Target::new_bits(ctx, width, height)?,
        ];
        let reads = [0, 1].map(|i| super::composite::read_group(ctx, layout, images[i].view()));
        self.carry = Some(Carry { images, reads });
        Ok(())
    }
}

/// A uniform buffer holding [`BrickUniforms::zeroed_identity`](crate::gpu::bricks::BrickUniforms):
/// binding 4 of a 3D-texture method's group 1 when the volume is one texture.
pub(crate) fn identity_brick_buffer(ctx: &super::GpuContext) -> wgpu::Buffer {
    let buf = super::resources::uniform_buffer(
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
