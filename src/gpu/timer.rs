//! GPU frame timing: timestamp queries where the device has them, wall time otherwise.

use std::time::Duration;

use web_time::Instant;

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::render::FrameTiming;

/// Times one command encoder's worth of GPU work.
#[derive(Debug)]
pub struct GpuTimer {
    queries: Option<Queries>,
}

#[derive(Debug)]
struct Queries {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    read: wgpu::Buffer,
    period_ns: f64,
}

impl GpuTimer {
    /// A timer; it measures GPU time only when the device has timestamp queries inside
    /// encoders.
    pub fn new(ctx: &GpuContext) -> GpuTimer {
        let need =
            wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS;
        let queries = ctx.has(need).then(|| {
            let d = ctx.device();
            Queries {
                set: d.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("volslice timer"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                }),
                resolve: d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("volslice timer resolve"),
                    size: 16,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                }),
                read: d.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("volslice timer read"),
                    size: 16,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                    mapped_at_creation: false,
                }),
                period_ns: f64::from(ctx.queue().get_timestamp_period()),
            }
        });
        GpuTimer { queries }
    }

    /// True when GPU time is measured.
    pub fn has_timestamps(&self) -> bool {
        self.queries.is_some()
    }

    /// Records `f` into a new encoder between two timestamps, submits it and waits.
    pub fn submit(
        &self,
        ctx: &GpuContext,
        f: impl FnOnce(&mut wgpu::CommandEncoder) -> Result<()>,
    ) -> Result<FrameTiming> {
        let mut enc = ctx
            .device()
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("volslice frame"),
            });
        if let Some(q) = &self.queries {
            enc.write_timestamp(&q.set, 0);
        }
        f(&mut enc)?;
        if let Some(q) = &self.queries {
            enc.write_timestamp(&q.set, 1);
            enc.resolve_query_set(&q.set, 0..2, &q.resolve, 0);
            enc.copy_buffer_to_buffer(&q.resolve, 0, &q.read, 0, 16);
        }
        let start = Instant::now();
        ctx.queue().submit([enc.finish()]);
        ctx.wait()?;
        let wall = start.elapsed();
        let gpu = match &self.queries {
            Some(q) => Some(read_timestamps(ctx, q)?),
            None => None,
        };
        Ok(FrameTiming { gpu, wall })
    }
}

impl GpuTimer {
    /// The median time of `repeats` frames (at least one) after `warmup` untimed ones, each
    /// recorded by `record` into its own encoder, submitted and waited for; and whether every
    /// timed frame had GPU timestamps (else its wall time counted). Errors name `during`.
    pub fn median(
        &self,
        ctx: &GpuContext,
        during: &'static str,
        warmup: usize,
        repeats: usize,
        mut record: impl FnMut(&mut wgpu::CommandEncoder),
    ) -> Result<(Duration, bool)> {
        let mut times = Vec::with_capacity(repeats.max(1));
        let mut gpu_timed = true;
        for frame in 0..warmup + repeats.max(1) {
            let t = ctx.scoped(during, || {
                self.submit(ctx, |enc| {
                    record(enc);
                    Ok(())
                })
            })?;
            if frame >= warmup {
                gpu_timed &= t.gpu.is_some();
                times.push(t.best());
            }
        }
        times.sort();
        Ok((times[times.len() / 2], gpu_timed))
    }
}

fn read_timestamps(ctx: &GpuContext, q: &Queries) -> Result<Duration> {
    let ticks: [u64; 2] = {
        let data = ctx.map_read(q.read.slice(..))?;
        let t: &[u64] = bytemuck::cast_slice(&data);
        [t[0], t[1]]
    };
    q.read.unmap();
    let ns = ticks[1].saturating_sub(ticks[0]) as f64 * q.period_ns;
    Ok(Duration::from_nanos(ns as u64))
}
