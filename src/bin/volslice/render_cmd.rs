//! `volslice render`: one scene, one method, one image.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use volslice::gpu::bricks::Bricking;
use volslice::gpu::{CompositePath, TargetFormat};
use volslice::methods::axis_aligned::{AxisAlignedOptions, Compositing, SliceSpacing, Stack};
use volslice::methods::raycast::RaycastOptions;
use volslice::methods::reference::ReferenceOptions;
use volslice::methods::view_aligned::ViewAlignedOptions;
use volslice::methods::{self, AllOptions};
use volslice::render::FrameStats;
use volslice::scene::classification::ClassificationChoice;
use volslice::scene::optics::OpacityCorrection;
use volslice::scene::optics::Termination;
use volslice::{FrameSpec, Method};

use crate::args::{
    check_output_path, check_stats_path, parse_format, parse_rgb, parse_size,
    parse_slices_per_pass, SceneArgs,
};

/// Arguments of `volslice render`.
#[derive(Args, Debug)]
pub(crate) struct RenderArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Rendering method: reference (f64 CPU), raycast (GPU), axis (axis-aligned slicing), view
    /// (view-aligned slicing). Default raycast; with --target-error or --target-psnr the
    /// fastest GPU method that reaches the target is chosen (naming one restricts the choice
    /// to it).
    #[arg(long)]
    pub(crate) method: Option<String>,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    pub(crate) size: String,
    /// Sample distance in world units: slice spacing for slicing, step for ray casters
    /// (default: half the smallest voxel spacing).
    #[arg(long)]
    pub(crate) sample_distance: Option<f64>,
    /// Output file, .png (8-bit sRGB over --background) or .exr (linear float, premultiplied).
    #[arg(long, default_value = "volslice.png")]
    pub(crate) out: PathBuf,
    /// Linear RGB background for PNG output, r,g,b.
    #[arg(long, default_value = "0,0,0")]
    pub(crate) background: String,
    /// Timed frames, 1..=10000. With more than 1 (or with --stats) one untimed warm-up frame
    /// comes first, then N timed ones; the times reported are medians over the N, and the
    /// image written is the last frame. With 1 and no --stats: one frame, no warm-up.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        allow_hyphen_values = true
    )]
    pub(crate) frames: i64,
    /// Also write the frame statistics as JSON: method, resolved format, compositing path,
    /// backend, adapter, median GPU and wall milliseconds (and each frame's), slices, passes,
    /// GPU memory, sample distance, size. Implies the warm-up frame, even with --frames 1.
    #[arg(long, value_name = "FILE.json")]
    pub(crate) stats: Option<PathBuf>,
    /// Sort-last rendering over MPI (`mpirun -np N volslice render --distributed ...`, a
    /// build with `--features mpi`): every rank reads and renders its part of the volume (a
    /// kd-tree of bricks of --brick-size, default 32, balanced by the bricks the transfer
    /// function leaves visible) with any GPU method, the partial images are composited by
    /// binary swap onto rank 0, which writes the image and, with --stats, every rank's times
    /// and bytes. Equals the single-process image within 1e-5 with --early-termination off;
    /// with it each rank terminates on its own part's opacity (within 1 - T of that).
    #[arg(long)]
    pub(crate) distributed: bool,
    /// Measure the frame's true error: render the CPU f64 reference at 1/16 voxel, or an eighth
    /// of the frame's step where finer (automatic classification, no termination), at the same
    /// size and report the frame's RMSE against
    /// it (every channel of premultiplied RGBA) in the log and in --stats (`measured_rmse`).
    /// auto: with a target, when the reference is cheap (at most 16 million samples, 5 to 12
    /// seconds on a 2-core machine); on: always (the reference may take minutes); off: never.
    #[arg(long, value_name = "WHEN", default_value = "auto")]
    pub(crate) measure_error: volslice::quality::MeasureError,
    #[command(flatten)]
    pub(crate) target: TargetArgs,
    #[command(flatten)]
    pub(crate) options: MethodArgs,
}

