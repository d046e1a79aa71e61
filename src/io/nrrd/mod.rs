//! A focused NRRD reader: what scalar 3-D volumes use, refused clearly beyond that.
//!
//! Format reference: the NRRD file format specification (teem, "NRRD0005").

use std::io::{BufRead, BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use flate2::bufread::MultiGzDecoder;

use super::window::{check_window, window_volume, Plan, Seeking, Streaming};
use super::{
    expected_bytes, format_err, in_field, new_volume, open_regular, read_samples,
    read_stream_scalars, stream_err, Endian, Trailing, VolumeInfo,
};
use crate::error::{Error, Result};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{ScalarData, ScalarType, Volume, VoxelBox};

/// Longest header volslice reads before deciding the file is not NRRD.
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Reads a NRRD volume, with its header attached (`.nrrd`) or detached (`.nhdr` with a
/// `data file:` field naming the samples' file, relative to the header's folder).
///
/// Supported:
/// - magic `NRRD0001` to `NRRD0005`; `#` comments; `key:=value` pairs (ignored);
/// - `dimension: 3`, or `4` when the first axis has size 1 (a single-component axis);
/// - `type`: `uchar` (`u8`, `uint8`, `unsigned char`), `ushort` (`u16`, `uint16`,
///   `unsigned short`), `short` (`int16`, `signed short`) and `float`;
/// - `encoding: raw` or `gzip` (`gz`); `endian: little` or `big` (required for multi-byte
///   types); `byte skip` (`-1` with raw: the samples end the file) and `line skip`;
/// - spacing from `space directions` (the length of each axis' vector) or `spacings`
///   (absolute values). Without either, the spacing is 1 along each axis;
/// - orientation from `space directions` and `space origin` where `space` is a patient frame
///   (`right-anterior-superior`, `left-anterior-superior`, `left-posterior-superior` or their
///   three-letter forms), converted to volslice's RAS+
///   ([`orientation`](crate::scene::orientation)). Other spaces and headers with only
///   `spacings` carry none (the grid is rendered as stored); sheared directions are refused.
///
/// Refused with a message saying why: other types and encodings, other dimensions, multi-file
/// data, NaN or zero spacing, and data that does not hold exactly the bytes the header's sizes
/// and type describe.
pub fn read_nrrd(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    let (file, file_len) = open_regular(path)?;
    read_nrrd_from(path, BufReader::new(file), file_len, Data::Files)
}

/// Reads an attached NRRD (header, blank line, samples) from memory: [`read_nrrd`] without the
/// file system. `name` stands for the file in messages (and, with a `.nhdr` extension, makes a
/// header without data a detached header missing its `data file:`).
///
/// A header naming a `data file:` is refused here: give that file's bytes to
/// [`read_nrrd_detached_bytes`].
///
/// ```
/// # fn main() -> volslice::Result<()> {
/// let mut file = b"NRRD0004\ndimension: 3\ntype: uchar\nsizes: 2 1 1\nencoding: raw\n\n".to_vec();
/// file.extend_from_slice(&[7, 9]);
/// let v = volslice::io::read_nrrd_bytes("two.nrrd", &file)?;
/// assert_eq!((v.dims(), v.value_range()), ([2, 1, 1], (7.0, 9.0)));
/// # Ok(()) }
/// ```
pub fn read_nrrd_bytes(name: impl AsRef<Path>, bytes: &[u8]) -> Result<Volume> {
    read_nrrd_from(
        name.as_ref(),
        Cursor::new(bytes),
        bytes.len() as u64,
        Data::Attached,
    )
}

/// Reads a detached NRRD from memory: the header (`.nhdr`, with a `data file:` field) and the
/// bytes of the one data file it names. `header_name` stands for the header in messages; the
/// data is named in them as the header's `data file:` resolves against it, as [`read_nrrd`]
/// would open it. A header without `data file:` is refused.
pub fn read_nrrd_detached_bytes(
    header_name: impl AsRef<Path>,
    header: &[u8],
    data: &[u8],
) -> Result<Volume> {
    read_nrrd_from(
        header_name.as_ref(),
        Cursor::new(header),
        header.len() as u64,
        Data::Detached(data),
    )
}

/// Where the samples of a header come from.
#[derive(Clone, Copy)]
enum Data<'a> {
    /// The file system: after the header (attached) or in the `data file:` it names.
    Files,
    /// Memory, attached only: after the header in the same bytes.
    Attached,
    /// Memory, detached only: these bytes are the `data file:`.
    Detached(&'a [u8]),
}

/// The one NRRD reader behind [`read_nrrd`], [`read_nrrd_bytes`] and
/// [`read_nrrd_detached_bytes`]: `reader` stands at the start of `path`, `file_len` bytes long.
fn read_nrrd_from<R: BufRead + Seek>(
    path: &Path,
    mut reader: R,
    file_len: u64,
    source: Data<'_>,
) -> Result<Volume> {
    let (header, header_len) = read_header(path, &mut reader)?;
    let layout = Layout::from_header(path, &header)?;
    let expected = expected_bytes(path, layout.dims, layout.scalar_type)?;

    let no_data_file = || {
        format_err(
            path,
            "this detached header (.nhdr) has no `data file:` field naming its data",
        )
    };
    let data = match (&header.data_file, source) {
        (Some(name), source) => {
            let data_path = resolve_data_file(path, name)?;
            match source {
                Data::Files => {
                    let (data, len) = open_regular(&data_path)?;
                    read_data(&data_path, BufReader::new(data), 0, len, &layout, expected)?
                }
                Data::Detached(data) => read_data(
                    &data_path,
                    Cursor::new(data),
                    0,
                    data.len() as u64,
                    &layout,
                    expected,
                )?,
                Data::Attached => {
                    return Err(format_err(
                        path,
                        format!(
                            "the header names a data file (`data file: {}`), which is not read \
                             from memory: give its bytes with the header \
                             (io::read_nrrd_detached_bytes)",
                            name.trim()
                        ),
                    ))
                }
            }
        }
        (None, Data::Detached(_)) => return Err(no_data_file()),
        (None, Data::Files | Data::Attached) => {
            check_attached(path, &header)?;
            read_data(path, reader, header_len, file_len, &layout, expected)?
        }
    };
    new_volume(path, layout.dims, layout.spacing, data, layout.orientation)
}

/// The window of a NRRD file (see [`read_volume_window`](super::read_volume_window)): raw
/// data seeked row by row, gzip data streamed up to the window's end.
pub(crate) fn read_nrrd_window(path: &Path, window: VoxelBox) -> Result<Volume> {
    let (file, file_len) = open_regular(path)?;
    let mut reader = BufReader::new(file);
    let (header, header_len) = read_header(path, &mut reader)?;
    let layout = Layout::from_header(path, &header)?;
    let expected = expected_bytes(path, layout.dims, layout.scalar_type)?;
    check_window(path, layout.dims, window)?;
    let data = match &header.data_file {
        Some(name) => {
            let data_path = resolve_data_file(path, name)?;
            let (data, len) = open_regular(&data_path)?;
            let data = BufReader::new(data);
            read_data_window(&data_path, data, 0, len, &layout, expected, window)?
        }
        None => {
            check_attached(path, &header)?;
            read_data_window(
                path, reader, header_len, file_len, &layout, expected, window,
            )?
        }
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

/// The segments a 3D Slicer segmentation (`.seg.nrrd`) names in its header, as a label table:
/// for each `SegmentN_`, its `LabelValue`, `Name`, `Color` (linear RGB in [0, 1]) and
/// whether it is shown, at [`crate::scene::labels::DEFAULT_LABEL_OPACITY`]. `Ok(None)` for a
/// file without segments. Segments in several layers (`SegmentN_Layer` above 0: overlapping
/// segments, one 4D volume) are refused by name. Only the header is read.
pub(crate) fn read_segment_table(path: &Path) -> Result<Option<crate::scene::labels::LabelTable>> {
    let (file, _) = open_regular(path)?;
    segment_table_from(path, &mut BufReader::new(file))
}

/// `io::read_segment_table` from memory: the segments named in the header at the start of
/// `bytes` (a whole `.seg.nrrd`, or its header alone); `name` stands for the file in
/// messages. What the web page reads a dropped file's table with.
///
/// ```
/// # fn main() -> volslice::Result<()> {
/// let header = b"NRRD0004\ndimension: 3\ntype: uchar\nsizes: 2 1 1\nencoding: raw\n\
///     Segment0_LabelValue:=4\nSegment0_Name:=liver\nSegment0_Color:=1 0 0\n\n";
/// let table = volslice::io::read_segment_table_bytes("a.seg.nrrd", header)?.unwrap();
/// assert_eq!(table.entries()[0].value, 4);
/// assert_eq!(table.entries()[0].name.as_deref(), Some("liver"));
/// # Ok(()) }
/// ```
pub fn read_segment_table_bytes(
    name: impl AsRef<Path>,
    bytes: &[u8],
) -> Result<Option<crate::scene::labels::LabelTable>> {
    segment_table_from(name.as_ref(), &mut Cursor::new(bytes))
}

/// The segment table of the header `reader` stands at the start of (see
/// `io::read_segment_table`).
fn segment_table_from(
    path: &Path,
    reader: &mut impl BufRead,
) -> Result<Option<crate::scene::labels::LabelTable>> {
    use crate::scene::labels::{LabelEntry, LabelTable, DEFAULT_LABEL_OPACITY};
    let (header, _) = read_header(path, reader)?;
    let mut segments: std::collections::BTreeMap<u32, LabelEntry> = Default::default();
    let mut layers = std::collections::BTreeSet::new();
    for (key, value) in &header.key_values {
        let Some(rest) = key.strip_prefix("Segment") else {
            continue;
        };
        let Some((n, field)) = rest.split_once('_') else {
            continue;
        };
        let Ok(n) = n.parse::<u32>() else {
            continue;
        };
        let e = segments.entry(n).or_insert(LabelEntry {
            value: i64::from(n) + 1,
            name: None,
            color: [1.0; 3],
            opacity: DEFAULT_LABEL_OPACITY,
            visible: true,
        });
        let bad = |what: &str| format_err(path, format!("header key `{key}:={value}`: {what}"));
        match field {
            "LabelValue" => {
                e.value = value.trim().parse().map_err(|_| bad("not an integer"))?;
            }
            "Name" => e.name = Some(value.trim().to_string()),
            "Color" => {
                let c: Vec<f64> = value
                    .split_whitespace()
                    .map(|x| x.parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| bad("not three numbers"))?;
                if c.len() != 3 || c.iter().any(|x| !(0.0..=1.0).contains(x)) {
                    return Err(bad("not three numbers in [0, 1]"));
                }
                // Slicer's colours are sRGB-like display values; the tables are linear.
                e.color = [c[0], c[1], c[2]].map(|x| x.powf(2.2));
            }
            "Layer" => {
                layers.insert(value.trim().to_string());
            }
            _ => {}
        }
    }
    if layers.len() > 1 {
        return Err(format_err(
            path,
            format!(
                "its segments lie in {} layers (overlapping segments): volslice reads \
                 single-layer segmentations",
                layers.len()
            ),
        ));
    }
    if segments.is_empty() {
        return Ok(None);
    }
    LabelTable::new(segments.into_values().collect()).map(Some)
}

/// What a NRRD header says (see [`read_volume_info`](super::read_volume_info)); the data
/// (attached or in its `data file:`) is not read.
pub(crate) fn read_nrrd_info(path: &Path) -> Result<VolumeInfo> {
    let (file, _) = open_regular(path)?;
    let (header, _) = read_header(path, &mut BufReader::new(file))?;
    let layout = Layout::from_header(path, &header)?;
    expected_bytes(path, layout.dims, layout.scalar_type)?;
    Ok(VolumeInfo {
        dims: layout.dims,
        spacing: layout.spacing,
        scalar_type: layout.scalar_type,
        orientation: layout.orientation,
    })
}

/// Refuses a header without `data file:` that does not end in the blank line before its
/// attached data.
fn check_attached(path: &Path, header: &Header) -> Result<()> {
    if header.ended_by_blank_line {
        return Ok(());
    }
    Err(if is_nhdr(path) {
        format_err(
            path,
            "this detached header (.nhdr) has no `data file:` field naming its data",
        )
    } else {
        format_err(
            path,
            "the header ends without the blank line that separates it from the data (and has \
             no `data file:` field)",
        )
    })
}

fn is_nhdr(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"))
}

mod data;
mod geometry;
mod header;

use data::*;
use geometry::*;
use header::*;
