//! The device's integrators: for each one of the CPU's registry
//! ([`metaray::integrator::INTEGRATORS`]) that has a WGSL twin, the shader and entry point that
//! trace its pixels, and what the twin cannot render yet. A new integrator's GPU side is its
//! shader and one entry here.

use metaray::scene::Integrator;

/// An integrator's WGSL twin.
pub struct DeviceIntegrator {
    /// The CPU integrator's name ([`metaray::integrator::IntegratorSpec::name`]).
    pub name: &'static str,
    /// The shader source the entry point is in.
    pub shader: &'static str,
    /// The entry point that traces a band of pixels.
    pub entry_point: &'static str,
    /// It shades an environment map (else such a scene is refused as a device failure, which
    /// `--backend auto` renders on the CPU).
    pub environment_map: bool,
    /// The demo animation's device stages (motion and build on the GPU) run it.
    pub device_stages: bool,
    /// Its entry point also writes the geometric buffers (`--aov mask|depth|normal`).
    pub geometric_buffers: bool,
}

/// Every integrator the device traces, in any order.
pub static DEVICE_INTEGRATORS: [DeviceIntegrator; 2] = [
    DeviceIntegrator {
        name: metaray::integrator::whitted::INTEGRATOR.name,
        shader: crate::context::TRACE_SHADER,
        entry_point: "render_pixels",
        environment_map: false,
        device_stages: true,
        geometric_buffers: true,
    },
    DeviceIntegrator {
        name: metaray::integrator::path::INTEGRATOR.name,
        shader: crate::context::PATH_SHADER,
        entry_point: "path_pixels",
        environment_map: true,
        device_stages: false,
        geometric_buffers: false,
    },
];

/// The device twin of `integrator`, with its index in [`DEVICE_INTEGRATORS`], if it has one.
pub fn device_integrator(integrator: Integrator) -> Option<(usize, &'static DeviceIntegrator)> {
    DEVICE_INTEGRATORS
        .iter()
        .enumerate()
        .find(|(_, twin)| twin.name == integrator.name())
}

/// The index in [`DEVICE_INTEGRATORS`] of the twin that traces a frame of `integrator` under
/// `aov`: the integrator's own for the shaded image, the one writing the geometric buffers for
/// those.
pub(crate) fn pixel_pipeline(integrator: Integrator, aov: Option<metaray::frame::Aov>) -> usize {
    let found = if aov.is_some() {
        DEVICE_INTEGRATORS
            .iter()
            .position(|twin| twin.geometric_buffers)
    } else {
        device_integrator(integrator).map(|(index, _)| index)
    };
    found.expect("refused by check_integrator before the upload")
}
