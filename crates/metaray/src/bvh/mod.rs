//! The per-frame BVH over metaballs, in one flat plain-data format shared by every backend.
//!
//! Gourmel et al., "BVH for efficient raytracing of dynamic metaballs on GPU" (SIGGRAPH 2009),
//! give each leaf *duplicates* of the neighbouring balls that reach it, so that a leaf alone
//! gives the exact field. In dense data (an SPH fluid: every support overlaps ≈ 45 others) those
//! lists hold 40–60 references per ball, cost most of the build and make each leaf visit read
//! hundreds of balls. metaray's tracer ([`crate::trace`]) instead sweeps the balls along each
//! ray in the order the ray enters them, so the tree only has to find them: every ball is in
//! exactly one leaf, and nothing is duplicated.
//!
//! Layout (all `#[repr(C)]`, `Pod`, 16-byte multiples, indices instead of pointers):
//! - `nodes`: depth-first; an interior node's left child is the next node, its right child is
//!   `first`; a leaf's balls are `balls[first .. first + count]`. Every box holds the supports
//!   of the balls below it.
//! - `balls`: the scene's balls, leaf after leaf.
//! - `input_index`: for each stored ball, its index in the input.

mod build;
pub mod motion;
pub mod proven;
mod stats;
mod validate;
pub mod wide;

pub use build::{build, build_shaped};
pub use build::{BUILD_BYTES_PER_BALL, MAX_BINS};
pub use motion::{build_moving, Motion};
pub use stats::BuildStats;
pub use validate::validate;

use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::{Ball, Ellipsoid};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// Most balls in one leaf (the node packs the count into 8 bits).
pub const MAX_LEAF_SIZE: usize = 16;

/// Deepest tree the builder produces; traversal stacks have this many entries, so they cannot
/// overflow.
pub const MAX_DEPTH: usize = 64;

/// One BVH node: two 16-byte vectors.
///
/// Keep in sync with `crates/metaray-gpu/shaders/common.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct BvhNode {
    /// Lower corner of the box around the supports of the node's balls.
    pub bounds_min: [f32; 3],
    /// Interior: index of the right child. Leaf: index of its first ball in `balls`.
    pub first: u32,
    /// Upper corner of the box.
    pub bounds_max: [f32; 3],
    /// 0 for an interior node; for a leaf its ball count (≥ 1).
    pub count: u32,
}

impl BvhNode {
    /// True for leaves.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count != 0
    }

    /// Balls of a leaf.
    #[inline]
    pub fn ball_count(&self) -> usize {
        self.count as usize
    }

    /// The node's box.
    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(
            Vec3::from_array(self.bounds_min),
            Vec3::from_array(self.bounds_max),
        )
    }

    /// The distance at which `ray` enters the node's box inside `[t_min, t_max]`, or `None` when
    /// it passes by: the box test of every traversal step, done on the node's two 16-byte
    /// halves as they lie in memory (the lanes after the corners, `first` and `count`, are
    /// ignored by the three-lane reductions).
    #[inline]
    pub fn ray_entry(&self, ray: &crate::geometry::Ray, t_min: f32, t_max: f32) -> Option<f32> {
        let [lower, upper]: &[[f32; 4]; 2] = bytemuck::cast_ref(self);
        let bounds = Aabb {
            min: glam::Vec3A::from_vec4(glam::Vec4::from_array(*lower)),
            max: glam::Vec3A::from_vec4(glam::Vec4::from_array(*upper)),
        };
        bounds
            .ray_interval(ray, t_min, t_max)
            .map(|(enter, _)| enter)
    }

    pub(crate) fn interior(bounds: Aabb, right_child: u32) -> BvhNode {
        BvhNode {
            bounds_min: bounds.min.to_array(),
            first: right_child,
            bounds_max: bounds.max.to_array(),
            count: 0,
        }
    }

    pub(crate) fn leaf(bounds: Aabb, first: u32, count: usize) -> BvhNode {
        debug_assert!((1..=MAX_LEAF_SIZE).contains(&count));
        BvhNode {
            bounds_min: bounds.min.to_array(),
            first,
            bounds_max: bounds.max.to_array(),
            count: count as u32,
        }
    }
}

/// A ball as the builder moves it around: its support sphere, strength and index, stored inline
/// so that binning and partitioning read contiguous memory instead of gathering from the ball
/// array.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(16))]
pub struct BallRef {
    /// Center (a SIMD vector for the box arithmetic).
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
    /// Most balls per leaf (1..=[`MAX_LEAF_SIZE`]).
    pub max_leaf_size: usize,
    /// SAH bins per axis (Wald 2007 uses 16–32).
    pub bins: usize,
    /// Bin all three axes; otherwise only the widest centroid axis (a third of the binning work
    /// for a slightly worse tree).
    pub all_axes: bool,
    /// Subtrees with more balls than this are built in parallel.
    pub parallel_cutoff: usize,
    /// Fail cleanly, before building, when a frame would need more than this many bytes.
    pub memory_budget_bytes: u64,
}

