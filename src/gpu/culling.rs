//! The stencil both slicers' empty-space skipping and occlusion culling draw through, and the
//! occlusion check.
//!
//! A frame with skipping or culling on is drawn in *units* (one slice, or one pass of several
//! slices, [`crate::methods::skipping`]), each with its own stencil reference, increasing from
//! one. Every slice fragment passes the stencil test only where its unit's reference is
//! greater than the stored value and then stores it ([`StencilUse::Units`]): a pixel covered
//! by several boxes of one unit runs its fragment once, and once per unit.
//!
//! **Occlusion culling** (front to back only): every few units a check pass reads the image
//! so far and sets the stencil to 255 where its alpha has reached the threshold
//! ([`StencilUse::Mark`], `shaders/occlusion.wgsl`). No unit's reference exceeds 255, so the
//! rasteriser rejects every later fragment there before the fragment shader runs (the slice
//! shaders of these pipelines never discard, which keeps the test early). What the rejected
//! slices would have added is at most `1 - alpha <= 1 - threshold` per channel, the bound of
//! the ray caster's early termination. References run out after 254 units; the stencil is
//! then cleared and, when culling, checked again at once.
//!
//! Where the shader composites (ping-pong between two images), a pixel a pass does not touch
//! keeps the value of the pass before last in the image it writes. So each pass also covers
//! what the pass before it covered (the slicers' unit lists, `with_previous`: a pass that
//! adds nothing rewrites the same value), and the check copies each newly opaque pixel into
//! the image the next pass writes, after which both images hold its final value.

use crate::error::Result;
use crate::gpu::counter::FragmentCounter;
use crate::gpu::pipeline::{F32Bits, Overrides, PipelineCache, PipelineDesc};
use crate::gpu::GpuContext;
use crate::scene::optics::Termination;

/// The stencil value of a culled pixel: above every unit's reference.
const OPAQUE: u32 = 255;

/// The most units one stencil clear serves (references 1 to 254).
const MAX_REF: u32 = 254;

/// Slices between two occlusion checks (rounded to whole units, at least one). A check is a
/// full-screen pass of one fetch per pixel, and it ends the render pass, which on llvmpipe
/// costs about as much again; measured on lavapipe (CT phantom 256^3, 512x512, 0.5 voxel,
/// axis-aligned, culling alone): 0.64x the frame rate of no culling checking every 8 slices,
/// 0.67x every 16, 0.80x every 64. View-aligned passes are 64 slices by default, so both
/// slicers check every 64.
const CHECK_SLICES: u32 = 64;

/// The face to cull so that only the back faces of the boxes drawn through the stencil are
/// rasterised (each covered pixel once, the camera inside a box included): the front faces,
/// or the back ones when the box frame is mirrored (their winding on screen is then reversed,
/// [`CameraFrame::mirrored`](crate::CameraFrame::mirrored)).
pub(crate) fn box_back_faces(mirrored: bool) -> wgpu::Face {
    if mirrored {
        wgpu::Face::Back
    } else {
        wgpu::Face::Front
    }
}

pub(crate) use crate::gpu::pipeline::{StencilUse, STENCIL_FORMAT};

/// What a slicer's frame spends fragments on.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct CullOptions {
    /// Empty-space skipping (the slicer draws only the occupied boxes).
    pub(crate) skipping: bool,
    /// Occlusion culling (front to back only); each frame's threshold is
    /// [`Culling::set_threshold`]'s.
    pub(crate) termination: Termination,
}

impl CullOptions {
    /// Whether frames draw through the stencil at all.
    pub(crate) fn active(&self) -> bool {
        self.skipping || self.termination.is_on()
    }
}

/// What the occlusion check compiles in (occlusion.wgsl's `override` constant).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct OcclusionOverrides {
    /// `THRESHOLD`: the opacity from which a pixel is opaque.
    threshold: F32Bits,
}

impl Overrides for OcclusionOverrides {
    fn constants(&self) -> Vec<(&'static str, f64)> {
        vec![("THRESHOLD", f64::from(self.threshold.get()))]
    }
}

/// The stencil image, the occlusion check's pipelines and the unit loops of both composite
/// paths.
#[derive(Debug)]
pub(crate) struct Culling {
    options: CullOptions,
    /// The frame's occlusion threshold (`None`: no check).
    threshold: Option<f32>,
    module: wgpu::ShaderModule,
    image_layout: wgpu::BindGroupLayout,
    pipelines: PipelineCache<OcclusionOverrides>,
    layout_float: wgpu::PipelineLayout,
    layout_bits: wgpu::PipelineLayout,
    stencil: Option<(wgpu::TextureView, (u32, u32))>,
    mark: Option<wgpu::RenderPipeline>,
    /// Units between checks.
    check_every: u32,
}

