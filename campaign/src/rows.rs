//! One row per run: what a run's summary gives the campaign, its file in `rows/` (the record
//! that the index is done), and the table of all rows as CSV and Parquet.

use std::path::Path;
use std::sync::Arc;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use dfac::report::table1::{Band, Variable};
use dfac::report::Summary;

const AXES: [&str; 3] = ["x", "y", "z"];

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Complete, every TABLE 1 cell met.
    Pass,
    /// Complete, a TABLE 1 cell missed.
    Fail,
    /// The run failed with an error.
    Error,
    /// The worker panicked.
    Panic,
    /// The orbit decayed below the re-entry floor: the run ended there, without a verdict.
    Reentry,
}

impl Status {
    /// Its name in the tables.
    pub fn name(self) -> &'static str {
        match self {
            Status::Pass => "pass",
            Status::Fail => "fail",
            Status::Error => "error",
            Status::Panic => "panic",
            Status::Reentry => "reentry",
        }
    }
}

/// One TABLE 1 cell of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellRow {
    /// `a_x_F1`, `q_z_F0`, `omega_dot_y_F0rms`, ...
    pub name: String,
    /// Margin, dB (positive = met).
    pub margin_db: f64,
    /// Met.
    pub pass: bool,
}

/// What a complete run gives the campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Every TABLE 1 cell met.
    pub table1_pass: bool,
    /// Failing cells.
    pub table1_failures: usize,
    /// The smallest margin over every cell, dB.
    pub worst_margin_db: f64,
    /// Every cell, in TABLE 1 order.
    pub cells: Vec<CellRow>,
    /// Along-track drag mean, min, max after the transient, mN.
    pub drag_mn: [f64; 3],
    /// Largest along-track drag of the run (what the ITA must produce), mN.
    pub peak_drag_mn: f64,
    /// Share of the frames whose ITA demand was outside the ITA's range, either end (the
    /// DFAC's saturation counter: above the maximum at low altitude and high activity, below
    /// the minimum high up at low activity).
    pub ita_saturation_share: f64,
}

/// The name of a cell (`rms`: its F0 RMS cell).
fn cell_name(v: Variable, axis: usize, band: Band, rms: bool) -> String {
    format!(
        "{}_{}_{:?}{}",
        v.name(),
        AXES[axis],
        band,
        if rms { "rms" } else { "" }
    )
}

/// Every cell TABLE 1 can have, in order: the columns of the tables.
pub fn all_cells() -> Vec<String> {
    let mut out = Vec::new();
    for v in Variable::ALL {
        for axis in 0..3 {
            for band in [Band::F0, Band::F1, Band::F2] {
                if v.bound(band).is_some() {
                    out.push(cell_name(v, axis, band, false));
                }
                if band == Band::F0 {
                    out.push(cell_name(v, axis, band, true));
                }
            }
        }
    }
    out
}

impl Metrics {
    /// From a run's summary.
    pub fn of(s: &Summary) -> Self {
        let mut cells = Vec::new();
        for c in &s.table1 {
            cells.push(CellRow {
                name: cell_name(c.variable, c.axis, c.band, false),
                margin_db: c.margin_db,
                pass: c.pass,
            });
            if let Some((r, b, pass)) = c.rms {
                cells.push(CellRow {
                    name: cell_name(c.variable, c.axis, c.band, true),
                    margin_db: 20.0 * (b / r).log10(),
                    pass,
                });
            }
        }
        let worst = cells
            .iter()
            .map(|c| c.margin_db)
            .fold(f64::INFINITY, f64::min);
        Self {
            table1_pass: s.table1_pass,
            table1_failures: s.table1_failures,
            worst_margin_db: worst,
            cells,
            drag_mn: [s.drag.mean_mn, s.drag.min_mn, s.drag.max_mn],
            peak_drag_mn: s.envelope.run_peak_drag_n * 1e3,
            ita_saturation_share: s.dfac_counters.map_or(s.envelope.above_share(), |c| {
                f64::from(c.ita_saturated) / s.frames.max(1) as f64
            }),
        }
    }

    /// A cell's margin by name.
    pub fn margin(&self, name: &str) -> Option<f64> {
        self.cells
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.margin_db)
    }
}

