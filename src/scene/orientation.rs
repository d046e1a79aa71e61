//! Where a volume sits in the patient: the patient frame volslice renders in, a volume's
//! orientation in it, and the anatomical views.
//!
//! **The patient frame is RAS+** (NIfTI's): +x toward the patient's **R**ight, +y toward the
//! front (**A**nterior), +z toward the head (**S**uperior); with the patient facing you, +x
//! points to your left. Millimetres. DICOM and NRRD's `left-posterior-superior` (LPS+) are converted by negating x
//! and y ([`Orientation::from_lps`]).
//!
//! Renderers never see this frame: they work in the box frame (the box axis-aligned and centred
//! at the origin, as in `ARCHITECTURE.md`), and [`Scene::camera_frame`](crate::Scene::camera_frame)
//! carries the camera from the world frame into it. The **world frame** is the patient frame's
//! axes with the origin moved to the centre of the volume's box, so that an orbit camera looks
//! at the volume by default and f32 positions stay small. World and box frame differ by the
//! volume's direction cosines, a rotation, or a rotation and a reflection: lengths, sample
//! distances and opacity correction are the same in both.

use glam::{DMat3, DMat4, DVec3};

use crate::error::{Error, Result};

/// The largest deviation from unit length and orthogonality accepted in direction cosines.
///
/// Files store direction cosines with 6-7 significant digits (DICOM writes them as decimal
/// strings, NIfTI as f32): their columns are unit and orthogonal to about 1e-6. Larger errors
/// mean a shear (gantry tilt, a resampled affine), which volslice cannot render as a box.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-4;

/// A volume's placement in the patient frame (RAS+, mm): the unit direction of each voxel
/// axis and the position of the centre of voxel `(0, 0, 0)`.
///
/// The directions are orthonormal (within [`ORTHONORMAL_TOLERANCE`], then made exactly so): a
/// rotation, or a rotation and a reflection (many files store the patient's left-right axis
/// reversed). The spacing stays on the [`Volume`](crate::Volume).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orientation {
    axes: DMat3,
    origin: DVec3,
}

