//! WGSL sources, assembled by one mechanism: the preludes a method needs
//! (`shaders/common.wgsl` always, `shaders/volume3d.wgsl` for 3D-texture methods), then the
//! method's own file. The naga test (`tests/shaders.rs`) validates exactly what
//! [`assemble`] returns.

/// The shared prelude of every method: scene uniforms, transfer function, opacity, shading.
pub const COMMON: &str = include_str!("../shaders/common.wgsl");

/// Shared WGSL files that are not shaders on their own, as `(file name, source)`.
pub const PRELUDES: &[(&str, &str)] = &[
    ("common.wgsl", COMMON),
    ("volume3d.wgsl", include_str!("../shaders/volume3d.wgsl")),
    ("composite.wgsl", include_str!("../shaders/composite.wgsl")),
    (
        "axis_one_array.wgsl",
        include_str!("../shaders/axis_one_array.wgsl"),
    ),
    (
        "axis_split.wgsl",
        include_str!("../shaders/axis_split.wgsl"),
    ),
];

/// Every method shader as `(file name, source, preludes after common.wgsl)`.
pub const METHOD_SHADERS: &[(&str, &str, &[&str])] = &[
    ("fill.wgsl", include_str!("../shaders/fill.wgsl"), &[]),
    (
        "format_probe.wgsl",
        include_str!("../shaders/format_probe.wgsl"),
        &[],
    ),
    (
        "fragment_cost.wgsl",
        include_str!("../shaders/fragment_cost.wgsl"),
        &[],
    ),
    (
        "axis_aligned.wgsl",
        include_str!("../shaders/axis_aligned.wgsl"),
        &["composite.wgsl", "axis_one_array.wgsl"],
    ),
    // The same slicer for stacks split into several arrays.
    (
        "axis_aligned_split.wgsl",
        include_str!("../shaders/axis_aligned.wgsl"),
        &["composite.wgsl", "axis_split.wgsl"],
    ),
    (
        "axis_stack_build.wgsl",
        include_str!("../shaders/axis_stack_build.wgsl"),
        &[],
    ),
    (
        "raycast.wgsl",
        include_str!("../shaders/raycast.wgsl"),
        &["volume3d.wgsl"],
    ),
    (
        "occlusion.wgsl",
        include_str!("../shaders/occlusion.wgsl"),
        &[],
    ),
    ("present.wgsl", include_str!("../shaders/present.wgsl"), &[]),
    (
        "view_aligned.wgsl",
        include_str!("../shaders/view_aligned.wgsl"),
        &["volume3d.wgsl", "composite.wgsl"],
    ),
];

/// The full source of a method shader: `common.wgsl`, its other preludes, then the file.
pub fn assemble(file: &str) -> Option<String> {
    let (_, src, preludes) = METHOD_SHADERS.iter().find(|(name, _, _)| *name == file)?;
    let mut out = format!("{COMMON}\n");
    for p in *preludes {
        let (_, text) = PRELUDES.iter().find(|(name, _)| name == p)?;
        out += &format!("// ---- {p} ----\n{text}\n");
    }
    out += &format!("// ---- {file} ----\n{src}");
    Some(out)
}

/// Creates a shader module from an assembled method shader.
pub(crate) fn module(device: &wgpu::Device, file: &'static str) -> wgpu::ShaderModule {
    // The names are compile-time constants of this crate; a miss is a bug here, caught by the
    // naga test, not something a user can cause.
    let src = assemble(file).unwrap_or_else(|| panic!("shader {file} is not in METHOD_SHADERS"));
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(file),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    })
}

/// One uniform struct mirrored between Rust (`#[repr(C)]`) and WGSL: the shader file that
/// declares it, its WGSL name, and the Rust side's size and field offsets, for the layout test
/// (`tests/shaders.rs`), which compares them with naga's layout of the WGSL struct.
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
                value_map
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
