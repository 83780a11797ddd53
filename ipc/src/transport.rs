//! iceoryx2 transport between a plant and a controller process (publish-subscribe for the
//! frames, an event service per direction for wake-ups).
//!
//! Services live under a per-run prefix, `dfac/<run>/sensors` and `dfac/<run>/commands`, so
//! parallel runs and tests never cross-talk. Both sides of a run open them with the same
//! [`Link`]; a side opened with the other link is refused at connect (the overflow settings
//! differ). No history in either link: a late subscriber gets nothing stale.
//!
//! * [`Link::Lockstep`]: at most one frame is in flight. A subscriber buffer of 2 and no safe
//!   overflow: a frame is never overwritten; the publisher's back-pressure handler fails the
//!   send after 100 ms instead, and a send that reached no subscriber is an error too
//!   (iceoryx2 returns `Ok(0)` then, it does not fail by itself).
//! * [`Link::WallClock`]: each side runs on its own clock and reads the newest frame at its
//!   release ([`Side::drain`]). Buffer 2 with safe overflow: a reader that stalls never blocks
//!   the writer; the oldest frame is overwritten, and the loss shows as a gap in the frame
//!   numbers, which the reader counts.
//!
//! Every frame carries a [`Stamp`] user header (sample time, publish time, `CLOCK_MONOTONIC`)
//! for the end-to-end latency, outside the payload.
//!
//! Frame types carry explicit type names with a fingerprint of `frames.rs` (see `build.rs`),
//! so a peer built from different frame definitions is refused when it opens the service,
//! even where size and alignment agree.
//!
//! A waiting side spins for a configurable time, then blocks on the event with a deadline.
//! When the deadline passes without a frame it asks iceoryx2's node registry whether the
//! peer's node is alive (its liveness is a file lock, released when the process dies). A
//! wall-clock side, which never waits, runs that check on a [`PeerWatch`] thread instead, so
//! its real-time thread does no file-system I/O.
//! iceoryx2 ports are not `Send`: a [`Side`] lives on the thread that created it.
//!
//! Each run has one private folder for all its iceoryx2 resources, shared memory included
//! ([`Service`], see `root.rs` and docs/trust-model.md): other local users can neither reach
//! nor disturb a run, and nothing is shared with iceoryx2's default locations. Every iceoryx2
//! call that can wait is bounded ([`TransportError::Stalled`]), and the last process of a run
//! to drop its side removes the run's folder.

use core::fmt::Debug;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;

use crate::{CommandFrame, SensorFrame, Stamp, TruthFrame};

mod root;
mod service;
use root::{bounded, Absent, RunRoot};
pub use root::{MAX_RUN_ID, ROOT_ENV};

/// The iceoryx2 service type of every run: `ipc::Service` with its shared memory as files in
/// the run's private folder (for tools and tests that open a run's services directly).
pub type Service = service::Private;
type Srv = Service;

/// How long a controller started without `dfac pil` waits for its plant to make the run's
/// root.
pub const ROOT_WAIT: Duration = Duration::from_secs(30);

// SAFETY: the frames are repr(C), Copy, made of u64/u32/f64 only, without pointers or padding
// (sizes asserted in frames.rs), so their bytes are valid in any process that maps them.
unsafe impl ZeroCopySend for SensorFrame {
    unsafe fn type_name() -> &'static str {
        concat!("dfac::SensorFrame/v1#", env!("DFAC_FRAMES_FP"))
    }
}
// SAFETY: as for SensorFrame.
unsafe impl ZeroCopySend for CommandFrame {
    unsafe fn type_name() -> &'static str {
        concat!("dfac::CommandFrame/v1#", env!("DFAC_FRAMES_FP"))
    }
}
// SAFETY: as for SensorFrame (two u64).
unsafe impl ZeroCopySend for Stamp {
    unsafe fn type_name() -> &'static str {
        concat!("dfac::Stamp/v1#", env!("DFAC_FRAMES_FP"))
    }
}
// SAFETY: as for SensorFrame.
unsafe impl ZeroCopySend for TruthFrame {
    unsafe fn type_name() -> &'static str {
        concat!("dfac::TruthFrame/v1#", env!("DFAC_FRAMES_FP"))
    }
}

