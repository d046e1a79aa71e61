// Axis-aligned slicing (the lecture's first object-order method): one stack of 2D textures per
// principal axis; the stack most nearly facing the viewer is drawn as quads spanning the box,
// blended back to front (or front to back). Each slice sits between two layers and mixes their
// bilinear samples by its fractional position (the two-slice, "multi-texture" trilinear
// interpolation). Used by `src/axis_aligned.rs`.

// Keep in sync with `SlicingUniforms` in src/axis_aligned.rs.
// Code compiled in or out per pipeline: llvmpipe executes both sides of a branch under a
// mask, even a uniform one, so work a frame does not need must not be in its shader.
// SHADING: the gradient and the headlight. TWO_LAYERS: the two-slice blend; off when every
// slice of the pass sits on a layer (the blend's weight is then exactly 0).
// OPACITY_CORRECTION (common.wgsl) per fragment: corrected by each fragment's own ray;
// otherwise the slice's segment length arrives already corrected (per slice) or uncorrected.
// PERSPECTIVE: the projection's rays in the several-slices-per-fragment passes (vs_pass;
// their compositing order FRONT_TO_BACK is composite.wgsl's).
override SHADING: bool = true;
override TWO_LAYERS: bool = true;
override PERSPECTIVE: bool = false;

struct Slicing {
    // x: the stack axis (0 = x, 1 = y, 2 = z); y, z: the volume axes along a layer's width
    // and height; w: the number of layers.
    axes: vec4<u32>,
    // y: the box diagonal, the longest segment a ray can have (the per-slice correction is in
    // the slice list, the per-fragment one is OPACITY_CORRECTION). The cut: x the axis
    // coordinate of the face the slices are cut from, z the step between slices along the
    // axis (signed: the direction they are cut in), w the axis extent in steps (the last
    // step may be shorter), so that slice j of the cut lies at slice_x(j) and stands for the
    // axis interval between cut_bound(j) and cut_bound(j + 1).
    params: vec4<f32>,
    // Passes of several slices: the pixel's ray as an affine function of its framebuffer
    // position, ray0 + px ray_dx + py ray_dy: its origin on the near plane (orthographic) or
    // its unnormalised direction (perspective), in world units, from the terms of
    // CameraFrame::ray (`ViewAlignedUniforms::new` computes them the same way).
    ray0: vec4<f32>,
    ray_dx: vec4<f32>,
    ray_dy: vec4<f32>,
    // x: the number of slices of the cut (those a part draws are fewer); y: slices per pass;
    // z: the number of slices in the list.
    passes: vec4<f32>,
    // xyz: the first layer of parts 1, 2, 3 of a split stack (1e9 past the last part; see
    // axis_split.wgsl); w unused.
    parts: vec4<f32>,
    // The part of the volume this frame draws (Scene::with_part, sort-last), in the volume's
    // texture coordinates along x, y, z: a sample belongs to it where part_lo <= tc <
    // part_hi; +-1e30 at the volume's own faces (everything without a part). w unused.
    part_lo: vec4<f32>,
    part_hi: vec4<f32>,
    // Orthographic: xyz the reciprocal of the view direction (a zero component replaced by
    // 1e-30 first, as ray_box does), for end_share's box interval; unused under perspective.
    inv_dir: vec4<f32>,
}

@group(1) @binding(0) var<uniform> slicing: Slicing;
@group(1) @binding(1) var stack: texture_2d_array<f32>;
@group(1) @binding(2) var stack_sampler: sampler;
// The slice list in drawing order, 256 slices a row: what vs_slice gets as instance data.
@group(1) @binding(4) var slice_list: texture_2d<f32>;

struct SliceIn {
    // x: world coordinate along the stack axis; y: continuous layer coordinate (integer =
    // layer centre); z: segment length the slice stands for (along the axis, or already
    // divided by the per-slice cosine).
    @location(0) slice: vec4<f32>,
}

// A slice's fragment: where it samples comes from its pixel's ray and the slice's plane
// (fragment_hit), not from interpolated coordinates.
struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) layer: f32,
    @location(1) @interpolate(flat) segment: f32,
    @location(2) @interpolate(flat) index: f32,
    // The slice's coordinate along the stack axis.
    @location(3) @interpolate(flat) plane: f32,
    // The slice's map (slice_map), each vector with its w component in .w: the slice point's
    // (u, v, t) at pixel centre pix is (k + pix.x kx + pix.y ky).xyz divided by the same's .w.
    // Three vectors, not four (fewer varyings to set up per quad).
    @location(4) @interpolate(flat) k: vec4<f32>,
    @location(5) @interpolate(flat) kx: vec4<f32>,
    @location(6) @interpolate(flat) ky: vec4<f32>,
    // The slice's slab and neighbours along its rays (slice_ends), for its end pieces.
    @location(7) @interpolate(flat) ends: vec4<f32>,
}

// Where a pixel's ray meets a slice, as a map of the pixel centre: (u, v, t) (slice_point's uv,
// and a t of the same sign as its) = (k + x kx + y ky) / (w0 + x wx + y wy), affine under
// orthographic projection (w = (1, 0, 0)), projective under perspective. Computed once per
// vertex, it leaves a fragment a few multiply-adds (and one division under perspective) where
// intersecting its ray costs a normalisation and three divisions.
struct SliceMap {
    k: vec3<f32>,
    kx: vec3<f32>,
    ky: vec3<f32>,
    w: vec3<f32>,
}

