//! Top-down binned-SAH build (Wald 2007) that hands each node's duplicate candidates down to its
//! children. One recursion over a split strategy: [`find_split`] does the binning maths,
//! [`make_leaf`] the leaf creation, [`build_subtree`] the recursion, parallel above a cutoff.

use super::dup::leaf_duplicates;
use super::stats::BuildStats;
use super::{BuildParams, Bvh, BvhNode, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::error::{Error, Result};
use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::{validate_balls, validate_threshold, Ball};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Most SAH bins per axis (the bin arrays live on the stack).
pub const MAX_BINS: usize = 64;

/// Everything the recursion reads, shared by all threads.
struct Context<'a> {
    balls: &'a [Ball],
    kernel: Kernel,
    threshold: f32,
    params: &'a BuildParams,
    /// Leaf references handed out so far, checked against `max_refs`.
    refs: AtomicU64,
    max_refs: u64,
}

/// A ball as the builder moves it around: its support sphere and its index, stored inline so
/// that binning and partitioning read contiguous memory instead of gathering from `balls`.
#[derive(Clone, Copy, Debug)]
struct PrimRef {
    center: Vec3,
    radius: f32,
    index: u32,
}

impl PrimRef {
    #[inline]
    fn bounds(&self) -> Aabb {
        Aabb::around_sphere(self.center, self.radius)
    }
}

