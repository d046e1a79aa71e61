//! Level of detail for multiscale OME-Zarr stores (feature `zarr`): for one view, read the
//! coarsest level whose voxels project to at most a given number of pixels, and of that level
//! only the voxels the view can see, within a CPU memory budget. A store larger than memory
//! renders this way whenever the part of it the view needs at the level it needs fits.
//!
//! **The choice.** The camera is fitted to level 0's box, exactly as for level 0 read whole.
//! The part of the box the view can see is the box (or the user's crop of it) clipped by the
//! view's four side planes (a convex polytope; its vertices are the points where three of the
//! ten planes meet inside all of them). A pixel spans `2 half_height / height` world units
//! under parallel projection and that times the depth under perspective, taken at the
//! polytope's nearest vertex (the largest pixel footprint any visible voxel has is not needed:
//! the nearest voxels are the ones that must not be coarser than a pixel). A level's voxel
//! size is its longest side. The level read is the coarsest whose voxels project to at most
//! [`LevelOfDetail::max_voxel_px`] pixels there (level 0 always qualifies; `0` asks for it).
//! If that level's visible window (with an apron of two voxels, for trilinear samples and
//! central-difference gradients) holds more bytes than [`LevelOfDetail::cpu_budget`], the next
//! coarser level is taken, and the [`ViewRead`] says so; if no level fits, the read is refused
//! with the bytes each level's window needs.
//!
//! **Geometry.** Every level is placed over level 0's box: its spacing is level 0's extent
//! over its own dims. For dims divisible by the level's factor this is its scale exactly; for
//! others (a last odd voxel its own block) voxel centres move by less than one voxel of the
//! level, less than [`LevelOfDetail::max_voxel_px`] pixels on screen. The window is returned
//! as a [`Volume`] holding only it ([`Volume::from_window`]); [`ViewPlan::scene`] crops the
//! scene to [`ViewPlan::region`] ([`crate::Scene::with_view_window`]), whose faces other than
//! the user's crop lie outside the view, so every visible ray reads what it would read of the
//! whole level.
//!
//! The CPU reference renders what it is given: measured against `--lod-error 0` (level 0), the
//! LOD error is an artifact like any other (`examples/lod.rs`).

use std::path::Path;
use std::sync::Arc;

use glam::{DMat3, DVec3, DVec4};

use super::zarr::level_geometry;
use super::{OmeZarrInfo, ZarrSelection};
use crate::error::{Error, Result};
use crate::scene::camera::{Camera, CameraFrame};
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::{Volume, VoxelBox};
use crate::scene::Scene;

/// How a multiscale store is read for a view ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelOfDetail {
    /// The most pixels a voxel of the level read may span on screen at the nearest visible
    /// point (`--lod-error`, default 1; 0: the finest level).
    pub max_voxel_px: f64,
    /// The most bytes of samples read (`--cpu-memory-budget`).
    pub cpu_budget: u64,
    /// Whether only the part of the level the view sees is read (a still image); `false`
    /// reads the level whole within the crop (a viewer, whose camera moves).
    pub view_window: bool,
}

impl Default for LevelOfDetail {
    /// One pixel, and [`default_cpu_budget`].
    fn default() -> LevelOfDetail {
        LevelOfDetail {
            max_voxel_px: 1.0,
            cpu_budget: default_cpu_budget(),
            view_window: true,
        }
    }
}

/// Half the machine's memory (Linux: `MemTotal` of `/proc/meminfo`), or 4 GiB where it cannot
/// be read: what a read by level of detail may hold by default.
pub fn default_cpu_budget() -> u64 {
    super::proc_kb_bytes("/proc/meminfo", "MemTotal").map_or(4 << 30, |b| b / 2)
}

/// What [`plan_view`] chose: a level, and the window of it to read.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewPlan {
    /// The level read (0: the finest).
    pub level: usize,
    /// The store's levels.
    pub levels: usize,
    /// The level's dims (x, y, z).
    pub dims: [u32; 3],
    /// Its spacing, placed over level 0's box (see the [module docs](self)).
    pub spacing: [f64; 3],
    /// Its voxels read: the view's window of it (within the crop), with an apron.
    pub window: VoxelBox,
    /// The region the scene is cropped to: `window` (the crop's faces are the user's crop
    /// where given; the others lie outside the view).
    pub region: VoxelBox,
    /// The user's crop in the level's voxels (the whole level without one): the box the
    /// image is of.
    pub crop: VoxelBox,
    /// Whether `window` is the view's ([`LevelOfDetail::view_window`]) or the crop.
    pub view_window: bool,
    /// How many pixels one of its voxels spans at the nearest visible point.
    pub voxel_px: f64,
    /// The same for level 0.
    pub finest_voxel_px: f64,
    /// Level 0's smallest spacing: the length a transfer function without its own
    /// `opacity_unit_distance` defines its opacities for, at every level (so that a coarser
    /// level is not more opaque).
    pub finest_min_spacing: f64,
    /// The bytes of samples the window holds.
    pub bytes: u64,
    /// The finer level whose window would have met `max_voxel_px` but exceeded the budget,
    /// with its bytes, if the budget made the choice coarser.
    pub over_budget: Option<(usize, u64)>,
}

/// A view's read of a multiscale store ([`read_ome_zarr_for_view`]).
#[derive(Clone, Debug)]
pub struct ViewRead {
    /// The window read, a volume of the level's dims holding only it.
    pub volume: Volume,
    /// What was chosen.
    pub plan: ViewPlan,
    /// The default transfer function (`presets::for_volume`) of the coarsest level, where
    /// it fits in the budget beside the window (the window's value range is then widened to
    /// that level's), else of the window.
    pub default_tf: TransferFunction,
}

