//! volslice in the browser: the library's own renderers on WebGPU (WebGL2 where WebGPU is
//! missing), driven by `web/index.html`.
//!
//! The page holds one [`App`]. Everything that waits for the GPU returns a promise (nothing
//! may block on the web): [`App::create`] asks the browser for an adapter and a device,
//! [`App::render`] draws one method into an offscreen `rgba32float` target and reads it back,
//! [`App::compare`] runs the comparison demo's line-up (`volslice compare`'s) against the CPU
//! f64 reference and keeps each panel's image and error heat map for the page to show. The
//! renderers, the reference, the metrics and the heat-map scale are the native ones, so the
//! page's numbers are the command line's.

use std::cell::RefCell;
use std::rc::Rc;

use volslice::gpu::GpuRenderer;
use volslice::gpu::{ContextOptions, GpuContext, Offscreen};
use volslice::measure::compare::{default_entries, heat_scale};
use volslice::measure::draw::{heat, to_srgb8};
use volslice::measure::estimate::estimate_error_async;
use volslice::measure::metrics::{self, Metrics};
use volslice::methods::{AllOptions, MethodConfig};
use volslice::quality::{self, Calibration, Choice, CostModel, Quality, Search};
use volslice::scene::clip::ClipPlane;
use volslice::scene::labels::{auto_table, label_counts, LabelTable, VolumeKind, MAX_LABEL_SPAN};
use volslice::scene::optics::Termination;
use volslice::scene::phantom::Phantom;
use volslice::scene::transfer::presets;
use volslice::{
    Camera, FrameSpec, Image, Light, Method, Projection, Scene, TransferFunction, VoxelBox,
};
use wasm_bindgen::prelude::*;

/// Renderers kept between frames (one per method and options seen last: a quality target's
/// probes take one per early-termination level, and the calibration one per method).
const MAX_RENDERERS: usize = 8;

/// The sides of the square frames the page calibrates its cost model at: the native
/// calibration's halved ([`volslice::quality::CALIBRATION_SIDES`]), since the browser's CPU
/// WebGPU (SwiftShader) draws a 512x512 frame in 0.9 to 3.9 s and the page calibrates while
/// its user waits. The model is linear in samples and slices, so smaller frames fit the same
/// lines where the frame's fixed cost is small beside them.
const WEB_CALIBRATION_SIDES: [u32; 2] = [64, 128];

/// How much coarser the step of a frame is while the view has moved since the last choice
/// (the viewer's default interaction factor): the target relaxes while the camera moves, to
/// about `target x factor^order`, and the choice for the new view refines it when still.
const INTERACTION_FACTOR: f64 = 2.0;

#[wasm_bindgen(start)]
fn start() {
    console_error_panic_hook::set_once();
}

/// A panel of the last comparison.
struct Panel {
    label: String,
    image: Image,
    /// Per-pixel error against the reference (`metrics::error_map`).
    error: Vec<f32>,
    metrics: Metrics,
    millis: f64,
}

struct State {
    ctx: GpuContext,
    scene: Scene,
    /// What the scene shows: a phantom's name or a file's.
    source: String,
    options: AllOptions,
    /// Sample distance in units of the smallest voxel spacing.
    step_voxels: f64,
    zoom: f64,
    renderers: Vec<(MethodConfig, Offscreen<Box<dyn GpuRenderer>>)>,
    last: Option<Image>,
    panels: Vec<Panel>,
    scale: Option<volslice::measure::draw::LogScale>,
    /// The rendering mode's name (`composite`, `mip`, `minip`, `average`, `iso`).
    mode: String,
    /// The isosurface value as a fraction of the volume's value range.
    iso_fraction: f64,
    /// The clipping plane as the page set it.
    clip: ClipSettings,
    /// A label map's table as the page edited it (`None`: a scalar volume).
    labels: Option<Labels>,
    /// Counts the changes to what a frame shows besides the camera (options, transfer
    /// function, labels, volume): a quality target's choice holds for one count.
    generation: u64,
    /// The quality target, an RMSE (`None`: the page's step).
    aim: Option<f64>,
    /// The cost model the target's choices predict frame times with, its lines calibrated
    /// per method on first use ([`App::cost_model`] gives it to the page to cache).
    model: Option<CostModel>,
    /// The last choice for the target, or its refusal, and what it was made for
    /// ([`State::aim_key`]).
    aimed: Option<(String, Result<Choice, String>)>,
}

/// A label map's tables: the one `--labels auto` gives the volume on the command line, and the
/// page's (edited by [`App::set_label`]), which colours the scene.
struct Labels {
    auto: LabelTable,
    table: LabelTable,
    /// `(value, voxels)` ascending.
    counts: Vec<(i64, u64)>,
}

/// The page's clipping plane as set, before [`ClipPlane::new`] normalises it: the flags the
/// page shows ([`App::flags`]) then give the command line the very same plane.
#[derive(Clone, Copy, Debug)]
struct ClipSettings {
    enabled: bool,
    /// The normal, not normalised (`x`, `y`, `z` or three numbers).
    normal: [f64; 3],
    /// The offset along the normal as a fraction of the whole volume's bounding radius.
    offset_fraction: f64,
    /// Keeps the other side (the plane's normal and offset negated).
    flip: bool,
}

impl ClipSettings {
    /// The `--clip` plane's four numbers, `None` while disabled.
    fn numbers(&self, radius: f64) -> Option<[f64; 4]> {
        let sign = if self.flip { -1.0 } else { 1.0 };
        let [x, y, z] = self.normal.map(|c| sign * c);
        self.enabled
            .then_some([x, y, z, sign * (self.offset_fraction * radius)])
    }
}

/// The page's handle on volslice. Calls that return a promise must be awaited before the
/// next call: one at a time, as the page's event handlers make them.
#[wasm_bindgen]
pub struct App {
    state: Rc<RefCell<State>>,
}

/// The state for one call, or the busy error while another call (a render awaiting the GPU)
/// holds it.
fn borrow(state: &RefCell<State>) -> Result<std::cell::RefMut<'_, State>, JsError> {
    state
        .try_borrow_mut()
        .map_err(|_| JsError::new("volslice is busy: await the previous call first"))
}

fn js_err(e: impl std::fmt::Display) -> JsError {
    JsError::new(&e.to_string())
}

fn on_off(key: &str, value: &str) -> Result<bool, JsError> {
    match value {
        "on" | "true" => Ok(true),
        "off" | "false" => Ok(false),
        _ => Err(JsError::new(&format!("{key}: {value:?} is not on or off"))),
    }
}

