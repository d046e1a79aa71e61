//! The window: winit events, the wgpu surface, egui, screenshots and the scripted self-test.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use crate::error::{Error, Result};
use crate::gpu::{GpuContext, TargetFormat};
use crate::render::Method;
use crate::scene::classification::ClassificationChoice;
use crate::scene::Scene;

use super::controls::{
    AimState, FrameTimes, Histogram, Orbit, Settings, ViewerMode, VIEWER_METHODS,
};
use super::labels::LabelEditor;
use super::tf_editor::TfEditor;
use super::volume_view::VolumeView;
use super::ViewerOptions;

fn win_err(e: impl std::fmt::Display) -> Error {
    Error::Window(e.to_string())
}

/// Runs the viewer until its window closes (or the self-test finishes).
pub(super) fn run(options: ViewerOptions) -> Result<()> {
    let event_loop = EventLoop::new().map_err(win_err)?;
    event_loop.set_control_flow(ControlFlow::Wait);
    let mut app = App {
        proxy: event_loop.create_proxy(),
        options: Some(options),
        running: None,
        result: Ok(()),
    };
    event_loop.run_app(&mut app).map_err(win_err)?;
    app.result
}

struct App {
    /// Wakes the loop from the level-of-detail reader's thread.
    proxy: winit::event_loop::EventLoopProxy<()>,
    options: Option<ViewerOptions>,
    running: Option<Running>,
    result: Result<()>,
}

/// What the UI asks for; input handlers and the self-test both go through these.
#[derive(Clone, Debug)]
enum Action {
    SetMethod(Method),
    Screenshot(Option<PathBuf>),
    Open(PathBuf),
}

struct Running {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    copy_to_surface: bool,
    ctx: GpuContext,
    frame: wgpu::Texture,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    volume_tex: Option<egui::TextureId>,
    view: VolumeView,
    scene: Scene,
    /// For an OME-Zarr store: the detail still views read.
    refiner: Option<super::Refiner>,
    /// Wakes the loop when a detail read ends.
    proxy: winit::event_loop::EventLoopProxy<()>,
    base_camera: crate::scene::camera::Camera,
    orbit: Orbit,
    settings: Settings,
    applied: Settings,
    histogram: Histogram,
    tf_editor: TfEditor,
    /// The "Labels" section, for a label map (which the scalar editor then leaves alone).
    labels: Option<LabelEditor>,
    times: FrameTimes,
    volume_times: FrameTimes,
    /// Volume image size in physical pixels, as the last layout left it.
    view_size: (u32, u32),
    /// Centre of the volume image in points (for the self-test's pointer).
    view_center: egui::Pos2,
    interacting: bool,
    was_interacting: bool,
    continuous: bool,
    actions: Vec<Action>,
    status: String,
    last_sample_distance: f64,
    /// The quality target's choices and when to make them.
    aim: AimState,
    /// The device's cost model and where it came from, once the quality target first needed it.
    cost_model: Option<(crate::quality::CostModel, String)>,
    /// The target the "aim at an error" checkbox turns on at (the last one set).
    aim_db: f64,
    screenshots: u32,
    autotest: Option<Autotest>,
    repaint_at: Option<Instant>,
}

struct Autotest {
    out: PathBuf,
    frame: u32,
    start_azimuth: f64,
    start_method: Method,
    switched_to: Option<Method>,
    /// The clipping plane and crop the self-test set.
    cut: Option<(
        super::controls::ClipControl,
        Option<crate::scene::volume::VoxelBox>,
    )>,
    /// Covered pixels of the volume frame before and after the cut.
    covered_before: Option<usize>,
    covered_after: Option<usize>,
    /// For a label map: the label the self-test hid, and the covered pixels after.
    hidden_label: Option<i64>,
    covered_hidden: Option<usize>,
    started: Instant,
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        let Some(options) = self.options.take() else {
            return;
        };
        match Running::new(event_loop, options, self.proxy.clone()) {
            Ok(r) => {
                r.window.request_redraw();
                self.running = Some(r);
            }
            Err(e) => {
                self.result = Err(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(r) = self.running.as_mut() else {
            return;
        };
        let response = r.egui_state.on_window_event(&r.window, &event);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                r.resize(size);
                r.window.request_redraw();
            }
            WindowEvent::RedrawRequested => match r.redraw() {
                Ok(Some(done)) => {
                    self.result = done;
                    event_loop.exit();
                }
                Ok(None) => {}
                Err(e) => {
                    if r.autotest.is_some() {
                        self.result = Err(e);
                        event_loop.exit();
                    } else {
                        r.status = format!("error: {e}");
                        log::error!("viewer: {e}");
                    }
                }
            },
            _ => {
                if response.repaint {
                    r.window.request_redraw();
                }
            }
        }
    }

