//! Progressive level of detail for an OME-Zarr store in the viewer: the scene holds one level
//! of the store whole (the coarsest fine enough for the fitted view, as `volslice view` reads
//! it), and once the camera is still, a [`Refiner`] plans the view ([`LodStore::plan`]: the
//! coarsest level whose voxels span at most `--lod-error` pixels, of it only the window the
//! view sees) and, where that level is finer than the scene's, reads the window on a worker
//! thread. The still frames then draw the detail; the moving frames draw the whole level
//! (coarse while moving, full detail when still), since the detail holds only what one view
//! sees.
//!
//! The detail follows the scene the panel edits: its transfer function (with the scene's
//! opacity unit distance, so that its finer voxels do not change the opacity), light, mode,
//! clipping plane and camera, and the scene's crop mapped to level 0's voxels. The detail, the
//! whole level and a cache of decoded chunks share the CPU memory budget: of what the level
//! leaves, half is the detail's, at most [`LodSource::gpu_budget`] (its texture sits on the
//! GPU beside the level's; wgpu does not report an adapter's memory), and as much again at
//! most the cache's ([`LodSource::cache_budget`]: views near each other decode each chunk
//! once). Within those, a zoomed view gets the finest level
//! whose window fits; a detail the GPU still refuses ([`Refiner::detail_failed`]) leaves the
//! view at the scene's level, saying why.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::io::lod::{LevelOfDetail, LodStore, ViewPlan};
use crate::io::ZarrSelection;
use crate::scene::labels::VolumeKind;
use crate::scene::volume::{Volume, VoxelBox};
use crate::scene::Scene;

/// The OME-Zarr store a viewer's scene was read from by level of detail.
#[derive(Clone, Debug)]
pub struct LodSource {
    /// The store, its metadata read.
    pub store: LodStore,
    /// The time point and channel shown (the level is the plans').
    pub selection: ZarrSelection,
    /// `--lod-error` and `--cpu-memory-budget` (whether a view's window alone is read is the
    /// refiner's: always for the detail).
    pub lod: LevelOfDetail,
    /// The plan the scene's level was read by (whole, within the crop).
    pub base: ViewPlan,
    /// The most bytes of samples a detail may hold (its texture is on the GPU beside the
    /// scene's level): `volslice view --gpu-memory-budget`, [`DEFAULT_DETAIL_GPU_BUDGET`].
    pub gpu_budget: u64,
}

impl LodSource {
    /// What the CPU memory budget leaves beside the whole level.
    fn left(&self) -> u64 {
        self.lod.cpu_budget.saturating_sub(self.base.bytes)
    }

    /// The most bytes a detail window may hold: half of what the CPU budget leaves beside the
    /// whole level, and at most [`LodSource::gpu_budget`].
    pub fn detail_budget(&self) -> u64 {
        (self.left() / 2).min(self.gpu_budget).max(1)
    }

    /// The chunk cache's size ([`LodStore::with_chunk_cache`]): the detail's budget, from the
    /// other half of what the CPU budget leaves, so that the next view's window finds the
    /// chunks of this one's decoded.
    pub fn cache_budget(&self) -> u64 {
        self.detail_budget().min(self.left() - self.left() / 2)
    }
}

/// The default of [`LodSource::gpu_budget`]: 1 GiB.
pub const DEFAULT_DETAIL_GPU_BUDGET: u64 = 1 << 30;

/// A detail read for one view.
struct Detail {
    plan: ViewPlan,
    /// Level 0's crop it was planned within.
    crop0: VoxelBox,
    scene: Scene,
    read_in: Duration,
}

/// A detail being read on the worker thread.
struct Pending {
    plan: ViewPlan,
    crop0: VoxelBox,
    started: Instant,
    result: mpsc::Receiver<Result<Volume>>,
}

/// What [`Refiner::frame`] decided for one frame, for the panel.
#[derive(Clone, Debug, PartialEq)]
pub enum Refinement {
    /// The scene's level is fine enough for this view (or the camera moves).
    Base,
    /// The detail's level and window are drawn.
    Detail,
    /// The detail this view needs is being read; the scene's level is drawn meanwhile.
    Reading,
    /// The view's plan or read failed (the message); the scene's level is drawn.
    Failed(String),
}

/// Reads and holds the detail a still view needs ([module docs](self)).
pub struct Refiner {
    source: LodSource,
    detail: Option<Detail>,
    pending: Option<Pending>,
    /// The last plan that failed to read, and why: not tried again for the same view.
    failed: Option<(ViewPlan, String)>,
    wake: std::sync::Arc<dyn Fn() + Send + Sync>,
    last: Refinement,
}

