//! Any [`GpuRenderer`] as a [`Renderer`]: an offscreen target of the renderer's format, the
//! frame timed and read back. What the command line, the tests and the benchmarks drive.

use crate::error::Result;
use crate::gpu::GpuRenderer;
use crate::gpu::{GpuTimer, Target};
use crate::render::{EncodeStats, Frame, FrameSpec, FrameStats, FrameTiming, Method, Renderer};
use crate::scene::Scene;

/// A GPU renderer drawing into its own offscreen [`Target`] (in the renderer's
/// [`GpuRenderer::format`], kept across frames of one size) and reading each frame back.
///
/// It dereferences to the renderer, so a method's own accessors (the axis-aligned stack
/// drawn, the ray caster's brick grid) stay at hand.
///
/// ```no_run
/// # fn main() -> volslice::Result<()> {
/// use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
/// use volslice::scene::phantom::Phantom;
/// use volslice::{FrameSpec, Renderer, Scene};
/// let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
/// let scene = Scene::new(Phantom::Ct.volume(64)?, Phantom::Ct.transfer_function());
/// let mut rc = RaycastRenderer::new(&ctx, RaycastOptions::default())?;
/// let frame = rc.render(&scene, &FrameSpec::new(256, 256))?;
/// println!("{:?} GPU, {} bytes", frame.stats.timing.gpu, frame.stats.gpu_memory_bytes);
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct Offscreen<R> {
    renderer: R,
    target: Option<Target>,
    timer: GpuTimer,
}

impl<R: super::GpuMethod> Offscreen<R> {
    /// The renderer `R` built from `options` on `ctx`, with its own target (e.g.
    /// `RaycastRenderer::new(&ctx, RaycastOptions::default())`).
    pub fn new(ctx: &crate::gpu::GpuContext, options: R::Options) -> Result<Offscreen<R>> {
        R::create(ctx, options).map(Offscreen::wrap)
    }
}

impl<R: GpuRenderer> Offscreen<R> {
    /// Wraps `renderer`; the target is created by the first frame.
    pub fn wrap(renderer: R) -> Offscreen<R> {
        let timer = GpuTimer::new(renderer.context());
        Offscreen {
            renderer,
            target: None,
            timer,
        }
    }

    /// The renderer.
    pub fn renderer(&self) -> &R {
        &self.renderer
    }

    /// The renderer, mutably.
    pub fn renderer_mut(&mut self) -> &mut R {
        &mut self.renderer
    }

    /// The renderer, without the target.
    pub fn into_inner(self) -> R {
        self.renderer
    }

    /// The target of the last frame.
    pub fn target(&self) -> Option<&Target> {
        self.target.as_ref()
    }
}

impl<R: GpuRenderer> Offscreen<R> {
    /// [`Renderer::render`] as a future, for the web, where nothing may block: the frame is
    /// submitted and read back asynchronously ([`Target::read_async`]); the same image. Its
    /// time is the wall time from submitting the frame to the pixels' arrival, readback
    /// included (GPU timestamps would need a second readback; fragments are not counted). GPU
    /// errors while preparing, drawing or reading it back are its error on every target
    /// ([`GpuContext::scoped_async`](crate::gpu::GpuContext::scoped_async)).
    pub async fn render_async(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        let ctx = self.renderer.context().clone();
        ctx.scoped_async("rendering a frame", self.frame_async(&ctx, scene, spec))
            .await
    }

    /// [`Offscreen::render_async`] inside its error scopes.
    async fn frame_async(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        scene: &Scene,
        spec: &FrameSpec,
    ) -> Result<Frame> {
        let format = self.renderer.format();
        let target = Target::ensure(&mut self.target, ctx, spec.width, spec.height, format)?;
        let prepared = self
            .renderer
            .prepare(scene, spec, target.storage_format())?;
        let start = web_time::Instant::now();
        let mut encoder = ctx.device().create_command_encoder(&Default::default());
        self.renderer.encode(&mut encoder, target.view())?;
        ctx.queue().submit([encoder.finish()]);
        let image = target.read_async(ctx).await?;
        let timing = FrameTiming {
            gpu: None,
            wall: start.elapsed(),
        };
        Ok(Frame {
            image,
            stats: self.stats(&prepared, timing, None),
        })
    }

    /// What a frame's statistics say besides its timing and fragment count.
    fn stats(
        &self,
        prepared: &EncodeStats,
        timing: FrameTiming,
        fragments: Option<u64>,
    ) -> FrameStats {
        FrameStats {
            timing,
            geometry_cpu: prepared.geometry_cpu,
            slices: prepared.slices,
            gpu_memory_bytes: self.renderer.gpu_memory_bytes()
                + self.target.as_ref().map_or(0, Target::memory_bytes),
            format: Some(self.renderer.format()),
            composite: self.renderer.composite_path(),
            passes: prepared.passes,
            fragments,
            bricks: prepared.bricks,
            classification: prepared.classification,
            termination: prepared.termination,
        }
    }
}

impl<R> std::ops::Deref for Offscreen<R> {
    type Target = R;
    fn deref(&self) -> &R {
        &self.renderer
    }
}

impl<R> std::ops::DerefMut for Offscreen<R> {
    fn deref_mut(&mut self) -> &mut R {
        &mut self.renderer
    }
}

impl<R: GpuRenderer> Renderer for Offscreen<R> {
    fn method(&self) -> Method {
        self.renderer.method()
    }

    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        let ctx = self.renderer.context().clone();
        let format = self.renderer.format();
        let target = Target::ensure(&mut self.target, &ctx, spec.width, spec.height, format)?;
        let prepared = self
            .renderer
            .prepare(scene, spec, target.storage_format())?;
        let renderer = &self.renderer;
        let timing = ctx.scoped("rendering a frame", || {
            self.timer
                .submit(&ctx, |enc| renderer.encode(enc, target.view()))
        })?;
        let image = target.read(&ctx)?;
        let fragments = self.renderer.fragment_count()?;
        Ok(Frame {
            image,
            stats: self.stats(&prepared, timing, fragments),
        })
    }

    fn set_fragment_counting(&mut self, on: bool) -> bool {
        self.renderer.set_fragment_counting(on)
    }

    /// The renderer's GPU memory and the target's.
    fn gpu_memory_bytes(&self) -> u64 {
        self.renderer.gpu_memory_bytes() + self.target.as_ref().map_or(0, Target::memory_bytes)
    }
}
