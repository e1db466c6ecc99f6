//! The CPU tracer's 4-wide tree, collapsed from the flat binary BVH every frame.
//!
//! The flat binary format ([`super::BvhNode`]) stays what the build produces and the GPU reads.
//! The CPU's sweep instead walks this derived layout (Embree's BVH4, tinybvh's `BVH4_CPU`): each
//! node holds up to four children's boxes, one SIMD vector per axis and corner, so one slab test
//! ([`WideNode::entries`]) tests a ray against all four children at once. A binary tree of n
//! leaves becomes about n/3 wide nodes, so a ray takes about half as many steps from the root to
//! a leaf, and each step is one 4-lane test instead of two scalar ones. Leaves are the binary
//! tree's leaves, unchanged: a slot names its first ball and its count in [`super::Bvh::balls`].
//! The same lanes test four of a leaf's balls at once (`trace::lanes`).

use super::BvhNode;
use crate::geometry::{Aabb, Ray};
use crate::model::{Ball, Ellipsoid};
use glam::{Mat4, Vec3, Vec4};

/// Children per wide node.
pub const WIDTH: usize = 4;

/// A child of a wide node (or the root): a wide node, or a leaf of the binary tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Slot {
    /// Interior: the wide node's index. Leaf: its first ball in `balls`.
    pub first: u32,
    /// 0 for a wide node; for a leaf its ball count (≥ 1).
    pub count: u32,
}

impl Slot {
    /// The tree's root (wide node 0).
    pub const ROOT: Slot = Slot { first: 0, count: 0 };

    /// True for a leaf.
    #[inline]
    pub fn is_leaf(self) -> bool {
        self.count != 0
    }
}

/// Up to four children: their boxes per axis (lane k is child k), and what each is.
///
/// 128 bytes, two cache lines: the six corner vectors, then the children.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct WideNode {
    /// Lower corners: x, y and z of the four children.
    pub lower: [Vec4; 3],
    /// Upper corners.
    pub upper: [Vec4; 3],
    /// Interior child: its wide node. Leaf child: its first ball.
    pub first: [u32; WIDTH],
    /// 0 for an interior child, else the leaf's ball count.
    pub count: [u16; WIDTH],
    /// Bit k set when child k exists.
    pub valid: u32,
    /// Bit k set when child k is a leaf (`count[k] != 0`, kept as a mask for the traversal).
    pub leaves: u32,
}

impl WideNode {
    const EMPTY: WideNode = WideNode {
        lower: [Vec4::ZERO; 3],
        upper: [Vec4::ZERO; 3],
        first: [0; WIDTH],
        count: [0; WIDTH],
        valid: 0,
        leaves: 0,
    };

    /// Child `k`.
    #[inline]
    pub fn slot(&self, k: usize) -> Slot {
        Slot {
            first: self.first[k],
            count: u32::from(self.count[k]),
        }
    }

    /// Child `k`'s box.
    pub fn bounds(&self, k: usize) -> Aabb {
        let corner = |c: &[Vec4; 3]| Vec3::new(c[0][k], c[1][k], c[2][k]);
        Aabb::new(corner(&self.lower), corner(&self.upper))
    }

    /// The children `ray` enters inside `[t_min, t_max]` (bit k for child k) and where it enters
    /// each: the slab test of [`Aabb::ray_interval`] in four lanes, the same arithmetic per lane.
    #[inline]
    pub fn entries(&self, ray: &RayLanes, t_min: f32, t_max: f32) -> (u32, Vec4) {
        let (entered, enter) = slab_entries(&self.lower, &self.upper, ray, t_min, t_max);
        (entered & self.valid, enter)
    }

    /// The children whose boxes hold `p` (bit k for child k).
    #[inline]
    pub fn holding(&self, p: Vec3) -> u32 {
        let inside = |axis: usize, v: f32| {
            let v = Vec4::splat(v);
            self.lower[axis].cmple(v) & v.cmple(self.upper[axis])
        };
        (inside(0, p.x) & inside(1, p.y) & inside(2, p.z)).bitmask() & self.valid
    }
}

