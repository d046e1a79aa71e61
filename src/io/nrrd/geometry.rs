//! Spacing and orientation from the header's space fields.

use super::*;

/// Spacing of the three spatial axes, from `space directions` or `spacings`.
pub(super) fn spacing(path: &Path, h: &Header, dimension: usize, first: usize) -> Result<[f64; 3]> {
    let axis_name = |i: usize| ["x", "y", "z"][i - first];
    let mut out = [1.0; 3];
    if let Some(text) = &h.space_directions {
        let dirs = parse_directions(path, text)?;
        if dirs.len() != dimension {
            return Err(format_err(
                path,
                format!(
                    "`space directions: {text}` has {} entries but `dimension` is {dimension}",
                    dirs.len()
                ),
            ));
        }
        for i in first..dimension {
            let Some(v) = &dirs[i] else {
                return Err(format_err(
                    path,
                    format!(
                        "`space directions` gives `none` for axis {i}, the {} axis of the volume; \
                         a spatial axis needs a direction vector",
                        axis_name(i)
                    ),
                ));
            };
            // Scaled so the squares neither overflow nor underflow (1e-160 stays 1e-160, not
            // the subnormal square's root, and 1e200 is not infinite).
            let m = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
            let norm = if m > 0.0 && m.is_finite() {
                m * v.iter().map(|c| (c / m) * (c / m)).sum::<f64>().sqrt()
            } else {
                v.iter().map(|c| c * c).sum::<f64>().sqrt()
            };
            if !(norm.is_finite() && norm > 0.0) {
                return Err(format_err(
                    path,
                    format!(
                        "`space directions`: the vector of the {} axis has length {norm}; \
                         spacing must be finite and positive",
                        axis_name(i)
                    ),
                ));
            }
            out[i - first] = norm;
        }
    } else if let Some(text) = &h.spacings {
        let values: Vec<&str> = text.split_whitespace().collect();
        if values.len() != dimension {
            return Err(format_err(
                path,
                format!(
                    "`spacings: {text}` has {} entries but `dimension` is {dimension}",
                    values.len()
                ),
            ));
        }
        for i in first..dimension {
            let s: f64 = values[i].parse().map_err(|_| {
                format_err(
                    path,
                    format!("`spacings: {text}`: `{}` is not a number", values[i]),
                )
            })?;
            let s = s.abs();
            if !(s.is_finite() && s > 0.0) {
                return Err(format_err(
                    path,
                    format!(
                        "`spacings: {text}`: the {} spacing is {}; it must be finite and \
                         positive",
                        axis_name(i),
                        values[i]
                    ),
                ));
            }
            out[i - first] = s;
        }
    } else {
        log::warn!(
            "{}: no `space directions` or `spacings`; assuming spacing 1 along each axis",
            path.display()
        );
    }
    Ok(out)
}

/// The patient frames NRRD names in `space`, as the signs that take their x and y to RAS.
pub(super) fn patient_space(name: &str) -> Option<(f64, f64)> {
    let base = name.trim().to_lowercase();
    let base = base.strip_suffix("-time").unwrap_or(&base);
    match base {
        "right-anterior-superior" | "ras" => Some((1.0, 1.0)),
        "left-anterior-superior" | "las" => Some((-1.0, 1.0)),
        "left-posterior-superior" | "lps" => Some((-1.0, -1.0)),
        _ => None,
    }
}

/// The spaces NRRD names that are not patient frames (lower case).
const OTHER_SPACES: [&str; 6] = [
    "scanner-xyz",
    "3d-right-handed",
    "3d-left-handed",
    "scanner-xyz-time",
    "3d-right-handed-time",
    "3d-left-handed-time",
];