impl ViewPlan {
    /// One line for logs: the level, its voxel on screen, the window and its bytes.
    pub fn describe(&self) -> String {
        let w = self.window;
        let mut s = format!(
            "level {} of {} ({}x{}x{} voxels; one spans {:.3} px, level 0's {:.3} px), window \
             {w} ({:.1} MiB)",
            self.level,
            self.levels,
            self.dims[0],
            self.dims[1],
            self.dims[2],
            self.voxel_px,
            self.finest_voxel_px,
            self.bytes as f64 / (1u64 << 20) as f64,
        );
        if let Some((l, b)) = self.over_budget {
            s += &format!(
                "; level {l} would need {:.1} MiB, over the CPU memory budget",
                b as f64 / (1u64 << 20) as f64
            );
        }
        s
    }

    /// The scene of `volume` (the window read, as [`ViewRead::volume`], perhaps made a label
    /// map) with `tf`: cropped to [`ViewPlan::region`], and `tf`'s opacities defined for level
    /// 0's voxels where it does not say for what length (else a coarser level's larger
    /// spacing would make the same function more opaque).
    pub fn scene(&self, volume: impl Into<Arc<Volume>>, tf: TransferFunction) -> Result<Scene> {
        let scene = Scene::new(volume, at_level0_unit(&tf, self.finest_min_spacing)?);
        match self.view_window {
            true => scene.with_view_window(self.region, self.crop),
            // The level whole within the crop: a crop as any other.
            false => scene.with_crop(self.region),
        }
    }

    /// The plan as JSON (for `--stats`).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "level": self.level,
            "levels": self.levels,
            "dims": self.dims,
            "window": {"lo": self.window.lo, "hi": self.window.hi},
            "voxel_px": self.voxel_px,
            "finest_voxel_px": self.finest_voxel_px,
            "bytes": self.bytes,
            "over_budget": self.over_budget.map(|(l, b)| serde_json::json!({"level": l, "bytes": b})),
        })
    }
}

/// A plane `n . p + d >= 0`.
type Plane = DVec4;

/// The half-spaces of the box `[lo, hi]`.
fn box_planes(lo: DVec3, hi: DVec3) -> [Plane; 6] {
    [
        DVec4::new(1.0, 0.0, 0.0, -lo.x),
        DVec4::new(-1.0, 0.0, 0.0, hi.x),
        DVec4::new(0.0, 1.0, 0.0, -lo.y),
        DVec4::new(0.0, -1.0, 0.0, hi.y),
        DVec4::new(0.0, 0.0, 1.0, -lo.z),
        DVec4::new(0.0, 0.0, -1.0, hi.z),
    ]
}

/// The four side planes of the view (`-w <= x, y <= w` in clip space).
fn view_planes(frame: &CameraFrame) -> [Plane; 4] {
    let m = frame.view_proj;
    let (r0, r1, r3) = (m.row(0), m.row(1), m.row(3));
    [r3 + r0, r3 - r0, r3 + r1, r3 - r1].map(|p| {
        let n = p.truncate().length();
        if n > 0.0 {
            p / n
        } else {
            p
        }
    })
}