/// One run's record: written to `rows/<index>.json` when the run is finished, so that a
/// resumed campaign never runs it again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Run index.
    pub index: u64,
    /// Grid cell.
    pub cell: usize,
    /// Its `run.seed`.
    pub seed: u64,
    /// The grid and dispersed values.
    pub params: Vec<(String, f64)>,
    /// How it ended.
    pub status: Status,
    /// The exit code `dfac campaign rerun` gives it (0, 1 TABLE 1 missed, 2/3 an error, 101 a panic).
    pub exit_code: u8,
    /// The error or panic message.
    pub message: Option<String>,
    /// SHA-256 of the command stream.
    pub command_hash: Option<String>,
    /// Metrics of a complete run.
    pub metrics: Option<Metrics>,
    /// Wall time of the run's simulation loop (`summary.json` `wall_time_s`), s; none for a
    /// run that ended without a summary. With `wall_time_s` the only fields that are not a
    /// function of the campaign file and the index. Absent from the digest's JSON (so rows
    /// written before this field have the digests they had).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_wall_time_s: Option<f64>,
    /// Wall time of the run (simulation and analysis), s: the only field that is not a
    /// function of the campaign file and the index.
    pub wall_time_s: f64,
    /// SHA-256 over the campaign's fingerprint, the index and every other field of the row
    /// but the wall time ([`row_digest`]): ties the row to its campaign file and index, so
    /// that `merge` and a resume refuse a row edited, copied to another index or from another
    /// campaign. Like the row it is a function of the campaign file and the index.
    #[serde(default)]
    pub digest: Option<String>,
}

/// The digest of `row` in the campaign of fingerprint `fingerprint`: SHA-256 of the
/// fingerprint, a zero byte, the index (8 bytes, little-endian) and the row's JSON without its
/// digest and wall times. It detects edits and copies made without recomputing it (a slip, a script, a
/// careless merge); whoever can write the folder and run this code can forge it, as they can
/// rerun the campaign.
pub fn row_digest(fingerprint: &str, row: &Row) -> String {
    use sha2::{Digest, Sha256};
    let bare = Row {
        digest: None,
        wall_time_s: 0.0,
        loop_wall_time_s: None,
        ..row.clone()
    };
    let mut h = Sha256::new();
    h.update(fingerprint.as_bytes());
    h.update([0]);
    h.update(row.index.to_le_bytes());
    h.update(serde_json::to_vec(&bare).expect("a row serialises"));
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

impl Row {
    /// The run's worst margin, for ranking (a run without metrics ranks worst).
    pub fn worst(&self) -> f64 {
        self.metrics
            .as_ref()
            .map_or(f64::NEG_INFINITY, |m| m.worst_margin_db)
    }

    /// Not a pass (TABLE 1 missed, error, panic).
    pub fn failing(&self) -> bool {
        self.status != Status::Pass
    }
}

/// The file that records run `index` as done.
pub fn row_path(dir: &Path, index: u64) -> std::path::PathBuf {
    dir.join("rows").join(format!("{index:07}.json"))
}

/// Write a row of the campaign of fingerprint `fingerprint` atomically (a temporary file
/// renamed into place), with its digest.
pub fn write_row(dir: &Path, fingerprint: &str, row: &Row) -> anyhow::Result<()> {
    let path = row_path(dir, row.index);
    let tmp = path.with_extension("json.tmp");
    let row = Row {
        digest: Some(row_digest(fingerprint, row)),
        ..row.clone()
    };
    let text = serde_json::to_string(&row)? + "\n";
    dfac::results::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming {}", tmp.display()))?;
    Ok(())
}

/// Every row recorded in `dir/rows` of the campaign of fingerprint `fingerprint` and
/// `total` runs, by index. Each is checked: a regular file (not a link), named by its index,
/// below the total, its digest that of this campaign, its status agreeing with its metrics.
/// A row that fails is refused naming the file and why (bad input, exit 2).
pub fn read_rows(
    dir: &Path,
    fingerprint: &str,
    total: u64,
) -> anyhow::Result<std::collections::BTreeMap<u64, Row>> {
    let mut out = std::collections::BTreeMap::new();
    let rows = dir.join("rows");
    match std::fs::symlink_metadata(&rows) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(refused(&rows, "is not a folder (a link is never followed)"));
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(anyhow::Error::new(e).context(format!("reading {}", rows.display()))),
    }
    let entries =
        std::fs::read_dir(&rows).with_context(|| format!("reading {}", rows.display()))?;
    for e in entries {
        let p = e
            .with_context(|| format!("reading {}", rows.display()))?
            .path();
        if p.extension().and_then(|x| x.to_str()) != Some("json") {
            continue; // a temporary file left by a stop: its run is not done
        }
        let text = dfac::results::read_to_string(&p).map_err(|e| refused(&p, &e.to_string()))?;
        let row: Row =
            serde_json::from_str(&text).map_err(|e| refused(&p, &format!("not a row: {e}")))?;
        check_row(&p, &row, fingerprint, total)?;
        out.insert(row.index, row);
    }
    Ok(out)
}

