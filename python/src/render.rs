//! `volslice.Camera`, `volslice.Renderer`, `volslice.render` and `volslice.reference`: the
//! scene of one call, the method options as keywords, the frame as a NumPy array.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use volslice::gpu::bricks::Bricking;
use volslice::gpu::{CompositePath, ContextOptions, GpuContext, Offscreen, TargetFormat};
use volslice::methods::axis_aligned::{AxisAlignedSlicer, Compositing, SliceSpacing, Stack};
use volslice::methods::raycast::Raycaster;
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::view_aligned::ViewAlignedSlicer;
use volslice::methods::{AllOptions, MethodConfig};
use volslice::quality::{self, MeasureError, Quality};
use volslice::scene::clip::ClipPlane;
use volslice::scene::mode::{IsoOutput, RenderMode};
use volslice::scene::optics::Termination;
use volslice::{Camera, FrameSpec, FrameStats, Image, Light, Method, Projection, Scene, View};

use crate::errors::{param, IntoPy};
use crate::transfer::PyTransferFunction;
use crate::volume::PyVolume;

/// An orbit camera, as `volslice render`'s camera flags set it.
///
/// `Camera(azimuth=None, elevation=None, view="auto", distance=None, projection="ortho",
/// fov=40.0)`: `view` is where the camera looks from before the angles (`"auto"`: anterior
/// for an oriented volume, the world axes otherwise; `"anterior"`, `"posterior"`, `"left"`,
/// `"right"`, `"superior"`, `"inferior"`, or `"axes"`); `azimuth` rotates about the view's up
/// toward its right and `elevation` tilts toward its up, in degrees (default 30 and 20 with
/// `view="auto"`, 0 and 0 with an explicit view); `distance` is the eye's distance from the
/// volume centre (default: fit); `projection` `"ortho"` or `"perspective"` with `fov` degrees.
#[pyclass(module = "volslice", name = "Camera", frozen)]
#[derive(Clone)]
pub struct PyCamera {
    pub inner: Camera,
}

#[pymethods]
impl PyCamera {
    #[new]
    #[pyo3(signature = (azimuth=None, elevation=None, view="auto", distance=None, projection="ortho", fov=40.0))]
    fn py_new(
        azimuth: Option<f64>,
        elevation: Option<f64>,
        view: &str,
        distance: Option<f64>,
        projection: &str,
        fov: f64,
    ) -> PyResult<Self> {
        let view = View::parse(view).py()?;
        let explicit = view != View::Auto;
        let mut camera = Camera::orbit(
            azimuth.unwrap_or(if explicit { 0.0 } else { 30.0 }),
            elevation.unwrap_or(if explicit { 0.0 } else { 20.0 }),
        )
        .with_view(view);
        camera.distance = distance;
        match projection {
            "ortho" | "orthographic" => {}
            "perspective" => camera.projection = Projection::Perspective { fov_y_deg: fov },
            p => {
                return Err(param(
                    "projection",
                    format!("{p:?}: use \"ortho\" or \"perspective\""),
                ))
            }
        }
        Ok(PyCamera { inner: camera })
    }

    /// Degrees about the view's up.
    #[getter]
    fn azimuth(&self) -> f64 {
        self.inner.azimuth_deg
    }

    /// Degrees toward the view's up.
    #[getter]
    fn elevation(&self) -> f64 {
        self.inner.elevation_deg
    }

    /// The view the angles start from.
    #[getter]
    fn view(&self) -> &'static str {
        self.inner.view.name()
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "volslice.Camera(azimuth={}, elevation={}, view={:?}, distance={:?}, projection={})",
            c.azimuth_deg,
            c.elevation_deg,
            c.view.name(),
            c.distance,
            match c.projection {
                Projection::Perspective { fov_y_deg } => format!("perspective {fov_y_deg} deg"),
                _ => "ortho".to_string(),
            }
        )
    }
}

/// A camera from `None` (the command line's default), a `Camera`, or `(azimuth, elevation)`.
pub(crate) fn camera_of(camera: Option<&Bound<'_, PyAny>>) -> PyResult<Camera> {
    let Some(c) = camera.filter(|c| !c.is_none()) else {
        return Ok(Camera::orbit(30.0, 20.0));
    };
    if let Ok(c) = c.cast::<PyCamera>() {
        return Ok(c.get().inner);
    }
    if let Ok((az, el)) = c.extract::<(f64, f64)>() {
        return Ok(Camera::orbit(az, el));
    }
    Err(PyTypeError::new_err(
        "camera: a volslice.Camera, an (azimuth, elevation) pair in degrees, or None",
    ))
}

/// What one call draws besides the volume: the scene's keywords.
#[derive(Default)]
pub struct SceneArgs<'py> {
    pub camera: Option<Bound<'py, PyAny>>,
    pub tf: Option<PyTransferFunction>,
    pub shading: bool,
    pub mode: Option<String>,
    pub iso: Option<Vec<f64>>,
    pub iso_refinement: Option<u32>,
    pub iso_output: Option<String>,
    pub clip: Option<Vec<[f64; 4]>>,
    pub crop: Option<Bound<'py, PyAny>>,
}

