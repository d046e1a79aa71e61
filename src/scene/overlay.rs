//! A segmentation drawn over the image it segments ([`Overlay`], [`Scene::with_overlay`]).
//!
//! The overlay is a label map on a grid of its own, placed in the patient frame by its own
//! orientation (affine), classified by its own [`LabelTable`]. It is one medium with the
//! image: at every sample the methods take of the image, the overlay is sampled at the same
//! point ([`labels::label_sample`]'s winner of the 8 voxels around it, so no false labels)
//! and the two are combined as the emission-absorption model combines two media in one place
//! ([`mix_media`]): their extinctions add, and the colour is the extinction-weighted mean of
//! the two colours. The combined segment then gets the opacity of its length, as a lone
//! medium would. Outside the overlay's box the overlay adds nothing; outside the image's box
//! (or its crop) nothing is drawn, as without an overlay.
//!
//! The two volumes' voxel grids meet through the patient frame: an image point in its box
//! frame goes to the world (RAS+, mm) by the image's orientation and from there into the
//! overlay's box frame by the inverse of the overlay's ([`Scene::overlay_from_box`]). Two
//! volumes without an orientation share the centre of their boxes (each one's world origin).
//!
//! What an overlay is drawn with: composite mode, post-classification (a slab is no linear
//! ramp of one field), the image's headlight on the image's colour only (the overlay's labels
//! are emissive: a label field has no gradient of its own to shade by here), and every GPU
//! method, slicers included. Empty-space skipping stays exact: a brick is empty only where the
//! image's transfer function and the overlay's table are both transparent over it
//! ([`Overlay::visible_in`]).
//!
//! [`Scene::with_overlay`]: crate::Scene::with_overlay
//! [`Scene::overlay_from_box`]: crate::Scene::overlay_from_box

use std::sync::Arc;

use glam::{DMat4, DVec3};

use crate::error::{Error, Result};
use crate::scene::labels::{self, LabelTable};
use crate::scene::optics;
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::Volume;

/// A label map over the scene's image, with its table; see the [module docs](self).
#[derive(Clone, Debug)]
pub struct Overlay {
    volume: Arc<Volume>,
    table: LabelTable,
    tf: TransferFunction,
    /// Blocks of [`BLOCK`]^3 voxels holding a visible voxel (a table entry with opacity above
    /// 0), summed over blocks `[0, i) x [0, j) x [0, k)`: `(bx + 1) (by + 1) (bz + 1)` counts,
    /// x fastest (a sixteenth of the labels' bytes at most).
    visible: Arc<Vec<u32>>,
}

/// The edge, in voxels, of the blocks [`Overlay::visible_in`] answers for.
const BLOCK: u32 = 4;

impl PartialEq for Overlay {
    fn eq(&self, other: &Overlay) -> bool {
        Arc::ptr_eq(&self.volume, &other.volume) && self.table == other.table
    }
}

impl Overlay {
    /// The label map `volume` (its kind must be [`labels::VolumeKind::Labels`]) classified
    /// by `table`. Refused: a scalar volume, one holding only a window, and a value span
    /// wider than [`labels::MAX_LABEL_SPAN`].
    pub fn new(volume: impl Into<Arc<Volume>>, table: LabelTable) -> Result<Overlay> {
        let volume = volume.into();
        if !volume.is_labels() {
            return Err(Error::param(
                "overlay",
                "the overlay must be a label map (a segmentation): read it as labels \
                 (Volume::with_kind(VolumeKind::Labels))",
            ));
        }
        if volume.is_partial() {
            return Err(Error::param(
                "overlay",
                "the overlay holds only a window of its voxels; give it whole",
            ));
        }
        let (lo, hi) = volume.value_range();
        if hi - lo > labels::MAX_LABEL_SPAN {
            return Err(Error::param(
                "overlay",
                format!(
                    "its labels span {lo}..{hi}, wider than the {} values the GPU table holds",
                    labels::MAX_LABEL_SPAN
                ),
            ));
        }
        let tf = table.transfer_function()?;
        let visible = Arc::new(visible_sums(&volume, &tf));
        Ok(Overlay {
            volume,
            table,
            tf,
            visible,
        })
    }

    /// The overlay's label map.
    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// The shared handle of the label map (renderers compare it to know when to re-upload).
    pub fn volume_arc(&self) -> &Arc<Volume> {
        &self.volume
    }

    /// The overlay's label table.
    pub fn table(&self) -> &LabelTable {
        &self.table
    }

