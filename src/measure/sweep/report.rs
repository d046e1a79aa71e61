//! The sweep as CSV, Markdown tables and the Pareto plot.

use super::*;

/// The CSV header of [`Sweep::to_csv`].
pub const CSV_COLUMNS: &[&str] = &[
    "scene",
    "method",
    "label",
    "format",
    "sample_distance_vox",
    "sample_distance",
    "slices",
    "median_ms",
    "gpu_timed",
    "median_wall_ms",
    "geometry_cpu_us",
    "gpu_memory_bytes",
    "rmse_rgb",
    "psnr_rgb",
    "max_rgb",
    "rmse_alpha",
    "psnr_alpha",
    "max_alpha",
    "ssim",
    "samples",
    "samples_kind",
    "samples_per_s",
    "fill_triangles",
    "fill_ms",
    "fill_samples_per_s",
    "fill_ratio",
    "fragments_gpu",
    "classification",
    "early_termination",
    "classification_reason",
];

const COLOURS: [[u8; 3]; 10] = [
    [86, 180, 233],
    [0, 158, 115],
    [230, 159, 0],
    [213, 94, 0],
    [204, 121, 167],
    [240, 228, 66],
    [0, 114, 178],
    [120, 120, 120],
    [153, 79, 0],
    [30, 30, 30],
];

impl Sweep {
    /// The rows as CSV, columns [`CSV_COLUMNS`]; PSNR of identical images is `inf`.
    pub fn to_csv(&self) -> String {
        let mut s = CSV_COLUMNS.join(",");
        s.push('\n');
        for r in &self.rows {
            let m = &r.metrics;
            s += &format!(
                "\"{}\",{},\"{}\",{},{},{},{},{},{},{},{},{},{:e},{},{:e},{:e},{},{:e},{},{},\"{}\",{:e},{},{},{:e},{},{},{},{},\"{}\"\n",
                r.scene,
                r.method.name(),
                r.label,
                r.format.name(),
                r.sample_distance_vox,
                r.sample_distance,
                r.slices.map(|n| n.to_string()).unwrap_or_default(),
                r.time.as_secs_f64() * 1e3,
                r.gpu_timed,
                r.wall.as_secs_f64() * 1e3,
                r.geometry_cpu
                    .map(|d| format!("{:.1}", d.as_secs_f64() * 1e6))
                    .unwrap_or_default(),
                r.gpu_memory_bytes,
                m.rmse_color,
                m.psnr_color,
                m.max_abs_color,
                m.rmse_alpha,
                m.psnr_alpha,
                m.max_abs_alpha,
                m.ssim,
                r.samples,
                r.samples_kind,
                r.samples_per_s(),
                r.baseline.triangles,
                r.baseline.ms(),
                r.baseline.samples_per_s,
                r.fill_ratio(),
                r.fragments.map(|f| f.to_string()).unwrap_or_default(),
                r.classification.map(|d| d.chosen.name()).unwrap_or_default(),
                r.termination.map(|t| t.to_string()).unwrap_or_default(),
                r.classification.map(|d| d.reason()).unwrap_or_default(),
            );
        }
        s
    }

    /// The scenes in the order they were swept.
    pub fn scene_names(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for r in &self.rows {
            if !names.contains(&r.scene) {
                names.push(r.scene.clone());
            }
        }
        names
    }

    /// The entry labels in sweep order.
    pub fn labels(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for r in &self.rows {
            if !names.contains(&r.label) {
                names.push(r.label.clone());
            }
        }
        names
    }

    /// The points on the time-error Pareto front of one scene (RGB RMSE against median
    /// time), fastest first: no other row is both faster and more accurate.
    pub fn pareto(&self, scene: &str) -> Vec<&SweepRow> {
        let mut rows: Vec<&SweepRow> = self.rows.iter().filter(|r| r.scene == scene).collect();
        rows.sort_by(|a, b| {
            a.time
                .cmp(&b.time)
                .then(a.metrics.rmse_color.total_cmp(&b.metrics.rmse_color))
        });
        let mut front = Vec::new();
        let mut best = f64::INFINITY;
        for r in rows {
            if r.metrics.rmse_color < best {
                best = r.metrics.rmse_color;
                front.push(r);
            }
        }
        front
    }

