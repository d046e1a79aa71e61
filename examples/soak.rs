//! Soak: many small frames through the library's public API, alternating methods, framebuffer
//! formats, volumes, transfer functions, cameras and shading, watching the GPU memory the
//! renderers report and the process's resident memory. A benchmark, not a test.
//!
//! ```text
//! cargo run --release --example soak                      # 10000 frames at 32x32
//! WGPU_BACKEND=gl cargo run --release --example soak -- --frames 2000
//! ```
//!
//! Options: `--frames N` (default 10000, a multiple of the 500-frame cycle), `--size N`
//! (default 32). The frames follow a cycle of 500 that visits every combination the soak
//! uses (the three GPU methods at each of `auto` (rgba32float), `rgba16float` and
//! `rgba8unorm`, four volumes, three transfer functions, orbiting orthographic and
//! perspective cameras, shading on and off, two image sizes; the f64 CPU reference every 50th
//! frame); every 25 frames one more renderer is created, used for three frames and dropped (so
//! creation and teardown are soaked too: 400 of them in 10000 frames). Nine long-lived renderers keep their caches (volume uploads, stacks, pipelines,
//! targets) across the run, as an application's would.
//!
//! Memory is sampled at the end of every cycle: the bytes the live renderers report
//! (`Renderer::gpu_memory_bytes`) and VmRSS from /proc/self/status (on Mesa's CPU drivers the
//! "GPU" memory is in the process too, so a leak of device objects shows there). The first two
//! cycles are warm-up (shader compilation, driver caches, allocator pools). Verdict: flat
//! when every sample from the one after warm-up on holds the same GPU bytes (the cycle is the
//! same every time, so the renderers hold the same resources) and the last sample's RSS is
//! within `RSS_TOLERANCE_MIB` of the one after warm-up; otherwise growing. Exits non-zero on
//! any error or on growth.

use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use volslice::gpu::{FormatChoice, TargetFormat};
use volslice::methods::{self, MethodConfig};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Light, Method, Renderer, Scene, TransferFunction, Volume};

/// Frames per cycle: samples are taken at cycle ends, so they compare like with like.
const CYCLE: u64 = 500;
/// Cycles before the reference sample.
const WARMUP_CYCLES: u64 = 2;
/// RSS growth allowed from the sample after warm-up to the last one. Measured on Mesa's
/// llvmpipe (LLVM 15) over a default run: the samples after warm-up wander within 2 MiB on
/// Vulkan (+1.6 at the end) and 0.2 MiB on GL, while one 32x32 image (16 KiB) leaked every
/// seventh frame ends at +18 MiB. A leak of about 1.5 KiB a frame, or of 32 KiB per renderer
/// created and dropped, exceeds it.
const RSS_TOLERANCE_MIB: f64 = 8.0;

const GPU_METHODS: [Method; 3] = [Method::Raycast, Method::AxisAligned, Method::ViewAligned];
const FORMATS: [FormatChoice; 3] = [
    FormatChoice::Auto,
    FormatChoice::Fixed(TargetFormat::Rgba16Float),
    FormatChoice::Fixed(TargetFormat::Rgba8Unorm),
];

fn rss_kib() -> Result<u64> {
    volslice::io::proc_kb_bytes("/proc/self/status", "VmRSS")
        .map(|b| b / 1024)
        .context("no VmRSS in /proc/self/status")
}

struct Sample {
    frame: u64,
    seconds: f64,
    gpu_bytes: u64,
    rss_kib: u64,
}

