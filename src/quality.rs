//! Quality as a number (issue 38): render to a requested error at the least cost on this
//! device, instead of choosing the method and the step by hand.
//!
//! A target is an RMS error per channel of premultiplied RGBA against the f64 reference
//! ([`Quality::TargetError`]; a PSNR in dB is `rmse = 10^(-dB / 20)` for a unit range,
//! [`Quality::target_psnr`]). [`Chooser::choose`] weighs every GPU method under both
//! classifications and returns the [`Choice`] that reaches the target at the least predicted
//! frame time. Two models meet there:
//!
//! - **The error of each candidate on this scene and view** comes from
//!   [`estimate_error`] (no reference needed: frames at `h`, `h / 2`, `h / 4`), rendered at a
//!   probe size of at most [`PROBE_SIDE`] pixels on the longer side with the frame's camera.
//!   The step is searched: from the scene's default, each probe's estimate and measured order
//!   `p` (at least [`PREDICT_MIN_ORDER`]) predict the step `h (aim / e)^(1 / p)` for an aim of
//!   half the target, until an
//!   estimate lands within [`ACCEPT`] of the aim (at most [`MAX_PROBES`] estimates). Half the
//!   target leaves a factor 2 for the estimate's own error (measured within 2x in 78 of 80
//!   cases, docs/RESULTS.md) on either side: the frame's true error should lie in
//!   `[target / 4, target]`.
//! - **The cost of each candidate on this device** comes from a [`CostModel`]: per method and
//!   classification, `ms = a + b * Msamples + c * kslices`, fitted by least squares to frames of
//!   a dense calibration scene at two sizes and three steps on the device itself
//!   ([`CostModel::calibrate`]), and cached per adapter and driver in the user's cache directory
//!   ([`CostModel::load_or_calibrate`]): a new driver, adapter or volslice version calibrates
//!   again. A candidate's samples are the frame's pixels times their mean chord through the box
//!   over the step (from a coarse grid of the frame's own rays), its slices the longest chord
//!   over the step. The model does not see empty-space skipping or early termination, which
//!   every method does alike.
//!
//! Early termination is chosen from the target: `1 - T` is the largest of the automatic
//! levels (1 and 3 per decade) not above a tenth of the target, or the step's automatic
//! level where that is smaller, so that terminating adds at most a tenth of the target at any
//! pixel. The probes render with it, so their estimates include it.
//!
//! What is refused, with the best reachable error: a target no candidate reaches at the
//! smallest step the probes may take ([`MIN_STEP_VOXELS`] or the per-ray sample limit), and
//! targets below [`MIN_TARGET`] (the f32 compositing and the volume formats' rounding floor,
//! which the estimate cannot see, is measured at 1e-5 to 2e-4 in docs/RESULTS.md) or above
//! [`MAX_TARGET`]. Composite mode only: MIP, isosurfaces and the other modes have no
//! convergence in the step to estimate from.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use web_time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::measure::estimate::{estimate_error, ErrorEstimate};
use crate::methods::reference::ray_box;
use crate::methods::{AllOptions, MethodConfig};
use crate::render::{FrameSpec, Method, Renderer, MAX_SAMPLES_PER_RAY};
use crate::scene::classification::{ClassificationChoice, ClassificationDecision};
use crate::scene::mode::RenderMode;
use crate::scene::optics::Termination;
use crate::scene::phantom::Phantom;
use crate::scene::preintegration::Classification;
use crate::scene::Scene;

/// The least convergence order the search predicts a candidate's next step with. An estimate
/// whose differences hardly shrink reads an order near its clamp ([`MIN_ORDER`](crate::measure::estimate::MIN_ORDER), 0.5), and
/// `h (aim / e)^(1 / p)` then predicts a step so fine that the candidate is left as too slow
/// before its own error at a finer step is seen (pre-integrated slicing in perspective at
/// 0.5 voxel, docs/RESULTS.md); first order predicts the next probe, whose estimate decides.
pub const PREDICT_MIN_ORDER: f64 = 1.0;

/// The smallest target accepted: below it the rounding floor of f32 compositing and of the
/// volume formats (1e-5 to 2e-4, docs/RESULTS.md), which the estimate cannot see, decides.
pub const MIN_TARGET: f64 = 1e-5;
/// The largest target accepted (an RMS of half the unit range is no image).
pub const MAX_TARGET: f64 = 0.25;
/// The longer side of the probe frames, in pixels (smaller frames are probed at their size).
pub const PROBE_SIDE: u32 = 128;
/// The most error estimates per candidate (each renders three probe frames).
pub const MAX_PROBES: usize = 5;
/// An estimate within this factor of the aim (half the target) ends a candidate's search.
pub const ACCEPT: f64 = 1.25;
/// The finest step a probe takes, in voxels (the estimate renders a quarter of it).
pub const MIN_STEP_VOXELS: f64 = 1.0 / 32.0;
/// An unsettled candidate is refined while its predicted time is below this factor times the
/// cheapest settled candidate that meets the target.
pub const REFINE_MARGIN: f64 = 1.2;
/// The smallest scene efficiency the prediction takes (a probe frame's time is noisy).
pub const MIN_EFFICIENCY: f64 = 0.05;
/// The largest scene efficiency the prediction takes.
pub const MAX_EFFICIENCY: f64 = 10.0;
/// The coarsest step a probe takes, in voxels.
pub const MAX_STEP_VOXELS: f64 = 4.0;
/// The GPU methods the chooser weighs.
pub const METHODS: [Method; 3] = [Method::Raycast, Method::AxisAligned, Method::ViewAligned];
/// The classifications it weighs.
pub const CLASSIFICATIONS: [Classification; 2] = [
    Classification::PostClassified,
    Classification::PreIntegrated,
];
/// The version of the cost model's file: a cache of another version is calibrated again.
const MODEL_VERSION: u32 = 1;

/// How a frame's quality is set.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Quality {
    /// By the method and its options, as given.
    #[default]
    Explicit,
    /// By an RMS error per channel of premultiplied RGBA against the f64 reference: the
    /// method, step, classification and early termination are chosen ([`Chooser`]).
    TargetError(f64),
}

impl Quality {
    /// A target PSNR in dB over a unit range: `TargetError(10^(-db / 20))`.
    pub fn target_psnr(db: f64) -> Result<Quality> {
        if !db.is_finite() {
            return Err(Error::param("target-psnr", format!("{db} is not finite")));
        }
        Quality::target_error(10f64.powf(-db / 20.0)).map_err(|_| {
            Error::param(
                "target-psnr",
                format!(
                    "{db} dB is outside {:.0} to {:.0} dB (RMSE {MAX_TARGET:e} to {MIN_TARGET:e})",
                    -20.0 * MAX_TARGET.log10(),
                    -20.0 * MIN_TARGET.log10()
                ),
            )
        })
    }

    /// A target RMSE, checked against [`MIN_TARGET`] and [`MAX_TARGET`].
    pub fn target_error(e: f64) -> Result<Quality> {
        if !(e.is_finite() && e > 0.0) {
            return Err(Error::param(
                "target-error",
                format!("{e} must be a finite positive RMSE"),
            ));
        }
        if e < MIN_TARGET {
            return Err(Error::param(
                "target-error",
                format!(
                    "{e:e} is below {MIN_TARGET:e}: there the rounding of f32 compositing and of the \
                     volume formats (1e-5 to 2e-4 measured), which the error estimate cannot see, \
                     decides the error; use --sample-distance and measure with `volslice compare`"
                ),
            ));
        }
        if e > MAX_TARGET {
            return Err(Error::param(
                "target-error",
                format!("{e} is above {MAX_TARGET}: an RMSE that large is no image"),
            ));
        }
        Ok(Quality::TargetError(e))
    }

    /// The target RMSE, if any.
    pub fn target(self) -> Option<f64> {
        match self {
            Quality::Explicit => None,
            Quality::TargetError(e) => Some(e),
        }
    }
}

