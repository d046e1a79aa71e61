// A full-screen triangle of one constant colour: the GPU smoke test and the fill-rate
// baseline of the benchmark (a trivial shader blended over the whole target).

struct Fill {
    color: vec4<f32>,
}

@group(1) @binding(0) var<uniform> fill: Fill;

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_fill() -> @location(0) vec4<f32> {
    return fill.color;
}
