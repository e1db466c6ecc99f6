//! The path integrator against what is known in closed form: a white furnace (albedo one under
//! a constant environment: every pixel is the environment's radiance, whatever the surface's
//! shape), a grey sphere under the same sky (one bounce, then the sky: albedo × radiance), a
//! sphere lit by a point light (ρ·I·cos θ/(π·d²)), and images that depend on the seed alone.

use glam::Vec3;
use metaray::backend::Backend;
use metaray::bvh::BuildParams;
use metaray::camera::Camera;
use metaray::frame::{Frame, FrameImage, RenderSettings};
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::render::CpuBackend;
use metaray::scene::{Background, PointLight, Scene};

const W: u32 = 48;
const H: u32 = 36;

/// Balls of one colour at threshold 0.5 (povray kernel), no ground, no lights, a constant
/// environment of radiance `environment`, seen from +z.
fn scene(balls: Vec<Ball>, environment: f32, seed: u32) -> Scene {
    let mut scene = Scene::around(balls, Kernel::Povray, 0.5, W as f32 / H as f32);
    scene.ground = None;
    scene.lights = Vec::new();
    scene.background = Background::Constant(Vec3::splat(environment));
    scene.integrator = metaray::integrator::path::INTEGRATOR.seeded(seed);
    scene.camera = Camera {
        position: Vec3::new(0.0, 0.0, 6.0),
        look_at: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_degrees: 40.0,
    };
    scene
}

fn render(scene: &Scene, spp: u32, max_depth: u32) -> Vec<Vec3> {
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let settings = RenderSettings {
        width: W,
        height: H,
        spp,
        max_depth,
        aov: None,
        denoise: false,
        guides: false,
    };
    let Frame {
        image: FrameImage::Shaded(pixels),
        ..
    } = CpuBackend
        .render_frame(scene, &bvh, &settings, &|_| {})
        .unwrap()
    else {
        panic!("a shaded frame")
    };
    pixels
}

/// The surface radius of an isolated ball of support radius `r`, strength 1, at threshold 0.5
/// (povray kernel: (1 − d²/r²)² = 0.5).
fn surface_radius(r: f32) -> f32 {
    r * (1.0 - 0.5f32.sqrt()).sqrt()
}

fn white(center: Vec3, r: f32) -> Ball {
    Ball::new(center, r, 1.0).with_color([1.0, 1.0, 1.0])
}

#[test]
fn a_white_furnace_is_the_environment_everywhere() {
    // Two blended balls: the crease between them sends rays back onto the surface, several
    // bounces deep; with albedo one no bounce may gain or lose energy.
    let balls = vec![
        white(Vec3::new(-0.6, 0.0, 0.0), 2.0),
        white(Vec3::new(0.7, 0.2, 0.0), 1.8),
    ];
    let pixels = render(&scene(balls, 0.5, 1), 4, 64);
    let worst = pixels
        .iter()
        .map(|p| (*p - Vec3::splat(0.5)).abs().max_element())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "a pixel is off the furnace's 0.5 by {worst}");
}

#[test]
fn a_grey_sphere_under_a_constant_sky_is_albedo_times_sky() {
    // A convex surface: every diffuse bounce leaves it for the sky at once.
    let ball = Ball::new(Vec3::ZERO, 2.0, 1.0).with_color([0.25, 0.5, 0.75]);
    let pixels = render(&scene(vec![ball], 2.0, 7), 1, 8);
    let (mut on_ball, mut sky) = (0, 0);
    for p in &pixels {
        if *p == Vec3::splat(2.0) {
            sky += 1;
        } else {
            on_ball += 1;
            assert!(
                (*p - Vec3::new(0.5, 1.0, 1.5)).abs().max_element() < 1e-4,
                "{p}"
            );
        }
    }
    assert!(
        on_ball > 100 && sky > 100,
        "{on_ball} on the ball, {sky} sky"
    );
}

#[test]
fn a_point_light_gives_lamberts_law() {
    let r = 2.0;
    let albedo = 0.8;
    let ball = Ball::new(Vec3::ZERO, r, 1.0).with_color([albedo; 3]);
    let mut scene = scene(vec![ball], 0.0, 0);
    let light = Vec3::new(3.0, 4.0, 12.0);
    let intensity = 50.0;
    scene.lights = vec![PointLight {
        position: light,
        intensity: Vec3::splat(intensity),
    }];
    let pixels = render(&scene, 1, 1);
    // The pixel at the image's centre sees the sphere's point on the +z axis.
    let frame = scene.camera.frame(W, H);
    let (x, y) = (W / 2, H / 2);
    let mut sampler = metaray::integrator::path::Sampler::new(x, y, 0, 0);
    let (dx, dy) = sampler.next_2d();
    let ray = frame.ray(x as f32 + dx, y as f32 + dy);
    // The ray meets the sphere of the surface radius about the centre.
    let rs = surface_radius(r);
    let b = ray.origin.dot(ray.direction);
    let t = -b - (b * b - (ray.origin.length_squared() - rs * rs)).sqrt();
    let p = ray.at(t);
    let n = p.normalize();
    let to_light = light - p;
    let expected = albedo * intensity * n.dot(to_light.normalize())
        / (std::f32::consts::PI * to_light.length_squared());
    let got = pixels[(y * W + x) as usize];
    assert!(
        (got.x - expected).abs() <= 2e-3 * expected,
        "{got} against ρI·cosθ/(πd²) = {expected}"
    );
}

