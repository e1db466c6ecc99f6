//! The GPU backend of metaray: the BVH the CPU builds every frame, uploaded unchanged and traced
//! in WGSL through wgpu (Vulkan, Metal, DX12; Mesa's llvmpipe in tests).
//!
//! The shaders in `shaders/` mirror the CPU tracer function for function (`closest_hit`,
//! `any_hit`, `sweep_hit`, `refine_root`, `radiance`, `pixel_sample`, …), so the CPU code is their
//! specification and the parity tests compare the two. As in Gourmel et al. 2009, the demos'
//! motion is computed on the GPU and read back for the build, and the CPU builds frame N+1 while
//! the GPU traces frame N (`Backend::render_frames` on a demo animation).
//!
//! ```no_run
//! use metaray::frame::RenderSettings;
//! use metaray::backend::Backend;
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
pub mod build;
pub mod context;
pub mod frame;
pub mod layout;
pub mod morton;
pub mod sort;

pub use animate::GpuAnimator;
pub use context::{AdapterChoice, GpuContext};
pub use frame::FrameBuffers;

use metaray::backend::{ms_since, FrameSink, JobReport, StageTimes};
use metaray::backend::{Backend, CpuFallback};
use metaray::bvh::{BuildParams, BuildStats, Bvh};
use metaray::frame::{Frame, RenderSettings};
use metaray::job::{RenderJob, Source};
use metaray::render::CpuBackend;
use metaray::scene::{Demo, Scene};
use metaray::Result;
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;
use std::time::Instant;

/// What a front end's `backend` setting asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// The CPU (rayon).
    Cpu,
    /// Any GPU adapter, software ones included; failing without one.
    Gpu,
    /// A hardware GPU when there is one, else the CPU; device failures fall back to the CPU.
    Auto,
}

impl BackendChoice {
    /// Names, for messages.
    pub const NAMES: [&'static str; 3] = ["cpu", "gpu", "auto"];

    /// The choice of a name.
    pub fn from_name(name: &str) -> Option<BackendChoice> {
        match name {
            "cpu" => Some(BackendChoice::Cpu),
            "gpu" => Some(BackendChoice::Gpu),
            "auto" => Some(BackendChoice::Auto),
            _ => None,
        }
    }
}

/// The backend a [`BackendChoice`] opened.
pub type OpenedBackend = Box<dyn Backend + Send + Sync>;

/// Opens the backend `choice` names, and under `auto` why it is the CPU (no hardware adapter).
/// Under `auto` a hardware GPU is wrapped in [`CpuFallback`], which tells `notice` of each
/// device failure before the CPU takes over.
pub fn open_backend(
    choice: BackendChoice,
    notice: Box<dyn Fn(&metaray::Error) + Send + Sync>,
) -> Result<(OpenedBackend, Option<metaray::Error>)> {
    open_backend_building(choice, BuildChoice::Cpu, notice)
}

/// Where each frame's BVH is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BuildChoice {
    /// On the CPU (rayon).
    Cpu,
    /// On the GPU backend's device; refused with the CPU backend.
    Gpu,
    /// On the device of a hardware GPU backend, else on the CPU.
    Auto,
}