/// A row file refused as bad input, naming it and why.
fn refused(p: &Path, why: &str) -> anyhow::Error {
    anyhow::Error::new(dfac::exit::BadInput(format!(
        "refusing {}: {why}",
        p.display()
    )))
}

fn check_row(p: &Path, row: &Row, fingerprint: &str, total: u64) -> anyhow::Result<()> {
    let named = p
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse::<u64>().ok());
    if named != Some(row.index) {
        return Err(refused(
            p,
            &format!("holds run {}'s row, not its own index's", row.index),
        ));
    }
    if row.index >= total {
        return Err(refused(
            p,
            &format!("run {} is beyond the campaign's {total} runs", row.index),
        ));
    }
    match &row.digest {
        None => {
            return Err(refused(
                p,
                "has no digest (written by an older dfac, or edited)",
            ))
        }
        Some(d) if *d != row_digest(fingerprint, row) => {
            return Err(refused(
                p,
                "its digest is not that of this campaign and index (edited, copied from another \
                 index, or of another campaign)",
            ))
        }
        Some(_) => {}
    }
    let consistent = match (&row.status, &row.metrics) {
        (Status::Pass, Some(m)) => m.table1_pass,
        (Status::Fail, Some(m)) => !m.table1_pass,
        (Status::Pass | Status::Fail, None) => false,
        (_, m) => m.is_none(),
    };
    if !consistent {
        return Err(refused(
            p,
            &format!("status {} disagrees with its metrics", row.status.name()),
        ));
    }
    Ok(())
}

/// A column of the results table.
enum Data {
    I64(Vec<i64>),
    F64(Vec<Option<f64>>),
    Bool(Vec<Option<bool>>),
    Str(Vec<Option<String>>),
}

struct Column {
    name: String,
    data: Data,
}

/// The results table: one row per run, fixed columns (run, parameters, every TABLE 1 cell,
/// drag, ITA saturation, hash, wall time, status).
pub struct Table {
    columns: Vec<Column>,
    rows: usize,
}

impl Table {
    /// The table of `rows` (in index order), with the parameter columns `params`.
    pub fn new(rows: &[&Row], params: &[String]) -> Self {
        let n = rows.len();
        let mut columns = Vec::new();
        let mut push = |name: &str, data: Data| {
            columns.push(Column {
                name: name.to_string(),
                data,
            })
        };
        let m = |f: &dyn Fn(&Metrics) -> f64| -> Data {
            Data::F64(rows.iter().map(|r| r.metrics.as_ref().map(f)).collect())
        };
        push(
            "index",
            Data::I64(rows.iter().map(|r| r.index as i64).collect()),
        );
        push(
            "cell",
            Data::I64(rows.iter().map(|r| r.cell as i64).collect()),
        );
        for p in params {
            let col = rows
                .iter()
                .map(|r| r.params.iter().find(|(k, _)| k == p).map(|(_, v)| *v))
                .collect();
            push(p, Data::F64(col));
        }
        push(
            "status",
            Data::Str(rows.iter().map(|r| Some(r.status.name().into())).collect()),
        );
        push(
            "exit_code",
            Data::I64(rows.iter().map(|r| i64::from(r.exit_code)).collect()),
        );
        push(
            "table1_pass",
            Data::Bool(
                rows.iter()
                    .map(|r| r.metrics.as_ref().map(|m| m.table1_pass))
                    .collect(),
            ),
        );
        push("table1_failures", m(&|x| x.table1_failures as f64));
        push("worst_margin_db", m(&|x| x.worst_margin_db));
        for c in all_cells() {
            let cell = |r: &Row| {
                r.metrics
                    .as_ref()
                    .and_then(|m| m.cells.iter().find(|k| k.name == c).cloned())
            };
            push(
                &format!("{c}_margin_db"),
                Data::F64(rows.iter().map(|r| cell(r).map(|k| k.margin_db)).collect()),
            );
            push(
                &format!("{c}_pass"),
                Data::Bool(rows.iter().map(|r| cell(r).map(|k| k.pass)).collect()),
            );
        }
        push("drag_mean_mn", m(&|x| x.drag_mn[0]));
        push("drag_min_mn", m(&|x| x.drag_mn[1]));
        push("drag_max_mn", m(&|x| x.drag_mn[2]));
        push("peak_drag_mn", m(&|x| x.peak_drag_mn));
        push("ita_saturation_share", m(&|x| x.ita_saturation_share));
        push(
            "command_hash",
            Data::Str(rows.iter().map(|r| r.command_hash.clone()).collect()),
        );
        push(
            "message",
            Data::Str(rows.iter().map(|r| r.message.clone()).collect()),
        );
        push(
            "loop_wall_time_s",
            Data::F64(rows.iter().map(|r| r.loop_wall_time_s).collect()),
        );
        push(
            "wall_time_s",
            Data::F64(rows.iter().map(|r| Some(r.wall_time_s)).collect()),
        );
        Self { columns, rows: n }
    }

