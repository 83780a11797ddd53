//! `dfac-report`: the run report, and nothing else. From the report columns of a run and the
//! scenario's `[report]` and `[plant]` sections it computes spectra (Welch), TABLE 1 cells, the
//! actuator envelope and start-up sections, and writes the SVG figures with their data as CSV
//! and `summary.json`; it renders `report.md`'s analysis part and the terminal table.
//!
//! Dependencies: `dfac-ipc` (frame period, frames for [`Columns`]), `dfac-sim` (plant
//! configuration, ITA envelope), `dfac-tasks` (the DFAC's counters); never the root package
//! `dfac`, which builds this crate's inputs from its scenario and run outcome, supplies how
//! files are created ([`WriteFile`]) and appends the link and timing sections.
//!
//! Spectra are of truth signals from the plant, per axis, after `report.transient_s`
//! (verification is on truth, after the initial transient). Two Welch estimates:
//! `report.welch_nperseg` samples per segment for the figures and the F1, F2 cells, and
//! `report.f0_welch_nperseg` (segments of at least two orbits) for the F0 PSD cells; each is
//! the largest power of two that fits a shorter run. The F0 RMS is not from Welch bins: it is a
//! brick-wall low-pass of the whole analysed span ([`lowpass`]). The settings used are recorded
//! in `summary.json`.

#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod acquisition;
pub mod envelope;
pub mod lowpass;
pub mod psd;
pub mod svg;
pub mod table1;

mod columns;
mod config;

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use dfac_sim::PlantConfig;
use dfac_tasks::dfac::Counters;

pub use columns::Columns;
pub use config::ReportConfig;
use lowpass::LowPassRms;
use psd::{Psd, Welch, WelchConfig};
use svg::{MaskShape, Plot, Series};
use table1::{Cell, Requirements, Variable};

const FS: f64 = 1.0 / dfac_ipc::FRAME_PERIOD_S;
const AXES: [&str; 3] = ["x", "y", "z"];
const WELCH_METHOD: &str =
    "window=hann (periodic), detrend=constant, scaling=density, one-sided, average=mean";

/// Creates one result file with these bytes. The caller's policy, so that the report's files
/// are created as every other result file of the tool (the root package refuses to write
/// through a symbolic link).
pub type WriteFile = fn(&Path, &[u8]) -> std::io::Result<()>;

/// What the report reads of the scenario.
#[derive(Clone, Copy, Debug)]
pub struct Setup<'a> {
    /// The tool and its version, for `summary.json`.
    pub tool: &'a str,
    /// Scenario name.
    pub name: &'a str,
    /// Run seed.
    pub seed: u64,
    /// The `[report]` section.
    pub config: &'a ReportConfig,
    /// The fine model's parameters (mass, solar activity, the ITA envelope).
    pub plant: &'a PlantConfig,
    /// The scheduled handover, s, when the scenario has an acquisition: the start-up's length
    /// for a plant without the DFAC's counters (a PIL plant).
    pub handover_s: Option<f64>,
    /// The requirements table of the scenario's mode.
    pub requirements: Requirements,
}

/// What the report reads of a run. `L` is the plant's view of a PIL link: the report only
/// copies it into [`Summary::pil_link`].
#[derive(Clone, Copy, Debug)]
pub struct Run<'a, L> {
    /// Frames simulated after frame 0.
    pub frames: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the simulation loop, s.
    pub wall_time_s: f64,
    /// Open-loop ITA thrust, N.
    pub ita_thrust_n: f64,
    /// SHA-256 of the command stream.
    pub command_hash: &'a str,
    /// SHA-256 of the sensor and truth streams.
    pub telemetry_hash: &'a str,
    /// The report columns.
    pub columns: &'a Columns,
    /// DFAC counters (closed loop in this process).
    pub counters: Option<Counters>,
    /// The plant's view of the link in a wall-clock PIL run.
    pub link: Option<&'a L>,
}

/// Welch settings as used, for `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct WelchUsed {
    /// Sampling frequency, Hz.
    pub fs_hz: f64,
    /// Segment length, samples.
    pub nperseg: usize,
    /// Overlap, samples.
    pub noverlap: usize,
    /// Segments averaged.
    pub segments: usize,
    /// Frequency resolution, Hz.
    pub df_hz: f64,
    /// Samples analysed (after the transient).
    pub samples: usize,
    /// Transient excluded, s.
    pub transient_s: f64,
    /// Window, detrend and scaling, as scipy.signal.welch names them.
    pub method: &'static str,
}

/// How the F0 RMS cells were computed, for `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct F0RmsUsed {
    /// The method, in words and formula.
    pub method: &'static str,
    /// Upper band edge, Hz (inclusive; DC included).
    pub f_hi_hz: f64,
    /// Samples in the span (after the transient), one FFT of this length per series.
    pub samples: usize,
    /// DFT bin spacing `fs / samples`, Hz.
    pub df_hz: f64,
    /// Positive-frequency bins in the band (besides DC).
    pub bins: usize,
}

