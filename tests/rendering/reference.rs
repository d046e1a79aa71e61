//! The CPU reference against closed forms: a constant box (exact), a z-layered slab against an
//! independent Gauss-Legendre quadrature of the continuous integral (O(h^2) convergence), and
//! the awkward rays: camera inside, camera on the surface, grazing, edges, corners.
//!
//! Run with `--nocapture` to see the measured errors.

use crate::common::harness::{cpu, note, Test};

use glam::DVec3;
use volslice::methods::reference::{integrate_ray, ray_box, ReferenceOptions, ReferenceRenderer};
use volslice::scene::camera::{Camera, Ray};
use volslice::scene::phantom::{slab_with_profile, Phantom};
use volslice::{ControlPoint, FrameSpec, Light, Method, Renderer, Scene, TransferFunction, Volume};

fn constant_tf(color: [f64; 3], opacity: f64, d0: Option<f64>) -> TransferFunction {
    let p = |value| ControlPoint {
        value,
        color,
        opacity,
    };
    TransferFunction::new(vec![p(0.0), p(2.0)], d0).unwrap()
}

/// Chord length of the part of the ray with `t >= 0` inside the box, computed from face hits
/// (independently of `ray_box`'s slab method).
fn chord(ray: &Ray, bmin: DVec3, bmax: DVec3) -> f64 {
    let mut ts = Vec::new();
    for a in 0..3 {
        if ray.dir[a] == 0.0 {
            continue;
        }
        for plane in [bmin[a], bmax[a]] {
            let t = (plane - ray.origin[a]) / ray.dir[a];
            let p = ray.origin + ray.dir * t;
            let inside = (0..3)
                .filter(|&b| b != a)
                .all(|b| p[b] >= bmin[b] - 1e-9 && p[b] <= bmax[b] + 1e-9);
            if inside {
                ts.push(t);
            }
        }
    }
    if ts.len() < 2 {
        return 0.0;
    }
    let lo = ts.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (hi - lo.max(0.0)).max(0.0)
}

/// `1 - (1 - a)^(l / d0)` in a stable form.
fn box_alpha(a: f64, l: f64, d0: f64) -> f64 {
    -((l / d0) * (-a).ln_1p()).exp_m1()
}

fn rel_err(got: f64, want: f64) -> f64 {
    if want == 0.0 {
        got.abs()
    } else {
        ((got - want) / want).abs()
    }
}

fn constant_box_is_exact_for_every_ray() {
    // Anisotropic box 8 x 9 x 7 world units, constant value 1.
    let volume = slab_with_profile([8, 6, 10], [1.0, 1.5, 0.7], |_| 1.0).unwrap();
    let (a, d0, color) = (0.3, 1.3, [0.8, 0.5, 0.2]);
    let tf = constant_tf(color, a, Some(d0));
    let (bmin, bmax) = (volume.box_min(), volume.box_max());
    let scene0 = Scene::new(volume, tf);
    let cameras = [
        Camera::orbit(0.0, 0.0),
        Camera::orbit(37.0, 23.0),
        Camera::orbit(-71.0, -58.0),
        Camera::orbit(135.0, 90.0),
        Camera::orbit(20.0, 10.0).with_perspective(50.0),
        Camera::orbit(-160.0, 45.0).with_perspective(80.0),
        // Eye inside the box, off-centre.
        Camera::orbit(30.0, 15.0)
            .with_perspective(100.0)
            .with_distance(2.0),
    ];
    let (w, h) = (17, 13);
    let mut worst = 0.0f64;
    let mut hits = 0;
    for cam in cameras {
        let scene = scene0.clone().with_camera(cam);
        // A step that does not divide the chords, so the shortened last segment is exercised.
        let spec = FrameSpec::new(w, h).with_sample_distance(0.37);
        let frame = ReferenceRenderer::new().render(&scene, &spec).unwrap();
        let cf = scene.camera_frame(w, h).unwrap();
        for y in 0..h {
            for x in 0..w {
                let ray = cf.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let want = box_alpha(a, chord(&ray, bmin, bmax), d0);
                let got = frame.image.get(x, y);
                // The image is f32: 6e-8 relative rounding, plus 1e-7 absolute slack for
                // alphas near 0 (corner chords).
                let e = (f64::from(got[3]) - want).abs();
                assert!(
                    e <= 2e-7 * want + 1e-7,
                    "{cam:?} ({x},{y}): {} vs {want}",
                    got[3]
                );
                for c in 0..3 {
                    let ec = (f64::from(got[c]) - color[c] * want).abs();
                    assert!(ec <= 2e-7 * want + 1e-7, "{cam:?} ({x},{y}) channel {c}");
                }
                // In f64, per ray: the relative error the brief asks about.
                if want > 1e-6 {
                    hits += 1;
                    let (c64, a64) = integrate_ray(&scene, &ray, 0.37);
                    worst = worst.max(rel_err(a64, want));
                    for c in 0..3 {
                        worst = worst.max(rel_err(c64[c], color[c] * want));
                    }
                }
            }
        }
    }
    note!("constant box: {hits} rays, worst f64 relative error {worst:.2e}");
    // Measured ~1e-15 (rounding in ~30 products of exp(-sigma dt)); 1e-12 leaves room.
    assert!(worst < 1e-12, "worst relative error {worst}");
    assert!(hits > 500, "too few rays hit the box: {hits}");
}

