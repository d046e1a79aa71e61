//! Renders a NIfTI (or NRRD) file to PNG with the GPU ray caster.
//!
//! `cargo run --release --example nifti_to_png -- ../shared/data/KmeansTest_T1UCharRaw.nii.gz head.png`

use volslice::gpu::{ContextOptions, GpuContext};
use volslice::methods::raycast::{RaycastOptions, RaycastRenderer};
use volslice::{scene::transfer::presets, Camera, FrameSpec, Renderer, Scene};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(input), Some(output)) = (args.next(), args.next()) else {
        anyhow::bail!("usage: nifti_to_png INPUT.nii[.gz] OUTPUT.png");
    };
    let volume = volslice::io::read_volume(&input)?;
    let tf = presets::for_volume(&volume);
    let scene = Scene::new(volume, tf).with_camera(Camera::orbit(30.0, 15.0));
    let ctx = GpuContext::new(&ContextOptions::default())?;
    let mut renderer = RaycastRenderer::new(&ctx, RaycastOptions::default())?;
    let frame = renderer.render(&scene, &FrameSpec::new(512, 512))?;
    volslice::io::output::write_png(&frame.image, &output, [0.0, 0.0, 0.0])?;
    println!(
        "{input} -> {output} in {:.1} ms",
        frame.stats.timing.best().as_secs_f64() * 1e3
    );
    Ok(())
}
