//! Pre-integrated classification (Engel, Kraus and Ertl 2001): the exact emission-absorption
//! integral of a slab whose scalar runs linearly from its front sample `s_f` to its back sample
//! `s_b`, looked up from a table instead of classifying one point per segment.
//!
//! # The slab model, shared by every method
//!
//! Each method samples where post-classification samples (the ray caster on its segment
//! midpoints `t0 + (k + 1/2) h`, the slicers on their planes), and every pair of consecutive
//! samples along a ray bounds one slab of length `L` (`h` for the ray caster, `s / cos` for a
//! slicer), integrated exactly for a scalar linear between the two samples. The pieces of the
//! ray before its first sample and after its last (inside the box, at most one step long) have
//! no sample at both ends; they are classified at their midpoint with their exact length, as
//! post-classification does, so the integration domain stays exactly `[t0, t1]`.
//!
//! For a slab of length `L`, scalar `s(u) = s_f + u (s_b - s_f)`, `u` in `[0, 1]`, extinction
//! `sigma(s)` and colour `c(s)` from the transfer function (colour emitted per unit of
//! extinction, the density-emitter model):
//!
//! ```text
//! alpha = 1 - exp(-L S),   S = mean of sigma over [s_f, s_b]
//! C     = L ∫0^1 c(s(u)) sigma(s(u)) exp(-L ∫0^u sigma(s(w)) dw) du
//! ```
//!
//! `S` (hence `alpha`) holds for every length; `C` does not: the attenuation inside the slab
//! makes it non-linear in `L` (the running-integral shortcut `C ≈ L ∫ c sigma` errs by about
//! half the slab's optical depth, relatively).
//!
//! # The table
//!
//! [`PreintegrationTable`] holds, for `N` scalars `v_i = i / (N - 1)` (normalised over the
//! volume's value range) and `M` slab lengths, the mean extinction `S(v_i, v_j)` and the
//! slab's colour per unit opacity `C / alpha`. Shaders interpolate both bilinearly in
//! `(s_f, s_b)` and the colour linearly in the length, then form `alpha` from `S` and the
//! fragment's own length exactly. Storing `C / alpha` rather than `C` keeps the length
//! interpolation to a bounded, slowly varying quantity (it moves between the extinction-weighted
//! mean colour at `L -> 0` and the front sample's colour at `L -> inf`).
//!
//! The table is built exactly for the scalar's piecewise-linear path through the table's
//! grid: entry `(i, j)` is the composition, front to back, of the `|j - i|` sub-slabs between
//! consecutive grid values, each of length `L / |j - i|` and itself composited from
//! [`SUBSTEPS`] midpoint steps of the transfer function (evaluated exactly, not from the
//! post-classification table). All entries of one diagonal `j - i = d` have sub-slabs of the
//! same length, so each diagonal's windows of `d` sub-slabs are composited with prefix and
//! suffix products over blocks of `d` (no division, so no cancellation): `O(N^2)` work per
//! length, where the direct composition is `O(N^3)`. [`slab`] is the brute-force f64 oracle.
//!
//! # Shared tables
//!
//! A table depends only on what [`PreintegrationTable::build`] is given, and building one
//! (64 MiB for 512 entries and 16 lengths) is most of the CPU time of a pre-integrated frame
//! that needs a new one, while several renderers of a process often need the same one: a pair
//! of renderers that differ in skipping only, a viewer switching methods, a quality chooser
//! probing steps. The renderers therefore take theirs from [`PreintegrationTable::shared`],
//! which keeps the last [`SHARED_TABLES`] tables built (at most [`SHARED_BYTES`]) for the
//! process, keyed on the bits of every input: the control points, the value range, the opacity
//! unit distance, the entries and the lengths.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use web_time::Instant;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::scene::optics;
use crate::scene::transfer::{TransferFunction, MAX_EXTINCTION};

/// How samples become colour and opacity.
///
/// | mode | sample | slab between samples |
/// |---|---|---|
/// | `PostClassified` | classified at its point, stands for its segment | - |
/// | `PreIntegrated` | front or back of a slab | the exact integral for a scalar linear between its two samples ([module docs](self)) |
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Classification {
    /// Classify each sample and give it the opacity of the segment it stands for.
    #[default]
    PostClassified,
    /// Look up each slab's exact integral from a pre-integrated table.
    PreIntegrated,
}

impl Classification {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Classification::PostClassified => "post",
            Classification::PreIntegrated => "preintegrated",
        }
    }

    /// True for [`Classification::PreIntegrated`].
    pub fn is_preintegrated(self) -> bool {
        self == Classification::PreIntegrated
    }
}

impl std::str::FromStr for Classification {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "post" | "post-classified" => Ok(Classification::PostClassified),
            "preintegrated" | "pre-integrated" | "pre" => Ok(Classification::PreIntegrated),
            _ => Err(Error::param(
                "classification",
                format!("unknown classification {s:?}; use post or preintegrated"),
            )),
        }
    }
}

/// Midpoint steps per sub-slab between two grid values in [`PreintegrationTable::build`]
/// (more where a control point of the function cuts the interval).
pub const SUBSTEPS: usize = 4;

/// The most steps per piece of an interval between grid values.
const MAX_STEPS: usize = 64;

