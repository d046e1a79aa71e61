//! Convergence of every GPU method against the f64 reference as the sample distance shrinks:
//! the tables of the precision-by-default and accuracy-at-every-view issues.
//!
//! ```sh
//! cargo run --release --example convergence -- [VOLUME | --phantom NAME] [--size N]
//!     [--views VIEW:AZ/EL,...] [--steps 1,0.5,0.25,0.1] [--reference finest|half|STEP]
//!     [--formats auto,rgba16float] [--methods axis,view,raycast] [--slices-per-pass K]
//!     [--early-termination auto|off|T] [--classification auto|post|pre]
//!     [--tf preset|narrow|ramp|FILE]
//!     [--pad N] [--shading]
//! ```
//!
//! Without VOLUME it uses `../shared/data/KmeansTest_T1UCharRaw.nii.gz` (a T1 head whose
//! data touches four of its six box faces). Every option left out is the library's default,
//! so the table is what a user gets. Steps are in voxels (multiples of the smallest spacing).
//! PSNR is over premultiplied RGBA (`Metrics::psnr_rgba`) against the reference at the finest
//! step (`--reference finest`, the default), at a given step (`--reference 0.02`), or against
//! a reference at half of each step
//! (`--reference half`: what a method's own discretization error is, also where its samples
//! are the finest reference's own). `--views` takes `VIEW:AZ/EL` items (`auto:33/12`,
//! `axes:60/30`; VIEW is an anatomical view, `axes` or `auto`); `--tf narrow` is a narrow
//! band (opacity 0.6 from 88 to 104 of the volume's value range scaled to 0..255, ramps of 4
//! on either side), `ramp` a smooth one (opacity rising linearly to 0.3 from a tenth of the
//! range to its top), `preset` the default transfer function; `--pad N` surrounds the volume
//! with N zero voxels on every side (the faces then hold no data). The backend is
//! `WGPU_BACKEND`'s (or the default adapter's). Frame times are medians of 5 timed frames
//! after one warm-up (GPU timestamps where the device has them). The last column of each row
//! says what the renderer resolved (classification, termination) at the last step.

use std::collections::HashMap;
use std::sync::Arc;

use volslice::gpu::{FormatChoice, GpuContext};
use volslice::methods::reference::{ReferenceOptions, ReferenceRenderer};
use volslice::methods::MethodConfig;
use volslice::scene::classification::ClassificationChoice;
use volslice::scene::optics::Light;
use volslice::scene::optics::Termination;
use volslice::scene::transfer::TransferFunction;
use volslice::scene::volume::{ScalarData, Volume};
use volslice::{Camera, FrameSpec, Method, Scene, View};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

struct Args {
    volume: Option<String>,
    phantom: Option<String>,
    size: u32,
    views: Vec<(View, f64, f64)>,
    steps: Vec<f64>,
    half: bool,
    reference_step: Option<f64>,
    formats: Vec<FormatChoice>,
    methods: Vec<Method>,
    per_pass: Option<u32>,
    termination: Option<String>,
    classification: Option<String>,
    tf: String,
    pad: u32,
    shading: bool,
}

fn list<T: std::str::FromStr>(s: &str) -> Res<Vec<T>>
where
    T::Err: std::error::Error + 'static,
{
    Ok(s.split(',').map(str::parse).collect::<Result<_, _>>()?)
}

