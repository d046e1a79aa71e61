//! `volslice render --distributed`: one frame rendered by every rank of an MPI job
//! (`volslice::distributed::frame`), written by rank 0.

use std::sync::{Arc, OnceLock};

use anyhow::Context;

use volslice::distributed::frame::{self, DistributedOptions};
use volslice::distributed::{Comm, MpiComm};
use volslice::scene::classification::ClassificationDecision;
use volslice::scene::phantom::Phantom;
use volslice::scene::volume::VoxelBox;
use volslice::{FrameSpec, Method, Scene, Volume};

use crate::args::{check_output_path, check_stats_path, parse_rgb, parse_size};
use crate::render_cmd::RenderArgs;

/// The kd-tree's brick when `--brick-size` is not given: cores of 32 voxels (64 texels with
/// a pre-integrated apron), small enough that 4 ranks find several visible bricks each in a
/// 128^3 volume, large enough that a part's passes stay few.
const DEFAULT_BRICK: u32 = 32;

/// Runs one distributed frame on this rank.
pub(crate) fn run(a: RenderArgs) -> anyhow::Result<()> {
    let (_universe, comm) = MpiComm::init()?;
    let (rank, size) = (comm.rank(), comm.size());
    let result = run_rank(&a, &comm);
    if let Err(e) = &result {
        // One write, so that the ranks' lines do not interleave.
        use std::io::Write;
        let line = format!("volslice: rank {rank} of {size} stops: {e:#}\n");
        let _ = std::io::stderr().lock().write_all(line.as_bytes());
    }
    result
}