/// Gauss-Legendre nodes and weights on [-1, 1].
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (1..=n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 - 0.25) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let k = k as f64;
                    let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// The continuous emission-absorption integral along a ray through a z-only slab at angle
/// `theta` from the z axis, entering at the top face: `B = int c sigma exp(-tau) ds`,
/// `A = 1 - exp(-tau(S))`, with the scalar the piecewise-linear interpolation of the voxel
/// values along z (clamped beyond the outer centres), as trilinear sampling makes it.
/// Integrated piece by piece between every kink (voxel centres, transfer-function points)
/// with `n`-point Gauss-Legendre, nested for the inner optical depth.
fn exact_slab(volume: &Volume, tf: &TransferFunction, theta: f64, n: usize) -> ([f64; 3], f64) {
    let nz = volume.dims()[2];
    let sz = volume.spacing().z;
    let ztop = volume.box_max().z;
    let zbot = volume.box_min().z;
    let zc: Vec<f64> = (0..nz).map(|k| zbot + (f64::from(k) + 0.5) * sz).collect();
    let fv: Vec<f64> = (0..nz).map(|k| volume.voxel(0, 0, k)).collect();
    let value = |z: f64| -> f64 {
        if z <= zc[0] {
            return fv[0];
        }
        if z >= zc[nz as usize - 1] {
            return fv[nz as usize - 1];
        }
        let g = (z - zc[0]) / sz;
        let k = (g.floor() as usize).min(nz as usize - 2);
        let f = g - k as f64;
        fv[k] + (fv[k + 1] - fv[k]) * f
    };
    let d0 = tf.opacity_unit_distance().unwrap_or(volume.min_spacing());
    let cos = theta.cos();
    // s = distance along the ray from the top face.
    let z_of = |s: f64| ztop - s * cos;
    let sigma = |s: f64| volslice::scene::optics::extinction(tf.eval(value(z_of(s))).1, d0);
    let color = |s: f64| tf.eval(value(z_of(s))).0;
    // Kinks in z: faces, voxel centres, and where the linear pieces cross a TF point.
    let mut zs = vec![ztop, zbot];
    zs.extend(&zc);
    for k in 0..nz as usize - 1 {
        for p in tf.points() {
            let (a, b) = (fv[k], fv[k + 1]);
            if (a - p.value) * (b - p.value) < 0.0 {
                zs.push(zc[k] + sz * (p.value - a) / (b - a));
            }
        }
    }
    let mut ss: Vec<f64> = zs
        .into_iter()
        .filter(|z| *z >= zbot && *z <= ztop)
        .map(|z| (ztop - z) / cos)
        .collect();
    ss.sort_by(f64::total_cmp);
    ss.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    let gl = gauss_legendre(n);
    let integrate = |a: f64, b: f64, f: &dyn Fn(f64) -> f64| -> f64 {
        let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
        gl.iter().map(|(x, w)| w * f(m + r * x)).sum::<f64>() * r
    };
    let mut tau = 0.0;
    let mut b_acc = [0.0; 3];
    for win in ss.windows(2) {
        let (sa, sb) = (win[0], win[1]);
        for (ch, acc) in b_acc.iter_mut().enumerate() {
            *acc += integrate(sa, sb, &|s| {
                let inner = integrate(sa, s, &sigma);
                color(s)[ch] * sigma(s) * (-(tau + inner)).exp()
            });
        }
        tau += integrate(sa, sb, &sigma);
    }
    (b_acc, -(-tau).exp_m1())
}