impl SceneArgs<'_> {
    /// The scene `volslice render` assembles from the same flags (`args::SceneArgs::scene`).
    pub fn scene(&self, volume: &PyVolume) -> PyResult<Scene> {
        let tf = match &self.tf {
            Some(t) => t.inner.clone(),
            None => volume.default_tf().clone(),
        };
        let camera = camera_of(self.camera.as_ref())?;
        let light = self.shading.then(Light::default);
        let scene = match &volume.view {
            Some(plan) => {
                if self.crop.as_ref().is_some_and(|c| !c.is_none()) {
                    return Err(param(
                        "crop",
                        "the volume was read for one view (read_for_view): give its crop there",
                    ));
                }
                plan.scene(Arc::clone(&volume.inner), tf).py()?
            }
            None => Scene::new(Arc::clone(&volume.inner), tf),
        };
        let scene = match &self.crop {
            _ if volume.view.is_some() => scene,
            Some(c) if !c.is_none() => {
                let dims = volume.inner.dims();
                let b = if let Ok(s) = c.extract::<String>() {
                    volslice::VoxelBox::parse(&s, dims).py()?
                } else {
                    let r: [(u32, u32); 3] = c.extract().map_err(|_| {
                        PyTypeError::new_err(
                            "crop: \"X0:X1,Y0:Y1,Z0:Z1\" or ((x0, x1), (y0, y1), (z0, z1)), half-open voxel ranges",
                        )
                    })?;
                    let s = format!(
                        "{}:{},{}:{},{}:{}",
                        r[0].0, r[0].1, r[1].0, r[1].1, r[2].0, r[2].1
                    );
                    volslice::VoxelBox::parse(&s, dims).py()?
                };
                scene.with_crop(b).py()?
            }
            _ => scene,
        };
        let planes = self
            .clip
            .iter()
            .flatten()
            .map(|p| ClipPlane::new(glam::DVec3::new(p[0], p[1], p[2]), p[3]))
            .collect::<volslice::Result<Vec<_>>>()
            .py()?;
        scene
            .with_camera(camera)
            .with_light(light)
            .with_mode(self.mode()?)
            .with_clip_planes(planes)
            .py()
    }

    /// `--mode`, `--iso`, `--iso-refinement`, `--iso-output` (`args::SceneArgs::render_mode`).
    fn mode(&self) -> PyResult<RenderMode> {
        let name = match (&self.mode, &self.iso) {
            (Some(m), _) => m.as_str(),
            (None, Some(_)) => "iso",
            (None, None) => "composite",
        };
        let mode = RenderMode::parse(name, self.iso.as_deref()).py()?;
        let depth = match self.iso_output.as_deref() {
            None | Some("shaded") => false,
            Some("depth") => true,
            Some(o) => {
                return Err(param(
                    "iso_output",
                    format!("{o:?}: use \"shaded\" or \"depth\""),
                ))
            }
        };
        if let RenderMode::Isosurface(iso) = mode {
            let mut iso = iso
                .with_refinement(
                    self.iso_refinement
                        .unwrap_or(volslice::scene::mode::DEFAULT_ISO_REFINEMENT),
                )
                .py()?;
            if depth {
                iso.output = IsoOutput::Depth;
            }
            return Ok(RenderMode::Isosurface(iso));
        }
        if depth {
            return Err(param("iso_output", "\"depth\" applies to mode=\"iso\""));
        }
        Ok(mode)
    }
}

/// The option keywords every method understands, as `volslice render`'s flags.
pub const OPTION_NAMES: [&str; 16] = [
    "format",
    "volume_format",
    "slices_per_pass",
    "early_termination",
    "empty_space_skipping",
    "jitter",
    "stack",
    "interpolation",
    "slice_spacing",
    "opacity_correction",
    "classification",
    "compositing",
    "crossfade",
    "brick_size",
    "gpu_memory_budget",
    "sample_distance",
];

fn text(name: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(b) = v.extract::<bool>() {
        return Ok(if b { "on" } else { "off" }.to_string());
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(s);
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(format!("{x}"));
    }
    Err(PyTypeError::new_err(format!(
        "{name}: a string, a number or a bool, not {}",
        v.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )))
}

fn on_off(name: &str, v: &Bound<'_, PyAny>) -> PyResult<bool> {
    match text(name, v)?.as_str() {
        "on" | "true" | "yes" => Ok(true),
        "off" | "false" | "no" => Ok(false),
        s => Err(param(name, format!("{s:?}: use True or False"))),
    }
}

