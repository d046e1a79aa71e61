//! Label maps (segmentations): volumes whose samples are categories, not measurements.
//!
//! Trilinear filtering of label values invents labels that are not there (between label 1
//! and label 3 a sample reads 2), so a label map is sampled differently, on every method, the
//! reference first ([`label_sample`], twin `label_sample` in `shaders/volume3d.wgsl` and
//! `stack_label` in `shaders/axis_aligned.wgsl`): at a point, each label's indicator (1 on its
//! voxels, 0 elsewhere) is interpolated trilinearly from the 8 voxels around it, and the
//! label whose indicator is largest wins (ties to the smaller value). The winner is always
//! the label of one of those 8 voxels, so no sample shows a label that does not occur where
//! it is; the boundary between two labels is where their interpolated indicators are equal,
//! a smooth surface through the cells, not voxel blocks. A label map is classified by a
//! categorical transfer function ([`LabelTable`]: a colour, opacity and visibility per label),
//! post-classified (a slab between two labels is not a linear ramp, so pre-integration does
//! not apply), and drawn in composite mode.

use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::scene::transfer::{ControlPoint, TransferFunction};
use crate::scene::volume::{ScalarData, Volume};

/// Refuses what a label map, or a scene with an overlay ([`crate::scene::overlay`]), is not
/// drawn with: another mode than composite (the projections and isosurfaces of a label field
/// are not defined here), or pre-integration asked for by name (`Auto` is post-classified
/// for labels). `Ok` for scalar volumes without an overlay.
pub fn check_scene(
    scene: &crate::scene::Scene,
    classification: crate::scene::classification::ClassificationChoice,
) -> Result<()> {
    let what = match (scene.volume().is_labels(), scene.overlay().is_some()) {
        (_, true) => "a scene with an overlay (--overlay)",
        (true, false) => "a label map",
        (false, false) => return Ok(()),
    };
    if *scene.mode() != crate::scene::mode::RenderMode::Composite {
        return Err(Error::Unsupported(format!(
            "{what} renders in composite mode only, not --mode {}",
            scene.mode().name()
        )));
    }
    if classification.fixed().is_some_and(|c| c.is_preintegrated()) {
        return Err(Error::param(
            "classification",
            format!(
                "{what} is post-classified (a slab between two labels is no linear ramp); \
                 use --classification auto or post"
            ),
        ));
    }
    Ok(())
}

/// How a volume's samples are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum VolumeKind {
    /// Measurements (CT, MRI, microscopy): sampled trilinearly.
    #[default]
    Scalar,
    /// Categories (a segmentation): sampled by the winning label ([`label_sample`]).
    Labels,
}

/// The most distinct values a volume may have to be taken for a label map without being told
/// (`--labels auto`).
pub const MAX_AUTO_LABELS: usize = 64;

/// The widest span of label values (largest minus smallest) a label map may have: the GPU
/// transfer-function table holds one entry per label at this span (4096 entries).
pub const MAX_LABEL_SPAN: f64 = 4094.0;

/// The label at box-frame point `p` of `volume` ([`Volume::sample`] for a label map): the
/// label of the 8 voxels around `p` whose trilinearly interpolated indicator is largest, ties
/// to the smaller value; clamp-to-edge, as trilinear sampling is.
pub fn label_sample(volume: &Volume, p: DVec3) -> f64 {
    let (labels, weights) = cell(volume, p);
    winner(&labels, &weights)
}

/// The trilinearly interpolated indicator of `label` at box-frame point `p` (the summed
/// weight of the 8 voxels around `p` that hold it), clamp-to-edge: 1 inside the label, 0 away
/// from it, smooth across its boundary.
pub fn indicator(volume: &Volume, p: DVec3, label: f64) -> f64 {
    let (labels, weights) = cell(volume, p);
    labels
        .iter()
        .zip(weights)
        .filter(|(l, _)| **l == label)
        .map(|(_, w)| w)
        .sum()
}

