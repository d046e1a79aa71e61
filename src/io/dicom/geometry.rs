//! Each slice's attributes, and the series' geometry from them: positions, spacing,
//! orientation.

use super::*;

/// The widest pixel a DICOM image is read with: 100 m (a PixelSpacing beyond is damage).
const MAX_PIXEL_SPACING_MM: f64 = 1e5;

/// What one slice says about its geometry and samples, checked.
pub(super) struct Slice {
    pub(super) image: Image,
    /// The frame's index from 0 in its file, and how many frames the file holds.
    pub(super) frame: u32,
    pub(super) frames: u32,
    pub(super) rows: u32,
    pub(super) columns: u32,
    pub(super) bits_allocated: u16,
    pub(super) bits_stored: u16,
    pub(super) high_bit: u16,
    pub(super) signed: bool,
    pub(super) photometric: String,
    pub(super) slope: f64,
    pub(super) intercept: f64,
    pub(super) pixel_spacing: Option<[f64; 2]>,
    pub(super) iop: Option<[f64; 6]>,
    pub(super) ipp: Option<[f64; 3]>,
    /// Position along the normal (mm), once known.
    pub(super) position: f64,
}

pub(super) fn floats(
    image: &Image,
    tag: Tag,
    what: &str,
    n: usize,
    path: &Path,
) -> Result<Option<Vec<f64>>> {
    let Some(e) = image.element(tag) else {
        return Ok(None);
    };
    if e.is_empty() {
        return Ok(None);
    }
    let bad = |why: String| format_err(path, format!("{}: {what} {why}", image.name));
    let v = e
        .to_multi_float64()
        .map_err(|err| bad(format!("is not a list of numbers ({err})")))?;
    if v.len() != n {
        return Err(bad(format!("has {} values, not {n}: {v:?}", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(bad(format!("has a non-finite value: {v:?}")));
    }
    Ok(Some(v))
}

pub(super) fn uint(image: &Image, tag: Tag, what: &str, path: &Path) -> Result<Option<u32>> {
    let Some(e) = image.element(tag) else {
        return Ok(None);
    };
    if e.is_empty() {
        return Ok(None);
    }
    e.to_int::<u32>().map(Some).map_err(|err| {
        format_err(
            path,
            format!(
                "{}: {what} is not a non-negative integer ({err})",
                image.name
            ),
        )
    })
}

/// The images of a file's slices: the file itself where it holds one frame, else one per
/// frame (named `FILE frame N`), which PerFrameFunctionalGroupsSequence must describe item by
/// item (an enhanced CT or MR image; the items also bound the frames to what the file holds).
pub(super) fn frames_of(path: &Path, image: Image) -> Result<Vec<Image>> {
    let frames = uint(&image, tags::NUMBER_OF_FRAMES, "NumberOfFrames", path)?.unwrap_or(1);
    let err = |why: String| format_err(path, format!("{}: {why}", image.name));
    if frames == 0 {
        return Err(err("NumberOfFrames is 0: the image holds no frame".into()));
    }
    let items = image
        .header
        .element_opt(tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE)
        .ok()
        .flatten()
        .and_then(|e| e.items())
        .map(<[_]>::len);
    match items {
        None if frames == 1 => Ok(vec![image]),
        None => Err(err(format!(
            "a multi-frame image ({frames} frames) without PerFrameFunctionalGroupsSequence \
             (5200,9230), so its frames' positions are unknown; volslice reads enhanced \
             multi-frame CT and MR images and series of single-frame images"
        ))),
        Some(n) if n != frames as usize => Err(err(format!(
            "NumberOfFrames is {frames}, but PerFrameFunctionalGroupsSequence (5200,9230) holds \
             {n} items (one per frame)"
        ))),
        Some(_) if frames == 1 => Ok(vec![Image {
            frame: Some(0),
            ..image
        }]),
        Some(_) => Ok((0..frames)
            .map(|f| Image {
                name: format!("{} frame {}", image.name, f + 1),
                frame: Some(f),
                ..image.clone()
            })
            .collect()),
    }
}

/// Refuses a transfer syntax whose pixel data this build cannot decode, by its UID and name,
/// before any pixel data is read.
fn check_transfer_syntax(path: &Path, image: &Image) -> Result<()> {
    use dicom_encoding::TransferSyntaxIndex;
    use dicom_transfer_syntax_registry::TransferSyntaxRegistry;
    let uid = image
        .header
        .meta()
        .transfer_syntax()
        .trim_end_matches(|c: char| c == '\0' || c.is_whitespace());
    let why = match TransferSyntaxRegistry.get(uid) {
        Some(ts) if ts.can_decode_all() => return Ok(()),
        Some(ts) => format!("transfer syntax {uid} ({})", ts.name()),
        None => format!("transfer syntax {uid} (not a transfer syntax dicom-rs knows)"),
    };
    let mut readable: Vec<&str> = TransferSyntaxRegistry
        .iter()
        .filter(|ts| ts.can_decode_all())
        .map(|ts| ts.name())
        .collect();
    readable.sort_unstable();
    readable.dedup();
    Err(format_err(
        path,
        format!(
            "{}: {why}: this build of volslice has no decoder for its pixel data (it reads {})",
            image.name,
            readable.join(", ")
        ),
    ))
}

pub(super) fn parse_slice(path: &Path, image: Image) -> Result<Slice> {
    let name = image.name.clone();
    let err = |why: String| format_err(path, format!("{name}: {why}"));
    let need = |v: Option<u32>, what: &str| v.ok_or_else(|| err(format!("no {what}")));
    let rows = need(uint(&image, tags::ROWS, "Rows", path)?, "Rows")?;
    let columns = need(uint(&image, tags::COLUMNS, "Columns", path)?, "Columns")?;
    let frames = frame_count(&image);
    let frame = image.frame.unwrap_or(0);
    check_transfer_syntax(path, &image)?;
    let samples = uint(&image, tags::SAMPLES_PER_PIXEL, "SamplesPerPixel", path)?.unwrap_or(1);
    let photometric = image.text(tags::PHOTOMETRIC_INTERPRETATION);
    if samples != 1 || !matches!(photometric.as_str(), "MONOCHROME1" | "MONOCHROME2") {
        return Err(err(format!(
            "PhotometricInterpretation {photometric:?} with {samples} samples per pixel; \
             volslice reads grey images only (MONOCHROME1 or MONOCHROME2)"
        )));
    }
    let bits_allocated = need(
        uint(&image, tags::BITS_ALLOCATED, "BitsAllocated", path)?,
        "BitsAllocated",
    )?;
    if bits_allocated != 8 && bits_allocated != 16 {
        return Err(err(format!(
            "BitsAllocated {bits_allocated}; volslice reads 8- and 16-bit samples"
        )));
    }
    let bits_stored =
        uint(&image, tags::BITS_STORED, "BitsStored", path)?.unwrap_or(bits_allocated);
    let high_bit =
        uint(&image, tags::HIGH_BIT, "HighBit", path)?.unwrap_or(bits_stored.saturating_sub(1));
    if bits_stored == 0
        || bits_stored > bits_allocated
        || high_bit >= bits_allocated
        || high_bit + 1 < bits_stored
    {
        return Err(err(format!(
            "BitsStored {bits_stored} and HighBit {high_bit} do not fit BitsAllocated \
             {bits_allocated}"
        )));
    }
    let signed = match uint(
        &image,
        tags::PIXEL_REPRESENTATION,
        "PixelRepresentation",
        path,
    )?
    .unwrap_or(0)
    {
        0 => false,
        1 => true,
        r => {
            return Err(err(format!(
                "PixelRepresentation {r}, not 0 (unsigned) or 1 (signed)"
            )))
        }
    };
    let one = |tag, what| -> Result<Option<f64>> {
        Ok(floats(&image, tag, what, 1, path)?.map(|v| v[0]))
    };
    let slope = one(tags::RESCALE_SLOPE, "RescaleSlope")?.unwrap_or(1.0);
    let intercept = one(tags::RESCALE_INTERCEPT, "RescaleIntercept")?.unwrap_or(0.0);
    if slope == 0.0 {
        return Err(err(
            "RescaleSlope is 0: every sample would be the intercept".into(),
        ));
    }
    // Every stored value (at most 16 bits) rescaled must be a finite f32 (issue 37: a slope of
    // 1e300 surfaced as "sample 60 is inf", naming neither the attribute nor the file).
    let reach = slope.abs() * 65536.0 + intercept.abs();
    if reach.is_nan() || reach >= f64::from(f32::MAX) {
        return Err(err(format!(
            "RescaleSlope {slope:e} and RescaleIntercept {intercept:e} take 16-bit samples past \
             the f32 range"
        )));
    }
    let pixel_spacing =
        floats(&image, tags::PIXEL_SPACING, "PixelSpacing", 2, path)?.map(|v| [v[0], v[1]]);
    if let Some(ps) = pixel_spacing {
        if ps.iter().any(|&s| s <= 0.0) {
            return Err(err(format!("PixelSpacing {ps:?} is not positive")));
        }
        // Checked before any test that scales by the pixel (issue 37: 1e20 was reported as
        // two slices at one position).
        if ps.iter().any(|&s| s.is_nan() || s > MAX_PIXEL_SPACING_MM) {
            return Err(err(format!(
                "PixelSpacing {ps:?} is beyond {MAX_PIXEL_SPACING_MM} mm per pixel"
            )));
        }
    }
    let iop = floats(
        &image,
        tags::IMAGE_ORIENTATION_PATIENT,
        "ImageOrientationPatient",
        6,
        path,
    )?
    .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let ipp = floats(
        &image,
        tags::IMAGE_POSITION_PATIENT,
        "ImagePositionPatient",
        3,
        path,
    )?
    .map(|v| [v[0], v[1], v[2]]);
    let narrow = |v: u32| v as u16;
    Ok(Slice {
        image,
        frame,
        frames,
        rows,
        columns,
        bits_allocated: narrow(bits_allocated),
        bits_stored: narrow(bits_stored),
        high_bit: narrow(high_bit),
        signed,
        photometric,
        slope,
        intercept,
        pixel_spacing,
        iop,
        ipp,
        position: 0.0,
    })
}

/// The geometry of a checked, sorted stack.
pub(super) struct Geometry {
    pub(super) spacing: [f64; 3],
    pub(super) orientation: Option<Orientation>,
}

/// An attribute's values for a message, or `none`.
pub(super) fn values<const N: usize>(v: Option<[f64; N]>) -> String {
    match v {
        Some(v) => format!("{v:?}"),
        None => "none".into(),
    }
}

pub(super) fn fmt3(v: DVec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

/// Checks the slices against the first, sorts them along the normal and finds the step.
pub(super) fn geometry(path: &Path, slices: &mut [Slice]) -> Result<Geometry> {
    let first = &slices[0];
    for s in &slices[1..] {
        let differ = |what: &str, a: String, b: String| {
            Err(format_err(
                path,
                format!(
                    "mixed {what} in one series: {} has {a}, {} has {b}",
                    first.image.name, s.image.name
                ),
            ))
        };
        if (s.columns, s.rows) != (first.columns, first.rows) {
            return differ(
                "image sizes (Columns x Rows)",
                format!("{}x{}", first.columns, first.rows),
                format!("{}x{}", s.columns, s.rows),
            );
        }
        let format = |s: &Slice| {
            format!(
                "{} bits {} {}",
                s.bits_allocated,
                if s.signed { "signed" } else { "unsigned" },
                s.photometric
            )
        };
        if format(s) != format(first) {
            return differ("pixel formats", format(first), format(s));
        }
        let close =
            |a: &[f64], b: &[f64], tol: f64| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol);
        match (first.pixel_spacing, s.pixel_spacing) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4 * a[0].max(a[1])) => {}
            (None, None) => {}
            (a, b) => return differ("PixelSpacing", values(a), values(b)),
        }
        match (first.iop, s.iop) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4) => {}
            (None, None) => {}
            (a, b) => {
                return differ(
                    "ImageOrientationPatient (slices of different planes)",
                    values(a),
                    values(b),
                )
            }
        }
    }
    let [row_spacing, col_spacing] = match first.pixel_spacing {
        Some(ps) => ps,
        None => {
            return Err(format_err(
                path,
                format!(
                    "{}: no PixelSpacing (0028,0030): the pixel size is unknown",
                    first.image.name
                ),
            ))
        }
    };
    let pixel = row_spacing.min(col_spacing);
    if slices.len() == 1 {
        let s = &slices[0];
        let one = |tag, what| -> Result<Option<f64>> {
            Ok(floats(&s.image, tag, what, 1, path)?.map(|v| v[0]))
        };
        let step = one(tags::SPACING_BETWEEN_SLICES, "SpacingBetweenSlices")?
            .filter(|&d| d > 0.0)
            .or(one(tags::SLICE_THICKNESS, "SliceThickness")?.filter(|&d| d > 0.0))
            .unwrap_or(1.0);
        let orientation = match (s.iop, s.ipp) {
            (Some(iop), Some(ipp)) => Some(orientation(path, &s.image.name, iop, ipp)?),
            _ => None,
        };
        return Ok(Geometry {
            spacing: [col_spacing, row_spacing, step],
            orientation,
        });
    }
    let need = |s: &Slice| -> Result<([f64; 6], [f64; 3])> {
        match (s.iop, s.ipp) {
            (Some(iop), Some(ipp)) => Ok((iop, ipp)),
            _ => Err(format_err(
                path,
                format!(
                    "{}: no ImageOrientationPatient or ImagePositionPatient, so the slices \
                     cannot be ordered",
                    s.image.name
                ),
            )),
        }
    };
    let (iop, _) = need(first)?;
    let row = DVec3::new(iop[0], iop[1], iop[2]);
    let col = DVec3::new(iop[3], iop[4], iop[5]);
    let normal = row.cross(col).normalize_or_zero();
    if normal == DVec3::ZERO || !normal.is_finite() {
        return Err(format_err(
            path,
            format!(
                "{}: ImageOrientationPatient {iop:?} has parallel or zero directions",
                first.image.name
            ),
        ));
    }
    for s in slices.iter_mut() {
        let (_, ipp) = need(s)?;
        s.position = DVec3::from_array(ipp).dot(normal);
    }
    slices.sort_by(|a, b| a.position.total_cmp(&b.position));
    let p0 = DVec3::from_array(slices[0].ipp.unwrap_or_default());
    for s in &slices[1..] {
        let d = DVec3::from_array(s.ipp.unwrap_or_default()) - p0;
        let along = d.dot(normal);
        let off = (d - along * normal).length();
        if off > IN_PLANE_TOLERANCE * pixel {
            return Err(format_err(
                path,
                format!(
                    "the slices are sheared (gantry tilt of {:.2} degrees?): {} at {} lies \
                     {off:.3} mm off the slice normal {} through {} at {} (more than a quarter \
                     pixel, {:.3} mm); volslice cannot stack a sheared grid as a box, resample \
                     the series first",
                    off.atan2(along.abs()).to_degrees(),
                    s.image.name,
                    fmt3(p0 + d),
                    fmt3(normal),
                    slices[0].image.name,
                    fmt3(p0),
                    IN_PLANE_TOLERANCE * pixel
                ),
            ));
        }
    }
    let gaps: Vec<f64> = slices
        .windows(2)
        .map(|w| w[1].position - w[0].position)
        .collect();
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let step = sorted[(sorted.len() - 1) / 2];
    let (rel, abs) = SLICE_GAP_TOLERANCE;
    let duplicate = 1e-3_f64.max(0.01 * pixel);
    for (n, &g) in gaps.iter().enumerate() {
        let (a, b) = (&slices[n], &slices[n + 1]);
        if g <= duplicate {
            return Err(format_err(
                path,
                format!(
                    "two slices at position {:.3} mm along the normal: {} and {} (a series of \
                     several volumes, such as time points or echoes, is not read)",
                    a.position, a.image.name, b.image.name
                ),
            ));
        }
    }
    let mut worst: Option<(usize, f64)> = None;
    for (n, &g) in gaps.iter().enumerate() {
        let off = (g - step).abs();
        if off > rel * step + abs && worst.is_none_or(|(_, w)| off > w) {
            worst = Some((n, off));
        }
        let missing = (g / step).round();
        let is_missing = missing >= 2.0 && (g - missing * step).abs() <= SLICE_JITTER_TOLERANCE * g;
        if off > SLICE_JITTER_TOLERANCE * step + abs || is_missing {
            let (a, b) = (&slices[n], &slices[n + 1]);
            let why = if is_missing {
                let k = missing as u64 - 1;
                if k == 1 {
                    "a slice is missing".to_string()
                } else {
                    format!("{k} slices are missing")
                }
            } else {
                format!(
                    "the spacing is not uniform (tolerance {}% of the step + {abs} mm)",
                    SLICE_JITTER_TOLERANCE * 100.0
                )
            };
            return Err(format_err(
                path,
                format!(
                    "slice gap of {g:.3} mm between positions {:.3} ({}) and {:.3} ({}) where the \
                     series steps {step:.3} mm: {why}",
                    a.position, a.image.name, b.position, b.image.name
                ),
            ));
        }
    }
    let n = slices.len();
    let mean = (slices[n - 1].position - slices[0].position) / (n - 1) as f64;
    if let Some((k, off)) = worst {
        log::warn!(
            "{}: the slice positions jitter: gaps differ from the step {step:.3} mm by up to \
             {off:.3} mm ({:.1}%, between {} and {}); read at the mean spacing {mean:.4} mm",
            path.display(),
            100.0 * off / step,
            slices[k].image.name,
            slices[k + 1].image.name
        );
    }
    let orientation = orientation(
        path,
        &slices[0].image.name,
        iop,
        slices[0].ipp.unwrap_or_default(),
    )?;
    Ok(Geometry {
        spacing: [col_spacing, row_spacing, mean],
        orientation: Some(orientation),
    })
}

pub(super) fn orientation(
    path: &Path,
    name: &str,
    iop: [f64; 6],
    ipp: [f64; 3],
) -> Result<Orientation> {
    let row = DVec3::new(iop[0], iop[1], iop[2]);
    let col = DVec3::new(iop[3], iop[4], iop[5]);
    let normal = row.cross(col).normalize_or_zero();
    Orientation::from_lps([row.to_array(), col.to_array(), normal.to_array()], ipp)
        .map_err(|e| in_field(path, &format!("{name}: ImageOrientationPatient {iop:?}"), e))
}
