//! A finished campaign's outputs: `results.csv`, `results.parquet`, `campaign.md` and its
//! figures. Everything here is a function of the campaign's [`Meta`] and its rows without
//! their wall times, so a local run and its shards merged give the same bytes (wall times
//! are only in the tables' `wall_time_s` column).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use super::rows::{all_cells, Row, Status, Table};
use super::spec::{cell_values, Meta};
use super::{plots, stats};

/// Values per grid cell, rows over the first axis.
type Grid = Vec<Vec<Option<f64>>>;

/// The headline numbers.
pub struct Headline {
    /// Runs.
    pub n: u64,
    /// Runs that met TABLE 1.
    pub pass: u64,
    /// Runs that failed with an error or a panic.
    pub errors: u64,
    /// 95 % Clopper-Pearson interval of the pass rate.
    pub ci: (f64, f64),
}

impl Headline {
    /// "`requirements` met in P (x %, 95 % CI a..b %), E errors", for the terminal.
    pub fn line(&self, requirements: &str) -> String {
        format!(
            "{requirements} met in {} ({:.1} %, 95 % CI {:.1}..{:.1} %), {} errors",
            self.pass,
            100.0 * self.pass as f64 / self.n.max(1) as f64,
            100.0 * self.ci.0,
            100.0 * self.ci.1,
            self.errors
        )
    }
}