/// A requested error instead of the method and step (`volslice::quality`).
#[derive(Args, Debug, Clone)]
pub(crate) struct TargetArgs {
    /// Render to this RMS error (per channel of premultiplied RGBA, against the f64 reference;
    /// 1e-5 to 0.25) at the least frame time on this device: the method (unless --method
    /// names one), sample distance, classification (unless --classification fixes one) and
    /// early termination are chosen from error estimates of probe frames (at most 128 pixels
    /// a side; no reference rendered) and a cost model calibrated on the device on first use
    /// (cached per adapter and driver in $XDG_CACHE_HOME/volslice or $VOLSLICE_CACHE_DIR).
    /// Composite mode only; a target that cannot be reached is refused with the best
    /// reachable error.
    #[arg(long, value_name = "RMSE", conflicts_with = "target_psnr")]
    pub(crate) target_error: Option<f64>,
    /// The target as a PSNR in dB over a unit range (RMSE = 10^(-dB/20): 40 dB is 1e-2).
    #[arg(long, value_name = "DB")]
    pub(crate) target_psnr: Option<f64>,
    /// With a target, print every candidate the choice weighed (method, classification, step,
    /// termination, estimated error, predicted time, the probes' steps and estimates).
    #[arg(long)]
    pub(crate) explain: bool,
}

impl TargetArgs {
    /// The target RMSE, checked; `None` without one.
    pub(crate) fn target(&self) -> anyhow::Result<Option<f64>> {
        let q = match (self.target_error, self.target_psnr) {
            (Some(e), _) => volslice::quality::Quality::target_error(e)?,
            (None, Some(db)) => volslice::quality::Quality::target_psnr(db)?,
            (None, None) => {
                anyhow::ensure!(
                    !self.explain,
                    "--explain explains a --target-error or --target-psnr choice: add one"
                );
                return Ok(None);
            }
        };
        Ok(q.target())
    }
}

/// What `--target-error` chose, for the log and `--stats`.
struct Targeted {
    choice: volslice::quality::Choice,
    source: String,
}

impl Targeted {
    fn json(&self, voxel: f64) -> serde_json::Value {
        let mut j = self.choice.json(voxel);
        j["cost_model"] = self.source.clone().into();
        j
    }
}

/// The methods and the classifications a target chooses among.
pub(crate) type TargetCandidates = (
    Vec<Method>,
    Vec<volslice::scene::preintegration::Classification>,
);

/// The methods and classifications a target may choose among, from the flags given
/// (`render` and `compare`): `--method` restricts the methods (never to the reference), a fixed
/// `--classification` the classifications (`volslice::quality::candidates`, which the viewer
/// takes its candidates from too); `--sample-distance` and a fixed
/// `--early-termination` are refused, because the target chooses them.
pub(crate) fn target_candidates(
    method: Option<&str>,
    sample_distance: Option<f64>,
    o: &MethodArgs,
) -> anyhow::Result<TargetCandidates> {
    anyhow::ensure!(
        sample_distance.is_none(),
        "--sample-distance with a target: the target chooses the sample distance; give one or the other"
    );
    let method = method.map(str::parse::<Method>).transpose()?;
    let classification = o.classification.parse::<ClassificationChoice>()?;
    let (methods, classifications) = volslice::quality::candidates(method, classification)?;
    anyhow::ensure!(
        o.early_termination == "auto",
        "--early-termination {} with a target: the target chooses the threshold (a tenth of \
         the target at most); leave it at auto",
        o.early_termination
    );
    Ok((methods, classifications))
}

/// The device's cost model (`quality::CostModel::load_or_calibrate`) and where it came from,
/// in words for the log.
pub(crate) fn cost_model(
    ctx: &volslice::gpu::GpuContext,
) -> anyhow::Result<(volslice::quality::CostModel, String)> {
    let start = std::time::Instant::now();
    let (model, source) = volslice::quality::CostModel::load_or_calibrate(ctx)?;
    let source = source.describe(start.elapsed());
    Ok((model, source))
}

