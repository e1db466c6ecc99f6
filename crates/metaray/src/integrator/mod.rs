//! The integrators: how a pixel's radiance is estimated over the sweep. [`whitted`] is the
//! paper's look (point lights, hard shadows, mirrors, refraction); [`path`] path-traces with
//! next-event estimation and MIS; [`aov`] gives the buffers a compositor or a denoiser reads
//! (ambient occlusion, albedo). What they share is here: the frame's [`ShadeContext`], the
//! shading offset and the ground plane.

pub mod aov;
pub mod path;
pub mod whitted;

use crate::bvh::Bvh;
use crate::geometry::Ray;
use crate::scene::{Ground, Scene};

/// Offset of secondary ray origins from a surface, as a fraction of the scene's diagonal.
pub const EPSILON_FRACTION: f32 = 1e-4;

/// How far secondary rays start off a surface: [`EPSILON_FRACTION`] of the scene's size, where
/// the size is at least the camera's distance to its target, so that a scene of tiny or no
/// blobs (ground and sky only) still offsets by more than the rounding of its hit points.
pub fn shading_epsilon(scene: &Scene, bvh: &Bvh) -> f32 {
    let view_distance = (scene.camera.look_at - scene.camera.position).length();
    let scale = bvh.scene_scale().max(view_distance);
    if scale.is_finite() {
        scale * EPSILON_FRACTION
    } else {
        bvh.scene_scale() * EPSILON_FRACTION
    }
}

/// What one radiance evaluation needs, fixed for a frame.
pub struct ShadeContext<'a> {
    /// The scene (lights, material, ground, background).
    pub scene: &'a Scene,
    /// The frame's BVH.
    pub bvh: &'a Bvh,
    /// Mirror/refraction bounces after the primary hit.
    pub max_depth: u32,
    /// Offset that moves secondary ray origins off the surface, relative to the scene size.
    pub epsilon: f32,
    /// A secondary ray is traced only where its weight in the pixel (the product of the
    /// mirror, Fresnel and transparency factors above it) reaches this: POV-Ray's
    /// `adc_bailout`.
    pub min_ray_weight: f32,
}

impl<'a> ShadeContext<'a> {
    /// A context with an epsilon of [`EPSILON_FRACTION`] of the scene's size.
    pub fn new(scene: &'a Scene, bvh: &'a Bvh, max_depth: u32) -> ShadeContext<'a> {
        ShadeContext {
            scene,
            bvh,
            max_depth,
            epsilon: shading_epsilon(scene, bvh),
            min_ray_weight: scene.min_ray_weight,
        }
    }
}

/// Distance to the ground plane along `ray`, if it is met beyond `t_min`.
pub fn ground_hit(ground: &Ground, ray: &Ray, t_min: f32) -> Option<f32> {
    if ray.direction.y == 0.0 {
        return None;
    }
    let t = (ground.height - ray.origin.y) / ray.direction.y;
    (t > t_min && t.is_finite()).then_some(t)
}
