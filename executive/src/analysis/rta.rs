//! Schedulability: utilisation, the Liu-Layland bound, exact response-time analysis, and the
//! executive's own frame-demand check.
//!
//! Response-time analysis (Joseph & Pandya; Audsley et al.) for fixed priorities with implicit
//! deadlines `D_i = T_i`: the worst-case response of task `i` is the least fixed point of
//! `R = C_i + sum_{j in hp(i)} ceil(R / T_j) C_j`, iterated from `R_0 = sum_{j <= i} C_j`; the
//! iteration stops at the fixed point (schedulable) or once `R > D_i` (a deadline miss). It is
//! exact for preemptive fixed-priority scheduling with simultaneous release (the critical
//! instant). This executive runs a frame's tasks without preemption, in priority order, so it
//! also reports the frame demand: the largest sum of `C_i` released in one frame over the
//! hyperperiod, which must fit in one base frame for no overrun.
//!
//! Times are integers (any unit, ns in the executive) so that the iteration is exact.
//!
//! For a preemptive executive with rate groups (one thread per rate, at one priority, running
//! its tasks in precedence order) see [`RtaGroup`] and [`group_response_times`].

/// One task for the analysis: worst-case execution time `c` and period `t` (= deadline).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RtaTask {
    /// Worst-case execution time.
    pub c: u64,
    /// Period and deadline.
    pub t: u64,
}

/// Result of the response-time iteration for one task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Response {
    /// The least fixed point `R <= D`.
    Meets(u64),
    /// The iteration passed the deadline at this value.
    Misses(u64),
}

impl Response {
    /// Whether the deadline is met.
    pub fn meets(self) -> bool {
        matches!(self, Response::Meets(_))
    }
    /// The fixed point, or the first iterate past the deadline.
    pub fn value(self) -> u64 {
        match self {
            Response::Meets(r) | Response::Misses(r) => r,
        }
    }
}

/// `sum C_i / T_i`.
pub fn utilisation(tasks: &[RtaTask]) -> f64 {
    tasks.iter().map(|k| k.c as f64 / k.t as f64).sum()
}

/// Liu & Layland's sufficient bound for rate-monotonic scheduling: `n (2^(1/n) - 1)`.
pub fn liu_layland_bound(n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let n = n as f64;
    n * (2f64.powf(1.0 / n) - 1.0)
}

/// Worst-case response times of `tasks`, given in priority order (first = highest).
pub fn response_times(tasks: &[RtaTask]) -> Vec<Response> {
    let ct: Vec<(u64, u64)> = tasks.iter().map(|k| (k.c, k.t)).collect();
    (0..tasks.len())
        .map(|i| fixed_point(tasks[i].c, &ct[..i], tasks[i].t))
        .collect()
}

/// The least fixed point of `R = own + sum_{(c, t) in higher} ceil(R / t) c`, iterated from
/// `R_0 = own + sum c` (a lower bound, so the iterates rise monotonically to the least fixed
/// point), or the first iterate past `deadline`. Saturating, so huge inputs end in a miss
/// rather than an overflow; a period of 0 counts as 1.
fn fixed_point(own: u64, higher: &[(u64, u64)], deadline: u64) -> Response {
    let interference = |r: u64| {
        higher.iter().fold(0u64, |acc, &(c, t)| {
            acc.saturating_add(r.div_ceil(t.max(1)).saturating_mul(c))
        })
    };
    let mut r = higher
        .iter()
        .fold(own, |acc, &(c, _)| acc.saturating_add(c));
    loop {
        if r > deadline {
            return Response::Misses(r);
        }
        let next = own.saturating_add(interference(r));
        if next == r {
            return Response::Meets(r);
        }
        r = next;
    }
}

