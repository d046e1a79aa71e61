//! Which bricks of a volume a transfer function leaves visible, as every GPU method and the
//! bricking below them need it: [`BrickGrid`] (per-brick value ranges with an apron, computed
//! once per volume from the values as the texture stores them), classified against a transfer
//! function into occupancy and [`skip_distances`] (the Chebyshev distance field the ray caster
//! and view-aligned passes leap through, the slicers' boxes come from), and the aprons that
//! samples, gradients and pre-integrated slabs reach ([`brick_apron`], [`slab_apron`]).

use crate::error::{Error, Result};
use crate::gpu::{VolumeFormat, LUT_SIZE};
use crate::scene::preintegration::Classification;
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::Volume;

/// Per-brick value ranges of a volume, in the normalised units the GPU texture holds, over the
/// brick's voxels plus an apron of voxels on each side (one by default): with an apron of `a`
/// voxels along an axis, every trilinear sample whose position lies within `a - 1/2` voxels of
/// the brick reads only voxels of that range, so its value lies in `[min, max]`. Computed once
/// per volume (and apron).
#[derive(Clone, Debug)]
pub struct BrickGrid {
    brick: u32,
    apron: [u32; 3],
    dims: [u32; 3],
    min: Vec<f32>,
    max: Vec<f32>,
}

impl BrickGrid {
    /// The grid of `brick^3`-voxel bricks over `volume` as stored in `format` (so the ranges
    /// are those of the values the shader reads), with a one-voxel apron.
    pub fn new(volume: &Volume, format: VolumeFormat, brick: u32) -> Result<BrickGrid> {
        BrickGrid::with_apron(volume, format, brick, [1; 3])
    }

    /// [`BrickGrid::new`] with an apron of `apron[a]` voxels along axis `a` (at least 1).
    pub fn with_apron(
        volume: &Volume,
        format: VolumeFormat,
        brick: u32,
        apron: [u32; 3],
    ) -> Result<BrickGrid> {
        if brick == 0 {
            return Err(Error::param("skip-brick-size", "0 voxels"));
        }
        let apron = apron.map(|a| a.max(1));
        let vd = volume.dims();
        let dims = vd.map(|d| d.div_ceil(brick));
        let nx = vd[0] as usize;
        // Ranges per brick along x first (rows), then fold y and z: separable min/max keeps
        // this linear in the voxel count for any brick size.
        let span = |b: u32, axis: usize| {
            let lo = (b * brick).saturating_sub(apron[axis]);
            let hi = ((b + 1) * brick + apron[axis] - 1).min(vd[axis] - 1);
            lo as usize..=hi as usize
        };
        // The bricks whose apron-extended range along `axis` holds voxel `i`.
        let holding = |i: usize, axis: usize| {
            let a = apron[axis] as usize;
            let b = brick as usize;
            let lo = i.saturating_sub(a) / b;
            let hi = ((i + a) / b).min(dims[axis] as usize - 1);
            lo..=hi
        };
        let count = dims.iter().map(|&d| d as usize).product();
        let mut min = Vec::new();
        let mut max = Vec::new();
        for (v, fill) in [(&mut min, f32::INFINITY), (&mut max, f32::NEG_INFINITY)] {
            crate::gpu::volume::try_reserve(v, count as u64 * 4, "the ray caster's brick grid")?;
            v.resize(count, fill);
        }
        let [bx, by, _] = dims.map(|d| d as usize);
        let mut row_min = vec![0f32; bx];
        let mut row_max = vec![0f32; bx];
        // One z-slice decoded at a time: the grid never holds the volume beside the caller's.
        let mut bytes = Vec::new();
        let mut values: Vec<f32> = Vec::new();
        // Only the voxels the volume holds (all of them, or a window's): a brick with none
        // keeps an empty range and is classified transparent.
        let held = volume.held();
        let within = |axis: usize| held.lo[axis] as usize..held.hi[axis] as usize;
        for z in within(2) {
            decode_slice(format, volume, z as u32, &mut bytes, &mut values)?;
            for y in within(1) {
                let row = &values[y * nx..(y + 1) * nx];
                for b in 0..bx {
                    let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
                    let xs = span(b as u32, 0);
                    let xs = (*xs.start()).max(within(0).start)
                        ..=(*xs.end()).min(within(0).end.saturating_sub(1));
                    for &v in row.get(xs).unwrap_or(&[]) {
                        mn = mn.min(v);
                        mx = mx.max(v);
                    }
                    row_min[b] = mn;
                    row_max[b] = mx;
                }
                for bzi in holding(z, 2) {
                    if !span(bzi as u32, 2).contains(&z) {
                        continue;
                    }
                    for byi in holding(y, 1) {
                        if !span(byi as u32, 1).contains(&y) {
                            continue;
                        }
                        let base = (bzi * by + byi) * bx;
                        for b in 0..bx {
                            min[base + b] = min[base + b].min(row_min[b]);
                            max[base + b] = max[base + b].max(row_max[b]);
                        }
                    }
                }
            }
        }
        Ok(BrickGrid {
            brick,
            apron,
            dims,
            min,
            max,
        })
    }

