//! The run report, as the tool writes it: [`dfac_report`] analyses the run and writes its
//! figures and `summary.json`; this glue builds that crate's inputs from a [`Scenario`] and a
//! [`RunOutcome`], creates every file through [`crate::results`], and writes `report.md` with
//! the PIL link's section ([`crate::link`]) and the executive's timing section appended, and
//! `timing.json`. The crate cannot do this part: it would need this package.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

pub use dfac_report::{
    acquisition, envelope, lowpass, markdown, psd, svg, table1, terminal_table, DragStats,
    F0RmsUsed, RunKind, WelchUsed,
};

use crate::link::PlantLink;
use crate::runner::RunOutcome;
use crate::scenario::Scenario;

/// `summary.json`, with the plant's view of a PIL link.
pub type Summary = dfac_report::Summary<PlantLink>;

/// Creates a result file as every writer of the tool does ([`crate::results::write`]).
pub fn write_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    crate::results::write(path, bytes)
}

/// `dfac-report`'s inputs from a scenario and a run.
fn inputs<'a>(
    scn: &'a Scenario,
    run: &'a RunOutcome,
) -> (dfac_report::Setup<'a>, dfac_report::Run<'a, PlantLink>) {
    let a = &scn.dfac.acquisition;
    let setup = dfac_report::Setup {
        tool: concat!("dfac ", env!("CARGO_PKG_VERSION")),
        name: &scn.run.name,
        seed: scn.run.seed,
        config: &scn.report,
        plant: &scn.plant,
        handover_s: a.enabled.then_some(a.handover_s),
        requirements: scn.run.mode.requirements(),
    };
    let input = dfac_report::Run {
        frames: run.frames,
        sim_time_s: run.sim_time_s,
        wall_time_s: run.wall_time_s,
        ita_thrust_n: run.ita_thrust_n,
        command_hash: &run.command_hash,
        telemetry_hash: &run.telemetry_hash,
        columns: &run.columns,
        counters: run.counters,
        link: run.link.as_ref(),
    };
    (setup, input)
}

/// A run analysed once, its files not yet written ([`analyse`]).
pub struct Analysed {
    summary: Summary,
    rendering: dfac_report::Rendering,
    timing: dfac_executive::TimingReport,
    mbpta: Option<dfac_executive::PendingMbpta>,
    link: Option<PlantLink>,
}

impl Analysed {
    /// The run's summary.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// Render and write the report files into `out` (figures, CSV, `summary.json`,
    /// `timing.json`, `report.md`), with the executive's MBPTA run now if it was deferred, and
    /// give back the summary.
    pub fn write(mut self, out: &Path) -> anyhow::Result<Summary> {
        if let Some(m) = self.mbpta.take() {
            m.complete(&mut self.timing);
        }
        self.rendering.write(out, write_file)?;
        let timing_json = serde_json::to_string_pretty(&self.timing)? + "\n";
        write_file(&out.join("timing.json"), timing_json.as_bytes())
            .context("writing timing.json")?;
        let md = report_md(&self.summary, self.link.as_ref(), &self.timing);
        write_file(&out.join("report.md"), md.as_bytes()).context("writing report.md")?;
        Ok(self.summary)
    }
}

/// Analyse a run once, rendering nothing yet: a campaign judges every run and writes the
/// folders of the kept ones from the same analysis. `out` is the folder the files are for;
/// `mbpta`, the run's executive MBPTA when it was deferred
/// ([`crate::runner::closed_loop_deferred`]), runs only if the files are written.
pub fn analyse(
    scn: &Scenario,
    run: &RunOutcome,
    mbpta: Option<dfac_executive::PendingMbpta>,
    out: &Path,
    mode: RunKind,
) -> anyhow::Result<Analysed> {
    let (setup, input) = inputs(scn, run);
    let (summary, rendering) = dfac_report::analyse(&setup, &input, out, mode)?;
    Ok(Analysed {
        summary,
        rendering,
        timing: run.timing.clone(),
        mbpta,
        link: run.link.clone(),
    })
}

/// `report.md`: [`markdown`] of the summary with the link and timing sections.
fn report_md(
    summary: &Summary,
    link: Option<&PlantLink>,
    timing: &dfac_executive::TimingReport,
) -> String {
    let mut md = markdown(summary);
    if let Some(link) = link {
        md.push_str(&crate::link::link_section(link));
    }
    let title = match timing.clock {
        dfac_executive::ClockKind::Lockstep => "lockstep clock, host execution times",
        dfac_executive::ClockKind::Monotonic => "wall clock",
    };
    let who = if link.is_some() { "plant " } else { "" };
    let _ = write!(md, "\n## Timing ({who}executive, {title})\n\n");
    md.push_str(&dfac_executive::markdown::timing_section(timing));
    md
}

/// Analyse a run and write the report files into `out` ([`analyse`], then
/// [`Analysed::write`]).
pub fn write(
    scn: &Scenario,
    run: &RunOutcome,
    out: &Path,
    mode: RunKind,
) -> anyhow::Result<Summary> {
    analyse(scn, run, None, out, mode)?.write(out)
}
