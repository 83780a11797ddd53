//! The off-nominal policies of a wall-clock PIL run as pure state machines: what each side
//! does with the frames it finds at a release, with no clock, link or model in them (the
//! module doc of `pil` states the rules; the tests below have one row per rule).

use dfac_ipc::transport::{Drained, Received};
use dfac_ipc::{CommandFrame, SensorFrame};

use crate::link::LinkCounters;

/// Frames in a row without a fresh sensor frame after which the controller enters safe mode
/// (three frames, the detection window of a dead peer).
pub const SAFE_AFTER: u32 = 3;

/// How the plant found the command due at a release (one [`LinkCounters`] field each).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CommandState {
    /// The due command, applied.
    Fresh,
    /// Only older ones, the newest applied late.
    Stale,
    /// Nothing usable (nothing new, or only repeats): the last command held.
    #[default]
    Missing,
    /// Only a newer one, kept for its own interval; the last command held.
    Ahead,
}

impl CommandState {
    /// Its name in `link.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Stale => "stale",
            Self::Missing => "missing",
            Self::Ahead => "ahead",
        }
    }
}

/// The plant's command selection (command k-1 due at release k).
#[derive(Debug, Default)]
pub struct CommandPolicy {
    /// A command that arrived ahead of its interval, kept for it.
    pending: Option<Received<CommandFrame>>,
    /// The newest command frame number seen.
    last_seen: Option<u64>,
}

/// What the plant does at one release.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Selected {
    /// How the due command was found.
    pub state: CommandState,
    /// The command to apply; None: hold the last one applied.
    pub apply: Option<Received<CommandFrame>>,
}

impl CommandPolicy {
    /// The command for the release whose due command is `due`, from what the link held
    /// (`d`); every outcome counted in `counters`.
    pub fn select(
        &mut self,
        due: u64,
        d: &Drained<CommandFrame>,
        counters: &mut LinkCounters,
    ) -> Selected {
        counters.superseded += u64::from(d.superseded);
        // Candidates in arrival order: the one kept from the last release (it was ahead, so
        // not older than due), then what arrived since. Frames already seen are repeats;
        // every candidate is newer than anything applied.
        let mut cands: [Option<Received<CommandFrame>>; 3] = [self.pending.take(), None, None];
        for (slot, r) in [d.previous, d.newest].into_iter().enumerate() {
            let Some(r) = r else { continue };
            let f = r.frame.frame;
            if self.last_seen.is_some_and(|l| f <= l) {
                counters.repeated += 1;
                continue;
            }
            counters.gap_frames += f - self.last_seen.map_or(0, |l| l + 1);
            self.last_seen = Some(f);
            cands[slot + 1] = Some(r);
        }
        let all = || cands.iter().flatten();
        let on_time = all().find(|c| c.frame.frame == due).copied();
        let late = all().rev().find(|c| c.frame.frame < due).copied();
        self.pending = all()
            .filter(|c| c.frame.frame > due)
            .min_by_key(|c| c.frame.frame)
            .copied();
        let (state, apply) = match (on_time, late) {
            (Some(r), _) => (CommandState::Fresh, Some(r)),
            (None, Some(r)) => (CommandState::Stale, Some(r)),
            (None, None) if self.pending.is_some() => (CommandState::Ahead, None),
            (None, None) => (CommandState::Missing, None),
        };
        match state {
            CommandState::Fresh => counters.fresh += 1,
            CommandState::Stale => counters.stale += 1,
            CommandState::Ahead => counters.ahead += 1,
            CommandState::Missing => counters.missing += 1,
        }
        Selected { state, apply }
    }
}

/// How the controller found the sensor frame due at its release.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SensorState {
    /// Frame k arrived.
    Fresh,
    /// Only a newer frame: this release is late.
    Ahead,
    /// Only older frames (discarded: their instant has passed).
    Stale,
    /// Nothing new.
    Missing,
}

/// The controller's sensor policy (sensor frame k due at release k).
#[derive(Debug, Default)]
pub struct SensorPolicy {
    /// The last frame number the DFAC stepped on (None before frame 0).
    stepped: Option<u64>,
    /// The newest sensor frame number taken.
    last_taken: Option<u64>,
    /// Releases in a row without a measured frame.
    without_fresh: u32,
    /// The first safe-mode frame, once latched.
    safe_from: Option<u64>,
}

/// What the controller does at one release: step the DFAC through `first..=target`, on the
/// frames received ([`Plan::frame`]) and predicted on the others, and send the target's
/// command; in safe mode, send the safe command for `target` instead.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    /// How the due frame was found.
    pub state: SensorState,
    /// First frame number to step.
    pub first: u64,
    /// Last frame number to step, whose command is sent.
    pub target: u64,
    /// Safe mode is latched: the safe command, no DFAC step.
    pub safe: bool,
    got: [Option<Received<SensorFrame>>; 2],
}

impl Plan {
    /// The sensor frame numbered `j`, if it was received at this release.
    pub fn frame(&self, j: u64) -> Option<Received<SensorFrame>> {
        self.got
            .iter()
            .flatten()
            .find(|r| r.frame.frame == j)
            .copied()
    }
}

