// Shared WGSL for slicers that composite several slices per fragment (`src/gpu/composite.rs`),
// assembled after common.wgsl by `src/shaders.rs`.
//
// A slice pass draws the box's screen footprint once and each fragment composites a run of
// consecutive slices along its pixel's ray in f32 registers. Its result reaches the image
// either through the blending hardware ("over": One, OneMinusSrcAlpha), or, for a format the
// device cannot blend (rgba32float without FLOAT32_BLENDABLE), through the shader: the image
// so far is read from one target and the composite written into the other (ping-pong). Both
// targets are rgba32uint holding f32 bit patterns, which every device can render into.

// Compositing order of the passes: the image so far lies behind each pass (back to front,
// "over") or in front of it (front to back, "under"). Axis-aligned slicing offers both;
// view-aligned slicing draws back to front.
override FRONT_TO_BACK: bool = false;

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

// The fragment programs of a pass. Each slicer's shader defines
// `pass_colour(pix, range) -> vec4<f32>`: the premultiplied composite of the slices
// range.x .. range.y - 1 along the pixel's ray, in the pass's compositing order.

// Blended by the hardware; a pass that adds nothing leaves the pixel alone.
@fragment
fn fs_pass(in: PassVertex) -> @location(0) vec4<f32> {
    let c = pass_colour(in.clip.xy, in.range);
    if (!(c.a > 0.0)) {
        discard;
    }
    return c;
}

// Composited in the shader: the pass over the image so far read from prev_image at the
// fragment's pixel (or under it, front to back), the same arithmetic as the blend states,
// in f32.
@fragment
fn fs_pass_shader(in: PassVertex) -> @location(0) vec4<u32> {
    let c = pass_colour(in.clip.xy, in.range);
    let prev = bitcast<vec4<f32>>(textureLoad(prev_image, vec2<i32>(in.clip.xy), 0));
    if (FRONT_TO_BACK) {
        return bitcast<vec4<u32>>(prev + (1.0 - prev.a) * c);
    }
    return bitcast<vec4<u32>>(c + (1.0 - c.a) * prev);
}
