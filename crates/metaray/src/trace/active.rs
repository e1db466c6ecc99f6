//! The sweep's active balls, four to a block of SIMD lanes.
//!
//! Between two events the sweep reads every active ball once for each sample of the field, for
//! each bound over a segment, and to find the next event; in a dense fluid about 40 are active,
//! so these loops are most of a ray's cost. Stored as blocks of four lanes per field (an
//! array of structures of arrays), each loop runs a quarter of the iterations with one kernel
//! evaluation for four balls ([`KernelLanes`]). The lanes of the last block past the set's length
//! hold a neutral ball: zero strength and no event.

use super::RayBall;
use crate::geometry::sqrt4;
use crate::kernel::Kernel;
use glam::{BVec4A, Vec4};

/// Four active balls, lane j for ball j.
///
/// Plain arrays, loaded into SIMD vectors by the loops: glam's lane index is a `match`, which
/// compiles to a jump table that mispredicts when the lane varies.
#[derive(Clone, Copy)]
#[repr(C, align(16))]
struct Block {
    center_t: [f32; 4],
    miss_sq: [f32; 4],
    inv_r2: [f32; 4],
    strength: [f32; 4],
    exit: [f32; 4],
    /// Each ball's next event: its center's projection while that is still ahead, then its
    /// exit.
    next: [f32; 4],
}

impl Block {
    /// Four neutral balls: they add nothing and have no event.
    const NEUTRAL: Block = Block {
        center_t: [0.0; 4],
        miss_sq: [0.0; 4],
        inv_r2: [0.0; 4],
        strength: [0.0; 4],
        exit: [f32::INFINITY; 4],
        next: [f32::INFINITY; 4],
    };

    #[inline]
    fn set(&mut self, lane: usize, ball: RayBall, exit: f32, next: f32) {
        self.center_t[lane] = ball.center_t;
        self.miss_sq[lane] = ball.miss_sq;
        self.inv_r2[lane] = ball.inv_r2;
        self.strength[lane] = ball.strength;
        self.exit[lane] = exit;
        self.next[lane] = next;
    }

    /// Makes lane `lane` neutral.
    #[inline]
    fn clear(&mut self, lane: usize) {
        let neutral = Block::NEUTRAL;
        self.set(lane, neutral.ball(lane), f32::INFINITY, f32::INFINITY);
    }

    #[inline]
    fn ball(&self, lane: usize) -> RayBall {
        RayBall {
            center_t: self.center_t[lane],
            miss_sq: self.miss_sq[lane],
            inv_r2: self.inv_r2[lane],
            strength: self.strength[lane],
        }
    }
}

/// The balls whose supports hold the sweep's position.
pub(super) struct ActiveSet {
    blocks: Vec<Block>,
    len: usize,
    /// The nearest `next` of any ball, kept as balls come and go so that finding the next
    /// event reads no block.
    nearest: f32,
}

impl Default for ActiveSet {
    fn default() -> Self {
        ActiveSet::EMPTY
    }
}

impl ActiveSet {
    /// No balls.
    pub(super) const EMPTY: ActiveSet = ActiveSet {
        blocks: Vec::new(),
        len: 0,
        nearest: f32::INFINITY,
    };

    pub(super) fn clear(&mut self) {
        self.blocks.clear();
        self.len = 0;
        self.nearest = f32::INFINITY;
    }

    #[inline]
    pub(super) fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub(super) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a ball whose chord ends at `exit` and whose next event is at `next`.
    #[inline]
    pub(super) fn push(&mut self, ball: RayBall, exit: f32, next: f32) {
        if self.len % 4 == 0 {
            self.blocks.push(Block::NEUTRAL);
        }
        let block = self.blocks.last_mut().expect("pushed");
        block.set(self.len % 4, ball, exit, next);
        self.len += 1;
        self.nearest = self.nearest.min(next);
    }

