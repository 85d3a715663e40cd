//! A fuzzer of our own: seeded mutations of the embedded configuration (deleted keys, wrong
//! types, extreme floats, huge integers, inverted intervals, wrong lengths, unknown keys at
//! every level, broken bytes), each run through load, validation (`Problem::new`) and a short
//! evaluation (the robust stability check of the paper's gains and one short simulation).
//!
//! Every case must end within a bounded time, without a panic; a rejection must name a key
//! (or a line, for malformed TOML) in one short line of plain words; an accepted case must give
//! answers that agree (`robust_stable` exactly when `max_real_part < 0`; no step metrics for
//! an unstable or diverged loop).
//!
//! `cargo test --test fuzz` runs [`DEFAULT_CASES`] cases; `HIPSO_FUZZ_CASES=100000` runs more
//! (a nightly job), `HIPSO_FUZZ_SEED` picks another seed.

use hipso::core::analysis::metrics::StepMetrics;
use hipso::core::analysis::sim::{SimSettings, simulate};
use hipso::core::config::{Config, DEFAULT_TOML};
use hipso::core::design::modes::verify;
use hipso::core::error::HipsoError;
use hipso::core::model::problem::Problem;
use hipso::core::model::tracking::{PAPER_GAINS, Realization, convert_gains};
use hipso::core::verify::point::combine;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

const DEFAULT_CASES: usize = 1000;
/// Wall time one case may take in a debug build (load, validation, 181-point check, 2 s
/// simulation: a few milliseconds normally).
const CASE_LIMIT: Duration = Duration::from_secs(20);
/// Longest message a rejection may print.
const MAX_MESSAGE: usize = 400;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    /// Accepted; the paper's gains robustly stable on the check set.
    AcceptedStable,
    /// Accepted; not robustly stable (the answer is still consistent).
    AcceptedUnstable,
    /// Refused by `Config::from_toml_bytes`, with a message naming the key or line.
    RejectedAtLoad,
    /// Refused by `Problem::new` (needs the plant), with a message naming the key.
    RejectedByProblem,
    /// Accepted, but the short simulation refused its settings, naming them.
    RejectedBySimulation,
}

/// Values a mutation puts in place of another.
fn odd_value(r: &mut ChaCha8Rng) -> toml::Value {
    use toml::Value as V;
    let floats = [
        1e308,
        -1e308,
        1e-320,
        -1e-320,
        -0.0,
        0.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MIN_POSITIVE,
        1e9,
        -1.0,
        0.5,
        3.0,
    ];
    let ints = [
        i64::MAX,
        i64::MIN,
        -1,
        0,
        1,
        2,
        3,
        7,
        65_536,
        1000,
        1 << 32,
        100_000_001,
    ];
    match r.random_range(0..10) {
        0..=3 => V::Float(floats[r.random_range(0..floats.len())]),
        4..=5 => V::Integer(ints[r.random_range(0..ints.len())]),
        6 => V::String(
            [
                "nan",
                "1e308",
                "",
                "paper",
                "up",
                "box",
                "\u{202e}\u{0}",
                "x",
            ][r.random_range(0..8)]
            .to_string(),
        ),
        7 => V::String("y".repeat(r.random_range(61..20_000))),
        8 => V::Boolean(r.random_bool(0.5)),
        _ => match r.random_range(0..4) {
            0 => V::Array(Vec::new()),
            1 => V::Array(vec![V::Float(1.0)]),
            2 => V::Array(vec![V::Float(2.0), V::Float(1.0), V::Float(0.5)]),
            _ => V::Table(toml::Table::new()),
        },
    }
}

/// Every path to a value, as keys and array indices.
#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn paths(v: &toml::Value, prefix: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                prefix.push(Step::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(Step::Index(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn get_mut<'a>(v: &'a mut toml::Value, path: &[Step]) -> Option<&'a mut toml::Value> {
    let mut cur = v;
    for s in path {
        cur = match (s, cur) {
            (Step::Key(k), toml::Value::Table(t)) => t.get_mut(k)?,
            (Step::Index(i), toml::Value::Array(a)) => a.get_mut(*i)?,
            _ => return None,
        };
    }
    Some(cur)
}

