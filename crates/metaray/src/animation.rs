//! Animations: per-stage timings and the CPU backend's frame loop (the GPU backend pipelines the
//! same stages; see the `metaray-gpu` crate).

use crate::bvh::BuildParams;
use crate::error::Result;
use crate::render::{Backend, Frame, RenderSettings};
use crate::scene::{animate_swirl, Demo, Scene};
use std::time::Instant;

/// Milliseconds spent per stage, summed over frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Computing the balls' positions.
    pub animate_ms: f64,
    /// Building the BVH on the CPU.
    pub build_ms: f64,
    /// Copying the arrays to the device (0 on the CPU).
    pub upload_ms: f64,
    /// Tracing (for a pipelined GPU run: the time the CPU spent submitting and waiting for the
    /// GPU, beyond what overlapped with its own work).
    pub trace_ms: f64,
    /// Copying the image back (0 on the CPU).
    pub readback_ms: f64,
    /// Handing frames to the output (encoding and writing files).
    pub output_ms: f64,
}

/// What an animation run did.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimationReport {
    /// Frames rendered.
    pub frames: u32,
    /// Wall-clock time of the whole run.
    pub wall_ms: f64,
    /// Per-stage sums.
    pub stages: StageTimes,
    /// Rays traced over all frames.
    pub rays: u64,
    /// Whether the stages overlapped (GPU pipeline).
    pub pipelined: bool,
}

impl AnimationReport {
    /// Frames per second over the whole run.
    pub fn fps(&self) -> f64 {
        self.frames as f64 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// Million rays per second over the whole run.
    pub fn mrays_per_s(&self) -> f64 {
        self.rays as f64 / 1e6 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// One line: fps and per-frame milliseconds of each stage.
    pub fn summary(&self) -> String {
        let n = self.frames.max(1) as f64;
        let s = &self.stages;
        format!(
            "{} frames in {:.2} s: {:.2} fps, {:.1} Mrays/s; per frame: animate {:.2} ms, build {:.2} ms, \
             upload {:.2} ms, trace {:.2} ms{}, readback {:.2} ms, output {:.2} ms ({})",
            self.frames,
            self.wall_ms / 1e3,
            self.fps(),
            self.mrays_per_s(),
            s.animate_ms / n,
            s.build_ms / n,
            s.upload_ms / n,
            s.trace_ms / n,
            if self.pipelined { " (waited)" } else { "" },
            s.readback_ms / n,
            s.output_ms / n,
            if self.pipelined {
                "pipelined: the CPU builds frame N+1 while the GPU traces frame N"
            } else {
                "stages one after another"
            }
        )
    }
}

/// An animation of a demo: which frames, at what rate, rendered how.
///
/// Every frame is [`AnimationJob::template`] around the demo's balls at the frame's time, so
/// that what the flags and the scene file resolved (kernel, threshold, material, lights, ground,
/// background, camera) holds for every frame exactly as for a single frame.
#[derive(Clone, Debug)]
pub struct AnimationJob {
    /// The demo whose motion is rendered.
    pub demo: Demo,
    /// The scene of every frame; its balls are replaced by the frame's (keep it empty: it is
    /// cloned per frame).
    pub template: Scene,
    /// A color given to every ball (a scene file's material color); `None` keeps the demo's.
    pub ball_color: Option<[f32; 3]>,
    /// Frame numbers; frame n shows time n / fps.
    pub frames: Vec<u32>,
    /// Frames per second of the animation's clock.
    pub fps: f32,
    /// Image settings.
    pub settings: RenderSettings,
    /// BVH build preset.
    pub build: BuildParams,
    /// Per frame (parallel to `frames`), a camera replacing the demo's (keyframed scene files).
    pub cameras: Option<Vec<crate::camera::Camera>>,
    /// Also render each frame's depth and normal passes ([`crate::render::with_exr_layers`]),
    /// for OpenEXR output (the GPU's pipelined loop hands such a job to the serial one).
    pub exr_layers: bool,
}

impl AnimationJob {
    /// The demo's own animation (its scene, camera, lights and ground) of `frames`.
    pub fn of_demo(
        demo: Demo,
        frames: Vec<u32>,
        fps: f32,
        settings: RenderSettings,
        build: BuildParams,
    ) -> AnimationJob {
        let aspect = settings.width as f32 / settings.height as f32;
        AnimationJob {
            demo,
            template: demo.scene_with_balls(Vec::new(), aspect),
            ball_color: None,
            frames,
            fps,
            settings,
            build,
            cameras: None,
            exr_layers: false,
        }
    }

    /// The scene of the `k`-th frame around its balls: the template, with the job's camera of
    /// that frame.
    pub fn scene(&self, k: usize, mut balls: Vec<crate::model::Ball>) -> Scene {
        if let Some(color) = self.ball_color {
            for ball in &mut balls {
                ball.color = color;
            }
        }
        let mut scene = self.template.clone();
        scene.balls = balls;
        if let Some(camera) = self.cameras.as_ref().and_then(|c| c.get(k)) {
            scene.camera = *camera;
        }
        scene
    }

    /// Seconds of animation time at frame `frame`.
    pub fn time(&self, frame: u32) -> f32 {
        frame as f32 / self.fps
    }
}

/// Renders an animation on a CPU-side backend, frame after frame: animate (the closed form on
/// the CPU), build, trace, and hand each frame to `sink` with its number.
pub fn render_animation(
    backend: &dyn Backend,
    job: &AnimationJob,
    sink: &mut dyn FnMut(u32, Frame) -> Result<()>,
) -> Result<AnimationReport> {
    let start = Instant::now();
    let swirl = job.demo.swirl();
    let mut stages = StageTimes::default();
    let mut rays = 0;
    for (k, &number) in job.frames.iter().enumerate() {
        let t = Instant::now();
        let balls = animate_swirl(&swirl, job.time(number));
        stages.animate_ms += ms_since(t);
        let t = Instant::now();
        let scene = job.scene(k, balls);
        let bvh = scene.build_bvh(&job.build)?;
        stages.build_ms += ms_since(t);
        let t = Instant::now();
        let mut frame = backend.render_frame(&scene, &bvh, &job.settings, &|_| {})?;
        if job.exr_layers {
            frame = crate::render::with_exr_layers(frame, &job.settings, |settings| {
                backend.render_frame(&scene, &bvh, settings, &|_| {})
            })?;
        }
        stages.trace_ms += ms_since(t);
        rays += frame.rays;
        let t = Instant::now();
        sink(number, frame)?;
        stages.output_ms += ms_since(t);
    }
    Ok(AnimationReport {
        frames: job.frames.len() as u32,
        wall_ms: ms_since(start),
        stages,
        rays,
        pipelined: false,
    })
}

/// Milliseconds since `t`.
pub fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
