//! One render job: where the balls come from, how every frame looks, and which frames.
//!
//! ```text
//!  SceneFile ──┐                       ┌─ Source: demo over time | particle file | sequence | balls
//!              ├─ RenderJob::resolve ──┼─ Look: kernel, lights, ground, sky, the scene's numbers
//!  Settings  ──┘  (validation; where   ├─ CameraTrack: source framing + fields | keyframes
//!  (caller's)     each value came from)├─ RenderSettings, BuildParams, frames (number, time)
//!                                      └─ on_error, exr_layers, pipeline
//! ```
//!
//! The frame loop that runs a job is [`crate::backend::run_frames`]. Frame n of a job is the
//! same image, bit for bit on the CPU, as a one-frame job at frame n's time: every frame is the
//! job's template scene (resolved once, from the first frame's balls) around that frame's
//! balls, with that frame's camera.

mod camera_track;
mod lighting;
mod resolve;
mod shutter;
mod sph;

pub use camera_track::CameraTrack;
pub use resolve::shown;
pub use resolve::{MAX_FPS, MIN_FPS, PATH_MAX_DEPTH};
pub use shutter::{Shutter, ShutterPosition};
pub use sph::{rest_field, MAX_SMOOTHING_LENGTH};

use crate::bvh::BuildParams;
use crate::error::{Error, Result, SettingOrigin};
use crate::frame::RenderSettings;
use crate::input::with_memory_budget;
use crate::kernel::Kernel;
use crate::model::anisotropy::{PassProgress, Watch};
use crate::model::{Ball, BallSet};
use crate::particles::{BallOptions, Format};
use crate::scene::{
    animate_swirl, support_bounds, Background, Demo, Ground, PointLight, Scene, SphereLight,
};
use crate::sequence::InputSequence;
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The values a caller sets over a scene file's: flags, keywords (see [`crate::settings`]).
pub type Overrides = crate::settings::Settings;

/// Where a job's balls come from.
#[derive(Clone, Debug)]
pub enum Source {
    /// A built-in demo; frame n shows its motion at time n / fps.
    Demo(Demo),
    /// Numbered particle files, one per frame.
    Sequence(InputSequence),
    /// A ParaView collection (`.pvd`): its datasets in timestep order are frames 0, 1, …, each
    /// at its timestep's time.
    Collection(PathBuf),
    /// One file of several frames (a LAMMPS dump's timesteps, an XYZ trajectory): part k is
    /// frame k, at the time the file gives it.
    Trajectory(PathBuf, Vec<crate::particles::FilePart>),
    /// Balls given directly, or one particle file's, read when the job is resolved (so that a
    /// bad file is refused before any work; the frame keeps the file's name).
    Balls(BallSet),
}

/// What a missing or corrupt input frame does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnError {
    /// End the job with that frame's error (the frames written stay).
    Stop,
    /// Report the frame and go on.
    Skip,
}

impl OnError {
    /// The policy of a name.
    pub fn from_name(name: &str) -> Option<OnError> {
        match name {
            "stop" => Some(OnError::Stop),
            "skip" => Some(OnError::Skip),
            _ => None,
        }
    }
}

/// A ground plane choice over the source's default.
#[derive(Clone, Debug, PartialEq)]
pub enum GroundChoice {
    /// The source's ground (a demo's, or one under the lowest support).
    Source,
    /// None.
    Off,
    /// The source's ground (or a new one) with these fields replaced.
    Plane {
        /// Height (y up).
        height: Option<f32>,
        /// Checker cell size.
        check_size: Option<f32>,
        /// The two checker colors.
        colors: Option<[Vec3; 2]>,
        /// Reflectance.
        mirror: Option<f32>,
        /// The mirror's roughness (path).
        roughness: Option<f32>,
    },
}

