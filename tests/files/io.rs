//! Volume readers: the real NIfTI files in `../shared/data`, and NRRD, NIfTI and raw files the
//! tests write themselves, good and bad.

use crate::common::nifti::Nii;

use crate::common::windows::{assert_bad_windows, assert_windows, vbox};
use crate::common::{assert_mentions, format_error};

use crate::common::fixtures::{data_path, ANISO_VOX, MRI_HEAD};
use crate::common::harness::{cpu, note, Test};

use std::io::Write;
use std::path::{Path, PathBuf};

use flate2::write::GzEncoder;
use flate2::Compression;
use volslice::io::{
    read_nifti, read_nrrd, read_raw, read_volume, read_volume_info, read_volume_window, Endian,
    RawSpec, VolumeInfo,
};
use volslice::scene::volume::VoxelBox;
use volslice::{Error, ScalarData, ScalarType, Volume};

// ---------------------------------------------------------------------------------------------
// Helpers

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write test file");
    p
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::default());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

fn u8s(v: &Volume) -> &[u8] {
    let ScalarData::U8(d) = v.data() else {
        panic!("expected u8 samples, got {:?}", v.data().scalar_type())
    };
    d
}

fn u16s(v: &Volume) -> &[u16] {
    let ScalarData::U16(d) = v.data() else {
        panic!("expected u16 samples, got {:?}", v.data().scalar_type())
    };
    d
}

fn i16s(v: &Volume) -> &[i16] {
    let ScalarData::I16(d) = v.data() else {
        panic!("expected i16 samples, got {:?}", v.data().scalar_type())
    };
    d
}

fn f32s(v: &Volume) -> &[f32] {
    let ScalarData::F32(d) = v.data() else {
        panic!("expected f32 samples, got {:?}", v.data().scalar_type())
    };
    d
}

/// Sample values that tell the axes apart: `x + 10 y + 100 z` on a 4x3x2 grid.
const DIMS: [u32; 3] = [4, 3, 2];

fn ramp() -> Vec<u16> {
    let [nx, ny, nz] = DIMS;
    let mut v = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                v.push((x + 10 * y + 100 * z) as u16);
            }
        }
    }
    v
}

fn check_ramp(v: &Volume) {
    assert_eq!(v.dims(), DIMS);
    assert_eq!(v.voxel(3, 0, 0), 3.0);
    assert_eq!(v.voxel(0, 2, 0), 20.0);
    assert_eq!(v.voxel(0, 0, 1), 100.0);
    assert_eq!(v.voxel(3, 2, 1), 123.0);
    assert_eq!(v.value_range(), (0.0, 123.0));
}

fn bytes_of<T: Copy>(v: &[T], f: impl Fn(T) -> Vec<u8>) -> Vec<u8> {
    v.iter().flat_map(|&x| f(x)).collect()
}

fn ramp_le() -> Vec<u8> {
    bytes_of(&ramp(), |x| x.to_le_bytes().to_vec())
}

fn ramp_be() -> Vec<u8> {
    bytes_of(&ramp(), |x| x.to_be_bytes().to_vec())
}

fn ramp_u8() -> Vec<u8> {
    ramp().iter().map(|&x| x as u8).collect()
}

/// An attached NRRD: header lines, blank line, data.
fn nrrd(header: &str, data: &[u8]) -> Vec<u8> {
    let mut out = header.as_bytes().to_vec();
    out.extend_from_slice(b"\n");
    out.extend_from_slice(data);
    out
}

// ---------------------------------------------------------------------------------------------
// Real data

// Expected values from nibabel 5 (`nib.load(f)`; `np.asanyarray(img.dataobj)` indexed
// `[i, j, k]`, x fastest like volslice): header dim, pixdim[1:4], raw min/max, mean, count of
// non-zero voxels and a few voxels. scl_slope is NaN in both files, so no scaling applies and
// the int16 samples keep their type.

fn mri_head_matches_nibabel() {
    let v = read_volume(data_path(MRI_HEAD)).expect("read KmeansTest_T1UCharRaw.nii.gz");
    assert_eq!(v.dims(), [128, 128, 62]);
    assert_eq!(v.spacing().to_array(), [2.0, 2.0, 3.0]);
    assert_eq!(v.value_range(), (0.0, 255.0));
    let d = i16s(&v);
    let mean = d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64;
    assert!((mean - 19.229813114289314).abs() < 1e-9, "mean {mean}");
    assert_eq!(d.iter().filter(|&&x| x != 0).count(), 248_680);
    // Voxels that a transposed axis order would get wrong.
    assert_eq!(v.voxel(64, 64, 31), 97.0);
    assert_eq!(v.voxel(40, 90, 20), 89.0);
    assert_eq!(v.voxel(70, 30, 10), 9.0);
    assert_eq!(v.voxel(57, 57, 23), 110.0);
    assert_eq!(v.voxel(100, 50, 45), 0.0);
}

fn aniso_vox_matches_nibabel() {
    let v = read_nifti(data_path(ANISO_VOX)).expect("read aniso_vox.nii.gz");
    assert_eq!(v.dims(), [58, 58, 24]);
    assert_eq!(v.spacing().to_array(), [4.0, 4.0, 5.0]);
    assert_eq!(v.value_range(), (0.0, 2149.0));
    let d = i16s(&v);
    let mean = d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64;
    assert!((mean - 96.1563614744352).abs() < 1e-9, "mean {mean}");
    assert_eq!(d.iter().filter(|&&x| x != 0).count(), 79_341);
    assert_eq!(v.voxel(29, 29, 12), 900.0);
    assert_eq!(v.voxel(20, 35, 8), 348.0);
    assert_eq!(v.voxel(40, 25, 15), 415.0);
    assert_eq!(v.voxel(30, 10, 20), 45.0);
    assert_eq!(v.voxel(57, 57, 23), 14.0);
}

// ---------------------------------------------------------------------------------------------
// NRRD: good files

fn nrrd_attached_raw_u8_with_spacings() {
    let d = tmp();
    let p = write(
        d.path(),
        "a.nrrd",
        &nrrd(
            "NRRD0004\n# a comment\ntype: uchar\ndimension: 3\nsizes: 4 3 2\n\
             spacings: 0.5 1 2.5\nencoding: raw\ncontent:=ignored: really\n",
            &ramp_u8(),
        ),
    );
    let v = read_volume(&p).expect("read");
    check_ramp(&v);
    assert_eq!(u8s(&v).len(), 24);
    assert_eq!(v.spacing().to_array(), [0.5, 1.0, 2.5]);
}

fn nrrd_big_endian_u16_with_space_directions() {
    let d = tmp();
    let p = write(
        d.path(),
        "b.nrrd",
        &nrrd(
            "NRRD0005\ntype: unsigned short\ndimension: 3\nspace: left-posterior-superior\n\
             sizes: 4 3 2\nspace directions: (0,0.8,0) (0.6, 0, 0) (0,0,-3)\n\
             space origin: (1,2,3)\nkinds: domain domain domain\nendian: big\nencoding: raw\n",
            &ramp_be(),
        ),
    );
    let v = read_nrrd(&p).expect("read");
    check_ramp(&v);
    assert_eq!(u16s(&v), ramp().as_slice());
    assert_eq!(v.spacing().to_array(), [0.8, 0.6, 3.0]);
}

fn nrrd_space_direction_norms() {
    let d = tmp();
    let p = write(
        d.path(),
        "c.nrrd",
        &nrrd(
            "NRRD0005\ntype: uint8\ndimension: 3\nsizes: 4 3 2\n\
             space directions: (3,4,0) (0,1,1) (1,2,2)\nencoding: raw\n",
            &ramp_u8(),
        ),
    );
    let s = read_nrrd(&p).expect("read").spacing();
    assert!((s.x - 5.0).abs() < 1e-12);
    assert!((s.y - 2f64.sqrt()).abs() < 1e-12);
    assert!((s.z - 3.0).abs() < 1e-12);
}

fn nrrd_gzip_i16_little_and_gz_alias() {
    let d = tmp();
    let values: Vec<i16> = ramp().iter().map(|&x| x as i16 - 50).collect();
    let data = gzip(&bytes_of(&values, |x| x.to_le_bytes().to_vec()));
    for (name, enc, ty) in [
        ("g1.nrrd", "gzip", "short"),
        ("g2.nrrd", "gz", "int16"),
        ("g3.nrrd", "GZIP", "signed short"),
    ] {
        let header = format!(
            "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: {enc}\n"
        );
        let p = write(d.path(), name, &nrrd(&header, &data));
        let v = read_nrrd(&p).expect("read");
        assert_eq!(i16s(&v), values.as_slice());
        assert_eq!(v.value_range(), (-50.0, 73.0));
    }
}

fn nrrd_float_both_endians_raw_and_gzip() {
    let d = tmp();
    let values: Vec<f32> = ramp().iter().map(|&x| f32::from(x) * 0.25 - 3.5).collect();
    for endian in ["little", "big"] {
        let raw = bytes_of(&values, |x| {
            if endian == "big" {
                x.to_be_bytes().to_vec()
            } else {
                x.to_le_bytes().to_vec()
            }
        });
        for (enc, data) in [("raw", raw.clone()), ("gzip", gzip(&raw))] {
            let header = format!(
                "NRRD0004\ntype: float\ndimension: 3\nsizes: 4 3 2\nendian: {endian}\n\
                 encoding: {enc}\n"
            );
            let p = write(
                d.path(),
                &format!("f-{endian}-{enc}.nrrd"),
                &nrrd(&header, &data),
            );
            let v = read_nrrd(&p).unwrap_or_else(|e| panic!("{endian} {enc}: {e}"));
            assert_eq!(f32s(&v), values.as_slice(), "{endian} {enc}");
        }
    }
}