    /// The active balls (for the tests).
    #[cfg(test)]
    pub(super) fn balls(&self) -> impl Iterator<Item = RayBall> + '_ {
        (0..self.len).map(|i| self.blocks[i / 4].ball(i % 4))
    }

    /// The nearest event of any active ball.
    #[inline]
    pub(super) fn next_event(&self) -> f32 {
        self.nearest
    }

    /// Applies the events at `t`: a center passed makes the exit the ball's next event, and the
    /// balls whose chords end by `t` leave (the last ball takes a leaving one's place).
    #[inline]
    pub(super) fn advance(&mut self, t: f32) {
        let t4 = Vec4::splat(t);
        let mut leaving = false;
        let mut nearest = Vec4::INFINITY;
        for block in &mut self.blocks {
            let (exit, next) = (Vec4::from_array(block.exit), Vec4::from_array(block.next));
            let next = Vec4::select(next.cmple(t4), exit, next);
            block.next = next.to_array();
            let left = exit.cmple(t4);
            leaving |= left.any();
            nearest = nearest.min(Vec4::select(left, Vec4::INFINITY, next));
        }
        self.nearest = nearest.min_element();
        if leaving {
            self.remove_left(t4);
        }
    }

    /// Drops the balls whose chords end by `t` (the neutral lanes never do: they exit at
    /// infinity).
    fn remove_left(&mut self, t4: Vec4) {
        let mut b = 0;
        while b < self.blocks.len() {
            let leaving = Vec4::from_array(self.blocks[b].exit).cmple(t4).bitmask();
            if leaving == 0 {
                b += 1;
                continue;
            }
            let lane = leaving.trailing_zeros() as usize;
            let last = self.len - 1;
            let tail = &self.blocks[last / 4];
            let (ball, exit, next) = (
                tail.ball(last % 4),
                tail.exit[last % 4],
                tail.next[last % 4],
            );
            self.blocks[b].set(lane, ball, exit, next);
            if last % 4 == 0 {
                self.blocks.pop();
            } else {
                self.blocks[last / 4].clear(last % 4);
            }
            self.len = last;
        }
    }

    /// The field at `t` from the active balls, for the kernel `L`.
    #[inline]
    pub(super) fn field<L: KernelLanes>(&self, t: f32) -> f32 {
        let t4 = Vec4::splat(t);
        let mut sum = Vec4::ZERO;
        for block in &self.blocks {
            let dt = t4 - Vec4::from_array(block.center_t);
            let q = (dt * dt + Vec4::from_array(block.miss_sq)) * Vec4::from_array(block.inv_r2);
            sum += Vec4::from_array(block.strength) * L::value4(q);
        }
        sum.element_sum()
    }

    /// The field's bound over `[a, b]` from the active balls, as [`super::segment_bound`] computes
    /// it ball by ball: from outside the most it can be, from inside the least.
    #[inline]
    pub(super) fn bound<L: KernelLanes>(&self, a: f32, b: f32, starts_inside: bool) -> f32 {
        let (a4, b4) = (Vec4::splat(a), Vec4::splat(b));
        let inside = BVec4A::splat(starts_inside);
        let mut sum = Vec4::ZERO;
        for block in &self.blocks {
            let c = Vec4::from_array(block.center_t);
            let strength = Vec4::from_array(block.strength);
            let positive = strength.cmpgt(Vec4::ZERO);
            // The ball at its nearest point of the segment where it raises the bound, at the
            // farthest where it lowers it.
            let towards_max = positive ^ inside;
            let nearest = c.clamp(a4, b4) - c;
            let farthest = (a4 - c).abs().max((b4 - c).abs());
            let dt = Vec4::select(towards_max, nearest, farthest);
            let q = (dt * dt + Vec4::from_array(block.miss_sq)) * Vec4::from_array(block.inv_r2);
            sum += strength * L::value4(q);
        }
        sum.element_sum()
    }
}

/// A kernel as a type, so that the sweep is compiled once per kernel with its polynomial inlined
/// in four lanes ([`Povray`], [`Wyvill`], [`Wendland`], [`Cubic`]).
pub trait KernelLanes: Copy {
    /// The kernel it evaluates.
    const KERNEL: Kernel;
    /// `KERNEL.value` of each lane: the same polynomial, zero where `q ≥ 1`.
    fn value4(q: Vec4) -> Vec4;
}

/// Where `q < 1`, `value`; beyond the support, zero.
#[inline]
fn within_support(q: Vec4, value: Vec4) -> Vec4 {
    Vec4::select(q.cmplt(Vec4::ONE), value, Vec4::ZERO)
}

/// [`Kernel::Povray`] in lanes.
#[derive(Clone, Copy, Debug)]
pub struct Povray;

impl KernelLanes for Povray {
    const KERNEL: Kernel = Kernel::Povray;
    #[inline]
    fn value4(q: Vec4) -> Vec4 {
        let u = Vec4::ONE - q;
        within_support(q, u * u)
    }
}

/// [`Kernel::Wyvill`] in lanes.
#[derive(Clone, Copy, Debug)]
pub struct Wyvill;

impl KernelLanes for Wyvill {
    const KERNEL: Kernel = Kernel::Wyvill;
    #[inline]
    fn value4(q: Vec4) -> Vec4 {
        let value = Vec4::ONE
            + q * (Vec4::splat(-22.0 / 9.0)
                + q * (Vec4::splat(17.0 / 9.0) - q * Vec4::splat(4.0 / 9.0)));
        within_support(q, value)
    }
}