/// How every frame looks beyond its balls: what the job sets over the source's default scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Look {
    /// Falloff kernel.
    pub kernel: Option<Kernel>,
    /// Lights replacing the source's (point and sphere lights together).
    pub lights: Option<(Vec<PointLight>, Vec<SphereLight>)>,
    /// The environment (a constant radiance or a map) replacing the background.
    pub environment: Option<Background>,
    /// Ground plane.
    pub ground: GroundChoice,
    /// Constant background.
    pub background: Option<Vec3>,
    /// Sky color at the horizon.
    pub horizon: Option<Vec3>,
    /// Sky color at the zenith.
    pub zenith: Option<Vec3>,
    /// The scene's values the job sets as they are (the threshold, the material's), by setting
    /// name: each entry's [`crate::settings::Spec::scene`] (a number) or
    /// [`crate::settings::Spec::sets`] (another type) says which field.
    pub scene_values: Vec<(crate::settings::Name, toml::Value)>,
    /// One color for every ball.
    pub ball_color: Option<[f32; 3]>,
    /// Under SPH units with volume weights: each frame's balls weighed by their volumes
    /// ([`SphVolume`]).
    pub sph_volume: Option<SphVolume>,
    /// Yu & Turk's anisotropic kernels, made each frame for spherical balls.
    pub anisotropy: Option<crate::model::anisotropy::AnisotropyParams>,
    /// How light is simulated.
    pub integrator: crate::scene::Integrator,
    /// The thin lens (depth of field under the path integrator).
    pub lens: crate::camera::Lens,
    /// How far the `ao` buffer looks for occluders (`None`: the scene's default).
    pub ao_distance: Option<f32>,
    /// The path integrator's clamp of indirect light.
    pub indirect_clamp: Option<f32>,
    /// The least weight of a traced whitted ray.
    pub min_ray_weight: f32,
}

/// splashsurf's level set on the job's kernel: particle i weighs m/ρᵢ, with ρᵢ its SPH density
/// from the particles within its support (itself included), so that the field is
/// Σᵢ W(x − xᵢ) / Σⱼ W(xᵢ − xⱼ), the mass and the kernel's normalisation cancelling. In units of
/// the rest field, as the threshold is: a particle in the bulk at rest keeps its strength.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphVolume {
    /// The kernel the densities are summed with (the surface's).
    pub kernel: Kernel,
    /// The kernel sum of a particle in the bulk at rest ([`rest_field`]).
    pub rest_field: f32,
}

impl SphVolume {
    /// Scales each ball's strength by rest_field / Σⱼ K(|xᵢ − xⱼ|²/R²).
    pub fn weigh(&self, balls: &mut [Ball], watch: Watch) -> Result<()> {
        let sums = crate::model::anisotropy::kernel_sums(balls, self.kernel, watch)?;
        // A particle's own term bounds its sum from below (a crowd's sample may miss it).
        let own = self.kernel.value(0.0);
        for (ball, sum) in balls.iter_mut().zip(sums) {
            ball.strength *= self.rest_field / sum.max(own);
        }
        Ok(())
    }
}

impl Look {
    /// The number the job sets for setting `name` in the scene (`None`: the source's).
    pub fn number(&self, name: crate::settings::Name) -> Option<f32> {
        let (_, value) = self.scene_values.iter().find(|(n, _)| *n == name)?;
        value
            .as_float()
            .or(value.as_integer().map(|i| i as f64))
            .map(|v| v as f32)
    }
}

/// One frame of a job.
#[derive(Clone, Debug, PartialEq)]
pub struct JobFrame {
    /// Its number (outputs are named by it).
    pub number: u32,
    /// Animation time in seconds (a demo's motion).
    pub time: f32,
    /// The (fractional) frame at which keyframed cameras are taken.
    pub camera_frame: f32,
    /// For files and sequences, the file of this frame; `None` when a sequence has no file for it.
    pub file: Option<PathBuf>,
}

