//! Environment maps: an equirectangular image of the radiance arriving from every direction,
//! y up, read from OpenEXR or Radiance `.hdr`, and sampled by its luminance (pbrt's
//! piecewise-constant 2-D distribution) so that a small bright sun is found by next-event
//! estimation instead of by chance.
//!
//! A direction `d` looks up the texel at `u = ½ + atan2(dₓ, −d_z)/2π` (the image's centre
//! column looks down −z, its right half towards +x) and `v = acos(d_y)/π` (the top row is
//! straight up), bilinearly interpolated. The sampling density is constant over each texel:
//! the pdf in solid angle of a direction in texel (i, j) is that texel's share of
//! Σ w · sin θ over its solid angle, where w is the brightest luminance of the texel and its
//! neighbours.

use super::luminance;
use crate::error::{Error, Result};
use glam::Vec3;
use std::f32::consts::{PI, TAU};
use std::path::Path;

/// A piecewise-constant density on [0, 1), one piece per value.
#[derive(Clone, Debug, PartialEq)]
struct Distribution1D {
    /// The values (non-negative).
    values: Vec<f32>,
    /// The running integral, normalised: `cdf[0] = 0`, `cdf[n] = 1`.
    cdf: Vec<f32>,
    /// ∫ values over [0, 1): their mean.
    integral: f32,
}

impl Distribution1D {
    fn new(values: Vec<f32>) -> Distribution1D {
        let n = values.len();
        let mut cdf = Vec::with_capacity(n + 1);
        let mut sum = 0.0f64;
        cdf.push(0.0f32);
        for &v in &values {
            sum += f64::from(v) / n as f64;
            cdf.push(sum as f32);
        }
        let integral = sum as f32;
        if integral > 0.0 {
            for c in &mut cdf {
                *c /= integral;
            }
        } else {
            // Nothing to prefer: uniform.
            for (k, c) in cdf.iter_mut().enumerate() {
                *c = k as f32 / n as f32;
            }
        }
        *cdf.last_mut().expect("n + 1 entries") = 1.0;
        Distribution1D {
            values,
            cdf,
            integral,
        }
    }

    /// The piece `u` falls in and the point in [0, 1).
    fn sample(&self, u: f32) -> (usize, f32) {
        let n = self.values.len();
        // The last k with cdf[k] ≤ u.
        let k = self.cdf.partition_point(|&c| c <= u).clamp(1, n) - 1;
        let width = self.cdf[k + 1] - self.cdf[k];
        let within = if width > 0.0 {
            ((u - self.cdf[k]) / width).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let x = ((k as f32 + within) / n as f32).min(1.0 - f32::EPSILON);
        (k, x)
    }

    /// The density of piece `k`.
    fn density(&self, k: usize) -> f32 {
        if self.integral > 0.0 {
            self.values[k] / self.integral
        } else {
            1.0
        }
    }
}

/// An equirectangular environment of linear RGB radiance.
#[derive(Clone, PartialEq)]
pub struct EnvironmentMap {
    width: usize,
    height: usize,
    /// Row-major texels, the top row (straight up) first.
    texels: Vec<Vec3>,
    /// Over the rows: each row's share.
    rows: Distribution1D,
    /// Within each row: each texel's share.
    columns: Vec<Distribution1D>,
}

impl std::fmt::Debug for EnvironmentMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EnvironmentMap({}×{})", self.width, self.height)
    }
}

/// A direction drawn from the map: its radiance and its density in solid angle.
#[derive(Clone, Copy, Debug)]
pub struct EnvironmentSample {
    /// Unit direction towards the environment.
    pub direction: Vec3,
    /// Radiance arriving along it.
    pub radiance: Vec3,
    /// Density per unit solid angle.
    pub pdf: f32,
}

