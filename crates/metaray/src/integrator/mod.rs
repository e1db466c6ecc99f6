//! The integrators: how a pixel's radiance is estimated over the sweep. [`whitted`] is the
//! paper's look (point lights, hard shadows, mirrors, refraction); [`path`] path-traces with
//! next-event estimation and MIS; [`aov`] gives the buffers a compositor or a denoiser reads
//! (ambient occlusion, albedo). What they share is here: the registry ([`INTEGRATORS`]), the
//! interface each integrator implements ([`PixelEstimator`]), the frame's [`ShadeContext`] and
//! [`CameraRays`], the shading offset and the ground plane.
//!
//! A new integrator is a module here with a [`PixelEstimator`] and one [`IntegratorSpec`]
//! entry in [`INTEGRATORS`]; the settings table, the CLI, Python, the viewer and the backends
//! read what they need from that entry (on the GPU, its shader has a registration of its own,
//! `metaray_gpu::integrators`).

pub mod aov;
pub mod path;
pub mod whitted;

use crate::bvh::Bvh;
use crate::camera::CameraFrame;
use crate::geometry::Ray;
use crate::scene::{Ground, Integrator, Scene};
use glam::Vec3;
use path::Sampler;

/// Every integrator, the default ([`Integrator::default`]) first.
pub static INTEGRATORS: [IntegratorSpec; 2] = [whitted::INTEGRATOR, path::INTEGRATOR];

/// The names of the `integrator` setting, in the registry's order.
pub const NAMES: [&str; INTEGRATORS.len()] = [whitted::INTEGRATOR.name, path::INTEGRATOR.name];

/// How a pixel's radiance is estimated: each integrator's one interface on the CPU.
pub trait PixelEstimator: Sync {
    /// The radiance of camera sample `s` of pixel `(x, y)`; `rays` counts the rays traced.
    fn radiance(&self, ctx: &ShadeContext, camera: &CameraRays, pixel: (u32, u32), s: u32) -> Vec3;

    /// The same radiance, with the denoiser's guides of that sample
    /// ([`path::Guides`]); `None` from an integrator that makes none (its frames are not
    /// denoised).
    fn radiance_and_guides(
        &self,
        _ctx: &ShadeContext,
        _camera: &CameraRays,
        _pixel: (u32, u32),
        _s: u32,
    ) -> Option<(Vec3, path::Guides)> {
        None
    }
}

/// An integrator's registration: its name, its estimator, and what it renders, from which the
/// jobs refuse what does not apply and the front ends decide how to show it.
pub struct IntegratorSpec {
    /// Its name in the `integrator` setting.
    pub name: &'static str,
    /// Its samples are random, drawn from the integrator's seed: passes under other seeds are
    /// independent estimates of one image, so the viewer accumulates them.
    pub random_samples: bool,
    /// An environment map lights the scene (so the default lights come only without one).
    pub lit_by_environment: bool,
    /// It renders sphere lights.
    pub sphere_lights: bool,
    /// Its balls scatter by the material's type (diffuse, glass, plastic, metal), so a setting
    /// of some types only ([`crate::settings::Spec::materials`]) is refused under the others.
    pub material_types: bool,
    /// Its estimator makes the denoiser's guides ([`PixelEstimator::radiance_and_guides`]).
    pub guides: bool,
    /// The CPU's estimator.
    pub estimator: &'static dyn PixelEstimator,
}

impl IntegratorSpec {
    /// This integrator under `seed` (`path::INTEGRATOR.seeded(7)`).
    pub fn seeded(&self, seed: u32) -> Integrator {
        Integrator::named(self.name, seed).expect("every integrator is in INTEGRATORS")
    }
}

impl Integrator {
    /// The registered integrator of `name`, with the seed of its samples.
    pub fn named(name: &str, seed: u32) -> Option<Integrator> {
        let index = INTEGRATORS.iter().position(|spec| spec.name == name)?;
        Some(Integrator { index, seed })
    }

    /// Its registration.
    pub fn spec(self) -> &'static IntegratorSpec {
        &INTEGRATORS[self.index]
    }

    /// Its name in [`NAMES`].
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The same integrator under another seed.
    pub fn with_seed(self, seed: u32) -> Integrator {
        Integrator { seed, ..self }
    }
}

