//! Schedule trace: which task ran when, on which rate group, and how it ended.
//!
//! Recording is split from rendering. On the real-time side each rate-group thread owns a
//! [`TraceRecorder`], allocated once at start-up with fixed capacities: [`TraceRecorder::slice`],
//! [`TraceRecorder::release`] and [`TraceRecorder::missed`] push while there is room and
//! otherwise only count the record as dropped (O(1), no allocation, no panic, no lock). After the
//! run, [`Trace::from_parts`] joins the recorders of all threads into one [`Trace`], sorted by
//! time, which renders as Chrome/Perfetto trace-event JSON ([`Trace::to_perfetto_json`], opened
//! by ui.perfetto.dev and chrome://tracing) or as a self-contained SVG Gantt chart
//! ([`Trace::to_gantt_svg`]). Rendering allocates freely: it is never on the real-time path.
//!
//! Times are ns since the executive's time zero; the trace knows nothing of the application,
//! only task names (`&'static str`) and rate-group indices (0 = highest priority).

use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::io;
use std::num::NonZeroU64;

use serde::Serialize;
use serde_json::json;

/// How a job (one execution of a task) ended, as the executive judged it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SliceOutcome {
    /// Completed within its budget and deadline.
    Ok,
    /// The task reported an error.
    Error,
    /// Ran longer than its execution-time budget.
    OverBudget,
    /// Completed after its deadline.
    DeadlineMiss,
}

impl SliceOutcome {
    /// The name used in the JSON `args` and the SVG tooltips.
    pub fn as_str(self) -> &'static str {
        match self {
            SliceOutcome::Ok => "ok",
            SliceOutcome::Error => "error",
            SliceOutcome::OverBudget => "over_budget",
            SliceOutcome::DeadlineMiss => "deadline_miss",
        }
    }

    /// Whether the chart should flag it (everything but `Ok`).
    pub fn is_fault(self) -> bool {
        self != SliceOutcome::Ok
    }
}

/// One job of one task: when it started and ended on its rate group's thread.
///
/// The interval is wall time from start to end, so a job preempted by a higher-priority group
/// covers the preemption too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Slice {
    /// Task name.
    pub task: &'static str,
    /// Rate-group index, 0 = highest priority.
    pub group: u8,
    /// The frame the job was released in.
    pub frame: u64,
    /// Start, ns since the executive's time zero.
    pub start_ns: u64,
    /// End, ns since the executive's time zero (an end before the start renders as zero length).
    pub end_ns: u64,
    /// How it ended.
    pub outcome: SliceOutcome,
}

/// A rate group's scheduled release and when its first task actually started: the difference
/// is the release latency.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Release {
    /// Rate-group index.
    pub group: u8,
    /// The released frame.
    pub frame: u64,
    /// Scheduled release, ns.
    pub release_ns: u64,
    /// Start of the group's first task in this frame, ns.
    pub start_ns: u64,
}

/// What kind of timing failure a [`Missed`] records.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissKind {
    /// A job of the group was not done by its deadline.
    Deadline,
    /// The group's cycle slipped: a release was skipped because the previous one still ran.
    CycleSlip,
}

impl MissKind {
    /// The event name in the JSON and the SVG tooltips.
    pub fn as_str(self) -> &'static str {
        match self {
            MissKind::Deadline => "deadline miss",
            MissKind::CycleSlip => "cycle slip",
        }
    }
}

/// A deadline miss or a cycle slip of one rate group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Missed {
    /// Rate-group index.
    pub group: u8,
    /// The frame whose job missed (or whose release slipped).
    pub frame: u64,
    /// When it was detected, ns.
    pub at_ns: u64,
    /// Deadline miss or cycle slip.
    pub kind: MissKind,
}

/// A rate group as the renderers label it; index `i` of the list describes group `i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct GroupInfo {
    /// Group name, e.g. "10 Hz".
    pub name: &'static str,
    /// Period in base frames.
    pub period_frames: u32,
    /// OS priority of its thread (e.g. SCHED_FIFO 80), 0 if none; higher runs first.
    pub priority: i32,
    /// Name of its OS thread.
    pub thread: &'static str,
}

/// Records refused because a recorder was full.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Dropped {
    /// Slices dropped.
    pub slices: u64,
    /// Releases and misses dropped.
    pub events: u64,
}

impl Dropped {
    /// Total records dropped; nonzero means the trace is incomplete.
    pub fn total(self) -> u64 {
        self.slices + self.events
    }
}

/// A release or a miss; they share the recorder's event capacity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Event {
    Release(Release),
    Missed(Missed),
}

/// Fixed-capacity recorder owned by one thread; allocates only in [`TraceRecorder::new`].
#[derive(Debug)]
pub struct TraceRecorder {
    slices: Vec<Slice>,
    events: Vec<Event>,
    max_slices: usize,
    max_events: usize,
    dropped: Dropped,
}

impl TraceRecorder {
    /// Allocates room for `max_slices` slices and `max_events` releases and misses together;
    /// nothing is allocated after this.
    pub fn new(max_slices: usize, max_events: usize) -> Self {
        Self {
            slices: Vec::with_capacity(max_slices),
            events: Vec::with_capacity(max_events),
            max_slices,
            max_events,
            dropped: Dropped::default(),
        }
    }

    /// Records a slice, or counts it as dropped when full.
    #[inline]
    pub fn slice(&mut self, slice: Slice) {
        // `with_capacity(n)` guarantees a capacity >= n, so a push below `max_slices` never
        // reallocates.
        if self.slices.len() < self.max_slices {
            self.slices.push(slice);
        } else {
            self.dropped.slices += 1;
        }
    }

    /// Records a release, or counts it as dropped when full.
    #[inline]
    pub fn release(&mut self, release: Release) {
        self.event(Event::Release(release));
    }

