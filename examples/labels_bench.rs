//! Label-map rendering timed against scalar rendering of the same volume, on every GPU method
//! at its defaults: a synthetic segmentation `n^3` (u8: 12 labelled balls in a background of
//! 0), drawn once as a label map (each sample the winning label of its 8 voxels, read one by
//! one) and once as a scalar volume (one trilinear fetch per sample) with the same categorical
//! transfer function, and once as the scalar volume with the label map as its overlay
//! (`Scene::with_overlay`: the overlay's winning label sampled at every sample as well).
//!
//! ```text
//! cargo run --release --example labels_bench -- [--n 128] [--size 256] [--frames 7]
//! ```
//! Prints, per method, the median GPU time (wall time where the adapter has no timestamps) of
//! `--frames` frames after a warm-up, and the ratio.

mod common;
use common::num;

use volslice::scene::labels::{LabelTable, VolumeKind};
use volslice::{Camera, FrameSpec, Renderer, ScalarData, Scene, Volume};

/// 12 balls on a ring and one in the middle, labels 1 ..= 13, in a background of 0.
fn segmentation(n: u32) -> Volume {
    let nf = f64::from(n);
    let centres: Vec<([f64; 3], f64)> = (0..12)
        .map(|i| {
            let a = f64::from(i) * std::f64::consts::TAU / 12.0;
            ([0.5 + 0.3 * a.cos(), 0.5 + 0.3 * a.sin(), 0.5], 0.12)
        })
        .chain([([0.5, 0.5, 0.5], 0.2)])
        .collect();
    let mut data = vec![0u8; (n as usize).pow(3)];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = [i, j, k].map(|x| (f64::from(x) + 0.5) / nf);
                for (l, (c, r)) in centres.iter().enumerate() {
                    let d2: f64 = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum();
                    if d2 < r * r {
                        data[(i + n * (j + n * k)) as usize] = l as u8 + 1;
                    }
                }
            }
        }
    }
    Volume::new([n; 3], [1.0; 3], ScalarData::U8(data)).expect("a valid volume")
}

/// A renderer of the named GPU method at its defaults.
fn renderer(ctx: &volslice::gpu::GpuContext, name: &str) -> anyhow::Result<Box<dyn Renderer>> {
    let method: volslice::Method = name.parse()?;
    Ok(volslice::methods::MethodConfig::default_for(method).renderer(Some(ctx))?)
}

fn main() -> anyhow::Result<()> {
    let n = num("--n", 128);
    let size = num("--size", 256);
    let frames = num("--frames", 7).max(1);
    let scalar = segmentation(n);
    let tf = LabelTable::default_for(&scalar)?.transfer_function()?;
    let labels = scalar.clone().with_kind(VolumeKind::Labels)?;
    let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
    println!("adapter: {}", ctx.describe());
    println!(
        "segmentation {n}^3 (13 labels), {size}x{size}, median of {frames} frames after a warm-up"
    );
    let spec = FrameSpec::new(size, size);
    let overlay =
        volslice::scene::overlay::Overlay::new(labels.clone(), LabelTable::default_for(&scalar)?)?;
    for name in ["raycast", "axis", "view"] {
        let mut medians = Vec::new();
        for (v, o) in [(&scalar, None), (&labels, None), (&scalar, Some(&overlay))] {
            let scene = Scene::new(v.clone(), tf.clone())
                .with_overlay(o.cloned())
                .with_camera(Camera::orbit(30.0, 20.0));
            let mut r = renderer(&ctx, name)?;
            r.render(&scene, &spec)?;
            let mut times: Vec<f64> = (0..frames)
                .map(|_| {
                    r.render(&scene, &spec)
                        .map(|f| f.stats.timing.best().as_secs_f64() * 1e3)
                })
                .collect::<volslice::Result<_>>()?;
            times.sort_by(f64::total_cmp);
            medians.push(times[times.len() / 2]);
        }
        println!(
            "{name:<8} scalar {:8.2} ms, labels {:8.2} ms: {:.2}x the scalar time; scalar with \
             the overlay {:8.2} ms: {:.2}x",
            medians[0],
            medians[1],
            medians[1] / medians[0],
            medians[2],
            medians[2] / medians[0]
        );
    }
    Ok(())
}
