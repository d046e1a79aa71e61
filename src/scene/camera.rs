//! The orbit camera shared by every renderer, CPU and GPU.
//!
//! The camera lives in the world frame (the patient frame's axes, RAS+, centred on the volume:
//! [`orientation`](crate::scene::orientation)). Its [`View`] gives the basis: right, up and
//! toward-the-eye at azimuth 0 and elevation 0. Azimuth rotates about the view's up, elevation
//! tilts toward it; positive azimuth moves the eye toward the view's right. With
//! [`View::Axes`] (and `Auto` for a volume without orientation) azimuth 0 and elevation 0 put
//! the eye on the +Z side looking toward -Z, with +Y up, and positive azimuth moves it toward +X.
//!
//! [`Camera::frame`] resolves the camera in the world frame; renderers get it in the box frame
//! from [`Scene::camera_frame`](crate::Scene::camera_frame) ([`CameraFrame::in_box_frame`]).

use glam::{DMat3, DMat4, DVec3, DVec4};

use crate::error::{Error, Result};
use crate::scene::orientation::View;

/// Projection of a [`Camera`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection. `height` is the visible height in world units; `None` fits the
    /// volume's bounding sphere.
    Orthographic {
        /// Visible height in world units.
        height: Option<f64>,
    },
    /// Perspective projection with a vertical field of view in degrees.
    Perspective {
        /// Vertical field of view in degrees, in `(0, 180)`.
        fov_y_deg: f64,
    },
}

/// An orbit camera looking at `target` (by default the volume centre, the origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The basis azimuth and elevation start from (an anatomical view, or the world axes).
    pub view: View,
    /// Rotation about +Y in degrees.
    pub azimuth_deg: f64,
    /// Tilt toward +Y in degrees, in `[-90, 90]`.
    pub elevation_deg: f64,
    /// Eye distance from the target in world units; `None` fits the volume in view.
    pub distance: Option<f64>,
    /// The projection.
    pub projection: Projection,
    /// The point looked at.
    pub target: DVec3,
    /// Near-plane distance in world units; `None` is a thousandth of the volume's bounding
    /// radius. Rays start at the near plane, so a camera inside the volume sees its inside.
    pub near: Option<f64>,
}

/// The narrowest perspective field of view accepted, in degrees. At 1e-3 degrees the fitted
/// camera stands ~1e5 bounding radii away and the view-aligned slicer's f32 geometry renders an
/// empty image; 0.01 keeps a factor of 10 from there. A narrower view is an orthographic one.
pub const MIN_FOV_DEG: f64 = 0.01;

impl Default for Camera {
    fn default() -> Self {
        Camera {
            view: View::Auto,
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
            distance: None,
            projection: Projection::Orthographic { height: None },
            target: DVec3::ZERO,
            near: None,
        }
    }
}

/// A primary ray: `origin + t * dir` for `t >= 0`, `origin` on the near plane, `dir` unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Start on the near plane.
    pub origin: DVec3,
    /// Unit direction.
    pub dir: DVec3,
}

/// A camera resolved for one volume and one image size: every matrix and vector a renderer
/// needs, in f64. GPU renderers cast these to f32.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrame {
    /// Eye position.
    pub eye: DVec3,
    /// Unit viewing direction (eye toward target).
    pub forward: DVec3,
    /// Unit right vector of the image plane.
    pub right: DVec3,
    /// Unit up vector of the image plane.
    pub up: DVec3,
    /// World to view (right-handed, looking down -Z).
    pub view: DMat4,
    /// View to clip, depth in `[0, 1]` (wgpu's convention).
    pub proj: DMat4,
    /// `proj * view`.
    pub view_proj: DMat4,
    /// Inverse of `view_proj`.
    pub inv_view_proj: DMat4,
    /// Near plane distance.
    pub near: f64,
    /// Far plane distance.
    pub far: f64,
    /// True for perspective.
    pub perspective: bool,
    /// Half the visible height at distance 1 (perspective: `tan(fov/2)`) or in world units
    /// (orthographic).
    pub half_height: f64,
    /// Width over height.
    pub aspect: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// True when the box frame is a mirror image of the world frame (the volume's axes include
    /// a reflection): triangles of the box then wind clockwise on screen where they would
    /// wind counter-clockwise.
    pub mirrored: bool,
}