/// The fewest entries per axis of a table ([`table_size`]).
pub const MIN_TABLE_SIZE: usize = 256;

/// The most entries per axis of a table: 1024^2 entries of 16 bytes are 16 MiB per length.
pub const MAX_TABLE_SIZE: usize = 1024;

/// The most lengths a table holds.
pub const MAX_LEVELS: usize = 16;

/// The largest table, in bytes ([`PreintegrationTable::build`] refuses larger ones).
pub const MAX_TABLE_BYTES: u64 = 64 << 20;

/// The most tables [`PreintegrationTable::shared`] keeps for reuse.
pub const SHARED_TABLES: usize = 8;

/// The most bytes of tables [`PreintegrationTable::shared`] keeps for reuse: two of the
/// largest. Tables a renderer still holds are not freed by leaving the store, so this bounds
/// only what is kept for a later renderer.
pub const SHARED_BYTES: u64 = 2 * MAX_TABLE_BYTES;

/// Entries per axis for a transfer function over a value range: the smallest power of two
/// that gives the narrowest interval between two control points with different values at
/// least 16 entries, at least [`MIN_TABLE_SIZE`], at most [`MAX_TABLE_SIZE`].
///
/// The table is exact on its grid, but between entries it is interpolated bilinearly, which
/// rounds the function's corners (its control points) over one entry, as a post-classification
/// table of that many entries would: for the CT preset at 256 entries that measured 2.2e-3 max
/// against the f64 reference on the ray caster, at 512 half of it (the ray caster's bound
/// is 2e-3). With 16 entries to the narrowest piece, the CT and bone presets get 512, MRI 256.
///
/// The resolution follows the transfer function, not the data's bit depth: the table is
/// interpolated bilinearly between its entries for any scalar, so 16-bit data needs no more
/// entries than 8-bit data does for the same function; a function with a band one
/// thousandth of the value range wide (common for 16-bit CT windows) gets 1024.
pub fn table_size(tf: &TransferFunction, value_range: (f64, f64)) -> usize {
    let (lo, hi) = value_range;
    let width = hi - lo;
    if !(width > 0.0 && width.is_finite()) {
        return MIN_TABLE_SIZE;
    }
    let narrowest = tf
        .points()
        .windows(2)
        .map(|w| w[1].value - w[0].value)
        .filter(|&g| g > 0.0)
        .map(|g| g.min(width))
        .fold(width, f64::min);
    let wanted = (16.0 * width / narrowest).ceil().min(MAX_TABLE_SIZE as f64) as usize;
    wanted
        .next_power_of_two()
        .clamp(MIN_TABLE_SIZE, MAX_TABLE_SIZE)
}

/// The slab lengths a table of `size` entries per axis holds for lengths in `[lo, hi]` (world
/// units): one when they are equal (to f64 rounding), else evenly spaced levels no more than
/// 2% of `lo` apart, at most [`MAX_LEVELS`] and at most as many as keep the table within
/// [`MAX_TABLE_BYTES`] (4 at 1024 entries; fewer levels interpolate the colour over longer
/// steps of length). Fails when a length is not finite and positive or `hi < lo`.
pub fn table_lengths(lo: f64, hi: f64, size: usize) -> Result<Vec<f64>> {
    if !(lo > 0.0 && lo.is_finite() && hi.is_finite() && hi >= lo) {
        return Err(Error::param(
            "slab length",
            format!("[{lo}, {hi}] is not a range of finite positive lengths"),
        ));
    }
    if hi - lo <= 1e-12 * hi {
        return Ok(vec![lo]);
    }
    let fit = (MAX_TABLE_BYTES / (size.max(1) * size.max(1) * 16) as u64).max(2) as usize;
    let levels =
        (((hi - lo) / (0.02 * lo) - 1e-9).ceil() as usize + 1).clamp(2, MAX_LEVELS.min(fit));
    Ok((0..levels)
        .map(|m| lo + (hi - lo) * m as f64 / (levels - 1) as f64)
        .collect())
}

/// Colour and extinction of `tf` at value `v` (data units), the extinction for opacity unit
/// distance `d0`, capped as the post-classification table caps it.
fn classify(tf: &TransferFunction, v: f64, d0: f64) -> ([f64; 3], f64) {
    let (c, a) = tf.eval(v);
    (c, optics::extinction(a, d0).min(MAX_EXTINCTION / d0))
}

/// The mean extinction of `tf` over the values between `a` and `b` (data units), on which the
/// function is linear in opacity: `-ln(1 - alpha)` integrated exactly
/// (`∫ ln y dy = y ln y - y`, `y = 1 - alpha`), capped as [`classify`] caps it, so the table's
/// opacities carry no quadrature error.
fn mean_extinction(tf: &TransferFunction, a: f64, b: f64, d0: f64) -> f64 {
    let cap = MAX_EXTINCTION / d0;
    let (ya, yb) = (1.0 - tf.eval(a).1, 1.0 - tf.eval(b).1);
    if (ya - yb).abs() < 1e-6 * ya.max(yb) || ya <= 0.0 || yb <= 0.0 {
        return classify(tf, 0.5 * (a + b), d0).1;
    }
    let f = |y: f64| y * y.ln() - y;
    let mean = (f(yb) - f(ya)) / (yb - ya);
    (-mean / d0).clamp(0.0, cap)
}

