//! DICOM series (feature `dicom`): small series the tests write with dicom-rs, good and bad.

use crate::common::windows::{assert_bad_windows, assert_windows, vbox};
use crate::common::{assert_mentions, format_error};

use crate::common::harness::{cpu, Test};

use std::path::{Path, PathBuf};

use dicom_core::value::{DataSetSequence, PixelFragmentSequence, C};
use dicom_core::{DataElement, DicomValue, PrimitiveValue, Tag, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
use glam::{DMat3, DVec3};
use volslice::io::{
    list_dicom_series, read_dicom, read_dicom_info, read_dicom_window, read_volume,
    read_volume_info, read_volume_window, VolumeInfo,
};
use volslice::{ScalarData, ScalarType, Volume};

// ---------------------------------------------------------------------------------------------
// Writing series

const COLS: usize = 6;
const ROWS: usize = 5;

/// One slice to write: its geometry and samples; everything else has a default.
#[derive(Clone)]
struct Slice {
    series: String,
    description: String,
    rows: usize,
    cols: usize,
    iop: [f64; 6],
    ipp: [f64; 3],
    pixel_spacing: [f64; 2],
    samples: Samples,
    /// BitsStored (default: BitsAllocated).
    bits_stored: Option<u16>,
    slope: Option<f64>,
    intercept: Option<f64>,
    /// Decimals of ImagePositionPatient as written.
    decimals: usize,
    ts: &'static str,
    rle: bool,
    extra: Vec<(Tag, VR, PrimitiveValue)>,
}

#[derive(Clone)]
enum Samples {
    U8(Vec<u8>),
    /// Bit patterns of 16-bit samples; signed when the flag is set.
    U16(Vec<u16>, bool),
}

const AXIAL: [f64; 6] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// The test pattern's value at voxel (i, j, k): distinct for every voxel of a 6x5x7 series.
fn pattern(i: usize, j: usize, k: usize) -> i32 {
    (i + COLS * j + 30 * k) as i32
}

fn u8_slice(k: usize) -> Vec<u8> {
    (0..ROWS * COLS)
        .map(|p| pattern(p % COLS, p / COLS, k) as u8)
        .collect()
}

impl Slice {
    /// Slice `k` of an axial u8 series stepping 2.5 mm along +z (LPS) from (-100, -120, 30).
    fn axial(k: usize) -> Slice {
        Slice {
            series: "1.2.826.0.1.3680043.2.1125.1".into(),
            description: "AX TEST".into(),
            rows: ROWS,
            cols: COLS,
            iop: AXIAL,
            ipp: [-100.0, -120.0, 30.0 + 2.5 * k as f64],
            pixel_spacing: [0.8, 0.6],
            samples: Samples::U8(u8_slice(k)),
            bits_stored: None,
            slope: None,
            intercept: None,
            decimals: 6,
            ts: uids::EXPLICIT_VR_LITTLE_ENDIAN,
            rle: false,
            extra: Vec::new(),
        }
    }

    fn object(&self, k: usize) -> InMemDicomObject {
        let ds = |v: &[f64], decimals: usize| {
            PrimitiveValue::Strs(
                v.iter()
                    .map(|x| format!("{x:.decimals$}"))
                    .collect::<Vec<_>>()
                    .into(),
            )
        };
        let (bits, signed) = match &self.samples {
            Samples::U8(_) => (8u16, false),
            Samples::U16(_, signed) => (16u16, *signed),
        };
        let mut obj = InMemDicomObject::from_element_iter([
            DataElement::new(
                tags::SOP_CLASS_UID,
                VR::UI,
                PrimitiveValue::from(uids::CT_IMAGE_STORAGE),
            ),
            DataElement::new(
                tags::SOP_INSTANCE_UID,
                VR::UI,
                PrimitiveValue::from(format!("{}.{}", self.series, k + 100)),
            ),
            DataElement::new(tags::MODALITY, VR::CS, PrimitiveValue::from("CT")),
            DataElement::new(
                tags::SERIES_DESCRIPTION,
                VR::LO,
                PrimitiveValue::from(self.description.as_str()),
            ),
            DataElement::new(
                tags::SERIES_INSTANCE_UID,
                VR::UI,
                PrimitiveValue::from(self.series.as_str()),
            ),
            DataElement::new(
                tags::IMAGE_POSITION_PATIENT,
                VR::DS,
                ds(&self.ipp, self.decimals),
            ),
            DataElement::new(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&self.iop, 6)),
            DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
            DataElement::new(
                tags::PHOTOMETRIC_INTERPRETATION,
                VR::CS,
                PrimitiveValue::from("MONOCHROME2"),
            ),
            DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(self.rows as u16)),
            DataElement::new(
                tags::COLUMNS,
                VR::US,
                PrimitiveValue::from(self.cols as u16),
            ),
            DataElement::new(tags::PIXEL_SPACING, VR::DS, ds(&self.pixel_spacing, 4)),
            DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(bits)),
            DataElement::new(
                tags::BITS_STORED,
                VR::US,
                PrimitiveValue::from(self.bits_stored.unwrap_or(bits)),
            ),
            DataElement::new(
                tags::HIGH_BIT,
                VR::US,
                PrimitiveValue::from(self.bits_stored.unwrap_or(bits) - 1),
            ),
            DataElement::new(
                tags::PIXEL_REPRESENTATION,
                VR::US,
                PrimitiveValue::from(u16::from(signed)),
            ),
        ]);
        if let Some(s) = self.slope {
            obj.put(DataElement::new(tags::RESCALE_SLOPE, VR::DS, ds(&[s], 4)));
        }
        if let Some(b) = self.intercept {
            obj.put(DataElement::new(
                tags::RESCALE_INTERCEPT,
                VR::DS,
                ds(&[b], 4),
            ));
        }
        for (tag, vr, v) in &self.extra {
            obj.put(DataElement::new(*tag, *vr, v.clone()));
        }
        let pixels = if self.rle {
            let frame = match &self.samples {
                Samples::U8(v) => rle(std::slice::from_ref(v)),
                Samples::U16(v, _) => rle(&[
                    v.iter().map(|x| (x >> 8) as u8).collect(),
                    v.iter().map(|&x| x as u8).collect(),
                ]),
            };
            let offsets: C<u32> = C::new();
            DataElement::new(
                tags::PIXEL_DATA,
                VR::OB,
                DicomValue::PixelSequence(PixelFragmentSequence::new(offsets, vec![frame])),
            )
        } else {
            match &self.samples {
                Samples::U8(v) => DataElement::new(
                    tags::PIXEL_DATA,
                    VR::OB,
                    PrimitiveValue::U8(v.clone().into()),
                ),
                Samples::U16(v, _) => DataElement::new(
                    tags::PIXEL_DATA,
                    VR::OW,
                    PrimitiveValue::U16(v.clone().into()),
                ),
            }
        };
        obj.put(pixels);
        obj
    }

    fn write(&self, dir: &Path, name: &str, k: usize) -> PathBuf {
        let ts = if self.rle {
            uids::RLE_LOSSLESS
        } else {
            self.ts
        };
        let file = self
            .object(k)
            .with_meta(FileMetaTableBuilder::new().transfer_syntax(ts))
            .expect("meta table");
        let p = dir.join(name);
        file.write_to_file(&p).expect("write DICOM file");
        p
    }
}

/// DICOM RLE Lossless of one frame: a 64-byte header and one PackBits segment per byte plane,
/// written as literal runs only (valid RLE, if not small).
fn rle(planes: &[Vec<u8>]) -> Vec<u8> {
    let segments: Vec<Vec<u8>> = planes
        .iter()
        .map(|plane| {
            let mut seg = Vec::new();
            for run in plane.chunks(128) {
                seg.push((run.len() - 1) as u8);
                seg.extend_from_slice(run);
            }
            if seg.len() % 2 == 1 {
                seg.push(0);
            }
            seg
        })
        .collect();
    let mut header = [0u32; 16];
    header[0] = segments.len() as u32;
    let mut offset = 64;
    for (n, s) in segments.iter().enumerate() {
        header[n + 1] = offset;
        offset += s.len() as u32;
    }
    let mut out: Vec<u8> = header.iter().flat_map(|h| h.to_le_bytes()).collect();
    for s in segments {
        out.extend(s);
    }
    out
}

/// A fresh folder under the system's temporary directory, removed when dropped.
fn tmp() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("volslice-dicom-")
        .tempdir()
        .expect("temp dir")
}

/// Writes slices `0..n` of `make(k)` under names that sort them backwards (so that the reader
/// must sort them by position).
fn write_series(dir: &Path, n: usize, make: impl Fn(usize) -> Slice) -> Vec<PathBuf> {
    (0..n)
        .map(|k| {
            let s = make(k);
            s.write(dir, &format!("IM{:04}", (7 * k + 3) % 11 + 10 * (n - k)), k)
        })
        .collect()
}

fn ras(v: [f64; 3]) -> DVec3 {
    DVec3::new(-v[0], -v[1], v[2])
}

fn assert_close(a: DVec3, b: DVec3, what: &str) {
    assert!((a - b).length() < 1e-5, "{what}: {a} != {b}");
}

