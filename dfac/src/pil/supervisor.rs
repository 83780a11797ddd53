//! The supervision of `dfac pil`'s two children (a controller and a plant process) as a pure
//! state machine: [`Supervisor`] and [`Ended::verdict`] (no processes or clocks; the tests
//! below have a row per rule), and [`supervise`], the polling loop that feeds it the children's
//! ends and termination requests and does what it decides. The command itself (its arguments,
//! the children's command lines, the results folder) is `crate::cli::pil`.
//!
//! The rules:
//! * a plant ending with 0 or 1 (TABLE 1 met or not) or a controller ending with 0 is a
//!   complete side; any other status (an exit code, or killed by a signal) is a failure;
//! * at the first poll that sees a termination request, it is forwarded once to every child
//!   still running; else at the first that sees a failure, SIGTERM goes to the other child
//!   (it need not wait for a connect or receive time-out to find out); after either, later
//!   requests and failures change nothing;
//! * a child still running a grace time after being told is killed, once;
//! * both ended: complete when no request came and both are complete; else failed, with the
//!   request's code (128 + n), or the first own input, I/O or re-entry failure (2, 3 or 5) of
//!   the child that failed first, else of the plant, else of the controller, or else 4 (a link
//!   failure is the other child's reaction to the first one's end).

use std::os::unix::process::ExitStatusExt as _;
use std::time::{Duration, Instant};

use dfac_ipc::process::Interrupted;

use crate::exit;

/// One of the two children.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Child {
    /// `dfac plant`: writes the results folder.
    Plant,
    /// `dfac controller`: writes `controller.json` and the log into it.
    Controller,
}

/// How a child ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// It exited with this code.
    Code(i32),
    /// A signal killed it.
    Signal(i32),
}

impl Status {
    /// The status of a reaped child (one that neither exited nor was killed cannot be reaped;
    /// it would read as signal 0).
    pub fn of(s: std::process::ExitStatus) -> Self {
        s.code()
            .map_or(Self::Signal(s.signal().unwrap_or(0)), Self::Code)
    }

    fn code(self) -> Option<i32> {
        match self {
            Self::Code(c) => Some(c),
            Self::Signal(_) => None,
        }
    }

    /// Not how a complete side ends: the plant exits 0 or 1 (its verdict), the controller 0.
    fn failed(self, child: Child) -> bool {
        match child {
            Child::Plant => !matches!(self.code(), Some(0 | 1)),
            Child::Controller => self.code() != Some(0),
        }
    }
}

impl std::fmt::Display for Status {
    /// `exit 3`, `killed by signal 9`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Code(c) => write!(f, "exit {c}"),
            Self::Signal(s) => write!(f, "killed by signal {s}"),
        }
    }
}

/// What the supervisor learns. One poll feeds the children that ended, then a pending
/// termination request, then the tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A child was reaped.
    Ended(Child, Status),
    /// A termination request to this process is pending.
    Terminate(Interrupted),
    /// The poll's end, this long after supervision began.
    Tick(Duration),
}

/// What the supervisor does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Action {
    /// Send this signal to these children (still running).
    Signal(i32, Vec<Child>),
    /// Kill these children: still running [`Supervisor::grace`] after being told.
    Kill(Vec<Child>),
    /// Both have ended: stop polling.
    Done(Ended),
}

/// How the two children ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ended {
    /// The plant's status.
    pub plant: Status,
    /// The controller's status.
    pub controller: Status,
    /// The termination request this process received (and forwarded), if any.
    pub stopped: Option<Interrupted>,
    /// The status of the child that failed first, if one did while the other ran.
    pub first_failed: Option<Status>,
}

/// The run's outcome from how its children ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Both complete: the results are assembled; `met`: the plant found TABLE 1 met.
    Complete {
        /// The plant exited 0.
        met: bool,
    },
    /// Failed or stopped: the exit code and what happened.
    Failed {
        /// Exit code.
        code: u8,
        /// "PIL processes ended with plant ..., controller ...".
        what: String,
        /// The termination request, when one stopped the run.
        stopped: Option<Interrupted>,
    },
}

