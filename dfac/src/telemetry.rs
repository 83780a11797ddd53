//! Telemetry of a run: a CSV or Parquet file for people and tools, the columns the report needs kept in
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
mtq_x_am2,mtq_y_am2,mtq_z_am2,field_x_t,field_y_t,field_z_t,r_x_m,r_y_m,r_z_m,\
latitude_rad,longitude_rad,wind_north_m_s,wind_east_m_s,\
v_rel_x_m_s,v_rel_y_m_s,v_rel_z_m_s,\
aero_force_x_n,aero_force_y_n,aero_force_z_n,\
aero_torque_x_nm,aero_torque_y_nm,aero_torque_z_nm,temperature_k";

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
    pub fn for_mode(mode: crate::scenario::Spacecraft) -> Self {
        Self {
            torquers: mode == crate::scenario::Spacecraft::AsFlown,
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

/// Number of telemetry columns ([`CSV_HEADER`]).
pub const COLUMNS: usize = 55;

/// One telemetry value: how it is stored (CSV text, Parquet type).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    /// An integer (frame number, flag sets, mode): INT64.
    Int(i64),
    /// The time, written as plain decimal in the CSV: DOUBLE.
    Time(f64),
    /// Any other value: DOUBLE.
    Real(f64),
}

/// The telemetry row of one frame, in [`CSV_HEADER`]'s order: the one definition both the CSV
/// and the Parquet writer use.
pub fn record(s: &SensorFrame, c: &CommandFrame, t: &TruthFrame) -> [Cell; COLUMNS] {
    let mta: f64 = t.mta_actual.iter().sum();
    let mut row = [Cell::Int(0); COLUMNS];
    let mut k = 0;
    let mut put = |v: Cell| {
        row[k] = v;
        k += 1;
    };
    put(Cell::Int(t.frame as i64));
    put(Cell::Time(t.time));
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
        put(Cell::Real(*v));
    }
    for v in [s.valid, s.stu_unit, c.mode, c.health] {
        put(Cell::Int(i64::from(v)));
    }
    // As flown: the torquers' dipole and the field (zero in the MTA design), and the J2000
    // position (where in the orbit).
    for v in t.mtq_actual.iter().chain(&t.field_body).chain(&t.position) {
        put(Cell::Real(*v));
    }
    // The air at t_i (instantaneous, body axes), so an outside check can recompute the
    // aerodynamic loads: where, the wind, the relative velocity, the loads, the temperature.
    for v in [t.latitude, t.longitude]
        .iter()
        .chain(&t.wind_ne)
        .chain(&t.v_rel_body)
        .chain(&t.aero_force)
        .chain(&t.aero_torque)
        .chain([&t.temperature])
    {
        put(Cell::Real(*v));
    }
    row
}

/// The telemetry file format (`--telemetry-format`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum TelemetryFormat {
    /// `telemetry.csv`: text, shortest round-trip digits.
    #[default]
    Csv,
    /// `telemetry.parquet`: the same columns as typed Parquet columns (INT64, DOUBLE), row
    /// groups of 65,536 rows, plain and dictionary encodings, uncompressed (the build has no
    /// codec): pandas, polars, pyarrow and MATLAB read it.
    Parquet,
}

impl TelemetryFormat {
    /// The file name in the results folder.
    pub fn file_name(self) -> &'static str {
        match self {
            TelemetryFormat::Csv => "telemetry.csv",
            TelemetryFormat::Parquet => "telemetry.parquet",
        }
    }

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TelemetryFormat::Csv => "csv",
            TelemetryFormat::Parquet => "parquet",
        }
    }
}

/// A telemetry writer of either format, one row every `every` frames.
pub struct TelemetryWriter {
    every: u64,
    sink: Sink,
}

enum Sink {
    Csv(CsvWriter),
    /// Boxed: the Parquet file writer's state is large beside the CSV's buffer.
    Parquet(Box<ParquetWriter>),
}

