// Shared WGSL for every volslice renderer. `src/shaders.rs` prepends this file to each
// method's shader; what the naga test validates is exactly what gets compiled.
//
// Bind group 0 is the same for every renderer: the scene uniforms and the transfer function.
// Method-specific resources live in group 1.

// Keep in sync with `gpu::SceneUniforms` in src/gpu/resources.rs.
struct Scene {
    view_proj: mat4x4<f32>,
    inv_view_proj: mat4x4<f32>,
    // xyz: eye position; w: 1 for perspective, 0 for orthographic.
    eye: vec4<f32>,
    // xyz: unit view direction; w: near-plane distance.
    forward: vec4<f32>,
    // xyz: box corner with the smallest coordinates; w: far-plane distance.
    box_min: vec4<f32>,
    // xyz: box corner with the largest coordinates; w: sample distance in world units.
    box_max: vec4<f32>,
    // xyz: voxel spacing; w: opacity unit distance (for reference only, the LUT has extinction).
    spacing: vec4<f32>,
    // xyz: voxel counts; w: number of transfer-function LUT entries.
    dims: vec4<f32>,
    // ambient, diffuse, specular, shininess of the headlight.
    light: vec4<f32>,
    // x: 1 when shading is on; y: gradient length (normalised value per world unit) below
    // which a sample counts as unshaded; z, w: viewport width and height in pixels.
    params: vec4<f32>,
    // Pre-integration (PREINTEGRATED): x entries per axis of preint_table, y its lengths
    // (layers), z and w the shortest and longest; zero when post-classified.
    preint: vec4<f32>,
    // A volume texel t to its normalised value: t * x + y (gpu::VolumeFormat::value_map: the
    // integer formats hold the data's codes, the float formats normalised values).
    value_map: vec4<f32>,
    // Isosurfaces (modes.wgsl): x the number of values in iso, y 1 to write the crossing's
    // distance along the ray instead of its colour; z the number of clipping planes in clip;
    // w a label map's value span (largest minus smallest label; LABELS), else 0.
    mode: vec4<f32>,
    // The isosurface values, normalised as the volume's samples are, ascending.
    iso: array<vec4<f32>, 2>,
    // Clipping planes in the box frame (scene::clip): xyz the unit normal n, w the distance d;
    // each keeps n . p <= d.
    clip: array<vec4<f32>, 6>,
    // The volume's texture coordinates to the overlay's (OVERLAY; Scene::overlay_tex_from_tex).
    overlay: mat4x4<f32>,
    // The overlay (OVERLAY): x its labels' value span (largest minus smallest), y the entries
    // of overlay_lut; z, w unused.
    overlay_params: vec4<f32>,
}

@group(0) @binding(0) var<uniform> scene: Scene;

// The volume is a label map (scene::labels): sampled by the winning label of the 8 voxels
// around each sample (label_winner in modes.wgsl), classified by the nearest table entry
// (tf_lookup).
override LABELS: bool = false;

// A segmentation drawn over the volume (scene::overlay): its label codes (the label minus the
// smallest) and its categorical table (RGB, extinction per world unit, as tf_lut), sampled at
// every sample of the volume by overlay_at (modes.wgsl) and combined by mix_media.
override OVERLAY: bool = false;
@group(0) @binding(3) var overlay_tex: texture_3d<u32>;
@group(0) @binding(4) var overlay_lut: texture_2d<f32>;

// The volume's classified sample s (RGB, extinction) and the overlay's o combined as one medium
// (scene::overlay::mix_media): extinctions add, colours weighted by extinction; s alone
// without an overlay there.
fn mix_media(s: vec4<f32>, o: vec4<f32>) -> vec4<f32> {
    let sigma = s.a + o.a;
    if (!(o.a > 0.0) || !(sigma > 0.0)) {
        return s;
    }
    return vec4<f32>((s.rgb * s.a + o.rgb * o.a) / sigma, sigma);
}

// The part of [t.x, t.y] of the ray o + t d (box frame, world units) that every clipping plane
// keeps (scene::clip::cut_interval): empty (y <= x) where none is.
fn clip_interval(o: vec3<f32>, d: vec3<f32>, t: vec2<f32>) -> vec2<f32> {
    var out = t;
    for (var i = 0u; i < u32(scene.mode.z); i += 1u) {
        let p = scene.clip[i];
        let along = dot(p.xyz, d);
        let at_origin = dot(p.xyz, o);
        if (along == 0.0) {
            if (at_origin > p.w) {
                out.y = out.x;
            }
            continue;
        }
        let tc = (p.w - at_origin) / along;
        if (along > 0.0) {
            out.y = min(out.y, tc);
        } else {
            out.x = max(out.x, tc);
        }
    }
    return out;
}

