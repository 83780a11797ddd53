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
    (0..tasks.len())
        .map(|i| response_time(tasks[i], &tasks[..i]))
        .collect()
}

fn response_time(task: RtaTask, higher: &[RtaTask]) -> Response {
    let mut r = task.c + higher.iter().map(|h| h.c).sum::<u64>();
    loop {
        if r > task.t {
            return Response::Misses(r);
        }
        let next = task.c
            + higher
                .iter()
                .map(|h| r.div_ceil(h.t.max(1)) * h.c)
                .sum::<u64>();
        if next == r {
            return Response::Meets(r);
        }
        r = next;
    }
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

    #[test]
    fn frame_demand_over_the_hyperperiod() {
        // Periods 1, 2 (offset 1), 4 (offset 1): frame 1 holds all three.
        assert_eq!(frame_demand(&[(1, 0, 10), (2, 1, 5), (4, 1, 7)]), 22);
        assert_eq!(frame_demand(&[(1, 0, 10), (2, 0, 5), (4, 1, 7)]), 17);
    }
}
