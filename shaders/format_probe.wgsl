// The volume-format probe (gpu::probe): one trilinear sample of a small 3D texture per pixel,
// at the texture coordinates the pixel's texel of `positions` holds, with the renderers'
// sampler (linear, clamp-to-edge), written unchanged (its bits) to an r32uint target: GL
// cannot render to r32float. The host compares each with exact f64 trilinear interpolation of
// the texture's codes.

@group(1) @binding(0) var positions: texture_2d<f32>;
@group(1) @binding(1) var probe: texture_3d<f32>;
@group(1) @binding(2) var probe_sampler: sampler;

@vertex
fn vs_probe(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

@fragment
fn fs_probe(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<u32> {
    let tc = textureLoad(positions, vec2<u32>(pos.xy), 0).xyz;
    let v = textureSampleLevel(probe, probe_sampler, tc, 0.0).r;
    return vec4<u32>(bitcast<u32>(v), 0u, 0u, 1u);
}
