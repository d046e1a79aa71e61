//! Image metrics: how far a rendering is from the reference, and where.
//!
//! Everything compares two [`Image`]s of the same size (linear premultiplied RGBA, as every
//! renderer produces them) over the pixels a [`Mask`] selects. Colour errors are taken on the
//! premultiplied RGB channels (that is, the image composited over black), alpha errors on the
//! alpha channel. PSNR uses a peak of 1.0.
//!
//! SSIM (Wang et al. 2004) is computed on Rec. 709 luminance of premultiplied RGB, and
//! separately on alpha, with the standard 11x11 Gaussian window (sigma 1.5 px) and
//! `C1 = (0.01)^2`, `C2 = (0.03)^2` for a dynamic range of 1. Each pixel's SSIM uses the window
//! centred on it, cut at the image border with the weights renormalised, so every pixel has a
//! value and a mask selects which are averaged (so SSIM inside a mask still sees pixels up to
//! 5 px outside it).
//!
//! ```
//! # fn main() -> volslice::Result<()> {
//! use volslice::{measure::metrics::{compare, Mask}, Image};
//! let a = Image::new(8, 8);
//! let m = compare(&a, &a, &Mask::all(8, 8))?;
//! assert_eq!(m.rmse_color, 0.0);
//! assert_eq!(m.psnr_color, f64::INFINITY);
//! assert!((m.ssim - 1.0).abs() < 1e-12);
//! # Ok(()) }
//! ```

use crate::error::{Error, Result};
use crate::image::Image;

/// Rec. 709 luminance weights.
const LUMA: [f64; 3] = [0.2126, 0.7152, 0.0722];
/// SSIM window: Gaussian sigma in pixels and half width (11x11).
const SSIM_SIGMA: f64 = 1.5;
const SSIM_RADIUS: i64 = 5;
const SSIM_C1: f64 = 0.01 * 0.01;
const SSIM_C2: f64 = 0.03 * 0.03;

/// A set of pixels of a `width x height` image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    bits: Vec<bool>,
}

impl Mask {
    /// Every pixel.
    pub fn all(width: u32, height: u32) -> Mask {
        Mask::from_fn(width, height, |_, _| true)
    }

