//! Reading volumes from files: raw bricks, NRRD, NIfTI-1, VTK image data (`.vti`) and
//! (feature `dicom`) DICOM series.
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
//! (`.nii` or `.nii.gz`), [`read_vti_bytes`] and [`read_raw_bytes`] (or [`RawSpec::read_bytes`]) take a name, which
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

#[cfg(feature = "dicom")]
mod dicom;
#[cfg(feature = "zarr")]
pub mod lod;
mod nifti;
mod nrrd;
pub mod output;
mod raw;
mod vti;
mod window;
#[cfg(feature = "zarr")]
mod zarr;

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};
pub(crate) use crate::files::{open_regular_as, quote};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{
    checked_voxel_count, ScalarData, ScalarType, Volume, VoxelBox, MAX_VOXELS,
};

#[cfg(feature = "dicom")]
pub use self::dicom::{
    choose_dicom_series, list_dicom_series, read_dicom, read_dicom_bytes, read_dicom_info,
    read_dicom_window, DicomSeries, IN_PLANE_TOLERANCE, SLICE_GAP_TOLERANCE,
    SLICE_JITTER_TOLERANCE,
};
pub use self::nifti::{read_nifti, read_nifti_bytes};
pub use self::nrrd::{
    read_nrrd, read_nrrd_bytes, read_nrrd_detached_bytes, read_segment_table_bytes,
};
pub use self::raw::{read_raw, read_raw_bytes, RawSpec};
pub use self::vti::{read_vti, read_vti_bytes};
#[cfg(feature = "zarr")]
pub use self::zarr::{
    read_ome_zarr, read_ome_zarr_info, write_ome_zarr, write_ome_zarr_from, OmeZarrAxis,
    OmeZarrInfo, OmeZarrLevel, ZarrSelection, ZarrWriteOptions,
};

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

/// The formats [`read_volume`] tells apart by a file's name.
enum Format {
    Dicom,
    Nrrd,
    Nifti,
    Vti,
    /// A folder holding a Zarr group (feature `zarr`).
    OmeZarr,
}

thread_local! {
    /// How deep this thread is inside a decoder call whose panics the reader turns into an
    /// error ([`dicom`]'s `guarded`).
    static GUARDED: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Runs `f`, a call into a dependency that may panic on damaged input, with its panic caught
/// by the caller: marks the thread so that [`quiet_guarded_panics`]'s hook stays silent.
#[cfg_attr(not(feature = "dicom"), allow(dead_code))]
pub(crate) fn while_guarded<T>(f: impl FnOnce() -> T) -> T {
    struct Depth;
    impl Drop for Depth {
        fn drop(&mut self) {
            GUARDED.with(|g| g.set(g.get() - 1));
        }
    }
    GUARDED.with(|g| g.set(g.get() + 1));
    let _depth = Depth;
    f()
}

/// Installs a panic hook that prints nothing for a panic the readers catch and report as an
/// error themselves (a DICOM decoder failing on a damaged file: the error names the file and
/// carries the panic's message), and defers to the previous hook for every other panic. The
/// command line installs it, so that a damaged file gives one clean error line, never
/// `thread 'main' panicked at ...`; an embedding application may too.
pub fn quiet_guarded_panics() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if GUARDED.with(|g| g.get()) == 0 {
            previous(info);
        }
    }));
}

/// The label table a volume file's header names: a 3D Slicer segmentation's (`.seg.nrrd`,
/// [`read_segment_table_bytes`] for what is read), `Ok(None)` for a NRRD without segments and
/// for every other format. What `--labels auto`, `inspect` and the viewer's dropped files ask.
pub fn read_segment_table(
    path: impl AsRef<Path>,
) -> Result<Option<crate::scene::labels::LabelTable>> {
    let path = path.as_ref();
    match format_of(path) {
        Ok(Format::Nrrd) => nrrd::read_segment_table(path),
        _ => Ok(None),
    }
}

