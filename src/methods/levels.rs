//! A frame drawn from several volumes of one box, each drawing its own part: the levels of a
//! multiscale store, each part of the view from the coarsest level its voxels may take
//! (`io::lod::plan_levels`). Any [`Renderer`] that draws parts ([`Scene::with_part`]: the
//! GPU methods, through bricks) renders each part from a clear image, and the images compose
//! front to back by "over" ([`crate::image::over`]), as the sort-last parts of a distributed
//! frame do.
//!
//! What the parts share is decided once for the frame: one sample distance (the request's, or
//! half the finest part's smallest spacing: what the finest level alone would take), so that
//! every part samples the one lattice and no sample is drawn twice or skipped at a face two
//! parts share; and one classification (for `auto`: from the sums over every part's points,
//! as a distributed frame decides). At a face between two levels the samples on either side
//! read their own level's voxels: the one seam a mixed frame has, as small as the coarser
//! level's error there.

use std::sync::Arc;

use web_time::Instant;

use crate::error::{Error, Result};
use crate::image::{over, Image};
use crate::render::{Frame, FrameSpec, FrameStats, FrameTiming, Method, Renderer};
use crate::scene::classification::{self, ClassificationDecision, StepModel, StepSums};
use crate::scene::mode::RenderMode;
use crate::scene::volume::{Volume, VoxelBox};
use crate::scene::Scene;

type DecisionKey = (crate::scene::transfer::TfVersion, u64, u64);

/// Renders a frame as parts of one box, each from its own volume, with another renderer
/// ([module docs](self)).
pub struct LevelsRenderer {
    inner: Box<dyn Renderer>,
    parts: Vec<(Arc<Volume>, VoxelBox)>,
    /// The last `auto` decision, with the transfer function's version, and the unit distance
    /// and step it was made for.
    decision: Option<(DecisionKey, ClassificationDecision)>,
}

impl LevelsRenderer {
    /// `parts`, front to back for the views they are drawn for: each a volume (of the
    /// frame's box, holding at least the part and the apron the method reads around it) and
    /// the box of its voxels it draws. Refused when there are none, or when the inner renderer
    /// is the CPU reference (which draws every part whole: it stays at full resolution, the
    /// truth a mixed frame is measured against).
    pub fn new(
        inner: Box<dyn Renderer>,
        parts: Vec<(Arc<Volume>, VoxelBox)>,
    ) -> Result<LevelsRenderer> {
        if parts.is_empty() {
            return Err(Error::param("parts", "a frame of levels needs a part"));
        }
        if inner.method() == Method::Reference {
            return Err(Error::param(
                "method",
                "the CPU reference draws volumes whole, not parts: render it from one level",
            ));
        }
        Ok(LevelsRenderer {
            inner,
            parts,
            decision: None,
        })
    }

    /// The parts, front to back.
    pub fn parts(&self) -> &[(Arc<Volume>, VoxelBox)] {
        &self.parts
    }

    /// The sample distance every part of a frame of `scene` takes: `spec`'s, or half the
    /// finest part's smallest spacing (checked as [`FrameSpec::sample_distance`] checks it).
    pub fn sample_distance(&self, scene: &Scene, spec: &FrameSpec) -> Result<f64> {
        let finest = self
            .parts
            .iter()
            .map(|(v, _)| v.min_spacing())
            .fold(f64::INFINITY, f64::min);
        let spec = FrameSpec {
            sample_distance: Some(spec.sample_distance.unwrap_or(0.5 * finest)),
            ..*spec
        };
        spec.sample_distance(scene)
    }

    /// The classification every part's `auto` takes at step `h`: the scene's decision where
    /// it has one, else one from the sums over every part's points.
    fn classification(&mut self, scene: &Scene, h: f64) -> ClassificationDecision {
        if let Some(d) = scene.classification() {
            return d;
        }
        let tf = scene.transfer_function();
        let unit = scene.opacity_unit_distance();
        let key = (tf.version(), unit.to_bits(), h.to_bits());
        if let Some((k, d)) = &self.decision {
            if *k == key {
                return *d;
            }
        }
        let start = Instant::now();
        let mut sums = StepSums::default();
        for (v, part) in &self.parts {
            sums += classification::step_sums(v, *part, tf, unit, h, StepModel::Along);
        }
        let estimate = sums.errors(scene.volume().extent(), start.elapsed().as_micros() as u64);
        let d = ClassificationDecision::estimated(estimate);
        self.decision = Some((key, d));
        d
    }
}

impl Renderer for LevelsRenderer {
    fn method(&self) -> Method {
        self.inner.method()
    }

