//! Shared optical math: opacity correction and compositing, in one place.
//!
//! Everything here has a WGSL twin in `shaders/common.wgsl`; keep the two in sync.
//!
//! The model is the density-emitter model (Sabella 1988) discretised into segments. A segment
//! of length `dt` with extinction `sigma` (per world unit) has opacity `a = 1 - exp(-sigma dt)`;
//! a transfer-function opacity `a0` defined for the length `d0` (the opacity unit distance) has
//! `sigma = -ln(1 - a0) / d0`, so the lecture's correction `a' = 1 - (1 - a0)^(dt/d0)` is
//! `-expm1(-sigma dt)`, which stays accurate when `sigma dt` is tiny and is exactly 1 for an
//! opaque point (`sigma = inf`).

/// Extinction `sigma` in 1/world units of an opacity `a` defined for a segment of length `d0`.
/// `a = 1` gives `f64::INFINITY`.
#[inline]
pub fn extinction(a: f64, d0: f64) -> f64 {
    -(-a.clamp(0.0, 1.0)).ln_1p() / d0
}

/// Opacity of a segment of length `dt` with extinction `sigma`: `1 - exp(-sigma dt)`, in the
/// stable form `-expm1(-sigma dt)`.
#[inline]
pub fn segment_opacity(sigma: f64, dt: f64) -> f64 {
    let x = sigma * dt;
    if x.is_nan() {
        return 0.0;
    }
    -(-x).exp_m1()
}

/// The lecture's opacity correction `a' = 1 - (1 - a)^r`, `r = dt'/dt`, in a stable form.
#[inline]
pub fn correct_opacity(a: f64, r: f64) -> f64 {
    if a >= 1.0 {
        return if r > 0.0 { 1.0 } else { 0.0 };
    }
    -(r * (-a.max(0.0)).ln_1p()).exp_m1()
}

/// How each sample's opacity accounts for the length of ray it stands for: the lecture's
/// correction `a' = 1 - (1 - a)^(dt'/dt)` with `dt'` the real length, one vocabulary for every
/// method. Compiled into every method's pipelines as the WGSL override
/// `OPACITY_CORRECTION` ([`OpacityCorrection::pipeline_constant`], `shaders/common.wgsl`).
///
/// | mode | ray caster | view-aligned slicing | axis-aligned slicing |
/// |---|---|---|---|
/// | `Auto` | = `PerFragment` | = `PerFragment` | `PerSlice` under orthographic projection, `PerFragment` under perspective |
/// | `Off` | every segment counts as the sample distance (the last, shortened one too) | every ray crosses the slabs head-on: `s` | the slice spacing `s` for every ray |
/// | `PerSlice` | = `PerFragment` (its segments lie along each ray) | = `Off` (the slab normal is the view direction) | `s / cos` of the angle between the selection direction and the stack axis, once per slice |
/// | `PerFragment` | each segment's own length | `s / cos(phi)` for each fragment's own ray, partial slabs at the box faces | `s / |dot(ray, axis)|` for each fragment's own ray |
///
/// `Auto` is the exact choice everywhere: `PerSlice` equals `PerFragment` for axis-aligned
/// slicing under orthographic projection, where every ray has the same direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum OpacityCorrection {
    /// The exact length for the method and projection (the table above).
    #[default]
    Auto,
    /// No correction for the ray's direction: every sample stands for the nominal sample
    /// distance; rays at an angle come out too transparent.
    Off,
    /// One length per slice, from the angle between the selection direction and the slices.
    PerSlice,
    /// Each fragment's own ray.
    PerFragment,
}

impl OpacityCorrection {
    /// The value of the shaders' `OPACITY_CORRECTION` override: 0 off, 1 per slice, 2 per
    /// fragment (`Auto` as per fragment; axis-aligned slicing resolves `Auto` itself first).
    pub fn pipeline_constant(self) -> f64 {
        match self {
            OpacityCorrection::Off => 0.0,
            OpacityCorrection::PerSlice => 1.0,
            OpacityCorrection::Auto | OpacityCorrection::PerFragment => 2.0,
        }
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            OpacityCorrection::Auto => "auto",
            OpacityCorrection::Off => "off",
            OpacityCorrection::PerSlice => "per-slice",
            OpacityCorrection::PerFragment => "per-fragment",
        }
    }
}

