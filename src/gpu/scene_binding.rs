//! Bind group 0 of every renderer ([`SceneBinding`]): the scene uniforms ([`SceneUniforms`]),
//! the transfer function's lookup table ([`GpuTransferFunction`]) and the pre-integration
//! table, each re-uploaded only when what it mirrors changes.

use std::sync::Arc;

use crate::error::Result;
use crate::gpu::resources::{
    gl_safe_array_layers, texture_2d, texture_entry, uniform_buffer, uniform_entry,
};
use crate::gpu::GpuContext;
use crate::gpu::VolumeFormat;
use crate::scene::camera::CameraFrame;
use crate::scene::preintegration::{self, PreintegrationTable};
use crate::scene::transfer::TfVersion;
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// Number of transfer-function LUT entries.
pub const LUT_SIZE: u32 = 4096;

/// Mirrors `struct Scene` in `shaders/common.wgsl` (layout checked by `tests/rendering/shaders.rs`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SceneUniforms {
    /// World to clip.
    pub view_proj: [[f32; 4]; 4],
    /// Clip to world.
    pub inv_view_proj: [[f32; 4]; 4],
    /// Eye; w = 1 for perspective.
    pub eye: [f32; 4],
    /// View direction; w = near distance.
    pub forward: [f32; 4],
    /// Box minimum; w = far distance.
    pub box_min: [f32; 4],
    /// Box maximum; w = sample distance.
    pub box_max: [f32; 4],
    /// Spacing; w = opacity unit distance.
    pub spacing: [f32; 4],
    /// Dims; w = LUT size.
    pub dims: [f32; 4],
    /// Ambient, diffuse, specular, shininess.
    pub light: [f32; 4],
    /// Shading flag, gradient threshold, viewport width, height.
    pub params: [f32; 4],
    /// Pre-integration: entries per axis, lengths, shortest and longest length (all 0 when
    /// post-classified; [`SceneBinding::write`] fills it).
    pub preint: [f32; 4],
    /// A volume texel to its normalised value: `t * x + y` ([`VolumeFormat::value_map`];
    /// `[1, 0, 0, 0]` from [`SceneUniforms::new`], [`SceneUniforms::for_format`] sets it).
    pub value_map: [f32; 4],
    /// Isosurfaces: the number of values in `iso`, 1 to write the crossing's depth; z, w
    /// unused.
    pub mode: [f32; 4],
    /// The isosurface values, normalised over the volume's value range.
    pub iso: [[f32; 4]; 2],
    /// The clipping planes in the box frame (normal, distance); `mode[2]` counts them.
    pub clip: [[f32; 4]; 6],
    /// The volume's texture coordinates to the overlay's ([`Scene::overlay_tex_from_tex`];
    /// the identity without an overlay).
    pub overlay: [[f32; 4]; 4],
    /// The overlay's label span and table entries (zero without an overlay); z, w unused.
    pub overlay_params: [f32; 4],
}

