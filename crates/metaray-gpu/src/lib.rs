//! The GPU backend of metaray: the BVH the CPU builds every frame, uploaded unchanged and traced
//! in WGSL through wgpu (Vulkan, Metal, DX12; Mesa's llvmpipe in tests).
//!
//! The shaders in `shaders/` mirror the CPU tracer function for function (`closest_hit`,
//! `any_hit`, `sweep_hit`, `refine_root`, `radiance`, `pixel_sample`, …), so the CPU code is their
//! specification and the parity tests compare the two. As in Gourmel et al. 2009, the demos'
//! motion is computed on the GPU and read back for the build, and the CPU builds frame N+1 while
//! the GPU traces frame N: the GPU's stages of the one frame loop ([`pipeline`]).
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
pub mod integrators;
pub mod layout;
pub mod morton;
pub mod pipeline;
pub mod sort;

pub use animate::GpuAnimator;
pub use context::{AdapterChoice, GpuContext};
pub use frame::FrameBuffers;
pub use pipeline::{DeviceStages, HostBuildStages};

use metaray::backend::{ms_since, run_frames_with, FrameSink, JobReport};
use metaray::backend::{Backend, CpuFallback};
use metaray::bvh::{BuildParams, BuildStats, Bvh};
use metaray::frame::{Frame, RenderSettings};
use metaray::job::{RenderJob, Source};
use metaray::render::CpuBackend;
use metaray::scene::Scene;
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

    /// What the WGSL tracer cannot render yet is refused as a device failure, so that
    /// `--backend auto` traces it on the CPU: an integrator without a twin, an environment map
    /// under a twin that does not shade one ([`integrators::DeviceIntegrator`]), the ao and
    /// albedo buffers. A frame to denoise is refused as the CPU refuses it (an integrator
    /// without guides, OIDN missing), before anything is uploaded.
    fn check_integrator(&self, scene: &Scene, settings: &RenderSettings) -> Result<()> {
        use metaray::frame::Aov;
        let map = matches!(scene.background, metaray::scene::Background::Map(_));
        let twin = integrators::device_integrator(scene.integrator);
        let unsupported = if twin.is_none() {
            format!("the {} integrator runs", scene.integrator.name())
        } else if map && twin.is_some_and(|(_, twin)| !twin.environment_map) {
            format!(
                "environment maps under the {} integrator are shaded",
                scene.integrator.name()
            )
        } else if matches!(settings.aov, Some(Aov::Ao | Aov::Albedo)) {
            "the ao and albedo buffers are rendered".to_string()
        } else {
            if settings.denoise {
                metaray::render::check_denoisable(scene, settings)?;
            }
            return Ok(());
        };
        Err(metaray::Error::Device {
            reason: format!(
                "{}: {unsupported} on the CPU only for now; use --backend cpu or auto",
                self.ctx.adapter_description()
            ),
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
        self.check_integrator(scene, settings)?;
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
        // Ellipsoids and moving balls build on the CPU (the device builds still spheres).
        if !self.device_build
            || scene.balls.is_empty()
            || !scene.shapes.is_empty()
            || !scene.motion.is_empty()
        {
            let bvh = self.build_bvh(scene, params)?;
            let frame = self.render_frame_until(scene, &bvh, settings, progress, cancel)?;
            return Ok((frame, bvh.stats));
        }
        settings.validate()?;
        scene.validate()?;
        self.check_integrator(scene, settings)?;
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
        // The device's build has still spheres only; ellipsoids and moving balls build on the
        // CPU.
        if !self.device_build || !scene.shapes.is_empty() || !scene.motion.is_empty() {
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

    /// A demo animation (more than one frame, no EXR layers) runs the loop with the GPU's own
    /// stages ([`pipeline`]); the rest with the serial ones, traced here.
    fn render_frames(&self, job: &RenderJob, sink: &mut dyn FrameSink) -> Result<JobReport> {
        match job.source {
            // (A blurred animation's balls move over each shutter: the CPU builds its trees.)
            Source::Demo(demo)
                if job.frames.len() > 1
                    && !job.exr_layers
                    && job.shutter.is_none()
                    && integrators::device_integrator(job.look.integrator)
                        .is_some_and(|(_, twin)| twin.device_stages) =>
            {
                if self.device_build {
                    run_frames_with(job, sink, || DeviceStages::new(self, job, demo))
                } else {
                    run_frames_with(job, sink, || HostBuildStages::new(self, job, demo))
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