/// True for a file with DICOM's preamble (`DICM` at byte 128), whatever its name: archives and
/// scanners write files without extensions (UIDs, `IM0001`).
fn has_dicom_preamble(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 132];
    path.is_file()
        && std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(&mut head))
            .is_ok_and(|_| &head[128..] == b"DICM")
}

/// The DICOM format, where this build reads it.
fn dicom_format(path: &Path) -> Result<Format> {
    if cfg!(feature = "dicom") {
        return Ok(Format::Dicom);
    }
    Err(format_err(
        path,
        "a DICOM series (a folder or a .dcm file), but this build of volslice lacks DICOM \
         support: build it with the cargo feature `dicom`",
    ))
}

/// The format of `path` by its name or, for a file without a known extension, DICOM's
/// preamble (see [`read_volume`]), or the error saying why it has none.
fn format_of(path: &Path) -> Result<Format> {
    // A path that is not there is said so, whatever its name (a missing `.zarr` folder or
    // extensionless file would otherwise read as an unknown type).
    std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if path.is_dir() && (name.ends_with(".zarr") || zarr_store(path)) {
        return Ok(Format::OmeZarr);
    }
    if path.is_dir() || name.ends_with(".dcm") {
        return dicom_format(path);
    }
    if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        Ok(Format::Nrrd)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        Ok(Format::Nifti)
    } else if name.ends_with(".vti") {
        Ok(Format::Vti)
    } else if name.ends_with(".raw") {
        Err(format_err(
            path,
            "a raw brick has no header: give its dims, type, spacing and byte order \
             (io::read_raw, or a RawSpec such as `256x256x128:u16:1x1x2:little`)",
        ))
    } else if has_dicom_preamble(path) {
        dicom_format(path)
    } else {
        Err(format_err(
            path,
            "unknown file type: volslice reads .nrrd, .nhdr, .nii, .nii.gz and .vti, DICOM \
             series (a folder, a .dcm file, or a file with DICOM's preamble), OME-Zarr stores \
             (a folder named .zarr or holding a Zarr group), and raw bricks through \
             io::read_raw",
        ))
    }
}

/// Reads a volume, choosing the format from the file name: `.nrrd` and `.nhdr` (NRRD),
/// `.nii` and `.nii.gz` (NIfTI-1), `.vti` (VTK XML image data), and a folder or a `.dcm` file
/// (a DICOM series with the feature `dicom`: `read_dicom(path, None)`, which reads the largest
/// of several series in a folder, with a warning). The comparison ignores case.
///
/// Raw bricks carry no header, so they are not read here: use [`read_raw`] or [`RawSpec`].
pub fn read_volume(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    match format_of(path)? {
        #[cfg(feature = "dicom")]
        Format::Dicom => read_dicom(path, None),
        #[cfg(not(feature = "dicom"))]
        Format::Dicom => unreachable_dicom(path),
        Format::Nrrd => read_nrrd(path),
        Format::Nifti => read_nifti(path),
        Format::Vti => read_vti(path),
        #[cfg(feature = "zarr")]
        Format::OmeZarr => read_ome_zarr(path, ZarrSelection::default()),
        #[cfg(not(feature = "zarr"))]
        Format::OmeZarr => Err(no_zarr(path)),
    }
}

/// The size a Linux `/proc` file gives in kB for `key` (`VmRSS`, `VmHWM` of
/// `/proc/self/status`, `MemTotal` of `/proc/meminfo`), in bytes; `None` where the file or the
/// key is missing (other systems).
pub fn proc_kb_bytes(file: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    text.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse::<u64>()
        .ok()
        .map(|kb| kb * 1024)
}

/// Whether `path` is what [`read_volume`] reads as an OME-Zarr store (a folder named `.zarr`
/// or holding a Zarr group at its root).
pub fn is_ome_zarr(path: impl AsRef<Path>) -> bool {
    matches!(format_of(path.as_ref()), Ok(Format::OmeZarr))
}

