//! Every numeric key the scenario accepts, at both ends of what it accepts, either runs
//! finite or is refused (issue 21): no accepted value makes the fine model or the DFAC go
//! silently wrong.
//!
//! The keys are not listed by hand: the test walks every number of the resolved default
//! scenario (vector components one by one), so a key added later is covered as soon as it is
//! in `scenarios/default.toml`; only the optional keys the default leaves unset (the explicit
//! solar activity) are named here. Each key's accepted range is found from the validation
//! itself (the scenario is loaded with the key set): the smallest and largest accepted of a
//! ladder of values (0 and +-1-2-5 x 10^k from 10^-12 to 10^15, and the base), each refined
//! towards the first refused value by bisection. Each end then runs the closed loop for
//! [`DURATION_S`] in both attitude modes (MTA design and as flown), with the other keys at
//! their defaults, and so do the combinations the probe used (mass with areas, altitude with
//! activity). A run must complete with a finite state every frame or end at the re-entry
//! floor (its own outcome); a non-finite state, a panic or any other error fails the test,
//! naming the key and the value.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use dfac::runner::{closed_loop, RunOptions};
use dfac::scenario::{Overrides, Scenario, Spacecraft};

/// Simulated time of each run at a bound, s: the acquisition's fast loops and the first
/// handover decisions (the most violent part of a run) and ten times the 59 s after which the
/// smallest accepted inertia used to give a NaN.
const DURATION_S: f64 = 600.0;

/// Optional keys the resolved default leaves out (their presets stand for them).
const OPTIONAL: [(&str, f64); 3] = [
    ("plant.atmosphere.f107_daily", 200.0),
    ("plant.atmosphere.f107_81day", 200.0),
    ("plant.atmosphere.ap", 27.0),
];

