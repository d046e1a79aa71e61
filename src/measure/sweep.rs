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
}

/// The sweep's standard line-up: the ray caster marching every step, the ray caster with
/// empty-space skipping and early termination, axis-aligned slicing with the two-slice blend,
/// and view-aligned slicing (at their defaults: slices per pass, skipping and culling), each
/// slicer with neither skipping nor culling ("plain"), each slicer at the other count:
/// axis-aligned with 64 slices per pass, view-aligned with one polygon per plane (all of these
/// choosing their classification per scene and step, the default); and the fast ray caster and
/// both default slicers post-classified ("post") and pre-integrated ("pre").
pub fn default_entries() -> Vec<Entry> {
    let e = |label: &str, config| Entry {
        label: label.to_string(),
        config,
    };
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
    let total = scenes.len() * (1 + cells * (1 + config.entries.len()));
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
    for sc in scenes {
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

/// Slices the view-aligned slicer draws for `scene` seen through `cam` at spacing `h`.
pub fn view_slice_count(scene: &Scene, cam: &CameraFrame, h: f64) -> Result<u32> {
    let mut g = ProxyGeometry::new();
    g.build(&SliceSetup::for_sample_distance(scene.volume(), cam, h))?;
    Ok(g.slices().len() as u32)
}

fn projected_area(cam: &CameraFrame, poly: &[DVec3]) -> f64 {
    let p: Vec<DVec3> = poly.iter().map(|&v| cam.project(v)).collect();
    let mut a = 0.0;
    for i in 0..p.len() {
        let (q, r) = (p[i], p[(i + 1) % p.len()]);
        a += q.x * r.y - r.x * q.y;
    }
    // Not clipped to the image: the orbit camera frames the volume's bounding sphere, so the
    // sweep's polygons lie inside it.
    0.5 * a.abs()
}

/// Fragments of view-aligned slicing: the summed pixel area of the projected proxy polygons.
pub fn view_fragments(scene: &Scene, cam: &CameraFrame, h: f64) -> Result<f64> {
    let mut g = ProxyGeometry::new();
    g.build(&SliceSetup::for_sample_distance(scene.volume(), cam, h))?;
    Ok((0..g.slices().len())
        .map(|i| projected_area(cam, g.polygon(i)))
        .sum())
}

/// Fragments of axis-aligned slicing: the summed pixel area of the projected slice quads of
/// the stack [`axis_aligned::Stack::Auto`] picks, placed as the renderer places them (its slice
/// list at the default options).
pub fn axis_fragments(scene: &Scene, cam: &CameraFrame, h: f64) -> f64 {
    let v = scene.volume();
    let dir = selection_direction(cam);
    let axis = Axis::of_direction(dir);
    let a = axis.index();
    let (u, w) = axis.layer_axes();
    let (lo, hi) = (v.box_min(), v.box_max());
    let slices = axis_aligned::slice_list(v, axis, dir[a], h, &AxisAlignedOptions::default());
    slices
        .iter()
        .map(|s| {
            let corner = |cu: f64, cw: f64| {
                let mut q = DVec3::ZERO;
                q[a] = f64::from(s[0]);
                q[u] = cu;
                q[w] = cw;
                q
            };
            let quad = [
                corner(lo[u], lo[w]),
                corner(hi[u], lo[w]),
                corner(hi[u], hi[w]),
                corner(lo[u], hi[w]),
            ];
            projected_area(cam, &quad)
        })
        .sum()
}

/// Ray steps of a ray caster that marches every step: per pixel, `ceil(chord / h)` for the
/// part of its ray inside the box (from the near plane on).
pub fn ray_steps(scene: &Scene, cam: &CameraFrame, h: f64) -> f64 {
    let v = scene.volume();
    let (lo, hi) = (v.box_min(), v.box_max());
    (0..cam.height)
        .into_par_iter()
        .map(|y| {
            let mut n = 0.0;
            for x in 0..cam.width {
                let ray = cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
                if let Some((t_in, t_out)) = ray_box(&ray, lo, hi) {
                    let t0 = t_in.max(0.0);
                    if t_out > t0 {
                        n += (((t_out - t0) / h) * (1.0 - 1e-12)).ceil();
                    }
                }
            }
            n
        })
        .sum()
}

/// Mirrors `struct Fill` in `shaders/fill.wgsl` (layout checked by `tests/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FillUniforms {
    pub(crate) color: [f32; 4],
}

/// The fill-rate baseline: `N` full-screen triangles of one constant premultiplied colour
/// (`shaders/fill.wgsl`), blended "over" (One, OneMinusSrcAlpha, like the slicers) into a
/// cleared target; every triangle covers every pixel once.
pub struct FillRate {
    ctx: GpuContext,
    shader: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    group: wgpu::BindGroup,
    _uniforms: wgpu::Buffer,
    pipelines: crate::gpu::pipeline::PipelineCache,
    target: Option<Target>,
    timer: GpuTimer,
}

impl std::fmt::Debug for FillRate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FillRate")
            .field("pipelines", &self.pipelines)
            .finish()
    }
}