/// An image the check reads, and its format: the frame (hardware blending) or the image so
/// far (bit patterns).
pub(crate) enum MarkSource<'a> {
    /// A float image through a bind group of [`Culling::image_layout`].
    Float(&'a wgpu::BindGroup),
    /// Bit patterns through a bind group of the composite's `prev_image_layout`.
    Bits(&'a wgpu::BindGroup),
}

impl Culling {
    /// The culling of a slicer whose shader-composited passes read the image so far through
    /// `prev_layout`.
    pub(crate) fn new(
        ctx: &GpuContext,
        options: CullOptions,
        prev_layout: &wgpu::BindGroupLayout,
    ) -> Culling {
        let device = ctx.device();
        let module = crate::shaders::module(device, "occlusion.wgsl");
        let image_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("volslice occlusion image"),
            entries: &[crate::gpu::resources::texture_entry(
                0,
                wgpu::ShaderStages::FRAGMENT,
                wgpu::TextureViewDimension::D2,
                wgpu::TextureSampleType::Float { filterable: false },
            )],
        });
        let layout = |groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("volslice occlusion"),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        Culling {
            options,
            threshold: None,
            layout_float: layout(&[None, Some(&image_layout)]),
            layout_bits: layout(&[None, None, Some(prev_layout)]),
            module,
            image_layout,
            pipelines: PipelineCache::default(),
            stencil: None,
            mark: None,
            check_every: CHECK_SLICES,
        }
    }

    /// The options.
    pub(crate) fn options(&self) -> CullOptions {
        self.options
    }

    /// The next frame's occlusion threshold (`None`: no check), where culling is on.
    pub(crate) fn set_threshold(&mut self, t: Option<f32>) {
        self.threshold = t.filter(|_| self.options.termination.is_on());
    }

    /// Layout of the float image the hardware path's check reads (bind group 1).
    pub(crate) fn image_layout(&self) -> &wgpu::BindGroupLayout {
        &self.image_layout
    }

    /// Sets up a `size` frame of `slices_per_unit` slices a unit whose images have
    /// `image_format` (`rgba32uint`: the shader composites): the stencil image and the check.
    pub(crate) fn prepare(
        &mut self,
        ctx: &GpuContext,
        size: (u32, u32),
        image_format: wgpu::TextureFormat,
        slices_per_unit: u32,
    ) -> Result<()> {
        if self.stencil.as_ref().is_none_or(|(_, s)| *s != size) {
            self.stencil = None;
            let texture = crate::gpu::resources::texture_2d(
                ctx,
                "volslice stencil",
                (size.0, size.1, 1),
                STENCIL_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )?;
            self.stencil = Some((texture.create_view(&Default::default()), size));
        }
        self.check_every = (CHECK_SLICES / slices_per_unit.max(1)).max(1);
        self.mark = match self.threshold {
            None => None,
            Some(t) => {
                let bits = image_format == wgpu::TextureFormat::Rgba32Uint;
                let (layout, fragment) = if bits {
                    (&self.layout_bits, "fs_mark_bits")
                } else {
                    (&self.layout_float, "fs_mark")
                };
                let mut desc = PipelineDesc::bufferless(
                    "volslice occlusion check",
                    layout,
                    &self.module,
                    ("vs_full", fragment),
                    image_format,
                )
                .stencil(Some(StencilUse::Mark))
                .overrides(OcclusionOverrides {
                    threshold: F32Bits::new(t),
                });
                if !bits {
                    desc = desc.no_target();
                }
                Some(self.pipelines.get(ctx, &desc)?)
            }
        };
        Ok(())
    }

    /// Bytes held: the stencil image.
    pub(crate) fn memory_bytes(&self) -> u64 {
        self.stencil
            .as_ref()
            .map_or(0, |(_, (w, h))| u64::from(*w) * u64::from(*h))
    }

    fn stencil_view(&self) -> Result<&wgpu::TextureView> {
        self.stencil
            .as_ref()
            .map(|(v, _)| v)
            .ok_or_else(|| crate::Error::Gpu {
                during: "recording a frame",
                message: "the stencil image was not prepared: call prepare before encode".into(),
            })
    }

    /// Records the occlusion check into a pass on `color` (the next image, for bit patterns)
    /// or on the stencil alone.
    fn record_mark(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        color: Option<&wgpu::TextureView>,
        stencil: wgpu::LoadOp<u32>,
        source: &MarkSource<'_>,
    ) -> Result<()> {
        let Some(mark) = &self.mark else {
            return Ok(());
        };
        let mut pass = begin(
            encoder,
            "volslice occlusion check",
            color,
            wgpu::LoadOp::Load,
            self.stencil_view()?,
            stencil,
        );
        pass.set_pipeline(mark);
        match source {
            MarkSource::Float(g) => pass.set_bind_group(1, *g, &[]),
            MarkSource::Bits(g) => pass.set_bind_group(2, *g, &[]),
        }
        pass.set_stencil_reference(OPAQUE);
        pass.draw(0..3, 0..1);
        Ok(())
    }

    /// Records `units` units blended by the hardware into `frame` (cleared first): `begin`
    /// sets up each render pass (pipeline, bind groups, buffers), `unit` draws unit `i`. With
    /// culling, `source` reads `frame` for the checks; `counter` counts the fragments.
    pub(crate) fn record_hardware(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        (frame, source): (&wgpu::TextureView, Option<&wgpu::BindGroup>),
        (units, counter): (u32, Option<&FragmentCounter>),
        mut begin_pass: impl FnMut(&mut wgpu::RenderPass<'_>),
        mut unit: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
    ) -> Result<()> {
        let stencil = self.stencil_view()?;
        let culling = self.mark.is_some() && source.is_some();
        let every = if culling { self.check_every } else { MAX_REF }.min(MAX_REF);
        let mut next_ref = 1;
        let mut u = 0;
        loop {
            let end = (u + every).min(units);
            let first = u == 0;
            let mut stencil_load = wgpu::LoadOp::Load;
            if first || next_ref + (end - u) > MAX_REF + 1 {
                stencil_load = wgpu::LoadOp::Clear(0);
                next_ref = 1;
            }
            if let (true, false, Some(g)) = (culling, first, source) {
                self.record_mark(encoder, None, stencil_load, &MarkSource::Float(g))?;
                stencil_load = wgpu::LoadOp::Load;
            }
            let color_load = if first {
                wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT)
            } else {
                wgpu::LoadOp::Load
            };
            let mut pass = begin(
                encoder,
                label,
                Some(frame),
                color_load,
                stencil,
                stencil_load,
            );
            let begun = counter.is_some_and(|c| c.begin(&mut pass));
            begin_pass(&mut pass);
            for i in u..end {
                pass.set_stencil_reference(next_ref);
                next_ref += 1;
                unit(&mut pass, i);
            }
            FragmentCounter::end(&mut pass, begun);
            drop(pass);
            u = end;
            if u >= units {
                return Ok(());
            }
        }
    }

    /// Records `units` shader-composited passes between images `a` and `b` (a view and the
    /// bind group reading it, each), as `PingPong::record` does: `a` is cleared, pass 0 reads
    /// it and writes `b`, and so on; bind group 2 is set before `begin_pass`. Returns whether
    /// the result is in `b`.
    pub(crate) fn record_shader(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        (units, counter): (u32, Option<&FragmentCounter>),
        [a, b]: [(&wgpu::TextureView, &wgpu::BindGroup); 2],
        mut begin_pass: impl FnMut(&mut wgpu::RenderPass<'_>),
        mut unit: impl FnMut(&mut wgpu::RenderPass<'_>, u32),
    ) -> Result<bool> {
        let stencil = self.stencil_view()?;
        let clear = wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT);
        drop(crate::gpu::resources::color_pass(
            encoder, label, a.0, clear,
        ));
        if units == 0 {
            drop(crate::gpu::resources::color_pass(
                encoder, label, b.0, clear,
            ));
        }
        let mut next_ref = 1;
        for i in 0..units {
            let (read, write) = if i % 2 == 0 { (a, b) } else { (b, a) };
            let mut stencil_load = wgpu::LoadOp::Load;
            if i == 0 || next_ref > MAX_REF {
                stencil_load = wgpu::LoadOp::Clear(0);
                next_ref = 1;
            }
            let restarted = stencil_load != wgpu::LoadOp::Load;
            if self.mark.is_some() && i > 0 && (i % self.check_every == 0 || restarted) {
                self.record_mark(
                    encoder,
                    Some(write.0),
                    stencil_load,
                    &MarkSource::Bits(read.1),
                )?;
                stencil_load = wgpu::LoadOp::Load;
            }
            let color_load = if i == 0 { clear } else { wgpu::LoadOp::Load };
            let mut pass = begin(
                encoder,
                label,
                Some(write.0),
                color_load,
                stencil,
                stencil_load,
            );
            pass.set_bind_group(2, read.1, &[]);
            let begun = counter.is_some_and(|c| c.begin(&mut pass));
            begin_pass(&mut pass);
            pass.set_stencil_reference(next_ref);
            next_ref += 1;
            unit(&mut pass, i);
            FragmentCounter::end(&mut pass, begun);
        }
        Ok(units % 2 == 1)
    }
}