impl SceneUniforms {
    /// The uniforms for a scene seen through a resolved camera at a sample distance.
    pub fn new(scene: &Scene, cam: &CameraFrame, sample_distance: f64) -> SceneUniforms {
        let v = scene.volume();
        let (lo, hi) = v.value_range();
        let m = |m: glam::DMat4| m.as_mat4().to_cols_array_2d();
        let v4 = |a: glam::DVec3, w: f64| [a.x as f32, a.y as f32, a.z as f32, w as f32];
        let dims = v.dims();
        let light = scene.shading();
        let iso = iso_uniforms(scene);
        let clip = scene.clip_planes_in_box_frame();
        // Gradient threshold in normalised units per world unit, matching the reference's
        // threshold in data units per world unit (optics::MIN_GRADIENT scaled by the range).
        let grad_threshold = if hi > lo {
            crate::scene::optics::MIN_GRADIENT / v.min_spacing()
        } else {
            0.0
        };
        SceneUniforms {
            view_proj: m(cam.view_proj),
            inv_view_proj: m(cam.inv_view_proj),
            eye: v4(cam.eye, if cam.perspective { 1.0 } else { 0.0 }),
            forward: v4(cam.forward, cam.near),
            box_min: v4(v.box_min(), cam.far),
            box_max: v4(v.box_max(), sample_distance),
            spacing: v4(v.spacing(), scene.opacity_unit_distance()),
            dims: [
                dims[0] as f32,
                dims[1] as f32,
                dims[2] as f32,
                LUT_SIZE as f32,
            ],
            light: light.map_or([0.0; 4], |l| {
                [
                    l.ambient as f32,
                    l.diffuse as f32,
                    l.specular as f32,
                    l.shininess as f32,
                ]
            }),
            params: [
                if light.is_some() { 1.0 } else { 0.0 },
                grad_threshold as f32,
                cam.width as f32,
                cam.height as f32,
            ],
            preint: [0.0; 4],
            value_map: [1.0, 0.0, 0.0, 0.0],
            mode: [
                iso.0[0],
                iso.0[1],
                clip.len() as f32,
                if v.is_labels() { (hi - lo) as f32 } else { 0.0 },
            ],
            iso: iso.1,
            clip: {
                let mut c = [[0.0; 4]; 6];
                for (slot, p) in c.iter_mut().zip(&clip) {
                    let n = p.normal();
                    *slot = [n.x as f32, n.y as f32, n.z as f32, p.distance() as f32];
                }
                c
            },
            overlay: m(scene
                .overlay_tex_from_tex()
                .unwrap_or(glam::DMat4::IDENTITY)),
            overlay_params: scene.overlay().map_or([0.0; 4], |o| {
                let (lo, hi) = o.volume().value_range();
                [(hi - lo) as f32, LUT_SIZE as f32, 0.0, 0.0]
            }),
        }
    }

    /// These uniforms for `volume` stored in `format` (its [`VolumeFormat::value_map`]).
    pub fn for_format(mut self, format: VolumeFormat, volume: &Volume) -> SceneUniforms {
        self.value_map = format.value_map(volume);
        self
    }
}

/// The isosurface values of `scene` normalised over the volume's value range (as the shaders'
/// samples are), empty outside isosurface mode.
pub(crate) fn iso_values_normalised(scene: &Scene) -> Vec<f32> {
    let Some(iso) = scene.mode().isosurface() else {
        return Vec::new();
    };
    let (lo, hi) = scene.volume().value_range();
    iso.values()
        .iter()
        .map(|&v| {
            if hi > lo {
                ((v - lo) / (hi - lo)) as f32
            } else {
                (v - lo) as f32
            }
        })
        .collect()
}

/// The `mode` and `iso` uniforms of `scene` (zero outside isosurface mode).
fn iso_uniforms(scene: &Scene) -> ([f32; 4], [[f32; 4]; 2]) {
    let Some(iso) = scene.mode().isosurface() else {
        return ([0.0; 4], [[0.0; 4]; 2]);
    };
    let norm = iso_values_normalised(scene);
    let mut packed = [[0.0; 4]; 2];
    for (i, v) in norm.iter().enumerate() {
        packed[i / 4][i % 4] = *v;
    }
    let depth = f32::from(u8::from(iso.output == crate::scene::mode::IsoOutput::Depth));
    ([norm.len() as f32, depth, 0.0, 0.0], packed)
}

/// The transfer function as an `LUT_SIZE x 1` Rgba32Float texture (RGB, extinction per world
/// unit) over the volume's value range. [`SceneBinding`] puts it in bind group 0 beside the
/// scene uniforms.
#[derive(Debug)]
pub struct GpuTransferFunction {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    key: Option<(TfVersion, f64, (f64, f64))>,
}