/// Two overlapping grey balls under a sky: noisy, so the seed shows.
fn noisy_scene(seed: u32) -> Scene {
    let balls = vec![
        Ball::new(Vec3::new(-0.6, 0.0, 0.0), 2.0, 1.0).with_color([0.7; 3]),
        Ball::new(Vec3::new(0.7, 0.2, 0.0), 1.8, 1.0).with_color([0.6; 3]),
    ];
    let mut scene = scene(balls, 1.0, seed);
    scene.background = Background::Sky {
        horizon: Vec3::new(0.9, 0.9, 1.0),
        zenith: Vec3::new(0.2, 0.4, 0.9),
    };
    scene
}

#[test]
fn an_image_depends_on_its_seed_alone() {
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two_threads = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one_thread.install(|| render(&noisy_scene(5), 3, 8));
    let b = two_threads.install(|| render(&noisy_scene(5), 3, 8));
    assert_eq!(a, b, "the thread count changed the image");
    let c = render(&noisy_scene(6), 3, 8);
    let differing = a.iter().zip(&c).filter(|(p, q)| p != q).count();
    assert!(
        differing > a.len() / 4,
        "another seed changed only {differing} pixels"
    );
}

#[test]
fn max_depth_counts_bounces() {
    // Depth 0: the camera rays see the sky and nothing is lit; depth 1 lights the hits once.
    let scene = noisy_scene(1);
    let unlit = render(&scene, 1, 0);
    let lit = render(&scene, 1, 1);
    let black = unlit.iter().filter(|p| **p == Vec3::ZERO).count();
    assert!(black > 100, "{black} black pixels at depth 0");
    assert!(
        lit.iter().all(|p| p.min_element() > 0.0),
        "a pixel unlit at depth 1"
    );
}

fn glass(scene: &mut Scene, ior: f32, absorption: Vec3) {
    scene.material.kind = metaray::scene::MaterialKind::Glass;
    scene.material.ior = ior;
    scene.material.absorption = absorption;
}

#[test]
fn clear_glass_in_a_furnace_neither_gains_nor_loses_light() {
    // One ball: every path that enters leaves again (inside a sphere no ray is totally
    // reflected), Fresnel splits paths without loss and the η² of entering is undone on
    // leaving, so every pixel is the environment.
    let mut one = scene(vec![white(Vec3::ZERO, 2.0)], 0.5, 3);
    glass(&mut one, 1.5, Vec3::ZERO);
    let off: Vec<(usize, Vec3)> = render(&one, 2, 64)
        .into_iter()
        .enumerate()
        .filter(|(_, p)| (*p - Vec3::splat(0.5)).abs().max_element() > 1e-3)
        .collect();
    assert!(off.is_empty(), "pixels off the furnace's 0.5: {off:?}");
    // Two blended balls: the crease traps some rays by total internal reflection past the
    // depth cap (light is lost, never made), so no pixel is brighter than the environment and
    // the image's mean is within 1 % of it.
    let balls = vec![
        white(Vec3::new(-0.6, 0.0, 0.0), 2.0),
        white(Vec3::new(0.7, 0.2, 0.0), 1.8),
    ];
    let mut two = scene(balls, 0.5, 3);
    glass(&mut two, 1.5, Vec3::ZERO);
    let pixels = render(&two, 2, 64);
    let brightest = pixels
        .iter()
        .map(|p| p.max_element())
        .fold(0.0f32, f32::max);
    let mean = pixels.iter().map(|p| p.x as f64).sum::<f64>() / pixels.len() as f64;
    assert!(brightest <= 0.5 + 1e-3, "a pixel gained light: {brightest}");
    assert!(mean > 0.495, "the image lost light: mean {mean}");
}

