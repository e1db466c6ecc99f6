//! What a build produced, measured after the fact from the flat arrays.

use super::BvhNode;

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
    /// Own references (equals `balls`).
    pub own_refs: usize,
    /// Duplicated references.
    pub duplicate_refs: usize,
    /// (own + duplicates) / own: how many leaves hold a ball on average.
    pub duplication_factor: f64,
    /// SAH cost with unit traversal and per-reference costs, relative to the root's area.
    pub sah_cost: f64,
    /// Bytes of the flat arrays (nodes, leaf references and masks, balls).
    pub bytes: usize,
    /// Milliseconds computing support boxes and the scene box.
    pub prepare_ms: f64,
    /// Milliseconds in the recursion (splits, candidate lists, duplicate tests).
    pub build_ms: f64,
    /// Milliseconds splicing the parallel parts into the flat array.
    pub flatten_ms: f64,
}

impl BuildStats {
    /// Total build milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.prepare_ms + self.build_ms + self.flatten_ms
    }

    pub(crate) fn measure(
        nodes: &[BvhNode],
        refs: &[u32],
        balls: usize,
        ms: [f64; 3],
    ) -> BuildStats {
        let mut stats = BuildStats {
            balls,
            nodes: nodes.len(),
            // Nodes, references with their 16-bit overlap masks, and balls.
            // 4 B index + 2 B mask + a 32 B block per 8 references.
            bytes: std::mem::size_of_val(nodes) + refs.len() * 10 + balls * 32,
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
                stats.own_refs += node.own_count();
                stats.duplicate_refs += node.duplicate_count();
                stats.sah_cost +=
                    relative_area * (node.own_count() + node.duplicate_count()) as f64;
            } else {
                stats.sah_cost += relative_area;
                stack.push((index + 1, depth + 1));
                stack.push((node.first as usize, depth + 1));
            }
        }
        stats.duplication_factor =
            (stats.own_refs + stats.duplicate_refs) as f64 / stats.own_refs.max(1) as f64;
        stats
    }
}
