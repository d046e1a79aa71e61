//! A rotation through the axis-aligned stack switch, so popping can be seen and measured:
//! frames at azimuths `a0..a1`, and the frame-to-frame RMSE of each method, where a method
//! that pops jumps at the switch while the ray caster changes smoothly.

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::image::Image;
use crate::measure::draw::Canvas;
use crate::measure::metrics;
use crate::methods::axis_aligned::{Axis, AxisAlignedOptions, Stack};
use crate::methods::raycast::RaycastOptions;
use crate::methods::{AllOptions, MethodConfig};
use crate::render::{FrameSpec, Method};
use crate::scene::Scene;

/// The methods followed through the rotation, with their plot colours.
const TRACKS: [(&str, Method, [u8; 3]); 3] = [
    ("axis-aligned", Method::AxisAligned, [240, 120, 60]),
    ("view-aligned", Method::ViewAligned, [90, 170, 250]),
    ("raycast", Method::Raycast, [130, 220, 120]),
];

/// Frames and frame-to-frame differences of a rotation.
#[derive(Clone, Debug)]
pub struct Turntable {
    /// Azimuths in degrees.
    pub angles: Vec<f64>,
    /// Axis-aligned frames, one per angle.
    pub axis_frames: Vec<Image>,
    /// Stack used per axis-aligned frame.
    pub stacks: Vec<Axis>,
    /// Per method: RMSE (RGB) between consecutive frames; entry `i` compares angles `i` and `i + 1`.
    pub steps: Vec<(String, Vec<f64>)>,
}

/// Renders the rotation. Ray casting runs without early termination.
pub fn run(
    scene: &Scene,
    ctx: Option<&GpuContext>,
    options: &AllOptions,
    spec: FrameSpec,
    a0: f64,
    a1: f64,
    n: usize,
) -> Result<Turntable> {
    if n < 2 || a0.is_nan() || a1.is_nan() || a0 >= a1 {
        return Err(Error::param(
            "angles",
            format!("need a0 < a1 and n >= 2, got {a0}..{a1}:{n}"),
        ));
    }
    let angles: Vec<f64> = (0..n)
        .map(|i| a0 + (a1 - a0) * i as f64 / (n - 1) as f64)
        .collect();
    let mut steps = Vec::new();
    let mut axis_frames = Vec::new();
    let mut stacks = Vec::new();
    for (name, method, _) in TRACKS {
        let config = match options.config(method) {
            MethodConfig::Raycast(o) => MethodConfig::Raycast(RaycastOptions {
                early_termination: crate::scene::optics::Termination::Off,
                ..o
            }),
            MethodConfig::AxisAligned(o) => MethodConfig::AxisAligned(AxisAlignedOptions {
                stack: Stack::Auto,
                ..o
            }),
            c => c,
        };
        let mut r = config.renderer(ctx)?;
        let mut prev: Option<Image> = None;
        let mut d = Vec::with_capacity(n - 1);
        for &az in &angles {
            let mut s = scene.clone();
            s.camera.azimuth_deg = az;
            let f = r.render(&s, &spec)?;
            if let Some(p) = &prev {
                d.push(metrics::compare_all(&f.image, p)?.rmse_color);
            }
            if method == Method::AxisAligned {
                let cam = s.camera_frame(spec.width, spec.height)?;
                stacks.push(Axis::of_direction(
                    crate::methods::axis_aligned::selection_direction(&cam),
                ));
                axis_frames.push(f.image.clone());
            }
            prev = Some(f.image);
        }
        steps.push((name.to_string(), d));
    }
    Ok(Turntable {
        angles,
        axis_frames,
        stacks,
        steps,
    })
}

impl Turntable {
    /// A table of frame-to-frame RMSE per step and method.
    pub fn table(&self) -> String {
        let mut s = format!("{:>16}", "azimuth step");
        for (name, _) in &self.steps {
            s += &format!(" {name:>14}");
        }
        s.push('\n');
        for i in 0..self.angles.len() - 1 {
            s += &format!("{:>7.2}..{:<7.2}", self.angles[i], self.angles[i + 1]);
            for (_, d) in &self.steps {
                s += &format!(" {:>14.3e}", d[i]);
            }
            if self.stacks.get(i) != self.stacks.get(i + 1) {
                s += "  <- stack switch";
            }
            s.push('\n');
        }
        s
    }

    /// The axis-aligned frames in a grid, the frame-to-frame RMSE of each method plotted under
    /// them.
    pub fn sheet(&self, background: [f32; 3]) -> Result<Canvas> {
        let first = self
            .axis_frames
            .first()
            .ok_or_else(|| Error::param("angles", "no frames"))?;
        let (fw, fh) = (first.width(), first.height());
        let cols = self.axis_frames.len().min(7) as u32;
        let rows = (self.axis_frames.len() as u32).div_ceil(cols);
        let pad = 6u32;
        let plot_h = 220u32;
        let width = (cols * (fw + pad) + pad).max(560);
        let height = 16 + rows * (fh + pad + 12) + plot_h + 40;
        let mut c = Canvas::new(width, height, [24, 24, 28]);
        c.text(
            6,
            4,
            "axis-aligned slicing through the stack switch",
            1,
            [235, 235, 235],
        );
        for (i, img) in self.axis_frames.iter().enumerate() {
            let (col, row) = (i as u32 % cols, i as u32 / cols);
            let x = i64::from(pad + col * (fw + pad));
            let y = i64::from(16 + row * (fh + pad + 12));
            c.paste(img, x, y, background);
            let stack = format!("{:.1} {:?}", self.angles[i], self.stacks[i]);
            c.text(x, y + i64::from(fh) + 2, &stack, 1, [200, 200, 200]);
        }
        // Plot: x = step midpoint angle, y = RMSE (linear, 0 at the bottom).
        let top = i64::from(16 + rows * (fh + pad + 12) + 12);
        let (left, right) = (50i64, i64::from(width) - 12);
        let bottom = top + i64::from(plot_h);
        let ymax = self
            .steps
            .iter()
            .flat_map(|(_, d)| d.iter().copied())
            .fold(1e-9, f64::max);
        let grey = [110, 110, 110];
        c.line(left, bottom, right, bottom, grey);
        c.line(left, top, left, bottom, grey);
        c.text(4, top, &format!("{ymax:.1e}"), 1, [200, 200, 200]);
        c.text(4, bottom - 8, "0", 1, [200, 200, 200]);
        let a0 = self.angles[0];
        let a1 = self.angles[self.angles.len() - 1];
        let px = |a: f64| left + ((a - a0) / (a1 - a0) * (right - left) as f64) as i64;
        let py = |v: f64| bottom - (v / ymax * (bottom - top) as f64) as i64;
        for (k, (name, d)) in self.steps.iter().enumerate() {
            let colour = TRACKS[k].2;
            let mut last: Option<(i64, i64)> = None;
            for (i, v) in d.iter().enumerate() {
                let p = (px(0.5 * (self.angles[i] + self.angles[i + 1])), py(*v));
                c.marker(p.0, p.1, 2, colour);
                if let Some(l) = last {
                    c.line(l.0, l.1, p.0, p.1, colour);
                }
                last = Some(p);
            }
            c.text(left + 8 + k as i64 * 140, bottom + 8, name, 1, colour);
        }
        c.text(
            left + 8,
            bottom + 22,
            &format!("frame-to-frame RMSE (RGB) vs azimuth {a0:.1}..{a1:.1} deg"),
            1,
            [200, 200, 200],
        );
        Ok(c)
    }
}
