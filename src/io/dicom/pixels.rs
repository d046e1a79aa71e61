//! The pixels: decoding each slice (within a crop) and rescaling into one stored type.

use super::*;

/// How many times smaller than its samples encoded pixel data is taken to be at most, to
/// reserve a series' samples up front (RLE reaches 64; JPEG of flat images can exceed it, and
/// is then given room slice by slice).
const MAX_COMPRESSION: u64 = 256;

/// Stored samples of the whole stack, in the type the files hold them.
pub(super) enum Stored {
    U8(Vec<u8>),
    U16(Vec<u16>),
    /// 16-bit signed, and 8-bit signed widened.
    I16(Vec<i16>),
}

/// A series' slices, checked and sorted, and what they make.
pub(super) struct Stack {
    pub(super) slices: Vec<Slice>,
    pub(super) geometry: Geometry,
    pub(super) dims: [u32; 3],
    /// Every slope is 1 and every intercept an integer (that fits 16 bits): the rescaled
    /// samples are integers.
    pub(super) integral: bool,
}

impl Stack {
    /// The slices of `images` (one series) checked against each other and sorted; the dims
    /// checked. Reads nothing but the headers already read.
    pub(super) fn new(path: &Path, images: Vec<Image>) -> Result<Stack> {
        let mut slices = Vec::new();
        for image in images {
            for frame in frames_of(path, image)? {
                slices.push(parse_slice(path, frame)?);
            }
        }
        let geometry = geometry(path, &mut slices)?;
        let first = &slices[0];
        let dims = [
            first.columns,
            first.rows,
            u32::try_from(slices.len()).map_err(|_| format_err(path, "more than 2^32 slices"))?,
        ];
        voxel_count(path, dims)?;
        let integral = slices
            .iter()
            .all(|s| s.slope == 1.0 && s.intercept.fract() == 0.0 && s.intercept.abs() <= 65535.0);
        Ok(Stack {
            slices,
            geometry,
            dims,
            integral,
        })
    }

    /// The samples of `window` (checked), decoded from the files of its slices.
    pub(super) fn read(&self, path: &Path, window: VoxelBox) -> Result<Volume> {
        let n = window.voxel_count();
        let first = &self.slices[0];
        let mut stored = match (first.bits_allocated, first.signed) {
            (8, false) => Stored::U8(Vec::new()),
            (16, false) => Stored::U16(Vec::new()),
            _ => Stored::I16(Vec::new()),
        };
        // Reserved whole where the files can hold that many samples (encoded at most
        // `MAX_COMPRESSION` times smaller), else as slices are decoded: a header asking for
        // gigabytes in a small file (damage) fails at its first slice without reserving them.
        let bytes = n * u64::from(first.bits_allocated / 8);
        let mut files: Vec<(&Path, u64)> = self
            .slices
            .iter()
            .map(|s| (s.image.path.as_path(), s.image.size))
            .collect();
        files.dedup();
        let held = files.iter().map(|f| f.1).sum::<u64>();
        if bytes <= held.saturating_mul(MAX_COMPRESSION) {
            let what = "the DICOM series' samples";
            match &mut stored {
                Stored::U8(v) => try_reserve(v, bytes, what)?,
                Stored::U16(v) => try_reserve(v, bytes, what)?,
                Stored::I16(v) => try_reserve(v, bytes, what)?,
            }
        }
        let zs = window.lo[2] as usize..window.hi[2] as usize;
        let crop = Crop::of(window);
        // Rescaled range of the decoded slices (whole, not cropped): the whole series' when
        // the window holds every slice.
        let mut known = (f64::INFINITY, f64::NEG_INFINITY);
        let mut opened = Opened::default();
        for s in &self.slices[zs.clone()] {
            let range = decode_slice(path, s, &mut opened, Some((&crop, &mut stored)))?;
            known = union(known, rescaled(s, range));
        }
        let target = self.target(path, known, zs.clone())?;
        let data = convert(stored, &self.slices[zs], crop.len(), target)?;
        window_volume(
            path,
            self.dims,
            self.geometry.spacing,
            window,
            data,
            self.geometry.orientation,
        )
    }

