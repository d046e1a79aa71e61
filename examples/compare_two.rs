//! Renders one phantom with view-aligned slicing and with the GPU ray caster and prints how far
//! each is from the f64 CPU reference.
//!
//! `cargo run --release --example compare_two`

use volslice::gpu::{ContextOptions, GpuContext};
use volslice::measure::metrics;
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Scene};

fn main() -> anyhow::Result<()> {
    let p = Phantom::MarschnerLobb;
    let scene =
        Scene::new(p.volume(64)?, p.transfer_function()).with_camera(Camera::orbit(30.0, 20.0));
    let spec = FrameSpec::new(128, 128).with_sample_distance(0.5);
    let ctx = GpuContext::new(&ContextOptions::default())?;
    let reference = MethodConfig::Reference(Default::default())
        .renderer(None)?
        .render(&scene, &spec)?;
    for method in [Method::ViewAligned, Method::Raycast] {
        let mut r = MethodConfig::default_for(method).renderer(Some(&ctx))?;
        let frame = r.render(&scene, &spec)?;
        let m = metrics::compare_all(&frame.image, &reference.image)?;
        println!("{:>9}: {m}", method.name());
    }
    Ok(())
}
