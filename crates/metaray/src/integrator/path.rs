//! Path tracing (`--integrator path`): unidirectional, from the camera. Each vertex that is not
//! a perfect mirror or refraction adds next-event estimation from every light: point lights
//! (radiant intensity, 1/d² falloff), sphere lights (their cone of directions, sampled
//! uniformly) and an environment map (sampled by luminance); then it continues along a
//! direction drawn from its BSDF ([`crate::shading::bsdf`]). A BSDF sample that finds a sphere light or
//! the map is weighted against that light's own sample by the power heuristic (multiple
//! importance sampling), so that neither a small bright light nor a sharp lobe is noisy.
//! A constant or sky-gradient environment is found by BSDF samples alone: it varies too slowly
//! for light samples to help. After [`ROULETTE_AFTER`] bounces Russian roulette ends paths in
//! proportion to their throughput, without bias. `max_depth` counts bounces: a camera ray
//! whose hit is lit directly is one.
//!
//! The balls scatter by their material (diffuse, plastic, metal or glass; the last absorbs
//! along its inside, Beer–Lambert); the ground is diffuse with its checker colours, and a
//! mirror in the proportion of its `mirror` when a scene gives one. Shadow rays stop at glass:
//! lights light nothing through it directly (no caustics from small lights, as in any
//! unidirectional path tracer; light through glass from large lights arrives by BSDF samples).
//!
//! Samples are Owen-scrambled Sobol points (`sobol_burley`), seeded per pixel from the pixel and
//! the scene's `seed`: an image depends on the seed alone, not on the thread count or the order
//! of rows. The Whitted tracer's shading ([`super::whitted`]) is the default and the paper's look.

use super::{ground_hit, CameraRays, IntegratorSpec, PixelEstimator, ShadeContext};
use crate::geometry::Ray;
use crate::light::sphere::{
    nearest_sphere_light, pick_sphere_light, sample_sphere_light, sphere_entry, sphere_light_pdf,
};
use crate::scene::{Background, MaterialKind};
use crate::shading::bsdf::Bsdf;
use crate::trace::{any_hit, closest_hit, surface_sample_at};
use glam::Vec3;
/// Bounces after which Russian roulette may end a path.
pub const ROULETTE_AFTER: u32 = 3;

/// The least probability with which roulette keeps a path (bounds the weight of a survivor).
pub const ROULETTE_FLOOR: f32 = 0.05;

/// The Sobol dimensions a sample draws, one after another: two for the pixel, then per bounce
/// those of its lights, its lobe, its direction and roulette. They come four at a time
/// (`sobol_burley::sample_4d`, one SIMD evaluation for four dimensions).
pub struct Sampler {
    index: u32,
    seed: u32,
    /// The next set of four dimensions to draw.
    next_set: u32,
    /// The current set's numbers, and how many of them are used.
    buffer: [f32; 4],
    used: usize,
}

/// Sets of four dimensions in one `sobol_burley` sequence; past them a sample goes on in
/// another, seeded apart (`sobol_burley`'s own way to more dimensions).
const SOBOL_SETS: u32 = sobol_burley::NUM_DIMENSION_SETS_4D;

/// Samples per `sobol_burley` sequence; sample indices past it go on in another seed.
const SOBOL_SAMPLES: u32 = 1 << 16;

impl Sampler {
    /// Sample `index` of pixel `(x, y)` under the scene's `seed`.
    pub fn new(x: u32, y: u32, index: u32, seed: u32) -> Sampler {
        let pixel_seed = mix(mix(mix(seed) ^ x) ^ y.rotate_left(16)) ^ mix(index / SOBOL_SAMPLES);
        Sampler {
            index: index % SOBOL_SAMPLES,
            seed: pixel_seed,
            next_set: 0,
            buffer: [0.0; 4],
            used: 4,
        }
    }

    /// The next number in [0, 1).
    pub fn next_1d(&mut self) -> f32 {
        if self.used == 4 {
            let set = self.next_set;
            self.next_set += 1;
            let seed = self.seed ^ mix(set / SOBOL_SETS);
            self.buffer = sobol_burley::sample_4d(self.index, set % SOBOL_SETS, seed);
            self.used = 0;
        }
        self.used += 1;
        self.buffer[self.used - 1]
    }

