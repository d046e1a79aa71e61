//! Writing rendered images: 8-bit sRGB PNG over a background, or linear float EXR.
//!
//! An [`Image`] holds linear, premultiplied RGBA with alpha = accumulated opacity. A PNG is
//! what a person looks at, so it gets a background and the sRGB transfer curve; an EXR keeps
//! the renderer's numbers as they are (premultiplied alpha is the OpenEXR convention), for
//! comparisons and later compositing.
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! let image = volslice::Image::new(64, 64);
//! volslice::output::write_image(&image, "out/frame.png", [0.0, 0.0, 0.0])?;
//! volslice::output::write_image(&image, "out/frame.exr", [0.0, 0.0, 0.0])?;
//! # Ok(())
//! # }
//! ```

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::Path;

use image::codecs::openexr::OpenExrEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder, ImageError, ImageFormat, ImageReader};

use crate::error::{Error, Result};
use crate::image::Image;

/// Writes `image` as PNG or EXR, choosing from the extension (`.png`, `.exr`, any case).
///
/// `background` (linear RGB) is composited under the image for PNG only; an EXR keeps its
/// alpha. Any other extension is refused.
pub fn write_image(image: &Image, path: impl AsRef<Path>, background: [f32; 3]) -> Result<()> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "png" => write_png(image, path, background),
        "exr" => write_exr(image, path),
        _ => Err(Error::param(
            "output path",
            format!(
                "`{}` has extension `{ext}`; volslice writes .png (8-bit sRGB) and .exr \
                 (linear float)",
                path.display()
            ),
        )),
    }
}

/// Writes `image` as an 8-bit sRGB PNG (RGB, no alpha): each pixel is composited over the
/// linear `background` (`c + (1 - a) * background`, the premultiplied "over"), clamped to
/// `[0, 1]`, encoded with the sRGB transfer curve and rounded to 8 bits.
///
/// Refuses an empty image and one holding NaN or infinity (an 8-bit file cannot show them,
/// and hiding them would hide a renderer bug).
pub fn write_png(image: &Image, path: impl AsRef<Path>, background: [f32; 3]) -> Result<()> {
    let path = path.as_ref();
    check_size(image)?;
    if let Some(i) = image
        .pixels()
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        let w = image.width() as usize;
        return Err(Error::param(
            "image",
            format!(
                "pixel ({}, {}) is {:?}; a PNG cannot hold NaN or infinity (write .exr to \
                 inspect it)",
                i % w,
                i / w,
                image.pixels()[i]
            ),
        ));
    }
    if !background.iter().all(|v| v.is_finite()) {
        return Err(Error::param(
            "background",
            format!("{background:?} must be finite"),
        ));
    }
    let bytes: Vec<u8> = image
        .pixels()
        .iter()
        .flat_map(|&[r, g, b, a]| {
            let t = 1.0 - a.clamp(0.0, 1.0);
            [r, g, b]
                .into_iter()
                .zip(background)
                .map(move |(c, bg)| to_srgb8(c + t * bg))
        })
        .collect();
    let mut w = create(path)?;
    PngEncoder::new(&mut w)
        .write_image(
            &bytes,
            image.width(),
            image.height(),
            ExtendedColorType::Rgb8,
        )
        .map_err(|e| image_err(path, e))?;
    w.flush().map_err(|e| Error::io(path, e))
}

/// Writes `image` as an OpenEXR file of linear 32-bit float RGBA, premultiplied, alpha =
/// accumulated opacity, no background: the renderer's values unchanged.
pub fn write_exr(image: &Image, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    check_size(image)?;
    let mut w = create(path)?;
    OpenExrEncoder::new(&mut w)
        .write_image(
            bytemuck::cast_slice(image.pixels()),
            image.width(),
            image.height(),
            ExtendedColorType::Rgba32F,
        )
        .map_err(|e| image_err(path, e))?;
    w.flush().map_err(|e| Error::io(path, e))
}

/// Reads an OpenEXR file into an [`Image`], as [`write_exr`] wrote it (an EXR without alpha
/// reads as opaque).
pub fn read_exr(path: impl AsRef<Path>) -> Result<Image> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let decoded = ImageReader::with_format(BufReader::new(file), ImageFormat::OpenExr)
        .decode()
        .map_err(|e| image_err(path, e))?
        .into_rgba32f();
    let (width, height) = decoded.dimensions();
    let pixels = decoded
        .into_raw()
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    Image::from_pixels(width, height, pixels).ok_or_else(|| {
        Error::param(
            "image",
            format!("{} decoded to the wrong number of pixels", path.display()),
        )
    })
}

/// The sRGB transfer curve (IEC 61966-2-1): linear `[0, 1]` to encoded `[0, 1]`.
pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse of [`linear_to_srgb`]: encoded `[0, 1]` to linear `[0, 1]`.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn to_srgb8(linear: f32) -> u8 {
    (linear_to_srgb(linear.clamp(0.0, 1.0)) * 255.0 + 0.5) as u8
}

fn check_size(image: &Image) -> Result<()> {
    if image.width() == 0 || image.height() == 0 {
        return Err(Error::param(
            "image",
            format!(
                "{}x{} is empty; there is nothing to write",
                image.width(),
                image.height()
            ),
        ));
    }
    Ok(())
}

fn create(path: &Path) -> Result<BufWriter<File>> {
    File::create(path)
        .map(BufWriter::new)
        .map_err(|e| Error::io(path, e))
}

/// Keeps the path on I/O failures inside the codecs.
fn image_err(path: &Path, e: ImageError) -> Error {
    match e {
        ImageError::IoError(io) => Error::io(path, io),
        e => Error::Image(e),
    }
}
