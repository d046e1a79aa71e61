//! `volslice.Volume`: a volume from a NumPy array or a file, and the phantoms.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use numpy::ndarray::{Array3, ShapeBuilder};
use numpy::{Element, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyTypeError};
use pyo3::prelude::*;
use volslice::scene::labels::{table_for, LabelTable, LabelsChoice, VolumeKind};
use volslice::scene::orientation::Orientation;
use volslice::scene::phantom::Phantom;
use volslice::scene::transfer::presets;
use volslice::scene::volume::{checked_voxel_count, ScalarData};
use volslice::{TransferFunction, Volume};

use crate::errors::{param, IntoPy};
use crate::transfer::PyTransferFunction;

/// A scalar volume (or a label map) on a regular grid, indexed `[x, y, z]`.
///
/// `Volume(array, spacing=None, affine=None, kind="scalar", labels_table=None)`:
///
/// - `array`: a 3D NumPy array indexed `[x, y, z]` (nibabel's order: `img.dataobj[i, j, k]`),
///   C- or F-ordered or strided. volslice stores x fastest, which is the F-ordered layout of an
///   `[x, y, z]` array: that layout is copied with one `memcpy`, any other is gathered in one
///   pass (the library's `Volume` owns its samples, so there is always exactly one copy).
///   A NumPy array in `[z, y, x]` order (C-ordered image stacks, `skimage`) is passed as
///   `array.T`, which is the same memory, F-ordered.
/// - Sample types: `uint8`, `uint16`, `int16` and `float32` are kept as they are; `int8` is
///   widened to `int16` (exact); `uint32`, `int32`, `uint64`, `int64` and `float64` become
///   `float32`, rounded to nearest (exact up to 2**24): the rule the NIfTI reader applies to
///   the same types, so an array and the file it came from give the same volume. NaN and
///   infinity are refused.
/// - `spacing`: voxel size along x, y, z in world units (mm for medical data); default
///   `(1, 1, 1)`, or the lengths of the affine's columns.
/// - `affine`: a 4x4 voxel-to-RAS+ matrix (NIfTI's sform, nibabel's `img.affine`): its
///   normalised columns are the voxel axes, its last column the centre of voxel `(0, 0, 0)`.
///   `spacing`, when given as well, must agree with the columns' lengths (within 1e-6).
/// - `kind`: `"scalar"`, `"labels"` (a segmentation: sampled by the winning label, coloured by
///   a table), or `"auto"` (labels where the samples unmistakably are a label map, as
///   `volslice render --labels auto`).
/// - `labels_table`: a label map's table, a CSV (`value,name,r,g,b,a[,visible]` per line,
///   linear RGB and opacity in [0, 1]) or JSON file, as `--labels-table` takes; labels it
///   leaves out are transparent. Refused for a volume not taken for a label map.
#[pyclass(module = "volslice", name = "Volume", frozen)]
pub struct PyVolume {
    pub inner: Arc<Volume>,
    /// The transfer function `volslice render` uses for this volume when none is given:
    /// a phantom's own, a label map's table, else the preset for its values (computed once,
    /// so that every frame shares one function and what the renderers derive from it).
    default_tf: OnceLock<TransferFunction>,
    /// For a volume read for one view ([`read_for_view`]): what was read, which the scene
    /// is cropped by.
    pub view: Option<volslice::io::lod::ViewPlan>,
}

impl PyVolume {
    pub fn new(volume: Volume, default_tf: Option<TransferFunction>) -> PyVolume {
        let cell = OnceLock::new();
        if let Some(tf) = default_tf {
            let _ = cell.set(tf);
        }
        PyVolume {
            inner: Arc::new(volume),
            default_tf: cell,
            view: None,
        }
    }

    /// The transfer function used when a render is given none.
    pub fn default_tf(&self) -> &TransferFunction {
        self.default_tf
            .get_or_init(|| presets::for_volume(&self.inner))
    }
}