/// The phantom a name stands for, at `size^3` (the label map on its own grid), read as the
/// command line's `--labels auto` reads it.
fn phantom_scene(name: &str, size: u32) -> Result<(Scene, Option<Labels>), JsError> {
    let p: Phantom = name.parse().map_err(js_err)?;
    if !(2..=256).contains(&size) {
        return Err(JsError::new(&format!(
            "phantom size {size} must be in 2..=256 in the browser"
        )));
    }
    auto_scene(p.volume(size).map_err(js_err)?, None, p.transfer_function())
}

/// The scene of `volume` as `--labels auto` takes it: a label map coloured by its table
/// (`segments`, a segmentation header's, else the default one:
/// [`volslice::scene::labels::auto_table`]) where it is one, else a scalar volume with
/// `scalar_tf`.
fn auto_scene(
    volume: volslice::Volume,
    segments: Option<LabelTable>,
    scalar_tf: TransferFunction,
) -> Result<(Scene, Option<Labels>), JsError> {
    match auto_table(&volume, segments).map_err(js_err)? {
        Some(table) => {
            let tf = table.transfer_function().map_err(js_err)?;
            let counts = label_counts(&volume, MAX_LABEL_SPAN as usize + 1).unwrap_or_default();
            let volume = volume.with_kind(VolumeKind::Labels).map_err(js_err)?;
            let labels = Labels {
                auto: table.clone(),
                table,
                counts,
            };
            Ok((Scene::new(volume, tf), Some(labels)))
        }
        None => Ok((Scene::new(volume, scalar_tf), None)),
    }
}

