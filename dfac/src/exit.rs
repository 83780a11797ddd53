//! Exit codes chosen from what went wrong, not from where: the causes in an error's chain are
//! classified, the innermost classified one decides (it is the root cause: "frame 12: sending
//! the command: the peer is gone" is a link failure; "writing telemetry.csv: no space left"
//! an I/O one, whichever command met it). A termination request decides over everything (the
//! run was stopped; what failed while stopping is a consequence), then an explicit
//! [`BadInput`] context (the input could not be read: the user's to fix).
//!
//! 0 success; 1 a complete run that missed a requirement; 2 bad input; 3 a run-time failure
//! (I/O, model); 4 a PIL peer or link failure; 5 the orbit re-entered (below the floor of
//! `dfac_sim::REENTRY_FLOOR_KM`: the run ended there, no verdict); 128 + n stopped by signal n
//! (130 SIGINT, 143 SIGTERM, 129 SIGHUP).

use dfac_ipc::process::Interrupted;
use dfac_ipc::transport::TransportError;
use dfac_sim::SimError;
use dfac_tasks::dfac::DfacError;

use crate::scenario::ScenarioError;

/// A complete run that missed a requirement (TABLE 1, a replay that found a difference, an
/// instruction budget or worst input that `dfac wcet` found exceeded).
pub const REQUIREMENT: u8 = 1;
/// Bad input: scenario, flags, a refused results folder, a malformed log.
pub const INPUT: u8 = 2;
/// A run-time failure: I/O, the model.
pub const RUNTIME: u8 = 3;
/// A processor-in-the-loop peer or its link failed.
pub const LINK: u8 = 4;
/// The orbit decayed below the re-entry floor: the run ended at that frame, without a verdict.
pub const REENTRY: u8 = 5;

/// Context marking an error as bad input whatever its cause: a scenario file or a log that
/// cannot be read is the user's input, not a run-time I/O failure.
#[derive(Clone, Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// An error with the exit code of its call site, used when no cause in its chain has a kind
/// of its own ([`code`]); the binary maps it to the process's exit status ([`on_exit`]).
#[derive(Debug)]
pub struct Failure {
    /// Exit code.
    pub code: u8,
    /// What went wrong.
    pub error: anyhow::Error,
}

impl Failure {
    /// `error`, exiting with `code`.
    pub fn new(code: u8, error: anyhow::Error) -> Self {
        Self { code, error }
    }

    /// Bad input (exit 2) with this message.
    pub fn input(message: impl std::fmt::Display) -> Self {
        Self::new(INPUT, anyhow::anyhow!("{message}"))
    }

    /// A run-time failure (exit 3).
    pub fn runtime(error: anyhow::Error) -> Self {
        Self::new(RUNTIME, error)
    }
}

