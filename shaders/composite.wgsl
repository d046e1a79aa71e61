// Shared WGSL for slicers that composite several slices per fragment (`src/gpu/composite.rs`),
// assembled after common.wgsl by `src/shaders.rs`.
//
// A slice pass draws the box's screen footprint once and each fragment composites a run of
// consecutive slices along its pixel's ray in f32 registers. Its result reaches the image
// either through the blending hardware ("over": One, OneMinusSrcAlpha), or, for a format the
// device cannot blend (rgba32float without FLOAT32_BLENDABLE), through the shader: the image
// so far is read from one target and the composite written into the other (ping-pong). Both
// targets are rgba32uint holding f32 bit patterns, which every device can render into.

// The image so far (shader compositing only), as f32 bit patterns.
@group(2) @binding(0) var prev_image: texture_2d<u32>;

// Vertex of the footprint polygon (NDC, built on the CPU by gpu::composite::footprint) for
// pass `instance`, whose first slice is `first + instance * per_pass` and which ends at `end`.
struct PassVertex {
    @builtin(position) clip: vec4<f32>,
    // x: first slice of the pass, y: one past its last.
    @location(0) @interpolate(flat) range: vec2<f32>,
}

fn pass_vertex(ndc: vec2<f32>, instance: u32, first: f32, per_pass: f32, end: f32) -> PassVertex {
    var out: PassVertex;
    out.clip = vec4<f32>(ndc, 0.0, 1.0);
    let lo = first + f32(instance) * per_pass;
    out.range = vec2<f32>(lo, min(lo + per_pass, end));
    return out;
}

// "over": the pass's composite `front` (premultiplied) over the image so far, read from
// prev_image at the fragment's pixel; the same arithmetic as the blend state, in f32.
fn over_prev(pix: vec2<f32>, front: vec4<f32>) -> vec4<u32> {
    let prev = bitcast<vec4<f32>>(textureLoad(prev_image, vec2<i32>(pix), 0));
    return bitcast<vec4<u32>>(front + (1.0 - front.a) * prev);
}

// Resolve: the f32 image in prev_image into a target of any format.
@vertex
fn vs_resolve(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

@fragment
fn fs_resolve(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return bitcast<vec4<f32>>(textureLoad(prev_image, vec2<i32>(pos.xy), 0));
}

@fragment
fn fs_resolve_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<u32> {
    return textureLoad(prev_image, vec2<i32>(pos.xy), 0);
}