/// The normal a label map shades by at `p`: the gradient of the winning label's
/// [`indicator`] by central differences one voxel apart along each axis, in indicator units
/// per world unit (a label boundary's normal, pointing into the label; zero inside a region).
/// Twin of `volume_gradient`'s label branch in `shaders/volume3d.wgsl` and `shade_slice`'s in
/// `shaders/axis_aligned.wgsl`.
pub fn indicator_gradient(volume: &Volume, p: DVec3) -> DVec3 {
    let label = label_sample(volume, p);
    let h = volume.spacing();
    let d = |e: DVec3| indicator(volume, p + e, label) - indicator(volume, p - e, label);
    DVec3::new(d(DVec3::X * h.x), d(DVec3::Y * h.y), d(DVec3::Z * h.z)) / (2.0 * h)
}

/// The 8 voxels around box-frame point `p`: their labels and trilinear weights.
fn cell(volume: &Volume, p: DVec3) -> ([f64; 8], [f64; 8]) {
    let dims = volume.dims();
    let g = (p - volume.box_min()) / volume.spacing() - DVec3::splat(0.5);
    let mut i0 = [0u32; 3];
    let mut i1 = [0u32; 3];
    let mut f = [0f64; 3];
    for a in 0..3 {
        let c = g[a].clamp(0.0, f64::from(dims[a] - 1));
        let fl = c.floor();
        i0[a] = fl as u32;
        i1[a] = (i0[a] + 1).min(dims[a] - 1);
        f[a] = c - fl;
    }
    let mut labels = [0f64; 8];
    let mut weights = [0f64; 8];
    for c in 0..8 {
        let pick = |a: usize| (c >> a) & 1 == 1;
        let idx = [0, 1, 2].map(|a| if pick(a) { i1[a] } else { i0[a] });
        labels[c] = volume.voxel(idx[0], idx[1], idx[2]);
        weights[c] = (0..3)
            .map(|a| if pick(a) { f[a] } else { 1.0 - f[a] })
            .product();
    }
    (labels, weights)
}

/// The label of `labels` whose summed weight is largest, ties to the smaller label.
fn winner(labels: &[f64; 8], weights: &[f64; 8]) -> f64 {
    let mut best = (f64::NEG_INFINITY, f64::INFINITY);
    for &l in labels {
        let w: f64 = labels
            .iter()
            .zip(weights)
            .filter(|(m, _)| **m == l)
            .map(|(_, w)| w)
            .sum();
        if w > best.0 || (w == best.0 && l < best.1) {
            best = (w, l);
        }
    }
    best.1
}

/// The distinct values of `volume` with their voxel counts, ascending, when every sample is
/// an integer and there are at most `max` of them (`None` otherwise).
pub fn label_counts(volume: &Volume, max: usize) -> Option<Vec<(i64, u64)>> {
    fn count<T: Copy>(
        v: &[T],
        key: impl Fn(T) -> Option<i64>,
        max: usize,
    ) -> Option<Vec<(i64, u64)>> {
        let mut counts: Vec<(i64, u64)> = Vec::new();
        let mut last: Option<(i64, usize)> = None;
        for &x in v {
            let k = key(x)?;
            // Runs of one value are the common case in a label map.
            if let Some((lk, li)) = last {
                if lk == k {
                    counts[li].1 += 1;
                    continue;
                }
            }
            let i = match counts.binary_search_by_key(&k, |c| c.0) {
                Ok(i) => i,
                Err(i) => {
                    if counts.len() == max {
                        return None;
                    }
                    counts.insert(i, (k, 0));
                    i
                }
            };
            counts[i].1 += 1;
            last = Some((k, i));
        }
        Some(counts)
    }
    match volume.data() {
        ScalarData::U8(v) => count(v, |x| Some(i64::from(x)), max),
        ScalarData::U16(v) => count(v, |x| Some(i64::from(x)), max),
        ScalarData::I16(v) => count(v, |x| Some(i64::from(x)), max),
        ScalarData::F32(v) => count(
            v,
            |x| (x.fract() == 0.0 && x.abs() < 1e9).then_some(x as i64),
            max,
        ),
    }
}

