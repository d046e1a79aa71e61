//! The procedural phantoms: names, sizes, values, transfer functions.

use crate::common::harness::{cpu, note, Test};

use volslice::scene::phantom::{
    label_map_dims, marschner_lobb, slab_profile, slab_with_profile, Phantom, LABEL_MAP_SPACING,
};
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
        let [nx, ny, _] = v.dims();
        if p == Phantom::LabelMap {
            assert_eq!(v.dims(), [24, 22, 9], "{p}");
            assert_eq!(v.spacing().to_array(), LABEL_MAP_SPACING, "{p}");
        } else {
            assert_eq!(v.dims(), [24; 3], "{p}");
            assert_eq!(v.spacing().to_array(), [1.0; 3], "{p}");
        }
        let (lo, hi) = v.value_range();
        assert!(hi > lo, "{p}: constant volume");
        match p {
            Phantom::Ct => {
                assert!(matches!(v.data(), ScalarData::I16(_)));
                assert!(lo >= -1000.0 && hi <= 2000.0, "{p}: {lo}..{hi}");
                // Bone and dense spheres must be present, not blurred away.
                assert!(hi > 1000.0, "{p}: max {hi}");
            }
            Phantom::LabelMap => {
                assert!(matches!(v.data(), ScalarData::U8(_)));
                assert_eq!((lo, hi), (0.0, 6.0), "{p}");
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
        let idx = (12 + nx * (12 + ny * 4)) as usize;
        let a = tf.eval(v.data().get(idx)).1;
        let b = tf8.eval(u8v.data().get(idx)).1;
        // One u8 step of quantisation moves opacity by at most the TF's steepest slope times
        // the range / 255; 0.05 covers every table here.
        assert!((a - b).abs() < 0.05, "{p}: {a} vs {b}");
    }
}

/// The label map: every label present, label 0 almost everywhere, and few 16^3 bricks holding
/// a label at the design size 256 (what empty-space skipping is measured on; the same
/// fraction of bricks scaled with the size at other sizes); its transfer function is exactly
/// transparent at label 0 and visible from label 1 on.
fn label_map_is_mostly_empty_with_small_labelled_structures() {
    for n in [64, 256] {
        let v = Phantom::LabelMap.volume(n).unwrap();
        let dims = v.dims();
        assert_eq!(dims, label_map_dims(n));
        let ScalarData::U8(labels) = v.data() else {
            panic!("label map is not u8");
        };
        let mut count = [0usize; 7];
        for &l in labels {
            count[l as usize] += 1;
        }
        assert!(count.iter().all(|&c| c > 0), "n = {n}: labels {count:?}");
        let background = count[0] as f64 / labels.len() as f64;
        let b = 16 * n / 256;
        let bd = dims.map(|d| d.div_ceil(b));
        let mut occupied = vec![false; (bd[0] * bd[1] * bd[2]) as usize];
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    if labels[(i + dims[0] * (j + dims[1] * k)) as usize] != 0 {
                        occupied[(i / b + bd[0] * (j / b + bd[1] * (k / b))) as usize] = true;
                    }
                }
            }
        }
        let frac = occupied.iter().filter(|&&o| o).count() as f64 / occupied.len() as f64;
        note!(
            "label map n = {n}: {dims:?}, background {:.1}%, {:.1}% of {b}^3 bricks hold a label, labels {count:?}",
            100.0 * background,
            100.0 * frac
        );
        assert!(background > 0.97, "n = {n}: background {background}");
        assert!((0.05..=0.15).contains(&frac), "n = {n}: {frac}");
    }
    let tf = Phantom::LabelMap.transfer_function();
    assert_eq!(tf.eval(0.0).1, 0.0);
    assert!(tf.is_transparent_on(0.0, 0.0));
    assert!(!tf.is_transparent_on(0.0, 1e-3));
    for label in 1..=6 {
        assert!(tf.eval(f64::from(label)).1 >= 0.3, "label {label}");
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

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(names_round_trip_and_unknown_names_list_the_choices),
        cpu!(volumes_have_the_promised_shape_and_range),
        cpu!(label_map_is_mostly_empty_with_small_labelled_structures),
        cpu!(bad_sizes_are_errors),
        cpu!(marschner_lobb_is_sampled_at_voxel_centres),
        cpu!(slab_varies_along_z_only),
    ]
}
