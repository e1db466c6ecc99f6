//! The sweep's queues: nearest first, ties in the order queued.

/// An entry of the sweep's queues, packed in 8 bytes so that one integer comparison orders two
/// entries and the heap's sifts move little: the key's bits in an order-keeping form above the
/// order in which it was queued (the index of its item). So the nearest comes first, and at
/// equal keys the first queued (the WGSL twin orders ties alike).
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Entry(u64);

impl Entry {
    #[inline]
    fn new(key: f32, order: u32) -> Entry {
        // IEEE floats order as sign-magnitude integers: flipping the sign bit of a positive
        // value and every bit of a negative one makes them order as unsigned integers, as
        // `f32::total_cmp` does.
        let bits = key.to_bits();
        let ordered = if bits >> 31 == 0 {
            bits | 1 << 31
        } else {
            !bits
        };
        Entry(u64::from(ordered) << 32 | u64::from(order))
    }

    #[inline]
    fn key(self) -> f32 {
        let ordered = (self.0 >> 32) as u32;
        f32::from_bits(if ordered >> 31 == 1 {
            ordered & !(1 << 31)
        } else {
            !ordered
        })
    }

    #[inline]
    fn order(self) -> usize {
        self.0 as u32 as usize
    }
}

/// A min-queue of the sweep: the nearest key first, ties in the order queued. The items stay
/// where they were queued (a ray's queue is cleared, not shrunk, between rays) and the queue
/// orders their 8-byte entries. Up to [`SMALL_QUEUE`] entries those are a sorted list, the
/// nearest last (what a ray through a dense fluid keeps: an insertion moves a few entries); past
/// that a binary heap, so that a queue of n entries costs O(log n) per push and pop.
pub(super) struct Queue<T> {
    items: Vec<T>,
    sorted: Vec<Entry>,
    heap: std::collections::BinaryHeap<std::cmp::Reverse<Entry>>,
}

/// See [`Queue`].
pub(super) const SMALL_QUEUE: usize = 32;

impl<T> Default for Queue<T> {
    fn default() -> Self {
        Queue {
            items: Vec::new(),
            sorted: Vec::new(),
            heap: std::collections::BinaryHeap::new(),
        }
    }
}

impl<T: Copy> Queue<T> {
    pub(super) fn clear(&mut self) {
        self.items.clear();
        self.sorted.clear();
        self.heap.clear();
    }

    /// Queues `item`; returns the entries it moved or the heap levels it walked.
    #[inline]
    pub(super) fn push(&mut self, key: f32, item: T) -> u64 {
        let entry = Entry::new(key, self.items.len() as u32);
        self.items.push(item);
        if self.heap.is_empty() && self.sorted.len() < SMALL_QUEUE {
            // From the nearest end: a newly seen node or ball is usually among the nearest.
            // Entries move up one slot each rather than being swapped (a swap reloads the entry
            // it just stored, which stalls on store forwarding).
            self.sorted.push(entry);
            let mut at = self.sorted.len() - 1;
            // The entries queued before it order before it at equal keys: it passes those as
            // near.
            while at > 0 && self.sorted[at - 1] < entry {
                self.sorted[at] = self.sorted[at - 1];
                at -= 1;
            }
            self.sorted[at] = entry;
            return (self.sorted.len() - at) as u64;
        }
        if self.heap.is_empty() {
            self.heap
                .extend(self.sorted.drain(..).map(std::cmp::Reverse));
        }
        let levels = u64::from(usize::BITS - self.heap.len().leading_zeros()) + 1;
        self.heap.push(std::cmp::Reverse(entry));
        levels
    }

    #[inline]
    fn nearest_entry(&self) -> Option<Entry> {
        match self.heap.peek() {
            Some(e) => Some(e.0),
            None => self.sorted.last().copied(),
        }
    }

    #[inline]
    pub(super) fn nearest(&self) -> Option<(f32, T)> {
        self.nearest_entry()
            .map(|e| (e.key(), self.items[e.order()]))
    }

    /// The nearest entry, removed, and the heap levels its removal walked (1 from the list).
    #[inline]
    pub(super) fn pop(&mut self) -> Option<((f32, T), u64)> {
        let (entry, levels) = if self.heap.is_empty() {
            (self.sorted.pop()?, 1)
        } else {
            let levels = u64::from(usize::BITS - self.heap.len().leading_zeros());
            (self.heap.pop()?.0, levels)
        };
        Some(((entry.key(), self.items[entry.order()]), levels))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    /// Interleaved pushes and pops, past the sorted list's length into the heap and back, give
    /// what a plain list ordered by `(key, order queued)` gives, ties and signed zeros included.
    #[test]
    fn the_queue_pops_as_a_plain_ordered_list() {
        let mut rng = SplitMix64(31);
        let mut queue = Queue::<u32>::default();
        for round in 0..200 {
            queue.clear();
            let mut plain: Vec<(f32, u32)> = Vec::new();
            let mut queued = 0;
            for _ in 0..(round % 5) * 40 + 8 {
                if rng.next_u64() % 3 != 0 {
                    // Few distinct keys, so that ties are common.
                    let key = match rng.next_u64() % 6 {
                        0 => 0.0,
                        1 => -0.0,
                        2 => -((rng.next_u64() % 4) as f32),
                        _ => (rng.next_u64() % 16) as f32 * 0.25,
                    };
                    queue.push(key, queued);
                    plain.push((key, queued));
                    queued += 1;
                } else {
                    let nearest = plain
                        .iter()
                        .enumerate()
                        .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0).then(a.1 .1.cmp(&b.1 .1)))
                        .map(|(i, _)| i);
                    let expected = nearest.map(|i| plain.remove(i));
                    let got = queue.pop().map(|(entry, _)| entry);
                    let bits = |e: Option<(f32, u32)>| e.map(|(k, v)| (k.to_bits(), v));
                    assert_eq!(bits(got), bits(expected), "round {round}");
                }
                let nearest = queue.nearest().map(|(k, v)| (k.to_bits(), v));
                let expected = plain
                    .iter()
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                    .map(|&(k, v)| (k.to_bits(), v));
                assert_eq!(nearest, expected, "round {round}");
            }
        }
    }
}