impl std::str::FromStr for OpacityCorrection {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "auto" | "on" => Ok(OpacityCorrection::Auto),
            "off" => Ok(OpacityCorrection::Off),
            "per-slice" => Ok(OpacityCorrection::PerSlice),
            "per-fragment" => Ok(OpacityCorrection::PerFragment),
            _ => Err(crate::Error::param(
                "opacity-correction",
                format!("unknown mode {s:?}; use auto (on), off, per-slice or per-fragment"),
            )),
        }
    }
}

/// Early termination: where a ray (a slicer's pixel) stops compositing, one vocabulary for
/// every GPU method. A pixel that stops at opacity `A >= T` leaves out at most `1 - A <= 1 - T`
/// of its alpha and `(1 - A)` times the brightest emission behind it in colour.
///
/// `Auto` (the default) lets `1 - T` follow the square of the step ([`Termination::threshold`]):
/// every method's discretization error falls with the square of the step (midpoint samples,
/// exact end pieces), so a fixed `T` that is invisible at one voxel (`1 - T = 1e-3` against
/// an error of about 1e-3) caps convergence at fine steps (the ray caster at 0.1 voxel on the
/// T1 head: 88 dB with 0.999 against 128 dB without). With `1 - T` proportional to `h^2` what
/// termination leaves out stays the same fraction of the discretization error at every step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Termination {
    /// Every ray is composited to its end (the slicers composite back to front).
    Off,
    /// `1 - T` proportional to the square of the step ([`Termination::threshold`]).
    #[default]
    Auto,
    /// At a fixed opacity `T` in `(0, 1]`.
    At(f32),
}

/// `1 - T` of [`Termination::Auto`] at a step of one voxel.
pub const AUTO_TERMINATION_AT_ONE_VOXEL: f64 = 1e-3;

/// The levels [`Termination::Auto`] takes `1 - T` from (1 and 3 per decade, 1e-2 down to
/// 1e-6): a few pipelines serve every step (the slicers compile `T` in), and `T` stays
/// representable and reachable in f32 (its spacing below 1 is 6e-8).
const AUTO_TERMINATION_LEVELS: [f64; 9] = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6];

/// The largest automatic early-termination level (`1 - T`: 1e-2, 3e-3, ..., 1e-6) not above
/// `x`, or the smallest level where `x` is below them all.
pub fn termination_level_at_most(x: f64) -> f64 {
    AUTO_TERMINATION_LEVELS
        .iter()
        .copied()
        .find(|&l| l <= x * (1.0 + 1e-9))
        .unwrap_or(AUTO_TERMINATION_LEVELS[AUTO_TERMINATION_LEVELS.len() - 1])
}

impl Termination {
    /// The threshold `T` for a step of `step_voxels` voxels (the sample distance over the
    /// smallest spacing); `None` where off. `Auto`: `1 - T` is the largest level of
    /// 1e-2, 3e-3, 1e-3, ..., 1e-6 not above [`AUTO_TERMINATION_AT_ONE_VOXEL`] `step^2` (0.999
    /// at one voxel, 0.9997 at 0.5, 0.99997 at 0.25, 0.99999 at 0.1, 0.999999 from 0.032 voxel
    /// down).
    pub fn threshold(self, step_voxels: f64) -> Option<f32> {
        match self {
            Termination::Off => None,
            Termination::At(t) => Some(t),
            Termination::Auto => {
                let want = AUTO_TERMINATION_AT_ONE_VOXEL * step_voxels * step_voxels;
                let level = termination_level_at_most(want);
                Some((1.0 - level) as f32)
            }
        }
    }

    /// True unless off: the ray caster stops rays, the slicers composite front to back and cull.
    pub fn is_on(self) -> bool {
        self != Termination::Off
    }

    /// Checks a fixed threshold: in `(0, 1]`.
    pub fn check(self) -> crate::Result<()> {
        if let Termination::At(t) = self {
            if !(t > 0.0 && t <= 1.0) {
                return Err(crate::Error::param(
                    "early-termination",
                    format!("{t} must lie in (0, 1]"),
                ));
            }
        }
        Ok(())
    }

    /// The name on the command line: `auto`, `off` or the threshold.
    pub fn name(self) -> String {
        match self {
            Termination::Off => "off".into(),
            Termination::Auto => "auto".into(),
            Termination::At(t) => t.to_string(),
        }
    }
}

impl From<Option<f32>> for Termination {
    /// `Some(T)` at `T`, `None` off.
    fn from(t: Option<f32>) -> Termination {
        t.map_or(Termination::Off, Termination::At)
    }
}

