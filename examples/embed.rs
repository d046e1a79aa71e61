//! volslice inside an application that owns its wgpu device: the application creates the
//! device (asking for what volslice needs), renders a volume with each GPU method into its own
//! texture, shows it with the display pass and writes a PNG per method.
//!
//! `cargo run --release --example embed -- [OUT_DIR]`

use volslice::gpu::{device_requirements, DisplayPass, GpuContext, Target, TargetFormat};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Method, Scene};

fn main() -> anyhow::Result<()> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| ".".into()));
    // The application's own instance, adapter, device and queue.
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env());
    let adapter = pollster::block_on(instance.request_adapter(&Default::default()))?;
    let (required_features, required_limits) = device_requirements(&adapter);
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_features,
        required_limits,
        ..Default::default()
    }))?;
    let ctx = GpuContext::from_parts(instance, adapter, device.clone(), queue.clone());

    let scene = Scene::new(Phantom::Ct.volume(64)?, Phantom::Ct.transfer_function())
        .with_camera(Camera::orbit(30.0, 20.0));
    let (w, h) = (160, 120);
    // The application's texture: linear premultiplied frames in half floats (the renderers
    // composite in rgba32float and round once into it).
    let linear = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("application texture"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba16Float,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        view_formats: &[],
    });
    let linear_view = linear.create_view(&Default::default());
    // What a window would show: over black, sRGB-encoded bytes (read back here for the PNG).
    let shown = Target::new(&ctx, w, h, TargetFormat::Rgba8Unorm)?;
    let mut display = DisplayPass::new(&ctx, wgpu::TextureFormat::Rgba8Unorm, [0.0; 3]);
    for method in [Method::Raycast, Method::AxisAligned, Method::ViewAligned] {
        let mut renderer = MethodConfig::default_for(method).gpu_renderer(&ctx)?;
        let stats = renderer.prepare(&scene, &FrameSpec::new(w, h), linear.format())?;
        let mut encoder = device.create_command_encoder(&Default::default());
        renderer.encode(&mut encoder, &linear_view)?;
        display.encode(&mut encoder, (&linear_view, linear.format()), shown.view())?;
        queue.submit([encoder.finish()]);
        let frame = shown.read(&ctx)?;
        let bytes = frame
            .pixels()
            .iter()
            .flatten()
            .map(|&v| (v * 255.0).round() as u8);
        let path = out.join(format!("embed_{}.png", method.name()));
        image::RgbaImage::from_raw(w, h, bytes.collect())
            .expect("w*h*4 bytes")
            .save(&path)?;
        println!(
            "{}: {} slices, wrote {}",
            method.name(),
            stats.slices.unwrap_or(0),
            path.display()
        );
    }
    Ok(())
}
