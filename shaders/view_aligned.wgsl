// View-aligned slicing: proxy polygons perpendicular to the view direction, built on the CPU
// (src/proxy.rs), drawn back to front and blended with premultiplied "over" (One,
// OneMinusSrcAlpha). Each fragment samples the one 3D texture where its pixel's ray meets its
// plane, and gives the sample the opacity of the ray's part of the slab the plane stands for.

// Keep in sync with `ViewAlignedUniforms` in src/view_aligned.rs.
// Code compiled in or out per pipeline: llvmpipe executes both sides of a branch under a
// mask, even a uniform one. SHADING: the gradient and the headlight; PERSPECTIVE: the
// projection's ray construction.
override SHADING: bool = true;
override PERSPECTIVE: bool = false;
// Empty-space leaps inside a pass (skipping on): planes whose samples lie in bricks the
// transfer function maps to zero opacity are stepped over, as the ray caster steps.
override LEAPS: bool = false;

struct ViewAligned {
    // x: plane spacing s (world units, along forward); y: depth of the lattice anchor (the
    // box vertex farthest from the eye, along forward from the eye); z: brick edge in voxels
    // of skip_distance; w: unused (opacity correction is the OPACITY_CORRECTION override).
    params: vec4<f32>,
    // The pixel's ray as an affine function of its framebuffer position (px, py), so that the
    // fragment needs no division for it: ray0 + px ray_dx + py ray_dy is the ray's origin on
    // the near plane in texture coordinates (orthographic) or its unnormalised world
    // direction forward + across (perspective). Computed in f64 by `ViewAlignedUniforms::new`
    // from the terms of CameraFrame::ray.
    ray0: vec4<f32>,
    ray_dx: vec4<f32>,
    ray_dy: vec4<f32>,
    // xyz: 1 / box size (world to texture scale); w: unused.
    inv_size: vec4<f32>,
    // Orthographic: xyz the direction in texture coordinates, and in inv_dir its reciprocal
    // (a zero component replaced by 1e-30 first, as ray_box does); unused under perspective.
    dir_tex: vec4<f32>,
    inv_dir: vec4<f32>,
    // Passes of several planes (vs_pass): x the first plane's lattice index, y planes per
    // pass, z one past the last plane; unused by one-plane fragments.
    passes: vec4<f32>,
}

@group(1) @binding(0) var<uniform> va: ViewAligned;
// Per brick of va.params.z voxels: 0 where a sample inside may be visible, d >= 1 where every
// brick within Chebyshev distance d - 1 is transparent (raycast::skip_distances).
@group(1) @binding(3) var skip_distance: texture_3d<u32>;

struct SliceVertex {
    @builtin(position) clip: vec4<f32>,
    // Lattice index k of the plane: its depth is anchor - (k + 0.5) s.
    @location(0) @interpolate(flat) index: f32,
    // Depth beyond the near plane of plane k (x), of its nearer neighbour k + 1 (y) and of its
    // farther neighbour k - 1 (z): the same expression for every plane, so a pixel's
    // fragments agree bit for bit on where each plane meets its ray.
    @location(1) @interpolate(flat) depths: vec3<f32>,
}

// xyz: world position on the polygon (slightly enlarged, see src/view_aligned.rs); w: k.
@vertex
fn vs_slice(@location(0) v: vec4<f32>) -> SliceVertex {
    var out: SliceVertex;
    out.clip = scene.view_proj * vec4<f32>(v.xyz, 1.0);
    out.index = v.w;
    out.depths = plane_depths(v.w);
    return out;
}

// The pixel's own ray, built from its centre and uniforms only (as raycast.wgsl and
// CameraFrame::ray build it, origin on the near plane), so every plane a pixel sees uses the
// same ray and the same box interval [t0, t1]. Texture coordinates throughout: the box is
// [0, 1]^3 there and the ray keeps its parameter t.
struct PixelRay {
    o_tex: vec3<f32>,
    d_tex: vec3<f32>,
    // The world direction (unit), for shading.
    d: vec3<f32>,
    // 1 / cos(phi), the ray's angle to forward: planes are met at depth / cos(phi).
    inv_cos: f32,
    t0: f32,
    t1: f32,
    // The box interval before the clipping planes cut it (from the near plane on).
    b0: f32,
    b1: f32,
}

