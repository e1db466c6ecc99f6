//! Balls that move over the shutter: the tree of a motion-blurred frame.
//!
//! Each ball moves on a straight line while the shutter is open. Its stored center
//! ([`Bvh::balls`]) is where it is at the shutter's centre; at shutter time τ ∈ [−½, ½]
//! ([`crate::geometry::Ray::time`]) it is at `center + τ·displacement`, and an ellipsoid keeps
//! its shape. The tree is built once a frame over the balls' motion (Embree's linear bounds):
//!
//! - Its topology is a plain SAH build over each ball's swept sphere (its support around the
//!   centre, grown by half its displacement), so balls that move far are split apart.
//! - Each node then bounds its balls' supports at the shutter's opening and at its closing
//!   ([`NodeEnds`]); a ray at τ tests the box interpolated between the two, which holds every
//!   ball below at τ (each support's box moves linearly, and a blend of two bounds bounds the
//!   blends). A fast ball so costs a ray the box it is in at the ray's time, not its whole swept
//!   path.
//! - The nodes' own boxes ([`BvhNode`]'s) are the union of both ends: conservative at any time,
//!   so a walk that knows no time (the proven grid, the counts) stays correct.

use super::wide::{slab_entries, RayLanes, WideNode, WIDTH};
use super::{Bvh, BvhNode};
use crate::error::{Error, Result};
use crate::geometry::Aabb;
use crate::model::{Ball, Ellipsoid};
use bytemuck::{Pod, Zeroable};
use glam::{Vec3, Vec4};

/// How a frame's balls move over the shutter, in the tree's order.
#[derive(Clone, Debug, Default)]
pub struct Motion {
    /// Each stored ball's displacement over the open shutter, in [`Bvh::balls`]' order (w = 0).
    pub displacement: Vec<[f32; 4]>,
    /// Each node's boxes at the shutter's opening and closing, in [`Bvh::nodes`]' order.
    pub ends: Vec<NodeEnds>,
    /// The wide nodes' boxes at both ends, in the wide tree's order.
    pub(crate) wide: Vec<WideEnds>,
}

/// A node's box at the shutter's opening (`open`) and closing (`close`), each as its lower and
/// upper corners (the fourth lanes unused): 64 bytes, for the GPU as they lie.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C, align(16))]
pub struct NodeEnds {
    /// Lower and upper corners when the shutter opens.
    pub open: [[f32; 4]; 2],
    /// Lower and upper corners when it closes.
    pub close: [[f32; 4]; 2],
}

impl NodeEnds {
    fn new(open: Aabb, close: Aabb) -> NodeEnds {
        let corners = |b: Aabb| [b.min.extend(0.0).to_array(), b.max.extend(0.0).to_array()];
        NodeEnds {
            open: corners(open),
            close: corners(close),
        }
    }

    fn corner(c: [f32; 4]) -> Vec3 {
        Vec3::new(c[0], c[1], c[2])
    }

    /// The box at the shutter's opening.
    pub fn open(&self) -> Aabb {
        Aabb::new(Self::corner(self.open[0]), Self::corner(self.open[1]))
    }

    /// The box at the shutter's closing.
    pub fn close(&self) -> Aabb {
        Aabb::new(Self::corner(self.close[0]), Self::corner(self.close[1]))
    }

    /// The box at shutter time `time` (in [−½, ½]), as the traversals interpolate it.
    pub fn at(&self, time: f32) -> Aabb {
        let s = time + 0.5;
        let (open, close) = (self.open(), self.close());
        Aabb {
            min: open.min + (close.min - open.min) * s,
            max: open.max + (close.max - open.max) * s,
        }
    }
}

/// A wide node's children's boxes at the shutter's opening and their change to its closing,
/// per axis in lanes as [`WideNode`] holds them.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct WideEnds {
    lower: [Vec4; 3],
    upper: [Vec4; 3],
    lower_change: [Vec4; 3],
    upper_change: [Vec4; 3],
}

impl WideEnds {
    /// The children's corners at shutter time `time`.
    #[inline]
    fn corners_at(&self, time: f32) -> ([Vec4; 3], [Vec4; 3]) {
        let s = Vec4::splat(time + 0.5);
        let at = |base: &[Vec4; 3], change: &[Vec4; 3]| {
            [0, 1, 2].map(|axis| base[axis] + change[axis] * s)
        };
        (
            at(&self.lower, &self.lower_change),
            at(&self.upper, &self.upper_change),
        )
    }

