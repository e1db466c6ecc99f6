//! Metaballs and their summed field.

use crate::error::{Error, Result};
use crate::kernel::Kernel;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

pub mod anisotropy;
mod ellipsoid;
pub use ellipsoid::{symmetric_eigen, AlongRay, Ellipsoid, ShapePart, MAX_AXIS_RATIO};

/// One metaball, exactly as the BVH stores it and the GPU reads it.
///
/// Two 16-byte vectors: `(center, support_radius)` and `(color, strength)`.
/// Keep in sync with `crates/metaray-gpu/shaders/` once the GPU backend exists.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct Ball {
    /// Center in world space.
    pub center: [f32; 3],
    /// Radius of the support: the ball contributes nothing at distance ≥ this.
    pub support_radius: f32,
    /// Linear RGB color, blended by contribution at a hit.
    pub color: [f32; 3],
    /// Field at the center; negative values carve the surface.
    pub strength: f32,
}

impl Ball {
    /// A ball with the default (white) color.
    pub fn new(center: Vec3, support_radius: f32, strength: f32) -> Ball {
        Ball {
            center: center.to_array(),
            support_radius,
            color: [1.0; 3],
            strength,
        }
    }

    /// The same ball with another color.
    pub fn with_color(mut self, color: [f32; 3]) -> Ball {
        self.color = color;
        self
    }

    /// Center as a vector.
    #[inline]
    pub fn center(&self) -> Vec3 {
        Vec3::from_array(self.center)
    }

    /// Refuses what cannot be rendered: non-finite values, radii ≤ 0, and magnitudes beyond
    /// [`MAX_MAGNITUDE`] (their squares would overflow `f32`).
    pub fn validate(&self, index: usize) -> Result<()> {
        let bad = |reason: String| Err(Error::InvalidBall { index, reason });
        if !self.center.iter().all(|c| c.is_finite()) {
            return bad(format!("center {:?} is not finite", self.center));
        }
        if !self.support_radius.is_finite() || self.support_radius <= 0.0 {
            return bad(format!(
                "radius {} must be a finite number > 0",
                self.support_radius
            ));
        }
        if self.support_radius < MIN_RADIUS {
            return bad(format!(
                "radius {:e} is below {MIN_RADIUS:e}",
                self.support_radius
            ));
        }
        if self.center.iter().any(|c| c.abs() > MAX_MAGNITUDE)
            || self.support_radius > MAX_MAGNITUDE
        {
            return bad(format!(
                "center {:?} or radius {:e} is beyond ±{MAX_MAGNITUDE:e}",
                self.center, self.support_radius
            ));
        }
        if !self.strength.is_finite() {
            return bad(format!("strength {} is not finite", self.strength));
        }
        if !self.color.iter().all(|c| c.is_finite() && *c >= 0.0) {
            return bad(format!("color {:?} must be finite and ≥ 0", self.color));
        }
        Ok(())
    }

    /// This ball's contribution `s·K(|p − c|²/R²)` at `p`.
    #[inline]
    pub fn field_at(&self, kernel: Kernel, p: Vec3) -> f32 {
        self.strength * kernel.value(self.q_at(None, p))
    }

    /// The squared distance from the center to `p` in units of the support (below 1 inside
    /// it): through the ellipsoid's map `shape` when the ball has one.
    #[inline]
    pub fn q_at(&self, shape: Option<&Ellipsoid>, p: Vec3) -> f32 {
        let offset = p - self.center();
        match shape {
            Some(shape) => shape.q(offset),
            None => offset.length_squared() / (self.support_radius * self.support_radius),
        }
    }
}

/// Balls and, for ellipsoidal ones, their maps: `shapes` is empty (every ball a sphere) or holds
/// one map per ball. An ellipsoidal ball's `support_radius` is its largest semi-axis, so that
/// every test on the sphere around a support stays conservative.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BallSet {
    /// The balls.
    pub balls: Vec<Ball>,
    /// Empty, or the map of each ball.
    pub shapes: Vec<Ellipsoid>,
    /// Empty, or each ball's velocity in units per second (for motion blur).
    pub velocities: Vec<Vec3>,
}

impl BallSet {
    /// Spherical balls.
    pub fn spheres(balls: Vec<Ball>) -> BallSet {
        BallSet {
            balls,
            shapes: Vec::new(),
            velocities: Vec::new(),
        }
    }

    /// The map of ball `i`, when the balls have maps.
    #[inline]
    pub fn shape(&self, i: usize) -> Option<&Ellipsoid> {
        self.shapes.get(i)
    }

    /// Checks every ball and map; the first bad one is reported with its index.
    pub fn validate(&self) -> Result<()> {
        validate_balls(&self.balls)?;
        validate_shapes(&self.balls, &self.shapes)
    }
}

