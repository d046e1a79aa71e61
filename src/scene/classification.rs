//! Which classification a scene gets: [`ClassificationChoice::Auto`] (the default of every
//! method) picks post-classified samples or pre-integrated slabs from what decides between
//! them, measured on the scene's own data.
//!
//! # The rule
//!
//! Both classifications sample the same points and differ only in what one step of length
//! `L` between two samples adds. Post-classification takes the transfer function at one point
//! for the whole step: it is a midpoint rule for `sigma(s(t))`, whose error grows with how
//! much the transfer function *changes over the values the data crosses in one step*
//! (`sigma''(s) s'^2`, where a narrow band that the data crosses within a step is missed or
//! hit whole) and with the data's own curvature (`sigma'(s) s''`). Pre-integration integrates
//! the transfer function exactly for data linear between the two samples: its error comes
//! only from how much *the data curves within a step* (`sigma'(s) s''`, twice the midpoint
//! rule's share and of the other sign; and the table's resolution). A smooth transfer function
//! over curved data favours post-classification by about 6 dB, a narrow band pre-integration
//! by 10 dB or more (T1 head, view-aligned: docs/OPTIONS.md).
//!
//! [`estimate_step_errors`] measures both per-step errors directly instead of modelling them:
//! at [`SAMPLES`] points spread over the volume (a scrambled 3D lattice, the same for every
//! call) with directions spread over the sphere, the step of length `L` centred there is
//! integrated three ways: post-classified at its midpoint, pre-integrated for the scalar
//! linear between its ends ([`preintegration::slab`], exact for the transfer function), and
//! as the reference does at [`SUBSTEPS`] times finer (sub-steps pre-integrated between
//! trilinear samples: exact in the transfer function, the data linear over 1/16 of a step).
//! Each classification's error per channel of premultiplied RGBA has a mean (a bias: a
//! pre-integrated slab across a sharp edge puts a narrow band's whole opacity into it every
//! time) and a scatter (a post-classified sample hits or misses the band), and a ray adds `n`
//! steps: `n` times the variance plus `(n mean)^2`, with `n` the box's mean chord in steps
//! (fewer where rays saturate first). The smaller error wins; ties and an all-transparent scene
//! keep post-classification (no table to build). What the slicers draw at an angle
//! (axis-aligned slices along the axis are `h / max|d_i|` apart along a ray) is what `L` is per
//! direction ([`StepModel`]).
//!
//! The decision is per scene (volume, transfer function, step), not per frame: it does not
//! depend on the camera, so a rotating view never flips between the two (each method caches
//! it, [`ClassificationCache`]), and it is the better classification over the views, not at
//! every one. Measured (azimuth 33, elevation 12, 2 to 0.25 voxel, against the reference at
//! 0.02 voxel; `examples/convergence.rs`): on the T1 head under its preset and on the CT phantom
//! under a smooth ramp it keeps post-classification (3-10 dB better), on the head under a
//! narrow band it pre-integrates (7-10 dB better); on the CT phantom under the narrow band,
//! whose bone edges jump 1000 HU within a voxel, the two are within 4 dB of each other and
//! which is better depends on the view and the step: it pre-integrates, which gains 12-50 dB
//! looking down an axis and 0.6-2.1 dB at 0.5 and 0.25 voxel here, and loses 1.6-3.6 dB at 1
//! and 2 voxels at this view. Whole rays measured instead (256 isotropic rays, composited with
//! attenuation, against pre-integration at a quarter step: a prototype) chose the same in every
//! case, at 10-20x the cost. The cost, about 5-25 ms on these machines, is
//! paid when the transfer function, the volume or the step change, and is in the decision's
//! one-line reason.

use std::sync::{Arc, Weak};

use glam::DVec3;
use web_time::Instant;

use crate::error::{Error, Result};
use crate::scene::optics;
use crate::scene::preintegration::{self, Classification};
use crate::scene::transfer::{TfVersion, TransferFunction};
use crate::scene::volume::{Volume, VoxelBox};
use crate::scene::Scene;

/// Which classification a method uses: chosen per scene (`Auto`, the default), or fixed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ClassificationChoice {
    /// Post-classified or pre-integrated, whichever has the smaller error at the step
    /// ([module docs](self)).
    #[default]
    Auto,
    /// Always post-classified.
    PostClassified,
    /// Always pre-integrated.
    PreIntegrated,
}

