//! The header: its lines and fields, and the data layout they describe.

use super::*;

/// The fields volslice uses, as written in the header.
#[derive(Default)]
pub(super) struct Header {
    pub(super) dimension: Option<String>,
    pub(super) type_: Option<String>,
    pub(super) sizes: Option<String>,
    pub(super) encoding: Option<String>,
    pub(super) endian: Option<String>,
    pub(super) spacings: Option<String>,
    pub(super) space_directions: Option<String>,
    pub(super) space: Option<String>,
    pub(super) space_origin: Option<String>,
    pub(super) data_file: Option<String>,
    pub(super) byte_skip: Option<String>,
    pub(super) line_skip: Option<String>,
    pub(super) ended_by_blank_line: bool,
    /// The `key:=value` pairs, in order (3D Slicer's segmentation keys among them).
    pub(super) key_values: Vec<(String, String)>,
}

/// Reads the magic line and the fields up to the blank line (or the end of a detached header).
/// Returns the header and the number of bytes it took, blank line included.
pub(super) fn read_header(path: &Path, reader: &mut impl BufRead) -> Result<(Header, u64)> {
    let mut consumed = 0u64;
    let mut line_no = 0usize;
    let mut header = Header::default();
    let mut buf = Vec::new();
    loop {
        buf.clear();
        // The magic line is short: a binary file does not get read as one long line.
        let limit = if line_no == 0 {
            64
        } else {
            MAX_HEADER_BYTES - consumed + 1
        };
        let n = reader
            .by_ref()
            .take(limit)
            .read_until(b'\n', &mut buf)
            .map_err(|e| Error::io(path, e))? as u64;
        consumed += n;
        if consumed > MAX_HEADER_BYTES {
            return Err(format_err(
                path,
                format!(
                    "no end of the header within its first {MAX_HEADER_BYTES} bytes; \
                     is this a NRRD file?"
                ),
            ));
        }
        if n == 0 {
            // End of file: fine for a detached header, checked by the caller.
            if line_no == 0 {
                return Err(format_err(path, "the file is empty, not NRRD"));
            }
            return Ok((header, consumed));
        }
        line_no += 1;
        let text = String::from_utf8_lossy(&buf);
        let line = text.trim_end_matches(['\n', '\r']);
        if line_no == 1 {
            check_magic(path, line)?;
            continue;
        }
        if line.is_empty() {
            header.ended_by_blank_line = true;
            return Ok((header, consumed));
        }
        parse_line(path, line_no, line, &mut header)?;
        if header
            .data_file
            .as_deref()
            .is_some_and(|f| f.starts_with("LIST"))
        {
            // The remaining lines name data files; refused by the caller.
            return Ok((header, consumed));
        }
    }
}

pub(super) fn check_magic(path: &Path, line: &str) -> Result<()> {
    let version = line
        .strip_prefix("NRRD")
        .filter(|v| v.len() == 4 && v.bytes().all(|b| b.is_ascii_digit()))
        .and_then(|v| v.parse::<u32>().ok());
    match version {
        Some(1..=5) => Ok(()),
        Some(v) => Err(format_err(
            path,
            format!(
                "NRRD format version {v} (magic `{line}`): volslice reads NRRD0001 to NRRD0005"
            ),
        )),
        None => {
            let shown: String = line.chars().take(16).collect();
            Err(format_err(
                path,
                format!(
                    "not a NRRD file: the first line should be the magic NRRD0001..NRRD0005, \
                     not `{shown}`"
                ),
            ))
        }
    }
}

pub(super) fn parse_line(
    path: &Path,
    line_no: usize,
    line: &str,
    header: &mut Header,
) -> Result<()> {
    if line.starts_with('#') {
        return Ok(());
    }
    let field = line.find(": ");
    let key_value = line.find(":=");
    let (name, value) = match (field, key_value) {
        (_, Some(kv)) if field.is_none_or(|f| kv < f) => {
            header
                .key_values
                .push((line[..kv].to_string(), line[kv + 2..].to_string()));
            return Ok(());
        }
        (Some(f), _) => (&line[..f], line[f + 2..].trim()),
        _ => match line.strip_suffix(':') {
            // A field with an empty value.
            Some(name) => (name, ""),
            None => {
                return Err(format_err(
                    path,
                    format!(
                        "header line {line_no} `{line}` is neither `field: value`, \
                         `key:=value` nor a `#` comment"
                    ),
                ))
            }
        },
    };
    let name = name.trim().to_lowercase();
    let slot = match name.as_str() {
        "dimension" => &mut header.dimension,
        "type" => &mut header.type_,
        "sizes" => &mut header.sizes,
        "encoding" => &mut header.encoding,
        "endian" => &mut header.endian,
        "spacings" => &mut header.spacings,
        "space directions" => &mut header.space_directions,
        "space" => &mut header.space,
        "space origin" => &mut header.space_origin,
        "data file" | "datafile" => &mut header.data_file,
        "byte skip" | "byteskip" => &mut header.byte_skip,
        "line skip" | "lineskip" => &mut header.line_skip,
        // Fields that do not change where the samples are or how far apart they lie
        // (kinds, centers, content, min, max, ...).
        _ => return Ok(()),
    };
    if slot.is_some() {
        return Err(format_err(
            path,
            format!("header line {line_no}: field `{name}` appears twice"),
        ));
    }
    *slot = Some(value.to_string());
    Ok(())
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Encoding {
    Raw,
    Gzip,
}

/// Where the samples are and what they look like, checked.
pub(super) struct Layout {
    pub(super) dims: [u32; 3],
    pub(super) spacing: [f64; 3],
    pub(super) orientation: Option<Orientation>,
    pub(super) scalar_type: ScalarType,
    pub(super) endian: Endian,
    pub(super) encoding: Encoding,
    /// `None` is `byte skip: -1`: the samples end the (raw) file.
    pub(super) byte_skip: Option<u64>,
    pub(super) line_skip: u64,
}

pub(super) fn required<'a>(path: &Path, value: &'a Option<String>, name: &str) -> Result<&'a str> {
    value.as_deref().ok_or_else(|| {
        format_err(
            path,
            format!("the header lacks the required field `{name}`"),
        )
    })
}

