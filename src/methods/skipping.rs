//! What the slicers draw of each slice: empty-space skipping and the drawing units of occlusion
//! culling, on the CPU (the stencil and the occlusion passes are [`crate::gpu::composite`]'s).
//!
//! **Skipping.** The volume's bricks ([`BrickGrid`], the ray caster's, with its apron) are
//! classified by the transfer function ([`BrickGrid::occupancy`], exact for the lookup table's
//! interpolation); the occupied ones are merged into disjoint boxes ([`occupied_boxes`]).
//! A slicer draws, for each *unit* (one slice, or one pass of several slices), the back faces
//! of the boxes that unit's slices cross ([`UnitBoxes`]). A pixel whose ray crosses no such box
//! inside the unit samples only bricks the transfer function maps to zero opacity there, so
//! leaving it out changes nothing. Boxes of one unit may overlap on the screen; a stencil test
//! lets each pixel through once per unit, and the fragment recomputes everything from its
//! pixel's ray (or its slice plane), so which box covered it does not matter: the samples,
//! slab lengths and compositing order are those of the whole box.
//!
//! **Culling** with skipping off draws the whole volume as one box ([`whole_box`]) through the
//! same units.

use std::ops::Range;
use std::sync::{Arc, Weak};

use glam::DVec3;

use crate::error::Result;
use crate::gpu::occupancy::BrickGrid;
use crate::gpu::VolumeFormat;
use crate::scene::transfer::TfVersion;
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// Brick edge (voxels) of the slicers' skipping when the options leave it open, the ray
/// caster's. Measured on lavapipe (CT phantom 256^3, 512x512, 0.5 voxel, skipping and culling
/// on): bone only, view-aligned 145 / 189 / 299 ms and axis-aligned 80 / 111 / 219 ms at
/// 8 / 16 / 32 voxel bricks; the whole CT, view 246 / 298 / 378, axis 274 / 254 / 342.
pub const DEFAULT_SLICER_BRICK: u32 = 8;

/// An axis-aligned box in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldBox {
    /// Smallest corner.
    pub lo: DVec3,
    /// Largest corner.
    pub hi: DVec3,
}

/// How far every box is pushed outward, in voxels. Rasterisers snap vertices to 1/256 pixel,
/// and a box's edges (on the volume's faces too) are not the slice's own: without a margin a
/// pixel whose ray meets a slice right at a box's edge could fall out of every box. Half a
/// voxel keeps such samples covered, and a sample within half a voxel of an empty brick reads
/// only that brick's range, so the margin costs a few fragments and changes no pixel.
const BOX_MARGIN_VOXELS: f64 = 0.5;

/// The volume's whole box (with the margin).
pub fn whole_box(volume: &Volume) -> WorldBox {
    let m = volume.spacing() * BOX_MARGIN_VOXELS;
    WorldBox {
        lo: volume.box_min() - m,
        hi: volume.box_max() + m,
    }
}

/// The occupied bricks (`occupancy[i] != 0`, x fastest, as [`BrickGrid::occupancy`] returns
/// them) merged into disjoint boxes, greedily: a run along x, grown along y while the whole
/// run is occupied, then along z while the whole rectangle is. Each box spans its bricks'
/// voxels edge to edge (a brick's range holds every sample within half a voxel of them),
/// pushed out by half a voxel (`BOX_MARGIN_VOXELS`): neighbouring boxes overlap by that much.
pub fn occupied_boxes(grid: &BrickGrid, occupancy: &[u8], volume: &Volume) -> Vec<WorldBox> {
    let [bx, by, bz] = grid.dims().map(|d| d as usize);
    let brick = f64::from(grid.brick_size());
    let dims = volume.dims().map(f64::from);
    let (lo, spacing) = (volume.box_min(), volume.spacing());
    debug_assert_eq!(occupancy.len(), bx * by * bz);
    let mut free: Vec<bool> = occupancy.iter().map(|&o| o != 0).collect();
    let idx = |x: usize, y: usize, z: usize| x + bx * (y + by * z);
    let edge = |b: usize, axis: usize| (b as f64 * brick).min(dims[axis]);
    let mut boxes = Vec::new();
    for z in 0..bz {
        for y in 0..by {
            for x in 0..bx {
                if !free[idx(x, y, z)] {
                    continue;
                }
                let mut x1 = x + 1;
                while x1 < bx && free[idx(x1, y, z)] {
                    x1 += 1;
                }
                let mut y1 = y + 1;
                while y1 < by && (x..x1).all(|i| free[idx(i, y1, z)]) {
                    y1 += 1;
                }
                let mut z1 = z + 1;
                while z1 < bz && (y..y1).all(|j| (x..x1).all(|i| free[idx(i, j, z1)])) {
                    z1 += 1;
                }
                for k in z..z1 {
                    for j in y..y1 {
                        for i in x..x1 {
                            free[idx(i, j, k)] = false;
                        }
                    }
                }
                let v0 = DVec3::new(edge(x, 0), edge(y, 1), edge(z, 2));
                let v1 = DVec3::new(edge(x1, 0), edge(y1, 1), edge(z1, 2));
                boxes.push(WorldBox {
                    lo: lo + (v0 - BOX_MARGIN_VOXELS) * spacing,
                    hi: lo + (v1 + BOX_MARGIN_VOXELS) * spacing,
                });
            }
        }
    }
    boxes
}