/// Every method's options and the sample distance from keywords: the mapping of
/// `volslice render`'s flags (`render_cmd::MethodArgs::options`) with Python values (`None`
/// is the flag's default, `True`/`False` for on/off, numbers as numbers). An unknown keyword
/// is a `TypeError`, a bad value a `ValueError`.
pub fn options(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<(AllOptions, Option<f64>)> {
    let mut o = AllOptions::default();
    let mut sample_distance = None;
    let Some(kwargs) = kwargs else {
        return Ok((o, None));
    };
    let mut bricking = Bricking::default();
    let mut early = None;
    let mut compositing = None;
    for (k, v) in kwargs.iter() {
        let k: String = k.extract()?;
        if v.is_none() {
            if !OPTION_NAMES.contains(&k.as_str()) {
                return Err(unknown(&k));
            }
            continue;
        }
        match k.as_str() {
            "format" => {
                let f = text(&k, &v)?.parse().py()?;
                o.raycast.format = f;
                o.axis_aligned.format = f;
                o.view_aligned.format = f;
            }
            "volume_format" => {
                let f = volslice::gpu::VolumeFormat::parse(&text(&k, &v)?).py()?;
                o.raycast.volume_format = f;
                o.axis_aligned.volume_format = f;
                o.view_aligned.volume_format = f;
            }
            "slices_per_pass" => {
                let n = match text(&k, &v)?.as_str() {
                    "auto" => None,
                    _ => match v.extract::<u32>() {
                        Ok(n) if n > 0 => Some(n),
                        _ => return Err(param(&k, "use \"auto\" or a whole number from 1")),
                    },
                };
                o.axis_aligned.slices_per_pass = n;
                o.view_aligned.slices_per_pass = n;
            }
            "early_termination" => {
                let s = text(&k, &v)?;
                let t: volslice::scene::optics::Termination = s.parse().py()?;
                early = Some(t);
            }
            "empty_space_skipping" => {
                let on = on_off(&k, &v)?;
                o.raycast.empty_space_skipping = on;
                o.axis_aligned.empty_space_skipping = on;
                o.view_aligned.empty_space_skipping = on;
            }
            "jitter" => o.raycast.jitter = on_off(&k, &v)?,
            "stack" => {
                o.axis_aligned.stack = match text(&k, &v)?.as_str() {
                    "auto" => Stack::Auto,
                    "x" => Stack::X,
                    "y" => Stack::Y,
                    "z" => Stack::Z,
                    s => return Err(param(&k, format!("{s:?}: use auto, x, y or z"))),
                }
            }
            "interpolation" => o.axis_aligned.interpolation = on_off(&k, &v)?,
            "slice_spacing" => {
                o.axis_aligned.slice_spacing = match text(&k, &v)?.as_str() {
                    "sample-distance" => SliceSpacing::SampleDistance,
                    "along-axis" => SliceSpacing::AlongAxis,
                    "layers" => SliceSpacing::Layers,
                    s => {
                        return Err(param(
                            &k,
                            format!("{s:?}: use sample-distance, along-axis or layers"),
                        ))
                    }
                }
            }
            "opacity_correction" => {
                let c = text(&k, &v)?.parse().py()?;
                o.raycast.opacity_correction = c;
                o.axis_aligned.opacity_correction = c;
                o.view_aligned.opacity_correction = c;
            }
            "classification" => {
                let c = text(&k, &v)?.parse().py()?;
                o.reference.classification = c;
                o.raycast.classification = c;
                o.axis_aligned.classification = c;
                o.view_aligned.classification = c;
            }
            "compositing" => {
                compositing = Some(match text(&k, &v)?.as_str() {
                    "auto" => Compositing::Auto,
                    "back-to-front" => Compositing::BackToFront,
                    "front-to-back" => Compositing::FrontToBack,
                    s => {
                        return Err(param(
                            &k,
                            format!("{s:?}: use auto, back-to-front or front-to-back"),
                        ))
                    }
                })
            }
            "crossfade" => o.axis_aligned.crossfade_deg = Some(v.extract::<f64>()?),
            "brick_size" => match v.extract::<u32>() {
                Ok(n) if n > 0 => bricking.brick_size = Some(n),
                _ => return Err(param(&k, "use 1 or more voxels")),
            },
            "gpu_memory_budget" => match v.extract::<u64>() {
                Ok(m) => {
                    bricking.memory_budget =
                        Some(volslice::methods::budget_bytes("gpu_memory_budget", m).py()?)
                }
                _ => return Err(param(&k, "a whole number of MiB, 1 or more")),
            },
            "sample_distance" => sample_distance = Some(v.extract::<f64>()?),
            _ => return Err(unknown(&k)),
        }
    }
    if let Some(t) = early {
        o.raycast.early_termination = t;
        o.axis_aligned.early_termination = t;
        o.view_aligned.early_termination = t;
    }
    if let Some(c) = compositing {
        if c == Compositing::BackToFront && o.axis_aligned.early_termination.is_on() {
            return Err(param(
                "compositing",
                "back-to-front cannot terminate early: add early_termination=\"off\", or use \
                 compositing=\"auto\" (front to back with early termination)",
            ));
        }
        o.axis_aligned.compositing = c;
    }
    o.raycast.bricking = bricking;
    o.axis_aligned.bricking = bricking;
    o.view_aligned.bricking = bricking;
    Ok((o, sample_distance))
}

fn unknown(k: &str) -> PyErr {
    PyTypeError::new_err(format!(
        "unexpected keyword argument {k:?}; the options are: {}",
        OPTION_NAMES.join(", ")
    ))
}

/// The GPU contexts made so far, by backend and adapter name: every renderer on one backend
/// shares one device (and the volumes uploaded to it).
static CONTEXTS: Mutex<Vec<(ContextKey, GpuContext)>> = Mutex::new(Vec::new());

/// A context's backend and adapter name, as asked or as the environment said.
type ContextKey = (Option<String>, Option<String>);

/// The shared context for `backend` (`"vulkan"`, `"gl"`, `"metal"`, `"dx12"`; `None`:
/// `WGPU_BACKEND`, else any) and `adapter` (a name substring; `None`: `WGPU_ADAPTER_NAME`).
pub fn context(
    py: Python<'_>,
    backend: Option<&str>,
    adapter: Option<&str>,
) -> PyResult<GpuContext> {
    let backends = match backend {
        None => None,
        Some(b) => Some(match b.to_ascii_lowercase().as_str() {
            "vulkan" => wgpu::Backends::VULKAN,
            "gl" | "opengl" | "gles" => wgpu::Backends::GL,
            "metal" => wgpu::Backends::METAL,
            "dx12" => wgpu::Backends::DX12,
            other => {
                return Err(param(
                    "backend",
                    format!("{other:?}: use \"vulkan\", \"gl\", \"metal\" or \"dx12\""),
                ))
            }
        }),
    };
    let env = |k: &str| std::env::var(k).ok().filter(|s| !s.is_empty());
    let key = (
        backend.map(str::to_string).or_else(|| env("WGPU_BACKEND")),
        adapter
            .map(str::to_string)
            .or_else(|| env("WGPU_ADAPTER_NAME")),
    );
    let mut list = CONTEXTS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, c)) = list.iter().find(|(k, _)| *k == key) {
        return Ok(c.clone());
    }
    let options = ContextOptions {
        backends,
        adapter_name: adapter.map(str::to_string),
        validation: None,
    };
    let ctx = py.detach(|| GpuContext::new(&options)).py()?;
    list.push((key, ctx.clone()));
    Ok(ctx)
}

