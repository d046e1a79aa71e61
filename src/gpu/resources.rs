//! GPU resources shared by the renderers: the scene uniforms, the volume as a 3D texture and
//! the transfer function as a lookup table. Each is built once and re-uploaded only when what
//! it mirrors changes.

use crate::error::{Error, Result};
use crate::gpu::{FormatProbe, GpuContext};
use crate::scene::camera::CameraFrame;
use crate::scene::preintegration::{self, PreintegrationTable};
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::{ScalarType, Volume};
use crate::scene::Scene;

/// Number of transfer-function LUT entries.
pub const LUT_SIZE: u32 = 4096;

/// Mirrors `struct Scene` in `shaders/common.wgsl` (layout checked by `tests/shaders.rs`).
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
}

impl SceneUniforms {
    /// The uniforms for a scene seen through a resolved camera at a sample distance.
    pub fn new(scene: &Scene, cam: &CameraFrame, sample_distance: f64) -> SceneUniforms {
        let v = scene.volume();
        let (lo, hi) = v.value_range();
        let m = |m: glam::DMat4| m.as_mat4().to_cols_array_2d();
        let v4 = |a: glam::DVec3, w: f64| [a.x as f32, a.y as f32, a.z as f32, w as f32];
        let dims = v.dims();
        let light = scene.light();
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
        }
    }

    /// These uniforms for `volume` stored in `format` (its [`VolumeFormat::value_map`]).
    pub fn for_format(mut self, format: VolumeFormat, volume: &Volume) -> SceneUniforms {
        self.value_map = format.value_map(volume);
        self
    }
}

/// How the volume is stored on the GPU.
///
/// The unsigned normalised formats hold the data's own integers counted from its minimum
/// (`v - lo`), so the upload rounds nothing; the float formats hold the normalised
/// value `(v - lo) / (hi - lo)`. Either way the shaders turn a filtered texel `t` into the
/// normalised value as `t * map.x + map.y` ([`VolumeFormat::value_map`], carried in
/// [`SceneUniforms::value_map`]), in one place: `shaders/common.wgsl`'s `texel_value`.
///
/// `R16Snorm` is not offered: its codes -32768 and -32767 both read as -1, so it is not exact
/// for i16 data; `R16Unorm` with codes from the minimum is (every 16-bit range fits 65535).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VolumeFormat {
    /// 32-bit float, exact for every input type; needs `FLOAT32_FILTERABLE` for trilinear.
    R32Float,
    /// 16-bit float: 11-bit mantissa, up to 2^-12 (2.4e-4) rounding of a normalised value.
    R16Float,
    /// 16-bit unsigned normalised codes: exact for u8, u16 and i16 data; needs
    /// `TEXTURE_FORMAT_16BIT_NORM`.
    R16Unorm,
    /// 8-bit unsigned normalised codes: exact for integer data spanning at most 256 values
    /// (every u8 volume).
    R8Unorm,
}

/// The largest filtering error (in units of the texture's full range) a format may show in
/// [`FormatProbe`] for [`VolumeFormat::best`] to pick it: 2^-11, twice `R16Float`'s worst rounding
/// of a normalised value in [0.5, 1] (half of its 2^-11 ulp there). A format within it filters no
/// worse than the always-available `R16Float` fallback stores; llvmpipe's 8-bit filter weights
/// (up to 2^-9 of the step between neighbours per axis; the probe measures 5.0e-3 of the range
/// at worst) are outside it.
pub const FILTER_TOLERANCE: f64 = 1.0 / 2048.0;

impl VolumeFormat {
    /// Every format, most compact first.
    pub const ALL: [VolumeFormat; 4] = [
        VolumeFormat::R8Unorm,
        VolumeFormat::R16Unorm,
        VolumeFormat::R16Float,
        VolumeFormat::R32Float,
    ];