/// `volume` read as `kind` says, and the transfer function that goes with it (the label
/// table's for a label map, else `scalar_tf`): what `volslice render --labels KIND
/// [--labels-table FILE]` does. `table` (`labels_table=`: CSV or JSON, the formats of
/// `--labels-table`) replaces the file's own table and the default; it applies to a label
/// map only, so with `kind="scalar"`, or `"auto"` on a volume not taken for one, it is refused.
pub fn with_kind(
    volume: Volume,
    kind: &str,
    segments: Option<LabelTable>,
    table: Option<&Path>,
    scalar_tf: Option<TransferFunction>,
) -> PyResult<(Volume, Option<TransferFunction>)> {
    let choice = match kind {
        "scalar" => LabelsChoice::Off,
        "labels" => LabelsChoice::On,
        "auto" => LabelsChoice::Auto,
        other => {
            return Err(param(
                "kind",
                format!("{other:?}: use \"scalar\", \"labels\" or \"auto\""),
            ))
        }
    };
    let table = table_for(&volume, choice, segments, table).py()?;
    match table {
        Some(t) => {
            let tf = t.transfer_function().py()?;
            Ok((volume.with_kind(VolumeKind::Labels).py()?, Some(tf)))
        }
        None => Ok((volume.with_kind(VolumeKind::Scalar).py()?, scalar_tf)),
    }
}

fn oom(bytes: u64) -> PyErr {
    // The library's message for the same failure (Error::OutOfMemory).
    PyMemoryError::new_err(format!(
        "out of memory: the volume's samples need {bytes} bytes ({:.1} MiB), which could not \
         be allocated",
        bytes as f64 / 1048576.0
    ))
}

/// The samples of `a` (indexed `[x, y, z]`), x fastest, through `conv`: one pass, a straight
/// copy where `a` is F-contiguous; allocated fallibly, outside the GIL.
fn gather<T, U>(py: Python<'_>, a: &Bound<'_, PyArrayDyn<T>>, conv: fn(T) -> U) -> PyResult<Vec<U>>
where
    T: Element + Copy + Sync,
    U: Send,
{
    let ro = a.try_readonly()?;
    let view = ro.as_array();
    // [z, y, x]: C-contiguous exactly when the [x, y, z] array is F-contiguous.
    let rev = view.reversed_axes();
    let n = rev.len();
    let bytes = n as u64 * std::mem::size_of::<U>() as u64;
    py.detach(|| {
        let mut out: Vec<U> = Vec::new();
        out.try_reserve_exact(n).map_err(|_| oom(bytes))?;
        match rev.as_slice() {
            Some(s) => out.extend(s.iter().map(|&x| conv(x))),
            None => out.extend(rev.iter().map(|&x| conv(x))),
        }
        Ok(out)
    })
}

fn same<T>(x: T) -> T {
    x
}

/// The samples of a 3D array in the type volslice keeps them in (see [`PyVolume`]).
fn scalar_data(py: Python<'_>, array: &Bound<'_, PyAny>) -> PyResult<([u32; 3], ScalarData)> {
    let untyped = array.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "Volume(array): a numpy.ndarray is needed, not {}",
            array
                .get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    })?;
    let shape = untyped.shape().to_vec();
    if shape.len() != 3 {
        return Err(param(
            "array",
            format!(
                "shape {shape:?} has {} dimensions; a volume is a 3D array indexed [x, y, z]",
                shape.len()
            ),
        ));
    }
    let mut dims = [0u32; 3];
    for (d, &s) in dims.iter_mut().zip(&shape) {
        *d = u32::try_from(s).map_err(|_| {
            param(
                "array",
                format!("shape {shape:?}: each side must be below 2**32 voxels"),
            )
        })?;
    }
    // Refused here, before anything is allocated: no dim zero, at most MAX_VOXELS voxels.
    checked_voxel_count(dims).py()?;
    macro_rules! try_type {
        ($t:ty, $variant:ident, $conv:expr) => {
            if let Ok(a) = array.cast::<PyArrayDyn<$t>>() {
                return Ok((dims, ScalarData::$variant(gather(py, a, $conv)?)));
            }
        };
    }
    try_type!(u8, U8, same::<u8>);
    try_type!(u16, U16, same::<u16>);
    try_type!(i16, I16, same::<i16>);
    try_type!(f32, F32, same::<f32>);
    try_type!(i8, I16, |x: i8| i16::from(x));
    // As the NIfTI reader converts these types: through f64, rounded once to f32.
    try_type!(u32, F32, |x: u32| f64::from(x) as f32);
    try_type!(i32, F32, |x: i32| f64::from(x) as f32);
    try_type!(f64, F32, |x: f64| x as f32);
    try_type!(u64, F32, |x: u64| x as f64 as f32);
    try_type!(i64, F32, |x: i64| x as f64 as f32);
    let dtype = untyped.dtype();
    Err(param(
        "array",
        format!(
            "dtype {dtype} is not a sample type volslice reads: use uint8, int8, uint16, int16, \
             uint32, int32, uint64, int64, float32 or float64 in native byte order \
             (array.astype(...) converts)"
        ),
    ))
}

