//! The procedural phantoms: names, sizes, values, transfer functions.

mod common;

use common::harness::{self, cpu};

use volslice::scene::phantom::{marschner_lobb, slab_profile, slab_with_profile, Phantom};
use volslice::ScalarData;

fn names_round_trip_and_unknown_names_list_the_choices() {
    for p in Phantom::ALL {
        assert_eq!(p.name().parse::<Phantom>().unwrap(), p);
    }
    let e = "cube".parse::<Phantom>().unwrap_err().to_string();
    for p in Phantom::ALL {
        assert!(e.contains(p.name()), "{e}");
    }
}

fn volumes_have_the_promised_shape_and_range() {
    for p in Phantom::ALL {
        let v = p.volume(24).unwrap();
        assert_eq!(v.dims(), [24; 3], "{p}");
        assert_eq!(v.spacing().to_array(), [1.0; 3], "{p}");
        let (lo, hi) = v.value_range();
        assert!(hi > lo, "{p}: constant volume");
        match p {
            Phantom::Ct => {
                assert!(matches!(v.data(), ScalarData::I16(_)));
                assert!(lo >= -1000.0 && hi <= 2000.0, "{p}: {lo}..{hi}");
                // Bone and dense spheres must be present, not blurred away.
                assert!(hi > 1000.0, "{p}: max {hi}");
            }
            _ => {
                assert!(matches!(v.data(), ScalarData::F32(_)));
                assert!(lo >= 0.0 && hi <= 1.0, "{p}: {lo}..{hi}");
            }
        }
        let tf = p.transfer_function();
        assert!(tf.max_opacity() > 0.0, "{p}");
        let u8v = p.volume_u8(24).unwrap();
        assert!(matches!(u8v.data(), ScalarData::U8(_)));
        assert_eq!(u8v.value_range(), (0.0, 255.0), "{p}");
        let tf8 = p.transfer_function_u8(24).unwrap();
        // The same voxel classifies (nearly) the same in both units.
        let idx = 12 + 24 * (12 + 24 * 9);
        let a = tf.eval(v.data().get(idx)).1;
        let b = tf8.eval(u8v.data().get(idx)).1;
        // One u8 step of quantisation moves opacity by at most the TF's steepest slope times
        // the range / 255; 0.05 covers every table here.
        assert!((a - b).abs() < 0.05, "{p}: {a} vs {b}");
    }
}

fn bad_sizes_are_errors() {
    assert!(Phantom::Sphere.volume(0).is_err());
    // 2^11 cubed is 8 Gi voxels: refused before allocating.
    assert!(Phantom::Ct.volume(2048).is_err());
}

fn marschner_lobb_is_sampled_at_voxel_centres() {
    let n = 20;
    let v = Phantom::MarschnerLobb.volume(n).unwrap();
    let c = |i: u32| 2.0 * (f64::from(i) + 0.5) / f64::from(n) - 1.0;
    for (i, j, k) in [(0, 0, 0), (3, 7, 11), (19, 10, 5)] {
        let want = marschner_lobb(c(i), c(j), c(k));
        assert!((v.voxel(i, j, k) - want).abs() < 1e-6);
    }
    // The signal's known values: rho(0,0,0) = (1 + alpha (1 + cos(2 pi 6))) / 2.5 = 0.6.
    assert!((marschner_lobb(0.0, 0.0, 0.0) - 0.6).abs() < 1e-12);
}

fn slab_varies_along_z_only() {
    let v = Phantom::Slab.volume(16).unwrap();
    for k in 0..16 {
        let z = 2.0 * (f64::from(k) + 0.5) / 16.0 - 1.0;
        let want = slab_profile(z);
        for (i, j) in [(0, 0), (5, 9), (15, 15)] {
            assert!((v.voxel(i, j, k) - want).abs() < 1e-6);
        }
    }
    let s = slab_with_profile([3, 2, 4], [1.0, 2.0, 0.5], |z| z + 10.0).unwrap();
    assert_eq!(s.dims(), [3, 2, 4]);
    for k in 0..4 {
        let z = (f64::from(k) + 0.5) * 0.5 - 1.0;
        assert!((s.voxel(2, 1, k) - (z + 10.0)).abs() < 1e-6);
    }
}

fn main() -> std::process::ExitCode {
    harness::run(vec![
        cpu!(names_round_trip_and_unknown_names_list_the_choices),
        cpu!(volumes_have_the_promised_shape_and_range),
        cpu!(bad_sizes_are_errors),
        cpu!(marschner_lobb_is_sampled_at_voxel_centres),
        cpu!(slab_varies_along_z_only),
    ])
}