/// Whether `path` (a folder) holds a Zarr group at its root.
fn zarr_store(path: &Path) -> bool {
    ["zarr.json", ".zgroup", ".zattrs"]
        .iter()
        .any(|f| path.join(f).is_file())
}

/// The error for an OME-Zarr store without the feature `zarr`.
#[cfg(not(feature = "zarr"))]
fn no_zarr(path: &Path) -> Error {
    format_err(
        path,
        "an OME-Zarr store: this build of volslice lacks the `zarr` feature",
    )
}

/// Reads the voxels of `window` alone from a volume file (the formats of [`read_volume`]):
/// what `read_volume(path)?.window(window)` returns, the same dims, spacing, orientation,
/// sample type and samples, but with the window's own value range (widen it with
/// [`Volume::with_value_range`] to the whole volume's, so that every part normalises alike),
/// and reading only what the window needs. This is how one process of a sort-last renderer
/// reads its part (and apron) of a volume too large for one.
///
/// - NRRD with `encoding: raw` (attached, or detached with `data file:`; `byte skip` and
///   `line skip` as [`read_nrrd`] reads them) and uncompressed NIfTI-1 (`.nii`): the header
///   is parsed, then each row of the window (its x-run at each y and z) is read after a seek,
///   a run of whole rows or slices in one read where the window spans x, or x and y (a
///   z-slab is one read);
/// - gzip data (NRRD `encoding: gzip`, `.nii.gz`): decompressed from the start, the bytes
///   before and between the window's rows dropped as they come, stopping after its last row:
///   memory holds the window, not the file. The gzip checksum (and what follows the samples)
///   is checked only when the window reaches the samples' end;
/// - DICOM series: see [`read_dicom_window`];
/// - VTK image data (`.vti`): read whole, then cropped (its XML and compressed blocks are
///   parsed in memory anyway).
///
/// Samples are converted exactly as the whole-file readers convert them (byte order, NIfTI
/// `scl_slope` and `scl_inter`, widened types). A file cut short is an error (naming the file
/// and the byte offset the window needs) only when the window's bytes are missing: a window in
/// the part that is there reads, as the whole file would not. A longer file than the header
/// describes is refused as [`read_volume`] refuses it.
///
/// An empty window, or one that reaches past the volume's dims, is
/// [`Error::InvalidParameter`] naming the window and the dims.
///
/// ```no_run
/// use volslice::scene::volume::VoxelBox;
/// # fn main() -> volslice::Result<()> {
/// let info = volslice::io::read_volume_info("ct.nii.gz")?;
/// let [nx, ny, nz] = info.dims;
/// // The upper half along z, and one slice of apron below it.
/// let part = VoxelBox { lo: [0, 0, nz / 2 - 1], hi: [nx, ny, nz] };
/// let mine = volslice::io::read_volume_window("ct.nii.gz", part)?;
/// assert_eq!(mine.held(), part);
/// # Ok(())
/// # }
/// ```
pub fn read_volume_window(path: impl AsRef<Path>, window: VoxelBox) -> Result<Volume> {
    let path = path.as_ref();
    match format_of(path)? {
        #[cfg(feature = "dicom")]
        Format::Dicom => read_dicom_window(path, None, window),
        #[cfg(not(feature = "dicom"))]
        Format::Dicom => unreachable_dicom(path),
        Format::Nrrd => nrrd::read_nrrd_window(path, window),
        Format::Nifti => nifti::read_nifti_window(path, window),
        Format::Vti => {
            let whole = read_vti(path)?;
            window::check_window(path, whole.dims(), window)?;
            window::window_volume(
                path,
                whole.dims(),
                whole.spacing().to_array(),
                window,
                whole.window(window)?.data().clone(),
                whole.orientation().copied(),
            )
        }
        #[cfg(feature = "zarr")]
        Format::OmeZarr => zarr::read_ome_zarr_window(path, window),
        #[cfg(not(feature = "zarr"))]
        Format::OmeZarr => Err(no_zarr(path)),
    }
}

