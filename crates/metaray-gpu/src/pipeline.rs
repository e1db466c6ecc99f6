//! The GPU's stages of the one frame loop ([`metaray::backend::run_frames_with`]) for demo
//! animations, as in Gourmel et al. 2009: the motion is computed on the device, and frame N+1 is
//! submitted before frame N is read back and handed to the sink.
//!
//! - [`HostBuildStages`]: motion on the GPU, read back, built on the CPU, traced on the GPU. While
//!   the GPU traces frame N, the CPU builds frame N+1 (its motion was submitted before frame N's
//!   trace; the uploads alternate between two buffer sets).
//! - [`DeviceStages`]: motion, build and trace all on resident buffers; only the image (with the
//!   status words and the tree's depth) comes back. A frame is one submission.
//!
//! Without `job.pipeline`, each stage is submitted and waited for alone, so that the report times
//! each one; the frames are the same.

use crate::animate::GpuAnimator;
use crate::build::{DeviceTree, GpuBuilder};
use crate::frame::FrameBuffers;
use crate::{device_build_stats, GpuBackend};
use metaray::backend::{ms_since, Backend, FrameInput, FrameSink, FrameStages, JobReport};
use metaray::bvh::Bvh;
use metaray::frame::Frame;
use metaray::job::RenderJob;
use metaray::model::BallSet;
use metaray::scene::{Demo, Scene};
use metaray::Result;
use std::time::Instant;

/// A frame submitted to one of the two buffer sets.
pub struct Submitted {
    set: usize,
    submission: wgpu::SubmissionIndex,
}

/// Motion on the GPU, build on the CPU, trace on the GPU (see the module's text).
pub struct HostBuildStages<'a> {
    backend: &'a GpuBackend,
    job: &'a RenderJob,
    animator: GpuAnimator,
    sets: [FrameBuffers; 2],
    next_set: usize,
    template: Scene,
    /// The motion of a frame submitted ahead of its `prepare`.
    motion_ahead: Option<(usize, wgpu::SubmissionIndex)>,
}

impl<'a> HostBuildStages<'a> {
    /// The stages of `job`'s demo on `backend`.
    pub fn new(backend: &'a GpuBackend, job: &'a RenderJob, demo: Demo) -> Result<Self> {
        let ctx = &backend.ctx;
        Ok(HostBuildStages {
            backend,
            job,
            animator: GpuAnimator::new(ctx, &demo.swirl())?,
            sets: [FrameBuffers::new(ctx), FrameBuffers::new(ctx)],
            next_set: 0,
            template: job.template_scene(&[])?,
            motion_ahead: None,
        })
    }
}

impl FrameStages for HostBuildStages<'_> {
    type Prepared = (Scene, Bvh);
    type InFlight = Submitted;

    fn overlaps(&self) -> bool {
        self.job.pipeline
    }

    fn prepare(&mut self, k: usize, report: &mut JobReport) -> Result<FrameInput<(Scene, Bvh)>> {
        let (ctx, job) = (&self.backend.ctx, self.job);
        let motion = match self.motion_ahead.take() {
            Some((ahead, submission)) if ahead == k => submission,
            _ => self.animator.submit(ctx, job.frames[k].time),
        };
        let t = Instant::now();
        let balls = self.animator.read(ctx, motion)?;
        report.stages.animate_ms += ms_since(t);
        let scene = job.frame_scene(&self.template, k, BallSet::spheres(balls))?;
        let t = Instant::now();
        let bvh = self.backend.build_bvh(&scene, &job.build)?;
        report.stages.build_ms += ms_since(t);
        Ok(FrameInput::Ready((scene, bvh)))
    }

    fn submit(
        &mut self,
        _k: usize,
        (scene, bvh): (Scene, Bvh),
        next: Option<usize>,
        _sink: &dyn FrameSink,
        report: &mut JobReport,
    ) -> Result<Submitted> {
        let (ctx, job) = (&self.backend.ctx, self.job);
        let set = self.next_set;
        self.next_set = 1 - set;
        let t = Instant::now();
        self.sets[set].upload(ctx, &scene, &bvh, &job.settings)?;
        report.stages.upload_ms += ms_since(t);
        report.last_bvh = Some(bvh.stats.clone());
        let t = Instant::now();
        if job.pipeline {
            // The next frame's motion goes first so that the CPU can build it while this frame
            // traces (the queue runs submissions in order).
            if let Some(next) = next {
                let motion = self.animator.submit(ctx, job.frames[next].time);
                self.motion_ahead = Some((next, motion));
            }
        }
        let submission = self.sets[set].submit(ctx);
        if !job.pipeline {
            ctx.wait(submission.clone())?;
        }
        // Pipelined, this is the submitting alone (a software driver may run the work here).
        report.stages.trace_ms += ms_since(t);
        Ok(Submitted { set, submission })
    }

    fn finish(&mut self, submitted: Submitted, report: &mut JobReport) -> Result<Frame> {
        let t = Instant::now();
        let frame = self.sets[submitted.set].read(&self.backend.ctx, submitted.submission)?;
        report.stages.readback_ms += ms_since(t);
        Ok(frame)
    }
}