/// Spacing and orientation from `spacing` and a 4x4 voxel-to-RAS+ `affine`, as the NIfTI
/// reader takes them from pixdim and the sform.
fn geometry(
    spacing: Option<[f64; 3]>,
    affine: Option<[[f64; 4]; 4]>,
) -> PyResult<([f64; 3], Option<Orientation>)> {
    let Some(m) = affine else {
        return Ok((spacing.unwrap_or([1.0; 3]), None));
    };
    if m[3] != [0.0, 0.0, 0.0, 1.0] {
        return Err(param(
            "affine",
            format!(
                "its last row is {:?}; a voxel-to-world affine ends in [0, 0, 0, 1]",
                m[3]
            ),
        ));
    }
    let mut axes = [[0.0; 3]; 3];
    let mut lengths = [0.0; 3];
    for c in 0..3 {
        let col = [m[0][c], m[1][c], m[2][c]];
        let len = col.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(len.is_finite() && len > 0.0) {
            return Err(param(
                "affine",
                format!("column {c} is {col:?}: zero or not finite"),
            ));
        }
        lengths[c] = len;
        axes[c] = col.map(|x| x / len);
    }
    let origin = [m[0][3], m[1][3], m[2][3]];
    let orientation = Orientation::from_ras(axes, origin).py()?;
    let spacing = match spacing {
        None => lengths,
        Some(s) => {
            for a in 0..3 {
                if (s[a] - lengths[a]).abs() > 1e-6 * lengths[a] {
                    return Err(param(
                        "spacing",
                        format!(
                            "{s:?} disagrees with the affine's column lengths {lengths:?}; give \
                             one of them, or both alike"
                        ),
                    ));
                }
            }
            s
        }
    };
    Ok((spacing, Some(orientation)))
}

fn kind_name(v: &Volume) -> &'static str {
    if v.is_labels() {
        "labels"
    } else {
        "scalar"
    }
}

#[pymethods]
impl PyVolume {
    #[new]
    #[pyo3(signature = (array, spacing=None, affine=None, kind="scalar", labels_table=None))]
    fn py_new(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        spacing: Option<[f64; 3]>,
        affine: Option<[[f64; 4]; 4]>,
        kind: &str,
        labels_table: Option<PathBuf>,
    ) -> PyResult<PyVolume> {
        let (spacing, orientation) = geometry(spacing, affine)?;
        let (dims, data) = scalar_data(py, array)?;
        let mut v = Volume::new(dims, spacing, data).py()?;
        if let Some(o) = orientation {
            v = v.with_orientation(o);
        }
        let (v, tf) = with_kind(v, kind, None, labels_table.as_deref(), None)?;
        Ok(PyVolume::new(v, tf))
    }

