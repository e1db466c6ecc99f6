//! Space proven inside the surface: a per-frame grid whose marked cells hold a field that stays
//! above the threshold everywhere in them, so that a ray inside the blobs crosses them without
//! sweeping their balls ([`crate::trace::closest_hit`]). The grid only ever skips work: every
//! crossing is still found by the exact sweep, in the stretches between runs of marked cells.
//!
//! The bound over a cell of side `h` is trilinear interpolation's. The field `f` at the cell's
//! eight corners (exact sums over the balls whose supports hold them) and a bound `H` on the
//! norm of f's Hessian over the cell give, everywhere in the cell,
//!
//! ```text
//! f ≥ min over the corners of f − (3/8)·h²·H
//! ```
//!
//! because the trilinear interpolant of the corners never falls below their least value, and
//! differs from `f` by at most `Σₖ h²/8·max |∂ₖ²f|` (it is three 1-D linear interpolations, each
//! a convex combination, and each 1-D error is at most h²/8 times the second derivative along
//! its axis). `H` sums, over the balls whose supports reach the cell, `|s|·‖M‖²·C(x)`: the
//! ball's strength, its map's largest stretch (1/R² for a sphere) and the kernel's largest
//! curvature ([`Kernel::curvature`]) anywhere beyond the cell's nearest point `x`.
//!
//! Support-only bounds (each ball at its farthest corner) prove nothing in SPH data's bulk at any
//! useful cell size (docs/performance.md, the sixteenth session): they ignore that the bulk's
//! field is smooth, its balls' slopes cancelling. This bound keeps that: with cells of an eighth
//! of a support its loss is about a fifth of the bulk's field, under the margin between the bulk
//! and SPH's threshold (a volume-weighted bulk sums to its rest density, the threshold is 0.6 of
//! it).

use super::Bvh;
use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::{Ball, Ellipsoid};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

mod walk;
use walk::Brick;

/// Cells across a typical support radius. Finer cells bound tighter (the loss falls with h²) but
/// cost more to build and to walk; an eighth proves SPH bulks (a sixth barely).
pub const CELLS_PER_SUPPORT: f32 = 8.0;

/// Most cells of a grid (2 MiB of bits, 16 bytes a cell while it is built); a frame whose cells
/// of [`CELLS_PER_SUPPORT`] would be more (sparse scenes, a wide spray) gets none: coarser cells
/// would prove nothing.
pub const MAX_CELLS: usize = 1 << 24;

/// Fewer balls than this get no grid: their rays are cheap already.
pub const MIN_BALLS: usize = 64;

/// Camera samples a frame must take per ball for its grid to pay: the build costs about
/// 25 µs a ball on this project's 2-core machine (the dam break's 24 k anisotropic balls:
/// 0.6 s), about the time of a few inside rays (docs/performance.md, the twenty-first session).
pub const SAMPLES_PER_BALL: u64 = 4;

/// The margin a cell's bound must clear above the threshold, relative to it: far above the
/// rounding of the f32 sums the sweep compares with the threshold (a few ulps a ball).
pub const ROUNDING_MARGIN: f32 = 1e-3;

/// Cell layers built together, a task each: a ball's support spans few of them.
const SLAB_LAYERS: usize = 4;

/// A run of marked cells shorter than this many support radii is not skipped: the sweep after a
/// run starts afresh and first gathers every ball around its start, about what it would have
/// read crossing a support's length of bulk.
pub const MIN_RUN_SUPPORTS: f32 = 1.0;

/// Tabulation of each kernel's curvature envelope, `max over x' ≥ x of C(x')`, in steps of x².
const ENVELOPE_STEPS: usize = 256;

/// The grid of cells proven inside (see the module's text).
#[derive(Clone, Debug, Default)]
pub struct ProvenGrid {
    /// The lower corner of cell (0, 0, 0).
    origin: Vec3,
    /// The cells' side.
    cell: f32,
    /// Cells along x, y and z.
    dims: [usize; 3],
    /// One bit a cell, x fastest, then y, then z.
    bits: Vec<u64>,
    /// How many cells are marked.
    pub proven_cells: usize,
    /// The box of the marked cells: rays walk only there.
    marked: Aabb,
    /// Each brick of [`BRICK`]³ cells: none, all or some marked.
    bricks: Vec<Brick>,
    /// Runs shorter than this are swept ([`MIN_RUN_SUPPORTS`]).
    pub min_run: f32,
    /// The build's wall time.
    pub build_ms: f64,
}