    /// The format for this volume on this device: the most compact one that stores the
    /// volume's samples exactly ([`VolumeFormat::exact_for`]), that the device filters, and whose
    /// filtering error measured on this device ([`GpuContext::format_probes`]), in units of
    /// this volume's normalised values ([`VolumeFormat::volume_error`]), is within
    /// [`FILTER_TOLERANCE`] ([`VolumeFormat::choose`]).
    ///
    /// On llvmpipe (lavapipe and GL alike) the probe finds 8-bit textures filtered with 8-bit
    /// weights (5.0e-3 of the range off at worst, between neighbours a full range apart) and
    /// `R16Unorm` filtered to 9e-8, so u8 volumes go to `R16Unorm` there; force `R8Unorm` for
    /// half that memory at the 8-bit weights' cost. On the web no probe runs (nothing may block
    /// there) and the choice is `R32Float` where it filters, else `R16Float`, as before the
    /// probe.
    pub fn best(ctx: &GpuContext, volume: &Volume) -> VolumeFormat {
        let probes = ctx.format_probes();
        if probes.is_empty() {
            return if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
                VolumeFormat::R32Float
            } else {
                VolumeFormat::R16Float
            };
        }
        let usable: Vec<FormatProbe> = probes
            .iter()
            .copied()
            .filter(|p| p.format.check(ctx).is_ok())
            .collect();
        VolumeFormat::choose(&usable, volume)
    }

    /// The format a renderer stores `volume` in: `forced` (an option's `volume_format`), else
    /// [`VolumeFormat::best`] on this device.
    pub fn resolve(
        forced: Option<VolumeFormat>,
        ctx: &GpuContext,
        volume: &Volume,
    ) -> VolumeFormat {
        forced.unwrap_or_else(|| VolumeFormat::best(ctx, volume))
    }

    /// [`VolumeFormat::best`]'s rule over the measurements of the formats a device filters:
    /// the most compact format that holds `volume` exactly and whose measured error (in the
    /// volume's normalised units) is within [`FILTER_TOLERANCE`]. Where none is (a device that
    /// filters every format with coarse weights: the error is then the weights', whatever the
    /// format holds), the most compact exact format whose error is within twice the least
    /// measured: no format would be more accurate there, so the smallest is the sensible one.
    /// `R16Float` where no exact format was measured.
    pub fn choose(probes: &[FormatProbe], volume: &Volume) -> VolumeFormat {
        let exact: Vec<(VolumeFormat, f64)> = VolumeFormat::ALL
            .into_iter()
            .filter(|f| f.exact_for(volume))
            .filter_map(|f| {
                let p = probes.iter().find(|p| p.format == f)?;
                Some((f, f.volume_error(volume, p.max_error)))
            })
            .collect();
        if let Some(&(f, _)) = exact.iter().find(|(_, e)| *e <= FILTER_TOLERANCE) {
            return f;
        }
        let least = exact.iter().map(|(_, e)| *e).fold(f64::INFINITY, f64::min);
        exact
            .iter()
            .find(|(_, e)| *e <= 2.0 * least)
            .map_or(VolumeFormat::R16Float, |&(f, _)| f)
    }

    /// A filtering error in units of this format's full range (what [`FormatProbe`] measures)
    /// in units of `volume`'s normalised values: scaled by `max_code / (hi - lo)` for the code
    /// formats (a u16 volume spanning 100 codes magnifies the filter's error 655 times), as is
    /// for the float formats, which hold normalised values.
    ///
    /// [`FormatProbe`]: crate::gpu::FormatProbe
    pub fn volume_error(self, volume: &Volume, texture_error: f64) -> f64 {
        match self.codes(volume) {
            Some(_) => texture_error * f64::from(self.value_map(volume)[0]),
            None => texture_error,
        }
    }

    /// The name of the format in the CLI's `--volume-format` (`r8`, `r16`, `f16`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            VolumeFormat::R32Float => "f32",
            VolumeFormat::R16Float => "f16",
            VolumeFormat::R16Unorm => "r16",
            VolumeFormat::R8Unorm => "r8",
        }
    }

    /// Parses [`VolumeFormat::name`]; `auto` is `None` (the caller's [`VolumeFormat::best`]).
    pub fn parse(s: &str) -> Result<Option<VolumeFormat>> {
        match s {
            "auto" => Ok(None),
            _ => VolumeFormat::ALL
                .into_iter()
                .find(|f| f.name() == s)
                .map(Some)
                .ok_or_else(|| Error::InvalidParameter {
                    name: "volume format",
                    reason: format!("{s:?}: use auto, r8, r16, f16 or f32"),
                }),
        }
    }

    /// True when the format holds every sample of `volume` exactly: `R32Float` always (u8, u16
    /// and i16 are integers below 2^24; f32 is itself), the integer formats where the data is
    /// integer and spans at most their codes ([`VolumeFormat::check_data`]), `R16Float` never
    /// (it rounds the normalised value).
    pub fn exact_for(self, volume: &Volume) -> bool {
        match self {
            VolumeFormat::R32Float => true,
            VolumeFormat::R16Float => false,
            VolumeFormat::R8Unorm | VolumeFormat::R16Unorm => self.check_data(volume).is_ok(),
        }
    }

    /// Fails when the format cannot hold `volume` without quantising it: the integer formats
    /// hold `v - lo` as a code, so they take integer data (u8, u16, i16) whose range `hi - lo`
    /// is at most their largest code: 255 for `R8Unorm` (every u8 volume, and e.g. a u16 label
    /// map of 256 labels or fewer), 65535 for `R16Unorm` (every 8- and 16-bit volume). The float
    /// formats take everything.
    pub fn check_data(self, volume: &Volume) -> Result<()> {
        let t = volume.data().scalar_type();
        let Some((max, _)) = self.codes(volume) else {
            return Ok(());
        };
        let (lo, hi) = volume.value_range();
        if t != ScalarType::F32 && hi - lo <= max {
            return Ok(());
        }
        let why = if t == ScalarType::F32 {
            "f32 samples".to_string()
        } else {
            format!("{t:?} samples spanning [{lo}, {hi}]")
        };
        Err(Error::InvalidParameter {
            name: "volume format",
            reason: format!(
                "{} holds at most {} integer codes, not {why} (it would quantise them): use {} \
                 or auto",
                self.name(),
                max + 1.0,
                if t == ScalarType::F32 {
                    "f32 or f16"
                } else {
                    "r16, f32 or f16"
                },
            ),
        })
    }

    /// Fails when the device cannot sample the format with trilinear filtering.
    pub fn check(self, ctx: &GpuContext) -> Result<()> {
        let (feature, name) = match self {
            VolumeFormat::R32Float => (wgpu::Features::FLOAT32_FILTERABLE, "FLOAT32_FILTERABLE"),
            VolumeFormat::R16Unorm => (
                wgpu::Features::TEXTURE_FORMAT_16BIT_NORM,
                "TEXTURE_FORMAT_16BIT_NORM",
            ),
            VolumeFormat::R16Float | VolumeFormat::R8Unorm => return Ok(()),
        };
        if ctx.has(feature) {
            Ok(())
        } else {
            Err(Error::MissingFeature {
                feature: name,
                needed_for: format!(
                    "a {} volume texture (--volume-format {}; use auto, or f16)",
                    self.wgpu_name(),
                    self.name()
                ),
            })
        }
    }

    /// The wgpu format.
    pub fn wgpu(self) -> wgpu::TextureFormat {
        match self {
            VolumeFormat::R32Float => wgpu::TextureFormat::R32Float,
            VolumeFormat::R16Float => wgpu::TextureFormat::R16Float,
            VolumeFormat::R16Unorm => wgpu::TextureFormat::R16Unorm,
            VolumeFormat::R8Unorm => wgpu::TextureFormat::R8Unorm,
        }
    }

    /// The WebGPU name of the format (`r8unorm`, ...).
    pub fn wgpu_name(self) -> &'static str {
        match self {
            VolumeFormat::R32Float => "r32float",
            VolumeFormat::R16Float => "r16float",
            VolumeFormat::R16Unorm => "r16unorm",
            VolumeFormat::R8Unorm => "r8unorm",
        }
    }

    /// Bytes per voxel.
    pub fn bytes(self) -> u64 {
        match self {
            VolumeFormat::R32Float => 4,
            VolumeFormat::R16Float | VolumeFormat::R16Unorm => 2,
            VolumeFormat::R8Unorm => 1,
        }
    }

    /// True when the format can be a render target without adapter-specific features (the
    /// axis-aligned stacks are built by rendering into their format; `R16Unorm` stacks are
    /// built on the CPU instead).
    pub(crate) fn renderable(self) -> bool {
        self != VolumeFormat::R16Unorm
    }

    /// The largest code and the value of code 0 (the data's minimum) for the integer formats
    /// (`None` for the float formats, which hold normalised values). Codes count from the
    /// minimum, so a filtered texel `t` is small where the value is, and `t * max / (hi - lo)`
    /// keeps f32's relative precision: with a fixed offset (i16 + 32768) an i16 CT range of 2500
    /// would have lost 4-5 bits to the cancellation of `t * 26 - 12.7`.
    fn codes(self, volume: &Volume) -> Option<(f64, f64)> {
        let lo = volume.value_range().0;
        match self {
            VolumeFormat::R8Unorm => Some((255.0, lo)),
            VolumeFormat::R16Unorm => Some((65535.0, lo)),
            VolumeFormat::R16Float | VolumeFormat::R32Float => None,
        }
    }

    /// The affine map from a texel `t` of this format holding `volume` to the normalised value
    /// `(v - lo) / (hi - lo)`: `t * map[0] + map[1]` (`[1, 0]` for the float formats; for codes
    /// `c = v - lo` read as `t = c / max`, `[max / (hi - lo), 0]`). All zero for a constant
    /// volume, as the normalisation makes it. `[2]` and `[3]` are 0: the offset and the spare
    /// components leave room for a code base other than the minimum.
    pub fn value_map(self, volume: &Volume) -> [f32; 4] {
        let (lo, hi) = volume.value_range();
        let inv = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
        match self.codes(volume) {
            None => [if hi > lo { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0],
            Some((max, base)) => [(max * inv) as f32, ((base - lo) * inv) as f32, 0.0, 0.0],
        }
    }

    /// The texels of `n` samples, the `i`-th from `sample(i)`, appended to `out`.
    fn encode_into(
        self,
        volume: &Volume,
        n: usize,
        sample: impl Fn(usize) -> f64,
        out: &mut Vec<u8>,
    ) {
        let (lo, hi) = volume.value_range();
        let scale = if hi > lo { 1.0 / (hi - lo) } else { 0.0 };
        // The same arithmetic as `Volume::normalized_f32`, one sample at a time.
        let norm = |i: usize| ((sample(i) - lo) * scale) as f32;
        match (self, self.codes(volume)) {
            (VolumeFormat::R8Unorm, Some((_, base))) => {
                out.extend((0..n).map(|i| (sample(i) - base) as u8))
            }
            (VolumeFormat::R16Unorm, Some((_, base))) => {
                out.extend((0..n).flat_map(|i| ((sample(i) - base) as u16).to_le_bytes()))
            }
            (VolumeFormat::R16Float, _) => {
                out.extend((0..n).flat_map(|i| half::f16::from_f32(norm(i)).to_le_bytes()))
            }
            _ => out.extend((0..n).flat_map(|i| norm(i).to_le_bytes())),
        }
    }

    /// Encodes z-slices `z` of `volume` (x fastest, then y, then z) into `out`, replacing its
    /// contents: codes or normalised values as the format holds them (see [`VolumeFormat`]).
    /// `out` is grown fallibly, so a caller that reuses it for slab after slab allocates once;
    /// an allocation that fails is an [`Error::OutOfMemory`] naming the bytes. Data the format
    /// cannot hold is an [`Error::InvalidParameter`] ([`VolumeFormat::check_data`]).
    pub fn encode_slices(
        self,
        volume: &Volume,
        z: std::ops::Range<u32>,
        out: &mut Vec<u8>,
    ) -> Result<()> {
        self.check_data(volume)?;
        let [nx, ny, nz] = volume.dims();
        let (z0, z1) = (z.start.min(nz), z.end.min(nz).max(z.start.min(nz)));
        if volume.is_partial() {
            // A window: voxels outside it read the nearest held one (encode_box's clamp).
            return self.encode_box(volume, [0, 0, i64::from(z0)], [nx, ny, z1 - z0], out);
        }
        let slice = u64::from(nx) * u64::from(ny);
        let first = (slice * u64::from(z0)) as usize;
        let voxels = slice * u64::from(z1 - z0);
        out.clear();
        try_reserve(out, voxels * self.bytes(), "the volume's upload buffer")?;
        let data = volume.data();
        self.encode_into(volume, voxels as usize, |i| data.get(first + i), out);
        Ok(())
    }

    /// Encodes the box of `size` voxels from `origin` (x fastest), which may reach past the
    /// volume: a voxel outside takes the value of the nearest one inside, as a clamp-to-edge
    /// sampler reads it, so a brick's apron at the volume's faces filters exactly like the
    /// whole texture. The same texels as [`VolumeFormat::encode_slices`]; `out` is replaced and
    /// grown fallibly.
    pub fn encode_box(
        self,
        volume: &Volume,
        origin: [i64; 3],
        size: [u32; 3],
        out: &mut Vec<u8>,
    ) -> Result<()> {
        self.check_data(volume)?;
        // The voxels held: the whole volume, or a window (whose outside reads its edge).
        let held = volume.held();
        let voxels = size.iter().map(|&s| u64::from(s)).product::<u64>();
        out.clear();
        try_reserve(out, voxels * self.bytes(), "a brick's upload buffer")?;
        let data = volume.data();
        let clamp = |a: usize, i: i64| {
            (i.clamp(i64::from(held.lo[a]), i64::from(held.hi[a]) - 1) - i64::from(held.lo[a]))
                as usize
        };
        let [nx, ny, _] = held.dims().map(|d| d as usize);
        let xs: Vec<usize> = (0..i64::from(size[0]))
            .map(|i| clamp(0, origin[0] + i))
            .collect();
        for z in 0..i64::from(size[2]) {
            let zi = clamp(2, origin[2] + z);
            for y in 0..i64::from(size[1]) {
                let row = (zi * ny + clamp(1, origin[1] + y)) * nx;
                self.encode_into(volume, xs.len(), |i| data.get(row + xs[i]), out);
            }
        }
        Ok(())
    }

    /// The normalised values of `bytes` (texels of this format holding `volume`) as the shaders
    /// compute them unfiltered (`texel_value`: `t * map.x + map.y` in f32), into `values`,
    /// replacing its contents.
    pub fn decode(self, volume: &Volume, bytes: &[u8], values: &mut Vec<f32>) {
        let [a, b, _, _] = self.value_map(volume);
        let map = |t: f32| t * a + b;
        values.clear();
        match self {
            VolumeFormat::R32Float => values.extend(
                bytes
                    .chunks_exact(4)
                    .map(|b| map(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            ),
            VolumeFormat::R16Float => values.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| map(half::f16::from_le_bytes([b[0], b[1]]).to_f32())),
            ),
            VolumeFormat::R16Unorm => values.extend(
                bytes
                    .chunks_exact(2)
                    .map(|b| map(f32::from(u16::from_le_bytes([b[0], b[1]])) / 65535.0)),
            ),
            VolumeFormat::R8Unorm => {
                values.extend(bytes.iter().map(|&c| map(f32::from(c) / 255.0)))
            }
        }
    }

    /// The texels of the whole volume encoded for this format: a full-size copy, allocated
    /// fallibly ([`Error::OutOfMemory`] with the byte count when it cannot be).
    /// [`GpuVolume::new`] does not use it; it uploads in slabs.
    pub fn encode(self, volume: &Volume) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        self.encode_slices(volume, 0..volume.dims()[2], &mut out)?;
        Ok(out)
    }
}

