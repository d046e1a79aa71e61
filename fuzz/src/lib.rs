//! The fuzz targets' bodies, one function per target (`fuzz_targets/<name>.rs` calls
//! `<name>(data)`), and what each checks beyond "no panic, no abort, no hang": a read either
//! fails with a one-line message of the reader's error kind, or gives a volume whose
//! invariants hold.
//!
//! `tests/files/fuzz_regressions.rs` in the main crate includes this file as a module and replays
//! `fuzz/seeds/` and `fuzz/regressions/` through the same functions, so a finding stays fixed
//! without the nightly toolchain. It must therefore use only what the main crate's tests can
//! use: volslice and flate2.

use std::io::Write;

use flate2::write::GzEncoder;
use flate2::Compression;
use volslice::io::{read_raw_bytes, Endian, RawSpec};
use volslice::{Error, Result, ScalarType, TransferFunction, Volume};

/// The name the in-memory readers put in their messages.
pub const NAME: &str = "fuzz.input";

/// Checks one reader outcome.
pub fn check(r: Result<Volume>) {
    match r {
        Ok(v) => check_volume(&v),
        Err(e @ Error::VolumeFormat { .. }) => check_message(&e.to_string()),
        Err(e) => panic!("a reader returned {e:?}, not Error::VolumeFormat"),
    }
}

/// An error message is one readable line: file content quoted in it has its control bytes
/// escaped (issue 19, item 6).
pub fn check_message(m: &str) {
    assert!(
        !m.chars().any(char::is_control),
        "message with a control character: {m:?}"
    );
}

/// What the renderers rely on: dims and sample count agree, finite positive spacing, a finite
/// value range holding every sample, a finite trilinear sample, and normalised samples in
/// `[0, 1]` (what the GPU textures receive).
pub fn check_volume(v: &Volume) {
    let [x, y, z] = v.dims();
    assert!(x > 0 && y > 0 && z > 0, "dims {:?}", v.dims());
    assert_eq!(
        v.voxel_count() as u64,
        u64::from(x) * u64::from(y) * u64::from(z)
    );
    let s = v.spacing().to_array();
    assert!(s.iter().all(|s| s.is_finite() && *s > 0.0), "spacing {s:?}");
    let (lo, hi) = v.value_range();
    assert!(
        lo.is_finite() && hi.is_finite() && lo <= hi,
        "range {lo}..{hi}"
    );
    for (i, j, k) in [(0, 0, 0), (x - 1, y - 1, z - 1), (x / 2, y / 2, z / 2)] {
        let value = v.voxel(i, j, k);
        assert!(
            (lo..=hi).contains(&value),
            "voxel {value} outside {lo}..{hi}"
        );
    }
    let centre = v.sample((v.box_min() + v.box_max()) * 0.5);
    assert!(centre.is_finite(), "sample at the centre is {centre}");
    let n = v.normalized_f32();
    assert_eq!(n.len(), v.voxel_count());
    if let Some(bad) = n.iter().find(|t| !(0.0..=1.0).contains(*t)) {
        panic!("normalised sample {bad} outside [0, 1] (range {lo}..{hi})");
    }
}

/// Splits `data` into two parts at the length its first two bytes give (little endian,
/// clamped): how the two-input targets (a header and its data file) take one fuzz input.
pub fn split_u16(data: &[u8]) -> (&[u8], &[u8]) {
    if data.len() < 2 {
        return (data, &[]);
    }
    let n = usize::from(u16::from_le_bytes([data[0], data[1]]));
    let rest = &data[2..];
    rest.split_at(n.min(rest.len()))
}

/// Target `nrrd_attached`: an attached NRRD (`.nrrd`: header, blank line, samples), raw or
/// gzip encoded.
pub fn nrrd_attached(data: &[u8]) {
    check(volslice::io::read_nrrd_bytes(NAME, data));
}

/// Target `nrrd_detached`: a detached NRRD, a `.nhdr` header and the bytes of the data file it
/// names. The input is `[header length: u16 LE] header data` ([`split_u16`]).
pub fn nrrd_detached(data: &[u8]) {
    let (header, samples) = split_u16(data);
    check(volslice::io::read_nrrd_detached_bytes(
        "fuzz.nhdr",
        header,
        samples,
    ));
}

/// Target `nifti`: a NIfTI-1 single file (`.nii`; a gzip stream is recognised by its content
/// too).
pub fn nifti(data: &[u8]) {
    check(volslice::io::read_nifti_bytes(NAME, data));
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::fast());
    e.write_all(bytes).expect("gzip into memory");
    e.finish().expect("gzip into memory")
}

/// Target `nifti_gz`: a gzip-compressed NIfTI-1 file (`.nii.gz`). The first byte picks how the
/// rest becomes the stream, so both the decompressor's refusals and the header behind it are
/// reached (mutations of compressed bytes rarely get past the checksum):
/// - bit 0 clear: the rest is the gzip stream as given (corrupt members, bad checksums,
///   truncation, trailing bytes);
/// - bit 0 set: the rest is a `.nii`, gzip-compressed here, in two members when bit 1 is set,
///   with one byte of garbage after the stream when bit 2 is set.
pub fn nifti_gz(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    if mode & 1 == 0 {
        check(volslice::io::read_nifti_bytes(NAME, rest));
        return;
    }
    let mut stream = if mode & 2 != 0 {
        let (a, b) = rest.split_at(rest.len() / 2);
        let mut s = gzip(a);
        s.extend(gzip(b));
        s
    } else {
        gzip(rest)
    };
    if mode & 4 != 0 {
        stream.push(mode);
    }
    check(volslice::io::read_nifti_bytes(NAME, &stream));
}