/// A rate group of a preemptive fixed-priority executive: one thread at one priority that,
/// every `period`, is released and runs `tasks` one after the other in precedence order.
///
/// Times in ns (any integer unit works). `deadline <= period` is a constrained deadline for
/// the whole chain, measured from the group's release; every task of the chain is checked
/// against it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RtaGroup {
    /// For reports.
    pub name: String,
    /// Release period `T`.
    pub period: u64,
    /// Relative deadline `D <= T` of the chain's end.
    pub deadline: u64,
    /// `(name, worst-case execution time)` in precedence order.
    pub tasks: Vec<(String, u64)>,
}

impl RtaGroup {
    /// The group's job execution time: the sum of its tasks' `C`.
    pub fn c(&self) -> u64 {
        self.tasks
            .iter()
            .fold(0u64, |acc, (_, c)| acc.saturating_add(*c))
    }
}

/// `sum_i C_i / T_i` over groups, `C_i` the sum of the group's task times.
pub fn group_utilisation(groups: &[RtaGroup]) -> f64 {
    groups
        .iter()
        .map(|g| g.c() as f64 / g.period.max(1) as f64)
        .sum()
}

/// Worst-case response time of every task of every group, measured from its group's release;
/// `groups` in priority order (first = highest; rate-monotonic: shorter period first),
/// result indexed `[group][task]`. A group's verdict is its last task's entry.
///
/// Response-time analysis (Joseph & Pandya 1986, with Audsley et al. 1993 for constrained
/// deadlines `D <= T`): task `j` of group `i` finishes when the processor has done the
/// chain's prefix `C_i0 + ... + C_ij` plus all the higher-priority work released before
/// then, so its response is the least fixed point of
/// `R = sum_{k <= j} C_ik + sum_{h in hp(i)} ceil(R / T_h) C_h`, `C_h` the whole job of group
/// `h` (all higher-priority work released so far runs before group `i` resumes).
/// The iteration stops at the fixed point or as soon as `R > D_i` (a miss, reported with
/// that iterate). A deadline above the period is checked as `min(D, T)`: beyond `T` the
/// group's own previous job would interfere, which this analysis does not model.
///
/// Release offsets are not modelled: all groups are released together (the critical
/// instant, Liu & Layland 1973), which is the worst case for independent groups with
/// `D <= T`. The bound is therefore safe for an executive that staggers harmonic rate groups
/// with offsets (offsets can only take interference away), possibly pessimistic there.
/// Blocking (shared resources, non-preemptible sections) and release jitter are not included.
pub fn group_response_times(groups: &[RtaGroup]) -> Vec<Vec<Response>> {
    let ct: Vec<(u64, u64)> = groups.iter().map(|g| (g.c(), g.period)).collect();
    groups
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let deadline = g.deadline.min(g.period);
            let mut prefix = 0u64;
            g.tasks
                .iter()
                .map(|(_, c)| {
                    prefix = prefix.saturating_add(*c);
                    fixed_point(prefix, &ct[..i], deadline)
                })
                .collect()
        })
        .collect()
}

