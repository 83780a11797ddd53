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

/// The whole task set on its executive (the 14 tasks, the LET boundary with the 1 Hz
/// correction's sample and publish, the evidence), once built: nothing allocates per frame.
#[test]
fn dfac_task_set_allocates_nothing_after_start_up() {
    use dfac::flight;
    let scn = dfac::scenario::Scenario::default_scenario();
    let cfg = scn.dfac_config().unwrap();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 3).unwrap();
    let (mut s, _) = plant.initial();
    // Record a stream first (the plant may allocate; it is not flight code).
    let mut frames = Vec::with_capacity(3000);
    flight::with_dfac(&cfg, |d| {
        for _ in 0..3000 {
            frames.push(s);
            let c = d.step(&s);
            s = plant.step(&c).0;
        }
    })
    .unwrap();
    let ((sum, report), _) = flight::with_dfac(&cfg, |d| {
        counting(true);
        let mut sum = 0.0;
        for f in &frames {
            sum += d.step(f).ita_thrust;
        }
        counting(false);
        (sum, d.report())
    })
    .unwrap();
    assert!(sum > 0.0);
    // Group 0 is the frame's direct tasks; group 1 the 1 Hz LET correction.
    assert_eq!(report.groups[1].releases, 300, "the LET correction ran");
    assert_eq!(
        allocs(),
        0,
        "the DFAC's task set allocated during 3000 frames"
    );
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

/// The wall-clock PIL's real-time operations on the link, as the plant and controller tasks do
/// them each frame (telemetry to an attached monitor, sensors, drain, the DFAC, the command,
/// the log queue, the liveness flag). Both sides in this one thread (ports are per thread, not
/// per process); the monitor reads outside the count.
///
/// Ours allocate nothing after start-up. iceoryx2 0.10.0 itself allocates exactly one small
/// block per published sample: `Publisher::loan_uninit` wraps each sample's state in a
/// reference-counted heap object (`ChunkMutSharedState`; upstream eclipse-iceoryx/iceoryx2
/// issue #101 tracks serving it from a custom allocator). That is counted exactly here, so
/// an allocation of ours on the path, or the upstream one going away, fails this test.
#[test]
fn wall_clock_link_operations_allocate_nothing_of_ours_after_start_up() {
    use dfac_ipc::transport::{ControllerSide, Link, Monitor, PlantSide};
    let run = format!("alloc-{}", std::process::id());
    let scn = dfac::scenario::Scenario::default_scenario();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 3).unwrap();
    let p = PlantSide::plant(&run, Link::WallClock).unwrap();
    let c = ControllerSide::controller(&run, Link::WallClock).unwrap();
    let monitor = Monitor::open(&run, "alloc").unwrap();
    p.connect(std::time::Duration::from_secs(10)).unwrap();
    c.connect(std::time::Duration::from_secs(10)).unwrap();
    let watch = c.watch(std::time::Duration::from_millis(10)).unwrap();
    let dir = std::env::temp_dir().join(format!("dfac-alloc-{}", std::process::id()));
    let mut rec =
        dfac::replay::BackgroundRecorder::create(&dir.join("log"), &scn.to_toml()).unwrap();
    dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        let (mut s, mut t) = plant.initial();
        // Allocations of (the three publishes, everything else) over the counted frames.
        let (mut publishes, mut ours) = (0usize, 0usize);
        let mut applied = 0u64;
        let mut frame = |count: bool| {
            counting(count);
            let mut mark = allocs();
            let mut take = |publish: bool| {
                let now = allocs();
                if publish {
                    publishes += now - mark;
                } else {
                    ours += now - mark;
                }
                mark = now;
            };
            p.publish_telemetry(&t, 1).unwrap();
            take(true);
            p.send_from(&s, 1).unwrap();
            take(true);
            let got = c.drain().unwrap().newest.expect("sensor frame");
            let cmd = d.step(&got.frame);
            rec.push(dfac::replay::Record {
                kind: dfac::replay::Kind::Measured,
                sensors: got.frame,
                command: cmd,
            });
            let _ = watch.state();
            take(false);
            c.send_from(&cmd, got.stamp.origin_ns).unwrap();
            take(true);
            let back = p.drain().unwrap().newest.expect("command");
            take(false);
            counting(false);
            applied += back.frame.frame;
            (s, t) = plant.step(&back.frame);
            while monitor.try_next().unwrap().is_some() {}
        };
        // Warm-up, not counted (allocs() only moves while counting).
        for _ in 0..200 {
            frame(false);
        }
        for _ in 0..2000 {
            frame(true);
        }
        assert!(applied > 0);
        assert_eq!(ours, 0, "our part of the link allocated during 2000 frames");
        assert_eq!(
            publishes,
            3 * 2000,
            "iceoryx2: one allocation per published sample"
        );
    })
    .unwrap();
    rec.finish().unwrap();
    std::fs::remove_dir_all(dir).ok();
}
