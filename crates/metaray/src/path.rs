//! Path tracing (`--integrator path`): unidirectional, from the camera. Each vertex adds
//! next-event estimation from every point light (radiant intensity, 1/d² falloff) and continues
//! along a cosine-weighted direction; rays that leave the scene see the background as an
//! environment of constant or sky-gradient radiance. After [`ROULETTE_AFTER`] bounces Russian
//! roulette ends paths in proportion to their throughput, without bias. `max_depth` counts
//! bounces: a camera ray whose hit is lit directly is one.
//!
//! The balls scatter diffusely (Lambert, their colours as albedos) or as smooth glass (exact
//! Fresnel, Beer–Lambert absorption inside, the radiance's η² on crossing); the ground with its
//! checker colours, and as a mirror in the proportion of its `mirror` when a scene gives one.
//! Shadow rays stop at glass: point lights light nothing through it (no caustics from delta
//! lights, as in any unidirectional path tracer).
//!
//! Samples are Owen-scrambled Sobol points (`sobol_burley`), seeded per pixel from the pixel and
//! the scene's `seed`: an image depends on the seed alone, not on the thread count or the order
//! of rows. The Whitted tracer's shading ([`crate::shade`]) is the default and the paper's look.

use crate::geometry::Ray;
use crate::scene::MaterialKind;
use crate::shade::{ground_hit, nearest_hit, reflect, refract, ShadeContext, SurfaceHit};
use crate::trace::{any_hit, closest_hit, surface_sample};
use glam::Vec3;

/// Bounces after which Russian roulette may end a path.
pub const ROULETTE_AFTER: u32 = 3;

/// The least probability with which roulette keeps a path (bounds the weight of a survivor).
const ROULETTE_FLOOR: f32 = 0.05;

/// The Sobol dimensions a sample draws, one after another: two for the pixel, then per bounce
/// one for the lobe, two for the direction and one for roulette.
pub struct Sampler {
    index: u32,
    seed: u32,
    dimension: u32,
}

/// Dimensions of one `sobol_burley` sequence; past them a sample goes on in another, seeded
/// apart (`sobol_burley`'s own way to more dimensions).
const SOBOL_DIMENSIONS: u32 = 256;

/// Samples per `sobol_burley` sequence; sample indices past it go on in another seed.
const SOBOL_SAMPLES: u32 = 1 << 16;

impl Sampler {
    /// Sample `index` of pixel `(x, y)` under the scene's `seed`.
    pub fn new(x: u32, y: u32, index: u32, seed: u32) -> Sampler {
        let pixel_seed = mix(mix(mix(seed) ^ x) ^ y.rotate_left(16)) ^ mix(index / SOBOL_SAMPLES);
        Sampler {
            index: index % SOBOL_SAMPLES,
            seed: pixel_seed,
            dimension: 0,
        }
    }