/// A resolved render job (see the module documentation).
#[derive(Clone, Debug)]
pub struct RenderJob {
    /// Where the balls come from.
    pub source: Source,
    /// How particle files become balls.
    pub ball_options: BallOptions,
    /// The particle format, when the extension does not say.
    pub format: Option<Format>,
    /// What the job sets over the source's scene.
    pub look: Look,
    /// The camera of each frame.
    pub camera: CameraTrack,
    /// Image settings.
    pub settings: RenderSettings,
    /// BVH build preset.
    pub build: BuildParams,
    /// The frames, in order.
    pub frames: Vec<JobFrame>,
    /// True when frames were asked for (an animation or sequence), false for one frame.
    pub animated: bool,
    /// Frames per second of the animation clock.
    pub fps: f32,
    /// What a missing or corrupt input frame does.
    pub on_error: OnError,
    /// Motion blur's shutter (`None`: every frame is an instant).
    pub shutter: Option<Shutter>,
    /// Also render each frame's depth and normal passes (OpenEXR output).
    pub exr_layers: bool,
    /// Let a GPU build frame N+1 while it traces frame N (false: stages one after another).
    pub pipeline: bool,
    /// Where each setting that was set came from.
    pub origins: BTreeMap<&'static str, SettingOrigin>,
    /// The frame whose balls make the template (a sequence's first file, so that any range of
    /// it, rendered apart, frames the camera alike); `None`: the job's first readable frame.
    pub template_from: Option<JobFrame>,
    /// Set it to stop the job soon (within a row on the CPU); the loop then fails with
    /// [`Error::Cancelled`]. Shared by clones of the job.
    pub cancel: Arc<AtomicBool>,
    /// How far a frame's neighbour pass (SPH volumes, anisotropic kernels) has come, for a
    /// front end to show while it runs. Shared by clones of the job.
    pub pass_progress: Arc<PassProgress>,
}

impl RenderJob {
    /// A job animating `demo` with its own look (the benchmarks' and tests' job).
    pub fn of_demo(
        demo: Demo,
        frames: Vec<u32>,
        fps: f32,
        settings: RenderSettings,
        build: BuildParams,
    ) -> RenderJob {
        let overrides = Overrides {
            demo: Some(demo.name().into()),
            fps: Some(fps),
            ..Overrides::default()
        };
        let mut job = RenderJob::resolve(None, &overrides).expect("a demo's own job resolves");
        job.frames = frames
            .into_iter()
            .map(|n| JobFrame {
                number: n,
                time: n as f32 / fps,
                camera_frame: n as f32,
                file: None,
            })
            .collect();
        job.animated = true;
        job.settings = settings;
        job.build = build;
        job
    }

    /// The balls of `frame`: the demo's motion at its time (from `swirl`, the demo's motion
    /// parameters), its particle file read, or the given balls.
    pub fn balls_of(&self, frame: &JobFrame, swirl: &[crate::scene::SwirlBall]) -> Result<BallSet> {
        with_memory_budget(self.build.memory_budget_bytes, || {
            self.balls_of_within_budget(frame, swirl)
        })
    }

    fn balls_of_within_budget(
        &self,
        frame: &JobFrame,
        swirl: &[crate::scene::SwirlBall],
    ) -> Result<BallSet> {
        match &self.source {
            Source::Demo(_) => {
                let mut balls = BallSet::spheres(animate_swirl(swirl, frame.time));
                if let Some(shutter) = &self.shutter {
                    balls.velocities =
                        shutter.chord_velocities(frame.time, |t| animate_swirl(swirl, t));
                }
                Ok(balls)
            }
            Source::Balls(balls) => Ok(balls.clone()),
            Source::Trajectory(path, parts) => {
                let part = &parts[frame.number as usize];
                let particles = crate::particles::read_particles_part(path, self.format, part)?;
                crate::particles::to_ball_set(path, &particles, &self.ball_options)
            }
            Source::Sequence(_) | Source::Collection(_) => {
                let Some(path) = &frame.file else {
                    let expected = match &self.source {
                        Source::Sequence(s) => s.display().replace("{}", &frame.number.to_string()),
                        _ => String::new(),
                    };
                    return Err(Error::MissingFrame {
                        number: frame.number,
                        expected,
                    });
                };
                let particles = crate::particles::read_particles(path, self.format)?;
                match (&self.source, &self.shutter) {
                    (Source::Sequence(sequence), Some(shutter))
                        if self.ball_options.velocities == Some(None)
                            && !crate::particles::has_velocities(&particles) =>
                    {
                        self.balls_with_velocities_by_id(sequence, shutter, frame, path, &particles)
                    }
                    _ => crate::particles::to_ball_set(path, &particles, &self.ball_options),
                }
            }
        }
    }

