// Axis-aligned slicing with a stack held in several 2D texture arrays (2 to 4: `stack`,
// `stack1` .. `stack3`): where it has more layers than one array may, or --brick-size asks
// for fewer. Assembled before shaders/axis_aligned.wgsl by `src/shaders.rs` instead of
// shaders/axis_one_array.wgsl, so that one-array stacks bind and pay for none of this.

// The number of arrays.
override PARTS: u32 = 2u;

@group(1) @binding(5) var stack1: texture_2d_array<f32>;
@group(1) @binding(6) var stack2: texture_2d_array<f32>;
@group(1) @binding(7) var stack3: texture_2d_array<f32>;

// Layer i of the stack, bilinear at uv, from the part that holds it (array indices past a
// part's end clamp, and that part's value is not selected).
fn layer_sample(uv: vec2<f32>, i: i32) -> f32 {
    var v = textureSampleLevel(stack, stack_sampler, uv, i, 0.0).r;
    let first1 = i32(slicing.parts.x);
    v = select(v, textureSampleLevel(stack1, stack_sampler, uv, i - first1, 0.0).r, i >= first1);
    if (PARTS > 2u) {
        let first2 = i32(slicing.parts.y);
        v = select(v, textureSampleLevel(stack2, stack_sampler, uv, i - first2, 0.0).r, i >= first2);
    }
    if (PARTS > 3u) {
        let first3 = i32(slicing.parts.z);
        v = select(v, textureSampleLevel(stack3, stack_sampler, uv, i - first3, 0.0).r, i >= first3);
    }
    return v;
}
