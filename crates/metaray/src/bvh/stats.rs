//! What a build produced, measured after the fact from the flat arrays.

use super::BvhNode;
use crate::model::Ball;

/// Counts, quality and timings of one build.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BuildStats {
    /// Balls in the scene.
    pub balls: usize,
    /// Nodes, interior and leaf.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Deepest leaf (the root is depth 0).
    pub depth: usize,
    /// SAH cost with unit traversal and per-ball costs, relative to the root's area.
    pub sah_cost: f64,
    /// Bytes of the flat arrays (nodes, leaf references, balls).
    pub bytes: usize,
    /// Milliseconds computing support boxes and the scene box.
    pub prepare_ms: f64,
    /// Milliseconds in the recursion (binning and partitioning).
    pub build_ms: f64,
    /// Milliseconds splicing the parallel parts into the flat array.
    pub flatten_ms: f64,
    /// Milliseconds collapsing the binary tree into the CPU tracer's wide tree.
    pub collapse_ms: f64,
    /// True when the GPU built the tree (`metaray-gpu`'s build), false for the CPU's.
    pub on_device: bool,
}

impl BuildStats {
    /// Total build milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.prepare_ms + self.build_ms + self.flatten_ms + self.collapse_ms
    }

    /// The counts and quality of a built tree's `nodes` over `balls` balls, with the build's
    /// milliseconds `[prepare, build, flatten]` (any builder's, the device's included).
    pub fn measure(nodes: &[BvhNode], balls: usize, ms: [f64; 3]) -> BuildStats {
        let mut stats = BuildStats {
            balls,
            nodes: nodes.len(),
            // Nodes, one 4-byte reference per ball, and the balls.
            bytes: std::mem::size_of_val(nodes) + balls * (4 + std::mem::size_of::<Ball>()),
            prepare_ms: ms[0],
            build_ms: ms[1],
            flatten_ms: ms[2],
            ..BuildStats::default()
        };
        if nodes.is_empty() {
            return stats;
        }
        let root_area = nodes[0].bounds().surface_area().max(f32::MIN_POSITIVE) as f64;
        let mut stack = vec![(0usize, 0usize)];
        while let Some((index, depth)) = stack.pop() {
            let node = &nodes[index];
            let relative_area = node.bounds().surface_area() as f64 / root_area;
            stats.depth = stats.depth.max(depth);
            if node.is_leaf() {
                stats.leaves += 1;
                stats.sah_cost += relative_area * node.ball_count() as f64;
            } else {
                stats.sah_cost += relative_area;
                stack.push((index + 1, depth + 1));
                stack.push((node.first as usize, depth + 1));
            }
        }
        stats
    }
}
