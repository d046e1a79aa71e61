//! Proxy geometry for view-aligned slicing, on the CPU in f64.
//!
//! Every frame the volume box is cut by planes perpendicular to the viewing direction
//! ([`CameraFrame::forward`]), `spacing` apart, farthest first. Each cut is a convex polygon of
//! 3 to 6 vertices, stored in order as a triangle fan.
//!
//! # Where the planes sit
//!
//! The planes lie on a lattice anchored at the box vertex farthest from the eye: with `d` the
//! distance along `forward` measured from the eye and `d_far` that of the farthest vertex,
//! plane `k` sits at `d_k = d_far - (k + 0.5) * spacing` and stands for the slab
//! `[d_k - spacing/2, d_k + spacing/2]`. The slabs tile the box from its back, the first one
//! starting exactly at `d_far`, and each plane samples its slab at its midpoint: the mirror of
//! the ray-sample convention (segments from the entry point, sampled at their midpoints), so a
//! view along an axis with `extent / spacing` a whole number puts the planes exactly where the
//! reference puts its samples. The lattice moves with the box, not with the eye, so zooming or
//! moving the eye along `forward` does not make the planes swim through the data. (A lattice
//! anchored at the box centre would stay put under rotations about the centre instead, but
//! would cut the back face at a phase that changes with the orientation.) The slabs at the two
//! ends of a ray are partial; the fragment shader clips each slab to the ray's part inside the
//! box (see `shaders/view_aligned.wgsl`).
//!
//! Planes nearer than the camera's near plane (and so every plane behind the eye) or farther
//! than its far plane are not emitted.
//!
//! # Robustness
//!
//! Depths within `1e-9` box diagonals of a vertex's depth count as passing through that
//! vertex, vertices closer than that are merged, polygons with fewer than 3 distinct vertices
//! or no area are dropped, and vertices are ordered by a pseudo-angle around their centroid in
//! a fixed 2-D basis of the plane, so planes through vertices or along edges and views exactly
//! along an axis or a diagonal give valid polygons and no NaN.
//!
//! # Speed
//!
//! Between two consecutive vertex depths the set of cut edges and their cyclic order do not
//! change, so the order is found once per such interval (at most 7 per frame) and every plane
//! inside it costs one multiply-add per coordinate per vertex. Nothing is allocated per slice;
//! [`ProxyGeometry::build`] reuses its buffers.
//!
//! ```
//! # fn main() -> volslice::Result<()> {
//! use glam::DVec3;
//! use volslice::methods::proxy::{ProxyGeometry, SliceSetup};
//! let setup = SliceSetup {
//!     box_min: DVec3::splat(-1.0),
//!     box_max: DVec3::splat(1.0),
//!     eye: DVec3::new(0.0, 0.0, 5.0),
//!     forward: DVec3::NEG_Z,
//!     spacing: 0.5,
//!     near: 0.01,
//!     far: 100.0,
//! };
//! let mut geo = ProxyGeometry::new();
//! geo.build(&setup)?;
//! assert_eq!(geo.slices().len(), 4);
//! assert_eq!(geo.polygon(0).len(), 4); // a square
//! # Ok(()) }
//! ```
//!
//! [`CameraFrame::forward`]: crate::scene::camera::CameraFrame::forward

use glam::DVec3;

use crate::error::{Error, Result};
use crate::scene::camera::CameraFrame;
use crate::scene::volume::Volume;

/// Relative tolerance (in box diagonals) for "a plane passes through a vertex" and for
/// merging vertices. f64 rounding in the depths is ~1e-16 diagonals; 1e-9 leaves a wide
/// margin and is far below anything visible.
pub const TOLERANCE: f64 = 1e-9;

/// Everything the proxy geometry depends on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliceSetup {
    /// Box corner with the smallest coordinates.
    pub box_min: DVec3,
    /// Box corner with the largest coordinates.
    pub box_max: DVec3,
    /// Eye position (depths are measured from it along `forward`).
    pub eye: DVec3,
    /// Viewing direction; normalised by [`ProxyGeometry::build`].
    pub forward: DVec3,
    /// Distance between planes in world units.
    pub spacing: f64,
    /// Planes nearer than this to the eye (along `forward`) are not emitted.
    pub near: f64,
    /// Planes farther than this are not emitted.
    pub far: f64,
}