/// The vertices of the convex polytope the box `[lo, hi]` and the view's side planes bound
/// (empty where the view misses the box).
pub fn visible_vertices(frame: &CameraFrame, lo: DVec3, hi: DVec3) -> Vec<DVec3> {
    let planes: Vec<Plane> = box_planes(lo, hi)
        .into_iter()
        .chain(view_planes(frame))
        .collect();
    let scale = (hi - lo).max_element().max(f64::MIN_POSITIVE);
    let eps = 1e-9 * scale;
    let mut out = Vec::new();
    for i in 0..planes.len() {
        for j in i + 1..planes.len() {
            for k in j + 1..planes.len() {
                let (a, b, c) = (planes[i], planes[j], planes[k]);
                let m = DMat3::from_cols(a.truncate(), b.truncate(), c.truncate()).transpose();
                if m.determinant().abs() < 1e-12 {
                    continue;
                }
                let p = m.inverse() * -DVec3::new(a.w, b.w, c.w);
                if p.is_finite() && planes.iter().all(|q| q.truncate().dot(p) + q.w >= -eps) {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// The world length one pixel spans at the nearest of `vertices` (a visible polytope's):
/// `2 half_height / height` under parallel projection, and that times the nearest vertex's
/// depth under perspective (at least the near plane's: the eye inside what it sees, or
/// nothing seen).
fn pixel_at_nearest(frame: &CameraFrame, vertices: &[DVec3]) -> f64 {
    let per_depth = 2.0 * frame.half_height / f64::from(frame.height);
    if !frame.perspective {
        return per_depth;
    }
    let depth = vertices
        .iter()
        .map(|v| (*v - frame.eye).dot(frame.forward))
        .fold(f64::INFINITY, f64::min);
    per_depth * depth.max(frame.near)
}

/// `tf` with its opacities defined for `finest_min_spacing` (level 0's smallest spacing)
/// where it does not say for what length, so that a coarser level's larger spacing does not
/// make the same function more opaque.
fn at_level0_unit(tf: &TransferFunction, finest_min_spacing: f64) -> Result<TransferFunction> {
    match tf.opacity_unit_distance() {
        Some(_) => Ok(tf.clone()),
        None => tf
            .clone()
            .with_opacity_unit_distance(Some(finest_min_spacing)),
    }
}

/// Chooses the level and window a view needs ([module docs](self)), from the levels' dims
/// (x, y, z; finest first), level 0's spacing, the bytes per sample, the camera frame (fitted
/// to level 0's box, in its box frame), the user's crop in level 0's voxels, and `lod`.
pub fn plan_view(
    levels: &[[u32; 3]],
    spacing0: [f64; 3],
    sample_bytes: u64,
    frame: &CameraFrame,
    crop: Option<VoxelBox>,
    lod: LevelOfDetail,
) -> Result<ViewPlan> {
    if !(lod.max_voxel_px.is_finite() && lod.max_voxel_px >= 0.0) {
        return Err(Error::param(
            "lod-error",
            format!(
                "{} pixels: give a finite number >= 0 (0: the finest level)",
                lod.max_voxel_px
            ),
        ));
    }
    if lod.cpu_budget == 0 {
        return Err(Error::param(
            "cpu-memory-budget",
            "0 bytes: give 1 MiB or more",
        ));
    }
    let Some(&d0) = levels.first() else {
        return Err(Error::param("levels", "the store has no levels"));
    };
    let whole = VoxelBox::whole(d0);
    let crop = crop.unwrap_or(whole);
    if crop.is_empty() || !whole.contains_box(&crop) {
        return Err(Error::param(
            "crop",
            format!("{crop} is empty or reaches past level 0's {d0:?} voxels"),
        ));
    }
    let s0 = DVec3::from_array(spacing0);
    let extent = DVec3::from_array(d0.map(f64::from)) * s0;
    let box_min = -0.5 * extent;
    let lo = box_min + DVec3::from_array(crop.lo.map(f64::from)) * s0;
    let hi = box_min + DVec3::from_array(crop.hi.map(f64::from)) * s0;
    let vertices = visible_vertices(frame, lo, hi);
    // The world length one pixel spans at the nearest visible point.
    let pixel = pixel_at_nearest(frame, &vertices);
    let spacing_of = |d: [u32; 3]| {
        let s = extent / DVec3::from_array(d.map(f64::from));
        s.to_array()
    };
    let voxel_px = |d: [u32; 3]| spacing_of(d).into_iter().fold(0.0, f64::max) / pixel;
    // Level l's window: the visible vertices in its voxels, with an apron of 2, within the
    // crop (scaled to the level, outward).
    let crop_of = |d: [u32; 3]| -> VoxelBox {
        let f = [0, 1, 2].map(|a| f64::from(d[a]) / f64::from(d0[a]));
        VoxelBox {
            lo: [0, 1, 2].map(|a| (f64::from(crop.lo[a]) * f[a]).floor() as u32),
            hi: [0, 1, 2].map(|a| ((f64::from(crop.hi[a]) * f[a]).ceil() as u32).min(d[a])),
        }
    };
    let window_of = |d: [u32; 3]| -> VoxelBox {
        let crop_l = crop_of(d);
        if !lod.view_window {
            return crop_l;
        }
        if vertices.is_empty() {
            // Nothing visible: one voxel, so that the scene stays a volume.
            return VoxelBox {
                lo: crop_l.lo,
                hi: crop_l.lo.map(|v| v + 1),
            };
        }
        let s = spacing_of(d);
        let mut wlo = [i64::MAX; 3];
        let mut whi = [i64::MIN; 3];
        for v in &vertices {
            for a in 0..3 {
                let u = (v[a] - box_min[a]) / s[a] - 0.5;
                wlo[a] = wlo[a].min(u.floor() as i64 - 2);
                whi[a] = whi[a].max(u.floor() as i64 + 1 + 1 + 2);
            }
        }
        VoxelBox {
            lo: [0, 1, 2]
                .map(|a| wlo[a].clamp(i64::from(crop_l.lo[a]), i64::from(crop_l.hi[a] - 1)) as u32),
            hi: [0, 1, 2]
                .map(|a| whi[a].clamp(i64::from(crop_l.lo[a] + 1), i64::from(crop_l.hi[a])) as u32),
        }
    };
    let finest_voxel_px = voxel_px(d0);
    // The coarsest level that is fine enough (level 0 always is).
    let wanted = match vertices.is_empty() && lod.view_window {
        // Nothing visible: the coarsest level's one voxel.
        true => levels.len() - 1,
        false => (0..levels.len())
            .rev()
            .find(|&l| l == 0 || voxel_px(levels[l]) <= lod.max_voxel_px)
            .unwrap_or(0),
    };
    let mut over_budget = None;
    for (l, &d) in levels.iter().enumerate().skip(wanted) {
        let window = window_of(d);
        let bytes = window.voxel_count() * sample_bytes;
        if bytes <= lod.cpu_budget {
            return Ok(ViewPlan {
                level: l,
                levels: levels.len(),
                dims: d,
                spacing: spacing_of(d),
                window,
                region: window,
                crop: crop_of(d),
                view_window: lod.view_window,
                voxel_px: voxel_px(d),
                finest_voxel_px,
                finest_min_spacing: s0.min_element(),
                bytes,
                over_budget,
            });
        }
        over_budget.get_or_insert((l, bytes));
    }
    let needs: Vec<String> = levels
        .iter()
        .enumerate()
        .skip(wanted)
        .map(|(l, &d)| {
            format!(
                "level {l}: {:.1} MiB",
                (window_of(d).voxel_count() * sample_bytes) as f64 / (1u64 << 20) as f64
            )
        })
        .collect();
    Err(Error::param(
        "cpu-memory-budget",
        format!(
            "{:.1} MiB holds no level's view of the volume ({}); raise the budget or zoom in",
            lod.cpu_budget as f64 / (1u64 << 20) as f64,
            needs.join(", ")
        ),
    ))
}

/// A frame drawn from several levels ([`plan_levels`]): boxes of level 0's box, each read
/// from the coarsest level its nearest visible point allows, in front-to-back order for the
/// view they were planned for.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelsPlan {
    /// The parts, front to back.
    pub parts: Vec<LevelPart>,
    /// Voxels per side of the bricks the parts are drawn through (`Bricking::brick_size`,
    /// `--brick-size`): every part's faces lie on its level's bricks.
    pub brick: u32,
    /// Voxels of level 0 per side of the cells a part is made of: the unit the level may
    /// change at.
    pub cell: [u32; 3],
    /// The store's levels.
    pub levels: usize,
    /// Level 0's smallest spacing (see [`ViewPlan::finest_min_spacing`]).
    pub finest_min_spacing: f64,
    /// The bytes of samples the parts' windows hold, together.
    pub bytes: u64,
    /// The one-level plan of the same view (what it replaces): its level is the finest a part
    /// takes.
    pub single: ViewPlan,
}

/// One part of a [`LevelsPlan`].
#[derive(Clone, Debug, PartialEq)]
pub struct LevelPart {
    /// Its level.
    pub level: usize,
    /// The level's dims (x, y, z).
    pub dims: [u32; 3],
    /// The level's spacing, placed over level 0's box.
    pub spacing: [f64; 3],
    /// The voxels it draws, of its level (on the level's bricks).
    pub part: VoxelBox,
    /// The voxels read: `part` and an apron.
    pub window: VoxelBox,
    /// How many pixels one of its voxels spans at its nearest visible point.
    pub voxel_px: f64,
    /// The bytes of samples `window` holds.
    pub bytes: u64,
}

impl LevelsPlan {
    /// One line for logs: the parts per level and the bytes, against the one-level read.
    pub fn describe(&self) -> String {
        let mut per_level = vec![0usize; self.levels];
        for p in &self.parts {
            per_level[p.level] += 1;
        }
        let counts: Vec<String> = per_level
            .iter()
            .enumerate()
            .filter(|(_, &n)| n > 0)
            .map(|(l, n)| format!("{n} of level {l}"))
            .collect();
        format!(
            "{} parts ({}; bricks of {}), {:.1} MiB in all, where level {} alone would read \
             {:.1} MiB",
            self.parts.len(),
            counts.join(", "),
            self.brick,
            self.bytes as f64 / (1u64 << 20) as f64,
            self.single.level,
            self.single.bytes as f64 / (1u64 << 20) as f64,
        )
    }

    /// The plan as JSON (for `--stats`).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "brick": self.brick,
            "cell": self.cell,
            "bytes": self.bytes,
            "single": self.single.json(),
            "parts": self.parts.iter().map(|p| serde_json::json!({
                "level": p.level,
                "part": {"lo": p.part.lo, "hi": p.part.hi},
                "window": {"lo": p.window.lo, "hi": p.window.hi},
                "voxel_px": p.voxel_px,
                "bytes": p.bytes,
            })).collect::<Vec<_>>(),
        })
    }
}

/// When a still view is drawn as parts from several levels ([`plan_levels`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MixLevels {
    /// Where one level for the whole view does not fit the CPU memory budget at the detail
    /// the nearest visible point needs (so that [`plan_view`] took a coarser level): the parts
    /// keep that detail near the eye within the budget. Elsewhere one level, which draws in
    /// one pass (a frame of parts draws a pass per part and uploads every part each frame:
    /// 1.4x to 3.8x the GPU time of one level on lavapipe, docs/RESULTS.md).
    #[default]
    Auto,
    /// Wherever the view's parts take more than one level.
    Always,
    /// One level for the whole view.
    Never,
}