impl Camera {
    /// An orthographic orbit camera fitted to the volume.
    pub fn orbit(azimuth_deg: f64, elevation_deg: f64) -> Camera {
        Camera {
            azimuth_deg,
            elevation_deg,
            ..Camera::default()
        }
    }

    /// An orthographic camera from an anatomical view, with no azimuth or elevation offset.
    pub fn anatomical(view: View) -> Camera {
        Camera {
            view,
            azimuth_deg: 0.0,
            elevation_deg: 0.0,
            ..Camera::default()
        }
    }

    /// Returns the camera with another view basis.
    pub fn with_view(mut self, view: View) -> Camera {
        self.view = view;
        self
    }

    /// Returns the camera with a perspective projection.
    pub fn with_perspective(mut self, fov_y_deg: f64) -> Camera {
        self.projection = Projection::Perspective { fov_y_deg };
        self
    }

    /// Returns the camera at a fixed distance.
    pub fn with_distance(mut self, distance: f64) -> Camera {
        self.distance = Some(distance);
        self
    }

    /// Unit viewing direction (from the eye toward the target), in the world frame (`Auto`
    /// taken as `Axes`).
    pub fn forward(&self) -> DVec3 {
        self.view.basis() * self.local_forward()
    }

    /// The viewing direction in the view's basis.
    fn local_forward(&self) -> DVec3 {
        let (az, el) = (
            self.azimuth_deg.to_radians(),
            self.elevation_deg.to_radians(),
        );
        -DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos())
    }

    /// Resolves the camera in the world frame for a volume of bounding radius `radius` and an
    /// image size (`View::Auto` taken as `Axes`; [`Scene::camera_frame`](crate::Scene::camera_frame)
    /// resolves it for the scene's volume).
    pub fn frame(&self, radius: f64, width: u32, height: u32) -> Result<CameraFrame> {
        if width == 0 || height == 0 {
            return Err(Error::param(
                "size",
                format!("{width}x{height} has a zero side"),
            ));
        }
        for (name, v) in [
            ("azimuth", self.azimuth_deg),
            ("elevation", self.elevation_deg),
        ] {
            if !v.is_finite() {
                return Err(Error::param(name, format!("{v} is not finite")));
            }
        }
        if !(-90.0..=90.0).contains(&self.elevation_deg) {
            return Err(Error::param(
                "elevation",
                format!("{} is outside [-90, 90] degrees", self.elevation_deg),
            ));
        }
        if !self.target.is_finite() {
            return Err(Error::param("target", "not finite"));
        }
        let aspect = f64::from(width) / f64::from(height);
        let az = self.azimuth_deg.to_radians();
        let basis = self.view.basis();
        let forward = basis * self.local_forward();
        // Derived from the angles rather than cross(forward, up), so elevation +-90 is fine.
        let right = basis * DVec3::new(az.cos(), 0.0, -az.sin());
        let up = right.cross(forward).normalize();
        let (perspective, half_height, fit_distance) = match self.projection {
            Projection::Perspective { fov_y_deg } => {
                if !(MIN_FOV_DEG..180.0).contains(&fov_y_deg) {
                    return Err(Error::param(
                        "fov",
                        format!(
                            "{fov_y_deg} degrees is outside [{MIN_FOV_DEG}, 180): narrower fields \
                             of view put the camera so far away that the GPU methods' f32 \
                             geometry loses the volume (use an orthographic camera instead)"
                        ),
                    ));
                }
                let half = (0.5 * fov_y_deg.to_radians()).tan();
                let half_min = half * aspect.min(1.0);
                // The bounding sphere touches the narrower side of the frustum.
                let d = radius * (1.0 + half_min * half_min).sqrt() / half_min;
                (true, half, d)
            }
            Projection::Orthographic { height } => {
                let h = height.unwrap_or(2.0 * radius / aspect.min(1.0));
                if !(h.is_finite() && h > 0.0) {
                    return Err(Error::param(
                        "ortho height",
                        format!("{h} must be positive"),
                    ));
                }
                (false, 0.5 * h, 2.0 * radius)
            }
        };
        let mut distance = self.distance.unwrap_or(fit_distance);
        if !(distance.is_finite() && distance >= 0.0) {
            return Err(Error::param("distance", format!("{distance} must be >= 0")));
        }
        if !perspective {
            // An orthographic image does not depend on how far back the eye stands once the
            // volume's bounding sphere lies wholly in front of it: stand at most that far, so
            // that f32 geometry keeps its precision (issue 37: at 1e9 every GPU method drew
            // nothing).
            distance = distance.min(2.0 * radius + self.target.length());
        }
        let near = self.near.unwrap_or(1e-3 * radius);
        if !(near.is_finite() && near > 0.0) {
            return Err(Error::param("near", format!("{near} must be positive")));
        }
        let eye = self.target - forward * distance;
        let far = (distance + 2.0 * radius).max(near * 2.0);
        let view = DMat4::look_to_rh(eye, forward, up);
        let proj = if perspective {
            DMat4::perspective_rh(2.0 * half_height.atan(), aspect, near, far)
        } else {
            let hw = half_height * aspect;
            DMat4::orthographic_rh(-hw, hw, -half_height, half_height, near, far)
        };
        let view_proj = proj * view;
        Ok(CameraFrame {
            eye,
            forward,
            right,
            up,
            view,
            proj,
            view_proj,
            inv_view_proj: view_proj.inverse(),
            near,
            far,
            perspective,
            half_height,
            aspect,
            width,
            height,
            mirrored: false,
        })
    }
}