    /// The type the whole series' samples take (see [`read_dicom`]), given `known`, the
    /// rescaled range of the slices `decoded`: from the headers and `known` where they decide
    /// it, else from the other slices' ranges, decoded one at a time until they do.
    pub(super) fn target(
        &self,
        path: &Path,
        mut known: (f64, f64),
        decoded: std::ops::Range<usize>,
    ) -> Result<ScalarType> {
        let possible = self
            .slices
            .iter()
            .map(|s| rescaled(s, stored_limits(s)))
            .fold((f64::INFINITY, f64::NEG_INFINITY), union);
        let natural = self.natural();
        let mut rest = (0..self.slices.len()).filter(|k| !decoded.contains(k));
        let mut opened = Opened::default();
        loop {
            if let Some(t) = decide(natural, self.integral, known, possible) {
                return Ok(t);
            }
            match rest.next() {
                Some(k) => {
                    let s = &self.slices[k];
                    known = union(
                        known,
                        rescaled(s, decode_slice(path, s, &mut opened, None)?),
                    );
                }
                // Every slice decoded: `known` is the series' range, which decides.
                None => {
                    return Ok(
                        decide(natural, self.integral, known, known).unwrap_or(ScalarType::F32)
                    )
                }
            }
        }
    }

    /// The type the stored samples have.
    pub(super) fn natural(&self) -> ScalarType {
        match (self.slices[0].bits_allocated, self.slices[0].signed) {
            (8, false) => ScalarType::U8,
            (16, false) => ScalarType::U16,
            _ => ScalarType::I16,
        }
    }
}

/// The smallest range holding `a` and `b`.
pub(super) fn union(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.min(b.0), a.1.max(b.1))
}

/// A slice's stored range `(lo, hi)` rescaled.
pub(super) fn rescaled(s: &Slice, (lo, hi): (i32, i32)) -> (f64, f64) {
    let (a, b) = (
        f64::from(lo) * s.slope + s.intercept,
        f64::from(hi) * s.slope + s.intercept,
    );
    (a.min(b), a.max(b))
}

/// The smallest and largest value BitsStored allows a slice.
pub(super) fn stored_limits(s: &Slice) -> (i32, i32) {
    let bits = u32::from(s.bits_stored);
    if s.signed {
        (-(1 << (bits - 1)), (1 << (bits - 1)) - 1)
    } else {
        (0, ((1u64 << bits) - 1) as i32)
    }
}

/// The type of the rescaled samples: the stored type when every slope is 1, every intercept
/// an integer and the rescaled range fits it, else the other 16-bit type if it fits there,
/// else `f32`; decided from a range `known` to hold and one `possible` that holds the
/// series', or `None` where the series' own range is needed.
pub(super) fn decide(
    natural: ScalarType,
    integral: bool,
    known: (f64, f64),
    possible: (f64, f64),
) -> Option<ScalarType> {
    if !integral {
        return Some(ScalarType::F32);
    }
    let fits = |t: ScalarType, (lo, hi): (f64, f64)| {
        let (min, max) = match t {
            ScalarType::U8 => (0.0, 255.0),
            ScalarType::U16 => (0.0, 65535.0),
            _ => (-32768.0, 32767.0),
        };
        lo >= min && hi <= max
    };
    for t in [natural, ScalarType::U16, ScalarType::I16] {
        if fits(t, possible) {
            return Some(t);
        }
        if fits(t, known) {
            return None;
        }
    }
    Some(ScalarType::F32)
}

/// The pixels of a window in each slice: columns `x0..x1` of rows `y0..y1`.
pub(super) struct Crop {
    pub(super) x: std::ops::Range<usize>,
    pub(super) y: std::ops::Range<usize>,
}

impl Crop {
    pub(super) fn of(window: VoxelBox) -> Crop {
        Crop {
            x: window.lo[0] as usize..window.hi[0] as usize,
            y: window.lo[1] as usize..window.hi[1] as usize,
        }
    }

    /// Pixels per slice.
    pub(super) fn len(&self) -> usize {
        self.x.len() * self.y.len()
    }

    /// The pixel indices, row by row, in a slice `columns` wide.
    pub(super) fn indices(&self, columns: usize) -> impl Iterator<Item = usize> + '_ {
        self.y
            .clone()
            .flat_map(move |y| self.x.clone().map(move |x| x + columns * y))
    }
}