fn assert_pattern(v: &Volume, f: impl Fn(usize, usize, usize) -> f64) {
    let [nx, ny, nz] = v.dims();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let (got, want) = (v.voxel(i, j, k), f(i as usize, j as usize, k as usize));
                assert!(
                    (got - want).abs() < 1e-4,
                    "voxel ({i}, {j}, {k}): {got}, expected {want}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Tests

/// Dims, spacing (columns, rows, step), orientation and values of an axial u8 series whose file
/// names do not follow its positions; read_volume reads the folder the same way.
fn axial_u8_series_sorted_by_position() {
    let dir = tmp();
    write_series(dir.path(), 5, Slice::axial);
    let v = read_dicom(dir.path(), None).expect("read series");
    assert_eq!(v.dims(), [6, 5, 5]);
    assert_close(v.spacing(), DVec3::new(0.6, 0.8, 2.5), "spacing");
    assert_eq!(v.data().scalar_type(), ScalarType::U8);
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));
    let o = v.orientation().expect("oriented");
    assert_close(o.axes().x_axis, DVec3::new(-1.0, 0.0, 0.0), "i axis");
    assert_close(o.axes().y_axis, DVec3::new(0.0, -1.0, 0.0), "j axis");
    assert_close(o.axes().z_axis, DVec3::new(0.0, 0.0, 1.0), "k axis");
    assert_close(o.origin(), DVec3::new(100.0, 120.0, 30.0), "origin");
    assert_eq!(o.axis_code(), "LPS");

    let again = read_volume(dir.path()).expect("read_volume of a folder");
    assert_eq!(again.data(), v.data());
}

/// A series rotated 30 degrees about (1, 1, 1), stepping along its normal: the axes and origin
/// are the LPS directions turned into RAS, and k follows the normal even when the files are
/// written from the far end.
fn oblique_series_orientation() {
    let rot = DMat3::from_axis_angle(DVec3::ONE.normalize(), 30f64.to_radians());
    let (row, col) = (rot * DVec3::X, rot * DVec3::Y);
    let normal = row.cross(col);
    let origin = DVec3::new(12.5, -40.0, 7.25);
    let step = 1.25;
    let dir = tmp();
    let iop = [row.x, row.y, row.z, col.x, col.y, col.z];
    write_series(dir.path(), 6, |k| Slice {
        iop,
        ipp: (origin + normal * (step * k as f64)).to_array(),
        ..Slice::axial(k)
    });
    let v = read_dicom(dir.path(), None).expect("read oblique series");
    assert_eq!(v.dims(), [6, 5, 6]);
    assert!((v.spacing().z - step).abs() < 1e-5, "step {}", v.spacing());
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));
    let o = v.orientation().expect("oriented");
    assert_close(o.axes().x_axis, ras(row.to_array()), "i axis");
    assert_close(o.axes().y_axis, ras(col.to_array()), "j axis");
    assert_close(o.axes().z_axis, ras(normal.to_array()), "k axis");
    assert_close(o.origin(), ras(origin.to_array()), "origin");
}

/// u16 (with bits above BitsStored set, which are dropped) and signed i16 (12 stored bits,
/// negative values sign-extended) keep their types and values.
fn u16_and_i16_values() {
    let dir = tmp();
    let value = |i, j, k| 50000 + 100 * pattern(i, j, k);
    write_series(dir.path(), 4, |k| {
        let px = (0..ROWS * COLS)
            .map(|p| value(p % COLS, p / COLS, k) as u16)
            .collect();
        Slice {
            samples: Samples::U16(px, false),
            ..Slice::axial(k)
        }
    });
    let v = read_dicom(dir.path(), None).expect("u16 series");
    assert_eq!(v.data().scalar_type(), ScalarType::U16);
    assert_pattern(&v, |i, j, k| f64::from(value(i, j, k)));

    // 12 bits stored, garbage in the 4 bits above them.
    let dir = tmp();
    let signed = |i, j, k| pattern(i, j, k) * 16 - 1500;
    write_series(dir.path(), 4, |k| {
        let px = (0..ROWS * COLS)
            .map(|p| (signed(p % COLS, p / COLS, k) as u16 & 0x0fff) | 0xa000)
            .collect();
        Slice {
            samples: Samples::U16(px, true),
            bits_stored: Some(12),
            ..Slice::axial(k)
        }
    });
    let v = read_dicom(dir.path(), None).expect("i16 series");
    assert_eq!(v.data().scalar_type(), ScalarType::I16);
    assert_pattern(&v, |i, j, k| f64::from(signed(i, j, k)));
    let ScalarData::I16(d) = v.data() else {
        unreachable!()
    };
    assert!(d.iter().any(|&x| x < 0), "negative samples");
}

/// RescaleSlope and RescaleIntercept: an integral shift keeps a native type that holds the
/// result (u16 -1024 becomes i16, u8 +100 becomes u16), a fractional slope gives f32.
fn rescale_native_or_f32() {
    let u16_series = |slope: f64, intercept: f64| {
        let dir = tmp();
        write_series(dir.path(), 4, |k| {
            let px = (0..ROWS * COLS)
                .map(|p| (20 * pattern(p % COLS, p / COLS, k)) as u16)
                .collect();
            Slice {
                samples: Samples::U16(px, false),
                slope: Some(slope),
                intercept: Some(intercept),
                ..Slice::axial(k)
            }
        });
        read_dicom(dir.path(), None).expect("rescaled series")
    };
    let v = u16_series(1.0, -1024.0);
    assert_eq!(v.data().scalar_type(), ScalarType::I16);
    assert_pattern(&v, |i, j, k| f64::from(20 * pattern(i, j, k) - 1024));
    let v = u16_series(0.5, 10.0);
    assert_eq!(v.data().scalar_type(), ScalarType::F32);
    assert_pattern(&v, |i, j, k| f64::from(20 * pattern(i, j, k)) * 0.5 + 10.0);
    let v = u16_series(1.0, -0.5);
    assert_eq!(v.data().scalar_type(), ScalarType::F32);
    let v = u16_series(1.0, 7.0);
    assert_eq!(v.data().scalar_type(), ScalarType::U16);
    assert_pattern(&v, |i, j, k| f64::from(20 * pattern(i, j, k) + 7));

    // Four slices reach 119 + 100, which u8 holds; seven reach 209 + 100, which it does not.
    for (n, ty) in [(4, ScalarType::U8), (7, ScalarType::U16)] {
        let dir = tmp();
        write_series(dir.path(), n, |k| Slice {
            intercept: Some(100.0),
            ..Slice::axial(k)
        });
        let v = read_dicom(dir.path(), None).expect("u8 + 100");
        assert_eq!(v.data().scalar_type(), ty, "{n} slices");
        assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k) + 100));
    }
    let dir = tmp();
    write_series(dir.path(), 4, |k| Slice {
        intercept: Some(-100.0),
        ..Slice::axial(k)
    });
    let v = read_dicom(dir.path(), None).expect("u8 - 100");
    assert_eq!(v.data().scalar_type(), ScalarType::I16);
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k) - 100));
}

/// Positions written with two decimals (a 0.625 mm step as 0.63, 1.25, 1.88, ...) are
/// accepted and the step is their mean gap; a gap off the step by less than the tolerance
/// (1% + 0.01 mm: 0.035 mm at 2.5 mm) passes, one off by more is refused.
fn jittered_positions_within_tolerance() {
    let dir = tmp();
    write_series(dir.path(), 7, |k| Slice {
        ipp: [-100.0, -120.0, 0.625 * k as f64],
        decimals: 2,
        ..Slice::axial(k)
    });
    let v = read_dicom(dir.path(), None).expect("jittered series");
    assert_eq!(v.dims(), [6, 5, 7]);
    assert!((v.spacing().z - 0.625).abs() < 1e-3, "{}", v.spacing());
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));

    let at = |zs: [f64; 5]| {
        let dir = tmp();
        write_series(dir.path(), 5, |k| Slice {
            ipp: [-100.0, -120.0, zs[k]],
            ..Slice::axial(k)
        });
        read_dicom(dir.path(), None)
    };
    at([0.0, 2.5, 5.03, 7.5, 10.0]).expect("0.03 mm off the step is within tolerance");
    // Jitter as scanners write it (2.4% here) is read at the mean spacing, with a warning.
    let v = at([0.0, 2.5, 5.06, 7.5, 10.0]).expect("2.4% jitter is read");
    assert!((v.spacing().z - 2.5).abs() < 1e-9, "{}", v.spacing());
    // Beyond 10% of the step: refused, naming the gap.
    let msg = format_error(at([0.0, 2.5, 5.4, 7.5, 10.0]));
    assert_mentions(
        &msg,
        &["slice gap of 2.900 mm", "2.500", "5.400", "not uniform"],
    );
}

/// A real series' jitter (issue 37: gaps of 6.958-7.071 mm around 7.0 mm, 20 slices) loads at
/// the mean spacing, within 1% of a slice of where the positions put the slices.
fn scanner_jitter_loads_at_the_mean_spacing() {
    let dir = tmp();
    let jitter = [
        0.0, 0.042, -0.03, 0.071, -0.042, 0.02, 0.0, -0.01, 0.05, -0.06,
    ];
    let z = |k: usize| 7.0 * k as f64 + jitter[k % jitter.len()];
    write_series(dir.path(), 20, |k| Slice {
        ipp: [-100.0, -120.0, z(k)],
        ..Slice::axial(k)
    });
    let v = read_dicom(dir.path(), None).expect("a jittered series loads");
    assert_eq!(v.dims()[2], 20);
    let mean = (z(19) - z(0)) / 19.0;
    assert!(
        (v.spacing().z - mean).abs() < 1e-9,
        "{} vs {mean}",
        v.spacing()
    );
    for k in 0..20 {
        let at = v.spacing().z * k as f64 + z(0);
        // The jitter itself (at most 0.071 mm) plus the mean's drift from 7.0 over 19 gaps.
        let drift = 19.0 * (mean - 7.0).abs();
        assert!(
            (at - z(k)).abs() <= 0.071 + drift + 1e-9,
            "slice {k}: {at} vs {}",
            z(k)
        );
    }
}