/// Apply one structural mutation to the document.
fn mutate(doc: &mut toml::Value, r: &mut ChaCha8Rng) {
    let mut all = Vec::new();
    paths(doc, &mut Vec::new(), &mut all);
    let path = all[r.random_range(0..all.len())].clone();
    let (parent_path, last) = path.split_at(path.len() - 1);
    match r.random_range(0..8) {
        // Delete the key (or array element).
        0 => match (get_mut(doc, parent_path), &last[0]) {
            (Some(toml::Value::Table(t)), Step::Key(k)) => {
                t.remove(k);
            }
            (Some(toml::Value::Array(a)), Step::Index(i)) => {
                a.remove(*i);
            }
            _ => {}
        },
        // Another type or an extreme value.
        1..=3 => {
            if let Some(v) = get_mut(doc, &path) {
                *v = odd_value(r);
            }
        }
        // Scale a number by an extreme factor.
        4 => {
            if let Some(v) = get_mut(doc, &path) {
                let k = [1e300, 1e-300, -1.0, 0.0, 1e6][r.random_range(0..5)];
                let scaled = match &*v {
                    toml::Value::Float(x) => toml::Value::Float(*x * k),
                    toml::Value::Integer(i) => toml::Value::Float(*i as f64 * k),
                    other => other.clone(),
                };
                *v = scaled;
            }
        }
        // Invert an interval, or change an array's length.
        5 => {
            if let Some(toml::Value::Array(a)) = get_mut(doc, &path) {
                match r.random_range(0..3) {
                    0 => a.reverse(),
                    1 => {
                        a.pop();
                    }
                    _ => a.push(toml::Value::Float(1.0)),
                }
            } else if let Some(toml::Value::Array(a)) = get_mut(doc, parent_path) {
                a.reverse();
            }
        }
        // An unknown key at this level (or at the top).
        6 => {
            let target = if r.random_bool(0.2) {
                Some(&mut *doc)
            } else {
                get_mut(doc, parent_path)
            };
            if let Some(toml::Value::Table(t)) = target {
                let name = ["bogus", "Particles", "seed2", "m3", "x.y", ""][r.random_range(0..6)];
                t.insert(name.to_string(), odd_value(r));
            }
        }
        // A section replaced by a scalar.
        _ => {
            if let Some(toml::Value::Table(t)) = get_mut(doc, parent_path)
                && let Step::Key(k) = &last[0]
                && t.get(k).is_some_and(|v| v.is_table())
            {
                t.insert(k.clone(), odd_value(r));
            }
        }
    }
}

/// Byte-level damage to the serialised text: non-UTF-8 bytes, truncation, a stray bracket or
/// quote, a duplicated line.
fn damage(bytes: &mut Vec<u8>, r: &mut ChaCha8Rng) {
    if bytes.is_empty() {
        return;
    }
    let at = r.random_range(0..bytes.len());
    match r.random_range(0..5) {
        0 => bytes.insert(at, [0xff, 0xc3, 0x80, 0xfe][r.random_range(0..4)]),
        1 => bytes.truncate(at),
        2 => bytes.insert(at, [b'[', b'"', b'=', b'\n', b'\''][r.random_range(0..5)]),
        3 => {
            let start = bytes[..at]
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            let end = bytes[at..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |i| at + i + 1);
            let line = bytes[start..end].to_vec();
            bytes.splice(end..end, line);
        }
        _ => bytes[at] = bytes[at].wrapping_add(1),
    }
}

/// One mutated configuration (bytes): 1 to 3 structural mutations, sometimes byte damage.
fn case(seed: u64, index: u64) -> Vec<u8> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(index);
    let mut doc = toml::Value::Table(DEFAULT_TOML.parse().expect("the default parses"));
    for _ in 0..r.random_range(1..=3) {
        mutate(&mut doc, &mut r);
    }
    let mut bytes = match toml::to_string(&doc) {
        Ok(s) => s.into_bytes(),
        // A document TOML cannot write (e.g. an empty key path): keep the text of a key.
        Err(_) => b"[pso]\nparticles = 3\n".to_vec(),
    };
    if r.random_bool(0.15) {
        damage(&mut bytes, &mut r);
    }
    bytes
}