    fn user_event(&mut self, _event_loop: &ActiveEventLoop, _event: ()) {
        // A level-of-detail read ended: draw it.
        if let Some(r) = self.running.as_ref() {
            r.window.request_redraw();
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let Some(r) = self.running.as_mut() else {
            return;
        };
        if r.autotest.is_some() || r.continuous {
            r.window.request_redraw();
            return;
        }
        match r.repaint_at {
            Some(t) if t <= Instant::now() => {
                r.repaint_at = None;
                r.window.request_redraw();
            }
            Some(t) => event_loop.set_control_flow(ControlFlow::WaitUntil(t)),
            None => event_loop.set_control_flow(ControlFlow::Wait),
        }
    }
}

fn install_fonts(ctx: &egui::Context) {
    let mut fonts = egui::FontDefinitions::empty();
    fonts.font_data.insert(
        "Ubuntu-Light".into(),
        Arc::new(egui::FontData::from_static(
            epaint_default_fonts::UBUNTU_LIGHT,
        )),
    );
    fonts.font_data.insert(
        "Hack".into(),
        Arc::new(egui::FontData::from_static(
            epaint_default_fonts::HACK_REGULAR,
        )),
    );
    fonts.families.insert(
        egui::FontFamily::Proportional,
        vec!["Ubuntu-Light".into(), "Hack".into()],
    );
    fonts.families.insert(
        egui::FontFamily::Monospace,
        vec!["Hack".into(), "Ubuntu-Light".into()],
    );
    ctx.set_fonts(fonts);
}

fn create_frame_texture(ctx: &GpuContext, config: &wgpu::SurfaceConfiguration) -> wgpu::Texture {
    ctx.device().create_texture(&wgpu::TextureDescriptor {
        label: Some("volslice viewer frame"),
        size: wgpu::Extent3d {
            width: config.width,
            height: config.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: config.format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

impl Running {
    pub(super) fn new(
        event_loop: &ActiveEventLoop,
        options: ViewerOptions,
        proxy: winit::event_loop::EventLoopProxy<()>,
    ) -> Result<Running> {
        let screen = event_loop
            .primary_monitor()
            .or_else(|| event_loop.available_monitors().next())
            .map(|m| (m.size().width, m.size().height));
        let (w, h) = options
            .size
            .unwrap_or_else(|| super::window_size_for(screen));
        let attrs = Window::default_attributes()
            .with_title(options.title.clone())
            .with_inner_size(PhysicalSize::new(w.max(64), h.max(64)));
        let window = Arc::new(event_loop.create_window(attrs).map_err(win_err)?);

        let mut desc =
            wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(window.clone()));
        if options.validation.unwrap_or(cfg!(debug_assertions)) {
            desc.flags |= wgpu::InstanceFlags::VALIDATION;
        }
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| win_err(format!("cannot create a surface for the window: {e}")))?;
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            compatible_surface: Some(&surface),
            ..Default::default()
        }))
        .map_err(|e| Error::NoAdapter(format!("none can present to the window: {e}")))?;
        let (required_features, required_limits) = crate::gpu::device_requirements(&adapter);
        let (device, queue) =
            pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
                label: Some("volslice viewer"),
                required_features,
                required_limits,
                ..Default::default()
            }))?;
        // The viewer is the host of this device: errors outside volslice's error scopes (egui's
        // and the surface's) are logged rather than aborting.
        device.on_uncaptured_error(std::sync::Arc::new(|e| {
            log::error!("uncaptured wgpu error: {e}")
        }));
        let caps = surface.get_capabilities(&adapter);
        let ctx = GpuContext::from_parts(instance, adapter, device, queue);
        log::info!("viewer: {}", ctx.describe());
        // A non-sRGB surface: egui blends in gamma space, as it is designed to.
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| win_err("the surface offers no format"))?;
        let copy_to_surface = caps.usages.contains(wgpu::TextureUsages::COPY_DST);
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | if copy_to_surface {
                    wgpu::TextureUsages::COPY_DST
                } else {
                    wgpu::TextureUsages::empty()
                },
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        ctx.scoped("configuring the window surface", || {
            surface.configure(ctx.device(), &config);
            Ok(())
        })?;
        let frame = create_frame_texture(&ctx, &config);

        let egui_ctx = egui::Context::default();
        install_fonts(&egui_ctx);
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(ctx.limits().max_texture_dimension_2d as usize),
        );
        let egui_renderer =
            egui_wgpu::Renderer::new(ctx.device(), format, egui_wgpu::RendererOptions::default());

        let settings = options.settings;
        settings.validate()?;
        let view = VolumeView::new(&ctx)?;
        let scene = options.scene;
        let labels = start_labels(&scene, &settings, options.labels)?;
        let histogram = Histogram::of(scene.whole_volume(), 128);
        let base_camera = scene.camera;
        let orbit = Orbit::from_camera(&base_camera);
        let autotest = options.autotest.map(|out| Autotest {
            out,
            frame: 0,
            start_azimuth: orbit.azimuth_deg,
            start_method: settings.method,
            switched_to: None,
            cut: None,
            covered_before: None,
            covered_after: None,
            hidden_label: None,
            covered_hidden: None,
            started: Instant::now(),
        });
        Ok(Running {
            window,
            surface,
            config,
            copy_to_surface,
            ctx,
            frame,
            egui_ctx,
            egui_state,
            egui_renderer,
            volume_tex: None,
            view,
            scene,
            refiner: options.lod.map(|l| refiner(l, &proxy)),
            proxy,
            base_camera,
            orbit,
            settings,
            applied: settings,
            histogram,
            tf_editor: TfEditor::default(),
            labels,
            times: FrameTimes::new(120),
            volume_times: FrameTimes::new(120),
            view_size: (size.width.max(1), size.height.max(1)),
            view_center: egui::Pos2::new(size.width as f32 * 0.6, size.height as f32 * 0.5),
            interacting: false,
            was_interacting: false,
            continuous: false,
            actions: Vec::new(),
            status: String::new(),
            last_sample_distance: f64::NAN,
            aim: AimState::default(),
            cost_model: None,
            aim_db: settings.target_psnr_db.unwrap_or(DEFAULT_TARGET_DB),
            screenshots: 0,
            autotest,
            repaint_at: None,
        })
    }

    pub(super) fn resize(&mut self, size: PhysicalSize<u32>) {
        if size.width == 0 || size.height == 0 {
            return;
        }
        self.config.width = size.width;
        self.config.height = size.height;
        self.surface.configure(self.ctx.device(), &self.config);
        self.frame = create_frame_texture(&self.ctx, &self.config);
    }

    /// One frame. `Some(result)` ends the viewer (the self-test finished).
    pub(super) fn redraw(&mut self) -> Result<Option<Result<()>>> {
        let mut start = Instant::now();
        let mut raw = self.egui_state.take_egui_input(&self.window);
        self.drive_autotest(&mut raw);
        let ppp = self.window.scale_factor() as f32;
        let egui_ctx = self.egui_ctx.clone();
        let full = egui_ctx.run_ui(raw, |ui| self.ui(ui, ppp));
        self.egui_state
            .handle_platform_output(&self.window, full.platform_output);
        let mut screenshot = None;
        for a in std::mem::take(&mut self.actions) {
            match a {
                Action::SetMethod(m) => self.set_method(m),
                Action::Screenshot(path) => screenshot = Some(path),
                Action::Open(path) => self.open(&path),
            }
        }
        if let Err(e) = self.settings.apply_to_scene(&mut self.scene) {
            // A setting the library refuses (a crop, a plane) is reported, never fatal; the
            // self-test fails on it.
            self.status = format!("error: {e}");
            log::warn!("viewer: {e}");
            if self.autotest.is_some() {
                return Err(e);
            }
        }
        if self.settings != self.applied {
            self.times.clear();
            self.volume_times.clear();
            self.applied = self.settings;
        }
        let (vw, vh) = self.view_size;
        self.scene.camera = self.orbit.camera(
            &self.base_camera,
            self.scene.whole_volume().bounding_radius(),
            vw,
            vh,
        );
        // The quality target chooses only when the camera and the pointer are still.
        let held = self.interacting || self.egui_ctx.input(|i| i.pointer.any_down());
        if self.update_aim(held) {
            start = Instant::now();
        }
        let aimed = self.aimed().copied();
        // A still view of an OME-Zarr store draws the detail it needs, once read.
        let detail = self
            .refiner
            .as_mut()
            .and_then(|r| r.frame(&self.scene, (vw, vh), !held));
        let drew_detail = detail.is_some();
        let drawn = detail.unwrap_or(&self.scene);

        let device = self.ctx.device().clone();
        let queue = self.ctx.queue().clone();
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("volslice viewer frame"),
        });
        match self.view.encode_aimed(
            drawn,
            &self.settings,
            aimed.as_ref(),
            vw,
            vh,
            self.interacting,
            &mut encoder,
        ) {
            Ok(vf) => {
                self.last_sample_distance = vf.sample_distance;
                if let Some(display) = self.view.display_view() {
                    match self.volume_tex {
                        None => {
                            self.volume_tex = Some(self.egui_renderer.register_native_texture(
                                &device,
                                display,
                                wgpu::FilterMode::Nearest,
                            ));
                            self.window.request_redraw();
                        }
                        Some(id) if vf.new_texture => {
                            self.egui_renderer.update_egui_texture_from_wgpu_texture(
                                &device,
                                display,
                                wgpu::FilterMode::Nearest,
                                id,
                            );
                        }
                        Some(_) => {}
                    }
                }
            }
            Err(e) if drew_detail => {
                // The GPU refused the view's detail (its texture, say): the view goes back to
                // the scene's level, saying why.
                self.status = format!("error: {e}");
                if let Some(r) = self.refiner.as_mut() {
                    r.detail_failed(&e);
                }
                self.window.request_redraw();
            }
            Err(e) => {
                // A bad setting (e.g. a format the device cannot blend) must not kill the
                // window: fall back to what worked and say why.
                self.status = format!("error: {e}");
                log::warn!("viewer: {e}");
                if self.autotest.is_some() {
                    return Err(e);
                }
                self.settings = Settings {
                    format: TargetFormat::Rgba16Float,
                    ..self.settings
                };
            }
        }

        // The volume goes first, on its own, so the readout can tell its time from the UI's.
        let volume_start = Instant::now();
        self.ctx.scoped("submitting the volume", || {
            queue.submit([std::mem::replace(
                &mut encoder,
                device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("volslice viewer ui"),
                }),
            )
            .finish()]);
            Ok(())
        })?;
        self.ctx.wait()?;
        self.volume_times.push(volume_start.elapsed());

        let prims = self.egui_ctx.tessellate(full.shapes, full.pixels_per_point);
        for (id, deltas) in &full.textures_delta.set {
            for delta in deltas {
                self.egui_renderer
                    .update_texture(&device, &queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [self.config.width, self.config.height],
            pixels_per_point: full.pixels_per_point,
        };
        let extra =
            self.egui_renderer
                .update_buffers(&device, &queue, &mut encoder, &prims, &screen);
        let frame_view = self.frame.create_view(&Default::default());
        self.paint_egui(&mut encoder, &frame_view, &prims, &screen);

        let surface_tex = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => Some(t),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.resize(self.window.inner_size());
                self.window.request_redraw();
                None
            }
            _ => None,
        };
        if let Some(t) = &surface_tex {
            if self.copy_to_surface {
                encoder.copy_texture_to_texture(
                    self.frame.as_image_copy(),
                    t.texture.as_image_copy(),
                    wgpu::Extent3d {
                        width: self.config.width.min(t.texture.width()),
                        height: self.config.height.min(t.texture.height()),
                        depth_or_array_layers: 1,
                    },
                );
            } else {
                let v = t.texture.create_view(&Default::default());
                self.paint_egui(&mut encoder, &v, &prims, &screen);
            }
        }
        self.ctx.scoped("submitting the viewer frame", || {
            queue.submit(extra.into_iter().chain([encoder.finish()]));
            Ok(())
        })?;
        if let Some(t) = surface_tex {
            self.window.pre_present_notify();
            queue.present(t);
        }
        // Wait so the readout measures the GPU's work, not just its queueing.
        self.ctx.wait()?;
        for id in &full.textures_delta.free {
            self.egui_renderer.free_texture(id);
        }
        self.times.push(start.elapsed());

        if let Some(path) = screenshot {
            let path = path.unwrap_or_else(|| {
                self.screenshots += 1;
                PathBuf::from(format!("volslice-screenshot-{:03}.png", self.screenshots))
            });
            match self.save_screenshot(&path) {
                Ok(()) => self.status = format!("wrote {}", path.display()),
                Err(e) => {
                    self.status = format!("screenshot failed: {e}");
                    if self.autotest.is_some() {
                        return Err(e);
                    }
                }
            }
            if let Some(t) = &self.autotest {
                return Ok(Some(self.finish_autotest(t, &path)));
            }
        }

        // Refine once the camera stops: one more frame at full quality.
        if self.was_interacting && !self.interacting {
            self.window.request_redraw();
        }
        self.was_interacting = self.interacting;
        let delay = full
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .map_or(Duration::MAX, |v| v.repaint_delay);
        if delay.is_zero() {
            self.window.request_redraw();
        } else if delay < Duration::from_secs(3600) {
            self.repaint_at = Some(Instant::now() + delay);
        }
        Ok(None)
    }

    pub(super) fn paint_egui(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        prims: &[egui::ClippedPrimitive],
        screen: &egui_wgpu::ScreenDescriptor,
    ) {
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("volslice viewer egui"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.1,
                        g: 0.1,
                        b: 0.1,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        self.egui_renderer
            .render(&mut pass.forget_lifetime(), prims, screen);
    }

    /// The quality target's choice the frames use: the last one, where the target is on and
    /// it was made for the selected method.
    pub(super) fn aimed(&self) -> Option<&super::controls::Aimed> {
        self.settings
            .target_psnr_db
            .and_then(|_| self.aim.aimed(self.settings.method))
    }

    pub(super) fn set_method(&mut self, m: Method) {
        if VIEWER_METHODS.contains(&m) {
            self.settings.method = m;
        }
    }

    pub(super) fn open(&mut self, path: &Path) {
        let lod = self.refiner.as_ref().map_or_else(
            || crate::io::lod::LevelOfDetail {
                view_window: false,
                ..Default::default()
            },
            |r| r.source().lod,
        );
        let gpu_budget = self
            .refiner
            .as_ref()
            .map_or(super::DEFAULT_DETAIL_GPU_BUDGET, |r| r.source().gpu_budget);
        match read_for_view(path, &self.base_camera, self.view_size, lod, gpu_budget) {
            Ok((scene, table, source)) => {
                let camera = self.scene.camera;
                let light = self.scene.light();
                self.histogram = Histogram::of(scene.whole_volume(), 128);
                self.labels = table.map(|t| LabelEditor::new(t, scene.whole_volume()));
                if self.labels.is_some() {
                    // A label map is composite and post-classified only.
                    self.settings.mode = ViewerMode::Composite;
                    if self.settings.classification == ClassificationChoice::PreIntegrated {
                        self.settings.classification = ClassificationChoice::Auto;
                    }
                }
                self.scene = scene.with_camera(camera).with_light(light);
                self.refiner = source.map(|l| refiner(l, &self.proxy));
                self.orbit.target = glam::DVec3::ZERO;
                self.orbit.zoom = 1.0;
                // The crop was in the old volume's voxels; the plane keeps its normal and
                // side, its offset within the new volume's radius.
                self.settings.crop = None;
                let r = self.scene.whole_volume().bounding_radius();
                self.settings.clip.offset = self.settings.clip.offset.clamp(-r, r);
                self.status = format!("opened {}", path.display());
                self.window
                    .set_title(&format!("volslice view - {}", path.display()));
            }
            Err(e) => self.status = format!("cannot open {}: {e}", path.display()),
        }
    }
}

