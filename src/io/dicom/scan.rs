//! Finding a series: each file's header read (guarded against decoders that panic), grouped
//! by series, summarised and chosen.

use super::*;

/// A DICOM image's header (everything before Pixel Data) and its file.
pub(super) struct Image {
    pub(super) path: PathBuf,
    pub(super) name: String,
    pub(super) header: Box<DefaultDicomObject>,
}

impl Image {
    pub(super) fn text(&self, tag: Tag) -> String {
        text(&self.header, tag).unwrap_or_default()
    }
}

pub(super) fn text(obj: &DefaultDicomObject, tag: Tag) -> Option<String> {
    let e = obj.element_opt(tag).ok()??;
    let s = e.to_str().ok()?;
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

/// The DICOM images at `path` (a folder's, in file-name order, or the one file).
pub(super) fn scan(path: &Path) -> Result<Vec<Image>> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_dir() {
        let name = file_name(path);
        return match read_header(path, &name)? {
            Header::Image(header) => Ok(vec![Image {
                path: path.to_path_buf(),
                name,
                header,
            }]),
            Header::NotDicom => Err(format_err(
                path,
                "not a DICOM file (no `DICM` magic at byte 128; files without the 128-byte \
                 preamble are not read)",
            )),
            Header::NoImage => Err(format_err(
                path,
                "a DICOM file without an image (no Rows and Columns): a DICOMDIR, a report or \
                 another non-image object",
            )),
        };
    }
    let mut files = Vec::new();
    for entry in std::fs::read_dir(path).map_err(|e| Error::io(path, e))? {
        let entry = entry.map_err(|e| Error::io(path, e))?;
        let p = entry.path();
        // Follows links; subfolders, FIFOs and devices are not files of the series.
        if std::fs::metadata(&p).map(|m| m.is_file()).unwrap_or(false) {
            files.push(p);
        }
    }
    files.sort();
    let (mut images, mut not_dicom, mut no_image) = (Vec::new(), 0usize, 0usize);
    for p in files {
        let name = file_name(&p);
        match read_header(&p, &name)? {
            Header::Image(header) => images.push(Image {
                path: p,
                name,
                header,
            }),
            Header::NotDicom => not_dicom += 1,
            Header::NoImage => no_image += 1,
        }
    }
    if images.is_empty() {
        return Err(format_err(
            path,
            format!(
                "no DICOM image in this folder ({not_dicom} files without the `DICM` magic at \
                 byte 128, {no_image} DICOM files without an image such as a DICOMDIR; \
                 subfolders are not searched)"
            ),
        ));
    }
    Ok(images)
}

pub(super) fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

pub(super) enum Header {
    Image(Box<DefaultDicomObject>),
    NotDicom,
    NoImage,
}

pub(super) fn read_header(path: &Path, name: &str) -> Result<Header> {
    let (file, _) = open_regular(path)?;
    let mut magic = Vec::with_capacity(132);
    file.take(132)
        .read_to_end(&mut magic)
        .map_err(|e| Error::io(path, e))?;
    if magic.len() < 132 || &magic[128..] != b"DICM" {
        return Ok(Header::NotDicom);
    }
    let header = guarded(path, name, || {
        OpenFileOptions::new()
            .read_until(tags::PIXEL_DATA)
            .open_file(path)
    })?
    .map_err(|e| {
        format_err(
            path,
            format!("{name}: not a readable DICOM file: {}", chain(&e)),
        )
    })?;
    if header.element_opt(tags::ROWS).ok().flatten().is_none()
        || header.element_opt(tags::COLUMNS).ok().flatten().is_none()
    {
        return Ok(Header::NoImage);
    }
    Ok(Header::Image(Box::new(header)))
}

/// `f`'s result, or an error naming the file where it panicked: dicom-rs can panic on damaged
/// input (dicom-transfer-syntax-registry 0.10.1's RLE decoder indexes past a segment whose
/// offsets a corrupted byte moved; found by `tests/files/dicom.rs`'s damaged copies), and a bad
/// file must be an error, not a crash. Under [`crate::io::quiet_guarded_panics`]'s hook (the
/// command line's) the panic prints nothing: the error carries its message.
pub(super) fn guarded<T>(path: &Path, name: &str, f: impl FnOnce() -> T) -> Result<T> {
    crate::io::while_guarded(|| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))).map_err(
        |panic| {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            format_err(
                path,
                format!("{name}: the DICOM decoder failed on this file (it is damaged): {why}"),
            )
        },
    )
}

/// An error with its sources, one message (dicom-rs puts the detail in the sources).
pub(super) fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(e) = source {
        let m = e.to_string();
        if !s.contains(&m) {
            s.push_str(": ");
            s.push_str(&m);
        }
        source = e.source();
    }
    s
}

pub(super) fn group(images: Vec<Image>) -> BTreeMap<String, Vec<Image>> {
    let mut series: BTreeMap<String, Vec<Image>> = BTreeMap::new();
    for image in images {
        series
            .entry(image.text(tags::SERIES_INSTANCE_UID))
            .or_default()
            .push(image);
    }
    series
}

pub(super) fn summary(files: &[Image]) -> DicomSeries {
    let first = &files[0];
    let size = |tag| {
        first
            .header
            .element_opt(tag)
            .ok()
            .flatten()
            .and_then(|e| e.to_int::<u32>().ok())
            .unwrap_or(0)
    };
    DicomSeries {
        uid: first.text(tags::SERIES_INSTANCE_UID),
        description: first.text(tags::SERIES_DESCRIPTION),
        modality: first.text(tags::MODALITY),
        slices: files.len(),
        rows: size(tags::ROWS),
        columns: size(tags::COLUMNS),
    }
}

pub(super) fn describe(s: &DicomSeries) -> String {
    let uid = if s.uid.is_empty() {
        "(no SeriesInstanceUID)"
    } else {
        &s.uid
    };
    format!(
        "{uid} \"{}\" ({}, {} slices of {}x{})",
        s.description,
        if s.modality.is_empty() {
            "no modality"
        } else {
            &s.modality
        },
        s.slices,
        s.columns,
        s.rows
    )
}

pub(super) fn choose(path: &Path, images: Vec<Image>, series: Option<&str>) -> Result<Vec<Image>> {
    let mut groups = group(images);
    let list = |groups: &BTreeMap<String, Vec<Image>>| {
        groups
            .values()
            .map(|f| describe(&summary(f)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    match series {
        Some(uid) => {
            let uid = uid.trim();
            match groups.remove(uid) {
                Some(files) => Ok(files),
                None => Err(format_err(
                    path,
                    format!("no series {uid} here; the series are: {}", list(&groups)),
                )),
            }
        }
        None if groups.len() == 1 => Ok(groups.into_values().next().unwrap_or_default()),
        None => Err(format_err(
            path,
            format!(
                "the folder holds {} series; pick one by its SeriesInstanceUID (--series UID): {}",
                groups.len(),
                list(&groups)
            ),
        )),
    }
}
