//! Reading volumes from files: raw bricks, NRRD and NIfTI-1.
//!
//! Every reader returns a [`Volume`] whose samples are x fastest, then y, then z, in the file's
//! native sample type where volslice has one ([`ScalarType`]).
//!
//! Bad files give [`Error::VolumeFormat`] naming the file and the problem. Readers never trust a
//! header's sizes: the voxel count is checked against [`MAX_VOXELS`]
//! and the byte count against what the file holds *before* the samples are allocated, and
//! compressed data is decompressed with a limit one byte past what the header promises.
//!
//! Each reader also reads from memory, through the same parser: [`read_nrrd_bytes`],
//! [`read_nrrd_detached_bytes`] (a header and its data file's bytes), [`read_nifti_bytes`]
//! (`.nii` or `.nii.gz`) and [`read_raw_bytes`] (or [`RawSpec::read_bytes`]) take a name, which
//! stands for the file in messages, and the file's bytes. (Transfer functions:
//! [`TransferFunction::from_json_bytes`](crate::TransferFunction::from_json_bytes).)
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! let head = volslice::io::read_volume("head.nii.gz")?;
//! println!("{:?} voxels, spacing {}", head.dims(), head.spacing());
//! # Ok(())
//! # }
//! ```

mod nifti;
mod nrrd;
pub mod output;
mod raw;

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};
use crate::scene::volume::{checked_voxel_count, ScalarData, ScalarType, Volume, MAX_VOXELS};

pub use self::nifti::{read_nifti, read_nifti_bytes};
pub use self::nrrd::{read_nrrd, read_nrrd_bytes, read_nrrd_detached_bytes};
pub use self::raw::{read_raw, read_raw_bytes, RawSpec};

/// Byte order of multi-byte samples in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Endian {
    /// Least significant byte first (x86, ARM, and most files written today).
    #[default]
    Little,
    /// Most significant byte first.
    Big,
}

impl Endian {
    /// The byte order of the machine running this code.
    pub fn native() -> Endian {
        if cfg!(target_endian = "big") {
            Endian::Big
        } else {
            Endian::Little
        }
    }
}

/// Reads a volume, choosing the format from the file name: `.nrrd` and `.nhdr` (NRRD),
/// `.nii` and `.nii.gz` (NIfTI-1). The comparison ignores case.
///
/// Raw bricks carry no header, so they are not read here: use [`read_raw`] or [`RawSpec`].
pub fn read_volume(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        read_nrrd(path)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        read_nifti(path)
    } else if name.ends_with(".raw") {
        Err(format_err(
            path,
            "a raw brick has no header: give its dims, type, spacing and byte order \
             (io::read_raw, or a RawSpec such as `256x256x128:u16:1x1x2:little`)",
        ))
    } else {
        Err(format_err(
            path,
            "unknown file type: volslice reads .nrrd, .nhdr, .nii and .nii.gz \
             (and raw bricks through io::read_raw)",
        ))
    }
}

/// A format error on `path`. Readers quote file content in `reason` (a header line, a field's
/// value, a magic), so its control characters and undecodable bytes are escaped here: the
/// message stays one readable line whatever the file holds.
pub(crate) fn format_err(path: &Path, reason: impl Into<String>) -> Error {
    Error::VolumeFormat {
        path: path.to_path_buf(),
        reason: quote(&reason.into()),
    }
}