/// What a volume file holds, from its header: enough to split it into parts before any
/// process reads its samples ([`read_volume_window`]).
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeInfo {
    /// Voxels along x, y, z.
    pub dims: [u32; 3],
    /// Voxel spacing in world units.
    pub spacing: [f64; 3],
    /// The type the samples have once read (after the readers' conversions: a scaled NIfTI
    /// file's are `f32`).
    pub scalar_type: ScalarType,
    /// The volume's placement in the patient frame, where the file gives one.
    pub orientation: Option<Orientation>,
}

impl VolumeInfo {
    /// The dims, spacing, sample type and orientation of a volume read whole.
    pub fn of(volume: &Volume) -> VolumeInfo {
        VolumeInfo {
            dims: volume.dims(),
            spacing: volume.spacing().to_array(),
            scalar_type: volume.data().scalar_type(),
            orientation: volume.orientation().copied(),
        }
    }
}

/// What a volume file holds ([`VolumeInfo`]), from its header alone where the format allows:
/// NRRD and NIfTI-1 (`.nii.gz`: its first bytes decompressed) read only their header, and
/// neither checks the samples. A `.vti` file is parsed whole but its samples are not decoded;
/// a DICOM series: see [`read_dicom_info`]. Equals what [`read_volume`] reads, for any file
/// that reads.
pub fn read_volume_info(path: impl AsRef<Path>) -> Result<VolumeInfo> {
    let path = path.as_ref();
    match format_of(path)? {
        #[cfg(feature = "dicom")]
        Format::Dicom => read_dicom_info(path, None),
        #[cfg(not(feature = "dicom"))]
        Format::Dicom => unreachable_dicom(path),
        Format::Nrrd => nrrd::read_nrrd_info(path),
        Format::Nifti => nifti::read_nifti_info(path),
        Format::Vti => vti::read_vti_info(path),
        #[cfg(feature = "zarr")]
        Format::OmeZarr => zarr::read_ome_zarr_volume_info(path),
        #[cfg(not(feature = "zarr"))]
        Format::OmeZarr => Err(no_zarr(path)),
    }
}

/// What to read at a path besides what its name says: a raw brick's spec (`--raw`; raw bricks
/// carry no header), or which DICOM series of a folder (`--series`, a SeriesInstanceUID).
/// Neither: the file as [`read_volume`] reads it. The command line's `--raw` and `--series`,
/// Python's `raw=` and `series=`, and [`crate::inspect`] read through it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Source<'a> {
    /// A [`RawSpec`] (`256x256x128:u16:1x1x2:little`): the file is a raw brick. Wins over
    /// `series`.
    pub raw: Option<&'a str>,
    /// The SeriesInstanceUID of the series to read from a DICOM folder.
    pub series: Option<&'a str>,
}

impl Source<'_> {
    /// The volume at `path`.
    pub fn read(&self, path: impl AsRef<Path>) -> Result<Volume> {
        let path = path.as_ref();
        match (self.raw, self.series) {
            (Some(spec), _) => spec.parse::<RawSpec>()?.read(path),
            #[cfg(feature = "dicom")]
            (None, Some(uid)) => read_dicom(path, Some(uid)),
            #[cfg(not(feature = "dicom"))]
            (None, Some(_)) => Err(no_dicom_series()),
            (None, None) => read_volume(path),
        }
    }

    /// What [`Source::read`] would read, by its header ([`read_volume_info`]).
    pub fn info(&self, path: impl AsRef<Path>) -> Result<VolumeInfo> {
        let path = path.as_ref();
        match (self.raw, self.series) {
            (Some(spec), _) => Ok(spec.parse::<RawSpec>()?.info()),
            #[cfg(feature = "dicom")]
            (None, Some(uid)) => read_dicom_info(path, Some(uid)),
            #[cfg(not(feature = "dicom"))]
            (None, Some(_)) => Err(no_dicom_series()),
            (None, None) => read_volume_info(path),
        }
    }

    /// The `window` of what [`Source::read`] would read, reading only what the window needs
    /// where the format allows ([`read_volume_window`]).
    pub fn read_window(&self, path: impl AsRef<Path>, window: VoxelBox) -> Result<Volume> {
        let path = path.as_ref();
        match (self.raw, self.series) {
            (Some(spec), _) => spec.parse::<RawSpec>()?.read_window(path, window),
            #[cfg(feature = "dicom")]
            (None, Some(uid)) => read_dicom_window(path, Some(uid), window),
            #[cfg(not(feature = "dicom"))]
            (None, Some(_)) => Err(no_dicom_series()),
            (None, None) => read_volume_window(path, window),
        }
    }
}

