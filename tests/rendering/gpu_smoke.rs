//! The GPU works on every backend present: render a known colour and read it back, at a width
//! whose rows need padding.

use crate::common::harness::{gpu, note, Backend, Test};

use volslice::gpu::{Target, TargetFormat};

fn clear_and_read_back(backend: &Backend) {
    let (name, ctx) = (backend.name, &backend.ctx);
    note!("{name}: {}", ctx.describe());
    for format in TargetFormat::ALL {
        // 37 pixels: 148 / 296 / 592 bytes per row, none a multiple of 256.
        let t = Target::new(ctx, 37, 5, format).unwrap();
        let mut color = wgpu::Color {
            r: 0.25,
            g: 0.5,
            b: 0.75,
            a: 1.0,
        };
        // rgba32float where the device cannot render it is stored as f32 bits in
        // rgba32uint: clear it to the bit patterns, which must read back as the floats.
        if t.storage_format() == wgpu::TextureFormat::Rgba32Uint {
            note!("{name}: {} stored as f32 bits", format.name());
            let bits = |v: f64| f64::from((v as f32).to_bits());
            color = wgpu::Color {
                r: bits(color.r),
                g: bits(color.g),
                b: bits(color.b),
                a: bits(color.a),
            };
        }
        ctx.scoped("clear", || {
            let mut enc = ctx.device().create_command_encoder(&Default::default());
            {
                let _pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: None,
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: t.view(),
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(color),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
            }
            ctx.queue().submit([enc.finish()]);
            Ok(())
        })
        .unwrap();
        let img = t.read(ctx).unwrap();
        let tol = if format == TargetFormat::Rgba8Unorm {
            0.5 / 255.0 + 1e-6
        } else {
            1e-6
        };
        for p in img.pixels() {
            for (got, want) in p.iter().zip([0.25, 0.5, 0.75, 1.0]) {
                assert!((got - want).abs() <= tol, "{name} {}: {p:?}", format.name());
            }
        }
    }
}

fn validation_errors_become_rust_errors(backend: &Backend) {
    let ctx = &backend.ctx;
    let err = ctx
        .scoped("a deliberately invalid texture", || {
            let _ = ctx.device().create_texture(&wgpu::TextureDescriptor {
                label: None,
                size: wgpu::Extent3d {
                    width: 0,
                    height: 0,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            });
            Ok(())
        })
        .unwrap_err();
    assert!(err.to_string().contains("deliberately invalid"), "{err}");
}

fn oversized_volume_names_the_limit(backend: &Backend) {
    let ctx = &backend.ctx;
    let max = ctx.limits().max_texture_dimension_3d;
    let err = ctx
        .check_3d("the volume's 3D texture", [max + 1, 1, 1])
        .unwrap_err();
    assert!(
        err.to_string().contains("max_texture_dimension_3d"),
        "{err}"
    );
}

pub(crate) fn tests() -> Vec<Test> {
    vec![
        gpu!(clear_and_read_back),
        gpu!(validation_errors_become_rust_errors),
        gpu!(oversized_volume_names_the_limit),
    ]
}
