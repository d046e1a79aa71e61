//! Proxy geometry of view-aligned slicing: properties over random and degenerate orientations.

use crate::common::harness::{cpu, note, Test};

use glam::DVec3;
use proptest::prelude::*;
use volslice::methods::proxy::{ProxyGeometry, SliceSetup, TOLERANCE};

fn setup(extent: DVec3, forward: DVec3, eye: DVec3, spacing: f64, near: f64) -> SliceSetup {
    SliceSetup {
        box_min: -0.5 * extent,
        box_max: 0.5 * extent,
        eye,
        forward,
        spacing,
        near,
        far: 1e9,
    }
}

/// Twice the signed area of a polygon about its vertex average, along `f`.
fn area(poly: &[DVec3], f: DVec3) -> f64 {
    let c = poly.iter().copied().sum::<DVec3>() / poly.len() as f64;
    let n = poly.len();
    0.5 * (0..n)
        .map(|i| (poly[i] - c).cross(poly[(i + 1) % n] - c).dot(f))
        .sum::<f64>()
}

/// Checks every per-polygon property and returns the total of area x spacing.
fn check(s: &SliceSetup, geo: &ProxyGeometry) -> f64 {
    let f = s.forward.normalize();
    let diag = (s.box_max - s.box_min).length();
    // Vertices are computed in f64 from exact corners; 1e-12 diagonals is ~4000 ulps.
    let eps = 1e-12 * diag;
    let mut total = 0.0;
    let mut last_depth = f64::INFINITY;
    for (i, sl) in geo.slices().iter().enumerate() {
        let poly = geo.polygon(i);
        assert!(
            (3..=6).contains(&poly.len()),
            "slice {i} has {} vertices",
            poly.len()
        );
        assert!(sl.depth < last_depth, "slices must go farthest first");
        assert!(
            sl.depth >= s.near,
            "slice {i} at depth {} is nearer than near",
            sl.depth
        );
        let want = geo.far_depth() - (f64::from(sl.index) + 0.5) * s.spacing;
        assert!(
            (sl.depth - want).abs() <= eps,
            "slice {i} is off the lattice"
        );
        if i > 0 {
            assert_eq!(
                sl.index,
                geo.slices()[i - 1].index + 1,
                "a slice inside the box is missing"
            );
        }
        last_depth = sl.depth;
        for p in poly {
            assert!(p.is_finite(), "slice {i}: {p}");
            let inside = p.cmpge(s.box_min - eps).all() && p.cmple(s.box_max + eps).all();
            let on_face = (0..3)
                .any(|a| (p[a] - s.box_min[a]).abs() <= eps || (p[a] - s.box_max[a]).abs() <= eps);
            assert!(
                inside && on_face,
                "slice {i}: {p} is not on the box surface"
            );
            let d = (*p - s.eye).dot(f);
            assert!(
                (d - sl.depth).abs() <= eps,
                "slice {i}: {p} is {d}, not on plane {}",
                sl.depth
            );
        }
        let n = poly.len();
        for j in 0..n {
            let (a, b, c) = (poly[j], poly[(j + 1) % n], poly[(j + 2) % n]);
            let turn = (b - a).cross(c - b).dot(f);
            // Collinear consecutive points (a plane along a face) give turn = 0 up to rounding.
            assert!(
                turn >= -eps * diag,
                "slice {i} is not convex / consistently wound: {turn}"
            );
            assert!(
                (b - a).length() > TOLERANCE * diag * 0.5,
                "slice {i} repeats a vertex"
            );
        }
        let a = area(poly, f);
        assert!(a > 0.0, "slice {i} has area {a}");
        total += a * s.spacing;
    }
    total
}

/// Bound on |sum(A_k) s - V|, derived in the comment below.
///
/// A(d), the area of the cut at depth d, is zero outside the box, and sqrt(A) is concave on
/// it (Brunn-Minkowski), so A rises then falls and its total variation is 2 A_max. The slabs
/// tile the whole range where A > 0 (and more), and plane k is the midpoint rule on slab k:
/// its error is at most s * (oscillation of A on the slab); those oscillations sum to at most
/// TV(A) = 2 A_max. A cut's projection onto a coordinate plane lies inside a face of the box,
/// and its area is A |f_i|; since max |f_i| >= 1/sqrt(3), A_max <= sqrt(3) F_max. So
/// |error| <= 2 sqrt(3) F_max s. Faces of the box parallel to the planes make A jump, which
/// is why the bound is first order; generic orientations do far better (see
/// `coverage_error_is_second_order_for_generic_views`).
fn coverage_bound(extent: DVec3, spacing: f64) -> f64 {
    let f_max = (extent.x * extent.y)
        .max(extent.y * extent.z)
        .max(extent.x * extent.z);
    2.0 * 3f64.sqrt() * f_max * spacing
}

