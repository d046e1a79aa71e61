//! Convergence of every GPU method against the f64 reference as the sample distance shrinks,
//! for each framebuffer format: the table of the precision-by-default issue.
//!
//! ```sh
//! cargo run --release --example convergence -- [VOLUME] [--size N] [--azimuth A] [--elevation E]
//!     [--steps 1,0.5,0.25,0.1] [--formats auto,rgba16float] [--methods axis,view,raycast]
//!     [--slices-per-pass K]
//! ```
//!
//! Without VOLUME it uses `../shared/data/KmeansTest_T1UCharRaw.nii.gz` with the `mri`
//! preset. Steps are in voxels (multiples of the smallest spacing). PSNR is over premultiplied
//! RGBA (`Metrics::psnr_rgba`) against the reference at the finest step; the backend is
//! `WGPU_BACKEND`'s (or the default adapter's). Frame times are medians of 5 timed frames
//! after one warm-up (GPU timestamps where the device has them).

use std::sync::Arc;

use volslice::gpu::{FormatChoice, GpuContext};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::MethodConfig;
use volslice::{Camera, FrameSpec, Method, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut volume = None;
    let mut size = 128u32;
    let (mut az, mut el) = (33.0, 12.0);
    let mut steps = vec![1.0, 0.5, 0.25, 0.1];
    let mut formats = vec![FormatChoice::Auto];
    let mut methods = vec![Method::AxisAligned, Method::ViewAligned, Method::Raycast];
    let mut per_pass = None;
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--size" => size = val()?.parse()?,
            "--azimuth" => az = val()?.parse()?,
            "--elevation" => el = val()?.parse()?,
            "--steps" => {
                steps = val()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--formats" => {
                formats = val()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--methods" => {
                methods = val()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            "--slices-per-pass" => per_pass = Some(val()?.parse()?),
            _ if !a.starts_with("--") => volume = Some(a),
            _ => return Err(format!("unknown option {a}").into()),
        }
    }
    let path = volume.unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../shared/data/KmeansTest_T1UCharRaw.nii.gz"
        )
        .into()
    });
    let v = volslice::io::read_volume(&path)?;
    let tf = volslice::scene::transfer::presets::for_volume(&v);
    let vox = v.spacing().min_element();
    let scene = Scene::new(Arc::new(v), tf).with_camera(Camera::orbit(az, el));
    let finest = steps.iter().copied().fold(f64::INFINITY, f64::min);
    let spec = |vx: f64| FrameSpec::new(size, size).with_sample_distance(vx * vox);
    let t0 = std::time::Instant::now();
    let reference = ReferenceRenderer::new().render_image(&scene, &spec(finest))?;
    eprintln!(
        "reference at {finest} voxel: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    println!("{path}, {size}x{size}, azimuth {az}, elevation {el}; PSNR (dB, premultiplied RGBA) against the f64 reference at {finest} voxel; median ms");
    let head: Vec<String> = steps.iter().map(|s| format!("{s} vox")).collect();
    println!("| method | format | {} |", head.join(" | "));
    println!("|---|---|{}", "---:|".repeat(steps.len()));
    for &m in &methods {
        for &f in &formats {
            let mut r = MethodConfig::default_for(m)
                .with_format(f)
                .with_slices_per_pass(per_pass)
                .renderer(Some(&ctx))?;
            let mut cells = Vec::new();
            let mut label = String::new();
            for &s in &steps {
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
                let p = volslice::measure::metrics::compare_all(&fr.image, &reference)?.psnr_rgba();
                cells.push(format!("{p:.1} ({:.1} ms)", times[2]));
            }
            println!(
                "| {} | {} ({}) | {} |",
                m.name(),
                label,
                f.name(),
                cells.join(" | ")
            );
        }
    }
    Ok(())
}