impl std::str::FromStr for MixLevels {
    type Err = Error;

    fn from_str(s: &str) -> Result<MixLevels> {
        match s {
            "auto" => Ok(MixLevels::Auto),
            "mixed" => Ok(MixLevels::Always),
            "one" => Ok(MixLevels::Never),
            _ => Err(Error::param(
                "lod-levels",
                format!("{s:?}; use auto, mixed or one"),
            )),
        }
    }
}

/// How a frame of parts is cut ([`plan_levels`]).
#[derive(Clone, Copy)]
pub struct PartOptions<'a> {
    /// When to cut one.
    pub mix: MixLevels,
    /// Voxels per side of the bricks the parts are drawn through (`None`: chosen for the
    /// store; a renderer's `Bricking::brick_size` must then be it).
    pub brick: Option<u32>,
    /// The apron a part of a level of this spacing is read with (what the method's samples,
    /// gradients and slabs reach: `methods::levels::part_apron`).
    pub apron: &'a dyn Fn([f64; 3]) -> [u32; 3],
}

/// The brick size parts are drawn through when the caller names none: 32 voxels, or 16 or 8
/// for volumes under 512 or 256 voxels along their longest axis (so that a small volume still
/// has cells to change level at).
fn default_part_brick(d0: [u32; 3]) -> u32 {
    let longest = d0.into_iter().max().unwrap_or(1);
    [32, 16]
        .into_iter()
        .find(|&b| longest >= 16 * b)
        .unwrap_or(8)
}

/// Per level, its factor along each axis against level 0 (`d0 = factor * d`), for the levels
/// from 0 on whose factors are exact and each a multiple of the previous level's: the levels
/// whose voxel boundaries lie on level 0's (a pyramid of power-of-two dims has them all).
fn exact_factors(levels: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let d0 = levels[0];
    let mut out = vec![[1u32; 3]];
    for d in &levels[1..] {
        let prev = out[out.len() - 1];
        let f = [0, 1, 2].map(|a| d0[a] / d[a].max(1));
        let exact = (0..3).all(|a| d[a] > 0 && f[a] * d[a] == d0[a] && f[a] % prev[a] == 0);
        if !exact {
            break;
        }
        out.push(f);
    }
    out
}