fn slice_map(plane: f32) -> SliceMap {
    let a = slicing.axes.x;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    let lo = scene.box_min.xyz;
    let ext = scene.box_max.xyz - lo;
    let r0 = slicing.ray0.xyz;
    let dx = slicing.ray_dx.xyz;
    let dy = slicing.ray_dy.xyz;
    var m: SliceMap;
    if (PERSPECTIVE) {
        // The pixel's ray is eye + s r with r = r0 + x dx + y dy, meeting the plane at
        // s = (plane - eye[a]) / r[a]: uv = ((eye - lo) r[a] + (plane - eye[a]) r)[u, v] / ext
        // over r[a], and the distance past the near plane, (plane - eye[a]) (r . forward) -
        // near r[a], over r[a] too. A ray parallel to the slices divides by zero: infinities and
        // NaN, which in_slice refuses.
        let e = scene.eye.xyz;
        let f = scene.forward.xyz;
        let near = scene.forward.w;
        let c = plane - e[a];
        m.k = vec3<f32>((e[u] - lo[u]) * r0[a] + c * r0[u], (e[v] - lo[v]) * r0[a] + c * r0[v], c * dot(r0, f) - near * r0[a]) / vec3<f32>(ext[u], ext[v], 1.0);
        m.kx = vec3<f32>((e[u] - lo[u]) * dx[a] + c * dx[u], (e[v] - lo[v]) * dx[a] + c * dx[v], c * dot(dx, f) - near * dx[a]) / vec3<f32>(ext[u], ext[v], 1.0);
        m.ky = vec3<f32>((e[u] - lo[u]) * dy[a] + c * dy[u], (e[v] - lo[v]) * dy[a] + c * dy[v], c * dot(dy, f) - near * dy[a]) / vec3<f32>(ext[u], ext[v], 1.0);
        m.w = vec3<f32>(r0[a], dx[a], dy[a]);
        return m;
    }
    // Parallel rays o + t d from the near plane, o = r0 + x dx + y dy: t = (plane - o[a]) / d[a].
    let d = scene.forward.xyz;
    let ra = 1.0 / d[a];
    let t0 = (plane - r0[a]) * ra;
    let tx = -dx[a] * ra;
    let ty = -dy[a] * ra;
    m.k = vec3<f32>((r0[u] + t0 * d[u] - lo[u]) / ext[u], (r0[v] + t0 * d[v] - lo[v]) / ext[v], t0);
    m.kx = vec3<f32>((dx[u] + tx * d[u]) / ext[u], (dx[v] + tx * d[v]) / ext[v], tx);
    m.ky = vec3<f32>((dy[u] + ty * d[u]) / ext[u], (dy[v] + ty * d[v]) / ext[v], ty);
    m.w = vec3<f32>(1.0, 0.0, 0.0);
    return m;
}

fn with_map(out: VsOut, plane: f32) -> VsOut {
    var o = out;
    o.plane = plane;
    o.ends = slice_ends(plane, out.index);
    let m = slice_map(plane);
    o.k = vec4<f32>(m.k, m.w.x);
    o.kx = vec4<f32>(m.kx, m.w.y);
    o.ky = vec4<f32>(m.ky, m.w.z);
    return o;
}

fn put(p: vec3<f32>, axis: u32, value: f32) -> vec3<f32> {
    return select(p, vec3<f32>(value), vec3<u32>(0u, 1u, 2u) == vec3<u32>(axis));
}

// How far past the box a slice's quad reaches, in pixels (world units of one pixel at the
// corner's depth). The rasteriser snaps vertices to its sub-pixel grid (1/16 of a pixel on some
// devices, 1/256 on others), so a quad ending exactly on the box covers a pixel whose centre
// lies a hair inside the box on one device and not on another. Reaching past the box and
// discarding outside it (fs_slice: in_slice) makes coverage the fragment's own test, the same
// on every device. One pixel in the slice's plane is at least 0.58 pixel on the screen (the
// stack faces the eye within 55 degrees). (The boxes of the stencil mode carry their own
// half-voxel margin, skipping.rs.)
const EDGE_MARGIN_PX: f32 = 1.0;

// The world size of a pixel at p: the near plane's under orthographic projection, growing
// with the depth along forward under perspective (the pixel rays' across terms are per unit
// depth).
fn pixel_size_at(p: vec3<f32>) -> f32 {
    let s = length(slicing.ray_dx.xyz);
    if (PERSPECTIVE) {
        return s * max(dot(p - scene.eye.xyz, scene.forward.xyz), 0.0);
    }
    return s;
}

@vertex
fn vs_slice(@builtin(vertex_index) i: u32, s: SliceIn) -> VsOut {
    let corner = vec2<f32>(f32(i & 1u), f32(i >> 1u));
    let lo = scene.box_min.xyz;
    let hi = scene.box_max.xyz;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    var p = put(vec3<f32>(0.0), slicing.axes.x, s.slice.x);
    p = put(p, u, mix(lo[u], hi[u], corner.x));
    p = put(p, v, mix(lo[v], hi[v], corner.y));
    let out_by = (2.0 * corner - 1.0) * (EDGE_MARGIN_PX * pixel_size_at(p));
    p = put(p, u, p[u] + out_by.x);
    p = put(p, v, p[v] + out_by.y);
    var out: VsOut;
    out.clip = scene.view_proj * vec4<f32>(p, 1.0);
    out.layer = s.slice.y;
    out.segment = s.slice.z;
    out.index = s.slice.w;
    return with_map(out, s.slice.x);
}

// The trilinear field (normalised value) at in-layer coordinates uv and continuous layer
// coordinate g, clamped like `Volume::sample` (clamp-to-edge in the layer by the sampler, across layers here).
fn stack_sample(uv: vec2<f32>, g: f32) -> f32 {
    if (LABELS) {
        return stack_label(uv, g);
    }
    let last = i32(slicing.axes.w) - 1;
    let gc = clamp(g, 0.0, f32(last));
    if (!TWO_LAYERS) {
        return texel_value(layer_sample(uv, i32(round(gc))));
    }
    let l0 = floor(gc);
    let i0 = i32(l0);
    let i1 = min(i0 + 1, last);
    let a = layer_sample(uv, i0);
    let b = layer_sample(uv, i1);
    return texel_value(mix(a, b, gc - l0));
}


// A label map's winning label at in-layer coordinates uv and layer coordinate g (LABELS:
// label_winner over the 4 texels around uv in the 2 layers around g, each read at its centre).
fn stack_label(uv: vec2<f32>, g: f32) -> f32 {
    let cell = stack_cell(uv, g);
    return label_winner(cell.k, cell.w);
}