/// One step of a sub-slab: the function is linear in colour between its ends `c0` and `c1`,
/// and `sigma` is its exact mean extinction; `share` is its part of the interval between two
/// grid values.
#[derive(Clone, Copy, Debug)]
struct Step {
    c0: [f64; 3],
    c1: [f64; 3],
    sigma: f64,
    share: f64,
}

/// `1 - e^-x`: by its series below `x = 1/64` (truncation `x^6 / 720`, 1e-14 relative; most of
/// a table's steps are that thin, and the series is several times cheaper than `expm1`), else
/// `-expm1(-x)`.
#[inline]
fn step_opacity(x: f64) -> f64 {
    if x < 1.0 / 64.0 {
        x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0))))
    } else {
        -(-x).exp_m1()
    }
}

/// `∫0^1 u x e^(-x u) du = alpha / x - (1 - alpha)` with `alpha = 1 - e^-x`: the weight of the
/// colour's rise across a step of optical depth `x` (the step's colour is
/// `c0 alpha + (c1 - c0) ramp_weight`), by its series where the closed form cancels.
fn ramp_weight(x: f64, alpha: f64) -> f64 {
    if x < 1e-3 {
        x * (0.5 - x * (1.0 / 3.0 - x * 0.125))
    } else {
        alpha / x - (1.0 - alpha)
    }
}

/// Where the path from value `from` to value `to` (data units) meets the transfer function's
/// control points, as increasing fractions of the path in `[0, 1]`, its ends included: the
/// function is linear in colour and opacity between two of them. Just the ends for an empty
/// or non-finite path.
fn breaks(tf: &TransferFunction, from: f64, to: f64) -> Vec<f64> {
    let mut out = vec![0.0, 1.0];
    let ds = to - from;
    if ds != 0.0 && ds.is_finite() {
        out.extend(
            tf.points()
                .iter()
                .map(|p| (p.value - from) / ds)
                .filter(|&u| u > 0.0 && u < 1.0),
        );
        out.sort_by(f64::total_cmp);
    }
    out
}

/// A slab's integral: premultiplied colour, transmittance and optical depth.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Slab {
    c: [f64; 3],
    t: f64,
    tau: f64,
}

impl Slab {
    const EMPTY: Slab = Slab {
        c: [0.0; 3],
        t: 1.0,
        tau: 0.0,
    };

    /// `self` in front of `back`.
    #[inline]
    fn then(self, back: Slab) -> Slab {
        Slab {
            c: [
                self.c[0] + self.t * back.c[0],
                self.c[1] + self.t * back.c[1],
                self.c[2] + self.t * back.c[2],
            ],
            t: self.t * back.t,
            tau: self.tau + back.tau,
        }
    }

    /// A step of length `dt` with colour `c` and extinction `sigma` behind `self`.
    #[inline]
    fn step(mut self, c: [f64; 3], sigma: f64, dt: f64) -> Slab {
        let x = sigma * dt;
        let a = -(-x).exp_m1();
        for (acc, ci) in self.c.iter_mut().zip(c) {
            *acc += self.t * ci * a;
        }
        self.t *= 1.0 - a;
        self.tau += x;
        self
    }

    fn alpha(&self) -> f64 {
        -(-self.tau).exp_m1()
    }
}

/// The exact integral of a slab of length `length` (world units) whose scalar runs linearly
/// from `front` to `back` (data units) under `tf` with opacity unit distance `d0`: premultiplied
/// colour and opacity, in f64. The brute-force oracle of the table, and the CPU reference's
/// pre-integrated slabs.
///
/// The scalar path is cut at the function's control points (it is linear in colour and
/// opacity between them) and each piece into midpoint steps no more than 1/4096 of the
/// function's span of values apart (at least `min_steps` in all), composited front to back
/// with each step's exact exponential attenuation. Extinction is not capped (an opaque point
/// stays opaque).
pub fn slab(
    tf: &TransferFunction,
    d0: f64,
    front: f64,
    back: f64,
    length: f64,
    min_steps: usize,
) -> ([f64; 3], f64) {
    if length.is_nan() || length <= 0.0 {
        return ([0.0; 3], 0.0);
    }
    let points = tf.points();
    let span = (points[points.len() - 1].value - points[0].value).max(0.0);
    let ds = back - front;
    if ds == 0.0 || !ds.is_finite() {
        let (c, a) = tf.eval(front);
        let alpha = optics::segment_opacity(optics::extinction(a, d0), length);
        return (c.map(|ci| ci * alpha), alpha);
    }
    let breaks = breaks(tf, front, back);
    let fine = if span > 0.0 { span / 4096.0 } else { ds.abs() };
    let mut acc = Slab::EMPTY;
    for w in breaks.windows(2) {
        let (u0, u1) = (w[0], w[1]);
        let share = u1 - u0;
        if share <= 0.0 {
            continue;
        }
        let steps = ((share * ds.abs() / fine).ceil() as usize)
            .max((share * min_steps as f64).ceil() as usize)
            .max(1);
        let du = share / steps as f64;
        for m in 0..steps {
            let u = u0 + (m as f64 + 0.5) * du;
            let (c, a) = tf.eval(front + u * ds);
            acc = acc.step(c, optics::extinction(a, d0), du * length);
        }
    }
    (acc.c, 1.0 - acc.t)
}

