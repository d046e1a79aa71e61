//! The benchmark: every method x sample distance x framebuffer format on a set of scenes,
//! timed, measured against the CPU reference, and set against this machine's fill-rate
//! baseline. `volslice sweep` is a thin layer over [`run`].
//!
//! # What is measured, per (scene, method, sample distance, format)
//!
//! - **GPU time per frame**: the median of [`SweepConfig::repeats`] frames after
//!   [`SweepConfig::warmup`] warm-up frames, from timestamp queries where the device has them
//!   ([`FrameStats::timing`](crate::FrameStats::timing)`.best()`), else wall time around
//!   submit and wait ([`SweepRow::gpu_timed`] says which);
//! - **CPU time for proxy geometry** ([`FrameStats::geometry_cpu`](crate::FrameStats)), median
//!   over the same frames;
//! - **GPU memory held** after the frames ([`Renderer::gpu_memory_bytes`](crate::Renderer));
//! - **error against the reference**: RMSE, PSNR and max abs error of premultiplied RGB and
//!   alpha against the f64 CPU reference ([`crate::methods::reference`]) at
//!   [`SweepConfig::reference_step_vox`] voxels, both rendered at [`SweepConfig::error_size`]
//!   (a second frame of each configuration, since the f64 reference at the timing size costs
//!   too much CPU time);
//! - **samples per second** and its ratio to the fill-rate baseline ([`FillRate`]).
//!
//! # What counts as a sample
//!
//! Counted analytically on the CPU from the same camera and geometry (the whole slices, as a
//! plain slicer draws them; what the GPU really ran, with skipping and culling, is measured
//! separately where the device has pipeline statistics: [`SweepRow::fragments`], the CSV's
//! `fragments_gpu`):
//! - view-aligned slicing: the pixel area of every proxy polygon as projected
//!   ([`ProxyGeometry`], the same planes the renderer draws), summed: the fragments whose ray
//!   meets a slice. The renderer rasterises each polygon grown by 0.1 pixel and discards the
//!   extra fragments; those (perimeter x 0.1 px) are not counted;
//! - axis-aligned slicing: the projected area of every slice quad (the stack's box
//!   cross-section at each slice position, placed exactly as the renderer places them);
//! - ray casting: for every pixel, the number of segments its ray is cut into,
//!   `ceil(chord / step)` (the reference's and the GPU ray caster's sample placement). With
//!   early termination or empty-space skipping the ray caster takes fewer steps than that:
//!   for those rows the count is the *nominal* one (`samples_kind` says so), so their
//!   samples per second are "effective" samples (what a plain ray caster would need to do
//!   the same work), not steps actually taken. Slicer rows with skipping or culling are
//!   nominal in the same way.
//!
//! The fill-rate baseline for a (scene, sample distance, format) draws `N` full-screen
//! blended triangles with the trivial `shaders/fill.wgsl` into a target of the same format and
//! timing size, `N` = the view-aligned slice count at that sample distance; its samples per
//! second are `W * H * N / time`. A method's ratio is its samples per second over that.
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! use volslice::scene::phantom::Phantom;
//! use volslice::measure::sweep::{self, SweepConfig, SweepScene};
//! use volslice::Scene;
//! let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
//! let p = Phantom::Ct;
//! let scenes = [SweepScene::new("ct 32^3", Scene::new(p.volume(32)?, p.transfer_function()))];
//! let result = sweep::run(&ctx, &scenes, &SweepConfig::quick(), &mut |_| {})?;
//! print!("{}", result.to_csv());
//! # Ok(()) }
//! ```

use std::time::Duration;

