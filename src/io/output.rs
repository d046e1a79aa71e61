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
//! volslice::io::output::write_image(&image, "out/frame.png", [0.0, 0.0, 0.0])?;
//! volslice::io::output::write_image(&image, "out/frame.exr", [0.0, 0.0, 0.0])?;
//! # Ok(())
//! # }
//! ```

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use image::codecs::openexr::OpenExrEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder, ImageError, ImageFormat, ImageReader};

use crate::error::{Error, Result};
use crate::image::Image;

/// Writes `image` as PNG or EXR, choosing from the extension (`.png`, `.exr`, any case).
///
/// `background` (linear RGB) is composited under the image for PNG only; an EXR keeps its
/// alpha. Any other extension is refused.
///
/// The file is written atomically: the image is encoded into a temporary file in the target
/// directory, which is renamed over `path` only once it is complete. A write that fails part-way
/// (a full disk, a file-size limit) removes the temporary file and leaves any existing file of
/// that name as it was.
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
    write_rgb8_png(path, &bytes, image.width(), image.height())
}

/// Writes 8-bit RGB rows (`width * height * 3` bytes) as a PNG, atomically ([`write_atomic`]).
pub(crate) fn write_rgb8_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<()> {
    write_atomic(path, |w| {
        PngEncoder::new(w)
            .write_image(rgb, width, height, ExtendedColorType::Rgb8)
            .map_err(|e| encode_err(path, "PNG", e))
    })
}

/// Writes `image` as an OpenEXR file of linear 32-bit float RGBA, premultiplied, alpha =
/// accumulated opacity, no background: the renderer's values unchanged.
pub fn write_exr(image: &Image, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    check_size(image)?;
    write_atomic(path, |w| {
        OpenExrEncoder::new(w)
            .write_image(
                bytemuck::cast_slice(image.pixels()),
                image.width(),
                image.height(),
                ExtendedColorType::Rgba32F,
            )
            .map_err(|e| encode_err(path, "EXR", e))
    })
}

/// Checks, before a long render, that an image could be written at `path`: the path is not a
/// directory, its directory exists, and a file can be created there (the temporary file
/// [`write_image`] writes first is created and removed again). The extension is not checked.
pub fn check_writable(path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    if path.is_dir() {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                "is a directory; give a file name",
            ),
        ));
    }
    // Closed before it is removed (which some systems need).
    let (tmp, _) = create_temp(path)?;
    std::fs::remove_file(&tmp).map_err(|e| Error::io(&tmp, e))
}

/// Reads an OpenEXR file into an [`Image`], as [`write_exr`] wrote it (an EXR without alpha
/// reads as opaque).
pub fn read_exr(path: impl AsRef<Path>) -> Result<Image> {
    let path = path.as_ref();
    // A FIFO or a device would block the read: refused before it is opened.
    let (file, _) = crate::files::open_regular_as(path, "images", |reason| {
        Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, reason),
        )
    })?;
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

/// A new temporary file next to `path` (same directory, so the final rename cannot cross file
/// systems), named `.NAME.PID.N.tmp`.
fn create_temp(path: &Path) -> Result<(PathBuf, File)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().ok_or_else(|| {
        Error::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "names no file"),
        )
    })?;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or_else(|| Path::new("."));
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(tmp_name);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            // Name the file the user asked for: the temporary name means nothing to them.
            Err(e) => return Err(Error::io(path, e)),
        }
    }
}

/// Writes `path` atomically: `encode` writes into a temporary file in the same directory,
/// which is flushed, synced and renamed over `path`. On any failure the temporary file is
/// removed and `path` is untouched.
pub(crate) fn write_atomic(
    path: &Path,
    encode: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let (tmp, file) = create_temp(path)?;
    let mut w = BufWriter::new(file);
    let result = encode(&mut w)
        .and_then(|()| w.flush().map_err(|e| Error::io(path, e)))
        .and_then(|()| w.get_ref().sync_all().map_err(|e| Error::io(path, e)));
    drop(w);
    let result = result.and_then(|()| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// An encoder's failure, as an error about writing `path`. I/O errors keep their cause; the
/// EXR codec reports its own write failures as "decoding" errors, so its text is not trusted
/// for the verb.
fn encode_err(path: &Path, format: &str, e: ImageError) -> Error {
    match e {
        ImageError::IoError(io) => Error::io(path, io),
        ImageError::Decoding(d) => Error::io(
            path,
            std::io::Error::other(format!(
                "encoding or writing {format} failed: {}",
                inner(&d)
            )),
        ),
        e => Error::io(
            path,
            std::io::Error::other(format!("encoding or writing {format} failed: {e}")),
        ),
    }
}

/// The text of a codec error without the image crate's "Format error decoding ..." prefix.
fn inner(d: &image::error::DecodingError) -> String {
    use std::error::Error as _;
    d.source()
        .map(|s| s.to_string())
        .unwrap_or_else(|| d.to_string())
}

/// Keeps the path on I/O failures inside the codecs.
fn image_err(path: &Path, e: ImageError) -> Error {
    match e {
        ImageError::IoError(io) => Error::io(path, io),
        e => Error::Image(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: a write that fails part-way leaves the existing file as it was and no
    /// temporary file behind.
    #[test]
    fn failed_write_keeps_the_old_file_and_removes_the_temporary() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("frame.exr");
        std::fs::write(&path, b"the old image").expect("old file");
        let err = write_atomic(&path, |w| {
            w.write_all(&[0u8; 100_000])
                .map_err(|e| Error::io(&path, e))?;
            Err(Error::io(
                &path,
                std::io::Error::new(std::io::ErrorKind::StorageFull, "no space left"),
            ))
        })
        .expect_err("the encoder failed");
        assert!(err.to_string().contains("frame.exr"), "{err}");
        assert_eq!(std::fs::read(&path).expect("old file"), b"the old image");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(
            names,
            vec![std::ffi::OsString::from("frame.exr")],
            "{names:?}"
        );

        // And a write that succeeds replaces it, again leaving only the one file.
        let image = Image::new(2, 2);
        write_image(&image, &path, [0.0; 3]).expect("write");
        assert_ne!(std::fs::read(&path).expect("new file"), b"the old image");
        assert_eq!(std::fs::read_dir(dir.path()).expect("list").count(), 1);
    }

    /// The EXR codec's own errors say "decoding"; an error while writing must not.
    #[test]
    fn encode_errors_say_encoding() {
        let d = image::error::DecodingError::new(
            image::error::ImageFormatHint::Exact(ImageFormat::OpenExr),
            "cannot write the file",
        );
        let e = encode_err(Path::new("x.exr"), "EXR", ImageError::Decoding(d)).to_string();
        assert!(e.contains("encoding or writing EXR"), "{e}");
        assert!(!e.contains("decoding"), "{e}");
        assert!(e.contains("cannot write the file"), "{e}");
    }
}