impl FillRate {
    /// The baseline's resources on `ctx`.
    pub fn new(ctx: &GpuContext) -> Result<FillRate> {
        let d = ctx.device();
        ctx.scoped("creating the fill-rate baseline", || {
            let shader = crate::shaders::module(d, "fill.wgsl");
            let size = std::mem::size_of::<FillUniforms>();
            let fill_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice fill"),
                entries: &[uniform_entry(0, wgpu::ShaderStages::FRAGMENT, size)],
            });
            // Group 0 is the common prelude's, unused by fill.wgsl.
            let layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice fill"),
                bind_group_layouts: &[None, Some(&fill_layout)],
                immediate_size: 0,
            });
            let uniforms = uniform_buffer(d, "volslice fill colour", size);
            // A faint premultiplied grey: nothing saturates however many layers are drawn.
            let colour = FillUniforms {
                color: [1e-3, 1e-3, 1e-3, 2e-3],
            };
            ctx.queue()
                .write_buffer(&uniforms, 0, bytemuck::bytes_of(&colour));
            let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volslice fill"),
                layout: &fill_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                }],
            });
            Ok(FillRate {
                ctx: ctx.clone(),
                shader,
                layout,
                group,
                _uniforms: uniforms,
                pipelines: Default::default(),
                target: None,
                timer: GpuTimer::new(ctx),
            })
        })
    }

    fn pipeline(&mut self, format: wgpu::TextureFormat) -> Result<wgpu::RenderPipeline> {
        let desc = crate::gpu::pipeline::PipelineDesc::bufferless(
            "volslice fill",
            &self.layout,
            &self.shader,
            ("vs_fullscreen", "fs_fill"),
            format,
        )
        .blend(Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING));
        self.pipelines.get(&self.ctx, &desc)
    }

    /// Draws `triangles` full-screen triangles into a `width x height` target of `format`,
    /// `warmup` frames untimed and the median of `repeats`.
    pub fn measure(
        &mut self,
        format: TargetFormat,
        width: u32,
        height: u32,
        triangles: u32,
        warmup: usize,
        repeats: usize,
    ) -> Result<Baseline> {
        let pipeline = self.pipeline(format.wgpu())?;
        let target = Target::ensure(&mut self.target, &self.ctx, width, height, format)?;
        let ctx = &self.ctx;
        let (time, gpu_timed) =
            self.timer
                .median(ctx, "fill-rate baseline", warmup, repeats, |enc| {
                    crate::gpu::resources::draw_fullscreen(
                        enc,
                        "volslice fill",
                        target.view(),
                        &pipeline,
                        &self.group,
                        triangles,
                    );
                })?;
        Ok(Baseline {
            triangles,
            time,
            gpu_timed,
            samples_per_s: f64::from(width) * f64::from(height) * f64::from(triangles)
                / time.as_secs_f64().max(1e-12),
        })
    }
}

/// CPU time of view-aligned proxy geometry for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProxyTiming {
    /// Slices built.
    pub slices: usize,
    /// Triangles written.
    pub triangles: usize,
    /// Median CPU time of cutting the box and writing the f32 triangle list (what the
    /// view-aligned slicer reports as `geometry_cpu`).
    pub median: Duration,
    /// Fastest run.
    pub min: Duration,
    /// Runs timed.
    pub runs: usize,
    /// True in a release build (debug host code is ~8x slower).
    pub release: bool,
}

/// Times [`ProxyGeometry::build`] + [`ProxyGeometry::write_triangles`] for `slices` planes
/// across `volume` seen through `cam` (the spacing is chosen to give that many), median of
/// `runs` after a few warm-up builds.
pub fn proxy_timing(
    volume: &Volume,
    cam: &CameraFrame,
    slices: u32,
    runs: usize,
) -> Result<ProxyTiming> {
    if slices == 0 || runs == 0 {
        return Err(Error::param(
            "slices",
            "need at least one slice and one run",
        ));
    }
    let f = cam.forward.normalize();
    let depth_range = crate::methods::proxy::box_depth(volume, f);
    // Planes sit at d_far - (k + 0.5) s: (slices - 0.5) s < range <= (slices + 0.5) s.
    let spacing = depth_range / f64::from(slices);
    let setup = SliceSetup::new(volume, cam, spacing);
    let px = 2.0 * cam.half_height / f64::from(cam.height);
    let grow = if cam.perspective {
        (0.0, 0.1 * px)
    } else {
        (0.1 * px, 0.0)
    };
    let mut g = ProxyGeometry::new();
    let mut out = Vec::new();
    let mut times = Vec::with_capacity(runs);
    for i in 0..runs + 5 {
        let t = Instant::now();
        g.build(&setup)?;
        g.write_triangles(grow, &mut out);
        let e = t.elapsed();
        if i >= 5 {
            times.push(e);
        }
    }
    let min = times.iter().copied().min().unwrap_or_default();
    Ok(ProxyTiming {
        slices: g.slices().len(),
        triangles: g.triangle_count(),
        median: median(times),
        min,
        runs,
        release: !cfg!(debug_assertions),
    })
}

