//! Procedural phantoms: the volumes every test, example, benchmark and the demo's default scene
//! use, each with a transfer function that suits it.
//!
//! All phantoms are cubes of `n^3` voxels with spacing 1 (world units = voxels), built by
//! evaluating a continuous field at the voxel centres (see [`crate::scene::volume`] for the
//! convention). [`Phantom::Sphere`], [`Phantom::MarschnerLobb`] and [`Phantom::Slab`] hold `f32`
//! samples in `[0, 1]`; [`Phantom::Ct`] holds `i16` samples in Hounsfield units. [`Phantom::volume_u8`]
//! quantises any of them to `u8` (exact on every GPU volume format, `R8Unorm` included).
//!
//! ```
//! # fn main() -> volslice::Result<()> {
//! use volslice::scene::phantom::Phantom;
//! let p: Phantom = "marschner-lobb".parse()?;
//! let volume = p.volume(32)?;
//! assert_eq!(volume.dims(), [32, 32, 32]);
//! let scene = volslice::Scene::new(volume, p.transfer_function());
//! # let _ = scene;
//! # Ok(()) }
//! ```

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::scene::transfer::{ControlPoint, TransferFunction};
use crate::scene::volume::{checked_voxel_count, ScalarData, Volume};

/// A procedural test volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phantom {
    /// A ball whose value falls smoothly (logistic profile, about 2.5% of the edge wide) from 1
    /// at the centre to 0 outside radius `0.35 n`: smooth, so gradients are meaningful.
    Sphere,
    /// The Marschner-Lobb test signal (1994) with `fM = 6`, `alpha = 0.25`, on `[-1, 1]^3`
    /// mapped edge to edge onto the box: the field's standard for reconstruction artifacts.
    MarschnerLobb,
    /// Density varying along z only ([`slab_profile`]): exact 1-D integrals exist along any ray.
    Slab,
    /// A CT-like torso in Hounsfield units (`i16`): air, fat, soft tissue, lungs, a bone ring
    /// and small dense spheres, with edges blurred over about one voxel like a scanner's.
    Ct,
}

impl Phantom {
    /// Every phantom.
    pub const ALL: [Phantom; 4] = [
        Phantom::Sphere,
        Phantom::MarschnerLobb,
        Phantom::Slab,
        Phantom::Ct,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Phantom::Sphere => "sphere",
            Phantom::MarschnerLobb => "marschner-lobb",
            Phantom::Slab => "slab",
            Phantom::Ct => "ct",
        }
    }

    /// The phantom as an `n^3` volume with spacing 1 (`f32` in `[0, 1]`, or `i16` HU for
    /// [`Phantom::Ct`]).
    pub fn volume(self, n: u32) -> Result<Volume> {
        let dims = [n; 3];
        checked_voxel_count(dims)?;
        let data = match self {
            Phantom::Sphere => ScalarData::F32(fill(n, |u| sphere_field(u) as f32)),
            Phantom::MarschnerLobb => {
                ScalarData::F32(fill(n, |u| marschner_lobb(u.x, u.y, u.z) as f32))
            }
            Phantom::Slab => ScalarData::F32(fill(n, |u| slab_profile(u.z) as f32)),
            Phantom::Ct => {
                let voxel = 2.0 / f64::from(n);
                ScalarData::I16(fill(n, |u| ct_field(u, voxel).round() as i16))
            }
        };
        Volume::new(dims, [1.0; 3], data)
    }

    /// The phantom quantised to `u8` over its value range (`0` = smallest, `255` = largest
    /// value), for tests that want data every GPU volume format holds exactly. Use
    /// [`Phantom::transfer_function_u8`] with it.
    pub fn volume_u8(self, n: u32) -> Result<Volume> {
        let v = self.volume(n)?;
        let (lo, hi) = v.value_range();
        let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
        let data = (0..v.voxel_count())
            .map(|i| ((v.data().get(i) - lo) * scale).round() as u8)
            .collect();
        Volume::new(v.dims(), v.spacing().to_array(), ScalarData::U8(data))
    }

    /// The value range of [`Phantom::volume`]'s data model (not of one sampled volume): the
    /// range [`Phantom::volume_u8`] maps to `0..=255` is the sampled volume's own range.
    fn nominal_range(self) -> (f64, f64) {
        match self {
            Phantom::Ct => (-1000.0, 2000.0),
            _ => (0.0, 1.0),
        }
    }

    /// A sensible default transfer function in the data units of [`Phantom::volume`]; opacities
    /// are per voxel (opacity unit distance 1).
    pub fn transfer_function(self) -> TransferFunction {
        let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
            value,
            color,
            opacity,
        };
        let points = match self {
            // Transparent outside, a warm translucent shell, a denser core.
            Phantom::Sphere => vec![
                p(0.0, [0.0; 3], 0.0),
                p(0.2, [1.0, 0.55, 0.25], 0.0),
                p(0.5, [1.0, 0.6, 0.3], 0.15),
                p(1.0, [1.0, 0.95, 0.85], 0.4),
            ],
            // A narrow tent around the customary 0.5 isovalue.
            Phantom::MarschnerLobb => vec![
                p(0.0, [0.0; 3], 0.0),
                p(0.4, [0.3, 0.5, 1.0], 0.0),
                p(0.5, [0.9, 0.95, 1.0], 0.7),
                p(0.6, [1.0, 0.6, 0.3], 0.0),
                p(1.0, [0.0; 3], 0.0),
            ],
            // Colour changes with value, so colour integrals are not proportional to alpha.
            Phantom::Slab => vec![
                p(0.0, [0.2, 0.3, 1.0], 0.0),
                p(0.5, [0.2, 1.0, 0.3], 0.08),
                p(1.0, [1.0, 0.3, 0.2], 0.3),
            ],
            // Air and lungs invisible, fat and soft tissue faint, bone nearly opaque.
            Phantom::Ct => vec![
                p(-1000.0, [0.0; 3], 0.0),
                p(-300.0, [0.0; 3], 0.0),
                p(-100.0, [0.95, 0.8, 0.45], 0.004),
                p(40.0, [0.85, 0.35, 0.3], 0.012),
                p(150.0, [0.9, 0.45, 0.35], 0.02),
                p(400.0, [1.0, 0.95, 0.85], 0.6),
                p(1000.0, [1.0, 1.0, 0.95], 0.97),
                p(2000.0, [1.0, 1.0, 1.0], 0.99),
            ],
        };
        // Constants, not user input; the unit tests check that every table is accepted.
        TransferFunction::new(points, Some(1.0)).expect("phantom transfer functions are valid")
    }

    /// [`Phantom::transfer_function`] moved to the `0..=255` data units of
    /// [`Phantom::volume_u8`] for a volume of `n^3` voxels. It samples the phantom once to
    /// learn the range `volume_u8` maps to `0..=255` (the quantisation is exact only for that).
    pub fn transfer_function_u8(self, n: u32) -> Result<TransferFunction> {
        let (lo, hi) = match self.volume(n) {
            Ok(v) => v.value_range(),
            Err(_) => self.nominal_range(),
        };
        let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
        let tf = self.transfer_function();
        let points = tf
            .points()
            .iter()
            .map(|q| ControlPoint {
                value: (q.value - lo) * scale,
                ..*q
            })
            .collect();
        TransferFunction::new(points, tf.opacity_unit_distance())
    }
}