impl Orientation {
    /// An orientation from the RAS+ directions of the i, j and k voxel axes and the RAS+
    /// position (mm) of the centre of voxel `(0, 0, 0)`.
    ///
    /// Fails when a direction is not unit length or two are not orthogonal within
    /// [`ORTHONORMAL_TOLERANCE`] (a sheared grid), or a value is not finite. Directions that
    /// pass are orthonormalised exactly (Gram-Schmidt in i, j, k order).
    pub fn from_ras(axes: [[f64; 3]; 3], origin: [f64; 3]) -> Result<Orientation> {
        let [i, j, k] = axes.map(DVec3::from_array);
        let origin = DVec3::from_array(origin);
        if ![i, j, k, origin].iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidVolume(format!(
                "orientation has a non-finite value: axes {axes:?}, origin {origin}"
            )));
        }
        const NAMES: [&str; 3] = ["i", "j", "k"];
        for (n, v) in [i, j, k].iter().enumerate() {
            let len = v.length();
            if (len - 1.0).abs() > ORTHONORMAL_TOLERANCE {
                return Err(Error::InvalidVolume(format!(
                    "the direction of voxel axis {} is {v}, of length {len:.6}; direction \
                     cosines must be unit vectors (within {ORTHONORMAL_TOLERANCE:e})",
                    NAMES[n]
                )));
            }
        }
        for (a, b) in [(0, 1), (0, 2), (1, 2)] {
            let (u, v) = ([i, j, k][a], [i, j, k][b]);
            let c = u.dot(v);
            if c.abs() > ORTHONORMAL_TOLERANCE {
                return Err(Error::InvalidVolume(format!(
                    "voxel axes {} and {} are not perpendicular (cosine {c:.6}, {:.4} degrees \
                     off): the grid is sheared (gantry tilt or a resampled affine), which \
                     volslice cannot render as a box; resample it to an orthogonal grid first",
                    NAMES[a],
                    NAMES[b],
                    (90.0 - c.clamp(-1.0, 1.0).acos().to_degrees()).abs()
                )));
            }
        }
        let i = i.normalize();
        let j = (j - i * i.dot(j)).normalize();
        let k = (k - i * i.dot(k) - j * j.dot(k)).normalize();
        Ok(Orientation {
            axes: DMat3::from_cols(i, j, k),
            origin,
        })
    }

    /// [`Orientation::from_ras`] from LPS+ directions and origin (DICOM's and NRRD's
    /// `left-posterior-superior`): x and y are negated.
    pub fn from_lps(axes: [[f64; 3]; 3], origin: [f64; 3]) -> Result<Orientation> {
        let flip = |v: [f64; 3]| [-v[0], -v[1], v[2]];
        Orientation::from_ras(axes.map(flip), flip(origin))
    }

    /// The identity: voxel axes i, j, k along R, A, S, voxel `(0, 0, 0)` at the origin.
    pub fn identity() -> Orientation {
        Orientation::axes_at(DVec3::ZERO)
    }

    /// Voxel axes i, j, k along R, A, S, the centre of voxel `(0, 0, 0)` at `origin` (finite:
    /// the caller's box convention).
    pub(crate) fn axes_at(origin: DVec3) -> Orientation {
        Orientation {
            axes: DMat3::IDENTITY,
            origin,
        }
    }

    /// The same axes with the centre of voxel `(0, 0, 0)` at `origin` (a sub-volume's).
    pub(crate) fn with_origin(self, origin: DVec3) -> Orientation {
        Orientation { origin, ..self }
    }

    /// The RAS+ unit directions of the voxel axes i, j, k (the matrix's columns).
    pub fn axes(&self) -> DMat3 {
        self.axes
    }

    /// The RAS+ position (mm) of the centre of voxel `(0, 0, 0)`.
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// True when the axes include a reflection (determinant -1).
    pub fn is_mirrored(&self) -> bool {
        self.axes.determinant() < 0.0
    }

    /// The axis code: for each voxel axis the patient direction it points toward most (`R` or
    /// `L`, `A` or `P`, `S` or `I`), as in NIfTI tools' `RAS` or `LPI`.
    pub fn axis_code(&self) -> String {
        axis_code(self.axes)
    }

    /// The world-from-voxel matrix for voxels of `spacing`: voxel indices of voxel centres to
    /// RAS+ millimetres.
    pub fn world_from_voxel(&self, spacing: DVec3) -> DMat4 {
        let m = self.axes * DMat3::from_diagonal(spacing);
        DMat4::from_cols(
            m.x_axis.extend(0.0),
            m.y_axis.extend(0.0),
            m.z_axis.extend(0.0),
            self.origin.extend(1.0),
        )
    }
}

fn axis_code(axes: DMat3) -> String {
    const LETTERS: [[char; 2]; 3] = [['R', 'L'], ['A', 'P'], ['S', 'I']];
    (0..3)
        .map(|c| {
            let v = axes.col(c);
            let a = (0..3)
                .max_by(|&p, &q| v[p].abs().total_cmp(&v[q].abs()))
                .unwrap_or(0);
            LETTERS[a][usize::from(v[a] < 0.0)]
        })
        .collect()
}

/// An anatomical view: the camera's basis before azimuth and elevation, named for where the eye
/// is, with the radiological conventions (`docs/CONVENTIONS.md`, "Patient orientation").
///
/// | view | eye toward | image up | image right |
/// |---|---|---|---|
/// | `Anterior` | the face (+A) | superior | the patient's left |
/// | `Posterior` | the back (-A) | superior | the patient's right |
/// | `Left` | the patient's left (-R) | superior | posterior |
/// | `Right` | the patient's right (+R) | superior | anterior |
/// | `Superior` | the top of the head (+S) | anterior | the patient's right |
/// | `Inferior` | the feet (-S) | anterior | the patient's left |
///
/// `Axes` is the world frame's own axes (eye on +z, +y up, +x right at azimuth 0), the only
/// view before orientation was read; `Auto` is `Anterior` for a volume whose file gave an
/// orientation and `Axes` otherwise.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum View {
    /// `Anterior` for an oriented volume, `Axes` otherwise.
    #[default]
    Auto,
    /// The world axes: azimuth 0, elevation 0 puts the eye on +z with +y up.
    Axes,
    /// From the front.
    Anterior,
    /// From behind.
    Posterior,
    /// From the patient's left.
    Left,
    /// From the patient's right.
    Right,
    /// From above the head.
    Superior,
    /// From below the feet.
    Inferior,
}

