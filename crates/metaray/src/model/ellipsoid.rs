//! Ellipsoidal balls. A ball may carry a linear map `M` from world offsets to its unit support:
//! its field at `p` is then `strength·K(|M·(p − c)|²)`, and its support is the ellipsoid
//! `|M·(p − c)| < 1`. A spherical ball of support radius `R` is the map `I/R`; spherical balls
//! store no map. Along a ray the squared local distance is again a quadratic in t, so the sweep's
//! chords, centre projections and bounds carry over unchanged ([`Ellipsoid::along`]).

use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};
use glam::{Mat3, Quat, Vec3};

/// The map of an ellipsoidal ball (see the module's text): 36 bytes, beside the ball's 32.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Ellipsoid {
    /// The rows of `M`: world offsets to the unit support.
    pub to_unit: [[f32; 3]; 3],
}

/// An ellipsoid along a ray `o + t·d`: `|M·(o + t·d − c)|² = ((t − center_t)² + miss_sq)·inv_r2`,
/// the form a sphere has with `inv_r2 = 1/R²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlongRay {
    /// Where the squared local distance is least.
    pub center_t: f32,
    /// The least squared local distance over `inv_r2`.
    pub miss_sq: f32,
    /// `|M·d|²`.
    pub inv_r2: f32,
    /// Half the length of the chord inside the support (0 when the ray misses it).
    pub half_chord: f32,
}

impl Ellipsoid {
    /// The support with semi-axes `radius·scales` along the ball's own x, y and z, turned into the
    /// world by `rotation` (normalised here). Scales and radius must be finite and above zero.
    pub fn new(radius: f32, scales: Vec3, rotation: Quat) -> Ellipsoid {
        Ellipsoid::from_axes(radius, scales, Mat3::from_quat(rotation.normalize()))
    }

    /// The support with semi-axes `radius·scales[k]` along the unit columns k of `axes`
    /// (orthonormal; a reflection gives the same ellipsoid).
    pub fn from_axes(radius: f32, scales: Vec3, axes: Mat3) -> Ellipsoid {
        let inverse_axes = Vec3::ONE / (scales * radius);
        // M = diag(1/(R·s))·Aᵀ: row k is the ball's axis k over its semi-axis.
        Ellipsoid {
            to_unit: [
                (axes.x_axis * inverse_axes.x).to_array(),
                (axes.y_axis * inverse_axes.y).to_array(),
                (axes.z_axis * inverse_axes.z).to_array(),
            ],
        }
    }

    /// Refuses a map that cannot be traced: not finite, or singular (a zero or infinite axis).
    pub fn validate(&self, index: usize) -> Result<()> {
        self.checked_half_extents(index).map(drop)
    }

    /// [`Ellipsoid::half_extents`], after the checks of [`Ellipsoid::validate`].
    pub fn checked_half_extents(&self, index: usize) -> Result<Vec3> {
        let bad = |reason: String| Err(Error::InvalidBall { index, reason });
        if !self.to_unit.iter().flatten().all(|v| v.is_finite()) {
            return bad(format!("ellipsoid map {:?} is not finite", self.to_unit));
        }
        let det = self.matrix().determinant();
        let half = self.half_extents();
        if !(det.abs() > 1e-30 && det.is_finite() && half.is_finite()) {
            return bad(format!(
                "ellipsoid map {:?} is singular (an axis of length 0 or infinity)",
                self.to_unit
            ));
        }
        Ok(half)
    }

    /// `M` as a matrix.
    pub fn matrix(&self) -> Mat3 {
        Mat3::from_cols_array_2d(&self.to_unit).transpose()
    }

    /// `M·offset`.
    #[inline]
    pub fn local(&self, offset: Vec3) -> Vec3 {
        let [r0, r1, r2] = self.to_unit.map(Vec3::from_array);
        Vec3::new(r0.dot(offset), r1.dot(offset), r2.dot(offset))
    }

    /// The squared local distance `|M·offset|²` (below 1 inside the support).
    #[inline]
    pub fn q(&self, offset: Vec3) -> f32 {
        self.local(offset).length_squared()
    }

