//! Exports a phantom scene for the VTK peer comparison (`scripts/vtk_peer.py`) and times
//! volslice's GPU methods on the same scene.
//!
//! ```text
//! cargo run --release --example export_scene -- --out DIR [--phantom ct] [--size 256] [--image 512]
//!     [--u8] [--azimuth 30 --elevation 20] [--perspective FOV]
//!     [--reference-sample-distance 0.125] [--no-reference]
//!     [--time-method raycast,raycast-skip,raycast-exact,raycast-1brick,view,axis]
//!     [--sample-distance 0.5,1] [--frames 10]
//! ```
//!
//! Writes into `DIR`:
//! - `scene.json`: volume (file, dims, spacing, scalar type, value range, box), transfer
//!   function (control points in data units and the resolved opacity unit distance), camera
//!   (eye, focal point, view up, projection, parallel scale or view angle) and image size;
//! - `volume.raw`: the samples in their native type, little-endian, x fastest;
//! - `tf.json`: [`TransferFunction::to_json`];
//! - `reference.f32` (+ `reference.exr`, `reference.json`): the f64 CPU reference as raw
//!   float32 RGBA, rows top to bottom, linear premultiplied. It is cached: it is rendered only
//!   when `reference.json` does not describe the same scene and sample distance;
//! - per timed method and sample distance `volslice-<method>-sd<D>.f32` and `.json` (median GPU
//!   frame time from [`FrameStats`]`.timing.best()`, every frame's time), and
//!   `volslice-timing.json` listing every run, including methods that are not available.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Parser;
use serde_json::json;
use volslice::gpu::{ContextOptions, GpuContext};
use volslice::methods::axis_aligned::{AxisAlignedOptions, AxisAlignedRenderer};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::methods::reference::ReferenceRenderer;
use volslice::methods::view_aligned::{ViewAlignedOptions, ViewAlignedRenderer};
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Renderer, ScalarData, Scene};

#[derive(Parser, Debug)]
#[command(about = "Export a phantom scene for scripts/vtk_peer.py and time volslice on it")]
struct Args {
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Phantom: sphere, marschner-lobb, slab, ct or label-map.
    #[arg(long, default_value = "ct")]
    phantom: String,
    /// Volume edge in voxels (the label map's x edge: 256 is 256x240x96).
    #[arg(long, default_value_t = 256)]
    size: u32,
    /// Image edge in pixels (square image).
    #[arg(long, default_value_t = 512)]
    image: u32,
    /// Quantise the phantom to u8 (with its transfer function moved to 0..=255).
    #[arg(long)]
    u8: bool,
    /// Camera azimuth in degrees.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    azimuth: f64,
    /// Camera elevation in degrees.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    elevation: f64,
    /// Perspective projection with this vertical field of view (degrees); default orthographic.
    #[arg(long)]
    perspective: Option<f64>,
    /// Sample distance of the f64 reference, in world units (= voxels here).
    #[arg(long, default_value_t = 0.125)]
    reference_sample_distance: f64,
    /// Do not render the reference (the scene is still exported).
    #[arg(long)]
    no_reference: bool,
    /// volslice methods to time, comma separated: raycast (default options: empty-space
    /// skipping, early termination), raycast-skip (skipping only), raycast-exact (both off),
    /// raycast-1brick (both, leaps of one brick: the skipping before the distance field),
    /// view, axis.
    #[arg(long, value_delimiter = ',')]
    time_method: Vec<String>,
    /// Sample distances (world units) to time each method at, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.5")]
    sample_distance: Vec<f64>,
    /// Timed frames per method and sample distance (after one warm-up frame).
    #[arg(long, default_value_t = 10)]
    frames: usize,
}

fn main() -> Result<()> {
    let args = Args::parse();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let phantom: Phantom = args.phantom.parse()?;
    let (volume, tf) = if args.u8 {
        (
            phantom.volume_u8(args.size)?,
            phantom.transfer_function_u8(args.size)?,
        )
    } else {
        (phantom.volume(args.size)?, phantom.transfer_function())
    };
    let mut camera = Camera::orbit(args.azimuth, args.elevation);
    if let Some(fov) = args.perspective {
        camera = camera.with_perspective(fov);
    }
    let scene = Scene::new(volume, tf).with_camera(camera);
    let (w, h) = (args.image, args.image);
    let key = export_scene(&args, &scene, phantom)?;

    if !args.no_reference {
        reference(
            &args.out,
            &scene,
            w,
            h,
            args.reference_sample_distance,
            &key,
        )?;
    }
    if !args.time_method.is_empty() {
        time_methods(&args, &scene, w, h)?;
    }
    Ok(())
}