/// The slab test of [`Aabb::ray_interval`] in four lanes on the boxes with corners `lower` and
/// `upper` (per axis): the lanes `ray` enters inside `[t_min, t_max]` and where it enters each.
#[inline]
pub(crate) fn slab_entries(
    lower: &[Vec4; 3],
    upper: &[Vec4; 3],
    ray: &RayLanes,
    t_min: f32,
    t_max: f32,
) -> (u32, Vec4) {
    let t0x = (lower[0] - ray.origin[0]) * ray.inv_direction[0];
    let t1x = (upper[0] - ray.origin[0]) * ray.inv_direction[0];
    let t0y = (lower[1] - ray.origin[1]) * ray.inv_direction[1];
    let t1y = (upper[1] - ray.origin[1]) * ray.inv_direction[1];
    let t0z = (lower[2] - ray.origin[2]) * ray.inv_direction[2];
    let t1z = (upper[2] - ray.origin[2]) * ray.inv_direction[2];
    let enter = t0x
        .min(t1x)
        .max(t0y.min(t1y))
        .max(t0z.min(t1z))
        .max(Vec4::splat(t_min));
    let exit = t0x
        .max(t1x)
        .min(t0y.max(t1y))
        .min(t0z.max(t1z))
        .min(Vec4::splat(t_max));
    (enter.cmple(exit).bitmask(), enter)
}

/// A ray's origin and reciprocal direction, each component splat over four lanes.
#[derive(Clone, Copy, Debug)]
pub struct RayLanes {
    pub(crate) origin: [Vec4; 3],
    pub(crate) inv_direction: [Vec4; 3],
    pub(crate) direction: [Vec4; 3],
}

impl RayLanes {
    /// The lanes of `ray`.
    #[inline]
    pub fn new(ray: &Ray) -> RayLanes {
        let splat = |v: glam::Vec3A| [Vec4::splat(v.x), Vec4::splat(v.y), Vec4::splat(v.z)];
        RayLanes {
            origin: splat(ray.origin_simd),
            inv_direction: splat(ray.inv_direction),
            direction: splat(ray.direction_simd),
        }
    }
}

/// The centers and support radii of `balls` (1 to 4) in lanes: rows x, y, z and radius. Each
/// ball's first 16 bytes are (center, support radius): four aligned loads and a transpose (a
/// missing ball repeats the last, for the caller to mask off).
#[inline]
pub(crate) fn center_lanes(balls: &[Ball]) -> Mat4 {
    let n = balls.len();
    let column = |j: usize| -> Vec4 {
        let halves: &[Vec4; 2] = bytemuck::cast_ref(&balls[j.min(n - 1)]);
        halves[0]
    };
    Mat4::from_cols(column(0), column(1), column(2), column(3)).transpose()
}

/// Four of a leaf's ellipsoids as the CPU's leaf test reads them, lane j for ball j: the
/// centers' coordinates, the maps' nine entries, one vector each, and the strengths. Laid out
/// once a frame, with the wide tree, so the test loads twelve vectors and never reads the balls
/// or transposes at a leaf visit (docs/performance.md gives what that saves). A chunk of fewer
/// than four balls repeats its last one.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct EllipsoidChunk {
    /// The centers' x, y and z, one vector each.
    pub(crate) center: [Vec4; 3],
    /// The maps' nine entries, row after row, one vector each.
    pub(crate) to_unit: [Vec4; 9],
    strength: [f32; 4],
}

// The size that docs/design.md and [`EllipsoidLanes`] state.
const _: () = assert!(std::mem::size_of::<EllipsoidChunk>() == 208);

impl EllipsoidChunk {
    /// The chunk of `balls` (1 to 4) and their maps `shapes`.
    pub fn new(balls: &[Ball], shapes: &[Ellipsoid]) -> EllipsoidChunk {
        debug_assert!((1..=4).contains(&balls.len()) && shapes.len() == balls.len());
        let lane = |j: usize| j.min(balls.len() - 1);
        let rows = center_lanes(balls);
        let center = [rows.x_axis, rows.y_axis, rows.z_axis];
        let entries = |j: usize| -> [f32; 9] { bytemuck::cast(shapes[lane(j)].to_unit) };
        let to_unit = [0, 1, 2, 3, 4, 5, 6, 7, 8]
            .map(|e| Vec4::from_array([0, 1, 2, 3].map(|j| entries(j)[e])));
        let strength = [0, 1, 2, 3].map(|j| balls[lane(j)].strength);
        EllipsoidChunk {
            center,
            to_unit,
            strength,
        }
    }

    /// Ball `j`'s strength.
    #[inline]
    pub fn strength(&self, j: usize) -> f32 {
        self.strength[j]
    }

    /// The lanes among the first `n` whose supports hold `p` (bit j for ball j): the scalar
    /// [`Ellipsoid::q`] below one, in the same order of operations.
    #[inline]
    pub fn holding(&self, p: Vec3, n: usize) -> u32 {
        self.holding_around(p, n, &self.center)
    }