/// What one ball gives the grid's build.
struct BallBound {
    /// Its centre, from the grid's origin.
    center: Vec3,
    /// Half the extents of its support's box.
    half: Vec3,
    /// Its support's largest semi-axis (the nearest-point distances are in units of it).
    reach: f32,
    strength: f32,
    /// |s|·‖M‖²_F, the sum over the world axes of |s|·|M·eₖ|²: the second derivatives of the
    /// ball's field along the three axes, summed, per unit of the kernel's curvature (3|s|/R²
    /// for a sphere; an ellipsoid squashed along one axis adds little along the others).
    stretch: f32,
    /// The map of an ellipsoidal ball, or 1/R² for a sphere's.
    shape: Result<Ellipsoid, f32>,
}

impl BallBound {
    fn new(ball: &Ball, shape: Option<&Ellipsoid>, origin: Vec3) -> BallBound {
        let (half, frobenius, shape) = match shape {
            Some(shape) => {
                let frobenius = shape.to_unit.iter().flatten().map(|v| v * v).sum();
                (shape.half_extents(), frobenius, Ok(*shape))
            }
            None => {
                let inv_r2 = 1.0 / (ball.support_radius * ball.support_radius);
                (Vec3::splat(ball.support_radius), 3.0 * inv_r2, Err(inv_r2))
            }
        };
        BallBound {
            center: ball.center() - origin,
            half,
            reach: ball.support_radius,
            strength: ball.strength,
            stretch: ball.strength.abs() * frobenius,
            shape,
        }
    }

    /// Along the row of points `offset + x·(h, 0, 0)`, the squared distance in units of the
    /// support is the quadratic `q(x) = c + x·(2b + x·a)`: its coefficients `(a, b, c)`.
    #[inline]
    fn row(&self, offset: Vec3, h: f32) -> (f32, f32, f32) {
        let (step, at) = match &self.shape {
            Ok(shape) => (shape.local(Vec3::X * h), shape.local(offset)),
            Err(inv_r2) => {
                let inv_r = inv_r2.sqrt();
                (Vec3::X * (h * inv_r), offset * inv_r)
            }
        };
        (step.length_squared(), step.dot(at), at.length_squared())
    }
}

/// The layers `k0 .. k0 + layers` of a grid of `nx × ny` cells of side `h`, built together.
struct Slab {
    k0: usize,
    layers: usize,
    nx: usize,
    ny: usize,
    h: f32,
}

impl Slab {
    /// The field at the slab's cell corners (planes `k0 ..= k0 + layers`), x fastest. Each
    /// row of corners is cut to the support exactly: along a row q is a quadratic.
    fn corner_field(&self, members: &[u32], balls: &[BallBound], kernel: Kernel) -> Vec<f32> {
        let (vx, vy, h) = (self.nx + 1, self.ny + 1, self.h);
        let mut corners = vec![0f32; vx * vy * (self.layers + 1)];
        for &i in members {
            let b = &balls[i as usize];
            let Some([(ia, ib), (ja, jb), (ka, kb)]) = self.span(b, true) else {
                continue;
            };
            for k in ka..=kb {
                let dz = k as f32 * h - b.center.z;
                for j in ja..=jb {
                    let dy = j as f32 * h - b.center.y;
                    let (qa, qb, qc) = b.row(Vec3::new(-b.center.x, dy, dz), h);
                    let reach = qb * qb - qa * (qc - 1.0);
                    if reach <= 0.0 {
                        continue;
                    }
                    let root = reach.sqrt();
                    let a = ((-qb - root) / qa).ceil().max(ia as f32);
                    let z = ((-qb + root) / qa).floor().min(ib as f32);
                    if z < a {
                        continue;
                    }
                    let row = ((k - self.k0) * vy + j) * vx;
                    let (first, last) = (a as usize, z as usize);
                    for x in first..=last {
                        let t = x as f32;
                        let q = qc + t * (2.0 * qb + t * qa);
                        if q < 1.0 {
                            corners[row + x] += b.strength * kernel.value(q);
                        }
                    }
                }
            }
        }
        corners
    }

