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
        let tf = match tf.opacity_unit_distance() {
            Some(_) => tf,
            None => tf.with_opacity_unit_distance(Some(self.finest_min_spacing))?,
        };
        let scene = Scene::new(volume, tf);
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
    let pixel = {
        let per_depth = 2.0 * frame.half_height / f64::from(frame.height);
        if frame.perspective {
            let depth = vertices
                .iter()
                .map(|v| (*v - frame.eye).dot(frame.forward))
                .fold(f64::INFINITY, f64::min);
            // The eye inside what it sees (or nothing seen): the finest footprint the near
            // plane allows.
            per_depth * depth.max(frame.near)
        } else {
            per_depth
        }
    };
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
        let extent =
            DVec3::from_array(self.levels[0].map(f64::from)) * DVec3::from_array(self.spacing0);
        let radius = 0.5 * extent.length();
        let camera = camera.with_view(camera.view.resolve(false));
        let frame = camera.frame(radius, width, height)?;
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
        let selection = ZarrSelection {
            level: plan.level,
            ..selection
        };
        let window = Some(plan.window);
        let (_, _, data) = if self.cache_bytes == 0 {
            super::zarr::read_level_of(&self.path, &self.info, selection, window, None)?
        } else {
            let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            if cache.as_ref().is_none_or(|c| c.level != plan.level) {
                // The old level's chunks go before the new level's come.
                *cache = None;
                *cache = Some(super::zarr::LevelCache::new(
                    &self.path,
                    &self.info,
                    plan.level,
                    self.cache_bytes,
                )?);
            }
            super::zarr::read_level_of(&self.path, &self.info, selection, window, cache.as_ref())?
        };
        super::window::window_volume(&self.path, plan.dims, plan.spacing, plan.window, data, None)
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
    let path = store.path();
    let plan = store.plan(camera, size, crop, lod)?;
    let volume = store.read(selection, &plan)?;
    // The default transfer function from the coarsest level where it fits beside the window
    // (so that it does not change with the view), with the window's range widened to it.
    let coarsest = plan.levels - 1;
    let (volume, default_tf) = if plan.level < coarsest
        && store.level_bytes(coarsest).saturating_add(plan.bytes) <= lod.cpu_budget
    {
        let c = super::read_ome_zarr(
            path,
            ZarrSelection {
                level: coarsest,
                ..selection
            },
        )?;
        let ((lo, hi), (clo, chi)) = (volume.value_range(), c.value_range());
        let tf = crate::scene::transfer::presets::for_volume(&c);
        (volume.with_value_range((lo.min(clo), hi.max(chi)))?, tf)
    } else {
        let tf = crate::scene::transfer::presets::for_volume(&volume);
        (volume, tf)
    };
    Ok(ViewRead {
        volume,
        plan,
        default_tf,
    })
}