impl ClassificationChoice {
    /// The fixed classification, `None` for `Auto`.
    pub fn fixed(self) -> Option<Classification> {
        match self {
            ClassificationChoice::Auto => None,
            ClassificationChoice::PostClassified => Some(Classification::PostClassified),
            ClassificationChoice::PreIntegrated => Some(Classification::PreIntegrated),
        }
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ClassificationChoice::Auto => "auto",
            ClassificationChoice::PostClassified => Classification::PostClassified.name(),
            ClassificationChoice::PreIntegrated => Classification::PreIntegrated.name(),
        }
    }
}

impl From<Classification> for ClassificationChoice {
    fn from(c: Classification) -> ClassificationChoice {
        match c {
            Classification::PostClassified => ClassificationChoice::PostClassified,
            Classification::PreIntegrated => ClassificationChoice::PreIntegrated,
        }
    }
}

impl std::str::FromStr for ClassificationChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "auto" {
            return Ok(ClassificationChoice::Auto);
        }
        s.parse::<Classification>()
            .map(ClassificationChoice::from)
            .map_err(|_| {
                Error::param(
                    "classification",
                    format!("unknown classification {s:?}; use auto, post or preintegrated"),
                )
            })
    }
}

impl std::fmt::Display for ClassificationChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Points [`estimate_step_errors`] integrates a step at.
pub const SAMPLES: u32 = 4096;

/// Sub-steps of the fine integral each step is measured against.
pub const SUBSTEPS: usize = 16;

/// How long a method's steps are along a ray of direction `d` (unit, box frame) for a sample
/// distance `h`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepModel {
    /// `h` along every ray: the ray caster and view-aligned slicing (planes `h` apart along the
    /// view direction; `h / cos` for the off-centre rays of a perspective camera, a few percent).
    Along,
    /// Slices `h` apart along the box axis the ray is most nearly parallel to: `h / max|d_i|`
    /// along the ray (axis-aligned slicing).
    AxisAligned,
}

impl StepModel {
    fn length(self, h: f64, d: DVec3) -> f64 {
        match self {
            StepModel::Along => h,
            StepModel::AxisAligned => h / d.abs().max_element().max(1e-6),
        }
    }
}

/// What [`estimate_step_errors`] measured: the mean squared error per channel of
/// premultiplied RGBA each classification makes along a ray of `ray_steps` steps, and what it
/// cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepErrors {
    /// Post-classified.
    pub post: f64,
    /// Pre-integrated.
    pub pre: f64,
    /// The steps of a ray the errors add up over: the box's mean chord in steps, fewer where
    /// rays saturate first.
    pub ray_steps: f64,
    /// Points measured (those whose step leaves the box are not counted).
    pub samples: u32,
    /// CPU time the estimate took, in microseconds.
    pub micros: u64,
}

impl StepErrors {
    /// The classification with the smaller error (post-classification on a tie: no table).
    pub fn better(&self) -> Classification {
        if self.pre < self.post {
            Classification::PreIntegrated
        } else {
            Classification::PostClassified
        }
    }
}

/// A resolved classification and, for `Auto`, what it was chosen from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassificationDecision {
    /// What the frame used.
    pub chosen: Classification,
    /// The estimate behind an `Auto` choice; `None` where the classification was fixed.
    pub estimate: Option<StepErrors>,
}

impl ClassificationDecision {
    /// A fixed classification.
    pub fn fixed(c: Classification) -> ClassificationDecision {
        ClassificationDecision {
            chosen: c,
            estimate: None,
        }
    }

    /// The classification an estimate finds better (`auto`), with the estimate.
    pub fn estimated(estimate: StepErrors) -> ClassificationDecision {
        ClassificationDecision {
            chosen: estimate.better(),
            estimate: Some(estimate),
        }
    }

