//! `volslice compare`: every method on one scene, side by side, with errors and costs.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use volslice::measure::compare::{self, Config};
use volslice::methods;
use volslice::{FrameSpec, Method};

use crate::args::{parse_rgb, parse_size, SceneArgs};
use crate::render_cmd::{cost_model, target_candidates, MethodArgs, TargetArgs};

/// Arguments of `volslice compare`.
#[derive(Args, Debug)]
pub(crate) struct CompareArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Size of each panel, WxH.
    #[arg(long, default_value = "320x320")]
    pub(crate) size: String,
    /// Sample distance of every method, in world units (default: half the smallest spacing).
    #[arg(long)]
    pub(crate) sample_distance: Option<f64>,
    /// Sample distance of the CPU reference the errors are measured against (default: the
    /// methods' own, so errors show each method's departure from exact integration).
    #[arg(long)]
    pub(crate) reference_sample_distance: Option<f64>,
    /// Timed frames per GPU method (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    pub(crate) repeats: usize,
    /// The contact sheet (PNG).
    #[arg(long, default_value = "compare.png")]
    pub(crate) out: PathBuf,
    /// The metrics table as CSV (`.csv`) or JSON (`.json`).
    #[arg(long, default_value = "compare.csv")]
    pub(crate) table: PathBuf,
    /// Linear RGB background, r,g,b.
    #[arg(long, default_value = "0,0,0")]
    pub(crate) background: String,
    /// Also write a turntable through the axis-aligned stack switch: azimuths A..B (degrees)
    /// in N frames, e.g. 40..50:11, into turntable.png.
    #[arg(long, value_name = "A..B:N")]
    pub(crate) angles: Option<String>,
    /// Shorthand for --angles 43..47:17 (quarter-degree steps across the 45-degree switch).
    #[arg(long)]
    pub(crate) turntable: bool,
    /// Where the turntable goes.
    #[arg(long, default_value = "turntable.png")]
    pub(crate) turntable_out: PathBuf,
    #[command(flatten)]
    pub(crate) target: TargetArgs,
    #[command(flatten)]
    pub(crate) options: MethodArgs,
}

