// The GPU ray caster (image order): one full-screen triangle, one ray per fragment, marched
// front to back in f32 inside the shader. Sample placement follows the CPU reference exactly:
// the ray is cut into segments of length h from its entry t0, the last one shortened to end at
// the exit t1, each sampled at its midpoint with the opacity of its actual length.

// Keep in sync with `RaycastUniforms` in src/raycast.rs.
// Optional code compiled in or out per pipeline: llvmpipe executes both sides of a branch
// under a mask, even when the condition is uniform, so a disabled option still costs its work.
override SHADING: bool = true;
override SKIPPING: bool = true;
override JITTER: bool = false;
// The rendering mode is modes.wgsl's MODE (and ISO_REFINE).

struct Raycast {
    // x: early-termination opacity (> 1 disables it); w: brick edge in voxels; y, z: unused
    // (jitter and skipping are the JITTER and SKIPPING overrides).
    opts: vec4<f32>,
    // xyz: bricks along each axis; w: unused.
    bricks: vec4<f32>,
}

@group(1) @binding(0) var<uniform> rc: Raycast;
// One texel per brick: 0 where some sample inside the brick may be visible; d >= 1 where the
// transfer function is transparent on the value range (apron included) of every brick within
// Chebyshev distance d - 1 of it (raycast::skip_distances), so every sample in that cube of
// bricks has zero opacity.
@group(1) @binding(3) var occupancy: texture_3d<u32>;
// Bricked volumes (BRICKED): what the bricks in front of this one left in each pixel, as f32
// bit patterns; the march continues from it (an unused texel without bricks).
@group(2) @binding(0) var carry_image: texture_2d<u32>;

// What the passes of the bricks in front left at this pixel (nothing without bricks).
fn carried(frag: vec4<f32>) -> vec4<f32> {
    if (!BRICKED) {
        return vec4<f32>(0.0);
    }
    return bitcast<vec4<f32>>(textureLoad(carry_image, vec2<i32>(frag.xy), 0));
}

// The lattice indices a bricked pass may find in its brick along the ray o + t d (texture
// coordinates), for samples at t0 + (k + phase) h: from the brick's core entry and exit,
// widened by a sample on each side against rounding (in_brick decides each sample).
// Everything without bricks.
fn brick_indices(o: vec3<f32>, d: vec3<f32>, t0: f32, h: f32, phase: f32, n: u32) -> vec2<u32> {
    if (!BRICKED) {
        return vec2<u32>(0u, n);
    }
    let tb = ray_box(
        o,
        d,
        max(vbrick.core_lo.xyz, vec3<f32>(0.0)),
        min(vbrick.core_hi.xyz, vec3<f32>(1.0)),
    );
    let lo = clamp(floor((tb.x - t0) / h - phase) - 1.0, 0.0, f32(n));
    let hi = clamp(ceil((tb.y - t0) / h - phase) + 2.0, 0.0, f32(n));
    return vec2<u32>(u32(lo), u32(hi));
}

// PCG hash of the pixel, mapped to [0, 1).
fn pixel_hash(p: vec2<u32>) -> f32 {
    var v = p.x * 1973u + p.y * 9277u + 26699u;
    v = v * 747796405u + 2891336453u;
    let w = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    return f32((w >> 22u) ^ w) * (1.0 / 4294967296.0);
}

@fragment
fn fs_raycast(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return march(frag);
}