    /// One line saying what was chosen and why, e.g. `preintegrated (auto: ray RMS error pre
    /// 2.1e-4 < post 8.3e-4 over 120 steps; 4096 points; 14.2 ms)` (no commas: it goes into
    /// CSV cells).
    pub fn reason(&self) -> String {
        match &self.estimate {
            None => format!("{} (fixed)", self.chosen.name()),
            Some(e) => {
                let (a, b, op) = if self.chosen.is_preintegrated() {
                    ("pre", "post", if e.pre < e.post { "<" } else { "=" })
                } else {
                    ("post", "pre", if e.post < e.pre { "<" } else { "<=" })
                };
                let rms = |x: f64| x.sqrt();
                let (ea, eb) = if self.chosen.is_preintegrated() {
                    (rms(e.pre), rms(e.post))
                } else {
                    (rms(e.post), rms(e.pre))
                };
                format!(
                    "{} (auto: ray RMS error {a} {ea:.2e} {op} {b} {eb:.2e} over {:.0} steps; {} \
                     points; {:.1} ms)",
                    self.chosen.name(),
                    e.ray_steps,
                    e.samples,
                    e.micros as f64 / 1e3
                )
            }
        }
    }
}

/// The i-th of `n` points of a scrambled lattice in `[0, 1)^d`: the additive recurrence of the
/// generalised golden ratio (R-sequence), which spreads any prefix evenly.
fn lattice(i: u32, d: usize) -> f64 {
    // The real root of x^6 = x + 1: coordinate k of point i is frac(1/2 + (i + 1) / PHI5^(k + 1)).
    const PHI5: f64 = 1.167_303_978_261_418_7;
    let alpha = 1.0 / PHI5.powi(d as i32 + 1);
    (0.5 + alpha * f64::from(i + 1)).fract()
}

/// Estimates the per-step error of both classifications for `volume` under `tf` (opacity unit
/// distance `d0`) at sample distance `h` (world units), with the method's step lengths
/// (`model`); see the [module docs](self). Points whose step reaches past the voxels `volume`
/// holds ([`Volume::held`]) are not measured.
pub fn estimate_step_errors(
    volume: &Volume,
    tf: &TransferFunction,
    d0: f64,
    h: f64,
    model: StepModel,
) -> StepErrors {
    let start = Instant::now();
    let sums = step_sums(volume, volume.held(), tf, d0, h, model);
    sums.errors(volume.extent(), start.elapsed().as_micros() as u64)
}

/// The sums behind [`estimate_step_errors`] over the points whose centre lies in `core` (a box
/// of voxels, half-open; its faces on the volume's own faces reach past them): the parts of a
/// volume that tile it measure every point once between them, each from the voxels it holds
/// (its part and an apron of at least half a step), and their sums (`+=`) are
/// the whole volume's (added element-wise in [`StepSums::to_array`]).
pub fn step_sums(
    volume: &Volume,
    core: VoxelBox,
    tf: &TransferFunction,
    d0: f64,
    h: f64,
    model: StepModel,
) -> StepSums {
    let lo = volume.box_min();
    let ext = volume.extent();
    let held = volume.held();
    let dims = volume.dims();
    let d0 = if d0 > 0.0 { d0 } else { volume.min_spacing() };
    // Per classification: the sums of the signed error per channel and of its square.
    let (mut post, mut pre) = (Moments::default(), Moments::default());
    let (mut n, mut active, mut depth) = (0u32, 0u32, 0.0f64);
    let mut values = [0.0; SUBSTEPS + 1];
    let mut mean_length = 0.0;
    for i in 0..SAMPLES {
        let u = DVec3::new(lattice(i, 0), lattice(i, 1), lattice(i, 2));
        let p = lo + u * ext;
        // Directions uniform over the sphere from two more lattice coordinates.
        let z = 2.0 * lattice(i, 3) - 1.0;
        let phi = std::f64::consts::TAU * lattice(i, 4);
        let r = (1.0 - z * z).max(0.0).sqrt();
        let d = DVec3::new(r * phi.cos(), r * phi.sin(), z);
        let len = model.length(h, d);
        let a = p - 0.5 * len * d;
        let b = p + 0.5 * len * d;
        let voxels =
            |q: DVec3| (q - lo) / ext * DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
        let inside = |q: DVec3| {
            let v = voxels(q);
            (0..3).all(|k| v[k] >= f64::from(held.lo[k]) && v[k] <= f64::from(held.hi[k]))
        };
        // The same expression for every part: u is the point's fraction of the box.
        let c = u * DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
        let centred = (0..3).all(|k| {
            (core.lo[k] == 0 || c[k] >= f64::from(core.lo[k]))
                && (core.hi[k] == dims[k] || c[k] < f64::from(core.hi[k]))
        });
        if !centred || !inside(a) || !inside(b) {
            continue;
        }
        for (k, v) in values.iter_mut().enumerate() {
            *v = volume.sample(a + (b - a) * (k as f64 / SUBSTEPS as f64));
        }
        n += 1;
        mean_length += len;
        // The fine integral: sub-steps pre-integrated between trilinear samples.
        let sub = len / SUBSTEPS as f64;
        let (mut c, mut t) = ([0.0; 3], 1.0);
        for w in values.windows(2) {
            let (sc, sa) = preintegration::slab(tf, d0, w[0], w[1], sub, 1);
            for k in 0..3 {
                c[k] += t * sc[k];
            }
            t *= 1.0 - sa;
        }
        let fine = [c[0], c[1], c[2], 1.0 - t];
        if fine[3] > 0.0 {
            active += 1;
            depth += -(t.max(1e-300)).ln();
        }
        // Post-classified: the midpoint's classification for the whole step.
        let (mc, ma) = tf.eval(volume.sample(p));
        let alpha = optics::segment_opacity(optics::extinction(ma, d0), len);
        post.add([mc[0] * alpha, mc[1] * alpha, mc[2] * alpha, alpha], fine);
        // Pre-integrated: the scalar linear between the step's ends.
        let (pc, pa) = preintegration::slab(tf, d0, values[0], values[SUBSTEPS], len, 1);
        pre.add([pc[0], pc[1], pc[2], pa], fine);
    }
    StepSums {
        post,
        pre,
        points: f64::from(n),
        active: f64::from(active),
        depth,
        length: mean_length,
    }
}

