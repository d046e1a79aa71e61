// A full-screen triangle of one constant colour: the GPU smoke test and the fill-rate
// baseline of the benchmark (a trivial shader blended over the whole target).

struct Fill {
    color: vec4<f32>,
}

@group(1) @binding(0) var<uniform> fill: Fill;

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

@fragment
fn fs_fill() -> @location(0) vec4<f32> {
    return fill.color;
}
