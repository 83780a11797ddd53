//! Zero heap allocations per frame: the DFAC step and the fine model after start-up, counted by
//! a global allocator (its own test binary, so no other test's allocations interfere).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

// Per thread: the test harness runs tests on parallel threads.
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    if COUNTING.with(|c| c.get()) {
        ALLOCS.with(|a| a.set(a.get() + 1));
    }
}

fn counting(on: bool) {
    COUNTING.with(|c| c.set(on));
}

fn allocs() -> usize {
    ALLOCS.with(|a| a.get())
}

// SAFETY: delegates every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn dfac_step_allocates_nothing_after_start_up() {
    let scn = dfac::scenario::Scenario::default_scenario();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 3).unwrap();
    let mut dfac = dfac_tasks::Dfac::new(&scn.dfac_config().unwrap()).unwrap();
    let (mut s, _) = plant.initial();
    // Record a stream first (the plant may allocate; it is not flight code).
    let mut frames = Vec::with_capacity(3000);
    for _ in 0..3000 {
        frames.push(s);
        let c = dfac.step(&s);
        s = plant.step(&c).0;
    }
    let mut fresh = dfac_tasks::Dfac::new(&scn.dfac_config().unwrap()).unwrap();
    counting(true);
    let mut sum = 0.0;
    for f in &frames {
        sum += fresh.step(f).ita_thrust;
    }
    counting(false);
    assert!(sum > 0.0);
    assert_eq!(allocs(), 0, "DFAC allocated during 3000 frames");
}

#[test]
fn plant_step_allocates_nothing_after_start_up() {
    let scn = dfac::scenario::Scenario::default_scenario();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 3).unwrap();
    let (s, _) = plant.initial();
    let mut law = dfac_tasks::open_loop::OpenLoop::new(10e-3);
    let c = law.step(&s);
    plant.step(&c);
    counting(true);
    for _ in 0..2000 {
        plant.step(&c);
    }
    counting(false);
    assert_eq!(allocs(), 0, "plant allocated during 2000 frames");
}
