//! Integration tests of the executive, one module per topic. `alloc` installs a counting
//! global allocator for this binary; it counts only on threads that switched it on, so the
//! other tests (and the test harness) are unaffected.

mod alloc;
mod budget;
mod let_tasks;
mod lockstep;
mod overrun;
mod report;

use dfac_executive::clock::mono_ns;

/// Spins on the wall clock for `ns` (a task that burns time; it does not allocate).
pub fn burn(ns: u64) {
    let t = mono_ns();
    while mono_ns() - t < ns {
        std::hint::spin_loop();
    }
}