impl CameraFrame {
    /// The frame carried from the world frame into the box frame, where the renderers work:
    /// `world_from_box` is the volume's [`world_from_box`](crate::Volume::world_from_box), a
    /// rotation or a rotation and a reflection. Under a reflection the image is the same but
    /// the box's faces wind the other way on screen ([`CameraFrame::mirrored`]).
    pub fn in_box_frame(self, world_from_box: DMat3) -> CameraFrame {
        if world_from_box == DMat3::IDENTITY {
            return self;
        }
        let box_from_world = world_from_box.transpose();
        let m = DMat4::from_mat3(world_from_box);
        let view = self.view * m;
        let view_proj = self.proj * view;
        CameraFrame {
            eye: box_from_world * self.eye,
            forward: box_from_world * self.forward,
            right: box_from_world * self.right,
            up: box_from_world * self.up,
            view,
            view_proj,
            inv_view_proj: view_proj.inverse(),
            mirrored: self.mirrored ^ (world_from_box.determinant() < 0.0),
            ..self
        }
    }

    /// The frame in coordinates whose origin is `origin` of these (`p' = p - origin`): a
    /// cropped scene's box frame is the whole volume's moved to the crop's centre.
    pub fn moved_origin(self, origin: DVec3) -> CameraFrame {
        if origin == DVec3::ZERO {
            return self;
        }
        let view = self.view * DMat4::from_translation(origin);
        let view_proj = self.proj * view;
        CameraFrame {
            eye: self.eye - origin,
            view,
            view_proj,
            inv_view_proj: view_proj.inverse(),
            ..self
        }
    }

    /// The ray through a point of the image given in pixels (`(0, 0)` the top-left corner,
    /// `(x + 0.5, y + 0.5)` the centre of pixel `(x, y)`). It starts on the near plane.
    pub fn ray(&self, px: f64, py: f64) -> Ray {
        let nx = 2.0 * px / f64::from(self.width) - 1.0;
        let ny = 1.0 - 2.0 * py / f64::from(self.height);
        self.ray_ndc(nx, ny)
    }

