//! The demos' motion computed on the GPU (as in the paper): read back for a CPU build, or left
//! on the device for its build ([`GpuAnimator::balls_buffer`]).

use crate::context::GpuContext;
use crate::layout::AnimateParams;
use metaray::model::Ball;
use metaray::scene::SwirlBall;
use metaray::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Workgroup size of `animate` in x.
const GROUP: u32 = 64;
/// Largest workgroup count per dispatch dimension (the WebGPU minimum limit).
const MAX_GROUPS_PER_DIMENSION: u32 = 65_535;

/// Swirl parameters resident on the GPU, and the buffers the animated balls land in.
pub struct GpuAnimator {
    params: wgpu::Buffer,
    animated: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    count: u32,
    groups: (u32, u32),
}

impl GpuAnimator {
    /// Uploads the motion parameters once.
    pub fn new(ctx: &GpuContext, swirl: &[SwirlBall]) -> Result<GpuAnimator> {
        use wgpu::BufferUsages as U;
        let ball_bytes = (swirl.len().max(1) * size_of::<Ball>()) as u64;
        let swirl_bytes = (swirl.len().max(1) * size_of::<SwirlBall>()) as u64;
        for (buffer, bytes) in [("swirl parameters", swirl_bytes), ("balls", ball_bytes)] {
            if bytes > ctx.max_binding_bytes() {
                return Err(Error::DeviceLimit {
                    buffer: buffer.into(),
                    bytes,
                    limit: ctx.max_binding_bytes(),
                    adapter: ctx.adapter_description(),
                });
            }
        }
        let buffer = |label: &str, size: u64, usage: U| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        let params = buffer(
            "metaray animate params",
            size_of::<AnimateParams>() as u64,
            U::STORAGE | U::COPY_DST,
        );
        let swirl_buffer = buffer("metaray swirl", swirl_bytes, U::STORAGE | U::COPY_DST);
        let animated = buffer(
            "metaray animated balls",
            ball_bytes,
            U::STORAGE | U::COPY_SRC,
        );
        let readback = buffer(
            "metaray animated readback",
            ball_bytes,
            U::MAP_READ | U::COPY_DST,
        );
        ctx.queue
            .write_buffer(&swirl_buffer, 0, bytemuck::cast_slice(swirl));
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray animate bind group"),
            layout: &ctx.animate_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: swirl_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: animated.as_entire_binding(),
                },
            ],
        });
        let count = swirl.len() as u32;
        let total = count.div_ceil(GROUP).max(1);
        let x = total.min(MAX_GROUPS_PER_DIMENSION);
        let groups = (x, total.div_ceil(x));
        ctx.check()?;
        Ok(GpuAnimator {
            params,
            animated,
            readback,
            bind_group,
            count,
            groups,
        })
    }

    /// Dispatches the motion at `time` and the copy to the readback buffer.
    pub fn submit(&self, ctx: &GpuContext, time: f32) -> wgpu::SubmissionIndex {
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("metaray animate"),
            });
        self.encode(ctx, &mut encoder, time);
        let bytes = self.count as u64 * size_of::<Ball>() as u64;
        if bytes > 0 {
            encoder.copy_buffer_to_buffer(&self.animated, 0, &self.readback, 0, bytes);
        }
        ctx.queue.submit([encoder.finish()])
    }

    /// Records the motion at `time` into `encoder`: the balls land in [`Self::balls_buffer`]
    /// (the parameters are written on the queue, before the next submission).
    pub fn encode(&self, ctx: &GpuContext, encoder: &mut wgpu::CommandEncoder, time: f32) {
        let params = AnimateParams {
            time,
            count: self.count,
            row_length: self.groups.0 * GROUP,
            pad: 0,
        };
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&params));
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("metaray animate pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&ctx.animate_pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.dispatch_workgroups(self.groups.0, self.groups.1, 1);
    }

    /// The device buffer the animated balls land in (as `metaray::model::Ball`).
    pub fn balls_buffer(&self) -> &wgpu::Buffer {
        &self.animated
    }

    /// The balls of a submitted animation step (waits for it alone).
    pub fn read(&self, ctx: &GpuContext, submission: wgpu::SubmissionIndex) -> Result<Vec<Ball>> {
        if self.count == 0 {
            ctx.wait(submission)?;
            return Ok(Vec::new());
        }
        let bytes = self.count as u64 * size_of::<Ball>() as u64;
        let slice = self.readback.slice(..bytes);
        map_and_wait(ctx, &slice, submission)?;
        let balls = {
            let view = slice.get_mapped_range().map_err(|e| Error::Device {
                reason: format!(
                    "{}: reading the animated balls failed: {e}",
                    ctx.adapter_description()
                ),
            })?;
            bytemuck::cast_slice::<u8, Ball>(&view).to_vec()
        };
        self.readback.unmap();
        Ok(balls)
    }

    /// Animates and reads back in one call.
    pub fn animate(&self, ctx: &GpuContext, time: f32) -> Result<Vec<Ball>> {
        let submission = self.submit(ctx, time);
        self.read(ctx, submission)
    }
}

/// Maps `slice` for reading once `submission` has finished, failing on a device error.
pub fn map_and_wait(
    ctx: &GpuContext,
    slice: &wgpu::BufferSlice<'_>,
    submission: wgpu::SubmissionIndex,
) -> Result<()> {
    let mapped = Arc::new(AtomicBool::new(false));
    let failed = Arc::new(AtomicBool::new(false));
    let (m, f) = (mapped.clone(), failed.clone());
    slice.map_async(wgpu::MapMode::Read, move |result| match result {
        Ok(()) => m.store(true, Ordering::Release),
        Err(_) => f.store(true, Ordering::Release),
    });
    ctx.wait(submission)?;
    // The callback runs inside a poll, on whichever thread polls: when another thread shares the
    // device, its poll may be the one running our callback, still after ours returned. Poll
    // again until the callback has run (a bounded number of times).
    for _ in 0..10_000 {
        if mapped.load(Ordering::Acquire) || failed.load(Ordering::Acquire) {
            break;
        }
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::Device {
                reason: format!(
                    "{}: waiting for a mapping failed: {e}",
                    ctx.adapter_description()
                ),
            })?;
        ctx.check()?;
        std::thread::yield_now();
    }
    if !mapped.load(Ordering::Acquire) {
        return Err(Error::Device {
            reason: format!(
                "{}: mapping a readback buffer failed",
                ctx.adapter_description()
            ),
        });
    }
    Ok(())
}
