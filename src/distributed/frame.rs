//! One distributed frame, end to end: every rank reads a slab of the volume to learn the value
//! range, the histogram (for the default transfer function) and which bricks the transfer
//! function leaves visible; every rank then builds the same [`KdTree`] of bricks balanced by
//! visible bricks, reads its own part with an apron ([`Volume::window`]), renders it with any
//! [`Renderer`] from a clear image ([`Scene::with_part`]), and the partial images are
//! composited by binary swap in visibility order onto rank 0.
//!
//! Every step that can fail on one rank (reading, the GPU, memory) ends in [`agree`], so that a
//! failure on any rank makes every rank return the same error naming the failed ranks and
//! their causes, instead of leaving the others waiting in a collective.

use serde::{Deserialize, Serialize};
use web_time::Instant;

use super::{
    agree, all_reduce_max_f32, all_reduce_max_u64, all_reduce_min_f32, all_reduce_sum_f64,
    all_reduce_sum_u64, composite, Comm, KdTree,
};
use crate::error::{Error, Result};
use crate::image::Image;
use crate::render::{FrameSpec, Renderer};
use crate::scene::classification::{self, ClassificationDecision, StepModel, StepSums};
use crate::scene::histogram::Histogram;
use crate::scene::transfer::{presets, TransferFunction};
use crate::scene::volume::{ScalarType, Volume, VoxelBox};
use crate::scene::Scene;

/// How a distributed frame cuts the volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DistributedOptions {
    /// Voxels per side of a brick's core: the kd-tree's unit, and the renderers'
    /// `Bricking::brick_size` (they draw a part through its bricks).
    pub brick_size: u32,
    /// Voxels of apron each rank reads around its part: at least what the method's samples,
    /// gradients and slabs reach (`gpu::occupancy::brick_apron`); too little is an error
    /// naming both boxes.
    pub apron: [u32; 3],
}

/// What one rank did in a distributed frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RankStats {
    /// The rank.
    pub rank: usize,
    /// Its part of the volume.
    pub part: VoxelBox,
    /// Bricks in the part, and how many of them the transfer function leaves visible.
    pub bricks: u64,
    /// Visible bricks (the kd-tree's weight).
    pub visible_bricks: u64,
    /// Voxels it held to render the part (the part and its apron).
    pub held_voxels: u64,
    /// Milliseconds reading its slab and its part.
    pub read_ms: f64,
    /// Milliseconds of the timed frame (the renderer's wall time, submit to done).
    pub render_ms: f64,
    /// GPU milliseconds of the timed frame, where timestamp queries measured it.
    pub gpu_ms: Option<f64>,
    /// Milliseconds compositing (binary swap and the gather, waiting for peers included).
    pub composite_ms: f64,
    /// Bytes of pixels sent and received while compositing, and the messages.
    pub bytes_sent: u64,
    /// Bytes of pixels received.
    pub bytes_received: u64,
    /// Point-to-point messages.
    pub messages: u32,
}

/// A distributed frame: the image on rank 0, every rank's statistics on every rank.
#[derive(Clone, Debug)]
pub struct DistributedFrame {
    /// The composited image (rank 0 only).
    pub image: Option<Image>,
    /// Per rank, in rank order.
    pub ranks: Vec<RankStats>,
    /// The transfer function the frame used (the default one is chosen from the whole
    /// volume's histogram, as a single process chooses it).
    pub transfer_function: TransferFunction,
    /// The classification every rank's `auto` took (methods with a fixed one keep theirs),
    /// decided from every rank's part as a single process decides it from the whole volume.
    pub classification: ClassificationDecision,
}

/// Where a rank's voxels come from: `read(box)` returns a volume holding at least that box
/// (a [`Volume::window`] of it), of the whole volume's dims and spacing.
pub type ReadPart<'a> = dyn Fn(VoxelBox) -> Result<Volume> + 'a;