#[test]
fn absorbing_glass_along_a_diameter_follows_beer_and_fresnel() {
    // A ray through a glass ball's centre meets both walls at normal incidence: each exit
    // after m inner reflections weighs (1 − F₀)²·F₀ᵐ·τᵐ⁺¹ with τ = e^(−σ·2r), so the mean is
    // F₀ + (1 − F₀)²·τ/(1 − F₀τ) under a white environment.
    let (r, ior) = (2.0, 1.5);
    let sigma = Vec3::new(0.05, 0.3, 1.0);
    let mut scene = scene(vec![white(Vec3::ZERO, r)], 1.0, 0);
    glass(&mut scene, ior, sigma);
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let ctx = metaray::integrator::ShadeContext::new(&scene, &bvh, 64);
    let ray = metaray::geometry::Ray::new(Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z);
    let samples = 16_384;
    let mut sum = Vec3::ZERO;
    for s in 0..samples {
        let mut sampler = metaray::integrator::path::Sampler::new(0, 0, s, 11);
        sum += metaray::integrator::path::path_radiance(&ctx, &ray, false, &mut sampler);
    }
    let mean = sum / samples as f32;
    let f0 = ((ior - 1.0) / (ior + 1.0)).powi(2);
    let tau = (-sigma * 2.0 * surface_radius(r)).exp();
    let expected = Vec3::splat(f0) + (1.0 - f0).powi(2) * tau / (Vec3::ONE - f0 * tau);
    assert!(
        (mean - expected).abs().max_element() < 4e-3,
        "{mean} against {expected}"
    );
}

#[test]
fn denoising_guides_through_clear_glass_are_the_fresnel_blend_of_what_lies_beyond() {
    // Straight down through a glass ball's centre onto a floor, at normal incidence: a path
    // reflects off the top (F₀, to the sky) or enters; inside it leaves by the bottom wall
    // onto the floor or reflects up, to leave by the top to the sky or go down again. The
    // guides follow those delta lobes to the first diffuse vertex (OIDN's manual): their mean
    // is the Fresnel blend of the sky's albedo (its radiance, normal zero) and the floor's.
    let (ior, sky, floor_albedo) = (1.5, 0.5, 0.6);
    let mut scene = scene(vec![white(Vec3::new(0.0, 3.0, 0.0), 2.0)], sky, 0);
    glass(&mut scene, ior, Vec3::ZERO);
    scene.ground = Some(floor(floor_albedo));
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let ctx = metaray::integrator::ShadeContext::new(&scene, &bvh, 64);
    let ray = metaray::geometry::Ray::new(Vec3::new(0.0, 10.0, 0.0), Vec3::NEG_Y);
    let samples = 16_384;
    let (mut albedo, mut normal) = (Vec3::ZERO, Vec3::ZERO);
    for s in 0..samples {
        let (radiance, guides) = {
            let mut sampler = metaray::integrator::path::Sampler::new(0, 0, s, 5);
            metaray::integrator::path::path_radiance_and_guides(&ctx, &ray, false, &mut sampler)
        };
        // The guides take nothing from the radiance's samples.
        let mut sampler = metaray::integrator::path::Sampler::new(0, 0, s, 5);
        let alone = metaray::integrator::path::path_radiance(&ctx, &ray, false, &mut sampler);
        assert_eq!(radiance.to_array(), alone.to_array());
        albedo += guides.albedo;
        normal += guides.normal;
    }
    let (albedo, normal) = (albedo / samples as f32, normal / samples as f32);
    let f = ((ior - 1.0) / (ior + 1.0)).powi(2);
    // Inside, going down (d) or up (u): d = (1 − F)·floor + F·u, u = (1 − F)·sky + F·d.
    let inside_down =
        |floor: f32, sky: f32| ((1.0 - f) * floor + f * (1.0 - f) * sky) / (1.0 - f * f);
    let expected_albedo = f * sky + (1.0 - f) * inside_down(floor_albedo, sky);
    let expected_normal_y = (1.0 - f) * inside_down(1.0, 0.0);
    assert!(
        (albedo - Vec3::splat(expected_albedo)).abs().max_element() < 3e-3,
        "albedo {albedo} against {expected_albedo}"
    );
    assert!(
        (normal - Vec3::new(0.0, expected_normal_y, 0.0))
            .abs()
            .max_element()
            < 3e-3,
        "normal {normal} against (0, {expected_normal_y}, 0)"
    );
    // A diffuse ball stops the guides at its own surface: its colour, its normal.
    let mut diffuse = scene.clone();
    diffuse.material.kind = metaray::scene::MaterialKind::Diffuse;
    let bvh = diffuse.build_bvh(&BuildParams::fast()).unwrap();
    let ctx = metaray::integrator::ShadeContext::new(&diffuse, &bvh, 64);
    let mut sampler = metaray::integrator::path::Sampler::new(0, 0, 0, 5);
    let (_, guides) =
        metaray::integrator::path::path_radiance_and_guides(&ctx, &ray, false, &mut sampler);
    assert!(
        (guides.albedo - Vec3::ONE).abs().max_element() < 1e-6,
        "{guides:?}"
    );
    assert!(
        (guides.normal - Vec3::Y).abs().max_element() < 1e-3,
        "{guides:?}"
    );
}

