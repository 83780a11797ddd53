//! Plant -> controller -> plant round trip between two processes: iceoryx2 (the PIL lockstep
//! transport, `dfac_ipc::transport`) against a UNIX-domain-socket ping-pong of the same frames
//! (160-byte `SensorFrame` out, 96-byte `CommandFrame` back), side by side in one invocation.
//!
//! `cargo run --release --example roundtrip -- [FRAMES] [BLOCKS]` (default 20000 x 3). Each
//! block runs every variant once, in rotating order, each against a fresh echo process (this
//! executable with `--echo`); the echo answers every sensor frame with a command carrying its
//! frame number, so only the transport is timed. Variants: iceoryx2 spinning 50 us then
//! blocking on the event (the `dfac pil` default), iceoryx2 blocking at once, UDS blocking
//! reads, UDS spinning 50 us on non-blocking reads then blocking. Prints median, p99, p99.9 and
//! max per variant (pooled over blocks) and the per-block medians.
#![forbid(unsafe_code)]

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use dfac_ipc::transport::{ControllerSide, Link, PlantSide, Wait};
use dfac_ipc::{AsBytes, CommandFrame, SensorFrame};

const S: usize = core::mem::size_of::<SensorFrame>();
const C: usize = core::mem::size_of::<CommandFrame>();
const GIVE_UP: Duration = Duration::from_secs(10);
const VARIANTS: [&str; 4] = [
    "iceoryx2-spin50",
    "iceoryx2-block",
    "uds-block",
    "uds-spin50",
];

fn spin_of(variant: &str) -> Duration {
    Duration::from_micros(if variant.ends_with("spin50") { 50 } else { 0 })
}

fn wait(variant: &str) -> Wait {
    Wait {
        spin: spin_of(variant),
        deadline: Duration::from_millis(50),
    }
}

/// Read exactly `buf.len()` bytes, spinning on non-blocking reads for up to `spin` first.
fn read_frame(s: &mut UnixStream, buf: &mut [u8], spin: Duration) -> std::io::Result<()> {
    let mut got = 0;
    if !spin.is_zero() {
        s.set_nonblocking(true)?;
        let t0 = Instant::now();
        while got < buf.len() && t0.elapsed() < spin {
            match s.read(&mut buf[got..]) {
                Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => core::hint::spin_loop(),
                Err(e) => return Err(e),
            }
        }
        s.set_nonblocking(false)?;
    }
    s.read_exact(&mut buf[got..])
}

fn echo(variant: &str, id: &str) -> anyhow::Result<()> {
    if variant.starts_with("iceoryx2") {
        let side = ControllerSide::controller(id, Link::Lockstep)?;
        side.connect(GIVE_UP)?;
        loop {
            let s = match side.receive(&wait(variant), GIVE_UP) {
                Ok(s) => s,
                Err(_) => return Ok(()), // the timing side left
            };
            side.send(&CommandFrame {
                frame: s.frame,
                ..Default::default()
            })?;
        }
    }
    let mut sock = UnixStream::connect(id)?;
    let mut buf = [0u8; S];
    while read_frame(&mut sock, &mut buf, spin_of(variant)).is_ok() {
        let s = SensorFrame::from_bytes(&buf).expect("sensor-frame size");
        let c = CommandFrame {
            frame: s.frame,
            ..Default::default()
        };
        sock.write_all(c.as_bytes())?;
    }
    Ok(())
}

fn spawn_echo(variant: &str, id: &str) -> anyhow::Result<Child> {
    Ok(Command::new(std::env::current_exe()?)
        .args(["--echo", variant, id])
        .spawn()?)
}

/// One variant, `n` round trips after 1000 warm-up ones; ns per round trip.
fn time(variant: &str, n: usize, block: usize) -> anyhow::Result<Vec<u64>> {
    let mut out = Vec::with_capacity(n);
    let frame = |i: u64| SensorFrame {
        frame: i,
        time: i as f64 * 0.1,
        ..Default::default()
    };
    let id = format!("rt{}-{block}-{variant}", std::process::id());
    if variant.starts_with("iceoryx2") {
        let side = PlantSide::plant(&id, Link::Lockstep)?;
        let mut child = spawn_echo(variant, &id)?;
        side.connect(GIVE_UP)?;
        for i in 0..(n + 1000) as u64 {
            let t0 = Instant::now();
            side.send(&frame(i))?;
            let c = side.receive(&wait(variant), GIVE_UP)?;
            let dt = t0.elapsed().as_nanos() as u64;
            anyhow::ensure!(c.frame == i, "answer {} to frame {i}", c.frame);
            if i >= 1000 {
                out.push(dt);
            }
        }
        drop(side);
        child.wait()?;
    } else {
        let path = std::env::temp_dir().join(format!("{id}.sock"));
        let _ = std::fs::remove_file(&path);
        let listener = UnixListener::bind(&path)?;
        let mut child = spawn_echo(variant, path.to_str().expect("utf-8 temp path"))?;
        let (mut sock, _) = listener.accept()?;
        let mut buf = [0u8; C];
        for i in 0..(n + 1000) as u64 {
            let t0 = Instant::now();
            sock.write_all(frame(i).as_bytes())?;
            read_frame(&mut sock, &mut buf, spin_of(variant))?;
            let dt = t0.elapsed().as_nanos() as u64;
            let c = CommandFrame::from_bytes(&buf).expect("command-frame size");
            anyhow::ensure!(c.frame == i, "answer {} to frame {i}", c.frame);
            if i >= 1000 {
                out.push(dt);
            }
        }
        drop(sock);
        child.wait()?;
        let _ = std::fs::remove_file(&path);
    }
    Ok(out)
}

fn q(sorted: &[u64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1e3
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--echo") {
        return echo(&args[1], &args[2]);
    }
    let n: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(20_000);
    let blocks: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(3);
    let mut pooled: Vec<Vec<u64>> = vec![Vec::new(); VARIANTS.len()];
    let mut medians: Vec<Vec<f64>> = vec![Vec::new(); VARIANTS.len()];
    for b in 0..blocks {
        for k in 0..VARIANTS.len() {
            let v = (k + b) % VARIANTS.len(); // rotate the order per block
            let mut t = time(VARIANTS[v], n, b)?;
            t.sort_unstable();
            medians[v].push(q(&t, 0.5));
            pooled[v].extend(t);
        }
    }
    println!(
        "round trip plant -> controller -> plant, {n} x {blocks} blocks, frames {S} B out / {C} B back"
    );
    println!(
        "{:<16} {:>10} {:>10} {:>10} {:>10}   per-block medians us",
        "variant", "p50 us", "p99 us", "p99.9 us", "max us"
    );
    let mut p50 = Vec::new();
    for (v, name) in VARIANTS.iter().enumerate() {
        let t = &mut pooled[v];
        t.sort_unstable();
        p50.push(q(t, 0.5));
        let m: Vec<String> = medians[v].iter().map(|x| format!("{x:.2}")).collect();
        println!(
            "{name:<16} {:>10.2} {:>10.2} {:>10.2} {:>10.2}   {}",
            q(t, 0.5),
            q(t, 0.99),
            q(t, 0.999),
            *t.last().unwrap_or(&0) as f64 / 1e3,
            m.join(" ")
        );
    }
    println!(
        "median ratio uds-block / iceoryx2-spin50 = {:.2}, uds-block / iceoryx2-block = {:.2}, uds-spin50 / iceoryx2-spin50 = {:.2}",
        p50[2] / p50[0],
        p50[2] / p50[1],
        p50[3] / p50[0]
    );
    Ok(())
}
