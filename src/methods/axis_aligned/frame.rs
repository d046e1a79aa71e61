//! One frame: the stack and slices for the view, their pipelines and bind groups (the
//! renderer's `prepare`), and their passes recorded into the view (`encode`).

use super::*;

impl AxisAlignedSlicer {
    fn prepare_frame(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        let shaded = scene.shading().is_some();
        let mode = crate::gpu::pipeline::ModeOverrides::of(scene);
        let composite = mode.composite();
        if scene.part().is_some() {
            crate::gpu::composite_only(Method::AxisAligned, scene, "a part of a volume")?;
        }
        if self.options.crossfade_deg.is_some() {
            crate::gpu::composite_only(Method::AxisAligned, scene, "a cross-fade")?;
        }
        let h = spec.sample_distance(scene)?;
        let cam = scene.camera_frame(spec.width, spec.height)?;
        // Rays cross the slices h apart (SampleDistance), h / |c| apart (AlongAxis), or one
        // layer over |c| apart (Layers).
        let (step, model) = match self.options.slice_spacing {
            SliceSpacing::SampleDistance => (h, StepModel::Along),
            SliceSpacing::AlongAxis => (h, StepModel::AxisAligned),
            SliceSpacing::Layers => (scene.volume().min_spacing(), StepModel::AxisAligned),
        };
        // The other modes are one pass of every slice.
        let o = &self.options;
        let threshold;
        (self.decision, threshold) = crate::gpu::resolve_frame(
            &mut self.classifier,
            (o.classification, o.early_termination),
            scene,
            (step, model),
            h,
        )?;
        self.compositor.set_frame(
            self.decision.chosen.is_preintegrated(),
            threshold,
            !composite,
        );
        self.volume_format = self.format_for(scene.volume());
        self.volume_format.check_data(scene.volume())?;
        self.stacks.sync(scene, self.volume_format);
        let dir = slices::selection_direction_from(&cam, scene.slicing_centre());
        // The faces the cuts start at: the box the image is of (a view's window draws the
        // slices of the whole).
        let (box_lo, box_hi) = scene.slicing_box();
        let bounds = |a: Axis| (box_lo[a.index()], box_hi[a.index()]);
        let (axis, crossfade) = match (self.options.stack.axis(), self.options.crossfade_deg) {
            (Some(a), _) => (a, None),
            (None, band) => (
                Axis::of_direction(dir),
                band.and_then(|b| crossfade_weight(dir, b)),
            ),
        };
        let axes: Vec<Axis> = std::iter::once(axis)
            .chain(crossfade.map(|(b, _)| b))
            .collect();
        for &a in &axes {
            self.stacks
                .ensure(scene, a, self.volume_format, &self.options.bricking)?;
        }
        let preint = self.decision.chosen.is_preintegrated();
        let slab_lengths = preint.then(|| {
            axes.iter()
                .map(|&a| {
                    slices::slab_lengths(scene.volume(), bounds(a), &cam, dir, a, h, &self.options)
                })
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), (l, m)| {
                    (lo.min(l), hi.max(m))
                })
        });
        self.scene_binding.write(
            &self.ctx,
            scene,
            &SceneUniforms::new(scene, &cam, h).for_format(self.volume_format, scene.volume()),
            slab_lengths,
        )?;
        let slab = slab_lengths.map(|(_, longest)| {
            let tf = scene.transfer_function();
            (
                preintegration::table_size(tf, scene.volume().value_range()),
                longest,
            )
        });
        // A part's samples, two-slice blends, gradients and slabs must read held voxels.
        crate::gpu::bricks::check_part_held(
            scene,
            crate::gpu::occupancy::brick_apron(
                self.decision.chosen,
                slab.map_or(h, |(_, longest)| longest),
                scene.volume().spacing(),
            ),
        )?;
        let mut geometry_cpu = std::time::Duration::ZERO;
        let (mut slices, mut draws) = (0, 0);
        let program = (self.compositor.program(), self.compositor.slices_per_pass());
        let whole = [skipping::whole_box(scene.volume())];
        let stencil = self.compositor.stencil_mode();
        let shader_path = self.compositor.path() == CompositePath::Shader;
        for (i, &a) in axes.iter().enumerate() {
            let t0 = web_time::Instant::now();
            let list =
                slices::ordered_slices(scene.volume(), bounds(a), &cam, dir, a, h, &self.options);
            // The first stack draws through the stencil; a cross-fade's second one does not.
            let boxes: Option<&[WorldBox]> =
                match (stencil && i == 0, self.options.empty_space_skipping) {
                    (false, _) => None,
                    (true, false) => Some(&whole),
                    (true, true) => Some(
                        self.occupancy.boxes(
                            scene,
                            self.volume_format,
                            self.options
                                .brick_size
                                .unwrap_or(skipping::DEFAULT_SLICER_BRICK),
                            slab,
                        )?,
                    ),
                };
            slices += list.len() as u32;
            self.passes[i].write(
                &self.ctx,
                scene.volume(),
                &cam,
                dir,
                a,
                list,
                self.options.opacity_correction,
                program,
                boxes.map(|b| (b, shader_path)),
                (
                    slices::cut(
                        scene.volume(),
                        bounds(a),
                        a,
                        dir[a.index()],
                        h,
                        &self.options,
                    ),
                    preint,
                ),
                self.stacks
                    .get(a)
                    .map_or([1e9; 4], stacks::StackTexture::part_starts),
                scene.part(),
            )?;
            self.passes[i].variant.preint_lengths = self.scene_binding.preint_lengths();
            self.passes[i].variant.mode = mode;
            // Isosurfaces sample between slices too (the box entry and exit).
            if mode.mode == crate::scene::mode::RenderMode::ISOSURFACE && self.options.interpolation
            {
                self.passes[i].variant.two_layers = true;
            }
            self.passes[i].variant.parts = self.stacks.get(a).map_or(1, |s| s.part_count());
            geometry_cpu += t0.elapsed();
            draws += self.passes[i].draws;
        }
        geometry_cpu += self
            .compositor
            .prepare(&self.ctx, &cam, scene.volume(), view_format)?;
        let draw_format = self.compositor.draw_format(&self.ctx);
        let mut passes = Vec::with_capacity(axes.len());
        for (i, &a) in axes.iter().enumerate() {
            let pass = &self.passes[i];
            let cull = match i {
                0 => (self.compositor.stencil_use(), threshold),
                _ => (None, None),
            };
            let pipeline = self.pipelines.get(
                &self.ctx,
                (program.0, draw_format),
                self.options.order(),
                shaded,
                pass.variant,
                cull,
            )?;
            let group = self
                .stacks
                .get(a)
                .and_then(|stack| {
                    pass.group(
                        &self.ctx,
                        self.pipelines.group_layout(stack.part_count()),
                        stack.views(),
                        stack.part_count() > 1,
                        &self.sampler,
                    )
                })
                .ok_or_else(|| crate::gpu::not_prepared(Method::AxisAligned))?;
            passes.push((pipeline, group));
        }
        let fade = match crossfade {
            Some((_, weight)) => Some(self.crossfade.prepare(
                &self.ctx,
                &self.pipelines.module,
                draw_format,
                (spec.width, spec.height),
                weight,
            )?),
            None => None,
        };
        self.prepared = Some(PreparedFrame { passes, fade });
        self.last_stack = Some(axis);
        self.last_crossfade = crossfade;
        Ok(EncodeStats {
            geometry_cpu: Some(geometry_cpu),
            slices: Some(slices),
            passes: Some(draws),
            // Split stacks count their arrays (parts), as bricks.
            bricks: self
                .stacks
                .get(axis)
                .map(|s| s.part_count())
                .filter(|&p| p > 1),
            classification: Some(self.decision),
            termination: threshold,
        })
    }

    /// Records pass `i` of the prepared frame into `pass`.
    fn draw_pass(&self, frame: &PreparedFrame, i: usize, pass: &mut wgpu::RenderPass<'_>) {
        let (Some((pipeline, group)), buffers) = (frame.passes.get(i), &self.passes[i]) else {
            return;
        };
        if buffers.slices == 0 {
            return;
        }
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, self.scene_binding.group(), &[]);
        pass.set_bind_group(1, group, &[]);
        match self.compositor.program() {
            Program::Slice => {
                if let Some((instances, bytes)) = buffers.instances() {
                    pass.set_vertex_buffer(0, instances.slice(..bytes));
                    pass.draw(0..4, 0..buffers.slices);
                }
            }
            _ => self.compositor.draw_footprint(pass, 0..buffers.draws),
        }
    }
}