/// A pre-integrated table for one transfer function, value range, opacity unit distance and
/// set of slab lengths; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct PreintegrationTable {
    size: usize,
    lengths: Vec<f64>,
    /// `size * size * levels` texels, front index fastest, then back index, then length:
    /// colour per unit opacity (rgb) and mean extinction per world unit (a).
    texels: Vec<[f32; 4]>,
    build_time: Duration,
}

impl PreintegrationTable {
    /// Builds the table of `size` entries per axis over `value_range` (data units) for the
    /// slab `lengths` (world units, increasing and evenly spaced: [`table_lengths`]).
    pub fn build(
        tf: &TransferFunction,
        value_range: (f64, f64),
        d0: f64,
        size: usize,
        lengths: &[f64],
    ) -> Result<PreintegrationTable> {
        let start = Instant::now();
        if !(2..=MAX_TABLE_SIZE).contains(&size) {
            return Err(Error::param(
                "pre-integration table",
                format!("{size} entries per axis; use 2 to {MAX_TABLE_SIZE}"),
            ));
        }
        if lengths.is_empty() || lengths.len() > MAX_LEVELS {
            return Err(Error::param(
                "pre-integration table",
                format!("{} lengths; use 1 to {MAX_LEVELS}", lengths.len()),
            ));
        }
        if let Some(l) = lengths.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(Error::param(
                "pre-integration table",
                format!("slab length {l} is not finite and positive"),
            ));
        }
        if !(d0.is_finite() && d0 > 0.0) {
            return Err(Error::param(
                "pre-integration table",
                format!("opacity unit distance {d0} is not finite and positive"),
            ));
        }
        let bytes = (size * size * lengths.len()) as u64 * 16;
        if bytes > MAX_TABLE_BYTES {
            return Err(Error::param(
                "pre-integration table",
                format!(
                    "{size}^2 entries x {} lengths is {bytes} bytes; at most {MAX_TABLE_BYTES}",
                    lengths.len()
                ),
            ));
        }
        let (lo, hi) = value_range;
        let value = |x: f64| {
            if hi > lo {
                lo + (hi - lo) * x
            } else {
                lo
            }
        };
        let n = size;
        let last = (n - 1) as f64;
        let grid: Vec<([f64; 3], f64)> = (0..n)
            .map(|i| classify(tf, value(i as f64 / last), d0))
            .collect();
        // Steps of each interval between grid values, cut at the control points inside it
        // (the function is linear between them).
        let mut sub: Vec<Vec<Step>> = Vec::with_capacity(n - 1);
        for k in 0..n - 1 {
            let (a, b) = (value(k as f64 / last), value((k + 1) as f64 / last));
            let mut steps = Vec::with_capacity(SUBSTEPS + 2);
            for w in breaks(tf, a, b).windows(2) {
                let share = w[1] - w[0];
                if share <= 0.0 {
                    continue;
                }
                // More steps where the extinction changes fast (the step's colour weighting
                // assumes it constant): at most a 5% change of 1 - alpha per step.
                let (y0, y1) = (
                    1.0 - tf.eval(a + (b - a) * w[0]).1,
                    1.0 - tf.eval(a + (b - a) * w[1]).1,
                );
                let change = if y0 > 0.0 && y1 > 0.0 {
                    (y0 / y1).ln().abs() / 0.05
                } else {
                    MAX_STEPS as f64
                };
                let m = ((share * SUBSTEPS as f64).max(change).ceil() as usize).clamp(1, MAX_STEPS);
                for j in 0..m {
                    let u0 = w[0] + share * j as f64 / m as f64;
                    let u1 = w[0] + share * (j + 1) as f64 / m as f64;
                    let (v0, v1) = (a + (b - a) * u0, a + (b - a) * u1);
                    let sigma = mean_extinction(tf, v0, v1, d0);
                    steps.push(Step {
                        c0: tf.eval(v0).0,
                        c1: tf.eval(v1).0,
                        sigma,
                        share: share / m as f64,
                    });
                }
            }
            sub.push(steps);
        }
        let mut texels = Vec::new();
        crate::error::try_reserve(&mut texels, bytes, "the pre-integration table")?;
        texels.resize(n * n * lengths.len(), [0.0f32; 4]);
        for (level, &length) in lengths.iter().enumerate() {
            let plane = &mut texels[level * n * n..(level + 1) * n * n];
            // Diagonal d: entries (i, i + d) and (i + d, i), all with sub-slabs of length
            // length / d.
            let diagonals: Vec<(Vec<Slab>, Vec<Slab>)> = (1..n)
                .into_par_iter()
                .map(|d| diagonal(&sub, d, length))
                .collect();
            // A constant value: its own colour and extinction, whatever the length.
            for (i, &(c, sigma)) in grid.iter().enumerate() {
                plane[i * n + i] = [c[0] as f32, c[1] as f32, c[2] as f32, sigma as f32];
            }
            for (d, (up, down)) in (1..n).zip(diagonals) {
                for (i, s) in up.into_iter().enumerate() {
                    // Front v_i, back v_{i+d}: texel (x = i, y = i + d).
                    let mid = midpoint_colour(&grid, i, i + d);
                    plane[(i + d) * n + i] = texel(s, mid, length);
                }
                for (i, s) in down.into_iter().enumerate() {
                    // Front v_{i+d}, back v_i.
                    let mid = midpoint_colour(&grid, i, i + d);
                    plane[i * n + i + d] = texel(s, mid, length);
                }
            }
        }
        Ok(PreintegrationTable {
            size,
            lengths: lengths.to_vec(),
            texels,
            build_time: start.elapsed(),
        })
    }

    /// The table [`PreintegrationTable::build`] gives for these arguments, built once and
    /// shared: a table built before with the same inputs, to the bit, while it is among the
    /// last [`SHARED_TABLES`] built (at most [`SHARED_BYTES`]), else a new one, kept. Safe to
    /// call from several threads; two that ask for the same new table at once may both build
    /// it. Errors are [`PreintegrationTable::build`]'s, and are not kept.
    ///
    /// ```
    /// # fn main() -> volslice::Result<()> {
    /// use volslice::scene::preintegration::PreintegrationTable;
    /// use volslice::TransferFunction;
    /// let tf = TransferFunction::ramp(0.0, 1.0, 0.5)?;
    /// let a = PreintegrationTable::shared(&tf, (0.0, 1.0), 1.0, 64, &[0.5])?;
    /// // The same points, value range, unit distance, entries and lengths: the same table.
    /// let b = PreintegrationTable::shared(&tf.clone(), (0.0, 1.0), 1.0, 64, &[0.5])?;
    /// assert_eq!(a.texels(), b.texels());
    /// # Ok(()) }
    /// ```
    pub fn shared(
        tf: &TransferFunction,
        value_range: (f64, f64),
        d0: f64,
        size: usize,
        lengths: &[f64],
    ) -> Result<Arc<PreintegrationTable>> {
        SHARED.get_or_build(tf, value_range, d0, size, lengths)
    }

    /// Entries per axis.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The slab lengths, one per level.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }

    /// The texels: `size^2` per length, front index fastest, then back index; colour per unit
    /// opacity (rgb) and mean extinction per world unit (a).
    pub fn texels(&self) -> &[[f32; 4]] {
        &self.texels
    }

    /// How long [`PreintegrationTable::build`] took (for a table from
    /// [`PreintegrationTable::shared`], the build that made it).
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// Premultiplied colour and opacity of a slab from normalised `front` to `back` of
    /// `length`, interpolated as the shaders interpolate (`preint_slab` in
    /// `shaders/common.wgsl`), in f64.
    pub fn lookup(&self, front: f64, back: f64, length: f64) -> ([f64; 3], f64) {
        let n = self.size;
        let last = (n - 1) as f64;
        let level = self.level(length);
        let fetch = |x: usize, y: usize, m: usize| self.texels[(m * n + y) * n + x];
        let bilinear = |m: usize| {
            let fx = front.clamp(0.0, 1.0) * last;
            let fy = back.clamp(0.0, 1.0) * last;
            let (x0, y0) = (
                (fx.floor() as usize).min(n - 1),
                (fy.floor() as usize).min(n - 1),
            );
            let (x1, y1) = ((x0 + 1).min(n - 1), (y0 + 1).min(n - 1));
            let (wx, wy) = (fx - x0 as f64, fy - y0 as f64);
            let mut out = [0.0; 4];
            for (k, o) in out.iter_mut().enumerate() {
                let a = f64::from(fetch(x0, y0, m)[k]);
                let b = f64::from(fetch(x1, y0, m)[k]);
                let c = f64::from(fetch(x0, y1, m)[k]);
                let d = f64::from(fetch(x1, y1, m)[k]);
                *o = (a + (b - a) * wx) + ((c + (d - c) * wx) - (a + (b - a) * wx)) * wy;
            }
            out
        };
        let (m0, m1, w) = level;
        let a = bilinear(m0);
        let b = bilinear(m1);
        let colour = [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * w);
        let alpha = optics::segment_opacity(a[3].max(0.0), length);
        (colour.map(|c| c * alpha), alpha)
    }

    /// Bytes of texels.
    fn bytes(&self) -> u64 {
        std::mem::size_of_val(self.texels.as_slice()) as u64
    }

    /// The two levels around `length` and the weight of the second.
    fn level(&self, length: f64) -> (usize, usize, f64) {
        let m = self.lengths.len();
        if m == 1 {
            return (0, 0, 0.0);
        }
        let (lo, hi) = (self.lengths[0], self.lengths[m - 1]);
        let x = ((length - lo) / (hi - lo)).clamp(0.0, 1.0) * (m - 1) as f64;
        let m0 = (x.floor() as usize).min(m - 2);
        (m0, m0 + 1, x - m0 as f64)
    }
}

