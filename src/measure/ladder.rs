//! The fragment-cost ladder: what each piece of a slice fragment costs on the device.
//!
//! The sweep sets every method's samples per second against a fill-rate baseline: full-screen
//! triangles of one constant colour, blended "over" ([`crate::measure::sweep::FillRate`]). How close a
//! slicer can come to that baseline depends on what a texture fetch costs on the device: on a
//! GPU the texture units filter in hardware, on Mesa's llvmpipe every fetch, filter and
//! transcendental runs in software. The ladder measures exactly that, with the baseline's own
//! geometry: `N` full-screen triangles blended into a cleared target, once per fragment
//! shader of `shaders/fragment_cost.wgsl`, each rung doing one more piece of a slicer's work
//! (a 3D fetch, then the transfer-function lookup, then the exponential) or an alternative
//! (a 2D-array fetch for axis-aligned stacks, a pre-classified RGBA volume). A rung's ratio to
//! the constant-colour rung is the ceiling of any method whose fragments do at least that work.
//!
//! ```no_run
//! # fn main() -> volslice::Result<()> {
//! use volslice::gpu::{GpuContext, TargetFormat};
//! use volslice::measure::ladder::FragmentLadder;
//! let ctx = GpuContext::new(&Default::default())?;
//! let mut ladder = FragmentLadder::new(&ctx, 64)?;
//! for rung in ladder.measure(TargetFormat::Rgba16Float, 256, 256, 64, 1, 3)? {
//!     println!("{:<28} {:5.1}%", rung.entry, 100.0 * rung.ratio);
//! }
//! # Ok(()) }
//! ```

use std::time::Duration;

use crate::error::{Error, Result};
use crate::gpu::resources::{sampler_entry, uniform_buffer, uniform_entry};
use crate::gpu::{GpuContext, GpuTimer, Target, TargetFormat};

/// The rungs: fragment entry point of `shaders/fragment_cost.wgsl` and what it does, in order.
pub const RUNGS: &[(&str, &str)] = &[
    ("fs_constant", "constant colour (the fill-rate baseline)"),
    ("fs_varying", "+ an interpolated vec3"),
    ("fs_nearest3d", "3D fetch, nearest"),
    ("fs_linear3d", "3D fetch, trilinear"),
    (
        "fs_linear3d_lut",
        "trilinear + TF lookup (2 textureLoad + mix, as the renderers do)",
    ),
    (
        "fs_linear3d_lut_filtered",
        "trilinear + TF lookup (one filtered rgba16float fetch)",
    ),
    (
        "fs_linear3d_lut_buffer",
        "trilinear + TF lookup (storage buffer, 2 loads + mix)",
    ),
    (
        "fs_linear3d_lut_one",
        "trilinear + TF lookup (1 textureLoad, nearest entry)",
    ),
    ("fs_linear3d_lut_exp", "trilinear + TF lookup + exp opacity"),
    ("fs_stack1", "2D-array fetch, bilinear, one layer"),
    (
        "fs_stack2",
        "2D-array fetch, two layers + mix (the two-slice blend)",
    ),
    (
        "fs_stack1_lut_exp",
        "2D-array fetch, one layer + TF lookup + exp opacity",
    ),
    (
        "fs_stack2_lut_exp",
        "2D-array fetch, two layers + mix + TF lookup + exp opacity",
    ),
    (
        "fs_classified3d",
        "pre-classified rgba8unorm 3D fetch, trilinear",
    ),
];

/// Entries of the ladder's transfer-function tables (the renderers' LUT size).
const LUT_ENTRIES: u32 = crate::gpu::LUT_SIZE;

/// One measured rung.
#[derive(Clone, Debug, PartialEq)]
pub struct Rung {
    /// The fragment entry point.
    pub entry: &'static str,
    /// What it does.
    pub what: &'static str,
    /// Median frame time.
    pub time: Duration,
    /// True when `time` comes from timestamp queries (else wall time around submit and wait).
    pub gpu_timed: bool,
    /// Fragments per second: `width * height * slices / time`.
    pub samples_per_s: f64,
    /// `samples_per_s` over the constant-colour rung's, measured in the same call.
    pub ratio: f64,
}

/// The ladder's resources: a smooth `n^3` volume as a 3D texture and as a 2D array, a
/// pre-classified RGBA8 copy, transfer-function tables, and one pipeline per rung and format.
pub struct FragmentLadder {
    ctx: GpuContext,
    n: u32,
    volume_format: wgpu::TextureFormat,
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    _textures: Vec<wgpu::Texture>,
    _lut_buffer: wgpu::Buffer,
    pipelines: crate::gpu::pipeline::PipelineCache,
    target: Option<Target>,
    timer: GpuTimer,
}