// A label map's 8 voxels around in-layer coordinates uv and layer coordinate g (LABELS): the
// 4 texels around uv in the 2 layers around g, each read at its centre, and their weights.
fn stack_cell(uv: vec2<f32>, g: f32) -> LabelCell {
    let nl = f32(slicing.axes.w);
    let nu = scene.dims[slicing.axes.y];
    let nv = scene.dims[slicing.axes.z];
    let n = vec3<f32>(nu, nv, nl);
    let p = clamp(vec3<f32>(uv.x * nu - 0.5, uv.y * nv - 0.5, g), vec3<f32>(0.0), n - 1.0);
    let i0 = floor(p);
    let f = p - i0;
    let i1 = min(i0 + 1.0, n - 1.0);
    var cell: LabelCell;
    for (var c = 0u; c < 8u; c += 1u) {
        let q = cell_corner(c, i0, i1, f);
        cell.w[c] = q.w;
        let t = texel_value(layer_sample((q.xy + 0.5) / vec2<f32>(nu, nv), i32(q.z)));
        cell.k[c] = round(t * scene.mode.w);
    }
    return cell;
}

// What shade_slice differentiates at (uv, layer): the field, or for a label map (LABELS) the
// indicator of label code `code` (its boundary's normal; scene::labels::indicator_gradient).
fn stack_shading_field(uv: vec2<f32>, layer: f32, code: f32) -> f32 {
    if (LABELS) {
        return cell_indicator(stack_cell(uv, layer), code);
    }
    return stack_sample(uv, layer);
}

// Premultiplied colour of the slice at layer coordinate `layer` with segment length
// `segment` times `share` (end_share), at in-layer coordinates uv and world position `world`.
fn slice_colour(uv: vec2<f32>, layer: f32, segment: f32, share: f32, world: vec3<f32>) -> vec4<f32> {
    let a = slicing.axes.x;
    let value = stack_sample(uv, layer);
    let tf = tf_lookup(value);

    var dt = segment;
    if (OPACITY_CORRECTION == CORRECTION_PER_FRAGMENT) {
        // seg / c, capped at the box diagonal (no ray is longer inside the box), written so
        // that a slice seen edge-on (c = 0) divides by nothing. Twin of `per_slice_segment`
        // in src/methods/axis_aligned/slices.rs, which does the same once per slice.
        let c = abs(normalize(scene.eye.xyz - world)[a]);
        let diag = slicing.params.y;
        dt = select(diag, segment / c, c * diag > segment);
    }
    let ov = overlay_at(world_to_tex(world));
    let alpha = opacity_from_extinction(tf.a + ov.a, dt * share);
    if (!(alpha > 0.0)) {
        return vec4<f32>(0.0);
    }
    var c = tf.rgb;
    if (tf.a > 0.0) {
        c = shade_slice(c, uv, layer, world);
    }
    // The overlay (unshaded) in the same medium (scene::overlay).
    c = mix_media(vec4<f32>(c, tf.a), ov).rgb;
    return vec4<f32>(c * alpha, alpha);
}

// The headlight on colour rgb at in-layer coordinates uv, layer coordinate `layer` and world
// position `world` (unchanged without shading).
fn shade_slice(rgb: vec3<f32>, uv: vec2<f32>, layer: f32, world: vec3<f32>) -> vec3<f32> {
    if (!(SHADING && scene.params.x > 0.5)) {
        return rgb;
    }
    let a = slicing.axes.x;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    var to_eye = -scene.forward.xyz;
    if (scene.eye.w > 0.5) {
        to_eye = normalize(scene.eye.xyz - world);
    }
    // Central differences one voxel apart, as `Volume::gradient`: in the layer by bilinear
    // samples one texel away, across by the layers one voxel away.
    let n = scene.dims.xyz;
    let du = 1.0 / n[u];
    let dv = 1.0 / n[v];
    let h = scene.spacing.xyz;
    var code = 0.0;
    if (LABELS) {
        let here = stack_cell(uv, layer);
        code = winning_code(here.k, here.w);
    }
    let gu = (stack_shading_field(uv + vec2<f32>(du, 0.0), layer, code)
        - stack_shading_field(uv - vec2<f32>(du, 0.0), layer, code)) / (2.0 * h[u]);
    let gv = (stack_shading_field(uv + vec2<f32>(0.0, dv), layer, code)
        - stack_shading_field(uv - vec2<f32>(0.0, dv), layer, code)) / (2.0 * h[v]);
    let ga = (stack_shading_field(uv, layer + 1.0, code)
        - stack_shading_field(uv, layer - 1.0, code)) / (2.0 * h[a]);
    var grad = put(vec3<f32>(0.0), a, ga);
    grad = put(grad, u, gu);
    grad = put(grad, v, gv);
    return shade(rgb, capped_gradient(grad, world), to_eye);
}

// ---- Pre-integrated classification (PREINTEGRATED) ----
//
// Slice j's fragment owns the slab from its own sample (front) to where the ray meets the
// next slice of the cut in the ray's direction (back), looked up in the pre-integration table
// for the ray's length between them; the first slice a ray meets inside the box also owns the
// piece from the box entry (or the near plane) to it, the last the piece from it to the exit
// (through the far face or a side face), both classified at their midpoint with their length
// (scene::preintegration).

// Axis coordinate of slice j of the cut.
fn slice_x(j: f32) -> f32 {
    return slicing.params.x + slicing.params.z * 0.5 * (j + min(j + 1.0, slicing.params.w));
}

// Axis coordinate of boundary k of the cut: slice j stands for the axis interval between
// boundaries j and j + 1 (k = 0 the face the cut starts from, the last one the far face).
fn cut_bound(k: f32) -> f32 {
    return slicing.params.x + slicing.params.z * min(k, slicing.params.w);
}

