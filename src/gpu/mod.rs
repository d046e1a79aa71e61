//! Headless GPU context, offscreen targets, readback and the resources every GPU renderer shares.

pub mod bricks;
pub mod composite;
pub(crate) mod counter;
pub(crate) mod culling;
pub mod occupancy;
mod offscreen;
pub(crate) mod pipeline;
pub mod present;
mod probe;
mod renderer;
pub(crate) mod resources;
pub(crate) mod scene_binding;
mod target;
mod timer;
pub(crate) mod volume;
pub(crate) mod volume_format;

pub use crate::format::{CompositePath, FormatChoice, TargetFormat};
pub use crate::render::FrameTiming;
pub use offscreen::Offscreen;
pub use present::DisplayPass;
pub use probe::FormatProbe;
pub(crate) use renderer::{composite_only, not_prepared, resolve_frame};
pub use renderer::{GpuMethod, GpuRenderer};
pub use scene_binding::{
    scene_bind_group_layout, GpuTransferFunction, SceneBinding, SceneUniforms, LUT_SIZE,
};
pub use target::{fragment_entry, storage_format, Target};
pub use timer::GpuTimer;
pub use volume::GpuVolume;
pub use volume_format::{VolumeFormat, FILTER_TOLERANCE};

use std::sync::{Arc, Mutex, Weak};

use crate::error::{Error, Result};
use crate::scene::volume::Volume;

/// Optional features volslice uses when the adapter has them.
pub const OPTIONAL_FEATURES: wgpu::Features = wgpu::Features::FLOAT32_FILTERABLE
    .union(wgpu::Features::FLOAT32_BLENDABLE)
    .union(wgpu::Features::TIMESTAMP_QUERY)
    .union(wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS)
    .union(wgpu::Features::PIPELINE_STATISTICS_QUERY)
    .union(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM);

/// How to pick an adapter.
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// Backends to consider; `None` honours `WGPU_BACKEND` and otherwise tries all.
    pub backends: Option<wgpu::Backends>,
    /// Adapter name substring (case-insensitive); `None` honours `WGPU_ADAPTER_NAME`.
    pub adapter_name: Option<String>,
    /// Turn on wgpu's validation and debug flags (on by default in debug builds).
    pub validation: Option<bool>,
}

/// A wgpu device with what volslice learned about it.
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
/// println!("{}", ctx.describe());
/// # Ok(()) }
/// ```
#[derive(Clone)]
pub struct GpuContext {
    inner: Arc<Inner>,
}

struct Inner {
    _instance: wgpu::Instance,
    adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    /// Volumes uploaded on this device, shared by every renderer that draws the same volume in
    /// the same format ([`GpuContext::upload_volume`]). Weak on both sides: an upload lives as
    /// long as some renderer holds it.
    uploads: Mutex<Vec<SharedUpload>>,
    /// The volume-format probe's measurements, taken the first time they are asked for.
    probes: std::sync::OnceLock<Vec<FormatProbe>>,
}

struct SharedUpload {
    volume: Weak<Volume>,
    format: VolumeFormat,
    gpu: Weak<GpuVolume>,
}

/// The features and limits a device needs for every volslice method at its best: the
/// [`OPTIONAL_FEATURES`] the adapter offers and all of its limits (volumes may need more than
/// wgpu's defaults, e.g. more than 256 array layers). An application that creates its own
/// device for volslice requests these, merged with its own needs, then wraps it with
/// [`GpuContext::from_parts`].
pub fn device_requirements(adapter: &wgpu::Adapter) -> (wgpu::Features, wgpu::Limits) {
    (adapter.features() & OPTIONAL_FEATURES, adapter.limits())
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.inner.info.name)
            .field("backend", &self.inner.info.backend)
            .finish()
    }
}

impl GpuContext {
    /// Creates a headless context: picks an adapter, requests the optional features it offers
    /// and all of its limits (volumes may need more than the defaults, e.g. > 256 array layers).
    pub fn new(options: &ContextOptions) -> Result<GpuContext> {
        pollster::block_on(Self::new_async(options))
    }