fn pixel_ray(pix: vec2<f32>) -> PixelRay {
    let ray = va.ray0.xyz + pix.x * va.ray_dx.xyz + pix.y * va.ray_dy.xyz;
    var r: PixelRay;
    var inv_dir: vec3<f32>;
    r.inv_cos = 1.0;
    r.d = scene.forward.xyz;
    if (PERSPECTIVE) {
        r.d = normalize(ray);
        r.inv_cos = 1.0 / dot(r.d, scene.forward.xyz);
        let o = scene.eye.xyz + r.d * (scene.forward.w * r.inv_cos);
        r.o_tex = (o - scene.box_min.xyz) * va.inv_size.xyz;
        r.d_tex = r.d * va.inv_size.xyz;
        let tiny = vec3<f32>(1e-30);
        inv_dir = 1.0 / select(r.d_tex, tiny, abs(r.d_tex) < tiny);
    } else {
        r.o_tex = ray;
        r.d_tex = va.dir_tex.xyz;
        inv_dir = va.inv_dir.xyz;
    }
    let ta = -r.o_tex * inv_dir;
    let tb = (vec3<f32>(1.0) - r.o_tex) * inv_dir;
    let lo3 = min(ta, tb);
    let hi3 = max(ta, tb);
    // Rays start on the near plane (t = 0): a camera inside the box sees from there on. The
    // clipping planes cut the interval (world units: the same t), so that the nearest and
    // farthest planes' partial slabs end at the cut, as they end at the box's faces.
    r.b0 = max(max(max(lo3.x, lo3.y), lo3.z), 0.0);
    r.b1 = min(min(hi3.x, hi3.y), hi3.z);
    let cut = clip_interval(
        scene.box_min.xyz + r.o_tex / va.inv_size.xyz,
        r.d_tex / va.inv_size.xyz,
        vec2<f32>(r.b0, r.b1),
    );
    r.t0 = cut.x;
    r.t1 = cut.y;
    return r;
}

// A ray whose interval [t0, t1] holds no plane would add nothing: a stretch between a box face
// and a clipping plane shorter than a slab, along the lines where the plane meets the faces.
// The plane just past the stretch takes the whole piece (plane_piece: classified at its
// midpoint with its length; it is the ray's only contribution, so where it is composited does
// not matter). Returns that plane's lattice index, -1e30 where the interval holds a plane or
// is empty. The candidates are tested with plane_depths, the expression every plane's own
// test uses, so a ray's planes agree on whether one of them lies inside.
fn lone_piece_plane(r: PixelRay) -> f32 {
    if (!(r.t1 > r.t0)) {
        return -1e30;
    }
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    // Plane k is the first at or past t0 (k descends away from the eye), up to rounding.
    let k = floor((e - r.t0 / r.inv_cos) / s - 0.5);
    let far = plane_depths(k - 1.0).x * r.inv_cos;
    let at = plane_depths(k).x * r.inv_cos;
    let near = plane_depths(k + 1.0).x * r.inv_cos;
    let inside = (far >= r.t0 && far <= r.t1) || (at >= r.t0 && at <= r.t1)
        || (near >= r.t0 && near <= r.t1);
    if (inside) {
        return -1e30;
    }
    return select(k - 1.0, k, at > r.t1);
}

// lone_piece_plane for one polygon per plane, which covers the pixel only where the ray meets
// its plane inside the box: the plane just past the stretch, or where that lies past the box's
// exit, the one just before it (which then lies inside: the stretch is between a face and a
// cut).
fn lone_piece_polygon(r: PixelRay) -> f32 {
    let k = lone_piece_plane(r);
    if (k < -1e29 || plane_depths(k).x * r.inv_cos <= r.b1) {
        return k;
    }
    return k + 1.0;
}

