//! The CPU reference renderer: an f64 ray integrator of the emission-absorption model, the
//! ground truth for every accuracy figure in volslice.
//!
//! For each pixel centre the camera ray ([`CameraFrame::ray`], starting on the near plane) is
//! clipped to the volume box by the slab method ([`ray_box`]) and to `t >= 0`, giving `[t0, t1]`.
//! That interval is cut into segments of length `h` starting at `t0`, the last one shortened
//! to end at `t1`. Each segment is classified at its midpoint (post-classification: trilinear
//! scalar via [`Volume::sample`], then [`TransferFunction::eval`], then
//! `sigma = optics::extinction(a, d0)`), optionally shaded by the headlight
//! ([`Light::shade`] with [`Volume::gradient`]), given the opacity of its actual length
//! (`optics::segment_opacity`, exact exponential attenuation) and composited front to back
//! ([`FrontToBack`]). A box of constant extinction therefore comes out as exactly
//! `1 - (1 - a)^(L / d0)`; a varying field converges as `O(h^2)` (midpoint rule).
//!
//! The GPU ray caster follows the same convention in f32, so the two differ only by precision,
//! texture filtering and the transfer-function table.
//!
//! ```
//! # fn main() -> volslice::Result<()> {
//! use volslice::{scene::phantom::Phantom, methods::reference::ReferenceRenderer, FrameSpec, Renderer, Scene};
//! let p = Phantom::Sphere;
//! let scene = Scene::new(p.volume(16)?, p.transfer_function());
//! let frame = ReferenceRenderer::new().render(&scene, &FrameSpec::new(8, 8))?;
//! assert!(frame.image.is_finite());
//! # Ok(()) }
//! ```

mod projection;

use web_time::Instant;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::image::Image;
use crate::render::FrameTiming;
use crate::render::{Frame, FrameSpec, FrameStats, Method, Renderer};
use crate::scene::camera::{CameraFrame, Ray};
use crate::scene::classification::{
    ClassificationCache, ClassificationChoice, ClassificationDecision, StepModel,
};
use crate::scene::mode::RenderMode;
use crate::scene::optics::{self, FrontToBack, Light};
use crate::scene::preintegration::{self, Classification};
use crate::scene::transfer::TransferFunction;
use crate::scene::volume::Volume;
use crate::scene::Scene;

/// The most pixels one reference frame may have (8192 x 8192): larger requests are refused
/// before the image is allocated.
pub const MAX_PIXELS: u64 = 1 << 26;

/// Options of the reference integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceOptions {
    /// Stop a ray once its accumulated opacity reaches this value (in `(0, 1]`). `None` (the
    /// default) integrates every ray to its exit, so the reference carries no termination error.
    pub early_termination: Option<f64>,
    /// How samples are classified. Pre-integrated: the slabs between consecutive samples
    /// (`t0 + (k + 1/2) h`, the post-classified midpoints) integrated exactly for a scalar
    /// linear between them ([`preintegration::slab`], f64, no table), the pieces before the
    /// first sample and after the last at their midpoint with their exact length; shaded with
    /// the gradient at each slab's midpoint. `Auto` decides per scene as the GPU methods do
    /// ([`crate::scene::classification`]); the default is post-classified, the ground truth's
    /// midpoint rule.
    pub classification: ClassificationChoice,
}

impl Default for ReferenceOptions {
    /// No early termination, post-classified: the exact integral the GPU methods are
    /// measured against.
    fn default() -> ReferenceOptions {
        ReferenceOptions {
            early_termination: None,
            classification: ClassificationChoice::PostClassified,
        }
    }
}

/// The CPU reference renderer ([`Method::Reference`]); see the [module docs](self).
#[derive(Clone, Debug, Default)]
pub struct ReferenceRenderer {
    options: ReferenceOptions,
}

impl ReferenceRenderer {
    /// A reference renderer with default options (no early termination).
    pub fn new() -> ReferenceRenderer {
        ReferenceRenderer::default()
    }

