//! What is rendered: balls, kernel and threshold, camera, lights, material, ground, background;
//! and the built-in demo scenes after the paper's figures ([`demo`]).

pub mod demo;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::geometry::Aabb;
use crate::kernel::Kernel;
pub use crate::light::{PointLight, SphereLight};
use crate::model::{validate_threshold, Ball};
pub use demo::{
    animate_swirl, demo_bounds, demo_seed, swirl_ball_at, swirl_parameters, swirling_clusters,
    Demo, SwirlBall, DRIFT_AMPLITUDE,
};
use glam::Vec3;

/// The metaballs' surface material; the diffuse color comes from the balls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Weight of the Blinn–Phong highlight.
    pub specular: f32,
    /// Blinn–Phong exponent.
    pub shininess: f32,
    /// Mirror reflectance in [0, 1].
    pub mirror: f32,
    /// Fraction of light refracted through the surface, in [0, 1]; 0 disables refraction.
    pub transparency: f32,
    /// Index of refraction used when `transparency > 0` (Fresnel by Schlick's approximation).
    pub ior: f32,
    /// Ambient term, so that shadowed parts are not black.
    pub ambient: f32,
    /// How the balls scatter under the path integrator.
    pub kind: MaterialKind,
    /// Beer–Lambert absorption per unit length inside [`MaterialKind::Glass`] (linear RGB).
    pub absorption: Vec3,
    /// Microfacet roughness of plastic, metal and glass under the path integrator (GGX
    /// α = roughness²; 0 is smooth).
    pub roughness: f32,
}

/// How the balls scatter under the path integrator (Whitted shading uses the numbers of
/// [`Material`] instead).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MaterialKind {
    /// Lambertian, the balls' colours as albedo.
    #[default]
    Diffuse,
    /// A dielectric of index `ior`, smooth or rough: Fresnel reflection and refraction,
    /// absorbing along its inside by `absorption`.
    Glass,
    /// The balls' colours under a dielectric coat of index `ior`, smooth or rough.
    Plastic,
    /// A conductor whose normal-incidence reflectance is the balls' colour, smooth (a mirror)
    /// or rough.
    Metal,
}

impl Material {
    /// The GGX α of its microfacets under the path integrator (`roughness`²).
    pub fn alpha(&self) -> f32 {
        crate::shading::bsdf::alpha_of(self.roughness)
    }
}

impl Material {
    /// Whether rays refract into the blobs and run inside them: Whitted's transparency or the
    /// path tracer's glass.
    pub fn refracts(&self) -> bool {
        self.transparency > 0.0 || self.kind == MaterialKind::Glass
    }
}

impl MaterialKind {
    /// The names of the `material` setting, in the order of the variants.
    pub const NAMES: [&'static str; 4] = ["diffuse", "glass", "plastic", "metal"];

    /// The kind of a name.
    pub fn from_name(name: &str) -> Option<MaterialKind> {
        match name {
            "diffuse" => Some(MaterialKind::Diffuse),
            "glass" => Some(MaterialKind::Glass),
            "plastic" => Some(MaterialKind::Plastic),
            "metal" => Some(MaterialKind::Metal),
            _ => None,
        }
    }

    /// The index of refraction a path-traced material takes when the scene gives none: water's
    /// for glass, a typical varnish's for plastic.
    pub fn default_ior(self) -> f32 {
        match self {
            MaterialKind::Plastic => 1.5,
            _ => 1.33,
        }
    }
}

impl Default for Material {
    fn default() -> Self {
        Material {
            specular: 0.5,
            shininess: 60.0,
            mirror: 0.35,
            transparency: 0.0,
            ior: 1.33,
            ambient: 0.12,
            kind: MaterialKind::Diffuse,
            absorption: Vec3::ZERO,
            roughness: 0.0,
        }
    }
}

/// A checkered ground plane `y = height`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    /// Height of the plane.
    pub height: f32,
    /// Edge length of one check.
    pub check_size: f32,
    /// The two check colors (linear RGB).
    pub colors: [Vec3; 2],
    /// Mirror reflectance of the ground.
    pub mirror: f32,
    /// Under the path integrator, the roughness of the ground's mirror lobe (GGX α =
    /// roughness²; 0 is a perfect mirror).
    pub mirror_roughness: f32,
}

impl Ground {
    /// The GGX α of its mirror lobe (`mirror_roughness`²).
    pub fn mirror_alpha(&self) -> f32 {
        crate::shading::bsdf::alpha_of(self.mirror_roughness)
    }

    /// Checks scaled to the scene's size.
    pub fn at(height: f32, scene_size: f32) -> Ground {
        Ground {
            height,
            check_size: (scene_size / 6.0).max(1e-3),
            colors: [Vec3::new(0.75, 0.75, 0.72), Vec3::new(0.25, 0.27, 0.3)],
            mirror: 0.15,
            mirror_roughness: 0.0,
        }
    }

