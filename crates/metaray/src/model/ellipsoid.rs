//! Ellipsoidal balls. A ball may carry a linear map `M` from world offsets to its unit support:
//! its field at `p` is then `strength·K(|M·(p − c)|²)`, and its support is the ellipsoid
//! `|M·(p − c)| < 1`. A spherical ball of support radius `R` is the map `I/R`; spherical balls
//! store no map. Along a ray the squared local distance is again a quadratic in t, so the sweep's
//! chords, centre projections and bounds carry over unchanged ([`Ellipsoid::along`]).

use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};
use glam::{DMat3, DVec3, Mat3, Quat, Vec3};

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

/// The most one semi-axis of a ball may be longer than another: past it f32 cannot follow the
/// thin axis along a ray (a ratio of 1e6 showed a disc with holes, 1e7 nothing).
pub const MAX_AXIS_RATIO: f32 = 1e4;

/// Which of a ball's shape values [`Ellipsoid::checked`] refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapePart {
    /// The scales (the semi-axes in radii).
    Scales,
    /// The quaternion.
    Rotation,
}

impl Ellipsoid {
    /// The ellipsoid of a ball of support radius `radius` from a file's or an array's values:
    /// `scales`, the semi-axes in radii, each finite and above zero and at most
    /// [`MAX_AXIS_RATIO`] times another; and the quaternion `(w, x, y, z)`, finite and not zero,
    /// normalised in f64 (in f32 the square of 3e38 is infinite, and 1e-20 underflows). The error
    /// says which values and why, for the caller to name them.
    pub fn checked(
        radius: f32,
        scales: Vec3,
        [w, x, y, z]: [f32; 4],
    ) -> std::result::Result<Ellipsoid, (ShapePart, &'static str)> {
        if !(scales.is_finite() && scales.min_element() > 0.0) {
            return Err((ShapePart::Scales, "each must be a finite number > 0"));
        }
        if scales.max_element() > MAX_AXIS_RATIO * scales.min_element() {
            return Err((
                ShapePart::Scales,
                "the longest is more than 10000 times the shortest (too thin to trace in f32)",
            ));
        }
        let q = glam::DVec4::new(f64::from(x), f64::from(y), f64::from(z), f64::from(w));
        let length = q.length();
        if !(q.is_finite() && length > 0.0) {
            return Err((
                ShapePart::Rotation,
                "a quaternion must be finite and not zero",
            ));
        }
        let unit = (q / length).as_vec4();
        Ok(Ellipsoid::new(radius, scales, Quat::from_vec4(unit)))
    }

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
        // One division, for the three quotients: it depends on `v` alone, so in the tracer's
        // lanes it runs while `u` is computed rather than after.
        let r = 1.0 / inv_r2;
        let center_t = -u.dot(v) * r;
        // The least squared local distance, from the offset at `center_t` (no cancellation).
        let least = (u + v * center_t).length_squared();
        let half_chord = if least < 1.0 {
            ((1.0 - least) * r).sqrt()
        } else {
            0.0
        };
        AlongRay {
            center_t,
            miss_sq: least * r,
            inv_r2,
            half_chord,
        }
    }
}

