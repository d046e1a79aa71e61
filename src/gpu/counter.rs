//! Fragment counts measured by the GPU: a pipeline-statistics query (fragment shader
//! invocations) around each render pass a slicer's frame records, summed after the frame.
//! Where the device has no `PIPELINE_STATISTICS_QUERY` (wgpu's GL backend) there is no count.
//!
//! The count is what the fragment programs really ran: fragments the stencil rejected
//! (skipped or culled) are not in it, nor are the occlusion checks' own (one per pixel and
//! check, in their own passes).

use std::cell::Cell;

use crate::error::Result;
use crate::gpu::GpuContext;

/// Queries of one frame, grown as frames need more passes.
#[derive(Debug)]
pub(crate) struct FragmentCounter {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    read: wgpu::Buffer,
    capacity: u32,
    used: Cell<u32>,
    /// Whether this frame's passes outnumbered the queries (the count is then unknown).
    overflow: Cell<bool>,
}

impl FragmentCounter {
    /// A counter for frames of up to `passes` passes, `None` where the device cannot count.
    pub(crate) fn new(ctx: &GpuContext, passes: u32) -> Option<FragmentCounter> {
        if !ctx.has(wgpu::Features::PIPELINE_STATISTICS_QUERY) {
            return None;
        }
        let capacity = passes.clamp(16, 4096).next_power_of_two();
        let d = ctx.device();
        let bytes = u64::from(capacity) * 8;
        Some(FragmentCounter {
            set: d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("volslice fragment counter"),
                ty: wgpu::QueryType::PipelineStatistics(
                    wgpu::PipelineStatisticsTypes::FRAGMENT_SHADER_INVOCATIONS,
                ),
                count: capacity,
            }),
            resolve: d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("volslice fragment counter resolve"),
                size: bytes,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            read: d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("volslice fragment counter read"),
                size: bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            }),
            capacity,
            used: Cell::new(0),
            overflow: Cell::new(false),
        })
    }

    /// Starts a frame.
    pub(crate) fn reset(&self) {
        self.used.set(0);
        self.overflow.set(false);
    }

    /// Begins counting `pass` (end it with [`FragmentCounter::end`] before the pass ends).
    pub(crate) fn begin(&self, pass: &mut wgpu::RenderPass<'_>) -> bool {
        let i = self.used.get();
        if i >= self.capacity {
            self.overflow.set(true);
            return false;
        }
        pass.begin_pipeline_statistics_query(&self.set, i);
        self.used.set(i + 1);
        true
    }

    /// Ends the count of `pass` begun by [`FragmentCounter::begin`] (when it returned true).
    pub(crate) fn end(pass: &mut wgpu::RenderPass<'_>, begun: bool) {
        if begun {
            pass.end_pipeline_statistics_query();
        }
    }

    /// Records the resolve of this frame's queries, after its last pass.
    pub(crate) fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let n = self.used.get();
        if n > 0 {
            encoder.resolve_query_set(&self.set, 0..n, &self.resolve, 0);
            encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.read, 0, u64::from(n) * 8);
        }
    }

    /// The frame's fragment shader invocations, once its submission has completed.
    pub(crate) fn read(&self, ctx: &GpuContext) -> Result<Option<u64>> {
        let n = self.used.get() as usize;
        if self.overflow.get() {
            return Ok(None);
        }
        if n == 0 {
            return Ok(Some(0));
        }
        let total = {
            let data = ctx.map_read(self.read.slice(..n as u64 * 8))?;
            let counts: &[u64] = bytemuck::cast_slice(&data);
            counts.iter().sum()
        };
        self.read.unmap();
        Ok(Some(total))
    }
}
