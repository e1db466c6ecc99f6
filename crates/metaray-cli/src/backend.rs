//! `--backend cpu|gpu|auto`: which renderer runs, and the CPU fallback of `auto`.

use crate::{bad_input, Failure};
use metaray::render::{Backend, CpuBackend};
use metaray_gpu::{AdapterChoice, GpuBackend};

/// What `--backend` asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// The CPU (rayon).
    Cpu,
    /// Any GPU adapter, software ones included; failing without one.
    Gpu,
    /// A hardware GPU when there is one, else the CPU; GPU failures fall back to the CPU.
    Auto,
}

impl BackendChoice {
    pub fn parse(name: &str) -> Result<BackendChoice, Failure> {
        match name {
            "cpu" => Ok(BackendChoice::Cpu),
            "gpu" => Ok(BackendChoice::Gpu),
            "auto" => Ok(BackendChoice::Auto),
            _ => Err(bad_input(format!(
                "--backend {name}: unknown backend (expected cpu, gpu or auto)"
            ))),
        }
    }
}

/// The renderer in use.
pub enum ChosenBackend {
    Cpu(CpuBackend),
    Gpu(Box<GpuBackend>),
}

impl ChosenBackend {
    pub fn as_backend(&self) -> &dyn Backend {
        match self {
            ChosenBackend::Cpu(b) => b,
            ChosenBackend::Gpu(b) => b.as_ref(),
        }
    }
}

/// Opens the backend `choice` names; says on stderr which adapter (or CPU) runs, and why `auto`
/// fell back.
pub fn open(choice: BackendChoice, quiet: bool) -> Result<ChosenBackend, Failure> {
    let chosen = match choice {
        BackendChoice::Cpu => ChosenBackend::Cpu(CpuBackend),
        BackendChoice::Gpu => ChosenBackend::Gpu(Box::new(GpuBackend::new(AdapterChoice::Any)?)),
        BackendChoice::Auto => match GpuBackend::new(AdapterChoice::Hardware) {
            Ok(gpu) => ChosenBackend::Gpu(Box::new(gpu)),
            Err(e) => {
                if !quiet {
                    eprintln!("backend auto: {e}; using the CPU");
                }
                ChosenBackend::Cpu(CpuBackend)
            }
        },
    };
    if !quiet {
        eprintln!("backend: {}", chosen.as_backend().name());
    }
    Ok(chosen)
}

/// True for errors after which `auto` renders on the CPU instead: the device failed or the
/// scene exceeds its limits.
pub fn is_device_failure(e: &metaray::Error) -> bool {
    matches!(
        e,
        metaray::Error::Device { .. } | metaray::Error::DeviceLimit { .. }
    )
}

/// Renders one frame on the chosen backend; under `auto`, a device failure is told to
/// `on_fallback` and the CPU renders the frame instead.
pub fn render_frame(
    choice: BackendChoice,
    chosen: &ChosenBackend,
    scene: &metaray::scene::Scene,
    bvh: &metaray::bvh::Bvh,
    settings: &metaray::render::RenderSettings,
    progress: &(dyn Fn(u32) + Sync),
    on_fallback: &dyn Fn(&metaray::Error),
) -> Result<metaray::render::Frame, Failure> {
    match chosen
        .as_backend()
        .render_frame(scene, bvh, settings, progress)
    {
        Err(e) if choice == BackendChoice::Auto && is_device_failure(&e) => {
            on_fallback(&e);
            Ok(CpuBackend.render_frame(scene, bvh, settings, progress)?)
        }
        result => Ok(result?),
    }
}
