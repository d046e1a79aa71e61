//! Finding a series: each file's header read (guarded against decoders that panic), grouped
//! by series, summarised and chosen.

use super::*;

/// A DICOM image's header (everything before Pixel Data) and its file; for one frame of a
/// multi-frame image, the frame too (the frames share the header).
#[derive(Clone)]
pub(super) struct Image {
    pub(super) path: PathBuf,
    /// The file's name, and the frame's number from 1 where the file holds several.
    pub(super) name: String,
    pub(super) header: Arc<DefaultDicomObject>,
    /// The file's bytes, where it is read from memory ([`read_dicom_bytes`]).
    pub(super) bytes: Option<Arc<[u8]>>,
    /// The file's length in bytes.
    pub(super) size: u64,
    /// The frame's index from 0, where the file has per-frame functional groups.
    pub(super) frame: Option<u32>,
}

impl Image {
    pub(super) fn text(&self, tag: Tag) -> String {
        self.element(tag).and_then(text_of).unwrap_or_default()
    }

    /// The element `tag` as it holds for this image's frame: from the frame's item of
    /// PerFrameFunctionalGroupsSequence, else SharedFunctionalGroupsSequence, else the top
    /// level (an enhanced image keeps ImagePositionPatient, PixelSpacing, RescaleSlope, ...
    /// one sequence deep in those items: PlanePositionSequence, PixelMeasuresSequence, ...).
    pub(super) fn element(&self, tag: Tag) -> Option<&InMemElement> {
        fn in_groups(item: &InMemDicomObject, tag: Tag) -> Option<&InMemElement> {
            item.iter()
                .find_map(|macro_seq| macro_seq.items()?.first()?.element_opt(tag).ok().flatten())
        }
        let per_frame = self.frame.and_then(|f| {
            let items = self
                .header
                .element_opt(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE)
                .ok()??
                .items()?;
            in_groups(items.get(f as usize)?, tag)
        });
        per_frame
            .or_else(|| {
                let shared = self
                    .header
                    .element_opt(tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE)
                    .ok()??
                    .items()?;
                in_groups(shared.first()?, tag)
            })
            .or_else(|| self.header.element_opt(tag).ok().flatten())
    }
}