/// Drag statistics over the run (Fig. 1).
#[derive(Clone, Debug, Serialize)]
pub struct DragStats {
    /// Mean along-track drag, mN.
    pub mean_mn: f64,
    /// Minimum, mN.
    pub min_mn: f64,
    /// Maximum, mN.
    pub max_mn: f64,
    /// Max / min.
    pub max_over_min: f64,
}

/// The air over the run: lateral drag, wind, and the aerodynamic model's stiffness.
#[derive(Clone, Debug, Serialize)]
pub struct AirStats {
    /// The aerodynamic model (`panels` or `box`).
    pub aero_model: &'static str,
    /// The wind model (`off`, `hwm93`, `hwm14`) and its scale factor.
    pub wind_model: &'static str,
    /// Factor on the model's wind.
    pub wind_scale: f64,
    /// Lateral drag over the analysed span, LORF y and z, [min, max], mN.
    pub lateral_drag_mn: [[f64; 2]; 2],
    /// Largest root PSD of the lateral drag in F1 (the MBW), y and z, mN/rtHz.
    pub lateral_drag_f1_peak_mn_rthz: [f64; 2],
    /// TABLE 1's F1 bound on a_y, a_z in force units (mass x bound), mN/rtHz.
    pub lateral_f1_bound_mn_rthz: f64,
    /// Horizontal wind speed over the analysed span: [min, mean, max], m/s.
    pub wind_speed_m_s: [f64; 3],
    /// Mean dynamic pressure over the analysed span, Pa.
    pub mean_dynamic_pressure_pa: f64,
    /// Drag area at zero incidence, m^2 (the gas at the initial state).
    pub drag_area_m2: f64,
    /// Yaw and pitch stiffness at the mean dynamic pressure, N m/rad (positive: stable).
    pub stiffness_nm_rad: [f64; 2],
}

impl AirStats {
    /// One line for the terminal: which air, how much of it, what it does to the spacecraft.
    pub fn line(&self) -> String {
        format!(
            "air: {} aerodynamics (drag area {:.2} m^2), wind {}{}: {:.0}..{:.0} m/s; lateral drag y {:.2}..{:.2} mN; stiffness yaw {:.1e}, pitch {:.1e} N m/rad",
            self.aero_model,
            self.drag_area_m2,
            self.wind_model,
            if self.wind_scale == 1.0 {
                String::new()
            } else {
                format!(" x {}", self.wind_scale)
            },
            self.wind_speed_m_s[0],
            self.wind_speed_m_s[2],
            self.lateral_drag_mn[0][0],
            self.lateral_drag_mn[0][1],
            self.stiffness_nm_rad[0],
            self.stiffness_nm_rad[1]
        )
    }
}

/// What kind of run is analysed: whether a loop was closed (the verdict and the start-up
/// statistics depend on it) and where its controller ran. Written as `summary.json`'s `mode`,
/// in `report.md` and on the terminal by [`RunKind::name`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunKind {
    /// ITA held at the orbit-mean drag, MTAs idle: TABLE 1 informative only.
    OpenLoop,
    /// The DFAC in this process, in lockstep.
    ClosedLoop,
    /// The DFAC in a PIL controller process, in lockstep.
    PilLockstep,
    /// The DFAC in a PIL controller process, each side on its own wall clock.
    PilWallClock,
}

impl RunKind {
    /// The name in `summary.json`, `report.md` and on the terminal.
    pub fn name(self) -> &'static str {
        match self {
            Self::OpenLoop => "open_loop",
            Self::ClosedLoop => "closed_loop",
            Self::PilLockstep => "pil_lockstep",
            Self::PilWallClock => "pil_wall_clock",
        }
    }

    /// A controller closed the loop: the run has a verdict.
    pub fn closed(self) -> bool {
        self != Self::OpenLoop
    }
}