    /// [`EllipsoidChunk::holding`] with the centers moved by `shift` (per axis).
    #[inline]
    pub fn holding_shifted(&self, p: Vec3, n: usize, shift: [Vec4; 3]) -> u32 {
        self.holding_around(p, n, &self.centers_shifted(shift))
    }

    /// The centers moved by `shift`, per axis.
    #[inline]
    pub(crate) fn centers_shifted(&self, shift: [Vec4; 3]) -> [Vec4; 3] {
        [0, 1, 2].map(|axis| self.center[axis] + shift[axis])
    }

    #[inline]
    fn holding_around(&self, p: Vec3, n: usize, center: &[Vec4; 3]) -> u32 {
        let [cx, cy, cz] = *center;
        let (ox, oy, oz) = (
            Vec4::splat(p.x) - cx,
            Vec4::splat(p.y) - cy,
            Vec4::splat(p.z) - cz,
        );
        let m = &self.to_unit;
        let row = |k: usize| m[3 * k] * ox + m[3 * k + 1] * oy + m[3 * k + 2] * oz;
        let (a, b, c) = (row(0), row(1), row(2));
        let q = a * a + b * b + c * c;
        q.cmplt(Vec4::ONE).bitmask() & ((1u32 << n) - 1)
    }
}

/// How far 1 to 4 balls of displacements `displacement` ([`super::Motion`]) have moved at
/// shutter time `time`, per axis in lanes (a missing ball repeats the last): the lanes' twin of
/// [`super::Bvh::center_at`], the same product and sum per lane.
#[inline]
pub(crate) fn shift_lanes(displacement: &[[f32; 4]], time: f32) -> [Vec4; 3] {
    let n = displacement.len();
    let d = |j: usize| Vec4::from_array(displacement[j.min(n - 1)]);
    let rows = Mat4::from_cols(d(0), d(1), d(2), d(3)).transpose();
    let time = Vec4::splat(time);
    [rows.x_axis * time, rows.y_axis * time, rows.z_axis * time]
}

/// Every leaf's ellipsoids in chunks of four ([`EllipsoidChunk`]), leaf after leaf: 208 bytes a
/// chunk and 4 bytes a ball.
#[derive(Clone, Debug, Default)]
pub struct EllipsoidLanes {
    /// At a leaf's first ball: the leaf's first chunk (elsewhere unused).
    first_chunk: Vec<u32>,
    chunks: Vec<EllipsoidChunk>,
}

impl EllipsoidLanes {
    /// The chunks of the leaves of `nodes` over `balls` with their maps `shapes`.
    pub fn new(nodes: &[BvhNode], balls: &[Ball], shapes: &[Ellipsoid]) -> EllipsoidLanes {
        let mut lanes = EllipsoidLanes {
            first_chunk: vec![0; balls.len()],
            chunks: Vec::with_capacity(balls.len() / 3 + 1),
        };
        for leaf in nodes.iter().filter(|node| node.is_leaf()) {
            let (first, count) = (leaf.first as usize, leaf.ball_count());
            lanes.first_chunk[first] = lanes.chunks.len() as u32;
            let (balls, shapes) = (&balls[first..first + count], &shapes[first..first + count]);
            for (four, maps) in balls.chunks(4).zip(shapes.chunks(4)) {
                lanes.chunks.push(EllipsoidChunk::new(four, maps));
            }
        }
        lanes
    }

    /// The chunks of the leaf of the `count` balls from `first`, each with its first ball's
    /// place in the leaf and its number of balls (1 to 4).
    #[inline]
    pub fn leaf(
        &self,
        first: usize,
        count: usize,
    ) -> impl Iterator<Item = (usize, usize, &EllipsoidChunk)> {
        let chunks = &self.chunks[self.first_chunk[first] as usize..];
        (0..count)
            .step_by(4)
            .zip(chunks)
            .map(move |(at, chunk)| (at, (count - at).min(4), chunk))
    }

    fn bytes(&self) -> usize {
        std::mem::size_of_val(self.first_chunk.as_slice())
            + std::mem::size_of_val(self.chunks.as_slice())
    }
}

/// The wide tree of a [`super::Bvh`], collapsed once: by the CPU build (and timed there), or on
/// first use for a tree that came from elsewhere (the GPU's build), so that a tree only the GPU
/// traces never pays for it.
#[derive(Clone, Debug, Default)]
pub struct WideTree {
    /// The wide nodes, collapsed from the binary ones.
    nodes: std::sync::OnceLock<Vec<WideNode>>,
    /// The leaves' ellipsoids in chunks (frames with ellipsoids only).
    ellipsoids: std::sync::OnceLock<EllipsoidLanes>,
}