    /// The plane's normal on the side of `from` (the ground is seen from below too).
    pub fn normal_towards(&self, from: Vec3) -> Vec3 {
        if from.y >= self.height {
            Vec3::Y
        } else {
            Vec3::NEG_Y
        }
    }

    /// The checker's color at `p` on the plane.
    pub fn color_at(&self, p: Vec3) -> Vec3 {
        let cell = (p.x / self.check_size).floor() as i64 + (p.z / self.check_size).floor() as i64;
        self.colors[cell.rem_euclid(2) as usize]
    }
}

/// What a ray that leaves the scene sees.
#[derive(Clone, Debug, PartialEq)]
pub enum Background {
    /// A vertical gradient from `horizon` to `zenith` (below the horizon: `horizon`).
    Sky {
        /// Color at the horizon.
        horizon: Vec3,
        /// Color straight up.
        zenith: Vec3,
    },
    /// One color everywhere.
    Constant(Vec3),
    /// An equirectangular image, y up (under the path integrator it is sampled by its
    /// luminance).
    Map(std::sync::Arc<crate::light::environment::EnvironmentMap>),
}

impl Default for Background {
    fn default() -> Self {
        Background::Sky {
            horizon: Vec3::new(0.85, 0.9, 1.0),
            zenith: Vec3::new(0.25, 0.45, 0.85),
        }
    }
}

impl Background {
    /// Radiance seen along `direction`.
    pub fn radiance(&self, direction: Vec3) -> Vec3 {
        match self {
            Background::Constant(c) => *c,
            Background::Sky { horizon, zenith } => {
                horizon.lerp(*zenith, direction.y.clamp(0.0, 1.0))
            }
            Background::Map(map) => map.radiance(direction),
        }
    }
}

/// Which integrator renders the scene, and the seed of its samples: an entry of the
/// registry, [`crate::integrator::INTEGRATORS`], which also gives its name, its estimator and
/// what it renders ([`crate::integrator::IntegratorSpec`]). The default is the registry's first,
/// Whitted ray tracing (the paper's look).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Integrator {
    /// Its place in the registry.
    pub(crate) index: usize,
    /// Seed of the sample sequence (under integrators whose samples are random).
    pub seed: u32,
}

/// A complete scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The metaballs.
    pub balls: Vec<Ball>,
    /// Empty when every ball is a sphere; else each ball's ellipsoid map
    /// ([`crate::model::BallSet`]).
    pub shapes: Vec<crate::model::Ellipsoid>,
    /// Empty for a still frame; else each ball's displacement over the open shutter (motion
    /// blur), the ball's center being where it is at the shutter's centre
    /// ([`crate::bvh::motion`]).
    pub motion: Vec<Vec3>,
    /// Their falloff function.
    pub kernel: Kernel,
    /// Iso-value of the surface (> 0).
    pub threshold: f32,
    /// The view.
    pub camera: Camera,
    /// Under a shutter, the camera when it opens and when it closes (a keyframed camera's
    /// motion, which the samples' times blur between); `None`: the camera holds still.
    pub camera_shutter: Option<[Camera; 2]>,
    /// A thin lens before the camera's pinhole (the path integrator's depth of field).
    pub lens: crate::camera::Lens,
    /// Under the path integrator, the most any channel of light found after two or more
    /// scattering events may add to a sample (`None`: no clamp). Biased: it trades caustics'
    /// energy for quiet pictures, as Cycles' "clamp indirect" does.
    pub indirect_clamp: Option<f32>,
    /// Under the whitted integrator, the least weight in the pixel of a traced mirror or
    /// refraction ray (POV-Ray's `adc_bailout`; 0: every ray to the depth limit).
    pub min_ray_weight: f32,
    /// How far the `ao` buffer looks for occluders; `None`: four times the mean support
    /// radius ([`Scene::ao_distance`]).
    pub ao_distance: Option<f32>,
    /// Point lights.
    pub lights: Vec<PointLight>,
    /// Sphere lights (the path integrator's).
    pub sphere_lights: Vec<SphereLight>,
    /// Material of the metaballs.
    pub material: Material,
    /// Optional ground plane.
    pub ground: Option<Ground>,
    /// What rays escaping the scene see (under the path integrator, the environment's
    /// radiance).
    pub background: Background,
    /// How light is simulated.
    pub integrator: Integrator,
}

/// The default [`Scene::min_ray_weight`]: POV-Ray's default `adc_bailout`, one level of an
/// 8-bit pixel.
pub const MIN_RAY_WEIGHT: f32 = 1.0 / 255.0;

