// Shared WGSL for the methods that sample the volume as one 3D texture (ray casting and
// view-aligned slicing), assembled after common.wgsl by `src/shaders.rs`. Bindings 1 and 2 of
// group 1 hold the volume (normalised values) and its trilinear, clamp-to-edge sampler.

@group(1) @binding(1) var volume_tex: texture_3d<f32>;
@group(1) @binding(2) var volume_sampler: sampler;

// Trilinear sample at texture coordinates; textureSampleLevel so that ray-march loops with
// data-dependent exits stay valid everywhere.
fn sample_volume(tc: vec3<f32>) -> f32 {
    return textureSampleLevel(volume_tex, volume_sampler, tc, 0.0).r;
}

// Central differences one voxel apart along each axis, in normalised value per world unit
// (the unit of scene.params.y; the CPU reference works in data units, which differ by hi - lo).
// Twin of `Volume::gradient`.
fn volume_gradient(tc: vec3<f32>) -> vec3<f32> {
    let dx = vec3<f32>(1.0 / scene.dims.x, 0.0, 0.0);
    let dy = vec3<f32>(0.0, 1.0 / scene.dims.y, 0.0);
    let dz = vec3<f32>(0.0, 0.0, 1.0 / scene.dims.z);
    let g = vec3<f32>(
        sample_volume(tc + dx) - sample_volume(tc - dx),
        sample_volume(tc + dy) - sample_volume(tc - dy),
        sample_volume(tc + dz) - sample_volume(tc - dz),
    );
    return g / (2.0 * scene.spacing.xyz);
}
