//! The error bounds that more than one test (or more than one backend) uses, by method, target
//! format and what is compared, each with where it comes from. A bound that only one check
//! uses stays next to that check, with its reason.
//!
//! Measured on this project's machines (2026-12): Vulkan is Mesa's lavapipe, GL is llvmpipe
//! through EGL; both on the CPU. "rgba32float" on GL is composited in the shader (the device
//! blends no float32), the other formats by the blending hardware.

use volslice::gpu::{GpuContext, TargetFormat};
use volslice::Method;

/// A bound on an error and why it is that number.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bound {
    /// The largest error allowed.
    pub(crate) max: f64,
    /// Where the number comes from (shown when a check fails).
    pub(crate) reason: &'static str,
}

impl Bound {
    /// Asserts that `error` is within the bound (a NaN is not); the failure names `what`, the
    /// error, the bound and its reason.
    #[track_caller]
    pub(crate) fn check(&self, what: impl std::fmt::Display, error: f64) {
        assert!(
            error <= self.max,
            "{what}: error {error:.3e} > bound {:.1e} ({})",
            self.max,
            self.reason
        );
    }
}

/// What is compared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Metric {
    /// Largest absolute channel difference against the f64 reference at the same sample
    /// distance, on the small phantom scenes of the tests (32^3, views off every axis).
    AgainstReference,
    /// The same, looking straight down the axis of the axis-aligned stack, with the slice
    /// spacing equal to the reference's step (every slice sample is a reference sample).
    AlongStackAxis {
        /// With the headlight.
        shaded: bool,
    },
    /// Largest absolute difference between back-to-front and front-to-back compositing of
    /// the same slices.
    CompositingOrder,
    /// What blending `slices` slices into the target adds along one ray.
    Blending {
        /// Slices along the ray.
        slices: f64,
    },
    /// One channel's rounding in the target: two images of the same scene rendered
    /// separately (with optimisations that must not change it) may differ by this much.
    Rounding,
}

/// The target format tests compare in where the blending hardware must composite:
/// rgba32float where the device blends it (Vulkan), else rgba16float (GL, whose wgpu backend
/// blends no float32).
pub(crate) fn comparison_format(ctx: &GpuContext) -> TargetFormat {
    if TargetFormat::Rgba32Float.blendable(ctx) {
        TargetFormat::Rgba32Float
    } else {
        TargetFormat::Rgba16Float
    }
}

/// The bound for `method` rendering into `format`, on `metric`; panics for a combination no
/// test has a bound for.
pub(crate) fn tolerance(method: Method, format: TargetFormat, metric: Metric) -> Bound {
    use Metric::*;
    use TargetFormat::{Rgba16Float as F16, Rgba32Float as F32};
    let bound = |max, reason| Bound { max, reason };
    match (method, format, metric) {
        (_, F32, Blending { .. }) => bound(
            1e-5,
            "each blend rounds to f32 (2^-25 per channel), below the shader's f32 arithmetic and \
             the LUT interpolation: a measured floor instead (constant box: max 2.7e-6 on Vulkan \
             rgba32float; 1e-5 leaves 4x)",
        ),
        (_, _, Blending { slices }) => bound(
            slices * 2f64.powi(-12),
            "each blend rounds every channel (< 1) to half an ulp, 2^-12 for f16; earlier errors \
             are only scaled by (1 - a) <= 1, so they add up at most linearly over the slices",
        ),
        (Method::Raycast, F32, AgainstReference) => bound(
            2e-3,
            "the ray caster's accuracy requirement with an r32float volume; measured at most \
             1.2e-5 on lavapipe over every scene (f32 rounding of ray setup and filtering)",
        ),
        (Method::Raycast, F16, AgainstReference) => bound(
            4e-3,
            "rgba16float rounds a channel in [0.5, 1) to 2^-12 = 2.4e-4, and an R16Float volume \
             (11-bit mantissa; GL filters no r32float, and llvmpipe filters R8Unorm with 8-bit \
             weights, 1-2e-2 off) moves steep transfer functions (Marschner-Lobb's tent: \
             1.9e-3); measured at most 1.9e-3 on llvmpipe GL",
        ),
        (Method::Raycast, F32, Rounding) => bound(1e-6, "f32 rounding of one channel"),
        (Method::Raycast, F16, Rounding) => bound(
            5e-4,
            "half of the rgba16float step just below 2 (colours reach 1.2 with shading)",
        ),
        (Method::AxisAligned, F32, AgainstReference) => bound(
            5e-3,
            "measured max 2.2e-3 (mean 4.5e-5) on lavapipe at 30/20 degrees: slices sample each \
             ray where it crosses the planes, 1/cos(theta) steps apart, not at the reference's \
             midpoints (two O(h^2) midpoint rules on different lattices), plus partial segments \
             at the box's side faces; about 2.5x the measurement",
        ),
        (Method::AxisAligned, F16, AgainstReference) => bound(
            1e-2,
            "measured max 4.2e-3 (mean 2.5e-4) on llvmpipe GL rgba16float at 30/20 degrees (the \
             oblique lattice as for rgba32float, plus half-float blending); about 2.5x",
        ),
        (Method::AxisAligned, F32, AlongStackAxis { shaded }) => {
            if shaded {
                bound(
                    1e-4,
                    "measured max 2.2e-5 on lavapipe (R32Float stack): shading adds the \
                     gradient's cancellation and the specular power 20 to f32 rounding; ~5x",
                )
            } else {
                bound(
                    1e-5,
                    "measured max 1.9e-6 on lavapipe (R32Float stack, filtered in f32): only \
                     rounding is left; ~5x",
                )
            }
        }
        (Method::AxisAligned, F16, AlongStackAxis { shaded }) => {
            if shaded {
                bound(
                    1.5e-2,
                    "measured max 8.7e-3 on llvmpipe GL (R16Float stack): the gradient's \
                     difference of half floats amplified by the specular term; ~2x",
                )
            } else {
                bound(
                    6e-3,
                    "measured max 3.1e-3 on llvmpipe GL (R16Float stack): half-float values \
                     (5e-4 relative) and 64 blends rounded to half floats; ~2x",
                )
            }
        }
        (Method::AxisAligned, F32, CompositingOrder) => bound(
            1e-5,
            "the same recurrences in another order: measured max 7.2e-7 on lavapipe (f32 \
             rounding of 64 blends)",
        ),
        (Method::AxisAligned, F16, CompositingOrder) => bound(
            1e-2,
            "measured max 4.9e-3 on llvmpipe GL, 5 half-float ulps near 1 (each of the 64 \
             blends rounds to 11 bits, in another order)",
        ),
        _ => panic!("no tolerance for {method:?} into {format:?} on {metric:?}"),
    }
}