    /// As CSV (RFC 4180 quoting; empty = null; floats in Rust's shortest round-trip form).
    pub fn csv(&self) -> String {
        let quote = |s: &str| {
            if s.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let mut out = self
            .columns
            .iter()
            .map(|c| quote(&c.name))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for i in 0..self.rows {
            let cells: Vec<String> = self
                .columns
                .iter()
                .map(|c| match &c.data {
                    Data::I64(v) => v[i].to_string(),
                    Data::F64(v) => v[i].map_or(String::new(), |x| x.to_string()),
                    Data::Bool(v) => v[i].map_or(String::new(), |x| x.to_string()),
                    Data::Str(v) => v[i].as_deref().map_or(String::new(), quote),
                })
                .collect();
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }

    /// Write as a Parquet file (one row group, uncompressed, plain and dictionary encodings).
    pub fn write_parquet(&self, path: &Path) -> anyhow::Result<()> {
        use parquet::basic::{LogicalType, Repetition, Type as Physical};
        use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
        use parquet::file::properties::WriterProperties;
        use parquet::file::writer::SerializedFileWriter;
        use parquet::schema::types::Type;

        let mut fields = Vec::new();
        for c in &self.columns {
            let (physical, repetition, logical) = match c.data {
                Data::I64(_) => (Physical::INT64, Repetition::REQUIRED, None),
                Data::F64(_) => (Physical::DOUBLE, Repetition::OPTIONAL, None),
                Data::Bool(_) => (Physical::BOOLEAN, Repetition::OPTIONAL, None),
                Data::Str(_) => (
                    Physical::BYTE_ARRAY,
                    Repetition::OPTIONAL,
                    Some(LogicalType::String),
                ),
            };
            fields.push(Arc::new(
                Type::primitive_type_builder(&c.name, physical)
                    .with_repetition(repetition)
                    .with_logical_type(logical)
                    .build()
                    .with_context(|| format!("parquet column {}", c.name))?,
            ));
        }
        let schema = Arc::new(
            Type::group_type_builder("campaign")
                .with_fields(fields)
                .build()?,
        );
        let props = Arc::new(WriterProperties::builder().build());
        let file = dfac::results::create_file(path)
            .with_context(|| format!("creating {}", path.display()))?;
        let mut writer = SerializedFileWriter::new(file, schema, props)?;
        let mut group = writer.next_row_group()?;
        for c in &self.columns {
            let mut col = group
                .next_column()?
                .context("parquet: fewer columns than the schema")?;
            // Optional columns: the present values and a definition level per row.
            fn split<T: Clone>(v: &[Option<T>]) -> (Vec<T>, Vec<i16>) {
                let vals = v.iter().flatten().cloned().collect();
                let defs = v.iter().map(|x| i16::from(x.is_some())).collect();
                (vals, defs)
            }
            match &c.data {
                Data::I64(v) => {
                    col.typed::<Int64Type>().write_batch(v, None, None)?;
                }
                Data::F64(v) => {
                    let (vals, defs) = split(v);
                    col.typed::<DoubleType>()
                        .write_batch(&vals, Some(&defs), None)?;
                }
                Data::Bool(v) => {
                    let (vals, defs) = split(v);
                    col.typed::<BoolType>()
                        .write_batch(&vals, Some(&defs), None)?;
                }
                Data::Str(v) => {
                    let (vals, defs) = split(v);
                    let vals: Vec<ByteArray> = vals
                        .into_iter()
                        .map(|s| ByteArray::from(s.into_bytes()))
                        .collect();
                    col.typed::<ByteArrayType>()
                        .write_batch(&vals, Some(&defs), None)?;
                }
            }
            col.close()?;
        }
        group.close()?;
        writer.close()?;
        Ok(())
    }
}
