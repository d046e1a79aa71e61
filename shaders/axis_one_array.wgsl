// Axis-aligned slicing with each stack in one 2D texture array (the usual case), assembled
// before shaders/axis_aligned.wgsl by `src/shaders.rs`; shaders/axis_split.wgsl is the twin
// for stacks split into several arrays.

// Layer i of the stack, bilinear at uv.
fn layer_sample(uv: vec2<f32>, i: i32) -> f32 {
    return textureSampleLevel(stack, stack_sampler, uv, i, 0.0).r;
}