// Post-classified end pieces. Slice j stands for its slab: the part of its rays between
// boundaries j and j + 1 of the cut. A slice whose neighbour before it along a ray is not met
// inside the box (the ray enters between them, through a side face or the near plane) also
// stands for the piece from the entry to its slab, one whose neighbour after it for the piece
// from its slab to the exit. So the pieces of one ray add up to exactly t_exit - t_enter
// wherever it enters and leaves, as view-aligned slicing's planes do: the first and last
// slices a ray meets stand for the partial slabs beyond them, sampled at the slice. A
// neighbour's sample lies on the same ray, so it is met exactly where its position lies in the
// ray's box interval. Everything is measured along the stack axis from the slice's plane, in
// the direction the rays cross it ("ahead" coordinates y: the axis coordinate minus the
// plane's, times the sign of the rays' axis component), where a ray's length is y / |d[a]|
// and the share of a slab is the same in either.

// What slice j at axis coordinate `plane` knows of its slab without its pixel: in ahead
// coordinates, x the previous slice's sample along the rays and y the next one's (where there
// is none, the slab's own boundary that way: a box face), z and w the slab's near and far
// boundaries. Every ray that meets the slice in front of the eye crosses it the same way
// (orthographic: the view direction's; perspective: away from the eye).
fn slice_ends(plane: f32, j: f32) -> vec4<f32> {
    let a = slicing.axes.x;
    var sigma = sign(scene.forward[a]);
    if (PERSPECTIVE) {
        sigma = sign(plane - scene.eye[a]);
    }
    let ahead = sigma * sign(slicing.params.z);
    let y0 = (cut_bound(j) - plane) * sigma;
    let y1 = (cut_bound(j + 1.0) - plane) * sigma;
    let near = min(y0, y1);
    let far = max(y0, y1);
    let count = slicing.passes.x;
    let prev = j - ahead;
    let next = j + ahead;
    let y_prev = select(near, (slice_x(prev) - plane) * sigma, prev >= 0.0 && prev < count);
    let y_next = select(far, (slice_x(next) - plane) * sigma, next >= 0.0 && next < count);
    return vec4<f32>(y_prev, y_next, near, far);
}

// The box interval (cut by the clipping planes) of the ray of direction d (unit) through a
// slice's sample p, which lies t_near along d past the near plane, in ahead coordinates (a ray
// parameter t from the sample is y = t |d[a]|): x the entry, y the exit.
fn ray_ahead_interval(p: vec3<f32>, d: vec3<f32>, t_near: f32) -> vec2<f32> {
    let a = slicing.axes.x;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    var inv_d = slicing.inv_dir.xyz;
    if (PERSPECTIVE) {
        inv_d = 1.0 / select(d, vec3<f32>(1e-30), abs(d) < vec3<f32>(1e-30));
    }
    // Across the layer axes and from the near plane; the faces along the stack axis are the
    // cut's own boundaries, which bound the slab where it has no neighbour.
    let da = abs(d[a]);
    let ku = inv_d[u] * da;
    let kv = inv_d[v] * da;
    let bu0 = (scene.box_min[u] - p[u]) * ku;
    let bu1 = (scene.box_max[u] - p[u]) * ku;
    let bv0 = (scene.box_min[v] - p[v]) * kv;
    let bv1 = (scene.box_max[v] - p[v]) * kv;
    let y_enter = max(max(min(bu0, bu1), min(bv0, bv1)), -t_near * da);
    let y_exit = min(max(bu0, bu1), max(bv0, bv1));
    // The clipping planes cut the ray as the faces do.
    let cut = clip_interval(p, d, vec2<f32>(-3e38, 3e38));
    return vec2<f32>(max(y_enter, cut.x * da), min(y_exit, cut.y * da));
}

// The share of its slab that a slice with `ends` (slice_ends) stands for along the ray of
// direction d through its sample p (t_near past the near plane), the slab extended to the
// ray's entry or exit where the slice has no neighbour met that way: 1 for every slice
// between two met ones (exactly: the same expression over itself). The modes weigh samples by
// it; compositing takes the pieces beyond the slab as segments of their own (slab_span).
fn end_share(ends: vec4<f32>, p: vec3<f32>, d: vec3<f32>, t_near: f32) -> f32 {
    let y = ray_ahead_interval(p, d, t_near);
    let lo = select(y.x, ends.z, ends.x >= y.x);
    let hi = select(y.y, ends.w, ends.y <= y.y);
    return select(1.0, (hi - lo) / (ends.w - ends.z), hi > lo);
}

// What a slice stands for in compositing (post-classified): `share` of its own slab (cut at
// the ray's entry and exit: the midpoint rule about its sample), and the pieces beyond it
// where it has no neighbour met that way, as ray parameters from its sample: near from the
// entry to the slab, far from the slab to the exit (empty where y <= x). Classified at their
// midpoints, they make a cut through opaque tissue converge as the interior does.
struct SlabSpan {
    share: f32,
    near: vec2<f32>,
    far: vec2<f32>,
}

fn slab_span(ends: vec4<f32>, p: vec3<f32>, d: vec3<f32>, t_near: f32) -> SlabSpan {
    let y = ray_ahead_interval(p, d, t_near);
    let lo = max(y.x, ends.z);
    let hi = min(y.y, ends.w);
    let inv_da = 1.0 / max(abs(d[slicing.axes.x]), 1e-30);
    var out: SlabSpan;
    out.share = select(1.0, (hi - lo) / (ends.w - ends.z), hi > lo);
    out.near = vec2<f32>(0.0);
    out.far = vec2<f32>(0.0);
    if (ends.x < y.x) {
        out.near = vec2<f32>(y.x, ends.z) * inv_da;
    }
    if (ends.y > y.y) {
        out.far = vec2<f32>(ends.w, y.y) * inv_da;
    }
    return out;
}

// The layer coordinate of a point at axis coordinate x (the trilinear convention: integer =
// layer centre).
fn layer_of(x: f32) -> f32 {
    let a = slicing.axes.x;
    return (x - scene.box_min.xyz[a]) / scene.spacing.xyz[a] - 0.5;
}

// In-layer texture coordinates of a world point.
fn uv_of(p: vec3<f32>) -> vec2<f32> {
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    let lo = scene.box_min.xyz;
    let ext = scene.box_max.xyz - lo;
    return vec2<f32>((p[u] - lo[u]) / ext[u], (p[v] - lo[v]) / ext[v]);
}