fn nrrd_every_type_name() {
    let d = tmp();
    let cases: &[(&str, ScalarType)] = &[
        ("uchar", ScalarType::U8),
        ("unsigned char", ScalarType::U8),
        ("uint8", ScalarType::U8),
        ("uint8_t", ScalarType::U8),
        ("u8", ScalarType::U8),
        ("ushort", ScalarType::U16),
        ("unsigned short", ScalarType::U16),
        ("unsigned short int", ScalarType::U16),
        ("uint16", ScalarType::U16),
        ("u16", ScalarType::U16),
        ("short", ScalarType::I16),
        ("short int", ScalarType::I16),
        ("signed short", ScalarType::I16),
        ("int16", ScalarType::I16),
        ("int16_t", ScalarType::I16),
        ("float", ScalarType::F32),
    ];
    for (i, &(name, ty)) in cases.iter().enumerate() {
        let data: Vec<u8> = match ty {
            ScalarType::U8 => ramp_u8(),
            ScalarType::U16 | ScalarType::I16 => ramp_le(),
            ScalarType::F32 => bytes_of(&ramp(), |x| f32::from(x).to_le_bytes().to_vec()),
        };
        let header = format!(
            "NRRD0004\ntype: {name}\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n"
        );
        let p = write(d.path(), &format!("t{i}.nrrd"), &nrrd(&header, &data));
        let v = read_nrrd(&p).unwrap_or_else(|e| panic!("type {name}: {e}"));
        assert_eq!(v.data().scalar_type(), ty, "type {name}");
        check_ramp(&v);
    }
}

fn nrrd_every_magic_version_and_crlf() {
    let d = tmp();
    for version in 1..=5 {
        let header = format!(
            "NRRD000{version}\r\ntype: uchar\r\ndimension: 3\r\nsizes: 4 3 2\r\nencoding: raw\r\n\r"
        );
        let p = write(
            d.path(),
            &format!("m{version}.nrrd"),
            &nrrd(&header, &ramp_u8()),
        );
        check_ramp(&read_nrrd(&p).unwrap_or_else(|e| panic!("NRRD000{version}: {e}")));
    }
}

fn nrrd_detached_header_data_file_relative_to_header() {
    let d = tmp();
    let sub = d.path().join("hdr");
    std::fs::create_dir_all(sub.join("bits")).expect("mkdir");
    write(&sub.join("bits"), "ramp.raw", &ramp_le());
    write(&sub, "ramp.raw.gz", &gzip(&ramp_be()));
    let h1 = write(
        &sub,
        "one.nhdr",
        b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nspacings: 1 1 2\n\
          endian: little\nencoding: raw\ndata file: bits/ramp.raw\n",
    );
    let v = read_volume(&h1).expect("detached raw");
    check_ramp(&v);
    assert_eq!(v.spacing().to_array(), [1.0, 1.0, 2.0]);
    // `datafile:` spelling, gzip, big-endian, and a header that does end with a blank line.
    let h2 = write(
        &sub,
        "two.nhdr",
        b"NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: big\nencoding: gzip\n\
          datafile: ramp.raw.gz\n\n",
    );
    check_ramp(&read_volume(&h2).expect("detached gzip"));
    // An absolute data file path.
    let abs = sub.join("bits/ramp.raw");
    let h3 = write(
        d.path(),
        "three.nhdr",
        format!(
            "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\n\
             encoding: raw\ndata file: {}\n",
            abs.display()
        )
        .as_bytes(),
    );
    check_ramp(&read_volume(&h3).expect("absolute data file"));
}

fn nrrd_four_d_with_leading_size_one_axis() {
    let d = tmp();
    let p = write(
        d.path(),
        "four.nrrd",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 1 4 3 2\nspacings: nan 2 3 4\n\
             encoding: raw\n",
            &ramp_u8(),
        ),
    );
    let v = read_nrrd(&p).expect("4-D with a size-1 first axis");
    check_ramp(&v);
    assert_eq!(v.spacing().to_array(), [2.0, 3.0, 4.0]);
    let p = write(
        d.path(),
        "four-dirs.nrrd",
        &nrrd(
            "NRRD0005\ntype: uchar\ndimension: 4\nsizes: 1 4 3 2\n\
             space directions: none (2,0,0) (0,3,0) (0,0,4)\nencoding: raw\n",
            &ramp_u8(),
        ),
    );
    assert_eq!(
        read_nrrd(&p).expect("4-D with none").spacing().to_array(),
        [2.0, 3.0, 4.0]
    );
}

fn nrrd_skips_and_default_spacing() {
    let d = tmp();
    let mut data = b"junk\nmore junk\n0123".to_vec();
    data.extend(ramp_u8());
    let p = write(
        d.path(),
        "skip.nrrd",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nline skip: 2\n\
             byte skip: 4\n",
            &data,
        ),
    );
    let v = read_nrrd(&p).expect("line and byte skip");
    check_ramp(&v);
    assert_eq!(v.spacing().to_array(), [1.0, 1.0, 1.0]);

    let mut data = b"a header of some other tool".to_vec();
    data.extend(ramp_u8());
    let p = write(
        d.path(),
        "skip-end.nrrd",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\nbyte skip: -1\n",
            &data,
        ),
    );
    check_ramp(&read_nrrd(&p).expect("byte skip -1"));

    // byte skip counts decompressed bytes for gzip.
    let mut data = vec![7u8; 10];
    data.extend(ramp_u8());
    let p = write(
        d.path(),
        "skip-gz.nrrd",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: gzip\nbyte skip: 10\n",
            &gzip(&data),
        ),
    );
    check_ramp(&read_nrrd(&p).expect("gzip byte skip"));
}

// ---------------------------------------------------------------------------------------------
// NRRD: bad files

const GOOD_U16: &str =
    "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n";

fn nrrd_error(header: &str, data: &[u8]) -> String {
    let d = tmp();
    let p = write(d.path(), "bad.nrrd", &nrrd(header, data));
    format_error(read_nrrd(&p))
}

/// A `byte skip` past the file's end (up to u64::MAX) is named, whole and for a window: the
/// window's read once added it to the window's offsets (an overflow).
fn nrrd_byte_skip_past_the_end() {
    let d = tmp();
    for skip in ["100", "18446744073709551615"] {
        let header = format!("{GOOD_U16}byte skip: {skip}\n");
        let p = write(d.path(), "skip-far.nrrd", &nrrd(&header, &ramp_le()));
        let msg = format_error(read_nrrd(&p));
        assert_mentions(&msg, &[&format!("byte skip: {skip}"), "past the end"]);
        let msg = format_error(read_volume_window(&p, vbox([0, 0, 1], [4, 3, 2])));
        assert_mentions(&msg, &[&format!("byte skip: {skip}"), "past the end"]);
    }
}

fn nrrd_truncated_raw_data() {
    let data = ramp_le();
    let msg = nrrd_error(GOOD_U16, &data[..data.len() - 1]);
    assert_mentions(&msg, &["truncated", "48 bytes", "47"]);
}

fn nrrd_header_lies_about_size() {
    // The sizes say 4x3x200 but the file holds 4x3x2.
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 3 200"), &ramp_le());
    assert_mentions(&msg, &["truncated", "4x3x200", "4800 bytes"]);
    // The sizes say less than the file holds.
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 3 1"), &ramp_le());
    assert_mentions(&msg, &["more than", "sizes"]);
}

fn nrrd_gzip_lies_about_size() {
    let g = GOOD_U16.replace("raw", "gzip");
    let msg = nrrd_error(&g.replace("4 3 2", "4 3 3"), &gzip(&ramp_le()));
    assert_mentions(&msg, &["truncated", "gzip", "72 bytes", "48"]);
    let msg = nrrd_error(&g.replace("4 3 2", "4 3 1"), &gzip(&ramp_le()));
    assert_mentions(&msg, &["gzip", "more than", "24 bytes"]);
}

fn nrrd_gzip_cut_short_or_corrupt() {
    let g = GOOD_U16.replace("raw", "gzip");
    let data = gzip(&ramp_le());
    let msg = nrrd_error(&g, &data[..data.len() / 2]);
    assert_mentions(&msg, &["gzip"]);
    let msg = nrrd_error(&g, b"this is not gzip at all, just text that goes on");
    assert_mentions(&msg, &["gzip", "corrupt"]);
}

