//! A focused reader of VTK XML image data (`.vti`, what ParaView and VTK write): one piece, one
//! scalar point array, refused clearly beyond that.
//!
//! Format reference: VTK's "VTK File Formats" (the XML formats, `vtkXMLDataParser` for the
//! binary layout). The XML is parsed with `quick-xml`, in place: parsing stops at the start of
//! the `AppendedData` section, whose raw bytes are not XML, and the samples are decoded from
//! there (or from the array's own text) straight into the volume's vector.

use std::io::Read;
use std::path::Path;

use flate2::read::ZlibDecoder;
use quick_xml::events::{BytesStart, Event};
use quick_xml::XmlVersion;

use super::{
    format_err, in_field, new_volume, open_regular, read_stream_samples, read_stream_scalars,
    stream_err, voxel_count, Endian, Sample, Trailing, VolumeInfo,
};
use crate::error::{Error, Result};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{ScalarData, ScalarType, Volume};

/// Reads a VTK XML image data file (`.vti`).
///
/// Supported:
/// - `<VTKFile type="ImageData">`, `version` 0.1, 1.0 and 2.x, `byte_order` `LittleEndian`
///   (the default) or `BigEndian`, `header_type` `UInt32` (the default) or `UInt64`,
///   `compressor` absent or `vtkZLibDataCompressor`;
/// - `<ImageData>` with `WholeExtent` (`x0 x1 y0 y1 z0 z1`, any start: the volume has
///   `x1 - x0 + 1` voxels along x, ...), `Spacing` (default 1 1 1), `Origin` (default 0 0 0) and
///   `Direction` (VTK 9: nine numbers, a row-major 3x3 matrix; the identity when absent);
///   exactly one `<Piece>`, covering the whole extent;
/// - the samples from `<PointData>`: the array its `Scalars` attribute names, else the first
///   single-component array (the others are ignored);
/// - `DataArray` `format` `ascii`, `binary` (base64 inline) and `appended` (`<AppendedData
///   encoding="raw">` after its `_` marker, or `encoding="base64"`), compressed or not;
/// - types `UInt8`, `UInt16`, `Int16` and `Float32`, kept as they are; `Int8` widened to i16
///   (exact); `Int32`, `UInt32`, `Int64`, `UInt64` and `Float64` converted to f32, rounded to
///   the nearest f32 (exact for integers up to 2^24 in magnitude; f32 is what the renderers'
///   textures hold anyway). A `Float64` value beyond f32's range is refused.
///
/// **Orientation.** VTK image data carries no anatomical frame; volslice reads its x, y, z as
/// the patient frame's R, A, S (RAS+, [`orientation`](crate::scene::orientation)). Every
/// volume read here gets an [`Orientation`]: the voxel axes are the columns of `Direction`,
/// and the centre of voxel `(0, 0, 0)` (the grid point at index `(x0, y0, z0)` of the extent)
/// lies at `Origin + Direction * (x0 * sx, y0 * sy, z0 * sz)`. A sheared or scaled `Direction`
/// is refused.
///
/// Refused with a message saying why: other data set types (`PolyData`, `PImageData`, ...),
/// several pieces, cell data only, arrays of several components (vectors, colours), other
/// compressors (LZ4, LZMA), and data that does not hold exactly the samples the extent and
/// type describe. Sizes are checked against what the data holds before anything is allocated,
/// and compressed blocks are inflated with a limit one byte past their declared size.
///
/// The file is read into memory whole (its XML is parsed in place).
pub fn read_vti(path: impl AsRef<Path>) -> Result<Volume> {
    let path = path.as_ref();
    read_vti_from(path, &read_file(path)?)
}