/// Everything [`PreintegrationTable::build`] reads, to the bit: the transfer function's
/// control points (all of it that `eval` and `breaks` see; its own opacity unit distance is
/// resolved into `d0` by the caller), the value range, `d0`, the entries and the lengths.
/// Equal keys build equal tables; a key that differs in any bit (`-0.0` against `0.0`
/// included) is another table.
#[derive(Clone, Debug, PartialEq, Eq)]
struct TableKey {
    points: Vec<[u64; 5]>,
    value_range: [u64; 2],
    d0: u64,
    size: usize,
    lengths: Vec<u64>,
}

impl TableKey {
    fn new(
        tf: &TransferFunction,
        value_range: (f64, f64),
        d0: f64,
        size: usize,
        lengths: &[f64],
    ) -> TableKey {
        TableKey {
            points: tf
                .points()
                .iter()
                .map(|p| [p.value, p.color[0], p.color[1], p.color[2], p.opacity].map(f64::to_bits))
                .collect(),
            value_range: [value_range.0.to_bits(), value_range.1.to_bits()],
            d0: d0.to_bits(),
            size,
            lengths: lengths.iter().map(|l| l.to_bits()).collect(),
        }
    }
}

/// The tables [`PreintegrationTable::shared`] hands out.
static SHARED: TableCache = TableCache::new(SHARED_TABLES, SHARED_BYTES);