// The length a ray piece of length len stands for: itself, or along the axis without
// correction.
fn corrected_length(len: f32, da: f32) -> f32 {
    if (OPACITY_CORRECTION == CORRECTION_OFF) {
        return len * abs(da);
    }
    return len;
}

// The piece [ta, tz] of the ray o + t d, premultiplied, classified at its midpoint with its
// length (both classifications: the pre-integrated reference classifies its end pieces so,
// scene::preintegration).
fn axis_piece(o: vec3<f32>, d: vec3<f32>, ta: f32, tz: f32) -> vec4<f32> {
    let len = tz - ta;
    if (!(len > 0.0)) {
        return vec4<f32>(0.0);
    }
    let p = o + d * (0.5 * (ta + tz));
    let g = layer_of(p[slicing.axes.x]);
    let uv = uv_of(p);
    let tf = tf_lookup(stack_sample(uv, g));
    let ov = overlay_at(world_to_tex(p));
    let alpha = opacity_from_extinction(tf.a + ov.a, corrected_length(len, d[slicing.axes.x]));
    if (!(alpha > 0.0)) {
        return vec4<f32>(0.0);
    }
    var c = tf.rgb;
    if (tf.a > 0.0) {
        c = shade_slice(c, uv, g, p);
    }
    c = mix_media(vec4<f32>(c, tf.a), ov).rgb;
    return vec4<f32>(c * alpha, alpha);
}

// The pixel's ray (framebuffer position pix): origin on the near plane and unit direction,
// as CameraFrame::ray builds it (from the affine terms of the uniforms), and its box interval
// from the near plane on.
struct AxisRay {
    o: vec3<f32>,
    d: vec3<f32>,
    t_enter: f32,
    t_exit: f32,
}

// The ray of pixel pix (its centre, framebuffer coordinates) from the near plane: o and d of
// an AxisRay, without its box interval.
fn axis_pixel_ray(pix: vec2<f32>) -> AxisRay {
    let ray = slicing.ray0.xyz + pix.x * slicing.ray_dx.xyz + pix.y * slicing.ray_dy.xyz;
    var r: AxisRay;
    r.o = ray;
    r.d = scene.forward.xyz;
    if (PERSPECTIVE) {
        r.d = normalize(ray);
        r.o = scene.eye.xyz + r.d * (scene.forward.w / dot(r.d, scene.forward.xyz));
    }
    return r;
}

// Where ray r meets the slice at `plane` along the stack axis: the point, its in-layer uv
// (outside [0, 1]: outside the box), and t along r (negative: before the near plane). The
// passes sample there; fs_slice samples at the same point through its slice's map
// (fragment_hit). Both start from the fragment's own pixel centre: a quad's interpolated
// varyings would follow its vertices, which the rasteriser snaps to a sub-pixel grid (one
// device's 1/16 pixel against another's 1/256 moved samples by up to ~0.01 voxel and pixels
// by 2e-2 on the CT phantom), so the image would depend on the device.
struct SlicePoint {
    p: vec3<f32>,
    uv: vec2<f32>,
    t: f32,
}

fn slice_point(r: AxisRay, inv: f32, plane: f32) -> SlicePoint {
    let a = slicing.axes.x;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    let lo = scene.box_min.xyz;
    let ext = scene.box_max.xyz - lo;
    var h: SlicePoint;
    h.t = (plane - r.o[a]) * inv;
    h.p = r.o + h.t * r.d;
    h.uv = vec2<f32>((h.p[u] - lo[u]) / ext[u], (h.p[v] - lo[v]) / ext[v]);
    return h;
}

fn axis_ray(pix: vec2<f32>) -> AxisRay {
    var r = axis_pixel_ray(pix);
    let tb = ray_box(r.o, r.d, scene.box_min.xyz, scene.box_max.xyz);
    // The clipping planes cut the interval (scene::clip): the end pieces end at the cut.
    let cut = clip_interval(r.o, r.d, vec2<f32>(max(tb.x, 0.0), tb.y));
    r.t_enter = cut.x;
    r.t_exit = cut.y;
    return r;
}

// A ray whose interval [t_enter, t_exit] meets no slice would add nothing: a stretch between a
// box face and a clipping plane shorter than a slab, along the lines where the plane meets the
// faces (view_aligned.wgsl's lone_piece_plane). The slice of the cut just past the stretch
// along the ray takes the whole piece (axis_piece: classified at its midpoint with its length,
// the ray's only contribution), or where the ray meets that slice outside the box (its quad
// does not cover the pixel), the slice just before it. Returns that slice's index j of the
// cut, -1e30 where the interval meets a slice or is empty.
fn lone_slice(r: AxisRay) -> f32 {
    let a = slicing.axes.x;
    let da = r.d[a];
    if (!(r.t_exit > r.t_enter) || !(abs(da) > 1e-30)) {
        return -1e30;
    }
    let n = slicing.passes.x;
    // Slices jm and jm + 1 bracket the stretch's midpoint along the axis.
    let xm = r.o[a] + da * (0.5 * (r.t_enter + r.t_exit));
    let jm = floor((xm - slicing.params.x) / slicing.params.z - 0.5);
    for (var i = -1.0; i <= 2.0; i += 1.0) {
        let j = jm + i;
        if (j >= 0.0 && j < n) {
            let t = (slice_x(j) - r.o[a]) / da;
            if (t >= r.t_enter && t <= r.t_exit) {
                return -1e30;
            }
        }
    }
    let ahead = sign(da) * sign(slicing.params.z);
    let past = select(jm, jm + 1.0, ahead > 0.0);
    let before = select(jm + 1.0, jm, ahead > 0.0);
    if (lone_slice_covers(r, past)) {
        return past;
    }
    if (lone_slice_covers(r, before)) {
        return before;
    }
    // A ray past a corner of the box may meet neither inside it: a pass (whose footprint
    // covers the pixel) or a quad reaching past the box (EDGE_MARGIN_PX) takes it.
    return clamp(past, 0.0, slicing.passes.x - 1.0);
}

