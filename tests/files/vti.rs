//! The VTK image data reader (`.vti`): files the tests write themselves in every encoding VTK
//! and ParaView write (ascii, inline base64, appended raw and base64, zlib-compressed or not,
//! UInt32 and UInt64 headers, both byte orders), checked sample by sample with their geometry
//! and orientation, and malformed ones checked by their messages.

use crate::common::assert_mentions;

use crate::common::harness::{cpu, Test};

use std::io::Write;

use flate2::write::ZlibEncoder;
use flate2::Compression;
use volslice::io::{read_volume, read_vti_bytes};
use volslice::{Error, Result, ScalarData, Volume};

// ---------------------------------------------------------------------------------------------
// Writing .vti files

/// How the test file stores its array.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Enc {
    Ascii,
    /// Inline base64 of `[header][data]`, one stream (as VTK writes it).
    Binary,
    /// Inline base64, zlib blocks of `block` bytes: the header and the blocks encoded
    /// separately (as VTK writes it).
    BinaryZlib {
        block: usize,
    },
    /// `<AppendedData encoding="raw">`.
    AppendedRaw,
    AppendedRawZlib {
        block: usize,
    },
    /// `<AppendedData encoding="base64">`.
    AppendedBase64,
    AppendedBase64Zlib {
        block: usize,
    },
}

impl Enc {
    fn block(self) -> Option<usize> {
        match self {
            Enc::BinaryZlib { block }
            | Enc::AppendedRawZlib { block }
            | Enc::AppendedBase64Zlib { block } => Some(block),
            _ => None,
        }
    }
}

/// One test file: a 5x4x3 grid whose extent does not start at 0, spacing, origin and a
/// rotated Direction, and one point array.
#[derive(Clone)]
struct Spec {
    vtk_type: &'static str,
    name: &'static str,
    components: u32,
    enc: Enc,
    big_endian: bool,
    header64: bool,
    extent: String,
    direction: Option<String>,
    /// The values as text (ascii) and as bytes in the file's byte order (binary).
    text: String,
    bytes: Vec<u8>,
    file_type: &'static str,
    extra_point_arrays: String,
}

const EXTENT: [i64; 6] = [2, 6, -1, 2, 10, 12];
const DIMS: [u32; 3] = [5, 4, 3];
const SPACING: [f64; 3] = [0.5, 2.0, 1.5];
const ORIGIN: [f64; 3] = [10.0, 20.0, 30.0];
/// A quarter turn about z, row-major: voxel axis i along +A, j along -R, k along +S.
const ROTATION: &str = "0 -1 0 1 0 0 0 0 1";

/// The ramp every test file holds: distinct values, x fastest.
fn ramp(i: u32, j: u32, k: u32) -> f64 {
    f64::from(i + 5 * j + 20 * k)
}

fn indices() -> impl Iterator<Item = (u32, u32, u32)> {
    (0..DIMS[2]).flat_map(|k| (0..DIMS[1]).flat_map(move |j| (0..DIMS[0]).map(move |i| (i, j, k))))
}

/// The ramp as a sample type: the values, the ascii text, and the bytes in both orders.
trait Value: Copy + std::fmt::Display + PartialEq + std::fmt::Debug {
    fn of(ramp: f64) -> Self;
    fn le(self) -> Vec<u8>;
    fn be(self) -> Vec<u8>;
}

macro_rules! value {
    ($t:ty, |$r:ident| $f:expr) => {
        impl Value for $t {
            fn of($r: f64) -> Self {
                $f
            }
            fn le(self) -> Vec<u8> {
                self.to_le_bytes().to_vec()
            }
            fn be(self) -> Vec<u8> {
                self.to_be_bytes().to_vec()
            }
        }
    };
}
value!(u8, |r| r as u8);
value!(u16, |r| (r * 1000.0) as u16);
value!(i16, |r| (r * 100.0 - 3000.0) as i16);
value!(f32, |r| (r * 0.25 - 3.5) as f32);
value!(f64, |r| r * 0.125 - 1.0);
value!(i32, |r| (r * 1000.0 - 20000.0) as i32);
value!(i8, |r| (r - 30.0) as i8);

fn values<T: Value>() -> Vec<T> {
    indices().map(|(i, j, k)| T::of(ramp(i, j, k))).collect()
}