/// Options of the individual methods.
#[derive(Args, Debug, Clone)]
pub(crate) struct MethodArgs {
    /// GPU framebuffer format: auto (the most precise: rgba32float, blended by the hardware
    /// where the device has FLOAT32_BLENDABLE, composited in the shader where it does not),
    /// rgba8unorm, rgba16float or rgba32float. Narrower formats round every slice's blend.
    #[arg(long, default_value = "auto")]
    pub(crate) format: String,
    /// How the GPU methods store the volume: auto (per adapter: the most compact format that
    /// holds the data exactly and that the device filters within 2^-11 of the range, measured
    /// by `volslice info`'s probe; else r16float), r8 (r8unorm: u8 data, 1 byte per voxel),
    /// r16 (r16unorm: u8, u16 or i16 data), f16 (r16float: rounds to 11 bits) or f32
    /// (r32float, needs FLOAT32_FILTERABLE).
    #[arg(long, default_value = "auto")]
    pub(crate) volume_format: String,
    /// Slicing: slices composited per fragment in f32 before one blend (auto: view-aligned
    /// 256 with empty-space skipping, 64 without; axis-aligned 1 where the hardware blends,
    /// 64 where the shader composites).
    #[arg(long, default_value = "auto")]
    pub(crate) slices_per_pass: String,
    /// Early termination: auto, a fixed opacity T (0 < T <= 1; 1 or `off` disables), or off.
    /// Ray casters stop a ray at T; the slicers composite front to back and cull (no fragment
    /// runs on a pixel already this opaque). Either way a pixel errs by at most 1 - T per
    /// channel. auto: 1 - T = 1e-3 (step / voxel)^2 rounded down to 1 or 3 per decade within
    /// [1e-6, 1e-2] (0.999 at 1 voxel, 0.99997 at 0.25, 0.99999 at 0.1), because every
    /// method's error falls with the square of the step: a fixed T that is invisible at 1
    /// voxel would be the largest error at fine steps.
    #[arg(long, default_value = "auto")]
    pub(crate) early_termination: String,
    /// Skip bricks the transfer function maps to zero opacity (on|off): the ray caster steps
    /// over them, the slicers draw no fragment there. The image is unchanged (axis-aligned
    /// quads: within the rounding of their texture coordinates).
    #[arg(long, default_value = "on")]
    pub(crate) empty_space_skipping: String,
    /// Ray caster: jitter ray starts (trades wood-grain artifacts for noise).
    #[arg(long)]
    pub(crate) jitter: bool,
    /// Axis-aligned: which stack (auto|x|y|z).
    #[arg(long, default_value = "auto")]
    pub(crate) stack: String,
    /// Axis-aligned: two-slice blend between layers (on|off; off snaps slices to layers).
    #[arg(long, default_value = "on")]
    pub(crate) interp: String,
    /// Axis-aligned: where slices go. sample-distance: rays cross them --sample-distance
    /// apart at every view (slices that times the view's cosine to the stack axis apart
    /// along it), as the other methods sample; along-axis: --sample-distance apart along the
    /// axis, the textbook placement, whose rays sample up to 1.73x farther apart as the view
    /// turns (the lecture's inconsistent sampling rate); layers: one slice per voxel layer.
    #[arg(long, default_value = "sample-distance")]
    pub(crate) slice_spacing: String,
    /// Opacity correction for the length each sample stands for along its ray: auto (on:
    /// the exact length for each method), off (the sample distance for every ray),
    /// per-slice (axis-aligned: one length per slice from the view angle) or per-fragment.
    #[arg(long, default_value = "auto")]
    pub(crate) opacity_correction: String,
    /// Classification: auto, post (each sample through the transfer function, standing for
    /// its segment) or preintegrated (each slab between two consecutive samples from a table
    /// of exact integrals for a scalar linear between them: the transfer function's sharp
    /// features survive coarse steps; measured in docs/RESULTS.md). Every method, the
    /// reference included (it integrates each slab exactly, without a table). auto measures
    /// one step of each on the scene's own data (4096 points, both classifications against a
    /// 16x finer integral) and takes the one with the smaller error: pre-integrated where the
    /// transfer function changes faster than the data crosses it in a step (narrow bands),
    /// post-classified where it is smooth over curved data; --stats says which and why.
    #[arg(long, default_value = "auto")]
    pub(crate) classification: String,
    /// Axis-aligned: compositing order (auto|back-to-front|front-to-back); auto is front to
    /// back with early termination, back to front without (back-to-front needs
    /// --early-termination off).
    #[arg(long, default_value = "auto")]
    pub(crate) compositing: String,
    /// Axis-aligned: cross-fade the two nearest stacks over this many degrees around the
    /// stack switch (removes popping at the cost of twice the slices inside the band).
    #[arg(long)]
    pub(crate) crossfade: Option<f64>,
    /// Split the volume into bricks of at most N voxels per side even where it fits one
    /// texture (for tests and to measure bricking): the ray caster draws each brick's own 3D
    /// texture front to back, view-aligned slicing samples them from one atlas texture,
    /// axis-aligned slicing holds each stack in arrays of N layers. Images equal one
    /// texture's within f32 rounding. Without it, a volume is bricked only where it exceeds
    /// the adapter's texture limits or --gpu-memory-budget.
    #[arg(long, value_name = "N")]
    pub(crate) brick_size: Option<u32>,
    /// The most GPU memory the volume's textures may take, in MiB (default: no budget beyond
    /// the adapter's limits; wgpu does not report an adapter's memory). A volume over it is
    /// bricked and only the bricks the transfer function leaves visible are uploaded (ray
    /// caster, view-aligned slicing; axis-aligned stacks are held whole, older ones dropped);
    /// if those do not fit either, the render fails naming both sizes.
    #[arg(long, value_name = "MIB")]
    pub(crate) gpu_memory_budget: Option<u64>,
}

