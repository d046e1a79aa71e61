//! DICOM series: a folder of single-frame images (or one image, or one enhanced multi-frame
//! image) stacked into a volume.
//!
//! Files are recognised by the `DICM` magic at byte 128 (DICOM Part 10); others in a folder
//! (a README, a `.DS_Store`) are skipped, and so are DICOM files that hold no image (a
//! DICOMDIR, a structured report: no Rows and Columns). The headers of every image are read
//! first, the series chosen, its slices (a multi-frame image's frames) checked against each
//! other and sorted; only then are the samples allocated and the pixel data decoded, one file
//! (or frame) at a time.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use dicom_core::header::HasLength;
use dicom_core::Tag;
use dicom_dictionary_std::tags;
use dicom_object::file::ReadPreamble;
use dicom_object::mem::InMemElement;
use dicom_object::{DefaultDicomObject, InMemDicomObject, OpenFileOptions};
use dicom_pixeldata::PixelDecoder;
use glam::DVec3;

use super::window::{check_window, window_volume};
use super::{format_err, in_field, open_regular, voxel_count, VolumeInfo};
use crate::error::{try_reserve, Error, Result};
use crate::scene::orientation::Orientation;
use crate::scene::volume::{ScalarData, ScalarType, Volume, VoxelBox};

/// The most a gap between neighbouring slices may differ from the series' step (the median
/// gap): 1% of the step plus 0.01 mm.
///
/// Scanners write ImagePositionPatient as decimal text, often with two or three decimals, so
/// positions carry up to 0.005 mm of rounding and a gap up to 0.01 mm (the absolute term); the
/// relative term covers positions written with fewer significant digits far from the
/// isocentre. A missing slice makes a gap twice the step, far outside either.
pub const SLICE_GAP_TOLERANCE: (f64, f64) = (0.01, 0.01);

/// The most a gap may differ from the series' step and still be read, with a warning naming
/// the largest deviation, as a fraction of the step: 10%. Scanners write slice positions that
/// jitter by about 1-2% (gaps of 6.958-7.071 mm around 7.0 mm); 3D Slicer, ITK and dcm2niix
/// read such series with a warning, and so does volslice, at the mean spacing. A missing slice
/// (a gap near a multiple of the step) is refused whatever this tolerance.
pub const SLICE_JITTER_TOLERANCE: f64 = 0.10;

/// The most a slice's ImagePositionPatient may lie off the line through the first slice's
/// along the slice normal, as a fraction of the smaller pixel spacing: a quarter of a pixel.
/// Farther, the slices are sheared (gantry tilt) and stacking them as a box would misplace
/// them by a visible amount.
pub const IN_PLANE_TOLERANCE: f64 = 0.25;

/// One series in a DICOM folder, as [`list_dicom_series`] finds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DicomSeries {
    /// Its place in the listing, from 1: what `--series N` takes.
    pub index: usize,
    /// SeriesInstanceUID (0020,000E); empty when the files lack it.
    pub uid: String,
    /// SeriesDescription (0008,103E); empty when absent.
    pub description: String,
    /// Modality (0008,0060): `CT`, `MR`, ...; empty when absent.
    pub modality: String,
    /// How many image files belong to the series.
    pub files: usize,
    /// How many slices they hold: one per file, NumberOfFrames (0028,0008) for a multi-frame
    /// (enhanced) image.
    pub slices: usize,
    /// Rows (0028,0010) of the series' first image (in file-name order).
    pub rows: u32,
    /// Columns (0028,0011) of the series' first image.
    pub columns: u32,
}

impl DicomSeries {
    /// Rows x Columns x slices: what [`choose_dicom_series`] ranks series by.
    pub fn voxels(&self) -> u64 {
        u64::from(self.rows) * u64::from(self.columns) * self.slices as u64
    }
}

/// Reads a DICOM series into a volume: `path` is a folder of single-frame images (its files,
/// not its subfolders) or one image file.
///
/// A folder may hold several series (by SeriesInstanceUID): `series` picks one by its UID or
/// by its index from 1 in [`list_dicom_series`]' order; without it the largest is read, with
/// a warning naming it (see [`choose_dicom_series`]). The slices are sorted by their position
/// along the slice normal (the cross product of the row and column directions of
/// ImageOrientationPatient), whatever the file names.
///
/// An enhanced (multi-frame) CT or MR image, one file holding NumberOfFrames slices, is read
/// as a stack of its frames: each frame's ImagePositionPatient from its
/// PerFrameFunctionalGroupsSequence item (PlanePositionSequence), and ImageOrientationPatient
/// (PlaneOrientationSequence), PixelSpacing and SliceThickness (PixelMeasuresSequence),
/// RescaleSlope and RescaleIntercept (PixelValueTransformationSequence) from the frame's item,
/// else the SharedFunctionalGroupsSequence, else the top level of the file.
///
/// The voxel axes are: i along the row direction (increasing column index), j along the column
/// direction, k along the normal; the spacing is `[PixelSpacing[1], PixelSpacing[0], step]`,
/// where the step comes from the slice positions (their mean gap), not SliceThickness. The
/// volume's [`Orientation`] is built from those directions (DICOM's LPS+) and the position of
/// the first slice. A single image has no step: SpacingBetweenSlices, else SliceThickness,
/// else 1 mm.
///
/// Samples: 8- or 16-bit, unsigned or signed, MONOCHROME1 or MONOCHROME2 (values are kept as
/// stored, not inverted), with RescaleSlope and RescaleIntercept applied. The native type
/// (`u8`, `u16`, `i16`) is kept when every slope is 1, every intercept an integer and the
/// rescaled values fit it (or fit the other 16-bit type); otherwise the samples are `f32`.
/// Uncompressed transfer syntaxes (implicit and explicit little endian, explicit big endian,
/// deflated) and the compressed ones the pure-Rust decoders read (RLE lossless, JPEG baseline,
/// extended and lossless) are read; another (JPEG-LS, whose decoder CharLS is C++; JPEG 2000,
/// whose pure-Rust decoder is unsound, see Cargo.toml) is refused by its UID and name before
/// any pixel data is read. Encapsulated frames are checked against Columns x Rows, one
/// component and BitsAllocated (JPEG headers, RLE segment offsets and lengths) before they
/// are decoded.
///
/// Refused, with a message naming the files: a `series` that names none of them, mixed Rows or
/// Columns, mixed pixel formats or PixelSpacing, mixed ImageOrientationPatient, two slices at
/// one position, a gap between slices that differs from the step by more than
/// [`SLICE_GAP_TOLERANCE`] (a missing slice, or non-uniform spacing), slices offset in their
/// plane by more than [`IN_PLANE_TOLERANCE`] (gantry tilt), multi-frame files without
/// per-frame functional groups, colour images.
pub fn read_dicom(path: impl AsRef<Path>, series: Option<&str>) -> Result<Volume> {
    let path = path.as_ref();
    let stack = Stack::new(path, choose(path, scan(path)?, series)?)?;
    stack.read(path, VoxelBox::whole(stack.dims))
}