fn spec<T: Value>(vtk_type: &'static str, enc: Enc) -> Spec {
    let v = values::<T>();
    Spec {
        vtk_type,
        name: "density",
        components: 1,
        enc,
        big_endian: false,
        header64: false,
        extent: EXTENT.map(|e| e.to_string()).join(" "),
        direction: Some(ROTATION.into()),
        text: v
            .iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" "),
        bytes: v.iter().flat_map(|x| x.le()).collect(),
        file_type: "ImageData",
        extra_point_arrays: String::new(),
    }
}

fn big_endian<T: Value>(mut s: Spec) -> Spec {
    s.big_endian = true;
    s.bytes = values::<T>().iter().flat_map(|x| x.be()).collect();
    s
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = u32::from(b[0]) << 16 | u32::from(b[1]) << 8 | u32::from(b[2]);
        for i in 0..4 {
            if i <= c.len() {
                out.push(char::from(A[(n >> (18 - 6 * i)) as usize & 63]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut e = ZlibEncoder::new(Vec::new(), Compression::default());
    e.write_all(bytes).expect("zlib");
    e.finish().expect("zlib")
}

impl Spec {
    fn word(&self, v: u64) -> Vec<u8> {
        match (self.header64, self.big_endian) {
            (false, false) => (v as u32).to_le_bytes().to_vec(),
            (false, true) => (v as u32).to_be_bytes().to_vec(),
            (true, false) => v.to_le_bytes().to_vec(),
            (true, true) => v.to_be_bytes().to_vec(),
        }
    }

    /// The array's binary form: the header and the data (compressed blocks or plain bytes).
    fn binary(&self) -> (Vec<u8>, Vec<u8>) {
        match self.enc.block() {
            None => (self.word(self.bytes.len() as u64), self.bytes.clone()),
            Some(block) => {
                let blocks: Vec<Vec<u8>> = self.bytes.chunks(block).map(zlib).collect();
                let last = self.bytes.len() % block;
                let mut header = self.word(blocks.len() as u64);
                header.extend(self.word(block as u64));
                header.extend(self.word(last as u64));
                for b in &blocks {
                    header.extend(self.word(b.len() as u64));
                }
                (header, blocks.concat())
            }
        }
    }

    /// The array's content as it appears in the file (inline text, or appended bytes).
    fn payload(&self) -> Vec<u8> {
        let (header, data) = self.binary();
        match self.enc {
            Enc::Ascii => self.text.clone().into_bytes(),
            Enc::Binary | Enc::AppendedBase64 => base64(&[header, data].concat()).into_bytes(),
            Enc::BinaryZlib { .. } | Enc::AppendedBase64Zlib { .. } => {
                (base64(&header) + &base64(&data)).into_bytes()
            }
            Enc::AppendedRaw | Enc::AppendedRawZlib { .. } => [header, data].concat(),
        }
    }

    fn xml(&self) -> Vec<u8> {
        self.xml_with(&self.payload())
    }

    /// The file, with `payload` as the array's content.
    fn xml_with(&self, payload: &[u8]) -> Vec<u8> {
        let appended = matches!(
            self.enc,
            Enc::AppendedRaw
                | Enc::AppendedRawZlib { .. }
                | Enc::AppendedBase64
                | Enc::AppendedBase64Zlib { .. }
        );
        let format = match self.enc {
            Enc::Ascii => "ascii",
            _ if appended => "appended",
            _ => "binary",
        };
        let mut out = String::new();
        out += "<?xml version=\"1.0\"?>\n";
        out += &format!(
            "<VTKFile type=\"{}\" version=\"{}\" byte_order=\"{}\"{}{}>\n",
            self.file_type,
            if self.header64 { "1.0" } else { "0.1" },
            if self.big_endian {
                "BigEndian"
            } else {
                "LittleEndian"
            },
            if self.header64 {
                " header_type=\"UInt64\""
            } else {
                ""
            },
            if self.enc.block().is_some() {
                " compressor=\"vtkZLibDataCompressor\""
            } else {
                ""
            },
        );
        let direction = self
            .direction
            .as_ref()
            .map(|d| format!(" Direction=\"{d}\""))
            .unwrap_or_default();
        out += &format!(
            "  <ImageData WholeExtent=\"{}\" Origin=\"10 20 30\" Spacing=\"0.5 2 1.5\"{direction}>\n",
            self.extent
        );
        out += &format!("  <Piece Extent=\"{}\">\n", self.extent);
        out += &format!("    <PointData Scalars=\"{}\">\n", self.name);
        out += &self.extra_point_arrays;
        let head = format!(
            "      <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"{format}\"",
            self.vtk_type, self.name, self.components
        );
        let mut bytes;
        if appended {
            out += &head;
            out +=
                " offset=\"0\"/>\n    </PointData>\n    <CellData>\n    </CellData>\n  </Piece>\n";
            out += "  </ImageData>\n";
            let encoding = match self.enc {
                Enc::AppendedRaw | Enc::AppendedRawZlib { .. } => "raw",
                _ => "base64",
            };
            out += &format!("  <AppendedData encoding=\"{encoding}\">\n   _");
            bytes = out.into_bytes();
            bytes.extend_from_slice(payload);
            bytes.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
        } else {
            out += &head;
            out += ">\n        ";
            bytes = out.into_bytes();
            bytes.extend_from_slice(payload);
            bytes.extend_from_slice(
                b"\n      </DataArray>\n    </PointData>\n  </Piece>\n  </ImageData>\n</VTKFile>\n",
            );
        }
        bytes
    }
}

// ---------------------------------------------------------------------------------------------
// Checks

fn read(s: &Spec) -> Result<Volume> {
    read_vti_bytes("test.vti", &s.xml())
}

fn ok(s: &Spec) -> Volume {
    match read(s) {
        Ok(v) => v,
        Err(e) => panic!("{:?} {}: {e}", s.enc, s.vtk_type),
    }
}

/// The error of a read that must fail, as text, checked to be a format error naming the file.
fn format_error(r: Result<Volume>) -> String {
    let m = crate::common::format_error(r);
    assert!(m.contains("test.vti"), "{m:?} should name the file");
    m
}

/// Dims, spacing and orientation of the test grid.
fn check_geometry(v: &Volume) {
    assert_eq!(v.dims(), DIMS);
    assert_eq!(v.spacing().to_array(), SPACING);
    let o = v.orientation().expect("a .vti volume has an orientation");
    let axes = o.axes();
    let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12);
    assert!(close(axes.x_axis.to_array(), [0.0, 1.0, 0.0]), "{axes}");
    assert!(close(axes.y_axis.to_array(), [-1.0, 0.0, 0.0]), "{axes}");
    assert!(close(axes.z_axis.to_array(), [0.0, 0.0, 1.0]), "{axes}");
    // Origin + Direction * (x0 sx, y0 sy, z0 sz) = (10, 20, 30) + R (1, -2, 15).
    let expected = [ORIGIN[0] + 2.0, ORIGIN[1] + 1.0, ORIGIN[2] + 15.0];
    assert!(close(o.origin().to_array(), expected), "{}", o.origin());
}

/// Every sample, against the ramp in `T`, stored as `data` picks.
fn check_samples<T: Value, S: Copy + PartialEq + std::fmt::Debug>(
    v: &Volume,
    convert: impl Fn(T) -> S,
    data: impl Fn(&ScalarData) -> Option<&[S]>,
    what: &str,
) {
    let got = data(v.data()).unwrap_or_else(|| {
        panic!(
            "{what}: samples stored as {:?}, not the expected type",
            v.data().scalar_type()
        )
    });
    let want: Vec<S> = values::<T>().into_iter().map(&convert).collect();
    assert_eq!(got, want.as_slice(), "{what}");
    for (i, j, k) in indices() {
        let expect = convert(T::of(ramp(i, j, k)));
        let at = i as usize + 5 * j as usize + 20 * k as usize;
        assert_eq!(got[at], expect, "{what}: sample ({i}, {j}, {k})");
    }
}

fn u8s(d: &ScalarData) -> Option<&[u8]> {
    match d {
        ScalarData::U8(v) => Some(v),
        _ => None,
    }
}
fn u16s(d: &ScalarData) -> Option<&[u16]> {
    match d {
        ScalarData::U16(v) => Some(v),
        _ => None,
    }
}
fn i16s(d: &ScalarData) -> Option<&[i16]> {
    match d {
        ScalarData::I16(v) => Some(v),
        _ => None,
    }
}
fn f32s(d: &ScalarData) -> Option<&[f32]> {
    match d {
        ScalarData::F32(v) => Some(v),
        _ => None,
    }
}

const ENCODINGS: [Enc; 7] = [
    Enc::Ascii,
    Enc::Binary,
    // Blocks of 16 bytes: several per array, and a partial last one.
    Enc::BinaryZlib { block: 16 },
    Enc::AppendedRaw,
    Enc::AppendedRawZlib { block: 16 },
    Enc::AppendedBase64,
    Enc::AppendedBase64Zlib { block: 16 },
];

// ---------------------------------------------------------------------------------------------
// Good files

fn every_encoding_and_native_type() {
    for enc in ENCODINGS {
        let what = format!("{enc:?}");
        let v = ok(&spec::<u8>("UInt8", enc));
        check_geometry(&v);
        check_samples::<u8, u8>(&v, |x| x, u8s, &format!("UInt8 {what}"));
        let v = ok(&spec::<u16>("UInt16", enc));
        check_geometry(&v);
        check_samples::<u16, u16>(&v, |x| x, u16s, &format!("UInt16 {what}"));
        let v = ok(&spec::<i16>("Int16", enc));
        check_geometry(&v);
        check_samples::<i16, i16>(&v, |x| x, i16s, &format!("Int16 {what}"));
        let v = ok(&spec::<f32>("Float32", enc));
        check_geometry(&v);
        check_samples::<f32, f32>(&v, |x| x, f32s, &format!("Float32 {what}"));
    }
}

fn uint64_headers_and_big_endian() {
    for enc in ENCODINGS {
        for (big, header64) in [(false, true), (true, false), (true, true)] {
            let what = format!("{enc:?} big endian {big}, UInt64 header {header64}");
            let with = |mut s: Spec, big_fn: fn(Spec) -> Spec| {
                s.header64 = header64;
                if big {
                    s = big_fn(s);
                }
                s
            };
            let v = ok(&with(spec::<u16>("UInt16", enc), big_endian::<u16>));
            check_geometry(&v);
            check_samples::<u16, u16>(&v, |x| x, u16s, &what);
            let v = ok(&with(spec::<i16>("Int16", enc), big_endian::<i16>));
            check_samples::<i16, i16>(&v, |x| x, i16s, &what);
            let v = ok(&with(spec::<f32>("Float32", enc), big_endian::<f32>));
            check_samples::<f32, f32>(&v, |x| x, f32s, &what);
        }
    }
}

fn converted_types() {
    for enc in [Enc::Ascii, Enc::Binary, Enc::AppendedRawZlib { block: 32 }] {
        let what = format!("{enc:?}");
        let v = ok(&spec::<f64>("Float64", enc));
        check_samples::<f64, f32>(&v, |x| x as f32, f32s, &format!("Float64 {what}"));
        let v = ok(&spec::<i32>("Int32", enc));
        check_samples::<i32, f32>(&v, |x| x as f32, f32s, &format!("Int32 {what}"));
        let v = ok(&spec::<i8>("Int8", enc));
        check_samples::<i8, i16>(&v, i16::from, i16s, &format!("Int8 {what}"));
        let v = ok(&big_endian::<f64>(spec::<f64>("Float64", enc)));
        check_samples::<f64, f32>(&v, |x| x as f32, f32s, &format!("Float64 BE {what}"));
    }
}

/// Without Direction: the identity, and voxel (0, 0, 0) at Origin + extent start * spacing.
fn no_direction_is_identity() {
    let mut s = spec::<u8>("UInt8", Enc::Binary);
    s.direction = None;
    let v = ok(&s);
    let o = v.orientation().expect("orientation");
    assert_eq!(o.axes(), glam::DMat3::IDENTITY);
    assert_eq!(o.origin().to_array(), [11.0, 18.0, 45.0]);
}

/// `Scalars` picks the array; without it, the first single-component one.
fn chooses_the_scalars_array() {
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.extra_point_arrays = format!(
        "      <DataArray type=\"Float32\" Name=\"velocity\" NumberOfComponents=\"3\" \
         format=\"ascii\">{}</DataArray>\n      <DataArray type=\"UInt8\" Name=\"other\" \
         format=\"ascii\">{}</DataArray>\n",
        "0 ".repeat(180),
        "1 ".repeat(60)
    );
    let v = ok(&s);
    check_samples::<u8, u8>(&v, |x| x, u8s, "Scalars=density");
    // No Scalars attribute: `velocity` has 3 components, so `other` is the first scalar array.
    let xml = String::from_utf8(s.xml())
        .expect("ascii file")
        .replace(" Scalars=\"density\"", "");
    let v = read_vti_bytes("test.vti", xml.as_bytes()).expect("read");
    assert_eq!(v.value_range(), (1.0, 1.0));
    // A Scalars attribute naming no array lists the arrays.
    let xml = String::from_utf8(s.xml())
        .expect("ascii file")
        .replace(" Scalars=\"density\"", " Scalars=\"pressure\"");
    let m = format_error(read_vti_bytes("test.vti", xml.as_bytes()));
    assert_mentions(
        &m,
        &["Scalars=\"pressure\"", "`velocity`, `other`, `density`"],
    );
    // Field data arrays (any type, any content) are not read.
    let xml = String::from_utf8(s.xml()).expect("ascii file").replace(
        "  <Piece",
        "  <FieldData><DataArray type=\"String\" Name=\"note\" NumberOfTuples=\"1\" \
         format=\"ascii\">72 105 &amp; <!-- c --></DataArray></FieldData>\n  <Piece",
    );
    check_samples::<u8, u8>(
        &read_vti_bytes("test.vti", xml.as_bytes()).expect("read"),
        |x| x,
        u8s,
        "with field data",
    );
}

fn read_volume_dispatches_vti() {
    let dir = tempfile::tempdir().expect("temp dir");
    let p = dir.path().join("ramp.VTI");
    std::fs::write(
        &p,
        spec::<u16>("UInt16", Enc::AppendedRawZlib { block: 40 }).xml(),
    )
    .expect("write");
    let v = read_volume(&p).expect("read_volume");
    check_geometry(&v);
    check_samples::<u16, u16>(&v, |x| x, u16s, "read_volume");
}

/// The fuzz seeds (`fuzz/make_seeds.py`, written with Python's zlib and base64: another
/// writer than this file's) read as the ramp they hold, `x + 10 y + 100 z` on 4x3x2, or are
/// refused when their name says `bad_`.
fn fuzz_seeds_read_as_written() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/vti");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .expect("fuzz/seeds/vti")
        .map(|e| e.expect("entry").path())
        .collect();
    names.sort();
    assert!(
        names.len() >= 8,
        "only {} seeds in {}",
        names.len(),
        dir.display()
    );
    for path in names {
        let name = path
            .file_name()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        let bytes = std::fs::read(&path).expect("read seed");
        let r = read_vti_bytes("test.vti", &bytes);
        if name.starts_with("bad_") {
            format_error(r);
            continue;
        }
        let v = r.unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.dims(), [4, 3, 2], "{name}");
        let offset = if name.contains("i16") { -50.0 } else { 0.0 };
        for k in 0..2 {
            for j in 0..3 {
                for i in 0..4 {
                    let want = f64::from(i + 10 * j + 100 * k) + offset;
                    assert_eq!(v.voxel(i, j, k), want, "{name} ({i}, {j}, {k})");
                }
            }
        }
    }
}

/// Files written by VTK itself (`tests/data/vti/write_with_vtk.py`, vtkXMLImageDataWriter of
/// VTK 9.7.2): the same grid and ramp as [`spec`], in every data mode, encoding and
/// compression (zlib blocks of 16 bytes), with UInt64 headers and big endian, and the converted
/// types.
fn vtk_written_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/vti");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("tests/data/vti") {
        let path = entry.expect("entry").path();
        if path.extension().is_none_or(|e| e != "vti") {
            continue;
        }
        let name = path
            .file_name()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        n += 1;
        let r = read_volume(&path);
        if name.starts_with("bad_vector") {
            let e = r.expect_err("a 3-component array");
            assert_mentions(&e.to_string(), &["`velocity`", "3 components"]);
            continue;
        }
        let v = r.unwrap_or_else(|e| panic!("{name}: {e}"));
        check_geometry(&v);
        let ty = name.split('_').next().expect("type");
        match ty {
            "UInt8" => check_samples::<u8, u8>(&v, |x| x, u8s, &name),
            "UInt16" => check_samples::<u16, u16>(&v, |x| x, u16s, &name),
            "Int16" => check_samples::<i16, i16>(&v, |x| x, i16s, &name),
            "Float32" => check_samples::<f32, f32>(&v, |x| x, f32s, &name),
            "Float64" => check_samples::<f64, f32>(&v, |x| x as f32, f32s, &name),
            "Int32" => check_samples::<i32, f32>(&v, |x| x as f32, f32s, &name),
            "Int8" => check_samples::<i8, i16>(&v, i16::from, i16s, &name),
            other => panic!("{name}: no check for type {other}"),
        }
    }
    // write_with_vtk.py writes 44.
    assert!(n >= 44, "only {n} .vti files in {}", dir.display());
}