    /// A reference renderer with options; fails on an early-termination threshold outside
    /// `(0, 1]`.
    pub fn with_options(options: ReferenceOptions) -> Result<ReferenceRenderer> {
        if let Some(t) = options.early_termination {
            if !(t > 0.0 && t <= 1.0) {
                return Err(Error::param(
                    "early-termination",
                    format!("{t} is outside (0, 1]"),
                ));
            }
        }
        Ok(ReferenceRenderer { options })
    }

    /// The options.
    pub fn options(&self) -> ReferenceOptions {
        self.options
    }

    /// Renders into an image without timing, for callers that want only the pixels.
    pub fn render_image(&self, scene: &Scene, spec: &FrameSpec) -> Result<Image> {
        self.render_classified(scene, spec).map(|(image, _)| image)
    }

    /// The classification of a frame of `scene` at sample distance `h`: the options', or for
    /// `Auto` the scene's decision or the estimate's ([`crate::scene::classification`]).
    fn classification(&self, scene: &Scene, h: f64) -> ClassificationDecision {
        // The other modes project the field; only compositing classifies segments. Label
        // maps are post-classified (crate::scene::labels).
        if *scene.mode() != RenderMode::Composite
            || scene.volume().is_labels()
            || scene.overlay().is_some()
        {
            return ClassificationDecision::fixed(Classification::PostClassified);
        }
        ClassificationCache::default().resolve(
            self.options.classification,
            scene,
            h,
            StepModel::Along,
        )
    }

    /// The image and the classification it was integrated with.
    fn render_classified(
        &self,
        scene: &Scene,
        spec: &FrameSpec,
    ) -> Result<(Image, ClassificationDecision)> {
        let h = spec.sample_distance(scene)?;
        let pixels = u64::from(spec.width) * u64::from(spec.height);
        if pixels > MAX_PIXELS {
            return Err(Error::param(
                "size",
                format!(
                    "{}x{} is {pixels} pixels; the reference renders at most {MAX_PIXELS}",
                    spec.width, spec.height
                ),
            ));
        }
        crate::scene::labels::check_scene(scene, self.options.classification)?;
        let cam = scene.camera_frame(spec.width, spec.height)?;
        let decision = self.classification(scene, h);
        let integrator = RayIntegrator::new(scene, h, self.options, decision.chosen);
        let mut image = Image::new(spec.width, spec.height);
        let w = spec.width as usize;
        image
            .pixels_mut()
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| {
                for (x, px) in row.iter_mut().enumerate() {
                    let ray = cam.ray(x as f64 + 0.5, y as f64 + 0.5);
                    let (c, a) = integrator.integrate(&ray);
                    *px = [c[0] as f32, c[1] as f32, c[2] as f32, a as f32];
                }
            });
        Ok((image, decision))
    }
}

impl Renderer for ReferenceRenderer {
    fn method(&self) -> Method {
        Method::Reference
    }

    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        let start = Instant::now();
        let (image, decision) = self.render_classified(scene, spec)?;
        Ok(Frame {
            image,
            stats: FrameStats {
                timing: FrameTiming {
                    gpu: None,
                    wall: start.elapsed(),
                },
                gpu_memory_bytes: 0,
                classification: Some(decision),
                ..FrameStats::default()
            },
        })
    }
}

/// Integrates one ray through the scene with sample distance `h` and default options:
/// premultiplied colour and opacity. `h` must be finite and positive (otherwise the ray is
/// returned transparent).
pub fn integrate_ray(scene: &Scene, ray: &Ray, h: f64) -> ([f64; 3], f64) {
    RayIntegrator::new(
        scene,
        h,
        ReferenceOptions::default(),
        Classification::PostClassified,
    )
    .integrate(ray)
}