/// The GPU memory a method would take for a volume, by part: what [`estimate_bytes`] returns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// The volume as the method holds it between frames: one 3D texture (ray caster,
    /// view-aligned slicing) or the stack a view draws (axis-aligned slicing: each stack holds
    /// every voxel once; an orbit that crosses a switch holds up to `max_resident_stacks`, two
    /// by default, and a cross-fade band two).
    pub volume: u64,
    /// The skip distances of empty-space skipping (one byte per 8^3 brick; ray caster and
    /// view-aligned slicing with their default options).
    pub skipping: u64,
    /// The transfer-function table, the unused one-texel pre-integration table and the
    /// uniforms.
    pub tables: u64,
    /// The most held at once while the volume is set up: axis-aligned slicing builds a stack
    /// from a 3D texture it then frees (with `keep_volume_texture` off), so its peak is the
    /// stacks plus one texture; the others' peak is their total.
    pub peak: u64,
}

impl MemoryEstimate {
    /// Bytes held between frames: volume, skipping and tables.
    pub fn total(&self) -> u64 {
        self.volume + self.skipping + self.tables
    }
}

/// The GPU memory `method` takes for a volume of `dims` voxels stored in `format`, with the
/// method's default options and the volume in one texture (not bricked), without a GPU: for
/// `volslice inspect` and for planning. Left out, because they depend on the frame and not the
/// volume: the framebuffer and the compositor's images, per-frame vertex and instance buffers,
/// and a pre-integration table (built only for pre-integrated frames). The reference holds
/// nothing on the GPU (0). For the ray caster the total equals what
/// [`crate::render::Renderer::gpu_memory_bytes`] reports after a post-classified frame
/// (`tests/volume_format.rs`).
pub fn estimate_bytes(
    dims: [u32; 3],
    format: VolumeFormat,
    method: crate::render::Method,
) -> MemoryEstimate {
    use crate::render::Method;
    let voxels = dims.iter().map(|&d| u64::from(d)).product::<u64>();
    let texture = voxels * format.bytes();
    let grid = |b: u32| {
        dims.iter()
            .map(|&d| u64::from(d.div_ceil(b)))
            .product::<u64>()
    };
    // The transfer-function table, the two-texel pre-integration table and the scene uniforms
    // (`SceneBinding::memory_bytes`).
    let scene = u64::from(LUT_SIZE) * 16 + 2 * 16 + std::mem::size_of::<SceneUniforms>() as u64;
    let e = match method {
        Method::Reference => MemoryEstimate::default(),
        Method::Raycast => MemoryEstimate {
            volume: texture,
            skipping: grid(8),
            tables: scene + std::mem::size_of::<crate::methods::raycast::RaycastUniforms>() as u64,
            peak: 0,
        },
        Method::ViewAligned => MemoryEstimate {
            volume: texture,
            skipping: grid(crate::methods::skipping::DEFAULT_SLICER_BRICK),
            tables: scene
                + std::mem::size_of::<crate::methods::view_aligned::ViewAlignedUniforms>() as u64,
            peak: 0,
        },
        Method::AxisAligned => MemoryEstimate {
            volume: texture,
            skipping: 0,
            tables: scene,
            peak: 2 * texture + scene,
        },
    };
    MemoryEstimate {
        peak: e.peak.max(e.total()),
        ..e
    }
}