// Depth beyond the near plane of plane k (x), of its nearer neighbour k + 1 (y) and of its
// farther neighbour k - 1 (z): the same expression wherever it is evaluated, so a pixel's
// fragments agree bit for bit on where each plane meets its ray.
fn plane_depths(k: f32) -> vec3<f32> {
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    return vec3<f32>(e - (k + 0.5) * s, e - (k + 1.5) * s, e - (k - 0.5) * s);
}

// Premultiplied colour of the plane with `depths` (plane_depths) along r: zero where r meets
// it outside the box.
fn plane_colour(r: PixelRay, depths: vec3<f32>) -> vec4<f32> {
    let tk = depths.x * r.inv_cos;
    // Slop: polygons are rasterised slightly enlarged; only planes the ray meets inside the
    // box count.
    if (!(tk >= r.t0 && tk <= r.t1)) {
        return vec4<f32>(0.0);
    }
    // The slab of plane k spans h = s / cos(phi) along this ray, centred on its sample (the
    // midpoint rule), cut at the box's faces and the clipping planes. The pieces beyond the
    // nearest and farthest planes' slabs are their own segments (note_pieces, add_pieces),
    // classified at their midpoints, so the lengths of one ray's segments add up to exactly
    // t1 - t0 and a cut through opaque tissue converges as the interior does.
    let s = va.params.x;
    let h = s * r.inv_cos;
    let lo = max(tk - 0.5 * h, r.t0);
    let hi = min(tk + 0.5 * h, r.t1);
    var dt = hi - lo;
    if (OPACITY_CORRECTION != CORRECTION_PER_FRAGMENT) {
        // Off, or per slice (the slab normal is the view direction): as if every ray crossed
        // the slabs head-on (interior slabs get s).
        dt = dt / r.inv_cos;
    }
    return classified(r, r.o_tex + r.d_tex * tk, dt);
}

// The sample of r at texture coordinates tc standing for a segment of length dt, classified
// (post-classification) and shaded, premultiplied.
fn classified(r: PixelRay, tc: vec3<f32>, dt: f32) -> vec4<f32> {
    let cs = tf_lookup(sample_volume(tc));
    let ov = overlay_at(tc);
    let a = opacity_from_extinction(cs.a + ov.a, dt);
    if (!(a > 0.0)) {
        return vec4<f32>(0.0);
    }
    var c = cs.rgb;
    if (SHADING && scene.params.x > 0.5 && cs.a > 0.0) {
        c = shade(c, volume_gradient(tc), -r.d);
    }
    // The overlay (unshaded) in the same medium (scene::overlay).
    c = mix_media(vec4<f32>(c, cs.a), ov).rgb;
    return vec4<f32>(c * a, a);
}

// ---- Pre-integrated classification (PREINTEGRATED) ----
//
// Plane k's fragment owns the slab from its own sample (front) to the sample of its farther
// neighbour k - 1 (back), s / cos(phi) along the ray, looked up in the pre-integration table;
// the nearest plane the ray meets inside the box also owns the piece from the box entry (or
// the near plane) to it, and the farthest the piece from it to the exit, both classified at
// their midpoint with their length (scene::preintegration). The lengths still add up to
// exactly t1 - t0.

// Where plane k (depths) meets r, and what its slab needs: x the ray parameter of the plane,
// y of the farther plane, z 1 when the ray meets the plane inside the box.
fn plane_ts(r: PixelRay, depths: vec3<f32>) -> vec3<f32> {
    let tk = depths.x * r.inv_cos;
    return vec3<f32>(tk, depths.z * r.inv_cos, select(0.0, 1.0, tk >= r.t0 && tk <= r.t1));
}

// The piece [ta, tz] of r, premultiplied, classified at its midpoint with its length (both
// classifications: the pre-integrated reference classifies its end pieces so,
// scene::preintegration).
fn plane_piece(r: PixelRay, ta: f32, tz: f32) -> vec4<f32> {
    var dt = tz - ta;
    if (!(dt > 0.0)) {
        return vec4<f32>(0.0);
    }
    if (OPACITY_CORRECTION != CORRECTION_PER_FRAGMENT) {
        dt = dt / r.inv_cos;
    }
    return classified(r, r.o_tex + r.d_tex * (0.5 * (ta + tz)), dt);
}

