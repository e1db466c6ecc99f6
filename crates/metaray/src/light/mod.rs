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

/// The most radiance (and point-light intensity, and colour component) a scene may give: a
/// path's sums over samples and bounces stay far inside f32 (an environment of 3e38 gave inf
/// and black pixels).
pub const MAX_RADIANCE: f32 = 1e20;

/// Rec. 709 luminance: what a light sample's or a map texel's share is drawn by.
pub(crate) fn luminance(c: glam::Vec3) -> f32 {
    c.dot(glam::Vec3::new(0.2126, 0.7152, 0.0722))
}