impl TelemetryWriter {
    /// Create the format's file in `dir`, for one row every `every` frames.
    pub fn create(dir: &Path, every: u64, format: TelemetryFormat) -> anyhow::Result<Self> {
        use anyhow::Context;
        let path = dir.join(format.file_name());
        let sink = match format {
            TelemetryFormat::Csv => CsvWriter::create(&path).map(Sink::Csv),
            TelemetryFormat::Parquet => {
                ParquetWriter::create(&path).map(|w| Sink::Parquet(Box::new(w)))
            }
        };
        Ok(Self {
            every: every.max(1),
            sink: sink.with_context(|| format!("creating {}", path.display()))?,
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
        match &mut self.sink {
            Sink::Csv(w) => w.row(s, c, t),
            Sink::Parquet(w) => w.row(s, c, t),
        }
    }

    /// Flush and close.
    pub fn finish(self) -> std::io::Result<()> {
        match self.sink {
            Sink::Csv(w) => w.finish(),
            Sink::Parquet(w) => (*w).finish(),
        }
    }
}

/// Rows per Parquet row group (~2.7 MB of values: bounded memory, whatever the run length).
const ROW_GROUP: usize = 65_536;

/// Parquet writer of the telemetry columns.
pub struct ParquetWriter {
    writer: parquet::file::writer::SerializedFileWriter<File>,
    ints: Vec<Vec<i64>>,
    reals: Vec<Vec<f64>>,
    rows: usize,
}

fn parquet_io(e: parquet::errors::ParquetError) -> std::io::Error {
    std::io::Error::other(e)
}

impl ParquetWriter {
    /// Create `path` with the schema of [`CSV_HEADER`] (INT64 for the integer columns, DOUBLE
    /// for the others, all required).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        use parquet::basic::{Repetition, Type as Physical};
        use parquet::file::properties::WriterProperties;
        use parquet::schema::types::Type;
        use std::sync::Arc;
        let kinds = record(
            &SensorFrame::default(),
            &CommandFrame::default(),
            &TruthFrame::default(),
        );
        let mut fields = Vec::with_capacity(COLUMNS);
        for (name, kind) in CSV_HEADER.split(',').zip(kinds) {
            let physical = match kind {
                Cell::Int(_) => Physical::INT64,
                Cell::Time(_) | Cell::Real(_) => Physical::DOUBLE,
            };
            fields.push(Arc::new(
                Type::primitive_type_builder(name, physical)
                    .with_repetition(Repetition::REQUIRED)
                    .build()
                    .map_err(parquet_io)?,
            ));
        }
        let schema = Arc::new(
            Type::group_type_builder("telemetry")
                .with_fields(fields)
                .build()
                .map_err(parquet_io)?,
        );
        let props = Arc::new(WriterProperties::builder().build());
        let file = crate::results::create_file(path)?;
        let writer = parquet::file::writer::SerializedFileWriter::new(file, schema, props)
            .map_err(parquet_io)?;
        let (n_int, n_real) = kinds.iter().fold((0, 0), |(i, r), k| match k {
            Cell::Int(_) => (i + 1, r),
            _ => (i, r + 1),
        });
        Ok(Self {
            writer,
            ints: (0..n_int).map(|_| Vec::with_capacity(ROW_GROUP)).collect(),
            reals: (0..n_real).map(|_| Vec::with_capacity(ROW_GROUP)).collect(),
            rows: 0,
        })
    }

    /// Add one frame's row.
    pub fn row(
        &mut self,
        s: &SensorFrame,
        c: &CommandFrame,
        t: &TruthFrame,
    ) -> std::io::Result<()> {
        let (mut i, mut r) = (0, 0);
        for v in record(s, c, t) {
            match v {
                Cell::Int(x) => {
                    self.ints[i].push(x);
                    i += 1;
                }
                Cell::Time(x) | Cell::Real(x) => {
                    self.reals[r].push(x);
                    r += 1;
                }
            }
        }
        self.rows += 1;
        if self.rows == ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    /// Write the buffered rows as one row group, columns in the schema's order.
    fn flush_group(&mut self) -> std::io::Result<()> {
        use parquet::data_type::{DoubleType, Int64Type};
        if self.rows == 0 {
            return Ok(());
        }
        let kinds = record(
            &SensorFrame::default(),
            &CommandFrame::default(),
            &TruthFrame::default(),
        );
        let mut group = self.writer.next_row_group().map_err(parquet_io)?;
        let (mut i, mut r) = (0, 0);
        for kind in kinds {
            let mut col = group
                .next_column()
                .map_err(parquet_io)?
                .ok_or_else(|| std::io::Error::other("parquet: fewer columns than the schema"))?;
            match kind {
                Cell::Int(_) => {
                    col.typed::<Int64Type>()
                        .write_batch(&self.ints[i], None, None)
                        .map_err(parquet_io)?;
                    self.ints[i].clear();
                    i += 1;
                }
                Cell::Time(_) | Cell::Real(_) => {
                    col.typed::<DoubleType>()
                        .write_batch(&self.reals[r], None, None)
                        .map_err(parquet_io)?;
                    self.reals[r].clear();
                    r += 1;
                }
            }
            col.close().map_err(parquet_io)?;
        }
        group.close().map_err(parquet_io)?;
        self.rows = 0;
        Ok(())
    }

    /// Write the last row group and the footer.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.flush_group()?;
        self.writer.close().map_err(parquet_io)?;
        Ok(())
    }
}

/// CSV writer of the telemetry columns.
pub struct CsvWriter {
    out: BufWriter<File>,
}

impl CsvWriter {
    /// Create `path` and write the header.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 20, crate::results::create_file(path)?);
        writeln!(out, "{CSV_HEADER}")?;
        Ok(Self { out })
    }

