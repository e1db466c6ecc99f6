//! Particle data in: one module per file format, each registered once in [`FORMATS`] (its
//! `--format` name, extensions, reader and, for trajectories, how to find its frames), all
//! producing [`Particles`] (positions plus named per-particle attributes), which [`to_balls`]
//! turns into metaballs by radius, strength and color rules shared by every format. The names,
//! the extension map, the docs of `--format` and Python's `read_particles` docstring all come from
//! [`FORMATS`]; a new format is its module and one line there.

pub mod bgeo;
pub mod colormap;
pub mod csv;
pub use crate::input;
pub mod lammps;
pub mod pdb;
pub mod ply;
pub mod pvd;
pub mod vtk;
pub mod vtk_legacy;
pub mod vtk_xml;
pub mod vtkio_reference;
pub mod xyz;

/// Every particle format, in the order the docs list them.
pub const FORMATS: [FormatSpec; 7] = [
    csv::FORMAT,
    ply::FORMAT,
    vtk::FORMAT,
    bgeo::FORMAT,
    pdb::FORMAT,
    lammps::FORMAT,
    xyz::FORMAT,
];

/// The `--format` names of [`FORMATS`], in order.
pub const FORMAT_NAMES: [&str; FORMATS.len()] = {
    let mut names = [""; FORMATS.len()];
    let mut i = 0;
    while i < FORMATS.len() {
        names[i] = FORMATS[i].name;
        i += 1;
    }
    names
};

/// A particle file format's registration: what names it, how a file is read, and, for formats
/// that can hold several frames in one file, how those frames are found and read.
#[derive(Clone, Copy)]
pub struct FormatSpec {
    /// Its `--format` name.
    pub name: &'static str,
    /// The file extensions (lower case, without the dot) that name it; `--format` takes them
    /// too. A `.gz` after them is dropped first.
    pub extensions: &'static [&'static str],
    /// One line for the docs: which files it reads.
    pub description: &'static str,
    /// Reads a whole file (a trajectory's first frame).
    pub read: fn(&Path) -> Result<Particles>,
    /// How to read a file of several frames frame by frame; `None` for one frame a file.
    pub frames: Option<Frames>,
}

/// The frames of one file: a trajectory's layout and the reader of one frame.
#[derive(Clone, Copy)]
pub struct Frames {
    /// Where the frames lie in the file's text ([`FrameLayout`]); the path tells dialects apart.
    pub scan: fn(&Path, &str) -> FrameLayout,
    /// Reads one frame from its bytes (the frame's own, after the header it shares).
    pub read_part: fn(&Path, &str, &FilePart) -> Result<Particles>,
}

impl std::fmt::Debug for FormatSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name)
    }
}

impl PartialEq for FormatSpec {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl Eq for FormatSpec {}

/// The formats as a Markdown table (name, extensions, what it reads), for the docs.
pub fn formats_table() -> String {
    let mut out = String::from("| format | extensions | reads |\n|---|---|---|\n");
    for spec in &FORMATS {
        let extensions: Vec<String> = spec.extensions.iter().map(|e| format!("`.{e}`")).collect();
        out += &format!(
            "| `{}` | {} | {} |\n",
            spec.name,
            extensions.join(", "),
            spec.description
        );
    }
    out
}

pub use csv::{parse_csv, read_csv, to_csv};

use crate::error::{shown, Error, Result};
use crate::model::{Ball, BallSet, Ellipsoid, ShapePart};
use colormap::Colormap;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// A named per-particle attribute: `components` values per particle, particle after particle.
#[derive(Clone, Debug, PartialEq)]
pub struct Attribute {
    /// The name the file gives it (`radius`, `velocity`, `density`, …).
    pub name: String,
    /// Values per particle (1 for scalars, 3 for vectors).
    pub components: usize,
    /// `components × count` values.
    pub values: Vec<f32>,
}

impl Attribute {
    /// A scalar attribute.
    pub fn scalar(name: impl Into<String>, values: Vec<f32>) -> Attribute {
        Attribute {
            name: name.into(),
            components: 1,
            values,
        }
    }