/// What can go wrong on the link. Every variant names the service or peer concerned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// A node or service name was refused (too long or bad characters).
    #[error("iceoryx2 name {name:?}: {reason}")]
    Name {
        /// The name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Creating the node, a service or a port failed; for a peer built from different frame
    /// definitions this says `IncompatibleTypes`.
    #[error("iceoryx2 {what} {name:?}: {reason}")]
    Setup {
        /// Node, service or port.
        what: &'static str,
        /// Its name.
        name: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The peer did not connect in time.
    #[error("peer {peer:?} did not connect within {waited:?}")]
    Connect {
        /// The peer's node name.
        peer: String,
        /// How long we waited.
        waited: Duration,
    },
    /// A frame could not be delivered.
    #[error("send on {service:?} failed: {reason}")]
    Send {
        /// The service.
        service: String,
        /// Why.
        reason: String,
    },
    /// The peer process is gone.
    #[error("peer {peer:?} is gone: {reason}")]
    PeerGone {
        /// The peer's node name.
        peer: String,
        /// Dead (crashed) or not found (exited).
        reason: String,
    },
    /// No frame within the deadline, and the peer is still alive.
    #[error("no frame from {peer:?} within {after:?} (peer alive)")]
    Timeout {
        /// The peer's node name.
        peer: String,
        /// The deadline.
        after: Duration,
    },
    /// Receiving failed inside iceoryx2.
    #[error("receive on {service:?} failed: {reason}")]
    Receive {
        /// The service.
        service: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// A file or folder given as the run's iceoryx2 root is not what this user made (wrong
    /// owner or mode, a symlink, another run's): the run refuses to use it.
    #[error("refusing {path:?}: it {problem} (see docs/trust-model.md)")]
    Untrusted {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A file-system operation on the run's iceoryx2 root failed.
    #[error("{op} {path:?}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operation.
        op: &'static str,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// A termination was requested while waiting (`crate::process`): the wait ends at once.
    #[error("the wait was stopped")]
    Stopped(#[source] crate::process::Interrupted),
    /// An iceoryx2 open or creation waited past its time-out.
    #[error("run {run:?}: {what}: gave up after {after:?} waiting for {waited_for}")]
    Stalled {
        /// The run id.
        run: String,
        /// The node, service or port (with its name).
        what: String,
        /// What it waited for.
        waited_for: String,
        /// How long.
        after: Duration,
    },
}

/// How a receiving side waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wait {
    /// Busy-poll this long before blocking (0 = block at once).
    pub spin: Duration,
    /// Block at most this long before checking the peer's liveness.
    pub deadline: Duration,
}

/// How the two sides are coupled in time (service settings follow from it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// One frame in flight, never overwritten: the sides alternate.
    Lockstep,
    /// Each side on its own clock, reading the newest frame; overwrite rather than block.
    WallClock,
}

/// A frame received, with its wire stamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received<T> {
    /// The frame.
    pub frame: T,
    /// Its stamp.
    pub stamp: Stamp,
    /// `CLOCK_MONOTONIC` when this side took it, ns.
    pub taken_ns: u64,
}

/// What [`Side::drain`] found: the newest frame and how many older ones it passed over.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drained<T> {
    /// The newest frame waiting, if any.
    pub newest: Option<Received<T>>,
    /// The one taken just before it in the same drain, if any (the link holds two: a reader
    /// that woke late finds the frame it was due together with the next one).
    pub previous: Option<Received<T>>,
    /// Frames taken in the same drain before the newest (arrived since the last drain but
    /// superseded), `previous` included.
    pub superseded: u32,
}