impl GpuTransferFunction {
    /// An empty table; call [`GpuTransferFunction::update`] before use.
    pub fn new(ctx: &GpuContext) -> Result<GpuTransferFunction> {
        let texture = texture_2d(
            ctx,
            "volslice transfer-function table",
            (LUT_SIZE, 1, 1),
            wgpu::TextureFormat::Rgba32Float,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        )?;
        let view = texture.create_view(&Default::default());
        Ok(GpuTransferFunction {
            texture,
            view,
            key: None,
        })
    }

    /// Re-uploads the table when the transfer function, opacity unit distance or value range
    /// changed. Returns true when it did.
    pub fn update(&mut self, ctx: &GpuContext, scene: &Scene) -> bool {
        let key = (
            scene.transfer_function().version(),
            scene.opacity_unit_distance(),
            scene.volume().value_range(),
        );
        if self.key.as_ref() == Some(&key) {
            return false;
        }
        let (lo, hi) = key.2;
        let lut = scene
            .transfer_function()
            .lut(lo, hi, LUT_SIZE as usize, key.1);
        self.write(ctx, &lut);
        self.key = Some(key);
        true
    }

    /// Writes `LUT_SIZE` entries into the table.
    fn write(&self, ctx: &GpuContext, lut: &[[f32; 4]]) {
        ctx.queue().write_texture(
            self.texture.as_image_copy(),
            bytemuck::cast_slice(lut),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(LUT_SIZE * 16),
                rows_per_image: Some(1),
            },
            wgpu::Extent3d {
                width: LUT_SIZE,
                height: 1,
                depth_or_array_layers: 1,
            },
        );
    }

    /// A view of the table.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Bytes held on the GPU.
    pub fn memory_bytes(&self) -> u64 {
        u64::from(LUT_SIZE) * 16
    }
}

/// The layout of bind group 0 (scene uniforms, TF table, pre-integration table, the overlay's
/// labels and table), shared by every renderer.
pub fn scene_bind_group_layout(ctx: &GpuContext) -> wgpu::BindGroupLayout {
    ctx.device()
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volslice scene"),
            entries: &[
                uniform_entry(
                    0,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    std::mem::size_of::<SceneUniforms>(),
                ),
                texture_entry(
                    1,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                ),
                texture_entry(
                    2,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D2Array,
                    wgpu::TextureSampleType::Float { filterable: false },
                ),
                texture_entry(
                    3,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D3,
                    wgpu::TextureSampleType::Uint,
                ),
                texture_entry(
                    4,
                    wgpu::ShaderStages::VERTEX_FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                ),
            ],
        })
}

/// Bind group 0 of every renderer: the scene uniforms, the transfer-function table and the
/// pre-integration table ([`scene_bind_group_layout`]), the one place a renderer writes them
/// from.
#[derive(Debug)]
pub struct SceneBinding {
    layout: wgpu::BindGroupLayout,
    buffer: wgpu::Buffer,
    tf: GpuTransferFunction,
    preint: GpuPreintegration,
    overlay: GpuOverlay,
    group: wgpu::BindGroup,
}

impl SceneBinding {
    /// The layout, an empty table and a uniform buffer, bound together.
    pub fn new(ctx: &GpuContext) -> Result<SceneBinding> {
        let layout = scene_bind_group_layout(ctx);
        let device = ctx.device();
        let buffer = uniform_buffer(
            device,
            "volslice scene uniforms",
            std::mem::size_of::<SceneUniforms>(),
        );
        let tf = GpuTransferFunction::new(ctx)?;
        let preint = GpuPreintegration::new(ctx)?;
        let overlay = GpuOverlay::new(ctx)?;
        let group = scene_group(ctx, &layout, &buffer, &tf, &preint, &overlay);
        Ok(SceneBinding {
            layout,
            buffer,
            tf,
            preint,
            overlay,
            group,
        })
    }

    /// The layout of the group (for pipeline layouts).
    pub fn layout(&self) -> &wgpu::BindGroupLayout {
        &self.layout
    }

