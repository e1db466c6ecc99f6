//! The lights: point lights (both integrators), sphere lights and environment maps (the path
//! integrator's, which samples them: [`sphere`], [`environment`]). Twins in metaray-gpu's
//! shaders/light.wgsl and shaders/environment.wgsl.

pub mod environment;
pub mod sphere;

use glam::Vec3;

/// A point light with hard shadows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLight {
    /// Position in world space.
    pub position: Vec3,
    /// Linear RGB intensity (not attenuated with distance, as in classic Whitted scenes).
    pub intensity: Vec3,
}

/// A sphere that emits `radiance` from its surface, outwards (the path integrator's area light:
/// soft shadows, and camera rays see it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereLight {
    /// Centre in world space.
    pub center: Vec3,
    /// Radius (> 0).
    pub radius: f32,
    /// Linear RGB radiance leaving its surface.
    pub radiance: Vec3,
}