/// The extent of the volume's box along the unit direction `forward`: the depth between its
/// nearest and its farthest vertex.
pub fn box_depth(volume: &Volume, forward: DVec3) -> f64 {
    (forward.abs() * volume.extent()).element_sum()
}

impl SliceSetup {
    /// The setup view-aligned slicing uses at sample distance `h`: planes `h` apart, or the
    /// box's depth along the view ([`box_depth`]) where that is smaller. Planes sit half a
    /// spacing in front of the box's farthest vertex and on from there, so a spacing beyond
    /// twice the depth would leave no plane inside the box and an empty image; at the depth,
    /// one plane cuts the box through its middle and each ray's fragment takes the ray's whole
    /// length inside the box, as the reference's single segment does when `h` exceeds the
    /// chord.
    pub fn for_sample_distance(volume: &Volume, cam: &CameraFrame, h: f64) -> SliceSetup {
        let depth = box_depth(volume, cam.forward);
        let spacing = if depth > 0.0 { h.min(depth) } else { h };
        SliceSetup::new(volume, cam, spacing)
    }

    /// The setup for a volume seen through a resolved camera.
    pub fn new(volume: &Volume, cam: &CameraFrame, spacing: f64) -> SliceSetup {
        SliceSetup {
            box_min: volume.box_min(),
            box_max: volume.box_max(),
            eye: cam.eye,
            forward: cam.forward,
            spacing,
            near: cam.near,
            far: cam.far,
        }
    }

    fn check(&self) -> Result<DVec3> {
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(Error::param(
                "sample-distance",
                format!("slice spacing {} must be finite and positive", self.spacing),
            ));
        }
        let len = self.forward.length();
        if !(len.is_finite() && len > 0.0) {
            return Err(Error::param(
                "forward",
                "view direction must be finite and nonzero",
            ));
        }
        let ok = self.box_min.is_finite()
            && self.box_max.is_finite()
            && self.box_min.cmplt(self.box_max).all();
        if !ok {
            return Err(Error::param(
                "box",
                "box corners must be finite with min < max",
            ));
        }
        if !self.eye.is_finite() || !self.near.is_finite() || self.far.is_nan() {
            return Err(Error::param("eye", "eye, near and far must be finite"));
        }
        Ok(self.forward / len)
    }
}

/// One slice: a convex polygon in `vertices[first..first + len]`, in fan order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProxySlice {
    /// Index of the polygon's first vertex in [`ProxyGeometry::vertices`].
    pub first: u32,
    /// Number of vertices, 3 to 6.
    pub len: u32,
    /// Distance of the plane from the eye along `forward`.
    pub depth: f64,
    /// Lattice index `k` of the plane (`depth = d_far - (k + 0.5) * spacing`).
    pub index: u32,
}