    /// For a volume read by [`read_for_view`]: the level read, the window of it, its voxel's
    /// size on screen and its bytes (`volslice render --stats`'s `lod`); else `None`.
    #[getter]
    fn lod<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.view
            .as_ref()
            .map(|p| {
                py.import("json")?
                    .call_method1("loads", (p.json().to_string(),))
            })
            .transpose()
    }

    /// Voxels along x, y, z (the array's shape).
    #[getter]
    fn shape(&self) -> (u32, u32, u32) {
        let [x, y, z] = self.inner.dims();
        (x, y, z)
    }

    /// Voxel spacing along x, y, z in world units.
    #[getter]
    fn spacing(&self) -> (f64, f64, f64) {
        let s = self.inner.spacing();
        (s.x, s.y, s.z)
    }

    /// The type the samples are kept in: `"u8"`, `"u16"`, `"i16"` or `"f32"`.
    #[getter]
    fn dtype(&self) -> &'static str {
        self.inner.data().scalar_type().name()
    }

    /// Smallest and largest sample.
    #[getter]
    fn value_range(&self) -> (f64, f64) {
        self.inner.value_range()
    }

    /// `"scalar"` or `"labels"`.
    #[getter]
    fn kind(&self) -> &'static str {
        kind_name(&self.inner)
    }

    /// Bytes the samples take.
    #[getter]
    fn nbytes(&self) -> u64 {
        self.inner.data_bytes()
    }

    /// True when an affine (or the file) placed the volume in the patient frame.
    #[getter]
    fn oriented(&self) -> bool {
        self.inner.orientation().is_some()
    }

    /// The 4x4 voxel-to-world (RAS+) matrix, spacing included (`inspect`'s
    /// `world_from_voxel`; the voxel axes centred on the box where the volume has no
    /// orientation).
    #[getter]
    fn affine<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let m = self.inner.world_from_voxel().transpose().to_cols_array();
        let a = numpy::ndarray::Array2::from_shape_vec((4, 4), m.to_vec())
            .unwrap_or_else(|_| numpy::ndarray::Array2::eye(4));
        numpy::PyArray2::from_owned_array(py, a)
    }

    /// The transfer function a render uses when given none (as `volslice render` without
    /// `--tf`): a phantom's own, a label map's table, else the CT or MRI preset for its values.
    #[getter]
    fn default_transfer_function(&self) -> PyTransferFunction {
        PyTransferFunction {
            inner: self.default_tf().clone(),
        }
    }

    /// The samples as a new F-ordered NumPy array indexed `[x, y, z]`, in the type volslice
    /// keeps them in (`dtype`).
    fn to_numpy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let [x, y, z] = self.inner.dims().map(|d| d as usize);
        fn arr<'py, T: Element + Clone>(
            py: Python<'py>,
            v: &[T],
            (x, y, z): (usize, usize, usize),
        ) -> PyResult<Bound<'py, PyAny>> {
            let a = Array3::from_shape_vec((x, y, z).f(), v.to_vec())
                .map_err(|e| param("volume", e))?;
            Ok(numpy::PyArray3::from_owned_array(py, a).into_any())
        }
        if self.inner.is_partial() {
            return Err(param("volume", "it holds only a window of its voxels"));
        }
        match self.inner.data() {
            ScalarData::U8(v) => arr(py, v, (x, y, z)),
            ScalarData::U16(v) => arr(py, v, (x, y, z)),
            ScalarData::I16(v) => arr(py, v, (x, y, z)),
            ScalarData::F32(v) => arr(py, v, (x, y, z)),
            _ => Err(param("volume", "a sample type these bindings do not know")),
        }
    }

    /// The array NumPy makes of a volume: `np.asarray(volume)` (a copy, `to_numpy()`).
    #[pyo3(signature = (dtype=None, copy=None))]
    fn __array__<'py>(
        &self,
        py: Python<'py>,
        dtype: Option<Bound<'py, PyAny>>,
        copy: Option<bool>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if copy == Some(false) {
            return Err(param(
                "copy",
                "a Volume's samples are always copied into a new array (to_numpy)",
            ));
        }
        let a = self.to_numpy(py)?;
        match dtype {
            Some(d) => a.call_method1("astype", (d,)),
            None => Ok(a),
        }
    }

    fn __repr__(&self) -> String {
        let v = &self.inner;
        let [x, y, z] = v.dims();
        let s = v.spacing();
        let (lo, hi) = v.value_range();
        format!(
            "volslice.Volume(shape=({x}, {y}, {z}), spacing=({}, {}, {}), dtype={}, kind={}, \
             values {lo}..{hi}, {})",
            s.x,
            s.y,
            s.z,
            self.dtype(),
            kind_name(v),
            match v.orientation() {
                Some(o) => format!("oriented {}", o.axis_code()),
                None => "not oriented".to_string(),
            }
        )
    }
}

