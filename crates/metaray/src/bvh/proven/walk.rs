//! The walk of a ray through a [`ProvenGrid`]'s cells: a DDA over bricks of [`BRICK`]³ cells,
//! crossing a brick whole where its cells are all marked or none is, and its cells one by one
//! where some are.

use super::ProvenGrid;
use crate::geometry::Ray;
use glam::Vec3;

impl ProvenGrid {
    /// The first run of marked cells along `ray` within `[from, to]` at least
    /// [`ProvenGrid::min_run`] long: where the ray enters it and where it leaves it (or `to`).
    pub fn next_run(&self, ray: &Ray, from: f32, to: f32) -> Option<(f32, f32)> {
        let mut run: Option<f32> = None;
        for (enter, leave, marked) in self.walk(ray, from, to)? {
            if marked {
                let start = *run.get_or_insert(enter);
                if leave >= to && to - start >= self.min_run {
                    return Some((start, to));
                }
            } else if let Some(start) = run.take() {
                if enter - start >= self.min_run {
                    return Some((start, enter));
                }
            }
        }
        None
    }

    /// Where `ray` first enters a marked cell within `[from, to]`: a ray that starts outside
    /// the surface and gets there has crossed it.
    pub fn first_marked(&self, ray: &Ray, from: f32, to: f32) -> Option<f32> {
        self.walk(ray, from, to)?
            .find(|&(_, _, marked)| marked)
            .map(|(enter, _, _)| enter)
    }

    /// The stretches of `ray` within `[from, to]` in marked and unmarked cells, in order
    /// (`None` where it misses the marked cells' box): a brick wholly marked or wholly not is
    /// one stretch; a mixed brick is walked cell by cell.
    pub(super) fn walk(&self, ray: &Ray, from: f32, to: f32) -> Option<CellWalk<'_>> {
        if self.is_empty() {
            return None;
        }
        let (t0, t1) = self.marked.ray_interval(ray, from, to)?;
        let brick = self.cell * BRICK as f32;
        let brick_dims = self.dims.map(|n| n.div_ceil(BRICK));
        Some(CellWalk {
            grid: self,
            ray: *ray,
            bricks: Dda::new(self.origin, brick, brick_dims, ray, t0, t1),
            cells: None,
        })
    }

    /// The state of brick (x, y, z): none, all or some of its cells marked.
    #[inline]
    fn brick(&self, [x, y, z]: [usize; 3]) -> Brick {
        let [nx, ny, _] = self.dims.map(|n| n.div_ceil(BRICK));
        self.bricks[(z * ny + y) * nx + x]
    }

    /// Sums the marked cells up by brick.
    pub(super) fn summarise_bricks(&mut self) {
        let [nx, ny, nz] = self.dims;
        let [bx, by, bz] = self.dims.map(|n| n.div_ceil(BRICK));
        let mut marked = vec![0u32; bx * by * bz];
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    if self.is_marked([x, y, z]) {
                        marked[((z / BRICK) * by + y / BRICK) * bx + x / BRICK] += 1;
                    }
                }
            }
        }
        let side = |i: usize, n: usize| (BRICK.min(n - i * BRICK)) as u32;
        self.bricks = vec![Brick::None; bx * by * bz];
        for z in 0..bz {
            for y in 0..by {
                for x in 0..bx {
                    let at = (z * by + y) * bx + x;
                    let cells = side(x, nx) * side(y, ny) * side(z, nz);
                    self.bricks[at] = match marked[at] {
                        0 => Brick::None,
                        m if m == cells => Brick::All,
                        _ => Brick::Some,
                    };
                }
            }
        }
    }
}

/// Cells along a side of the bricks a walk crosses whole where they are uniform.
const BRICK: usize = 4;

/// How many of a brick's cells are marked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Brick {
    None,
    All,
    Some,
}

/// A 3-D DDA over a grid of boxes along a ray (Amanatides and Woo): each box crossed, with
/// where the ray enters and leaves it; one step a plane.
#[derive(Clone, Debug)]
struct Dda {
    dims: [usize; 3],
    index: [usize; 3],
    step: [i8; 3],
    /// Where the ray meets the next plane along each axis.
    next: [f32; 3],
    /// The distance between two planes along each axis.
    delta: [f32; 3],
    /// Where the ray entered the current box.
    t: f32,
    end: f32,
    done: bool,
}

impl Dda {
    /// The walk over boxes of side `side` from `origin`, `dims` of them, along `ray` over
    /// `[t0, t1]` (which lies in the grid).
    fn new(origin: Vec3, side: f32, dims: [usize; 3], ray: &Ray, t0: f32, t1: f32) -> Dda {
        let local = (ray.at(t0) - origin) / side;
        let mut dda = Dda {
            dims,
            index: [0; 3],
            step: [0; 3],
            next: [f32::INFINITY; 3],
            delta: [f32::INFINITY; 3],
            t: t0,
            end: t1,
            done: false,
        };
        for axis in 0..3 {
            let i = (local[axis].floor().max(0.0) as usize).min(dims[axis] - 1);
            dda.index[axis] = i;
            let d = ray.direction[axis];
            if d != 0.0 {
                let plane = if d > 0.0 { i + 1 } else { i } as f32;
                dda.next[axis] = (origin[axis] + plane * side - ray.origin[axis]) / d;
                dda.delta[axis] = side / d.abs();
                dda.step[axis] = if d > 0.0 { 1 } else { -1 };
            }
        }
        dda
    }

    /// The next box: its index, where the ray enters it and where it leaves it.
    #[inline]
    fn step(&mut self) -> Option<([usize; 3], f32, f32)> {
        if self.done {
            return None;
        }
        let at = self.index;
        let next = self.next;
        let axis = if next[0] <= next[1] && next[0] <= next[2] {
            0
        } else if next[1] <= next[2] {
            1
        } else {
            2
        };
        let enter = self.t;
        let leave = next[axis].max(enter).min(self.end);
        let i = self.index[axis];
        let inside = match self.step[axis] {
            1 => i + 1 < self.dims[axis],
            -1 => i > 0,
            _ => false,
        };
        if leave >= self.end || !inside {
            self.done = true;
            return Some((at, enter, self.end));
        }
        self.index[axis] = if self.step[axis] > 0 { i + 1 } else { i - 1 };
        self.next[axis] += self.delta[axis];
        self.t = leave;
        Some((at, enter, leave))
    }
}

/// The stretches of a ray in marked and unmarked cells ([`ProvenGrid::walk`]).
pub(super) struct CellWalk<'a> {
    grid: &'a ProvenGrid,
    ray: Ray,
    bricks: Dda,
    /// The cells of the mixed brick at hand.
    cells: Option<Dda>,
}

impl Iterator for CellWalk<'_> {
    type Item = (f32, f32, bool);

    #[inline]
    fn next(&mut self) -> Option<(f32, f32, bool)> {
        loop {
            if let Some(cells) = &mut self.cells {
                if let Some((index, enter, leave)) = cells.step() {
                    return Some((enter, leave, self.grid.is_marked(index)));
                }
                self.cells = None;
            }
            let (brick, enter, leave) = self.bricks.step()?;
            match self.grid.brick(brick) {
                Brick::None => return Some((enter, leave, false)),
                Brick::All => return Some((enter, leave, true)),
                Brick::Some => {
                    let grid = self.grid;
                    self.cells = Some(Dda::new(
                        grid.origin,
                        grid.cell,
                        grid.dims,
                        &self.ray,
                        enter,
                        leave,
                    ));
                }
            }
        }
    }
}