/// The box's vertices: bit 0 of the index picks x, bit 1 y, bit 2 z (set = max).
const EDGES: [(u8, u8); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// The most candidate points of one cut: 8 vertices + 12 edges. After merging at most 6 remain.
const MAX_CANDIDATES: usize = 20;

/// View-aligned proxy polygons for one frame, farthest first. Reuse one value across frames:
/// [`ProxyGeometry::build`] only grows its buffers.
#[derive(Clone, Debug, Default)]
pub struct ProxyGeometry {
    vertices: Vec<DVec3>,
    slices: Vec<ProxySlice>,
    spacing: f64,
    forward: DVec3,
    far_depth: f64,
}

/// Per-frame constants of the cut.
struct Frame {
    corner: [DVec3; 8],
    depth: [f64; 8],
    edge_dir: [DVec3; 12],
    edge_inv: [f64; 12],
    u: DVec3,
    w: DVec3,
    tol_d: f64,
    tol_p2: f64,
}

impl ProxyGeometry {
    /// Empty geometry.
    pub fn new() -> ProxyGeometry {
        ProxyGeometry::default()
    }

    /// Every polygon's vertices, one after another, farthest polygon first.
    pub fn vertices(&self) -> &[DVec3] {
        &self.vertices
    }

    /// The slices, farthest first.
    pub fn slices(&self) -> &[ProxySlice] {
        &self.slices
    }

    /// The vertices of slice `i` in fan order. Panics when `i` is out of range.
    pub fn polygon(&self, i: usize) -> &[DVec3] {
        let s = self.slices[i];
        &self.vertices[s.first as usize..(s.first + s.len) as usize]
    }

    /// The plane spacing of the last build.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// The unit viewing direction of the last build.
    pub fn forward(&self) -> DVec3 {
        self.forward
    }

    /// Depth (from the eye along `forward`) of the box vertex farthest from the eye, the
    /// lattice anchor of the last build.
    pub fn far_depth(&self) -> f64 {
        self.far_depth
    }

    /// Number of triangles in all fans.
    pub fn triangle_count(&self) -> usize {
        self.slices.iter().map(|s| s.len as usize - 2).sum()
    }

    /// Writes all fans as a triangle list (`(v0, vi, vi+1)`) in f32, farthest first, for a
    /// vertex buffer: xyz is the position, w the slice's lattice index
    /// ([`ProxySlice::index`]). Every edge of each polygon is first pushed outward within its
    /// plane by `grow.0 + grow.1 * depth` world units, so that rasterisation covers every pixel
    /// whose ray meets the exact polygon despite f32 rounding and sub-pixel vertex snapping
    /// (the fragment shader then decides exactly which fragments count); `(0.0, 0.0)` keeps
    /// the polygons exact. `out` is cleared first.
    pub fn write_triangles(&self, grow: (f64, f64), out: &mut Vec<[f32; 4]>) {
        out.clear();
        out.resize(3 * self.triangle_count(), [0.0; 4]);
        let f = self.forward;
        let mut moved = [DVec3::ZERO; 6];
        let mut normal = [DVec3::ZERO; 6];
        let mut at = 0;
        for s in &self.slices {
            let poly = &self.vertices[s.first as usize..(s.first + s.len) as usize];
            let n = poly.len();
            let g = grow.0 + grow.1 * s.depth;
            if g > 0.0 {
                // Polygons wind counter-clockwise about `forward`, so e x f points outward.
                for i in 0..n {
                    let j = if i + 1 == n { 0 } else { i + 1 };
                    normal[i] = (poly[j] - poly[i]).cross(f).normalize_or_zero();
                }
                let mut prev = normal[n - 1];
                for i in 0..n {
                    let next = normal[i];
                    // Offsetting both edges by g moves their corner by g (a + b) / (1 + a.b);
                    // capped at 8 g for needle-sharp corners.
                    let k = g / (1.0 + prev.dot(next)).max(0.125);
                    moved[i] = poly[i] + (prev + next) * k;
                    prev = next;
                }
            } else {
                moved[..n].copy_from_slice(poly);
            }
            let idx = s.index as f32;
            let v = |p: DVec3| [p.x as f32, p.y as f32, p.z as f32, idx];
            let v0 = v(moved[0]);
            let mut last = v(moved[1]);
            for &p in &moved[2..n] {
                let next = v(p);
                out[at] = v0;
                out[at + 1] = last;
                out[at + 2] = next;
                last = next;
                at += 3;
            }
        }
    }

    /// Cuts the box for one frame. Fails only on a malformed setup (non-positive spacing,
    /// zero view direction, an empty or non-finite box).
    pub fn build(&mut self, setup: &SliceSetup) -> Result<()> {
        let f = setup.check()?;
        self.vertices.clear();
        self.slices.clear();
        self.spacing = setup.spacing;
        self.forward = f;
        let fr = Frame::new(setup, f);
        let d_far = fr.depth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let d_min = fr.depth.iter().copied().fold(f64::INFINITY, f64::min);
        self.far_depth = d_far;
        let s = setup.spacing;
        let lower = d_min.max(setup.near);
        // k runs from the farthest plane not beyond `far` to the nearest not before `lower`.
        let k_first = ((d_far - setup.far) / s - 0.5).ceil().max(0.0);
        let k_end = ((d_far - lower + fr.tol_d) / s - 0.5).floor() + 1.0;
        // Finite by construction: the setup was checked.
        if k_end <= k_first {
            return Ok(());
        }
        // The spacing was checked against the box diagonal by FrameSpec; this bounds memory
        // for direct callers too.
        if k_end - k_first > 4.0 * f64::from(u16::MAX) {
            return Err(Error::param(
                "sample-distance",
                format!("{s} would cut the box into {} slices", k_end - k_first),
            ));
        }
        let (k_first, k_end) = (k_first as u32, k_end as u32);
        self.vertices.reserve(6 * (k_end - k_first) as usize);
        self.slices.reserve((k_end - k_first) as usize);

        let mut sorted = fr.depth;
        sorted.sort_unstable_by(f64::total_cmp);
        // The cached cut: edges in fan order, valid for depths strictly inside
        // (sorted[interval], sorted[interval + 1]).
        let mut cached_interval = usize::MAX;
        let mut cached = [0u8; 6];
        let mut cached_len = 0usize;
        let mut interval = 7usize;
        for k in k_first..k_end {
            let d = d_far - (f64::from(k) + 0.5) * s;
            while interval > 0 && sorted[interval] >= d {
                interval -= 1;
            }
            let near_vertex = (d - sorted[interval]).abs() <= fr.tol_d
                || (interval < 7 && (sorted[interval + 1] - d).abs() <= fr.tol_d);
            let first = self.vertices.len() as u32;
            if near_vertex {
                fr.cut_general(d, &mut self.vertices, None);
            } else {
                if cached_interval == interval {
                    for &e in &cached[..cached_len] {
                        self.vertices.push(fr.edge_point(e as usize, d));
                    }
                } else {
                    cached_len = fr.cut_general(d, &mut self.vertices, Some(&mut cached));
                    cached_interval = if cached_len >= 3 {
                        interval
                    } else {
                        usize::MAX
                    };
                }
            }
            let len = self.vertices.len() as u32 - first;
            if len >= 3 {
                self.slices.push(ProxySlice {
                    first,
                    len,
                    depth: d,
                    index: k,
                });
            } else {
                self.vertices.truncate(first as usize);
            }
        }
        Ok(())
    }
}

impl Frame {
    fn new(setup: &SliceSetup, f: DVec3) -> Frame {
        let (lo, hi) = (setup.box_min, setup.box_max);
        let corner: [DVec3; 8] = std::array::from_fn(|i| {
            DVec3::new(
                if i & 1 != 0 { hi.x } else { lo.x },
                if i & 2 != 0 { hi.y } else { lo.y },
                if i & 4 != 0 { hi.z } else { lo.z },
            )
        });
        let depth = corner.map(|c| (c - setup.eye).dot(f));
        let mut edge_dir = [DVec3::ZERO; 12];
        let mut edge_inv = [0.0; 12];
        for (e, &(a, b)) in EDGES.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            edge_dir[e] = corner[b] - corner[a];
            let dd = depth[b] - depth[a];
            // Only used for edges that a plane crosses strictly, where |dd| > 2 tol_d.
            edge_inv[e] = if dd != 0.0 { 1.0 / dd } else { 0.0 };
        }
        // A basis of the plane with u x w = f, from the axis least aligned with f.
        let a = f.abs();
        let axis = if a.x <= a.y && a.x <= a.z {
            DVec3::X
        } else if a.y <= a.z {
            DVec3::Y
        } else {
            DVec3::Z
        };
        let u = axis.cross(f).normalize();
        let w = f.cross(u);
        let diag = (hi - lo).length();
        let tol_p = TOLERANCE * diag;
        Frame {
            corner,
            depth,
            edge_dir,
            edge_inv,
            u,
            w,
            tol_d: TOLERANCE * diag,
            tol_p2: tol_p * tol_p,
        }
    }

    #[inline]
    fn edge_point(&self, e: usize, d: f64) -> DVec3 {
        let a = EDGES[e].0 as usize;
        self.corner[a] + self.edge_dir[e] * ((d - self.depth[a]) * self.edge_inv[e])
    }

    /// The robust cut at depth `d`: vertices within tolerance of the plane, plus strict edge
    /// crossings, merged, ordered by angle, appended to `out` (nothing when degenerate).
    /// When `ids` is given and every point is an edge crossing, the edges are written there in
    /// fan order and their count returned; otherwise returns 0.
    fn cut_general(&self, d: f64, out: &mut Vec<DVec3>, ids: Option<&mut [u8; 6]>) -> usize {
        let mut pts = [DVec3::ZERO; MAX_CANDIDATES];
        let mut id = [0u8; MAX_CANDIDATES];
        let mut n = 0;
        let rel = self.depth.map(|x| x - d);
        for (i, &r) in rel.iter().enumerate() {
            if r.abs() <= self.tol_d {
                pts[n] = self.corner[i];
                id[n] = 100 + i as u8;
                n += 1;
            }
        }
        for (e, &(a, b)) in EDGES.iter().enumerate() {
            let (ra, rb) = (rel[a as usize], rel[b as usize]);
            let crosses =
                (ra > self.tol_d && rb < -self.tol_d) || (ra < -self.tol_d && rb > self.tol_d);
            if crosses {
                pts[n] = self.edge_point(e, d);
                id[n] = e as u8;
                n += 1;
            }
        }
        // Merge coincident points, keeping the first.
        let mut m = 0;
        for i in 0..n {
            if pts[..m]
                .iter()
                .all(|q| (*q - pts[i]).length_squared() > self.tol_p2)
            {
                pts[m] = pts[i];
                id[m] = id[i];
                m += 1;
            }
        }
        if m < 3 {
            return 0;
        }
        let c = pts[..m].iter().copied().sum::<DVec3>() / m as f64;
        let mut key = [0.0f64; MAX_CANDIDATES];
        for i in 0..m {
            let r = pts[i] - c;
            key[i] = pseudo_angle(r.dot(self.u), r.dot(self.w));
        }
        // Insertion sort of at most a handful of points.
        for i in 1..m {
            let mut j = i;
            while j > 0 && key[j - 1] > key[j] {
                key.swap(j - 1, j);
                pts.swap(j - 1, j);
                id.swap(j - 1, j);
                j -= 1;
            }
        }
        // Twice the area; a sliver below tolerance (all points on one line) is no polygon.
        let mut area2 = 0.0;
        for i in 0..m {
            let (p, q) = (pts[i] - c, pts[(i + 1) % m] - c);
            area2 += p.cross(q).dot(self.u.cross(self.w));
        }
        if area2.is_nan() || area2 <= self.tol_p2.sqrt() * (pts[0] - c).length() || m > 6 {
            // m > 6 cannot happen for a box; refusing it keeps the 3..=6 promise regardless.
            return 0;
        }
        out.extend_from_slice(&pts[..m]);
        match ids {
            Some(ids) if id[..m].iter().all(|&i| i < 12) => {
                ids[..m].copy_from_slice(&id[..m]);
                m
            }
            _ => 0,
        }
    }
}

/// A monotonic stand-in for `atan2(y, x)` in `[0, 4)`, without trigonometry.
#[inline]
fn pseudo_angle(x: f64, y: f64) -> f64 {
    let s = x.abs() + y.abs();
    if s == 0.0 {
        return 0.0;
    }
    let t = y / s;
    if x >= 0.0 {
        if y >= 0.0 {
            t
        } else {
            4.0 + t
        }
    } else {
        2.0 - t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pseudo_angle_is_monotonic() {
        let mut last = -1.0;
        for i in 0..360 {
            let a = (f64::from(i) + 0.5).to_radians();
            let p = pseudo_angle(a.cos(), a.sin());
            assert!(p > last, "{i}: {p} <= {last}");
            last = p;
        }
    }
}