/// Built tables by [`TableKey`], least recently used first, at most `max_tables` of them and
/// `max_bytes` of texels.
#[derive(Debug)]
struct TableCache {
    max_tables: usize,
    max_bytes: u64,
    slots: Mutex<Vec<(TableKey, Arc<PreintegrationTable>)>>,
}

impl TableCache {
    const fn new(max_tables: usize, max_bytes: u64) -> TableCache {
        TableCache {
            max_tables,
            max_bytes,
            slots: Mutex::new(Vec::new()),
        }
    }

    fn get_or_build(
        &self,
        tf: &TransferFunction,
        value_range: (f64, f64),
        d0: f64,
        size: usize,
        lengths: &[f64],
    ) -> Result<Arc<PreintegrationTable>> {
        let key = TableKey::new(tf, value_range, d0, size, lengths);
        // The slots only ever hold whole entries, so a panic elsewhere leaves them usable.
        {
            let mut slots = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
            if let Some(i) = slots.iter().position(|(k, _)| *k == key) {
                let slot = slots.remove(i);
                let table = slot.1.clone();
                slots.push(slot);
                return Ok(table);
            }
        }
        // Built without the lock held: a caller on one of rayon's workers runs other jobs of
        // the pool while its build waits, and one of them asking for a table would wait on the
        // lock for ever.
        let table = Arc::new(PreintegrationTable::build(
            tf,
            value_range,
            d0,
            size,
            lengths,
        )?);
        let mut slots = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        slots.retain(|(k, _)| *k != key);
        slots.push((key, table.clone()));
        let bytes = |slots: &[(TableKey, Arc<PreintegrationTable>)]| -> u64 {
            slots.iter().map(|(_, t)| t.bytes()).sum()
        };
        while !slots.is_empty() && (slots.len() > self.max_tables || bytes(&slots) > self.max_bytes)
        {
            slots.remove(0);
        }
        Ok(table)
    }
}

/// The texel of a slab: colour per unit opacity and mean extinction. A slab too thin to have
/// a meaningful ratio takes `fallback`, the colour at its midpoint (which the bilinear
/// interpolation then mixes in harmlessly: the opacity there is zero).
fn texel(s: Slab, fallback: [f64; 3], length: f64) -> [f32; 4] {
    let alpha = s.alpha();
    let colour = if alpha > 1e-30 {
        s.c.map(|c| c / alpha)
    } else {
        fallback
    };
    [
        colour[0] as f32,
        colour[1] as f32,
        colour[2] as f32,
        (s.tau / length) as f32,
    ]
}

fn midpoint_colour(grid: &[([f64; 3], f64)], i: usize, j: usize) -> [f64; 3] {
    grid[(i + j) / 2].0
}

/// The windows of diagonal `d`: `(i -> i + d)` and `(i + d -> i)` for `i = 0 .. n - d`.
fn diagonal(sub: &[Vec<Step>], d: usize, length: f64) -> (Vec<Slab>, Vec<Slab>) {
    // Every interval between grid values is a sub-slab of length / d.
    let dt = length / d as f64;
    let mut forward = Vec::with_capacity(sub.len());
    let mut backward = Vec::with_capacity(sub.len());
    let mut weights = Vec::with_capacity(2 * SUBSTEPS);
    for steps in sub {
        if steps.iter().all(|st| st.sigma == 0.0) {
            forward.push(Slab::EMPTY);
            backward.push(Slab::EMPTY);
            continue;
        }
        // The steps' attenuation serves both directions.
        weights.clear();
        weights.extend(steps.iter().map(|st| {
            let x = st.sigma * st.share * dt;
            let alpha = step_opacity(x);
            (alpha, ramp_weight(x, alpha), x)
        }));
        let fold = |acc: Slab, c0: [f64; 3], c1: [f64; 3], (alpha, g, x): (f64, f64, f64)| Slab {
            c: [0, 1, 2].map(|k| acc.c[k] + acc.t * (c0[k] * alpha + (c1[k] - c0[k]) * g)),
            t: acc.t * (1.0 - alpha),
            tau: acc.tau + x,
        };
        forward.push(
            steps
                .iter()
                .zip(&weights)
                .fold(Slab::EMPTY, |acc, (st, &w)| fold(acc, st.c0, st.c1, w)),
        );
        // Traversed from the higher grid value to the lower: each step from its far end.
        backward.push(
            steps
                .iter()
                .zip(&weights)
                .rev()
                .fold(Slab::EMPTY, |acc, (st, &w)| fold(acc, st.c1, st.c0, w)),
        );
    }
    let up = windows(&forward, d);
    // Entry (i + d -> i) composes backward[i + d - 1] in front of ... backward[i]: windows
    // of the reversed sequence, read back reversed.
    backward.reverse();
    let mut down = windows(&backward, d);
    down.reverse();
    (up, down)
}