    /// The next two numbers.
    pub fn next_2d(&mut self) -> (f32, f32) {
        (self.next_1d(), self.next_1d())
    }
}

/// A 32-bit mixing function (a bijection: distinct seeds stay distinct).
fn mix(mut v: u32) -> u32 {
    v ^= v >> 16;
    v = v.wrapping_mul(0x21f0_aaad);
    v ^= v >> 15;
    v = v.wrapping_mul(0xd35a_2d97);
    v ^ (v >> 15)
}

/// What a ray of the path meets first.
pub(super) enum PathHit {
    /// The metaballs' surface at this distance.
    Blob(f32),
    /// The ground at this distance.
    Ground(f32),
    /// A sphere light's surface at this distance.
    Light(f32, usize),
}

/// The nearest blob, ground or sphere light along `ray`. Unlike Whitted's, a ray inside the
/// blobs meets the ground too (water on a floor that cuts its supports).
pub(super) fn path_hit(ctx: &ShadeContext, ray: &Ray, starts_inside: bool) -> Option<PathHit> {
    let scene = ctx.scene;
    let ground = scene.ground.as_ref().and_then(|g| ground_hit(g, ray, 0.0));
    let light = nearest_sphere_light(&scene.sphere_lights, ray, f32::INFINITY);
    let t_max = ground
        .unwrap_or(f32::INFINITY)
        .min(light.map_or(f32::INFINITY, |(t, _)| t));
    if let Some(hit) = closest_hit(ctx.bvh, ray, 0.0, t_max, starts_inside) {
        return Some(PathHit::Blob(hit.t));
    }
    match (ground, light) {
        (Some(g), Some((l, k))) => Some(if l < g {
            PathHit::Light(l, k)
        } else {
            PathHit::Ground(g)
        }),
        (Some(g), None) => Some(PathHit::Ground(g)),
        (None, Some((l, k))) => Some(PathHit::Light(l, k)),
        (None, None) => None,
    }
}

/// The power heuristic's weight of a sample drawn with density `pdf` against another strategy
/// of density `other`.
fn power_heuristic(pdf: f32, other: f32) -> f32 {
    // A tiny or far sphere light's density passes 1e19, whose square overflows f32 (inf / inf
    // made NaN pixels): past POWER_HEURISTIC_RATIO_FROM, the same weight from the ratio.
    if pdf.max(other) >= POWER_HEURISTIC_RATIO_FROM {
        return if pdf >= other {
            let r = other / pdf;
            1.0 / (1.0 + r * r)
        } else {
            let r = pdf / other;
            r * r / (1.0 + r * r)
        };
    }
    let (a, b) = (pdf * pdf, other * other);
    if a + b > 0.0 {
        a / (a + b)
    } else {
        0.0
    }
}

/// The density from which the power heuristic (`power_heuristic`) weighs by the densities'
/// ratio: their squares stay below 1e36 under it. Shared with the WGSL twin.
pub const POWER_HEURISTIC_RATIO_FROM: f32 = 1e18;

/// What the path remembers of its last scattering, to weigh what a BSDF sample finds.
#[derive(Clone, Copy)]
struct LastBounce {
    /// Where it scattered.
    point: Vec3,
    /// The density of the direction drawn; `None` for camera rays and delta lobes, whose
    /// finds no light sample could have made.
    pdf: Option<f32>,
}

/// The registration of the path tracer: random samples through the lens, lit by the
/// environment and by sphere lights too.
pub const INTEGRATOR: IntegratorSpec = IntegratorSpec {
    name: "path",
    random_samples: true,
    lit_by_environment: true,
    sphere_lights: true,
    material_types: true,
    guides: true,
    estimator: &PathTracer,
};

/// The path tracer's estimator: [`path_radiance`] along the pixel's sampled camera rays.
pub struct PathTracer;

