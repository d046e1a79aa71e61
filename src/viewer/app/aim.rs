//! The quality target: when to choose ([`AimState`]), the cost model (from the cache, or
//! calibrated on first use), the choice itself on the UI thread, and what the status says.

use super::*;

use crate::quality::{Chooser, CostModel};
use crate::render::FrameSpec;
use crate::viewer::controls::{psnr_db, AimKey, AimStep, Aimed};

impl Running {
    /// Chooses for the quality target when what it depends on changed and nothing is `held`
    /// (the camera moving or a pointer button down), after a frame that says so
    /// ([`AimState`](crate::viewer::AimState)); never twice for the same inputs. Returns
    /// whether it chose this frame (the frame then took the probes' time).
    pub(super) fn update_aim(&mut self, held: bool) -> bool {
        let Some(db) = self.settings.target_psnr_db else {
            return false;
        };
        let key = AimKey::new(&self.settings, &self.scene, &self.orbit);
        match self.aim.next(&key, held) {
            AimStep::Keep => false,
            AimStep::Wait => {
                self.window.request_redraw();
                false
            }
            AimStep::Announce => {
                // What can be refused without a probe is refused at once.
                if let Err(e) = self.settings.aim_candidates(&self.scene) {
                    self.refuse(key, e.to_string());
                    return false;
                }
                if self.cost_model.is_none() {
                    self.cost_model = CostModel::cache_dir()
                        .and_then(|d| {
                            CostModel::cached(&d, &self.ctx)
                                .map(|m| (m, CostModel::cache_file(&d, &self.ctx)))
                        })
                        .map(|(m, f)| (m, format!("cost model cached in {}", f.display())));
                }
                self.status = if self.cost_model.is_none() {
                    "calibrating the cost model on this device (first use: seconds on CPU \
                     drivers, cached afterwards), then choosing the step..."
                        .to_string()
                } else {
                    format!("choosing the step for {db:.1} dB (probe frames)...")
                };
                self.window.request_redraw();
                false
            }
            AimStep::Choose => {
                match self.choose(db) {
                    Ok(a) => {
                        self.status = format!(
                            "aimed at {db:.1} dB: {} {} at {:.3} voxel (probes {:.0} ms)",
                            a.method.name(),
                            a.classification.name(),
                            a.step_voxels,
                            a.probe_time.as_secs_f64() * 1e3
                        );
                        log::info!("viewer: {}", self.status);
                        self.aim.finish(key, Ok(a));
                    }
                    Err(e) => self.refuse(key, e.to_string()),
                }
                // A new step changes what a frame costs.
                self.times.clear();
                self.volume_times.clear();
                true
            }
        }
    }

    fn refuse(&mut self, key: AimKey, why: String) {
        self.status = format!("quality target refused (the explicit step is used): {why}");
        log::warn!("viewer: {}", self.status);
        self.aim.finish(key, Err(why));
    }

    /// The choice for `db` on the current scene, view and settings: the cost model (loaded or
    /// calibrated once per session), then `quality::Chooser` over the selected method.
    fn choose(&mut self, db: f64) -> Result<Aimed> {
        let target = crate::quality::Quality::target_psnr(db)?
            .target()
            .ok_or_else(|| Error::param("target-psnr", "no target"))?;
        let (methods, classifications) = self.settings.aim_candidates(&self.scene)?;
        let model = match &self.cost_model {
            Some((m, _)) => m.clone(),
            None => {
                let start = Instant::now();
                let (m, source) = CostModel::load_or_calibrate(&self.ctx)?;
                let source = format!("cost model {}", source.describe(start.elapsed()));
                log::info!("viewer: {source}");
                self.cost_model = Some((m.clone(), source));
                m
            }
        };
        // A chooser per choice: it borrows the context, and its renderers (one per
        // termination threshold) are dropped with it; the volume upload is shared with the
        // view's renderer.
        let mut chooser = Chooser::new(&self.ctx, model, self.settings.options());
        let (w, h) = self.view_size;
        let choice = chooser.choose(
            &self.scene,
            &FrameSpec::new(w, h),
            target,
            &methods,
            &classifications,
        )?;
        let a = Aimed::from_choice(&choice, self.scene.volume().min_spacing());
        log::info!(
            "viewer: target {target:.2e} ({:.1} dB):\n{}",
            psnr_db(target),
            choice.explain(self.scene.volume().min_spacing())
        );
        Ok(a)
    }
}