impl std::fmt::Debug for FragmentLadder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FragmentLadder")
            .field("n", &self.n)
            .field("volume_format", &self.volume_format)
            .finish()
    }
}

fn upload(
    ctx: &GpuContext,
    size: [u32; 3],
    dimension: wgpu::TextureDimension,
    format: wgpu::TextureFormat,
    texel_bytes: u32,
    data: &[u8],
) -> wgpu::Texture {
    let extent = wgpu::Extent3d {
        width: size[0],
        height: size[1],
        depth_or_array_layers: size[2],
    };
    let t = ctx.device().create_texture(&wgpu::TextureDescriptor {
        label: Some("volslice ladder"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    ctx.queue().write_texture(
        t.as_image_copy(),
        data,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(size[0] * texel_bytes),
            rows_per_image: Some(size[1]),
        },
        extent,
    );
    t
}

fn texture_entry(
    binding: u32,
    view_dimension: wgpu::TextureViewDimension,
    filterable: bool,
) -> wgpu::BindGroupLayoutEntry {
    crate::gpu::resources::texture_entry(
        binding,
        wgpu::ShaderStages::FRAGMENT,
        view_dimension,
        wgpu::TextureSampleType::Float { filterable },
    )
}

impl FragmentLadder {
    /// The ladder with an `n^3` volume (R32Float where the device filters it, else R16Float:
    /// the format the renderers pick, [`crate::gpu::VolumeFormat::best`]).
    pub fn new(ctx: &GpuContext, n: u32) -> Result<FragmentLadder> {
        if n < 2 {
            return Err(Error::param(
                "ladder volume",
                format!("{n}^3: at least 2^3"),
            ));
        }
        ctx.check_3d("the ladder's volume", [n; 3])?;
        ctx.check_2d_array("the ladder's 2D stack", n, n, n)?;
        ctx.scoped("creating the fragment-cost ladder", || Self::create(ctx, n))
    }

    fn create(ctx: &GpuContext, n: u32) -> Result<FragmentLadder> {
        let d = ctx.device();
        // A smooth volume: 1 at the centre falling to 0 at the inscribed sphere.
        let values: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
                let c = |a: u32| (a as f32 + 0.5) / n as f32 - 0.5;
                let r = (c(x).powi(2) + c(y).powi(2) + c(z).powi(2)).sqrt();
                (1.0 - 2.0 * r).clamp(0.0, 1.0)
            })
            .collect();
        let (volume_format, texel, bytes): (_, u32, Vec<u8>) =
            if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
                (
                    wgpu::TextureFormat::R32Float,
                    4,
                    bytemuck::cast_slice(&values).to_vec(),
                )
            } else {
                let h: Vec<u16> = values
                    .iter()
                    .map(|&v| half::f16::from_f32(v).to_bits())
                    .collect();
                (
                    wgpu::TextureFormat::R16Float,
                    2,
                    bytemuck::cast_slice(&h).to_vec(),
                )
            };
        use wgpu::TextureDimension as D;
        let dims = [n; 3];
        let volume = upload(ctx, dims, D::D3, volume_format, texel, &bytes);
        let stack = upload(ctx, dims, D::D2, volume_format, texel, &bytes);
        let rgba8: Vec<u8> = values
            .iter()
            .flat_map(|&v| {
                let a = (v * 0.01 * 255.0).round() as u8;
                [a / 2, a / 2, a / 2, a]
            })
            .collect();
        let classified = upload(ctx, dims, D::D3, wgpu::TextureFormat::Rgba8Unorm, 4, &rgba8);
        let lut32: Vec<f32> = (0..LUT_ENTRIES)
            .flat_map(|i| {
                let t = i as f32 / (LUT_ENTRIES - 1) as f32;
                [t, 1.0 - t, 0.5, 4.0 * t]
            })
            .collect();
        let lut16: Vec<u16> = lut32
            .iter()
            .map(|&v| half::f16::from_f32(v).to_bits())
            .collect();
        let lut_size = [LUT_ENTRIES, 1, 1];
        let lut = upload(
            ctx,
            lut_size,
            D::D2,
            wgpu::TextureFormat::Rgba32Float,
            16,
            bytemuck::cast_slice(&lut32),
        );
        let lut_filtered = upload(
            ctx,
            lut_size,
            D::D2,
            wgpu::TextureFormat::Rgba16Float,
            8,
            bytemuck::cast_slice(&lut16),
        );
        let lut_buffer = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volslice ladder lut"),
            size: (lut32.len() * 4) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue()
            .write_buffer(&lut_buffer, 0, bytemuck::cast_slice(&lut32));
        let uniforms = uniform_buffer(d, "volslice ladder", 16);
        let sampler = |filter| {
            d.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("volslice ladder"),
                mag_filter: filter,
                min_filter: filter,
                ..Default::default()
            })
        };
        let linear = sampler(wgpu::FilterMode::Linear);
        let nearest = sampler(wgpu::FilterMode::Nearest);
        use wgpu::TextureViewDimension as V;
        let group_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volslice ladder"),
            entries: &[
                uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT, 16),
                texture_entry(1, V::D3, true),
                sampler_entry(2),
                sampler_entry(3),
                texture_entry(4, V::D2, false),
                texture_entry(5, V::D2, true),
                texture_entry(6, V::D2Array, true),
                texture_entry(7, V::D3, true),
                wgpu::BindGroupLayoutEntry {
                    binding: 8,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let view = |t: &wgpu::Texture, dim| {
            t.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(dim),
                ..Default::default()
            })
        };
        let views = [
            (1, view(&volume, V::D3)),
            (4, view(&lut, V::D2)),
            (5, view(&lut_filtered, V::D2)),
            (6, view(&stack, V::D2Array)),
            (7, view(&classified, V::D3)),
        ];
        let mut entries = vec![
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(&linear),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::Sampler(&nearest),
            },
            wgpu::BindGroupEntry {
                binding: 8,
                resource: lut_buffer.as_entire_binding(),
            },
        ];
        entries.extend(views.iter().map(|(b, v)| wgpu::BindGroupEntry {
            binding: *b,
            resource: wgpu::BindingResource::TextureView(v),
        }));
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("volslice ladder"),
            layout: &group_layout,
            entries: &entries,
        });
        // Group 0 belongs to the common prelude (not used by the ladder), as in fill.wgsl.
        let layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("volslice ladder"),
            bind_group_layouts: &[None, Some(&group_layout)],
            immediate_size: 0,
        });
        Ok(FragmentLadder {
            ctx: ctx.clone(),
            n,
            volume_format,
            module: crate::shaders::module(d, "fragment_cost.wgsl"),
            layout,
            group,
            uniforms,
            _textures: vec![volume, stack, classified, lut, lut_filtered],
            _lut_buffer: lut_buffer,
            pipelines: Default::default(),
            target: None,
            timer: GpuTimer::new(ctx),
        })
    }

    /// The volume's texture format (R32Float or R16Float).
    pub fn volume_format(&self) -> wgpu::TextureFormat {
        self.volume_format
    }

    /// Voxels per side of the ladder's volume.
    pub fn volume_size(&self) -> u32 {
        self.n
    }

    fn pipeline(
        &mut self,
        format: wgpu::TextureFormat,
        entry: &'static str,
    ) -> Result<wgpu::RenderPipeline> {
        let desc = crate::gpu::pipeline::PipelineDesc::bufferless(
            entry,
            &self.layout,
            &self.module,
            ("vs_slice", entry),
            format,
        )
        .blend(Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING));
        self.pipelines.get(&self.ctx, &desc)
    }

    /// Every rung: `slices` full-screen triangles into a `width x height` target of `format`,
    /// `warmup` untimed frames, then the median of `repeats`.
    pub fn measure(
        &mut self,
        format: TargetFormat,
        width: u32,
        height: u32,
        slices: u32,
        warmup: usize,
        repeats: usize,
    ) -> Result<Vec<Rung>> {
        if slices == 0 {
            return Err(Error::param("ladder slices", "0"));
        }
        let ctx = self.ctx.clone();
        Target::ensure(&mut self.target, &ctx, width, height, format)?;
        ctx.queue().write_buffer(
            &self.uniforms,
            0,
            bytemuck::cast_slice(&[slices as f32, LUT_ENTRIES as f32, 0.0, 0.0]),
        );
        let mut out: Vec<Rung> = Vec::with_capacity(RUNGS.len());
        for &(entry, what) in RUNGS {
            let pipeline = self.pipeline(format.wgpu(), entry)?;
            let Some(target) = &self.target else {
                return Err(Error::param("format", "no ladder target"));
            };
            let (time, gpu_timed) =
                self.timer
                    .median(&ctx, "drawing a ladder rung", warmup, repeats, |enc| {
                        crate::gpu::resources::draw_fullscreen(
                            enc,
                            "volslice ladder",
                            target.view(),
                            &pipeline,
                            &self.group,
                            slices,
                        );
                    })?;
            let samples_per_s = f64::from(width) * f64::from(height) * f64::from(slices)
                / time.as_secs_f64().max(1e-12);
            let base = out.first().map_or(samples_per_s, |r| r.samples_per_s);
            out.push(Rung {
                entry,
                what,
                time,
                gpu_timed,
                samples_per_s,
                ratio: samples_per_s / base,
            });
        }
        Ok(out)
    }
}

/// The ratio of rung `entry` in `rungs`, if measured.
pub fn ratio_of(rungs: &[Rung], entry: &str) -> Option<f64> {
    rungs.iter().find(|r| r.entry == entry).map(|r| r.ratio)
}
