//! Compares two images and prints the metrics as JSON: `image_diff A B [WxH] [--heat OUT.png]`
//! (`--heat`: the per-pixel error as a heat map, full scale at the largest error).
//!
//! Each image is an `.exr` (what `volslice render --out x.exr` writes: linear premultiplied
//! RGBA) or a `.f32` file of raw little-endian RGBA f32 pixels, row by row from the top, whose
//! size `WxH` is given. The browser test (web/test/browser_test.mjs) compares the page's
//! read-back frames with the command line's this way.
//!
//! `cargo run --release --example image_diff -- native.exr browser.f32 256x256`

use anyhow::{bail, Context};
use volslice::measure::metrics;
use volslice::Image;

fn read(path: &str, size: Option<(u32, u32)>) -> anyhow::Result<Image> {
    if path.ends_with(".exr") {
        return Ok(volslice::io::output::read_exr(path)?);
    }
    let Some((w, h)) = size else {
        bail!("{path}: a .f32 image needs its size, WxH, as the third argument");
    };
    let bytes = std::fs::read(path).with_context(|| format!("reading {path}"))?;
    let expected = w as usize * h as usize * 16;
    if bytes.len() != expected {
        bail!(
            "{path}: {} bytes, but {w}x{h} RGBA f32 pixels are {expected}",
            bytes.len()
        );
    }
    let pixels = bytes
        .chunks_exact(16)
        .map(|p| [0, 1, 2, 3].map(|i| f32::from_le_bytes(p[4 * i..4 * i + 4].try_into().unwrap())))
        .collect();
    Image::from_pixels(w, h, pixels).context("pixel count")
}

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let heat = match args.iter().position(|a| a == "--heat") {
        Some(i) if i + 1 < args.len() => {
            let path = args.remove(i + 1);
            args.remove(i);
            Some(path)
        }
        Some(_) => bail!("--heat needs a PNG path"),
        None => None,
    };
    if !(2..=3).contains(&args.len()) {
        bail!("usage: image_diff A B [WxH]");
    }
    let size = match args.get(2) {
        Some(s) => {
            let (w, h) = s.split_once('x').context("size must be WxH")?;
            Some((w.parse()?, h.parse()?))
        }
        None => None,
    };
    let a = read(&args[0], size)?;
    let b = read(&args[1], size)?;
    let m = metrics::compare_all(&a, &b)?;
    if let Some(path) = heat {
        let full = m.max_abs_color.max(m.max_abs_alpha).max(1e-12) as f32;
        volslice::io::output::write_png(&metrics::heat_map(&a, &b, full)?, &path, [0.0; 3])?;
    }
    println!(
        "{{\"max_abs_color\":{},\"max_abs_alpha\":{},\"rmse_color\":{},\"rmse_alpha\":{},\
         \"worst_pixel\":[{},{}]}}",
        m.max_abs_color,
        m.max_abs_alpha,
        m.rmse_color,
        m.rmse_alpha,
        m.worst_pixel.0,
        m.worst_pixel.1
    );
    Ok(())
}
