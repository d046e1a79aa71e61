// Occlusion culling's check (src/gpu/culling.rs), the slicing twin of early ray termination:
// where the image composited so far (front to back) is at least THRESHOLD opaque, the stencil
// is set to 255, which no slice's stencil reference exceeds, so the rasteriser rejects later
// slices' fragments there before their shader runs. What those slices would have added is at
// most 1 - alpha <= 1 - THRESHOLD per channel, the ray caster's bound.

override THRESHOLD: f32 = 0.999;

// The frame image where the hardware blends (rgba32float, or a narrower float format).
@group(1) @binding(0) var image: texture_2d<f32>;
// The image so far where the shader composites: f32 bit patterns (composite.rs' ping-pong).
@group(2) @binding(0) var image_bits: texture_2d<u32>;

@vertex
fn vs_full(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

// Hardware blending: only the stencil is written.
@fragment
fn fs_mark(@builtin(position) pos: vec4<f32>) {
    if (!(textureLoad(image, vec2<i32>(pos.xy), 0).a >= THRESHOLD)) {
        discard;
    }
}

// Shader compositing: the opaque pixel's value is also copied into the image the next pass
// writes, because the passes after it no longer touch it (both ping-pong images then hold it).
@fragment
fn fs_mark_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<u32> {
    let v = textureLoad(image_bits, vec2<i32>(pos.xy), 0);
    if (!(bitcast<f32>(v.a) >= THRESHOLD)) {
        discard;
    }
    return v;
}