/// What an occupancy was classified for: the transfer function, the value range, for
/// pre-integration the table's entries and the grid's apron, and the clipping planes (box
/// frame, their bits: bricks wholly cut away are empty).
type ClassifiedFor = (
    TfVersion,
    (f64, f64),
    Option<(usize, [u32; 3])>,
    Vec<u64>,
    Option<crate::scene::overlay::OverlayKey>,
);

/// The occupied boxes of a scene's volume under its transfer function: the brick grid is
/// rebuilt when the volume (or its format, or the brick size) changes, the boxes when the
/// transfer function or the value range changes.
#[derive(Debug, Default)]
pub(crate) struct OccupancyCache {
    volume: Option<(Weak<Volume>, VolumeFormat, u32)>,
    grid: Option<BrickGrid>,
    key: Option<ClassifiedFor>,
    boxes: Vec<WorldBox>,
    /// Per brick, the skip distance ([`crate::gpu::occupancy::skip_distances`]).
    distances: Vec<u8>,
    /// Incremented whenever the boxes and distances change.
    generation: u64,
    occupied: usize,
}

impl OccupancyCache {
    /// The occupied boxes of `scene` with its volume stored in `format`, in `brick`^3 bricks.
    ///
    /// With `slab` (pre-integrated classification: the table's entries and the longest slab in
    /// world units), the grid's apron reaches as far as such a slab does from its front
    /// sample's brick ([`crate::gpu::occupancy::slab_apron`]), and a brick is occupied unless
    /// the function is zero over its whole range ([`BrickGrid::occupancy_preintegrated`]).
    pub(crate) fn boxes(
        &mut self,
        scene: &Scene,
        format: VolumeFormat,
        brick: u32,
        slab: Option<(usize, f64)>,
    ) -> Result<&[WorldBox]> {
        let arc: &Arc<Volume> = scene.volume_arc();
        // Pre-integrated slabs reach past their front sample's brick: the grid's apron follows.
        let apron = slab.map_or([1; 3], |(_, length)| {
            crate::gpu::occupancy::slab_apron(length, scene.volume().spacing())
        });
        let same_volume = self.volume.as_ref().is_some_and(|(w, f, b)| {
            w.upgrade().is_some_and(|v| Arc::ptr_eq(&v, arc)) && *f == format && *b == brick
        });
        let same_apron = self.grid.as_ref().is_some_and(|g| g.apron() == apron);
        if !same_volume || !same_apron {
            self.grid = None;
            self.key = None;
            self.grid = Some(BrickGrid::with_apron(scene.volume(), format, brick, apron)?);
            self.volume = Some((Arc::downgrade(arc), format, brick));
        }
        let range = scene.volume().value_range();
        let tf = scene.transfer_function();
        let preint = slab.map(|(entries, _)| (entries, apron));
        let planes = scene.clip_planes_in_box_frame();
        let clip = crate::scene::clip::planes_key(&planes);
        let overlay = crate::scene::overlay::occupancy_key(scene);
        let fresh = self.key.as_ref().is_some_and(|(t, r, p, c, o)| {
            *t == tf.version() && *r == range && *p == preint && *c == clip && *o == overlay
        });
        if let (false, Some(grid)) = (fresh, &self.grid) {
            let mut occupancy = match preint {
                None => grid.occupancy(tf, range),
                Some((entries, _)) => grid.occupancy_preintegrated(tf, range, entries),
            };
            grid.mark_overlay(&mut occupancy, scene);
            // Bricks the clipping planes cut away hold no sample: neither drawn nor leapt into.
            grid.clear_cut_away(&mut occupancy, &planes, scene.volume());
            self.occupied = occupancy.iter().filter(|&&o| o != 0).count();
            self.boxes = occupied_boxes(grid, &occupancy, scene.volume());
            self.distances = crate::gpu::occupancy::skip_distances(&occupancy, grid.dims());
            self.generation += 1;
            self.key = Some((tf.version(), range, preint, clip, overlay));
        }
        Ok(&self.boxes)
    }