/// A render pass on `color` (if any) and the stencil image.
fn begin<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<&wgpu::TextureView>,
    color_load: wgpu::LoadOp<wgpu::Color>,
    stencil: &wgpu::TextureView,
    stencil_load: wgpu::LoadOp<u32>,
) -> wgpu::RenderPass<'e> {
    let attachment = color.map(|view| wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: color_load,
            store: wgpu::StoreOp::Store,
        },
    });
    let attachments = [attachment];
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: if color.is_some() { &attachments } else { &[] },
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: stencil,
            depth_ops: None,
            stencil_ops: Some(wgpu::Operations {
                load: stencil_load,
                store: wgpu::StoreOp::Store,
            }),
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// common.wgsl's classification constants, which no entry point of this shader reads.
    const CLASSIFICATION: &[&str] = &[
        "OPACITY_CORRECTION",
        "PREINTEGRATED",
        "PREINT_LENGTHS",
        "LABELS",
        "OVERLAY",
    ];

    #[test]
    fn the_occlusion_overrides_set_every_constant_of_the_shader() {
        let key = OcclusionOverrides {
            threshold: F32Bits::new(0.999),
        };
        crate::gpu::pipeline::check_overrides("occlusion.wgsl", CLASSIFICATION, &[key]);
    }
}