fn run_rank(a: &RenderArgs, comm: &MpiComm) -> anyhow::Result<()> {
    let (rank, size) = (comm.rank(), comm.size());
    let method: Method = a.method.as_deref().unwrap_or("raycast").parse()?;
    anyhow::ensure!(
        a.target.target()?.is_none(),
        "--distributed with a target: each rank would choose for its own part; give \
         --method and --sample-distance instead"
    );
    if method == Method::Reference {
        anyhow::bail!(
            "--distributed renders with a GPU method (raycast, axis, view), not the CPU reference"
        );
    }
    // What a part does not draw yet: refused by name rather than dropped.
    let mode = a.scene.render_mode()?;
    if mode != volslice::scene::mode::RenderMode::Composite {
        anyhow::bail!("--distributed renders composite only, not --mode {mode}");
    }
    if !a.scene.clip.is_empty() || a.scene.crop.is_some() {
        anyhow::bail!("--distributed does not take --clip or --crop yet");
    }
    if a.scene.overlay.is_some() {
        anyhow::bail!("--distributed does not draw overlays yet (--overlay)");
    }
    if a.scene.labels == crate::args::LabelsArg::On || a.scene.labels_table.is_some() {
        anyhow::bail!("--distributed does not render label maps yet (--labels, --labels-table)");
    }
    let (w, h) = parse_size(&a.size)?;
    let background = parse_rgb(&a.background)?;
    let mut options = a.options.options()?;
    let brick = a.options.brick_size.unwrap_or(DEFAULT_BRICK);
    options.raycast.bricking.brick_size = Some(brick);
    options.view_aligned.bricking.brick_size = Some(brick);
    // Axis-aligned slicing draws a part through its in_part test, not bricks: its stacks
    // stay whole (a brick size would split each stack into arrays of that many layers).
    options.axis_aligned.bricking.brick_size = None;
    if rank == 0 {
        check_output_path(&a.out)?;
        if let Some(p) = &a.stats {
            check_stats_path(p)?;
        }
    }
    // Where the voxels come from: a file is read window by window (only the bytes a window
    // needs, for raw, NRRD, NIfTI and DICOM; see io::read_volume_window); a phantom is
    // procedural, generated whole once per rank and cut.
    let phantom: OnceLock<Arc<Volume>> = OnceLock::new();
    let generate = || -> volslice::Result<Arc<Volume>> {
        if let Some(v) = phantom.get() {
            return Ok(v.clone());
        }
        let p: Phantom = a.scene.phantom.as_deref().unwrap_or("ct").parse()?;
        let v = p.volume(a.scene.phantom_size)?;
        Ok(phantom.get_or_init(|| Arc::new(v)).clone())
    };
    let source = volslice::io::Source {
        raw: a.scene.raw.as_deref(),
        series: a.scene.series.as_deref(),
    };
    let read = |b: VoxelBox| -> volslice::Result<Volume> {
        match &a.scene.volume {
            Some(path) => source.read_window(path, b),
            None => generate()?.window(b),
        }
    };
    let (dims, spacing) = match &a.scene.volume {
        Some(path) => {
            let info = source.info(path)?;
            (info.dims, glam::DVec3::from_array(info.spacing))
        }
        None => {
            let v = generate()?;
            (v.dims(), v.spacing())
        }
    };
    let tf = match (a.scene.transfer_function()?, &a.scene.volume) {
        (Some(tf), _) => Some(tf),
        (None, None) => Some(
            a.scene
                .phantom
                .as_deref()
                .unwrap_or("ct")
                .parse::<Phantom>()?
                .transfer_function(),
        ),
        (None, Some(_)) => None,
    };
    let (camera, light) = a.scene.camera_and_light();
    let scene_of = |v: Volume, tf| Ok(Scene::new(v, tf).with_camera(camera).with_light(light));
    let mut spec = FrameSpec::new(w, h);
    spec.sample_distance = a.sample_distance;
    let step = a.sample_distance.unwrap_or(0.5 * spacing.min_element());
    // The apron a part's slabs may reach: the longest slab a view-aligned or axis-aligned
    // ray has is under twice the spacing, a slicer's first and last partial slabs included.
    // `auto` is decided inside the frame (from every rank's data): read the apron either
    // classification needs.
    let classification = options
        .raycast
        .classification
        .fixed()
        .unwrap_or(volslice::scene::preintegration::Classification::PreIntegrated);
    let reach = volslice::gpu::occupancy::brick_apron(classification, 2.0 * step, spacing);
    let dist = DistributedOptions {
        brick_size: brick,
        apron: reach.map(|r| r + 1),
    };
    let ctx = volslice::methods::context_for(method)?;
    if rank == 0 {
        if let Some(ctx) = &ctx {
            eprintln!("adapter (rank 0): {}", ctx.describe());
        }
    }
    let mut renderer = options.config(method).renderer(ctx.as_ref())?;
    let frame = frame::render(
        comm,
        dims,
        &read,
        tf,
        &scene_of,
        renderer.as_mut(),
        &spec,
        &dist,
        a.stats.is_some() || a.frames > 1,
    )?;
    let Some(image) = frame.image else {
        return Ok(());
    };
    volslice::io::output::write_image(&image, &a.out, background)?;
    let image_bytes = u64::from(w) * u64::from(h) * 16;
    let render = frame.ranks.iter().map(|r| r.render_ms).fold(0.0, f64::max);
    let composite = frame
        .ranks
        .iter()
        .map(|r| r.composite_ms)
        .fold(0.0, f64::max);
    let sent: u64 = frame.ranks.iter().map(|r| r.bytes_sent).sum();
    eprintln!(
        "{} on {size} ranks: {w}x{h}, slowest rank rendered in {render:.1} ms, compositing took \
         up to {composite:.1} ms, {:.2} MiB of pixels sent in all ({:.2} images) -> {}",
        method.name(),
        sent as f64 / 1048576.0,
        sent as f64 / image_bytes as f64,
        a.out.display()
    );
    // What the frame classified with: the options' fixed choice, or the ranks' joint `auto`.
    let classification = match options.config(method) {
        volslice::methods::MethodConfig::Raycast(o) => o.classification,
        volslice::methods::MethodConfig::AxisAligned(o) => o.classification,
        volslice::methods::MethodConfig::ViewAligned(o) => o.classification,
        volslice::methods::MethodConfig::Reference(o) => o.classification,
    }
    .fixed()
    .map_or(frame.classification, ClassificationDecision::fixed);
    eprintln!("classification: {}", classification.reason());
    for r in &frame.ranks {
        eprintln!(
            "  rank {}: {} ({} bricks, {} visible), read {:.1} ms, render {:.1} ms, composite {:.1} ms, sent {:.2} MiB",
            r.rank,
            r.part,
            r.bricks,
            r.visible_bricks,
            r.read_ms,
            r.render_ms,
            r.composite_ms,
            r.bytes_sent as f64 / 1048576.0
        );
    }
    if let Some(path) = &a.stats {
        let json = serde_json::json!({
            "method": method.name(),
            "ranks": size,
            "size": [w, h],
            "brick_size": brick,
            "image_bytes": image_bytes,
            "slowest_render_ms": render,
            "slowest_composite_ms": composite,
            "bytes_sent": sent,
            "classification": classification.chosen.name(),
            "classification_reason": classification.reason(),
            "per_rank": frame.ranks,
        });
        let text = serde_json::to_string_pretty(&json)? + "\n";
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
