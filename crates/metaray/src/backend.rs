//! The one frame loop and what it talks to: the [`Backend`] trait (one frame, or a whole job),
//! [`FrameSink`] (where frames go), and [`JobReport`] (what a run did). The CLI, the Python
//! package and the viewer run jobs through here; none has a loop of its own.
//!
//! ```text
//!  Backend::render_frames(&job, &mut sink)   default: run_frames = run_frames_with(SerialStages)
//!  run_frames_with: for each frame the sink lacks:
//!      stages.prepare(k) → sink.starting → stages.submit(k, next) → stages.finish → sink.frame
//!  SerialStages: balls_of → frame_scene → check_budget | build_and_render (+ EXR layers)
//!  GPU backend: its own FrameStages for demo animations (frame N+1 submitted before frame N
//!               is read back; motion and build on the device, or the build on the CPU)
//!  CpuFallback: the rest of the job on the CPU after a device failure
//! ```

use crate::bvh::{BuildStats, Bvh};
use crate::error::{Error, Result};
use crate::frame::{Aov, Frame, RenderSettings};
use crate::job::{OnError, RenderJob};
use crate::render::{check_cancel, CpuBackend};
use crate::scene::Scene;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// A renderer of frames; the CLI only talks to this trait, so backends are chosen at run time.
pub trait Backend {
    /// Human-readable name (for the CPU: thread count; for a GPU: adapter and API).
    fn name(&self) -> String;
    /// Renders one frame. `progress` is called with the number of rows completed so far.
    fn render_frame(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
    ) -> Result<Frame> {
        self.render_frame_until(scene, bvh, settings, progress, &AtomicBool::new(false))
    }

    /// Builds the BVH of `scene`: on the CPU unless the backend builds on its device.
    fn build_bvh(&self, scene: &Scene, params: &crate::bvh::BuildParams) -> Result<Bvh> {
        scene.build_bvh(params)
    }

    /// Renders one frame, stopping soon after `cancel` is set with [`crate::Error::Cancelled`]
    /// (the CPU checks it per row, a GPU per band). What a backend implements.
    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame>;

    /// Builds `scene`'s BVH ([`Backend::build_bvh`]) and renders it: what the job's loop does
    /// for a frame. A backend that builds on its device overrides it to keep the tree there.
    fn build_and_render(
        &self,
        scene: &Scene,
        params: &crate::bvh::BuildParams,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<(Frame, crate::bvh::BuildStats)> {
        let bvh = self.build_bvh(scene, params)?;
        let frame = self.render_frame_until(scene, &bvh, settings, progress, cancel)?;
        Ok((frame, bvh.stats))
    }

    /// Renders every frame of `job` into `sink`, in order. The default is the serial loop
    /// ([`run_frames`]); a GPU backend pipelines demo animations.
    fn render_frames(&self, job: &RenderJob, sink: &mut dyn FrameSink) -> Result<JobReport> {
        run_frames(self, job, sink)
    }
}

/// A backend that hands a frame, or the rest of a job, to the CPU when it fails on the device
/// (`--backend auto`); `notice` is told why.
pub struct CpuFallback<B> {
    /// The backend tried first.
    pub primary: B,
    /// Told of each device failure before the CPU takes over.
    pub notice: Box<dyn Fn(&crate::Error) + Send + Sync>,
}

impl<B> CpuFallback<B> {
    /// `tried` as it is, unless the device failed: then `notice` is told and the CPU's answer
    /// (`on_cpu`) taken.
    fn or_on_cpu<T>(&self, tried: Result<T>, on_cpu: impl FnOnce() -> Result<T>) -> Result<T> {
        match tried {
            Err(e) if e.is_device_failure() => {
                (self.notice)(&e);
                on_cpu()
            }
            result => result,
        }
    }
}

impl<B: Backend> Backend for CpuFallback<B> {
    fn name(&self) -> String {
        self.primary.name()
    }

    fn build_bvh(&self, scene: &Scene, params: &crate::bvh::BuildParams) -> Result<Bvh> {
        self.or_on_cpu(self.primary.build_bvh(scene, params), || {
            scene.build_bvh(params)
        })
    }

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        let tried = self
            .primary
            .render_frame_until(scene, bvh, settings, progress, cancel);
        self.or_on_cpu(tried, || {
            CpuBackend.render_frame_until(scene, bvh, settings, progress, cancel)
        })
    }