/// A series asked for without the feature `dicom`.
#[cfg(not(feature = "dicom"))]
fn no_dicom_series() -> Error {
    Error::InvalidParameter {
        name: "series",
        reason: "this build of volslice lacks DICOM support: build it with the cargo feature \
                 `dicom`"
            .into(),
    }
}

/// [`format_of`] refuses DICOM without the feature: never reached.
#[cfg(not(feature = "dicom"))]
fn unreachable_dicom<T>(path: &Path) -> Result<T> {
    Err(format_err(path, "DICOM support is not built in"))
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

/// Moves a volume-level complaint (bad dims, bad spacing, NaN samples) onto the file it came
/// from, so the user learns which file is wrong.
fn in_file(path: &Path, e: Error) -> Error {
    match e {
        Error::InvalidVolume(reason) => format_err(path, reason),
        e => e,
    }
}

/// [`in_file`] for a complaint about one field of the file (a sheared orientation, say):
/// `what` (the field as written) leads the reason.
pub(crate) fn in_field(path: &Path, what: &str, e: Error) -> Error {
    match e {
        Error::InvalidVolume(reason) => format_err(path, format!("{what}: {reason}")),
        e => e,
    }
}

/// `Volume::new`, with its complaints naming the file.
pub(crate) fn new_volume(
    path: &Path,
    dims: [u32; 3],
    spacing: [f64; 3],
    data: ScalarData,
    orientation: Option<Orientation>,
) -> Result<Volume> {
    let volume = Volume::new(dims, spacing, data).map_err(|e| in_file(path, e))?;
    Ok(match orientation {
        Some(o) => volume.with_orientation(o),
        None => volume,
    })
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

/// Opens a volume or data file after checking that it is a regular file, and returns it with
/// its length.
///
/// A FIFO, a socket or a device (`/dev/zero`, a terminal) would block in `open()` or never end,
/// so it is refused from its metadata, before it is opened. The metadata is checked again on
/// the open handle, so a file swapped between the two checks is refused too.
pub(crate) fn open_regular(path: &Path) -> Result<(File, u64)> {
    open_regular_as(path, "volumes", |reason| format_err(path, reason))
}

/// The most bytes past the samples a compressed stream may hold when extra bytes are allowed
/// (or as many as the samples, if more).
pub(crate) const MAX_TRAILING: u64 = 64 << 20;

/// What a stream may hold past its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Trailing {
    /// Nothing: more bytes mean the header's sizes or type are wrong.
    Refuse,
    /// Anything: the bytes are not read (padding after a plain file's samples).
    Ignore,
    /// Up to [`MAX_TRAILING`] bytes or as many as the samples, whichever is more, read and
    /// dropped to the end of the stream so that a gzip checksum is checked; a stream longer
    /// than that is refused rather than decompressed for ever.
    Drain,
}

/// A sample type as files store it: plain old data whose bytes can be swapped.
pub(crate) trait Sample: bytemuck::Pod {
    /// The value with its bytes in the other order.
    fn swap(self) -> Self;
    /// The value as an `f64` (the nearest one for 64-bit integers).
    fn to_f64(self) -> f64;
}

macro_rules! int_sample {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            fn swap(self) -> Self {
                self.swap_bytes()
            }
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    )*};
}
int_sample!(u8, i8, u16, i16, u32, i32, u64, i64);

