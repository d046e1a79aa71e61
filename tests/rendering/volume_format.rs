//! Issue 16: the GPU volume formats. Codes round-trip through each format's encoding, the
//! per-adapter probe and the choice it drives are consistent, forced formats the device or the
//! data cannot take are refused with clear errors, the automatic choice renders within the ray
//! caster's tolerance of the f64 reference, and the memory accounting adds up.

use crate::common::harness::{cpu, gpu, note, Backend, Test};
use crate::common::tolerance::{comparison_format, tolerance, Metric};

use std::sync::Arc;

use volslice::gpu::{Target, VolumeFormat, FILTER_TOLERANCE};
use volslice::methods::estimate_bytes;
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::classification::ClassificationChoice;
use volslice::scene::phantom::Phantom;
use volslice::scene::volume::ScalarData;
use volslice::{Error, FrameSpec, Method, Renderer, Scene, Volume};

/// Volumes of each integer type whose samples include both extremes of the type.
fn integer_volumes() -> Vec<Volume> {
    let dims = [7, 5, 3];
    let n = 7 * 5 * 3;
    let pick = |i: usize, lo: i64, hi: i64| match i {
        0 => lo,
        1 => hi,
        _ => lo + ((i as i64 * 7919) % (hi - lo + 1)),
    };
    vec![
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::U8((0..n).map(|i| pick(i, 0, 255) as u8).collect()),
        )
        .unwrap(),
        // A narrow range, as a 12-bit scanner's data in a u16 file.
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::U16((0..n).map(|i| pick(i, 100, 4195) as u16).collect()),
        )
        .unwrap(),
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::U16((0..n).map(|i| pick(i, 0, 65535) as u16).collect()),
        )
        .unwrap(),
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::I16((0..n).map(|i| pick(i, -32768, 32767) as i16).collect()),
        )
        .unwrap(),
    ]
}

/// Every format that takes a volume encodes it so that the shaders' map (`decode`, the twin
/// of `texel_value`) gives back the normalised value: exactly up to f32 arithmetic for the
/// integer formats, which hold the codes themselves (checked code by code), within half an
/// f16 ulp for `R16Float`.
fn encodings_round_trip_the_codes() {
    for v in integer_volumes() {
        let (lo, hi) = v.value_range();
        let t = v.data().scalar_type();
        let exact: Vec<f64> = (0..v.voxel_count())
            .map(|i| (v.data().get(i) - lo) / (hi - lo))
            .collect();
        for f in VolumeFormat::ALL {
            if f.check_data(&v).is_err() {
                assert!(!f.exact_for(&v), "{f:?} {t:?}");
                continue;
            }
            let bytes = f.encode(&v).unwrap();
            assert_eq!(bytes.len() as u64, v.voxel_count() as u64 * f.bytes());
            // Codes count from the volume's minimum.
            let base = lo;
            match f {
                VolumeFormat::R8Unorm => {
                    for (i, &c) in bytes.iter().enumerate() {
                        assert_eq!(f64::from(c) + base, v.data().get(i), "{t:?} code {i}");
                    }
                }
                VolumeFormat::R16Unorm => {
                    for (i, c) in bytes.chunks_exact(2).enumerate() {
                        let c = u16::from_le_bytes([c[0], c[1]]);
                        assert_eq!(f64::from(c) + base, v.data().get(i), "{t:?} code {i}");
                    }
                }
                _ => {}
            }
            let mut values = Vec::new();
            f.decode(&v, &bytes, &mut values);
            // f32 arithmetic of the map: t * scale + offset with |offset| up to 32768 / 4095
            // (the narrow u16 range) rounds to a few f32 ulps of the larger term, ~1e-6 here.
            // R16Float: half an ulp of a value in [0.5, 1] is 2^-12.
            let bound = if f == VolumeFormat::R16Float {
                2f64.powi(-12)
            } else {
                1e-5
            };
            let worst = values
                .iter()
                .zip(&exact)
                .map(|(&g, &e)| (f64::from(g) - e).abs())
                .fold(0.0, f64::max);
            note!("{t:?} [{lo}, {hi}] in {}: worst {worst:.1e}", f.wgpu_name());
            assert!(worst <= bound, "{t:?} {f:?}: {worst} > {bound}");
        }
    }
}