impl Refiner {
    /// A refiner for the scene read as `source` says; `wake` is called (on the worker
    /// thread) when a read ends, so that the window draws again.
    pub fn new(mut source: LodSource, wake: impl Fn() + Send + Sync + 'static) -> Refiner {
        let cache = source.cache_budget();
        source.store = source.store.with_chunk_cache(cache);
        Refiner {
            source,
            detail: None,
            pending: None,
            failed: None,
            wake: std::sync::Arc::new(wake),
            last: Refinement::Base,
        }
    }

    /// The source the scene was read from.
    pub fn source(&self) -> &LodSource {
        &self.source
    }

    /// Whether a read is in flight.
    pub fn busy(&self) -> bool {
        self.pending.is_some()
    }

    /// What the last [`Refiner::frame`] decided.
    pub fn last(&self) -> &Refinement {
        &self.last
    }

    /// The scene the frame of `base` (the scene as the panel set it, its camera this frame's)
    /// at `size` pixels should draw: the detail, where the camera is `still`, the view needs a
    /// level finer than the scene's and the detail for it has been read; `None` draws `base`.
    /// Starts the read a still view needs, and takes in a read that ended.
    pub fn frame(&mut self, base: &Scene, size: (u32, u32), still: bool) -> Option<&Scene> {
        self.take_finished(base);
        self.last = match self.decide(base, size, still) {
            Ok(r) => r,
            Err(e) => Refinement::Failed(e.to_string()),
        };
        if self.last != Refinement::Detail {
            return None;
        }
        let d = self.detail.as_mut()?;
        follow(&mut d.scene, base).ok()?;
        Some(&d.scene)
    }

    /// The frame drawing the detail failed (`why`: the GPU refused its texture, say): the
    /// detail is let go, and this view draws the scene's level, saying why.
    pub fn detail_failed(&mut self, why: &Error) {
        if let Some(d) = self.detail.take() {
            log::warn!("viewer: drawing the view's detail: {why}");
            self.failed = Some((d.plan, format!("drawing it: {why}")));
            self.last = Refinement::Failed(why.to_string());
        }
    }

    /// A line for the panel: the level drawn and what is being read.
    pub fn describe(&self) -> String {
        let b = &self.source.base;
        let base = format!("level {} of {} whole", b.level, b.levels);
        match (&self.last, &self.detail, &self.pending) {
            (Refinement::Detail, Some(d), _) => format!(
                "level {} of {}, the view's window {} ({:.1} MiB, read in {:.2} s); moving: {base}",
                d.plan.level,
                d.plan.levels,
                d.plan.window,
                mib(d.plan.bytes),
                d.read_in.as_secs_f64()
            ),
            (Refinement::Reading, _, Some(p)) => format!(
                "{base}; reading level {}'s window {} ({:.1} MiB) for this view",
                p.plan.level,
                p.plan.window,
                mib(p.plan.bytes)
            ),
            (Refinement::Failed(e), _, _) => format!("{base}; the view's detail failed: {e}"),
            _ => format!("{base} (fine enough for this view)"),
        }
    }

    fn decide(&mut self, base: &Scene, size: (u32, u32), still: bool) -> Result<Refinement> {
        if !still {
            return Ok(Refinement::Base);
        }
        if base.overlay().is_some() {
            // The overlay is of the scene's level's voxels; the detail has other voxels.
            return Ok(Refinement::Base);
        }
        let crop0 = self.crop0(base)?;
        let lod = LevelOfDetail {
            view_window: true,
            cpu_budget: self.source.detail_budget(),
            ..self.source.lod
        };
        let plan = match self.source.store.plan(&base.camera, size, Some(crop0), lod) {
            Ok(p) => p,
            // Within what the whole level leaves, no finer level's window fits: the level
            // itself is what this view gets.
            Err(Error::InvalidParameter {
                name: "cpu-memory-budget",
                ..
            }) => return Ok(Refinement::Base),
            Err(e) => return Err(e),
        };
        if plan.level >= self.source.base.level {
            return Ok(Refinement::Base);
        }
        let covers = |p: &ViewPlan, c: VoxelBox| {
            c == crop0 && p.level == plan.level && p.window.contains_box(&plan.window)
        };
        if self
            .detail
            .as_ref()
            .is_some_and(|d| covers(&d.plan, d.crop0))
        {
            return Ok(Refinement::Detail);
        }
        if self.pending.is_some() {
            // One read at a time: a read for another view finishes before this one starts.
            return Ok(Refinement::Reading);
        }
        if let Some((p, e)) = &self.failed {
            if p.level == plan.level && p.window == plan.window {
                return Ok(Refinement::Failed(e.clone()));
            }
        }
        // The old detail's memory goes back to the budget before the new one is read.
        self.detail = None;
        let (tx, rx) = mpsc::channel();
        let (store, selection, job) = (
            self.source.store.clone(),
            self.source.selection,
            plan.clone(),
        );
        let wake = self.wake.clone();
        std::thread::Builder::new()
            .name("volslice lod read".into())
            .spawn(move || {
                let _ = tx.send(store.read(selection, &job));
                wake();
            })
            .map_err(|e| Error::param("lod", format!("cannot start the reading thread: {e}")))?;
        log::info!(
            "viewer: reading level {}'s window {} ({:.1} MiB) for the view",
            plan.level,
            plan.window,
            mib(plan.bytes)
        );
        self.pending = Some(Pending {
            plan,
            crop0,
            started: Instant::now(),
            result: rx,
        });
        Ok(Refinement::Reading)
    }