/// The slab test scene. `smooth`: a two-point transfer function (no kinks inside the data
/// range, so the only kinks of the integrand are the voxel centres); otherwise the slab
/// phantom's own, with a kink at 0.5.
fn slab_scene(smooth: bool) -> Scene {
    // 16 voxels along z; x and y so wide (spacing 1000) that oblique rays leave through the
    // bottom face. The field is constant in x and y, so their spacing changes nothing else.
    let volume = slab_with_profile([2, 2, 16], [1000.0, 1000.0, 1.0], |z| {
        volslice::scene::phantom::slab_profile(z / 8.0)
    })
    .unwrap();
    let tf = if smooth {
        TransferFunction::new(
            vec![
                ControlPoint {
                    value: 0.0,
                    color: [0.2, 0.3, 1.0],
                    opacity: 0.0,
                },
                ControlPoint {
                    value: 1.0,
                    color: [1.0, 0.6, 0.1],
                    opacity: 0.3,
                },
            ],
            None,
        )
        .unwrap()
    } else {
        Phantom::Slab.transfer_function()
    };
    Scene::new(volume, tf)
}

fn slab_ray(scene: &Scene, theta: f64) -> Ray {
    let dir = DVec3::new(0.0, theta.sin(), -theta.cos());
    let z = scene.volume().extent().z;
    Ray {
        origin: -dir * (3.0 * z / theta.cos()),
        dir,
    }
}

fn max_rel(got: ([f64; 3], f64), want: ([f64; 3], f64)) -> f64 {
    let mut e = rel_err(got.1, want.1);
    for c in 0..3 {
        e = e.max(rel_err(got.0[c], want.0[c]));
    }
    e
}

fn quadrature_is_converged() {
    let scene = slab_scene(false);
    for deg in [0.0f64, 80.0] {
        let t = deg.to_radians();
        let a = exact_slab(scene.volume(), scene.transfer_function(), t, 16);
        let b = exact_slab(scene.volume(), scene.transfer_function(), t, 32);
        let e = max_rel(a, b);
        note!("quadrature at {deg} deg: 16 vs 32 points differ by {e:.1e}; exact = {b:?}");
        // Each piece is analytic, so Gauss-Legendre converges exponentially: measured ~1e-15.
        assert!(e < 1e-12, "{e}");
    }
}

fn slab_converges_to_the_exact_integral_at_second_order() {
    for smooth in [true, false] {
        let scene = slab_scene(smooth);
        let tf_name = if smooth {
            "two-point TF"
        } else {
            "slab phantom TF"
        };
        for deg in [0.0f64, 30.0, 60.0, 80.0] {
            let theta = deg.to_radians();
            let exact = exact_slab(scene.volume(), scene.transfer_function(), theta, 24);
            let ray = slab_ray(&scene, theta);
            // The ray must cross the slab top to bottom.
            let (t0, t1) =
                ray_box(&ray, scene.volume().box_min(), scene.volume().box_max()).unwrap();
            let chord = scene.volume().extent().z / theta.cos();
            assert!((t1 - t0 - chord).abs() < 1e-9 * chord);
            // Steps whose z projection is half a voxel / 2^m: segment ends land on the voxel
            // centres, where the interpolated profile has kinks.
            let aligned: Vec<(f64, f64)> = (0..9)
                .map(|m| {
                    let h = 0.5 / f64::from(1u32 << m) / theta.cos();
                    (h, max_rel(integrate_ray(&scene, &ray, h), exact))
                })
                .collect();
            // Steps unrelated to the voxel centres: segments straddling kinks add an h^2 term
            // whose constant depends on where the kinks fall, so consecutive ratios wander.
            let unaligned: Vec<(f64, f64)> = (0..5)
                .map(|m| {
                    let h = 0.37 / f64::from(1u32 << m);
                    (h, max_rel(integrate_ray(&scene, &ray, h), exact))
                })
                .collect();
            let show = |v: &[(f64, f64)]| {
                v.iter()
                    .enumerate()
                    .map(|(i, (h, e))| {
                        let r = if i > 0 {
                            format!(" (/{:.2})", v[i - 1].1 / e)
                        } else {
                            String::new()
                        };
                        format!(" h={h:.4}: {e:.2e}{r}")
                    })
                    .collect::<String>()
            };
            note!(
                "slab, {tf_name}, {deg:>2} deg, aligned:  {}",
                show(&aligned)
            );
            note!(
                "slab, {tf_name}, {deg:>2} deg, unaligned:{}",
                show(&unaligned)
            );
            if smooth {
                for w in aligned.windows(2) {
                    let ratio = w[0].1 / w[1].1;
                    // O(h^2): halving h divides the error by 4; measured 3.9-4.1.
                    assert!(
                        (3.6..4.4).contains(&ratio),
                        "{deg} deg, h {}: ratio {ratio}",
                        w[1].0
                    );
                }
            }
            // Bounds from the printout (measured on this scene, f64, any machine) with ~3x room.
            // Two-point TF: 3.0e-3 at h = 0.5 voxel along z, 1.2e-8..7e-7 at 1/128 voxel.
            // Phantom TF (kink at 0.5 straddled by segments): 1.4e-2 and ~4e-6.
            let (first, at_128th) = if smooth { (1e-2, 1e-6) } else { (5e-2, 2e-5) };
            assert!(aligned[0].1 < first, "{deg} deg: {:?}", aligned[0]);
            assert!(aligned[7].1 < at_128th, "{deg} deg: {:?}", aligned[7]);
        }
    }
}