    /// `q` and its gradient `2·Mᵀ·M·offset`.
    #[inline]
    pub fn q_and_gradient(&self, offset: Vec3) -> (f32, Vec3) {
        let u = self.local(offset);
        let [r0, r1, r2] = self.to_unit.map(Vec3::from_array);
        (u.length_squared(), 2.0 * (r0 * u.x + r1 * u.y + r2 * u.z))
    }

    /// Half the extents of the support's box: along world axis k, `√(Σⱼ Fₖⱼ²)` for the map
    /// `F = M⁻¹` from the unit support to the world.
    pub fn half_extents(&self) -> Vec3 {
        let forward = self.matrix().inverse();
        Vec3::new(
            forward.row(0).length(),
            forward.row(1).length(),
            forward.row(2).length(),
        )
    }

    /// The largest semi-axis: the radius of the least sphere around the support.
    pub fn largest_semi_axis(&self) -> f32 {
        let forward = self.matrix().inverse();
        let (values, _) = symmetric_eigen(forward * forward.transpose());
        values.max_element().max(0.0).sqrt()
    }

    /// The support along the ray `origin + t·direction` from the ball's `center`.
    #[inline]
    pub fn along(&self, center: Vec3, origin: Vec3, direction: Vec3) -> AlongRay {
        let u = self.local(origin - center);
        let v = self.local(direction);
        let inv_r2 = v.length_squared();
        let center_t = -u.dot(v) / inv_r2;
        // The least squared local distance, from the offset at `center_t` (no cancellation).
        let least = (u + v * center_t).length_squared();
        let half_chord = if least < 1.0 {
            ((1.0 - least) / inv_r2).sqrt()
        } else {
            0.0
        };
        AlongRay {
            center_t,
            miss_sq: least / inv_r2,
            inv_r2,
            half_chord,
        }
    }
}