/// The message of a rejection must be one short line in plain words that names a key (or,
/// for malformed TOML and unreadable bytes, the file and the line or byte).
fn check_message(e: &HipsoError) -> Result<(), String> {
    let msg = e.to_string();
    if msg.contains('\n') || msg.chars().count() > MAX_MESSAGE {
        return Err(format!("not one short line ({} chars)", msg.len()));
    }
    for internal in [
        "invalid type",
        "sequence",
        "untagged enum",
        "expected f64",
        "expected usize",
        "expected u64",
    ] {
        if msg.contains(internal) {
            return Err(format!("parser internals ({internal}) in: {msg}"));
        }
    }
    let named = match e {
        HipsoError::Invalid { field, .. } => !field.is_empty() && msg.contains(field.as_str()),
        HipsoError::Toml { message, .. } => message.contains("line "),
        HipsoError::Io { path, .. } => msg.contains(path.as_str()) && msg.contains("byte"),
        _ => false,
    };
    if named {
        Ok(())
    } else {
        Err(format!("names no key: {msg}"))
    }
}

/// Load, validate and evaluate one case; `Err` describes a broken contract.
fn run_case(bytes: &[u8]) -> Result<Outcome, String> {
    let cfg = match Config::from_toml_bytes(bytes, "fuzz.toml") {
        Ok(c) => c,
        Err(e) => {
            check_message(&e)?;
            return Ok(Outcome::RejectedAtLoad);
        }
    };
    let problem = match Problem::new(cfg) {
        Ok(p) => p,
        Err(e) => {
            check_message(&e)?;
            if !e.is_bad_input() {
                return Err(format!("Problem::new failed as a computation: {e}"));
            }
            return Ok(Outcome::RejectedByProblem);
        }
    };
    let n = problem.gains_dim();
    let f = if n == PAPER_GAINS.len() {
        convert_gains(
            &PAPER_GAINS,
            Realization::Printed,
            problem.realization(),
            &problem.reference,
        )
        .map_err(|e| format!("gain conversion: {e}"))?
    } else {
        vec![0.0; n]
    };
    let checks = problem.check_set();
    let v = verify(&problem, &f, &checks).map_err(|e| format!("verify: {e}"))?;
    if v.robust_stable != (v.max_real_part < 0.0) {
        return Err(format!(
            "robust_stable = {} with max_real_part = {}",
            v.robust_stable, v.max_real_part
        ));
    }
    if v.max_real_part.is_nan() {
        return Err("max_real_part is NaN".into());
    }
    let qn = problem.qbox.nominal_q();
    let pn = problem.qbox.point(&qn);
    let cost = problem.cost_at(&qn);
    let cl = problem
        .closed_loop(&pn, &f)
        .map_err(|e| format!("closed loop: {e}"))?;
    let nominal = combine(cost.is_stable(&f), &cl.poles());
    let mc = &problem.config.montecarlo;
    let sim = SimSettings {
        horizon: mc.horizon.min(2.0),
        dt: mc.dt.min(mc.horizon.min(2.0)),
        initial_angle_rad: mc.initial_angle_deg.to_radians(),
        nonlinear: mc.nonlinear,
    };
    match simulate(&problem, &pn, &f, &sim) {
        Ok(traj) => {
            let metrics = if nominal.stable && !traj.diverged {
                StepMetrics::from_trajectory(&traj, mc.settling_band)
            } else {
                None
            };
            if metrics.is_some() && !nominal.stable {
                return Err("step metrics for an unstable loop".into());
            }
        }
        Err(e) => {
            check_message(&e)?;
            if !e.is_bad_input() {
                return Err(format!("simulation failed as a computation: {e}"));
            }
            return Ok(Outcome::RejectedBySimulation);
        }
    }
    Ok(if v.robust_stable {
        Outcome::AcceptedStable
    } else {
        Outcome::AcceptedUnstable
    })
}

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

