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
    /// The balls move over the shutter ([`crate::bvh::Motion`]): each sample takes a time.
    pub moving: bool,
    /// The camera's frames when the shutter opens and closes ([`Scene::camera_shutter`]);
    /// `None` when it holds still.
    pub shutter_frames: Option<[CameraFrame; 2]>,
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
            moving: bvh.motion.is_some() || scene.camera_shutter.is_some(),
            shutter_frames: scene
                .camera_shutter
                .map(|cameras| cameras.map(|camera| camera.frame(width, height))),
        }
    }

    /// The camera's frame at shutter time `time`: the frame's own in the shutter's centre or
    /// when the camera holds still.
    #[inline]
    pub fn frame_at(&self, time: f32) -> CameraFrame {
        match &self.shutter_frames {
            Some([open, close]) => open.lerp(close, time + 0.5),
            None => self.frame,
        }
    }

    /// The shutter time of sample `s` of pixel `(x, y)` ([`Ray::time`]): 0 in a still frame,
    /// else [`sample_time`].
    #[inline]
    pub fn time(&self, (x, y): (u32, u32), s: u32) -> f32 {
        if self.moving {
            sample_time(x, y, s, self.spp, self.seed)
        } else {
            0.0
        }
    }

    /// Sample `s` of pixel `(x, y)` on the stratified grid of [`pixel_sample`], through the
    /// pinhole.
    pub fn stratified(&self, (x, y): (u32, u32), s: u32) -> Ray {
        Self::stratified_through(&self.frame, (x, y), s, self.spp)
    }

    fn stratified_through(frame: &CameraFrame, (x, y): (u32, u32), s: u32, spp: u32) -> Ray {
        let (dx, dy) = pixel_sample(x, y, s, spp);
        frame.ray(x as f32 + dx, y as f32 + dy)
    }

    /// [`CameraRays::stratified`] at the sample's shutter time: through the camera there, and
    /// whether it starts inside the surface then (Whitted's camera rays).
    pub fn stratified_at_time(&self, bvh: &Bvh, pixel: (u32, u32), s: u32) -> (Ray, bool) {
        if !self.moving {
            return (self.stratified(pixel, s), self.inside);
        }
        let time = self.time(pixel, s);
        let frame = self.frame_at(time);
        let ray = Self::stratified_through(&frame, pixel, s, self.spp);
        self.timed(bvh, ray, &frame, time)
    }

    /// [`CameraRays::sampled`] at the sample's shutter time (the path integrator's camera
    /// rays): the ray, its sampler and whether it starts inside the surface.
    pub fn sampled_at_time(&self, bvh: &Bvh, pixel: (u32, u32), s: u32) -> (Ray, Sampler, bool) {
        if !self.moving {
            let (ray, sampler) = self.sampled(pixel, s);
            return (ray, sampler, self.inside);
        }
        let time = self.time(pixel, s);
        let frame = self.frame_at(time);
        let (ray, sampler) = self.sampled_through(&frame, pixel, s);
        let (ray, inside) = self.timed(bvh, ray, &frame, time);
        (ray, sampler, inside)
    }

    /// `ray` at `time`, and whether `frame`'s eye is inside the surface then.
    fn timed(&self, bvh: &Bvh, ray: Ray, frame: &CameraFrame, time: f32) -> (Ray, bool) {
        (
            ray.at_time(time),
            crate::trace::is_inside_at(bvh, frame.origin(), time),
        )
    }

    /// Sample `s` of pixel `(x, y)` under the random sampler: its jitter and its point on the
    /// lens, and the sampler drawn that far (the path integrator's and the ao and albedo
    /// buffers' rays).
    pub fn sampled(&self, pixel: (u32, u32), s: u32) -> (Ray, Sampler) {
        self.sampled_through(&self.frame, pixel, s)
    }

    fn sampled_through(&self, frame: &CameraFrame, (x, y): (u32, u32), s: u32) -> (Ray, Sampler) {
        let mut sampler = Sampler::new(x, y, s, self.seed);
        let (dx, dy) = sampler.next_2d();
        let (px, py) = (x as f32 + dx, y as f32 + dy);
        let ray = if self.aperture > 0.0 {
            let u = sampler.next_2d();
            frame.lens_ray(px, py, self.aperture, self.focus_distance, u)
        } else {
            frame.ray(px, py)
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

/// The shutter time of sample `index` of `spp` in pixel `(x, y)` under `seed`, in
/// `[-0.5, 0.5)`: the pixel's samples take one stratum of the shutter each, in an order drawn
/// per pixel ([`permuted`]: a time tied to the sample's place in the pixel would blur by a
/// fixed pattern that no number of samples removes), with a hashed jitter inside the stratum;
/// another seed gives other times, as a viewer's passes need.
pub fn sample_time(x: u32, y: u32, index: u32, spp: u32, seed: u32) -> f32 {
    let spp = spp.max(1);
    let key = hash3(x, y, seed ^ 0x5bd1_e995);
    let stratum = permuted(index % spp, spp, key);
    let jitter = (hash3(x ^ 0x68e3_1da4, y ^ seed, index) >> 8) as f32 / 16_777_216.0;
    (stratum as f32 + jitter) / spp as f32 - 0.5
}

/// Element `i` of a permutation of `0..n` chosen by `key`: Kensler's hashed permutation
/// ("Correlated Multi-Jittered Sampling", 2013), walking the cycle of a bijection on the next
/// power of two until it lands below `n` (fewer than two steps on average; the walk is bounded
/// by [`PERMUTE_MAX_WALK`] steps, as the WGSL twin's loop must be).
pub fn permuted(mut i: u32, n: u32, key: u32) -> u32 {
    let mut w = n.max(1) - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    for _ in 0..PERMUTE_MAX_WALK {
        i ^= key;
        i = i.wrapping_mul(0xe170_893d);
        i ^= key >> 16;
        i ^= (i & w) >> 4;
        i ^= key >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= key >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | key >> 27);
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if i < n.max(1) {
            break;
        }
    }
    (i.wrapping_add(key)) % n.max(1)
}

/// The most steps [`permuted`]'s cycle walk takes (each lands below n with probability above
/// one half, so the bound is never met in practice; past it the result is still below n).
pub const PERMUTE_MAX_WALK: u32 = 64;

/// Columns of the sample grid: the smallest c with c² ≥ spp (an integer search, not a float
/// square root, so that the GPU twin gets the same grid).
pub fn sample_columns(spp: u32) -> u32 {
    let mut columns = 1;
    while columns * columns < spp {
        columns += 1;
    }
    columns
}

/// A 32-bit integer hash of three values (a PCG output permutation over a combined seed).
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

    #[test]
    fn sample_times_take_every_stratum_of_the_shutter_once() {
        for spp in [1u32, 3, 16, 64, 100] {
            for (x, y, seed) in [(0, 0, 0), (5, 9, 1), (63, 2, 7)] {
                let mut strata = std::collections::HashSet::new();
                for s in 0..spp {
                    let t = sample_time(x, y, s, spp, seed);
                    assert!((-0.5..0.5).contains(&t), "{t}");
                    assert!(strata.insert(((t + 0.5) * spp as f32) as u32));
                }
            }
        }
        // Not the sample's order: the pixels' orders differ.
        let order = |x| {
            (0..16)
                .map(|s| permuted(s, 16, hash3(x, 0, 1)))
                .collect::<Vec<_>>()
        };
        assert_ne!(order(0), order(1));
    }
}
