//! Pre-integration against post-classification on scenes with narrow features (the ladder),
//! the table's build time, and the transfer functions those scenes use.

use super::experiments::timed_frames;
use super::*;

/// One point of [`classification_ladder`]: a method at a spacing with one classification.
#[derive(Clone, Debug)]
pub struct LadderPoint {
    /// The method.
    pub method: Method,
    /// The classification.
    pub classification: Classification,
    /// Sample or slice distance in voxels.
    pub spacing_vox: f64,
    /// RMSE of premultiplied RGB against the fine post-classified reference.
    pub rmse: f64,
    /// Median frame time at the timing size.
    pub time: Duration,
    /// Whether the time came from GPU timestamps.
    pub gpu_timed: bool,
}

/// Accuracy against spacing for both classifications: each of `methods` (at its defaults,
/// with `format`) post-classified and pre-integrated at every spacing of `spacings_vox`,
/// its RMSE against the post-classified f64 reference at `fine_vox` voxels (the ground truth)
/// at `error_size`, and its median frame time at `time_spec`'s size. The pre-integration
/// table's build is not in the timed frames (it happens once per transfer function and
/// length; [`table_build_times`] measures it).
#[expect(
    clippy::too_many_arguments,
    reason = "one measurement's full description"
)]
pub fn classification_ladder(
    ctx: &GpuContext,
    scene: &Scene,
    methods: &[Method],
    spacings_vox: &[f64],
    fine_vox: f64,
    error_size: (u32, u32),
    time_spec: &FrameSpec,
    format: TargetFormat,
    repeats: usize,
) -> Result<Vec<LadderPoint>> {
    let voxel = scene.volume().min_spacing();
    let (ew, eh) = error_size;
    let fine = ReferenceRenderer::new().render_image(
        scene,
        &FrameSpec::new(ew, eh).with_sample_distance(fine_vox * voxel),
    )?;
    let mut out = Vec::new();
    for &method in methods {
        for classification in [
            Classification::PostClassified,
            Classification::PreIntegrated,
        ] {
            let mut r = MethodConfig::default_for(method)
                .with_format(format)
                .with_classification(classification)
                .renderer(Some(ctx))?;
            for &s in spacings_vox {
                let h = s * voxel;
                let img = r
                    .render(scene, &FrameSpec::new(ew, eh).with_sample_distance(h))?
                    .image;
                let rmse = metrics::compare_all(&img, &fine)?.rmse_color;
                let spec = FrameSpec {
                    sample_distance: Some(h),
                    ..*time_spec
                };
                r.render(scene, &spec)?;
                let (time, gpu_timed, _) = timed_frames(r.as_mut(), scene, &spec, repeats)?;
                out.push(LadderPoint {
                    method,
                    classification,
                    spacing_vox: s,
                    rmse,
                    time,
                    gpu_timed,
                });
            }
        }
    }
    Ok(out)
}

/// A post-classified spacing and RMSE, and the largest pre-integrated spacing (with its RMSE)
/// whose RMSE is no higher, if any.
pub type EqualError = (f64, f64, Option<(f64, f64)>);

/// For each post-classified point of `method` in `ladder`, the largest pre-integrated spacing
/// whose RMSE is no higher: `(post spacing, post RMSE, pre spacing, pre RMSE)`, `None` in the
/// last two where no pre-integrated spacing reaches it.
pub fn spacing_at_equal_error(ladder: &[LadderPoint], method: Method) -> Vec<EqualError> {
    let of = |c: Classification| {
        ladder
            .iter()
            .filter(move |p| p.method == method && p.classification == c)
    };
    of(Classification::PostClassified)
        .map(|post| {
            let best = of(Classification::PreIntegrated)
                .filter(|pre| pre.rmse <= post.rmse)
                .max_by(|a, b| a.spacing_vox.total_cmp(&b.spacing_vox))
                .map(|pre| (pre.spacing_vox, pre.rmse));
            (post.spacing_vox, post.rmse, best)
        })
        .collect()
}

/// Median build time of the pre-integration table of `tf` over `value_range` (opacity unit
/// distance `d0`) for each `(entries, lengths)`, over `runs` builds (CPU, all cores).
pub fn table_build_times(
    tf: &TransferFunction,
    value_range: (f64, f64),
    d0: f64,
    sizes: &[(usize, usize)],
    runs: usize,
) -> Result<Vec<(usize, usize, Duration)>> {
    let mut out = Vec::new();
    for &(n, levels) in sizes {
        let lengths = if levels <= 1 {
            vec![d0]
        } else {
            (0..levels).map(|m| d0 * (1.0 + 0.02 * m as f64)).collect()
        };
        let mut times = Vec::new();
        for _ in 0..runs.max(1) {
            let t = PreintegrationTable::build(tf, value_range, d0, n, &lengths)?;
            times.push(t.build_time());
        }
        out.push((n, levels, median(times)));
    }
    Ok(out)
}

/// The CT phantom's transfer function with bone only (air, fat, soft tissue and lungs
/// transparent): the sparse scene of the empty-space-skipping benchmark.
pub fn bone_only() -> Result<TransferFunction> {
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    TransferFunction::new(
        vec![
            p(-1000.0, [0.0; 3], 0.0),
            p(250.0, [1.0, 0.95, 0.85], 0.0),
            p(400.0, [1.0, 0.95, 0.85], 0.6),
            p(1000.0, [1.0, 1.0, 0.95], 0.97),
            p(2000.0, [1.0, 1.0, 1.0], 0.99),
        ],
        Some(1.0),
    )
}

/// A narrow opaque band for CT data: transparent except within 50 HU of 300 HU (the bone
/// surface), opacity 0.9 per voxel at its peak; an iso-surface-like function whose features
/// are far narrower than what the data changes over one voxel at an edge: the scene of the
/// pre-integration benchmark.
pub fn narrow_band() -> Result<TransferFunction> {
    band(300.0, 50.0, (-1000.0, 3000.0))
}

/// A narrow opaque band over any value range `(lo, hi)`: transparent except within `half` of
/// `center` (data units), rising linearly to opacity 0.9 per voxel at `center`, bone-white.
pub fn band(center: f64, half: f64, (lo, hi): (f64, f64)) -> Result<TransferFunction> {
    let p = |value: f64, color: [f64; 3], opacity: f64| ControlPoint {
        value,
        color,
        opacity,
    };
    let white = [1.0, 0.9, 0.8];
    let mut points = vec![
        p(center - half, white, 0.0),
        p(center, white, 0.9),
        p(center + half, white, 0.0),
    ];
    if lo < center - half {
        points.insert(0, p(lo, [0.0; 3], 0.0));
    }
    if hi > center + half {
        points.push(p(hi, [0.0; 3], 0.0));
    }
    TransferFunction::new(points, None)
}