/// Whether `volume` is unmistakably a label map: integer samples, 2 to [`MAX_AUTO_LABELS`]
/// distinct values spanning at most [`MAX_LABEL_SPAN`], and piecewise constant (at least 3 in
/// 4 voxels equal their +x neighbour; a scan quantised to few levels changes value far more
/// often). What `--labels auto` (the default) decides by.
pub fn looks_like_labels(volume: &Volume) -> bool {
    let Some(counts) = label_counts(volume, MAX_AUTO_LABELS) else {
        return false;
    };
    let span = counts.last().map_or(0, |c| c.0) - counts.first().map_or(0, |c| c.0);
    if counts.len() < 2 || span as f64 > MAX_LABEL_SPAN {
        return false;
    }
    // The samples held, x fastest: each voxel against its +x neighbour within a row.
    let data = volume.data();
    let nx = volume.held().dims()[0] as usize;
    let (mut same, mut pairs) = (0u64, 0u64);
    for i in (0..data.len()).filter(|i| i % nx != 0) {
        pairs += 1;
        if data.get(i) == data.get(i - 1) {
            same += 1;
        }
    }
    pairs > 0 && same * 4 >= pairs * 3
}

/// The table `--labels auto` colours `volume` with, or `None` where it takes the volume for
/// a scalar one: a segmentation's own table (`segments`, from its header:
/// [`crate::io::read_segment_table`]), else [`LabelTable::default_for`] where the file said
/// it is a label map (a NIfTI intent, [`Volume::is_labels`]) or it [`looks_like_labels`]. The viewer's dropped files and the web page decide by it, as the
/// command line's default does.
pub fn auto_table(volume: &Volume, segments: Option<LabelTable>) -> Result<Option<LabelTable>> {
    match segments {
        Some(table) => Ok(Some(table)),
        None if volume.is_labels() || looks_like_labels(volume) => {
            LabelTable::default_for(volume).map(Some)
        }
        None => Ok(None),
    }
}

/// Whether a volume is taken for a label map: `--labels auto|on|off`, Python's
/// `kind="auto"|"labels"|"scalar"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LabelsChoice {
    /// A label map where [`auto_table`] takes it for one.
    Auto,
    /// Always a label map.
    On,
    /// Never a label map.
    Off,
}

/// The table `volume` is coloured by as `choice` says, or `None` for a scalar volume: the
/// file `table_file` (`--labels-table`, [`LabelTable::from_file`]) where given, else the
/// segmentation's own `segments`, else [`LabelTable::default_for`]; `Auto` takes the volume
/// for a label map as [`auto_table`] does. A table file for a volume not taken for a label
/// map (`Off`, or `Auto` on one [`auto_table`] leaves scalar) is refused.
pub fn table_for(
    volume: &Volume,
    choice: LabelsChoice,
    segments: Option<LabelTable>,
    table_file: Option<&Path>,
) -> Result<Option<LabelTable>> {
    match (choice, table_file) {
        (LabelsChoice::Off, None) => Ok(None),
        (LabelsChoice::Auto, None) => auto_table(volume, segments),
        (LabelsChoice::On, None) => match segments {
            Some(table) => Ok(Some(table)),
            None => LabelTable::default_for(volume).map(Some),
        },
        (LabelsChoice::Auto, Some(path)) if auto_table(volume, segments)?.is_some() => {
            LabelTable::from_file(path).map(Some)
        }
        (LabelsChoice::On, Some(path)) => LabelTable::from_file(path).map(Some),
        (_, Some(path)) => Err(Error::param(
            "labels-table",
            format!(
                "{} applies to a label map, and this volume is not taken for one (`--labels \
                 on`, Python's `kind=\"labels\"`, takes it for one)",
                path.display()
            ),
        )),
    }
}

/// One label of a [`LabelTable`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LabelEntry {
    /// The label's value in the volume.
    pub value: i64,
    /// Its name, where known.
    #[serde(default)]
    pub name: Option<String>,
    /// Linear RGB in `[0, 1]`.
    pub color: [f64; 3],
    /// Opacity per opacity unit distance, in `[0, 1]`.
    pub opacity: f64,
    /// Drawn at all.
    #[serde(default = "visible_default")]
    pub visible: bool,
}

fn visible_default() -> bool {
    true
}

/// The categorical transfer function of a label map: a colour, opacity and visibility per
/// label value; values it does not list are transparent.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelTable {
    entries: Vec<LabelEntry>,
}