// ---------------------------------------------------------------------------------------------
// Bad files

fn three_components_names_the_array() {
    let mut s = spec::<f32>("Float32", Enc::Ascii);
    s.name = "velocity";
    s.components = 3;
    s.text = "0.5 ".repeat(180);
    let m = format_error(read(&s));
    assert_mentions(&m, &["`velocity`", "3 components"]);
}

fn missing_data() {
    let s = spec::<u8>("UInt8", Enc::Binary);
    let m = format_error(read_vti_bytes("test.vti", &s.xml_with(b"")));
    assert_mentions(&m, &["`density`", "no data"]);
    // Appended, without the AppendedData section.
    let xml = spec::<u8>("UInt8", Enc::AppendedRaw).xml();
    let end = xml
        .windows(13)
        .position(|w| w == b"<AppendedData")
        .expect("section");
    let mut cut = xml[..end].to_vec();
    cut.extend_from_slice(b"</VTKFile>\n");
    let m = format_error(read_vti_bytes("test.vti", &cut));
    assert_mentions(&m, &["`density`", "no <AppendedData>"]);
    // Ascii with too few values.
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.text = "1 2 3".into();
    assert_mentions(
        &format_error(read(&s)),
        &["truncated", "3 values", "60 points"],
    );
    // Markup inside ascii data cuts it short.
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.text = s.text.replacen(" 9 ", " 9 <!-- a comment --> ", 1);
    assert_mentions(&format_error(read(&s)), &["truncated", "10 values"]);
    // No point data at all.
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.name = "x";
    let xml = String::from_utf8(s.xml()).expect("text");
    let start = xml.find("<PointData").expect("PointData");
    let end = xml.find("</PointData>").expect("PointData") + "</PointData>".len();
    let xml = format!("{}{}", &xml[..start], &xml[end..]);
    let m = format_error(read_vti_bytes("test.vti", xml.as_bytes()));
    assert_mentions(&m, &["no point data"]);
}