impl EnvironmentMap {
    /// A map of `width × height` texels, the top row first; refuses negative or non-finite
    /// texels, naming the first, as from `source`.
    pub fn new(width: usize, height: usize, texels: Vec<Vec3>, source: &Path) -> Result<Self> {
        let bad = |reason: String| Error::Input {
            path: source.to_path_buf(),
            reason,
        };
        if width == 0 || height == 0 || texels.len() != width * height {
            return Err(bad(format!(
                "an environment map needs texels; it is {width}×{height}"
            )));
        }
        if let Some(k) = texels.iter().position(|t| {
            !(t.is_finite() && t.min_element() >= 0.0 && t.max_element() <= super::MAX_RADIANCE)
        }) {
            return Err(bad(format!(
                "texel ({}, {}) is {}: radiance must be from 0 to 1e20",
                k % width,
                k / width,
                texels[k]
            )));
        }
        // Each texel's weight is the brightest luminance of it and its eight neighbours: the
        // bilinear lookup spreads a bright texel half a texel into its neighbours, and a
        // density that covers them keeps L/pdf bounded there (a small sun stays quiet).
        let lum: Vec<f32> = texels.iter().map(|&t| luminance(t)).collect();
        let columns: Vec<Distribution1D> = (0..height)
            .map(|j| {
                let sin_theta = ((j as f32 + 0.5) / height as f32 * PI).sin();
                let rows = j.saturating_sub(1)..=(j + 1).min(height - 1);
                let weights = (0..width)
                    .map(|i| {
                        let brightest = rows
                            .clone()
                            .flat_map(|jj| {
                                [width - 1, 0, 1].map(|di| lum[jj * width + (i + di) % width])
                            })
                            .fold(0.0f32, f32::max);
                        brightest * sin_theta
                    })
                    .collect();
                Distribution1D::new(weights)
            })
            .collect();
        let rows = Distribution1D::new(columns.iter().map(|c| c.integral).collect());
        Ok(EnvironmentMap {
            width,
            height,
            texels,
            rows,
            columns,
        })
    }

    /// Reads an equirectangular map from OpenEXR (its first RGB layer) or Radiance `.hdr`,
    /// within the thread's memory budget ([`crate::budget::memory_budget`]): the
    /// file's size and then the size its header declares are checked before anything is
    /// decoded or allocated.
    pub fn read(path: &Path) -> Result<EnvironmentMap> {
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        // The format comes first: a map named wrongly is refused for that, present or not.
        if !matches!(extension.as_deref(), Some("exr" | "hdr")) {
            return Err(Error::Input {
                path: path.to_path_buf(),
                reason: "an environment map is an OpenEXR (.exr) or Radiance (.hdr) image".into(),
            });
        }
        let kind = crate::input::InputKind::EnvironmentMap;
        let exr = extension.as_deref() == Some("exr");
        let expect = if exr { OPEN_EXR } else { RADIANCE_HDR };
        let bytes = crate::input::read_input(path, expect, kind)?;
        let (width, height, texels) = match extension.as_deref() {
            Some("exr") => read_exr(path, &bytes)?,
            _ => read_hdr(path, &bytes)?,
        };
        EnvironmentMap::new(width, height, texels, path)
    }

    /// Its size in texels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The map as one array of floats, as the GPU's path tracer reads it: width, height, 1 when
    /// it can be sampled (0: all black) and an unused word; the texels' RGB row after row; the rows' CDF (height + 1 entries); each
    /// row's CDF over its texels (width + 1 entries each); each texel's density in (u, v), the
    /// row's density times the texel's within it.
    pub fn packed(&self) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut out = Vec::with_capacity(4 + 4 * w * h + (h + 1) + h * (w + 1));
        let sampled = if self.rows.integral > 0.0 { 1.0 } else { 0.0 };
        out.extend([w as f32, h as f32, sampled, 0.0]);
        out.extend(self.texels.iter().flat_map(|t| t.to_array()));
        out.extend(&self.rows.cdf);
        for column in &self.columns {
            out.extend(&column.cdf);
        }
        for (j, column) in self.columns.iter().enumerate() {
            out.extend((0..w).map(|i| self.rows.density(j) * column.density(i)));
        }
        out
    }

    /// Radiance arriving along `direction` (unit), bilinear between texel centres, wrapping
    /// around in u.
    pub fn radiance(&self, direction: Vec3) -> Vec3 {
        let (u, v) = direction_to_uv(direction);
        let x = u * self.width as f32 - 0.5;
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let column = |i: f32| (i as i64).rem_euclid(self.width as i64) as usize;
        let (i0, i1) = (column(x0), column(x0 + 1.0));
        let j0 = y0 as usize;
        let j1 = (j0 + 1).min(self.height - 1);
        let at = |i: usize, j: usize| self.texels[j * self.width + i];
        let top = at(i0, j0).lerp(at(i1, j0), fx);
        let bottom = at(i0, j1).lerp(at(i1, j1), fx);
        top.lerp(bottom, fy)
    }

    /// A direction drawn in proportion to luminance × sin θ from two uniform numbers.
    pub fn sample(&self, u: f32, v: f32) -> Option<EnvironmentSample> {
        if self.rows.integral <= 0.0 {
            return None;
        }
        let (j, y) = self.rows.sample(v);
        let (_, x) = self.columns[j].sample(u);
        let direction = uv_to_direction(x, y);
        // The density as `pdf` finds it again from the direction (on a texel's edge, rounding
        // may put the direction in its neighbour; MIS needs the two to agree).
        let pdf = self.pdf(direction);
        if pdf <= 0.0 {
            return None;
        }
        Some(EnvironmentSample {
            direction,
            radiance: self.radiance(direction),
            pdf,
        })
    }

    /// The density in solid angle with which [`EnvironmentMap::sample`] draws `direction`.
    pub fn pdf(&self, direction: Vec3) -> f32 {
        if self.rows.integral <= 0.0 {
            return 0.0;
        }
        let (u, v) = direction_to_uv(direction);
        let sin_theta = (v * PI).sin();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        let i = ((u * self.width as f32) as usize).min(self.width - 1);
        let j = ((v * self.height as f32) as usize).min(self.height - 1);
        self.rows.density(j) * self.columns[j].density(i) / (2.0 * PI * PI * sin_theta)
    }
}