/// `CLOCK_MONOTONIC` now, ns (the time base of [`Stamp`]).
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux, and
    // on failure `ts` stays zero (never uninitialised).
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Which process this is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Publishes sensors, receives commands.
    Plant,
    /// Publishes commands, receives sensors.
    Controller,
}

fn setup<'a>(what: &'static str, name: &'a str) -> impl FnOnce(String) -> TransportError + 'a {
    move |reason| TransportError::Setup {
        what,
        name: name.to_string(),
        reason,
    }
}

/// One frame from `sub` (of service `service`, for errors), with its stamp, without blocking.
fn take<T: Debug + ZeroCopySend + Copy + 'static>(
    sub: &Subscriber<Srv, T, Stamp>,
    service: &str,
) -> Result<Option<Received<T>>, TransportError> {
    match sub.receive() {
        Ok(Some(s)) => Ok(Some(Received {
            frame: *s.payload(),
            stamp: *s.user_header(),
            taken_ns: mono_ns(),
        })),
        Ok(None) => Ok(None),
        Err(e) => Err(TransportError::Receive {
            service: service.to_string(),
            reason: format!("{e:?}"),
        }),
    }
}

/// Run one iceoryx2 setup call (`what` named `name`, e.g. a service) of run `root` under the
/// watchdog: an error that came after iceoryx2's creation time-out is reported as
/// [`TransportError::Stalled`] (iceoryx2 waited for another process that did not finish
/// creating the resource), any other as [`TransportError::Setup`].
fn guarded<T, E: Debug>(
    root: &RunRoot,
    what: &'static str,
    name: &str,
    f: impl FnOnce() -> Result<T, E>,
) -> Result<T, TransportError> {
    let start = Instant::now();
    let r = bounded(root, &format!("{what} {name:?}"), f);
    r.map_err(|e| {
        let after = start.elapsed();
        if after >= root::CREATION_TIMEOUT {
            TransportError::Stalled {
                run: root.run().to_string(),
                what: format!("{what} {name:?}"),
                waited_for: format!("its creator to finish it (iceoryx2: {e:?})"),
                after,
            }
        } else {
            setup(what, name)(format!("{e:?}"))
        }
    })
}

fn create_node(root: &RunRoot, name: &str) -> Result<Node<Srv>, TransportError> {
    let node_name = NodeName::new(name).map_err(|e| TransportError::Name {
        name: name.to_string(),
        reason: format!("{e:?}"),
    })?;
    let start = Instant::now();
    let node = bounded(root, &format!("creating node {name:?}"), || {
        NodeBuilder::new()
            .config(root.config())
            .name(&node_name)
            // The process's owner handles SIGINT/SIGTERM, not iceoryx2.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Srv>()
    });
    node.map_err(|e| {
        let after = start.elapsed();
        if after >= root::CREATION_TIMEOUT {
            TransportError::Stalled {
                run: root.run().to_string(),
                what: format!("node {name:?}"),
                waited_for: format!("iceoryx2's node counter (iceoryx2: {e:?})"),
                after,
            }
        } else {
            setup("node", name)(format!("{e:?}"))
        }
    })
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::Name {
        name: name.to_string(),
        reason: format!("{e:?}"),
    })
}

/// One end of the link: publishes `Out`, receives `In`.
pub struct Side<Out, In>
where
    Out: Debug + ZeroCopySend + Copy + 'static,
    In: Debug + ZeroCopySend + Copy + 'static,
{
    node: Node<Srv>,
    out_service: PortFactory<Srv, Out, Stamp>,
    in_service: PortFactory<Srv, In, Stamp>,
    publisher: Publisher<Srv, Out, Stamp>,
    subscriber: Subscriber<Srv, In, Stamp>,
    notifier: Notifier<Srv>,
    listener: Listener<Srv>,
    out_name: String,
    in_name: String,
    peer: String,
    /// The plant's live telemetry (None at the controller).
    telemetry: Option<Telemetry>,
    /// The run's iceoryx2 root, held until the ports and node above are dropped (fields drop
    /// in order), then removed if no other process of the run holds it.
    root: RunRoot,
}