impl Ended {
    /// The exit code and message of the run (the module's last rule).
    pub fn verdict(&self) -> Verdict {
        let (p, c) = (self.plant, self.controller);
        if self.stopped.is_none() && !p.failed(Child::Plant) && !c.failed(Child::Controller) {
            return Verdict::Complete {
                met: p == Status::Code(0),
            };
        }
        let what = format!("PIL processes ended with plant {p}, controller {c}");
        let code = match self.stopped {
            Some(i) => i.exit_code(),
            None => {
                // A child's own input or I/O failure or its re-entry decides (the first to
                // fail, else the other's); a link failure (4) is the other child's reaction to
                // it: both can end within one 10 ms poll, e.g. the plant's next send finding
                // the controller gone after its disk filled (seen in CI).
                let own = |s: Option<Status>| {
                    s.and_then(Status::code)
                        .filter(|c| matches!(c, 2 | 3 | 5))
                        .map(|c| c as u8)
                };
                own(self.first_failed)
                    .or(own(Some(p)))
                    .or(own(Some(c)))
                    .unwrap_or(exit::LINK)
            }
        };
        Verdict::Failed {
            code,
            what,
            stopped: self.stopped,
        }
    }
}

/// The supervision of both children as a state machine (see the module's rules).
#[derive(Clone, Debug)]
pub struct Supervisor {
    grace: Duration,
    plant: Option<Status>,
    controller: Option<Status>,
    /// A termination request seen in this poll, acted on at its tick.
    request: Option<Interrupted>,
    stopped: Option<Interrupted>,
    first_failed: Option<Status>,
    /// When the children were told to stop.
    told: Option<Duration>,
    killed: bool,
}

impl Supervisor {
    /// A supervisor of a run with frames of `period_ms` on the wall clock (0 in lockstep).
    pub fn new(period_ms: f64) -> Self {
        // A told child stops at its next frame boundary (at most one wall-clock period away)
        // and writes its partial results; 10 s is far beyond what writing them takes here.
        let grace = Duration::from_secs(10) + Duration::from_secs_f64(2e-3 * period_ms);
        Self {
            grace,
            plant: None,
            controller: None,
            request: None,
            stopped: None,
            first_failed: None,
            told: None,
            killed: false,
        }
    }

    /// How long a told child has before it is killed.
    pub fn grace(&self) -> Duration {
        self.grace
    }

    /// Whether `child` has been reaped.
    pub fn has_ended(&self, child: Child) -> bool {
        self.status(child).is_some()
    }

    fn status(&self, child: Child) -> Option<Status> {
        match child {
            Child::Plant => self.plant,
            Child::Controller => self.controller,
        }
    }

    fn running(&self) -> Vec<Child> {
        [Child::Plant, Child::Controller]
            .into_iter()
            .filter(|&c| !self.has_ended(c))
            .collect()
    }

    /// The action `event` calls for, if any.
    pub fn on(&mut self, event: Event) -> Option<Action> {
        match event {
            Event::Ended(child, status) => {
                let slot = match child {
                    Child::Plant => &mut self.plant,
                    Child::Controller => &mut self.controller,
                };
                slot.get_or_insert(status);
                let (plant, controller) = (self.plant?, self.controller?);
                Some(Action::Done(Ended {
                    plant,
                    controller,
                    stopped: self.stopped,
                    first_failed: self.first_failed,
                }))
            }
            Event::Terminate(i) => {
                if self.told.is_none() {
                    self.request = Some(i);
                }
                None
            }
            Event::Tick(now) => {
                if self.plant.is_some() && self.controller.is_some() {
                    return None;
                }
                if self.told.is_none() {
                    let signal = if let Some(i) = self.request.take() {
                        self.stopped = Some(i);
                        Some(i.signal)
                    } else {
                        self.first_failed = self
                            .plant
                            .filter(|s| s.failed(Child::Plant))
                            .or(self.controller.filter(|s| s.failed(Child::Controller)));
                        self.first_failed.map(|_| libc::SIGTERM)
                    };
                    if let Some(sig) = signal {
                        self.told = Some(now);
                        return Some(Action::Signal(sig, self.running()));
                    }
                }
                match self.told {
                    Some(t) if !self.killed && now.saturating_sub(t) > self.grace => {
                        self.killed = true;
                        Some(Action::Kill(self.running()))
                    }
                    _ => None,
                }
            }
        }
    }
}