/// What [`step_sums`] adds up over its points, to be added over the parts of a volume.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepSums {
    post: Moments,
    pre: Moments,
    points: f64,
    /// Points whose step is visible (the fine integral's opacity above 0).
    active: f64,
    /// The fine integral's optical depth summed over the active points.
    depth: f64,
    /// Step lengths summed.
    length: f64,
}

/// The sums of two parts' points: element-wise.
impl std::ops::AddAssign for StepSums {
    fn add_assign(&mut self, other: StepSums) {
        let (mut a, b) = (self.to_array(), other.to_array());
        for (x, y) in a.iter_mut().zip(b) {
            *x += y;
        }
        *self = StepSums::from_array(a);
    }
}

/// Values in [`StepSums::to_array`].
pub const STEP_SUMS_LEN: usize = 20;

impl StepSums {
    /// The sums as numbers (for a reduction across processes), and back.
    pub fn to_array(&self) -> [f64; STEP_SUMS_LEN] {
        let mut a = [0.0; STEP_SUMS_LEN];
        a[0..4].copy_from_slice(&self.post.sum);
        a[4..8].copy_from_slice(&self.post.square);
        a[8..12].copy_from_slice(&self.pre.sum);
        a[12..16].copy_from_slice(&self.pre.square);
        a[16..20].copy_from_slice(&[self.points, self.active, self.depth, self.length]);
        a
    }

    /// [`StepSums::to_array`]'s inverse.
    pub fn from_array(a: [f64; STEP_SUMS_LEN]) -> StepSums {
        let four = |i: usize| [a[i], a[i + 1], a[i + 2], a[i + 3]];
        StepSums {
            post: Moments {
                sum: four(0),
                square: four(4),
            },
            pre: Moments {
                sum: four(8),
                square: four(12),
            },
            points: a[16],
            active: a[17],
            depth: a[18],
            length: a[19],
        }
    }

    /// The errors along a ray of a box of `extent` (world units): the box's mean chord (4 V /
    /// S, Cauchy's formula) in steps, each step visible with the measured frequency; a ray
    /// stops adding once its transmittance is down to 5% (optical depth 3), after 3 over the
    /// mean visible step's optical depth visible steps. `micros` is what measuring cost.
    pub fn errors(&self, extent: DVec3, micros: u64) -> StepErrors {
        let m = self.points.max(1.0);
        let (x, y, z) = (extent.x, extent.y, extent.z);
        let chord = 4.0 * x * y * z / (2.0 * (x * y + y * z + z * x));
        let steps = chord / (self.length / m).max(f64::MIN_POSITIVE);
        let f = self.active / m;
        let saturating = if self.depth > 0.0 {
            3.0 / (self.depth / self.active) / f
        } else {
            f64::INFINITY
        };
        let ray_steps = steps.min(saturating).max(1.0);
        StepErrors {
            post: self.post.ray_error(m, ray_steps),
            pre: self.pre.ray_error(m, ray_steps),
            ray_steps,
            samples: self.points as u32,
            micros,
        }
    }
}

