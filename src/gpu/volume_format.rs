//! How a volume is stored on the GPU ([`VolumeFormat`]): the formats, which one holds a volume
//! exactly and filters well enough on a device (measured by the probe), and the encoding of
//! samples into texels and back.

use crate::error::{try_reserve, Error, Result};
use crate::gpu::{FormatProbe, GpuContext};
use crate::scene::volume::{ScalarType, Volume};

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

/// Fails when a forced volume format is one the device cannot filter
/// ([`VolumeFormat::check`]); `None` (auto) always passes.
pub(crate) fn check_volume_format(ctx: &GpuContext, format: Option<VolumeFormat>) -> Result<()> {
    format.map_or(Ok(()), |f| f.check(ctx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::volume::ScalarData;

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
}
