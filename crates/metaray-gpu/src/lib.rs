//! The GPU backend of metaray: the BVH the CPU builds every frame, uploaded unchanged and traced
//! in WGSL through wgpu (Vulkan, Metal, DX12; Mesa's llvmpipe in tests).
//!
//! The shaders in `shaders/` mirror the CPU tracer function for function (`closest_hit`,
//! `any_hit`, `intersect_leaf`, `radiance`, `pixel_sample`, …), so the CPU code is their
//! specification and the parity tests compare the two. As in Gourmel et al. 2009, the demos'
//! motion is computed on the GPU and read back for the build, and the CPU builds frame N+1 while
//! the GPU traces frame N ([`render_animation`]).
//!
//! ```no_run
//! use metaray::render::{Backend, RenderSettings};
//! use metaray::scene::Demo;
//! use metaray_gpu::{AdapterChoice, GpuBackend};
//!
//! let backend = GpuBackend::new(AdapterChoice::Any)?;
//! let scene = Demo::Paper1k.scene(0.0, 4.0 / 3.0);
//! let bvh = scene.build_bvh(&metaray::bvh::BuildParams::fast())?;
//! let frame = backend.render_frame(&scene, &bvh, &RenderSettings::new(640, 480), &|_| {})?;
//! # Ok::<(), metaray::Error>(())
//! ```

#![warn(missing_docs)]

pub mod animate;
pub mod context;
pub mod frame;
pub mod layout;

pub use animate::GpuAnimator;
pub use context::{AdapterChoice, GpuContext};
pub use frame::FrameBuffers;

use metaray::animation::{ms_since, AnimationJob, AnimationReport, StageTimes};
use metaray::bvh::Bvh;
use metaray::render::{Backend, Frame, RenderSettings};
use metaray::scene::Scene;
use metaray::trace::is_inside;
use metaray::Result;
use std::sync::Mutex;
use std::time::Instant;

/// A [`Backend`] that traces on a GPU.
pub struct GpuBackend {
    ctx: GpuContext,
    buffers: Mutex<FrameBuffers>,
}

impl GpuBackend {
    /// Opens a device (see [`AdapterChoice`]).
    pub fn new(choice: AdapterChoice) -> Result<GpuBackend> {
        let ctx = GpuContext::new(choice)?;
        let buffers = Mutex::new(FrameBuffers::new(&ctx));
        Ok(GpuBackend { ctx, buffers })
    }

    /// The device.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The most loop iterations one shader invocation ran in the last frame.
    pub fn max_loop_iterations(&self) -> u32 {
        self.buffers
            .lock()
            .map(|b| b.max_loop_iterations())
            .unwrap_or(0)
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu: {}", self.ctx.adapter_description())
    }

    fn render_frame(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
    ) -> Result<Frame> {
        settings.validate()?;
        scene.validate()?;
        let start = Instant::now();
        let camera_inside = is_inside(bvh, scene.camera.position);
        let mut buffers = self.buffers.lock().unwrap_or_else(|p| p.into_inner());
        buffers.upload(&self.ctx, scene, bvh, settings, camera_inside)?;
        // One submission per band, so that progress moves and no dispatch runs for long.
        let bands = buffers.band_count();
        let mut last = None;
        for band in 0..bands {
            let mut encoder =
                self.ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("metaray frame band"),
                    });
            buffers.encode(&self.ctx, &mut encoder, band..band + 1);
            let submission = self.ctx.queue.submit([encoder.finish()]);
            if band + 1 < bands {
                self.ctx.wait(submission)?;
                progress(((band + 1) as u64 * settings.height as u64 / bands as u64) as u32);
            } else {
                last = Some(submission);
            }
        }
        let Some(last) = last else {
            return Err(metaray::Error::Device {
                reason: "a frame without rows".into(),
            });
        };
        let mut frame = buffers.read(&self.ctx, last)?;
        progress(settings.height);
        frame.trace_ms = ms_since(start);
        Ok(frame)
    }
}