/// A floor of albedo `albedo` at y = 0, one colour, no mirror.
fn floor(albedo: f32) -> metaray::scene::Ground {
    metaray::scene::Ground {
        height: 0.0,
        check_size: 1.0,
        colors: [Vec3::splat(albedo); 2],
        mirror: 0.0,
        mirror_roughness: 0.0,
    }
}

/// A scene of a floor alone (one tiny ball far behind the camera, out of sight), seen from
/// above.
fn floor_scene(albedo: f32, seed: u32) -> Scene {
    let far = Ball::new(Vec3::new(0.0, 50.0, 200.0), 0.1, 1.0);
    let mut scene = scene(vec![far], 0.0, seed);
    scene.ground = Some(floor(albedo));
    scene.camera = Camera {
        position: Vec3::new(0.0, 6.0, 0.01),
        look_at: Vec3::ZERO,
        up: Vec3::NEG_Z,
        fov_y_degrees: 50.0,
    };
    scene
}

/// Where the ray through pixel (x, y)'s centre meets the floor.
fn floor_point(scene: &Scene, x: u32, y: u32) -> Vec3 {
    let ray = scene.camera.frame(W, H).ray(x as f32 + 0.5, y as f32 + 0.5);
    ray.at(-ray.origin.y / ray.direction.y)
}

#[test]
fn a_sphere_light_lights_a_floor_by_its_solid_angle() {
    // A sphere of radiance L wholly above a diffuse floor gives the irradiance
    // E = π·L·(r/D)²·cos α (D: the distance to its centre, α: the angle of that direction to
    // the normal), so the floor's radiance is ρ·L·(r/D)²·cos α. Light samples and BSDF
    // samples both find the light; their weights must add up to one.
    let albedo = 0.7;
    let (center, radius, radiance) = (Vec3::new(0.8, 2.0, -0.5), 0.6, 5.0);
    let mut scene = floor_scene(albedo, 2);
    scene.sphere_lights = vec![metaray::scene::SphereLight {
        center,
        radius,
        radiance: Vec3::splat(radiance),
    }];
    let pixels = render(&scene, 256, 1);
    let mut worst = 0.0f32;
    let mut seen_light = 0;
    for y in 0..H {
        for x in 0..W {
            let got = pixels[(y * W + x) as usize].x;
            let p = floor_point(&scene, x, y);
            let to_center = center - p;
            let d = to_center.length();
            // Which of the pixel's corners see the light.
            let frame = scene.camera.frame(W, H);
            let corners_on_light = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                .iter()
                .filter(|(dx, dy)| {
                    let ray = frame.ray(x as f32 + dx, y as f32 + dy);
                    let oc = ray.origin - center;
                    let b = oc.dot(ray.direction);
                    b * b - (oc.length_squared() - radius * radius) > 0.0
                })
                .count();
            if corners_on_light == 4 {
                // Camera rays see the light itself.
                seen_light += 1;
                assert!((got - radiance).abs() < 1e-4, "({x}, {y}): {got}");
                continue;
            }
            if corners_on_light > 0 {
                continue; // the light's silhouette: partly light, partly floor
            }
            let expected = albedo * radiance * (radius / d).powi(2) * (to_center.y / d);
            worst = worst.max((got - expected).abs() / expected);
        }
    }
    assert!(seen_light > 10, "{seen_light} pixels see the light");
    assert!(
        worst < 0.03,
        "a floor pixel is off by {worst} of ρL(r/D)²cos α"
    );
}

/// An environment with a small, bright sun and a dim sky that grows bluer upwards: most of its
/// light comes from a few texels, which only luminance sampling finds at low sample counts.
fn sunny_sky() -> metaray::light::environment::EnvironmentMap {
    let (width, height) = (64, 32);
    let texels = (0..width * height)
        .map(|k| {
            let (i, j) = (k % width, k / width);
            if (20..22).contains(&i) && (9..11).contains(&j) {
                Vec3::new(4000.0, 3600.0, 3000.0)
            } else {
                Vec3::new(0.3, 0.4, 0.6) * (1.0 - j as f32 / height as f32)
            }
        })
        .collect();
    metaray::light::environment::EnvironmentMap::new(width, height, texels, "sunny.exr".as_ref())
        .unwrap()
}