fn main() -> Result<()> {
    let mut frames = 10_000u64;
    let mut size = 32u32;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args
            .next()
            .with_context(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--frames" => frames = value.parse()?,
            "--size" => size = value.parse()?,
            _ => bail!("unknown option {flag}; use --frames N, --size N"),
        }
    }
    if frames % CYCLE != 0 || frames < (WARMUP_CYCLES + 1) * CYCLE {
        bail!(
            "--frames must be a multiple of {CYCLE}, at least {}",
            (WARMUP_CYCLES + 1) * CYCLE
        );
    }

    // Four volumes of three sample types and sizes, each with its phantom's transfer function.
    let volumes: Vec<(Arc<Volume>, TransferFunction)> = [
        (Phantom::Ct, 32, false),
        (Phantom::Sphere, 24, true),
        (Phantom::MarschnerLobb, 20, false),
        (Phantom::Slab, 16, true),
    ]
    .into_iter()
    .map(|(p, n, u8)| -> Result<_> {
        Ok(if u8 {
            (Arc::new(p.volume_u8(n)?), p.transfer_function_u8(n)?)
        } else {
            (Arc::new(p.volume(n)?), p.transfer_function())
        })
    })
    .collect::<Result<_>>()?;

    let ctx = methods::context_for(Method::Raycast)?.context("a GPU context")?;
    let info = format!("{} ({:?})", ctx.info().name, ctx.info().backend);
    let options =
        |method, format: FormatChoice| MethodConfig::default_for(method).with_format(format);
    let mut renderers: Vec<Box<dyn Renderer>> = Vec::new();
    for method in GPU_METHODS {
        for format in FORMATS {
            renderers.push(options(method, format).renderer(Some(&ctx))?);
        }
    }
    let mut reference = MethodConfig::Reference(Default::default()).renderer(None)?;
    println!("soak: {frames} frames at {size}x{size} on {info}");

    // Every seventh frame another size, so targets and readback buffers are reallocated.
    let odd = FrameSpec::new(size * 3 / 4, size + size / 4);
    let square = FrameSpec::new(size, size);
    let start = Instant::now();
    let sample = |frame: u64, renderers: &[Box<dyn Renderer>]| -> Result<Sample> {
        Ok(Sample {
            frame,
            seconds: start.elapsed().as_secs_f64(),
            gpu_bytes: renderers.iter().map(|r| r.gpu_memory_bytes()).sum(),
            rss_kib: rss_kib()?,
        })
    };
    // Index k holds the sample after k cycles (0: before the first frame).
    let mut samples = vec![sample(0, &renderers)?];
    for i in 0..frames {
        let c = i % CYCLE;
        let (volume, phantom_tf) = &volumes[(c / 9 % 4) as usize];
        let (lo, hi) = volume.value_range();
        let tf = match c / 36 % 3 {
            0 => phantom_tf.clone(),
            1 => TransferFunction::ramp(lo, hi, 0.6)?,
            // Changes every frame: the lookup table and the skip grid's classification.
            _ => TransferFunction::ramp(lo, lo + (hi - lo) * (0.3 + 0.05 * (c % 10) as f64), 0.9)?,
        };
        let mut camera = Camera::orbit((c * 37 % 360) as f64, (c * 13 % 120) as f64 - 60.0);
        if c % 4 == 3 {
            camera = camera.with_perspective(40.0);
        }
        let light = (c % 5 == 0).then(Light::default);
        let scene = Scene::new(Arc::clone(volume), tf)
            .with_camera(camera)
            .with_light(light);

        let spec = if c % 7 == 6 { odd } else { square };
        let renderer: &mut dyn Renderer = if c % 50 == 49 {
            reference.as_mut()
        } else {
            // Method fastest, format next: every method meets every format on every volume.
            renderers[(c % 3 * 3 + c / 3 % 3) as usize].as_mut()
        };
        let method = renderer.method().name();
        let frame = renderer
            .render(&scene, &spec)
            .with_context(|| format!("frame {i} ({method}, cycle step {c})"))?;
        if frame.image.width() != spec.width || frame.image.height() != spec.height {
            bail!(
                "frame {i} ({method}): image is {}x{}",
                frame.image.width(),
                frame.image.height()
            );
        }

        if c % 25 == 12 {
            // Churn: a renderer created, used for a few frames and dropped, every 25 frames
            // (20 a cycle: every method at every format, and two more).
            let k = c / 25;
            let method = GPU_METHODS[(k % 3) as usize];
            let mut r = options(method, FORMATS[(k / 3 % 3) as usize]).renderer(Some(&ctx))?;
            for _ in 0..3 {
                r.render(&scene, &spec)
                    .with_context(|| format!("frame {i}: a fresh {} renderer", method.name()))?;
            }
        }

        if c == CYCLE - 1 {
            samples.push(sample(i + 1, &renderers)?);
        }
    }

    println!(
        "{:>7} {:>8} {:>14} {:>10}",
        "frames", "wall s", "GPU bytes", "RSS MiB"
    );
    for s in &samples {
        println!(
            "{:>7} {:>8.1} {:>14} {:>10.1}{}",
            s.frame,
            s.seconds,
            s.gpu_bytes,
            s.rss_kib as f64 / 1024.0,
            if s.frame == WARMUP_CYCLES * CYCLE {
                "  <- after warm-up"
            } else {
                ""
            }
        );
    }
    let warm = WARMUP_CYCLES as usize;
    let base = &samples[warm];
    let last = samples.last().context("no samples")?;
    let rss_growth = (last.rss_kib as f64 - base.rss_kib as f64) / 1024.0;
    let peak = samples[warm..].iter().map(|s| s.rss_kib).max().unwrap_or(0) as f64 / 1024.0;
    let total = start.elapsed().as_secs_f64();
    println!(
        "soak: {frames} frames in {total:.1} s ({:.2} ms/frame); RSS {:.1} MiB at the start, \
         {:.1} after warm-up, {:.1} at the end ({rss_growth:+.1}, peak {peak:.1} after \
         warm-up); GPU bytes {} / {} / {}",
        1e3 * total / frames as f64,
        samples[0].rss_kib as f64 / 1024.0,
        base.rss_kib as f64 / 1024.0,
        last.rss_kib as f64 / 1024.0,
        samples[0].gpu_bytes,
        base.gpu_bytes,
        last.gpu_bytes
    );
    let gpu_flat = samples[warm..]
        .iter()
        .all(|s| s.gpu_bytes == base.gpu_bytes);
    if gpu_flat && rss_growth <= RSS_TOLERANCE_MIB {
        println!(
            "soak: flat (GPU bytes unchanged after warm-up, RSS within {RSS_TOLERANCE_MIB} MiB)"
        );
        Ok(())
    } else {
        bail!(
            "soak: growing (GPU bytes {} -> {}, RSS {rss_growth:+.1} MiB; tolerance \
             {RSS_TOLERANCE_MIB} MiB)",
            base.gpu_bytes,
            last.gpu_bytes
        )
    }
}
