//! The comparison demo's engine: render one scene with several methods, measure each against
//! the CPU reference, and lay the results out as a labelled contact sheet, a table, CSV and
//! JSON. `volslice compare` is a thin layer over this.

use std::time::Duration;

use crate::error::{Error, Result};
use crate::gpu::{CompositePath, GpuContext, TargetFormat};
use crate::image::Image;
use crate::measure::draw::{Canvas, LogScale};
use crate::measure::metrics::{self, Metrics};
use crate::methods::axis_aligned::{AxisAlignedOptions, Stack};
use crate::methods::{AllOptions, MethodConfig};
use crate::render::{FrameSpec, FrameStats, Method};
use crate::scene::classification::{ClassificationChoice, ClassificationDecision};
use crate::scene::Scene;

/// One column of the comparison: a method with its options.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Label printed on the sheet and in the table.
    pub label: String,
    /// The method and its options.
    pub config: MethodConfig,
    /// The entry's own sample distance (`None`: the comparison's), e.g. the step a target
    /// error chose for it (`volslice compare --target-error`).
    pub sample_distance: Option<f64>,
    /// The entry's own fixed classification (`None`: its options').
    pub classification: Option<crate::scene::preintegration::Classification>,
}

impl Entry {
    /// An entry at the comparison's sample distance.
    pub fn new(label: impl Into<String>, config: MethodConfig) -> Entry {
        Entry {
            label: label.into(),
            config,
            sample_distance: None,
            classification: None,
        }
    }
}

/// The demo's standard line-up from `base` (the options the command line set): the CPU
/// reference, the GPU ray caster, axis-aligned slicing with and without the two-slice blend,
/// and view-aligned slicing, each with the command line's options (by default the library's:
/// early termination and classification chosen for the step and the scene).
pub fn default_entries(base: &AllOptions) -> Vec<Entry> {
    // Forced pre-integration says so in the labels (auto says what it chose under the table).
    let pre = if base.raycast.classification == ClassificationChoice::PreIntegrated {
        ", pre-integrated"
    } else {
        ""
    };
    let e = |label: &str, config: MethodConfig| {
        Entry::new(
            if config.method() == Method::Reference {
                label.to_string()
            } else {
                format!("{label}{pre}")
            },
            config,
        )
    };
    let axis = |interpolation| {
        MethodConfig::AxisAligned(AxisAlignedOptions {
            interpolation,
            stack: Stack::Auto,
            ..base.axis_aligned
        })
    };
    vec![
        // The reference classifies as the command line says (by default `auto`, deciding as
        // the GPU methods do), so that each method's error is its departure from the exact
        // integral of the same classification.
        e(
            "reference (CPU f64)",
            MethodConfig::Reference(base.reference),
        ),
        e("raycast (GPU)", MethodConfig::Raycast(base.raycast)),
        e("axis, 2-slice blend", axis(true)),
        e("axis, no blend", axis(false)),
        e("view-aligned", MethodConfig::ViewAligned(base.view_aligned)),
    ]
}

/// How to run a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// Image size and the sample distance every method uses.
    pub spec: FrameSpec,
    /// Sample distance of the CPU reference that errors are measured against; `None` is the
    /// same as the methods', so errors show each method's departure from exact integration
    /// at that spacing.
    pub reference_sample_distance: Option<f64>,
    /// Timed frames per GPU method after one warm-up frame; the median is reported.
    pub repeats: usize,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            spec: FrameSpec::new(320, 320),
            reference_sample_distance: None,
            repeats: 5,
        }
    }
}

/// One method's result.
#[derive(Clone, Debug)]
pub struct Row {
    /// The entry's label.
    pub label: String,
    /// The method.
    pub method: Method,
    /// Error against the reference (all pixels).
    pub metrics: Metrics,
    /// Median frame time: GPU time from timestamp queries when `gpu_timed`, else wall time.
    pub median_time: Duration,
    /// True when `median_time` comes from GPU timestamps.
    pub gpu_timed: bool,
    /// GPU memory the renderer held after its frames.
    pub gpu_memory_bytes: u64,
    /// Slices drawn, for slicing methods.
    pub slices: Option<u32>,
    /// The framebuffer format the method resolved to (`None` for the CPU reference's f64).
    pub format: Option<TargetFormat>,
    /// How the slices were composited (`None` for the ray casters and the reference).
    pub composite: Option<CompositePath>,
    /// The classification the frame used and, where it was chosen (`auto`), why.
    pub classification: Option<ClassificationDecision>,
    /// The early-termination threshold it used (`None`: none).
    pub termination: Option<f32>,
    /// The sample distance it rendered at.
    pub sample_distance: f64,
    /// The frame, linear premultiplied RGBA.
    pub image: Image,
}

