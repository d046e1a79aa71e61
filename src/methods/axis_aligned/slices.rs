//! Which stack, which slices, in which order, and the GPU buffers one stack's pass reads.

use glam::DVec3;

use crate::error::Result;
use crate::gpu::composite::Program;
use crate::gpu::GpuContext;
use crate::methods::skipping::{self, AxisCover, UnitBoxes, WorldBox};
use crate::scene::camera::CameraFrame;
use crate::scene::optics::OpacityCorrection;
use crate::scene::volume::{Volume, VoxelBox};

use super::{Axis, AxisAlignedOptions, Compositing, SliceSpacing};

/// The direction that decides the stack: `forward` under orthographic projection, the unit
/// vector from the eye to the volume centre (the origin) under perspective, or `forward` when
/// the eye sits at the centre.
pub fn selection_direction(cam: &CameraFrame) -> DVec3 {
    selection_direction_from(cam, DVec3::ZERO)
}

/// [`selection_direction`] toward `centre` instead of the box's centre under perspective: a
/// scene cropped to the window of a view ([`crate::Scene::with_view_window`]) chooses its
/// stack as the whole box would.
pub(super) fn selection_direction_from(cam: &CameraFrame, centre: DVec3) -> DVec3 {
    if cam.perspective {
        let d = centre - cam.eye;
        if d.length() > 1e-12 * (1.0 + cam.near) {
            return d.normalize();
        }
    }
    cam.view_dir()
}

/// Mirrors `struct Slicing` in `shaders/axis_aligned.wgsl` (layout checked by
/// `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SlicingUniforms {
    pub(crate) axes: [u32; 4],
    pub(crate) params: [f32; 4],
    pub(crate) ray0: [f32; 4],
    pub(crate) ray_dx: [f32; 4],
    pub(crate) ray_dy: [f32; 4],
    pub(crate) passes: [f32; 4],
    pub(crate) parts: [f32; 4],
    pub(crate) part_lo: [f32; 4],
    pub(crate) part_hi: [f32; 4],
    pub(crate) inv_dir: [f32; 4],
}

/// The faces of `part` in the volume's texture coordinates (`part_lo`, `part_hi` of the
/// shader's `Slicing`): `voxel / dims` as f32, the same expression for a face two parts share;
/// +-1e30 at the volume's own faces and everywhere without a part.
fn part_faces(dims: [u32; 3], part: Option<VoxelBox>) -> [[f32; 4]; 2] {
    let mut faces = [[-1e30, -1e30, -1e30, 0.0], [1e30, 1e30, 1e30, 0.0]];
    if let Some(p) = part {
        for a in 0..3 {
            let face = |v: u32| (f64::from(v) / f64::from(dims[a])) as f32;
            if p.lo[a] > 0 {
                faces[0][a] = face(p.lo[a]);
            }
            if p.hi[a] < dims[a] {
                faces[1][a] = face(p.hi[a]);
            }
        }
    }
    faces
}

/// One slice as the vertex shader reads it: axis coordinate, layer coordinate, segment length,
/// index in the cut (`slice_x` in the shader).
pub(super) type SliceInstance = [f32; 4];

/// Slices per row of the slice-list texture (`slice_list` in shaders/axis_aligned.wgsl).
const LIST_ROW: u32 = 256;

/// The per-slice opacity correction: the segment `seg` along the axis over `c`, the |cosine|
/// between the view and the axis, capped at the box diagonal `diag` (no ray is longer inside
/// the box) so that a slice seen edge-on (c = 0) divides by nothing. In f32, as the shader's
/// per-fragment twin computes it.
fn per_slice_segment(seg: f32, c: f32, diag: f32) -> f32 {
    if c * diag > seg {
        seg / c
    } else {
        diag
    }
}

