//! Bricking at scale: a 1024^3 u8 raw volume (1 GiB; written here to the temporary folder,
//! not committed) rendered by the ray caster and view-aligned slicing under a GPU memory
//! budget (512 MiB by default), with the frame times of the streamed, budgeted and resident
//! cases and the peak RSS of the process after each (Mesa's CPU drivers keep "GPU" memory in
//! the process, so RSS counts textures too).
//!
//! Two transfer functions over the same volume (a few balls in an otherwise empty volume, a
//! sparse scene like most segmentations): *sparse*, transparent at 0, so the empty bricks are
//! neither uploaded nor drawn and the visible ones fit the budget (view-aligned slicing in its
//! atlas); *dense*, faintly visible at 0, so every brick is in use and both methods stream
//! 5.8 GB of r32float bricks (with their aprons) through the budget each frame, brick by brick.
//!
//! ```text
//! cargo run --release --example bricking_bench -- [--n 1024] [--budget-mib 512] [--frames 2] [--size 512] [--resident]
//! ```
//! `--resident` also renders the dense scene with every brick held (the ray caster as one
//! texture, which lavapipe cannot allocate at 4 GiB, and as the budget's bricks without a
//! budget; view-aligned slicing under a budget that holds the bricks but not their atlas:
//! 5.8 GiB more RSS on these drivers), last, after the peak RSS of the budgeted cases is
//! recorded; `--resident-only` skips the budgeted cases.

mod common;
use common::{flag, num};

use std::io::Write;
use std::sync::Arc;
use std::time::Instant;

use volslice::gpu::bricks::Bricking;
use volslice::gpu::{GpuContext, Offscreen};
use volslice::io::Endian;
use volslice::methods::raycast::{RaycastOptions, Raycaster};
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedSlicer};
use volslice::scene::transfer::ControlPoint;
use volslice::{Camera, FrameSpec, Renderer, ScalarType, Scene, TransferFunction};

/// `VmRSS` and `VmHWM` of this process in MiB.
fn rss_mib() -> (f64, f64) {
    let field = |key: &str| {
        volslice::io::proc_kb_bytes("/proc/self/status", key)
            .map_or(f64::NAN, |b| b as f64 / (1u64 << 20) as f64)
    };
    (field("VmRSS"), field("VmHWM"))
}

/// Writes the volume slice by slice (no full copy in memory): zero, with balls of value 200
/// at a few places and a 255 core in each.
fn write_volume(path: &std::path::Path, n: usize) -> std::io::Result<()> {
    let balls = [
        (0.3, 0.3, 0.3, 0.08),
        (0.7, 0.4, 0.6, 0.1),
        (0.45, 0.75, 0.4, 0.06),
    ];
    let mut out = std::io::BufWriter::with_capacity(1 << 22, std::fs::File::create(path)?);
    let mut slice = vec![0u8; n * n];
    for z in 0..n {
        slice.fill(0);
        for &(cx, cy, cz, r) in &balls {
            let (cx, cy, cz, r) = (cx * n as f64, cy * n as f64, cz * n as f64, r * n as f64);
            let dz = z as f64 - cz;
            if dz.abs() > r {
                continue;
            }
            let rz = (r * r - dz * dz).sqrt();
            let (y0, y1) = ((cy - rz).max(0.0) as usize, ((cy + rz) as usize).min(n - 1));
            for y in y0..=y1 {
                let dy = y as f64 - cy;
                let rr = rz * rz - dy * dy;
                if rr < 0.0 {
                    continue;
                }
                let rx = rr.sqrt();
                let (x0, x1) = ((cx - rx).max(0.0) as usize, ((cx + rx) as usize).min(n - 1));
                let core = 0.5 * r;
                for x in x0..=x1 {
                    let d2 = (x as f64 - cx).powi(2) + dy * dy + dz * dz;
                    slice[y * n + x] = if d2 < core * core { 255 } else { 200 };
                }
            }
        }
        out.write_all(&slice)?;
    }
    out.flush()
}

fn tf(dense: bool) -> TransferFunction {
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    let floor = if dense { 0.002 } else { 0.0 };
    TransferFunction::new(
        vec![
            p(0.0, [0.3, 0.4, 0.6], floor),
            p(150.0, [0.8, 0.5, 0.3], floor),
            p(200.0, [0.9, 0.6, 0.4], 0.02),
            p(255.0, [1.0, 0.9, 0.8], 0.2),
        ],
        Some(1.0),
    )
    .expect("a valid transfer function")
}