// The premultiplied colour plane k (depths, ray parameters ts from plane_ts) adds along r,
// given the values at its sample (front) and at its farther neighbour's (back; unused where
// that lies past the exit).
fn plane_slab(r: PixelRay, depths: vec3<f32>, ts: vec3<f32>, front: f32, back: f32) -> vec4<f32> {
    let p = note_pieces(Pieces(-3e38, -3e38), r, depths, ts);
    return add_pieces(plane_interior(r, ts, front, back), p, r);
}

// The slab plane k (depths, ray parameters ts) owns along r, without the end pieces: zero
// where the ray meets the plane outside the box or the farther plane past the exit.
fn plane_interior(r: PixelRay, ts: vec3<f32>, front: f32, back: f32) -> vec4<f32> {
    if (ts.z < 0.5 || ts.y > r.t1) {
        return vec4<f32>(0.0);
    }
    var len = ts.y - ts.x;
    if (OPACITY_CORRECTION != CORRECTION_PER_FRAGMENT) {
        len = va.params.x;
    }
    let slab = preint_slab(front, back, len);
    if (!(slab.a > 0.0)) {
        return vec4<f32>(0.0);
    }
    var c = slab.rgb;
    if (SHADING && scene.params.x > 0.5) {
        c = shade(c, volume_gradient(r.o_tex + r.d_tex * (0.5 * (ts.x + ts.y))), -r.d);
    }
    return vec4<f32>(c * slab.a, slab.a);
}

// The end pieces a run of planes owns, found while compositing it and added once after (a
// piece inside the loop would cost every plane its sample: llvmpipe runs both sides of a
// branch): x the ray parameter of the nearest plane inside the box (whose piece runs from t0
// to it), y of the farthest (to t1); below -1e30 where the run holds neither.
struct Pieces {
    near: f32,
    far: f32,
}

fn note_pieces(p: Pieces, r: PixelRay, depths: vec3<f32>, ts: vec3<f32>) -> Pieces {
    var out = p;
    if (ts.z > 0.5 && depths.y * r.inv_cos < r.t0) {
        out.near = ts.x;
    }
    if (ts.z > 0.5 && ts.y > r.t1) {
        out.far = ts.x;
    }
    return out;
}

// acc (the run's composite) with its end pieces: the near one in front, the far one behind.
// Pre-integrated, plane k owns the slab from its sample on, so the pieces run from the entry
// to the nearest plane and from the farthest to the exit; post-classified, its slab is
// centred on its sample, so they stop half a slab short of the planes (and vanish where the
// cut slab reaches the entry or the exit).
fn add_pieces(acc: vec4<f32>, p: Pieces, r: PixelRay) -> vec4<f32> {
    var half = 0.0;
    if (!PREINTEGRATED) {
        half = 0.5 * va.params.x * r.inv_cos;
    }
    var out = acc;
    if (p.far > -1e30) {
        out = out + (1.0 - out.a) * plane_piece(r, p.far + half, r.t1);
    }
    if (p.near > -1e30) {
        let n = plane_piece(r, r.t0, p.near - half);
        out = n + (1.0 - n.a) * out;
    }
    return out;
}

// plane_colour with the end pieces the plane owns (one plane per fragment or per brick).
fn plane_colour_with_pieces(r: PixelRay, depths: vec3<f32>) -> vec4<f32> {
    let p = note_pieces(Pieces(-3e38, -3e38), r, depths, plane_ts(r, depths));
    return add_pieces(plane_colour(r, depths), p, r);
}

// The value at ray parameter t of r.
fn value_at(r: PixelRay, t: f32) -> f32 {
    return sample_volume(r.o_tex + r.d_tex * t);
}

// plane_slab with both samples taken here (one plane per fragment).
fn plane_preintegrated(r: PixelRay, depths: vec3<f32>) -> vec4<f32> {
    let ts = plane_ts(r, depths);
    if (ts.z < 0.5) {
        return vec4<f32>(0.0);
    }
    var back = 0.0;
    if (ts.y <= r.t1) {
        back = value_at(r, ts.y);
    }
    return plane_slab(r, depths, ts, value_at(r, ts.x), back);
}