/// Writes `scene.json`, `volume.raw` and `tf.json`; returns the scene's description (the
/// reference cache key).
fn export_scene(args: &Args, scene: &Scene, phantom: Phantom) -> Result<serde_json::Value> {
    let v = scene.volume();
    let (bytes, ty): (Vec<u8>, &str) = match v.data() {
        ScalarData::U8(d) => (d.clone(), "uint8"),
        ScalarData::U16(d) => (d.iter().flat_map(|x| x.to_le_bytes()).collect(), "uint16"),
        ScalarData::I16(d) => (d.iter().flat_map(|x| x.to_le_bytes()).collect(), "int16"),
        ScalarData::F32(d) => (d.iter().flat_map(|x| x.to_le_bytes()).collect(), "float32"),
        _ => bail!("unsupported scalar type {:?}", v.data().scalar_type()),
    };
    write(&args.out.join("volume.raw"), &bytes)?;
    let tf = scene.transfer_function();
    write(&args.out.join("tf.json"), tf.to_json().as_bytes())?;

    let cam = scene.camera_frame(args.image, args.image)?;
    let focal = scene.camera.target;
    let a3 = |p: glam::DVec3| [p.x, p.y, p.z];
    let (lo, hi) = v.value_range();
    let desc = json!({
        "phantom": phantom.name(),
        "size": args.size,
        "u8": args.u8,
        "volume": {
            "file": "volume.raw",
            "dims": v.dims(),
            "spacing": a3(v.spacing()),
            "scalar_type": ty,
            "byte_order": "little",
            "value_range": [lo, hi],
            "box_min": a3(v.box_min()),
            "extent": a3(v.extent()),
            "layout": "x fastest, then y, then z; voxel (i,j,k) centred at box_min + (i+0.5)*spacing",
        },
        "transfer_function": {
            "points": tf.points().iter()
                .map(|p| [p.value, p.color[0], p.color[1], p.color[2], p.opacity])
                .collect::<Vec<_>>(),
            "opacity_unit_distance": scene.opacity_unit_distance(),
        },
        "camera": {
            "azimuth_deg": scene.camera.azimuth_deg,
            "elevation_deg": scene.camera.elevation_deg,
            "eye": a3(cam.eye),
            "focal_point": a3(focal),
            "forward": a3(cam.forward),
            "view_up": a3(cam.up),
            "perspective": cam.perspective,
            "half_height": cam.half_height,
            "parallel_scale": if cam.perspective { None } else { Some(cam.half_height) },
            "view_angle_deg": if cam.perspective {
                Some(2.0 * cam.half_height.atan().to_degrees())
            } else {
                None
            },
            "near": cam.near,
            "far": cam.far,
        },
        "image": { "width": args.image, "height": args.image },
    });
    write(
        &args.out.join("scene.json"),
        serde_json::to_string_pretty(&desc)?.as_bytes(),
    )?;
    println!(
        "exported {} {}x{}x{} ({ty}) to {}",
        phantom.name(),
        v.dims()[0],
        v.dims()[1],
        v.dims()[2],
        args.out.display()
    );
    Ok(desc)
}

/// Renders the reference unless `reference.json` already describes this scene and sample
/// distance.
fn reference(
    dir: &Path,
    scene: &Scene,
    w: u32,
    h: u32,
    sample_distance: f64,
    scene_desc: &serde_json::Value,
) -> Result<()> {
    // Compared as text: serde_json does not promise that floats survive a parse bit for bit.
    let key = json!({ "scene": scene_desc, "sample_distance": sample_distance }).to_string();
    let meta_path = dir.join("reference.json");
    let image_path = dir.join("reference.f32");
    if let Ok(text) = std::fs::read_to_string(&meta_path) {
        let old: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        if old.get("key").and_then(|k| k.as_str()) == Some(key.as_str()) && image_path.exists() {
            println!("reference: cached in {}", image_path.display());
            return Ok(());
        }
    }
    let spec = FrameSpec::new(w, h).with_sample_distance(sample_distance);
    let start = Instant::now();
    let image = ReferenceRenderer::new().render_image(scene, &spec)?;
    let secs = start.elapsed().as_secs_f64();
    println!("reference: {w}x{h} at h = {sample_distance} in {secs:.1} s");
    write_f32(&image_path, &image)?;
    volslice::io::output::write_exr(&image, dir.join("reference.exr"))?;
    let meta = json!({
        "key": key,
        "file": "reference.f32",
        "width": w,
        "height": h,
        "format": "float32 RGBA, little-endian, rows top to bottom, linear premultiplied",
        "sample_distance": sample_distance,
        "render_seconds": secs,
    });
    write(&meta_path, serde_json::to_string_pretty(&meta)?.as_bytes())?;
    Ok(())
}