/// The correction axis-aligned slicing applies: `Auto` is per slice under orthographic
/// projection (exact there: every ray has the selection direction) and per fragment under
/// perspective; per fragment under orthographic projection is the same as per slice, and
/// done once per slice (the shader's per-fragment form assumes rays through the eye).
pub(super) fn resolve_correction(c: OpacityCorrection, perspective: bool) -> OpacityCorrection {
    match (c, perspective) {
        (OpacityCorrection::Off, _) => OpacityCorrection::Off,
        (_, false) | (OpacityCorrection::PerSlice, true) => OpacityCorrection::PerSlice,
        (_, true) => OpacityCorrection::PerFragment,
    }
}

/// The slices along `axis`, from the face where the selection direction (axis component
/// `dir_a`) enters the box, as `[axis coordinate, layer coordinate, segment length, 0]`.
pub(crate) fn slice_list(
    volume: &Volume,
    axis: Axis,
    dir_a: f64,
    h: f64,
    options: &AxisAlignedOptions,
) -> Vec<SliceInstance> {
    let a = axis.index();
    let bounds = (volume.box_min()[a], volume.box_max()[a]);
    slice_list_in(volume, bounds, axis, dir_a, h, options)
}

/// [`slice_list`] of the cut through `(lo, hi)` along the axis (the faces of the box the
/// image is of: [`crate::Scene::slicing_box`]) instead of the volume's faces, keeping the
/// slices within a step of the volume's box (a view's window draws the slices of the whole).
fn slice_list_in(
    volume: &Volume,
    (lo, hi): (f64, f64),
    axis: Axis,
    dir_a: f64,
    h: f64,
    options: &AxisAlignedOptions,
) -> Vec<SliceInstance> {
    let a = axis.index();
    let n_layers = volume.dims()[a];
    let s = volume.spacing()[a];
    let (vlo, vhi) = (volume.box_min()[a], volume.box_max()[a]);
    let last = f64::from(n_layers - 1);
    let layer = |p: f64| {
        let g = (p - vlo) / s - 0.5;
        if options.interpolation {
            g
        } else {
            g.round().clamp(0.0, last)
        }
    };
    match options.slice_spacing {
        // The layers are the voxels' own planes, the same in a window and the whole.
        SliceSpacing::Layers => (0..n_layers)
            .map(|k| {
                let p = vlo + (f64::from(k) + 0.5) * s;
                [p as f32, k as f32, s as f32, k as f32]
            })
            .collect(),
        SliceSpacing::SampleDistance | SliceSpacing::AlongAxis => {
            let h = axis_step(options.slice_spacing, dir_a, h);
            let len = hi - lo;
            let n = sample_distance_slices(len, h);
            let (start, step) = if dir_a < 0.0 { (hi, -1.0) } else { (lo, 1.0) };
            (0..n)
                .map(|j| {
                    let t0 = j as f64 * h;
                    let t1 = ((j + 1) as f64 * h).min(len);
                    let p = start + step * 0.5 * (t0 + t1);
                    [p as f32, layer(p) as f32, (t1 - t0) as f32, j as f32]
                })
                .filter(|sl| (vlo - h..=vhi + h).contains(&f64::from(sl[0])))
                .collect()
        }
    }
}

/// The least component along its axis a stack's selection direction has (`1/sqrt(3)`, at
/// the cube's diagonal): a forced stack seen more nearly edge-on gets the spacing of this
/// angle rather than ever more slices.
const MIN_AXIS_COSINE: f64 = 0.577_350_269_189_625_8;

/// The step along the axis between slices for a sample distance `h` along the rays, with the
/// selection direction's axis component `dir_a` ([`SliceSpacing`]).
pub(crate) fn axis_step(spacing: SliceSpacing, dir_a: f64, h: f64) -> f64 {
    match spacing {
        SliceSpacing::SampleDistance => h * dir_a.abs().clamp(MIN_AXIS_COSINE, 1.0),
        SliceSpacing::AlongAxis | SliceSpacing::Layers => h,
    }
}

/// Slices of a cut `h` apart through an axis extent `len`: a length within rounding of a
/// whole number of steps is that many steps.
fn sample_distance_slices(len: f64, h: f64) -> usize {
    ((len / h) * (1.0 - 1e-12)).ceil().max(1.0) as usize
}