/// The most encoded bytes one `write_texture` call of [`GpuVolume::new`] uploads (one z-slice
/// at least).
pub(crate) const UPLOAD_SLAB_BYTES: u64 = 64 << 20;

pub(crate) use crate::error::try_reserve;

/// `e` with the size of the volume texture that could not be allocated (wgpu's out-of-memory
/// error is a fixed text).
fn with_bytes(e: Error, dims: [u32; 3], format: VolumeFormat) -> Error {
    match e {
        Error::Gpu { during, message } => {
            let bytes = dims.iter().map(|&d| u64::from(d)).product::<u64>() * format.bytes();
            Error::Gpu {
                during,
                message: format!(
                    "{message} (a {}x{}x{} {format:?} texture of {bytes} bytes)",
                    dims[0], dims[1], dims[2]
                ),
            }
        }
        e => e,
    }
}

/// Writes the 3D `texture` of `dims` texels in `format` a slab of `slab` z-slices at a time,
/// each slab's bytes made by `encode(z range, out)` into the reused `out`, submitting and
/// waiting after each so that wgpu's staging copy of a slab is freed before the next one
/// (otherwise every slab's copy is held until the next submission).
pub(crate) fn write_slabs(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    (dims, format, slab): ([u32; 3], VolumeFormat, u32),
    during: &'static str,
    out: &mut Vec<u8>,
    mut encode: impl FnMut(std::ops::Range<u32>, &mut Vec<u8>) -> Result<()>,
) -> Result<()> {
    let row_bytes = u64::from(dims[0]) * format.bytes();
    let mut z = 0;
    while z < dims[2] {
        let z1 = (z + slab.max(1)).min(dims[2]);
        encode(z..z1, out)?;
        ctx.scoped(during, || {
            ctx.queue().write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: 0, y: 0, z },
                    aspect: wgpu::TextureAspect::All,
                },
                out,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_bytes as u32),
                    rows_per_image: Some(dims[1]),
                },
                wgpu::Extent3d {
                    width: dims[0],
                    height: dims[1],
                    depth_or_array_layers: z1 - z,
                },
            );
            Ok(())
        })?;
        ctx.queue().submit([]);
        ctx.wait()?;
        z = z1;
    }
    Ok(())
}