/// Wait for both children of `dfac pil`, doing what [`Supervisor`] decides. Polled every
/// 10 ms (this process has nothing else to do).
pub fn supervise(
    plant: &mut std::process::Child,
    controller: &mut std::process::Child,
    period_ms: f64,
) -> std::io::Result<Ended> {
    let mut m = Supervisor::new(period_ms);
    let start = Instant::now();
    loop {
        for (which, child) in [
            (Child::Plant, &mut *plant),
            (Child::Controller, &mut *controller),
        ] {
            if m.has_ended(which) {
                continue;
            }
            if let Some(s) = child.try_wait()? {
                if let Some(Action::Done(end)) = m.on(Event::Ended(which, Status::of(s))) {
                    return Ok(end);
                }
            }
        }
        if let Some(i) = dfac_ipc::process::termination() {
            m.on(Event::Terminate(i));
        }
        match m.on(Event::Tick(start.elapsed())) {
            Some(Action::Signal(sig, to)) => {
                for c in to {
                    let child = if c == Child::Plant {
                        &*plant
                    } else {
                        &*controller
                    };
                    // Not reaped yet, so the pid is still this child's; one that has just
                    // exited cannot be signalled: fine.
                    let _ = dfac_ipc::process::send_signal(child.id(), sig);
                }
            }
            Some(Action::Kill(to)) => {
                for c in to {
                    let child = if c == Child::Plant {
                        &mut *plant
                    } else {
                        &mut *controller
                    };
                    eprintln!(
                        "dfac pil: pid {} still running {:?} after being told to stop: killed",
                        child.id(),
                        m.grace()
                    );
                    let _ = child.kill();
                }
            }
            Some(Action::Done(_)) | None => {}
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: Child = Child::Plant;
    const C: Child = Child::Controller;
    const INT: Interrupted = Interrupted {
        signal: libc::SIGINT,
    };
    const TERM: Interrupted = Interrupted {
        signal: libc::SIGTERM,
    };

    fn ended(c: Child, code: i32) -> Event {
        Event::Ended(c, Status::Code(code))
    }
    fn tick(ms: u64) -> Event {
        Event::Tick(Duration::from_millis(ms))
    }
    fn done(p: Status, c: Status, stopped: Option<Interrupted>, first: Option<Status>) -> Action {
        Action::Done(Ended {
            plant: p,
            controller: c,
            stopped,
            first_failed: first,
        })
    }

    /// One row per rule of the module doc: the events of a run in order, the action each
    /// calls for.
    #[test]
    fn supervision_rules() {
        use Status::{Code, Signal};
        let term = libc::SIGTERM;
        type Row = (&'static str, Vec<Event>, Vec<Option<Action>>);
        #[rustfmt::skip]
        let rows: Vec<Row> = vec![
            ("both complete: done",
             vec![ended(P, 0), tick(10), ended(C, 0)],
             vec![None, None, Some(done(Code(0), Code(0), None, None))]),
            ("a plant ending 1 (TABLE 1 not met) is complete: the controller is not told",
             vec![ended(P, 1), tick(10), tick(20_000)], vec![None, None, None]),
            ("a controller ending 0 first is complete",
             vec![ended(C, 0), tick(10)], vec![None, None]),
            ("the plant fails: SIGTERM to the controller at once",
             vec![ended(P, 3), tick(10), ended(C, 143)],
             vec![None, Some(Action::Signal(term, vec![C])), Some(done(Code(3), Code(143), None, Some(Code(3))))]),
            ("the controller fails: SIGTERM to the plant",
             vec![ended(C, 4), tick(10)], vec![None, Some(Action::Signal(term, vec![P]))]),
            ("killed by a signal is a failure",
             vec![Event::Ended(C, Signal(9)), tick(10)], vec![None, Some(Action::Signal(term, vec![P]))]),
            ("a termination request is forwarded to both",
             vec![Event::Terminate(INT), tick(10), ended(P, 130), ended(C, 130)],
             vec![None, Some(Action::Signal(libc::SIGINT, vec![P, C])), None, Some(done(Code(130), Code(130), Some(INT), None))]),
            ("a request and a failure in one poll: the request decides",
             vec![ended(P, 3), Event::Terminate(INT), tick(10), ended(C, 130)],
             vec![None, None, Some(Action::Signal(libc::SIGINT, vec![C])), Some(done(Code(3), Code(130), Some(INT), None))]),
            ("told once: a later request changes nothing",
             vec![ended(P, 3), tick(10), Event::Terminate(TERM), tick(20), ended(C, 143)],
             vec![None, Some(Action::Signal(term, vec![C])), None, None, Some(done(Code(3), Code(143), None, Some(Code(3))))]),
            ("still running after the grace: killed, once",
             vec![Event::Terminate(TERM), tick(0), tick(10_000), tick(10_001), tick(30_000)],
             vec![None, Some(Action::Signal(term, vec![P, C])), None, Some(Action::Kill(vec![P, C])), None]),
            ("only the child still running is killed",
             vec![ended(C, 2), tick(5), tick(10_006)],
             vec![None, Some(Action::Signal(term, vec![P])), Some(Action::Kill(vec![P]))]),
            ("both ended in one poll: no signal, no first failure",
             vec![ended(P, 3), ended(C, 4)],
             vec![None, Some(done(Code(3), Code(4), None, None))]),
            ("no request, no failure: nothing until both end",
             vec![tick(10), tick(60_000)], vec![None, None]),
        ];
        for (name, events, want) in rows {
            let mut m = Supervisor::new(0.0);
            let got: Vec<Option<Action>> = events.into_iter().map(|e| m.on(e)).collect();
            assert_eq!(got, want, "{name}");
        }
    }

    #[test]
    fn the_grace_covers_one_wall_clock_period_twice() {
        assert_eq!(Supervisor::new(0.0).grace(), Duration::from_secs(10));
        assert_eq!(Supervisor::new(1000.0).grace(), Duration::from_secs(12));
    }

    /// The exit code of every way the two can end.
    #[test]
    fn verdict_rules() {
        use Status::{Code, Signal};
        type Row = (
            &'static str,
            Status,
            Status,
            Option<Interrupted>,
            Option<Status>,
            Result<bool, u8>,
        );
        #[rustfmt::skip]
        let rows: &[Row] = &[
            ("complete, met", Code(0), Code(0), None, None, Ok(true)),
            ("complete, not met", Code(1), Code(0), None, None, Ok(false)),
            ("stopped, though both ended well", Code(0), Code(0), Some(TERM), None, Err(143)),
            ("stopped", Code(130), Code(130), Some(INT), None, Err(130)),
            ("the first failure's own code", Code(3), Code(4), None, Some(Code(3)), Err(3)),
            ("the first failed with a link failure: the other's own code", Code(4), Code(3), None, Some(Code(4)), Err(3)),
            ("the controller failed first: its code over the plant's", Code(3), Code(2), None, Some(Code(2)), Err(2)),
            ("the plant's own code before the controller's", Code(5), Code(2), None, None, Err(5)),
            ("re-entry", Code(5), Code(4), None, Some(Code(5)), Err(5)),
            ("no own failure: a link failure", Code(4), Signal(9), None, Some(Signal(9)), Err(4)),
            ("both killed", Signal(9), Signal(9), None, None, Err(4)),
            ("a controller failing after a complete plant", Code(0), Code(4), None, Some(Code(4)), Err(4)),
            ("a plant exit 1 with a failed controller", Code(1), Code(3), None, Some(Code(3)), Err(3)),
        ];
        for &(name, p, c, stopped, first, want) in rows {
            let e = Ended {
                plant: p,
                controller: c,
                stopped,
                first_failed: first,
            };
            let got = match e.verdict() {
                Verdict::Complete { met } => Ok(met),
                Verdict::Failed {
                    code,
                    what,
                    stopped: s,
                } => {
                    assert_eq!(s, stopped, "{name}");
                    assert_eq!(
                        what,
                        format!("PIL processes ended with plant {p}, controller {c}"),
                        "{name}"
                    );
                    Err(code)
                }
            };
            assert_eq!(got, want, "{name}");
        }
    }

    #[test]
    fn status_text() {
        use std::os::unix::process::ExitStatusExt as _;
        let exited = Status::of(std::process::ExitStatus::from_raw(3 << 8));
        let killed = Status::of(std::process::ExitStatus::from_raw(libc::SIGKILL));
        assert_eq!(
            (exited, exited.to_string()),
            (Status::Code(3), "exit 3".into())
        );
        assert_eq!(
            (killed, killed.to_string()),
            (Status::Signal(9), "killed by signal 9".into())
        );
    }
}