/// The sRGB encoding of a linear component in `[0, 1]` (IEC 61966-2-1), as the page's colour
/// inputs show it.
fn linear_to_srgb(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// The linear component of an sRGB-encoded one in `[0, 1]`.
fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// A label's colour as `set_label` takes it: `#rrggbb` (sRGB, what a colour input gives) or
/// `r,g,b` (linear, each in `[0, 1]`, the table's own form).
fn parse_label_color(value: &str) -> Result<[f64; 3], JsError> {
    let bad = || {
        JsError::new(&format!(
            "label color: {value:?} is not #rrggbb (sRGB) or r,g,b (linear, each in [0, 1])"
        ))
    };
    if let Some(hex) = value.strip_prefix('#') {
        if hex.len() != 6 || !hex.is_ascii() {
            return Err(bad());
        }
        let mut rgb = [0.0; 3];
        for (i, c) in rgb.iter_mut().enumerate() {
            let byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
            *c = srgb_to_linear(f64::from(byte) / 255.0);
        }
        return Ok(rgb);
    }
    let v: Vec<f64> = value
        .split(',')
        .map(|c| c.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let rgb = <[f64; 3]>::try_from(v).map_err(|_| bad())?;
    if rgb.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(bad());
    }
    Ok(rgb)
}

/// Linear premultiplied RGBA over black, sRGB-encoded bytes: what the command line's PNGs hold.
fn display_bytes(image: &Image) -> Vec<u8> {
    image
        .pixels()
        .iter()
        .flat_map(|p| [to_srgb8(p[0]), to_srgb8(p[1]), to_srgb8(p[2]), 255])
        .collect()
}

impl State {
    /// What a choice for a quality target is made for: the target, everything the frame shows
    /// ([`State::generation`]), the method, the size and the camera.
    fn aim_key(&self, method: Method, width: u32, height: u32) -> String {
        format!(
            "{:?}|{}|{}|{width}x{height}|{:?}|{}",
            self.aim,
            self.generation,
            method.name(),
            self.scene.camera,
            self.zoom
        )
    }

    /// The last choice where it is one for `method`, and whether it was made for this very
    /// frame (`false`: the view or the size moved since, and the frame relaxes it).
    fn aimed(&self, method: Method, width: u32, height: u32) -> Option<(&Choice, bool)> {
        self.aim?;
        match &self.aimed {
            Some((key, Ok(c))) if c.best().method == method => {
                Some((c, *key == self.aim_key(method, width, height)))
            }
            _ => None,
        }
    }

    /// Calibrates the cost model's lines of `method` on this device, where the model lacks
    /// them (a model of another adapter is replaced); resolves to the seconds it took (0 where
    /// the lines were there).
    async fn ensure_model(&mut self, method: Method) -> Result<f64, JsError> {
        let key = CostModel::key_of(&self.ctx);
        if self
            .model
            .as_ref()
            .is_some_and(|m| m.key == key && m.covers(method))
        {
            return Ok(0.0);
        }
        let mut cal = Calibration::new(&[method], &WEB_CALIBRATION_SIDES).map_err(js_err)?;
        let r = self.renderer(Calibration::config(method)).await?;
        for point in cal.points_of(method) {
            let scene = cal.scene(&point);
            // A warm-up, then one frame timed: submit to pixels read back, as the page's
            // frames are timed.
            r.render_async(&scene, &point.spec).await.map_err(js_err)?;
            let f = r.render_async(&scene, &point.spec).await.map_err(js_err)?;
            cal.record(&point, &[f.stats.timing.wall.as_secs_f64() * 1e3])
                .map_err(js_err)?;
        }
        let fresh = cal.model(&self.ctx);
        let model = match self.model.take() {
            Some(mut m) if m.key == key => {
                m.lines.retain(|l| l.method != method.name());
                m.lines.extend(fresh.lines);
                m.calibration_s += fresh.calibration_s;
                m
            }
            _ => fresh.clone(),
        };
        self.model = Some(model);
        Ok(fresh.calibration_s)
    }

    fn spec(&self, width: u32, height: u32) -> Result<FrameSpec, JsError> {
        if width == 0 || height == 0 || width > 2048 || height > 2048 {
            return Err(JsError::new(&format!(
                "image size {width}x{height}: each side must be in 1..=2048"
            )));
        }
        let mut spec = FrameSpec::new(width, height);
        spec.sample_distance = Some(self.step_voxels * self.scene.volume().min_spacing());
        Ok(spec)
    }

    /// The scene with the camera zoomed for a `width x height` image.
    fn zoomed(&self, width: u32, height: u32) -> Result<Scene, JsError> {
        let mut scene = self.scene.clone();
        if self.zoom != 1.0 {
            let mut camera = scene.camera;
            // The camera fits the whole volume, cropped or not (Scene::world_camera_frame).
            let r = scene.whole_volume().bounding_radius();
            match camera.projection {
                Projection::Orthographic { .. } => {
                    let aspect = f64::from(width) / f64::from(height);
                    camera.projection = Projection::Orthographic {
                        height: Some(2.0 * r / aspect.min(1.0) / self.zoom),
                    };
                }
                Projection::Perspective { .. } => {
                    let fitted = camera.frame(r, width, height).map_err(js_err)?;
                    camera.distance = Some((fitted.eye - camera.target).length() / self.zoom);
                }
            }
            scene = scene.with_camera(camera);
        }
        Ok(scene)
    }

    fn set_scene(&mut self, (scene, labels): (Scene, Option<Labels>), source: String) {
        let camera = self.scene.camera;
        let light = self.scene.light();
        self.scene = scene.with_camera(camera).with_light(light);
        // A label map renders in composite mode only.
        if labels.is_some() {
            self.mode = "composite".into();
        }
        self.labels = labels;
        // The mode carries over; an isosurface's value follows the new volume's range. So does
        // the clipping plane, its offset within the new volume's radius; the crop (in the old
        // volume's voxels) does not.
        if let Err(e) = self.apply_mode().and_then(|()| self.apply_clip()) {
            web_sys::console::error_1(&format!("volslice: {e}").into());
        }
        self.source = source;
        self.generation += 1;
        // Renderers hold the old volume's textures.
        self.renderers.clear();
        self.panels.clear();
        self.last = None;
    }

    /// Sets the scene's rendering mode from `mode` and `iso_fraction`.
    fn apply_mode(&mut self) -> volslice::Result<()> {
        // The whole volume's range: a crop does not move the isosurface.
        let (lo, hi) = self.scene.whole_volume().value_range();
        let iso = [lo + self.iso_fraction * (hi - lo)];
        let values = (self.mode == "iso").then_some(&iso[..]);
        let mode = volslice::scene::mode::RenderMode::parse(&self.mode, values)?;
        self.scene.set_mode(mode);
        Ok(())
    }

    /// Sets the scene's clipping planes from `clip` (none while it is off).
    fn apply_clip(&mut self) -> volslice::Result<()> {
        let radius = self.scene.whole_volume().bounding_radius();
        let planes = match self.clip.numbers(radius) {
            Some([x, y, z, d]) => vec![ClipPlane::new(glam::DVec3::new(x, y, z), d)?],
            None => Vec::new(),
        };
        self.scene = self.scene.clone().with_clip_planes(planes)?;
        Ok(())
    }

    /// The command line's flags for the clipping plane, the crop and an edited label table
    /// (empty without any).
    fn flags(&self) -> String {
        let mut flags = Vec::new();
        if let Some(l) = &self.labels {
            // The table `--labels auto` gives needs no flag; an edited one is the CSV the
            // page offers as labels.csv (App::labels_csv).
            if l.table != l.auto {
                flags.push("--labels-table=labels.csv".to_string());
            }
        }
        let radius = self.scene.whole_volume().bounding_radius();
        if let Some([x, y, z, d]) = self.clip.numbers(radius) {
            // `=`: a value may start with a minus sign.
            flags.push(format!("--clip={x},{y},{z},{d}"));
        }
        if let Some(c) = self.scene.crop() {
            flags.push(format!(
                "--crop={}:{},{}:{},{}:{}",
                c.lo[0], c.hi[0], c.lo[1], c.hi[1], c.lo[2], c.hi[2]
            ));
        }
        flags.join(" ")
    }

    /// The renderer for `config`, kept or made (its pipelines inside error scopes, so that a
    /// GPU error is the call's error on the web too).
    async fn renderer(
        &mut self,
        config: MethodConfig,
    ) -> Result<&mut Offscreen<Box<dyn GpuRenderer>>, JsError> {
        let i = match self.renderers.iter().position(|(c, _)| *c == config) {
            Some(i) => i,
            None => {
                if self.renderers.len() >= MAX_RENDERERS {
                    self.renderers.remove(0);
                }
                let ctx = &self.ctx;
                let r = ctx
                    .scoped_async("creating a renderer", async { config.gpu_renderer(ctx) })
                    .await
                    .map_err(js_err)?;
                self.renderers.push((config, Offscreen::wrap(r)));
                self.renderers.len() - 1
            }
        };
        Ok(&mut self.renderers[i].1)
    }

    fn summary(&self) -> String {
        let v = self.scene.whole_volume();
        let [x, y, z] = v.dims();
        let s = v.spacing();
        let (lo, hi) = v.value_range();
        let crop = self
            .scene
            .crop()
            .map_or(String::new(), |c| format!(", cropped to {c}"));
        let labels = self.labels.as_ref().map_or(String::new(), |l| {
            format!(", a label map of {} labels", l.table.entries().len())
        });
        format!(
            "{}: {x}x{y}x{z} {:?}, spacing {:.3}x{:.3}x{:.3}, values {lo}..{hi}{crop}{labels}",
            self.source,
            v.data().scalar_type(),
            s.x,
            s.y,
            s.z
        )
    }
}

/// The choice for `target` with `method` at `width x height` and the state's view, and the
/// seconds the model's calibration took (0: none), or the refusal in words.
async fn choose_for(
    s: &mut State,
    method: Method,
    target: f64,
    width: u32,
    height: u32,
) -> Result<(Choice, f64), String> {
    let err = |e: JsError| {
        use wasm_bindgen::JsCast;
        String::from(JsValue::from(e).unchecked_into::<js_sys::Error>().message())
    };
    let scene = s.zoomed(width, height).map_err(err)?;
    // The page sets every method's classification alike (`set("classification", ...)`).
    let classification = s.options.raycast.classification;
    let (methods, classifications) =
        quality::candidates(Some(method), classification).map_err(|e| e.to_string())?;
    let calibration_s = s.ensure_model(method).await.map_err(err)?;
    let model = s.model.clone().ok_or("no cost model")?;
    let spec = FrameSpec::new(width, height);
    let mut search = Search::new(
        &scene,
        &spec,
        target,
        &methods,
        &classifications,
        &model,
        &s.options,
    )
    .map_err(|e| e.to_string())?;
    while let Some(probe) = search.next_probe().map_err(|e| e.to_string())? {
        let config = s
            .options
            .config(probe.method)
            .with_early_termination(Termination::At(probe.termination));
        let r = s.renderer(config).await.map_err(err)?;
        let estimate = estimate_error_async(r, search.scene(&probe), &probe.spec)
            .await
            .map(|(_, e)| e);
        search.record(&probe, estimate).map_err(|e| e.to_string())?;
    }
    let choice = search.finish().map_err(|e| e.to_string())?;
    Ok((choice, calibration_s))
}

#[wasm_bindgen]
impl App {
    /// Asks the browser for an adapter and a device (WebGPU, else WebGL2) and shows the CT
    /// phantom at 64^3 from the command line's default camera.
    pub async fn create() -> Result<App, JsError> {
        // WebGPU first; WebGL2 where the browser has no WebGPU adapter (navigator.gpu can be
        // there and still offer none, as on GPUs a browser blocks).
        let ctx = match GpuContext::new_async(&ContextOptions::default()).await {
            Ok(ctx) => ctx,
            Err(webgpu) => webgl2_context().await.map_err(|webgl| {
                JsError::new(&format!(
                    "this browser offers no GPU adapter volslice can use. WebGPU: {}. WebGL2: \
                     {webgl}",
                    no_adapter_reason(&webgpu)
                ))
            })?,
        };
        // What no scope catches goes to the console (wgpu's default handler panics).
        ctx.device()
            .on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| {
                web_sys::console::error_1(&format!("volslice: uncaught GPU error: {e}").into());
            }));
        let scene = phantom_scene("ct", 64)?.0.with_camera(Camera::default());
        Ok(App {
            state: Rc::new(RefCell::new(State {
                ctx,
                scene,
                source: "ct phantom".into(),
                options: AllOptions::default(),
                step_voxels: 0.5,
                zoom: 1.0,
                renderers: Vec::new(),
                last: None,
                panels: Vec::new(),
                scale: None,
                mode: "composite".into(),
                iso_fraction: 0.5,
                clip: ClipSettings {
                    enabled: false,
                    normal: [1.0, 0.0, 0.0],
                    offset_fraction: 0.0,
                    flip: false,
                },
                labels: None,
                generation: 0,
                aim: None,
                model: None,
                aimed: None,
            })),
        })
    }

    fn state(&self) -> Result<std::cell::RefMut<'_, State>, JsError> {
        borrow(&self.state)
    }

    /// The adapter: name, backend, limits and the features volslice uses.
    pub fn adapter(&self) -> Result<String, JsError> {
        Ok(self.state()?.ctx.describe())
    }

    /// The volume shown, in one line.
    pub fn summary(&self) -> Result<String, JsError> {
        Ok(self.state()?.summary())
    }

    /// Shows a built-in phantom (`ct`, `sphere`, `marschner-lobb`, `slab`, `label-map`) of
    /// `size^3` voxels with its own transfer function (the label map, taken for one as by the
    /// command line's `--labels auto`, with the default label table); returns the summary.
    pub fn load_phantom(&self, name: &str, size: u32) -> Result<String, JsError> {
        let scene = phantom_scene(name, size)?;
        let mut s = self.state()?;
        s.set_scene(scene, format!("{name} phantom"));
        Ok(s.summary())
    }

    /// Shows a volume file the user picked or dropped (`.nrrd` with attached data, `.nii`,
    /// `.nii.gz`, `.vti`), with the command line's transfer function for it; returns the summary.
    /// A label map (as `--labels auto` decides: a 3D Slicer `.seg.nrrd` header's segments, or
    /// [`volslice::scene::labels::looks_like_labels`]) is coloured by its label table ([`App::labels`]).
    /// A bad file is an error naming the problem.
    pub fn load_file(&self, name: &str, bytes: &[u8]) -> Result<String, JsError> {
        let lower = name.to_ascii_lowercase();
        let segments = if lower.ends_with(".nrrd") {
            volslice::io::read_segment_table_bytes(name, bytes).map_err(js_err)?
        } else {
            None
        };
        let volume = if lower.ends_with(".nrrd") {
            volslice::io::read_nrrd_bytes(name, bytes)
        } else if lower.ends_with(".nii") || lower.ends_with(".nii.gz") {
            volslice::io::read_nifti_bytes(name, bytes)
        } else if lower.ends_with(".vti") {
            volslice::io::read_vti_bytes(name, bytes)
        } else if lower.ends_with(".nhdr") {
            return Err(JsError::new(&format!(
                "{name}: a detached NRRD header needs its data file; in the browser, use a \
                 .nrrd with the data attached"
            )));
        } else {
            return Err(JsError::new(&format!(
                "{name}: not a volume volslice reads here (.nrrd, .nii, .nii.gz, .vti)"
            )));
        }
        .map_err(js_err)?;
        let tf = presets::for_volume(&volume);
        let scene = auto_scene(volume, segments, tf)?;
        let mut s = self.state()?;
        s.set_scene(scene, name.to_string());
        Ok(s.summary())
    }

    /// Sets one option, as the viewer's controls do:
    /// - `step`: sample distance in voxels (of the smallest spacing), > 0;
    /// - `interpolation` (axis-aligned two-slice blend), `shading`, `skipping`,
    ///   `early_termination` (the slicers' culling): `on` or `off`;
    /// - `opacity_correction`: `auto`, `off`, `per-slice`, `per-fragment`;
    /// - `classification`: `auto` (the default: chosen per scene), `post` or `preintegrated`;
    /// - `slices_per_pass` (the slicers): `auto` or how many slices one fragment composites;
    /// - `projection`: `ortho` or `perspective` (40 degrees);
    /// - `preset`: the transfer function, `ct`, `mri` (over the volume's range) or `auto`
    ///   (the one the command line picks for this volume);
    /// - `clip` (the clipping plane, off at first), `clip_flip` (keep the other side): `on`
    ///   or `off`; `clip_normal`: `x`, `y`, `z` or `NX,NY,NZ` (world frame, any length but
    ///   zero); `clip_offset`: the plane's offset along the normal as a fraction of the whole
    ///   volume's bounding radius, in `[-1, 1]` (the plane keeps `n . p <= d`, `--clip`'s);
    /// - `crop`: `X0:X1,Y0:Y1,Z0:Z1`, half-open voxel ranges of the whole volume (`--crop`'s;
    ///   the whole volume, or `none`, clears it).
    ///
    /// A label map takes `mode` composite only and no `preset` (its table colours it:
    /// [`App::set_label`]).
    ///
    /// A refused value leaves the setting as it was.
    pub fn set(&self, key: &str, value: &str) -> Result<(), JsError> {
        let mut s = self.state()?;
        s.generation += 1;
        let o = &mut s.options;
        match key {
            "aim" => {
                s.aim = match value {
                    "off" => None,
                    db => {
                        let db: f64 = db.parse().map_err(|_| {
                            JsError::new(&format!("aim: {value:?} is not off or a PSNR in dB"))
                        })?;
                        Quality::target_psnr(db).map_err(js_err)?.target()
                    }
                };
            }
            "step" => {
                let v: f64 = value
                    .parse()
                    .map_err(|_| JsError::new(&format!("step: {value:?} is not a number")))?;
                if !(v.is_finite() && v > 0.0 && v <= 64.0) {
                    return Err(JsError::new(&format!("step {v} must be in (0, 64] voxels")));
                }
                s.step_voxels = v;
            }
            "interpolation" => o.axis_aligned.interpolation = on_off(key, value)?,
            "slices_per_pass" => {
                let n = match value {
                    "auto" => None,
                    n => match n.parse::<u32>() {
                        Ok(n) if n > 0 => Some(n),
                        _ => {
                            return Err(JsError::new(&format!(
                                "slices_per_pass: {value:?} is not auto or a whole number from 1"
                            )))
                        }
                    },
                };
                o.axis_aligned.slices_per_pass = n;
                o.view_aligned.slices_per_pass = n;
            }
            "skipping" => {
                let on = on_off(key, value)?;
                o.raycast.empty_space_skipping = on;
                o.axis_aligned.empty_space_skipping = on;
                o.view_aligned.empty_space_skipping = on;
            }
            "early_termination" => {
                // On: the threshold that follows the step, as the command line's default.
                let t = if on_off(key, value)? {
                    volslice::scene::optics::Termination::Auto
                } else {
                    volslice::scene::optics::Termination::Off
                };
                o.raycast.early_termination = t;
                o.axis_aligned.early_termination = t;
                o.view_aligned.early_termination = t;
            }
            "opacity_correction" => {
                let c = value.parse().map_err(js_err)?;
                o.raycast.opacity_correction = c;
                o.axis_aligned.opacity_correction = c;
                o.view_aligned.opacity_correction = c;
            }
            "classification" => {
                let c = value.parse().map_err(js_err)?;
                o.reference.classification = c;
                o.raycast.classification = c;
                o.axis_aligned.classification = c;
                o.view_aligned.classification = c;
            }
            "shading" => {
                let light = on_off(key, value)?.then(Light::default);
                s.scene.set_light(light);
            }
            "view" => {
                s.scene.camera.view = volslice::View::parse(value).map_err(js_err)?;
            }
            "mode" => {
                if s.labels.is_some() && value != "composite" {
                    return Err(JsError::new(&format!(
                        "mode: a label map renders in composite mode only, not {value}"
                    )));
                }
                let old = std::mem::replace(&mut s.mode, value.to_string());
                if let Err(e) = s.apply_mode() {
                    s.mode = old;
                    return Err(js_err(e));
                }
            }
            "iso" => {
                let f: f64 = value
                    .parse()
                    .map_err(|_| JsError::new(&format!("iso: {value:?} is not a number")))?;
                if !(0.0..=1.0).contains(&f) {
                    return Err(JsError::new(&format!(
                        "iso {f} must be a fraction of the value range in [0, 1]"
                    )));
                }
                s.iso_fraction = f;
                s.apply_mode().map_err(js_err)?;
            }
            "projection" => {
                let mut camera = s.scene.camera;
                camera.projection = match value {
                    "ortho" => Projection::Orthographic { height: None },
                    "perspective" => Projection::Perspective { fov_y_deg: 40.0 },
                    _ => {
                        return Err(JsError::new(&format!(
                            "projection: {value:?} is not ortho or perspective"
                        )))
                    }
                };
                s.scene.camera = camera;
            }
            "clip" | "clip_flip" | "clip_normal" | "clip_offset" => {
                let old = s.clip;
                let c = &mut s.clip;
                match key {
                    "clip" => c.enabled = on_off(key, value)?,
                    "clip_flip" => c.flip = on_off(key, value)?,
                    "clip_normal" => c.normal = parse_normal(value)?,
                    _ => c.offset_fraction = parse_offset(value)?,
                }
                if let Err(e) = s.apply_clip() {
                    s.clip = old;
                    return Err(js_err(e));
                }
            }
            "crop" => {
                let dims = s.scene.whole_volume().dims();
                let region = if value == "none" {
                    VoxelBox::whole(dims)
                } else {
                    VoxelBox::parse(value, dims).map_err(js_err)?
                };
                // The same region is free (no re-upload); a new one re-uploads its voxels.
                s.scene = s.scene.clone().with_crop(region).map_err(js_err)?;
            }
            "preset" => {
                if s.labels.is_some() {
                    return Err(JsError::new(
                        "preset: a label map is coloured by its label table (the Labels list)",
                    ));
                }
                let tf = match value {
                    "auto" => presets::for_volume(s.scene.whole_volume()),
                    name => {
                        let (lo, hi) = s.scene.whole_volume().value_range();
                        presets::by_name(name, lo, hi).map_err(js_err)?
                    }
                };
                s.scene.set_transfer_function(tf);
            }
            _ => return Err(JsError::new(&format!("unknown option {key:?}"))),
        }
        Ok(())
    }

    /// Replaces the transfer function by one in volslice's JSON form (the editor's, and
    /// `--tf`'s). Refused for a label map, which its label table colours ([`App::set_label`]).
    pub fn set_transfer_function(&self, json: &str) -> Result<(), JsError> {
        let tf = TransferFunction::from_json(json).map_err(js_err)?;
        let mut s = self.state()?;
        if s.labels.is_some() {
            return Err(JsError::new(
                "transfer function: a label map is coloured by its label table (set_label)",
            ));
        }
        s.scene.set_transfer_function(tf);
        s.generation += 1;
        Ok(())
    }

    /// A label map's labels as JSON, ascending by value: `[{"value", "name" (or null),
    /// "color": [r, g, b] (linear), "srgb": "#rrggbb" (for a colour input), "opacity",
    /// "visible", "voxels"}, ...]`; `[]` for a scalar volume.
    pub fn labels(&self) -> Result<String, JsError> {
        let s = self.state()?;
        let Some(l) = &s.labels else {
            return Ok("[]".into());
        };
        let rows: Vec<serde_json::Value> = l
            .table
            .entries()
            .iter()
            .map(|e| {
                let hex = e
                    .color
                    .map(|c| (linear_to_srgb(c) * 255.0).round() as u8)
                    .map(|b| format!("{b:02x}"))
                    .concat();
                let voxels = l
                    .counts
                    .binary_search_by_key(&e.value, |c| c.0)
                    .map_or(0, |i| l.counts[i].1);
                serde_json::json!({
                    "value": e.value,
                    "name": e.name,
                    "color": e.color,
                    "srgb": format!("#{hex}"),
                    "opacity": e.opacity,
                    "visible": e.visible,
                    "voxels": voxels,
                })
            })
            .collect();
        Ok(serde_json::Value::Array(rows).to_string())
    }

    /// Edits label `value` of a label map and recolours the scene: `field` `visible` (`on` or
    /// `off`), `color` (`#rrggbb`, sRGB as a colour input gives it, or `r,g,b` linear) or
    /// `opacity` (per opacity unit distance, in `[0, 1]`). A refused edit leaves the table as
    /// it was.
    pub fn set_label(&self, value: f64, field: &str, setting: &str) -> Result<(), JsError> {
        let mut s = self.state()?;
        s.generation += 1;
        let Some(l) = s.labels.as_mut() else {
            return Err(JsError::new("label: the volume shown is not a label map"));
        };
        if value.fract() != 0.0 || value.abs() > 1e15 {
            return Err(JsError::new(&format!(
                "label: {value} is not a label value"
            )));
        }
        let v = value as i64;
        let table = match field {
            "visible" => {
                let on = on_off("label visible", setting)?;
                l.table.edited(v, |e| e.visible = on)
            }
            "color" => {
                let rgb = parse_label_color(setting)?;
                l.table.edited(v, |e| e.color = rgb)
            }
            "opacity" => {
                let a = setting.parse::<f64>().map_err(|_| {
                    JsError::new(&format!("label opacity: {setting:?} is not a number"))
                })?;
                l.table.edited(v, |e| e.opacity = a)
            }
            _ => {
                return Err(JsError::new(&format!(
                    "label: unknown field {field:?} (visible, color, opacity)"
                )))
            }
        }
        .map_err(js_err)?;
        let tf = table.transfer_function().map_err(js_err)?;
        l.table = table;
        s.scene.set_transfer_function(tf);
        Ok(())
    }

    /// A label map's table as CSV (`value,name,r,g,b,a,visible`, linear RGB): the file
    /// `--labels-table` reads, which [`App::flags`] names `labels.csv` once the table is edited.
    pub fn labels_csv(&self) -> Result<String, JsError> {
        let s = self.state()?;
        let l = s
            .labels
            .as_ref()
            .ok_or_else(|| JsError::new("labels: the volume shown is not a label map"))?;
        Ok(l.table.to_csv())
    }

    /// The transfer function in volslice's JSON form.
    pub fn transfer_function(&self) -> Result<String, JsError> {
        Ok(self.state()?.scene.transfer_function().to_json())
    }

    /// The histogram of the volume's values in `bins` equal bins over its range, as counts
    /// (for the transfer-function editor), followed by the range's two ends.
    pub fn histogram(&self, bins: u32) -> Result<Vec<f64>, JsError> {
        let s = self.state()?;
        let bins = bins.clamp(1, 4096) as usize;
        let h = volslice::scene::histogram::Histogram::of(s.scene.whole_volume(), bins);
        let (lo, hi) = h.range;
        let mut counts: Vec<f64> = h.counts.iter().map(|&c| c as f64).collect();
        counts.extend([lo, hi]);
        Ok(counts)
    }

    /// The whole volume's voxels along x, y, z (the crop's ranges).
    pub fn dims(&self) -> Result<Vec<u32>, JsError> {
        Ok(self.state()?.scene.whole_volume().dims().to_vec())
    }

    /// The command line's flags for the page's clipping plane, crop and label table
    /// (`--clip=NX,NY,NZ,D`, `--crop=X0:X1,Y0:Y1,Z0:Z1`, and `--labels-table=labels.csv` once a
    /// label map's table is edited: the file [`App::labels_csv`] gives; empty without any):
    /// `volslice render` with them draws the page's scene. A label map as loaded needs no
    /// flag: the command line's `--labels auto` takes it for one with the same table.
    pub fn flags(&self) -> Result<String, JsError> {
        Ok(self.state()?.flags())
    }

    /// Orbits the camera to `azimuth` and `elevation` (degrees, the command line's
    /// `--azimuth`/`--elevation`) and zooms by `zoom` (1 fits the volume).
    pub fn set_camera(&self, azimuth: f64, elevation: f64, zoom: f64) -> Result<(), JsError> {
        if !(azimuth.is_finite() && elevation.is_finite() && zoom.is_finite() && zoom > 0.0) {
            return Err(JsError::new(&format!(
                "camera: azimuth {azimuth}, elevation {elevation}, zoom {zoom} must be finite \
                 and the zoom positive"
            )));
        }
        let mut s = self.state()?;
        let mut camera = s.scene.camera;
        camera.azimuth_deg = azimuth;
        camera.elevation_deg = elevation.clamp(-90.0, 90.0);
        s.scene.camera = camera;
        s.zoom = zoom;
        Ok(())
    }

    /// Renders the scene with `method` (`raycast`, `axis`, `view`) into `width x height` and
    /// keeps the image; resolves to a JSON object of the frame's statistics (`millis`: submit
    /// to pixels read back).
    #[allow(
        clippy::await_holding_refcell_ref,
        reason = "the state is held for the whole frame on purpose: a call made meanwhile gets \
                  the busy error from try_borrow_mut, never a second mutable borrow"
    )]
    pub fn render(&self, method: String, width: u32, height: u32) -> js_sys::Promise {
        let state = self.state.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let mut s = borrow(&state)?;
            let method: Method = method.parse().map_err(js_err)?;
            if method == Method::Reference {
                return Err(JsError::new(
                    "the page renders the GPU methods; the CPU reference is the comparison's",
                )
                .into());
            }
            let mut spec = s.spec(width, height)?;
            let mut scene = s.zoomed(width, height)?;
            let mut config = s.options.config(method);
            // With a quality target, the choice for this method (relaxed where the view moved
            // since it was made); without one, or after a refusal, the page's step.
            let aim = match s.aimed(method, width, height) {
                Some((choice, exact)) => {
                    let b = choice.best();
                    let factor = if exact { 1.0 } else { INTERACTION_FACTOR };
                    spec.sample_distance = Some(b.sample_distance * factor);
                    scene = choice.scene(&scene);
                    // The probes' renderer: the choice's termination, the scene's fixed
                    // classification.
                    config = config.with_early_termination(Termination::At(b.termination));
                    let order = b.estimate.map_or(1.0, |e| e.order);
                    let relaxed = choice.target * factor.powf(order);
                    format!(
                        "{{\"target_rmse\":{:e},\"relaxed\":{},\"about_rmse\":{relaxed:e},\
                         \"step_voxels\":{},\"classification\":\"{}\",\"termination\":{},\
                         \"estimated_rmse\":{}}}",
                        choice.target,
                        !exact,
                        b.sample_distance * factor / scene.volume().min_spacing(),
                        b.classification.name(),
                        b.termination,
                        b.estimate
                            .map_or("null".into(), |e| format!("{:e}", e.rmse)),
                    )
                }
                None => match (&s.aim, &s.aimed) {
                    (Some(_), Some((_, Err(why)))) => {
                        format!("{{\"refused\":{}}}", serde_json::Value::from(why.as_str()))
                    }
                    _ => "null".into(),
                },
            };
            let frame = s
                .renderer(config)
                .await?
                .render_async(&scene, &spec)
                .await
                .map_err(js_err)?;
            let st = frame.stats;
            let json = format!(
                "{{\"method\":\"{}\",\"millis\":{:.3},\"slices\":{},\"gpu_memory_bytes\":{},\
                 \"format\":\"{}\",\"resolved\":\"{}\",\"step_voxels\":{},\"aim\":{aim}}}",
                method.name(),
                st.timing.wall.as_secs_f64() * 1e3,
                st.slices.map_or("null".to_string(), |n| n.to_string()),
                st.gpu_memory_bytes,
                st.format_label(),
                // Classification and termination as chosen (no quotes or backslashes in it).
                st.resolved_summary(),
                spec.sample_distance(&scene).map_err(js_err)? / scene.volume().min_spacing(),
            );
            s.last = Some(frame.image);
            Ok(JsValue::from_str(&json))
        })
    }

    /// Whether a quality target is set and no choice (or refusal) has been made for `method`
    /// at `width x height` and the view as it is: the page calls [`App::choose`] once the view
    /// rests.
    pub fn aim_due(&self, method: &str, width: u32, height: u32) -> Result<bool, JsError> {
        let s = self.state()?;
        let method: Method = method.parse().map_err(js_err)?;
        let key = s.aim_key(method, width, height);
        Ok(s.aim.is_some() && s.aimed.as_ref().is_none_or(|(k, _)| *k != key))
    }

    /// Chooses the step, classification and early termination of `method` that reach the
    /// quality target (`set("aim", DB)`) at the least predicted frame time on this device
    /// at `width x height` and the view as it is: `volslice::quality::Search`, the native
    /// chooser's search, its probes' frames read back through futures. The first choice for
    /// a method calibrates its cost-model lines (at [`WEB_CALIBRATION_SIDES`]). Later frames of
    /// `method` take the choice ([`App::render`]). Resolves to JSON: the `--stats` target
    /// object (`volslice::quality::Choice::json`) plus `explain` (the candidates weighed, as
    /// `--explain` prints them), `calibration_s` (0 where the model had the method's lines) and
    /// `cost_model_key`; rejects with the refusal (e.g. the best reachable error), which the
    /// frames then show as `aim.refused`.
    #[allow(
        clippy::await_holding_refcell_ref,
        reason = "the state is held for the whole search on purpose: a call made meanwhile \
                  gets the busy error from try_borrow_mut, never a second mutable borrow"
    )]
    pub fn choose(&self, method: String, width: u32, height: u32) -> js_sys::Promise {
        let state = self.state.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let mut s = borrow(&state)?;
            let method: Method = method.parse().map_err(js_err)?;
            let target = s
                .aim
                .ok_or_else(|| JsError::new("choose: no quality target (set aim to a PSNR)"))?;
            s.spec(width, height)?;
            let key = s.aim_key(method, width, height);
            let outcome = choose_for(&mut s, method, target, width, height).await;
            let result = match &outcome {
                Ok((choice, calibration_s)) => {
                    let voxel = s.scene.volume().min_spacing();
                    let mut json = choice.json(voxel);
                    json["explain"] = choice.explain(voxel).into();
                    json["calibration_s"] = (*calibration_s).into();
                    json["cost_model_key"] = CostModel::key_of(&s.ctx).into();
                    Ok(JsValue::from_str(&json.to_string()))
                }
                Err(e) => Err(JsError::new(e).into()),
            };
            s.aimed = Some((key, outcome.map(|(c, _)| c)));
            result
        })
    }

    /// The cache key of this adapter's cost model (adapter, backend, driver and volslice
    /// version: `volslice::quality::CostModel::key_of`), for the page's cache.
    pub fn cost_model_key(&self) -> Result<String, JsError> {
        Ok(CostModel::key_of(&self.state()?.ctx))
    }

    /// The cost model as JSON (`""` before the first choice calibrated it), for the page to
    /// cache ([`App::set_cost_model`] takes it back).
    pub fn cost_model(&self) -> Result<String, JsError> {
        let s = self.state()?;
        Ok(s.model.as_ref().map_or(String::new(), |m| {
            serde_json::to_string(m).unwrap_or_default()
        }))
    }

    /// Takes a cost model the page cached. Refused, naming the reason, where it does not
    /// parse or is of another adapter, driver or volslice (the page drops it and the next
    /// choice calibrates again).
    pub fn set_cost_model(&self, json: &str) -> Result<(), JsError> {
        let mut s = self.state()?;
        let model: CostModel = serde_json::from_str(json)
            .map_err(|e| JsError::new(&format!("cost model: not a cost model ({e})")))?;
        let key = CostModel::key_of(&s.ctx);
        if model.key != key {
            return Err(JsError::new(&format!(
                "cost model: made on {:?}, not on this adapter ({key:?})",
                model.key
            )));
        }
        s.model = Some(model);
        Ok(())
    }

    /// The last rendered image over black, sRGB bytes (RGBA8, for a canvas).
    pub fn display_rgba8(&self) -> Result<Vec<u8>, JsError> {
        let s = self.state()?;
        let image = s
            .last
            .as_ref()
            .ok_or_else(|| JsError::new("nothing rendered yet"))?;
        Ok(display_bytes(image))
    }

    /// The last rendered image, linear premultiplied RGBA as f32 (what `render --out x.exr`
    /// writes), for comparing with the native renderers.
    pub fn image_f32(&self) -> Result<Vec<f32>, JsError> {
        let s = self.state()?;
        let image = s
            .last
            .as_ref()
            .ok_or_else(|| JsError::new("nothing rendered yet"))?;
        Ok(image.pixels().iter().flatten().copied().collect())
    }

    /// The comparison demo (`volslice compare`'s line-up: the CPU f64 reference, the GPU ray
    /// caster, axis-aligned slicing with and without the two-slice blend, view-aligned
    /// slicing, each at the page's options) at `width x height`, the reference at `reference_step`
    /// voxels (0: the methods' own step, as `compare` does by default). Resolves to JSON:
    /// `{"rows": [{label, rmse_color, rmse_alpha, psnr_color, max_abs_color, max_abs_alpha,
    /// millis}], "scale": [low_exp, high_exp]}`; the panels' images and heat maps stay for
    /// [`App::panel_rgba8`] and [`App::heat_rgba8`].
    #[allow(
        clippy::await_holding_refcell_ref,
        reason = "the state is held for the whole frame on purpose: a call made meanwhile gets \
                  the busy error from try_borrow_mut, never a second mutable borrow"
    )]
    pub fn compare(&self, width: u32, height: u32, reference_step: f64) -> js_sys::Promise {
        let state = self.state.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let mut s = borrow(&state)?;
            let spec = s.spec(width, height)?;
            let scene = s.zoomed(width, height)?;
            let mut ref_spec = spec;
            if reference_step > 0.0 {
                ref_spec.sample_distance = Some(reference_step * scene.volume().min_spacing());
            }
            let entries = default_entries(&s.options);
            let t0 = web_time::Instant::now();
            let mut reference_renderer = MethodConfig::Reference(s.options.reference)
                .renderer(None)
                .map_err(js_err)?;
            let reference = reference_renderer
                .render(&scene, &ref_spec)
                .map_err(js_err)?
                .image;
            let reference_millis = t0.elapsed().as_secs_f64() * 1e3;
            let mut panels = Vec::new();
            for entry in entries {
                let (image, millis) = if entry.config.method() == Method::Reference {
                    if ref_spec == spec {
                        (reference.clone(), reference_millis)
                    } else {
                        // The reference at the methods' step: its own sampling error.
                        let t = web_time::Instant::now();
                        let f = reference_renderer.render(&scene, &spec).map_err(js_err)?;
                        (f.image, t.elapsed().as_secs_f64() * 1e3)
                    }
                } else {
                    let r = s.renderer(entry.config).await?;
                    let in_entry =
                        |e: volslice::Error| JsError::new(&format!("{}: {e}", entry.label));
                    // One warm-up frame (shader compilation, uploads), then the timed one.
                    r.render_async(&scene, &spec).await.map_err(in_entry)?;
                    let f = r.render_async(&scene, &spec).await.map_err(in_entry)?;
                    (f.image, f.stats.timing.wall.as_secs_f64() * 1e3)
                };
                let m = metrics::compare_all(&image, &reference).map_err(js_err)?;
                let error = metrics::error_map(&image, &reference).map_err(js_err)?;
                panels.push(Panel {
                    label: entry.label,
                    image,
                    error,
                    metrics: m,
                    millis,
                });
            }
            let scale = heat_scale(panels.iter().map(|p| &p.metrics));
            let rows: Vec<String> = panels
                .iter()
                .map(|p| {
                    let m = &p.metrics;
                    format!(
                        "{{\"label\":{:?},\"rmse_color\":{},\"rmse_alpha\":{},\"psnr_color\":{},\
                         \"max_abs_color\":{},\"max_abs_alpha\":{},\"millis\":{:.3}}}",
                        p.label,
                        json_number(m.rmse_color),
                        json_number(m.rmse_alpha),
                        json_number(m.psnr_color),
                        json_number(m.max_abs_color),
                        json_number(m.max_abs_alpha),
                        p.millis
                    )
                })
                .collect();
            let json = format!(
                "{{\"rows\":[{}],\"scale\":[{},{}]}}",
                rows.join(","),
                scale.low_exp,
                scale.high_exp
            );
            s.panels = panels;
            s.scale = Some(scale);
            Ok(JsValue::from_str(&json))
        })
    }

    /// Panel `i` of the last comparison over black, sRGB bytes (RGBA8).
    pub fn panel_rgba8(&self, i: usize) -> Result<Vec<u8>, JsError> {
        let s = self.state()?;
        let p = s
            .panels
            .get(i)
            .ok_or_else(|| JsError::new("no such panel"))?;
        Ok(display_bytes(&p.image))
    }

    /// The error heat map of panel `i` against the reference on the comparison's shared
    /// logarithmic scale (RGBA8).
    pub fn heat_rgba8(&self, i: usize) -> Result<Vec<u8>, JsError> {
        let s = self.state()?;
        let p = s
            .panels
            .get(i)
            .ok_or_else(|| JsError::new("no such panel"))?;
        let scale = s.scale.ok_or_else(|| JsError::new("no comparison yet"))?;
        Ok(p.error
            .iter()
            .flat_map(|&e| {
                let [r, g, b] = scale.colour(e);
                [r, g, b, 255]
            })
            .collect())
    }

    /// The heat maps' colour bar, `width` pixels from the scale's lowest decade to its highest
    /// (RGBA8, one row).
    pub fn colour_bar_rgba8(&self, width: u32) -> Vec<u8> {
        let w = width.max(2);
        (0..w)
            .flat_map(|x| {
                let [r, g, b] = heat(x as f32 / (w - 1) as f32);
                [r, g, b, 255]
            })
            .collect()
    }

    /// Panel `i`'s image as linear premultiplied f32 RGBA.
    pub fn panel_f32(&self, i: usize) -> Result<Vec<f32>, JsError> {
        let s = self.state()?;
        let p = s
            .panels
            .get(i)
            .ok_or_else(|| JsError::new("no such panel"))?;
        Ok(p.image.pixels().iter().flatten().copied().collect())
    }
}

