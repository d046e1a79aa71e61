//! The reference's projections and isosurfaces ([`RenderMode`]), exact along each ray rather
//! than sampled.
//!
//! Along a ray the trilinear field is piecewise cubic in `t`: it is a polynomial of degree at
//! most three in `t` between consecutive breakpoints, where a continuous voxel coordinate
//! (integer at voxel centres, clamped to `[0, dims - 1]` as [`Volume::sample`] clamps) crosses
//! an integer. On each piece the cubic is fitted exactly through four equidistant samples, so:
//! - its **maximum and minimum** are those of the field at the piece's ends and at the roots of
//!   the fitted cubic's derivative inside it (the field itself evaluated there);
//! - its **integral** is Simpson's 3/8 rule over the four samples, exact for a cubic;
//! - the **first crossing** of a value lies in the first monotone stretch (split at the
//!   derivative's roots) whose ends bracket it, found there by bisection of the field itself to
//!   f64 resolution.
//!
//! The error of all three is f64 rounding: no step size enters.

use glam::DVec3;

use crate::scene::camera::Ray;
use crate::scene::mode::{IsoOutput, Isosurface, RenderMode};
use crate::scene::optics::Light;
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::Volume;

/// The field along one ray, for the projection modes.
pub(super) struct LineField<'a> {
    pub(super) volume: &'a Volume,
    pub(super) ray: &'a Ray,
}

/// A stretch `[a, b]` of the ray on which the field is one cubic, with the field at
/// `a + (b - a) s / 3` for `s = 0, 1, 2, 3`.
#[derive(Clone, Copy, Debug)]
struct Piece {
    a: f64,
    b: f64,
    f: [f64; 4],
}

impl Piece {
    /// The fitted cubic's coefficients in `s` (`0..=3` over the piece), from Newton's forward
    /// differences: `p(s) = c0 + c1 s + c2 s^2 + c3 s^3`.
    fn coefficients(&self) -> [f64; 4] {
        let [f0, f1, f2, f3] = self.f;
        let d1 = f1 - f0;
        let d2 = f2 - 2.0 * f1 + f0;
        let d3 = f3 - 3.0 * f2 + 3.0 * f1 - f0;
        [f0, d1 - d2 / 2.0 + d3 / 3.0, d2 / 2.0 - d3 / 2.0, d3 / 6.0]
    }

    /// The ray parameters inside the piece where the fitted cubic's derivative vanishes,
    /// ascending.
    fn critical_points(&self) -> Vec<f64> {
        let [_, c1, c2, c3] = self.coefficients();
        // p'(s) = c1 + 2 c2 s + 3 c3 s^2.
        let roots = quadratic_roots(3.0 * c3, 2.0 * c2, c1);
        let mut out: Vec<f64> = roots
            .into_iter()
            .filter(|s| *s > 0.0 && *s < 3.0)
            .map(|s| self.a + (self.b - self.a) * s / 3.0)
            .collect();
        out.sort_by(f64::total_cmp);
        out
    }

    /// The integral of the field over the piece (Simpson's 3/8 rule, exact for a cubic).
    fn integral(&self) -> f64 {
        let [f0, f1, f2, f3] = self.f;
        (self.b - self.a) / 8.0 * (f0 + 3.0 * f1 + 3.0 * f2 + f3)
    }
}