impl Row {
    /// What the frame resolved, in one line ([`FrameStats::resolved_summary`]).
    pub fn resolved(&self) -> String {
        FrameStats {
            classification: self.classification,
            termination: self.termination,
            ..FrameStats::default()
        }
        .resolved_summary()
    }

    /// The format as the table shows it ([`FrameStats::format_label`]): `rgba32float`,
    /// `rgba32float/shader`, `f64`.
    pub fn format_label(&self) -> String {
        FrameStats {
            format: self.format,
            composite: self.composite,
            ..FrameStats::default()
        }
        .format_label()
    }
}

/// The outcome of [`run`].
#[derive(Clone, Debug)]
pub struct Comparison {
    /// One row per entry, in order.
    pub rows: Vec<Row>,
    /// The reference image errors are measured against.
    pub reference: Image,
    /// The reference's sample distance.
    pub reference_sample_distance: f64,
    /// The methods' sample distance.
    pub sample_distance: f64,
    /// The GPU adapter, if one was used.
    pub adapter: Option<String>,
    /// The scene's rendering mode (`composite`, `mip 0.5`, ...).
    pub mode: String,
    /// The entries left out because their method does not draw the scene's mode: the label
    /// and why.
    pub skipped: Vec<(String, String)>,
}

/// Renders `scene` with each entry and measures it against the CPU reference. `progress` is
/// called with a line before each step.
pub fn run(
    scene: &Scene,
    ctx: Option<&GpuContext>,
    entries: &[Entry],
    config: &Config,
    progress: &mut dyn FnMut(&str),
) -> Result<Comparison> {
    if entries.is_empty() {
        return Err(Error::param("methods", "nothing to compare"));
    }
    if config.repeats == 0 {
        return Err(Error::param("repeats", "must be at least 1"));
    }
    let sample_distance = config.spec.sample_distance(scene)?;
    let ref_spec = FrameSpec {
        sample_distance: Some(config.reference_sample_distance.unwrap_or(sample_distance)),
        ..config.spec
    };
    let reference_sample_distance = ref_spec.sample_distance(scene)?;
    progress(&format!(
        "reference: CPU f64 at sample distance {reference_sample_distance:.4}"
    ));
    // The line-up's own reference configuration, else the post-classified default.
    let reference_config = entries
        .iter()
        .map(|e| e.config)
        .find(|c| c.method() == Method::Reference)
        .unwrap_or(MethodConfig::Reference(Default::default()));
    let mut reference_renderer = reference_config.renderer(None)?;
    let reference_frame = reference_renderer.render(scene, &ref_spec)?;

    let mut rows = Vec::with_capacity(entries.len());
    let mut skipped = Vec::new();
    for entry in entries {
        progress(&format!("{}: rendering", entry.label));
        let rendered = render_entry(
            scene,
            ctx,
            entry,
            config,
            &ref_spec,
            &reference_frame,
            &mut reference_renderer,
        );
        let (image, median_time, gpu_timed, mem, stats) = match rendered {
            Ok(r) => r,
            Err(Error::Unsupported(why)) => {
                progress(&format!("{}: left out: {why}", entry.label));
                skipped.push((entry.label.clone(), why));
                continue;
            }
            Err(e) => return Err(e),
        };
        let m = metrics::compare_all(&image, &reference_frame.image)?;
        let row_distance = match entry.config.method() {
            Method::Reference => reference_sample_distance,
            _ => entry.sample_distance.unwrap_or(sample_distance),
        };
        rows.push(Row {
            sample_distance: row_distance,
            label: entry.label.clone(),
            method: entry.config.method(),
            metrics: m,
            median_time,
            gpu_timed,
            gpu_memory_bytes: mem,
            slices: stats.slices,
            format: stats.format,
            composite: stats.composite,
            classification: stats.classification,
            termination: stats.termination,
            image,
        });
    }
    Ok(Comparison {
        rows,
        reference: reference_frame.image,
        reference_sample_distance,
        sample_distance,
        adapter: ctx.map(|c| c.describe()),
        mode: scene.mode().to_string(),
        skipped,
    })
}

/// What one entry's frames give: the last image, the median time, whether it was GPU-timed,
/// the GPU memory and the last frame's statistics.
type Rendered = (
    Image,
    std::time::Duration,
    bool,
    u64,
    crate::render::FrameStats,
);

