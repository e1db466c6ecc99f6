//! The buffers beside the picture that a compositor or a denoiser reads, traced as the path
//! integrator traces: ambient occlusion and the first hit's albedo.

use super::path::{path_hit, unoccluded, PathHit, Sampler};
use super::ShadeContext;
use crate::geometry::Ray;
use crate::scene::MaterialKind;
use crate::trace::surface_sample_at;
use glam::Vec3;

/// The first surface a ray meets.
struct SurfacePoint {
    /// Where.
    point: Vec3,
    /// The normal on the ray's side.
    normal: Vec3,
    /// Whether that side is inside the blobs.
    inside: bool,
    /// The blobs' colour there; `None` on the ground.
    blob_color: Option<Vec3>,
}

/// What a ray of the AOVs meets first.
enum FirstHit {
    /// A blob or the ground.
    Surface(SurfacePoint),
    /// A sphere light.
    Light,
    /// Nothing: the ray leaves the scene.
    Miss,
}

/// The first surface along `ray`, or the light it meets, or nothing.
fn first_surface(ctx: &ShadeContext, ray: &Ray, starts_inside: bool) -> FirstHit {
    match path_hit(ctx, ray, starts_inside) {
        None => FirstHit::Miss,
        Some(PathHit::Light(..)) => FirstHit::Light,
        Some(PathHit::Blob(t)) => {
            let point = ray.at(t);
            let sample = surface_sample_at(ctx.bvh, point, ray.time);
            let outward = (-sample.gradient).try_normalize().unwrap_or(-ray.direction);
            let inside = outward.dot(ray.direction) > 0.0;
            FirstHit::Surface(SurfacePoint {
                point,
                normal: if inside { -outward } else { outward },
                inside,
                blob_color: Some(sample.color),
            })
        }
        Some(PathHit::Ground(t)) => {
            let point = ray.at(t);
            let ground = ctx
                .scene
                .ground
                .as_ref()
                .expect("a ground hit implies a ground");
            FirstHit::Surface(SurfacePoint {
                point,
                normal: ground.normal_towards(ray.origin),
                inside: starts_inside,
                blob_color: None,
            })
        }
    }
}

/// Ambient occlusion along `ray` (the `ao` buffer): 1 when a cosine-weighted direction from
/// its first hit meets nothing within `distance`, else 0; 1 where it misses or meets a light.
pub fn ambient_occlusion(
    ctx: &ShadeContext,
    ray: &Ray,
    camera_inside: bool,
    distance: f32,
    sampler: &mut Sampler,
) -> f32 {
    crate::counts::count_ray();
    let FirstHit::Surface(surface) = first_surface(ctx, ray, camera_inside) else {
        return 1.0;
    };
    let (u, v) = sampler.next_2d();
    let direction = crate::shading::bsdf::cosine_direction(surface.normal, u, v);
    f32::from(u8::from(unoccluded(
        ctx,
        (surface.point + surface.normal * ctx.epsilon, ray.time),
        direction,
        distance,
        surface.inside,
    )))
}

/// The albedo of `ray`'s first hit (the `albedo` buffer): the balls' colour (white for glass,
/// which colours by attenuation inside), the ground's checker; black where it misses or meets a
/// light.
pub fn first_albedo(ctx: &ShadeContext, ray: &Ray, camera_inside: bool) -> Vec3 {
    crate::counts::count_ray();
    match first_surface(ctx, ray, camera_inside) {
        FirstHit::Miss | FirstHit::Light => Vec3::ZERO,
        FirstHit::Surface(surface) => match surface.blob_color {
            Some(_) if ctx.scene.material.kind == MaterialKind::Glass => Vec3::ONE,
            Some(color) => color,
            None => ctx
                .scene
                .ground
                .as_ref()
                .map_or(Vec3::ZERO, |g| g.color_at(surface.point)),
        },
    }
}
