//! `volslice render`: one scene, one method, one image.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use volslice::axis_aligned::{Compositing, Stack};
use volslice::methods::{self, MethodOptions};
use volslice::{FrameSpec, Method};

use crate::args::{parse_format, parse_rgb, parse_size, parse_slices_per_pass, SceneArgs};

/// Arguments of `volslice render`.
#[derive(Args, Debug)]
pub(crate) struct RenderArgs {
    #[command(flatten)]
    pub(crate) scene: SceneArgs,
    /// Rendering method: reference (f64 CPU), raycast (GPU), axis (axis-aligned slicing), view
    /// (view-aligned slicing).
    #[arg(long, default_value = "raycast")]
    pub(crate) method: String,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    pub(crate) size: String,
    /// Sample distance in world units: slice spacing for slicing, step for ray casters
    /// (default: half the smallest voxel spacing).
    #[arg(long)]
    pub(crate) sample_distance: Option<f64>,
    /// Output file, .png (8-bit sRGB over --background) or .exr (linear float, premultiplied).
    #[arg(long, default_value = "volslice.png")]
    pub(crate) out: PathBuf,
    /// Linear RGB background for PNG output, r,g,b.
    #[arg(long, default_value = "0,0,0")]
    pub(crate) background: String,
    #[command(flatten)]
    pub(crate) options: MethodArgs,
}

/// Options of the individual methods.
#[derive(Args, Debug, Clone)]
pub(crate) struct MethodArgs {
    /// GPU framebuffer format: auto (the most precise: rgba32float, blended by the hardware
    /// where the device has FLOAT32_BLENDABLE, composited in the shader where it does not),
    /// rgba8unorm, rgba16float or rgba32float. Narrower formats round every slice's blend.
    #[arg(long, default_value = "auto")]
    pub(crate) format: String,
    /// Slicing: slices composited per fragment in f32 before one blend (auto: 1 where the
    /// hardware blends, 16 where the shader composites).
    #[arg(long, default_value = "auto")]
    pub(crate) slices_per_pass: String,
    /// Ray casters: stop a ray once its opacity reaches this (0 < T <= 1); 1 or `off` disables.
    #[arg(long, default_value = "0.999")]
    pub(crate) early_termination: String,
    /// Ray caster: skip bricks the transfer function maps to zero opacity (on|off).
    #[arg(long, default_value = "on")]
    pub(crate) empty_space_skipping: String,
    /// Ray caster: jitter ray starts (trades wood-grain artifacts for noise).
    #[arg(long)]
    pub(crate) jitter: bool,
    /// Axis-aligned: which stack (auto|x|y|z).
    #[arg(long, default_value = "auto")]
    pub(crate) stack: String,
    /// Axis-aligned: two-slice blend between layers (on|off; off snaps slices to layers).
    #[arg(long, default_value = "on")]
    pub(crate) interp: String,
    /// Slicing: opacity correction for the real distance along each ray (on|off).
    #[arg(long, default_value = "on")]
    pub(crate) opacity_correction: String,
    /// Axis-aligned: compositing order (back-to-front|front-to-back).
    #[arg(long, default_value = "back-to-front")]
    pub(crate) compositing: String,
    /// Axis-aligned: cross-fade the two nearest stacks over this many degrees around the
    /// stack switch (removes popping at the cost of twice the slices inside the band).
    #[arg(long)]
    pub(crate) crossfade: Option<f64>,
}

fn parse_stack(s: &str) -> anyhow::Result<Stack> {
    Ok(match s {
        "auto" => Stack::Auto,
        "x" => Stack::X,
        "y" => Stack::Y,
        "z" => Stack::Z,
        _ => anyhow::bail!("--stack {s:?}: use auto, x, y or z"),
    })
}

fn on_off(name: &str, v: &str) -> anyhow::Result<bool> {
    match v {
        "on" | "true" | "yes" => Ok(true),
        "off" | "false" | "no" => Ok(false),
        _ => anyhow::bail!("--{name} {v:?}: use on or off"),
    }
}

impl MethodArgs {
    /// The library's options.
    pub(crate) fn options(&self) -> anyhow::Result<MethodOptions> {
        let early_termination = match self.early_termination.as_str() {
            "off" => None,
            t => {
                let t: f32 = t
                    .parse()
                    .with_context(|| format!("--early-termination {t:?}: a number or off"))?;
                if !(t > 0.0 && t <= 1.0) {
                    anyhow::bail!("--early-termination {t} must be in (0, 1], or off");
                }
                (t < 1.0).then_some(t)
            }
        };
        Ok(MethodOptions {
            format: parse_format(&self.format)?,
            slices_per_pass: parse_slices_per_pass(&self.slices_per_pass)?,
            early_termination,
            empty_space_skipping: on_off("empty-space-skipping", &self.empty_space_skipping)?,
            jitter: self.jitter,
            stack: parse_stack(&self.stack)?,
            interpolation: on_off("interp", &self.interp)?,
            opacity_correction: on_off("opacity-correction", &self.opacity_correction)?,
            compositing: match self.compositing.as_str() {
                "back-to-front" => Compositing::BackToFront,
                "front-to-back" => Compositing::FrontToBack,
                c => anyhow::bail!("--compositing {c:?}: use back-to-front or front-to-back"),
            },
            crossfade_deg: self.crossfade,
        })
    }
}

/// Runs `volslice render`.
pub(crate) fn run(a: RenderArgs) -> anyhow::Result<()> {
    let method: Method = a.method.parse()?;
    let (w, h) = parse_size(&a.size)?;
    let background = parse_rgb(&a.background)?;
    let options = a.options.options()?;
    // Check the output path before the (possibly long) render.
    check_output_path(&a.out)?;
    let scene = a.scene.scene()?;
    eprintln!("scene: {}", SceneArgs::describe(&scene));
    let mut spec = FrameSpec::new(w, h);
    spec.sample_distance = a.sample_distance;
    let ctx = methods::context_for(method)?;
    if let Some(ctx) = &ctx {
        eprintln!("adapter: {}", ctx.describe());
    }
    let mut renderer = methods::create(method, ctx.as_ref(), &options)?;
    let frame = renderer.render(&scene, &spec)?;
    volslice::output::write_image(&frame.image, &a.out, background)?;
    let t = frame.stats.timing;
    eprintln!(
        "{}: {}x{} at sample distance {:.4} in {:.1} ms{} -> {}",
        method.name(),
        w,
        h,
        spec.sample_distance(&scene)?,
        t.wall.as_secs_f64() * 1e3,
        t.gpu
            .map(|g| format!(" (GPU {:.1} ms)", g.as_secs_f64() * 1e3))
            .unwrap_or_default(),
        a.out.display()
    );
    Ok(())
}

fn check_output_path(p: &std::path::Path) -> anyhow::Result<()> {
    let ext = p
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if ext != "png" && ext != "exr" {
        anyhow::bail!("--out {}: the extension must be .png or .exr", p.display());
    }
    if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            anyhow::bail!(
                "--out {}: folder {} does not exist",
                p.display(),
                dir.display()
            );
        }
    }
    Ok(())
}