pub(crate) fn run(a: CompareArgs) -> anyhow::Result<()> {
    let target = a.target.target()?;
    // Each entry is its own method; the classifications the target may choose among.
    let classifications = match target {
        Some(_) => target_candidates(None, a.sample_distance, &a.options)?.1,
        None => Vec::new(),
    };
    let (w, h) = parse_size(&a.size)?;
    let background = parse_rgb(&a.background)?;
    let options = a.options.options()?;
    let angles = match (&a.angles, a.turntable) {
        (Some(s), _) => Some(parse_angles(s)?),
        (None, true) => Some((43.0, 47.0, 17)),
        (None, false) => None,
    };
    for p in [&a.out, &a.table, &a.turntable_out] {
        if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            anyhow::ensure!(dir.is_dir(), "folder {} does not exist", dir.display());
        }
    }
    // Read-only folders, /sys, a directory given as the file: say so before the render.
    for p in [&a.out, &a.table, &a.turntable_out] {
        volslice::io::output::check_writable(p).map_err(anyhow::Error::new)?;
    }
    // The sheets are PNG: say so before minutes of rendering, not after.
    for (flag, p) in [("--out", &a.out), ("--turntable-out", &a.turntable_out)] {
        let png = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        anyhow::ensure!(png, "{flag} {}: use a .png file", p.display());
    }
    let table_kind = match a.table.extension().and_then(|e| e.to_str()) {
        Some("csv") => "csv",
        Some("json") => "json",
        _ => anyhow::bail!("--table {}: use a .csv or .json file", a.table.display()),
    };
    let scene = a.scene.scene(Some((w, h)))?;
    eprintln!("scene: {}", SceneArgs::describe(&scene));
    let ctx = methods::context_for(Method::Raycast)?;
    if let Some(c) = &ctx {
        eprintln!("adapter: {}", c.describe());
        // The MiB column is each method's GPU memory; say what the volume is stored as and
        // what its data takes, to read it against.
        let v = scene.volume();
        let f = volslice::gpu::VolumeFormat::resolve(a.options.volume_format(), c, v);
        eprintln!(
            "volume on the GPU as {} ({} bytes per voxel; the data: {:.1} MiB)",
            f.wgpu_name(),
            f.bytes(),
            v.data_bytes() as f64 / 1048576.0
        );
    }
    let mut spec = FrameSpec::new(w, h);
    spec.sample_distance = a.sample_distance;
    let mut entries = compare::default_entries(&options);
    let mut reference_sample_distance = a.reference_sample_distance;
    if let (Some(target), Some(ctx)) = (target, &ctx) {
        let (model, source) = cost_model(ctx)?;
        eprintln!("cost model: {source}");
        let voxel = scene.volume().min_spacing();
        let mut left_out = Vec::new();
        for (i, e) in entries.iter_mut().enumerate() {
            let method = e.config.method();
            if method == Method::Reference {
                continue;
            }
            // The entry's own options (the axis-aligned entries differ in the blend).
            let mut base = options;
            if let volslice::methods::MethodConfig::AxisAligned(o) = e.config {
                base.axis_aligned = o;
            }
            let mut chooser = volslice::quality::Chooser::new(ctx, model.clone(), base);
            let choice = match chooser.choose(&scene, &spec, target, &[method], &classifications) {
                Ok(c) => c,
                Err(err) => {
                    // An entry the target cannot aim (its error does not fall with the step,
                    // or the target is out of its reach) is left out, saying why.
                    eprintln!("{}: left out: {err}", e.label);
                    left_out.push(i);
                    continue;
                }
            };
            if a.target.explain {
                eprint!("{}:\n{}", e.label, choice.explain(voxel));
            }
            let b = choice.best();
            eprintln!(
                "{}: target {target:.2e}: {} at {:.4} voxel, early termination {}, estimated RMSE {:.2e}",
                e.label,
                b.classification.name(),
                b.sample_distance / voxel,
                b.termination,
                b.estimate.map_or(f64::NAN, |x| x.rmse)
            );
            e.sample_distance = Some(b.sample_distance);
            e.classification = Some(b.classification);
            e.config = choice.config(&base);
        }
        for i in left_out.into_iter().rev() {
            entries.remove(i);
        }
        anyhow::ensure!(
            entries
                .iter()
                .any(|e| e.config.method() != Method::Reference),
            "no GPU method reaches the target {target:e} here (each one's reason above)"
        );
        // The errors are measured against the reference at 1/16 voxel or an eighth of the
        // finest chosen step where that is finer (quality::truth_step), unless
        // --reference-sample-distance says otherwise.
        let finest = entries
            .iter()
            .filter_map(|e| e.sample_distance)
            .fold(f64::INFINITY, f64::min);
        reference_sample_distance =
            reference_sample_distance.or(Some(volslice::quality::truth_step(&scene, finest)));
    }
    let config = Config {
        spec,
        reference_sample_distance,
        repeats: a.repeats,
    };
    let mut progress = |s: &str| eprintln!("[{}] {s}", chrono_like_now());
    let cmp = compare::run(&scene, ctx.as_ref(), &entries, &config, &mut progress)?;
    print!("{}", cmp.table());
    if let Some(target) = target {
        for r in cmp.rows.iter().filter(|r| r.method != Method::Reference) {
            let e = volslice::measure::estimate::rms_difference(&r.image, &cmp.reference);
            println!(
                "{}: RMSE (RGBA) {e:.2e} against the target {target:.2e} ({:.2}x), at sample distance {:.4}",
                r.label,
                e / target,
                r.sample_distance
            );
        }
    }
    cmp.sheet(background)?
        .save_png(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    let text = if table_kind == "csv" {
        cmp.to_csv()
    } else {
        cmp.to_json()
    };
    std::fs::write(&a.table, text).with_context(|| format!("writing {}", a.table.display()))?;
    eprintln!("wrote {} and {}", a.out.display(), a.table.display());
    if let Some((a0, a1, n)) = angles {
        let t = volslice::measure::turntable::run(&scene, ctx.as_ref(), &options, spec, a0, a1, n)?;
        t.sheet(background)?.save_png(&a.turntable_out)?;
        print!("{}", t.table());
        eprintln!("wrote {}", a.turntable_out.display());
    }
    Ok(())
}

fn parse_angles(s: &str) -> anyhow::Result<(f64, f64, usize)> {
    let err = || anyhow::anyhow!("--angles {s:?}: use A..B:N, e.g. 40..50:11");
    let (range, n) = s.split_once(':').ok_or_else(err)?;
    let (a, b) = range.split_once("..").ok_or_else(err)?;
    let a: f64 = a.trim().parse().map_err(|_| err())?;
    let b: f64 = b.trim().parse().map_err(|_| err())?;
    let n: usize = n.trim().parse().map_err(|_| err())?;
    anyhow::ensure!(
        a.is_finite() && b.is_finite() && a < b,
        "--angles {s:?}: need A < B"
    );
    anyhow::ensure!(
        (2..=181).contains(&n),
        "--angles {s:?}: N must be in 2..=181"
    );
    Ok((a, b, n))
}

fn chrono_like_now() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!("{:02}:{:02}:{:02}", (t / 3600) % 24, (t / 60) % 60, t % 60)
}