#[test]
fn mutated_configurations_keep_the_contract() {
    let cases = env_number("HIPSO_FUZZ_CASES", DEFAULT_CASES as u64);
    let seed = env_number("HIPSO_FUZZ_SEED", 9);
    let mut counts: BTreeMap<Outcome, usize> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut slowest = Duration::ZERO;
    let start = Instant::now();
    for i in 0..cases {
        let bytes = case(seed, i);
        let t = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| run_case(&bytes)));
        let took = t.elapsed();
        slowest = slowest.max(took);
        let text = String::from_utf8_lossy(&bytes);
        match r {
            Ok(Ok(o)) => *counts.entry(o).or_default() += 1,
            Ok(Err(why)) => failures.push(format!("case {i}: {why}\n{text}")),
            Err(_) => failures.push(format!("case {i}: panicked\n{text}")),
        }
        if took > CASE_LIMIT {
            failures.push(format!("case {i}: took {took:?}\n{text}"));
        }
    }
    eprintln!(
        "fuzz: {cases} cases (seed {seed}) in {:.1} s, slowest {:.3} s: {counts:?}",
        start.elapsed().as_secs_f64(),
        slowest.as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {cases} cases broke the contract; the first:\n{}",
        failures.len(),
        failures
            .iter()
            .take(3)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n---\n")
    );
    if cases >= 200 {
        // The mutations reach every stage: some cases load, some do not.
        assert!(counts.get(&Outcome::RejectedAtLoad).copied().unwrap_or(0) > 0);
        assert!(
            counts.get(&Outcome::AcceptedStable).copied().unwrap_or(0)
                + counts.get(&Outcome::AcceptedUnstable).copied().unwrap_or(0)
                > 0
        );
    }
}

// Named regression tests, one per class of input the fuzzer and hand tests found.

fn load(text: &str) -> Result<Problem, HipsoError> {
    Config::from_toml_str(text, "t.toml").and_then(Problem::new)
}

fn refused(text: &str, key: &str) -> String {
    let e = match load(text) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e,
    };
    let msg = e.to_string();
    assert!(e.is_bad_input(), "{msg}");
    assert!(msg.contains(key), "'{key}' not named in: {msg}");
    check_message(&e).unwrap_or_else(|why| panic!("{why}"));
    msg
}

#[test]
fn values_that_overflow_the_linear_model_are_refused_by_name() {
    refused("[plant]\nm2 = 1e308\n", "plant.m2");
    refused("[plant]\nL = 1e308\n", "plant.L");
    refused("[plant]\ng = 1e308\n", "plant.g");
    refused("[plant]\nAp = 1e308\n", "plant.Ap");
    refused("[plant]\nVt = 1e-300\n", "plant.Vt");
    refused("[nominal]\nKq = 1e308\n", "nominal.Kq");
    refused("[nominal]\nbeta = 1e308\n", "nominal.beta");
    refused("[uncertainty]\nKq = [1.02, 1e308]\n", "uncertainty.Kq");
    refused("[uncertainty]\nCleak = [0.0, 1e308]\n", "uncertainty.Cleak");
}

#[test]
fn extreme_gains_give_an_unstable_verdict_that_agrees() {
    let p = load("").unwrap();
    let checks = p.check_set();
    for f in [[1e308; 6], [0.0; 6], [1e200; 6], [-1e308; 6]] {
        let v = verify(&p, &f, &checks).unwrap();
        assert!(!v.robust_stable, "{f:?}");
        assert!(v.max_real_part >= 0.0, "{f:?}: {}", v.max_real_part);
        assert_eq!(v.worst_q.len(), 4);
    }
}

#[test]
fn work_beyond_the_limits_is_refused_with_size_and_limit() {
    let m = refused("[design]\ngrid_levels = 65536\n", "design.grid_levels");
    assert!(m.contains("limit"), "{m}");
    refused("[design]\ngrid_levels = 1000\n", "design.grid_levels");
    refused(
        "[design]\ngrid_levels = 9223372036854775807\n",
        "design.grid_levels",
    );
    refused(
        "[design]\nsamples = 9223372036854775807\n",
        "design.samples",
    );
    refused("[design]\nsamples = 100000000\n", "design.samples");
    refused(
        "[design]\nbox_samples = 9223372036854775807\n",
        "design.box_samples",
    );
    refused("[montecarlo]\nhorizon = 1e308\n", "montecarlo.horizon");
    refused("[montecarlo]\nhorizon = 1e9\n", "montecarlo.horizon");
    refused("[montecarlo]\nhorizon = 294038.0\n", "montecarlo.horizon");
    refused("[montecarlo]\ndt = 1e-320\n", "montecarlo.dt");
    refused("[montecarlo]\ndt = 1e-9\n", "montecarlo.dt");
    refused(
        "[montecarlo]\nruns = 9223372036854775807\n",
        "montecarlo.runs",
    );
    refused("[pso]\nparticles = 100000000\n", "pso.particles");
    refused(
        "[montecarlo]\ninitial_angle_deg = 1e308\n",
        "montecarlo.initial_angle_deg",
    );
    refused("[montecarlo]\nvariation = 1e9\n", "montecarlo.variation");
}

