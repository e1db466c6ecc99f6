//! Anisotropic kernels for particle fluids (Yu & Turk, "Reconstructing Surfaces of
//! Particle-Based Fluids Using Anisotropic Kernels", ACM TOG 2013): each particle's kernel is
//! stretched along its neighbours, flat along a flat surface and thin along a thin sheet, and its
//! centre is smoothed towards theirs.
//!
//! For particle i with neighbourhood radius rᵢ (twice its support radius unless given), the
//! neighbours j ≠ i within rᵢ (a duplicate of i at its place among them) weigh
//! wᵢⱼ = 1 − (|xⱼ − xᵢ|/rᵢ)³. Their weighted mean x̄ᵢ and weighted covariance Cᵢ give, by an
//! eigen-decomposition Cᵢ = R·diag(σ₁ ≥ σ₂ ≥ σ₃)·Rᵀ, the kernel's axes R. The paper's stretches
//! σ̃ = (σ₁, max(σ₂, σ₁/k_r), max(σ₃, σ₁/k_r)) are normalised to a product of one, s = σ̃/∛(σ̃₁σ̃₂σ̃₃),
//! so that a particle in the bulk (σ₁ = σ₂ = σ₃) keeps its isotropic support exactly, and every
//! kernel keeps its support's volume (the paper's k_s, without a unit to choose). The support's
//! semi-axes are R·sₖ for the ball's support radius R; the strength is not scaled. A particle with
//! fewer than N_ε neighbours stays isotropic. Its centre moves to (1 − λ)·xᵢ + λ·x̄ᵢ.
//!
//! The neighbours are found in columns along x of a uniform grid over y and z, the particles
//! sorted by column and x (`NeighbourGrid`), column by column in parallel. A BVH point query, the
//! first way, finds the supports that hold a particle rather than the particles within its own
//! radius (the same only where all radii are equal) and took twice as long on a million
//! particles. The tests compare the grid with a brute-force twin.

use super::{symmetric_eigen, Ball, Ellipsoid};
use crate::error::{Error, Result};
use crate::geometry::sqrt4;
use glam::{Mat3, Vec3, Vec4};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The most candidates the windows of one group of particles are read for (a particle of a
/// dense fluid at the default radius has about 700 in its windows; a group of four shares most
/// of them). Past it, in a crowded neighbourhood (a support that holds thousands of
/// particles), every k-th candidate is read and weighs k times: the mean, the covariance and the
/// density are estimated from the sample, and the pass costs at most this much per group rather
/// than growing with the square of the crowd.
pub const MAX_CANDIDATES_PER_GROUP: usize = 16_384;

/// How far a neighbour pass has come: read by a front end while the pass runs (a progress
/// bar's message), reset when it ends.
#[derive(Debug, Default)]
pub struct PassProgress {
    done: AtomicU64,
    total: AtomicU64,
}

impl PassProgress {
    /// The share of the running pass's particles done, or `None` when no pass runs.
    pub fn fraction(&self) -> Option<f32> {
        let total = self.total.load(Ordering::Relaxed);
        (total > 0).then(|| self.done.load(Ordering::Relaxed) as f32 / total as f32)
    }
}

/// What a neighbour pass reports to and obeys: the flag that stops it (the job's cancel flag:
/// Ctrl-C in Python) and where it counts the particles done.
#[derive(Clone, Copy, Debug)]
pub struct Watch<'a> {
    /// Set: the pass stops within a column and fails with [`Error::Cancelled`].
    pub cancel: &'a AtomicBool,
    /// Where the pass counts its progress.
    pub progress: &'a PassProgress,
}

impl Watch<'static> {
    /// A pass that nobody stops or watches.
    pub fn none() -> Watch<'static> {
        static NEVER: AtomicBool = AtomicBool::new(false);
        static UNSEEN: PassProgress = PassProgress {
            done: AtomicU64::new(0),
            total: AtomicU64::new(0),
        };
        Watch {
            cancel: &NEVER,
            progress: &UNSEEN,
        }
    }
}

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
        AnisotropyParams::DEFAULT
    }
}

