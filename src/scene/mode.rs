//! What a ray's samples are turned into: the emission-absorption integral (compositing), or a
//! projection of the scalar field along the ray (its maximum, minimum or mean, mapped through
//! the transfer function afterwards: VTK's blend modes), or the first place the ray meets an
//! isosurface. One vocabulary for every method, as [`OpacityCorrection`] is.
//!
//! Semantics (the reference's, which the GPU methods approximate):
//! - **composite**: the brightness equation (every other module's subject).
//! - **maximum / minimum**: the extremum `v*` of the continuous trilinear field over the ray's
//!   interval inside the box (`t >= 0`), then `(c, a) = tf(v*)`, the pixel `(c a, a)`: the
//!   transfer function's opacity is used as the pixel's, not as an opacity per unit length.
//! - **average**: the same with the mean of the field over that interval (its integral over its
//!   length).
//! - **isosurface**: the first `t` where the field crosses any of the values; the pixel is the
//!   transfer function's colour at that value, shaded at the crossing with the field's gradient
//!   (by the scene's headlight, or the default one where the scene has none: a surface without
//!   shading is a flat silhouette), opaque. Rays that meet no surface are transparent. With
//!   [`IsoOutput::Depth`] the pixel holds instead the crossing's distance along the ray from its
//!   origin (world units) in RGB and 1 in alpha: a depth map, which is how the surface's
//!   position error is measured.
//!
//! Rays that miss the box (or the part of it in front of the camera) are transparent in every
//! mode.
//!
//! [`OpacityCorrection`]: crate::scene::optics::OpacityCorrection

use std::fmt;

use crate::error::{Error, Result};

/// The most isosurface values one frame may hold (the GPU uniforms carry this many).
pub const MAX_ISO_VALUES: usize = 8;

/// How a ray's samples become a pixel; see the [module docs](self).
#[derive(Clone, Debug, Default, PartialEq)]
pub enum RenderMode {
    /// Emission-absorption compositing (the default).
    #[default]
    Composite,
    /// Maximum intensity projection.
    Maximum,
    /// Minimum intensity projection.
    Minimum,
    /// The mean of the field along the ray.
    Average,
    /// The first crossing of an isosurface.
    Isosurface(Isosurface),
}

/// The values (data units) of the isosurfaces and what the pixel holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Isosurface {
    values: Vec<f64>,
    /// What a ray that meets a surface writes.
    pub output: IsoOutput,
    /// The GPU methods' bisection steps refining each crossing between the two samples (or
    /// slices) that bracket it, before a final linear interpolation (0: the interpolation
    /// alone, the pre-integrated-isosurface idea), at most [`MAX_ISO_REFINEMENT`]; the
    /// reference's crossing is exact. Each step halves the error.
    pub refinement: u32,
}

/// The most refinement steps of an isosurface: 16 halve a one-voxel bracket to 1.5e-5 voxel,
/// below the f32 resolution of a ray parameter.
pub const MAX_ISO_REFINEMENT: u32 = 16;

/// The default [`Isosurface::refinement`]: 4 steps put the crossing within 0.01 voxel at one
/// sample per voxel on the sphere phantom (tests/rendering/modes.rs).
pub const DEFAULT_ISO_REFINEMENT: u32 = 4;

/// What an isosurface pixel holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum IsoOutput {
    /// The shaded colour of the transfer function at the surface's value, opaque.
    #[default]
    Shaded,
    /// The crossing's distance along the ray in RGB, 1 in alpha.
    Depth,
}

impl Isosurface {
    /// Isosurfaces at `values` (data units, finite, 1 to [`MAX_ISO_VALUES`] of them; repeated
    /// values are kept once), shaded.
    pub fn new(values: &[f64]) -> Result<Isosurface> {
        if values.is_empty() {
            return Err(Error::param("iso", "no isosurface value given"));
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(Error::param("iso", format!("{v} is not a finite value")));
        }
        let mut values = values.to_vec();
        values.sort_by(f64::total_cmp);
        values.dedup();
        if values.len() > MAX_ISO_VALUES {
            return Err(Error::param(
                "iso",
                format!(
                    "{} values; at most {MAX_ISO_VALUES} isosurfaces per frame",
                    values.len()
                ),
            ));
        }
        Ok(Isosurface {
            values,
            output: IsoOutput::Shaded,
            refinement: DEFAULT_ISO_REFINEMENT,
        })
    }

    /// The same surfaces refined by `steps` bisection steps; more than [`MAX_ISO_REFINEMENT`]
    /// is refused.
    pub fn with_refinement(mut self, steps: u32) -> Result<Isosurface> {
        if steps > MAX_ISO_REFINEMENT {
            return Err(Error::param(
                "iso-refinement",
                format!("{steps} steps; at most {MAX_ISO_REFINEMENT}"),
            ));
        }
        self.refinement = steps;
        Ok(self)
    }