// Whether slice j of the cut exists and r meets it inside the box (past the near plane).
fn lone_slice_covers(r: AxisRay, j: f32) -> bool {
    if (!(j >= 0.0 && j < slicing.passes.x)) {
        return false;
    }
    let t = (slice_x(j) - r.o[slicing.axes.x]) / r.d[slicing.axes.x];
    let uv = uv_of(r.o + r.d * t);
    return t >= 0.0 && all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0));
}

// The lone piece of r (lone_slice) if slice j owns it and its midpoint lies in the frame's
// part, else zero.
fn lone_piece(r: AxisRay, j: f32) -> vec4<f32> {
    if (lone_slice(r) != j) {
        return vec4<f32>(0.0);
    }
    let pm = r.o + r.d * (0.5 * (r.t_enter + r.t_exit));
    if (!in_part(pm[slicing.axes.x], uv_of(pm))) {
        return vec4<f32>(0.0);
    }
    return axis_piece(r.o, r.d, r.t_enter, r.t_exit);
}

// What slice j of the cut contributes along r without its end pieces, and which of them it
// owns: c the slab from the slice to the next one along the ray (zero past the exit), near
// and far the ray parameter of the slice where it owns the piece from the entry to it or from
// it to the exit (below -1e30 where not).
struct SliceHit {
    c: vec4<f32>,
    near: f32,
    far: f32,
}

fn slice_interior(r: AxisRay, layer: f32, j: f32) -> SliceHit {
    var hit = SliceHit(vec4<f32>(0.0), -3e38, -3e38);
    let a = slicing.axes.x;
    let da = r.d[a];
    if (!(abs(da) > 1e-30)) {
        return hit;
    }
    let t = (slice_x(j) - r.o[a]) / da;
    let uv = uv_of(r.o + r.d * t);
    if (!(t >= 0.0) || any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0))
        || !in_part(slice_x(j), uv) || t < r.t_enter || t > r.t_exit) {
        return hit;
    }
    // The cut's slices (a part's list holds fewer).
    let n = slicing.passes.x;
    // Along d the axis coordinate moves by sign(da); along the cut by sign(step).
    let ahead = sign(da) * sign(slicing.params.z);
    let j_far = j + ahead;
    let j_near = j - ahead;
    var tn = -3.0e38;
    if (j_near >= 0.0 && j_near < n) {
        tn = (slice_x(j_near) - r.o[a]) / da;
    }
    if (tn < r.t_enter) {
        hit.near = t;
    }
    var tf_ = 3.0e38;
    if (j_far >= 0.0 && j_far < n) {
        tf_ = (slice_x(j_far) - r.o[a]) / da;
    }
    if (tf_ > r.t_exit) {
        hit.far = t;
        return hit;
    }
    let front = stack_sample(uv, layer);
    let back = stack_sample(uv_of(r.o + r.d * tf_), layer_of(slice_x(j_far)));
    let slab = preint_slab(front, back, corrected_length(tf_ - t, da));
    if (slab.a > 0.0) {
        let pm = r.o + r.d * (0.5 * (t + tf_));
        let c = shade_slice(slab.rgb, uv_of(pm), layer_of(pm[a]), pm);
        hit.c = vec4<f32>(c * slab.a, slab.a);
    }
    return hit;
}

// acc with the end pieces whose slices were met: the near one from the entry to `near`, in
// front, the far one from `far` to the exit, behind (SliceHit; post-classified, slab_span); added once per fragment, not per slice (llvmpipe runs both
// sides of a branch, so a piece inside the loop would cost every slice its sample).
fn add_axis_pieces(acc: vec4<f32>, r: AxisRay, near: f32, far: f32) -> vec4<f32> {
    var out = acc;
    if (far > -1e30) {
        out = out + (1.0 - out.a) * axis_piece(r.o, r.d, far, r.t_exit);
    }
    if (near > -1e30) {
        let p = axis_piece(r.o, r.d, r.t_enter, near);
        out = p + (1.0 - p.a) * out;
    }
    return out;
}

// What slice j of the cut (layer coordinate `layer`) adds where the pixel's ray meets it,
// premultiplied, end pieces included: found from the pixel's own ray, not from interpolated
// quad attributes, so that every way of drawing the slice (quads, boxes, passes) agrees.
fn slice_slab(pix: vec2<f32>, layer: f32, j: f32) -> vec4<f32> {
    let r = axis_ray(pix);
    let hit = slice_interior(r, layer, j);
    return add_axis_pieces(hit.c, r, hit.near, hit.far);
}

// What a slice adds where the ray of pixel pix meets it, post-classified (at the rasterised
// uv and world position) or pre-integrated (slice_slab).
// Where the ray of the fragment's pixel meets its slice (slice_point), from the slice's map.
fn fragment_hit(in: VsOut) -> SlicePoint {
    let m = in.k + in.clip.x * in.kx + in.clip.y * in.ky;
    var q = m.xyz;
    if (PERSPECTIVE) {
        // One division, not three (a vector divided by a scalar is divided per lane).
        q = q * (1.0 / m.w);
    }
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    let lo = scene.box_min.xyz;
    let ext = scene.box_max.xyz - lo;
    var h: SlicePoint;
    h.uv = q.xy;
    h.t = q.z;
    h.p = put(put(put(vec3<f32>(0.0), slicing.axes.x, in.plane), u, lo[u] + q.x * ext[u]), v, lo[v] + q.y * ext[v]);
    return h;
}

// True where the sample of the slice at axis coordinate `plane`, in-layer coordinates uv,
// lies in the frame's part (always without one): every process evaluates the same
// expressions for the same pixel and slice, so each sample belongs to exactly one part.
fn in_part(plane: f32, uv: vec2<f32>) -> bool {
    let a = slicing.axes.x;
    let u = slicing.axes.y;
    let v = slicing.axes.z;
    let ta = (plane - scene.box_min.xyz[a]) / (scene.box_max.xyz[a] - scene.box_min.xyz[a]);
    let lo = vec3<f32>(slicing.part_lo[a], slicing.part_lo[u], slicing.part_lo[v]);
    let hi = vec3<f32>(slicing.part_hi[a], slicing.part_hi[u], slicing.part_hi[v]);
    let tc = vec3<f32>(ta, uv);
    return all(tc >= lo) && all(tc < hi);
}