/// A serially built subtree with local indices, spliced in once by [`flatten`].
#[derive(Default)]
struct Chunk {
    nodes: Vec<BvhNode>,
    refs: Vec<u32>,
    /// Candidate lists of the nodes on the current recursion path, used as a stack: a child's
    /// list is pushed on top of its parent's and popped when the child is done, so the serial
    /// build allocates nothing per node.
    candidates: Vec<u32>,
    /// Reused by the leaf duplicate tests.
    scratch: Vec<u32>,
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

/// Builds the BVH of `balls` for one frame.
pub fn build(
    balls: Vec<Ball>,
    kernel: Kernel,
    threshold: f32,
    params: &BuildParams,
) -> Result<Bvh> {
    let start = Instant::now();
    validate_threshold(threshold)?;
    validate_balls(&balls)?;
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
    let boxes: Vec<Aabb> = balls
        .par_iter()
        .map(|b| Aabb::around_sphere(b.center(), b.support_radius))
        .collect();
    let bounds = boxes
        .par_iter()
        .copied()
        .reduce(|| Aabb::EMPTY, |a, b| a.union(&b));
    let prepare_ms = ms_since(start);

    let recursion_start = Instant::now();
    let mut nodes = Vec::new();
    let mut leaf_refs = Vec::new();
    if !balls.is_empty() {
        let ctx = Context {
            balls: &balls,
            kernel,
            threshold,
            params,
            refs: AtomicU64::new(0),
            max_refs: params.memory_budget_bytes / std::mem::size_of::<u32>() as u64,
        };
        let mut items: Vec<PrimRef> = balls
            .iter()
            .enumerate()
            .map(|(i, b)| PrimRef {
                center: b.center(),
                radius: b.support_radius,
                index: i as u32,
            })
            .collect();
        let top = build_subtree(&ctx, &mut items, Vec::new(), bounds, 0)?;
        let build_ms = ms_since(recursion_start);
        let flatten_start = Instant::now();
        let total_refs = ctx.refs.load(Ordering::Relaxed) as usize;
        nodes.reserve(2 * balls.len());
        leaf_refs.reserve(total_refs);
        flatten(top, &mut nodes, &mut leaf_refs);
        let flatten_ms = ms_since(flatten_start);
        let stats = BuildStats::measure(
            &nodes,
            &leaf_refs,
            balls.len(),
            [prepare_ms, build_ms, flatten_ms],
        );
        return Ok(Bvh {
            nodes,
            leaf_refs,
            balls,
            kernel,
            threshold,
            bounds,
            stats,
        });
    }
    let stats = BuildStats::measure(&nodes, &leaf_refs, 0, [prepare_ms, 0.0, 0.0]);
    Ok(Bvh {
        nodes,
        leaf_refs,
        balls,
        kernel,
        threshold,
        bounds,
        stats,
    })
}

fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// The recursion above the parallel cutoff: splits, then builds both halves with `rayon::join`.
fn build_subtree(
    ctx: &Context,
    items: &mut [PrimRef],
    candidates: Vec<u32>,
    bounds: Aabb,
    depth: usize,
) -> Result<Partial> {
    if items.len() <= ctx.params.parallel_cutoff || items.len() <= ctx.params.max_leaf_size {
        let count = candidates.len();
        let mut chunk = Chunk {
            candidates,
            ..Chunk::default()
        };
        build_serial(ctx, items, 0..count, bounds, depth, &mut chunk)?;
        chunk.candidates = Vec::new();
        chunk.scratch = Vec::new();
        return Ok(Partial::Chunk(chunk));
    }
    let split = split_items(ctx, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let (left_bounds, right_bounds) = (bounds_of(left_items), bounds_of(right_items));
    let (left_candidates, right_candidates) = rayon::join(
        || child_candidates(ctx, &candidates, right_items, &left_bounds),
        || child_candidates(ctx, &candidates, left_items, &right_bounds),
    );
    drop(candidates);
    let (left, right) = rayon::join(
        || build_subtree(ctx, left_items, left_candidates, left_bounds, depth + 1),
        || build_subtree(ctx, right_items, right_candidates, right_bounds, depth + 1),
    );
    Ok(Partial::Interior {
        bounds,
        left: Box::new(left?),
        right: Box::new(right?),
    })
}

/// The serial recursion: appends the subtree depth-first to `out` with chunk-local indices.
/// `candidates` is this node's range of `out.candidates`.
fn build_serial(
    ctx: &Context,
    items: &mut [PrimRef],
    candidates: std::ops::Range<usize>,
    bounds: Aabb,
    depth: usize,
    out: &mut Chunk,
) -> Result<()> {
    if items.len() <= ctx.params.max_leaf_size {
        return make_leaf(ctx, items, candidates, bounds, out);
    }
    let split = split_items(ctx, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let (left_bounds, right_bounds) = (bounds_of(left_items), bounds_of(right_items));
    let index = out.nodes.len();
    out.nodes.push(BvhNode::interior(bounds, 0));
    let left_candidates = push_child_candidates(
        ctx,
        &mut out.candidates,
        candidates.clone(),
        right_items,
        &left_bounds,
    );
    let mark = left_candidates.start;
    build_serial(
        ctx,
        left_items,
        left_candidates,
        left_bounds,
        depth + 1,
        out,
    )?;
    out.candidates.truncate(mark);
    out.nodes[index].first = out.nodes.len() as u32;
    let right_candidates = push_child_candidates(
        ctx,
        &mut out.candidates,
        candidates,
        left_items,
        &right_bounds,
    );
    let mark = right_candidates.start;
    build_serial(
        ctx,
        right_items,
        right_candidates,
        right_bounds,
        depth + 1,
        out,
    )?;
    out.candidates.truncate(mark);
    Ok(())
}

/// Pushes a child's candidates on top of the stack `arena` and returns their range: the
/// parent's candidates (`parent`, a range lower in the stack) and the sibling's balls whose
/// support reaches the child's box (the sphere–box form of the sphere–sphere test; conservative
/// because the box holds every own support of the child).
fn push_child_candidates(
    ctx: &Context,
    arena: &mut Vec<u32>,
    parent: std::ops::Range<usize>,
    sibling: &[PrimRef],
    child_bounds: &Aabb,
) -> std::ops::Range<usize> {
    let start = arena.len();
    let reaches = |j: u32| {
        let ball = &ctx.balls[j as usize];
        child_bounds.overlaps_sphere(ball.center(), ball.support_radius)
    };
    for k in parent {
        let j = arena[k];
        if reaches(j) {
            arena.push(j);
        }
    }
    arena.extend(
        sibling
            .iter()
            .filter(|p| child_bounds.overlaps_sphere(p.center, p.radius))
            .map(|p| p.index),
    );
    start..arena.len()
}

/// A leaf: own balls, then the duplicates that survive the conservative tests.
fn make_leaf(
    ctx: &Context,
    items: &[PrimRef],
    candidates: std::ops::Range<usize>,
    bounds: Aabb,
    out: &mut Chunk,
) -> Result<()> {
    let mut own_indices = [0u32; MAX_LEAF_SIZE];
    for (slot, p) in own_indices.iter_mut().zip(items) {
        *slot = p.index;
    }
    let own = &own_indices[..items.len()];
    let first = out.refs.len();
    out.refs.extend_from_slice(own);
    leaf_duplicates(
        ctx.balls,
        ctx.kernel,
        ctx.threshold,
        own,
        &out.candidates[candidates],
        ctx.params.cull_mcs,
        &mut out.scratch,
        &mut out.refs,
    );
    let duplicates = out.refs.len() - first - own.len();
    let added = (own.len() + duplicates) as u64;
    let so_far = ctx.refs.fetch_add(added, Ordering::Relaxed) + added;
    if so_far > ctx.max_refs || duplicates >= 1 << 24 {
        return Err(Error::MemoryBudget {
            budget_bytes: ctx.params.memory_budget_bytes,
            refs: so_far,
        });
    }
    out.nodes
        .push(BvhNode::leaf(bounds, first as u32, own.len(), duplicates));
    Ok(())
}

/// Candidates of a child: the parent's candidates and the sibling's balls whose support reaches
/// the child's box (the sphere–box form of the sphere–sphere test; conservative because the box
/// holds every own support of the child).
fn child_candidates(
    ctx: &Context,
    parent: &[u32],
    sibling: &[PrimRef],
    child_bounds: &Aabb,
) -> Vec<u32> {
    let mut arena = parent.to_vec();
    let range = push_child_candidates(ctx, &mut arena, 0..parent.len(), sibling, child_bounds);
    arena.drain(..range.start);
    arena
}

fn bounds_of(items: &[PrimRef]) -> Aabb {
    items
        .iter()
        .fold(Aabb::EMPTY, |acc, p| acc.union(&p.bounds()))
}

/// Partitions `items` in place and returns the size of the left part (never 0 or all).
fn split_items(ctx: &Context, items: &mut [PrimRef], depth: usize) -> usize {
    // Guarantee the depth bound: once a SAH split could no longer finish within MAX_DEPTH, split
    // at the median, which halves the count every level.
    let levels_needed = (items.len() as f64).log2().ceil() as usize + 1;
    if depth + levels_needed < MAX_DEPTH {
        if let Some((axis, position)) = find_split(ctx, items) {
            let left = partition(items, |p| p.center[axis] < position);
            if left > 0 && left < items.len() {
                return left;
            }
        }
    }
    median_split(items)
}

/// In-place partition; returns the number of items for which `goes_left` holds.
fn partition(items: &mut [PrimRef], goes_left: impl Fn(&PrimRef) -> bool) -> usize {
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
fn median_split(items: &mut [PrimRef]) -> usize {
    let axis = centroid_bounds(items).extent().max_position();
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| a.center[axis].total_cmp(&b.center[axis]));
    mid
}

fn centroid_bounds(items: &[PrimRef]) -> Aabb {
    let mut bounds = Aabb::EMPTY;
    for p in items {
        bounds.grow(p.center);
    }
    bounds
}

/// Binned SAH over the centroids: returns the axis and the plane `center[axis] < position` of the
/// cheapest split, or `None` when every centroid coincides. All three axes are binned in one pass
/// over the items.
fn find_split(ctx: &Context, items: &[PrimRef]) -> Option<(usize, f32)> {
    let bins = ctx.params.bins;
    let centroids = centroid_bounds(items);
    let extent = centroids.extent();
    let origin = centroids.min;
    let scale = Vec3::select(
        extent.cmpgt(Vec3::ZERO),
        Vec3::splat(bins as f32) / extent,
        Vec3::ZERO,
    );
    let mut bin_bounds = [[Aabb::EMPTY; MAX_BINS]; 3];
    let mut bin_counts = [[0u32; MAX_BINS]; 3];
    for p in items {
        let bin = ((p.center - origin) * scale)
            .as_uvec3()
            .min(glam::UVec3::splat(bins as u32 - 1));
        let b = p.bounds();
        for axis in 0..3 {
            let k = bin[axis] as usize;
            bin_bounds[axis][k] = bin_bounds[axis][k].union(&b);
            bin_counts[axis][k] += 1;
        }
    }
    let mut best: Option<(f32, usize, f32)> = None;
    let mut right_cost = [0.0f32; MAX_BINS];
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        // Sweep from the right, storing the cost of everything right of each plane.
        let mut acc = Aabb::EMPTY;
        let mut count = 0u32;
        for b in (1..bins).rev() {
            acc = acc.union(&bin_bounds[axis][b]);
            count += bin_counts[axis][b];
            right_cost[b] = acc.surface_area() * count as f32;
        }
        let mut acc = Aabb::EMPTY;
        let mut count = 0u32;
        for b in 0..bins - 1 {
            acc = acc.union(&bin_bounds[axis][b]);
            count += bin_counts[axis][b];
            if count == 0 || count as usize == items.len() {
                continue;
            }
            let cost = acc.surface_area() * count as f32 + right_cost[b + 1];
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, origin[axis] + (b + 1) as f32 / scale[axis]));
            }
        }
    }
    best.map(|(_, axis, position)| (axis, position))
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
