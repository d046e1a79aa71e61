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

struct ViewAligned {
    // x: plane spacing s (world units, along forward); y: depth of the lattice anchor (the
    // box vertex farthest from the eye, along forward from the eye); z: 1 when per-fragment
    // opacity correction is on; w: unused.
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
}

@group(1) @binding(0) var<uniform> va: ViewAligned;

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
    let s = va.params.x;
    let e = va.params.y - scene.forward.w;
    out.depths = vec3<f32>(e - (v.w + 0.5) * s, e - (v.w + 1.5) * s, e - (v.w - 0.5) * s);
    return out;
}

@fragment
fn fs_slice(in: SliceVertex) -> @location(0) vec4<f32> {
    // The pixel's own ray, built from its centre and uniforms only (as raycast.wgsl and
    // CameraFrame::ray build it, origin on the near plane), so every plane a pixel sees uses
    // the same ray and the same box interval [t0, t1]. Texture coordinates throughout: the
    // box is [0, 1]^3 there and the ray keeps its parameter t.
    let pix = in.clip.xy;
    let ray = va.ray0.xyz + pix.x * va.ray_dx.xyz + pix.y * va.ray_dy.xyz;
    var o_tex: vec3<f32>;
    var d_tex: vec3<f32>;
    var inv_dir: vec3<f32>;
    // 1 / cos(phi), the ray's angle to forward: planes are met at depth / cos(phi).
    var inv_cos = 1.0;
    var d = scene.forward.xyz;
    if (PERSPECTIVE) {
        d = normalize(ray);
        inv_cos = 1.0 / dot(d, scene.forward.xyz);
        let o = scene.eye.xyz + d * (scene.forward.w * inv_cos);
        o_tex = (o - scene.box_min.xyz) * va.inv_size.xyz;
        d_tex = d * va.inv_size.xyz;
        let tiny = vec3<f32>(1e-30);
        inv_dir = 1.0 / select(d_tex, tiny, abs(d_tex) < tiny);
    } else {
        o_tex = ray;
        d_tex = va.dir_tex.xyz;
        inv_dir = va.inv_dir.xyz;
    }
    let ta = -o_tex * inv_dir;
    let tb = (vec3<f32>(1.0) - o_tex) * inv_dir;
    let lo3 = min(ta, tb);
    let hi3 = max(ta, tb);
    // Rays start on the near plane (t = 0): a camera inside the box sees from there on.
    let t0 = max(max(max(lo3.x, lo3.y), lo3.z), 0.0);
    let t1 = min(min(hi3.x, hi3.y), hi3.z);

    let tk = in.depths.x * inv_cos;
    // Slop: the polygon is rasterised slightly enlarged; only planes the ray meets inside the
    // box count.
    if (!(tk >= t0 && tk <= t1)) {
        discard;
    }
    // The slab of plane k spans h = s / cos(phi) along this ray. The nearest and farthest
    // planes the ray meets inside the box also take the partial slabs beyond them, whose own
    // planes it meets outside the box (or before the near plane), so the lengths of one ray's
    // fragments add up to exactly t1 - t0.
    let s = va.params.x;
    let h = s * inv_cos;
    let t_front = in.depths.y * inv_cos;
    let t_back = in.depths.z * inv_cos;
    let lo = select(tk - 0.5 * h, t0, t_front < t0);
    let hi = select(tk + 0.5 * h, t1, t_back > t1);
    var dt = hi - lo;
    if (va.params.z < 0.5) {
        // No correction: as if every ray crossed the slabs head-on (interior slabs get s).
        dt = dt / inv_cos;
    }
    let tc = o_tex + d_tex * tk;
    let v = sample_volume(tc);
    let cs = tf_lookup(v);
    let a = opacity_from_extinction(cs.a, dt);
    if (!(a > 0.0)) {
        discard;
    }
    var c = cs.rgb;
    if (SHADING && scene.params.x > 0.5) {
        c = shade(c, volume_gradient(tc), -d);
    }
    return vec4<f32>(c * a, a);
}
