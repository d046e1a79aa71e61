//! The volume part of a viewer frame: the selected method's [`GpuRenderer`] draws into an
//! offscreen target of the chosen format, then [`DisplayPass`] composites it over the
//! background and encodes sRGB into the `rgba8unorm` texture egui shows. Needs no window.

use crate::error::{Error, Result};
use crate::gpu::GpuRenderer;
use crate::gpu::{DisplayPass, GpuContext, Target};
use crate::methods::MethodConfig;
use crate::render::{FrameSpec, Method};
use crate::scene::Scene;

use super::controls::{Aimed, Settings};

/// Format of the display texture: egui treats texture contents as sRGB-encoded values.
pub const DISPLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Linear background the volume is composited over (black, as in the lecture's viewer).
pub const BACKGROUND: [f32; 3] = [0.0, 0.0, 0.0];

/// What one [`VolumeView::encode`] drew.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewFrame {
    /// World-unit sample distance used.
    pub sample_distance: f64,
    /// Slices drawn (slicing methods).
    pub slices: Option<u32>,
    /// True when the display texture was (re)created: re-register it with egui.
    pub new_texture: bool,
}

struct DisplayImage {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
}

/// A renderer and the volume it last drew.
struct Drawn {
    config: MethodConfig,
    volume: std::sync::Weak<crate::scene::volume::Volume>,
    gpu: Box<dyn GpuRenderer>,
}

/// Draws the scene with the selected GPU method into an offscreen target and converts it for
/// display; the viewer's one path to the renderers. It keeps the renderers of the last two
/// volumes it drew, so that a scene's whole level and a view's detail ([`super::Refiner`])
/// alternate without uploading again.
pub struct VolumeView {
    ctx: GpuContext,
    /// Most recently used first; at most [`VolumeView::KEPT`].
    gpus: Vec<Drawn>,
    target: Option<Target>,
    display: Option<DisplayImage>,
    display_pass: DisplayPass,
}

impl VolumeView {
    /// A view on `ctx`; builds its renderer on the first frame.
    pub fn new(ctx: &GpuContext) -> Result<VolumeView> {
        Ok(VolumeView {
            ctx: ctx.clone(),
            gpus: Vec::new(),
            target: None,
            display: None,
            display_pass: DisplayPass::new(ctx, DISPLAY_FORMAT, BACKGROUND),
        })
    }

    /// Records one `width x height` frame of `scene` with `settings` on `encoder`: the volume
    /// into [`VolumeView::target`], then the display conversion into
    /// [`VolumeView::display_view`]. Rebuilds the renderer when a setting it fixes changed.
    /// Uploads go through the queue, so submit `encoder` before the next call.
    pub fn encode(
        &mut self,
        scene: &Scene,
        settings: &Settings,
        width: u32,
        height: u32,
        interacting: bool,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<ViewFrame> {
        self.encode_aimed(scene, settings, None, width, height, interacting, encoder)
    }

    /// [`VolumeView::encode`] with a quality target's choice: where `aimed` is one for the
    /// selected method, the frame takes its step (times the interaction factor while
    /// `interacting`), classification and early termination ([`Settings::frame_config`],
    /// [`Settings::frame_sample_distance`]); else the settings' own.
    #[expect(
        clippy::too_many_arguments,
        reason = "encode's arguments and the choice; a struct for one call would only rename them"
    )]
    pub fn encode_aimed(
        &mut self,
        scene: &Scene,
        settings: &Settings,
        aimed: Option<&Aimed>,
        width: u32,
        height: u32,
        interacting: bool,
        encoder: &mut wgpu::CommandEncoder,
    ) -> Result<ViewFrame> {
        settings.validate()?;
        let config = settings.frame_config(aimed);
        self.select(config, scene)?;
        let mut new_texture = false;
        let stale = self.target.as_ref().is_none_or(|t| {
            t.width() != width || t.height() != height || t.format() != settings.format
        });
        if stale {
            self.display = None;
            self.target = None;
            let target = Target::new(&self.ctx, width, height, settings.format)?;
            self.display = Some(self.make_display(&target)?);
            self.target = Some(target);
            new_texture = true;
        }
        let (Some(target), Some(display), Some(Drawn { gpu, .. })) =
            (&self.target, &self.display, self.gpus.first_mut())
        else {
            return Err(Error::Gpu {
                during: "preparing the viewer frame",
                message: "no target".into(),
            });
        };
        let spec = FrameSpec::new(width, height)
            .with_sample_distance(settings.frame_sample_distance(scene, interacting, aimed));
        let stats = gpu.prepare(scene, &spec, target.storage_format())?;
        gpu.encode(encoder, target.view())?;
        self.display_pass.encode(
            encoder,
            (target.view(), target.storage_format()),
            &display.view,
        )?;
        Ok(ViewFrame {
            sample_distance: spec.sample_distance.unwrap_or(f64::NAN),
            slices: stats.slices,
            new_texture,
        })
    }

    /// How many volumes' renderers are kept.
    const KEPT: usize = 2;

    /// Puts first a renderer of `config` for `scene`'s volume: the one that drew it last,
    /// else one whose volume is gone, else a new one (the least recently used of two goes).
    fn select(&mut self, config: MethodConfig, scene: &Scene) -> Result<()> {
        // Drop renderers of another configuration first: they may hold volume-sized textures.
        self.gpus.retain(|d| d.config == config);
        let arc = scene.volume_arc();
        let i = self
            .gpus
            .iter()
            .position(|d| {
                d.volume
                    .upgrade()
                    .is_some_and(|v| std::sync::Arc::ptr_eq(&v, arc))
            })
            .or_else(|| self.gpus.iter().position(|d| d.volume.strong_count() == 0));
        let drawn = match i {
            Some(i) => self.gpus.remove(i),
            None => {
                if self.gpus.len() >= Self::KEPT {
                    self.gpus.pop();
                }
                Drawn {
                    config,
                    volume: std::sync::Weak::new(),
                    gpu: config.gpu_renderer(&self.ctx)?,
                }
            }
        };
        self.gpus.insert(
            0,
            Drawn {
                volume: std::sync::Arc::downgrade(arc),
                ..drawn
            },
        );
        Ok(())
    }

    /// How many renderers (one per volume drawn lately) are kept.
    pub fn kept_renderers(&self) -> usize {
        self.gpus.len()
    }

    fn make_display(&self, target: &Target) -> Result<DisplayImage> {
        let texture = crate::gpu::resources::texture_2d(
            &self.ctx,
            "volslice viewer display",
            (target.width(), target.height(), 1),
            DISPLAY_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        )?;
        let view = texture.create_view(&Default::default());
        Ok(DisplayImage { texture, view })
    }

    /// The volume target of the last frame (linear premultiplied RGBA in the chosen format).
    pub fn target(&self) -> Option<&Target> {
        self.target.as_ref()
    }

    /// The display texture of the last frame: sRGB-encoded, opaque over [`BACKGROUND`].
    pub fn display_view(&self) -> Option<&wgpu::TextureView> {
        self.display.as_ref().map(|d| &d.view)
    }

    /// The display texture itself.
    pub fn display_texture(&self) -> Option<&wgpu::Texture> {
        self.display.as_ref().map(|d| &d.texture)
    }

    /// The method the current renderer draws with.
    pub fn method(&self) -> Option<Method> {
        self.gpus.first().map(|d| d.config.method())
    }
}