impl std::str::FromStr for Termination {
    type Err = crate::Error;
    /// `auto`, `off`, or a threshold in `(0, 1)` (`1` means off, as on the command line: a
    /// ray at opacity 1 has nothing left to add).
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "auto" => Ok(Termination::Auto),
            "off" => Ok(Termination::Off),
            _ => {
                let t: f32 = s.parse().map_err(|_| {
                    crate::Error::param(
                        "early-termination",
                        format!("{s:?}: auto, off, or a threshold in (0, 1]"),
                    )
                })?;
                if t == 1.0 {
                    return Ok(Termination::Off);
                }
                let t = Termination::At(t);
                t.check()?;
                Ok(t)
            }
        }
    }
}

/// The textbook form `1 - (1 - a)^r`, kept to test the stable forms against.
/// It loses all precision when `a * r` is tiny.
#[inline]
pub fn correct_opacity_naive(a: f64, r: f64) -> f64 {
    1.0 - (1.0 - a).powf(r)
}

/// Opacity from extinction in f32, exactly as `shaders/common.wgsl` computes it
/// (`opacity_from_extinction`): a five-term series of `-expm1(-x)` below `x = 1/8`,
/// `1 - exp(-x)` above. WGSL has no `expm1`; in f32, `1 - exp(-x)` has a relative error of
/// about `6e-8 / x`, which is 6e-5 at `x = 1e-3` and total loss below `x = 6e-8`. The series'
/// truncation error at `x = 1/8` is `x^5 / 720 = 4e-8` relative, so both halves stay near 5e-7.
#[inline]
pub fn segment_opacity_f32(sigma: f32, dt: f32) -> f32 {
    let x = (sigma * dt).max(0.0);
    if x < 0.125 {
        x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0))))
    } else {
        1.0 - (-x).exp()
    }
}

/// Front-to-back accumulation (the lecture's second recurrence) in f64.
///
/// `B_k = c_k a_k (1 - A_{k-1}) + B_{k-1}`, `A_k = a_k (1 - A_{k-1}) + A_{k-1}`, with `c` the
/// emitted colour and `a` the segment's opacity; `color` is premultiplied.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrontToBack {
    /// Accumulated premultiplied colour `B`.
    pub color: [f64; 3],
    /// Accumulated opacity `A`.
    pub alpha: f64,
}

impl FrontToBack {
    /// Adds a segment behind everything accumulated so far.
    #[inline]
    pub fn add(&mut self, c: [f64; 3], a: f64) {
        let w = a * (1.0 - self.alpha);
        for (b, ci) in self.color.iter_mut().zip(c) {
            *b += ci * w;
        }
        self.alpha += w;
    }

    /// Transmittance left, `1 - A`.
    pub fn transmittance(&self) -> f64 {
        1.0 - self.alpha
    }
}

/// Back-to-front accumulation (the lecture's first recurrence) in f64:
/// `B_k = c_k a_k + (1 - a_k) B_{k+1}` (premultiplied "over").
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BackToFront {
    /// Accumulated premultiplied colour.
    pub color: [f64; 3],
    /// Accumulated opacity.
    pub alpha: f64,
}

impl BackToFront {
    /// Adds a segment in front of everything accumulated so far.
    #[inline]
    pub fn add(&mut self, c: [f64; 3], a: f64) {
        for (b, ci) in self.color.iter_mut().zip(c) {
            *b = ci * a + (1.0 - a) * *b;
        }
        self.alpha = a + (1.0 - a) * self.alpha;
    }
}

/// Blinn-Phong parameters of a headlight: the light sits at the eye, so light and view
/// directions coincide and the half vector is the view direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Ambient coefficient.
    pub ambient: f64,
    /// Diffuse coefficient.
    pub diffuse: f64,
    /// Specular coefficient.
    pub specular: f64,
    /// Specular exponent.
    pub shininess: f64,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.2,
            shininess: 20.0,
        }
    }
}

/// Gradients shorter than this (in data units per world unit, relative to the value range per
/// smallest spacing) count as "no surface": the sample is lit as if facing the light.
pub const MIN_GRADIENT: f64 = 1e-6;

