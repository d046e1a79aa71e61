//! How good is the error estimate without the reference (`volslice::measure::estimate`)?
//! For every GPU method at its defaults and the reference, on phantoms, the label-map phantom
//! and (when `../shared/data` has it) the MRI head, at two views and two steps, the estimate
//! of each frame's RMS error is set against its true RMS error: the distance to the f64
//! reference at an eighth of the step (whose own error is far below).
//!
//! ```text
//! cargo run --release --example error_estimate -- [--size 96] [--n 48]
//! ```
//! Prints one row per case (estimated, true, their ratio, the order and step correlation used) and how many cases
//! the estimate got within 2x of the truth, listing the others.

mod common;
use common::num;

use volslice::measure::estimate::{estimate_error, rms_difference};
use volslice::methods::reference::ReferenceRenderer;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Renderer, Scene};

fn main() -> anyhow::Result<()> {
    let size = num("--size", 96);
    let n = num("--n", 48);
    let ctx = volslice::gpu::GpuContext::new(&Default::default())?;
    println!(
        "adapter: {}",
        ctx.describe().lines().next().unwrap_or_default()
    );
    let mut scenes: Vec<(String, Scene)> = [
        Phantom::Ct,
        Phantom::Sphere,
        Phantom::MarschnerLobb,
        Phantom::LabelMap,
    ]
    .iter()
    .map(|p| {
        let v = p.volume(n).expect("a phantom");
        let scene = match p {
            // The label-map phantom as a label map, in its default colours.
            Phantom::LabelMap => {
                let table =
                    volslice::scene::labels::LabelTable::default_for(&v).expect("integer labels");
                let v = v
                    .with_kind(volslice::scene::labels::VolumeKind::Labels)
                    .expect("labels");
                Scene::new(v, table.transfer_function().expect("a table"))
            }
            _ => Scene::new(v, p.transfer_function()),
        };
        (format!("{p:?} {n}^3"), scene)
    })
    .collect();
    let head = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/KmeansTest_T1UCharRaw.nii.gz");
    if head.exists() {
        let v = volslice::io::read_volume(&head)?;
        let tf = volslice::scene::transfer::presets::for_volume(&v);
        scenes.push(("MRI head".into(), Scene::new(v, tf)));
    } else {
        println!("(../shared/data has no MRI head: left out)");
    }
    let cameras = [
        ("ortho 30/20", Camera::orbit(30.0, 20.0)),
        (
            "persp 90/0",
            Camera::orbit(90.0, 0.0).with_perspective(40.0),
        ),
    ];
    println!(
        "{:<22} {:<12} {:<10} {:>5} {:>10} {:>10} {:>6} {:>5} {:>5}",
        "scene", "view", "method", "h", "estimate", "true", "ratio", "order", "rho"
    );
    let (mut within, mut total) = (0, 0);
    let mut misses = Vec::new();
    for (name, base) in &scenes {
        for (view, cam) in cameras {
            let scene = base.clone().with_camera(cam);
            let voxel = scene.volume().min_spacing();
            for h_vox in [1.0, 0.5] {
                let h = h_vox * voxel;
                let spec = FrameSpec::new(size, size).with_sample_distance(h);
                let truth = ReferenceRenderer::new()
                    .render(&scene, &spec.with_sample_distance(h / 8.0))?
                    .image;
                let mut renderers: Vec<(&str, Box<dyn Renderer>)> =
                    vec![("reference", Box::new(ReferenceRenderer::new()))];
                for m in [Method::Raycast, Method::AxisAligned, Method::ViewAligned] {
                    renderers.push((
                        m.name(),
                        volslice::methods::MethodConfig::default_for(m).renderer(Some(&ctx))?,
                    ));
                }
                for (method, mut r) in renderers {
                    let (frame, e) = estimate_error(r.as_mut(), &scene, &spec)?;
                    let true_rmse = rms_difference(&frame.image, &truth);
                    let ratio = e.rmse / true_rmse;
                    total += 1;
                    let ok = (0.5..=2.0).contains(&ratio);
                    if ok {
                        within += 1;
                    } else {
                        misses.push(format!(
                            "{name} {view} {method} h={h_vox}: estimate {:.2e}, true {true_rmse:.2e} ({ratio:.2}x)",
                            e.rmse
                        ));
                    }
                    println!(
                        "{name:<22} {view:<12} {method:<10} {h_vox:>5} {:>10.2e} {true_rmse:>10.2e} {ratio:>6.2} {:>5.2} {:>5.2}{}",
                        e.rmse,
                        e.order,
                        e.step_correlation,
                        if ok { "" } else { "  <- outside 2x" }
                    );
                }
            }
        }
    }
    println!(
        "within 2x of the true error: {within} of {total} ({:.0}%)",
        100.0 * f64::from(within) / f64::from(total)
    );
    for m in &misses {
        println!("  outside: {m}");
    }
    Ok(())
}