    fn build_and_render(
        &self,
        scene: &Scene,
        params: &crate::bvh::BuildParams,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<(Frame, crate::bvh::BuildStats)> {
        let tried = self
            .primary
            .build_and_render(scene, params, settings, progress, cancel);
        self.or_on_cpu(tried, || {
            CpuBackend.build_and_render(scene, params, settings, progress, cancel)
        })
    }

    fn render_frames(&self, job: &RenderJob, sink: &mut dyn FrameSink) -> Result<JobReport> {
        let mut tracked = TrackingSink {
            inner: sink,
            delivered: Vec::new(),
        };
        let tried = self.primary.render_frames(job, &mut tracked);
        self.or_on_cpu(tried, || {
            let delivered = tracked.delivered;
            let rest = job.with_frames(|f| !delivered.contains(&f.number));
            let mut report = CpuBackend.render_frames(&rest, tracked.inner)?;
            let mut rendered = delivered;
            rendered.append(&mut report.rendered);
            report.rendered = rendered;
            Ok(report)
        })
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        crate::render::render_on_cpu(scene, bvh, settings, progress, cancel)
    }
}

/// Passes frames on and remembers which.
struct TrackingSink<'a> {
    inner: &'a mut dyn FrameSink,
    delivered: Vec<u32>,
}

impl FrameSink for TrackingSink<'_> {
    fn exists(&self, number: u32) -> bool {
        self.inner.exists(number)
    }
    fn starting(&mut self, number: u32) {
        self.inner.starting(number)
    }
    fn rows_done(&self, rows: u32) {
        self.inner.rows_done(rows)
    }
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()> {
        self.delivered.push(number);
        self.inner.frame(number, frame)
    }
    fn skipped(&mut self, number: u32, error: &crate::Error) {
        self.inner.skipped(number, error)
    }
}

/// Where a job's frames go. `Sync`, so that a backend may report rows from its worker threads.
pub trait FrameSink: Sync {
    /// True when frame `number` is already done (an output on disk that `--skip-existing`
    /// keeps); the loop renders it not.
    fn exists(&self, _number: u32) -> bool {
        false
    }
    /// Frame `number` is built and about to be traced (its errors of input and budget are past).
    fn starting(&mut self, _number: u32) {}
    /// Rows of the current frame done so far.
    fn rows_done(&self, _rows: u32) {}
    /// Takes a rendered frame.
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()>;
    /// Told of an input frame that was skipped under [`OnError::Skip`].
    fn skipped(&mut self, _number: u32, _error: &Error) {}
}

/// A sink that hands each frame to a closure.
pub struct FnSink<F>(pub F);

impl<F: FnMut(u32, Frame) -> Result<()> + Sync> FrameSink for FnSink<F> {
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()> {
        (self.0)(number, frame)
    }
}

/// Milliseconds spent per stage, summed over frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Computing the demo's motion or reading the particle files.
    pub animate_ms: f64,
    /// Making the frame's balls from what was read: SPH volumes, anisotropic kernels, the
    /// motion over the shutter (0 when there is nothing to make).
    pub shape_ms: f64,
    /// Building the BVH on the CPU.
    pub build_ms: f64,
    /// Copying the arrays to the device (0 on the CPU).
    pub upload_ms: f64,
    /// Tracing (for a pipelined GPU run: the time the CPU spent submitting and waiting for the
    /// GPU, beyond what overlapped with its own work).
    pub trace_ms: f64,
    /// Copying the image back (0 on the CPU).
    pub readback_ms: f64,
    /// Denoising (0 when frames are not denoised; not in `trace_ms`).
    pub denoise_ms: f64,
    /// Handing frames to the sink (encoding and writing files).
    pub output_ms: f64,
}