/// Eigenvalues and unit eigenvectors (the columns, in the same order) of a symmetric 3×3 matrix,
/// by cyclic Jacobi rotations in f64: each rotation zeroes one off-diagonal entry, and a few
/// sweeps bring them all below the rounding of the diagonal. Unsorted.
pub fn symmetric_eigen(matrix: Mat3) -> (Vec3, Mat3) {
    let mut a = [[0.0f64; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, entry) in row.iter_mut().enumerate() {
            // Symmetrised, so that rounding in the input cannot break the method.
            *entry = 0.5 * (matrix.col(j)[i] as f64 + matrix.col(i)[j] as f64);
        }
    }
    let mut v = [[1.0f64, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..32 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let diagonal = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * diagonal || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // J is the identity but for J[p][p] = J[q][q] = c, J[p][q] = s, J[q][p] = −s, with
            // the angle that zeroes the (p, q) entry of Jᵀ·A·J.
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            // (√(θ² + 1) rather than hypot, a libm call that took half the decomposition's time;
            // where θ² overflows, t is 0 instead of below 1e−154, the same rotation.)
            let t = if theta >= 0.0 { 1.0 } else { -1.0 }
                / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (kp, kq) = (row[p], row[q]);
                row[p] = c * kp - s * kq;
                row[q] = s * kp + c * kq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
            for row in v.iter_mut() {
                let (kp, kq) = (row[p], row[q]);
                row[p] = c * kp - s * kq;
                row[q] = s * kp + c * kq;
            }
        }
    }
    let column = |j: usize| Vec3::new(v[0][j] as f32, v[1][j] as f32, v[2][j] as f32);
    (
        Vec3::new(a[0][0] as f32, a[1][1] as f32, a[2][2] as f32),
        Mat3::from_cols(column(0), column(1), column(2)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn random_rotation(rng: &mut SplitMix64) -> Quat {
        let mut q = || 2.0 * rng.next_f32() - 1.0;
        Quat::from_xyzw(q(), q(), q(), q()).normalize()
    }

    #[test]
    fn jacobi_diagonalises_random_symmetric_matrices() {
        let mut rng = SplitMix64(7);
        for case in 0..500 {
            let rotation = Mat3::from_quat(random_rotation(&mut rng));
            let mut value = || 10.0 * rng.next_f32() - 2.0;
            let mut values = Vec3::new(value(), value(), value());
            if case % 5 == 0 {
                values.y = values.x; // repeated eigenvalues
            }
            let a = rotation * Mat3::from_diagonal(values) * rotation.transpose();
            let (found, vectors) = symmetric_eigen(a);
            let back = vectors * Mat3::from_diagonal(found) * vectors.transpose();
            let orthonormal = vectors.transpose() * vectors;
            for j in 0..3 {
                let (err, unit) = (
                    back.col(j) - a.col(j),
                    orthonormal.col(j) - Mat3::IDENTITY.col(j),
                );
                assert!(
                    err.abs().max_element() < 1e-4 * (1.0 + values.abs().max_element()),
                    "{a:?}: {back:?}"
                );
                assert!(unit.abs().max_element() < 1e-5, "{vectors:?}");
            }
            let mut sorted = found.to_array();
            sorted.sort_by(f32::total_cmp);
            let mut expected = values.to_array();
            expected.sort_by(f32::total_cmp);
            for (f, e) in sorted.iter().zip(expected) {
                assert!(
                    (f - e).abs() < 1e-4 * (1.0 + e.abs()),
                    "{found} against {values}"
                );
            }
        }
    }

    #[test]
    fn an_ellipsoid_has_its_semi_axes_its_box_and_its_quadratic_along_rays() {
        let mut rng = SplitMix64(3);
        for _ in 0..300 {
            let rotation = random_rotation(&mut rng);
            let scales = Vec3::new(
                0.2 + 2.0 * rng.next_f32(),
                0.2 + 2.0 * rng.next_f32(),
                0.2 + 2.0 * rng.next_f32(),
            );
            let radius = 0.5 + rng.next_f32();
            let e = Ellipsoid::new(radius, scales, rotation);
            // Each semi-axis end is on the support's boundary.
            let axes = Mat3::from_quat(rotation);
            for k in 0..3 {
                let end = axes.col(k) * radius * scales[k];
                assert!((e.q(end) - 1.0).abs() < 1e-4);
            }
            assert!((e.largest_semi_axis() - radius * scales.max_element()).abs() < 1e-4 * radius);
            // The box touches the support: the support's extreme along each axis.
            let half = e.half_extents();
            let mut extreme = Vec3::ZERO;
            for i in 0..2000 {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / 2000.0;
                let phi = i as f32 * 2.399_963;
                let unit = Vec3::new(
                    (1.0 - z * z).sqrt() * phi.cos(),
                    (1.0 - z * z).sqrt() * phi.sin(),
                    z,
                );
                let world = axes * (unit * scales * radius);
                extreme = extreme.max(world.abs());
            }
            assert!(
                (extreme - half).max_element() < 1e-4
                    && (half - extreme).max_element() < 2e-2 * radius * scales.max_element(),
                "{half} against {extreme}"
            );
            // Along a ray, the quadratic form equals the local distance.
            let center = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            let origin = Vec3::new(-3.0, 2.0 * rng.next_f32() - 1.0, 2.0 * rng.next_f32() - 1.0);
            let direction = Vec3::new(1.0, 0.3 * rng.next_f32(), -0.2 * rng.next_f32()).normalize();
            let along = e.along(center, origin, direction);
            for t in [0.0, 1.5, 3.0, 4.5] {
                let direct = e.q(origin + direction * t - center);
                let quadratic = ((t - along.center_t).powi(2) + along.miss_sq) * along.inv_r2;
                assert!((direct - quadratic).abs() < 1e-4 * (1.0 + direct));
            }
            if along.half_chord > 0.0 {
                for t in [
                    along.center_t - along.half_chord,
                    along.center_t + along.half_chord,
                ] {
                    assert!((e.q(origin + direction * t - center) - 1.0).abs() < 1e-3);
                }
            }
        }
    }

    #[test]
    fn the_gradient_of_q_is_its_derivative() {
        let e = Ellipsoid::new(
            1.3,
            Vec3::new(0.5, 1.0, 2.0),
            Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.3),
        );
        let offset = Vec3::new(0.2, -0.4, 0.7);
        let (_, gradient) = e.q_and_gradient(offset);
        let h = 1e-3;
        for k in 0..3 {
            let step = Vec3::AXES[k] * h;
            let numeric = (e.q(offset + step) - e.q(offset - step)) / (2.0 * h);
            assert!(
                (numeric - gradient[k]).abs() < 1e-3,
                "{k}: {numeric} against {}",
                gradient[k]
            );
        }
    }
}
