//! The volume part of a viewer frame: a GPU renderer's `encode` into an offscreen target of
//! the chosen format, then a small pass that composites it over the background and encodes
//! sRGB into an `rgba8unorm` texture that egui shows. Needs no window.

use crate::error::{Error, Result};
use crate::gpu::{GpuContext, Target, TargetFormat};
use crate::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use crate::methods::raycast::{RaycastOptions, RaycastRenderer};
use crate::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use crate::render::{FrameSpec, Method};
use crate::scene::Scene;

use super::controls::Settings;

/// Format of the display texture: egui treats texture contents as sRGB-encoded values.
pub const DISPLAY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Linear background the volume is composited over (black, as in the lecture's viewer).
pub const BACKGROUND: [f32; 3] = [0.0, 0.0, 0.0];

/// The settings a renderer fixes when it is built; a change rebuilds it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Key {
    method: Method,
    format: TargetFormat,
    interpolation: bool,
    opacity_correction: bool,
    early_termination: bool,
    empty_space_skipping: bool,
}

impl Key {
    fn of(s: &Settings) -> Key {
        Key {
            method: s.method,
            format: s.format,
            interpolation: s.interpolation,
            opacity_correction: s.opacity_correction,
            early_termination: s.early_termination,
            empty_space_skipping: s.empty_space_skipping,
        }
    }
}

#[expect(
    clippy::large_enum_variant,
    reason = "one renderer lives at a time, once per view; boxing buys nothing"
)]
enum Gpu {
    Raycast(RaycastRenderer),
    Axis(AxisAlignedRenderer),
    View(ViewAlignedRenderer),
}

impl Gpu {
    // The same option mapping as `methods::create`, kept concrete for `encode`.
    fn new(ctx: &GpuContext, s: &Settings) -> Result<Gpu> {
        let o = s.method_options();
        Ok(match s.method {
            Method::Raycast => Gpu::Raycast(RaycastRenderer::new(
                ctx,
                RaycastOptions {
                    format: o.format,
                    early_termination: o.early_termination,
                    empty_space_skipping: o.empty_space_skipping,
                    ..RaycastOptions::default()
                },
            )?),
            Method::AxisAligned => Gpu::Axis(AxisAlignedRenderer::new(
                ctx,
                AxisAlignedOptions {
                    format: o.format,
                    slices_per_pass: o.slices_per_pass,
                    interpolation: o.interpolation,
                    opacity_correction: s.axis_opacity_correction(),
                    ..AxisAlignedOptions::default()
                },
            )?),
            Method::ViewAligned => Gpu::View(ViewAlignedRenderer::new(
                ctx,
                ViewAlignedOptions {
                    format: o.format,
                    slices_per_pass: o.slices_per_pass,
                    opacity_correction: o.opacity_correction,
                    ..ViewAlignedOptions::default()
                },
            )?),
            Method::Reference => {
                return Err(Error::param(
                    "method",
                    "the CPU reference is not interactive; use raycast, axis or view",
                ))
            }
        })
    }

    fn encode(
        &mut self,
        scene: &Scene,
        spec: &FrameSpec,
        encoder: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        format: wgpu::TextureFormat,
    ) -> Result<Option<u32>> {
        match self {
            Gpu::Raycast(r) => r.encode(scene, spec, encoder, view, format).map(|()| None),
            Gpu::Axis(r) => r
                .encode(scene, spec, encoder, view, format)
                .map(|s| Some(s.slices)),
            Gpu::View(r) => r.encode(scene, spec, encoder, view, format).map(|()| None),
        }
    }
}

/// What one [`VolumeView::encode`] drew.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewFrame {
    /// World-unit sample distance used.
    pub sample_distance: f64,
    /// Slices drawn (axis-aligned only).
    pub slices: Option<u32>,
    /// True when the display texture was (re)created: re-register it with egui.
    pub new_texture: bool,
}

struct Display {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    bind_group: wgpu::BindGroup,
}

/// Draws the scene with the selected GPU method into an offscreen target and converts it for
/// display; the viewer's one path to the renderers.
pub struct VolumeView {
    ctx: GpuContext,
    gpu: Option<(Key, Gpu)>,
    target: Option<Target>,
    display: Option<Display>,
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::RenderPipeline,
}

