//! `volslice.TransferFunction` and the presets.

use std::path::PathBuf;

use pyo3::prelude::*;
use volslice::scene::transfer::presets;
use volslice::{ControlPoint, TransferFunction};

use crate::errors::{param, IntoPy};
use crate::volume::PyVolume;

/// A piecewise-linear transfer function in data units: scalar value to linear RGB and opacity.
///
/// `TransferFunction(points, opacity_unit_distance=None)`: `points` is a sequence of
/// `(value, r, g, b, opacity)` rows sorted by value (an `N x 5` array works), colour and opacity
/// in `[0, 1]`; two points at one value make a step. A point's opacity is the opacity of a
/// segment `opacity_unit_distance` long (world units; `None`: the volume's smallest spacing),
/// other sample distances are corrected from it. The JSON form is `volslice render --tf`'s.
#[pyclass(module = "volslice", name = "TransferFunction", frozen)]
#[derive(Clone)]
pub struct PyTransferFunction {
    pub inner: TransferFunction,
}

#[pymethods]
impl PyTransferFunction {
    #[new]
    #[pyo3(signature = (points, opacity_unit_distance=None))]
    fn py_new(points: Vec<Vec<f64>>, opacity_unit_distance: Option<f64>) -> PyResult<Self> {
        let mut cps = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            let &[value, r, g, b, opacity] = p.as_slice() else {
                return Err(param(
                    "points",
                    format!(
                        "point {i} has {} numbers; each is (value, r, g, b, opacity)",
                        p.len()
                    ),
                ));
            };
            cps.push(ControlPoint {
                value,
                color: [r, g, b],
                opacity,
            });
        }
        Ok(PyTransferFunction {
            inner: TransferFunction::new(cps, opacity_unit_distance).py()?,
        })
    }

    /// The control points as `(value, r, g, b, opacity)` tuples.
    #[getter]
    fn points(&self) -> Vec<(f64, f64, f64, f64, f64)> {
        self.inner
            .points()
            .iter()
            .map(|p| (p.value, p.color[0], p.color[1], p.color[2], p.opacity))
            .collect()
    }

    /// The length the opacities are given for (`None`: the volume's smallest spacing).
    #[getter]
    fn opacity_unit_distance(&self) -> Option<f64> {
        self.inner.opacity_unit_distance()
    }

    /// `(r, g, b, opacity)` at `value` (data units).
    fn __call__(&self, value: f64) -> (f64, f64, f64, f64) {
        let ([r, g, b], a) = self.inner.eval(value);
        (r, g, b, a)
    }

    /// The JSON form (`volslice render --tf`).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Parses the JSON form `{"points": [[value, r, g, b, a], ...], "opacity_unit_distance": D}`.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(PyTransferFunction {
            inner: TransferFunction::from_json(text).py()?,
        })
    }

    /// Reads the JSON form from a file (`volslice render --tf FILE`).
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        Ok(PyTransferFunction {
            inner: TransferFunction::from_json_file(path).py()?,
        })
    }

    /// A grey ramp from transparent at `lo` to `max_opacity` at `hi`.
    #[staticmethod]
    #[pyo3(signature = (lo, hi, max_opacity=1.0))]
    fn ramp(lo: f64, hi: f64, max_opacity: f64) -> PyResult<Self> {
        Ok(PyTransferFunction {
            inner: TransferFunction::ramp(lo, hi, max_opacity).py()?,
        })
    }

    /// The CT preset, in Hounsfield units.
    #[staticmethod]
    fn ct() -> Self {
        PyTransferFunction {
            inner: presets::ct(),
        }
    }

    /// The MRI preset over `[lo, hi]`.
    #[staticmethod]
    fn mri(lo: f64, hi: f64) -> Self {
        PyTransferFunction {
            inner: presets::mri(lo, hi),
        }
    }

    /// The preset that suits `volume`'s values (`presets::for_volume`): CT for Hounsfield
    /// units, else MRI between the 1st and 99.5th percentile. (`volume.default_transfer_function`
    /// is what a render without `tf` uses: this, a phantom's own, or a label map's table.)
    #[staticmethod]
    fn for_volume(volume: &PyVolume) -> Self {
        PyTransferFunction {
            inner: presets::for_volume(&volume.inner),
        }
    }

    /// A preset by name: `"ct"`, or `"mri"` over `[lo, hi]`.
    #[staticmethod]
    #[pyo3(signature = (name, lo=0.0, hi=1.0))]
    fn preset(name: &str, lo: f64, hi: f64) -> PyResult<Self> {
        Ok(PyTransferFunction {
            inner: presets::by_name(name, lo, hi).py()?,
        })
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "volslice.TransferFunction({} points, opacity_unit_distance={:?})",
            self.inner.points().len(),
            self.inner.opacity_unit_distance()
        )
    }
}