/// One number of the scenario: its table path, the component of a vector, whether TOML
/// wants an integer, its default. `Whole` stands for a whole vector scaled by one factor (the
/// number): its components move together, as the probe's `inertia_kgm2 = [0.001, ...]` did,
/// which no single component can (the principal moments' triangle inequality).
#[derive(Clone, Debug)]
struct Key {
    path: Vec<String>,
    component: Component,
    integer: bool,
    base: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Component {
    Scalar,
    One(usize),
    Whole,
}

impl Key {
    fn name(&self) -> String {
        // An entry of an array of tables (the panels) is written as the validation names it:
        // `plant.aero.panels[3].area_m2`.
        let mut p = String::new();
        for seg in &self.path {
            if seg.parse::<usize>().is_ok() {
                p.push_str(&format!("[{seg}]"));
            } else {
                if !p.is_empty() {
                    p.push('.');
                }
                p.push_str(seg);
            }
        }
        match self.component {
            Component::One(k) => format!("{p}[{k}]"),
            Component::Scalar => p,
            Component::Whole => format!("{p}[*] (scaled)"),
        }
    }
}

fn walk(t: &toml::Table, prefix: &mut Vec<String>, out: &mut Vec<Key>) {
    for (k, v) in t {
        prefix.push(k.clone());
        match v {
            toml::Value::Table(t) => walk(t, prefix, out),
            toml::Value::Integer(i) => out.push(Key {
                path: prefix.clone(),
                component: Component::Scalar,
                integer: true,
                base: *i as f64,
            }),
            toml::Value::Float(f) => out.push(Key {
                path: prefix.clone(),
                component: Component::Scalar,
                integer: false,
                base: *f,
            }),
            // An array of tables (the panels): each entry's numbers, the index in the path.
            toml::Value::Array(a) if a.iter().all(|x| x.is_table()) => {
                for (i, x) in a.iter().enumerate() {
                    prefix.push(i.to_string());
                    walk(x.as_table().unwrap(), prefix, out);
                    prefix.pop();
                }
            }
            toml::Value::Array(a) => {
                let mut floats = 0;
                for (c, x) in a.iter().enumerate() {
                    let (base, integer) = match x {
                        toml::Value::Integer(i) => (*i as f64, true),
                        toml::Value::Float(f) => (*f, false),
                        _ => continue,
                    };
                    floats += usize::from(!integer);
                    out.push(Key {
                        path: prefix.clone(),
                        component: Component::One(c),
                        integer,
                        base,
                    });
                }
                if floats > 1 && floats == a.len() {
                    out.push(Key {
                        path: prefix.clone(),
                        component: Component::Whole,
                        integer: false,
                        base: 1.0,
                    });
                }
            }
            _ => {}
        }
        prefix.pop();
    }
}

/// The resolved default as a TOML table.
fn resolved() -> toml::Table {
    Scenario::default_scenario().to_toml().parse().unwrap()
}

/// A user scenario setting `sets` (each key to its value) over the resolved default.
fn with(base: &toml::Table, sets: &[(&Key, f64)]) -> Option<String> {
    let mut t = base.clone();
    for (k, v) in sets {
        let value = if k.integer {
            if !(v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e18) {
                return None;
            }
            toml::Value::Integer(*v as i64)
        } else {
            toml::Value::Float(*v)
        };
        let (last, tables) = k.path.split_last().unwrap();
        let mut cur = &mut t;
        let mut segs = tables.iter().peekable();
        while let Some(p) = segs.next() {
            let v = cur
                .entry(p.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            // An index next: into the array of tables.
            cur = match segs.peek().and_then(|s| s.parse::<usize>().ok()) {
                Some(i) => {
                    segs.next();
                    v.as_array_mut().unwrap()[i].as_table_mut().unwrap()
                }
                None => v.as_table_mut().unwrap(),
            };
        }
        match k.component {
            Component::Scalar => {
                cur.insert(last.clone(), value);
            }
            Component::One(c) => {
                cur.get_mut(last).unwrap().as_array_mut().unwrap()[c] = value;
            }
            Component::Whole => {
                for x in cur.get_mut(last).unwrap().as_array_mut().unwrap() {
                    *x = toml::Value::Float(x.as_float().unwrap() * v);
                }
            }
        }
    }
    Some(toml::to_string(&t).unwrap())
}

fn load(text: &str, mode: Option<Spacecraft>) -> Option<Scenario> {
    Scenario::load(
        Some((text, "bounds")),
        &Overrides {
            duration_s: Some(DURATION_S),
            mode,
            ..Overrides::default()
        },
    )
    .ok()
}

/// Whether `key = v` (the rest at the default) is accepted.
fn accepted(base: &toml::Table, key: &Key, v: f64) -> bool {
    with(base, &[(key, v)]).is_some_and(|t| load(&t, None).is_some())
}

/// The smallest and largest accepted values of `key` (see the module's doc).
fn ends(base: &toml::Table, key: &Key) -> [f64; 2] {
    let mut ladder = vec![0.0, key.base];
    for e in -12..=15 {
        for m in [1.0, 2.0, 5.0] {
            let x = m * 10f64.powi(e);
            ladder.extend([x, -x]);
        }
    }
    ladder.sort_by(f64::total_cmp);
    ladder.dedup();
    let ok: Vec<bool> = ladder.iter().map(|v| accepted(base, key, *v)).collect();
    let lo_i = ok.iter().position(|&a| a).expect("the default is accepted");
    let hi_i = ok.iter().rposition(|&a| a).unwrap();
    // Towards the first refused value beyond each end.
    let refine = |mut good: f64, mut bad: f64| {
        for _ in 0..60 {
            let mid = if key.integer {
                ((good + bad) / 2.0).trunc()
            } else {
                good + (bad - good) / 2.0
            };
            if mid == good || mid == bad {
                break;
            }
            if accepted(base, key, mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        good
    };
    let lo = if lo_i > 0 {
        refine(ladder[lo_i], ladder[lo_i - 1])
    } else {
        ladder[lo_i]
    };
    let hi = if hi_i + 1 < ladder.len() {
        refine(ladder[hi_i], ladder[hi_i + 1])
    } else {
        ladder[hi_i]
    };
    [lo, hi]
}

/// What one run at a bound gave, as a failure message (None: finite to the end, or ended at
/// the re-entry floor, or refused).
fn fly(text: &str, mode: Spacecraft, what: &str) -> Option<String> {
    let scn = load(text, Some(mode))?;
    let dir = std::env::temp_dir().join(format!(
        "dfac-bounds-{}-{}",
        std::process::id(),
        RUN.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    let r = std::panic::catch_unwind(|| closed_loop(&scn, &opts));
    let _ = std::fs::remove_dir_all(&dir);
    match r {
        // Complete: finite every frame (the runner checks), and above the re-entry floor
        // throughout (a run that went on below it, through the Earth, is not a result).
        Ok(Ok(o)) => {
            let lowest = o
                .columns
                .altitude
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            let finite = o
                .columns
                .a
                .iter()
                .chain(&o.columns.q)
                .chain(&o.columns.omega_dot)
                .all(|c| c.iter().all(|x| x.is_finite()));
            (!(finite && lowest >= dfac_sim::REENTRY_FLOOR_KM * 1e3)).then(|| {
                format!(
                    "{what} ({}): completed with {} (lowest altitude {:.1} km)",
                    mode.name(),
                    if finite {
                        "a finite state"
                    } else {
                        "non-finite values"
                    },
                    lowest / 1e3
                )
            })
        }
        Ok(Err(e)) => {
            let reentry = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<dfac_sim::SimError>(),
                    Some(dfac_sim::SimError::Reentry { .. })
                )
            });
            (!reentry).then(|| format!("{what} ({}): {e:#}", mode.name()))
        }
        Err(_) => Some(format!("{what} ({}): panicked", mode.name())),
    }
}

static RUN: AtomicUsize = AtomicUsize::new(0);

#[test]
fn every_accepted_numeric_key_runs_finite_at_both_ends_or_is_refused() {
    // A minute on every core: not beside the tests that measure wall-clock timing.
    let _serial = super::common::wall_clock();
    let base = resolved();
    let mut keys = Vec::new();
    walk(&base, &mut Vec::new(), &mut keys);
    // The run seed and the report's analysis settings do not reach the dynamics.
    keys.retain(|k| {
        k.path[0] != "report" && k.name() != "run.seed" && k.name() != "run.duration_s"
    });
    for (name, v) in OPTIONAL {
        keys.push(Key {
            path: name.split('.').map(str::to_string).collect(),
            component: Component::Scalar,
            integer: false,
            base: v,
        });
    }
    assert!(keys.len() > 100, "only {} keys found", keys.len());
    let find = |name: &str| keys.iter().find(|k| k.name() == name).unwrap().clone();

    // Every key's ends, on as many threads as there are cores.
    let ends_of: Mutex<BTreeMap<String, [f64; 2]>> = Mutex::new(BTreeMap::new());
    let next = AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(k) = keys.get(i) else { break };
                let e = ends(&base, k);
                ends_of.lock().unwrap().insert(k.name(), e);
            });
        }
    });
    let ends_of = ends_of.into_inner().unwrap();

    // The runs: each end of each key, then the probe's combinations at their ends.
    let mut cases: Vec<(String, String)> = Vec::new();
    for k in &keys {
        for v in ends_of[&k.name()] {
            if v != k.base {
                let text = with(&base, &[(k, v)]).unwrap();
                cases.push((format!("{} = {v}", k.name()), text));
            }
        }
    }
    let e = |name: &str| ends_of[name];
    let mass = find("plant.spacecraft.mass_kg");
    // Every area: each panel's and the box model's (the probe's areas_m2, now theirs).
    let areas: Vec<Key> = keys
        .iter()
        .filter(|k| {
            k.component != Component::Whole
                && (k.name().ends_with(".area_m2")
                    || k.name().starts_with("plant.aero.box.areas_m2["))
        })
        .cloned()
        .collect();
    assert!(areas.len() > 3, "{} areas", areas.len());
    let alt = find("plant.orbit.altitude_km");
    let activity: Vec<Key> = OPTIONAL.iter().map(|(n, _)| find(n)).collect();
    for m in e(&mass.name()) {
        for a in 0..2 {
            let mut sets = vec![(&mass, m)];
            for k in &areas {
                sets.push((k, e(&k.name())[a]));
            }
            cases.push((
                format!("mass {m} kg with areas at their {}", ["min", "max"][a]),
                with(&base, &sets).unwrap(),
            ));
        }
    }
    for h in e(&alt.name()) {
        for a in 0..2 {
            let mut sets = vec![(&alt, h)];
            for k in &activity {
                sets.push((k, e(&k.name())[a]));
            }
            cases.push((
                format!("altitude {h} km with activity at its {}", ["min", "max"][a]),
                with(&base, &sets).unwrap(),
            ));
        }
        // And with the lightest spacecraft of the largest areas (the probe's 150 km, 1 kg,
        // 100 m^2: it went through the Earth).
        let mut sets = vec![(&alt, h), (&mass, e(&mass.name())[0])];
        for k in &areas {
            sets.push((k, e(&k.name())[1]));
        }
        cases.push((
            format!("altitude {h} km, lightest, largest areas"),
            with(&base, &sets).unwrap(),
        ));
    }
    println!(
        "{} keys, {} cases x 2 modes of {DURATION_S} s",
        keys.len(),
        cases.len()
    );
    for (k, [lo, hi]) in &ends_of {
        println!("  {k}: [{lo}, {hi}]");
    }

    let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some((what, text)) = cases.get(i) else {
                    break;
                };
                for mode in [Spacecraft::MtaDesign, Spacecraft::AsFlown] {
                    if let Some(f) = fly(text, mode, what) {
                        failures.lock().unwrap().push(f);
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} runs went wrong:\n{}",
        failures.len(),
        2 * cases.len(),
        failures.join("\n")
    );
}