/// The map's coordinates of a unit direction, each in [0, 1].
pub fn direction_to_uv(d: Vec3) -> (f32, f32) {
    let u = 0.5 + d.x.atan2(-d.z) / TAU;
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    (u, v)
}

/// The unit direction at map coordinates `(u, v)` (the inverse of [`direction_to_uv`]).
pub fn uv_to_direction(u: f32, v: f32) -> Vec3 {
    let phi = (u - 0.5) * TAU;
    let theta = v * PI;
    let sin_theta = theta.sin();
    Vec3::new(sin_theta * phi.sin(), theta.cos(), -sin_theta * phi.cos())
}

/// Bytes a map costs per texel at most while it is read and made samplable: the decoder's
/// pixels (up to 16), the texels (12), the sampling tables (8) and the GPU's copy (12).
pub const BYTES_PER_TEXEL: u64 = 48;

/// The error of a map whose file or declared size passes the memory budget.
fn over_budget(path: &Path, budget: u64, what: &str, bytes: u64) -> Error {
    Error::Input {
        path: path.to_path_buf(),
        reason: format!(
            "{what} {bytes} bytes, more than the memory budget of {budget} bytes (--memory-budget MIB raises it)"
        ),
    }
}

/// Refuses a map of `width` × `height` texels that the memory budget cannot hold.
fn check_declared_size(path: &Path, width: u64, height: u64) -> Result<()> {
    let budget = crate::budget::memory_budget();
    let bytes = width.saturating_mul(height).saturating_mul(BYTES_PER_TEXEL);
    if bytes > budget {
        return Err(over_budget(
            path,
            budget,
            &format!("declares {width}×{height} texels, about"),
            bytes,
        ));
    }
    Ok(())
}

/// An OpenEXR file starts with its magic number.
const OPEN_EXR: crate::input::Expect = crate::input::Expect::Prefix {
    starts: &[&[0x76, 0x2f, 0x31, 0x01]],
    trim: false,
    format: "OpenEXR",
};
/// A Radiance file starts `#?RADIANCE` (or `#?RGBE`, as some writers spell it).
const RADIANCE_HDR: crate::input::Expect = crate::input::Expect::Prefix {
    starts: &[b"#?"],
    trim: false,
    format: "Radiance HDR",
};