/// The methods and classifications a target chooses among, from what the user fixed: `method`
/// restricts the methods (`None`: every GPU method, [`METHODS`]; never the CPU reference, which
/// the target is measured against), a fixed `classification` the classifications (`Auto`: both,
/// [`CLASSIFICATIONS`]). `volslice render` and `compare` and the viewer take theirs from here.
pub fn candidates(
    method: Option<Method>,
    classification: ClassificationChoice,
) -> Result<(Vec<Method>, Vec<Classification>)> {
    let methods = match method {
        None => METHODS.to_vec(),
        Some(Method::Reference) => {
            return Err(Error::param(
                "method",
                "--method reference with a target: the reference is what the target is \
                 measured against; choose a GPU method or leave --method out",
            ))
        }
        Some(m) => vec![m],
    };
    let classifications = match classification.fixed() {
        None => CLASSIFICATIONS.to_vec(),
        Some(c) => vec![c],
    };
    Ok((methods, classifications))
}

/// The early-termination threshold for a target and a step: `1 - T` the largest automatic
/// level not above `target / 10`, or the step's own automatic level where smaller ([module
/// docs](self)).
pub fn termination_for(target: f64, step_voxels: f64) -> f32 {
    let auto = 1.0 - f64::from(Termination::Auto.threshold(step_voxels).unwrap_or(1.0));
    let level = crate::scene::optics::termination_level_at_most(0.1 * target);
    (1.0 - level.min(auto)) as f32
}

/// The coarsest step, in voxels (of the smallest spacing), of the f64 reference a frame's
/// true error is measured against ([`truth_step`]).
pub const TRUTH_STEP_VOXELS: f64 = 1.0 / 16.0;

/// How much finer than the frame's step the reference a frame is measured against is at
/// least ([`truth_step`]).
pub const TRUTH_REFINEMENT: f64 = 8.0;

/// The step of the f64 reference a frame of `scene` at `frame_step` (world units) is measured
/// against: [`TRUTH_STEP_VOXELS`], or an eighth of the frame's step where that is finer. The
/// reference's own error is not zero: measured on the 64^3 phantoms at 160x160 against one at
/// 1/64 voxel, at 1/16 voxel it was 2-3e-5 (CT), 3.6e-5 and 1.7e-4 (Marschner-Lobb, ortho and
/// perspective) and 6.8-7.2e-4 (the label map: colour steps alias, first order in the step),
/// which is as large as a label-map frame's own error at 1/16 voxel. Converging at first order
/// at worst, a reference eight times finer than the frame errs by about an eighth of what the
/// frame does at most.
pub fn truth_step(scene: &Scene, frame_step: f64) -> f64 {
    (TRUTH_STEP_VOXELS * scene.volume().min_spacing()).min(frame_step / TRUTH_REFINEMENT)
}

/// The most reference samples, in millions ([`reference_work`]), that `volslice render
/// --measure-error auto` renders unasked. The CPU reference took 1.4 to 2.9 million samples
/// per second on this project's 2-core machine (CT phantom 64^3 and the anisotropic MRI volume
/// at 256x256, other work sharing the cores), so this is about 5 to 12 seconds there.
pub const CHEAP_REFERENCE_MSAMPLES: f64 = 16.0;

/// The work of the reference [`measure_error`] renders for a `width` x `height` frame of
/// `scene` at `frame_step` ([`truth_step`]).
pub fn reference_work(scene: &Scene, width: u32, height: u32, frame_step: f64) -> Result<Work> {
    Work::of(scene, width, height, truth_step(scene, frame_step))
}

/// The truth a `width` x `height` frame of `scene` at `frame_step` is measured against: the
/// CPU f64 reference at [`truth_step`], with the classification decided per scene
/// ([`ClassificationChoice::Auto`](crate::scene::classification::ClassificationChoice::Auto),
/// as the GPU methods do) and no early termination. `scene` is the scene as the user gave it
/// (its classification option, not the one a [`Choice`] fixed). Costs [`reference_work`]
/// samples on the CPU.
pub fn truth(scene: &Scene, width: u32, height: u32, frame_step: f64) -> Result<crate::Image> {
    use crate::methods::reference::{ReferenceOptions, ReferenceRenderer};
    let mut reference = ReferenceRenderer::with_options(ReferenceOptions {
        classification: crate::scene::classification::ClassificationChoice::Auto,
        ..ReferenceOptions::default()
    })?;
    let spec = FrameSpec::new(width, height).with_sample_distance(truth_step(scene, frame_step));
    Ok(reference.render(scene, &spec)?.image)
}

/// The true error of `image`, a frame of `scene` at `frame_step`: its RMSE (every channel of
/// premultiplied RGBA) against [`truth`].
pub fn measure_error(scene: &Scene, image: &crate::Image, frame_step: f64) -> Result<f64> {
    let truth = truth(scene, image.width(), image.height(), frame_step)?;
    Ok(crate::measure::estimate::rms_difference(image, &truth))
}

/// When to measure a frame's true error ([`measure`]): `volslice render --measure-error`,
/// Python's `measure_error=`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MeasureError {
    /// With a target, where the reference takes at most [`CHEAP_REFERENCE_MSAMPLES`].
    #[default]
    Auto,
    /// Always (a GPU frame in composite mode), whatever the reference costs.
    On,
    /// Never.
    Off,
}

impl std::str::FromStr for MeasureError {
    type Err = Error;

    fn from_str(s: &str) -> Result<MeasureError> {
        match s {
            "auto" => Ok(MeasureError::Auto),
            "on" => Ok(MeasureError::On),
            "off" => Ok(MeasureError::Off),
            _ => Err(Error::param(
                "measure-error",
                format!("{s:?}; use auto, on or off"),
            )),
        }
    }
}

/// A frame's measured error ([`measure`]), or why it was not measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// The frame's RMSE against [`truth`]; `None` where not measured.
    pub rmse: Option<f64>,
    /// The reference's step, world units.
    pub reference_sample_distance: f64,
    /// The reference's samples, in millions ([`reference_work`]).
    pub reference_msamples: f64,
    /// How long the reference took, where it rendered.
    pub reference_time: Option<Duration>,
    /// `"measured"`, or why not.
    pub note: String,
}

impl Measurement {
    /// The PSNR of the measured RMSE over a unit range, dB.
    pub fn psnr_db(&self) -> Option<f64> {
        self.rmse.map(|e| -20.0 * e.log10())
    }

    /// The measurement under the keys `volslice render --stats` writes: `measured_rmse`,
    /// `measured_psnr_db`, `measured_reference_sample_distance`, `measured_reference_ms`,
    /// `measured_note`.
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "measured_rmse": self.rmse,
            "measured_psnr_db": self.psnr_db(),
            "measured_reference_sample_distance": self.rmse.map(|_| self.reference_sample_distance),
            "measured_reference_ms": self.reference_time.map(|t| t.as_secs_f64() * 1e3),
            "measured_note": self.note,
        })
    }
}

/// The true error of `image`, a frame of `scene` (as the user gave it) rendered by `method` at
/// `frame_step` (world units), where `when` asks for it ([`MeasureError`]; `targeted`: the frame was rendered to a
/// target). The reference itself, and modes other than composite (MIP, isosurfaces: no
/// integral the step converges to), are not measured; the note says why.
pub fn measure(
    when: MeasureError,
    targeted: bool,
    method: Method,
    scene: &Scene,
    image: &crate::Image,
    frame_step: f64,
) -> Result<Measurement> {
    let work = reference_work(scene, image.width(), image.height(), frame_step)?;
    let mut m = Measurement {
        rmse: None,
        reference_sample_distance: truth_step(scene, frame_step),
        reference_msamples: work.msamples,
        reference_time: None,
        note: String::new(),
    };
    let cheap = work.msamples <= CHEAP_REFERENCE_MSAMPLES;
    let why_not = if method == Method::Reference {
        Some("not measured: the reference renders the frame".to_string())
    } else if *scene.mode() != RenderMode::Composite {
        Some(format!(
            "not measured: the {} mode has no integral the step converges to",
            scene.mode()
        ))
    } else {
        match when {
            MeasureError::Off => Some("not measured: measure-error off".into()),
            MeasureError::On => None,
            MeasureError::Auto if !targeted => {
                Some("not measured: auto measures with a target; measure-error on forces it".into())
            }
            MeasureError::Auto if !cheap => Some(format!(
                "not measured: the reference would take {:.0} million samples (auto measures up \
                 to {CHEAP_REFERENCE_MSAMPLES:.0}); measure-error on forces it",
                work.msamples
            )),
            MeasureError::Auto => None,
        }
    };
    if let Some(why) = why_not {
        m.note = why;
        return Ok(m);
    }
    let start = Instant::now();
    m.rmse = Some(measure_error(scene, image, frame_step)?);
    m.reference_time = Some(start.elapsed());
    m.note = "measured".into();
    Ok(m)
}

