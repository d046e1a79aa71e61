//! volslice's errors as Python exceptions: the library's message, the exception type by what
//! went wrong.

use pyo3::exceptions::{
    PyMemoryError, PyNotImplementedError, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::PyErr;
use volslice::Error;

pyo3::create_exception!(
    _volslice,
    GpuError,
    PyRuntimeError,
    "The GPU failed or cannot do what was asked: no adapter, no device, a device limit or a \
     missing feature, a validation error, a readback. The message is the library's."
);

/// The Python exception for a library error, with the library's message (`str(e)` is
/// `format!("{e}")`):
///
/// - `ValueError`: a bad parameter, volume, transfer function, or a combination the method
///   does not draw (`Unsupported`);
/// - `OSError`: an I/O error (with its `errno`, so `FileNotFoundError`, `IsADirectoryError`
///   and the others are raised where the OS said so; then `e.strerror` is the library's message),
///   a volume file that does not parse, an image or a JSON file;
/// - `MemoryError`: a buffer that could not be allocated;
/// - `GpuError` (a `RuntimeError`): the adapter, the device, its limits and features, wgpu's
///   errors and readback;
/// - `NotImplementedError`, `RuntimeError`: the rest.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match &e {
        Error::InvalidParameter { .. }
        | Error::InvalidVolume(_)
        | Error::InvalidTransferFunction(_)
        | Error::Unsupported(_) => PyValueError::new_err(msg),
        Error::Io { error, .. } => match error.raw_os_error() {
            Some(errno) => PyOSError::new_err((errno, msg)),
            None => PyOSError::new_err(msg),
        },
        Error::VolumeFormat { .. } | Error::Json { .. } | Error::Image(_) => {
            PyOSError::new_err(msg)
        }
        Error::OutOfMemory { .. } => PyMemoryError::new_err(msg),
        Error::NoAdapter(_)
        | Error::RequestDevice(_)
        | Error::DeviceLimit { .. }
        | Error::MissingFeature { .. }
        | Error::Gpu { .. }
        | Error::Readback(_) => GpuError::new_err(msg),
        Error::NotImplemented(_) => PyNotImplementedError::new_err(msg),
        _ => PyRuntimeError::new_err(msg),
    }
}

/// `?` on a library result in a function returning `PyResult`.
pub trait IntoPy<T> {
    /// The result with its error as a Python exception ([`to_py`]).
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for volslice::Result<T> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

/// A `ValueError` naming a parameter as the library names them (`invalid parameter `name`: why`).
pub fn param(name: &str, why: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("invalid parameter `{name}`: {why}"))
}
