//! One render job: where the balls come from, how every frame looks, which frames, and the one
//! frame loop that every backend and front end (CLI, Python) goes through.
//!
//! ```text
//!  SceneFile ──┐                       ┌─ Source: demo over time | particle file | sequence | balls
//!              ├─ RenderJob::resolve ──┼─ Look: kernel, threshold, material, lights, ground, sky
//!  Overrides ──┘  (validation; where   ├─ CameraTrack: source framing + fields | keyframes
//!                 each value came from)├─ RenderSettings, BuildParams, frames (number, time)
//!                                      └─ on_error, exr_layers, pipeline
//!
//!  Backend::render_frames(&job, &mut sink)      serial default: per frame balls → scene → BVH
//!      GPU: pipelined demo animator             → trace (+ EXR layers) → sink.frame(n, frame)
//!      CpuFallback: the rest on the CPU after a device failure
//! ```
//!
//! Frame n of a job is the same image, bit for bit on the CPU, as a one-frame job at frame n's
//! time: every frame is the job's template scene (resolved once, from the first frame's balls)
//! around that frame's balls, with that frame's camera.

use crate::bvh::{BuildParams, BuildStats};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::model::Ball;
use crate::particles::input::with_memory_budget;
use crate::particles::{colormap::Colormap, BallOptions, Format};
use crate::render::{Aov, Backend, Frame, RenderSettings};
use crate::scene::{animate_swirl, support_bounds, Background, Demo, Ground, PointLight, Scene};
use crate::scene_file::{CameraKeyframe, SceneFile};
use crate::sequence::{FrameRange, InputSequence};
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

/// Where a setting's value came from, so that a message can name it as the user wrote it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Given by the caller: a command-line flag, a Python keyword.
    Given,
    /// Read from this scene file.
    SceneFile(PathBuf),
}

/// The key a setting has in a scene file, for messages (`spp` is `[image] samples`).
pub fn scene_file_key(setting: &str) -> String {
    let (section, key) = match setting {
        "particles" => ("particles", "file"),
        "demo" | "format" | "radius" | "radius_attr" | "radius_scale" | "particle_radius"
        | "smoothing_length" => ("particles", setting),
        "kernel" | "threshold" | "surface_threshold" => ("surface", setting),
        "camera_pos" => ("camera", "position"),
        "look_at" | "up" | "fov" | "keyframes" => ("camera", setting),
        "lights" | "light" => return "[[lights]]".into(),
        "ground" | "check_size" => ("ground", setting),
        "ground_mirror" => ("ground", "mirror"),
        "ground_colors" => ("ground", "colors"),
        "background" | "horizon" | "zenith" => ("environment", setting),
        "width" | "height" | "max_depth" => ("image", setting),
        "spp" => ("image", "samples"),
        "frames" | "fps" | "output" => ("output", setting),
        _ => ("material", setting),
    };
    format!("[{section}] {key}")
}

/// Values a caller sets over a scene file's (flags, keywords); `None` leaves the file's value or
/// the default. Names are checked when the job is resolved.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// A built-in demo by name (`paper-1k`, the default source).
    pub demo: Option<String>,
    /// The demo's time in seconds for a single frame (default 0).
    pub time: Option<f32>,
    /// A particle file, or a sequence with `{}` where the file names number the frames.
    pub particles: Option<PathBuf>,
    /// Balls given directly (arrays from a host program), instead of a demo or a file.
    pub balls: Option<Vec<Ball>>,
    /// Particle format when the extension does not say.
    pub format: Option<String>,
    /// Radius for particle files that carry none.
    pub radius: Option<f32>,
    /// Attribute holding the radii.
    pub radius_attr: Option<String>,
    /// Multiplier on every radius.
    pub radius_scale: Option<f32>,
    /// SPH particle radius r (splashsurf's convention): every support becomes 2·S·r, the kernel
    /// defaults to `cubic` and the threshold is `surface_threshold` of the rest field.
    pub particle_radius: Option<f32>,
    /// SPH smoothing length S in particle radii (default 2): the support is 2·S·r.
    pub smoothing_length: Option<f32>,
    /// SPH surface threshold in units of the field of a particle in the bulk at rest spacing 2r
    /// (default 0.6).
    pub surface_threshold: Option<f32>,
    /// Color the balls by this attribute.
    pub color_by: Option<String>,
    /// Colormap of `color_by`.
    pub colormap: Option<String>,
    /// Attribute values at the colormap's ends.
    pub range: Option<(f32, f32)>,
    /// Falloff kernel by name.
    pub kernel: Option<String>,
    /// Iso-value of the surface.
    pub threshold: Option<f32>,
    /// Image width.
    pub width: Option<u32>,
    /// Image height.
    pub height: Option<u32>,
    /// Rays per pixel.
    pub spp: Option<u32>,
    /// Mirror/refraction bounces.
    pub max_depth: Option<u32>,
    /// An auxiliary buffer instead of the shaded image (`mask`, `depth`, `normal`).
    pub aov: Option<String>,
    /// Camera position.
    pub camera_pos: Option<Vec3>,
    /// Camera target.
    pub look_at: Option<Vec3>,
    /// Camera up direction.
    pub up: Option<Vec3>,
    /// Vertical field of view in degrees.
    pub fov: Option<f32>,
    /// Point lights replacing the defaults (intensity 1/√n each, so n lights sum to the same
    /// energy in the channel-wise norm).
    pub lights: Vec<Vec3>,
    /// Height of the ground plane.
    pub ground: Option<f32>,
    /// No ground plane.
    pub no_ground: bool,
    /// Constant background color instead of the sky.
    pub background: Option<Vec3>,
    /// Mirror reflectance of the balls.
    pub mirror: Option<f32>,
    /// Refracted fraction.
    pub transparency: Option<f32>,
    /// Index of refraction.
    pub ior: Option<f32>,
    /// Frames `A..B[:STEP]` (demo animations and sequences).
    pub frames: Option<String>,
    /// Frames per second of the animation clock (default 24).
    pub fps: Option<f32>,
    /// Most balls per BVH leaf.
    pub leaf_size: Option<usize>,
    /// Most memory a frame's BVH build may need, MiB.
    pub memory_budget_mib: Option<u64>,
    /// What a missing or corrupt frame of a sequence does: `stop` (default) or `skip`.
    pub on_error: Option<String>,
}

