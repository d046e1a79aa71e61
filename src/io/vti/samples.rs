//! The samples: VTK types, and decoding an array (ascii, base64 or appended raw, zlib blocks)
//! into the volume's vector.

use super::*;

/// A VTK sample type.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum VtkType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl VtkType {
    pub(super) fn parse(name: &str) -> Option<VtkType> {
        Some(match name {
            "Int8" | "Char" => VtkType::I8,
            "UInt8" | "UnsignedChar" => VtkType::U8,
            "Int16" => VtkType::I16,
            "UInt16" => VtkType::U16,
            "Int32" => VtkType::I32,
            "UInt32" => VtkType::U32,
            "Int64" => VtkType::I64,
            "UInt64" => VtkType::U64,
            "Float32" => VtkType::F32,
            "Float64" => VtkType::F64,
            _ => return None,
        })
    }

    pub(super) fn size(self) -> u64 {
        match self {
            VtkType::I8 | VtkType::U8 => 1,
            VtkType::I16 | VtkType::U16 => 2,
            VtkType::I32 | VtkType::U32 | VtkType::F32 => 4,
            VtkType::I64 | VtkType::U64 | VtkType::F64 => 8,
        }
    }
}

/// The type of `array`'s samples, or the error of one volslice does not read.
pub(super) fn vtk_type(path: &Path, array: &Array<'_>) -> Result<VtkType> {
    VtkType::parse(&array.type_name).ok_or_else(|| {
        format_err(
            path,
            format!(
                "point array `{}` has type `{}`, which volslice does not read (UInt8, UInt16, \
                 Int16, Float32; Int8, Int32, UInt32, Int64, UInt64 and Float64 converted)",
                array.name, array.type_name
            ),
        )
    })
}

/// The samples of `array`, `n` of them.
pub(super) fn decode_array(
    path: &Path,
    bytes: &[u8],
    file: &FileAttrs,
    appended: Option<&Appended>,
    array: &Array<'_>,
    n: u64,
) -> Result<ScalarData> {
    let name = &array.name;
    let ty = vtk_type(path, array)?;
    if let Some(t) = array.tuples.filter(|&t| t != n) {
        return Err(format_err(
            path,
            format!("point array `{name}` has NumberOfTuples {t}, but the extent has {n} points"),
        ));
    }
    let no_data = || format_err(path, format!("point array `{name}` holds no data"));
    let what = format!("data of array `{name}`");
    let data = match array.format {
        Format::Ascii => read_ascii(path, array.text.ok_or_else(no_data)?, ty, n, name)?,
        Format::Binary => {
            let text = array.text.ok_or_else(no_data)?;
            if text.iter().all(u8::is_ascii_whitespace) {
                return Err(no_data());
            }
            let source = Base64::new(text);
            let available = source.max_len();
            read_binary(path, source, available, file, ty, n, name, &what)?
        }
        Format::Appended => {
            let appended = appended.ok_or_else(|| {
                format_err(
                    path,
                    format!(
                        "point array `{name}` is in appended data, but the file has no \
                         <AppendedData> section holding it"
                    ),
                )
            })?;
            let offset = array.offset.ok_or_else(|| {
                format_err(
                    path,
                    format!("point array `{name}` is appended but has no `offset` attribute"),
                )
            })?;
            let data = &bytes[appended.start..];
            // Base64 text ends at the next markup; raw bytes may hold any byte, so they end at
            // the last `</AppendedData>` (or the end of a file cut short).
            let end = if appended.base64 {
                data.iter().position(|&b| b == b'<')
            } else {
                const END: &[u8] = b"</AppendedData";
                data.windows(END.len()).rposition(|w| w == END)
            };
            let data = &data[..end.unwrap_or(data.len())];
            let at = usize::try_from(offset)
                .ok()
                .filter(|&o| o <= data.len())
                .ok_or_else(|| {
                    format_err(
                        path,
                        format!(
                            "point array `{name}` starts at offset {offset}, past the end of the \
                             appended data ({} bytes): the file is truncated",
                            data.len()
                        ),
                    )
                })?;
            let data = &data[at..];
            if appended.base64 {
                let source = Base64::new(data);
                let available = source.max_len();
                read_binary(path, source, available, file, ty, n, name, &what)?
            } else {
                read_binary(path, data, data.len() as u64, file, ty, n, name, &what)?
            }
        }
    };
    Ok(data)
}

