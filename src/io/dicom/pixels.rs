//! The pixels: decoding each slice (within a crop) and rescaling into one stored type.

use super::*;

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
        let mut slices = images
            .into_iter()
            .map(|i| parse_slice(path, i))
            .collect::<Result<Vec<_>>>()?;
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
        let what = "the DICOM series' samples";
        match &mut stored {
            Stored::U8(v) => try_reserve(v, n, what)?,
            Stored::U16(v) => try_reserve(v, n * 2, what)?,
            Stored::I16(v) => try_reserve(v, n * 2, what)?,
        }
        let zs = window.lo[2] as usize..window.hi[2] as usize;
        let crop = Crop::of(window);
        // Rescaled range of the decoded slices (whole, not cropped): the whole series' when
        // the window holds every slice.
        let mut known = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &self.slices[zs.clone()] {
            let range = decode_slice(path, s, Some((&crop, &mut stored)))?;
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
        loop {
            if let Some(t) = decide(natural, self.integral, known, possible) {
                return Ok(t);
            }
            match rest.next() {
                Some(k) => {
                    let s = &self.slices[k];
                    known = union(known, rescaled(s, decode_slice(path, s, None)?));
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

/// Refuses encapsulated JPEG (or JPEG-LS) pixel data whose own frame header gives another
/// size than Columns x Rows, before decoding it: a decoder allocates from that header (issue
/// 37: a 942-byte file whose JPEG claimed 65535x65535 for an 8x8 image asked for 4 GiB).
fn check_encoded_frame(path: &Path, name: &str, obj: &DefaultDicomObject, s: &Slice) -> Result<()> {
    let Ok(element) = obj.element(tags::PIXEL_DATA) else {
        return Ok(());
    };
    let Some(fragment) = element.value().fragments().and_then(|f| f.first()) else {
        return Ok(());
    };
    if let Some((w, h)) = jpeg_frame_size(fragment) {
        if (w, h) != (s.columns, s.rows) {
            return Err(format_err(
                path,
                format!(
                    "{name}: the JPEG frame header gives {w}x{h} pixels, but Columns x Rows is \
                     {}x{}: the pixel data is damaged (not decoded)",
                    s.columns, s.rows
                ),
            ));
        }
    }
    Ok(())
}

/// The width and height a JPEG stream's start-of-frame header gives (baseline, extended,
/// progressive, lossless, JPEG-LS), walking its segments from SOI; `None` where the bytes are
/// no JPEG stream or end before a frame header.
fn jpeg_frame_size(b: &[u8]) -> Option<(u32, u32)> {
    if b.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut i = 2;
    loop {
        while *b.get(i)? == 0xFF && *b.get(i + 1)? == 0xFF {
            i += 1; // fill bytes
        }
        if *b.get(i)? != 0xFF {
            return None;
        }
        let marker = *b.get(i + 1)?;
        let len = usize::from(u16::from_be_bytes([*b.get(i + 2)?, *b.get(i + 3)?]));
        let is_sof = matches!(marker, 0xC0..=0xCF) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof || marker == 0xF7 {
            let h = u16::from_be_bytes([*b.get(i + 5)?, *b.get(i + 6)?]);
            let w = u16::from_be_bytes([*b.get(i + 7)?, *b.get(i + 8)?]);
            return Some((u32::from(w), u32::from(h)));
        }
        if marker == 0xDA || len < 2 {
            return None; // the scan starts before any frame header
        }
        i += 2 + len;
    }
}

/// Decodes one slice and returns the smallest and largest of its stored values (bits outside
/// BitsStored dropped, the sign extended); with `out`, appends those of the crop.
pub(super) fn decode_slice(
    path: &Path,
    s: &Slice,
    out: Option<(&Crop, &mut Stored)>,
) -> Result<(i32, i32)> {
    let name = &s.image.name;
    let obj = guarded(path, name, || dicom_object::open_file(&s.image.path))?.map_err(|e| {
        format_err(
            path,
            format!("{name}: not a readable DICOM file: {}", chain(&e)),
        )
    })?;
    check_encoded_frame(path, name, &obj, s)?;
    let decoded = guarded(path, name, || obj.decode_pixel_data())?.map_err(|e| {
        format_err(
            path,
            format!("{name}: cannot decode the pixel data: {}", chain(&e)),
        )
    })?;
    if (
        decoded.columns(),
        decoded.rows(),
        decoded.number_of_frames(),
    ) != (s.columns, s.rows, 1)
    {
        return Err(format_err(
            path,
            format!(
                "{name}: the pixel data is {} frames of {}x{}, the header read before said one of \
                 {}x{} (did the file change?)",
                decoded.number_of_frames(),
                decoded.columns(),
                decoded.rows(),
                s.columns,
                s.rows
            ),
        ));
    }
    let bytes = decoded.data();
    let size = usize::from(s.bits_allocated / 8);
    let per_slice = (s.columns as usize) * (s.rows as usize);
    let need = per_slice * size;
    // DICOM pads an odd length with one byte; more than that means the header's size or
    // BitsAllocated does not describe the data (issue 37: 8 bits allocated over twice the
    // bytes was read as garbage).
    if bytes.len() < need || bytes.len() > need + 1 {
        return Err(format_err(
            path,
            format!(
                "{name}: the pixel data holds {} bytes, but {}x{} samples of {} bits \
                 (Columns x Rows, BitsAllocated) need {need}",
                bytes.len(),
                s.columns,
                s.rows,
                s.bits_allocated
            ),
        ));
    }
    let bytes = &bytes[..need];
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
        let pixels = crop.indices(s.columns as usize).map(value);
        match out {
            Stored::U8(v) => v.extend(pixels.map(|x| x as u8)),
            Stored::U16(v) => v.extend(pixels.map(|x| x as u16)),
            Stored::I16(v) => v.extend(pixels.map(|x| x as i16)),
        }
    }
    Ok((lo, hi))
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