/// Target `raw`: a raw brick with its parameters. The input is a 32-byte parameter block and
/// the file's bytes:
/// - byte 0: sample type (bits 0-1: u8, u16, i16, f32), byte order (bit 2: big); bit 3: take
///   the parameters from a `RawSpec` text instead (the bytes after byte 0 up to the first
///   `\n`; the file follows it); bit 4: make the z size fit the file's length (so the samples
///   get decoded);
/// - bytes 2..8: dims as three u16 LE; bytes 8..32: spacing as three f64 LE.
pub fn raw(data: &[u8]) {
    let Some(&flags) = data.first() else {
        return;
    };
    if flags & 8 != 0 {
        let rest = &data[1..];
        let cut = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let (text, file) = (&rest[..cut], rest.get(cut + 1..).unwrap_or(&[]));
        let Ok(text) = std::str::from_utf8(text) else {
            return;
        };
        match text.parse::<RawSpec>() {
            Ok(spec) => {
                // Documented: the text form round-trips.
                let again: RawSpec = spec.to_string().parse().expect("Display parses back");
                assert_eq!(again, spec, "{text:?} -> {spec}");
                check(spec.read_bytes(NAME, file));
            }
            Err(e @ Error::InvalidParameter { .. }) => {
                let m = e.to_string();
                assert!(!m.contains('\n'), "{m:?}");
            }
            Err(e) => panic!("RawSpec::from_str returned {e:?}"),
        }
        return;
    }
    if data.len() < 32 {
        return;
    }
    let (params, file) = data.split_at(32);
    let ty = [
        ScalarType::U8,
        ScalarType::U16,
        ScalarType::I16,
        ScalarType::F32,
    ][usize::from(flags & 3)];
    let endian = if flags & 4 != 0 {
        Endian::Big
    } else {
        Endian::Little
    };
    let u16_at = |i: usize| u32::from(u16::from_le_bytes([params[i], params[i + 1]]));
    let mut dims = [u16_at(2), u16_at(4), u16_at(6)];
    if flags & 16 != 0 && dims[0] > 0 && dims[1] > 0 {
        let per_slice = dims[0] as usize * dims[1] as usize * ty.size();
        dims[2] = u32::try_from(file.len() / per_slice).unwrap_or(u32::MAX);
    }
    let f64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&params[i..i + 8]);
        f64::from_le_bytes(b)
    };
    let spacing = [f64_at(8), f64_at(16), f64_at(24)];
    check(read_raw_bytes(NAME, file, dims, ty, spacing, endian));
}

/// Target `vti`: a VTK XML image data file (`.vti`), XML and appended data as given.
pub fn vti(data: &[u8]) {
    check(volslice::io::read_vti_bytes(NAME, data));
}

/// The bytes of a DICOM file (Part 10) without its 128-byte preamble and `DICM` magic: what
/// the `dicom` target's inputs are (see [`dicom`]).
pub fn dicom_input(file: &[u8]) -> Option<&[u8]> {
    match file.get(128..132) {
        Some(b"DICM") => Some(&file[132..]),
        _ => None,
    }
}

/// Target `dicom`: one DICOM file (a single image, or an enhanced multi-frame one, in any
/// transfer syntax the reader decodes) read from memory. The input is the file after its
/// preamble and `DICM` magic ([`dicom_input`]); the target puts them back.
pub fn dicom(data: &[u8]) {
    let mut file = vec![0u8; 128];
    file.extend_from_slice(b"DICM");
    file.extend_from_slice(data);
    check(volslice::io::read_dicom_bytes(NAME, &file));
}

/// Target `transfer_json`: the transfer-function JSON (`--tf`), as bytes. A function that
/// parses must evaluate to colours and opacities in [0, 1] everywhere, give a finite
/// non-negative lookup table, and come back unchanged from its own JSON form.
pub fn transfer_json(data: &[u8]) {
    let tf = match TransferFunction::from_json_bytes(data) {
        Ok(tf) => tf,
        Err(e @ Error::InvalidTransferFunction(_)) => {
            check_message(&e.to_string());
            return;
        }
        Err(e) => panic!("from_json_bytes returned {e:?}"),
    };
    let points = tf.points();
    assert!(!points.is_empty());
    let lo = points[0].value;
    let hi = points[points.len() - 1].value;
    let mut probes: Vec<f64> = points.iter().map(|p| p.value).collect();
    probes.extend(
        points
            .windows(2)
            .map(|w| w[0].value * 0.5 + w[1].value * 0.5),
    );
    probes.extend([f64::MIN, f64::MAX, f64::NEG_INFINITY, f64::INFINITY, 0.0]);
    for v in probes {
        let (rgb, a) = tf.eval(v);
        for c in rgb.into_iter().chain([a]) {
            assert!((0.0..=1.0).contains(&c), "eval({v}) gave {c}");
        }
    }
    let d0 = tf.opacity_unit_distance().unwrap_or(1.0);
    for e in tf.lut(lo, hi, 17, d0) {
        assert!(e.iter().all(|c| c.is_finite()), "LUT entry {e:?}");
        assert!(e[3] >= 0.0, "negative extinction {e:?}");
    }
    let _ = tf.is_transparent_on(lo, hi);
    let again = TransferFunction::from_json(&tf.to_json()).expect("to_json parses back");
    assert_eq!(again, tf);
}