impl WideTree {
    /// The tree of wide nodes collapsed already.
    pub(crate) fn collapsed(nodes: Vec<WideNode>) -> WideTree {
        WideTree {
            nodes: std::sync::OnceLock::from(nodes),
            ellipsoids: Default::default(),
        }
    }

    /// The wide nodes of the binary tree `nodes`, collapsing them on the first call.
    #[inline]
    pub fn get(&self, nodes: &[BvhNode]) -> &[WideNode] {
        self.nodes.get_or_init(|| collapse(nodes))
    }

    /// The leaves' ellipsoids in lanes, laid out on the first call.
    #[inline]
    pub fn ellipsoids(
        &self,
        nodes: &[BvhNode],
        balls: &[Ball],
        shapes: &[Ellipsoid],
    ) -> &EllipsoidLanes {
        self.ellipsoids
            .get_or_init(|| EllipsoidLanes::new(nodes, balls, shapes))
    }

    /// Bytes of the wide nodes and the ellipsoids' lanes, once laid out.
    pub fn bytes(&self) -> usize {
        self.nodes
            .get()
            .map_or(0, |w| std::mem::size_of_val(w.as_slice()))
            + self.ellipsoids.get().map_or(0, EllipsoidLanes::bytes)
    }
}

/// The 4-wide tree of the binary tree `nodes` (depth-first, root at 0): wide node 0 is the root.
/// Each wide node takes its binary node's two children and, while it has fewer than four, opens
/// the interior child of the largest surface area (the greedy collapse of Embree and tinybvh).
/// A tree whose root is a leaf becomes one wide node with that one child.
pub fn collapse(nodes: &[BvhNode]) -> Vec<WideNode> {
    let mut wide = Vec::with_capacity(nodes.len() / 3 + 1);
    if !nodes.is_empty() {
        collapse_into(nodes, 0, &mut wide, None);
    }
    wide
}

/// [`collapse`], and for each wide node the binary nodes that are its children (lane k for
/// child k), so that the motion's boxes can be laid out beside it ([`super::motion`]).
pub(crate) fn collapse_recording(nodes: &[BvhNode]) -> (Vec<WideNode>, Vec<[u32; WIDTH]>) {
    let mut wide = Vec::with_capacity(nodes.len() / 3 + 1);
    let mut children = Vec::with_capacity(nodes.len() / 3 + 1);
    if !nodes.is_empty() {
        collapse_into(nodes, 0, &mut wide, Some(&mut children));
    }
    (wide, children)
}