    /// The pixels `(x, y)` for which `f(x, y)` is true.
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> bool) -> Mask {
        let mut bits = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            for x in 0..width {
                bits.push(f(x, y));
            }
        }
        Mask {
            width,
            height,
            bits,
        }
    }

    /// The pixels whose centre lies at a distance in `[r0, r1)` pixels from `center` (in pixel
    /// coordinates, `(0, 0)` the top-left corner, pixel centres at `x + 0.5`).
    pub fn radial_band(width: u32, height: u32, center: [f64; 2], r0: f64, r1: f64) -> Mask {
        Mask::from_fn(width, height, |x, y| {
            let dx = f64::from(x) + 0.5 - center[0];
            let dy = f64::from(y) + 0.5 - center[1];
            let r = (dx * dx + dy * dy).sqrt();
            r >= r0 && r < r1
        })
    }

    /// The pixels within `radius_px` (Euclidean, between pixel centres) of the silhouette of
    /// `reference`: of any pixel whose alpha is on the other side of `threshold` from one of
    /// its four neighbours. `radius_px = 0` selects just those pixels. Where slicing and ray
    /// casting disagree most (edges, partial coverage), this band is where it shows.
    pub fn silhouette_band(reference: &Image, threshold: f32, radius_px: f64) -> Mask {
        let (w, h) = (reference.width(), reference.height());
        let inside = |x: u32, y: u32| reference.get(x, y)[3] >= threshold;
        let mut bits = vec![false; w as usize * h as usize];
        let r = radius_px.max(0.0);
        let ri = r.floor() as i64;
        for y in 0..h {
            for x in 0..w {
                let me = inside(x, y);
                let crossing = (x > 0 && inside(x - 1, y) != me)
                    || (x + 1 < w && inside(x + 1, y) != me)
                    || (y > 0 && inside(x, y - 1) != me)
                    || (y + 1 < h && inside(x, y + 1) != me);
                if !crossing {
                    continue;
                }
                for dy in -ri..=ri {
                    for dx in -ri..=ri {
                        if ((dx * dx + dy * dy) as f64) > r * r {
                            continue;
                        }
                        let (px, py) = (i64::from(x) + dx, i64::from(y) + dy);
                        if px >= 0 && py >= 0 && px < i64::from(w) && py < i64::from(h) {
                            bits[py as usize * w as usize + px as usize] = true;
                        }
                    }
                }
            }
        }
        Mask {
            width: w,
            height: h,
            bits,
        }
    }

    /// The pixels where `reference` alpha is at least `threshold`, away from the silhouette
    /// band of `radius_px` (the inside of the object).
    pub fn interior(reference: &Image, threshold: f32, radius_px: f64) -> Mask {
        let band = Mask::silhouette_band(reference, threshold, radius_px);
        Mask::from_fn(reference.width(), reference.height(), |x, y| {
            reference.get(x, y)[3] >= threshold && !band.get(x, y)
        })
    }

    /// The pixels where `reference` alpha is below `threshold`, away from the silhouette band
    /// of `radius_px` (the background).
    pub fn exterior(reference: &Image, threshold: f32, radius_px: f64) -> Mask {
        let band = Mask::silhouette_band(reference, threshold, radius_px);
        Mask::from_fn(reference.width(), reference.height(), |x, y| {
            reference.get(x, y)[3] < threshold && !band.get(x, y)
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// True when pixel `(x, y)` is selected (false outside the image).
    pub fn get(&self, x: u32, y: u32) -> bool {
        x < self.width
            && y < self.height
            && self.bits[y as usize * self.width as usize + x as usize]
    }

    /// Number of selected pixels.
    pub fn count(&self) -> usize {
        self.bits.iter().filter(|b| **b).count()
    }

    /// The pixels in both masks (`None` when the sizes differ).
    pub fn and(&self, other: &Mask) -> Option<Mask> {
        self.combine(other, |a, b| a && b)
    }

    /// The pixels in either mask (`None` when the sizes differ).
    pub fn or(&self, other: &Mask) -> Option<Mask> {
        self.combine(other, |a, b| a || b)
    }

    /// The pixels not in this mask.
    pub fn not(&self) -> Mask {
        Mask {
            width: self.width,
            height: self.height,
            bits: self.bits.iter().map(|b| !b).collect(),
        }
    }

    fn combine(&self, other: &Mask, f: impl Fn(bool, bool) -> bool) -> Option<Mask> {
        (self.width == other.width && self.height == other.height).then(|| Mask {
            width: self.width,
            height: self.height,
            bits: self
                .bits
                .iter()
                .zip(&other.bits)
                .map(|(a, b)| f(*a, *b))
                .collect(),
        })
    }
}

/// Differences between two images over a mask. "Colour" is premultiplied RGB (all three
/// channels pooled), "alpha" the alpha channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// Number of pixels compared (the mask's count).
    pub pixels: usize,
    /// Root mean square difference over the RGB channels of the masked pixels.
    pub rmse_color: f64,
    /// Root mean square difference of alpha.
    pub rmse_alpha: f64,
    /// `10 log10(1 / mse)` over RGB, peak 1; `f64::INFINITY` for identical images.
    pub psnr_color: f64,
    /// PSNR of alpha, peak 1; `f64::INFINITY` when alpha is identical.
    pub psnr_alpha: f64,
    /// Largest absolute difference of any RGB channel.
    pub max_abs_color: f64,
    /// Largest absolute difference of alpha.
    pub max_abs_alpha: f64,
    /// Mean absolute difference over the RGB channels.
    pub mean_abs_color: f64,
    /// Mean absolute difference of alpha.
    pub mean_abs_alpha: f64,
    /// Mean SSIM of luminance (Rec. 709 of premultiplied RGB) over the masked pixels; 1 for
    /// identical images.
    pub ssim: f64,
    /// Mean SSIM of alpha over the masked pixels.
    pub ssim_alpha: f64,
    /// The pixel `(x, y)` with the largest absolute difference in any channel.
    pub worst_pixel: (u32, u32),
}

impl Metrics {
    /// PSNR over all four premultiplied channels pooled (RGB and alpha), peak 1:
    /// `10 log10(1 / mse_rgba)` with `mse_rgba = (3 mse_rgb + mse_alpha) / 4`.
    pub fn psnr_rgba(&self) -> f64 {
        let mse = (3.0 * self.rmse_color.powi(2) + self.rmse_alpha.powi(2)) / 4.0;
        psnr(mse)
    }
}

impl std::fmt::Display for Metrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} px: rgb rmse {:.3e} max {:.3e} psnr {:.1} dB; alpha rmse {:.3e} max {:.3e} psnr {:.1} dB; ssim {:.5} (alpha {:.5}); worst at {:?}",
            self.pixels,
            self.rmse_color,
            self.max_abs_color,
            self.psnr_color,
            self.rmse_alpha,
            self.max_abs_alpha,
            self.psnr_alpha,
            self.ssim,
            self.ssim_alpha,
            self.worst_pixel
        )
    }
}

