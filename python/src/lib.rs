//! volslice for Python: the extension module `volslice._volslice`, which the package
//! `volslice` (python/volslice/__init__.py) re-exports and wraps. NumPy volumes in, rendered
//! images and measurements out; the library's own types and messages behind each name.

mod compare;
mod errors;
mod images;
mod inspect;
mod render;
mod transfer;
mod volume;

use pyo3::prelude::*;

/// The adapter a renderer on `backend` would get and what it can do (`volslice info`'s text).
#[pyfunction]
#[pyo3(signature = (backend=None, adapter=None))]
fn gpu_info(py: Python<'_>, backend: Option<&str>, adapter: Option<&str>) -> PyResult<String> {
    Ok(render::context(py, backend, adapter)?.describe())
}

#[pymodule]
fn _volslice(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GpuError", m.py().get_type::<errors::GpuError>())?;
    m.add("MAX_VOXELS", volslice::scene::volume::MAX_VOXELS)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<volume::PyVolume>()?;
    m.add_class::<transfer::PyTransferFunction>()?;
    m.add_class::<render::PyCamera>()?;
    m.add_class::<render::PyRenderer>()?;
    m.add_function(wrap_pyfunction!(volume::read, m)?)?;
    m.add_function(wrap_pyfunction!(volume::read_for_view, m)?)?;
    m.add_function(wrap_pyfunction!(volume::phantom, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::inspect, m)?)?;
    m.add_function(wrap_pyfunction!(render::render, m)?)?;
    m.add_function(wrap_pyfunction!(compare::compare, m)?)?;
    m.add_function(wrap_pyfunction!(images::read_exr, m)?)?;
    m.add_function(wrap_pyfunction!(images::write_exr, m)?)?;
    m.add_function(wrap_pyfunction!(images::write_png, m)?)?;
    m.add_function(wrap_pyfunction!(images::png_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(gpu_info, m)?)?;
    Ok(())
}
