//! Record and replay of a controller's inputs, for V&V: the controller of a PIL run writes
//! one record per frame it answered: what the DFAC was given and the command it sent; `dfac
//! replay` feeds the same inputs to a fresh DFAC built from the scenario stored in the log and
//! checks that the commands come out bit for bit the same, printing the first difference if
//! any. A wall-clock run's records also say how each frame was answered ([`Kind`]): on the
//! sensor frame received, on a predicted frame (none arrived in time), or in safe mode.
//!
//! Format (little-endian): magic `DFACLOG1`, u32 version (3), u32 sensor-frame size, u32
//! command-frame size, u32 fingerprint length + the frame fingerprint (`dfac_ipc::
//! FRAMES_FINGERPRINT`; read if [`dfac_ipc::same_frames`] accepts it: this build's, or an older
//! build's of the same frame layout), u32 scenario length + the resolved scenario TOML, u64
//! FNV-1a 64 of all the header bytes before it; then one record per frame: u64 kind, sensor
//! frame bytes, command frame bytes, FNV-1a 64 of the three; last, an end record (kind 3, the
//! sensor frame's `frame` = the number of records before it) written when the recording
//! finishes. A corrupted header is refused; a corrupted record, a truncated log (at a record
//! boundary too: the end record is missing) or bytes after the end record are reported with the
//! byte offset, and the records before it are still replayed. Lengths read from the file are
//! bounded before anything is allocated for them.

use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

use anyhow::Context;

use dfac_ipc::{
    fnv1a64 as fnv, same_frames, AsBytes, CommandFrame, SensorFrame, FRAMES_FINGERPRINT,
};

const MAGIC: &[u8; 8] = b"DFACLOG1";
const VERSION: u32 = 3;
/// Kind of the end record.
const END: u64 = 3;
/// Longest frame fingerprint and scenario a header may declare, bytes.
const MAX_FINGERPRINT: usize = 1024;
const MAX_SCENARIO: usize = 1 << 20;
const S: usize = core::mem::size_of::<SensorFrame>();
const C: usize = core::mem::size_of::<CommandFrame>();
/// Bytes per record: kind, sensor frame, command frame, checksum.
pub const RECORD: usize = 8 + S + C + 8;

/// How the controller answered a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The DFAC stepped on the sensor frame received.
    Measured = 0,
    /// No sensor frame arrived in time: the DFAC stepped on an empty frame (no valid
    /// measurement: the embedded model predicts, eq. 15-19 without the noise estimate).
    Predicted = 1,
    /// Safe mode: the command is [`dfac_tasks::dfac::safe_command`], the DFAC did not step.
    Safe = 2,
}

impl Kind {
    fn from_u64(v: u64) -> Option<Self> {
        match v {
            0 => Some(Self::Measured),
            1 => Some(Self::Predicted),
            2 => Some(Self::Safe),
            _ => None,
        }
    }
}

/// One record: how the frame was answered, the DFAC's input (for a safe-mode frame an empty
/// frame with its number and time), and the command sent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    /// How.
    pub kind: Kind,
    /// The input.
    pub sensors: SensorFrame,
    /// The command.
    pub command: CommandFrame,
}

/// A log being written.
pub struct Recorder {
    out: BufWriter<File>,
    records: u64,
}