/// The default opacity of a visible label, per opacity unit distance (the smallest spacing):
/// a structure shows as a translucent surface a few voxels deep.
pub const DEFAULT_LABEL_OPACITY: f64 = 0.5;

impl LabelTable {
    /// A table from its entries (any order). Refused: two entries for one value, a colour or
    /// opacity outside `[0, 1]`, values spanning more than [`MAX_LABEL_SPAN`].
    pub fn new(mut entries: Vec<LabelEntry>) -> Result<LabelTable> {
        entries.sort_by_key(|e| e.value);
        for w in entries.windows(2) {
            if w[0].value == w[1].value {
                return Err(Error::param(
                    "labels-table",
                    format!("label {} is listed twice", w[0].value),
                ));
            }
        }
        for e in &entries {
            let comps = [e.color[0], e.color[1], e.color[2], e.opacity];
            if comps.iter().any(|c| !(0.0..=1.0).contains(c)) {
                return Err(Error::param(
                    "labels-table",
                    format!(
                        "label {} has colour/opacity {comps:?}; each must lie in [0, 1]",
                        e.value
                    ),
                ));
            }
        }
        if let (Some(a), Some(b)) = (entries.first(), entries.last()) {
            // In i128: values from a file may lie i64::MAX apart and more (a wrapped i64
            // difference would pass the check).
            if (i128::from(b.value) - i128::from(a.value)) as f64 > MAX_LABEL_SPAN {
                return Err(Error::param(
                    "labels-table",
                    format!(
                        "labels {} .. {} span more than {MAX_LABEL_SPAN}",
                        a.value, b.value
                    ),
                ));
            }
        }
        Ok(LabelTable { entries })
    }

    /// The default table for the labels of `volume` (see [`label_counts`]): the background (0
    /// where present, else the most common value on the volume's faces) invisible, every
    /// other label in a distinct colour of a qualitative palette at
    /// [`DEFAULT_LABEL_OPACITY`]. Refused: a volume whose samples are not integers or that has
    /// more than `MAX_LABEL_SPAN + 1` distinct values.
    pub fn default_for(volume: &Volume) -> Result<LabelTable> {
        let counts = label_counts(volume, MAX_LABEL_SPAN as usize + 1).ok_or_else(|| {
            Error::param(
                "labels",
                format!(
                    "the volume's samples are not integers, or more than {} distinct: not a label map",
                    MAX_LABEL_SPAN as usize + 1
                ),
            )
        })?;
        let background = if counts.iter().any(|c| c.0 == 0) {
            0
        } else {
            border_mode(volume).unwrap_or(counts[0].0)
        };
        let mut colour = 0;
        let entries = counts
            .iter()
            .map(|&(value, _)| {
                let visible = value != background;
                let color = if visible {
                    colour += 1;
                    palette(colour - 1)
                } else {
                    [0.0; 3]
                };
                LabelEntry {
                    value,
                    name: None,
                    color,
                    opacity: DEFAULT_LABEL_OPACITY,
                    visible,
                }
            })
            .collect();
        LabelTable::new(entries)
    }