fn check_sizes(a: &Image, b: &Image) -> Result<()> {
    if (a.width(), a.height()) != (b.width(), b.height()) {
        return Err(Error::param(
            "image",
            format!(
                "cannot compare a {}x{} image with a {}x{} one",
                a.width(),
                a.height(),
                b.width(),
                b.height()
            ),
        ));
    }
    Ok(())
}

fn psnr(mse: f64) -> f64 {
    if mse == 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Compares `a` with `b` over the pixels `mask` selects. Fails when the sizes of `a`, `b` and
/// `mask` differ or the mask selects nothing.
pub fn compare(a: &Image, b: &Image, mask: &Mask) -> Result<Metrics> {
    check_sizes(a, b)?;
    if (mask.width, mask.height) != (a.width(), a.height()) {
        return Err(Error::param(
            "mask",
            format!(
                "a {}x{} mask does not fit {}x{} images",
                mask.width,
                mask.height,
                a.width(),
                a.height()
            ),
        ));
    }
    let n = mask.count();
    if n == 0 {
        return Err(Error::param("mask", "it selects no pixels"));
    }
    let (mut se_c, mut se_a, mut ae_c, mut ae_a) = (0.0, 0.0, 0.0, 0.0);
    let (mut max_c, mut max_a, mut worst, mut worst_pixel) = (0.0f64, 0.0f64, -1.0f64, (0, 0));
    let w = a.width() as usize;
    for (i, (pa, pb)) in a.pixels().iter().zip(b.pixels()).enumerate() {
        if !mask.bits[i] {
            continue;
        }
        let mut here = 0.0f64;
        for c in 0..4 {
            let d = (f64::from(pa[c]) - f64::from(pb[c])).abs();
            // NaN counts as the worst possible difference (f64::max would drop it).
            here = if d.is_nan() {
                f64::INFINITY
            } else {
                here.max(d)
            };
            if c < 3 {
                se_c += d * d;
                ae_c += d;
                max_c = max_c.max(d);
            } else {
                se_a += d * d;
                ae_a += d;
                max_a = max_a.max(d);
            }
        }
        if here > worst {
            worst = here;
            worst_pixel = ((i % w) as u32, (i / w) as u32);
        }
    }
    let nf = n as f64;
    let (mse_c, mse_a) = (se_c / (3.0 * nf), se_a / nf);
    let (ssim_l, ssim_a) = ssim_maps(a, b);
    let mean_over = |map: &[f64]| {
        map.iter()
            .zip(&mask.bits)
            .filter(|(_, m)| **m)
            .map(|(v, _)| v)
            .sum::<f64>()
            / nf
    };
    Ok(Metrics {
        pixels: n,
        rmse_color: mse_c.sqrt(),
        rmse_alpha: mse_a.sqrt(),
        psnr_color: psnr(mse_c),
        psnr_alpha: psnr(mse_a),
        max_abs_color: max_c,
        max_abs_alpha: max_a,
        mean_abs_color: ae_c / (3.0 * nf),
        mean_abs_alpha: ae_a / nf,
        ssim: mean_over(&ssim_l),
        ssim_alpha: mean_over(&ssim_a),
        worst_pixel,
    })
}

/// [`compare`] over every pixel.
pub fn compare_all(a: &Image, b: &Image) -> Result<Metrics> {
    compare(a, b, &Mask::all(a.width(), a.height()))
}

/// Per-pixel SSIM maps (luminance, alpha) of two images of equal size, rows top to bottom.
pub fn ssim_map(a: &Image, b: &Image) -> Result<(Vec<f64>, Vec<f64>)> {
    check_sizes(a, b)?;
    Ok(ssim_maps(a, b))
}

fn ssim_maps(a: &Image, b: &Image) -> (Vec<f64>, Vec<f64>) {
    let (w, h) = (a.width() as usize, a.height() as usize);
    let luma = |p: &[f32; 4]| {
        LUMA[0] * f64::from(p[0]) + LUMA[1] * f64::from(p[1]) + LUMA[2] * f64::from(p[2])
    };
    let la: Vec<f64> = a.pixels().iter().map(luma).collect();
    let lb: Vec<f64> = b.pixels().iter().map(luma).collect();
    let aa: Vec<f64> = a.pixels().iter().map(|p| f64::from(p[3])).collect();
    let ab: Vec<f64> = b.pixels().iter().map(|p| f64::from(p[3])).collect();
    (ssim_channel(&la, &lb, w, h), ssim_channel(&aa, &ab, w, h))
}

/// Gaussian blur, separable, with the window cut at the borders and renormalised.
fn blur(v: &[f64], w: usize, h: usize, kernel: &[f64]) -> Vec<f64> {
    let r = SSIM_RADIUS;
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; src.len()];
        for y in 0..h {
            for x in 0..w {
                let (mut s, mut ws) = (0.0, 0.0);
                for (k, kw) in kernel.iter().enumerate() {
                    let d = k as i64 - r;
                    let (sx, sy) = if horizontal {
                        (x as i64 + d, y as i64)
                    } else {
                        (x as i64, y as i64 + d)
                    };
                    if sx < 0 || sy < 0 || sx >= w as i64 || sy >= h as i64 {
                        continue;
                    }
                    s += kw * src[sy as usize * w + sx as usize];
                    ws += kw;
                }
                out[y * w + x] = s / ws;
            }
        }
        out
    };
    pass(&pass(v, true), false)
}