    /// The ray through normalized device coordinates `(nx, ny)` in `[-1, 1]`, y up.
    pub fn ray_ndc(&self, nx: f64, ny: f64) -> Ray {
        let sx = nx * self.half_height * self.aspect;
        let sy = ny * self.half_height;
        if self.perspective {
            let d = (self.forward + self.right * sx + self.up * sy).normalize();
            // The near plane is at distance `near` along forward.
            let t = self.near / d.dot(self.forward);
            Ray {
                origin: self.eye + d * t,
                dir: d,
            }
        } else {
            Ray {
                origin: self.eye + self.right * sx + self.up * sy + self.forward * self.near,
                dir: self.forward,
            }
        }
    }

    /// The pixel's ray as an affine function of its framebuffer position, `(r0, dx, dy)` with
    /// `r(px, py) = r0 + px dx + py dy`: the ray's origin on the near plane (orthographic) or
    /// its unnormalised direction `forward + across` (perspective), in world units, from the
    /// terms of [`CameraFrame::ray`]. Shaders rebuild each pixel's ray from these with no
    /// division.
    pub fn pixel_ray_affine(&self) -> (DVec3, DVec3, DVec3) {
        let half_w = self.half_height * self.aspect;
        let half_h = self.half_height;
        let per_px = self.right * (2.0 * half_w / f64::from(self.width));
        let per_py = -self.up * (2.0 * half_h / f64::from(self.height));
        let corner = -self.right * half_w + self.up * half_h;
        if self.perspective {
            (self.forward + corner, per_px, per_py)
        } else {
            (self.eye + corner + self.forward * self.near, per_px, per_py)
        }
    }

    /// The largest `1 / cos` of the angle between a pixel's ray and `forward` (at the image's
    /// corners): 1 under orthographic projection. A slab of depth `s` along `forward` is at
    /// most `s` times this long along any ray of the image.
    pub fn max_inv_cos(&self) -> f64 {
        if self.perspective {
            let half_w = self.half_height * self.aspect;
            (1.0 + half_w * half_w + self.half_height * self.half_height).sqrt()
        } else {
            1.0
        }
    }

    /// Projects a world point to pixel coordinates and depth in `[0, 1]`.
    pub fn project(&self, p: DVec3) -> DVec3 {
        let c = self.view_proj * DVec4::new(p.x, p.y, p.z, 1.0);
        let n = c.truncate() / c.w;
        DVec3::new(
            (n.x + 1.0) * 0.5 * f64::from(self.width),
            (1.0 - n.y) * 0.5 * f64::from(self.height),
            n.z,
        )
    }

    /// Direction that decides slice orientation: `forward` under both projections.
    pub fn view_dir(&self) -> DVec3 {
        self.forward
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions() {
        let f = Camera::orbit(0.0, 0.0).frame(1.0, 4, 4).unwrap();
        assert!((f.eye.normalize() - DVec3::Z).length() < 1e-12);
        assert!((f.forward + DVec3::Z).length() < 1e-12);
        assert!((f.up - DVec3::Y).length() < 1e-12);
        let f = Camera::orbit(90.0, 0.0).frame(1.0, 4, 4).unwrap();
        assert!((f.eye.normalize() - DVec3::X).length() < 1e-12);
        let f = Camera::orbit(0.0, 90.0).frame(1.0, 4, 4).unwrap();
        assert!((f.eye.normalize() - DVec3::Y).length() < 1e-12);
        assert!(f.up.is_finite());
    }

    #[test]
    fn rays_match_matrices() {
        for cam in [
            Camera::orbit(33.0, -17.0),
            Camera::orbit(-120.0, 60.0).with_perspective(50.0),
        ] {
            let f = cam.frame(2.0, 64, 48).unwrap();
            for (px, py) in [(0.5, 0.5), (31.5, 20.5), (63.5, 47.5)] {
                let r = f.ray(px, py);
                let p = f.project(r.origin + r.dir * 1.3);
                assert!((p.x - px).abs() < 1e-9 && (p.y - py).abs() < 1e-9, "{p:?}");
                let o = f.project(r.origin);
                assert!(o.z.abs() < 1e-9, "origin on the near plane: {o:?}");
            }
        }
    }
}