/// splashsurf's units, resolved: every ball's support, the rest spacing, the threshold in units
/// of the rest field.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SphUnits {
    support: f32,
    spacing: f32,
    surface_threshold: f32,
}

/// The field at a particle in the bulk of a fluid at rest: `kernel` with support `support`
/// summed over a cubic lattice of spacing `spacing` (splashsurf's particle volume (2r)³), the
/// particle itself included. An SPH threshold of 1 is the surface through such particles' field.
///
/// Only the ratio of the two matters (the kernel takes distances over the support), and the
/// lattice spans `support / spacing` cells each way: callers bound it by
/// [`MAX_SMOOTHING_LENGTH`], and a larger ratio is clamped to that.
pub fn rest_field(kernel: Kernel, support: f32, spacing: f32) -> f32 {
    let cells = f64::from(support) / f64::from(spacing);
    let cells = if cells.is_finite() {
        cells.min(2.0 * f64::from(MAX_SMOOTHING_LENGTH))
    } else {
        1.0
    };
    let n = cells.ceil() as i32;
    let step_sq = 1.0 / (cells * cells);
    let mut sum = 0.0f64;
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let q = step_sq * f64::from(i * i + j * j + k * k);
                if q < 1.0 {
                    sum += f64::from(kernel.value(q as f32));
                }
            }
        }
    }
    sum as f32
}

/// A number as an error shows it: plainly, or in exponent form when it is very large or small
/// (`1e-40`, not forty zeros).
fn shown(value: f32) -> String {
    if value == 0.0 || (1e-4..1e7).contains(&value.abs()) || !value.is_finite() {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// The fewest frames per second a job takes (one frame every 1000 s): below it a sequence's
/// frame times, n / fps, leave any scene's scale.
pub const MIN_FPS: f32 = 1e-3;
/// The most frames per second a job takes.
pub const MAX_FPS: f32 = 1e6;

/// The largest SPH smoothing length, in particle radii, that a job takes: splashsurf's are 1.2
/// to 4, and past this the support holds more than a quarter of a million particles.
pub const MAX_SMOOTHING_LENGTH: f32 = 32.0;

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
    Balls(Vec<Ball>),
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
    /// Names, for messages.
    pub const NAMES: [&'static str; 2] = ["stop", "skip"];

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
    },
}

/// How every frame looks beyond its balls: what the job sets over the source's default scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Look {
    /// Falloff kernel.
    pub kernel: Option<Kernel>,
    /// Iso-value.
    pub threshold: Option<f32>,
    /// Lights replacing the source's.
    pub lights: Option<Vec<PointLight>>,
    /// Ground plane.
    pub ground: GroundChoice,
    /// Constant background.
    pub background: Option<Vec3>,
    /// Sky color at the horizon.
    pub horizon: Option<Vec3>,
    /// Sky color at the zenith.
    pub zenith: Option<Vec3>,
    /// Mirror reflectance.
    pub mirror: Option<f32>,
    /// Refracted fraction.
    pub transparency: Option<f32>,
    /// Index of refraction.
    pub ior: Option<f32>,
    /// Blinn–Phong weight.
    pub specular: Option<f32>,
    /// Blinn–Phong exponent.
    pub shininess: Option<f32>,
    /// Ambient term.
    pub ambient: Option<f32>,
    /// One color for every ball.
    pub ball_color: Option<[f32; 3]>,
}

/// The camera of each frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraTrack {
    /// Fields replacing the source's camera (a demo's fixed framing, or one framing the first
    /// frame's balls).
    pub position: Option<Vec3>,
    /// Target.
    pub look_at: Option<Vec3>,
    /// Up direction.
    pub up: Option<Vec3>,
    /// Field of view.
    pub fov: Option<f32>,
    /// Keyframes over frame numbers (interpolated linearly, held outside); empty: fixed.
    pub keyframes: Vec<CameraKeyframe>,
}

impl CameraTrack {
    /// The fixed camera: `source` with the track's fields.
    pub fn fixed(&self, source: Camera) -> Camera {
        Camera {
            position: self.position.unwrap_or(source.position),
            look_at: self.look_at.unwrap_or(source.look_at),
            up: self.up.unwrap_or(source.up),
            fov_y_degrees: self.fov.unwrap_or(source.fov_y_degrees),
        }
    }

    /// The camera at (fractional) frame `frame`, given the fixed camera.
    pub fn at(&self, frame: f32, fixed: Camera) -> Camera {
        crate::scene_file::interpolate_keyframes(&self.keyframes, frame, fixed)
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
    /// Also render each frame's depth and normal passes (OpenEXR output).
    pub exr_layers: bool,
    /// Let a GPU build frame N+1 while it traces frame N (false: stages one after another).
    pub pipeline: bool,
    /// Where each setting that was set came from.
    pub origins: BTreeMap<&'static str, Origin>,
    /// The frame whose balls make the template (a sequence's first file, so that any range of
    /// it, rendered apart, frames the camera alike); `None`: the job's first readable frame.
    pub template_from: Option<JobFrame>,
    /// Set it to stop the job soon (within a row on the CPU); the loop then fails with
    /// [`Error::Cancelled`]. Shared by clones of the job.
    pub cancel: Arc<AtomicBool>,
}

/// Looks values up in the caller's overrides first, then the scene file, and remembers which.
struct Resolver<'a> {
    file: Option<&'a SceneFile>,
    origins: BTreeMap<&'static str, Origin>,
}

