//! Campaign files: the base scenario, grids, dispersions; and run `i`'s scenario, a pure
//! function of the file and `i`.
//!
//! Every key is a scenario key by its dotted path (`plant.orbit.altitude_km`, one component
//! of a vector with `[k]`: `plant.mta.scale_factors[3]`). It is checked against the scenario
//! schema when the file is loaded: the key is set in the base scenario and the result loaded
//! as any scenario file is, so an unknown key or a value out of range is refused with the
//! scenario files' own keyed errors. Bounded distributions are probed at both bounds, every
//! grid value on its own, and then every run's scenario is built before any run starts.
//!
//! Randomness: run `i` draws from a ChaCha20 stream seeded with the campaign seed, stream
//! number `i` (`set_stream`), in a fixed order (the run seed first, then the dispersions in
//! file order, components in index order); the samplers use only integer arithmetic and the
//! pure-Rust `libm`, so the draws are the same on every machine and whatever ran before.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use dfac::scenario::{Overrides, Scenario, ScenarioError};

/// A campaign file that cannot be used: the key (of the campaign file, or the scenario key a
/// dispersion or grid sets) and what is wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CampaignError {
    /// Not valid TOML, or a key of the campaign file itself unknown or of the wrong type.
    #[error("{file}: {key}: {message}")]
    File {
        /// The campaign file.
        file: String,
        /// Dotted path of the offending key in the campaign file.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A campaign setting out of range or inconsistent.
    #[error("{key}: {message}")]
    Key {
        /// The key (`campaign.runs`, `dispersion[2].sigma`, a scenario key, ...).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A scenario built from the campaign is refused; the scenario's error names its key.
    #[error("{context}: {source}")]
    Scenario {
        /// Which scenario: the base, a dispersion's bound, a grid value, run `i`.
        context: String,
        /// The scenario's own error.
        source: ScenarioError,
    },
    /// A termination request stopped the checks (a campaign of many runs).
    #[error("checking the campaign was stopped")]
    Stopped(#[source] dfac_ipc::process::Interrupted),
    /// The base scenario file could not be read.
    #[error("reading base scenario {path}: {source}")]
    Read {
        /// Its path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn key_err(key: impl Into<String>, message: impl Into<String>) -> CampaignError {
    CampaignError::Key {
        key: key.into(),
        message: message.into(),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSpec {
    campaign: HeaderSpec,
    #[serde(default)]
    grid: Vec<GridSpec>,
    #[serde(default)]
    dispersion: Vec<DispersionSpec>,
    #[serde(default)]
    inject: Inject,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeaderSpec {
    name: String,
    runs: u64,
    seed: u64,
    duration_s: Option<f64>,
    scenario: Option<String>,
    #[serde(default)]
    seeds: SeedPolicy,
    #[serde(default = "default_retain_worst")]
    retain_worst: usize,
    #[serde(default = "yes")]
    retain_failing: bool,
}

fn default_retain_worst() -> usize {
    3
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSpec {
    key: Option<String>,
    keys: Option<Vec<String>>,
    values: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DispersionSpec {
    key: String,
    dist: Dist,
    mean: Option<f64>,
    sigma: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
    #[serde(default)]
    relative: bool,
}

/// How each run's `run.seed` is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedPolicy {
    /// Drawn per run from the campaign's stream (the noise realisations differ run to run).
    #[default]
    Dispersed,
    /// Every run keeps the base scenario's seed (only the dispersed keys differ).
    Base,
}

/// A distribution of a dispersed key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dist {
    /// Uniform on [min, max].
    Uniform,
    /// Normal(mean, sigma).
    Normal,
    /// Normal(mean, sigma) restricted to [min, max] (by rejection).
    TruncatedNormal,
    /// exp(Uniform(ln min, ln max)), 0 < min < max.
    LogUniform,
}

/// Fault injection, to test the campaign machinery: these run indices panic or fail with an
/// error instead of running.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inject {
    /// Runs whose worker panics.
    #[serde(default)]
    pub panic: Vec<u64>,
    /// Runs that fail with an error.
    #[serde(default)]
    pub error: Vec<u64>,
}

/// A scenario key: its table path, and one component of a vector when given.
#[derive(Clone, Debug, PartialEq)]
struct KeyPath {
    text: String,
    path: Vec<String>,
    component: Option<usize>,
}

impl KeyPath {
    fn parse(text: &str) -> Result<Self, CampaignError> {
        let bad = || {
            key_err(
                text,
                "not a dotted scenario key (e.g. plant.orbit.altitude_km or plant.mta.scale_factors[3])",
            )
        };
        let (head, component) = match text.strip_suffix(']') {
            Some(t) => {
                let (h, k) = t.rsplit_once('[').ok_or_else(bad)?;
                (h, Some(k.parse::<usize>().map_err(|_| bad())?))
            }
            None => (text, None),
        };
        let path: Vec<String> = head.split('.').map(str::to_string).collect();
        if path.len() < 2
            || path
                .iter()
                .any(|p| p.is_empty() || !p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        {
            return Err(bad());
        }
        // The canonical spelling (`[01]` is `[1]`): what the set-twice check compares and
        // the results record.
        let text = match component {
            Some(k) => format!("{head}[{k}]"),
            None => head.to_string(),
        };
        Ok(Self {
            text,
            path,
            component,
        })
    }
}

/// The leaf a key names in a scenario table.
fn leaf<'a>(t: &'a toml::Table, path: &[String]) -> Option<&'a toml::Value> {
    let (last, tables) = path.split_last()?;
    let mut cur = t;
    for p in tables {
        cur = cur.get(p)?.as_table()?;
    }
    cur.get(last)
}

/// A number as TOML: an integer where the base has one.
fn number(v: f64, integer: bool, key: &str) -> Result<toml::Value, CampaignError> {
    if !integer {
        return Ok(toml::Value::Float(v));
    }
    let r = v.round();
    if r.is_finite() && r.abs() < 9.0e15 {
        Ok(toml::Value::Integer(r as i64))
    } else {
        Err(key_err(key, format!("{v} is not an integer")))
    }
}

/// One settable number: a key (component) and whether the scenario wants an integer.
#[derive(Clone, Debug)]
struct Target {
    key: KeyPath,
    integer: bool,
    /// The base scenario's value, when it has one.
    base: Option<f64>,
}

impl Target {
    /// Set this number in a scenario table (creating missing tables).
    fn set(&self, t: &mut toml::Table, v: f64) -> Result<(), CampaignError> {
        let k = &self.key;
        let (last, tables) = k.path.split_last().expect("parsed keys have two parts");
        let mut cur = t;
        for p in tables {
            cur = cur
                .entry(p.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| key_err(&k.text, format!("{p} is not a table")))?;
        }
        let value = number(v, self.integer, &k.text)?;
        match k.component {
            None => {
                cur.insert(last.clone(), value);
            }
            Some(i) => {
                let arr = cur
                    .get_mut(last)
                    .and_then(toml::Value::as_array_mut)
                    .ok_or_else(|| key_err(&k.text, "not a vector in the base scenario"))?;
                let n = arr.len();
                *arr.get_mut(i).ok_or_else(|| {
                    key_err(
                        &k.text,
                        format!("component {i} out of range (the vector has {n})"),
                    )
                })? = value;
            }
        }
        Ok(())
    }
}

/// One grid axis: its keys (all set to the same value) and values.
#[derive(Clone, Debug)]
struct GridAxis {
    targets: Vec<Target>,
    values: Vec<f64>,
}

/// One dispersed number.
#[derive(Clone, Debug)]
struct Dispersion {
    target: Target,
    dist: Dist,
    mean: f64,
    sigma: f64,
    min: f64,
    max: f64,
    relative: bool,
}

/// A uniform double in [0, 1) from the top 53 bits.
fn unit(rng: &mut ChaCha20Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform double in (0, 1).
fn open_unit(rng: &mut ChaCha20Rng) -> f64 {
    ((rng.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal draw (Box-Muller, cosine branch; two words per draw).
fn std_normal(rng: &mut ChaCha20Rng) -> f64 {
    let (u1, u2) = (open_unit(rng), unit(rng));
    libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * std::f64::consts::PI * u2)
}

/// Phi(z), the standard normal CDF.
fn phi(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Runs whose whole scenario [`Campaign::load`] builds before the campaign starts (about 3 s
/// here); a larger campaign's are sampled evenly.
pub const CHECKED_RUNS: u64 = 10_000;

/// Rejection draws of a truncated normal before giving up (the file is refused at load when
/// the interval holds less than [`MIN_TRUNCATED_MASS`], so this is never reached in practice:
/// the chance is below (1 - 1e-3)^1e6).
const MAX_REJECTIONS: u32 = 1_000_000;
/// Smallest normal probability mass a truncation interval may hold.
const MIN_TRUNCATED_MASS: f64 = 1e-3;

impl Dispersion {
    fn draw(&self, rng: &mut ChaCha20Rng) -> Result<f64, CampaignError> {
        let x = match self.dist {
            Dist::Uniform => self.min + (self.max - self.min) * unit(rng),
            Dist::Normal => self.mean + self.sigma * std_normal(rng),
            Dist::TruncatedNormal => {
                let mut tries = 0;
                loop {
                    let x = self.mean + self.sigma * std_normal(rng);
                    if (self.min..=self.max).contains(&x) {
                        break x;
                    }
                    tries += 1;
                    if tries >= MAX_REJECTIONS {
                        return Err(key_err(
                            &self.target.key.text,
                            "truncated normal: no draw inside [min, max]",
                        ));
                    }
                }
            }
            Dist::LogUniform => {
                let (a, b) = (libm::log(self.min), libm::log(self.max));
                libm::exp(a + (b - a) * unit(rng))
            }
        };
        Ok(if self.relative {
            x * self.target.base.unwrap_or(1.0)
        } else {
            x
        })
    }

    /// The bounds a value can take, for bounded distributions.
    fn bounds(&self) -> Option<[f64; 2]> {
        let s = |v: f64| {
            if self.relative {
                v * self.target.base.unwrap_or(1.0)
            } else {
                v
            }
        };
        match self.dist {
            Dist::Normal => None,
            _ => Some([s(self.min), s(self.max)]),
        }
    }
}

/// What the campaign's results record of it (stored in each output folder, so that `merge`
/// and the summary need only the folders).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// Campaign name.
    pub name: String,
    /// SHA-256 of the campaign file's text and the resolved base scenario.
    pub fingerprint: String,
    /// The campaign file as given on the command line (for the rerun commands).
    pub file: String,
    /// Runs per grid cell.
    pub runs_per_cell: u64,
    /// Total runs (`runs_per_cell` x cells).
    pub total: u64,
    /// Campaign seed.
    pub seed: u64,
    /// Grid axes: (column names, values).
    pub grid: Vec<(Vec<String>, Vec<f64>)>,
    /// Columns of the dispersed values, in order.
    pub dispersed: Vec<String>,
    /// Full folders for the k worst runs.
    pub retain_worst: usize,
    /// Full folders for every run that missed TABLE 1 or failed.
    pub retain_failing: bool,
    /// The requirements table the runs are judged against (the base scenario's mode).
    #[serde(default = "table1_name")]
    pub requirements: String,
}

/// `Meta::requirements` of campaign folders written before the as-flown mode.
fn table1_name() -> String {
    dfac::report::table1::Requirements::Table1
        .name()
        .to_string()
}

/// One run of the campaign.
#[derive(Clone, Debug)]
pub struct Case {
    /// Its index.
    pub index: u64,
    /// Its grid cell (0 without a grid).
    pub cell: usize,
    /// Its `run.seed`.
    pub seed: u64,
    /// The grid and dispersed values, by column name.
    pub params: Vec<(String, f64)>,
    /// The scenario to run.
    pub scenario: Scenario,
}

/// A loaded, checked campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// What the results record of it.
    pub meta: Meta,
    /// Seeds per run.
    pub seeds: SeedPolicy,
    /// Fault injection.
    pub inject: Inject,
    /// The base scenario (with the campaign's duration).
    pub base: Scenario,
    base_table: toml::Table,
    grid: Vec<GridAxis>,
    dispersions: Vec<Dispersion>,
    /// The campaign file's text.
    pub text: String,
}

/// The TOML table of a resolved scenario.
fn table_of(s: &Scenario) -> toml::Table {
    s.to_toml()
        .parse::<toml::Table>()
        .expect("a resolved scenario parses")
}

/// Load a scenario table as any scenario file is loaded.
fn load_table(
    t: &toml::Table,
    context: impl FnOnce() -> String,
) -> Result<Scenario, CampaignError> {
    let text = toml::to_string(t).expect("a TOML table serialises");
    Scenario::load(Some((&text, "campaign scenario")), &Overrides::default()).map_err(|source| {
        CampaignError::Scenario {
            context: context(),
            source,
        }
    })
}

impl Campaign {
    /// Load the campaign file at `path` (its text `text`; a base scenario file it names is
    /// read relative to the campaign file's folder) and check it: every key against the
    /// scenario schema, every distinct value a run can get on its own (each grid value, each
    /// bounded dispersion's bounds, each normal dispersion's smallest and largest draw over
    /// all runs), and whole run scenarios: all of them up to [`CHECKED_RUNS`] runs, else that
    /// many spread evenly over the indices (first and last included). Beyond that, values
    /// accepted on their own but not together (the triangle inequality of dispersed inertias)
    /// are found when their run is built, and that run is recorded as an error (exit 2).
    /// Building all of 10^7 runs' scenarios took 53 minutes; the draws alone take seconds. A
    /// termination request stops the checks at once ([`CampaignError::Stopped`]).
    pub fn load(path: &Path, text: &str) -> Result<Self, CampaignError> {
        let c = Self::parse(path, text)?;
        c.check_draws()?;
        let total = c.meta.total;
        let n = total.min(CHECKED_RUNS);
        for k in 0..n {
            if let Some(i) = dfac_ipc::process::termination() {
                return Err(CampaignError::Stopped(i));
            }
            // k = 0 and k = n - 1 give the first and the last index.
            let i = if n > 1 { k * (total - 1) / (n - 1) } else { 0 };
            c.case(i)?;
        }
        Ok(c)
    }

    /// Every normal (unbounded) dispersion's smallest and largest draw over all runs, each
    /// loaded once in the base scenario (the draws replay [`Campaign::case`]'s order).
    fn check_draws(&self) -> Result<(), CampaignError> {
        if !self.dispersions.iter().any(|d| d.dist == Dist::Normal) {
            return Ok(());
        }
        let n = self.dispersions.len();
        let mut lo = vec![(f64::INFINITY, 0u64); n];
        let mut hi = vec![(f64::NEG_INFINITY, 0u64); n];
        for index in 0..self.meta.total {
            if index % 65_536 == 0 {
                if let Some(i) = dfac_ipc::process::termination() {
                    return Err(CampaignError::Stopped(i));
                }
            }
            let mut rng = ChaCha20Rng::seed_from_u64(self.meta.seed);
            rng.set_stream(index);
            let _seed = rng.next_u64();
            for (k, d) in self.dispersions.iter().enumerate() {
                let v = d.draw(&mut rng)?;
                let v = if d.target.integer { v.round() } else { v };
                if v < lo[k].0 {
                    lo[k] = (v, index);
                }
                if v > hi[k].0 {
                    hi[k] = (v, index);
                }
            }
        }
        for (k, d) in self.dispersions.iter().enumerate() {
            if d.dist != Dist::Normal {
                continue;
            }
            for (which, (v, i)) in [("smallest", lo[k]), ("largest", hi[k])] {
                let mut t = self.base_table.clone();
                d.target.set(&mut t, v)?;
                load_table(&t, || {
                    format!(
                        "run {i}: dispersion {} = {v} (its {which} draw)",
                        d.target.key.text
                    )
                })?;
            }
        }
        Ok(())
    }

    /// [`Campaign::load`] without building every run's scenario (for `rerun`, which needs one).
    pub fn parse(path: &Path, text: &str) -> Result<Self, CampaignError> {
        Self::parse_with(path, text, None)
    }

    /// The campaign a campaign folder records: its `campaign.toml` (`text`, at `path`) over
    /// the resolved base scenario it keeps (`base`, `base-scenario.toml`), not over the files
    /// they came from (for `merge`, which checks what a folder claims against it).
    pub fn from_folder(path: &Path, text: &str, base: &str) -> Result<Self, CampaignError> {
        Self::parse_with(path, text, Some(base))
    }

    fn parse_with(path: &Path, text: &str, base: Option<&str>) -> Result<Self, CampaignError> {
        let file = path.display().to_string();
        let value: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| CampaignError::File {
                    file: file.clone(),
                    key: "(syntax)".into(),
                    message: e.to_string().trim_end().to_string(),
                })?;
        let spec: FileSpec =
            serde_path_to_error::deserialize(toml::Value::Table(value)).map_err(|e| {
                CampaignError::File {
                    file: file.clone(),
                    key: e.path().to_string(),
                    message: e.inner().to_string(),
                }
            })?;
        let h = &spec.campaign;
        if h.name.is_empty()
            || !h
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(key_err(
                "campaign.name",
                format!(
                    "{:?}: must be non-empty ASCII letters, digits, '-', '_' or '.'",
                    h.name
                ),
            ));
        }
        if !(1..=10_000_000).contains(&h.runs) {
            return Err(key_err(
                "campaign.runs",
                format!("{}: must be in [1, 10000000]", h.runs),
            ));
        }
        // Base scenario: the embedded default or a file, with the campaign's duration.
        let base_text = match (&h.scenario, base) {
            (_, Some(b)) => Some((b.to_string(), "base-scenario.toml".to_string())),
            (Some(s), None) => {
                let p = path.parent().unwrap_or(Path::new("")).join(s);
                let t = dfac::results::read_input(&p, dfac::results::MAX_INPUT_BYTES, false)
                    .map_err(|source| CampaignError::Read {
                        path: p.display().to_string(),
                        source,
                    })?;
                Some((t, p.display().to_string()))
            }
            (None, None) => None,
        };
        let base = Scenario::load(
            base_text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
            &Overrides {
                duration_s: h.duration_s,
                ..Default::default()
            },
        )
        .map_err(|source| CampaignError::Scenario {
            context: match (&h.duration_s, &base_text) {
                (Some(d), _) => format!("base scenario with campaign.duration_s = {d}"),
                (None, Some((_, n))) => format!("base scenario {n}"),
                (None, None) => "base scenario".into(),
            },
            source,
        })?;
        let base_table = table_of(&base);
        // Every number set, by canonical key of one component: a key set twice, whatever the
        // spelling (a whole vector and one of its components, `[1]` and `[01]`), is refused.
        let mut seen: Vec<(String, String)> = Vec::new();
        let mut targets = |key: &str| -> Result<Vec<Target>, CampaignError> {
            let k = KeyPath::parse(key)?;
            if k.path == ["run", "seed"] {
                return Err(key_err(
                    key,
                    "the run seed is set by campaign.seeds (\"dispersed\" or \"base\"), not dispersed",
                ));
            }
            let text = k.text.clone();
            let ts = expand(&base_table, probe(&base_table, k)?, &text)?;
            for t in &ts {
                if let Some((_, first)) = seen.iter().find(|(c, _)| *c == t.key.text) {
                    return Err(key_err(
                        key,
                        format!(
                            "sets {} again (already set as {first}, by another grid axis or \
                             dispersion)",
                            t.key.text
                        ),
                    ));
                }
                seen.push((t.key.text.clone(), key.to_string()));
            }
            Ok(ts)
        };
        let mut grid = Vec::new();
        for (a, g) in spec.grid.iter().enumerate() {
            let keys: Vec<String> = match (&g.key, &g.keys) {
                (Some(k), None) => vec![k.clone()],
                (None, Some(ks)) if !ks.is_empty() => ks.clone(),
                _ => {
                    return Err(key_err(
                        format!("grid[{a}]"),
                        "give key = \"...\" or keys = [\"...\", ...]",
                    ))
                }
            };
            if g.values.is_empty() || g.values.iter().any(|v| !v.is_finite()) {
                return Err(key_err(
                    format!("grid[{a}].values"),
                    "must be a non-empty list of finite numbers",
                ));
            }
            let targets = keys
                .iter()
                .map(|k| targets(k))
                .collect::<Result<Vec<Vec<Target>>, _>>()?
                .into_iter()
                .flatten()
                .collect::<Vec<_>>();
            for v in &g.values {
                // A fraction on an integer key would run rounded while recorded as given.
                if let Some(t) = targets.iter().find(|t| t.integer && v.fract() != 0.0) {
                    return Err(key_err(
                        format!("grid[{a}].values"),
                        format!("{v}: {} takes integers only", t.key.text),
                    ));
                }
                let mut t = base_table.clone();
                for tg in &targets {
                    tg.set(&mut t, *v)?;
                }
                load_table(&t, || format!("grid[{a}] value {v}"))?;
            }
            grid.push(GridAxis {
                targets,
                values: g.values.clone(),
            });
        }
        let mut dispersions = Vec::new();
        for (n, d) in spec.dispersion.iter().enumerate() {
            for tg in targets(&d.key)? {
                let disp = dispersion(n, d, tg)?;
                if let Some(bounds) = disp.bounds() {
                    for (b, v) in ["min", "max"].iter().zip(bounds) {
                        let mut t = base_table.clone();
                        disp.target.set(&mut t, v)?;
                        load_table(&t, || {
                            format!("dispersion {} at its {b} ({v})", disp.target.key.text)
                        })?;
                    }
                }
                dispersions.push(disp);
            }
        }
        let cells: u64 = grid.iter().map(|g| g.values.len() as u64).product();
        let total = h
            .runs
            .checked_mul(cells)
            .filter(|t| *t <= 10_000_000)
            .ok_or_else(|| {
                key_err(
                    "campaign.runs",
                    format!(
                        "{} runs x {cells} grid cells: more than 10000000 runs",
                        h.runs
                    ),
                )
            })?;
        let mut hasher = Sha256::new();
        hasher.update(text.as_bytes());
        hasher.update([0]);
        hasher.update(base.to_toml().as_bytes());
        let fingerprint: String = hasher.finalize().iter().fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        });
        let meta = Meta {
            name: h.name.clone(),
            fingerprint,
            file,
            runs_per_cell: h.runs,
            total,
            seed: h.seed,
            grid: grid
                .iter()
                .map(|g| {
                    (
                        g.targets.iter().map(|t| t.key.text.clone()).collect(),
                        g.values.clone(),
                    )
                })
                .collect(),
            dispersed: dispersions
                .iter()
                .map(|d| d.target.key.text.clone())
                .collect(),
            retain_worst: h.retain_worst,
            retain_failing: h.retain_failing,
            requirements: base.run.mode.requirements().name().to_string(),
        };
        Ok(Self {
            meta,
            seeds: h.seeds,
            inject: spec.inject,
            base,
            base_table,
            grid,
            dispersions,
            text: text.to_string(),
        })
    }

    /// Number of grid cells (1 without a grid).
    pub fn cells(&self) -> usize {
        self.grid.iter().map(|g| g.values.len()).product()
    }

    /// The grid values of cell `cell`, one per axis (first axis slowest).
    pub fn cell_values(&self, cell: usize) -> Vec<f64> {
        cell_values(&self.meta, cell)
    }

    /// Run `index`: its cell (`index % cells`, so the cells fill evenly), its draws and
    /// scenario.
    pub fn case(&self, index: u64) -> Result<Case, CampaignError> {
        if index >= self.meta.total {
            return Err(key_err(
                "--index",
                format!("{index}: the campaign has runs 0..{}", self.meta.total),
            ));
        }
        let cell = (index % self.cells() as u64) as usize;
        let mut t = self.base_table.clone();
        let mut params = Vec::new();
        let mut rng = ChaCha20Rng::seed_from_u64(self.meta.seed);
        rng.set_stream(index);
        // The seed word is drawn whatever the policy, so the dispersions' draws do not
        // depend on it.
        let drawn_seed = rng.next_u64() >> 1;
        let seed = match self.seeds {
            SeedPolicy::Dispersed => drawn_seed,
            SeedPolicy::Base => self.base.run.seed,
        };
        if let Some(run) = t.get_mut("run").and_then(toml::Value::as_table_mut) {
            run.insert("seed".into(), toml::Value::Integer(seed as i64));
        }
        for (axis, v) in self.grid.iter().zip(self.cell_values(cell)) {
            for tg in &axis.targets {
                tg.set(&mut t, v)?;
                params.push((tg.key.text.clone(), v));
            }
        }
        for d in &self.dispersions {
            let v = d.draw(&mut rng)?;
            // What the scenario gets (an integer key is rounded), recorded as such.
            let v = if d.target.integer { v.round() } else { v };
            d.target.set(&mut t, v)?;
            params.push((d.target.key.text.clone(), v));
        }
        let scenario = load_table(&t, || format!("run {index}"))?;
        Ok(Case {
            index,
            cell,
            seed,
            params,
            scenario,
        })
    }
}

/// The grid values of cell `cell` (first axis slowest).
pub fn cell_values(meta: &Meta, cell: usize) -> Vec<f64> {
    let mut rest = cell;
    let mut out = vec![0.0; meta.grid.len()];
    for (k, (_, values)) in meta.grid.iter().enumerate().rev() {
        out[k] = values[rest % values.len()];
        rest /= values.len();
    }
    out
}

/// Check a key against the schema: the base's number (or vector component), or, for a key the
/// resolved base leaves out (an optional value), a probe load with it set.
fn probe(base: &toml::Table, key: KeyPath) -> Result<Target, CampaignError> {
    match leaf(base, &key.path) {
        Some(toml::Value::Float(f)) if key.component.is_none() => Ok(Target {
            key,
            integer: false,
            base: Some(*f),
        }),
        Some(toml::Value::Integer(i)) if key.component.is_none() => Ok(Target {
            key,
            integer: true,
            base: Some(*i as f64),
        }),
        Some(toml::Value::Array(a)) => {
            let pick = |v: &toml::Value| match v {
                toml::Value::Float(f) => Some((*f, false)),
                toml::Value::Integer(i) => Some((*i as f64, true)),
                _ => None,
            };
            match key.component {
                Some(k) => {
                    let v = a.get(k).ok_or_else(|| {
                        key_err(
                            &key.text,
                            format!("component {k} out of range (the vector has {})", a.len()),
                        )
                    })?;
                    let (b, integer) = pick(v).ok_or_else(|| key_err(&key.text, "not a number"))?;
                    Ok(Target {
                        key,
                        integer,
                        base: Some(b),
                    })
                }
                // A whole vector: expanded per component by `expand`.
                None => Ok(Target {
                    key,
                    integer: false,
                    base: None,
                }),
            }
        }
        Some(v) => Err(key_err(
            &key.text,
            format!("a {} in the scenario, not a number", v.type_str()),
        )),
        None => {
            if key.component.is_some() {
                return Err(key_err(&key.text, "not a vector of the base scenario"));
            }
            // Unknown, or optional and unset: the scenario loader decides, with its own error.
            let t = Target {
                key,
                integer: false,
                base: None,
            };
            let mut table = base.clone();
            t.set(&mut table, 1.0)?;
            match Scenario::load(
                Some((
                    &toml::to_string(&table).expect("serialises"),
                    "campaign scenario",
                )),
                &Overrides::default(),
            ) {
                Err(e @ ScenarioError::Schema { .. }) => Err(CampaignError::Scenario {
                    context: format!("key {}", t.key.text),
                    source: e,
                }),
                // Known (a range error at the probe value is checked with the real values).
                _ => Ok(t),
            }
        }
    }
}

/// A whole-vector key as its components; a scalar key or one component as itself.
fn expand(base: &toml::Table, t: Target, text: &str) -> Result<Vec<Target>, CampaignError> {
    if t.key.component.is_some() {
        return Ok(vec![t]);
    }
    match leaf(base, &t.key.path) {
        Some(toml::Value::Array(a)) => (0..a.len())
            .map(|k| {
                let kp = KeyPath::parse(&format!("{text}[{k}]"))?;
                probe(base, kp)
            })
            .collect(),
        _ => Ok(vec![t]),
    }
}

/// A dispersion's parameters, checked.
fn dispersion(n: usize, d: &DispersionSpec, target: Target) -> Result<Dispersion, CampaignError> {
    let at = |p: &str| format!("dispersion[{n}].{p} ({})", d.key);
    let need = |p: &str, v: Option<f64>| -> Result<f64, CampaignError> {
        match v {
            Some(x) if x.is_finite() => Ok(x),
            Some(x) => Err(key_err(at(p), format!("{x}: must be finite"))),
            None => Err(key_err(at(p), format!("required by dist = {:?}", d.dist))),
        }
    };
    let unused = |p: &str, v: Option<f64>| -> Result<(), CampaignError> {
        match v {
            Some(_) => Err(key_err(
                at(p),
                format!("not a parameter of dist = {:?}", d.dist),
            )),
            None => Ok(()),
        }
    };
    let default_mean = if d.relative { Some(1.0) } else { target.base };
    if d.relative && target.base.is_none() {
        return Err(key_err(
            at("relative"),
            "the base scenario has no value of this key to scale",
        ));
    }
    let (mut mean, mut sigma, mut min, mut max) = (0.0, 0.0, 0.0, 0.0);
    match d.dist {
        Dist::Uniform | Dist::LogUniform => {
            unused("mean", d.mean)?;
            unused("sigma", d.sigma)?;
            min = need("min", d.min)?;
            max = need("max", d.max)?;
        }
        Dist::Normal | Dist::TruncatedNormal => {
            mean = need("mean", d.mean.or(default_mean))?;
            sigma = need("sigma", d.sigma)?;
            if sigma <= 0.0 {
                return Err(key_err(at("sigma"), format!("{sigma}: must be > 0")));
            }
            if d.dist == Dist::TruncatedNormal {
                min = need("min", d.min)?;
                max = need("max", d.max)?;
            } else {
                unused("min", d.min)?;
                unused("max", d.max)?;
            }
        }
    }
    if d.dist != Dist::Normal && min >= max {
        return Err(key_err(
            at("min"),
            format!("{min}: must be below max ({max})"),
        ));
    }
    if d.dist == Dist::LogUniform && min <= 0.0 {
        return Err(key_err(
            at("min"),
            format!("{min}: must be > 0 (log-uniform)"),
        ));
    }
    if d.dist == Dist::TruncatedNormal {
        let mass = phi((max - mean) / sigma) - phi((min - mean) / sigma);
        if mass < MIN_TRUNCATED_MASS {
            return Err(key_err(
                at("min"),
                format!("[{min}, {max}] holds {mass:.2e} of Normal({mean}, {sigma}): at least {MIN_TRUNCATED_MASS} needed"),
            ));
        }
    }
    Ok(Dispersion {
        target,
        dist: d.dist,
        mean,
        sigma,
        min,
        max,
        relative: d.relative,
    })
}

/// The campaign file at `path`, loaded and checked ([`Campaign::load`]; `all`: build every
/// run's scenario too).
pub fn load_file(path: &Path, all: bool) -> anyhow::Result<Campaign> {
    let text = dfac::results::read_to_string(path).map_err(|e| {
        anyhow::Error::new(e).context(format!("reading campaign {}", path.display()))
    })?;
    let c = if all {
        Campaign::load(path, &text)
    } else {
        Campaign::parse(path, &text)
    };
    c.map_err(|e| match e {
        CampaignError::Stopped(_) => anyhow::Error::new(e),
        e => anyhow::Error::new(e).context("invalid campaign"),
    })
}

/// The folder a path's relative names are resolved against.
pub fn folder_of(path: &Path) -> PathBuf {
    path.parent().map(Path::to_path_buf).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Campaign, CampaignError> {
        Campaign::load(Path::new("test.toml"), text)
    }

    const HEAD: &str = "[campaign]\nname = \"t\"\nruns = 4\nseed = 7\nduration_s = 600.0\n";

    #[test]
    fn draws_are_a_function_of_the_file_and_the_index() {
        let text = format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.spacecraft.mass_kg\"\ndist = \"normal\"\nsigma = 5.0\n\
             [[dispersion]]\nkey = \"plant.mta.scale_factors\"\ndist = \"uniform\"\nmin = 0.98\nmax = 1.02\n"
        );
        let a = load(&text).unwrap();
        let b = load(&text).unwrap();
        // Out of order, and again: the same scenario for the same index.
        for i in [3, 0, 2, 1, 3] {
            assert_eq!(a.case(i).unwrap().scenario, b.case(i).unwrap().scenario);
        }
        let c0 = a.case(0).unwrap();
        let c1 = a.case(1).unwrap();
        assert_ne!(c0.scenario.run.seed, c1.scenario.run.seed);
        assert_ne!(
            c0.scenario.plant.spacecraft.mass_kg,
            c1.scenario.plant.spacecraft.mass_kg
        );
        // 1 mass + 8 MTA scale factors.
        assert_eq!(c0.params.len(), 9, "{:?}", c0.params);
        assert_eq!(c0.seed, c0.scenario.run.seed);
        assert!(c0
            .params
            .iter()
            .any(|(k, _)| k == "plant.mta.scale_factors[7]"));
        assert_eq!(a.meta.total, 4);
        assert_eq!(a.meta.fingerprint, b.meta.fingerprint);
    }

    /// The stream layout is part of the file format: run 0's draws of this file are pinned
    /// (the same bits on every machine; a change here makes old campaigns unreproducible).
    #[test]
    fn run_zero_draws_are_pinned() {
        let text = format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.spacecraft.mass_kg\"\ndist = \"normal\"\nsigma = 5.0\n\
             [[dispersion]]\nkey = \"plant.ita.scale_factor\"\ndist = \"truncated_normal\"\nmean = 0.98\nsigma = 0.01\nmin = 0.97\nmax = 0.99\n\
             [[dispersion]]\nkey = \"plant.ita.time_constant_s\"\ndist = \"log_uniform\"\nmin = 0.01\nmax = 0.1\n\
             [[dispersion]]\nkey = \"plant.mta.misalignment_deg\"\ndist = \"uniform\"\nmin = 0.0\nmax = 1.0\n"
        );
        let k = load(&text).unwrap().case(0).unwrap();
        assert_eq!(k.seed, 215_233_092_991_132_300);
        let want = [
            1065.836619607098,
            0.986301618362716,
            0.025698593132151865,
            0.49067109280768395,
        ];
        for ((key, got), want) in k.params.iter().zip(want) {
            assert_eq!(got.to_bits(), f64::to_bits(want), "{key}: {got}");
        }
    }

    #[test]
    fn grid_cells_cover_the_product() {
        let text = format!(
            "{HEAD}[[grid]]\nkey = \"plant.orbit.altitude_km\"\nvalues = [240, 260]\n\
             [[grid]]\nkeys = [\"plant.atmosphere.f107_daily\", \"plant.atmosphere.f107_81day\"]\nvalues = [70, 150, 250]\n"
        );
        let c = load(&text).unwrap();
        assert_eq!((c.cells(), c.meta.total), (6, 24));
        let k = c.case(5).unwrap();
        assert_eq!(k.cell, 5);
        assert_eq!(k.scenario.plant.orbit.altitude_km, 260.0);
        let a = k.scenario.plant.atmosphere.activity();
        assert_eq!((a.f107_daily, a.f107_81day), (250.0, 250.0));
    }

    #[test]
    fn unknown_keys_and_out_of_range_values_are_named() {
        let e = load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.spacecraft.colour\"\ndist = \"uniform\"\nmin = 1.0\nmax = 2.0\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("plant.spacecraft") && e.contains("colour"),
            "{e}"
        );
        let e = load(&format!(
            "{HEAD}[[grid]]\nkey = \"plant.orbit.altitude_km\"\nvalues = [250, 120]\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("plant.orbit.altitude_km") && e.contains("120"),
            "{e}"
        );
        let e = load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.orbit.altitude_km\"\ndist = \"uniform\"\nmin = 100.0\nmax = 300.0\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("plant.orbit.altitude_km") && e.contains("100"),
            "{e}"
        );
        let e = load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.mta.scale_factors[9]\"\ndist = \"normal\"\nsigma = 0.1\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("plant.mta.scale_factors[9]") && e.contains("out of range"),
            "{e}"
        );
        let e = load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.spacecraft.mass_kg\"\ndist = \"normal\"\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("dispersion[0].sigma") && e.contains("required"),
            "{e}"
        );
        let e = load("[campaign]\nname = \"t\"\nruns = 1\nseed = 1\nworkers = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("campaign") && e.contains("workers"), "{e}");
        // An optional key the resolved default leaves out is a known key.
        load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.atmosphere.f107_daily\"\ndist = \"uniform\"\nmin = 100.0\nmax = 200.0\n"
        ))
        .unwrap();
    }

    #[test]
    fn a_key_set_twice_under_another_spelling_is_refused() {
        for (a, b, v) in [
            // A whole vector (every component) and one component of it.
            ("plant.mta.scale_factors", "plant.mta.scale_factors[3]", 1.0),
            ("plant.mta.scale_factors[3]", "plant.mta.scale_factors", 1.0),
            // One component under two spellings of its index.
            (
                "plant.spacecraft.inertia_kgm2[1]",
                "plant.spacecraft.inertia_kgm2[01]",
                2830.0,
            ),
        ] {
            let (lo, hi) = (v * 0.999, v * 1.001);
            // As a grid axis and a dispersion, as two dispersions, in one grid axis.
            for text in [
                format!(
                    "{HEAD}[[grid]]\nkey = \"{a}\"\nvalues = [{v}]\n\
                     [[dispersion]]\nkey = \"{b}\"\ndist = \"uniform\"\nmin = {lo}\nmax = {hi}\n"
                ),
                format!(
                    "{HEAD}[[dispersion]]\nkey = \"{a}\"\ndist = \"uniform\"\nmin = {lo}\nmax = {hi}\n\
                     [[dispersion]]\nkey = \"{b}\"\ndist = \"uniform\"\nmin = {lo}\nmax = {hi}\n"
                ),
                format!("{HEAD}[[grid]]\nkeys = [\"{a}\", \"{b}\"]\nvalues = [{v}]\n"),
            ] {
                let e = match load(&text) {
                    Ok(_) => panic!("{a} and {b} accepted:\n{text}"),
                    Err(e) => e.to_string(),
                };
                assert!(e.contains("again") && e.contains(b), "{e}");
            }
        }
        // The canonical spelling is what the results record.
        let c = load(&format!(
            "{HEAD}[[dispersion]]\nkey = \"plant.spacecraft.inertia_kgm2[01]\"\ndist = \"uniform\"\nmin = 2823.9\nmax = 2830.0\n"
        ))
        .unwrap();
        assert_eq!(c.meta.dispersed, ["plant.spacecraft.inertia_kgm2[1]"]);
    }

    #[test]
    fn fractional_grid_values_on_an_integer_key_are_refused() {
        let e = match load(&format!(
            "{HEAD}[[grid]]\nkey = \"plant.gravity.degree\"\nvalues = [10.4, 10.6]\n"
        )) {
            Ok(_) => panic!("10.4 accepted for an integer key"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains("10.4") && e.contains("plant.gravity.degree") && e.contains("integers"),
            "{e}"
        );
        // Whole values of an integer key run and are recorded as given.
        let c = load(&format!(
            "{HEAD}[[grid]]\nkey = \"plant.gravity.degree\"\nvalues = [10.0, 11]\n"
        ))
        .unwrap();
        assert_eq!(c.case(1).unwrap().scenario.plant.gravity.degree, 11);
        assert_eq!(
            c.case(1).unwrap().params,
            [("plant.gravity.degree".into(), 11.0)]
        );
    }

    #[test]
    fn the_example_campaigns_load() {
        for (name, text) in [
            (
                "dispersions",
                include_str!("../../campaigns/dispersions.toml"),
            ),
            ("envelope", include_str!("../../campaigns/envelope.toml")),
        ] {
            let c = Campaign::load(Path::new(name), text).unwrap();
            assert_eq!(c.meta.name, name);
        }
        let e = Campaign::load(
            Path::new("envelope"),
            include_str!("../../campaigns/envelope.toml"),
        )
        .unwrap();
        assert_eq!((e.cells(), e.meta.total), (35, 70));
    }

    #[test]
    fn samplers_stay_in_their_support() {
        let mut rng = ChaCha20Rng::seed_from_u64(1);
        let d = |dist, mean, sigma, min, max| Dispersion {
            target: Target {
                key: KeyPath::parse("a.b").unwrap(),
                integer: false,
                base: Some(1.0),
            },
            dist,
            mean,
            sigma,
            min,
            max,
            relative: false,
        };
        let tn = d(Dist::TruncatedNormal, 0.0, 1.0, -0.5, 2.0);
        let lu = d(Dist::LogUniform, 0.0, 0.0, 1e-3, 1e3);
        let (mut sum, mut sum2) = (0.0, 0.0);
        let n = d(Dist::Normal, 3.0, 2.0, 0.0, 0.0);
        for _ in 0..20_000 {
            let x = tn.draw(&mut rng).unwrap();
            assert!((-0.5..=2.0).contains(&x));
            let y = lu.draw(&mut rng).unwrap();
            assert!((1e-3..=1e3).contains(&y));
            let z = n.draw(&mut rng).unwrap();
            sum += z;
            sum2 += z * z;
        }
        let mean = sum / 20_000.0;
        let var = sum2 / 20_000.0 - mean * mean;
        assert!(
            (mean - 3.0).abs() < 0.05 && (var - 4.0).abs() < 0.15,
            "{mean} {var}"
        );
    }
}