    /// Takes in a read that ended: the detail's scene, or why it failed.
    fn take_finished(&mut self, base: &Scene) {
        let Some(p) = &self.pending else {
            return;
        };
        let read = match p.result.try_recv() {
            Err(mpsc::TryRecvError::Empty) => return,
            Err(mpsc::TryRecvError::Disconnected) => Err(Error::param(
                "lod",
                "the reading thread ended without a volume",
            )),
            Ok(r) => r,
        };
        let Some(p) = self.pending.take() else {
            return;
        };
        let read_in = p.started.elapsed();
        match read.and_then(|v| detail_scene(&p.plan, v, base)) {
            Ok(scene) => {
                log::info!(
                    "viewer: level {}'s window {} read in {:.2} s",
                    p.plan.level,
                    p.plan.window,
                    read_in.as_secs_f64()
                );
                self.detail = Some(Detail {
                    plan: p.plan,
                    crop0: p.crop0,
                    scene,
                    read_in,
                });
                self.failed = None;
            }
            Err(e) => {
                log::warn!("viewer: the view's detail: {e}");
                self.failed = Some((p.plan, e.to_string()));
            }
        }
    }

    /// The scene's crop in level 0's voxels (outward), the whole where it has none.
    fn crop0(&self, base: &Scene) -> Result<VoxelBox> {
        let db = base.whole_volume().dims();
        let d0 = self
            .source
            .store
            .levels()
            .first()
            .copied()
            .ok_or_else(|| Error::param("levels", "the store has no levels"))?;
        let c = base.crop().unwrap_or(VoxelBox::whole(db));
        let f = |a: usize| f64::from(d0[a]) / f64::from(db[a]);
        Ok(VoxelBox {
            lo: [0, 1, 2].map(|a| ((f64::from(c.lo[a]) * f(a)).floor() as u32).min(d0[a] - 1)),
            hi: [0, 1, 2].map(|a| ((f64::from(c.hi[a]) * f(a)).ceil() as u32).min(d0[a])),
        })
    }
}

/// The detail's scene: `volume` (`plan`'s window) as a label map where `base` draws one, with
/// `base`'s transfer function at `base`'s opacity unit distance, cropped to the window.
fn detail_scene(plan: &ViewPlan, volume: Volume, base: &Scene) -> Result<Scene> {
    let volume = match base.whole_volume().is_labels() {
        true => volume.with_kind(VolumeKind::Labels)?,
        false => volume,
    };
    let mut scene = plan.scene(volume, unit_tf(base)?)?;
    follow(&mut scene, base)?;
    Ok(scene)
}

/// `base`'s transfer function with `base`'s opacity unit distance made explicit.
fn unit_tf(base: &Scene) -> Result<crate::TransferFunction> {
    base.transfer_function()
        .clone()
        .with_opacity_unit_distance(Some(base.opacity_unit_distance()))
}

/// Gives `detail` what the panel set on `base`: transfer function, light, mode, clipping
/// planes and camera.
fn follow(detail: &mut Scene, base: &Scene) -> Result<()> {
    detail.set_transfer_function(unit_tf(base)?);
    detail.set_light(base.light());
    if detail.mode() != base.mode() {
        detail.set_mode(base.mode().clone());
    }
    if detail.clip_planes() != base.clip_planes() {
        *detail = detail
            .clone()
            .with_clip_planes(base.clip_planes().to_vec())?;
    }
    detail.camera = base.camera;
    Ok(())
}

fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 20) as f64
}