/// Renders one distributed frame on every rank of `comm` (a collective: every rank calls it
/// with the same arguments but its own communicator). `dims` are the whole volume's; `tf` the
/// transfer function, or `None` for the default one ([`presets::choose`] over the whole
/// volume's histogram); `scene_of` makes the scene (camera, light) around a volume and a
/// transfer function. With `warm_up`, one untimed frame is rendered first.
#[expect(clippy::too_many_arguments, reason = "one distributed frame's inputs")]
pub fn render(
    comm: &dyn Comm,
    dims: [u32; 3],
    read: &ReadPart<'_>,
    tf: Option<TransferFunction>,
    scene_of: &dyn Fn(Volume, TransferFunction) -> Result<Scene>,
    renderer: &mut dyn Renderer,
    spec: &FrameSpec,
    options: &DistributedOptions,
    warm_up: bool,
) -> Result<DistributedFrame> {
    let (rank, size) = (comm.rank(), comm.size());
    if options.brick_size == 0 {
        return Err(Error::param("brick-size", "0 voxels; use 1 or more"));
    }
    let fault = Fault::from_env(rank);
    // 1. A slab of z-slices per rank: the value range, the histogram, the visible bricks.
    let t_read = Instant::now();
    let z = |r: usize| (u64::from(dims[2]) * r as u64 / size as u64) as u32;
    let slab = VoxelBox {
        lo: [0, 0, z(rank)],
        hi: [dims[0], dims[1], z(rank + 1)],
    };
    let local = agree(
        comm,
        fault.check("read").and_then(|()| {
            if slab.is_empty() {
                Ok(None)
            } else {
                read(slab).and_then(|v| check_read(v, dims, slab)).map(Some)
            }
        }),
    )?;
    let mut lo = [local
        .as_ref()
        .map_or(f32::INFINITY, |v| v.value_range().0 as f32)];
    let mut hi = [local
        .as_ref()
        .map_or(f32::NEG_INFINITY, |v| v.value_range().1 as f32)];
    all_reduce_min_f32(comm, &mut lo)?;
    all_reduce_max_f32(comm, &mut hi)?;
    let range = (f64::from(lo[0]), f64::from(hi[0]));
    let local = agree(comm, local.map(|v| v.with_value_range(range)).transpose())?;
    let mut kind = [local
        .as_ref()
        .map_or(0, |v| type_code(v.data().scalar_type()))];
    all_reduce_max_u64(comm, &mut kind)?;
    let tf = match tf {
        Some(tf) => tf,
        None => {
            let integer = kind[0] != type_code(ScalarType::F32);
            let bins = if integer {
                (range.1 - range.0) as usize + 1
            } else {
                presets::HISTOGRAM_BINS
            };
            let counts = match &local {
                Some(v) => Histogram::of_values(v, presets::HISTOGRAM_BINS).counts,
                None => vec![0; bins],
            };
            // Every rank derives the bins from the same range and type; checked before the
            // reduction, which needs equal lengths everywhere.
            let mut counts = agree(
                comm,
                if counts.len() == bins {
                    Ok(counts)
                } else {
                    Err(Error::Distributed {
                        message: format!("a histogram of {} bins, not {bins}", counts.len()),
                    })
                },
            )?;
            all_reduce_sum_u64(comm, &mut counts)?;
            let histogram = Histogram {
                counts,
                range,
                integer,
            };
            match presets::choose_for_range(range, &histogram) {
                presets::Choice::Ct => presets::ct(),
                presets::Choice::Mri { lo, hi } => presets::mri(lo, hi),
            }
        }
    };
    let b = options.brick_size;
    let core = [0, 1, 2].map(|a| if b >= dims[a] { dims[a] } else { b });
    let counts = [0, 1, 2].map(|a| dims[a].div_ceil(core[a]));
    let (mut bmin, mut bmax) = brick_ranges(local.as_ref(), slab, core, counts);
    drop(local);
    all_reduce_min_f32(comm, &mut bmin)?;
    all_reduce_max_f32(comm, &mut bmax)?;
    let weights: Vec<u64> = bmin
        .iter()
        .zip(&bmax)
        .map(|(&mn, &mx)| {
            u64::from(mn <= mx && !tf.is_transparent_on(f64::from(mn), f64::from(mx)))
        })
        .collect();
    // 2. The same tree on every rank; each reads its part with the apron.
    let tree = KdTree::build(dims, core, counts, &weights, size)?;
    let p = tree.part(rank);
    let part = VoxelBox { lo: p.lo, hi: p.hi };
    let window = part.grown(options.apron, dims);
    let volume = agree(
        comm,
        read(window)
            .and_then(|v| check_read(v, dims, window))
            .and_then(|v| v.with_value_range(range)),
    )?;
    let read_ms = t_read.elapsed().as_secs_f64() * 1e3;
    let held_voxels = volume.held().voxel_count();
    // 3. The part's scene, classified as every rank's (for methods that choose it, `auto`):
    // one decision from the points centred in each rank's part (the parts tile the volume, and
    // each holds an apron of more than half a step), as one process decides from the whole.
    let scene = agree(
        comm,
        scene_of(volume, tf.clone()).and_then(|s| s.with_part(part)),
    )?;
    let decision = decide_classification(comm, &scene, part, spec)?;
    let scene = scene.with_classification(decision);
    // 4. Render the part from a clear image.
    let rendered = agree(comm, {
        let mut render = || -> Result<_> {
            fault.check("render")?;
            if warm_up {
                renderer.render(&scene, spec)?;
            }
            let frame = renderer.render(&scene, spec)?;
            let cam = scene.camera_frame(spec.width, spec.height)?;
            let v = scene.volume();
            Ok((frame, cam, v.box_min(), v.spacing()))
        };
        render()
    })?;
    let (frame, cam, box_min, spacing) = rendered;
    // 5. Binary swap in visibility order: across a split plane the side holding the eye
    // (perspective) or the side the view direction starts from (orthographic) is in front.
    let low_in_front = |axis: usize, voxel: u32| {
        if cam.perspective {
            cam.eye[axis] < box_min[axis] + f64::from(voxel) * spacing[axis]
        } else {
            cam.forward[axis] > 0.0
        }
    };
    let (image, cstats) = composite(comm, &tree, &frame.image, &low_in_front)?;
    let mine = RankStats {
        rank,
        part,
        bricks: p.brick_count(),
        visible_bricks: p.weight,
        held_voxels,
        read_ms,
        render_ms: frame.stats.timing.wall.as_secs_f64() * 1e3,
        gpu_ms: frame.stats.timing.gpu.map(|g| g.as_secs_f64() * 1e3),
        composite_ms: cstats.seconds * 1e3,
        bytes_sent: cstats.bytes_sent,
        bytes_received: cstats.bytes_received,
        messages: cstats.messages,
    };
    let bytes = serde_json::to_vec(&mine).map_err(|e| Error::Distributed {
        message: format!("rank {rank} of {size}: its statistics: {e}"),
    })?;
    let ranks = comm
        .all_gather_bytes(&bytes)?
        .iter()
        .map(|b| {
            serde_json::from_slice(b).map_err(|e| Error::Distributed {
                message: format!("rank {rank} of {size}: a peer's statistics: {e}"),
            })
        })
        .collect::<Result<Vec<RankStats>>>()?;
    Ok(DistributedFrame {
        image,
        ranks,
        transfer_function: tf,
        classification: decision,
    })
}

