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
//! round differently (measured in `tests/rendering/bricking.rs`).
//!
//! [`BrickLayout::visibility_order`] orders the bricks front to back for every ray at once:
//! along a ray the brick index moves monotonically away from the eye's brick on each axis
//! (for parallel projection, along the direction), so the sum of those distances grows
//! strictly from brick to brick.

use glam::DVec3;

use crate::error::{Error, Result};
use crate::scene::camera::CameraFrame;
use crate::scene::volume::VoxelBox;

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
    /// The bricks' faces per axis where they are not a grid of `core` ([`BrickLayout::part`]:
    /// the faces of a sort-last part and of the volume); `None` for a grid.
    cuts: Option<Box<[Vec<u32>; 3]>>,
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
    /// Whether a split axis's texels are rounded up to a power of two (a grid's bricks, which
    /// filter bit for bit like the whole texture; a part's one brick holds its texels only).
    pow2: bool,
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
            if self.split[a] && self.pow2 {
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
/// `tests/rendering/shaders.rs`): which samples a brick's pass takes and where its texture holds them.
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
            cuts: None,
        }
    }

    /// The bricks a sort-last `part` of a volume of `dims` is drawn through as one brick: the
    /// part's core with `apron` voxels on each side, and the bricks around it up to the
    /// volume's faces (never drawn: they lie outside the part). One brick where the part is
    /// the whole volume.
    pub fn part(dims: [u32; 3], part: VoxelBox, apron: [u32; 3]) -> BrickLayout {
        if part.is_whole(dims) {
            return BrickLayout::single(dims);
        }
        let cuts: [Vec<u32>; 3] = [0, 1, 2].map(|a| {
            let mut c = vec![0, part.lo[a], part.hi[a], dims[a]];
            c.dedup();
            c
        });
        let counts = [0, 1, 2].map(|a| cuts[a].len() as u32 - 1);
        BrickLayout {
            dims,
            core: [0, 1, 2].map(|a| part.hi[a] - part.lo[a]),
            counts,
            apron: [0, 1, 2].map(|a| if counts[a] == 1 { 0 } else { apron[a] }),
            cuts: Some(Box::new(cuts)),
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
            cuts: None,
        })
    }

    /// The layout a renderer uses for a volume of `dims` voxels stored at `bytes_per_voxel`
    /// on an adapter whose 3D textures hold at most `max_side` texels per axis: one texture
    /// where the volume fits and `bricking` asks for nothing else, else bricks with `apron`
    /// voxels on each side that fit `max_side` (and, under a memory budget, of at most 128
    /// voxels, so that empty ones can be left out). A sort-last `part` without a brick size
    /// is drawn as one brick ([`BrickLayout::part`]) where that brick fits `max_side` and the
    /// budget (else through bricks, whose faces the part's must lie on).
    pub fn plan(
        dims: [u32; 3],
        apron: [u32; 3],
        max_side: u32,
        bytes_per_voxel: u64,
        bricking: &Bricking,
        part: Option<VoxelBox>,
    ) -> Result<BrickLayout> {
        bricking.check()?;
        if let (None, Some(part)) = (bricking.brick_size, part) {
            let layout = BrickLayout::part(dims, part, apron);
            // Only the part's brick is ever uploaded: the others lie outside the part.
            let drawn = layout.bricks().find(|b| (b.lo, b.hi) == (part.lo, part.hi));
            let fits = drawn.is_some_and(|b| {
                b.texels().iter().all(|&t| t <= max_side)
                    && bricking
                        .memory_budget
                        .is_none_or(|m| b.texture_bytes(bytes_per_voxel) <= m)
            });
            if fits && !layout.is_single() {
                return Ok(layout);
            }
        }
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
                    // The brick's texture side from the budget (issue 37: a budget under one
                    // 128^3 brick was refused asking for a smaller --brick-size): halved
                    // until eight bricks fit, so that bricks can stream through it, while a
                    // core remains inside the apron.
                    let budget = bricking.memory_budget.unwrap_or(u64::MAX);
                    let widest_apron = apron.iter().copied().max().unwrap_or(0);
                    let mut side = BUDGET_BRICK.min(top);
                    while side / 2 > 2 * widest_apron
                        && 8 * u64::from(side).pow(3) * bytes_per_voxel > budget
                    {
                        side /= 2;
                    }
                    side.saturating_sub(2 * apron[a]).max(1)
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
        let (lo, hi) = match &self.cuts {
            Some(cuts) => (
                [0, 1, 2].map(|a| cuts[a][index[a] as usize]),
                [0, 1, 2].map(|a| cuts[a][index[a] as usize + 1]),
            ),
            None => {
                let lo = [0, 1, 2].map(|a| index[a] * self.core[a]);
                (
                    lo,
                    [0, 1, 2].map(|a| (lo[a] + self.core[a]).min(self.dims[a])),
                )
            }
        };
        Brick {
            index,
            lo,
            hi,
            apron: self.apron,
            split: self.counts.map(|c| c > 1),
            pow2: self.cuts.is_none(),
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
                let v = (cam.eye[a] - box_min[a]) / spacing[a];
                let eb = match &self.cuts {
                    Some(cuts) => cuts[a][1..]
                        .iter()
                        .position(|&c| v < f64::from(c))
                        .unwrap_or(n as usize - 1) as u32,
                    None => (v / f64::from(self.core[a]))
                        .floor()
                        .clamp(0.0, f64::from(n - 1)) as u32,
                };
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

mod atlas;
mod frames;
mod in_use;
mod store;
mod textures;

pub use atlas::AtlasUniforms;
pub(crate) use atlas::{atlas_bytes, GpuAtlas, NoAtlas};
pub use frames::StreamStats;
pub(crate) use frames::{BrickFrames, BrickPipelines};
pub(crate) use in_use::{bricks_in_part, bricks_in_use, check_part_held};
pub(crate) use store::{StoragePlan, VolumeStore};
pub(crate) use textures::{identity_brick_buffer, GpuBricks};