impl Recorder {
    /// Create `path` with its header.
    pub fn create(path: &Path, scenario_toml: &str) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let f = crate::results::create_file(path)
            .with_context(|| format!("creating log {}", path.display()))?;
        anyhow::ensure!(
            scenario_toml.len() <= MAX_SCENARIO,
            "the scenario ({} bytes) is longer than a log holds ({MAX_SCENARIO})",
            scenario_toml.len()
        );
        let mut header = MAGIC.to_vec();
        for v in [VERSION, S as u32, C as u32, FRAMES_FINGERPRINT.len() as u32] {
            header.extend(v.to_le_bytes());
        }
        header.extend(FRAMES_FINGERPRINT.as_bytes());
        header.extend((scenario_toml.len() as u32).to_le_bytes());
        header.extend(scenario_toml.as_bytes());
        let sum = fnv(&[&header]);
        header.extend(sum.to_le_bytes());
        let mut out = BufWriter::with_capacity(1 << 20, f);
        out.write_all(&header)?;
        Ok(Self { out, records: 0 })
    }

    /// Append one frame answered on the sensor frame received.
    pub fn record(&mut self, s: &SensorFrame, c: &CommandFrame) -> anyhow::Result<()> {
        self.write(&Record {
            kind: Kind::Measured,
            sensors: *s,
            command: *c,
        })
    }

    /// Append one record.
    pub fn write(&mut self, r: &Record) -> anyhow::Result<()> {
        self.raw(r.kind as u64, &r.sensors, &r.command)?;
        self.records += 1;
        Ok(())
    }

    fn raw(&mut self, kind: u64, s: &SensorFrame, c: &CommandFrame) -> anyhow::Result<()> {
        let kind = kind.to_le_bytes();
        let (s, c) = (s.as_bytes(), c.as_bytes());
        self.out.write_all(&kind)?;
        self.out.write_all(s)?;
        self.out.write_all(c)?;
        self.out.write_all(&fnv(&[&kind, s, c]).to_le_bytes())?;
        Ok(())
    }

    /// Write the end record (the record count) and flush to disk. A log without it (the
    /// recorder never finished) reads as truncated.
    pub fn finish(mut self) -> anyhow::Result<()> {
        let end = SensorFrame {
            frame: self.records,
            ..SensorFrame::default()
        };
        self.raw(END, &end, &CommandFrame::default())?;
        self.out.flush().context("flushing the log")
    }
}

/// A log read back: the scenario, the frames, and the first defect if any.
pub struct Log {
    /// Resolved scenario TOML of the recorded run.
    pub scenario: String,
    /// Valid records, in order.
    pub records: Vec<Record>,
    /// First defect: (byte offset, what).
    pub defect: Option<(usize, String)>,
}

