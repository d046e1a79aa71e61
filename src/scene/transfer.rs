//! Transfer functions: scalar (data units) to linear RGB and opacity.

use std::path::Path;

use crate::error::{Error, Result};
use crate::scene::optics;

/// One control point of a piecewise-linear transfer function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlPoint {
    /// Scalar value in data units.
    pub value: f64,
    /// Linear RGB emission, each in `[0, 1]`.
    pub color: [f64; 3],
    /// Opacity of a segment of length [`TransferFunction::opacity_unit_distance`], in `[0, 1]`.
    pub opacity: f64,
}

/// A piecewise-linear transfer function in data units.
///
/// Below the first point and above the last, the end points' values hold. Two points with the
/// same value make a step. The opacity of a point is the opacity of a segment of length
/// `opacity_unit_distance` (world units); `None` means the smallest voxel spacing of the volume
/// it is used with.
///
/// ```
/// # fn main() -> volslice::Result<()> {
/// use volslice::TransferFunction;
/// let tf = TransferFunction::from_json(r#"{"points": [[0, 0,0,0, 0], [255, 1,1,1, 0.5]]}"#)?;
/// let (rgb, a) = tf.eval(127.5);
/// assert!((a - 0.25).abs() < 1e-12 && (rgb[0] - 0.5).abs() < 1e-12);
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct TransferFunction {
    points: Vec<ControlPoint>,
    opacity_unit_distance: Option<f64>,
    version: TfVersion,
}

/// Equal points and opacity unit distance (whatever the [`TfVersion`]).
impl PartialEq for TransferFunction {
    fn eq(&self, other: &TransferFunction) -> bool {
        self.points == other.points && self.opacity_unit_distance == other.opacity_unit_distance
    }
}

/// Which transfer function something was derived from: each function made (parsed, built or
/// given another opacity unit distance) has its own, and its clones share it. What the
/// renderers derive from a function (the GPU table, the pre-integration table, the skip
/// distances and occupied boxes, the classification choice) is cached under it, so a frame
/// compares one number, not the control points; a function rebuilt with the same points is
/// derived again once (correct, only not free).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct TfVersion(u64);