    /// For each of the slab's cells, the least field at its corners where it exceeds `limit`.
    fn cells_above(&self, corners: &[f32], limit: f32) -> Vec<Option<f32>> {
        let (nx, ny) = (self.nx, self.ny);
        let (vx, vy) = (nx + 1, ny + 1);
        let mut cells = vec![None; nx * ny * self.layers];
        for k in 0..self.layers {
            for j in 0..ny {
                for x in 0..nx {
                    let at = |d: usize| {
                        corners[((k + (d >> 2)) * vy + j + ((d >> 1) & 1)) * vx + x + (d & 1)]
                    };
                    let least = (0..8).map(at).fold(f32::INFINITY, f32::min);
                    if least > limit {
                        cells[(k * ny + j) * nx + x] = Some(least);
                    }
                }
            }
        }
        cells
    }

    /// For each candidate cell, a bound on the sum over the axes of the field's second
    /// derivatives along them, anywhere in the cell (0 for the others): each ball's curvature
    /// beyond its nearest point of the cell. (Bounding over blocks of 2³ cells at once, an
    /// eighth of the work, halved the cells proven in anisotropic frames.)
    fn curvature(
        &self,
        members: &[u32],
        balls: &[BallBound],
        envelope: &Envelope,
        candidates: &[Option<f32>],
    ) -> Vec<f32> {
        let (nx, ny, h) = (self.nx, self.ny, self.h);
        let mut curvature = vec![0f32; nx * ny * self.layers];
        for &i in members {
            let b = &balls[i as usize];
            let Some([(ia, ib), (ja, jb), (ka, kb)]) = self.span(b, false) else {
                continue;
            };
            let inv_reach2 = 1.0 / (b.reach * b.reach);
            for k in ka..=kb {
                let low_z = k as f32 * h;
                let dz = b.center.z - b.center.z.clamp(low_z, low_z + h);
                for j in ja..=jb {
                    let low_y = j as f32 * h;
                    let dy = b.center.y - b.center.y.clamp(low_y, low_y + h);
                    let across = b.reach * b.reach - dy * dy - dz * dz;
                    if across <= 0.0 {
                        continue;
                    }
                    // The row's cells within reach of the centre.
                    let half = across.sqrt();
                    let a = ((b.center.x - half) / h).floor().max(ia as f32) as usize;
                    let z = ((b.center.x + half) / h).floor().min(ib as f32) as usize;
                    let row = ((k - self.k0) * ny + j) * nx;
                    for x in a..=z {
                        if candidates[row + x].is_none() {
                            continue;
                        }
                        let low_x = x as f32 * h;
                        let dx = b.center.x - b.center.x.clamp(low_x, low_x + h);
                        let q = (dx * dx + dy * dy + dz * dz) * inv_reach2;
                        if q < 1.0 {
                            curvature[row + x] += b.stretch * envelope.at(q);
                        }
                    }
                }
            }
        }
        curvature
    }

    /// The ball's support box in the slab, as inclusive index ranges along x, y and z: of
    /// corners (`corners`) or of cells.
    fn span(&self, b: &BallBound, corners: bool) -> Option<[(usize, usize); 3]> {
        let lo = (b.center - b.half) / self.h;
        let hi = (b.center + b.half) / self.h;
        let planes = usize::from(corners);
        let ends = [
            (0, self.nx - 1 + planes),
            (0, self.ny - 1 + planes),
            (self.k0, self.k0 + self.layers - 1 + planes),
        ];
        let mut span = [(0, 0); 3];
        for axis in 0..3 {
            let (first, last) = ends[axis];
            let a = if corners {
                lo[axis].ceil()
            } else {
                lo[axis].floor()
            };
            let a = a.max(first as f32);
            let z = hi[axis].floor().min(last as f32);
            if z < a {
                return None;
            }
            span[axis] = (a as usize, z as usize);
        }
        Some(span)
    }
}