/// Binary samples (raw or base64-decoded) from `source`, which holds at most `available`
/// bytes: a header, then the data, compressed or not.
#[expect(
    clippy::too_many_arguments,
    reason = "one private step of decode_array"
)]
pub(super) fn read_binary(
    path: &Path,
    mut source: impl Read,
    available: u64,
    file: &FileAttrs,
    ty: VtkType,
    n: u64,
    name: &str,
    what: &str,
) -> Result<ScalarData> {
    let hs = file.header_size as u64;
    let expected = n * ty.size();
    let truncated = |needed: u128| {
        format_err(
            path,
            format!(
                "truncated: point array `{name}` needs at least {needed} bytes of header and \
                 data, but its data holds at most {available}"
            ),
        )
    };
    let word = |source: &mut dyn Read| -> Result<u64> {
        let mut b = [0u8; 8];
        let b = &mut b[..file.header_size];
        source
            .read_exact(b)
            .map_err(|e| stream_err(path, what, e))?;
        if file.endian == Endian::Big {
            b.reverse();
        }
        Ok(b.iter()
            .rev()
            .fold(0u64, |acc, &x| (acc << 8) | u64::from(x)))
    };
    let compressed = match &file.compressor {
        Compressor::None => false,
        Compressor::Zlib => true,
        Compressor::Other(c) => {
            return Err(format_err(
                path,
                format!(
                    "the file's data is compressed with `{c}`; volslice reads uncompressed data \
                     and vtkZLibDataCompressor (save with zlib compression or none)"
                ),
            ))
        }
    };
    if !compressed {
        if available < hs {
            return Err(truncated(u128::from(hs + expected)));
        }
        let count = word(&mut source)?;
        if count != expected {
            return Err(format_err(
                path,
                format!(
                    "the header of point array `{name}` gives {count} bytes of data, but {n} \
                     samples of {} take {expected}",
                    type_label(ty)
                ),
            ));
        }
        if available - hs < expected {
            return Err(truncated(u128::from(hs + expected)));
        }
        return read_typed(
            path,
            source.take(expected),
            n,
            ty,
            file.endian,
            what,
            Trailing::Ignore,
            name,
        );
    }

    if available < 3 * hs {
        return Err(truncated(u128::from(3 * hs)));
    }
    let blocks = word(&mut source)?;
    let block_size = word(&mut source)?;
    let last_size = word(&mut source)?;
    let header_err = |why: String| {
        format_err(
            path,
            format!("the compression header of point array `{name}` {why}"),
        )
    };
    if blocks == 0 {
        return Err(header_err(format!(
            "declares no blocks, but {n} samples take {expected} bytes"
        )));
    }
    if last_size > block_size {
        return Err(header_err(format!(
            "declares a last block of {last_size} bytes, larger than its block size {block_size}"
        )));
    }
    // A last block of size 0 is a full one.
    let last = if last_size == 0 {
        block_size
    } else {
        last_size
    };
    let total = u128::from(block_size) * u128::from(blocks - 1) + u128::from(last);
    if total != u128::from(expected) {
        return Err(header_err(format!(
            "describes {total} bytes ({blocks} blocks of {block_size}, the last {last}), but \
             {n} samples of {} take {expected}",
            type_label(ty)
        )));
    }
    let header_len = u128::from(hs) * (3 + u128::from(blocks));
    if header_len > u128::from(available) {
        return Err(truncated(header_len));
    }
    // At most available / hs words: bounded by the data itself.
    let mut sizes = Vec::new();
    for _ in 0..blocks {
        sizes.push(word(&mut source)?);
    }
    let compressed_len: u128 = sizes.iter().map(|&s| u128::from(s)).sum();
    if header_len + compressed_len > u128::from(available) {
        return Err(format_err(
            path,
            format!(
                "truncated: the {blocks} compressed blocks of point array `{name}` take \
                 {compressed_len} bytes by its header, but only {} remain in its data",
                u128::from(available) - header_len
            ),
        ));
    }
    let reader = Blocks {
        source,
        sizes,
        block_size,
        last,
        next: 0,
        compressed: Vec::new(),
        block: Vec::new(),
        pos: 0,
    };
    read_typed(
        path,
        reader,
        n,
        ty,
        file.endian,
        &format!("zlib {what}"),
        Trailing::Refuse,
        name,
    )
}

pub(super) fn type_label(ty: VtkType) -> &'static str {
    match ty {
        VtkType::I8 => "Int8",
        VtkType::U8 => "UInt8",
        VtkType::I16 => "Int16",
        VtkType::U16 => "UInt16",
        VtkType::I32 => "Int32",
        VtkType::U32 => "UInt32",
        VtkType::I64 => "Int64",
        VtkType::U64 => "UInt64",
        VtkType::F32 => "Float32",
        VtkType::F64 => "Float64",
    }
}