use web_time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::gpu::resources::{uniform_buffer, uniform_entry};
use crate::gpu::{GpuContext, GpuTimer, Target, TargetFormat};
use crate::measure::compare::Entry;
use crate::measure::draw::Canvas;
use crate::measure::metrics::{self, Metrics};
use crate::methods::axis_aligned::{self, selection_direction, Axis, AxisAlignedOptions};
use crate::methods::proxy::{ProxyGeometry, SliceSetup};
use crate::methods::raycast::{
    BrickGrid, RaycastOptions, RaycastRenderer, DEFAULT_EARLY_TERMINATION,
};
use crate::methods::reference::{ray_box, ReferenceRenderer};
use crate::methods::MethodConfig;
use crate::render::{FrameSpec, Method, Renderer};
use crate::scene::camera::CameraFrame;
use crate::scene::mode::RenderMode;
use crate::scene::optics::Termination;
use crate::scene::preintegration::{Classification, PreintegrationTable};
use crate::scene::transfer::{ControlPoint, TransferFunction};
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// One scene of the sweep, with the name its rows carry.
#[derive(Clone, Debug)]
pub struct SweepScene {
    /// Name in the CSV and the plot.
    pub name: String,
    /// The scene.
    pub scene: Scene,
}

impl SweepScene {
    /// A named scene.
    pub fn new(name: impl Into<String>, scene: Scene) -> SweepScene {
        SweepScene {
            name: name.into(),
            scene,
        }
    }
}

/// How to run a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepConfig {
    /// Size of the timed frames, `(width, height)`.
    pub time_size: (u32, u32),
    /// Size of the frames measured against the CPU reference.
    pub error_size: (u32, u32),
    /// Sample distances in voxels (multiples of the volume's smallest spacing).
    pub sample_distances_vox: Vec<f64>,
    /// Framebuffer formats (every one runs: where the device cannot blend one, the slicers
    /// composite it in the shader); a renderer that cannot be created for one is listed in
    /// [`Sweep::skipped`].
    pub formats: Vec<TargetFormat>,
    /// The methods; each entry's format is replaced by the format being swept.
    pub entries: Vec<Entry>,
    /// Untimed frames before a renderer's first timed frame (at least one). Each method and
    /// format has one renderer for all sample distances, so later sample distances reuse its
    /// pipelines and uploads; the timestamps bracket only GPU work.
    pub warmup: usize,
    /// Timed frames; the median is reported.
    pub repeats: usize,
    /// Sample distance of the CPU f64 reference, in voxels.
    pub reference_step_vox: f64,
    /// The rendering modes each scene is swept in (composite by default); a scene in another
    /// mode is reported as `name (mode)`, against the reference's exact projection or
    /// surface.
    pub modes: Vec<RenderMode>,
}

/// The sweep's standard line-up: the ray caster marching every step, the ray caster with
/// empty-space skipping and early termination, axis-aligned slicing with the two-slice blend,
/// and view-aligned slicing (at their defaults: slices per pass, skipping and culling), each
/// slicer with neither skipping nor culling ("plain"), each slicer at the other count:
/// axis-aligned with 64 slices per pass, view-aligned with one polygon per plane (all of these
/// choosing their classification per scene and step, the default); and the fast ray caster and
/// both default slicers post-classified ("post") and pre-integrated ("pre").
pub fn default_entries() -> Vec<Entry> {
    let e = |label: &str, config| Entry::new(label, config);
    let raycast = |skip_and_terminate: bool| {
        MethodConfig::Raycast(RaycastOptions {
            early_termination: if skip_and_terminate {
                Termination::Auto
            } else {
                Termination::Off
            },
            empty_space_skipping: skip_and_terminate,
            ..RaycastOptions::default()
        })
    };
    let axis = MethodConfig::default_for(Method::AxisAligned);
    let view = MethodConfig::default_for(Method::ViewAligned);
    let plain = |c: MethodConfig| {
        c.with_empty_space_skipping(false)
            .with_early_termination(Termination::Off)
    };
    vec![
        e("raycast", raycast(false)),
        e("raycast+ess+et", raycast(true)),
        // The slicers at their defaults: empty-space skipping and culling on (front to back).
        e("axis", axis),
        e("view", view),
        // Neither: every slice across the whole box, back to front.
        e("axis plain", plain(axis)),
        e("view plain", plain(view)),
        // The other number of slices per fragment (gpu::composite), without skipping or
        // culling (to compare with the plain ones): the same samples, one blend per slice
        // (view x1, the textbook polygon per plane) or per run of 64 (axis x64, the default
        // where the device cannot blend the format).
        e("axis x64", plain(axis).with_slices_per_pass(Some(64))),
        e("view x1", plain(view).with_slices_per_pass(Some(1))),
        // Each classification fixed, at the defaults otherwise (the rows above choose one
        // per scene and step: `auto`).
        e(
            "raycast+ess+et post",
            raycast(true).with_classification(Classification::PostClassified),
        ),
        e(
            "axis post",
            axis.with_classification(Classification::PostClassified),
        ),
        e(
            "view post",
            view.with_classification(Classification::PostClassified),
        ),
        e(
            "raycast+ess+et pre",
            raycast(true).with_classification(Classification::PreIntegrated),
        ),
        e(
            "axis pre",
            axis.with_classification(Classification::PreIntegrated),
        ),
        e(
            "view pre",
            view.with_classification(Classification::PreIntegrated),
        ),
    ]
}

