//! The per-frame BVH over metaballs, in one flat plain-data format shared by every backend.
//!
//! Following Gourmel et al., "BVH for efficient raytracing of dynamic metaballs on GPU"
//! (SIGGRAPH 2009), each leaf lists its *own* balls (every ball is owned by exactly one leaf) and
//! the *duplicates*: the other balls that change the field where the own balls can make surface.
//! Inside the union of a leaf's own supports the field computed from the leaf's list alone is
//! therefore the field of the whole scene, and a ray can be intersected leaf by leaf.
//!
//! Layout (all `#[repr(C)]`, `Pod`, 16-byte multiples, indices instead of pointers):
//! - `nodes`: depth-first; an interior node's left child is the next node, its right child is
//!   `first`; a leaf's references are `leaf_refs[first .. first + own + duplicates]`, own first.
//! - `leaf_refs`: indices into `balls`; `leaf_masks`, parallel to it, which own balls of the
//!   leaf each reference overlaps. A leaf's duplicates start at a multiple of [`BLOCK_SIZE`]
//!   (the entries in between are padding, never read) and are sorted in Morton order, so that
//!   consecutive duplicates lie close together.
//! - `leaf_blocks`: one [`RefBlock`] per [`BLOCK_SIZE`] entries of `leaf_refs` (block `b`
//!   describes `leaf_refs[8b .. 8b + 8]`): the box around those duplicates' supports and the
//!   union of their masks. In dense data a leaf holds hundreds of duplicates of which a ray
//!   crosses a tenth; one box test skips eight of them unread.
//! - `balls`: the scene's balls in input order.

mod build;
mod dup;
mod stats;
mod validate;

pub use build::build;
pub use build::MAX_BINS;
pub use dup::{leaf_duplicate_list, leaf_duplicates, max_field_in_support, DuplicateScratch};
pub use stats::BuildStats;
pub use validate::validate;

use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::Ball;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// Most own balls in one leaf. The tracer keeps a leaf's candidates in fixed arrays of this size
/// (the GPU cannot allocate), and the node packs the own count into 8 bits.
pub const MAX_LEAF_SIZE: usize = 16;

/// Deepest tree the builder produces; traversal stacks have this many entries, so they cannot
/// overflow.
pub const MAX_DEPTH: usize = 64;

/// Leaf references per [`RefBlock`].
pub const BLOCK_SIZE: usize = 8;

/// Stored in `leaf_refs` where a leaf's list is padded so that its duplicates start a block.
pub const PADDING_REF: u32 = u32::MAX;

/// The box and masks of [`BLOCK_SIZE`] consecutive duplicates of one leaf: two 16-byte vectors.
///
/// Keep in sync with `crates/metaray-gpu/shaders/common.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct RefBlock {
    /// Lower corner of the box around the block's supports.
    pub bounds_min: [f32; 3],
    /// Union of the block's overlap masks (0 for blocks that hold no duplicates).
    pub own_mask: u32,
    /// Upper corner of the box.
    pub bounds_max: [f32; 3],
    /// Duplicates in the block (0..=[`BLOCK_SIZE`]).
    pub count: u32,
}

impl RefBlock {
    /// A block that holds no duplicates (own references and padding).
    pub const UNUSED: RefBlock = RefBlock {
        bounds_min: [f32::INFINITY; 3],
        own_mask: 0,
        bounds_max: [f32::NEG_INFINITY; 3],
        count: 0,
    };

    /// The block's box.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(
            Vec3::from_array(self.bounds_min),
            Vec3::from_array(self.bounds_max),
        )
    }
}

/// One BVH node: two 16-byte vectors.
///
/// Keep in sync with `crates/metaray-gpu/shaders/` once the GPU backend exists.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct BvhNode {
    /// Lower corner of the box around the node's own balls' supports.
    pub bounds_min: [f32; 3],
    /// Interior: index of the right child. Leaf: offset of its references in `leaf_refs`.
    pub first: u32,
    /// Upper corner of the box.
    pub bounds_max: [f32; 3],
    /// 0 for an interior node; for a leaf `own | duplicates << 8` (own ≥ 1).
    pub counts: u32,
}