/// The classification every rank's `auto` takes: [`classification::step_sums`]
/// over the points centred in this rank's `part` of its `scene`'s volume (the part and its
/// apron), summed over the ranks in rank order.
fn decide_classification(
    comm: &dyn Comm,
    scene: &Scene,
    part: VoxelBox,
    spec: &FrameSpec,
) -> Result<ClassificationDecision> {
    let start = web_time::Instant::now();
    let local = agree(
        comm,
        spec.sample_distance(scene).map(|h| {
            classification::step_sums(
                scene.volume(),
                part,
                scene.transfer_function(),
                scene.opacity_unit_distance(),
                h,
                StepModel::Along,
            )
        }),
    )?;
    let mut sums = local.to_array();
    all_reduce_sum_f64(comm, &mut sums)?;
    let estimate = StepSums::from_array(sums)
        .errors(scene.volume().extent(), start.elapsed().as_micros() as u64);
    Ok(ClassificationDecision::estimated(estimate))
}

/// `v` cut to `want`, or refused where it does not hold `want` of a volume of `dims`.
fn check_read(v: Volume, dims: [u32; 3], want: VoxelBox) -> Result<Volume> {
    if v.dims() != dims || !v.held().contains_box(&want) {
        return Err(Error::InvalidVolume(format!(
            "asked for {want} of a volume of {dims:?} voxels, read {} of {:?}",
            v.held(),
            v.dims()
        )));
    }
    if v.held() == want {
        return Ok(v);
    }
    v.window(want)
}

