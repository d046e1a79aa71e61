//! Sort-last compositing: binary swap with folding, in visibility order, over any [`Comm`].
//!
//! Each rank holds the image of its [`Part`](super::Part) of the volume (linear premultiplied
//! RGBA, the same size on every rank). [`composite`] combines them with *over* in the order the
//! kd-tree's planes give for the camera, and leaves the full image on rank 0:
//!
//! 1. **Fold**: rank `p + j` sends its whole image to rank `j`, which composites the two by
//!    their super-leaf's split (`p` = [`KdTree::swap_ranks`]).
//! 2. **Binary swap** over the `p` swap ranks: at stage `s = 0, 1, ...` rank `r` pairs with
//!    `r ^ 2^s` (they meet at the node `s + 1` levels above their super-leaves). Both hold the
//!    same pixel range `[a, b)` of the flattened image; it splits at `(a + b) / 2`, the lower
//!    rank of the pair keeps the first half and the higher the second, each sends the other
//!    half to its partner and composites what it receives into the half it keeps, front and
//!    back by the meeting node's split.
//! 3. **Gather**: every swap rank sends its final range to rank 0, which assembles the image.
//!
//! Pixel ranges may be empty (images with fewer pixels than ranks): the messages are then
//! empty, and still sent, so every rank sends what binary swap predicts.

use web_time::Instant;

use super::comm::Comm;
use super::kdtree::{KdTree, Split};
use crate::error::{Error, Result};
use crate::image::Image;

/// What one rank spent compositing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CompositeStats {
    /// Wall time of [`composite`] on this rank, in seconds (waiting for peers included).
    pub seconds: f64,
    /// Bytes of pixels this rank sent.
    pub bytes_sent: u64,
    /// Bytes of pixels this rank received.
    pub bytes_received: u64,
    /// Point-to-point messages this rank sent or received (an exchange counts two).
    pub messages: u32,
}

pub use crate::image::over;

/// Composites `mine` (low side of `split`) with `theirs` (high side) into `mine`, in the order
/// `low_in_front` gives for the split. `mine_is_low` swaps the sides.
fn merge(
    mine: &mut [[f32; 4]],
    theirs: &[[f32; 4]],
    split: Split,
    mine_is_low: bool,
    low_in_front: &dyn Fn(usize, u32) -> bool,
) {
    let mine_in_front = low_in_front(split.axis, split.voxel) == mine_is_low;
    if mine_in_front {
        for (m, t) in mine.iter_mut().zip(theirs) {
            *m = over(*m, *t);
        }
    } else {
        for (m, t) in mine.iter_mut().zip(theirs) {
            *m = over(*t, *m);
        }
    }
}

/// The pixel range swap rank `rank` holds after its first `stages` binary-swap stages, of an
/// image of `pixels` pixels: `[a, b)`, halved at `(a + b) / 2` per stage, the lower rank of each
/// pair keeping the first half.
pub fn swap_range(rank: usize, stages: u32, pixels: usize) -> (usize, usize) {
    let (mut a, mut b) = (0, pixels);
    for s in 0..stages {
        let mid = (a + b) / 2;
        if (rank >> s) & 1 == 0 {
            b = mid;
        } else {
            a = mid;
        }
    }
    (a, b)
}

fn floats(pixels: &[[f32; 4]]) -> &[f32] {
    bytemuck::cast_slice(pixels)
}

fn floats_mut(pixels: &mut [[f32; 4]]) -> &mut [f32] {
    bytemuck::cast_slice_mut(pixels)
}

const PIXEL_BYTES: u64 = 16;

/// Composites every rank's `image` of its part of `tree` into one image on rank 0.
///
/// `low_in_front(axis, plane_voxel)` tells, for a split plane of the tree, whether its low side
/// (smaller voxel coordinates) is in front of the high side for every ray: with a perspective
/// camera, whether the eye is on the low side of the plane; with an orthographic one, whether
/// the view direction points along `+axis`. Every rank must pass images of the same size
/// ([`LocalComm`](super::LocalComm) reports a mismatch as an error; MPI aborts on a truncated
/// message).
///
/// Returns the full image on rank 0 and `None` elsewhere, with this rank's statistics.
///
/// # Errors
///
/// [`Error::Distributed`] when `comm` has not `tree.ranks()` ranks, or a message fails.
pub fn composite<C: Comm + ?Sized>(
    comm: &C,
    tree: &KdTree,
    image: &Image,
    low_in_front: &dyn Fn(usize, u32) -> bool,
) -> Result<(Option<Image>, CompositeStats)> {
    let start = Instant::now();
    let rank = comm.rank();
    let size = comm.size();
    if size != tree.ranks() {
        return Err(Error::Distributed {
            message: format!(
                "rank {rank} of {size}: the kd-tree was built for {} ranks",
                tree.ranks()
            ),
        });
    }
    let mut stats = CompositeStats::default();
    let n = image.pixels().len();
    let p = tree.swap_ranks();
    let finish = |mut stats: CompositeStats, out: Option<Image>| {
        stats.seconds = start.elapsed().as_secs_f64();
        Ok((out, stats))
    };

    // Fold.
    if rank >= p {
        comm.send(rank - p, floats(image.pixels()))?;
        stats.bytes_sent += n as u64 * PIXEL_BYTES;
        stats.messages += 1;
        return finish(stats, None);
    }
    let mut current = image.pixels().to_vec();
    let mut incoming = vec![[0.0f32; 4]; n];
    if let Some(split) = tree.fold_split(rank) {
        comm.recv(rank + p, floats_mut(&mut incoming))?;
        stats.bytes_received += n as u64 * PIXEL_BYTES;
        stats.messages += 1;
        merge(&mut current, &incoming, split, true, low_in_front);
    }

    // Binary swap.
    let (mut a, mut b) = (0, n);
    for stage in 0..tree.stages() {
        let partner = rank ^ (1 << stage);
        let split = tree
            .swap_split(stage, rank)
            .ok_or_else(|| Error::Distributed {
                message: format!("rank {rank} of {size}: no split for swap stage {stage}"),
            })?;
        let mid = (a + b) / 2;
        let low = rank < partner;
        let (keep, give) = if low {
            ((a, mid), (mid, b))
        } else {
            ((mid, b), (a, mid))
        };
        let got = &mut incoming[..keep.1 - keep.0];
        comm.exchange(partner, floats(&current[give.0..give.1]), floats_mut(got))?;
        stats.bytes_sent += (give.1 - give.0) as u64 * PIXEL_BYTES;
        stats.bytes_received += (keep.1 - keep.0) as u64 * PIXEL_BYTES;
        stats.messages += 2;
        merge(&mut current[keep.0..keep.1], got, split, low, low_in_front);
        (a, b) = keep;
    }

    // Gather.
    if rank != 0 {
        comm.send(0, floats(&current[a..b]))?;
        stats.bytes_sent += (b - a) as u64 * PIXEL_BYTES;
        stats.messages += 1;
        return finish(stats, None);
    }
    for peer in 1..p {
        let (pa, pb) = swap_range(peer, tree.stages(), n);
        comm.recv(peer, floats_mut(&mut current[pa..pb]))?;
        stats.bytes_received += (pb - pa) as u64 * PIXEL_BYTES;
        stats.messages += 1;
    }
    let out = Image::from_pixels(image.width(), image.height(), current).ok_or_else(|| {
        Error::Distributed {
            message: format!(
                "rank 0 of {size}: the image's pixel count does not match its {}x{} size",
                image.width(),
                image.height()
            ),
        }
    })?;
    finish(stats, Some(out))
}