    /// [`WideNode::entries`] on the children's boxes at the ray's time.
    #[inline]
    pub(crate) fn entries(
        &self,
        valid: u32,
        ray: &RayLanes,
        time: f32,
        t_min: f32,
        t_max: f32,
    ) -> (u32, Vec4) {
        let (lower, upper) = self.corners_at(time);
        let (entered, enter) = slab_entries(&lower, &upper, ray, t_min, t_max);
        (entered & valid, enter)
    }

    /// [`WideNode::holding`] on the children's boxes at `time`.
    #[inline]
    pub(crate) fn holding(&self, valid: u32, p: Vec3, time: f32) -> u32 {
        let (lower, upper) = self.corners_at(time);
        let inside = |axis: usize, v: f32| {
            let v = Vec4::splat(v);
            lower[axis].cmple(v) & v.cmple(upper[axis])
        };
        (inside(0, p.x) & inside(1, p.y) & inside(2, p.z)).bitmask() & valid
    }
}

impl Motion {
    /// Ball `index`'s displacement over the shutter.
    #[inline]
    pub fn displacement(&self, index: usize) -> Vec3 {
        NodeEnds::corner(self.displacement[index])
    }

    /// The same motion with every box over its balls' whole swept paths at every time: the
    /// boxes a tree without linear bounds has, the baseline the interpolated boxes improve on
    /// (for benchmarks; the hits are the same).
    pub fn swept(&self) -> Motion {
        let union = |e: &NodeEnds| {
            let swept = e.open().union(&e.close());
            NodeEnds::new(swept, swept)
        };
        let wide = self
            .wide
            .iter()
            .map(|w| {
                let (lower_open, upper_open) = w.corners_at(-0.5);
                let (lower_close, upper_close) = w.corners_at(0.5);
                let lower = [0, 1, 2].map(|axis| lower_open[axis].min(lower_close[axis]));
                let upper = [0, 1, 2].map(|axis| upper_open[axis].max(upper_close[axis]));
                WideEnds {
                    lower,
                    upper,
                    lower_change: [Vec4::ZERO; 3],
                    upper_change: [Vec4::ZERO; 3],
                }
            })
            .collect();
        Motion {
            displacement: self.displacement.clone(),
            ends: self.ends.iter().map(union).collect(),
            wide,
        }
    }

    /// Bytes of its arrays.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.displacement.as_slice())
            + std::mem::size_of_val(self.ends.as_slice())
            + std::mem::size_of_val(self.wide.as_slice())
    }
}

/// The support's box of `ball` (through `shape` when it has one) around `center`.
fn support_box(ball: &Ball, shape: Option<&Ellipsoid>, center: Vec3) -> Aabb {
    match shape {
        Some(shape) => {
            let half = shape.half_extents();
            Aabb::new(center - half, center + half)
        }
        None => Aabb::around_sphere(center, ball.support_radius),
    }
}

/// Refuses displacements that are not one finite vector per ball, naming the first bad one.
pub fn validate_displacements(balls: &[Ball], displacement: &[Vec3]) -> Result<()> {
    if displacement.len() != balls.len() {
        return Err(Error::InvalidParameter {
            name: "velocities".into(),
            value: displacement.len().to_string(),
            reason: format!("there must be one per ball ({} balls)", balls.len()),
        });
    }
    if let Some(i) = displacement.iter().position(|d| !d.is_finite()) {
        return Err(Error::InvalidParameter {
            name: "velocities".into(),
            value: format!("{}", displacement[i]),
            reason: format!("ball {i}'s velocity is not finite"),
        });
    }
    Ok(())
}