/// 1 + the scalar type's place, 0 for none (the reduction's neutral element).
fn type_code(t: ScalarType) -> u64 {
    1 + [
        ScalarType::U8,
        ScalarType::U16,
        ScalarType::I16,
        ScalarType::F32,
    ]
    .iter()
    .position(|&s| s == t)
    .unwrap_or(3) as u64
}

/// Per brick (cores of `core`, `counts` of them, x fastest), the smallest and largest value of
/// the voxels of `slab` within one voxel of its core (what a trilinear sample in the brick can
/// read): `(+inf, -inf)` where the slab holds none.
fn brick_ranges(
    local: Option<&Volume>,
    slab: VoxelBox,
    core: [u32; 3],
    counts: [u32; 3],
) -> (Vec<f32>, Vec<f32>) {
    let n = counts.iter().map(|&c| c as usize).product();
    let (mut mn, mut mx) = (vec![f32::INFINITY; n], vec![f32::NEG_INFINITY; n]);
    let Some(v) = local else {
        return (mn, mx);
    };
    let bricks = |a: usize, i: u32| {
        let lo = i.saturating_sub(1) / core[a];
        let hi = ((i + 1) / core[a]).min(counts[a] - 1);
        lo..=hi
    };
    for k in slab.lo[2]..slab.hi[2] {
        for j in slab.lo[1]..slab.hi[1] {
            for i in slab.lo[0]..slab.hi[0] {
                let value = v.voxel(i, j, k) as f32;
                for bz in bricks(2, k) {
                    for by in bricks(1, j) {
                        for bx in bricks(0, i) {
                            let b = bx as usize
                                + counts[0] as usize
                                    * (by as usize + counts[1] as usize * bz as usize);
                            mn[b] = mn[b].min(value);
                            mx[b] = mx[b].max(value);
                        }
                    }
                }
            }
        }
    }
    (mn, mx)
}

/// A failure injected on one rank for the failure tests: `VOLSLICE_FAULT=RANK:STAGE` makes
/// rank RANK fail at STAGE (`read`: its part cannot be read; `render`: the GPU fails).
struct Fault(Option<String>);

impl Fault {
    fn from_env(rank: usize) -> Fault {
        let spec = std::env::var("VOLSLICE_FAULT").ok();
        Fault(spec.and_then(|s| {
            let (r, stage) = s.split_once(':')?;
            (r.trim().parse::<usize>().ok()? == rank).then(|| stage.trim().to_string())
        }))
    }

    fn check(&self, stage: &str) -> Result<()> {
        match &self.0 {
            Some(s) if s == stage => Err(Error::param(
                "VOLSLICE_FAULT",
                format!("a failure injected at {stage} (the failure tests)"),
            )),
            _ => Ok(()),
        }
    }
}
