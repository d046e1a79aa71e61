//! Where a 3D-texture method's volume lives: one texture (shared with the context's other
//! renderers), an atlas of the bricks a frame may read, or bricks drawn one by one and streamed
//! through the memory budget. One state machine for the ray caster and view-aligned slicing:
//! each frame [`VolumeStore::sync`] plans the layout, keeps what still matches and frees the
//! old storage before it allocates the new.

use crate::error::Result;
use crate::gpu::volume::{GpuVolume, VolumeSlot};
use crate::gpu::{GpuContext, VolumeFormat};
use crate::scene::Scene;

use super::{atlas_bytes, bricks_in_part, BrickFrames, BrickLayout, Bricking, GpuAtlas};
use super::{GpuBricks, StreamStats};

/// The bricks an atlas of `layout` holds (`in_use`) and the value each left-out brick reads
/// (`fill`), as a method that reads atlases decides them.
pub(crate) type AtlasBricks<'a> = &'a dyn Fn(&BrickLayout) -> (Vec<bool>, Vec<f32>);

/// What a method asks of [`VolumeStore::sync`].
pub(crate) struct StoragePlan<'a> {
    /// The volume's texel format.
    pub(crate) format: VolumeFormat,
    /// The bricking options (forced brick size, memory budget).
    pub(crate) bricking: &'a Bricking,
    /// The apron of bricks drawn one by one: how far the method's samples reach past a
    /// brick's core (trilinear reads and gradients, pre-integrated slabs).
    pub(crate) streamed_apron: [u32; 3],
    /// `Some` where the method can read an atlas (view-aligned slicing), which it prefers to
    /// streaming wherever the atlas fits the device and the budget and the frame is not a
    /// part: which bricks it holds. Atlas slots have one voxel of apron.
    pub(crate) atlas: Option<AtlasBricks<'a>>,
}

/// The volume's storage.
#[derive(Debug)]
enum Stored {
    Single(VolumeSlot),
    Atlas(Box<GpuAtlas>),
    Streamed(Box<BrickFrames>),
}

/// A method's volume storage; empty until the first [`VolumeStore::sync`].
#[derive(Debug, Default)]
pub(crate) struct VolumeStore {
    stored: Option<Stored>,
}

impl VolumeStore {
    /// Makes the storage what `plan` asks for `scene`'s volume; true when what a method binds
    /// changed (its bind groups and the data it derived from the storage must follow).
    ///
    /// One texture where the layout is one brick (refused for a sort-last part, which is drawn
    /// brick by brick); else an atlas where the plan reads one, it fits and the frame is not a
    /// part; else bricks drawn one by one, with the plan's apron.
    pub(crate) fn sync(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        plan: &StoragePlan<'_>,
    ) -> Result<bool> {
        let volume = scene.volume();
        let (format, bricking) = (plan.format, plan.bricking);
        let max_side = ctx.limits().max_texture_dimension_3d;
        let first_apron = if plan.atlas.is_some() {
            [1; 3]
        } else {
            plan.streamed_apron
        };
        let layout = BrickLayout::plan(
            volume.dims(),
            first_apron,
            max_side,
            format.bytes(),
            bricking,
            scene.part(),
        )?;
        if layout.is_single() {
            bricks_in_part(&layout, scene)?;
            let mut slot = match self.stored.take() {
                Some(Stored::Single(slot)) => Some(slot),
                // Free the bricks before the whole texture is allocated.
                _ => None,
            };
            let was_single = slot.is_some();
            bricking.check_single(volume.dims(), format.bytes())?;
            let changed = VolumeSlot::sync(&mut slot, ctx, scene, format)?;
            self.stored = slot.map(Stored::Single);
            return Ok(changed || !was_single);
        }
        if let Some(bricks) = plan.atlas {
            let (in_use, fill) = bricks(&layout);
            let fits = atlas_bytes(ctx, &layout, &in_use, format)
                .is_ok_and(|bytes| bricking.memory_budget.is_none_or(|b| bytes <= b));
            if fits && scene.part().is_none() {
                if matches!(&self.stored, Some(Stored::Atlas(a))
                    if a.matches(scene.volume_arc(), format, &layout, &in_use))
                {
                    return Ok(false);
                }
                self.stored = None;
                let atlas = GpuAtlas::new(
                    ctx,
                    scene.volume_arc(),
                    format,
                    layout,
                    in_use,
                    &fill,
                    bricking.memory_budget,
                )?;
                self.stored = Some(Stored::Atlas(Box::new(atlas)));
                return Ok(true);
            }
        }
        let layout = if plan.atlas.is_some() {
            BrickLayout::plan(
                volume.dims(),
                plan.streamed_apron,
                max_side,
                format.bytes(),
                bricking,
                scene.part(),
            )?
        } else {
            layout
        };
        if matches!(&self.stored, Some(Stored::Streamed(f))
            if f.gpu.matches(scene.volume_arc(), format, &layout))
        {
            return Ok(false);
        }
        self.stored = None;
        let gpu = GpuBricks::new(ctx, scene.volume_arc(), format, layout);
        self.stored = Some(Stored::Streamed(Box::new(BrickFrames::new(gpu))));
        Ok(true)
    }

    /// The one texture, where the volume is one.
    pub(crate) fn single(&self) -> Option<&GpuVolume> {
        match &self.stored {
            Some(Stored::Single(slot)) => Some(slot.gpu()),
            _ => None,
        }
    }

    /// The atlas, where the volume is one.
    pub(crate) fn atlas(&self) -> Option<&GpuAtlas> {
        match &self.stored {
            Some(Stored::Atlas(atlas)) => Some(atlas),
            _ => None,
        }
    }

    /// The bricks drawn one by one, where the volume is streamed.
    pub(crate) fn streamed(&self) -> Option<&BrickFrames> {
        match &self.stored {
            Some(Stored::Streamed(frames)) => Some(frames),
            _ => None,
        }
    }

    /// The same, to prepare a frame.
    pub(crate) fn streamed_mut(&mut self) -> Option<&mut BrickFrames> {
        match &mut self.stored {
            Some(Stored::Streamed(frames)) => Some(frames),
            _ => None,
        }
    }

    /// The layout of the volume's textures: one brick for one texture, the atlas's or the
    /// streamed bricks' cut.
    pub(crate) fn layout(&self) -> Option<BrickLayout> {
        match self.stored.as_ref()? {
            Stored::Single(slot) => Some(BrickLayout::single(slot.gpu().dims())),
            Stored::Atlas(atlas) => Some(atlas.layout().clone()),
            Stored::Streamed(frames) => Some(frames.gpu.layout().clone()),
        }
    }

    /// What the last streamed frame streamed (nothing for one texture or an atlas).
    pub(crate) fn stream_stats(&self) -> StreamStats {
        self.streamed()
            .map_or_else(Default::default, BrickFrames::stats)
    }

    /// Bytes held: the texture (shared with the context, counted here too), the atlas, or the
    /// resident bricks and their ping-pong images.
    pub(crate) fn memory_bytes(&self) -> u64 {
        match &self.stored {
            None => 0,
            Some(Stored::Single(slot)) => slot.gpu().memory_bytes(),
            Some(Stored::Atlas(atlas)) => atlas.memory_bytes(),
            Some(Stored::Streamed(frames)) => frames.memory_bytes(),
        }
    }
}