impl Sample for f32 {
    fn swap(self) -> Self {
        f32::from_bits(self.to_bits().swap_bytes())
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Sample for f64 {
    fn swap(self) -> Self {
        f64::from_bits(self.to_bits().swap_bytes())
    }
    fn to_f64(self) -> f64 {
        self
    }
}

/// `n` samples (`bytes` of them) as a vector length, or an error naming the bytes.
fn sample_len(path: &Path, n: u64, bytes: u64) -> Result<usize> {
    usize::try_from(n).map_err(|_| {
        format_err(
            path,
            format!("{bytes} bytes of samples do not fit in memory"),
        )
    })
}

/// The error of a failed allocation for `bytes` of samples: a message, not an abort.
fn out_of_memory(path: &Path, bytes: u64) -> Error {
    format_err(
        path,
        format!("cannot allocate {bytes} bytes for the samples (out of memory)"),
    )
}

/// Bytes of a stream decoded per step by [`read_stream_samples`].
const STREAM_CHUNK: usize = 1 << 20;

/// Reads `n` samples of `S` in `endian` order from a stream (gzip data, or a plain file after
/// its header) into the vector the volume keeps, each converted by `convert` as it arrives:
/// one copy of the data in memory (and a 1 MiB buffer), whatever the conversion.
///
/// The vector grows with the data actually read (doubling, up to `n`), so a header that lies
/// about its size cannot make this allocate more than the stream delivers; an allocation that
/// fails is an error naming the bytes, not an abort. `what` names the stream in messages ("gzip
/// data"); `trailing` says what may follow the samples.
pub(crate) fn read_stream_samples<S: Sample, T>(
    path: &Path,
    mut reader: impl Read,
    n: u64,
    endian: Endian,
    what: &str,
    trailing: Trailing,
    convert: impl Fn(S) -> T,
) -> Result<Vec<T>> {
    let size = std::mem::size_of::<S>();
    let expected = n.saturating_mul(size as u64);
    let len = sample_len(path, n, expected)?;
    let foreign = endian != Endian::native();
    let mut chunk = vec![S::zeroed(); (STREAM_CHUNK / size).max(1)];
    let mut out: Vec<T> = Vec::new();
    while out.len() < len {
        let want = (len - out.len()).min(chunk.len());
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut chunk[..want]);
        let got = fill(&mut reader, bytes).map_err(|e| stream_err(path, what, e))?;
        if got < bytes.len() {
            let read = (out.len() * size + got) as u64;
            return Err(format_err(
                path,
                format!(
                    "truncated: the header needs {expected} bytes of samples, but the {what} \
                     holds only {read}"
                ),
            ));
        }
        if out.capacity() - out.len() < want {
            // Doubling, never past `n`: the vector ends exactly as long as the samples.
            let more = want.max(out.capacity().min(len - out.len()));
            out.try_reserve_exact(more)
                .map_err(|_| out_of_memory(path, expected))?;
        }
        out.extend(chunk[..want].iter().map(|&s| {
            let s = if foreign { s.swap() } else { s };
            convert(s)
        }));
    }
    if trailing != Trailing::Ignore {
        check_trailing(path, reader, expected, what, trailing == Trailing::Drain)?;
    }
    Ok(out)
}

/// Reads into `buf` until it is full or the stream ends; the bytes read.
fn fill(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// The bytes past `expected` samples: none, or (with `drain`) a bounded number read to the end
/// of the stream ([`Trailing::Drain`]).
fn check_trailing(
    path: &Path,
    mut reader: impl Read,
    expected: u64,
    what: &str,
    drain: bool,
) -> Result<()> {
    let mut byte = [0u8; 1];
    if fill(&mut reader, &mut byte).map_err(|e| stream_err(path, what, e))? == 0 {
        return Ok(());
    }
    if !drain {
        return Err(format_err(
            path,
            format!(
                "the {what} holds more than the {expected} bytes of samples the header \
                 describes; its sizes or type are probably wrong"
            ),
        ));
    }
    let limit = expected.max(MAX_TRAILING);
    // The byte just read counts.
    let drained = std::io::copy(&mut reader.take(limit), &mut std::io::sink())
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
    Ok(())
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

/// Reads `n` samples of `ty` in `endian` order from `reader` straight into the vector the
/// volume keeps (allocated fallibly, an error naming `path` and the bytes when it cannot be),
/// swapping bytes in place where the file's order is not the machine's: one copy of the data in
/// memory. For a file whose length is known (the caller has checked it holds the samples);
/// streams go through [`read_stream_samples`].
pub(crate) fn read_samples(
    path: &Path,
    reader: &mut impl std::io::Read,
    n: u64,
    ty: ScalarType,
    endian: Endian,
) -> Result<ScalarData> {
    fn typed<T: Sample>(
        path: &Path,
        reader: &mut impl std::io::Read,
        n: u64,
        endian: Endian,
    ) -> Result<Vec<T>> {
        let bytes = n.saturating_mul(std::mem::size_of::<T>() as u64);
        let len = sample_len(path, n, bytes)?;
        let mut v: Vec<T> = Vec::new();
        v.try_reserve_exact(len)
            .map_err(|_| out_of_memory(path, bytes))?;
        v.resize(len, T::zeroed());
        reader
            .read_exact(bytemuck::cast_slice_mut(&mut v))
            .map_err(|e| Error::io(path, e))?;
        if endian != Endian::native() {
            v.iter_mut().for_each(|x| *x = x.swap());
        }
        Ok(v)
    }
    Ok(match ty {
        ScalarType::U8 => ScalarData::U8(typed(path, reader, n, endian)?),
        ScalarType::U16 => ScalarData::U16(typed(path, reader, n, endian)?),
        ScalarType::I16 => ScalarData::I16(typed(path, reader, n, endian)?),
        ScalarType::F32 => ScalarData::F32(typed(path, reader, n, endian)?),
    })
}

/// [`read_stream_samples`] for samples kept as they are stored, `n` of `ty`.
pub(crate) fn read_stream_scalars(
    path: &Path,
    reader: impl Read,
    n: u64,
    ty: ScalarType,
    endian: Endian,
    what: &str,
    trailing: Trailing,
) -> Result<ScalarData> {
    fn same<T>(x: T) -> T {
        x
    }
    Ok(match ty {
        ScalarType::U8 => ScalarData::U8(read_stream_samples(
            path, reader, n, endian, what, trailing, same::<u8>,
        )?),
        ScalarType::U16 => ScalarData::U16(read_stream_samples(
            path,
            reader,
            n,
            endian,
            what,
            trailing,
            same::<u16>,
        )?),
        ScalarType::I16 => ScalarData::I16(read_stream_samples(
            path,
            reader,
            n,
            endian,
            what,
            trailing,
            same::<i16>,
        )?),
        ScalarType::F32 => ScalarData::F32(read_stream_samples(
            path,
            reader,
            n,
            endian,
            what,
            trailing,
            same::<f32>,
        )?),
    })
}

#[cfg(all(test, not(feature = "dicom")))]
mod tests {
    /// Without the feature, folders and `.dcm` files are refused with the reason, not read as
    /// an unknown type or an I/O error.
    #[test]
    fn dicom_needs_the_feature() {
        for path in [std::env::temp_dir(), "no/such/scan.dcm".into()] {
            let msg = super::read_volume(&path).unwrap_err().to_string();
            assert!(
                msg.contains("lacks DICOM support") && msg.contains("`dicom`"),
                "{msg}"
            );
        }
    }
}
