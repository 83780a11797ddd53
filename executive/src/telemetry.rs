//! Telemetry out of the real-time thread: a bounded lock-free queue to a logger thread.
//!
//! The real-time side only ever calls [`TelemetryTx::try_send`], a lock-free push into a
//! `crossbeam_queue::ArrayQueue` allocated at start; when the queue is full the event is handed
//! back (the executive drops it and counts it), so the real-time thread never blocks and never
//! allocates. The [`Logger`] thread drains the queue, polling every millisecond, and does all
//! formatting and I/O.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_queue::ArrayQueue;

/// One telemetry event, `Copy` and fixed-size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Event {
    /// A frame completed (sent every `telemetry_every` frames).
    Frame {
        /// Frame index.
        frame: u64,
        /// Release latency, ns.
        latency_ns: u64,
        /// Response time, ns.
        response_ns: u64,
    },
    /// A frame overran into the next release (throttled).
    Overrun {
        /// Frame index.
        frame: u64,
        /// Its response time, ns.
        response_ns: u64,
        /// Releases the policy dropped after it.
        skipped: u64,
        /// Overrun and budget events suppressed by throttling since the last one sent.
        suppressed: u64,
    },
    /// A task exceeded its budget (throttled).
    Budget {
        /// Frame index.
        frame: u64,
        /// Task name.
        task: &'static str,
        /// Wall execution time, ns.
        exec_ns: u64,
        /// Budget, ns.
        budget_ns: u64,
        /// Events suppressed by throttling since the last one sent.
        suppressed: u64,
    },
}

impl core::fmt::Display for Event {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Event::Frame {
                frame,
                latency_ns,
                response_ns,
            } => write!(
                f,
                "frame {frame}: release latency {latency_ns} ns, response {response_ns} ns"
            ),
            Event::Overrun {
                frame,
                response_ns,
                skipped,
                suppressed,
            } => write!(
                f,
                "overrun: frame {frame} response {response_ns} ns, {skipped} release(s) skipped \
                 ({suppressed} log event(s) suppressed before this one)"
            ),
            Event::Budget {
                frame,
                task,
                exec_ns,
                budget_ns,
                suppressed,
            } => write!(
                f,
                "budget: task `{task}` took {exec_ns} ns > {budget_ns} ns in frame {frame} \
                 ({suppressed} log event(s) suppressed before this one)"
            ),
        }
    }
}

/// The real-time end of the queue.
#[derive(Clone, Debug)]
pub struct TelemetryTx {
    queue: Arc<ArrayQueue<Event>>,
}

impl TelemetryTx {
    /// Pushes without blocking; a full queue hands the event back.
    #[inline]
    pub fn try_send(&self, event: Event) -> Result<(), Event> {
        self.queue.push(event)
    }
}

/// The logger end of the queue.
#[derive(Debug)]
pub struct TelemetryRx {
    queue: Arc<ArrayQueue<Event>>,
}

impl TelemetryRx {
    /// Takes the oldest event, if any.
    pub fn try_recv(&self) -> Option<Event> {
        self.queue.pop()
    }
}

/// A queue of `capacity` events (allocated now).
pub fn channel(capacity: usize) -> (TelemetryTx, TelemetryRx) {
    let queue = Arc::new(ArrayQueue::new(capacity.max(1)));
    (
        TelemetryTx {
            queue: queue.clone(),
        },
        TelemetryRx { queue },
    )
}

/// A thread draining a [`TelemetryRx`] into a sink.
#[derive(Debug)]
pub struct Logger {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<u64>,
}

impl Logger {
    /// Starts the logger thread; `sink` sees every event that was not dropped.
    pub fn spawn(rx: TelemetryRx, mut sink: impl FnMut(&Event) + Send + 'static) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("executive-logger".into())
            .spawn(move || {
                let mut seen = 0u64;
                loop {
                    let stopping = flag.load(Ordering::Acquire);
                    while let Some(e) = rx.try_recv() {
                        sink(&e);
                        seen += 1;
                    }
                    if stopping {
                        return seen;
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
            .expect("spawn the logger thread");
        Self { stop, handle }
    }

    /// A logger that writes each event as one line on stderr, prefixed `executive: `.
    pub fn stderr(rx: TelemetryRx) -> Self {
        Self::spawn(rx, |e| eprintln!("executive: {e}"))
    }

    /// Drains what is left, stops the thread and returns how many events it handled.
    pub fn stop(self) -> u64 {
        self.stop.store(true, Ordering::Release);
        self.handle.join().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn full_queue_hands_back_and_logger_drains() {
        let (tx, rx) = channel(2);
        let ev = |frame| Event::Frame {
            frame,
            latency_ns: 0,
            response_ns: 0,
        };
        assert!(tx.try_send(ev(0)).is_ok());
        assert!(tx.try_send(ev(1)).is_ok());
        assert_eq!(tx.try_send(ev(2)), Err(ev(2)));
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        let logger = Logger::spawn(rx, move |e| g.lock().unwrap().push(*e));
        assert_eq!(logger.stop(), 2);
        assert_eq!(*got.lock().unwrap(), [ev(0), ev(1)]);
    }
}
