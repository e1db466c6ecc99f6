//! The sweep's queues (nearest first, ties in the order queued) and the count of its work.

/// An entry of the sweep's queues: the nearest first, and at equal keys the first queued first
/// (the WGSL twin orders ties alike).
#[derive(Clone, Copy)]
pub(super) struct Queued<T> {
    pub(super) key: f32,
    pub(super) order: u32,
    pub(super) item: T,
}

impl<T> PartialEq for Queued<T> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}

impl<T> Eq for Queued<T> {}

impl<T> PartialOrd for Queued<T> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Queued<T> {
    /// Reversed, so that `BinaryHeap`'s greatest is the nearest.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then(other.order.cmp(&self.order))
    }
}

/// A min-queue of the sweep: the nearest key first, ties in the order queued. Up to
/// [`SMALL_QUEUE`] entries it is a sorted list, the nearest last (what a ray through a dense
/// fluid keeps: an insertion moves a few entries); past that a binary heap, so that a queue of
/// n entries costs O(log n) per push and pop.
pub(super) struct Queue<T> {
    sorted: Vec<Queued<T>>,
    heap: std::collections::BinaryHeap<Queued<T>>,
    queued: u32,
}

/// See [`Queue`].
pub(super) const SMALL_QUEUE: usize = 32;

impl<T> Default for Queue<T> {
    fn default() -> Self {
        Queue {
            sorted: Vec::new(),
            heap: std::collections::BinaryHeap::new(),
            queued: 0,
        }
    }
}

impl<T: Copy> Queue<T> {
    pub(super) fn clear(&mut self) {
        self.sorted.clear();
        self.heap.clear();
        self.queued = 0;
    }

    /// Queues `item`; returns the entries it moved or the heap levels it walked.
    #[inline]
    pub(super) fn push(&mut self, key: f32, item: T) -> u64 {
        let entry = Queued {
            key,
            order: self.queued,
            item,
        };
        self.queued = self.queued.wrapping_add(1);
        if self.heap.is_empty() && self.sorted.len() < SMALL_QUEUE {
            // From the nearest end: a newly seen node or ball is usually among the nearest.
            // Entries move up one slot each rather than being swapped (a swap reloads the entry
            // it just stored, which stalls on store forwarding).
            self.sorted.push(entry);
            let mut at = self.sorted.len() - 1;
            // The entries queued before it come first at equal keys: it passes those as near.
            while at > 0 && self.sorted[at - 1].key <= key {
                self.sorted[at] = self.sorted[at - 1];
                at -= 1;
            }
            self.sorted[at] = entry;
            return (self.sorted.len() - at) as u64;
        }
        if self.heap.is_empty() {
            self.heap.extend(self.sorted.drain(..));
        }
        let levels = u64::from(usize::BITS - self.heap.len().leading_zeros()) + 1;
        self.heap.push(entry);
        levels
    }

    #[inline]
    pub(super) fn nearest(&self) -> Option<(f32, T)> {
        match self.heap.peek() {
            Some(q) => Some((q.key, q.item)),
            None => self.sorted.last().map(|q| (q.key, q.item)),
        }
    }

    /// The nearest entry, removed, and the heap levels its removal walked (1 from the list).
    #[inline]
    pub(super) fn pop(&mut self) -> Option<((f32, T), u64)> {
        if self.heap.is_empty() {
            return self.sorted.pop().map(|q| ((q.key, q.item), 1));
        }
        let levels = u64::from(usize::BITS - self.heap.len().leading_zeros());
        self.heap.pop().map(|q| ((q.key, q.item), levels))
    }
}

/// The sweep's work, counted per thread for the tests of its cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SweepWork {
    /// Steps of the node and pending queues: each push or pop of a heap of n entries counts
    /// its ⌈log2(n + 1)⌉ levels, an insertion into the short sorted list the entries it moves.
    pub queue_steps: u64,
    /// Balls filed: each a (ray, ball) pair read.
    pub balls_filed: u64,
    /// Active balls read to apply an event (one each per event) and by galloping bounds (the
    /// nearest event of the active set is kept, not searched).
    pub active_reads: u64,
    /// Rays swept.
    pub rays: u64,
}

thread_local! {
    static WORK: std::cell::Cell<SweepWork> = const {
        std::cell::Cell::new(SweepWork {
            queue_steps: 0,
            balls_filed: 0,
            active_reads: 0,
            rays: 0,
        })
    };
}

/// The sweep's work on this thread since the last call (see [`SweepWork`]).
pub fn take_sweep_work() -> SweepWork {
    WORK.take()
}

pub(super) fn add_work(work: SweepWork) {
    let mut total = WORK.get();
    total.queue_steps += work.queue_steps;
    total.balls_filed += work.balls_filed;
    total.active_reads += work.active_reads;
    total.rays += work.rays;
    WORK.set(total);
}