/// The ray caster's optimisations on one scene: median frame time of each configuration and
/// the speedup of both together over neither.
#[derive(Clone, Debug)]
pub struct SkipSpeedup {
    /// Fraction of bricks (of the options' brick size, 8^3 by default) the transfer function
    /// leaves visible.
    pub visible_bricks: f64,
    /// `(configuration, median time, GPU timed)`: none, early termination, empty-space
    /// skipping, both; then skipping alone and both with leaps of one brick at a time
    /// (`max_skip_distance` 1, the skipping before the distance field) where the base options
    /// leap further.
    pub configs: Vec<(&'static str, Duration, bool)>,
    /// Per configuration (in the order of `configs`), the largest abs difference between its
    /// image and that of "none" (0 for skipping alone: it is exact).
    pub diffs: Vec<f32>,
    /// Time of "none" over time of "both".
    pub speedup: f64,
    /// Largest abs difference between the images of "both" and "none" (early termination's
    /// bounded error; skipping is exact).
    pub max_diff: f32,
    /// Per configuration, the fragments the slices ran (measured by the GPU's pipeline
    /// statistics; `None` for the ray caster, which runs one per pixel, and where the device
    /// cannot count).
    pub fragments: Vec<Option<u64>>,
    /// Per configuration, the median CPU time of the frame's geometry (slicers).
    pub geometry: Vec<Option<Duration>>,
    /// The method measured.
    pub method: Method,
    /// The format and spec used.
    pub spec: FrameSpec,
    /// The target format.
    pub format: TargetFormat,
}

/// Measures empty-space skipping and early termination of the GPU ray caster on `scene`
/// (median of `repeats` after one warm-up each), with the default options otherwise.
pub fn skipping_speedup(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    format: TargetFormat,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let base = RaycastOptions {
        format: format.into(),
        ..RaycastOptions::default()
    };
    skipping_speedup_with(ctx, scene, spec, base, repeats)
}

/// [`skipping_speedup`] from `base` options (target and volume format, brick size, jitter,
/// opacity correction), whose early termination and skipping it switches.
pub fn skipping_speedup_with(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    base: RaycastOptions,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let format = base.format.resolve(ctx);
    let t = Termination::At(DEFAULT_EARLY_TERMINATION);
    let off = Termination::Off;
    let far = base.max_skip_distance;
    let mut configs = vec![
        ("none", off, false, far),
        ("early termination", t, false, far),
        ("empty-space skipping", off, true, far),
        ("both", t, true, far),
    ];
    if far > 1 {
        configs.push(("skipping, 1-brick leaps", off, true, 1));
        configs.push(("both, 1-brick leaps", t, true, 1));
    }
    let mut out = Vec::new();
    let mut images = Vec::new();
    for (name, et, ess, leap) in configs {
        let mut rc = RaycastRenderer::new(
            ctx,
            RaycastOptions {
                early_termination: et,
                empty_space_skipping: ess,
                max_skip_distance: leap,
                ..base
            },
        )?;
        let first = rc.render(scene, spec)?;
        let (time, timed, _) = timed_frames(&mut rc, scene, spec, repeats)?;
        out.push((name, time, timed));
        images.push(first.image);
    }
    let volume_format = crate::gpu::VolumeFormat::resolve(base.volume_format, ctx, scene.volume());
    let visible_bricks = visible_fraction(scene, volume_format, base.brick_size)?;
    let diffs = diffs_to_first(&images);
    Ok(SkipSpeedup {
        visible_bricks,
        speedup: out[0].1.as_secs_f64() / out[3].1.as_secs_f64().max(1e-12),
        fragments: vec![None; out.len()],
        geometry: vec![None; out.len()],
        configs: out,
        max_diff: diffs[3],
        diffs,
        method: Method::Raycast,
        spec: *spec,
        format,
    })
}

/// `repeats` (at least one) timed frames of `r`: the median time, whether every frame was
/// GPU-timed, and the median geometry time (slicers).
fn timed_frames(
    r: &mut dyn crate::Renderer,
    scene: &Scene,
    spec: &FrameSpec,
    repeats: usize,
) -> Result<(Duration, bool, Option<Duration>)> {
    let (mut times, mut geo) = (Vec::new(), Vec::new());
    let mut timed = true;
    for _ in 0..repeats.max(1) {
        let f = r.render(scene, spec)?;
        timed &= f.stats.timing.gpu.is_some();
        times.push(f.stats.timing.best());
        geo.extend(f.stats.geometry_cpu);
    }
    Ok((median(times), timed, (!geo.is_empty()).then(|| median(geo))))
}

/// The fraction of `brick`^3 bricks of `scene`'s volume (stored in `format`) that its
/// transfer function leaves visible.
fn visible_fraction(scene: &Scene, format: crate::gpu::VolumeFormat, brick: u32) -> Result<f64> {
    let grid = BrickGrid::new(scene.volume(), format, brick)?;
    let occ = grid.occupancy(scene.transfer_function(), scene.volume().value_range());
    Ok(occ.iter().filter(|&&o| o != 0).count() as f64 / occ.len().max(1) as f64)
}

/// The largest absolute difference of each image to the first.
fn diffs_to_first(images: &[crate::Image]) -> Vec<f32> {
    images
        .iter()
        .map(|img| {
            images[0]
                .pixels()
                .iter()
                .zip(img.pixels())
                .flat_map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).abs()))
                .fold(0.0, f32::max)
        })
        .collect()
}