    /// Writes a frame's uniforms, and the tables when what they mirror changed: the
    /// transfer-function table when the scene's transfer function, opacity unit distance or
    /// value range changed; with `slab_lengths` (the shortest and longest slab of the frame,
    /// world units: pre-integrated classification) the pre-integration table when those or
    /// the lengths changed. Without, the pre-integration table shrinks to one texel.
    pub fn write(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        uniforms: &SceneUniforms,
        slab_lengths: Option<(f64, f64)>,
    ) -> Result<()> {
        self.tf.update(ctx, scene);
        let mut uniforms = *uniforms;
        let preint = self.preint.update(ctx, scene, slab_lengths)?;
        if self.overlay.update(ctx, scene)? | preint {
            self.group = scene_group(
                ctx,
                &self.layout,
                &self.buffer,
                &self.tf,
                &self.preint,
                &self.overlay,
            );
        }
        uniforms.preint = self.preint.uniforms();
        ctx.queue()
            .write_buffer(&self.buffer, 0, bytemuck::bytes_of(&uniforms));
        Ok(())
    }

    /// The bind group.
    pub fn group(&self) -> &wgpu::BindGroup {
        &self.group
    }

    /// Whether the pre-integration table holds more than one slab length (the shaders'
    /// `PREINT_LENGTHS` override).
    pub fn preint_lengths(&self) -> bool {
        self.preint
            .table
            .as_ref()
            .is_some_and(|t| t.lengths().len() > 1)
    }

    /// The pre-integration table last built, if the last frame was pre-integrated.
    pub fn preintegration(&self) -> Option<&PreintegrationTable> {
        self.preint.table.as_deref()
    }

    /// Bytes held on the GPU: the tables and the uniforms.
    pub fn memory_bytes(&self) -> u64 {
        self.tf.memory_bytes()
            + self.preint.memory_bytes()
            + self.overlay.memory_bytes()
            + std::mem::size_of::<SceneUniforms>() as u64
    }
}

fn scene_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    buffer: &wgpu::Buffer,
    tf: &GpuTransferFunction,
    preint: &GpuPreintegration,
    overlay: &GpuOverlay,
) -> wgpu::BindGroup {
    ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("volslice scene"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(tf.view()),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::TextureView(&preint.view),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(&overlay.view),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: wgpu::BindingResource::TextureView(overlay.table_view()),
            },
        ],
    })
}

/// What a transfer-function table is built from: the function, the opacity unit distance and
/// the value range.
type TableKey = (TfVersion, f64, (f64, f64));

/// The overlay on the GPU ([`crate::scene::overlay`]): its label codes (label minus the
/// smallest) in an `R8Uint` or `R16Uint` 3D texture, and its categorical table in a
/// [`GpuTransferFunction`]-shaped one; one texel each without an overlay.
#[derive(Debug)]
struct GpuOverlay {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    /// The table, while there is an overlay.
    table: Option<GpuTransferFunction>,
    /// One texel bound in the table's place without an overlay.
    no_table: wgpu::TextureView,
    /// The label map uploaded, and the table's key.
    key: Option<(std::sync::Weak<Volume>, TableKey)>,
}

impl GpuOverlay {
    fn new(ctx: &GpuContext) -> Result<GpuOverlay> {
        let (texture, view) = overlay_texture(ctx, [1, 1, 1], wgpu::TextureFormat::R8Uint)?;
        let no_table = texture_2d(
            ctx,
            "volslice overlay table (none)",
            (1, 1, 1),
            wgpu::TextureFormat::Rgba32Float,
            wgpu::TextureUsages::TEXTURE_BINDING,
        )?
        .create_view(&Default::default());
        Ok(GpuOverlay {
            texture,
            view,
            table: None,
            no_table,
            key: None,
        })
    }

    fn table_view(&self) -> &wgpu::TextureView {
        self.table.as_ref().map_or(&self.no_table, |t| t.view())
    }