impl SensorPolicy {
    /// The plan for release `k`, given what the link held (`d`) and whether the liveness
    /// watch has lost the plant; None when frame k was already answered by an earlier,
    /// late-running release. Every outcome counted in `counters`.
    pub fn plan(
        &mut self,
        k: u64,
        d: &Drained<SensorFrame>,
        peer_lost: bool,
        counters: &mut LinkCounters,
    ) -> Option<Plan> {
        // What arrived since the last release, in order; frames already taken are repeats.
        let mut got: [Option<Received<SensorFrame>>; 2] = [None, None];
        for (slot, r) in [d.previous, d.newest].into_iter().enumerate() {
            let Some(r) = r else { continue };
            let f = r.frame.frame;
            if self.last_taken.is_some_and(|l| f <= l) {
                counters.repeated += 1;
                continue;
            }
            counters.gap_frames += f - self.last_taken.map_or(0, |l| l + 1);
            self.last_taken = Some(f);
            got[slot] = Some(r);
        }
        let newest = got.iter().flatten().map(|r| r.frame.frame).max();
        // Answer up to the newest frame number known (k, or later if this release is late);
        // never a frame already answered.
        let first = self.stepped.map_or(0, |s| s + 1);
        let target = newest.map_or(k, |f| f.max(k));
        if target < first {
            return None;
        }
        counters.superseded += u64::from(d.superseded);
        let mut plan = Plan {
            state: SensorState::Missing,
            first,
            target,
            safe: false,
            got,
        };
        plan.state = if plan.frame(k).is_some() {
            counters.fresh += 1;
            SensorState::Fresh
        } else if newest.is_some_and(|f| f > k) {
            counters.ahead += 1;
            SensorState::Ahead
        } else if newest.is_some() {
            counters.stale += 1;
            SensorState::Stale
        } else {
            counters.missing += 1;
            SensorState::Missing
        };
        let measured_any = (first..=target).any(|j| plan.frame(j).is_some());
        self.without_fresh = if measured_any {
            0
        } else {
            self.without_fresh + 1
        };
        if self.safe_from.is_none() && (self.without_fresh >= SAFE_AFTER || peer_lost) {
            self.safe_from = Some(target);
        }
        plan.safe = self.safe_from.is_some();
        self.stepped = Some(target);
        Some(plan)
    }

