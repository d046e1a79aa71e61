//! Images in and out: EXR and PNG files as the command line writes them, PNG bytes for Jupyter.

use std::path::PathBuf;

use numpy::PyArray3;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use volslice::io::output;

use crate::errors::IntoPy;
use crate::render::{array_image, image_array};

/// Reads an OpenEXR file (as `volslice render --out x.exr` writes it) into an `(H, W, 4)`
/// float32 array of linear premultiplied RGBA.
#[pyfunction]
pub fn read_exr<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let image = py.detach(|| output::read_exr(&path)).py()?;
    image_array(py, &image)
}

/// Writes an `(H, W, 4)` array of linear premultiplied RGBA as 32-bit float OpenEXR, the
/// values unchanged (`volslice render --out x.exr`).
#[pyfunction]
pub fn write_exr(py: Python<'_>, image: &Bound<'_, PyAny>, path: PathBuf) -> PyResult<()> {
    let image = array_image(image)?;
    py.detach(|| output::write_exr(&image, &path)).py()
}

/// Writes an `(H, W, 4)` array as an 8-bit sRGB PNG over the linear `background`
/// (`volslice render --out x.png --background r,g,b`).
#[pyfunction]
#[pyo3(signature = (image, path, background=(0.0, 0.0, 0.0)))]
pub fn write_png(
    py: Python<'_>,
    image: &Bound<'_, PyAny>,
    path: PathBuf,
    background: (f32, f32, f32),
) -> PyResult<()> {
    let image = array_image(image)?;
    let bg = [background.0, background.1, background.2];
    py.detach(|| output::write_png(&image, &path, bg)).py()
}

/// The PNG file `write_png` would write, as bytes (what `_repr_png_` shows in Jupyter).
#[pyfunction]
#[pyo3(signature = (image, background=(0.0, 0.0, 0.0)))]
pub fn png_bytes<'py>(
    py: Python<'py>,
    image: &Bound<'_, PyAny>,
    background: (f32, f32, f32),
) -> PyResult<Bound<'py, PyBytes>> {
    let image = array_image(image)?;
    let bg = [background.0, background.1, background.2];
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!("volslice-py-{}-{n}.png", std::process::id()));
    let bytes = py
        .detach(|| {
            output::write_png(&image, &path, bg)?;
            let b = std::fs::read(&path);
            let _ = std::fs::remove_file(&path);
            b.map_err(|e| volslice::Error::Io {
                path: path.clone(),
                error: e,
            })
        })
        .py()?;
    Ok(PyBytes::new(py, &bytes))
}