    /// The apron in voxels along each axis.
    pub fn apron(&self) -> [u32; 3] {
        self.apron
    }

    /// Brick edge in voxels.
    pub fn brick_size(&self) -> u32 {
        self.brick
    }

    /// Bricks along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Normalised `(min, max)` of brick `(i, j, k)`, apron included.
    pub fn range(&self, i: u32, j: u32, k: u32) -> (f32, f32) {
        let idx =
            i as usize + self.dims[0] as usize * (j as usize + self.dims[1] as usize * k as usize);
        (self.min[idx], self.max[idx])
    }

    /// One byte per brick (x fastest): 0 where every sample the shader can read inside the
    /// brick has zero opacity under `tf`, 1 elsewhere. `value_range` is the volume's
    /// `(lo, hi)` in data units.
    ///
    /// The shader interpolates the transfer function from a LUT of [`LUT_SIZE`] entries, so a
    /// brick's normalised range is widened to the LUT entries whose weights can be non-zero for
    /// a value in it (for a value exactly on an entry, that entry alone) before the function is
    /// tested on it in data units ([`TransferFunction::is_transparent_on`]).
    pub fn occupancy(&self, tf: &TransferFunction, value_range: (f64, f64)) -> Vec<u8> {
        self.classify(tf, value_range, LUT_SIZE as usize, &self.min, &self.max)
    }

    /// [`BrickGrid::occupancy`] for pre-integrated classification from a table of `entries`
    /// values: a brick is empty when the function is zero over its whole range (a slab
    /// assumes every value between its two samples). The grid's apron must reach as far as
    /// a slab does from the brick of its front sample ([`slab_apron`]).
    pub fn occupancy_preintegrated(
        &self,
        tf: &TransferFunction,
        value_range: (f64, f64),
        entries: usize,
    ) -> Vec<u8> {
        self.classify(tf, value_range, entries, &self.min, &self.max)
    }

    /// One byte per brick (x fastest): 1 where some sample the shader can read inside the
    /// brick may equal one of `values` (normalised as the texture's samples: the isosurfaces),
    /// 0 where the brick's range holds none of them, so that no crossing lies inside it. The
    /// range is widened by the same relative margin as [`BrickGrid::occupancy`]'s.
    pub fn occupancy_of_values(&self, values: &[f32]) -> Vec<u8> {
        self.min
            .iter()
            .zip(&self.max)
            .map(|(&mn, &mx)| {
                if mn > mx {
                    return 0;
                }
                let lo = f64::from(mn) - 1e-5 * f64::from(mn).abs() - 1e-7;
                let hi = f64::from(mx) + 1e-5 * f64::from(mx).abs() + 1e-7;
                u8::from(values.iter().any(|&v| (lo..=hi).contains(&f64::from(v))))
            })
            .collect()
    }

    /// One byte per brick (x fastest): a bound on every sample the shader can read inside the
    /// brick, in 255ths of the normalised range, rounded outward with the same relative margin
    /// as [`BrickGrid::occupancy`]: from above (`upper`: no sample exceeds it) or from below.
    /// A maximum intensity projection that already holds a value at or above a brick's upper
    /// bound leaps the brick (a minimum one likewise below the lower bound): exact, since no
    /// sample there can change it. Bricks with no voxel held bound nothing: 0 from above, 255
    /// from below.
    pub fn value_bounds(&self, upper: bool) -> Vec<u8> {
        self.min
            .iter()
            .zip(&self.max)
            .map(|(&mn, &mx)| {
                if mn > mx {
                    return if upper { 0 } else { 255 };
                }
                let q = if upper {
                    (f64::from(mx) * 255.0 * (1.0 + 1e-5)).ceil()
                } else {
                    (f64::from(mn) * 255.0 * (1.0 - 1e-5)).floor()
                };
                q.clamp(0.0, 255.0) as u8
            })
            .collect()
    }