/// The renderer of each method, concrete so that it is `Send` (it runs with the GIL released).
/// Built exactly as `MethodConfig::renderer` builds them.
#[expect(
    clippy::large_enum_variant,
    reason = "one per Renderer, never moved in a loop; boxing would only add an indirection"
)]
enum Engine {
    Reference(ReferenceRenderer),
    Raycast(Offscreen<Raycaster>),
    Axis(Offscreen<AxisAlignedSlicer>),
    View(Offscreen<ViewAlignedSlicer>),
}

impl Engine {
    fn new(config: &MethodConfig, ctx: Option<&GpuContext>) -> volslice::Result<Engine> {
        let need = || ctx.ok_or_else(|| volslice::Error::NoAdapter("no GPU context".into()));
        Ok(match config {
            MethodConfig::Reference(o) => Engine::Reference(ReferenceRenderer::with_options(*o)?),
            MethodConfig::Raycast(o) => {
                Engine::Raycast(Offscreen::wrap(Raycaster::new(need()?, *o)?))
            }
            MethodConfig::AxisAligned(o) => {
                Engine::Axis(Offscreen::wrap(AxisAlignedSlicer::new(need()?, *o)?))
            }
            MethodConfig::ViewAligned(o) => {
                Engine::View(Offscreen::wrap(ViewAlignedSlicer::new(need()?, *o)?))
            }
        })
    }

    fn get(&mut self) -> &mut dyn volslice::Renderer {
        match self {
            Engine::Reference(r) => r,
            Engine::Raycast(r) => r,
            Engine::Axis(r) => r,
            Engine::View(r) => r,
        }
    }
}

/// The image as a new `(H, W, 4)` float32 array, row 0 at the top (as the PNG and EXR files).
pub fn image_array<'py>(py: Python<'py>, image: &Image) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let flat: &[f32] = bytemuck::cast_slice(image.pixels());
    PyArray1::from_slice(py, flat).reshape([image.height() as usize, image.width() as usize, 4])
}

/// An `(H, W, 4)` float32 array as an image (any other dtype is converted to float32).
pub fn array_image(array: &Bound<'_, PyAny>) -> PyResult<Image> {
    let np = array.py().import("numpy")?;
    let a = np.call_method1("ascontiguousarray", (array, "float32"))?;
    let a = a.cast::<PyArray3<f32>>().map_err(|_| {
        param(
            "image",
            "an (H, W, 4) array of linear premultiplied RGBA is needed",
        )
    })?;
    let ro = a.readonly();
    let shape = ro.as_array().shape().to_vec();
    if shape[2] != 4 || shape[0] == 0 || shape[1] == 0 {
        return Err(param(
            "image",
            format!("shape {shape:?}; an (H, W, 4) array of linear premultiplied RGBA is needed"),
        ));
    }
    let flat = ro.as_slice()?;
    let pixels = flat
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    Image::from_pixels(shape[1] as u32, shape[0] as u32, pixels)
        .ok_or_else(|| param("image", "the pixel count does not match the shape"))
}

