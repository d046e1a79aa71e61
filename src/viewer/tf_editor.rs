//! The transfer-function editor: control points over the data's histogram.

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};

use crate::scene::transfer::{ControlPoint, TransferFunction};

use super::controls::Histogram;

/// Editor state: which point is selected or dragged.
#[derive(Clone, Debug, Default)]
pub struct TfEditor {
    selected: Option<usize>,
    dragging: Option<usize>,
}

fn color32(rgb: [f64; 3]) -> Color32 {
    Color32::from(egui::Rgba::from_rgb(
        rgb[0] as f32,
        rgb[1] as f32,
        rgb[2] as f32,
    ))
}

impl TfEditor {
    /// Shows the editor; returns the edited transfer function when the user changed it.
    ///
    /// Drag a point to move it (between its neighbours), double-click to add one, click to
    /// select; the selected point's colour, value and opacity are edited below the plot. The
    /// opacity axis is square-root scaled so the small opacities volumes need stay editable.
    pub fn ui(
        &mut self,
        ui: &mut egui::Ui,
        tf: &TransferFunction,
        hist: &Histogram,
    ) -> Option<TransferFunction> {
        let mut points = tf.points().to_vec();
        let (mut lo, mut hi) = hist.range;
        if let (Some(f), Some(l)) = (points.first(), points.last()) {
            lo = lo.min(f.value);
            hi = hi.max(l.value);
        }
        if hi <= lo {
            hi = lo + 1.0;
        }
        let width = ui.available_width().max(120.0);
        let (resp, painter) = ui.allocate_painter(Vec2::new(width, 130.0), Sense::click_and_drag());
        let rect = resp.rect;
        let plot = Rect::from_min_max(rect.min, Pos2::new(rect.max.x, rect.max.y - 14.0));
        let strip = Rect::from_min_max(Pos2::new(rect.min.x, plot.max.y + 2.0), rect.max);
        let to_screen = |v: f64, a: f64| {
            Pos2::new(
                plot.min.x + ((v - lo) / (hi - lo)) as f32 * plot.width(),
                plot.max.y - (a.clamp(0.0, 1.0).sqrt() as f32) * plot.height(),
            )
        };
        let from_screen = |p: Pos2| {
            let v = lo + f64::from((p.x - plot.min.x) / plot.width()) * (hi - lo);
            let a = f64::from(((plot.max.y - p.y) / plot.height()).clamp(0.0, 1.0));
            (v, a * a)
        };

        painter.rect_filled(plot, 0.0, Color32::from_gray(24));
        // Histogram, log counts, across the data range.
        let max = hist.counts.iter().copied().max().unwrap_or(0).max(1);
        let n = hist.counts.len().max(1);
        let lmax = (max as f64).ln_1p();
        for (i, &c) in hist.counts.iter().enumerate() {
            if c == 0 {
                continue;
            }
            let (h0, h1) = hist.range;
            let v0 = h0 + (h1 - h0) * i as f64 / n as f64;
            let v1 = h0 + (h1 - h0) * (i + 1) as f64 / n as f64;
            let x0 = to_screen(v0, 0.0).x;
            let x1 = to_screen(v1, 0.0).x.max(x0 + 1.0);
            let t = ((c as f64).ln_1p() / lmax) as f32;
            let r = Rect::from_min_max(
                Pos2::new(x0, plot.max.y - t * plot.height()),
                Pos2::new(x1, plot.max.y),
            );
            painter.rect_filled(r, 0.0, Color32::from_gray(70));
        }
        // Colour strip: the transfer function's colour at each value.
        let segs = 96;
        for s in 0..segs {
            let x0 = strip.min.x + strip.width() * s as f32 / segs as f32;
            let x1 = strip.min.x + strip.width() * (s + 1) as f32 / segs as f32;
            let v = lo + (hi - lo) * (f64::from(s) + 0.5) / f64::from(segs);
            let (rgb, _) = tf.eval(v);
            painter.rect_filled(
                Rect::from_min_max(Pos2::new(x0, strip.min.y), Pos2::new(x1 + 0.5, strip.max.y)),
                0.0,
                color32(rgb),
            );
        }
        // Opacity curve and points.
        let mut line: Vec<Pos2> = vec![Pos2::new(plot.min.x, to_screen(lo, points[0].opacity).y)];
        line.extend(points.iter().map(|p| to_screen(p.value, p.opacity)));
        if let Some(l) = points.last() {
            line.push(Pos2::new(plot.max.x, to_screen(hi, l.opacity).y));
        }
        painter.add(egui::Shape::line(line, Stroke::new(1.5, Color32::WHITE)));
        for (i, p) in points.iter().enumerate() {
            let c = to_screen(p.value, p.opacity);
            let r = if self.selected == Some(i) { 6.0 } else { 4.5 };
            painter.circle_filled(c, r, color32(p.color));
            painter.circle_stroke(c, r, Stroke::new(1.0, Color32::WHITE));
        }

        let mut changed = false;
        let nearest = |pos: Pos2, points: &[ControlPoint]| {
            points
                .iter()
                .enumerate()
                .map(|(i, p)| (i, to_screen(p.value, p.opacity).distance(pos)))
                .filter(|&(_, d)| d < 9.0)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        };
        if resp.drag_started() {
            if let Some(pos) = resp.interact_pointer_pos() {
                self.dragging = nearest(pos, &points);
                if self.dragging.is_some() {
                    self.selected = self.dragging;
                }
            }
        }
        if resp.dragged() {
            if let (Some(i), Some(pos)) = (self.dragging, resp.interact_pointer_pos()) {
                if i < points.len() {
                    let (v, a) = from_screen(pos);
                    let vmin = if i > 0 { points[i - 1].value } else { f64::MIN };
                    let vmax = points.get(i + 1).map_or(f64::MAX, |p| p.value);
                    points[i].value = v.clamp(vmin, vmax);
                    points[i].opacity = a;
                    changed = true;
                }
            }
        }
        if resp.drag_stopped() {
            self.dragging = None;
        }
        if resp.double_clicked() {
            if let Some(pos) = resp.interact_pointer_pos() {
                if nearest(pos, &points).is_none() {
                    let (v, a) = from_screen(pos);
                    let (rgb, _) = tf.eval(v);
                    let at = points.partition_point(|p| p.value <= v);
                    points.insert(
                        at,
                        ControlPoint {
                            value: v,
                            color: rgb,
                            opacity: a,
                        },
                    );
                    self.selected = Some(at);
                    changed = true;
                }
            }
        } else if resp.clicked() {
            if let Some(pos) = resp.interact_pointer_pos() {
                self.selected = nearest(pos, &points);
            }
        }

        if let Some(i) = self.selected.filter(|&i| i < points.len()) {
            ui.horizontal(|ui| {
                let mut rgb = points[i].color.map(|c| c as f32);
                if egui::color_picker::color_edit_button_rgb(ui, &mut rgb).changed() {
                    points[i].color = rgb.map(|c| f64::from(c.clamp(0.0, 1.0)));
                    changed = true;
                }
                let vmin = if i > 0 {
                    points[i - 1].value
                } else {
                    lo - (hi - lo)
                };
                let vmax = points.get(i + 1).map_or(hi + (hi - lo), |p| p.value);
                changed |= ui
                    .add(
                        egui::DragValue::new(&mut points[i].value)
                            .range(vmin..=vmax)
                            .speed((hi - lo) / 500.0)
                            .prefix("value "),
                    )
                    .changed();
                changed |= ui
                    .add(
                        egui::DragValue::new(&mut points[i].opacity)
                            .range(0.0..=1.0)
                            .speed(0.002)
                            .prefix("opacity "),
                    )
                    .changed();
                if points.len() > 1 && ui.button("delete").clicked() {
                    points.remove(i);
                    self.selected = None;
                    changed = true;
                }
            });
        } else {
            ui.label("drag points; double-click adds one; click selects");
        }
        if !changed {
            return None;
        }
        // Dragging or typing can only produce valid points; reject anything else quietly.
        TransferFunction::new(points, tf.opacity_unit_distance()).ok()
    }
}