    /// The skip distance of every brick of the last classification, the grid's dimensions,
    /// and the classification's generation (changes whenever they do).
    pub(crate) fn distances(&self) -> (&[u8], [u32; 3], u64) {
        let dims = self.grid.as_ref().map_or([1, 1, 1], BrickGrid::dims);
        (&self.distances, dims, self.generation)
    }

    /// The brick grid, once a volume was classified.
    pub(crate) fn grid(&self) -> Option<&BrickGrid> {
        self.grid.as_ref()
    }

    /// Occupied bricks and all bricks of the last classification.
    pub(crate) fn occupied_bricks(&self) -> (usize, usize) {
        let total = self
            .grid
            .as_ref()
            .map_or(0, |g| g.dims().iter().map(|&d| d as usize).product());
        (self.occupied, total)
    }
}

/// One box as the vertex shaders read it (`@location(0)`, `@location(1)`): the smallest corner
/// and the unit's index, the largest corner and 0.
pub type BoxInstance = [f32; 8];

pub(crate) use crate::gpu::composite::BOX_INSTANCE_BYTES;

/// The boxes each drawing unit draws: the instances of unit `u` are
/// `instances[ranges[u][0]]` and `instances[ranges[u][1]]`.
#[derive(Clone, Debug, Default)]
pub struct UnitBoxes {
    /// Every unit's boxes, unit after unit (or shared: [`UnitBoxes::shared`]).
    pub instances: Vec<BoxInstance>,
    /// The instances of each unit, in up to two ranges.
    pub ranges: Vec<[Range<u32>; 2]>,
}

impl UnitBoxes {
    /// Buckets `(unit, box)` pairs by unit (`units` of them). With `with_previous`, every unit
    /// also draws the boxes of the unit before it: where the shader composites, a pass must
    /// rewrite every pixel the pass before it wrote (`crate::gpu::composite`).
    pub fn bucket(units: usize, pairs: &[(u32, WorldBox)], with_previous: bool) -> UnitBoxes {
        let mut counts = vec![0u32; units + 1];
        let mut add = |u: usize| {
            if u < units {
                counts[u + 1] += 1;
            }
        };
        for &(u, _) in pairs {
            add(u as usize);
            if with_previous {
                add(u as usize + 1);
            }
        }
        for u in 0..units {
            counts[u + 1] += counts[u];
        }
        let mut next = counts.clone();
        let mut instances = vec![[0f32; 8]; counts[units] as usize];
        let mut put = |u: usize, b: &WorldBox| {
            if u < units {
                let lo = b.lo.as_vec3();
                let hi = b.hi.as_vec3();
                instances[next[u] as usize] = [lo.x, lo.y, lo.z, u as f32, hi.x, hi.y, hi.z, 0.0];
                next[u] += 1;
            }
        };
        for (u, b) in pairs {
            put(*u as usize, b);
            if with_previous {
                put(*u as usize + 1, b);
            }
        }
        let ranges = (0..units)
            .map(|u| [counts[u]..counts[u + 1], 0..0])
            .collect();
        UnitBoxes { instances, ranges }
    }

    /// One-slice units of an axis-aligned frame drawing `cover`'s shared instances: slice
    /// `j` (at axis coordinate `slice_axis[j]`) draws the ranges of its interval.
    pub fn shared(cover: &AxisCover, slice_axis: &[f32]) -> UnitBoxes {
        UnitBoxes {
            instances: cover.instances.clone(),
            ranges: slice_axis.iter().map(|&x| cover.slice_ranges(x)).collect(),
        }
    }

    /// Boxes drawn over all units.
    pub fn len(&self) -> usize {
        self.instances.len()
    }

    /// Whether no unit draws anything.
    pub fn is_empty(&self) -> bool {
        self.instances.is_empty()
    }
}

