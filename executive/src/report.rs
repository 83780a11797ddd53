//! Serializable results: what `timing.json` holds.
//!
//! [`Executive::report`] turns the evidence into plain numbers (ns, integer where measured),
//! adds the schedulability analysis on measured maxima and on budgets, and the pWCET estimate
//! per task. It allocates, so it is called after the run, never on the real-time path.

use crate::analysis::pwcet::{self, PwcetEstimate, TestResult};
use crate::analysis::rta::{self, RtaTask};
use crate::clock::{Clock, ClockKind};
use crate::evidence::{Counters, NsHistogram};
use crate::exec::{CpuTime, Executive, OverrunPolicy};
use crate::rt::RtReport;

/// Summary of one distribution, ns. Quantiles are HdrHistogram values (3 significant digits).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Distribution {
    /// Values recorded.
    pub count: u64,
    /// Minimum.
    pub min_ns: u64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.99th percentile.
    pub p9999_ns: u64,
    /// Maximum.
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
    /// Values clamped at the histogram's upper bound.
    pub saturated: u64,
}

impl Distribution {
    /// Summarises a histogram.
    pub fn of(h: &NsHistogram) -> Self {
        let hist = h.histogram();
        if hist.is_empty() {
            return Self::default();
        }
        Self {
            count: hist.len(),
            min_ns: hist.min(),
            p50_ns: hist.value_at_quantile(0.5),
            p99_ns: hist.value_at_quantile(0.99),
            p9999_ns: hist.value_at_quantile(0.9999),
            max_ns: hist.max(),
            mean_ns: hist.mean(),
            saturated: h.saturated(),
        }
    }
}

/// Timing of one task.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskTiming {
    /// Name.
    pub name: String,
    /// Rate-monotonic priority, 0 = highest.
    pub priority: usize,
    /// Period in frames.
    pub period_frames: u32,
    /// Offset in frames.
    pub offset_frames: u32,
    /// Budget, ns (`None`: unlimited).
    pub budget_ns: Option<u64>,
    /// Releases run.
    pub releases: u64,
    /// Releases over budget.
    pub budget_violations: u64,
    /// Execution time, wall.
    pub exec_wall: Distribution,
    /// Execution time, thread CPU (when measured).
    pub exec_cpu: Option<Distribution>,
    /// pWCET estimate of the wall execution time (MBPTA: only when every test passed).
    pub pwcet: Option<PwcetEstimate>,
    /// Why there is no pWCET estimate: `no pWCET: <test> failed: ...`.
    pub pwcet_unavailable: Option<String>,
    /// The MBPTA's tests on the wall execution times (i.i.d., then the tail), as run.
    #[serde(default)]
    pub mbpta_tests: Vec<TestResult>,
}

/// Response-time analysis of one task.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RtaEntry {
    /// Name.
    pub name: String,
    /// Execution time used, ns.
    pub c_ns: u64,
    /// Period = deadline, ns.
    pub t_ns: u64,
    /// Worst-case response (or the first iterate past the deadline), ns.
    pub response_ns: u64,
    /// Deadline met.
    pub meets: bool,
}

/// Schedulability of the task set for one choice of execution times.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Schedulability {
    /// "measured_max" or "budget".
    pub basis: String,
    /// `sum C/T`.
    pub utilisation: f64,
    /// `n (2^(1/n) - 1)`.
    pub liu_layland_bound: f64,
    /// Per task, in priority order.
    pub tasks: Vec<RtaEntry>,
    /// Every deadline met by RTA.
    pub schedulable: bool,
    /// Largest execution time released in one frame, ns.
    pub frame_demand_ns: u64,
    /// Frame demand fits in one base frame (no overrun from the task set itself).
    pub frame_fits: bool,
}

impl Schedulability {
    /// Analyses `(name, period_frames, offset_frames, c_ns)` at base frame `frame_ns`.
    pub fn analyse(basis: &str, frame_ns: u64, tasks: &[(&str, u32, u32, u64)]) -> Self {
        let rta_tasks: Vec<RtaTask> = tasks
            .iter()
            .map(|t| RtaTask {
                c: t.3,
                t: u64::from(t.1) * frame_ns,
            })
            .collect();
        let responses = rta::response_times(&rta_tasks);
        let entries: Vec<RtaEntry> = tasks
            .iter()
            .zip(&rta_tasks)
            .zip(&responses)
            .map(|((t, r), resp)| RtaEntry {
                name: t.0.to_string(),
                c_ns: r.c,
                t_ns: r.t,
                response_ns: resp.value(),
                meets: resp.meets(),
            })
            .collect();
        let demand = rta::frame_demand(&tasks.iter().map(|t| (t.1, t.2, t.3)).collect::<Vec<_>>());
        Self {
            basis: basis.to_string(),
            utilisation: rta::utilisation(&rta_tasks),
            liu_layland_bound: rta::liu_layland_bound(tasks.len()),
            schedulable: responses.iter().all(|r| r.meets()),
            tasks: entries,
            frame_demand_ns: demand,
            frame_fits: demand <= frame_ns,
        }
    }
}