fn camera_inside_and_on_the_surface() {
    // A constant 8^3 box; the eye at the centre, off-centre, and exactly on the +z face.
    let volume = slab_with_profile([8, 8, 8], [1.0; 3], |_| 1.0).unwrap();
    let (bmin, bmax) = (volume.box_min(), volume.box_max());
    let (a, color) = (0.2, [1.0, 0.5, 0.25]);
    let base = Scene::new(volume, constant_tf(color, a, None));
    let cases = [
        (
            "eye at the centre",
            Camera::orbit(0.0, 0.0)
                .with_perspective(90.0)
                .with_distance(0.0),
        ),
        (
            "eye off-centre",
            Camera::orbit(40.0, -30.0)
                .with_perspective(120.0)
                .with_distance(2.5),
        ),
        (
            "eye on the +z face",
            Camera::orbit(0.0, 0.0)
                .with_perspective(90.0)
                .with_distance(4.0),
        ),
        (
            "ortho, near plane inside",
            Camera {
                near: Some(2.0 * base.volume().bounding_radius() - 1.0),
                ..Camera::orbit(10.0, 5.0)
            },
        ),
    ];
    for (name, cam) in cases {
        let scene = base.clone().with_camera(cam);
        let (w, h) = (9, 7);
        let img = ReferenceRenderer::new()
            .render(&scene, &FrameSpec::new(w, h).with_sample_distance(0.3))
            .unwrap()
            .image;
        assert!(img.is_finite(), "{name}");
        let cf = scene.camera_frame(w, h).unwrap();
        let mut worst = 0.0f64;
        for y in 0..h {
            for x in 0..w {
                let ray = cf.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let want = box_alpha(a, chord(&ray, bmin, bmax), 1.0);
                let (c, got) = integrate_ray(&scene, &ray, 0.3);
                worst = worst
                    .max(rel_err(got, want))
                    .max(rel_err(c[2], 0.25 * want));
                // f32 image: relative rounding ~6e-8.
                assert!((f64::from(img.get(x, y)[3]) - want).abs() <= 2e-7 * want + 1e-7);
            }
        }
        note!("{name}: worst relative error {worst:.2e}");
        // Measured ~1e-15: the chord starts at the near plane and the box math is exact.
        assert!(worst < 1e-12, "{name}: {worst}");
        // The centre pixel sees something: the camera is inside or on the box.
        assert!(img.get(w / 2, h / 2)[3] > 0.1, "{name}");
    }
}