/// Renders `frames` frames (after one warm-up) and prints the median wall time of `render`
/// (every submission a frame makes, streaming included) and what it reports.
fn run<R: Renderer>(label: &str, r: &mut R, scene: &Scene, spec: &FrameSpec, frames: u64) {
    let mut walls = Vec::new();
    let mut last = None;
    for i in 0..=frames {
        let t0 = Instant::now();
        match r.render(scene, spec) {
            Ok(f) => {
                if i > 0 {
                    walls.push(t0.elapsed().as_secs_f64() * 1e3);
                }
                last = Some(f);
            }
            Err(e) => {
                println!("{label}: refused: {e}");
                return;
            }
        }
    }
    walls.sort_by(f64::total_cmp);
    let f = last.expect("at least one frame");
    let (rss, hwm) = rss_mib();
    println!(
        "{label}: median {:.0} ms per frame ({} frames: {:?} ms), {} bricks, GPU memory {:.0} MiB; RSS {rss:.0} MiB, peak {hwm:.0} MiB",
        walls[walls.len() / 2],
        walls.len(),
        walls.iter().map(|w| w.round()).collect::<Vec<_>>(),
        f.stats.bricks.unwrap_or(1),
        f.stats.gpu_memory_bytes as f64 / (1u64 << 20) as f64,
    );
}

/// A method under test: the ray caster or view-aligned slicing.
#[derive(Clone, Copy)]
enum Method {
    Raycast,
    ViewAligned,
}

/// Builds `method` with `bricking`, runs it ([`run`]) and prints what streaming did.
fn bench(
    ctx: &GpuContext,
    method: Method,
    bricking: Bricking,
    label: &str,
    scene: &Scene,
    (spec, frames): (&FrameSpec, u64),
) -> volslice::Result<()> {
    match method {
        Method::Raycast => {
            let options = RaycastOptions {
                bricking,
                ..RaycastOptions::default()
            };
            let mut r = Offscreen::<Raycaster>::new(ctx, options)?;
            run(label, &mut r, scene, spec, frames);
            println!("  streaming: {:?}", r.renderer().stream_stats());
        }
        Method::ViewAligned => {
            let options = ViewAlignedOptions {
                bricking,
                ..ViewAlignedOptions::default()
            };
            let mut r = Offscreen::<ViewAlignedSlicer>::new(ctx, options)?;
            run(label, &mut r, scene, spec, frames);
            println!("  streaming: {:?}", r.renderer().stream_stats());
        }
    }
    Ok(())
}

fn main() -> volslice::Result<()> {
    let n = num("--n", 1024) as usize;
    let budget = num("--budget-mib", 512) << 20;
    let frames = num("--frames", 2);
    let size = num("--size", 512) as u32;
    let resident = flag("--resident");
    let path = std::env::temp_dir().join(format!("volslice_bricking_bench_{n}.raw"));
    if std::fs::metadata(&path).map(|m| m.len()).ok() != Some((n * n * n) as u64) {
        let t0 = Instant::now();
        write_volume(&path, n).map_err(|e| volslice::Error::Io {
            path: path.clone(),
            error: e,
        })?;
        println!(
            "wrote {} ({n}^3 u8) in {:.1} s",
            path.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    let t0 = Instant::now();
    let dims = [n as u32; 3];
    let volume = volslice::io::read_raw(&path, dims, ScalarType::U8, [1.0; 3], Endian::Little)?;
    let (rss, hwm) = rss_mib();
    println!(
        "read {n}^3 u8 in {:.1} s; RSS {rss:.0} MiB, peak {hwm:.0} MiB",
        t0.elapsed().as_secs_f64()
    );
    let volume = Arc::new(volume);
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let spec = FrameSpec::new(size, size);
    let camera = Camera::orbit(30.0, 20.0);
    let bricking = Bricking {
        brick_size: None,
        memory_budget: Some(budget),
    };
    let budgeted = !flag("--resident-only");
    for (name, dense) in [("sparse", false), ("dense", true)]
        .into_iter()
        .filter(|_| budgeted)
    {
        let scene = Scene::new(volume.clone(), tf(dense)).with_camera(camera);
        let mib = budget >> 20;
        bench(
            &ctx,
            Method::Raycast,
            bricking,
            &format!("{name}: ray caster, budget {mib} MiB"),
            &scene,
            (&spec, frames),
        )?;
        bench(
            &ctx,
            Method::ViewAligned,
            bricking,
            &format!("{name}: view-aligned, budget {mib} MiB"),
            &scene,
            (&spec, frames),
        )?;
    }
    if resident {
        let scene = Scene::new(volume.clone(), tf(true)).with_camera(camera);
        // One 4 GiB r32float texture is more than lavapipe allocates at once: the same bricks
        // as under the budget, all held.
        for (label, bricking) in [
            (
                "dense: ray caster, one texture (no budget)",
                Bricking::default(),
            ),
            (
                "dense: ray caster, the budget's bricks all resident (no budget)",
                Bricking {
                    brick_size: Some(124),
                    memory_budget: None,
                },
            ),
        ] {
            bench(
                &ctx,
                Method::Raycast,
                bricking,
                label,
                &scene,
                (&spec, frames),
            )?;
        }
        // View-aligned slicing with room for every brick but not for their 8 GiB atlas: brick
        // by brick, all resident.
        bench(
            &ctx,
            Method::ViewAligned,
            Bricking {
                brick_size: Some(124),
                memory_budget: Some(6000 << 20),
            },
            "dense: view-aligned, every brick resident (budget 6000 MiB)",
            &scene,
            (&spec, frames),
        )?;
    }
    Ok(())
}
