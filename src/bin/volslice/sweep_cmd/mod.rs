//! `volslice sweep`: the benchmark. Every method x sample distance x framebuffer format on a
//! phantom and a real volume, the fill-rate baseline, the proxy-geometry CPU time for 1024
//! slices and the ray caster's empty-space-skipping speedup, all in one run; writes a CSV, a
//! Pareto chart and (with `--results`) the Markdown report `docs/RESULTS.md`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use volslice::gpu::{CompositePath, GpuContext, TargetFormat};
use volslice::measure::ladder::{self, FragmentLadder, Rung};
use volslice::measure::sweep::{self, ProxyTiming, SkipSpeedup, Sweep, SweepConfig, SweepScene};
use volslice::methods::MethodConfig;
use volslice::scene::mode::RenderMode;
use volslice::scene::phantom::Phantom;
use volslice::Method;
use volslice::{FrameSpec, Scene};

use crate::args::parse_size;

/// Arguments of `volslice sweep`.
#[derive(Args, Debug)]
pub(crate) struct SweepArgs {
    /// Smoke run: a 32^3 phantom, 48x48 frames, sample distances 1 and 0.5 voxel, one repeat.
    #[arg(long)]
    pub(crate) quick: bool,
    /// The phantom: sphere, marschner-lobb, slab, ct.
    #[arg(long, default_value = "ct")]
    pub(crate) phantom: String,
    /// Voxels per side of the phantom (default 256; 32 with --quick).
    #[arg(long)]
    pub(crate) phantom_size: Option<u32>,
    /// The real volume (default ../shared/data/KmeansTest_T1UCharRaw.nii.gz beside the crate;
    /// skipped with a note when missing).
    #[arg(long)]
    pub(crate) volume: Option<PathBuf>,
    /// Sweep the phantom only.
    #[arg(long)]
    pub(crate) no_volume: bool,
    /// Size of the timed frames, WxH (default 512x512; 48x48 with --quick).
    #[arg(long)]
    pub(crate) size: Option<String>,
    /// Size of the frames measured against the CPU reference (default 256x256; the timing
    /// size with --quick).
    #[arg(long)]
    pub(crate) error_size: Option<String>,
    /// Sample distances in voxels, comma-separated (default 2,1,0.5,0.25; 1,0.5 with --quick).
    #[arg(long)]
    pub(crate) sample_distances: Option<String>,
    /// Framebuffer formats, comma-separated.
    #[arg(long, default_value = "rgba8unorm,rgba16float,rgba32float")]
    pub(crate) formats: String,
    /// Rendering modes each scene is swept in, comma-separated: composite, mip, minip,
    /// average, iso=V (an isosurface at V in data units); each mode other than composite is
    /// reported as its own scene, `name (mode)`.
    #[arg(long, default_value = "composite")]
    pub(crate) modes: String,
    /// A clipping plane keeping NX x + NY y + NZ z <= D (world frame, as `render --clip`),
    /// applied to every scene; repeat for up to 6.
    #[arg(long, value_name = "NX,NY,NZ,D", allow_hyphen_values = true)]
    pub(crate) clip: Vec<String>,
    /// Crops every scene to half-open voxel ranges X0:X1,Y0:Y1,Z0:Z1 (as `render --crop`;
    /// each scene's volume must hold the region).
    #[arg(long, value_name = "X0:X1,Y0:Y1,Z0:Z1")]
    pub(crate) crop: Option<String>,
    /// Timed frames per configuration (default 3; 1 with --quick); the median is reported.
    #[arg(long)]
    pub(crate) repeats: Option<usize>,
    /// Warm-up frames before each renderer's first timed frame.
    #[arg(long, default_value_t = 1)]
    pub(crate) warmup: usize,
    /// Sample distance of the CPU f64 reference, in voxels.
    #[arg(long, default_value_t = 0.25)]
    pub(crate) reference_step: f64,
    /// Slices of the proxy-geometry timing.
    #[arg(long, default_value_t = 1024)]
    pub(crate) proxy_slices: u32,
    /// Output folder for sweep.csv, sweep-pareto.png and sweep-extra.json (created if missing).
    #[arg(long, default_value = "sweep-out")]
    pub(crate) out: PathBuf,
    /// Also write the Markdown report here (e.g. docs/RESULTS.md). The hand-written blocks of
    /// an existing file are kept: the text between `<!-- interpretation:begin -->` and
    /// `<!-- interpretation:end -->`, and between `<!-- examples:begin -->` and
    /// `<!-- examples:end -->` (the examples' measurements).
    #[arg(long)]
    pub(crate) results: Option<PathBuf>,
    /// The VTK peer's table (`peer.csv` from scripts/vtk_peer.py), quoted in the report.
    #[arg(long)]
    pub(crate) peer_csv: Option<PathBuf>,
}