fn truncated_data() {
    for enc in [
        Enc::Binary,
        Enc::BinaryZlib { block: 16 },
        Enc::AppendedBase64,
        Enc::AppendedBase64Zlib { block: 16 },
    ] {
        let s = spec::<u16>("UInt16", enc);
        let payload = s.payload();
        for cut in [3, 8, 24] {
            let short = &payload[..payload.len() - cut];
            let m = format_error(read_vti_bytes("test.vti", &s.xml_with(short)));
            assert_mentions(&m, &["truncated", "density"]);
        }
    }
    // Raw appended data cut short: the file ends inside the samples.
    for enc in [Enc::AppendedRaw, Enc::AppendedRawZlib { block: 16 }] {
        let xml = spec::<u16>("UInt16", enc).xml();
        let tail = b"\n  </AppendedData>\n</VTKFile>\n".len();
        let short = &xml[..xml.len() - tail - 5];
        let m = format_error(read_vti_bytes("test.vti", short));
        assert_mentions(&m, &["truncated", "density"]);
        // Cut inside the samples with the closing tags kept: the tags are not read as samples.
        let s = spec::<u16>("UInt16", enc);
        let payload = s.payload();
        let m = format_error(read_vti_bytes(
            "test.vti",
            &s.xml_with(&payload[..payload.len() - 8]),
        ));
        assert_mentions(&m, &["truncated", "density"]);
    }
}