#[test]
fn an_environment_map_lights_a_floor_by_its_integral() {
    // With nothing above it, a diffuse floor's radiance is ρ/π ∫ L cos θ dω over the upper
    // hemisphere, the same at every point.
    let albedo = 0.5;
    let sky = sunny_sky();
    let n = 800;
    let mut integral = Vec3::ZERO;
    for a in 0..n / 2 {
        for b in 0..2 * n {
            let v = (a as f32 + 0.5) / n as f32;
            let u = (b as f32 + 0.5) / (2 * n) as f32;
            let d = metaray::light::environment::uv_to_direction(u, v);
            let dw = (std::f32::consts::PI / n as f32)
                * (std::f32::consts::TAU / (2 * n) as f32)
                * (v * std::f32::consts::PI).sin();
            integral += sky.radiance(d) * d.y.max(0.0) * dw;
        }
    }
    let expected = integral * (albedo / std::f32::consts::PI);
    let mut scene = floor_scene(albedo, 4);
    scene.background = Background::Map(std::sync::Arc::new(sky));
    let pixels = render(&scene, 16, 1);
    let mean = pixels.iter().copied().sum::<Vec3>() / pixels.len() as f32;
    let off = ((mean - expected) / expected).abs().max_element();
    assert!(off < 0.01, "the floor's mean {mean} against {expected}");
}

#[test]
fn a_constant_map_is_a_furnace() {
    // A white diffuse pair of balls inside a map of constant radiance: light samples and
    // BSDF samples share every direction, and the image stays the map's radiance.
    let balls = vec![
        white(Vec3::new(-0.6, 0.0, 0.0), 2.0),
        white(Vec3::new(0.7, 0.2, 0.0), 1.8),
    ];
    let mut scene = scene(balls, 0.0, 9);
    let texels = vec![Vec3::splat(0.5); 32 * 16];
    let map = metaray::light::environment::EnvironmentMap::new(32, 16, texels, "grey.exr".as_ref());
    scene.background = Background::Map(std::sync::Arc::new(map.unwrap()));
    let pixels = render(&scene, 16, 64);
    let mean = pixels.iter().map(|p| p.x as f64).sum::<f64>() / pixels.len() as f64;
    assert!((mean - 0.5).abs() < 2e-3, "mean {mean}");
}

fn material(scene: &mut Scene, kind: metaray::scene::MaterialKind, roughness: f32) {
    scene.material.kind = kind;
    scene.material.roughness = roughness;
    scene.material.ior = kind.default_ior();
}

#[test]
fn plastic_and_metal_never_return_more_than_they_receive() {
    use metaray::scene::MaterialKind::{Metal, Plastic};
    let balls = vec![
        white(Vec3::new(-0.6, 0.0, 0.0), 2.0),
        white(Vec3::new(0.7, 0.2, 0.0), 1.8),
    ];
    let mask = {
        let scene = scene(balls.clone(), 1.0, 5);
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let settings = RenderSettings {
            width: W,
            height: H,
            spp: 1,
            max_depth: 1,
            aov: Some(metaray::frame::Aov::Mask),
            denoise: false,
            guides: false,
        };
        let frame = CpuBackend.render_frame(&scene, &bvh, &settings, &|_| {});
        let FrameImage::Mask(mask) = frame.unwrap().image else {
            panic!("a mask")
        };
        mask
    };
    assert!(mask.iter().filter(|&&m| m == 255).count() > 200);
    // (GGX's single scattering loses what it reflects below the horizon: at roughness 0.8,
    // α = 0.64, about 45 % at normal incidence.)
    for (kind, roughness, least) in [
        (Metal, 0.0, 0.9999),
        (Metal, 0.3, 0.9),
        (Metal, 0.8, 0.5),
        (Plastic, 0.0, 0.8),
        (Plastic, 0.4, 0.8),
    ] {
        let mut furnace = scene(balls.clone(), 1.0, 5);
        material(&mut furnace, kind, roughness);
        let pixels = render(&furnace, 16, 64);
        let mean = pixels.iter().map(|p| p.x as f64).sum::<f64>() / pixels.len() as f64;
        let on_ball: Vec<f32> = pixels
            .iter()
            .zip(&mask)
            .filter(|(_, &m)| m == 255)
            .map(|(p, _)| p.x)
            .collect();
        let ball_mean = on_ball.iter().sum::<f32>() / on_ball.len().max(1) as f32;
        assert!(
            mean <= 1.0 + 1e-3 && ball_mean <= 1.0 + 1e-3,
            "{kind:?} {roughness}: the furnace's mean {mean}, the balls' {ball_mean}"
        );
        assert!(
            ball_mean >= least as f32,
            "{kind:?} {roughness}: the balls return only {ball_mean}"
        );
    }
}

