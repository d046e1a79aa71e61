//! Each frame's planes: the proxy polygons, or in stencil mode each unit's boxes.

use super::*;

impl ViewAlignedSlicer {
    pub(super) fn build_geometry(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        cam: &CameraFrame,
    ) -> Result<f64> {
        let setup =
            SliceSetup::for_sample_distance(scene.volume(), cam, spec.sample_distance(scene)?);
        let start = Instant::now();
        self.geometry.build(&setup)?;
        let per_pass = self.slices_per_pass();
        // Lattice indices of the planes: the slices are farthest (lowest k) first.
        let slices = self.geometry.slices();
        let (k_first, k_end) = match (slices.first(), slices.last()) {
            (Some(a), Some(b)) => (a.index, b.index + 1),
            _ => (0, 0),
        };
        if self.compositor.stencil_mode() {
            self.vertices.clear();
            let lattice = PlaneLattice {
                forward: self.geometry.forward(),
                eye: cam.eye,
                anchor: self.geometry.far_depth(),
                spacing: setup.spacing,
                planes: k_first..k_end,
                per_unit: per_pass,
                front_to_back: self.options.early_termination.is_on(),
            };
            let whole = [skipping::whole_box(scene.volume())];
            let boxes: &[WorldBox] = if self.options.empty_space_skipping {
                let format = self.volume_format(scene.volume());
                let slab = self.decision.chosen.is_preintegrated().then(|| {
                    let tf = scene.transfer_function();
                    (
                        preintegration::table_size(tf, scene.volume().value_range()),
                        self.slab_lengths(cam, setup.spacing).1,
                    )
                });
                self.occupancy.boxes(scene, format, self.brick(), slab)?
            } else {
                &whole
            };
            let pairs = skipping::view_aligned_units(&lattice, boxes);
            let shader = self.compositor.path() == CompositePath::Shader;
            self.units = UnitBoxes::bucket(lattice.units(), &pairs, shader);
            self.passes = lattice.units() as u32;
        } else if self.compositor.program() == Program::Slice {
            // One pixel in world units: constant (orthographic) or proportional to depth.
            let px = 2.0 * cam.half_height / f64::from(spec.height);
            let grow = if cam.perspective {
                (0.0, POLYGON_GROW_PX * px)
            } else {
                (POLYGON_GROW_PX * px, 0.0)
            };
            self.geometry.write_triangles(grow, &mut self.vertices);
            self.passes = slices.len() as u32;
        } else {
            self.vertices.clear();
            self.passes = (k_end - k_first).div_ceil(per_pass);
        }
        self.vertex_count = u32::try_from(self.vertices.len())
            .map_err(|_| Error::param("sample-distance", "too many proxy vertices"))?;
        self.geometry_cpu = start.elapsed();
        let mut uniforms = ViewAlignedUniforms::new(
            cam,
            scene.volume(),
            setup.spacing,
            self.geometry.far_depth(),
        );
        uniforms.passes = [k_first as f32, per_pass as f32, k_end as f32, 0.0];
        if self.options.empty_space_skipping {
            uniforms.params[2] = self.brick() as f32;
        }
        self.ctx
            .queue()
            .write_buffer(&self.va_buffer, 0, bytemuck::bytes_of(&uniforms));
        Ok(setup.spacing)
    }
}