impl View {
    /// Every view, in the order `--help` lists them.
    pub const ALL: [View; 8] = [
        View::Auto,
        View::Axes,
        View::Anterior,
        View::Posterior,
        View::Left,
        View::Right,
        View::Superior,
        View::Inferior,
    ];

    /// The view's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            View::Auto => "auto",
            View::Axes => "axes",
            View::Anterior => "anterior",
            View::Posterior => "posterior",
            View::Left => "left",
            View::Right => "right",
            View::Superior => "superior",
            View::Inferior => "inferior",
        }
    }

    /// The view named `name` (case-insensitive).
    pub fn parse(name: &str) -> Result<View> {
        View::ALL
            .into_iter()
            .find(|v| v.name().eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| {
                Error::param(
                    "view",
                    format!(
                        "`{name}` is not a view; one of {}",
                        View::ALL.map(View::name).join(", ")
                    ),
                )
            })
    }

    /// `Auto` resolved for a volume with or without an orientation.
    pub fn resolve(self, oriented: bool) -> View {
        match self {
            View::Auto if oriented => View::Anterior,
            View::Auto => View::Axes,
            v => v,
        }
    }

    /// The view's basis in the world frame: columns right, up and toward-the-eye at azimuth 0
    /// and elevation 0 (a rotation; `Auto` is taken as `Axes`).
    pub fn basis(self) -> DMat3 {
        let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
        let (right, up) = match self {
            View::Auto | View::Axes => (x, y),
            View::Anterior => (-x, z),
            View::Posterior => (x, z),
            View::Left => (-y, z),
            View::Right => (y, z),
            View::Superior => (x, y),
            View::Inferior => (-x, y),
        };
        DMat3::from_cols(right, up, right.cross(up))
    }
}

impl std::fmt::Display for View {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for View {
    type Err = Error;
    fn from_str(s: &str) -> Result<View> {
        View::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_follow_the_radiological_conventions() {
        // Anterior: the eye in front of the face, superior up, the patient's left (-x) right.
        let b = View::Anterior.basis();
        assert_eq!(b.col(2), DVec3::Y);
        assert_eq!(b.col(1), DVec3::Z);
        assert_eq!(b.col(0), -DVec3::X);
        // Inferior (axial, from the feet): anterior up, the patient's left on the right.
        let b = View::Inferior.basis();
        assert_eq!(b.col(2), -DVec3::Z);
        assert_eq!(b.col(0), -DVec3::X);
        for v in View::ALL {
            let b = v.basis();
            assert!((b.determinant() - 1.0).abs() < 1e-12, "{v}: a rotation");
            assert_eq!(View::parse(v.name()).unwrap(), v);
        }
        assert!(View::parse("front").is_err());
    }

    #[test]
    fn orientation_codes_and_checks() {
        let o = Orientation::identity();
        assert_eq!(o.axis_code(), "RAS");
        // DICOM's identity (LPS) is LPS in RAS terms.
        let l = Orientation::from_lps([[1., 0., 0.], [0., 1., 0.], [0., 0., 1.]], [1., 2., 3.])
            .unwrap();
        assert_eq!(l.axis_code(), "LPS");
        assert_eq!(l.origin(), DVec3::new(-1.0, -2.0, 3.0));
        assert!(!l.is_mirrored());
        let m =
            Orientation::from_ras([[-1., 0., 0.], [0., 1., 0.], [0., 0., 1.]], [0.; 3]).unwrap();
        assert!(m.is_mirrored());
        assert_eq!(m.axis_code(), "LAS");
        let w = m.world_from_voxel(DVec3::new(2.0, 3.0, 4.0));
        assert_eq!(
            w.transform_point3(DVec3::new(1.0, 1.0, 1.0)),
            DVec3::new(-2.0, 3.0, 4.0)
        );
        let e = Orientation::from_ras(
            [[1., 0., 0.], [0.1, 0.99f64.sqrt(), 0.], [0., 0., 1.]],
            [0.; 3],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("sheared"), "{e}");
        let e = Orientation::from_ras([[2., 0., 0.], [0., 1., 0.], [0., 0., 1.]], [0.; 3])
            .unwrap_err()
            .to_string();
        assert!(e.contains("unit"), "{e}");
    }
}
