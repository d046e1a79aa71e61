//! The fuzz targets' inputs, replayed without the nightly toolchain: every seed in
//! `fuzz/seeds/<target>/` and every finding in `fuzz/regressions/<target>/` goes through the
//! target's own body (`fuzz/src/lib.rs`, included here as a module), so a fixed finding stays
//! fixed. And the in-memory readers the targets drive give what the file readers give, byte
//! for byte and message for message.

use std::path::{Path, PathBuf};

use volslice::io::{
    read_dicom, read_dicom_bytes, read_nifti, read_nifti_bytes, read_nrrd, read_nrrd_bytes,
    read_nrrd_detached_bytes, read_raw, read_raw_bytes, read_vti, read_vti_bytes, Endian,
};
use volslice::{Result, ScalarType, TransferFunction, Volume};

use crate::common::harness::{cpu, note, Test};

#[path = "../../fuzz/src/lib.rs"]
#[expect(
    unreachable_pub,
    reason = "the fuzz crate's public functions, private to this test"
)]
mod bodies;

type Target = fn(&[u8]);

const TARGETS: [(&str, Target); 8] = [
    ("nrrd_attached", bodies::nrrd_attached),
    ("nrrd_detached", bodies::nrrd_detached),
    ("nifti", bodies::nifti),
    ("nifti_gz", bodies::nifti_gz),
    ("raw", bodies::raw),
    ("transfer_json", bodies::transfer_json),
    ("vti", bodies::vti),
    ("dicom", bodies::dicom),
];

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

/// Runs every file of `kind` (`seeds` or `regressions`) through its target; returns how many
/// ran, and panics naming each input that failed.
fn replay(kind: &str) -> usize {
    let mut ran = 0;
    let mut failed = Vec::new();
    for (name, target) in TARGETS {
        for path in files(&fuzz_dir().join(kind).join(name)) {
            let bytes = std::fs::read(&path).expect("read fuzz input");
            if std::panic::catch_unwind(|| target(&bytes)).is_err() {
                failed.push(path.display().to_string());
            }
            ran += 1;
        }
    }
    assert!(failed.is_empty(), "fuzz inputs that fail: {failed:#?}");
    ran
}

fn every_seed_passes_its_target() {
    let ran = replay("seeds");
    // fuzz/make_seeds.py writes 80 (committed): at least that many, so a moved folder cannot
    // make this pass vacuously.
    assert!(
        ran >= 80,
        "only {ran} seeds found under {}",
        fuzz_dir().display()
    );
    for (name, _) in TARGETS {
        assert!(
            !files(&fuzz_dir().join("seeds").join(name)).is_empty(),
            "no seeds for target {name}"
        );
    }
}

fn every_fuzz_finding_stays_fixed() {
    let ran = replay("regressions");
    note!("replayed {ran} fuzz findings");
}

/// The same outcome: equal volumes, or errors with equal messages.
fn same(a: &Result<Volume>, b: &Result<Volume>, what: &str) {
    match (a, b) {
        (Ok(a), Ok(b)) => {
            assert_eq!(a.dims(), b.dims(), "{what}");
            assert_eq!(a.spacing(), b.spacing(), "{what}");
            assert_eq!(a.data(), b.data(), "{what}");
        }
        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{what}"),
        _ => panic!("{what}: from a file {a:?}, from memory {b:?}"),
    }
}