fn parse_list<T: std::str::FromStr>(s: &str, what: &str) -> anyhow::Result<Vec<T>>
where
    T::Err: std::fmt::Display,
{
    s.split(',')
        .map(|x| {
            x.trim()
                .parse::<T>()
                .map_err(|e| anyhow::anyhow!("--{what} {x:?}: {e}"))
        })
        .collect()
}

pub(crate) fn run(a: SweepArgs) -> anyhow::Result<()> {
    // A results file the rewrite would damage is refused before the sweep's long run.
    if let Some(path) = &a.results {
        read_results(path)?;
    }
    let mut config = if a.quick {
        SweepConfig::quick()
    } else {
        SweepConfig::full()
    };
    if let Some(s) = &a.size {
        config.time_size = parse_size(s)?;
        if a.error_size.is_none() && a.quick {
            config.error_size = config.time_size;
        }
    }
    if let Some(s) = &a.error_size {
        config.error_size = parse_size(s)?;
    }
    if let Some(s) = &a.sample_distances {
        config.sample_distances_vox = parse_list(s, "sample-distances")?;
    }
    config.formats = parse_list::<TargetFormat>(&a.formats, "formats")?;
    config.modes = a
        .modes
        .split(',')
        .map(|m| {
            let m = m.trim();
            match m.split_once('=') {
                Some(("iso", v)) => {
                    let v: f64 = v
                        .parse()
                        .with_context(|| format!("--modes {m:?}: {v:?} is not a number"))?;
                    Ok(RenderMode::parse("iso", Some(&[v]))?)
                }
                _ => Ok(RenderMode::parse(m, None)?),
            }
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    if let Some(r) = a.repeats {
        config.repeats = r;
    }
    config.warmup = a.warmup;
    config.reference_step_vox = a.reference_step;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;

    let n = a.phantom_size.unwrap_or(if a.quick { 32 } else { 256 });
    anyhow::ensure!(
        (2..=1024).contains(&n),
        "--phantom-size {n} must be in 2..=1024"
    );
    let p: Phantom = a.phantom.parse()?;
    let phantom_volume = std::sync::Arc::new(p.volume(n)?);
    let mut scenes = vec![SweepScene::new(
        format!("{} phantom {n}^3", p.name()),
        Scene::new(phantom_volume.clone(), p.transfer_function()),
    )];
    let mut notes = Vec::new();
    if !a.no_volume {
        let path = a.volume.clone().unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../shared/data/KmeansTest_T1UCharRaw.nii.gz")
        });
        if path.exists() {
            let v = volslice::io::read_volume(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let tf = volslice::scene::transfer::presets::for_volume(&v);
            let [x, y, z] = v.dims();
            let s = v.spacing();
            let name = path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default();
            let stem = name.split('.').next().unwrap_or("volume").to_string();
            scenes.push(SweepScene::new(
                format!("{stem} {x}x{y}x{z}, {}x{}x{} mm", s.x, s.y, s.z),
                Scene::new(v, tf),
            ));
        } else {
            let note = format!(
                "real volume {} not found: swept the phantom only",
                path.display()
            );
            eprintln!("note: {note}");
            notes.push(note);
        }
    }

    let planes = a
        .clip
        .iter()
        .map(|c| volslice::scene::clip::ClipPlane::parse(c))
        .collect::<volslice::Result<Vec<_>>>()?;
    for sc in &mut scenes {
        if !planes.is_empty() {
            sc.scene = sc.scene.clone().with_clip_planes(planes.clone())?;
            sc.name = format!("{}, {} clipping plane(s)", sc.name, planes.len());
        }
        if let Some(c) = &a.crop {
            let region = volslice::VoxelBox::parse(c, sc.scene.volume().dims())
                .with_context(|| format!("cropping {}", sc.name))?;
            sc.scene = sc.scene.clone().with_crop(region)?;
            sc.name = format!("{}, cropped to {region}", sc.name);
        }
    }

    let ctx = GpuContext::new(&Default::default())?;
    eprintln!("adapter: {}", ctx.describe());
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} eta {eta} {msg}")
            .map_err(|e| anyhow::anyhow!("progress bar: {e}"))?
            .progress_chars("=> "),
    );
    let log_lines = !std::io::stderr().is_terminal();
    let mut progress = |p: &sweep::Progress| {
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        bar.set_message(p.message.clone());
        if log_lines {
            eprintln!("[{}/{}] {}", p.done + 1, p.total, p.message);
        }
    };
    let load_before = load_average();
    let result = sweep::run(&ctx, &scenes, &config, &mut progress)?;
    bar.finish_and_clear();

    // The extras, in the same run and process.
    let cam = scenes[0]
        .scene
        .camera_frame(config.time_size.0, config.time_size.1)?;
    let proxy_runs = if a.quick { 20 } else { 501 };
    eprintln!(
        "proxy geometry: {} slices, {proxy_runs} runs",
        a.proxy_slices
    );
    let proxy = sweep::proxy_timing(&phantom_volume, &cam, a.proxy_slices, proxy_runs)?;
    let sparse = Scene::new(phantom_volume.clone(), sweep::bone_only()?);
    let voxel = phantom_volume.min_spacing();
    let spec =
        FrameSpec::new(config.time_size.0, config.time_size.1).with_sample_distance(0.5 * voxel);
    let ess_format = if config.formats.contains(&TargetFormat::Rgba16Float) {
        TargetFormat::Rgba16Float
    } else {
        config.formats[0]
    };
    eprintln!("empty-space skipping and early termination on the sparse scene");
    let reps = config.repeats.max(3);
    let mut ess = vec![sweep::skipping_speedup(
        &ctx, &sparse, &spec, ess_format, reps,
    )?];
    for m in [Method::ViewAligned, Method::AxisAligned] {
        eprintln!("  {} skipping and culling", m.name());
        ess.push(sweep::slicer_skipping(
            &ctx,
            &sparse,
            &spec,
            MethodConfig::default_for(m),
            reps,
        )?);
    }
    // Pre-integration against post-classification on scenes with narrow features: the
    // phantom under a narrow band, and the real volume under its preset and a narrow band.
    let mut classification = Vec::new();
    {
        let methods = [Method::Raycast, Method::ViewAligned, Method::AxisAligned];
        let spacings: &[f64] = if a.quick {
            &[0.5, 2.0]
        } else {
            &[0.25, 0.5, 1.0, 2.0, 4.0]
        };
        let (fine, es) = if a.quick { (0.25, 16) } else { (0.05, 128) };
        let mut ladder_scenes = vec![(
            format!("{} phantom {n}^3, narrow band at 300 HU", p.name()),
            Scene::new(phantom_volume.clone(), sweep::narrow_band()?),
        )];
        if let Some(real) = scenes.get(1) {
            let v = real.scene.volume_arc().clone();
            let (lo, hi) = v.value_range();
            ladder_scenes.push((format!("{}, its preset", real.name), real.scene.clone()));
            ladder_scenes.push((
                format!("{}, band at 0.4 +- 0.02 of its range", real.name),
                Scene::new(
                    v,
                    sweep::band(lo + 0.4 * (hi - lo), 0.02 * (hi - lo), (lo, hi))?,
                ),
            ));
        }
        for (name, scene) in ladder_scenes {
            eprintln!("classification ladder: {name}");
            let points = sweep::classification_ladder(
                &ctx,
                &scene,
                &methods,
                spacings,
                fine,
                (es, es),
                &FrameSpec::new(config.time_size.0, config.time_size.1),
                TargetFormat::Rgba32Float,
                config.repeats,
            )?;
            classification.push(ClassificationLadder {
                scene: name,
                fine,
                error_size: es,
                points,
            });
        }
    }
    let table_times = sweep::table_build_times(
        &volslice::scene::transfer::presets::ct(),
        phantom_volume.value_range(),
        1.0,
        &[(256, 1), (512, 1), (1024, 1), (512, 6)],
        if a.quick { 3 } else { 11 },
    )?;
    let ladder_n = if a.quick { 16 } else { 256 };
    let ladder_slices = if a.quick { 16 } else { 256 };
    eprintln!("fragment-cost ladder: {ladder_slices} full-screen slices, {ladder_n}^3 volume");
    let mut fragment_ladder = FragmentLadder::new(&ctx, ladder_n)?;
    let mut ladders = Vec::new();
    // The ladder's rungs blend by the hardware: formats the device cannot blend have none.
    let blendable = |f: &&TargetFormat| f.composite_path(&ctx) == CompositePath::Hardware;
    for &f in config.formats.iter().filter(blendable) {
        let (w, h) = config.time_size;
        let rungs = fragment_ladder.measure(
            f,
            w,
            h,
            ladder_slices,
            config.warmup.max(1),
            config.repeats,
        )?;
        ladders.push((f, rungs));
    }
    let extras = Extras {
        proxy,
        ess,
        classification,
        table_times,
        ladders,
        ladder_slices,
        ladder_volume: format!("{ladder_n}^3 {:?}", fragment_ladder.volume_format()),
    };
    notes.push(format!(
        "load average (1, 5, 15 min) of this machine, shared with other users: {} before the \
         sweep, {} after everything; lavapipe's times grow with the load",
        load_before,
        load_average()
    ));

    let csv = a.out.join("sweep.csv");
    std::fs::write(&csv, result.to_csv()).with_context(|| format!("writing {}", csv.display()))?;
    let png = a.out.join("sweep-pareto.png");
    result.plot().save_png(&png)?;
    let extra = a.out.join("sweep-extra.json");
    std::fs::write(&extra, extra_json(&result, &extras))?;
    print!("{}", result.markdown_tables());
    print!("{}", summary(&result, &extras));
    for s in &result.skipped {
        println!("SKIPPED: {s}");
    }
    eprintln!(
        "wrote {}, {} and {}",
        csv.display(),
        png.display(),
        extra.display()
    );
    if let Some(path) = &a.results {
        let peer = match &a.peer_csv {
            Some(p) => Some(
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            ),
            None => None,
        };
        let kept = kept_blocks(&read_results(path)?);
        let doc = report(&result, &extras, &a, &png, peer.as_deref(), &kept, &notes);
        std::fs::write(path, doc).with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// The existing results file (empty where there is none), refused where one of its
/// hand-written blocks is open without its end marker (the rewrite would drop its text).
fn read_results(path: &Path) -> anyhow::Result<String> {
    let old = match std::fs::read_to_string(path) {
        Ok(s) => s,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(String::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let unclosed = unclosed_blocks(&old);
    if !unclosed.is_empty() {
        anyhow::bail!(
            "{}: the hand-written block(s) {} open without their `:end` marker; close them, \
             or the rewrite would drop their text",
            path.display(),
            unclosed.join(", ")
        );
    }
    Ok(old)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into())
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// One scene's [`sweep::classification_ladder`].
struct ClassificationLadder {
    scene: String,
    fine: f64,
    error_size: u32,
    points: Vec<sweep::LadderPoint>,
}

/// What the sweep measures besides its rows, in the same run.
struct Extras {
    proxy: ProxyTiming,
    /// Pre-integration against post-classification, per scene.
    classification: Vec<ClassificationLadder>,
    /// Median build times of the pre-integration table: entries, lengths, time.
    table_times: Vec<(usize, usize, Duration)>,
    /// Skipping and early termination on the sparse scene: the ray caster, then the slicers.
    ess: Vec<SkipSpeedup>,
    /// The fragment-cost ladder per framebuffer format.
    ladders: Vec<(TargetFormat, Vec<Rung>)>,
    ladder_slices: u32,
    ladder_volume: String,
}

impl Extras {
    /// The median over formats of rung `entry`'s ratio to the constant-colour rung.
    fn ceiling(&self, entry: &str) -> Option<f64> {
        let mut v: Vec<f64> = self
            .ladders
            .iter()
            .filter_map(|(_, r)| ladder::ratio_of(r, entry))
            .collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    }
}

mod report;

use report::*;
