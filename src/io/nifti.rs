//! NIfTI-1 single files (`.nii`, `.nii.gz`), through the `nifti` crate.

use std::io::{BufRead, BufReader, Read, Seek};
use std::path::Path;

use ::nifti::{NiftiHeader, NiftiType};
use flate2::bufread::MultiGzDecoder;

use super::window::{check_window, window_volume, Plan, Seeking, Source, Streaming};
use super::{
    format_err, in_field, new_volume, open_regular, read_stream_samples, stream_err, voxel_count,
    Endian, Sample, Trailing, VolumeInfo,
};
use crate::error::{Error, Result};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{ScalarData, Volume, VoxelBox};

/// Size of the NIfTI-1 header.
const HEADER_BYTES: u64 = 348;
/// Where the samples of a single file start at the earliest: the header and the 4-byte
/// extension flag.
const MIN_VOX_OFFSET: u64 = 352;

/// Reads a NIfTI-1 single file, `.nii` or gzip-compressed `.nii.gz` (recognised by its
/// content, whatever the name).
///
/// - Dims: `dim[1..=3]`; a file with more dimensions is accepted when those are all 1.
/// - Spacing: `|pixdim[1..=3]|`, in the file's units (usually mm); with an sform, the lengths
///   of its columns where they differ from pixdim by more than f32 rounding (1e-6).
/// - Orientation ([`orientation`](crate::scene::orientation), NIfTI's frame is volslice's RAS+):
///   the sform where `sform_code > 0`, else the qform (quaternion, `qfac = pixdim[0]`, offset)
///   where `qform_code > 0`, else none (the grid is rendered as stored). An sform whose columns
///   are not orthogonal (a shear, which a box cannot render) falls back to the qform, or to
///   none, with a warning.
/// - Samples: `uint8`, `uint16`, `int16` and `float32` keep their type; `int8` becomes `i16`;
///   `uint32`, `int32`, `int64`, `uint64` and `float64` become `f32` (nearest value). When
///   `scl_slope` is non-zero and finite and `(scl_slope, scl_inter)` is not `(1, 0)`, the samples
///   are scaled to `slope * v + inter` and held as `f32`; a slope of 0 (or NaN, as many writers
///   leave it) means no scaling, per the NIfTI standard. Complex and RGB data are refused.
///
/// NIfTI stores x fastest, then y, then z, which is volslice's order, so no axis is reordered.
/// Bytes after the samples (some writers pad) are ignored; missing ones are an error. A
/// `.nii.gz` is read to the end of its gzip stream, so its checksum is checked even when the
/// samples end early; a stream of several gzip members (`cat a.gz b.gz`) is one stream.
pub fn read_nifti(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    let (file, file_len) = open_regular(path)?;
    read_nifti_from(path, BufReader::new(file), file_len)
}

/// Reads a NIfTI-1 single file from memory, `.nii` or gzip-compressed `.nii.gz` (recognised by
/// its content): [`read_nifti`] without the file system. `name` stands for the file in
/// messages.
pub fn read_nifti_bytes(name: impl AsRef<Path>, bytes: &[u8]) -> Result<Volume> {
    read_nifti_from(name.as_ref(), bytes, bytes.len() as u64)
}

