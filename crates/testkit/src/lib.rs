//! dct-testkit: helpers shared by the workspace's tests.
//! [`CountingAlloc`] counts the allocations of the threads that ask for it, so a test can
//! show that a hot path allocates nothing.
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;
//!
//! let n = dct_testkit::allocations_during(|| hot_path());
//! assert_eq!(n, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Per thread: the harness's other threads may allocate meanwhile.
    static WATCHED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

/// A global allocator that forwards to the system's and counts, on threads being watched,
/// every allocation and reallocation.
pub struct CountingAlloc;

fn note() {
    // try_with: thread-locals may be gone while a thread is being torn down.
    let _ = WATCHED.try_with(|w| {
        if w.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call goes to the system allocator unchanged; only a thread-local counter
// is touched on the side, which does not allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Starts counting this thread's allocations (from zero).
pub fn start_counting() {
    COUNT.with(|c| c.set(0));
    WATCHED.with(|w| w.set(true));
}

/// Stops counting; returns the allocations since [`start_counting`].
pub fn stop_counting() -> u64 {
    WATCHED.with(|w| w.set(false));
    COUNT.with(|c| c.get())
}

/// The allocations this thread makes while `f` runs. Panics if the counter cannot see
/// this thread (the test binary did not install [`CountingAlloc`]): a count of zero must
/// mean "no allocation", never "not counted".
pub fn allocations_during<R>(f: impl FnOnce() -> R) -> (u64, R) {
    start_counting();
    drop(std::hint::black_box(vec![0u8; 16]));
    let probe = stop_counting();
    assert!(
        probe > 0,
        "dct_testkit::CountingAlloc is not the global allocator of this test binary"
    );
    start_counting();
    let r = f();
    (stop_counting(), r)
}