/// PixelData whose length does not match Columns x Rows x BitsAllocated / 8 is an error naming
/// both numbers (issue 37: 8 bits allocated over twice the bytes was read as garbage); one
/// byte of padding (DICOM's even length) is not.
fn pixel_data_length_must_match() {
    let dir = tmp();
    write_series(dir.path(), 3, |k| Slice {
        samples: Samples::U8(vec![7; 2 * ROWS * COLS]),
        ..Slice::axial(k)
    });
    let msg = format_error(read_dicom(dir.path(), None));
    assert_mentions(
        &msg,
        &[
            &format!("holds {} bytes", 2 * ROWS * COLS),
            &format!("need {}", ROWS * COLS),
            "BitsAllocated",
        ],
    );
}

/// A missing slice is named by its gap and the positions around it.
fn missing_slice_named() {
    let dir = tmp();
    let files = write_series(dir.path(), 6, |k| {
        let k = if k >= 3 { k + 1 } else { k };
        Slice {
            ipp: [-100.0, -120.0, 10.0 + 2.5 * k as f64],
            ..Slice::axial(k)
        }
    });
    let msg = format_error(read_dicom(dir.path(), None));
    assert_mentions(
        &msg,
        &[
            "slice gap of 5.000 mm between positions 15.000",
            "and 20.000",
            "steps 2.500 mm",
            "a slice is missing",
        ],
    );
    let name = files[2].file_name().unwrap().to_string_lossy().into_owned();
    assert_mentions(&msg, &[&name]);
}

/// Writes two series into `dir`: `A` (4 slices of 6x5, 120 voxels, "AX T1") and `B` (5 of 3x4,
/// 60 voxels, "SAG T2", every sample its slice's index); `A` is listed first (UID order).
fn two_series(dir: &Path) {
    for k in 0..4 {
        Slice {
            series: SERIES_A.into(),
            description: "AX T1".into(),
            ..Slice::axial(k)
        }
        .write(dir, &format!("a{k}.dcm"), k);
    }
    for k in 0..5 {
        Slice {
            series: SERIES_B.into(),
            description: "SAG T2".into(),
            rows: 4,
            cols: 3,
            samples: Samples::U8(vec![k as u8; 12]),
            ..Slice::axial(k)
        }
        .write(dir, &format!("b{k}.dcm"), k);
    }
}

const SERIES_A: &str = "1.2.3.4.100";
const SERIES_B: &str = "1.2.3.4.200";

/// The command line's `volslice ARGS...`: its exit status, stdout and stderr.
fn volslice(args: &[&std::ffi::OsStr]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_volslice"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("run volslice");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Two series in one folder: listed by list_dicom_series with their index, UID, modality,
/// description, files, slices and size, and each read when picked by its UID or its index.
fn series_picked_by_uid_or_index() {
    let dir = tmp();
    two_series(dir.path());
    let (a, b) = (SERIES_A, SERIES_B);
    let list = list_dicom_series(dir.path()).expect("list");
    assert_eq!(list.len(), 2);
    assert_eq!(
        (
            list[0].index,
            list[0].uid.as_str(),
            list[0].description.as_str()
        ),
        (1, a, "AX T1")
    );
    assert_eq!(
        (list[0].files, list[0].slices, list[0].rows, list[0].columns),
        (4, 4, 5, 6)
    );
    assert_eq!(list[0].modality, "CT");
    assert_eq!(list[0].voxels(), 120);
    assert_eq!(
        (
            list[1].index,
            list[1].uid.as_str(),
            list[1].slices,
            list[1].rows,
            list[1].columns
        ),
        (2, b, 5, 4, 3)
    );
    for pick in [a, "1", " 1 "] {
        let v = read_dicom(dir.path(), Some(pick)).expect(pick);
        assert_eq!(v.dims(), [6, 5, 4], "--series {pick:?}");
        assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));
    }
    for pick in [b, "2"] {
        let vb = read_dicom(dir.path(), Some(pick)).expect(pick);
        assert_eq!(vb.dims(), [3, 4, 5], "--series {pick:?}");
        assert_pattern(&vb, |_, _, k| k as f64);
        let info = read_dicom_info(dir.path(), Some(pick)).expect(pick);
        assert_eq!(info, VolumeInfo::of(&vb));
    }
    assert_eq!(
        volslice::io::choose_dicom_series(dir.path(), &list, Some("2")).unwrap(),
        1
    );
}

/// Without --series, the largest series is read (the most voxels, then the most slices, then
/// the first UID), and the command line says which in one warning line naming how to pick
/// another.
fn largest_series_read_by_default_with_a_warning() {
    let dir = tmp();
    two_series(dir.path());
    let v = read_dicom(dir.path(), None).expect("the largest by default");
    assert_eq!(v.dims(), [6, 5, 4], "A (120 voxels) over B (60)");
    assert_eq!(
        read_volume(dir.path()).expect("read_volume").data(),
        v.data()
    );
    let (ok, _, err) = volslice(&["inspect".as_ref(), "--no-gpu".as_ref(), dir.path().as_ref()]);
    assert!(ok, "{err}");
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("series")).collect();
    assert_eq!(warnings.len(), 1, "one warning line: {err}");
    assert_mentions(
        warnings[0],
        &[
            "WARN",
            "2 series here",
            "reading the largest",
            SERIES_A,
            "AX T1",
            "--series N",
            "--series UID",
        ],
    );
    // With a choice, no warning.
    let (ok, _, err) = volslice(&[
        "inspect".as_ref(),
        "--no-gpu".as_ref(),
        "--series".as_ref(),
        "2".as_ref(),
        dir.path().as_ref(),
    ]);
    assert!(ok && !err.contains("WARN"), "{err}");

    // Ties: a third series of 120 voxels in more slices (8 of 3x5) wins over A; one of 120
    // voxels in 4 slices (as A) loses to A, the first in UID order.
    for (uid, slices, rows, cols, wins) in [
        ("1.2.3.4.300", 8, 5, 3, true),
        ("1.2.3.4.150", 4, 5, 6, false),
    ] {
        let dir = tmp();
        two_series(dir.path());
        for k in 0..slices {
            Slice {
                series: uid.into(),
                rows,
                cols,
                samples: Samples::U8(vec![7; rows * cols]),
                ..Slice::axial(k)
            }
            .write(dir.path(), &format!("c{k}.dcm"), k);
        }
        let list = list_dicom_series(dir.path()).unwrap();
        let chosen = volslice::io::choose_dicom_series(dir.path(), &list, None).unwrap();
        let want = if wins { uid } else { SERIES_A };
        assert_eq!(list[chosen].uid, want, "{uid}");
        let v = read_dicom(dir.path(), None).unwrap();
        assert_eq!(v.dims()[2] as usize, list[chosen].slices, "{uid}");
    }
}

/// An index past the listing, 0, or a UID that is not there: refused, listing every series
/// with its index.
fn bad_series_choice_lists_the_series() {
    let dir = tmp();
    two_series(dir.path());
    for (pick, words) in [
        ("3", &["--series 3", "no series 3", "from 1 to 2"][..]),
        ("0", &["no series 0", "from 1 to 2"][..]),
        (
            "9.9.9",
            &["no series 9.9.9", "no SeriesInstanceUID and no index"][..],
        ),
    ] {
        let msg = format_error(read_dicom(dir.path(), Some(pick)));
        assert_mentions(&msg, words);
        assert_mentions(
            &msg,
            &[
                &dir.path().display().to_string(),
                &format!("1: {SERIES_A} \"AX T1\" (CT, 4 slices of 6x5)"),
                &format!("2: {SERIES_B} \"SAG T2\" (CT, 5 slices of 3x4)"),
            ],
        );
        let (ok, _, err) = volslice(&[
            "inspect".as_ref(),
            "--no-gpu".as_ref(),
            "--series".as_ref(),
            pick.as_ref(),
            dir.path().as_ref(),
        ]);
        assert!(!ok);
        assert_mentions(&err, words);
    }
}

/// `volslice inspect FOLDER` lists the series, in text and in JSON, marking the one read.
fn inspect_lists_the_series() {
    let dir = tmp();
    two_series(dir.path());
    let (ok, out, err) = volslice(&["inspect".as_ref(), "--no-gpu".as_ref(), dir.path().as_ref()]);
    assert!(ok, "{err}");
    assert_mentions(
        &out,
        &[
            "DICOM series 2 here",
            &format!("*   1  {SERIES_A}  CT  \"AX T1\"  4 files, 4 slices of 6x5"),
            &format!("    2  {SERIES_B}  CT  \"SAG T2\"  5 files, 5 slices of 3x4"),
        ],
    );
    let (ok, out, err) = volslice(&[
        "inspect".as_ref(),
        "--no-gpu".as_ref(),
        "--json".as_ref(),
        "--series".as_ref(),
        SERIES_B.as_ref(),
        dir.path().as_ref(),
    ]);
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    assert_eq!(json["dims"], serde_json::json!([3, 4, 5]));
    let list = json["dicom_series"].as_array().expect("dicom_series");
    assert_eq!(list.len(), 2);
    assert_eq!(
        list[0],
        serde_json::json!({
            "index": 1, "uid": SERIES_A, "modality": "CT", "description": "AX T1",
            "files": 4, "slices": 4, "rows": 5, "columns": 6, "read": false,
        })
    );
    assert_eq!(list[1]["uid"], SERIES_B);
    assert_eq!(list[1]["read"], true);
    // Another format has no such key.
    let nrrd = dir.path().join("x.nrrd");
    let mut bytes =
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n".to_vec();
    bytes.extend(0..8u8);
    std::fs::write(&nrrd, bytes).unwrap();
    let (ok, out, err) = volslice(&[
        "inspect".as_ref(),
        "--no-gpu".as_ref(),
        "--json".as_ref(),
        nrrd.as_ref(),
    ]);
    assert!(ok, "{err}");
    let json: serde_json::Value = serde_json::from_str(&out).expect("JSON");
    assert_eq!(json["dicom_series"], serde_json::Value::Null);
}