/// The plane across a box of cells (`lo..hi`) that a frame of parts gains most by: the one
/// whose two sides, each drawn at the finest level one of its visible cells takes (`cost`:
/// those cells' voxels at it), hold the fewest voxels together, where that is at most seven
/// eighths of the box's as one part (each part costs a pass over the image: a cut must pay
/// for it). The axis and the plane (a cell index), or `None`: the box is one part.
fn best_cut(
    lo: [u32; 3],
    hi: [u32; 3],
    cost: &dyn Fn([u32; 3], [u32; 3]) -> Option<f64>,
) -> Option<(usize, u32)> {
    let whole = cost(lo, hi)?;
    let mut best: Option<(f64, usize, u32)> = None;
    for axis in 0..3 {
        for mid in lo[axis] + 1..hi[axis] {
            let (mut low_hi, mut high_lo) = (hi, lo);
            low_hi[axis] = mid;
            high_lo[axis] = mid;
            let c = cost(lo, low_hi).unwrap_or(0.0) + cost(high_lo, hi).unwrap_or(0.0);
            if best.is_none_or(|(b, _, _)| c < b) {
                best = Some((c, axis, mid));
            }
        }
    }
    best.filter(|&(c, _, _)| c <= 0.875 * whole)
        .map(|(_, axis, mid)| (axis, mid))
}

