//! Image output: PNG (composited, sRGB 8-bit) and EXR (linear float, premultiplied) round trips.

use crate::common::harness::{cpu, Test};

use volslice::io::output::{
    linear_to_srgb, read_exr, srgb_to_linear, write_exr, write_image, write_png,
};
use volslice::{Error, Image};

/// A 3x2 image whose pixels are all different, so a swapped axis or flipped row shows.
fn test_image() -> Image {
    Image::from_pixels(
        3,
        2,
        vec![
            [1.0, 1.0, 1.0, 1.0],     // opaque white
            [0.0, 0.0, 0.0, 0.0],     // empty: pure background
            [0.25, 0.0, 0.0, 0.5],    // half-transparent red, premultiplied
            [0.5, 0.5, 0.5, 1.0],     // opaque mid grey (linear)
            [2.0, -0.5, 0.1, 1.0],    // out of range: clamped in PNG, kept in EXR
            [0.001, 0.02, 0.2, 0.75], // near the sRGB toe
        ],
    )
    .expect("6 pixels for 3x2")
}

fn read_png_rgb(path: &std::path::Path) -> image::RgbImage {
    image::open(path).expect("decode PNG").into_rgb8()
}

fn png_composites_over_background_in_linear_and_encodes_srgb() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("frame.png");
    let bg = [0.0, 0.0, 1.0];
    write_png(&test_image(), &path, bg).expect("write PNG");
    let png = read_png_rgb(&path);
    assert_eq!(png.dimensions(), (3, 2));

    // Expected bytes: round(255 * srgb(clamp(c + (1 - a) * bg))). sRGB(0.5) = 0.7354 -> 188,
    // sRGB(0.25) = 0.5371 -> 137, sRGB(0.001) = 0.01292 -> 3, sRGB(0.02) = 0.1527 -> 39,
    // sRGB(0.45) = 0.7022 -> 179.
    let expect: [[u8; 3]; 6] = [
        [255, 255, 255],
        [0, 0, 255],
        [137, 0, 188],
        [188, 188, 188],
        [255, 0, 89],
        [3, 39, 179],
    ];
    for (i, e) in expect.iter().enumerate() {
        let (x, y) = (i as u32 % 3, i as u32 / 3);
        assert_eq!(&png.get_pixel(x, y).0, e, "pixel ({x}, {y})");
    }
}

fn png_of_a_larger_gradient_round_trips_within_quantisation() {
    let (w, h) = (37, 5);
    let mut image = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let v = x as f32 / (w - 1) as f32;
            image.set(x, y, [v, v * 0.5, 1.0 - v, 1.0]);
        }
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("ramp.PNG");
    write_image(&image, &path, [0.3, 0.3, 0.3]).expect("write");
    let png = read_png_rgb(&path);
    for y in 0..h {
        for x in 0..w {
            let want = image.get(x, y);
            let got = png.get_pixel(x, y).0;
            for c in 0..3 {
                let back = srgb_to_linear(f32::from(got[c]) / 255.0);
                // Rounding to 8 bits moves the sRGB value by at most 0.5 / 255; the decoding
                // curve is steepest at 1, slope 2.4 / 1.055 = 2.27, so the linear error is at
                // most 0.0045.
                assert!(
                    (back - want[c]).abs() < 0.005,
                    "({x}, {y}) channel {c}: wrote {}, read back {back}",
                    want[c]
                );
            }
        }
    }
}

fn exr_round_trip_is_exact_and_keeps_alpha() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("frame.exr");
    let image = test_image();
    write_exr(&image, &path).expect("write EXR");
    let back = read_exr(&path).expect("read EXR");
    assert_eq!(back, image);

    let path = dir.path().join("frame2.EXR");
    write_image(&image, &path, [1.0, 0.0, 0.0]).expect("write EXR through write_image");
    assert_eq!(
        read_exr(&path).expect("read"),
        image,
        "EXR gets no background"
    );
}

fn exr_keeps_non_finite_values_for_inspection() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("nan.exr");
    let image =
        Image::from_pixels(2, 1, vec![[f32::NAN, 0.0, 1.0, 1.0], [0.0; 4]]).expect("2 pixels");
    write_exr(&image, &path).expect("write");
    let back = read_exr(&path).expect("read");
    assert!(back.get(0, 0)[0].is_nan());
    assert_eq!(back.get(1, 0), [0.0; 4]);
}

fn unknown_extensions_and_bad_images_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let image = test_image();
    for name in ["frame.jpg", "frame", "frame.png.tmp"] {
        match write_image(&image, dir.path().join(name), [0.0; 3]) {
            Err(e @ Error::InvalidParameter { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(name) && msg.contains(".png") && msg.contains(".exr"),
                    "{msg}"
                );
            }
            other => panic!("{name}: expected InvalidParameter, got {other:?}"),
        }
    }

    let nan = Image::from_pixels(1, 1, vec![[f32::NAN, 0.0, 0.0, 1.0]]).expect("1 pixel");
    let err = write_png(&nan, dir.path().join("nan.png"), [0.0; 3]).expect_err("NaN PNG");
    assert!(err.to_string().contains("NaN"), "{err}");

    let empty = Image::new(0, 4);
    for name in ["empty.png", "empty.exr"] {
        let err = write_image(&empty, dir.path().join(name), [0.0; 3]).expect_err("empty");
        assert!(err.to_string().contains("0x4"), "{err}");
    }

    let err = write_png(&image, dir.path().join("bg.png"), [f32::NAN, 0.0, 0.0])
        .expect_err("NaN background");
    assert!(err.to_string().contains("background"), "{err}");

    let missing = dir.path().join("no/such/folder/frame.png");
    match write_png(&image, &missing, [0.0; 3]) {
        Err(e @ Error::Io { .. }) => assert!(e.to_string().contains("folder"), "{e}"),
        other => panic!("expected an I/O error, got {other:?}"),
    }
    match read_exr(dir.path().join("absent.exr")) {
        Err(Error::Io { .. }) => {}
        other => panic!("expected an I/O error, got {other:?}"),
    }
    let junk = dir.path().join("junk.exr");
    std::fs::write(&junk, b"not an exr file").expect("write junk");
    assert!(read_exr(&junk).is_err());
    // A directory (as a FIFO or a device) is refused before it is opened, not read.
    match read_exr(dir.path()) {
        Err(e @ Error::Io { .. }) => assert!(e.to_string().contains("regular file"), "{e}"),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

fn srgb_curve() {
    assert_eq!(linear_to_srgb(0.0), 0.0);
    assert!((linear_to_srgb(1.0) - 1.0).abs() < 1e-6);
    // Continuous at the joint of the linear toe and the power segment.
    let t: f32 = 0.003_130_8;
    assert!((12.92 * t - (1.055 * t.powf(1.0 / 2.4) - 0.055)).abs() < 1e-6);
    assert!((linear_to_srgb(0.5) - 0.735_357).abs() < 1e-5);
    for i in 0..=100 {
        let c = i as f32 / 100.0;
        assert!((srgb_to_linear(linear_to_srgb(c)) - c).abs() < 1e-5, "{c}");
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        cpu!(png_composites_over_background_in_linear_and_encodes_srgb),
        cpu!(png_of_a_larger_gradient_round_trips_within_quantisation),
        cpu!(exr_round_trip_is_exact_and_keeps_alpha),
        cpu!(exr_keeps_non_finite_values_for_inspection),
        cpu!(unknown_extensions_and_bad_images_are_refused),
        cpu!(srgb_curve),
    ]
}
