//! The control panel and the volume's view in it: the method, format and step, the
//! options, the frame-time readout, the transfer-function editor, the orbit.

use super::*;

use crate::scene::volume::VoxelBox;
use crate::viewer::controls::psnr_db;

impl Running {
    pub(super) fn ui(&mut self, ui: &mut egui::Ui, ppp: f32) {
        if ui.input(|i| i.key_pressed(egui::Key::F12))
            || (!ui.ctx().egui_wants_keyboard_input() && ui.input(|i| i.key_pressed(egui::Key::P)))
        {
            self.actions.push(Action::Screenshot(None));
        }
        let dropped: Vec<PathBuf> = ui.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            self.actions.push(Action::Open(p));
        }
        egui::Panel::left("volslice controls")
            .resizable(false)
            .exact_size(270.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| self.volume_ui(ui, ppp));
    }

    pub(super) fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("volslice");
        self.readout(ui);
        ui.separator();
        let mut method = self.settings.method;
        egui::ComboBox::from_label("method")
            .selected_text(method_label(method))
            .show_ui(ui, |ui| {
                for m in VIEWER_METHODS {
                    ui.selectable_value(&mut method, m, method_label(m));
                }
            });
        if method != self.settings.method {
            self.actions.push(Action::SetMethod(method));
        }
        let mut fmt = self.settings.format;
        // Every format works everywhere; one the device cannot blend composites in the shader.
        let label = |f: TargetFormat| {
            if f.blendable(&self.ctx) {
                f.name().to_string()
            } else {
                format!("{} (shader)", f.name())
            }
        };
        egui::ComboBox::from_label("framebuffer")
            .selected_text(label(fmt))
            .show_ui(ui, |ui| {
                for f in TargetFormat::ALL {
                    ui.selectable_value(&mut fmt, f, label(f));
                }
            });
        self.settings.format = fmt;
        let aiming = self.aimed().is_some();
        // Labels above their sliders: beside them they were cut off at the panel's edge.
        self.step_controls(ui);
        ui.label("while moving: sample distance x");
        ui.add(egui::Slider::new(
            &mut self.settings.interaction_factor,
            1.0..=8.0,
        ));
        let s = &mut self.settings;
        let slicer = matches!(s.method, Method::AxisAligned | Method::ViewAligned);
        ui.add_enabled(
            s.method == Method::AxisAligned,
            egui::Checkbox::new(&mut s.interpolation, "two-slice interpolation"),
        );
        ui.add_enabled(
            slicer,
            egui::Checkbox::new(&mut s.opacity_correction, "opacity correction"),
        );
        ui.checkbox(&mut s.shading, "shading (headlight)");
        let gpu = s.method != Method::Reference;
        // A quality target's choice sets the threshold (a tenth of the target at most).
        ui.add_enabled(
            gpu && !aiming,
            egui::Checkbox::new(&mut s.early_termination, "early termination / culling"),
        )
        .on_disabled_hover_text("the quality target chooses the threshold");
        ui.add_enabled(
            gpu,
            egui::Checkbox::new(&mut s.empty_space_skipping, "empty-space skipping"),
        );
        // A label map is post-classified and composite only (check_scene refuses the rest).
        let labels = self.labels.is_some();
        ui.add_enabled_ui(gpu && !labels, |ui| {
            egui::ComboBox::from_label("classification")
                .selected_text(s.classification.name())
                .show_ui(ui, |ui| {
                    for c in [
                        ClassificationChoice::Auto,
                        ClassificationChoice::PostClassified,
                        ClassificationChoice::PreIntegrated,
                    ] {
                        ui.selectable_value(&mut s.classification, c, c.name());
                    }
                });
        });
        ui.label("mode");
        ui.add_enabled_ui(!labels, |ui| {
            egui::ComboBox::from_id_salt("volslice mode")
                .selected_text(s.mode.name())
                .show_ui(ui, |ui| {
                    for m in ViewerMode::ALL {
                        ui.selectable_value(&mut s.mode, m, m.name());
                    }
                })
                .response
                .on_disabled_hover_text("a label map renders in composite mode only");
        });
        if s.mode == ViewerMode::Isosurface {
            let (lo, hi) = self.scene.whole_volume().value_range();
            let mut v = s.iso_value.unwrap_or(0.5 * (lo + hi));
            ui.label("isosurface value");
            ui.add(egui::Slider::new(&mut v, lo..=hi.max(lo + f64::EPSILON)));
            s.iso_value = Some(v);
        }
        self.clip_controls(ui);
        ui.checkbox(&mut self.continuous, "render continuously");
        ui.horizontal(|ui| {
            if ui.button("reset view").clicked() {
                self.orbit = Orbit::from_camera(&self.base_camera);
            }
            if ui.button("screenshot (F12)").clicked() {
                self.actions.push(Action::Screenshot(None));
            }
        });
        ui.separator();
        if self.labels.is_some() {
            self.label_controls(ui);
        } else {
            ui.label("transfer function");
            if let Some(tf) = self
                .tf_editor
                .ui(ui, self.scene.transfer_function(), &self.histogram)
            {
                self.scene.set_transfer_function(tf);
            }
        }
        ui.separator();
        let v = self.scene.whole_volume();
        let d = v.dims();
        let (lo, hi) = v.value_range();
        ui.label(format!(
            "{}x{}x{} voxels, values {lo:.4}..{hi:.4}",
            d[0], d[1], d[2]
        ));
        if let Some(c) = self.scene.crop() {
            ui.label(format!("cropped to {c}"));
        }
        if let Some(r) = &self.refiner {
            ui.label(format!("OME-Zarr: {}", r.describe()));
        }
        ui.label(format!(
            "sample distance {:.4} world units{}",
            self.last_sample_distance,
            if self.interacting { " (moving)" } else { "" }
        ));
        ui.label(
            "drag: rotate; right/middle or shift drag: pan; wheel: zoom; ctrl drag: move the \
             clipping plane; drop a file to open it",
        );
        ui.label("The CPU reference is not offered: it takes seconds per frame.");
        if !self.status.is_empty() {
            ui.colored_label(egui::Color32::LIGHT_YELLOW, &self.status);
        }
    }

    /// The step and the quality target beside it: the sample-distance slider (read-only,
    /// showing the chosen step, while a target's choice is in use), the "aim at an error"
    /// checkbox and its slider in dB with the RMSE, and what was chosen or why it was refused.
    pub(super) fn step_controls(&mut self, ui: &mut egui::Ui) {
        ui.label("sample distance (voxels)");
        match self.aimed().copied() {
            Some(a) => {
                let mut shown = a.step_voxels;
                ui.add_enabled(
                    false,
                    egui::Slider::new(&mut shown, a.step_voxels.min(0.1)..=a.step_voxels.max(4.0))
                        .logarithmic(true),
                )
                .on_disabled_hover_text("chosen for the quality target");
            }
            None => {
                ui.add(
                    egui::Slider::new(&mut self.settings.sample_distance_voxels, 0.1..=4.0)
                        .logarithmic(true),
                );
            }
        }
        let mut on = self.settings.target_psnr_db.is_some();
        ui.checkbox(&mut on, "aim at an error");
        match (on, self.settings.target_psnr_db) {
            (true, None) => self.settings.target_psnr_db = Some(self.aim_db),
            (false, Some(db)) => {
                self.aim_db = db;
                self.settings.target_psnr_db = None;
            }
            _ => {}
        }
        let Some(db) = self.settings.target_psnr_db.as_mut() else {
            return;
        };
        ui.label("target PSNR (dB over a unit range)");
        ui.add(egui::Slider::new(db, db.min(20.0)..=db.max(70.0)).suffix(" dB"));
        let db = *db;
        ui.label(format!(
            "target RMSE {:.2e} (premultiplied RGBA)",
            10f64.powf(-db / 20.0)
        ));
        let small = |ui: &mut egui::Ui, text: String| {
            ui.label(egui::RichText::new(text).small());
        };
        if let Some(why) = self.aim.refusal() {
            ui.colored_label(
                egui::Color32::from_rgb(255, 140, 120),
                format!("refused: {why}"),
            );
            small(ui, "the explicit step above is used".into());
        } else if let Some(a) = self.aimed().copied() {
            let f = self.settings.interaction_factor;
            small(
                ui,
                format!(
                    "chosen: {}, {}\nstep {:.3} voxel, termination {}\nestimated RMSE {:.2e} \
                     ({:.1} dB), order {:.2}\nprobes {:.0} ms at {}x{}",
                    method_label(a.method),
                    a.classification.name(),
                    a.step_voxels,
                    a.termination,
                    a.estimated_rmse,
                    psnr_db(a.estimated_rmse),
                    a.order,
                    a.probe_time.as_secs_f64() * 1e3,
                    a.probe_size.0,
                    a.probe_size.1,
                ),
            );
            let moving = format!(
                "{} step x{f:.1} = {:.3} voxel: error about {:.1e} ({:.1} dB, target x \
                 {f:.1}^{:.1}), refined when it stops",
                if self.interacting {
                    "moving:"
                } else {
                    "while moving:"
                },
                a.step_voxels * f,
                a.relaxed_error(f),
                psnr_db(a.relaxed_error(f)),
                a.order
            );
            if self.interacting {
                ui.colored_label(egui::Color32::LIGHT_YELLOW, moving);
            } else {
                small(ui, moving);
            }
        } else if self.aim.is_pending() {
            small(ui, "choosing...".into());
        } else {
            small(
                ui,
                "chosen when the camera and the pointer are still".into(),
            );
        }
        if let Some((_, source)) = &self.cost_model {
            small(ui, source.clone());
        }
    }

    /// The "Clip" section: one clipping plane (off by default; its normal by azimuth and
    /// elevation or a preset, its offset, which side stays) and the crop box (a voxel range
    /// per axis of the whole volume, `lo < hi` kept, applied when the region changes).
    pub(super) fn clip_controls(&mut self, ui: &mut egui::Ui) {
        ui.separator();
        ui.strong("clip");
        let radius = self.scene.whole_volume().bounding_radius();
        let toward_eye = -self.scene.resolved_camera().forward();
        let c = &mut self.settings.clip;
        ui.checkbox(&mut c.enabled, "clipping plane");
        let mut preset = None;
        ui.add_enabled_ui(c.enabled, |ui| {
            ui.horizontal_wrapped(|ui| {
                ui.label("normal");
                for (name, n) in [
                    ("x", glam::DVec3::X),
                    ("y", glam::DVec3::Y),
                    ("z", glam::DVec3::Z),
                    ("facing the camera", toward_eye),
                ] {
                    if ui.button(name).clicked() {
                        preset = Some(n);
                    }
                }
            });
            ui.label("normal azimuth, elevation (degrees)");
            ui.add(egui::Slider::new(&mut c.azimuth_deg, -180.0..=180.0));
            ui.add(egui::Slider::new(&mut c.elevation_deg, -90.0..=90.0));
            ui.label("offset along the normal (world units)");
            c.offset = c.offset.clamp(-radius, radius);
            ui.add(egui::Slider::new(
                &mut c.offset,
                -radius..=radius.max(f64::EPSILON),
            ));
            ui.checkbox(&mut c.flip, "flip (keep the other side)");
        });
        if let Some(n) = preset {
            match c.with_normal(n) {
                Ok(next) => *c = next,
                Err(e) => self.status = format!("error: {e}"),
            }
        }

        let dims = self.scene.whole_volume().dims();
        let whole = VoxelBox::whole(dims);
        let mut b = self
            .settings
            .crop
            .filter(|b| whole.contains_box(b) && !b.is_empty())
            .unwrap_or(whole);
        ui.label("crop box (voxels, half-open)");
        for (a, axis) in ["x", "y", "z"].into_iter().enumerate() {
            let n = dims[a].max(1);
            let (mut lo, mut hi) = (b.lo[a], b.hi[a]);
            let lo_changed = ui
                .add(egui::Slider::new(&mut lo, 0..=n - 1).text(format!("{axis} from")))
                .changed();
            let hi_changed = ui
                .add(egui::Slider::new(&mut hi, 1..=n).text(format!("{axis} to")))
                .changed();
            // Keep lo < hi: the bound moved pushes the other one.
            if lo_changed && lo >= hi {
                hi = lo + 1;
            } else if hi_changed && hi <= lo {
                lo = hi - 1;
            }
            b.lo[a] = lo;
            b.hi[a] = hi;
        }
        if ui.button("reset crop").clicked() {
            b = whole;
        }
        self.settings.crop = (!b.is_whole(dims)).then_some(b);
    }

    /// The "Labels" section of a label map (in place of the scalar transfer-function editor,
    /// which would overwrite the categorical one): each label's visibility, colour and
    /// opacity; an edit rebuilds the scene's transfer function from the table, a refused one
    /// goes to the status line.
    pub(super) fn label_controls(&mut self, ui: &mut egui::Ui) {
        let Some(editor) = self.labels.as_mut() else {
            return;
        };
        ui.strong("labels");
        ui.label("visible, colour (linear RGB), opacity per label");
        let applied = editor.ui(ui).and_then(|changed| {
            if changed {
                editor.apply(&mut self.scene)
            } else {
                Ok(())
            }
        });
        if let Err(e) = applied {
            self.status = format!("error: {e}");
            log::warn!("viewer: {e}");
        }
    }

    /// stats.js-style readout: the last frames as bars, the last frame and their median.
    pub(super) fn readout(&self, ui: &mut egui::Ui) {
        let last = self.times.last().unwrap_or_default().as_secs_f64() * 1e3;
        let median = self.times.median().unwrap_or_default().as_secs_f64() * 1e3;
        let vol = self.volume_times.median().unwrap_or_default().as_secs_f64() * 1e3;
        ui.monospace(format!(
            "frame {last:6.1} ms, median {median:6.1} ms\nof {} frames; volume median {vol:.1} ms",
            self.times.len()
        ));
        let (resp, painter) =
            ui.allocate_painter(egui::vec2(ui.available_width(), 40.0), egui::Sense::hover());
        let r = resp.rect;
        painter.rect_filled(r, 0.0, egui::Color32::from_rgb(0, 0, 34));
        let scale = self
            .times
            .iter()
            .max()
            .unwrap_or_default()
            .as_secs_f64()
            .max(1e-3);
        let n = 120.0;
        let bw = r.width() / n;
        let offset = n as usize - self.times.len();
        for (i, t) in self.times.iter().enumerate() {
            let x = r.min.x + (offset + i) as f32 * bw;
            let hgt = (t.as_secs_f64() / scale) as f32 * r.height();
            painter.rect_filled(
                egui::Rect::from_min_max(egui::pos2(x, r.max.y - hgt), egui::pos2(x + bw, r.max.y)),
                0.0,
                egui::Color32::from_rgb(0, 255, 255),
            );
        }
        let my = r.max.y - (median / 1e3 / scale) as f32 * r.height();
        painter.line_segment(
            [egui::pos2(r.min.x, my), egui::pos2(r.max.x, my)],
            egui::Stroke::new(1.0, egui::Color32::YELLOW),
        );
    }

    pub(super) fn volume_ui(&mut self, ui: &mut egui::Ui, ppp: f32) {
        let rect = ui.available_rect_before_wrap();
        let px = (
            ((rect.width() * ppp).round() as u32).max(1),
            ((rect.height() * ppp).round() as u32).max(1),
        );
        if px != self.view_size {
            self.view_size = px;
            ui.ctx().request_repaint();
        }
        self.view_center = rect.center();
        let resp = match self.volume_tex {
            Some(id) => ui.put(
                rect,
                egui::Image::new((id, rect.size())).sense(egui::Sense::click_and_drag()),
            ),
            None => {
                ui.ctx().request_repaint();
                ui.allocate_rect(rect, egui::Sense::click_and_drag())
            }
        };
        let (shift, ctrl) = ui.input(|i| (i.modifiers.shift, i.modifiers.ctrl));
        let delta = resp.drag_delta() * ppp;
        let mut moving = false;
        if resp.dragged_by(egui::PointerButton::Primary) && ctrl && self.settings.clip.enabled {
            self.drag_clip_plane(f64::from(delta.x), f64::from(delta.y));
        } else if resp.dragged_by(egui::PointerButton::Primary) && !shift {
            self.orbit.rotate(f64::from(delta.x), f64::from(delta.y));
            moving = true;
        } else if resp.dragged() {
            let (w, h) = self.view_size;
            self.orbit.pan(
                &self.scene.resolved_camera(),
                self.scene.whole_volume().bounding_radius(),
                w,
                h,
                f64::from(delta.x),
                f64::from(delta.y),
            );
            moving = true;
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.orbit.zoom_by(f64::from(scroll) / 50.0);
                moving = true;
            }
        }
        self.interacting = moving || resp.dragged();
    }
}

