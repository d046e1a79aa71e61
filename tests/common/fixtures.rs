//! Scenes, volumes and data paths that several test files use.

use std::sync::Arc;

use volslice::gpu::bricks::Bricking;
use volslice::gpu::FormatChoice;
use volslice::methods::axis_aligned::AxisAlignedOptions;
use volslice::methods::raycast::RaycastOptions;
use volslice::methods::view_aligned::ViewAlignedOptions;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, ControlPoint, Light, ScalarData, Scene, TransferFunction, Volume};

/// The MRI head in `../shared/data` (u8, 2 x 2 x 3 mm voxels).
pub(crate) const MRI_HEAD: &str = "KmeansTest_T1UCharRaw.nii.gz";
/// A small anisotropic volume in `../shared/data`: 58 x 58 x 24 i16 voxels of 4 x 4 x 5 mm.
pub(crate) const ANISO_VOX: &str = "aniso_vox.nii.gz";

/// `../shared/data/<name>`; panics when it is missing (declare the test with
/// `.needs_data(name)`, so that it is ignored there instead).
pub(crate) fn data_path(name: &str) -> std::path::PathBuf {
    super::harness::shared_data(name)
        .unwrap_or_else(|| panic!("../shared/data/{name} is missing (declare needs_data)"))
}

/// The MRI head with its default (`mri`) preset, seen from `camera`.
pub(crate) fn mri_head(camera: Camera) -> Scene {
    let v = volslice::io::read_volume(data_path(MRI_HEAD)).expect("the shared MRI head loads");
    let tf = volslice::scene::transfer::presets::for_volume(&v);
    Scene::new(Arc::new(v), tf).with_camera(camera)
}

/// Phantom `p` at `n`^3 with its default transfer function, seen from `camera`.
pub(crate) fn phantom_scene(p: Phantom, n: u32, camera: Camera) -> Scene {
    Scene::new(p.volume(n).unwrap(), p.transfer_function()).with_camera(camera)
}

/// The label-map phantom at `n` as a label map, in its default colours, seen from `camera`.
pub(crate) fn label_map_scene(n: u32, camera: Camera) -> Scene {
    let v = Phantom::LabelMap.volume(n).unwrap();
    let table = volslice::scene::labels::LabelTable::default_for(&v).unwrap();
    let v = v
        .with_kind(volslice::scene::labels::VolumeKind::Labels)
        .unwrap();
    Scene::new(v, table.transfer_function().unwrap()).with_camera(camera)
}

/// A cost model for `ctx`'s adapter in which every method and classification costs the same
/// per sample, except those `cheap` picks, which cost a tenth. The costs are far above what
/// probes measure, so every candidate's probe efficiency is clamped alike
/// (`quality::MIN_EFFICIENCY`) and the order stays the model's.
pub(crate) fn cost_model(
    ctx: &volslice::gpu::GpuContext,
    cheap: impl Fn(volslice::Method, volslice::scene::preintegration::Classification) -> bool,
) -> volslice::quality::CostModel {
    use volslice::quality::{CostLine, CostModel, CLASSIFICATIONS, METHODS};
    let mut lines = Vec::new();
    for m in METHODS {
        for c in CLASSIFICATIONS {
            let k = if cheap(m, c) { 0.1 } else { 1.0 };
            lines.push(CostLine {
                method: m.name().into(),
                classification: c.name().into(),
                a_ms: 1.0,
                ms_per_msample: 1e6 * k,
                ms_per_kslice: 0.0,
                fit_rms: 0.0,
            });
        }
    }
    CostModel {
        key: CostModel::key_of(ctx),
        lines,
        calibration_s: 0.0,
    }
}

/// Writes `model` into the cost-model cache folder `cache` (made if missing) under `ctx`'s
/// adapter, as `CostModel::load_or_calibrate_in` reads it, so that a command run with
/// `VOLSLICE_CACHE_DIR=cache` takes it instead of calibrating.
pub(crate) fn write_cost_model(
    cache: &std::path::Path,
    ctx: &volslice::gpu::GpuContext,
    model: &volslice::quality::CostModel,
) {
    std::fs::create_dir_all(cache).unwrap();
    std::fs::write(
        volslice::quality::CostModel::cache_file(cache, ctx),
        serde_json::to_vec(model).unwrap(),
    )
    .unwrap();
}

/// The sphere phantom at `n`^3 from `camera`, with the default headlight where `light`.
pub(crate) fn sphere_scene(n: u32, camera: Camera, light: bool) -> Scene {
    phantom_scene(Phantom::Sphere, n, camera).with_light(light.then(Light::default))
}

/// A `dims` volume of unit spacing whose every f32 sample is `value`.
pub(crate) fn constant_volume(dims: [u32; 3], value: f32) -> Volume {
    let n = dims.iter().map(|&d| d as usize).product();
    Volume::new(dims, [1.0; 3], ScalarData::F32(vec![value; n])).unwrap()
}