/// Everything measured and derived in one run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimingReport {
    /// Clock that released the frames.
    pub clock: ClockKind,
    /// Base frame period, ns.
    pub frame_period_ns: u64,
    /// Overrun policy.
    pub overrun_policy: OverrunPolicy,
    /// CPU time measurement.
    pub cpu_time: CpuTime,
    /// Counters.
    pub counters: Counters,
    /// Release latency per frame (actual start - scheduled release).
    pub release_latency: Distribution,
    /// Response time per frame.
    pub response: Distribution,
    /// Per task, in priority order.
    pub tasks: Vec<TaskTiming>,
    /// RTA with measured maximum execution times.
    pub rta_measured: Schedulability,
    /// RTA with the budgets (when every task has one).
    pub rta_budget: Option<Schedulability>,
    /// Real-time set-up obtained, when the caller attaches it.
    pub rt: Option<RtReport>,
    /// The rate groups: the dispatcher's frame (direct tasks), then one per LET task.
    #[serde(default)]
    pub groups: Vec<GroupTiming>,
    /// Response-time analysis of the rate groups with preemption (measured maxima, then
    /// budgets): per group and task, the worst response from the group's release.
    #[serde(default)]
    pub rta_groups: Vec<GroupRta>,
    /// The frame with the largest response (a trace, when recorded, holds its slices).
    #[serde(default)]
    pub worst_frame: Option<crate::exec::WorstFrame>,
}

/// One rate group's evidence.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroupTiming {
    /// Group name (the dispatcher's frame, or the LET task).
    pub name: String,
    /// Period, frames.
    pub period_frames: u32,
    /// Offset, frames.
    pub offset_frames: u32,
    /// OS priority (SCHED_FIFO; 0 = default policy).
    pub priority: i32,
    /// Deadline from the release, ns.
    pub deadline_ns: u64,
    /// Releases.
    pub releases: u64,
    /// Deadline misses (LET: output not published).
    pub deadline_misses: u64,
    /// Releases not made because the previous job still ran.
    pub cycle_slips: u64,
    /// Release latency.
    pub release_latency: Distribution,
    /// Response time from the release.
    pub response: Distribution,
}

/// One group's RTA: name, deadline ns, per task (name, C ns, worst response ns, meets).
pub type GroupRtaRow = (String, u64, Vec<(String, u64, u64, bool)>);

/// The RTA of the rate groups on one basis.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroupRta {
    /// `measured_max` or `budget`.
    pub basis: String,
    /// Per group: name, deadline, and per task (name, C, worst response, meets).
    pub groups: Vec<GroupRtaRow>,
    /// Every task meets its group's deadline.
    pub schedulable: bool,
}