/// Where a frame's camera samples start: the frame's camera, lens and seed.
pub struct CameraRays {
    /// The pinhole camera over the frame's pixels.
    pub frame: CameraFrame,
    /// The lens's radius (0: a pinhole) and the distance in focus.
    pub aperture: f32,
    /// The distance to the plane in focus.
    pub focus_distance: f32,
    /// The camera sits inside the surface.
    pub inside: bool,
    /// Samples per pixel.
    pub spp: u32,
    /// The seed of random samples ([`Integrator::seed`]).
    pub seed: u32,
}

impl CameraRays {
    /// The camera rays of a `width` × `height` frame of `scene` at `spp` samples per pixel.
    pub fn new(scene: &Scene, bvh: &Bvh, width: u32, height: u32, spp: u32) -> CameraRays {
        let frame = scene.camera.frame(width, height);
        CameraRays {
            inside: crate::trace::is_inside(bvh, frame.origin()),
            frame,
            aperture: scene.lens.aperture,
            focus_distance: scene.focus_distance(),
            spp,
            seed: scene.integrator.seed,
        }
    }

    /// Sample `s` of pixel `(x, y)` on the stratified grid of [`pixel_sample`], through the
    /// pinhole.
    pub fn stratified(&self, (x, y): (u32, u32), s: u32) -> Ray {
        let (dx, dy) = pixel_sample(x, y, s, self.spp);
        self.frame.ray(x as f32 + dx, y as f32 + dy)
    }

    /// Sample `s` of pixel `(x, y)` under the random sampler: its jitter and its point on the
    /// lens, and the sampler drawn that far (the path integrator's and the ao and albedo
    /// buffers' rays).
    pub fn sampled(&self, (x, y): (u32, u32), s: u32) -> (Ray, Sampler) {
        let mut sampler = Sampler::new(x, y, s, self.seed);
        let (dx, dy) = sampler.next_2d();
        let (px, py) = (x as f32 + dx, y as f32 + dy);
        let ray = if self.aperture > 0.0 {
            let u = sampler.next_2d();
            self.frame
                .lens_ray(px, py, self.aperture, self.focus_distance, u)
        } else {
            self.frame.ray(px, py)
        };
        (ray, sampler)
    }
}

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
    /// weights of the bounces above it) reaches this: POV-Ray's `adc_bailout`.
    pub min_ray_weight: f32,
    /// The probability of each sphere light's being drawn for a light sample
    /// ([`crate::light::sphere::pick_probabilities`]).
    pub sphere_light_picks: Vec<f32>,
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
            sphere_light_picks: crate::light::sphere::pick_probabilities(&scene.sphere_lights),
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

/// Sub-pixel position of sample `index` of `spp` in pixel `(x, y)`: stratified on a grid with
/// a hashed jitter inside each cell, so that frames are reproducible. One sample is the center.
pub fn pixel_sample(x: u32, y: u32, index: u32, spp: u32) -> (f32, f32) {
    if spp == 1 {
        return (0.5, 0.5);
    }
    let columns = sample_columns(spp);
    let rows = spp.div_ceil(columns);
    let (cx, cy) = (index % columns, index / columns);
    let h = hash3(x, y, index);
    let jx = (h & 0xFFFF) as f32 / 65536.0;
    let jy = (h >> 16) as f32 / 65536.0;
    (
        (cx as f32 + jx) / columns as f32,
        (cy as f32 + jy) / rows as f32,
    )
}

/// A 32-bit integer hash of three values (a PCG output permutation over a combined seed).
/// Columns of the sample grid: the smallest c with c² ≥ spp (an integer search, not a float
/// square root, so that the GPU twin gets the same grid).
pub fn sample_columns(spp: u32) -> u32 {
    let mut columns = 1;
    while columns * columns < spp {
        columns += 1;
    }
    columns
}

fn hash3(x: u32, y: u32, z: u32) -> u32 {
    let mut v =
        x.wrapping_mul(0x8da6_b343) ^ y.wrapping_mul(0xd816_3841) ^ z.wrapping_mul(0xcb1a_b31f);
    v = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((v >> ((v >> 28) + 4)) ^ v).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_stratified_inside_the_pixel() {
        for spp in [1u32, 2, 4, 9, 16] {
            let mut cells = std::collections::HashSet::new();
            let columns = (spp as f32).sqrt().ceil() as u32;
            let rows = spp.div_ceil(columns);
            for s in 0..spp {
                let (dx, dy) = pixel_sample(3, 7, s, spp);
                assert!((0.0..1.0).contains(&dx) && (0.0..1.0).contains(&dy));
                assert!(cells.insert(((dx * columns as f32) as u32, (dy * rows as f32) as u32)));
            }
        }
        assert_eq!(pixel_sample(0, 0, 0, 1), (0.5, 0.5));
    }
}