/// What one frame of a scene costs: its samples and slices at a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Work {
    /// Millions of samples: pixels times their mean chord through the box over the step.
    pub msamples: f64,
    /// Thousands of slices: the longest chord over the step.
    pub kslices: f64,
}

impl Work {
    /// The work of a frame of `spec`'s size of `scene` at step `h`, from a 24 x 24 grid of
    /// the frame's own rays.
    pub fn of(scene: &Scene, width: u32, height: u32, h: f64) -> Result<Work> {
        const GRID: u32 = 24;
        let cam = scene.camera_frame(width, height)?;
        let (lo, hi) = (scene.volume().box_min(), scene.volume().box_max());
        let (mut sum, mut longest) = (0.0f64, 0.0f64);
        for j in 0..GRID {
            for i in 0..GRID {
                let px = (f64::from(i) + 0.5) / f64::from(GRID) * f64::from(width);
                let py = (f64::from(j) + 0.5) / f64::from(GRID) * f64::from(height);
                let ray = cam.ray(px, py);
                if let Some((t0, t1)) = ray_box(&ray, lo, hi) {
                    let chord = (t1 - t0.max(0.0)).max(0.0);
                    sum += chord;
                    longest = longest.max(chord);
                }
            }
        }
        let mean = sum / f64::from(GRID * GRID);
        let pixels = f64::from(width) * f64::from(height);
        Ok(Work {
            msamples: pixels * mean / h / 1e6,
            kslices: longest / h / 1e3,
        })
    }
}

/// One method and classification's frame time on the device: `a + b Msamples + c kslices`
/// milliseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostLine {
    /// The method's command-line name.
    pub method: String,
    /// The classification's name.
    pub classification: String,
    /// Milliseconds per frame.
    pub a_ms: f64,
    /// Milliseconds per million samples.
    pub ms_per_msample: f64,
    /// Milliseconds per thousand slices.
    pub ms_per_kslice: f64,
    /// The RMS of the fit's relative residuals over the calibration frames.
    pub fit_rms: f64,
}

impl CostLine {
    /// The per-sample part of a frame of `work`, in milliseconds: `b Msamples + c kslices`.
    pub fn per_sample_ms(&self, work: Work) -> f64 {
        self.ms_per_msample * work.msamples + self.ms_per_kslice * work.kslices
    }

    /// The milliseconds of a frame of `work`, its per-sample part scaled by `efficiency` (1:
    /// the calibration scene's).
    pub fn predict_ms(&self, work: Work, efficiency: f64) -> f64 {
        self.a_ms + efficiency * self.per_sample_ms(work)
    }
}

/// Frame time per method and classification on one device ([module docs](self)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CostModel {
    /// Which device and driver it was calibrated on, and by which volslice.
    pub key: String,
    /// The lines, one per method and classification.
    pub lines: Vec<CostLine>,
    /// Seconds the calibration took.
    pub calibration_s: f64,
}

/// Where a [`CostModel`] came from.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelSource {
    /// Read from the cache file.
    Cached(PathBuf),
    /// Calibrated now and written to the cache file (`None`: it could not be written, with
    /// the reason).
    Calibrated(Option<PathBuf>, Option<String>),
}

impl ModelSource {
    /// Where the model came from, in words for a log: `cached in PATH`, or `calibrated on this
    /// device in S s` (`took`) and where it was cached or why not.
    pub fn describe(&self, took: Duration) -> String {
        match self {
            ModelSource::Cached(p) => format!("cached in {}", p.display()),
            ModelSource::Calibrated(p, why) => format!(
                "calibrated on this device in {:.1} s{}",
                took.as_secs_f64(),
                match (p, why) {
                    (Some(p), _) => format!(", cached in {}", p.display()),
                    (None, Some(why)) => format!(", not cached: {why}"),
                    (None, None) => String::new(),
                }
            ),
        }
    }
}

impl CostModel {
    /// The cache key of `ctx`'s adapter and driver.
    pub fn key_of(ctx: &GpuContext) -> String {
        let i = ctx.info();
        format!(
            "{} | {:?} | vendor {:#x} device {:#x} | driver {} {} | volslice {} | model {MODEL_VERSION}",
            i.name,
            i.backend,
            i.vendor,
            i.device,
            i.driver,
            i.driver_info,
            env!("CARGO_PKG_VERSION")
        )
    }

    /// The cache file for `ctx` under `dir`: a hash of its key in the name.
    pub fn cache_file(dir: &Path, ctx: &GpuContext) -> PathBuf {
        // FNV-1a: stable across builds, unlike std's hasher.
        let h = CostModel::key_of(ctx)
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
            });
        dir.join(format!("cost-model-{h:016x}.json"))
    }

    /// The user's cache directory for volslice: `$VOLSLICE_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/volslice`, `$HOME/.cache/volslice` or `%LOCALAPPDATA%\volslice`.
    pub fn cache_dir() -> Option<PathBuf> {
        let var = |k| {
            std::env::var_os(k)
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
        };
        var("VOLSLICE_CACHE_DIR")
            .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("volslice")))
            .or_else(|| var("HOME").map(|d| d.join(".cache").join("volslice")))
            .or_else(|| var("LOCALAPPDATA").map(|d| d.join("volslice")))
    }

    /// The model cached for `ctx` in [`CostModel::cache_dir`], or a calibration written
    /// there. A cache file of another device, driver or volslice (its key differs), or one that
    /// cannot be read, is calibrated again.
    pub fn load_or_calibrate(ctx: &GpuContext) -> Result<(CostModel, ModelSource)> {
        CostModel::load_or_calibrate_in(CostModel::cache_dir().as_deref(), ctx)
    }

    /// The model cached for `ctx` in `dir`: `None` where there is none, it cannot be read, or
    /// it is another device's, driver's or volslice's (its key differs).
    pub fn cached(dir: &Path, ctx: &GpuContext) -> Option<CostModel> {
        std::fs::read(CostModel::cache_file(dir, ctx))
            .ok()
            .and_then(|b| serde_json::from_slice::<CostModel>(&b).ok())
            .filter(|m| m.key == CostModel::key_of(ctx) && m.complete())
    }

    /// [`CostModel::load_or_calibrate`] with the cache in `dir` (`None`: no cache).
    pub fn load_or_calibrate_in(
        dir: Option<&Path>,
        ctx: &GpuContext,
    ) -> Result<(CostModel, ModelSource)> {
        if let Some(m) = dir.and_then(|d| CostModel::cached(d, ctx)) {
            return Ok((
                m,
                ModelSource::Cached(CostModel::cache_file(dir.unwrap(), ctx)),
            ));
        }
        let model = CostModel::calibrate(ctx)?;
        let written = match dir {
            None => Err("no cache directory (set VOLSLICE_CACHE_DIR or HOME)".to_string()),
            Some(dir) => {
                let file = CostModel::cache_file(dir, ctx);
                std::fs::create_dir_all(dir)
                    .and_then(|()| {
                        std::fs::write(&file, serde_json::to_vec_pretty(&model).unwrap_or_default())
                    })
                    .map(|()| file.clone())
                    .map_err(|e| format!("{}: {e}", file.display()))
            }
        };
        let source = match written {
            Ok(f) => ModelSource::Calibrated(Some(f), None),
            Err(why) => ModelSource::Calibrated(None, Some(why)),
        };
        Ok((model, source))
    }

    /// Whether every method and classification has a line.
    fn complete(&self) -> bool {
        METHODS.iter().all(|&m| self.covers(m))
    }

    /// Whether `method` has a line under every classification.
    pub fn covers(&self, method: Method) -> bool {
        CLASSIFICATIONS
            .iter()
            .all(|&c| self.line(method, c).is_some())
    }

    /// Calibrates on `ctx`: the [`Calibration`] of every method at 128^2 and 256^2
    /// ([`CALIBRATION_SIDES`]), the fastest of [`CALIBRATION_REPEATS`] frames after a warm-up
    /// at each point, the frames read back as they are drawn.
    pub fn calibrate(ctx: &GpuContext) -> Result<CostModel> {
        let mut cal = Calibration::new(&METHODS, &CALIBRATION_SIDES)?;
        for method in METHODS {
            let mut r = Calibration::config(method).renderer(Some(ctx))?;
            for point in cal.points_of(method) {
                let (scene, spec) = (cal.scene(&point), point.spec);
                r.render(&scene, &spec)?;
                let t: Vec<f64> = (0..CALIBRATION_REPEATS)
                    .map(|_| {
                        r.render(&scene, &spec)
                            .map(|f| f.stats.timing.wall.as_secs_f64() * 1e3)
                    })
                    .collect::<Result<_>>()?;
                cal.record(&point, &t)?;
            }
        }
        Ok(cal.model(ctx))
    }

    /// The line of `method` under `c`.
    pub fn line(&self, method: Method, c: Classification) -> Option<&CostLine> {
        self.lines
            .iter()
            .find(|l| l.method == method.name() && l.classification == c.name())
    }

    /// The predicted milliseconds of a frame of `work`.
    pub fn predict_ms(&self, method: Method, c: Classification, work: Work) -> Option<f64> {
        self.line(method, c).map(|l| l.predict_ms(work, 1.0))
    }
}