// The gradient shading sees at p (box frame): within one smallest voxel spacing inside a
// clipping plane, the nearest such plane's normal, longer than the shading threshold (a cut
// through opaque tissue is lit as the flat face it is); elsewhere grad. Twin of
// scene::clip::capped_gradient.
fn capped_gradient(grad: vec3<f32>, p: vec3<f32>) -> vec3<f32> {
    let layer = min(min(scene.spacing.x, scene.spacing.y), scene.spacing.z);
    var best = 3e38;
    var n = vec3<f32>(0.0);
    for (var i = 0u; i < u32(scene.mode.z); i += 1u) {
        let inside = scene.clip[i].w - dot(scene.clip[i].xyz, p);
        if (inside >= 0.0 && inside <= layer && inside < best) {
            best = inside;
            n = scene.clip[i].xyz;
        }
    }
    if (best > 1e38) {
        return grad;
    }
    return n * (length(grad) + 2.0 * scene.params.y + 1.0);
}

// Whether every clipping plane keeps the point p (box frame).
fn clip_keeps(p: vec3<f32>) -> bool {
    for (var i = 0u; i < u32(scene.mode.z); i += 1u) {
        if (dot(scene.clip[i].xyz, p) > scene.clip[i].w) {
            return false;
        }
    }
    return true;
}

// The normalised value of a (filtered) volume texel: the one place every method maps the
// texture's contents to the transfer function's coordinate. Twin of `VolumeFormat::decode`.
fn texel_value(t: f32) -> f32 {
    return t * scene.value_map.x + scene.value_map.y;
}

// Opacity correction (`scene::optics::OpacityCorrection`, resolved): how the length a sample
// stands for is measured. Each method's pipelines set it; the meaning per method is in the
// Rust docs' table.
const CORRECTION_OFF: u32 = 0u;
const CORRECTION_PER_SLICE: u32 = 1u;
const CORRECTION_PER_FRAGMENT: u32 = 2u;
override OPACITY_CORRECTION: u32 = CORRECTION_PER_FRAGMENT;
// Entry i holds linear RGB and extinction per world unit at normalised value i / (n - 1).
// Read with textureLoad and interpolated by hand: Rgba32Float is not filterable everywhere.
@group(0) @binding(1) var tf_lut: texture_2d<f32>;

// Colour (rgb) and extinction (a) at a normalised scalar in [0, 1]; a label map's (LABELS,
// modes.wgsl) at the entry nearest its label, whose plateau in the categorical table holds
// it (scene::labels::LabelTable::transfer_function).
fn tf_lookup(v: f32) -> vec4<f32> {
    let n = scene.dims.w;
    if (LABELS) {
        let i = u32(round(clamp(v, 0.0, 1.0) * (n - 1.0)));
        return textureLoad(tf_lut, vec2<u32>(min(i, u32(n) - 1u), 0u), 0);
    }
    let x = clamp(v, 0.0, 1.0) * (n - 1.0);
    let i0 = min(u32(floor(x)), u32(n) - 1u);
    let i1 = min(i0 + 1u, u32(n) - 1u);
    let f = x - f32(i0);
    let a = textureLoad(tf_lut, vec2<u32>(i0, 0u), 0);
    let b = textureLoad(tf_lut, vec2<u32>(i1, 0u), 0);
    return mix(a, b, f);
}

// Pre-integrated classification (`scene::preintegration`): each slab between two consecutive
// samples is looked up by its front and back value; off, every sample is classified alone.
override PREINTEGRATED: bool = false;
// The table holds more than one slab length (perspective, axis-aligned stacks at an angle):
// compiled in only then, since llvmpipe runs both sides of a branch.
override PREINT_LENGTHS: bool = false;
// Per length (layer) and front (x) and back (y) normalised value i / (n - 1): the slab's colour
// per unit opacity (rgb) and its mean extinction per world unit (a). One texel when unused.
@group(0) @binding(2) var preint_table: texture_2d_array<f32>;