/// Reads the voxels of `window` alone from a DICOM series: what
/// `read_dicom(path, series)?.window(window)` returns, with the window's own value range (see
/// [`read_volume_window`](super::read_volume_window)).
///
/// The headers of every file are read (up to Pixel Data, which is not read) to choose the
/// series, check its slices and sort them; then only the files of the slices in the window's
/// z-range are decoded, and cropped to its x and y.
///
/// The sample type depends on the rescaled range of the whole series (see [`read_dicom`]).
/// Where the headers decide it (every slope 1 and intercept 0; a fractional rescale; or a
/// range BitsStored allows that the type holds, such as 12 stored bits shifted by -1024 in
/// `i16`), or the window's slices rule out the narrower types, nothing else is decoded. Where
/// they cannot (16 stored bits shifted by an intercept), the other slices' pixel data is
/// decoded too, one file at a time and kept only as its smallest and largest value, so that
/// the type is the whole series' read: the memory of the window, the time of the whole.
///
/// An empty window, or one past the series' dims, is [`Error::InvalidParameter`]; a file
/// whose pixel data is damaged or cut short fails only the windows that decode it.
pub fn read_dicom_window(
    path: impl AsRef<Path>,
    series: Option<&str>,
    window: VoxelBox,
) -> Result<Volume> {
    let path = path.as_ref();
    let stack = Stack::new(path, choose(path, scan(path)?, series)?)?;
    check_window(path, stack.dims, window)?;
    stack.read(path, window)
}

/// Reads one DICOM file from memory (`bytes`: the whole file, preamble included): the volume
/// [`read_dicom`] reads from that file, a single image or an enhanced multi-frame one; `name`
/// stands for the file's path in messages (given the file's path, the messages are the file
/// reader's). What the `dicom` fuzz target drives.
pub fn read_dicom_bytes(name: impl AsRef<Path>, bytes: &[u8]) -> Result<Volume> {
    let path = name.as_ref();
    let stack = Stack::new(path, scan_bytes(path, bytes)?)?;
    stack.read(path, VoxelBox::whole(stack.dims))
}

/// What a DICOM series holds ([`VolumeInfo`](super::VolumeInfo)): its dims, spacing and
/// orientation from the headers of its files (read up to Pixel Data), and its sample type,
/// from the headers where they decide it (see [`read_dicom_window`]), else from the smallest
/// and largest values of the slices, decoded one file at a time (until they decide it, at
/// worst every file).
pub fn read_dicom_info(path: impl AsRef<Path>, series: Option<&str>) -> Result<VolumeInfo> {
    let path = path.as_ref();
    let stack = Stack::new(path, choose(path, scan(path)?, series)?)?;
    let scalar_type = stack.target(path, (f64::INFINITY, f64::NEG_INFINITY), 0..0)?;
    Ok(VolumeInfo {
        dims: stack.dims,
        spacing: stack.geometry.spacing,
        scalar_type,
        orientation: stack.geometry.orientation,
    })
}

/// The series in a DICOM folder (its files, not its subfolders), in the order of their
/// SeriesInstanceUIDs, each with its [`index`](DicomSeries::index) from 1. Files that are not
/// DICOM images are skipped; a folder with none is an error. A single file is a folder of one.
pub fn list_dicom_series(dir: impl AsRef<Path>) -> Result<Vec<DicomSeries>> {
    let dir = dir.as_ref();
    Ok(group(scan(dir)?)
        .into_values()
        .enumerate()
        .map(|(n, files)| summary(n + 1, &files))
        .collect())
}

/// The position in `list` (what [`list_dicom_series`] returned for `path`) of the series that
/// `choice` names, and so the one [`read_dicom`] reads.
///
/// `choice` is a SeriesInstanceUID, or an index from 1 as listed (a UID wins where both
/// match). Without a choice, the largest series: the most voxels (Rows x Columns x slices),
/// then the most slices, then the first in the listing's UID order. A choice that names no
/// series is an error listing them all.
pub fn choose_dicom_series(
    path: impl AsRef<Path>,
    list: &[DicomSeries],
    choice: Option<&str>,
) -> Result<usize> {
    pick(path.as_ref(), list, choice)
}

mod geometry;
mod pixels;
mod scan;

use geometry::*;
use pixels::*;
use scan::*;
