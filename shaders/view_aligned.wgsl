// View-aligned slicing: proxy polygons perpendicular to the view direction, built on the CPU
// (src/proxy.rs), drawn back to front and blended with premultiplied "over" (One,
// OneMinusSrcAlpha). Each fragment samples the one 3D texture where its pixel's ray meets its
// plane, and gives the sample the opacity of the ray's part of the slab the plane stands for.

// Keep in sync with `ViewAlignedUniforms` in src/view_aligned.rs.
// Shading code compiled in or out per pipeline (llvmpipe executes masked branches).
override SHADING: bool = true;

struct ViewAligned {
    // x: plane spacing s (world units, along forward); y: depth of the lattice anchor (the
    // box vertex farthest from the eye, along forward from the eye); z: 1 when per-fragment
    // opacity correction is on; w: unused.
    params: vec4<f32>,
}

@group(1) @binding(0) var<uniform> va: ViewAligned;

struct SliceVertex {
    @builtin(position) clip: vec4<f32>,
    // Lattice index k of the plane: its depth is anchor - (k + 0.5) s.
    @location(0) @interpolate(flat) index: f32,
}

// xyz: world position on the polygon (slightly enlarged, see src/view_aligned.rs); w: k.
@vertex
fn vs_slice(@location(0) v: vec4<f32>) -> SliceVertex {
    var out: SliceVertex;
    out.clip = scene.view_proj * vec4<f32>(v.xyz, 1.0);
    out.index = v.w;
    return out;
}

@fragment
fn fs_slice(in: SliceVertex) -> @location(0) vec4<f32> {
    // The pixel's own ray, built exactly as raycast.wgsl and CameraFrame::ray build it (pixel
    // centre, origin on the near plane), so every plane a pixel sees uses the same ray and the
    // same box interval [t0, t1].
    let ndc = vec2<f32>(
        2.0 * in.clip.x / scene.params.z - 1.0,
        1.0 - 2.0 * in.clip.y / scene.params.w,
    );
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
    let tb = ray_box(o, d, scene.box_min.xyz, scene.box_max.xyz);
    let t0 = max(tb.x, 0.0);
    let t1 = tb.y;

    // Plane j meets the ray at t(j) = (depth_j - near) / cos(phi); the same expression for k
    // and its neighbours keeps the decisions below consistent between fragments of one pixel.
    let s = va.params.x;
    let anchor = va.params.y;
    let cos_phi = dot(d, fwd);
    let k = in.index;
    let tk = (anchor - (k + 0.5) * s - near) / cos_phi;
    // Slop: the polygon is rasterised slightly enlarged; only planes the ray meets inside the
    // box count.
    if (!(tk >= t0 && tk <= t1)) {
        discard;
    }
    // The slab of plane k spans h = s / cos(phi) along this ray. The nearest and farthest
    // planes the ray meets inside the box also take the partial slabs beyond them, whose own
    // planes it meets outside the box (or before the near plane), so the lengths of one ray's
    // fragments add up to exactly t1 - t0.
    let h = s / cos_phi;
    let t_front = (anchor - (k + 1.5) * s - near) / cos_phi;
    let t_back = (anchor - (k - 0.5) * s - near) / cos_phi;
    let lo = select(tk - 0.5 * h, t0, t_front < t0);
    let hi = select(tk + 0.5 * h, t1, t_back > t1);
    var dt = hi - lo;
    if (va.params.z < 0.5) {
        // No correction: as if every ray crossed the slabs head-on (interior slabs get s).
        dt = dt * cos_phi;
    }
    let p = o + d * tk;
    let tc = world_to_tex(p);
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