/// `clip_normal`'s value: `x`, `y`, `z` or three finite numbers, not all zero.
fn parse_normal(value: &str) -> Result<[f64; 3], JsError> {
    let bad = || {
        JsError::new(&format!(
            "clip_normal: {value:?} is not x, y, z or NX,NY,NZ (finite, not all zero)"
        ))
    };
    let n = match value {
        "x" => [1.0, 0.0, 0.0],
        "y" => [0.0, 1.0, 0.0],
        "z" => [0.0, 0.0, 1.0],
        _ => {
            let v: Vec<f64> = value
                .split(',')
                .map(|c| c.trim().parse::<f64>().map_err(|_| bad()))
                .collect::<Result<_, _>>()?;
            <[f64; 3]>::try_from(v).map_err(|_| bad())?
        }
    };
    if n.iter().any(|c| !c.is_finite()) || n.iter().all(|&c| c == 0.0) {
        return Err(bad());
    }
    Ok(n)
}

/// `clip_offset`'s value: a fraction of the bounding radius in `[-1, 1]`.
fn parse_offset(value: &str) -> Result<f64, JsError> {
    match value.parse::<f64>() {
        Ok(f) if (-1.0..=1.0).contains(&f) => Ok(f),
        _ => Err(JsError::new(&format!(
            "clip_offset: {value:?} is not a fraction of the bounding radius in [-1, 1]"
        ))),
    }
}

