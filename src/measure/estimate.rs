//! A frame's error without the reference (issue 38, item 1): Richardson-style, from the same
//! renderer at the sample distance `h` and at `h / 2` and `h / 4`.
//!
//! Every method converges to the emission-absorption integral as the step shrinks (once the
//! end pieces, termination and classification are right), with an error `e(h)` whose RMS
//! falls as `h^p`. Two models of how the error at `h / 2` relates to the one at `h`, pixel by
//! pixel, bracket what the methods do: a systematic error (smooth fields: the midpoint rule's
//! `C h^2`, the same sign at every step) makes `I(h) - I(h/2) = e(h) (1 - 2^-p)`, Richardson's
//! case; an aliasing error (a colour step such as a label boundary, which samples a halving
//! apart land on either side of) makes the errors at `h` and `h / 2` uncorrelated, and
//! `|I(h) - I(h/2)|^2 = e(h)^2 (1 + 4^-p)`. With `a = 2^-p` and `rho` the correlation of the
//! errors at successive steps, `d(h)^2 = e(h)^2 (1 + a^2 - 2 rho a)` covers both. `a` is
//! measured as `d(h/2) / d(h)` (the ratio of the RMS differences of the three frames) and `rho`
//! from the correlation `c` of the two difference images `I(h) - I(h/2)` and `I(h/2) - I(h/4)`,
//! which that model gives as `(rho - rho^2 a - a + rho a^2) / (1 + a^2 - 2 rho a)`: `c = 1`
//! for `rho = 1`, `c = -a / (1 + a^2)` for `rho = 0`. Then `e(h) = d(h) / sqrt(1 + a^2 - 2 rho a)`.
//! The order is clamped to `[MIN_ORDER, MAX_ORDER]` and taken as 2 (systematic) where the
//! differences are at the level of f32 rounding. The three frames share the first one's
//! classification (an `auto` choice may change with the step, which is no convergence). The
//! metric is the RMS over every channel of every pixel of premultiplied RGBA.
//!
//! How close the estimate comes to the true error (against the f64 reference at a step so
//! small that its own error is negligible) is measured by `examples/error_estimate.rs` over
//! phantoms, a real volume, views and transfer functions; see docs/RESULTS.md.

use crate::error::Result;
use crate::image::Image;
use crate::render::{Frame, FrameSpec, Renderer};
use crate::scene::Scene;

/// The smallest order the estimate assumes (a slower convergence would make the factor
/// `1 / (1 - 2^-p)` grow without bound).
pub const MIN_ORDER: f64 = 0.5;
/// The largest order the estimate assumes.
pub const MAX_ORDER: f64 = 3.0;
/// Differences below this RMS are f32 rounding, not discretisation: the order is not
/// measured from them.
pub const ROUNDING_RMS: f64 = 1e-6;

/// What [`estimate_error`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorEstimate {
    /// The correlation of the errors at successive steps the estimate used (1: systematic,
    /// Richardson's case; 0: aliasing).
    pub step_correlation: f64,
    /// The sample distance of the frame the estimate is for.
    pub sample_distance: f64,
    /// The estimated RMS error of that frame (premultiplied RGBA, every channel).
    pub rmse: f64,
    /// The convergence order used.
    pub order: f64,
    /// The RMS difference between the frames at `h` and `h / 2`, and at `h / 2` and `h / 4`.
    pub differences: (f64, f64),
    /// The wall times of the frames at `h / 2` and `h / 4` (the frame at `h` may be its
    /// renderer's first, which compiles pipelines).
    pub finer_times: (std::time::Duration, std::time::Duration),
}

/// The RMS over every channel of every pixel of `a - b` (equal sizes).
pub fn rms_difference(a: &Image, b: &Image) -> f64 {
    let n = a.pixels().len().max(1) * 4;
    let sum: f64 = a
        .pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..4).map(move |c| f64::from(p[c] - q[c]).powi(2)))
        .sum();
    (sum / n as f64).sqrt()
}

/// The uncentred correlation of the difference images `a - b` and `b - c` over every channel
/// of every pixel (0 where either is zero).
fn correlation(a: &Image, b: &Image, c: &Image) -> f64 {
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for ((p, q), r) in a.pixels().iter().zip(b.pixels()).zip(c.pixels()) {
        for k in 0..4 {
            let d1 = f64::from(p[k] - q[k]);
            let d2 = f64::from(q[k] - r[k]);
            ab += d1 * d2;
            aa += d1 * d1;
            bb += d2 * d2;
        }
    }
    if aa > 0.0 && bb > 0.0 {
        ab / (aa * bb).sqrt()
    } else {
        0.0
    }
}

/// The correlation `rho` in `[0, 1]` of the errors at successive steps that makes the
/// difference images correlate by `c` when the error falls by `a` per halving ([module
/// docs](self)): the root in `[0, 1]` of `a rho^2 - (1 + a^2 + 2 c a) rho + c (1 + a^2) + a`.
fn step_correlation(c: f64, a: f64) -> f64 {
    let b = 1.0 + a * a + 2.0 * c * a;
    let k = c * (1.0 + a * a) + a;
    let disc = (b * b - 4.0 * a * k).max(0.0);
    ((b - disc.sqrt()) / (2.0 * a)).clamp(0.0, 1.0)
}

