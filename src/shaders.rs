//! WGSL sources, assembled by one mechanism: `shaders/common.wgsl` followed by the method's
//! own file. The naga test (`tests/shaders.rs`) validates exactly what this module returns.

/// The shared prelude.
pub const COMMON: &str = include_str!("../shaders/common.wgsl");

/// Every method shader as `(file name, source without the prelude)`.
pub const METHOD_SHADERS: &[(&str, &str)] = &[
    ("fill.wgsl", include_str!("../shaders/fill.wgsl")),
    (
        "axis_aligned.wgsl",
        include_str!("../shaders/axis_aligned.wgsl"),
    ),
    (
        "axis_stack_build.wgsl",
        include_str!("../shaders/axis_stack_build.wgsl"),
    ),
    ("raycast.wgsl", include_str!("../shaders/raycast.wgsl")),
    (
        "view_aligned.wgsl",
        include_str!("../shaders/view_aligned.wgsl"),
    ),
];

/// The full source of a method shader: the prelude, then the file.
pub fn assemble(file: &str) -> Option<String> {
    METHOD_SHADERS
        .iter()
        .find(|(name, _)| *name == file)
        .map(|(_, src)| format!("{COMMON}\n// ---- {file} ----\n{src}"))
}

/// Creates a shader module from an assembled method shader.
pub(crate) fn module(device: &wgpu::Device, file: &'static str) -> wgpu::ShaderModule {
    let src = assemble(file).unwrap_or_else(|| panic!("shader {file} is not in METHOD_SHADERS"));
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(file),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    })
}