/// The telemetry service `dfac/<run>/telemetry`: the plant publishes every frame's truth for
/// monitors that come and go. A history of [`TELEMETRY_HISTORY`] frames for a monitor that
/// attaches while another is attached, safe overflow so a slow monitor loses frames (it sees
/// the gap in the frame numbers) and never slows the plant.
struct Telemetry {
    service: PortFactory<Srv, TruthFrame, Stamp>,
    publisher: Publisher<Srv, TruthFrame, Stamp>,
}

/// Frames of telemetry history a monitor gets when it attaches.
pub const TELEMETRY_HISTORY: usize = 10;
/// Frames of telemetry a monitor's buffer holds between its reads.
pub const TELEMETRY_BUFFER: usize = 64;
/// Monitors that may attach to one run at once.
pub const MAX_MONITORS: usize = 8;

fn telemetry_service(
    root: &RunRoot,
    node: &Node<Srv>,
    name: &str,
) -> Result<PortFactory<Srv, TruthFrame, Stamp>, TransportError> {
    let sn = service_name(name)?;
    guarded(root, "service", name, || {
        node.service_builder(&sn)
            .publish_subscribe::<TruthFrame>()
            .user_header::<Stamp>()
            .history_size(TELEMETRY_HISTORY)
            .subscriber_max_buffer_size(TELEMETRY_BUFFER)
            .enable_safe_overflow(true)
            .subscriber_max_borrowed_samples(1)
            .max_publishers(1)
            .max_subscribers(MAX_MONITORS)
            .max_nodes(MAX_MONITORS + 1)
            .open_or_create()
    })
}

/// A monitor of run `run`'s telemetry (any process, any number up to [`MAX_MONITORS`]).
pub struct Monitor {
    node: Node<Srv>,
    service: PortFactory<Srv, TruthFrame, Stamp>,
    subscriber: Subscriber<Srv, TruthFrame, Stamp>,
    name: String,
    plant: String,
    /// Dropped last (see [`Side`]).
    root: RunRoot,
}

impl Monitor {
    /// Attach to run `run` as monitor `me` (a name unique among the run's monitors), waiting
    /// up to iceoryx2's creation time-out for the run's root to appear.
    pub fn open(run: &str, me: &str) -> Result<Self, TransportError> {
        Self::open_within(run, me, root::CREATION_TIMEOUT)
    }

    /// [`Monitor::open`], waiting up to `wait` for a process of the run to make its root.
    pub fn open_within(run: &str, me: &str, wait: Duration) -> Result<Self, TransportError> {
        let root = RunRoot::open(run, Absent::Wait(wait))?;
        let node = create_node(&root, &format!("dfac/{run}/monitor-{me}"))?;
        let name = format!("dfac/{run}/telemetry");
        let service = telemetry_service(&root, &node, &name)?;
        let subscriber = guarded(&root, "subscriber", &name, || {
            service
                .subscriber_builder()
                .buffer_size(TELEMETRY_BUFFER)
                .create()
        })?;
        Ok(Self {
            node,
            service,
            subscriber,
            name,
            plant: format!("dfac/{run}/plant"),
            root,
        })
    }

    /// Whether the plant's telemetry publisher is there.
    pub fn plant_connected(&self) -> bool {
        self.service.dynamic_config().number_of_publishers() > 0
    }

    /// What the node registry says of the plant.
    pub fn plant_state(&self) -> PeerState {
        let st = peer_state(self.root.config(), &self.plant);
        if st == PeerState::Dead {
            let _ = self.node.try_cleanup_dead_nodes();
        }
        st
    }

    /// The next telemetry frame waiting, if any (never blocks).
    pub fn try_next(&self) -> Result<Option<Received<TruthFrame>>, TransportError> {
        take(&self.subscriber, &self.name)
    }
}

/// The plant's end.
pub type PlantSide = Side<SensorFrame, CommandFrame>;
/// The controller's end.
pub type ControllerSide = Side<CommandFrame, SensorFrame>;