    /// The same surfaces writing `output`.
    pub fn with_output(mut self, output: IsoOutput) -> Isosurface {
        self.output = output;
        self
    }

    /// The values, ascending, each once.
    pub fn values(&self) -> &[f64] {
        &self.values
    }
}

/// The modes by their command-line names, in `--help` order.
pub const MODE_NAMES: [&str; 5] = ["composite", "mip", "minip", "average", "iso"];

impl RenderMode {
    /// The mode's command-line name (`composite`, `mip`, `minip`, `average`, `iso`).
    pub fn name(&self) -> &'static str {
        match self {
            RenderMode::Composite => "composite",
            RenderMode::Maximum => "mip",
            RenderMode::Minimum => "minip",
            RenderMode::Average => "average",
            RenderMode::Isosurface(_) => "iso",
        }
    }

    /// The mode named `name` (see [`MODE_NAMES`]); `iso` needs its values (`iso`), which no
    /// other mode takes.
    pub fn parse(name: &str, iso: Option<&[f64]>) -> Result<RenderMode> {
        let mode = match name {
            "composite" => RenderMode::Composite,
            "mip" => RenderMode::Maximum,
            "minip" => RenderMode::Minimum,
            "average" => RenderMode::Average,
            "iso" => {
                let Some(values) = iso else {
                    return Err(Error::param(
                        "mode",
                        "iso needs the surface values (--iso VALUE[,VALUE...], data units)",
                    ));
                };
                return Ok(RenderMode::Isosurface(Isosurface::new(values)?));
            }
            other => {
                return Err(Error::param(
                    "mode",
                    format!(
                        "unknown mode {other:?}; expected one of {}",
                        MODE_NAMES.join(", ")
                    ),
                ))
            }
        };
        if iso.is_some() {
            return Err(Error::param(
                "iso",
                format!("isosurface values apply to --mode iso, not {name}"),
            ));
        }
        Ok(mode)
    }

    /// The `MODE` pipeline constant of [`RenderMode::Isosurface`].
    pub const ISOSURFACE: u32 = 4;

    /// The `MODE` pipeline constant of the shaders that draw it (`shaders/modes.wgsl`): 0
    /// composite, 1 maximum, 2 minimum, 3 average, 4 isosurface.
    pub fn pipeline_constant(&self) -> u32 {
        match self {
            RenderMode::Composite => 0,
            RenderMode::Maximum => 1,
            RenderMode::Minimum => 2,
            RenderMode::Average => 3,
            RenderMode::Isosurface(_) => RenderMode::ISOSURFACE,
        }
    }

    /// True for the projections (maximum, minimum, average), which map one value per ray
    /// through the transfer function.
    pub fn is_projection(&self) -> bool {
        matches!(
            self,
            RenderMode::Maximum | RenderMode::Minimum | RenderMode::Average
        )
    }

    /// The isosurfaces, in `iso` mode.
    pub fn isosurface(&self) -> Option<&Isosurface> {
        match self {
            RenderMode::Isosurface(iso) => Some(iso),
            _ => None,
        }
    }
}

impl fmt::Display for RenderMode {
    /// The name, and for `iso` its values: `iso 0.5,0.7`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())?;
        if let RenderMode::Isosurface(iso) = self {
            let v: Vec<String> = iso.values.iter().map(|v| format!("{v}")).collect();
            write!(f, " {}", v.join(","))?;
            if iso.output == IsoOutput::Depth {
                f.write_str(" (depth)")?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for name in MODE_NAMES {
            let iso = (name == "iso").then_some(&[0.5][..]);
            let mode = RenderMode::parse(name, iso).unwrap();
            assert_eq!(mode.name(), name);
        }
    }

    #[test]
    fn bad_modes_are_named() {
        let e = RenderMode::parse("mipp", None).unwrap_err().to_string();
        assert!(e.contains("mipp") && e.contains("minip"), "{e}");
        let e = RenderMode::parse("iso", None).unwrap_err().to_string();
        assert!(e.contains("--iso"), "{e}");
        let e = RenderMode::parse("mip", Some(&[1.0]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("mip"), "{e}");
        assert!(Isosurface::new(&[f64::NAN]).is_err());
        assert!(Isosurface::new(&[0.0; 0]).is_err());
        let many: Vec<f64> = (0..9).map(f64::from).collect();
        assert!(Isosurface::new(&many).is_err());
        assert_eq!(
            Isosurface::new(&[2.0, 1.0, 2.0]).unwrap().values(),
            [1.0, 2.0]
        );
    }
}
