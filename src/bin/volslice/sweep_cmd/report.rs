//! What the sweep writes besides the CSV: the extras' JSON, the targets, the summary and
//! docs/RESULTS.md's generated sections (the hand-written interpretation kept).

use super::*;

pub(super) fn extra_json(r: &Sweep, x: &Extras) -> String {
    let (proxy, ess) = (&x.proxy, &x.ess);
    let ladders: Vec<_> = x
        .ladders
        .iter()
        .map(|(f, rungs)| {
            serde_json::json!({
                "format": f.name(),
                "rungs": rungs.iter().map(|g| serde_json::json!({
                    "entry": g.entry, "what": g.what, "median_ms": ms(g.time),
                    "gpu_timed": g.gpu_timed, "samples_per_s": g.samples_per_s, "ratio": g.ratio,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    let skipping: Vec<_> = ess
        .iter()
        .map(|e| {
            let configs: Vec<_> = e
                .configs
                .iter()
                .enumerate()
                .map(|(i, (n, t, g))| {
                    serde_json::json!({
                        "config": n, "median_ms": ms(*t), "gpu_timed": g,
                        "max_diff": e.diffs.get(i), "fragments": e.fragments.get(i).copied().flatten(),
                        "geometry_us": e.geometry.get(i).copied().flatten().map(|d| d.as_secs_f64() * 1e6),
                    })
                })
                .collect();
            serde_json::json!({
                "method": e.method.name(), "visible_bricks": e.visible_bricks, "speedup": e.speedup,
                "max_diff": e.max_diff, "size": [e.spec.width, e.spec.height],
                "format": e.format.name(), "configs": configs,
            })
        })
        .collect();
    serde_json::to_string_pretty(&serde_json::json!({
        "adapter": r.adapter,
        "elapsed_s": r.elapsed.as_secs_f64(),
        "references": r.references.iter().map(|(n, t, h)| serde_json::json!({"scene": n, "cpu_s": t.as_secs_f64(), "sample_distance": h})).collect::<Vec<_>>(),
        "proxy": {
            "slices": proxy.slices, "triangles": proxy.triangles, "median_us": proxy.median.as_secs_f64() * 1e6,
            "min_us": proxy.min.as_secs_f64() * 1e6, "runs": proxy.runs, "release": proxy.release,
        },
        "skipping": skipping,
        "classification": x.classification.iter().map(|c| serde_json::json!({
            "scene": c.scene, "fine_vox": c.fine, "error_size": c.error_size,
            "points": c.points.iter().map(|p| serde_json::json!({
                "method": p.method.name(), "classification": p.classification.name(),
                "spacing_vox": p.spacing_vox, "rmse_rgb": p.rmse, "median_ms": ms(p.time),
                "gpu_timed": p.gpu_timed,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "preintegration_table_build": x.table_times.iter().map(|(n, l, t)| serde_json::json!({
            "entries": n, "lengths": l, "median_ms": ms(*t),
        })).collect::<Vec<_>>(),
        "ladder": { "slices": x.ladder_slices, "volume": x.ladder_volume, "formats": ladders },
        "fill_ratio": r.fill_ratio_summary().iter().map(|(s, l, m, lo, hi)| serde_json::json!({"scene": s, "label": l, "median": m, "min": lo, "max": hi})).collect::<Vec<_>>(),
        "skipped": r.skipped,
    }))
    .unwrap_or_default()
}

pub(super) struct Target {
    pub(super) what: String,
    pub(super) goal: String,
    pub(super) measured: String,
    pub(super) met: bool,
}

pub(super) fn targets(r: &Sweep, x: &Extras) -> Vec<Target> {
    let (proxy, ess) = (&x.proxy, &x.ess);
    let mut out = Vec::new();
    let scene = r.scene_names().into_iter().next().unwrap_or_default();
    let summary = r.fill_ratio_summary();
    // The ladder rungs that bound each slicer from above: its bare fetch, and the fetch with
    // the transfer-function lookup and the exponential its fragments also do.
    let ceilings = [
        (
            "view",
            0.8,
            "fs_linear3d",
            "fs_linear3d_lut_exp",
            "trilinear 3D fetch",
        ),
        (
            "axis",
            0.7,
            "fs_stack1",
            "fs_stack1_lut_exp",
            "bilinear 2D-array fetch",
        ),
    ];
    for (label, goal, bare, work, what) in ceilings {
        if let Some((_, _, m, lo, hi)) = summary.iter().find(|s| s.0 == scene && s.1 == label) {
            let ceiling = match (x.ceiling(bare), x.ceiling(work)) {
                (Some(b), Some(w)) => format!(
                    "; ceiling on this adapter (fragment-cost ladder): a bare {what} alone \
                     reaches {:.0}%, {} {:.0}%",
                    b * 100.0,
                    "with TF lookup and exp",
                    w * 100.0
                ),
                _ => String::new(),
            };
            out.push(Target {
                what: format!("{label}: samples/s vs fill-rate baseline ({scene}, median over steps and formats)"),
                goal: format!(">= {:.0}%", goal * 100.0),
                measured: format!(
                    "{:.1}% (range {:.1}..{:.1}%){ceiling}",
                    m * 100.0,
                    lo * 100.0,
                    hi * 100.0
                ),
                met: *m >= goal,
            });
        }
    }
    out.push(Target {
        what: format!(
            "proxy geometry CPU time, {} slices ({} build)",
            proxy.slices,
            if proxy.release { "release" } else { "debug" }
        ),
        goal: "< 200 us".into(),
        measured: format!(
            "{:.0} us median (min {:.0} us, {} runs)",
            proxy.median.as_secs_f64() * 1e6,
            proxy.min.as_secs_f64() * 1e6,
            proxy.runs
        ),
        met: proxy.median < Duration::from_micros(200),
    });
    for e in ess {
        // The slicers' goal (issue 14): at least 4x from skipping on the sparse scene.
        let (goal, speed) = match e.method {
            Method::Raycast => (2.0, e.speedup),
            _ => (4.0, skipping_only(e)),
        };
        out.push(Target {
            what: format!(
                "{}, sparse scene ({:.0}% of bricks visible): {} speedup",
                e.method.name(),
                e.visible_bricks * 100.0,
                if e.method == Method::Raycast {
                    "ESS+ET"
                } else {
                    "ESS"
                }
            ),
            goal: format!(">= {goal}x"),
            measured: format!("{speed:.2}x"),
            met: speed >= goal,
        });
    }
    for c in &x.classification {
        for m in [Method::ViewAligned, Method::Raycast] {
            let pairs = quadruple_spacing(&c.points, m);
            if pairs.is_empty() {
                continue;
            }
            let met = pairs.iter().all(|&(_, post, _, pre)| pre <= post);
            out.push(Target {
                what: format!(
                    "{}: pre-integrated at 4x the spacing vs post-classified, RMSE ({})",
                    m.name(),
                    c.scene
                ),
                goal: "equal or lower".into(),
                measured: pairs
                    .iter()
                    .map(|(s, post, s4, pre)| format!("{s} vox {post:.2e} -> {s4} vox {pre:.2e}"))
                    .collect::<Vec<_>>()
                    .join("; "),
                met,
            });
        }
    }
    if let Some((n, _, t)) = x.table_times.iter().find(|(n, l, _)| *n == 256 && *l == 1) {
        out.push(Target {
            what: format!("pre-integration table build, {n}x{n} (CPU)"),
            goal: "< 5 ms".into(),
            measured: format!("{:.2} ms median", ms(*t)),
            met: *t < Duration::from_millis(5),
        });
    }
    out
}

/// The ladder's pairs (post spacing, post RMSE, 4x that spacing, pre-integrated RMSE there)
/// for `method`.
pub(super) fn quadruple_spacing(
    points: &[sweep::LadderPoint],
    method: Method,
) -> Vec<(f64, f64, f64, f64)> {
    use volslice::scene::preintegration::Classification;
    let at = |c: Classification, s: f64| {
        points
            .iter()
            .find(|p| p.method == method && p.classification == c && p.spacing_vox == s)
    };
    points
        .iter()
        .filter(|p| p.method == method && p.classification == Classification::PostClassified)
        .filter_map(|post| {
            let s4 = 4.0 * post.spacing_vox;
            at(Classification::PreIntegrated, s4)
                .map(|pre| (post.spacing_vox, post.rmse, s4, pre.rmse))
        })
        .collect()
}

/// A slicer's speedup from empty-space skipping alone (configuration 2 over 0).
pub(super) fn skipping_only(e: &SkipSpeedup) -> f64 {
    match (e.configs.first(), e.configs.get(2)) {
        (Some(none), Some(skip)) => none.1.as_secs_f64() / skip.1.as_secs_f64().max(1e-12),
        _ => 0.0,
    }
}

pub(super) fn summary(r: &Sweep, x: &Extras) -> String {
    let ess = &x.ess;
    let mut s = String::from("\nTargets:\n");
    for t in targets(r, x) {
        s += &format!(
            "  [{}] {}: {} (goal {})\n",
            if t.met { "met" } else { "MISSED" },
            t.what,
            t.measured,
            t.goal
        );
    }
    for e in ess {
        s += &format!(
            "ESS/ET on the sparse scene, {} ({}x{}, {}):\n",
            e.method.name(),
            e.spec.width,
            e.spec.height,
            e.format.name()
        );
        for (n, t, g) in &e.configs {
            s += &format!(
                "  {n:<26} {:>9.1} ms{}\n",
                ms(*t),
                if *g { "" } else { " (wall)" }
            );
        }
    }
    s += &format!(
        "sweep took {:.0} s on {}\n",
        r.elapsed.as_secs_f64(),
        r.adapter
    );
    s
}

/// The hand-written blocks the generator keeps, by name: `<!-- NAME:begin -->` to
/// `<!-- NAME:end -->`. `interpretation` reads this run's tables; `examples` holds the
/// measurements of the examples (`error_estimate`, `target_error`), which are not this
/// command's run and say which run they come from.
pub(super) const KEPT_BLOCKS: [&str; 2] = ["interpretation", "examples"];

/// The text of the block `name` in `doc`, without its markers; `None` where either marker
/// is missing.
pub(super) fn kept_block(doc: &str, name: &str) -> Option<String> {
    let (begin, end) = (marker(name, "begin"), marker(name, "end"));
    let b = doc.find(&begin)? + begin.len();
    let e = doc[b..].find(&end)? + b;
    Some(doc[b..e].trim().to_string())
}

/// Every block of [`KEPT_BLOCKS`] found in `doc`, by name.
pub(super) fn kept_blocks(doc: &str) -> Vec<(&'static str, String)> {
    KEPT_BLOCKS
        .iter()
        .filter_map(|n| kept_block(doc, n).map(|t| (*n, t)))
        .collect()
}

/// The blocks of [`KEPT_BLOCKS`] whose begin marker is in `doc` without its end marker: a
/// rewrite would drop their text, so the sweep refuses to write over such a file.
pub(super) fn unclosed_blocks(doc: &str) -> Vec<&'static str> {
    KEPT_BLOCKS
        .iter()
        .copied()
        .filter(|n| doc.contains(&marker(n, "begin")) && kept_block(doc, n).is_none())
        .collect()
}

fn marker(name: &str, which: &str) -> String {
    format!("<!-- {name}:{which} -->")
}

/// The block `name` with its markers, its text taken from `kept` (or a placeholder).
fn kept_section(kept: &[(&str, String)], name: &str, placeholder: &str) -> String {
    let text = kept
        .iter()
        .find(|(n, _)| *n == name)
        .map_or(placeholder, |(_, t)| t.as_str());
    format!(
        "{}\n{text}\n{}\n",
        marker(name, "begin"),
        marker(name, "end")
    )
}

pub(super) fn report(
    r: &Sweep,
    x: &Extras,
    a: &SweepArgs,
    png: &Path,
    peer: Option<&str>,
    kept: &[(&str, String)],
    notes: &[String],
) -> String {
    let (proxy, ess) = (&x.proxy, &x.ess);
    let c = &r.config;
    let mut s = String::from("# volslice benchmark results\n\n");
    s += "Generated by `scripts/results.sh` (`volslice sweep --results docs/RESULTS.md`); every number \
          below comes from the same run of that command, in one process, on one adapter. Only the \
          text between the `interpretation` and `examples` markers is written by hand (the generator \
          keeps it); the `examples` block quotes the examples' own runs, each naming its command.\n\n";
    s += &format!("- adapter: {}\n", r.adapter);
    s += &format!(
        "- build: {}; sweep wall time {:.0} s\n",
        if proxy.release { "release" } else { "debug" },
        r.elapsed.as_secs_f64()
    );
    s += &format!(
        "- timed frames {}x{}, median of {} (each renderer warmed up with {} frame before its first configuration); errors measured on {}x{} frames \
         against the CPU f64 reference at {} voxel (the reference's own discretisation error is \
         not in these numbers)\n",
        c.time_size.0,
        c.time_size.1,
        c.repeats,
        c.warmup,
        c.error_size.0,
        c.error_size.1,
        c.reference_step_vox
    );
    for (n, t, h) in &r.references {
        s += &format!(
            "- reference for {n}: sample distance {h} world units, {:.1} s of CPU\n",
            t.as_secs_f64()
        );
    }
    s += &format!(
        "- sample distances (voxels = smallest spacing): {:?}; formats: {}\n",
        c.sample_distances_vox,
        c.formats
            .iter()
            .map(|f| f.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    s += "- camera: orthographic orbit, azimuth 30, elevation 20 (the default); no shading\n";
    s += "- no machine with a real GPU was available to this task, so there is no GPU table: all \
          numbers are from Mesa's CPU Vulkan driver (lavapipe) on 2 shared cores\n";
    for n in notes {
        s += &format!("- note: {n}\n");
    }
    if a.quick {
        s += "- **quick mode**: tiny sizes, one repeat; these numbers only show the benchmark runs\n";
    }
    s += "\n## Targets\n\n| target | goal | measured | |\n|---|---|---|---|\n";
    for t in targets(r, x) {
        s += &format!(
            "| {} | {} | {} | {} |\n",
            t.what,
            t.goal,
            t.measured,
            if t.met { "met" } else { "**missed**" }
        );
    }
    s += "\n## Interpretation\n\n";
    s += &kept_section(kept, "interpretation", "(not written yet)");
    s += "\n## Pareto chart\n\n";
    let png_name = png
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    s += &format!("![error against time]({png_name})\n\n");
    s += "RGB RMSE against the reference over median frame time, both logarithmic; one colour per \
          method, one marker per framebuffer format; each line joins one method and format from \
          the coarsest sample distance to the finest; the grey staircase is the Pareto front.\n\n";
    for scene in r.scene_names() {
        s += &format!("Pareto front, {scene}:\n\n| method | format | step (vox) | ms | RMSE rgb | max rgb |\n|---|---|---:|---:|---:|---:|\n");
        for row in r.pareto(&scene) {
            s += &format!(
                "| {} | {} | {} | {:.1} | {:.2e} | {:.2e} |\n",
                row.label,
                row.format.name(),
                row.sample_distance_vox,
                ms(row.time),
                row.metrics.rmse_color,
                row.metrics.max_abs_color
            );
        }
        s += "\n";
    }
    s += "## Fill-rate ratios\n\nA sample is one fragment of one slice for slicing (projected polygon area, \
          computed on the CPU), one ray step for ray casting (`ceil(chord / step)` per pixel; for \
          `raycast+ess+et` the nominal count, so its ratio counts the steps it skipped as done). \
          The baseline draws N full-screen triangles with the trivial `shaders/fill.wgsl`, blended \
          like the slicers, into the same format and size, N = the view-aligned slice count at that \
          step: baseline samples/s = W*H*N / time.\n\n";
    s += "| scene | method | median ratio | min | max |\n|---|---|---:|---:|---:|\n";
    for (scene, label, m, lo, hi) in r.fill_ratio_summary() {
        s += &format!("| {scene} | {label} | {m:.3} | {lo:.3} | {hi:.3} |\n");
    }
    s += "\nBaselines (Msamples/s):\n\n| scene | format | step (vox) | triangles | ms | Msamples/s |\n|---|---|---:|---:|---:|---:|\n";
    let mut seen = Vec::new();
    for row in &r.rows {
        let key = (
            row.scene.clone(),
            row.format,
            row.sample_distance_vox.to_bits(),
        );
        if seen.contains(&key) {
            continue;
        }
        seen.push(key);
        s += &format!(
            "| {} | {} | {} | {} | {:.1} | {:.0} |\n",
            row.scene,
            row.format.name(),
            row.sample_distance_vox,
            row.baseline.triangles,
            row.baseline.ms(),
            row.baseline.samples_per_s / 1e6
        );
    }
    s += &ladder_section(x, c.time_size);
    s += &classification_section(x, c.time_size);
    s += &format!(
        "\n## Proxy geometry\n\n{} view-aligned slices ({} triangles) of the {} box, cut and written as an f32 \
         triangle list: median {:.1} us, fastest {:.1} us over {} runs ({} build).\n",
        proxy.slices,
        proxy.triangles,
        r.scene_names().first().cloned().unwrap_or_default(),
        proxy.median.as_secs_f64() * 1e6,
        proxy.min.as_secs_f64() * 1e6,
        proxy.runs,
        if proxy.release { "release" } else { "debug" }
    );
    s += &format!(
        "\n## Empty-space skipping and early termination\n\nThe phantom with a bone-only transfer \
         function, at 0.5 voxel, {}x{}; median of {} after a warm-up, every method in this run. \
         The ray caster steps over empty bricks and stops rays at alpha {t}; the slicers draw only \
         the boxes of visible bricks and cull (front to back, a stencil check every 64 slices) where \
         the image is {t} opaque. *max diff*: the largest difference to the image with neither \
         (skipping is exact; early termination's bound is 1 - {t} per channel). *fragments*: what \
         the GPU rasterised for the slices (pipeline statistics; on lavapipe they include fragments \
         the stencil then rejects, so culling does not lower them). *geometry*: median CPU time of \
         the frame's geometry.\n",
        c.time_size.0,
        c.time_size.1,
        c.repeats.max(3),
        t = volslice::methods::raycast::DEFAULT_EARLY_TERMINATION
    );
    for e in ess {
        s += &format!(
            "\n**{}** ({}, {:.0}% of {}^3 bricks visible)\n\n\
             | configuration | ms/frame | speedup | max diff | fragments | geometry us |\n\
             |---|---:|---:|---:|---:|---:|\n",
            e.method.name(),
            e.format.name(),
            e.visible_bricks * 100.0,
            if e.method == Method::Raycast {
                8
            } else {
                volslice::methods::skipping::DEFAULT_SLICER_BRICK
            }
        );
        let base = e.configs.first().map(|x| x.1).unwrap_or_default();
        for (i, (n, t, g)) in e.configs.iter().enumerate() {
            s += &format!(
                "| {n} | {:.1}{} | {:.2}x | {:.1e} | {} | {} |\n",
                ms(*t),
                if *g { "" } else { " (wall)" },
                base.as_secs_f64() / t.as_secs_f64().max(1e-12),
                e.diffs.get(i).copied().unwrap_or(0.0),
                e.fragments
                    .get(i)
                    .copied()
                    .flatten()
                    .map_or("-".into(), |f| format!("{:.3e}", f as f64)),
                e.geometry
                    .get(i)
                    .copied()
                    .flatten()
                    .map_or("-".into(), |g| format!("{:.0}", g.as_secs_f64() * 1e6)),
            );
        }
    }
    s += "\n";
    s += &kept_section(
        kept,
        "examples",
        "(the examples' measurements: not written yet)",
    );
    s += "\n## Against the peer (VTK)\n\n";
    match peer {
        Some(text) => {
            s += "From `scripts/vtk_peer.py` (its own run, not this one; see scripts/README.md):\n\n";
            let mut lines = text.lines();
            if let Some(h) = lines.next() {
                let cols: Vec<&str> = h.split(',').collect();
                s += &format!("| {} |\n|{}\n", cols.join(" | "), "---|".repeat(cols.len()));
                for l in lines.filter(|l| !l.trim().is_empty()) {
                    s += &format!("| {} |\n", l.split(',').collect::<Vec<_>>().join(" | "));
                }
            }
        }
        None => {
            s += "The peer comparison is `scripts/vtk_peer.py` (VTK's CPU and GPU ray casters on the same \
                  scene and reference; see scripts/README.md); its numbers are not regenerated here. \
                  Pass its `peer.csv` with `--peer-csv` to quote them. /work/shared/GPU-NOTES.md \
                  records for 256^3 into 512x512: vtkFixedPointVolumeRayCastMapper ~340 ms at 0.5 \
                  voxel, ~210 ms at 1 voxel; vtkGPUVolumeRayCastMapper on llvmpipe ~1210 / ~630 ms.\n";
        }
    }
    s += "\n## All rows\n\nms/frame is GPU time from timestamp queries unless marked (wall). Errors are of \
          premultiplied RGB (and alpha, `a`) in [0, 1] over every pixel; the CSV beside this file has \
          every column (`sweep.csv`).\n\n";
    s += &r.markdown_tables();
    if !r.skipped.is_empty() {
        s += "Skipped:\n\n";
        for k in &r.skipped {
            s += &format!("- {k}\n");
        }
    }
    s
}

/// Pre-integrated against post-classified: the table's build time and each scene's ladder.
pub(super) fn classification_section(x: &Extras, (w, h): (u32, u32)) -> String {
    let mut s = String::from(
        "\n## Pre-integrated classification\n\nEach GPU method at its defaults (rgba32float), \
         post-classified and pre-integrated (`--classification preintegrated`), against the \
         post-classified f64 reference at a fine step (the ground truth: it converges to the \
         exact integral of the transfer function's own model); RMSE of premultiplied RGB on the \
         error frames, ms/frame (GPU, median) at the timing size. The table build is not in the \
         frame time (it runs once per transfer function, value range and slab length; below).\n\n\
         Table build on the CPU (all cores), the CT preset over the phantom's range, median:\n\n\
         | entries | lengths | ms |\n|---:|---:|---:|\n",
    );
    for (n, l, t) in &x.table_times {
        s += &format!("| {n}^2 | {l} | {:.2} |\n", ms(*t));
    }
    for c in &x.classification {
        let mut spacings: Vec<f64> = c.points.iter().map(|p| p.spacing_vox).collect();
        spacings.sort_by(f64::total_cmp);
        spacings.dedup();
        s += &format!(
            "\n**{}** (reference at {} voxel, errors at {}x{}, times at {w}x{h}): RMSE (ms)\n\n| method | classification |",
            c.scene, c.fine, c.error_size, c.error_size
        );
        for sp in &spacings {
            s += &format!(" {sp} vox |");
        }
        s += "\n|---|---|";
        s += &"---:|".repeat(spacings.len());
        s += "\n";
        let mut seen = Vec::new();
        for p in &c.points {
            if seen.contains(&(p.method, p.classification)) {
                continue;
            }
            seen.push((p.method, p.classification));
            s += &format!("| {} | {} |", p.method.name(), p.classification.name());
            for sp in &spacings {
                match c.points.iter().find(|q| {
                    q.method == p.method
                        && q.classification == p.classification
                        && q.spacing_vox == *sp
                }) {
                    Some(q) => s += &format!(" {:.2e} ({:.0}) |", q.rmse, ms(q.time)),
                    None => s += " - |",
                }
            }
            s += "\n";
        }
        s += "\nLargest pre-integrated spacing at equal or lower RMSE:\n\n";
        for m in [Method::Raycast, Method::ViewAligned, Method::AxisAligned] {
            for (sp, e, pre) in sweep::spacing_at_equal_error(&c.points, m) {
                s += &match pre {
                    Some((ps, pe)) => format!(
                        "- {}: post {sp} vox ({e:.2e}) -> pre-integrated {ps} vox ({pe:.2e}), {:.2}x the spacing\n",
                        m.name(),
                        ps / sp
                    ),
                    None => format!(
                        "- {}: post {sp} vox ({e:.2e}) -> no pre-integrated spacing here is as close\n",
                        m.name()
                    ),
                };
            }
        }
    }
    s
}

/// The fragment-cost ladder as a Markdown section: one row per rung, one column per format.
pub(super) fn ladder_section(x: &Extras, (w, h): (u32, u32)) -> String {
    let mut s = format!(
        "\n## Fragment-cost ladder\n\nWhat each piece of a slice fragment costs here \
         (`volslice::measure::ladder`, `shaders/fragment_cost.wgsl`): {} full-screen triangles at {w}x{h}, \
         blended like the baseline, one fragment shader per rung, volume {}; ratio = the rung's \
         samples/s over the constant-colour rung's (the fill-rate baseline's shader), same format, \
         same run. A method whose fragments do at least a rung's work cannot beat that rung's \
         ratio, so the view-aligned target (80%) is bounded by the trilinear rungs and the \
         axis-aligned one (70%) by the 2D-array rungs.\n\n| rung | what |",
        x.ladder_slices, x.ladder_volume
    );
    for (f, _) in &x.ladders {
        s += &format!(" {} |", f.name());
    }
    s += "\n|---|---|";
    s += &"---:|".repeat(x.ladders.len());
    s += "\n";
    for (i, &(entry, what)) in ladder::RUNGS.iter().enumerate() {
        s += &format!("| `{entry}` | {what} |");
        for (_, rungs) in &x.ladders {
            match rungs.get(i) {
                Some(g) => {
                    s += &format!(
                        " {:.1}% ({:.1} ms{}) |",
                        g.ratio * 100.0,
                        ms(g.time),
                        if g.gpu_timed { "" } else { ", wall" }
                    )
                }
                None => s += " - |",
            }
        }
        s += "\n";
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_hand_written_blocks_survive_a_rewrite() {
        let doc = format!(
            "# old\n{}\nreads the tables\n{}\n## generated\n{}\n  example numbers\n{}\n",
            marker("interpretation", "begin"),
            marker("interpretation", "end"),
            marker("examples", "begin"),
            marker("examples", "end"),
        );
        let kept = kept_blocks(&doc);
        assert_eq!(
            kept,
            vec![
                ("interpretation", "reads the tables".to_string()),
                ("examples", "example numbers".to_string())
            ]
        );
        let again = kept_section(&kept, "examples", "none");
        assert_eq!(
            kept_block(&again, "examples").as_deref(),
            Some("example numbers")
        );
        assert!(kept_section(&kept[..1], "examples", "none").contains("\nnone\n"));
    }

    #[test]
    fn an_unclosed_block_is_found() {
        let doc = format!("{}\ntext", marker("examples", "begin"));
        assert_eq!(kept_block(&doc, "examples"), None);
        assert_eq!(unclosed_blocks(&doc), vec!["examples"]);
    }
}
