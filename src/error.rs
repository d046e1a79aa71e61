//! The one error type of the library.

use std::path::PathBuf;

/// Everything that can go wrong in volslice.
///
/// Each variant names the problem in words a user can act on. Foreign errors are wrapped, so
/// `?` works on I/O, image and JSON results.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter (a size, a sample distance, an angle, ...) is outside what the renderer accepts.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter's name as the user knows it.
        name: &'static str,
        /// Why the value was refused.
        reason: String,
    },
    /// A volume is malformed: wrong sample count, zero dims, bad spacing, non-finite data.
    #[error("invalid volume: {0}")]
    InvalidVolume(String),
    /// A transfer function is malformed: unsorted points, values outside [0, 1], no points.
    #[error("invalid transfer function: {0}")]
    InvalidTransferFunction(String),
    /// A volume file could not be parsed. `path` names the file, `reason` what is wrong with it.
    #[error("cannot read volume {path}: {reason}", path = .path.display())]
    VolumeFormat {
        /// The file being read.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// No GPU adapter could be found.
    #[error(
        "no GPU adapter found ({0}). volslice needs a wgpu adapter: on a machine without a GPU install \
         Mesa's CPU drivers (OpenGL through EGL: `libegl-mesa0 libgl1-mesa-dri`; Vulkan: \
         `apt-get install mesa-vulkan-drivers`) and pick one with WGPU_BACKEND=gl or WGPU_BACKEND=vulkan"
    )]
    NoAdapter(String),
    /// The device could not be created.
    #[error("cannot create the GPU device: {0}")]
    #[cfg(feature = "gpu")]
    RequestDevice(wgpu::RequestDeviceError),
    /// The scene asks for more than the device allows (a texture dimension, a feature, memory).
    #[error("the device cannot do this: {what} needs {needed}, but the device allows {allowed}")]
    DeviceLimit {
        /// What needed the resource (e.g. "3D volume texture depth").
        what: String,
        /// What it needed.
        needed: String,
        /// What the device offers.
        allowed: String,
    },
    /// A feature the request needs is missing on this adapter (e.g. blending into `rgba32float`).
    #[error("the adapter lacks {feature}, which {needed_for} needs")]
    MissingFeature {
        /// The wgpu feature or capability.
        feature: &'static str,
        /// What needed it.
        needed_for: String,
    },
    /// The combination asked for is not implemented (a rendering mode a method does not draw
    /// yet, for example): the message says what is, and what to use instead.
    #[error("not supported: {0}")]
    Unsupported(String),
    /// A buffer of the CPU side could not be allocated (the volume's upload or a derived copy of
    /// it): reported instead of aborting the process.
    #[error(
        "out of memory: {what} needs {bytes} bytes ({mib:.1} MiB), which could not be allocated",
        mib = *.bytes as f64 / 1048576.0
    )]
    OutOfMemory {
        /// What the memory was for.
        what: String,
        /// How many bytes it needed.
        bytes: u64,
    },
    /// wgpu reported a validation or out-of-memory error inside an error scope.
    #[error("GPU error during {during}: {message}")]
    Gpu {
        /// The operation that failed.
        during: &'static str,
        /// wgpu's message.
        message: String,
    },
    /// Mapping a readback buffer failed.
    #[error("GPU readback failed: {0}")]
    Readback(String),
    /// A method that is not implemented (yet).
    #[error("method `{0}` is not implemented yet")]
    NotImplemented(&'static str),
    /// An I/O error.
    ///
    /// The message ends with the I/O error's own, so it is not also given as the
    /// [`source`](std::error::Error::source): a printer that walks the chain (`anyhow`'s `{:#}`)
    /// would repeat it ("Is a directory (os error 21): Is a directory (os error 21)").
    #[error("I/O error on {path}: {error}", path = .path.display())]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// Encoding or decoding an image failed.
    #[error("image error: {0}")]
    Image(image::ImageError),
    /// The window system failed (the interactive viewer: no display, no surface).
    #[error("window system error: {0}")]
    Window(String),
    /// Distributed rendering failed: a message between ranks, or a failure on some ranks that
    /// all of them agreed on (`message` names each failed rank: `rank 2 of 4: ...`).
    #[error("distributed rendering failed: {message}")]
    Distributed {
        /// What failed, and where.
        message: String,
    },
    /// JSON could not be parsed.
    #[error("JSON error in {path}: {error}", path = .path.display())]
    Json {
        /// The file involved.
        path: PathBuf,
        /// The underlying error (in the message, not repeated as the source).
        error: serde_json::Error,
    },
}

// The wrapped errors are part of the message, so they are not also the `source` (see `Io`).
#[cfg(feature = "gpu")]
impl From<wgpu::RequestDeviceError> for Error {
    fn from(e: wgpu::RequestDeviceError) -> Self {
        Error::RequestDevice(e)
    }
}

impl From<image::ImageError> for Error {
    fn from(e: image::ImageError) -> Self {
        Error::Image(e)
    }
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn param(name: &'static str, reason: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name,
            reason: reason.into(),
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            error: source,
        }
    }
}

/// Reserves room for `bytes` more bytes in `v` without aborting: a failure (or a size that
/// does not fit the address space) is an [`Error::OutOfMemory`] naming `what` and the bytes.
pub(crate) fn try_reserve<T>(v: &mut Vec<T>, bytes: u64, what: &str) -> Result<()> {
    let oom = || Error::OutOfMemory {
        what: what.to_string(),
        bytes,
    };
    let n = usize::try_from(bytes / std::mem::size_of::<T>().max(1) as u64).map_err(|_| oom())?;
    v.try_reserve_exact(n).map_err(|_| oom())
}