fn bad_base64() {
    let s = spec::<u8>("UInt8", Enc::Binary);
    let mut payload = s.payload();
    payload[10] = b'*';
    let m = format_error(read_vti_bytes("test.vti", &s.xml_with(&payload)));
    assert_mentions(&m, &["base64", "`*`", "character 10 "]);
}

fn compressed_block_larger_than_declared() {
    let s = spec::<u8>("UInt8", Enc::AppendedRawZlib { block: 16 });
    let (header, data) = s.binary();
    // Block 2 replaced by one that inflates to 17 bytes, its compressed size updated.
    let blocks: Vec<Vec<u8>> = s.bytes.chunks(16).map(zlib).collect();
    let mut bigger = s.bytes[16..32].to_vec();
    bigger.push(0);
    let bigger = zlib(&bigger);
    let mut header = header;
    let at = 4 * (3 + 1);
    header[at..at + 4].copy_from_slice(&(bigger.len() as u32).to_le_bytes());
    let data2 = [blocks[0].clone(), bigger, blocks[2..].concat()].concat();
    let m = format_error(read_vti_bytes(
        "test.vti",
        &s.xml_with(&[header.clone(), data2].concat()),
    ));
    assert_mentions(&m, &["block 2 of 4", "more than the 16 bytes"]);
    // A compressed size larger than the data holds.
    let mut lying = s.binary().0;
    lying[at..at + 4].copy_from_slice(&100_000u32.to_le_bytes());
    let m = format_error(read_vti_bytes(
        "test.vti",
        &s.xml_with(&[lying, data.clone()].concat()),
    ));
    assert_mentions(&m, &["truncated", "compressed blocks", "density"]);
    // Block sizes that do not add up to the samples.
    let mut wrong = s.binary().0;
    wrong[4..8].copy_from_slice(&32u32.to_le_bytes());
    let m = format_error(read_vti_bytes(
        "test.vti",
        &s.xml_with(&[wrong, data].concat()),
    ));
    assert_mentions(&m, &["compression header", "60"]);
}

