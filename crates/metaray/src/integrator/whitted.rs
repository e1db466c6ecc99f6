//! Whitted ray tracing: Blinn–Phong with hard shadows from point lights, mirror reflection and
//! Fresnel-weighted refraction to a fixed depth, a checkered ground plane and a sky.

use super::{ground_hit, CameraRays, IntegratorSpec, PixelEstimator, ShadeContext};
use crate::geometry::Ray;
use crate::trace::{any_hit, closest_hit, surface_sample_at};
use glam::Vec3;

/// The nearest thing a ray meets.
#[derive(Clone, Copy, Debug)]
pub enum SurfaceHit {
    /// The metaball surface: distance and the leaf that found it.
    Blob(crate::trace::Hit),
    /// The ground plane at this distance.
    Ground(f32),
}

impl SurfaceHit {
    /// Distance along the ray.
    pub fn t(&self) -> f32 {
        match self {
            SurfaceHit::Blob(h) => h.t,
            SurfaceHit::Ground(t) => *t,
        }
    }
}

/// Nearest blob or ground hit.
pub fn nearest_hit(ctx: &ShadeContext, ray: &Ray, starts_inside: bool) -> Option<SurfaceHit> {
    let ground = ctx
        .scene
        .ground
        .as_ref()
        .and_then(|g| ground_hit(g, ray, 0.0));
    let blob = closest_hit(
        ctx.bvh,
        ray,
        0.0,
        ground.unwrap_or(f32::INFINITY),
        starts_inside,
    );
    match (blob, ground) {
        (Some(hit), _) => Some(SurfaceHit::Blob(hit)),
        (None, Some(t)) if !starts_inside => Some(SurfaceHit::Ground(t)),
        _ => None,
    }
}

/// Fraction of light reflected at a dielectric boundary (Schlick's approximation).
fn schlick(cos_incident: f32, ior: f32) -> f32 {
    let r0 = ((1.0 - ior) / (1.0 + ior)).powi(2);
    r0 + (1.0 - r0) * (1.0 - cos_incident.clamp(0.0, 1.0)).powi(5)
}

/// `d` mirrored about the unit normal `n`.
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - n * (2.0 * d.dot(n))
}

/// Refraction of unit `d` through a surface with unit normal `n` facing the incoming side and
/// relative index `eta = n_from / n_to`; `None` on total internal reflection.
pub fn refract(d: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = -d.dot(n);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    (k >= 0.0).then(|| d * eta + n * (eta * cos_i - k.sqrt()))
}

/// Direct light at a point with normal `n` (already facing the viewer) and base color `albedo`.
fn direct_light(
    ctx: &ShadeContext,
    (p, time): (Vec3, f32),
    n: Vec3,
    view: Vec3,
    albedo: Vec3,
    highlight: bool,
) -> Vec3 {
    let material = &ctx.scene.material;
    let mut color = albedo * material.ambient;
    let origin = p + n * ctx.epsilon;
    for light in &ctx.scene.lights {
        let to_light = light.position - origin;
        let distance = to_light.length();
        let l = to_light / distance;
        let cos_light = n.dot(l);
        if cos_light <= 0.0 {
            continue;
        }
        // The ground only occludes lights on its other side.
        if let Some(ground) = &ctx.scene.ground {
            if (light.position.y - ground.height) * (origin.y - ground.height) < 0.0 {
                continue;
            }
        }
        crate::counts::count_ray();
        if any_hit(ctx.bvh, &Ray::new(origin, l).at_time(time), 0.0, distance) {
            continue;
        }
        color += albedo * light.intensity * cos_light;
        if highlight {
            let half = (l + view).normalize();
            color +=
                light.intensity * material.specular * n.dot(half).max(0.0).powf(material.shininess);
        }
    }
    color
}

/// The registration of Whitted ray tracing: stratified pinhole samples, point lights only, and
/// an environment map seen but not lighting.
pub const INTEGRATOR: IntegratorSpec = IntegratorSpec {
    name: "whitted",
    random_samples: false,
    lit_by_environment: false,
    sphere_lights: false,
    material_types: false,
    guides: false,
    estimator: &Whitted,
};

/// Whitted ray tracing's estimator: [`radiance`] along the pixel's stratified camera rays.
pub struct Whitted;

impl PixelEstimator for Whitted {
    fn radiance(&self, ctx: &ShadeContext, camera: &CameraRays, pixel: (u32, u32), s: u32) -> Vec3 {
        let (ray, inside) = camera.stratified_at_time(ctx.bvh, pixel, s);
        radiance(ctx, &ray, 0, inside, 1.0)
    }
}