    /// The first safe-mode frame, once latched (for the rest of the run).
    pub fn safe_from(&self) -> Option<u64> {
        self.safe_from
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dfac_ipc::Stamp;

    fn rx<T: Default>(frame: u64, set: impl Fn(&mut T, u64)) -> Received<T> {
        let mut f = T::default();
        set(&mut f, frame);
        Received {
            frame: f,
            stamp: Stamp::default(),
            taken_ns: 0,
        }
    }

    fn cmd(f: u64) -> Received<CommandFrame> {
        rx(f, |c: &mut CommandFrame, f| c.frame = f)
    }

    fn sen(f: u64) -> Received<SensorFrame> {
        rx(f, |s: &mut SensorFrame, f| s.frame = f)
    }

    fn drained<T: Copy>(previous: Option<Received<T>>, newest: Option<Received<T>>) -> Drained<T> {
        Drained {
            newest,
            previous,
            superseded: u32::from(previous.is_some()),
        }
    }

    /// One row per plant rule of the module doc: (rule, releases before (due, previous,
    /// newest), due, link's
    /// previous and newest, state, applied, kept for later, repeats, gap frames).
    #[test]
    fn plant_command_rules() {
        type Row = (
            &'static str,
            &'static [(u64, Option<u64>, Option<u64>)],
            u64,
            (Option<u64>, Option<u64>),
            CommandState,
            Option<u64>,
            Option<u64>,
            u64,
            u64,
        );
        #[rustfmt::skip]
        let rows: &[Row] = &[
            ("fresh", &[(3, None, Some(3))], 4, (None, Some(4)), CommandState::Fresh, Some(4), None, 0, 0),
            // Woke late: k-1 and k together; k-1 applied over its own interval, k kept.
            ("fresh, late wake-up", &[(3, None, Some(3))], 4, (Some(4), Some(5)), CommandState::Fresh, Some(4), Some(5), 0, 0),
            // ... and k applied at the next release from what was kept.
            ("fresh, kept from before", &[(3, None, Some(3)), (4, Some(4), Some(5))], 5, (None, None), CommandState::Fresh, Some(5), None, 0, 0),
            ("stale: the newest older one", &[(1, None, Some(1))], 4, (None, Some(2)), CommandState::Stale, Some(2), None, 0, 0),
            ("ahead: kept, not applied early", &[(3, None, Some(3))], 4, (None, Some(6)), CommandState::Ahead, None, Some(6), 0, 2),
            ("missing: hold", &[(3, None, Some(3))], 4, (None, None), CommandState::Missing, None, None, 0, 0),
            ("repeat: hold", &[(3, None, Some(3))], 4, (None, Some(3)), CommandState::Missing, None, None, 1, 0),
            ("gap, the newest applied late", &[(0, None, Some(0))], 4, (None, Some(3)), CommandState::Stale, Some(3), None, 0, 2),
        ];
        for (rule, before, due, (prev, newest), state, applied, kept, repeats, gaps) in rows {
            let mut p = CommandPolicy::default();
            let mut c = LinkCounters::default();
            for (d, a, b) in before.iter() {
                p.select(*d, &drained(a.map(cmd), b.map(cmd)), &mut c);
            }
            let mut c = LinkCounters::default();
            let s = p.select(*due, &drained(prev.map(cmd), newest.map(cmd)), &mut c);
            assert_eq!(s.state, *state, "{rule}");
            assert_eq!(s.apply.map(|r| r.frame.frame), *applied, "{rule}");
            assert_eq!(p.pending.map(|r| r.frame.frame), *kept, "{rule}");
            assert_eq!((c.repeated, c.gap_frames), (*repeats, *gaps), "{rule}");
            let counted = [c.fresh, c.stale, c.ahead, c.missing];
            assert_eq!(
                counted.iter().sum::<u64>(),
                1,
                "{rule}: one state per release"
            );
        }
    }

    /// One row per controller rule of the module doc: (rule, releases before (k, previous,
    /// newest), release k, previous, newest, plant lost, state, (first, target), measured
    /// frames in the plan, safe, gap frames); None: frame k already answered.
    #[test]
    fn controller_sensor_rules() {
        type Before<'a> = &'a [(u64, Option<u64>, Option<u64>)];
        type Row<'a> = (
            &'static str,
            Before<'a>,
            u64,
            (Option<u64>, Option<u64>),
            bool,
            Option<(SensorState, (u64, u64), &'static [u64], bool, u64)>,
        );
        let f = |k: u64| (k, None, Some(k));
        let m = |k: u64| (k, None, None);
        #[rustfmt::skip]
        let rows: &[Row] = &[
            ("fresh", &[f(3)], 4, (None, Some(4)), false, Some((SensorState::Fresh, (4, 4), &[4], false, 0))),
            ("missing: predicted", &[f(3)], 4, (None, None), false, Some((SensorState::Missing, (4, 4), &[], false, 0))),
            // Frame 2 arrives at release 3: its instant has passed, frame 3 is predicted.
            ("stale: discarded", &[f(1), m(2)], 3, (None, Some(2)), false, Some((SensorState::Stale, (3, 3), &[], false, 0))),
            // Woke late: steps 4..=6, measured on 6, only 6's command sent.
            ("ahead: steps through", &[f(3)], 4, (None, Some(6)), false, Some((SensorState::Ahead, (4, 6), &[6], false, 2))),
            ("ahead, both frames held", &[f(3)], 4, (Some(4), Some(5)), false, Some((SensorState::Fresh, (4, 5), &[4, 5], false, 0))),
            // Releases 2 and 3 dropped (overrun): predicted through 2 and 3.
            ("gap: predicted through", &[f(1)], 4, (None, Some(4)), false, Some((SensorState::Fresh, (2, 4), &[4], false, 2))),
            ("already answered", &[(3, None, Some(6))], 5, (None, None), false, None),
            ("safe after SAFE_AFTER without fresh", &[f(0), m(1), m(2)], 3, (None, None), false, Some((SensorState::Missing, (3, 3), &[], true, 0))),
            ("not yet safe", &[f(0), m(1)], 2, (None, None), false, Some((SensorState::Missing, (2, 2), &[], false, 0))),
            ("safe at once on a lost plant", &[f(0)], 1, (None, Some(1)), true, Some((SensorState::Fresh, (1, 1), &[1], true, 0))),
            // Frames 1..=3 never seen: 3 gap frames when 4 arrives.
            ("safe is latched", &[f(0), m(1), m(2), m(3)], 4, (None, Some(4)), false, Some((SensorState::Fresh, (4, 4), &[4], true, 3))),
        ];
        for (rule, before, k, (prev, newest), lost, want) in rows {
            let mut p = SensorPolicy::default();
            let mut c = LinkCounters::default();
            for (j, a, b) in before.iter() {
                p.plan(*j, &drained(a.map(sen), b.map(sen)), false, &mut c);
            }
            let mut c = LinkCounters::default();
            let plan = p.plan(*k, &drained(prev.map(sen), newest.map(sen)), *lost, &mut c);
            let got = plan.map(|p| {
                let measured: Vec<u64> = (p.first..=p.target)
                    .filter(|j| p.frame(*j).is_some())
                    .collect();
                (p.state, (p.first, p.target), measured, p.safe, c.gap_frames)
            });
            let want = want.map(|(s, r, m, safe, g)| (s, r, m.to_vec(), safe, g));
            assert_eq!(got, want, "{rule}");
        }
        // The latch names its first frame.
        let mut p = SensorPolicy::default();
        let mut c = LinkCounters::default();
        for j in 0..5 {
            p.plan(j, &drained(None, None), false, &mut c);
        }
        assert_eq!(p.safe_from(), Some(SAFE_AFTER as u64 - 1));
    }
}
