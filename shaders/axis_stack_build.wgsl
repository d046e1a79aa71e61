// Builds one axis-aligned stack (a 2D texture array) from the 3D volume texture on the GPU:
// one render pass per array layer, each a full-screen triangle whose fragments copy one voxel
// with textureLoad. Rendering works for every volume format (R32Float, R16Float, R8Unorm are
// all renderable), unlike storage textures (R16Float and R8Unorm have no storage in core
// WebGPU), so this one path serves Vulkan and GL alike. Used by `src/axis_aligned.rs`.

// Keep in sync with `BuildUniforms` in src/axis_aligned.rs.
struct Build {
    // x: the stack axis (0 = x, 1 = y, 2 = z); y, z: the volume axes along the layer's
    // width and height; w: the layer being written.
    axes: vec4<u32>,
}

@group(1) @binding(0) var<uniform> build: Build;
@group(1) @binding(1) var source: texture_3d<f32>;

@vertex
fn vs_build(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

// Component `axis` of the voxel index set to `value`.
// (Indexed, not a select over vec3<u32>: GLSL ES 3.0, WebGL2's, has no mix of uint vectors.)
fn with_component(idx: vec3<u32>, axis: u32, value: u32) -> vec3<u32> {
    var r = idx;
    r[axis] = value;
    return r;
}

@fragment
fn fs_build(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    var idx = vec3<u32>(0u);
    idx = with_component(idx, build.axes.x, build.axes.w);
    idx = with_component(idx, build.axes.y, u32(pos.x));
    idx = with_component(idx, build.axes.z, u32(pos.y));
    return vec4<f32>(textureLoad(source, idx, 0).r, 0.0, 0.0, 1.0);
}