/// Eigenvalues and unit eigenvectors (the columns, in the same order) of a symmetric 3×3 matrix,
/// in closed form in f64 (the trigonometric roots of the characteristic cubic, and the vectors
/// as in Eberly's "A Robust Eigensolver for 3×3 Symmetric Matrices"): the vector of the
/// eigenvalue farthest from the other two is the longest cross product of two rows of A − λI,
/// and the second is the null vector of A − λI restricted to the plane normal to it, so that
/// repeated and nearly repeated eigenvalues still give an orthonormal basis. Unsorted. The
/// cyclic Jacobi rotations of the tests, the slow twin, took 1.8× as long (438 against 247 ns a
/// matrix), a fifth of the anisotropy pass.
pub fn symmetric_eigen(matrix: Mat3) -> (Vec3, Mat3) {
    // Symmetrised, so that rounding in the input cannot break the method, and scaled to entries
    // of at most one, so that no product below over- or underflows.
    let m = matrix.as_dmat3();
    let symmetric = (m + m.transpose()) * 0.5;
    let scale = symmetric
        .to_cols_array()
        .iter()
        .fold(0.0f64, |most, v| most.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        let value = if scale == 0.0 { 0.0 } else { f32::NAN };
        return (Vec3::splat(value), Mat3::IDENTITY);
    }
    let a = symmetric * (1.0 / scale);
    let minus = |value: f64| a - DMat3::from_diagonal(DVec3::splat(value));
    let mean = (a.x_axis.x + a.y_axis.y + a.z_axis.z) / 3.0;
    let shifted = minus(mean);
    let spread2 = shifted.to_cols_array().iter().map(|v| v * v).sum::<f64>() / 6.0;
    if spread2 <= 1e-30 {
        // A multiple of the identity: every basis is an eigenbasis.
        return (Vec3::splat((mean * scale) as f32), Mat3::IDENTITY);
    }
    let spread = spread2.sqrt();
    // The roots of det(B − βI) = 0 for B = (A − mean·I)/spread are 2·cos(φ + 2πk/3).
    let half_det = (shifted.determinant() / (spread2 * spread) * 0.5).clamp(-1.0, 1.0);
    let phi = half_det.acos() / 3.0;
    let largest = mean + 2.0 * spread * phi.cos();
    let smallest = mean + 2.0 * spread * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let middle = 3.0 * mean - largest - smallest;
    // cos(3φ) ≥ 0: the largest is at least as far from the middle as the smallest is.
    let (apart, near, other) = if half_det >= 0.0 {
        (largest, middle, smallest)
    } else {
        (smallest, middle, largest)
    };
    let first = null_vector(minus(apart));
    let second = null_vector_normal_to(minus(near), first);
    let third = first.cross(second);
    (
        Vec3::new(
            (apart * scale) as f32,
            (near * scale) as f32,
            (other * scale) as f32,
        ),
        Mat3::from_cols(first.as_vec3(), second.as_vec3(), third.as_vec3()),
    )
}

/// A unit vector of the null space of the singular symmetric `matrix`: the longest cross
/// product of two of its rows (its columns), normal to both, where the eigenvalue is simple.
fn null_vector(matrix: DMat3) -> DVec3 {
    let [r0, r1, r2] = [matrix.x_axis, matrix.y_axis, matrix.z_axis];
    let longest = [r0.cross(r1), r0.cross(r2), r1.cross(r2)]
        .into_iter()
        .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))
        .expect("three products");
    longest.try_normalize().unwrap_or(DVec3::X)
}

