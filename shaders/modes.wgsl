// The rendering modes (scene::mode::RenderMode), written once for every method that draws
// them: the ray caster, and both slicers in their one-pass form (every slice composited per
// fragment). Composite integrates; the projections keep one value per ray and map it through
// the transfer function at the end (its opacity is the pixel's, VTK's blend modes); the
// isosurface mode stops at the first crossing of any of the values in scene.iso.

const MODE_COMPOSITE: u32 = 0u;
const MODE_MAXIMUM: u32 = 1u;
const MODE_MINIMUM: u32 = 2u;
const MODE_AVERAGE: u32 = 3u;
const MODE_ISOSURFACE: u32 = 4u;
// RenderMode::pipeline_constant.
override MODE: u32 = 0u;
// Bisection steps that refine an isosurface crossing between the two samples that bracket it,
// before the final linear interpolation (0: the interpolation alone; Isosurface::refinement).
override ISO_REFINE: u32 = 4u;
// Corner c of the cell from voxel i0 to voxel i1 (bit a of c: the upper voxel along axis a):
// xyz its voxel, w its trilinear weight at the cell fraction f. What the label samplers
// (sample_volume, stack_label) read the 8 voxels around a sample by.
fn cell_corner(c: u32, i0: vec3<f32>, i1: vec3<f32>, f: vec3<f32>) -> vec4<f32> {
    let pick = vec3<bool>((c & 1u) != 0u, (c & 2u) != 0u, (c & 4u) != 0u);
    let w = select(1.0 - f, f, pick);
    return vec4<f32>(select(i0, i1, pick), w.x * w.y * w.z);
}

// The 8 voxels of a cell around a point: their label codes k and trilinear weights w (what
// volume_cell, stack_cell and overlay_at read).
struct LabelCell {
    k: array<f32, 8>,
    w: array<f32, 8>,
}

// The trilinearly interpolated indicator of label code `code` over the cell: the summed weight
// of its voxels holding it. Its gradient is the normal of that label's boundary (label maps
// shade by it; twin of scene::labels::indicator).
fn cell_indicator(cell: LabelCell, code: f32) -> f32 {
    var sum = 0.0;
    for (var c = 0u; c < 8u; c += 1u) {
        sum += select(0.0, cell.w[c], cell.k[c] == code);
    }
    return sum;
}

// The label of the 8 voxels around continuous voxel coordinate g (integer = voxel centre)
// whose trilinearly interpolated indicator is largest, ties to the smaller; `corner(i)` reads
// the normalised value of voxel i exactly (a filtered fetch at its centre, rounded to the
// label's code by the value span scene.mode.w). Returns the label normalised as samples are.
// Twin of scene::labels::label_sample.
fn label_winner(k: array<f32, 8>, w: array<f32, 8>) -> f32 {
    return winning_code(k, w) / max(scene.mode.w, 1.0);
}

// label_winner's label code (k's own units), not normalised.
fn winning_code(k: array<f32, 8>, w: array<f32, 8>) -> f32 {
    // Inside a region (the common case) all 8 agree.
    var uniform = true;
    for (var c = 1u; c < 8u; c += 1u) {
        uniform = uniform && k[c] == k[0];
    }
    if (uniform) {
        return k[0];
    }
    var best_w = -1.0;
    var best_k = 0.0;
    for (var a = 0u; a < 8u; a += 1u) {
        var sum = 0.0;
        for (var b = 0u; b < 8u; b += 1u) {
            sum += select(0.0, w[b], k[b] == k[a]);
        }
        if (sum > best_w || (sum == best_w && k[a] < best_k)) {
            best_w = sum;
            best_k = k[a];
        }
    }
    return best_k;
}

// The overlay's colour and extinction (OVERLAY; scene::overlay::Overlay::classify) at the
// volume's texture coordinates tc: the winning label of the 8 overlay voxels around the point
// (label_winner's rule), looked up in overlay_lut; zero outside the overlay's box or without
// an overlay.
fn overlay_at(tc: vec3<f32>) -> vec4<f32> {
    if (!OVERLAY) {
        return vec4<f32>(0.0);
    }
    let q = (scene.overlay * vec4<f32>(tc, 1.0)).xyz;
    if (any(q < vec3<f32>(0.0)) || any(q > vec3<f32>(1.0))) {
        return vec4<f32>(0.0);
    }
    let n = vec3<f32>(textureDimensions(overlay_tex));
    let g = clamp(q * n - 0.5, vec3<f32>(0.0), n - 1.0);
    let i0 = floor(g);
    let f = g - i0;
    let i1 = min(i0 + 1.0, n - 1.0);
    var cell: LabelCell;
    for (var c = 0u; c < 8u; c += 1u) {
        let p = cell_corner(c, i0, i1, f);
        cell.w[c] = p.w;
        cell.k[c] = f32(textureLoad(overlay_tex, vec3<u32>(p.xyz), 0).r);
    }
    let span = scene.overlay_params.x;
    let m = scene.overlay_params.y;
    let v = select(0.0, winning_code(cell.k, cell.w) / span, span > 0.0);
    let i = u32(round(clamp(v, 0.0, 1.0) * (m - 1.0)));
    return textureLoad(overlay_lut, vec2<u32>(min(i, u32(m) - 1u), 0u), 0);
}