/// The frame sizes [`CostModel::calibrate`] fits its lines to (the square's side).
pub const CALIBRATION_SIDES: [u32; 2] = [128, 256];
/// The frames timed per calibration point after the warm-up (the fastest is kept).
pub const CALIBRATION_REPEATS: usize = 3;
/// The steps of the calibration points, in voxels.
const CALIBRATION_STEPS: [f64; 3] = [1.0, 0.5, 0.25];

/// One calibration point: a method and classification's frame at one size and step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationPoint {
    /// The method.
    pub method: Method,
    /// The classification.
    pub classification: Classification,
    /// The frame: its size and sample distance.
    pub spec: FrameSpec,
}

/// A calibration as a value, to be driven with frames read back as they are drawn
/// ([`CostModel::calibrate`]) or through futures (the web page): the Marschner-Lobb phantom at
/// 64^3 (every brick visible, no ray saturates), orthographic at 30/20, at each size and at
/// 1, 0.5 and 0.25 voxel, each method and classification without early termination
/// ([`Calibration::config`]). Each point takes the fastest of its timed frames: other work
/// on a shared machine only adds time, and the model is of the device (with the median, a
/// calibration on lavapipe while other work shared the cores fitted its lines to 12-28% rms).
#[derive(Clone, Debug)]
pub struct Calibration {
    scene: Scene,
    points: Vec<CalibrationPoint>,
    rows: Vec<(CalibrationPoint, Work, f64)>,
    started: Instant,
}

impl Calibration {
    /// The calibration of `methods` at square frames of `sides`.
    pub fn new(methods: &[Method], sides: &[u32]) -> Result<Calibration> {
        let p = Phantom::MarschnerLobb;
        let volume = p.volume(64)?;
        let voxel = volume.min_spacing();
        let scene =
            Scene::new(volume, p.transfer_function()).with_camera(crate::Camera::orbit(30.0, 20.0));
        let mut points = Vec::new();
        for &method in methods {
            for classification in CLASSIFICATIONS {
                for &side in sides {
                    for steps in CALIBRATION_STEPS {
                        points.push(CalibrationPoint {
                            method,
                            classification,
                            spec: FrameSpec::new(side, side).with_sample_distance(steps * voxel),
                        });
                    }
                }
            }
        }
        Ok(Calibration {
            scene,
            points,
            rows: Vec::new(),
            started: Instant::now(),
        })
    }

    /// The configuration the points of `method` render with: the method's defaults without
    /// early termination (the calibration scene's rays never saturate).
    pub fn config(method: Method) -> MethodConfig {
        MethodConfig::default_for(method).with_early_termination(Termination::Off)
    }

    /// Every point, method by method.
    pub fn points(&self) -> &[CalibrationPoint] {
        &self.points
    }

    /// The points of `method`.
    pub fn points_of(&self, method: Method) -> Vec<CalibrationPoint> {
        self.points
            .iter()
            .filter(|p| p.method == method)
            .copied()
            .collect()
    }

    /// The scene `point` renders: the calibration scene under its classification.
    pub fn scene(&self, point: &CalibrationPoint) -> Scene {
        self.scene
            .clone()
            .with_classification(ClassificationDecision::fixed(point.classification))
    }

    /// Records the frame times of `point` in milliseconds (the fastest is kept). Refuses an
    /// empty or non-finite list, and a point not of this calibration.
    pub fn record(&mut self, point: &CalibrationPoint, millis: &[f64]) -> Result<()> {
        if !self.points.contains(point) {
            return Err(Error::param(
                "calibration",
                "a point that is not of this calibration",
            ));
        }
        let fastest = millis.iter().copied().fold(f64::INFINITY, f64::min);
        if !(fastest.is_finite() && fastest >= 0.0) || millis.iter().any(|t| !t.is_finite()) {
            return Err(Error::param(
                "calibration",
                format!("frame times {millis:?} ms: at least one, each finite"),
            ));
        }
        let w = Work::of(
            &self.scene,
            point.spec.width,
            point.spec.height,
            point.spec.sample_distance.unwrap_or(1.0),
        )?;
        self.rows.push((*point, w, fastest));
        Ok(())
    }

    /// The lines fitted to the recorded points, one per method and classification that has
    /// any.
    pub fn lines(&self) -> Vec<CostLine> {
        let mut keys = Vec::new();
        for p in &self.points {
            if !keys.contains(&(p.method, p.classification)) {
                keys.push((p.method, p.classification));
            }
        }
        keys.into_iter()
            .filter_map(|key| {
                let rows: Vec<(Work, f64)> = self
                    .rows
                    .iter()
                    .filter(|(q, _, _)| (q.method, q.classification) == key)
                    .map(|&(_, w, t)| (w, t))
                    .collect();
                (!rows.is_empty()).then(|| fit(key.0, key.1, &rows))
            })
            .collect()
    }

    /// The model of `ctx` from the recorded points.
    pub fn model(&self, ctx: &GpuContext) -> CostModel {
        CostModel {
            key: CostModel::key_of(ctx),
            lines: self.lines(),
            calibration_s: self.started.elapsed().as_secs_f64(),
        }
    }
}

/// Least squares of `ms = a + b Msamples + c kslices` over `rows`, with no coefficient below
/// zero (a negative one is dropped and the rest refitted).
fn fit(method: Method, c: Classification, rows: &[(Work, f64)]) -> CostLine {
    let features = |w: &Work| [1.0, w.msamples, w.kslices];
    let mut keep = [true; 3];
    let mut coef = [0.0; 3];
    for _ in 0..3 {
        coef = solve_normal(rows, &keep, features);
        match (0..3).find(|&k| keep[k] && coef[k] < 0.0) {
            Some(k) => keep[k] = false,
            None => break,
        }
    }
    let coef = coef.map(|c| c.max(0.0));
    let rel: f64 = rows
        .iter()
        .map(|(w, t)| {
            let f = features(w);
            let p: f64 = (0..3).map(|k| coef[k] * f[k]).sum();
            ((p - t) / t.max(1e-6)).powi(2)
        })
        .sum::<f64>()
        / rows.len().max(1) as f64;
    CostLine {
        method: method.name().to_string(),
        classification: c.name().to_string(),
        a_ms: coef[0],
        ms_per_msample: coef[1],
        ms_per_kslice: coef[2],
        fit_rms: rel.sqrt(),
    }
}

/// The least-squares coefficients of the kept features (the others zero), by the normal
/// equations and Gaussian elimination (a singular system keeps zeros).
fn solve_normal(
    rows: &[(Work, f64)],
    keep: &[bool; 3],
    features: impl Fn(&Work) -> [f64; 3],
) -> [f64; 3] {
    let idx: Vec<usize> = (0..3).filter(|&k| keep[k]).collect();
    let n = idx.len();
    let mut m = vec![vec![0.0f64; n + 1]; n];
    for (w, t) in rows {
        let f = features(w);
        for (r, &i) in idx.iter().enumerate() {
            for (c, &j) in idx.iter().enumerate() {
                m[r][c] += f[i] * f[j];
            }
            m[r][n] += f[i] * t;
        }
    }
    for col in 0..n {
        let Some(piv) = (col..n).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))
        else {
            continue;
        };
        if m[piv][col].abs() < 1e-300 {
            continue;
        }
        m.swap(col, piv);
        let pivot = m[col].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != col {
                let k = row[col] / pivot[col];
                for (x, p) in row.iter_mut().zip(&pivot).skip(col) {
                    *x -= k * p;
                }
            }
        }
    }
    let mut out = [0.0; 3];
    for (r, &i) in idx.iter().enumerate() {
        if m[r][r].abs() > 1e-300 {
            out[i] = m[r][n] / m[r][r];
        }
    }
    out
}

