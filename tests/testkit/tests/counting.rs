//! The counting allocator counts: without this, a no-allocation test would also pass with a
//! counter that never moves.

#[global_allocator]
static GLOBAL: asv_testkit::CountingAllocator = asv_testkit::CountingAllocator;

#[test]
fn an_allocation_of_this_thread_is_counted_and_another_threads_is_not() {
    let before = asv_testkit::allocations();
    let boxed = std::hint::black_box(Box::new([7u8; 64]));
    assert_eq!(asv_testkit::allocations() - before, 1);
    drop(boxed);

    let before = asv_testkit::allocations();
    std::thread::scope(|s| {
        s.spawn(|| {
            for _ in 0..100 {
                std::hint::black_box(vec![1u8; 64]);
            }
        });
    });
    // Spawning allocates a few times in this thread; the other thread's hundred do not count.
    let here = asv_testkit::allocations() - before;
    assert!(here < 100, "{here} allocations counted in this thread");
}
