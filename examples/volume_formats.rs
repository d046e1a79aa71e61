//! What each GPU volume format costs and buys: for the u8 CT phantom (`Phantom::Ct.volume_u8`,
//! every format holds it, the integer ones exactly), each GPU method with each format the
//! device filters: GPU memory after the frames against the data's bytes and against
//! [`volslice::gpu::estimate_bytes`], the image error against the f64 CPU reference (RMSE and
//! max over RGB), and the median frame time. The device's format probe comes first.
//!
//! ```text
//! WGPU_BACKEND=vulkan cargo run --release --example volume_formats            # 256^3, 256x256
//! WGPU_BACKEND=gl cargo run --release --example volume_formats -- --n 64 --size 96
//! ```
//!
//! Options: `--n N` (phantom voxels per side, default 256), `--size N` (image N x N, default
//! 256), `--reps N` (timed frames after a warm-up, default 5). Ray casting runs without early
//! termination (as in `volslice compare`), the slicers with their defaults.

use anyhow::{Context, Result};
use volslice::gpu::{ContextOptions, GpuContext, VolumeFormat, FILTER_TOLERANCE};
use volslice::measure::compare::{self, Config, Entry};
use volslice::methods::axis_aligned::AxisAlignedOptions;
use volslice::methods::estimate_bytes;
use volslice::methods::raycast::RaycastOptions;
use volslice::methods::view_aligned::ViewAlignedOptions;
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{FrameSpec, Method, Scene};

fn main() -> Result<()> {
    let (mut n, mut size, mut reps) = (256u32, 256u32, 5usize);
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--n" => n = value("--n")?.parse()?,
            "--size" => size = value("--size")?.parse()?,
            "--reps" => reps = value("--reps")?.parse()?,
            other => anyhow::bail!("unknown option {other}; use --n, --size, --reps"),
        }
    }
    let ctx = GpuContext::new(&ContextOptions::default())?;
    println!("{}", ctx.describe());
    println!("probe (error in units of the texture's range; tolerance {FILTER_TOLERANCE:.2e}):");
    for p in ctx.format_probes() {
        println!(
            "  {:<9} max {:.2e} rms {:.2e}",
            p.format.wgpu_name(),
            p.max_error,
            p.rms_error
        );
    }
    let volume = std::sync::Arc::new(Phantom::Ct.volume_u8(n)?);
    let scene = Scene::new(volume.clone(), Phantom::Ct.transfer_function_u8(n)?);
    let data = volume.data_bytes();
    println!(
        "u8 CT phantom {n}^3 ({:.1} MiB of data), {size}x{size}; auto picks {}",
        data as f64 / 1048576.0,
        VolumeFormat::best(&ctx, &volume).wgpu_name()
    );
    let mut entries = vec![Entry::new(
        "reference",
        MethodConfig::Reference(Default::default()),
    )];
    for f in VolumeFormat::ALL {
        if f.check(&ctx).is_err() || f.check_data(&volume).is_err() {
            continue;
        }
        let vf = Some(f);
        for config in [
            MethodConfig::Raycast(RaycastOptions {
                early_termination: volslice::scene::optics::Termination::Off,
                volume_format: vf,
                ..RaycastOptions::default()
            }),
            MethodConfig::ViewAligned(ViewAlignedOptions {
                volume_format: vf,
                ..ViewAlignedOptions::default()
            }),
            MethodConfig::AxisAligned(AxisAlignedOptions {
                volume_format: vf,
                ..AxisAlignedOptions::default()
            }),
        ] {
            entries.push(Entry::new(f.wgpu_name(), config));
        }
    }
    let config = Config {
        spec: FrameSpec::new(size, size),
        reference_sample_distance: None,
        repeats: reps,
    };
    let out = compare::run(&scene, Some(&ctx), &entries, &config, &mut |l| {
        eprintln!("{l}")
    })?;
    println!(
        "{:<13} {:<9} {:>9} {:>7} {:>9} {:>10} {:>9} {:>9}",
        "method", "format", "GPU MiB", "x data", "estimate", "rmse rgb", "max rgb", "ms"
    );
    for r in out.rows.iter().filter(|r| r.method != Method::Reference) {
        let f = VolumeFormat::ALL
            .into_iter()
            .find(|f| f.wgpu_name() == r.label)
            .context("a row's format")?;
        let e = estimate_bytes(volume.dims(), f, r.method);
        println!(
            "{:<13} {:<9} {:>9.2} {:>7.3} {:>9.2} {:>10.2e} {:>9.2e} {:>9.1}{}",
            r.method.name(),
            r.label,
            r.gpu_memory_bytes as f64 / 1048576.0,
            r.gpu_memory_bytes as f64 / data as f64,
            e.total() as f64 / 1048576.0,
            r.metrics.rmse_color,
            r.metrics.max_abs_color,
            r.median_time.as_secs_f64() * 1e3,
            if r.gpu_timed { "" } else { " (wall)" }
        );
    }
    Ok(())
}
