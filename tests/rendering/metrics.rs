//! Image metrics against known values.

use crate::common::harness::{cpu, note, Test};

use volslice::measure::metrics::{compare, compare_all, error_map, heat_map, ssim_map, Mask};
use volslice::Image;

fn pattern(w: u32, h: u32) -> Image {
    let mut img = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let a = ((x * 7 + y * 13) % 17) as f32 / 16.0;
            img.set(x, y, [0.25 * a, 0.5 * a, 0.75 * a, a]);
        }
    }
    img
}

fn identical_images() {
    let a = pattern(23, 17);
    let m = compare_all(&a, &a).unwrap();
    note!("identical: {m}");
    assert_eq!(m.pixels, 23 * 17);
    assert_eq!(m.rmse_color, 0.0);
    assert_eq!(m.rmse_alpha, 0.0);
    assert_eq!(m.max_abs_color, 0.0);
    assert_eq!(m.mean_abs_alpha, 0.0);
    assert_eq!(m.psnr_color, f64::INFINITY);
    assert_eq!(m.psnr_alpha, f64::INFINITY);
    assert!((m.ssim - 1.0).abs() < 1e-12, "{}", m.ssim);
    assert!((m.ssim_alpha - 1.0).abs() < 1e-12);
    assert!(error_map(&a, &a).unwrap().iter().all(|e| *e == 0.0));
}

fn constant_offset_gives_exact_errors() {
    let a = pattern(20, 10);
    let mut b = a.clone();
    // Dyadic values and offsets: every sum and difference is exact in f32.
    let d = [0.125f32, -0.25, 0.0, 0.5];
    for p in b.pixels_mut() {
        for c in 0..4 {
            p[c] += d[c];
        }
    }
    let m = compare_all(&a, &b).unwrap();
    note!("offset: {m}");
    let want_rmse_c = ((0.125f64.powi(2) + 0.25f64.powi(2)) / 3.0).sqrt();
    assert!((m.rmse_color - want_rmse_c).abs() < 1e-12);
    assert!((m.rmse_alpha - 0.5).abs() < 1e-12);
    assert!((m.max_abs_color - 0.25).abs() < 1e-12);
    assert!((m.mean_abs_color - 0.375 / 3.0).abs() < 1e-12);
    assert!((m.psnr_alpha - (-10.0 * 0.25f64.log10())).abs() < 1e-9);
    assert!(m.ssim < 1.0 && m.ssim_alpha < 1.0);
    assert!(error_map(&a, &b).unwrap().iter().all(|e| *e == 0.5));
    // A mask changes nothing for a uniform error, except the count.
    let half = Mask::from_fn(20, 10, |x, _| x < 10);
    let mh = compare(&a, &b, &half).unwrap();
    assert_eq!(mh.pixels, 100);
    assert!((mh.rmse_alpha - 0.5).abs() < 1e-12);
}

