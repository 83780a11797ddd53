//! The probe, `dfac wcet-probe` (run under callgrind by `dfac wcet`): every case once inside
//! [`dfac_probe`], whose entry zeroes callgrind's counters and whose exit dumps them, so dump
//! `i` holds exactly the instructions of case `i` (listed on stdout, one line each, in order).

use std::io::Write as _;
use std::path::Path;

use anyhow::{anyhow, Context};
use dfac_ipc::{AsBytes, SensorFrame};
use dfac_tasks::{Bus, DfacTask};

use super::cases::cases;

/// The function callgrind zeroes before and dumps after (`--zero-before`, `--dump-after`).
#[inline(never)]
pub fn dfac_probe(f: &mut dyn FnMut()) {
    f();
}

/// Reads frames written by [`write_frames`].
pub fn read_frames(path: &Path) -> anyhow::Result<Vec<SensorFrame>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let size = core::mem::size_of::<SensorFrame>();
    if bytes.len() % size != 0 {
        return Err(anyhow!(
            "{}: {} bytes is not a whole number of {size}-byte sensor frames",
            path.display(),
            bytes.len()
        ));
    }
    bytes
        .chunks_exact(size)
        .map(|c| SensorFrame::from_bytes(c).ok_or_else(|| anyhow!("bad sensor frame")))
        .collect()
}

/// Writes `frames` as their bytes, back to back.
pub fn write_frames(path: &Path, frames: &[SensorFrame]) -> anyhow::Result<()> {
    let mut bytes = Vec::with_capacity(core::mem::size_of_val(frames));
    for f in frames {
        bytes.extend_from_slice(f.as_bytes());
    }
    crate::results::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Runs every case inside [`dfac_probe`], each after its manifest line `i\ttask\tkind\tlabel`.
pub fn probe(sensors: &Path, search: usize) -> anyhow::Result<()> {
    let frames = read_frames(sensors)?;
    let cases = cases(&frames, search)?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let Some(first) = cases.first() else {
        return Err(anyhow!("no cases"));
    };
    let mut state = first.state.clone();
    let mut bus = Bus::default();
    for (i, c) in cases.iter().enumerate() {
        writeln!(out, "{i}\t{}\t{}\t{}", c.task, c.kind.word(), c.label)?;
        // The copies are made outside the probe: only the release is counted.
        state.clone_from(&c.state);
        bus = c.bus;
        let frame = c.frame;
        let mut release = || {
            let r = std::hint::black_box(&mut state).run(frame, std::hint::black_box(&mut bus));
            std::hint::black_box(r.is_ok());
        };
        dfac_probe(&mut release);
    }
    std::hint::black_box(bus);
    out.flush().context("writing the manifest")
}
