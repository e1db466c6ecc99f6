//! Resolving a job: the caller's settings over a scene file's, every value checked against its
//! table entry, then the source, frames, image, look and camera, each from its settings. Errors
//! name the setting and where it came from ([`Error::Setting`]).

use super::shutter::{Shutter, ShutterPosition};
use super::sph::SphUnits;
use super::{CameraTrack, GroundChoice, JobFrame, Look, OnError, RenderJob, Source};
use crate::bvh::BuildParams;
use crate::error::{Error, Result, SettingOrigin};
use crate::frame::{Aov, RenderSettings};
use crate::input::with_memory_budget;
use crate::integrator::path;
use crate::kernel::Kernel;
use crate::model::BallSet;
use crate::particles::{colormap::Colormap, format_named, BallOptions, Format};
use crate::scene::Demo;
use crate::scene_file::SceneFile;
use crate::sequence::{FrameRange, InputSequence};
use crate::settings::{self, default, name, Kind, Name, Settings};
use glam::Vec3;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// `max_depth` under the path integrator unless given.
pub const PATH_MAX_DEPTH: u32 = 8;

/// The fewest frames per second a job takes (one frame every 1000 s): below it a sequence's
/// frame times, n / fps, leave any scene's scale.
pub const MIN_FPS: f32 = 1e-3;
/// The most frames per second a job takes.
pub const MAX_FPS: f32 = 1e6;

pub use crate::settings::shown;

/// The most rays a Whitted frame's ray tree may reach (about an hour on two cores).
pub const MAX_WHITTED_RAYS: f64 = 1e10;

/// A setting's value as an error shows it.
fn shown_value(value: &toml::Value) -> String {
    match value {
        toml::Value::Float(v) => shown(*v as f32),
        toml::Value::String(s) => s.clone(),
        toml::Value::Array(items) => {
            let items: Vec<String> = items.iter().map(shown_value).collect();
            format!("[{}]", items.join(", "))
        }
        other => other.to_string(),
    }
}

/// The merged settings of a job, and where each value came from.
pub(super) struct Resolver {
    /// The caller's values over the scene file's.
    pub values: Settings,
    origins: BTreeMap<&'static str, SettingOrigin>,
}

impl Resolver {
    /// The caller's values over `file`'s; a source the caller gives (balls, a file, a demo)
    /// replaces the file's source as a whole. Every value is checked against its entry.
    fn new(file: Option<&SceneFile>, given: &Settings) -> Result<Resolver> {
        let mut from_file = file.map(|f| f.values.clone()).unwrap_or_default();
        if given.balls.is_some() || given.particles.is_some() || given.demo.is_some() {
            from_file.clear(name::particles);
            from_file.clear(name::demo);
        }
        // A ground height the caller gives brings back a plane the file turned off.
        if given.ground.is_some() {
            from_file.clear(name::no_ground);
        }
        let mut origins = BTreeMap::new();
        for name in given.names_set() {
            origins.insert(name, SettingOrigin::Caller);
        }
        if let Some(file) = file {
            for name in from_file.names_set() {
                origins
                    .entry(name)
                    .or_insert_with(|| SettingOrigin::SceneFile {
                        path: file.path.clone(),
                        key: settings::scene_key(name),
                    });
            }
        }
        let r = Resolver {
            values: given.clone().over(from_file),
            origins,
        };
        r.check_values()?;
        Ok(r)
    }

    /// Every number against its entry's check, every color's components from 0 to
    /// [`crate::light::MAX_RADIANCE`].
    fn check_values(&self) -> Result<()> {
        for spec in settings::all() {
            let Some(value) = self.values.value(spec.setting()) else {
                continue;
            };
            let number = match &value {
                toml::Value::Float(v) => Some(*v),
                toml::Value::Integer(v) => Some(*v as f64),
                _ => None,
            };
            if let Some(problem) = number.and_then(|v| spec.check.problem(v)) {
                return Err(self.bad(spec.setting(), shown_value(&value), problem));
            }
            let components = |v: &toml::Value| -> Vec<f64> {
                fn walk(v: &toml::Value, out: &mut Vec<f64>) {
                    match v {
                        toml::Value::Float(x) => out.push(*x),
                        toml::Value::Integer(x) => out.push(*x as f64),
                        toml::Value::Array(items) => items.iter().for_each(|i| walk(i, out)),
                        _ => {}
                    }
                }
                let mut out = Vec::new();
                walk(v, &mut out);
                out
            };
            let most = f64::from(crate::light::MAX_RADIANCE);
            if matches!(spec.kind, Kind::Color | Kind::ColorPair)
                && components(&value)
                    .iter()
                    .any(|c| !(c.is_finite() && (0.0..=most).contains(c)))
            {
                return Err(self.bad(
                    spec.setting(),
                    shown_value(&value),
                    "color components must be between 0 and 1e20",
                ));
            }
        }
        Ok(())
    }