fn lying_headers_allocate_nothing() {
    // A huge extent with a few bytes of data: refused before anything is allocated.
    let mut s = spec::<f32>("Float32", Enc::AppendedRawZlib { block: 16 });
    s.extent = "0 65535 0 65535 0 0".into();
    let m = format_error(read(&s));
    assert_mentions(&m, &["compression header", "density"]);
    let mut s = spec::<f32>("Float32", Enc::Binary);
    s.extent = "0 65535 0 65535 0 0".into();
    assert_mentions(&format_error(read(&s)), &["gives 240 bytes"]);
    let mut s = spec::<f32>("Float32", Enc::Ascii);
    s.extent = "0 65535 0 65535 0 0".into();
    assert_mentions(&format_error(read(&s)), &["truncated"]);
    // More voxels than volslice accepts.
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.extent = "0 99999 0 99999 0 99999".into();
    assert_mentions(&format_error(read(&s)), &["voxels"]);
}

fn bad_extent() {
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.extent = "2 6 3 -1 10 12".into();
    assert_mentions(
        &format_error(read(&s)),
        &["WholeExtent", "ends before it starts"],
    );
    s.extent = "2 6 -1 two 10 12".into();
    assert_mentions(
        &format_error(read(&s)),
        &["WholeExtent", "`two` is not an integer"],
    );
    s.extent = "2 6 -1 2 10".into();
    assert_mentions(&format_error(read(&s)), &["WholeExtent", "5 numbers"]);
    // A non-number in another attribute names it.
    let xml = String::from_utf8(spec::<u8>("UInt8", Enc::Ascii).xml())
        .expect("text")
        .replace("Spacing=\"0.5 2 1.5\"", "Spacing=\"0.5 x 1.5\"");
    let m = format_error(read_vti_bytes("test.vti", xml.as_bytes()));
    assert_mentions(&m, &["Spacing", "`x` is not a number"]);
    // A non-finite value names its own attribute (issue 37: a NaN Spacing was blamed on
    // Direction).
    for (attr, from, to) in [
        (
            "Spacing",
            "Spacing=\"0.5 2 1.5\"",
            "Spacing=\"0.5 nan 1.5\"",
        ),
        ("Origin", "Origin=\"10 20 30\"", "Origin=\"10 inf 30\""),
    ] {
        let xml = String::from_utf8(spec::<u8>("UInt8", Enc::Ascii).xml())
            .expect("text")
            .replace(from, to);
        let m = format_error(read_vti_bytes("test.vti", xml.as_bytes()));
        assert_mentions(&m, &[attr, "non-finite"]);
        assert!(!m.contains("Direction"), "{m}");
    }
}