impl GpuMethod for AxisAlignedSlicer {
    type Options = AxisAlignedOptions;
    fn create(ctx: &GpuContext, options: AxisAlignedOptions) -> Result<AxisAlignedSlicer> {
        AxisAlignedSlicer::new(ctx, options)
    }
}

impl GpuRenderer for AxisAlignedSlicer {
    fn method(&self) -> Method {
        Method::AxisAligned
    }

    fn context(&self) -> &GpuContext {
        &self.ctx
    }

    fn format(&self) -> TargetFormat {
        self.compositor.format()
    }

    fn composite_path(&self) -> Option<CompositePath> {
        Some(self.compositor.path())
    }

    fn set_fragment_counting(&mut self, on: bool) -> bool {
        self.compositor.set_counting(on)
    }

    fn fragment_count(&self) -> Result<Option<u64>> {
        self.compositor.fragment_count()
    }

    fn prepare(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        view_format: wgpu::TextureFormat,
    ) -> Result<EncodeStats> {
        self.prepared = None;
        let ctx = self.ctx.clone();
        ctx.scoped("preparing an axis-aligned frame", || {
            self.prepare_frame(scene, spec, view_format)
        })
    }

    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()> {
        let frame = self
            .prepared
            .as_ref()
            .ok_or_else(|| crate::gpu::not_prepared(Method::AxisAligned))?;
        let label = "axis-aligned slices";
        if self.compositor.stencil_mode() {
            let pass = &self.passes[0];
            let (Some((pipeline, group)), Some((boxes, bytes))) =
                (frame.passes.first(), pass.boxes())
            else {
                return Err(crate::gpu::not_prepared(Method::AxisAligned));
            };
            let units = if pass.slices == 0 { 0 } else { pass.draws };
            return self.compositor.record_units(
                encoder,
                view,
                label,
                units,
                |p| {
                    p.set_pipeline(pipeline);
                    p.set_bind_group(0, self.scene_binding.group(), &[]);
                    p.set_bind_group(1, group, &[]);
                    if bytes > 0 {
                        p.set_vertex_buffer(0, boxes.slice(..bytes));
                    }
                },
                |p, i| {
                    let first = i * crate::gpu::composite::BOX_VERTICES;
                    for range in pass.units.ranges[i as usize].clone() {
                        if !range.is_empty() {
                            p.draw(first..first + crate::gpu::composite::BOX_VERTICES, range);
                        }
                    }
                },
                |encoder, image| {
                    if let Some(fade) = &frame.fade {
                        self.crossfade
                            .record(encoder, image, fade, |p| self.draw_pass(frame, 1, p));
                    }
                },
            );
        }
        if self.compositor.program() == Program::PassShader {
            let (first, draws) = (&self.passes[0], self.passes[0].draws);
            let draws = if first.slices == 0 { 0 } else { draws };
            let Some((pipeline, group)) = frame.passes.first() else {
                return Err(crate::gpu::not_prepared(Method::AxisAligned));
            };
            return self
                .compositor
                .record_shader(encoder, view, label, draws, |pass, i| {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, self.scene_binding.group(), &[]);
                    pass.set_bind_group(1, group, &[]);
                    self.compositor.draw_footprint(pass, i..i + 1);
                });
        }
        self.compositor.record_hardware(
            encoder,
            view,
            label,
            |pass| self.draw_pass(frame, 0, pass),
            |encoder, image| {
                if let Some(fade) = &frame.fade {
                    self.crossfade
                        .record(encoder, image, fade, |pass| self.draw_pass(frame, 1, pass));
                }
            },
        )
    }

    /// Stacks, the 3D texture if kept, the transfer-function table, slice buffers, the
    /// cross-fade image and the compositing images.
    fn gpu_memory_bytes(&self) -> u64 {
        self.stacks.memory_bytes()
            + self.scene_binding.memory_bytes()
            + self
                .passes
                .iter()
                .map(PassBuffers::memory_bytes)
                .sum::<u64>()
            + self.crossfade.memory_bytes()
            + self.compositor.memory_bytes()
    }
}
