//! Scene files (`metaray render scene.toml`): the particle source, surface, camera with
//! keyframes, lights, material, ground, environment, image and output in one TOML file, described
//! in docs/scene-format.md. Unknown keys and bad values are errors naming the key and its line.

use crate::camera::Camera;
use crate::error::{Error, Result};
use glam::Vec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A scene file as written; every part is optional, and command-line flags override it.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Where the balls come from.
    #[serde(default)]
    pub particles: ParticlesSection,
    /// Kernel and threshold.
    #[serde(default)]
    pub surface: SurfaceSection,
    /// The camera, fixed or keyframed.
    pub camera: Option<CameraSection>,
    /// Point lights (replace the default two).
    #[serde(default)]
    pub lights: Vec<LightSection>,
    /// The metaballs' material.
    #[serde(default)]
    pub material: MaterialSection,
    /// The checkered ground plane, or `false` for none.
    pub ground: Option<GroundSection>,
    /// Sky or constant background.
    #[serde(default)]
    pub environment: EnvironmentSection,
    /// Image size and sampling.
    #[serde(default)]
    pub image: ImageSection,
    /// Where frames go.
    #[serde(default)]
    pub output: OutputSection,
    /// The file it was read from (names it in messages).
    #[serde(skip)]
    pub path: PathBuf,
}

/// `[particles]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParticlesSection {
    /// A particle file or a `{}` sequence, relative to the scene file.
    pub file: Option<PathBuf>,
    /// A built-in demo instead of a file.
    pub demo: Option<String>,
    /// The file's format when its extension does not say.
    pub format: Option<String>,
    /// Radius for files without one.
    pub radius: Option<f32>,
    /// Attribute holding the radii.
    pub radius_attr: Option<String>,
    /// Multiplier on every radius.
    pub radius_scale: Option<f32>,
    /// SPH particle radius (splashsurf's `--particle-radius`).
    pub particle_radius: Option<f32>,
    /// SPH smoothing length in particle radii (default 2).
    pub smoothing_length: Option<f32>,
}

/// `[surface]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SurfaceSection {
    /// `povray`, `wyvill`, `wendland` or `cubic`.
    pub kernel: Option<String>,
    /// Iso-value.
    pub threshold: Option<f32>,
    /// SPH surface threshold in units of the rest field (with `particle_radius`; default 0.6).
    pub surface_threshold: Option<f32>,
}

/// `[camera]`: a fixed camera, or keyframes interpolated over the frames.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Position.
    pub position: Option<[f32; 3]>,
    /// Target.
    pub look_at: Option<[f32; 3]>,
    /// Up direction.
    pub up: Option<[f32; 3]>,
    /// Vertical field of view in degrees.
    pub fov: Option<f32>,
    /// Keyframes; between two, position, target, up and field of view are interpolated linearly.
    #[serde(default)]
    pub keyframes: Vec<CameraKeyframe>,
}

/// `[[camera.keyframes]]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyframe {
    /// Frame number.
    pub frame: u32,
    /// Position.
    pub position: [f32; 3],
    /// Target.
    pub look_at: [f32; 3],
    /// Up direction (default +y).
    pub up: Option<[f32; 3]>,
    /// Field of view (default: the camera's, or 40°).
    pub fov: Option<f32>,
}

/// `[[lights]]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    /// Position.
    pub position: [f32; 3],
    /// Linear RGB intensity (default 0.8 grey).
    pub intensity: Option<[f32; 3]>,
}

/// `[material]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// One color for every ball (linear RGB), instead of the file's.
    pub color: Option<[f32; 3]>,
    /// Color by this attribute through `colormap`.
    pub color_by: Option<String>,
    /// Colormap of `color_by`.
    pub colormap: Option<String>,
    /// Values at the colormap's ends.
    pub range: Option<[f32; 2]>,
    /// Blinn–Phong weight.
    pub specular: Option<f32>,
    /// Blinn–Phong exponent.
    pub shininess: Option<f32>,
    /// Mirror reflectance (0–1).
    pub mirror: Option<f32>,
    /// Refracted fraction (0–1).
    pub transparency: Option<f32>,
    /// Index of refraction.
    pub ior: Option<f32>,
    /// Ambient term.
    pub ambient: Option<f32>,
}