/// Refuses encapsulated pixel data that a decoder would trust beyond what the header says,
/// before decoding it: a JPEG frame header giving another size than Columns x Rows, other
/// than one component, or another sample width than BitsAllocated (a
/// decoder allocates from that header, and dicom-rs copies what it decodes into a frame of
/// Columns x Rows; issue 37: a 942-byte file whose JPEG claimed 65535x65535 for an 8x8 image
/// asked for 4 GiB), and RLE segments that decode to fewer bytes than a frame, or offsets past
/// the data (dicom-transfer-syntax-registry 0.10.1's RLE decoder indexes past them).
fn check_encoded_frame(path: &Path, name: &str, obj: &DefaultDicomObject, s: &Slice) -> Result<()> {
    let Ok(element) = obj.element(tags::PIXEL_DATA) else {
        return Ok(());
    };
    let Some(fragments) = element.value().fragments() else {
        return Ok(());
    };
    let err = |why: String| {
        Err(format_err(
            path,
            format!("{name}: {why}: the pixel data is damaged (not decoded)"),
        ))
    };
    let frames = s.frames as usize;
    if frames > 1 && fragments.len() != frames {
        return err(format!(
            "the encapsulated pixel data holds {} fragments for {frames} frames (volslice \
             reads multi-frame images with one fragment per frame)",
            fragments.len()
        ));
    }
    let fragment = if frames > 1 {
        fragments.get(s.frame as usize)
    } else {
        fragments.first()
    };
    let Some(fragment) = fragment else {
        return err("the encapsulated pixel data holds no fragment".into());
    };
    let ts = obj.meta().transfer_syntax();
    if ts.trim_end_matches('\0') == dicom_dictionary_std::uids::RLE_LOSSLESS {
        // The decoder of a one-frame image decodes every fragment as a frame.
        if frames == 1 && fragments.len() != 1 {
            return err(format!(
                "RLE Lossless pixel data in {} fragments for one frame (one fragment per frame)",
                fragments.len()
            ));
        }
        return match check_rle(fragment, s) {
            Ok(()) => Ok(()),
            Err(why) => err(why),
        };
    }
    // The only other encapsulated syntaxes read are JPEG's. jpeg-decoder decodes the frame of
    // a one-frame image from its fragments joined.
    let joined;
    let stream = if frames == 1 && fragments.len() > 1 {
        joined = fragments.concat();
        &joined[..]
    } else {
        &fragment[..]
    };
    let Some((w, h, precision, components)) = jpeg_frame_header(stream) else {
        return err("no JPEG frame header before the scan".into());
    };
    if (w, h) != (s.columns, s.rows) {
        return err(format!(
            "the JPEG frame header gives {w}x{h} pixels, but Columns x Rows is {}x{}",
            s.columns, s.rows
        ));
    }
    if components != 1 {
        return err(format!(
            "the JPEG frame header gives {components} components, but the image is grey \
             (SamplesPerPixel 1)"
        ));
    }
    // jpeg-decoder gives 8-bit samples for a precision up to 8, else 16-bit ones.
    if precision == 0 || precision > 16 || (precision > 8) != (s.bits_allocated == 16) {
        return err(format!(
            "the JPEG frame header gives {precision}-bit samples, but BitsAllocated is {}",
            s.bits_allocated
        ));
    }
    Ok(())
}