/// The volume's orientation: from `space directions` (unit vectors of the spatial axes) and
/// `space origin` (zero when absent) where `space` names a patient frame (RAS, LAS or LPS,
/// converted to RAS). Other spaces (`scanner-xyz`, `3D-right-handed`, ...) and headers without
/// `space directions` carry no patient frame: `None`, the grid rendered as stored.
pub(super) fn orientation(path: &Path, h: &Header, first: usize) -> Result<Option<Orientation>> {
    let (Some(space), Some(text)) = (&h.space, &h.space_directions) else {
        return Ok(None);
    };
    let Some((sx, sy)) = patient_space(space) else {
        if !OTHER_SPACES.contains(&space.trim().to_lowercase().as_str()) {
            // A typo (`right_anterior_superior`) would silently drop the orientation.
            return Err(format_err(
                path,
                format!(
                    "`space: {space}` is not a space NRRD names: the patient frames are \
                     right-anterior-superior (RAS), left-anterior-superior (LAS) and \
                     left-posterior-superior (LPS), the others {} (each also with -time)",
                    OTHER_SPACES
                        .iter()
                        .filter(|s| !s.ends_with("-time"))
                        .copied()
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        log::info!(
            "{}: `space: {space}` is not a patient frame; the grid is rendered as stored",
            path.display()
        );
        return Ok(None);
    };
    let to_ras = |v: &[f64]| [sx * v[0], sy * v[1], v[2]];
    let dirs = parse_directions(path, text)?;
    let mut axes = [[0.0; 3]; 3];
    for (a, axis) in axes.iter_mut().enumerate() {
        // `spacing` has checked that each spatial axis has a vector of finite non-zero length.
        let Some(v) = dirs.get(first + a).and_then(Option::as_ref) else {
            return Ok(None);
        };
        if v.len() != 3 {
            return Err(format_err(
                path,
                format!(
                    "`space: {space}` is 3-D but the `space directions` vectors have {} \
                     components",
                    v.len()
                ),
            ));
        }
        let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
        *axis = to_ras(&v.iter().map(|c| c / norm).collect::<Vec<f64>>());
    }
    let origin = match &h.space_origin {
        None => [0.0; 3],
        Some(text) => {
            let v = parse_directions(path, text)
                .ok()
                .and_then(|d| match d.as_slice() {
                    [Some(v)] if v.len() == 3 => Some(to_ras(v)),
                    _ => None,
                })
                .ok_or_else(|| {
                    format_err(
                        path,
                        format!("`space origin: {text}` is not one vector `(x,y,z)`"),
                    )
                })?;
            if !v.iter().all(|c| c.is_finite()) {
                return Err(format_err(
                    path,
                    format!("`space origin: {text}` has a component that is not finite"),
                ));
            }
            v
        }
    };
    Orientation::from_ras(axes, origin)
        .map(Some)
        .map_err(|e| in_field(path, &format!("`space directions: {text}`"), e))
}

/// `(1,0,0) (0,2,0) none ...` into one entry per axis.
pub(super) fn parse_directions(path: &Path, text: &str) -> Result<Vec<Option<Vec<f64>>>> {
    let bad = |why: &str| format_err(path, format!("`space directions: {text}`: {why}"));
    let mut out = Vec::new();
    let mut rest = text.trim_start();
    while !rest.is_empty() {
        if let Some(after) = rest.strip_prefix("none") {
            out.push(None);
            rest = after.trim_start();
        } else if let Some(after) = rest.strip_prefix('(') {
            let close = after
                .find(')')
                .ok_or_else(|| bad("a vector lacks its closing `)`"))?;
            let v = after[..close]
                .split(',')
                .map(|c| {
                    c.trim()
                        .parse::<f64>()
                        .map_err(|_| bad(&format!("`{}` is not a number", c.trim())))
                })
                .collect::<Result<Vec<f64>>>()?;
            out.push(Some(v));
            rest = after[close + 1..].trim_start();
        } else {
            return Err(bad("each entry must be `(x,y,z)` or `none`"));
        }
    }
    let lens: Vec<usize> = out.iter().flatten().map(Vec::len).collect();
    if lens.windows(2).any(|w| w[0] != w[1]) {
        return Err(bad(
            "the vectors do not all have the same number of components",
        ));
    }
    Ok(out)
}
