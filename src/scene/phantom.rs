//! Procedural phantoms: the volumes every test, example, benchmark and the demo's default scene
//! use, each with a transfer function that suits it.
//!
//! All phantoms but the label map are cubes of `n^3` voxels with spacing 1 (world units =
//! voxels), built by evaluating a continuous field at the voxel centres (see
//! [`crate::scene::volume`] for the convention). [`Phantom::Sphere`], [`Phantom::MarschnerLobb`]
//! and [`Phantom::Slab`] hold `f32` samples in `[0, 1]`; [`Phantom::Ct`] holds `i16` samples in
//! Hounsfield units. [`Phantom::LabelMap`] is a mostly empty `u8` label map of
//! [`label_map_dims`]`(n)` voxels (`n x 15n/16 x 3n/8`, 256 x 240 x 96 at `n = 256`) with
//! anisotropic spacing [`LABEL_MAP_SPACING`] (1 x 1 x 1.5). [`Phantom::volume_u8`] quantises any
//! of them to `u8` (exact on every GPU volume format, `R8Unorm` included).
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
    /// A segmentation-style label map (`u8`): label 0 (background) almost everywhere, and a few
    /// small structures labelled 1..=6 (a branching vessel, blobs, a short tube, an ellipsoid),
    /// hard-edged as label maps are, on an anisotropic grid ([`label_map_dims`],
    /// [`LABEL_MAP_SPACING`]): 99% of its voxels are background and 6.5% of its
    /// 16^3-voxel bricks hold a label at `n = 256`. Its transfer function rises right from the minimum: label 0 transparent,
    /// label 1 already visible, the case where empty-space skipping must not be fooled by the
    /// interpolation weights and must pay.
    LabelMap,
}

/// Voxel spacing of [`Phantom::LabelMap`] (world units along x, y, z).
pub const LABEL_MAP_SPACING: [f64; 3] = [1.0, 1.0, 1.5];

/// Dimensions of [`Phantom::LabelMap`] of size `n`: `n x 15n/16 x 3n/8` (rounded down, at least
/// 2), e.g. 256 x 240 x 96, so that its box is `n x 0.94n x 0.56n` world units.
pub fn label_map_dims(n: u32) -> [u32; 3] {
    [
        n,
        (u64::from(n) * 15 / 16).max(2) as u32,
        (u64::from(n) * 3 / 8).max(2) as u32,
    ]
}

impl Phantom {
    /// Every phantom.
    pub const ALL: [Phantom; 5] = [
        Phantom::Sphere,
        Phantom::MarschnerLobb,
        Phantom::Slab,
        Phantom::Ct,
        Phantom::LabelMap,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Phantom::Sphere => "sphere",
            Phantom::MarschnerLobb => "marschner-lobb",
            Phantom::Slab => "slab",
            Phantom::Ct => "ct",
            Phantom::LabelMap => "label-map",
        }
    }

    /// The phantom as an `n^3` volume with spacing 1 (`f32` in `[0, 1]`, or `i16` HU for
    /// [`Phantom::Ct`]); [`Phantom::LabelMap`] is `u8` labels on [`label_map_dims`]`(n)` voxels
    /// of [`LABEL_MAP_SPACING`].
    pub fn volume(self, n: u32) -> Result<Volume> {
        if self == Phantom::LabelMap {
            return label_map(n);
        }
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
            Phantom::LabelMap => unreachable!("built by label_map above"),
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
            Phantom::LabelMap => (0.0, f64::from(LABEL_MAX)),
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
            // Background transparent, every label visible with its own colour: exactly 0 at
            // label 0, rising linearly to label 1's opacity at 1 (so a sample interpolated
            // between background and a label is partly visible, and only exact zeros are
            // transparent).
            Phantom::LabelMap => {
                let mut pts = vec![p(0.0, [0.0; 3], 0.0)];
                pts.extend(
                    LABEL_COLORS
                        .iter()
                        .zip(1..)
                        .map(|(&(color, opacity), label)| p(f64::from(label), color, opacity)),
                );
                pts
            }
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
                    format!(
                        "unknown phantom {s:?}; use sphere, marschner-lobb, slab, ct or label-map"
                    ),
                )
            })
    }
}