    /// The async form of [`GpuContext::new`].
    pub async fn new_async(options: &ContextOptions) -> Result<GpuContext> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle().with_env();
        if let Some(b) = options.backends {
            desc.backends = b;
        }
        let validation = options.validation.unwrap_or(cfg!(debug_assertions));
        if validation {
            desc.flags |= wgpu::InstanceFlags::VALIDATION;
        }
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let wanted_name = options
            .adapter_name
            .clone()
            .or_else(|| std::env::var("WGPU_ADAPTER_NAME").ok())
            .map(|s| s.to_lowercase());
        let adapter = match &wanted_name {
            Some(name) => {
                let adapters = instance.enumerate_adapters(backends).await;
                let names: Vec<String> = adapters
                    .iter()
                    .map(|a| {
                        let i = a.get_info();
                        format!("{} ({:?})", i.name, i.backend)
                    })
                    .collect();
                adapters
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(name))
                    .ok_or_else(|| {
                        Error::NoAdapter(format!(
                            "none matches WGPU_ADAPTER_NAME={name:?}; found {names:?}"
                        ))
                    })?
            }
            None => instance
                .request_adapter(&wgpu::RequestAdapterOptions::default())
                .await
                .map_err(|e| Error::NoAdapter(format!("backends {backends:?}: {e}")))?,
        };
        let (features, limits) = device_requirements(&adapter);
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("volslice"),
                required_features: features,
                required_limits: limits,
                ..Default::default()
            })
            .await?;
        // Errors outside an error scope are bugs in volslice; log them rather than abort, the
        // scoped call that follows will also see the broken state.
        device.on_uncaptured_error(Arc::new(|e| log::error!("uncaptured wgpu error: {e}")));
        Ok(GpuContext::wrap(instance, adapter, device, queue))
    }

    /// Wraps a device an application created, e.g. one compatible with its window surface:
    /// volslice renders on the application's device and queue and leaves its error handling
    /// alone (volslice's own calls run inside error scopes). Request
    /// [`device_requirements`] when creating the device, or renderers will refuse (or fall
    /// back from) what needs the missing features.
    pub fn from_parts(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
    ) -> GpuContext {
        GpuContext::wrap(instance, adapter, device, queue)
    }

    #[cfg_attr(
        target_arch = "wasm32",
        allow(
            clippy::arc_with_non_send_sync,
            reason = "wgpu's handles are not Send on the web, which runs this on one thread"
        )
    )]
    fn wrap(
        instance: wgpu::Instance,
        adapter: wgpu::Adapter,
        device: wgpu::Device,
        queue: wgpu::Queue,
    ) -> GpuContext {
        let info = adapter.get_info();
        GpuContext {
            inner: Arc::new(Inner {
                _instance: instance,
                adapter,
                device,
                queue,
                info,
                uploads: Mutex::new(Vec::new()),
                probes: std::sync::OnceLock::new(),
            }),
        }
    }

    /// `volume` as a 3D texture in `format`: the upload another renderer on this context
    /// already holds for the same volume (the same `Arc`) and format, else a new one
    /// ([`GpuVolume::new`]). The texture is freed when the last holder drops it.
    #[cfg_attr(
        target_arch = "wasm32",
        allow(
            clippy::arc_with_non_send_sync,
            reason = "wgpu's handles are not Send on the web, which runs this on one thread"
        )
    )]
    pub fn upload_volume(
        &self,
        volume: &Arc<Volume>,
        format: VolumeFormat,
    ) -> Result<Arc<GpuVolume>> {
        let same = |u: &SharedUpload| {
            u.format == format && std::ptr::eq(u.volume.as_ptr(), Arc::as_ptr(volume))
        };
        {
            let mut uploads = self.inner.uploads.lock().unwrap_or_else(|e| e.into_inner());
            uploads.retain(|u| u.gpu.strong_count() > 0 && u.volume.strong_count() > 0);
            if let Some(gpu) = uploads
                .iter()
                .find(|u| same(u))
                .and_then(|u| u.gpu.upgrade())
            {
                return Ok(gpu);
            }
        }
        // Uploaded outside the lock: a large volume takes a while.
        let gpu = Arc::new(GpuVolume::new(self, volume, format)?);
        let mut uploads = self.inner.uploads.lock().unwrap_or_else(|e| e.into_inner());
        uploads.push(SharedUpload {
            volume: Arc::downgrade(volume),
            format,
            gpu: Arc::downgrade(&gpu),
        });
        Ok(gpu)
    }

    /// The device.
    pub fn device(&self) -> &wgpu::Device {
        &self.inner.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.inner.queue
    }

    /// The adapter.
    pub fn adapter(&self) -> &wgpu::Adapter {
        &self.inner.adapter
    }

    /// Adapter name, backend, device type.
    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.inner.info
    }

    /// The features the device was created with.
    pub fn features(&self) -> wgpu::Features {
        self.inner.device.features()
    }

    /// The limits the device was created with.
    pub fn limits(&self) -> wgpu::Limits {
        self.inner.device.limits()
    }

    /// True when the device has all of `f`.
    pub fn has(&self, f: wgpu::Features) -> bool {
        self.features().contains(f)
    }

    /// How exactly this device filters each volume format it can sample (`gpu::probe`):
    /// measured once per context, the first time it is asked (a few milliseconds), and what
    /// [`VolumeFormat::best`] picks by. Empty on the web, where the probe's readback cannot
    /// block, and where the probe failed (logged as a warning).
    pub fn format_probes(&self) -> &[FormatProbe] {
        self.inner.probes.get_or_init(|| {
            if cfg!(target_arch = "wasm32") {
                return Vec::new();
            }
            probe::run(self).unwrap_or_else(|e| {
                log::warn!("the volume-format probe failed ({e}); picking by features alone");
                Vec::new()
            })
        })
    }

    /// One paragraph about the adapter and what it can do, for logs and reports.
    pub fn describe(&self) -> String {
        let i = &self.inner.info;
        let l = self.limits();
        let yes = |f| if self.has(f) { "yes" } else { "no" };
        format!(
            "{} ({:?}, {:?}, driver {} {}); max 3D texture {}, 2D {}, array layers {}; \
             float32 filterable: {}, float32 blendable: {}, 16-bit norm textures: {}, timestamps: {}",
            i.name,
            i.backend,
            i.device_type,
            i.driver,
            i.driver_info,
            l.max_texture_dimension_3d,
            l.max_texture_dimension_2d,
            l.max_texture_array_layers,
            yes(wgpu::Features::FLOAT32_FILTERABLE),
            yes(wgpu::Features::FLOAT32_BLENDABLE),
            yes(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM),
            yes(wgpu::Features::TIMESTAMP_QUERY),
        )
    }

    /// Runs `f` inside validation and out-of-memory error scopes and turns any error wgpu
    /// reports into [`Error::Gpu`].
    ///
    /// On the web (wasm32) nothing may block, and popping an error scope is a promise: `f` runs
    /// without scopes there, and an error reaches the device's uncaptured-error handler (the
    /// browser's console) instead of the caller.
    pub fn scoped<T>(&self, during: &'static str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        #[cfg(target_arch = "wasm32")]
        {
            let _ = during;
            f()
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            let device = &self.inner.device;
            let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
            let out = f();
            let v = pollster::block_on(validation.pop());
            let o = pollster::block_on(oom.pop());
            if let Some(e) = v.or(o) {
                return Err(Error::Gpu {
                    during,
                    message: e.to_string(),
                });
            }
            out
        }
    }

    /// [`GpuContext::scoped`] around a future, on every target: the scopes are popped after it
    /// completes, which on the web (where popping is a promise) is the only way a GPU error
    /// becomes the caller's error instead of a console message. Scopes are a stack per device:
    /// nothing else may push or pop on this device while `f` runs.
    pub async fn scoped_async<T>(
        &self,
        during: &'static str,
        f: impl std::future::Future<Output = Result<T>>,
    ) -> Result<T> {
        let device = &self.inner.device;
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f.await;
        let v = validation.pop().await;
        let o = oom.pop().await;
        if let Some(e) = v.or(o) {
            return Err(Error::Gpu {
                during,
                message: e.to_string(),
            });
        }
        out
    }

    /// Blocks until the GPU has finished all submitted work. On the web (wasm32) nothing may
    /// block: this only lets wgpu make progress (WebGL2 needs the poll) and returns; submissions
    /// stay ordered, and readbacks wait for their own map ([`GpuContext::map_read_async`]).
    pub fn wait(&self) -> Result<()> {
        if cfg!(target_arch = "wasm32") {
            let _ = self.inner.device.poll(wgpu::PollType::Poll);
            return Ok(());
        }
        self.inner
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| Error::Gpu {
                during: "waiting for the GPU",
                message: e.to_string(),
            })
    }

    /// Before a copy out of a texture for reading back: on native GL, waits for the work
    /// submitted so far. On GL (Mesa's llvmpipe 22.3 through EGL), a copy submitted while a
    /// frame that drew into the texture and then sampled it (a display pass) was still
    /// running read the texture as it was before that frame, in most runs; waiting for the
    /// frame first reads what it drew (`tests/rendering/embedding.rs`, two renderers taking
    /// turns). The map waits for the GPU anyway, so this costs the overlap of one copy.
    pub(crate) fn settle_before_readback(&self) -> Result<()> {
        if self.info().backend == wgpu::Backend::Gl && !cfg!(target_arch = "wasm32") {
            self.wait()?;
        }
        Ok(())
    }

    /// Maps `slice` for reading, waits for the GPU, and returns the mapped bytes (unmap the
    /// buffer after dropping them). Readback failures become [`Error::Readback`].
    ///
    /// Blocking: on the web (wasm32), where the map completes only once control returns to the
    /// browser, this is an error; [`GpuContext::map_read_async`] works everywhere.
    pub(crate) fn map_read(&self, slice: wgpu::BufferSlice<'_>) -> Result<wgpu::BufferView> {
        if cfg!(target_arch = "wasm32") {
            return Err(Error::Readback(
                "a blocking readback is not possible on the web; use the async one \
                 (Target::read_async)"
                    .into(),
            ));
        }
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| Error::Readback(e.to_string()))?
            .map_err(|e| Error::Readback(e.to_string()))?;
        slice
            .get_mapped_range()
            .map_err(|e| Error::Readback(format!("{e:?}")))
    }

    /// [`GpuContext::map_read`] as a future: on native it waits for the GPU as that does; on
    /// the web it resolves when the browser has mapped the buffer.
    pub(crate) async fn map_read_async(
        &self,
        slice: wgpu::BufferSlice<'_>,
    ) -> Result<wgpu::BufferView> {
        let state = std::sync::Arc::new(std::sync::Mutex::new(MapState::default()));
        let done = state.clone();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let mut s = done.lock().unwrap_or_else(|e| e.into_inner());
            s.result = Some(r.map_err(|e| e.to_string()));
            if let Some(w) = s.waker.take() {
                w.wake();
            }
        });
        if !cfg!(target_arch = "wasm32") {
            self.wait()?;
        }
        #[cfg(target_arch = "wasm32")]
        if self.inner.info.backend == wgpu::Backend::Gl {
            // WebGL2 maps a buffer only when wgpu is polled after the browser has signalled the
            // GPU's fence, which it does between tasks: poll, and give the browser a turn.
            while state
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .result
                .is_none()
            {
                let _ = self.inner.device.poll(wgpu::PollType::Poll);
                web::next_task().await;
            }
        }
        MapFuture(state).await.map_err(Error::Readback)?;
        slice
            .get_mapped_range()
            .map_err(|e| Error::Readback(format!("{e:?}")))
    }

    /// Checks that a 3D texture of `dims` fits the device.
    pub fn check_3d(&self, what: &str, dims: [u32; 3]) -> Result<()> {
        let max = self.limits().max_texture_dimension_3d;
        if dims.iter().any(|&d| d > max) {
            return Err(Error::DeviceLimit {
                what: what.to_string(),
                needed: format!("{}x{}x{}", dims[0], dims[1], dims[2]),
                allowed: format!("max_texture_dimension_3d = {max}"),
            });
        }
        Ok(())
    }

    /// Checks that a 2D texture array of `width x height x layers` fits the device.
    pub fn check_2d_array(&self, what: &str, width: u32, height: u32, layers: u32) -> Result<()> {
        let l = self.limits();
        if width > l.max_texture_dimension_2d || height > l.max_texture_dimension_2d {
            return Err(Error::DeviceLimit {
                what: what.to_string(),
                needed: format!("{width}x{height}"),
                allowed: format!("max_texture_dimension_2d = {}", l.max_texture_dimension_2d),
            });
        }
        if layers > l.max_texture_array_layers {
            return Err(Error::DeviceLimit {
                what: what.to_string(),
                needed: format!("{layers} layers"),
                allowed: format!("max_texture_array_layers = {}", l.max_texture_array_layers),
            });
        }
        Ok(())
    }
}

