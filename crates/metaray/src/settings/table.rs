//! The table of settings: one entry per setting. Adding a setting is one entry here and the code
//! that reads its value (and, when the GPU reads it, the shader and its checked layout).
//!
//! Each entry is `name: Type { fields of [`Spec`] }`, its doc comment the one-line doc. The
//! macro makes from it the [`Settings`] struct (one `Option<Type>` field per entry), the table
//! [`SPECS`], and [`Settings::set_from`], which deserializes a value into the entry's type.

use super::{CameraKeyframe, Check, Kind, LightEntry, Name, Spec};
use crate::frame::Aov;
use crate::kernel::Kernel;
use crate::model::BallSet;
use crate::particles::{colormap::Colormap, FORMAT_NAMES};
use crate::scene::{Demo, MaterialKind, Scene};
use std::path::PathBuf;

/// The accessor of a scene's number field, for [`Spec::scene`].
macro_rules! scene_field {
    ($($path:ident).+) => {{
        fn field(scene: &mut Scene) -> &mut f32 {
            &mut scene.$($path).+
        }
        Some(field as fn(&mut Scene) -> &mut f32)
    }};
}

/// The setter of a scene field of another type than a number, for [`Spec::sets`]: the value in
/// the setting's type `$ty`, turned into the field's by `$convert`.
macro_rules! scene_value {
    ($($path:ident).+ : $ty:ty => $convert:expr) => {{
        fn set(scene: &mut Scene, value: &toml::Value) {
            if let Ok(v) = <$ty as serde::Deserialize>::deserialize(value.clone()) {
                scene.$($path).+ = $convert(v);
            }
        }
        Some(set as fn(&mut Scene, &toml::Value))
    }};
}

macro_rules! settings_table {
    ($( $(#[doc = $doc:literal])+ $(#[value = $default:expr])?
        $name:ident : $ty:ty { $($field:ident : $value:expr),* $(,)? } )*) => {
        /// Every setting's value as a caller gives it or a scene file reads it; `None` leaves the
        /// scene file's value or the default. The fields are the table's entries.
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct Settings {
            $( $(#[doc = $doc])+ pub $name: Option<$ty>, )*
            /// Balls given directly by a host program (arrays), instead of a demo or a file; no
            /// flag, key or keyword sets it.
            pub balls: Option<BallSet>,
        }

        /// Every setting's name as a constant spelt as the setting (its field, key and keyword):
        /// code names a setting through these, so a misspelt one does not compile.
        pub mod name {
            #![expect(
                non_upper_case_globals,
                reason = "each constant is spelt as its setting, so `name::ior` reads as `ior`"
            )]
            use super::super::Name;
            $( $(#[doc = $doc])+ pub const $name: Name = Name(stringify!($name)); )*
        }

        /// The value used when a setting is not given, for the entries that declare one
        /// (`#[value = …]`): the job reads these, and a test checks each against its docs' default.
        pub mod default {
            #![expect(
                non_upper_case_globals,
                reason = "each constant is spelt as its setting, so `default::fps` reads as `fps`"
            )]
            $( $(
                #[doc = concat!("The value of `", stringify!($name), "` when it is not given.")]
                pub const $name: $ty = $default;
            )? )*

            /// Each declared value in TOML's data model, by name.
            pub fn all() -> Vec<(super::super::Name, toml::Value)> {
                let mut values = Vec::new();
                $( $(
                    let value: $ty = $default;
                    values.push((
                        super::name::$name,
                        toml::Value::try_from(value).expect("a table value is TOML data"),
                    ));
                )? )*
                values
            }
        }

        /// The table: one entry per setting, in the docs' order.
        pub(super) static SPECS: &[Spec] = &[ $(
            Spec {
                name: stringify!($name),
                doc: concat!($($doc),+),
                accepts: |value| {
                    <$ty as serde::Deserialize>::deserialize(value.clone())
                        .map(drop)
                        .map_err(|e| e.to_string())
                },
                $($field: $value,)*
                ..Spec::BLANK
            },
        )* ];

        impl Settings {
            /// Sets `name` from `value`, deserialized into the setting's type; `Ok(false)` when
            /// there is no setting of that name.
            pub fn set_from<'de, D: serde::Deserializer<'de>>(
                &mut self,
                name: &str,
                value: D,
            ) -> std::result::Result<bool, D::Error> {
                match name {
                    $( stringify!($name) => {
                        self.$name = Some(<$ty as serde::Deserialize>::deserialize(value)?);
                        Ok(true)
                    } )*
                    _ => Ok(false),
                }
            }

            /// The value of `name`, in TOML's data model (`None` when unset).
            pub fn value(&self, name: Name) -> Option<toml::Value> {
                match name.as_str() {
                    $( stringify!($name) => {
                        self.$name.as_ref().and_then(|v| toml::Value::try_from(v).ok())
                    } )*
                    _ => None,
                }
            }

            /// The names of the settings that hold a value.
            pub fn names_set(&self) -> Vec<&'static str> {
                let mut names = Vec::new();
                $( if self.$name.is_some() { names.push(stringify!($name)); } )*
                names
            }

            /// Each of `self`'s values, else `under`'s.
            pub fn over(self, under: Settings) -> Settings {
                Settings {
                    $( $name: self.$name.or(under.$name), )*
                    balls: self.balls.or(under.balls),
                }
            }

            /// Clears `name`.
            pub fn clear(&mut self, name: Name) {
                match name.as_str() {
                    $( stringify!($name) => self.$name = None, )*
                    _ => {}
                }
            }
        }
    };
}