    /// The attribute's value for particle `i` as one number: the value of a scalar, the length
    /// of a vector (velocity → speed).
    pub fn magnitude(&self, i: usize) -> f32 {
        let v = &self.values[i * self.components..(i + 1) * self.components];
        if v.len() == 1 {
            v[0]
        } else {
            v.iter().map(|x| x * x).sum::<f32>().sqrt()
        }
    }
}

/// Particles as a file holds them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Particles {
    /// Centers.
    pub positions: Vec<Vec3>,
    /// Every other per-particle value the file has, by name.
    pub attributes: Vec<Attribute>,
    /// Radius multiplier the format suggests when `--radius-scale` is not given (molecules: 2, so
    /// that a lone atom's surface sits near its van der Waals radius).
    pub default_radius_scale: f32,
}

impl Particles {
    /// The attribute called `name` (case-insensitive).
    pub fn attribute(&self, name: &str) -> Option<&Attribute> {
        self.attributes
            .iter()
            .find(|a| a.name.eq_ignore_ascii_case(name))
    }

    /// The attributes' names, for error messages.
    pub fn attribute_names(&self) -> String {
        if self.attributes.is_empty() {
            "none".into()
        } else {
            self.attributes
                .iter()
                .map(|a| a.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        }
    }
}

/// A file format, chosen by extension or `--format`: one entry of [`FORMATS`].
pub type Format = &'static FormatSpec;

/// The format named `name` (`--format`): its name or one of its extensions, in any case.
pub fn format_named(name: &str) -> Option<Format> {
    let name = name.to_ascii_lowercase();
    FORMATS
        .iter()
        .find(|spec| spec.name == name || spec.extensions.contains(&name.as_str()))
}

/// The format a file's extension names (`.bgeo.gz` is BGEO).
pub fn format_of_path(path: &Path) -> Option<Format> {
    let name = path.file_name()?.to_str()?.to_ascii_lowercase();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    format_named(name.rsplit_once('.')?.1)
}

/// Reads a particle file in `format` (or the one its extension names).
pub fn read_particles(path: &Path, format: Option<Format>) -> Result<Particles> {
    if path.is_dir() {
        return Err(bad_file(path, "is a directory, not a particle file"));
    }
    let format = match format.or_else(|| format_of_path(path)) {
        Some(f) => f,
        None => {
            return Err(Error::Particles {
                path: path.to_path_buf(),
                reason: format!(
                    "unknown particle format (give --format {} or use a known extension)",
                    crate::one_of(&FORMAT_NAMES)
                ),
            })
        }
    };
    let particles = (format.read)(path)?;
    check_finite(path, &particles)?;
    Ok(particles)
}

/// One frame of a file that holds several: a LAMMPS dump's timestep, an XYZ trajectory's frame
/// or a PDB file's model.
#[derive(Clone, Debug, PartialEq)]
pub struct FilePart {
    /// Bytes every frame of the file starts with (an mmCIF file's categories and `_atom_site`
    /// column names); empty for the other formats.
    pub header: std::ops::Range<u64>,
    /// Byte range of the frame in the file.
    pub bytes: std::ops::Range<u64>,
    /// Line of the file where the frame starts (errors name file lines).
    pub first_line: usize,
    /// The frame's time as the file gives it (a LAMMPS timestep; an XYZ frame's or PDB model's
    /// index).
    pub time: f32,
}

/// Where the frames of a text lie: the end of the header they share, each frame's `(byte offset,
/// line number, time)`, and the end of the last frame.
pub type FrameLayout = (usize, Vec<(usize, usize, f32)>, usize);

/// The frames of a LAMMPS dump, XYZ file, PDB or mmCIF file when it holds more than one; empty
/// otherwise (and for every other format, whose files hold one frame). Compressed structure
/// files are read whole, first model only.
pub fn file_parts(path: &Path, format: Option<Format>) -> Result<Vec<FilePart>> {
    let Some(frames) = format
        .or_else(|| format_of_path(path))
        .and_then(|f| f.frames)
    else {
        return Ok(Vec::new());
    };
    // A compressed file is read whole, as one frame (a `.pdb.gz` gives its first model).
    if path.to_string_lossy().to_ascii_lowercase().ends_with(".gz") {
        return Ok(Vec::new());
    }
    if path.is_dir() {
        return Err(bad_file(path, "is a directory, not a particle file"));
    }
    let bytes = read_bytes(path, input::Expect::Text)?;
    let text = std::str::from_utf8(&bytes).map_err(|e| bad_file(path, format!("not text: {e}")))?;
    let (header_end, starts, end) = (frames.scan)(path, text);
    if starts.len() < 2 {
        return Ok(Vec::new());
    }
    let ends = starts
        .iter()
        .skip(1)
        .map(|&(offset, _, _)| offset)
        .chain([end]);
    Ok(starts
        .iter()
        .zip(ends)
        .map(|(&(start, first_line, time), end)| FilePart {
            header: 0..header_end as u64,
            bytes: start as u64..end as u64,
            first_line,
            time,
        })
        .collect())
}

/// Reads one frame of a file that holds several (see [`file_parts`]), reading only its bytes.
pub fn read_particles_part(
    path: &Path,
    format: Option<Format>,
    part: &FilePart,
) -> Result<Particles> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut bytes = Vec::new();
    if std::fs::metadata(path).map_err(io)?.is_file() {
        // A trajectory can be large: read only this frame's bytes.
        let mut file = std::fs::File::open(path).map_err(io)?;
        for range in [&part.header, &part.bytes] {
            file.seek(SeekFrom::Start(range.start)).map_err(io)?;
            (&mut file)
                .take(range.end.saturating_sub(range.start))
                .read_to_end(&mut bytes)
                .map_err(io)?;
        }
    } else {
        // A pipe was read once, when its frames were found; its bytes are kept.
        let whole = read_bytes(path, input::Expect::Text)?;
        for range in [&part.header, &part.bytes] {
            let end = (range.end as usize).min(whole.len());
            bytes.extend_from_slice(&whole[(range.start as usize).min(end)..end]);
        }
    }
    let text = std::str::from_utf8(&bytes).map_err(|e| bad_file(path, format!("not text: {e}")))?;
    let Some(frames) = format
        .or_else(|| format_of_path(path))
        .and_then(|f| f.frames)
    else {
        return Err(bad_file(path, "holds one frame; it has no parts"));
    };
    let particles = (frames.read_part)(path, text, part)?;
    check_finite(path, &particles)?;
    Ok(particles)
}