// The same colour into an rgba32uint target holding f32 bit patterns (rgba32float where the
// device cannot render it, see gpu::Target).
@fragment
fn fs_raycast_bits(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<u32> {
    return bitcast<vec4<u32>>(march(frag));
}

// Where the ray o + t d (texture coordinates; inv_d its guarded reciprocal) leaves the empty
// cube of bricks around the sample at tc, or -3e38 where the sample's brick may be visible.
// Every brick within Chebyshev distance dist - 1 of the sample's brick b is empty, so is the
// cube of them around b (bricks past the grid lie outside the box, where no sample is taken).
fn empty_cube_exit(
    tc: vec3<f32>,
    o: vec3<f32>,
    inv_d: vec3<f32>,
    nb: vec3<i32>,
    bricks_per_tex: vec3<f32>,
    brick_tex: vec3<f32>,
) -> f32 {
    let b = clamp(vec3<i32>(floor(tc * bricks_per_tex)), vec3<i32>(0), nb - vec3<i32>(1));
    let dist = textureLoad(occupancy, b, 0).r;
    if (dist == 0u) {
        return -3e38;
    }
    let r = f32(dist - 1u);
    let lo = (vec3<f32>(b) - r) * brick_tex;
    let hi = (vec3<f32>(b) + (r + 1.0)) * brick_tex;
    let e = max((lo - o) * inv_d, (hi - o) * inv_d);
    return min(min(e.x, e.y), e.z);
}

fn march(frag: vec4<f32>) -> vec4<f32> {
    // frag.xy is the pixel centre (x + 0.5, y + 0.5), y down: the convention of CameraFrame::ray.
    let ndc = vec2<f32>(
        2.0 * frag.x / scene.params.z - 1.0,
        1.0 - 2.0 * frag.y / scene.params.w,
    );
    // Columns 0 and 1 of inv_view_proj are the image-plane axes scaled to the half extent of
    // the view (right * half_width, up * half_height; per unit distance for perspective), so
    // this is CameraFrame::ray term by term. Unprojecting points instead would lose the
    // direction to f32 cancellation: with the default near plane of a thousandth of the
    // radius it is off by ~2e-4 rad.
    let m = scene.inv_view_proj;
    let across = ndc.x * m[0].xyz + ndc.y * m[1].xyz;
    let eye = scene.eye.xyz;
    let fwd = scene.forward.xyz;
    let near = scene.forward.w;
    var o: vec3<f32>;
    var d: vec3<f32>;
    if (scene.eye.w > 0.5) {
        d = normalize(fwd + across);
        o = eye + d * (near / dot(d, fwd));
    } else {
        d = fwd;
        o = eye + across + fwd * near;
    }

    let bmin = scene.box_min.xyz;
    let bmax = scene.box_max.xyz;
    let tb = ray_box(o, d, bmin, bmax);
    // Rays start on the near plane: a camera inside the box sees from there on; the clipping
    // planes cut the interval before the lattice is placed on it (scene::clip).
    let cut = clip_interval(o, d, vec2<f32>(max(tb.x, 0.0), tb.y));
    let t0 = cut.x;
    let t1 = cut.y;
    let start = carried(frag);
    if (!(t1 > t0) || start.a >= rc.opts.x) {
        return start;
    }
    // The march runs in texture coordinates (the box is [0, 1]^3 there): the same ray
    // parameter t, without a world-to-texture division per step.
    let size = bmax - bmin;
    let o_tex = (o - bmin) / size;
    let d_tex = d / size;

    let h = scene.box_max.w;
    var jit = 0.0;
    if (JITTER) {
        jit = pixel_hash(vec2<u32>(frag.xy));
    }
    // Segment k spans [t0 + (k - jit) h, t0 + (k + 1 - jit) h] clipped to [t0, t1].
    let n = u32(ceil((t1 - t0) / h + jit));
    let threshold = rc.opts.x;
    // Bricks per unit of texture coordinate, the brick edge in texture coordinates, and the
    // reciprocal direction for the exit of a skipped brick (ray_box's guard against 1/0).
    let nb = vec3<i32>(rc.bricks.xyz);
    let bricks_per_tex = scene.dims.xyz / rc.opts.w;
    let brick_tex = rc.opts.w / scene.dims.xyz;
    let tiny = vec3<f32>(1e-30);
    let inv_d = 1.0 / select(d_tex, tiny, abs(d_tex) < tiny);

    if (MODE == MODE_ISOSURFACE) {
        return march_iso(o_tex, d_tex, d, t0, t1, h, jit, n, inv_d);
    }
    if (MODE != MODE_COMPOSITE) {
        return march_projection(o_tex, d_tex, t0, t1, h, jit, n, inv_d);
    }
    if (PREINTEGRATED) {
        return march_slabs(o_tex, d_tex, d, t0, t1, h, jit, inv_d, start);
    }

    // Bricked, the march continues what the bricks in front left, over the segments whose
    // midpoint lies in this brick: the same arithmetic in the same order as one texture.
    var color = start.rgb;
    var alpha = start.a;
    let span = brick_indices(o_tex, d_tex, t0, h, 0.5 - jit, n);
    var k = span.x;
    loop {
        if (k >= span.y) {
            break;
        }
        let ta = max(t0, t0 + (f32(k) - jit) * h);
        let tz = min(t1, t0 + (f32(k) + 1.0 - jit) * h);
        let dt = tz - ta;
        let tm = 0.5 * (ta + tz);
        let tc = o_tex + d_tex * tm;
        if (!in_brick(tc)) {
            k += 1u;
            continue;
        }
        if (SKIPPING) {
            let t_exit = empty_cube_exit(tc, o_tex, inv_d, nb, bricks_per_tex, brick_tex);
            if (t_exit > -1e30) {
                // Every midpoint before the cube's exit lies in it and contributes exactly
                // zero: jump to the first midpoint past it, staying on the lattice. The apron
                // covers half a voxel beyond each brick, so rounding at the exit is harmless.
                let next = ceil((t_exit - t0) / h + jit - 0.5 - 1e-3);
                k = u32(clamp(next, f32(k + 1u), f32(n)));
                continue;
            }
        }
        if (dt > 0.0) {
            let v = sample_volume(tc);
            let s = tf_lookup(v);
            let ov = overlay_at(tc);
            // Off: every segment counts as the sample distance, the shortened last one too.
            let a = opacity_from_extinction(s.a + ov.a, select(dt, h, OPACITY_CORRECTION == CORRECTION_OFF));
            if (a > 0.0) {
                var c = s.rgb;
                if (SHADING && scene.params.x > 0.5 && s.a > 0.0) {
                    // Rays pass through the eye (or are parallel), so -d points at it.
                    c = shade(c, volume_gradient(tc), -d);
                }
                // The overlay (unshaded) in the same medium (scene::overlay).
                c = mix_media(vec4<f32>(c, s.a), ov).rgb;
                let w = a * (1.0 - alpha);
                color += c * w;
                alpha += w;
                if (alpha >= threshold) {
                    break;
                }
            }
        }
        k += 1u;
    }
    return vec4<f32>(color, alpha);
}

// The post-classified piece [ta, tz] of the ray (texture coordinates o + t dt, world direction
// d): classified at its midpoint with the opacity of its length, premultiplied.
fn piece(o: vec3<f32>, dt: vec3<f32>, d: vec3<f32>, ta: f32, tz: f32) -> vec4<f32> {
    let len = tz - ta;
    if (!(len > 0.0)) {
        return vec4<f32>(0.0);
    }
    let tc = o + dt * (0.5 * (ta + tz));
    let s = tf_lookup(sample_volume(tc));
    let ov = overlay_at(tc);
    let a = opacity_from_extinction(s.a + ov.a, len);
    if (!(a > 0.0)) {
        return vec4<f32>(0.0);
    }
    var c = s.rgb;
    if (SHADING && scene.params.x > 0.5 && s.a > 0.0) {
        c = shade(c, volume_gradient(tc), -d);
    }
    c = mix_media(vec4<f32>(c, s.a), ov).rgb;
    return vec4<f32>(c * a, a);
}

// Pre-integrated classification (scene::preintegration, the CPU reference's
// integrate_slabs): samples at t0 + (k + phase) h inside [t0, t1] (phase 1/2 without jitter:
// the post-classified midpoints), the exact slab between each two consecutive ones from the
// table, the pieces before the first and after the last post-classified. With skipping, a
// sample in a brick whose skip distance is non-zero starts a slab that adds nothing (the
// occupancy is classified over the hull of the ranges a slab can reach), and so does every
// sample up to the empty cube's exit: the march leaps to the first sample past it, rounding to
// the near side.
fn march_slabs(
    o: vec3<f32>,
    dt: vec3<f32>,
    d: vec3<f32>,
    t0: f32,
    t1: f32,
    h: f32,
    jit: f32,
    inv_d: vec3<f32>,
    start: vec4<f32>,
) -> vec4<f32> {
    let phase = fract(0.5 - jit);
    let len = t1 - t0;
    // Bricked, each piece and slab belongs to the brick of its midpoint (pieces) or front
    // sample (slabs), and the march continues what the bricks in front left.
    if (len < phase * h) {
        if (!in_brick(o + dt * (0.5 * (t0 + t1)))) {
            return start;
        }
        return start + (1.0 - start.a) * piece(o, dt, d, t0, t1);
    }
    let n = u32(floor(len / h - phase)) + 1u;
    let threshold = rc.opts.x;
    var acc = start;
    let first = t0 + phase * h;
    if (in_brick(o + dt * (0.5 * (t0 + first)))) {
        acc = acc + (1.0 - acc.a) * piece(o, dt, d, t0, first);
        if (acc.a >= threshold) {
            return acc;
        }
    }
    let nb = vec3<i32>(rc.bricks.xyz);
    let bricks_per_tex = scene.dims.xyz / rc.opts.w;
    let brick_tex = rc.opts.w / scene.dims.xyz;
    let span = brick_indices(o, dt, t0, h, phase, n);
    var k = span.x;
    var front = sample_volume(o + dt * (t0 + (f32(k) + phase) * h));
    loop {
        if (k + 1u >= min(n, span.y + 1u)) {
            break;
        }
        let ta = t0 + (f32(k) + phase) * h;
        if (!in_brick(o + dt * ta)) {
            k += 1u;
            front = sample_volume(o + dt * (t0 + (f32(k) + phase) * h));
            continue;
        }
        if (SKIPPING) {
            let t_exit = empty_cube_exit(o + dt * ta, o, inv_d, nb, bricks_per_tex, brick_tex);
            if (t_exit > -1e30) {
                let next = ceil((t_exit - t0) / h - phase - 1e-3);
                k = u32(clamp(next, f32(k + 1u), f32(n - 1u)));
                front = sample_volume(o + dt * (t0 + (f32(k) + phase) * h));
                continue;
            }
        }
        let tb = t0 + (f32(k + 1u) + phase) * h;
        let back = sample_volume(o + dt * tb);
        let slab = preint_slab(front, back, h);
        front = back;
        if (slab.a > 0.0) {
            var c = slab.rgb;
            if (SHADING && scene.params.x > 0.5) {
                c = shade(c, volume_gradient(o + dt * (0.5 * (ta + tb))), -d);
            }
            acc += (1.0 - acc.a) * vec4<f32>(c * slab.a, slab.a);
            if (acc.a >= threshold) {
                return acc;
            }
        }
        k += 1u;
    }
    let last = t0 + (f32(n - 1u) + phase) * h;
    if (!in_brick(o + dt * (0.5 * (last + t1)))) {
        return acc;
    }
    return acc + (1.0 - acc.a) * piece(o, dt, d, last, t1);
}

// The projections (maximum, minimum, average) of the field sampled at the segments' midpoints
// (the composite lattice), the projected value mapped through the transfer function: its
// opacity is the pixel's (VTK's blend modes). One texture only (no bricks).
fn march_projection(
    o: vec3<f32>,
    dt: vec3<f32>,
    t0: f32,
    t1: f32,
    h: f32,
    jit: f32,
    n: u32,
    inv_d: vec3<f32>,
) -> vec4<f32> {
    var p = projection_start();
    let nb = vec3<i32>(rc.bricks.xyz);
    let bricks_per_tex = scene.dims.xyz / rc.opts.w;
    let brick_tex = rc.opts.w / scene.dims.xyz;
    var k = 0u;
    loop {
        if (k >= n) {
            break;
        }
        let ta = max(t0, t0 + (f32(k) - jit) * h);
        let tz = min(t1, t0 + (f32(k) + 1.0 - jit) * h);
        if (!(tz > ta)) {
            k += 1u;
            continue;
        }
        let tc = o + dt * (0.5 * (ta + tz));
        if (SKIPPING && MODE != MODE_AVERAGE) {
            // The occupancy texture holds each brick's value bound in 255ths (from above for
            // a maximum, from below for a minimum; gpu::occupancy::BrickGrid::value_bounds).
            let b = clamp(vec3<i32>(floor(tc * bricks_per_tex)), vec3<i32>(0), nb - vec3<i32>(1));
            let q = f32(textureLoad(occupancy, b, 0).r) / 255.0;
            if (select(q >= p.best, q <= p.best, MODE == MODE_MAXIMUM)) {
                let lo = vec3<f32>(b) * brick_tex;
                let e = max((lo - o) * inv_d, (lo + brick_tex - o) * inv_d);
                let t_exit = min(min(e.x, e.y), e.z);
                let next = ceil((t_exit - t0) / h + jit - 0.5 - 1e-3);
                k = u32(clamp(next, f32(k + 1u), f32(n)));
                continue;
            }
        }
        p = projection_add(p, sample_volume(tc), tz - ta);
        if (projection_done(p)) {
            break;
        }
        k += 1u;
    }
    return projection_pixel(p);
}

// The field along the ray o + t d (texture coordinates), for modes.wgsl.
fn mode_field(o: vec3<f32>, d: vec3<f32>, t: f32) -> f32 {
    return sample_volume(o + d * t);
}

// The first isosurface crossing along the ray: samples at the entry t0, at the segments'
// midpoints (the composite lattice) and at the exit t1, each pair that brackets a value refined
// (modes.wgsl's iso_crossing). With skipping, a brick whose value range (apron included) holds no isosurface
// value holds no crossing, nor does the empty cube of such bricks around it (on one side of
// every value throughout, by continuity): the march takes the sample where it meets the cube,
// leaps to the last lattice point inside it and goes on from there, so that every bracket it
// tests is one it would have tested without skipping, and the image is the same.
fn march_iso(
    o: vec3<f32>,
    dt: vec3<f32>,
    d: vec3<f32>,
    t0: f32,
    t1: f32,
    h: f32,
    jit: f32,
    n: u32,
    inv_d: vec3<f32>,
) -> vec4<f32> {
    let nb = vec3<i32>(rc.bricks.xyz);
    let bricks_per_tex = scene.dims.xyz / rc.opts.w;
    let brick_tex = rc.opts.w / scene.dims.xyz;
    var ta = t0;
    var fa = sample_volume(o + dt * t0);
    var hit = vec2<f32>(-1.0, 0.0);
    var k = 0u;
    // Lattice points 0..n-1 are the midpoints; point n is the exit.
    loop {
        if (k > n) {
            break;
        }
        var tb = t1;
        if (k < n) {
            let lo = max(t0, t0 + (f32(k) - jit) * h);
            let hi = min(t1, t0 + (f32(k) + 1.0 - jit) * h);
            tb = 0.5 * (lo + hi);
        }
        let fb = sample_volume(o + dt * tb);
        hit = iso_crossing(o, dt, ta, fa, tb, fb);
        if (hit.x >= 0.0) {
            break;
        }
        ta = tb;
        fa = fb;
        k += 1u;
        if (SKIPPING && k < n) {
            let t_exit = empty_cube_exit(o + dt * tb, o, inv_d, nb, bricks_per_tex, brick_tex);
            if (t_exit > -1e30) {
                // The last midpoint before the cube's exit (still inside it), as the next
                // bracket's front sample.
                let last = floor((t_exit - t0) / h + jit - 0.5 - 1e-3);
                let j = u32(clamp(last, f32(k - 1u), f32(n - 1u)));
                if (j + 1u > k) {
                    let lo = max(t0, t0 + (f32(j) - jit) * h);
                    let hi = min(t1, t0 + (f32(j) + 1.0 - jit) * h);
                    ta = 0.5 * (lo + hi);
                    fa = sample_volume(o + dt * ta);
                    k = j + 1u;
                }
            }
        }
    }
    if (hit.x < 0.0) {
        return vec4<f32>(0.0);
    }
    let grad = volume_gradient(o + dt * hit.x);
    return iso_pixel(hit.x, shade(iso_colour(u32(hit.y)), grad, -d));
}