impl BvhNode {
    /// True for leaves.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.counts != 0
    }

    /// Own balls of a leaf.
    #[inline]
    pub fn own_count(&self) -> usize {
        (self.counts & 0xFF) as usize
    }

    /// Duplicated balls of a leaf.
    #[inline]
    pub fn duplicate_count(&self) -> usize {
        (self.counts >> 8) as usize
    }

    /// The node's box.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(
            Vec3::from_array(self.bounds_min),
            Vec3::from_array(self.bounds_max),
        )
    }

    pub(crate) fn interior(bounds: Aabb, right_child: u32) -> BvhNode {
        BvhNode {
            bounds_min: bounds.min.to_array(),
            first: right_child,
            bounds_max: bounds.max.to_array(),
            counts: 0,
        }
    }

    pub(crate) fn leaf(bounds: Aabb, first: u32, own: usize, duplicates: usize) -> BvhNode {
        debug_assert!((1..=MAX_LEAF_SIZE).contains(&own));
        BvhNode {
            bounds_min: bounds.min.to_array(),
            first,
            bounds_max: bounds.max.to_array(),
            counts: own as u32 | (duplicates as u32) << 8,
        }
    }
}

/// A ball as the builder moves it around: its support sphere, strength and index, stored inline
/// so that binning, partitioning and the duplicate tests read contiguous memory instead of
/// gathering from the ball array.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(16))]
pub struct BallRef {
    /// Center (a SIMD vector: the duplicate tests run millions of sphere tests).
    pub center: glam::Vec3A,
    /// Support radius.
    pub radius: f32,
    /// Signed strength.
    pub strength: f32,
    /// Index into the scene's balls.
    pub index: u32,
}

impl BallRef {
    /// The reference to `ball`, which is `balls[index]`.
    #[inline]
    pub fn new(ball: &Ball, index: u32) -> BallRef {
        BallRef {
            center: ball.center().into(),
            radius: ball.support_radius,
            strength: ball.strength,
            index,
        }
    }

    /// Box around the support.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::around_sphere(self.center, self.radius)
    }
}

/// How to build. Start from a preset: [`BuildParams::fast`] or [`BuildParams::quality`].
#[derive(Clone, Debug)]
pub struct BuildParams {
    /// Most own balls per leaf (1..=[`MAX_LEAF_SIZE`]).
    pub max_leaf_size: usize,
    /// SAH bins per axis (Wald 2007 uses 16–32).
    pub bins: usize,
    /// Bin all three axes; otherwise only the widest centroid axis (a third of the binning work
    /// for a slightly worse tree).
    pub all_axes: bool,
    /// Subtrees with more balls than this are built in parallel.
    pub parallel_cutoff: usize,
    /// Apply the maximum-combined-spheres test at the leaves (the sphere–sphere test always runs).
    pub cull_mcs: bool,
    /// Fail cleanly rather than let the duplicated lists outgrow this many bytes.
    pub memory_budget_bytes: u64,
}

impl BuildParams {
    /// 16 bins along the widest axis: the per-frame default.
    pub fn fast() -> BuildParams {
        BuildParams {
            max_leaf_size: 12,
            bins: 16,
            all_axes: false,
            parallel_cutoff: 2048,
            cull_mcs: true,
            memory_budget_bytes: default_memory_budget(),
        }
    }

    /// 32 bins on all three axes: a better tree for more build time.
    pub fn quality() -> BuildParams {
        BuildParams {
            bins: 32,
            all_axes: true,
            ..BuildParams::fast()
        }
    }
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams::fast()
    }
}

/// A quarter of physical memory (from `/proc/meminfo`), or 4 GiB where that cannot be read.
pub fn default_memory_budget() -> u64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
        });
    total_kib.map(|kib| kib * 1024 / 4).unwrap_or(4 << 30)
}

