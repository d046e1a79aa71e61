//! Where the volume lives: one texture shared with the context, an atlas of bricks, or bricks
//! drawn one by one and streamed through the budget.

use super::pipelines::ViewAlignedOverrides;
use super::*;
use crate::gpu::bricks::{BrickLayout, StoragePlan};
use crate::gpu::pipeline::{F32Bits, ModeOverrides};

/// Whether `scene` composites (the mode whose skipping follows the transfer function).
fn composites(scene: &Scene) -> bool {
    *scene.mode() == crate::scene::mode::RenderMode::Composite
}

impl ViewAlignedSlicer {
    pub(super) fn sync_volume(&mut self, scene: &Scene, longest_slab: f64) -> Result<()> {
        let format = self.volume_format(scene.volume());
        let volume_changed = self.sync_storage(scene, format, longest_slab)?;
        let ctx = &self.ctx;
        // The skip distances of the classification build_geometry made (none without
        // skipping, nor in the other modes, which do not leap: one texel of distance 0, and
        // the pipeline compiles leaps out).
        let generation = (self.options.empty_space_skipping && composites(scene))
            .then(|| self.occupancy.distances().2);
        let leaps_changed = self.leaps.as_ref().map(|l| l.1) != Some(generation.unwrap_or(0));
        if leaps_changed {
            let (distances, dims, _) = self.occupancy.distances();
            let dims = if generation.is_some() {
                dims
            } else {
                [1, 1, 1]
            };
            let texture = crate::gpu::resources::occupancy_texture(
                ctx,
                "volslice view-aligned skip distances",
                dims,
            );
            if generation.is_some() {
                crate::gpu::resources::write_3d(ctx, &texture, distances, dims);
            }
            self.leaps = Some((texture, generation.unwrap_or(0)));
        }
        if self.store.streamed().is_some() {
            // Each brick binds its own group 1 (prepare).
            self.bind_group = None;
            return Ok(());
        }
        if !volume_changed && !leaps_changed && self.bind_group.is_some() {
            return Ok(());
        }
        let Some((leaps, _)) = &self.leaps else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let leaps_view = leaps.create_view(&Default::default());
        let (view, sampler, atlas_uniforms, page) = match (self.store.single(), self.store.atlas())
        {
            (Some(gpu), _) => (
                gpu.view(),
                gpu.sampler(),
                &self.no_atlas.uniforms,
                &self.no_atlas.page_view,
            ),
            (None, Some(a)) => (a.view(), a.sampler(), a.uniforms(), a.page_view()),
            (None, None) => return Err(crate::gpu::not_prepared(Method::ViewAligned)),
        };
        self.bind_group = Some(crate::gpu::resources::volume3d_group(
            ctx,
            "volslice view-aligned volume",
            &self.volume_layout,
            crate::gpu::resources::Volume3dGroup {
                uniforms: &self.va_buffer,
                volume: (view, sampler),
                skip: &leaps_view,
                brick: &self.whole_volume,
                atlas: (atlas_uniforms, page),
            },
        ));
        Ok(())
    }

    /// Makes the volume one texture, or an atlas of the bricks a frame may read where it does
    /// not fit one, the budget, or `bricking` asks for bricks, or bricks drawn one by one where
    /// the atlas does not fit either ([`VolumeStore::sync`]); true when what is bound changed.
    pub(super) fn sync_storage(
        &mut self,
        scene: &Scene,
        format: VolumeFormat,
        longest_slab: f64,
    ) -> Result<bool> {
        let volume = scene.volume();
        let grid = self.occupancy.grid();
        let (distances, _, _) = self.occupancy.distances();
        // The other modes read every brick: a brick the transfer function makes transparent
        // still holds values a projection or an isosurface sees.
        let skipping = self.options.empty_space_skipping && composites(scene);
        let preintegrated = self.decision.chosen.is_preintegrated();
        let atlas_bricks = |layout: &BrickLayout| {
            // Post-classified with skipping: a brick no visible sample lies in or next to (the
            // gradient's reach) is left out. Pre-integrated slabs read both ends wherever they
            // lie, so every brick stays.
            let in_use = match grid {
                Some(g) if skipping && !preintegrated => {
                    crate::gpu::bricks::bricks_in_use(layout, g, distances, 1)
                }
                _ => vec![true; layout.len()],
            };
            // A left-out brick's samples read a value of a skip-grid brick its core overlaps:
            // all of those are transparent under the transfer function.
            let fill: Vec<f32> = layout
                .bricks()
                .map(|b| match grid {
                    Some(g) => {
                        let e = g.brick_size();
                        let [i, j, k] = [0, 1, 2].map(|a| (b.lo[a] / e).min(g.dims()[a] - 1));
                        g.range(i, j, k).0
                    }
                    None => 0.0,
                })
                .collect();
            (in_use, fill)
        };
        let plan = StoragePlan {
            format,
            bricking: &self.options.bricking,
            // Pre-integrated slabs reach the farther plane from their front sample's brick.
            streamed_apron: crate::gpu::occupancy::brick_apron(
                self.decision.chosen,
                longest_slab,
                volume.spacing(),
            ),
            atlas: Some(&atlas_bricks),
        };
        let changed = self.store.sync(&self.ctx, scene, &plan)?;
        // Streamed, a frame draws the bricks of its part that hold a visible sample.
        self.streamed_in_use = match self.store.streamed() {
            Some(frames) => {
                let layout = frames.gpu.layout();
                let in_part = crate::gpu::bricks::bricks_in_part(layout, scene)?;
                match grid {
                    Some(g) if skipping => {
                        crate::gpu::bricks::bricks_in_use(layout, g, distances, 0)
                    }
                    _ => vec![true; layout.len()],
                }
                .into_iter()
                .zip(in_part)
                .map(|(used, ours)| used && ours)
                .collect()
            }
            None => Vec::new(),
        };
        Ok(changed)
    }

