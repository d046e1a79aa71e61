//! WGSL sources, assembled by one mechanism: the preludes a method needs
//! (`shaders/common.wgsl` always, `shaders/volume3d.wgsl` for 3D-texture methods), then the
//! method's own file. The naga test (`tests/rendering/shaders.rs`) validates exactly what
//! [`assemble`] returns.

/// The shared prelude of every method: scene uniforms, transfer function, opacity, shading.
pub const COMMON: &str = include_str!("../shaders/common.wgsl");

/// Shared WGSL files that are not shaders on their own, as `(file name, source)`.
pub const PRELUDES: &[(&str, &str)] = &[
    ("common.wgsl", COMMON),
    ("volume3d.wgsl", include_str!("../shaders/volume3d.wgsl")),
    ("composite.wgsl", include_str!("../shaders/composite.wgsl")),
    ("modes.wgsl", include_str!("../shaders/modes.wgsl")),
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
        &["modes.wgsl", "composite.wgsl", "axis_one_array.wgsl"],
    ),
    // The same slicer for stacks split into several arrays.
    (
        "axis_aligned_split.wgsl",
        include_str!("../shaders/axis_aligned.wgsl"),
        &["modes.wgsl", "composite.wgsl", "axis_split.wgsl"],
    ),
    (
        "axis_stack_build.wgsl",
        include_str!("../shaders/axis_stack_build.wgsl"),
        &[],
    ),
    (
        "raycast.wgsl",
        include_str!("../shaders/raycast.wgsl"),
        &["volume3d.wgsl", "modes.wgsl"],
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
        &["volume3d.wgsl", "modes.wgsl", "composite.wgsl"],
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