/// The one NIfTI-1 reader behind [`read_nifti`] and [`read_nifti_bytes`]: `buffered` stands at
/// the start of `path`, `file_len` bytes long.
fn read_nifti_from(path: &Path, mut buffered: impl BufRead, file_len: u64) -> Result<Volume> {
    let gzipped = is_gzip(path, &mut buffered)?;
    let mut reader: Box<dyn Read + '_> = if gzipped {
        Box::new(MultiGzDecoder::new(buffered))
    } else {
        Box::new(buffered)
    };
    let layout = Layout::read(path, &mut reader, gzipped, file_len)?;
    layout.skip_to_samples(path, &mut reader)?;
    if !gzipped {
        let available = file_len.saturating_sub(layout.start);
        if available < layout.expected {
            let [x, y, z] = layout.dims;
            return Err(format_err(
                path,
                format!(
                    "truncated: {x}x{y}x{z} samples of {:?} need {} bytes, but the file holds \
                     only {available} after byte {}",
                    layout.datatype, layout.expected, layout.start
                ),
            ));
        }
    }
    // A gzip stream is read to its end (its checksum checked); a plain file's padding is not.
    let (what, trailing) = if gzipped {
        ("gzip data", Trailing::Drain)
    } else {
        ("file", Trailing::Ignore)
    };
    let stream = Stream {
        path,
        reader,
        n: layout.n,
        endian: layout.endian,
        what,
        trailing,
    };
    let data = samples(path, &layout, stream)?;
    let volume = new_volume(path, layout.dims, layout.spacing, data, layout.orientation)?;
    Ok(as_intended(path, &layout.header, volume))
}

/// NIfTI-1's intent code of a label map (`NIFTI_INTENT_LABEL`): the samples are indices
/// into a label table.
const INTENT_LABEL: i16 = 1002;

/// `volume` as its header's intent says: a label map (`NIFTI_INTENT_LABEL`) is read as one
/// ([`crate::scene::labels`]) where its samples allow (integers, a span the GPU table holds),
/// else read as scalars with a warning that says why.
fn as_intended(path: &Path, header: &NiftiHeader, volume: Volume) -> Volume {
    if header.intent_code != INTENT_LABEL {
        return volume;
    }
    match volume
        .clone()
        .with_kind(crate::scene::labels::VolumeKind::Labels)
    {
        Ok(labels) => labels,
        Err(e) => {
            log::warn!(
                "{}: the header's intent is a label map (NIFTI_INTENT_LABEL), but {e}; read as \
                 a scalar volume",
                path.display()
            );
            volume
        }
    }
}

/// The window of a NIfTI-1 file (see [`read_volume_window`](super::read_volume_window)): a
/// `.nii` seeked row by row, a `.nii.gz` streamed up to the window's end; the samples
/// converted by the same [`samples`] as the whole file's.
pub(crate) fn read_nifti_window(path: &Path, window: VoxelBox) -> Result<Volume> {
    let (file, file_len) = open_regular(path)?;
    read_nifti_window_from(path, BufReader::new(file), file_len, window)
}

/// [`read_nifti_window`] from any seekable reader standing at the start of `path`.
fn read_nifti_window_from<R: Read + Seek>(
    path: &Path,
    mut buffered: BufReader<R>,
    file_len: u64,
    window: VoxelBox,
) -> Result<Volume> {
    let (data, layout) = if is_gzip(path, &mut buffered)? {
        let mut gz = MultiGzDecoder::new(buffered);
        let layout = Layout::read(path, &mut gz, true, file_len)?;
        check_window(path, layout.dims, window)?;
        layout.skip_to_samples(path, &mut gz)?;
        let plan = layout.plan(path, window, "gzip data", Trailing::Drain);
        let data = samples(path, &layout, Windowed(plan, Streaming(gz)))?;
        (data, layout)
    } else {
        let layout = Layout::read(path, &mut buffered, false, file_len)?;
        check_window(path, layout.dims, window)?;
        let plan = layout.plan(path, window, "file", Trailing::Ignore);
        // Straight from the file after the header, not through the buffer.
        let source = Seeking::new(buffered.into_inner(), layout.start, file_len);
        (samples(path, &layout, Windowed(plan, source))?, layout)
    };
    window_volume(
        path,
        layout.dims,
        layout.spacing,
        window,
        data,
        layout.orientation,
    )
}

