//! The XML: one pass over the document, collecting the file's, the grid's and the arrays'
//! attributes, stopping at the appended data.

use super::*;

/// What the XML says, collected in one pass.
pub(super) struct Doc<'a> {
    pub(super) file: Option<FileAttrs>,
    pub(super) grid: Option<Grid>,
    pub(super) pieces: usize,
    /// The `Scalars` attribute of `<PointData>`.
    pub(super) scalars: Option<String>,
    pub(super) point_arrays: Vec<Array<'a>>,
    pub(super) cell_arrays: Vec<String>,
    pub(super) appended: Option<Appended>,
}

/// The `<VTKFile>` attributes that say how binary data is laid out.
pub(super) struct FileAttrs {
    pub(super) endian: Endian,
    /// Bytes of each header word: 4 (`UInt32`) or 8 (`UInt64`).
    pub(super) header_size: usize,
    pub(super) compressor: Compressor,
}

pub(super) enum Compressor {
    None,
    Zlib,
    /// Named in messages when an array needs it.
    Other(String),
}

pub(super) struct Grid {
    pub(super) extent: [i64; 6],
    pub(super) origin: [f64; 3],
    pub(super) spacing: [f64; 3],
    /// Row-major.
    pub(super) direction: [f64; 9],
}

impl Grid {
    pub(super) fn dims(&self, path: &Path) -> Result<[u32; 3]> {
        let e = self.extent;
        let mut dims = [0u32; 3];
        for (a, d) in dims.iter_mut().enumerate() {
            let (lo, hi) = (e[2 * a], e[2 * a + 1]);
            let axis = ["x", "y", "z"][a];
            if hi < lo {
                return Err(format_err(
                    path,
                    format!(
                        "WholeExtent {} {} {} {} {} {}: the {axis} range {lo}..{hi} ends before \
                         it starts (an empty grid)",
                        e[0], e[1], e[2], e[3], e[4], e[5]
                    ),
                ));
            }
            let n = i128::from(hi) - i128::from(lo) + 1;
            *d = u32::try_from(n).map_err(|_| {
                format_err(
                    path,
                    format!(
                        "WholeExtent {} {} {} {} {} {}: {n} points along {axis} is absurd",
                        e[0], e[1], e[2], e[3], e[4], e[5]
                    ),
                )
            })?;
        }
        Ok(dims)
    }

    /// Direction's columns as the voxel axes, and the grid's first point as voxel (0, 0, 0).
    pub(super) fn orientation(&self) -> Result<Orientation> {
        let d = self.direction;
        let cols = [0, 1, 2].map(|c| [d[c], d[3 + c], d[6 + c]]);
        let start = [0, 1, 2].map(|a| self.extent[2 * a] as f64 * self.spacing[a]);
        let origin = [0, 1, 2]
            .map(|r| self.origin[r] + (0..3).map(|c| d[3 * r + c] * start[c]).sum::<f64>());
        Orientation::from_ras(cols, origin)
    }
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Format {
    Ascii,
    Binary,
    Appended,
}

/// A `DataArray` as written: its attributes and, inline, its text.
pub(super) struct Array<'a> {
    pub(super) name: String,
    pub(super) type_name: String,
    pub(super) components: u64,
    pub(super) tuples: Option<u64>,
    pub(super) format: Format,
    pub(super) offset: Option<u64>,
    /// The text between `<DataArray ...>` and `</DataArray>` (none for `<DataArray .../>`).
    pub(super) text: Option<&'a [u8]>,
}