/// The volume as a 3D texture of normalised values (`(v - lo) / (hi - lo)`), trilinear,
/// clamp-to-edge.
#[derive(Debug)]
pub struct GpuVolume {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    sampler: wgpu::Sampler,
    format: VolumeFormat,
    dims: [u32; 3],
}

impl GpuVolume {
    /// Uploads a volume. Fails with a clear error when it exceeds the device's 3D limit (checked
    /// before anything is allocated) or when memory runs out.
    ///
    /// The volume is encoded and written 64 MiB at a time (whole z-slices) through
    /// one reused buffer, so no full-size copy of it exists on the CPU.
    pub fn new(ctx: &GpuContext, volume: &Volume, format: VolumeFormat) -> Result<GpuVolume> {
        GpuVolume::upload(ctx, volume, format, UPLOAD_SLAB_BYTES)
    }

    /// [`GpuVolume::new`] with slabs of at most `slab_bytes` encoded bytes (one slice at least).
    pub(crate) fn upload(
        ctx: &GpuContext,
        volume: &Volume,
        format: VolumeFormat,
        slab_bytes: u64,
    ) -> Result<GpuVolume> {
        let dims = volume.dims();
        ctx.check_3d("the volume's 3D texture", dims)?;
        let row_bytes = u64::from(dims[0]) * format.bytes();
        let slice_bytes = row_bytes * u64::from(dims[1]);
        let slab_slices = (slab_bytes / slice_bytes).clamp(1, u64::from(dims[2])) as u32;
        let mut bytes = Vec::new();
        try_reserve(
            &mut bytes,
            slice_bytes * u64::from(slab_slices),
            "the volume's upload buffer",
        )?;
        // Tests read the texture back.
        let usage = wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_DST
            | if cfg!(test) {
                wgpu::TextureUsages::COPY_SRC
            } else {
                wgpu::TextureUsages::empty()
            };
        let texture = ctx
            .scoped("uploading the volume", || {
                Ok(ctx.device().create_texture(&texture_3d_descriptor(
                    "volslice volume",
                    dims,
                    format.wgpu(),
                    usage,
                )))
            })
            .map_err(|e| with_bytes(e, dims, format))?;
        write_slabs(
            ctx,
            &texture,
            (dims, format, slab_slices),
            "uploading the volume",
            &mut bytes,
            |z, out| format.encode_slices(volume, z, out),
        )?;
        let view = texture.create_view(&Default::default());
        let sampler = linear_clamp_sampler(ctx);
        Ok(GpuVolume {
            texture,
            view,
            sampler,
            format,
            dims,
        })
    }

    /// The texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// A 3D view of it.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// A trilinear, clamp-to-edge sampler.
    pub fn sampler(&self) -> &wgpu::Sampler {
        &self.sampler
    }

    /// The storage format.
    pub fn format(&self) -> VolumeFormat {
        self.format
    }

    /// Voxel counts.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Bytes held on the GPU.
    pub fn memory_bytes(&self) -> u64 {
        self.dims.iter().map(|&d| u64::from(d)).product::<u64>() * self.format.bytes()
    }
}

/// The GPU copy of a scene's volume that a renderer holds: re-fetched only when the scene's
/// volume (its `Arc`) or the wanted format changes, from the context's shared uploads
/// ([`GpuContext::upload_volume`]).
#[derive(Debug)]
pub(crate) struct VolumeSlot {
    source: std::sync::Weak<Volume>,
    gpu: std::sync::Arc<GpuVolume>,
}

impl VolumeSlot {
    /// Makes `slot` hold `scene`'s volume in `format`; returns true when it changed (the
    /// renderer's bind groups and derived data must follow).
    pub(crate) fn sync(
        slot: &mut Option<VolumeSlot>,
        ctx: &GpuContext,
        scene: &Scene,
        format: VolumeFormat,
    ) -> Result<bool> {
        let arc = scene.volume_arc();
        let current = slot.as_ref().is_some_and(|s| {
            s.gpu.format() == format && std::ptr::eq(s.source.as_ptr(), std::sync::Arc::as_ptr(arc))
        });
        if current {
            return Ok(false);
        }
        // Let go of the old texture before the new one is allocated.
        *slot = None;
        *slot = Some(VolumeSlot {
            source: std::sync::Arc::downgrade(arc),
            gpu: ctx.upload_volume(arc, format)?,
        });
        Ok(true)
    }