/// Builds the tree of `balls` (at the shutter's centre) moving by `displacement` over the
/// shutter, with their maps `shapes` (empty: spheres); see the module documentation.
pub fn build_moving(
    balls: Vec<Ball>,
    shapes: Vec<Ellipsoid>,
    displacement: Vec<Vec3>,
    kernel: crate::kernel::Kernel,
    threshold: f32,
    params: &super::BuildParams,
) -> Result<Bvh> {
    validate_displacements(&balls, &displacement)?;
    crate::model::validate_shapes(&balls, &shapes)?;
    // The topology: the swept spheres' tree.
    let swept: Vec<Ball> = balls
        .iter()
        .zip(&displacement)
        .map(|(b, d)| Ball {
            support_radius: b.support_radius + 0.5 * d.length(),
            ..*b
        })
        .collect();
    let mut bvh = super::build(swept, kernel, threshold, params)?;
    let motion_start = std::time::Instant::now();
    bvh.balls = bvh.input_index.iter().map(|&i| balls[i as usize]).collect();
    if !shapes.is_empty() {
        bvh.shapes = bvh
            .input_index
            .iter()
            .map(|&i| shapes[i as usize])
            .collect();
    }
    let moved: Vec<Vec3> = bvh
        .input_index
        .iter()
        .map(|&i| displacement[i as usize])
        .collect();
    // Rounding in the interpolation of a box and of a center is a few ulps of the coordinates;
    // the end boxes grow by far more, so that a box at any time holds its balls' supports.
    let magnitude = bvh
        .balls
        .iter()
        .zip(&moved)
        .map(|(b, d)| b.center().abs().max_element() + d.abs().max_element() + b.support_radius)
        .fold(0.0f32, f32::max);
    let pad = Vec3::splat(64.0 * f32::EPSILON * magnitude);
    let grown = |b: Aabb| Aabb::new(b.lower() - pad, b.upper() + pad);
    let mut ends = vec![NodeEnds::zeroed(); bvh.nodes.len()];
    let nodes = &mut bvh.nodes;
    for index in (0..nodes.len()).rev() {
        let node = nodes[index];
        let (open, close) = if node.is_leaf() {
            let first = node.first as usize;
            (first..first + node.ball_count()).fold((Aabb::EMPTY, Aabb::EMPTY), |(o, c), k| {
                let ball = &bvh.balls[k];
                let shape = bvh.shapes.get(k);
                let half = 0.5 * moved[k];
                (
                    o.union(&support_box(ball, shape, ball.center() - half)),
                    c.union(&support_box(ball, shape, ball.center() + half)),
                )
            })
        } else {
            let (left, right) = (&ends[index + 1], &ends[node.first as usize]);
            (
                left.open().union(&right.open()),
                left.close().union(&right.close()),
            )
        };
        let (open, close) = if node.is_leaf() {
            (grown(open), grown(close))
        } else {
            (open, close)
        };
        ends[index] = NodeEnds::new(open, close);
        let swept = open.union(&close);
        nodes[index].bounds_min = swept.min.to_array();
        nodes[index].bounds_max = swept.max.to_array();
    }
    bvh.bounds = bvh.nodes.first().map_or(Aabb::EMPTY, BvhNode::bounds);
    // The wide tree again, over the real boxes, and its ends beside it.
    let (wide, children) = super::wide::collapse_recording(&bvh.nodes);
    let wide_ends = wide
        .iter()
        .zip(&children)
        .map(|(node, children)| wide_ends(node, children, &ends))
        .collect();
    bvh.wide = super::wide::WideTree::collapsed(wide);
    if !bvh.shapes.is_empty() {
        bvh.ellipsoid_lanes();
    }
    bvh.motion = Some(Motion {
        displacement: moved.iter().map(|d| d.extend(0.0).to_array()).collect(),
        ends,
        wide: wide_ends,
    });
    bvh.stats.collapse_ms += motion_start.elapsed().as_secs_f64() * 1e3;
    bvh.stats.bytes += bvh.motion.as_ref().map_or(0, Motion::bytes);
    Ok(bvh)
}

/// The ends of the wide node whose children are the binary nodes `children`.
fn wide_ends(node: &WideNode, children: &[u32; WIDTH], ends: &[NodeEnds]) -> WideEnds {
    let mut out = WideEnds {
        lower: [Vec4::ZERO; 3],
        upper: [Vec4::ZERO; 3],
        lower_change: [Vec4::ZERO; 3],
        upper_change: [Vec4::ZERO; 3],
    };
    for (k, &child) in children.iter().enumerate() {
        if node.valid & (1 << k) == 0 {
            continue;
        }
        let e = &ends[child as usize];
        for axis in 0..3 {
            out.lower[axis][k] = e.open[0][axis];
            out.upper[axis][k] = e.open[1][axis];
            out.lower_change[axis][k] = e.close[0][axis] - e.open[0][axis];
            out.upper_change[axis][k] = e.close[1][axis] - e.open[1][axis];
        }
    }
    out
}
