//! splashsurf's units for SPH data: a particle radius, a smoothing length and a surface
//! threshold in units of the rest field.

use super::resolve::{shown, Resolver};
use crate::error::Result;
use crate::kernel::Kernel;
use crate::settings::{default, name};

/// splashsurf's units, resolved: every ball's support, the rest spacing, the threshold in units
/// of the rest field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct SphUnits {
    /// Every ball's support radius, 2·S·r.
    pub support: f32,
    /// The rest spacing, 2r.
    pub spacing: f32,
    /// The threshold in units of the rest field.
    pub surface_threshold: f32,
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

/// The largest SPH smoothing length, in particle radii, that a job takes: splashsurf's are 1.2
/// to 4, and past this the support holds more than a quarter of a million particles.
pub const MAX_SMOOTHING_LENGTH: f32 = 32.0;

impl SphUnits {
    /// splashsurf's particle radius, smoothing length and surface threshold, when given.
    pub(super) fn resolve(r: &Resolver) -> Result<Option<SphUnits>> {
        let v = &r.values;
        let (smoothing, surface) = (v.smoothing_length, v.surface_threshold);
        // (`smoothing_length` and `surface_threshold` without it are refused by the table's
        // `requires`.)
        let Some(particle_radius) = v.particle_radius else {
            return Ok(None);
        };
        if v.radius.is_some() {
            return Err(r.bad(
                name::particle_radius,
                particle_radius,
                "give either particle_radius (SPH: the support is 2 × smoothing_length × it) or radius (the support itself), not both",
            ));
        }
        let smoothing = smoothing.unwrap_or(default::smoothing_length);
        if smoothing > MAX_SMOOTHING_LENGTH {
            return Err(r.bad(
                name::smoothing_length,
                shown(smoothing),
                format!(
                    "at most {MAX_SMOOTHING_LENGTH} particle radii (splashsurf's are 1.2 to 4)"
                ),
            ));
        }
        let support = 2.0 * smoothing * particle_radius;
        if !(crate::model::MIN_RADIUS..=crate::model::MAX_MAGNITUDE).contains(&support) {
            return Err(r.bad(
                name::particle_radius,
                shown(particle_radius),
                format!(
                    "the support (2 × smoothing_length × it, {}) must be from {:e} to {:e}",
                    shown(support),
                    crate::model::MIN_RADIUS,
                    crate::model::MAX_MAGNITUDE
                ),
            ));
        }
        let surface = surface.unwrap_or(default::surface_threshold);
        Ok(Some(SphUnits {
            support: 2.0 * smoothing * particle_radius,
            spacing: 2.0 * particle_radius,
            surface_threshold: surface,
        }))
    }
}