#[test]
fn type_errors_name_the_key_and_line_in_plain_words() {
    let m = refused("[nominal]\nKq = [1.02, 1.02]\n", "nominal.Kq");
    assert!(
        m.contains("line 2") && m.contains("expected a number"),
        "{m}"
    );
    let m = refused("[pso]\nparticles = -1\n", "pso.particles");
    assert!(m.contains("line 2"), "{m}");
    refused("[compare]\npi = 3\n", "compare.pi");
    refused("[uncertainty]\nbogus = 1\n", "uncertainty.bogus");
    refused("[compare.pi]\nbogus = 1\n", "compare.pi.bogus");
    refused("\"\" = 1\n", "\"\"");
    let m = refused(
        "[montecarlo]\nsettling_band = 100000000000000000000000\n",
        "line 2",
    );
    assert!(m.contains("64 bits"), "{m}");
}

#[test]
fn echoed_values_are_shortened() {
    let long = format!("[design]\nbounds = \"{}\"\n", "x".repeat(10_000_000));
    let m = refused(&long, "design.bounds");
    assert!(m.len() < 300, "{} characters", m.len());
    let m = refused("[plant]\nm1 = -1e308\n", "plant.m1");
    assert!(!m.contains("000000000000"), "{m}");
}

#[test]
fn non_utf8_and_oversized_files_are_refused() {
    let e = Config::from_toml_bytes(b"[pso]\nparticles = \xff\n", "bad.toml").unwrap_err();
    let m = e.to_string();
    assert!(m.contains("bad.toml") && m.contains("line 2"), "{m}");
    let dir = std::env::temp_dir().join(format!("hipso-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; 2 << 20]).unwrap();
    let m = Config::from_file(big.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(m.contains("limit"), "{m}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn settings_that_depend_on_the_plant_are_checked_at_load() {
    refused("[design]\ncore_rows = [5, 9]\n", "design.core_rows");
    refused(
        "[design]\naugmentations = [\"up\", \"up\"]\n",
        "design.augmentations",
    );
    refused("[design]\nbounds = [[0.0, 1.0]]\n", "design.bounds");
    refused("[compare]\nstate_max = [1.0]\n", "compare.state_max");
    refused("[design]\ntransform = [[1.0]]\n", "design.transform");
}

#[test]
fn a_nominal_point_outside_q_is_warned_about_and_its_ise_computed() {
    let p = load("[nominal]\nKq = 1.0\n").unwrap();
    let w = p.warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("Kq"), "{w:?}");
    let qn = p.qbox.nominal_q();
    let ise = p.cost_at(&qn).ise(&PAPER_GAINS);
    assert!(ise.is_finite(), "{ise}");
    assert!(load("").unwrap().warnings().is_empty());
}

#[test]
fn an_unproven_counterexample_leaves_the_certificate_undecided() {
    use hipso::core::verify::certify::{CertifySettings, Verdict, certify};
    // At g = 1e-320 the eigenvalues show a pole at about +3.5e-12 that no interval Routh
    // table proves: the verdict must not be `unstable`.
    let p = load("[plant]\ng = 1e-320\n").unwrap();
    let c = certify(&p, &PAPER_GAINS, &CertifySettings { max_boxes: 300 }, None).unwrap();
    assert_ne!(c.verdict, Verdict::Unstable, "{:?}", c.counterexample);
    if let Some(x) = &c.counterexample {
        assert!(!x.proven);
    }
}