    /// The balls of a sequence's frame whose file has no velocities, with velocities from the
    /// next file (the previous one for the last) by particle id, one frame interval per frame
    /// number apart.
    fn balls_with_velocities_by_id(
        &self,
        sequence: &InputSequence,
        shutter: &Shutter,
        frame: &JobFrame,
        path: &std::path::Path,
        particles: &crate::particles::Particles,
    ) -> Result<BallSet> {
        let files = sequence.find()?;
        let neighbour = files
            .iter()
            .find(|(n, _)| *n > frame.number)
            .or_else(|| files.iter().rev().find(|(n, _)| *n < frame.number));
        let Some((number, neighbour_path)) = neighbour else {
            return Err(Error::Particles {
                path: path.to_path_buf(),
                reason: "motion blur needs velocities: no 'velocity', 'v' or 'vel' attribute, \
                         and no other frame of the sequence to take them from"
                    .into(),
            });
        };
        let seconds = (*number as f32 - frame.number as f32) * shutter.frame_interval;
        let next = crate::particles::read_particles(neighbour_path, self.format)?;
        let velocities = crate::particles::velocities_by_id(
            (path, particles),
            (neighbour_path, &next),
            seconds,
        )?;
        let still = BallOptions {
            velocities: None,
            ..self.ball_options.clone()
        };
        let mut set = crate::particles::to_ball_set(path, particles, &still)?;
        set.velocities = velocities;
        Ok(set)
    }

    /// The demo's motion parameters (empty for other sources).
    pub fn swirl(&self) -> Vec<crate::scene::SwirlBall> {
        match &self.source {
            Source::Demo(demo) => demo.swirl(),
            _ => Vec::new(),
        }
    }

    /// The scene every frame starts from: the source's default scene around `first` (the first
    /// frame's balls: a demo's is fixed, a file's is framed to fit them), with the job's look
    /// and fixed camera on top; checked.
    pub fn template_scene(&self, first: &[Ball]) -> Result<Scene> {
        let aspect = self.settings.width as f32 / self.settings.height as f32;
        let mut scene = match &self.source {
            Source::Demo(demo) => demo.scene_with_balls(first.to_vec(), aspect),
            _ => Scene::around(first.to_vec(), Kernel::Povray, 0.5, aspect),
        };
        let look = &self.look;
        if let Some(kernel) = look.kernel {
            scene.kernel = kernel;
        }
        scene.camera = self.camera.fixed(scene.camera);
        if let Some((points, spheres)) = &look.lights {
            scene.lights = points.clone();
            scene.sphere_lights = spheres.clone();
        } else if look.integrator.spec().lit_by_environment && look.environment.is_some() {
            // An environment lights the scene (under path); the default lights come only
            // without one.
            scene.lights.clear();
        }
        match &look.ground {
            GroundChoice::Source => {}
            GroundChoice::Off => scene.ground = None,
            GroundChoice::Plane {
                height,
                check_size,
                colors,
                mirror,
                roughness,
            } => {
                // The checks keep the source's size (a demo's is time-independent, so an
                // animation's frames match single frames at their times).
                let size = support_bounds(first).diagonal().max(1.0);
                let mut ground = scene.ground.unwrap_or(Ground::at(0.0, size));
                ground.height = height.unwrap_or(ground.height);
                ground.check_size = check_size.unwrap_or(ground.check_size);
                ground.colors = colors.unwrap_or(ground.colors);
                ground.mirror = mirror.unwrap_or(ground.mirror);
                ground.mirror_roughness =
                    roughness.unwrap_or(crate::settings::default::ground_roughness);
                scene.ground = Some(ground);
            }
        }
        scene.integrator = look.integrator;
        scene.lens = look.lens;
        scene.ao_distance = look.ao_distance;
        scene.indirect_clamp = look.indirect_clamp;
        scene.min_ray_weight = look.min_ray_weight;
        for (name, value) in &look.scene_values {
            let Some(spec) = crate::settings::spec(name.as_str()) else {
                continue;
            };
            if let Some(field) = spec.scene {
                if let Some(number) = value.as_float().or(value.as_integer().map(|i| i as f64)) {
                    *field(&mut scene) = number as f32;
                }
            } else if let Some(set) = spec.sets {
                set(&mut scene, value);
            }
        }
        if look.integrator.spec().material_types {
            // The balls and the ground scatter by their materials' types (under path): the ior
            // is the type's unless given, and the ground is diffuse unless the settings give it
            // a mirror (a demo's mirror floor is the Whitted look).
            if look.number(crate::settings::name::ior).is_none() {
                scene.material.ior = scene.material.kind.default_ior();
            }
            // A roughness alone asks for a glossy floor: half of it mirrors.
            let (mirror, roughness) = match look.ground {
                GroundChoice::Plane {
                    mirror, roughness, ..
                } => (mirror, roughness),
                _ => (None, None),
            };
            if let Some(ground) = scene.ground.as_mut() {
                ground.mirror = mirror.unwrap_or(if roughness.is_some() { 0.5 } else { 0.0 });
            }
        }
        if let Some(environment) = &look.environment {
            scene.background = environment.clone();
        } else if let Some(c) = look.background {
            scene.background = Background::Constant(c);
        } else if let Background::Sky { horizon, zenith } = scene.background {
            scene.background = Background::Sky {
                horizon: look.horizon.unwrap_or(horizon),
                zenith: look.zenith.unwrap_or(zenith),
            };
        }
        scene.balls = Vec::new();
        let checked = Scene {
            camera: self.camera.at(
                self.frames.first().map_or(0.0, |f| f.camera_frame),
                scene.camera,
            ),
            ..scene.clone()
        };
        // Every frame's keyframed camera is checked before any frame is rendered (an
        // interpolated field of view can leave the valid range between two valid keyframes),
        // and first, so that a keyframe's error names the keyframes' file.
        if !self.camera.keyframes.is_empty() {
            for frame in &self.frames {
                self.checked_keyframe(
                    self.camera.at(frame.camera_frame, scene.camera),
                    format!("frame {}", frame.number),
                )?;
            }
        }
        checked
            .validate()
            .map_err(|e| resolve::attribute(&self.origins, e))?;
        Ok(scene)
    }

