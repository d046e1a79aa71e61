//! Clipping planes: each keeps the half-space `n . p <= d` of the world frame (the patient
//! frame's axes centred on the volume, millimetres for an oriented volume; the box frame's for
//! one without orientation: docs/CONVENTIONS.md). A ray's interval inside the box is cut by
//! every plane exactly (the kept region is convex, so the interval stays one interval), before
//! any sample is placed: the piece between the cut and the first sample is classified with its
//! own length, as the box faces' pieces are, so a cut converges as the rest of the image does.

use glam::{DMat3, DVec3};

use crate::error::{Error, Result};
use crate::scene::camera::Ray;

/// The most clipping planes a scene holds (the GPU uniforms carry this many).
pub const MAX_CLIP_PLANES: usize = 6;

/// One clipping plane: keeps `normal . p <= distance`, `normal` of unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipPlane {
    normal: DVec3,
    distance: f64,
}

impl ClipPlane {
    /// The plane keeping `n . p <= d` (world frame); `n` is normalised (and `d` with it).
    /// Refused: a zero, non-finite normal or a non-finite distance.
    pub fn new(n: DVec3, d: f64) -> Result<ClipPlane> {
        let bad = |why: &str| Error::param("clip", format!("{},{},{},{d}: {why}", n.x, n.y, n.z));
        // Scaled by its largest component first: the length of a normal with components
        // past 1e154 overflows to infinity (which made the normal zero), and below 1e-154
        // underflows to zero.
        let largest = n.abs().max_element();
        if !(n.is_finite() && largest > 0.0 && d.is_finite()) {
            return Err(bad(
                "the normal must be finite and non-zero, the distance finite",
            ));
        }
        let unit = n / largest;
        let len = unit.length();
        let distance = d / largest / len;
        if !distance.is_finite() {
            return Err(bad(
                "the distance is too large for the normal's length (their ratio overflows)",
            ));
        }
        Ok(ClipPlane {
            normal: unit / len,
            distance,
        })
    }

    /// Parses `NX,NY,NZ,D` (`--clip`).
    pub fn parse(s: &str) -> Result<ClipPlane> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let bad = || {
            Error::param(
                "clip",
                format!("{s:?} must be four numbers NX,NY,NZ,D (keeps NX x + NY y + NZ z <= D)"),
            )
        };
        if parts.len() != 4 {
            return Err(bad());
        }
        let v: Vec<f64> = parts
            .iter()
            .map(|p| p.parse::<f64>().map_err(|_| bad()))
            .collect::<Result<_>>()?;
        ClipPlane::new(DVec3::new(v[0], v[1], v[2]), v[3])
    }

    /// The unit normal.
    pub fn normal(&self) -> DVec3 {
        self.normal
    }

    /// The signed distance of the plane from the origin along the normal.
    pub fn distance(&self) -> f64 {
        self.distance
    }

    /// The same plane in the box frame, where world = `world_from_box` box.
    pub fn in_box_frame(&self, world_from_box: DMat3) -> ClipPlane {
        ClipPlane {
            normal: world_from_box.transpose() * self.normal,
            distance: self.distance,
        }
    }

    /// The same plane in coordinates whose origin is `origin` of these (`p' = p - origin`).
    pub fn moved_origin(&self, origin: DVec3) -> ClipPlane {
        ClipPlane {
            normal: self.normal,
            distance: self.distance - self.normal.dot(origin),
        }
    }

    /// Whether `p` is kept.
    pub fn keeps(&self, p: DVec3) -> bool {
        self.normal.dot(p) <= self.distance
    }

    /// The part of `[t0, t1]` of `ray` this plane keeps (`t1 <= t0` where none is).
    pub fn cut(&self, ray: &Ray, (t0, t1): (f64, f64)) -> (f64, f64) {
        let along = self.normal.dot(ray.dir);
        let at_origin = self.normal.dot(ray.origin);
        if along == 0.0 {
            // Parallel: all kept or nothing.
            return if at_origin <= self.distance {
                (t0, t1)
            } else {
                (t0, t0)
            };
        }
        let t = (self.distance - at_origin) / along;
        if along > 0.0 {
            (t0, t1.min(t))
        } else {
            (t0.max(t), t1)
        }
    }
}

/// Checks a scene's planes: at most [`MAX_CLIP_PLANES`].
pub fn check_planes(planes: &[ClipPlane]) -> Result<()> {
    if planes.len() > MAX_CLIP_PLANES {
        return Err(Error::param(
            "clip",
            format!(
                "{} planes; at most {MAX_CLIP_PLANES} per scene",
                planes.len()
            ),
        ));
    }
    Ok(())
}

