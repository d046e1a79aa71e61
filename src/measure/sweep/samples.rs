//! What counts as a sample: the analytic counts of each method's fragments or ray steps.

use super::*;

/// Slices the view-aligned slicer draws for `scene` seen through `cam` at spacing `h`.
pub fn view_slice_count(scene: &Scene, cam: &CameraFrame, h: f64) -> Result<u32> {
    let mut g = ProxyGeometry::new();
    g.build(&SliceSetup::for_sample_distance(scene.volume(), cam, h))?;
    Ok(g.slices().len() as u32)
}

fn projected_area(cam: &CameraFrame, poly: &[DVec3]) -> f64 {
    let p: Vec<DVec3> = poly.iter().map(|&v| cam.project(v)).collect();
    let mut a = 0.0;
    for i in 0..p.len() {
        let (q, r) = (p[i], p[(i + 1) % p.len()]);
        a += q.x * r.y - r.x * q.y;
    }
    // Not clipped to the image: the orbit camera frames the volume's bounding sphere, so the
    // sweep's polygons lie inside it.
    0.5 * a.abs()
}

/// Fragments of view-aligned slicing: the summed pixel area of the projected proxy polygons.
pub fn view_fragments(scene: &Scene, cam: &CameraFrame, h: f64) -> Result<f64> {
    let mut g = ProxyGeometry::new();
    g.build(&SliceSetup::for_sample_distance(scene.volume(), cam, h))?;
    Ok((0..g.slices().len())
        .map(|i| projected_area(cam, g.polygon(i)))
        .sum())
}

/// Fragments of axis-aligned slicing: the summed pixel area of the projected slice quads of
/// the stack [`axis_aligned::Stack::Auto`] picks, placed as the renderer places them (its slice
/// list at the default options).
pub fn axis_fragments(scene: &Scene, cam: &CameraFrame, h: f64) -> f64 {
    let v = scene.volume();
    let dir = selection_direction(cam);
    let axis = Axis::of_direction(dir);
    let a = axis.index();
    let (u, w) = axis.layer_axes();
    let (lo, hi) = (v.box_min(), v.box_max());
    let slices = axis_aligned::slice_list(v, axis, dir[a], h, &AxisAlignedOptions::default());
    slices
        .iter()
        .map(|s| {
            let corner = |cu: f64, cw: f64| {
                let mut q = DVec3::ZERO;
                q[a] = f64::from(s[0]);
                q[u] = cu;
                q[w] = cw;
                q
            };
            let quad = [
                corner(lo[u], lo[w]),
                corner(hi[u], lo[w]),
                corner(hi[u], hi[w]),
                corner(lo[u], hi[w]),
            ];
            projected_area(cam, &quad)
        })
        .sum()
}

/// Ray steps of a ray caster that marches every step: per pixel, `ceil(chord / h)` for the
/// part of its ray inside the box (from the near plane on).
pub fn ray_steps(scene: &Scene, cam: &CameraFrame, h: f64) -> f64 {
    let v = scene.volume();
    let (lo, hi) = (v.box_min(), v.box_max());
    (0..cam.height)
        .into_par_iter()
        .map(|y| {
            let mut n = 0.0;
            for x in 0..cam.width {
                let ray = cam.ray(f64::from(x) + 0.5, f64::from(y) + 0.5);
                if let Some((t_in, t_out)) = ray_box(&ray, lo, hi) {
                    let t0 = t_in.max(0.0);
                    if t_out > t0 {
                        n += (((t_out - t0) / h) * (1.0 - 1e-12)).ceil();
                    }
                }
            }
            n
        })
        .sum()
}