impl TfVersion {
    fn next() -> TfVersion {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        TfVersion(NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TfJson {
    points: Vec<Vec<f64>>,
    #[serde(default)]
    opacity_unit_distance: Option<f64>,
}

impl TransferFunction {
    /// A transfer function from control points sorted by value.
    pub fn new(
        points: Vec<ControlPoint>,
        opacity_unit_distance: Option<f64>,
    ) -> Result<TransferFunction> {
        let bad = |m: String| Err(Error::InvalidTransferFunction(m));
        if points.is_empty() {
            return bad("it has no control points".into());
        }
        for (i, p) in points.iter().enumerate() {
            if !p.value.is_finite() {
                return bad(format!("point {i} has value {}", p.value));
            }
            let comps = [p.color[0], p.color[1], p.color[2], p.opacity];
            if comps.iter().any(|c| !(0.0..=1.0).contains(c)) {
                return bad(format!(
                    "point {i} (value {}) has colour/opacity {comps:?}; each must lie in [0, 1]",
                    p.value
                ));
            }
            if i > 0 && p.value < points[i - 1].value {
                return bad(format!(
                    "points are not sorted: point {i} has value {} after {}",
                    p.value,
                    points[i - 1].value
                ));
            }
        }
        if let Some(d) = opacity_unit_distance {
            if !(d.is_finite() && d > 0.0) {
                return bad(format!(
                    "opacity_unit_distance is {d}; it must be finite and positive"
                ));
            }
        }
        Ok(TransferFunction {
            points,
            opacity_unit_distance,
            version: TfVersion::next(),
        })
    }

    /// Its version: what caches of what it classifies compare.
    pub(crate) fn version(&self) -> TfVersion {
        self.version
    }

    /// Parses the JSON form `{"points": [[value, r, g, b, a], ...], "opacity_unit_distance": D}`.
    pub fn from_json(text: &str) -> Result<TransferFunction> {
        // serde_json quotes the text (an unknown field's name): escaped like the readers'
        // messages, so a message stays one readable line whatever the file holds.
        let raw: TfJson = serde_json::from_str(text).map_err(|e| {
            Error::InvalidTransferFunction(format!(
                "bad JSON: {}",
                crate::files::quote(&e.to_string())
            ))
        })?;
        let mut points = Vec::with_capacity(raw.points.len());
        for (i, p) in raw.points.iter().enumerate() {
            let &[value, r, g, b, a] = p.as_slice() else {
                return Err(Error::InvalidTransferFunction(format!(
                    "point {i} has {} numbers; each point is [value, r, g, b, a]",
                    p.len()
                )));
            };
            points.push(ControlPoint {
                value,
                color: [r, g, b],
                opacity: a,
            });
        }
        TransferFunction::new(points, raw.opacity_unit_distance)
    }

    /// Parses the JSON form from bytes, as a file holds it: [`from_json_file`] without the file
    /// system. More than [`MAX_JSON_BYTES`] bytes, or bytes that are not UTF-8, are refused.
    ///
    /// [`from_json_file`]: TransferFunction::from_json_file
    pub fn from_json_bytes(bytes: &[u8]) -> Result<TransferFunction> {
        let bad = |m: String| Err(Error::InvalidTransferFunction(m));
        if bytes.len() as u64 > MAX_JSON_BYTES {
            return bad(too_big(bytes.len() as u64));
        }
        match std::str::from_utf8(bytes) {
            Ok(text) => TransferFunction::from_json(text),
            Err(e) => bad(format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.valid_up_to()
            )),
        }
    }

    /// Reads the JSON form from a file (see [`from_json_bytes`]); messages name the file.
    ///
    /// Only a regular file is opened (a FIFO or a device would block or never end), and one
    /// over [`MAX_JSON_BYTES`] is refused, before and while reading (a file that grows).
    ///
    /// [`from_json_bytes`]: TransferFunction::from_json_bytes
    pub fn from_json_file(path: impl AsRef<Path>) -> Result<TransferFunction> {
        use std::io::Read;
        let path = path.as_ref();
        let in_file =
            |m: String| Error::InvalidTransferFunction(format!("{}: {m}", path.display()));
        let (file, len) = crate::files::open_regular_as(path, "transfer functions", in_file)?;
        if len > MAX_JSON_BYTES {
            return Err(in_file(too_big(len)));
        }
        let mut bytes = Vec::new();
        file.take(MAX_JSON_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| Error::io(path, e))?;
        TransferFunction::from_json_bytes(&bytes).map_err(|e| match e {
            Error::InvalidTransferFunction(m) => in_file(m),
            other => other,
        })
    }

    /// The JSON form.
    pub fn to_json(&self) -> String {
        let pts: Vec<[f64; 5]> = self
            .points
            .iter()
            .map(|p| [p.value, p.color[0], p.color[1], p.color[2], p.opacity])
            .collect();
        let mut v = serde_json::json!({ "points": pts });
        if let Some(d) = self.opacity_unit_distance {
            v["opacity_unit_distance"] = d.into();
        }
        v.to_string()
    }

    /// A greyscale ramp from `(lo, transparent black)` to `(hi, white with opacity max_opacity)`.
    pub fn ramp(lo: f64, hi: f64, max_opacity: f64) -> Result<TransferFunction> {
        TransferFunction::new(
            vec![
                ControlPoint {
                    value: lo,
                    color: [0.0; 3],
                    opacity: 0.0,
                },
                ControlPoint {
                    value: hi,
                    color: [1.0; 3],
                    opacity: max_opacity,
                },
            ],
            None,
        )
    }

    /// The control points.
    pub fn points(&self) -> &[ControlPoint] {
        &self.points
    }

    /// The opacity unit distance as given (`None`: the volume's smallest spacing).
    pub fn opacity_unit_distance(&self) -> Option<f64> {
        self.opacity_unit_distance
    }

    /// Returns a copy with another opacity unit distance.
    pub fn with_opacity_unit_distance(self, d: Option<f64>) -> Result<TransferFunction> {
        TransferFunction::new(self.points, d)
    }

    /// Colour and opacity (for the opacity unit distance) at a value in data units. NaN gives
    /// the first point's, as values below the first point do.
    pub fn eval(&self, v: f64) -> ([f64; 3], f64) {
        let p = &self.points;
        let first = p[0];
        let last = p[p.len() - 1];
        // NaN compares false both ways, and would find no segment below.
        if v.is_nan() || v <= first.value {
            return (first.color, first.opacity);
        }
        if v >= last.value {
            return (last.color, last.opacity);
        }
        // First point with value > v; v > first.value guarantees i >= 1.
        let i = p.partition_point(|q| q.value <= v);
        let (a, b) = (p[i - 1], p[i]);
        let t = fraction(v, a.value, b.value);
        let l = |x: f64, y: f64| x + (y - x) * t;
        (
            [
                l(a.color[0], b.color[0]),
                l(a.color[1], b.color[1]),
                l(a.color[2], b.color[2]),
            ],
            l(a.opacity, b.opacity),
        )
    }

    /// The largest opacity of any point.
    pub fn max_opacity(&self) -> f64 {
        self.points.iter().map(|p| p.opacity).fold(0.0, f64::max)
    }

    /// Samples the function into a lookup table for the GPU.
    ///
    /// Entry `i` of `n` holds the function at `lo + i (hi - lo) / (n - 1)`: linear RGB, and in
    /// the fourth channel the extinction per world unit, `-ln(1 - a) / d0`, so shaders need no
    /// `pow` and opaque points stay opaque at any step (`d0` is the resolved opacity unit
    /// distance). Extinction is capped at [`MAX_EXTINCTION`] times `1 / d0`.
    pub fn lut(&self, lo: f64, hi: f64, n: usize, d0: f64) -> Vec<[f32; 4]> {
        let n = n.max(2);
        (0..n)
            .map(|i| {
                let t = i as f64 / (n - 1) as f64;
                let v = if hi > lo && (hi - lo).is_finite() {
                    lo + (hi - lo) * t
                } else if hi > lo {
                    // The range overflows (-1e308..1e308): this form cannot, and ordinary
                    // ranges keep the exact form above.
                    lo * (1.0 - t) + hi * t
                } else {
                    lo
                };
                let (c, a) = self.eval(v);
                let sigma = optics::extinction(a, d0).min(MAX_EXTINCTION / d0);
                [c[0] as f32, c[1] as f32, c[2] as f32, sigma as f32]
            })
            .collect()
    }

    /// Intervals of values `[lo, hi]` where the opacity is zero... used for empty-space skipping:
    /// true when the function is zero on the whole closed interval `[lo, hi]`.
    pub fn is_transparent_on(&self, lo: f64, hi: f64) -> bool {
        if self.eval(lo).1 > 0.0 || self.eval(hi).1 > 0.0 {
            return false;
        }
        !self
            .points
            .iter()
            .any(|p| p.value > lo && p.value < hi && p.opacity > 0.0)
    }
}

/// Where `v` lies between `a < v < b`, in `(0, 1)`, without overflow: when `b - a` exceeds
/// the largest f64 (points at -1e308 and 1e308), the same fraction is computed from halves,
/// which cannot overflow; otherwise the plain form, so ordinary points keep exact results.
fn fraction(v: f64, a: f64, b: f64) -> f64 {
    let d = b - a;
    let t = if d.is_finite() {
        (v - a) / d
    } else {
        (v * 0.5 - a * 0.5) / (b * 0.5 - a * 0.5)
    };
    t.clamp(0.0, 1.0)
}

/// Extinction cap in units of `1 / d0`: `-ln(1 - a)` for `a = 1 - e^-64`. A segment one
/// thousandth of `d0` long still gets opacity `1 - e^-0.064`; anything at least `d0 / 8` is
/// opaque to f32 precision.
pub const MAX_EXTINCTION: f64 = 64.0;

/// The refusal of `n` bytes of JSON, more than [`MAX_JSON_BYTES`].
fn too_big(n: u64) -> String {
    format!("{n} bytes; a transfer-function file may hold at most {MAX_JSON_BYTES} bytes")
}

/// The largest transfer-function JSON [`TransferFunction::from_json_file`] and
/// [`TransferFunction::from_json_bytes`] read (16 MiB: far more than any table of points needs).
pub const MAX_JSON_BYTES: u64 = 16 << 20;

/// Transfer-function presets for CT-like and MRI-like data.
pub mod presets {
    use super::{ControlPoint, TfVersion, TransferFunction};
    use crate::scene::histogram::Histogram;
    use crate::scene::volume::Volume;

    fn tf(points: &[[f64; 5]]) -> TransferFunction {
        let points = points
            .iter()
            .map(|&[value, r, g, b, opacity]| ControlPoint {
                value,
                color: [r, g, b],
                opacity,
            })
            .collect();
        // The tables below are sorted and in range, so this cannot fail; fall back to a ramp
        // rather than panic if someone edits them badly.
        TransferFunction::new(points, None).unwrap_or_else(|_| ramp_fallback())
    }

    fn ramp_fallback() -> TransferFunction {
        TransferFunction {
            points: vec![
                ControlPoint {
                    value: 0.0,
                    color: [0.0; 3],
                    opacity: 0.0,
                },
                ControlPoint {
                    value: 1.0,
                    color: [1.0; 3],
                    opacity: 1.0,
                },
            ],
            opacity_unit_distance: None,
            version: TfVersion::next(),
        }
    }

    /// CT in Hounsfield units: air and fat transparent, soft tissue faint and warm, bone
    /// nearly opaque and white.
    pub fn ct() -> TransferFunction {
        tf(&[
            [-1000.0, 0.0, 0.0, 0.0, 0.0],
            [-200.0, 0.0, 0.0, 0.0, 0.0],
            [-100.0, 0.55, 0.25, 0.15, 0.0],
            [40.0, 0.8, 0.4, 0.3, 0.02],
            [150.0, 0.9, 0.6, 0.45, 0.03],
            [300.0, 0.95, 0.9, 0.8, 0.4],
            [1000.0, 1.0, 1.0, 0.95, 0.9],
            [3000.0, 1.0, 1.0, 1.0, 0.95],
        ])
    }

    /// MRI over a value range `[lo, hi]`: the darkest tenth (background, noise) transparent,
    /// soft tissue faint, the brightest structures more opaque.
    pub fn mri(lo: f64, hi: f64) -> TransferFunction {
        let at = |f: f64| lo + f * (hi - lo);
        if hi <= lo {
            return tf(&[[lo, 1.0, 1.0, 1.0, 0.1]]);
        }
        tf(&[
            [at(0.0), 0.0, 0.0, 0.0, 0.0],
            [at(0.12), 0.0, 0.0, 0.0, 0.0],
            [at(0.3), 0.7, 0.45, 0.35, 0.02],
            [at(0.6), 0.95, 0.85, 0.75, 0.12],
            [at(1.0), 1.0, 1.0, 1.0, 0.5],
        ])
    }

    /// The quantiles [`for_volume`] places the [`mri`] preset between: the 1st and the 99.5th
    /// percentile of the samples. A volume's extremes are often a few voxels (a bright
    /// vessel, a marker, a saturated edge) that would squeeze the tissue into the preset's
    /// transparent tenth; percentiles follow where the samples are.
    pub const MRI_QUANTILES: (f64, f64) = (0.01, 0.995);

    /// The preset that suits a volume: [`ct`] when its values look like Hounsfield units
    /// (signed, reaching below -500 and above 200: HU are absolute, so the preset stays where
    /// the tissues are), otherwise [`mri`] between the [`MRI_QUANTILES`] of its samples (exact
    /// for integer samples; for f32, from 4096 bins over the value range, each end within
    /// 1/4096 of the range), or over its whole range where those coincide.
    pub fn for_volume(v: &Volume) -> TransferFunction {
        match choose(v, &Histogram::of_values(v, HISTOGRAM_BINS)) {
            Choice::Ct => ct(),
            Choice::Mri { lo, hi } => mri(lo, hi),
        }
    }

    /// Bins of the histogram [`for_volume`] places [`mri`] by, for f32 samples (integer
    /// samples get one bin per value).
    pub const HISTOGRAM_BINS: usize = 4096;

    /// Which preset [`for_volume`] takes, and where.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub enum Choice {
        /// [`ct`], in Hounsfield units.
        Ct,
        /// [`mri`] over `[lo, hi]`.
        Mri {
            /// Where the preset starts (the 1st percentile).
            lo: f64,
            /// Where it ends (the 99.5th percentile).
            hi: f64,
        },
    }

    /// [`for_volume`]'s choice for `v`, given `v`'s histogram
    /// ([`Histogram::of_values`] with [`HISTOGRAM_BINS`]; `volslice inspect` reports from the
    /// same one).
    pub fn choose(v: &Volume, histogram: &Histogram) -> Choice {
        choose_for_range(v.value_range(), histogram)
    }

    /// [`choose`] for a volume of value range `(lo, hi)` (a distributed frame knows the
    /// whole volume's range and histogram, not the volume).
    pub fn choose_for_range((lo, hi): (f64, f64), histogram: &Histogram) -> Choice {
        if lo < -500.0 && hi > 200.0 {
            return Choice::Ct;
        }
        let (qlo, qhi) = (
            histogram.quantile(MRI_QUANTILES.0),
            histogram.quantile(MRI_QUANTILES.1),
        );
        if qhi > qlo {
            Choice::Mri { lo: qlo, hi: qhi }
        } else {
            Choice::Mri { lo, hi }
        }
    }

    /// A preset by name: `ct`, or `mri` (over `[lo, hi]`).
    pub fn by_name(name: &str, lo: f64, hi: f64) -> crate::Result<TransferFunction> {
        match name {
            "ct" => Ok(ct()),
            "mri" => Ok(mri(lo, hi)),
            _ => Err(crate::Error::param(
                "preset",
                format!("unknown transfer-function preset {name:?}; use ct or mri"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_a_version_and_each_function_made_has_its_own() {
        let a = TransferFunction::ramp(0.0, 1.0, 0.5).unwrap();
        let b = TransferFunction::ramp(0.0, 1.0, 0.5).unwrap();
        assert_eq!(a.clone().version(), a.version());
        // Equal points, equal functions, but derived data is not shared between them.
        assert_eq!(a, b);
        assert_ne!(a.version(), b.version());
        let c = a.clone().with_opacity_unit_distance(Some(2.0)).unwrap();
        assert_ne!(c, a);
        assert_ne!(c.version(), a.version());
    }

    #[test]
    fn eval_interpolates_and_clamps() {
        let tf = TransferFunction::from_json(
            r#"{"points": [[10, 0,0,0, 0], [20, 1,0.5,0, 1], [20, 0,0,1, 0.2], [30, 0,0,1, 0.2]]}"#,
        )
        .unwrap();
        assert_eq!(tf.eval(0.0).1, 0.0);
        assert!((tf.eval(15.0).1 - 0.5).abs() < 1e-12);
        assert_eq!(tf.eval(25.0).0, [0.0, 0.0, 1.0]);
        assert_eq!(tf.eval(99.0).1, 0.2);
        assert!(tf.is_transparent_on(0.0, 10.0));
        assert!(!tf.is_transparent_on(0.0, 10.5));
    }

    #[test]
    fn bad_json_is_named() {
        for (text, needle) in [
            (r#"{"points": []}"#, "no control points"),
            (r#"{"points": [[1, 0, 0, 0]]}"#, "4 numbers"),
            (r#"{"points": [[5, 0,0,0,0], [1, 0,0,0,0]]}"#, "not sorted"),
            (r#"{"points": [[5, 0,0,0,1.5]]}"#, "[0, 1]"),
            (
                r#"{"points": [[5, 0,0,0,1]], "opacity_unit_distance": 0}"#,
                "opacity_unit_distance",
            ),
            (r#"{"pts": []}"#, "bad JSON"),
        ] {
            let e = TransferFunction::from_json(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
