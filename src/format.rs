//! The framebuffer formats a renderer composites into and how, as measurements report them.
//! The names, the choice and the parsing need no GPU; what a device can do with each format
//! (feature `gpu`) is in `gpu` (`TargetFormat::composite_path`, `FormatChoice::resolve`).

use crate::error::{Error, Result};

/// Framebuffer formats a renderer can composite into.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TargetFormat {
    /// 8 bits per channel: what a window shows. Compositing many faint slices loses them.
    Rgba8Unorm,
    /// Half floats: 11-bit mantissa.
    Rgba16Float,
    /// Full floats; blending into it needs `FLOAT32_BLENDABLE` (lavapipe yes, GL no).
    Rgba32Float,
}

impl TargetFormat {
    /// The wgpu format.
    #[cfg(feature = "gpu")]
    pub fn wgpu(self) -> wgpu::TextureFormat {
        match self {
            TargetFormat::Rgba8Unorm => wgpu::TextureFormat::Rgba8Unorm,
            TargetFormat::Rgba16Float => wgpu::TextureFormat::Rgba16Float,
            TargetFormat::Rgba32Float => wgpu::TextureFormat::Rgba32Float,
        }
    }

    /// The name used on the command line (`rgba8unorm`, ...).
    pub fn name(self) -> &'static str {
        match self {
            TargetFormat::Rgba8Unorm => "rgba8unorm",
            TargetFormat::Rgba16Float => "rgba16float",
            TargetFormat::Rgba32Float => "rgba32float",
        }
    }

    /// All formats, narrowest first.
    pub const ALL: [TargetFormat; 3] = [
        TargetFormat::Rgba8Unorm,
        TargetFormat::Rgba16Float,
        TargetFormat::Rgba32Float,
    ];

    #[cfg(feature = "gpu")]
    pub(crate) fn bytes_per_pixel(self) -> u32 {
        match self {
            TargetFormat::Rgba8Unorm => 4,
            TargetFormat::Rgba16Float => 8,
            TargetFormat::Rgba32Float => 16,
        }
    }
}

/// How a slicer's fragments are composited into the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CompositePath {
    /// The blending hardware ("over": One, OneMinusSrcAlpha).
    Hardware,
    /// The fragment shader reads the image so far from one target and writes the composite
    /// into the other (ping-pong), in f32: for formats the device cannot blend.
    Shader,
}

impl CompositePath {
    /// `hardware` or `shader`, as printed in tables.
    pub fn name(self) -> &'static str {
        match self {
            CompositePath::Hardware => "hardware",
            CompositePath::Shader => "shader",
        }
    }
}

/// The framebuffer format a renderer is asked for: a fixed one, or the most precise one the
/// device offers ([`FormatChoice::Auto`], the default everywhere).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum FormatChoice {
    /// The most precise format: `rgba32float` on every device, blended by the hardware where
    /// it has `FLOAT32_BLENDABLE` and composited in the shader where it does not
    /// ([`CompositePath`]). Slicing composites hundreds of slices into each pixel, and every
    /// narrower format rounds each of those steps: with `rgba16float` finer slicing gives a
    /// *worse* image (measured in docs/RESULTS.md).
    #[default]
    Auto,
    /// This format, whatever it costs in accuracy (to measure what it costs).
    Fixed(TargetFormat),
}

impl FormatChoice {
    /// `auto` or the fixed format's name.
    pub fn name(self) -> &'static str {
        match self {
            FormatChoice::Auto => "auto",
            FormatChoice::Fixed(f) => f.name(),
        }
    }
}

impl From<TargetFormat> for FormatChoice {
    fn from(f: TargetFormat) -> Self {
        FormatChoice::Fixed(f)
    }
}

impl std::str::FromStr for FormatChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "auto" {
            return Ok(FormatChoice::Auto);
        }
        s.parse::<TargetFormat>()
            .map(FormatChoice::Fixed)
            .map_err(|_| {
                Error::param(
                    "format",
                    format!(
                        "unknown format {s:?}; use auto, rgba8unorm, rgba16float or rgba32float"
                    ),
                )
            })
    }
}

impl std::str::FromStr for TargetFormat {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        TargetFormat::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "format",
                    format!("unknown format {s:?}; use rgba8unorm, rgba16float or rgba32float"),
                )
            })
    }
}