/// Issue 37's NRRD messages: a `space` typo is refused with the known names (it used to drop
/// the orientation silently), a non-finite `space origin` is blamed on `space origin` (it was
/// reported under `space directions`), and no message holds a run of spaces from a string
/// continuation.
fn nrrd_space_messages_name_the_field() {
    let dirs = "space directions: (1,0,0) (0,1,0) (0,0,1)\n";
    let typo = format!("{GOOD_U16}space: right_anterior_superior\n{dirs}");
    let msg = nrrd_error(&typo, &ramp_le());
    assert_mentions(
        &msg,
        &[
            "right_anterior_superior",
            "right-anterior-superior",
            "scanner-xyz",
        ],
    );
    let other = format!("{GOOD_U16}space: scanner-xyz\n{dirs}");
    let d = tmp();
    let p = write(d.path(), "scanner.nrrd", &nrrd(&other, &ramp_le()));
    assert!(read_nrrd(&p)
        .expect("scanner-xyz is a space NRRD names")
        .orientation()
        .is_none());
    let nan = format!("{GOOD_U16}space: RAS\n{dirs}space origin: (nan,0,0)\n");
    let msg = nrrd_error(&nan, &ramp_le());
    assert_mentions(&msg, &["space origin", "not finite"]);
    assert!(!msg.contains("space directions"), "{msg}");
    let two = format!("{GOOD_U16}space: RAS\nspace directions: (1,0) (0,1) (1,1)\n");
    let msg = nrrd_error(&two, &ramp_le());
    assert!(!msg.contains("  "), "a run of spaces: {msg:?}");
}

fn nrrd_absurd_sizes_refused_before_allocating() {
    // 2^60 voxels: refused by the voxel limit, without touching the (tiny) data.
    let msg = nrrd_error(
        &GOOD_U16.replace("4 3 2", "1048576 1048576 1048576"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["1048576x1048576x1048576", "voxels"]);
    // Within the voxel limit but far more than the file: refused by the length check.
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "2048 2048 1000"), &ramp_le());
    assert_mentions(&msg, &["truncated"]);
    let msg = nrrd_error(
        &GOOD_U16
            .replace("4 3 2", "2048 2048 1000")
            .replace("raw", "gzip"),
        &gzip(&ramp_le()),
    );
    assert_mentions(&msg, &["truncated"]);
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 3 99999999999"), &ramp_le());
    assert_mentions(&msg, &["99999999999"]);
}

fn nrrd_unsupported_types_and_encodings() {
    for ty in [
        "double",
        "int",
        "unsigned int",
        "signed char",
        "int64",
        "block",
    ] {
        let msg = nrrd_error(&GOOD_U16.replace("ushort", ty), &ramp_le());
        assert_mentions(&msg, &[&format!("`{ty}`"), "not supported"]);
    }
    for enc in ["ascii", "hex", "bzip2", "zrl"] {
        let msg = nrrd_error(&GOOD_U16.replace("raw", enc), &ramp_le());
        assert_mentions(&msg, &[&format!("`{enc}`"), "encoding"]);
    }
}

