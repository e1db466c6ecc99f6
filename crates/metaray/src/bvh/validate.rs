//! Structural checks of a built BVH, used by the tests on every random scene.

use super::{Bvh, BLOCK_SIZE, MAX_DEPTH, MAX_LEAF_SIZE};
use crate::geometry::Aabb;

/// Checks that every ball is owned by exactly one leaf, children lie inside their parents, leaf
/// boxes hold their own supports, references are in range, and the depth is bounded.
/// Returns a description of the first violation.
pub fn validate(bvh: &Bvh) -> Result<(), String> {
    let mut owner = vec![u32::MAX; bvh.balls.len()];
    if bvh.leaf_masks.len() != bvh.leaf_refs.len() {
        return Err(format!(
            "{} masks for {} references",
            bvh.leaf_masks.len(),
            bvh.leaf_refs.len()
        ));
    }
    if bvh.leaf_refs.len() % BLOCK_SIZE != 0
        || bvh.leaf_blocks.len() != bvh.leaf_refs.len() / BLOCK_SIZE
    {
        return Err(format!(
            "{} blocks for {} references",
            bvh.leaf_blocks.len(),
            bvh.leaf_refs.len()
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
            let own = node.own_count();
            if own == 0 || own > MAX_LEAF_SIZE {
                return Err(format!("leaf {index} has {own} own balls"));
            }
            let end = node.first as usize + own + node.duplicate_count();
            if end > bvh.leaf_refs.len() {
                return Err(format!("leaf {index} references past the end"));
            }
            let own_refs = bvh.own_refs(node);
            for &ball_index in own_refs {
                let ball = bvh
                    .balls
                    .get(ball_index as usize)
                    .ok_or("ball index out of range")?;
                if owner[ball_index as usize] != u32::MAX {
                    return Err(format!(
                        "ball {ball_index} owned by leaves {} and {index}",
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
            let masks = bvh.all_masks(node);
            for (k, (&ball_index, &mask)) in bvh.all_refs(node).iter().zip(masks).enumerate() {
                let ball = bvh
                    .balls
                    .get(ball_index as usize)
                    .ok_or(format!("leaf {index} reference {ball_index} out of range"))?;
                if k < own {
                    if mask != 1 << k {
                        return Err(format!(
                            "leaf {index} own ball {ball_index} has mask {mask:#x}"
                        ));
                    }
                    continue;
                }
                if own_refs.contains(&ball_index) {
                    return Err(format!("leaf {index} duplicates its own ball {ball_index}"));
                }
                let expected = own_refs.iter().enumerate().fold(0u16, |m, (j, &o)| {
                    let a = &bvh.balls[o as usize];
                    let reach = a.support_radius + ball.support_radius;
                    m | (u16::from((a.center() - ball.center()).length_squared() < reach * reach)
                        << j)
                });
                if mask != expected || mask == 0 {
                    return Err(format!("leaf {index} duplicate {ball_index} has mask {mask:#x}, expected {expected:#x}"));
                }
                let position = node.first as usize + k;
                let block = &bvh.leaf_blocks[position / BLOCK_SIZE];
                let support = Aabb::around_sphere(ball.center(), ball.support_radius);
                if !block.bounds().contains_box(&support)
                    || block.own_mask & u32::from(mask) != u32::from(mask)
                {
                    return Err(format!(
                        "leaf {index} duplicate {ball_index} is outside its block's box or mask"
                    ));
                }
            }
            let dup_start = node.first as usize + own;
            if node.duplicate_count() > 0 && dup_start % BLOCK_SIZE != 0 {
                return Err(format!(
                    "leaf {index} duplicates start at {dup_start}, not a block"
                ));
            }
            for (b, block) in bvh.duplicate_blocks(node).iter().enumerate() {
                let expected = (node.duplicate_count() - b * BLOCK_SIZE).min(BLOCK_SIZE);
                if block.count as usize != expected {
                    return Err(format!(
                        "leaf {index} block {b} counts {} duplicates, expected {expected}",
                        block.count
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
        return Err(format!("ball {orphan} is owned by no leaf"));
    }
    Ok(())
}