impl<'a> Resolver<'a> {
    fn pick<T>(
        &mut self,
        name: &'static str,
        given: Option<T>,
        from_file: impl FnOnce(&'a SceneFile) -> Option<T>,
    ) -> Option<T> {
        if given.is_some() {
            self.origins.insert(name, Origin::Given);
            return given;
        }
        let value = self.file.and_then(from_file);
        if value.is_some() {
            self.mark_file(name);
        }
        value
    }

    fn mark_file(&mut self, name: &'static str) {
        if let Some(file) = self.file {
            self.origins
                .insert(name, Origin::SceneFile(file.path.clone()));
        }
    }

    fn origin(&self, name: &str) -> Origin {
        self.origins.get(name).cloned().unwrap_or(Origin::Given)
    }

    fn bad(&self, name: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Error {
        Error::Setting {
            name: name.into(),
            origin: self.origin(name),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A named value: `lookup` of the name, or an error listing the known names.
    fn named<T>(
        &self,
        name: &'static str,
        value: Option<&String>,
        lookup: impl Fn(&str) -> Option<T>,
        known: &[&str],
    ) -> Result<Option<T>> {
        value
            .map(|v| {
                lookup(v).ok_or_else(|| {
                    self.bad(
                        name,
                        v,
                        format!(
                            "unknown {} (expected {})",
                            name.replace('_', " "),
                            crate::one_of(known)
                        ),
                    )
                })
            })
            .transpose()
    }

    fn in_range(
        &self,
        name: &'static str,
        value: Option<f32>,
        lo: f32,
        hi: f32,
    ) -> Result<Option<f32>> {
        match value {
            Some(v) if !(v.is_finite() && (lo..=hi).contains(&v)) => {
                Err(self.bad(name, v, format!("must be between {lo} and {hi}")))
            }
            other => Ok(other),
        }
    }

    fn positive(&self, name: &'static str, value: Option<f32>) -> Result<Option<f32>> {
        match value {
            Some(v) if !(v.is_finite() && v > 0.0) => {
                Err(self.bad(name, v, "must be a finite number > 0"))
            }
            other => Ok(other),
        }
    }
}

/// A library error about a setting, told with where the setting came from.
fn attribute(origins: &BTreeMap<&'static str, Origin>, error: Error) -> Error {
    match error {
        Error::InvalidParameter {
            name,
            value,
            reason,
        } => match origins.get(name.as_str()) {
            Some(origin) => Error::Setting {
                origin: origin.clone(),
                name,
                value,
                reason,
            },
            None => Error::InvalidParameter {
                name,
                value,
                reason,
            },
        },
        other => other,
    }
}

impl RenderJob {
    /// Resolves a job from a scene file (if any) and the caller's overrides, checking every
    /// value; errors name the setting and where it came from ([`Error::Setting`]).
    pub fn resolve(file: Option<&SceneFile>, o: &Overrides) -> Result<RenderJob> {
        let mut r = Resolver {
            file,
            origins: BTreeMap::new(),
        };
        let job = Self::resolve_with(&mut r, o);
        job.map_err(|e| attribute(&r.origins, e))
    }

    fn resolve_with(r: &mut Resolver<'_>, o: &Overrides) -> Result<RenderJob> {
        // The source: the caller's balls, file or demo, else the scene file's, else paper-1k.
        let (particles, demo) = if o.balls.is_some() || o.particles.is_some() || o.demo.is_some() {
            (
                r.pick("particles", o.particles.clone(), |_| None),
                r.pick("demo", o.demo.clone(), |_| None),
            )
        } else {
            (
                r.pick("particles", None, |f| f.particles.file.clone()),
                r.pick("demo", None, |f| f.particles.demo.clone()),
            )
        };
        if particles.as_ref().is_some_and(|p| p.as_os_str().is_empty()) {
            return Err(r.bad("particles", "''", "an empty file name"));
        }
        let format_name = r.pick("format", o.format.clone(), |f| f.particles.format.clone());
        let format = r.named(
            "format",
            format_name.as_ref(),
            Format::from_name,
            &Format::NAMES,
        )?;
        let radius = r.pick("radius", o.radius, |f| f.particles.radius);
        let radius_attr = r.pick("radius_attr", o.radius_attr.clone(), |f| {
            f.particles.radius_attr.clone()
        });
        let radius_scale = r.pick("radius_scale", o.radius_scale, |f| f.particles.radius_scale);
        let color_by = r.pick("color_by", o.color_by.clone(), |f| {
            f.material.color_by.clone()
        });
        let colormap_name = r.pick("colormap", o.colormap.clone(), |f| {
            f.material.colormap.clone()
        });
        let colormap = r.named(
            "colormap",
            colormap_name.as_ref(),
            Colormap::from_name,
            &Colormap::NAMES,
        )?;
        let range = r.pick("range", o.range, |f| f.material.range.map(|[a, b]| (a, b)));
        if let Some((a, b)) = range {
            if !(a.is_finite() && b.is_finite() && a < b) {
                return Err(r.bad("range", format!("{a},{b}"), "needs finite A < B"));
            }
        }
        let sph = Self::resolve_sph(r, o, radius)?;
        let ball_options = BallOptions {
            radius_attr,
            radius: match sph {
                Some(sph) => Some(sph.support),
                None => match r.positive("radius", radius)? {
                    Some(v)
                        if !(crate::model::MIN_RADIUS..=crate::model::MAX_MAGNITUDE)
                            .contains(&v) =>
                    {
                        return Err(r.bad(
                            "radius",
                            shown(v),
                            format!(
                                "must be from {:e} to {:e}",
                                crate::model::MIN_RADIUS,
                                crate::model::MAX_MAGNITUDE
                            ),
                        ))
                    }
                    v => v,
                },
            },
            force_radius: sph.is_some(),
            radius_scale: r.positive("radius_scale", radius_scale)?,
            color_by: color_by.clone(),
            colormap: colormap.unwrap_or(Colormap::Viridis),
            range,
        };

        let fps = r.pick("fps", o.fps, |f| f.output.fps).unwrap_or(24.0);
        if !(fps.is_finite() && (MIN_FPS..=MAX_FPS).contains(&fps)) {
            return Err(r.bad(
                "fps",
                shown(fps),
                format!("must be a number from {MIN_FPS} to {MAX_FPS}"),
            ));
        }
        let time = r.pick("time", o.time, |_| None).unwrap_or(0.0);
        if !time.is_finite() {
            return Err(r.bad("time", time, "must be finite"));
        }
        let frames_text = r.pick("frames", o.frames.clone(), |f| f.output.frames.clone());
        let range_of = |text: &String| -> Result<FrameRange> {
            let range = FrameRange::parse(text)?;
            if range.count() > crate::sequence::MAX_FRAMES {
                return Err(Error::InvalidParameter {
                    name: "frames".into(),
                    value: text.clone(),
                    reason: format!(
                        "{} frames; one job renders at most {} (split the range)",
                        range.count(),
                        crate::sequence::MAX_FRAMES
                    ),
                });
            }
            Ok(range)
        };
        // The `--frames` range as text and numbers, for the sources numbered 0, 1, ….
        let wanted = || -> Result<Option<(&str, Vec<u32>)>> {
            frames_text
                .as_ref()
                .map(|text| Ok((text.as_str(), range_of(text)?.frames())))
                .transpose()
        };
        let numbered = |numbers: Vec<u32>| -> Vec<JobFrame> {
            numbers
                .into_iter()
                .map(|n| JobFrame {
                    number: n,
                    time: n as f32 / fps,
                    camera_frame: n as f32,
                    file: None,
                })
                .collect()
        };
        let single = |file: Option<PathBuf>| JobFrame {
            number: 0,
            time,
            camera_frame: time * fps,
            file,
        };
        let mut template_from = None;
        let (source, frames) = if let Some(balls) = &o.balls {
            if frames_text.is_some() {
                return Err(r.bad(
                    "frames",
                    frames_text.unwrap_or_default(),
                    "given balls make one frame",
                ));
            }
            crate::model::validate_balls(balls)?;
            let mut balls = balls.clone();
            if let Some(sph) = sph {
                for ball in &mut balls {
                    ball.support_radius = sph.support;
                }
            }
            (Source::Balls(balls), vec![single(None)])
        } else if let Some(path) = particles
            .clone()
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("pvd")))
        {
            let entries = crate::particles::pvd::read(&path)?;
            let (frames, first) = Self::indexed_frames(
                r,
                wanted()?,
                entries.iter().map(|(time, file)| (*time, file.clone())),
                |count| {
                    format!(
                        "{} has {count} datasets (frames 0..{count})",
                        path.display()
                    )
                },
            )?;
            template_from = first;
            (Source::Collection(path), frames)
        } else if let Some(path) = particles {
            match InputSequence::from_path(&path) {
                Some(sequence) => {
                    let found = sequence.find()?;
                    let mut frames: Vec<JobFrame> = found
                        .iter()
                        .map(|(n, p)| JobFrame {
                            file: Some(p.clone()),
                            ..numbered(vec![*n]).remove(0)
                        })
                        .collect();
                    if let Some(text) = &frames_text {
                        let wanted = range_of(text)?.frames();
                        if !found.iter().any(|(n, _)| wanted.binary_search(n).is_ok()) {
                            return Err(r.bad(
                                "frames",
                                text,
                                format!(
                                    "no file of {} has a number in that range",
                                    sequence.display()
                                ),
                            ));
                        }
                        // Every number in the range is a frame; one without a file is a
                        // missing frame, reported like a corrupt one.
                        frames = numbered(wanted);
                        for frame in &mut frames {
                            frame.file = found
                                .binary_search_by_key(&frame.number, |(m, _)| *m)
                                .ok()
                                .map(|i| found[i].1.clone());
                        }
                    }
                    template_from = found.first().map(|(n, p)| JobFrame {
                        file: Some(p.clone()),
                        ..numbered(vec![*n]).remove(0)
                    });
                    (Source::Sequence(sequence), frames)
                }
                None => {
                    let parts = crate::particles::file_parts(&path, format)?;
                    if !parts.is_empty() {
                        let (frames, first) = Self::indexed_frames(
                            r,
                            wanted()?,
                            parts.iter().map(|part| (part.time, path.clone())),
                            |count| format!("{} has {count} frames (0..{count})", path.display()),
                        )?;
                        template_from = first;
                        (Source::Trajectory(path, parts), frames)
                    } else {
                        if let Some(text) = frames_text.clone() {
                            return Err(r.bad(
                                "frames",
                                text,
                                "frames of a particle file need a sequence: put {} where the file names number the frames",
                            ));
                        }
                        // Read once every setting is checked (the file may be large).
                        (Source::Balls(Vec::new()), vec![single(Some(path))])
                    }
                }
            }
        } else {
            let name = demo.unwrap_or_else(|| "paper-1k".into());
            let demo = r.named("demo", Some(&name), Demo::from_name, &Demo::NAMES)?;
            let demo = demo.expect("a name was given");
            let frames = match &frames_text {
                Some(text) => numbered(range_of(text)?.frames()),
                None => vec![single(None)],
            };
            (Source::Demo(demo), frames)
        };
        if r.origins.contains_key("time") && frames_text.is_some() {
            return Err(r.bad(
                "time",
                time,
                "a single frame's time; frames have theirs (n / fps)",
            ));
        }

        let defaults = match &source {
            Source::Demo(demo) => demo.render_settings(),
            _ => RenderSettings::new(640, 480),
        };
        let aov_name = o.aov.clone();
        r.pick("aov", aov_name.clone(), |_| None);
        let settings = RenderSettings {
            width: r
                .pick("width", o.width, |f| f.image.width)
                .unwrap_or(defaults.width),
            height: r
                .pick("height", o.height, |f| f.image.height)
                .unwrap_or(defaults.height),
            spp: r
                .pick("spp", o.spp, |f| f.image.samples)
                .unwrap_or(defaults.spp),
            max_depth: r
                .pick("max_depth", o.max_depth, |f| f.image.max_depth)
                .unwrap_or(defaults.max_depth),
            aov: r.named("aov", aov_name.as_ref(), Aov::from_name, &Aov::NAMES)?,
        };
        settings.validate()?;

        let look = Self::resolve_look(r, o, color_by.is_some(), sph)?;
        let camera = Self::resolve_camera(r, o);
        let mut build = BuildParams::fast();
        if let Some(n) = r.pick("leaf_size", o.leaf_size, |_| None) {
            build.max_leaf_size = n;
        }
        if let Some(mib) = r.pick("memory_budget", o.memory_budget_mib, |_| None) {
            build.memory_budget_bytes = mib.saturating_mul(1 << 20);
        }
        // The image's buffers are allocated whatever the scene: refused up front when they
        // alone pass the budget (each frame then checks them with its BVH's).
        if settings.image_bytes() > build.memory_budget_bytes {
            let name = if r.origins.contains_key("width") {
                "width"
            } else {
                "height"
            };
            return Err(r.bad(
                name,
                format!("{} (a {}×{} image)", if name == "width" { settings.width } else { settings.height }, settings.width, settings.height),
                format!(
                    "the image needs about {} bytes, more than the memory budget of {} bytes (--memory-budget MIB raises it)",
                    settings.image_bytes(),
                    build.memory_budget_bytes
                ),
            ));
        }
        let on_error_name = r.pick("on_error", o.on_error.clone(), |_| None);
        let on_error = r
            .named(
                "on_error",
                on_error_name.as_ref(),
                OnError::from_name,
                &OnError::NAMES,
            )?
            .unwrap_or(OnError::Stop);
        let mut source = source;
        if let (Source::Balls(balls), Some(path)) = (&mut source, &frames[0].file) {
            *balls = with_memory_budget(build.memory_budget_bytes, || {
                let particles = crate::particles::read_particles(path, format)?;
                crate::particles::to_balls(path, &particles, &ball_options)
            })?;
        }
        let job = RenderJob {
            source,
            ball_options,
            format,
            look,
            camera,
            settings,
            build,
            frames,
            animated: frames_text.is_some(),
            fps,
            on_error,
            exr_layers: false,
            pipeline: true,
            origins: r.origins.clone(),
            cancel: Arc::new(AtomicBool::new(false)),
            template_from,
        };
        // Demos and given balls make their template now, so that a camera or light that cannot
        // be rendered is refused before any work (a sequence's waits for its first frame).
        match &job.source {
            Source::Demo(_) => job.template_scene(&[]).map(drop)?,
            Source::Balls(balls) => job.template_scene(balls).map(drop)?,
            Source::Sequence(_) | Source::Collection(_) | Source::Trajectory(..) => {}
        }
        Ok(job)
    }

    /// Frames 0, 1, … of a collection or trajectory, one per `(time, file)`, kept to the
    /// `--frames` range when one is given (its text and numbers; `none_left` says why it keeps
    /// nothing), and the first of them all (the template).
    fn indexed_frames(
        r: &Resolver<'_>,
        wanted: Option<(&str, Vec<u32>)>,
        entries: impl Iterator<Item = (f32, PathBuf)>,
        none_left: impl Fn(usize) -> String,
    ) -> Result<(Vec<JobFrame>, Option<JobFrame>)> {
        let mut frames: Vec<JobFrame> = entries
            .enumerate()
            .map(|(k, (time, file))| JobFrame {
                number: k as u32,
                time,
                camera_frame: k as f32,
                file: Some(file),
            })
            .collect();
        let (count, first) = (frames.len(), frames.first().cloned());
        if let Some((text, wanted)) = wanted {
            frames.retain(|f| wanted.binary_search(&f.number).is_ok());
            if frames.is_empty() {
                return Err(r.bad("frames", text, none_left(count)));
            }
        }
        Ok((frames, first))
    }

    /// splashsurf's particle radius, smoothing length and surface threshold, when given.
    fn resolve_sph(
        r: &mut Resolver<'_>,
        o: &Overrides,
        radius: Option<f32>,
    ) -> Result<Option<SphUnits>> {
        let particle_radius = r.pick("particle_radius", o.particle_radius, |f| {
            f.particles.particle_radius
        });
        let smoothing = r.pick("smoothing_length", o.smoothing_length, |f| {
            f.particles.smoothing_length
        });
        let surface = r.pick("surface_threshold", o.surface_threshold, |f| {
            f.surface.surface_threshold
        });
        let Some(particle_radius) = r.positive("particle_radius", particle_radius)? else {
            for (name, v) in [
                ("smoothing_length", smoothing),
                ("surface_threshold", surface),
            ] {
                if let Some(v) = v {
                    return Err(r.bad(name, v, "is an SPH setting: give particle_radius too"));
                }
            }
            return Ok(None);
        };
        if radius.is_some() {
            return Err(r.bad(
                "particle_radius",
                particle_radius,
                "give either particle_radius (SPH: the support is 2 × smoothing_length × it) or radius (the support itself), not both",
            ));
        }
        let smoothing = r.positive("smoothing_length", smoothing)?.unwrap_or(2.0);
        if smoothing > MAX_SMOOTHING_LENGTH {
            return Err(r.bad(
                "smoothing_length",
                shown(smoothing),
                format!(
                    "at most {MAX_SMOOTHING_LENGTH} particle radii (splashsurf's are 1.2 to 4)"
                ),
            ));
        }
        let support = 2.0 * smoothing * particle_radius;
        if !(crate::model::MIN_RADIUS..=crate::model::MAX_MAGNITUDE).contains(&support) {
            return Err(r.bad(
                "particle_radius",
                shown(particle_radius),
                format!(
                    "the support (2 × smoothing_length × it, {}) must be from {:e} to {:e}",
                    shown(support),
                    crate::model::MIN_RADIUS,
                    crate::model::MAX_MAGNITUDE
                ),
            ));
        }
        let surface = r.positive("surface_threshold", surface)?.unwrap_or(0.6);
        Ok(Some(SphUnits {
            support: 2.0 * smoothing * particle_radius,
            spacing: 2.0 * particle_radius,
            surface_threshold: surface,
        }))
    }

    fn resolve_look(
        r: &mut Resolver<'_>,
        o: &Overrides,
        colored_by: bool,
        sph: Option<SphUnits>,
    ) -> Result<Look> {
        let kernel_name = r.pick("kernel", o.kernel.clone(), |f| f.surface.kernel.clone());
        let mut kernel = r.named(
            "kernel",
            kernel_name.as_ref(),
            Kernel::from_name,
            &Kernel::NAMES,
        )?;
        let threshold = r.pick("threshold", o.threshold, |f| f.surface.threshold);
        let mut threshold = r.positive("threshold", threshold)?;
        if let Some(sph) = sph {
            if let Some(t) = threshold {
                return Err(r.bad(
                    "threshold",
                    t,
                    "with particle_radius the threshold is surface_threshold × the rest field; give surface_threshold",
                ));
            }
            // SPH data: the SPH cubic spline unless another kernel is asked for.
            let k = *kernel.get_or_insert(Kernel::Cubic);
            threshold = Some(sph.surface_threshold * rest_field(k, sph.support, sph.spacing));
        }
        let file = r.file;
        let lights = if !o.lights.is_empty() {
            r.origins.insert("lights", Origin::Given);
            let intensity = Vec3::splat(1.0 / (o.lights.len() as f32).sqrt());
            Some(
                o.lights
                    .iter()
                    .map(|&position| PointLight {
                        position,
                        intensity,
                    })
                    .collect::<Vec<_>>(),
            )
        } else {
            match file.map(|f| &f.lights) {
                Some(sections) if !sections.is_empty() => {
                    r.mark_file("lights");
                    let default = Vec3::splat(1.0 / (sections.len() as f32).sqrt());
                    Some(
                        sections
                            .iter()
                            .map(|l| PointLight {
                                position: Vec3::from_array(l.position),
                                intensity: l.intensity.map_or(default, Vec3::from_array),
                            })
                            .collect(),
                    )
                }
                _ => None,
            }
        };
        if let Some(lights) = &lights {
            if let Some(l) = lights.iter().find(|l| {
                !(l.position.is_finite() && l.intensity.is_finite())
                    || l.intensity.min_element() < 0.0
            }) {
                return Err(r.bad(
                    "lights",
                    l.position,
                    "positions and intensities must be finite, intensities ≥ 0",
                ));
            }
        }
        use crate::scene_file::GroundSection;
        let ground = if o.no_ground {
            r.origins.insert("ground", Origin::Given);
            GroundChoice::Off
        } else if let Some(height) = o.ground {
            r.origins.insert("ground", Origin::Given);
            if !height.is_finite() {
                return Err(r.bad("ground", height, "must be finite"));
            }
            GroundChoice::Plane {
                height: Some(height),
                check_size: None,
                colors: None,
                mirror: None,
            }
        } else {
            match file.and_then(|f| f.ground.as_ref()) {
                Some(GroundSection::Enabled(false)) => {
                    r.mark_file("ground");
                    GroundChoice::Off
                }
                Some(GroundSection::Plane(plane)) => {
                    r.mark_file("ground");
                    if plane.check_size.is_some() {
                        r.mark_file("check_size");
                    }
                    if plane.mirror.is_some() {
                        r.mark_file("ground_mirror");
                    }
                    if let Some(h) = plane.height.filter(|h| !h.is_finite()) {
                        return Err(r.bad("ground", h, "must be finite"));
                    }
                    if let Some([a, b]) = plane.colors {
                        let bad_color =
                            |c: [f32; 3]| c.iter().any(|x| !(x.is_finite() && *x >= 0.0));
                        if bad_color(a) || bad_color(b) {
                            r.mark_file("ground_colors");
                            return Err(r.bad(
                                "ground_colors",
                                format!("{a:?}, {b:?}"),
                                "color components must be finite and ≥ 0",
                            ));
                        }
                    }
                    GroundChoice::Plane {
                        height: plane.height,
                        check_size: r.in_range("check_size", plane.check_size, 1e-6, 1e9)?,
                        colors: plane
                            .colors
                            .map(|[a, b]| [Vec3::from_array(a), Vec3::from_array(b)]),
                        mirror: r.in_range("ground_mirror", plane.mirror, 0.0, 1.0)?,
                    }
                }
                _ => GroundChoice::Source,
            }
        };
        let color3 = |v: Option<[f32; 3]>| v.map(Vec3::from_array);
        let background = r.pick("background", o.background, |f| {
            color3(f.environment.background)
        });
        let horizon = r.pick("horizon", None, |f| color3(f.environment.horizon));
        let zenith = r.pick("zenith", None, |f| color3(f.environment.zenith));
        for (name, color) in [
            ("background", background),
            ("horizon", horizon),
            ("zenith", zenith),
        ] {
            if let Some(c) = color.filter(|c| !c.is_finite() || c.min_element() < 0.0) {
                return Err(r.bad(name, c, "color components must be finite and ≥ 0"));
            }
        }
        let mirror = r.pick("mirror", o.mirror, |f| f.material.mirror);
        let transparency = r.pick("transparency", o.transparency, |f| f.material.transparency);
        let ior = r.pick("ior", o.ior, |f| f.material.ior);
        let specular = r.pick("specular", None, |f| f.material.specular);
        let shininess = r.pick("shininess", None, |f| f.material.shininess);
        let ambient = r.pick("ambient", None, |f| f.material.ambient);
        let ball_color = r.pick("color", None, |f| f.material.color);
        if let Some(c) = ball_color.filter(|c| c.iter().any(|x| !(x.is_finite() && *x >= 0.0))) {
            return Err(r.bad(
                "color",
                Vec3::from_array(c),
                "color components must be finite and ≥ 0",
            ));
        }
        Ok(Look {
            kernel,
            threshold,
            lights,
            ground,
            background,
            horizon,
            zenith,
            mirror: r.in_range("mirror", mirror, 0.0, 1.0)?,
            transparency: r.in_range("transparency", transparency, 0.0, 1.0)?,
            ior: r.in_range("ior", ior, 1.0, 4.0)?,
            specular: r.in_range("specular", specular, 0.0, 10.0)?,
            shininess: r.in_range("shininess", shininess, 0.0, 10_000.0)?,
            ambient: r.in_range("ambient", ambient, 0.0, 1.0)?,
            // `color_by` colors each ball; a single material color would hide it.
            ball_color: ball_color.filter(|_| !colored_by),
        })
    }

    fn resolve_camera(r: &mut Resolver<'_>, o: &Overrides) -> CameraTrack {
        let section = r.file.and_then(|f| f.camera.as_ref());
        let keyframes = section.map(|c| c.keyframes.clone()).unwrap_or_default();
        if !keyframes.is_empty() {
            r.mark_file("keyframes");
        }
        CameraTrack {
            position: r.pick("camera_pos", o.camera_pos, |_| {
                section?.position.map(Vec3::from_array)
            }),
            look_at: r.pick("look_at", o.look_at, |_| {
                section?.look_at.map(Vec3::from_array)
            }),
            up: r.pick("up", o.up, |_| section?.up.map(Vec3::from_array)),
            fov: r.pick("fov", o.fov, |_| section?.fov),
            keyframes,
        }
    }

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
    pub fn balls_of(
        &self,
        frame: &JobFrame,
        swirl: &[crate::scene::SwirlBall],
    ) -> Result<Vec<Ball>> {
        with_memory_budget(self.build.memory_budget_bytes, || {
            self.balls_of_within_budget(frame, swirl)
        })
    }

    fn balls_of_within_budget(
        &self,
        frame: &JobFrame,
        swirl: &[crate::scene::SwirlBall],
    ) -> Result<Vec<Ball>> {
        match &self.source {
            Source::Demo(_) => Ok(animate_swirl(swirl, frame.time)),
            Source::Balls(balls) => Ok(balls.clone()),
            Source::Trajectory(path, parts) => {
                let part = &parts[frame.number as usize];
                let particles = crate::particles::read_particles_part(path, self.format, part)?;
                crate::particles::to_balls(path, &particles, &self.ball_options)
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
                crate::particles::to_balls(path, &particles, &self.ball_options)
            }
        }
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
        if let Some(t) = look.threshold {
            scene.threshold = t;
        }
        scene.camera = self.camera.fixed(scene.camera);
        if let Some(lights) = &look.lights {
            scene.lights = lights.clone();
        }
        match &look.ground {
            GroundChoice::Source => {}
            GroundChoice::Off => scene.ground = None,
            GroundChoice::Plane {
                height,
                check_size,
                colors,
                mirror,
            } => {
                // The checks keep the source's size (a demo's is time-independent, so an
                // animation's frames match single frames at their times).
                let size = support_bounds(first).diagonal().max(1.0);
                let mut ground = scene.ground.unwrap_or(Ground::at(0.0, size));
                ground.height = height.unwrap_or(ground.height);
                ground.check_size = check_size.unwrap_or(ground.check_size);
                ground.colors = colors.unwrap_or(ground.colors);
                ground.mirror = mirror.unwrap_or(ground.mirror);
                scene.ground = Some(ground);
            }
        }
        if let Some(c) = look.background {
            scene.background = Background::Constant(c);
        } else if let Background::Sky { horizon, zenith } = scene.background {
            scene.background = Background::Sky {
                horizon: look.horizon.unwrap_or(horizon),
                zenith: look.zenith.unwrap_or(zenith),
            };
        }
        let m = &mut scene.material;
        m.mirror = look.mirror.unwrap_or(m.mirror);
        m.transparency = look.transparency.unwrap_or(m.transparency);
        m.ior = look.ior.unwrap_or(m.ior);
        m.specular = look.specular.unwrap_or(m.specular);
        m.shininess = look.shininess.unwrap_or(m.shininess);
        m.ambient = look.ambient.unwrap_or(m.ambient);
        scene.balls = Vec::new();
        let checked = Scene {
            camera: self.camera.at(
                self.frames.first().map_or(0.0, |f| f.camera_frame),
                scene.camera,
            ),
            ..scene.clone()
        };
        checked
            .validate()
            .map_err(|e| attribute(&self.origins, e))?;
        // Every frame's keyframed camera, before any frame is rendered (an interpolated field of
        // view of 270° once failed after frames were written).
        if !self.camera.keyframes.is_empty() {
            for frame in &self.frames {
                let camera = self.camera.at(frame.camera_frame, scene.camera);
                camera.validate().map_err(|e| Error::Setting {
                    name: "keyframes".into(),
                    origin: self
                        .origins
                        .get("keyframes")
                        .cloned()
                        .unwrap_or(Origin::Given),
                    value: format!("frame {}", frame.number),
                    reason: format!("its camera cannot be used: {e}"),
                })?;
            }
        }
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
                    let mut template = self.template_scene(&balls)?;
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
            name: "frames".into(),
            value: "none".into(),
            reason: "the job has no frames".into(),
        }))
    }

    /// The scene of frame `k` around its balls: the template, with the job's ball color and the
    /// frame's camera.
    pub fn frame_scene(&self, template: &Scene, k: usize, mut balls: Vec<Ball>) -> Scene {
        if let Some(color) = self.look.ball_color {
            for ball in &mut balls {
                ball.color = color;
            }
        }
        let mut scene = template.clone();
        scene.balls = balls;
        scene.camera = self.camera.at(self.frames[k].camera_frame, template.camera);
        scene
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

/// Where a job's frames go. `Sync`, so that a backend may report rows from its worker threads.
pub trait FrameSink: Sync {
    /// True when frame `number` is already done (an output on disk that `--skip-existing`
    /// keeps); the loop renders it not.
    fn exists(&self, _number: u32) -> bool {
        false
    }
    /// Frame `number` is built and about to be traced (its errors of input and budget are past).
    fn starting(&mut self, _number: u32) {}
    /// Rows of the current frame done so far.
    fn rows_done(&self, _rows: u32) {}
    /// Takes a rendered frame.
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()>;
    /// Told of an input frame that was skipped under [`OnError::Skip`].
    fn skipped(&mut self, _number: u32, _error: &Error) {}
}

/// A sink that hands each frame to a closure.
pub struct FnSink<F>(pub F);

impl<F: FnMut(u32, Frame) -> Result<()> + Sync> FrameSink for FnSink<F> {
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()> {
        (self.0)(number, frame)
    }
}

/// Milliseconds spent per stage, summed over frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Computing the demo's motion or reading the particle files.
    pub animate_ms: f64,
    /// Building the BVH on the CPU.
    pub build_ms: f64,
    /// Copying the arrays to the device (0 on the CPU).
    pub upload_ms: f64,
    /// Tracing (for a pipelined GPU run: the time the CPU spent submitting and waiting for the
    /// GPU, beyond what overlapped with its own work).
    pub trace_ms: f64,
    /// Copying the image back (0 on the CPU).
    pub readback_ms: f64,
    /// Handing frames to the sink (encoding and writing files).
    pub output_ms: f64,
}