fn text_of(e: &InMemElement) -> Option<String> {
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
            Header::Image(header, size) => Ok(vec![Image {
                path: path.to_path_buf(),
                name,
                header: Arc::from(header),
                bytes: None,
                size,
                frame: None,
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
            Header::Image(header, size) => images.push(Image {
                path: p,
                name,
                header: Arc::from(header),
                bytes: None,
                size,
                frame: None,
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
    /// The header, and the file's length.
    Image(Box<DefaultDicomObject>, u64),
    NotDicom,
    NoImage,
}

pub(super) fn read_header(path: &Path, name: &str) -> Result<Header> {
    let (file, size) = open_regular(path)?;
    let mut magic = Vec::with_capacity(132);
    file.take(132)
        .read_to_end(&mut magic)
        .map_err(|e| Error::io(path, e))?;
    if magic.len() < 132 || &magic[128..] != b"DICM" {
        return Ok(Header::NotDicom);
    }
    let (file, _) = open_regular(path)?;
    check_lengths(path, name, &mut std::io::BufReader::new(file), size, true)?;
    checked_header(
        path,
        name,
        guarded(path, name, || {
            OpenFileOptions::new()
                .read_until(tags::PIXEL_DATA)
                .open_file(path)
        })?,
        size,
    )
}

/// The DICOM image in `bytes`, a whole file, as [`scan`] finds one on disk at `path`.
pub(super) fn scan_bytes(path: &Path, bytes: &[u8]) -> Result<Vec<Image>> {
    let name = &file_name(path);
    if bytes.get(128..132) != Some(b"DICM") {
        return Err(format_err(
            path,
            "not a DICOM file (no `DICM` magic at byte 128; files without the 128-byte \
             preamble are not read)",
        ));
    }
    let size = bytes.len() as u64;
    check_lengths(path, name, &mut std::io::Cursor::new(bytes), size, false)?;
    let header = guarded(path, name, || {
        OpenFileOptions::new()
            .read_preamble(ReadPreamble::Always)
            .read_until(tags::PIXEL_DATA)
            .from_reader(bytes)
    })?;
    match checked_header(path, name, header, bytes.len() as u64)? {
        Header::Image(header, size) => Ok(vec![Image {
            path: path.to_path_buf(),
            name: name.to_string(),
            header: Arc::from(header),
            bytes: Some(Arc::from(bytes)),
            size,
            frame: None,
        }]),
        _ => Err(format_err(
            path,
            "a DICOM file without an image (no Rows and Columns): a DICOMDIR, a report or \
             another non-image object",
        )),
    }
}

/// The whole file of `image`, parsed (pixel data included).
pub(super) fn open_image(path: &Path, image: &Image) -> Result<DefaultDicomObject> {
    let name = &image.name;
    // The bytes were checked whole when they were scanned.
    if image.bytes.is_none() {
        let (file, size) = open_regular(&image.path)?;
        check_lengths(path, name, &mut std::io::BufReader::new(file), size, false)?;
    }
    guarded(path, name, || match &image.bytes {
        Some(bytes) => OpenFileOptions::new()
            .read_preamble(ReadPreamble::Always)
            .from_reader(&bytes[..]),
        None => dicom_object::open_file(&image.path),
    })?
    .map_err(|e| {
        format_err(
            path,
            format!("{name}: not a readable DICOM file: {}", chain(&e)),
        )
    })
}

fn checked_header(
    path: &Path,
    name: &str,
    header: std::result::Result<DefaultDicomObject, dicom_object::ReadError>,
    size: u64,
) -> Result<Header> {
    let header = header.map_err(|e| {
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
    Ok(Header::Image(Box::new(header), size))
}

/// The most bytes a deflated data set may inflate to (1 GiB): more is a deflate bomb.
const MAX_INFLATED: u64 = 1 << 30;

/// Refuses a DICOM file (`src`, `total` bytes, preamble included) one of whose data elements,
/// items or fragments claims more bytes than the file holds from there, before dicom-rs
/// parses it: dicom-parser 0.10 reserves and zero-fills a value's declared length before
/// reading it (a 600-byte file declaring a 1.3 GB OB value made it take 1.3 GB; found by the
/// `dicom` fuzz target). The file meta group is walked here; the data set by dicom-parser's
/// lazy reader, which reads headers and skips values; a deflated one is inflated first, up to
/// [`MAX_INFLATED`]. `header`: only up to Pixel Data (what [`read_header`] parses). A
/// structure the walk cannot follow is left to dicom-rs to report.
fn check_lengths<R: Read + std::io::Seek>(
    path: &Path,
    name: &str,
    src: &mut R,
    total: u64,
    header: bool,
) -> Result<()> {
    use dicom_parser::dataset::{DataSetReader, DataToken};
    use std::io::SeekFrom;
    let claims = |what: String, at: u64, len: u64, total: u64| {
        Err(format_err(
            path,
            format!(
                "{name}: {what} at byte {at} claims {len} bytes, but only {} follow: the file \
                 is damaged (not read)",
                total.saturating_sub(at)
            ),
        ))
    };
    let io = |e| Error::io(path, e);
    // The file meta group, explicit VR little endian, read as dicom-object reads it: its
    // group length, then elements (of any tag) until that many bytes are read.
    src.seek(SeekFrom::Start(132)).map_err(io)?;
    let mut h = [0u8; 12];
    // An element header as dicom-encoding's explicit VR little endian decoder reads it: the
    // tag, and the length after it, in 2 bytes or (for the long VRs, and an unknown VR, which
    // it takes for UN) 2 reserved and 4; `None` where the source ends.
    let element = |src: &mut R, h: &mut [u8; 12]| -> Option<((u16, u16), u64, u64)> {
        src.read_exact(&mut h[..8]).ok()?;
        let tag = (
            u16::from_le_bytes([h[0], h[1]]),
            u16::from_le_bytes([h[2], h[3]]),
        );
        let short = matches!(
            &h[4..6],
            b"AE"
                | b"AS"
                | b"AT"
                | b"CS"
                | b"DA"
                | b"DS"
                | b"DT"
                | b"FL"
                | b"FD"
                | b"IS"
                | b"LO"
                | b"LT"
                | b"PN"
                | b"SH"
                | b"SL"
                | b"SS"
                | b"ST"
                | b"TM"
                | b"UI"
                | b"UL"
                | b"US"
        );
        if short {
            return Some((tag, 8, u64::from(u16::from_le_bytes([h[6], h[7]]))));
        }
        src.read_exact(&mut h[8..12]).ok()?;
        Some((
            tag,
            12,
            u64::from(u32::from_le_bytes([h[8], h[9], h[10], h[11]])),
        ))
    };
    // dicom-object checks the group length's tag and length, not its VR.
    let Some(((2, 0), head, 4)) = element(src, &mut h) else {
        return Ok(());
    };
    let mut value = [0u8; 4];
    if src.read_exact(&mut value).is_err() {
        return Ok(());
    }
    let group_length = u64::from(u32::from_le_bytes(value));
    let (mut at, mut consumed) = (132 + head + 4, 0u64);
    let mut ts_uid = String::new();
    while consumed < group_length {
        let Some(((group, element), head, len)) = element(src, &mut h) else {
            return Ok(());
        };
        if len == u64::from(u32::MAX) {
            return Ok(());
        }
        if at + head + len > total {
            return claims(
                format!("file meta element ({group:04X},{element:04X})"),
                at + head,
                len,
                total,
            );
        }
        if (group, element) == (2, 0x10) && len <= 64 {
            let mut v = vec![0u8; len as usize];
            src.read_exact(&mut v).map_err(io)?;
            ts_uid = String::from_utf8_lossy(&v).into_owned();
        } else {
            src.seek(SeekFrom::Current(len as i64)).map_err(io)?;
        }
        at += head + len;
        consumed += head + len;
    }
    use dicom_encoding::TransferSyntaxIndex;
    use dicom_transfer_syntax_registry::TransferSyntaxRegistry;
    let Some(ts) = TransferSyntaxRegistry.get(ts_uid.trim_end_matches(['\0', ' '])) else {
        return Ok(());
    };
    // The data set, walked by the parser dicom-object reads it with (the same tokens): an
    // element's or item's header comes as a token before its value is read, so its length is
    // checked against what follows first.
    let walk = |src: &mut dyn Read, start: u64, total: u64| {
        let read = std::rc::Rc::new(std::cell::Cell::new(0u64));
        let counted = Counted {
            inner: src,
            read: read.clone(),
        };
        let Ok(mut reader) = DataSetReader::new_with_ts(counted, ts) else {
            return Ok(());
        };
        let mut depth = 0usize;
        loop {
            let token = match reader.next() {
                Some(Ok(token)) => token,
                _ => return Ok(()),
            };
            // The parser reads its source unbuffered: what it read ends at the header.
            let at = start + read.get();
            let (what, len) = match token {
                DataToken::SequenceStart { .. } => {
                    depth += 1;
                    continue;
                }
                DataToken::PixelSequenceStart if header && depth == 0 => return Ok(()),
                DataToken::PixelSequenceStart => {
                    depth += 1;
                    continue;
                }
                DataToken::SequenceEnd => {
                    depth = depth.saturating_sub(1);
                    continue;
                }
                DataToken::ElementHeader(h)
                    if header && depth == 0 && h.tag == tags::PIXEL_DATA =>
                {
                    return Ok(())
                }
                DataToken::ElementHeader(h) => (format!("element {}", h.tag), h.len.get()),
                DataToken::ItemStart { len } => ("an item".to_string(), len.get()),
                _ => continue,
            };
            if let Some(len) = len {
                if at + u64::from(len) > total {
                    return claims(what, at, u64::from(len), total);
                }
            }
        }
    };
    let dataset_deflated = matches!(ts.codec(), dicom_encoding::Codec::Dataset(_));
    if !dataset_deflated {
        return walk(src, at, total);
    }
    let mut inflated = Vec::new();
    // A stream cut short or damaged fails here after what it inflated, which dicom-rs parses
    // too: that part is walked.
    let _ = flate2::read::DeflateDecoder::new(src.by_ref())
        .take(MAX_INFLATED + 1)
        .read_to_end(&mut inflated);
    if inflated.len() as u64 > MAX_INFLATED {
        return Err(format_err(
            path,
            format!(
                "{name}: the deflated data set inflates past {MAX_INFLATED} bytes (a deflate \
                 bomb, or damage)"
            ),
        ));
    }
    let n = inflated.len() as u64;
    walk(&mut &inflated[..], 0, n)
}

/// A reader that counts the bytes read through it: where the parser stands.
struct Counted<'a> {
    inner: &'a mut dyn Read,
    read: std::rc::Rc<std::cell::Cell<u64>>,
}

impl Read for Counted<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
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

/// How many frames an image's header says it holds (1 where NumberOfFrames is absent or not
/// a positive number, which [`frames_of`] refuses).
pub(super) fn frame_count(image: &Image) -> u32 {
    image
        .header
        .element_opt(tags::NUMBER_OF_FRAMES)
        .ok()
        .flatten()
        .and_then(|e| e.to_int::<u32>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(1)
}

pub(super) fn summary(index: usize, files: &[Image]) -> DicomSeries {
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
        index,
        uid: first.text(tags::SERIES_INSTANCE_UID),
        description: first.text(tags::SERIES_DESCRIPTION),
        modality: first.text(tags::MODALITY),
        files: files.len(),
        slices: files.iter().map(|f| frame_count(f) as usize).sum(),
        rows: size(tags::ROWS),
        columns: size(tags::COLUMNS),
    }
}

/// One series for a message: `2: 1.2.3 "AX T1" (CT, 4 slices of 6x5)`.
pub(super) fn describe(s: &DicomSeries) -> String {
    let uid = if s.uid.is_empty() {
        "(no SeriesInstanceUID)"
    } else {
        &s.uid
    };
    let files = if s.files == s.slices {
        String::new()
    } else {
        format!(
            " in {} file{}",
            s.files,
            if s.files == 1 { "" } else { "s" }
        )
    };
    format!(
        "{}: {uid} \"{}\" ({}, {} slices of {}x{}{files})",
        s.index,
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

/// See [`choose_dicom_series`].
pub(super) fn pick(path: &Path, list: &[DicomSeries], choice: Option<&str>) -> Result<usize> {
    let listed = || list.iter().map(describe).collect::<Vec<_>>().join("; ");
    if list.is_empty() {
        // `choose_dicom_series` is public: position 0 of an empty list is no answer.
        return Err(format_err(path, "no DICOM series to choose from"));
    }
    let Some(choice) = choice.map(str::trim) else {
        // The largest; ties: the most slices, then the first in UID order.
        let mut best = 0;
        for (n, s) in list.iter().enumerate().skip(1) {
            let b = &list[best];
            if (s.voxels(), s.slices) > (b.voxels(), b.slices) {
                best = n;
            }
        }
        return Ok(best);
    };
    if let Some(n) = list.iter().position(|s| s.uid == choice) {
        return Ok(n);
    }
    match choice.parse::<usize>() {
        Ok(n) if (1..=list.len()).contains(&n) => Ok(n - 1),
        Ok(n) => Err(format_err(
            path,
            format!(
                "--series {n}: no series {n} here (the folder holds {} series: give an index \
                 from 1 to {} or a SeriesInstanceUID): {}",
                list.len(),
                list.len(),
                listed()
            ),
        )),
        Err(_) => Err(format_err(
            path,
            format!(
                "--series {choice:?}: no series {choice} here (no SeriesInstanceUID and no \
                 index matches); the series are: {}",
                listed()
            ),
        )),
    }
}

/// The folders already warned about reading their largest series, so that a folder read
/// several times (its info, then its windows) warns once.
static WARNED: std::sync::Mutex<BTreeSet<PathBuf>> = std::sync::Mutex::new(BTreeSet::new());

pub(super) fn choose(path: &Path, images: Vec<Image>, series: Option<&str>) -> Result<Vec<Image>> {
    let groups: Vec<Vec<Image>> = group(images).into_values().collect();
    let list: Vec<DicomSeries> = groups
        .iter()
        .enumerate()
        .map(|(n, files)| summary(n + 1, files))
        .collect();
    let n = pick(path, &list, series)?;
    if series.is_none() && list.len() > 1 {
        let first = WARNED
            .lock()
            .map(|mut w| w.insert(path.to_path_buf()))
            .unwrap_or(true);
        if first {
            log::warn!(
                "{}: {} series here; reading the largest, {}; pick another with --series N \
                 (1 to {}) or --series UID (`volslice inspect {}` lists them)",
                path.display(),
                list.len(),
                describe(&list[n]),
                list.len(),
                path.display()
            );
        }
    }
    Ok(groups.into_iter().nth(n).unwrap_or_default())
}
