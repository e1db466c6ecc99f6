//! The memory budget of a job's inputs: what the readers (particle files, environment maps)
//! may allocate on this thread, checked against each file's size and declared counts before
//! anything is allocated, and what the BVH build may use.

use std::cell::Cell;

/// A quarter of physical memory (from `/proc/meminfo`), or 4 GiB where that cannot be read.
pub fn default_memory_budget() -> u64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<u64>().ok())
        });
    total_kib.map(|kib| kib * 1024 / 4).unwrap_or(4 << 30)
}

thread_local! {
    static BUDGET: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `read` with `bytes` as the memory budget of every input read on this thread (a render
/// job's `--memory-budget`); outside it the budget is [`default_memory_budget`].
pub fn with_memory_budget<T>(bytes: u64, read: impl FnOnce() -> T) -> T {
    let before = BUDGET.replace(Some(bytes));
    let result = read();
    BUDGET.set(before);
    result
}

/// The memory budget for reading on this thread.
pub fn memory_budget() -> u64 {
    BUDGET.get().unwrap_or_else(default_memory_budget)
}