    /// Uploads the scene's overlay when it changed (or frees it, down to one texel, when the
    /// scene has none); true when the texture was replaced.
    fn update(&mut self, ctx: &GpuContext, scene: &Scene) -> Result<bool> {
        let Some(o) = scene.overlay() else {
            if self.key.is_none() {
                return Ok(false);
            }
            self.key = None;
            self.table = None;
            (self.texture, self.view) =
                overlay_texture(ctx, [1, 1, 1], wgpu::TextureFormat::R8Uint)?;
            return Ok(true);
        };
        let v = o.volume();
        let (lo, hi) = v.value_range();
        let table_key = (
            o.transfer_function().version(),
            o.opacity_unit_distance(),
            (lo, hi),
        );
        let same_volume = self.key.as_ref().is_some_and(|(w, _)| {
            w.upgrade()
                .is_some_and(|held| std::sync::Arc::ptr_eq(&held, o.volume_arc()))
        });
        let new_table = self.table.is_none();
        if new_table {
            self.table = Some(GpuTransferFunction::new(ctx)?);
        }
        if let (Some(table), true) = (
            &self.table,
            new_table || self.key.as_ref().map(|k| &k.1) != Some(&table_key),
        ) {
            let lut = o
                .transfer_function()
                .lut(lo, hi, LUT_SIZE as usize, table_key.1);
            table.write(ctx, &lut);
        }
        let replaced = !same_volume || new_table;
        if replaced {
            let dims = v.dims();
            let wide = hi - lo > 255.0;
            let format = if wide {
                wgpu::TextureFormat::R16Uint
            } else {
                wgpu::TextureFormat::R8Uint
            };
            let max = ctx.device().limits().max_texture_dimension_3d;
            if dims.iter().any(|&d| d > max) {
                return Err(crate::Error::Unsupported(format!(
                    "the overlay's {dims:?} voxels exceed this device's largest 3D texture \
                    ({max} per side); crop or downsample the segmentation"
                )));
            }
            // Free the old labels before allocating the new.
            (self.texture, self.view) =
                overlay_texture(ctx, [1, 1, 1], wgpu::TextureFormat::R8Uint)?;
            (self.texture, self.view) = overlay_texture(ctx, dims, format)?;
            let data = v.data();
            let code = |i: usize| (data.get(i) - lo) as u16;
            let bytes: Vec<u8> = if wide {
                (0..data.len())
                    .flat_map(|i| code(i).to_le_bytes())
                    .collect()
            } else {
                (0..data.len()).map(|i| code(i) as u8).collect()
            };
            let bpp = if wide { 2 } else { 1 };
            ctx.queue().write_texture(
                self.texture.as_image_copy(),
                &bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(dims[0] * bpp),
                    rows_per_image: Some(dims[1]),
                },
                wgpu::Extent3d {
                    width: dims[0],
                    height: dims[1],
                    depth_or_array_layers: dims[2],
                },
            );
        }
        self.key = Some((std::sync::Arc::downgrade(o.volume_arc()), table_key));
        Ok(replaced)
    }

    fn memory_bytes(&self) -> u64 {
        let bpp = if self.texture.format() == wgpu::TextureFormat::R16Uint {
            2
        } else {
            1
        };
        u64::from(self.texture.width())
            * u64::from(self.texture.height())
            * u64::from(self.texture.depth_or_array_layers())
            * bpp
            + self
                .table
                .as_ref()
                .map_or(16, GpuTransferFunction::memory_bytes)
    }
}

fn overlay_texture(
    ctx: &GpuContext,
    dims: [u32; 3],
    format: wgpu::TextureFormat,
) -> Result<(wgpu::Texture, wgpu::TextureView)> {
    let texture = ctx
        .device()
        .create_texture(&crate::gpu::resources::texture_3d_descriptor(
            "volslice overlay labels",
            dims,
            format,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        ));
    let view = texture.create_view(&Default::default());
    Ok((texture, view))
}