/// A unit vector normal to `axis` (unit) that the symmetric `matrix` maps to (nearly) zero: the
/// null vector of its 2×2 restriction to the plane normal to `axis`.
fn null_vector_normal_to(matrix: DMat3, axis: DVec3) -> DVec3 {
    let (u, v) = axis.any_orthonormal_pair();
    let (m00, m01, m11) = (u.dot(matrix * u), u.dot(matrix * v), v.dot(matrix * v));
    // The null vector of [[m00, m01], [m01, m11]] from its larger row; none when both are zero
    // (a repeated eigenvalue: every vector of the plane).
    let (x, y) = if m00.abs().max(m01.abs()) >= m11.abs().max(m01.abs()) {
        (-m01, m00)
    } else {
        (-m11, m01)
    };
    let length = (x * x + y * y).sqrt();
    if length > 0.0 {
        u * (x / length) + v * (y / length)
    } else {
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn random_rotation(rng: &mut SplitMix64) -> Quat {
        let mut q = || 2.0 * rng.next_f32() - 1.0;
        Quat::from_xyzw(q(), q(), q(), q()).normalize()
    }

    /// The slow, obvious twin of [`symmetric_eigen`]: eigenvalues and unit eigenvectors
    /// by cyclic Jacobi rotations in f64: each rotation zeroes one off-diagonal entry, and a few
    /// sweeps bring them all below the rounding of the diagonal. Unsorted.
    fn jacobi_eigen(matrix: Mat3) -> (Vec3, Mat3) {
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

    /// Symmetric matrices with every kind of spectrum a covariance has: distinct, repeated
    /// (a pair or all three), nearly repeated, of rank one (neighbours on a line) or two (in a
    /// plane), and scaled from 1e−12 to 1e6 (covariances are squared lengths).
    fn spectra(rng: &mut SplitMix64) -> Vec<Mat3> {
        let mut cases = Vec::new();
        for case in 0..600 {
            let rotation = Mat3::from_quat(random_rotation(rng));
            let mut value = || 10.0 * rng.next_f32() - 2.0;
            let mut values = Vec3::new(value(), value(), value());
            match case % 8 {
                1 => values.y = values.x,
                2 => values = Vec3::splat(values.x),
                3 => values.y = values.x * (1.0 + 1e-5),
                4 => values = Vec3::new(values.x.abs() + 0.1, 0.0, 0.0),
                5 => values.z = 0.0,
                6 => values.z = values.y * (1.0 - 1e-6),
                _ => {}
            }
            let scale = 10f32.powi(case % 19 - 12);
            cases.push(rotation * Mat3::from_diagonal(values * scale) * rotation.transpose());
        }
        cases.push(Mat3::ZERO);
        cases.push(Mat3::from_diagonal(Vec3::new(3.0, 1.0, 2.0)));
        cases.push(Mat3::from_diagonal(Vec3::new(1e-7, 1.0, 1e-7)));
        cases
    }

    /// `vectors` are orthonormal and `vectors·diag(values)·vectorsᵀ` gives `a` back.
    fn assert_eigenbasis(a: Mat3, (values, vectors): (Vec3, Mat3), what: &str) {
        let size = a.to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let back = vectors * Mat3::from_diagonal(values) * vectors.transpose();
        let orthonormal = vectors.transpose() * vectors;
        for j in 0..3 {
            let err = back.col(j) - a.col(j);
            let unit = orthonormal.col(j) - Mat3::IDENTITY.col(j);
            assert!(
                err.abs().max_element() <= 2e-5 * size,
                "{what}: {a:?} came back as {back:?}"
            );
            assert!(unit.abs().max_element() < 1e-5, "{what}: {vectors:?}");
        }
    }

    #[test]
    fn the_closed_form_diagonalises_every_kind_of_spectrum_as_jacobi_does() {
        let mut rng = SplitMix64(7);
        for (case, a) in spectra(&mut rng).into_iter().enumerate() {
            let fast = symmetric_eigen(a);
            let slow = jacobi_eigen(a);
            assert_eigenbasis(a, fast, &format!("closed form, case {case}"));
            assert_eigenbasis(a, slow, &format!("Jacobi, case {case}"));
            let sorted = |v: Vec3| {
                let mut v = v.to_array();
                v.sort_by(f32::total_cmp);
                v
            };
            let size = a.to_cols_array().iter().fold(0.0f32, |m, v| m.max(v.abs()));
            for (f, s) in sorted(fast.0).into_iter().zip(sorted(slow.0)) {
                assert!(
                    (f - s).abs() <= 1e-5 * size,
                    "case {case}: {} against {}",
                    fast.0,
                    slow.0
                );
            }
        }
    }

    #[test]
    fn a_matrix_that_is_not_finite_has_no_eigenvalues() {
        let a = Mat3::from_diagonal(Vec3::new(1.0, f32::NAN, 2.0));
        assert!(symmetric_eigen(a).0.is_nan());
        let b = Mat3::from_diagonal(Vec3::new(1.0, f32::INFINITY, 2.0));
        assert!(symmetric_eigen(b).0.is_nan());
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