impl std::fmt::Display for RunKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `summary.json`. `L` is the plant's view of a PIL link (a type of the caller's).
#[derive(Clone, Debug, Serialize)]
pub struct Summary<L> {
    /// Tool and version.
    pub tool: String,
    /// The kind of run.
    pub mode: RunKind,
    /// The requirements table the cells were judged against.
    pub requirements: Requirements,
    /// Scenario name.
    pub scenario: String,
    /// Run seed.
    pub seed: u64,
    /// Solar activity preset (`custom` when explicit values replace it).
    pub solar: &'static str,
    /// The activity in force.
    pub activity: dfac_sim::config::SolarActivity,
    /// Frames simulated.
    pub frames: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the simulation loop, s.
    pub wall_time_s: f64,
    /// Simulated / wall time.
    pub real_time_factor: f64,
    /// Open-loop ITA thrust, N.
    pub ita_open_loop_thrust_n: f64,
    /// SHA-256 of the command stream (compare runs with it).
    pub command_hash: String,
    /// SHA-256 of the sensor and truth streams.
    pub telemetry_hash: String,
    /// Welch settings of the figures and of the F1 and F2 cells.
    pub welch: WelchUsed,
    /// Welch settings of the F0 PSD cells (segments of at least two orbits when the run allows).
    pub welch_f0: WelchUsed,
    /// How the F0 RMS cells were computed (directly over the analysed span, not from bins).
    pub f0_rms: F0RmsUsed,
    /// Along-track drag.
    pub drag: DragStats,
    /// Lateral drag, wind and aerodynamic stiffness.
    pub air: AirStats,
    /// The environment against the ITA's thrust range.
    pub envelope: envelope::Envelope,
    /// TABLE 1 cells (informative in open loop).
    pub table1: Vec<Cell>,
    /// Every PSD and RMS cell passes (closed loop: the exit status follows it).
    pub table1_pass: bool,
    /// Cells failing (PSD or RMS).
    pub table1_failures: usize,
    /// DFAC hygiene and saturation counters (closed loop).
    pub dfac_counters: Option<Counters>,
    /// Start-up: excursion during acquisition and time to steady state (closed loop).
    pub acquisition: Option<acquisition::AcquisitionStats>,
    /// The plant's view of the link in a wall-clock PIL run.
    pub pil_link: Option<L>,
    /// Files written.
    pub files: Vec<String>,
}

fn pow2_floor(n: usize) -> usize {
    if n == 0 {
        0
    } else {
        1 << (usize::BITS - 1 - n.leading_zeros())
    }
}

