//! Structural checks of a built BVH, used by the tests on every random scene.

use super::{Bvh, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::geometry::Aabb;

/// Checks that the leaves hold every ball once, in order (leaf after leaf, `input_index` a
/// permutation), children lie inside their parents, leaf boxes hold their balls' supports, and
/// the depth is bounded.
/// Returns a description of the first violation.
pub fn validate(bvh: &Bvh) -> Result<(), String> {
    if bvh.input_index.len() != bvh.balls.len() {
        return Err(format!(
            "{} input indices for {} balls",
            bvh.input_index.len(),
            bvh.balls.len()
        ));
    }
    if !bvh.shapes.is_empty() && bvh.shapes.len() != bvh.balls.len() {
        return Err(format!(
            "{} ellipsoid maps for {} balls",
            bvh.shapes.len(),
            bvh.balls.len()
        ));
    }
    let mut seen = vec![false; bvh.balls.len()];
    for &i in &bvh.input_index {
        match seen.get_mut(i as usize) {
            Some(s) if !*s => *s = true,
            _ => return Err(format!("input index {i} repeated or out of range")),
        }
    }
    // The next ball a leaf must start at, in depth-first order.
    let mut next_ball = 0usize;
    if bvh.nodes.is_empty() {
        return if bvh.balls.is_empty() {
            Ok(())
        } else {
            Err("no nodes but balls".into())
        };
    }
    let mut stack = vec![(0usize, 0usize, None::<Aabb>)];
    let mut visited = 0;
    while let Some((index, depth, parent_bounds)) = stack.pop() {
        visited += 1;
        let node = bvh
            .nodes
            .get(index)
            .ok_or(format!("node index {index} out of range"))?;
        let bounds = node.bounds();
        if depth >= MAX_DEPTH {
            return Err(format!("node {index} at depth {depth} ≥ {MAX_DEPTH}"));
        }
        if let Some(parent) = parent_bounds {
            if !parent.contains_box(&bounds) {
                return Err(format!("node {index} sticks out of its parent"));
            }
        }
        if node.is_leaf() {
            let count = node.ball_count();
            if count == 0 || count > MAX_LEAF_SIZE {
                return Err(format!("leaf {index} has {count} balls"));
            }
            if node.first as usize != next_ball || next_ball + count > bvh.balls.len() {
                return Err(format!(
                    "leaf {index} starts at ball {} instead of {next_ball} (or runs past the end)",
                    node.first
                ));
            }
            next_ball += count;
            for (k, ball) in bvh.leaf_balls(node).iter().enumerate() {
                let support = match bvh.shapes.get(node.first as usize + k) {
                    Some(shape) => {
                        let half = shape.half_extents();
                        Aabb::new(ball.center() - half, ball.center() + half)
                    }
                    None => Aabb::around_sphere(ball.center(), ball.support_radius),
                };
                if !bounds.contains_box(&support) {
                    return Err(format!(
                        "leaf {index} box misses the support of its ball {k}"
                    ));
                }
            }
        } else {
            if node.first as usize <= index + 1 {
                return Err(format!(
                    "interior node {index} has right child {}",
                    node.first
                ));
            }
            // Left child last, so it is checked first: leaves come in ball order.
            stack.push((node.first as usize, depth + 1, Some(bounds)));
            stack.push((index + 1, depth + 1, Some(bounds)));
        }
    }
    if visited != bvh.nodes.len() {
        return Err(format!(
            "{} nodes stored but {visited} reachable",
            bvh.nodes.len()
        ));
    }
    if next_ball != bvh.balls.len() {
        return Err(format!(
            "the leaves hold {next_ball} of {} balls",
            bvh.balls.len()
        ));
    }
    Ok(())
}
