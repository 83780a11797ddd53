//! `--interference`: a co-runner on the other CPUs, and the task set's high-water marks with
//! it beside those of the same run without it.
//!
//! The co-runner is this process's own threads (no external tool needed), one per CPU other
//! than the executive's (`--cpu`, CPU 0 when not given), each pinned to its CPU at the default
//! policy, started after the quiet run and stopped after the loaded one:
//!
//! * `cpu`: an integer recurrence in registers: it takes the core and its hyperthread sibling,
//!   no memory traffic (what a busy neighbour costs through the scheduler and the hypervisor);
//! * `cache`: read-modify-write of every 64-byte line of a buffer the size of the last-level
//!   cache (`/sys/devices/system/cpu/cpu0/cache/index3/size`, 32 MiB if unknown): it evicts
//!   the shared cache the executive's working set lives in;
//! * `memory`: copies between two halves of 256 MiB: memory bandwidth and the miss latency it
//!   raises.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use serde::Serialize;

use dfac_executive::rt::{self, RtConfig};
use dfac_executive::TimingReport;

/// The co-runner's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Interference {
    /// An integer loop.
    Cpu,
    /// Walks a buffer the size of the last-level cache.
    Cache,
    /// Copies over 256 MiB.
    Memory,
}

/// The running co-runner.
pub struct CoRunner {
    stop: Arc<AtomicBool>,
    threads: Vec<(usize, std::thread::JoinHandle<u64>)>,
}

/// What the co-runner did: per CPU, its work units (iterations or bytes).
#[derive(Clone, Debug, Serialize)]
pub struct CoWork {
    /// (CPU, work units: loop iterations for `cpu`, bytes touched for `cache` and `memory`).
    pub per_cpu: Vec<(usize, u64)>,
}

/// Bytes of the last-level cache, from sysfs.
fn llc_bytes() -> usize {
    let text = std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cache/index3/size")
        .unwrap_or_default();
    let t = text.trim();
    let (num, mult) = match t.strip_suffix('K') {
        Some(n) => (n, 1 << 10),
        None => match t.strip_suffix('M') {
            Some(n) => (n, 1 << 20),
            None => (t, 1),
        },
    };
    num.parse::<usize>()
        .map(|n| n * mult)
        .ok()
        .filter(|&n| n >= 1 << 20)
        .unwrap_or(32 << 20)
}

/// The online CPUs (`/sys/devices/system/cpu/online`, e.g. `0-1,4`; this thread's affinity
/// may be narrower after `--cpu`).
fn online_cpus() -> Vec<usize> {
    let text = std::fs::read_to_string("/sys/devices/system/cpu/online").unwrap_or_default();
    let mut cpus = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.is_empty()) {
        let mut ends = part.splitn(2, '-').map(|x| x.parse::<usize>());
        match (ends.next(), ends.next()) {
            (Some(Ok(a)), Some(Ok(b))) => cpus.extend(a..=b),
            (Some(Ok(a)), None) => cpus.push(a),
            _ => {}
        }
    }
    if cpus.is_empty() {
        cpus.extend(0..std::thread::available_parallelism().map_or(1, |n| n.get()));
    }
    cpus
}

