//! Top-down binned-SAH build (Wald 2007) over the balls' support boxes. One recursion over a
//! split strategy: [`find_split`] does the binning maths, [`build_serial`] / [`build_subtree`]
//! the recursion, parallel above a cutoff. Each leaf owns a contiguous run of the partitioned
//! balls, and the balls are stored in that order, so a leaf's balls are one slice.

use super::stats::BuildStats;
use super::{BallRef, BuildParams, Bvh, BvhNode, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::error::{Error, Result};
use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::{validate_balls, validate_shapes, validate_threshold, Ball, Ellipsoid};
use glam::Vec3A;
use rayon::prelude::*;
use std::time::Instant;

/// Most SAH bins per axis (the bin arrays live on the stack).
pub const MAX_BINS: usize = 64;

/// Bytes a build needs per ball at its peak: the ball (32), its build reference (32), its leaf
/// reference (4), its share of the nodes (two per leaf of a few balls, 32 each) and of the CPU
/// tracer's wide nodes (one of 128 bytes per three leaves).
pub const BUILD_BYTES_PER_BALL: u64 = 32 + 32 + 4 + 24 + 8;

/// A serially built subtree with local indices, spliced in once by [`flatten`].
#[derive(Default)]
struct Chunk {
    nodes: Vec<BvhNode>,
    refs: Vec<u32>,
}

/// The top of the tree, built in parallel, above serially built chunks.
enum Partial {
    Interior {
        bounds: Aabb,
        left: Box<Partial>,
        right: Box<Partial>,
    },
    Chunk(Chunk),
}

fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// Builds the BVH of spherical `balls` for one frame.
pub fn build(
    balls: Vec<Ball>,
    kernel: Kernel,
    threshold: f32,
    params: &BuildParams,
) -> Result<Bvh> {
    build_shaped(balls, Vec::new(), kernel, threshold, params)
}

/// Builds the BVH of `balls` with their ellipsoid maps `shapes` (empty: spheres). The SAH
/// binning runs on the spheres around the supports (`support_radius`), then the boxes are
/// refitted to the ellipsoids' exact boxes, leaves up.
pub fn build_shaped(
    balls: Vec<Ball>,
    shapes: Vec<Ellipsoid>,
    kernel: Kernel,
    threshold: f32,
    params: &BuildParams,
) -> Result<Bvh> {
    let start = Instant::now();
    validate_threshold(threshold)?;
    validate_balls(&balls)?;
    validate_shapes(&balls, &shapes)?;
    if params.max_leaf_size == 0 || params.max_leaf_size > MAX_LEAF_SIZE {
        return Err(Error::InvalidParameter {
            name: "max_leaf_size".into(),
            value: params.max_leaf_size.to_string(),
            reason: format!("must be between 1 and {MAX_LEAF_SIZE}"),
        });
    }
    if !(2..=MAX_BINS).contains(&params.bins) {
        return Err(Error::InvalidParameter {
            name: "bins".into(),
            value: params.bins.to_string(),
            reason: format!("must be between 2 and {MAX_BINS}"),
        });
    }
    params.check_budget(balls.len())?;
    let mut items: Vec<BallRef> = balls
        .par_iter()
        .enumerate()
        .map(|(i, b)| BallRef::new(b, i as u32))
        .collect();
    let bounds = items
        .par_iter()
        .map(BallRef::bounds)
        .reduce(|| Aabb::EMPTY, |a, b| a.union(&b));
    let prepare_ms = ms_since(start);

    let mut nodes = Vec::new();
    let mut input_index = Vec::new();
    let (mut build_ms, mut flatten_ms) = (0.0, 0.0);
    if !items.is_empty() {
        let recursion_start = Instant::now();
        let top = build_subtree(params, &mut items, bounds, 0);
        build_ms = ms_since(recursion_start);
        let flatten_start = Instant::now();
        nodes.reserve_exact(node_count(&top));
        input_index.reserve_exact(items.len());
        flatten(top, &mut nodes, &mut input_index);
        flatten_ms = ms_since(flatten_start);
    }
    // In leaf order: a leaf's balls are contiguous, and a ray reads them without an indirection.
    let balls: Vec<Ball> = input_index.par_iter().map(|&i| balls[i as usize]).collect();
    let mut bounds = bounds;
    let shapes: Vec<Ellipsoid> = if shapes.is_empty() {
        shapes
    } else {
        let refit_start = Instant::now();
        let shapes: Vec<Ellipsoid> = input_index
            .par_iter()
            .map(|&i| shapes[i as usize])
            .collect();
        bounds = refit_to_ellipsoids(&mut nodes, &balls, &shapes);
        flatten_ms += ms_since(refit_start);
        shapes
    };
    let stats = BuildStats::measure(&nodes, balls.len(), [prepare_ms, build_ms, flatten_ms]);
    let mut bvh = Bvh {
        nodes,
        input_index,
        balls,
        shapes,
        kernel,
        threshold,
        bounds,
        stats,
        wide: Default::default(),
        proven: Default::default(),
        motion: None,
    };
    // The CPU tracer's wide tree is part of the build's time and memory.
    let collapse_start = Instant::now();
    bvh.wide.get(&bvh.nodes);
    if !bvh.shapes.is_empty() {
        bvh.ellipsoid_lanes();
    }
    bvh.stats.collapse_ms = ms_since(collapse_start);
    bvh.stats.bytes += bvh.wide.bytes();
    Ok(bvh)
}

/// Shrinks every box to the union of its ellipsoids' exact boxes (leaves, then their parents:
/// a child comes after its parent in the depth-first order); returns the root's box.
fn refit_to_ellipsoids(nodes: &mut [BvhNode], balls: &[Ball], shapes: &[Ellipsoid]) -> Aabb {
    for index in (0..nodes.len()).rev() {
        let node = nodes[index];
        let bounds = if node.is_leaf() {
            let first = node.first as usize;
            (first..first + node.ball_count()).fold(Aabb::EMPTY, |acc, k| {
                let half = shapes[k].half_extents();
                let center = balls[k].center();
                acc.union(&Aabb::new(center - half, center + half))
            })
        } else {
            nodes[index + 1]
                .bounds()
                .union(&nodes[node.first as usize].bounds())
        };
        nodes[index].bounds_min = bounds.min.to_array();
        nodes[index].bounds_max = bounds.max.to_array();
    }
    nodes.first().map_or(Aabb::EMPTY, BvhNode::bounds)
}

/// The recursion above the parallel cutoff: splits, then builds both halves with `rayon::join`.
fn build_subtree(
    params: &BuildParams,
    items: &mut [BallRef],
    bounds: Aabb,
    depth: usize,
) -> Partial {
    if items.len() <= params.parallel_cutoff || items.len() <= params.max_leaf_size {
        let mut chunk = Chunk::default();
        build_serial(params, items, bounds, depth, &mut chunk);
        return Partial::Chunk(chunk);
    }
    let (split, left_bounds, right_bounds) = split_items(params, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let (left, right) = rayon::join(
        || build_subtree(params, left_items, left_bounds, depth + 1),
        || build_subtree(params, right_items, right_bounds, depth + 1),
    );
    Partial::Interior {
        bounds,
        left: Box::new(left),
        right: Box::new(right),
    }
}

/// The serial recursion: appends the subtree depth-first to `out` with chunk-local indices.
fn build_serial(
    params: &BuildParams,
    items: &mut [BallRef],
    bounds: Aabb,
    depth: usize,
    out: &mut Chunk,
) {
    if items.len() <= params.max_leaf_size {
        let first = out.refs.len() as u32;
        out.refs.extend(items.iter().map(|b| b.index));
        out.nodes.push(BvhNode::leaf(bounds, first, items.len()));
        return;
    }
    let (split, left_bounds, right_bounds) = split_items(params, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let index = out.nodes.len();
    out.nodes.push(BvhNode::interior(bounds, 0));
    build_serial(params, left_items, left_bounds, depth + 1, out);
    out.nodes[index].first = out.nodes.len() as u32;
    build_serial(params, right_items, right_bounds, depth + 1, out);
}

/// Partitions `items` in place; returns the size of the left part (never 0 or all) and the
/// bounds of both parts.
fn split_items(params: &BuildParams, items: &mut [BallRef], depth: usize) -> (usize, Aabb, Aabb) {
    // Guarantee the depth bound: once a SAH split could no longer finish within MAX_DEPTH, split
    // at the median, which halves the count every level.
    let levels_needed = (items.len() as f64).log2().ceil() as usize + 1;
    if depth + levels_needed < MAX_DEPTH {
        if let Some(split) = find_split(params.bins, params.all_axes, items) {
            // Partition by the very bin computation that produced the costs, so that the bins'
            // boxes are exactly the children's boxes.
            let left = partition(items, |b| split.bin_of(b) < split.bin);
            if left > 0 && left < items.len() {
                return (left, split.left_bounds, split.right_bounds);
            }
        }
    }
    let mid = median_split(items);
    (mid, bounds_of(&items[..mid]), bounds_of(&items[mid..]))
}

fn bounds_of(items: &[BallRef]) -> Aabb {
    items
        .iter()
        .fold(Aabb::EMPTY, |acc, b| acc.union(&b.bounds()))
}

/// In-place partition; returns the number of items for which `goes_left` holds.
fn partition(items: &mut [BallRef], goes_left: impl Fn(&BallRef) -> bool) -> usize {
    let mut left = 0;
    for i in 0..items.len() {
        if goes_left(&items[i]) {
            items.swap(i, left);
            left += 1;
        }
    }
    left
}

/// Splits at the median centroid along the widest centroid axis (also handles coincident centers).
fn median_split(items: &mut [BallRef]) -> usize {
    let axis = centroid_bounds(items).extent().max_position();
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| a.center[axis].total_cmp(&b.center[axis]));
    mid
}

fn centroid_bounds(items: &[BallRef]) -> Aabb {
    let mut bounds = Aabb::EMPTY;
    for b in items {
        bounds.grow(b.center);
    }
    bounds
}

/// The cheapest binned split: items whose bin on `axis` is below `bin` go left.
struct Split {
    axis: usize,
    bin: u32,
    origin: f32,
    scale: f32,
    bins: u32,
    left_bounds: Aabb,
    right_bounds: Aabb,
}

impl Split {
    #[inline]
    fn bin_of(&self, b: &BallRef) -> u32 {
        (((b.center[self.axis] - self.origin) * self.scale) as u32).min(self.bins - 1)
    }
}

/// Binned SAH over the centroids: along all three axes, or (the fast preset) only along the widest
/// centroid extent. `None` when every centroid coincides.
fn find_split(bins: usize, all_axes: bool, items: &[BallRef]) -> Option<Split> {
    thread_local! {
        // Per-thread bin storage: most splits are of small nodes, where initialising fixed
        // arrays of MAX_BINS boxes would cost more than the binning itself.
        static SCRATCH: std::cell::RefCell<BinScratch> = std::cell::RefCell::new(BinScratch::default());
    }
    SCRATCH.with(|scratch| find_split_with(&mut scratch.borrow_mut(), bins, all_axes, items))
}

/// Working memory of [`find_split`].
#[derive(Default)]
struct BinScratch {
    bounds: Vec<Aabb>,
    counts: Vec<u32>,
    right_box: Vec<Aabb>,
    right_cost: Vec<f32>,
}

fn find_split_with(
    scratch: &mut BinScratch,
    bins: usize,
    all_axes: bool,
    items: &[BallRef],
) -> Option<Split> {
    let centroids = centroid_bounds(items);
    let extent = Vec3A::from(centroids.extent());
    let origin = centroids.min;
    let widest = extent.max_position();
    let axes = if all_axes { 0..3 } else { widest..widest + 1 };
    let scale = Vec3A::select(
        extent.cmpgt(Vec3A::ZERO),
        Vec3A::splat(bins as f32) / extent,
        Vec3A::ZERO,
    );
    let mut best: Option<(f32, Split)> = None;
    for axis in axes {
        if extent[axis] <= 0.0 {
            continue;
        }
        let (o, sc, last) = (origin[axis], scale[axis], bins as u32 - 1);
        let bin_of = |item: &BallRef| (((item.center[axis] - o) * sc) as u32).min(last) as usize;
        let BinScratch {
            bounds,
            counts,
            right_box,
            right_cost,
        } = scratch;
        bounds.clear();
        bounds.resize(bins, Aabb::EMPTY);
        counts.clear();
        counts.resize(bins, 0);
        right_box.resize(bins, Aabb::EMPTY);
        right_cost.resize(bins, 0.0);
        for item in items {
            // Same arithmetic as `Split::bin_of`, so the partition matches the counts exactly.
            let k = bin_of(item);
            bounds[k] = bounds[k].union(&item.bounds());
            counts[k] += 1;
        }
        // Sweep from the right, storing the cost and box of everything right of each plane.
        let mut acc = Aabb::EMPTY;
        let mut count = 0u32;
        for b in (1..bins).rev() {
            acc = acc.union(&bounds[b]);
            count += counts[b];
            right_cost[b] = acc.surface_area() * count as f32;
            right_box[b] = acc;
        }
        let mut acc = Aabb::EMPTY;
        let mut count = 0u32;
        for b in 0..bins - 1 {
            acc = acc.union(&bounds[b]);
            count += counts[b];
            if count == 0 || count as usize == items.len() {
                continue;
            }
            let cost = acc.surface_area() * count as f32 + right_cost[b + 1];
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                let split = Split {
                    axis,
                    bin: b as u32 + 1,
                    origin: o,
                    scale: sc,
                    bins: bins as u32,
                    left_bounds: acc,
                    right_bounds: right_box[b + 1],
                };
                best = Some((cost, split));
            }
        }
    }
    best.map(|(_, split)| split)
}

/// Nodes of a partial tree.
fn node_count(partial: &Partial) -> usize {
    match partial {
        Partial::Interior { left, right, .. } => 1 + node_count(left) + node_count(right),
        Partial::Chunk(chunk) => chunk.nodes.len(),
    }
}

/// Splices the parallel top and its chunks into one depth-first array, fixing indices once.
fn flatten(partial: Partial, nodes: &mut Vec<BvhNode>, refs: &mut Vec<u32>) {
    match partial {
        Partial::Interior {
            bounds,
            left,
            right,
        } => {
            let index = nodes.len();
            nodes.push(BvhNode::interior(bounds, 0));
            flatten(*left, nodes, refs);
            nodes[index].first = nodes.len() as u32;
            flatten(*right, nodes, refs);
        }
        Partial::Chunk(chunk) => {
            let node_offset = nodes.len() as u32;
            let ref_offset = refs.len() as u32;
            nodes.extend(chunk.nodes.into_iter().map(|mut n| {
                n.first += if n.is_leaf() { ref_offset } else { node_offset };
                n
            }));
            refs.extend_from_slice(&chunk.refs);
        }
    }
}