fn put(path: &Path, bytes: impl AsRef<[u8]>) -> anyhow::Result<()> {
    dfac::results::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// The parameter columns: the grid's keys, the dispersed keys.
fn param_columns(meta: &Meta) -> Vec<String> {
    let mut p = Vec::new();
    for (keys, _) in &meta.grid {
        p.extend(keys.iter().cloned());
    }
    p.extend(meta.dispersed.iter().cloned());
    p
}

fn rerun(meta: &Meta, i: u64) -> String {
    format!("`dfac campaign rerun {} --index {i}`", meta.file)
}

fn pct(x: f64) -> String {
    format!("{:.1}", 100.0 * x)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A file name from a column name.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect::<String>()
        .trim_matches('_')
        .to_string()
}

/// Write the outputs of the rows into `dir`; `shard`: these are one shard's.
pub fn write(
    dir: &Path,
    meta: &Meta,
    rows: &BTreeMap<u64, Row>,
    shard: Option<[u64; 2]>,
) -> anyhow::Result<Headline> {
    let list: Vec<&Row> = rows.values().collect();
    let params = param_columns(meta);
    let table = Table::new(&list, &params);
    put(&dir.join("results.csv"), table.csv())?;
    table
        .write_parquet(&dir.join("results.parquet"))
        .context("writing results.parquet")?;
    let figs = dir.join("figures");
    std::fs::create_dir_all(&figs).with_context(|| format!("creating {}", figs.display()))?;

    let n = list.len() as u64;
    let pass = list.iter().filter(|r| r.status == Status::Pass).count() as u64;
    let fail = list.iter().filter(|r| r.status == Status::Fail).count();
    let errors = list
        .iter()
        .filter(|r| matches!(r.status, Status::Error | Status::Panic | Status::Reentry))
        .count() as u64;
    let ci = stats::clopper_pearson(pass, n, 0.95);
    let mut md = String::new();
    let _ = writeln!(md, "# Campaign {}\n", meta.name);
    let cells: usize = meta.grid.iter().map(|g| g.1.len()).product();
    let _ = writeln!(
        md,
        "Campaign file `{}`, fingerprint `{}`, seed {}: {} runs ({} per grid cell x {} cells).{}\n",
        meta.file,
        meta.fingerprint,
        meta.seed,
        meta.total,
        meta.runs_per_cell,
        cells,
        shard.map_or(String::new(), |[i, k]| format!(
            " This folder is shard {i}/{k}: its {n} runs only (`dfac campaign merge` joins the shards)."
        ))
    );
    let _ = writeln!(md, "## Pass rate\n");
    let _ = writeln!(
        md,
        "{} met in **{pass} of {n}** runs: {} %, 95 % Clopper-Pearson interval **{} .. {} %**. Not met: {fail}; errors or panics: {errors} (counted as not met).\n",
        meta.requirements,
        pct(pass as f64 / n.max(1) as f64),
        pct(ci.0),
        pct(ci.1)
    );
    let with_metrics: Vec<&Row> = list
        .iter()
        .copied()
        .filter(|r| r.metrics.is_some())
        .collect();

    if !meta.grid.is_empty() {
        let _ = writeln!(md, "## Grid cells\n");
        let mut head = String::from("| cell |");
        let mut rule = String::from("|---|");
        for (keys, _) in &meta.grid {
            let _ = write!(head, " {} |", keys.join(", "));
            rule.push_str("---|");
        }
        let _ = writeln!(
            md,
            "{head} runs | met | errors | rate % | 95 % CI % | worst margin dB | peak drag mN | ITA saturated % | worst run |"
        );
        let _ = writeln!(md, "{rule}---|---|---|---|---|---|---|---|---|");
        for cell in 0..cells {
            let in_cell: Vec<&Row> = list.iter().copied().filter(|r| r.cell == cell).collect();
            let k = in_cell.iter().filter(|r| r.status == Status::Pass).count() as u64;
            let m = in_cell.len() as u64;
            let (lo, hi) = stats::clopper_pearson(k, m, 0.95);
            let worst = in_cell
                .iter()
                .filter(|r| r.metrics.is_some())
                .min_by(|a, b| a.worst().total_cmp(&b.worst()).then(a.index.cmp(&b.index)));
            let peak = in_cell
                .iter()
                .filter_map(|r| r.metrics.as_ref().map(|x| x.peak_drag_mn))
                .fold(f64::NEG_INFINITY, f64::max);
            let sat = in_cell
                .iter()
                .filter_map(|r| r.metrics.as_ref().map(|x| x.ita_saturation_share))
                .fold(f64::NEG_INFINITY, f64::max);
            let mut line = format!("| {cell} |");
            for v in cell_values(meta, cell) {
                let _ = write!(line, " {v} |");
            }
            let _ = writeln!(
                md,
                "{line} {m} | {k} | {} | {} | {} .. {} | {} | {} | {} | {} |",
                in_cell.iter().filter(|r| r.metrics.is_none()).count(),
                pct(k as f64 / m.max(1) as f64),
                pct(lo),
                pct(hi),
                worst.map_or("-".into(), |r| format!("{:.2}", r.worst())),
                if peak.is_finite() {
                    format!("{peak:.2}")
                } else {
                    "-".into()
                },
                if sat.is_finite() {
                    pct(sat)
                } else {
                    "-".into()
                },
                worst.map_or("-".into(), |r| format!(
                    "{} ({})",
                    r.index,
                    rerun(meta, r.index)
                ))
            );
        }
        md.push('\n');
    }

    let _ = writeln!(md, "## {} cells over the runs\n", meta.requirements);
    let _ = writeln!(
        md,
        "| cell | runs | met | min margin dB | median | max | worst run |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for c in all_cells() {
        let mut vals: Vec<(f64, u64, bool)> = with_metrics
            .iter()
            .filter_map(|r| {
                let m = r.metrics.as_ref()?;
                let k = m.cells.iter().find(|k| k.name == c)?;
                Some((k.margin_db, r.index, k.pass))
            })
            .collect();
        if vals.is_empty() {
            continue;
        }
        vals.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let met = vals.iter().filter(|v| v.2).count();
        let mut margins: Vec<f64> = vals.iter().map(|v| v.0).collect();
        let _ = writeln!(
            md,
            "| {c} | {} | {met} | {:.2} | {:.2} | {:.2} | {} ({}) |",
            vals.len(),
            vals[0].0,
            median(&mut margins),
            vals[vals.len() - 1].0,
            vals[0].1,
            rerun(meta, vals[0].1)
        );
    }
    md.push('\n');

    let mut ranked: Vec<&Row> = with_metrics.clone();
    ranked.sort_by(|a, b| a.worst().total_cmp(&b.worst()).then(a.index.cmp(&b.index)));
    let k = meta.retain_worst.max(5).min(ranked.len());
    let _ = writeln!(md, "## Worst runs\n");
    let _ = writeln!(
        md,
        "| run | status | worst margin dB | at cell | command hash | rerun |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for r in &ranked[..k] {
        let m = r.metrics.as_ref().expect("filtered");
        let at = m
            .cells
            .iter()
            .min_by(|a, b| a.margin_db.total_cmp(&b.margin_db))
            .map_or("-", |c| c.name.as_str());
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {at} | `{}` | {} |",
            r.index,
            r.status.name(),
            m.worst_margin_db,
            r.command_hash.as_deref().unwrap_or("-"),
            rerun(meta, r.index)
        );
    }
    md.push('\n');
    let bad: Vec<&Row> = list
        .iter()
        .copied()
        .filter(|r| matches!(r.status, Status::Error | Status::Panic | Status::Reentry))
        .collect();
    if !bad.is_empty() {
        let _ = writeln!(md, "## Runs that did not complete\n");
        let _ = writeln!(md, "| run | status | exit | message |");
        let _ = writeln!(md, "|---|---|---|---|");
        for r in bad {
            let msg = r
                .message
                .as_deref()
                .unwrap_or("")
                .replace('|', "/")
                .replace('\n', " ");
            let _ = writeln!(
                md,
                "| {} | {} | {} | {msg} |",
                r.index,
                r.status.name(),
                r.exit_code
            );
        }
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "Full run folders (`runs/`) are kept for {}the {} worst runs; every run has its row in `results.csv` / `results.parquet`.\n",
        if meta.retain_failing { "every run that did not meet TABLE 1 and " } else { "" },
        meta.retain_worst
    );

    // Figures.
    let mut files: Vec<String> = Vec::new();
    let mut save = |name: String, svg: String| -> anyhow::Result<()> {
        put(&figs.join(&name), svg)?;
        files.push(name);
        Ok(())
    };
    let worst: Vec<f64> = with_metrics.iter().map(|r| r.worst()).collect();
    save(
        "hist_worst_margin.svg".into(),
        plots::histogram("Worst TABLE 1 margin per run", "margin [dB]", &worst),
    )?;
    // Per variable and band: the worst axis.
    let mut groups: Vec<String> = Vec::new();
    for c in all_cells() {
        let mut parts: Vec<&str> = c.split('_').collect();
        parts.remove(parts.len() - 2);
        let g = parts.join("_");
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    for g in &groups {
        let vals: Vec<f64> = with_metrics
            .iter()
            .filter_map(|r| {
                let m = r.metrics.as_ref()?;
                m.cells
                    .iter()
                    .filter(|k| {
                        let mut p: Vec<&str> = k.name.split('_').collect();
                        p.remove(p.len() - 2);
                        p.join("_") == *g
                    })
                    .map(|k| k.margin_db)
                    .reduce(f64::min)
            })
            .collect();
        if vals.is_empty() {
            continue;
        }
        save(
            format!("hist_{g}.svg"),
            plots::histogram(&format!("{g} margin (worst axis)"), "margin [dB]", &vals),
        )?;
    }
    for p in &params {
        let pts: Vec<(f64, f64, bool)> = with_metrics
            .iter()
            .filter_map(|r| {
                let v = r.params.iter().find(|(k, _)| k == p)?.1;
                Some((v, r.worst(), r.status == Status::Pass))
            })
            .collect();
        save(
            format!("scatter_{}.svg", slug(p)),
            plots::scatter(
                &format!("Worst margin against {p}"),
                p,
                "worst margin [dB]",
                &pts,
            ),
        )?;
    }
    if meta.grid.len() == 2 {
        let (xk, xs) = (&meta.grid[1].0, &meta.grid[1].1);
        let (yk, ys) = (&meta.grid[0].0, &meta.grid[0].1);
        let per_cell = |f: &dyn Fn(&[&Row]) -> Option<f64>| -> Grid {
            (0..ys.len())
                .map(|r| {
                    (0..xs.len())
                        .map(|c| {
                            let cell = r * xs.len() + c;
                            let in_cell: Vec<&Row> = with_metrics
                                .iter()
                                .copied()
                                .filter(|x| x.cell == cell)
                                .collect();
                            if in_cell.is_empty() {
                                None
                            } else {
                                f(&in_cell)
                            }
                        })
                        .collect()
                })
                .collect()
        };
        let min_of = |name: &'static str| {
            move |rs: &[&Row]| {
                rs.iter()
                    .filter_map(|r| r.metrics.as_ref()?.margin(name))
                    .reduce(f64::min)
            }
        };
        let maps: [(&str, &str, Grid, bool); 3] = [
            (
                "heat_a_x_F1_margin.svg",
                "a_x F1 margin, dB (worst run of the cell)",
                per_cell(&min_of("a_x_F1")),
                false,
            ),
            (
                "heat_peak_ita_demand.svg",
                "Peak along-track drag = ITA demand, mN (largest of the cell)",
                per_cell(&|rs: &[&Row]| {
                    rs.iter()
                        .filter_map(|r| r.metrics.as_ref().map(|m| m.peak_drag_mn))
                        .reduce(f64::max)
                }),
                true,
            ),
            (
                "heat_pass_rate.svg",
                "TABLE 1 pass rate, %",
                per_cell(&|rs: &[&Row]| {
                    Some(
                        100.0 * rs.iter().filter(|r| r.status == Status::Pass).count() as f64
                            / rs.len() as f64,
                    )
                }),
                false,
            ),
        ];
        for (name, title, z, high_bad) in maps {
            save(
                name.into(),
                plots::heatmap(title, &xk.join(", "), xs, &yk.join(", "), ys, &z, high_bad),
            )?;
        }
    }
    let _ = writeln!(md, "## Figures\n");
    for f in &files {
        let _ = writeln!(md, "![{f}](figures/{f})");
    }
    put(&dir.join("campaign.md"), md)?;
    Ok(Headline {
        n,
        pass,
        errors,
        ci,
    })
}