/// Read a log; a bad header is an error naming its offset, a bad record ends the valid part.
pub fn read(path: &Path) -> anyhow::Result<Log> {
    let bad =
        |off: usize, what: &str| anyhow::anyhow!("{}: byte offset {off}: {what}", path.display());
    // A regular file only (a FIFO or a device such as /dev/zero is refused before reading);
    // the magic first, so an unrelated file is refused after 8 bytes; then at most the longest
    // header and a 30-day run of records.
    let mut f = crate::results::open_input(path, false)
        .with_context(|| format!("reading log {}", path.display()))?;
    let mut bytes = vec![0u8; 8];
    f.read_exact(&mut bytes)
        .map_err(|_| bad(0, "truncated header (magic)"))?;
    if bytes != MAGIC {
        return Err(bad(0, "not a dfac log (magic)"));
    }
    let max = 64 + MAX_FINGERPRINT + MAX_SCENARIO + (30 * 864_000 + 2) * RECORD;
    f.take(max as u64)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading log {}", path.display()))?;
    let mut off = 0usize;
    let take = |n: usize, what: &str, off: &mut usize| -> anyhow::Result<&[u8]> {
        let end = off
            .checked_add(n)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| bad(*off, &format!("truncated header ({what})")))?;
        let s = &bytes[*off..end];
        *off = end;
        Ok(s)
    };
    take(8, "magic", &mut off)?;
    let u32_at = |what: &str, off: &mut usize| -> anyhow::Result<u32> {
        Ok(u32::from_le_bytes(
            take(4, what, off)?.try_into().expect("4 bytes"),
        ))
    };
    let version = u32_at("version", &mut off)?;
    if version != VERSION {
        return Err(bad(
            8,
            &format!("version {version}, this build reads {VERSION}"),
        ));
    }
    let (s, c) = (
        u32_at("sensor size", &mut off)? as usize,
        u32_at("command size", &mut off)? as usize,
    );
    if (s, c) != (S, C) {
        return Err(bad(
            12,
            &format!("frame sizes {s}/{c}, this build has {S}/{C}"),
        ));
    }
    let fp_len = u32_at("fingerprint length", &mut off)? as usize;
    if fp_len > MAX_FINGERPRINT {
        return Err(bad(
            off - 4,
            &format!("fingerprint length {fp_len} > {MAX_FINGERPRINT}"),
        ));
    }
    let fp_off = off;
    let fp = take(fp_len, "fingerprint", &mut off)?.to_vec();
    if !same_frames(&fp) {
        return Err(bad(
            fp_off,
            &format!(
                "frames fingerprint {} differs from this build's {FRAMES_FINGERPRINT}",
                String::from_utf8_lossy(&fp)
            ),
        ));
    }
    let sc_len = u32_at("scenario length", &mut off)? as usize;
    if sc_len > MAX_SCENARIO {
        return Err(bad(
            off - 4,
            &format!("scenario length {sc_len} > {MAX_SCENARIO}"),
        ));
    }
    let sc_off = off;
    let sc = take(sc_len, "scenario", &mut off)?;
    let sum_off = off;
    let sum = u64::from_le_bytes(
        take(8, "header checksum", &mut off)?
            .try_into()
            .expect("8 bytes"),
    );
    if sum != fnv(&[&bytes[..sum_off]]) {
        return Err(bad(sum_off, "header checksum mismatch (corrupted header)"));
    }
    let scenario =
        String::from_utf8(sc.to_vec()).map_err(|_| bad(sc_off, "scenario is not UTF-8"))?;
    let mut records = Vec::with_capacity((bytes.len() - off) / RECORD);
    let mut defect = None;
    let mut ended = false;
    while off < bytes.len() {
        if ended {
            defect = Some((off, "bytes after the end record".to_string()));
            break;
        }
        let k = records.len();
        if bytes.len() - off < RECORD {
            defect = Some((
                off,
                format!(
                    "truncated: record {k} has {} of {RECORD} bytes",
                    bytes.len() - off
                ),
            ));
            break;
        }
        let r = &bytes[off..off + RECORD];
        let (kind, s, c) = (&r[..8], &r[8..8 + S], &r[8 + S..8 + S + C]);
        let sum = u64::from_le_bytes(r[8 + S + C..].try_into().expect("8 bytes"));
        if sum != fnv(&[kind, s, c]) {
            defect = Some((off, format!("record {k}: checksum mismatch (corrupted)")));
            break;
        }
        let kind_value = u64::from_le_bytes(kind.try_into().expect("8 bytes"));
        if kind_value == END {
            let count = SensorFrame::from_bytes(s).expect("sensor-frame size").frame;
            if count != k as u64 {
                defect = Some((
                    off,
                    format!("end record counts {count} records, the log holds {k}"),
                ));
                break;
            }
            ended = true;
            off += RECORD;
            continue;
        }
        let Some(kind) = Kind::from_u64(kind_value) else {
            defect = Some((off, format!("record {k}: unknown kind {kind_value}")));
            break;
        };
        records.push(Record {
            kind,
            sensors: SensorFrame::from_bytes(s).expect("sensor-frame size"),
            command: CommandFrame::from_bytes(c).expect("command-frame size"),
        });
        off += RECORD;
    }
    if !ended && defect.is_none() {
        defect = Some((
            off,
            format!(
                "truncated: no end record after record {} (the recording did not finish)",
                records.len()
            ),
        ));
    }
    Ok(Log {
        scenario,
        records,
        defect,
    })
}

/// Result of a replay.
#[derive(Debug)]
pub struct Replay {
    /// Frames compared.
    pub frames: usize,
    /// First frame whose command differs: (frame number, what differs).
    pub first_difference: Option<(u64, String)>,
    /// Defect of the log, if any: (byte offset, what).
    pub defect: Option<(usize, String)>,
}

