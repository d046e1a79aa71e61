//! The box's footprint on the screen: what every pass of several slices rasterises.

use super::*;

/// How far the footprint polygon is pushed outward, in pixels: rasterisers snap vertices to
/// 1/256 pixel, so half a pixel covers every pixel whose ray meets the box. Fragments of the
/// margin find no slice inside the box and add nothing.
const FOOTPRINT_GROW_PX: f64 = 0.5;

/// The box's footprint on the screen as a triangle list in NDC (x right, y up): the convex
/// hull of its eight projected corners, pushed outward by half a pixel. Where a corner lies
/// before the near plane (a camera inside or close to the box under perspective) it is the
/// full-screen triangle instead.
pub fn footprint(cam: &CameraFrame, volume: &Volume) -> Vec<[f32; 2]> {
    footprint_of_box(cam, volume.box_min(), volume.box_max())
}

/// [`footprint`] of the box from `lo` to `hi` (world units).
pub fn footprint_of_box(cam: &CameraFrame, lo: DVec3, hi: DVec3) -> Vec<[f32; 2]> {
    let corners: [DVec3; 8] = std::array::from_fn(|i| {
        DVec3::new(
            if i & 1 != 0 { hi.x } else { lo.x },
            if i & 2 != 0 { hi.y } else { lo.y },
            if i & 4 != 0 { hi.z } else { lo.z },
        )
    });
    let full = vec![[-1.0, -1.0], [3.0, -1.0], [-1.0, 3.0]];
    if cam.perspective
        && corners
            .iter()
            .any(|&c| (c - cam.eye).dot(cam.forward) <= cam.near * (1.0 + 1e-6))
    {
        return full;
    }
    let to_ndc = |p: DVec3| {
        let q = cam.project(p);
        DVec2::new(
            2.0 * q.x / f64::from(cam.width) - 1.0,
            1.0 - 2.0 * q.y / f64::from(cam.height),
        )
    };
    let points: Vec<DVec2> = corners.iter().map(|&c| to_ndc(c)).collect();
    if points.iter().any(|p| !p.is_finite()) {
        return full;
    }
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return Vec::new();
    }
    // Half a pixel in NDC along each screen axis.
    let px = DVec2::new(
        2.0 * FOOTPRINT_GROW_PX / f64::from(cam.width),
        2.0 * FOOTPRINT_GROW_PX / f64::from(cam.height),
    );
    let n = hull.len();
    let grown: Vec<DVec2> = (0..n)
        .map(|i| {
            // Miter offset of the two edges at vertex i (counter-clockwise hull: outward
            // normals point right of each edge), capped for sharp corners.
            let prev = hull[(i + n - 1) % n];
            let next = hull[(i + 1) % n];
            let p = hull[i];
            let out = |a: DVec2, b: DVec2| {
                let e = (b - a).normalize_or_zero();
                DVec2::new(e.y, -e.x)
            };
            let m = (out(prev, p) + out(p, next)).normalize_or_zero();
            let cos = m.dot(out(p, next)).max(0.25);
            p + m * px / cos
        })
        .collect();
    let mut tris = Vec::with_capacity(3 * (n - 2));
    for i in 1..n - 1 {
        for v in [grown[0], grown[i], grown[i + 1]] {
            tris.push([v.x as f32, v.y as f32]);
        }
    }
    tris
}

/// Counter-clockwise convex hull (Andrew's monotone chain), collinear points dropped.
pub(super) fn convex_hull(mut p: Vec<DVec2>) -> Vec<DVec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<DVec2> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &DVec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}