fn unsupported_type() {
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.vtk_type = "String";
    assert_mentions(&format_error(read(&s)), &["`String`", "`density`"]);
    // An ascii value out of its type's range.
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.text = s.text.replacen("0", "300", 1);
    assert_mentions(&format_error(read(&s)), &["`300`", "out of range"]);
    // Float64 beyond f32.
    let mut s = spec::<f64>("Float64", Enc::Binary);
    s.bytes[8..16].copy_from_slice(&1e300f64.to_le_bytes());
    assert_mentions(&format_error(read(&s)), &["Float64", "f32's range"]);
    // Another compressor.
    let xml = String::from_utf8(spec::<u8>("UInt8", Enc::BinaryZlib { block: 16 }).xml())
        .expect("text")
        .replace("vtkZLibDataCompressor", "vtkLZ4DataCompressor");
    let m = format_error(read_vti_bytes("test.vti", xml.as_bytes()));
    assert_mentions(&m, &["vtkLZ4DataCompressor"]);
}

fn not_image_data() {
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.file_type = "PolyData";
    assert_mentions(&format_error(read(&s)), &["PolyData", "not ImageData"]);
    let m = format_error(read_vti_bytes("test.vti", b"NRRD0004\n"));
    assert_mentions(&m, &["not a VTK XML file"]);
    let m = format_error(read_vti_bytes("test.vti", b"<Foo/>"));
    assert_mentions(&m, &["not a VTK XML file", "<Foo>"]);
    let m = format_error(read_vti_bytes(
        "test.vti",
        b"<VTKFile type=\"ImageData\"><ImageData",
    ));
    assert_mentions(&m, &["XML"]);
}