/// Why an RLE Lossless frame (a 64-byte header of segment offsets, one PackBits segment per
/// byte of a sample) does not hold a grey frame of Columns x Rows samples, if it does not.
fn check_rle(fragment: &[u8], s: &Slice) -> std::result::Result<(), String> {
    let need = usize::from(s.bits_allocated / 8);
    let pixels = (s.columns as usize) * (s.rows as usize);
    if fragment.len() < 64 {
        return Err(format!(
            "the RLE frame is {} bytes, shorter than its 64-byte header",
            fragment.len()
        ));
    }
    let word = |i: usize| {
        u32::from_le_bytes([
            fragment[4 * i],
            fragment[4 * i + 1],
            fragment[4 * i + 2],
            fragment[4 * i + 3],
        ]) as usize
    };
    let segments = word(0);
    if segments < need || segments > 15 {
        return Err(format!(
            "the RLE header gives {segments} segments, but {}-bit grey samples need {need}",
            s.bits_allocated
        ));
    }
    for n in 0..need {
        let start = word(n + 1);
        let end = if n + 1 < segments {
            word(n + 2)
        } else {
            fragment.len()
        };
        if start > end || end > fragment.len() {
            return Err(format!(
                "RLE segment {} spans bytes {start}..{end} of a {}-byte frame",
                n + 1,
                fragment.len()
            ));
        }
        match packbits_len(&fragment[start..end]) {
            Some(len) if len >= pixels => {}
            len => {
                return Err(format!(
                    "RLE segment {} decodes to {} bytes, fewer than the {pixels} pixels of \
                     Columns x Rows ({}x{})",
                    n + 1,
                    len.map_or("too few".to_string(), |l| l.to_string()),
                    s.columns,
                    s.rows
                ))
            }
        }
    }
    Ok(())
}

/// How many bytes a PackBits segment decodes to, as dicom-rs's RLE reader decodes it (a
/// literal run cut short gives the bytes there are); `None` where a replicate run lacks its
/// byte.
fn packbits_len(seg: &[u8]) -> Option<usize> {
    let (mut i, mut out) = (0usize, 0usize);
    while i < seg.len() {
        let h = seg[i] as i8;
        i += 1;
        if h >= 0 {
            let n = h as usize + 1;
            out += n.min(seg.len() - i);
            i += n;
        } else if h != -128 {
            if i >= seg.len() {
                return None;
            }
            out += (1 - isize::from(h)) as usize;
            i += 1;
        }
    }
    Some(out)
}

/// The width, height, sample precision and component count a JPEG stream's start-of-frame
/// header gives (baseline, extended, progressive, lossless, JPEG-LS), found as jpeg-decoder 0.3
/// finds it: after SOI, markers (bytes between segments and fill bytes skipped, RSTn and TEM
/// without a length) up to the first frame header; `None` where the stream is no JPEG stream,
/// or ends or starts its scan before a frame header.
fn jpeg_frame_header(b: &[u8]) -> Option<(u32, u32, u32, u32)> {
    if b.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut i = 2;
    loop {
        while *b.get(i)? != 0xFF {
            i += 1;
        }
        while *b.get(i)? == 0xFF {
            i += 1;
        }
        let marker = *b.get(i)?;
        i += 1;
        match marker {
            0x00 => continue,
            0x01 | 0xD0..=0xD8 => continue,
            0xD9 | 0xDA => return None,
            0xC0..=0xCF if !matches!(marker, 0xC4 | 0xC8 | 0xCC) => {}
            0xF7 => {}
            _ => {
                let len = usize::from(u16::from_be_bytes([*b.get(i)?, *b.get(i + 1)?]));
                i += len.max(2);
                continue;
            }
        }
        // Frame header: length, precision, height, width, components.
        let precision = u32::from(*b.get(i + 2)?);
        let h = u16::from_be_bytes([*b.get(i + 3)?, *b.get(i + 4)?]);
        let w = u16::from_be_bytes([*b.get(i + 5)?, *b.get(i + 6)?]);
        let components = u32::from(*b.get(i + 7)?);
        return Some((u32::from(w), u32::from(h), precision, components));
    }
}

/// The multi-frame file whose frames are being decoded, kept open from one of its frames to
/// the next (they sort in file order): opened once, not once per frame.
#[derive(Default)]
pub(super) struct Opened(Option<OpenFile>);

/// A file's path, its parsed content, and every frame's samples where the pixel data is native
/// (not encapsulated): decoded once, at its first frame.
type OpenFile = (PathBuf, DefaultDicomObject, Option<Vec<u8>>);

fn open(path: &Path, s: &Slice) -> Result<DefaultDicomObject> {
    open_image(path, &s.image)
}

