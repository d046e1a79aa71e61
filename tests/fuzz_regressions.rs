//! Findings of the fuzz targets (`fuzz/`), kept fixed.

use volslice::TransferFunction;

/// Found by the `transfer_json` target on its first seed: with points at -1e308 and 1e308,
/// `lut` over the points' own range computed its first entry at `lo + inf * 0 = NaN`, and
/// `eval(NaN)` found no segment and indexed before the first point (a panic). Now the range
/// is interpolated without overflow and NaN evaluates as below the first point.
#[test]
fn transfer_function_lut_over_an_overflowing_range_and_nan() {
    let tf = TransferFunction::from_json(r#"{"points": [[-1e308, 0,0,0, 0], [1e308, 1,1,1, 1]]}"#)
        .expect("parse");
    assert_eq!(tf.eval(f64::NAN), tf.eval(-1e308));
    assert_eq!(tf.eval(f64::NAN), ([0.0; 3], 0.0));
    let lut = tf.lut(-1e308, 1e308, 17, 1.0);
    assert_eq!(lut[0], [0.0; 4]);
    // Entry 8 is the middle, value 0: half way in colour and opacity.
    assert_eq!(&lut[8][..3], &[0.5; 3]);
    assert!(
        (f64::from(lut[8][3]) - 2f64.ln()).abs() < 1e-6,
        "{:?}",
        lut[8]
    );
    assert_eq!(&lut[16][..3], &[1.0; 3]);
    assert!(lut.iter().flatten().all(|c| c.is_finite()), "{lut:?}");
}