/// Renders an animation of a demo on the GPU: motion on the GPU, build on the CPU, trace on the
/// GPU. With `pipelined`, the CPU builds frame N+1 while the GPU traces frame N (uploads go to
/// the other of two buffer sets) and frame N−1 is read back and handed to `sink` meanwhile;
/// without, the stages run one after another, for comparison.
pub fn render_animation(
    backend: &GpuBackend,
    job: &AnimationJob,
    pipelined: bool,
    sink: &mut dyn FnMut(u32, Frame) -> Result<()>,
) -> Result<AnimationReport> {
    if job.exr_layers {
        // Each frame takes two more passes on the same scene and BVH: the serial frame loop,
        // traced on this GPU.
        return metaray::animation::render_animation(backend, job, sink);
    }
    let ctx = &backend.ctx;
    let start = Instant::now();
    let settings = &job.settings;
    settings.validate()?;
    let animator = GpuAnimator::new(ctx, &job.demo.swirl())?;
    let mut sets = [FrameBuffers::new(ctx), FrameBuffers::new(ctx)];
    let mut stages = StageTimes::default();
    let mut rays = 0;
    let Some(&first) = job.frames.first() else {
        return Ok(AnimationReport {
            frames: 0,
            wall_ms: 0.0,
            stages,
            rays,
            pipelined,
        });
    };

    let animate =
        |stages: &mut StageTimes, k: usize, submission: wgpu::SubmissionIndex| -> Result<Scene> {
            let t = Instant::now();
            let balls = animator.read(ctx, submission)?;
            stages.animate_ms += ms_since(t);
            Ok(job.scene(k, balls))
        };
    let build = |stages: &mut StageTimes, scene: &Scene| -> Result<Bvh> {
        let t = Instant::now();
        let bvh = scene.build_bvh(&job.build)?;
        stages.build_ms += ms_since(t);
        Ok(bvh)
    };
    let mut finish =
        |stages: &mut StageTimes, set: &FrameBuffers, number: u32, submission| -> Result<u64> {
            let t = Instant::now();
            let frame = set.read(ctx, submission)?;
            stages.readback_ms += ms_since(t);
            let rays = frame.rays;
            let t = Instant::now();
            sink(number, frame)?;
            stages.output_ms += ms_since(t);
            Ok(rays)
        };

    let mut scene = animate(&mut stages, 0, animator.submit(ctx, job.time(first)))?;
    let mut bvh = build(&mut stages, &scene)?;
    let mut in_flight: Option<(usize, u32, wgpu::SubmissionIndex)> = None;
    for (k, &number) in job.frames.iter().enumerate() {
        let set = k % 2;
        let t = Instant::now();
        let camera_inside = is_inside(&bvh, scene.camera.position);
        sets[set].upload(ctx, &scene, &bvh, settings, camera_inside)?;
        stages.upload_ms += ms_since(t);
        let next = job.frames.get(k + 1).copied();
        if pipelined {
            // The next frame's motion goes first so that the CPU can build it while this frame
            // traces (the queue runs submissions in order).
            let t = Instant::now();
            let next_motion = next.map(|n| animator.submit(ctx, job.time(n)));
            let trace = sets[set].submit(ctx);
            // Submitting is asynchronous on hardware; a software driver may run the work here.
            stages.trace_ms += ms_since(t);
            if let Some((previous_set, previous_number, submission)) = in_flight.take() {
                rays += finish(
                    &mut stages,
                    &sets[previous_set],
                    previous_number,
                    submission,
                )?;
            }
            if let Some(motion) = next_motion {
                scene = animate(&mut stages, k + 1, motion)?;
                bvh = build(&mut stages, &scene)?;
            }
            in_flight = Some((set, number, trace));
        } else {
            let t = Instant::now();
            let trace = sets[set].submit(ctx);
            ctx.wait(trace.clone())?;
            stages.trace_ms += ms_since(t);
            rays += finish(&mut stages, &sets[set], number, trace)?;
            if let Some(n) = next {
                scene = animate(&mut stages, k + 1, animator.submit(ctx, job.time(n)))?;
                bvh = build(&mut stages, &scene)?;
            }
        }
    }
    if let Some((set, number, submission)) = in_flight.take() {
        let t = Instant::now();
        ctx.wait(submission.clone())?;
        stages.trace_ms += ms_since(t);
        rays += finish(&mut stages, &sets[set], number, submission)?;
    }
    Ok(AnimationReport {
        frames: job.frames.len() as u32,
        wall_ms: ms_since(start),
        stages,
        rays,
        pipelined,
    })
}
