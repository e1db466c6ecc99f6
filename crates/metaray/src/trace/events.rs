//! The sweep's event order on its own, for the twin test of its WGSL (`twin_sweep_events` in
//! metaray-gpu's shaders/twins.wgsl): the filing of balls, [`Window::next_event`] and
//! [`Window::advance_to`], run on given chords without a tree.

use super::{RayBall, Window};
use crate::bvh::Bvh;
use crate::geometry::{Aabb, Ray};
use crate::kernel::Kernel;
use glam::Vec3;

/// The events the sweep steps through from `position`, the earliest first, over balls filed
/// with their chords `(enter, exit, ball)`: each ball's entry, its center's projection while
/// that lies ahead in its chord, and its exit; at most `count`. Chords behind the position are
/// not filed.
pub fn sweep_events(position: f32, chords: &[(f32, f32, RayBall)], count: usize) -> Vec<f32> {
    let bvh = Bvh {
        nodes: Vec::new(),
        input_index: Vec::new(),
        balls: Vec::new(),
        shapes: Vec::new(),
        kernel: Kernel::Povray,
        threshold: 0.5,
        bounds: Aabb::default(),
        stats: Default::default(),
        wide: Default::default(),
    };
    let ray = Ray::new(Vec3::ZERO, Vec3::X);
    let (mut nodes, mut pending, mut active) = Default::default();
    let mut window = Window {
        bvh: &bvh,
        wide: &[],
        lanes: crate::bvh::wide::RayLanes::new(&ray),
        w0: position,
        w1: f32::INFINITY,
        position,
        nodes: &mut nodes,
        pending: &mut pending,
        active: &mut active,
        leaf_visits: 0,
        work: Default::default(),
    };
    let mut event_t = f32::INFINITY;
    for &(enter, exit, ball) in chords {
        if window.holds_chord(enter, exit) {
            window.file_chord(enter, exit, ball, &mut event_t);
        }
    }
    let mut events = Vec::with_capacity(count);
    while events.len() < count {
        let t = window.next_event();
        if !t.is_finite() {
            break;
        }
        events.push(t);
        window.advance_to(t);
    }
    events
}