fn parse_stack(s: &str) -> anyhow::Result<Stack> {
    Ok(match s {
        "auto" => Stack::Auto,
        "x" => Stack::X,
        "y" => Stack::Y,
        "z" => Stack::Z,
        _ => anyhow::bail!("--stack {s:?}: use auto, x, y or z"),
    })
}

fn on_off(name: &str, v: &str) -> anyhow::Result<bool> {
    match v {
        "on" | "true" | "yes" => Ok(true),
        "off" | "false" | "no" => Ok(false),
        _ => anyhow::bail!("--{name} {v:?}: use on or off"),
    }
}

impl MethodArgs {
    /// The forced volume format (`None`: auto); a bad name is refused by [`MethodArgs::options`].
    pub(crate) fn volume_format(&self) -> Option<volslice::gpu::VolumeFormat> {
        volslice::gpu::VolumeFormat::parse(&self.volume_format)
            .ok()
            .flatten()
    }

    /// Every method's options (the one mapping from flags to the library's options).
    pub(crate) fn options(&self) -> anyhow::Result<AllOptions> {
        let early_termination: Termination = self.early_termination.parse().map_err(|_| {
            anyhow::anyhow!(
                "--early-termination {:?}: use auto, off, or a threshold in (0, 1]",
                self.early_termination
            )
        })?;
        let format = parse_format(&self.format)?;
        let volume_format = volslice::gpu::VolumeFormat::parse(&self.volume_format)
            .map_err(|e| anyhow::anyhow!("--volume-format {e}"))?;
        let slices_per_pass = parse_slices_per_pass(&self.slices_per_pass)?;
        let opacity_correction: OpacityCorrection = self.opacity_correction.parse()?;
        let empty_space_skipping = on_off("empty-space-skipping", &self.empty_space_skipping)?;
        let classification: ClassificationChoice = self.classification.parse()?;
        if self.brick_size == Some(0) {
            anyhow::bail!("--brick-size 0: use 1 or more voxels");
        }
        let bricking = Bricking {
            brick_size: self.brick_size,
            memory_budget: self
                .gpu_memory_budget
                .map(|m| {
                    volslice::methods::budget_bytes("gpu-memory-budget", m)
                        .with_context(|| format!("--gpu-memory-budget {m}"))
                })
                .transpose()?,
        };
        if self.compositing == "back-to-front" && early_termination.is_on() {
            anyhow::bail!(
                "--compositing back-to-front cannot terminate early: add --early-termination off, \
                 or use --compositing auto (front to back with early termination)"
            );
        }
        Ok(AllOptions {
            reference: ReferenceOptions {
                classification,
                ..ReferenceOptions::default()
            },
            raycast: RaycastOptions {
                format,
                early_termination,
                empty_space_skipping,
                jitter: self.jitter,
                opacity_correction,
                classification,
                bricking,
                volume_format,
                ..RaycastOptions::default()
            },
            axis_aligned: AxisAlignedOptions {
                format,
                slices_per_pass,
                stack: parse_stack(&self.stack)?,
                interpolation: on_off("interp", &self.interp)?,
                slice_spacing: match self.slice_spacing.as_str() {
                    "sample-distance" => SliceSpacing::SampleDistance,
                    "along-axis" => SliceSpacing::AlongAxis,
                    "layers" => SliceSpacing::Layers,
                    s => anyhow::bail!(
                        "--slice-spacing {s:?}: use sample-distance, along-axis or layers"
                    ),
                },
                opacity_correction,
                compositing: match self.compositing.as_str() {
                    "auto" => Compositing::Auto,
                    "back-to-front" => Compositing::BackToFront,
                    "front-to-back" => Compositing::FrontToBack,
                    c => anyhow::bail!(
                        "--compositing {c:?}: use auto, back-to-front or front-to-back"
                    ),
                },
                crossfade_deg: self.crossfade,
                empty_space_skipping,
                early_termination,
                classification,
                bricking,
                volume_format,
                ..AxisAlignedOptions::default()
            },
            view_aligned: ViewAlignedOptions {
                format,
                slices_per_pass,
                opacity_correction,
                empty_space_skipping,
                early_termination,
                classification,
                bricking,
                volume_format,
                ..ViewAlignedOptions::default()
            },
        })
    }
}

