//! Every uniform struct the Rust side writes for a shader to read, with its WGSL twin: what the
//! layout test (`tests/rendering/shaders.rs`) compares with naga's layout of the WGSL struct. Here, at
//! the top of the library, because it names structs of every layer below (the scene's, the
//! bricks', each method's, the sweep's).

/// One uniform struct mirrored between Rust (`#[repr(C)]`) and WGSL: the shader file that
/// declares it, its WGSL name, and the Rust side's size and field offsets, for the layout test
/// (`tests/rendering/shaders.rs`), which compares them with naga's layout of the WGSL struct.
#[doc(hidden)]
#[derive(Clone, Debug)]
pub struct MirroredStruct {
    /// A method shader that declares (or whose preludes declare) the struct.
    pub shader: &'static str,
    /// The WGSL struct's name.
    pub wgsl: &'static str,
    /// `size_of` of the Rust struct.
    pub size: usize,
    /// `(field name, offset_of)` of the Rust struct, in declaration order.
    pub fields: Vec<(&'static str, usize)>,
}

macro_rules! mirrored {
    ($shader:expr, $wgsl:expr, $ty:ty, [$($f:ident),* $(,)?]) => {
        MirroredStruct {
            shader: $shader,
            wgsl: $wgsl,
            size: std::mem::size_of::<$ty>(),
            fields: vec![$((stringify!($f), std::mem::offset_of!($ty, $f))),*],
        }
    };
}

/// Every uniform struct the Rust side writes for a shader to read.
#[doc(hidden)]
pub fn mirrored_structs() -> Vec<MirroredStruct> {
    #[allow(unused_mut, reason = "the measure feature adds one")]
    let mut out = vec![
        mirrored!(
            "raycast.wgsl",
            "Scene",
            crate::gpu::SceneUniforms,
            [
                view_proj,
                inv_view_proj,
                eye,
                forward,
                box_min,
                box_max,
                spacing,
                dims,
                light,
                params,
                preint,
                value_map,
                mode,
                iso,
                clip,
                overlay,
                overlay_params
            ]
        ),
        mirrored!(
            "raycast.wgsl",
            "Raycast",
            crate::methods::raycast::RaycastUniforms,
            [opts, bricks]
        ),
        mirrored!(
            "raycast.wgsl",
            "VolumeBrick",
            crate::gpu::bricks::BrickUniforms,
            [core_lo, core_hi, origin, inv_texels]
        ),
        mirrored!(
            "view_aligned.wgsl",
            "VolumeAtlas",
            crate::gpu::bricks::AtlasUniforms,
            [core, last, inv_atlas]
        ),
        mirrored!(
            "view_aligned.wgsl",
            "ViewAligned",
            crate::methods::view_aligned::ViewAlignedUniforms,
            [params, ray0, ray_dx, ray_dy, inv_size, dir_tex, inv_dir, passes]
        ),
        mirrored!(
            "axis_aligned.wgsl",
            "Slicing",
            crate::methods::axis_aligned::SlicingUniforms,
            [axes, params, ray0, ray_dx, ray_dy, passes, parts, part_lo, part_hi, inv_dir]
        ),
        mirrored!(
            "axis_stack_build.wgsl",
            "Build",
            crate::methods::axis_aligned::BuildUniforms,
            [axes]
        ),
    ];
    #[cfg(feature = "measure")]
    out.push(mirrored!(
        "fill.wgsl",
        "Fill",
        crate::measure::sweep::FillUniforms,
        [color]
    ));
    out
}