// What plane k adds along r, post-classified or pre-integrated.
fn plane_contribution(r: PixelRay, depths: vec3<f32>) -> vec4<f32> {
    if (PREINTEGRATED) {
        return plane_preintegrated(r, depths);
    }
    return plane_colour_with_pieces(r, depths);
}

@fragment
fn fs_slice(in: SliceVertex) -> @location(0) vec4<f32> {
    let r = pixel_ray(in.clip.xy);
    var c = plane_contribution(r, in.depths);
    if (in.index == lone_piece_polygon(r)) {
        c = plane_piece(r, r.t0, r.t1);
    }
    if (!(c.a > 0.0)) {
        discard;
    }
    return c;
}

// ---- Several planes per fragment (see composite.wgsl) ----

// xy: a vertex of the box's footprint in NDC; one instance per pass.
@vertex
fn vs_pass(@location(0) ndc: vec2<f32>, @builtin(instance_index) i: u32) -> PassVertex {
    return pass_vertex(ndc, i, va.passes.x, va.passes.y, va.passes.z);
}

// The planes of unit u in stencil mode: runs of va.passes.y planes from the farthest (back to
// front) or from the nearest (front to back).
fn unit_range(u: u32) -> vec2<f32> {
    let per = va.passes.y;
    if (FRONT_TO_BACK) {
        let hi = va.passes.z - f32(u) * per;
        return vec2<f32>(max(hi - per, va.passes.x), hi);
    }
    let lo = va.passes.x + f32(u) * per;
    return vec2<f32>(lo, min(lo + per, va.passes.z));
}

// A box's vertex i for its unit (stencil mode).
@vertex
fn vs_pass_box(@builtin(vertex_index) i: u32, b: BoxIn) -> PassVertex {
    var out: PassVertex;
    out.clip = pass_box_clip(box_corner(i, b.lo.xyz, b.hi.xyz));
    out.range = unit_range(u32(b.lo.w));
    return out;
}

// Per fragment: what every leap of its ray needs (bricks per texture unit, the brick edge in
// texture units, the number of bricks, the ray's reciprocal direction).
struct LeapFrame {
    bricks_per_tex: vec3<f32>,
    brick_tex: vec3<f32>,
    last: vec3<f32>,
    inv_d: vec3<f32>,
}

fn leap_frame(r: PixelRay) -> LeapFrame {
    var f: LeapFrame;
    f.bricks_per_tex = scene.dims.xyz / va.params.z;
    f.brick_tex = va.params.z / scene.dims.xyz;
    f.last = ceil(f.bricks_per_tex) - 1.0;
    let tiny = vec3<f32>(1e-30);
    f.inv_d = 1.0 / select(r.d_tex, tiny, abs(r.d_tex) < tiny);
    return f;
}

// Where the ray leaves (toward_far) or enters the transparent cube of bricks around the
// sample at tc, as a ray parameter; `found` is false where the sample's brick may be visible.
struct Leap {
    found: bool,
    t: f32,
}

fn leap(r: PixelRay, f: LeapFrame, tc: vec3<f32>, toward_far: bool) -> Leap {
    let b = clamp(floor(tc * f.bricks_per_tex), vec3<f32>(0.0), f.last);
    let dist = textureLoad(skip_distance, vec3<i32>(b), 0).r;
    var out: Leap;
    out.found = dist != 0u;
    // The cube of 2 dist - 1 bricks around b, in texture coordinates (bricks past the grid
    // lie outside the box, where no plane is sampled).
    let rr = f32(dist) - 1.0;
    let ta = ((b - rr) * f.brick_tex - r.o_tex) * f.inv_d;
    let tb = ((b + rr + 1.0) * f.brick_tex - r.o_tex) * f.inv_d;
    if (toward_far) {
        let e = max(ta, tb);
        out.t = min(min(e.x, e.y), e.z);
    } else {
        let e = min(ta, tb);
        out.t = max(max(e.x, e.y), e.z);
    }
    return out;
}