/// Where a buffer map's callback leaves its result for [`MapFuture`].
#[derive(Default)]
struct MapState {
    result: Option<std::result::Result<(), String>>,
    waker: Option<std::task::Waker>,
}

/// Resolves when the map callback has run.
struct MapFuture(std::sync::Arc<std::sync::Mutex<MapState>>);

impl std::future::Future for MapFuture {
    type Output = std::result::Result<(), String>;

    fn poll(
        self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Self::Output> {
        let mut s = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match s.result.take() {
            Some(r) => std::task::Poll::Ready(r),
            None => {
                s.waker = Some(cx.waker().clone());
                std::task::Poll::Pending
            }
        }
    }
}

/// What waiting needs on the web.
#[cfg(target_arch = "wasm32")]
mod web {
    use wasm_bindgen::{JsCast, JsValue};

    /// Resolves in a later task of the browser's event loop (`setTimeout(resolve, 0)`), after
    /// it has had its turn: what a WebGL2 fence needs to signal.
    pub(super) async fn next_task() {
        let promise = js_sys::Promise::new(&mut |resolve, _| {
            let set_timeout = js_sys::Reflect::get(&js_sys::global(), &"setTimeout".into())
                .ok()
                .and_then(|f| f.dyn_into::<js_sys::Function>().ok());
            match set_timeout {
                Some(f) => {
                    let _ = f.call2(&JsValue::NULL, &resolve, &JsValue::from(0));
                }
                // No timers (not a browser or worker): resolve at once.
                None => {
                    let _ = resolve.call0(&JsValue::NULL);
                }
            }
        });
        let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
    }
}