fn grazing_edge_and_corner_rays() {
    let volume = slab_with_profile([4, 6, 8], [1.0; 3], |_| 1.0).unwrap();
    let (bmin, bmax) = (volume.box_min(), volume.box_max());
    let a = 0.25;
    let scene = Scene::new(volume, constant_tf([1.0; 3], a, None));
    let full_z = box_alpha(a, 8.0, 1.0);
    let cases: [(&str, DVec3, DVec3, f64); 7] = [
        // In the plane of the +y face, along -z: inside (boundary included), full chord.
        (
            "along a face",
            DVec3::new(0.3, bmax.y, 10.0),
            -DVec3::Z,
            full_z,
        ),
        // Along the edge x = max, y = max.
        (
            "along an edge",
            DVec3::new(bmax.x, bmax.y, 10.0),
            -DVec3::Z,
            full_z,
        ),
        // Just outside the face: misses.
        (
            "just outside",
            DVec3::new(0.3, bmax.y + 1e-9, 10.0),
            -DVec3::Z,
            0.0,
        ),
        // Through a corner only: touches, zero chord.
        (
            "through a corner",
            DVec3::new(bmax.x + 1.0, bmax.y + 1.0, bmax.z - 1.0),
            DVec3::new(-1.0, -1.0, 1.0).normalize(),
            0.0,
        ),
        // Across an edge diagonally (touching it): zero chord.
        (
            "across an edge",
            DVec3::new(bmax.x + 1.0, 0.0, bmax.z - 1.0),
            DVec3::new(-1.0, 0.0, 1.0).normalize(),
            0.0,
        ),
        // Along the box diagonal: chord = diagonal.
        (
            "main diagonal",
            bmax * 2.0,
            (bmin - bmax).normalize(),
            box_alpha(a, (bmax - bmin).length(), 1.0),
        ),
        // Starting inside, pointing out through a face, nearly tangent.
        (
            "inside, nearly tangent",
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 1e-12, 0.0).normalize(),
            box_alpha(a, bmax.x, 1.0),
        ),
    ];
    for (name, origin, dir, want) in cases {
        let ray = Ray { origin, dir };
        let (c, got) = integrate_ray(&scene, &ray, 0.5);
        note!("{name}: alpha {got:.15} (want {want:.15})");
        assert!(got.is_finite() && c.iter().all(|v| v.is_finite()), "{name}");
        assert!(
            (got - want).abs() <= 1e-12 * want.max(1e-300) + 1e-15,
            "{name}: {got} vs {want}"
        );
        if want > 0.0 {
            // The face-hit chord agrees (it is what the other tests rely on).
            assert!(
                (box_alpha(a, chord(&ray, bmin, bmax), 1.0) - want).abs() < 1e-12,
                "{name}"
            );
        }
    }
}

fn no_nan_anywhere() {
    // Opaque points (sigma = inf), shading on a constant volume (zero gradient), the CT phantom
    // shaded, perspective from inside, and an opaque wall.
    let opaque = Scene::new(
        slab_with_profile([6, 6, 6], [1.0; 3], |_| 1.0).unwrap(),
        constant_tf([0.5; 3], 1.0, None),
    )
    .with_light(Some(Light::default()));
    let ct = Scene::new(
        Phantom::Ct.volume(24).unwrap(),
        Phantom::Ct.transfer_function(),
    )
    .with_light(Some(Light::default()));
    let ml = Scene::new(
        Phantom::MarschnerLobb.volume(20).unwrap(),
        Phantom::MarschnerLobb.transfer_function(),
    )
    .with_light(Some(Light::default()));
    for (name, scene) in [("opaque", opaque), ("ct", ct), ("marschner-lobb", ml)] {
        for cam in [
            Camera::orbit(0.0, 0.0),
            Camera::orbit(33.0, 90.0),
            Camera::orbit(-45.0, -90.0).with_perspective(60.0),
            Camera::orbit(10.0, 10.0)
                .with_perspective(100.0)
                .with_distance(0.0),
        ] {
            let s = scene.clone().with_camera(cam);
            let img = ReferenceRenderer::new()
                .render(&s, &FrameSpec::new(12, 10))
                .unwrap()
                .image;
            assert!(img.is_finite(), "{name} {cam:?}");
            for p in img.pixels() {
                assert!((0.0..=1.0).contains(&p[3]), "{name}: alpha {}", p[3]);
            }
        }
    }
    // The opaque box seen from outside: alpha 1 exactly, colour = shaded colour of the front.
    let scene = Scene::new(
        slab_with_profile([6, 6, 6], [1.0; 3], |_| 1.0).unwrap(),
        constant_tf([0.5; 3], 1.0, None),
    );
    let ray = Ray {
        origin: DVec3::new(0.0, 0.0, 10.0),
        dir: -DVec3::Z,
    };
    let (c, a) = integrate_ray(&scene, &ray, 0.5);
    assert_eq!(a, 1.0);
    assert!((c[0] - 0.5).abs() < 1e-15);
}