/// What a NIfTI-1 header says (see [`read_volume_info`](super::read_volume_info)): the
/// header alone is read (decompressed, for a `.nii.gz`), and the sample type is the one
/// [`samples`] gives.
pub(crate) fn read_nifti_info(path: &Path) -> Result<VolumeInfo> {
    let (file, file_len) = open_regular(path)?;
    let mut buffered = BufReader::new(file);
    let gzipped = is_gzip(path, &mut buffered)?;
    let layout = if gzipped {
        Layout::read(path, &mut MultiGzDecoder::new(buffered), true, file_len)?
    } else {
        Layout::read(path, &mut buffered, false, file_len)?
    };
    Ok(VolumeInfo {
        dims: layout.dims,
        spacing: layout.spacing,
        scalar_type: samples(path, &layout, NoSamples)?.scalar_type(),
        orientation: layout.orientation,
    })
}

/// True when the file starts with the gzip magic.
fn is_gzip(path: &Path, buffered: &mut impl BufRead) -> Result<bool> {
    Ok(buffered
        .fill_buf()
        .map_err(|e| Error::io(path, e))?
        .starts_with(&[0x1f, 0x8b]))
}

/// What a NIfTI-1 header says about the volume and where its samples are, checked: shared by
/// the whole-file, window and info readers.
struct Layout {
    header: NiftiHeader,
    dims: [u32; 3],
    spacing: [f64; 3],
    orientation: Option<Orientation>,
    datatype: NiftiType,
    scaling: Option<(f64, f64)>,
    endian: Endian,
    /// Voxels.
    n: u64,
    /// Bytes of the samples as stored.
    expected: u64,
    /// Where the samples start in the (decompressed) file.
    start: u64,
}

impl Layout {
    /// Reads and checks the header from `reader` (the file, or its gzip stream), which stands
    /// at its start; a plain file of `file_len` bytes must reach the samples' start.
    fn read(path: &Path, reader: &mut impl Read, gzipped: bool, file_len: u64) -> Result<Layout> {
        let header = NiftiHeader::from_reader(reader).map_err(|e| header_err(path, e))?;
        if &header.magic == ::nifti::header::MAGIC_CODE_NI1 {
            return Err(format_err(
                path,
                "this is the header of a .hdr/.img pair (magic `ni1`); volslice reads \
                 single-file NIfTI-1 (.nii, .nii.gz)",
            ));
        }
        let dims = dims(path, &header)?;
        let datatype = header.data_type().map_err(|_| {
            format_err(
                path,
                format!("unknown NIfTI datatype code {}", header.datatype),
            )
        })?;
        // pixdim, then the sform's column lengths where it has them (which stand in for a
        // pixdim of 0, as nibabel and ITK read it), then checked.
        let mut spacing = [1, 2, 3].map(|i| f64::from(header.pixdim[i]).abs());
        let orientation = orientation(path, &header, &mut spacing)?;
        check_spacing(path, &header, &spacing)?;
        let scaling = scaling(path, &header)?;

        let n = voxel_count(path, dims)?;
        // At most 2^32 voxels of at most 32 bytes: no overflow.
        let expected = n * datatype.size_of() as u64;

        let vox_offset = header.vox_offset;
        if !(vox_offset.is_finite() && vox_offset >= 0.0) {
            return Err(format_err(
                path,
                format!("vox_offset is {vox_offset}; it must be a non-negative byte offset"),
            ));
        }
        // Many writers leave vox_offset at 0 in single files; the samples then follow the
        // extension flag, which is where every reader looks.
        let start = (vox_offset as u64).max(MIN_VOX_OFFSET);
        if !gzipped && start > file_len {
            return Err(format_err(
                path,
                format!(
                    "truncated: the samples should start at byte {start}, past the end of the \
                     file ({file_len} bytes)"
                ),
            ));
        }
        let endian = match header.endianness {
            ::nifti::Endianness::Little => Endian::Little,
            ::nifti::Endianness::Big => Endian::Big,
        };
        Ok(Layout {
            header,
            dims,
            spacing,
            orientation,
            datatype,
            scaling,
            endian,
            n,
            expected,
            start,
        })
    }