/// The most `--frames` a render takes.
const MAX_FRAMES: i64 = 10_000;

/// Runs `volslice render` in one process (`--distributed` is `distributed_cmd::run`'s, which
/// `main` calls instead).
pub(crate) fn run(a: RenderArgs) -> anyhow::Result<()> {
    let target = a.target.target()?;
    let mut method: Method = a.method.as_deref().unwrap_or("raycast").parse()?;
    let (w, h) = parse_size(&a.size)?;
    let frames = check_frames(a.frames)?;
    let background = parse_rgb(&a.background)?;
    let options = a.options.options()?;
    // Check the output paths before the (possibly long) render.
    check_output_path(&a.out)?;
    if let Some(p) = &a.stats {
        check_stats_path(p)?;
    }
    anyhow::ensure!(
        !(a.measure_error == volslice::quality::MeasureError::On && method == Method::Reference && target.is_none()),
        "--measure-error on with --method reference: the reference is what the error is measured against"
    );
    let candidates = match target {
        Some(_) => Some(target_candidates(
            a.method.as_deref(),
            a.sample_distance,
            &a.options,
        )?),
        None => None,
    };
    let started = std::time::Instant::now();
    // An OME-Zarr store seen in perspective: parts from several levels, where the view's
    // parts take more than one (a GPU method; a target or --measure-error on read one level).
    let levels = match target {
        None if method != Method::Reference
            && a.measure_error != volslice::quality::MeasureError::On =>
        {
            a.scene
                .levels_for_view((w, h), &options, a.sample_distance)?
        }
        _ => None,
    };
    let (loaded, levels) = match levels {
        Some(l) => {
            eprintln!("levels: {}", l.plan.describe());
            let loaded = crate::args::Loaded {
                scene: l.scene,
                table: None,
                lod: Some(l.plan.single.clone()),
            };
            (loaded, Some((l.parts, l.plan)))
        }
        None => (a.scene.scene_for_view(Some((w, h)), true)?, None),
    };
    let load_ms = started.elapsed().as_secs_f64() * 1e3;
    let lod = loaded.lod;
    let mut scene = loaded.scene;
    // The scene as given, for the reference of --measure-error (a target fixes the
    // classification of the one rendered).
    let given = scene.clone();
    eprintln!("scene: {}", SceneArgs::describe(&scene));
    if *scene.mode() != volslice::scene::mode::RenderMode::Composite {
        eprintln!("mode: {}", scene.mode());
    }
    let mut spec = FrameSpec::new(w, h);
    spec.sample_distance = a.sample_distance;
    let ctx = match target {
        Some(_) => methods::context_for(Method::Raycast)?,
        None => methods::context_for(method)?,
    };
    if let Some(ctx) = &ctx {
        eprintln!("adapter: {}", ctx.describe());
    }
    let mut owned;
    let mut chooser;
    let mut targeted = None;
    let renderer: &mut dyn volslice::Renderer = match (target, &ctx, candidates) {
        (Some(target), Some(ctx), Some((methods, classifications))) => {
            let (model, source) = cost_model(ctx)?;
            eprintln!("cost model: {source}");
            chooser = volslice::quality::Chooser::new(ctx, model, options);
            let choice = chooser.choose(&scene, &spec, target, &methods, &classifications)?;
            let voxel = scene.volume().min_spacing();
            if a.target.explain {
                eprint!("{}", choice.explain(voxel));
            }
            let b = choice.best();
            eprintln!(
                "target RMSE {target:.2e}: {} {} at {:.4} voxel, early termination {}: estimated RMSE {:.2e}, predicted {:.1} ms (probes {:.0} ms, choice {:.2} ms)",
                b.method.name(),
                b.classification.name(),
                b.sample_distance / voxel,
                b.termination,
                b.estimate.map_or(f64::NAN, |e| e.rmse),
                b.predicted_ms.unwrap_or(f64::NAN),
                choice.probe_time.as_secs_f64() * 1e3,
                choice.model_time.as_secs_f64() * 1e3,
            );
            method = b.method;
            scene = choice.scene(&scene);
            spec = choice.spec(&spec);
            targeted = Some(Targeted { choice, source });
            let t = targeted.as_ref().expect("just set");
            chooser.renderer_for(&t.choice)?
        }
        _ => {
            owned = match &levels {
                Some((parts, plan)) => {
                    let o = volslice::methods::levels::part_options(options, plan.brick)?;
                    let inner = o.config(method).renderer(ctx.as_ref())?;
                    let r = volslice::methods::levels::LevelsRenderer::new(inner, parts.clone())?;
                    // Every part samples the one step the renderer takes.
                    spec.sample_distance = Some(r.sample_distance(&scene, &spec)?);
                    Box::new(r)
                }
                None => options.config(method).renderer(ctx.as_ref())?,
            };
            owned.as_mut()
        }
    };
    let sample_distance = spec.sample_distance(&scene)?;
    // The first frame pays for pipeline and upload work the later ones do not: drop it
    // whenever the times are meant as measurements.
    let warm_up = frames > 1 || a.stats.is_some();
    let mut frame = renderer.render(&scene, &spec)?;
    // From the start of reading the volume to the first frame read back.
    let first_frame_ms = started.elapsed().as_secs_f64() * 1e3;
    if warm_up {
        frame = renderer.render(&scene, &spec)?;
    }
    let mut timed = vec![frame.stats];
    for _ in 1..frames {
        frame = renderer.render(&scene, &spec)?;
        timed.push(frame.stats);
    }
    volslice::io::output::write_image(&frame.image, &a.out, background)?;
    let m = Measured::of(&timed);
    let measured = measured_error(
        a.measure_error,
        target.is_some(),
        method,
        &given,
        &frame.image,
        sample_distance,
    )?;
    // The format the GPU methods stored the volume in (they resolve auto the same way).
    let volume_format = ctx
        .as_ref()
        .filter(|_| method != Method::Reference)
        .map(|c| {
            let v = scene.volume();
            let f = volslice::gpu::VolumeFormat::resolve(a.options.volume_format(), c, v);
            let data = v.data_bytes();
            let mem = renderer.gpu_memory_bytes();
            eprintln!(
                "volume as {}: {:.1} MiB on the GPU in all for {:.1} MiB of data ({:.2}x)",
                f.wgpu_name(),
                mem as f64 / 1048576.0,
                data as f64 / 1048576.0,
                mem as f64 / data as f64
            );
            f
        });
    eprintln!(
        "{}: {}x{} {} at sample distance {:.4} in {:.1} ms{}{} -> {}",
        method.name(),
        w,
        h,
        frame.stats.format_label(),
        sample_distance,
        m.wall_ms,
        m.gpu_ms
            .map(|g| format!(" (GPU {g:.1} ms)"))
            .unwrap_or_default(),
        match (frames, warm_up) {
            (1, false) => String::new(),
            (1, true) => " after a warm-up".to_string(),
            _ => format!(", median of {frames} frames after a warm-up"),
        },
        a.out.display()
    );
    if let Some(path) = &a.stats {
        let s = &frame.stats;
        let info = ctx.as_ref().map(|c| c.info());
        let mut json = serde_json::json!({
            "method": method.name(),
            "mode": scene.mode().to_string(),
            "crop": scene.crop().map(|c| [0, 1, 2].map(|a| [c.lo[a], c.hi[a]])),
            "clip_planes": scene.clip_planes().iter().map(|p| {
                let n = p.normal();
                [n.x, n.y, n.z, p.distance()]
            }).collect::<Vec<_>>(),
            "format": s.format.map_or("f64", TargetFormat::name),
            "composite": s.composite.map(CompositePath::name),
            "format_label": s.format_label(),
            "backend": info.map(|i| i.backend.to_str()),
            "adapter": info.map(|i| i.name.clone()),
            "gpu_ms_median": m.gpu_ms,
            "wall_ms_median": m.wall_ms,
            "geometry_cpu_ms_median": m.geometry_cpu_ms,
            "gpu_ms": m.gpu_ms_each,
            "wall_ms": m.wall_ms_each,
            "frames": frames,
            "warm_up_frames": u32::from(warm_up),
            "slices": s.slices,
            "passes": s.passes,
            "bricks": s.bricks,
            "gpu_memory_bytes": renderer.gpu_memory_bytes(),
            "volume_format": volume_format.map(volslice::gpu::VolumeFormat::wgpu_name),
            "volume_data_bytes": match &levels {
                Some((parts, _)) => parts.iter().map(|(v, _)| v.data_bytes()).sum(),
                None => scene.volume().data_bytes(),
            },
            "sample_distance": sample_distance,
            "classification": s.classification.map(|d| d.chosen.name()),
            "classification_option": a.options.classification,
            "classification_reason": s.classification.map(|d| d.reason()),
            "early_termination": s.termination,
            "early_termination_option": a.options.early_termination,
            "target": targeted.as_ref().map(|t| t.json(scene.volume().min_spacing())),
            "lod": lod.as_ref().map(volslice::io::lod::ViewPlan::json),
            "levels": levels.as_ref().map(|(_, plan)| plan.json()),
            "load_ms": load_ms,
            "first_frame_ms": first_frame_ms,
            "peak_rss_bytes": volslice::io::proc_kb_bytes("/proc/self/status", "VmHWM"),
            "size": [w, h],
            "out": a.out.display().to_string(),
        });
        if let (Some(o), serde_json::Value::Object(m)) = (json.as_object_mut(), measured.json()) {
            o.extend(m);
        }
        let text = serde_json::to_string_pretty(&json)? + "\n";
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("stats -> {}", path.display());
    }
    Ok(())
}