    /// The categorical transfer function of the table ([`LabelTable::transfer_function`]).
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }

    /// The length the table's opacities are defined for: the overlay's smallest spacing.
    pub fn opacity_unit_distance(&self) -> f64 {
        self.volume.min_spacing()
    }

    /// The overlay's colour and extinction (per world unit) at `q`, a point in its own box
    /// frame: the winning label's entry; `None` outside its box or where the label is
    /// transparent.
    pub fn classify(&self, q: DVec3) -> Option<([f64; 3], f64)> {
        let (lo, hi) = (self.volume.box_min(), self.volume.box_max());
        if q.cmplt(lo).any() || q.cmpgt(hi).any() {
            return None;
        }
        let (c, a) = self.tf.eval(labels::label_sample(&self.volume, q));
        (a > 0.0).then(|| (c, optics::extinction(a, self.opacity_unit_distance())))
    }

    /// Whether a voxel whose label the table shows may lie in the voxel-index box `[lo, hi]`
    /// (continuous indices, clamped to the volume; voxel `i` counts when `lo <= i <= hi`
    /// after rounding outward): exact at blocks of [`BLOCK`]^3 voxels (a block with a visible
    /// voxel counts whole), in constant time. False guarantees that every sample the box's
    /// points take of the overlay is transparent.
    pub fn visible_in(&self, lo: DVec3, hi: DVec3) -> bool {
        let dims = self.volume.dims();
        let blocks = dims.map(|d| d.div_ceil(BLOCK));
        let mut a = [0usize; 3];
        let mut b = [0usize; 3];
        for k in 0..3 {
            let n = f64::from(dims[k]);
            let l = lo[k].floor().clamp(0.0, n);
            let h = (hi[k].ceil() + 1.0).clamp(0.0, n);
            if h.is_nan() || l.is_nan() || h <= l {
                return false;
            }
            // Voxels [l, h) lie in blocks [l / BLOCK, ceil(h / BLOCK)).
            a[k] = (l as u32 / BLOCK) as usize;
            b[k] = (h as u32).div_ceil(BLOCK).min(blocks[k]) as usize;
        }
        let (nx, ny) = (blocks[0] as usize + 1, blocks[1] as usize + 1);
        let s = |i: usize, j: usize, k: usize| i64::from(self.visible[i + nx * (j + ny * k)]);
        let count = s(b[0], b[1], b[2]) - s(a[0], b[1], b[2]) - s(b[0], a[1], b[2])
            + s(a[0], a[1], b[2])
            - s(b[0], b[1], a[2])
            + s(a[0], b[1], a[2])
            + s(b[0], a[1], a[2])
            - s(a[0], a[1], a[2]);
        count > 0
    }
}

/// The box-frame point of `volume` to its world (RAS+, mm) point.
pub(crate) fn world_from_box_point(volume: &Volume) -> DMat4 {
    let s = volume.spacing();
    let voxel_from_box = DMat4::from_translation(-volume.box_min() / s - DVec3::splat(0.5))
        * DMat4::from_scale(DVec3::ONE / s);
    volume.world_from_voxel() * voxel_from_box
}

/// A volume's texture coordinates (`[0, 1]^3` over its box) to its box-frame point.
pub(crate) fn box_point_from_tex(volume: &Volume) -> DMat4 {
    DMat4::from_translation(volume.box_min()) * DMat4::from_scale(volume.extent())
}

/// Two media in one place: `(rgb, sigma)` each, extinction per world unit, combined into one
/// ([module docs](self)): extinctions add, colours are weighted by extinction. An infinite
/// extinction (opacity 1) wins outright (two such share their colour). Twin of `mix_media` in
/// `shaders/common.wgsl`.
pub fn mix_media(a: ([f64; 3], f64), b: ([f64; 3], f64)) -> ([f64; 3], f64) {
    let (wa, wb) = match (a.1.is_infinite(), b.1.is_infinite()) {
        (true, true) => (1.0, 1.0),
        (true, false) => (1.0, 0.0),
        (false, true) => (0.0, 1.0),
        (false, false) => (a.1, b.1),
    };
    let w = wa + wb;
    if w.is_nan() || w <= 0.0 {
        return a;
    }
    let c = [0, 1, 2].map(|i| (a.0[i] * wa + b.0[i] * wb) / w);
    (c, a.1 + b.1)
}