/// What a `.vti` file holds (see [`read_volume_info`](super::read_volume_info)): its XML is
/// parsed and its array chosen as [`read_vti`] does, but the samples are not decoded.
pub(crate) fn read_vti_info(path: &Path) -> Result<VolumeInfo> {
    let bytes = read_file(path)?;
    let (doc, grid, dims, orientation) = parse_grid(path, &bytes)?;
    let array = choose_array(path, &doc)?;
    let ty = vtk_type(path, array)?;
    let endian = doc.file.as_ref().map_or(Endian::Little, |f| f.endian);
    let none = std::io::empty();
    let kept = read_typed(path, none, 0, ty, endian, "", Trailing::Ignore, &array.name)?;
    Ok(VolumeInfo {
        dims,
        spacing: grid.spacing,
        scalar_type: kept.scalar_type(),
        orientation: Some(orientation),
    })
}

/// The whole file, allocated fallibly.
fn read_file(path: &Path) -> Result<Vec<u8>> {
    let (mut file, len) = open_regular(path)?;
    let len = usize::try_from(len)
        .map_err(|_| format_err(path, format!("the file's {len} bytes do not fit in memory")))?;
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(len).map_err(|_| {
        format_err(
            path,
            format!("cannot allocate {len} bytes to read the file (out of memory)"),
        )
    })?;
    file.read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    Ok(bytes)
}

/// Reads a `.vti` file from memory: [`read_vti`] without the file system. `name` stands for
/// the file in messages.
///
/// ```
/// # fn main() -> volslice::Result<()> {
/// let vti = r#"<VTKFile type="ImageData" version="1.0">
///   <ImageData WholeExtent="0 1 0 0 0 0" Origin="0 0 0" Spacing="1 1 1">
///     <Piece Extent="0 1 0 0 0 0">
///       <PointData Scalars="density">
///         <DataArray type="UInt8" Name="density" format="ascii">7 9</DataArray>
///       </PointData>
///     </Piece>
///   </ImageData>
/// </VTKFile>"#;
/// let v = volslice::io::read_vti_bytes("two.vti", vti.as_bytes())?;
/// assert_eq!((v.dims(), v.value_range()), ([2, 1, 1], (7.0, 9.0)));
/// # Ok(()) }
/// ```
pub fn read_vti_bytes(name: impl AsRef<Path>, bytes: &[u8]) -> Result<Volume> {
    read_vti_from(name.as_ref(), bytes)
}

/// The one reader behind [`read_vti`] and [`read_vti_bytes`].
fn read_vti_from(path: &Path, bytes: &[u8]) -> Result<Volume> {
    let (doc, grid, dims, orientation) = parse_grid(path, bytes)?;
    let n = voxel_count(path, dims)?;
    let Some(file) = doc.file.as_ref() else {
        return Err(no_vtk_file(path));
    };
    let array = choose_array(path, &doc)?;
    let data = decode_array(path, bytes, file, doc.appended.as_ref(), array, n)?;
    new_volume(path, dims, grid.spacing, data, Some(orientation))
}

fn no_vtk_file(path: &Path) -> Error {
    format_err(
        path,
        "not a VTK XML file: there is no <VTKFile> element (is this a .vti file?)",
    )
}

/// The XML parsed, its grid checked: the document, its grid, dims and orientation.
fn parse_grid<'a>(path: &Path, bytes: &'a [u8]) -> Result<(Doc<'a>, Grid, [u32; 3], Orientation)> {
    let mut doc = parse(path, bytes)?;
    if doc.file.is_none() {
        return Err(no_vtk_file(path));
    }
    let grid = doc
        .grid
        .take()
        .ok_or_else(|| format_err(path, "the file has no <ImageData> element"))?;
    if doc.pieces == 0 {
        return Err(format_err(path, "<ImageData> holds no <Piece>"));
    }
    let dims = grid.dims(path)?;
    voxel_count(path, dims)?;
    // Before the samples are decoded: a sheared grid is refused without reading them.
    let orientation = grid.orientation().map_err(|e| {
        let d = grid.direction.map(|v| v.to_string()).join(" ");
        in_field(path, &format!("<ImageData Direction=\"{d}\">"), e)
    })?;
    Ok((doc, grid, dims, orientation))
}

// ---------------------------------------------------------------------------------------------
// The XML

mod samples;
mod streams;
mod xml;

use samples::*;
use streams::*;
use xml::*;