fn sheared_direction() {
    let mut s = spec::<u8>("UInt8", Enc::Ascii);
    s.direction = Some("1 0.6 0 0 0.8 0 0 0 1".into());
    assert_mentions(
        &format_error(read(&s)),
        &[
            "Direction=\"1 0.6 0 0 0.8 0 0 0 1\"",
            "sheared",
            "not perpendicular",
        ],
    );
    s.direction = Some("2 0 0 0 1 0 0 0 1".into());
    assert_mentions(&format_error(read(&s)), &["unit"]);
}

fn several_pieces_and_cell_data() {
    let xml = String::from_utf8(spec::<u8>("UInt8", Enc::Ascii).xml()).expect("text");
    let piece_start = xml.find("  <Piece").expect("piece");
    let piece_end = xml.find("  </ImageData>").expect("end");
    let piece = &xml[piece_start..piece_end];
    let two = format!("{}{piece}{piece}{}", &xml[..piece_start], &xml[piece_end..]);
    let m = format_error(read_vti_bytes("test.vti", two.as_bytes()));
    assert_mentions(&m, &["several <Piece>s"]);
    let cells = xml
        .replace("<PointData Scalars=\"density\">", "<CellData>")
        .replacen("</PointData>", "</CellData>", 1);
    let m = format_error(read_vti_bytes("test.vti", cells.as_bytes()));
    assert_mentions(&m, &["cell data only", "`density`"]);
    let partial = xml.replacen(
        "<Piece Extent=\"2 6 -1 2 10 12\"",
        "<Piece Extent=\"2 4 -1 2 10 12\"",
        1,
    );
    let m = format_error(read_vti_bytes("test.vti", partial.as_bytes()));
    assert_mentions(&m, &["Extent", "WholeExtent"]);
}

/// Every prefix of a compressed appended file and every single-byte change to an inline one
/// gives a volume or a format error, never a panic.
fn every_prefix_and_byte_flip() {
    let xml = spec::<i16>("Int16", Enc::AppendedRawZlib { block: 16 }).xml();
    for len in 0..xml.len() {
        let _ = read_vti_bytes("test.vti", &xml[..len]);
    }
    let vtk = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/vti/UInt16_appended_raw_zlib_u64_be.vti");
    let xml = std::fs::read(vtk).expect("VTK's file");
    for len in 0..xml.len() {
        let _ = read_vti_bytes("test.vti", &xml[..len]);
    }
    let xml = spec::<i16>("Int16", Enc::BinaryZlib { block: 16 }).xml();
    for at in 0..xml.len() {
        let mut bad = xml.clone();
        bad[at] ^= 0x15;
        match read_vti_bytes("test.vti", &bad) {
            Ok(_) | Err(Error::VolumeFormat { .. }) => {}
            Err(e) => panic!("byte {at}: {e:?}"),
        }
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(every_encoding_and_native_type),
        cpu!(uint64_headers_and_big_endian),
        cpu!(converted_types),
        cpu!(no_direction_is_identity),
        cpu!(chooses_the_scalars_array),
        cpu!(read_volume_dispatches_vti),
        cpu!(fuzz_seeds_read_as_written),
        cpu!(vtk_written_files),
        cpu!(three_components_names_the_array),
        cpu!(missing_data),
        cpu!(truncated_data),
        cpu!(bad_base64),
        cpu!(compressed_block_larger_than_declared),
        cpu!(lying_headers_allocate_nothing),
        cpu!(bad_extent),
        cpu!(unsupported_type),
        cpu!(not_image_data),
        cpu!(sheared_direction),
        cpu!(several_pieces_and_cell_data),
        cpu!(every_prefix_and_byte_flip),
    ]
}