/// Write a CSV of spectra: frequency then one column per series.
fn write_psd_csv<H: AsRef<str>>(
    write: WriteFile,
    path: &Path,
    header: &[H],
    freqs: &[f64],
    cols: &[Vec<f64>],
) -> anyhow::Result<()> {
    let mut s = String::with_capacity(freqs.len() * 16 * (cols.len() + 1));
    let header: Vec<&str> = header.iter().map(|h| h.as_ref()).collect();
    s.push_str(&header.join(","));
    s.push('\n');
    for (k, f) in freqs.iter().enumerate() {
        let _ = write!(s, "{f:.9e}");
        for c in cols {
            let _ = write!(s, ",{:.9e}", c[k]);
        }
        s.push('\n');
    }
    write(path, s.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// A figure or CSV of the analysis not yet rendered.
enum Deferred {
    Svg(String, Plot),
    Csv(String, Vec<String>, Vec<f64>, Vec<Vec<f64>>),
}

/// The files of an analysis made by [`analyse`], rendered only if written: the figures' SVG
/// and CSV text are most of the analysis time (a campaign writes a few of its runs' folders),
/// and the spectra are computed once either way.
pub struct Rendering {
    items: Vec<Deferred>,
    summary_json: String,
}

impl Rendering {
    /// Render and write every figure, CSV and `summary.json` into `out` with `write`.
    pub fn write(&self, out: &Path, write: WriteFile) -> anyhow::Result<()> {
        for item in &self.items {
            match item {
                Deferred::Svg(name, plot) => {
                    let path = out.join(name);
                    plot.save(&path, write)
                        .with_context(|| format!("writing {}", path.display()))?;
                }
                Deferred::Csv(name, header, freqs, cols) => {
                    write_psd_csv(write, &out.join(name), header, freqs, cols)?;
                }
            }
        }
        write(&out.join("summary.json"), self.summary_json.as_bytes())
            .context("writing summary.json")
    }
}

struct Figures {
    requirements: Requirements,
    deferred: Vec<Deferred>,
    files: Vec<String>,
}

impl Figures {
    fn save(&mut self, name: &str, plot: &Plot) -> anyhow::Result<()> {
        self.deferred
            .push(Deferred::Svg(name.to_string(), plot.clone()));
        self.files.push(name.to_string());
        Ok(())
    }

    /// One figure of a variable's three axes against its TABLE 1 mask (micro-units), with the
    /// plotted data as CSV beside it.
    fn three_axis(
        &mut self,
        file: &str,
        title: &str,
        unit: &str,
        label: &str,
        var: Variable,
        psds: &[Psd],
    ) -> anyhow::Result<()> {
        let mut plot = Plot::new(title, "frequency [Hz]", unit).log_log();
        let data: Vec<Vec<f64>> = psds.iter().map(|p| root(p, 1e6)).collect();
        for (k, r) in data.iter().enumerate() {
            plot.push(Series::line(
                format!("{label} {}", AXES[k]),
                psds[k].freqs.clone(),
                r.clone(),
            ));
        }
        let freqs = &psds[0].freqs;
        let (mx, my) = self.requirements.mask(var, FS, freqs[1]);
        plot.push(Series::mask(
            format!("{} {}", self.requirements.name(), var.name()),
            mx,
            my.iter().map(|b| b * 1e6).collect(),
            MaskShape::Stepped,
        ));
        self.save(&format!("{file}.svg"), &plot)?;
        self.csv(
            &format!("{file}.csv"),
            &["freq_hz", "x", "y", "z"],
            freqs,
            &data,
        )
    }

    fn csv(
        &mut self,
        name: &str,
        header: &[&str],
        freqs: &[f64],
        cols: &[Vec<f64>],
    ) -> anyhow::Result<()> {
        self.deferred.push(Deferred::Csv(
            name.to_string(),
            header.iter().map(|h| h.to_string()).collect(),
            freqs.to_vec(),
            cols.to_vec(),
        ));
        self.files.push(name.to_string());
        Ok(())
    }
}

/// Root PSD of one series, scaled.
fn root(psd: &Psd, scale: f64) -> Vec<f64> {
    psd.root().into_iter().map(|v| v * scale).collect()
}

/// Analyse a run: its summary, and the files it makes (figures with their data as CSV, and
/// `summary.json`) for `out`, rendered and written only by [`Rendering::write`] (`out` is the
/// folder they are meant for: the summary's file list names what will be in it).
/// `report.md` is [`markdown`] of the summary, with whatever sections the caller appends.
pub fn analyse<L: Clone + Serialize>(
    scn: &Setup<'_>,
    run: &Run<'_, L>,
    out: &Path,
    mode: RunKind,
) -> anyhow::Result<(Summary<L>, Rendering)> {
    // A run shorter than twice the transient keeps its second half.
    let transient_s = scn.config.transient_s.min(0.5 * run.sim_time_s);
    let skip = ((transient_s / dfac_ipc::FRAME_PERIOD_S).round() as usize)
        .min(run.columns.drag_along.len());
    let samples = run.columns.drag_along.len() - skip;
    let nperseg = scn.config.welch_nperseg.min(pow2_floor(samples));
    anyhow::ensure!(
        nperseg >= 16,
        "run too short for spectra: {samples} samples after the {transient_s} s transient (need at least 16)"
    );
    let overlap = |n: usize| ((n as f64 * scn.config.welch_overlap).round() as usize).min(n - 1);
    let noverlap = overlap(nperseg);
    let cfg = WelchConfig::new(FS, nperseg, noverlap);
    let mut welch = Welch::new(cfg).context("Welch configuration")?;
    // F0: segments of at least two orbits for the PSD cells, and the whole span for the RMS.
    let nperseg_f0 = scn.config.f0_welch_nperseg.min(pow2_floor(samples));
    let cfg_f0 = WelchConfig::new(FS, nperseg_f0, overlap(nperseg_f0));
    let mut welch_f0 = Welch::new(cfg_f0).context("F0 Welch configuration")?;
    let mut lowpass = LowPassRms::new(FS, samples).context("F0 RMS")?;
    let mut segments_f0 = 0;
    let mut spectrum = |x: &[f64]| welch.psd(&x[skip..]).context("Welch PSD");
    let c = &run.columns;
    let mut figs = Figures {
        requirements: scn.requirements,
        deferred: Vec::new(),
        files: vec!["scenario.toml".into()],
    };
    for f in ["telemetry.csv", "telemetry.parquet"] {
        if out.join(f).exists() {
            figs.files.push(f.into());
        }
    }

    // Fig. 1: along-track drag, time history and root PSD against the acceleration bound in
    // force units (m * TABLE 1 a).
    let drag_psd = spectrum(&c.drag_along)?;
    let hours: Vec<f64> = (1..=c.drag_along.len())
        .map(|i| i as f64 * dfac_ipc::FRAME_PERIOD_S / 3600.0)
        .collect();
    let decim = (c.drag_along.len() / 4000).max(1);
    let (th, tv): (Vec<f64>, Vec<f64>) = hours
        .iter()
        .zip(&c.drag_along)
        .step_by(decim)
        .map(|(h, d)| (*h, d * 1e3))
        .unzip();
    figs.save(
        "fig1_drag_time.svg",
        &Plot::new("Along-track drag (Fig. 1 left)", "time [h]", "drag [mN]")
            .with_series(Series::line("drag", th.clone(), tv.clone())),
    )?;
    figs.csv("fig1_drag_time.csv", &["time_h", "drag_mn"], &th, &[tv])?;
    let mass = scn.plant.spacecraft.mass_kg;
    let (mx, my) = Variable::A.mask(FS, drag_psd.freqs[1]);
    let mask_force: Vec<f64> = my.iter().map(|b| b * mass * 1e3).collect();
    let drag_root = root(&drag_psd, 1e3);
    figs.save(
        "fig1_drag_psd.svg",
        &Plot::new(
            "Along-track drag root PSD (Fig. 1 right)",
            "frequency [Hz]",
            "mN/rtHz",
        )
        .log_log()
        .with_series(Series::line(
            "drag",
            drag_psd.freqs.clone(),
            drag_root.clone(),
        ))
        .with_series(Series::mask(
            "TABLE 1 a x mass",
            mx,
            mask_force,
            MaskShape::Stepped,
        )),
    )?;
    figs.csv(
        "fig1_drag_psd.csv",
        &["freq_hz", "drag_mn_rthz"],
        &drag_psd.freqs,
        &[drag_root],
    )?;
    let air = lateral_drag(scn, run, skip, &mut figs, &mut spectrum, &hours, decim)?;

    // Fig. 2: gradiometer noise (measurement minus truth) against the acceleration bounds.
    for (kind, cols, var, unit, file) in [
        (
            "linear",
            &c.grad_err_lin,
            Variable::A,
            "um/s^2/rtHz",
            "fig2_gradiometer_linear",
        ),
        (
            "angular",
            &c.grad_err_ang,
            Variable::OmegaDot,
            "urad/s^2/rtHz",
            "fig2_gradiometer_angular",
        ),
    ] {
        let psds = cols
            .iter()
            .map(|c| spectrum(c))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let title = format!("Gradiometer {kind} noise root PSD (Fig. 2)");
        figs.three_axis(file, &title, unit, kind, var, &psds)?;
    }

    // TABLE 1 cells on truth, and the paper's Fig. 4 (a) and Fig. 5 (q, Delta omega,
    // omega_dot) for every axis: root PSD against the mask, with the data as CSV.
    let mut table = Vec::new();
    for var in Variable::ALL {
        let cols = match var {
            Variable::A => &c.a,
            Variable::OmegaDot => &c.omega_dot,
            Variable::DeltaOmega => &c.delta_omega,
            Variable::Q => &c.q,
        };
        let (fig, title) = match var {
            Variable::A => (
                "fig4_a",
                "Residual non-gravitational acceleration a, LORF (Fig. 4)",
            ),
            Variable::OmegaDot => ("fig5_omega_dot", "Angular acceleration omega_dot (Fig. 5)"),
            Variable::DeltaOmega => ("fig5_delta_omega", "Rate w.r.t. LORF Delta omega (Fig. 5)"),
            Variable::Q => ("fig5_q", "Attitude w.r.t. LORF q (Fig. 5)"),
        };
        let mut psds = Vec::with_capacity(3);
        for (k, col) in cols.iter().enumerate() {
            let span = &col[skip..];
            let p = spectrum(col)?;
            let p0 = welch_f0.psd(span).context("F0 Welch PSD")?;
            segments_f0 = p0.segments;
            let rms = lowpass.rms(span, table1::F1_LO).context("F0 RMS")?;
            table.extend(table1::judge(scn.requirements, var, k, &p, &p0, FS, rms));
            psds.push(p);
        }
        figs.three_axis(fig, title, var.unit(), var.name(), var, &psds)?;
    }

    let seg = drag_psd.segments;
    let d = &c.drag_along[skip..];
    let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for &v in d {
        lo = lo.min(v);
        hi = hi.max(v);
        sum += v;
    }
    let failures = table
        .iter()
        .filter(|c| !c.pass || c.rms.is_some_and(|r| !r.2))
        .count();
    if run.link.is_some() {
        figs.files.push("link.csv".into());
    }
    figs.files.push("report.md".into());
    figs.files.push("timing.json".into());
    figs.files.push("summary.json".into());
    let summary = Summary {
        tool: scn.tool.to_string(),
        mode,
        requirements: scn.requirements,
        scenario: scn.name.to_string(),
        seed: scn.seed,
        solar: scn.plant.atmosphere.activity_name(),
        activity: scn.plant.atmosphere.activity(),
        frames: run.frames,
        sim_time_s: run.sim_time_s,
        wall_time_s: run.wall_time_s,
        real_time_factor: run.sim_time_s / run.wall_time_s.max(1e-9),
        ita_open_loop_thrust_n: run.ita_thrust_n,
        command_hash: run.command_hash.to_string(),
        telemetry_hash: run.telemetry_hash.to_string(),
        welch: WelchUsed {
            fs_hz: FS,
            nperseg,
            noverlap,
            segments: seg,
            df_hz: FS / nperseg as f64,
            samples,
            transient_s,
            method: WELCH_METHOD,
        },
        welch_f0: WelchUsed {
            fs_hz: FS,
            nperseg: nperseg_f0,
            noverlap: cfg_f0.noverlap,
            segments: segments_f0,
            df_hz: FS / nperseg_f0 as f64,
            samples,
            transient_s,
            method: WELCH_METHOD,
        },
        f0_rms: F0RmsUsed {
            method: lowpass::METHOD,
            f_hi_hz: table1::F1_LO,
            samples,
            df_hz: lowpass.df(),
            bins: lowpass.last_bin(table1::F1_LO),
        },
        drag: DragStats {
            mean_mn: sum / d.len() as f64 * 1e3,
            min_mn: lo * 1e3,
            max_mn: hi * 1e3,
            max_over_min: hi / lo,
        },
        air,
        table1_pass: failures == 0,
        table1_failures: failures,
        table1: table,
        dfac_counters: run.counters,
        envelope: envelope::Envelope::new(scn.plant, run.columns, run.counters, run.frames)
            .context("evaluating the ITA envelope")?,
        acquisition: mode.closed().then(|| start_up(scn, run)),
        pil_link: run.link.cloned(),
        files: std::mem::take(&mut figs.files),
    };
    let summary_json = serde_json::to_string_pretty(&summary)? + "\n";
    Ok((
        summary,
        Rendering {
            items: figs.deferred,
            summary_json,
        },
    ))
}

/// Fig. 1 for the lateral drag (LORF y, z: what the MTAs cancel), and the air's statistics.
fn lateral_drag<L, S>(
    scn: &Setup<'_>,
    run: &Run<'_, L>,
    skip: usize,
    figs: &mut Figures,
    spectrum: &mut S,
    hours: &[f64],
    decim: usize,
) -> anyhow::Result<AirStats>
where
    S: FnMut(&[f64]) -> anyhow::Result<Psd>,
{
    let c = &run.columns;
    let psds = [spectrum(&c.drag_lateral[0])?, spectrum(&c.drag_lateral[1])?];
    let mut th = Vec::new();
    let mut tv = [Vec::new(), Vec::new()];
    for (i, h) in hours.iter().enumerate().step_by(decim) {
        th.push(*h);
        for (v, col) in tv.iter_mut().zip(&c.drag_lateral) {
            v.push(col[i] * 1e3);
        }
    }
    figs.save(
        "fig1_drag_lateral_time.svg",
        &Plot::new("Lateral drag, LORF y and z", "time [h]", "drag [mN]")
            .with_series(Series::line("y (orbit normal)", th.clone(), tv[0].clone()))
            .with_series(Series::line("z (radial)", th.clone(), tv[1].clone())),
    )?;
    figs.csv(
        "fig1_drag_lateral_time.csv",
        &["time_h", "drag_y_mn", "drag_z_mn"],
        &th,
        &tv,
    )?;
    let mass = scn.plant.spacecraft.mass_kg;
    let (mx, my) = Variable::A.mask(FS, psds[0].freqs[1]);
    let roots = [root(&psds[0], 1e3), root(&psds[1], 1e3)];
    figs.save(
        "fig1_drag_lateral_psd.svg",
        &Plot::new("Lateral drag root PSD", "frequency [Hz]", "mN/rtHz")
            .log_log()
            .with_series(Series::line("y", psds[0].freqs.clone(), roots[0].clone()))
            .with_series(Series::line("z", psds[1].freqs.clone(), roots[1].clone()))
            .with_series(Series::mask(
                "TABLE 1 a x mass",
                mx,
                my.iter().map(|b| b * mass * 1e3).collect(),
                MaskShape::Stepped,
            )),
    )?;
    figs.csv(
        "fig1_drag_lateral_psd.csv",
        &["freq_hz", "drag_y_mn_rthz", "drag_z_mn_rthz"],
        &psds[0].freqs,
        &roots,
    )?;
    let f1_peak = |k: usize| {
        psds[k]
            .freqs
            .iter()
            .zip(&roots[k])
            .filter(|(f, _)| (table1::F1_LO..=table1::F1_HI).contains(*f))
            .map(|(_, r)| *r)
            .fold(0.0, f64::max)
    };
    let range = |x: &[f64]| {
        x.iter()
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
                [lo.min(*v), hi.max(*v)]
            })
    };
    let span = |x: &'_ [f64]| x[skip..].to_vec();
    let [ylo, yhi] = range(&span(&c.drag_lateral[0]));
    let [zlo, zhi] = range(&span(&c.drag_lateral[1]));
    let wind = span(&c.wind_speed);
    let [wlo, whi] = range(&wind);
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
    let q = mean(&c.dynamic_pressure[skip..]);
    let reference = dfac_sim::Plant::new(scn.plant, scn.seed)
        .context("building the fine model for its aerodynamic reference")?
        .aero_reference();
    let p = scn.plant;
    Ok(AirStats {
        aero_model: p.aero.model.name(),
        wind_model: p.wind.model.name(),
        wind_scale: p.wind.scale,
        lateral_drag_mn: [[ylo * 1e3, yhi * 1e3], [zlo * 1e3, zhi * 1e3]],
        lateral_drag_f1_peak_mn_rthz: [f1_peak(0), f1_peak(1)],
        lateral_f1_bound_mn_rthz: Variable::A.bound(table1::Band::F1).unwrap_or(f64::NAN)
            * mass
            * 1e3,
        wind_speed_m_s: [wlo, mean(&wind), whi],
        mean_dynamic_pressure_pa: q,
        drag_area_m2: reference.drag_area_m2,
        stiffness_nm_rad: [
            reference.yaw_stiffness_m3 * q,
            reference.pitch_stiffness_m3 * q,
        ],
    })
}