/// The `<AppendedData>` section: its encoding and where its data begins (after the `_`).
pub(super) struct Appended {
    pub(super) base64: bool,
    pub(super) start: usize,
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Section {
    Outside,
    Point,
    Cell,
    /// `FieldData` and anything else holding arrays volslice does not read.
    Other,
}

pub(super) fn parse<'a>(path: &Path, bytes: &'a [u8]) -> Result<Doc<'a>> {
    let mut reader = quick_xml::Reader::from_reader(bytes);
    let mut doc = Doc {
        file: None,
        grid: None,
        pieces: 0,
        scalars: None,
        point_arrays: Vec::new(),
        cell_arrays: Vec::new(),
        appended: None,
    };
    let mut section = Section::Outside;
    let xml_err = |reader: &quick_xml::Reader<&[u8]>, e: quick_xml::Error| {
        format_err(
            path,
            format!(
                "not well-formed XML near byte {}: {e}",
                reader.error_position()
            ),
        )
    };
    loop {
        let event = reader.read_event().map_err(|e| xml_err(&reader, e))?;
        let (e, has_content) = match event {
            Event::Start(e) => (e, true),
            Event::Empty(e) => (e, false),
            Event::End(e) => {
                if matches!(
                    e.local_name().as_ref(),
                    b"PointData" | b"CellData" | b"FieldData"
                ) {
                    section = Section::Outside;
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let tag = e.local_name().as_ref().to_vec();
        if doc.file.is_none() {
            if tag != b"VTKFile" {
                return Err(format_err(
                    path,
                    format!(
                        "not a VTK XML file: the first element is <{}>, not <VTKFile>",
                        String::from_utf8_lossy(&tag)
                    ),
                ));
            }
            doc.file = Some(file_attrs(path, &e)?);
            continue;
        }
        match tag.as_slice() {
            b"ImageData" => {
                if doc.grid.is_some() {
                    return Err(format_err(path, "the file has two <ImageData> elements"));
                }
                doc.grid = Some(grid(path, &e)?);
            }
            b"Piece" => {
                doc.pieces += 1;
                if doc.pieces > 1 {
                    return Err(format_err(
                        path,
                        "the image data is split into several <Piece>s; volslice reads a file \
                         holding its whole extent in one piece (in ParaView, apply Merge Blocks \
                         or save from one process)",
                    ));
                }
                if let (Some(grid), Some(text)) = (&doc.grid, attr(path, &e, "Extent")?) {
                    let extent: [i64; 6] = numbers(path, "Piece", "Extent", &text)?;
                    if extent != grid.extent {
                        let [a, b, c, d, e, f] = grid.extent;
                        return Err(format_err(
                            path,
                            format!(
                                "the piece's Extent `{}` is not the WholeExtent `{a} {b} {c} {d} \
                                 {e} {f}`; volslice reads a file holding its whole extent in one \
                                 piece",
                                text.trim()
                            ),
                        ));
                    }
                }
            }
            b"PointData" => {
                section = if has_content {
                    Section::Point
                } else {
                    Section::Outside
                };
                doc.scalars = attr(path, &e, "Scalars")?;
            }
            b"CellData" => section = section_if(has_content, Section::Cell),
            b"FieldData" => section = section_if(has_content, Section::Other),
            b"DataArray" if section != Section::Point => {
                // Cell and field arrays are only named (in a refusal of cell data): their
                // attributes and content are not read.
                if section == Section::Cell {
                    let name = attr(path, &e, "Name")?;
                    doc.cell_arrays
                        .push(name.unwrap_or_else(|| "(unnamed)".into()));
                }
                if has_content {
                    reader
                        .read_to_end(e.name())
                        .map_err(|e| xml_err(&reader, e))?;
                }
            }
            b"DataArray" => {
                let start = reader.buffer_position() as usize;
                let text = if has_content {
                    let end = bytes[start..]
                        .iter()
                        .position(|&b| b == b'<')
                        .map_or(bytes.len(), |i| start + i);
                    Some(&bytes[start..end])
                } else {
                    None
                };
                let array = data_array(path, &e, text)?;
                if has_content {
                    // The data is the text before any markup; what follows it (VTK writes
                    // `<InformationKey>` elements there, with a vector's norm range) is
                    // skipped. Markup inside ascii data cuts it short, and the count of values
                    // says so.
                    reader
                        .read_to_end(e.name())
                        .map_err(|e| xml_err(&reader, e))?;
                }
                doc.point_arrays.push(array);
            }
            b"AppendedData" => {
                let encoding = attr(path, &e, "encoding")?.unwrap_or_else(|| "raw".into());
                let base64 = match encoding.as_str() {
                    "raw" => false,
                    "base64" => true,
                    other => {
                        return Err(format_err(
                            path,
                            format!(
                                "<AppendedData encoding=\"{other}\">: volslice reads `raw` and \
                                 `base64`"
                            ),
                        ))
                    }
                };
                if has_content {
                    let mut start = reader.buffer_position() as usize;
                    while bytes.get(start).is_some_and(u8::is_ascii_whitespace) {
                        start += 1;
                    }
                    if bytes.get(start) != Some(&b'_') {
                        return Err(format_err(
                            path,
                            "<AppendedData> does not begin with the `_` that marks the start of \
                             its data",
                        ));
                    }
                    doc.appended = Some(Appended {
                        base64,
                        start: start + 1,
                    });
                }
                // What follows is the appended data, not XML (raw bytes), and the end of the
                // file.
                break;
            }
            _ => {}
        }
    }
    Ok(doc)
}

pub(super) fn section_if(has_content: bool, section: Section) -> Section {
    if has_content {
        section
    } else {
        Section::Outside
    }
}

/// An attribute's value, entities resolved; `None` when absent.
pub(super) fn attr(path: &Path, e: &BytesStart<'_>, name: &str) -> Result<Option<String>> {
    let tag = String::from_utf8_lossy(e.local_name().as_ref()).into_owned();
    for a in e.attributes() {
        let a =
            a.map_err(|err| format_err(path, format!("<{tag}> has a malformed attribute: {err}")))?;
        if a.key.local_name().as_ref() == name.as_bytes() {
            let value = a.normalized_value(XmlVersion::Implicit1_0).map_err(|err| {
                format_err(path, format!("<{tag} {name}=...> cannot be read: {err}"))
            })?;
            return Ok(Some(value.into_owned()));
        }
    }
    Ok(None)
}

/// `N` whitespace-separated numbers from attribute `name` of element `tag`.
pub(super) fn numbers<T: std::str::FromStr + Copy + Default, const N: usize>(
    path: &Path,
    tag: &str,
    name: &str,
    text: &str,
) -> Result<[T; N]> {
    let mut out = [T::default(); N];
    let mut count = 0;
    for word in text.split_ascii_whitespace() {
        if count < N {
            out[count] = word.parse().map_err(|_| {
                format_err(
                    path,
                    format!(
                        "<{tag} {name}=\"{}\">: `{word}` is not {}",
                        text.trim(),
                        if std::any::type_name::<T>().starts_with('i') {
                            "an integer"
                        } else {
                            "a number"
                        }
                    ),
                )
            })?;
        }
        count += 1;
    }
    if count != N {
        return Err(format_err(
            path,
            format!(
                "<{tag} {name}=\"{}\"> has {count} numbers; it needs {N}",
                text.trim()
            ),
        ));
    }
    Ok(out)
}

pub(super) fn file_attrs(path: &Path, e: &BytesStart<'_>) -> Result<FileAttrs> {
    let kind = attr(path, e, "type")?.unwrap_or_default();
    if kind != "ImageData" {
        return Err(format_err(
            path,
            format!(
                "<VTKFile type=\"{kind}\">: not ImageData; volslice reads VTK image data \
                 (.vti), a regular grid"
            ),
        ));
    }
    if let Some(version) = attr(path, e, "version")? {
        let major = version
            .split('.')
            .next()
            .and_then(|m| m.parse::<u32>().ok());
        let known = matches!(major, Some(0..=2))
            && version.split('.').count() <= 2
            && version.split('.').all(|p| p.parse::<u32>().is_ok());
        if !known {
            return Err(format_err(
                path,
                format!("VTK XML version `{version}`: volslice reads versions 0.1, 1.0 and 2.x"),
            ));
        }
    }
    let endian = match attr(path, e, "byte_order")?.as_deref() {
        None | Some("LittleEndian") => Endian::Little,
        Some("BigEndian") => Endian::Big,
        Some(other) => {
            return Err(format_err(
                path,
                format!("byte_order `{other}` is neither `LittleEndian` nor `BigEndian`"),
            ))
        }
    };
    let header_size = match attr(path, e, "header_type")?.as_deref() {
        None | Some("UInt32") => 4,
        Some("UInt64") => 8,
        Some(other) => {
            return Err(format_err(
                path,
                format!("header_type `{other}` is neither `UInt32` nor `UInt64`"),
            ))
        }
    };
    let compressor = match attr(path, e, "compressor")?.as_deref().map(str::trim) {
        None | Some("") => Compressor::None,
        Some("vtkZLibDataCompressor") => Compressor::Zlib,
        Some(other) => Compressor::Other(other.to_string()),
    };
    Ok(FileAttrs {
        endian,
        header_size,
        compressor,
    })
}

pub(super) fn grid(path: &Path, e: &BytesStart<'_>) -> Result<Grid> {
    let extent = attr(path, e, "WholeExtent")?
        .ok_or_else(|| format_err(path, "<ImageData> lacks its WholeExtent"))?;
    let extent = numbers(path, "ImageData", "WholeExtent", &extent)?;
    let triple = |name: &str, default: [f64; 3]| -> Result<[f64; 3]> {
        match attr(path, e, name)? {
            Some(text) => numbers(path, "ImageData", name, &text),
            None => Ok(default),
        }
    };
    let origin = triple("Origin", [0.0; 3])?;
    let spacing = triple("Spacing", [1.0; 3])?;
    let direction = match attr(path, e, "Direction")? {
        Some(text) => numbers(path, "ImageData", "Direction", &text)?,
        None => [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    };
    // Each attribute named on its own (issue 37: a NaN Spacing was blamed on Direction).
    for (name, values) in [
        ("Spacing", &spacing[..]),
        ("Origin", &origin[..]),
        ("Direction", &direction[..]),
    ] {
        if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
            return Err(format_err(
                path,
                format!("<ImageData> {name} has a non-finite value ({bad})"),
            ));
        }
    }
    Ok(Grid {
        extent,
        origin,
        spacing,
        direction,
    })
}

pub(super) fn data_array<'a>(
    path: &Path,
    e: &BytesStart<'_>,
    text: Option<&'a [u8]>,
) -> Result<Array<'a>> {
    let name = attr(path, e, "Name")?.unwrap_or_else(|| "(unnamed)".into());
    let count = |attribute: &str| -> Result<Option<u64>> {
        attr(path, e, attribute)?
            .map(|t| {
                t.trim().parse::<u64>().map_err(|_| {
                    format_err(
                        path,
                        format!(
                            "DataArray `{name}`: {attribute}=\"{t}\" is not a non-negative \
                             integer"
                        ),
                    )
                })
            })
            .transpose()
    };
    let components = count("NumberOfComponents")?.unwrap_or(1);
    let tuples = count("NumberOfTuples")?;
    let offset = count("offset")?;
    let format = match attr(path, e, "format")?.as_deref() {
        Some("ascii") => Format::Ascii,
        Some("binary") => Format::Binary,
        Some("appended") => Format::Appended,
        Some(other) => {
            return Err(format_err(
                path,
                format!(
                    "DataArray `{name}`: format `{other}` is not `ascii`, `binary` or `appended`"
                ),
            ))
        }
        None => {
            return Err(format_err(
                path,
                format!("DataArray `{name}` lacks its `format` attribute"),
            ))
        }
    };
    let type_name = attr(path, e, "type")?.ok_or_else(|| {
        format_err(
            path,
            format!("DataArray `{name}` lacks its `type` attribute"),
        )
    })?;
    Ok(Array {
        name,
        type_name,
        components,
        tuples,
        format,
        offset,
        text,
    })
}