#[test]
fn the_error_falls_as_the_samples_grow() {
    // RMSE · √spp against a 4 096-spp image does not grow from 16 to 1 024 spp: the estimator
    // converges at least as fast as independent samples (faster, with Sobol points).
    let balls = vec![
        Ball::new(Vec3::new(-0.6, 0.0, 0.0), 2.0, 1.0).with_color([0.8, 0.4, 0.2]),
        Ball::new(Vec3::new(0.7, 0.2, 0.0), 1.8, 1.0).with_color([0.3, 0.6, 0.9]),
    ];
    let mut lit = scene(balls, 0.3, 1);
    material(&mut lit, metaray::scene::MaterialKind::Plastic, 0.3);
    lit.sphere_lights = vec![metaray::scene::SphereLight {
        center: Vec3::new(3.0, 4.0, 3.0),
        radius: 1.0,
        radiance: Vec3::splat(6.0),
    }];
    let reference = render(&lit, 4096, 8);
    let mut scaled = Vec::new();
    for spp in [16, 64, 256, 1024] {
        let image = render(&lit, spp, 8);
        let mse = image
            .iter()
            .zip(&reference)
            .map(|(a, b)| ((*a - *b).length_squared() / 3.0) as f64)
            .sum::<f64>()
            / image.len() as f64;
        scaled.push(mse.sqrt() * f64::from(spp).sqrt());
    }
    for pair in scaled.windows(2) {
        assert!(
            pair[1] <= pair[0] * 1.1,
            "RMSE·√spp over 16…1024 spp: {scaled:?}"
        );
    }
}

fn render_aov(scene: &Scene, spp: u32, aov: metaray::frame::Aov) -> FrameImage {
    let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
    let settings = RenderSettings {
        width: W,
        height: H,
        spp,
        max_depth: 1,
        aov: Some(aov),
        denoise: false,
        guides: false,
    };
    CpuBackend
        .render_frame(scene, &bvh, &settings, &|_| {})
        .unwrap()
        .image
}

#[test]
fn ambient_occlusion_under_a_ball_is_one_minus_its_cone() {
    // Cosine-weighted directions from a floor point meet a sphere of radius r whose centre is
    // d straight above in the fraction sin²θ = (r/d)² of the cone it fills.
    let (d, support) = (2.0, 1.6);
    let r = surface_radius(support);
    let ball = Ball::new(Vec3::new(0.0, d, 0.0), support, 1.0);
    let mut scene = floor_scene(0.5, 3);
    scene.balls = vec![ball];
    scene.ao_distance = Some(10.0);
    // From the side and above, past the ball, onto the floor point under it.
    scene.camera = Camera {
        position: Vec3::new(2.0, 3.0, 0.0),
        look_at: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_degrees: 6.0,
    };
    let FrameImage::Ao(ao) = render_aov(&scene, 1024, metaray::frame::Aov::Ao) else {
        panic!("an ao buffer")
    };
    let centre = ao[((H / 2) * W + W / 2) as usize];
    let expected = 1.0 - (r / d).powi(2);
    assert!(
        (centre - expected).abs() < 0.01,
        "ao {centre} under the ball against 1 − (r/d)² = {expected}"
    );
    // Within a short reach nothing occludes the floor there.
    scene.ao_distance = Some(0.5);
    let FrameImage::Ao(ao) = render_aov(&scene, 64, metaray::frame::Aov::Ao) else {
        panic!("an ao buffer")
    };
    assert_eq!(ao[((H / 2) * W + W / 2) as usize], 1.0);
}

#[test]
fn the_albedo_buffer_is_the_first_hits_colour() {
    let ball = Ball::new(Vec3::ZERO, 2.0, 1.0).with_color([0.25, 0.5, 0.75]);
    let mut scene = scene(vec![ball], 1.0, 0);
    scene.ground = Some(floor(0.3));
    scene.ground.as_mut().unwrap().height = -3.0;
    let FrameImage::Albedo(albedo) = render_aov(&scene, 4, metaray::frame::Aov::Albedo) else {
        panic!("an albedo buffer")
    };
    let centre = albedo[((H / 2) * W + W / 2) as usize];
    assert!(
        (centre - Vec3::new(0.25, 0.5, 0.75)).abs().max_element() < 1e-6,
        "{centre}"
    );
    let bottom = albedo[((H - 1) * W + W / 2) as usize];
    assert!(
        (bottom - Vec3::splat(0.3)).abs().max_element() < 1e-6,
        "{bottom}"
    );
    let top = albedo[(W / 2) as usize];
    assert_eq!(top, Vec3::ZERO, "the sky has no albedo");
    glass(&mut scene, 1.5, Vec3::ONE);
    let FrameImage::Albedo(albedo) = render_aov(&scene, 4, metaray::frame::Aov::Albedo) else {
        panic!("an albedo buffer")
    };
    assert_eq!(
        albedo[((H / 2) * W + W / 2) as usize],
        Vec3::ONE,
        "glass is white"
    );
}