    /// Clears the occupancy (one byte per brick, x fastest) of every brick whose core (its own
    /// voxels' cells, box frame of `volume`) lies wholly on the cut-away side of one of
    /// `planes` (box frame): such a brick holds no sample any method takes.
    pub fn clear_cut_away(
        &self,
        occupancy: &mut [u8],
        planes: &[crate::scene::clip::ClipPlane],
        volume: &Volume,
    ) {
        if planes.is_empty() {
            return;
        }
        let s = volume.spacing();
        let (lo0, hi0) = (volume.box_min(), volume.box_max());
        let b = f64::from(self.brick);
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        for (idx, o) in occupancy.iter_mut().enumerate() {
            let ijk = glam::DVec3::new(
                (idx % nx) as f64,
                ((idx / nx) % ny) as f64,
                (idx / (nx * ny)) as f64,
            );
            let lo = lo0 + ijk * b * s;
            let hi = (lo + glam::DVec3::splat(b) * s).min(hi0);
            let (c, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
            // The least n . p over the box (its support in -n), with a margin of a thousandth
            // of a voxel against rounding.
            let kept = planes.iter().all(|p| {
                let n = p.normal();
                n.dot(c) - n.abs().dot(h) <= p.distance() + 1e-3 * s.min_element()
            });
            if !kept {
                *o = 0;
            }
        }
    }

    /// Marks occupied every brick (apron included, box frame of `scene`'s volume) over which
    /// the scene's overlay may show a label ([`crate::scene::overlay::Overlay::visible_in`]):
    /// the overlay is one medium with the volume, so a brick the transfer function leaves
    /// empty is not empty where the segmentation is visible. Nothing without an overlay.
    pub fn mark_overlay(&self, occupancy: &mut [u8], scene: &crate::Scene) {
        let (Some(o), Some(m)) = (scene.overlay(), scene.overlay_from_box()) else {
            return;
        };
        let volume = scene.volume();
        let s = volume.spacing();
        let (lo0, hi0) = (volume.box_min(), volume.box_max());
        let ov = o.volume();
        let (omin, os) = (ov.box_min(), ov.spacing());
        let b = f64::from(self.brick);
        let apron = glam::DVec3::from_array(self.apron.map(f64::from));
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        for (idx, occ) in occupancy.iter_mut().enumerate() {
            if *occ != 0 {
                continue;
            }
            let ijk = glam::DVec3::new(
                (idx % nx) as f64,
                ((idx / nx) % ny) as f64,
                (idx / (nx * ny)) as f64,
            );
            let lo = (lo0 + (ijk * b - apron) * s).max(lo0);
            let hi = (lo0 + ((ijk + 1.0) * b + apron) * s).min(hi0);
            // The brick's corners in the overlay's voxel indices; their bounding box holds
            // every point of the brick (the map is affine).
            let (mut vlo, mut vhi) = (glam::DVec3::INFINITY, glam::DVec3::NEG_INFINITY);
            for c in 0..8 {
                let p = glam::DVec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                let v = (m.transform_point3(p) - omin) / os - glam::DVec3::splat(0.5);
                vlo = vlo.min(v);
                vhi = vhi.max(v);
            }
            if o.visible_in(vlo, vhi) {
                *occ = 1;
            }
        }
    }

    fn classify(
        &self,
        tf: &TransferFunction,
        value_range: (f64, f64),
        entries: usize,
        min: &[f32],
        max: &[f32],
    ) -> Vec<u8> {
        let (lo, hi) = value_range;
        let last = (entries.max(2) - 1) as f64;
        let to_data = |i: f64| {
            if hi > lo {
                lo + (hi - lo) * i / last
            } else {
                lo
            }
        };
        min.iter()
            .zip(max)
            .map(|(&mn, &mx)| {
                if mn > mx {
                    // No voxel held (outside a window): nothing this volume draws lies there.
                    return 0;
                }
                // A filtered sample is a convex combination of the brick's texels, so it lies
                // in [mn, mx] up to a few f32 ulps of its value: a relative margin (1e-5, far
                // above f32 rounding), which keeps a brick of one value exactly at that value's
                // entries. An absolute one would widen an all-zero brick to entry 1 and, under
                // a transfer function that rises right above the minimum, never skip it.
                let i0 = (f64::from(mn) * last * (1.0 - 1e-5))
                    .floor()
                    .clamp(0.0, last);
                let i1 = (f64::from(mx) * last * (1.0 + 1e-5))
                    .ceil()
                    .clamp(0.0, last);
                u8::from(!tf.is_transparent_on(to_data(i0), to_data(i1)))
            })
            .collect()
    }

    /// What the shader's occupancy texture holds: [`skip_distances`] of
    /// [`BrickGrid::occupancy`] (0 for a brick with visible samples, else the Chebyshev
    /// distance in bricks to the nearest such brick, capped at [`MAX_SKIP_DISTANCE`]).
    pub fn skip_distances(&self, tf: &TransferFunction, value_range: (f64, f64)) -> Vec<u8> {
        skip_distances(&self.occupancy(tf, value_range), self.dims)
    }
}

/// The apron (voxels per axis) a brick grid needs for pre-integrated slabs of up to `length`
/// world units over a volume of `spacing`: a slab's back sample lies within `length / spacing`
/// voxels of its front sample's brick, and its trilinear read half a voxel farther.
pub fn slab_apron(length: f64, spacing: glam::DVec3) -> [u32; 3] {
    [0, 1, 2].map(|a| (length / spacing[a] + 0.5).ceil().clamp(1.0, 1e6) as u32)
}

/// The largest skip distance the occupancy texture holds (one byte per brick).
pub const MAX_SKIP_DISTANCE: u8 = u8::MAX;

/// Per brick of a grid of `dims` (x fastest), the Chebyshev distance in bricks to the nearest
/// brick that `occupancy` marks occupied (non-zero), capped at [`MAX_SKIP_DISTANCE`]: 0 for an
/// occupied brick, `d >= 1` for an empty one, meaning that every brick `c` of the grid with
/// `max_axis |c - b| <= d - 1` is empty, so a ray inside brick `b` may leap to the exit of
/// that cube of `2d - 1` bricks per side. Bricks outside the grid count as empty (rays end at
/// the box). A grid without occupied bricks is [`MAX_SKIP_DISTANCE`] everywhere.
///
/// Multi-source breadth-first search over the 26 neighbours: within a box of bricks the
/// 26-connected path length is exactly the Chebyshev distance (the diagonal-then-straight
/// path stays inside the box spanned by its ends), so this is exact, in `O(26 n)`.
pub fn skip_distances(occupancy: &[u8], dims: [u32; 3]) -> Vec<u8> {
    let [nx, ny, nz] = dims.map(|d| d as usize);
    assert_eq!(
        occupancy.len(),
        nx * ny * nz,
        "occupancy of {dims:?} bricks"
    );
    let mut dist = vec![MAX_SKIP_DISTANCE; occupancy.len()];
    let mut frontier: Vec<usize> = Vec::new();
    for (i, (&o, d)) in occupancy.iter().zip(dist.iter_mut()).enumerate() {
        if o != 0 {
            *d = 0;
            frontier.push(i);
        }
    }
    let mut next = Vec::new();
    for r in 1..MAX_SKIP_DISTANCE {
        if frontier.is_empty() {
            break;
        }
        next.clear();
        for &i in &frontier {
            let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
            for zz in z.saturating_sub(1)..=(z + 1).min(nz - 1) {
                for yy in y.saturating_sub(1)..=(y + 1).min(ny - 1) {
                    for xx in x.saturating_sub(1)..=(x + 1).min(nx - 1) {
                        let j = xx + nx * (yy + ny * zz);
                        if dist[j] == MAX_SKIP_DISTANCE {
                            dist[j] = r;
                            next.push(j);
                        }
                    }
                }
            }
        }
        std::mem::swap(&mut frontier, &mut next);
    }
    dist
}

/// The normalised values of z-slice `z` exactly as `format` stores them, into `values`
/// (through the encoded `bytes`; both reused from slice to slice).
fn decode_slice(
    format: VolumeFormat,
    volume: &Volume,
    z: u32,
    bytes: &mut Vec<u8>,
    values: &mut Vec<f32>,
) -> Result<()> {
    format.encode_slices(volume, z..z + 1, bytes)?;
    format.decode(volume, bytes, values);
    Ok(())
}

/// The apron (voxels per axis) bricks need for steps of `h` world units: two voxels for
/// trilinear reads and central differences around a sample in the core; with pre-integrated
/// slabs, whose back sample lies `h` beyond the front one in the core, that reach plus one
/// voxel, and half of it plus two for the gradient at the slab's midpoint.
pub fn brick_apron(classification: Classification, h: f64, spacing: glam::DVec3) -> [u32; 3] {
    [0, 1, 2].map(|a| {
        if !classification.is_preintegrated() {
            return 2;
        }
        let r = (h / spacing[a]).clamp(0.0, 1e6);
        (r.ceil() as u32 + 1).max((0.5 * r).ceil() as u32 + 2)
    })
}