/// What a pre-integration table is built from: it is rebuilt only when this changes.
type PreintKey = (TfVersion, f64, (f64, f64), usize, Vec<f64>);

/// The pre-integration table on the GPU: an `N x N` Rgba32Float array with one layer per slab
/// length (`shaders/common.wgsl`, `preint_slab`), or one texel while post-classified. The
/// table itself is the process's shared one ([`PreintegrationTable::shared`]), so renderers
/// that need the same table build it once and hold one copy.
#[derive(Debug)]
struct GpuPreintegration {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    table: Option<Arc<PreintegrationTable>>,
    key: Option<PreintKey>,
}

impl GpuPreintegration {
    fn new(ctx: &GpuContext) -> Result<GpuPreintegration> {
        let (texture, view) = preint_texture(ctx, 1, 1)?;
        Ok(GpuPreintegration {
            texture,
            view,
            table: None,
            key: None,
        })
    }

    /// Rebuilds for `lengths` when needed; true when the texture was replaced.
    fn update(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        lengths: Option<(f64, f64)>,
    ) -> Result<bool> {
        let Some((lo, hi)) = lengths else {
            if self.table.is_none() {
                return Ok(false);
            }
            self.table = None;
            self.key = None;
            (self.texture, self.view) = preint_texture(ctx, 1, 1)?;
            return Ok(true);
        };
        let tf = scene.transfer_function();
        let range = scene.volume().value_range();
        let size = preintegration::table_size(tf, range);
        let levels = preintegration::table_lengths(lo, hi, size)?;
        let key = (
            tf.version(),
            scene.opacity_unit_distance(),
            range,
            size,
            levels,
        );
        if self.key.as_ref() == Some(&key) {
            return Ok(false);
        }
        let table = PreintegrationTable::shared(tf, range, key.1, size, &key.4)?;
        // Another function with the same points: the table already uploaded.
        if self.table.as_ref().is_some_and(|t| Arc::ptr_eq(t, &table)) {
            self.key = Some(key);
            return Ok(false);
        }
        let n = size as u32;
        let layers = key.4.len() as u32;
        let replaced = self.texture.width() != n
            || self.texture.depth_or_array_layers()
                != gl_safe_array_layers(ctx, n, n, layers.max(2));
        if replaced {
            // Free the old table before allocating the new.
            (self.texture, self.view) = preint_texture(ctx, 1, 1)?;
            (self.texture, self.view) = preint_texture(ctx, n, layers)?;
        }
        ctx.queue().write_texture(
            self.texture.as_image_copy(),
            bytemuck::cast_slice(table.texels()),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(n * 16),
                rows_per_image: Some(n),
            },
            wgpu::Extent3d {
                width: n,
                height: n,
                depth_or_array_layers: layers,
            },
        );
        self.table = Some(table);
        self.key = Some(key);
        Ok(replaced)
    }

    fn uniforms(&self) -> [f32; 4] {
        self.table.as_ref().map_or([0.0; 4], |t| {
            let l = t.lengths();
            [
                t.size() as f32,
                l.len() as f32,
                l[0] as f32,
                l[l.len() - 1] as f32,
            ]
        })
    }

    fn memory_bytes(&self) -> u64 {
        u64::from(self.texture.width())
            * u64::from(self.texture.height())
            * u64::from(self.texture.depth_or_array_layers())
            * 16
    }
}

fn preint_texture(
    ctx: &GpuContext,
    n: u32,
    layers: u32,
) -> Result<(wgpu::Texture, wgpu::TextureView)> {
    let texture = texture_2d(
        ctx,
        "volslice pre-integration table",
        // At least two layers, on every backend, so that memory is the same everywhere.
        (n, n, gl_safe_array_layers(ctx, n, n, layers.max(2))),
        wgpu::TextureFormat::Rgba32Float,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    )?;
    let view = texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    Ok((texture, view))
}
