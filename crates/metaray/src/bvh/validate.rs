//! Structural checks of a built BVH, used by the tests on every random scene.

use super::{Bvh, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::geometry::Aabb;

/// Checks that every ball is in exactly one leaf, children lie inside their parents, leaf boxes
/// hold their balls' supports, references are in range, and the depth is bounded.
/// Returns a description of the first violation.
pub fn validate(bvh: &Bvh) -> Result<(), String> {
    let mut owner = vec![u32::MAX; bvh.balls.len()];
    if bvh.leaf_refs.len() != bvh.balls.len() {
        return Err(format!(
            "{} references for {} balls",
            bvh.leaf_refs.len(),
            bvh.balls.len()
        ));
    }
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
            if node.first as usize + count > bvh.leaf_refs.len() {
                return Err(format!("leaf {index} references past the end"));
            }
            for &ball_index in bvh.leaf_balls(node) {
                let ball = bvh
                    .balls
                    .get(ball_index as usize)
                    .ok_or(format!("leaf {index} reference {ball_index} out of range"))?;
                if owner[ball_index as usize] != u32::MAX {
                    return Err(format!(
                        "ball {ball_index} in leaves {} and {index}",
                        owner[ball_index as usize]
                    ));
                }
                owner[ball_index as usize] = index as u32;
                if !bounds.contains_box(&Aabb::around_sphere(ball.center(), ball.support_radius)) {
                    return Err(format!(
                        "leaf {index} box misses the support of ball {ball_index}"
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
            stack.push((index + 1, depth + 1, Some(bounds)));
            stack.push((node.first as usize, depth + 1, Some(bounds)));
        }
    }
    if visited != bvh.nodes.len() {
        return Err(format!(
            "{} nodes stored but {visited} reachable",
            bvh.nodes.len()
        ));
    }
    if let Some(orphan) = owner.iter().position(|&o| o == u32::MAX) {
        return Err(format!("ball {orphan} is in no leaf"));
    }
    Ok(())
}
