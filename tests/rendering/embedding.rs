//! Embedding: the GPU-renderer interface drawing into views the caller owns, on a device the
//! caller created, and the display pass.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use crate::common::harness::{gpu, note, Backend, Test};
use volslice::gpu::GpuRenderer;
use volslice::gpu::{DisplayPass, FormatChoice, GpuContext, Target, TargetFormat};
use volslice::methods::MethodConfig;
use volslice::scene::phantom::Phantom;
use volslice::{Camera, FrameSpec, Image, Method, Scene};

const GPU_METHODS: [Method; 3] = [Method::Raycast, Method::AxisAligned, Method::ViewAligned];

fn scene() -> Scene {
    let p = Phantom::Ct;
    Scene::new(p.volume(32).unwrap(), p.transfer_function()).with_camera(Camera::orbit(30.0, 20.0))
}

/// Renders one frame of `r` into a fresh `format` target through prepare and encode.
fn encode_into(
    ctx: &GpuContext,
    r: &mut dyn GpuRenderer,
    scene: &Scene,
    spec: &FrameSpec,
    format: TargetFormat,
) -> Image {
    let target = Target::new(ctx, spec.width, spec.height, format).unwrap();
    r.prepare(scene, spec, target.storage_format()).unwrap();
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    r.encode(&mut enc, target.view()).unwrap();
    ctx.queue().submit([enc.finish()]);
    target.read(ctx).unwrap()
}

fn max_diff(a: &Image, b: &Image) -> f32 {
    a.pixels()
        .iter()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..4).map(move |i| (p[i] - q[i]).abs()))
        .fold(0.0, f32::max)
}

/// A renderer asked for rgba32float (the default) composites in rgba32float whatever the
/// caller's view: into an rgba16float view it equals the offscreen rgba32float frame rounded
/// once to half floats (within one half-float step), and it is closer to it than slicing
/// directly into rgba16float, which rounds every slice's blend.
fn every_method_composites_in_its_own_format_whatever_the_view(b: &Backend) {
    let ctx = &b.ctx;
    let scene = scene();
    let spec = FrameSpec::new(48, 40).with_sample_distance(0.25);
    for method in GPU_METHODS {
        let config = MethodConfig::default_for(method);
        let exact = config
            .renderer(Some(ctx))
            .unwrap()
            .render(&scene, &spec)
            .unwrap()
            .image;
        let mut r = config.gpu_renderer(ctx).unwrap();
        let viewed = encode_into(ctx, r.as_mut(), &scene, &spec, TargetFormat::Rgba16Float);
        // One conversion to f16: within one unit in the last place (10 stored bits, 2^-10 relative
        // at most), since the GPU may round the conversion either way.
        let worst = exact
            .pixels()
            .iter()
            .zip(viewed.pixels())
            .flat_map(|(p, q)| {
                (0..4).map(move |i| (p[i] - q[i]).abs() / (p[i].abs() * 2f32.powi(-10) + 1e-7))
            })
            .fold(0.0, f32::max);
        note!(
            "{}: {method:?}: worst difference to the rgba32float frame {worst:.2} half-float steps",
            b.name
        );
        assert!(
            worst <= 1.0,
            "{} {method:?}: {worst} half-float steps from the rgba32float frame",
            b.name
        );
        if method != Method::Raycast {
            let direct = config
                .with_format(FormatChoice::Fixed(TargetFormat::Rgba16Float))
                .renderer(Some(ctx))
                .unwrap()
                .render(&scene, &spec)
                .unwrap()
                .image;
            let (via_view, via_f16) = (max_diff(&viewed, &exact), max_diff(&direct, &exact));
            note!("{}: {method:?}: max error via the view {via_view:.2e}, blended in rgba16float {via_f16:.2e}", b.name);
            // No worse through the view; strictly better where rgba16float rounds many blends
            // (view-aligned slicing with skipping composites 256 planes per pass in f32, so
            // its few blends in rgba16float round about as often as the copy: equal there).
            assert!(
                via_view <= via_f16,
                "{} {method:?}: {via_view} vs {via_f16}",
                b.name
            );
        }
    }
}

/// An encode that was not prepared is an error that says what to do, never a blank frame.
fn encode_without_prepare_is_an_error(b: &Backend) {
    let ctx = &b.ctx;
    let target = Target::new(ctx, 8, 8, TargetFormat::Rgba8Unorm).unwrap();
    for method in GPU_METHODS {
        let r = MethodConfig::default_for(method).gpu_renderer(ctx).unwrap();
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        let err = r.encode(&mut enc, target.view()).unwrap_err().to_string();
        assert!(err.contains("prepare"), "{} {method:?}: {err}", b.name);
    }
    let err = MethodConfig::Reference(Default::default())
        .gpu_renderer(ctx)
        .err()
        .map(|e| e.to_string());
    assert!(err.is_some_and(|e| e.contains("reference")));
}