/// What one cause in a chain says about the exit code, if anything.
fn classify(e: &(dyn std::error::Error + 'static)) -> Option<u8> {
    if e.is::<std::io::Error>() {
        return Some(RUNTIME);
    }
    if e.is::<TransportError>() {
        return Some(LINK);
    }
    if e.is::<ScenarioError>() || e.is::<DfacError>() {
        return Some(INPUT);
    }
    match e.downcast_ref::<SimError>() {
        Some(SimError::Config { .. }) => Some(INPUT),
        Some(SimError::Reentry { .. }) => Some(REENTRY),
        Some(_) => Some(RUNTIME),
        None => None,
    }
}

/// The exit code of `e`; `default` when no cause in its chain is classified.
pub fn code(e: &anyhow::Error, default: u8) -> u8 {
    if let Some(i) = interrupted(e) {
        return i.exit_code();
    }
    if e.downcast_ref::<BadInput>().is_some() {
        return INPUT;
    }
    e.chain().filter_map(classify).last().unwrap_or(default)
}

/// The exit code of a process ending with `e` after the termination request `stop` (if one
/// came): the stop decides, unless `e` is a failure of the process's own input or I/O that the
/// stop did not cause (a classified input or I/O cause, no [`Interrupted`] in the chain). A PIL
/// child that hit a full disk and was then told to stop by `dfac pil`, because its peer saw it
/// go, still reports the full disk (3), not the stop (143).
pub fn on_exit(e: &anyhow::Error, default: u8, stop: Option<Interrupted>) -> u8 {
    let Some(stop) = stop else {
        return code(e, default);
    };
    if interrupted(e).is_some() {
        return code(e, default);
    }
    let own = if e.downcast_ref::<BadInput>().is_some() {
        Some(INPUT)
    } else {
        e.chain().filter_map(classify).last()
    };
    match own {
        Some(c @ (INPUT | RUNTIME | REENTRY)) => c,
        _ => stop.exit_code(),
    }
}

/// The termination request in `e`'s chain, if it was stopped by one.
pub fn interrupted(e: &anyhow::Error) -> Option<Interrupted> {
    // anyhow's own downcast sees a context value as well as a wrapped error; the chain walk
    // finds one that is the source of another error (`TransportError::Stopped`).
    e.downcast_ref::<Interrupted>()
        .or_else(|| e.chain().find_map(|c| c.downcast_ref::<Interrupted>()))
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context as _;

    fn io(kind: std::io::ErrorKind) -> anyhow::Error {
        anyhow::Error::new(std::io::Error::from(kind))
    }

    /// One row per kind of cause, wrapped as the call sites wrap them.
    #[test]
    fn the_innermost_classified_cause_decides() {
        let gone = || {
            anyhow::Error::new(TransportError::PeerGone {
                peer: "dfac/r/controller".into(),
                reason: "dead".into(),
            })
        };
        let rows: Vec<(anyhow::Error, u8, u8)> = vec![
            // (error, call-site default, expected)
            (anyhow::anyhow!("plain message"), 4, 4),
            (
                io(std::io::ErrorKind::StorageFull).context("writing telemetry.csv"),
                4,
                3,
            ),
            (gone().context("frame 12"), 3, 4),
            // Reading the user's input: bad input, though the cause is an I/O error.
            (
                io(std::io::ErrorKind::NotFound)
                    .context(BadInput("reading scenario x.toml".into())),
                3,
                2,
            ),
            (
                anyhow::Error::new(SimError::Config {
                    key: "plant.spacecraft.mass_kg".into(),
                    value: "1e-300".into(),
                    expected: "in [100, 10000]".into(),
                })
                .context("building the fine model"),
                4,
                2,
            ),
            (
                anyhow::Error::new(SimError::NonFinite {
                    frame: 7,
                    state: "NaN".into(),
                })
                .context("the fine model"),
                4,
                3,
            ),
            (
                anyhow::Error::new(SimError::Reentry {
                    frame: 9,
                    altitude_km: 119.9,
                    floor_km: 120.0,
                })
                .context("the fine model"),
                3,
                5,
            ),
            (
                anyhow::Error::new(DfacError::CorrectionPeriod(99)).context("building the DFAC"),
                4,
                2,
            ),
            (
                anyhow::Error::new(Interrupted {
                    signal: libc::SIGTERM,
                })
                .context("frame 3"),
                3,
                143,
            ),
            // A stop decides even over an inner I/O failure met while stopping.
            (
                io(std::io::ErrorKind::BrokenPipe).context(Interrupted {
                    signal: libc::SIGINT,
                }),
                3,
                130,
            ),
        ];
        for (i, (e, default, want)) in rows.iter().enumerate() {
            assert_eq!(code(e, *default), *want, "row {i}: {e:#}");
        }
    }

    #[test]
    fn a_stopped_wait_is_a_stop_not_a_link_failure() {
        let e = anyhow::Error::new(TransportError::Stopped(Interrupted {
            signal: libc::SIGTERM,
        }))
        .context("waiting for the controller process");
        assert_eq!(code(&e, LINK), 143);
    }

    #[test]
    fn interrupted_is_found_through_context() {
        let e = Err::<(), _>(Interrupted {
            signal: libc::SIGHUP,
        })
        .context("frame 9")
        .unwrap_err();
        assert_eq!(interrupted(&e).map(|i| i.exit_code()), Some(129));
        assert!(interrupted(&anyhow::anyhow!("x")).is_none());
    }

    #[test]
    fn an_own_failure_before_a_stop_keeps_its_code_a_consequence_does_not() {
        let term = Some(Interrupted {
            signal: libc::SIGTERM,
        });
        let full = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::StorageFull))
            .context("recording frame 6544 in the log");
        assert_eq!(on_exit(&full, RUNTIME, term), RUNTIME);
        assert_eq!(on_exit(&full, RUNTIME, None), RUNTIME);
        // A link failure or an unclassified error after a stop is the stop's.
        let link = anyhow::Error::new(TransportError::PeerGone {
            peer: "plant".into(),
            reason: "not found".into(),
        });
        assert_eq!(on_exit(&link, LINK, term), 143);
        assert_eq!(
            on_exit(&anyhow::anyhow!("children ended"), RUNTIME, term),
            143
        );
        // An error caused by the stop says so in its chain.
        let stopped = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::Interrupted))
            .context(Interrupted {
                signal: libc::SIGINT,
            });
        assert_eq!(on_exit(&stopped, RUNTIME, term), 130);
        let bad = anyhow::anyhow!("no such file").context(BadInput("reading scenario x".into()));
        assert_eq!(on_exit(&bad, RUNTIME, term), INPUT);
    }
}