/// An item of a functional-group macro: `seq` holding one item of `elements`.
fn macro_seq(
    seq: Tag,
    elements: Vec<DataElement<InMemDicomObject>>,
) -> DataElement<InMemDicomObject> {
    DataElement::new(
        seq,
        VR::SQ,
        DataSetSequence::from(vec![InMemDicomObject::from_element_iter(elements)]),
    )
}

fn ds_value(v: &[f64]) -> PrimitiveValue {
    PrimitiveValue::Strs(v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().into())
}

/// An enhanced CT image of `frames` frames of 6x5 u16 samples, stored in the order `order`
/// (frame `f` of the file is slice `order[f]` of the volume): oblique (30 degrees about
/// (1, 1, 1)), stepping 1.75 mm along its normal from (12.5, -40, 7.25); the orientation and
/// PixelSpacing 0.8\0.6 in SharedFunctionalGroupsSequence, each frame's position and a
/// RescaleIntercept of -1000 + 10 x slice in PerFrameFunctionalGroupsSequence; stored values
/// `pattern + 100`, so the rescaled ones are `pattern - 900 + 10 k`. `encoded`: the frames RLE
/// encoded, one fragment each.
fn enhanced_ct(order: &[usize], encoded: bool) -> (InMemDicomObject, [DVec3; 3]) {
    let rot = DMat3::from_axis_angle(DVec3::ONE.normalize(), 30f64.to_radians());
    let (row, col) = (rot * DVec3::X, rot * DVec3::Y);
    let normal = row.cross(col);
    let origin = DVec3::new(12.5, -40.0, 7.25);
    let mut obj = Slice::axial(0).object(0);
    for tag in [
        tags::IMAGE_POSITION_PATIENT,
        tags::IMAGE_ORIENTATION_PATIENT,
        tags::PIXEL_SPACING,
    ] {
        obj.remove_element(tag);
    }
    obj.put(DataElement::new(
        tags::SOP_CLASS_UID,
        VR::UI,
        PrimitiveValue::from(uids::ENHANCED_CT_IMAGE_STORAGE),
    ));
    obj.put(DataElement::new(
        tags::NUMBER_OF_FRAMES,
        VR::IS,
        PrimitiveValue::from(order.len().to_string()),
    ));
    for (tag, v) in [
        (tags::BITS_ALLOCATED, 16u16),
        (tags::BITS_STORED, 16),
        (tags::HIGH_BIT, 15),
    ] {
        obj.put(DataElement::new(tag, VR::US, PrimitiveValue::from(v)));
    }
    obj.put(DataElement::new(
        tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE,
        VR::SQ,
        DataSetSequence::from(vec![InMemDicomObject::from_element_iter([
            macro_seq(
                tags::PLANE_ORIENTATION_SEQUENCE,
                vec![DataElement::new(
                    tags::IMAGE_ORIENTATION_PATIENT,
                    VR::DS,
                    ds_value(&[row.x, row.y, row.z, col.x, col.y, col.z]),
                )],
            ),
            macro_seq(
                tags::PIXEL_MEASURES_SEQUENCE,
                vec![
                    DataElement::new(tags::PIXEL_SPACING, VR::DS, ds_value(&[0.8, 0.6])),
                    DataElement::new(tags::SLICE_THICKNESS, VR::DS, ds_value(&[1.75])),
                ],
            ),
        ])]),
    ));
    let per_frame: Vec<InMemDicomObject> = order
        .iter()
        .map(|&k| {
            let ipp = origin + normal * (1.75 * k as f64);
            InMemDicomObject::from_element_iter([
                macro_seq(
                    tags::PLANE_POSITION_SEQUENCE,
                    vec![DataElement::new(
                        tags::IMAGE_POSITION_PATIENT,
                        VR::DS,
                        ds_value(&ipp.to_array()),
                    )],
                ),
                macro_seq(
                    tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE,
                    vec![
                        DataElement::new(
                            tags::RESCALE_INTERCEPT,
                            VR::DS,
                            ds_value(&[-1000.0 + 10.0 * k as f64]),
                        ),
                        DataElement::new(tags::RESCALE_SLOPE, VR::DS, ds_value(&[1.0])),
                    ],
                ),
            ])
        })
        .collect();
    obj.put(DataElement::new(
        tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE,
        VR::SQ,
        DataSetSequence::from(per_frame),
    ));
    let frame = |k: usize| -> Vec<u16> {
        (0..ROWS * COLS)
            .map(|p| (pattern(p % COLS, p / COLS, k) + 100) as u16)
            .collect()
    };
    if encoded {
        let fragments: Vec<Vec<u8>> = order
            .iter()
            .map(|&k| {
                let v = frame(k);
                rle(&[
                    v.iter().map(|x| (x >> 8) as u8).collect(),
                    v.iter().map(|&x| x as u8).collect(),
                ])
            })
            .collect();
        obj.put(DataElement::new(
            tags::PIXEL_DATA,
            VR::OB,
            DicomValue::PixelSequence(PixelFragmentSequence::new(C::<u32>::new(), fragments)),
        ));
    } else {
        let all: Vec<u16> = order.iter().flat_map(|&k| frame(k)).collect();
        obj.put(DataElement::new(
            tags::PIXEL_DATA,
            VR::OW,
            PrimitiveValue::U16(all.into()),
        ));
    }
    (obj, [row, col, origin])
}

fn write_object(obj: InMemDicomObject, ts: &str, path: &Path) {
    obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(ts))
        .expect("meta table")
        .write_to_file(path)
        .expect("write DICOM file");
}

/// An enhanced (multi-frame) CT image reads as a volume of its frames, sorted along the normal
/// whatever their order in the file: each frame's position and rescale from its per-frame
/// functional groups, the orientation and pixel spacing from the shared ones; native and RLE
/// (one fragment per frame) alike, windows equal to the whole read, listed as one file of 7
/// slices.
fn enhanced_multi_frame() {
    let order = [3, 0, 6, 1, 5, 2, 4];
    let dir = tmp();
    let mut reference: Option<Volume> = None;
    for (rle_frames, ts) in [
        (false, uids::EXPLICIT_VR_LITTLE_ENDIAN),
        (true, uids::RLE_LOSSLESS),
    ] {
        let (obj, [row, col, origin]) = enhanced_ct(&order, rle_frames);
        let p = dir
            .path()
            .join(if rle_frames { "rle.dcm" } else { "native.dcm" });
        write_object(obj, ts, &p);
        let v = read_dicom(&p, None).unwrap_or_else(|e| panic!("{ts}: {e}"));
        assert_eq!(v.dims(), [6, 5, 7], "{ts}");
        assert_close(v.spacing(), DVec3::new(0.6, 0.8, 1.75), "spacing");
        assert_eq!(v.data().scalar_type(), ScalarType::I16, "{ts}");
        assert_pattern(&v, |i, j, k| {
            f64::from(pattern(i, j, k) - 900 + 10 * k as i32)
        });
        let o = v.orientation().expect("oriented");
        assert_close(o.axes().x_axis, ras(row.to_array()), "i axis");
        assert_close(o.axes().y_axis, ras(col.to_array()), "j axis");
        assert_close(o.axes().z_axis, ras(row.cross(col).to_array()), "k axis");
        assert_close(
            o.origin(),
            ras(origin.to_array()),
            "origin (slice 0, the file's frame 2)",
        );
        assert_windows(ts, &v, |w| read_dicom_window(&p, None, w));
        assert_eq!(read_dicom_info(&p, None).unwrap(), VolumeInfo::of(&v));
        assert_eq!(read_volume(&p).unwrap().data(), v.data());
        let list = list_dicom_series(&p).unwrap();
        assert_eq!((list[0].files, list[0].slices), (1, 7));
        if let Some(r) = &reference {
            assert_eq!(v.data(), r.data(), "RLE reads as native");
        }
        reference = Some(v);
    }
    // PixelSpacing in a frame's own item wins over the shared one: mixed spacing is refused,
    // naming the frame.
    let (mut obj, _) = enhanced_ct(&order, false);
    let mut items = obj
        .element(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE)
        .unwrap()
        .items()
        .unwrap()
        .to_vec();
    items[4].put(macro_seq(
        tags::PIXEL_MEASURES_SEQUENCE,
        vec![DataElement::new(
            tags::PIXEL_SPACING,
            VR::DS,
            ds_value(&[0.9, 0.6]),
        )],
    ));
    obj.put(DataElement::new(
        tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE,
        VR::SQ,
        DataSetSequence::from(items),
    ));
    let p = dir.path().join("mixed.dcm");
    write_object(obj, uids::EXPLICIT_VR_LITTLE_ENDIAN, &p);
    assert_mentions(
        &format_error(read_dicom(&p, None)),
        &["mixed PixelSpacing", "mixed.dcm frame 5", "[0.9, 0.6]"],
    );
    // Fewer per-frame items than frames, and pixel data short of the frames: named.
    let (mut obj, _) = enhanced_ct(&order, false);
    obj.put(DataElement::new(
        tags::NUMBER_OF_FRAMES,
        VR::IS,
        PrimitiveValue::from("8"),
    ));
    let p = dir.path().join("count.dcm");
    write_object(obj, uids::EXPLICIT_VR_LITTLE_ENDIAN, &p);
    assert_mentions(
        &format_error(read_dicom(&p, None)),
        &["NumberOfFrames is 8", "holds 7 items"],
    );
    let (mut obj, _) = enhanced_ct(&order, false);
    obj.put(DataElement::new(
        tags::PIXEL_DATA,
        VR::OW,
        PrimitiveValue::U16(vec![0u16; ROWS * COLS * 6].into()),
    ));
    let p = dir.path().join("short.dcm");
    write_object(obj, uids::EXPLICIT_VR_LITTLE_ENDIAN, &p);
    assert_mentions(
        &format_error(read_dicom(&p, None)),
        &[
            "short.dcm",
            "holds 360 bytes",
            "7 frames of 6x5",
            "need 420",
        ],
    );
}