/// Plans a frame of parts from several levels ([`LevelsPlan`]) for a still view of the
/// whole store (no crop), or says that one level serves (`Ok(None)`): where
/// [`PartOptions::mix`] does not ask for parts ([`MixLevels`]); under parallel projection,
/// where every voxel spans the same pixels, so one level is what every part would take; and
/// where the view's parts all take one level or hold more bytes than the budget. Then
/// [`plan_view`] reads the view.
///
/// **The cells.** Level 0's box is cut into cells of `brick * f` voxels of level 0, `f` the
/// factor of the coarsest level a part may take: the coarsest whose voxel boundaries lie on
/// level 0's and that leaves at least four cells along the longest axis. Every level up to it
/// has bricks whose faces lie on the cells'. Each cell the view sees (the box and the view's
/// side planes bound a polytope, as in [`plan_view`]) takes the coarsest level whose voxels
/// project to at most [`LevelOfDetail::max_voxel_px`] pixels at the cell's nearest visible
/// point, never finer than the level the nearest visible point of the whole view needs
/// (what [`plan_view`] takes where the budget allows).
///
/// **The parts.** A box of cells whose visible cells take several levels is cut in two by the
/// plane that leaves the fewest voxels to read when each side takes the finest level one of
/// its cells takes, where that saves at least an eighth (each part costs a pass over the
/// image); a box that is not cut is a part at the finest level its cells take (its invisible
/// cells dropped, and it shrunk to the bricks its level's visible voxels lie in). The cut is a tree, so its leaves
/// are listed front to back (at each cut, the side holding the eye under perspective, the
/// side the view starts from under parallel projection). A part is read with `apron(spacing)`
/// voxels around it (what the method's samples, gradients and slabs reach at its level's
/// spacing), within the level.
pub fn plan_levels(
    levels: &[[u32; 3]],
    spacing0: [f64; 3],
    sample_bytes: u64,
    frame: &CameraFrame,
    lod: LevelOfDetail,
    parts: &PartOptions<'_>,
) -> Result<Option<LevelsPlan>> {
    let PartOptions { mix, brick, apron } = *parts;
    let single = plan_view(levels, spacing0, sample_bytes, frame, None, lod)?;
    if brick == Some(0) {
        return Err(Error::param("brick-size", "0 voxels; use 1 or more"));
    }
    let over_budget = single.over_budget.is_some();
    if mix == MixLevels::Never
        || (mix == MixLevels::Auto && !over_budget)
        || !frame.perspective
        || !lod.view_window
        || lod.max_voxel_px == 0.0
    {
        return Ok(None);
    }
    // The level the nearest visible point needs, whatever the budget: the finest a part takes
    // (the one-level plan's, unless the budget made that coarser).
    let finest_needed = if over_budget {
        let unbounded = LevelOfDetail {
            cpu_budget: u64::MAX,
            ..lod
        };
        plan_view(levels, spacing0, sample_bytes, frame, None, unbounded)?.level
    } else {
        single.level
    };
    let d0 = levels[0];
    let brick = brick.unwrap_or_else(|| default_part_brick(d0));
    let factors = exact_factors(levels);
    let longest = (0..3).max_by_key(|&a| d0[a]).unwrap_or(0);
    // The coarsest level a part may take: at least four cells along the longest axis.
    let Some(coarsest) = (1..factors.len())
        .rev()
        .find(|&l| d0[longest].div_ceil(brick.saturating_mul(factors[l][longest])) >= 4)
    else {
        return Ok(None);
    };
    if coarsest <= finest_needed {
        return Ok(None);
    }
    let cell = factors[coarsest].map(|f| brick.saturating_mul(f));
    let counts = [0, 1, 2].map(|a| d0[a].div_ceil(cell[a]));
    let s0 = DVec3::from_array(spacing0);
    let extent = DVec3::from_array(d0.map(f64::from)) * s0;
    let box_min = -0.5 * extent;
    // A box of level 0's voxels in the box frame.
    let world = |lo: [u32; 3], hi: [u32; 3]| {
        (
            box_min + DVec3::from_array(lo.map(f64::from)) * s0,
            box_min + DVec3::from_array(hi.map(f64::from)) * s0,
        )
    };
    let cell_box = |c: [u32; 3]| -> ([u32; 3], [u32; 3]) {
        (
            [0, 1, 2].map(|a| c[a] * cell[a]),
            [0, 1, 2].map(|a| ((c[a] + 1) * cell[a]).min(d0[a])),
        )
    };
    let spacing_of = |l: usize| -> DVec3 { extent / DVec3::from_array(levels[l].map(f64::from)) };
    // The level each visible cell takes (None: unseen), x fastest.
    let n = counts.iter().map(|&c| c as usize).product::<usize>();
    let mut wanted: Vec<Option<usize>> = Vec::with_capacity(n);
    for z in 0..counts[2] {
        for y in 0..counts[1] {
            for x in 0..counts[0] {
                let (lo, hi) = cell_box([x, y, z]);
                let (wlo, whi) = world(lo, hi);
                let vertices = visible_vertices(frame, wlo, whi);
                wanted.push((!vertices.is_empty()).then(|| {
                    let pixel = pixel_at_nearest(frame, &vertices);
                    (finest_needed..=coarsest)
                        .rev()
                        .find(|&l| spacing_of(l).max_element() / pixel <= lod.max_voxel_px)
                        .unwrap_or(finest_needed)
                }));
            }
        }
    }
    let at = |c: [u32; 3]| {
        wanted[c[0] as usize
            + counts[0] as usize * (c[1] as usize + counts[1] as usize * c[2] as usize)]
    };
    // A box of cells drawn as one part: the voxels of its visible cells at the finest level
    // one of them takes (None: none visible).
    let wanted_cost = |lo: [u32; 3], hi: [u32; 3]| -> Option<f64> {
        let mut finest = usize::MAX;
        let mut voxels = 0u64;
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    if let Some(l) = at([x, y, z]) {
                        finest = finest.min(l);
                        let (a, b) = cell_box([x, y, z]);
                        voxels += (0..3).map(|i| u64::from(b[i] - a[i])).product::<u64>();
                    }
                }
            }
        }
        (finest != usize::MAX).then(|| {
            let f = factors[finest];
            voxels as f64 / f.iter().map(|&v| f64::from(v)).product::<f64>()
        })
    };
    // The cut, depth first, the nearer side first.
    let mut parts = Vec::new();
    let mut stack = vec![([0u32; 3], counts)];
    while let Some((lo, hi)) = stack.pop() {
        let mut seen: Option<(usize, usize)> = None;
        let (mut vlo, mut vhi) = ([u32::MAX; 3], [0u32; 3]);
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    if let Some(l) = at([x, y, z]) {
                        seen = Some(seen.map_or((l, l), |(a, b)| (a.min(l), b.max(l))));
                        for (a, c) in [x, y, z].into_iter().enumerate() {
                            vlo[a] = vlo[a].min(c);
                            vhi[a] = vhi[a].max(c + 1);
                        }
                    }
                }
            }
        }
        let Some((finest, coarser)) = seen else {
            continue;
        };
        if finest != coarser {
            if let Some((axis, mid)) = best_cut(lo, hi, &wanted_cost) {
                let (mut low_hi, mut high_lo) = (hi, lo);
                low_hi[axis] = mid;
                high_lo[axis] = mid;
                let plane = box_min[axis] + f64::from(mid * cell[axis]) * s0[axis];
                let low_in_front = frame.eye[axis] < plane;
                // Popped last is drawn first: push the far side first.
                let (near, far) = if low_in_front {
                    ((lo, low_hi), (high_lo, hi))
                } else {
                    ((high_lo, hi), (lo, low_hi))
                };
                stack.push(far);
                stack.push(near);
                continue;
            }
        }
        // One level: the part is the bricks of that level the view sees of these cells.
        let level = finest;
        let dims = levels[level];
        let f = factors[level];
        let s = spacing_of(level);
        let (clo, _) = cell_box(vlo);
        let chi = [0, 1, 2].map(|a| (vhi[a] * cell[a]).min(d0[a]));
        let (wlo, whi) = world(clo, chi);
        let (blo, bhi) = (
            [0, 1, 2].map(|a| clo[a] / f[a]),
            [0, 1, 2].map(|a| chi[a].div_ceil(f[a]).min(dims[a])),
        );
        let vertices = visible_vertices(frame, wlo, whi);
        let (mut plo, mut phi) = (bhi, blo);
        for v in &vertices {
            for a in 0..3 {
                let u = ((v[a] - box_min[a]) / s[a]).clamp(0.0, f64::from(dims[a]));
                let i = (u.floor() as u32).clamp(blo[a], bhi[a] - 1);
                plo[a] = plo[a].min(i);
                phi[a] = phi[a].max(i + 1);
            }
        }
        // Out to the level's bricks (`blo` lies on one, `bhi` too or is the level's face).
        let part = VoxelBox {
            lo: [0, 1, 2].map(|a| plo[a].min(bhi[a] - 1) / brick * brick),
            hi: [0, 1, 2].map(|a| {
                phi[a]
                    .max(plo[a] + 1)
                    .div_ceil(brick)
                    .saturating_mul(brick)
                    .min(bhi[a])
            }),
        };
        let window = part.grown(apron(s.to_array()), dims);
        let pixel = pixel_at_nearest(frame, &vertices);
        parts.push(LevelPart {
            level,
            dims,
            spacing: s.to_array(),
            part,
            window,
            voxel_px: s.max_element() / pixel,
            bytes: window.voxel_count() * sample_bytes,
        });
    }
    let bytes = parts.iter().map(|p| p.bytes).sum::<u64>();
    let one_level = parts.windows(2).all(|w| w[0].level == w[1].level);
    if parts.len() < 2 || one_level || bytes > lod.cpu_budget {
        return Ok(None);
    }
    Ok(Some(LevelsPlan {
        parts,
        brick,
        cell,
        levels: levels.len(),
        finest_min_spacing: s0.min_element(),
        bytes,
        single,
    }))
}

/// A multiscale OME-Zarr store as the planner sees it, its metadata read once: the levels'
/// dims, level 0's spacing and the bytes per sample. Plans views ([`LodStore::plan`]) and
/// reads their windows ([`LodStore::read`]); cheap to clone (clones share the chunk cache),
/// and `Send`, so that a viewer can read on another thread while it plans on its own.
#[derive(Clone, Debug)]
pub struct LodStore {
    path: std::path::PathBuf,
    info: OmeZarrInfo,
    levels: Vec<[u32; 3]>,
    spacing0: [f64; 3],
    sample_bytes: u64,
    /// The decoded chunks of the level read last, within `cache_bytes` ([`LodStore::with_chunk_cache`]).
    cache: Arc<std::sync::Mutex<Option<super::zarr::LevelCache>>>,
    cache_bytes: u64,
}