impl std::str::FromStr for Phantom {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Phantom::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "phantom",
                    format!("unknown phantom {s:?}; use sphere, marschner-lobb, slab or ct"),
                )
            })
    }
}

impl std::fmt::Display for Phantom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Samples `field(u)` at the voxel centres of an `n^3` box, `u` in `[-1, 1]^3` edge to edge,
/// x fastest. Slices in parallel.
fn fill<T: Send + Copy + Default>(n: u32, field: impl Fn(DVec3) -> T + Sync) -> Vec<T> {
    let n = n as usize;
    let c = |i: usize| 2.0 * (i as f64 + 0.5) / n as f64 - 1.0;
    let mut out = vec![T::default(); n * n * n];
    out.par_chunks_mut(n * n)
        .enumerate()
        .for_each(|(k, slice)| {
            let z = c(k);
            for j in 0..n {
                let y = c(j);
                for i in 0..n {
                    slice[i + n * j] = field(DVec3::new(c(i), y, z));
                }
            }
        });
    out
}

/// The Marschner-Lobb signal at `(x, y, z)` in `[-1, 1]^3`, `fM = 6`, `alpha = 0.25`; values
/// in `[0, 1]`:
/// `(1 - sin(pi z / 2) + alpha (1 + cos(2 pi fM cos(pi r / 2)))) / (2 (1 + alpha))`,
/// `r = sqrt(x^2 + y^2)`.
pub fn marschner_lobb(x: f64, y: f64, z: f64) -> f64 {
    use std::f64::consts::PI;
    const FM: f64 = 6.0;
    const ALPHA: f64 = 0.25;
    let r = (x * x + y * y).sqrt();
    let rho_r = (2.0 * PI * FM * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * z / 2.0).sin() + ALPHA * (1.0 + rho_r)) / (2.0 * (1.0 + ALPHA))
}

/// The [`Phantom::Sphere`] field at `u` in `[-1, 1]^3`.
fn sphere_field(u: DVec3) -> f64 {
    // Radius 0.7 of the half-extent, logistic edge of width 0.05 (about 1.6 voxels at n = 64).
    1.0 / (1.0 + ((u.length() - 0.7) / 0.05).exp())
}