/// One method and classification the chooser weighed.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    /// The method.
    pub method: Method,
    /// The classification.
    pub classification: Classification,
    /// The step the search ended at, in world units.
    pub sample_distance: f64,
    /// The early-termination threshold it renders with.
    pub termination: f32,
    /// The last estimate (at `sample_distance`), if the search got one.
    pub estimate: Option<ErrorEstimate>,
    /// Every estimate the search made: (step, estimated RMSE).
    pub probes: Vec<(f64, f64)>,
    /// The predicted frame time at the frame's size.
    pub predicted_ms: Option<f64>,
    /// The per-sample cost of the scene's probe frames against the model's ([`Chooser`]'s
    /// `efficiency`), which scales the prediction's per-sample part.
    pub efficiency: f64,
    /// Whether the last estimate reaches the target (within [`ACCEPT`] of the aim, half
    /// the target).
    pub meets: bool,
    /// Whether the search ended (the estimate within [`ACCEPT`] of the aim, a step limit, or
    /// [`MAX_PROBES`]); an unsettled candidate was left once it was predicted slower than a
    /// settled one that meets the target.
    pub settled: bool,
    /// Why the candidate was left out, where it was.
    pub refused: Option<String>,
}

/// What [`Chooser::choose`] chose, and what it weighed.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice {
    /// The target RMSE.
    pub target: f64,
    /// Every candidate, in the order weighed.
    pub candidates: Vec<Candidate>,
    /// The index of the chosen one in `candidates`.
    pub chosen: usize,
    /// The probe frames' size.
    pub probe_size: (u32, u32),
    /// Time spent rendering the probes.
    pub probe_time: Duration,
    /// Time spent on the choice from the estimates and the cost model (no rendering).
    pub model_time: Duration,
}

impl Choice {
    /// The choice under the keys of `volslice render --stats`'s `target` object (without
    /// `cost_model`, which the caller knows): the target, the chosen candidate's estimate and
    /// predicted time, the probe size and times, every candidate and the chosen one's index
    /// in them (`chosen`). `voxel`: the volume's
    /// smallest spacing, for the steps in voxels.
    pub fn json(&self, voxel: f64) -> serde_json::Value {
        let b = self.best();
        serde_json::json!({
            "target_rmse": self.target,
            "target_psnr_db": -20.0 * self.target.log10(),
            "estimated_rmse": b.estimate.map(|e| e.rmse),
            "estimated_order": b.estimate.map(|e| e.order),
            "predicted_ms": b.predicted_ms,
            "probe_size": [self.probe_size.0, self.probe_size.1],
            "probe_ms": self.probe_time.as_secs_f64() * 1e3,
            "choice_ms": self.model_time.as_secs_f64() * 1e3,
            "chosen": self.chosen,
            "candidates": self.candidates.iter().map(|k| serde_json::json!({
                "method": k.method.name(),
                "classification": k.classification.name(),
                "sample_distance": k.sample_distance,
                "step_voxels": k.sample_distance / voxel,
                "early_termination": k.termination,
                "estimated_rmse": k.estimate.map(|e| e.rmse),
                "predicted_ms": k.predicted_ms,
                "meets": k.meets,
                "refused": k.refused,
            })).collect::<Vec<_>>(),
        })
    }

    /// The chosen candidate.
    pub fn best(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// `spec` at the chosen step.
    pub fn spec(&self, spec: &FrameSpec) -> FrameSpec {
        spec.with_sample_distance(self.best().sample_distance)
    }

    /// `scene` with the chosen classification fixed.
    pub fn scene(&self, scene: &Scene) -> Scene {
        scene
            .clone()
            .with_classification(ClassificationDecision::fixed(self.best().classification))
    }

    /// The chosen method's configuration, from `base` (the caller's options) with the chosen
    /// early termination.
    pub fn config(&self, base: &AllOptions) -> MethodConfig {
        base.config(self.best().method)
            .with_early_termination(Termination::At(self.best().termination))
            .with_classification(self.best().classification)
    }

    /// The candidates as a table, one line each, the chosen one marked.
    pub fn explain(&self, voxel: f64) -> String {
        let mut s = format!(
            "target RMSE {:.2e} ({:.1} dB); probes at {}x{}, aim {:.2e}\n",
            self.target,
            -20.0 * self.target.log10(),
            self.probe_size.0,
            self.probe_size.1,
            0.5 * self.target
        );
        s += "  method  classification  step (voxels)  termination  estimated RMSE  order  efficiency  predicted ms  probes\n";
        for (i, c) in self.candidates.iter().enumerate() {
            let mark = if i == self.chosen { '*' } else { ' ' };
            let probes = c
                .probes
                .iter()
                .map(|(h, e)| format!("{:.3}:{e:.1e}", h / voxel))
                .collect::<Vec<_>>()
                .join(" ");
            match &c.refused {
                Some(why) => {
                    s += &format!(
                        "{mark} {:<7} {:<15} refused: {why}\n",
                        c.method.name(),
                        c.classification.name()
                    );
                }
                None => {
                    s += &format!(
                        "{mark} {:<7} {:<15} {:>13.4} {:>12} {:>15} {:>6} {:>11.2} {:>13} {}{}\n",
                        c.method.name(),
                        c.classification.name(),
                        c.sample_distance / voxel,
                        c.termination,
                        c.estimate.map_or("-".into(), |e| format!("{:.2e}", e.rmse)),
                        c.estimate.map_or("-".into(), |e| format!("{:.2}", e.order)),
                        c.efficiency,
                        c.predicted_ms.map_or("-".into(), |m| format!("{m:.1}")),
                        probes,
                        match (c.settled, c.meets) {
                            (false, _) => " (left: predicted slower)",
                            (true, false) => " (misses the target)",
                            (true, true) => "",
                        }
                    );
                }
            }
        }
        s
    }
}

/// Chooses how to render to a target error on one device, and keeps the renderers it probed
/// with (one per method), so that the chosen one renders the frame without compiling again.
pub struct Chooser {
    ctx: GpuContext,
    model: CostModel,
    base: AllOptions,
    renderers: HashMap<(Method, u32), crate::render::BoxedRenderer>,
}

impl Chooser {
    /// A chooser on `ctx` with `model`, building renderers from `base` (the caller's other
    /// options: format, skipping, volume format...).
    pub fn new(ctx: &GpuContext, model: CostModel, base: AllOptions) -> Chooser {
        Chooser {
            ctx: ctx.clone(),
            model,
            base,
            renderers: HashMap::new(),
        }
    }

    /// The cost model.
    pub fn model(&self) -> &CostModel {
        &self.model
    }

    /// The renderer of `method` with early termination at `t`, built on first use.
    pub fn renderer(&mut self, method: Method, t: f32) -> Result<&mut dyn Renderer> {
        let key = (method, t.to_bits());
        if !self.renderers.contains_key(&key) {
            let r = self
                .base
                .config(method)
                .with_early_termination(Termination::At(t))
                .boxed_renderer(Some(&self.ctx))?;
            self.renderers.insert(key, r);
        }
        Ok(self.renderers.get_mut(&key).expect("inserted").as_mut())
    }

    /// The GPU memory the renderers the chooser keeps hold now, in bytes.
    pub fn gpu_memory_bytes(&mut self) -> u64 {
        self.renderers
            .values_mut()
            .map(|r| r.gpu_memory_bytes())
            .sum()
    }

    /// The renderer for `choice` (the one its probes used).
    pub fn renderer_for(&mut self, choice: &Choice) -> Result<&mut dyn Renderer> {
        let b = choice.best();
        self.renderer(b.method, b.termination)
    }

