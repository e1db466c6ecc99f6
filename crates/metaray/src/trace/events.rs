//! The sweep's event order on its own, for the twin test of its WGSL (`twin_sweep_events` in
//! metaray-gpu's shaders/twins.wgsl): the filing of balls, [`Events::next_event`] and
//! [`Events::advance_to`], run on given chords without a tree.

use super::{Events, RayBall};

/// The events the sweep steps through from `position`, the earliest first, over balls filed
/// with their chords `(enter, exit, ball)`: each ball's entry, its center's projection while
/// that lies ahead in its chord, and its exit; at most `count`. Chords behind the position are
/// not filed.
pub fn sweep_events(position: f32, chords: &[(f32, f32, RayBall)], count: usize) -> Vec<f32> {
    let (mut pending, mut active) = Default::default();
    let mut events = Events {
        position,
        end: f32::INFINITY,
        pending: &mut pending,
        active: &mut active,
        counts: Default::default(),
    };
    let mut event_t = f32::INFINITY;
    for &(enter, exit, ball) in chords {
        if events.holds_chord(enter, exit) {
            events.file_chord(enter, exit, ball, &mut event_t);
        }
    }
    let mut found = Vec::with_capacity(count);
    while found.len() < count {
        let t = events.next_event();
        if !t.is_finite() {
            break;
        }
        found.push(t);
        events.advance_to(t);
    }
    found
}