impl PixelEstimator for PathTracer {
    fn radiance(&self, ctx: &ShadeContext, camera: &CameraRays, pixel: (u32, u32), s: u32) -> Vec3 {
        let (ray, mut sampler, inside) = camera.sampled_at_time(ctx.bvh, pixel, s);
        path_radiance(ctx, &ray, inside, &mut sampler)
    }

    fn radiance_and_guides(
        &self,
        ctx: &ShadeContext,
        camera: &CameraRays,
        pixel: (u32, u32),
        s: u32,
    ) -> Option<(Vec3, Guides)> {
        let (ray, mut sampler, inside) = camera.sampled_at_time(ctx.bvh, pixel, s);
        Some(path_radiance_and_guides(ctx, &ray, inside, &mut sampler))
    }
}

/// A denoiser's guides from one camera sample, as OIDN's manual makes them: the albedo and the
/// normal of the path's first vertex that is not a perfect mirror or refraction (followed
/// through those, tinted by their colour and by the absorption inside glass). Clear glass
/// reflects or refracts by Fresnel, so the guides averaged over a pixel's samples are the
/// Fresnel blend of what its reflection and its refraction find. Where the path leaves the
/// scene the albedo is the background's radiance (clamped to 1) and the normal zero.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Guides {
    /// Linear RGB in [0, 1].
    pub albedo: Vec3,
    /// World-space unit normal on the side the path arrived from (zero where none).
    pub normal: Vec3,
}

/// The guides of a path being traced: the tint of its perfect-specular vertices so far, until
/// the first other vertex (or the background, or a light) sets them.
struct GuideTrace {
    tint: Vec3,
    found: Option<Guides>,
}

impl Default for GuideTrace {
    fn default() -> GuideTrace {
        GuideTrace {
            tint: Vec3::ONE,
            found: None,
        }
    }
}

impl GuideTrace {
    /// Tints what is found later (a delta lobe's colour, absorption inside glass).
    fn tint(&mut self, factor: Vec3) {
        if self.found.is_none() {
            self.tint *= factor;
        }
    }

    /// Sets the guides where none are yet.
    fn find(&mut self, albedo: Vec3, normal: Vec3) {
        if self.found.is_none() {
            self.found = Some(Guides {
                albedo: self.tint * albedo.clamp(Vec3::ZERO, Vec3::ONE),
                normal,
            });
        }
    }
}

/// Radiance along `camera_ray` by path tracing (see the module's text); `rays` counts the rays
/// traced.
pub fn path_radiance(
    ctx: &ShadeContext,
    camera_ray: &Ray,
    camera_inside: bool,
    sampler: &mut Sampler,
) -> Vec3 {
    traced_path(
        ctx,
        camera_ray,
        camera_inside,
        sampler,
        &mut GuideTrace::default(),
    )
}

/// [`path_radiance`] and the path's denoising guides. The guides draw no numbers from the
/// sampler: the radiance is the same as without them, bit for bit.
pub fn path_radiance_and_guides(
    ctx: &ShadeContext,
    camera_ray: &Ray,
    camera_inside: bool,
    sampler: &mut Sampler,
) -> (Vec3, Guides) {
    let mut guides = GuideTrace::default();
    let radiance = traced_path(ctx, camera_ray, camera_inside, sampler, &mut guides);
    (radiance, guides.found.unwrap_or_default())
}