/// Where the cut of [`slice_list`] starts along an axis (the face), its signed step and the
/// axis extent in steps: slice `j` lies at `start + step (j + min(j + 1, steps)) / 2`, the
/// shader's `slice_x`, and stands for the axis interval from `start + step j` to
/// `start + step min(j + 1, steps)` (`cut_bound`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Cut {
    pub(crate) start: f64,
    pub(crate) step: f64,
    pub(crate) steps: f64,
    /// The slices of the cut ([`slice_list`]'s length).
    pub(crate) count: u32,
    /// Two-slice interpolation (off: every sample takes its nearest layer).
    pub(crate) interpolation: bool,
}

/// The cut of [`slice_list`] along `axis`, through `bounds` (the axis's faces of
/// [`crate::Scene::slicing_box`]).
pub(crate) fn cut(
    volume: &Volume,
    bounds: (f64, f64),
    axis: Axis,
    dir_a: f64,
    h: f64,
    options: &AxisAlignedOptions,
) -> Cut {
    let a = axis.index();
    let (lo, hi) = bounds;
    let (start, step, steps, count) = match options.slice_spacing {
        SliceSpacing::Layers => {
            let s = volume.spacing()[a];
            let n = volume.dims()[a];
            (volume.box_min()[a], s, f64::from(n), n)
        }
        SliceSpacing::SampleDistance | SliceSpacing::AlongAxis => {
            let h = axis_step(options.slice_spacing, dir_a, h);
            let steps = (hi - lo) / h;
            let n = sample_distance_slices(hi - lo, h) as u32;
            if dir_a < 0.0 {
                (hi, -h, steps, n)
            } else {
                (lo, h, steps, n)
            }
        }
    };
    Cut {
        start,
        step,
        steps,
        count,
        interpolation: options.interpolation,
    }
}

/// The shortest and longest slab between consecutive slices of the cut along `axis`, along
/// any ray of `cam` (world units, capped at the box diagonal): the step over the largest and
/// the smallest |cosine| between a ray and the axis (one cosine under orthographic projection;
/// under perspective those of the image's corners and the selection direction), the last
/// slab of a shortened last step included; along the axis alone without opacity correction.
pub(crate) fn slab_lengths(
    volume: &Volume,
    bounds: (f64, f64),
    cam: &CameraFrame,
    dir: DVec3,
    axis: Axis,
    h: f64,
    options: &AxisAlignedOptions,
) -> (f64, f64) {
    let a = axis.index();
    let Cut { step, steps, .. } = cut(volume, bounds, axis, dir[a], h, options);
    let hs = step.abs();
    // The last step's share of a full one, in (0, 1]; the last slab spans half of each.
    let last = steps - (steps.ceil() - 1.0).max(0.0);
    let shortest = if steps > 1.0 {
        hs * 0.5 * (1.0 + last)
    } else {
        hs
    };
    if options.opacity_correction == OpacityCorrection::Off {
        return (shortest, hs);
    }
    let (cos_lo, cos_hi) = if cam.perspective {
        let (r0, dx, dy) = cam.pixel_ray_affine();
        let (w, hh) = (f64::from(cam.width), f64::from(cam.height));
        [r0, r0 + dx * w, r0 + dy * hh, r0 + dx * w + dy * hh]
            .iter()
            .map(|r| r.normalize()[a].abs())
            .chain(std::iter::once(dir[a].abs()))
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), c| {
                (lo.min(c), hi.max(c))
            })
    } else {
        (dir[a].abs(), dir[a].abs())
    };
    let diag = volume.extent().length();
    let lo = (shortest / cos_hi.max(1e-12)).min(diag);
    let hi = (hs / cos_lo.max(1e-12)).min(diag);
    (lo.min(hi), hi)
}