impl Light {
    /// Shaded colour of a sample with colour `c`, scalar gradient `grad` and direction `to_eye`
    /// (unit vector toward the eye). Two-sided: the normal is flipped toward the eye.
    /// `grad_scale` is the gradient length below which the sample counts as unshaded
    /// (see [`MIN_GRADIENT`]).
    pub fn shade(
        &self,
        c: [f64; 3],
        grad: glam::DVec3,
        to_eye: glam::DVec3,
        grad_scale: f64,
    ) -> [f64; 3] {
        let len = grad.length();
        let ndotl = if len > grad_scale {
            (grad.dot(to_eye) / len).abs()
        } else {
            1.0
        };
        let spec = self.specular * ndotl.powf(self.shininess);
        let k = self.ambient + self.diffuse * ndotl;
        [c[0] * k + spec, c[1] * k + spec, c[2] * k + spec]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stable_correction_matches_naive_where_naive_is_exact() {
        for &a in &[0.0, 0.1, 0.5, 0.9, 0.999] {
            for &r in &[0.25, 0.5, 1.0, 2.0, 3.7] {
                let d = (correct_opacity(a, r) - correct_opacity_naive(a, r)).abs();
                assert!(d < 1e-12, "a={a} r={r} d={d}");
            }
        }
    }

    #[test]
    fn stable_correction_keeps_tiny_opacities() {
        // a r = 1e-12: the naive f64 form keeps ~4 digits, the stable one all of them.
        let a = 1e-9;
        let r = 1e-3;
        let exact = a * r; // first-order term; the second is ~1e-24
        assert!((correct_opacity(a, r) / exact - 1.0).abs() < 1e-9);
        assert!((correct_opacity_naive(a, r) / exact - 1.0).abs() > 1e-6);
    }

    #[test]
    fn opaque_points_stay_opaque() {
        assert_eq!(correct_opacity(1.0, 1e-6), 1.0);
        assert_eq!(segment_opacity(extinction(1.0, 1.0), 1e-6), 1.0);
        assert_eq!(segment_opacity(0.0, 1.0), 0.0);
    }

    #[test]
    fn f32_form_tracks_f64() {
        for &x in &[
            1e-12f64, 1e-8, 1e-5, 1e-4, 9e-4, 1e-3, 2e-3, 0.1, 1.0, 10.0, 100.0,
        ] {
            let exact = segment_opacity(x, 1.0);
            let got = f64::from(segment_opacity_f32(x as f32, 1.0));
            assert!(
                ((got - exact) / exact).abs() < 2e-6,
                "x={x}: {got} vs {exact}"
            );
        }
    }

    #[test]
    fn compositing_orders_agree() {
        let segs = [
            ([1.0, 0.0, 0.0], 0.3),
            ([0.0, 1.0, 0.0], 0.5),
            ([0.0, 0.0, 1.0], 0.9),
        ];
        let mut f = FrontToBack::default();
        for (c, a) in segs {
            f.add(c, a);
        }
        let mut b = BackToFront::default();
        for (c, a) in segs.iter().rev() {
            b.add(*c, *a);
        }
        for i in 0..3 {
            assert!((f.color[i] - b.color[i]).abs() < 1e-15);
        }
        assert!((f.alpha - b.alpha).abs() < 1e-15);
    }

    #[test]
    fn termination_follows_the_square_of_the_step() {
        let auto = |step: f64| 1.0 - f64::from(Termination::Auto.threshold(step).unwrap());
        let near = |got: f64, want: f64| (got - want).abs() < 1e-7;
        // 1e-3 step^2 rounded down to 1 or 3 per decade, within [1e-6, 1e-2].
        for (step, want) in [
            (4.0, 1e-2),
            (2.0, 3e-3),
            (1.0, 1e-3),
            (0.5, 1e-4),
            (0.6, 3e-4),
            (0.25, 3e-5),
            (0.1, 1e-5),
            (0.05, 1e-6),
            (1e-3, 1e-6),
        ] {
            assert!(near(auto(step), want), "{step}: {} vs {want}", auto(step));
        }
        assert_eq!(Termination::Off.threshold(1.0), None);
        assert_eq!(Termination::At(0.99).threshold(0.1), Some(0.99));
        // Reachable in f32: the finest threshold stays below 1.
        assert!(Termination::Auto.threshold(1e-9).unwrap() < 1.0);
    }

    #[test]
    fn termination_parses() {
        assert_eq!("auto".parse::<Termination>().unwrap(), Termination::Auto);
        assert_eq!("off".parse::<Termination>().unwrap(), Termination::Off);
        assert_eq!("1".parse::<Termination>().unwrap(), Termination::Off);
        assert_eq!(
            "0.99".parse::<Termination>().unwrap(),
            Termination::At(0.99)
        );
        for bad in ["1.5", "0", "-1", "soon", "nan"] {
            assert!(bad.parse::<Termination>().is_err(), "{bad}");
        }
        assert_eq!(Termination::from(Some(0.9f32)), Termination::At(0.9));
        assert_eq!(Termination::from(None::<f32>), Termination::Off);
    }
}