/// What a job's run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JobReport {
    /// Frames rendered and handed to the sink, in order.
    pub rendered: Vec<u32>,
    /// Frames the sink already had.
    pub existing: Vec<u32>,
    /// Input frames skipped under [`OnError::Skip`], with why.
    pub skipped: Vec<(u32, String)>,
    /// Wall-clock time of the whole run.
    pub wall_ms: f64,
    /// Per-stage sums.
    pub stages: StageTimes,
    /// Rays traced over all frames.
    pub rays: u64,
    /// What the CPU's tracer did over all frames ([`crate::frame::Frame::counts`]).
    pub counts: crate::counts::TraceCounts,
    /// Whether the stages overlapped (GPU pipeline).
    pub pipelined: bool,
    /// Whether motion, build and trace all ran on the device (nothing but the image came back).
    pub device_resident: bool,
    /// The last frame's BVH statistics.
    pub last_bvh: Option<BuildStats>,
    /// The last frame's trace time.
    pub last_trace_ms: f64,
}

impl JobReport {
    /// Frames per second over the whole run.
    pub fn fps(&self) -> f64 {
        self.rendered.len() as f64 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// Million rays per second over the whole run.
    pub fn mrays_per_s(&self) -> f64 {
        self.rays as f64 / 1e6 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// One line: fps and per-frame milliseconds of each stage.
    pub fn summary(&self) -> String {
        let n = self.rendered.len().max(1) as f64;
        let s = &self.stages;
        format!(
            "{} frames in {:.2} s: {:.2} fps, {:.1} Mrays/s; per frame: animate {:.2} ms, build {:.2} ms, \
             upload {:.2} ms, trace {:.2} ms{}, readback {:.2} ms, {}output {:.2} ms ({})",
            self.rendered.len(),
            self.wall_ms / 1e3,
            self.fps(),
            self.mrays_per_s(),
            s.animate_ms / n,
            s.build_ms / n,
            s.upload_ms / n,
            s.trace_ms / n,
            if self.pipelined { " (waited)" } else { "" },
            s.readback_ms / n,
            if s.denoise_ms > 0.0 {
                format!("denoise {:.2} ms, ", s.denoise_ms / n)
            } else {
                String::new()
            },
            s.output_ms / n,
            match (self.device_resident, self.pipelined) {
                (true, true) => {
                    "on the device: motion, build and trace of frame N+1 are submitted before frame N is read back"
                }
                (true, false) => "on the device, stages one after another",
                (false, true) => "pipelined: the CPU builds frame N+1 while the GPU traces frame N",
                (false, false) => "stages one after another",
            }
        )
    }
}

/// The stages of one frame as [`run_frames_with`] drives them. A backend implements them to
/// change how a frame is made, or to overlap frames; the loop (which frames, skips, the sink, the
/// report) stays the same. For each frame it renders, the loop calls
///
/// ```text
///  prepare(k) → sink.starting → submit(k, next) → finish (this frame's, or with `overlaps`
///  the frame before's, so that frame k+1 is submitted while frame k is read back) → sink.frame
/// ```
pub trait FrameStages {
    /// A frame ready to submit (on the CPU: its scene).
    type Prepared;
    /// A frame submitted and not yet finished (on the CPU: its image).
    type InFlight;

    /// Whether frame k+1 is submitted before frame k is finished.
    fn overlaps(&self) -> bool {
        false
    }

    /// Whether motion, build and trace all stay on the device (for the report).
    fn device_resident(&self) -> bool {
        false
    }

    /// Readies job frame `k`: its balls, scene and budget. [`FrameInput::Unreadable`] when its
    /// input cannot be read (the loop ends the job with it, or skips the frame under
    /// [`OnError::Skip`]); `Err` for what ends the job in any case.
    fn prepare(&mut self, k: usize, report: &mut JobReport) -> Result<FrameInput<Self::Prepared>>;

    /// Starts frame `k`. `next` is the frame the loop prepares after it, which a pipelined
    /// backend may start on now; `sink` takes the rows done.
    fn submit(
        &mut self,
        k: usize,
        prepared: Self::Prepared,
        next: Option<usize>,
        sink: &dyn FrameSink,
        report: &mut JobReport,
    ) -> Result<Self::InFlight>;

    /// Waits for a submitted frame and returns its image.
    fn finish(&mut self, in_flight: Self::InFlight, report: &mut JobReport) -> Result<Frame>;
}

/// What [`FrameStages::prepare`] made of a frame's input.
pub enum FrameInput<P> {
    /// Read and ready to submit.
    Ready(P),
    /// The frame's input could not be read.
    Unreadable(Error),
}

/// The frame loop, the one every front end and backend runs: `Backend::render_frames`
/// defaults to it with [`SerialStages`]; the GPU backend runs it with stages of its own.
pub fn run_frames<B: Backend + ?Sized>(
    backend: &B,
    job: &RenderJob,
    sink: &mut dyn FrameSink,
) -> Result<JobReport> {
    run_frames_with(job, sink, || Ok(SerialStages::new(backend, job)))
}

/// The frame loop over stages that `stages` makes, once it is known that some frame is to be
/// rendered (a job whose every frame exists starts nothing).
///
/// A frame the sink already has is not rendered. An unreadable input frame ends the job, or
/// with [`OnError::Skip`] is reported and passed. A cancelled job ends before the next frame.
pub fn run_frames_with<S: FrameStages>(
    job: &RenderJob,
    sink: &mut dyn FrameSink,
    stages: impl FnOnce() -> Result<S>,
) -> Result<JobReport> {
    let start = Instant::now();
    job.settings.validate()?;
    let mut report = JobReport::default();
    let mut todo = Vec::with_capacity(job.frames.len());
    for (k, frame) in job.frames.iter().enumerate() {
        if sink.exists(frame.number) {
            report.existing.push(frame.number);
        } else {
            todo.push(k);
        }
    }
    if todo.is_empty() {
        report.wall_ms = ms_since(start);
        return Ok(report);
    }
    let mut stages = stages()?;
    report.pipelined = stages.overlaps();
    report.device_resident = stages.device_resident();
    let mut in_flight: Option<(u32, S::InFlight)> = None;
    for (i, &k) in todo.iter().enumerate() {
        check_cancel(&job.cancel)?;
        let number = job.frames[k].number;
        let prepared = match stages.prepare(k, &mut report)? {
            FrameInput::Ready(prepared) => prepared,
            FrameInput::Unreadable(e) if job.on_error == OnError::Skip && e.is_bad_input() => {
                sink.skipped(number, &e);
                report.skipped.push((number, e.to_string()));
                continue;
            }
            FrameInput::Unreadable(e) => return Err(e),
        };
        sink.starting(number);
        let next = todo.get(i + 1).copied();
        let submitted = stages.submit(k, prepared, next, &*sink, &mut report)?;
        if stages.overlaps() {
            if let Some((previous, submitted)) = in_flight.replace((number, submitted)) {
                let frame = stages.finish(submitted, &mut report)?;
                deliver(sink, previous, frame, &mut report)?;
            }
        } else {
            let frame = stages.finish(submitted, &mut report)?;
            deliver(sink, number, frame, &mut report)?;
        }
    }
    if let Some((number, submitted)) = in_flight.take() {
        let frame = stages.finish(submitted, &mut report)?;
        deliver(sink, number, frame, &mut report)?;
    }
    report.wall_ms = ms_since(start);
    Ok(report)
}

/// Hands a finished frame to the sink and counts it.
fn deliver(
    sink: &mut dyn FrameSink,
    number: u32,
    frame: Frame,
    report: &mut JobReport,
) -> Result<()> {
    report.rays += frame.rays;
    report.counts += frame.counts;
    if let Some(noisy) = &frame.noisy {
        // (Timed inside the frame's render, which the trace stage's clock spans.)
        report.stages.denoise_ms += noisy.denoise_ms;
        report.stages.trace_ms = (report.stages.trace_ms - noisy.denoise_ms).max(0.0);
    }
    let t = Instant::now();
    sink.frame(number, frame)?;
    report.stages.output_ms += ms_since(t);
    report.rendered.push(number);
    Ok(())
}

/// The stages one after another, on any backend: balls, scene, [`Backend::build_and_render`]
/// (or the build, the trace and the EXR layers), nothing overlapped.
///
/// A sequence's template (camera, ground) is made from its template frame, else from the job's
/// first readable frame in order, frames the sink has included, so that a resumed sequence, or
/// any range of it rendered apart, does not jump.
pub struct SerialStages<'a, B: ?Sized> {
    backend: &'a B,
    job: &'a RenderJob,
    swirl: Vec<crate::scene::SwirlBall>,
    template: Option<Scene>,
    /// Whether the template frame was tried.
    template_frame_tried: bool,
    /// Job frames before this one were looked at for the template.
    template_scanned: usize,
    /// Job frames found unreadable (not read again for the template).
    unreadable: Vec<usize>,
}

impl<'a, B: Backend + ?Sized> SerialStages<'a, B> {
    /// The stages of `job` on `backend`.
    pub fn new(backend: &'a B, job: &'a RenderJob) -> SerialStages<'a, B> {
        SerialStages {
            backend,
            job,
            swirl: job.swirl(),
            template: None,
            template_frame_tried: false,
            template_scanned: 0,
            unreadable: Vec::new(),
        }
    }