/// Empty-space skipping and occlusion culling of a slicer (`config`, a slicing method's
/// options, whose skipping and early termination it switches) on `scene`: the slicing twin
/// of [`skipping_speedup`], with the fragments each configuration ran (counted by the GPU
/// in one extra frame, outside the timed ones) and its geometry time.
pub fn slicer_skipping(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    config: MethodConfig,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let method = config.method();
    if !matches!(method, Method::AxisAligned | Method::ViewAligned) {
        return Err(Error::param(
            "method",
            format!("{} is not a slicer", method.name()),
        ));
    }
    let t = Termination::At(DEFAULT_EARLY_TERMINATION);
    let configs = [
        ("none", Termination::Off, false),
        ("early termination", t, false),
        ("empty-space skipping", Termination::Off, true),
        ("both", t, true),
    ];
    let (mut out, mut images, mut fragments, mut geometry) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut format = TargetFormat::Rgba32Float;
    for (name, et, ess) in configs {
        let mut r = config
            .with_early_termination(et)
            .with_empty_space_skipping(ess)
            .renderer(Some(ctx))?;
        let first = r.render(scene, spec)?;
        format = first.stats.format.unwrap_or(format);
        r.set_fragment_counting(true);
        fragments.push(r.render(scene, spec)?.stats.fragments);
        r.set_fragment_counting(false);
        let (time, timed, geo) = timed_frames(r.as_mut(), scene, spec, repeats)?;
        geometry.push(geo);
        out.push((name, time, timed));
        images.push(first.image);
    }
    let visible_bricks = visible_fraction(
        scene,
        crate::gpu::VolumeFormat::best(ctx, scene.volume()),
        crate::methods::skipping::DEFAULT_SLICER_BRICK,
    )?;
    let diffs = diffs_to_first(&images);
    Ok(SkipSpeedup {
        visible_bricks,
        speedup: out[0].1.as_secs_f64() / out[3].1.as_secs_f64().max(1e-12),
        configs: out,
        max_diff: diffs[3],
        diffs,
        fragments,
        geometry,
        method,
        spec: *spec,
        format,
    })
}

/// One point of [`classification_ladder`]: a method at a spacing with one classification.
#[derive(Clone, Debug)]
pub struct LadderPoint {
    /// The method.
    pub method: Method,
    /// The classification.
    pub classification: Classification,
    /// Sample or slice distance in voxels.
    pub spacing_vox: f64,
    /// RMSE of premultiplied RGB against the fine post-classified reference.
    pub rmse: f64,
    /// Median frame time at the timing size.
    pub time: Duration,
    /// Whether the time came from GPU timestamps.
    pub gpu_timed: bool,
}