/// The first two moments of one classification's per-step error over premultiplied RGBA.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Moments {
    sum: [f64; 4],
    square: [f64; 4],
}

impl Moments {
    fn add(&mut self, got: [f64; 4], want: [f64; 4]) {
        for k in 0..4 {
            let e = got[k] - want[k];
            self.sum[k] += e;
            self.square[k] += e * e;
        }
    }

    /// The mean squared error per channel of the sum of `steps` independent steps whose
    /// errors have these moments over `n` points: `steps` times the variance plus the square
    /// of `steps` times the mean. A bias adds up along a ray where scatter partly cancels.
    fn ray_error(&self, n: f64, steps: f64) -> f64 {
        (0..4)
            .map(|k| {
                let mean = self.sum[k] / n;
                let var = (self.square[k] / n - mean * mean).max(0.0);
                steps * var + (steps * mean).powi(2)
            })
            .sum::<f64>()
            / 4.0
    }
}

/// What a method's decision was made for: the volume (by identity), the transfer function,
/// the opacity unit distance and the step.
#[derive(Debug)]
struct DecidedFor {
    volume: Weak<Volume>,
    tf: TfVersion,
    d0: f64,
    h: f64,
    model: StepModel,
}

/// One method's classification, decided again only when the volume, the transfer function,
/// its opacity unit distance or the sample distance change. The last [`CACHED_DECISIONS`]
/// decisions are kept, so that a viewer alternating between its still and its moving sample
/// distance decides each once.
#[derive(Debug, Default)]
pub struct ClassificationCache {
    /// Most recently used last.
    decided: Vec<(DecidedFor, ClassificationDecision)>,
}

/// Decisions a [`ClassificationCache`] keeps.
pub const CACHED_DECISIONS: usize = 4;