/// [`Kernel::Wendland`] in lanes.
#[derive(Clone, Copy, Debug)]
pub struct Wendland;

impl KernelLanes for Wendland {
    const KERNEL: Kernel = Kernel::Wendland;
    #[inline]
    fn value4(q: Vec4) -> Vec4 {
        let x = sqrt4(q.min(Vec4::ONE));
        let u = Vec4::ONE - x;
        let u3 = u * u * u;
        within_support(q, u3 * u * (Vec4::splat(4.0) * x + Vec4::ONE))
    }
}

/// [`Kernel::Cubic`] in lanes.
#[derive(Clone, Copy, Debug)]
pub struct Cubic;

impl KernelLanes for Cubic {
    const KERNEL: Kernel = Kernel::Cubic;
    #[inline]
    fn value4(q: Vec4) -> Vec4 {
        let x = sqrt4(q.min(Vec4::ONE));
        let inner = Vec4::ONE - Vec4::splat(6.0) * q + Vec4::splat(6.0) * q * x;
        let u = Vec4::ONE - x;
        let outer = Vec4::splat(2.0) * u * u * u;
        within_support(q, Vec4::select(x.cmplt(Vec4::splat(0.5)), inner, outer))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    /// The lanes give each kernel's scalar value, over and past the support.
    #[test]
    fn lane_kernels_equal_the_scalar_kernels() {
        fn check<L: KernelLanes>(rng: &mut SplitMix64) {
            let kernel = L::KERNEL;
            for _ in 0..5000 {
                let q = Vec4::from_array([(); 4].map(|_| rng.range(0.0, 1.3)));
                let lanes = L::value4(q);
                for j in 0..4 {
                    let scalar = kernel.value(q[j]);
                    assert!(
                        (lanes[j] - scalar).abs() <= 1e-6,
                        "{kernel:?} at q = {}: {} vs {scalar}",
                        q[j],
                        lanes[j]
                    );
                }
            }
            assert_eq!(L::value4(Vec4::ONE), Vec4::ZERO);
            assert_eq!(L::value4(Vec4::ZERO), Vec4::ONE);
        }
        let mut rng = SplitMix64(21);
        check::<Povray>(&mut rng);
        check::<Wyvill>(&mut rng);
        check::<Wendland>(&mut rng);
        check::<Cubic>(&mut rng);
    }

    /// Pushes and removals keep the set equal to a plain list under the same events.
    #[test]
    fn the_blocks_follow_a_plain_list() {
        let mut rng = SplitMix64(4);
        let mut set = ActiveSet::default();
        let mut list: Vec<(RayBall, f32, f32)> = Vec::new();
        let mut t = 0.0;
        for round in 0..3000 {
            if rng.next_u64() % 3 != 0 {
                let ball = RayBall {
                    center_t: t + rng.range(-0.5, 1.0),
                    miss_sq: rng.range(0.0, 0.5),
                    inv_r2: rng.range(0.5, 2.0),
                    strength: rng.range(-0.5, 1.0),
                };
                let exit = t + rng.range(0.01, 2.0);
                let next = if ball.center_t > t {
                    ball.center_t.min(exit)
                } else {
                    exit
                };
                set.push(ball, exit, next);
                list.push((ball, exit, next));
            } else {
                let nearest = list.iter().map(|e| e.2).fold(f32::INFINITY, f32::min);
                assert_eq!(set.next_event(), nearest, "round {round}");
                if nearest.is_finite() {
                    t = nearest;
                    set.advance(t);
                    for e in &mut list {
                        if e.2 <= t {
                            e.2 = e.1;
                        }
                    }
                    // The set's order: the last ball takes each leaving one's place.
                    let mut i = 0;
                    while i < list.len() {
                        if list[i].1 <= t {
                            list.swap_remove(i);
                        } else {
                            i += 1;
                        }
                    }
                }
            }
            assert_eq!(set.len(), list.len());
            let balls: Vec<(f32, f32)> = set.balls().map(|b| (b.center_t, b.strength)).collect();
            let expected: Vec<(f32, f32)> =
                list.iter().map(|e| (e.0.center_t, e.0.strength)).collect();
            assert_eq!(balls, expected, "round {round}");
            let field = set.field::<Povray>(t + 0.1);
            let slow: f32 = list
                .iter()
                .map(|e| {
                    let dt = t + 0.1 - e.0.center_t;
                    e.0.strength * Kernel::Povray.value((dt * dt + e.0.miss_sq) * e.0.inv_r2)
                })
                .sum();
            let close = (field - slow).abs() <= 1e-5 * (1.0 + slow.abs());
            assert!(close, "round {round}: {field} vs {slow}");
        }
    }
}