/// Accuracy against spacing for both classifications: each of `methods` (at its defaults,
/// with `format`) post-classified and pre-integrated at every spacing of `spacings_vox`,
/// its RMSE against the post-classified f64 reference at `fine_vox` voxels (the ground truth)
/// at `error_size`, and its median frame time at `time_spec`'s size. The pre-integration
/// table's build is not in the timed frames (it happens once per transfer function and
/// length; [`table_build_times`] measures it).
#[expect(
    clippy::too_many_arguments,
    reason = "one measurement's full description"
)]
pub fn classification_ladder(
    ctx: &GpuContext,
    scene: &Scene,
    methods: &[Method],
    spacings_vox: &[f64],
    fine_vox: f64,
    error_size: (u32, u32),
    time_spec: &FrameSpec,
    format: TargetFormat,
    repeats: usize,
) -> Result<Vec<LadderPoint>> {
    let voxel = scene.volume().min_spacing();
    let (ew, eh) = error_size;
    let fine = ReferenceRenderer::new().render_image(
        scene,
        &FrameSpec::new(ew, eh).with_sample_distance(fine_vox * voxel),
    )?;
    let mut out = Vec::new();
    for &method in methods {
        for classification in [
            Classification::PostClassified,
            Classification::PreIntegrated,
        ] {
            let mut r = MethodConfig::default_for(method)
                .with_format(format)
                .with_classification(classification)
                .renderer(Some(ctx))?;
            for &s in spacings_vox {
                let h = s * voxel;
                let img = r
                    .render(scene, &FrameSpec::new(ew, eh).with_sample_distance(h))?
                    .image;
                let rmse = metrics::compare_all(&img, &fine)?.rmse_color;
                let spec = FrameSpec {
                    sample_distance: Some(h),
                    ..*time_spec
                };
                r.render(scene, &spec)?;
                let (time, gpu_timed, _) = timed_frames(r.as_mut(), scene, &spec, repeats)?;
                out.push(LadderPoint {
                    method,
                    classification,
                    spacing_vox: s,
                    rmse,
                    time,
                    gpu_timed,
                });
            }
        }
    }
    Ok(out)
}

/// A post-classified spacing and RMSE, and the largest pre-integrated spacing (with its RMSE)
/// whose RMSE is no higher, if any.
pub type EqualError = (f64, f64, Option<(f64, f64)>);

/// For each post-classified point of `method` in `ladder`, the largest pre-integrated spacing
/// whose RMSE is no higher: `(post spacing, post RMSE, pre spacing, pre RMSE)`, `None` in the
/// last two where no pre-integrated spacing reaches it.
pub fn spacing_at_equal_error(ladder: &[LadderPoint], method: Method) -> Vec<EqualError> {
    let of = |c: Classification| {
        ladder
            .iter()
            .filter(move |p| p.method == method && p.classification == c)
    };
    of(Classification::PostClassified)
        .map(|post| {
            let best = of(Classification::PreIntegrated)
                .filter(|pre| pre.rmse <= post.rmse)
                .max_by(|a, b| a.spacing_vox.total_cmp(&b.spacing_vox))
                .map(|pre| (pre.spacing_vox, pre.rmse));
            (post.spacing_vox, post.rmse, best)
        })
        .collect()
}

/// Median build time of the pre-integration table of `tf` over `value_range` (opacity unit
/// distance `d0`) for each `(entries, lengths)`, over `runs` builds (CPU, all cores).
pub fn table_build_times(
    tf: &TransferFunction,
    value_range: (f64, f64),
    d0: f64,
    sizes: &[(usize, usize)],
    runs: usize,
) -> Result<Vec<(usize, usize, Duration)>> {
    let mut out = Vec::new();
    for &(n, levels) in sizes {
        let lengths = if levels <= 1 {
            vec![d0]
        } else {
            (0..levels).map(|m| d0 * (1.0 + 0.02 * m as f64)).collect()
        };
        let mut times = Vec::new();
        for _ in 0..runs.max(1) {
            let t = PreintegrationTable::build(tf, value_range, d0, n, &lengths)?;
            times.push(t.build_time());
        }
        out.push((n, levels, median(times)));
    }
    Ok(out)
}

/// The CT phantom's transfer function with bone only (air, fat, soft tissue and lungs
/// transparent): the sparse scene of the empty-space-skipping benchmark.
pub fn bone_only() -> Result<TransferFunction> {
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    TransferFunction::new(
        vec![
            p(-1000.0, [0.0; 3], 0.0),
            p(250.0, [1.0, 0.95, 0.85], 0.0),
            p(400.0, [1.0, 0.95, 0.85], 0.6),
            p(1000.0, [1.0, 1.0, 0.95], 0.97),
            p(2000.0, [1.0, 1.0, 1.0], 0.99),
        ],
        Some(1.0),
    )
}

/// A narrow opaque band for CT data: transparent except within 50 HU of 300 HU (the bone
/// surface), opacity 0.9 per voxel at its peak; an iso-surface-like function whose features
/// are far narrower than what the data changes over one voxel at an edge: the scene of the
/// pre-integration benchmark.
pub fn narrow_band() -> Result<TransferFunction> {
    band(300.0, 50.0, (-1000.0, 3000.0))
}

/// A narrow opaque band over any value range `(lo, hi)`: transparent except within `half` of
/// `center` (data units), rising linearly to opacity 0.9 per voxel at `center`, bone-white.
pub fn band(center: f64, half: f64, (lo, hi): (f64, f64)) -> Result<TransferFunction> {
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    let white = [1.0, 0.9, 0.8];
    let mut points = vec![
        p(center - half, white, 0.0),
        p(center, white, 0.9),
        p(center + half, white, 0.0),
    ];
    if lo < center - half {
        points.insert(0, p(lo, [0.0; 3], 0.0));
    }
    if hi > center + half {
        points.push(p(hi, [0.0; 3], 0.0));
    }
    TransferFunction::new(points, None)
}