/// [`path_radiance`], and the path's denoising guides into `guides`.
fn traced_path(
    ctx: &ShadeContext,
    camera_ray: &Ray,
    camera_inside: bool,
    sampler: &mut Sampler,
    guides: &mut GuideTrace,
) -> Vec3 {
    let scene = ctx.scene;
    let material = &scene.material;
    let mut radiance = Vec3::ZERO;
    let mut throughput = Vec3::ONE;
    // The product of the η² factors the throughput took on crossing glass, undone for roulette
    // (pbrt's etaScale): a path inside water is not less likely to survive than outside.
    let mut eta_scale = 1.0;
    let mut ray = *camera_ray;
    let mut starts_inside = camera_inside;
    let mut last = LastBounce {
        point: ray.origin,
        pdf: None,
    };
    // Scattering events so far: the vertex at the end of `ray` is bounce `bounces + 1`.
    let mut bounces = 0;
    loop {
        crate::counts::count_ray();
        let hit = path_hit(ctx, &ray, starts_inside);
        let t = match hit {
            Some(PathHit::Blob(t) | PathHit::Ground(t) | PathHit::Light(t, _)) => t,
            None => f32::INFINITY,
        };
        if starts_inside && material.kind == MaterialKind::Glass && t.is_finite() {
            // Beer–Lambert along the stretch inside the glass.
            let absorbed = (-material.absorption * t).exp();
            throughput *= absorbed;
            guides.tint(absorbed);
        }
        let (t, on_blob) = match hit {
            None => {
                let weight = match (&scene.background, last.pdf) {
                    (Background::Map(map), Some(pdf)) => {
                        power_heuristic(pdf, map.pdf(ray.direction))
                    }
                    _ => 1.0,
                };
                let background = scene.background.radiance(ray.direction);
                guides.find(background, Vec3::ZERO);
                let found = throughput * background * weight;
                radiance += clamped(scene, found, bounces);
                break;
            }
            Some(PathHit::Light(_, k)) => {
                let light = &scene.sphere_lights[k];
                guides.find(light.radiance, Vec3::ZERO);
                let weight = last.pdf.map_or(1.0, |pdf| {
                    let picked = ctx.sphere_light_picks[k];
                    power_heuristic(pdf, sphere_light_pdf(light, last.point) * picked)
                });
                radiance += clamped(scene, throughput * light.radiance * weight, bounces);
                break;
            }
            Some(PathHit::Blob(t)) => (t, true),
            Some(PathHit::Ground(t)) => (t, false),
        };
        if bounces >= ctx.max_depth {
            break;
        }
        let p = ray.at(t);
        let wo = -ray.direction;
        // The surface's normal on the side of wo, which side of the blobs that is, and its
        // scattering.
        let (n, inside, bsdf) = if on_blob {
            let sample = surface_sample_at(ctx.bvh, p, ray.time);
            let outward = (-sample.gradient).try_normalize().unwrap_or(wo);
            // Seen from inside (a refracted ray, a camera in a blob): the inner wall.
            let inside = outward.dot(wo) < 0.0;
            let n = if inside { -outward } else { outward };
            let alpha = material.alpha();
            let bsdf = match material.kind {
                MaterialKind::Diffuse => Bsdf::Diffuse {
                    albedo: sample.color,
                },
                MaterialKind::Plastic => Bsdf::Plastic {
                    albedo: sample.color,
                    ior: material.ior,
                    alpha,
                },
                MaterialKind::Metal => Bsdf::Metal {
                    f0: sample.color,
                    alpha,
                },
                MaterialKind::Glass => Bsdf::Dielectric {
                    eta: if inside {
                        1.0 / material.ior
                    } else {
                        material.ior
                    },
                    alpha,
                },
            };
            (n, inside, bsdf)
        } else {
            let ground = scene
                .ground
                .as_ref()
                .expect("a ground hit implies a ground");
            let n = ground.normal_towards(ray.origin);
            if ground.mirror > 0.0 && sampler.next_1d() < ground.mirror {
                // The mirror lobe, chosen in proportion to `mirror`: a perfect mirror, or a
                // white GGX conductor when rough. It takes no light samples, so what it finds
                // weighs one: each lobe alone is unbiased.
                // (The medium stays the same: under water the ground stays under water.)
                let glossy = Bsdf::Metal {
                    f0: Vec3::ONE,
                    alpha: ground.mirror_alpha(),
                };
                let u_lobe = sampler.next_1d();
                let u = sampler.next_2d();
                let Some(sample) = glossy.sample(n, wo, u_lobe, u) else {
                    break;
                };
                if glossy.is_delta() {
                    guides.tint(sample.weight);
                } else {
                    guides.find(glossy.guide_albedo(), n);
                }
                throughput *= sample.weight;
                ray = ray.spawn(p + n * ctx.epsilon, sample.wi);
                last = LastBounce {
                    point: p,
                    pdf: None,
                };
                bounces += 1;
                if !roulette(&mut throughput, eta_scale, bounces, sampler) {
                    break;
                }
                continue;
            }
            let bsdf = Bsdf::Diffuse {
                albedo: ground.color_at(p),
            };
            (n, starts_inside, bsdf)
        };
        if n.dot(wo) <= 0.0 {
            break;
        }
        let origin = p + n * ctx.epsilon;
        if !bsdf.is_delta() {
            guides.find(bsdf.guide_albedo(), n);
            let found =
                throughput * direct_light(ctx, &bsdf, (p, ray.time), n, wo, inside, sampler);
            radiance += clamped(scene, found, bounces + 1);
        }
        let u_lobe = sampler.next_1d();
        let u = sampler.next_2d();
        let Some(sample) = bsdf.sample(n, wo, u_lobe, u) else {
            break;
        };
        throughput *= sample.weight;
        if sample.transmitted {
            let Bsdf::Dielectric { eta, .. } = bsdf else {
                unreachable!("only dielectrics transmit")
            };
            // (The guides follow a delta lobe by its weight without radiance's 1/η².)
            guides.tint(sample.weight * (eta * eta));
            eta_scale *= eta * eta;
            ray = ray.spawn(p - n * ctx.epsilon, sample.wi);
            starts_inside = !inside;
        } else {
            guides.tint(sample.weight);
            ray = ray.spawn(origin, sample.wi);
            starts_inside = inside;
        }
        last = LastBounce {
            point: p,
            pdf: (!sample.delta).then_some(sample.pdf),
        };
        bounces += 1;
        if throughput == Vec3::ZERO || !roulette(&mut throughput, eta_scale, bounces, sampler) {
            break;
        }
    }
    radiance
}

