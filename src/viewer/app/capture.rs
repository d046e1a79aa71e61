//! Screenshots and the self-test: the frame texture read back, scripted input driven.

use super::*;

use crate::scene::volume::VoxelBox;
use crate::viewer::controls::ClipControl;

impl Running {
    /// Reads the frame texture (UI included) back and writes it as PNG.
    pub(super) fn save_screenshot(&self, path: &Path) -> Result<()> {
        let (w, h) = (self.config.width, self.config.height);
        let bgra = matches!(
            self.config.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let rgba = matches!(
            self.config.format,
            wgpu::TextureFormat::Rgba8Unorm | wgpu::TextureFormat::Rgba8UnormSrgb
        );
        if !(bgra || rgba) {
            return Err(Error::param(
                "screenshot",
                format!(
                    "surface format {:?} is not 8-bit RGBA/BGRA",
                    self.config.format
                ),
            ));
        }
        let padded = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let device = self.ctx.device();
        // The frame drew the volume's frame and sampled it (the display pass): GL must finish
        // it before the copy (GpuContext::settle_before_readback).
        self.ctx.settle_before_readback()?;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("volslice screenshot"),
            size: u64::from(padded) * u64::from(h),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        self.ctx.scoped("reading back the screenshot", || {
            let mut enc = device.create_command_encoder(&Default::default());
            enc.copy_texture_to_buffer(
                self.frame.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
            );
            self.ctx.queue().submit([enc.finish()]);
            Ok(())
        })?;
        let mut out = Vec::with_capacity((w * h * 4) as usize);
        {
            let data = self.ctx.map_read(buffer.slice(..))?;
            for row in data.chunks(padded as usize).take(h as usize) {
                for px in row[..(w * 4) as usize].chunks_exact(4) {
                    if bgra {
                        out.extend_from_slice(&[px[2], px[1], px[0], 255]);
                    } else {
                        out.extend_from_slice(&[px[0], px[1], px[2], 255]);
                    }
                }
            }
        }
        buffer.unmap();
        let img = image::RgbaImage::from_raw(w, h, out)
            .ok_or_else(|| Error::Readback("screenshot size mismatch".into()))?;
        img.save(path).map_err(Error::from)
    }

    /// The self-test: after startup, a pointer drag on the volume (through egui's input, the
    /// same path as the mouse), a method switch (the same action as the method box), the
    /// clipping plane and a crop enabled (the settings the clip section writes; the covered
    /// pixels counted before and after), for a label map its first visible label hidden (the
    /// edit the Labels section makes; the covered pixels counted after), a few frames, then a
    /// screenshot and exit.
    pub(super) fn drive_autotest(&mut self, raw: &mut egui::RawInput) {
        let center = self.view_center;
        // The frames that count the covered pixels (the last frame's, read back first).
        let next = self.autotest.as_ref().map_or(0, |t| t.frame + 1);
        let covered = matches!(next, 15 | 17 | 21)
            .then(|| self.covered_pixels())
            .flatten();
        // A label map's self-test goes on to hide a label, then takes the screenshot.
        let screenshot_at = if self.labels.is_some() { 22 } else { 18 };
        // An OME-Zarr store's self-test then zooms in 3x, and takes the screenshot once the
        // still view's detail is read (or its read failed), within a minute.
        let refining = self
            .refiner
            .as_ref()
            .map(|r| r.busy() || *r.last() == super::super::Refinement::Reading);
        let Some(t) = self.autotest.as_mut() else {
            return;
        };
        t.frame += 1;
        let f = t.frame;
        let ev = &mut raw.events;
        let drag = |k: f32| center + egui::vec2(12.0 * k, 4.0 * k);
        match f {
            4 => ev.push(egui::Event::PointerMoved(center)),
            5 => ev.push(egui::Event::PointerButton {
                pos: center,
                button: egui::PointerButton::Primary,
                pressed: true,
                modifiers: egui::Modifiers::NONE,
            }),
            6..=10 => ev.push(egui::Event::PointerMoved(drag((f - 5) as f32))),
            11 => ev.push(egui::Event::PointerButton {
                pos: drag(5.0),
                button: egui::PointerButton::Primary,
                pressed: false,
                modifiers: egui::Modifiers::NONE,
            }),
            13 => {
                let i = VIEWER_METHODS
                    .iter()
                    .position(|&m| m == t.start_method)
                    .unwrap_or(0);
                let next = VIEWER_METHODS[(i + 2) % VIEWER_METHODS.len()];
                t.switched_to = Some(next);
                self.actions.push(Action::SetMethod(next));
            }
            15 => {
                t.covered_before = covered;
                // Keeps x <= 0 (half the volume, seen from the side) and the middle three
                // quarters along y.
                let clip = ClipControl {
                    enabled: true,
                    offset: 0.0,
                    ..ClipControl::default()
                };
                self.settings.clip = clip.with_normal(glam::DVec3::X).unwrap_or(clip);
                let d = self.scene.whole_volume().dims();
                self.settings.crop = Some(VoxelBox {
                    lo: [0, d[1] / 8, 0],
                    hi: [d[0], d[1] - d[1] / 8, d[2]],
                });
                t.cut = Some((self.settings.clip, self.settings.crop));
            }
            17 => t.covered_after = covered,
            19 => {
                if let Some(editor) = self.labels.as_mut() {
                    let first = editor.table().entries().iter().find(|e| e.visible);
                    let hidden = match first.map(|e| e.value) {
                        Some(v) => editor
                            .set_visible(v, false)
                            .and_then(|()| editor.apply(&mut self.scene))
                            .map(|()| v),
                        None => Err(Error::param("autotest", "no visible label to hide")),
                    };
                    match hidden {
                        Ok(v) => t.hidden_label = Some(v),
                        Err(e) => self.status = format!("error: {e}"),
                    }
                }
            }
            21 => t.covered_hidden = covered,
            f if f == screenshot_at && refining.is_some() => self.orbit.zoom *= 3.0,
            f if f == screenshot_at => self.actions.push(Action::Screenshot(Some(t.out.clone()))),
            f if f > screenshot_at + 1
                && refining.is_some_and(|busy| !busy || t.started.elapsed().as_secs() > 60) =>
            {
                self.actions.push(Action::Screenshot(Some(t.out.clone())));
            }
            _ => {}
        }
    }

    /// With a quality target: the last outcome was made for the final scene and settings, and
    /// where it is a choice the last frame took its step (a refusal passes, with its message).
    fn check_autotest_target(&self) -> Result<()> {
        let Some(db) = self.settings.target_psnr_db else {
            return Ok(());
        };
        let key = crate::viewer::controls::AimKey::new(&self.settings, &self.scene, &self.orbit);
        if !self.aim.is_for(&key) {
            return Err(Error::param(
                "autotest",
                format!(
                    "the quality target was not chosen for the final scene (status {:?})",
                    self.status
                ),
            ));
        }
        if let Some(why) = self.aim.refusal() {
            println!("autotest: target {db:.1} dB refused: {why}");
            return Ok(());
        }
        let Some(a) = self.aimed() else {
            return Err(Error::param(
                "autotest",
                "the quality target's choice is for another method",
            ));
        };
        let voxel = self.scene.volume().min_spacing();
        let last = self.last_sample_distance / voxel;
        println!(
            "autotest: target {db:.1} dB: {} {} at {:.4} voxel, termination {}, estimated RMSE \
             {:.2e} (order {:.2}), probes {:.0} ms at {}x{}; last frame at {last:.4} voxel; {}",
            a.method.name(),
            a.classification.name(),
            a.step_voxels,
            a.termination,
            a.estimated_rmse,
            a.order,
            a.probe_time.as_secs_f64() * 1e3,
            a.probe_size.0,
            a.probe_size.1,
            self.cost_model
                .as_ref()
                .map_or("no cost model", |(_, s)| s.as_str()),
        );
        if (last - a.step_voxels).abs() > 1e-9 * a.step_voxels {
            return Err(Error::param(
                "autotest",
                format!(
                    "the last frame took {last} voxel, not the chosen step {}",
                    a.step_voxels
                ),
            ));
        }
        if a.estimated_rmse.is_nan() || a.estimated_rmse > a.target {
            return Err(Error::param(
                "autotest",
                format!(
                    "the choice's estimate {:.2e} misses the target {:.2e}",
                    a.estimated_rmse, a.target
                ),
            ));
        }
        Ok(())
    }

    /// For an OME-Zarr store: the zoomed still view drew the detail it needs where the scene's
    /// level is coarser than level 0 (else the scene's level).
    fn check_autotest_refinement(&self) -> Result<()> {
        use super::super::Refinement;
        let Some(r) = &self.refiner else {
            return Ok(());
        };
        println!("autotest: zoomed 3x, {}", r.describe());
        let want = match r.source().base.level {
            0 => Refinement::Base,
            _ => Refinement::Detail,
        };
        if *r.last() != want {
            return Err(Error::param(
                "autotest",
                format!(
                    "the zoomed still view drew {:?}, not {want:?}: {}",
                    r.last(),
                    r.describe()
                ),
            ));
        }
        Ok(())
    }

    /// Pixels of the last volume frame with alpha above 0.01 (`None` before the first frame
    /// or when it cannot be read back).
    fn covered_pixels(&self) -> Option<usize> {
        let image = self.view.target()?.read(&self.ctx).ok()?;
        Some(image.pixels().iter().filter(|p| p[3] > 0.01).count())
    }

    pub(super) fn finish_autotest(&self, t: &Autotest, path: &Path) -> Result<()> {
        let rotated = (self.orbit.azimuth_deg - t.start_azimuth).abs() > 1.0;
        let switched = t.switched_to == Some(self.settings.method)
            && self.view.method() == Some(self.settings.method);
        println!(
            "autotest: {:?} {}: azimuth {:.1} -> {:.1}, elevation {:.1}, method {} -> {}, {} frames \
             in {:.2} s, median frame {:.1} ms (volume {:.1} ms), wrote {} ({}x{})",
            self.ctx.info().backend,
            self.ctx.info().name,
            t.start_azimuth,
            self.orbit.azimuth_deg,
            self.orbit.elevation_deg,
            t.start_method.name(),
            self.settings.method.name(),
            t.frame,
            t.started.elapsed().as_secs_f64(),
            self.times.median().unwrap_or_default().as_secs_f64() * 1e3,
            self.volume_times.median().unwrap_or_default().as_secs_f64() * 1e3,
            path.display(),
            self.config.width,
            self.config.height,
        );
        if !rotated {
            return Err(Error::param(
                "autotest",
                "the drag did not rotate the camera",
            ));
        }
        if !switched {
            return Err(Error::param("autotest", "the method switch did not take"));
        }
        let (before, after) = (t.covered_before.unwrap_or(0), t.covered_after.unwrap_or(0));
        println!(
            "autotest: clip plane x <= 0 and crop {}: covered pixels {before} -> {after}, \
             clip planes {}, status {:?}",
            self.scene
                .crop()
                .map_or("none".to_string(), |c| c.to_string()),
            self.scene.clip_planes().len(),
            self.status,
        );
        let applied = t.cut.is_some_and(|(clip, crop)| {
            self.settings.clip == clip
                && self.settings.crop == crop
                && self.scene.crop() == crop
                && self.scene.clip_planes().len() == 1
        });
        if !applied {
            return Err(Error::param(
                "autotest",
                "the clipping plane or the crop did not reach the scene",
            ));
        }
        if !(after > 0 && after < before) {
            return Err(Error::param(
                "autotest",
                format!(
                    "the clipping plane and the crop did not cut the image: covered pixels \
                     {before} -> {after}"
                ),
            ));
        }
        self.check_autotest_target()?;
        self.check_autotest_refinement()?;
        if let Some(editor) = &self.labels {
            let hidden = t.covered_hidden.unwrap_or(0);
            let Some(v) = t.hidden_label else {
                return Err(Error::param(
                    "autotest",
                    format!("no label was hidden (status {:?})", self.status),
                ));
            };
            println!(
                "autotest: label map of {} labels, label {v} hidden: covered pixels {after} -> \
                 {hidden}",
                editor.table().entries().len()
            );
            let gone = editor.table().entry(v).is_some_and(|e| !e.visible)
                && self.scene.transfer_function().eval(v as f64).1 == 0.0;
            if !gone {
                return Err(Error::param(
                    "autotest",
                    format!("hiding label {v} did not reach the transfer function"),
                ));
            }
            if hidden >= after {
                return Err(Error::param(
                    "autotest",
                    format!("hiding label {v} did not uncover pixels: covered {after} -> {hidden}"),
                ));
            }
        }
        Ok(())
    }
}