/// Renders `scene` with `renderer` at `spec`'s sample distance `h` (the scene's default where
/// `spec` leaves it open) and at `h / 2` and `h / 4`, and estimates the error of the frame
/// at `h` ([module docs](self)). Returns that frame and the estimate.
pub fn estimate_error(
    renderer: &mut dyn Renderer,
    scene: &Scene,
    spec: &FrameSpec,
) -> Result<(Frame, ErrorEstimate)> {
    let h = spec.sample_distance(scene)?;
    let frame = renderer.render(scene, &spec.with_sample_distance(h))?;
    let fixed = finer_scene(scene, &frame);
    let half = renderer.render(&fixed, &spec.with_sample_distance(0.5 * h))?;
    let quarter = renderer.render(&fixed, &spec.with_sample_distance(0.25 * h))?;
    let estimate = estimate_from_frames(h, &frame, &half, &quarter);
    Ok((frame, estimate))
}

/// [`estimate_error`] with the frames rendered and read back through futures
/// ([`Offscreen::render_async`](crate::gpu::Offscreen::render_async)), for the web, where
/// nothing may block: the same frames and the same estimate.
#[cfg(feature = "gpu")]
pub async fn estimate_error_async<R: crate::gpu::GpuRenderer>(
    renderer: &mut crate::gpu::Offscreen<R>,
    scene: &Scene,
    spec: &FrameSpec,
) -> Result<(Frame, ErrorEstimate)> {
    let h = spec.sample_distance(scene)?;
    let frame = renderer
        .render_async(scene, &spec.with_sample_distance(h))
        .await?;
    let fixed = finer_scene(scene, &frame);
    let half = renderer
        .render_async(&fixed, &spec.with_sample_distance(0.5 * h))
        .await?;
    let quarter = renderer
        .render_async(&fixed, &spec.with_sample_distance(0.25 * h))
        .await?;
    let estimate = estimate_from_frames(h, &frame, &half, &quarter);
    Ok((frame, estimate))
}

/// The scene of the finer frames: `scene` with the classification the first frame took
/// (an `auto` choice may change with the step, which is no convergence).
fn finer_scene(scene: &Scene, first: &Frame) -> Scene {
    match first.stats.classification {
        Some(decision) => scene.clone().with_classification(decision),
        None => scene.clone(),
    }
}

/// The estimate of the error of `frame` (at step `h`) from it and the frames at `h / 2` and
/// `h / 4` ([module docs](self)).
fn estimate_from_frames(h: f64, frame: &Frame, half: &Frame, quarter: &Frame) -> ErrorEstimate {
    let finer_times = (half.stats.timing.wall, quarter.stats.timing.wall);
    let (frame, half, quarter) = (&frame.image, &half.image, &quarter.image);
    let d1 = rms_difference(frame, half);
    let d2 = rms_difference(half, quarter);
    let (order, rho) = if d1 > ROUNDING_RMS && d2 > ROUNDING_RMS {
        let order = (d1 / d2).log2().clamp(MIN_ORDER, MAX_ORDER);
        let c = correlation(frame, half, quarter);
        (order, step_correlation(c, 2f64.powf(-order)))
    } else {
        (2.0, 1.0)
    };
    let a = 2f64.powf(-order);
    let rmse = d1 / (1.0 + a * a - 2.0 * rho * a).max(1e-12).sqrt();
    ErrorEstimate {
        step_correlation: rho,
        sample_distance: h,
        rmse,
        order,
        differences: (d1, d2),
        finer_times,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::methods::reference::ReferenceRenderer;
    use crate::scene::phantom::Phantom;

    /// On the reference itself (second order on the smooth sphere), the estimate at 2 voxels
    /// is within 2x of the error against the reference at 1/16 voxel.
    /// The two limits of the correlation model.
    #[test]
    fn step_correlation_inverts_the_model() {
        for a in [0.25, 0.5, 0.7] {
            assert!((step_correlation(1.0, a) - 1.0).abs() < 1e-9);
            assert!(step_correlation(-a / (1.0 + a * a), a).abs() < 1e-9);
            let rho: f64 = 0.6;
            let c = (rho - rho * rho * a - a + rho * a * a) / (1.0 + a * a - 2.0 * rho * a);
            assert!((step_correlation(c, a) - rho).abs() < 1e-9, "{a}");
        }
    }

    #[test]
    fn the_estimate_tracks_the_reference_error() {
        let p = Phantom::Sphere;
        let scene = crate::Scene::new(p.volume(24).unwrap(), p.transfer_function());
        let spec = FrameSpec::new(24, 24).with_sample_distance(2.0);
        let mut r = ReferenceRenderer::new();
        let (frame, e) = estimate_error(&mut r, &scene, &spec).unwrap();
        let truth = r
            .render(
                &scene,
                &FrameSpec::new(24, 24).with_sample_distance(1.0 / 16.0),
            )
            .unwrap()
            .image;
        let true_rmse = rms_difference(&frame.image, &truth);
        let ratio = e.rmse / true_rmse;
        assert!(
            (0.5..=2.0).contains(&ratio),
            "estimate {} vs true {true_rmse} (order {})",
            e.rmse,
            e.order
        );
    }
}