/// The largest total execution time released in one frame over the hyperperiod:
/// `max_k sum_{i released in k} c_i`, with `(period, offset, c)` per task in frames.
pub fn frame_demand(tasks: &[(u32, u32, u64)]) -> u64 {
    let hyper = tasks.iter().map(|t| t.0).max().unwrap_or(1).max(1);
    (0..hyper)
        .map(|k| {
            tasks
                .iter()
                .filter(|(p, o, _)| k % (*p).max(1) == *o)
                .map(|t| t.2)
                .sum()
        })
        .max()
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Response::{Meets, Misses};

    fn check(ct: &[(u64, u64)], expected: &[Response]) {
        let tasks: Vec<RtaTask> = ct.iter().map(|&(c, t)| RtaTask { c, t }).collect();
        assert_eq!(response_times(&tasks), expected);
    }

    #[test]
    fn textbook_cases() {
        // Burns & Wellings' classic: (C, T) = (3, 7), (3, 12), (5, 20); U = 0.929 is above
        // the Liu-Layland bound for 3 tasks (0.780), yet the set is schedulable.
        // R_c: 11 -> 5 + 2*3 + 1*3 = 14 -> 5 + 2*3 + 2*3 = 17 -> 5 + 3*3 + 2*3 = 20
        //      -> 5 + ceil(20/7)*3 + ceil(20/12)*3 = 5 + 9 + 6 = 20 (fixed point, = D).
        // R_b: 6 -> 3 + ceil(6/7)*3 = 6.
        check(
            &[(3, 7), (3, 12), (5, 20)],
            &[Meets(3), Meets(6), Meets(20)],
        );

        // T = (4, 5, 20), C = (1, 2, 5): U = 0.25 + 0.4 + 0.25 = 0.9.
        // R_2: 3 -> 2 + ceil(3/4)*1 = 3.
        // R_3: 8 -> 5 + 2*1 + 2*2 = 11 -> 5 + 3 + 3*2 = 14 -> 5 + 4 + 3*2 = 15
        //      -> 5 + ceil(15/4) + ceil(15/5)*2 = 5 + 4 + 6 = 15 (fixed point <= 20).
        check(&[(1, 4), (2, 5), (5, 20)], &[Meets(1), Meets(3), Meets(15)]);

        // Rate-monotonic is not optimal at U = 1 for non-harmonic periods (Liu & Layland):
        // (C, T) = (2, 4), (5, 10). R_2: 7 -> 5 + 2*2 = 9 -> 5 + 3*2 = 11 > 10: miss.
        check(&[(2, 4), (5, 10)], &[Meets(2), Misses(11)]);

        // Harmonic periods reach U = 1: (1, 2), (1, 4), (2, 8).
        // R_3: 4 -> 2 + 2*1 + 1*1 = 5 -> 2 + 3 + 2 = 7 -> 2 + 4 + 2 = 8 -> 8 (= D).
        check(&[(1, 2), (1, 4), (2, 8)], &[Meets(1), Meets(2), Meets(8)]);
    }

    #[test]
    fn liu_layland_bound_values() {
        // n = 1: 1; n = 2: 2(sqrt 2 - 1) = 0.828427; n = 3: 0.779763; n -> inf: ln 2.
        assert!((liu_layland_bound(1) - 1.0).abs() < 1e-12);
        assert!((liu_layland_bound(2) - 0.828_427_124_746).abs() < 1e-9);
        assert!((liu_layland_bound(3) - 0.779_763_149_684).abs() < 1e-9);
        assert!((liu_layland_bound(100_000) - 2f64.ln()).abs() < 1e-5);
        let u = utilisation(&[RtaTask { c: 3, t: 7 }, RtaTask { c: 3, t: 12 }]);
        assert!((u - (3.0 / 7.0 + 0.25)).abs() < 1e-12);
    }

    /// Groups from `(period, deadline, task C's)`, in priority order.
    fn groups(spec: &[(u64, u64, &[u64])]) -> Vec<RtaGroup> {
        spec.iter()
            .enumerate()
            .map(|(i, &(period, deadline, cs))| RtaGroup {
                name: format!("g{i}"),
                period,
                deadline,
                tasks: cs
                    .iter()
                    .enumerate()
                    .map(|(j, &c)| (format!("g{i}t{j}"), c))
                    .collect(),
            })
            .collect()
    }

    /// Brute-force preemptive fixed-priority schedule from the critical instant, in unit time
    /// steps: every group is released at 0 and then every period while `now < releases_until`;
    /// each step goes to the highest-priority group with a pending job, which works on the
    /// current task of its oldest job (a group's jobs and tasks run in order on its thread).
    /// Returns `[group][job][task]`: the response from the job's release, `None` if the task
    /// had not finished at `horizon`. Task times must be >= 1.
    fn simulate(gs: &[RtaGroup], releases_until: u64, horizon: u64) -> Vec<Vec<Vec<Option<u64>>>> {
        assert!(gs
            .iter()
            .all(|g| g.period > 0 && g.tasks.iter().all(|t| t.1 > 0)));
        let mut out: Vec<Vec<Vec<Option<u64>>>> = vec![Vec::new(); gs.len()];
        // Per group: pending jobs as (job index, release), oldest first.
        let mut pending: Vec<std::collections::VecDeque<(usize, u64)>> =
            vec![Default::default(); gs.len()];
        // Per group: (current task of the oldest job, its time left; 0 = not started).
        let mut cursor = vec![(0usize, 0u64); gs.len()];
        for now in 0..horizon {
            for (g, grp) in gs.iter().enumerate() {
                if now < releases_until && now % grp.period == 0 {
                    let job = out[g].len();
                    out[g].push(vec![None; grp.tasks.len()]);
                    if !grp.tasks.is_empty() {
                        pending[g].push_back((job, now));
                    }
                }
            }
            let Some(g) = (0..gs.len()).find(|&g| !pending[g].is_empty()) else {
                continue;
            };
            let (job, release) = pending[g][0];
            let (task, left) = &mut cursor[g];
            if *left == 0 {
                *left = gs[g].tasks[*task].1;
            }
            *left -= 1;
            if *left == 0 {
                out[g][job][*task] = Some(now + 1 - release);
                *task += 1;
                if *task == gs[g].tasks.len() {
                    *task = 0;
                    pending[g].pop_front();
                }
            }
        }
        out
    }

    /// The analysis gives `expected`, and the simulated first jobs agree with every `Meets`.
    fn check_groups(spec: &[(u64, u64, &[u64])], expected: &[&[Response]]) {
        let gs = groups(spec);
        let got = group_response_times(&gs);
        assert_eq!(got, expected);
        let hyper = gs.iter().map(|g| g.period).max().unwrap();
        let sim = simulate(&gs, hyper, 2 * hyper);
        for (g, rs) in got.iter().enumerate() {
            for (j, r) in rs.iter().enumerate() {
                if let Meets(r) = r {
                    assert_eq!(sim[g][0][j], Some(*r), "group {g} task {j}");
                }
            }
        }
    }

    #[test]
    fn rate_group_cases() {
        // (a) 10 Hz chain C = 2, 3, 1 ms (C_h = 6), T = 100, D = 40, above a 1 Hz task of
        // 150 ms, T = D = 1000. The 10 Hz group has no interference: R = 2, 2+3 = 5, 5+1 = 6.
        // 1 Hz: R_0 = 150 + 6 = 156 -> 150 + ceil(156/100)*6 = 150 + 12 = 162
        //       -> 150 + ceil(162/100)*6 = 162 (fixed point): preempted at 100 for 6 ms.
        let a: &[(u64, u64, &[u64])] = &[(100, 40, &[2, 3, 1]), (1000, 1000, &[150])];
        check_groups(a, &[&[Meets(2), Meets(5), Meets(6)], &[Meets(162)]]);
        // The same in ns: ceil(kR / kT) = ceil(R / T), so every response scales by k.
        const MS: u64 = 1_000_000;
        let ns = groups(&[
            (100 * MS, 40 * MS, &[2 * MS, 3 * MS, MS]),
            (1000 * MS, 1000 * MS, &[150 * MS]),
        ]);
        assert_eq!(
            group_response_times(&ns),
            [
                vec![Meets(2 * MS), Meets(5 * MS), Meets(6 * MS)],
                vec![Meets(162 * MS)]
            ]
        );
        // U = 6/100 + 150/1000 = 0.21.
        assert!((group_utilisation(&groups(a)) - 0.21).abs() < 1e-12);

        // (b) The slow group misses through preemption although its own C = 45 < D = 100 and
        // U = 20/40 + 45/100 = 0.95 < 1 (non-harmonic periods: with harmonic periods and
        // implicit deadlines rate-monotonic schedules anything up to U = 1).
        // Fast: 10, 20. Slow: R_0 = 45 + 20 = 65 -> 45 + ceil(65/40)*20 = 85
        //       -> 45 + ceil(85/40)*20 = 105 > 100: miss (preempted at 0, 40 and 80).
        check_groups(
            &[(40, 40, &[10, 10]), (100, 100, &[45])],
            &[&[Meets(10), Meets(20)], &[Misses(105)]],
        );
        // Harmonic but overloaded, U = 5/10 + 25/40 = 1.125: C = 25 < D = 40, yet
        // R_0 = 25 + 5 = 30 -> 25 + ceil(30/10)*5 = 40 -> 25 + ceil(40/10)*5 = 45 > 40.
        check_groups(
            &[(10, 10, &[3, 2]), (40, 40, &[25])],
            &[&[Meets(3), Meets(5)], &[Misses(45)]],
        );

        // (c) A 100 Hz task (C = 4, T = D = 10) above a 10 Hz chain C = 5, 6, 4 with a
        // constrained deadline D = 20 < T = 100.
        // Task 0: 5 + 4 = 9 -> 5 + ceil(9/10)*4 = 9.
        // Task 1: prefix 11: 15 -> 11 + ceil(15/10)*4 = 19 -> 19 (<= 20).
        // Task 2: prefix 15: 19 -> 15 + ceil(19/10)*4 = 23 > 20: the chain's end misses.
        check_groups(
            &[(10, 10, &[4]), (100, 20, &[5, 6, 4])],
            &[&[Meets(4)], &[Meets(9), Meets(19), Misses(23)]],
        );
        // With the implicit deadline D = T = 100 it is met: 23 -> 15 + ceil(23/10)*4 = 27
        // -> 15 + ceil(27/10)*4 = 27.
        check_groups(
            &[(10, 10, &[4]), (100, 100, &[5, 6, 4])],
            &[&[Meets(4)], &[Meets(9), Meets(19), Meets(27)]],
        );
        // Intermediate tasks are held to the group's deadline too: with D = 18 task 1's
        // first iterate past 15 is 19 > 18, and task 2's R_0 = 15 + 4 = 19 > 18 already.
        check_groups(
            &[(10, 10, &[4]), (100, 18, &[5, 6, 4])],
            &[&[Meets(4)], &[Meets(9), Misses(19), Misses(19)]],
        );

        // (d) Three groups at 1, 10 and 100 frames of 10 ms (100, 10 and 1 Hz), implicit
        // deadlines: C = (1, 2) -> 3, (10, 15) -> 25, (100, 200) -> 300; U = 0.3 + 0.25 + 0.3.
        // 100 Hz: 1, 3.
        // 10 Hz task 0: 13 -> 10 + ceil(13/10)*3 = 16 -> 10 + 2*3 = 16.
        // 10 Hz task 1: 28 -> 25 + 3*3 = 34 -> 25 + 4*3 = 37 -> 37.
        // 1 Hz task 0 (prefix 100): 128 -> 100 + 13*3 + 2*25 = 189 -> 100 + 19*3 + 2*25 = 207
        //   -> 100 + 21*3 + 3*25 = 238 -> 100 + 24*3 + 3*25 = 247 -> 100 + 25*3 + 3*25 = 250
        //   -> 250.
        // 1 Hz task 1 (prefix 300): 328 -> 300 + 33*3 + 4*25 = 499 -> 300 + 50*3 + 5*25 = 575
        //   -> 300 + 58*3 + 6*25 = 624 -> 300 + 63*3 + 7*25 = 664 -> 300 + 67*3 + 7*25 = 676
        //   -> 300 + 68*3 + 7*25 = 679 -> 300 + 68*3 + 7*25 = 679.
        check_groups(
            &[
                (10, 10, &[1, 2]),
                (100, 100, &[10, 15]),
                (1000, 1000, &[100, 200]),
            ],
            &[
                &[Meets(1), Meets(3)],
                &[Meets(16), Meets(37)],
                &[Meets(250), Meets(679)],
            ],
        );
    }

    #[test]
    fn rate_group_edge_cases() {
        // Groups of one task with D = T are the plain task analysis (Burns & Wellings' set).
        let gs = groups(&[(7, 7, &[3]), (12, 12, &[3]), (20, 20, &[5])]);
        let plain = response_times(&[
            RtaTask { c: 3, t: 7 },
            RtaTask { c: 3, t: 12 },
            RtaTask { c: 5, t: 20 },
        ]);
        let flat: Vec<Response> = group_response_times(&gs).into_iter().flatten().collect();
        assert_eq!(flat, plain);
        // An empty group has no responses and no interference.
        check_groups(&[(10, 10, &[]), (20, 20, &[7])], &[&[], &[Meets(7)]]);
        // A deadline past the period is checked as the period: 12 > min(50, 10).
        check_groups(&[(10, 50, &[12])], &[&[Misses(12)]]);
        assert!(group_response_times(&[]).is_empty());
        assert_eq!(group_utilisation(&[]), 0.0);
    }

    /// Knuth's MMIX linear congruential generator; deterministic, no crate.
    struct Lcg(u64);

    impl Lcg {
        fn below(&mut self, n: u64) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 33) % n
        }
    }

    #[test]
    fn group_analysis_matches_brute_force_simulation() {
        let mut rng = Lcg(0x5eed);
        let (mut met, mut missed, mut all_met_sets) = (0, 0, 0);
        for _ in 0..500 {
            // 1..=4 groups, harmonic periods (each 2..=4 times the previous), 1..=3 tasks of
            // C >= 1 each, half of the groups with a constrained deadline in [T/2, T].
            let n = 1 + rng.below(4);
            let mut period = 2 + rng.below(6);
            let mut gs = Vec::new();
            for i in 0..n {
                if i > 0 {
                    period *= 2 + rng.below(3);
                }
                let k = 1 + rng.below(3);
                let cmax = (2 * period / (n * k)).max(1);
                let deadline = if rng.below(2) == 0 {
                    period
                } else {
                    period - rng.below(period / 2 + 1)
                };
                gs.push(RtaGroup {
                    name: format!("g{i}"),
                    period,
                    deadline,
                    tasks: (0..k)
                        .map(|j| (format!("g{i}t{j}"), 1 + rng.below(cmax)))
                        .collect(),
                });
            }
            let hyper = period;
            let analysed = group_response_times(&gs);
            let sim = simulate(&gs, hyper, 2 * hyper);
            for (g, rs) in analysed.iter().enumerate() {
                let d = gs[g].deadline.min(gs[g].period);
                for (j, r) in rs.iter().enumerate() {
                    let first = sim[g][0][j];
                    match *r {
                        // The critical-instant job takes exactly the fixed point.
                        Meets(r) => {
                            met += 1;
                            assert_eq!(first, Some(r), "{gs:?}: group {g} task {j}");
                        }
                        // The iterates are lower bounds: the real response is past both.
                        Misses(r) => {
                            missed += 1;
                            assert!(
                                first.is_none_or(|s| s >= r && s > d),
                                "{gs:?}: group {g} task {j}: {first:?} vs {r}"
                            );
                        }
                    }
                }
            }
            // When everything meets, no job in the hyperperiod takes longer than the
            // critical-instant one.
            if analysed.iter().flatten().all(|r| r.meets()) {
                all_met_sets += 1;
                for (g, rs) in analysed.iter().enumerate() {
                    for job in &sim[g] {
                        for (j, r) in rs.iter().enumerate() {
                            assert!(job[j].is_some_and(|s| s <= r.value()), "{gs:?}");
                        }
                    }
                }
            }
        }
        // Both outcomes are exercised.
        assert!(
            met > 200 && missed > 200 && all_met_sets > 50,
            "{met} {missed} {all_met_sets}"
        );
    }

    #[test]
    fn frame_demand_over_the_hyperperiod() {
        // Periods 1, 2 (offset 1), 4 (offset 1): frame 1 holds all three.
        assert_eq!(frame_demand(&[(1, 0, 10), (2, 1, 5), (4, 1, 7)]), 22);
        assert_eq!(frame_demand(&[(1, 0, 10), (2, 0, 5), (4, 1, 7)]), 17);
    }
}