/// CSV rows as particles (the CSV reader already checked them).
pub(crate) fn particles_from_balls(balls: &[Ball]) -> Particles {
    Particles {
        positions: balls.iter().map(Ball::center).collect(),
        attributes: vec![
            Attribute::scalar("radius", balls.iter().map(|b| b.support_radius).collect()),
            Attribute::scalar("strength", balls.iter().map(|b| b.strength).collect()),
            Attribute {
                name: "color".into(),
                components: 3,
                values: balls.iter().flat_map(|b| b.color).collect(),
            },
        ],
        default_radius_scale: 1.0,
    }
}

/// NaN or infinite positions are refused where they are, with the particle's index.
fn check_finite(path: &Path, particles: &Particles) -> Result<()> {
    if let Some(i) = particles.positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::Particle {
            path: path.to_path_buf(),
            index: i,
            reason: format!("position {} is not finite", particles.positions[i]),
        });
    }
    for a in &particles.attributes {
        if a.values.len() != a.components * particles.positions.len() {
            return Err(Error::Particles {
                path: path.to_path_buf(),
                reason: format!(
                    "attribute '{}' has {} values for {} particles",
                    a.name,
                    a.values.len(),
                    particles.positions.len()
                ),
            });
        }
    }
    Ok(())
}

/// How particles become balls.
#[derive(Clone, Debug, PartialEq)]
pub struct BallOptions {
    /// Attribute holding the radii (default: `radius`, then `pscale`).
    pub radius_attr: Option<String>,
    /// Radius for files that carry none.
    pub radius: Option<f32>,
    /// Use `radius` for every particle even when the file has radii (SPH units).
    pub force_radius: bool,
    /// Multiplier on every radius (default: the format's, 1 for particles, 2 for molecules).
    pub radius_scale: Option<f32>,
    /// Color by this attribute through `colormap` (vectors by their length).
    pub color_by: Option<String>,
    /// The colormap of `color_by`.
    pub colormap: Colormap,
    /// The attribute values mapped to the colormap's ends (default: the data's range).
    pub range: Option<(f32, f32)>,
    /// Read each particle's velocity (for motion blur), from this vector attribute (default:
    /// [`VELOCITY_ATTRIBUTES`]); `None`: velocities are not read.
    pub velocities: Option<Option<String>>,
}