/// A transfer function of one control point: `color` and `opacity` at every value.
pub(crate) fn one_point_tf(
    value: f64,
    color: [f64; 3],
    opacity: f64,
    d0: Option<f64>,
) -> TransferFunction {
    TransferFunction::new(
        vec![ControlPoint {
            value,
            color,
            opacity,
        }],
        d0,
    )
    .unwrap()
}

/// A box of `n`^3 voxels of constant extinction: `opacity` per voxel, colour (0.9, 0.6, 0.3).
pub(crate) fn constant_box(n: u32, opacity: f64) -> Scene {
    Scene::new(
        constant_volume([n; 3], 0.5),
        one_point_tf(0.5, [0.9, 0.6, 0.3], opacity, Some(1.0)),
    )
}

/// Views every optimisation is checked at: orthographic head-on and oblique, perspective, and
/// a perspective and an orthographic camera inside a volume of bounding radius `radius`.
pub(crate) fn cameras(radius: f64) -> Vec<(&'static str, Camera)> {
    vec![
        ("ortho 0,0", Camera::orbit(0.0, 0.0)),
        ("ortho 30,20", Camera::orbit(30.0, 20.0)),
        ("ortho -125,-50", Camera::orbit(-125.0, -50.0)),
        (
            "persp 60,35",
            Camera::orbit(60.0, 35.0).with_perspective(40.0),
        ),
        (
            "persp inside",
            Camera::orbit(20.0, 10.0)
                .with_perspective(70.0)
                .with_distance(0.3 * radius),
        ),
        (
            "ortho inside",
            Camera::orbit(-40.0, 25.0).with_distance(0.2 * radius),
        ),
    ]
}

/// The views view-aligned slicing is held to its accuracy bound at (tests/rendering/view_aligned.rs, and
/// pre-integrated in tests/rendering/preintegration.rs): orthographic and perspective, shaded and not.
pub(crate) fn view_aligned_views() -> Vec<(&'static str, Camera, Option<Light>)> {
    vec![
        ("ortho", Camera::orbit(30.0, 20.0), None),
        (
            "ortho shaded",
            Camera::orbit(-50.0, 35.0),
            Some(Light::default()),
        ),
        (
            "perspective",
            Camera::orbit(70.0, -25.0).with_perspective(50.0),
            None,
        ),
        (
            "perspective shaded",
            Camera::orbit(15.0, 40.0).with_perspective(70.0),
            Some(Light::default()),
        ),
    ]
}

/// Bricks of at most `size` voxels per side (their cores; the apron comes on top), no budget.
pub(crate) fn bricks_of(size: u32) -> Bricking {
    Bricking {
        brick_size: Some(size),
        memory_budget: None,
    }
}

/// The ray caster's defaults, into `format`.
pub(crate) fn raycast_into(format: FormatChoice) -> RaycastOptions {
    RaycastOptions {
        format,
        ..RaycastOptions::default()
    }
}

/// View-aligned slicing's defaults, into `format`.
pub(crate) fn view_aligned_into(format: FormatChoice) -> ViewAlignedOptions {
    ViewAlignedOptions {
        format,
        ..ViewAlignedOptions::default()
    }
}

/// Axis-aligned slicing's defaults, into `format`.
pub(crate) fn axis_aligned_into(format: FormatChoice) -> AxisAlignedOptions {
    AxisAlignedOptions {
        format,
        ..AxisAlignedOptions::default()
    }
}

/// The ray caster's most accurate options for comparisons with the f64 reference on this
/// device: an r32float volume and the comparison target where the device filters f32, else
/// r16float into rgba16float (even for u8 data: llvmpipe filters R8Unorm with 8-bit weights).
pub(crate) fn accurate_raycast(ctx: &volslice::gpu::GpuContext) -> RaycastOptions {
    use volslice::gpu::{TargetFormat, VolumeFormat};
    let format = if ctx.has(wgpu::Features::FLOAT32_FILTERABLE) {
        super::tolerance::comparison_format(ctx)
    } else {
        TargetFormat::Rgba16Float
    };
    let mut o = RaycastOptions::reference(format);
    o.volume_format = Some(if format == TargetFormat::Rgba32Float {
        VolumeFormat::R32Float
    } else {
        VolumeFormat::R16Float
    });
    o
}

/// Every GPU method at its defaults on `ctx`, named as on the command line: what a test of a
/// feature every method must carry (clipping, label maps) renders with.
pub(crate) fn default_gpu_methods(
    ctx: &volslice::gpu::GpuContext,
) -> Vec<(&'static str, Box<dyn volslice::Renderer>)> {
    use volslice::methods::MethodConfig;
    use volslice::Method;
    [Method::Raycast, Method::AxisAligned, Method::ViewAligned]
        .map(|m| {
            let r = MethodConfig::default_for(m).renderer(Some(ctx)).unwrap();
            (m.name(), r)
        })
        .into()
}