#[test]
fn a_glossy_floor_reflects_no_more_than_arrives() {
    // A white floor under a white environment of 1: its diffuse half returns the albedo, its
    // mirror half all (smooth) or a little less (rough: GGX's single scattering).
    let mut scene = floor_scene(1.0, 6);
    scene.background = Background::Constant(Vec3::ONE);
    for (roughness, least) in [(0.0, 0.9999), (0.5, 0.9)] {
        let ground = scene.ground.as_mut().unwrap();
        ground.mirror = 0.5;
        ground.mirror_roughness = roughness;
        let pixels = render(&scene, 32, 16);
        let mean = pixels.iter().map(|p| p.x).sum::<f32>() / pixels.len() as f32;
        assert!(
            mean <= 1.0 + 1e-3 && mean >= least,
            "roughness {roughness}: {mean}"
        );
    }
}

#[test]
fn the_clamp_spares_direct_light_and_caps_the_rest() {
    // A convex grey ball under a sky: every contribution comes after one bounce, untouched.
    let ball = Ball::new(Vec3::ZERO, 2.0, 1.0).with_color([0.25, 0.5, 0.75]);
    let mut grey = scene(vec![ball], 2.0, 7);
    grey.indirect_clamp = Some(0.01);
    let pixels = render(&grey, 1, 8);
    assert!(pixels
        .iter()
        .all(|p| *p == Vec3::splat(2.0)
            || (*p - Vec3::new(0.5, 1.0, 1.5)).abs().max_element() < 1e-4));
    // Clear glass: the sky seen through it comes after two crossings, capped at 0.1.
    let mut clear = scene(vec![white(Vec3::ZERO, 2.0)], 0.5, 3);
    glass(&mut clear, 1.5, Vec3::ZERO);
    clear.indirect_clamp = Some(0.1);
    let pixels = render(&clear, 4, 16);
    let centre = pixels[((H / 2) * W + W / 2) as usize];
    // Straight through: reflection F₀ = 4 % of 0.5 directly (0.02), and what crosses twice
    // (about 92 %) capped at 0.1 from the sky's 0.5: about 0.11, where no clamp gives about 0.5
    // and a black pixel 0.
    assert!(centre.x > 0.08 && centre.x < 0.2, "{centre}");
}

#[test]
fn rough_glass_under_a_map_matches_it_under_a_constant_sky() {
    // The same constant radiance as a background (found by BSDF samples alone) and as a map
    // (light samples weighed against BSDF samples): light through rough glass, which shadow
    // rays cannot follow, must come out the same.
    let balls = vec![white(Vec3::ZERO, 2.0)];
    let mut sky = scene(balls, 0.5, 2);
    material(&mut sky, metaray::scene::MaterialKind::Glass, 0.4);
    let mut map = sky.clone();
    let texels = vec![Vec3::splat(0.5); 32 * 16];
    let grey =
        metaray::light::environment::EnvironmentMap::new(32, 16, texels, "grey.exr".as_ref());
    map.background = Background::Map(std::sync::Arc::new(grey.unwrap()));
    let mean =
        |pixels: Vec<Vec3>| pixels.iter().map(|p| p.x as f64).sum::<f64>() / pixels.len() as f64;
    let (a, b) = (mean(render(&sky, 32, 32)), mean(render(&map, 32, 32)));
    assert!((a - b).abs() < 3e-3, "constant sky {a}, constant map {b}");
}

/// Light through rough glass from a small sphere light equals that from a point light of the
/// same power (intensity = radiance · π r²): the light's own sphere must not shadow the shadow
/// rays that leave through the far side of the surface, whatever the shading offset.
#[test]
fn a_small_sphere_light_through_rough_glass_matches_a_point_light() {
    use metaray::scene::{MaterialKind, SphereLight};
    let mut point = scene(vec![white(Vec3::ZERO, 2.0)], 0.0, 5);
    material(&mut point, MaterialKind::Glass, 0.5);
    point.material.ior = 1.5;
    point.material.absorption = Vec3::ZERO;
    let position = Vec3::new(-1.0, 6.0, 1.0);
    let (radius, radiance) = (0.02f32, 2000.0f32);
    let mut sphere = point.clone();
    point.lights = vec![PointLight {
        position,
        intensity: Vec3::splat(radiance * std::f32::consts::PI * radius * radius),
    }];
    sphere.sphere_lights = vec![SphereLight {
        center: position,
        radius,
        radiance: Vec3::splat(radiance),
    }];
    let mean = |p: Vec<Vec3>| p.iter().map(|c| c.x as f64).sum::<f64>() / p.len() as f64;
    let (a, b) = (mean(render(&point, 256, 6)), mean(render(&sphere, 256, 6)));
    assert!(a > 0.0, "the point light lit nothing");
    assert!(
        (b / a - 1.0).abs() < 0.03,
        "point light {a}, sphere light {b}: {:.1} % apart",
        (b / a - 1.0) * 100.0
    );
}