/// Radiance arriving along `ray`, `depth` bounces after the primary ray, whose weight in the
/// pixel is `weight` (1 for a camera ray; see [`ShadeContext::min_ray_weight`]).
pub fn radiance(
    ctx: &ShadeContext,
    ray: &Ray,
    depth: u32,
    starts_inside: bool,
    weight: f32,
) -> Vec3 {
    crate::counts::count_ray();
    // The radiance along a secondary ray of this weight in the pixel, or none where that is
    // below the context's least.
    let traced = |ray: &Ray, starts_inside: bool, child: f32| {
        if child >= ctx.min_ray_weight {
            radiance(ctx, ray, depth + 1, starts_inside, child)
        } else {
            Vec3::ZERO
        }
    };
    let Some(hit) = nearest_hit(ctx, ray, starts_inside) else {
        return ctx.scene.background.radiance(ray.direction);
    };
    let p = ray.at(hit.t());
    let view = -ray.direction;
    let can_bounce = depth < ctx.max_depth;
    match hit {
        SurfaceHit::Ground(_) => {
            let ground = ctx
                .scene
                .ground
                .as_ref()
                .expect("a ground hit implies a ground");
            let n = ground.normal_towards(ray.origin);
            let albedo = ground.color_at(p);
            let local = direct_light(ctx, (p, ray.time), n, view, albedo, false);
            if can_bounce && ground.mirror > 0.0 {
                let mirrored = ray.spawn(p + n * ctx.epsilon, reflect(ray.direction, n));
                local * (1.0 - ground.mirror)
                    + traced(&mirrored, false, weight * ground.mirror) * ground.mirror
            } else {
                local
            }
        }
        SurfaceHit::Blob(_) => {
            let sample = surface_sample_at(ctx.bvh, p, ray.time);
            let outward = (-sample.gradient).try_normalize().unwrap_or(view);
            let material = &ctx.scene.material;
            let from_outside = outward.dot(view) >= 0.0;
            let n = if from_outside { outward } else { -outward };
            if !from_outside && material.transparency <= 0.0 {
                // The camera is inside an opaque blob: show the inner wall lit by the lights'
                // cosine alone (shadow rays would start inside the surface).
                let lit: Vec3 = ctx
                    .scene
                    .lights
                    .iter()
                    .map(|l| l.intensity * n.dot((l.position - p).normalize()).max(0.0))
                    .sum();
                return sample.color * (material.ambient + lit);
            }
            if !from_outside {
                // Leaving a transparent blob: Fresnel between the inner reflection and the exit.
                if !can_bounce {
                    return Vec3::ZERO;
                }
                let inner = ray.spawn(p + n * ctx.epsilon, reflect(ray.direction, n));
                return match refract(ray.direction, n, material.ior) {
                    Some(exit_dir) => {
                        // Schlick's formula takes the cosine on the optically thinner side.
                        let f = schlick(exit_dir.dot(-n), material.ior);
                        let exit = ray.spawn(p - n * ctx.epsilon, exit_dir);
                        traced(&exit, false, weight * (1.0 - f)) * (1.0 - f)
                            + traced(&inner, true, weight * f) * f
                    }
                    None => traced(&inner, true, weight),
                };
            }
            let local = direct_light(ctx, (p, ray.time), n, view, sample.color, true);
            let transparent = material.transparency > 0.0 && can_bounce;
            let mirrored = can_bounce && material.mirror > 0.0;
            // The mirror ray serves both the mirror term and the Fresnel reflection: traced once.
            let f = schlick(n.dot(view), material.ior);
            let reflected = if mirrored || transparent {
                let r = ray.spawn(p + n * ctx.epsilon, reflect(ray.direction, n));
                // Its weight: the mirror's share of the opaque part and the Fresnel share of
                // the transparent one (in the WGSL twin's order of operations).
                let mirror = if mirrored { material.mirror } else { 0.0 };
                let share = if transparent {
                    mirror * (1.0 - material.transparency) + f * material.transparency
                } else {
                    mirror
                };
                traced(&r, false, weight * share)
            } else {
                Vec3::ZERO
            };
            let opaque = if mirrored {
                local * (1.0 - material.mirror) + reflected * material.mirror
            } else {
                local
            };
            if !transparent {
                return opaque;
            }
            let transmitted = refract(ray.direction, n, 1.0 / material.ior)
                .map(|d| {
                    let share = (1.0 - f) * material.transparency;
                    traced(&ray.spawn(p - n * ctx.epsilon, d), true, weight * share)
                })
                .unwrap_or(Vec3::ZERO);
            let through = reflected * f + transmitted * (1.0 - f);
            opaque * (1.0 - material.transparency) + through * material.transparency
        }
    }
}