    /// Prepares a brick-by-brick frame (`frames`): its pipelines, then the bricks drawn in
    /// visibility order, streaming through the budget. Returns the bricks drawn.
    pub(super) fn prepare_bricks(
        &mut self,
        scene: &Scene,
        cam: &CameraFrame,
        view_format: wgpu::TextureFormat,
    ) -> Result<u32> {
        let footprint = [Some(composite::FOOTPRINT_LAYOUT)];
        let overrides = ViewAlignedOverrides {
            shading: scene.light().is_some(),
            perspective: cam.perspective,
            atlas: false,
            bricked: true,
            opacity_correction: self.options.opacity_correction,
            front_to_back: false,
            preintegrated: self.decision.chosen.is_preintegrated(),
            leaps: false,
            termination: self.threshold.map(F32Bits::new),
            // Streamed bricks composite only (prepare refuses the other modes there).
            mode: ModeOverrides::default(),
        };
        let desc = |vertex: &'static str, fragment: &str, format| {
            PipelineDesc::bufferless(
                "volslice view-aligned bricks",
                &self.shader_pipeline_layout,
                &self.shader,
                (vertex, fragment),
                format,
            )
            .overrides(overrides)
        };
        let between = self.pipelines.get(
            &self.ctx,
            &desc(
                "vs_footprint",
                "fs_brick_bits",
                wgpu::TextureFormat::Rgba32Uint,
            )
            .vertices(wgpu::PrimitiveTopology::TriangleList, &footprint),
        )?;
        let fragment = crate::gpu::fragment_entry("fs_brick", view_format);
        let last = self
            .pipelines
            .get(&self.ctx, &desc("vs_fullscreen", &fragment, view_format))?;
        let in_use = &self.streamed_in_use;
        let (Some(frames), Some((leaps, _))) = (self.store.streamed_mut(), &self.leaps) else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let volume = scene.volume();
        let order: Vec<usize> = frames
            .gpu
            .layout()
            .visibility_order(cam, volume.box_min(), volume.spacing())
            .into_iter()
            .filter(|&i| in_use[i])
            .collect();
        let drawn = order.len() as u32;
        let leaps_view = leaps.create_view(&Default::default());
        let (ctx, layout, va) = (&self.ctx, &self.volume_layout, &self.va_buffer);
        let no_atlas = &self.no_atlas;
        frames.prepare(
            ctx,
            cam,
            volume,
            order,
            self.options.bricking.memory_budget,
            self.compositor.prev_layout(),
            &crate::gpu::bricks::BrickPipelines {
                between: &between,
                last: &last,
                scene: self.scene_binding.group(),
            },
            &mut |view, sampler, brick| {
                crate::gpu::resources::volume3d_group(
                    ctx,
                    "volslice view-aligned brick",
                    layout,
                    crate::gpu::resources::Volume3dGroup {
                        uniforms: va,
                        volume: (view, sampler),
                        skip: &leaps_view,
                        brick,
                        atlas: (&no_atlas.uniforms, &no_atlas.page_view),
                    },
                )
            },
        )?;
        self.brick_prepared = Some([between, last]);
        Ok(drawn)
    }

    /// What the last brick-by-brick frame streamed (nothing for one texture or the atlas).
    pub fn stream_stats(&self) -> crate::gpu::bricks::StreamStats {
        self.store.stream_stats()
    }
}
