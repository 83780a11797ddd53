//! Telemetry of a run: a CSV file for people and tools, the columns the report needs kept in
//! memory ([`dfac_report::Columns`]), and SHA-256 hashes of the frame streams for regression
//! (determinism).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use sha2::{Digest, Sha256};

use dfac_ipc::{AsBytes, CommandFrame, SensorFrame, TruthFrame};

/// CSV header; units in the names. Vectors are x, y, z; LORF for a and drag, body otherwise.
pub const CSV_HEADER: &str = "frame,time_s,\
a_x_m_s2,a_y_m_s2,a_z_m_s2,\
omega_dot_x_rad_s2,omega_dot_y_rad_s2,omega_dot_z_rad_s2,\
delta_omega_x_rad_s,delta_omega_y_rad_s,delta_omega_z_rad_s,\
q_x_rad,q_y_rad,q_z_rad,\
drag_x_n,drag_y_n,drag_z_n,density_kg_m3,altitude_m,\
ita_cmd_n,ita_actual_n,mta_actual_sum_n,\
grad_lin_x_m_s2,grad_lin_y_m_s2,grad_lin_z_m_s2,\
grad_ang_x_rad_s2,grad_ang_y_rad_s2,grad_ang_z_rad_s2,\
sensor_valid,stu_unit,mode,health,\
mtq_x_am2,mtq_y_am2,mtq_z_am2,field_x_t,field_y_t,field_z_t,r_x_m,r_y_m,r_z_m";

/// Columns kept for the report (the report's input, so they live in `dfac-report`).
pub use dfac_report::Columns;

/// Streaming hashes of the command stream and of the sensor + truth streams.
///
/// The command hash covers what the mode commands: in the MTA design the frame's first
/// [`dfac_ipc::COMMAND_MTA_BYTES`] bytes (the whole frame before the torquers were added, so
/// its blessed hash still compares), as flown the whole frame with the torquer dipoles.
#[derive(Clone, Debug, Default)]
pub struct Hashes {
    commands: Sha256,
    telemetry: Sha256,
    torquers: bool,
}

impl Hashes {
    /// Hashes for a run of `mode`.
    pub fn for_mode(mode: crate::scenario::Mode) -> Self {
        Self {
            torquers: mode == crate::scenario::Mode::AsFlown,
            ..Self::default()
        }
    }

    /// Add one command frame.
    pub fn command(&mut self, c: &CommandFrame) {
        let bytes = c.as_bytes();
        self.commands.update(if self.torquers {
            bytes
        } else {
            &bytes[..dfac_ipc::COMMAND_MTA_BYTES]
        });
    }

    /// Add one sensor and truth frame pair.
    pub fn telemetry(&mut self, s: &SensorFrame, t: &TruthFrame) {
        self.telemetry.update(s.as_bytes());
        self.telemetry.update(t.as_bytes());
    }

    /// (command hash, telemetry hash) as hex.
    pub fn finish(self) -> (String, String) {
        let hex = |d: Sha256| {
            d.finalize()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect::<String>()
        };
        (hex(self.commands), hex(self.telemetry))
    }
}

/// CSV writer, one row every `every` frames.
pub struct CsvWriter {
    out: BufWriter<File>,
    every: u64,
}

impl CsvWriter {
    /// Create `path` and write the header.
    pub fn create(path: &Path, every: u64) -> std::io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 20, crate::results::create_file(path)?);
        writeln!(out, "{CSV_HEADER}")?;
        Ok(Self {
            out,
            every: every.max(1),
        })
    }

    /// Write frame i if it is on the decimation grid.
    pub fn row(
        &mut self,
        s: &SensorFrame,
        c: &CommandFrame,
        t: &TruthFrame,
    ) -> std::io::Result<()> {
        if !t.frame.is_multiple_of(self.every) {
            return Ok(());
        }
        // Shortest round-trip digits (`{:e}` without a precision): every value reads back to
        // the same f64 bits, so the CSV is as exact as the frames it came from.
        let o = &mut self.out;
        write!(o, "{},{}", t.frame, t.time)?;
        let mta: f64 = t.mta_actual.iter().sum();
        for v in t
            .accel_lorf
            .iter()
            .chain(&t.omega_dot)
            .chain(&t.delta_omega)
            .chain(&t.euler)
            .chain(&t.drag_lorf)
            .chain([&t.density, &t.altitude, &c.ita_thrust, &t.ita_actual, &mta])
            .chain(&s.grad_linear)
            .chain(&s.grad_angular)
        {
            write!(o, ",{v:e}")?;
        }
        write!(o, ",{},{},{},{}", s.valid, s.stu_unit, c.mode, c.health)?;
        // As flown: the torquers' dipole and the field (zero in the MTA design), and the
        // J2000 position (where in the orbit).
        for v in t.mtq_actual.iter().chain(&t.field_body).chain(&t.position) {
            write!(o, ",{v:e}")?;
        }
        writeln!(o)
    }

    /// Flush to disk.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_read_back_to_the_same_bits() {
        let mut t = TruthFrame {
            frame: 3,
            time: 3.0 * 0.1,
            density: 1.234_567_890_123_456_7e-10,
            altitude: 250_123.456_789_012_3,
            ita_actual: 0.017_123_456_789_012_34,
            ..TruthFrame::default()
        };
        t.accel_lorf = [1.0 / 3.0 * 1e-8, -2.0f64.sqrt() * 1e-9, f64::MIN_POSITIVE];
        t.euler = [1e-300, -0.0, 123.456_789_012_345_67];
        let s = SensorFrame {
            grad_linear: [core::f64::consts::PI * 1e-7, 5e-324, -1.0],
            ..SensorFrame::default()
        };
        let c = CommandFrame {
            ita_thrust: 0.019_992,
            ..CommandFrame::default()
        };
        let path = std::env::temp_dir().join(format!("dfac-csv-{}.csv", std::process::id()));
        let mut w = CsvWriter::create(&path, 1).unwrap();
        w.row(&s, &c, &t).unwrap();
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
        let header: Vec<&str> = CSV_HEADER.split(',').collect();
        assert_eq!(row.len(), header.len());
        let col = |name: &str| -> f64 {
            let k = header.iter().position(|h| *h == name).unwrap();
            row[k].parse().unwrap()
        };
        let mta: f64 = t.mta_actual.iter().sum();
        for (name, v) in [
            ("time_s", t.time),
            ("a_x_m_s2", t.accel_lorf[0]),
            ("a_y_m_s2", t.accel_lorf[1]),
            ("a_z_m_s2", t.accel_lorf[2]),
            ("q_x_rad", t.euler[0]),
            ("q_y_rad", t.euler[1]),
            ("q_z_rad", t.euler[2]),
            ("density_kg_m3", t.density),
            ("altitude_m", t.altitude),
            ("ita_cmd_n", c.ita_thrust),
            ("ita_actual_n", t.ita_actual),
            ("mta_actual_sum_n", mta),
            ("grad_lin_x_m_s2", s.grad_linear[0]),
            ("grad_lin_y_m_s2", s.grad_linear[1]),
            ("grad_lin_z_m_s2", s.grad_linear[2]),
        ] {
            assert_eq!(col(name).to_bits(), v.to_bits(), "{name}: {v:e}");
        }
    }
}