/// The file readers and the in-memory ones agree on every seed, refusals included (the bytes
/// readers get the file's path as their name, so even the messages match).
fn bytes_and_files_read_alike() {
    let dir = tempfile::tempdir().expect("temp dir");
    let seeds = fuzz_dir().join("seeds");
    let mut n = 0;
    for seed in files(&seeds.join("nrrd_attached")) {
        let bytes = std::fs::read(&seed).expect("read seed");
        if bytes.windows(10).any(|w| w == b"data file:") {
            // From a file its data file is opened; from memory it is refused (below).
            continue;
        }
        let p = dir.path().join("seed.nrrd");
        std::fs::write(&p, &bytes).expect("write");
        same(
            &read_nrrd(&p),
            &read_nrrd_bytes(&p, &bytes),
            &seed.display().to_string(),
        );
        n += 1;
    }
    for seed in files(&seeds.join("nifti")) {
        let bytes = std::fs::read(&seed).expect("read seed");
        for (name, bytes) in [("seed.nii", bytes.clone()), ("seed.nii.gz", gzip(&bytes))] {
            let p = dir.path().join(name);
            std::fs::write(&p, &bytes).expect("write");
            same(
                &read_nifti(&p),
                &read_nifti_bytes(&p, &bytes),
                &seed.display().to_string(),
            );
            n += 1;
        }
    }
    for seed in files(&seeds.join("vti")) {
        let bytes = std::fs::read(&seed).expect("read seed");
        let p = dir.path().join("seed.vti");
        std::fs::write(&p, &bytes).expect("write");
        same(
            &read_vti(&p),
            &read_vti_bytes(&p, &bytes),
            &seed.display().to_string(),
        );
        n += 1;
    }
    for seed in files(&seeds.join("dicom")) {
        // The target's input is the file after its preamble and magic.
        let mut bytes = vec![0u8; 128];
        bytes.extend_from_slice(b"DICM");
        bytes.extend(std::fs::read(&seed).expect("read seed"));
        assert_eq!(bodies::dicom_input(&bytes), Some(&bytes[132..]));
        let p = dir.path().join("seed.dcm");
        std::fs::write(&p, &bytes).expect("write");
        same(
            &read_dicom(&p, None),
            &read_dicom_bytes(&p, &bytes),
            &seed.display().to_string(),
        );
        n += 1;
    }
    assert!(n >= 59, "only {n} seeds compared");

    // Detached: the header names its data relative to itself; from memory the data is given.
    std::fs::create_dir_all(dir.path().join("bits")).expect("mkdir");
    let samples: Vec<u8> = (0..24u16).flat_map(u16::to_le_bytes).collect();
    for (header, data) in [
        ("encoding: raw\ndata file: bits/d.raw\n", samples.clone()),
        ("encoding: gzip\ndata file: bits/d.raw\n", gzip(&samples)),
        (
            "encoding: raw\ndata file: bits/d.raw\n",
            samples[..40].to_vec(),
        ),
        (
            "encoding: raw\nline skip: 3\ndata file: bits/d.raw\n",
            samples.clone(),
        ),
        ("encoding: raw\n\n", samples.clone()),
        (
            "encoding: raw\ndata file: LIST\nbits/d.raw\n",
            samples.clone(),
        ),
    ] {
        let header =
            format!("NRRD0004\ntype: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\n{header}");
        let h = dir.path().join("d.nhdr");
        std::fs::write(&h, &header).expect("write");
        std::fs::write(dir.path().join("bits/d.raw"), &data).expect("write");
        let from_memory = read_nrrd_detached_bytes(&h, header.as_bytes(), &data);
        if header.ends_with("raw\n\n") {
            // An attached header read as detached: refused, where the file reader reads it.
            let e = from_memory.expect_err("no data file");
            assert!(e.to_string().contains("no `data file:`"), "{e}");
        } else {
            same(&read_nrrd(&h), &from_memory, &header);
        }
    }
    // From memory, an attached read of a header that names a data file says where to go.
    let e = read_nrrd_bytes(
        "d.nrrd",
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: raw\ndata file: x.raw\n",
    )
    .expect_err("names a data file");
    assert!(
        e.to_string().contains("read_nrrd_detached_bytes") && e.to_string().contains("x.raw"),
        "{e}"
    );

    for (dims, ty, len) in [
        ([4, 3, 2], ScalarType::U16, 48),
        ([4, 3, 2], ScalarType::U16, 47),
        ([4, 3, 2], ScalarType::U8, 25),
        ([4, 0, 2], ScalarType::U8, 0),
        ([2, 3, 2], ScalarType::F32, 48),
    ] {
        let bytes: Vec<u8> = (0..len).map(|i| i as u8).collect();
        let p = dir.path().join("b.raw");
        std::fs::write(&p, &bytes).expect("write");
        same(
            &read_raw(&p, dims, ty, [1.0, 1.0, 2.0], Endian::Big),
            &read_raw_bytes(&p, &bytes, dims, ty, [1.0, 1.0, 2.0], Endian::Big),
            &format!("raw {dims:?} {ty:?} {len}"),
        );
    }

    for seed in files(&seeds.join("transfer_json")) {
        let bytes = std::fs::read(&seed).expect("read seed");
        let p = dir.path().join("tf.json");
        std::fs::write(&p, &bytes).expect("write");
        match (
            TransferFunction::from_json_file(&p),
            TransferFunction::from_json_bytes(&bytes),
        ) {
            (Ok(a), Ok(b)) => assert_eq!(a, b),
            (Err(a), Err(b)) => {
                let b = b.to_string();
                let m = b
                    .strip_prefix("invalid transfer function: ")
                    .expect("prefix");
                assert_eq!(
                    a.to_string(),
                    format!("invalid transfer function: {}: {m}", p.display())
                );
            }
            (a, b) => panic!("{}: file {a:?}, bytes {b:?}", seed.display()),
        }
    }
    let e = TransferFunction::from_json_bytes(b"{\"points\": [[0, 0,0,0, \xff]]}")
        .expect_err("not UTF-8");
    assert!(e.to_string().contains("not UTF-8"), "{e}");
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

/// Found by the `transfer_json` target on its first seed: with points at -1e308 and 1e308,
/// `lut` over the points' own range computed its first entry at `lo + inf * 0 = NaN`, and
/// `eval(NaN)` found no segment and indexed before the first point (a panic). Now the range
/// is interpolated without overflow and NaN evaluates as below the first point.
fn transfer_function_lut_over_an_overflowing_range_and_nan() {
    let tf = TransferFunction::from_json(r#"{"points": [[-1e308, 0,0,0, 0], [1e308, 1,1,1, 1]]}"#)
        .expect("parse");
    assert_eq!(tf.eval(f64::NAN), tf.eval(-1e308));
    assert_eq!(tf.eval(f64::NAN), ([0.0; 3], 0.0));
    let lut = tf.lut(-1e308, 1e308, 17, 1.0);
    assert_eq!(lut[0], [0.0; 4]);
    // Entry 8 is the middle, value 0: half way in colour and opacity.
    assert_eq!(&lut[8][..3], &[0.5; 3]);
    assert!(
        (f64::from(lut[8][3]) - 2f64.ln()).abs() < 1e-6,
        "{:?}",
        lut[8]
    );
    assert_eq!(&lut[16][..3], &[1.0; 3]);
    assert!(lut.iter().flatten().all(|c| c.is_finite()), "{lut:?}");
}

/// Found by the `nrrd_detached` target in its first second: a `data file:` name holding
/// control bytes (`ramp.raw\x13\0\0...`) reached the message naming the data file unescaped
/// (the path is not file content quoted by the reader, so the escaping missed it); from a
/// file the same header gave an I/O error with the raw bytes. Now such a name, or one that
/// was not UTF-8, is refused naming the header, escaped.
fn data_file_names_with_control_bytes_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let head = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 1 1\nencoding: raw\ndata file: ";
    for name in [
        &b"a\x1b[2Jb.raw"[..],
        b"ramp.raw\x13\0\0.gz",
        b"r\xffw.raw",
        b"a\rb.raw",
    ] {
        let mut header = head.to_vec();
        header.extend_from_slice(name);
        header.push(b'\n');
        let h = dir.path().join("c.nhdr");
        std::fs::write(&h, &header).expect("write");
        for e in [
            read_nrrd(&h).expect_err("file"),
            read_nrrd_detached_bytes(&h, &header, &[1, 2]).expect_err("bytes"),
        ] {
            let m = e.to_string();
            assert!(m.contains("control characters"), "{name:?}: {m}");
            assert!(!m.chars().any(char::is_control), "{name:?}: {m:?}");
            assert!(m.contains("c.nhdr"), "{name:?}: {m}");
        }
    }
}

/// Found by the `raw` target (a `RawSpec` of `365536636X224668X365536:u8`): the voxel count
/// of three u32 sizes was multiplied in u64, which overflows near 2^32 each (a panic with
/// overflow checks; without them the product wraps, and a wrapped product below the limit
/// would pass it). The readers now take it exactly and name the true count.
fn voxel_counts_past_u64_are_refused_with_the_true_count() {
    let e = read_raw_bytes(
        "huge.raw",
        &[0; 24],
        [u32::MAX; 3],
        ScalarType::U8,
        [1.0; 3],
        Endian::Little,
    )
    .expect_err("2^96 voxels");
    let m = e.to_string();
    assert!(m.contains("79228162458924105385300197375 voxels"), "{m}");
    assert!(m.contains("huge.raw"), "{m}");

    let spec: volslice::io::RawSpec = "365536636X224668X365536:u8".parse().expect("spec");
    let m = spec
        .read_bytes("b.raw", &[0; 8])
        .expect_err("huge")
        .to_string();
    assert!(m.contains("30019419172275670528 voxels"), "{m}");

    let m = read_nrrd_bytes(
        "huge.nrrd",
        b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4294967295 4294967295 4294967295\n\
          encoding: raw\n\n\0",
    )
    .expect_err("2^96 voxels")
    .to_string();
    assert!(m.contains("79228162458924105385300197375 voxels"), "{m}");
}

/// Found by the `transfer_json` target: serde_json quotes an unknown field's name in its
/// message, so a name holding control characters (here DEL; `\u0000` in a JSON string too)
/// reached the message raw. It is escaped now, as the volume readers' messages are.
fn transfer_function_json_messages_escape_control_characters() {
    for json in [
        &b"{\"p\x7fint\": [[0, 0,0,0, 0]]}"[..],
        br#"{"points": [[0, 0,0,0, 0]], "a\u0000\u001b[2Jb": 1}"#,
    ] {
        let m = TransferFunction::from_json_bytes(json)
            .expect_err("unknown field")
            .to_string();
        assert!(!m.chars().any(char::is_control), "{m:?}");
        assert!(m.contains("unknown field"), "{m}");
    }
}

/// Found by the `transfer_json` target (its JSON round trip): serde_json's default float
/// parser is not correctly rounded, so a point's opacity written `0.9999999999999999` was
/// read as 1.0 (opaque), and a function did not survive its own `to_json`. The crate now
/// enables serde_json's `float_roundtrip`: numbers are read as written.
fn transfer_function_numbers_are_read_as_written() {
    let tf = TransferFunction::from_json(
        r#"{"points": [[0, 0,0,0, 0.9999999999999999], [255, 1,1,1, 0.4]]}"#,
    )
    .expect("parse");
    assert_eq!(tf.points()[0].opacity, 1.0 - f64::EPSILON / 2.0);
    let again = TransferFunction::from_json(&tf.to_json()).expect("round trip");
    assert_eq!(again, tf);
}

/// The same overflow where a volume is made directly: (2^32 - 1)^2 * 2 voxels is past u64, and
/// is refused with the true count rather than wrapping.
fn volume_voxel_counts_past_u64_are_refused_with_the_true_count() {
    let dims = [u32::MAX, u32::MAX, 2];
    let err = volslice::scene::volume::checked_voxel_count(dims)
        .unwrap_err()
        .to_string();
    assert!(err.contains("36893488130239234050"), "{err}");
    let err = Volume::new(dims, [1.0; 3], volslice::ScalarData::U8(vec![0; 8]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("36893488130239234050"), "{err}");
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(volume_voxel_counts_past_u64_are_refused_with_the_true_count),
        cpu!(every_seed_passes_its_target),
        cpu!(every_fuzz_finding_stays_fixed),
        cpu!(bytes_and_files_read_alike),
        cpu!(transfer_function_lut_over_an_overflowing_range_and_nan),
        cpu!(data_file_names_with_control_bytes_are_refused),
        cpu!(voxel_counts_past_u64_are_refused_with_the_true_count),
        cpu!(transfer_function_json_messages_escape_control_characters),
        cpu!(transfer_function_numbers_are_read_as_written),
    ]
}