/// The real roots of `a x^2 + b x + c` (fewer where degenerate), computed without
/// cancellation.
fn quadratic_roots(a: f64, b: f64, c: f64) -> Vec<f64> {
    let scale = a.abs().max(b.abs()).max(c.abs());
    if scale == 0.0 {
        return Vec::new();
    }
    if a.abs() <= 1e-14 * scale {
        return if b.abs() > 1e-14 * scale {
            vec![-c / b]
        } else {
            Vec::new()
        };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return Vec::new();
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    if q == 0.0 {
        return vec![0.0];
    }
    vec![q / a, c / q]
}

impl LineField<'_> {
    fn at(&self, t: f64) -> f64 {
        self.volume.sample(self.ray.origin + self.ray.dir * t)
    }

    /// `[t0, t1]` cut at the breakpoints of the piecewise-cubic field, each piece with its four
    /// samples.
    fn pieces(&self, t0: f64, t1: f64) -> Vec<Piece> {
        let v = self.volume;
        let (o, d) = (self.ray.origin, self.ray.dir);
        let g0 = (o - v.box_min()) / v.spacing() - DVec3::splat(0.5);
        let gd = d / v.spacing();
        let dims = v.dims();
        let mut cuts = vec![t0, t1];
        for a in 0..3 {
            if gd[a] == 0.0 {
                continue;
            }
            let (ga, gb) = (g0[a] + gd[a] * t0, g0[a] + gd[a] * t1);
            let (lo, hi) = (ga.min(gb), ga.max(gb));
            let first = lo.ceil().max(0.0);
            let last = hi.floor().min(f64::from(dims[a] - 1));
            let mut k = first;
            while k <= last {
                let t = (k - g0[a]) / gd[a];
                if t > t0 && t < t1 {
                    cuts.push(t);
                }
                k += 1.0;
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        cuts.windows(2)
            .filter(|w| w[1] > w[0])
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let s = |i: f64| if i == 3.0 { b } else { a + (b - a) * i / 3.0 };
                Piece {
                    a,
                    b,
                    f: [self.at(a), self.at(s(1.0)), self.at(s(2.0)), self.at(b)],
                }
            })
            .collect()
    }

    /// The largest (`max`) or smallest value of the field on `[t0, t1]`.
    pub(super) fn extremum(&self, t0: f64, t1: f64, max: bool) -> f64 {
        let better = |x: f64, y: f64| if max { x.max(y) } else { x.min(y) };
        let mut best = self.at(t0);
        for p in self.pieces(t0, t1) {
            best = better(best, better(p.f[0], p.f[3]));
            for t in p.critical_points() {
                best = better(best, self.at(t));
            }
        }
        best
    }

    /// The mean of the field over `[t0, t1]`.
    pub(super) fn mean(&self, t0: f64, t1: f64) -> f64 {
        let pieces = self.pieces(t0, t1);
        let sum: f64 = pieces.iter().map(Piece::integral).sum();
        sum / (t1 - t0)
    }

    /// The smallest `t` in `[t0, t1]` where the field takes one of `values`, if any.
    pub(super) fn first_crossing(&self, t0: f64, t1: f64, values: &[f64]) -> Option<f64> {
        for p in self.pieces(t0, t1) {
            let mut ends = vec![p.a];
            ends.extend(p.critical_points());
            ends.push(p.b);
            for w in ends.windows(2) {
                let (a, b) = (w[0], w[1]);
                let (fa, fb) = (self.at(a), self.at(b));
                let hit = values
                    .iter()
                    .filter_map(|&iso| self.bracketed_root(a, b, fa - iso, fb - iso, iso))
                    .min_by(f64::total_cmp);
                if hit.is_some() {
                    return hit;
                }
            }
        }
        None
    }

    /// The root of `field - iso` in `[a, b]` where the field is monotone and `ga`, `gb` are
    /// `field - iso` at the ends: bisection down to adjacent f64 values.
    fn bracketed_root(&self, a: f64, b: f64, ga: f64, gb: f64, iso: f64) -> Option<f64> {
        if ga == 0.0 {
            return Some(a);
        }
        if gb == 0.0 && ga != 0.0 {
            return Some(b);
        }
        if ga.signum() == gb.signum() {
            return None;
        }
        let (mut lo, mut hi) = (a, b);
        let below = ga < 0.0;
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            let g = self.at(mid) - iso;
            if g == 0.0 {
                return Some(mid);
            }
            if (g < 0.0) == below {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }
}

/// How a surface is lit: the light (`None`: the default headlight), the gradient shading sees
/// at a point (capped at the clipping planes) and the length below which it counts as none.
pub(super) struct Lighting<'a> {
    pub(super) light: Option<Light>,
    pub(super) gradient: &'a dyn Fn(glam::DVec3) -> glam::DVec3,
    pub(super) grad_scale: f64,
}

/// One ray's pixel in a mode other than composite: `[t0, t1]` is its interval inside the box.
/// Premultiplied colour and opacity.
pub(super) fn project(
    mode: &RenderMode,
    field: &LineField<'_>,
    tf: &TransferFunction,
    lighting: &Lighting<'_>,
    t0: f64,
    t1: f64,
) -> ([f64; 3], f64) {
    let mapped = |v: f64| {
        let (c, a) = tf.eval(v);
        (c.map(|ci| ci * a), a)
    };
    match mode {
        RenderMode::Composite => unreachable!("compositing is integrated, not projected"),
        RenderMode::Maximum => mapped(field.extremum(t0, t1, true)),
        RenderMode::Minimum => mapped(field.extremum(t0, t1, false)),
        RenderMode::Average => mapped(field.mean(t0, t1)),
        RenderMode::Isosurface(iso) => surface(iso, field, tf, lighting, t0, t1),
    }
}