/// The vector attributes that hold velocities, in the order they are looked for: SPlisHSPlasH's
/// VTK and BGEO name it `velocity`, partio and Houdini `v`.
pub const VELOCITY_ATTRIBUTES: [&str; 3] = ["velocity", "v", "vel"];

/// Each particle's velocity from the vector attribute `name` (default: the first of
/// [`VELOCITY_ATTRIBUTES`] the file has), refused with the file and the particle named where it
/// is missing, not a vector or not finite.
pub fn velocities(path: &Path, particles: &Particles, name: Option<&str>) -> Result<Vec<Vec3>> {
    let bad = |reason: String| Error::Particles {
        path: path.to_path_buf(),
        reason,
    };
    let attribute = match name {
        Some(name) => particles.attribute(name).ok_or_else(|| {
            bad(format!(
                "--velocity-attr {name}: no such attribute (attributes: {})",
                particles.attribute_names()
            ))
        })?,
        None => VELOCITY_ATTRIBUTES
            .iter()
            .find_map(|n| particles.attribute(n))
            .ok_or_else(|| {
                bad(format!(
                    "motion blur needs velocities: no 'velocity', 'v' or 'vel' attribute; \
                     give --velocity-attr NAME (attributes: {})",
                    particles.attribute_names()
                ))
            })?,
    };
    if attribute.components != 3 {
        return Err(bad(format!(
            "velocity attribute '{}' has {} components, not 3",
            attribute.name, attribute.components
        )));
    }
    let velocities: Vec<Vec3> = attribute
        .values
        .chunks_exact(3)
        .map(Vec3::from_slice)
        .collect();
    if let Some(index) = velocities.iter().position(|v| !v.is_finite()) {
        let v = velocities[index];
        return Err(Error::Particle {
            path: path.to_path_buf(),
            index,
            reason: format!(
                "velocity '{}' = ({}, {}, {}) is not finite",
                attribute.name,
                shown(v.x),
                shown(v.y),
                shown(v.z)
            ),
        });
    }
    Ok(velocities)
}

impl Default for BallOptions {
    fn default() -> Self {
        BallOptions {
            radius_attr: None,
            radius: None,
            force_radius: false,
            radius_scale: None,
            color_by: None,
            colormap: Colormap::Viridis,
            range: None,
            velocities: None,
        }
    }
}