fn ms(d: Duration) -> f64 {
    d.as_nanos() as f64 / 1e6
}

/// A frame's statistics as a dict: the `FrameStats` fields under the names `volslice render
/// --stats` writes, plus `call_ms` (the library's `Renderer::render`, readback included).
pub fn stats_dict<'py>(
    py: Python<'py>,
    method: Method,
    s: &FrameStats,
    sample_distance: f64,
    size: (u32, u32),
    call: Duration,
    ctx: Option<&GpuContext>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("method", method.name())?;
    d.set_item("wall_ms", ms(s.timing.wall))?;
    d.set_item("gpu_ms", s.timing.gpu.map(ms))?;
    d.set_item("call_ms", ms(call))?;
    d.set_item("geometry_cpu_ms", s.geometry_cpu.map(ms))?;
    d.set_item("slices", s.slices)?;
    d.set_item("passes", s.passes)?;
    d.set_item("fragments", s.fragments)?;
    d.set_item("bricks", s.bricks)?;
    d.set_item("gpu_memory_bytes", s.gpu_memory_bytes)?;
    d.set_item("format", s.format.map_or("f64", TargetFormat::name))?;
    d.set_item("composite", s.composite.map(CompositePath::name))?;
    d.set_item("format_label", s.format_label())?;
    d.set_item("classification", s.classification.map(|c| c.chosen.name()))?;
    d.set_item(
        "classification_reason",
        s.classification.map(|c| c.reason()),
    )?;
    d.set_item("early_termination", s.termination)?;
    d.set_item("sample_distance", sample_distance)?;
    d.set_item("size", size)?;
    d.set_item("backend", ctx.map(|c| c.info().backend.to_str()))?;
    d.set_item("adapter", ctx.map(|c| c.info().name.clone()))?;
    Ok(d)
}

/// A method with its options, holding its GPU state (pipelines, the uploaded volume, the
/// framebuffer) from one frame to the next.
///
/// `Renderer(method=None, size=(512, 512), backend=None, adapter=None, target_error=None,
/// target_psnr=None, measure_error="auto", **options)`: `method` is `"raycast"`, `"axis"`,
/// `"view"` (the default without a target) or `"reference"` (the CPU f64 integrator);
/// `size` is `(width, height)`; `backend` `"vulkan"` or `"gl"` (default: `WGPU_BACKEND`, else
/// any); the options are `volslice render`'s flags with underscores (`format`,
/// `volume_format`, `slices_per_pass`, `early_termination`, `empty_space_skipping`, `jitter`,
/// `stack`, `interpolation`, `slice_spacing`, `opacity_correction`, `classification`,
/// `compositing`, `crossfade`, `brick_size`, `gpu_memory_budget` in MiB, `sample_distance`),
/// each defaulting as the flag does. Renderers on one backend share one device.
///
/// `target_error=E` (or `target_psnr=DB`) renders every frame to that RMS error per channel of
/// premultiplied RGBA instead of a method and a step (`volslice render --target-error`): for
/// each frame, the fastest GPU method (`method` restricts it), step, classification and early
/// termination that reach it on this device, chosen from probe frames (seconds on a CPU
/// driver) and the device's cost model (calibrated once and cached); `last_stats["target"]`
/// says what was chosen and weighed. `sample_distance` and a fixed `early_termination` are
/// refused with a target. `measure_error` (`"auto"`, `"on"`, `"off"`) measures each frame
/// against the f64 reference (`auto`: with a target, where the reference is cheap): the
/// `measured_*` keys of `last_stats`.
#[pyclass(module = "volslice", name = "Renderer", subclass)]
pub struct PyRenderer {
    /// Locked only while a frame renders (a second thread's frame waits for it).
    engine: Mutex<Drive>,
    /// The method (with a target: the last frame's choice, `None` before it).
    method: Option<Method>,
    ctx: Option<GpuContext>,
    size: (u32, u32),
    sample_distance: Option<f64>,
    /// When frames are measured against the f64 reference.
    when: MeasureError,
    last: Option<Last>,
}

/// What drives the frames: one method's renderer, or a target error's chooser.
#[expect(
    clippy::large_enum_variant,
    reason = "one per Renderer, never moved in a loop (as Engine)"
)]
enum Drive {
    Fixed(Engine),
    Aimed(Aim),
}

/// A target error: the chooser (its cost model and the renderers its probes built), the
/// candidates and where the cost model came from.
struct Aim {
    chooser: quality::Chooser,
    target: f64,
    methods: Vec<Method>,
    classifications: Vec<volslice::scene::preintegration::Classification>,
    cost_model: String,
}