fn unit_vector() -> impl Strategy<Value = DVec3> {
    let random = (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_map(|(x, y, z)| DVec3::new(x, y, z))
        .prop_filter("nonzero", |v| v.length() > 1e-3);
    // Axes, face and body diagonals: the degenerate cases.
    let special = (-1i32..=1, -1i32..=1, -1i32..=1)
        .prop_map(|(x, y, z)| DVec3::new(f64::from(x), f64::from(y), f64::from(z)))
        .prop_filter("nonzero", |v| v.length() > 0.0);
    prop_oneof![3 => random, 1 => special].prop_map(|v| v.normalize())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    fn random_orientations(
        f in unit_vector(),
        ex in 0.5f64..3.0, ey in 0.5f64..3.0, ez in 0.5f64..3.0,
        slices in 2.0f64..200.0,
        perspective in any::<bool>(),
    ) {
        let extent = DVec3::new(ex, ey, ez);
        let diag = extent.length();
        let spacing = diag / slices;
        // Either a far eye (nearly parallel rays) or one close to the box.
        let dist = if perspective { 0.6 * diag } else { 10.0 * diag };
        let s = setup(extent, f, -f * dist, spacing, 1e-3);
        let mut geo = ProxyGeometry::new();
        geo.build(&s).unwrap();
        let covered = check(&s, &geo);
        let volume = ex * ey * ez;
        let err = (covered - volume).abs();
        prop_assert!(err <= coverage_bound(extent, spacing), "covered {covered} of {volume}");
    }

    fn eye_inside_the_box(
        f in unit_vector(),
        eye in (-0.4f64..0.4, -0.4f64..0.4, -0.4f64..0.4),
        near in 1e-3f64..0.08,
    ) {
        let extent = DVec3::ONE;
        let s = setup(extent, f, DVec3::new(eye.0, eye.1, eye.2), 0.02, near);
        let mut geo = ProxyGeometry::new();
        geo.build(&s).unwrap();
        check(&s, &geo);
        prop_assert!(!geo.slices().is_empty());
        // The box reaches at least 0.1 beyond the eye along any direction, so near < 0.08
        // leaves slices. Nothing nearer than `near` (so nothing behind the eye), and the nearest slice is
        // less than one spacing behind the near plane.
        let nearest = geo.slices().last().unwrap().depth;
        prop_assert!(nearest >= near && nearest < near + 0.02 + 1e-12, "{nearest}");
    }
}

/// Planes exactly through vertices, along edges and faces, for axis, face-diagonal and
/// body-diagonal views: the depths of the middle vertices are hit by choosing the spacing.
fn planes_through_vertices_and_faces() {
    let extent = DVec3::new(2.0, 1.0, 1.5);
    let mut dirs = vec![];
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                let v = DVec3::new(f64::from(x), f64::from(y), f64::from(z));
                if v != DVec3::ZERO {
                    dirs.push(v.normalize());
                }
            }
        }
    }
    // Cube diagonals: the vertices sit at depths 0, 1/3, 2/3, 1 of the range.
    let cube = DVec3::ONE;
    let mut geo = ProxyGeometry::new();
    let mut checked = 0;
    for &ext in &[extent, cube] {
        for &f in &dirs {
            let corners: Vec<f64> = (0..8)
                .map(|i| {
                    let c = DVec3::new(
                        if i & 1 != 0 { 0.5 } else { -0.5 },
                        if i & 2 != 0 { 0.5 } else { -0.5 },
                        if i & 4 != 0 { 0.5 } else { -0.5 },
                    ) * ext;
                    c.dot(f)
                })
                .collect();
            let range = corners.iter().copied().fold(f64::MIN, f64::max)
                - corners.iter().copied().fold(f64::MAX, f64::min);
            for n in 1..10 {
                for frac in [1.0, 1.0 / 3.0, 2.0 / 3.0, 0.5] {
                    let spacing = frac * range / (f64::from(n) + 0.5);
                    let s = setup(ext, f, -f * 20.0, spacing, 1e-3);
                    geo.build(&s).unwrap();
                    let covered = check(&s, &geo);
                    let v = ext.x * ext.y * ext.z;
                    assert!(
                        (covered - v).abs() <= coverage_bound(ext, spacing),
                        "{f} spacing {spacing}: covered {covered} of {v}"
                    );
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 2 * 26 * 9 * 4);
}

/// The midpoint rule on a piecewise-quadratic, C1 area function: the coverage error should
/// fall about fourfold per halving of the spacing. Per-slab errors have mixed signs, so single
/// halvings are not monotonic; measured over 32 -> 256 slices on these views the error falls
/// 200x, 1900x and 30000x (ideal 64x), and ends below 8e-8 of the volume.
fn coverage_error_is_second_order_for_generic_views() {
    let extent = DVec3::new(1.0, 1.3, 0.7);
    let v = extent.x * extent.y * extent.z;
    let mut geo = ProxyGeometry::new();
    for f in [
        DVec3::new(0.3, 0.5, 0.8),
        DVec3::new(-0.7, 0.2, 0.4),
        DVec3::new(0.1, -0.9, 0.35),
    ] {
        let f = f.normalize();
        let mut errs = vec![];
        for n in [32.0, 64.0, 128.0, 256.0] {
            let s = setup(extent, f, -f * 10.0, extent.length() / n, 1e-3);
            geo.build(&s).unwrap();
            errs.push((check(&s, &geo) - v).abs());
        }
        note!("{f}: coverage errors {errs:?}");
        // Over three halvings, first order would give 8x, second order 64x; 15.6x (2.5^3)
        // fails the first and leaves room for the mixed signs.
        let total_ratio = errs[0] / errs[3];
        assert!(total_ratio > 2.5f64.powi(3), "{f}: errors {errs:?}");
        assert!(errs[3] < 1e-4 * v, "{f}: errors {errs:?}");
    }
}

fn reuse_does_not_reallocate() {
    let f = DVec3::new(0.2, 0.3, -0.9).normalize();
    let s = setup(DVec3::ONE, f, -f * 5.0, 1.0 / 512.0, 1e-3);
    let mut geo = ProxyGeometry::new();
    geo.build(&s).unwrap();
    let n = geo.slices().len();
    let ptr = geo.vertices().as_ptr();
    geo.build(&s).unwrap();
    assert_eq!(geo.slices().len(), n);
    assert_eq!(geo.vertices().as_ptr(), ptr);
    let mut tris = vec![];
    geo.write_triangles((0.0, 0.0), &mut tris);
    assert_eq!(tris.len(), 3 * geo.triangle_count());
}

fn bad_setups_are_errors() {
    let good = setup(DVec3::ONE, DVec3::Z, DVec3::ZERO, 0.1, 1e-3);
    let mut geo = ProxyGeometry::new();
    for bad in [
        SliceSetup {
            spacing: 0.0,
            ..good
        },
        SliceSetup {
            spacing: f64::NAN,
            ..good
        },
        SliceSetup {
            forward: DVec3::ZERO,
            ..good
        },
        SliceSetup {
            forward: DVec3::NAN,
            ..good
        },
        SliceSetup {
            box_max: good.box_min,
            ..good
        },
        SliceSetup {
            eye: DVec3::INFINITY,
            ..good
        },
        SliceSetup {
            spacing: 1e-9,
            ..good
        },
    ] {
        assert!(geo.build(&bad).is_err(), "{bad:?}");
    }
    // A box entirely behind the eye has no slices, and that is not an error.
    let behind = setup(DVec3::ONE, DVec3::Z, DVec3::new(0.0, 0.0, 5.0), 0.1, 1e-3);
    geo.build(&behind).unwrap();
    assert!(geo.slices().is_empty());
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(random_orientations),
        cpu!(eye_inside_the_box),
        cpu!(planes_through_vertices_and_faces),
        cpu!(coverage_error_is_second_order_for_generic_views),
        cpu!(reuse_does_not_reallocate),
        cpu!(bad_setups_are_errors),
    ]
}