/// `[ground]`, or `ground = false`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum GroundSection {
    /// `ground = false` (or `true` for the default plane).
    Enabled(bool),
    /// A plane with settings.
    Plane(GroundPlane),
}

/// `[ground]` with settings.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GroundPlane {
    /// Height of the plane (y up).
    pub height: Option<f32>,
    /// Checker cell size.
    pub check_size: Option<f32>,
    /// The two checker colors.
    pub colors: Option<[[f32; 3]; 2]>,
    /// Reflectance.
    pub mirror: Option<f32>,
}

/// `[environment]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSection {
    /// A constant background color, instead of the sky.
    pub background: Option<[f32; 3]>,
    /// Sky color at the horizon.
    pub horizon: Option<[f32; 3]>,
    /// Sky color at the zenith.
    pub zenith: Option<[f32; 3]>,
}

/// `[image]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImageSection {
    /// Width in pixels.
    pub width: Option<u32>,
    /// Height in pixels.
    pub height: Option<u32>,
    /// Samples per pixel.
    pub samples: Option<u32>,
    /// Bounces.
    pub max_depth: Option<u32>,
}

/// `[output]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Output file or pattern (relative to the working directory, like `-o`).
    pub path: Option<String>,
    /// Frames to render (`A..B[:STEP]`).
    pub frames: Option<String>,
    /// Animation clock for demos and keyframes.
    pub fps: Option<f32>,
}

impl SceneFile {
    /// Reads and checks a scene file; a relative particle path is taken from the scene file's
    /// folder (the output path, like `-o`, from the working directory).
    pub fn read(path: &Path) -> Result<SceneFile> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut scene = SceneFile::parse(&text, path)?;
        let base = path.parent().filter(|p| !p.as_os_str().is_empty());
        if let Some(base) = base {
            if let Some(file) = &scene.particles.file {
                if file.is_relative() {
                    scene.particles.file = Some(base.join(file));
                }
            }
        }
        Ok(scene)
    }

    /// Parses scene-file text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<SceneFile> {
        let mut scene: SceneFile = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(1, |s| {
                1 + text[..s.start.min(text.len())].matches('\n').count()
            });
            Error::Parse {
                path: path.to_path_buf(),
                line,
                reason: e.message().trim().replace('\n', " "),
            }
        })?;
        scene.path = path.to_path_buf();
        if scene.particles.file.is_some() && scene.particles.demo.is_some() {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                line: line_of(text, "demo"),
                reason: "[particles] takes either file or demo, not both".into(),
            });
        }
        if let Some(camera) = &scene.camera {
            let mut frames: Vec<u32> = camera.keyframes.iter().map(|k| k.frame).collect();
            frames.sort_unstable();
            if frames.windows(2).any(|w| w[0] == w[1]) {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    line: line_of(text, "keyframes"),
                    reason: "two camera keyframes have the same frame".into(),
                });
            }
            // TOML has nan and inf: a keyframe holding one is refused at its own table.
            for (i, key) in camera.keyframes.iter().enumerate() {
                let values = key
                    .position
                    .iter()
                    .chain(&key.look_at)
                    .chain(key.up.iter().flatten())
                    .chain(&key.fov);
                if values.clone().any(|v| !v.is_finite()) {
                    let line = text
                        .match_indices("[[camera.keyframes]]")
                        .nth(i)
                        .map_or(1, |(at, _)| 1 + text[..at].matches('\n').count());
                    return Err(Error::Parse {
                        path: path.to_path_buf(),
                        line,
                        reason: format!(
                            "camera keyframe at frame {}: position, look_at, up and fov must be finite numbers",
                            key.frame
                        ),
                    });
                }
            }
        }
        Ok(scene)
    }

    /// The camera at `frame`: keyframes interpolated (held before the first and after the
    /// last), else the fixed camera's fields over `default`.
    pub fn camera_at(&self, frame: f32, default: Camera) -> Camera {
        let Some(section) = &self.camera else {
            return default;
        };
        let fixed = Camera {
            position: section.position.map_or(default.position, Vec3::from_array),
            look_at: section.look_at.map_or(default.look_at, Vec3::from_array),
            up: section.up.map_or(default.up, Vec3::from_array),
            fov_y_degrees: section.fov.unwrap_or(default.fov_y_degrees),
        };
        interpolate_keyframes(&section.keyframes, frame, fixed)
    }
}