    /// Records a miss, or counts it as dropped when full.
    #[inline]
    pub fn missed(&mut self, missed: Missed) {
        self.event(Event::Missed(missed));
    }

    #[inline]
    fn event(&mut self, event: Event) {
        if self.events.len() < self.max_events {
            self.events.push(event);
        } else {
            self.dropped.events += 1;
        }
    }

    /// Whether the next slice or the next event would be dropped (either store is full).
    pub fn is_full(&self) -> bool {
        self.slices.len() >= self.max_slices || self.events.len() >= self.max_events
    }

    /// Slices recorded so far.
    pub fn slices(&self) -> &[Slice] {
        &self.slices
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> Dropped {
        self.dropped
    }

    /// This recorder alone as a trace; see [`Trace::from_parts`] for several threads.
    pub fn finish(self, groups: Vec<GroupInfo>, frame_ns: u64) -> Trace {
        Trace::from_parts(groups, frame_ns, vec![self])
    }
}

/// A finished schedule trace: all threads' records, each list sorted by time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Trace {
    /// The rate groups; index `i` describes group `i`.
    pub groups: Vec<GroupInfo>,
    /// The base frame period, ns (0 if unknown: no frame grid).
    pub frame_ns: u64,
    /// Slices sorted by start, then group.
    pub slices: Vec<Slice>,
    /// Releases sorted by scheduled release, then group.
    pub releases: Vec<Release>,
    /// Misses sorted by detection time, then group.
    pub misses: Vec<Missed>,
    /// Records the recorders dropped, summed.
    pub dropped: Dropped,
    /// The frame with the largest response of the run (its slices are in the trace, also
    /// when it came after the first frames).
    pub worst_frame: Option<u64>,
}

/// The process id the JSON puts every event under.
const PID: u32 = 1;

/// One Chrome trace event; only the fields the format needs for its phase are written.
#[derive(Serialize)]
struct JsonEvent<'a> {
    name: &'a str,
    ph: &'static str,
    pid: u32,
    tid: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    ts: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dur: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    s: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cat: Option<&'static str>,
    args: serde_json::Value,
}

/// The object form of the trace-event format.
#[derive(Serialize)]
struct JsonFile<'a> {
    #[serde(rename = "traceEvents")]
    trace_events: Vec<JsonEvent<'a>>,
    #[serde(rename = "displayTimeUnit")]
    display_time_unit: &'static str,
    #[serde(rename = "otherData")]
    other_data: serde_json::Value,
}

/// ns to the format's µs, keeping ns precision.
fn us(ns: u64) -> f64 {
    ns as f64 / 1_000.0
}

/// The thread id of a rate group (0 is left to process-level records).
fn tid(group: u8) -> u32 {
    u32::from(group) + 1
}

impl Trace {
    /// Joins the recorders of all threads: records concatenated and sorted by time (stable, so
    /// ties keep group order), drop counts summed.
    pub fn from_parts(
        groups: Vec<GroupInfo>,
        frame_ns: u64,
        recorders: Vec<TraceRecorder>,
    ) -> Self {
        let mut slices = Vec::with_capacity(recorders.iter().map(|r| r.slices.len()).sum());
        let mut releases = Vec::new();
        let mut misses = Vec::new();
        let mut dropped = Dropped::default();
        for r in recorders {
            slices.extend_from_slice(&r.slices);
            for e in r.events {
                match e {
                    Event::Release(rel) => releases.push(rel),
                    Event::Missed(m) => misses.push(m),
                }
            }
            dropped.slices += r.dropped.slices;
            dropped.events += r.dropped.events;
        }
        slices.sort_by_key(|s: &Slice| (s.start_ns, s.group));
        releases.sort_by_key(|r: &Release| (r.release_ns, r.group));
        misses.sort_by_key(|m: &Missed| (m.at_ns, m.group));
        Self {
            groups,
            frame_ns,
            slices,
            releases,
            misses,
            dropped,
            worst_frame: None,
        }
    }

    /// Number of lanes: every described group, plus any group index the records use beyond.
    fn lane_count(&self) -> usize {
        let used = self
            .slices
            .iter()
            .map(|s| s.group)
            .chain(self.releases.iter().map(|r| r.group))
            .chain(self.misses.iter().map(|m| m.group))
            .max()
            .map_or(0, |g| usize::from(g) + 1);
        self.groups.len().max(used)
    }

    /// Group indices in display order: higher OS priority first, then lower index (which under
    /// rate-monotonic priorities is the same order).
    fn lane_order(&self) -> Vec<u8> {
        let n = self.lane_count().min(usize::from(u8::MAX) + 1);
        let mut order: Vec<u8> = (0..n).map(|g| g as u8).collect();
        order.sort_by_key(|&g| {
            let prio = self.groups.get(usize::from(g)).map_or(0, |i| i.priority);
            (std::cmp::Reverse(prio), g)
        });
        order
    }

    /// A group's description, or a placeholder for an index `groups` does not describe.
    fn group_label(&self, group: u8) -> (Cow<'static, str>, Option<&GroupInfo>) {
        match self.groups.get(usize::from(group)) {
            Some(info) => (Cow::Borrowed(info.name), Some(info)),
            None => (Cow::Owned(format!("group {group}")), None),
        }
    }

    /// The trace as Chrome/Perfetto trace-event JSON (object form).
    ///
    /// One process "executive"; one thread per rate group, named and sorted by priority with
    /// metadata events; each slice a complete event (`X`, µs with ns precision, args frame and
    /// outcome); each release a thread-scoped instant `release`; each miss a process-scoped
    /// instant `deadline miss` or `cycle slip`; a `frame` counter stepping at every frame
    /// boundary the trace spans. Events after the metadata are sorted by time.
    pub fn to_perfetto_json(&self) -> String {
        let mut out = Vec::new();
        self.write_perfetto_json(&mut out)
            .expect("writing JSON into a Vec cannot fail");
        String::from_utf8(out).expect("serde_json writes UTF-8")
    }

