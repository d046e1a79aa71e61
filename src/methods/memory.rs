//! What each GPU method holds on the device for a volume, without a device: for `volslice
//! inspect` and for planning.

use crate::error::{Error, Result};
use crate::gpu::{SceneUniforms, VolumeFormat, LUT_SIZE};
use crate::render::Method;

/// The bytes of a memory budget given in MiB (`--cpu-memory-budget`, `--gpu-memory-budget`
/// and their Python keywords): refuses 0 and a count whose bytes do not fit in 64 bits, with
/// an error naming `option`.
pub fn budget_bytes(option: &'static str, mib: u64) -> Result<u64> {
    if mib == 0 {
        return Err(Error::param(option, "0 MiB; use 1 MiB or more"));
    }
    mib.checked_mul(1 << 20).ok_or_else(|| {
        Error::param(
            option,
            format!("{mib} MiB does not fit in 64 bits of bytes"),
        )
    })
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
/// (`tests/rendering/volume_format.rs`).
pub fn estimate_bytes(dims: [u32; 3], format: VolumeFormat, method: Method) -> MemoryEstimate {
    let voxels = dims.iter().map(|&d| u64::from(d)).product::<u64>();
    let texture = voxels * format.bytes();
    let grid = |b: u32| {
        dims.iter()
            .map(|&d| u64::from(d.div_ceil(b)))
            .product::<u64>()
    };
    // The transfer-function table, the two-texel pre-integration table, the scene uniforms and,
    // without an overlay, its one-texel label texture (1 byte) and table (16 bytes)
    // (`SceneBinding::memory_bytes`).
    let scene =
        u64::from(LUT_SIZE) * 16 + 2 * 16 + (1 + 16) + std::mem::size_of::<SceneUniforms>() as u64;
    let e = match method {
        Method::Reference => MemoryEstimate::default(),
        Method::Raycast => MemoryEstimate {
            volume: texture,
            skipping: grid(8),
            tables: scene + std::mem::size_of::<super::raycast::RaycastUniforms>() as u64,
            peak: 0,
        },
        Method::ViewAligned => MemoryEstimate {
            volume: texture,
            skipping: grid(super::skipping::DEFAULT_SLICER_BRICK),
            tables: scene + std::mem::size_of::<super::view_aligned::ViewAlignedUniforms>() as u64,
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

#[cfg(test)]
mod budget_tests {
    use super::budget_bytes;

    #[test]
    fn budgets_are_mib_and_refuse_zero_and_overflow() {
        assert_eq!(budget_bytes("gpu-memory-budget", 512).unwrap(), 512 << 20);
        let zero = budget_bytes("gpu-memory-budget", 0)
            .unwrap_err()
            .to_string();
        assert!(
            zero.contains("gpu-memory-budget") && zero.contains("1 MiB"),
            "{zero}"
        );
        let huge = budget_bytes("cpu-memory-budget", u64::MAX >> 10).unwrap_err();
        assert!(huge.to_string().contains("64 bits"), "{huge}");
    }
}