impl LodStore {
    /// Reads the store's metadata.
    pub fn open(path: impl AsRef<Path>) -> Result<LodStore> {
        let path = path.as_ref();
        let info: OmeZarrInfo = super::read_ome_zarr_info(path)?;
        let mut levels = Vec::with_capacity(info.levels.len());
        for l in 0..info.levels.len() {
            levels.push(level_geometry(path, &info, l)?.0);
        }
        let (_, spacing0) = level_geometry(path, &info, 0)?;
        let sample_bytes = super::zarr::read_sample_bytes(&info.levels[0].data_type);
        Ok(LodStore {
            path: path.to_path_buf(),
            info,
            levels,
            spacing0,
            sample_bytes,
            cache: Arc::default(),
            cache_bytes: 0,
        })
    }

    /// The store keeping up to `bytes` of the decoded chunks of the level it read last (`0`:
    /// none, the default), so that the windows of views near each other decode each chunk
    /// once. Reading another level lets the cache go. The cache holds whole chunks: a window
    /// that cuts through them holds less than its chunks do.
    pub fn with_chunk_cache(mut self, bytes: u64) -> LodStore {
        self.cache = Arc::default();
        self.cache_bytes = bytes;
        self
    }

    /// How many decoded chunks the cache holds, and of which level.
    pub fn cached_chunks(&self) -> Option<(usize, usize)> {
        let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        cache.as_ref().map(|c| (c.level, c.chunks()))
    }

    /// The store's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The levels' dims (x, y, z), finest first.
    pub fn levels(&self) -> &[[u32; 3]] {
        &self.levels
    }

    /// The bytes of samples level `level` holds whole (0 past the last level).
    pub fn level_bytes(&self, level: usize) -> u64 {
        self.info.levels.get(level).map_or(0, |l| l.bytes)
    }

    /// The level and window a view of `width x height` pixels through `camera` needs
    /// ([module docs](self)), within the crop `crop` of level 0's voxels. The camera is
    /// fitted to level 0's box (the store has no patient orientation: its box frame is the
    /// world frame).
    pub fn plan(
        &self,
        camera: &Camera,
        (width, height): (u32, u32),
        crop: Option<VoxelBox>,
        lod: LevelOfDetail,
    ) -> Result<ViewPlan> {
        let frame = self.frame(camera, width, height)?;
        plan_view(
            &self.levels,
            self.spacing0,
            self.sample_bytes,
            &frame,
            crop,
            lod,
        )
        .map_err(|e| super::in_file(&self.path, e))
    }

    /// Reads `plan`'s window of its level, of the time point and channel of `selection` (its
    /// level is ignored): a volume holding only the window ([`Volume::from_window`]).
    pub fn read(&self, selection: ZarrSelection, plan: &ViewPlan) -> Result<Volume> {
        if plan.levels != self.levels.len() || self.levels.get(plan.level) != Some(&plan.dims) {
            return Err(Error::param(
                "plan",
                format!(
                    "the plan is of level {} ({:?}) of {} levels, not of this store's {} levels",
                    plan.level,
                    plan.dims,
                    plan.levels,
                    self.levels.len()
                ),
            ));
        }
        self.read_window(selection, plan.level, plan.spacing, plan.window)
    }

    /// The frame of parts from several levels a view of `width x height` pixels through
    /// `camera` needs ([`plan_levels`]; `None` where one level serves: [`LodStore::plan`]),
    /// cut as `parts` asks.
    pub fn plan_levels(
        &self,
        camera: &Camera,
        (width, height): (u32, u32),
        lod: LevelOfDetail,
        parts: &PartOptions<'_>,
    ) -> Result<Option<LevelsPlan>> {
        let frame = self.frame(camera, width, height)?;
        plan_levels(
            &self.levels,
            self.spacing0,
            self.sample_bytes,
            &frame,
            lod,
            parts,
        )
        .map_err(|e| super::in_file(&self.path, e))
    }

    /// Reads one part of a [`LevelsPlan`]: its window of its level, of the time point and
    /// channel of `selection` (its level is ignored).
    pub fn read_part(&self, selection: ZarrSelection, part: &LevelPart) -> Result<Volume> {
        if self.levels.get(part.level) != Some(&part.dims) {
            return Err(Error::param(
                "plan",
                format!(
                    "the part is of level {} ({:?}), not of this store's {} levels",
                    part.level,
                    part.dims,
                    self.levels.len()
                ),
            ));
        }
        self.read_window(selection, part.level, part.spacing, part.window)
    }

    /// The default transfer function (`presets::for_volume`) and value range of the coarsest
    /// level, where it is coarser than `level` and fits in `lod`'s budget beside `bytes` read
    /// already (so that the default does not change with the view); `None` otherwise.
    fn coarsest_default(
        &self,
        selection: ZarrSelection,
        level: usize,
        bytes: u64,
        lod: LevelOfDetail,
    ) -> Result<Option<(TransferFunction, (f64, f64))>> {
        let coarsest = self.levels.len() - 1;
        if level >= coarsest || self.level_bytes(coarsest).saturating_add(bytes) > lod.cpu_budget {
            return Ok(None);
        }
        let c = super::read_ome_zarr(
            &self.path,
            ZarrSelection {
                level: coarsest,
                ..selection
            },
        )?;
        Ok(Some((
            crate::scene::transfer::presets::for_volume(&c),
            c.value_range(),
        )))
    }

    /// The camera fitted to level 0's box, resolved for a `width x height` image.
    fn frame(&self, camera: &Camera, width: u32, height: u32) -> Result<CameraFrame> {
        let extent =
            DVec3::from_array(self.levels[0].map(f64::from)) * DVec3::from_array(self.spacing0);
        let radius = 0.5 * extent.length();
        let camera = camera.with_view(camera.view.resolve(false));
        camera.frame(radius, width, height)
    }