/// The planes of a view-aligned frame, for [`view_aligned_units`].
#[derive(Clone, Debug)]
pub struct PlaneLattice {
    /// Unit viewing direction.
    pub forward: DVec3,
    /// The eye.
    pub eye: DVec3,
    /// Depth (along `forward` from the eye) of the lattice anchor: plane `k` lies at
    /// `anchor - (k + 0.5) * spacing`.
    pub anchor: f64,
    /// Plane spacing.
    pub spacing: f64,
    /// The planes drawn: `first..end` (higher `k` is nearer).
    pub planes: Range<u32>,
    /// Planes per unit.
    pub per_unit: u32,
    /// Units nearest first (front to back) instead of farthest first.
    pub front_to_back: bool,
}

impl PlaneLattice {
    /// The number of units.
    pub fn units(&self) -> usize {
        (self.planes.end.saturating_sub(self.planes.start)).div_ceil(self.per_unit) as usize
    }

    fn unit_of(&self, k: u32) -> u32 {
        if self.front_to_back {
            (self.planes.end - 1 - k) / self.per_unit
        } else {
            (k - self.planes.start) / self.per_unit
        }
    }
}

/// The `(unit, box)` pairs of a view-aligned frame: each box goes to every unit holding a
/// plane that crosses it (widened by one plane each side against rounding).
pub fn view_aligned_units(lattice: &PlaneLattice, boxes: &[WorldBox]) -> Vec<(u32, WorldBox)> {
    let mut pairs = Vec::with_capacity(boxes.len() * 2);
    let (first, end) = (lattice.planes.start, lattice.planes.end);
    if end <= first {
        return pairs;
    }
    for b in boxes {
        let (mut dmin, mut dmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 != 0 { b.hi.x } else { b.lo.x },
                if i & 2 != 0 { b.hi.y } else { b.lo.y },
                if i & 4 != 0 { b.hi.z } else { b.lo.z },
            );
            let d = (c - lattice.eye).dot(lattice.forward);
            dmin = dmin.min(d);
            dmax = dmax.max(d);
        }
        // depth(k) in [dmin, dmax] <=> k in [(anchor - dmax) / s - 1/2, (anchor - dmin) / s - 1/2].
        let s = lattice.spacing;
        let k_lo = ((lattice.anchor - dmax) / s - 0.5).ceil() - 1.0;
        let k_hi = ((lattice.anchor - dmin) / s - 0.5).floor() + 1.0;
        let k_lo = k_lo.max(f64::from(first));
        let k_hi = k_hi.min(f64::from(end - 1));
        // Also skips a NaN bound (a degenerate camera).
        if k_lo
            .partial_cmp(&k_hi)
            .is_none_or(|o| o == std::cmp::Ordering::Greater)
        {
            continue;
        }
        let (u0, u1) = (lattice.unit_of(k_lo as u32), lattice.unit_of(k_hi as u32));
        for u in u0.min(u1)..=u0.max(u1) {
            pairs.push((u, *b));
        }
    }
    pairs
}

/// The boxes' ranges along an axis cut it into elementary intervals; each interval lists the
/// boxes spanning it, so that a slice finds its boxes by one binary search.
#[derive(Clone, Debug)]
struct AxisIntervals {
    cuts: Vec<f64>,
    /// The indices of the boxes spanning each interval.
    boxes: Vec<Vec<u32>>,
}

impl AxisIntervals {
    fn new(axis: usize, boxes: &[WorldBox]) -> AxisIntervals {
        let mut cuts: Vec<f64> = boxes
            .iter()
            .flat_map(|b| [b.lo[axis], b.hi[axis]])
            .collect();
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        let mut lists = vec![Vec::new(); cuts.len().saturating_sub(1)];
        let at = |x: f64| cuts.partition_point(|&c| c < x);
        for (i, b) in boxes.iter().enumerate() {
            for l in &mut lists[at(b.lo[axis])..at(b.hi[axis])] {
                l.push(i as u32);
            }
        }
        AxisIntervals { cuts, boxes: lists }
    }

    /// The interval holding `x`, and the one before it where `x` is a cut.
    fn of(&self, x: f64) -> [Option<usize>; 2] {
        let k = self.cuts.partition_point(|&c| c <= x);
        let n = self.boxes.len();
        let on_cut = k > 0 && self.cuts[k - 1] == x;
        [
            k.checked_sub(1).filter(|&e| e < n),
            on_cut.then(|| k.checked_sub(2)).flatten(),
        ]
    }
}