    /// Writes [`Trace::to_perfetto_json`]'s JSON into `w` (e.g. a buffered file).
    pub fn write_perfetto_json<W: io::Write>(&self, w: W) -> io::Result<()> {
        let mut events = vec![JsonEvent {
            name: "process_name",
            ph: "M",
            pid: PID,
            tid: 0,
            ts: None,
            dur: None,
            s: None,
            cat: None,
            args: json!({ "name": "executive" }),
        }];
        for (rank, &g) in self.lane_order().iter().enumerate() {
            let (name, info) = self.group_label(g);
            let label = match info {
                Some(i) => format!(
                    "{name} [{}] every {} frame(s), prio {}",
                    i.thread, i.period_frames, i.priority
                ),
                None => name.into_owned(),
            };
            for (meta, args) in [
                ("thread_name", json!({ "name": label })),
                ("thread_sort_index", json!({ "sort_index": rank })),
            ] {
                events.push(JsonEvent {
                    name: meta,
                    ph: "M",
                    pid: PID,
                    tid: tid(g),
                    ts: None,
                    dur: None,
                    s: None,
                    cat: None,
                    args,
                });
            }
        }

        // Timed events, keyed by exact ns; a stable sort keeps frame, release, slice, miss
        // order at equal times.
        let mut timed: Vec<(u64, JsonEvent<'_>)> = Vec::new();
        if let Some((first, last)) = self.frame_span() {
            // Every frame boundary of the span; for a span of more than 20,000 frames (the
            // worst frame far after the first ones) only the boundaries of frames released.
            let frames: Vec<u64> = if last - first <= 20_000 {
                (first..=last).collect()
            } else {
                let mut f: Vec<u64> = self
                    .releases
                    .iter()
                    .flat_map(|r| {
                        let k = r.release_ns / self.frame_ns.max(1);
                        [k, k + 1]
                    })
                    .collect();
                f.sort_unstable();
                f.dedup();
                f
            };
            for f in frames {
                timed.push((
                    f * self.frame_ns,
                    JsonEvent {
                        name: "frame",
                        ph: "C",
                        pid: PID,
                        tid: 0,
                        ts: Some(us(f * self.frame_ns)),
                        dur: None,
                        s: None,
                        cat: None,
                        args: json!({ "frame": f }),
                    },
                ));
            }
        }
        for r in &self.releases {
            timed.push((
                r.release_ns,
                JsonEvent {
                    name: "release",
                    ph: "i",
                    pid: PID,
                    tid: tid(r.group),
                    ts: Some(us(r.release_ns)),
                    dur: None,
                    s: Some("t"),
                    cat: Some("release"),
                    args: json!({
                        "frame": r.frame,
                        "latency_us": us(r.start_ns.saturating_sub(r.release_ns)),
                    }),
                },
            ));
        }
        for s in &self.slices {
            timed.push((
                s.start_ns,
                JsonEvent {
                    name: s.task,
                    ph: "X",
                    pid: PID,
                    tid: tid(s.group),
                    ts: Some(us(s.start_ns)),
                    dur: Some(us(s.end_ns.saturating_sub(s.start_ns))),
                    s: None,
                    cat: Some("task"),
                    args: json!({ "frame": s.frame, "outcome": s.outcome.as_str() }),
                },
            ));
        }
        for m in &self.misses {
            timed.push((
                m.at_ns,
                JsonEvent {
                    name: m.kind.as_str(),
                    ph: "i",
                    pid: PID,
                    tid: tid(m.group),
                    ts: Some(us(m.at_ns)),
                    dur: None,
                    s: Some("p"),
                    cat: Some("miss"),
                    args: json!({ "frame": m.frame, "group": self.group_label(m.group).0 }),
                },
            ));
        }
        if let (Some(k), Some(r)) = (
            self.worst_frame,
            self.worst_frame
                .and_then(|k| self.releases.iter().find(|r| r.group == 0 && r.frame == k)),
        ) {
            timed.push((
                r.release_ns,
                JsonEvent {
                    name: "worst response",
                    ph: "i",
                    pid: PID,
                    tid: tid(0),
                    ts: Some(us(r.release_ns)),
                    dur: None,
                    s: Some("g"),
                    cat: Some("worst"),
                    args: json!({ "frame": k }),
                },
            ));
        }
        timed.sort_by_key(|(ns, _)| *ns);
        events.extend(timed.into_iter().map(|(_, e)| e));

        let file = JsonFile {
            trace_events: events,
            display_time_unit: "ms",
            other_data: json!({
                "source": "dfac-executive schedule trace",
                "frame_ns": self.frame_ns,
                "rate_groups": self.lane_count(),
                "dropped_slices": self.dropped.slices,
                "dropped_events": self.dropped.events,
            }),
        };
        serde_json::to_writer(w, &file).map_err(io::Error::from)
    }

    /// Earliest record time, ns (slice starts and scheduled releases), if any.
    fn first_ns(&self) -> Option<u64> {
        let s = self.slices.first().map(|s| s.start_ns);
        let r = self.releases.first().map(|r| r.release_ns);
        let m = self.misses.first().map(|m| m.at_ns);
        [s, r, m].into_iter().flatten().min()
    }

    /// Latest record time, ns (slice ends, releases, misses), if any.
    fn last_ns(&self) -> Option<u64> {
        let s = self.slices.iter().map(|s| s.end_ns.max(s.start_ns)).max();
        let r = self.releases.last().map(|r| r.release_ns.max(r.start_ns));
        let m = self.misses.last().map(|m| m.at_ns);
        [s, r, m].into_iter().flatten().max()
    }

    /// First and last frame boundary index the records span, if there is a frame period.
    fn frame_span(&self) -> Option<(u64, u64)> {
        let frame = NonZeroU64::new(self.frame_ns)?;
        let first = self.first_ns()? / frame;
        let last = self.last_ns()?.div_ceil(frame.get()).max(first);
        Some((first, last))
    }

    /// An SVG Gantt chart of the first `frames` frames of the trace, ~1200 px wide.
    ///
    /// The window starts at the frame boundary at or before the earliest record (frame 0 for a
    /// trace from time zero). One lane per rate group (name, period, priority), highest
    /// priority on top; frame boundaries are grid lines labelled with the frame number above
    /// and the time in ms below; slices are rectangles coloured by task (a fixed palette,
    /// cycled past its length), at least 1 px wide, outlined red when the outcome is not `Ok`,
    /// and clipped to the window; releases are ticks at the top of their lane, misses red
    /// triangles; a legend names the tasks drawn. The only `<rect>` elements are the background
    /// and the slices. Self-contained: no external CSS, fonts or scripts. Without a frame
    /// period (`frame_ns == 0`) the window is the whole trace and there is no grid.
    pub fn to_gantt_svg(&self, frames: u64) -> String {
        const WIDTH: f64 = 1200.0;
        const LEFT: f64 = 200.0;
        const RIGHT: f64 = 20.0;
        const TOP: f64 = 48.0;
        const LANE_H: f64 = 36.0;
        const LANE_PITCH: f64 = 46.0;
        const PLOT_W: f64 = WIDTH - LEFT - RIGHT;

        let frame = NonZeroU64::new(self.frame_ns);
        // Window [w0, w1) in ns.
        let (w0, w1) = if let Some(frame) = frame {
            let first = self.first_ns().unwrap_or(0) / frame;
            let w0 = first * self.frame_ns;
            (
                w0,
                w0.saturating_add(frames.max(1).saturating_mul(self.frame_ns)),
            )
        } else {
            let w0 = self.first_ns().unwrap_or(0);
            (w0, self.last_ns().unwrap_or(w0).max(w0 + 1))
        };
        let span = (w1 - w0) as f64;
        let x_of = |ns: u64| LEFT + (ns.clamp(w0, w1) - w0) as f64 / span * PLOT_W;
        let in_window = |ns: u64| ns >= w0 && ns < w1;

        let lanes = self.lane_order();
        let lane_y: HashMap<u8, f64> = lanes
            .iter()
            .enumerate()
            .map(|(i, &g)| (g, TOP + i as f64 * LANE_PITCH))
            .collect();
        let plot_bottom = TOP + lanes.len() as f64 * LANE_PITCH;

        // Slices drawn: those overlapping the window (a zero-length one counts if it starts in it).
        let drawn: Vec<&Slice> = self
            .slices
            .iter()
            .filter(|s| {
                let end = s.end_ns.max(s.start_ns);
                if end == s.start_ns {
                    in_window(s.start_ns)
                } else {
                    s.start_ns < w1 && end > w0
                }
            })
            .collect();

        // Colours by first appearance in the whole trace, so a task keeps its colour whatever
        // the window; the legend lists the drawn tasks in that order.
        let mut colour_index: HashMap<&'static str, usize> = HashMap::new();
        for s in &self.slices {
            let next = colour_index.len();
            colour_index.entry(s.task).or_insert(next);
        }
        let mut legend: Vec<&'static str> = Vec::new();
        for s in &drawn {
            if !legend.contains(&s.task) {
                legend.push(s.task);
            }
        }
        legend.sort_by_key(|t| colour_index[t]);
        let colour = |task: &str| PALETTE[colour_index[task] % PALETTE.len()];

        // Legend layout: items flow left to right and wrap.
        let legend_top = plot_bottom + 40.0;
        let mut legend_items = Vec::with_capacity(legend.len());
        let (mut lx, mut ly) = (LEFT, legend_top);
        for &task in &legend {
            let w = 18.0 + 6.5 * task.chars().count() as f64 + 16.0;
            if lx + w > WIDTH - RIGHT && lx > LEFT {
                lx = LEFT;
                ly += 18.0;
            }
            legend_items.push((task, lx, ly));
            lx += w;
        }
        let legend_bottom = if legend.is_empty() {
            legend_top
        } else {
            ly + 18.0
        };
        let height = legend_bottom + 8.0;

        let mut svg = String::new();
        let _ = write!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif" font-size="11">"#
        );
        let _ = write!(
            svg,
            r##"<rect x="0" y="0" width="{WIDTH}" height="{height}" fill="#ffffff"/>"##
        );
        let mut title = if let Some(frame) = frame {
            format!(
                "Schedule: frames {}..{} (frame {} ms)",
                w0 / frame,
                w1 / frame,
                fmt_ms(self.frame_ns)
            )
        } else {
            format!("Schedule: {} ms to {} ms", fmt_ms(w0), fmt_ms(w1))
        };
        if self.dropped.total() > 0 {
            let _ = write!(
                title,
                ", incomplete: {} slices and {} events dropped",
                self.dropped.slices, self.dropped.events
            );
        }
        let _ = write!(
            svg,
            r#"<text x="{LEFT}" y="18" font-size="13" font-weight="bold">{}</text>"#,
            xml_escape(&title)
        );

        // Frame grid: every boundary when there is room, labels every `step` boundaries.
        if let Some(frame) = frame {
            let n_frames = (w1 - w0) / frame;
            let frame_px = PLOT_W / n_frames.max(1) as f64;
            let label_step = (36.0 / frame_px).ceil().max(1.0) as u64;
            let line_step = if frame_px >= 3.0 { 1 } else { label_step };
            let first = w0 / frame;
            for k in (0..=n_frames).filter(|k| k % line_step == 0) {
                let t = w0 + k * self.frame_ns;
                let x = x_of(t);
                let _ = write!(
                    svg,
                    r##"<line x1="{x:.2}" y1="{:.2}" x2="{x:.2}" y2="{plot_bottom:.2}" stroke="#d0d0d0" stroke-width="1"/>"##,
                    TOP - 6.0
                );
                if k % label_step == 0 {
                    let _ = write!(
                        svg,
                        r##"<text x="{x:.2}" y="{:.2}" text-anchor="middle" fill="#444444">{}</text>"##,
                        TOP - 10.0,
                        first + k
                    );
                    let _ = write!(
                        svg,
                        r##"<text x="{x:.2}" y="{:.2}" text-anchor="middle" fill="#444444">{}</text>"##,
                        plot_bottom + 14.0,
                        fmt_ms(t)
                    );
                }
            }
            let _ = write!(
                svg,
                r##"<text x="{:.2}" y="{:.2}" text-anchor="end" fill="#444444">frame</text>"##,
                LEFT - 8.0,
                TOP - 10.0
            );
        }
        let _ = write!(
            svg,
            r##"<text x="{:.2}" y="{:.2}" text-anchor="end" fill="#444444">time (ms)</text>"##,
            LEFT - 8.0,
            plot_bottom + 14.0
        );

        // Lanes: label, then a baseline under each.
        for &g in &lanes {
            let y = lane_y[&g];
            let (name, info) = self.group_label(g);
            let detail = match info {
                Some(i) => format!(
                    "every {} frame(s), prio {}, {}",
                    i.period_frames, i.priority, i.thread
                ),
                None => "undescribed group".to_owned(),
            };
            let _ = write!(
                svg,
                r#"<text x="8" y="{:.2}" font-weight="bold">{}</text>"#,
                y + 15.0,
                xml_escape(&name)
            );
            let _ = write!(
                svg,
                r##"<text x="8" y="{:.2}" font-size="10" fill="#555555">{}</text>"##,
                y + 29.0,
                xml_escape(&detail)
            );
            let _ = write!(
                svg,
                r##"<line x1="{LEFT}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="#999999" stroke-width="1"/>"##,
                y + LANE_H,
                WIDTH - RIGHT,
                y + LANE_H
            );
        }

        // Slices.
        for s in &drawn {
            let Some(&y) = lane_y.get(&s.group) else {
                continue;
            };
            let end = s.end_ns.max(s.start_ns);
            let x0 = x_of(s.start_ns);
            let w = (x_of(end) - x0).max(1.0);
            let stroke = if s.outcome.is_fault() {
                r##" stroke="#d00000" stroke-width="2""##
            } else {
                ""
            };
            let _ = write!(
                svg,
                r#"<rect x="{x0:.2}" y="{:.2}" width="{w:.2}" height="{:.2}" fill="{}"{stroke}><title>{}</title></rect>"#,
                y + 6.0,
                LANE_H - 10.0,
                colour(s.task),
                xml_escape(&format!(
                    "{} frame {}: {} ms + {} ms, {}",
                    s.task,
                    s.frame,
                    fmt_ms(s.start_ns),
                    fmt_ms(end - s.start_ns),
                    s.outcome.as_str()
                ))
            );
            // The name inside when it fits.
            if w > 6.5 * s.task.chars().count() as f64 + 6.0 {
                let _ = write!(
                    svg,
                    r##"<text x="{:.2}" y="{:.2}" font-size="10" fill="#000000">{}</text>"##,
                    x0 + 3.0,
                    y + 24.0,
                    xml_escape(s.task)
                );
            }
        }

        // Release ticks.
        for r in self.releases.iter().filter(|r| in_window(r.release_ns)) {
            let Some(&y) = lane_y.get(&r.group) else {
                continue;
            };
            let x = x_of(r.release_ns);
            let _ = write!(
                svg,
                r##"<line x1="{x:.2}" y1="{:.2}" x2="{x:.2}" y2="{:.2}" stroke="#222222" stroke-width="1.5"><title>release frame {} (latency {} ms)</title></line>"##,
                y,
                y + 6.0,
                r.frame,
                fmt_ms(r.start_ns.saturating_sub(r.release_ns))
            );
        }

        // Misses: red triangles pointing down at the lane.
        for m in self.misses.iter().filter(|m| in_window(m.at_ns)) {
            let Some(&y) = lane_y.get(&m.group) else {
                continue;
            };
            let x = x_of(m.at_ns);
            let _ = write!(
                svg,
                r##"<path d="M{:.2} {:.2}L{:.2} {:.2}L{x:.2} {:.2}Z" fill="#d00000"><title>{} frame {} at {} ms</title></path>"##,
                x - 5.0,
                y - 4.0,
                x + 5.0,
                y - 4.0,
                y + 6.0,
                m.kind.as_str(),
                m.frame,
                fmt_ms(m.at_ns)
            );
        }

        // Legend: square swatches drawn as paths, so that the only rects are background and
        // slices.
        for &(task, x, y) in &legend_items {
            let _ = write!(
                svg,
                r#"<path d="M{x:.2} {:.2}h12v12h-12Z" fill="{}"/>"#,
                y - 10.0,
                colour(task)
            );
            let _ = write!(
                svg,
                r#"<text x="{:.2}" y="{y:.2}">{}</text>"#,
                x + 18.0,
                xml_escape(task)
            );
        }

        svg.push_str("</svg>");
        svg
    }
}

