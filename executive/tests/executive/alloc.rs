//! Zero allocations per frame after start-up, proven with a counting global allocator.

use crate::burn;
use dfac_executive::telemetry;
use dfac_executive::{
    Config, Executive, FramePeriod, Lockstep, Monotonic, OverrunPolicy, TaskSpec, TaskTable,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;

struct Counting;
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    // Per thread: two counting tests running side by side must not see each other's.
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: defers to the system allocator; only counts on the side.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCATIONS.with(|a| a.set(a.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread while `f` runs.
fn allocations_during(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn counting_allocator_sees_an_allocation() {
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 10]))) >= 1);
}

#[test]
fn lockstep_frames_do_not_allocate() {
    let mut t = [|_: u64, _: &mut u64| {}; 5];
    let mut over = |_: u64, x: &mut u64| *x += 1;
    let [t0, t1, t2, t3, t4] = &mut t;
    let table = TaskTable::<u64, 6>::builder()
        .task(TaskSpec::new("t0", 1), t0)
        .task(TaskSpec::new("t1", 1), t1)
        .task(TaskSpec::new("t2", 2), t2)
        .task(TaskSpec::new("t3", 2).offset(1), t3)
        .task(TaskSpec::new("t4", 10).offset(3), t4)
        .task(TaskSpec::new("over", 1).budget(Duration::ZERO), &mut over)
        .build()
        .unwrap();
    // A small queue that fills: the full path (drop and count) is exercised too.
    let (tx, _rx) = telemetry::channel(8);
    let config = Config {
        telemetry_every: 1,
        log_every: 3,
        samples_per_task: 100,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Lockstep::new(), config).with_telemetry(tx);
    let mut bus = 0u64;
    let n = allocations_during(|| exec.run_for(2_000, &mut bus));
    assert_eq!(n, 0, "allocations in 2000 frames");
    assert_eq!(bus, 2_000);
    let c = exec.counters();
    assert!(c.telemetry_dropped > 0 && c.budget_violations == 2_000 && c.log_suppressed > 0);
}

#[test]
fn wall_clock_frames_with_overruns_do_not_allocate() {
    let _wall = crate::wall_clock();
    let mut task = |frame: u64, _: &mut ()| {
        if frame % 10 == 5 {
            burn(1_500_000);
        }
    };
    let table = TaskTable::<(), 1>::builder()
        .task(TaskSpec::new("burner", 1), &mut task)
        .build()
        .unwrap();
    let (tx, _rx) = telemetry::channel(4);
    let config = Config {
        period: FramePeriod::new(Duration::from_millis(1)).unwrap(),
        overrun: OverrunPolicy::CatchUp { max: 1 },
        telemetry_every: 1,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Monotonic::new(), config).with_telemetry(tx);
    let n = allocations_during(|| exec.run_for(50, &mut ()));
    assert_eq!(n, 0, "allocations in 50 wall-clock frames");
    assert!(exec.counters().overruns >= 1, "the overrun path ran");
}

/// The preemptive mode: after start-up neither the dispatcher nor the LET task's own thread
/// allocates (job hand-over through the pre-allocated queues, park and unpark). The LET task
/// switches counting on in its own thread from frame 20 on, so the worker's loop is counted
/// in the same window as the dispatcher's frames.
#[test]
fn preemptive_frames_do_not_allocate_in_either_thread() {
    let _wall = crate::wall_clock();
    use dfac_executive::{LetIo, Preemption};
    let mut fast = |_: u64, b: &mut u64| *b += 1;
    let mut slow = |k: u64, v: &mut u64| {
        if k >= 20 {
            COUNTING.with(|c| c.set(true));
        }
        *v = v.wrapping_mul(3);
    };
    let mut view = 0u64;
    let io = LetIo::<u64> {
        sample: |v, b| *v = *b,
        publish: |b, v| *b = *v,
    };
    let table = TaskTable::<u64, 2>::builder()
        .task(TaskSpec::new("fast", 1), &mut fast)
        .let_task(TaskSpec::new("slow", 5).offset(2), &mut slow, &mut view, io)
        .build()
        .unwrap();
    let config = Config {
        period: FramePeriod::new(Duration::from_millis(1)).unwrap(),
        samples_per_task: 100,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Monotonic::new(), config);
    let mut bus = 1u64;
    let ((), _) = exec.run_preemptive(Preemption::default(), |e| {
        for _ in 0..20 {
            e.run_frame(&mut bus);
        }
        let n = allocations_during(|| {
            for _ in 0..300 {
                e.run_frame(&mut bus);
            }
        });
        assert_eq!(n, 0, "allocations in 300 preemptive frames");
    });
    assert!(exec.evidence().groups[0].releases >= 60);
}