    /// Looks for the template among the template frame and the job's frames before `k` (those
    /// the sink has, or that were skipped) that were not looked at yet.
    fn look_for_template(&mut self, k: usize) -> Result<()> {
        let job = self.job;
        if !self.template_frame_tried {
            self.template_frame_tried = true;
            if let Some(frame) = &job.template_from {
                if let Ok(balls) = job.balls_of(frame, &self.swirl) {
                    self.template = Some(job.template_scene(&balls.balls)?);
                }
            }
        }
        while self.template.is_none() && self.template_scanned < k {
            let j = self.template_scanned;
            self.template_scanned += 1;
            if self.unreadable.contains(&j) {
                continue;
            }
            if let Ok(balls) = job.balls_of(&job.frames[j], &self.swirl) {
                self.template = Some(job.template_scene(&balls.balls)?);
            }
        }
        self.template_scanned = self.template_scanned.max(k);
        Ok(())
    }
}

impl<B: Backend + ?Sized> FrameStages for SerialStages<'_, B> {
    type Prepared = Scene;
    type InFlight = Frame;

    fn prepare(&mut self, k: usize, report: &mut JobReport) -> Result<FrameInput<Scene>> {
        let job = self.job;
        if self.template.is_none() {
            self.look_for_template(k)?;
        }
        let t = Instant::now();
        let balls = match job.balls_of(&job.frames[k], &self.swirl) {
            Ok(balls) => balls,
            Err(e) => {
                self.unreadable.push(k);
                return Ok(FrameInput::Unreadable(e));
            }
        };
        report.stages.animate_ms += ms_since(t);
        let template = match &self.template {
            Some(template) => template,
            None => self.template.insert(job.template_scene(&balls.balls)?),
        };
        let t = Instant::now();
        let scene = job.frame_scene(template, k, balls)?;
        report.stages.shape_ms += ms_since(t);
        // Refused input gets its one line before the sink announces the frame.
        job.build
            .check_budget_with(scene.balls.len(), job.settings.image_bytes())?;
        Ok(FrameInput::Ready(scene))
    }

    fn submit(
        &mut self,
        _k: usize,
        scene: Scene,
        _next: Option<usize>,
        sink: &dyn FrameSink,
        report: &mut JobReport,
    ) -> Result<Frame> {
        let (job, backend) = (self.job, self.backend);
        let t = Instant::now();
        let rows = |rows: u32| sink.rows_done(rows);
        let (image, build) = if job.exr_layers {
            let bvh = backend.build_bvh(&scene, &job.build)?;
            let image =
                backend.render_frame_until(&scene, &bvh, &job.settings, &rows, &job.cancel)?;
            report.last_trace_ms = image.trace_ms;
            let image = crate::frame::with_exr_layers(image, &job.settings, |settings| {
                // (Occlusion and albedo are the CPU's: no device renders them yet.)
                if matches!(settings.aov, Some(Aov::Ao | Aov::Albedo)) {
                    return CpuBackend.render_frame_until(
                        &scene,
                        &bvh,
                        settings,
                        &|_| {},
                        &job.cancel,
                    );
                }
                backend.render_frame_until(&scene, &bvh, settings, &|_| {}, &job.cancel)
            })?;
            (image, bvh.stats)
        } else {
            let (image, build) =
                backend.build_and_render(&scene, &job.build, &job.settings, &rows, &job.cancel)?;
            report.last_trace_ms = image.trace_ms;
            (image, build)
        };
        let build_ms = build.total_ms();
        report.stages.build_ms += build_ms;
        report.stages.trace_ms += (ms_since(t) - build_ms).max(0.0);
        report.last_bvh = Some(build);
        Ok(image)
    }

    fn finish(&mut self, image: Frame, _report: &mut JobReport) -> Result<Frame> {
        Ok(image)
    }
}

/// Milliseconds since `t`.
pub fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
