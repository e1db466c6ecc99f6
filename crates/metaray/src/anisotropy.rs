//! Anisotropic kernels for particle fluids (Yu & Turk, "Reconstructing Surfaces of
//! Particle-Based Fluids Using Anisotropic Kernels", ACM TOG 2013): each particle's kernel is
//! stretched along its neighbours, flat along a flat surface and thin along a thin sheet, and its
//! centre is smoothed towards theirs.
//!
//! For particle i with neighbourhood radius rᵢ (twice its support radius unless given), the
//! neighbours j within rᵢ weigh
//! wᵢⱼ = 1 − (|xⱼ − xᵢ|/rᵢ)³. Their weighted mean x̄ᵢ and weighted covariance Cᵢ give, by an
//! eigen-decomposition Cᵢ = R·diag(σ₁ ≥ σ₂ ≥ σ₃)·Rᵀ, the kernel's axes R. The paper's stretches
//! σ̃ = (σ₁, max(σ₂, σ₁/k_r), max(σ₃, σ₁/k_r)) are normalised to a product of one, s = σ̃/∛(σ̃₁σ̃₂σ̃₃),
//! so that a particle in the bulk (σ₁ = σ₂ = σ₃) keeps its isotropic support exactly, and every
//! kernel keeps its support's volume (the paper's k_s, without a unit to choose). The support's
//! semi-axes are R·sₖ for the ball's support radius R; the strength is not scaled. A particle with
//! fewer than N_ε neighbours stays isotropic. Its centre moves to (1 − λ)·xᵢ + λ·x̄ᵢ.
//!
//! The neighbours are found on a BVH of the isotropic supports of radius rᵢ (one leaf visit per
//! particle finds every support that holds its centre), in parallel.

use crate::bvh::{BuildParams, Bvh};
use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::model::{symmetric_eigen, Ball, Ellipsoid};
use glam::{Mat3, Vec3};
use rayon::prelude::*;

/// How the kernels are stretched; the defaults are Yu & Turk's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnisotropyParams {
    /// The neighbourhood radius rᵢ; `None`: twice each ball's support radius (Yu & Turk's
    /// rᵢ = 2hᵢ: within one support a particle of a fluid's top layer has about 17 neighbours
    /// at rest, fewer than N_ε, and would stay round).
    pub radius: Option<f32>,
    /// k_r: the most one axis may be longer than another.
    pub max_ratio: f32,
    /// N_ε: a particle with fewer neighbours stays isotropic.
    pub min_neighbours: usize,
    /// λ: how far a centre moves towards its neighbours' weighted mean (0 to 1).
    pub smoothing: f32,
}

impl Default for AnisotropyParams {
    fn default() -> Self {
        AnisotropyParams {
            radius: None,
            max_ratio: 4.0,
            min_neighbours: 25,
            smoothing: 0.9,
        }
    }
}

impl AnisotropyParams {
    /// Checks the numbers; the error names the one that is wrong.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: String, reason: &str| {
            Err(Error::InvalidParameter {
                name: name.into(),
                value,
                reason: reason.into(),
            })
        };
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return bad("aniso_radius", r.to_string(), "must be a finite number > 0");
            }
        }
        if !(self.max_ratio.is_finite() && self.max_ratio >= 1.0) {
            return bad(
                "aniso_max_ratio",
                self.max_ratio.to_string(),
                "must be a finite number ≥ 1",
            );
        }
        if !(0.0..=1.0).contains(&self.smoothing) {
            return bad(
                "aniso_smoothing",
                self.smoothing.to_string(),
                "must be between 0 and 1",
            );
        }
        Ok(())
    }
}

/// One particle's neighbourhood: the weighted mean offset and covariance, and the neighbour count.
struct Neighbourhood {
    mean: Vec3,
    covariance: Mat3,
    neighbours: usize,
}

/// The neighbourhood of the particle at `center` within `radius`, found on `tree` (whose
/// supports have the neighbourhood radii). Sums in f32 over offsets from the particle (at most
/// `radius` long, so no cancellation), the covariance's six distinct entries.
fn neighbourhood(tree: &Bvh, center: Vec3, radius: f32) -> Neighbourhood {
    let inv_r2 = 1.0 / (radius * radius);
    let (mut weight, mut first, mut neighbours) = (0.0f32, Vec3::ZERO, 0);
    // xx, yy, zz, xy, xz, yz
    let mut second = [0.0f32; 6];
    tree.for_each_ball_at(center, |j| {
        let offset = tree.balls[j as usize].center() - center;
        let d2 = offset.length_squared() * inv_r2;
        if d2 >= 1.0 {
            return;
        }
        if d2 > 0.0 {
            neighbours += 1;
        }
        let w = 1.0 - d2 * d2.sqrt();
        weight += w;
        first += offset * w;
        let wo = offset * w;
        second[0] += wo.x * offset.x;
        second[1] += wo.y * offset.y;
        second[2] += wo.z * offset.z;
        second[3] += wo.x * offset.y;
        second[4] += wo.x * offset.z;
        second[5] += wo.y * offset.z;
    });
    let mean = first / weight;
    let [xx, yy, zz, xy, xz, yz] = second.map(|v| v / weight);
    let covariance = Mat3::from_cols(
        Vec3::new(xx, xy, xz),
        Vec3::new(xy, yy, yz),
        Vec3::new(xz, yz, zz),
    ) - Mat3::from_cols(mean * mean.x, mean * mean.y, mean * mean.z);
    Neighbourhood {
        mean,
        covariance,
        neighbours,
    }
}

/// The kernel of a particle with this neighbourhood, its support radius `radius` stretched, and
/// its largest semi-axis.
fn stretched(n: &Neighbourhood, radius: f32, params: &AnisotropyParams) -> (Ellipsoid, f32) {
    let round = (
        Ellipsoid::from_axes(radius, Vec3::ONE, Mat3::IDENTITY),
        radius,
    );
    if n.neighbours < params.min_neighbours {
        return round;
    }
    let (values, vectors) = symmetric_eigen(n.covariance);
    let largest = values.max_element();
    if largest.is_nan() || largest <= 0.0 {
        return round;
    }
    let clamped = values.max(Vec3::splat(largest / params.max_ratio));
    let scales = clamped / (clamped.x * clamped.y * clamped.z).cbrt();
    (
        Ellipsoid::from_axes(radius, scales, vectors),
        radius * scales.max_element(),
    )
}

/// Yu & Turk's kernels for `balls` (see the module's text): the balls with smoothed centres and
/// support radii that bound their ellipsoids, and the ellipsoids.
pub fn anisotropic_kernels(
    balls: &[Ball],
    params: &AnisotropyParams,
) -> Result<(Vec<Ball>, Vec<Ellipsoid>)> {
    params.validate()?;
    let radius_of = |b: &Ball| params.radius.unwrap_or(2.0 * b.support_radius);
    let supports: Vec<Ball> = balls
        .iter()
        .map(|b| Ball {
            support_radius: radius_of(b),
            ..*b
        })
        .collect();
    let tree = crate::bvh::build(supports, Kernel::Povray, 0.5, &BuildParams::fast())?;
    let (balls, shapes) = balls
        .par_iter()
        .map(|ball| {
            let center = ball.center();
            let n = neighbourhood(&tree, center, radius_of(ball));
            let (shape, reach) = stretched(&n, ball.support_radius, params);
            let smoothed = center + n.mean * params.smoothing;
            let ball = Ball {
                center: smoothed.to_array(),
                support_radius: reach,
                ..*ball
            };
            (ball, shape)
        })
        .unzip();
    Ok((balls, shapes))
}