/// The true error of `image`, a frame of `scene` (as the user gave it), where `--measure-error`
/// asks for it (`quality::measure`); logged when measured.
fn measured_error(
    when: volslice::quality::MeasureError,
    targeted: bool,
    method: Method,
    scene: &volslice::Scene,
    image: &volslice::Image,
    frame_step: f64,
) -> anyhow::Result<volslice::quality::Measurement> {
    let m = volslice::quality::measure(when, targeted, method, scene, image, frame_step)?;
    if let (Some(rmse), Some(t)) = (m.rmse, m.reference_time) {
        eprintln!(
            "measured RMSE {rmse:.2e} ({:.1} dB) against the f64 reference at {:.4} ({:.1} million samples, {:.2} s)",
            -20.0 * rmse.log10(),
            m.reference_sample_distance,
            m.reference_msamples,
            t.as_secs_f64()
        );
    }
    Ok(m)
}

/// What the timed frames measured, in milliseconds.
struct Measured {
    /// Median wall time.
    wall_ms: f64,
    /// Median GPU time; `None` unless every frame has one (timestamp queries).
    gpu_ms: Option<f64>,
    /// Median CPU time of the proxy geometry, for slicing methods.
    geometry_cpu_ms: Option<f64>,
    /// Each frame's wall time, in order.
    wall_ms_each: Vec<f64>,
    /// Each frame's GPU time, in order, when every frame has one.
    gpu_ms_each: Option<Vec<f64>>,
}

