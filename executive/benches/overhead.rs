//! The executive's own cost per frame: dispatch and timing of six empty tasks on the
//! Lockstep clock, beside a hand-written loop calling the same six tasks directly.
//!
//! One iteration = one frame. `executive/cpu_per_task` is the default configuration (wall
//! and thread CPU time around every task: 7 `CLOCK_THREAD_CPUTIME_ID` system calls per frame);
//! `executive/wall_only` measures wall time only (7 vDSO clock reads); `direct` is the
//! comparison, no timing at all.

use criterion::{criterion_group, criterion_main, Criterion};
use dfac_executive::{Config, CpuTime, Executive, Lockstep, TaskSpec, TaskTable};
use std::hint::black_box;
use std::time::Duration;

fn empty(_: u64, bus: &mut u64) {
    black_box(bus);
}

const NAMES: [&str; 6] = ["t0", "t1", "t2", "t3", "t4", "t5"];

fn bench_executive(c: &mut Criterion, id: &str, cpu_time: CpuTime) {
    let mut tasks = [empty; 6];
    let [a, b, d, e, f, g] = &mut tasks;
    let table = TaskTable::<u64, 6>::builder()
        .task(TaskSpec::new(NAMES[0], 1), a)
        .task(TaskSpec::new(NAMES[1], 1), b)
        .task(TaskSpec::new(NAMES[2], 1), d)
        .task(TaskSpec::new(NAMES[3], 1), e)
        .task(TaskSpec::new(NAMES[4], 1), f)
        .task(TaskSpec::new(NAMES[5], 1), g)
        .build()
        .unwrap();
    let config = Config {
        cpu_time,
        samples_per_task: 1 << 16,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Lockstep::new(), config);
    let mut bus = 0u64;
    c.bench_function(id, |bch| bch.iter(|| exec.run_frame(black_box(&mut bus))));
}

fn benches(c: &mut Criterion) {
    bench_executive(c, "executive/cpu_per_task", CpuTime::PerTask);
    bench_executive(c, "executive/wall_only", CpuTime::Off);
    let mut tasks = [empty; 6];
    let mut bus = 0u64;
    let mut frame = 0u64;
    c.bench_function("direct", |bch| {
        bch.iter(|| {
            for t in tasks.iter_mut() {
                t(frame, black_box(&mut bus));
            }
            frame += 1;
        })
    });
}

criterion_group! {
    name = overhead;
    config = Criterion::default().measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    targets = benches
}
criterion_main!(overhead);
