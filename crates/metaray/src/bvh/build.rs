//! Top-down binned-SAH build (Wald 2007) that hands each node's duplicate candidates down to its
//! children. One recursion over a split strategy: [`find_split`] does the binning maths,
//! [`make_leaf`] the leaf creation, [`build_serial`] / [`build_subtree`] the recursion, parallel
//! above a cutoff.

use super::dup::{leaf_duplicates, DuplicateScratch};
use super::stats::BuildStats;
use super::{
    BallRef, BuildParams, Bvh, BvhNode, RefBlock, BLOCK_SIZE, MAX_DEPTH, MAX_LEAF_SIZE, PADDING_REF,
};
use crate::error::{Error, Result};
use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::{validate_balls, validate_threshold, Ball};
use glam::Vec3A;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Most SAH bins per axis (the bin arrays live on the stack).
pub const MAX_BINS: usize = 64;

/// Everything the recursion reads, shared by all threads.
struct Context<'a> {
    kernel: Kernel,
    threshold: f32,
    params: &'a BuildParams,
    /// Leaf references handed out so far, checked against `max_refs`.
    refs: AtomicU64,
    max_refs: u64,
}

/// A serially built subtree with local indices, spliced in once by [`flatten`].
#[derive(Default)]
struct Chunk {
    nodes: Vec<BvhNode>,
    refs: Vec<u32>,
    masks: Vec<u16>,
    /// One per [`BLOCK_SIZE`] entries of `refs`.
    blocks: Vec<RefBlock>,
    /// Candidate lists of the nodes on the current recursion path, used as a stack: a child's
    /// list is pushed on top of its parent's and popped when the child is done, so the serial
    /// build allocates nothing per node.
    candidates: Vec<BallRef>,
    /// Reused by the leaf duplicate tests.
    scratch: DuplicateScratch,
    /// Reused for the duplicates of one leaf.
    duplicates: Vec<(BallRef, u16)>,
}

impl Chunk {
    /// Pads `refs` with [`PADDING_REF`] up to a multiple of [`BLOCK_SIZE`] entries minus
    /// `before_block` and gives every block a [`RefBlock`] (unused until filled).
    fn pad_refs(&mut self, before_block: usize) {
        let len = self.refs.len();
        let target = (len + before_block).next_multiple_of(BLOCK_SIZE) - before_block;
        self.refs.resize(target, PADDING_REF);
        self.masks.resize(target, 0);
        self.blocks
            .resize(self.refs.len().div_ceil(BLOCK_SIZE), RefBlock::UNUSED);
    }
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
    let mut leaf_refs = Vec::new();
    let mut leaf_masks = Vec::new();
    let mut leaf_blocks = Vec::new();
    let (mut build_ms, mut flatten_ms) = (0.0, 0.0);
    if !items.is_empty() {
        let recursion_start = Instant::now();
        let ctx = Context {
            kernel,
            threshold,
            params,
            refs: AtomicU64::new(0),
            max_refs: params.memory_budget_bytes / std::mem::size_of::<u32>() as u64,
        };
        let top = build_subtree(&ctx, &mut items, Vec::new(), bounds, 0)?;
        build_ms = ms_since(recursion_start);
        let flatten_start = Instant::now();
        // Exact sizes (padding included): the arrays are large in dense data, and growing them
        // by doubling would copy them and hold up to twice their size.
        let (node_count, ref_count) = sizes(&top);
        nodes.reserve_exact(node_count);
        leaf_refs.reserve_exact(ref_count);
        leaf_masks.reserve_exact(ref_count);
        leaf_blocks.reserve_exact(ref_count / BLOCK_SIZE);
        flatten(
            top,
            &mut nodes,
            &mut leaf_refs,
            &mut leaf_masks,
            &mut leaf_blocks,
        );
        flatten_ms = ms_since(flatten_start);
    }
    let stats = BuildStats::measure(
        &nodes,
        &leaf_refs,
        balls.len(),
        [prepare_ms, build_ms, flatten_ms],
    );
    Ok(Bvh {
        nodes,
        leaf_refs,
        leaf_masks,
        leaf_blocks,
        balls,
        kernel,
        threshold,
        bounds,
        stats,
    })
}