    /// Reads and drops what lies between the header and the samples (the extensions).
    fn skip_to_samples(&self, path: &Path, reader: &mut impl Read) -> Result<()> {
        let skip = self.start - HEADER_BYTES;
        let skipped = std::io::copy(&mut reader.by_ref().take(skip), &mut std::io::sink())
            .map_err(|e| stream_err(path, "file", e))?;
        if skipped < skip {
            return Err(format_err(
                path,
                format!(
                    "truncated: the samples should start at byte {}, past the end of the data",
                    self.start
                ),
            ));
        }
        Ok(())
    }

    /// The plan to read `window` of these samples from `what`.
    fn plan<'a>(
        &self,
        path: &'a Path,
        window: VoxelBox,
        what: &'a str,
        trailing: Trailing,
    ) -> Plan<'a> {
        Plan {
            path,
            dims: self.dims,
            window,
            endian: self.endian,
            base: self.start,
            what,
            trailing,
        }
    }
}

/// The orientation the header gives (sform, else qform, else none); with an sform, `spacing`
/// becomes the lengths of its columns where they differ from pixdim by more than f32 rounding.
fn orientation(
    path: &Path,
    h: &NiftiHeader,
    spacing: &mut [f64; 3],
) -> Result<Option<Orientation>> {
    let f = |v: f32| f64::from(v);
    if h.sform_code > 0 {
        let rows = [h.srow_x, h.srow_y, h.srow_z].map(|r| r.map(f));
        let mut axes = [[0.0; 3]; 3];
        let mut lengths = [0.0; 3];
        for c in 0..3 {
            let col = [rows[0][c], rows[1][c], rows[2][c]];
            let len = col.iter().map(|x| x * x).sum::<f64>().sqrt();
            lengths[c] = len;
            axes[c] = col.map(|x| x / len);
        }
        let origin = [rows[0][3], rows[1][3], rows[2][3]];
        let usable = lengths.iter().all(|l| l.is_finite() && *l > 0.0);
        let why = match usable.then(|| Orientation::from_ras(axes, origin)) {
            Some(Ok(o)) => {
                // The sform's column lengths are the spacing; where they agree with pixdim to
                // f32 rounding (writers store both from one number), pixdim's value is kept, so
                // that 4 mm stays 4 and not 3.99999992.
                for (s, l) in spacing.iter_mut().zip(lengths) {
                    let unusable = !(s.is_finite() && *s > 0.0);
                    if unusable || (*s - l).abs() > 1e-6 * l {
                        *s = l;
                    }
                }
                return Ok(Some(o));
            }
            Some(Err(e)) => format!("cannot be rendered as a box ({e})"),
            None => format!("has a zero or non-finite column ({lengths:?})"),
        };
        let instead = if h.qform_code > 0 {
            "qform"
        } else {
            "voxel grid as stored"
        };
        log::warn!("{}: the sform {why}; using the {instead}", path.display());
    }
    if h.qform_code > 0 {
        let (b, c, d) = (f(h.quatern_b), f(h.quatern_c), f(h.quatern_d));
        // The NIfTI-1 standard: a = sqrt(1 - b^2 - c^2 - d^2); a slightly negative radicand
        // (rounding in a writer) is a 180 degree rotation, a = 0.
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let axes = [0, 1, 2].map(|col| {
            let s = if col == 2 { qfac } else { 1.0 };
            [r[0][col] * s, r[1][col] * s, r[2][col] * s]
        });
        let origin = [f(h.quatern_x), f(h.quatern_y), f(h.quatern_z)];
        // Named on its own (issue 37: an infinite qoffset was called "not a rotation").
        if let Some(bad) = origin.iter().find(|v| !v.is_finite()) {
            return Err(format_err(
                path,
                format!(
                    "the qform's offset (qoffset_x, y, z = {}, {}, {}) has a non-finite value ({bad})",
                    origin[0], origin[1], origin[2]
                ),
            ));
        }
        // A quaternion whose b, c, d exceed unit length is not a rotation.
        let what = format!("the qform (quatern_b, c, d = {b}, {c}, {d}) is not a rotation");
        return Orientation::from_ras(axes, origin)
            .map(Some)
            .map_err(|e| in_field(path, &what, e));
    }
    Ok(None)
}