impl ProvenGrid {
    /// The grid of `bvh`'s balls (an empty one where the frame is too sparse, too wide or too
    /// small for one: see [`MAX_CELLS`], [`MIN_BALLS`]).
    pub fn build(bvh: &Bvh) -> ProvenGrid {
        let start = Instant::now();
        let mut grid = ProvenGrid::layout(bvh).unwrap_or_default();
        if !grid.dims.contains(&0) {
            grid.mark(bvh);
        }
        grid.build_ms = start.elapsed().as_secs_f64() * 1e3;
        grid
    }

    /// Whether no cell is marked (no ray gains from walking it).
    pub fn is_empty(&self) -> bool {
        self.proven_cells == 0
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.bits.as_slice())
    }

    /// The cells' side and count, before any is marked; `None` where no grid pays.
    fn layout(bvh: &Bvh) -> Option<ProvenGrid> {
        if bvh.balls.len() < MIN_BALLS || bvh.bounds.is_empty() {
            return None;
        }
        // A support's typical size: the radius of a sphere of its volume (an ellipsoid's
        // semi-axes' geometric mean).
        let mut radii: Vec<f32> = match bvh.shapes.is_empty() {
            true => bvh.balls.iter().map(|b| b.support_radius).collect(),
            false => bvh
                .shapes
                .iter()
                .map(|s| s.matrix().determinant().abs().powf(-1.0 / 3.0))
                .collect(),
        };
        let middle = radii.len() / 2;
        let typical = *radii.select_nth_unstable_by(middle, f32::total_cmp).1;
        let cell = typical / CELLS_PER_SUPPORT;
        let extent = bvh.bounds.extent();
        let counts = (extent / cell).ceil();
        if !(cell > 0.0 && counts.is_finite()) {
            return None;
        }
        let dims = counts.max(Vec3::ONE).to_array().map(|n| n as usize);
        let total = dims.iter().try_fold(1usize, |a, &n| a.checked_mul(n))?;
        if total > MAX_CELLS {
            return None;
        }
        Some(ProvenGrid {
            origin: bvh.bounds.lower(),
            cell,
            dims,
            bits: vec![0; total.div_ceil(64)],
            proven_cells: 0,
            marked: Aabb::default(),
            bricks: Vec::new(),
            min_run: typical * MIN_RUN_SUPPORTS,
            build_ms: 0.0,
        })
    }

    /// Marks the cells whose bound clears the threshold, a slab of layers a task: first the
    /// field at the slab's corners, then the curvature over the cells whose corners all clear
    /// it (the others cannot be proven), then the bound.
    fn mark(&mut self, bvh: &Bvh) {
        let kernel = bvh.kernel;
        let envelope = curvature_envelope(kernel);
        let balls: Vec<BallBound> = bvh
            .balls
            .par_iter()
            .enumerate()
            .map(|(i, ball)| BallBound::new(ball, bvh.shapes.get(i), self.origin))
            .collect();
        let [nx, ny, nz] = self.dims;
        let h = self.cell;
        let slabs = nz.div_ceil(SLAB_LAYERS);
        // Each slab's balls: those whose support box reaches its layers or its corner planes.
        let mut by_slab: Vec<Vec<u32>> = vec![Vec::new(); slabs];
        for (i, b) in balls.iter().enumerate() {
            let lo = ((b.center.z - b.half.z) / h).floor().max(0.0) as usize;
            let hi = (((b.center.z + b.half.z) / h).floor().max(0.0) as usize).min(nz);
            let (first, last) = (lo / SLAB_LAYERS, (hi / SLAB_LAYERS).min(slabs - 1));
            for slab in by_slab.iter_mut().take(last + 1).skip(first.min(last)) {
                slab.push(i as u32);
            }
        }
        let limit = bvh.threshold + bvh.threshold.abs() * ROUNDING_MARGIN;
        let marked: Vec<Vec<bool>> = by_slab
            .par_iter()
            .enumerate()
            .map(|(slab, members)| {
                let k0 = slab * SLAB_LAYERS;
                let slab = Slab {
                    k0,
                    layers: SLAB_LAYERS.min(nz - k0),
                    nx,
                    ny,
                    h,
                };
                let corners = slab.corner_field(members, &balls, kernel);
                let mut candidates = slab.cells_above(&corners, limit);
                let curvature = slab.curvature(members, &balls, &envelope, &candidates);
                // Trilinear interpolation's loss: Σ over the axes of h²/8 times the second
                // derivative along each, which `curvature` bounds summed over the axes.
                let loss_per_curvature = 0.125 * h * h;
                for (cell, candidate) in candidates.iter_mut().enumerate() {
                    if let Some(least) = *candidate {
                        *candidate =
                            (least - loss_per_curvature * curvature[cell] > limit).then_some(least);
                    }
                }
                candidates.into_iter().map(|c| c.is_some()).collect()
            })
            .collect();
        let mut cell = 0usize;
        let (mut lowest, mut highest) = ([usize::MAX; 3], [0usize; 3]);
        for slab in marked {
            for m in slab {
                if m {
                    self.bits[cell / 64] |= 1 << (cell % 64);
                    self.proven_cells += 1;
                    let index = [cell % nx, (cell / nx) % ny, cell / (nx * ny)];
                    for axis in 0..3 {
                        lowest[axis] = lowest[axis].min(index[axis]);
                        highest[axis] = highest[axis].max(index[axis] + 1);
                    }
                }
                cell += 1;
            }
        }
        if self.proven_cells > 0 {
            let corner = |index: [usize; 3]| {
                self.origin + Vec3::from_array(index.map(|i| i as f32)) * self.cell
            };
            self.marked = Aabb::new(corner(lowest), corner(highest));
            self.summarise_bricks();
        }
    }

    /// Whether cell (x, y, z) is marked.
    #[inline]
    fn is_marked(&self, [x, y, z]: [usize; 3]) -> bool {
        let [nx, ny, _] = self.dims;
        let cell = (z * ny + y) * nx + x;
        self.bits[cell / 64] >> (cell % 64) & 1 == 1
    }

    /// Whether `p` lies in a marked cell (for tests and statistics).
    pub fn proves_inside(&self, p: Vec3) -> bool {
        let local = (p - self.origin) / self.cell;
        if self.dims.contains(&0) || local.min_element() < 0.0 {
            return false;
        }
        let index = local.floor().to_array().map(|v| v as usize);
        index.iter().zip(self.dims).all(|(&i, n)| i < n) && self.is_marked(index)
    }
}