impl<B: ?Sized, C: Clock, const N: usize> Executive<'_, B, C, N> {
    /// Builds the report, with the MBPTA of each task's kept samples
    /// ([`pwcet::analyse`]).
    pub fn report(&self) -> TimingReport {
        let (mut report, mbpta) = self.report_deferred();
        mbpta.complete(&mut report);
        report
    }

    /// [`Self::report`] without the MBPTA yet, and each task's kept samples to run it on later
    /// ([`PendingMbpta::complete`]): a campaign keeps the folders of a few runs only, and the
    /// MBPTA is most of the analysis of a run's timing. Until completed, every task's pWCET is
    /// absent with [`MBPTA_PENDING`] as the reason.
    pub fn report_deferred(&self) -> (TimingReport, PendingMbpta) {
        let ev = self.evidence();
        let frame_ns = u64::try_from(self.config().period.get().as_nanos()).unwrap_or(u64::MAX);
        let specs: Vec<_> = self.table().specs().copied().collect();
        let budget = |i: usize| {
            let b = specs[i].budget_time().as_nanos();
            (b < u128::from(u64::MAX)).then_some(b as u64)
        };
        let mut samples = Vec::with_capacity(specs.len());
        let tasks: Vec<TaskTiming> = specs
            .iter()
            .zip(&ev.tasks)
            .enumerate()
            .map(|(i, (s, te))| {
                samples.push(te.samples.to_vec());
                TaskTiming {
                    name: s.name().to_string(),
                    priority: i,
                    period_frames: s.period(),
                    offset_frames: s.phase(),
                    budget_ns: budget(i),
                    releases: te.releases,
                    budget_violations: te.budget_violations,
                    exec_wall: Distribution::of(&te.wall),
                    exec_cpu: te.cpu.as_ref().map(Distribution::of),
                    pwcet_unavailable: Some(MBPTA_PENDING.into()),
                    pwcet: None,
                    mbpta_tests: Vec::new(),
                }
            })
            .collect();
        let with = |c: &dyn Fn(usize) -> u64| -> Vec<(&str, u32, u32, u64)> {
            specs
                .iter()
                .enumerate()
                .map(|(i, s)| (s.name(), s.period(), s.phase(), c(i)))
                .collect()
        };
        let measured = with(&|i| tasks[i].exec_wall.max_ns);
        let rta_budget = (0..specs.len()).all(|i| budget(i).is_some()).then(|| {
            let b = with(&|i| budget(i).unwrap_or(u64::MAX));
            Schedulability::analyse("budget", frame_ns, &b)
        });
        let direct = self.table().direct_len();
        let prios = self.priorities();
        let chain_deadline = self.config().chain_deadline.map_or(frame_ns, |d| {
            u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
        });
        let mut groups = vec![GroupTiming {
            name: "frame (direct tasks)".into(),
            period_frames: 1,
            offset_frames: 0,
            priority: prios.first().copied().unwrap_or(0),
            deadline_ns: chain_deadline,
            releases: ev.counters.frames,
            deadline_misses: 0,
            cycle_slips: ev.counters.skipped,
            release_latency: Distribution::of(&ev.latency),
            response: Distribution::of(&ev.response),
        }];
        for (j, g) in ev.groups.iter().enumerate() {
            let s = &specs[direct + j];
            groups.push(GroupTiming {
                name: s.name().to_string(),
                period_frames: s.period(),
                offset_frames: s.phase(),
                priority: prios.get(j + 1).copied().unwrap_or(0),
                deadline_ns: frame_ns.saturating_mul(u64::from(s.period())),
                releases: g.releases,
                deadline_misses: g.deadline_misses,
                cycle_slips: g.cycle_slips,
                release_latency: Distribution::of(&g.latency),
                response: Distribution::of(&g.response),
            });
        }
        // RTA: the dispatcher's frame is the highest-priority group (its worst frame: every
        // direct task released), each LET task a group below it in rate-monotonic order.
        let rta = |basis: &str, c: &dyn Fn(usize) -> Option<u64>| -> Option<GroupRta> {
            let mut gs = vec![rta::RtaGroup {
                name: "frame".into(),
                period: frame_ns,
                deadline: chain_deadline,
                tasks: (0..direct)
                    .map(|i| Some((specs[i].name().to_string(), c(i)?)))
                    .collect::<Option<Vec<_>>>()?,
            }];
            for j in 0..ev.groups.len() {
                let s = &specs[direct + j];
                let t = frame_ns.saturating_mul(u64::from(s.period()));
                gs.push(rta::RtaGroup {
                    name: s.name().to_string(),
                    period: t,
                    deadline: t,
                    tasks: vec![(s.name().to_string(), c(direct + j)?)],
                });
            }
            let r = rta::group_response_times(&gs);
            let groups: Vec<_> = gs
                .iter()
                .zip(&r)
                .map(|(g, rs)| {
                    (
                        g.name.clone(),
                        g.deadline,
                        g.tasks
                            .iter()
                            .zip(rs)
                            .map(|((n, c), r)| (n.clone(), *c, r.value(), r.meets()))
                            .collect(),
                    )
                })
                .collect();
            Some(GroupRta {
                basis: basis.into(),
                schedulable: r.iter().flatten().all(|x| x.meets()),
                groups,
            })
        };
        let rta_groups: Vec<GroupRta> = [
            rta("measured_max", &|i| Some(tasks[i].exec_wall.max_ns)),
            rta("budget", &|i| budget(i)),
        ]
        .into_iter()
        .flatten()
        .collect();
        let report = TimingReport {
            worst_frame: self.worst_frame(),
            groups,
            rta_groups,
            clock: self.clock().kind(),
            frame_period_ns: frame_ns,
            overrun_policy: self.config().overrun,
            cpu_time: self.config().cpu_time,
            counters: ev.counters,
            release_latency: Distribution::of(&ev.latency),
            response: Distribution::of(&ev.response),
            rta_measured: Schedulability::analyse("measured_max", frame_ns, &measured),
            rta_budget,
            tasks,
            rt: None,
        };
        (report, PendingMbpta { samples })
    }
}

/// Every task's `pwcet_unavailable` in a report whose MBPTA has not run yet
/// ([`Executive::report_deferred`]).
pub const MBPTA_PENDING: &str = "MBPTA not run yet";

/// Each task's kept execution-time samples, for the MBPTA of a report built without it.
#[derive(Clone, Debug, Default)]
pub struct PendingMbpta {
    samples: Vec<Vec<u64>>,
}

impl PendingMbpta {
    /// Run the MBPTA ([`pwcet::analyse`]) of each task into `report`, the one built with these
    /// samples: the report [`Executive::report`] gives.
    pub fn complete(self, report: &mut TimingReport) {
        for (t, x) in report.tasks.iter_mut().zip(self.samples) {
            let m = pwcet::analyse(&x);
            t.pwcet_unavailable = m.result.as_ref().err().map(|e| e.to_string());
            t.pwcet = m.result.ok();
            t.mbpta_tests = m.tests;
        }
    }
}