/// Light a path found after `bounces` scattering events, clamped by the scene's
/// [`crate::scene::Scene::indirect_clamp`] from the second on.
fn clamped(scene: &crate::scene::Scene, found: Vec3, bounces: u32) -> Vec3 {
    match scene.indirect_clamp {
        Some(most) if bounces >= 2 => found.min(Vec3::splat(most)),
        _ => found,
    }
}

/// Russian roulette after [`ROULETTE_AFTER`] bounces, by the throughput without its η²
/// factors: false when the path ends, else the survivor's throughput is divided by its
/// probability of surviving.
fn roulette(throughput: &mut Vec3, eta_scale: f32, bounces: u32, sampler: &mut Sampler) -> bool {
    if bounces <= ROULETTE_AFTER {
        return true;
    }
    let keep = (throughput.max_element() * eta_scale).clamp(ROULETTE_FLOOR, 1.0);
    if sampler.next_1d() >= keep {
        return false;
    }
    *throughput /= keep;
    true
}

/// Whether `origin` (just off a surface, inside the blobs when `inside`) sees along unit
/// `direction` as far as `distance` at shutter time `time`: no ground, no blob surface (from
/// inside: no exit) and no other sphere light before it.
pub(super) fn unoccluded(
    ctx: &ShadeContext,
    (origin, time): (Vec3, f32),
    direction: Vec3,
    distance: f32,
    inside: bool,
) -> bool {
    crate::counts::count_ray();
    let shadow = Ray::new(origin, direction).at_time(time);
    let scene = ctx.scene;
    if scene
        .ground
        .as_ref()
        .and_then(|g| ground_hit(g, &shadow, 0.0))
        .is_some_and(|t| t < distance)
    {
        return false;
    }
    // (A light is not its own occluder: its surface is at `distance`.)
    if nearest_sphere_light(&scene.sphere_lights, &shadow, distance * (1.0 - 1e-4)).is_some() {
        return false;
    }
    if inside {
        closest_hit(ctx.bvh, &shadow, 0.0, distance, true).is_none()
    } else {
        !any_hit(ctx.bvh, &shadow, 0.0, distance)
    }
}