/// Quotes text taken from a file for a message: control characters (NUL, CR, escape, ...)
/// and the replacement characters of invalid UTF-8 are escaped, so a message stays one
/// readable line whatever the file holds.
pub(crate) fn quote(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() || c == '\u{fffd}' {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Moves a volume-level complaint (bad dims, bad spacing, NaN samples) onto the file it came
/// from, so the user learns which file is wrong.
fn in_file(path: &Path, e: Error) -> Error {
    match e {
        Error::InvalidVolume(reason) => format_err(path, reason),
        e => e,
    }
}

/// `Volume::new`, with its complaints naming the file.
pub(crate) fn new_volume(
    path: &Path,
    dims: [u32; 3],
    spacing: [f64; 3],
    data: ScalarData,
) -> Result<Volume> {
    Volume::new(dims, spacing, data).map_err(|e| in_file(path, e))
}

/// Bytes the samples of `dims` take in `ty`, refusing zero and absurd dims before anything is
/// allocated.
pub(crate) fn expected_bytes(path: &Path, dims: [u32; 3], ty: ScalarType) -> Result<u64> {
    let n = voxel_count(path, dims)?;
    // At most 2^32 voxels of at most 8 bytes: no overflow.
    Ok(n * ty.size() as u64)
}

/// [`checked_voxel_count`] with its complaints naming the file, for any three u32 sizes: their
/// product is taken exactly (in u128), since in u64 three sizes near 2^32 overflow (a panic
/// with overflow checks; without them a product wrapped below the limit would pass it).
pub(crate) fn voxel_count(path: &Path, dims: [u32; 3]) -> Result<u64> {
    let exact: u128 = dims.iter().map(|&d| u128::from(d)).product();
    if exact > u128::from(MAX_VOXELS) {
        return Err(format_err(
            path,
            format!(
                "dims {}x{}x{} ask for {exact} voxels, more than the {MAX_VOXELS} volslice accepts",
                dims[0], dims[1], dims[2]
            ),
        ));
    }
    checked_voxel_count(dims).map_err(|e| in_file(path, e))
}

pub(crate) fn scalar_type_name(ty: ScalarType) -> &'static str {
    match ty {
        ScalarType::U8 => "u8",
        ScalarType::U16 => "u16",
        ScalarType::I16 => "i16",
        ScalarType::F32 => "f32",
    }
}

/// Opens a volume or data file after checking that it is a regular file, and returns it with
/// its length.
///
/// A FIFO, a socket or a device (`/dev/zero`, a terminal) would block in `open()` or never end,
/// so it is refused from its metadata, before it is opened. The metadata is checked again on
/// the open handle, so a file swapped between the two checks is refused too.
pub(crate) fn open_regular(path: &Path) -> Result<(File, u64)> {
    open_regular_as(path, "volumes", |reason| format_err(path, reason))
}

/// [`open_regular`] for files other than volumes: the refusal says volslice reads `what`
/// (plural) from regular files only, and `error` turns that reason into the caller's error.
pub(crate) fn open_regular_as(
    path: &Path,
    what: &str,
    error: impl Fn(String) -> Error,
) -> Result<(File, u64)> {
    let check = |meta: &std::fs::Metadata| match regular_kind(meta) {
        None => Ok(()),
        Some(kind) => Err(error(format!(
            "not a regular file ({kind}); volslice reads {what} from regular files only"
        ))),
    };
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    check(&meta)?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let meta = file.metadata().map_err(|e| Error::io(path, e))?;
    check(&meta)?;
    Ok((file, meta.len()))
}

/// `None` for a regular file, else what it is.
fn regular_kind(meta: &std::fs::Metadata) -> Option<&'static str> {
    if meta.is_file() {
        None
    } else if meta.is_dir() {
        Some("a directory")
    } else {
        Some(file_kind(meta))
    }
}

#[cfg(unix)]
fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

#[cfg(not(unix))]
fn file_kind(_: &std::fs::Metadata) -> &'static str {
    "not a plain file"
}

/// A zeroed buffer of `n` bytes, or an error instead of an abort when memory is short.
pub(crate) fn alloc_bytes(path: &Path, n: u64) -> Result<Vec<u8>> {
    let len = usize::try_from(n)
        .map_err(|_| format_err(path, format!("{n} bytes of samples do not fit in memory")))?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        format_err(
            path,
            format!("cannot allocate {n} bytes for the samples (out of memory)"),
        )
    })?;
    v.resize(len, 0);
    Ok(v)
}

/// The most bytes past the samples a compressed stream may hold when extra bytes are allowed
/// (or as many as the samples, if more).
pub(crate) const MAX_TRAILING: u64 = 64 << 20;

/// Reads exactly `expected` bytes from a stream whose length is not known up front (gzip).
///
/// Reads at most `expected + 1` bytes, so a stream that holds more than the header says is
/// noticed without reading it all; `what` names the stream in messages ("gzip data"). With
/// `allow_extra`, the bytes past the samples are read (and dropped) to the end of the stream,
/// so its checksum is checked, up to [`MAX_TRAILING`] bytes or as many as the samples, whichever
/// is more; a stream longer than that is refused rather than decompressed for ever. The
/// buffer grows with the data actually read, so a header that lies about its size cannot make
/// this allocate more than the stream delivers.
pub(crate) fn read_stream_exact(
    path: &Path,
    reader: impl Read,
    expected: u64,
    what: &str,
    allow_extra: bool,
) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    let mut reader = reader.take(expected.saturating_add(1));
    let got = reader
        .read_to_end(&mut buf)
        .map_err(|e| stream_err(path, what, e))? as u64;
    if got < expected {
        return Err(format_err(
            path,
            format!(
                "truncated: the header needs {expected} bytes of samples, but the {what} \
                 holds only {got}"
            ),
        ));
    }
    if got > expected {
        if !allow_extra {
            return Err(format_err(
                path,
                format!(
                    "the {what} holds more than the {expected} bytes of samples the header \
                     describes; its sizes or type are probably wrong"
                ),
            ));
        }
        buf.truncate(expected as usize);
        let limit = expected.max(MAX_TRAILING);
        // `got` counted the first byte past the samples.
        let mut rest = reader.into_inner();
        let drained = std::io::copy(&mut rest.by_ref().take(limit), &mut std::io::sink())
            .map_err(|e| stream_err(path, what, e))?
            + 1;
        if drained > limit {
            return Err(format_err(
                path,
                format!(
                    "the {what} holds more than {limit} bytes past the {expected} bytes of \
                     samples the header describes; its sizes or type are probably wrong"
                ),
            ));
        }
    }
    Ok(buf)
}

