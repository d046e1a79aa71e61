//! The fragment-cost ladder ([`volslice::measure::ladder`]): what each piece of a slice fragment costs
//! on this device, as a fraction of the fill-rate baseline (constant colour, blended "over").
//!
//! ```text
//! cargo run --release --example fragment_cost             # 512x512, 256 slices, 256^3
//! cargo run --release --example fragment_cost -- --smoke  # tiny, to keep it from rotting
//! ```
//!
//! Honours `WGPU_BACKEND`. GPU time from timestamp queries (wall time where there are none);
//! one warm-up frame, then the median of the timed frames.

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::measure::ladder::FragmentLadder;

fn main() -> anyhow::Result<()> {
    let smoke = std::env::args().any(|a| a == "--smoke");
    let (n, size, slices, frames) = if smoke {
        (16, 64, 16, 1)
    } else {
        (256, 512, 256, 5)
    };
    let ctx = GpuContext::new(&Default::default())?;
    println!("{}", ctx.describe());
    let mut ladder = FragmentLadder::new(&ctx, n)?;
    println!(
        "{size}x{size}, {slices} full-screen slices, volume {n}^3 {:?}, median of {frames} frames",
        ladder.volume_format()
    );
    for format in [TargetFormat::Rgba16Float, TargetFormat::Rgba8Unorm] {
        for r in ladder.measure(format, size, size, slices, 1, frames)? {
            println!(
                "{:<12} {:<26} {:8.1} ms{} {:8.1} Msamples/s {:6.1}%  {}",
                format.name(),
                r.entry,
                r.time.as_secs_f64() * 1e3,
                if r.gpu_timed { "" } else { " (wall)" },
                r.samples_per_s / 1e6,
                100.0 * r.ratio,
                r.what
            );
        }
    }
    Ok(())
}