    /// Weighs `methods` x `classifications` for `scene` at `spec`'s size and returns the
    /// choice that reaches `target` at the least predicted frame time ([module docs](self)),
    /// or refuses with the best reachable error. The [`Search`] driven with this chooser's
    /// renderers, each probe's frames read back as they are drawn.
    pub fn choose(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        target: f64,
        methods: &[Method],
        classifications: &[Classification],
    ) -> Result<Choice> {
        let mut search = Search::new(
            scene,
            spec,
            target,
            methods,
            classifications,
            &self.model,
            &self.base,
        )?;
        while let Some(probe) = search.next_probe()? {
            let r = self.renderer(probe.method, probe.termination)?;
            let estimate = estimate_error(r, search.scene(&probe), &probe.spec).map(|(_, e)| e);
            search.record(&probe, estimate)?;
        }
        search.finish()
    }
}

/// Why `method` under `options` has an error that does not fall with the step (which the
/// estimate, made of step halvings, cannot see), if it does not: axis-aligned slicing without
/// the two-slice blend, or with one slice per voxel layer. Such a method is refused a target.
pub fn not_convergent(options: &AllOptions, method: Method) -> Option<&'static str> {
    let o = &options.axis_aligned;
    if method != Method::AxisAligned {
        return None;
    }
    if !o.interpolation {
        return Some(
            "axis-aligned slicing without the two-slice blend (--interp off) snaps samples to \
             voxel layers: that error does not fall with the step, and a target cannot be aimed at",
        );
    }
    if o.slice_spacing == crate::methods::axis_aligned::SliceSpacing::Layers {
        return Some(
            "axis-aligned slicing with --slice-spacing layers has no step to choose: one slice \
             per voxel layer",
        );
    }
    None
}

/// One error estimate a [`Search`] asks for: [`estimate_error`] (or its asynchronous twin,
/// [`estimate_error_async`](crate::measure::estimate::estimate_error_async)) of `method` with
/// early termination at `termination`, on [`Search::scene`], at `spec` (the probe size at the
/// step to try).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe {
    /// The candidate's index in the search (and in [`Choice::candidates`]).
    pub candidate: usize,
    /// The method to render with.
    pub method: Method,
    /// The early-termination threshold to render with.
    pub termination: f32,
    /// The probe frame: its size, and the step to estimate at.
    pub spec: FrameSpec,
}

/// The search of [`Chooser::choose`] as a value: it hands out [`Probe`]s and takes their
/// estimates back, so that it can be driven with frames read back as they are drawn (the
/// chooser) or through futures (the web page, where nothing may block), the same search
/// either way. Every candidate is probed once at the scene's default step; then the one
/// predicted cheapest at the step its estimate predicts is refined, until the cheapest
/// candidate is settled (its estimate within [`ACCEPT`] of the aim, or stuck at a step
/// limit).
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// # let (scene, spec, model, mut renderer): (volslice::Scene, volslice::FrameSpec,
/// #     volslice::quality::CostModel, Box<dyn volslice::Renderer>) = todo!();
/// use volslice::measure::estimate::estimate_error;
/// use volslice::quality::{Search, CLASSIFICATIONS};
/// use volslice::render::Method;
/// let base = volslice::methods::AllOptions::default();
/// let mut search =
///     Search::new(&scene, &spec, 1e-2, &[Method::Raycast], &CLASSIFICATIONS, &model, &base)?;
/// while let Some(probe) = search.next_probe()? {
///     // A renderer of probe.method with early termination at probe.termination.
///     let estimate = estimate_error(renderer.as_mut(), search.scene(&probe), &probe.spec);
///     search.record(&probe, estimate.map(|(_, e)| e))?;
/// }
/// let choice = search.finish()?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct Search {
    scene: Scene,
    spec: FrameSpec,
    model: CostModel,
    target: f64,
    aim: f64,
    voxel: f64,
    h_min: f64,
    h_max: f64,
    probe_size: (u32, u32),
    candidates: Vec<Candidate>,
    /// Each candidate's scene, its classification fixed.
    fixed_scenes: Vec<Scene>,
    /// The step each candidate is to be probed at next.
    next: Vec<f64>,
    /// The candidates still to be probed once at the default step.
    first_round: std::collections::VecDeque<usize>,
    /// The probe handed out and not yet recorded.
    pending: Option<Probe>,
    started: Instant,
}

impl Search {
    /// The search for `target` over `methods` x `classifications` for `scene` at `spec`'s
    /// size, predicting frame times with `model`; `base`, the caller's options, tells which
    /// methods cannot aim ([`not_convergent`]). Refuses a bad target, a mode other than
    /// composite and a fixed sample distance.
    pub fn new(
        scene: &Scene,
        spec: &FrameSpec,
        target: f64,
        methods: &[Method],
        classifications: &[Classification],
        model: &CostModel,
        base: &AllOptions,
    ) -> Result<Search> {
        Quality::target_error(target)?;
        if *scene.mode() != RenderMode::Composite {
            return Err(Error::param(
                "target-error",
                format!(
                    "the {} mode has no error to aim at (composite only): set --sample-distance",
                    scene.mode()
                ),
            ));
        }
        if spec.sample_distance.is_some() {
            return Err(Error::param(
                "target-error",
                "a target chooses the sample distance: leave --sample-distance out",
            ));
        }
        let voxel = scene.volume().min_spacing();
        let diag = 2.0 * scene.volume().bounding_radius();
        let h_min = (MIN_STEP_VOXELS * voxel).max(4.0 * diag / MAX_SAMPLES_PER_RAY);
        let h_max = (MAX_STEP_VOXELS * voxel).min(diag);
        let scale = f64::from(PROBE_SIDE) / f64::from(spec.width.max(spec.height));
        let probe_size = if scale < 1.0 {
            (
                ((f64::from(spec.width) * scale).round() as u32).max(1),
                ((f64::from(spec.height) * scale).round() as u32).max(1),
            )
        } else {
            (spec.width, spec.height)
        };
        let mut candidates = Vec::new();
        let mut fixed_scenes = Vec::new();
        let mut next = Vec::new();
        for &method in methods {
            for &c in classifications {
                let fixed = scene
                    .clone()
                    .with_classification(ClassificationDecision::fixed(c));
                let mut cand = Candidate {
                    method,
                    classification: c,
                    sample_distance: scene.default_sample_distance().clamp(h_min, h_max),
                    termination: 1.0,
                    estimate: None,
                    probes: Vec::new(),
                    predicted_ms: None,
                    meets: false,
                    settled: false,
                    efficiency: 1.0,
                    refused: None,
                };
                if let Err(e) = crate::scene::labels::check_scene(&fixed, c.into()) {
                    cand.refused = Some(e.to_string());
                }
                if let Some(why) = not_convergent(base, method) {
                    cand.refused = Some(why.to_string());
                }
                next.push(cand.sample_distance);
                candidates.push(cand);
                fixed_scenes.push(fixed);
            }
        }
        let first_round = (0..candidates.len())
            .filter(|&i| candidates[i].refused.is_none())
            .collect();
        Ok(Search {
            scene: scene.clone(),
            spec: *spec,
            model: model.clone(),
            target,
            aim: 0.5 * target,
            voxel,
            h_min,
            h_max,
            probe_size,
            candidates,
            fixed_scenes,
            next,
            first_round,
            pending: None,
            started: Instant::now(),
        })
    }

    /// The next estimate to make, or `None` once the search has ended ([`Search::finish`]
    /// then makes the choice). The probe handed out last and not yet recorded is handed out
    /// again.
    pub fn next_probe(&mut self) -> Result<Option<Probe>> {
        if let Some(p) = self.pending {
            return Ok(Some(p));
        }
        let i = match self.first_round.pop_front() {
            Some(i) => i,
            None => match self.cheapest_open()? {
                Some(i) => i,
                None => return Ok(None),
            },
        };
        let h = self.next[i];
        let probe = Probe {
            candidate: i,
            method: self.candidates[i].method,
            termination: termination_for(self.target, h / self.voxel),
            spec: FrameSpec::new(self.probe_size.0, self.probe_size.1).with_sample_distance(h),
        };
        self.pending = Some(probe);
        Ok(Some(probe))
    }

    /// The scene `probe` renders: the frame's, with its candidate's classification fixed.
    pub fn scene(&self, probe: &Probe) -> &Scene {
        &self.fixed_scenes[probe.candidate]
    }