/// Slices that cannot stack into one grid: each refused, naming what differs and where.
fn malformed_series_refused() {
    let refused = |n: usize, make: &dyn Fn(usize) -> Slice, words: &[&str]| {
        let dir = tmp();
        write_series(dir.path(), n, make);
        let msg = format_error(read_dicom(dir.path(), None));
        assert_mentions(&msg, words);
        assert_mentions(&msg, &[&dir.path().display().to_string()]);
    };
    // Mixed sizes.
    refused(
        4,
        &|k| {
            let mut s = Slice::axial(k);
            if k == 2 {
                s.rows = 4;
                s.samples = Samples::U8(vec![0; 4 * COLS]);
            }
            s
        },
        &["mixed image sizes", "6x5", "6x4"],
    );
    // Gantry tilt: each slice 2.5 mm up and tan(15 deg) * 2.5 mm along y.
    let tan = 15f64.to_radians().tan();
    refused(
        4,
        &|k| Slice {
            ipp: [-100.0, -120.0 + 2.5 * tan * k as f64, 30.0 + 2.5 * k as f64],
            ..Slice::axial(k)
        },
        &["sheared", "gantry tilt of 15.00 degrees"],
    );
    // Two slices at one position.
    refused(
        4,
        &|k| Slice {
            ipp: [-100.0, -120.0, 30.0 + 2.5 * k.min(2) as f64],
            ..Slice::axial(k)
        },
        &["two slices at position 35.000"],
    );
    // Mixed orientations.
    refused(
        4,
        &|k| Slice {
            iop: if k == 1 {
                [1.0, 0.0, 0.0, 0.0, 0.0, -1.0]
            } else {
                AXIAL
            },
            ..Slice::axial(k)
        },
        &["mixed ImageOrientationPatient"],
    );
    // Mixed pixel spacing.
    refused(
        3,
        &|k| Slice {
            pixel_spacing: if k == 0 { [0.8, 0.6] } else { [0.8, 0.7] },
            ..Slice::axial(k)
        },
        &["mixed PixelSpacing"],
    );
    // Colour, multi-frame and 32-bit images.
    let with = |extra: Vec<(Tag, VR, PrimitiveValue)>| {
        move |k| Slice {
            extra: extra.clone(),
            ..Slice::axial(k)
        }
    };
    refused(
        2,
        &with(vec![(
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            PrimitiveValue::from("RGB"),
        )]),
        &["\"RGB\"", "MONOCHROME2"],
    );
    refused(
        2,
        &with(vec![(
            tags::NUMBER_OF_FRAMES,
            VR::IS,
            PrimitiveValue::from("2"),
        )]),
        &["multi-frame", "2 frames"],
    );
    refused(
        2,
        &with(vec![(
            tags::RESCALE_SLOPE,
            VR::DS,
            PrimitiveValue::from("abc"),
        )]),
        &["RescaleSlope"],
    );
    refused(
        2,
        &with(vec![(
            tags::BITS_ALLOCATED,
            VR::US,
            PrimitiveValue::from(32u16),
        )]),
        &["BitsAllocated 32", "8- and 16-bit"],
    );
    // Issue 37: each named by its attribute, before anything derived from it fails.
    refused(
        2,
        &with(vec![(
            tags::RESCALE_SLOPE,
            VR::DS,
            PrimitiveValue::from("1e300"),
        )]),
        &["RescaleSlope 1e300", "f32"],
    );
    refused(
        2,
        &with(vec![(
            tags::PIXEL_SPACING,
            VR::DS,
            PrimitiveValue::from("1e20\\1e20"),
        )]),
        &["PixelSpacing", "beyond"],
    );
    refused(
        2,
        &with(vec![(
            tags::RESCALE_SLOPE,
            VR::DS,
            PrimitiveValue::from("0"),
        )]),
        &["RescaleSlope is 0"],
    );
}

/// A README and a DICOM file without an image (a DICOMDIR) are skipped; a folder of only such
/// files is refused, saying so.
fn non_dicom_files_skipped() {
    let dir = tmp();
    std::fs::write(dir.path().join("README"), "not DICOM").unwrap();
    std::fs::create_dir(dir.path().join("subfolder")).unwrap();
    let dicomdir = InMemDicomObject::from_element_iter([
        DataElement::new(
            tags::SOP_CLASS_UID,
            VR::UI,
            PrimitiveValue::from(uids::MEDIA_STORAGE_DIRECTORY_STORAGE),
        ),
        DataElement::new(
            tags::SOP_INSTANCE_UID,
            VR::UI,
            PrimitiveValue::from("1.2.3.9"),
        ),
    ])
    .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
    .unwrap();
    dicomdir.write_to_file(dir.path().join("DICOMDIR")).unwrap();
    let msg = format_error(read_dicom(dir.path(), None));
    assert_mentions(
        &msg,
        &[
            "no DICOM image",
            "1 files without the `DICM` magic",
            "1 DICOM files without an image",
        ],
    );

    write_series(dir.path(), 4, Slice::axial);
    let v = read_dicom(dir.path(), None).expect("skips README and DICOMDIR");
    assert_eq!(v.dims(), [6, 5, 4]);

    let empty = tmp();
    let msg = format_error(read_dicom(empty.path(), None));
    assert_mentions(&msg, &["no DICOM image"]);
    let not = empty.path().join("x.dcm");
    std::fs::write(&not, vec![0u8; 300]).unwrap();
    assert_mentions(
        &format_error(read_volume(&not)),
        &["x.dcm", "not a DICOM file"],
    );
}

/// MONOCHROME1 (white at the low end) keeps its values as stored: the inversion is a display
/// convention, the transfer function's business.
fn monochrome1_kept_as_stored() {
    let dir = tmp();
    write_series(dir.path(), 3, |k| {
        let mut s = Slice::axial(k);
        s.extra.push((
            tags::PHOTOMETRIC_INTERPRETATION,
            VR::CS,
            PrimitiveValue::from("MONOCHROME1"),
        ));
        s
    });
    let v = read_dicom(dir.path(), None).expect("MONOCHROME1");
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));
}

/// One file: a one-slice volume whose step is SliceThickness; read_volume reads `.dcm`.
fn single_file() {
    let dir = tmp();
    let mut s = Slice::axial(3);
    s.extra
        .push((tags::SLICE_THICKNESS, VR::DS, PrimitiveValue::from("3.0")));
    let p = s.write(dir.path(), "one.dcm", 3);
    let v = read_volume(&p).expect("one file");
    assert_eq!(v.dims(), [6, 5, 1]);
    assert_close(v.spacing(), DVec3::new(0.6, 0.8, 3.0), "spacing");
    assert_pattern(&v, |i, j, _| f64::from(pattern(i, j, 3)));
    assert_close(
        v.orientation().unwrap().origin(),
        DVec3::new(100.0, 120.0, 37.5),
        "origin",
    );
    // Without an extension (as archives write them): recognised by DICOM's preamble.
    let bare = s.write(dir.path(), "1.2.840.113619.2.55", 3);
    let w = read_volume(&bare).expect("a DICOM file without an extension");
    assert_eq!(w.dims(), [6, 5, 1]);
    let im = s.write(dir.path(), "IM0001", 3);
    assert_eq!(read_volume(&im).expect("IM0001").dims(), [6, 5, 1]);
    // A file without an extension that is not DICOM is still an unknown type.
    let junk = dir.path().join("notes");
    std::fs::write(&junk, vec![b'x'; 300]).unwrap();
    assert_mentions(&format_error(read_volume(&junk)), &["unknown file type"]);
}