fn ssim_channel(a: &[f64], b: &[f64], w: usize, h: usize) -> Vec<f64> {
    let kernel: Vec<f64> = (-SSIM_RADIUS..=SSIM_RADIUS)
        .map(|d| (-((d * d) as f64) / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp())
        .collect();
    let prod = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(p, q)| p * q).collect::<Vec<_>>();
    let mu_a = blur(a, w, h, &kernel);
    let mu_b = blur(b, w, h, &kernel);
    let e_aa = blur(&prod(a, a), w, h, &kernel);
    let e_bb = blur(&prod(b, b), w, h, &kernel);
    let e_ab = blur(&prod(a, b), w, h, &kernel);
    (0..a.len())
        .map(|i| {
            let (ma, mb) = (mu_a[i], mu_b[i]);
            // Variances can come out a hair negative from rounding; they cannot be.
            let va = (e_aa[i] - ma * ma).max(0.0);
            let vb = (e_bb[i] - mb * mb).max(0.0);
            let cov = e_ab[i] - ma * mb;
            ((2.0 * ma * mb + SSIM_C1) * (2.0 * cov + SSIM_C2))
                / ((ma * ma + mb * mb + SSIM_C1) * (va + vb + SSIM_C2))
        })
        .collect()
}

/// Per-pixel largest absolute difference over the four channels, rows top to bottom (for an
/// error heat map). Fails when the sizes differ.
pub fn error_map(a: &Image, b: &Image) -> Result<Vec<f32>> {
    check_sizes(a, b)?;
    Ok(a.pixels()
        .iter()
        .zip(b.pixels())
        .map(|(p, q)| {
            (0..4).map(|c| (p[c] - q[c]).abs()).fold(0.0f32, |m, d| {
                if d.is_nan() {
                    f32::INFINITY
                } else {
                    m.max(d)
                }
            })
        })
        .collect())
}

/// An opaque heat-map image of [`error_map`]: black at 0, through red and yellow, to white at
/// `full_scale` and above (NaN shows as white too). Fails when the sizes differ or
/// `full_scale` is not finite and positive.
pub fn heat_map(a: &Image, b: &Image, full_scale: f32) -> Result<Image> {
    if !(full_scale.is_finite() && full_scale > 0.0) {
        return Err(Error::param(
            "full-scale",
            format!("{full_scale} must be finite and positive"),
        ));
    }
    let errs = error_map(a, b)?;
    let pixels = errs
        .iter()
        .map(|e| {
            let t = (e / full_scale).clamp(0.0, 1.0) * 3.0;
            [
                t.min(1.0),
                (t - 1.0).clamp(0.0, 1.0),
                (t - 2.0).clamp(0.0, 1.0),
                1.0,
            ]
        })
        .collect();
    // The pixel count matches by construction.
    Ok(Image::from_pixels(a.width(), a.height(), pixels).unwrap_or_else(|| Image::new(0, 0)))
}