/// The CSV header of [`Sweep::to_csv`].
pub const CSV_COLUMNS: &[&str] = &[
    "scene",
    "method",
    "label",
    "format",
    "sample_distance_vox",
    "sample_distance",
    "slices",
    "median_ms",
    "gpu_timed",
    "median_wall_ms",
    "geometry_cpu_us",
    "gpu_memory_bytes",
    "rmse_rgb",
    "psnr_rgb",
    "max_rgb",
    "rmse_alpha",
    "psnr_alpha",
    "max_alpha",
    "ssim",
    "samples",
    "samples_kind",
    "samples_per_s",
    "fill_triangles",
    "fill_ms",
    "fill_samples_per_s",
    "fill_ratio",
    "fragments_gpu",
    "classification",
    "early_termination",
    "classification_reason",
];

const COLOURS: [[u8; 3]; 10] = [
    [86, 180, 233],
    [0, 158, 115],
    [230, 159, 0],
    [213, 94, 0],
    [204, 121, 167],
    [240, 228, 66],
    [0, 114, 178],
    [120, 120, 120],
    [153, 79, 0],
    [30, 30, 30],
];

impl Sweep {
    /// The rows as CSV, columns [`CSV_COLUMNS`]; PSNR of identical images is `inf`.
    pub fn to_csv(&self) -> String {
        let mut s = CSV_COLUMNS.join(",");
        s.push('\n');
        for r in &self.rows {
            let m = &r.metrics;
            s += &format!(
                "\"{}\",{},\"{}\",{},{},{},{},{},{},{},{},{},{:e},{},{:e},{:e},{},{:e},{},{},\"{}\",{:e},{},{},{:e},{},{},{},{},\"{}\"\n",
                r.scene,
                r.method.name(),
                r.label,
                r.format.name(),
                r.sample_distance_vox,
                r.sample_distance,
                r.slices.map(|n| n.to_string()).unwrap_or_default(),
                r.time.as_secs_f64() * 1e3,
                r.gpu_timed,
                r.wall.as_secs_f64() * 1e3,
                r.geometry_cpu
                    .map(|d| format!("{:.1}", d.as_secs_f64() * 1e6))
                    .unwrap_or_default(),
                r.gpu_memory_bytes,
                m.rmse_color,
                m.psnr_color,
                m.max_abs_color,
                m.rmse_alpha,
                m.psnr_alpha,
                m.max_abs_alpha,
                m.ssim,
                r.samples,
                r.samples_kind,
                r.samples_per_s(),
                r.baseline.triangles,
                r.baseline.ms(),
                r.baseline.samples_per_s,
                r.fill_ratio(),
                r.fragments.map(|f| f.to_string()).unwrap_or_default(),
                r.classification.map(|d| d.chosen.name()).unwrap_or_default(),
                r.termination.map(|t| t.to_string()).unwrap_or_default(),
                r.classification.map(|d| d.reason()).unwrap_or_default(),
            );
        }
        s
    }

    /// The scenes in the order they were swept.
    pub fn scene_names(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for r in &self.rows {
            if !names.contains(&r.scene) {
                names.push(r.scene.clone());
            }
        }
        names
    }

    /// The entry labels in sweep order.
    pub fn labels(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for r in &self.rows {
            if !names.contains(&r.label) {
                names.push(r.label.clone());
            }
        }
        names
    }

    /// The points on the time-error Pareto front of one scene (RGB RMSE against median
    /// time), fastest first: no other row is both faster and more accurate.
    pub fn pareto(&self, scene: &str) -> Vec<&SweepRow> {
        let mut rows: Vec<&SweepRow> = self.rows.iter().filter(|r| r.scene == scene).collect();
        rows.sort_by(|a, b| {
            a.time
                .cmp(&b.time)
                .then(a.metrics.rmse_color.total_cmp(&b.metrics.rmse_color))
        });
        let mut front = Vec::new();
        let mut best = f64::INFINITY;
        for r in rows {
            if r.metrics.rmse_color < best {
                best = r.metrics.rmse_color;
                front.push(r);
            }
        }
        front
    }