/// Implicit little endian, explicit big endian and RLE lossless (8- and 16-bit, signed) read
/// the same samples as explicit little endian.
fn transfer_syntaxes() {
    let signed = |k: usize| Slice {
        samples: Samples::U16(
            (0..ROWS * COLS)
                .map(|p| (pattern(p % COLS, p / COLS, k) * 37 - 3000) as i16 as u16)
                .collect(),
            true,
        ),
        ..Slice::axial(k)
    };
    let reference = {
        let dir = tmp();
        write_series(dir.path(), 4, signed);
        read_dicom(dir.path(), None).expect("explicit little endian")
    };
    assert_pattern(&reference, |i, j, k| {
        f64::from(pattern(i, j, k) * 37 - 3000)
    });
    // Explicit VR big endian (retired, so its constant in dicom-dictionary-std is deprecated).
    for ts in [uids::IMPLICIT_VR_LITTLE_ENDIAN, "1.2.840.10008.1.2.2"] {
        let dir = tmp();
        write_series(dir.path(), 4, |k| Slice { ts, ..signed(k) });
        let v = read_dicom(dir.path(), None).unwrap_or_else(|e| panic!("{ts}: {e}"));
        assert_eq!(v.data(), reference.data(), "{ts}");
    }
    let dir = tmp();
    write_series(dir.path(), 4, |k| Slice {
        rle: true,
        ..signed(k)
    });
    let v = read_dicom(dir.path(), None).expect("RLE 16-bit");
    assert_eq!(v.data(), reference.data(), "RLE 16-bit signed");
    let dir = tmp();
    write_series(dir.path(), 4, |k| Slice {
        rle: true,
        ..Slice::axial(k)
    });
    let v = read_dicom(dir.path(), None).expect("RLE 8-bit");
    assert_eq!(v.data().scalar_type(), ScalarType::U8);
    assert_pattern(&v, |i, j, k| f64::from(pattern(i, j, k)));
}

/// JPEG baseline (lossy, 8-bit), encoded by dicom-pixeldata's transcoder: decoded through the
/// `jpeg` feature, close to the samples written.
fn jpeg_baseline() {
    use dicom_pixeldata::Transcode;
    let dir = tmp();
    for p in write_series(dir.path(), 4, Slice::axial) {
        let mut obj = dicom_object::open_file(&p).expect("reopen");
        obj.transcode(&dicom_transfer_syntax_registry::entries::JPEG_BASELINE.erased())
            .expect("encode JPEG baseline");
        obj.write_to_file(&p).expect("rewrite");
        let back = dicom_object::open_file(&p).expect("reopen");
        assert_eq!(back.meta().transfer_syntax(), uids::JPEG_BASELINE8_BIT);
    }
    let v = read_dicom(dir.path(), None).expect("JPEG baseline series");
    assert_eq!(v.dims(), [6, 5, 4]);
    assert_eq!(v.data().scalar_type(), ScalarType::U8);
    let [nx, ny, nz] = v.dims();
    let mut worst = 0.0f64;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let want = f64::from(pattern(i as usize, j as usize, k as usize));
                worst = worst.max((v.voxel(i, j, k) - want).abs());
            }
        }
    }
    crate::common::note!("JPEG baseline: worst sample {worst} grey levels off");
    // Quality 85 (the encoder's default) on these ramps: measured 1 grey level off at worst
    // (dicom-pixeldata 0.10.1, jpeg-encoder 0.7); 6 leaves room for another encoder version.
    assert!(worst <= 6.0, "JPEG samples {worst} grey levels off");
}

// A JPEG 2000 codestream of slice 0 of the u8 test pattern (6x5 pixels, lossless, two
// resolution levels), encoded by OpenJPEG 2.5.0 (`opj_compress -n 2` from a PGM file, the COM
// marker removed) and checked by `opj_decompress`: dicom-rs has no JPEG 2000 encoder. A real
// stream, so that the refusal below is of a file as archives hold it.
const J2K_U8_0: [u8; 102] = [
    0xff, 0x4f, 0xff, 0x51, 0x00, 0x29, 0x00, 0x00, 0x00, 0x00, 0x00, 0x06, 0x00, 0x00, 0x00, 0x05,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x06, 0x00, 0x00, 0x00, 0x05,
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x07, 0x01, 0x01, 0xff, 0x52, 0x00,
    0x0c, 0x00, 0x00, 0x00, 0x01, 0x00, 0x01, 0x04, 0x04, 0x00, 0x01, 0xff, 0x5c, 0x00, 0x07, 0x40,
    0x40, 0x48, 0x48, 0x50, 0xff, 0x90, 0x00, 0x0a, 0x00, 0x00, 0x00, 0x00, 0x00, 0x20, 0x00, 0x01,
    0xff, 0x93, 0xdf, 0x80, 0x50, 0x06, 0x95, 0xd8, 0xec, 0xf3, 0x67, 0x91, 0x47, 0x40, 0xbf, 0xc0,
    0x11, 0x00, 0x15, 0x7f, 0xff, 0xd9,
];

/// Writes `slice` (its attributes; its samples are not written) with `fragments` as encapsulated
/// pixel data in transfer syntax `ts`.
fn write_encapsulated(s: &Slice, k: usize, ts: &str, fragments: Vec<Vec<u8>>, path: &Path) {
    let mut obj = s.object(k);
    obj.put(DataElement::new(
        tags::PIXEL_DATA,
        VR::OB,
        DicomValue::PixelSequence(PixelFragmentSequence::new(C::<u32>::new(), fragments)),
    ));
    write_object(obj, ts, path);
}

/// A transfer syntax without a decoder in this build (JPEG-LS: CharLS is C++; JPEG 2000:
/// openjp2 0.6.1 is unsound) is refused by its UID and name, before its pixel data is read,
/// saying what is read; on the command line in one error line.
fn undecodable_transfer_syntax_named() {
    let dir = tmp();
    let jpeg_ls = vec![0xFF, 0xD8, 0xFF, 0xF7];
    for (uid, name, stream) in [
        (
            "1.2.840.10008.1.2.4.80",
            "JPEG-LS Lossless",
            jpeg_ls.clone(),
        ),
        ("1.2.840.10008.1.2.4.81", "JPEG-LS Lossy", jpeg_ls),
        (
            "1.2.840.10008.1.2.4.90",
            "JPEG 2000 Image Compression (Lossless Only)",
            J2K_U8_0.to_vec(),
        ),
        (
            "1.2.840.10008.1.2.4.91",
            "JPEG 2000 Image Compression",
            J2K_U8_0.to_vec(),
        ),
    ] {
        let p = dir.path().join("enc.dcm");
        write_encapsulated(&Slice::axial(0), 0, uid, vec![stream], &p);
        let msg = format_error(read_dicom(&p, None));
        assert_mentions(
            &msg,
            &[
                "enc.dcm",
                &format!("transfer syntax {uid} ({name}"),
                "no decoder",
                "RLE Lossless",
                "JPEG Baseline",
            ],
        );
        let (ok, _, err) = volslice(&["inspect".as_ref(), "--no-gpu".as_ref(), p.as_ref()]);
        assert!(!ok);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert_mentions(&err, &[uid, "no decoder"]);
    }
}

/// RLE frames the decoder would index past (dicom-transfer-syntax-registry 0.10.1 panics on
/// them) are refused before decoding, naming what is wrong: a header shorter than 64 bytes,
/// 16 segments, a segment offset past the data, a segment that decodes to fewer bytes than the
/// frame, a replicate run without its byte.
fn rle_damage_refused_before_decoding() {
    let s = Slice::axial(0);
    let good = rle(&[u8_slice(0)]);
    let mut sixteen = good.clone();
    sixteen[..4].copy_from_slice(&16u32.to_le_bytes());
    let mut past = good.clone();
    past[4..8].copy_from_slice(&9999u32.to_le_bytes());
    let mut short = good.clone();
    short.truncate(64 + 10);
    let mut no_byte = good[..64].to_vec();
    // Two literal bytes, then "repeat 17 times" at the end (an even length, so not padded).
    no_byte.extend([0x01, 7, 8, 0xF0]);
    let dir = tmp();
    for (frame, words) in [
        (
            good[..40].to_vec(),
            &["RLE frame is 40 bytes", "64-byte header"][..],
        ),
        (sixteen, &["RLE header gives 16 segments", "need 1"][..]),
        (past, &["RLE segment 1 spans bytes 9999.."][..]),
        (
            short,
            &["RLE segment 1 decodes to 9 bytes", "30 pixels", "6x5"][..],
        ),
        (no_byte, &["RLE segment 1 decodes to too few bytes"][..]),
    ] {
        let p = dir.path().join("rle.dcm");
        write_encapsulated(&s, 0, uids::RLE_LOSSLESS, vec![frame], &p);
        let msg = format_error(read_dicom(&p, None));
        assert_mentions(&msg, words);
        assert_mentions(&msg, &["rle.dcm", "damaged (not decoded)"]);
    }
    let p = dir.path().join("rle.dcm");
    write_encapsulated(&s, 0, uids::RLE_LOSSLESS, vec![good], &p);
    assert_pattern(&read_dicom(&p, None).expect("the good frame"), |i, j, _| {
        f64::from(pattern(i, j, 0))
    });
}