impl SweepConfig {
    /// The full benchmark: 512x512 timed frames, errors at 256x256 against the reference at
    /// 0.25 voxel, sample distances 2, 1, 0.5, 0.25 voxels, all three formats, median of 3
    /// after one warm-up.
    pub fn full() -> SweepConfig {
        SweepConfig {
            time_size: (512, 512),
            error_size: (256, 256),
            sample_distances_vox: vec![2.0, 1.0, 0.5, 0.25],
            formats: TargetFormat::ALL.to_vec(),
            entries: default_entries(),
            warmup: 1,
            repeats: 3,
            reference_step_vox: 0.25,
            modes: vec![RenderMode::Composite],
        }
    }

    /// A smoke run: 48x48 frames (timed and measured at the same size), sample distances 1 and
    /// 0.5 voxel, all formats, one repeat.
    pub fn quick() -> SweepConfig {
        SweepConfig {
            time_size: (48, 48),
            error_size: (48, 48),
            sample_distances_vox: vec![1.0, 0.5],
            repeats: 1,
            ..SweepConfig::full()
        }
    }

    fn check(&self) -> Result<()> {
        let size_ok = |(w, h): (u32, u32)| w > 0 && h > 0;
        if !size_ok(self.time_size) || !size_ok(self.error_size) {
            return Err(Error::param("size", "image sizes must be positive"));
        }
        if self.sample_distances_vox.is_empty()
            || self
                .sample_distances_vox
                .iter()
                .any(|d| !(d.is_finite() && *d > 0.0))
        {
            return Err(Error::param(
                "sample-distances",
                "need at least one finite positive sample distance",
            ));
        }
        if self.modes.is_empty() {
            return Err(Error::param("modes", "need at least one rendering mode"));
        }
        if !(self.reference_step_vox.is_finite() && self.reference_step_vox > 0.0) {
            return Err(Error::param(
                "reference-step",
                "must be finite and positive",
            ));
        }
        if self.formats.is_empty() || self.entries.is_empty() {
            return Err(Error::param("sweep", "need at least one format and method"));
        }
        if self.repeats == 0 {
            return Err(Error::param("repeats", "must be at least 1"));
        }
        Ok(())
    }
}

/// Progress of a sweep: `done` of `total` steps, and what runs next.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Steps finished.
    pub done: usize,
    /// Steps in all.
    pub total: usize,
    /// The step that starts now.
    pub message: String,
}

/// One fill-rate baseline measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Baseline {
    /// Full-screen triangles drawn.
    pub triangles: u32,
    /// Median time of one frame of them.
    pub time: Duration,
    /// Whether `time` is from timestamp queries.
    pub gpu_timed: bool,
    /// `W * H * triangles / time`.
    pub samples_per_s: f64,
}

impl Baseline {
    /// Median frame time in milliseconds; NaN for [`Baseline::unavailable`].
    pub fn ms(&self) -> f64 {
        if self.samples_per_s.is_nan() {
            f64::NAN
        } else {
            self.time.as_secs_f64() * 1e3
        }
    }

    /// No baseline: the device cannot blend the format (samples per second NaN).
    pub fn unavailable() -> Baseline {
        Baseline {
            triangles: 0,
            time: Duration::ZERO,
            gpu_timed: false,
            samples_per_s: f64::NAN,
        }
    }
}