/// The `(unit, box)` pairs of an axis-aligned frame whose slices (in drawing order) lie at
/// axis coordinates `slice_axis` along `axis`, `per_unit` consecutive slices a unit: each box,
/// clipped along the axis to the span of the unit's slices, goes to every unit with a slice
/// inside it. The drawing order need not be monotone along the axis (a perspective eye inside
/// the volume sorts the slices by distance from it, from both sides).
pub fn axis_aligned_units(
    axis: usize,
    slice_axis: &[f32],
    per_unit: u32,
    boxes: &[WorldBox],
) -> Vec<(u32, WorldBox)> {
    let per = per_unit.max(1) as usize;
    let mut pairs = Vec::with_capacity(boxes.len() * 4);
    let intervals = AxisIntervals::new(axis, boxes);
    let mut stamp = vec![usize::MAX; boxes.len()];
    for (u, run) in slice_axis.chunks(per).enumerate() {
        let (lo, hi) = run
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(f64::from(x)), b.max(f64::from(x)))
            });
        for &x in run {
            for e in intervals.of(f64::from(x)).into_iter().flatten() {
                for &i in &intervals.boxes[e] {
                    if stamp[i as usize] == u {
                        continue;
                    }
                    stamp[i as usize] = u;
                    let b = boxes[i as usize];
                    let mut clipped = b;
                    clipped.lo[axis] = lo.max(b.lo[axis]);
                    clipped.hi[axis] = hi.min(b.hi[axis]);
                    pairs.push((u as u32, clipped));
                }
            }
        }
    }
    pairs
}

/// The boxes of one-slice units of an axis-aligned frame, shared by every slice: each interval
/// of the axis intervals stores its boxes once, and the vertex shader flattens a box into the
/// plane of the slice it is drawn for (the slice is the draw's vertex range,
/// `vertex_index / 36`). A slice draws the boxes of the interval holding it, and of both
/// intervals when it lies on a cut. The instances change only with the boxes and the axis, not
/// with the view.
#[derive(Clone, Debug)]
pub struct AxisCover {
    intervals: AxisIntervals,
    /// Every interval's boxes, interval after interval.
    pub instances: Vec<BoxInstance>,
    /// The instances of each interval.
    ranges: Vec<Range<u32>>,
}

impl AxisCover {
    /// The cover of `boxes` along `axis`.
    pub fn new(axis: usize, boxes: &[WorldBox]) -> AxisCover {
        let intervals = AxisIntervals::new(axis, boxes);
        let mut instances = Vec::new();
        let mut ranges = Vec::with_capacity(intervals.boxes.len());
        for l in &intervals.boxes {
            let start = instances.len() as u32;
            instances.extend(l.iter().map(|&i| {
                let b = &boxes[i as usize];
                let (lo, hi) = (b.lo.as_vec3(), b.hi.as_vec3());
                [lo.x, lo.y, lo.z, 0.0, hi.x, hi.y, hi.z, 0.0]
            }));
            ranges.push(start..instances.len() as u32);
        }
        AxisCover {
            intervals,
            instances,
            ranges,
        }
    }