impl VolumeView {
    /// A view on `ctx`; builds its renderer on the first frame.
    pub fn new(ctx: &GpuContext) -> Result<VolumeView> {
        ctx.scoped("creating the viewer's display pass", || {
            let device = ctx.device();
            let shader = crate::shaders::module(device, "viewer_display.wgsl");
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("volslice viewer display"),
                // textureLoad only: any float format, rgba32float included.
                entries: &[crate::gpu::resources::texture_entry(
                    0,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    wgpu::TextureSampleType::Float { filterable: false },
                )],
            });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice viewer display"),
                // Group 0 is the common prelude's, unused by the display pass.
                bind_group_layouts: &[None, Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = crate::gpu::resources::BufferlessPipeline {
                label: "volslice viewer display",
                layout: &pipeline_layout,
                module: &shader,
                vertex: "vs_main",
                fragment: "fs_main",
                format: DISPLAY_FORMAT,
                blend: None,
                constants: &[
                    ("BG_R", f64::from(BACKGROUND[0])),
                    ("BG_G", f64::from(BACKGROUND[1])),
                    ("BG_B", f64::from(BACKGROUND[2])),
                ],
            }
            .create(device);
            Ok(VolumeView {
                ctx: ctx.clone(),
                gpu: None,
                target: None,
                display: None,
                layout,
                pipeline,
            })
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
        settings.validate()?;
        let key = Key::of(settings);
        if self.gpu.as_ref().map(|(k, _)| *k) != Some(key) {
            // Drop the old renderer first: it may hold a volume-sized texture.
            self.gpu = None;
            self.gpu = Some((key, Gpu::new(&self.ctx, settings)?));
        }
        let mut new_texture = false;
        // The image the display pass samples: in the settings' format where the device renders
        // it, else (rgba32float on GL) rgba16float, into which the slicers copy their
        // f32-composited image once (a single rounding, for display only).
        let shown = if settings.format.renderable(&self.ctx) {
            settings.format
        } else {
            TargetFormat::Rgba16Float
        };
        let stale = self
            .target
            .as_ref()
            .is_none_or(|t| t.width() != width || t.height() != height || t.format() != shown);
        if stale {
            self.display = None;
            self.target = None;
            let target = Target::new(&self.ctx, width, height, shown)?;
            self.display = Some(self.make_display(&target)?);
            self.target = Some(target);
            new_texture = true;
        }
        let (Some(target), Some(display), Some((_, gpu))) =
            (&self.target, &self.display, &mut self.gpu)
        else {
            return Err(Error::Gpu {
                during: "preparing the viewer frame",
                message: "no target".into(),
            });
        };
        let spec = settings.frame_spec(scene, width, height, interacting);
        let slices = gpu.encode(scene, &spec, encoder, target.view(), shown.wgpu())?;
        self.ctx.scoped("recording the viewer's display pass", || {
            let mut pass = crate::gpu::resources::color_pass(
                encoder,
                "volslice viewer display",
                &display.view,
                wgpu::LoadOp::Clear(wgpu::Color::BLACK),
            );
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(1, &display.bind_group, &[]);
            pass.draw(0..3, 0..1);
            Ok(())
        })?;
        Ok(ViewFrame {
            sample_distance: spec.sample_distance.unwrap_or(f64::NAN),
            slices,
            new_texture,
        })
    }

    fn make_display(&self, target: &Target) -> Result<Display> {
        self.ctx
            .scoped("creating the viewer's display texture", || {
                let device = self.ctx.device();
                let texture = device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("volslice viewer display"),
                    size: wgpu::Extent3d {
                        width: target.width(),
                        height: target.height(),
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: DISPLAY_FORMAT,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING
                        | wgpu::TextureUsages::COPY_SRC,
                    view_formats: &[],
                });
                let view = texture.create_view(&Default::default());
                let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("volslice viewer display"),
                    layout: &self.layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(target.view()),
                    }],
                });
                Ok(Display {
                    texture,
                    view,
                    bind_group,
                })
            })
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
        self.gpu.as_ref().map(|(k, _)| k.method)
    }
}