/// Motion, build and trace on the device (see the module's text).
pub struct DeviceStages<'a> {
    backend: &'a GpuBackend,
    builder: &'a GpuBuilder,
    job: &'a RenderJob,
    balls: usize,
    animator: GpuAnimator,
    tree: DeviceTree,
    sets: [FrameBuffers; 2],
    next_set: usize,
    /// The balls stay on the device: the host's scene carries the camera, lights and material.
    template: Scene,
    /// The last frame's build time (unpipelined; pipelined, the build is not timed apart).
    build_ms: f64,
}

impl<'a> DeviceStages<'a> {
    /// The stages of `job`'s demo on `backend`, after the budget and the builder's limits are
    /// checked against the demo's ball count.
    pub fn new(backend: &'a GpuBackend, job: &'a RenderJob, demo: Demo) -> Result<Self> {
        let ctx = &backend.ctx;
        let mut swirl = demo.swirl();
        if let Some(color) = job.look.ball_color {
            // What `RenderJob::paint_balls` does to balls the host holds.
            for ball in &mut swirl {
                ball.color = color;
            }
        }
        let balls = swirl.len();
        job.build
            .check_budget_with(balls, job.settings.image_bytes())?;
        let builder = backend.builder()?;
        builder.check(ctx, balls, job.build.max_leaf_size)?;
        Ok(DeviceStages {
            backend,
            builder,
            job,
            balls,
            animator: GpuAnimator::new(ctx, &swirl)?,
            tree: DeviceTree::new(ctx, balls),
            sets: [FrameBuffers::new(ctx), FrameBuffers::new(ctx)],
            next_set: 0,
            template: job.template_scene(&[])?,
            build_ms: 0.0,
        })
    }
}

impl FrameStages for DeviceStages<'_> {
    type Prepared = ();
    type InFlight = Submitted;

    fn overlaps(&self) -> bool {
        self.job.pipeline
    }

    fn device_resident(&self) -> bool {
        true
    }

    fn prepare(&mut self, _k: usize, _report: &mut JobReport) -> Result<FrameInput<()>> {
        Ok(FrameInput::Ready(()))
    }

    /// Records frame k (motion, build, trace) in one submission; unpipelined, each stage is
    /// submitted and timed alone.
    fn submit(
        &mut self,
        k: usize,
        _: (),
        _next: Option<usize>,
        _sink: &dyn FrameSink,
        report: &mut JobReport,
    ) -> Result<Submitted> {
        let (ctx, job) = (&self.backend.ctx, self.job);
        let pipelined = job.pipeline;
        let stages = &mut report.stages;
        let new_encoder = || ctx.device.create_command_encoder(&Default::default());
        // Unpipelined: submits what `encoder` holds, waits, and starts a new one.
        let flush = |encoder: &mut wgpu::CommandEncoder| -> Result<()> {
            let finished = std::mem::replace(encoder, new_encoder()).finish();
            ctx.wait(ctx.queue.submit([finished]))
        };
        let scene = job.frame_scene(&self.template, k, BallSet::default())?;
        let mut encoder = new_encoder();
        let t = Instant::now();
        self.animator.encode(ctx, &mut encoder, job.frames[k].time);
        if !pipelined {
            flush(&mut encoder)?;
            stages.animate_ms += ms_since(t);
        }
        let t = Instant::now();
        let input = Some(self.animator.balls_buffer());
        let max_leaf = job.build.max_leaf_size;
        self.builder.encode(
            ctx,
            &mut encoder,
            &mut self.tree,
            input,
            self.balls,
            max_leaf,
        )?;
        if !pipelined {
            flush(&mut encoder)?;
            self.build_ms = ms_since(t);
            stages.build_ms += self.build_ms;
        }
        let set = self.next_set;
        self.next_set = 1 - set;
        let buffers = &mut self.sets[set];
        let t = Instant::now();
        buffers.upload_device_tree(ctx, &scene, &self.tree, &job.settings)?;
        stages.upload_ms += ms_since(t);
        let t = Instant::now();
        buffers.encode(ctx, &mut encoder, 0..buffers.band_count());
        let submission = ctx.queue.submit([encoder.finish()]);
        if !pipelined {
            ctx.wait(submission.clone())?;
        }
        // Pipelined, this is the submitting alone (a software driver may run the work here).
        stages.trace_ms += ms_since(t);
        Ok(Submitted { set, submission })
    }

    fn finish(&mut self, submitted: Submitted, report: &mut JobReport) -> Result<Frame> {
        let set = &self.sets[submitted.set];
        let t = Instant::now();
        let frame = set.read(&self.backend.ctx, submitted.submission)?;
        // Pipelined, the wait for the device (motion, build and trace) is in the read.
        let waited = ms_since(t);
        if self.job.pipeline {
            report.stages.trace_ms += waited;
        } else {
            report.stages.readback_ms += waited;
        }
        let state = set.last_tree_state();
        report.last_bvh = Some(device_build_stats(self.balls, state, self.build_ms));
        Ok(frame)
    }
}