/// The `sph_weights` choices; the first is the default.
pub const SPH_WEIGHTS: [&str; 2] = ["volume", "equal"];

/// Demo names, for the `demo` entry.
const DEMOS: &[&str] = &Demo::NAMES;

settings_table! {
    /// A built-in scene: `paper-1k`, `paper-3k`, `paper-200k` (procedural scenes after the
    /// paper's figures) or `sparse-1m` (1 M balls of the same clusters at 640×480 with shadows);
    /// not with a particle file
    demo: String {
        section: "particles", key: "demo", flag: "--demo", keyword: "demo", value_name: "NAME",
        kind: Kind::Choice(DEMOS), default: "`paper-1k`", conflicts: &["particles"],
    }
    /// Animation time of a demo's single frame in seconds; a frame is reproducible from its
    /// time
    #[value = 0.0]
    time: f32 {
        flag: "--time", keyword: "time", value_name: "SECONDS", check: Check::Finite,
        default: "0", conflicts: &["frames"],
    }
    /// Particles: a file in one of the particle formats (README's format table), or a FIFO,
    /// `/dev/stdin` or `<(…)`, read once. A name with `{}` is a sequence: every file with a
    /// number there is a frame, in numeric order; a ParaView `.pvd` collection is a sequence of
    /// its datasets in timestep order (frames 0, 1, …). In a scene file the path is relative to
    /// the scene file
    particles: PathBuf {
        section: "particles", key: "file", flag: "--particles", keyword: "particles",
        value_name: "FILE", kind: Kind::Path,
    }
    /// The particle format when the extension does not say (README's format table)
    format: String {
        section: "particles", key: "format", flag: "--format", keyword: "format",
        value_name: "NAME", kind: Kind::Choice(&FORMAT_NAMES), requires: &["particles"],
    }
    /// The radius of particles whose file carries none
    radius: f32 {
        section: "particles", key: "radius", flag: "--radius", keyword: "radius",
        value_name: "R", check: Check::Positive, requires: &["particles"],
    }
    /// The attribute that holds the radii
    radius_attr: String {
        section: "particles", key: "radius_attr", flag: "--radius-attr", keyword: "radius_attr",
        value_name: "NAME", kind: Kind::Text, default: "`radius`, then `pscale`",
        requires: &["particles"],
    }
    /// A factor on every radius
    radius_scale: f32 {
        section: "particles", key: "radius_scale", flag: "--radius-scale",
        keyword: "radius_scale", value_name: "S", check: Check::Positive,
        default: "1; 2 for PDB/mmCIF atoms", requires: &["particles"],
    }
    /// SPH data in splashsurf's units: the particle radius r. Every support becomes
    /// 2·S·r for the smoothing length S, the kernel is `cubic` unless given, and the threshold
    /// is the surface threshold times the field of a particle in the bulk at rest spacing 2r;
    /// not with `radius` or `threshold`
    particle_radius: f32 {
        section: "particles", key: "particle_radius", flag: "--particle-radius",
        keyword: "particle_radius", value_name: "R", check: Check::Positive,
        conflicts: &["radius", "threshold"],
    }
    /// With the particle radius: the SPH smoothing length S in particle radii (at most 32)
    #[value = 2.0]
    smoothing_length: f32 {
        section: "particles", key: "smoothing_length", flag: "--smoothing-length",
        keyword: "smoothing_length", value_name: "S", check: Check::Positive, default: "2",
        requires: &["particle_radius"],
    }
    /// Falloff kernel: `povray` (POV-Ray's blob), `wyvill`, `wendland` or `cubic`
    kernel: String {
        section: "surface", key: "kernel", flag: "--kernel", keyword: "kernel",
        value_name: "NAME", kind: Kind::Choice(&Kernel::NAMES),
        default: "`povray`; `cubic` with the particle radius",
    }
    /// Iso-value of the surface, > 0
    threshold: f32 {
        section: "surface", key: "threshold", flag: "--threshold", keyword: "threshold",
        value_name: "T", check: Check::Positive, default: "0.5",
        scene: scene_field!(threshold), panel: Some((0.001, 1000.0)),
    }
    /// With the particle radius: the surface's threshold in units of the field of a particle in
    /// the bulk at rest spacing 2r (not with `threshold`)
    #[value = 0.6]
    surface_threshold: f32 {
        section: "surface", key: "surface_threshold", flag: "--surface-threshold",
        keyword: "surface_threshold", value_name: "T", check: Check::Positive, default: "0.6",
        requires: &["particle_radius"],
    }
    /// With the particle radius: how each particle weighs in the field. `volume` (splashsurf's
    /// and Yu & Turk's level set): by its volume m/ρ, ρ its SPH density from its neighbours, so
    /// that spray and thin sheets keep their surface; `equal`: every particle alike, so that
    /// sparse particles fall below the threshold
    sph_weights: String {
        section: "surface", key: "sph_weights", flag: "--sph-weights", keyword: "sph_weights",
        value_name: "WEIGHTS", kind: Kind::Choice(&SPH_WEIGHTS), default: "`volume`",
        requires: &["particle_radius"],
    }
    /// Yu & Turk's anisotropic kernels for SPH data: each kernel stretched along its neighbours
    /// (flat along a flat surface), its centre smoothed towards theirs; computed every frame
    anisotropic: bool {
        section: "surface", key: "anisotropic", flag: "--anisotropic", keyword: "anisotropic",
        kind: Kind::Switch,
    }
    /// With anisotropic: the neighbourhood radius of the covariance
    aniso_radius: f32 {
        section: "surface", key: "aniso_radius", flag: "--aniso-radius", keyword: "aniso_radius",
        value_name: "R", check: Check::Between(crate::model::MIN_RADIUS, crate::model::MAX_MAGNITUDE),
        default: "twice each ball's support radius", requires: &["anisotropic"],
    }
    /// With anisotropic: the most one axis of a kernel may be longer than another (k_r, ≥ 1)
    #[value = crate::model::anisotropy::AnisotropyParams::DEFAULT.max_ratio]
    aniso_max_ratio: f32 {
        section: "surface", key: "aniso_max_ratio", flag: "--aniso-max-ratio",
        keyword: "aniso_max_ratio", value_name: "K", check: Check::Between(1.0, 1e6),
        default: "4", requires: &["anisotropic"],
    }
    /// With anisotropic: a particle with fewer neighbours stays isotropic (N_ε)
    #[value = crate::model::anisotropy::AnisotropyParams::DEFAULT.min_neighbours as u32]
    aniso_min_neighbors: u32 {
        section: "surface", key: "aniso_min_neighbors", flag: "--aniso-min-neighbors",
        keyword: "aniso_min_neighbors", value_name: "N", kind: Kind::Count, default: "25",
        requires: &["anisotropic"],
    }
    /// With anisotropic: how far each centre moves towards its neighbours' weighted mean (λ, 0 to 1)
    #[value = crate::model::anisotropy::AnisotropyParams::DEFAULT.smoothing]
    aniso_smoothing: f32 {
        section: "surface", key: "aniso_smoothing", flag: "--aniso-smoothing",
        keyword: "aniso_smoothing", value_name: "L", check: Check::Between(0.0, 1.0),
        default: "0.9", requires: &["anisotropic"],
    }
    /// Camera position; without a camera a file's balls are framed (pinhole, right-handed, y up)
    camera_pos: [f32; 3] {
        section: "camera", key: "position", flag: "--camera-pos", keyword: "camera_pos",
        value_name: "X,Y,Z", kind: Kind::Vector,
    }
    /// The point the camera looks at
    look_at: [f32; 3] {
        section: "camera", key: "look_at", flag: "--look-at", keyword: "look_at",
        value_name: "X,Y,Z", kind: Kind::Vector,
    }
    /// The camera's up direction
    up: [f32; 3] {
        section: "camera", key: "up", flag: "--up", keyword: "up", value_name: "X,Y,Z",
        kind: Kind::Vector, default: "+y",
    }
    /// Vertical field of view in degrees
    fov: f32 {
        section: "camera", key: "fov", flag: "--fov", keyword: "fov", value_name: "DEGREES",
    }
    /// The thin lens's radius for depth of field under `path` (world units; 0 is a pinhole)
    #[value = 0.0]
    aperture: f32 {
        section: "camera", key: "aperture", flag: "--aperture", keyword: "aperture",
        value_name: "RADIUS", check: Check::Between(0.0, 1e9), default: "0",
        integrators: &["path"], otherwise: "depth of field is the path integrator's (give integrator = \"path\")",
    }
    /// The distance to the plane in focus, along the view direction (with `aperture`)
    focus_distance: f32 {
        section: "camera", key: "focus_distance", flag: "--focus-distance",
        keyword: "focus_distance", value_name: "DISTANCE",
        check: Check::Between(1e-30, crate::camera::MAX_COORDINATE),
        default: "the distance to `look_at`",
    }
    /// Keyframes (`frame`, `position`, `look_at`, optional `up` and `fov`): the camera of frame
    /// n is interpolated linearly between the keyframes around n, held before the first and
    /// after the last
    keyframes: Vec<CameraKeyframe> {
        section: "camera", key: "keyframes", kind: Kind::Keyframes,
    }
    /// Point lights with hard shadows, replacing the two default lights: `--light x,y,z`
    /// (repeatable), or tables with `position` and `intensity` (linear RGB; default 1/√n in
    /// every channel for n lights, so the total stays that of one light of 1; under `path`,
    /// radiant intensity falling off as 1/d²). A table with `radius` and `radiance` instead of
    /// `intensity` is a sphere light
    lights: Vec<LightEntry> {
        key: "lights", flag: "--light", keyword: "lights", value_name: "X,Y,Z",
        kind: Kind::Lights,
    }
    /// Sphere lights of the path integrator (repeatable): centre, radius and the linear RGB
    /// radiance of their surface; soft shadows, and camera rays see them. With `--light`
    /// they replace the default lights together
    sphere_lights: Vec<[f32; 7]> {
        flag: "--sphere-light", keyword: "sphere_lights", value_name: "X,Y,Z,RADIUS,R,G,B",
        kind: Kind::SphereLights,
    }
    /// No ground plane (`ground = false` at a scene file's top level)
    no_ground: bool {
        key: "ground", flag: "--no-ground", kind: Kind::Switch, conflicts: &["ground"],
    }
    /// Height of the checkered ground plane `y = HEIGHT`
    ground: f32 {
        section: "ground", key: "height", flag: "--ground", keyword: "ground",
        value_name: "HEIGHT", check: Check::Finite, default: "under the balls",
    }
    /// The ground's checker cell size
    check_size: f32 {
        section: "ground", key: "check_size", check: Check::Between(1e-6, 1e9),
    }
    /// The ground's two checker colors (linear RGB)
    ground_colors: [[f32; 3]; 2] {
        section: "ground", key: "colors", kind: Kind::ColorPair,
    }
    /// The ground's mirror reflectance (0–1)
    ground_mirror: f32 {
        section: "ground", key: "mirror", check: Check::Between(0.0, 1.0),
    }
    /// Under `path`, the roughness of the ground's mirror (0–1; GGX α = roughness²; with
    /// `mirror`, default 0.5 without)
    #[value = 0.0]
    ground_roughness: f32 {
        section: "ground", key: "roughness", check: Check::Between(0.0, 1.0), default: "0",
        integrators: &["path"], otherwise: "applies to the path integrator (Whitted's ground is a perfect mirror by its mirror)",
    }
    /// One linear-RGB color for every ball, instead of the file's
    color: [f32; 3] {
        section: "material", key: "color", kind: Kind::Color,
    }
    /// Color the balls by this attribute (vectors by their length), e.g. `velocity`
    color_by: String {
        section: "material", key: "color_by", flag: "--color-by", keyword: "color_by",
        value_name: "NAME", kind: Kind::Text, requires: &["particles"],
    }
    /// The colormap of the attribute (colorous's tables): `viridis`, `magma`, `inferno`,
    /// `plasma`, `cividis`, `turbo`, `coolwarm` (blue to red), `rdbu` or `gray`
    colormap: String {
        section: "material", key: "colormap", flag: "--colormap", keyword: "colormap",
        value_name: "NAME", kind: Kind::Choice(&Colormap::NAMES), default: "`viridis`",
        requires: &["color_by"],
    }
    /// The attribute's values at the colormap's ends
    range: [f32; 2] {
        section: "material", key: "range", flag: "--range", keyword: "range", value_name: "A,B",
        kind: Kind::Pair, default: "the data's range", requires: &["color_by"],
    }
    /// Weight of the Blinn–Phong highlight (0–10)
    specular: f32 {
        section: "material", key: "specular", check: Check::Between(0.0, 10.0),
        scene: scene_field!(material.specular),
        integrators: &["whitted"], otherwise: "is a Whitted shading setting: with the path integrator the material's type decides how the balls scatter",
    }
    /// Blinn–Phong exponent (0–10 000)
    shininess: f32 {
        section: "material", key: "shininess", check: Check::Between(0.0, 10_000.0),
        scene: scene_field!(material.shininess),
        integrators: &["whitted"], otherwise: "is a Whitted shading setting: with the path integrator the material's type decides how the balls scatter",
    }
    /// Mirror reflectance of the metaballs (0–1)
    mirror: f32 {
        section: "material", key: "mirror", flag: "--mirror", keyword: "mirror",
        value_name: "F", check: Check::Between(0.0, 1.0),
        scene: scene_field!(material.mirror), panel: Some((0.0, 1.0)),
        integrators: &["whitted"], otherwise: "is a Whitted shading setting: with the path integrator the material's type decides how the balls scatter",
    }
    /// Fraction of light refracted through the metaballs (0–1); 0 disables refraction
    transparency: f32 {
        section: "material", key: "transparency", flag: "--transparency",
        keyword: "transparency", value_name: "F", check: Check::Between(0.0, 1.0),
        scene: scene_field!(material.transparency), panel: Some((0.0, 1.0)),
        integrators: &["whitted"], otherwise: "is a Whitted shading setting: with the path integrator the material's type decides how the balls scatter",
    }
    /// Index of refraction: of refracted light (whitted), of `glass` (path) (1–4)
    ior: f32 {
        section: "material", key: "ior", flag: "--ior", keyword: "ior", value_name: "ETA",
        check: Check::Between(1.0, 4.0), scene: scene_field!(material.ior),
        materials: &["glass", "plastic"],
    }
    /// How the balls scatter under the path integrator: `diffuse` (Lambert, their colours as
    /// albedo), `plastic` (their colours under a dielectric coat of index `ior`, default 1.5),
    /// `metal` (a conductor reflecting their colours) or `glass` (a dielectric of index `ior`,
    /// absorbing inside by `absorption`); the last three smooth or rough by `roughness`
    material: String {
        section: "material", key: "type", flag: "--material", keyword: "material",
        value_name: "TYPE", kind: Kind::Choice(&MaterialKind::NAMES), default: "`diffuse`",
        sets: scene_value!(material.kind: String => |name: String| {
            MaterialKind::from_name(&name).unwrap_or_default()
        }),
        integrators: &["path"], otherwise: "applies to the path integrator (Whitted shading takes transparency and ior)",
    }
    /// Beer–Lambert absorption per unit length inside `glass` (linear RGB): deep water blue,
    /// shallow water clear
    absorption: [f32; 3] {
        section: "material", key: "absorption", flag: "--absorption", keyword: "absorption",
        value_name: "R,G,B", kind: Kind::Color, default: "0,0,0",
        sets: scene_value!(material.absorption: [f32; 3] => glam::Vec3::from_array),
        integrators: &["path"], otherwise: "applies to the path integrator (Whitted shading takes transparency and ior)",
        materials: &["glass"],
    }
    /// Microfacet roughness of `plastic`, `metal` and `glass` (0–1; GGX α = roughness², 0 is
    /// smooth)
    roughness: f32 {
        section: "material", key: "roughness", flag: "--roughness", keyword: "roughness",
        value_name: "R", check: Check::Between(0.0, 1.0), default: "0",
        scene: scene_field!(material.roughness),
        integrators: &["path"], otherwise: "applies to the path integrator (Whitted shading takes transparency and ior)",
        materials: &["plastic", "metal", "glass"],
    }
    /// Ambient term, so that shadowed parts are not black (0–1)
    ambient: f32 {
        section: "material", key: "ambient", check: Check::Between(0.0, 1.0),
        scene: scene_field!(material.ambient),
        integrators: &["whitted"], otherwise: "is a Whitted shading setting: with the path integrator the material's type decides how the balls scatter",
    }
    /// A constant background color (linear RGB) instead of the sky gradient
    background: [f32; 3] {
        section: "environment", key: "background", flag: "--background",
        keyword: "background", value_name: "R,G,B", kind: Kind::Color,
    }
    /// The path integrator's environment: a constant radiance `r,g,b`, or an equirectangular
    /// OpenEXR or Radiance `.hdr` map with y up, sampled by its luminance (camera rays and
    /// mirrors see it under `whitted` too). Relative to the working directory
    environment: String {
        flag: "--environment", keyword: "environment", value_name: "R,G,B|FILE",
        kind: Kind::Text,
    }
    /// A constant environment radiance (linear RGB)
    radiance: [f32; 3] {
        section: "environment", key: "radiance", kind: Kind::Color,
    }
    /// An equirectangular environment map (`.exr` or `.hdr`, y up), relative to the scene file
    environment_map: PathBuf {
        section: "environment", key: "map", kind: Kind::Path,
    }
    /// The sky's color at the horizon
    horizon: [f32; 3] {
        section: "environment", key: "horizon", kind: Kind::Color,
    }
    /// The sky's color at the zenith
    zenith: [f32; 3] {
        section: "environment", key: "zenith", kind: Kind::Color,
    }
    /// Image width in pixels
    width: u32 {
        section: "image", key: "width", flag: "--width", keyword: "width", value_name: "PIXELS",
        kind: Kind::Count, default: "the demo's; 640 for files",
    }
    /// Image height in pixels
    height: u32 {
        section: "image", key: "height", flag: "--height", keyword: "height",
        value_name: "PIXELS", kind: Kind::Count, default: "the demo's; 480 for files",
    }
    /// Rays per pixel (stratified jitter)
    spp: u32 {
        section: "image", key: "samples", flag: "--spp", keyword: "spp", value_name: "N",
        kind: Kind::Count, default: "the demo's; 1 for files",
    }
    /// Bounces: mirror and refraction rays (whitted), or scattering events (path: a camera ray
    /// whose hit is lit directly is one)
    max_depth: u32 {
        section: "image", key: "max_depth", flag: "--max-depth", keyword: "max_depth",
        value_name: "N", kind: Kind::Count,
        default: "the demo's; 3 for files; 8 with the `path` integrator",
    }
    /// The whitted integrator traces a mirror or refraction ray only where its weight in the
    /// pixel (the product of the mirror, Fresnel and transparency factors on its way) reaches
    /// this, as POV-Ray's `adc_bailout` does: the deep bounces inside water that add less than
    /// a level of an 8-bit pixel are skipped. 0 traces every ray to `max_depth`
    #[value = crate::scene::MIN_RAY_WEIGHT]
    min_ray_weight: f32 {
        section: "render", key: "min_ray_weight", flag: "--min-ray-weight",
        keyword: "min_ray_weight", value_name: "W", check: Check::Between(0.0, 1.0),
        default: "1/255",
        integrators: &["whitted"], otherwise: "prunes the whitted integrator's rays, and the integrator is {integrator} (its paths end by Russian roulette)",
    }
    /// How light is simulated: `whitted` (the paper's look: point lights, hard shadows, mirrors
    /// and refraction) or `path` (path tracing: light from the sky and between surfaces, soft
    /// and indirect; `material` decides how the balls scatter, and the Whitted material keys do
    /// not apply)
    integrator: String {
        section: "render", key: "integrator", flag: "--integrator", keyword: "integrator",
        value_name: "NAME", kind: Kind::Choice(&crate::integrator::NAMES), default: "`whitted`",
    }
    /// The most light found after two or more scattering events may add to a path sample, per
    /// channel (biased: quiets the sparkles of caustics, such as sunlight through water onto
    /// the floor, at the cost of their energy; off by default)
    clamp: f32 {
        section: "render", key: "clamp", flag: "--clamp", keyword: "clamp", value_name: "MAX",
        check: Check::Positive,
        integrators: &["path"], otherwise: "clamps the path integrator's indirect light, and the integrator is {integrator}",
    }
    /// Seed of the path tracer's samples: an image depends on it alone, not on the thread count
    #[value = 0]
    seed: u32 {
        section: "render", key: "seed", flag: "--seed", keyword: "seed", value_name: "N",
        kind: Kind::Count, default: "0",
        integrators: &["path"], otherwise: "seeds the path integrator's samples, and the integrator is {integrator}",
    }
    /// Denoise the path-traced frame with Intel Open Image Denoise 2 (its `RT` filter, guided
    /// by albedo and normal buffers made through glass and mirrors, prefiltered): `-o x.png` is
    /// the denoised frame, and an EXR carries the raw one too (`noisy.R/G/B`, with the guides as
    /// `guide.albedo.R/G/B` and `guide.normal.X/Y/Z`). OIDN is loaded
    /// when a job asks for it, from `$OIDN_DIR/lib` or the system's library path
    /// (`pip install pyoidn` has it)
    denoise: bool {
        section: "render", key: "denoise", flag: "--denoise", keyword: "denoise",
        kind: Kind::Switch,
        integrators: &["path"], otherwise: "denoises the path integrator's frames, and the integrator is {integrator}",
    }
    /// Motion blur: the fraction of the frame interval the shutter stays open, 0 to 1 (0.5 is a
    /// film camera's 180° shutter). Each camera sample takes a time in it, and every ray of the
    /// sample sees the balls there, each moved along its velocity (a file's `--velocity-attr`,
    /// a demo's motion). 0 renders the frame's instant
    #[value = 0.0]
    shutter: f32 {
        section: "render", key: "shutter", flag: "--shutter", keyword: "shutter",
        value_name: "FRACTION", check: Check::Between(0.0, 1.0), default: "0",
    }
    /// Where the open shutter lies around the frame's time: `center`, `start` (opening at it)
    /// or `end` (closing at it)
    shutter_position: String {
        section: "render", key: "shutter_position", flag: "--shutter-position",
        keyword: "shutter_position", value_name: "WHERE",
        kind: Kind::Choice(&["center", "start", "end"]), default: "`center`",
    }
    /// The simulated time between two frames, in seconds, over which `--shutter` is a
    /// fraction (a simulator's export interval)
    frame_interval: f32 {
        section: "render", key: "frame_interval", flag: "--frame-interval",
        keyword: "frame_interval", value_name: "SECONDS", check: Check::Positive,
        default: "1 / fps",
    }
    /// The per-particle vector attribute that holds the velocities, for motion blur
    velocity_attr: String {
        section: "particles", key: "velocity_attr", flag: "--velocity-attr",
        keyword: "velocity_attr", value_name: "NAME", kind: Kind::Text,
        default: "`velocity`, then `v`, then `vel`", requires: &["particles"],
    }
    /// Write an auxiliary buffer instead of the shaded image, from one ray per pixel center:
    /// `mask` (8-bit PNG, 255 on metaballs), `depth` (PFM of float32 distance along the ray, +inf
    /// on a miss; with `-o x.png` a 16-bit PNG to look at), `normal` (PNG of (n + 1)/2); or over
    /// the frame's samples: `ao` (ambient occlusion within `--ao-distance`, 8-bit grey PNG) or
    /// `albedo` (the first hit's colour, sRGB PNG)
    aov: String {
        flag: "--aov", keyword: "aov", value_name: "BUFFER", kind: Kind::Choice(&Aov::NAMES),
    }
    /// How far the `ao` buffer (and an EXR's `AO` layer) looks for occluders
    ao_distance: f32 {
        flag: "--ao-distance", keyword: "ao_distance", value_name: "DISTANCE",
        check: Check::Positive, default: "4 × the mean support radius",
    }
    /// Output: `.png` (8-bit sRGB), `.exr` (linear float RGBA with `Z` depth and `N.X/N.Y/N.Z`
    /// normal channels) or `.pfm` (the depth AOV), written to a temporary file and renamed; for
    /// several frames a pattern with `{}` or `{:04}` for the frame number
    /// (`frames/f_{:04}.png`), whose folder is created. Relative to the working directory
    output: String {
        section: "output", key: "path", flag: "--output", short: Some('o'), value_name: "FILE",
        kind: Kind::Text,
    }
    /// Frames A to B−1 (every STEP-th): a demo's animation (frame n at time n / fps), or the
    /// file numbers of a sequence to render
    frames: String {
        section: "output", key: "frames", flag: "--frames", keyword: "frames",
        value_name: "A..B[:STEP]", kind: Kind::Text,
    }
    /// Frames per second of the animation clock and of `--video`
    #[value = 24.0]
    fps: f32 {
        section: "output", key: "fps", flag: "--fps", keyword: "fps", value_name: "FPS",
        default: "24",
    }
    /// In a sequence, leave frames whose output exists alone (resumes an interrupted run)
    skip_existing: bool {
        flag: "--skip-existing", kind: Kind::Switch,
    }
    /// In a sequence, what a missing or corrupt input frame does: `stop` there or `skip` it and
    /// go on; either way the exit code is 2 and the frames already written stay
    on_error: String {
        flag: "--on-error", keyword: "on_error", value_name: "POLICY",
        kind: Kind::Choice(&["stop", "skip"]), default: "`stop`",
    }
    /// After a sequence or animation, encode its PNG frames into this video with the system's
    /// ffmpeg (H.264 for .mp4/.mov/.mkv, VP9 for .webm) at the fps; refused up front when
    /// ffmpeg is missing
    video: PathBuf {
        flag: "--video", value_name: "FILE", kind: Kind::Path,
    }
    /// Most balls per BVH leaf (1–16)
    #[value = crate::bvh::DEFAULT_MAX_LEAF_SIZE]
    leaf_size: usize {
        flag: "--leaf-size", keyword: "leaf_size", value_name: "N", kind: Kind::Count,
        default: "12",
    }
    /// Most memory a frame may take, in MiB: reading its file (a declared count, the
    /// decompressed bytes, a stream's length), its balls, the BVH build and the image's buffers,
    /// estimated before anything is allocated
    memory_budget: u64 {
        flag: "--memory-budget", alias: "--max-memory", keyword: "memory_budget",
        value_name: "MIB", kind: Kind::Count, default: "a quarter of RAM",
    }
    /// Renderer: `cpu`, `gpu` (any adapter, software ones included) or `auto` (a hardware GPU
    /// if there is one, else the CPU)
    backend: String {
        flag: "--backend", value_name: "NAME", kind: Kind::Choice(&["cpu", "gpu", "auto"]),
        default: "`auto`",
    }
    /// Where each frame's BVH is built: `cpu`, `gpu` (on the GPU backend's device) or `auto`
    /// (on a hardware GPU's device, else the CPU)
    build: String {
        flag: "--build", value_name: "WHERE", kind: Kind::Choice(&["cpu", "gpu", "auto"]),
        default: "`auto`",
    }
    /// With the GPU backend, run each frame's stages one after another instead of building
    /// frame N+1 while the GPU traces frame N (for comparison)
    no_pipeline: bool {
        flag: "--no-pipeline", kind: Kind::Switch,
    }
    /// Count the tracer's work and add it to the summary line: `leaf_visits` and
    /// `ray_ball_pairs` (the (ray, ball) pairs where a ray crosses a support before its accepted
    /// hit). Counts the CPU tracer, so `auto` renders on the CPU; single frames only
    stats: bool {
        flag: "--stats", kind: Kind::Switch,
    }
    /// Worker threads, 1 to 1 024
    threads: usize {
        flag: "--threads", value_name: "N", kind: Kind::Count, default: "all cores",
    }
    /// No progress bar or informational lines (the summary line is still printed)
    quiet: bool {
        flag: "--quiet", short: Some('q'), kind: Kind::Switch,
    }
}