/// A kernel's curvature envelope `E(x) = max over x' ≥ x of C(x')`, looked up by `q = x²` in
/// steps of 1/[`ENVELOPE_STEPS`] (no square root in the build's inner loop): step j holds the
/// envelope at its lower end, x = √(j/N), so it bounds every x in it.
struct Envelope([f32; ENVELOPE_STEPS + 1]);

impl Envelope {
    #[inline]
    fn at(&self, q: f32) -> f32 {
        self.0[((q * ENVELOPE_STEPS as f32) as usize).min(ENVELOPE_STEPS)]
    }
}

/// The envelope of `kernel`'s curvature from 16 384 samples in x, padded by 0.05: the
/// curvatures' slopes stay under 120 on [0, 1], so between samples they rise by under 0.01.
fn curvature_envelope(kernel: Kernel) -> Envelope {
    const FINE: usize = 1 << 14;
    // The most at or beyond each sample.
    let mut beyond = vec![0f64; FINE + 1];
    let mut most = 0f64;
    for i in (0..=FINE).rev() {
        most = most.max(kernel.curvature(i as f64 / FINE as f64));
        beyond[i] = most;
    }
    let mut table = [0f32; ENVELOPE_STEPS + 1];
    for (j, entry) in table.iter_mut().enumerate() {
        // The last sample at or below the step's lower end.
        let x = (j as f64 / ENVELOPE_STEPS as f64).sqrt();
        let sample = ((x * FINE as f64).floor() as usize).min(FINE);
        *entry = (beyond[sample] + 0.05) as f32;
    }
    Envelope(table)
}

#[cfg(test)]
mod tests;