    pub(super) fn origin(&self, name: Name) -> SettingOrigin {
        self.origins
            .get(name.as_str())
            .cloned()
            .unwrap_or(SettingOrigin::Caller)
    }

    /// True when `name` was set (by the caller or the file).
    pub(super) fn is_set(&self, name: Name) -> bool {
        self.origins.contains_key(name.as_str())
    }

    /// How an error's reason names another setting: by its key when a scene file gave it.
    pub(super) fn called(&self, name: Name) -> String {
        match self.origin(name) {
            SettingOrigin::SceneFile { key, .. } => key,
            SettingOrigin::Caller => name.to_string(),
        }
    }

    /// [`Resolver::called`] of a name from the table's data (`requires`, `conflicts`).
    pub(super) fn called_str(&self, name: &str) -> String {
        settings::spec(name).map_or(name.to_string(), |spec| self.called(spec.setting()))
    }

    /// The value of `name` as an error shows it (empty when unset).
    pub(super) fn shown(&self, name: Name) -> String {
        self.values
            .value(name)
            .as_ref()
            .map_or(String::new(), shown_value)
    }

    pub(super) fn bad(
        &self,
        name: Name,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Error {
        Error::Setting {
            name: name.to_string(),
            origin: self.origin(name),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A named value: `lookup` of the name, or an error listing the known names.
    pub(super) fn named<T>(
        &self,
        name: Name,
        value: Option<&String>,
        lookup: impl Fn(&str) -> Option<T>,
    ) -> Result<Option<T>> {
        let known = match settings::spec(name.as_str()).map(|s| s.kind) {
            Some(Kind::Choice(names)) => names,
            _ => &[],
        };
        value
            .map(|v| {
                lookup(v).ok_or_else(|| {
                    self.bad(
                        name,
                        v,
                        format!(
                            "unknown {} (expected {})",
                            name.as_str().replace('_', " "),
                            crate::one_of(known)
                        ),
                    )
                })
            })
            .transpose()
    }
}

/// A library error about a setting, told with where the setting came from.
pub(super) fn attribute(origins: &BTreeMap<&'static str, SettingOrigin>, error: Error) -> Error {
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

/// The frames of a job and the frame its template comes from.
struct Frames {
    source: Source,
    frames: Vec<JobFrame>,
    template_from: Option<JobFrame>,
}

impl RenderJob {
    /// Resolves a job from a scene file (if any) and the caller's settings, checking every
    /// value; errors name the setting and where it came from ([`Error::Setting`]).
    pub fn resolve(file: Option<&SceneFile>, given: &Settings) -> Result<RenderJob> {
        let r = Resolver::new(file, given)?;
        Self::resolve_with(&r).map_err(|e| attribute(&r.origins, e))
    }

    fn resolve_with(r: &Resolver) -> Result<RenderJob> {
        let v = &r.values;
        Self::check_requirements(r)?;
        if v.particles
            .as_ref()
            .is_some_and(|p| p.as_os_str().is_empty())
        {
            return Err(r.bad(name::particles, "''", "an empty file name"));
        }
        let format = r.named(name::format, v.format.as_ref(), format_named)?;
        let colormap = r.named(name::colormap, v.colormap.as_ref(), Colormap::from_name)?;
        let range = v.range.map(|[a, b]| (a, b));
        if let Some((a, b)) = range {
            if !(a.is_finite() && b.is_finite() && a < b) {
                return Err(r.bad(name::range, format!("{a},{b}"), "needs finite A < B"));
            }
        }
        let sph = SphUnits::resolve(r)?;
        let ball_options = BallOptions {
            radius_attr: v.radius_attr.clone(),
            radius: match sph {
                Some(sph) => Some(sph.support),
                None => match v.radius {
                    Some(radius)
                        if !(crate::model::MIN_RADIUS..=crate::model::MAX_MAGNITUDE)
                            .contains(&radius) =>
                    {
                        return Err(r.bad(
                            name::radius,
                            shown(radius),
                            format!(
                                "must be from {:e} to {:e}",
                                crate::model::MIN_RADIUS,
                                crate::model::MAX_MAGNITUDE
                            ),
                        ))
                    }
                    radius => radius,
                },
            },
            force_radius: sph.is_some(),
            radius_scale: v.radius_scale,
            color_by: v.color_by.clone(),
            colormap: colormap.unwrap_or(Colormap::Viridis),
            range,
            // Read only for motion blur: a still frame needs none, and many files have none.
            velocities: v
                .shutter
                .is_some_and(|s| s > 0.0)
                .then(|| v.velocity_attr.clone()),
        };

        let fps = v.fps.unwrap_or(default::fps);
        if !(fps.is_finite() && (MIN_FPS..=MAX_FPS).contains(&fps)) {
            return Err(r.bad(
                name::fps,
                shown(fps),
                format!("must be a number from {MIN_FPS} to {MAX_FPS}"),
            ));
        }
        let shutter = Self::resolve_shutter(r, fps)?;
        let time = v.time.unwrap_or(default::time);
        // Finding a file's frames reads it (a trajectory's timesteps, a stream kept for the
        // process): within the job's budget, as its frames are read later.
        let budget = v
            .memory_budget
            .map_or(BuildParams::fast().memory_budget_bytes, |mib| {
                mib.saturating_mul(1 << 20)
            });
        let Frames {
            source,
            frames,
            template_from,
        } = with_memory_budget(budget, || Self::resolve_frames(r, sph, fps, time, format))?;
        if r.is_set(name::time) && v.frames.is_some() {
            return Err(r.bad(
                name::time,
                time,
                "a single frame's time; frames have theirs (n / fps)",
            ));
        }
        let (settings, build) = Self::resolve_image(r, &source)?;
        let on_error = r
            .named(name::on_error, v.on_error.as_ref(), OnError::from_name)?
            .unwrap_or(OnError::Stop);
        let mut source = source;
        if let (Source::Balls(balls), Some(path)) = (&mut source, &frames[0].file) {
            *balls = with_memory_budget(build.memory_budget_bytes, || {
                let particles = crate::particles::read_particles(path, format)?;
                crate::particles::to_ball_set(path, &particles, &ball_options)
            })?;
        }
        let job = RenderJob {
            source,
            ball_options,
            format,
            // An environment map is read within the budget too.
            look: with_memory_budget(build.memory_budget_bytes, || Self::resolve_look(r, sph))?,
            camera: Self::resolve_camera(r),
            settings,
            build,
            frames,
            animated: v.frames.is_some(),
            fps,
            on_error,
            shutter,
            exr_layers: false,
            pipeline: true,
            origins: r.origins.clone(),
            cancel: Arc::new(AtomicBool::new(false)),
            pass_progress: Default::default(),
            template_from,
        };
        // Demos and given balls make their template now, so that a camera or light that cannot
        // be rendered is refused before any work (a sequence's waits for its first frame).
        match &job.source {
            Source::Demo(_) => job.template_scene(&[]).map(drop)?,
            Source::Balls(balls) => job.template_scene(&balls.balls).map(drop)?,
            Source::Sequence(_) | Source::Collection(_) | Source::Trajectory(..) => {}
        }
        Self::check_ray_tree(r, &job)?;
        Ok(job)
    }

    /// Motion blur's shutter: `None` when it is closed (0, the default).
    fn resolve_shutter(r: &Resolver, fps: f32) -> Result<Option<Shutter>> {
        let v = &r.values;
        let position = r
            .named(
                name::shutter_position,
                v.shutter_position.as_ref(),
                ShutterPosition::from_name,
            )?
            .unwrap_or_default();
        let fraction = v.shutter.unwrap_or(default::shutter);
        if fraction <= 0.0 {
            for unused in [name::shutter_position, name::frame_interval] {
                if r.is_set(unused) {
                    return Err(r.bad(
                        unused,
                        r.shown(unused),
                        "applies to motion blur, and --shutter is 0 (off)",
                    ));
                }
            }
            return Ok(None);
        }
        let interval = v.frame_interval.unwrap_or(1.0 / fps);
        Ok(Some(Shutter::new(fraction, interval, position)))
    }

    /// Refuses a Whitted frame whose ray tree can pass [`MAX_WHITTED_RAYS`]: with transparency
    /// every bounce on a blob can spawn two rays, so depth d reaches 2^d rays a sample unless
    /// the weight bailout prunes them. A ray's children weigh no more than it in all (the
    /// mirror's and Fresnel's shares of it), so at most 1/w of the rays k bounces deep keep a
    /// weight of w or more: min(2^k, 1/w) rays at each depth.
    fn check_ray_tree(r: &Resolver, job: &RenderJob) -> Result<()> {
        let v = &r.values;
        let transparency = v
            .transparency
            .unwrap_or(crate::scene::Material::default().transparency);
        if job.look.integrator.spec().random_samples || transparency <= 0.0 {
            return Ok(());
        }
        let weight = f64::from(job.look.min_ray_weight);
        let depth = job.settings.max_depth;
        let per_sample: f64 = (0..=depth)
            .map(|k| {
                let all = 2f64.powi(k as i32);
                if weight > 0.0 {
                    all.min(1.0 / weight)
                } else {
                    all
                }
            })
            .sum();
        let samples = f64::from(job.settings.width)
            * f64::from(job.settings.height)
            * f64::from(job.settings.spp);
        let rays = per_sample * samples;
        if rays > MAX_WHITTED_RAYS {
            return Err(r.bad(
                name::max_depth,
                depth,
                format!(
                    "with transparency the ray tree can reach {rays:.1e} rays a frame (a weight \
                     bailout of {} prunes too little); lower max_depth or raise min_ray_weight",
                    shown(weight as f32),
                ),
            ));
        }
        Ok(())
    }

    /// The source and its frames: the caller's balls, a collection, a sequence, a trajectory,
    /// one particle file, or a demo (paper-1k when nothing is given).
    fn resolve_frames(
        r: &Resolver,
        sph: Option<SphUnits>,
        fps: f32,
        time: f32,
        format: Option<Format>,
    ) -> Result<Frames> {
        let v = &r.values;
        let frames_text = v.frames.clone();
        let range_of = |text: &String| -> Result<FrameRange> {
            let range = FrameRange::parse(text)?;
            if range.count() > crate::sequence::MAX_FRAMES {
                return Err(Error::InvalidParameter {
                    name: name::frames.to_string(),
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
        let numbered = |n: u32| JobFrame {
            number: n,
            time: n as f32 / fps,
            camera_frame: n as f32,
            file: None,
        };
        let single = |file: Option<PathBuf>| JobFrame {
            number: 0,
            time,
            camera_frame: time * fps,
            file,
        };
        let done = |source, frames, template_from| {
            Ok(Frames {
                source,
                frames,
                template_from,
            })
        };
        if let Some(balls) = &v.balls {
            if let Some(text) = frames_text {
                return Err(r.bad(name::frames, text, "given balls make one frame"));
            }
            balls.validate()?;
            let mut balls = balls.clone();
            if let Some(sph) = sph {
                if !balls.shapes.is_empty() {
                    // (The value as given, not the support it makes.)
                    return Err(r.bad(
                        name::particle_radius,
                        r.shown(name::particle_radius),
                        "sets the radius of spherical balls; given ellipsoids carry their own",
                    ));
                }
                for ball in &mut balls.balls {
                    ball.support_radius = sph.support;
                }
            }
            return done(Source::Balls(balls), vec![single(None)], None);
        }
        let Some(path) = v.particles.clone() else {
            let name = v.demo.clone().unwrap_or_else(|| "paper-1k".into());
            let demo = r
                .named(name::demo, Some(&name), Demo::from_name)?
                .expect("a name was given");
            let frames = match &frames_text {
                Some(text) => range_of(text)?.frames().into_iter().map(numbered).collect(),
                None => vec![single(None)],
            };
            return done(Source::Demo(demo), frames, None);
        };
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("pvd"))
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
            return done(Source::Collection(path), frames, first);
        }
        if let Some(sequence) = InputSequence::from_path(&path) {
            let found = sequence.find()?;
            let with_file = |(n, p): &(u32, PathBuf)| JobFrame {
                file: Some(p.clone()),
                ..numbered(*n)
            };
            let mut frames: Vec<JobFrame> = found.iter().map(with_file).collect();
            if let Some(text) = &frames_text {
                let wanted = range_of(text)?.frames();
                if !found.iter().any(|(n, _)| wanted.binary_search(n).is_ok()) {
                    return Err(r.bad(
                        name::frames,
                        text,
                        format!(
                            "no file of {} has a number in that range",
                            sequence.display()
                        ),
                    ));
                }
                // Every number in the range is a frame; one without a file is a missing
                // frame, reported like a corrupt one.
                frames = wanted.into_iter().map(numbered).collect();
                for frame in &mut frames {
                    frame.file = found
                        .binary_search_by_key(&frame.number, |(m, _)| *m)
                        .ok()
                        .map(|i| found[i].1.clone());
                }
            }
            let template_from = found.first().map(with_file);
            return done(Source::Sequence(sequence), frames, template_from);
        }
        let parts = crate::particles::file_parts(&path, format)?;
        if !parts.is_empty() {
            let (frames, first) = Self::indexed_frames(
                r,
                wanted()?,
                parts.iter().map(|part| (part.time, path.clone())),
                |count| format!("{} has {count} frames (0..{count})", path.display()),
            )?;
            return done(Source::Trajectory(path, parts), frames, first);
        }
        if let Some(text) = frames_text {
            return Err(r.bad(
                name::frames,
                text,
                "frames of a particle file need a sequence: put {} where the file names number the frames",
            ));
        }
        // Read once every setting is checked (the file may be large).
        done(
            Source::Balls(BallSet::default()),
            vec![single(Some(path))],
            None,
        )
    }

    /// The image settings and the BVH build preset, with the memory budget checked against the
    /// image's buffers.
    fn resolve_image(r: &Resolver, source: &Source) -> Result<(RenderSettings, BuildParams)> {
        let v = &r.values;
        let defaults = match source {
            Source::Demo(demo) => demo.render_settings(),
            _ => RenderSettings::new(640, 480),
        };
        let settings = RenderSettings {
            width: v.width.unwrap_or(defaults.width),
            height: v.height.unwrap_or(defaults.height),
            spp: v.spp.unwrap_or(defaults.spp),
            max_depth: v.max_depth.unwrap_or(
                if v.integrator.as_deref() == Some(path::INTEGRATOR.name) {
                    PATH_MAX_DEPTH
                } else {
                    defaults.max_depth
                },
            ),
            aov: r.named(name::aov, v.aov.as_ref(), Aov::from_name)?,
            denoise: v.denoise.unwrap_or(false),
            guides: false,
        };
        settings.validate()?;
        if settings.denoise {
            // Refused before any frame renders: where OIDN was looked for and how to get it.
            crate::denoise::check_available()?;
        }
        let mut build = BuildParams::fast();
        build.max_leaf_size = v.leaf_size.unwrap_or(default::leaf_size);
        if let Some(mib) = v.memory_budget {
            build.memory_budget_bytes = mib.saturating_mul(1 << 20);
        }
        // The image's buffers are allocated whatever the scene: refused up front when they
        // alone pass the budget (each frame then checks them with its BVH's).
        if settings.image_bytes() > build.memory_budget_bytes {
            let (name, size) = if r.is_set(name::width) {
                (name::width, settings.width)
            } else {
                (name::height, settings.height)
            };
            return Err(r.bad(
                name,
                format!("{size} (a {}×{} image)", settings.width, settings.height),
                format!(
                    "the image needs about {} bytes, more than the memory budget of {} bytes (--memory-budget MIB raises it)",
                    settings.image_bytes(),
                    build.memory_budget_bytes
                ),
            ));
        }
        Ok((settings, build))
    }

    /// Frames 0, 1, … of a collection or trajectory, one per `(time, file)`, kept to the
    /// `--frames` range when one is given (its text and numbers; `none_left` says why it keeps
    /// nothing), and the first of them all (the template).
    fn indexed_frames(
        r: &Resolver,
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
                return Err(r.bad(name::frames, text, none_left(count)));
            }
        }
        Ok((frames, first))
    }

    /// A setting given without one it requires (the table's `requires`, which the CLI's
    /// parser checks too) is refused, whoever gave it: a scene file and Python as the CLI. Balls
    /// given as arrays are particles.
    fn check_requirements(r: &Resolver) -> Result<()> {
        let given = |name: &str| {
            settings::spec(name).is_some_and(|spec| r.is_set(spec.setting()))
                || (name == name::particles.as_str() && r.values.balls.is_some())
        };
        for spec in settings::all()
            .iter()
            .filter(|spec| r.is_set(spec.setting()))
        {
            if let Some(missing) = spec.requires.iter().find(|&&other| !given(other)) {
                return Err(r.bad(
                    spec.setting(),
                    r.shown(spec.setting()),
                    format!("applies with {}: give it too", r.called_str(missing)),
                ));
            }
        }
        Ok(())
    }

    fn resolve_look(r: &Resolver, sph: Option<SphUnits>) -> Result<Look> {
        let v = &r.values;
        let mut kernel = r.named(name::kernel, v.kernel.as_ref(), Kernel::from_name)?;
        let mut threshold = v.threshold;
        let mut sph_volume = None;
        if let Some(sph) = sph {
            if let Some(t) = threshold {
                return Err(r.bad(
                    name::threshold,
                    t,
                    "with particle_radius the threshold is surface_threshold × the rest field; give surface_threshold",
                ));
            }
            // SPH data: the SPH cubic spline unless another kernel is asked for.
            let k = *kernel.get_or_insert(Kernel::Cubic);
            let rest_field = super::rest_field(k, sph.support, sph.spacing);
            threshold = Some(sph.surface_threshold * rest_field);
            let weights = r
                .named(name::sph_weights, v.sph_weights.as_ref(), |w| {
                    settings::SPH_WEIGHTS.iter().position(|&n| n == w)
                })?
                .unwrap_or(0);
            if settings::SPH_WEIGHTS[weights] == "volume" {
                sph_volume = Some(super::SphVolume {
                    kernel: k,
                    rest_field,
                });
            }
        }
        let integrator = Self::resolve_integrator(r)?;
        let lights = Self::resolve_lights(r, integrator)?;
        let environment = Self::resolve_environment(r)?;
        let ground = if v.no_ground == Some(true) {
            GroundChoice::Off
        } else if [
            name::ground,
            name::check_size,
            name::ground_colors,
            name::ground_mirror,
            name::ground_roughness,
        ]
        .into_iter()
        .any(|name| r.is_set(name))
        {
            GroundChoice::Plane {
                height: v.ground,
                check_size: v.check_size,
                colors: v
                    .ground_colors
                    .map(|[a, b]| [Vec3::from_array(a), Vec3::from_array(b)]),
                mirror: v.ground_mirror,
                roughness: v.ground_roughness,
            }
        } else {
            GroundChoice::Source
        };
        let color3 = |c: Option<[f32; 3]>| c.map(Vec3::from_array);
        let mut scene_values: Vec<(Name, toml::Value)> = settings::all()
            .iter()
            .filter(|spec| {
                (spec.scene.is_some() || spec.sets.is_some()) && spec.setting() != name::threshold
            })
            .filter_map(|spec| Some((spec.setting(), r.values.value(spec.setting())?)))
            .collect();
        if let Some(t) = threshold {
            scene_values.push((name::threshold, toml::Value::Float(f64::from(t))));
        }
        Ok(Look {
            kernel,
            lights,
            environment,
            ground,
            background: color3(v.background),
            horizon: color3(v.horizon),
            zenith: color3(v.zenith),
            scene_values,
            // `color_by` colors each ball; a single material color would hide it.
            ball_color: v.color.filter(|_| v.color_by.is_none()),
            anisotropy: Self::resolve_anisotropy(r)?,
            sph_volume,
            integrator,
            lens: Self::resolve_lens(r)?,
            ao_distance: Self::resolve_ao_distance(r)?,
            indirect_clamp: v.clamp,
            min_ray_weight: v.min_ray_weight.unwrap_or(default::min_ray_weight),
        })
    }

    fn resolve_anisotropy(
        r: &Resolver,
    ) -> Result<Option<crate::model::anisotropy::AnisotropyParams>> {
        let v = &r.values;
        if v.anisotropic != Some(true) {
            return Ok(None);
        }
        let params = crate::model::anisotropy::AnisotropyParams {
            radius: v.aniso_radius,
            max_ratio: v.aniso_max_ratio.unwrap_or(default::aniso_max_ratio),
            min_neighbours: v
                .aniso_min_neighbors
                .unwrap_or(default::aniso_min_neighbors) as usize,
            smoothing: v.aniso_smoothing.unwrap_or(default::aniso_smoothing),
        };
        Ok(Some(params))
    }

    fn resolve_camera(r: &Resolver) -> CameraTrack {
        let v = &r.values;
        let vec3 = |c: Option<[f32; 3]>| c.map(Vec3::from_array);
        CameraTrack {
            position: vec3(v.camera_pos),
            look_at: vec3(v.look_at),
            up: vec3(v.up),
            fov: v.fov,
            keyframes: v.keyframes.clone().unwrap_or_default(),
        }
    }
}