/// The most balls a leaf holds by default (the `leaf_size` setting's default).
pub const DEFAULT_MAX_LEAF_SIZE: usize = 12;

impl BuildParams {
    /// Refuses a build of `balls` balls whose estimate ([`BUILD_BYTES_PER_BALL`]) exceeds the
    /// memory budget, before anything is allocated (every builder checks it).
    pub fn check_budget(&self, balls: usize) -> crate::Result<()> {
        self.check_budget_with(balls, 0)
    }

    /// [`BuildParams::check_budget`] with `other_bytes` (a frame's image buffers) already spent.
    pub fn check_budget_with(&self, balls: usize, other_bytes: u64) -> crate::Result<()> {
        let needed = (balls as u64)
            .saturating_mul(BUILD_BYTES_PER_BALL)
            .saturating_add(other_bytes);
        if needed > self.memory_budget_bytes {
            return Err(crate::Error::MemoryBudget {
                budget_bytes: self.memory_budget_bytes,
                needed_bytes: needed,
                balls: balls as u64,
            });
        }
        Ok(())
    }

    /// 16 bins along the widest axis: the per-frame default.
    pub fn fast() -> BuildParams {
        BuildParams {
            max_leaf_size: DEFAULT_MAX_LEAF_SIZE,
            bins: 16,
            all_axes: false,
            parallel_cutoff: 2048,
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

pub use crate::budget::default_memory_budget;

/// A built BVH: flat arrays plus what the tracer needs to interpret them.
#[derive(Clone, Debug)]
pub struct Bvh {
    /// Nodes, depth-first, root at 0 (empty when there are no balls).
    pub nodes: Vec<BvhNode>,
    /// For each of `balls`, its index in the input.
    pub input_index: Vec<u32>,
    /// The balls, leaf after leaf (see `input_index`).
    pub balls: Vec<Ball>,
    /// Empty when every ball is a sphere; else the ellipsoid map of each of `balls`, in their
    /// order.
    pub shapes: Vec<Ellipsoid>,
    /// The falloff function.
    pub kernel: Kernel,
    /// The iso-value of the surface.
    pub threshold: f32,
    /// Box around all supports.
    pub bounds: Aabb,
    /// What the build produced and how long it took.
    pub stats: BuildStats,
    /// The CPU tracer's 4-wide tree, derived from `nodes` ([`wide`]).
    pub wide: wide::WideTree,
    /// The cells proven inside the surface ([`proven`]), once a render that refracts asks.
    pub proven: std::sync::OnceLock<proven::ProvenGrid>,
    /// How the balls move over the shutter (`None`: a still frame; [`motion`]).
    pub motion: Option<Motion>,
}

impl Bvh {
    /// A leaf's balls.
    #[inline]
    pub fn leaf_balls(&self, leaf: &BvhNode) -> &[Ball] {
        let first = leaf.first as usize;
        &self.balls[first..first + leaf.ball_count()]
    }

    /// The leaves' ellipsoids in lanes for the CPU's tests, laid out on first use (by the CPU
    /// build, which times it).
    #[inline]
    pub fn ellipsoid_lanes(&self) -> &wide::EllipsoidLanes {
        self.wide.ellipsoids(&self.nodes, &self.balls, &self.shapes)
    }

    /// Builds the grid of cells proven inside the surface, which inside rays then cross
    /// without sweeping ([`crate::trace::closest_hit`]): for frames whose rays run inside the
    /// blobs, before they are traced (the build runs in parallel, so not from a tracing task).
    ///
    /// A moving frame has none: a cell inside at one time of the shutter need not be at another.
    pub fn prepare_proven_grid(&self) -> Option<&proven::ProvenGrid> {
        if self.motion.is_some() {
            return None;
        }
        Some(self.proven.get_or_init(|| proven::ProvenGrid::build(self)))
    }

    /// The grid of cells proven inside, where one was prepared and proves some.
    #[inline]
    pub fn proven_grid(&self) -> Option<&proven::ProvenGrid> {
        self.proven.get().filter(|grid| !grid.is_empty())
    }

    /// Ball `index`'s center at shutter time `time` ([`crate::geometry::Ray::time`]).
    #[inline]
    pub fn center_at(&self, index: usize, time: f32) -> Vec3 {
        let center = self.balls[index].center();
        match &self.motion {
            Some(motion) => center + motion.displacement(index) * time,
            None => center,
        }
    }

    /// A scale for tolerances: the diagonal of the scene's box (at least 1e-3).
    pub fn scene_scale(&self) -> f32 {
        self.bounds.diagonal().max(1e-3)
    }

    /// Calls `f` with the index in `balls` of every ball whose support holds `p` (each once:
    /// every ball is in one leaf). The walk is on the wide tree, four boxes per test.
    pub fn for_each_ball_at(&self, p: Vec3, f: impl FnMut(u32)) {
        self.for_each_ball_at_time(p, 0.0, f)
    }

    /// [`Bvh::for_each_ball_at`] with the balls where they are at shutter time `time`.
    pub fn for_each_ball_at_time(&self, p: Vec3, time: f32, mut f: impl FnMut(u32)) {
        let wide = self.wide.get(&self.nodes);
        if wide.is_empty() {
            return;
        }
        let moving = self.motion.as_ref().filter(|_| time != 0.0);
        // At most three children queued per level, and the collapse keeps the binary depth's
        // bound on its levels.
        let mut stack = [0u32; 3 * MAX_DEPTH + 1];
        let mut size = 1;
        while size > 0 {
            size -= 1;
            let at = stack[size] as usize;
            let node = &wide[at];
            let mut holding = match moving {
                Some(motion) => motion.wide[at].holding(node.valid, p, time),
                None => node.holding(p),
            };
            while holding != 0 {
                let k = holding.trailing_zeros() as usize;
                holding &= holding - 1;
                let slot = node.slot(k);
                if !slot.is_leaf() {
                    stack[size] = slot.first;
                    size += 1;
                    continue;
                }
                if self.shapes.is_empty() {
                    for index in slot.first..slot.first + slot.count {
                        let b = &self.balls[index as usize];
                        let center = self.center_at(index as usize, time);
                        if (p - center).length_squared() < b.support_radius * b.support_radius {
                            f(index);
                        }
                    }
                    continue;
                }
                let leaf = self
                    .ellipsoid_lanes()
                    .leaf(slot.first as usize, slot.count as usize);
                for (at, n, chunk) in leaf {
                    let first = slot.first as usize + at;
                    let mut holding = match moving {
                        Some(motion) => chunk.holding_shifted(
                            p,
                            n,
                            wide::shift_lanes(&motion.displacement[first..first + n], time),
                        ),
                        None => chunk.holding(p, n),
                    };
                    while holding != 0 {
                        f(first as u32 + holding.trailing_zeros());
                        holding &= holding - 1;
                    }
                }
            }
        }
    }

    /// Depth first, every leaf whose box and whose ancestors' boxes pass `enters`.
    pub fn for_each_leaf_where(
        &self,
        mut enters: impl FnMut(&Aabb) -> bool,
        mut visit: impl FnMut(&BvhNode),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        // One entry per level at most, and the builder bounds the depth by MAX_DEPTH.
        let mut stack = [0u32; MAX_DEPTH + 1];
        let mut size = 1;
        while size > 0 {
            size -= 1;
            let index = stack[size];
            let node = &self.nodes[index as usize];
            if !enters(&node.bounds()) {
                continue;
            }
            if node.is_leaf() {
                visit(node);
            } else {
                stack[size] = index + 1;
                stack[size + 1] = node.first;
                size += 2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The box test on the node's raw halves equals the one on its box, whatever `first` and
    /// `count` hold (their bits may read as NaN or infinity in the fourth lanes).
    #[test]
    fn the_raw_box_test_equals_the_box_test() {
        let mut rng = crate::random::SplitMix64(11);
        for round in 0..2000 {
            let a = Vec3::new(
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
                rng.range(-2.0, 2.0),
            );
            let size = Vec3::new(
                rng.range(0.0, 1.0),
                rng.range(0.0, 1.0),
                rng.range(0.0, 1.0),
            );
            let bounds = Aabb::new(a, a + size);
            let garbage = [0x7fc0_0001, 0x7f80_0000, 0xffff_ffff, 0, 3, round];
            let mut node = BvhNode::interior(bounds, garbage[round as usize % 6]);
            node.count = garbage[(round as usize / 6) % 6];
            let origin = Vec3::new(
                rng.range(-4.0, 4.0),
                rng.range(-4.0, 4.0),
                rng.range(-4.0, 4.0),
            );
            let towards = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            let ray = crate::geometry::Ray::new(origin, towards);
            let expected = bounds.ray_interval(&ray, 0.5, 6.0).map(|(enter, _)| enter);
            assert_eq!(node.ray_entry(&ray, 0.5, 6.0), expected, "round {round}");
        }
    }

    #[test]
    fn node_layout_is_two_vec4() {
        assert_eq!(std::mem::size_of::<BvhNode>(), 32);
        assert_eq!(std::mem::align_of::<BvhNode>(), 16);
        let leaf = BvhNode::leaf(Aabb::EMPTY, 7, 3);
        assert!(leaf.is_leaf());
        assert_eq!(leaf.ball_count(), 3);
        assert!(!BvhNode::interior(Aabb::EMPTY, 5).is_leaf());
    }
}
