//! The sweep's extra experiments: proxy-geometry timing and what empty-space skipping and
//! early termination buy on a sparse scene.

use super::*;

/// CPU time of view-aligned proxy geometry for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProxyTiming {
    /// Slices built.
    pub slices: usize,
    /// Triangles written.
    pub triangles: usize,
    /// Median CPU time of cutting the box and writing the f32 triangle list (what the
    /// view-aligned slicer reports as `geometry_cpu`).
    pub median: Duration,
    /// Fastest run.
    pub min: Duration,
    /// Runs timed.
    pub runs: usize,
    /// True in a release build (debug host code is ~8x slower).
    pub release: bool,
}

/// Times [`ProxyGeometry::build`] + [`ProxyGeometry::write_triangles`] for `slices` planes
/// across `volume` seen through `cam` (the spacing is chosen to give that many), median of
/// `runs` after a few warm-up builds.
pub fn proxy_timing(
    volume: &Volume,
    cam: &CameraFrame,
    slices: u32,
    runs: usize,
) -> Result<ProxyTiming> {
    if slices == 0 || runs == 0 {
        return Err(Error::param(
            "slices",
            "need at least one slice and one run",
        ));
    }
    let f = cam.forward.normalize();
    let depth_range = crate::methods::proxy::box_depth(volume, f);
    // Planes sit at d_far - (k + 0.5) s: (slices - 0.5) s < range <= (slices + 0.5) s.
    let spacing = depth_range / f64::from(slices);
    let setup = SliceSetup::new(volume, cam, spacing);
    let px = 2.0 * cam.half_height / f64::from(cam.height);
    let grow = if cam.perspective {
        (0.0, 0.1 * px)
    } else {
        (0.1 * px, 0.0)
    };
    let mut g = ProxyGeometry::new();
    let mut out = Vec::new();
    let mut times = Vec::with_capacity(runs);
    for i in 0..runs + 5 {
        let t = Instant::now();
        g.build(&setup)?;
        g.write_triangles(grow, &mut out);
        let e = t.elapsed();
        if i >= 5 {
            times.push(e);
        }
    }
    let min = times.iter().copied().min().unwrap_or_default();
    Ok(ProxyTiming {
        slices: g.slices().len(),
        triangles: g.triangle_count(),
        median: median(times),
        min,
        runs,
        release: !cfg!(debug_assertions),
    })
}

