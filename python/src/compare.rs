//! `volslice.compare`: every method against the CPU reference, as `volslice compare` runs it.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use volslice::measure::compare::{self as lineup, Config};
use volslice::measure::metrics;
use volslice::FrameSpec;

use crate::errors::{param, IntoPy};
use crate::render::{context, image_array, options, SceneArgs};
use crate::transfer::PyTransferFunction;
use crate::volume::PyVolume;

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Renders `volume` with the comparison's line-up (`volslice compare`: the CPU reference, the
/// ray caster, axis-aligned slicing with and without the two-slice blend, view-aligned
/// slicing; `methods` keeps those of the named methods) and measures each against the CPU f64
/// reference. Returns a dict:
///
/// - `rows`: one dict per method with the keys of `volslice compare --table x.json`'s
///   `methods` (`method`, `label`, `rmse_rgb`, `max_rgb`, `psnr_rgb`, `rmse_alpha`,
///   `max_alpha`, `psnr_alpha`, `ssim`, `median_ms`, `gpu_timed`, `gpu_memory_bytes`, `slices`,
///   `format`, `composite`, `format_label`, `classification`, `classification_reason`,
///   `early_termination`), plus `image` (its frame, `(H, W, 4)` float32) and `error_map`
///   (`(H, W)` float32: the largest absolute RGBA difference from the reference per pixel,
///   what the sheet's heat maps show);
/// - `reference`: the reference image; `sheet`: the contact sheet `volslice compare` writes,
///   as an `(H, W, 3)` uint8 sRGB array; `heat_scale`: its colour bar's decades
///   `(low_exponent, high_exponent)`;
/// - `adapter`, `mode`, `left_out` (`[{label, why}]`), `sample_distance`,
///   `reference_sample_distance`.
#[pyfunction]
#[pyo3(signature = (volume, size=(160, 160), camera=None, tf=None, *, methods=None, repeats=5, reference_sample_distance=None, backend=None, adapter=None, shading=false, mode=None, iso=None, clip=None, crop=None, background=(0.0, 0.0, 0.0), **options_kw))]
#[allow(clippy::too_many_arguments, reason = "the keywords of a Python call")]
pub fn compare<'py>(
    py: Python<'py>,
    volume: &PyVolume,
    size: (u32, u32),
    camera: Option<Bound<'py, PyAny>>,
    tf: Option<PyTransferFunction>,
    methods: Option<Vec<String>>,
    repeats: usize,
    reference_sample_distance: Option<f64>,
    backend: Option<&str>,
    adapter: Option<&str>,
    shading: bool,
    mode: Option<String>,
    iso: Option<Vec<f64>>,
    clip: Option<Vec<[f64; 4]>>,
    crop: Option<Bound<'py, PyAny>>,
    background: (f32, f32, f32),
    options_kw: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let args = SceneArgs {
        camera,
        tf,
        shading,
        mode,
        iso,
        clip,
        crop,
        ..SceneArgs::default()
    };
    let scene = args.scene(volume)?;
    let (all, sample_distance) = options(options_kw)?;
    let mut entries = lineup::default_entries(&all);
    if let Some(keep) = &methods {
        for m in keep {
            m.parse::<volslice::Method>().py()?;
        }
        entries.retain(|e| keep.iter().any(|m| m == e.config.method().name()));
        if entries.is_empty() {
            return Err(param("methods", "none of the line-up's methods is named"));
        }
    }
    let ctx = if entries
        .iter()
        .any(|e| e.config.method() != volslice::Method::Reference)
    {
        Some(context(py, backend, adapter)?)
    } else {
        None
    };
    let mut spec = FrameSpec::new(size.0, size.1);
    spec.sample_distance = sample_distance;
    let config = Config {
        spec,
        reference_sample_distance,
        repeats,
    };
    let cmp = py
        .detach(|| lineup::run(&scene, ctx.as_ref(), &entries, &config, &mut |_| {}))
        .py()?;
    py.check_signals()?;
    let rows = PyList::empty(py);
    for r in &cmp.rows {
        let m = &r.metrics;
        let d = PyDict::new(py);
        d.set_item("method", r.method.name())?;
        d.set_item("label", &r.label)?;
        d.set_item("rmse_rgb", m.rmse_color)?;
        d.set_item("max_rgb", m.max_abs_color)?;
        d.set_item("psnr_rgb", finite(m.psnr_color))?;
        d.set_item("rmse_alpha", m.rmse_alpha)?;
        d.set_item("max_alpha", m.max_abs_alpha)?;
        d.set_item("psnr_alpha", finite(m.psnr_alpha))?;
        d.set_item("ssim", m.ssim)?;
        d.set_item("median_ms", r.median_time.as_secs_f64() * 1e3)?;
        d.set_item("gpu_timed", r.gpu_timed)?;
        d.set_item("gpu_memory_bytes", r.gpu_memory_bytes)?;
        d.set_item("slices", r.slices)?;
        d.set_item("sample_distance", r.sample_distance)?;
        d.set_item(
            "format",
            r.format.map_or("f64", volslice::gpu::TargetFormat::name),
        )?;
        d.set_item(
            "composite",
            r.composite.map(volslice::gpu::CompositePath::name),
        )?;
        d.set_item("format_label", r.format_label())?;
        d.set_item("classification", r.classification.map(|c| c.chosen.name()))?;
        d.set_item(
            "classification_reason",
            r.classification.map(|c| c.reason()),
        )?;
        d.set_item("early_termination", r.termination)?;
        d.set_item("image", image_array(py, &r.image)?)?;
        let err = metrics::error_map(&r.image, &cmp.reference).py()?;
        let (w, h) = (r.image.width() as usize, r.image.height() as usize);
        d.set_item("error_map", PyArray1::from_vec(py, err).reshape([h, w])?)?;
        rows.append(d)?;
    }
    let out = PyDict::new(py);
    out.set_item("rows", rows)?;
    out.set_item("reference", image_array(py, &cmp.reference)?)?;
    let sheet = cmp.sheet([background.0, background.1, background.2]).py()?;
    let (sw, sh) = (sheet.width(), sheet.height());
    let mut rgb = Vec::with_capacity(sw as usize * sh as usize * 3);
    for y in 0..sh {
        for x in 0..sw {
            rgb.extend_from_slice(&sheet.get(x, y));
        }
    }
    out.set_item(
        "sheet",
        PyArray1::from_vec(py, rgb).reshape([sh as usize, sw as usize, 3])?,
    )?;
    let scale = cmp.heat_scale();
    out.set_item("heat_scale", (scale.low_exp, scale.high_exp))?;
    out.set_item("adapter", &cmp.adapter)?;
    out.set_item("mode", &cmp.mode)?;
    let left = PyList::empty(py);
    for (label, why) in &cmp.skipped {
        let d = PyDict::new(py);
        d.set_item("label", label)?;
        d.set_item("why", why)?;
        left.append(d)?;
    }
    out.set_item("left_out", left)?;
    out.set_item("sample_distance", cmp.sample_distance)?;
    out.set_item("reference_sample_distance", cmp.reference_sample_distance)?;
    Ok(out)
}