/// Appends the wide node of binary node `index` and its subtree (and its children to
/// `record`); returns its index.
fn collapse_into(
    nodes: &[BvhNode],
    index: u32,
    wide: &mut Vec<WideNode>,
    mut record: Option<&mut Vec<[u32; WIDTH]>>,
) -> u32 {
    let at = wide.len();
    wide.push(WideNode::EMPTY);
    if let Some(record) = record.as_deref_mut() {
        record.push([0; WIDTH]);
    }
    let node = &nodes[index as usize];
    let mut children = [index; WIDTH];
    let mut n = 1;
    if !node.is_leaf() {
        children[0] = index + 1;
        children[1] = node.first;
        n = 2;
        while n < WIDTH {
            let widest = (0..n)
                .filter(|&k| !nodes[children[k] as usize].is_leaf())
                .max_by(|&a, &b| {
                    let area = |k: usize| nodes[children[k] as usize].bounds().surface_area();
                    area(a).total_cmp(&area(b))
                });
            let Some(k) = widest else { break };
            let opened = &nodes[children[k] as usize];
            children[n] = opened.first;
            children[k] += 1;
            n += 1;
        }
    }
    if let Some(record) = record.as_deref_mut() {
        record[at] = children;
    }
    let mut built = WideNode::EMPTY;
    for (k, &child) in children[..n].iter().enumerate() {
        let c = &nodes[child as usize];
        for axis in 0..3 {
            built.lower[axis][k] = c.bounds_min[axis];
            built.upper[axis][k] = c.bounds_max[axis];
        }
        if c.is_leaf() {
            built.first[k] = c.first;
            built.count[k] = c.count as u16;
            built.leaves |= 1 << k;
        } else {
            built.first[k] = collapse_into(nodes, child, wide, record.as_deref_mut());
        }
        built.valid |= 1 << k;
    }
    wide[at] = built;
    at as u32
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bvh::{build, BuildParams};
    use crate::kernel::Kernel;
    use crate::random::SplitMix64;

    /// `n` seeded spheres in a 6-unit cube, supports 0.05 to 0.6 (the lanes' tests share them).
    pub(crate) fn random_balls(rng: &mut SplitMix64, n: usize) -> Vec<Ball> {
        (0..n)
            .map(|_| {
                let c = Vec3::new(
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                );
                Ball::new(c, rng.range(0.05, 0.6), 1.0)
            })
            .collect()
    }

    /// Every binary leaf appears once among the wide slots, with its box, and every wide
    /// node's box holds its children's.
    #[test]
    fn the_collapse_keeps_every_leaf_and_box() {
        let mut rng = SplitMix64(3);
        for n in [1, 2, 5, 13, 200, 3000] {
            let balls = random_balls(&mut rng, n);
            let bvh = build(balls.clone(), Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
            let wide = collapse(&bvh.nodes);
            let mut leaves: Vec<(u32, u32, [f32; 6])> = Vec::new();
            let mut stack = vec![0u32];
            let mut visited = 0;
            while let Some(index) = stack.pop() {
                visited += 1;
                let node = &wide[index as usize];
                assert!(node.valid != 0 && node.valid < 1 << WIDTH);
                for k in 0..WIDTH {
                    if node.valid & (1 << k) == 0 {
                        continue;
                    }
                    let slot = node.slot(k);
                    let b = node.bounds(k);
                    if slot.is_leaf() {
                        let (lo, hi) = (b.min, b.max);
                        leaves.push((slot.first, slot.count, [lo.x, lo.y, lo.z, hi.x, hi.y, hi.z]));
                    } else {
                        let child = &wide[slot.first as usize];
                        for j in 0..WIDTH {
                            if child.valid & (1 << j) != 0 {
                                let cb = child.bounds(j);
                                assert!(b.min.cmple(cb.min).all());
                                assert!(cb.max.cmple(b.max).all());
                            }
                        }
                        stack.push(slot.first);
                    }
                }
            }
            assert_eq!(visited, wide.len(), "{n} balls: every wide node is reached");
            let mut expected: Vec<(u32, u32, [f32; 6])> = bvh
                .nodes
                .iter()
                .filter(|node| node.is_leaf())
                .map(|node| {
                    let (lo, hi) = (node.bounds_min, node.bounds_max);
                    (
                        node.first,
                        node.count,
                        [lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]],
                    )
                })
                .collect();
            expected.sort_by_key(|l| l.0);
            leaves.sort_by_key(|l| l.0);
            assert_eq!(leaves, expected, "{n} balls");
            if n > 200 {
                // Every wide node but the root is a slot, as is every leaf.
                let slots = (wide.len() - 1 + leaves.len()) as f64;
                let per_node = slots / wide.len() as f64;
                assert!(per_node > 2.8, "{n} balls: {per_node} children per node");
            }
        }
    }

    /// The four-lane slab test gives, per child, what the scalar test gives on its box.
    #[test]
    fn the_lane_box_test_equals_the_box_test() {
        let mut rng = SplitMix64(5);
        let balls = random_balls(&mut rng, 400);
        let bvh = build(balls.clone(), Kernel::Wyvill, 0.5, &BuildParams::fast()).unwrap();
        let wide = collapse(&bvh.nodes);
        for round in 0..300 {
            let origin = Vec3::new(
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
            );
            let mut towards = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            if round % 7 == 0 {
                towards.y = 0.0;
            }
            let ray = Ray::new(origin, towards);
            let lanes = RayLanes::new(&ray);
            for node in &wide {
                let (hits, enter) = node.entries(&lanes, 0.25, 9.0);
                for k in 0..WIDTH {
                    if node.valid & (1 << k) == 0 {
                        assert_eq!(hits & (1 << k), 0);
                        continue;
                    }
                    let expected = node.bounds(k).ray_interval(&ray, 0.25, 9.0);
                    let got = (hits & (1 << k) != 0).then(|| enter[k]);
                    assert_eq!(got, expected.map(|e| e.0), "round {round} child {k}");
                }
                let p = origin + towards;
                for k in 0..WIDTH {
                    let holds = node.holding(p) & (1 << k) != 0;
                    let valid = node.valid & (1 << k) != 0;
                    assert_eq!(holds, valid && node.bounds(k).contains(p));
                }
            }
        }
    }
}