/// A data element claiming more bytes than the file holds (4 GB in a file of a few hundred) is
/// refused before dicom-rs parses the file, naming the element, the claim and what follows: its
/// parser reserves and zero-fills a declared length before reading it (the `dicom` fuzz target
/// found a 1.3 GB OB claim taking 1.3 GB; fuzz/regressions/dicom/). At the top level, inside a
/// sequence's item, in the file meta group, and as the pixel data; from a file and from memory.
fn declared_lengths_past_the_file_refused() {
    let marker = *b"BOMBBOMB";
    let document = |tag| DataElement::new(tag, VR::OB, PrimitiveValue::from(marker.to_vec()));
    let top = Slice {
        extra: vec![(
            tags::ENCAPSULATED_DOCUMENT,
            VR::OB,
            PrimitiveValue::from(marker.to_vec()),
        )],
        ..Slice::axial(0)
    };
    let dir = tmp();
    let nested = dir.path().join("nested.dcm");
    let mut obj = Slice::axial(0).object(0);
    obj.put(DataElement::new(
        tags::REFERENCED_IMAGE_SEQUENCE,
        VR::SQ,
        DataSetSequence::from(vec![InMemDicomObject::from_element_iter([document(
            tags::ENCAPSULATED_DOCUMENT,
        )])]),
    ));
    write_object(obj, uids::EXPLICIT_VR_LITTLE_ENDIAN, &nested);
    let cases = [
        (top.write(dir.path(), "top.dcm", 0), "(0042,0011)"),
        (nested, "(0042,0011)"),
        (
            Slice::axial(0).write(dir.path(), "meta.dcm", 0),
            "(0002,0001)",
        ),
        (
            Slice::axial(0).write(dir.path(), "pixels.dcm", 0),
            "(7FE0,0010)",
        ),
    ];
    for (p, tag) in cases {
        let mut bytes = std::fs::read(&p).unwrap();
        // The 4-byte length before the value: the marker's, FileMetaInformationVersion's (after
        // the 12 bytes of the group length; its value is 2 bytes), or Pixel Data's (30 bytes).
        let at = match tag {
            "(0002,0001)" => 132 + 12 + 8,
            "(7FE0,0010)" => {
                bytes
                    .windows(4)
                    .rposition(|w| w == [0xE0, 0x7F, 0x10, 0x00])
                    .unwrap()
                    + 8
            }
            _ => bytes.windows(8).position(|w| w == marker).unwrap() - 4,
        };
        bytes[at..at + 4].copy_from_slice(&0xF000_0000u32.to_le_bytes());
        std::fs::write(&p, &bytes).unwrap();
        let start = std::time::Instant::now();
        let msg = format_error(read_dicom(&p, None));
        assert_mentions(
            &msg,
            &[tag, "claims 4026531840 bytes", "the file is damaged"],
        );
        assert_eq!(
            format_error(volslice::io::read_dicom_bytes(&p, &bytes)),
            msg,
            "from memory as from the file"
        );
        assert!(start.elapsed().as_secs() < 2, "took {:?}", start.elapsed());
    }
    // The fuzz findings: a claim in a sequence's item, inside a deflated data set (cut short),
    // and after a file meta group whose group length has another VR than UL (which dicom-object
    // accepts) too.
    for finding in [
        "oom-element-length-past-the-file",
        "oom-deflated-element-length-past-the-data",
        "oom-sequence-item-length-past-the-file",
        "oom-meta-group-length-of-another-vr",
    ] {
        let mut bytes = vec![0u8; 128];
        bytes.extend_from_slice(b"DICM");
        bytes.extend(
            std::fs::read(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("fuzz/regressions/dicom")
                    .join(finding),
            )
            .unwrap(),
        );
        let msg = format_error(volslice::io::read_dicom_bytes("finding.dcm", &bytes));
        assert_mentions(&msg, &["claims", "the file is damaged"]);
    }
}

/// A JPEG frame header claiming another size than Columns x Rows is refused before decoding
/// (issue 37: one claiming 65535x65535 for an 8x8 image made the decoder allocate 4 GiB), and
/// so is one claiming three components or 12-bit samples for an 8-bit grey image (the decoder
/// would give three or two times the frame's bytes, which dicom-rs copies into a frame-sized
/// buffer: a panic).
fn jpeg_frame_size_checked_before_decoding() {
    use dicom_pixeldata::Transcode;
    // Baseline SOF0: FF C0, length (2 bytes), precision, height, width (2 bytes each), then
    // the number of components.
    let damaged = |at: usize, with: &[u8], words: &[&str]| {
        let dir = tmp();
        for p in write_series(dir.path(), 2, Slice::axial) {
            let mut obj = dicom_object::open_file(&p).expect("reopen");
            obj.transcode(&dicom_transfer_syntax_registry::entries::JPEG_BASELINE.erased())
                .expect("encode JPEG baseline");
            obj.write_to_file(&p).expect("rewrite");
            let mut bytes = std::fs::read(&p).unwrap();
            let sof = bytes
                .windows(2)
                .position(|w| w == [0xFF, 0xC0])
                .expect("a SOF0 marker");
            bytes[sof + at..sof + at + with.len()].copy_from_slice(with);
            std::fs::write(&p, bytes).unwrap();
        }
        let start = std::time::Instant::now();
        let msg = format_error(read_dicom(dir.path(), None));
        assert_mentions(&msg, words);
        assert_mentions(&msg, &["not decoded"]);
        assert!(start.elapsed().as_secs() < 5, "took {:?}", start.elapsed());
    };
    damaged(
        5,
        &[0xFF, 0xFF, 0xFF, 0xFF],
        &["JPEG frame header gives 65535x65535", "6x5"],
    );
    damaged(9, &[3], &["JPEG frame header gives 3 components"]);
    // The `dicom` fuzz target's finding: bytes between SOI and the next marker (which
    // jpeg-decoder skips, as libjpeg does) hid a frame header of 6x13 for a 6x5 image, and the
    // decoded frame overran dicom-rs's buffer (a panic in jpeg.rs:81).
    let mut bytes = vec![0u8; 128];
    bytes.extend_from_slice(b"DICM");
    bytes.extend(
        std::fs::read(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("fuzz/regressions/dicom/crash-jpeg-frame-larger-than-the-image"),
        )
        .unwrap(),
    );
    assert_mentions(
        &format_error(volslice::io::read_dicom_bytes("finding.dcm", &bytes)),
        &["JPEG frame header gives 6x13 pixels", "6x5", "not decoded"],
    );
    damaged(
        4,
        &[12],
        &[
            "JPEG frame header gives 12-bit samples",
            "BitsAllocated is 8",
        ],
    );
}

/// Headers asking for more voxels than volslice accepts are refused before any pixel data is
/// decoded or samples allocated.
fn absurd_sizes_refused_before_allocating() {
    let dir = tmp();
    write_series(dir.path(), 2, |k| Slice {
        rows: 65535,
        cols: 65535,
        ..Slice::axial(k)
    });
    let msg = format_error(read_dicom(dir.path(), None));
    assert_mentions(&msg, &["65535x65535x2", "voxels"]);
}

/// Prefixes of a file (every 11th length) and single-byte corruptions of it (every fifth byte
/// past the preamble), plain and RLE, 8- and 16-bit, read as an error or a volume, never a
/// panic: dicom-rs parses what a damaged
/// file holds, and the reader checks what it gets before trusting it.
fn damaged_files_never_panic() {
    let dir = tmp();
    let files = [
        Slice::axial(2).write(dir.path(), "plain.dcm", 2),
        Slice {
            rle: true,
            ..Slice::axial(2)
        }
        .write(dir.path(), "rle.dcm", 2),
        Slice {
            samples: Samples::U16((0..(ROWS * COLS) as u16).map(|v| v * 999).collect(), true),
            ..Slice::axial(2)
        }
        .write(dir.path(), "signed.dcm", 2),
    ];
    let damaged = dir.path().join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    let target = damaged.join("x.dcm");
    let (mut errors, mut volumes) = (0, 0);
    // Copies on which a decoder panicked (caught, and reported as an error): none since the
    // RLE frames are checked before decoding (before, damaged RLE segments made
    // dicom-transfer-syntax-registry's decoder index past them). The first copies of the RLE
    // file refused go to the command line below.
    let (mut decoder_panics, mut rle_errors) = (Vec::new(), Vec::new());
    for (n, file) in files.iter().enumerate() {
        let bytes = std::fs::read(file).unwrap();
        let prefixes = (0..bytes.len()).step_by(11).map(|n| bytes[..n].to_vec());
        let flips = (132..bytes.len()).step_by(5).map(|i| {
            let mut b = bytes.clone();
            b[i] ^= 0xa5;
            b
        });
        for b in prefixes.chain(flips) {
            std::fs::write(&target, &b).unwrap();
            let r = std::panic::catch_unwind(|| read_dicom(&target, None));
            match r {
                Ok(Ok(_)) => volumes += 1,
                Ok(Err(e)) => {
                    errors += 1;
                    let m = e.to_string();
                    if m.contains("decoder failed") {
                        decoder_panics.push(m);
                    } else if n == 1 && rle_errors.len() < 3 {
                        rle_errors.push(b.clone());
                    }
                }
                Err(_) => panic!("{}: a damaged copy panicked", file.display()),
            }
        }
    }
    crate::common::note!(
        "{errors} errors, {volumes} volumes; {} copies seen making a decoder panic",
        decoder_panics.len()
    );
    assert!(errors > 0);
    assert!(
        decoder_panics.is_empty(),
        "damaged copies reached a decoder that panicked: {decoder_panics:#?}"
    );
    assert_eq!(rle_errors.len(), 3, "damaged RLE copies refused");
    // The command line says so in one error line, without panic text (issue 37), even with a
    // backtrace asked for.
    for (i, b) in rle_errors.iter().enumerate() {
        let file = damaged.join(format!("rle{i}.dcm"));
        std::fs::write(&file, b).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_volslice"))
            .args(["inspect", "--no-gpu"])
            .arg(&file)
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!err.contains("panicked"), "panic text on stderr: {err}");
    }
}

