// From a linear premultiplied image to a view (src/gpu/present.rs): a copy into a view of any
// format (how a slicer's frame, composited in its own format, reaches the caller's view), and
// the display pass (over a background, sRGB-encoded, what a window or a PNG shows). Group 0
// belongs to the common prelude (unused here); group 2 holds the source image, either f32 bit
// patterns in rgba32uint (binding 0: the images of shader compositing, or rgba32float where
// the device cannot render it) or a float texture (binding 1). textureLoad only, so every
// float format works, rgba32float included.

// The display pass's linear background colour, set per pipeline.
override BG_R: f32 = 0.0;
override BG_G: f32 = 0.0;
override BG_B: f32 = 0.0;
// Encode sRGB in the shader (a unorm view); an sRGB view format encodes in hardware instead.
override SRGB_ENCODE: bool = true;

@group(2) @binding(0) var source_bits: texture_2d<u32>;
@group(2) @binding(1) var source_float: texture_2d<f32>;

@vertex
fn vs_present(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

fn load_bits(pos: vec4<f32>) -> vec4<f32> {
    return bitcast<vec4<f32>>(textureLoad(source_bits, vec2<i32>(pos.xy), 0));
}

fn load_float(pos: vec4<f32>) -> vec4<f32> {
    return textureLoad(source_float, vec2<i32>(pos.xy), 0);
}

// Copies. The `_bits` entry points write into rgba32uint views (f32 bit patterns).
@fragment
fn fs_copy_from_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return load_bits(pos);
}

@fragment
fn fs_copy_from_bits_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<u32> {
    return textureLoad(source_bits, vec2<i32>(pos.xy), 0);
}

@fragment
fn fs_copy_from_float(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return load_float(pos);
}

@fragment
fn fs_copy_from_float_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<u32> {
    return bitcast<vec4<u32>>(load_float(pos));
}

fn srgb(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

// Premultiplied colour over the opaque background, clamped to the display range.
fn display(c: vec4<f32>) -> vec4<f32> {
    let rgb = clamp(c.rgb + (1.0 - c.a) * vec3<f32>(BG_R, BG_G, BG_B), vec3<f32>(0.0), vec3<f32>(1.0));
    if (SRGB_ENCODE) {
        return vec4<f32>(srgb(rgb), 1.0);
    }
    return vec4<f32>(rgb, 1.0);
}

@fragment
fn fs_display_from_bits(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return display(load_bits(pos));
}

@fragment
fn fs_display_from_float(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return display(load_float(pos));
}