impl Measured {
    fn of(frames: &[FrameStats]) -> Measured {
        // Whole nanoseconds over 1e6: prints as the short decimal it is (0.891812, not
        // 0.8918119999999999).
        let ms = |d: Duration| d.as_nanos() as f64 / 1e6;
        let wall: Vec<Duration> = frames.iter().map(|f| f.timing.wall).collect();
        let gpu: Option<Vec<Duration>> = frames.iter().map(|f| f.timing.gpu).collect();
        let geometry: Option<Vec<Duration>> = frames.iter().map(|f| f.geometry_cpu).collect();
        Measured {
            wall_ms: ms(median(&wall)),
            gpu_ms: gpu.as_deref().map(|g| ms(median(g))),
            geometry_cpu_ms: geometry.as_deref().map(|g| ms(median(g))),
            wall_ms_each: wall.iter().copied().map(ms).collect(),
            gpu_ms_each: gpu.map(|g| g.into_iter().map(ms).collect()),
        }
    }
}

/// The median (the mean of the middle two for an even count); zero for none.
fn median(v: &[Duration]) -> Duration {
    let mut v = v.to_vec();
    v.sort();
    match v.len() {
        0 => Duration::ZERO,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2,
    }
}

fn check_frames(n: i64) -> anyhow::Result<usize> {
    if !(1..=MAX_FRAMES).contains(&n) {
        anyhow::bail!("--frames {n}: must be a whole number in 1..={MAX_FRAMES}");
    }
    Ok(n as usize)
}