fn parse() -> Res<Args> {
    let mut args = std::env::args().skip(1);
    let mut a = Args {
        volume: None,
        phantom: None,
        size: 128,
        views: vec![(View::Auto, 33.0, 12.0)],
        steps: vec![1.0, 0.5, 0.25, 0.1],
        half: false,
        reference_step: None,
        formats: vec![FormatChoice::Auto],
        methods: vec![Method::AxisAligned, Method::ViewAligned, Method::Raycast],
        per_pass: None,
        termination: None,
        classification: None,
        tf: "preset".into(),
        pad: 0,
        shading: false,
    };
    while let Some(flag) = args.next() {
        let mut val = || args.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--size" => a.size = val()?.parse()?,
            "--phantom" => a.phantom = Some(val()?),
            "--views" => {
                a.views = val()?
                    .split(',')
                    .map(|item| -> Res<(View, f64, f64)> {
                        let (view, angles) = item
                            .split_once(':')
                            .ok_or_else(|| format!("{item:?}: expected VIEW:AZ/EL"))?;
                        let (az, el) = angles
                            .split_once('/')
                            .ok_or_else(|| format!("{item:?}: expected VIEW:AZ/EL"))?;
                        Ok((view.parse()?, az.parse()?, el.parse()?))
                    })
                    .collect::<Res<_>>()?
            }
            "--steps" => a.steps = list(&val()?)?,
            "--reference" => match val()?.as_str() {
                "half" => a.half = true,
                "finest" => a.half = false,
                step => {
                    a.reference_step = Some(step.parse().map_err(|_| {
                        format!("--reference {step}: finest, half or a step in voxels")
                    })?)
                }
            },
            "--formats" => a.formats = list(&val()?)?,
            "--methods" => a.methods = list(&val()?)?,
            "--slices-per-pass" => a.per_pass = Some(val()?.parse()?),
            "--early-termination" => a.termination = Some(val()?),
            "--classification" => a.classification = Some(val()?),
            "--tf" => a.tf = val()?,
            "--pad" => a.pad = val()?.parse()?,
            "--shading" => a.shading = true,
            _ if !flag.starts_with("--") => a.volume = Some(flag),
            _ => return Err(format!("unknown option {flag}").into()),
        }
    }
    Ok(a)
}

/// `v` surrounded by `n` voxels of its minimum on every side.
fn padded(v: &Volume, n: u32) -> Res<Volume> {
    if n == 0 {
        return Ok(v.clone());
    }
    let [x, y, z] = v.dims();
    let d = [x + 2 * n, y + 2 * n, z + 2 * n];
    let lo = v.value_range().0;
    let mut out = vec![lo as f32; d.iter().map(|&k| k as usize).product()];
    for k in 0..z {
        for j in 0..y {
            for i in 0..x {
                let at = ((k + n) as usize * d[1] as usize + (j + n) as usize) * d[0] as usize
                    + (i + n) as usize;
                out[at] = v.voxel(i, j, k) as f32;
            }
        }
    }
    let s = v.spacing();
    let mut p = Volume::new(d, [s.x, s.y, s.z], ScalarData::F32(out))?;
    if let Some(o) = v.orientation() {
        p = p.with_orientation(*o);
    }
    Ok(p)
}

/// The narrow band: opacity 0.6 over 88..104 of the value range scaled to 0..255.
fn narrow_band(v: &Volume) -> Res<TransferFunction> {
    let (lo, hi) = v.value_range();
    let at = |x: f64| lo + (hi - lo) * x / 255.0;
    let json = format!(
        r#"{{"points": [[{}, 1,0.8,0.6, 0], [{}, 1,0.8,0.6, 0.6], [{}, 1,0.9,0.8, 0.6], [{}, 1,0.9,0.8, 0]]}}"#,
        at(84.0),
        at(88.0),
        at(104.0),
        at(108.0)
    );
    Ok(TransferFunction::from_json(&json)?)
}