/// Turns particles into balls: radius from `--radius-attr`, the file's `radius` (or partio's
/// `pscale`), else `--radius`; strength from a `strength` attribute (default 1); color from
/// `--color-by` through the colormap, else the file's `color`/`Cd`, else white.
pub fn to_balls(path: &Path, particles: &Particles, options: &BallOptions) -> Result<Vec<Ball>> {
    let missing = |what: &str| Error::Particles {
        path: path.to_path_buf(),
        reason: format!("{what} (attributes: {})", particles.attribute_names()),
    };
    let scalar = |name: &str| -> Result<&Attribute> {
        let a = particles
            .attribute(name)
            .ok_or_else(|| missing(&format!("no attribute '{name}'")))?;
        if a.components != 1 {
            return Err(missing(&format!(
                "attribute '{name}' has {} components, not one",
                a.components
            )));
        }
        Ok(a)
    };
    let radius_attr = match &options.radius_attr {
        _ if options.force_radius => None,
        Some(name) => Some(scalar(name)?),
        None => ["radius", "pscale"]
            .iter()
            .find_map(|n| particles.attribute(n).filter(|a| a.components == 1)),
    };
    if radius_attr.is_none() && options.radius.is_none() {
        let spacing = typical_spacing(&particles.positions);
        let hint = match spacing {
            Some(d) => format!(
                "; for SPH data give --particle-radius R (the particles' spacing {d:.4} suggests R ≈ {:.4})",
                d / 2.0
            ),
            None => String::new(),
        };
        return Err(missing(&format!(
            "no radius: the file has no 'radius' attribute; give --radius R (the support) or --radius-attr NAME{hint}"
        )));
    }
    // The balls are allocated next: refused here, with the file named, when they would not fit.
    input::check_declared_count(path, particles.positions.len() as u64, "particles")?;
    let scale = options
        .radius_scale
        .unwrap_or(particles.default_radius_scale);
    let strength = particles
        .attribute("strength")
        .filter(|a| a.components == 1);
    let file_color = ["color", "cd", "rgb"]
        .iter()
        .find_map(|n| particles.attribute(n).filter(|a| a.components == 3));
    let by = match &options.color_by {
        Some(name) => {
            let a = particles
                .attribute(name)
                .ok_or_else(|| missing(&format!("--color-by {name}: no such attribute")))?;
            let values: Vec<f32> = (0..particles.positions.len())
                .map(|i| a.magnitude(i))
                .collect();
            let (lo, hi) = options.range.unwrap_or_else(|| {
                values
                    .iter()
                    .filter(|v| v.is_finite())
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                        (lo.min(v), hi.max(v))
                    })
            });
            Some((values, lo, hi))
        }
        None => None,
    };
    let balls: Vec<Ball> = (0..particles.positions.len())
        .map(|i| {
            let radius = radius_attr.map_or(options.radius.unwrap_or(1.0), |a| a.values[i]) * scale;
            let color = match (&by, file_color) {
                (Some((values, lo, hi)), _) => {
                    let t = if hi > lo {
                        (values[i] - lo) / (hi - lo)
                    } else {
                        0.5
                    };
                    options.colormap.sample(t)
                }
                (None, Some(c)) => [c.values[3 * i], c.values[3 * i + 1], c.values[3 * i + 2]],
                (None, None) => [1.0; 3],
            };
            Ball::new(
                particles.positions[i],
                radius,
                strength.map_or(1.0, |s| s.values[i]),
            )
            .with_color(color)
        })
        .collect();
    for (i, b) in balls.iter().enumerate() {
        b.validate(i).map_err(|e| Error::Particle {
            path: path.to_path_buf(),
            index: i,
            reason: match e {
                Error::InvalidBall { reason, .. } => reason,
                other => other.to_string(),
            },
        })?;
    }
    Ok(balls)
}

/// [`to_balls`] and, where the file gives them, the balls' ellipsoids: `sx, sy, sz`, the
/// semi-axes as multiples of the radius along the ball's own x, y and z (1 where absent), and
/// `qw, qx, qy, qz`, a rotation of the ball's frame into the world (normalised; identity where
/// absent). An ellipsoidal ball's support radius becomes its largest semi-axis. A scale that is
/// not a finite number > 0, or a quaternion that is zero or not finite, is refused with the file
/// and the particle named.
pub fn to_ball_set(path: &Path, particles: &Particles, options: &BallOptions) -> Result<BallSet> {
    let mut set = to_shaped_balls(path, particles, options)?;
    if let Some(name) = &options.velocities {
        set.velocities = velocities(path, particles, name.as_deref())?;
    }
    Ok(set)
}

/// Whether the file has one of [`VELOCITY_ATTRIBUTES`].
pub fn has_velocities(particles: &Particles) -> bool {
    VELOCITY_ATTRIBUTES
        .iter()
        .any(|n| particles.attribute(n).is_some())
}

