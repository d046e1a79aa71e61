// The fragment-cost ladder of `examples/fragment_cost.rs`: full-screen triangles, one per
// slice, each fragment doing one more piece of a slicer's work than the one before. It shows
// where the time of a slice fragment goes on a given device (on llvmpipe every texture fetch
// and every transcendental runs in software). Its resources live in group 1 (group 0 is the
// common prelude's, unused here), like fill.wgsl's.

struct Ladder {
    // x: slices drawn; y: LUT entries; z, w: unused.
    params: vec4<f32>,
}

@group(1) @binding(0) var<uniform> ladder: Ladder;
@group(1) @binding(1) var vol: texture_3d<f32>;
@group(1) @binding(2) var vol_linear: sampler;
@group(1) @binding(3) var vol_nearest: sampler;
@group(1) @binding(4) var lut: texture_2d<f32>;
@group(1) @binding(5) var lut_filtered: texture_2d<f32>;
@group(1) @binding(6) var stack: texture_2d_array<f32>;
@group(1) @binding(7) var classified: texture_3d<f32>;
@group(1) @binding(8) var<storage, read> lut_buffer: array<vec4<f32>>;

struct Varyings {
    @builtin(position) clip: vec4<f32>,
    @location(0) tc: vec3<f32>,
}

@vertex
fn vs_slice(@builtin(vertex_index) i: u32, @builtin(instance_index) k: u32) -> Varyings {
    var out: Varyings;
    out.clip = fullscreen_vertex(i);
    let x = out.clip.x;
    let y = out.clip.y;
    // The full-screen triangle spans [-1, 3]^2 in clip space: texture coordinates 0..1 over
    // the viewport, the slice's depth from its index.
    out.tc = vec3<f32>(0.5 * x + 0.5, 0.5 - 0.5 * y, (f32(k) + 0.5) / ladder.params.x);
    return out;
}

const FAINT: f32 = 2e-3;

@fragment
fn fs_constant(in: Varyings) -> @location(0) vec4<f32> {
    return vec4<f32>(vec3<f32>(0.5 * FAINT), FAINT);
}

@fragment
fn fs_varying(in: Varyings) -> @location(0) vec4<f32> {
    return vec4<f32>(in.tc * FAINT, FAINT);
}

@fragment
fn fs_nearest3d(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_nearest, in.tc, 0.0).r;
    return vec4<f32>(vec3<f32>(v * FAINT), FAINT);
}

@fragment
fn fs_linear3d(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    return vec4<f32>(vec3<f32>(v * FAINT), FAINT);
}

// common.wgsl's tf_lookup on the ladder's own table (group 1): the same instructions, so the
// rung costs what the renderers' lookup costs.
fn lut_manual(v: f32) -> vec4<f32> {
    let n = ladder.params.y;
    let x = clamp(v, 0.0, 1.0) * (n - 1.0);
    let i0 = min(u32(floor(x)), u32(n) - 1u);
    let i1 = min(i0 + 1u, u32(n) - 1u);
    let f = x - f32(i0);
    return mix(textureLoad(lut, vec2<u32>(i0, 0u), 0), textureLoad(lut, vec2<u32>(i1, 0u), 0), f);
}

@fragment
fn fs_linear3d_lut(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    let c = lut_manual(v);
    return vec4<f32>(c.rgb * FAINT, c.a * FAINT);
}

@fragment
fn fs_linear3d_lut_filtered(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    let n = ladder.params.y;
    let c = textureSampleLevel(lut_filtered, vol_linear, vec2<f32>((v * (n - 1.0) + 0.5) / n, 0.5), 0.0);
    return vec4<f32>(c.rgb * FAINT, c.a * FAINT);
}

@fragment
fn fs_linear3d_lut_exp(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    let c = lut_manual(v);
    let a = 1.0 - exp(-c.a * FAINT);
    return vec4<f32>(c.rgb * a, a);
}

@fragment
fn fs_stack1(in: Varyings) -> @location(0) vec4<f32> {
    let layers = f32(textureNumLayers(stack));
    let l = u32(min(in.tc.z * layers, layers - 1.0));
    let v = textureSampleLevel(stack, vol_linear, in.tc.xy, l, 0.0).r;
    return vec4<f32>(vec3<f32>(v * FAINT), FAINT);
}

fn stack_two(tc: vec3<f32>) -> f32 {
    let layers = f32(textureNumLayers(stack));
    let z = clamp(tc.z * layers - 0.5, 0.0, layers - 1.0);
    let l0 = u32(floor(z));
    let l1 = min(l0 + 1u, u32(layers) - 1u);
    let a = textureSampleLevel(stack, vol_linear, tc.xy, l0, 0.0).r;
    let b = textureSampleLevel(stack, vol_linear, tc.xy, l1, 0.0).r;
    return mix(a, b, z - f32(l0));
}

@fragment
fn fs_stack2(in: Varyings) -> @location(0) vec4<f32> {
    let v = stack_two(in.tc);
    return vec4<f32>(vec3<f32>(v * FAINT), FAINT);
}

@fragment
fn fs_stack1_lut_exp(in: Varyings) -> @location(0) vec4<f32> {
    let layers = f32(textureNumLayers(stack));
    let l = u32(min(in.tc.z * layers, layers - 1.0));
    let c = lut_manual(textureSampleLevel(stack, vol_linear, in.tc.xy, l, 0.0).r);
    let a = 1.0 - exp(-c.a * FAINT);
    return vec4<f32>(c.rgb * a, a);
}

@fragment
fn fs_stack2_lut_exp(in: Varyings) -> @location(0) vec4<f32> {
    let c = lut_manual(stack_two(in.tc));
    let a = 1.0 - exp(-c.a * FAINT);
    return vec4<f32>(c.rgb * a, a);
}

@fragment
fn fs_classified3d(in: Varyings) -> @location(0) vec4<f32> {
    return textureSampleLevel(classified, vol_linear, in.tc, 0.0);
}

@fragment
fn fs_linear3d_lut_buffer(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    let n = ladder.params.y;
    let x = clamp(v, 0.0, 1.0) * (n - 1.0);
    let i0 = min(u32(x), u32(n) - 2u);
    let f = x - f32(i0);
    let c = mix(lut_buffer[i0], lut_buffer[i0 + 1u], f);
    return vec4<f32>(c.rgb * FAINT, c.a * FAINT);
}

@fragment
fn fs_linear3d_lut_one(in: Varyings) -> @location(0) vec4<f32> {
    let v = textureSampleLevel(vol, vol_linear, in.tc, 0.0).r;
    let n = ladder.params.y;
    let c = textureLoad(lut, vec2<u32>(u32(clamp(v, 0.0, 1.0) * (n - 1.0) + 0.5), 0u), 0);
    return vec4<f32>(c.rgb * FAINT, c.a * FAINT);
}