/// A format that cannot hold the data is refused by name, not quantised silently, and
/// `auto` / names parse. Integer data spanning few values fits the 8-bit codes whatever its
/// type.
fn formats_refuse_data_they_cannot_hold() {
    let labels = Volume::new(
        [4, 2, 2],
        [1.0; 3],
        ScalarData::U16((0..16).map(|i| 1000 + (i * 17) % 256).collect()),
    )
    .unwrap();
    assert!(VolumeFormat::R8Unorm.exact_for(&labels));
    let bytes = VolumeFormat::R8Unorm.encode(&labels).unwrap();
    for (i, &c) in bytes.iter().enumerate() {
        assert_eq!(f64::from(c) + labels.value_range().0, labels.data().get(i));
    }
    let f32v = Phantom::Sphere.volume(4).unwrap();
    let u16v = &integer_volumes()[2];
    for (f, v) in [
        (VolumeFormat::R8Unorm, u16v),
        (VolumeFormat::R8Unorm, &f32v),
        (VolumeFormat::R16Unorm, &f32v),
    ] {
        let e = f.encode(v).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::InvalidParameter { .. }), "{e:?}");
        assert!(msg.contains(f.name()) && msg.contains("quantise"), "{msg}");
    }
    assert_eq!(VolumeFormat::parse("auto").unwrap(), None);
    for f in VolumeFormat::ALL {
        assert_eq!(VolumeFormat::parse(f.name()).unwrap(), Some(f));
    }
    let msg = VolumeFormat::parse("r12").unwrap_err().to_string();
    assert!(msg.contains("r12") && msg.contains("auto, r8"), "{msg}");
}

/// The probe measures exactly the formats the device filters, and `best` picks an exact
/// format within the tolerance, or `R16Float` where none is.
fn probe_and_choice_agree(b: &Backend) {
    let ctx = &b.ctx;
    let probes = ctx.format_probes();
    let measured: Vec<VolumeFormat> = probes.iter().map(|p| p.format).collect();
    let usable: Vec<VolumeFormat> = VolumeFormat::ALL
        .into_iter()
        .filter(|f| f.check(ctx).is_ok())
        .collect();
    assert_eq!(measured, usable, "{}", b.name);
    for p in probes {
        note!(
            "{}: {} max {:.2e} rms {:.2e}",
            b.name,
            p.format.wgpu_name(),
            p.max_error,
            p.rms_error
        );
        assert!(p.max_error.is_finite() && p.rms_error <= p.max_error);
    }
    // 32-bit floats filter to f32 rounding everywhere these tests run; a probe that cannot
    // see that is broken, not the device.
    if let Some(p) = probes.iter().find(|p| p.format == VolumeFormat::R32Float) {
        assert!(
            p.max_error < 1e-6,
            "{}: r32float {:.2e}",
            b.name,
            p.max_error
        );
    }
    for v in integer_volumes()
        .into_iter()
        .chain([Phantom::Sphere.volume(4).unwrap()])
    {
        let f = VolumeFormat::best(ctx, &v);
        note!(
            "{}: {:?} data -> {}",
            b.name,
            v.data().scalar_type(),
            f.wgpu_name()
        );
        assert!(f.check(ctx).is_ok() && f.check_data(&v).is_ok());
        if f != VolumeFormat::R16Float {
            let p = probes.iter().find(|p| p.format == f).unwrap();
            assert!(f.exact_for(&v));
            assert!(f.volume_error(&v, p.max_error) <= FILTER_TOLERANCE);
        }
    }
}

/// A forced format the adapter lacks fails at construction with the feature's name; one the
/// data cannot take fails at the first frame; neither panics.
fn forced_formats_are_checked(b: &Backend) {
    let ctx = &b.ctx;
    let mut missing = 0;
    for f in VolumeFormat::ALL
        .into_iter()
        .filter(|f| f.check(ctx).is_err())
    {
        missing += 1;
        let e = RaycastRenderer::new(
            ctx,
            RaycastOptions {
                volume_format: Some(f),
                ..RaycastOptions::default()
            },
        )
        .err()
        .unwrap();
        assert!(matches!(e, Error::MissingFeature { .. }), "{e:?}");
        assert!(e.to_string().contains(f.name()), "{e}");
    }
    note!("{}: {missing} format(s) the adapter lacks, refused", b.name);
    let scene = Scene::new(
        Arc::new(Phantom::Sphere.volume(8).unwrap()),
        Phantom::Sphere.transfer_function(),
    );
    let mut rc = RaycastRenderer::new(
        ctx,
        RaycastOptions {
            volume_format: Some(VolumeFormat::R8Unorm),
            ..RaycastOptions::default()
        },
    )
    .unwrap();
    let e = rc.render(&scene, &FrameSpec::new(8, 8)).err().unwrap();
    assert!(matches!(e, Error::InvalidParameter { .. }), "{e:?}");
}