    /// Takes the estimate `probe` asked for back; an estimate that failed (a frame the
    /// method cannot draw) leaves the candidate out, with the error as the reason. Refuses a
    /// probe that is not the one handed out last.
    pub fn record(&mut self, probe: &Probe, estimate: Result<ErrorEstimate>) -> Result<()> {
        if self.pending.as_ref() != Some(probe) {
            return Err(Error::param(
                "probe",
                "a probe the search did not hand out last (record each probe once, in order)",
            ));
        }
        self.pending = None;
        let i = probe.candidate;
        let est = match estimate {
            Ok(est) => est,
            Err(e) => {
                self.candidates[i].refused = Some(e.to_string());
                return Ok(());
            }
        };
        let h = probe.spec.sample_distance.unwrap_or(est.sample_distance);
        self.candidates[i].estimate = Some(est);
        let efficiency = efficiency(
            &self.model,
            &self.scene,
            self.probe_size,
            &self.candidates[i],
        )?;
        let aim = self.aim;
        let cand = &mut self.candidates[i];
        cand.probes.push((h, est.rmse));
        cand.sample_distance = h;
        cand.termination = probe.termination;
        cand.efficiency = efficiency;
        cand.meets = est.rmse <= aim * ACCEPT;
        let within = est.rmse <= aim * ACCEPT && est.rmse >= aim / ACCEPT;
        let stuck_fine = est.rmse > aim && h <= self.h_min * (1.0 + 1e-9);
        let stuck_coarse = est.rmse < aim && h >= self.h_max * (1.0 - 1e-9);
        cand.settled = within || stuck_fine || stuck_coarse || cand.probes.len() >= MAX_PROBES;
        let ratio = if est.rmse > 0.0 { aim / est.rmse } else { 16.0 };
        self.next[i] = (h * ratio.powf(1.0 / est.order.max(PREDICT_MIN_ORDER)))
            .clamp(h / 16.0, h * 16.0)
            .clamp(self.h_min, self.h_max);
        Ok(())
    }

    /// The predicted milliseconds of candidate `c` at step `h` and the frame's size.
    fn predict(&self, c: &Candidate, h: f64) -> Result<Option<f64>> {
        predict(&self.model, &self.scene, &self.spec, c, h)
    }

    /// The cheapest unsettled candidate at its predicted step, if it could beat the cheapest
    /// settled one that meets the target.
    fn cheapest_open(&self) -> Result<Option<usize>> {
        let cost = |i: usize, h: f64| -> Result<f64> {
            Ok(self
                .predict(&self.candidates[i], h)?
                .unwrap_or(f64::INFINITY))
        };
        let mut best_settled = f64::INFINITY;
        let mut cheapest: Option<(usize, f64)> = None;
        for (i, c) in self.candidates.iter().enumerate() {
            if c.refused.is_some() {
                continue;
            }
            if c.settled {
                if c.meets {
                    best_settled = best_settled.min(cost(i, c.sample_distance)?);
                }
            } else {
                let ms = cost(i, self.next[i])?;
                if cheapest.is_none_or(|(_, m)| ms < m) {
                    cheapest = Some((i, ms));
                }
            }
        }
        Ok(match cheapest {
            Some((i, ms)) if ms < REFINE_MARGIN * best_settled => Some(i),
            _ => None,
        })
    }