impl Layout {
    pub(super) fn from_header(path: &Path, h: &Header) -> Result<Layout> {
        let dimension_text = required(path, &h.dimension, "dimension")?;
        let dimension: usize = dimension_text.parse().map_err(|_| {
            format_err(
                path,
                format!("`dimension: {dimension_text}` is not a positive integer"),
            )
        })?;
        let sizes_text = required(path, &h.sizes, "sizes")?;
        let sizes: Vec<u64> = sizes_text
            .split_whitespace()
            .map(|s| {
                s.parse::<u64>().map_err(|_| {
                    format_err(
                        path,
                        format!("`sizes: {sizes_text}`: `{s}` is not a non-negative integer"),
                    )
                })
            })
            .collect::<Result<_>>()?;
        if sizes.len() != dimension {
            return Err(format_err(
                path,
                format!(
                    "`sizes: {sizes_text}` has {} entries but `dimension` is {dimension}",
                    sizes.len()
                ),
            ));
        }
        // Index of the first spatial axis: a 4-D file is accepted when its first axis is a
        // single component (what some tools write for scalar data).
        let first = match dimension {
            3 => 0,
            4 if sizes[0] == 1 => 1,
            4 => {
                return Err(format_err(
                    path,
                    format!(
                        "4-D data (sizes {sizes_text}): volslice reads one scalar 3-D volume, \
                         and a 4-D file only when its first axis has size 1"
                    ),
                ))
            }
            0..=2 => {
                return Err(format_err(
                    path,
                    format!(
                        "{dimension}-D data (dimension: {dimension}): volslice needs a 3-D volume"
                    ),
                ))
            }
            _ => {
                return Err(format_err(
                    path,
                    format!(
                        "{dimension}-D data: volslice reads 3-D volumes (and 4-D ones with a \
                         first axis of size 1)"
                    ),
                ))
            }
        };
        let mut dims = [0u32; 3];
        for (d, &s) in dims.iter_mut().zip(&sizes[first..]) {
            *d = u32::try_from(s).map_err(|_| {
                format_err(
                    path,
                    format!("`sizes: {sizes_text}`: {s} voxels along one axis is absurd"),
                )
            })?;
        }

        let type_text = required(path, &h.type_, "type")?;
        let scalar_type = parse_type(path, type_text)?;

        let encoding_text = required(path, &h.encoding, "encoding")?;
        let encoding = match encoding_text.to_lowercase().as_str() {
            "raw" => Encoding::Raw,
            "gzip" | "gz" => Encoding::Gzip,
            other => {
                return Err(format_err(
                    path,
                    format!("encoding `{other}` is not supported: volslice reads `raw` and `gzip`"),
                ))
            }
        };

        let endian = match h.endian.as_deref().map(str::to_lowercase).as_deref() {
            Some("little") => Endian::Little,
            Some("big") => Endian::Big,
            Some(other) => {
                return Err(format_err(
                    path,
                    format!("`endian: {other}` is neither `little` nor `big`"),
                ))
            }
            None if scalar_type.size() == 1 => Endian::Little,
            None => {
                return Err(format_err(
                    path,
                    format!(
                        "the header lacks the required field `endian` (needed for {}-byte \
                         samples of type `{type_text}`)",
                        scalar_type.size()
                    ),
                ))
            }
        };

        let spacing = spacing(path, h, dimension, first)?;
        let orientation = orientation(path, h, first)?;

        let byte_skip =
            match h.byte_skip.as_deref() {
                None => Some(0),
                Some("-1") if encoding == Encoding::Raw => None,
                Some("-1") => return Err(format_err(
                    path,
                    "`byte skip: -1` (samples at the end of the file) works only with raw encoding",
                )),
                Some(text) => Some(text.parse::<u64>().map_err(|_| {
                    format_err(
                        path,
                        format!("`byte skip: {text}` is neither -1 nor a non-negative integer"),
                    )
                })?),
            };
        let line_skip = match h.line_skip.as_deref() {
            None => 0,
            Some(text) => text.parse::<u64>().map_err(|_| {
                format_err(
                    path,
                    format!("`line skip: {text}` is not a non-negative integer"),
                )
            })?,
        };

        Ok(Layout {
            dims,
            spacing,
            orientation,
            scalar_type,
            endian,
            encoding,
            byte_skip,
            line_skip,
        })
    }
}

pub(super) fn parse_type(path: &Path, text: &str) -> Result<ScalarType> {
    let normalized = text.split_whitespace().collect::<Vec<_>>().join(" ");
    Ok(match normalized.to_lowercase().as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" | "u8" => ScalarType::U8,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" | "u16" => {
            ScalarType::U16
        }
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t"
        | "i16" => ScalarType::I16,
        "float" | "f32" => ScalarType::F32,
        _ => {
            return Err(format_err(
                path,
                format!(
                    "sample type `{text}` is not supported: volslice reads unsigned char (uint8), \
                     unsigned short (uint16), short (int16) and float"
                ),
            ))
        }
    })
}