/// Light reaching the surface point `p` from every light and scattered by `bsdf` towards `wo`
/// (`n` on wo's side, which is inside the blobs when `inside`): point lights by their
/// position, sphere lights by a direction in their cone, an environment map by a direction
/// drawn by its luminance, the last two weighted against the BSDF's own samples. A direction
/// through the surface (rough glass) leaves from its far side. Its shadow rays see the balls at
/// the path's shutter time.
fn direct_light(
    ctx: &ShadeContext,
    bsdf: &Bsdf,
    (p, time): (Vec3, f32),
    n: Vec3,
    wo: Vec3,
    inside: bool,
    sampler: &mut Sampler,
) -> Vec3 {
    let scene = ctx.scene;
    let mut sum = Vec3::ZERO;
    let origin = p + n * ctx.epsilon;
    // Whether `p` sees along `wi` as far as `distance`, from the side `wi` leaves by.
    let visible = |wi: Vec3, distance: f32| {
        if n.dot(wi) >= 0.0 {
            unoccluded(ctx, (origin, time), wi, distance, inside)
        } else {
            unoccluded(ctx, (p - n * ctx.epsilon, time), wi, distance, !inside)
        }
    };
    for light in &scene.lights {
        let to_light = light.position - origin;
        let distance_sq = to_light.length_squared();
        let distance = distance_sq.sqrt();
        // (A light on the surface itself, or a NaN distance, lights nothing.)
        if distance.is_nan() || distance <= 0.0 {
            continue;
        }
        let wi = to_light / distance;
        let (f, _) = bsdf.eval(n, wo, wi);
        if f == Vec3::ZERO || !visible(wi, distance) {
            continue;
        }
        sum += f * light.intensity / distance_sq;
    }
    // One sphere light, drawn by power: a sample of each would cost a shadow ray per light,
    // and each shadow ray a test of every light (O(L²) a vertex).
    if !scene.sphere_lights.is_empty() {
        // (Three numbers whether or not it is visible; with one light nothing is drawn, and its
        // two numbers are those it always had.)
        let u_pick = if scene.sphere_lights.len() > 1 {
            sampler.next_1d()
        } else {
            0.0
        };
        let u = sampler.next_2d();
        if let Some(contribution) = sphere_light_sample(ctx, bsdf, p, n, wo, u_pick, u, &visible) {
            sum += contribution;
        }
    }
    if let Background::Map(map) = &scene.background {
        let (u, v) = sampler.next_2d();
        if let Some(s) = map.sample(u, v) {
            let (f, bsdf_pdf) = bsdf.eval(n, wo, s.direction);
            if f != Vec3::ZERO && visible(s.direction, f32::INFINITY) {
                sum += f * s.radiance * (power_heuristic(s.pdf, bsdf_pdf) / s.pdf);
            }
        }
    }
    sum
}

/// Light from the sphere light that `u_pick` draws, by a direction `u` in its cone, scattered
/// towards `wo` and weighed against the BSDF's samples (`visible`: whether the shadow ray
/// arrives, as `direct_light` traces it).
#[allow(clippy::too_many_arguments)]
fn sphere_light_sample(
    ctx: &ShadeContext,
    bsdf: &Bsdf,
    p: Vec3,
    n: Vec3,
    wo: Vec3,
    u_pick: f32,
    u: (f32, f32),
    visible: &dyn Fn(Vec3, f32) -> bool,
) -> Option<Vec3> {
    let (k, picked) = pick_sphere_light(&ctx.sphere_light_picks, u_pick)?;
    let light = &ctx.scene.sphere_lights[k];
    let origin = p + n * ctx.epsilon;
    let (wi, mut distance, cone_pdf) = sample_sphere_light(light, origin, u)?;
    let pdf = cone_pdf * picked;
    let (f, bsdf_pdf) = bsdf.eval(n, wo, wi);
    if f == Vec3::ZERO {
        return None;
    }
    if n.dot(wi) < 0.0 {
        // Through the surface the shadow ray starts on the far side, nearer the light:
        // measured from the near side, the light's own surface would shadow it.
        let far_side = Ray::new(p - n * ctx.epsilon, wi);
        distance = sphere_entry(light, &far_side).unwrap_or(distance);
    }
    if !visible(wi, distance) {
        return None;
    }
    Some(f * light.radiance * (power_heuristic(pdf, bsdf_pdf) / pdf))
}
