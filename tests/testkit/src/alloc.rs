//! A global allocator that counts, for the tests that prove a tick path allocates nothing.
//!
//! A test binary installs it with
//! `#[global_allocator] static A: asv_testkit::CountingAllocator = asv_testkit::CountingAllocator;`
//! and compares [`allocations`] before and after the code under test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting each allocation of the calling thread.
pub struct CountingAllocator;

thread_local! {
    /// Allocations of this thread only: the test harness's own threads allocate whenever
    /// they like (under load, while a test measures), which must not count against it.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter is a
// const-initialised thread-local, which itself never allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: a thread being torn down has no thread-locals left.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// How many allocations the calling thread has made so far (zero unless the test binary
/// installed [`CountingAllocator`] as its global allocator).
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}