/// The planes as a cache key: each plane's normal and distance as f64 bits.
pub fn planes_key(planes: &[ClipPlane]) -> Vec<u64> {
    planes
        .iter()
        .flat_map(|p| [p.normal.x, p.normal.y, p.normal.z, p.distance].map(f64::to_bits))
        .collect()
}

/// The gradient shading sees at `p` (box frame) of a scene cut by `planes` (box frame):
/// capping. Within `layer` inside a plane (`0 <= d - n . p <= layer`; the renderers use one
/// smallest voxel spacing) the nearest such plane's normal replaces the data's gradient, with a
/// length above the shading threshold `threshold`, so that a cut through opaque tissue is lit
/// as the flat face it is (as VTK and 3D Slicer shade a cut); elsewhere `grad`. Twin of
/// `capped_gradient` in shaders/common.wgsl.
pub fn capped_gradient(
    planes: &[ClipPlane],
    grad: DVec3,
    p: DVec3,
    layer: f64,
    threshold: f64,
) -> DVec3 {
    let mut nearest: Option<(f64, DVec3)> = None;
    for plane in planes {
        let inside = plane.distance - plane.normal.dot(p);
        if (0.0..=layer).contains(&inside) && nearest.is_none_or(|(d, _)| inside < d) {
            nearest = Some((inside, plane.normal));
        }
    }
    match nearest {
        Some((_, n)) => n * (grad.length() + 2.0 * threshold + 1.0),
        None => grad,
    }
}

/// `[t0, t1]` of `ray` cut by every plane.
pub fn cut_interval(planes: &[ClipPlane], ray: &Ray, t: (f64, f64)) -> (f64, f64) {
    planes.iter().fold(t, |t, p| p.cut(ray, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_cut() {
        let p = ClipPlane::parse("0, 0, 2, 1").unwrap();
        assert_eq!(p.normal(), DVec3::Z);
        assert_eq!(p.distance(), 0.5);
        let ray = Ray {
            origin: DVec3::new(0.0, 0.0, -10.0),
            dir: DVec3::Z,
        };
        // Keeps z <= 0.5: t <= 10.5.
        assert_eq!(p.cut(&ray, (8.0, 12.0)), (8.0, 10.5));
        let flipped = ClipPlane::parse("0,0,-1,0").unwrap();
        assert_eq!(flipped.cut(&ray, (8.0, 12.0)), (10.0, 12.0));
        let parallel = ClipPlane::parse("1,0,0,-1").unwrap();
        let (a, b) = parallel.cut(&ray, (8.0, 12.0));
        assert!(b <= a);
        for bad in ["1,2,3", "0,0,0,1", "1,0,0,nan", "a,b,c,d"] {
            let e = ClipPlane::parse(bad).unwrap_err().to_string();
            assert!(e.contains("clip"), "{bad}: {e}");
        }
        let many = vec![p; MAX_CLIP_PLANES + 1];
        assert!(check_planes(&many).is_err());
    }

    /// Normals whose length overflows or underflows f64 still give a unit normal (a length
    /// of infinity made the normal zero and the plane keep everything or nothing), and a
    /// distance whose ratio to the normal overflows is refused.
    #[test]
    fn extreme_normals_stay_unit() {
        for (s, want) in [
            ("1e300,0,0,2e300", (DVec3::X, 2.0)),
            ("0,-1e-300,0,3e-300", (-DVec3::Y, 3.0)),
            (
                "1e200,1e200,0,0",
                (DVec3::new(1.0, 1.0, 0.0).normalize(), 0.0),
            ),
        ] {
            let p = ClipPlane::parse(s).unwrap();
            assert!(
                (p.normal() - want.0).length() < 1e-15,
                "{s}: {:?}",
                p.normal()
            );
            assert!(
                (p.distance() - want.1).abs() < 1e-12,
                "{s}: {}",
                p.distance()
            );
        }
        let e = ClipPlane::parse("1e-300,0,0,1e300")
            .unwrap_err()
            .to_string();
        assert!(e.contains("clip") && e.contains("overflows"), "{e}");
    }

    #[test]
    fn box_frame_keeps_the_same_points() {
        let r = DMat3::from_rotation_z(0.7) * DMat3::from_diagonal(DVec3::new(1.0, -1.0, 1.0));
        let p = ClipPlane::new(DVec3::new(0.3, -0.5, 0.8), 0.2).unwrap();
        let b = p.in_box_frame(r);
        for q in [DVec3::new(0.1, 0.2, 0.3), DVec3::new(-1.0, 2.0, 0.5)] {
            assert_eq!(p.keeps(r * q), b.keeps(q));
        }
    }
}