/// The refiner of `source`, waking the window through `proxy` when a read ends.
fn refiner(
    source: super::LodSource,
    proxy: &winit::event_loop::EventLoopProxy<()>,
) -> super::Refiner {
    let proxy = proxy.clone();
    super::Refiner::new(source, move || {
        // The loop is gone when the window closed before the read ended.
        let _ = proxy.send_event(());
    })
}

/// The "Labels" section the viewer starts with: `given` (or the default table) for a label
/// map, whose settings must then be composite and not pre-integrated; `None` for a scalar
/// volume, for which a table is refused.
fn start_labels(
    scene: &Scene,
    settings: &Settings,
    given: Option<crate::scene::labels::LabelTable>,
) -> Result<Option<LabelEditor>> {
    let volume = scene.whole_volume();
    if !volume.is_labels() {
        if given.is_some() {
            return Err(Error::param(
                "labels",
                "a label table was given for a volume that is not a label map",
            ));
        }
        return Ok(None);
    }
    if settings.mode != ViewerMode::Composite {
        return Err(Error::Unsupported(format!(
            "a label map renders in composite mode only, not --mode {}",
            settings.mode.name()
        )));
    }
    crate::scene::labels::check_scene(scene, settings.classification)?;
    let table = match given {
        Some(t) => t,
        None => crate::scene::labels::LabelTable::default_for(volume)?,
    };
    Ok(Some(LabelEditor::new(table, volume)))
}