/// Renders one entry (the reference's frame reused where its spec is the same).
fn render_entry(
    scene: &Scene,
    ctx: Option<&GpuContext>,
    entry: &Entry,
    config: &Config,
    ref_spec: &FrameSpec,
    reference_frame: &crate::render::Frame,
    reference_renderer: &mut Box<dyn crate::render::Renderer>,
) -> Result<Rendered> {
    Ok(if entry.config.method() == Method::Reference {
        let t = reference_frame.stats.timing.wall;
        if *ref_spec == config.spec {
            (
                reference_frame.image.clone(),
                t,
                false,
                0,
                reference_frame.stats,
            )
        } else {
            let f = reference_renderer.render(scene, &config.spec)?;
            (f.image, f.stats.timing.wall, false, 0, f.stats)
        }
    } else {
        let mut r = entry.config.renderer(ctx)?;
        let spec = FrameSpec {
            sample_distance: entry.sample_distance.or(config.spec.sample_distance),
            ..config.spec
        };
        let fixed;
        let scene = match entry.classification {
            Some(c) => {
                fixed = scene.clone().with_classification(
                    crate::scene::classification::ClassificationDecision::fixed(c),
                );
                &fixed
            }
            None => scene,
        };
        let warm = r.render(scene, &spec)?;
        let mut times = Vec::with_capacity(config.repeats);
        let mut last = warm;
        for _ in 0..config.repeats {
            last = r.render(scene, &spec)?;
            times.push(last.stats.timing.best());
        }
        times.sort();
        (
            last.image,
            times[times.len() / 2],
            last.stats.timing.gpu.is_some(),
            r.gpu_memory_bytes(),
            last.stats,
        )
    })
}

impl Comparison {
    /// The [`heat_scale`] of its rows, which every heat map of the sheet shares.
    pub fn heat_scale(&self) -> LogScale {
        heat_scale(self.rows.iter().map(|r| &r.metrics))
    }

    /// The contact sheet: renders side by side, each labelled (frame time, RMSE, format), an
    /// error heat map against the reference under each on the shared [`Comparison::heat_scale`],
    /// and its colour bar with decade labels.
    pub fn sheet(&self, background: [f32; 3]) -> Result<Canvas> {
        let (w, h) = (self.reference.width(), self.reference.height());
        let pad = 8u32;
        let label_h = 51u32;
        let cols = self.rows.len() as u32;
        let width = cols * (w + pad) + pad;
        let height = label_h + h + pad + h + 60;
        let mut c = Canvas::new(width, height, [24, 24, 28]);
        let scale = self.heat_scale();
        let white = [235, 235, 235];
        for (i, row) in self.rows.iter().enumerate() {
            let x = i64::from(pad + i as u32 * (w + pad));
            c.text(x, 4, &row.label, 1, white);
            let t = format!("{:.1} ms/frame", row.median_time.as_secs_f64() * 1e3);
            c.text(x, 15, &t, 1, [180, 180, 180]);
            let e = format!("rmse {:.2e}", row.metrics.rmse_color);
            c.text(x, 26, &e, 1, [180, 180, 180]);
            c.text(x, 37, &row.format_label(), 1, [180, 180, 180]);
            c.paste(&row.image, x, i64::from(label_h), background);
            let err = metrics::error_map(&row.image, &self.reference)?;
            c.paste_heat(&err, w, x, i64::from(label_h + h + pad), scale);
        }
        // Wide enough for a label per decade, and room for the end labels past its ends.
        let bar_w = (width / 3).max(200).min(width.saturating_sub(64)).max(40);
        c.colour_bar(
            i64::from(width.saturating_sub(bar_w) / 2),
            i64::from(label_h + 2 * h + pad + 20),
            bar_w,
            10,
            scale,
            "max |diff| RGBA vs reference (log scale)",
        );
        Ok(c)
    }

