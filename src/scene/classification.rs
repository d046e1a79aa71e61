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
//! by 10 dB or more (T1 head, view-aligned: README).
//!
//! [`estimate_step_errors`] measures both per-step errors directly instead of modelling them:
//! at [`SAMPLES`] points spread over the volume (a scrambled 3D lattice, the same for every
//! call) with directions spread over the sphere, the step of length `L` centred there is
//! integrated three ways: post-classified at its midpoint, pre-integrated for the scalar
//! linear between its ends ([`preintegration::slab`], exact for the transfer function), and
//! as the reference does at [`SUBSTEPS`] times finer (sub-steps pre-integrated between
//! trilinear samples: exact in the transfer function, the data linear over 1/16 of a step).
//! The errors are summed in squares over premultiplied RGBA, as the image's RMSE is; the
//! smaller sum wins. Ties and an all-transparent scene keep post-classification (no table to
//! build). What the slicers draw at an angle (axis-aligned slices are `h / max|d_i|` apart
//! along a ray) is what `L` is per direction ([`StepModel`]).
//!
//! The decision is per scene (volume, transfer function, step), not per frame: it does not
//! depend on the camera, so a rotating view never flips between the two (each method caches
//! it, [`ClassificationCache`]). The cost, about 10-40 ms on these machines, is paid when the
//! transfer function, the volume or the step change, and is in the decision's one-line reason.

use std::sync::{Arc, Weak};

use glam::DVec3;
use web_time::Instant;

use crate::error::{Error, Result};
use crate::scene::optics;
use crate::scene::preintegration::{self, Classification};
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::Volume;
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

/// What [`estimate_step_errors`] measured: the mean squared per-step error of each
/// classification over premultiplied RGBA, and what it cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepErrors {
    /// Post-classified.
    pub post: f64,
    /// Pre-integrated.
    pub pre: f64,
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

    /// One line saying what was chosen and why, e.g. `preintegrated (auto: step RMS error
    /// pre 2.1e-4 < post 8.3e-4; 4096 points; 14.2 ms)` (no commas: it goes into CSV cells).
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
                    "{} (auto: step RMS error {a} {ea:.2e} {op} {b} {eb:.2e}; {} points; {:.1} ms)",
                    self.chosen.name(),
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
/// (`model`); see the [module docs](self). Points outside the voxels `volume` holds
/// ([`Volume::held`]) are not measured.
pub fn estimate_step_errors(
    volume: &Volume,
    tf: &TransferFunction,
    d0: f64,
    h: f64,
    model: StepModel,
) -> StepErrors {
    let start = Instant::now();
    let lo = volume.box_min();
    let ext = volume.extent();
    let held = volume.held();
    let dims = volume.dims();
    let (mut post, mut pre, mut n) = (0.0, 0.0, 0u32);
    let sq = |c: [f64; 3], a: f64, r: ([f64; 3], f64)| -> f64 {
        (0..3).map(|k| (c[k] - r.0[k]).powi(2)).sum::<f64>() + (a - r.1).powi(2)
    };
    let d0 = if d0 > 0.0 { d0 } else { volume.min_spacing() };
    let mut values = [0.0; SUBSTEPS + 1];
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
        let inside = |q: DVec3| {
            let v = (q - lo) / ext * DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64);
            (0..3).all(|k| v[k] >= f64::from(held.lo[k]) && v[k] <= f64::from(held.hi[k]))
        };
        if !inside(a) || !inside(b) {
            continue;
        }
        for (k, v) in values.iter_mut().enumerate() {
            *v = volume.sample(a + (b - a) * (k as f64 / SUBSTEPS as f64));
        }
        n += 1;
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
        let fine = (c, 1.0 - t);
        // Post-classified: the midpoint's classification for the whole step.
        let (mc, ma) = tf.eval(volume.sample(p));
        let alpha = optics::segment_opacity(optics::extinction(ma, d0), len);
        post += sq(mc.map(|x| x * alpha), alpha, fine);
        // Pre-integrated: the scalar linear between the step's ends.
        let (pc, pa) = preintegration::slab(tf, d0, values[0], values[SUBSTEPS], len, 1);
        pre += sq(pc, pa, fine);
    }
    let m = f64::from(n.max(1));
    StepErrors {
        post: post / m,
        pre: pre / m,
        samples: n,
        micros: start.elapsed().as_micros() as u64,
    }
}

/// What a method's decision was made for: the volume (by identity), the transfer function,
/// the opacity unit distance and the step.
#[derive(Debug)]
struct DecidedFor {
    volume: Weak<Volume>,
    tf: TransferFunction,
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
                && &k.tf == tf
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
        let decision = ClassificationDecision {
            chosen: estimate.better(),
            estimate: Some(estimate),
        };
        if self.decided.len() == CACHED_DECISIONS {
            self.decided.remove(0);
        }
        self.decided.push((
            DecidedFor {
                volume: Arc::downgrade(arc),
                tf: tf.clone(),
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