/// The point array holding the samples: `Scalars`' array, else the first with one component.
pub(super) fn choose_array<'d, 'a>(path: &Path, doc: &'d Doc<'a>) -> Result<&'d Array<'a>> {
    let list = |names: &mut dyn Iterator<Item = &str>| {
        names
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if doc.point_arrays.is_empty() {
        return Err(format_err(
            path,
            if doc.cell_arrays.is_empty() {
                "the piece has no point data arrays (no samples)".to_string()
            } else {
                format!(
                    "the file holds cell data only (arrays {}); volslice reads point data, one \
                     sample per grid point (in ParaView, apply Cell Data to Point Data)",
                    list(&mut doc.cell_arrays.iter().map(String::as_str))
                )
            },
        ));
    }
    let array = match &doc.scalars {
        Some(name) => doc
            .point_arrays
            .iter()
            .find(|a| &a.name == name)
            .ok_or_else(|| {
                format_err(
                    path,
                    format!(
                        "<PointData Scalars=\"{name}\"> names no array; the point arrays are {}",
                        list(&mut doc.point_arrays.iter().map(|a| a.name.as_str()))
                    ),
                )
            })?,
        None => doc
            .point_arrays
            .iter()
            .find(|a| a.components == 1)
            .unwrap_or(&doc.point_arrays[0]),
    };
    if array.components != 1 {
        return Err(format_err(
            path,
            format!(
                "point array `{}` has {} components per point; volslice renders one scalar per \
                 voxel (extract a component, or the magnitude, first)",
                array.name, array.components
            ),
        ));
    }
    if doc.point_arrays.len() > 1 {
        log::info!(
            "{}: reading point array `{}` ({} point arrays in the file)",
            path.display(),
            array.name,
            doc.point_arrays.len()
        );
    }
    Ok(array)
}

// ---------------------------------------------------------------------------------------------
// The samples