    /// A fixed-width table for the terminal.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<22} {:<18} {:>10} {:>10} {:>9} {:>10} {:>10} {:>8} {:>10} {:>7}\n",
            "method",
            "format",
            "rmse rgb",
            "max rgb",
            "psnr dB",
            "rmse a",
            "max a",
            "ssim",
            "ms/frame",
            "MiB"
        );
        for r in &self.rows {
            let m = &r.metrics;
            s += &format!(
                "{:<22} {:<18} {:>10.3e} {:>10.3e} {:>9.2} {:>10.3e} {:>10.3e} {:>8.5} {:>9.1}{} {:>7.1}\n",
                r.label,
                r.format_label(),
                m.rmse_color,
                m.max_abs_color,
                m.psnr_color,
                m.rmse_alpha,
                m.max_abs_alpha,
                m.ssim,
                r.median_time.as_secs_f64() * 1e3,
                if r.gpu_timed { "g" } else { "w" },
                r.gpu_memory_bytes as f64 / (1024.0 * 1024.0),
            );
        }
        s +=
            "ms/frame: g = GPU timestamp median, w = wall time. Errors vs the CPU f64 reference.\n\
             format: the framebuffer each method composited into (/shader: in the shader, no \
             hardware blending); f64: the CPU reference.\n";
        for r in &self.rows {
            let own = if r.method != Method::Reference && r.sample_distance != self.sample_distance
            {
                format!("; sample distance {:.4}", r.sample_distance)
            } else {
                String::new()
            };
            s += &format!("{}: {}{own}\n", r.label, r.resolved());
        }
        s += &format!("mode: {}\n", self.mode);
        for (label, why) in &self.skipped {
            s += &format!("{label}: left out: {why}\n");
        }
        s
    }

    /// CSV with one row per method.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "method,label,rmse_rgb,max_rgb,psnr_rgb,rmse_alpha,max_alpha,psnr_alpha,ssim,median_ms,gpu_timed,gpu_memory_bytes,slices,sample_distance,reference_sample_distance,format,composite,classification,early_termination,classification_reason\n",
        );
        for r in &self.rows {
            let m = &r.metrics;
            s += &format!(
                "{},\"{}\",{:e},{:e},{},{:e},{:e},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
                r.method.name(),
                r.label,
                m.rmse_color,
                m.max_abs_color,
                m.psnr_color,
                m.rmse_alpha,
                m.max_abs_alpha,
                m.psnr_alpha,
                m.ssim,
                r.median_time.as_secs_f64() * 1e3,
                r.gpu_timed,
                r.gpu_memory_bytes,
                r.slices.map(|s| s.to_string()).unwrap_or_default(),
                r.sample_distance,
                self.reference_sample_distance,
                format_name(r.format),
                r.composite.map(CompositePath::name).unwrap_or_default(),
                r.classification
                    .map(|d| d.chosen.name())
                    .unwrap_or_default(),
                r.termination.map(|t| t.to_string()).unwrap_or_default(),
                r.classification.map(|d| d.reason()).unwrap_or_default(),
            );
        }
        s
    }

    /// JSON with the same content as [`Comparison::to_csv`] plus the adapter and each row's
    /// `format_label` (the table's format column).
    pub fn to_json(&self) -> String {
        let finite = |x: f64| {
            if x.is_finite() {
                serde_json::json!(x)
            } else {
                serde_json::json!(null)
            }
        };
        let rows: Vec<_> = self
            .rows
            .iter()
            .map(|r| {
                let m = &r.metrics;
                serde_json::json!({
                    "method": r.method.name(),
                    "label": r.label,
                    "rmse_rgb": m.rmse_color,
                    "max_rgb": m.max_abs_color,
                    "psnr_rgb": finite(m.psnr_color),
                    "rmse_alpha": m.rmse_alpha,
                    "max_alpha": m.max_abs_alpha,
                    "psnr_alpha": finite(m.psnr_alpha),
                    "ssim": m.ssim,
                    "median_ms": r.median_time.as_secs_f64() * 1e3,
                    "gpu_timed": r.gpu_timed,
                    "gpu_memory_bytes": r.gpu_memory_bytes,
                    "slices": r.slices,
                    "sample_distance": r.sample_distance,
                    "format": format_name(r.format),
                    "composite": r.composite.map(CompositePath::name),
                    "format_label": r.format_label(),
                    "classification": r.classification.map(|d| d.chosen.name()),
                    "classification_reason": r.classification.map(|d| d.reason()),
                    "early_termination": r.termination,
                })
            })
            .collect();
        let skipped: Vec<_> = self
            .skipped
            .iter()
            .map(|(label, why)| serde_json::json!({"label": label, "why": why}))
            .collect();
        serde_json::to_string_pretty(&serde_json::json!({
            "adapter": self.adapter,
            "mode": self.mode,
            "left_out": skipped,
            "sample_distance": self.sample_distance,
            "reference_sample_distance": self.reference_sample_distance,
            "methods": rows,
        }))
        .unwrap_or_default()
    }
}

/// The name of a resolved format as the CSV and JSON give it: `rgba32float`, or `f64` for the
/// CPU reference.
fn format_name(f: Option<TargetFormat>) -> &'static str {
    f.map_or("f64", TargetFormat::name)
}

/// Decades of a comparison's heat maps: the four ending at the largest error of any of
/// `metrics` rounded up to a whole decade, with that top decade kept within 1e-3..=1e0 (so
/// float noise alone is not blown up, and RGBA errors, at most 1 outside NaN, fill the scale).
/// A largest error of 0.03 gives 1e-5..1e-1; every map shares the scale.
pub fn heat_scale<'a>(metrics: impl IntoIterator<Item = &'a Metrics>) -> LogScale {
    let max = metrics
        .into_iter()
        .map(|m| {
            let m = m.max_abs_color.max(m.max_abs_alpha);
            // A NaN in a metric means a NaN pixel: the map shows those at the top anyway.
            if m.is_nan() {
                0.0
            } else {
                m
            }
        })
        .fold(1e-3, f64::max);
    let s = LogScale::decades_up_to(max.min(1.0), 4);
    debug_assert!((-3..=0).contains(&s.high_exp));
    s
}