/// The compositions `e[i] then e[i + 1] ... then e[i + d - 1]` for every `i`, from prefix and
/// suffix compositions over blocks of `d` elements: each window is one block's suffix then the
/// next block's prefix, two compositions per element and one per window.
fn windows(e: &[Slab], d: usize) -> Vec<Slab> {
    let len = e.len();
    if d == 0 || d > len {
        return Vec::new();
    }
    let mut suffix = e.to_vec();
    let mut prefix = e.to_vec();
    for start in (0..len).step_by(d) {
        let end = (start + d).min(len);
        for k in start + 1..end {
            prefix[k] = prefix[k - 1].then(e[k]);
        }
        for k in (start..end - 1).rev() {
            suffix[k] = e[k].then(suffix[k + 1]);
        }
    }
    (0..=len - d)
        .map(|i| {
            if i % d == 0 {
                suffix[i]
            } else {
                suffix[i].then(prefix[i + d - 1])
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn band() -> TransferFunction {
        TransferFunction::from_json(
            r#"{"points": [[0, 0,0,0, 0], [0.45, 0.2,0.3,0.9, 0], [0.5, 1,0.8,0.2, 0.9],
                [0.55, 0.9,0.1,0.1, 0], [1, 0,0,0, 0]], "opacity_unit_distance": 1}"#,
        )
        .unwrap()
    }

    #[test]
    fn windows_compose_every_run() {
        let e: Vec<Slab> = (0..11)
            .map(|k| Slab::EMPTY.step([k as f64 / 10.0, 0.5, 1.0], 0.3 + k as f64 * 0.1, 0.7))
            .collect();
        for d in 1..=11 {
            let w = windows(&e, d);
            assert_eq!(w.len(), 12 - d);
            for (i, got) in w.iter().enumerate() {
                let want = e[i..i + d].iter().fold(Slab::EMPTY, |a, &b| a.then(b));
                for k in 0..3 {
                    assert!((got.c[k] - want.c[k]).abs() < 1e-14, "d={d} i={i}");
                }
                assert!((got.t - want.t).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn table_entries_match_the_oracle() {
        let tf = band();
        let n = 64;
        for length in [0.25, 1.0, 4.0] {
            let t = PreintegrationTable::build(&tf, (0.0, 1.0), 1.0, n, &[length]).unwrap();
            let mut worst: f64 = 0.0;
            for i in (0..n).step_by(3) {
                for j in (0..n).step_by(5) {
                    let (fi, fj) = (i as f64 / 63.0, j as f64 / 63.0);
                    let (c, a) = t.lookup(fi, fj, length);
                    let (wc, wa) = slab(&tf, 1.0, fi, fj, length, 4096);
                    let mut e = (a - wa).abs();
                    for k in 0..3 {
                        e = e.max((c[k] - wc[k]).abs());
                    }
                    worst = worst.max(e);
                }
            }
            // Measured 2.0e-5, 7.0e-5 and 2.1e-4 (the colour weighting inside a step of the
            // band's steepest piece at 64 entries): the bound leaves 2.5x.
            assert!(worst < 5e-4, "length {length}: {worst}");
        }
    }

    #[test]
    fn attenuation_inside_the_slab_is_kept() {
        // A constant function: C = c (1 - e^-tau) exactly, where the running-integral
        // shortcut gives c tau.
        let tf = TransferFunction::from_json(r#"{"points": [[0, 1,1,1, 0.5]]}"#).unwrap();
        let t = PreintegrationTable::build(&tf, (0.0, 1.0), 1.0, 16, &[1.0]).unwrap();
        let (c, a) = t.lookup(0.2, 0.7, 1.0);
        assert!(
            (a - 0.5).abs() < 1e-6 && (c[0] - 0.5).abs() < 1e-6,
            "{c:?} {a}"
        );
    }

    /// `band` with `edit` applied to its points.
    fn band_with(
        edit: impl FnOnce(&mut Vec<crate::scene::transfer::ControlPoint>),
    ) -> TransferFunction {
        let mut points = band().points().to_vec();
        edit(&mut points);
        TransferFunction::new(points, None).unwrap()
    }

    #[test]
    fn shared_tables_follow_every_input() {
        let cache = TableCache::new(64, SHARED_BYTES);
        let get = |tf: &TransferFunction, range, d0, size, lengths: &[f64]| {
            let got = cache.get_or_build(tf, range, d0, size, lengths).unwrap();
            let fresh = PreintegrationTable::build(tf, range, d0, size, lengths).unwrap();
            assert_eq!(got.texels(), fresh.texels());
            assert_eq!((got.size(), got.lengths()), (fresh.size(), fresh.lengths()));
            got
        };
        let tf = band();
        let base = get(&tf, (0.0, 1.0), 1.0, 32, &[0.5]);
        // Each a change of one input: another table, never the one kept for `base`.
        let variants = [
            (
                "opacity",
                band_with(|p| p[2].opacity = 0.8),
                (0.0, 1.0),
                1.0,
                32,
                vec![0.5],
            ),
            (
                "colour",
                band_with(|p| p[3].color[1] = 0.2),
                (0.0, 1.0),
                1.0,
                32,
                vec![0.5],
            ),
            (
                "value",
                band_with(|p| p[1].value = 0.44),
                (0.0, 1.0),
                1.0,
                32,
                vec![0.5],
            ),
            ("range", band(), (0.0, 1.5), 1.0, 32, vec![0.5]),
            ("unit distance", band(), (0.0, 1.0), 0.5, 32, vec![0.5]),
            ("entries", band(), (0.0, 1.0), 1.0, 64, vec![0.5]),
            ("length", band(), (0.0, 1.0), 1.0, 32, vec![0.25]),
            ("lengths", band(), (0.0, 1.0), 1.0, 32, vec![0.5, 0.6]),
        ];
        for (what, tf, range, d0, size, lengths) in &variants {
            let other = get(tf, *range, *d0, *size, lengths);
            assert!(!Arc::ptr_eq(&base, &other), "{what}");
            if other.texels().len() == base.texels().len() {
                assert_ne!(other.texels(), base.texels(), "{what} changes no texel");
            }
        }
        // The same inputs: the table kept, for a clone and for the same points made again.
        let again = TransferFunction::from_json(&tf.to_json()).unwrap();
        assert!(Arc::ptr_eq(
            &base,
            &get(&tf.clone(), (0.0, 1.0), 1.0, 32, &[0.5])
        ));
        assert!(Arc::ptr_eq(
            &base,
            &get(&again, (0.0, 1.0), 1.0, 32, &[0.5])
        ));
    }

    #[test]
    fn shared_table_equals_a_fresh_build() {
        let tf = band();
        let lengths = table_lengths(0.5, 0.6, 128).unwrap();
        let fresh = PreintegrationTable::build(&tf, (-1.0, 3.0), 0.7, 128, &lengths).unwrap();
        for _ in 0..2 {
            let shared = PreintegrationTable::shared(&tf, (-1.0, 3.0), 0.7, 128, &lengths).unwrap();
            assert_eq!(shared.size(), fresh.size());
            assert_eq!(shared.lengths(), fresh.lengths());
            assert_eq!(shared.texels(), fresh.texels());
        }
        assert!(PreintegrationTable::shared(&tf, (0.0, 1.0), 1.0, 1, &[1.0]).is_err());
    }

    #[test]
    fn shared_tables_are_bounded() {
        let tf = band();
        let one = |size| (size * size * 16) as u64;
        let cache = TableCache::new(2, SHARED_BYTES);
        let get = |cache: &TableCache, length| {
            cache
                .get_or_build(&tf, (0.0, 1.0), 1.0, 16, &[length])
                .unwrap()
        };
        let a = get(&cache, 1.0);
        let b = get(&cache, 2.0);
        assert!(Arc::ptr_eq(&a, &get(&cache, 1.0)));
        // Three tables in a store of two: the least recently used one (b) leaves.
        let c = get(&cache, 3.0);
        assert!(Arc::ptr_eq(&a, &get(&cache, 1.0)));
        assert!(Arc::ptr_eq(&c, &get(&cache, 3.0)));
        assert!(!Arc::ptr_eq(&b, &get(&cache, 2.0)));
        // A store of one table's bytes keeps one table; a table larger than it, none.
        let cache = TableCache::new(8, one(16));
        let a = get(&cache, 1.0);
        assert!(Arc::ptr_eq(&a, &get(&cache, 1.0)));
        get(&cache, 2.0);
        assert!(!Arc::ptr_eq(&a, &get(&cache, 1.0)));
        let big = |cache: &TableCache| {
            cache
                .get_or_build(&tf, (0.0, 1.0), 1.0, 32, &[1.0])
                .unwrap()
        };
        let d = big(&cache);
        assert!(!Arc::ptr_eq(&d, &big(&cache)));
        assert!(cache.slots.lock().unwrap().is_empty());
    }

    #[test]
    fn sizes_follow_the_narrowest_piece() {
        assert_eq!(table_size(&band(), (0.0, 1.0)), 512);
        let narrow = TransferFunction::from_json(
            r#"{"points": [[0, 0,0,0, 0], [0.5, 1,1,1, 0], [0.501, 1,1,1, 1]]}"#,
        )
        .unwrap();
        assert_eq!(table_size(&narrow, (0.0, 1.0)), MAX_TABLE_SIZE);
        assert_eq!(table_lengths(1.0, 1.0, 256).unwrap(), vec![1.0]);
        let l = table_lengths(1.0, 1.1, 256).unwrap();
        assert_eq!(l.len(), 6);
        assert_eq!(table_lengths(1.0, 2.0, 1024).unwrap().len(), 4);
        assert!(table_lengths(0.0, 1.0, 256).is_err());
    }
}
