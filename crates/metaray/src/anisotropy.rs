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
use glam::{DMat3, DVec3, Mat3, Vec3};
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
    mean: DVec3,
    covariance: DMat3,
    neighbours: usize,
}

/// The neighbourhood of `balls[i]` within `radius`, found on `tree` (whose supports have the
/// neighbourhood radii).
fn neighbourhood(tree: &Bvh, center: Vec3, radius: f32) -> Neighbourhood {
    let (mut weight, mut first, mut second, mut neighbours) = (0.0, DVec3::ZERO, DMat3::ZERO, 0);
    tree.for_each_ball_at(center, |j| {
        let offset = (tree.balls[j as usize].center() - center).as_dvec3();
        let d = offset.length() / radius as f64;
        if d >= 1.0 {
            return;
        }
        if d > 0.0 {
            neighbours += 1;
        }
        let w = 1.0 - d * d * d;
        weight += w;
        first += offset * w;
        second += DMat3::from_cols(offset * offset.x, offset * offset.y, offset * offset.z) * w;
    });
    let mean = first / weight;
    let covariance =
        second * (1.0 / weight) - DMat3::from_cols(mean * mean.x, mean * mean.y, mean * mean.z);
    Neighbourhood {
        mean,
        covariance,
        neighbours,
    }
}

/// The kernel of a particle with this neighbourhood: its support radius `radius` stretched.
fn stretched(n: &Neighbourhood, radius: f32, params: &AnisotropyParams) -> Ellipsoid {
    if n.neighbours < params.min_neighbours {
        return Ellipsoid::from_axes(radius, Vec3::ONE, Mat3::IDENTITY);
    }
    let (values, vectors) = symmetric_eigen(n.covariance.as_mat3());
    let largest = values.max_element();
    if largest.is_nan() || largest <= 0.0 {
        return Ellipsoid::from_axes(radius, Vec3::ONE, Mat3::IDENTITY);
    }
    let clamped = values.max(Vec3::splat(largest / params.max_ratio));
    let scales = clamped / (clamped.x * clamped.y * clamped.z).cbrt();
    Ellipsoid::from_axes(radius, scales, vectors)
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
            let shape = stretched(&n, ball.support_radius, params);
            let smoothed = center.as_dvec3() + n.mean * params.smoothing as f64;
            let ball = Ball {
                center: smoothed.as_vec3().to_array(),
                support_radius: shape.largest_semi_axis(),
                ..*ball
            };
            (ball, shape)
        })
        .unzip();
    Ok((balls, shapes))
}