/// `n` samples of `ty` from a byte stream, kept or converted (see [`read_vti`]).
#[expect(
    clippy::too_many_arguments,
    reason = "read_stream_samples' arguments and the array's name"
)]
pub(super) fn read_typed(
    path: &Path,
    reader: impl Read,
    n: u64,
    ty: VtkType,
    endian: Endian,
    what: &str,
    trailing: Trailing,
    name: &str,
) -> Result<ScalarData> {
    pub(super) fn to_f32<S: Sample>(s: S) -> f32 {
        s.to_f64() as f32
    }
    let kept = match ty {
        VtkType::U8 => Some(ScalarType::U8),
        VtkType::U16 => Some(ScalarType::U16),
        VtkType::I16 => Some(ScalarType::I16),
        VtkType::F32 => Some(ScalarType::F32),
        _ => None,
    };
    if let Some(t) = kept {
        return read_stream_scalars(path, reader, n, t, endian, what, trailing);
    }
    let f32s = match ty {
        VtkType::I8 => {
            return Ok(ScalarData::I16(read_stream_samples(
                path,
                reader,
                n,
                endian,
                what,
                trailing,
                |v: i8| i16::from(v),
            )?))
        }
        VtkType::I32 => {
            read_stream_samples(path, reader, n, endian, what, trailing, to_f32::<i32>)?
        }
        VtkType::U32 => {
            read_stream_samples(path, reader, n, endian, what, trailing, to_f32::<u32>)?
        }
        VtkType::I64 => {
            read_stream_samples(path, reader, n, endian, what, trailing, to_f32::<i64>)?
        }
        VtkType::U64 => {
            read_stream_samples(path, reader, n, endian, what, trailing, to_f32::<u64>)?
        }
        _ => {
            let v = read_stream_samples(path, reader, n, endian, what, trailing, to_f32::<f64>)?;
            check_f32_range(path, &v, name)?;
            v
        }
    };
    Ok(ScalarData::F32(f32s))
}

/// Float64 values beyond f32's range became infinite: refused (NaNs are left to
/// `Volume::new`, which refuses them with its own message).
pub(super) fn check_f32_range(path: &Path, v: &[f32], name: &str) -> Result<()> {
    if let Some(i) = v.iter().position(|x| x.is_infinite()) {
        return Err(format_err(
            path,
            format!(
                "point array `{name}` (Float64) holds a value beyond f32's range (±{:e}) at \
                 sample {i}; volslice stores Float64 data as f32",
                f32::MAX
            ),
        ));
    }
    Ok(())
}

/// `n` samples written as text, whitespace-separated.
pub(super) fn read_ascii(
    path: &Path,
    text: &[u8],
    ty: VtkType,
    n: u64,
    name: &str,
) -> Result<ScalarData> {
    let text = std::str::from_utf8(text).map_err(|_| {
        format_err(
            path,
            format!("ascii point array `{name}` holds bytes that are not text"),
        )
    })?;
    let label = type_label(ty);
    let bad = |word: &str, why: &str| {
        format_err(
            path,
            format!("ascii point array `{name}` ({label}): `{word}` {why}"),
        )
    };
    pub(super) fn int<T: TryFrom<i128>>(word: &str) -> std::result::Result<T, &'static str> {
        let v: i128 = word.parse().map_err(|_| "is not an integer")?;
        T::try_from(v).map_err(|_| "is out of range")
    }
    let float = |word: &str| -> std::result::Result<f64, &'static str> {
        word.parse::<f64>().map_err(|_| "is not a number")
    };
    let words = text.split_ascii_whitespace();
    let data = match ty {
        VtkType::U8 => ScalarData::U8(collect(path, words, n, name, |w| {
            int::<u8>(w).map_err(|why| bad(w, why))
        })?),
        VtkType::U16 => ScalarData::U16(collect(path, words, n, name, |w| {
            int::<u16>(w).map_err(|why| bad(w, why))
        })?),
        VtkType::I16 => ScalarData::I16(collect(path, words, n, name, |w| {
            int::<i16>(w).map_err(|why| bad(w, why))
        })?),
        VtkType::I8 => ScalarData::I16(collect(path, words, n, name, |w| {
            int::<i8>(w).map(i16::from).map_err(|why| bad(w, why))
        })?),
        VtkType::I32 | VtkType::U32 | VtkType::I64 | VtkType::U64 => {
            ScalarData::F32(collect(path, words, n, name, |w| {
                let v = match ty {
                    VtkType::I32 => int::<i32>(w).map(f64::from),
                    VtkType::U32 => int::<u32>(w).map(f64::from),
                    VtkType::I64 => int::<i64>(w).map(|v| v as f64),
                    _ => int::<u64>(w).map(|v| v as f64),
                };
                v.map(|v| v as f32).map_err(|why| bad(w, why))
            })?)
        }
        VtkType::F32 | VtkType::F64 => ScalarData::F32(collect(path, words, n, name, |w| {
            let v = float(w).map_err(|why| bad(w, why))?;
            let f = v as f32;
            if v.is_finite() && !f.is_finite() {
                return Err(bad(w, "is beyond f32's range"));
            }
            Ok(f)
        })?),
    };
    Ok(data)
}

/// Exactly `n` values from `words`; the vector grows with the text, not with `n`.
pub(super) fn collect<'w, T>(
    path: &Path,
    words: impl Iterator<Item = &'w str>,
    n: u64,
    name: &str,
    parse: impl Fn(&str) -> Result<T>,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    for w in words {
        if out.len() as u64 == n {
            return Err(format_err(
                path,
                format!(
                    "ascii point array `{name}` holds more than the {n} values the extent has \
                     points"
                ),
            ));
        }
        out.push(parse(w)?);
    }
    if (out.len() as u64) < n {
        return Err(format_err(
            path,
            format!(
                "truncated: ascii point array `{name}` holds {} values, but the extent has {n} \
                 points",
                out.len()
            ),
        ));
    }
    Ok(out)
}