/// Reads a volume file: NRRD (`.nrrd`, `.nhdr`), NIfTI-1 (`.nii`, `.nii.gz`), VTK image data
/// (`.vti`), a DICOM series (a folder, or a `.dcm` file), or a raw brick with `raw=
/// "DIMS:TYPE:SPACING[:ENDIAN]"` (e.g. `"256x256x128:u16:1x1x2:little"`), as `volslice render
/// --volume` reads it. `series` picks a DICOM series of a folder (its index from 1, or its
/// SeriesInstanceUID; default the largest). `kind="auto"` takes the volume for a label map
/// as `--labels auto` does (a `.seg.nrrd`'s segments name its table); `labels_table` (CSV or
/// JSON, as `--labels-table`) replaces that table or the default one.
#[pyfunction]
#[pyo3(signature = (path, kind="auto", raw=None, series=None, level=None, time=None, channel=None, labels_table=None))]
#[allow(clippy::too_many_arguments, reason = "Python keywords")]
pub fn read(
    py: Python<'_>,
    path: PathBuf,
    kind: &str,
    raw: Option<&str>,
    series: Option<&str>,
    level: Option<usize>,
    time: Option<u64>,
    channel: Option<u64>,
    labels_table: Option<PathBuf>,
) -> PyResult<PyVolume> {
    let v = match (level, time, channel) {
        (None, None, None) => py
            .detach(|| volslice::io::Source { raw, series }.read(&path))
            .py()?,
        (level, time, channel) => {
            let selection = volslice::io::ZarrSelection {
                level: level.unwrap_or(0),
                time: time.unwrap_or(0),
                channel: channel.unwrap_or(0),
            };
            py.detach(|| volslice::io::read_ome_zarr(&path, selection))
                .py()?
        }
    };
    let segments = volslice::io::read_segment_table(&path).py()?;
    let (v, tf) = with_kind(v, kind, segments, labels_table.as_deref(), None)?;
    Ok(PyVolume::new(v, tf))
}

/// Reads an OME-Zarr store for one view, as `volslice render` reads one without `--level`
/// (docs/OPTIONS.md, "Level of detail"): the coarsest level whose voxel spans at most
/// `lod_error` pixels at the nearest point a `size` image through `camera` sees (0: level
/// 0), and of it only the window the view sees, within `cpu_memory_budget` MiB (default:
/// half the machine's memory; a coarser level where a finer one's window does not fit).
/// `crop` (in level 0's voxels, as `render`'s `crop=`) bounds it. Render it with the same
/// camera and size: the volume holds only what that view sees (`Volume.lod` says what was
/// read), and `render`'s `crop=` is refused for it.
#[pyfunction]
#[pyo3(signature = (path, camera=None, size=(512, 512), lod_error=1.0, cpu_memory_budget=None, crop=None, kind="auto", time=0, channel=0))]
#[allow(clippy::too_many_arguments, reason = "Python keywords")]
pub fn read_for_view(
    py: Python<'_>,
    path: PathBuf,
    camera: Option<Bound<'_, PyAny>>,
    size: (u32, u32),
    lod_error: f64,
    cpu_memory_budget: Option<u64>,
    crop: Option<&str>,
    kind: &str,
    time: u64,
    channel: u64,
) -> PyResult<PyVolume> {
    let camera = crate::render::camera_of(camera.as_ref())?;
    let cpu_budget = match cpu_memory_budget {
        Some(m) => volslice::methods::budget_bytes("cpu_memory_budget", m).py()?,
        None => volslice::io::lod::default_cpu_budget(),
    };
    let crop = match crop {
        Some(c) => {
            let info = volslice::io::read_volume_info(&path).py()?;
            Some(volslice::VoxelBox::parse(c, info.dims).py()?)
        }
        None => None,
    };
    let lod = volslice::io::lod::LevelOfDetail {
        max_voxel_px: lod_error,
        cpu_budget,
        view_window: true,
    };
    let selection = volslice::io::ZarrSelection {
        level: 0,
        time,
        channel,
    };
    let read = py
        .detach(|| {
            volslice::io::lod::read_ome_zarr_for_view(&path, selection, &camera, size, crop, lod)
        })
        .py()?;
    let (v, tf) = with_kind(read.volume, kind, None, None, Some(read.default_tf))?;
    let mut volume = PyVolume::new(v, tf);
    volume.view = Some(read.plan);
    Ok(volume)
}

/// A built-in phantom as `volslice render --phantom NAME --phantom-size SIZE` builds it:
/// `"sphere"`, `"marschner-lobb"`, `"slab"`, `"ct"` (the default scene) or `"label-map"`,
/// `size` voxels per side (2..=1024), with its own transfer function as the default.
#[pyfunction]
#[pyo3(signature = (name="ct", size=128))]
pub fn phantom(py: Python<'_>, name: &str, size: u32) -> PyResult<PyVolume> {
    let p: Phantom = name.parse().py()?;
    if !(2..=1024).contains(&size) {
        return Err(param("size", format!("{size} must be in 2..=1024")));
    }
    let v = py.detach(|| p.volume(size)).py()?;
    let (v, tf) = with_kind(v, "auto", None, None, Some(p.transfer_function()))?;
    Ok(PyVolume::new(v, tf))
}