    /// A Markdown table per scene: one row per configuration.
    pub fn markdown_tables(&self) -> String {
        let mut s = String::new();
        for scene in self.scene_names() {
            s += &format!("### {scene}\n\n");
            s += "| method | format | step (vox) | classification | T | slices | ms/frame | geometry CPU (us) | GPU MiB | RMSE rgb | PSNR dB | max rgb | RMSE a | Msamples/s | fill Msamples/s | ratio | GPU fragments |\n";
            s += "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
            for r in self.rows.iter().filter(|r| r.scene == scene) {
                let m = &r.metrics;
                s += &format!(
                    "| {} | {} | {} | {} | {} | {} | {:.1}{} | {} | {:.1} | {:.2e} | {:.1} | {:.2e} | {:.2e} | {:.0} | {:.0} | {:.2} | {} |\n",
                    r.label,
                    r.format.name(),
                    r.sample_distance_vox,
                    r.classification.map_or_else(
                        || "-".to_string(),
                        |d| format!(
                            "{}{}",
                            d.chosen.name(),
                            if d.estimate.is_some() { " (auto)" } else { "" }
                        )
                    ),
                    r.termination.map_or_else(|| "off".to_string(), |t| t.to_string()),
                    r.slices.map(|n| n.to_string()).unwrap_or_else(|| "-".into()),
                    r.time.as_secs_f64() * 1e3,
                    if r.gpu_timed { "" } else { " (wall)" },
                    r.geometry_cpu
                        .map(|d| format!("{:.0}", d.as_secs_f64() * 1e6))
                        .unwrap_or_else(|| "-".into()),
                    r.gpu_memory_bytes as f64 / (1024.0 * 1024.0),
                    m.rmse_color,
                    m.psnr_color,
                    m.max_abs_color,
                    m.rmse_alpha,
                    r.samples_per_s() / 1e6,
                    r.baseline.samples_per_s / 1e6,
                    r.fill_ratio(),
                    r.fragments
                        .map_or_else(|| "-".into(), |f| format!("{:.2e}", f as f64)),
                );
            }
            s.push('\n');
        }
        s
    }

    /// Per scene and method: the median fill ratio over all its rows, and its range.
    pub fn fill_ratio_summary(&self) -> Vec<(String, String, f64, f64, f64)> {
        let mut out = Vec::new();
        for scene in self.scene_names() {
            for label in self.labels() {
                let mut v: Vec<f64> = self
                    .rows
                    .iter()
                    .filter(|r| r.scene == scene && r.label == label)
                    .map(SweepRow::fill_ratio)
                    .collect();
                if v.is_empty() {
                    continue;
                }
                v.sort_by(f64::total_cmp);
                out.push((
                    scene.clone(),
                    label.clone(),
                    v[v.len() / 2],
                    v[0],
                    v[v.len() - 1],
                ));
            }
        }
        out
    }