    /// Reads a table: CSV (`value,name,r,g,b,a,visible` per line, a header line allowed, name
    /// and visible optional: `value,,r,g,b,a`) or JSON (`[{"value": 1, "name": "liver",
    /// "color": [r, g, b], "opacity": a, "visible": true}, ...]`), by the file's extension.
    pub fn from_file(path: impl AsRef<Path>) -> Result<LabelTable> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| Error::Io {
            path: path.to_path_buf(),
            error,
        })?;
        let bad = |m: String| Error::param("labels-table", format!("{}: {m}", path.display()));
        let is_json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        if is_json {
            let entries: Vec<LabelEntry> =
                serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
            return LabelTable::new(entries).map_err(|e| bad(e.to_string()));
        }
        let mut entries = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if n == 0 && f[0].parse::<f64>().is_err() {
                continue; // a header
            }
            if !(6..=7).contains(&f.len()) {
                return Err(bad(format!(
                    "line {}: {} fields; want value,name,r,g,b,a[,visible]",
                    n + 1,
                    f.len()
                )));
            }
            let num = |i: usize| {
                f[i].parse::<f64>()
                    .map_err(|_| bad(format!("line {}: {:?} is not a number", n + 1, f[i])))
            };
            let value = f[0]
                .parse::<i64>()
                .map_err(|_| bad(format!("line {}: {:?} is not a label value", n + 1, f[0])))?;
            let visible = match f.get(6).copied() {
                None | Some("") | Some("1") | Some("true") | Some("yes") => true,
                Some("0") | Some("false") | Some("no") => false,
                Some(v) => {
                    return Err(bad(format!(
                        "line {}: visible {v:?} is not true/false/1/0",
                        n + 1
                    )))
                }
            };
            entries.push(LabelEntry {
                value,
                name: (!f[1].is_empty()).then(|| f[1].to_string()),
                color: [num(2)?, num(3)?, num(4)?],
                opacity: num(5)?,
                visible,
            });
        }
        if entries.is_empty() {
            return Err(bad("no labels".into()));
        }
        LabelTable::new(entries).map_err(|e| bad(e.to_string()))
    }

    /// The entries, ascending by value.
    pub fn entries(&self) -> &[LabelEntry] {
        &self.entries
    }

    /// The entry of label `value`, if the table lists it.
    pub fn entry(&self, value: i64) -> Option<&LabelEntry> {
        self.entries
            .binary_search_by_key(&value, |e| e.value)
            .ok()
            .map(|i| &self.entries[i])
    }

    /// The table with label `value`'s entry changed by `edit` (its value kept), checked as
    /// [`LabelTable::new`] checks. Refused: a value the table does not list, a colour or
    /// opacity outside `[0, 1]`.
    pub fn edited(&self, value: i64, edit: impl FnOnce(&mut LabelEntry)) -> Result<LabelTable> {
        let Ok(i) = self.entries.binary_search_by_key(&value, |e| e.value) else {
            return Err(Error::param(
                "label",
                format!("{value} is not in the label table"),
            ));
        };
        let mut entries = self.entries.clone();
        edit(&mut entries[i]);
        entries[i].value = value;
        LabelTable::new(entries)
    }

    /// The table as CSV, the form [`LabelTable::from_file`] reads back exactly (a header line,
    /// then `value,name,r,g,b,a,visible` per label, numbers written to round-trip). A name's
    /// commas become spaces (the CSV has no quoting).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("value,name,r,g,b,a,visible\n");
        for e in &self.entries {
            let name = e
                .name
                .as_deref()
                .unwrap_or("")
                .replace([',', '\n', '\r'], " ");
            let [r, g, b] = e.color;
            out.push_str(&format!(
                "{},{},{r:?},{g:?},{b:?},{:?},{}\n",
                e.value,
                name.trim(),
                e.opacity,
                e.visible
            ));
        }
        out
    }

    /// The categorical transfer function: each visible label's colour and opacity on
    /// `[value - 1/2, value + 1/2]`, transparent elsewhere (steps, so that a label's own value
    /// is classified as exactly its colour on the CPU and in the GPU table, whose entries
    /// are less than a label apart: [`MAX_LABEL_SPAN`]).
    pub fn transfer_function(&self) -> Result<TransferFunction> {
        let mut points = Vec::new();
        let clear = |v: f64| ControlPoint {
            value: v,
            color: [0.0; 3],
            opacity: 0.0,
        };
        for e in &self.entries {
            let v = e.value as f64;
            let (color, opacity) = if e.visible {
                (e.color, e.opacity)
            } else {
                ([0.0; 3], 0.0)
            };
            points.push(clear(v - 0.5));
            points.push(ControlPoint {
                value: v - 0.5,
                color,
                opacity,
            });
            points.push(ControlPoint {
                value: v + 0.5,
                color,
                opacity,
            });
            points.push(clear(v + 0.5));
        }
        if points.is_empty() {
            points.push(clear(0.0));
        }
        TransferFunction::new(points, None)
    }
}

/// The most common value on the volume's six faces.
fn border_mode(volume: &Volume) -> Option<i64> {
    let [nx, ny, nz] = volume.dims();
    let mut counts: std::collections::BTreeMap<i64, u64> = Default::default();
    let mut add = |i, j, k| *counts.entry(volume.voxel(i, j, k) as i64).or_default() += 1;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1 {
                    add(i, j, k);
                }
            }
        }
    }
    counts.into_iter().max_by_key(|c| c.1).map(|c| c.0)
}