    /// The choice: the settled candidate that meets the target at the least predicted time,
    /// or the refusal with the best reachable error. Refuses a search with a probe handed out
    /// and not recorded.
    pub fn finish(mut self) -> Result<Choice> {
        if self.pending.is_some() {
            return Err(Error::param(
                "probe",
                "the search was finished with a probe handed out and not recorded",
            ));
        }
        let probe_time = self.started.elapsed();
        let start = Instant::now();
        for i in 0..self.candidates.len() {
            let c = &self.candidates[i];
            if c.refused.is_none() {
                let ms = self.predict(c, c.sample_distance)?;
                self.candidates[i].predicted_ms = ms;
            }
        }
        let (target, voxel, h_min) = (self.target, self.voxel, self.h_min);
        let candidates = self.candidates;
        let chosen = candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| c.meets && c.settled && c.predicted_ms.is_some())
            .min_by(|a, b| {
                a.1.predicted_ms
                    .unwrap()
                    .total_cmp(&b.1.predicted_ms.unwrap())
            })
            .map(|(i, _)| i);
        let model_time = start.elapsed();
        let Some(chosen) = chosen else {
            let best = candidates
                .iter()
                .filter_map(|c| c.estimate.map(|e| (c, e.rmse)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            return Err(Error::param(
                "target-error",
                match best {
                    Some((c, e)) => format!(
                        "{target:e} cannot be reached here: the best estimated RMSE is {e:.2e} \
                         ({} {} at {:.4} voxel, the finest step the probes take is {:.4} voxel); \
                         ask for {:.1e} or more",
                        c.method.name(),
                        c.classification.name(),
                        c.sample_distance / voxel,
                        h_min / voxel,
                        2.0 * e / ACCEPT
                    ),
                    None => format!(
                        "no candidate can aim at it: {}",
                        candidates
                            .iter()
                            .filter_map(|c| c.refused.as_deref())
                            .next()
                            .unwrap_or("no candidates")
                    ),
                },
            ));
        };
        Ok(Choice {
            target,
            candidates,
            chosen,
            probe_size: self.probe_size,
            probe_time,
            model_time,
        })
    }
}

/// The predicted milliseconds of candidate `c` at step `h` and `spec`'s size: `model`'s line
/// with its per-sample part scaled by the candidate's probe efficiency.
fn predict(
    model: &CostModel,
    scene: &Scene,
    spec: &FrameSpec,
    c: &Candidate,
    h: f64,
) -> Result<Option<f64>> {
    let work = Work::of(scene, spec.width, spec.height, h)?;
    Ok(model
        .line(c.method, c.classification)
        .map(|l| l.predict_ms(work, c.efficiency)))
}

/// What the scene's own probe frames took against what `model` predicts for them (the
/// per-sample part only): empty-space skipping and early termination, which the dense
/// calibration scene does not have, make it below 1. From the last estimate's frames at
/// `h / 2` and `h / 4`, clamped to [[`MIN_EFFICIENCY`], [`MAX_EFFICIENCY`]]; 1 without an
/// estimate.
fn efficiency(model: &CostModel, scene: &Scene, probe: (u32, u32), c: &Candidate) -> Result<f64> {
    let (Some(est), Some(line)) = (c.estimate, model.line(c.method, c.classification)) else {
        return Ok(1.0);
    };
    let (mut measured, mut predicted) = (0.0, 0.0);
    for (k, t) in [(0.5, est.finer_times.0), (0.25, est.finer_times.1)] {
        let w = Work::of(scene, probe.0, probe.1, k * est.sample_distance)?;
        measured += (t.as_secs_f64() * 1e3 - line.a_ms).max(0.0);
        predicted += line.per_sample_ms(w);
    }
    Ok(if predicted > 0.0 {
        (measured / predicted).clamp(MIN_EFFICIENCY, MAX_EFFICIENCY)
    } else {
        1.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn work(msamples: f64, kslices: f64) -> Work {
        Work { msamples, kslices }
    }

    /// The fit recovers an exact line, and drops a coefficient that would be negative.
    #[test]
    fn the_fit_recovers_a_line() {
        let rows: Vec<(Work, f64)> = [(1.0, 0.1), (2.0, 0.2), (4.0, 0.1), (8.0, 0.4)]
            .iter()
            .map(|&(s, k)| (work(s, k), 3.0 + 2.0 * s + 10.0 * k))
            .collect();
        let l = fit(Method::Raycast, Classification::PostClassified, &rows);
        assert!((l.a_ms - 3.0).abs() < 1e-9, "{l:?}");
        assert!((l.ms_per_msample - 2.0).abs() < 1e-9, "{l:?}");
        assert!((l.ms_per_kslice - 10.0).abs() < 1e-9, "{l:?}");
        assert!(l.fit_rms < 1e-9);
        // Time falling with slices: that coefficient is dropped, not negative.
        let rows: Vec<(Work, f64)> = [(1.0, 0.1), (2.0, 0.4), (4.0, 0.2), (8.0, 0.8)]
            .iter()
            .map(|&(s, k)| (work(s, k), 1.0 + 2.0 * s - 1.0 * k))
            .collect();
        let l = fit(Method::Raycast, Classification::PostClassified, &rows);
        assert_eq!(l.ms_per_kslice, 0.0, "{l:?}");
        assert!(l.a_ms >= 0.0 && l.ms_per_msample > 1.5, "{l:?}");
    }

    /// A cost model whose lines make the ray caster cheaper than view-aligned slicing per
    /// sample, both classifications alike.
    fn model() -> CostModel {
        let line = |m: Method, c: Classification, b: f64| CostLine {
            method: m.name().into(),
            classification: c.name().into(),
            a_ms: 1.0,
            ms_per_msample: b,
            ms_per_kslice: 0.0,
            fit_rms: 0.0,
        };
        let mut lines = Vec::new();
        for c in CLASSIFICATIONS {
            lines.push(line(Method::Raycast, c, 10.0));
            lines.push(line(Method::ViewAligned, c, 20.0));
        }
        CostModel {
            key: "test".into(),
            lines,
            calibration_s: 0.0,
        }
    }

    /// An estimate of a second-order method: `k h^2` per voxel-squared step.
    fn second_order(h: f64, voxel: f64, k: f64) -> ErrorEstimate {
        ErrorEstimate {
            step_correlation: 1.0,
            sample_distance: h,
            rmse: k * (h / voxel).powi(2),
            order: 2.0,
            differences: (0.0, 0.0),
            finer_times: (Duration::from_millis(2), Duration::from_millis(4)),
        }
    }

    /// The search, driven with estimates of a known error model instead of frames: every
    /// candidate is probed once first, each estimate is taken back once and in order, and the
    /// choice is the cheaper method at the step where `k h^2` lands within ACCEPT of half the
    /// target. A candidate whose estimate failed is left out with the error.
    #[test]
    fn the_search_hands_out_probes_and_chooses_from_their_estimates() {
        let p = Phantom::Sphere;
        let scene = Scene::new(p.volume(16).unwrap(), p.transfer_function());
        let voxel = scene.volume().min_spacing();
        let spec = FrameSpec::new(64, 64);
        let base = AllOptions::default();
        let methods = [Method::Raycast, Method::ViewAligned];
        let mut search = Search::new(
            &scene,
            &spec,
            1e-3,
            &methods,
            &[Classification::PostClassified],
            &model(),
            &base,
        )
        .unwrap();
        let mut seen = Vec::new();
        while let Some(probe) = search.next_probe().unwrap() {
            // Handed out again until recorded.
            assert_eq!(search.next_probe().unwrap(), Some(probe));
            assert_eq!(probe.spec.width, 64);
            seen.push(probe.candidate);
            let h = probe.spec.sample_distance.unwrap();
            let est = if probe.method == Method::ViewAligned {
                Err(Error::param("test", "this frame failed"))
            } else {
                Ok(second_order(h, voxel, 4e-3))
            };
            search.record(&probe, est).unwrap();
            // A probe recorded twice is refused.
            assert!(search
                .record(&probe, Ok(second_order(h, voxel, 4e-3)))
                .is_err());
            assert!(seen.len() < 20, "the search does not end: {seen:?}");
        }
        assert_eq!(&seen[..2], &[0, 1], "every candidate first, once");
        let choice = search.finish().unwrap();
        let best = choice.best();
        assert_eq!(best.method, Method::Raycast);
        let failed = choice.candidates[1].refused.as_deref().unwrap_or_default();
        assert!(failed.contains("this frame failed"), "{failed}");
        let e = best.estimate.unwrap().rmse;
        assert!(
            (0.5e-3 / ACCEPT..=0.5e-3 * ACCEPT).contains(&e),
            "{}",
            choice.explain(voxel)
        );
        assert!((e - 4e-3 * (best.sample_distance / voxel).powi(2)).abs() < 1e-15);
        assert_eq!(
            best.termination,
            termination_for(1e-3, best.sample_distance / voxel)
        );
        // Finishing with a probe out is refused; so is a target no step reaches.
        let mut s = Search::new(
            &scene,
            &spec,
            1e-3,
            &methods,
            &CLASSIFICATIONS,
            &model(),
            &base,
        )
        .unwrap();
        s.next_probe().unwrap();
        assert!(s.finish().is_err());
        let mut s = Search::new(
            &scene,
            &spec,
            1e-5,
            &[Method::Raycast],
            &[Classification::PostClassified],
            &model(),
            &base,
        )
        .unwrap();
        while let Some(probe) = s.next_probe().unwrap() {
            let h = probe.spec.sample_distance.unwrap();
            s.record(&probe, Ok(second_order(h, voxel, 1.0))).unwrap();
        }
        let e = s.finish().unwrap_err().to_string();
        assert!(e.contains("cannot be reached here"), "{e}");
    }

    /// A calibration records each point's fastest frame and fits a line per method and
    /// classification; a point of another calibration and a bad time are refused.
    #[test]
    fn a_calibration_fits_the_times_it_records() {
        let mut cal = Calibration::new(&[Method::Raycast], &[16, 32]).unwrap();
        assert_eq!(cal.points().len(), 2 * 2 * 3);
        let points = cal.points_of(Method::Raycast);
        for p in &points {
            let w = Work::of(
                &cal.scene(p),
                p.spec.width,
                p.spec.height,
                p.spec.sample_distance.unwrap(),
            )
            .unwrap();
            let ms = 2.0 + 100.0 * w.msamples + 3.0 * w.kslices;
            cal.record(p, &[ms + 5.0, ms, ms + 1.0]).unwrap();
        }
        let lines = cal.lines();
        assert_eq!(lines.len(), 2);
        for l in &lines {
            assert!((l.a_ms - 2.0).abs() < 1e-6, "{l:?}");
            assert!((l.ms_per_msample - 100.0).abs() < 1e-4, "{l:?}");
        }
        let mut other = points[0];
        other.spec.width = 7;
        assert!(cal.record(&other, &[1.0]).is_err());
        assert!(cal.record(&points[0], &[]).is_err());
        assert!(cal.record(&points[0], &[f64::NAN]).is_err());
    }

    /// Targets and PSNRs outside the accepted range are refused by name.
    #[test]
    fn bad_targets_are_refused() {
        for e in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-7, 0.5] {
            let msg = Quality::target_error(e).unwrap_err().to_string();
            assert!(msg.contains("target-error"), "{msg}");
        }
        assert_eq!(
            Quality::target_psnr(40.0).unwrap(),
            Quality::TargetError(1e-2)
        );
        assert!(Quality::target_psnr(150.0).is_err());
        assert!(Quality::target_psnr(f64::NAN).is_err());
    }

    /// The candidates follow what the user fixed; the reference is refused by name.
    #[test]
    fn candidates_follow_the_fixed_choices() {
        let (m, c) = candidates(None, ClassificationChoice::Auto).unwrap();
        assert_eq!(
            (m.as_slice(), c.as_slice()),
            (&METHODS[..], &CLASSIFICATIONS[..])
        );
        let (m, c) = candidates(
            Some(Method::AxisAligned),
            ClassificationChoice::PostClassified,
        )
        .unwrap();
        assert_eq!(m, [Method::AxisAligned]);
        assert_eq!(c, [Classification::PostClassified]);
        let e = candidates(Some(Method::Reference), ClassificationChoice::Auto)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--method reference with a target"), "{e}");
    }

    /// Early termination errs by at most a tenth of the target, and never more than the
    /// step's automatic level.
    #[test]
    fn termination_follows_the_target() {
        assert_eq!(termination_for(1e-2, 4.0), 0.999);
        assert_eq!(termination_for(3e-4, 4.0), (1.0 - 3e-5f64) as f32);
        // At 0.1 voxel the automatic level (1e-5) is below 1e-3 / 10.
        assert_eq!(termination_for(1e-2, 0.1), (1.0 - 1e-5f64) as f32);
    }

    /// The work of a frame: an orthographic view down an axis of a cube sees every ray
    /// cross the whole cube.
    #[test]
    fn work_counts_the_chords() {
        let p = Phantom::Sphere;
        let v = p.volume(16).unwrap();
        let side = v.extent().x;
        let scene =
            Scene::new(v, p.transfer_function()).with_camera(crate::Camera::orbit(0.0, 0.0));
        let w = Work::of(&scene, 100, 100, side / 10.0).unwrap();
        assert!((w.kslices * 1e3 - 10.0).abs() < 1e-6, "{w:?}");
        assert!(w.msamples > 0.0 && w.msamples <= 100.0 * 100.0 * 10.0 / 1e6 + 1e-12);
    }
}