/// The web's path, `Offscreen::render_async` (awaited here with pollster), gives every method's
/// frame of `Renderer::render` bit for bit, with the same statistics.
fn render_async_is_render(b: &Backend) {
    use volslice::gpu::Offscreen;
    use volslice::Renderer;
    let ctx = &b.ctx;
    let scene = scene();
    let spec = FrameSpec::new(40, 30);
    for method in GPU_METHODS {
        let config = MethodConfig::default_for(method);
        let mut sync = Offscreen::wrap(config.gpu_renderer(ctx).unwrap());
        let mut asynchronous = Offscreen::wrap(config.gpu_renderer(ctx).unwrap());
        let a = sync.render(&scene, &spec).unwrap();
        let f = pollster::block_on(asynchronous.render_async(&scene, &spec)).unwrap();
        assert_eq!(a.image.pixels(), f.image.pixels(), "{} {method:?}", b.name);
        assert_eq!(
            (a.stats.slices, a.stats.passes, a.stats.format),
            (f.stats.slices, f.stats.passes, f.stats.format),
            "{} {method:?}",
            b.name
        );
        assert!(f.stats.timing.gpu.is_none() && f.stats.fragments.is_none());
    }
}

/// A context made from the application's own device renders every method and leaves the
/// application's uncaptured-error handler in place.
fn from_parts_keeps_the_host_error_handler(b: &Backend) {
    let backends = if b.name == "gl" {
        wgpu::Backends::GL
    } else {
        wgpu::Backends::VULKAN
    };
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc);
    let adapter = pollster::block_on(instance.request_adapter(&Default::default())).unwrap();
    let (required_features, required_limits) = volslice::gpu::device_requirements(&adapter);
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        required_features,
        required_limits,
        ..Default::default()
    }))
    .unwrap();
    let errors = Arc::new(AtomicUsize::new(0));
    let seen = errors.clone();
    device.on_uncaptured_error(Arc::new(move |_| {
        seen.fetch_add(1, Ordering::SeqCst);
    }));
    let ctx = GpuContext::from_parts(instance, adapter, device.clone(), queue);
    let scene = scene();
    let spec = FrameSpec::new(24, 16);
    for method in GPU_METHODS {
        let mut r = MethodConfig::default_for(method)
            .gpu_renderer(&ctx)
            .unwrap();
        let img = encode_into(&ctx, r.as_mut(), &scene, &spec, TargetFormat::Rgba32Float);
        assert!(
            img.pixels().iter().any(|p| p[3] > 0.05),
            "{} {method:?}: empty frame",
            b.name
        );
    }
    assert_eq!(
        errors.load(Ordering::SeqCst),
        0,
        "{}: volslice raised errors",
        b.name
    );
    // An application error outside any scope reaches the application's handler.
    let _ = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: 4,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::MAP_WRITE,
        mapped_at_creation: false,
    });
    assert_eq!(
        errors.load(Ordering::SeqCst),
        1,
        "{}: the host's handler was replaced",
        b.name
    );
}

/// Renderers on one context share one upload per volume and format; it is freed with its last
/// holder.
fn uploads_are_shared_per_volume_and_format(b: &Backend) {
    let ctx = &b.ctx;
    let volume = Arc::new(Phantom::Sphere.volume(16).unwrap());
    let format = volslice::gpu::VolumeFormat::R16Float;
    let a = ctx.upload_volume(&volume, format).unwrap();
    let again = ctx.upload_volume(&volume, format).unwrap();
    assert!(
        Arc::ptr_eq(&a, &again),
        "{}: a second upload of the same volume",
        b.name
    );
    let other = ctx
        .upload_volume(&volume, volslice::gpu::VolumeFormat::R32Float)
        .unwrap();
    assert!(!Arc::ptr_eq(&a, &other));
    let copy = Arc::new(Phantom::Sphere.volume(16).unwrap());
    assert!(
        !Arc::ptr_eq(&a, &ctx.upload_volume(&copy, format).unwrap()),
        "{}: another Arc is another volume",
        b.name
    );
    let weak = Arc::downgrade(&a);
    drop((a, again));
    assert!(
        weak.upgrade().is_none(),
        "{}: the upload outlived its holders",
        b.name
    );
}