    /// A Markdown table per scene: one row per configuration.
    pub fn markdown_tables(&self) -> String {
        let mut s = String::new();
        for scene in self.scene_names() {
            s += &format!("### {scene}\n\n");
            s += "| method | format | step (vox) | classification | T | slices | ms/frame | geometry CPU (us) | GPU MiB | RMSE rgb | PSNR dB | max rgb | RMSE a | Msamples/s | fill Msamples/s | ratio | GPU fragments |\n";
            s += "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
            for r in self.rows.iter().filter(|r| r.scene == scene) {
                let m = &r.metrics;
                s += &format!(
                    "| {} | {} | {} | {} | {} | {} | {:.1}{} | {} | {:.1} | {:.2e} | {:.1} | {:.2e} | {:.2e} | {:.0} | {:.0} | {:.2} | {} |\n",
                    r.label,
                    r.format.name(),
                    r.sample_distance_vox,
                    r.classification.map_or_else(
                        || "-".to_string(),
                        |d| format!(
                            "{}{}",
                            d.chosen.name(),
                            if d.estimate.is_some() { " (auto)" } else { "" }
                        )
                    ),
                    r.termination.map_or_else(|| "off".to_string(), |t| t.to_string()),
                    r.slices.map(|n| n.to_string()).unwrap_or_else(|| "-".into()),
                    r.time.as_secs_f64() * 1e3,
                    if r.gpu_timed { "" } else { " (wall)" },
                    r.geometry_cpu
                        .map(|d| format!("{:.0}", d.as_secs_f64() * 1e6))
                        .unwrap_or_else(|| "-".into()),
                    r.gpu_memory_bytes as f64 / (1024.0 * 1024.0),
                    m.rmse_color,
                    m.psnr_color,
                    m.max_abs_color,
                    m.rmse_alpha,
                    r.samples_per_s() / 1e6,
                    r.baseline.samples_per_s / 1e6,
                    r.fill_ratio(),
                    r.fragments
                        .map_or_else(|| "-".into(), |f| format!("{:.2e}", f as f64)),
                );
            }
            s.push('\n');
        }
        s
    }

    /// Per scene and method: the median fill ratio over all its rows, and its range.
    pub fn fill_ratio_summary(&self) -> Vec<(String, String, f64, f64, f64)> {
        let mut out = Vec::new();
        for scene in self.scene_names() {
            for label in self.labels() {
                let mut v: Vec<f64> = self
                    .rows
                    .iter()
                    .filter(|r| r.scene == scene && r.label == label)
                    .map(SweepRow::fill_ratio)
                    .collect();
                if v.is_empty() {
                    continue;
                }
                v.sort_by(f64::total_cmp);
                out.push((
                    scene.clone(),
                    label.clone(),
                    v[v.len() / 2],
                    v[0],
                    v[v.len() - 1],
                ));
            }
        }
        out
    }