    /// Add one frame's row.
    pub fn row(
        &mut self,
        s: &SensorFrame,
        c: &CommandFrame,
        t: &TruthFrame,
    ) -> std::io::Result<()> {
        // Shortest round-trip digits (`{:e}` without a precision): every value reads back to
        // the same f64 bits, so the CSV is as exact as the frames it came from.
        let o = &mut self.out;
        for (k, v) in record(s, c, t).iter().enumerate() {
            let sep = if k == 0 { "" } else { "," };
            match v {
                Cell::Int(i) => write!(o, "{sep}{i}")?,
                Cell::Time(x) => write!(o, "{sep}{x}")?,
                Cell::Real(x) => write!(o, "{sep}{x:e}")?,
            }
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
        let mut w = CsvWriter::create(&path).unwrap();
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

    #[test]
    fn parquet_holds_the_csv_columns_to_the_bit_across_row_groups() {
        use parquet::column::reader::ColumnReader;
        use parquet::file::reader::{FileReader, SerializedFileReader};
        let path =
            std::env::temp_dir().join(format!("dfac-parquet-{}.parquet", std::process::id()));
        let mut w = ParquetWriter::create(&path).unwrap();
        // More rows than a row group, with values whose decimal form would round.
        let n = ROW_GROUP as u64 + 1234;
        let frame = |i: u64| {
            let t = TruthFrame {
                frame: i,
                time: i as f64 * 0.1,
                accel_lorf: [(i as f64).sqrt() * 1e-9, -1.0 / (i as f64 + 3.0), 0.0],
                ..TruthFrame::default()
            };
            let s = SensorFrame {
                valid: (i % 16) as u32,
                ..SensorFrame::default()
            };
            (s, CommandFrame::default(), t)
        };
        for i in 0..n {
            let (s, c, t) = frame(i);
            w.row(&s, &c, &t).unwrap();
        }
        w.finish().unwrap();
        let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let md = reader.metadata();
        assert_eq!(md.file_metadata().num_rows(), n as i64);
        assert_eq!(md.num_row_groups(), 2);
        let names: Vec<&str> = CSV_HEADER.split(',').collect();
        let schema = md.file_metadata().schema_descr();
        assert_eq!(schema.num_columns(), COLUMNS);
        for (k, name) in names.iter().enumerate() {
            assert_eq!(schema.column(k).name(), *name);
        }
        let col = |name: &str| names.iter().position(|h| *h == name).unwrap();
        let (mut a_y, mut valid) = (Vec::new(), Vec::new());
        for g in 0..md.num_row_groups() {
            let rg = reader.get_row_group(g).unwrap();
            match rg.get_column_reader(col("a_y_m_s2")).unwrap() {
                ColumnReader::DoubleColumnReader(mut r) => {
                    let mut buf = Vec::new();
                    r.read_records(usize::MAX, None, None, &mut buf).unwrap();
                    a_y.extend(buf);
                }
                _ => panic!("a_y_m_s2 is not DOUBLE"),
            }
            match rg.get_column_reader(col("sensor_valid")).unwrap() {
                ColumnReader::Int64ColumnReader(mut r) => {
                    let mut buf = Vec::new();
                    r.read_records(usize::MAX, None, None, &mut buf).unwrap();
                    valid.extend(buf);
                }
                _ => panic!("sensor_valid is not INT64"),
            }
        }
        std::fs::remove_file(&path).ok();
        assert_eq!(a_y.len() as u64, n);
        for i in 0..n {
            let (_, _, t) = frame(i);
            assert_eq!(
                a_y[i as usize].to_bits(),
                t.accel_lorf[1].to_bits(),
                "row {i}"
            );
            assert_eq!(valid[i as usize], (i % 16) as i64);
        }
    }
}