// Planes range.x .. range.y - 1 composited in f32 in the pass's order (back to front: "over",
// k ascending is nearer; front to back: "under", k descending, stopping at TERMINATION): the
// same planes, sample points and slab lengths as one fragment per plane. With LEAPS, planes
// whose samples lie in a transparent cube of bricks are stepped over (they add exactly
// nothing); the apron of the bricks covers half a voxel beyond each, so rounding at the cube's
// face is harmless, and the next plane is chosen on the near side of it.
fn pass_colour(pix: vec2<f32>, range: vec2<f32>) -> vec4<f32> {
    if (MODE != MODE_COMPOSITE) {
        return pass_mode(pix, range);
    }
    let r = pixel_ray(pix);
    // The planes the ray meets inside the box, widened by one on each side against rounding
    // (plane_colour's exact test decides): tk = (e - (k + 1/2) s) / cos in [t0, t1].
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    let first = max(range.x, floor((e - r.t1 / r.inv_cos) / s - 0.5) - 1.0);
    let last = min(range.y - 1.0, ceil((e - r.t0 / r.inv_cos) / s - 0.5) + 1.0);
    var acc = vec4<f32>(0.0);
    let lf = leap_frame(r);
    // Pre-integration: the value sampled at plane `carried` by the previous plane, if any.
    var carry = 0.0;
    var carried = -1e30;
    var pieces = Pieces(-3e38, -3e38);
    if (FRONT_TO_BACK) {
        var k = last;
        loop {
            if (k < first) {
                break;
            }
            let d = plane_depths(k);
            if (LEAPS) {
                let l = leap(r, lf, r.o_tex + r.d_tex * (d.x * r.inv_cos), true);
                if (l.found) {
                    // The nearest plane beyond the cube's exit: t(k) > t_exit <=> k < X.
                    let x = (e - l.t / r.inv_cos) / s - 0.5;
                    k = min(k - 1.0, ceil(x + 1e-3) - 1.0);
                    continue;
                }
            }
            var c: vec4<f32>;
            if (PREINTEGRATED) {
                // Near to far: this plane's back sample is the next plane's front.
                let ts = plane_ts(r, d);
                var front = carry;
                if (carried != k) {
                    front = value_at(r, ts.x);
                }
                carry = 0.0;
                if (ts.y <= r.t1) {
                    carry = value_at(r, ts.y);
                }
                carried = k - 1.0;
                pieces = note_pieces(pieces, r, d, ts);
                c = plane_interior(r, ts, front, carry);
            } else {
                pieces = note_pieces(pieces, r, d, plane_ts(r, d));
                c = plane_colour(r, d);
            }
            acc = acc + (1.0 - acc.a) * c;
            if (acc.a >= TERMINATION) {
                break;
            }
            k -= 1.0;
        }
        return add_lone_piece(add_pieces(acc, pieces, r), r, range);
    }
    var k = first;
    loop {
        if (k > last) {
            break;
        }
        let d = plane_depths(k);
        if (LEAPS) {
            let l = leap(r, lf, r.o_tex + r.d_tex * (d.x * r.inv_cos), false);
            if (l.found) {
                // The farthest plane before the cube's entry: t(k) < t_entry <=> k > X.
                let x = (e - l.t / r.inv_cos) / s - 0.5;
                k = max(k + 1.0, floor(x - 1e-3) + 1.0);
                continue;
            }
        }
        var c: vec4<f32>;
        if (PREINTEGRATED) {
            // Far to near: this plane's back sample is the previous plane's front.
            let ts = plane_ts(r, d);
            var back = carry;
            if (carried != k - 1.0 && ts.y <= r.t1) {
                back = value_at(r, ts.y);
            }
            carry = value_at(r, ts.x);
            carried = k;
            pieces = note_pieces(pieces, r, d, ts);
            c = plane_interior(r, ts, carry, back);
        } else {
            pieces = note_pieces(pieces, r, d, plane_ts(r, d));
            c = plane_colour(r, d);
        }
        acc = c + (1.0 - c.a) * acc;
        k += 1.0;
    }
    return add_lone_piece(add_pieces(acc, pieces, r), r, range);
}

