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
//! The neighbours are found on a uniform grid of cells half the largest radius wide, the
//! particles sorted by cell ([`NeighbourGrid`]), cell by cell in parallel. A BVH point query, the
//! first way, finds the supports that hold a particle rather than the particles within its own
//! radius (the same only where all radii are equal) and took twice as long on a million
//! particles. The tests compare the grid with a brute-force twin.

use crate::error::{Error, Result};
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

/// The weighted mean and covariance from the sums of the weights, of the weighted offsets and of
/// their products (xx, yy, zz, xy, xz, yz).
fn moments_to_neighbourhood(
    weight: f32,
    first: Vec3,
    second: [f32; 6],
    neighbours: usize,
) -> Neighbourhood {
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
    let radii: Vec<f32> = balls.iter().map(radius_of).collect();
    let neighbourhoods = neighbourhoods(balls, &radii);
    let (balls, shapes) = balls
        .par_iter()
        .zip(&neighbourhoods)
        .map(|(ball, n)| {
            let (shape, reach) = stretched(n, ball.support_radius, params);
            let smoothed = ball.center() + n.mean * params.smoothing;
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

/// Every particle's neighbourhood within its radius, found on a [`NeighbourGrid`].
fn neighbourhoods(balls: &[Ball], radii: &[f32]) -> Vec<Neighbourhood> {
    if balls.is_empty() {
        return Vec::new();
    }
    let most = radii.iter().fold(0.0f32, |most, &r| most.max(r));
    let centers: Vec<Vec3> = balls.iter().map(Ball::center).collect();
    // A little wider than the largest radius: a neighbour then lies at most CELLS_PER_RADIUS
    // cells away whatever the rounding of its cell's coordinates.
    let cell = most * 1.001 / CELLS_PER_RADIUS as f32;
    NeighbourGrid::new(&centers, cell).neighbourhoods(radii)
}

/// The particles sorted by the cell of a uniform grid, cells 1/[`CELLS_PER_RADIUS`] of the
/// largest neighbourhood radius wide, x fastest: a particle's neighbours then lie in 25 runs of
/// five consecutive cells, each contiguous in the sorted arrays, which are read as coordinate
/// columns (the distance loop vectorises). Cells are found by binary search in the sorted keys, so the grid costs nothing
/// where it is empty (a splash's spray far from its pool).
struct NeighbourGrid {
    cell: f32,
    origin: Vec3,
    /// Cells along x and y (z is unbounded).
    dims: [u64; 2],
    /// Each sorted particle's cell key, ascending.
    keys: Vec<u64>,
    /// The particles' indices in sorted order.
    order: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
}

/// Cells across one neighbourhood radius: finer cells hold fewer particles outside the radius.
const CELLS_PER_RADIUS: usize = 2;

impl NeighbourGrid {
    /// The grid of `centers` with cells at least `cell` wide.
    fn new(centers: &[Vec3], cell: f32) -> NeighbourGrid {
        let (lo, hi) = centers.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &c| (lo.min(c), hi.max(c)),
        );
        // Wider cells (runs then hold more than they must, never less) where the keys of a
        // scene spread far beyond its radii would not fit in 64 bits.
        let mut cell = cell;
        while ((hi - lo) / cell + 8.0)
            .to_array()
            .iter()
            .map(|&n| n as f64)
            .product::<f64>()
            > 1e18
        {
            cell *= 2.0;
        }
        // Empty cells around the particles, one more than a run reaches (the rounding of a
        // cell's coordinates may lose one), so that no run leaves the grid or wraps into the
        // next row.
        let margin = CELLS_PER_RADIUS as u64 + 1;
        let origin = lo - Vec3::splat(cell * margin as f32);
        let cells_along = |extent: f32| ((extent / cell) as u64).saturating_add(2 * margin + 1);
        let dims = [cells_along(hi.x - lo.x), cells_along(hi.y - lo.y)];
        let mut grid = NeighbourGrid {
            cell,
            origin,
            dims,
            keys: Vec::new(),
            order: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            zs: Vec::new(),
        };
        let mut keyed: Vec<(u64, u32)> = centers
            .par_iter()
            .enumerate()
            .map(|(i, &c)| (grid.key(grid.cell_of(c)), i as u32))
            .collect();
        keyed.par_sort_unstable();
        grid.keys = keyed.iter().map(|&(k, _)| k).collect();
        grid.order = keyed.iter().map(|&(_, i)| i).collect();
        let column = |axis: usize| {
            keyed
                .iter()
                .map(|&(_, i)| centers[i as usize][axis])
                .collect()
        };
        (grid.xs, grid.ys, grid.zs) = (column(0), column(1), column(2));
        grid
    }

    fn cell_of(&self, p: Vec3) -> [u64; 3] {
        let c = (p - self.origin) / self.cell;
        [c.x as u64, c.y as u64, c.z as u64]
    }

    fn key(&self, [x, y, z]: [u64; 3]) -> u64 {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// The sorted positions of the particles whose cells' keys lie in `first..=last`.
    fn run(&self, first: u64, last: u64) -> std::ops::Range<usize> {
        self.keys.partition_point(|&k| k < first)..self.keys.partition_point(|&k| k <= last)
    }

    /// Every particle's neighbourhood within its radius (at most CELLS_PER_RADIUS cells), in
    /// input order: cell by cell, in parallel, with the runs of a cell found once for all its
    /// particles.
    fn neighbourhoods(&self, radii: &[f32]) -> Vec<Neighbourhood> {
        let mut cells: Vec<std::ops::Range<usize>> = Vec::new();
        let mut start = 0;
        while start < self.keys.len() {
            let end = start + self.keys[start..].partition_point(|&k| k == self.keys[start]);
            cells.push(start..end);
            start = end;
        }
        let per_cell: Vec<Vec<(u32, Neighbourhood)>> = cells
            .par_iter()
            .map(|members| {
                let [x, y, z] = self.cell_of(Vec3::new(
                    self.xs[members.start],
                    self.ys[members.start],
                    self.zs[members.start],
                ));
                let reach = CELLS_PER_RADIUS as u64;
                let mut runs = Vec::with_capacity((2 * CELLS_PER_RADIUS + 1).pow(2));
                // (Saturating only for a non-finite centre, which validation refuses first.)
                for cz in z.saturating_sub(reach)..=z + reach {
                    for cy in y.saturating_sub(reach)..=y + reach {
                        let row = |x| self.key([x, cy, cz]);
                        runs.push(self.run(row(x.saturating_sub(reach)), row(x + reach)));
                    }
                }
                members
                    .clone()
                    .map(|at| {
                        let i = self.order[at];
                        let center = Vec3::new(self.xs[at], self.ys[at], self.zs[at]);
                        (i, self.neighbourhood(&runs, center, radii[i as usize]))
                    })
                    .collect()
            })
            .collect();
        let mut out: Vec<Option<Neighbourhood>> = (0..radii.len()).map(|_| None).collect();
        for (i, n) in per_cell.into_iter().flatten() {
            out[i as usize] = Some(n);
        }
        out.into_iter()
            .map(|n| n.expect("every particle is in a cell"))
            .collect()
    }

    /// The neighbourhood of the particle at `center` from the particles in `runs`.
    fn neighbourhood(
        &self,
        runs: &[std::ops::Range<usize>],
        center: Vec3,
        radius: f32,
    ) -> Neighbourhood {
        let inv_r2 = 1.0 / (radius * radius);
        let (mut weight, mut first, mut neighbours) = (0.0f32, Vec3::ZERO, 0);
        let mut second = [0.0f32; 6];
        for run in runs {
            let (xs, ys, zs) = (
                &self.xs[run.clone()],
                &self.ys[run.clone()],
                &self.zs[run.clone()],
            );
            // Chunks of CHUNK candidates: their distances side by side (this loop vectorises),
            // then the sums over those within the radius (about a sixth), one by one.
            for start in (0..xs.len()).step_by(CHUNK) {
                let len = CHUNK.min(xs.len() - start);
                let mut offsets = [[0.0f32; CHUNK]; 3];
                let mut d2 = [f32::INFINITY; CHUNK];
                let mut fill = |n: usize| {
                    for (axis, coords) in [xs, ys, zs].into_iter().enumerate() {
                        let lanes = offsets[axis][..n].iter_mut();
                        for (o, &c) in lanes.zip(&coords[start..start + n]) {
                            *o = c - center[axis];
                        }
                    }
                    for (l, d) in d2[..n].iter_mut().enumerate() {
                        let [ox, oy, oz] = [offsets[0][l], offsets[1][l], offsets[2][l]];
                        *d = (ox * ox + oy * oy + oz * oz) * inv_r2;
                    }
                };
                // A whole chunk through a constant length, so that the loops above unroll.
                if len == CHUNK {
                    fill(CHUNK)
                } else {
                    fill(len)
                }
                let mut within = 0u32;
                for (l, &d) in d2.iter().enumerate() {
                    within |= ((d < 1.0) as u32) << l;
                }
                while within != 0 {
                    let l = within.trailing_zeros() as usize;
                    within &= within - 1;
                    let offset = Vec3::new(offsets[0][l], offsets[1][l], offsets[2][l]);
                    let d2 = d2[l];
                    neighbours += (d2 > 0.0) as usize;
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
                }
            }
        }
        moments_to_neighbourhood(weight, first, second, neighbours)
    }
}

/// Candidates whose distances the neighbour loop takes side by side.
const CHUNK: usize = 16;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    /// Seeded clouds: a dense block with a few far particles (a splash's spray), the radii equal
    /// or spread by up to `spread`.
    fn cloud(seed: u64, count: usize, spread: f32) -> (Vec<Ball>, Vec<f32>) {
        let mut rng = SplitMix64(seed);
        let balls: Vec<Ball> = (0..count)
            .map(|i| {
                let p = if i % 50 == 0 {
                    Vec3::new(
                        rng.range(-40.0, 40.0),
                        rng.range(0.0, 9.0),
                        rng.range(-3.0, 3.0),
                    )
                } else {
                    Vec3::new(
                        rng.range(0.0, 1.5),
                        rng.range(0.0, 1.0),
                        rng.range(0.0, 1.5),
                    )
                };
                Ball::new(p, 0.1 * rng.range(1.0, spread), 1.0)
            })
            .collect();
        let radii = balls.iter().map(|b| 2.0 * b.support_radius).collect();
        (balls, radii)
    }

    /// The slow, obvious twin: every other particle tested, in input order.
    fn brute_force_neighbourhood(balls: &[Ball], center: Vec3, radius: f32) -> Neighbourhood {
        let inv_r2 = 1.0 / (radius * radius);
        let (mut weight, mut first, mut neighbours) = (0.0f32, Vec3::ZERO, 0);
        let mut second = [0.0f32; 6];
        for other in balls {
            let offset = other.center() - center;
            let d2 = offset.length_squared() * inv_r2;
            if d2 >= 1.0 {
                continue;
            }
            neighbours += (d2 > 0.0) as usize;
            let w = 1.0 - d2 * d2.sqrt();
            weight += w;
            first += offset * w;
            let products = [
                offset.x * offset.x,
                offset.y * offset.y,
                offset.z * offset.z,
                offset.x * offset.y,
                offset.x * offset.z,
                offset.y * offset.z,
            ];
            for (sum, product) in second.iter_mut().zip(products) {
                *sum += w * product;
            }
        }
        moments_to_neighbourhood(weight, first, second, neighbours)
    }

    /// The grid's neighbourhoods equal the brute-force ones up to the rounding of sums taken in
    /// another order, with equal radii and with radii that differ (each particle's own radius
    /// decides its neighbours).
    #[test]
    fn the_grid_finds_every_neighbour_within_each_radius() {
        for (seed, spread) in [(1, 1.0), (2, 3.0), (3, 1.5)] {
            let (balls, radii) = cloud(seed, 3000, spread);
            let fast = neighbourhoods(&balls, &radii);
            let mut crowded = 0;
            for (i, (ball, n)) in balls.iter().zip(&fast).enumerate() {
                let slow = brute_force_neighbourhood(&balls, ball.center(), radii[i]);
                assert_eq!(n.neighbours, slow.neighbours, "seed {seed}, particle {i}");
                crowded += (n.neighbours > 25) as usize;
                let scale = radii[i];
                assert!(
                    (n.mean - slow.mean).length() <= 1e-4 * scale,
                    "seed {seed}, particle {i}: mean {} against {}",
                    n.mean,
                    slow.mean
                );
                assert!(
                    (n.covariance - slow.covariance).abs_diff_eq(Mat3::ZERO, 1e-4 * scale * scale),
                    "seed {seed}, particle {i}: {:?} against {:?}",
                    n.covariance,
                    slow.covariance
                );
            }
            assert!(
                crowded > 1500,
                "seed {seed}: only {crowded} particles crowded"
            );
        }
    }
}
