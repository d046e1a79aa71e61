// Shared WGSL for the methods that sample the volume as one 3D texture (ray casting and
// view-aligned slicing), assembled after common.wgsl by `src/shaders.rs`. Bindings 1 and 2 of
// group 1 hold the volume (normalised values) and its trilinear, clamp-to-edge sampler.

@group(1) @binding(1) var volume_tex: texture_3d<f32>;
@group(1) @binding(2) var volume_sampler: sampler;

// The volume split into bricks (gpu::bricks): the bound texture is one brick, core plus apron,
// and a pass takes only the samples whose position lies in the core. Compiled in only for
// bricked volumes (llvmpipe runs both sides of a branch).
override BRICKED: bool = false;

// Keep in sync with `BrickUniforms` in src/gpu/bricks.rs.
struct VolumeBrick {
    // xyz: the core in the volume's texture coordinates, [core_lo, core_hi) per axis, +-1e30
    // at the volume's own faces; w unused.
    core_lo: vec4<f32>,
    core_hi: vec4<f32>,
    // xyz: the volume texel at the brick texture's first texel, and one over the brick
    // texture's texels (a power of two): volume coordinates tc are (tc * dims - origin) *
    // inv_texels in the brick's, exactly the texel position the whole texture would filter at
    // (the subtraction of a whole number and the power of two round nothing). inv_texels is
    // 0 along an axis the bricks do not split: the brick spans the volume there, and tc
    // stays. w unused.
    origin: vec4<f32>,
    inv_texels: vec4<f32>,
}

@group(1) @binding(4) var<uniform> vbrick: VolumeBrick;

// True where the sample at texture coordinates tc belongs to the bound brick (always without
// bricks): the faces two bricks share are the same f32 value in both, so every sample belongs
// to exactly one.
fn in_brick(tc: vec3<f32>) -> bool {
    if (!BRICKED) {
        return true;
    }
    return all(tc >= vbrick.core_lo.xyz) && all(tc < vbrick.core_hi.xyz);
}

// The volume as bricks packed into one atlas texture (gpu::bricks::GpuAtlas), each with a
// voxel of apron, found per sample through the page table: the methods sample, order and
// composite exactly as with one texture. Compiled in only for such volumes.
override ATLAS: bool = false;

// Keep in sync with `AtlasUniforms` in src/gpu/bricks.rs.
struct VolumeAtlas {
    // xyz: voxels of a brick's core; the last brick index; one over the atlas's texels.
    core: vec4<f32>,
    last: vec4<f32>,
    inv_atlas: vec4<f32>,
}

@group(1) @binding(5) var<uniform> vatlas: VolumeAtlas;
// Per brick: xyz what turns a volume texel position into the atlas's, w = 1; or, for a brick
// the atlas leaves out, x a value the transfer function makes transparent, w = 0.
@group(1) @binding(6) var page_table: texture_3d<f32>;

// The sample at texture coordinates of the whole volume: trilinear, or a label map's winning
// label (LABELS: label_winner over the 8 voxels around it, each read at its centre).
fn sample_volume(tc: vec3<f32>) -> f32 {
    if (LABELS) {
        let cell = volume_cell(tc);
        return label_winner(cell.k, cell.w);
    }
    return trilinear_volume(tc);
}

// A label map's 8 voxels around texture coordinates tc (LABELS): their label codes, each
// read at its centre, and their trilinear weights.
fn volume_cell(tc: vec3<f32>) -> LabelCell {
    let n = scene.dims.xyz;
    let g = clamp(tc * n - 0.5, vec3<f32>(0.0), n - 1.0);
    let i0 = floor(g);
    let f = g - i0;
    let i1 = min(i0 + 1.0, n - 1.0);
    var cell: LabelCell;
    for (var c = 0u; c < 8u; c += 1u) {
        let q = cell_corner(c, i0, i1, f);
        cell.w[c] = q.w;
        cell.k[c] = round(trilinear_volume((q.xyz + 0.5) / n) * scene.mode.w);
    }
    return cell;
}

// Trilinear sample at texture coordinates of the whole volume; textureSampleLevel so that
// ray-march loops with data-dependent exits stay valid everywhere.
fn trilinear_volume(tc: vec3<f32>) -> f32 {
    if (ATLAS) {
        // Clamped to the outermost voxel centres, which is what clamp-to-edge filtering
        // reads beyond them; the position's brick then holds its trilinear reach.
        let p = clamp(tc * scene.dims.xyz, vec3<f32>(0.5), scene.dims.xyz - 0.5);
        let b = min(floor(p / vatlas.core.xyz), vatlas.last.xyz);
        let page = textureLoad(page_table, vec3<i32>(b), 0);
        let v = textureSampleLevel(
            volume_tex,
            volume_sampler,
            (p + page.xyz) * vatlas.inv_atlas.xyz,
            0.0,
        ).r;
        return select(page.x, texel_value(v), page.w > 0.5);
    }
    var c = tc;
    if (BRICKED) {
        let inside = (tc * scene.dims.xyz - vbrick.origin.xyz) * vbrick.inv_texels.xyz;
        c = select(tc, inside, vbrick.inv_texels.xyz > vec3<f32>(0.0));
    }
    return texel_value(textureSampleLevel(volume_tex, volume_sampler, c, 0.0).r);
}

// Central differences one voxel apart along each axis, in normalised value per world unit
// (the unit of scene.params.y; the CPU reference works in data units, which differ by hi - lo).
// Twin of `Volume::gradient`.
fn volume_gradient(tc: vec3<f32>) -> vec3<f32> {
    let dx = vec3<f32>(1.0 / scene.dims.x, 0.0, 0.0);
    let dy = vec3<f32>(0.0, 1.0 / scene.dims.y, 0.0);
    let dz = vec3<f32>(0.0, 0.0, 1.0 / scene.dims.z);
    var g: vec3<f32>;
    if (LABELS) {
        // A label map: the gradient of the winning label's indicator (its boundary's normal;
        // scene::labels::indicator_gradient), in indicator units per world unit.
        let here = volume_cell(tc);
        let code = winning_code(here.k, here.w);
        g = vec3<f32>(
            cell_indicator(volume_cell(tc + dx), code) - cell_indicator(volume_cell(tc - dx), code),
            cell_indicator(volume_cell(tc + dy), code) - cell_indicator(volume_cell(tc - dy), code),
            cell_indicator(volume_cell(tc + dz), code) - cell_indicator(volume_cell(tc - dz), code),
        );
    } else {
        g = vec3<f32>(
            sample_volume(tc + dx) - sample_volume(tc - dx),
            sample_volume(tc + dy) - sample_volume(tc - dy),
            sample_volume(tc + dz) - sample_volume(tc - dz),
        );
    }
    // Capped at the clipping planes (capped_gradient), at the sample's box-frame position.
    let p = scene.box_min.xyz + tc * (scene.box_max.xyz - scene.box_min.xyz);
    return capped_gradient(g / (2.0 * scene.spacing.xyz), p);
}

// The vertex stages of brick-by-brick passes (gpu::bricks::BrickFrames), for the ray caster and
// view-aligned slicing alike: the whole image, or a brick's screen footprint (NDC;
// gpu::composite::footprint_of_box), so that a pass draws only where its brick may add
// something (and the brick before it).
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen_vertex(i);
}

@vertex
fn vs_footprint(@location(0) ndc: vec2<f32>) -> @builtin(position) vec4<f32> {
    return vec4<f32>(ndc, 0.0, 1.0);
}