/// Task colours, light enough for black text; red is left to faults.
const PALETTE: [&str; 12] = [
    "#4e79a7", "#f28e2b", "#59a14f", "#76b7b2", "#edc948", "#b07aa1", "#ff9da7", "#9c755f",
    "#bab0ac", "#86bcb6", "#8cd17d", "#a0cbe8",
];

/// ns as ms with up to 3 decimals, trailing zeros trimmed.
fn fmt_ms(ns: u64) -> String {
    let s = format!("{:.3}", ns as f64 / 1e6);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

/// Escapes text for XML character data and attribute values (`&`, `<`, `>`, `"`, `'`).
fn xml_escape(s: &str) -> Cow<'_, str> {
    quick_xml::escape::escape(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    const MS: u64 = 1_000_000;

    fn slice(task: &'static str, group: u8, frame: u64, start_ns: u64, end_ns: u64) -> Slice {
        Slice {
            task,
            group,
            frame,
            start_ns,
            end_ns,
            outcome: SliceOutcome::Ok,
        }
    }

    fn groups() -> Vec<GroupInfo> {
        vec![
            GroupInfo {
                name: "10 Hz",
                period_frames: 1,
                priority: 80,
                thread: "exec-10hz",
            },
            GroupInfo {
                name: "1 Hz",
                period_frames: 10,
                priority: 79,
                thread: "exec-1hz",
            },
        ]
    }

    #[test]
    fn recorder_drops_and_counts_when_full_without_growing() {
        let mut rec = TraceRecorder::new(3, 2);
        let (cs, ce) = (rec.slices.capacity(), rec.events.capacity());
        assert!(!rec.is_full());
        for i in 0..10 {
            rec.slice(slice("t", 0, i, i * 10, i * 10 + 5));
        }
        assert!(rec.is_full());
        for i in 0..5 {
            rec.release(Release {
                group: 0,
                frame: i,
                release_ns: i,
                start_ns: i,
            });
        }
        rec.missed(Missed {
            group: 0,
            frame: 0,
            at_ns: 0,
            kind: MissKind::Deadline,
        });
        assert_eq!(rec.slices.capacity(), cs);
        assert_eq!(rec.events.capacity(), ce);
        assert_eq!(rec.slices().len(), 3);
        assert_eq!(rec.events.len(), 2);
        assert_eq!(
            rec.dropped(),
            Dropped {
                slices: 7,
                events: 4
            }
        );
        // The first records are kept, the later ones dropped.
        assert_eq!(rec.slices()[2].frame, 2);
        let trace = rec.finish(groups(), 100 * MS);
        assert_eq!(trace.slices.len(), 3);
        assert_eq!(trace.releases.len(), 2);
        assert!(trace.misses.is_empty());
        assert_eq!(trace.dropped.total(), 11);
    }

    #[test]
    fn zero_capacity_recorder_records_nothing() {
        let mut rec = TraceRecorder::new(0, 0);
        assert!(rec.is_full());
        rec.slice(slice("t", 0, 0, 0, 1));
        assert_eq!(rec.slices.capacity(), 0);
        assert_eq!(rec.dropped().slices, 1);
    }

    #[test]
    fn from_parts_merges_threads_sorted_by_time() {
        let mut hi = TraceRecorder::new(8, 8);
        let mut lo = TraceRecorder::new(8, 8);
        lo.slice(slice("slow", 1, 0, 20, 170));
        hi.slice(slice("a", 0, 0, 0, 10));
        hi.slice(slice("a", 0, 1, 100, 110));
        lo.missed(Missed {
            group: 1,
            frame: 0,
            at_ns: 90,
            kind: MissKind::CycleSlip,
        });
        hi.missed(Missed {
            group: 0,
            frame: 1,
            at_ns: 50,
            kind: MissKind::Deadline,
        });
        lo.slice(slice("x", 1, 0, 0, 0)); // full: dropped below
        let mut small = TraceRecorder::new(0, 0);
        small.slice(slice("y", 1, 0, 0, 1));
        let t = Trace::from_parts(groups(), 100, vec![lo, hi, small]);
        let starts: Vec<(u64, u8)> = t.slices.iter().map(|s| (s.start_ns, s.group)).collect();
        assert_eq!(starts, [(0, 0), (0, 1), (20, 1), (100, 0)]);
        let at: Vec<u64> = t.misses.iter().map(|m| m.at_ns).collect();
        assert_eq!(at, [50, 90]);
        assert_eq!(t.dropped.slices, 1);
    }

    fn json_trace() -> Trace {
        let mut hi = TraceRecorder::new(16, 16);
        let mut lo = TraceRecorder::new(16, 16);
        hi.release(Release {
            group: 0,
            frame: 0,
            release_ns: 0,
            start_ns: 1_000,
        });
        hi.slice(slice("gyro", 0, 0, 1_500, 4_000));
        hi.slice(slice("law", 0, 0, 4_000, 9_123));
        lo.slice(Slice {
            outcome: SliceOutcome::OverBudget,
            ..slice("filter", 1, 0, 9_500, 150_000)
        });
        hi.release(Release {
            group: 0,
            frame: 1,
            release_ns: 100_000,
            start_ns: 100_250,
        });
        hi.slice(slice("gyro", 0, 1, 100_250, 101_000));
        lo.missed(Missed {
            group: 1,
            frame: 0,
            at_ns: 100_000,
            kind: MissKind::Deadline,
        });
        Trace::from_parts(groups(), 100_000, vec![lo, hi])
    }

    fn events(v: &Value) -> &[Value] {
        v["traceEvents"].as_array().unwrap()
    }

    #[test]
    fn perfetto_json_parses_and_has_metadata_slices_instants() {
        let trace = json_trace();
        let text = trace.to_perfetto_json();
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["displayTimeUnit"], "ms");
        assert_eq!(v["otherData"]["frame_ns"], 100_000);
        let ev = events(&v);
        let meta = |name: &str| -> Vec<&Value> {
            ev.iter()
                .filter(|e| e["ph"] == "M" && e["name"] == name)
                .collect()
        };
        let proc = meta("process_name");
        assert_eq!(proc.len(), 1);
        assert_eq!(proc[0]["args"]["name"], "executive");

        let names = meta("thread_name");
        assert_eq!(names.len(), 2);
        let tid_of = |group: &str| -> u64 {
            names
                .iter()
                .find(|e| e["args"]["name"].as_str().unwrap().starts_with(group))
                .unwrap()["tid"]
                .as_u64()
                .unwrap()
        };
        let (t10, t1) = (tid_of("10 Hz"), tid_of("1 Hz"));
        assert_ne!(t10, t1);
        assert!(names[0]["args"]["name"]
            .as_str()
            .unwrap()
            .contains("exec-10hz"));
        let sort = meta("thread_sort_index");
        let sort_of = |tid: u64| {
            sort.iter().find(|e| e["tid"] == tid).unwrap()["args"]["sort_index"]
                .as_u64()
                .unwrap()
        };
        assert!(sort_of(t10) < sort_of(t1), "priority 80 above 79");
        // Metadata first.
        let first_timed = ev.iter().position(|e| e["ph"] != "M").unwrap();
        assert!(ev[first_timed..].iter().all(|e| e["ph"] != "M"));

        let xs: Vec<&Value> = ev.iter().filter(|e| e["ph"] == "X").collect();
        assert_eq!(xs.len(), trace.slices.len());
        for (x, s) in xs.iter().zip(&trace.slices) {
            assert_eq!(x["name"], s.task);
            assert_eq!(x["pid"], 1);
            assert_eq!(x["ts"].as_f64().unwrap(), s.start_ns as f64 / 1e3);
            assert_eq!(
                x["dur"].as_f64().unwrap(),
                (s.end_ns - s.start_ns) as f64 / 1e3
            );
            assert_eq!(x["args"]["frame"], s.frame);
            assert_eq!(x["tid"], if s.group == 0 { t10 } else { t1 });
        }
        assert_eq!(xs[0]["ts"].as_f64(), Some(1.5));
        assert_eq!(xs[0]["dur"].as_f64(), Some(2.5));
        assert_eq!(xs[1]["dur"].as_f64(), Some(5.123));
        assert_eq!(xs[2]["args"]["outcome"], "over_budget");
        assert_eq!(xs[0]["args"]["outcome"], "ok");

        // Timed events sorted by ts.
        let ts: Vec<f64> = ev[first_timed..]
            .iter()
            .map(|e| e["ts"].as_f64().unwrap())
            .collect();
        assert!(ts.windows(2).all(|w| w[0] <= w[1]), "{ts:?}");

        let rel: Vec<&Value> = ev.iter().filter(|e| e["name"] == "release").collect();
        assert_eq!(rel.len(), 2);
        assert!(rel
            .iter()
            .all(|e| e["ph"] == "i" && e["s"] == "t" && e["tid"] == t10));
        assert_eq!(rel[1]["ts"].as_f64(), Some(100.0));
        assert_eq!(rel[1]["args"]["latency_us"].as_f64(), Some(0.25));
        let miss: Vec<&Value> = ev.iter().filter(|e| e["name"] == "deadline miss").collect();
        assert_eq!(miss.len(), 1);
        assert_eq!(miss[0]["ph"], "i");
        assert_eq!(miss[0]["s"], "p");
        assert_eq!(miss[0]["args"]["group"], "1 Hz");
        // Frame counter at boundaries 0, 100 µs and 200 µs (the last slice ends at 150 µs).
        let frames: Vec<f64> = ev
            .iter()
            .filter(|e| e["ph"] == "C")
            .map(|e| e["ts"].as_f64().unwrap())
            .collect();
        assert_eq!(frames, [0.0, 100.0, 200.0]);
    }

    #[test]
    fn perfetto_json_escapes_names_and_writes_to_io() {
        let mut rec = TraceRecorder::new(1, 0);
        rec.slice(slice("a\"b\\c\n", 0, 0, 0, 1));
        let trace = rec.finish(Vec::new(), 0);
        let mut buf = Vec::new();
        trace.write_perfetto_json(&mut buf).unwrap();
        let v: Value = serde_json::from_slice(&buf).unwrap();
        let x = events(&v).iter().find(|e| e["ph"] == "X").unwrap();
        assert_eq!(x["name"], "a\"b\\c\n");
        // An undescribed group still gets a named thread.
        assert!(events(&v)
            .iter()
            .any(|e| e["name"] == "thread_name" && e["args"]["name"] == "group 0"));
    }

    /// 10 Hz group with three tasks over 12 frames of 100 ms, and a 1 Hz task of 150 ms per
    /// job started after the 10 Hz work of frames 0 and 10, so preempted by frames 1 and 11.
    fn gantt_trace() -> Trace {
        let mut hi = TraceRecorder::new(64, 64);
        let mut lo = TraceRecorder::new(8, 8);
        for f in 0..12u64 {
            let t0 = f * 100 * MS;
            hi.release(Release {
                group: 0,
                frame: f,
                release_ns: t0,
                start_ns: t0 + 50_000,
            });
            hi.slice(slice("gyro", 0, f, t0 + 50_000, t0 + 3 * MS));
            let law = Slice {
                outcome: if f == 4 {
                    SliceOutcome::OverBudget
                } else {
                    SliceOutcome::Ok
                },
                ..slice("a<b&c", 0, f, t0 + 3 * MS, t0 + 8 * MS)
            };
            hi.slice(law);
            // A tiny slice: 200 ns, far below a pixel.
            hi.slice(slice("act", 0, f, t0 + 8 * MS, t0 + 8 * MS + 200));
        }
        for f in [0u64, 10] {
            let t0 = f * 100 * MS;
            lo.release(Release {
                group: 1,
                frame: f,
                release_ns: t0,
                start_ns: t0 + 9 * MS,
            });
            lo.slice(slice("estimator", 1, f, t0 + 9 * MS, t0 + 159 * MS));
        }
        lo.missed(Missed {
            group: 1,
            frame: 10,
            at_ns: 1_100 * MS,
            kind: MissKind::Deadline,
        });
        Trace::from_parts(groups(), 100 * MS, vec![hi, lo])
    }

    /// Minimal well-formedness: tags balance, no stray `<` or `&` in text, one root.
    fn check_xml(s: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = s;
        let mut roots = 0;
        while let Some(i) = rest.find('<') {
            check_text(&rest[..i]);
            let j = rest[i..].find('>').expect("unclosed tag") + i;
            let tag = &rest[i + 1..j];
            assert!(!tag.contains('<'), "'<' inside tag {tag}");
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop(), Some(name), "mismatched </{name}>");
            } else {
                let name = tag.split_whitespace().next().unwrap().trim_end_matches('/');
                if stack.is_empty() {
                    roots += 1;
                }
                // Attribute values: quotes balanced, text escaped.
                assert_eq!(tag.matches('"').count() % 2, 0, "quotes in {tag}");
                check_text(tag);
                if !tag.ends_with('/') {
                    stack.push(name);
                }
            }
            rest = &rest[j + 1..];
        }
        check_text(rest);
        assert!(stack.is_empty(), "unclosed {stack:?}");
        assert_eq!(roots, 1);
    }

    fn check_text(t: &str) {
        assert!(!t.contains('<'), "'<' in text {t}");
        for (i, _) in t.match_indices('&') {
            let ent = &t[i..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                    .iter()
                    .any(|e| ent.starts_with(e)),
                "bare & in {t}"
            );
        }
    }

    fn count(s: &str, pat: &str) -> usize {
        s.matches(pat).count()
    }

    #[test]
    fn gantt_svg_of_preempted_schedule() {
        let trace = gantt_trace();
        // The fixture's point: the first 1 Hz job overlaps the three 10 Hz slices of frame 1.
        let est = trace.slices.iter().find(|s| s.task == "estimator").unwrap();
        let overlapped = trace
            .slices
            .iter()
            .filter(|s| s.group == 0 && s.start_ns < est.end_ns && s.end_ns > est.start_ns)
            .count();
        assert_eq!(overlapped, 3);

        let svg = trace.to_gantt_svg(12);
        assert!(svg.starts_with("<svg"));
        assert!(svg.ends_with("</svg>"));
        check_xml(&svg);
        // Background + 36 slices of 10 Hz + 2 of 1 Hz.
        assert_eq!(count(&svg, "<rect"), 1 + 36 + 2);
        // Escaped task name, never raw.
        assert!(svg.contains("a&lt;b&amp;c"));
        assert!(!svg.contains("a<b&c"));
        // Lane labels with period and priority, frame labels up to 12.
        assert!(svg.contains(">10 Hz</text>"));
        assert!(svg.contains("every 10 frame(s), prio 79, exec-1hz"));
        assert!(svg.contains(">12</text>"));
        // The over-budget slice is outlined red; the miss is a red marker.
        assert_eq!(count(&svg, r##"stroke="#d00000""##), 1);
        assert_eq!(count(&svg, "<title>deadline miss frame 10"), 1);
        // Release ticks: 12 + 2.
        assert_eq!(count(&svg, "<title>release frame"), 14);
        // Legend: one swatch per task.
        for t in ["gyro", "a&lt;b&amp;c", "act", "estimator"] {
            assert!(svg.contains(&format!(">{t}</text>")), "{t}");
        }
        // Every rect at least 1 px wide (the 200 ns slices included).
        for w in svg.split("width=\"").skip(1) {
            let w: f64 = w[..w.find('"').unwrap()].parse().unwrap();
            assert!(w >= 1.0, "{w}");
        }
        // Same task, same colour.
        let fills: Vec<&str> = svg
            .split("<rect")
            .skip(2)
            .filter(|r| r.contains("<title>gyro "))
            .map(|r| {
                let f = &r[r.find("fill=\"").unwrap() + 6..];
                &f[..f.find('"').unwrap()]
            })
            .collect();
        assert_eq!(fills.len(), 12);
        assert!(fills.iter().all(|f| *f == fills[0]));
    }

    #[test]
    fn gantt_svg_window_clips_to_first_frames() {
        let trace = gantt_trace();
        let svg = trace.to_gantt_svg(5);
        check_xml(&svg);
        // Frames 0..5: 15 slices of 10 Hz, the first 1 Hz job; not the second.
        assert_eq!(count(&svg, "<rect"), 1 + 15 + 1);
        assert_eq!(count(&svg, "<title>release frame"), 5 + 1);
        assert_eq!(count(&svg, "<title>deadline miss"), 0);
        assert!(svg.contains(">5</text>") && !svg.contains(">6</text>"));
    }

    #[test]
    fn gantt_svg_of_empty_trace_is_valid() {
        let trace = TraceRecorder::new(0, 0).finish(groups(), 100 * MS);
        let svg = trace.to_gantt_svg(3);
        check_xml(&svg);
        assert_eq!(count(&svg, "<rect"), 1);
        let svg = TraceRecorder::new(0, 0)
            .finish(Vec::new(), 0)
            .to_gantt_svg(0);
        check_xml(&svg);
    }

    #[test]
    fn xml_escape_all_specials() {
        assert_eq!(xml_escape("plain"), "plain");
        assert_eq!(xml_escape(r#"<a&'b">"#), "&lt;a&amp;&apos;b&quot;&gt;");
    }
}