/// The last frame: its statistics, sample distance, size and call time, the measurement, and
/// with a target what was chosen (`--stats`' target object with `explain`).
struct Last {
    stats: FrameStats,
    method: Method,
    sample_distance: f64,
    size: (u32, u32),
    call: Duration,
    measurement: quality::Measurement,
    target: Option<serde_json::Value>,
}

fn check_size(size: (u32, u32)) -> PyResult<(u32, u32)> {
    let (w, h) = size;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(param(
            "size",
            format!("{w}x{h}: each side must be in 1..=16384"),
        ));
    }
    Ok(size)
}

impl PyRenderer {
    /// A renderer of `method` (default `"view"`), or with `target` (an RMSE) the fastest
    /// configuration of `method` (default every GPU method) that reaches it, chosen for each
    /// frame; frames measured against the reference as `when` says.
    #[allow(clippy::too_many_arguments, reason = "the constructor's keywords")]
    pub fn build(
        py: Python<'_>,
        method: Option<&str>,
        size: (u32, u32),
        backend: Option<&str>,
        adapter: Option<&str>,
        target: Option<f64>,
        when: MeasureError,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<PyRenderer> {
        let size = check_size(size)?;
        let (all, sample_distance) = options(kwargs)?;
        let Some(target) = target else {
            let method: Method = method.unwrap_or("view").parse().py()?;
            let ctx = match method {
                Method::Reference => None,
                _ => Some(context(py, backend, adapter)?),
            };
            let config = all.config(method);
            let engine = py.detach(|| Engine::new(&config, ctx.as_ref())).py()?;
            return Ok(PyRenderer {
                engine: Mutex::new(Drive::Fixed(engine)),
                method: Some(method),
                ctx,
                size,
                sample_distance,
                when,
                last: None,
            });
        };
        if sample_distance.is_some() {
            return Err(target_chooses_the_sample_distance()).py();
        }
        if all.raycast.early_termination != Termination::Auto {
            return Err(param(
                "early_termination",
                "a target chooses the threshold (a tenth of the target at most): leave it at auto",
            ));
        }
        let method = method.map(str::parse::<Method>).transpose().py()?;
        let (methods, classifications) =
            quality::candidates(method, all.raycast.classification).py()?;
        let ctx = context(py, backend, adapter)?;
        let (model, cost_model) = py
            .detach(|| -> volslice::Result<_> {
                let start = Instant::now();
                let (model, source) = quality::CostModel::load_or_calibrate(&ctx)?;
                Ok((model, source.describe(start.elapsed())))
            })
            .py()?;
        let aim = Aim {
            chooser: quality::Chooser::new(&ctx, model, all),
            target,
            methods,
            classifications,
            cost_model,
        };
        Ok(PyRenderer {
            engine: Mutex::new(Drive::Aimed(aim)),
            method: None,
            ctx: Some(ctx),
            size,
            sample_distance: None,
            when,
            last: None,
        })
    }

    /// One frame of `scene` (with a target: chosen for it), measured as the renderer's
    /// `measure_error` says, the GIL released while it renders; Ctrl-C is raised after it.
    pub fn frame<'py>(
        &mut self,
        py: Python<'py>,
        scene: &Scene,
        size: (u32, u32),
        sample_distance: Option<f64>,
    ) -> PyResult<Image> {
        let mut spec = FrameSpec::new(size.0, size.1);
        spec.sample_distance = sample_distance.or(self.sample_distance);
        let (engine, when) = (&self.engine, self.when);
        let (image, last) = py
            .detach(|| -> volslice::Result<(Image, Last)> {
                let mut engine = engine.lock().unwrap_or_else(|e| e.into_inner());
                match &mut *engine {
                    Drive::Fixed(e) => {
                        let d = spec.sample_distance(scene)?;
                        let t = Instant::now();
                        let f = e.get().render(scene, &spec)?;
                        let call = t.elapsed();
                        let method = e.get().method();
                        let measurement =
                            quality::measure(when, false, method, scene, &f.image, d)?;
                        let last = Last {
                            stats: f.stats,
                            method,
                            sample_distance: d,
                            size,
                            call,
                            measurement,
                            target: None,
                        };
                        Ok((f.image, last))
                    }
                    Drive::Aimed(aim) => {
                        if spec.sample_distance.is_some() {
                            return Err(target_chooses_the_sample_distance());
                        }
                        let choice = aim.chooser.choose(
                            scene,
                            &spec,
                            aim.target,
                            &aim.methods,
                            &aim.classifications,
                        )?;
                        let r = aim.chooser.renderer_for(&choice)?;
                        let t = Instant::now();
                        let f = r.render(&choice.scene(scene), &choice.spec(&spec))?;
                        let call = t.elapsed();
                        let b = choice.best();
                        let measurement = quality::measure(
                            when,
                            true,
                            b.method,
                            scene,
                            &f.image,
                            b.sample_distance,
                        )?;
                        let voxel = scene.volume().min_spacing();
                        let mut json = choice.json(voxel);
                        json["cost_model"] = aim.cost_model.clone().into();
                        json["explain"] = choice.explain(voxel).into();
                        let last = Last {
                            stats: f.stats,
                            method: b.method,
                            sample_distance: b.sample_distance,
                            size,
                            call,
                            measurement,
                            target: Some(json),
                        };
                        Ok((f.image, last))
                    }
                }
            })
            .py()?;
        self.method = Some(last.method);
        self.last = Some(last);
        py.check_signals()?;
        Ok(image)
    }