/// The ray caster's optimisations on one scene: median frame time of each configuration and
/// the speedup of both together over neither.
#[derive(Clone, Debug)]
pub struct SkipSpeedup {
    /// Fraction of bricks (of the options' brick size, 8^3 by default) the transfer function
    /// leaves visible.
    pub visible_bricks: f64,
    /// `(configuration, median time, GPU timed)`: none, early termination, empty-space
    /// skipping, both; then skipping alone and both with leaps of one brick at a time
    /// (`max_skip_distance` 1, the skipping before the distance field) where the base options
    /// leap further.
    pub configs: Vec<(&'static str, Duration, bool)>,
    /// Per configuration (in the order of `configs`), the largest abs difference between its
    /// image and that of "none" (0 for skipping alone: it is exact).
    pub diffs: Vec<f32>,
    /// Time of "none" over time of "both".
    pub speedup: f64,
    /// Largest abs difference between the images of "both" and "none" (early termination's
    /// bounded error; skipping is exact).
    pub max_diff: f32,
    /// Per configuration, the fragments the slices ran (measured by the GPU's pipeline
    /// statistics; `None` for the ray caster, which runs one per pixel, and where the device
    /// cannot count).
    pub fragments: Vec<Option<u64>>,
    /// Per configuration, the median CPU time of the frame's geometry (slicers).
    pub geometry: Vec<Option<Duration>>,
    /// The method measured.
    pub method: Method,
    /// The format and spec used.
    pub spec: FrameSpec,
    /// The target format.
    pub format: TargetFormat,
}

/// Measures empty-space skipping and early termination of the GPU ray caster on `scene`
/// (median of `repeats` after one warm-up each), with the default options otherwise.
pub fn skipping_speedup(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    format: TargetFormat,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let base = RaycastOptions {
        format: format.into(),
        ..RaycastOptions::default()
    };
    skipping_speedup_with(ctx, scene, spec, base, repeats)
}

/// [`skipping_speedup`] from `base` options (target and volume format, brick size, jitter,
/// opacity correction), whose early termination and skipping it switches.
pub fn skipping_speedup_with(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    base: RaycastOptions,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let format = base.format.resolve(ctx);
    let t = Termination::At(DEFAULT_EARLY_TERMINATION);
    let off = Termination::Off;
    let far = base.max_skip_distance;
    let mut configs = vec![
        ("none", off, false, far),
        ("early termination", t, false, far),
        ("empty-space skipping", off, true, far),
        ("both", t, true, far),
    ];
    if far > 1 {
        configs.push(("skipping, 1-brick leaps", off, true, 1));
        configs.push(("both, 1-brick leaps", t, true, 1));
    }
    let mut out = Vec::new();
    let mut images = Vec::new();
    for (name, et, ess, leap) in configs {
        let mut rc = RaycastRenderer::new(
            ctx,
            RaycastOptions {
                early_termination: et,
                empty_space_skipping: ess,
                max_skip_distance: leap,
                ..base
            },
        )?;
        let first = rc.render(scene, spec)?;
        let (time, timed, _) = timed_frames(&mut rc, scene, spec, repeats)?;
        out.push((name, time, timed));
        images.push(first.image);
    }
    let volume_format = crate::gpu::VolumeFormat::resolve(base.volume_format, ctx, scene.volume());
    let visible_bricks = visible_fraction(scene, volume_format, base.brick_size)?;
    let diffs = diffs_to_first(&images);
    Ok(SkipSpeedup {
        visible_bricks,
        speedup: out[0].1.as_secs_f64() / out[3].1.as_secs_f64().max(1e-12),
        fragments: vec![None; out.len()],
        geometry: vec![None; out.len()],
        configs: out,
        max_diff: diffs[3],
        diffs,
        method: Method::Raycast,
        spec: *spec,
        format,
    })
}

/// `repeats` (at least one) timed frames of `r`: the median time, whether every frame was
/// GPU-timed, and the median geometry time (slicers).
pub(super) fn timed_frames(
    r: &mut dyn crate::Renderer,
    scene: &Scene,
    spec: &FrameSpec,
    repeats: usize,
) -> Result<(Duration, bool, Option<Duration>)> {
    let (mut times, mut geo) = (Vec::new(), Vec::new());
    let mut timed = true;
    for _ in 0..repeats.max(1) {
        let f = r.render(scene, spec)?;
        timed &= f.stats.timing.gpu.is_some();
        times.push(f.stats.timing.best());
        geo.extend(f.stats.geometry_cpu);
    }
    Ok((median(times), timed, (!geo.is_empty()).then(|| median(geo))))
}

/// The fraction of `brick`^3 bricks of `scene`'s volume (stored in `format`) that its
/// transfer function leaves visible.
fn visible_fraction(scene: &Scene, format: crate::gpu::VolumeFormat, brick: u32) -> Result<f64> {
    let grid = BrickGrid::new(scene.volume(), format, brick)?;
    let occ = grid.occupancy(scene.transfer_function(), scene.volume().value_range());
    Ok(occ.iter().filter(|&&o| o != 0).count() as f64 / occ.len().max(1) as f64)
}

/// The largest absolute difference of each image to the first.
fn diffs_to_first(images: &[crate::Image]) -> Vec<f32> {
    images
        .iter()
        .map(|img| {
            images[0]
                .pixels()
                .iter()
                .zip(img.pixels())
                .flat_map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).abs()))
                .fold(0.0, f32::max)
        })
        .collect()
}

/// Empty-space skipping and occlusion culling of a slicer (`config`, a slicing method's
/// options, whose skipping and early termination it switches) on `scene`: the slicing twin
/// of [`skipping_speedup`], with the fragments each configuration ran (counted by the GPU
/// in one extra frame, outside the timed ones) and its geometry time.
pub fn slicer_skipping(
    ctx: &GpuContext,
    scene: &Scene,
    spec: &FrameSpec,
    config: MethodConfig,
    repeats: usize,
) -> Result<SkipSpeedup> {
    let method = config.method();
    if !matches!(method, Method::AxisAligned | Method::ViewAligned) {
        return Err(Error::param(
            "method",
            format!("{} is not a slicer", method.name()),
        ));
    }
    let t = Termination::At(DEFAULT_EARLY_TERMINATION);
    let configs = [
        ("none", Termination::Off, false),
        ("early termination", t, false),
        ("empty-space skipping", Termination::Off, true),
        ("both", t, true),
    ];
    let (mut out, mut images, mut fragments, mut geometry) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut format = TargetFormat::Rgba32Float;
    for (name, et, ess) in configs {
        let mut r = config
            .with_early_termination(et)
            .with_empty_space_skipping(ess)
            .renderer(Some(ctx))?;
        let first = r.render(scene, spec)?;
        format = first.stats.format.unwrap_or(format);
        r.set_fragment_counting(true);
        fragments.push(r.render(scene, spec)?.stats.fragments);
        r.set_fragment_counting(false);
        let (time, timed, geo) = timed_frames(r.as_mut(), scene, spec, repeats)?;
        geometry.push(geo);
        out.push((name, time, timed));
        images.push(first.image);
    }
    let visible_bricks = visible_fraction(
        scene,
        crate::gpu::VolumeFormat::best(ctx, scene.volume()),
        crate::methods::skipping::DEFAULT_SLICER_BRICK,
    )?;
    let diffs = diffs_to_first(&images);
    Ok(SkipSpeedup {
        visible_bricks,
        speedup: out[0].1.as_secs_f64() / out[3].1.as_secs_f64().max(1e-12),
        configs: out,
        max_diff: diffs[3],
        diffs,
        fragments,
        geometry,
        method,
        spec: *spec,
        format,
    })
}