    /// The Pareto chart: one panel per scene, RGB RMSE against the median frame time (both
    /// logarithmic), one colour per method, one marker per format, each (method, format)
    /// series joined in order of sample distance, the Pareto front drawn as a staircase.
    pub fn plot(&self) -> Canvas {
        let scenes = self.scene_names();
        let labels = self.labels();
        let (pw, ph) = (560i64, 420i64);
        let (ml, mr, mt, mb) = (70i64, 20i64, 40i64, 50i64);
        let legend_h = 30 + 14 * (labels.len() as i64 + 4);
        let cols = scenes.len().max(1) as i64;
        let width = cols * (ml + pw + mr);
        let height = mt + ph + mb + legend_h;
        let mut c = Canvas::new(width as u32, height as u32, [250, 250, 250]);
        let ink = [30, 30, 30];
        let grid = [215, 215, 215];
        for (si, scene) in scenes.iter().enumerate() {
            let rows: Vec<&SweepRow> = self.rows.iter().filter(|r| &r.scene == scene).collect();
            let x0 = si as i64 * (ml + pw + mr) + ml;
            let y0 = mt;
            let t = |r: &SweepRow| (r.time.as_secs_f64() * 1e3).max(1e-3).log10();
            let e = |r: &SweepRow| r.metrics.rmse_color.max(1e-7).log10();
            let (mut tx0, mut tx1, mut ey0, mut ey1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for r in &rows {
                tx0 = tx0.min(t(r));
                tx1 = tx1.max(t(r));
                ey0 = ey0.min(e(r));
                ey1 = ey1.max(e(r));
            }
            if rows.is_empty() {
                (tx0, tx1, ey0, ey1) = (0.0, 1.0, -3.0, -1.0);
            }
            let (tx0, tx1) = (tx0.floor(), tx1.ceil().max(tx0.floor() + 1.0));
            let (ey0, ey1) = (ey0.floor(), ey1.ceil().max(ey0.floor() + 1.0));
            let px = |lt: f64| x0 + ((lt - tx0) / (tx1 - tx0) * pw as f64).round() as i64;
            let py = |le: f64| y0 + ph - ((le - ey0) / (ey1 - ey0) * ph as f64).round() as i64;
            for d in (tx0 as i64)..=(tx1 as i64) {
                for m in [1.0, 2.0, 5.0] {
                    let lt = d as f64 + f64::log10(m);
                    if lt > tx1 + 1e-9 {
                        continue;
                    }
                    let x = px(lt);
                    c.line(x, y0, x, y0 + ph, grid);
                    let label = format_decade(d, m, "ms");
                    let lw = i64::from(Canvas::text_width(&label, 1));
                    c.text(x - lw / 2, y0 + ph + 6, &label, 1, ink);
                }
            }
            for d in (ey0 as i64)..=(ey1 as i64) {
                let y = py(d as f64);
                c.line(x0, y, x0 + pw, y, grid);
                let label = format!("1e{d}");
                let lw = i64::from(Canvas::text_width(&label, 1));
                c.text(x0 - lw - 6, y - 4, &label, 1, ink);
            }
            c.line(x0, y0, x0, y0 + ph, ink);
            c.line(x0, y0 + ph, x0 + pw, y0 + ph, ink);
            c.line(x0 + pw, y0, x0 + pw, y0 + ph, ink);
            c.line(x0, y0, x0 + pw, y0, ink);
            let scale = if Canvas::text_width(scene, 2) as i64 <= pw {
                2
            } else {
                1
            };
            c.text(x0, 8, scene, scale, ink);
            let xl = "median frame time (ms, log)";
            c.text(
                x0 + pw / 2 - i64::from(Canvas::text_width(xl, 1)) / 2,
                y0 + ph + 22,
                xl,
                1,
                ink,
            );
            c.text(
                x0 - ml + 4,
                y0 - 14,
                "RMSE rgb vs CPU f64 ref (log)",
                1,
                ink,
            );
            // The front first, so the markers sit on top of it.
            let front = self.pareto(scene);
            let mut prev: Option<(i64, i64)> = None;
            for r in &front {
                let (x, y) = (px(t(r)), py(e(r)));
                if let Some((a, b)) = prev {
                    c.line(a, b, x, b, [120, 120, 120]);
                    c.line(x, b, x, y, [120, 120, 120]);
                }
                prev = Some((x, y));
            }
            for (li, label) in labels.iter().enumerate() {
                let col = COLOURS[li % COLOURS.len()];
                for format in TargetFormat::ALL {
                    let mut series: Vec<&&SweepRow> = rows
                        .iter()
                        .filter(|r| &r.label == label && r.format == format)
                        .collect();
                    series.sort_by(|a, b| b.sample_distance_vox.total_cmp(&a.sample_distance_vox));
                    for w in series.windows(2) {
                        c.line(px(t(w[0])), py(e(w[0])), px(t(w[1])), py(e(w[1])), col);
                    }
                    for r in series {
                        format_marker(&mut c, px(t(r)), py(e(r)), format, col);
                    }
                }
            }
        }
        // Legend under the panels.
        let ly = mt + ph + mb + 6;
        let mut y = ly;
        let sds = &self.config.sample_distances_vox;
        let range = match (sds.first(), sds.last()) {
            (Some(a), Some(b)) => format!("{a} -> {b}"),
            _ => String::new(),
        };
        c.text(
            ml,
            y,
            &format!("methods (lines join sample distances {range} voxel, in sweep order):"),
            1,
            ink,
        );
        y += 14;
        for (li, label) in labels.iter().enumerate() {
            let col = COLOURS[li % COLOURS.len()];
            c.fill_rect(ml, y, 20, 8, col);
            c.text(ml + 28, y, label, 1, ink);
            y += 14;
        }
        let mut x = ml;
        for format in TargetFormat::ALL {
            format_marker(&mut c, x + 4, y + 4, format, ink);
            c.text(x + 14, y, format.name(), 1, ink);
            x += 14 + i64::from(Canvas::text_width(format.name(), 1)) + 20;
        }
        c.line(x, y + 4, x + 20, y + 4, [120, 120, 120]);
        c.text(x + 26, y, "Pareto front", 1, ink);
        c
    }
}

fn format_decade(d: i64, m: f64, unit: &str) -> String {
    let v = m * 10f64.powi(d as i32);
    if v >= 1.0 {
        format!("{v:.0}{unit}")
    } else {
        format!("{v}{unit}")
    }
}

/// rgba8unorm: hollow square; rgba16float: filled square; rgba32float: cross.
fn format_marker(c: &mut Canvas, x: i64, y: i64, format: TargetFormat, col: [u8; 3]) {
    let r = 4;
    match format {
        TargetFormat::Rgba8Unorm => {
            c.line(x - r, y - r, x + r, y - r, col);
            c.line(x + r, y - r, x + r, y + r, col);
            c.line(x + r, y + r, x - r, y + r, col);
            c.line(x - r, y + r, x - r, y - r, col);
        }
        TargetFormat::Rgba16Float => c.marker(x, y, 3, col),
        TargetFormat::Rgba32Float => {
            for o in [0, 1] {
                c.line(x - r, y - r + o, x + r, y + r + o, col);
                c.line(x - r, y + r + o, x + r, y - r + o, col);
            }
        }
    }
}