/// Windows of a series read alone (read_dicom_window) equal the whole read's, sample type
/// included, where the headers decide the type (u8; 12 stored bits; a fractional slope) and
/// where only the other slices' values do (16 bits shifted by -1024; u8 + 100 over seven
/// slices, which the first slices alone would keep in u8); read_dicom_info equals the whole
/// read's too.
fn windows_equal_the_whole_reads() {
    type Make = Box<dyn Fn(usize) -> Slice>;
    let u16_shifted: Make = Box::new(|k| {
        let px = (0..ROWS * COLS)
            .map(|p| (20 * pattern(p % COLS, p / COLS, k)) as u16)
            .collect();
        Slice {
            samples: Samples::U16(px, false),
            intercept: Some(-1024.0),
            ..Slice::axial(k)
        }
    });
    let signed_12: Make = Box::new(|k| {
        let px = (0..ROWS * COLS)
            .map(|p| ((pattern(p % COLS, p / COLS, k) * 16 - 1500) as u16 & 0x0fff) | 0xa000)
            .collect();
        Slice {
            samples: Samples::U16(px, true),
            bits_stored: Some(12),
            ..Slice::axial(k)
        }
    });
    let cases: Vec<(&str, Make, ScalarType)> = vec![
        ("u8", Box::new(Slice::axial), ScalarType::U8),
        ("u16 - 1024", u16_shifted, ScalarType::I16),
        (
            "u8 + 100",
            Box::new(|k| Slice {
                intercept: Some(100.0),
                ..Slice::axial(k)
            }),
            ScalarType::U16,
        ),
        ("12 bits signed", signed_12, ScalarType::I16),
        (
            "slope 0.5",
            Box::new(|k| Slice {
                slope: Some(0.5),
                ..Slice::axial(k)
            }),
            ScalarType::F32,
        ),
    ];
    for (name, make, ty) in cases {
        let dir = tmp();
        write_series(dir.path(), 7, make);
        let whole = read_dicom(dir.path(), None).expect(name);
        assert_eq!(
            (whole.dims(), whole.data().scalar_type()),
            ([6, 5, 7], ty),
            "{name}"
        );
        assert_windows(name, &whole, |w| read_dicom_window(dir.path(), None, w));
        let info = read_dicom_info(dir.path(), None).expect(name);
        assert_eq!(info, VolumeInfo::of(&whole), "{name}");
        assert_eq!(read_volume_info(dir.path()).expect(name), info, "{name}");
        let w = vbox([1, 1, 0], [5, 4, 2]);
        let part = read_volume_window(dir.path(), w).expect(name);
        assert_eq!(part.data(), whole.window(w).unwrap().data(), "{name}");
        assert_bad_windows(name, whole.dims(), |w| {
            read_dicom_window(dir.path(), None, w)
        });
    }
}

/// Only the files of the window's slices are decoded: with the pixel data of the last three
/// slices cut short, the whole read fails, a window in the first four slices reads (and
/// read_dicom_info from the headers), and a window reaching a cut slice names its file.
fn window_decodes_only_its_slices() {
    let dir = tmp();
    let files = write_series(dir.path(), 7, Slice::axial);
    let whole = read_dicom(dir.path(), None).expect("the series");
    for file in &files[4..] {
        let bytes = std::fs::read(file).unwrap();
        std::fs::write(file, &bytes[..bytes.len() - 10]).unwrap();
    }
    let msg = format_error(read_dicom(dir.path(), None));
    assert_mentions(
        &msg,
        &["element (7FE0,0010)", "claims 30 bytes", "only 20 follow"],
    );
    let first = vbox([0, 1, 0], [6, 5, 4]);
    let got = read_dicom_window(dir.path(), None, first).expect("the first four slices");
    assert_eq!(got.data(), whole.window(first).unwrap().data());
    assert_eq!(
        read_dicom_info(dir.path(), None).expect("headers"),
        VolumeInfo::of(&whole)
    );
    let last = vbox([0, 0, 5], [2, 2, 6]);
    let msg = format_error(read_dicom_window(dir.path(), None, last));
    let name = files[5].file_name().unwrap().to_string_lossy().into_owned();
    assert_mentions(&msg, &[&name]);
}

/// The `dicom` fuzz target's seeds (fuzz/seeds/dicom/): one small file per transfer syntax the
/// reader decodes, 8- and 16-bit, and enhanced multi-frame images, written by this file's
/// writers, without their preamble and `DICM` magic (the target's input form). Each reads from
/// memory as from its file; the committed seeds must equal what the writers write (a missing
/// or different one fails; `VOLSLICE_UPDATE_FUZZ_SEEDS=1` rewrites them).
fn dicom_fuzz_seeds_are_current() {
    use dicom_pixeldata::Transcode;
    let dir = tmp();
    let signed = |k: usize| Slice {
        samples: Samples::U16(
            (0..ROWS * COLS)
                .map(|p| (pattern(p % COLS, p / COLS, k) * 37 - 3000) as i16 as u16)
                .collect(),
            true,
        ),
        bits_stored: Some(12),
        slope: Some(1.0),
        intercept: Some(-1024.0),
        ..Slice::axial(k)
    };
    let file = |name: &str, s: Slice| s.write(dir.path(), name, 0);
    let mut seeds: Vec<(&str, PathBuf)> = vec![
        ("explicit_le_u8", file("a", Slice::axial(0))),
        (
            "implicit_le_i16",
            file(
                "b",
                Slice {
                    ts: uids::IMPLICIT_VR_LITTLE_ENDIAN,
                    ..signed(0)
                },
            ),
        ),
        (
            "explicit_be_i16",
            file(
                "c",
                Slice {
                    ts: "1.2.840.10008.1.2.2",
                    ..signed(0)
                },
            ),
        ),
        (
            "deflated_u8",
            file(
                "d",
                Slice {
                    ts: uids::DEFLATED_EXPLICIT_VR_LITTLE_ENDIAN,
                    slope: Some(0.5),
                    ..Slice::axial(0)
                },
            ),
        ),
        (
            "rle_u8",
            file(
                "e",
                Slice {
                    rle: true,
                    ..Slice::axial(0)
                },
            ),
        ),
        (
            "rle_i16",
            file(
                "f",
                Slice {
                    rle: true,
                    ..signed(0)
                },
            ),
        ),
    ];
    let jpeg = file("g", Slice::axial(0));
    let mut obj = dicom_object::open_file(&jpeg).expect("reopen");
    obj.transcode(&dicom_transfer_syntax_registry::entries::JPEG_BASELINE.erased())
        .expect("encode JPEG baseline");
    obj.write_to_file(&jpeg).expect("rewrite");
    seeds.push(("jpeg_baseline_u8", jpeg));
    for (name, ts, encoded) in [
        ("enhanced_ct_native", uids::EXPLICIT_VR_LITTLE_ENDIAN, false),
        ("enhanced_ct_rle", uids::RLE_LOSSLESS, true),
    ] {
        let p = dir.path().join(name);
        write_object(enhanced_ct(&[2, 0, 1], encoded).0, ts, &p);
        seeds.push((name, p));
    }
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/dicom");
    let update = std::env::var_os("VOLSLICE_UPDATE_FUZZ_SEEDS").is_some();
    if update {
        std::fs::create_dir_all(&committed).unwrap();
    }
    for (name, p) in &seeds {
        let bytes = std::fs::read(p).unwrap();
        let v = volslice::io::read_dicom_bytes(p, &bytes)
            .unwrap_or_else(|e| panic!("seed {name}: {e}"));
        assert_eq!(v.data(), read_dicom(p, None).unwrap().data(), "{name}");
        assert_eq!(&bytes[128..132], b"DICM");
        let input = &bytes[132..];
        let seed = committed.join(name);
        if update {
            std::fs::write(&seed, input).unwrap();
            continue;
        }
        match std::fs::read(&seed) {
            Ok(old) => assert!(
                old == input,
                "{} differs from what the writers write now; VOLSLICE_UPDATE_FUZZ_SEEDS=1 \
                 rewrites the seeds",
                seed.display()
            ),
            Err(e) => panic!(
                "{}: {e}; VOLSLICE_UPDATE_FUZZ_SEEDS=1 writes the seeds",
                seed.display()
            ),
        }
    }
    crate::common::note!("{} DICOM seeds", seeds.len());
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(damaged_files_never_panic),
        cpu!(axial_u8_series_sorted_by_position),
        cpu!(oblique_series_orientation),
        cpu!(u16_and_i16_values),
        cpu!(rescale_native_or_f32),
        cpu!(jittered_positions_within_tolerance),
        cpu!(scanner_jitter_loads_at_the_mean_spacing),
        cpu!(pixel_data_length_must_match),
        cpu!(jpeg_frame_size_checked_before_decoding),
        cpu!(missing_slice_named),
        cpu!(series_picked_by_uid_or_index),
        cpu!(largest_series_read_by_default_with_a_warning),
        cpu!(bad_series_choice_lists_the_series),
        cpu!(inspect_lists_the_series),
        cpu!(enhanced_multi_frame),
        cpu!(undecodable_transfer_syntax_named),
        cpu!(rle_damage_refused_before_decoding),
        cpu!(dicom_fuzz_seeds_are_current),
        cpu!(declared_lengths_past_the_file_refused),
        cpu!(malformed_series_refused),
        cpu!(non_dicom_files_skipped),
        cpu!(monochrome1_kept_as_stored),
        cpu!(single_file),
        cpu!(transfer_syntaxes),
        cpu!(jpeg_baseline),
        cpu!(absurd_sizes_refused_before_allocating),
        cpu!(windows_equal_the_whole_reads),
        cpu!(window_decodes_only_its_slices),
    ]
}