/// One row of the sweep.
#[derive(Clone, Debug)]
pub struct SweepRow {
    /// The scene's name.
    pub scene: String,
    /// The entry's label.
    pub label: String,
    /// The method.
    pub method: Method,
    /// The framebuffer format.
    pub format: TargetFormat,
    /// Sample distance in voxels.
    pub sample_distance_vox: f64,
    /// Sample distance in world units.
    pub sample_distance: f64,
    /// Slices drawn (slicing methods).
    pub slices: Option<u32>,
    /// Samples of one timed frame (see the [module docs](self) for what counts).
    pub samples: f64,
    /// What `samples` counts.
    pub samples_kind: &'static str,
    /// Median frame time: GPU time when `gpu_timed`, else wall time.
    pub time: Duration,
    /// True when `time` comes from timestamp queries.
    pub gpu_timed: bool,
    /// Median wall time from submit until the GPU finished.
    pub wall: Duration,
    /// Median CPU time on proxy geometry (slicing methods).
    pub geometry_cpu: Option<Duration>,
    /// GPU memory held after the frames.
    pub gpu_memory_bytes: u64,
    /// Error against the reference at [`SweepConfig::error_size`].
    pub metrics: Metrics,
    /// The fill-rate baseline of this (scene, sample distance, format).
    pub baseline: Baseline,
    /// Fragments the slices ran in one frame, measured by the GPU (pipeline statistics, in
    /// one more frame after the timed ones) where the device counts; `None` for the ray
    /// casters and elsewhere.
    pub fragments: Option<u64>,
    /// The classification the frames used and, where it was chosen (`auto`), why.
    pub classification: Option<crate::scene::classification::ClassificationDecision>,
    /// The early-termination threshold they used (`None`: none).
    pub termination: Option<f32>,
}

impl SweepRow {
    /// Samples per second of the timed frames.
    pub fn samples_per_s(&self) -> f64 {
        self.samples / self.time.as_secs_f64().max(1e-12)
    }

    /// Samples per second as a fraction of the fill-rate baseline's (NaN without one).
    pub fn fill_ratio(&self) -> f64 {
        if self.baseline.samples_per_s.is_nan() {
            return f64::NAN;
        }
        self.samples_per_s() / self.baseline.samples_per_s.max(1e-12)
    }
}

/// The outcome of [`run`].
#[derive(Clone, Debug)]
pub struct Sweep {
    /// One row per (scene, sample distance, format, method) that ran, in that order.
    pub rows: Vec<SweepRow>,
    /// Configurations that could not run, with the reason.
    pub skipped: Vec<String>,
    /// Per scene: its name, the CPU reference's wall time and sample distance (world units).
    pub references: Vec<(String, Duration, f64)>,
    /// The adapter.
    pub adapter: String,
    /// The configuration.
    pub config: SweepConfig,
    /// Wall time of the whole sweep.
    pub elapsed: Duration,
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v.get(v.len() / 2).copied().unwrap_or_default()
}

