use super::common::temp_dir;
use dfac::replay::{read, replay, Recorder, RECORD};
use dfac::scenario::Scenario;
use std::process::Command;

#[test]
fn pil_log_replays_bit_identically_and_defects_name_their_offset() {
    let dir = temp_dir("replay");
    let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
        .args(["pil", "--duration", "120", "--quiet", "--out"])
        .arg(dir.join("r"))
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    ); // short: transient only
    let log = dir.join("r").join("sensors.log");
    let r = replay(&log).unwrap();
    assert_eq!(r.frames, 1200);
    assert!(r.first_difference.is_none() && r.defect.is_none(), "{r:?}");

    let bytes = std::fs::read(&log).unwrap();
    // 1200 records and the end record.
    let header = bytes.len() - 1201 * RECORD;
    // One flipped bit in record 600: the 600 records before it still replay.
    let mut bad = bytes.clone();
    bad[header + 600 * RECORD + 17] ^= 0x10;
    std::fs::write(dir.join("bad.log"), &bad).unwrap();
    let r = replay(&dir.join("bad.log")).unwrap();
    assert_eq!(r.frames, 600);
    let (off, what) = r.defect.unwrap();
    assert_eq!(off, header + 600 * RECORD);
    assert!(
        what.contains("record 600") && what.contains("checksum"),
        "{what}"
    );
    // Truncated in the middle of the end record, exactly at a record boundary (no end
    // record), and header-only: each a defect at its offset, the records before compared.
    for (cut, frames) in [
        (bytes.len() - 100, 1200),
        (header + 1200 * RECORD, 1200),
        (header + 700 * RECORD, 700),
        (header, 0),
    ] {
        std::fs::write(dir.join("trunc.log"), &bytes[..cut]).unwrap();
        let r = replay(&dir.join("trunc.log")).unwrap();
        assert_eq!(r.frames, frames, "cut at {cut}");
        let (off, what) = r.defect.unwrap();
        assert_eq!(off, header + frames * RECORD, "cut at {cut}");
        assert!(what.contains("truncated"), "{what}");
        let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
            .arg("replay")
            .arg(dir.join("trunc.log"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "cut at {cut}");
    }
    // Bytes after the end record.
    let mut long = bytes.clone();
    long.extend_from_slice(&bytes[header..header + RECORD]);
    std::fs::write(dir.join("long.log"), &long).unwrap();
    let (off, what) = replay(&dir.join("long.log")).unwrap().defect.unwrap();
    assert_eq!(off, bytes.len());
    assert!(what.contains("after the end record"), "{what}");
    // Every single-bit flip in the header is refused (the checksum covers all of it).
    for byte in (8..header).step_by(7) {
        let mut b = bytes.clone();
        b[byte] ^= 1 << (byte % 8);
        std::fs::write(dir.join("hdr.log"), &b).unwrap();
        assert!(read(&dir.join("hdr.log")).is_err(), "flip at byte {byte}");
    }
    // A damaged magic is refused outright, naming the offset; an endless device or a FIFO
    // (which would block) is refused before anything is read.
    std::fs::write(dir.join("magic.log"), b"NOTALOG!").unwrap();
    let e = read(&dir.join("magic.log")).err().unwrap().to_string();
    assert!(e.contains("byte offset 0") && e.contains("magic"), "{e}");
    let e = format!(
        "{:#}",
        read(std::path::Path::new("/dev/zero")).err().unwrap()
    );
    assert!(e.contains("a device, not a regular file"), "{e}");
    let fifo = dir.join("fifo.log");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let e = format!("{:#}", read(&fifo).err().unwrap());
    assert!(e.contains("a FIFO, not a regular file"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_different_command_is_reported_at_its_frame() {
    // A log whose command 37 differs from what this DFAC computes, as a log recorded with
    // another flight build would.
    let dir = temp_dir("replay-diff");
    let scn = Scenario::default_scenario();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 1).unwrap();
    let path = dir.join("diff.log");
    let mut rec = Recorder::create(&path, &scn.to_toml()).unwrap();
    let (mut s, _) = plant.initial();
    dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        for i in 0..50u64 {
            let mut c = d.step(&s);
            let next = plant.step(&c).0;
            if i == 37 {
                c.mta_thrust[3] += 1e-12;
            }
            rec.record(&s, &c).unwrap();
            s = next;
        }
    })
    .unwrap();
    rec.finish().unwrap();
    let r = replay(&path).unwrap();
    assert_eq!(r.frames, 50);
    let (frame, what) = r.first_difference.unwrap();
    assert_eq!(frame, 37);
    assert!(what.contains("mta_thrust[3]"), "{what}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_log_of_other_frames_is_refused_by_its_fingerprint() {
    // Until the fingerprint covered the frame layout it hashed the text of frames.rs; the v3
    // logs of that time carry this value. They were read while the layout was theirs; the
    // torquer and magnetometer fields (issue 11) made the frames longer, so they are refused
    // like any other frames, with the fingerprint named.
    const TEXT_FINGERPRINT: &str = "b349bb7d967cb657";
    assert_ne!(dfac_ipc::FRAMES_FINGERPRINT, TEXT_FINGERPRINT);
    assert!(!dfac_ipc::same_frames(TEXT_FINGERPRINT.as_bytes()));
    let dir = temp_dir("replay-legacy");
    let scn = Scenario::default_scenario();
    let mut plant = dfac_sim::Plant::new(&scn.plant, 1).unwrap();
    let path = dir.join("new.log");
    let mut rec = Recorder::create(&path, &scn.to_toml()).unwrap();
    let (mut s, _) = plant.initial();
    dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        for _ in 0..20 {
            let c = d.step(&s);
            rec.record(&s, &c).unwrap();
            s = plant.step(&c).0;
        }
    })
    .unwrap();
    rec.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // The header as the older build wrote it: its fingerprint, checksum recomputed.
    let with_fingerprint = |fp: &str| {
        let mut b = bytes.clone();
        let fp_len = u32::from_le_bytes(b[20..24].try_into().unwrap()) as usize;
        assert_eq!(fp_len, fp.len());
        b[24..24 + fp_len].copy_from_slice(fp.as_bytes());
        let sc_at = 24 + fp_len;
        let sc_len = u32::from_le_bytes(b[sc_at..sc_at + 4].try_into().unwrap()) as usize;
        let sum_at = sc_at + 4 + sc_len;
        let h = dfac_ipc::fnv1a64(&[&b[..sum_at]]);
        b[sum_at..sum_at + 8].copy_from_slice(&h.to_le_bytes());
        assert_eq!(b.len() - sum_at - 8, 21 * RECORD);
        b
    };
    assert_eq!(with_fingerprint(dfac_ipc::FRAMES_FINGERPRINT), bytes);
    let r = replay(&path).unwrap();
    assert_eq!(r.frames, 20);
    assert!(r.first_difference.is_none() && r.defect.is_none(), "{r:?}");
    std::fs::write(dir.join("old.log"), with_fingerprint(TEXT_FINGERPRINT)).unwrap();
    let e = read(&dir.join("old.log")).err().unwrap().to_string();
    assert!(e.contains("fingerprint"), "{e}");
    std::fs::write(dir.join("other.log"), with_fingerprint("0000000000000000")).unwrap();
    let e = read(&dir.join("other.log")).err().unwrap().to_string();
    assert!(e.contains("fingerprint"), "{e}");
    std::fs::remove_dir_all(dir).ok();
}