    /// The last frame's statistics, with the measurement's keys and (with a target) `target`.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(l) = &self.last else {
            return Ok(None);
        };
        let d = stats_dict(
            py,
            l.method,
            &l.stats,
            l.sample_distance,
            l.size,
            l.call,
            self.ctx.as_ref(),
        )?;
        let json = py.import("json")?;
        if let Some(t) = &l.target {
            d.set_item("target", json.call_method1("loads", (t.to_string(),))?)?;
        }
        let m = json.call_method1("loads", (l.measurement.json().to_string(),))?;
        d.call_method1("update", (m,))?;
        Ok(Some(d))
    }
}

#[pymethods]
impl PyRenderer {
    #[new]
    #[pyo3(signature = (method=None, size=(512, 512), *, backend=None, adapter=None, target_error=None, target_psnr=None, measure_error="auto", **options))]
    #[allow(clippy::too_many_arguments, reason = "the keywords of a Python call")]
    fn py_new(
        py: Python<'_>,
        method: Option<&str>,
        size: (u32, u32),
        backend: Option<&str>,
        adapter: Option<&str>,
        target_error: Option<f64>,
        target_psnr: Option<f64>,
        measure_error: &str,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let target = target_of(target_error, target_psnr)?;
        let when: MeasureError = measure_error.parse().py()?;
        PyRenderer::build(py, method, size, backend, adapter, target, when, options)
    }

    /// Renders `volume` and returns the frame: an `(H, W, 4)` float32 array of linear,
    /// premultiplied RGBA (alpha = accumulated opacity), row 0 at the top.
    ///
    /// `camera`: a `Camera`, `(azimuth, elevation)` or `None` (30, 20: the command line's
    /// default); `tf`: a `TransferFunction` (default: `volume.default_transfer_function`);
    /// `shading`: the gradient headlight; `mode`: `"composite"`, `"mip"`, `"minip"`,
    /// `"average"` or `"iso"` with `iso=[values]` (`iso_refinement`, `iso_output` `"shaded"`
    /// or `"depth"`); `clip`: up to 6 planes `(nx, ny, nz, d)` keeping `n . p <= d`; `crop`:
    /// `"X0:X1,Y0:Y1,Z0:Z1"` or three `(lo, hi)` voxel ranges; `size` and `sample_distance`
    /// override the renderer's for this frame. The GIL is released while the frame renders.
    #[pyo3(signature = (volume, camera=None, tf=None, *, shading=false, mode=None, iso=None, iso_refinement=None, iso_output=None, clip=None, crop=None, size=None, sample_distance=None))]
    #[allow(clippy::too_many_arguments, reason = "the keywords of a Python call")]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        volume: &PyVolume,
        camera: Option<Bound<'py, PyAny>>,
        tf: Option<PyTransferFunction>,
        shading: bool,
        mode: Option<String>,
        iso: Option<Vec<f64>>,
        iso_refinement: Option<u32>,
        iso_output: Option<String>,
        clip: Option<Vec<[f64; 4]>>,
        crop: Option<Bound<'py, PyAny>>,
        size: Option<(u32, u32)>,
        sample_distance: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let args = SceneArgs {
            camera,
            tf,
            shading,
            mode,
            iso,
            iso_refinement,
            iso_output,
            clip,
            crop,
        };
        let scene = args.scene(volume)?;
        let size = check_size(size.unwrap_or(self.size))?;
        let image = self.frame(py, &scene, size, sample_distance)?;
        image_array(py, &image)
    }

    /// The last frame's statistics (`None` before the first): `wall_ms` (submit to GPU done)
    /// and `gpu_ms` (timestamp queries, where the device has them), `call_ms` (the whole
    /// library call, readback included), `geometry_cpu_ms`, `slices`, `passes`, `fragments`,
    /// `bricks`, `gpu_memory_bytes`, `format`, `composite`, `format_label`, `classification`
    /// and `classification_reason`, `early_termination`, `sample_distance`, `size`, `backend`,
    /// `adapter`, `method`: the fields of `volslice render --stats`.
    #[getter]
    fn last_stats<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.stats(py)
    }

    /// The method's name (`raycast`, `axis`, `view`, `reference`); with a target, the last
    /// frame's choice (`"auto"` before the first frame).
    #[getter]
    fn method(&self) -> &'static str {
        self.method.map_or("auto", Method::name)
    }

    /// The target RMSE the frames are rendered to, `None` for a fixed method.
    #[getter]
    fn target_error(&self) -> Option<f64> {
        let engine = self.engine.lock().unwrap_or_else(|e| e.into_inner());
        match &*engine {
            Drive::Aimed(a) => Some(a.target),
            Drive::Fixed(_) => None,
        }
    }

    /// `(width, height)` of the frames.
    #[getter]
    fn size(&self) -> (u32, u32) {
        self.size
    }

    /// GPU memory the renderer holds now, in bytes.
    #[getter]
    fn gpu_memory_bytes(&self) -> u64 {
        let mut engine = self.engine.lock().unwrap_or_else(|e| e.into_inner());
        match &mut *engine {
            Drive::Fixed(e) => e.get().gpu_memory_bytes(),
            Drive::Aimed(a) => a.chooser.gpu_memory_bytes(),
        }
    }

    /// The adapter and what it can do (`volslice info`'s first lines); `None` for the CPU
    /// reference.
    #[getter]
    fn adapter(&self) -> Option<String> {
        self.ctx.as_ref().map(|c| c.describe())
    }

    /// The wgpu backend (`"vulkan"`, `"gl"`, ...); `None` for the CPU reference.
    #[getter]
    fn backend(&self) -> Option<&'static str> {
        self.ctx.as_ref().map(|c| c.info().backend.to_str())
    }

    fn __repr__(&self) -> String {
        format!(
            "volslice.Renderer(method={:?}, size={:?}{})",
            self.method.map_or("auto", Method::name),
            self.size,
            self.ctx
                .as_ref()
                .map(|c| format!(", backend={:?}", c.info().backend.to_str()))
                .unwrap_or_default()
        )
    }
}