fn preint_bilinear(x: f32, y: f32, layer: i32) -> vec4<f32> {
    let last = u32(scene.preint.x) - 1u;
    let x0 = min(u32(floor(x)), last);
    let y0 = min(u32(floor(y)), last);
    let x1 = min(x0 + 1u, last);
    let y1 = min(y0 + 1u, last);
    let fx = x - f32(x0);
    let fy = y - f32(y0);
    let a = textureLoad(preint_table, vec2<u32>(x0, y0), layer, 0);
    let b = textureLoad(preint_table, vec2<u32>(x1, y0), layer, 0);
    let c = textureLoad(preint_table, vec2<u32>(x0, y1), layer, 0);
    let d = textureLoad(preint_table, vec2<u32>(x1, y1), layer, 0);
    return mix(mix(a, b, fx), mix(c, d, fx), fy);
}

// The slab of length len (world units) from normalised value front to back: colour per unit
// opacity (rgb, unshaded) and opacity (a), the table interpolated bilinearly in the values and
// linearly in the length, the opacity exact for len from the mean extinction. Twin of
// `PreintegrationTable::lookup`.
fn preint_slab(front: f32, back: f32, len: f32) -> vec4<f32> {
    let last = scene.preint.x - 1.0;
    let x = clamp(front, 0.0, 1.0) * last;
    let y = clamp(back, 0.0, 1.0) * last;
    let levels = scene.preint.y;
    var lo = preint_bilinear(x, y, 0);
    if (PREINT_LENGTHS && levels > 1.5) {
        let l = clamp((len - scene.preint.z) / (scene.preint.w - scene.preint.z), 0.0, 1.0)
            * (levels - 1.0);
        let m0 = min(floor(l), levels - 2.0);
        lo = preint_bilinear(x, y, i32(m0));
        let hi = preint_bilinear(x, y, i32(m0) + 1);
        lo = vec4<f32>(mix(lo.rgb, hi.rgb, l - m0), lo.a);
    }
    return vec4<f32>(lo.rgb, opacity_from_extinction(max(lo.a, 0.0), len));
}

// Opacity of a segment of length dt with extinction sigma: -expm1(-sigma dt) in a form that
// keeps tiny contributions (WGSL has no expm1). Twin of `optics::segment_opacity_f32`.
fn opacity_from_extinction(sigma: f32, dt: f32) -> f32 {
    let x = max(sigma * dt, 0.0);
    // sigma = inf and dt = 0 give NaN; no segment means no opacity.
    if (!(x >= 0.0)) {
        return 0.0;
    }
    if (x < 0.125) {
        return x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0))));
    }
    return 1.0 - exp(-x);
}

// Vertex i of the full-screen triangle (clip space, it spans [-1, 3]^2 so that it covers the
// viewport): draw 3 vertices without a vertex buffer.
fn fullscreen_vertex(i: u32) -> vec4<f32> {
    let x = f32((i << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(i & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

// Entry and exit distances of the ray o + t d through the box; empty when t.x > t.y.
// 1/0 is not guaranteed to be inf in WGSL, so a zero direction component becomes a tiny one
// (of positive sign): the slab it spans is then (-huge, huge) or empty, as it should be.
fn ray_box(o: vec3<f32>, d: vec3<f32>, bmin: vec3<f32>, bmax: vec3<f32>) -> vec2<f32> {
    let tiny = vec3<f32>(1e-30);
    let inv = 1.0 / select(d, tiny, abs(d) < tiny);
    let t0 = (bmin - o) * inv;
    let t1 = (bmax - o) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    return vec2<f32>(max(max(lo.x, lo.y), lo.z), min(min(hi.x, hi.y), hi.z));
}

// World position to texture coordinates: the box spans [0, 1] edge to edge, so voxel centres
// sit at (i + 0.5) / n, the texture convention.
fn world_to_tex(p: vec3<f32>) -> vec3<f32> {
    return (p - scene.box_min.xyz) / (scene.box_max.xyz - scene.box_min.xyz);
}

// Blinn-Phong headlight, two-sided. grad is the scalar gradient, to_eye a unit vector. Twin
// of `optics::Light::shade`.
fn shade(c: vec3<f32>, grad: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    if (scene.params.x < 0.5) {
        return c;
    }
    let len = length(grad);
    var ndotl = 1.0;
    if (len > scene.params.y) {
        ndotl = abs(dot(grad, to_eye)) / len;
    }
    let spec = scene.light.z * pow(ndotl, scene.light.w);
    return c * (scene.light.x + scene.light.y * ndotl) + vec3<f32>(spec);
}