/// The start-up figures: the acquisition's length from the DFAC's counter (or, for a PIL
/// plant that has none, the scenario's handover time).
fn start_up<L>(scn: &Setup<'_>, run: &Run<'_, L>) -> acquisition::AcquisitionStats {
    let acquisition_s = match &run.counters {
        Some(c) => (c.acquisition > 0).then(|| f64::from(c.acquisition) * dfac_ipc::FRAME_PERIOD_S),
        None => scn.handover_s,
    };
    let c = &run.columns;
    acquisition::analyse(
        &c.q,
        &c.delta_omega,
        dfac_ipc::FRAME_PERIOD_S,
        acquisition_s,
        scn.config.transient_s,
    )
}

/// `report.md`: the run, the drag, TABLE 1 and the figures.
pub fn markdown<L>(s: &Summary<L>) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# DFAC run report: {}\n", s.scenario);
    let _ = writeln!(
        m,
        "Mode `{}`, seed {}, solar activity `{}` (F10.7 {} / 81-day {}, Ap {}); {:.0} s simulated in {:.2} s wall (x{:.0} real time).\n",
        s.mode,
        s.seed,
        s.solar,
        s.activity.f107_daily,
        s.activity.f107_81day,
        s.activity.ap,
        s.sim_time_s,
        s.wall_time_s,
        s.real_time_factor
    );
    let _ = writeln!(m, "Command hash `{}`\n", s.command_hash);
    let _ = writeln!(
        m,
        "Along-track drag: mean {:.2} mN, range {:.2}..{:.2} mN (max/min {:.2}); open-loop ITA {:.3} mN.\n",
        s.drag.mean_mn,
        s.drag.min_mn,
        s.drag.max_mn,
        s.drag.max_over_min,
        s.ita_open_loop_thrust_n * 1e3
    );
    let a = &s.air;
    let _ = writeln!(
        m,
        "Air: `{}` aerodynamics (drag area {:.2} m^2 at zero incidence), wind `{}` x {}: wind speed {:.0}..{:.0} m/s (mean {:.0}); lateral drag y {:.3}..{:.3} mN, z {:.3}..{:.3} mN, its F1 root PSD peaks at {:.2e} / {:.2e} mN/rtHz against the a bound x mass {:.2e} mN/rtHz (the MTAs cancel it); stiffness at the mean dynamic pressure {:.2e} Pa: yaw {:.2e}, pitch {:.2e} N m/rad (positive: weathercock-stable).\n",
        a.aero_model,
        a.drag_area_m2,
        a.wind_model,
        a.wind_scale,
        a.wind_speed_m_s[0],
        a.wind_speed_m_s[2],
        a.wind_speed_m_s[1],
        a.lateral_drag_mn[0][0],
        a.lateral_drag_mn[0][1],
        a.lateral_drag_mn[1][0],
        a.lateral_drag_mn[1][1],
        a.lateral_drag_f1_peak_mn_rthz[0],
        a.lateral_drag_f1_peak_mn_rthz[1],
        a.lateral_f1_bound_mn_rthz,
        a.mean_dynamic_pressure_pa,
        a.stiffness_nm_rad[0],
        a.stiffness_nm_rad[1]
    );
    let w = &s.welch;
    let _ = writeln!(
        m,
        "Spectra: Welch {}, after a {} s transient ({} samples analysed):\n",
        w.method, w.transient_s, w.samples
    );
    for (w, what) in [
        (&s.welch, "figures, F1 and F2 cells"),
        (&s.welch_f0, "F0 PSD cells"),
    ] {
        let _ = writeln!(
            m,
            "- {what}: nperseg {} ({:.0} s), overlap {}, {} segments, df {:.3e} Hz",
            w.nperseg,
            w.nperseg as f64 / w.fs_hz,
            w.noverlap,
            w.segments,
            w.df_hz
        );
    }
    let r = &s.f0_rms;
    let _ = writeln!(
        m,
        "- F0 RMS (f <= {} Hz, mean included), not from Welch bins: `{}`; N = {} samples ({:.0} s), df {:.3e} Hz, {} bins besides DC.\n",
        r.f_hi_hz,
        r.method,
        r.samples,
        r.samples as f64 / w.fs_hz,
        r.df_hz,
        r.bins
    );
    if !s.mode.closed() {
        let _ = writeln!(m, "Open loop: TABLE 1 is shown for information; no loop is closed, so it is not expected to pass.\n");
    } else {
        let _ = writeln!(
            m,
            "Judged against {}: **{}** ({} failing cells of {}).\n",
            s.requirements.describe(),
            if s.table1_pass { "met" } else { "NOT met" },
            s.table1_failures,
            s.table1.len()
        );
    }
    m.push_str(&s.envelope.markdown(s.solar));
    m.push('\n');
    if let Some(a) = &s.acquisition {
        let _ = writeln!(m, "{}.\n", a.line());
    }
    if let Some(c) = &s.dfac_counters {
        let _ = writeln!(
            m,
            "DFAC counters: {}\n",
            serde_json::to_string(c).unwrap_or_default()
        );
    }
    let _ = writeln!(
        m,
        "## {} (root PSD max per band; F0 RMS in brackets)\n",
        s.requirements.name()
    );
    let _ = writeln!(
        m,
        "| variable | axis | band | measured | bound | margin dB | at Hz | pass |"
    );
    let _ = writeln!(m, "|---|---|---|---|---|---|---|---|");
    for c in &s.table1 {
        let rms = c
            .rms
            .map(|(r, b, p)| {
                format!(
                    " ({:.3e} / {:.3e} {})",
                    r * 1e6,
                    b * 1e6,
                    if p { "ok" } else { "FAIL" }
                )
            })
            .unwrap_or_default();
        let _ = writeln!(
            m,
            "| {} [{}] | {} | {:?} | {:.4e}{} | {:.4e} | {:+.1} | {:.2e} | {} |",
            c.variable.name(),
            c.variable.unit(),
            AXES[c.axis],
            c.band,
            c.measured * 1e6,
            rms,
            c.bound * 1e6,
            c.margin_db,
            c.at_hz,
            if c.pass { "yes" } else { "NO" }
        );
    }
    let _ = writeln!(m, "\n## Figures\n");
    for f in s.files.iter().filter(|f| f.ends_with(".svg")) {
        let _ = writeln!(m, "![{f}]({f})");
    }
    m
}

