//! The README's library example: read a volume, render it with view-aligned slicing at the
//! defaults, write a PNG and say what the defaults chose.
//!
//! ```sh
//! cargo run --release --example quickstart -- ../shared/data/KmeansTest_T1UCharRaw.nii.gz head.png
//! ```

use volslice::gpu::GpuContext;
use volslice::methods::MethodConfig;
use volslice::{Camera, FrameSpec, Method, Scene};

fn main() -> volslice::Result<()> {
    let mut args = std::env::args().skip(1);
    let (input, output) = (args.next(), args.next().unwrap_or("head.png".into()));
    let volume = match input {
        Some(path) => volslice::io::read_volume(path)?,
        None => volslice::scene::phantom::Phantom::Ct.volume(128)?,
    };
    let tf = volslice::scene::transfer::presets::for_volume(&volume);
    let scene = Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 20.0));
    let ctx = GpuContext::new(&Default::default())?;
    let mut renderer = MethodConfig::default_for(Method::ViewAligned).renderer(Some(&ctx))?;
    let frame = renderer.render(&scene, &FrameSpec::new(512, 512))?;
    volslice::io::output::write_image(&frame.image, &output, [0.0; 3])?;
    println!("{output}: {}", frame.stats.resolved_summary());
    Ok(())
}
