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
// "over") or in front of it (front to back, "under"). Both slicers composite front to back
// when they cull (early termination, their default) and back to front otherwise.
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

// ---- Boxes: skipping and culling (src/gpu/culling.rs, src/methods/skipping.rs) ----
//
// With empty-space skipping or occlusion culling on, a slicer draws each unit (one slice, or
// one pass of several) as the back faces of boxes, one instance each (`BoxInstance`), and a
// stencil test lets each pixel through once per unit. The fragment programs below never
// discard (a fragment that adds nothing returns zero, which "over" and "under" leave the
// pixel unchanged by exactly), so the stencil test runs before them.

// Early termination inside a pass, front to back: a fragment stops compositing its run once
// its alpha reaches this (> 1: never); the occlusion check stops the later passes.
override TERMINATION: f32 = 2.0;

// xyz: the box's smallest corner, w: its unit; xyz: the largest corner.
struct BoxIn {
    @location(0) lo: vec4<f32>,
    @location(1) hi: vec4<f32>,
}

// Vertex i % 36 of the box's 12 triangles, counter-clockwise seen from outside: face
// (i % 36) / 6 is the min (even) or max (odd) face along axis (i % 36) / 12. A unit u's draw
// spans vertices 36 u .. 36 u + 36, so i / 36 is its unit.
fn box_corner(vertex: u32, lo: vec3<f32>, hi: vec3<f32>) -> vec3<f32> {
    let i = vertex % 36u;
    let face = i / 6u;
    let axis = face / 2u;
    let max_side = face % 2u == 1u;
    let j = i % 6u;
    var uv = vec2<f32>(f32(j == 1u || j == 2u || j == 4u), f32(j == 2u || j == 4u || j == 5u));
    if (!max_side) {
        uv = uv.yx;
    }
    let b = (axis + 1u) % 3u;
    let c = (axis + 2u) % 3u;
    var p = select(lo, hi, max_side);
    p[b] = mix(lo[b], hi[b], uv.x);
    p[c] = mix(lo[c], hi[c], uv.y);
    return p;
}

// Clip position of a box corner p for a pass of several slices: depth fixed mid-range, so
// that only the eye plane (w = 0) clips. The fragment finds its own samples along its pixel's
// ray and skips those before the near plane, so clipping at the near plane would only risk
// rounding away a pixel whose ray meets the slices right behind it.
fn pass_box_clip(p: vec3<f32>) -> vec4<f32> {
    let c = scene.view_proj * vec4<f32>(p, 1.0);
    return vec4<f32>(c.xy, 0.5 * c.w, c.w);
}

// Blended by the hardware in stencil mode: no discard.
@fragment
fn fs_pass_stencil(in: PassVertex) -> @location(0) vec4<f32> {
    return pass_colour(in.clip.xy, in.range);
}
