//! Inside rays across the space proven inside ([`crate::bvh::proven`]): the exact sweep runs
//! only in the stretches between runs of proven cells.

use super::{sweep_hit, Refine};
use crate::bvh::proven::ProvenGrid;
use crate::bvh::Bvh;
use crate::counts::TraceCounts;
use crate::geometry::Ray;

/// An inside ray's first exit, swept exactly only between the runs of proven cells it crosses:
/// no crossing lies in a run (the field stays above the threshold there), and the ray is inside
/// where each run ends, so a sweep from there starts on the right side.
pub(super) fn exit_between_proven_runs(
    bvh: &Bvh,
    grid: &ProvenGrid,
    ray: &Ray,
    t_min: f32,
    t_max: f32,
) -> Option<f32> {
    let mut start = t_min;
    while let Some((enter, leave)) = grid.next_run(ray, start, t_max) {
        if enter > start {
            if let Some(t) = sweep_hit(bvh, ray, start, enter, true, Refine::Yes) {
                return Some(t);
            }
        }
        crate::counts::add_counts(TraceCounts {
            proven_runs: 1,
            ..TraceCounts::default()
        });
        start = start.max(leave);
        if start >= t_max {
            return None;
        }
    }
    sweep_hit(bvh, ray, start, t_max, true, Refine::Yes)
}