/// Where the samples come from, for the one conversion of stored samples [`samples`]: the
/// whole file, a window of it, or nothing (to learn the type they become).
trait SampleSource {
    /// The samples of `S`, each converted by `convert` as it is read: one copy in memory.
    fn read<S: Sample, T>(self, convert: impl Fn(S) -> T) -> Result<Vec<T>>;

    /// The samples of `S` as `f32`, scaled to `slope * v + inter` (in f64, rounded once).
    fn scaled<S: Sample>(self, (slope, inter): (f64, f64)) -> Result<Vec<f32>>
    where
        Self: Sized,
    {
        self.read(|x: S| (x.to_f64() * slope + inter) as f32)
    }
}

/// A whole file's samples: what [`read_stream_samples`] needs besides their type.
struct Stream<'a, R> {
    path: &'a Path,
    reader: R,
    n: u64,
    endian: Endian,
    what: &'static str,
    trailing: Trailing,
}

impl<R: Read> SampleSource for Stream<'_, R> {
    fn read<S: Sample, T>(self, convert: impl Fn(S) -> T) -> Result<Vec<T>> {
        read_stream_samples(
            self.path,
            self.reader,
            self.n,
            self.endian,
            self.what,
            self.trailing,
            convert,
        )
    }
}

/// A window's samples.
struct Windowed<'a, R>(Plan<'a>, R);

impl<R: Source> SampleSource for Windowed<'_, R> {
    fn read<S: Sample, T>(self, convert: impl Fn(S) -> T) -> Result<Vec<T>> {
        self.0.read(self.1, convert)
    }
}

/// No samples: [`samples`] then says only which type they become.
struct NoSamples;

impl SampleSource for NoSamples {
    fn read<S: Sample, T>(self, _: impl Fn(S) -> T) -> Result<Vec<T>> {
        Ok(Vec::new())
    }
}

fn header_err(path: &Path, e: ::nifti::NiftiError) -> Error {
    match e {
        ::nifti::NiftiError::Io(io) => match io.kind() {
            std::io::ErrorKind::UnexpectedEof => format_err(
                path,
                "truncated: the file ends inside the 348-byte NIfTI-1 header",
            ),
            _ => stream_err(path, "file", io),
        },
        ::nifti::NiftiError::InvalidFormat => format_err(
            path,
            "not a NIfTI-1 file: the header's magic is neither `n+1` nor `ni1`",
        ),
        e => format_err(path, format!("bad NIfTI-1 header: {e}")),
    }
}

fn dims(path: &Path, h: &NiftiHeader) -> Result<[u32; 3]> {
    let rank = usize::from(h.dim[0]);
    if !(1..=7).contains(&rank) {
        return Err(format_err(
            path,
            format!(
                "dim[0] is {}; it must be the number of dimensions, 1 to 7",
                h.dim[0] as i16
            ),
        ));
    }
    if rank < 3 {
        return Err(format_err(
            path,
            format!("{rank}-D data (dim[0] = {rank}): volslice needs a 3-D volume"),
        ));
    }
    // The header holds signed 16-bit values; the crate reads them unsigned.
    let signed = |i: usize| h.dim[i] as i16;
    for i in 1..=3 {
        if signed(i) < 1 {
            return Err(format_err(
                path,
                format!("dim[{i}] is {}; each size must be at least 1", signed(i)),
            ));
        }
    }
    if let Some(i) = (4..=rank).find(|&i| signed(i) != 1) {
        return Err(format_err(
            path,
            format!(
                "{rank}-D data with dim[{i}] = {}: volslice reads one 3-D scalar volume",
                signed(i)
            ),
        ));
    }
    Ok([1, 2, 3].map(|i| u32::from(h.dim[i])))
}