impl std::fmt::Display for Phantom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The largest label of [`Phantom::LabelMap`].
const LABEL_MAX: u8 = 6;

/// Colour (linear RGB) and opacity per unit length of labels 1..=6 of [`Phantom::LabelMap`].
const LABEL_COLORS: [([f64; 3], f64); LABEL_MAX as usize] = [
    ([0.9, 0.2, 0.15], 0.5),  // 1: vessel
    ([0.95, 0.8, 0.3], 0.35), // 2: large blob
    ([0.25, 0.5, 0.95], 0.6), // 3: ellipsoid
    ([0.3, 0.85, 0.35], 0.5), // 4: small blob
    ([0.8, 0.4, 0.9], 0.7),   // 5: short tube
    ([1.0, 1.0, 1.0], 0.9),   // 6: two small dense spheres
];

/// Distance from `p` to the segment `a..b`.
fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

/// The [`Phantom::LabelMap`] label at `p`, world units from the box centre of the 256-size
/// design (the caller scales `p` by `256 / n`): 0 outside every structure, later structures
/// painted over earlier ones.
fn label_field(p: DVec3) -> u8 {
    let v = |x, y, z| DVec3::new(x, y, z);
    let mut label = 0;
    // 1: a vessel, a polyline tube (radius 4.5) with one branch, winding through the box.
    let vessel = [
        v(-110.0, -35.0, -20.0),
        v(-60.0, -15.0, -5.0),
        v(-10.0, -25.0, 10.0),
        v(40.0, 5.0, 15.0),
        v(105.0, 20.0, 0.0),
    ];
    let branch = [
        v(-10.0, -25.0, 10.0),
        v(10.0, 40.0, 25.0),
        v(0.0, 85.0, 30.0),
    ];
    for path in [&vessel[..], &branch[..]] {
        for w in path.windows(2) {
            if segment_distance(p, w[0], w[1]) < 4.5 {
                label = 1;
            }
        }
    }
    // 2: a large blob, 3: an ellipsoid, 4: a small blob.
    if (p - v(55.0, -55.0, -25.0)).length() < 17.0 {
        label = 2;
    }
    if ((p - v(-65.0, 55.0, 20.0)) / v(26.0, 13.0, 11.0)).length() < 1.0 {
        label = 3;
    }
    if (p - v(-70.0, -75.0, 35.0)).length() < 9.0 {
        label = 4;
    }
    // 5: a short tube along z, nearly through the slab.
    if segment_distance(p, v(85.0, 70.0, -40.0), v(85.0, 70.0, 35.0)) < 6.0 {
        label = 5;
    }
    // 6: two small dense spheres, one inside the large blob.
    for (c, r) in [(v(55.0, -55.0, -25.0), 6.0), (v(20.0, 80.0, -30.0), 5.0)] {
        if (p - c).length() < r {
            label = 6;
        }
    }
    label
}

/// [`Phantom::LabelMap`] of size `n`.
fn label_map(n: u32) -> Result<Volume> {
    let dims = label_map_dims(n);
    checked_voxel_count(dims)?;
    let [nx, ny, nz] = dims.map(|d| d as usize);
    let s = DVec3::from_array(LABEL_MAP_SPACING);
    let half = DVec3::new(nx as f64, ny as f64, nz as f64) * s * 0.5;
    // Structures are designed at n = 256 in world units: scale positions to that design.
    let scale = 256.0 / f64::from(n);
    let mut data = vec![0u8; nx * ny * nz];
    data.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let c = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * s - half;
                    slice[i + nx * j] = label_field(c * scale);
                }
            }
        });
    Volume::new(dims, LABEL_MAP_SPACING, ScalarData::U8(data))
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