    /// The instances a slice at axis coordinate `x` draws: the interval holding it, and the
    /// one before where `x` is a cut.
    pub fn slice_ranges(&self, x: f32) -> [Range<u32>; 2] {
        self.intervals
            .of(f64::from(x))
            .map(|e| e.map_or(0..0, |e| self.ranges[e].clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_keep_every_pair_once_and_add_the_previous_unit() {
        let b = |x: f64| WorldBox {
            lo: DVec3::splat(x),
            hi: DVec3::splat(x + 1.0),
        };
        let pairs = [(2, b(0.0)), (0, b(1.0)), (2, b(2.0))];
        let u = UnitBoxes::bucket(3, &pairs, false);
        let first: Vec<_> = u.ranges.iter().map(|r| r[0].clone()).collect();
        assert_eq!(first, vec![0..1, 1..1, 1..3]);
        assert!(u.ranges.iter().all(|r| r[1].is_empty()));
        assert!(u.instances.iter().enumerate().all(|(i, inst)| {
            let unit = u.ranges.iter().position(|r| r[0].contains(&(i as u32)));
            unit == Some(inst[3] as usize)
        }));
        let p = UnitBoxes::bucket(3, &pairs, true);
        // Unit 1 draws unit 0's box relabelled; unit 2's boxes have no unit 3.
        let first: Vec<_> = p.ranges.iter().map(|r| r[0].clone()).collect();
        assert_eq!(first, vec![0..1, 1..2, 2..4]);
        assert_eq!(p.instances[1][3], 1.0);
        assert_eq!(p.instances[1][0], 1.0);
    }

    #[test]
    fn axis_units_find_the_slices_inside_each_box_in_either_order() {
        let boxes = [WorldBox {
            lo: DVec3::new(-1.0, -1.0, 0.25),
            hi: DVec3::new(1.0, 1.0, 0.75),
        }];
        // Slices at 1/16, 3/16, ...: 5/16 ..= 11/16 (slices 2..=5) lie inside the box.
        let xs: Vec<f32> = (0..10).map(|j| j as f32 * 0.125 + 0.0625).collect();
        let one = axis_aligned_units(2, &xs, 1, &boxes);
        let units: Vec<u32> = one.iter().map(|p| p.0).collect();
        assert_eq!(units, vec![2, 3, 4, 5]);
        assert!(one
            .iter()
            .all(|(u, b)| b.lo.z == b.hi.z && b.lo.z == f64::from(xs[*u as usize])));
        let rev: Vec<f32> = xs.iter().rev().copied().collect();
        let units: Vec<u32> = axis_aligned_units(2, &rev, 3, &boxes)
            .iter()
            .map(|p| p.0)
            .collect();
        // Slices 4..=7 of the reversed list are inside: units 1 and 2.
        assert_eq!(units, vec![1, 2]);
        // Sorted by distance from an eye inside the box, from both sides; a slice on the
        // box's face counts.
        let mixed = [0.0625f32, 0.9375, 0.25, 0.6875, 0.4375, 0.5625];
        let pairs = axis_aligned_units(2, &mixed, 2, &boxes);
        let units: Vec<u32> = pairs.iter().map(|p| p.0).collect();
        assert_eq!(units, vec![1, 2]);
        assert_eq!((pairs[0].1.lo.z, pairs[0].1.hi.z), (0.25, 0.6875));
    }

    #[test]
    fn a_shared_cover_gives_each_slice_the_boxes_through_its_plane() {
        let b = |z0: f64, z1: f64| WorldBox {
            lo: DVec3::new(-1.0, -1.0, z0),
            hi: DVec3::new(1.0, 1.0, z1),
        };
        let cover = AxisCover::new(2, &[b(0.0, 0.5), b(0.25, 1.0)]);
        // Intervals [0, 0.25], [0.25, 0.5], [0.5, 1]: one box, both, the second.
        let boxes = |x: f32| -> usize { cover.slice_ranges(x).iter().map(|r| r.len()).sum() };
        assert_eq!(boxes(0.125), 1);
        assert_eq!(boxes(0.375), 2);
        assert_eq!(boxes(0.75), 1);
        assert_eq!(boxes(-0.5), 0);
        assert_eq!(boxes(1.5), 0);
        // On a cut, both neighbours (a box may come twice: the stencil lets it through once).
        assert_eq!(boxes(0.25), 3);
        assert_eq!(boxes(1.0), 1);
    }

    #[test]
    fn view_units_cover_every_plane_a_box_crosses() {
        let lattice = PlaneLattice {
            forward: DVec3::new(0.0, 0.0, -1.0),
            eye: DVec3::new(0.0, 0.0, 10.0),
            anchor: 11.0,
            spacing: 0.1,
            planes: 0..20,
            per_unit: 4,
            front_to_back: false,
        };
        let b = WorldBox {
            lo: DVec3::new(-0.5, -0.5, -0.3),
            hi: DVec3::new(0.5, 0.5, -0.1),
        };
        // Depths 10.1 ..= 10.3: planes k with 11 - (k + 0.5) 0.1 in range, k = 7..=8, and a
        // plane's margin each side: k = 6..=9, units 1 and 2.
        let units: Vec<u32> = view_aligned_units(&lattice, &[b])
            .iter()
            .map(|p| p.0)
            .collect();
        assert_eq!(units, vec![1, 2]);
        let ftb = PlaneLattice {
            front_to_back: true,
            ..lattice
        };
        let units: Vec<u32> = view_aligned_units(&ftb, &[b]).iter().map(|p| p.0).collect();
        // Nearest first: plane 19 is unit 0; planes 6..=9 are units 2 and 3.
        assert_eq!(units, vec![2, 3]);
    }
}