/// The [`Phantom::Slab`] profile at `u` in `[-1, 1]` along z: two Gaussian layers on a floor,
/// values in about `[0.1, 0.9]`.
pub fn slab_profile(u: f64) -> f64 {
    let g = |c: f64, w: f64| (-((u - c) / w).powi(2)).exp();
    0.1 + 0.8 * g(-0.35, 0.18) + 0.45 * g(0.4, 0.25)
}

/// A volume of `dims` voxels and `spacing` whose value depends on z only: voxel `(i, j, k)` holds
/// `f(z_k)` with `z_k = (k + 0.5) spacing_z - extent_z / 2` the world z of its centre (`f32`
/// samples). Along z the trilinear field is then the piecewise-linear interpolation of the
/// `f(z_k)`, clamped to `f(z_0)` and `f(z_{n-1})` beyond the outer voxel centres, which makes
/// exact 1-D integrals easy. A constant `f` gives a constant box.
pub fn slab_with_profile(
    dims: [u32; 3],
    spacing: [f64; 3],
    f: impl Fn(f64) -> f64,
) -> Result<Volume> {
    let n = checked_voxel_count(dims)?;
    if !(spacing[2].is_finite() && spacing[2] > 0.0) {
        return Err(Error::InvalidVolume(format!(
            "spacing along z is {}; it must be finite and positive",
            spacing[2]
        )));
    }
    let plane = dims[0] as usize * dims[1] as usize;
    let sz = spacing[2];
    let ext = f64::from(dims[2]) * sz;
    let mut data = Vec::with_capacity(n as usize);
    for k in 0..dims[2] {
        let v = f((f64::from(k) + 0.5) * sz - 0.5 * ext) as f32;
        data.extend(std::iter::repeat_n(v, plane));
    }
    Volume::new(dims, spacing, ScalarData::F32(data))
}

/// Coverage of a shape whose signed distance (in `[-1, 1]` units) is `d`, blurred over one
/// voxel of size `voxel` (a scanner's partial-volume effect; keeps edges free of stair steps).
fn coverage(d: f64, voxel: f64) -> f64 {
    let t = (0.5 - d / voxel).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Approximate signed distance to an axis-aligned ellipsoid centred at `c` with semi-axes `r`.
fn ellipsoid(u: DVec3, c: DVec3, r: DVec3) -> f64 {
    (((u - c) / r).length() - 1.0) * r.min_element()
}

/// The [`Phantom::Ct`] field in HU at `u` in `[-1, 1]^3`, edges blurred over `voxel`.
fn ct_field(u: DVec3, voxel: f64) -> f64 {
    // Shapes painted in order; each blends toward its HU by its coverage.
    let mut hu = -1000.0;
    let mut paint = |d: f64, value: f64| {
        let c = coverage(d, voxel);
        hu += (value - hu) * c;
    };
    // Torso: an elliptic cylinder along z with rounded ends (fat), soft tissue inside.
    let torso = |s: f64| {
        let e = (DVec3::new(u.x / (0.85 * s), u.y / (0.62 * s), 0.0).length() - 1.0) * 0.62 * s;
        e.max(u.z.abs() - 0.85 * s)
    };
    paint(torso(1.0), -100.0);
    paint(torso(0.9), 40.0);
    // An organ slightly denser than tissue, and two lungs.
    paint(
        ellipsoid(u, DVec3::new(0.25, -0.1, 0.1), DVec3::new(0.28, 0.22, 0.35)),
        70.0,
    );
    for sx in [-1.0, 1.0] {
        paint(
            ellipsoid(
                u,
                DVec3::new(0.38 * sx, 0.12, -0.2),
                DVec3::new(0.2, 0.25, 0.4),
            ),
            -800.0,
        );
    }
    // A bone ring (rib cage): an elliptic shell 0.05 thick in the xy plane, |z| < 0.6.
    let ring = {
        let r = DVec3::new(u.x / 0.72, u.y / 0.5, 0.0).length();
        ((r - 1.0).abs() * 0.5 - 0.025).max(u.z.abs() - 0.6)
    };
    paint(ring, 1200.0);
    // A spine, and small dense spheres (calcifications, contrast).
    paint(
        (DVec3::new(u.x, u.y + 0.38, 0.0).length() - 0.08).max(u.z.abs() - 0.8),
        900.0,
    );
    for c in [
        DVec3::new(-0.2, 0.25, 0.3),
        DVec3::new(0.15, -0.2, -0.35),
        DVec3::new(0.3, 0.05, 0.45),
        DVec3::new(-0.35, -0.25, 0.0),
    ] {
        paint((u - c).length() - 0.05, 2000.0);
    }
    hu
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transfer_functions_are_valid() {
        for p in Phantom::ALL {
            assert!(p.transfer_function().points().len() > 2, "{p}");
        }
    }
}