/// Checks that `shapes` is empty or one map per ball, each sound and with its box inside its
/// ball's `support_radius`.
pub fn validate_shapes(balls: &[Ball], shapes: &[Ellipsoid]) -> Result<()> {
    if shapes.is_empty() {
        return Ok(());
    }
    if shapes.len() != balls.len() {
        return Err(Error::InvalidParameter {
            name: "shapes".into(),
            value: shapes.len().to_string(),
            reason: format!(
                "{} balls need one ellipsoid map each or none, not {}",
                balls.len(),
                shapes.len()
            ),
        });
    }
    // Every build checks its maps: cheap tests only (no eigen-decomposition per ball). A box
    // half-extent past the support radius means the ellipsoid reaches past it.
    shapes
        .iter()
        .zip(balls)
        .enumerate()
        .try_for_each(|(i, (shape, ball))| {
            let reach = shape.checked_half_extents(i)?.max_element();
            if reach > ball.support_radius * (1.0 + 1e-4) {
                return Err(Error::InvalidBall {
                    index: i,
                    reason: format!(
                        "its ellipsoid reaches {reach} from the center along an axis, beyond its support radius {}",
                        ball.support_radius
                    ),
                });
            }
            Ok(())
        })
}

/// Largest coordinate or radius accepted: distances squared must stay far inside `f32`'s range.
pub const MAX_MAGNITUDE: f32 = 1e15;

/// Smallest radius accepted: its square, and the inverse of that, stay inside `f32`'s range.
pub const MIN_RADIUS: f32 = 1e-15;

/// Checks every ball; the first bad one is reported with its index.
pub fn validate_balls(balls: &[Ball]) -> Result<()> {
    balls
        .iter()
        .enumerate()
        .try_for_each(|(i, b)| b.validate(i))
}

/// Checks the iso-value: the surface needs a finite threshold above zero (the field is zero far
/// away, so a threshold ≤ 0 would put all of space inside).
pub fn validate_threshold(threshold: f32) -> Result<()> {
    if threshold.is_finite() && threshold > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "threshold".into(),
            value: threshold.to_string(),
            reason: "must be a finite number > 0".into(),
        })
    }
}

/// The field over *all* balls (with their maps, when `shapes` holds them), by brute force: the
/// reference every fast path is tested against.
pub fn brute_force_field(balls: &[Ball], shapes: &[Ellipsoid], kernel: Kernel, p: Vec3) -> f32 {
    balls
        .iter()
        .enumerate()
        .map(|(i, b)| b.strength * kernel.value(b.q_at(shapes.get(i), p)))
        .sum()
}

/// Field, gradient and contribution-weighted color at `p` over the given balls.
///
/// The color weights are the positive contributions; where none is positive the result is white.
#[derive(Clone, Copy, Debug)]
pub struct FieldSample {
    /// Σ s·K.
    pub value: f32,
    /// ∇ of the field (points towards increasing field, i.e. inwards).
    pub gradient: Vec3,
    /// Contribution-weighted color.
    pub color: Vec3,
}

/// Evaluates value, gradient and color over `balls` (with their maps, when `shapes` holds them)
/// selected by `indices`.
pub fn field_sample<'a>(
    balls: &'a [Ball],
    shapes: &[Ellipsoid],
    indices: impl IntoIterator<Item = &'a u32>,
    kernel: Kernel,
    p: Vec3,
) -> FieldSample {
    field_sample_with(balls, shapes, indices, kernel, p, |i| balls[i].center())
}

/// [`field_sample`] with ball `i` centred at `center(i)` (a moving ball where it is at a ray's
/// time, [`crate::bvh::Bvh::center_at`]).
pub fn field_sample_with<'a>(
    balls: &'a [Ball],
    shapes: &[Ellipsoid],
    indices: impl IntoIterator<Item = &'a u32>,
    kernel: Kernel,
    p: Vec3,
    center: impl Fn(usize) -> Vec3,
) -> FieldSample {
    let mut value = 0.0;
    let mut gradient = Vec3::ZERO;
    let mut color = Vec3::ZERO;
    let mut weight = 0.0;
    for &i in indices {
        let ball = &balls[i as usize];
        let offset = p - center(i as usize);
        // q and ∇q = 2·offset/R² for a sphere, 2·MᵀM·offset through a map (the sphere's
        // factors multiplied in the order the spherical path always used).
        let (q, q_gradient, factor) = match shapes.get(i as usize) {
            Some(shape) => {
                let (q, gradient) = shape.q_and_gradient(offset);
                (q, gradient, 1.0)
            }
            None => {
                let inv_r2 = 1.0 / (ball.support_radius * ball.support_radius);
                (offset.length_squared() * inv_r2, offset, 2.0 * inv_r2)
            }
        };
        if q >= 1.0 {
            continue;
        }
        let (k, slope) = kernel.value_and_slope(q);
        let contribution = ball.strength * k;
        value += contribution;
        gradient += q_gradient * (ball.strength * slope * factor);
        if contribution > 0.0 {
            color += Vec3::from_array(ball.color) * contribution;
            weight += contribution;
        }
    }
    let color = if weight > 0.0 {
        color / weight
    } else {
        Vec3::ONE
    };
    FieldSample {
        value,
        gradient,
        color,
    }
}