impl Running {
    /// A ctrl drag of `(dx, dy)` pixels in the view: the clipping plane's offset follows the
    /// pointer along the normal's direction on screen (up the screen where the normal points
    /// nearly along the view), within the whole volume's bounding radius.
    fn drag_clip_plane(&mut self, dx: f64, dy: f64) {
        let radius = self.scene.whole_volume().bounding_radius();
        let (w, h) = self.view_size;
        let camera = self.scene.resolved_camera();
        let Ok(f) = camera.frame(radius, w.max(1), h.max(1)) else {
            return;
        };
        let depth = if f.perspective {
            (f.eye - camera.target).length()
        } else {
            1.0
        };
        // World units per pixel at the target's depth.
        let per_px = 2.0 * f.half_height * depth / f64::from(h.max(1));
        let c = &mut self.settings.clip;
        let n = c.normal();
        // Pixels (x right, y down) a point moves per world unit along the normal.
        let (sx, sy) = (n.dot(f.right), -n.dot(f.up));
        let s2 = sx * sx + sy * sy;
        let t = if s2 > 0.09 {
            per_px * (dx * sx + dy * sy) / s2
        } else {
            -per_px * dy
        };
        if t.is_finite() {
            c.offset = (c.offset + t).clamp(-radius, radius);
        }
    }
}

pub(super) fn method_label(m: Method) -> &'static str {
    match m {
        Method::Raycast => "ray casting (GPU)",
        Method::AxisAligned => "axis-aligned slices",
        Method::ViewAligned => "view-aligned slices",
        Method::Reference => "CPU reference",
    }
}