/// A dropped file read as the command line's `--labels auto` reads it: a label map (its
/// segment table where a `.seg.nrrd` header names one, else the default table) when
/// [`crate::scene::labels::auto_table`] takes it for one, else a scalar volume with its preset.
/// An OME-Zarr store is read by level of detail as `volslice view` reads it: the coarsest
/// level fine enough for a view of `size` through `camera` (fitted), whole, within `lod`'s
/// budget; its [`super::LodSource`] (with `gpu_budget` for the detail) comes with it.
fn read_for_view(
    path: &Path,
    camera: &crate::scene::camera::Camera,
    size: (u32, u32),
    lod: crate::io::lod::LevelOfDetail,
    gpu_budget: u64,
) -> Result<(
    Scene,
    Option<crate::scene::labels::LabelTable>,
    Option<super::LodSource>,
)> {
    use crate::scene::labels::{auto_table, VolumeKind};
    let (v, plan) = match crate::io::is_ome_zarr(path) {
        true => {
            let store = crate::io::lod::LodStore::open(path)?;
            let lod = crate::io::lod::LevelOfDetail {
                view_window: false,
                ..lod
            };
            let plan = store.plan(camera, size, None, lod)?;
            let selection = crate::io::ZarrSelection::default();
            let v = store.read(selection, &plan)?;
            let source = super::LodSource {
                store,
                selection,
                lod,
                base: plan.clone(),
                gpu_budget,
            };
            (v, Some((plan, source)))
        }
        false => (crate::io::read_volume(path)?, None),
    };
    let (v, tf, table) = match auto_table(&v, crate::io::read_segment_table(path)?)? {
        Some(table) => {
            let tf = table.transfer_function()?;
            (v.with_kind(VolumeKind::Labels)?, tf, Some(table))
        }
        None => {
            let tf = crate::scene::transfer::presets::for_volume(&v);
            (v, tf, None)
        }
    };
    match plan {
        Some((plan, source)) => Ok((plan.scene(v, tf)?, table, Some(source))),
        None => Ok((Scene::new(Arc::new(v), tf), table, None)),
    }
}

/// The target the panel's "aim at an error" starts at, in dB (RMSE 1e-2).
const DEFAULT_TARGET_DB: f64 = 40.0;

mod aim;
mod capture;
mod panel;
