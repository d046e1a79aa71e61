// The viewer's display pass (src/viewer/volume_view.rs): the renderer's linear premultiplied
// image over the background, encoded as sRGB into the rgba8unorm texture egui shows. Group 0
// belongs to the common prelude (unused here), as in fill.wgsl.

// The linear background colour, set per pipeline from `viewer::volume_view::BACKGROUND`.
override BG_R: f32 = 0.0;
override BG_G: f32 = 0.0;
override BG_B: f32 = 0.0;

@group(1) @binding(0) var src: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

fn srgb(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let c = textureLoad(src, vec2<i32>(pos.xy), 0);
    let rgb = c.rgb + (1.0 - c.a) * vec3<f32>(BG_R, BG_G, BG_B);
    return vec4<f32>(srgb(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0))), 1.0);
}