    /// The Pareto chart: one panel per scene, RGB RMSE against the median frame time (both
    /// logarithmic), one colour per method, one marker per format, each (method, format)
    /// series joined in order of sample distance, the Pareto front drawn as a staircase.
    pub fn plot(&self) -> Canvas {
        let scenes = self.scene_names();
        let labels = self.labels();
        let (pw, ph) = (560i64, 420i64);
        let (ml, mr, mt, mb) = (70i64, 20i64, 40i64, 50i64);
        let legend_h = 30 + 14 * (labels.len() as i64 + 4);
        let cols = scenes.len().max(1) as i64;
        let width = cols * (ml + pw + mr);
        let height = mt + ph + mb + legend_h;
        let mut c = Canvas::new(width as u32, height as u32, [250, 250, 250]);
        let ink = [30, 30, 30];
        let grid = [215, 215, 215];
        for (si, scene) in scenes.iter().enumerate() {
            let rows: Vec<&SweepRow> = self.rows.iter().filter(|r| &r.scene == scene).collect();
            let x0 = si as i64 * (ml + pw + mr) + ml;
            let y0 = mt;
            let t = |r: &SweepRow| (r.time.as_secs_f64() * 1e3).max(1e-3).log10();
            let e = |r: &SweepRow| r.metrics.rmse_color.max(1e-7).log10();
            let (mut tx0, mut tx1, mut ey0, mut ey1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for r in &rows {
                tx0 = tx0.min(t(r));
                tx1 = tx1.max(t(r));
                ey0 = ey0.min(e(r));
                ey1 = ey1.max(e(r));
            }
            if rows.is_empty() {
                (tx0, tx1, ey0, ey1) = (0.0, 1.0, -3.0, -1.0);
            }
            let (tx0, tx1) = (tx0.floor(), tx1.ceil().max(tx0.floor() + 1.0));
            let (ey0, ey1) = (ey0.floor(), ey1.ceil().max(ey0.floor() + 1.0));
            let px = |lt: f64| x0 + ((lt - tx0) / (tx1 - tx0) * pw as f64).round() as i64;
            let py = |le: f64| y0 + ph - ((le - ey0) / (ey1 - ey0) * ph as f64).round() as i64;
            for d in (tx0 as i64)..=(tx1 as i64) {
                for m in [1.0, 2.0, 5.0] {
                    let lt = d as f64 + f64::log10(m);
                    if lt > tx1 + 1e-9 {
                        continue;
                    }
                    let x = px(lt);
                    c.line(x, y0, x, y0 + ph, grid);
                    let label = format_decade(d, m, "ms");
                    let lw = i64::from(Canvas::text_width(&label, 1));
                    c.text(x - lw / 2, y0 + ph + 6, &label, 1, ink);
                }
            }
            for d in (ey0 as i64)..=(ey1 as i64) {
                let y = py(d as f64);
                c.line(x0, y, x0 + pw, y, grid);
                let label = format!("1e{d}");
                let lw = i64::from(Canvas::text_width(&label, 1));
                c.text(x0 - lw - 6, y - 4, &label, 1, ink);
            }
            c.line(x0, y0, x0, y0 + ph, ink);
            c.line(x0, y0 + ph, x0 + pw, y0 + ph, ink);
            c.line(x0 + pw, y0, x0 + pw, y0 + ph, ink);
            c.line(x0, y0, x0 + pw, y0, ink);
            let scale = if Canvas::text_width(scene, 2) as i64 <= pw {
                2
            } else {
                1
            };
            c.text(x0, 8, scene, scale, ink);
            let xl = "median frame time (ms, log)";
            c.text(
                x0 + pw / 2 - i64::from(Canvas::text_width(xl, 1)) / 2,
                y0 + ph + 22,
                xl,
                1,
                ink,
            );
            c.text(
                x0 - ml + 4,
                y0 - 14,
                "RMSE rgb vs CPU f64 ref (log)",
                1,
                ink,
            );
            // The front first, so the markers sit on top of it.
            let front = self.pareto(scene);
            let mut prev: Option<(i64, i64)> = None;
            for r in &front {
                let (x, y) = (px(t(r)), py(e(r)));
                if let Some((a, b)) = prev {
                    c.line(a, b, x, b, [120, 120, 120]);
                    c.line(x, b, x, y, [120, 120, 120]);
                }
                prev = Some((x, y));
            }
            for (li, label) in labels.iter().enumerate() {
                let col = COLOURS[li % COLOURS.len()];
                for format in TargetFormat::ALL {
                    let mut series: Vec<&&SweepRow> = rows
                        .iter()
                        .filter(|r| &r.label == label && r.format == format)
                        .collect();
                    series.sort_by(|a, b| b.sample_distance_vox.total_cmp(&a.sample_distance_vox));
                    for w in series.windows(2) {
                        c.line(px(t(w[0])), py(e(w[0])), px(t(w[1])), py(e(w[1])), col);
                    }
                    for r in series {
                        format_marker(&mut c, px(t(r)), py(e(r)), format, col);
                    }
                }
            }
        }
        // Legend under the panels.
        let ly = mt + ph + mb + 6;
        let mut y = ly;
        let sds = &self.config.sample_distances_vox;
        let range = match (sds.first(), sds.last()) {
            (Some(a), Some(b)) => format!("{a} -> {b}"),
            _ => String::new(),
        };
        c.text(
            ml,
            y,
            &format!("methods (lines join sample distances {range} voxel, in sweep order):"),
            1,
            ink,
        );
        y += 14;
        for (li, label) in labels.iter().enumerate() {
            let col = COLOURS[li % COLOURS.len()];
            c.fill_rect(ml, y, 20, 8, col);
            c.text(ml + 28, y, label, 1, ink);
            y += 14;
        }
        let mut x = ml;
        for format in TargetFormat::ALL {
            format_marker(&mut c, x + 4, y + 4, format, ink);
            c.text(x + 14, y, format.name(), 1, ink);
            x += 14 + i64::from(Canvas::text_width(format.name(), 1)) + 20;
        }
        c.line(x, y + 4, x + 20, y + 4, [120, 120, 120]);
        c.text(x + 26, y, "Pareto front", 1, ink);
        c
    }
}

fn format_decade(d: i64, m: f64, unit: &str) -> String {
    let v = m * 10f64.powi(d as i32);
    if v >= 1.0 {
        format!("{v:.0}{unit}")
    } else {
        format!("{v}{unit}")
    }
}

/// rgba8unorm: hollow square; rgba16float: filled square; rgba32float: cross.
fn format_marker(c: &mut Canvas, x: i64, y: i64, format: TargetFormat, col: [u8; 3]) {
    let r = 4;
    match format {
        TargetFormat::Rgba8Unorm => {
            c.line(x - r, y - r, x + r, y - r, col);
            c.line(x + r, y - r, x + r, y + r, col);
            c.line(x + r, y + r, x - r, y + r, col);
            c.line(x - r, y + r, x - r, y - r, col);
        }
        TargetFormat::Rgba16Float => c.marker(x, y, 3, col),
        TargetFormat::Rgba32Float => {
            for o in [0, 1] {
                c.line(x - r, y - r + o, x + r, y + r + o, col);
                c.line(x - r, y + r + o, x + r, y - r + o, col);
            }
        }
    }
}