impl Scene {
    /// A scene around `balls` with a framing camera, two lights above the front, and a ground
    /// plane just under the lowest support.
    pub fn around(balls: Vec<Ball>, kernel: Kernel, threshold: f32, aspect: f32) -> Scene {
        let bounds = support_bounds(&balls);
        let (bounds, size) = if bounds.is_empty() {
            (Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0)), 2.0)
        } else {
            (bounds, bounds.diagonal().max(1e-3))
        };
        let camera = if balls.is_empty() {
            Camera::framing(&bounds, aspect)
        } else {
            Camera::framing(&framing_bounds(&balls), aspect)
        };
        Scene {
            lights: default_lights(&bounds),
            sphere_lights: Vec::new(),
            camera,
            camera_shutter: None,
            lens: crate::camera::Lens::default(),
            ao_distance: None,
            indirect_clamp: None,
            min_ray_weight: MIN_RAY_WEIGHT,
            ground: Some(Ground::at(bounds.min.y, size)),
            balls,
            shapes: Vec::new(),
            motion: Vec::new(),
            kernel,
            threshold,
            material: Material::default(),
            background: Background::default(),
            integrator: Integrator::default(),
        }
    }

    /// The thin lens's distance to the plane in focus: the lens's, else the camera's distance
    /// to `look_at`.
    pub fn focus_distance(&self) -> f32 {
        self.lens
            .focus_distance
            .unwrap_or_else(|| (self.camera.look_at - self.camera.position).length())
    }

    /// How far the `ao` buffer looks for occluders: the scene's, else four times the balls'
    /// mean support radius (1 without balls).
    pub fn ao_distance(&self) -> f32 {
        self.ao_distance.unwrap_or_else(|| {
            if self.balls.is_empty() {
                return 1.0;
            }
            let sum: f64 = self.balls.iter().map(|b| f64::from(b.support_radius)).sum();
            (4.0 * sum / self.balls.len() as f64) as f32
        })
    }

    /// Builds this frame's BVH over the scene's balls, kernel and threshold.
    pub fn build_bvh(&self, params: &crate::bvh::BuildParams) -> Result<crate::bvh::Bvh> {
        if !self.motion.is_empty() {
            return crate::bvh::build_moving(
                self.balls.clone(),
                self.shapes.clone(),
                self.motion.clone(),
                self.kernel,
                self.threshold,
                params,
            );
        }
        crate::bvh::build_shaped(
            self.balls.clone(),
            self.shapes.clone(),
            self.kernel,
            self.threshold,
            params,
        )
    }

    /// Refuses scenes that cannot be rendered, naming the offending value.
    pub fn validate(&self) -> Result<()> {
        validate_threshold(self.threshold)?;
        crate::model::validate_balls(&self.balls)?;
        crate::model::validate_shapes(&self.balls, &self.shapes)?;
        self.camera.validate()?;
        for camera in self.camera_shutter.iter().flatten() {
            camera.validate()?;
        }
        for light in &self.lights {
            if !light.position.is_finite() || !light.intensity.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "light".into(),
                    value: format!("{}", light.position),
                    reason: "must be finite".into(),
                });
            }
        }
        for light in &self.sphere_lights {
            if !(light.center.is_finite()
                && light.radius.is_finite()
                && light.radius > 0.0
                && light.radiance.is_finite()
                && light.radiance.min_element() >= 0.0)
            {
                return Err(Error::InvalidParameter {
                    name: "sphere light".into(),
                    value: format!("{} radius {}", light.center, light.radius),
                    reason: "needs a finite centre, a radius > 0 and a finite radiance ≥ 0".into(),
                });
            }
        }
        if let Some(ground) = &self.ground {
            if !ground.height.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "ground".into(),
                    value: ground.height.to_string(),
                    reason: "must be finite".into(),
                });
            }
        }
        Ok(())
    }
}

/// The box a default camera frames: each center ± 0.6 of its support radius. A lone ball's
/// surface lies at 0.54 R for the default threshold, and supports reach well past the surface,
/// so framing the supports would leave the blobs small in the picture.
pub fn framing_bounds(balls: &[Ball]) -> Aabb {
    balls.iter().fold(Aabb::EMPTY, |acc, b| {
        acc.union(&Aabb::around_sphere(b.center(), 0.6 * b.support_radius))
    })
}

/// Box around all supports (empty without balls).
pub fn support_bounds(balls: &[Ball]) -> Aabb {
    balls.iter().fold(Aabb::EMPTY, |acc, b| {
        acc.union(&Aabb::around_sphere(b.center(), b.support_radius))
    })
}

/// A key light up and to the right of the camera side, and a dimmer fill light on the left.
pub fn default_lights(bounds: &Aabb) -> Vec<PointLight> {
    let center = bounds.center();
    let size = bounds.diagonal().max(1.0);
    vec![
        PointLight {
            position: center + Vec3::new(0.6, 1.2, 0.9) * size,
            intensity: Vec3::splat(0.8),
        },
        PointLight {
            position: center + Vec3::new(-1.0, 0.8, 0.4) * size,
            intensity: Vec3::splat(0.3),
        },
    ]
}
