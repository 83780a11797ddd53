//! The `dfac` task set: the flight software fed a sensor stream recorded in lockstep, with the
//! tasks that feed it, keep its commands, check them and send telemetry (the recording itself:
//! [`crate::wcet::cases::record`]).

use std::sync::mpsc::{SyncSender, TrySendError};

use dfac_executive::{Task, TaskError};
use dfac_ipc::{CommandFrame, SensorFrame};

/// Longest sensor stream recorded; longer runs replay it cyclically (~37 MB of frames).
pub(super) const RECORD_CAP: usize = 200_000;
/// Capacity of the telemetry record queue.
pub(super) const TM_QUEUE: usize = 4096;

/// A compact telemetry record (Copy, fixed size).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct TmRecord {
    pub(super) frame: u64,
    pub(super) sim_time: f64,
    pub(super) ita_thrust: f64,
    pub(super) mta_total: f64,
    pub(super) mode: u32,
    pub(super) health: u32,
}

/// Feeds the recorded sensor frames, restamped to the executive's frame (the recording is
/// replayed cyclically when the run is longer: the DFAC's time base must stay continuous).
pub(super) struct FeedTask<'s> {
    pub(super) sensors: &'s [SensorFrame],
}

impl Task<dfac_tasks::Bus> for FeedTask<'_> {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let n = self.sensors.len() as u64;
        let mut s = self.sensors[(frame % n) as usize];
        let shift = (frame - frame % n) as f64 * dfac_ipc::FRAME_PERIOD_S;
        s.frame = frame;
        s.time += shift;
        s.gps_time += shift;
        bus.sensors = s;
        Ok(())
    }
}

/// Keeps the command of each recorded frame, as the timed run computed it.
pub(super) struct CaptureTask<'s> {
    pub(super) commands: &'s mut [CommandFrame],
}

impl Task<dfac_tasks::Bus> for CaptureTask<'_> {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        if let Some(c) = self.commands.get_mut(frame as usize) {
            *c = bus.command;
        }
        Ok(())
    }
}

pub(super) struct HealthTask {
    pub(super) bad: u64,
    pub(super) seen: u32,
}

impl Task<dfac_tasks::Bus> for HealthTask {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let c = &bus.command;
        // The command must answer this frame's sensor frame and be finite.
        let finite = c.ita_thrust.is_finite() && c.mta_thrust.iter().all(|m| m.is_finite());
        if c.frame != frame || !finite {
            self.bad += 1;
        }
        self.seen |= c.health;
        Ok(())
    }
}

pub(super) struct TelemetryTask {
    pub(super) tx: SyncSender<TmRecord>,
    pub(super) sent: u64,
    pub(super) dropped: u64,
}

impl Task<dfac_tasks::Bus> for TelemetryTask {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let c = &bus.command;
        let rec = TmRecord {
            frame,
            sim_time: c.time,
            ita_thrust: c.ita_thrust,
            mta_total: c.mta_thrust.iter().sum(),
            mode: c.mode,
            health: c.health,
        };
        match self.tx.try_send(rec) {
            Ok(()) => self.sent += 1,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
        Ok(())
    }
}