impl AnisotropyParams {
    /// The defaults (the settings table's `aniso_*` values): twice the support, at most 4:1,
    /// 25 neighbours, smoothing 0.9.
    pub const DEFAULT: AnisotropyParams = AnisotropyParams {
        radius: None,
        max_ratio: 4.0,
        min_neighbours: 25,
        smoothing: 0.9,
    };

    /// Checks the numbers; the error names the field that is wrong (a job's settings were
    /// checked by the settings table before they got here).
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: String, reason: &str| {
            Err(Error::InvalidParameter {
                name: name.into(),
                value,
                reason: reason.into(),
            })
        };
        if let Some(r) = self.radius {
            // (Below the least radius the grid's columns round to no width.)
            if !(super::MIN_RADIUS..=super::MAX_MAGNITUDE).contains(&r) {
                return bad(
                    "radius",
                    r.to_string(),
                    &format!(
                        "must be between {:e} and {:e}",
                        super::MIN_RADIUS,
                        super::MAX_MAGNITUDE
                    ),
                );
            }
        }
        if !(self.max_ratio.is_finite() && self.max_ratio >= 1.0) {
            return bad(
                "max_ratio",
                self.max_ratio.to_string(),
                "must be a finite number ≥ 1",
            );
        }
        if !(0.0..=1.0).contains(&self.smoothing) {
            return bad(
                "smoothing",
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
    let product = clamped.x * clamped.y * clamped.z;
    let scales = if product.is_normal() {
        clamped / product.cbrt()
    } else {
        // The product of three variances over- or underflows f32 for supports beyond about
        // 1e6 or below 1e-7: in units of the largest, it lies between 1/k_r³ and 1.
        let relative = clamped / largest;
        relative / (relative.x * relative.y * relative.z).cbrt()
    };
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
    watch: Watch,
) -> Result<(Vec<Ball>, Vec<Ellipsoid>)> {
    params.validate()?;
    let radius_of = |b: &Ball| params.radius.unwrap_or(2.0 * b.support_radius);
    let radii: Vec<f32> = balls.iter().map(radius_of).collect();
    let neighbourhoods = neighbourhoods(balls, &radii, watch)?;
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

/// Each particle's kernel sum over the particles within its support, itself included:
/// Σⱼ K(|xᵢ − xⱼ|²/Rᵢ²) for `kernel` and the ball's support radius Rᵢ. It is the SPH density
/// ρᵢ/m up to the kernel's normalisation, from which splashsurf's level set weighs particle i
/// by its volume m/ρᵢ. Found on the same grid as the neighbourhoods, with a window of one
/// support (an eighth of the anisotropic pass's candidates at its default radius).
pub fn kernel_sums(
    balls: &[Ball],
    kernel: crate::kernel::Kernel,
    watch: Watch,
) -> Result<Vec<f32>> {
    if balls.is_empty() {
        return Ok(Vec::new());
    }
    let radii: Vec<f32> = balls.iter().map(|b| b.support_radius).collect();
    let most = radii.iter().fold(0.0f32, |most, &r| most.max(r));
    let centers: Vec<Vec3> = balls.iter().map(Ball::center).collect();
    NeighbourGrid::new(&centers, most).per_particle(
        &radii,
        || KernelSums {
            kernel,
            sum: Vec4::ZERO,
        },
        |sums, l| sums.sum.to_array()[l],
        watch,
    )
}

/// The kernel sums of LANES particles, one per lane.
struct KernelSums {
    kernel: crate::kernel::Kernel,
    sum: Vec4,
}

impl LaneSums for KernelSums {
    #[inline(always)]
    fn add(&mut self, [x, y, z]: [Vec4; 3], inv_r2: Vec4) {
        let q = (x * x + y * y + z * z) * inv_r2;
        let value = q.to_array().map(|q| self.kernel.value(q));
        self.sum += Vec4::from_array(value);
    }

    fn scale(&mut self, k: f32) {
        self.sum *= k;
    }
}

/// Every particle's neighbourhood within its radius, found on a [`NeighbourGrid`].
fn neighbourhoods(balls: &[Ball], radii: &[f32], watch: Watch) -> Result<Vec<Neighbourhood>> {
    if balls.is_empty() {
        return Ok(Vec::new());
    }
    let most = radii.iter().fold(0.0f32, |most, &r| most.max(r));
    let centers: Vec<Vec3> = balls.iter().map(Ball::center).collect();
    NeighbourGrid::new(&centers, most).neighbourhoods(radii, watch)
}

/// The particles in columns along x, a uniform grid over y and z of cells
/// 1/[`COLUMNS_PER_RADIUS`] of the largest neighbourhood radius wide, sorted by column and, within
/// a column, by x. A particle's neighbours then lie in the (2·C + 1)² columns around its own, in
/// one contiguous window of each: the x within the radius shortened by the columns' distance in
/// y and z, so that the windows hold about 2.1 times the particles within the radius (cells of
/// half the radius, the first way, held 3.8 times). A column's particles are taken in x order, so
/// every window only moves forward, and four consecutive ones are weighed against each candidate
/// of their windows at once, one particle per SIMD lane: the lanes' sums need no gathering of the
/// neighbours, and this took half the time of one particle against a chunk of candidates.
/// Columns are found by binary search in the sorted keys, so the
/// grid costs nothing where it is empty (a splash's spray far from its pool).
struct NeighbourGrid {
    /// The columns' width along y and z.
    width: f32,
    /// The largest neighbourhood radius.
    reach: f32,
    /// The y and z of the first column's corner.
    origin: [f32; 2],
    /// Columns along y (z is unbounded).
    rows: u64,
    /// Each sorted particle's column key, ascending.
    keys: Vec<u64>,
    /// The particles' indices in sorted order.
    order: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
}

/// Columns across one neighbourhood radius: thinner columns fit the sphere of neighbours more
/// closely, and cost a window each (3: 49 windows, 2.1 candidates per neighbour; 2 and 4 took
/// 1.02× and 1.06× as long on a million particles, 6 took 1.4×).
const COLUMNS_PER_RADIUS: i64 = 3;

/// One column's window of candidates for the particles of another column.
struct Window {
    /// One past the column's last sorted position.
    end: usize,
    /// The window's first and one-past-last sorted positions.
    first: usize,
    last: usize,
    /// How far along x from the particle the window reaches.
    half_width: f32,
}

/// Particles whose neighbourhoods one pass over their windows sums, one per lane.
const LANES: usize = 4;

impl NeighbourGrid {
    /// The grid of `centers` for neighbourhoods of radius at most `reach`.
    fn new(centers: &[Vec3], reach: f32) -> NeighbourGrid {
        let (lo, hi) = centers.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &c| (lo.min(c), hi.max(c)),
        );
        // A little wider than the radius's share, so that a neighbour lies at most C columns
        // away whatever the rounding of its column's coordinates; wider still (the windows then
        // hold more than they must, never less) where the keys of a scene spread far beyond its
        // radii would not fit in 64 bits.
        // (At least the least normal float, so that the doubling below ends.)
        let mut width = (reach * 1.001 / COLUMNS_PER_RADIUS as f32).max(f32::MIN_POSITIVE);
        while ((hi.y - lo.y) as f64 / width as f64 + 16.0)
            * ((hi.z - lo.z) as f64 / width as f64 + 16.0)
            > 1e18
        {
            width *= 2.0;
        }
        // Empty columns around the particles, one more than a window reaches, so that no
        // neighbour column leaves the grid or wraps into the next row.
        let margin = (COLUMNS_PER_RADIUS + 1) as f32;
        let origin = [lo.y - width * margin, lo.z - width * margin];
        let rows = ((hi.y - lo.y) / width) as u64 + 2 * margin as u64 + 1;
        let mut grid = NeighbourGrid {
            width,
            reach,
            origin,
            rows,
            keys: Vec::new(),
            order: Vec::new(),
            xs: Vec::new(),
            ys: Vec::new(),
            zs: Vec::new(),
        };
        let mut keyed: Vec<(u64, f32, u32)> = centers
            .par_iter()
            .enumerate()
            .map(|(i, &c)| (grid.key(grid.column_of(c)), c.x, i as u32))
            .collect();
        keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        grid.keys = keyed.iter().map(|k| k.0).collect();
        grid.order = keyed.iter().map(|k| k.2).collect();
        let column = |axis: usize| keyed.iter().map(|k| centers[k.2 as usize][axis]).collect();
        (grid.xs, grid.ys, grid.zs) = (column(0), column(1), column(2));
        grid
    }

    fn column_of(&self, p: Vec3) -> [u64; 2] {
        let at = |v: f32, origin: f32| ((v - origin) / self.width) as u64;
        [at(p.y, self.origin[0]), at(p.z, self.origin[1])]
    }

    fn key(&self, [y, z]: [u64; 2]) -> u64 {
        z * self.rows + y
    }

    /// The sorted positions of the particles in the column with this key.
    fn column(&self, key: u64) -> std::ops::Range<usize> {
        self.keys.partition_point(|&k| k < key)..self.keys.partition_point(|&k| k <= key)
    }

    /// Every particle's neighbourhood within its radius, in input order.
    fn neighbourhoods(&self, radii: &[f32], watch: Watch) -> Result<Vec<Neighbourhood>> {
        self.per_particle(radii, || GroupSums::ZERO, GroupSums::neighbourhood, watch)
    }

    /// `read` of each particle's lane of the sums over its neighbours within its radius, in
    /// input order: column by column, in parallel, with the windows of a column's neighbours
    /// found once for all its particles, and LANES particles summed at once (`zero()` starts
    /// their sums). `watch` counts the particles done and stops the pass when cancelled.
    fn per_particle<S: LaneSums, T: Send>(
        &self,
        radii: &[f32],
        zero: impl Fn() -> S + Sync,
        read: impl Fn(&S, usize) -> T + Sync,
        watch: Watch,
    ) -> Result<Vec<T>> {
        let mut columns: Vec<std::ops::Range<usize>> = Vec::new();
        let mut start = 0;
        while start < self.keys.len() {
            let end = start + self.keys[start..].partition_point(|&k| k == self.keys[start]);
            columns.push(start..end);
            start = end;
        }
        watch.progress.done.store(0, Ordering::Relaxed);
        watch
            .progress
            .total
            .store(radii.len() as u64, Ordering::Relaxed);
        let per_column: Vec<Vec<(u32, T)>> = columns
            .par_iter()
            .map(|members| {
                if watch.cancel.load(Ordering::Relaxed) {
                    return Vec::new();
                }
                let mut windows = self.windows_around(self.keys[members.start]);
                let mut found = Vec::with_capacity(members.len());
                for group in members.clone().step_by(LANES) {
                    let group = group..(group + LANES).min(members.end);
                    let sums = self.group_sums(&mut windows, group.clone(), radii, zero());
                    for (l, at) in group.enumerate() {
                        found.push((self.order[at], read(&sums, l)));
                    }
                }
                let done = members.len() as u64;
                watch.progress.done.fetch_add(done, Ordering::Relaxed);
                found
            })
            .collect();
        watch.progress.total.store(0, Ordering::Relaxed);
        crate::error::check_cancel(watch.cancel)?;
        let mut out: Vec<Option<T>> = (0..radii.len()).map(|_| None).collect();
        for (i, n) in per_column.into_iter().flatten() {
            out[i as usize] = Some(n);
        }
        Ok(out
            .into_iter()
            .map(|n| n.expect("every particle is in a column"))
            .collect())
    }

    /// The windows of the columns around the column with this key that can hold neighbours,
    /// at their columns' starts.
    fn windows_around(&self, key: u64) -> Vec<Window> {
        let (y, z) = ((key % self.rows) as i64, (key / self.rows) as i64);
        let reach = COLUMNS_PER_RADIUS;
        let mut windows = Vec::with_capacity((2 * reach as usize + 1).pow(2));
        for dz in -reach..=reach {
            for dy in -reach..=reach {
                // The least distance in y and z between points of the two columns (a hair less,
                // for the rounding of the columns' coordinates).
                let apart = |d: i64| (d.abs() - 1).max(0) as f32 * self.width * 0.999;
                let gap2 = apart(dy).powi(2) + apart(dz).powi(2);
                if gap2 >= self.reach * self.reach {
                    continue;
                }
                // (In the grid's margin for a finite centre: validation refuses others.)
                let range = self.column(self.key([(y + dy) as u64, (z + dz) as u64]));
                windows.push(Window {
                    end: range.end,
                    first: range.start,
                    last: range.start,
                    half_width: (self.reach * self.reach - gap2).sqrt() * 1.0001,
                });
            }
        }
        windows
    }

    /// The neighbour sums of the particles at the sorted positions `group` (at most LANES
    /// consecutive ones of one column, so in x order), one particle per lane: every candidate
    /// of the windows, moved forward to the group's x, is weighed against all of them at once
    /// (this loop vectorises). Lanes past the group repeat its last particle.
    ///
    /// Not inlined: inlined into its caller, which reads the sums lane by lane at a run-time
    /// index, all eleven accumulators stayed in memory, a load and a store each per candidate;
    /// on its own nine of them stay in registers, and the pass took 20.3 ms instead of 22.4
    /// (fluid-20k, min of 180 runs each, alternating).
    #[inline(never)]
    fn group_sums<S: LaneSums>(
        &self,
        windows: &mut [Window],
        group: std::ops::Range<usize>,
        radii: &[f32],
        mut sums: S,
    ) -> S {
        let lane_at = |l: usize| (group.start + l).min(group.end - 1);
        let lanes = |value: &dyn Fn(usize) -> f32| {
            Vec4::from_array(std::array::from_fn(|l| value(lane_at(l))))
        };
        let center = [&self.xs, &self.ys, &self.zs].map(|coords| lanes(&|at| coords[at]));
        // (1/r² as the brute-force twin takes it, so that a neighbour at the radius falls alike.)
        let inv_r2 = lanes(&|at| {
            let r = radii[self.order[at] as usize];
            1.0 / (r * r)
        });
        let (lowest, highest) = (self.xs[lane_at(0)], self.xs[lane_at(LANES - 1)]);
        let mut candidates = 0;
        for w in windows.iter_mut() {
            let (from, to) = (lowest - w.half_width, highest + w.half_width);
            while w.first < w.end && self.xs[w.first] < from {
                w.first += 1;
            }
            w.last = w.last.max(w.first);
            while w.last < w.end && self.xs[w.last] <= to {
                w.last += 1;
            }
            candidates += w.last - w.first;
        }
        // A crowd: every k-th candidate of the windows, one after the other, weighs k times.
        let stride = candidates.div_ceil(MAX_CANDIDATES_PER_GROUP).max(1);
        let mut read = 0;
        for w in windows.iter() {
            let skip = (stride - read % stride) % stride;
            read += w.last - w.first;
            let first = (w.first + skip).min(w.last);
            // Slices, so that the loop checks no index.
            let (xs, ys, zs) = (
                &self.xs[first..w.last],
                &self.ys[first..w.last],
                &self.zs[first..w.last],
            );
            let mut add = |(&x, &y), &z| {
                let offset = [
                    Vec4::splat(x) - center[0],
                    Vec4::splat(y) - center[1],
                    Vec4::splat(z) - center[2],
                ];
                sums.add(offset, inv_r2);
            };
            if stride == 1 {
                for (xy, z) in xs.iter().zip(ys).zip(zs) {
                    add(xy, z);
                }
            } else {
                for (xy, z) in xs.iter().zip(ys).zip(zs).step_by(stride) {
                    add(xy, z);
                }
            }
        }
        if stride > 1 {
            sums.scale(stride as f32);
        }
        sums
    }
}

/// What a pass sums over each particle's neighbours, LANES particles at once.
trait LaneSums: Send {
    /// One candidate at `offset` from each lane's particle, added where it lies within that
    /// particle's radius (its squared distance times `inv_r2` below one).
    fn add(&mut self, offset: [Vec4; 3], inv_r2: Vec4);

    /// Every sum times `k`: a sample of every k-th candidate stands for them all.
    fn scale(&mut self, k: f32);
}

/// The sums of LANES particles' neighbourhoods, one particle per lane: the weights, the
/// weighted offsets, and the weighted products of offsets (xx, yy, zz, xy, xz, yz), and the
/// neighbours counted, the particle itself among them (exactly, in f32, below 2²⁴).
struct GroupSums {
    weight: Vec4,
    first: [Vec4; 3],
    second: [Vec4; 6],
    neighbours: Vec4,
}

impl GroupSums {
    const ZERO: GroupSums = GroupSums {
        weight: Vec4::ZERO,
        first: [Vec4::ZERO; 3],
        second: [Vec4::ZERO; 6],
        neighbours: Vec4::ZERO,
    };

    /// Lane `l`'s neighbourhood.
    fn neighbourhood(&self, l: usize) -> Neighbourhood {
        let lane = |v: Vec4| v.to_array()[l];
        moments_to_neighbourhood(
            lane(self.weight),
            Vec3::new(
                lane(self.first[0]),
                lane(self.first[1]),
                lane(self.first[2]),
            ),
            self.second.map(lane),
            // (A crowd's sample may have missed the particle itself.)
            (lane(self.neighbours) as usize).saturating_sub(1),
        )
    }
}

impl LaneSums for GroupSums {
    #[inline(always)]
    fn add(&mut self, [x, y, z]: [Vec4; 3], inv_r2: Vec4) {
        let d2 = (x * x + y * y + z * z) * inv_r2;
        let within = d2.cmplt(Vec4::ONE);
        let w = Vec4::select(within, Vec4::ONE - d2 * sqrt4(d2), Vec4::ZERO);
        // The particle itself is counted too (its own column's window holds it), and taken off
        // in `neighbourhood`.
        self.neighbours += Vec4::select(within, Vec4::ONE, Vec4::ZERO);
        self.weight += w;
        let (wx, wy, wz) = (w * x, w * y, w * z);
        self.first[0] += wx;
        self.first[1] += wy;
        self.first[2] += wz;
        self.second[0] += wx * x;
        self.second[1] += wy * y;
        self.second[2] += wz * z;
        self.second[3] += wx * y;
        self.second[4] += wx * z;
        self.second[5] += wy * z;
    }

    fn scale(&mut self, k: f32) {
        self.weight *= k;
        self.first = self.first.map(|v| v * k);
        self.second = self.second.map(|v| v * k);
        self.neighbours *= k;
    }
}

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
        // Some particles twice at one place, as simulations write them: neighbours too.
        let mut balls = balls;
        let twins: Vec<Ball> = balls.iter().step_by(97).copied().collect();
        balls.extend(twins);
        let radii = balls.iter().map(|b| 2.0 * b.support_radius).collect();
        (balls, radii)
    }