/// The bytes of slice `s`'s frame, decoded (in the machine's byte order), checked against
/// Columns x Rows x BitsAllocated.
fn frame_bytes(path: &Path, s: &Slice, opened: &mut Opened) -> Result<Vec<u8>> {
    let name = &s.image.name;
    let size = usize::from(s.bits_allocated / 8);
    let need = (s.columns as usize) * (s.rows as usize) * size;
    let undecodable = |e: dicom_pixeldata::Error| {
        format_err(
            path,
            format!("{name}: cannot decode the pixel data: {}", chain(&e)),
        )
    };
    // DICOM pads an odd length with one byte; more than that means the header's size or
    // BitsAllocated does not describe the data (issue 37: 8 bits allocated over twice the
    // bytes was read as garbage).
    let check_length = |len: usize, need: usize, what: &str| {
        if len < need || len > need + 1 {
            return Err(format_err(
                path,
                format!(
                    "{name}: the pixel data holds {len} bytes, but {what}{}x{} samples of {} \
                     bits (Columns x Rows, BitsAllocated) need {need}",
                    s.columns, s.rows, s.bits_allocated
                ),
            ));
        }
        Ok(())
    };
    if s.frames == 1 {
        let obj = open(path, s)?;
        check_encoded_frame(path, name, &obj, s)?;
        let decoded = guarded(path, name, || obj.decode_pixel_data())?.map_err(undecodable)?;
        if (
            decoded.columns(),
            decoded.rows(),
            decoded.number_of_frames(),
        ) != (s.columns, s.rows, 1)
        {
            return Err(format_err(
                path,
                format!(
                    "{name}: the pixel data is {} frames of {}x{}, the header read before said \
                     one of {}x{} (did the file change?)",
                    decoded.number_of_frames(),
                    decoded.columns(),
                    decoded.rows(),
                    s.columns,
                    s.rows
                ),
            ));
        }
        let bytes = decoded.data();
        check_length(bytes.len(), need, "")?;
        return Ok(bytes[..need].to_vec());
    }
    let file = match opened.0.take() {
        Some(file) if file.0 == s.image.path => file,
        _ => (s.image.path.clone(), open(path, s)?, None),
    };
    let (_, obj, native) = opened.0.insert(file);
    let obj = &*obj;
    let encapsulated = obj
        .element(tags::PIXEL_DATA)
        .is_ok_and(|e| e.value().fragments().is_some());
    if encapsulated {
        check_encoded_frame(path, name, obj, s)?;
        let decoded =
            guarded(path, name, || obj.decode_pixel_data_frame(s.frame))?.map_err(undecodable)?;
        let bytes = decoded.data();
        check_length(bytes.len(), need, "")?;
        return Ok(bytes[..need].to_vec());
    }
    if native.is_none() {
        let decoded = guarded(path, name, || obj.decode_pixel_data())?.map_err(undecodable)?;
        let total = need * s.frames as usize;
        check_length(
            decoded.data().len(),
            total,
            &format!("{} frames of ", s.frames),
        )?;
        *native = Some(decoded.into_data());
    }
    let all = native.as_deref().unwrap_or_default();
    let at = need * s.frame as usize;
    all.get(at..at + need).map(<[u8]>::to_vec).ok_or_else(|| {
        format_err(
            path,
            format!("{name}: the pixel data ends before this frame"),
        )
    })
}