// Inside the box (and the frame's part) and past the near plane: where the reference sees
// the slice's samples.
fn in_slice(h: SlicePoint) -> bool {
    return h.t >= 0.0 && all(h.uv >= vec2<f32>(0.0)) && all(h.uv <= vec2<f32>(1.0))
        && in_part(h.p[slicing.axes.x], h.uv) && clip_keeps(h.p);
}

fn slice_contribution(pix: vec2<f32>, h: SlicePoint, layer: f32, segment: f32, j: f32, ends: vec4<f32>) -> vec4<f32> {
    if (PREINTEGRATED) {
        return slice_slab(pix, layer, j);
    }
    // The fragment's ray through its sample, and how far back along it the near plane lies
    // (fragment_hit's t is that distance along forward under perspective).
    var d = scene.forward.xyz;
    var t_near = h.t;
    if (PERSPECTIVE) {
        d = normalize(h.p - scene.eye.xyz);
        t_near = h.t / dot(d, scene.forward.xyz);
    }
    let span = slab_span(ends, h.p, d, t_near);
    let c = slice_colour(h.uv, layer, segment, span.share, h.p);
    let far = c + (1.0 - c.a) * axis_piece(h.p, d, span.far.x, span.far.y);
    let near = axis_piece(h.p, d, span.near.x, span.near.y);
    return near + (1.0 - near.a) * far;
}

// Stencil mode (composite.wgsl): a box flattened into the plane of slice j = i / 36 of the
// list (the part of the slice inside the box); the instances are shared by every slice.
@vertex
fn vs_slice_box(@builtin(vertex_index) i: u32, b: BoxIn) -> VsOut {
    let j = i / 36u;
    let s = textureLoad(slice_list, vec2<u32>(j % 256u, j / 256u), 0);
    var p = box_corner(i, b.lo.xyz, b.hi.xyz);
    p[slicing.axes.x] = s.x;
    var out: VsOut;
    // Clipped only at the eye plane: fs_slice_stencil tests the near plane itself, so that a
    // pixel does not depend on where a box's polygon was clipped.
    out.clip = pass_box_clip(p);
    out.layer = s.y;
    out.segment = s.z;
    out.index = s.w;
    return with_map(out, s.x);
}

// fs_slice without discard, for the stencil test to run first: outside the box, or before the
// near plane (scene.forward.w along forward from the eye), it adds zero.
@fragment
fn fs_slice_stencil(in: VsOut) -> @location(0) vec4<f32> {
    let h = fragment_hit(in);
    let c = slice_contribution(in.clip.xy, h, in.layer, in.segment, in.index, in.ends);
    return select(lone_piece(axis_ray(in.clip.xy), in.index), c, in_slice(h));
}

@fragment
fn fs_slice(in: VsOut) -> @location(0) vec4<f32> {
    // The quads reach past the box (EDGE_MARGIN_PX); outside it the reference sees nothing, so
    // neither does the slice (but for the lone piece of a ray that meets no slice, which lies
    // inside: lone_slice).
    let h = fragment_hit(in);
    if (!in_slice(h)) {
        let lone = lone_piece(axis_ray(in.clip.xy), in.index);
        if (!(lone.a > 0.0)) {
            discard;
        }
        return lone;
    }
    return slice_contribution(in.clip.xy, h, in.layer, in.segment, in.index, in.ends);
}

// ---- Several slices per fragment (see composite.wgsl) ----

// xy: a vertex of the box's footprint in NDC; one instance per pass.
@vertex
fn vs_pass(@location(0) ndc: vec2<f32>, @builtin(instance_index) i: u32) -> PassVertex {
    return pass_vertex(ndc, i, 0.0, slicing.passes.y, slicing.passes.z);
}

// A box's vertex i for its unit u = lo.w, slices u * per .. of the list (stencil mode).
@vertex
fn vs_pass_box(@builtin(vertex_index) i: u32, b: BoxIn) -> PassVertex {
    let lo = f32(u32(b.lo.w)) * slicing.passes.y;
    var out: PassVertex;
    out.clip = pass_box_clip(box_corner(i, b.lo.xyz, b.hi.xyz));
    out.range = vec2<f32>(lo, min(lo + slicing.passes.y, slicing.passes.z));
    return out;
}

// Slices range.x .. range.y - 1 of the list, composited in list order in f32: each where the
// pixel's ray meets its plane (what rasterising its quad interpolates), skipped where that
// lies outside the box or before the near plane (what the quad's edges and clipping skip).
fn pass_colour(pix: vec2<f32>, range: vec2<f32>) -> vec4<f32> {
    if (MODE != MODE_COMPOSITE) {
        return pass_mode(pix, range);
    }
    let a = slicing.axes.x;
    let ray = axis_pixel_ray(pix);
    var acc = vec4<f32>(0.0);
    // A ray parallel to the slices meets none of them.
    if (!(abs(ray.d[a]) > 1e-30)) {
        return acc;
    }
    let inv = 1.0 / ray.d[a];
    // Pre-integration: the pixel's ray with its box interval, and the end pieces of the run.
    let r = axis_ray(pix);
    var near = -3e38;
    var far = -3e38;
    // The run holds the slice that owns the lone piece of a ray meeting no slice (lone_slice).
    let lone = lone_slice(r);
    var owns_lone = false;
    for (var j = u32(range.x); j < u32(range.y); j += 1u) {
        let s = textureLoad(slice_list, vec2<u32>(j % 256u, j / 256u), 0);
        owns_lone = owns_lone || s.w == lone;
        var c: vec4<f32>;
        if (PREINTEGRATED) {
            let hit = slice_interior(r, s.y, s.w);
            near = max(near, hit.near);
            far = max(far, hit.far);
            c = hit.c;
        } else {
            let h = slice_point(ray, inv, s.x);
            if (!in_slice(h)) {
                continue;
            }
            let span = slab_span(slice_ends(s.x, s.w), h.p, ray.d, h.t);
            c = slice_colour(h.uv, s.y, s.z, span.share, h.p);
            // The pieces, as add_axis_pieces takes them: where the near one ends and the far
            // one starts along the pixel's ray.
            if (span.near.y > span.near.x) {
                near = max(near, h.t + span.near.y);
            }
            if (span.far.y > span.far.x) {
                far = max(far, h.t + span.far.x);
            }
        }
        if (FRONT_TO_BACK) {
            acc = acc + (1.0 - acc.a) * c;
            if (acc.a >= TERMINATION) {
                break;
            }
        } else {
            acc = c + (1.0 - c.a) * acc;
        }
    }
    if (owns_lone) {
        acc = acc + (1.0 - acc.a) * lone_piece(r, lone);
    }
    return add_axis_pieces(acc, r, near, far);
}