fn surface(
    iso: &Isosurface,
    field: &LineField<'_>,
    tf: &TransferFunction,
    lighting: &Lighting<'_>,
    t0: f64,
    t1: f64,
) -> ([f64; 3], f64) {
    let Some(t) = field.first_crossing(t0, t1, iso.values()) else {
        return ([0.0; 3], 0.0);
    };
    if iso.output == IsoOutput::Depth {
        return ([t; 3], 1.0);
    }
    let v = field.at(t);
    // The value the crossing is of: the nearest of the surfaces' values.
    let value = iso
        .values()
        .iter()
        .copied()
        .min_by(|a, b| (a - v).abs().total_cmp(&(b - v).abs()))
        .unwrap_or(v);
    let (c, _) = tf.eval(value);
    let p = field.ray.origin + field.ray.dir * t;
    let light = lighting.light.unwrap_or_default();
    let shaded = light.shade(
        c,
        (lighting.gradient)(p),
        -field.ray.dir,
        lighting.grad_scale,
    );
    (shaded, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::volume::{ScalarData, Volume};

    fn ramp_volume() -> Volume {
        // f(x, y, z) = x index: linear along x, so the max along an x ray is its last voxel.
        let n = 8u32;
        let data: Vec<f32> = (0..n * n * n).map(|i| (i % n) as f32).collect();
        Volume::new([n, n, n], [1.0; 3], ScalarData::F32(data)).unwrap()
    }

    #[test]
    fn quadratic_roots_without_cancellation() {
        let r = quadratic_roots(1.0, -1e8, 1.0);
        let small = r.iter().copied().fold(f64::INFINITY, f64::min);
        assert!((small - 1e-8).abs() < 1e-20, "{r:?}");
        assert_eq!(quadratic_roots(0.0, 2.0, -1.0), vec![0.5]);
        assert!(quadratic_roots(1.0, 0.0, 1.0).is_empty());
    }

    #[test]
    fn extremum_mean_and_crossing_of_a_ramp() {
        let v = ramp_volume();
        let ray = Ray {
            origin: DVec3::new(-10.0, 0.3, 0.1),
            dir: DVec3::X,
        };
        let field = LineField {
            volume: &v,
            ray: &ray,
        };
        // The box spans x in [-4, 4]: t in [6, 14]; the field is clamped to 0 before x = -3.5
        // and to 7 after x = 3.5, linear between.
        let (t0, t1) = (6.0, 14.0);
        assert_eq!(field.extremum(t0, t1, true), 7.0);
        assert_eq!(field.extremum(t0, t1, false), 0.0);
        // Mean: 0.5 voxel at 0, 7 voxels of the ramp (mean 3.5), 0.5 at 7.
        let mean = (0.5 * 0.0 + 7.0 * 3.5 + 0.5 * 7.0) / 8.0;
        assert!((field.mean(t0, t1) - mean).abs() < 1e-12);
        // Value 2.25 is at x = -3.5 + 2.25 = -1.25, t = 8.75.
        let t = field.first_crossing(t0, t1, &[2.25, 5.0]).unwrap();
        assert!((t - 8.75).abs() < 1e-12, "{t}");
        assert!(field.first_crossing(t0, t1, &[9.0]).is_none());
    }

    #[test]
    fn extremum_between_voxel_centres() {
        // Voxels (1, 2) and (2, 1) hold 1, the rest 0: in the cell between voxels 1 and 2 the
        // field is u + v - 2uv, along its diagonal 2u(1 - u), whose maximum 1/2 lies at the
        // cell's centre, between voxel centres, where no voxel holds it.
        let n = 4u32;
        let mut data = vec![0f32; (n * n * n) as usize];
        let idx = |i: u32, j: u32, k: u32| (i + n * (j + n * k)) as usize;
        data[idx(1, 2, 1)] = 1.0;
        data[idx(2, 1, 1)] = 1.0;
        let v = Volume::new([n, n, n], [1.0; 3], ScalarData::F32(data)).unwrap();
        // The box is [-2, 2]^3, voxel centres at -1.5, -0.5, 0.5, 1.5: the diagonal x = y in
        // the plane of voxel row k = 1 (z = -0.5) crosses the cell's centre (0, 0).
        let ray = Ray {
            origin: DVec3::new(-3.0, -3.0, -0.5),
            dir: DVec3::new(1.0, 1.0, 0.0).normalize(),
        };
        let field = LineField {
            volume: &v,
            ray: &ray,
        };
        let (t0, t1) = (1.5, 7.0);
        let exact = field.extremum(t0, t1, true);
        assert!((exact - 0.5).abs() < 1e-12, "{exact}");
        let sampled = (0..=800)
            .map(|i| field.at(t0 + (t1 - t0) * f64::from(i) / 800.0))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(exact >= sampled - 1e-15, "{exact} < {sampled}");
        assert!(exact - sampled < 1e-4, "{exact} vs {sampled}");
    }
}