    /// The kernels do not depend on the data's unit: a lattice slab at 1e-9 and at 1e9 times
    /// its size gets the kernels of the unit slab, scaled (the variances' product over- and
    /// underflowed f32 there).
    #[test]
    fn kernels_are_the_same_at_any_scale() {
        let slab = |scale: f32| -> Vec<Ball> {
            let mut balls = Vec::new();
            for i in 0..8 {
                for j in 0..2 {
                    for k in 0..8 {
                        let p = Vec3::new(i as f32, j as f32, k as f32) * 0.5 * scale;
                        balls.push(Ball::new(p, 1.0 * scale, 1.0));
                    }
                }
            }
            balls
        };
        let params = AnisotropyParams {
            min_neighbours: 5,
            ..AnisotropyParams::DEFAULT
        };
        let (unit_balls, unit_shapes) =
            anisotropic_kernels(&slab(1.0), &params, Watch::none()).unwrap();
        for scale in [1e-9f32, 1e9] {
            let (balls, shapes) =
                anisotropic_kernels(&slab(scale), &params, Watch::none()).unwrap();
            for (k, (ball, unit)) in balls.iter().zip(&unit_balls).enumerate() {
                let reach = ball.support_radius / scale;
                assert!(
                    (reach - unit.support_radius).abs() <= 1e-3 * unit.support_radius,
                    "scale {scale}, ball {k}: reach {reach} against {}",
                    unit.support_radius
                );
            }
            // The same stretch: an offset has the unit kernel's q at `scale` times the offset.
            for (k, (shape, unit)) in shapes.iter().zip(&unit_shapes).enumerate() {
                let p = Vec3::new(0.3, 0.2, -0.4);
                let (a, b) = (unit.q(p), shape.q(p * scale));
                assert!(
                    (a - b).abs() <= 1e-3 * a,
                    "scale {scale}, ball {k}: q {a} against {b}"
                );
            }
        }
    }