/// Starts one co-runner thread per CPU other than `avoid` (CPU 0 when `None`).
pub fn start(kind: Interference, avoid: Option<usize>) -> anyhow::Result<CoRunner> {
    let avoid = avoid.unwrap_or(0);
    let cpus: Vec<usize> = online_cpus().into_iter().filter(|&c| c != avoid).collect();
    if cpus.is_empty() {
        anyhow::bail!("--interference: no CPU other than {avoid} to run the co-runner on");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let mut threads = Vec::new();
    for cpu in cpus {
        let stop = Arc::clone(&stop);
        let bytes = match kind {
            Interference::Cpu => 0,
            Interference::Cache => llc_bytes(),
            Interference::Memory => 256 << 20,
        };
        // The buffer is allocated and touched here, before the timed run.
        let mut buf = vec![1u8; bytes];
        let h = std::thread::Builder::new()
            .name(format!("corunner-{cpu}"))
            .spawn(move || {
                let _ = rt::apply_quiet(&RtConfig {
                    fifo_priority: None,
                    lock_memory: false,
                    cpu: Some(cpu),
                });
                work(kind, &mut buf, &stop)
            })
            .context("spawning a co-runner thread")?;
        threads.push((cpu, h));
    }
    Ok(CoRunner { stop, threads })
}

fn work(kind: Interference, buf: &mut [u8], stop: &AtomicBool) -> u64 {
    let mut done = 0u64;
    let mut rounds = 0u64;
    let mut x = 1u64;
    while !stop.load(Ordering::Relaxed) {
        match kind {
            Interference::Cpu => {
                for _ in 0..1_000_000 {
                    x = x
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                }
                x = std::hint::black_box(x);
                done += 1_000_000;
            }
            Interference::Cache => {
                for i in (0..buf.len()).step_by(64) {
                    buf[i] = buf[i].wrapping_add(1);
                }
                std::hint::black_box(&mut *buf);
                done += buf.len() as u64;
            }
            Interference::Memory => {
                let (a, b) = buf.split_at_mut(buf.len() / 2);
                rounds += 1;
                if rounds.is_multiple_of(2) {
                    b.copy_from_slice(a);
                } else {
                    a.copy_from_slice(b);
                }
                std::hint::black_box(&mut *buf);
                done += buf.len() as u64;
            }
        }
    }
    done
}

impl CoRunner {
    /// Stops the threads and returns what they did.
    pub fn stop(self) -> CoWork {
        self.stop.store(true, Ordering::Relaxed);
        CoWork {
            per_cpu: self
                .threads
                .into_iter()
                .map(|(cpu, h)| (cpu, h.join().unwrap_or(0)))
                .collect(),
        }
    }
}

/// One task's high-water marks, quiet and loaded.
#[derive(Clone, Debug, Serialize)]
pub struct HighWater {
    /// Task name.
    pub task: String,
    /// Largest wall execution time without the co-runner, ns.
    pub quiet_max_ns: u64,
    /// With it, ns.
    pub loaded_max_ns: u64,
    /// loaded / quiet.
    pub ratio_max: f64,
    /// p99 without and with it, ns.
    pub quiet_p99_ns: u64,
    /// p99 with the co-runner, ns.
    pub loaded_p99_ns: u64,
}

/// The comparison `timing.json` keeps.
#[derive(Clone, Debug, Serialize)]
pub struct InterferenceRecord {
    /// The co-runner.
    pub kind: Interference,
    /// What it did.
    pub work: CoWork,
    /// Per task.
    pub tasks: Vec<HighWater>,
    /// Frame response max, quiet and loaded, ns.
    pub response_max_ns: (u64, u64),
    /// Release latency p99 over every scheduled release, quiet and loaded, ns.
    pub release_p99_ns: (u64, u64),
}

fn p99(lat: &[u64]) -> u64 {
    super::latency::exact(lat).p99_ns
}

/// The quiet run's and the loaded run's marks side by side.
pub fn compare(
    kind: Interference,
    work: CoWork,
    quiet: (&TimingReport, &[u64]),
    loaded: (&TimingReport, &[u64]),
) -> InterferenceRecord {
    let tasks = loaded
        .0
        .tasks
        .iter()
        .filter_map(|l| {
            let q = quiet.0.tasks.iter().find(|q| q.name == l.name)?;
            Some(HighWater {
                task: l.name.clone(),
                quiet_max_ns: q.exec_wall.max_ns,
                loaded_max_ns: l.exec_wall.max_ns,
                ratio_max: l.exec_wall.max_ns as f64 / q.exec_wall.max_ns.max(1) as f64,
                quiet_p99_ns: q.exec_wall.p99_ns,
                loaded_p99_ns: l.exec_wall.p99_ns,
            })
        })
        .collect();
    InterferenceRecord {
        kind,
        work,
        tasks,
        response_max_ns: (quiet.0.response.max_ns, loaded.0.response.max_ns),
        release_p99_ns: (p99(quiet.1), p99(loaded.1)),
    }
}