    /// The texture.
    pub(crate) fn gpu(&self) -> &GpuVolume {
        &self.gpu
    }
}

/// A linear, clamp-to-edge sampler.
pub(crate) fn linear_clamp_sampler(ctx: &GpuContext) -> wgpu::Sampler {
    ctx.device().create_sampler(&wgpu::SamplerDescriptor {
        label: Some("volslice linear clamp"),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Nearest,
        ..Default::default()
    })
}

/// The transfer function as an `LUT_SIZE x 1` Rgba32Float texture (RGB, extinction per world
/// unit) over the volume's value range. [`SceneBinding`] puts it in bind group 0 beside the
/// scene uniforms.
#[derive(Debug)]
pub struct GpuTransferFunction {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    key: Option<(TransferFunction, f64, (f64, f64))>,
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
            scene.transfer_function().clone(),
            scene.opacity_unit_distance(),
            scene.volume().value_range(),
        );
        if self.key.as_ref() == Some(&key) {
            return false;
        }
        let (lo, hi) = key.2;
        let lut = key.0.lut(lo, hi, LUT_SIZE as usize, key.1);
        ctx.queue().write_texture(
            self.texture.as_image_copy(),
            bytemuck::cast_slice(&lut),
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
        self.key = Some(key);
        true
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

/// The layout of bind group 0 (scene uniforms, TF table), shared by every renderer.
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
        let group = scene_group(ctx, &layout, &buffer, &tf, &preint);
        Ok(SceneBinding {
            layout,
            buffer,
            tf,
            preint,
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
        if self.preint.update(ctx, scene, slab_lengths)? {
            self.group = scene_group(ctx, &self.layout, &self.buffer, &self.tf, &self.preint);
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
        self.preint.table.as_ref()
    }

    /// Bytes held on the GPU: the tables and the uniforms.
    pub fn memory_bytes(&self) -> u64 {
        self.tf.memory_bytes()
            + self.preint.memory_bytes()
            + std::mem::size_of::<SceneUniforms>() as u64
    }
}

fn scene_group(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    buffer: &wgpu::Buffer,
    tf: &GpuTransferFunction,
    preint: &GpuPreintegration,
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
        ],
    })
}

/// What a pre-integration table is built from: it is rebuilt only when this changes.
type PreintKey = (TransferFunction, f64, (f64, f64), usize, Vec<f64>);

/// The pre-integration table on the GPU: an `N x N` Rgba32Float array with one layer per slab
/// length (`shaders/common.wgsl`, `preint_slab`), or one texel while post-classified.
#[derive(Debug)]
struct GpuPreintegration {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    table: Option<PreintegrationTable>,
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
            tf.clone(),
            scene.opacity_unit_distance(),
            range,
            size,
            levels,
        );
        if self.key.as_ref() == Some(&key) {
            return Ok(false);
        }
        let table = PreintegrationTable::build(tf, range, key.1, size, &key.4)?;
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

/// Array layers to allocate for a 2D array of `layers` layers of `w x h` that shaders view as
/// `D2Array`. wgpu's GL backend picks the GL texture target from the layer count alone (wgpu
/// issues 1574, 1614; `get_info_from_desc` in wgpu-hal's `gles/mod.rs`): one layer makes a
/// `TEXTURE_2D`, and square layers with a count divisible by 6 a cube map (array), and
/// neither can be viewed as a `D2Array` (measured on llvmpipe: axis-aligned stacks of 1 layer
/// came out up to 0.35 off the reference; a pre-integration table of 12 slab lengths, 512^2
/// entries each, read as all zeros, a black image). One spare layer, never read, avoids both;
/// other backends get exactly `layers`.
pub(crate) fn gl_safe_array_layers(ctx: &GpuContext, w: u32, h: u32, layers: u32) -> u32 {
    if ctx.info().backend != wgpu::Backend::Gl {
        return layers;
    }
    if layers == 1 || (w == h && layers % 6 == 0) {
        layers + 1
    } else {
        layers
    }
}

/// A 2D texture (an array of `layers` when more than one), one mip level, created inside an
/// error scope so that a size the device refuses is an [`Error::Gpu`] naming `label`.
pub(crate) fn texture_2d(
    ctx: &GpuContext,
    label: &'static str,
    (width, height, layers): (u32, u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> Result<wgpu::Texture> {
    ctx.scoped(label, || {
        Ok(ctx.device().create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        }))
    })
}

/// The descriptor of a 3D texture of `dims` texels with one mip level, as every 3D texture
/// volslice makes (volumes, bricks, the atlas and its page table, skip distances).
pub(crate) fn texture_3d_descriptor(
    label: &str,
    dims: [u32; 3],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::TextureDescriptor<'_> {
    wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage,
        view_formats: &[],
    }
}

/// A uniform buffer of `size` bytes that the queue writes.
pub(crate) fn uniform_buffer(device: &wgpu::Device, label: &str, size: usize) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A layout entry for a uniform buffer of at least `size` bytes.
pub(crate) fn uniform_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    size: usize,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(size as u64),
        },
        count: None,
    }
}

/// A layout entry for a single-sampled texture.
pub(crate) fn texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    view_dimension: wgpu::TextureViewDimension,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension,
            multisampled: false,
        },
        count: None,
    }
}

/// A layout entry for a filtering sampler in the fragment stage.
pub(crate) fn sampler_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// Fails when a forced volume format is one the device cannot filter
/// ([`VolumeFormat::check`]); `None` (auto) always passes.
pub(crate) fn check_volume_format(ctx: &GpuContext, format: Option<VolumeFormat>) -> Result<()> {
    format.map_or(Ok(()), |f| f.check(ctx))
}