/// Balls whose neighbours [`mean_neighbours`] counts exactly; beyond, it averages over this many.
pub const NEIGHBOUR_SAMPLE: usize = 10_000;

/// How dense a scene is, as SPH codes count it: the mean number of other balls whose centers lie
/// inside a ball's support (exact up to [`NEIGHBOUR_SAMPLE`] balls, else over that many spread
/// evenly through the list). Found with a uniform grid of cells as wide as the largest support.
pub fn mean_neighbours(balls: &[Ball]) -> f64 {
    use std::collections::HashMap;
    let Some(largest) = balls.iter().map(|b| b.support_radius).reduce(f32::max) else {
        return 0.0;
    };
    let cell = largest;
    let key = |p: Vec3| (p / cell).floor().as_ivec3();
    let mut grid: HashMap<glam::IVec3, Vec<u32>> = HashMap::new();
    for (i, b) in balls.iter().enumerate() {
        grid.entry(key(b.center())).or_default().push(i as u32);
    }
    let step = balls.len().div_ceil(NEIGHBOUR_SAMPLE).max(1);
    let sampled: Vec<usize> = (0..balls.len()).step_by(step).collect();
    let total: usize = sampled
        .iter()
        .map(|&i| {
            let a = &balls[i];
            let home = key(a.center());
            let mut count = 0;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(list) = grid.get(&(home + glam::IVec3::new(dx, dy, dz))) else {
                            continue;
                        };
                        count += list
                            .iter()
                            .filter(|&&j| {
                                let b = &balls[j as usize];
                                let r = a.support_radius;
                                j as usize != i
                                    && (a.center() - b.center()).length_squared() < r * r
                            })
                            .count();
                    }
                }
            }
            count
        })
        .sum();
    total as f64 / sampled.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ball_layout_is_two_vec4() {
        assert_eq!(std::mem::size_of::<Ball>(), 32);
        assert_eq!(std::mem::align_of::<Ball>(), 16);
    }

    #[test]
    fn validation_rejects_bad_balls() {
        let good = Ball::new(Vec3::ZERO, 1.0, 1.0);
        assert!(good.validate(0).is_ok());
        let mut b = good;
        b.center[1] = f32::NAN;
        assert!(b.validate(0).is_err());
        let mut b = good;
        b.support_radius = -1.0;
        assert!(b.validate(3).unwrap_err().to_string().contains("ball 3"));
        let mut b = good;
        b.support_radius = 0.0;
        assert!(b.validate(0).is_err());
        let mut b = good;
        b.center[2] = 2e15;
        assert!(b.validate(0).is_err());
        assert!(validate_threshold(0.0).is_err());
        assert!(validate_threshold(f32::NAN).is_err());
        assert!(validate_threshold(0.5).is_ok());
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let balls = [
            Ball::new(Vec3::new(0.0, 0.0, 0.0), 1.5, 1.0),
            Ball::new(Vec3::new(0.7, 0.2, -0.1), 1.0, -0.5),
            Ball::new(Vec3::new(-0.3, 0.6, 0.4), 2.0, 0.8),
        ];
        let idx: Vec<u32> = (0..3).collect();
        // Spheres, and the same balls as rotated ellipsoids (inside their support radii).
        let ellipsoids: Vec<Ellipsoid> = balls
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let rotation =
                    glam::Quat::from_rotation_y(0.3 + i as f32) * glam::Quat::from_rotation_x(0.8);
                Ellipsoid::new(b.support_radius, Vec3::new(1.0, 0.45, 0.7), rotation)
            })
            .collect();
        for shapes in [&[][..], &ellipsoids[..]] {
            for kernel in Kernel::ALL {
                let p = Vec3::new(0.21, 0.33, -0.17);
                let s = field_sample(&balls, shapes, &idx, kernel, p);
                let field = |p: Vec3| brute_force_field(&balls, shapes, kernel, p);
                let h = 1e-3;
                let numeric = Vec3::new(
                    field(p + Vec3::X * h) - field(p - Vec3::X * h),
                    field(p + Vec3::Y * h) - field(p - Vec3::Y * h),
                    field(p + Vec3::Z * h) - field(p - Vec3::Z * h),
                ) / (2.0 * h);
                assert!(
                    (s.gradient - numeric).length() < 1e-2,
                    "{kernel:?}: {} vs {numeric}",
                    s.gradient
                );
                assert!((s.value - field(p)).abs() < 1e-6);
                assert!(
                    s.value.abs() > 0.05,
                    "{kernel:?}: the point is inside supports"
                );
            }
        }
    }
}