/// A sphere light too small or too far for its density's square in f32 (1e19 and more) gives no
/// NaN pixels, and the picture it lights is the one a reasonable light of the same power
/// gives: the MIS weights are formed from the densities' ratio there.
#[test]
fn tiny_and_far_sphere_lights_give_no_nan() {
    use metaray::scene::SphereLight;
    let base = scene(vec![white(Vec3::ZERO, 1.5)], 0.1, 5);
    let lit = |center: Vec3, radius: f32, radiance: f32| {
        let mut scene = base.clone();
        scene.sphere_lights = vec![SphereLight {
            center,
            radius,
            radiance: Vec3::splat(radiance),
        }];
        render(&scene, 4, 3)
    };
    // The same power seen from the balls: radiance × radius² fixed.
    let reference = lit(Vec3::new(0.0, 8.0, 0.0), 0.1, 1.0);
    for (center, radius, radiance) in [
        (Vec3::new(0.0, 8.0, 0.0), 1e-9, 1e16),
        (Vec3::new(0.0, 8.0, 0.0), 1e-8, 1e14),
        (Vec3::new(0.0, 8e9, 0.0), 1e8, 1.0),
    ] {
        let pixels = lit(center, radius, radiance);
        let bad = pixels.iter().filter(|p| !p.is_finite()).count();
        assert_eq!(
            bad, 0,
            "radius {radius} at {center}: {bad} pixels not finite"
        );
        let mean = |p: &[Vec3]| p.iter().map(|c| c.x).sum::<f32>() / p.len() as f32;
        let (got, expected) = (mean(&pixels), mean(&reference));
        assert!(
            (got - expected).abs() <= 0.05 * expected,
            "radius {radius} at {center}: mean {got} against {expected}"
        );
    }
}

/// Many sphere lights: one is drawn per vertex by its power, so the rays a frame traces do not
/// grow with their number (each light's own shadow ray, the first way, made 300 lights take
/// 0.3 s and 10 000 more than a minute at 32×24), and the floor they light is the sum of what
/// each lights alone (the draw is unbiased, the black light never drawn).
#[test]
fn many_sphere_lights_cost_one_sample_a_vertex_and_add_up() {
    use metaray::scene::SphereLight;
    // Above the camera, out of its sight, small and a metre apart: no light hides the floor
    // from the camera or another light from the floor, so the lights' sum is exact.
    let lights: Vec<SphereLight> = (0..6)
        .map(|k| SphereLight {
            center: Vec3::new(-2.5 + k as f32, 7.0, -0.4 + 0.3 * k as f32),
            radius: [0.1, 0.15, 0.2][k % 3],
            radiance: [
                Vec3::splat(300.0),
                Vec3::new(400.0, 150.0, 60.0),
                Vec3::ZERO,
            ][k % 3],
        })
        .collect();
    let lit = |lights: Vec<SphereLight>, spp: u32| {
        let mut scene = floor_scene(0.6, 9);
        scene.sphere_lights = lights;
        let bvh = scene.build_bvh(&BuildParams::fast()).unwrap();
        let settings = RenderSettings {
            width: W,
            height: H,
            spp,
            max_depth: 1,
            aov: None,
            denoise: false,
            guides: false,
        };
        let frame = CpuBackend
            .render_frame(&scene, &bvh, &settings, &|_| {})
            .unwrap();
        let FrameImage::Shaded(pixels) = frame.image else {
            panic!("a shaded frame")
        };
        (pixels, frame.counts.rays)
    };
    let (together, rays_together) = lit(lights.clone(), 512);
    let mut sum = vec![Vec3::ZERO; together.len()];
    let mut rays_alone = Vec::new();
    for light in &lights {
        let (alone, rays) = lit(vec![*light], 512);
        rays_alone.push(rays);
        for (s, a) in sum.iter_mut().zip(alone) {
            *s += a;
        }
    }
    let most_alone = *rays_alone.iter().max().unwrap();
    assert!(
        rays_together <= most_alone + most_alone / 10,
        "{rays_together} rays for six lights, at most {most_alone} for one"
    );
    let mean = |p: &[Vec3]| p.iter().map(|c| c.x + c.y + c.z).sum::<f32>() / p.len() as f32;
    let (got, expected) = (mean(&together), mean(&sum));
    assert!(
        (got - expected).abs() <= 0.02 * expected,
        "six lights give {got}, the sum of each alone {expected}"
    );
    assert!(together.iter().all(|p| p.is_finite()));
}