fn diff(a: &CommandFrame, b: &CommandFrame) -> String {
    let mut d = Vec::new();
    if a.ita_thrust.to_bits() != b.ita_thrust.to_bits() {
        d.push(format!(
            "ita_thrust {:e} recorded, {:e} replayed",
            a.ita_thrust, b.ita_thrust
        ));
    }
    for k in 0..a.mta_thrust.len() {
        if a.mta_thrust[k].to_bits() != b.mta_thrust[k].to_bits() {
            d.push(format!(
                "mta_thrust[{k}] {:e} recorded, {:e} replayed",
                a.mta_thrust[k], b.mta_thrust[k]
            ));
        }
    }
    for (name, x, y) in [
        ("frame", a.frame, b.frame),
        ("mode", a.mode.into(), b.mode.into()),
        ("health", a.health.into(), b.health.into()),
    ] {
        if x != y {
            d.push(format!("{name} {x} recorded, {y} replayed"));
        }
    }
    if a.time.to_bits() != b.time.to_bits() {
        d.push(format!("time {} recorded, {} replayed", a.time, b.time));
    }
    d.join("; ")
}

/// Re-run the DFAC of the log's scenario on its sensor frames and compare the commands.
pub fn replay(path: &Path) -> anyhow::Result<Replay> {
    let log = read(path)?;
    let scn =
        crate::scenario::Scenario::load(Some((&log.scenario, "log scenario")), &Default::default())
            .context("the scenario stored in the log")?;
    let (first_difference, _) = crate::flight::with_dfac(&scn.dfac_config()?, |dfac| {
        let mut first = None;
        for r in &log.records {
            let (s, recorded) = (&r.sensors, &r.command);
            let c = match r.kind {
                Kind::Measured | Kind::Predicted => dfac.step(s),
                Kind::Safe => dfac.safe(s.frame, s.time),
            };
            if c.as_bytes() != recorded.as_bytes() && first.is_none() {
                first = Some((s.frame, diff(recorded, &c)));
            }
        }
        first
    })?;
    Ok(Replay {
        frames: log.records.len(),
        first_difference,
        defect: log.defect,
    })
}

/// A [`Recorder`] on a thread of its own, fed through a bounded lock-free queue: the real-time
/// thread only pushes (no I/O, no allocation, never blocks). A full queue drops the record and
/// counts it; a log with drops does not replay completely, and the run says so.
pub struct BackgroundRecorder {
    queue: std::sync::Arc<crossbeam_queue::ArrayQueue<Record>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<anyhow::Result<()>>>,
    dropped: u64,
}

impl BackgroundRecorder {
    /// Records the queue can hold (400 s at 10 Hz; the writer drains it every 10 ms).
    pub const CAPACITY: usize = 4096;

    /// Start writing `path` with its header.
    pub fn create(path: &Path, scenario_toml: &str) -> anyhow::Result<Self> {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::Arc;
        let mut rec = Recorder::create(path, scenario_toml)?;
        let queue = Arc::new(crossbeam_queue::ArrayQueue::new(Self::CAPACITY));
        let stop = Arc::new(AtomicBool::new(false));
        let (q, st) = (queue.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || -> anyhow::Result<()> {
                loop {
                    let stopping = st.load(Ordering::Acquire);
                    while let Some(r) = q.pop() {
                        rec.write(&r)?;
                    }
                    if stopping {
                        return rec.finish();
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
            })
            .context("starting the recorder thread")?;
        Ok(Self {
            queue,
            stop,
            thread: Some(thread),
            dropped: 0,
        })
    }

    /// Queue one record (never blocks).
    #[inline]
    pub fn push(&mut self, r: Record) {
        if self.queue.push(r).is_err() {
            self.dropped += 1;
        }
    }

    /// Write what is queued, close the log; returns the records dropped.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r.context("writing the log")?,
            Some(Err(_)) => anyhow::bail!("the recorder thread panicked"),
            None => {}
        }
        Ok(self.dropped)
    }
}

impl Drop for BackgroundRecorder {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