/// The camera at (fractional) frame `frame` of `keyframes`: interpolated linearly between two,
/// held before the first and after the last; `fixed` without keyframes, and for the up vector
/// and field of view a keyframe leaves out.
pub fn interpolate_keyframes(keyframes: &[CameraKeyframe], frame: f32, fixed: Camera) -> Camera {
    if keyframes.is_empty() {
        return fixed;
    }
    let mut keys = keyframes.to_vec();
    keys.sort_by_key(|k| k.frame);
    let camera_of = |k: &CameraKeyframe| Camera {
        position: Vec3::from_array(k.position),
        look_at: Vec3::from_array(k.look_at),
        up: k.up.map_or(fixed.up, Vec3::from_array),
        fov_y_degrees: k.fov.unwrap_or(fixed.fov_y_degrees),
    };
    let after = keys.iter().position(|k| k.frame as f32 > frame);
    match after {
        Some(0) => camera_of(&keys[0]),
        None => camera_of(keys.last().expect("keyframes are not empty")),
        Some(i) => {
            let (a, b) = (&keys[i - 1], &keys[i]);
            let t = (frame - a.frame as f32) / (b.frame - a.frame) as f32;
            let (ca, cb) = (camera_of(a), camera_of(b));
            Camera {
                position: ca.position.lerp(cb.position, t),
                look_at: ca.look_at.lerp(cb.look_at, t),
                up: ca.up.lerp(cb.up, t),
                fov_y_degrees: ca.fov_y_degrees + (cb.fov_y_degrees - ca.fov_y_degrees) * t,
            }
        }
    }
}

/// The first line that mentions `key` (for checks made after parsing).
fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| l.contains(key))
        .map_or(1, |i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_bad_values_name_their_line() {
        let path = Path::new("s.toml");
        let err = SceneFile::parse("[image]\nwidth = 64\nhieght = 48\n", path)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s.toml:3:") && err.contains("hieght"),
            "{err}"
        );
        let err = SceneFile::parse("[camera]\nfov = \"wide\"\n", path)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("s.toml:2:"), "{err}");
        let err = SceneFile::parse("[bogus]\n", path).unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
        assert!(
            SceneFile::parse("", path).unwrap()
                == SceneFile {
                    path: path.into(),
                    ..SceneFile::default()
                }
        );
        assert!(matches!(
            SceneFile::parse("ground = false\n", path).unwrap().ground,
            Some(GroundSection::Enabled(false))
        ));
    }

    #[test]
    fn keyframes_interpolate_and_hold() {
        let text = "[camera]\nfov = 30\n[[camera.keyframes]]\nframe = 0\nposition = [0, 0, 10]\nlook_at = [0, 0, 0]\n\
                    [[camera.keyframes]]\nframe = 10\nposition = [10, 0, 0]\nlook_at = [0, 2, 0]\nfov = 50\n";
        let scene = SceneFile::parse(text, Path::new("k.toml")).unwrap();
        let default = Camera::framing(&crate::geometry::Aabb::new(Vec3::ZERO, Vec3::ONE), 1.0);
        let mid = scene.camera_at(5.0, default);
        assert_eq!(mid.position, Vec3::new(5.0, 0.0, 5.0));
        assert_eq!(mid.look_at, Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(mid.fov_y_degrees, 40.0);
        assert_eq!(
            scene.camera_at(-3.0, default).position,
            Vec3::new(0.0, 0.0, 10.0)
        );
        assert_eq!(scene.camera_at(99.0, default).fov_y_degrees, 50.0);
        let twice = "[[camera.keyframes]]\nframe = 1\nposition = [0,0,1]\nlook_at = [0,0,0]\n[[camera.keyframes]]\nframe = 1\nposition = [0,0,2]\nlook_at = [0,0,0]\n";
        assert!(SceneFile::parse(&format!("[camera]\n{twice}"), Path::new("k.toml")).is_err());
    }
}