/// The automatic choice on a u8 phantom renders within the ray caster's tolerance of the f64
/// reference, and no worse than `R16Float` (the choice before the probe where the device
/// filters no r32float; every device has it); forced `R8Unorm` costs what the probe says.
fn auto_format_meets_the_tolerance(b: &Backend) {
    let ctx = &b.ctx;
    let n = 32;
    let volume = Arc::new(Phantom::Ct.volume_u8(n).unwrap());
    let scene = Scene::new(volume.clone(), Phantom::Ct.transfer_function_u8(n).unwrap());
    let spec = FrameSpec::new(40, 30).with_sample_distance(0.25);
    let reference = ReferenceRenderer::new()
        .render(&scene, &spec)
        .unwrap()
        .image;
    let format = comparison_format(ctx);
    let tol = tolerance(Method::Raycast, format, Metric::AgainstReference);
    let rounding = tolerance(Method::Raycast, format, Metric::Rounding).max;
    let err = |vf: Option<VolumeFormat>| {
        let mut rc = RaycastRenderer::new(
            ctx,
            RaycastOptions {
                volume_format: vf,
                ..RaycastOptions::reference(format)
            },
        )
        .unwrap();
        crate::common::diff(&rc.render(&scene, &spec).unwrap().image, &reference).max
    };
    let auto = err(None);
    let half = err(Some(VolumeFormat::R16Float));
    let r8 = err(Some(VolumeFormat::R8Unorm));
    note!(
        "{} {}: auto ({}) {auto:.2e}, r16float {half:.2e}, r8unorm {r8:.2e} (tolerance {:.0e})",
        b.name,
        format.name(),
        VolumeFormat::best(ctx, &volume).wgpu_name(),
        tol.max
    );
    tol.check(b.name, auto);
    assert!(
        auto <= half + rounding,
        "{}: auto {auto} > r16float {half}",
        b.name
    );
    // R8Unorm on llvmpipe: 8-bit filter weights, up to 5e-3 of the range per sample (the
    // probe), through the CT function's steep ramps: measured 2.0e-2 max at 64^3 on lavapipe
    // and GL llvmpipe (examples/volume_formats). A GPU with exact weights is far below.
    assert!(r8 <= 5e-2, "{}: r8unorm {r8}", b.name);
}

/// Memory: the volume texture holds the voxels at the format's bytes each, and the ray
/// caster's total is `estimate_bytes` plus its target; view-aligned slicing holds at least its
/// estimate (plus the compositor's images and vertex buffers, which depend on the frame).
fn memory_matches_the_estimate(b: &Backend) {
    let ctx = &b.ctx;
    // Not multiples of the 8-voxel skip bricks.
    let dims = [20, 12, 9];
    let n = dims.iter().product::<u32>() as usize;
    let volume = Arc::new(
        Volume::new(
            dims,
            [1.0; 3],
            ScalarData::U8((0..n).map(|i| (i * 37 % 256) as u8).collect()),
        )
        .unwrap(),
    );
    let scene = Scene::new(
        volume.clone(),
        Phantom::Ct.transfer_function_u8(32).unwrap(),
    );
    let spec = FrameSpec::new(24, 16);
    for f in VolumeFormat::ALL
        .into_iter()
        .filter(|f| f.check(ctx).is_ok())
    {
        let e = estimate_bytes(dims, f, Method::Raycast);
        assert_eq!(e.volume, n as u64 * f.bytes());
        assert_eq!(e.skipping, 3 * 2 * 2);
        // Post-classified: a pre-integration table (what `auto` may choose) depends on the
        // transfer function, not the volume, and is not in the estimate.
        let mut rc = RaycastRenderer::new(
            ctx,
            RaycastOptions {
                volume_format: Some(f),
                classification: ClassificationChoice::PostClassified,
                ..RaycastOptions::default()
            },
        )
        .unwrap();
        let frame = rc.render(&scene, &spec).unwrap();
        let target = Target::new(ctx, 24, 16, frame.stats.format.unwrap())
            .unwrap()
            .memory_bytes();
        assert_eq!(
            rc.gpu_memory_bytes(),
            e.total() + target,
            "{} {}",
            b.name,
            f.wgpu_name()
        );
        let mut va = ViewAlignedRenderer::new(
            ctx,
            ViewAlignedOptions {
                volume_format: Some(f),
                ..ViewAlignedOptions::default()
            },
        )
        .unwrap();
        va.render(&scene, &spec).unwrap();
        let ve = estimate_bytes(dims, f, Method::ViewAligned);
        note!(
            "{} {}: raycast {} = {} + target {target}; view-aligned {} >= {}",
            b.name,
            f.wgpu_name(),
            rc.gpu_memory_bytes(),
            e.total(),
            va.gpu_memory_bytes(),
            ve.total()
        );
        assert!(va.gpu_memory_bytes() >= ve.total() + target);
    }
    assert_eq!(
        estimate_bytes(dims, VolumeFormat::R8Unorm, Method::Reference).total(),
        0
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(encodings_round_trip_the_codes),
        cpu!(formats_refuse_data_they_cannot_hold),
        gpu!(probe_and_choice_agree),
        gpu!(forced_formats_are_checked),
        gpu!(auto_format_meets_the_tolerance),
        gpu!(memory_matches_the_estimate),
    ]
}