fn nrrd_bad_spacing() {
    let msg = nrrd_error(&format!("{GOOD_U16}spacings: 1 nan 1\n"), &ramp_le());
    assert_mentions(&msg, &["spacings", "y spacing", "nan"]);
    let msg = nrrd_error(&format!("{GOOD_U16}spacings: 1 1 0\n"), &ramp_le());
    assert_mentions(&msg, &["spacings", "z spacing", "0"]);
    let msg = nrrd_error(&format!("{GOOD_U16}spacings: 1 1\n"), &ramp_le());
    assert_mentions(&msg, &["spacings", "2 entries"]);
    let msg = nrrd_error(&format!("{GOOD_U16}spacings: 1 x 1\n"), &ramp_le());
    assert_mentions(&msg, &["`x` is not a number"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}space directions: (1,0,0) (0,0,0) (0,0,1)\n"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["space directions", "y axis", "length 0"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}space directions: (1,0,0) (0,nan,0) (0,0,1)\n"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["space directions", "NaN"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}space directions: (1,0,0) none (0,0,1)\n"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["none", "y axis"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}space directions: (1,0,0) (0,1) (0,0,1)\n"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["same number of components"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}space directions: (1,0,0) (0,1,0\n"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["closing"]);
}

fn nrrd_missing_required_fields() {
    for field in ["type", "dimension", "sizes", "encoding", "endian"] {
        let header: String = GOOD_U16
            .lines()
            .filter(|l| !l.starts_with(&format!("{field}:")))
            .map(|l| format!("{l}\n"))
            .collect();
        let msg = nrrd_error(&header, &ramp_le());
        assert_mentions(&msg, &["lacks the required field", &format!("`{field}`")]);
    }
    // endian may be left out for one-byte samples.
    let d = tmp();
    let p = write(
        d.path(),
        "u8.nrrd",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n",
            &ramp_u8(),
        ),
    );
    check_ramp(&read_nrrd(&p).expect("u8 without endian"));
}

fn nrrd_wrong_dimension() {
    let msg = nrrd_error(
        "NRRD0004\ntype: ushort\ndimension: 2\nsizes: 8 3\nendian: little\nencoding: raw\n",
        &ramp_le(),
    );
    assert_mentions(&msg, &["2-D", "3-D volume"]);
    let msg = nrrd_error(
        "NRRD0004\ntype: ushort\ndimension: 4\nsizes: 2 2 3 2\nendian: little\nencoding: raw\n",
        &ramp_le(),
    );
    assert_mentions(&msg, &["4-D", "size 1"]);
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 3 2 1"), &ramp_le());
    assert_mentions(&msg, &["4 entries", "dimension"]);
    let msg = nrrd_error(
        &GOOD_U16.replace("dimension: 3", "dimension: three"),
        &ramp_le(),
    );
    assert_mentions(&msg, &["dimension: three"]);
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 0 2"), &ramp_le());
    assert_mentions(&msg, &["zero"]);
    let msg = nrrd_error(&GOOD_U16.replace("4 3 2", "4 -3 2"), &ramp_le());
    assert_mentions(&msg, &["`-3`"]);
}

fn nrrd_bad_header_structure() {
    let msg = nrrd_error(&GOOD_U16.replace("NRRD0004", "NRRD0006"), &ramp_le());
    assert_mentions(&msg, &["version 6"]);
    let msg = nrrd_error(&GOOD_U16.replace("NRRD0004", "P6 garbage"), &ramp_le());
    assert_mentions(&msg, &["not a NRRD file", "magic"]);
    let msg = nrrd_error(&format!("{GOOD_U16}this line is nonsense\n"), &ramp_le());
    assert_mentions(&msg, &["line 7", "nonsense"]);
    let msg = nrrd_error(&format!("{GOOD_U16}type: short\n"), &ramp_le());
    assert_mentions(&msg, &["`type`", "twice"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}endian: middle\n").replace("endian: little\n", ""),
        &[],
    );
    assert_mentions(&msg, &["middle"]);
    let msg = nrrd_error(&format!("{GOOD_U16}byte skip: -2\n"), &ramp_le());
    assert_mentions(&msg, &["byte skip: -2"]);
    let msg = nrrd_error(
        &format!("{GOOD_U16}byte skip: -1\n").replace("raw", "gzip"),
        &gzip(&ramp_le()),
    );
    assert_mentions(&msg, &["-1", "raw"]);
    let msg = nrrd_error(&format!("{GOOD_U16}line skip: 5\n"), b"one\ntwo\n");
    assert_mentions(&msg, &["line skip: 5", "2 lines"]);

    let d = tmp();
    // No blank line and no data file.
    let p = write(d.path(), "noblank.nrrd", GOOD_U16.as_bytes());
    assert_mentions(&format_error(read_nrrd(&p)), &["blank line"]);
    let p = write(d.path(), "empty.nrrd", b"");
    assert_mentions(&format_error(read_nrrd(&p)), &["empty"]);
    // A binary file of a megabyte and more without a newline.
    let p = write(d.path(), "huge-line.nrrd", &vec![b'N'; (1 << 20) + 10]);
    assert_mentions(&format_error(read_nrrd(&p)), &["not a NRRD"]);
    let mut long = b"NRRD0004\n".to_vec();
    long.extend(std::iter::repeat_n(b"# comment\n".as_slice(), 200_000).flatten());
    let p = write(d.path(), "huge-header.nrrd", &long);
    assert_mentions(&format_error(read_nrrd(&p)), &["no end of the header"]);
}

fn nrrd_detached_header_problems() {
    let d = tmp();
    let p = write(d.path(), "nodata.nhdr", GOOD_U16.as_bytes());
    assert_mentions(&format_error(read_volume(&p)), &["data file"]);
    let p = write(
        d.path(),
        "missing.nhdr",
        format!("{GOOD_U16}data file: not-there.raw\n").as_bytes(),
    );
    match read_volume(&p) {
        Err(e @ Error::Io { .. }) => assert_mentions(&e.to_string(), &["not-there.raw"]),
        other => panic!("expected an I/O error naming the data file, got {other:?}"),
    }
    let p = write(
        d.path(),
        "list.nhdr",
        format!("{GOOD_U16}data file: slice%03d.raw 1 2 1\n").as_bytes(),
    );
    assert_mentions(&format_error(read_volume(&p)), &["several files"]);
    let p = write(
        d.path(),
        "list2.nhdr",
        format!("{GOOD_U16}data file: LIST\na.raw\nb.raw\n").as_bytes(),
    );
    assert_mentions(&format_error(read_volume(&p)), &["several files"]);
    write(d.path(), "short.raw", &ramp_le()[..40]);
    let p = write(
        d.path(),
        "short.nhdr",
        format!("{GOOD_U16}data file: short.raw\n").as_bytes(),
    );
    let msg = format_error(read_volume(&p));
    assert_mentions(&msg, &["short.raw", "truncated"]);
}

fn nrrd_nan_samples_refused() {
    let mut values: Vec<f32> = ramp().iter().map(|&x| f32::from(x)).collect();
    values[5] = f32::NAN;
    let msg = nrrd_error(
        &GOOD_U16.replace("ushort", "float"),
        &bytes_of(&values, |x| x.to_le_bytes().to_vec()),
    );
    assert_mentions(&msg, &["sample 5", "NaN"]);
}

// ---------------------------------------------------------------------------------------------
// Dispatch

fn read_volume_dispatch() {
    let d = tmp();
    let p = write(d.path(), "x.RAW", &ramp_u8());
    assert_mentions(&format_error(read_volume(&p)), &["raw", "read_raw"]);
    let p = write(d.path(), "x.vtk", b"# vtk DataFile");
    assert_mentions(
        &format_error(read_volume(&p)),
        &["unknown file type", ".nrrd", ".nii.gz"],
    );
    let p = write(
        d.path(),
        "UPPER.NRRD",
        &nrrd(
            "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n",
            &ramp_u8(),
        ),
    );
    check_ramp(&read_volume(&p).expect("upper-case extension"));
    // A missing path is an I/O error whatever its name says it would be.
    for absent in ["absent.nrrd", "absent.ome.zarr", "absent"] {
        match read_volume(d.path().join(absent)) {
            Err(e @ Error::Io { .. }) => assert_mentions(&e.to_string(), &[absent]),
            other => panic!("{absent}: expected an I/O error, got {other:?}"),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Raw

fn raw_every_type_and_endian() {
    let d = tmp();
    let p = write(d.path(), "u8.raw", &ramp_u8());
    let v = read_raw(&p, DIMS, ScalarType::U8, [1.0, 2.0, 3.0], Endian::Big).expect("u8");
    check_ramp(&v);
    assert_eq!(v.spacing().to_array(), [1.0, 2.0, 3.0]);

    let p = write(d.path(), "u16le.raw", &ramp_le());
    let v = read_raw(&p, DIMS, ScalarType::U16, [1.0; 3], Endian::Little).expect("u16 le");
    assert_eq!(u16s(&v), ramp().as_slice());
    let p = write(d.path(), "u16be.raw", &ramp_be());
    let v = read_raw(&p, DIMS, ScalarType::U16, [1.0; 3], Endian::Big).expect("u16 be");
    assert_eq!(u16s(&v), ramp().as_slice());

    let values: Vec<i16> = ramp().iter().map(|&x| -(x as i16)).collect();
    let p = write(
        d.path(),
        "i16be.raw",
        &bytes_of(&values, |x| x.to_be_bytes().to_vec()),
    );
    let v = read_raw(&p, DIMS, ScalarType::I16, [1.0; 3], Endian::Big).expect("i16 be");
    assert_eq!(i16s(&v), values.as_slice());
    assert_eq!(v.value_range(), (-123.0, 0.0));

    let values: Vec<f32> = ramp().iter().map(|&x| f32::from(x) / 8.0).collect();
    for endian in [Endian::Little, Endian::Big] {
        let p = write(
            d.path(),
            "f32.raw",
            &bytes_of(&values, |x| match endian {
                Endian::Little => x.to_le_bytes().to_vec(),
                Endian::Big => x.to_be_bytes().to_vec(),
            }),
        );
        let v = read_raw(&p, DIMS, ScalarType::F32, [1.0; 3], endian).expect("f32");
        assert_eq!(f32s(&v), values.as_slice());
    }
    assert_eq!(Endian::default(), Endian::Little);
    assert!(matches!(Endian::native(), Endian::Little | Endian::Big));
}

fn raw_bad_inputs() {
    let d = tmp();
    let p = write(d.path(), "r.raw", &ramp_le());
    let msg = format_error(read_raw(
        &p,
        [4, 3, 3],
        ScalarType::U16,
        [1.0; 3],
        Endian::Little,
    ));
    assert_mentions(&msg, &["4x3x3", "72 bytes", "holds 48", "truncated"]);
    let msg = format_error(read_raw(
        &p,
        [4, 3, 1],
        ScalarType::U16,
        [1.0; 3],
        Endian::Little,
    ));
    assert_mentions(&msg, &["24 bytes", "holds 48", "header"]);
    let msg = format_error(read_raw(
        &p,
        [100_000, 100_000, 100_000],
        ScalarType::U16,
        [1.0; 3],
        Endian::Little,
    ));
    assert_mentions(&msg, &["voxels"]);
    let msg = format_error(read_raw(
        &p,
        [4, 0, 2],
        ScalarType::U16,
        [1.0; 3],
        Endian::Little,
    ));
    assert_mentions(&msg, &["zero"]);
    let msg = format_error(read_raw(
        &p,
        DIMS,
        ScalarType::U16,
        [1.0, f64::NAN, 1.0],
        Endian::Little,
    ));
    assert_mentions(&msg, &["spacing along y", "NaN"]);
    let msg = format_error(read_raw(
        &p,
        DIMS,
        ScalarType::U16,
        [0.0, 1.0, 1.0],
        Endian::Little,
    ));
    assert_mentions(&msg, &["spacing along x", "0"]);
    match read_raw(
        d.path().join("nope.raw"),
        DIMS,
        ScalarType::U8,
        [1.0; 3],
        Endian::Little,
    ) {
        Err(Error::Io { .. }) => {}
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

fn raw_spec_parse_display_read() {
    let s: RawSpec = "4x3x2:u16:0.5x1x2.5:big".parse().expect("parse");
    assert_eq!(
        s,
        RawSpec {
            dims: DIMS,
            scalar_type: ScalarType::U16,
            spacing: [0.5, 1.0, 2.5],
            endian: Endian::Big,
        }
    );
    assert_eq!(s.to_string(), "4x3x2:u16:0.5x1x2.5:big");
    assert_eq!(s.to_string().parse::<RawSpec>().expect("round trip"), s);
    let d = tmp();
    let p = write(d.path(), "spec.raw", &ramp_be());
    check_ramp(&s.read(&p).expect("read with spec"));

    let s: RawSpec = "4x3x2:uint8".parse().expect("defaults");
    assert_eq!(s.spacing, [1.0; 3]);
    assert_eq!(s.endian, Endian::Little);
    assert_eq!(s.scalar_type, ScalarType::U8);
    let s: RawSpec = "4X3X2:F32:1x1x1:LE".parse().expect("case");
    assert_eq!(s.scalar_type, ScalarType::F32);

    for (text, words) in [
        ("4x3x2", &["DIMS:TYPE"][..]),
        ("4x3:u8", &["dims", "three values"]),
        ("4x3xq:u8", &["`q`"]),
        ("4x0x2:u8", &["zero"]),
        ("4x3x2:double", &["`double`"]),
        ("4x3x2:u8:1x1", &["spacing", "three values"]),
        ("4x3x2:u8:1x-1x1", &["finite and positive"]),
        ("4x3x2:u8:1xnanx1", &["finite and positive"]),
        ("4x3x2:u8:1x1x1:middle", &["`middle`"]),
        ("4x3x2:u8:1x1x1:le:extra", &["DIMS:TYPE"]),
    ] {
        match text.parse::<RawSpec>() {
            Err(e @ Error::InvalidParameter { .. }) => assert_mentions(&e.to_string(), words),
            other => panic!("{text}: expected InvalidParameter, got {other:?}"),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// NIfTI files written here

fn nii_error(nii: &Nii, data: &[u8]) -> String {
    let d = tmp();
    let p = write(d.path(), "bad.nii", &nii.bytes(data));
    format_error(read_nifti(&p))
}

/// A NIfTI whose intent is a label map (NIFTI_INTENT_LABEL) is read as one; float samples
/// that are not integers are read as scalars (with a warning) instead of refused.
fn nifti_label_intent_reads_a_label_map() {
    let d = tmp();
    let nii = Nii {
        intent: 1002,
        ..Nii::new(2, 8)
    };
    let p = write(d.path(), "seg.nii", &nii.bytes(&ramp_u8()));
    let v = read_volume(&p).expect("u8 labels");
    assert!(v.is_labels());
    let p = write(d.path(), "plain.nii", &Nii::new(2, 8).bytes(&ramp_u8()));
    assert!(!read_volume(&p).unwrap().is_labels());
    let halves: Vec<u8> = (0..24)
        .flat_map(|i| (i as f32 + 0.5).to_le_bytes())
        .collect();
    let nii = Nii {
        intent: 1002,
        ..Nii::new(16, 32)
    };
    let p = write(d.path(), "float.nii", &nii.bytes(&halves));
    let v = read_volume(&p).expect("read as scalars");
    assert!(!v.is_labels());
}

fn nifti_native_types_keep_their_type() {
    let d = tmp();
    let p = write(d.path(), "u8.nii", &Nii::new(2, 8).bytes(&ramp_u8()));
    let v = read_volume(&p).expect("u8");
    check_ramp(&v);
    assert_eq!(u8s(&v).len(), 24);
    let s = v.spacing();
    assert!((s.x - 0.9).abs() < 1e-6 && (s.y - 1.1).abs() < 1e-6 && s.z == 2.5);

    let p = write(d.path(), "u16.nii", &Nii::new(512, 16).bytes(&ramp_le()));
    assert_eq!(u16s(&read_nifti(&p).expect("u16")), ramp().as_slice());

    let values: Vec<i16> = ramp().iter().map(|&x| x as i16 - 100).collect();
    let p = write(
        d.path(),
        "i16.nii",
        &Nii::new(4, 16).bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    assert_eq!(i16s(&read_nifti(&p).expect("i16")), values.as_slice());

    let values: Vec<f32> = ramp().iter().map(|&x| f32::from(x) * 0.5).collect();
    let p = write(
        d.path(),
        "f32.nii",
        &Nii::new(16, 32).bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    assert_eq!(f32s(&read_nifti(&p).expect("f32")), values.as_slice());

    // int8 widens to i16 without loss.
    let values: Vec<i8> = ramp_u8()
        .iter()
        .map(|&x| (x as i8).wrapping_sub(60))
        .collect();
    let p = write(
        d.path(),
        "i8.nii",
        &Nii::new(256, 8).bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    let v = read_nifti(&p).expect("i8");
    let widened: Vec<i16> = values.iter().map(|&x| i16::from(x)).collect();
    assert_eq!(i16s(&v), widened.as_slice());
}

fn nifti_big_endian_and_gzip_and_extension_offset() {
    let d = tmp();
    let mut nii = Nii::new(512, 16);
    nii.big = true;
    let p = write(d.path(), "be.nii", &nii.bytes(&ramp_be()));
    check_ramp(&read_nifti(&p).expect("big-endian"));
    let p = write(d.path(), "be.nii.gz", &gzip(&nii.bytes(&ramp_be())));
    check_ramp(&read_volume(&p).expect("big-endian gzip"));

    // vox_offset past an extension block; and vox_offset 0, which some writers leave.
    let mut nii = Nii::new(512, 16);
    nii.vox_offset = 368.0;
    let mut data = vec![0u8; 16];
    data.extend(ramp_le());
    let p = write(d.path(), "ext.nii.gz", &gzip(&nii.bytes(&data)));
    check_ramp(&read_volume(&p).expect("offset 368 gzip"));
    let p = write(d.path(), "ext.nii", &nii.bytes(&data));
    check_ramp(&read_volume(&p).expect("offset 368"));
    nii.vox_offset = 0.0;
    let p = write(d.path(), "zero.nii", &nii.bytes(&ramp_le()));
    check_ramp(&read_volume(&p).expect("offset 0"));
    // Padding after the samples is ignored.
    let mut padded = ramp_le();
    padded.extend([0u8; 7]);
    let p = write(d.path(), "pad.nii.gz", &gzip(&nii.bytes(&padded)));
    check_ramp(&read_volume(&p).expect("padded"));
    // Trailing size-1 dimensions.
    nii.dim = [5, 4, 3, 2, 1, 1, 1, 1];
    let p = write(d.path(), "5d.nii", &nii.bytes(&ramp_le()));
    check_ramp(&read_volume(&p).expect("5-D with size-1 extra axes"));
}

/// A `.nii.gz` is read to the end of its gzip stream, so a wrong CRC is refused even
/// when the stream holds more than the samples (padding), and not rendered as garbage.
fn nifti_gzip_crc_checked_past_the_samples() {
    let d = tmp();
    let nii = Nii::new(512, 16);
    let mut padded = ramp_le();
    padded.extend([0u8; 64]);
    let good = gzip(&nii.bytes(&padded));
    let p = write(d.path(), "pad.nii.gz", &good);
    check_ramp(&read_nifti(&p).expect("padded, good CRC"));
    // The gzip trailer is CRC32 then ISIZE, the last 8 bytes.
    let mut bad = good.clone();
    let at = bad.len() - 8;
    bad[at] ^= 0x55;
    let p = write(d.path(), "crc.nii.gz", &bad);
    let msg = format_error(read_nifti(&p));
    assert_mentions(&msg, &["crc.nii.gz", "corrupt"]);
    // Without padding too.
    let mut bad = gzip(&nii.bytes(&ramp_le()));
    let at = bad.len() - 8;
    bad[at] ^= 0x55;
    let p = write(d.path(), "crc2.nii.gz", &bad);
    assert_mentions(&format_error(read_nifti(&p)), &["crc2.nii.gz", "corrupt"]);
}

/// A multi-member `.nii.gz` (`cat a.gz b.gz`) is one stream, as gzip reads it.
fn nifti_multi_member_gzip() {
    let d = tmp();
    let bytes = Nii::new(512, 16).bytes(&ramp_le());
    for split in [100, 352, 360, bytes.len() - 1] {
        let mut cat = gzip(&bytes[..split]);
        cat.extend(gzip(&bytes[split..]));
        let p = write(d.path(), &format!("multi{split}.nii.gz"), &cat);
        check_ramp(&read_nifti(&p).unwrap_or_else(|e| panic!("split at {split}: {e}")));
    }
}

/// Gzip data is decoded straight into the samples in 1 MiB steps: a volume of several steps
/// (the last one partial) reads whole, with its bytes swapped and scaled per sample, and a
/// stream cut off in a later step is refused with the bytes it held.
fn gzip_streams_past_one_step() {
    let d = tmp();
    let (x, y, z) = (600usize, 500usize, 3usize);
    let values: Vec<i16> = (0..x * y * z)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 7) as i16)
        .collect();
    let be = bytes_of(&values, |v| v.to_be_bytes().to_vec());
    let mut nii = Nii::new(4, 16);
    nii.big = true;
    nii.dim = [3, x as i16, y as i16, z as i16, 1, 1, 1, 1];
    let p = write(d.path(), "big.nii.gz", &gzip(&nii.bytes(&be)));
    assert_eq!(i16s(&read_nifti(&p).expect("3 steps")), values.as_slice());
    nii.slope = 0.5;
    nii.inter = 3.0;
    let p = write(d.path(), "scaled.nii.gz", &gzip(&nii.bytes(&be)));
    let scaled: Vec<f32> = values.iter().map(|&v| f32::from(v) * 0.5 + 3.0).collect();
    assert_eq!(f32s(&read_nifti(&p).expect("scaled")), scaled.as_slice());
    // Cut in the second step: the message says how much there was.
    let cut = 352 + (1 << 20) + 1000;
    let p = write(d.path(), "cut.nii.gz", &gzip(&nii.bytes(&be)[..cut]));
    assert_mentions(
        &format_error(read_nifti(&p)),
        &[
            "cut.nii.gz",
            "truncated",
            "1800000",
            &(cut - 352).to_string(),
        ],
    );

    let header = format!(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: {x} {y} {z}\nendian: big\n\
         encoding: gzip\n\n"
    );
    let mut file = header.clone().into_bytes();
    file.extend(gzip(&be));
    let p = write(d.path(), "big.nrrd", &file);
    assert_eq!(
        i16s(&read_nrrd(&p).expect("nrrd, 3 steps")),
        values.as_slice()
    );
    let mut file = header.into_bytes();
    let mut more = be.clone();
    more.extend([0u8; 2]);
    file.extend(gzip(&more));
    let p = write(d.path(), "long.nrrd", &file);
    assert_mentions(&format_error(read_nrrd(&p)), &["long.nrrd", "more than"]);
}

fn nifti_scaling() {
    let d = tmp();
    let mut nii = Nii::new(4, 16);
    nii.slope = 2.0;
    nii.inter = -10.0;
    let p = write(d.path(), "scaled.nii", &nii.bytes(&ramp_le()));
    let v = read_nifti(&p).expect("scaled");
    let expect: Vec<f32> = ramp().iter().map(|&x| f32::from(x) * 2.0 - 10.0).collect();
    assert_eq!(f32s(&v), expect.as_slice());
    assert_eq!(v.value_range(), (-10.0, 236.0));

    // Intercept only.
    nii.slope = 1.0;
    nii.inter = 0.5;
    let p = write(d.path(), "inter.nii", &nii.bytes(&ramp_le()));
    assert_eq!(read_nifti(&p).expect("inter").value_range(), (0.5, 123.5));

    // Trivial scaling, slope 0 and NaN slope: stored values, native type.
    for (slope, inter) in [(1.0, 0.0), (0.0, 5.0), (f32::NAN, f32::NAN)] {
        nii.slope = slope;
        nii.inter = inter;
        let p = write(d.path(), "plain.nii", &nii.bytes(&ramp_le()));
        let v = read_nifti(&p).expect("unscaled");
        assert_eq!(v.data().scalar_type(), ScalarType::I16, "slope {slope}");
        check_ramp(&v);
    }

    nii.slope = 2.0;
    nii.inter = f32::INFINITY;
    assert_mentions(&nii_error(&nii, &ramp_le()), &["scl_inter", "inf"]);
}

fn nifti_wide_types_become_f32() {
    let d = tmp();
    let values: Vec<i32> = ramp().iter().map(|&x| i32::from(x) * 1000 - 7).collect();
    let p = write(
        d.path(),
        "i32.nii",
        &Nii::new(8, 32).bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    let v = read_nifti(&p).expect("i32");
    let expect: Vec<f32> = values.iter().map(|&x| x as f32).collect();
    assert_eq!(f32s(&v), expect.as_slice());

    let values: Vec<f64> = ramp().iter().map(|&x| f64::from(x) / 4.0).collect();
    let mut nii = Nii::new(64, 64);
    nii.slope = 4.0;
    let p = write(
        d.path(),
        "f64.nii",
        &nii.bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    check_ramp(&read_nifti(&p).expect("f64 scaled"));

    let values: Vec<u32> = ramp().iter().map(|&x| u32::from(x)).collect();
    let p = write(
        d.path(),
        "u32.nii",
        &Nii::new(768, 32).bytes(&bytes_of(&values, |x| x.to_le_bytes().to_vec())),
    );
    check_ramp(&read_nifti(&p).expect("u32"));
}

fn nifti_bad_files() {
    let data = ramp_le();
    let good = || Nii::new(512, 16);

    let msg = nii_error(&good(), &data[..data.len() - 2]);
    assert_mentions(&msg, &["truncated", "48 bytes", "46"]);

    let d = tmp();
    let p = write(d.path(), "t.nii.gz", &gzip(&good().bytes(&data[..30])));
    assert_mentions(
        &format_error(read_nifti(&p)),
        &["truncated", "gzip", "48 bytes", "30"],
    );
    let full = gzip(&good().bytes(&data));
    let p = write(d.path(), "cut.nii.gz", &full[..full.len() - 12]);
    assert_mentions(&format_error(read_nifti(&p)), &["gzip"]);
    let p = write(d.path(), "short.nii", &good().bytes(&[])[..200]);
    assert_mentions(&format_error(read_nifti(&p)), &["truncated", "header"]);

    // pixdim 0 where a valid sform gives the spacing is read with the sform's (issue 37:
    // nibabel and ITK read it); without an sform it is refused, naming pixdim.
    let mut nii = good();
    nii.pixdim = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0];
    nii.sform = Some([
        [2.0, 0.0, 0.0, -3.0],
        [0.0, 3.0, 0.0, -4.0],
        [0.0, 0.0, 4.0, -5.0],
    ]);
    let d = tmp();
    let p = write(d.path(), "sform.nii", &nii.bytes(&data));
    let v = read_nifti(&p).expect("pixdim 0 with an sform");
    assert_eq!(v.spacing().to_array(), [2.0, 3.0, 4.0]);
    nii.sform = None;
    assert_mentions(&nii_error(&nii, &data), &["pixdim[1]", "no sform"]);

    // An infinite qoffset names the offset (issue 37: it was called "not a rotation").
    let mut nii = good();
    nii.qform = Some(([0.0, 0.0, 0.0], [0.0, f32::INFINITY, 0.0]));
    let msg = nii_error(&nii, &data);
    assert_mentions(&msg, &["qoffset", "non-finite"]);
    assert!(!msg.contains("rotation"), "{msg}");

    // A header that lies about the size: dims say far more than the file holds.
    let mut nii = good();
    nii.dim = [3, 30000, 30000, 4, 1, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["truncated", "7200000000 bytes"]);
    let d = tmp();
    let p = write(d.path(), "lie.nii.gz", &gzip(&nii.bytes(&data)));
    assert_mentions(&format_error(read_nifti(&p)), &["truncated", "gzip"]);
    // Absurd dims: beyond the voxel limit.
    nii.dim = [3, 30000, 30000, 30000, 1, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["30000x30000x30000", "voxels"]);

    let mut nii = good();
    nii.dim = [2, 8, 6, 1, 1, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["2-D", "3-D volume"]);
    nii.dim = [4, 4, 3, 1, 2, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["4-D", "dim[4] = 2"]);
    nii.dim = [3, 4, 0, 2, 1, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["dim[2] is 0"]);
    nii.dim = [3, 4, -3, 2, 1, 1, 1, 1];
    assert_mentions(&nii_error(&nii, &data), &["dim[2] is -3"]);

    let mut nii = good();
    nii.pixdim[2] = 0.0;
    assert_mentions(&nii_error(&nii, &data), &["pixdim[2]", "y spacing", "0"]);
    nii.pixdim[2] = f32::NAN;
    assert_mentions(&nii_error(&nii, &data), &["pixdim[2]", "NaN"]);
    // Negative pixdim (a flipped axis) is fine: its absolute value is the spacing.
    nii.pixdim[2] = -1.5;
    let d = tmp();
    let p = write(d.path(), "neg.nii", &nii.bytes(&data));
    assert_eq!(read_nifti(&p).expect("negative pixdim").spacing().y, 1.5);

    for (code, name) in [(128, "Rgb24"), (32, "Complex64"), (2304, "Rgba32")] {
        let mut nii = good();
        nii.datatype = code;
        assert_mentions(
            &nii_error(&nii, &[0u8; 24 * 32]),
            &[name, "not a scalar type"],
        );
    }
    let mut nii = good();
    nii.datatype = 999;
    assert_mentions(&nii_error(&nii, &data), &["datatype code 999"]);

    let mut nii = good();
    nii.magic = *b"abc\0";
    assert_mentions(&nii_error(&nii, &data), &["not a NIfTI-1", "magic"]);
    nii.magic = *b"ni1\0";
    assert_mentions(&nii_error(&nii, &data), &[".hdr/.img"]);

    let mut nii = good();
    nii.vox_offset = f32::NAN;
    assert_mentions(&nii_error(&nii, &data), &["vox_offset"]);
    nii.vox_offset = 100_000.0;
    assert_mentions(&nii_error(&nii, &data), &["truncated"]);

    let mut values: Vec<f32> = ramp().iter().map(|&x| f32::from(x)).collect();
    values[7] = f32::INFINITY;
    let msg = nii_error(
        &Nii::new(16, 32),
        &bytes_of(&values, |x| x.to_le_bytes().to_vec()),
    );
    assert_mentions(&msg, &["sample 7", "inf"]);
}

// ---------------------------------------------------------------------------------------------
// Windows: a part of a file read alone (io::read_volume_window), and headers (read_volume_info)

/// An odd-sized grid, so that every window kind below is distinct: interior, faces, slabs.
const WDIMS: [u32; 3] = [7, 5, 6];

/// `f` at every voxel of [`WDIMS`], x fastest.
fn wgrid<T>(f: impl Fn(u32, u32, u32) -> T) -> Vec<T> {
    let [nx, ny, nz] = WDIMS;
    (0..nz)
        .flat_map(|z| (0..ny).flat_map(move |y| (0..nx).map(move |x| (x, y, z))))
        .map(|(x, y, z)| f(x, y, z))
        .collect()
}

/// Distinct values that tell the axes apart, `x + 10 y + 100 z` (up to 546).
fn wvalue(x: u32, y: u32, z: u32) -> u32 {
    x + 10 * y + 100 * z
}

fn le<T: Copy, const N: usize>(v: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    v.iter().flat_map(|&x| f(x)).collect()
}

fn raw_windows_every_type_and_endian() {
    let d = tmp();
    let spacing = [0.5, 1.0, 2.0];
    let u8s = wgrid(|x, y, z| (x + 7 * y + 35 * z) as u8);
    let u16s = wgrid(|x, y, z| wvalue(x, y, z) as u16 * 100);
    let i16s = wgrid(|x, y, z| wvalue(x, y, z) as i16 - 300);
    let f32s = wgrid(|x, y, z| wvalue(x, y, z) as f32 * 0.25 - 3.0);
    let cases = [
        ("u8", ScalarType::U8, Endian::Little, u8s.clone()),
        (
            "u16 le",
            ScalarType::U16,
            Endian::Little,
            le(&u16s, u16::to_le_bytes),
        ),
        (
            "u16 be",
            ScalarType::U16,
            Endian::Big,
            le(&u16s, u16::to_be_bytes),
        ),
        (
            "i16 le",
            ScalarType::I16,
            Endian::Little,
            le(&i16s, i16::to_le_bytes),
        ),
        (
            "i16 be",
            ScalarType::I16,
            Endian::Big,
            le(&i16s, i16::to_be_bytes),
        ),
        (
            "f32 le",
            ScalarType::F32,
            Endian::Little,
            le(&f32s, f32::to_le_bytes),
        ),
        (
            "f32 be",
            ScalarType::F32,
            Endian::Big,
            le(&f32s, f32::to_be_bytes),
        ),
    ];
    for (name, ty, endian, bytes) in cases {
        let p = write(d.path(), "w.raw", &bytes);
        let spec = RawSpec {
            dims: WDIMS,
            scalar_type: ty,
            spacing,
            endian,
        };
        let whole = spec.read(&p).expect("whole raw file");
        assert_eq!(whole.data().scalar_type(), ty);
        assert_windows(name, &whole, |w| spec.read_window(&p, w));
        assert_eq!(spec.info(), VolumeInfo::of(&whole), "{name}");
        assert_bad_windows(name, WDIMS, |w| spec.read_window(&p, w));
    }
    // A longer file than the spec describes is refused, as the whole read refuses it.
    let mut longer = u8s.clone();
    longer.push(0);
    let p = write(d.path(), "long.raw", &longer);
    let spec = RawSpec {
        dims: WDIMS,
        scalar_type: ScalarType::U8,
        spacing,
        endian: Endian::Little,
    };
    let msg = format_error(spec.read_window(&p, vbox([0, 0, 0], [1, 1, 1])));
    assert_mentions(&msg, &["long.raw", "211", "the dims or type are wrong"]);
}

/// NRRD headers over the window grid: `type`, `endian`, and what more.
fn wnrrd_header(ty: &str, endian: &str, extra: &str) -> String {
    let [x, y, z] = WDIMS;
    format!(
        "NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {x} {y} {z}\nendian: {endian}\n\
         space: left-posterior-superior\n\
         space directions: (0,0.5,0) (-1,0,0) (0,0,2)\nspace origin: (10,-20,30)\n{extra}"
    )
}

fn nrrd_windows_raw_attached_and_detached() {
    let d = tmp();
    let u16s = wgrid(|x, y, z| wvalue(x, y, z) as u16 * 50);
    let i16s = wgrid(|x, y, z| wvalue(x, y, z) as i16 - 300);
    let f32s = wgrid(|x, y, z| wvalue(x, y, z) as f32 / 8.0);
    let u8s = wgrid(|x, y, z| (x + 7 * y + 35 * z) as u8);
    let mut files = Vec::new();

    let header = wnrrd_header("ushort", "big", "encoding: raw\n");
    files.push(write(
        d.path(),
        "be.nrrd",
        &nrrd(&header, &le(&u16s, u16::to_be_bytes)),
    ));

    // Five bytes skipped after the header.
    let header = wnrrd_header("short", "little", "encoding: raw\nbyte skip: 5\n");
    let mut data = b"junk!".to_vec();
    data.extend(le(&i16s, i16::to_le_bytes));
    files.push(write(d.path(), "skip.nrrd", &nrrd(&header, &data)));

    // Detached: two text lines, then three bytes, then the samples.
    let header = wnrrd_header(
        "float",
        "little",
        "encoding: raw\ndata file: w-f32.raw\nline skip: 2\nbyte skip: 3\n",
    );
    let mut data = b"first line\nsecond\nabc".to_vec();
    data.extend(le(&f32s, f32::to_le_bytes));
    write(d.path(), "w-f32.raw", &data);
    files.push(write(d.path(), "f32.nhdr", header.as_bytes()));

    // Detached, `byte skip: -1`: the samples end the data file.
    let header = wnrrd_header(
        "uchar",
        "little",
        "encoding: raw\ndata file: w-u8.raw\nbyte skip: -1\n",
    );
    let mut data = vec![0xee; 17];
    data.extend(&u8s);
    write(d.path(), "w-u8.raw", &data);
    files.push(write(d.path(), "u8.nhdr", header.as_bytes()));

    for p in &files {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let whole = read_volume(p).expect("whole NRRD");
        assert!(whole.orientation().is_some(), "{name}: LPS space");
        assert_windows(&name, &whole, |w| read_volume_window(p, w));
        assert_eq!(
            read_volume_info(p).expect("info"),
            VolumeInfo::of(&whole),
            "{name}"
        );
        assert_bad_windows(&name, WDIMS, |w| read_volume_window(p, w));
    }
}

fn nrrd_windows_gzip() {
    let d = tmp();
    let i16s = wgrid(|x, y, z| wvalue(x, y, z) as i16 - 300);
    let header = wnrrd_header("short", "little", "encoding: gzip\n");
    let p = write(
        d.path(),
        "gz.nrrd",
        &nrrd(&header, &gzip(&le(&i16s, i16::to_le_bytes))),
    );
    // Four bytes skipped in the decompressed data; big-endian u16.
    let u16s = wgrid(|x, y, z| wvalue(x, y, z) as u16 * 99);
    let header = wnrrd_header("ushort", "big", "encoding: gz\nbyte skip: 4\n");
    let mut data = vec![1, 2, 3, 4];
    data.extend(le(&u16s, u16::to_be_bytes));
    let q = write(d.path(), "skip-gz.nrrd", &nrrd(&header, &gzip(&data)));
    for p in [p, q] {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let whole = read_volume(&p).expect("whole gzip NRRD");
        assert_windows(&name, &whole, |w| read_volume_window(&p, w));
        assert_eq!(read_volume_info(&p).expect("info"), VolumeInfo::of(&whole));
        assert_bad_windows(&name, WDIMS, |w| read_volume_window(&p, w));
    }
}

/// A NIfTI header over the window grid.
fn wnii(datatype: i16, bitpix: i16) -> Nii {
    let [x, y, z] = WDIMS.map(|d| d as i16);
    Nii {
        dim: [3, x, y, z, 1, 1, 1, 1],
        ..Nii::new(datatype, bitpix)
    }
}

fn nifti_windows_scaled_plain_and_gzip() {
    let d = tmp();
    let i16s = wgrid(|x, y, z| wvalue(x, y, z) as i16 - 300);
    let u8s = wgrid(|x, y, z| (x + 7 * y + 35 * z) as u8);
    let i32s = wgrid(|x, y, z| wvalue(x, y, z) as i32 * 1000 - 7);
    let i8s = wgrid(|x, y, z| (x + 7 * y + 3 * z) as i8 - 40);
    let mut files = Vec::new();

    // i16 scaled (f32), with a qform.
    let mut nii = wnii(4, 16);
    nii.slope = 2.0;
    nii.inter = -10.0;
    nii.qform = Some((
        [0.0, 0.0, std::f32::consts::FRAC_1_SQRT_2],
        [5.0, -6.0, 7.0],
    ));
    let bytes = nii.bytes(&le(&i16s, i16::to_le_bytes));
    files.push(write(d.path(), "scaled.nii", &bytes));
    files.push(write(d.path(), "scaled.nii.gz", &gzip(&bytes)));

    // u8 scaled by a fraction, big-endian header, samples after an extension (vox_offset 400),
    // with an sform.
    let mut nii = wnii(2, 8);
    nii.big = true;
    nii.slope = 0.5;
    nii.inter = 3.0;
    nii.vox_offset = 400.0;
    nii.sform = Some([
        [0.0, -1.1, 0.0, 1.0],
        [0.9, 0.0, 0.0, 2.0],
        [0.0, 0.0, 2.5, 3.0],
    ]);
    let mut data = vec![0u8; 48];
    data.extend(&u8s);
    let bytes = nii.bytes(&data);
    files.push(write(d.path(), "u8.nii", &bytes));
    files.push(write(d.path(), "u8.nii.gz", &gzip(&bytes)));

    // int32 (f32), int8 (i16), big-endian i16 unscaled.
    let bytes = wnii(8, 32).bytes(&le(&i32s, i32::to_le_bytes));
    files.push(write(d.path(), "i32.nii.gz", &gzip(&bytes)));
    files.push(write(d.path(), "i32.nii", &bytes));
    files.push(write(
        d.path(),
        "i8.nii",
        &wnii(256, 8).bytes(&le(&i8s, i8::to_le_bytes)),
    ));
    let mut nii = wnii(4, 16);
    nii.big = true;
    files.push(write(
        d.path(),
        "be.nii",
        &nii.bytes(&le(&i16s, i16::to_be_bytes)),
    ));

    for p in &files {
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let whole = read_volume(p).expect("whole NIfTI");
        assert_windows(&name, &whole, |w| read_volume_window(p, w));
        assert_eq!(
            read_volume_info(p).expect("info"),
            VolumeInfo::of(&whole),
            "{name}"
        );
        assert_bad_windows(&name, WDIMS, |w| read_volume_window(p, w));
    }
    // The scaled ones are f32 in both reads.
    let whole = read_volume(&files[0]).unwrap();
    assert_eq!(whole.data().scalar_type(), ScalarType::F32);
    assert_eq!(whole.voxel(1, 0, 0), 2.0 * (1.0 - 300.0) - 10.0);
}

/// The real NIfTI files: windows of each equal the whole read's (where the data is here).
fn nifti_windows_of_shared_data() {
    for name in [MRI_HEAD, ANISO_VOX] {
        let p = data_path(name);
        let whole = read_volume(&p).expect("shared data");
        assert_windows(name, &whole, |w| read_volume_window(&p, w));
        assert_eq!(
            read_volume_info(&p).expect("info"),
            VolumeInfo::of(&whole),
            "{name}"
        );
    }
}

fn vti_windows_read_whole_then_cropped() {
    let d = tmp();
    let [x, y, z] = WDIMS;
    let values = wgrid(|x, y, z| (wvalue(x, y, z) as i32 - 300).to_string()).join(" ");
    let vti = format!(
        r#"<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian">
  <ImageData WholeExtent="0 {} 0 {} 0 {}" Origin="1 2 3" Spacing="0.5 1 2">
    <Piece Extent="0 {} 0 {} 0 {}">
      <PointData Scalars="v"><DataArray type="Int16" Name="v" format="ascii">{values}</DataArray></PointData>
    </Piece>
  </ImageData>
</VTKFile>"#,
        x - 1,
        y - 1,
        z - 1,
        x - 1,
        y - 1,
        z - 1
    );
    let p = write(d.path(), "w.vti", vti.as_bytes());
    let whole = read_volume(&p).expect("whole vti");
    assert_windows("w.vti", &whole, |w| read_volume_window(&p, w));
    assert_eq!(read_volume_info(&p).expect("info"), VolumeInfo::of(&whole));
    assert_bad_windows("w.vti", WDIMS, |w| read_volume_window(&p, w));
    let raw = write(d.path(), "w.raw", &[0u8; 8]);
    let msg = format_error(read_volume_window(&raw, vbox([0; 3], [1; 3])));
    assert_mentions(&msg, &["raw brick has no header"]);
}

/// Files cut short in their last slices (one and a half slices missing): a window in the
/// first slices reads as the whole file's would, one in the last is an error naming the file
/// and the byte offset it needs.
fn windows_of_truncated_files() {
    let d = tmp();
    let [nx, ny, nz] = WDIMS;
    let slice = (nx * ny) as usize;
    let i16s = wgrid(|x, y, z| wvalue(x, y, z) as i16 - 300);
    let samples = le(&i16s, i16::to_le_bytes);
    let cut = |bytes: &[u8]| bytes[..bytes.len() - 3 * slice].to_vec();
    let first = vbox([1, 0, 0], [nx, ny - 1, 3]);
    let last = vbox([0, 1, nz - 1], [nx - 1, ny, nz]);

    let raw = RawSpec {
        dims: WDIMS,
        scalar_type: ScalarType::I16,
        spacing: [1.0; 3],
        endian: Endian::Little,
    };
    let nrrd_header = wnrrd_header("short", "little", "encoding: raw\n");
    let gz_header = wnrrd_header("short", "little", "encoding: gzip\n");
    let nii = wnii(4, 16).bytes(&samples);
    // (name, whole file, cut file); a cut gzip stream drops its end, checksum and all.
    let files: Vec<(&str, Vec<u8>, Vec<u8>)> = vec![
        ("cut.raw", samples.clone(), cut(&samples)),
        (
            "cut.nrrd",
            nrrd(&nrrd_header, &samples),
            nrrd(&nrrd_header, &cut(&samples)),
        ),
        (
            "cut-gz.nrrd",
            nrrd(&gz_header, &gzip(&samples)),
            nrrd(&gz_header, &gzip(&cut(&samples))),
        ),
        ("cut.nii", nii.clone(), cut(&nii)),
        ("cut.nii.gz", gzip(&nii), gzip(&cut(&nii))),
    ];
    let mut cut_gzip = gzip(&nii);
    cut_gzip.truncate(cut_gzip.len() / 2);
    let read = |p: &Path, w: VoxelBox| {
        if p.extension().is_some_and(|e| e == "raw") {
            raw.read_window(p, w)
        } else {
            read_volume_window(p, w)
        }
    };
    for (name, good, bad) in &files {
        let good_path = write(d.path(), &format!("good-{name}"), good);
        let whole = if name.ends_with(".raw") {
            raw.read(&good_path)
        } else {
            read_volume(&good_path)
        }
        .expect("the whole file");
        let p = write(d.path(), name, bad);
        let whole_err = if name.ends_with(".raw") {
            raw.read(&p)
        } else {
            read_volume(&p)
        };
        assert!(whole_err.is_err(), "{name}: the whole cut file is refused");
        let got = read(&p, first).unwrap_or_else(|e| panic!("{name}: the first slices: {e}"));
        assert_eq!(got.data(), whole.window(first).unwrap().data(), "{name}");
        let msg = format_error(read(&p, last));
        assert_mentions(&msg, &[name, "truncated", "offset"]);
    }
    // A gzip stream cut in its middle (not at a member's end): the same.
    let p = write(d.path(), "half.nii.gz", &cut_gzip);
    let msg = format_error(read_volume_window(&p, last));
    assert_mentions(&msg, &["half.nii.gz", "truncated", "offset"]);
    // One past the window's last sample, (5, 4, 5), after the 352 bytes before the samples.
    let [nx, ny, nz] = WDIMS.map(|d| d as usize);
    let offset = 352 + 2 * (((nz - 1) * ny + ny - 1) * nx + nx - 1);
    assert_mentions(
        &format_error(read_volume_window(d.path().join("cut.nii"), last)),
        &[&format!("offset {offset}")],
    );
}

/// Bytes this thread has read through read(2) and friends (Linux's /proc/thread-self/io
/// `rchar`), where the system tells.
fn thread_bytes_read() -> Option<u64> {
    let io = std::fs::read_to_string("/proc/thread-self/io").ok()?;
    io.lines()
        .find_map(|l| l.strip_prefix("rchar: "))
        .and_then(|v| v.trim().parse().ok())
}

/// Measures what a window costs against the whole file: a 256^3 u16 raw file (32 MiB) and
/// its `.nii.gz`, read whole and through a z-slab of 1/8, an octant (128^3, one read per row)
/// and one row. Bytes from /proc/thread-self/io (this thread's reads), times from the clock.
fn window_reads_only_its_part() {
    let d = tmp();
    let n = 256u32;
    let dims = [n; 3];
    let samples: Vec<u8> = (0..n * n * n)
        .flat_map(|i| ((i % 65521) as u16).to_le_bytes())
        .collect();
    let p = write(d.path(), "big.raw", &samples);
    let spec = RawSpec {
        dims,
        scalar_type: ScalarType::U16,
        spacing: [1.0; 3],
        endian: Endian::Little,
    };
    let slab = vbox([0, 0, 96], [n, n, 128]);
    let octant = vbox([64, 64, 64], [192, 192, 192]);
    let row = vbox([0, 17, 200], [n, 18, 201]);
    let measure = |what: &str, read: &dyn Fn() -> volslice::Result<Volume>| {
        // Reading the counters is a read too: its bytes are measured and taken off.
        let first = thread_bytes_read();
        let before = thread_bytes_read();
        let own = before.zip(first).map(|(b, a)| b - a);
        let t = std::time::Instant::now();
        let v = read().expect(what);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let bytes = thread_bytes_read()
            .zip(before)
            .zip(own)
            .map(|((after, before), own)| after - before - own);
        let shown = bytes.map_or("? bytes".into(), |b| {
            format!("{b} bytes ({:.2} MiB)", b as f64 / 1048576.0)
        });
        note!(
            "{what}: {shown} read, {ms:.1} ms, {} voxels held",
            v.voxel_count()
        );
        (v, bytes)
    };
    let (whole, whole_bytes) = measure("raw, whole file", &|| spec.read(&p));
    for w in [slab, octant, row] {
        let (v, bytes) = measure(&format!("raw, {w}"), &|| spec.read_window(&p, w));
        assert_eq!(v.data(), whole.window(w).unwrap().data());
        if let (Some(b), Some(all)) = (bytes, whole_bytes) {
            // Exactly the window's bytes (nothing buffered past them).
            assert_eq!(b, 2 * w.voxel_count(), "{w}: bytes read");
            assert!(b * 8 <= all, "{w}: {b} of {all} bytes");
        }
    }
    let mut nii = wnii(512, 16);
    nii.dim = [3, 256, 256, 256, 1, 1, 1, 1];
    let gz = {
        let mut e = GzEncoder::new(Vec::new(), Compression::fast());
        e.write_all(&nii.bytes(&samples)).expect("gzip");
        e.finish().expect("gzip")
    };
    let p = write(d.path(), "big.nii.gz", &gz);
    let (whole, _) = measure("nii.gz, whole file", &|| read_volume(&p));
    let early = vbox([0, 0, 0], [n, n, 32]);
    for w in [early, slab, octant] {
        let (v, _) = measure(&format!("nii.gz, {w}"), &|| read_volume_window(&p, w));
        assert_eq!(v.data(), whole.window(w).unwrap().data());
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(mri_head_matches_nibabel).needs_data(MRI_HEAD),
        cpu!(aniso_vox_matches_nibabel).needs_data(ANISO_VOX),
        cpu!(nrrd_attached_raw_u8_with_spacings),
        cpu!(nrrd_big_endian_u16_with_space_directions),
        cpu!(nrrd_space_direction_norms),
        cpu!(nrrd_gzip_i16_little_and_gz_alias),
        cpu!(nrrd_float_both_endians_raw_and_gzip),
        cpu!(nrrd_every_type_name),
        cpu!(nrrd_every_magic_version_and_crlf),
        cpu!(nrrd_detached_header_data_file_relative_to_header),
        cpu!(nrrd_four_d_with_leading_size_one_axis),
        cpu!(nrrd_skips_and_default_spacing),
        cpu!(nrrd_byte_skip_past_the_end),
        cpu!(nrrd_truncated_raw_data),
        cpu!(nrrd_header_lies_about_size),
        cpu!(nrrd_gzip_lies_about_size),
        cpu!(nrrd_gzip_cut_short_or_corrupt),
        cpu!(nrrd_absurd_sizes_refused_before_allocating),
        cpu!(nrrd_space_messages_name_the_field),
        cpu!(nrrd_unsupported_types_and_encodings),
        cpu!(nrrd_bad_spacing),
        cpu!(nrrd_missing_required_fields),
        cpu!(nrrd_wrong_dimension),
        cpu!(nrrd_bad_header_structure),
        cpu!(nrrd_detached_header_problems),
        cpu!(nrrd_nan_samples_refused),
        cpu!(read_volume_dispatch),
        cpu!(raw_every_type_and_endian),
        cpu!(raw_bad_inputs),
        cpu!(raw_spec_parse_display_read),
        cpu!(nifti_native_types_keep_their_type),
        cpu!(nifti_label_intent_reads_a_label_map),
        cpu!(nifti_big_endian_and_gzip_and_extension_offset),
        cpu!(nifti_gzip_crc_checked_past_the_samples),
        cpu!(nifti_multi_member_gzip),
        cpu!(gzip_streams_past_one_step),
        cpu!(nifti_scaling),
        cpu!(nifti_wide_types_become_f32),
        cpu!(nifti_bad_files),
        cpu!(raw_windows_every_type_and_endian),
        cpu!(nrrd_windows_raw_attached_and_detached),
        cpu!(nrrd_windows_gzip),
        cpu!(nifti_windows_scaled_plain_and_gzip),
        cpu!(nifti_windows_of_shared_data)
            .needs_data(MRI_HEAD)
            .needs_data(ANISO_VOX),
        cpu!(vti_windows_read_whole_then_cropped),
        cpu!(windows_of_truncated_files),
        cpu!(window_reads_only_its_part),
    ]
}