/// The recursion above the parallel cutoff: splits, then builds both halves with `rayon::join`.
fn build_subtree(
    ctx: &Context,
    items: &mut [BallRef],
    candidates: Vec<BallRef>,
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
        chunk.scratch = DuplicateScratch::default();
        chunk.duplicates = Vec::new();
        return Ok(Partial::Chunk(chunk));
    }
    let (split, left_bounds, right_bounds) = split_items(ctx, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let (left_candidates, right_candidates) = rayon::join(
        || child_candidates(&candidates, right_items, &left_bounds),
        || child_candidates(&candidates, left_items, &right_bounds),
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
    items: &mut [BallRef],
    candidates: Range<usize>,
    bounds: Aabb,
    depth: usize,
    out: &mut Chunk,
) -> Result<()> {
    if items.len() <= ctx.params.max_leaf_size {
        return make_leaf(ctx, items, candidates, bounds, out);
    }
    let (split, left_bounds, right_bounds) = split_items(ctx, items, depth);
    let (left_items, right_items) = items.split_at_mut(split);
    let index = out.nodes.len();
    out.nodes.push(BvhNode::interior(bounds, 0));
    // Both children's lists are taken before either child reorders its items.
    let left_candidates = push_child_candidates(
        &mut out.candidates,
        candidates.clone(),
        right_items,
        &left_bounds,
    );
    let right_candidates =
        push_child_candidates(&mut out.candidates, candidates, left_items, &right_bounds);
    build_serial(
        ctx,
        left_items,
        left_candidates.clone(),
        left_bounds,
        depth + 1,
        out,
    )?;
    out.candidates.truncate(right_candidates.end);
    out.nodes[index].first = out.nodes.len() as u32;
    build_serial(
        ctx,
        right_items,
        right_candidates,
        right_bounds,
        depth + 1,
        out,
    )?;
    out.candidates.truncate(left_candidates.start);
    Ok(())
}

/// Pushes a child's candidates on top of the stack `arena` and returns their range: the
/// parent's candidates (`parent`, a range lower in the stack) and the sibling's balls whose
/// support reaches the child's box (the sphere–box form of the sphere–sphere test; conservative
/// because the box holds every own support of the child).
fn push_child_candidates(
    arena: &mut Vec<BallRef>,
    parent: Range<usize>,
    sibling: &[BallRef],
    child_bounds: &Aabb,
) -> Range<usize> {
    let start = arena.len();
    let reaches = |b: &BallRef| child_bounds.overlaps_sphere(b.center, b.radius);
    for k in parent {
        let candidate = arena[k];
        if reaches(&candidate) {
            arena.push(candidate);
        }
    }
    arena.extend(sibling.iter().filter(|b| reaches(b)));
    start..arena.len()
}

/// [`push_child_candidates`] into a list of its own, for the parallel top of the tree.
fn child_candidates(parent: &[BallRef], sibling: &[BallRef], child_bounds: &Aabb) -> Vec<BallRef> {
    let mut arena = parent.to_vec();
    let range = push_child_candidates(&mut arena, 0..parent.len(), sibling, child_bounds);
    arena.drain(..range.start);
    arena
}

/// A leaf: own balls, then the duplicates that survive the conservative tests (in Morton order,
/// as [`leaf_duplicates`] gives them), starting a block, with their blocks' boxes and masks.
fn make_leaf(
    ctx: &Context,
    own: &[BallRef],
    candidates: Range<usize>,
    bounds: Aabb,
    out: &mut Chunk,
) -> Result<()> {
    out.pad_refs(own.len());
    let first = out.refs.len();
    out.refs.extend(own.iter().map(|b| b.index));
    out.masks.extend((0..own.len()).map(|k| 1u16 << k));
    let mut duplicates = std::mem::take(&mut out.duplicates);
    duplicates.clear();
    leaf_duplicates(
        ctx.kernel,
        ctx.threshold,
        own,
        &out.candidates[candidates],
        ctx.params.cull_mcs,
        &mut out.scratch,
        &mut duplicates,
    );
    let dup_start = out.refs.len();
    debug_assert_eq!(dup_start % BLOCK_SIZE, 0);
    out.refs.extend(duplicates.iter().map(|(b, _)| b.index));
    out.masks.extend(duplicates.iter().map(|&(_, mask)| mask));
    // Every leaf ends a block too, so that the layout does not depend on where the parallel
    // build cut the tree into chunks, and chunks splice at block boundaries.
    out.pad_refs(0);
    for (k, group) in duplicates.chunks(BLOCK_SIZE).enumerate() {
        let block_bounds = group
            .iter()
            .fold(Aabb::EMPTY, |acc, (b, _)| acc.union(&b.bounds()));
        out.blocks[dup_start / BLOCK_SIZE + k] = RefBlock {
            bounds_min: block_bounds.min.to_array(),
            own_mask: group.iter().fold(0u32, |m, &(_, mask)| m | u32::from(mask)),
            bounds_max: block_bounds.max.to_array(),
            count: group.len() as u32,
        };
    }
    let duplicate_count = duplicates.len();
    out.duplicates = duplicates;
    let added = (own.len() + duplicate_count) as u64;
    let so_far = ctx.refs.fetch_add(added, Ordering::Relaxed) + added;
    if so_far > ctx.max_refs || duplicate_count >= 1 << 24 {
        return Err(Error::MemoryBudget {
            budget_bytes: ctx.params.memory_budget_bytes,
            refs: so_far,
        });
    }
    out.nodes.push(BvhNode::leaf(
        bounds,
        first as u32,
        own.len(),
        duplicate_count,
    ));
    Ok(())
}

/// Partitions `items` in place; returns the size of the left part (never 0 or all) and the
/// bounds of both parts.
fn split_items(ctx: &Context, items: &mut [BallRef], depth: usize) -> (usize, Aabb, Aabb) {
    // Guarantee the depth bound: once a SAH split could no longer finish within MAX_DEPTH, split
    // at the median, which halves the count every level.
    let levels_needed = (items.len() as f64).log2().ceil() as usize + 1;
    if depth + levels_needed < MAX_DEPTH {
        if let Some(split) = find_split(ctx.params.bins, ctx.params.all_axes, items) {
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

/// Nodes and leaf references (padding included) of a partial tree.
fn sizes(partial: &Partial) -> (usize, usize) {
    match partial {
        Partial::Interior { left, right, .. } => {
            let (l, r) = (sizes(left), sizes(right));
            (1 + l.0 + r.0, l.1 + r.1)
        }
        Partial::Chunk(chunk) => (chunk.nodes.len(), chunk.refs.len()),
    }
}

/// Splices the parallel top and its chunks into one depth-first array, fixing indices once.
fn flatten(
    partial: Partial,
    nodes: &mut Vec<BvhNode>,
    refs: &mut Vec<u32>,
    masks: &mut Vec<u16>,
    blocks: &mut Vec<RefBlock>,
) {
    match partial {
        Partial::Interior {
            bounds,
            left,
            right,
        } => {
            let index = nodes.len();
            nodes.push(BvhNode::interior(bounds, 0));
            flatten(*left, nodes, refs, masks, blocks);
            nodes[index].first = nodes.len() as u32;
            flatten(*right, nodes, refs, masks, blocks);
        }
        Partial::Chunk(chunk) => {
            let node_offset = nodes.len() as u32;
            let ref_offset = refs.len() as u32;
            nodes.extend(chunk.nodes.into_iter().map(|mut n| {
                n.first += if n.is_leaf() { ref_offset } else { node_offset };
                n
            }));
            refs.extend_from_slice(&chunk.refs);
            masks.extend_from_slice(&chunk.masks);
            blocks.extend_from_slice(&chunk.blocks);
        }
    }
}