/// The slices of one stack in drawing order: back to front (by the sign of the axis component
/// under orthographic projection, by decreasing distance from the eye along the axis under
/// perspective), reversed for front-to-back compositing.
pub(super) fn ordered_slices(
    volume: &Volume,
    bounds: (f64, f64),
    cam: &CameraFrame,
    dir: DVec3,
    axis: Axis,
    h: f64,
    options: &AxisAlignedOptions,
) -> Vec<SliceInstance> {
    let a = axis.index();
    let mut slices = slice_list_in(volume, bounds, axis, dir[a], h, options);
    let back_to_front = |s: &SliceInstance| -> f64 {
        let p = f64::from(s[0]);
        if cam.perspective {
            -(p - cam.eye[a]).abs()
        } else {
            -p * dir[a]
        }
    };
    slices.sort_by(|x, y| back_to_front(x).total_cmp(&back_to_front(y)));
    if options.order() == Compositing::FrontToBack {
        slices.reverse();
    }
    slices
}

/// What a pass's fragment shader must do, compiled in per pipeline (WGSL overrides): llvmpipe
/// runs both sides of a branch under a mask, so an unused path still costs its fetches.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub(super) struct Variant {
    /// Some slice lies between layers: the two-slice blend (two fetches) is needed.
    pub(super) two_layers: bool,
    /// Opacity correction, resolved for the projection.
    pub(super) correction: OpacityCorrection,
    /// Perspective rays (passes of several slices rebuild each pixel's ray).
    pub(super) perspective: bool,
    /// Pre-integrated slabs between consecutive slices.
    pub(super) preintegrated: bool,
    /// The pre-integration table holds several slab lengths.
    pub(super) preint_lengths: bool,
    /// Arrays the stack is split into (`PARTS`; 0 counts as 1).
    pub(super) parts: u32,
    /// The box frame mirrors the world ([`CameraFrame::mirrored`]): boxes wind the other way.
    pub(super) mirrored: bool,
    /// `MODE` and `ISO_REFINE`: the scene's rendering mode.
    pub(super) mode: crate::gpu::pipeline::ModeOverrides,
}

/// Uniforms and slice list of one stack's pass (two passes when cross-fading).
#[derive(Debug)]
pub(super) struct PassBuffers {
    slicing: wgpu::Buffer,
    instances: Option<(wgpu::Buffer, u64)>,
    /// The slice list as a texture (256 slices a row), for passes of several slices.
    list: Option<(wgpu::Texture, wgpu::TextureView)>,
    pub(super) axis: Axis,
    pub(super) slices: u32,
    /// Draw passes: one per slice, or one per run of slices.
    pub(super) draws: u32,
    pub(super) variant: Variant,
    /// Stencil mode: each unit's boxes and their buffer.
    pub(super) units: UnitBoxes,
    box_buffer: Option<wgpu::Buffer>,
}

impl PassBuffers {
    pub(super) fn new(ctx: &GpuContext) -> PassBuffers {
        PassBuffers {
            slicing: crate::gpu::resources::uniform_buffer(
                ctx.device(),
                "axis-aligned slicing uniforms",
                std::mem::size_of::<SlicingUniforms>(),
            ),
            instances: None,
            list: None,
            axis: Axis::Z,
            slices: 0,
            draws: 0,
            variant: Variant::default(),
            units: UnitBoxes::default(),
            box_buffer: None,
        }
    }

    /// Stencil mode: the box instances and their bytes in use.
    pub(super) fn boxes(&self) -> Option<(&wgpu::Buffer, u64)> {
        let bytes = self.units.len() as u64 * crate::methods::skipping::BOX_INSTANCE_BYTES;
        self.box_buffer.as_ref().map(|b| (b, bytes))
    }

    /// The slicing uniforms, the instance buffer and the slice-list texture.
    pub(super) fn memory_bytes(&self) -> u64 {
        std::mem::size_of::<SlicingUniforms>() as u64
            + self.instances.as_ref().map_or(0, |(_, cap)| *cap)
            + self.list.as_ref().map_or(0, |(t, _)| {
                u64::from(t.width()) * u64::from(t.height()) * 16
            })
            + self.box_buffer.as_ref().map_or(0, wgpu::Buffer::size)
    }