/// A renderer for a method name with its default (fastest) options; `None` for a method this
/// build lacks.
fn renderer(ctx: &GpuContext, method: &str) -> Result<Option<Box<dyn Renderer>>> {
    Ok(match method {
        "raycast" => Some(Box::new(RaycastRenderer::new(
            ctx,
            RaycastOptions::default(),
        )?)),
        "raycast-skip" => Some(Box::new(RaycastRenderer::new(
            ctx,
            RaycastOptions {
                early_termination: volslice::scene::optics::Termination::Off,
                ..RaycastOptions::default()
            },
        )?)),
        "raycast-exact" => Some(Box::new(RaycastRenderer::new(
            ctx,
            RaycastOptions::reference(RaycastOptions::default().format),
        )?)),
        "raycast-1brick" => Some(Box::new(RaycastRenderer::new(
            ctx,
            RaycastOptions {
                max_skip_distance: 1,
                ..RaycastOptions::default()
            },
        )?)),
        "view" => Some(Box::new(ViewAlignedRenderer::new(
            ctx,
            ViewAlignedOptions::default(),
        )?)),
        "axis" => Some(Box::new(AxisAlignedRenderer::new(
            ctx,
            AxisAlignedOptions::default(),
        )?)),
        other => bail!(
            "unknown method {other:?}; use raycast, raycast-skip, raycast-exact, raycast-1brick, \
             view or axis"
        ),
    })
}

fn time_methods(args: &Args, scene: &Scene, w: u32, h: u32) -> Result<()> {
    let ctx = GpuContext::new(&ContextOptions::default())?;
    let device = ctx.describe();
    println!("volslice on {device}");
    let mut runs = Vec::new();
    for method in &args.time_method {
        let mut r = match renderer(&ctx, method) {
            Ok(Some(r)) => r,
            Ok(None) => {
                println!("{method}: not available in this build");
                runs.push(json!({ "method": method, "available": false,
                                  "reason": "not implemented in this build" }));
                continue;
            }
            Err(e) => {
                println!("{method}: not available: {e:#}");
                runs.push(json!({ "method": method, "available": false,
                                  "reason": format!("{e:#}") }));
                continue;
            }
        };
        for &sd in &args.sample_distance {
            let spec = FrameSpec::new(w, h).with_sample_distance(sd);
            let result = (|| -> Result<serde_json::Value> {
                // Warm-up: pipeline creation, uploads, brick grid.
                let mut frame = r.render(scene, &spec)?;
                let mut ms = Vec::with_capacity(args.frames);
                let mut wall_ms = Vec::with_capacity(args.frames);
                for _ in 0..args.frames.max(1) {
                    frame = r.render(scene, &spec)?;
                    ms.push(frame.stats.timing.best().as_secs_f64() * 1e3);
                    wall_ms.push(frame.stats.timing.wall.as_secs_f64() * 1e3);
                }
                let stem = format!("volslice-{method}-sd{sd}");
                write_f32(&args.out.join(format!("{stem}.f32")), &frame.image)?;
                let median_ms = median(&ms);
                println!(
                    "{method} h={sd}: median {median_ms:.1} ms over {} frames ({})",
                    ms.len(),
                    if frame.stats.timing.gpu.is_some() {
                        "GPU timestamps"
                    } else {
                        "wall time"
                    }
                );
                let run = json!({
                    "method": method,
                    "available": true,
                    "sample_distance": sd,
                    "file": format!("{stem}.f32"),
                    "width": w,
                    "height": h,
                    "median_ms": median_ms,
                    "median_wall_ms": median(&wall_ms),
                    "frames_ms": ms,
                    "timing": if frame.stats.timing.gpu.is_some() { "gpu timestamps" } else { "wall" },
                    "slices": frame.stats.slices,
                    "gpu_memory_bytes": frame.stats.gpu_memory_bytes,
                    "device": device,
                });
                write(
                    &args.out.join(format!("{stem}.json")),
                    serde_json::to_string_pretty(&run)?.as_bytes(),
                )?;
                Ok(run)
            })();
            match result {
                Ok(run) => runs.push(run),
                Err(e) => {
                    println!("{method} h={sd}: failed: {e:#}");
                    runs.push(json!({ "method": method, "available": false,
                                      "sample_distance": sd, "reason": format!("{e:#}") }));
                }
            }
        }
    }
    write(
        &args.out.join("volslice-timing.json"),
        serde_json::to_string_pretty(&json!({ "device": device, "runs": runs }))?.as_bytes(),
    )?;
    Ok(())
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Raw float32 RGBA, little-endian, rows top to bottom.
fn write_f32(path: &Path, image: &Image) -> Result<()> {
    let bytes: Vec<u8> = image
        .pixels()
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    write(path, &bytes)
}

fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}