fn read_exr(path: &Path, bytes: &[u8]) -> Result<(usize, usize, Vec<Vec3>)> {
    use exr::prelude::*;
    let failed = |e: exr::error::Error| crate::error::Error::Input {
        path: path.to_path_buf(),
        reason: format!("reading OpenEXR failed: {e}"),
    };
    // The header first: its data windows bound what the layers allocate.
    let meta = exr::meta::MetaData::read_from_buffered(bytes, false).map_err(failed)?;
    for header in &meta.headers {
        let size = header.layer_size;
        check_declared_size(path, size.width() as u64, size.height() as u64)?;
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |resolution, _| {
                (
                    resolution.width(),
                    vec![Vec3::ZERO; resolution.width() * resolution.height()],
                )
            },
            |(width, texels): &mut (usize, Vec<Vec3>),
             position,
             (r, g, b, _a): (f32, f32, f32, f32)| {
                texels[position.y() * *width + position.x()] = Vec3::new(r, g, b);
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(failed)?;
    let (width, texels) = image.layer_data.channel_data.pixels;
    let height = texels.len() / width.max(1);
    Ok((width, height, texels))
}

fn read_hdr(path: &Path, bytes: &[u8]) -> Result<(usize, usize, Vec<Vec3>)> {
    let bad = |e: image::ImageError| Error::Input {
        path: path.to_path_buf(),
        reason: format!("reading Radiance HDR failed: {e}"),
    };
    // The bytes are within the budget (`read_input`), so the header's lines are too.
    let decoder = image::codecs::hdr::HdrDecoder::new(bytes).map_err(bad)?;
    let (width, height) = image::ImageDecoder::dimensions(&decoder);
    check_declared_size(path, u64::from(width), u64::from(height))?;
    let image = image::DynamicImage::from_decoder(decoder).map_err(bad)?;
    let rgb = image.into_rgb32f();
    let (width, height) = (rgb.width() as usize, rgb.height() as usize);
    let texels = rgb.pixels().map(|p| Vec3::new(p[0], p[1], p[2])).collect();
    Ok((width, height, texels))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn map(width: usize, height: usize, texel: impl Fn(usize, usize) -> Vec3) -> EnvironmentMap {
        let texels = (0..width * height)
            .map(|k| texel(k % width, k / width))
            .collect();
        EnvironmentMap::new(width, height, texels, Path::new("test.exr")).unwrap()
    }

    #[test]
    fn directions_and_coordinates_are_inverse() {
        for (u, v) in [(0.5, 0.5), (0.75, 0.25), (0.1, 0.9), (0.99, 0.01)] {
            let (u2, v2) = direction_to_uv(uv_to_direction(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5, "{u} {v}");
        }
        assert!((uv_to_direction(0.5, 0.5) - Vec3::NEG_Z).length() < 1e-6);
        assert!((uv_to_direction(0.75, 0.5) - Vec3::X).length() < 1e-6);
        assert!((uv_to_direction(0.3, 0.0) - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn a_constant_map_is_its_constant_and_its_pdf_is_uniform() {
        let m = map(16, 8, |_, _| Vec3::splat(2.0));
        let mut rng = SplitMix64(3);
        let mut solid_angle = 0.0f64;
        let samples = 100_000;
        for _ in 0..samples {
            // (None only at a pole, where the density in solid angle is undefined.)
            let Some(s) = m.sample(rng.next_f32(), rng.next_f32()) else {
                continue;
            };
            assert!((s.radiance - Vec3::splat(2.0)).length() < 1e-5);
            assert!((m.pdf(s.direction) - s.pdf).abs() < 1e-3 * s.pdf);
            solid_angle += f64::from(1.0 / s.pdf);
        }
        // E[1/pdf] is the solid angle the density covers: the whole sphere.
        let solid_angle = solid_angle / samples as f64;
        assert!(
            (solid_angle / (4.0 * std::f64::consts::PI) - 1.0).abs() < 0.01,
            "{solid_angle}"
        );
        // Density ∝ sin θ over texels of solid angle ∝ sin θ: 1/4π at a row's centre (but for
        // the sum of eight rows' sines against its integral, 0.6%).
        let near_equator = m.pdf(uv_to_direction(0.3, 3.5 / 8.0));
        assert!(
            (near_equator * 4.0 * PI - 1.0).abs() < 0.01,
            "{near_equator}"
        );
    }

    /// The estimator ∫ L dω ≈ mean of L/pdf over drawn directions agrees with the sum of the
    /// texels times their solid angles, for a map with one bright texel.
    #[test]
    fn sampling_integrates_the_map() {
        let m = map(32, 16, |i, j| {
            if (i, j) == (20, 5) {
                Vec3::splat(500.0)
            } else {
                Vec3::new(0.2, 0.5, 1.0) * (j as f32 + 1.0)
            }
        });
        // Direct sum over texels: radiance × solid angle (nearest lookups; bilinear spreads
        // each texel, but not its integral, away from the poles).
        let mut exact = 0.0f64;
        let n = 400;
        for a in 0..n {
            for b in 0..2 * n {
                let v = (a as f32 + 0.5) / n as f32;
                let u = (b as f32 + 0.5) / (2 * n) as f32;
                let dw = (PI / n as f32) * (TAU / (2 * n) as f32) * (v * PI).sin();
                exact += f64::from(luminance(m.radiance(uv_to_direction(u, v))) * dw);
            }
        }
        let mut rng = SplitMix64(11);
        let samples = 200_000;
        let mut sum = 0.0f64;
        for _ in 0..samples {
            if let Some(s) = m.sample(rng.next_f32(), rng.next_f32()) {
                sum += f64::from(luminance(s.radiance) / s.pdf);
            }
        }
        let estimate = sum / samples as f64;
        assert!(
            (estimate / exact - 1.0).abs() < 0.02,
            "estimate {estimate} exact {exact}"
        );
    }

    #[test]
    fn bad_texels_are_refused_by_position() {
        let mut texels = vec![Vec3::ONE; 8];
        texels[5] = Vec3::new(1.0, f32::NAN, 1.0);
        let e = EnvironmentMap::new(4, 2, texels, Path::new("sky.exr")).unwrap_err();
        assert!(
            e.to_string().contains("sky.exr") && e.to_string().contains("(1, 1)"),
            "{e}"
        );
    }
}