/// The display pass: premultiplied colour over the background, clamped, sRGB-encoded, from a
/// float image and from one of f32 bit patterns alike.
fn display_pass_shows_a_linear_frame(b: &Backend) {
    let ctx = &b.ctx;
    let pixels: [[f32; 4]; 4] = [
        [0.0; 4],
        [0.5, 0.25, 0.0, 0.5],
        [0.9, 0.9, 0.9, 1.0],
        [2.0, 0.1, 0.0, 1.0],
    ];
    let background = [0.2f32, 0.4, 0.0];
    for (format, bytes) in [
        (
            wgpu::TextureFormat::Rgba32Float,
            bytemuck::cast_slice::<_, u8>(&pixels).to_vec(),
        ),
        (
            wgpu::TextureFormat::Rgba32Uint,
            bytemuck::cast_slice::<_, u8>(&pixels).to_vec(),
        ),
    ] {
        let source = ctx.device().create_texture(&wgpu::TextureDescriptor {
            label: None,
            size: wgpu::Extent3d {
                width: 4,
                height: 1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        ctx.queue().write_texture(
            source.as_image_copy(),
            &bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(64),
                rows_per_image: Some(1),
            },
            source.size(),
        );
        let shown = Target::new(ctx, 4, 1, TargetFormat::Rgba8Unorm).unwrap();
        let mut display = DisplayPass::new(ctx, wgpu::TextureFormat::Rgba8Unorm, background);
        let mut enc = ctx.device().create_command_encoder(&Default::default());
        let view = source.create_view(&Default::default());
        display
            .encode(&mut enc, (&view, format), shown.view())
            .unwrap();
        ctx.queue().submit([enc.finish()]);
        let got = shown.read(ctx).unwrap();
        for (p, q) in pixels.iter().zip(got.pixels()) {
            for i in 0..3 {
                let want = srgb((p[i] + (1.0 - p[3]) * background[i]).clamp(0.0, 1.0));
                assert!(
                    (q[i] - want).abs() <= 1.0 / 255.0,
                    "{} {format:?}: {p:?} -> {q:?}, want {want} in channel {i}",
                    b.name
                );
            }
            assert_eq!(q[3], 1.0);
        }
    }
}

/// Two renderers of one configuration, each with its own volume, alive together and drawing in
/// turn into one target that the display pass then shows in the same encoder (the viewer's
/// whole level and its detail, `viewer::VolumeView`; a new renderer replaces the older one
/// most turns): every frame read back is the frame a renderer of its volume alone draws. On
/// GL (Mesa 22.3 llvmpipe) the read returned the previous frame in every run before
/// `Target::read` waited for the frame there.
fn two_renderers_take_turns_in_one_target(b: &Backend) {
    let ctx = &b.ctx;
    let spec = FrameSpec::new(48, 40);
    let scenes = [scene(), {
        // The same type as the first (the viewer's whole level and its detail are), another
        // size and view.
        let p = Phantom::Ct;
        Scene::new(p.volume(24).unwrap(), p.transfer_function())
            .with_camera(Camera::orbit(-20.0, 35.0))
    }];
    for method in GPU_METHODS {
        let config = MethodConfig::default_for(method);
        let format = TargetFormat::Rgba32Float;
        let alone: Vec<Image> = scenes
            .iter()
            .map(|s| {
                let mut r = config.gpu_renderer(ctx).unwrap();
                encode_into(ctx, r.as_mut(), s, &spec, format)
            })
            .collect();
        let target = Target::new(ctx, spec.width, spec.height, format).unwrap();
        // Shown as the viewer shows it: the display pass reads the target in the same encoder.
        let shown = Target::new(ctx, spec.width, spec.height, TargetFormat::Rgba8Unorm).unwrap();
        let mut display = DisplayPass::new(ctx, wgpu::TextureFormat::Rgba8Unorm, [0.0; 3]);
        // The viewer's pattern: the two volumes' renderers kept, the least recent replaced.
        let mut renderers: Vec<Option<Box<dyn GpuRenderer>>> = vec![None, None];
        for (turn, i) in [0, 1, 0, 1, 1, 0, 1, 0, 1].into_iter().enumerate() {
            if turn % 3 != 2 || renderers[i].is_none() {
                renderers[i] = Some(config.gpu_renderer(ctx).unwrap());
            }
            let r = renderers[i].as_mut().unwrap();
            r.prepare(&scenes[i], &spec, target.storage_format())
                .unwrap();
            let mut enc = ctx.device().create_command_encoder(&Default::default());
            r.encode(&mut enc, target.view()).unwrap();
            display
                .encode(
                    &mut enc,
                    (target.view(), target.storage_format()),
                    shown.view(),
                )
                .unwrap();
            ctx.queue().submit([enc.finish()]);
            let got = target.read(ctx).unwrap();
            let d = max_diff(&got, &alone[i]);
            assert!(
                d <= 1e-6,
                "{} {method:?}: turn {turn} (renderer {i}) differs from its volume drawn alone \
                 by {d}; from the other's frame by {}",
                b.name,
                max_diff(&got, &alone[1 - i])
            );
            // And what is shown is that frame over black, sRGB-encoded (8 bits: within 2 codes).
            let seen = shown.read(ctx).unwrap();
            let off = seen
                .pixels()
                .iter()
                .zip(alone[i].pixels())
                .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - srgb(q[k].clamp(0.0, 1.0))).abs()))
                .fold(0.0, f32::max);
            assert!(
                off <= 2.0 / 255.0,
                "{} {method:?}: turn {turn}: shown {off} off",
                b.name
            );
        }
    }
}

/// The sRGB encoding of a linear value in [0, 1].
fn srgb(c: f32) -> f32 {
    if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(every_method_composites_in_its_own_format_whatever_the_view),
        gpu!(encode_without_prepare_is_an_error),
        gpu!(render_async_is_render),
        gpu!(from_parts_keeps_the_host_error_handler),
        gpu!(uploads_are_shared_per_volume_and_format),
        gpu!(two_renderers_take_turns_in_one_target),
        gpu!(display_pass_shows_a_linear_frame),
    ]
}