fn masks_locate_errors() {
    // Reference: an opaque disk of radius 10 in a 40x40 image.
    let (w, h) = (40, 40);
    let disk = |x: u32, y: u32| {
        let (dx, dy) = (f64::from(x) + 0.5 - 20.0, f64::from(y) + 0.5 - 20.0);
        dx * dx + dy * dy < 100.0
    };
    let mut reference = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            if disk(x, y) {
                reference.set(x, y, [1.0; 4]);
            }
        }
    }
    let band = Mask::silhouette_band(&reference, 0.5, 1.0);
    let interior = Mask::interior(&reference, 0.5, 1.0);
    let exterior = Mask::exterior(&reference, 0.5, 1.0);
    assert_eq!(
        band.count() + interior.count() + exterior.count(),
        (w * h) as usize
    );
    assert!(band.and(&interior).unwrap().count() == 0);
    // The band hugs the circle: every pixel in it is within ~2.2 px of radius 10.
    for y in 0..h {
        for x in 0..w {
            if band.get(x, y) {
                let r = (f64::from(x) + 0.5 - 20.0).hypot(f64::from(y) + 0.5 - 20.0);
                assert!((r - 10.0).abs() < 2.3, "({x},{y}) r={r}");
            }
        }
    }
    // An error only on the silhouette: the band sees it all, the interior none.
    let mut b = reference.clone();
    for y in 0..h {
        for x in 0..w {
            let r = (f64::from(x) + 0.5 - 20.0).hypot(f64::from(y) + 0.5 - 20.0);
            if (r - 10.0).abs() < 0.7 {
                let mut p = b.get(x, y);
                p[3] = 0.5;
                b.set(x, y, p);
            }
        }
    }
    let mb = compare(&reference, &b, &band).unwrap();
    let mi = compare(&reference, &b, &interior).unwrap();
    note!("band: {mb}\ninterior: {mi}");
    assert_eq!(mb.max_abs_alpha, 0.5);
    assert_eq!(mi.max_abs_alpha, 0.0);
    let ring = Mask::radial_band(w, h, [20.0, 20.0], 9.0, 11.0);
    assert_eq!(compare(&reference, &b, &ring).unwrap().max_abs_alpha, 0.5);
    assert_eq!(ring.or(&ring.not()).unwrap().count(), (w * h) as usize);
}

fn errors_are_reported() {
    let a = Image::new(4, 4);
    let b = Image::new(4, 5);
    assert!(compare_all(&a, &b).is_err());
    assert!(error_map(&a, &b).is_err());
    assert!(ssim_map(&a, &b).is_err());
    assert!(compare(&a, &a, &Mask::all(3, 4)).is_err());
    assert!(compare(&a, &a, &Mask::from_fn(4, 4, |_, _| false)).is_err());
    assert!(heat_map(&a, &a, 0.0).is_err());
    // NaN is the worst pixel, not ignored.
    let mut c = a.clone();
    c.set(2, 1, [f32::NAN, 0.0, 0.0, 0.0]);
    let m = compare_all(&a, &c).unwrap();
    assert_eq!(m.worst_pixel, (2, 1));
    assert!(m.rmse_color.is_nan());
    assert_eq!(error_map(&a, &c).unwrap()[6], f32::INFINITY);
    let hm = heat_map(&a, &c, 0.1).unwrap();
    assert_eq!(hm.get(2, 1), [1.0; 4]);
    assert_eq!(hm.get(0, 0), [0.0, 0.0, 0.0, 1.0]);
}

fn ssim_known_cases() {
    // A constant image against a constant image of another level: SSIM is the luminance
    // term alone, (2 m1 m2 + C1) / (m1^2 + m2^2 + C1) (variances and covariance are 0).
    let mut a = Image::new(16, 16);
    let mut b = Image::new(16, 16);
    for p in a.pixels_mut() {
        *p = [0.5, 0.5, 0.5, 0.5];
    }
    for p in b.pixels_mut() {
        *p = [0.25, 0.25, 0.25, 0.25];
    }
    let (l, _) = ssim_map(&a, &b).unwrap();
    let c1 = 1e-4;
    let want = (2.0 * 0.5 * 0.25 + c1) / (0.25 + 0.0625 + c1);
    for v in l {
        // Luminance weights sum to 1 only to 1e-16 or so.
        assert!((v - want).abs() < 1e-9, "{v} vs {want}");
    }
    // Structure flipped (contrast inverted around the same mean) gives SSIM well below 0.
    let p = pattern(24, 24);
    let mut q = p.clone();
    for px in q.pixels_mut() {
        for c in px.iter_mut() {
            *c = 1.0 - *c;
        }
    }
    let m = compare_all(&p, &q).unwrap();
    assert!(m.ssim_alpha < 0.0, "{}", m.ssim_alpha);
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(identical_images),
        cpu!(constant_offset_gives_exact_errors),
        cpu!(masks_locate_errors),
        cpu!(errors_are_reported),
        cpu!(ssim_known_cases),
    ]
}