/// An I/O error while decoding a stream: corrupt compressed data is a format problem, not an
/// I/O one.
pub(crate) fn stream_err(path: &Path, what: &str, e: std::io::Error) -> Error {
    match e.kind() {
        std::io::ErrorKind::InvalidData
        | std::io::ErrorKind::InvalidInput
        | std::io::ErrorKind::UnexpectedEof => {
            format_err(path, format!("the {what} is corrupt: {e}"))
        }
        _ => Error::io(path, e),
    }
}

/// Samples from bytes in the given order. `bytes.len()` must be a multiple of the sample size;
/// a trailing partial sample is ignored.
/// Reads `n` samples of `ty` in `endian` order from `reader` straight into the vector the
/// volume keeps (allocated fallibly, an error naming `path` and the bytes when it cannot be),
/// swapping bytes in place where the file's order is not the machine's: one copy of the data in
/// memory, where reading bytes and decoding them ([`decode_samples`]) holds two.
pub(crate) fn read_samples(
    path: &Path,
    reader: &mut impl std::io::Read,
    n: u64,
    ty: ScalarType,
    endian: Endian,
) -> Result<ScalarData> {
    fn typed<T: bytemuck::Pod + Default>(
        path: &Path,
        reader: &mut impl std::io::Read,
        n: u64,
        swap: impl Fn(T) -> T,
        foreign: bool,
    ) -> Result<Vec<T>> {
        let bytes = n.saturating_mul(std::mem::size_of::<T>() as u64);
        let len = usize::try_from(n).map_err(|_| {
            format_err(
                path,
                format!("{bytes} bytes of samples do not fit in memory"),
            )
        })?;
        let mut v: Vec<T> = Vec::new();
        v.try_reserve_exact(len).map_err(|_| {
            format_err(
                path,
                format!("cannot allocate {bytes} bytes for the samples (out of memory)"),
            )
        })?;
        v.resize(len, T::default());
        reader
            .read_exact(bytemuck::cast_slice_mut(&mut v))
            .map_err(|e| Error::io(path, e))?;
        if foreign {
            v.iter_mut().for_each(|x| *x = swap(*x));
        }
        Ok(v)
    }
    let foreign = (endian == Endian::Big) != cfg!(target_endian = "big");
    Ok(match ty {
        ScalarType::U8 => ScalarData::U8(typed(path, reader, n, |x: u8| x, false)?),
        ScalarType::U16 => ScalarData::U16(typed(path, reader, n, u16::swap_bytes, foreign)?),
        ScalarType::I16 => ScalarData::I16(typed(path, reader, n, i16::swap_bytes, foreign)?),
        ScalarType::F32 => ScalarData::F32(typed(
            path,
            reader,
            n,
            |x: f32| f32::from_bits(x.to_bits().swap_bytes()),
            foreign,
        )?),
    })
}

pub(crate) fn decode_samples(bytes: Vec<u8>, ty: ScalarType, endian: Endian) -> ScalarData {
    fn words<const N: usize, T>(bytes: &[u8], f: impl Fn([u8; N]) -> T) -> Vec<T> {
        bytes
            .chunks_exact(N)
            .map(|c| {
                let mut a = [0u8; N];
                a.copy_from_slice(c);
                f(a)
            })
            .collect()
    }
    let big = endian == Endian::Big;
    match ty {
        ScalarType::U8 => ScalarData::U8(bytes),
        ScalarType::U16 => ScalarData::U16(words(&bytes, |a| {
            if big {
                u16::from_be_bytes(a)
            } else {
                u16::from_le_bytes(a)
            }
        })),
        ScalarType::I16 => ScalarData::I16(words(&bytes, |a| {
            if big {
                i16::from_be_bytes(a)
            } else {
                i16::from_le_bytes(a)
            }
        })),
        ScalarType::F32 => ScalarData::F32(words(&bytes, |a| {
            if big {
                f32::from_be_bytes(a)
            } else {
                f32::from_le_bytes(a)
            }
        })),
    }
}