/// Runs the sweep on every scene. `progress` is called before each step (references,
/// baselines, method configurations).
pub fn run(
    ctx: &GpuContext,
    scenes: &[SweepScene],
    config: &SweepConfig,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Sweep> {
    config.check()?;
    if scenes.is_empty() {
        return Err(Error::param("scenes", "nothing to sweep"));
    }
    let start = Instant::now();
    let cells = config.sample_distances_vox.len() * config.formats.len();
    let total = scenes.len() * config.modes.len() * (1 + cells * (1 + config.entries.len()));
    // Each scene in each mode, composite keeping the scene's own name.
    let scenes: Vec<SweepScene> = scenes
        .iter()
        .flat_map(|sc| {
            config.modes.iter().map(move |mode| SweepScene {
                name: match mode {
                    RenderMode::Composite => sc.name.clone(),
                    m => format!("{} ({m})", sc.name),
                },
                scene: sc.scene.clone().with_mode(mode.clone()),
            })
        })
        .collect();
    let mut done = 0;
    let mut step = |done: &mut usize, message: String| {
        progress(&Progress {
            done: *done,
            total,
            message,
        });
        *done += 1;
    };
    let (tw, th) = config.time_size;
    let (ew, eh) = config.error_size;
    let mut fill = FillRate::new(ctx)?;
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    let mut references = Vec::new();
    for sc in &scenes {
        let scene = &sc.scene;
        let voxel = scene.volume().min_spacing();
        let ref_h = config.reference_step_vox * voxel;
        step(
            &mut done,
            format!(
                "{}: CPU f64 reference {ew}x{eh} at {} voxel",
                sc.name, config.reference_step_vox
            ),
        );
        let t0 = Instant::now();
        let reference = ReferenceRenderer::new()
            .render_image(scene, &FrameSpec::new(ew, eh).with_sample_distance(ref_h))?;
        references.push((sc.name.clone(), t0.elapsed(), ref_h));
        let cam = scene.camera_frame(tw, th)?;
        for &format in &config.formats {
            // One renderer per method for all sample distances of this format, so uploads
            // (volume, stacks) happen once and only the frames are timed.
            let mut renderers: Vec<Option<Box<dyn Renderer>>> = Vec::new();
            for entry in &config.entries {
                match entry.config.with_format(format).renderer(Some(ctx)) {
                    Ok(r) => renderers.push(Some(r)),
                    Err(e) => {
                        skipped.push(format!(
                            "{}: {} {}: {e}",
                            sc.name,
                            entry.label,
                            format.name()
                        ));
                        renderers.push(None);
                    }
                }
            }
            for (sd_index, &sd_vox) in config.sample_distances_vox.iter().enumerate() {
                let h = sd_vox * voxel;
                let time_spec = FrameSpec::new(tw, th).with_sample_distance(h);
                let error_spec = FrameSpec::new(ew, eh).with_sample_distance(h);
                let view_slices = view_slice_count(scene, &cam, h)?;
                step(
                    &mut done,
                    format!(
                        "{}: fill-rate baseline, {view_slices} triangles, {}",
                        sc.name,
                        format.name()
                    ),
                );
                // The baseline blends by the hardware; a format the device cannot blend (its
                // slices composite in the shader) has none, and its ratios are NaN.
                let baseline = if format.blendable(ctx) {
                    fill.measure(
                        format,
                        tw,
                        th,
                        view_slices.max(1),
                        config.warmup,
                        config.repeats,
                    )?
                } else {
                    Baseline::unavailable()
                };
                for (entry, r) in config.entries.iter().zip(renderers.iter_mut()) {
                    step(
                        &mut done,
                        format!(
                            "{}: {} {} at {sd_vox} voxel",
                            sc.name,
                            entry.label,
                            format.name()
                        ),
                    );
                    let Some(r) = r else { continue };
                    let row = measure(
                        r.as_mut(),
                        scene,
                        &cam,
                        entry,
                        format,
                        (time_spec, error_spec),
                        config,
                        &reference,
                        sd_index == 0,
                    );
                    match row {
                        Ok(mut row) => {
                            row.scene = sc.name.clone();
                            row.sample_distance_vox = sd_vox;
                            row.baseline = baseline;
                            rows.push(row);
                        }
                        Err(e) => skipped.push(format!(
                            "{}: {} {} at {sd_vox} voxel: {e}",
                            sc.name,
                            entry.label,
                            format.name()
                        )),
                    }
                }
            }
        }
    }
    Ok(Sweep {
        rows,
        skipped,
        references,
        adapter: ctx.describe(),
        config: config.clone(),
        elapsed: start.elapsed(),
    })
}

#[expect(
    clippy::too_many_arguments,
    reason = "one call site, all of it context"
)]
fn measure(
    r: &mut dyn Renderer,
    scene: &Scene,
    cam: &CameraFrame,
    entry: &Entry,
    format: TargetFormat,
    (time_spec, error_spec): (FrameSpec, FrameSpec),
    config: &SweepConfig,
    reference: &crate::image::Image,
    first: bool,
) -> Result<SweepRow> {
    let h = time_spec.sample_distance(scene)?;
    // Pipelines, uploads and stacks are created by a renderer's first frame; later sample
    // distances reuse them and the timestamps bracket only GPU work, so only the first
    // configuration of each renderer is warmed up.
    let warmup = if first { config.warmup.max(1) } else { 0 };
    for _ in 0..warmup {
        r.render(scene, &time_spec)?;
    }
    let mut times = Vec::with_capacity(config.repeats);
    let mut walls = Vec::with_capacity(config.repeats);
    let mut geometry = Vec::new();
    let mut gpu_timed = true;
    let mut slices = None;
    let mut last = None;
    let mut resolved = (None, None);
    for _ in 0..config.repeats {
        let f = r.render(scene, &time_spec)?;
        gpu_timed &= f.stats.timing.gpu.is_some();
        times.push(f.stats.timing.best());
        walls.push(f.stats.timing.wall);
        geometry.extend(f.stats.geometry_cpu);
        slices = f.stats.slices;
        resolved = (f.stats.classification, f.stats.termination);
        last = Some(f.image);
    }
    let gpu_memory_bytes = r.gpu_memory_bytes();
    let error_image = if error_spec == time_spec {
        last.ok_or_else(|| Error::param("repeats", "no frame"))?
    } else {
        r.render(scene, &error_spec)?.image
    };
    let metrics = metrics::compare_all(&error_image, reference)?;
    let fragments = if r.set_fragment_counting(true) {
        let f = r.render(scene, &time_spec)?.stats.fragments;
        r.set_fragment_counting(false);
        f
    } else {
        None
    };
    // Slicers skipping or culling draw fewer fragments than the whole slices: their count is
    // the nominal one (the work a plain slicer does for the same image), as for the ray
    // caster; `fragments` has what the GPU ran.
    let slice_kind = |skips: bool| {
        if skips {
            "fragments (projected area; nominal: skipping and culling draw fewer)"
        } else {
            "fragments (projected area)"
        }
    };
    let (samples, samples_kind) = match &entry.config {
        MethodConfig::ViewAligned(o) => (
            view_fragments(scene, cam, h)?,
            slice_kind(o.empty_space_skipping || o.early_termination.is_on()),
        ),
        MethodConfig::AxisAligned(o) => (
            axis_fragments(scene, cam, h),
            slice_kind(o.empty_space_skipping || o.early_termination.is_on()),
        ),
        MethodConfig::Reference(_) => (ray_steps(scene, cam, h), "ray steps (chord / step)"),
        MethodConfig::Raycast(o) => {
            let kind = if o.early_termination.is_on() || o.empty_space_skipping {
                "ray steps, nominal (ESS/ET take fewer)"
            } else {
                "ray steps (chord / step)"
            };
            (ray_steps(scene, cam, h), kind)
        }
    };
    Ok(SweepRow {
        scene: String::new(),
        label: entry.label.clone(),
        method: entry.config.method(),
        format,
        sample_distance_vox: 0.0,
        sample_distance: h,
        slices,
        samples,
        samples_kind,
        time: median(times),
        gpu_timed,
        wall: median(walls),
        geometry_cpu: (!geometry.is_empty()).then(|| median(geometry)),
        gpu_memory_bytes,
        metrics,
        baseline: Baseline {
            triangles: 0,
            time: Duration::ZERO,
            gpu_timed: false,
            samples_per_s: 0.0,
        },
        fragments,
        classification: resolved.0,
        termination: resolved.1,
    })
}

mod classification;
mod experiments;
mod fill;
mod report;
mod samples;

pub use classification::{
    band, bone_only, classification_ladder, narrow_band, spacing_at_equal_error, table_build_times,
    EqualError, LadderPoint,
};
pub use experiments::{
    proxy_timing, skipping_speedup, skipping_speedup_with, slicer_skipping, ProxyTiming,
    SkipSpeedup,
};
pub use fill::FillRate;
pub(crate) use fill::FillUniforms;
pub use report::CSV_COLUMNS;
pub use samples::{axis_fragments, ray_steps, view_fragments, view_slice_count};