    /// `window` of level `level` (placed over level 0's box with `spacing`).
    fn read_window(
        &self,
        selection: ZarrSelection,
        level: usize,
        spacing: [f64; 3],
        window: VoxelBox,
    ) -> Result<Volume> {
        let dims = self.levels[level];
        let selection = ZarrSelection { level, ..selection };
        let (_, _, data) = if self.cache_bytes == 0 {
            super::zarr::read_level_of(&self.path, &self.info, selection, Some(window), None)?
        } else {
            let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            if cache.as_ref().is_none_or(|c| c.level != level) {
                // The old level's chunks go before the new level's come.
                *cache = None;
                *cache = Some(super::zarr::LevelCache::new(
                    &self.path,
                    &self.info,
                    level,
                    self.cache_bytes,
                )?);
            }
            super::zarr::read_level_of(
                &self.path,
                &self.info,
                selection,
                Some(window),
                cache.as_ref(),
            )?
        };
        super::window::window_volume(&self.path, dims, spacing, window, data, None)
    }
}

/// Reads, of the OME-Zarr store at `path` (the time point and channel of `selection`; its
/// level is ignored), the level and window a view of `width x height` pixels through
/// `camera` needs ([module docs](self)), within the crop `crop` of level 0's voxels. The
/// camera is fitted to level 0's box (the store has no patient orientation: its box frame is
/// the world frame).
pub fn read_ome_zarr_for_view(
    path: impl AsRef<Path>,
    selection: ZarrSelection,
    camera: &Camera,
    size: (u32, u32),
    crop: Option<VoxelBox>,
    lod: LevelOfDetail,
) -> Result<ViewRead> {
    let store = LodStore::open(path)?;
    let plan = store.plan(camera, size, crop, lod)?;
    let volume = store.read(selection, &plan)?;
    let (volume, default_tf) =
        match store.coarsest_default(selection, plan.level, plan.bytes, lod)? {
            Some((tf, (clo, chi))) => {
                let (lo, hi) = volume.value_range();
                (volume.with_value_range((lo.min(clo), hi.max(chi)))?, tf)
            }
            None => {
                let tf = crate::scene::transfer::presets::for_volume(&volume);
                (volume, tf)
            }
        };
    Ok(ViewRead {
        volume,
        plan,
        default_tf,
    })
}

/// A view's read of a multiscale store from several levels ([`read_ome_zarr_levels_for_view`]).
#[derive(Clone, Debug)]
pub struct LevelsRead {
    /// Each part's window, in the plan's order (front to back), a volume of its level's dims
    /// holding only it; all of one value range (their union's, widened to the coarsest
    /// level's where that was read for the default transfer function).
    pub volumes: Vec<Arc<Volume>>,
    /// What was chosen.
    pub plan: LevelsPlan,
    /// The default transfer function, as [`ViewRead::default_tf`] (of the coarsest level, or
    /// of the nearest part).
    pub default_tf: TransferFunction,
}

impl LevelsRead {
    /// The nearest part's scene with `tf` (its opacities defined for level 0's voxels where it
    /// does not say for what length, as [`ViewPlan::scene`] does): the scene a frame of the
    /// parts is drawn for by `methods::levels::LevelsRenderer`, which gives each part its own
    /// volume.
    pub fn scene(&self, tf: &TransferFunction) -> Result<Scene> {
        let (Some(volume), Some(part)) = (self.volumes.first(), self.plan.parts.first()) else {
            return Err(Error::param("parts", "a frame of levels needs a part"));
        };
        let tf = at_level0_unit(tf, self.plan.finest_min_spacing)?;
        Scene::new(volume.clone(), tf).with_part(part.part)
    }

    /// Each part's volume and the box of its voxels it draws, front to back (what
    /// `methods::levels::LevelsRenderer::new` takes).
    pub fn parts(&self) -> Vec<(Arc<Volume>, VoxelBox)> {
        self.volumes
            .iter()
            .cloned()
            .zip(self.plan.parts.iter().map(|p| p.part))
            .collect()
    }
}

/// Reads, of the OME-Zarr store at `path` (the time point and channel of `selection`), the
/// parts from several levels a still view of `size` pixels through `camera` needs
/// ([`plan_levels`]), or `None` where one level serves the view ([`read_ome_zarr_for_view`]
/// reads it), cut as `parts` asks.
pub fn read_ome_zarr_levels_for_view(
    path: impl AsRef<Path>,
    selection: ZarrSelection,
    camera: &Camera,
    size: (u32, u32),
    lod: LevelOfDetail,
    parts: &PartOptions<'_>,
) -> Result<Option<LevelsRead>> {
    let store = LodStore::open(path)?;
    let Some(plan) = store.plan_levels(camera, size, lod, parts)? else {
        return Ok(None);
    };
    let volumes = plan
        .parts
        .iter()
        .map(|p| store.read_part(selection, p))
        .collect::<Result<Vec<_>>>()?;
    let finest = plan.parts.iter().map(|p| p.level).min().unwrap_or(0);
    let mut range = volumes
        .iter()
        .map(Volume::value_range)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(a), hi.max(b))
        });
    let default_tf = match store.coarsest_default(selection, finest, plan.bytes, lod)? {
        Some((tf, (lo, hi))) => {
            range = (range.0.min(lo), range.1.max(hi));
            tf
        }
        None => crate::scene::transfer::presets::for_volume(&volumes[0]),
    };
    let volumes = volumes
        .into_iter()
        .map(|v| v.with_value_range(range).map(Arc::new))
        .collect::<Result<_>>()?;
    Ok(Some(LevelsRead {
        volumes,
        plan,
        default_tf,
    }))
}