/// Refuses a spacing that is not finite and positive: pixdim's, where no sform gave one.
fn check_spacing(path: &Path, h: &NiftiHeader, spacing: &[f64; 3]) -> Result<()> {
    for (axis, &v) in spacing.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(format_err(
                path,
                format!(
                    "pixdim[{}] (the {} spacing) is {}, and no sform gives it; it must be \
                     finite and non-zero",
                    axis + 1,
                    ["x", "y", "z"][axis],
                    h.pixdim[axis + 1]
                ),
            ));
        }
    }
    Ok(())
}

/// `(slope, inter)` to apply, or `None` for samples in their stored values.
fn scaling(path: &Path, h: &NiftiHeader) -> Result<Option<(f64, f64)>> {
    let slope = f64::from(h.scl_slope);
    let inter = f64::from(h.scl_inter);
    if slope == 0.0 || !slope.is_finite() {
        return Ok(None);
    }
    if !inter.is_finite() {
        return Err(format_err(
            path,
            format!("scl_slope is {slope} but scl_inter is {inter}; it must be finite"),
        ));
    }
    Ok((slope != 1.0 || inter != 0.0).then_some((slope, inter)))
}

/// The samples in the type volslice keeps them in (see [`read_nifti`]), converted and scaled
/// as they are read from `stream`.
fn samples(path: &Path, layout: &Layout, stream: impl SampleSource) -> Result<ScalarData> {
    const NONE: (f64, f64) = (1.0, 0.0);
    fn same<T>(x: T) -> T {
        x
    }

    Ok(match (layout.datatype, layout.scaling) {
        (NiftiType::Uint8, None) => ScalarData::U8(stream.read(same::<u8>)?),
        (NiftiType::Uint16, None) => ScalarData::U16(stream.read(same::<u16>)?),
        (NiftiType::Int16, None) => ScalarData::I16(stream.read(same::<i16>)?),
        (NiftiType::Float32, None) => ScalarData::F32(stream.read(same::<f32>)?),
        (NiftiType::Int8, None) => ScalarData::I16(stream.read(|x: i8| i16::from(x))?),
        (NiftiType::Uint8, Some(s)) => ScalarData::F32(stream.scaled::<u8>(s)?),
        (NiftiType::Int8, Some(s)) => ScalarData::F32(stream.scaled::<i8>(s)?),
        (NiftiType::Uint16, Some(s)) => ScalarData::F32(stream.scaled::<u16>(s)?),
        (NiftiType::Int16, Some(s)) => ScalarData::F32(stream.scaled::<i16>(s)?),
        (NiftiType::Float32, Some(s)) => ScalarData::F32(stream.scaled::<f32>(s)?),
        (NiftiType::Uint32, s) => ScalarData::F32(stream.scaled::<u32>(s.unwrap_or(NONE))?),
        (NiftiType::Int32, s) => ScalarData::F32(stream.scaled::<i32>(s.unwrap_or(NONE))?),
        (NiftiType::Float64, s) => ScalarData::F32(stream.scaled::<f64>(s.unwrap_or(NONE))?),
        (NiftiType::Uint64, s) => ScalarData::F32(stream.scaled::<u64>(s.unwrap_or(NONE))?),
        (NiftiType::Int64, s) => ScalarData::F32(stream.scaled::<i64>(s.unwrap_or(NONE))?),
        (other, _) => {
            return Err(format_err(
                path,
                format!(
                    "NIfTI datatype {other:?} (code {}) is not a scalar type volslice reads \
                     (it reads uint8, int8, uint16, int16, uint32, int32, uint64, int64, \
                     float32 and float64)",
                    layout.header.datatype
                ),
            ))
        }
    })
}