// The stack's field (bilinear in the layer, the two-slice blend across layers) at a world
// point.
fn stack_field(p: vec3<f32>) -> f32 {
    return stack_sample(uv_of(p), layer_of(p[slicing.axes.x]));
}

// The field along the world ray o + t d, for modes.wgsl: the stack's, as the slices sample it.
fn mode_field(o: vec3<f32>, d: vec3<f32>, t: f32) -> f32 {
    return stack_field(o + d * t);
}

// The other rendering modes (modes.wgsl) over slices range.x .. range.y - 1 of the list, which
// one pass holds all of: each slice's sample where the pixel's ray meets it (as pass_colour
// takes it), standing for its segment's share of the ray (end_share: the end slices for the
// pieces beyond them). Isosurfaces: front to back, each pair of consecutive samples from the
// box entry through the slices to the exit bracketing a crossing, refined between them
// through the stack's own field (iso_crossing; the entry and the exit sampled through it
// too), shaded with the stack's gradient at the crossing.
fn pass_mode(pix: vec2<f32>, range: vec2<f32>) -> vec4<f32> {
    let a = slicing.axes.x;
    let ray = axis_pixel_ray(pix);
    if (!(abs(ray.d[a]) > 1e-30)) {
        return vec4<f32>(0.0);
    }
    let inv = 1.0 / ray.d[a];
    let r = axis_ray(pix);
    if (!(r.t_exit > r.t_enter)) {
        return vec4<f32>(0.0);
    }
    let lo = u32(range.x);
    let n = u32(range.y) - lo;
    if (MODE == MODE_ISOSURFACE) {
        var ta = r.t_enter;
        var fa = stack_field(r.o + r.d * ta);
        var i = 0u;
        loop {
            var tb = r.t_exit;
            var fb = 0.0;
            if (i < n) {
                // The list runs front to back or back to front (FRONT_TO_BACK).
                let j = select(lo + n - 1u - i, lo + i, FRONT_TO_BACK);
                let s = textureLoad(slice_list, vec2<u32>(j % 256u, j / 256u), 0);
                let h = slice_point(ray, inv, s.x);
                if (!in_slice(h) || h.t < ta) {
                    i += 1u;
                    continue;
                }
                tb = h.t;
                fb = stack_sample(h.uv, s.y);
            } else {
                fb = stack_field(r.o + r.d * tb);
            }
            let hit = iso_crossing(r.o, r.d, ta, fa, tb, fb);
            if (hit.x >= 0.0) {
                let p = r.o + r.d * hit.x;
                let c = shade_slice(iso_colour(u32(hit.y)), uv_of(p), layer_of(p[a]), p);
                return iso_pixel(hit.x, c);
            }
            if (i >= n) {
                break;
            }
            ta = tb;
            fa = fb;
            i += 1u;
        }
        return vec4<f32>(0.0);
    }
    if (MODE == MODE_AVERAGE) {
        // The trapezoid rule over the entry, the slices (front to back) and the exit, the
        // entry and the exit sampled through the stack: second order, the end pieces
        // included.
        var ta = r.t_enter;
        var fa = stack_field(r.o + r.d * ta);
        var sum = 0.0;
        for (var i = 0u; i < n; i += 1u) {
            let j = select(lo + n - 1u - i, lo + i, FRONT_TO_BACK);
            let s = textureLoad(slice_list, vec2<u32>(j % 256u, j / 256u), 0);
            let h = slice_point(ray, inv, s.x);
            if (!in_slice(h) || h.t < ta || h.t > r.t_exit) {
                continue;
            }
            let fb = stack_sample(h.uv, s.y);
            sum += 0.5 * (fa + fb) * (h.t - ta);
            ta = h.t;
            fa = fb;
        }
        sum += 0.5 * (fa + stack_field(r.o + r.d * r.t_exit)) * (r.t_exit - ta);
        return projection_pixel(Projection(0.0, sum, r.t_exit - r.t_enter));
    }
    var p = projection_start();
    var met = false;
    for (var j = lo; j < lo + n; j += 1u) {
        let s = textureLoad(slice_list, vec2<u32>(j % 256u, j / 256u), 0);
        let h = slice_point(ray, inv, s.x);
        if (!in_slice(h)) {
            continue;
        }
        met = true;
        let w = s.z * end_share(slice_ends(s.x, s.w), h.p, ray.d, h.t);
        p = projection_add(p, stack_sample(h.uv, s.y), w);
        if (projection_done(p)) {
            break;
        }
    }
    // A ray through a corner of the box between two slices meets none: its piece stands for
    // itself, sampled at its midpoint through the stack (see view_aligned.wgsl's pass_mode).
    if (!met) {
        p = projection_add(p, stack_field(r.o + r.d * (0.5 * (r.t_enter + r.t_exit))), 1.0);
    }
    return projection_pixel(p);
}

// Cross-fade: the second stack's image, drawn over the first with blend constant w
// (src * w + dst * (1 - w)), so the result is (1 - w) A + w B in premultiplied colour.
@group(1) @binding(3) var faded: texture_2d<f32>;

@vertex
fn vs_fade(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

@fragment
fn fs_fade(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    return textureLoad(faded, vec2<i32>(pos.xy), 0);
}