    /// The grid's kernel sums (SPH densities) equal the brute-force sums over every particle,
    /// itself included, with equal and with spread radii.
    #[test]
    fn kernel_sums_equal_the_brute_force_sums() {
        use crate::kernel::Kernel;
        for (seed, spread) in [(3, 1.0), (4, 3.0)] {
            let (balls, _) = cloud(seed, 1500, spread);
            for kernel in [Kernel::Cubic, Kernel::Wendland] {
                let sums = kernel_sums(&balls, kernel, Watch::none()).unwrap();
                for (i, ball) in balls.iter().enumerate() {
                    let r2 = ball.support_radius * ball.support_radius;
                    let expected: f32 = balls
                        .iter()
                        .map(|o| kernel.value((o.center() - ball.center()).length_squared() / r2))
                        .sum();
                    assert!(expected >= 1.0, "the particle itself is counted");
                    assert!(
                        (sums[i] - expected).abs() <= 1e-4 * expected,
                        "seed {seed}, {kernel:?}, particle {i}: {} against {expected}",
                        sums[i]
                    );
                }
            }
        }
        assert!(kernel_sums(&[], Kernel::Cubic, Watch::none())
            .unwrap()
            .is_empty());
    }

    /// The slow, obvious twin: every particle tested, in input order (a duplicate at the same
    /// place is a neighbour).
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
            neighbours += 1;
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
        // All but the particle itself, which lies at `center` among `balls`.
        moments_to_neighbourhood(weight, first, second, neighbours - 1)
    }

    /// A crowd: 20 000 particles in a box a tenth of their radius wide, each the neighbour of
    /// all (the pass read 20 000 candidates per particle, 4·10⁸ in all, and grew with the
    /// square of the count). The pass reads at most its bound per group, and the sample's
    /// neighbourhoods, kernel sums and counts agree with the brute-force ones.
    #[test]
    fn a_crowd_is_sampled_within_the_bound() {
        use crate::kernel::Kernel;
        let mut rng = SplitMix64(11);
        let balls: Vec<Ball> = (0..20_000)
            .map(|_| {
                let p = Vec3::new(
                    rng.range(0.0, 1e-3),
                    rng.range(0.0, 1e-3),
                    rng.range(0.0, 1e-3),
                );
                Ball::new(p, 5e-3, 1.0)
            })
            .collect();
        let radii: Vec<f32> = balls.iter().map(|b| 2.0 * b.support_radius).collect();
        let centers: Vec<Vec3> = balls.iter().map(Ball::center).collect();
        let grid = NeighbourGrid::new(&centers, radii[0]);

        /// Counts the candidates a group reads (each lane of a group counts the same).
        struct Reads(f32, bool);
        impl LaneSums for Reads {
            fn add(&mut self, _: [Vec4; 3], _: Vec4) {
                self.0 += 1.0;
            }
            fn scale(&mut self, _: f32) {
                self.1 = true;
            }
        }
        let reads = grid
            .per_particle(
                &radii,
                || Reads(0.0, false),
                |r, _| (r.0, r.1),
                Watch::none(),
            )
            .unwrap();
        assert!(reads
            .iter()
            .all(|&(n, sampled)| n as usize <= MAX_CANDIDATES_PER_GROUP && sampled));

        let fast = grid.neighbourhoods(&radii, Watch::none()).unwrap();
        let sums = kernel_sums(&balls, Kernel::Cubic, Watch::none()).unwrap();
        for i in (0..balls.len()).step_by(997) {
            let slow = brute_force_neighbourhood(&balls, centers[i], radii[i]);
            let n = &fast[i];
            let near = |a: f32, b: f32| (a - b).abs() <= 0.03 * b.abs().max(1e-30);
            assert!(
                near(n.neighbours as f32, slow.neighbours as f32),
                "particle {i}"
            );
            let scale =
                slow.covariance.col(0).x + slow.covariance.col(1).y + slow.covariance.col(2).z;
            assert!(
                (n.covariance - slow.covariance).abs_diff_eq(Mat3::ZERO, 0.05 * scale),
                "particle {i}: {:?} against {:?}",
                n.covariance,
                slow.covariance
            );
            assert!(
                (n.mean - slow.mean).length() <= 0.05 * scale.sqrt(),
                "particle {i}"
            );
            let brute: f32 = balls
                .iter()
                .map(|b| {
                    let q = (b.center() - centers[i]).length_squared() / (5e-3f32 * 5e-3);
                    Kernel::Cubic.value(q)
                })
                .sum();
            assert!(
                near(sums[i], brute),
                "particle {i}: {} against {brute}",
                sums[i]
            );
        }
    }

    /// A cancelled pass stops with `Cancelled`, and a finished one leaves no progress behind.
    #[test]
    fn a_pass_can_be_cancelled_and_reports_progress() {
        use crate::kernel::Kernel;
        let (balls, _) = cloud(5, 2000, 1.0);
        let cancel = AtomicBool::new(true);
        let progress = PassProgress::default();
        let watch = Watch {
            cancel: &cancel,
            progress: &progress,
        };
        let params = AnisotropyParams::DEFAULT;
        assert!(matches!(
            anisotropic_kernels(&balls, &params, watch),
            Err(Error::Cancelled)
        ));
        assert!(matches!(
            kernel_sums(&balls, Kernel::Cubic, watch),
            Err(Error::Cancelled)
        ));
        cancel.store(false, Ordering::Relaxed);
        assert!(anisotropic_kernels(&balls, &params, watch).is_ok());
        assert_eq!(progress.fraction(), None);
        assert_eq!(progress.done.load(Ordering::Relaxed), balls.len() as u64);
    }

    /// The grid's neighbourhoods equal the brute-force ones up to the rounding of sums taken in
    /// another order, with equal radii and with radii that differ (each particle's own radius
    /// decides its neighbours).
    #[test]
    fn the_grid_finds_every_neighbour_within_each_radius() {
        for (seed, spread) in [(1, 1.0), (2, 3.0), (3, 1.5)] {
            let (balls, radii) = cloud(seed, 3000, spread);
            let fast = neighbourhoods(&balls, &radii, Watch::none()).unwrap();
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

    /// A lattice whose spacing divides the radius: many neighbours lie exactly at a column's
    /// edge or at the radius, and the grid still finds the brute-force neighbours.
    #[test]
    fn the_grid_finds_lattice_neighbours_at_column_edges() {
        let spacing = 0.05;
        let balls: Vec<Ball> = (0..14 * 14 * 14)
            .map(|i| {
                let (x, y, z) = (i % 14, (i / 14) % 14, i / 196);
                Ball::new(
                    Vec3::new(x as f32, y as f32, z as f32) * spacing,
                    2.0 * spacing,
                    1.0,
                )
            })
            .collect();
        let radii: Vec<f32> = balls.iter().map(|b| 2.0 * b.support_radius).collect();
        let fast = neighbourhoods(&balls, &radii, Watch::none()).unwrap();
        for (i, (ball, n)) in balls.iter().zip(&fast).enumerate() {
            let slow = brute_force_neighbourhood(&balls, ball.center(), radii[i]);
            assert_eq!(n.neighbours, slow.neighbours, "particle {i}");
            assert!(
                (n.mean - slow.mean).length() <= 1e-4 * radii[i],
                "particle {i}"
            );
        }
        assert!(fast.iter().any(|n| n.neighbours > 200));
    }
}