/// A built BVH: flat arrays plus what the tracer needs to interpret them.
#[derive(Clone, Debug)]
pub struct Bvh {
    /// Nodes, depth-first, root at 0 (empty when there are no balls).
    pub nodes: Vec<BvhNode>,
    /// Per-leaf ball indices: own, then duplicates.
    pub leaf_refs: Vec<u32>,
    /// Parallel to `leaf_refs`: bit k set when the ball's support overlaps that of the leaf's
    /// k-th own ball (an own ball has its own bit only). Lets a ray skip the duplicates of own
    /// balls it misses.
    pub leaf_masks: Vec<u16>,
    /// One block per [`BLOCK_SIZE`] entries of `leaf_refs`; `leaf_refs.len()` is a multiple of
    /// [`BLOCK_SIZE`].
    pub leaf_blocks: Vec<RefBlock>,
    /// The balls, in input order.
    pub balls: Vec<Ball>,
    /// The falloff function.
    pub kernel: Kernel,
    /// The iso-value of the surface.
    pub threshold: f32,
    /// Box around all supports.
    pub bounds: Aabb,
    /// What the build produced and how long it took.
    pub stats: BuildStats,
}

impl Bvh {
    /// A leaf's own balls.
    #[inline]
    pub fn own_refs(&self, leaf: &BvhNode) -> &[u32] {
        let first = leaf.first as usize;
        &self.leaf_refs[first..first + leaf.own_count()]
    }

    /// The overlap masks of [`Bvh::all_refs`], in the same order.
    #[inline]
    pub fn all_masks(&self, leaf: &BvhNode) -> &[u16] {
        let first = leaf.first as usize;
        &self.leaf_masks[first..first + leaf.own_count() + leaf.duplicate_count()]
    }

    /// A leaf's own balls followed by its duplicates.
    #[inline]
    pub fn all_refs(&self, leaf: &BvhNode) -> &[u32] {
        let first = leaf.first as usize;
        &self.leaf_refs[first..first + leaf.own_count() + leaf.duplicate_count()]
    }

    /// The blocks of a leaf's duplicates, in order.
    #[inline]
    pub fn duplicate_blocks(&self, leaf: &BvhNode) -> &[RefBlock] {
        let start = leaf.first as usize + leaf.own_count();
        let end = start + leaf.duplicate_count();
        &self.leaf_blocks[start / BLOCK_SIZE..end.div_ceil(BLOCK_SIZE)]
    }

    /// A scale for tolerances: the diagonal of the scene's box (at least 1e-3).
    pub fn scene_scale(&self) -> f32 {
        self.bounds.diagonal().max(1e-3)
    }

    /// Indices of the leaves whose own supports contain `p`.
    pub fn leaves_owning_point(&self, p: Vec3) -> Vec<u32> {
        let mut found = Vec::new();
        if self.nodes.is_empty() {
            return found;
        }
        let mut stack = vec![0u32];
        while let Some(index) = stack.pop() {
            let node = &self.nodes[index as usize];
            if !node.bounds().contains(p) {
                continue;
            }
            if node.is_leaf() {
                let owns = self.own_refs(node).iter().any(|&i| {
                    let b = &self.balls[i as usize];
                    (p - b.center()).length_squared() < b.support_radius * b.support_radius
                });
                if owns {
                    found.push(index);
                }
            } else {
                stack.push(index + 1);
                stack.push(node.first);
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_layout_is_two_vec4() {
        assert_eq!(std::mem::size_of::<BvhNode>(), 32);
        assert_eq!(std::mem::align_of::<BvhNode>(), 16);
        let leaf = BvhNode::leaf(Aabb::EMPTY, 7, 3, 1000);
        assert!(leaf.is_leaf());
        assert_eq!((leaf.own_count(), leaf.duplicate_count()), (3, 1000));
        assert!(!BvhNode::interior(Aabb::EMPTY, 5).is_leaf());
    }
}
