//! `dfac monitor`: attach to a running PIL run's live telemetry (the plant's truth, one frame
//! per 100 ms of simulated time) and print it, for people watching a run. Any number of
//! monitors may come and go (up to `MAX_MONITORS` at once); a slow one loses frames, counted,
//! and never slows the plant (`dfac_ipc::transport`, telemetry service).

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;

use dfac_ipc::transport::{Monitor, PeerState};
use dfac_ipc::TruthFrame;

/// What a monitor saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Watched {
    /// Frames received.
    pub frames: u64,
    /// Frame numbers skipped between received frames (lost by a slow monitor).
    pub lost: u64,
    /// Last frame number received.
    pub last: Option<u64>,
}

/// The header of the printed table.
pub const HEADER: &str = "frame\ttime_s\ta_x_m_s2\ta_y_m_s2\ta_z_m_s2\tq_roll_urad\tq_pitch_urad\tq_yaw_urad\taltitude_km\tita_mn";

fn line(t: &TruthFrame) -> String {
    format!(
        "{}\t{:.1}\t{:.3e}\t{:.3e}\t{:.3e}\t{:.2}\t{:.2}\t{:.2}\t{:.3}\t{:.4}",
        t.frame,
        t.time,
        t.accel_lorf[0],
        t.accel_lorf[1],
        t.accel_lorf[2],
        t.euler[0] * 1e6,
        t.euler[1] * 1e6,
        t.euler[2] * 1e6,
        t.altitude / 1e3,
        t.ita_actual * 1e3
    )
}

/// Watch run `run_id`, printing every `every`-th frame to `out`, until the plant ends; wait
/// at most `wait` for it to appear.
pub fn watch(
    run_id: &str,
    every: u64,
    wait: Duration,
    out: &mut impl Write,
) -> anyhow::Result<Watched> {
    let m = Monitor::open_within(run_id, &std::process::id().to_string(), wait)
        .with_context(|| format!("attaching to the telemetry of run {run_id:?}"))?;
    let start = Instant::now();
    while !m.plant_connected() {
        anyhow::ensure!(
            start.elapsed() < wait,
            "no plant published telemetry for run {run_id:?} within {wait:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    writeln!(out, "{HEADER}")?;
    let mut w = Watched::default();
    let every = every.max(1);
    loop {
        let mut got = false;
        while let Some(r) = m.try_next()? {
            got = true;
            let f = r.frame.frame;
            if let Some(l) = w.last {
                w.lost += f.saturating_sub(l + 1);
            }
            w.last = Some(f);
            w.frames += 1;
            if f.is_multiple_of(every) {
                writeln!(out, "{}", line(&r.frame))?;
            }
        }
        if !got {
            match m.plant_state() {
                PeerState::Alive | PeerState::Unknown => {}
                // The plant ended (or died): what it published has been read.
                PeerState::Dead | PeerState::Gone => break,
            }
            out.flush()?;
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    out.flush()?;
    Ok(w)
}