/// Velocities taken from a neighbouring frame by particle `id` (SPlisHSPlasH writes it), for a
/// sequence whose files carry none: `(x_neighbour − x) / seconds` for each particle of `path`,
/// where `seconds` is signed (negative for the previous frame). Particles are matched by id and
/// never by index: a file without ids, or a particle whose id the neighbour lacks, is refused.
pub fn velocities_by_id(
    (path, particles): (&Path, &Particles),
    (neighbour_path, neighbour): (&Path, &Particles),
    seconds: f32,
) -> Result<Vec<Vec3>> {
    let ids = |path: &Path, particles: &Particles| -> Result<Vec<i64>> {
        let id = particles
            .attribute("id")
            .filter(|a| a.components == 1)
            .ok_or_else(|| Error::Particles {
                path: path.to_path_buf(),
                reason: format!(
                    "motion blur needs velocities: no 'velocity', 'v' or 'vel' attribute, and no \
                     'id' to take them from the neighbouring frame by; give --velocity-attr NAME \
                     (attributes: {})",
                    particles.attribute_names()
                ),
            })?;
        Ok(id.values.iter().map(|&v| v as i64).collect())
    };
    let (own, theirs) = (ids(path, particles)?, ids(neighbour_path, neighbour)?);
    let at: std::collections::HashMap<i64, Vec3> = theirs
        .iter()
        .copied()
        .zip(neighbour.positions.iter().copied())
        .collect();
    own.iter()
        .zip(&particles.positions)
        .enumerate()
        .map(|(index, (id, p))| match at.get(id) {
            Some(q) => Ok((*q - *p) / seconds),
            None => Err(Error::Particle {
                path: path.to_path_buf(),
                index,
                reason: format!(
                    "id {id} is not in {}, whose positions give the velocities",
                    neighbour_path.display()
                ),
            }),
        })
        .collect()
}

/// [`to_ball_set`] without the velocities.
fn to_shaped_balls(path: &Path, particles: &Particles, options: &BallOptions) -> Result<BallSet> {
    let mut balls = to_balls(path, particles, options)?;
    let column = |name: &str| particles.attribute(name).filter(|a| a.components == 1);
    let scales = ["sx", "sy", "sz"].map(column);
    let quaternion = ["qw", "qx", "qy", "qz"].map(column);
    let given = |set: &[Option<&Attribute>]| set.iter().filter(|a| a.is_some()).count();
    let (scale_columns, rotation_columns) = (given(&scales), given(&quaternion));
    if scale_columns == 0 && rotation_columns == 0 {
        return Ok(BallSet::spheres(balls));
    }
    let incomplete = |names: &str| Error::Particles {
        path: path.to_path_buf(),
        reason: format!(
            "ellipsoids need all of {names} or none (attributes: {})",
            particles.attribute_names()
        ),
    };
    if scale_columns % 3 != 0 {
        return Err(incomplete("sx, sy, sz"));
    }
    if rotation_columns % 4 != 0 {
        return Err(incomplete("qw, qx, qy, qz"));
    }
    let value = |a: &Option<&Attribute>, i: usize, default: f32| a.map_or(default, |a| a.values[i]);
    let mut shapes = Vec::with_capacity(balls.len());
    for (i, ball) in balls.iter_mut().enumerate() {
        let bad = |reason: String| Error::Particle {
            path: path.to_path_buf(),
            index: i,
            reason,
        };
        let s = glam::Vec3::new(
            value(&scales[0], i, 1.0),
            value(&scales[1], i, 1.0),
            value(&scales[2], i, 1.0),
        );
        let q = [0, 1, 2, 3].map(|k| value(&quaternion[k], i, if k == 0 { 1.0 } else { 0.0 }));
        let shape = Ellipsoid::checked(ball.support_radius, s, q).map_err(|(part, why)| {
            bad(match part {
                ShapePart::Scales => format!(
                    "sx, sy, sz = ({}, {}, {}): {why}",
                    shown(s.x),
                    shown(s.y),
                    shown(s.z)
                ),
                ShapePart::Rotation => format!(
                    "qw, qx, qy, qz = ({}, {}, {}, {}): {why}",
                    shown(q[0]),
                    shown(q[1]),
                    shown(q[2]),
                    shown(q[3])
                ),
            })
        })?;
        ball.support_radius *= s.max_element();
        ball.validate(i)
            .and_then(|()| shape.validate(i))
            .map_err(|e| bad(e.to_string()))?;
        shapes.push(shape);
    }
    Ok(BallSet {
        balls,
        shapes,
        velocities: Vec::new(),
    })
}