/// Bind group 1 entries of the 3D-texture methods: the method's uniform buffer (both stages) of
/// `uniform_size` bytes at binding 0, and the volume texture and sampler that
/// `shaders/volume3d.wgsl` declares at bindings 1 and 2.
pub(crate) fn volume3d_layout_entries(uniform_size: usize) -> [wgpu::BindGroupLayoutEntry; 6] {
    [
        uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT, uniform_size),
        texture_entry(
            1,
            wgpu::ShaderStages::FRAGMENT,
            wgpu::TextureViewDimension::D3,
            wgpu::TextureSampleType::Float { filterable: true },
        ),
        sampler_entry(2),
        uniform_entry(
            4,
            wgpu::ShaderStages::FRAGMENT,
            std::mem::size_of::<crate::gpu::bricks::BrickUniforms>(),
        ),
        uniform_entry(
            5,
            wgpu::ShaderStages::FRAGMENT,
            std::mem::size_of::<crate::gpu::bricks::AtlasUniforms>(),
        ),
        texture_entry(
            6,
            wgpu::ShaderStages::FRAGMENT,
            wgpu::TextureViewDimension::D3,
            wgpu::TextureSampleType::Float { filterable: false },
        ),
    ]
}

/// What group 1 of a 3D-texture method binds (the layout of
/// [`volume3d_layout_entries`] plus the method's skip distances at binding 3).
pub(crate) struct Volume3dGroup<'a> {
    /// Binding 0: the method's uniforms.
    pub(crate) uniforms: &'a wgpu::Buffer,
    /// Bindings 1 and 2: the volume's (a brick's, the atlas's) texture and sampler.
    pub(crate) volume: (&'a wgpu::TextureView, &'a wgpu::Sampler),
    /// Binding 3: the skip distances.
    pub(crate) skip: &'a wgpu::TextureView,
    /// Binding 4: the brick's uniforms (`BrickUniforms`).
    pub(crate) brick: &'a wgpu::Buffer,
    /// Bindings 5 and 6: the atlas's uniforms and page table (or `NoAtlas`'s).
    pub(crate) atlas: (&'a wgpu::Buffer, &'a wgpu::TextureView),
}

/// Group 1 of a 3D-texture method's pass (the ray caster, view-aligned slicing).
pub(crate) fn volume3d_group(
    ctx: &GpuContext,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    g: Volume3dGroup<'_>,
) -> wgpu::BindGroup {
    let view = wgpu::BindingResource::TextureView;
    ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: g.uniforms.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: view(g.volume.0),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(g.volume.1),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: view(g.skip),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: g.brick.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: g.atlas.0.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: view(g.atlas.1),
            },
        ],
    })
}

/// A uniform buffer holding [`BrickUniforms::zeroed_identity`](crate::gpu::bricks::BrickUniforms):
/// binding 4 of a 3D-texture method's group 1 when the volume is one texture.
pub(crate) fn identity_brick_buffer(ctx: &GpuContext) -> wgpu::Buffer {
    let buf = uniform_buffer(
        ctx.device(),
        "volslice whole volume",
        std::mem::size_of::<crate::gpu::bricks::BrickUniforms>(),
    );
    ctx.queue().write_buffer(
        &buf,
        0,
        bytemuck::bytes_of(&crate::gpu::bricks::BrickUniforms::zeroed_identity()),
    );
    buf
}

/// A 3D `R8Uint` texture of `dims` texels for a brick grid's skip distances (one per brick,
/// x fastest): what the ray caster and view-aligned slicing leap by. wgpu zero-initialises it
/// (distance 0 everywhere: occupied, no leap) until [`write_3d`] fills it.
pub(crate) fn occupancy_texture(ctx: &GpuContext, label: &str, dims: [u32; 3]) -> wgpu::Texture {
    ctx.device().create_texture(&texture_3d_descriptor(
        label,
        dims,
        wgpu::TextureFormat::R8Uint,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    ))
}