    /// The template scene for a viewer: from the job's template frame when it reads, else from
    /// its first frame that reads (the error of the first frame when none does), with the first
    /// frame's camera.
    pub fn first_template(&self) -> Result<Scene> {
        let swirl = self.swirl();
        let mut first_error = None;
        let candidates = self.template_from.iter().chain(self.frames.iter());
        for frame in candidates {
            match self.balls_of(frame, &swirl) {
                Ok(balls) => {
                    let mut template = self.template_scene(&balls.balls)?;
                    if let Some(first) = self.frames.first() {
                        template.camera = self.camera.at(first.camera_frame, template.camera);
                    }
                    return Ok(template);
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.unwrap_or_else(|| Error::InvalidParameter {
            name: crate::settings::name::frames.to_string(),
            value: "none".into(),
            reason: "the job has no frames".into(),
        }))
    }

    /// `balls` in the job's one ball color, when it has one.
    pub fn paint_balls(&self, balls: &mut [Ball]) {
        if let Some(color) = self.look.ball_color {
            for ball in balls {
                ball.color = color;
            }
        }
    }

    /// The scene of frame `k` around its balls: the template, with the job's ball color and the
    /// frame's camera.
    pub fn frame_scene(&self, template: &Scene, k: usize, balls: BallSet) -> Result<Scene> {
        let balls = self.shaped(balls)?;
        let mut scene = template.clone();
        scene.balls = balls.balls;
        scene.shapes = balls.shapes;
        self.move_over_shutter(&mut scene, &balls.velocities)?;
        scene.camera = self.camera.at(self.frames[k].camera_frame, template.camera);
        scene.camera_shutter = match &self.shutter {
            Some(shutter) if !self.camera.keyframes.is_empty() => {
                Some(self.shutter_cameras(shutter, k, template.camera)?)
            }
            _ => None,
        };
        Ok(scene)
    }

    /// `camera`, a keyframed one, when it can be used; else the keyframes' error naming `which`.
    fn checked_keyframe(
        &self,
        camera: crate::camera::Camera,
        which: String,
    ) -> Result<crate::camera::Camera> {
        camera.validate().map_err(|e| Error::Setting {
            name: crate::settings::name::keyframes.to_string(),
            origin: self
                .origins
                .get(crate::settings::name::keyframes.as_str())
                .cloned()
                .unwrap_or(SettingOrigin::Caller),
            value: which,
            reason: format!("its camera cannot be used: {e}"),
        })?;
        Ok(camera)
    }

    /// Under the job's shutter, moves `scene`'s balls (moving at `velocities`) to the shutter's
    /// centre and sets their motion over it ([`Scene::motion`]); without one, nothing.
    pub fn move_over_shutter(&self, scene: &mut Scene, velocities: &[Vec3]) -> Result<()> {
        scene.motion = match &self.shutter {
            Some(shutter) if !scene.balls.is_empty() => {
                shutter.motion(&mut scene.balls, velocities)?
            }
            _ => Vec::new(),
        };
        Ok(())
    }

    /// The keyframed camera of frame `k` when its shutter opens and when it closes (one frame
    /// interval is one frame of the keyframes), each checked: an interpolated field of view can
    /// leave the valid range between two valid keyframes.
    fn shutter_cameras(
        &self,
        shutter: &Shutter,
        k: usize,
        fixed: crate::camera::Camera,
    ) -> Result<[crate::camera::Camera; 2]> {
        let frame = &self.frames[k];
        let at = |offset: f32| {
            self.checked_keyframe(
                self.camera
                    .at(frame.camera_frame + offset / shutter.frame_interval, fixed),
                format!("frame {} under the shutter", frame.number),
            )
        };
        let half = 0.5 * shutter.open_seconds;
        Ok([
            at(shutter.centre_offset - half)?,
            at(shutter.centre_offset + half)?,
        ])
    }

    /// A frame's balls as the job draws them: painted, weighed by their SPH volumes, and with
    /// anisotropic kernels made for spherical balls, when the job asks for them.
    pub fn shaped(&self, mut balls: BallSet) -> Result<BallSet> {
        self.paint_balls(&mut balls.balls);
        let watch = Watch {
            cancel: &self.cancel,
            progress: &self.pass_progress,
        };
        if let Some(volume) = &self.look.sph_volume {
            volume.weigh(&mut balls.balls, watch)?;
        }
        match &self.look.anisotropy {
            // (It did nothing here, silently.)
            Some(_) if !balls.shapes.is_empty() => Err(Error::Setting {
                name: crate::settings::name::anisotropic.to_string(),
                origin: self
                    .origins
                    .get(crate::settings::name::anisotropic.as_str())
                    .cloned()
                    .unwrap_or(SettingOrigin::Caller),
                value: "true".into(),
                reason: "the balls are ellipsoids already (a file's sx, sy, sz or qw, qx, qy, qz \
                         columns, Python's scales or rotations): anisotropic kernels are made \
                         for spherical particles"
                    .into(),
            }),
            Some(params) if !balls.balls.is_empty() => {
                let (anisotropic, shapes) =
                    crate::model::anisotropy::anisotropic_kernels(&balls.balls, params, watch)?;
                Ok(BallSet {
                    balls: anisotropic,
                    shapes,
                    velocities: balls.velocities,
                })
            }
            _ => Ok(balls),
        }
    }

    /// True when the job renders a numbered series of frames (an animation, a sequence or a
    /// collection), so that outputs need a frame number.
    pub fn is_series(&self) -> bool {
        self.animated
            || matches!(
                self.source,
                Source::Sequence(_) | Source::Collection(_) | Source::Trajectory(..)
            )
    }

    /// This job with only the frames that `keep` accepts.
    pub fn with_frames(&self, keep: impl Fn(&JobFrame) -> bool) -> RenderJob {
        RenderJob {
            frames: self.frames.iter().filter(|f| keep(f)).cloned().collect(),
            ..self.clone()
        }
    }
}