/// Entry and exit distances `(t_enter, t_exit)` of the line `ray.origin + t ray.dir` through the
/// axis-aligned box `[bmin, bmax]` (slab method), or `None` when it misses or only touches an
/// edge or corner (`t_exit <= t_enter`). `t` may be negative (the box is behind the origin).
/// Axis-parallel directions are handled explicitly: inside a slab (boundary included) the
/// line never leaves it, outside it never enters.
pub fn ray_box(ray: &Ray, bmin: DVec3, bmax: DVec3) -> Option<(f64, f64)> {
    let mut t_enter = f64::NEG_INFINITY;
    let mut t_exit = f64::INFINITY;
    for a in 0..3 {
        let (o, d) = (ray.origin[a], ray.dir[a]);
        if d == 0.0 {
            if o < bmin[a] || o > bmax[a] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((bmin[a] - o) / d, (bmax[a] - o) / d);
        t_enter = t_enter.max(ta.min(tb));
        t_exit = t_exit.min(ta.max(tb));
    }
    (t_exit > t_enter).then_some((t_enter, t_exit))
}

/// Everything a ray needs, resolved once per frame so the sample loop allocates nothing.
struct RayIntegrator<'a> {
    volume: &'a Volume,
    tf: &'a TransferFunction,
    d0: f64,
    h: f64,
    bmin: DVec3,
    bmax: DVec3,
    light: Option<Light>,
    /// Gradient length (data units per world unit) below which a sample is unshaded; keep in
    /// sync with `gpu::SceneUniforms::new`, which passes the same threshold normalised.
    grad_scale: f64,
    stop_at: f64,
    preintegrated: bool,
    mode: &'a RenderMode,
    /// The clipping planes in the box frame.
    clip: Vec<crate::scene::clip::ClipPlane>,
    /// The overlay and the map from the box frame into its own ([`Scene::overlay_from_box`]).
    overlay: Option<(&'a crate::scene::overlay::Overlay, glam::DMat4)>,
}

impl<'a> RayIntegrator<'a> {
    fn new(
        scene: &'a Scene,
        h: f64,
        options: ReferenceOptions,
        classification: Classification,
    ) -> RayIntegrator<'a> {
        let volume = scene.volume();
        let (lo, hi) = volume.value_range();
        RayIntegrator {
            volume,
            tf: scene.transfer_function(),
            d0: scene.opacity_unit_distance(),
            h,
            bmin: volume.box_min(),
            bmax: volume.box_max(),
            light: scene.shading(),
            grad_scale: if hi > lo {
                optics::MIN_GRADIENT * (hi - lo) / volume.min_spacing()
            } else {
                0.0
            },
            // Opacity never exceeds 1, so a threshold above 1 never stops a ray.
            stop_at: options.early_termination.unwrap_or(2.0),
            preintegrated: classification.is_preintegrated(),
            mode: scene.mode(),
            clip: scene.clip_planes_in_box_frame(),
            overlay: scene.overlay().zip(scene.overlay_from_box()),
        }
    }

    fn integrate(&self, ray: &Ray) -> ([f64; 3], f64) {
        let mut acc = FrontToBack::default();
        let h = self.h;
        if !(h.is_finite() && h > 0.0) {
            return (acc.color, acc.alpha);
        }
        let Some((enter, t1)) = ray_box(ray, self.bmin, self.bmax) else {
            return (acc.color, acc.alpha);
        };
        // The clipping planes cut the interval before any sample is placed: the piece from
        // the cut to the first sample is classified with its own length.
        let (t0, t1) = crate::scene::clip::cut_interval(&self.clip, ray, (enter.max(0.0), t1));
        if t1 <= t0 {
            return (acc.color, acc.alpha);
        }
        if *self.mode != RenderMode::Composite {
            let field = projection::LineField {
                volume: self.volume,
                ray,
            };
            return projection::project(
                self.mode,
                &field,
                self.tf,
                &projection::Lighting {
                    light: self.light,
                    gradient: &|p| self.gradient(p),
                    grad_scale: self.grad_scale,
                },
                t0,
                t1,
            );
        }
        if self.preintegrated {
            self.integrate_slabs(ray, t0, t1, &mut acc);
            return (acc.color, acc.alpha);
        }
        // Segment k is [t0 + k h, min(t0 + (k + 1) h, t1)]; computed from k, not accumulated,
        // so long rays do not drift.
        let segments = ((t1 - t0) / h).ceil().max(1.0) as u64;
        for k in 0..segments {
            let a_start = t0 + k as f64 * h;
            let a_end = (t0 + (k + 1) as f64 * h).min(t1);
            if a_end <= a_start {
                break;
            }
            if self.add_segment(ray, a_start, a_end, &mut acc) {
                break;
            }
        }
        (acc.color, acc.alpha)
    }

    /// The gradient shading sees at `p`: the data's, capped at the clipping planes
    /// ([`crate::scene::clip::capped_gradient`]).
    fn gradient(&self, p: glam::DVec3) -> glam::DVec3 {
        crate::scene::clip::capped_gradient(
            &self.clip,
            self.volume.gradient(p),
            p,
            self.volume.min_spacing(),
            self.grad_scale,
        )
    }

    /// The post-classified segment `[a, b]` of `ray`: classified at its midpoint, with the
    /// opacity of its length. Returns true when the ray may stop.
    fn add_segment(&self, ray: &Ray, a: f64, b: f64, acc: &mut FrontToBack) -> bool {
        let p = ray.origin + ray.dir * (0.5 * (a + b));
        let (mut c, a_tf) = self.tf.eval(self.volume.sample(p));
        let over = self
            .overlay
            .and_then(|(o, m)| o.classify(m.transform_point3(p)));
        if a_tf <= 0.0 && over.is_none() {
            return false;
        }
        if let (Some(light), true) = (&self.light, a_tf > 0.0) {
            // The ray direction is the unit vector from the eye, so -dir points toward the
            // eye under both projections (perspective rays pass through the eye).
            c = light.shade(c, self.gradient(p), -ray.dir, self.grad_scale);
        }
        let mut medium = (c, optics::extinction(a_tf, self.d0));
        if let Some(o) = over {
            // One medium with the image's (crate::scene::overlay); the overlay unshaded.
            medium = crate::scene::overlay::mix_media(medium, o);
        }
        let alpha = optics::segment_opacity(medium.1, b - a);
        acc.add(medium.0, alpha);
        acc.alpha >= self.stop_at
    }

    /// Pre-integrated classification of `[t0, t1]`: samples at `t0 + (k + 1/2) h` inside it,
    /// exact slabs between consecutive samples, post-classified pieces before the first and
    /// after the last.
    fn integrate_slabs(&self, ray: &Ray, t0: f64, t1: f64, acc: &mut FrontToBack) {
        let h = self.h;
        let len = t1 - t0;
        if len < 0.5 * h {
            self.add_segment(ray, t0, t1, acc);
            return;
        }
        let samples = (len / h - 0.5).floor() as u64 + 1;
        let at = |k: u64| t0 + (k as f64 + 0.5) * h;
        if self.add_segment(ray, t0, at(0), acc) {
            return;
        }
        let mut front = self.volume.sample(ray.origin + ray.dir * at(0));
        for k in 0..samples - 1 {
            let (ta, tb) = (at(k), at(k + 1));
            let back = self.volume.sample(ray.origin + ray.dir * tb);
            let (c, alpha) = preintegration::slab(self.tf, self.d0, front, back, h, 1);
            front = back;
            if alpha.is_nan() || alpha <= 0.0 {
                continue;
            }
            let mut colour = c.map(|ci| ci / alpha);
            if let Some(light) = &self.light {
                let p = ray.origin + ray.dir * (0.5 * (ta + tb));
                colour = light.shade(colour, self.gradient(p), -ray.dir, self.grad_scale);
            }
            acc.add(colour, alpha);
            if acc.alpha >= self.stop_at {
                return;
            }
        }
        let last = at(samples - 1);
        if t1 > last {
            self.add_segment(ray, last, t1, acc);
        }
    }
}

/// Convenience for tests and tools: the reference image of `scene` for `spec` with default
/// options.
pub fn render_reference(scene: &Scene, spec: &FrameSpec) -> Result<Image> {
    ReferenceRenderer::new().render_image(scene, spec)
}

/// The ray through the centre of pixel `(x, y)` of a camera frame, for per-ray tests.
pub fn pixel_ray(cam: &CameraFrame, x: u32, y: u32) -> Ray {
    cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5)
}