    /// The instance buffer holding the slices, and its bytes in use.
    pub(super) fn instances(&self) -> Option<(&wgpu::Buffer, u64)> {
        let bytes = u64::from(self.slices) * std::mem::size_of::<SliceInstance>() as u64;
        self.instances.as_ref().map(|(b, _)| (b, bytes))
    }

    /// Bind group 1 of the pass: its uniforms, the stack, the sampler and the slice list.
    pub(super) fn group(
        &self,
        ctx: &GpuContext,
        layout: &wgpu::BindGroupLayout,
        stack: [&wgpu::TextureView; super::stacks::MAX_PARTS],
        split: bool,
        sampler: &wgpu::Sampler,
    ) -> Option<wgpu::BindGroup> {
        let (_, list) = self.list.as_ref()?;
        let mut entries = vec![
            wgpu::BindGroupEntry {
                binding: 0,
                resource: self.slicing.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(stack[0]),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: wgpu::BindingResource::TextureView(list),
            },
        ];
        // A split stack's other arrays (the split layout has them).
        if split {
            entries.extend((1..super::stacks::MAX_PARTS).map(|i| wgpu::BindGroupEntry {
                binding: 4 + i as u32,
                resource: wgpu::BindingResource::TextureView(stack[i]),
            }));
        }
        Some(ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("axis-aligned slices"),
            layout,
            entries: &entries,
        }))
    }

    /// Writes the pass of `slices` (in drawing order) along `axis` seen through `cam`: the
    /// per-slice opacity correction, the instance buffer, the slice-list texture (passes of
    /// several slices, and stencil mode), the uniforms; in stencil mode (`boxes`: the boxes to
    /// draw, and whether each unit also draws the previous unit's) each unit's boxes. `cut`
    /// ([`cut`]) places the slabs the slices stand for (their end pieces at the box faces,
    /// and with `preintegrated` the slabs between the slices).
    #[expect(clippy::too_many_arguments, reason = "one pass's full description")]
    pub(super) fn write(
        &mut self,
        ctx: &GpuContext,
        volume: &Volume,
        cam: &CameraFrame,
        dir: DVec3,
        axis: Axis,
        mut slices: Vec<SliceInstance>,
        correction: OpacityCorrection,
        (program, per_pass): (Program, u32),
        boxes: Option<(&[WorldBox], bool)>,
        (cut, preintegrated): (Cut, bool),
        parts: [f32; 4],
        part: Option<VoxelBox>,
    ) -> Result<()> {
        let a = axis.index();
        // A part (sort-last): the shader decides which samples are its own (in_part); the
        // slices more than one slice away from it along the axis are not drawn at all.
        let [part_lo, part_hi] = part_faces(volume.dims(), part);
        if let Some(p) = part {
            let (lo, ext) = (volume.box_min()[a], volume.extent()[a]);
            let n = f64::from(volume.dims()[a]);
            let margin = slices
                .windows(2)
                .map(|w| f64::from((w[1][0] - w[0][0]).abs()))
                .fold(volume.spacing()[a], f64::max);
            let (from, to) = (
                lo + ext * f64::from(p.lo[a]) / n - margin,
                lo + ext * f64::from(p.hi[a]) / n + margin,
            );
            slices.retain(|s| (from..=to).contains(&f64::from(s[0])));
        }
        let (u, v) = axis.layer_axes();
        let correction = resolve_correction(correction, cam.perspective);
        let diag = volume.extent().length() as f32;
        if correction == OpacityCorrection::PerSlice {
            let cos = dir[a].abs() as f32;
            for s in &mut slices {
                s[2] = per_slice_segment(s[2], cos, diag);
            }
        }
        let variant = Variant {
            two_layers: slices.iter().any(|s| s[1].fract() != 0.0),
            correction,
            perspective: cam.perspective,
            mirrored: cam.mirrored,
            preintegrated,
            preint_lengths: false,
            parts: 1,
            mode: crate::gpu::pipeline::ModeOverrides::default(),
        };
        // Pre-integration samples between slices too (the far slice, the pieces, the slab
        // midpoints), wherever interpolation is on.
        let variant = Variant {
            two_layers: variant.two_layers || (preintegrated && cut.interpolation),
            ..variant
        };
        let device = ctx.device();
        let queue = ctx.queue();
        let n = slices.len() as u32;
        let bytes = std::mem::size_of_val(slices.as_slice()) as u64;
        if self.instances.as_ref().is_none_or(|(_, cap)| *cap < bytes) {
            let cap = bytes.next_power_of_two().max(256);
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("axis-aligned slices"),
                size: cap,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.instances = Some((buffer, cap));
        }
        if let Some((buffer, _)) = &self.instances {
            queue.write_buffer(buffer, 0, bytemuck::cast_slice(&slices));
        }
        // The same list as a texture for passes of several slices (one row of zeros when
        // unused, so that one bind group layout serves every program).
        let rows = n.div_ceil(LIST_ROW).max(1);
        let list_rows = self.list.as_ref().map(|(t, _)| t.height());
        if list_rows.is_none_or(|r| r < rows) {
            let texture = crate::gpu::resources::texture_2d(
                ctx,
                "axis-aligned slice list",
                (LIST_ROW, rows.next_power_of_two(), 1),
                wgpu::TextureFormat::Rgba32Float,
                wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            )?;
            let view = texture.create_view(&Default::default());
            self.list = Some((texture, view));
        }
        let list_used = program != Program::Slice || boxes.is_some();
        if let (Some((texture, _)), true) = (&self.list, list_used && n > 0) {
            let mut padded = slices.clone();
            padded.resize((rows * LIST_ROW) as usize, [0.0; 4]);
            queue.write_texture(
                texture.as_image_copy(),
                bytemuck::cast_slice(&padded),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(LIST_ROW * 16),
                    rows_per_image: Some(rows),
                },
                wgpu::Extent3d {
                    width: LIST_ROW,
                    height: rows,
                    depth_or_array_layers: 1,
                },
            );
        }
        let (r0, dx, dy) = cam.pixel_ray_affine();
        let v4 = |p: DVec3| [p.x as f32, p.y as f32, p.z as f32, 0.0];
        let slicing = SlicingUniforms {
            axes: [a as u32, u as u32, v as u32, volume.dims()[a]],
            params: [cut.start as f32, diag, cut.step as f32, cut.steps as f32],
            ray0: v4(r0),
            ray_dx: v4(dx),
            ray_dy: v4(dy),
            passes: [cut.count as f32, per_pass as f32, n as f32, 0.0],
            parts,
            part_lo,
            part_hi,
            inv_dir: {
                // As ray_box replaces a zero component, in f32.
                let d = cam.view_dir().as_vec3();
                let r = |c: f32| 1.0 / if c.abs() < 1e-30 { 1e-30 } else { c };
                [r(d.x), r(d.y), r(d.z), 0.0]
            },
        };
        queue.write_buffer(&self.slicing, 0, bytemuck::bytes_of(&slicing));
        self.axis = axis;
        self.slices = n;
        let per_unit = if program == Program::Slice {
            1
        } else {
            per_pass
        };
        self.draws = n.div_ceil(per_unit);
        if let Some((boxes, with_previous)) = boxes {
            let xs: Vec<f32> = slices.iter().map(|s| s[0]).collect();
            self.units = if program == Program::Slice {
                UnitBoxes::shared(&AxisCover::new(a, boxes), &xs)
            } else {
                let pairs = skipping::axis_aligned_units(a, &xs, per_unit, boxes);
                UnitBoxes::bucket(self.draws as usize, &pairs, with_previous)
            };
            crate::gpu::composite::write_vertices(
                ctx,
                &mut self.box_buffer,
                "axis-aligned boxes",
                bytemuck::cast_slice(&self.units.instances),
            );
        }
        self.variant = variant;
        Ok(())
    }
}