/// What a failed adapter request says, without the native advice (Mesa drivers) the library's
/// message carries.
fn no_adapter_reason(e: &volslice::Error) -> String {
    match e {
        volslice::Error::NoAdapter(why) => why.clone(),
        other => other.to_string(),
    }
}

/// A context on WebGL2. wgpu's WebGL backend offers an adapter only for a surface, so one is
/// made on a canvas of our own (never shown: frames are read back like WebGPU's).
async fn webgl2_context() -> Result<GpuContext, String> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::GL,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let canvas = web_sys::window()
        .and_then(|w| w.document())
        .and_then(|d| d.create_element("canvas").ok())
        .and_then(|e| wasm_bindgen::JsCast::dyn_into::<web_sys::HtmlCanvasElement>(e).ok())
        .ok_or("cannot create a canvas")?;
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| format!("no WebGL2 context: {e}"))?;
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            compatible_surface: Some(&surface),
            ..Default::default()
        })
        .await
        .map_err(|e| format!("no adapter: {e}"))?;
    let (required_features, required_limits) = volslice::gpu::device_requirements(&adapter);
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            required_features,
            required_limits,
            ..Default::default()
        })
        .await
        .map_err(|e| format!("no device: {e}"))?;
    drop(surface);
    Ok(GpuContext::from_parts(instance, adapter, device, queue))
}

/// A number as JSON has them (NaN and infinities as null).
fn json_number(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".into()
    }
}