/// Renders one frame with a renderer made for it: `Renderer(method, size, backend, **options)
/// .render(volume, camera, tf, ...)`. Returns the `(H, W, 4)` float32 array and the frame's
/// statistics as `(image, stats)`.
///
/// `target_error=E` (or `target_psnr=DB`) renders to that RMSE instead of a method and a step
/// (`volslice render --target-error`): `method` (default every GPU method) and a fixed
/// `classification` restrict the choice, `sample_distance` and a fixed `early_termination`
/// are refused; `stats["target"]` is `--stats`'s target object plus `explain`, the table of
/// candidates. `measure_error` (`"auto"`, `"on"`, `"off"`) measures the frame against the f64
/// reference at 1/16 voxel (or an eighth of the frame's step) as `--measure-error` does: the `measured_*` keys of the stats.
#[pyfunction]
#[pyo3(signature = (volume, method=None, size=(512, 512), camera=None, tf=None, *, backend=None, adapter=None, shading=false, mode=None, iso=None, iso_refinement=None, iso_output=None, clip=None, crop=None, target_error=None, target_psnr=None, measure_error="auto", **options))]
#[allow(clippy::too_many_arguments, reason = "the keywords of a Python call")]
pub fn render<'py>(
    py: Python<'py>,
    volume: &PyVolume,
    method: Option<&str>,
    size: (u32, u32),
    camera: Option<Bound<'py, PyAny>>,
    tf: Option<PyTransferFunction>,
    backend: Option<&str>,
    adapter: Option<&str>,
    shading: bool,
    mode: Option<String>,
    iso: Option<Vec<f64>>,
    iso_refinement: Option<u32>,
    iso_output: Option<String>,
    clip: Option<Vec<[f64; 4]>>,
    crop: Option<Bound<'py, PyAny>>,
    target_error: Option<f64>,
    target_psnr: Option<f64>,
    measure_error: &str,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyTuple>> {
    let target = target_of(target_error, target_psnr)?;
    let when: MeasureError = measure_error.parse().py()?;
    let args = SceneArgs {
        camera,
        tf,
        shading,
        mode,
        iso,
        iso_refinement,
        iso_output,
        clip,
        crop,
    };
    let scene = args.scene(volume)?;
    let mut r = PyRenderer::build(py, method, size, backend, adapter, target, when, options)?;
    let image = r.frame(py, &scene, r.size, None)?;
    let stats = r.stats(py)?.expect("a frame rendered");
    PyTuple::new(
        py,
        [
            image_array(py, &image)?.into_any(),
            stats.into_pyobject(py)?.into_any(),
        ],
    )
}

/// The target RMSE of `target_error=` or `target_psnr=` (not both), checked.
fn target_of(target_error: Option<f64>, target_psnr: Option<f64>) -> PyResult<Option<f64>> {
    Ok(match (target_error, target_psnr) {
        (Some(_), Some(_)) => {
            return Err(param(
                "target_psnr",
                "give target_error or target_psnr, not both",
            ))
        }
        (Some(e), None) => Quality::target_error(e).py()?.target(),
        (None, Some(db)) => Quality::target_psnr(db).py()?.target(),
        (None, None) => None,
    })
}

/// The refusal of a sample distance beside a target (at construction and per call).
fn target_chooses_the_sample_distance() -> volslice::Error {
    volslice::Error::InvalidParameter {
        name: "sample_distance",
        reason: "a target chooses the sample distance: give one or the other".into(),
    }
}