fn dfac_run(dir: &std::path::Path, scenario: &str, extra: &[&str]) -> (Option<i32>, String) {
    let f = dir.join("s.toml");
    std::fs::write(&f, scenario).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dfac"))
        .args(["run", "--quiet", "--telemetry-every", "0", "--scenario"])
        .arg(&f)
        .args(["--out"])
        .arg(dir.join("r"))
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The probe's reproducers: an orbit that decays ends at the re-entry floor, at that frame,
/// with its own outcome (exit 5, the folder incomplete, no verdict); the smallest inertia
/// is refused naming the rule, and a spacecraft that small in both truth and knowledge stops
/// at once naming the diverging rate, not at a NaN.
#[test]
fn the_probes_reproducers_end_as_required() {
    let dir = super::common::temp_dir("reproducers");
    // 150 km, as light as the knowledge rule lets it be, the largest areas (the box model's,
    // the probe's areas_m2): it re-enters in 21 min (the probe's 1 kg and 100 m^2 went on to
    // -3023 km).
    let (code, err) = dfac_run(
        &dir,
        "[plant.orbit]\naltitude_km = 150.0\n[plant.spacecraft]\nmass_kg = 530.0\n\
         [plant.aero]\nmodel = \"box\"\n[plant.aero.box]\nareas_m2 = [100.0, 100.0, 100.0]\n",
        &[],
    );
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("re-entry") && err.contains("below the floor of 120 km"),
        "{err}"
    );
    assert!(
        !dir.join("r").exists(),
        "a re-entered run is not a complete one"
    );
    let partial = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with(".r.partial-"))
        .unwrap()
        .path();
    let marker = std::fs::read_to_string(partial.join("INCOMPLETE")).unwrap();
    assert!(
        marker.contains("re-entry") && marker.contains("exit code: 5"),
        "{marker}"
    );
    assert!(
        !partial.join("summary.json").exists(),
        "no verdict of a re-entered run"
    );
    std::fs::remove_dir_all(&partial).unwrap();
    // The smallest accepted inertia alone: refused, the rule named.
    let tiny = "[plant.spacecraft]\ninertia_kgm2 = [0.001, 0.001, 0.001, 0.0, 0.0, 0.0]\n";
    let (code, err) = dfac_run(&dir, tiny, &["--duration", "600"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("within a factor 2 of dfac.nominal.inertia_kgm2[0]"),
        "{err}"
    );
    // Believed too: the attitude diverges; the run stops at the rate limit, naming the rate.
    let (code, err) = dfac_run(
        &dir,
        &format!("{tiny}[dfac.nominal]\ninertia_kgm2 = [0.001, 0.001, 0.001]\n"),
        &["--duration", "600"],
    );
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("the attitude diverged: |omega|") && !err.contains("NaN"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