    /// Renders every part of `scene` (its camera, light, transfer function and the rest; its
    /// own volume gives only the box) and composites them. Composite mode only (the other
    /// modes combine parts by other rules), without an overlay or a crop.
    fn render(&mut self, scene: &Scene, spec: &FrameSpec) -> Result<Frame> {
        if *scene.mode() != RenderMode::Composite {
            return Err(Error::param(
                "mode",
                format!(
                    "{}: a frame of several levels is composited, and this mode combines its \
                     parts otherwise; render it from one level",
                    scene.mode()
                ),
            ));
        }
        if scene.overlay().is_some() || scene.crop().is_some() || scene.volume().is_labels() {
            return Err(Error::param(
                "parts",
                "a frame of several levels draws a scalar volume without an overlay or a crop; \
                 render this one from one level",
            ));
        }
        let start = Instant::now();
        let h = self.sample_distance(scene, spec)?;
        let spec = spec.with_sample_distance(h);
        let decision = self.classification(scene, h);
        let mut image = Image::new(spec.width, spec.height);
        let mut stats = FrameStats::default();
        let mut gpu = Some(std::time::Duration::ZERO);
        let sum = |a: Option<u32>, b: Option<u32>| match (a, b) {
            (None, None) => None,
            (a, b) => Some(a.unwrap_or(0) + b.unwrap_or(0)),
        };
        for (i, (volume, part)) in self.parts.iter().enumerate() {
            let s = scene
                .clone()
                .with_part_of(volume.clone(), *part)?
                .with_classification(decision);
            let frame = self.inner.render(&s, &spec)?;
            for (a, b) in image.pixels_mut().iter_mut().zip(frame.image.pixels()) {
                *a = over(*a, *b);
            }
            let f = frame.stats;
            if i == 0 {
                stats = FrameStats {
                    timing: FrameTiming::default(),
                    ..f
                };
            } else {
                stats.geometry_cpu = match (stats.geometry_cpu, f.geometry_cpu) {
                    (None, None) => None,
                    (a, b) => Some(a.unwrap_or_default() + b.unwrap_or_default()),
                };
                stats.slices = sum(stats.slices, f.slices);
                stats.passes = sum(stats.passes, f.passes);
                stats.bricks = sum(stats.bricks, f.bricks);
                stats.fragments = match (stats.fragments, f.fragments) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
                stats.gpu_memory_bytes = stats.gpu_memory_bytes.max(f.gpu_memory_bytes);
            }
            gpu = gpu.zip(f.timing.gpu).map(|(a, b)| a + b);
        }
        stats.timing = FrameTiming {
            gpu,
            wall: start.elapsed(),
        };
        Ok(Frame { image, stats })
    }

    fn gpu_memory_bytes(&self) -> u64 {
        self.inner.gpu_memory_bytes()
    }

    fn set_fragment_counting(&mut self, on: bool) -> bool {
        self.inner.set_fragment_counting(on)
    }
}

/// `options` made to draw the parts a plan cut on bricks of `brick` voxels: where the user
/// named no brick size, the ray caster and view-aligned slicing draw each part as one brick
/// (`gpu::bricks::BrickLayout::part`: one pass over the part, where a grid of small bricks
/// costs a pass each); a brick size named must be the plan's (the parts' faces lie on its
/// bricks). Axis-aligned slicing draws a part through its `in_part` test, its stacks whole (a
/// brick size would split each stack into arrays), as a distributed frame sets it. Refused
/// where `options` name another brick size.
#[cfg(feature = "gpu")]
pub fn part_options(
    mut options: crate::methods::AllOptions,
    brick: u32,
) -> Result<crate::methods::AllOptions> {
    for given in [
        options.raycast.bricking.brick_size,
        options.view_aligned.bricking.brick_size,
    ]
    .into_iter()
    .flatten()
    {
        if given != brick {
            return Err(Error::param(
                "brick-size",
                format!("{given} voxels, where the parts lie on bricks of {brick}"),
            ));
        }
    }
    options.axis_aligned.bricking.brick_size = None;
    Ok(options)
}

/// The apron (voxels per axis) a part of a volume of `spacing` is read with, for frames at
/// `sample_distance` (`None`: the default, at most half of `spacing`'s smallest side) and
/// either classification: what `gpu::occupancy::brick_apron` asks for pre-integrated slabs up
/// to twice the step long (a slicer's first and last partial slabs included; post-classified
/// samples need less), and one voxel more, as a distributed frame reads.
#[cfg(feature = "gpu")]
pub fn part_apron(sample_distance: Option<f64>, spacing: [f64; 3]) -> [u32; 3] {
    let s = glam::DVec3::from_array(spacing);
    let h = sample_distance.unwrap_or(0.5 * s.min_element());
    let slabs = crate::scene::preintegration::Classification::PreIntegrated;
    crate::gpu::occupancy::brick_apron(slabs, 2.0 * h, s).map(|r| r + 1)
}