impl BuildChoice {
    /// Names, for messages.
    pub const NAMES: [&'static str; 3] = ["cpu", "gpu", "auto"];

    /// The choice a name gives.
    pub fn from_name(name: &str) -> Option<BuildChoice> {
        match name {
            "cpu" => Some(BuildChoice::Cpu),
            "gpu" => Some(BuildChoice::Gpu),
            "auto" => Some(BuildChoice::Auto),
            _ => None,
        }
    }
}

/// [`open_backend`], with the BVH built where `build` says: `gpu` needs a GPU backend (else an
/// error of bad input), `auto` builds on the device of a hardware GPU.
pub fn open_backend_building(
    choice: BackendChoice,
    build: BuildChoice,
    notice: Box<dyn Fn(&metaray::Error) + Send + Sync>,
) -> Result<(OpenedBackend, Option<metaray::Error>)> {
    let on_device = |gpu: &GpuBackend| match build {
        BuildChoice::Cpu => false,
        BuildChoice::Gpu => true,
        BuildChoice::Auto => !gpu.context().is_software(),
    };
    let mut why_cpu = None;
    let backend: OpenedBackend = match choice {
        BackendChoice::Cpu if build == BuildChoice::Gpu => {
            return Err(metaray::Error::InvalidParameter {
                name: "build".into(),
                value: "gpu".into(),
                reason: "builds on the GPU backend's device: give --backend gpu (or auto on a machine with a GPU)".into(),
            })
        }
        BackendChoice::Cpu => Box::new(CpuBackend),
        BackendChoice::Gpu => {
            let gpu = GpuBackend::new(AdapterChoice::Any)?;
            let device = on_device(&gpu);
            Box::new(gpu.building_on_device(device))
        }
        BackendChoice::Auto => match GpuBackend::new(AdapterChoice::Hardware) {
            Ok(gpu) => Box::new(CpuFallback {
                primary: {
                    let device = on_device(&gpu);
                    gpu.building_on_device(device)
                },
                notice,
            }),
            Err(e) if build == BuildChoice::Gpu => {
                return Err(metaray::Error::InvalidParameter {
                    name: "build".into(),
                    value: "gpu".into(),
                    reason: format!("needs a GPU, and {e}"),
                })
            }
            Err(e) => {
                why_cpu = Some(e);
                Box::new(CpuBackend)
            }
        },
    };
    Ok((backend, why_cpu))
}

/// A [`Backend`] that traces on a GPU.
pub struct GpuBackend {
    ctx: GpuContext,
    buffers: Mutex<FrameBuffers>,
    /// Build every frame's BVH on the device ([`build::GpuBuilder`]) instead of the CPU.
    device_build: bool,
    builder: std::sync::OnceLock<std::result::Result<build::GpuBuilder, String>>,
    /// The device build's buffers, kept from frame to frame.
    tree: Mutex<Option<build::DeviceTree>>,
}

impl GpuBackend {
    /// Opens a device (see [`AdapterChoice`]).
    pub fn new(choice: AdapterChoice) -> Result<GpuBackend> {
        let ctx = GpuContext::new(choice)?;
        let buffers = Mutex::new(FrameBuffers::new(&ctx));
        Ok(GpuBackend {
            ctx,
            buffers,
            device_build: false,
            builder: std::sync::OnceLock::new(),
            tree: Mutex::new(None),
        })
    }

    /// This backend, building its BVHs on the device when `on`.
    pub fn building_on_device(mut self, on: bool) -> GpuBackend {
        self.device_build = on;
        self
    }

    /// The device.
    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The device build's pipelines, compiled on first use.
    fn builder(&self) -> Result<&build::GpuBuilder> {
        let builder = self
            .builder
            .get_or_init(|| build::GpuBuilder::new(&self.ctx).map_err(|e| e.to_string()));
        builder.as_ref().map_err(|reason| metaray::Error::Device {
            reason: reason.clone(),
        })
    }

    /// Traces an uploaded frame: one submission per band, so that progress moves and no
    /// dispatch runs for long.
    fn trace_uploaded(
        &self,
        buffers: &FrameBuffers,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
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
                metaray::render::check_cancel(cancel)?;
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
        let frame = buffers.read(&self.ctx, last)?;
        progress(settings.height);
        Ok(frame)
    }

    /// The tree state the last frame was traced with: for a tree built on the device, what the
    /// device derived there (`frame_state`); for one the CPU built, what the host uploaded.
    pub fn last_tree_state(&self) -> layout::TreeState {
        self.buffers
            .lock()
            .map(|b| b.last_tree_state())
            .unwrap_or_else(|p| p.into_inner().last_tree_state())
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

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        settings.validate()?;
        scene.validate()?;
        let start = Instant::now();
        let mut buffers = self.buffers.lock().unwrap_or_else(|p| p.into_inner());
        buffers.upload(&self.ctx, scene, bvh, settings)?;
        let mut frame = self.trace_uploaded(&buffers, settings, progress, cancel)?;
        frame.trace_ms = ms_since(start);
        Ok(frame)
    }