fn shading_matches_the_headlight_formula_on_a_slab() {
    // z-only linear ramp: gradient (0, 0, slope) everywhere inside; a constant TF opacity, so
    // every segment has the same shaded colour and the composite is colour * alpha.
    let volume = slab_with_profile([4, 4, 10], [50.0, 50.0, 1.0], |z| 5.0 + 0.1 * z).unwrap();
    let tf = TransferFunction::new(
        vec![
            ControlPoint {
                value: 0.0,
                color: [0.6, 0.4, 0.2],
                opacity: 0.1,
            },
            ControlPoint {
                value: 10.0,
                color: [0.6, 0.4, 0.2],
                opacity: 0.1,
            },
        ],
        None,
    )
    .unwrap();
    let light = Light::default();
    let scene = Scene::new(volume, tf).with_light(Some(light));
    let theta = 35f64.to_radians();
    let dir = DVec3::new(theta.sin(), 0.0, -theta.cos());
    // The gradient is (0, 0, g) with g > 0 at every sample (smaller within a voxel of the
    // faces, where clamping flattens the central difference, but never zero or tilted).
    let ray = Ray {
        origin: DVec3::new(0.0, 0.0, 3.0),
        dir,
    };
    let (c, a) = integrate_ray(&scene, &ray, 0.25);
    let ndotl = theta.cos();
    let k = light.ambient + light.diffuse * ndotl;
    let spec = light.specular * ndotl.powf(light.shininess);
    let want = [0.6 * k + spec, 0.4 * k + spec, 0.2 * k + spec];
    for ch in 0..3 {
        let got = c[ch] / a;
        note!("shaded channel {ch}: {got:.15} want {:.15}", want[ch]);
        // Direction is exact in f64; measured ~1e-15.
        assert!(
            (got - want[ch]).abs() < 1e-12,
            "channel {ch}: {got} vs {}",
            want[ch]
        );
    }
}

fn renderer_interface_and_errors() {
    let p = Phantom::Sphere;
    let scene = Scene::new(p.volume(16).unwrap(), p.transfer_function());
    let mut r = ReferenceRenderer::new();
    assert_eq!(r.method(), Method::Reference);
    assert_eq!(r.gpu_memory_bytes(), 0);
    let f = r.render(&scene, &FrameSpec::new(10, 6)).unwrap();
    assert_eq!((f.image.width(), f.image.height()), (10, 6));
    assert_eq!(f.stats.gpu_memory_bytes, 0);
    assert!(f.stats.timing.gpu.is_none());
    assert!(r.render(&scene, &FrameSpec::new(0, 6)).is_err());
    assert!(r
        .render(&scene, &FrameSpec::new(4, 4).with_sample_distance(0.0))
        .is_err());
    assert!(r
        .render(&scene, &FrameSpec::new(4, 4).with_sample_distance(f64::NAN))
        .is_err());
    assert!(r.render(&scene, &FrameSpec::new(100_000, 100_000)).is_err());
    assert!(ReferenceRenderer::with_options(ReferenceOptions {
        early_termination: Some(1.5),
        ..ReferenceOptions::default()
    })
    .is_err());
    // Early termination at 0.99 changes alpha by at most 0.01.
    let mut et = ReferenceRenderer::with_options(ReferenceOptions {
        early_termination: Some(0.99),
        ..ReferenceOptions::default()
    })
    .unwrap();
    let g = et.render(&scene, &FrameSpec::new(10, 6)).unwrap();
    for (a, b) in f.image.pixels().iter().zip(g.image.pixels()) {
        assert!((a[3] - b[3]).abs() <= 0.0100001);
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(constant_box_is_exact_for_every_ray),
        cpu!(quadrature_is_converged),
        cpu!(slab_converges_to_the_exact_integral_at_second_order),
        cpu!(camera_inside_and_on_the_surface),
        cpu!(grazing_edge_and_corner_rays),
        cpu!(no_nan_anywhere),
        cpu!(shading_matches_the_headlight_formula_on_a_slab),
        cpu!(renderer_interface_and_errors),
    ]
}