/// What a job's run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JobReport {
    /// Frames rendered and handed to the sink, in order.
    pub rendered: Vec<u32>,
    /// Frames the sink already had.
    pub existing: Vec<u32>,
    /// Input frames skipped under [`OnError::Skip`], with why.
    pub skipped: Vec<(u32, String)>,
    /// Wall-clock time of the whole run.
    pub wall_ms: f64,
    /// Per-stage sums.
    pub stages: StageTimes,
    /// Rays traced over all frames.
    pub rays: u64,
    /// Whether the stages overlapped (GPU pipeline).
    pub pipelined: bool,
    /// Whether motion, build and trace all ran on the device (nothing but the image came back).
    pub device_resident: bool,
    /// The last frame's BVH statistics.
    pub last_bvh: Option<BuildStats>,
    /// The last frame's trace time.
    pub last_trace_ms: f64,
}

impl JobReport {
    /// Frames per second over the whole run.
    pub fn fps(&self) -> f64 {
        self.rendered.len() as f64 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// Million rays per second over the whole run.
    pub fn mrays_per_s(&self) -> f64 {
        self.rays as f64 / 1e6 / (self.wall_ms / 1e3).max(1e-9)
    }

    /// One line: fps and per-frame milliseconds of each stage.
    pub fn summary(&self) -> String {
        let n = self.rendered.len().max(1) as f64;
        let s = &self.stages;
        format!(
            "{} frames in {:.2} s: {:.2} fps, {:.1} Mrays/s; per frame: animate {:.2} ms, build {:.2} ms, \
             upload {:.2} ms, trace {:.2} ms{}, readback {:.2} ms, output {:.2} ms ({})",
            self.rendered.len(),
            self.wall_ms / 1e3,
            self.fps(),
            self.mrays_per_s(),
            s.animate_ms / n,
            s.build_ms / n,
            s.upload_ms / n,
            s.trace_ms / n,
            if self.pipelined { " (waited)" } else { "" },
            s.readback_ms / n,
            s.output_ms / n,
            match (self.device_resident, self.pipelined) {
                (true, true) => {
                    "on the device: motion, build and trace of frame N+1 are submitted before frame N is read back"
                }
                (true, false) => "on the device, stages one after another",
                (false, true) => "pipelined: the CPU builds frame N+1 while the GPU traces frame N",
                (false, false) => "stages one after another",
            }
        )
    }
}

/// The frame loop, one frame after another: balls, scene, BVH, trace (and the EXR layers), sink.
/// Every [`Backend`]'s `render_frames` defaults to it.
///
/// A frame the sink already has is not rendered (though it may still be read for the template:
/// a sequence's template is made from its first file, so that a resumed sequence, or any range of
/// it rendered apart, does not jump). An
/// unreadable input frame ends the job, or with [`OnError::Skip`] is reported and passed.
pub fn render_serially<B: Backend + ?Sized>(
    backend: &B,
    job: &RenderJob,
    sink: &mut dyn FrameSink,
) -> Result<JobReport> {
    let start = Instant::now();
    job.settings.validate()?;
    let swirl = job.swirl();
    let mut report = JobReport::default();
    // A template frame that reads gives the template; one that does not leaves it to the
    // job's first readable frame (whose own error, if any, is reported by the loop).
    let mut template: Option<Scene> = match &job.template_from {
        Some(frame) => match job.balls_of(frame, &swirl) {
            Ok(balls) => Some(job.template_scene(&balls)?),
            Err(_) => None,
        },
        None => None,
    };
    for (k, frame) in job.frames.iter().enumerate() {
        crate::render::check_cancel(&job.cancel)?;
        let exists = sink.exists(frame.number);
        if exists && template.is_some() {
            report.existing.push(frame.number);
            continue;
        }
        let t = Instant::now();
        let balls = match job.balls_of(frame, &swirl) {
            Ok(balls) => balls,
            Err(_) if exists => {
                report.existing.push(frame.number);
                continue;
            }
            Err(e) if job.on_error == OnError::Skip && e.is_bad_input() => {
                sink.skipped(frame.number, &e);
                report.skipped.push((frame.number, e.to_string()));
                continue;
            }
            Err(e) => return Err(e),
        };
        report.stages.animate_ms += ms_since(t);
        let template = match &template {
            Some(template) => template,
            None => template.insert(job.template_scene(&balls)?),
        };
        if exists {
            report.existing.push(frame.number);
            continue;
        }
        let t = Instant::now();
        let scene = job.frame_scene(template, k, balls);
        // Refused input gets its one line before the sink announces the frame.
        job.build
            .check_budget_with(scene.balls.len(), job.settings.image_bytes())?;
        sink.starting(frame.number);
        let rows = |rows: u32| sink.rows_done(rows);
        let (image, build) = if job.exr_layers {
            let bvh = backend.build_bvh(&scene, &job.build)?;
            let image =
                backend.render_frame_until(&scene, &bvh, &job.settings, &rows, &job.cancel)?;
            report.last_trace_ms = image.trace_ms;
            let image = crate::render::with_exr_layers(image, &job.settings, |settings| {
                backend.render_frame_until(&scene, &bvh, settings, &|_| {}, &job.cancel)
            })?;
            (image, bvh.stats)
        } else {
            let (image, build) =
                backend.build_and_render(&scene, &job.build, &job.settings, &rows, &job.cancel)?;
            report.last_trace_ms = image.trace_ms;
            (image, build)
        };
        let build_ms = build.total_ms();
        report.stages.build_ms += build_ms;
        report.stages.trace_ms += (ms_since(t) - build_ms).max(0.0);
        report.rays += image.rays;
        report.last_bvh = Some(build);
        let t = Instant::now();
        sink.frame(frame.number, image)?;
        report.stages.output_ms += ms_since(t);
        report.rendered.push(frame.number);
    }
    report.wall_ms = ms_since(start);
    Ok(report)
}

/// Milliseconds since `t`.
pub fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