/// One screen for the terminal: per variable and band the worst axis margin, and F0 RMS.
pub fn terminal_table<L>(s: &Summary<L>) -> String {
    let mut m = String::new();
    let _ = writeln!(
        m,
        "  {} {} ({} failing cells of {}); worst margin per variable and band [dB]:",
        s.requirements.name(),
        if s.table1_pass { "MET" } else { "NOT MET" },
        s.table1_failures,
        s.table1.len()
    );
    let _ = writeln!(
        m,
        "    {:<12} {:>14} {:>8} {:>8} {:>10}",
        "variable", "F0", "F1", "F2", "F0 RMS"
    );
    for var in Variable::ALL {
        let mut row = format!("    {:<12}", var.name());
        for (k, band) in [table1::Band::F0, table1::Band::F1, table1::Band::F2]
            .into_iter()
            .enumerate()
        {
            let worst = s
                .table1
                .iter()
                .filter(|c| c.variable == var && c.band == band)
                .map(|c| c.margin_db)
                .fold(f64::INFINITY, f64::min);
            let w = if k == 0 { 14 } else { 8 };
            if worst.is_finite() {
                let _ = write!(row, " {:>w$.1}", worst);
            } else {
                let _ = write!(row, " {:>w$}", "NA");
            }
        }
        let rms = s
            .table1
            .iter()
            .filter(|c| c.variable == var)
            .filter_map(|c| c.rms)
            .map(|(r, b, _)| 20.0 * (b / r).log10())
            .fold(f64::INFINITY, f64::min);
        if rms.is_finite() {
            let _ = writeln!(row, " {:>10.1}", rms);
        } else {
            let _ = writeln!(row, " {:>10}", "NA");
        }
        m.push_str(&row);
    }
    if let Some(a) = &s.acquisition {
        let _ = writeln!(m, "  {}", a.line());
    }
    m
}

#[cfg(test)]
mod tests {
    use super::RunKind;

    /// `summary.json`, `report.md` and the terminal name a run kind as they did when it was a
    /// string: the files do not change by a byte.
    #[test]
    fn run_kinds_are_written_as_before() {
        for (k, name, closed) in [
            (RunKind::OpenLoop, "open_loop", false),
            (RunKind::ClosedLoop, "closed_loop", true),
            (RunKind::PilLockstep, "pil_lockstep", true),
            (RunKind::PilWallClock, "pil_wall_clock", true),
        ] {
            assert_eq!(serde_json::to_string(&k).ok(), Some(format!("\"{name}\"")));
            assert_eq!(
                (k.name(), k.to_string(), k.closed()),
                (name, name.into(), closed)
            );
        }
    }
}