fn main() -> Res<()> {
    let a = parse()?;
    let v = if let Some(name) = &a.phantom {
        let p: volslice::scene::phantom::Phantom = name.parse()?;
        p.volume(96)?
    } else {
        let path = a.volume.clone().unwrap_or_else(|| {
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../shared/data/KmeansTest_T1UCharRaw.nii.gz"
            )
            .into()
        });
        volslice::io::read_volume(&path)?
    };
    let v = padded(&v, a.pad)?;
    let tf = match a.tf.as_str() {
        "preset" => match &a.phantom {
            Some(name) => name
                .parse::<volslice::scene::phantom::Phantom>()?
                .transfer_function(),
            None => volslice::scene::transfer::presets::for_volume(&v),
        },
        "narrow" => narrow_band(&v)?,
        "ramp" => {
            let (lo, hi) = v.value_range();
            TransferFunction::ramp(lo + 0.1 * (hi - lo), hi, 0.3)?
        }
        file => TransferFunction::from_json_file(file)?,
    };
    let vox = v.spacing().min_element();
    let v = Arc::new(v);
    let light = a.shading.then(Light::default);
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let source = a
        .phantom
        .clone()
        .or(a.volume.clone())
        .unwrap_or("KmeansTest_T1UCharRaw.nii.gz".into());
    let finest = a
        .reference_step
        .unwrap_or_else(|| a.steps.iter().copied().fold(f64::INFINITY, f64::min));
    let spec = |vx: f64| FrameSpec::new(a.size, a.size).with_sample_distance(vx * vox);
    // The reference classifies as the methods do where that is asked for explicitly; auto and
    // post are measured against the post-classified reference (the exact integral either way
    // at a fine enough step).
    let reference_options = ReferenceOptions::default();
    for &(view, az, el) in &a.views {
        let scene = Scene::new(v.clone(), tf.clone())
            .with_camera(Camera::orbit(az, el).with_view(view))
            .with_light(light);
        let mut references = HashMap::new();
        let mut reference_at = |step: f64| -> Res<volslice::image::Image> {
            let key = step.to_bits();
            if let Some(img) = references.get(&key) {
                return Ok(Clone::clone(img));
            }
            let t0 = std::time::Instant::now();
            let img = ReferenceRenderer::with_options(reference_options)?
                .render_image(&scene, &spec(step))?;
            eprintln!(
                "reference at {step} voxel: {:.1} s",
                t0.elapsed().as_secs_f64()
            );
            references.insert(key, img.clone());
            Ok(img)
        };
        println!(
            "{source} (pad {}), {}x{}, view {view} azimuth {az} elevation {el}, tf {}{}; PSNR (dB, premultiplied RGBA) against the f64 reference at {}; median ms",
            a.pad,
            a.size,
            a.size,
            a.tf,
            if a.shading { ", shading" } else { "" },
            if a.half {
                "half of each step".to_string()
            } else {
                format!("{finest} voxel")
            }
        );
        let head: Vec<String> = a.steps.iter().map(|s| format!("{s} vox")).collect();
        println!("| method | format | {} | resolved |", head.join(" | "));
        println!("|---|---|{}---|", "---:|".repeat(a.steps.len()));
        for &m in &a.methods {
            for &f in &a.formats {
                let mut config = MethodConfig::default_for(m)
                    .with_format(f)
                    .with_slices_per_pass(a.per_pass);
                if let Some(t) = &a.termination {
                    config = config.with_early_termination(t.parse::<Termination>()?);
                }
                if let Some(c) = &a.classification {
                    config = config.with_classification(c.parse::<ClassificationChoice>()?);
                }
                let mut r = config.renderer(Some(&ctx))?;
                let mut cells = Vec::new();
                let mut label = String::new();
                let mut resolved = String::new();
                for &s in &a.steps {
                    let reference = reference_at(if a.half { s / 2.0 } else { finest })?;
                    r.render(&scene, &spec(s))?;
                    let mut times = Vec::new();
                    let mut last = None;
                    for _ in 0..5 {
                        let fr = r.render(&scene, &spec(s))?;
                        times.push(fr.stats.timing.best().as_secs_f64() * 1e3);
                        last = Some(fr);
                    }
                    let fr = last.expect("five frames");
                    times.sort_by(f64::total_cmp);
                    label = fr.stats.format_label();
                    resolved = fr.stats.resolved_summary();
                    let p =
                        volslice::measure::metrics::compare_all(&fr.image, &reference)?.psnr_rgba();
                    // Where the classification is chosen, which one each step got.
                    let chosen = match (&a.classification, fr.stats.classification) {
                        (Some(c), Some(d)) if c == "auto" => format!(" {}", d.chosen.name()),
                        _ => String::new(),
                    };
                    cells.push(format!("{p:.1} ({:.1} ms){chosen}", times[2]));
                }
                println!(
                    "| {} | {} ({}) | {} | {resolved} |",
                    m.name(),
                    label,
                    f.name(),
                    cells.join(" | ")
                );
            }
        }
    }
    Ok(())
}