/// Colour `i` of a qualitative palette: hues a golden angle apart, alternating in lightness,
/// as linear RGB.
fn palette(i: usize) -> [f64; 3] {
    let h = (i as f64 * 0.618_033_988_749_895).fract() * 6.0;
    let (s, v) = if i % 2 == 0 {
        (0.7, 0.95)
    } else {
        (0.55, 0.75)
    };
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    // sRGB-looking steps to linear, as the presets' colours are linear.
    [r + m, g + m, b + m].map(|u: f64| u.powf(2.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_labels() -> Volume {
        // x < 4: label 1, x >= 4: label 3, along an 8x2x2 bar.
        let data: Vec<u8> = (0..32).map(|i| if i % 8 < 4 { 1 } else { 3 }).collect();
        Volume::new([8, 2, 2], [1.0; 3], ScalarData::U8(data)).unwrap()
    }

    #[test]
    fn the_winning_label_never_invents_one() {
        let v = two_labels();
        for i in 0..=80 {
            let x = -4.0 + 0.1 * f64::from(i);
            let l = label_sample(&v, DVec3::new(x, 0.0, 0.0));
            assert!(l == 1.0 || l == 3.0, "x = {x}: {l}");
            // Trilinear reads 2 on the boundary; the winner switches there.
            let want = if x < 0.0 { 1.0 } else { 3.0 };
            if (x - 0.0).abs() > 1e-9 {
                assert_eq!(l, want, "x = {x}");
            }
        }
        assert_eq!(v.sample(DVec3::ZERO), 2.0);
    }

    #[test]
    fn counts_detection_and_tables() {
        let v = two_labels();
        assert_eq!(label_counts(&v, 8), Some(vec![(1, 16), (3, 16)]));
        assert_eq!(label_counts(&v, 1), None);
        assert!(looks_like_labels(&v));
        let smooth: Vec<f32> = (0..512).map(|i| i as f32 * 0.5).collect();
        let s = Volume::new([8, 8, 8], [1.0; 3], ScalarData::F32(smooth)).unwrap();
        assert!(!looks_like_labels(&s));
        let t = LabelTable::default_for(&v).unwrap();
        assert_eq!(auto_table(&v, None).unwrap().as_ref(), Some(&t));
        assert_eq!(auto_table(&s, None).unwrap(), None);
        let given = LabelTable::new(Vec::new()).unwrap();
        assert_eq!(auto_table(&s, Some(given.clone())).unwrap(), Some(given));
        // No 0: the background is the faces' most common value (both 16; the smaller wins).
        assert_eq!(t.entries().len(), 2);
        let tf = t.transfer_function().unwrap();
        let (c1, a1) = tf.eval(1.0);
        let (_, a2) = tf.eval(2.0);
        let (c3, a3) = tf.eval(3.0);
        assert_eq!(a2, 0.0);
        assert!(a1 == 0.0 || a3 == 0.0, "one of the two is the background");
        assert!(c1 != c3 || a1 == a3);
        let dup = LabelEntry {
            value: 1,
            name: None,
            color: [1.0; 3],
            opacity: 1.0,
            visible: true,
        };
        assert!(LabelTable::new(vec![dup.clone(), dup]).is_err());
    }

    #[test]
    fn tables_from_csv_and_json() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("t.csv");
        std::fs::write(
            &csv,
            "value,name,r,g,b,a,visible\n1,liver,1,0,0,0.5,true\n2,,0,1,0,1,0\n",
        )
        .unwrap();
        let t = LabelTable::from_file(&csv).unwrap();
        assert_eq!(t.entries()[0].name.as_deref(), Some("liver"));
        assert!(!t.entries()[1].visible);
        let json = dir.path().join("t.json");
        std::fs::write(
            &json,
            r#"[{"value": 5, "color": [0, 0, 1], "opacity": 0.2}]"#,
        )
        .unwrap();
        assert_eq!(LabelTable::from_file(&json).unwrap().entries()[0].value, 5);
        // Written as CSV and read back: the same table (names' commas become spaces).
        let edited = t
            .edited(2, |e| {
                e.name = Some("a, b".into());
                e.color = [0.1, 1.0 / 3.0, 0.7];
                e.visible = true;
            })
            .unwrap();
        assert_eq!(edited.entry(2).unwrap().color[1], 1.0 / 3.0);
        assert!(t.entry(3).is_none());
        assert!(t
            .edited(3, |_| {})
            .unwrap_err()
            .to_string()
            .contains("label"));
        assert!(t.edited(1, |e| e.opacity = 2.0).is_err());
        std::fs::write(&csv, edited.to_csv()).unwrap();
        let back = LabelTable::from_file(&csv).unwrap();
        assert_eq!(back.entry(2).unwrap().name.as_deref(), Some("a  b"));
        let fixed = edited.edited(2, |e| e.name = Some("a  b".into())).unwrap();
        assert_eq!(back, fixed);
        std::fs::write(&csv, t.to_csv()).unwrap();
        assert_eq!(LabelTable::from_file(&csv).unwrap(), t);
        for bad in [
            "1,a,2,0,0,1\n",
            "1,a,1,0,0\n",
            "1,a,1,0,0,1,maybe\n",
            "1.5,a,1,0,0,1\n2,b,1,0,0,1\n",
        ] {
            std::fs::write(&csv, bad).unwrap();
            let e = LabelTable::from_file(&csv).unwrap_err().to_string();
            assert!(e.contains("labels-table"), "{bad}: {e}");
        }
    }

    /// `--labels` and a table file: the file where the volume is taken for a label map, the
    /// default or nothing without one, and a file for a scalar volume refused by name.
    #[test]
    fn table_for_follows_the_choice_and_the_file() {
        let v = two_labels();
        let scalar = Volume::new(
            [8, 2, 2],
            [1.0; 3],
            ScalarData::F32((0..32).map(|i| i as f32 * 0.37).collect()),
        )
        .unwrap();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("t.csv");
        std::fs::write(&file, "1,one,1,0,0,1\n").unwrap();
        let from_file = LabelTable::from_file(&file).unwrap();
        let default = LabelTable::default_for(&v).unwrap();
        let f = Some(file.as_path());
        assert_eq!(table_for(&v, LabelsChoice::Off, None, None).unwrap(), None);
        assert_eq!(
            table_for(&v, LabelsChoice::Auto, None, None).unwrap(),
            Some(default.clone())
        );
        assert_eq!(
            table_for(&v, LabelsChoice::On, None, None).unwrap(),
            Some(default)
        );
        assert_eq!(
            table_for(&scalar, LabelsChoice::Auto, None, None).unwrap(),
            None
        );
        for choice in [LabelsChoice::Auto, LabelsChoice::On] {
            assert_eq!(
                table_for(&v, choice, None, f).unwrap(),
                Some(from_file.clone())
            );
        }
        for (vol, choice) in [(&v, LabelsChoice::Off), (&scalar, LabelsChoice::Auto)] {
            let e = table_for(vol, choice, None, f).unwrap_err().to_string();
            assert!(
                e.contains("labels-table") && e.contains("applies to a label map"),
                "{e}"
            );
        }
    }

    /// Values i64::MAX and more apart are refused by their span (their i64 difference
    /// overflowed: a panic with overflow checks, a wrapped span that passed without them).
    #[test]
    fn extreme_label_values_span_too_far() {
        let entry = |value| LabelEntry {
            value,
            name: None,
            color: [1.0; 3],
            opacity: 0.5,
            visible: true,
        };
        for (a, b) in [(i64::MIN, i64::MAX), (-1, i64::MAX), (i64::MIN, 0)] {
            let e = LabelTable::new(vec![entry(a), entry(b)])
                .unwrap_err()
                .to_string();
            assert!(e.contains("span more than"), "{a}, {b}: {e}");
        }
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("far.csv");
        std::fs::write(
            &csv,
            "-9223372036854775808,a,1,0,0,1\n9223372036854775807,b,0,1,0,1\n",
        )
        .unwrap();
        let e = LabelTable::from_file(&csv).unwrap_err().to_string();
        assert!(e.contains("span more than"), "{e}");
    }
}