/// [`Overlay::visible`]'s prefix sums over blocks.
fn visible_sums(volume: &Volume, tf: &TransferFunction) -> Vec<u32> {
    let [nx, ny, nz] = volume.dims().map(|d| d as usize);
    let [bx, by, bz] = volume.dims().map(|d| d.div_ceil(BLOCK) as usize);
    let b = BLOCK as usize;
    let mut any = vec![false; bx * by * bz];
    let data = volume.data();
    // The table's opacity per distinct value, looked up once per run of equal values.
    let mut last = (f64::NAN, false);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let v = data.get(i + nx * (j + ny * k));
                if v != last.0 {
                    last = (v, tf.eval(v).1 > 0.0);
                }
                if last.1 {
                    any[i / b + bx * (j / b + by * (k / b))] = true;
                }
            }
        }
    }
    let (sx, sy) = (bx + 1, by + 1);
    let mut sums = vec![0u32; sx * sy * (bz + 1)];
    for k in 0..bz {
        for j in 0..by {
            let mut row = 0u32;
            for i in 0..bx {
                row += u32::from(any[i + bx * (j + by * k)]);
                let at = (i + 1) + sx * ((j + 1) + sy * (k + 1));
                sums[at] = row + sums[at - sx] + sums[at - sx * sy] - sums[at - sx - sx * sy];
            }
        }
    }
    sums
}

/// What empty-space skipping depends on through a scene's overlay ([`occupancy_key`]).
#[cfg(feature = "gpu")]
pub(crate) type OverlayKey = (usize, LabelTable, [u64; 16]);

/// What the empty-space skipping of `scene` depends on through its overlay (the label map,
/// its table and where it lies), for the renderers' occupancy caches; `None` without one.
#[cfg(feature = "gpu")]
pub(crate) fn occupancy_key(scene: &crate::Scene) -> Option<OverlayKey> {
    let o = scene.overlay()?;
    let m = scene.overlay_from_box()?.to_cols_array().map(f64::to_bits);
    Some((Arc::as_ptr(o.volume_arc()) as usize, o.table().clone(), m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::labels::{LabelEntry, VolumeKind};
    use crate::scene::volume::ScalarData;

    fn labels(dims: [u32; 3], data: Vec<u8>) -> Volume {
        Volume::new(dims, [1.0; 3], ScalarData::U8(data))
            .unwrap()
            .with_kind(VolumeKind::Labels)
            .unwrap()
    }

    #[test]
    fn visible_in_counts_the_box() {
        // 12^3 voxels, blocks of 4: one visible voxel at (5, 6, 7), in block (1, 1, 1).
        let mut data = vec![0u8; 12 * 12 * 12];
        data[5 + 12 * (6 + 12 * 7)] = 1;
        let o = Overlay::new(
            labels([12; 3], data.clone()),
            LabelTable::default_for(&labels([12; 3], data)).unwrap(),
        )
        .unwrap();
        assert!(o.visible_in(DVec3::new(5.0, 6.0, 7.0), DVec3::new(5.0, 6.0, 7.0)));
        assert!(o.visible_in(DVec3::ZERO, DVec3::splat(11.0)));
        // Blocks, not voxels: (4, 4, 4) shares the voxel's block.
        assert!(o.visible_in(DVec3::splat(4.0), DVec3::splat(4.0)));
        assert!(!o.visible_in(DVec3::ZERO, DVec3::new(2.0, 11.0, 11.0)));
        assert!(!o.visible_in(DVec3::new(8.0, 0.0, 0.0), DVec3::splat(11.0)));
        // A point between voxels reads its upper neighbours too.
        assert!(o.visible_in(DVec3::splat(3.5), DVec3::splat(3.6)));
        assert!(!o.visible_in(DVec3::splat(1.5), DVec3::splat(2.0)));
    }

    #[test]
    fn mix_media_adds_extinctions_and_weighs_colours() {
        let (c, s) = mix_media(([1.0, 0.0, 0.0], 1.0), ([0.0, 0.0, 1.0], 3.0));
        assert_eq!(s, 4.0);
        assert_eq!(c, [0.25, 0.0, 0.75]);
        let (c, s) = mix_media(([1.0, 0.0, 0.0], f64::INFINITY), ([0.0, 0.0, 1.0], 3.0));
        assert!(s.is_infinite());
        assert_eq!(c, [1.0, 0.0, 0.0]);
        assert_eq!(mix_media(([0.5; 3], 0.0), ([0.0; 3], 0.0)), ([0.5; 3], 0.0));
    }

    #[test]
    fn a_scalar_overlay_is_refused() {
        let v = Volume::new(
            [2, 2, 2],
            [1.0; 3],
            ScalarData::U8(vec![0, 1, 0, 1, 0, 1, 0, 1]),
        )
        .unwrap();
        let table = LabelTable::new(vec![LabelEntry {
            value: 1,
            name: None,
            color: [1.0, 0.0, 0.0],
            opacity: 0.5,
            visible: true,
        }])
        .unwrap();
        let e = Overlay::new(v, table).unwrap_err().to_string();
        assert!(e.contains("label map"), "{e}");
    }
}