impl PlantSide {
    /// Open the plant's end of run `run`.
    pub fn plant(run: &str, link: Link) -> Result<Self, TransportError> {
        Side::open(run, Role::Plant, link)
    }
}

impl ControllerSide {
    /// Open the controller's end of run `run`.
    pub fn controller(run: &str, link: Link) -> Result<Self, TransportError> {
        Side::open(run, Role::Controller, link)
    }
}

impl<Out, In> Side<Out, In>
where
    Out: Debug + ZeroCopySend + Copy + 'static,
    In: Debug + ZeroCopySend + Copy + 'static,
{
    fn open(run: &str, role: Role, link: Link) -> Result<Self, TransportError> {
        let (me, peer, out_dir, in_dir) = match role {
            Role::Plant => ("plant", "controller", "sensors", "commands"),
            Role::Controller => ("controller", "plant", "commands", "sensors"),
        };
        let absent = match role {
            Role::Plant => Absent::Create,
            Role::Controller => Absent::Wait(ROOT_WAIT),
        };
        let root = RunRoot::open(run, absent)?;
        let node = create_node(&root, &format!("dfac/{run}/{me}"))?;
        // Leftovers of a crashed earlier use of this run id (the registry is this run's only).
        let _ = node.try_cleanup_dead_nodes();
        let out_name = format!("dfac/{run}/{out_dir}");
        let in_name = format!("dfac/{run}/{in_dir}");
        let overflow = link == Link::WallClock;
        let out_service = Self::pubsub::<Out>(&root, &node, &out_name, overflow)?;
        let in_service = Self::pubsub::<In>(&root, &node, &in_name, overflow)?;
        let out_events = Self::events(&root, &node, &out_name)?;
        let in_events = Self::events(&root, &node, &in_name)?;
        let publisher = guarded(&root, "publisher", &out_name, || {
            out_service
                .publisher_builder()
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                // Lockstep never fills a buffer of 2: if it happens the protocol is broken, so fail
                // the send after a bounded wait rather than block or drop silently.
                .set_backpressure_handler(|i: &BackpressureInfo| {
                    if i.elapsed_time > Duration::from_millis(100) {
                        BackpressureAction::DiscardDataAndFail
                    } else {
                        BackpressureAction::Retry
                    }
                })
                .create()
        })?;
        let subscriber = guarded(&root, "subscriber", &in_name, || {
            in_service.subscriber_builder().buffer_size(2).create()
        })?;
        let notifier = guarded(&root, "notifier", &out_name, || {
            out_events.notifier_builder().create()
        })?;
        let listener = guarded(&root, "listener", &in_name, || {
            in_events.listener_builder().create()
        })?;
        let telemetry = match role {
            Role::Controller => None,
            Role::Plant => {
                let name = format!("dfac/{run}/telemetry");
                let service = telemetry_service(&root, &node, &name)?;
                let publisher = guarded(&root, "publisher", &name, || {
                    service.publisher_builder().max_loaned_samples(1).create()
                })?;
                Some(Telemetry { service, publisher })
            }
        };
        Ok(Self {
            telemetry,
            node,
            out_service,
            in_service,
            publisher,
            subscriber,
            notifier,
            listener,
            out_name,
            in_name,
            peer: format!("dfac/{run}/{peer}"),
            root,
        })
    }

    fn pubsub<T: Debug + ZeroCopySend + Copy + 'static>(
        root: &RunRoot,
        node: &Node<Srv>,
        name: &str,
        safe_overflow: bool,
    ) -> Result<PortFactory<Srv, T, Stamp>, TransportError> {
        let sn = service_name(name)?;
        guarded(root, "service", name, || {
            node.service_builder(&sn)
                .publish_subscribe::<T>()
                .user_header::<Stamp>()
                .history_size(0)
                .subscriber_max_buffer_size(2)
                .enable_safe_overflow(safe_overflow)
                .subscriber_max_borrowed_samples(1)
                .max_publishers(1)
                .max_subscribers(2)
                .max_nodes(3)
                .open_or_create()
        })
    }

    fn events(
        root: &RunRoot,
        node: &Node<Srv>,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Srv>, TransportError> {
        let sn = service_name(name)?;
        guarded(root, "event service", name, || {
            node.service_builder(&sn)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .max_nodes(3)
                .open_or_create()
        })
    }

    /// The peer's node name.
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// Wait until the peer's ports are connected (both directions), at most `timeout`.
    pub fn connect(&self, timeout: Duration) -> Result<(), TransportError> {
        let start = Instant::now();
        loop {
            let ok = self.out_service.dynamic_config().number_of_subscribers() > 0
                && self.in_service.dynamic_config().number_of_publishers() > 0;
            if ok {
                let _ = self.publisher.update_connections();
                let _ = self.subscriber.update_connections();
                return Ok(());
            }
            // A peer that will never come must not hold a stopped process for the time-out.
            crate::process::check().map_err(TransportError::Stopped)?;
            if start.elapsed() > timeout {
                return Err(TransportError::Connect {
                    peer: self.peer.clone(),
                    waited: timeout,
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Publish one frame and wake the peer. A frame that reached no subscriber is an error.
    pub fn send(&self, frame: &Out) -> Result<(), TransportError> {
        self.send_from(frame, 0)
    }

    /// [`Side::send`] with the sample time `origin_ns` in the frame's [`Stamp`] (the publish
    /// time is stamped here).
    pub fn send_from(&self, frame: &Out, origin_ns: u64) -> Result<(), TransportError> {
        let err = |reason: String| TransportError::Send {
            service: self.out_name.clone(),
            reason,
        };
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| err(format!("{e:?}")))?;
        *sample.user_header_mut() = Stamp {
            origin_ns,
            sent_ns: mono_ns(),
        };
        match sample.write_payload(*frame).send() {
            Ok(0) => Err(err(
                "reached no subscriber (peer not connected or gone)".into()
            )),
            Ok(_) => {
                self.notifier
                    .notify()
                    .map_err(|e| err(format!("notify: {e:?}")))?;
                Ok(())
            }
            Err(e) => Err(err(format!("{e:?}"))),
        }
    }

    fn try_receive(&self) -> Result<Option<Received<In>>, TransportError> {
        take(&self.subscriber, &self.in_name)
    }

    /// The next frame from the peer: spin, then block on its event; when a deadline passes
    /// with nothing, a dead or vanished peer is an error, a live one is waited for until
    /// `give_up` (then [`TransportError::Timeout`]).
    pub fn receive(&self, wait: &Wait, give_up: Duration) -> Result<In, TransportError> {
        self.receive_stamped(wait, give_up).map(|r| r.frame)
    }

    /// Take every frame waiting, without blocking: the newest, the one before it, and how
    /// many were superseded.
    pub fn drain(&self) -> Result<Drained<In>, TransportError> {
        let mut d = Drained {
            newest: None,
            previous: None,
            superseded: 0,
        };
        while let Some(r) = self.try_receive()? {
            if let Some(p) = d.newest.replace(r) {
                d.previous = Some(p);
                d.superseded += 1;
            }
        }
        Ok(d)
    }

    /// [`Side::receive`] with the frame's stamp.
    pub fn receive_stamped(
        &self,
        wait: &Wait,
        give_up: Duration,
    ) -> Result<Received<In>, TransportError> {
        if let Some(f) = self.try_receive()? {
            return Ok(f);
        }
        let start = Instant::now();
        while start.elapsed() < wait.spin {
            core::hint::spin_loop();
            if let Some(f) = self.try_receive()? {
                return Ok(f);
            }
        }
        loop {
            let mut woke = false;
            let waited = self.listener.timed_wait(|_| woke = true, wait.deadline);
            // A termination signal ends the blocking wait (EINTR) or is seen at the deadline.
            crate::process::check().map_err(TransportError::Stopped)?;
            waited.map_err(|e| TransportError::Receive {
                service: self.in_name.clone(),
                reason: format!("{e:?}"),
            })?;
            if let Some(f) = self.try_receive()? {
                return Ok(f);
            }
            if !woke {
                self.check_peer()?;
                if start.elapsed() >= give_up {
                    return Err(TransportError::Timeout {
                        peer: self.peer.clone(),
                        after: give_up,
                    });
                }
            }
        }
    }

    /// Err if the peer's node is dead or no longer registered.
    pub fn check_peer(&self) -> Result<(), TransportError> {
        match peer_state(self.root.config(), &self.peer) {
            PeerState::Alive | PeerState::Unknown => Ok(()),
            state => Err(self.gone(state)),
        }
    }

    /// The error for a peer found in `state` (dead or gone).
    pub fn gone(&self, state: PeerState) -> TransportError {
        if state == PeerState::Dead {
            // Its leftovers (shared memory, node entry) go now, not at the next start. Another
            // process cleaning or starting at the same moment can make one attempt fail, and
            // the result was ignored: retry for up to 100 ms (the peer is dead, the run is
            // ending: this is off any frame's path) until the registry no longer lists it.
            for _ in 0..20 {
                let _ = self.node.try_cleanup_dead_nodes();
                if peer_state(self.root.config(), &self.peer) != PeerState::Dead {
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        TransportError::PeerGone {
            peer: self.peer.clone(),
            reason: match state {
                PeerState::Dead => "its process died (node dead)".into(),
                _ => "its node is no longer registered (process exited)".into(),
            },
        }
    }

    /// Watch the peer's liveness from a thread of its own, every `every`.
    pub fn watch(&self, every: Duration) -> std::io::Result<PeerWatch> {
        PeerWatch::start(&self.peer, Some(self.root.config().clone()), every)
    }
}

/// What the node registry says of a peer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerState {
    /// Not looked at yet.
    Unknown,
    /// Registered and alive.
    Alive,
    /// Registered, its process died (lock released).
    Dead,
    /// Not registered (exited, or never started).
    Gone,
}

impl PlantSide {
    /// Publish one frame of live telemetry (truth of frame i, sampled at `origin_ns`) for
    /// the run's monitors. Never blocks; a slow monitor loses the oldest frames. With no
    /// monitor attached it only reads the subscriber count (so the first monitor to attach
    /// gets no history: the lockstep PIL's speed matters more).
    pub fn publish_telemetry(
        &self,
        truth: &TruthFrame,
        origin_ns: u64,
    ) -> Result<(), TransportError> {
        let Some(t) = &self.telemetry else {
            return Ok(());
        };
        if t.service.dynamic_config().number_of_subscribers() == 0 {
            return Ok(());
        }
        let err = |reason: String| TransportError::Send {
            service: self.out_name.replace("/sensors", "/telemetry"),
            reason,
        };
        let mut sample = t
            .publisher
            .loan_uninit()
            .map_err(|e| err(format!("{e:?}")))?;
        *sample.user_header_mut() = Stamp {
            origin_ns,
            sent_ns: mono_ns(),
        };
        sample
            .write_payload(*truth)
            .send()
            .map(|_| ())
            .map_err(|e| err(format!("{e:?}")))
    }
}

/// A run's iceoryx2 root made ahead of its processes by `dfac pil`, which gives its path to
/// its children in [`ROOT_ENV`] and holds it until they have ended: dropped last, it removes
/// whatever a killed child left. A run id that another live run of this user has is refused.
pub struct RunDir(RunRoot);

impl RunDir {
    /// Make the root of run `run`.
    pub fn create(run: &str) -> Result<Self, TransportError> {
        if RunRoot::lookup(run).is_some() {
            return Err(TransportError::Name {
                name: run.to_string(),
                reason: "another live run of this user has this run id: give another".into(),
            });
        }
        RunRoot::create(run).map(Self)
    }

    /// The root's path (for [`ROOT_ENV`]).
    pub fn path(&self) -> &std::path::Path {
        self.0.dir()
    }
}

impl Debug for RunDir {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.0.fmt(f)
    }
}

/// The iceoryx2 configuration (root path, prefix, time-outs) of this user's run `run` if its
/// root exists, for tools and tests that open the run's services with iceoryx2 directly.
pub fn run_config(run: &str) -> Option<Config> {
    RunRoot::lookup(run)
}

/// What the node registry of run `<run>` says of node `name` (`dfac/<run>/plant`,
/// `.../controller`); [`PeerState::Gone`] when this user has no such run (its root is gone).
pub fn node_state(name: &str) -> PeerState {
    match root::run_of_node(name).and_then(RunRoot::lookup) {
        Some(config) => peer_state(&config, name),
        None => PeerState::Gone,
    }
}

/// What the node registry of `config` says of node `peer` (reads this run's registry only).
fn peer_state(config: &Config, peer: &str) -> PeerState {
    let mut state = PeerState::Gone;
    let _ = Node::<Srv>::list(config, |s| {
        let (name, st) = match &s {
            NodeState::Alive(v) => (
                v.details().as_ref().map(|d| d.name().as_str().to_string()),
                PeerState::Alive,
            ),
            NodeState::Dead(v) => (
                v.details().as_ref().map(|d| d.name().as_str().to_string()),
                PeerState::Dead,
            ),
            _ => (None, PeerState::Gone),
        };
        if name.as_deref() == Some(peer) {
            state = st;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    state
}

/// A thread that polls the node registry for one peer, so that a real-time thread learns of
/// a dead peer from an atomic load instead of file-system I/O. Stopped and joined on drop.
pub struct PeerWatch {
    shared: Arc<WatchShared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

struct WatchShared {
    state: AtomicU8,
    lost_ns: AtomicU64,
    stop: AtomicBool,
}

impl PeerWatch {
    /// Start watching node `peer` (`dfac/<run>/<role>`) of this user's run `<run>` every
    /// `every`.
    pub fn spawn(peer: &str, every: Duration) -> std::io::Result<Self> {
        Self::start(peer, None, every)
    }

    /// [`PeerWatch::spawn`] with the run's configuration if known (else looked up from the
    /// name, until the run's root exists).
    fn start(peer: &str, config: Option<Config>, every: Duration) -> std::io::Result<Self> {
        let shared = Arc::new(WatchShared {
            state: AtomicU8::new(PeerState::Unknown as u8),
            lost_ns: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let (sh, peer) = (shared.clone(), peer.to_string());
        let thread = std::thread::Builder::new()
            .name("peer-watch".into())
            .spawn(move || {
                let mut config = config;
                while !sh.stop.load(Ordering::Relaxed) {
                    if config.is_none() {
                        config = root::run_of_node(&peer).and_then(RunRoot::lookup);
                    }
                    let st = match &config {
                        Some(c) => peer_state(c, &peer),
                        None => PeerState::Gone,
                    };
                    if st != PeerState::Alive && sh.lost_ns.load(Ordering::Relaxed) == 0 {
                        sh.lost_ns.store(mono_ns(), Ordering::Relaxed);
                    }
                    sh.state.store(st as u8, Ordering::Release);
                    std::thread::park_timeout(every);
                }
            })?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// The latest state seen.
    pub fn state(&self) -> PeerState {
        match self.shared.state.load(Ordering::Acquire) {
            x if x == PeerState::Alive as u8 => PeerState::Alive,
            x if x == PeerState::Dead as u8 => PeerState::Dead,
            x if x == PeerState::Gone as u8 => PeerState::Gone,
            _ => PeerState::Unknown,
        }
    }

    /// `CLOCK_MONOTONIC` when the peer was first seen not alive, ns.
    pub fn lost_at_ns(&self) -> Option<u64> {
        match self.shared.lost_ns.load(Ordering::Relaxed) {
            0 => None,
            t => Some(t),
        }
    }
}

impl Drop for PeerWatch {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}