// A projection in progress: the extremum so far, and for the mean the integral and length.
struct Projection {
    best: f32,
    sum: f32,
    len: f32,
}

// Normalised samples lie in [0, 1], so a maximum may start at 0 and a minimum at 1: the result
// is the same, and bricks bounded by 0 (1) can be leapt from the first sample on.
fn projection_start() -> Projection {
    return Projection(select(1.0, 0.0, MODE == MODE_MAXIMUM), 0.0, 0.0);
}

// p with the sample v standing for a length dt of the ray.
fn projection_add(p: Projection, v: f32, dt: f32) -> Projection {
    var out = p;
    if (MODE == MODE_MAXIMUM) {
        out.best = max(p.best, v);
    } else if (MODE == MODE_MINIMUM) {
        out.best = min(p.best, v);
    } else {
        out.sum = p.sum + v * dt;
        out.len = p.len + dt;
    }
    return out;
}

// Whether no later sample can change p (a maximum of 1, a minimum of 0).
fn projection_done(p: Projection) -> bool {
    return (MODE == MODE_MAXIMUM && p.best >= 1.0) || (MODE == MODE_MINIMUM && p.best <= 0.0);
}

// The pixel of a finished projection: the transfer function at the projected value,
// premultiplied, its opacity for the opacity unit distance used as the pixel's. A mean over no
// length (a ray that met no sample) is transparent.
fn projection_pixel(p: Projection) -> vec4<f32> {
    var value = p.best;
    if (MODE == MODE_AVERAGE) {
        if (!(p.len > 0.0)) {
            return vec4<f32>(0.0);
        }
        value = p.sum / p.len;
    }
    let s = tf_lookup(value);
    let a = opacity_from_extinction(s.a, scene.spacing.w);
    return vec4<f32>(s.rgb * a, a);
}

// The number of isosurface values, and value i (normalised).
fn iso_count() -> u32 {
    return u32(scene.mode.x);
}

fn iso_value(i: u32) -> f32 {
    return scene.iso[i / 4u][i % 4u];
}

// Whether the samples fa (front) and fb (back) bracket value iv: a sign change of f - iv, or
// the front sample on it.
fn brackets(fa: f32, fb: f32, iv: f32) -> bool {
    let ga = fa - iv;
    let gb = fb - iv;
    return ga == 0.0 || (ga < 0.0) != (gb < 0.0);
}

// The first crossing between samples (ta, fa) and (tb, fb) of the field along the ray o + t d
// (each method's own coordinates; `mode_field`, which each method's shader defines, samples
// it): for every value the two bracket, ISO_REFINE bisection steps of the field, then linear
// interpolation within the last bracket (with no steps, the pre-integrated-isosurface
// interpolation of Engel et al. 2001); the earliest of them. x the ray parameter (-1 where no
// value is bracketed), y the value's index.
fn iso_crossing(o: vec3<f32>, d: vec3<f32>, ta: f32, fa: f32, tb: f32, fb: f32) -> vec2<f32> {
    var best = vec2<f32>(-1.0, 0.0);
    for (var i = 0u; i < iso_count(); i += 1u) {
        let iv = iso_value(i);
        if (!brackets(fa, fb, iv)) {
            continue;
        }
        var t = ta;
        if (fa != iv) {
            var lo = ta;
            var hi = tb;
            var glo = fa - iv;
            var ghi = fb - iv;
            for (var s = 0u; s < ISO_REFINE; s += 1u) {
                let mid = 0.5 * (lo + hi);
                let gm = mode_field(o, d, mid) - iv;
                if ((gm < 0.0) == (glo < 0.0) && gm != 0.0) {
                    lo = mid;
                    glo = gm;
                } else {
                    hi = mid;
                    ghi = gm;
                }
            }
            t = lo;
            if (glo != ghi) {
                t = lo + (hi - lo) * clamp(glo / (glo - ghi), 0.0, 1.0);
            }
        }
        if (best.x < 0.0 || t < best.x) {
            best = vec2<f32>(t, f32(i));
        }
    }
    return best;
}

// The transfer function's colour at isosurface value `index`: the surface's colour.
fn iso_colour(index: u32) -> vec3<f32> {
    return tf_lookup(iso_value(index)).rgb;
}

// The pixel of a crossing at ray parameter t whose colour, shaded by the method at the
// crossing, is `shaded`: its depth (scene.mode.y), or the colour, opaque.
fn iso_pixel(t: f32, shaded: vec3<f32>) -> vec4<f32> {
    if (scene.mode.y > 0.5) {
        return vec4<f32>(vec3<f32>(t), 1.0);
    }
    return vec4<f32>(shaded, 1.0);
}