// acc with the lone piece of r (lone_piece_plane) where the pass of planes range.x ..
// range.y - 1 owns it: the pass holding its plane, which every pass's footprint covers (the
// index clamped to the lattice's planes).
fn add_lone_piece(acc: vec4<f32>, r: PixelRay, range: vec2<f32>) -> vec4<f32> {
    let k = lone_piece_plane(r);
    if (k < -1e29) {
        return acc;
    }
    let owner = clamp(k, va.passes.x, va.passes.z - 1.0);
    if (owner < range.x || owner >= range.y) {
        return acc;
    }
    return acc + (1.0 - acc.a) * plane_piece(r, r.t0, r.t1);
}

// The field along the ray o + t d (texture coordinates), for modes.wgsl.
fn mode_field(o: vec3<f32>, d: vec3<f32>, t: f32) -> f32 {
    return sample_volume(o + d * t);
}

// The other rendering modes (modes.wgsl) over planes range.x .. range.y - 1, which one pass
// holds all of: each plane's sample where the pixel's ray meets it inside the box, standing
// for its slab's length along the ray (the nearest and farthest planes for the partial slabs
// beyond them, as in plane_colour, so that the lengths add up to t1 - t0). Isosurfaces: the
// nearest plane first, each pair of consecutive samples from the entry through the planes to
// the exit bracketing a crossing, refined between them (iso_crossing).
fn pass_mode(pix: vec2<f32>, range: vec2<f32>) -> vec4<f32> {
    let r = pixel_ray(pix);
    if (!(r.t1 > r.t0)) {
        return vec4<f32>(0.0);
    }
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    let first = max(range.x, floor((e - r.t1 / r.inv_cos) / s - 0.5) - 1.0);
    let last = min(range.y - 1.0, ceil((e - r.t0 / r.inv_cos) / s - 0.5) + 1.0);
    if (MODE == MODE_ISOSURFACE) {
        var ta = r.t0;
        var fa = value_at(r, ta);
        // Higher k is nearer: from the nearest plane to the farthest, then the exit.
        var k = last;
        loop {
            var tb = r.t1;
            if (k >= first) {
                let tk = plane_depths(k).x * r.inv_cos;
                if (!(tk >= r.t0 && tk <= r.t1)) {
                    k -= 1.0;
                    continue;
                }
                tb = tk;
            }
            let fb = value_at(r, tb);
            let hit = iso_crossing(r.o_tex, r.d_tex, ta, fa, tb, fb);
            if (hit.x >= 0.0) {
                let grad = volume_gradient(r.o_tex + r.d_tex * hit.x);
                return iso_pixel(hit.x, shade(iso_colour(u32(hit.y)), grad, -r.d));
            }
            if (k < first) {
                break;
            }
            ta = tb;
            fa = fb;
            k -= 1.0;
        }
        return vec4<f32>(0.0);
    }
    if (MODE == MODE_AVERAGE) {
        // The trapezoid rule over the entry, the planes (near to far) and the exit: second
        // order, the end pieces included.
        var ta = r.t0;
        var fa = value_at(r, ta);
        var sum = 0.0;
        for (var k = last; k >= first; k -= 1.0) {
            let tk = plane_depths(k).x * r.inv_cos;
            if (!(tk >= ta && tk <= r.t1)) {
                continue;
            }
            let fb = value_at(r, tk);
            sum += 0.5 * (fa + fb) * (tk - ta);
            ta = tk;
            fa = fb;
        }
        sum += 0.5 * (fa + value_at(r, r.t1)) * (r.t1 - ta);
        return projection_pixel(Projection(0.0, sum, r.t1 - r.t0));
    }
    var p = projection_start();
    let h = s * r.inv_cos;
    var met = false;
    for (var k = first; k <= last; k += 1.0) {
        let d = plane_depths(k);
        let tk = d.x * r.inv_cos;
        if (!(tk >= r.t0 && tk <= r.t1)) {
            continue;
        }
        met = true;
        let lo = select(tk - 0.5 * h, r.t0, d.y * r.inv_cos < r.t0);
        let hi = select(tk + 0.5 * h, r.t1, d.z * r.inv_cos > r.t1);
        p = projection_add(p, value_at(r, tk), hi - lo);
        if (projection_done(p)) {
            break;
        }
    }
    // A ray through a corner of the box shorter than a slab may meet no plane: its piece
    // stands for itself, sampled at its midpoint (a projection shows the whole transfer
    // function there, where compositing would show a piece of negligible opacity).
    if (!met) {
        p = projection_add(p, value_at(r, 0.5 * (r.t0 + r.t1)), r.t1 - r.t0);
    }
    return projection_pixel(p);
}