    /// The next number in [0, 1).
    pub fn next_1d(&mut self) -> f32 {
        let d = self.dimension;
        self.dimension += 1;
        let seed = self.seed ^ mix(d / SOBOL_DIMENSIONS);
        sobol_burley::sample(self.index, d % SOBOL_DIMENSIONS, seed)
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

/// A direction about `n`, cosine-weighted from two uniform numbers (its pdf, cos θ/π, cancels
/// against the Lambert BRDF's cosine and 1/π).
pub fn cosine_direction(n: Vec3, u: f32, v: f32) -> Vec3 {
    let r = u.sqrt();
    let phi = std::f32::consts::TAU * v;
    let (tangent, bitangent) = n.any_orthonormal_pair();
    let z = (1.0 - u).max(0.0).sqrt();
    (tangent * (r * phi.cos()) + bitangent * (r * phi.sin()) + n * z).normalize()
}

/// Radiance along `ray` by path tracing (see the module's text); `rays` counts the rays traced.
pub fn path_radiance(
    ctx: &ShadeContext,
    camera_ray: &Ray,
    camera_inside: bool,
    sampler: &mut Sampler,
    rays: &mut u64,
) -> Vec3 {
    let scene = ctx.scene;
    let mut radiance = Vec3::ZERO;
    let mut throughput = Vec3::ONE;
    // The product of the η² factors the throughput took on crossing glass, undone for roulette
    // (pbrt's etaScale): a path inside water is not less likely to survive than outside.
    let mut eta_scale = 1.0;
    let mut ray = *camera_ray;
    let mut starts_inside = camera_inside;
    // Scattering events so far: the vertex at the end of `ray` is bounce `bounces + 1`.
    let mut bounces = 0;
    loop {
        *rays += 1;
        let Some(hit) = nearest_hit(ctx, &ray, starts_inside) else {
            radiance += throughput * scene.background.radiance(ray.direction);
            break;
        };
        if starts_inside && scene.material.kind == MaterialKind::Glass {
            // Beer–Lambert along the stretch inside the glass.
            throughput *= (-scene.material.absorption * hit.t()).exp();
        }
        if bounces >= ctx.max_depth {
            break;
        }
        let p = ray.at(hit.t());
        let view = -ray.direction;
        let (n, albedo, inside) = match hit {
            SurfaceHit::Ground(_) => {
                let ground = scene
                    .ground
                    .as_ref()
                    .expect("a ground hit implies a ground");
                let n = ground.normal_towards(ray.origin);
                if ground.mirror > 0.0 && sampler.next_1d() < ground.mirror {
                    // The mirror lobe, chosen in proportion to `mirror` (weight one).
                    // (The medium stays the same: under water the ground stays under water.)
                    ray = Ray::new(p + n * ctx.epsilon, reflect(ray.direction, n));
                    bounces += 1;
                    continue;
                }
                (n, ground.color_at(p), starts_inside)
            }
            SurfaceHit::Blob(_) => {
                let sample = surface_sample(ctx.bvh, p);
                let outward = (-sample.gradient).try_normalize().unwrap_or(view);
                // Seen from inside (a camera in a blob): the inner wall, scattering inwards.
                let inside = outward.dot(view) < 0.0;
                let n = if inside { -outward } else { outward };
                if scene.material.kind == MaterialKind::Glass {
                    // A smooth dielectric: reflection or refraction, chosen by the exact
                    // Fresnel reflectance (weight one but for the radiance's η² on crossing).
                    let eta = if inside {
                        scene.material.ior
                    } else {
                        1.0 / scene.material.ior
                    };
                    let reflectance = fresnel_dielectric(n.dot(view), eta);
                    let crossing =
                        refract(ray.direction, n, eta).filter(|_| sampler.next_1d() >= reflectance);
                    (ray, starts_inside) = match crossing {
                        Some(direction) => {
                            throughput *= eta * eta;
                            eta_scale /= eta * eta;
                            (Ray::new(p - n * ctx.epsilon, direction), !inside)
                        }
                        None => (
                            Ray::new(p + n * ctx.epsilon, reflect(ray.direction, n)),
                            inside,
                        ),
                    };
                    bounces += 1;
                    if !roulette(&mut throughput, eta_scale, bounces, sampler) {
                        break;
                    }
                    continue;
                }
                (n, sample.color, inside)
            }
        };
        if n.dot(view) <= 0.0 {
            break;
        }
        let origin = p + n * ctx.epsilon;
        radiance += throughput * albedo * direct_light(ctx, origin, n, inside, rays);
        throughput *= albedo;
        bounces += 1;
        if !roulette(&mut throughput, eta_scale, bounces, sampler) {
            break;
        }
        let (u, v) = sampler.next_2d();
        ray = Ray::new(origin, cosine_direction(n, u, v));
        starts_inside = inside;
        if throughput == Vec3::ZERO {
            break;
        }
    }
    radiance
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

/// The unpolarised Fresnel reflectance of a dielectric interface for the cosine `cos_i` on the
/// incoming side and `eta` = n_incoming / n_transmitted (1 under total internal reflection).
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let s = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let p = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (s * s + p * p)
}

/// Light from every point light reaching `origin` (just off a diffuse surface of normal `n`,
/// inside the blobs when `inside`), over π: the Lambert BRDF without its albedo, times the
/// cosine and the light's intensity over the squared distance, where a shadow ray reaches the
/// light (from inside: where it meets no exit before the light).
fn direct_light(ctx: &ShadeContext, origin: Vec3, n: Vec3, inside: bool, rays: &mut u64) -> Vec3 {
    let mut sum = Vec3::ZERO;
    for light in &ctx.scene.lights {
        let to_light = light.position - origin;
        let distance_sq = to_light.length_squared();
        let distance = distance_sq.sqrt();
        let l = to_light / distance;
        let cosine = n.dot(l);
        // (A light on the surface itself, or a NaN distance, lights nothing.)
        if cosine <= 0.0 || distance.is_nan() || distance <= 0.0 {
            continue;
        }
        *rays += 1;
        let shadow = Ray::new(origin, l);
        let blocked_by_ground = ctx
            .scene
            .ground
            .as_ref()
            .and_then(|g| ground_hit(g, &shadow, 0.0))
            .is_some_and(|t| t < distance);
        let blocked_by_blobs = if inside {
            closest_hit(ctx.bvh, &shadow, 0.0, distance, true).is_some()
        } else {
            any_hit(ctx.bvh, &shadow, 0.0, distance)
        };
        if blocked_by_ground || blocked_by_blobs {
            continue;
        }
        sum += light.intensity * (cosine / (distance_sq * std::f32::consts::PI));
    }
    sum
}