/// The median distance from a sample of particles to their nearest neighbour (for the hint of a
/// missing radius); `None` for fewer than two particles.
pub fn typical_spacing(positions: &[Vec3]) -> Option<f32> {
    if positions.len() < 2 {
        return None;
    }
    // 64 samples against every particle: a fraction of a second even for 10 M particles.
    let step = (positions.len() / 64).max(1);
    let mut nearest: Vec<f32> = positions
        .iter()
        .step_by(step)
        .take(64)
        .enumerate()
        .map(|(k, p)| {
            positions
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != k * step)
                .map(|(_, q)| p.distance_squared(*q))
                .fold(f32::INFINITY, f32::min)
                .sqrt()
        })
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if nearest.is_empty() {
        return None;
    }
    nearest.sort_by(f32::total_cmp);
    Some(nearest[nearest.len() / 2])
}

/// The error for a file a reader cannot make sense of.
/// The lines of `text` (with their line ends), each with the byte offset where it starts and its
/// 1-based number: what the trajectory scans record.
pub(crate) fn lines_with_offsets(text: &str) -> impl Iterator<Item = (usize, usize, &str)> {
    let mut offset = 0;
    text.split_inclusive('\n')
        .enumerate()
        .map(move |(i, line)| {
            let at = offset;
            offset += line.len();
            (at, i + 1, line)
        })
}

pub(crate) use crate::input::is_gzip;

/// Most bytes any compressed particle file may decompress to: the memory budget (by default a
/// quarter of physical memory), whatever its header says.
pub(crate) fn decompression_cap() -> u64 {
    input::memory_budget()
}

/// Decompresses gzip data (every member), refusing to produce more than `limit` bytes: a
/// decompression bomb, or data past what the file's header announces, is this file's error
/// (`limit_reason` says where the limit comes from), never an exhausted machine.
pub(crate) fn gunzip_bounded(
    path: &Path,
    compressed: &[u8],
    limit: u64,
    limit_reason: &str,
) -> Result<Vec<u8>> {
    let out = gunzip_prefix(path, compressed, limit.saturating_add(1))?;
    if out.len() as u64 > limit {
        return Err(bad_file(
            path,
            format!("decompresses to more than {limit} bytes ({limit_reason})"),
        ));
    }
    Ok(out)
}

/// The first `length` bytes (or fewer, if it is shorter) of gzip data decompressed.
pub(crate) fn gunzip_prefix(path: &Path, compressed: &[u8], length: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(compressed)
        .take(length)
        .read_to_end(&mut out)
        .map_err(|e| bad_file(path, format!("gzip data is corrupt: {e}")))?;
    Ok(out)
}

pub(crate) fn bad_file(path: &Path, reason: impl Into<String>) -> Error {
    Error::Particles {
        path: PathBuf::from(path),
        reason: reason.into(),
    }
}

/// Runs a third-party parser that can panic on malformed input (vtkio, pdbtbx): a panic there is
/// this file's error (`reason`), not the program's end. The default hook would print the panic
/// as if metaray had crashed, so it is silenced for the call (process-wide: a panic elsewhere in
/// that instant would go unprinted, not unseen).
pub(crate) fn without_panics<T>(path: &Path, reason: &str, parse: impl FnOnce() -> T) -> Result<T> {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(parse));
    std::panic::set_hook(hook);
    result.map_err(|_| bad_file(path, reason))
}

/// Reads a whole file once, within the memory budget, checked as `expect` says (see [`input`]).
pub(crate) fn read_bytes(path: &Path, expect: input::Expect) -> Result<std::sync::Arc<[u8]>> {
    input::read_input(path, expect, input::InputKind::Particles)
}