    /// With the BVH built on the device, the tree stays there: the balls go up, the build and
    /// the trace run on the device's buffers, and only the image (and the tree's depth and node
    /// count) comes back. The leaves and SAH cost in the returned stats are not measured: that
    /// would need the tree on the host.
    fn build_and_render(
        &self,
        scene: &Scene,
        params: &BuildParams,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<(Frame, BuildStats)> {
        if !self.device_build || scene.balls.is_empty() {
            let bvh = self.build_bvh(scene, params)?;
            let frame = self.render_frame_until(scene, &bvh, settings, progress, cancel)?;
            return Ok((frame, bvh.stats));
        }
        settings.validate()?;
        scene.validate()?;
        let n = scene.balls.len();
        params.check_budget_with(n, settings.image_bytes())?;
        let builder = self.builder()?;
        let ctx = &self.ctx;
        let mut buffers = self.buffers.lock().unwrap_or_else(|p| p.into_inner());
        let mut tree = self.tree.lock().unwrap_or_else(|p| p.into_inner());
        let tree = tree.get_or_insert_with(|| build::DeviceTree::new(ctx, n));
        let start = Instant::now();
        tree.write_balls(ctx, &scene.balls);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        builder.encode(ctx, &mut encoder, tree, None, n, params.max_leaf_size)?;
        ctx.wait(ctx.queue.submit([encoder.finish()]))?;
        let build_ms = ms_since(start);
        let start = Instant::now();
        buffers.upload_device_tree(ctx, scene, tree, settings)?;
        let mut frame = self.trace_uploaded(&buffers, settings, progress, cancel)?;
        frame.trace_ms = ms_since(start);
        let stats = device_build_stats(n, buffers.last_tree_state(), build_ms);
        Ok((frame, stats))
    }

    fn build_bvh(&self, scene: &Scene, params: &BuildParams) -> Result<Bvh> {
        if !self.device_build {
            return scene.build_bvh(params);
        }
        params.check_budget(scene.balls.len())?;
        self.builder()?.build(
            &self.ctx,
            scene.balls.clone(),
            scene.kernel,
            scene.threshold,
            params.max_leaf_size,
        )
    }

    /// A demo animation (more than one frame, no EXR layers) runs the pipelined animator; the
    /// rest the serial loop, traced here.
    fn render_frames(&self, job: &RenderJob, sink: &mut dyn FrameSink) -> Result<JobReport> {
        match job.source {
            Source::Demo(demo) if job.frames.len() > 1 && !job.exr_layers => {
                if self.device_build {
                    render_demo_animation_on_device(self, job, demo, sink)
                } else {
                    render_demo_animation(self, job, demo, sink)
                }
            }
            _ => metaray::backend::run_frames(self, job, sink),
        }
    }
}

/// What is known of a tree that stayed on the device: its size and depth from the tree state
/// read back with the frame (the leaves and the SAH cost would need the whole tree).
fn device_build_stats(balls: usize, state: layout::TreeState, build_ms: f64) -> BuildStats {
    let nodes = state.node_count as usize;
    BuildStats {
        balls,
        nodes,
        depth: state.depth as usize,
        bytes: nodes * size_of::<metaray::bvh::BvhNode>()
            + balls * (4 + size_of::<metaray::model::Ball>()),
        build_ms,
        on_device: true,
        ..BuildStats::default()
    }
}

/// Renders a demo animation on the GPU: motion on the GPU, build on the CPU, trace on the GPU.
/// With `job.pipeline`, the CPU builds frame N+1 while the GPU traces frame N (uploads go to the
/// other of two buffer sets) and frame N−1 is read back and handed to `sink` meanwhile; without,
/// the stages run one after another, for comparison. Frames the sink has are left out.
fn render_demo_animation(
    backend: &GpuBackend,
    job: &RenderJob,
    demo: Demo,
    sink: &mut dyn FrameSink,
) -> Result<JobReport> {
    let ctx = &backend.ctx;
    let start = Instant::now();
    let pipelined = job.pipeline;
    let settings = &job.settings;
    let (mut report, todo) = start_animation(job, sink, false)?;
    let Some(&first) = todo.first() else {
        return Ok(report);
    };
    let animator = GpuAnimator::new(ctx, &demo.swirl())?;
    let mut sets = [FrameBuffers::new(ctx), FrameBuffers::new(ctx)];
    let template = job.template_scene(&[])?;
    let stages = std::cell::RefCell::new(StageTimes::default());
    let time_of = |k: usize| job.frames[k].time;

    let animate = |k: usize, submission: wgpu::SubmissionIndex| -> Result<Scene> {
        let t = Instant::now();
        let balls = animator.read(ctx, submission)?;
        stages.borrow_mut().animate_ms += ms_since(t);
        Ok(job.frame_scene(&template, k, balls))
    };
    let build = |scene: &Scene| -> Result<Bvh> {
        let t = Instant::now();
        let bvh = backend.build_bvh(scene, &job.build)?;
        stages.borrow_mut().build_ms += ms_since(t);
        Ok(bvh)
    };
    let mut scene = animate(first, animator.submit(ctx, time_of(first)))?;
    let mut bvh = build(&scene)?;
    let finish =
        |sink: &mut dyn FrameSink, set: &FrameBuffers, k: usize, submission| -> Result<u64> {
            let t = Instant::now();
            let frame = set.read(ctx, submission)?;
            stages.borrow_mut().readback_ms += ms_since(t);
            let rays = frame.rays;
            let t = Instant::now();
            sink.frame(job.frames[k].number, frame)?;
            stages.borrow_mut().output_ms += ms_since(t);
            Ok(rays)
        };

    let mut in_flight: Option<(usize, usize, wgpu::SubmissionIndex)> = None;
    for (i, &k) in todo.iter().enumerate() {
        metaray::render::check_cancel(&job.cancel)?;
        // Frame k is built (its input and budget errors are past) and about to be traced.
        sink.starting(job.frames[k].number);
        let set = i % 2;
        let t = Instant::now();
        sets[set].upload(ctx, &scene, &bvh, settings)?;
        stages.borrow_mut().upload_ms += ms_since(t);
        report.last_bvh = Some(bvh.stats.clone());
        let next = todo.get(i + 1).copied();
        if pipelined {
            // The next frame's motion goes first so that the CPU can build it while this frame
            // traces (the queue runs submissions in order).
            let t = Instant::now();
            let next_motion = next.map(|n| animator.submit(ctx, time_of(n)));
            let trace = sets[set].submit(ctx);
            // Submitting is asynchronous on hardware; a software driver may run the work here.
            stages.borrow_mut().trace_ms += ms_since(t);
            if let Some((previous_set, previous_k, submission)) = in_flight.take() {
                report.rays += finish(sink, &sets[previous_set], previous_k, submission)?;
                report.rendered.push(job.frames[previous_k].number);
            }
            if let (Some(n), Some(motion)) = (next, next_motion) {
                scene = animate(n, motion)?;
                bvh = build(&scene)?;
            }
            in_flight = Some((set, k, trace));
        } else {
            let t = Instant::now();
            let trace = sets[set].submit(ctx);
            ctx.wait(trace.clone())?;
            stages.borrow_mut().trace_ms += ms_since(t);
            report.rays += finish(sink, &sets[set], k, trace)?;
            report.rendered.push(job.frames[k].number);
            if let Some(n) = next {
                scene = animate(n, animator.submit(ctx, time_of(n)))?;
                bvh = build(&scene)?;
            }
        }
    }
    if let Some((set, k, submission)) = in_flight.take() {
        let t = Instant::now();
        ctx.wait(submission.clone())?;
        stages.borrow_mut().trace_ms += ms_since(t);
        report.rays += finish(sink, &sets[set], k, submission)?;
        report.rendered.push(job.frames[k].number);
    }
    report.stages = stages.into_inner();
    report.wall_ms = ms_since(start);
    Ok(report)
}

/// What both animation loops start from: the settings checked, the report begun, and the indices
/// of the job's frames that the sink lacks (the others are in `report.existing`).
fn start_animation(
    job: &RenderJob,
    sink: &dyn FrameSink,
    device_resident: bool,
) -> Result<(JobReport, Vec<usize>)> {
    job.settings.validate()?;
    let mut report = JobReport {
        pipelined: job.pipeline,
        device_resident,
        ..JobReport::default()
    };
    let mut todo = Vec::with_capacity(job.frames.len());
    for (k, frame) in job.frames.iter().enumerate() {
        if sink.exists(frame.number) {
            report.existing.push(frame.number);
        } else {
            todo.push(k);
        }
    }
    Ok((report, todo))
}

/// Renders a demo animation with every stage on the device: each frame's motion, build and
/// trace run on resident buffers, and only the image (with the status words and the tree's
/// depth) comes back. With `job.pipeline` a frame is one submission, and frame N+1 is submitted
/// before frame N is read back and handed to `sink` (two output sets; the queue runs the
/// submissions in order, so they share the motion and build buffers). Without, each stage is
/// submitted and waited for alone, so that the report times each one.
fn render_demo_animation_on_device(
    backend: &GpuBackend,
    job: &RenderJob,
    demo: Demo,
    sink: &mut dyn FrameSink,
) -> Result<JobReport> {
    let ctx = &backend.ctx;
    let start = Instant::now();
    let pipelined = job.pipeline;
    let settings = &job.settings;
    let (mut report, todo) = start_animation(job, sink, true)?;
    if todo.is_empty() {
        return Ok(report);
    }
    let mut swirl = demo.swirl();
    if let Some(color) = job.look.ball_color {
        // What `RenderJob::frame_scene` does to balls the host holds.
        for ball in &mut swirl {
            ball.color = color;
        }
    }
    let balls = swirl.len();
    job.build
        .check_budget_with(balls, job.settings.image_bytes())?;
    let builder = backend.builder()?;
    builder.check(ctx, balls, job.build.max_leaf_size)?;
    let animator = GpuAnimator::new(ctx, &swirl)?;
    let mut tree = build::DeviceTree::new(ctx, balls);
    let mut sets = [FrameBuffers::new(ctx), FrameBuffers::new(ctx)];
    // The balls stay on the device: the host's scene carries the camera, lights and material.
    let template = job.template_scene(&[])?;
    let mut stages = StageTimes::default();
    let build_ms = std::cell::Cell::new(0.0);
    let new_encoder = || ctx.device.create_command_encoder(&Default::default());

    // Records (and, unpipelined, submits and times stage by stage) frame k into `set`.
    let submit = |k: usize,
                  set: &mut FrameBuffers,
                  tree: &mut build::DeviceTree,
                  stages: &mut StageTimes|
     -> Result<wgpu::SubmissionIndex> {
        let scene = job.frame_scene(&template, k, Vec::new());
        let mut encoder = new_encoder();
        let t = Instant::now();
        animator.encode(ctx, &mut encoder, job.frames[k].time);
        if !pipelined {
            ctx.wait(
                ctx.queue
                    .submit([std::mem::replace(&mut encoder, new_encoder()).finish()]),
            )?;
            stages.animate_ms += ms_since(t);
        }
        let t = Instant::now();
        let input = Some(animator.balls_buffer());
        builder.encode(
            ctx,
            &mut encoder,
            tree,
            input,
            balls,
            job.build.max_leaf_size,
        )?;
        if !pipelined {
            ctx.wait(
                ctx.queue
                    .submit([std::mem::replace(&mut encoder, new_encoder()).finish()]),
            )?;
            build_ms.set(ms_since(t));
            stages.build_ms += build_ms.get();
        }
        let t = Instant::now();
        set.upload_device_tree(ctx, &scene, tree, settings)?;
        stages.upload_ms += ms_since(t);
        let t = Instant::now();
        set.encode(ctx, &mut encoder, 0..set.band_count());
        let submission = ctx.queue.submit([encoder.finish()]);
        if !pipelined {
            ctx.wait(submission.clone())?;
        }
        // Pipelined, this is the submitting alone (a software driver may run the work here).
        stages.trace_ms += ms_since(t);
        Ok(submission)
    };
    let finish = |set: &FrameBuffers,
                  k: usize,
                  submission: wgpu::SubmissionIndex,
                  sink: &mut dyn FrameSink,
                  report: &mut JobReport,
                  stages: &mut StageTimes|
     -> Result<()> {
        let t = Instant::now();
        let frame = set.read(ctx, submission)?;
        // Pipelined, the wait for the device (motion, build and trace) is in the read.
        let waited = ms_since(t);
        if pipelined {
            stages.trace_ms += waited;
        } else {
            stages.readback_ms += waited;
        }
        report.rays += frame.rays;
        report.last_bvh = Some(device_build_stats(
            balls,
            set.last_tree_state(),
            build_ms.get(),
        ));
        let t = Instant::now();
        sink.frame(job.frames[k].number, frame)?;
        stages.output_ms += ms_since(t);
        report.rendered.push(job.frames[k].number);
        Ok(())
    };

    let mut in_flight: Option<(usize, usize, wgpu::SubmissionIndex)> = None;
    for (i, &k) in todo.iter().enumerate() {
        metaray::render::check_cancel(&job.cancel)?;
        let slot = i % 2;
        sink.starting(job.frames[k].number);
        let submission = submit(k, &mut sets[slot], &mut tree, &mut stages)?;
        if let Some((previous, previous_k, previous_submission)) = in_flight.take() {
            let set = &sets[previous];
            finish(
                set,
                previous_k,
                previous_submission,
                sink,
                &mut report,
                &mut stages,
            )?;
        }
        if pipelined {
            in_flight = Some((slot, k, submission));
        } else {
            finish(&sets[slot], k, submission, sink, &mut report, &mut stages)?;
        }
    }
    if let Some((slot, k, submission)) = in_flight.take() {
        finish(&sets[slot], k, submission, sink, &mut report, &mut stages)?;
    }
    report.stages = stages;
    report.wall_ms = ms_since(start);
    Ok(report)
}