impl ClassificationCache {
    /// The classification of `scene` at sample distance `h` for `choice` (`Auto`: the scene's
    /// own decision where it has one, [`Scene::with_classification`], else decided by
    /// [`estimate_step_errors`] with `model`, cached).
    pub fn resolve(
        &mut self,
        choice: ClassificationChoice,
        scene: &Scene,
        h: f64,
        model: StepModel,
    ) -> ClassificationDecision {
        if let Some(c) = choice.fixed() {
            return ClassificationDecision::fixed(c);
        }
        if let Some(decided) = scene.classification() {
            return decided;
        }
        let arc: &Arc<Volume> = scene.volume_arc();
        let tf = scene.transfer_function();
        let d0 = scene.opacity_unit_distance();
        // Decisions for a volume no longer held can never match again.
        self.decided.retain(|(k, _)| k.volume.strong_count() > 0);
        let found = self.decided.iter().position(|(k, _)| {
            k.volume.upgrade().is_some_and(|v| Arc::ptr_eq(&v, arc))
                && k.tf == tf.version()
                && k.d0 == d0
                && k.h == h
                && k.model == model
        });
        if let Some(i) = found {
            let entry = self.decided.remove(i);
            let decision = entry.1;
            self.decided.push(entry);
            return decision;
        }
        let estimate = estimate_step_errors(scene.volume(), tf, d0, h, model);
        let decision = ClassificationDecision::estimated(estimate);
        if self.decided.len() == CACHED_DECISIONS {
            self.decided.remove(0);
        }
        self.decided.push((
            DecidedFor {
                volume: Arc::downgrade(arc),
                tf: tf.version(),
                d0,
                h,
                model,
            },
            decision,
        ));
        decision
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::volume::ScalarData;

    fn ramp_volume(n: u32, curved: bool) -> Volume {
        let mut data = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let x = f64::from(i) / f64::from(n - 1);
                    let y = f64::from(j) / f64::from(n - 1);
                    let z = f64::from(k) / f64::from(n - 1);
                    let r2 = (x - 0.5).powi(2) + (y - 0.5).powi(2) + (z - 0.5).powi(2);
                    let v = if curved {
                        255.0 * (1.0 - 2.0 * r2)
                    } else {
                        255.0 * x
                    };
                    data.push(v as f32);
                }
            }
        }
        Volume::new([n; 3], [1.0; 3], ScalarData::F32(data)).unwrap()
    }

    fn tf(json: &str) -> TransferFunction {
        TransferFunction::from_json(json).unwrap()
    }

    #[test]
    fn a_narrow_band_chooses_preintegration() {
        // Data crossing 255/31 values per voxel: a band 4 values wide is crossed in half a
        // voxel, which midpoint samples one voxel apart hit or miss.
        let v = ramp_volume(32, false);
        let band = tf(r#"{"points": [[100, 1,1,1, 0], [102, 1,1,1, 0.8], [104, 1,1,1, 0]]}"#);
        let e = estimate_step_errors(&v, &band, 1.0, 1.0, StepModel::Along);
        assert!(e.pre * 10.0 < e.post, "{e:?}");
        assert_eq!(e.better(), Classification::PreIntegrated);
    }

    #[test]
    fn a_linear_function_over_curved_data_chooses_post_classification() {
        // sigma linear in s: pre-integration is exact for linear data and errs by the data's
        // curvature at twice the midpoint rule's error.
        let v = ramp_volume(32, true);
        let smooth = tf(r#"{"points": [[0, 1,1,1, 0], [255, 1,1,1, 0.05]]}"#);
        let e = estimate_step_errors(&v, &smooth, 1.0, 2.0, StepModel::Along);
        assert!(e.post < e.pre, "{e:?}");
        assert_eq!(e.better(), Classification::PostClassified);
    }

    #[test]
    fn the_estimate_is_deterministic_and_cached() {
        let v = Arc::new(ramp_volume(16, true));
        let smooth = tf(r#"{"points": [[0, 1,1,1, 0], [255, 1,1,1, 0.05]]}"#);
        let scene = Scene::new(v.clone(), smooth);
        let mut cache = ClassificationCache::default();
        let a = cache.resolve(ClassificationChoice::Auto, &scene, 1.0, StepModel::Along);
        let b = cache.resolve(ClassificationChoice::Auto, &scene, 1.0, StepModel::Along);
        assert_eq!(a, b, "the cached decision, estimate and cost included");
        let e = estimate_step_errors(&v, scene.transfer_function(), 1.0, 1.0, StepModel::Along);
        assert_eq!((e.post, e.pre), {
            let x = a.estimate.unwrap();
            (x.post, x.pre)
        });
        assert!(a.reason().contains("auto"), "{}", a.reason());
        let fixed = cache.resolve(
            ClassificationChoice::PreIntegrated,
            &scene,
            1.0,
            StepModel::Along,
        );
        assert_eq!(fixed.reason(), "preintegrated (fixed)");
    }

    #[test]
    fn the_sums_of_parts_add_up_to_the_whole() {
        // Two halves along z, each holding an apron: their sums add to the whole volume's.
        let v = ramp_volume(16, true);
        let band = tf(r#"{"points": [[100, 1,1,1, 0], [140, 1,1,1, 0.6], [180, 1,1,1, 0]]}"#);
        let half = |lo: u32, hi: u32| VoxelBox {
            lo: [0, 0, lo],
            hi: [16, 16, hi],
        };
        let whole = step_sums(&v, half(0, 16), &band, 1.0, 1.0, StepModel::Along);
        let mut parts = step_sums(&v, half(0, 8), &band, 1.0, 1.0, StepModel::Along);
        parts += step_sums(&v, half(8, 16), &band, 1.0, 1.0, StepModel::Along);
        for (a, b) in whole.to_array().into_iter().zip(parts.to_array()) {
            assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "{a} vs {b}");
        }
        let d = ClassificationDecision::estimated(parts.errors(v.extent(), 0));
        assert_eq!(Some(d.chosen), d.estimate.map(|e| e.better()));
    }

    #[test]
    fn choices_parse() {
        for (s, c) in [
            ("auto", ClassificationChoice::Auto),
            ("post", ClassificationChoice::PostClassified),
            ("preintegrated", ClassificationChoice::PreIntegrated),
            ("pre", ClassificationChoice::PreIntegrated),
        ] {
            assert_eq!(s.parse::<ClassificationChoice>().unwrap(), c);
        }
        let e = "bogus".parse::<ClassificationChoice>().unwrap_err();
        assert!(e.to_string().contains("auto, post or preintegrated"), "{e}");
    }
}