// ---- Brick by brick (BRICKED; gpu::bricks::BrickFrames) ----
//
// Where a frame's bricks exceed what the atlas may hold, each brick is its own texture and
// its own pass, in visibility order: the pass composites, front to back and continuing from
// the image the bricks in front left (prev_image), the planes whose sample lies in its brick's
// core, each with the slab plane_colour gives it (the end pieces included; pre-integrated:
// brick_slab): the planes, their samples, lengths and order of one texture. Early termination
// is per sample, as the ray caster's.

fn brick_colour(frag: vec4<f32>) -> vec4<f32> {
    let start = bitcast<vec4<f32>>(textureLoad(prev_image, vec2<i32>(frag.xy), 0));
    let r = pixel_ray(frag.xy);
    if (start.a >= TERMINATION || !(r.t1 > r.t0)) {
        return start;
    }
    // The planes the ray meets inside the brick's core, widened by one on each side against
    // rounding (in_brick decides each sample).
    let tb = ray_box(
        r.o_tex,
        r.d_tex,
        max(vbrick.core_lo.xyz, vec3<f32>(0.0)),
        min(vbrick.core_hi.xyz, vec3<f32>(1.0)),
    );
    let ta = max(tb.x, r.t0);
    let tz = min(tb.y, r.t1);
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    let first = floor((e - tz / r.inv_cos) / s - 0.5) - 1.0;
    var k = ceil((e - ta / r.inv_cos) / s - 0.5) + 1.0;
    var acc = start;
    loop {
        if (k < first) {
            break;
        }
        let d = plane_depths(k);
        if (in_brick(r.o_tex + r.d_tex * (d.x * r.inv_cos))) {
            if (PREINTEGRATED) {
                acc = brick_slab(acc, r, d);
            } else {
                acc = acc + (1.0 - acc.a) * plane_colour_with_pieces(r, d);
            }
            if (acc.a >= TERMINATION) {
                break;
            }
        }
        k -= 1.0;
    }
    // The lone piece of a ray whose interval holds no plane (lone_piece_plane), in the brick
    // holding its midpoint.
    if (lone_piece_plane(r) > -1e29 && in_brick(r.o_tex + r.d_tex * (0.5 * (r.t0 + r.t1)))) {
        acc = acc + (1.0 - acc.a) * plane_piece(r, r.t0, r.t1);
    }
    return acc;
}

// Pre-integrated, brick by brick: acc with what plane k (depths d) owns along r composited
// behind it, front to back: the piece from the entry if it is the nearest plane inside the
// box, its slab to the farther plane (whose sample may lie in the next brick: the bricks'
// apron reaches a slab), the piece to the exit if it is the farthest.
fn brick_slab(acc: vec4<f32>, r: PixelRay, d: vec3<f32>) -> vec4<f32> {
    let ts = plane_ts(r, d);
    if (ts.z < 0.5) {
        return acc;
    }
    var out = acc;
    if (d.y * r.inv_cos < r.t0) {
        out = out + (1.0 - out.a) * plane_piece(r, r.t0, ts.x);
    }
    var back = 0.0;
    if (ts.y <= r.t1) {
        back = value_at(r, ts.y);
    }
    out = out + (1.0 - out.a) * plane_interior(r, ts, value_at(r, ts.x), back);
    if (ts.y > r.t1) {
        out = out + (1.0 - out.a) * plane_piece(r, ts.x, r.t1);
    }
    return out;
}

@fragment
fn fs_brick(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return brick_colour(frag);
}

@fragment
fn fs_brick_bits(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<u32> {
    return bitcast<vec4<u32>>(brick_colour(frag));
}
