//! The ray caster's rendering modes, timed with and without their skipping, on a sparse
//! volume: vessel-like tubes (12 random segments, 1.5 voxels thick, 0.4% of the voxels) in an
//! otherwise empty `n^3` u8 volume, the case maximum intensity projection is made for
//! (angiography, fluorescence). A maximum projection leaps every brick whose value bound
//! cannot raise what the ray holds (all the empty ones from the first sample on), an
//! isosurface every brick whose range holds no surface value; the images must be identical.
//!
//! ```text
//! cargo run --release --example modes_bench -- [--n 128] [--size 256] [--frames 7]
//! ```
//! Prints, per mode, the median GPU time (wall time where the adapter has no timestamps) of
//! `--frames` frames after a warm-up, with skipping on and off, and their ratio.

mod common;
use common::num;

use std::sync::Arc;

use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::scene::mode::{Isosurface, RenderMode};
use volslice::scene::volume::ScalarData;
use volslice::{Camera, FrameSpec, Renderer, Scene, TransferFunction, Volume};

/// A small deterministic generator (xorshift), so that every run draws the same tubes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn vessels(n: u32) -> Volume {
    let nf = f64::from(n);
    let mut data = vec![0u8; (n as usize).pow(3)];
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for _ in 0..12 {
        let mut point = || [0; 3].map(|_: i32| (0.08 + 0.84 * rng.next()) * nf);
        let (p, q) = (point(), point());
        let value = 120 + (rng.next() * 135.0) as u8;
        let len = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f64>().sqrt();
        let steps = (2.0 * len) as u32 + 1;
        for i in 0..=steps {
            let s = f64::from(i) / f64::from(steps);
            let c = [0, 1, 2].map(|a| p[a] + (q[a] - p[a]) * s);
            for dz in -2i32..=2 {
                for dy in -2i32..=2 {
                    for dx in -2i32..=2 {
                        if dx * dx + dy * dy + dz * dz > 2 {
                            continue;
                        }
                        let v = [dx, dy, dz];
                        let idx: Option<Vec<u32>> = (0..3)
                            .map(|a| {
                                let x = c[a] as i32 + v[a];
                                (0..n as i32).contains(&x).then_some(x as u32)
                            })
                            .collect();
                        if let Some(i) = idx {
                            data[(i[0] + n * (i[1] + n * i[2])) as usize] = value;
                        }
                    }
                }
            }
        }
    }
    Volume::new([n; 3], [1.0; 3], ScalarData::U8(data)).expect("a valid volume")
}

fn main() -> anyhow::Result<()> {
    let n = num("--n", 128);
    let size = num("--size", 256);
    let frames = num("--frames", 7).max(1);
    let volume = Arc::new(vessels(n));
    let tf = TransferFunction::ramp(0.0, 255.0, 1.0)?;
    let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
    println!("adapter: {}", ctx.describe());
    println!("{n}^3 vessels, {size}x{size}, median of {frames} frames after a warm-up");
    let spec = FrameSpec::new(size, size);
    let modes = [
        RenderMode::Maximum,
        RenderMode::Isosurface(Isosurface::new(&[100.0])?),
        RenderMode::Composite,
    ];
    for mode in modes {
        let scene = Scene::new(volume.clone(), tf.clone())
            .with_camera(Camera::orbit(30.0, 20.0))
            .with_mode(mode.clone());
        let mut medians = Vec::new();
        let mut images = Vec::new();
        for skipping in [true, false] {
            let options = RaycastOptions {
                empty_space_skipping: skipping,
                ..RaycastOptions::default()
            };
            let mut r = RaycastRenderer::new(&ctx, options)?;
            r.render(&scene, &spec)?;
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..frames {
                let f = r.render(&scene, &spec)?;
                times.push(f.stats.timing.best().as_secs_f64() * 1e3);
                last = Some(f.image);
            }
            times.sort_by(f64::total_cmp);
            medians.push(times[times.len() / 2]);
            images.extend(last);
        }
        let same = images[0].pixels() == images[1].pixels();
        println!(
            "{:<10} skipping on {:7.2} ms, off {:7.2} ms: {:.2}x faster; images {}",
            mode.name(),
            medians[0],
            medians[1],
            medians[1] / medians[0],
            if same { "identical" } else { "DIFFER" }
        );
        if !same {
            anyhow::bail!("skipping changed the {} image", mode.name());
        }
    }
    Ok(())
}