/// Decodes one slice and returns the smallest and largest of its stored values (bits outside
/// BitsStored dropped, the sign extended); with `out`, appends those of the crop.
pub(super) fn decode_slice(
    path: &Path,
    s: &Slice,
    opened: &mut Opened,
    out: Option<(&Crop, &mut Stored)>,
) -> Result<(i32, i32)> {
    let bytes = frame_bytes(path, s, opened)?;
    let size = usize::from(s.bits_allocated / 8);
    let per_slice = (s.columns as usize) * (s.rows as usize);
    let shift = u32::from(s.high_bit + 1 - s.bits_stored);
    let keep = u32::from(s.bits_stored);
    // Decoded pixel data is in the machine's byte order.
    let raw = |i: usize| -> u32 {
        if size == 1 {
            u32::from(bytes[i])
        } else {
            u32::from(u16::from_ne_bytes([bytes[2 * i], bytes[2 * i + 1]]))
        }
    };
    // Stored bits moved to the top of an i32 and back: masked, and sign-extended if signed.
    let value = |i: usize| -> i32 {
        let top = (raw(i) >> shift) << (32 - keep);
        if s.signed {
            (top as i32) >> (32 - keep)
        } else {
            (top >> (32 - keep)) as i32
        }
    };
    let (lo, hi) = (0..per_slice)
        .map(value)
        .fold((i32::MAX, i32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if let Some((crop, out)) = out {
        let what = "the DICOM series' samples";
        let more = crop.len() as u64 * size as u64;
        match out {
            Stored::U8(v) => grow(v, more, what)?,
            Stored::U16(v) => grow(v, more, what)?,
            Stored::I16(v) => grow(v, more, what)?,
        }
        let pixels = crop.indices(s.columns as usize).map(value);
        match out {
            Stored::U8(v) => v.extend(pixels.map(|x| x as u8)),
            Stored::U16(v) => v.extend(pixels.map(|x| x as u16)),
            Stored::I16(v) => v.extend(pixels.map(|x| x as i16)),
        }
    }
    Ok((lo, hi))
}

/// Room for `bytes` more bytes in `v` (where it was not reserved whole), growing as a `Vec`
/// does; a failure is [`Error::OutOfMemory`].
fn grow<T>(v: &mut Vec<T>, bytes: u64, what: &str) -> Result<()> {
    let n = (bytes / std::mem::size_of::<T>() as u64) as usize;
    v.try_reserve(n).map_err(|_| Error::OutOfMemory {
        what: what.to_string(),
        bytes,
    })
}

/// The samples of `slices` (a window's, `per_slice` pixels each) rescaled into `target`
/// ([`Stack::target`]), or kept as they are where that changes nothing.
pub(super) fn convert(
    stored: Stored,
    slices: &[Slice],
    per_slice: usize,
    target: ScalarType,
) -> Result<ScalarData> {
    let natural = match stored {
        Stored::U8(_) => ScalarType::U8,
        Stored::U16(_) => ScalarType::U16,
        Stored::I16(_) => ScalarType::I16,
    };
    let unchanged = target == natural && slices.iter().all(|s| s.intercept == 0.0);
    Ok(match stored {
        Stored::U8(v) if unchanged => ScalarData::U8(v),
        Stored::U16(v) if unchanged => ScalarData::U16(v),
        Stored::I16(v) if unchanged => ScalarData::I16(v),
        Stored::U8(v) => rescale(&v, slices, per_slice, target)?,
        Stored::U16(v) => rescale(&v, slices, per_slice, target)?,
        Stored::I16(v) => rescale(&v, slices, per_slice, target)?,
    })
}

/// Stored values rescaled into `target` (whose range holds them, checked by the caller).
pub(super) fn rescale<T: Copy + Into<i32>>(
    v: &[T],
    slices: &[Slice],
    per_slice: usize,
    target: ScalarType,
) -> Result<ScalarData> {
    pub(super) fn map<T: Copy + Into<i32>, U>(
        v: &[T],
        slices: &[Slice],
        per_slice: usize,
        f: impl Fn(i32, &Slice) -> U,
    ) -> Result<Vec<U>> {
        let mut out = Vec::new();
        let bytes = (v.len() * std::mem::size_of::<U>()) as u64;
        try_reserve(&mut out, bytes, "the DICOM series' rescaled samples")?;
        for (s, chunk) in slices.iter().zip(v.chunks(per_slice)) {
            out.extend(chunk.iter().map(|&x| f(x.into(), s)));
        }
        Ok(out)
    }
    // Exact: the intercept is an integer and the sum fits the target (checked).
    let shift = |x: i32, s: &Slice| x + s.intercept as i32;
    Ok(match target {
        ScalarType::U8 => ScalarData::U8(map(v, slices, per_slice, |x, s| shift(x, s) as u8)?),
        ScalarType::U16 => ScalarData::U16(map(v, slices, per_slice, |x, s| shift(x, s) as u16)?),
        ScalarType::I16 => ScalarData::I16(map(v, slices, per_slice, |x, s| shift(x, s) as i16)?),
        ScalarType::F32 => ScalarData::F32(map(v, slices, per_slice, |x, s| {
            (f64::from(x) * s.slope + s.intercept) as f32
        })?),
    })
}
