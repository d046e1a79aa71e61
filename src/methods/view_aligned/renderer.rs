//! The slicer as a [`GpuRenderer`]: prepare a frame, record it.

use super::*;

impl GpuMethod for ViewAlignedSlicer {
    type Options = ViewAlignedOptions;
    fn create(ctx: &GpuContext, options: ViewAlignedOptions) -> Result<ViewAlignedSlicer> {
        ViewAlignedSlicer::new(ctx, options)
    }
}

impl GpuRenderer for ViewAlignedSlicer {
    fn method(&self) -> Method {
        Method::ViewAligned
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
        self.brick_prepared = None;
        let mode = crate::gpu::pipeline::ModeOverrides::of(scene);
        if scene.part().is_some() {
            crate::gpu::composite_only(Method::ViewAligned, scene, "a part of a volume")?;
        }
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let h = spec.sample_distance(scene)?;
        // The other modes are one pass of every plane.
        let composite = mode.composite();
        let o = &self.options;
        (self.decision, self.threshold) = crate::gpu::resolve_frame(
            &mut self.classifier,
            (o.classification, o.early_termination),
            scene,
            (h, StepModel::Along),
            h,
        )?;
        self.compositor.set_frame(
            self.decision.chosen.is_preintegrated(),
            self.threshold,
            !composite,
        );
        let ctx = self.ctx.clone();
        ctx.scoped("preparing a view-aligned frame", || {
            let s = self.build_geometry(scene, spec, &cam)?;
            self.sync_volume(scene, self.slab_lengths(&cam, s).1)?;
            composite::write_vertices(
                &ctx,
                &mut self.vertex_buffer,
                "volslice view-aligned vertices",
                bytemuck::cast_slice(&self.vertices),
            );
            if self.compositor.stencil_mode() {
                composite::write_vertices(
                    &ctx,
                    &mut self.box_buffer,
                    "volslice view-aligned boxes",
                    bytemuck::cast_slice(&self.units.instances),
                );
            }
            let footprint = self
                .compositor
                .prepare(&ctx, &cam, scene.volume(), view_format)?;
            self.geometry_cpu += footprint;
            if self.compositor.program() != Program::Slice
                && !self.compositor.stencil_mode()
                && self.compositor.footprint_is_empty()
            {
                self.passes = 0;
            }
            let slabs = self
                .decision
                .chosen
                .is_preintegrated()
                .then(|| self.slab_lengths(&cam, s));
            self.scene_binding.write(
                &ctx,
                scene,
                &SceneUniforms::new(scene, &cam, s)
                    .for_format(self.volume_format(scene.volume()), scene.volume()),
                slabs,
            )?;
            if self.store.streamed().is_some() {
                crate::gpu::composite_only(Method::ViewAligned, scene, "streamed bricks")?;
                let bricks = self.prepare_bricks(scene, &cam, view_format)?;
                return Ok(EncodeStats {
                    geometry_cpu: Some(self.geometry_cpu),
                    slices: Some(self.geometry.slices().len() as u32),
                    passes: Some(bricks),
                    bricks: Some(bricks),
                    classification: Some(self.decision),
                    termination: self.threshold,
                });
            }
            self.prepared = Some(self.pipeline(
                scene.shading().is_some(),
                cam.perspective,
                cam.mirrored,
                mode,
            )?);
            Ok(EncodeStats {
                geometry_cpu: Some(self.geometry_cpu),
                slices: Some(self.geometry.slices().len() as u32),
                passes: Some(self.passes),
                bricks: self.store.atlas().map(|a| a.resident() as u32),
                classification: Some(self.decision),
                termination: self.threshold,
            })
        })
    }

    fn encode(&self, encoder: &mut wgpu::CommandEncoder, view: &wgpu::TextureView) -> Result<()> {
        if let (Some(frames), Some([between, last])) = (self.store.streamed(), &self.brick_prepared)
        {
            return frames.encode(
                encoder,
                view,
                &crate::gpu::bricks::BrickPipelines {
                    between,
                    last,
                    scene: self.scene_binding.group(),
                },
            );
        }
        let (Some(pipeline), Some(group)) = (&self.prepared, &self.bind_group) else {
            return Err(crate::gpu::not_prepared(Method::ViewAligned));
        };
        let bind = |pass: &mut wgpu::RenderPass<'_>| {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, self.scene_binding.group(), &[]);
            pass.set_bind_group(1, group, &[]);
        };
        let label = "volslice view-aligned";
        if self.compositor.stencil_mode() {
            let Some(boxes) = &self.box_buffer else {
                return Err(crate::gpu::not_prepared(Method::ViewAligned));
            };
            let bytes = self.units.len() as u64 * skipping::BOX_INSTANCE_BYTES;
            return self.compositor.record_units(
                encoder,
                view,
                label,
                self.passes,
                |pass| {
                    bind(pass);
                    if bytes > 0 {
                        pass.set_vertex_buffer(0, boxes.slice(..bytes));
                    }
                },
                |pass, i| {
                    let first = i * composite::BOX_VERTICES;
                    for range in self.units.ranges[i as usize].clone() {
                        if !range.is_empty() {
                            pass.draw(first..first + composite::BOX_VERTICES, range);
                        }
                    }
                },
                |_, _| {},
            );
        }
        match self.compositor.program() {
            Program::PassShader => {
                self.compositor
                    .record_shader(encoder, view, label, self.passes, |pass, i| {
                        bind(pass);
                        self.compositor.draw_footprint(pass, i..i + 1);
                    })
            }
            Program::Pass => self.compositor.record_hardware(
                encoder,
                view,
                label,
                |pass| {
                    bind(pass);
                    self.compositor.draw_footprint(pass, 0..self.passes);
                },
                |_, _| {},
            ),
            Program::Slice => self.compositor.record_hardware(
                encoder,
                view,
                label,
                |pass| {
                    if let (Some(vb), true) = (&self.vertex_buffer, self.vertex_count > 0) {
                        bind(pass);
                        pass.set_vertex_buffer(
                            0,
                            vb.slice(..u64::from(self.vertex_count) * VERTEX_BYTES),
                        );
                        pass.draw(0..self.vertex_count, 0..1);
                    }
                },
                |_, _| {},
            ),
        }
    }

    /// Volume texture, transfer-function table, vertex buffers, compositing images and
    /// uniforms.
    fn gpu_memory_bytes(&self) -> u64 {
        let uniforms = std::mem::size_of::<ViewAlignedUniforms>() as u64;
        let volume = self.store.memory_bytes();
        let vertices = self.vertex_buffer.as_ref().map_or(0, wgpu::Buffer::size)
            + self.box_buffer.as_ref().map_or(0, wgpu::Buffer::size);
        let leaps = self.leaps.as_ref().map_or(0, |(t, _)| {
            let d = t.size();
            u64::from(d.width) * u64::from(d.height) * u64::from(d.depth_or_array_layers)
        });
        self.scene_binding.memory_bytes()
            + volume
            + vertices
            + self.compositor.memory_bytes()
            + uniforms
            + leaps
    }
}