/// Writes `bytes` (one per texel, x fastest) into the `R8Uint` 3D texture of `dims`.
pub(crate) fn write_3d(ctx: &GpuContext, texture: &wgpu::Texture, bytes: &[u8], dims: [u32; 3]) {
    ctx.queue().write_texture(
        texture.as_image_copy(),
        bytes,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(dims[0]),
            rows_per_image: Some(dims[1]),
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// A render pass into one colour target, `load`ed (cleared or kept) and stored: the only kind
/// of pass volslice records.
pub(crate) fn color_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    load: wgpu::LoadOp<wgpu::Color>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load,
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// Clears `view` and draws `instances` full-screen triangles (three vertices each, generated in
/// the vertex shader) with bind group 1 (group 0, the common prelude's, unused and left out of
/// the pipeline layout): the fill-rate baseline's and the ladder's draw.
#[cfg(feature = "measure")]
pub(crate) fn draw_fullscreen(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    pipeline: &wgpu::RenderPipeline,
    group: &wgpu::BindGroup,
    instances: u32,
) {
    let mut pass = color_pass(
        encoder,
        label,
        view,
        wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
    );
    pass.set_pipeline(pipeline);
    pass.set_bind_group(1, group, &[]);
    pass.draw(0..3, 0..instances);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::ContextOptions;
    use crate::scene::volume::ScalarData;

    /// Issue 19, item 1: a size that cannot be allocated is an error naming the bytes, not an
    /// abort (neither call allocates: one is refused by the allocator, one by `usize`).
    #[test]
    fn absurd_allocation_is_an_error_naming_the_bytes() {
        for bytes in [1u64 << 62, u64::MAX] {
            let mut v: Vec<f32> = Vec::new();
            let err = try_reserve(&mut v, bytes, "the volume's upload buffer").unwrap_err();
            let msg = err.to_string();
            assert!(matches!(err, Error::OutOfMemory { .. }), "{err:?}");
            assert!(msg.contains(&bytes.to_string()), "{msg}");
            assert!(msg.contains("upload buffer"), "{msg}");
            assert_eq!(v.capacity(), 0);
        }
    }

    /// The choice follows the measurements: the most compact exact format within the
    /// tolerance; where every format filters coarsely, the most compact of the (equally)
    /// least-wrong ones, not the rounding `R16Float`; `R16Float` where nothing exact was
    /// measured.
    #[test]
    fn the_choice_follows_the_measurements() {
        let probe = |format, max_error| FormatProbe {
            format,
            max_error,
            rms_error: max_error / 3.0,
        };
        use VolumeFormat::*;
        let u8s = Volume::new([4, 1, 1], [1.0; 3], ScalarData::U8(vec![0, 9, 200, 255])).unwrap();
        let f32s = Volume::new([2, 1, 1], [1.0; 3], ScalarData::F32(vec![0.0, 0.5])).unwrap();
        // llvmpipe: 8-bit weights for 8-bit textures only.
        let llvmpipe = [
            probe(R8Unorm, 5.0e-3),
            probe(R16Unorm, 8.7e-8),
            probe(R16Float, 2.1e-4),
            probe(R32Float, 7.3e-8),
        ];
        assert_eq!(VolumeFormat::choose(&llvmpipe, &u8s), R16Unorm);
        assert_eq!(VolumeFormat::choose(&llvmpipe, &f32s), R32Float);
        // Exact 8-bit filtering: the smallest wins.
        let exact = [
            probe(R8Unorm, 1e-7),
            probe(R16Unorm, 1e-7),
            probe(R32Float, 1e-7),
        ];
        assert_eq!(VolumeFormat::choose(&exact, &u8s), R8Unorm);
        // Coarse weights for every format: all are as wrong, so the most compact exact one.
        let coarse = [
            probe(R8Unorm, 2.1e-3),
            probe(R16Unorm, 2.0e-3),
            probe(R32Float, 2.0e-3),
        ];
        assert_eq!(VolumeFormat::choose(&coarse, &u8s), R8Unorm);
        assert_eq!(VolumeFormat::choose(&coarse, &f32s), R32Float);
        // No float32 filtering (GL): f32 data has no exact measured format.
        let gl = [
            probe(R8Unorm, 5.0e-3),
            probe(R16Unorm, 8.7e-8),
            probe(R16Float, 2.1e-4),
        ];
        assert_eq!(VolumeFormat::choose(&gl, &f32s), R16Float);
    }

    fn test_volume() -> Volume {
        let dims = [64, 3, 7];
        let n = 64 * 3 * 7;
        let data = (0..n).map(|i| ((i * 7919) % 65521) as u16).collect();
        Volume::new(dims, [1.0, 0.5, 2.0], ScalarData::U16(data)).unwrap()
    }

    /// The texture's bytes, x fastest, unpadded.
    fn read_back(ctx: &GpuContext, v: &GpuVolume) -> Vec<u8> {
        let [nx, ny, nz] = v.dims();
        let row = nx * v.format().bytes() as u32;
        let padded = row.div_ceil(256) * 256;
        let buffer = ctx.device().create_buffer(&wgpu::BufferDescriptor {
            label: Some("test readback"),
            size: u64::from(padded * ny * nz),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            v.texture().as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(ny),
                },
            },
            wgpu::Extent3d {
                width: nx,
                height: ny,
                depth_or_array_layers: nz,
            },
        );
        ctx.queue().submit([enc.finish()]);
        let out = {
            let mapped = ctx.map_read(buffer.slice(..)).unwrap();
            mapped
                .chunks_exact(padded as usize)
                .flat_map(|r| r[..row as usize].to_vec())
                .collect()
        };
        buffer.unmap();
        out
    }

    /// Issue 19, item 1: a volume uploaded in several slabs of z-slices (one slice each, three
    /// with a short last one) holds exactly the bytes of a one-slab upload and of the full
    /// encoding, on every backend present. Issue 16: the integer formats' textures hold the
    /// data's codes (u16 in R16Unorm, u8 in R8Unorm), read back as they were written.
    #[test]
    fn slab_upload_matches_one_slab_bit_for_bit() {
        let u16_volume = test_volume();
        let u8_volume = {
            let n = 64 * 3 * 7;
            let data = (0..n).map(|i| ((i * 7919) % 256) as u8).collect();
            Volume::new([64, 3, 7], [1.0, 0.5, 2.0], ScalarData::U8(data)).unwrap()
        };
        for (name, backends) in [
            ("vulkan", wgpu::Backends::VULKAN),
            ("gl", wgpu::Backends::GL),
        ] {
            let opts = ContextOptions {
                backends: Some(backends),
                adapter_name: None,
                validation: Some(true),
            };
            let ctx = match GpuContext::new(&opts) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("SKIPPED: slab_upload_matches_one_slab_bit_for_bit: {name}: {e}");
                    continue;
                }
            };
            for format in VolumeFormat::ALL {
                if format.check(&ctx).is_err() && format != VolumeFormat::R32Float {
                    eprintln!("SKIPPED: {name} {format:?}: not on this adapter");
                    continue;
                }
                let volume = if format == VolumeFormat::R8Unorm {
                    &u8_volume
                } else {
                    &u16_volume
                };
                let full = format.encode(volume).unwrap();
                let codes: Vec<u8> = match volume.data() {
                    ScalarData::U8(d) => d.clone(),
                    ScalarData::U16(d) => d.iter().flat_map(|c| c.to_le_bytes()).collect(),
                    _ => unreachable!("the two test volumes"),
                };
                if matches!(format, VolumeFormat::R8Unorm | VolumeFormat::R16Unorm) {
                    assert_eq!(full, codes, "{format:?} holds the codes");
                }
                let slice = 64 * 3 * format.bytes();
                let one = read_back(
                    &ctx,
                    &GpuVolume::upload(&ctx, volume, format, u64::MAX).unwrap(),
                );
                assert_eq!(one, full, "{name} {format:?}: one slab");
                for slab in [1, 3 * slice] {
                    let v = GpuVolume::upload(&ctx, volume, format, slab).unwrap();
                    assert!(
                        read_back(&ctx, &v) == one,
                        "{name} {format:?}: slabs of {slab} bytes"
                    );
                }
            }
        }
    }
}
