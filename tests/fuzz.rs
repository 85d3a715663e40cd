//! A fuzzer of our own, seeded (ChaCha8), in three suites.
//!
//! - **Mutations** of every shipped configuration: the embedded default (the paper's) and each
//!   file of `assets/plants`, `assets/examples` and `assets/scenarios` (deleted keys, wrong
//!   types, extreme floats, huge integers, inverted intervals, wrong lengths, unknown keys at
//!   every level, broken bytes).
//! - **Expressions** put into one entry of a typed plant (`A`, `B`, `C`, `E`, `num`, `den`,
//!   `[plant.define]`, the nonlinear derivatives, definitions, equilibrium and input, a signal's
//!   nonlinear expression): random expression trees over the plant's symbols and the parser's
//!   functions and powers, deep nesting, huge literals, unknown names, empty strings, unicode
//!   and control characters, long flat expressions.
//! - **Random plants**: transfer functions (random degrees and coefficients; a leading
//!   denominator coefficient that is 0, tiny, a parameter, or an expression that vanishes at a
//!   corner or inside Q) and descriptor-form state-space plants (E the identity, a mass matrix,
//!   a random matrix, or singular at nominal or inside Q).
//!
//! Each case runs through load, validation (`Problem::new`) and a short evaluation: gains (the
//! base configuration's for a mutation or an expression, the LQR seed of the seeded design for a
//! random plant), the robust stability check on the check set, the nominal point, and one short
//! simulation (of the nonlinear model where the expression went into `[plant.nonlinear]`).
//!
//! Every case must end within a bounded time, without a panic; a rejection must name a key
//! (or a line, for malformed TOML) in one short line of plain words, and a parse error the key
//! the expression was put in; an accepted case must give answers that agree (`robust_stable`
//! exactly when `max_real_part < 0`, `decay_met` exactly when `max_real_part < −min_decay`,
//! the worst point inside Q, the nominal verdict likewise; no step metrics for an unstable or
//! diverged loop; finite samples over the whole horizon unless the run diverged).
//!
//! Cases run on a worker thread with the stack of a main thread (8 MiB) under a watchdog; a
//! case that nests deeply runs in a child process (this test binary's `isolated_case`), so a
//! stack overflow is reported as a broken case instead of ending the run.
//!
//! `cargo test --test fuzz` runs [`DEFAULT_CASES`] cases per base configuration (mutations),
//! per typed base (expressions) and per generator (random plants); `HIPSO_FUZZ_CASES=4000`
//! runs more (a nightly job: about ten minutes on two cores), `HIPSO_FUZZ_SEED` picks another
//! seed. Each suite prints its classes and counts per base configuration and per class of
//! input, and each kind of broken case once, as its difference from its base. To look into a
//! case: `HIPSO_FUZZ_ONLY=i` runs case i of each suite alone, `HIPSO_FUZZ_DUMP=dir` writes
//! every broken case (and the slowest) to `dir` in full, and `HIPSO_FUZZ_VERBOSE=1` prints each
//! base's gains and some messages of each class of rejection.

use hipso::core::analysis::metrics::StepMetrics;
use hipso::core::config::{Config, DEFAULT_TOML};
use hipso::core::design::modes::verify;
use hipso::core::design::seeded::seeded_box;
use hipso::core::error::HipsoError;
use hipso::core::model::problem::Problem;
use hipso::core::model::tracking::{PAPER_GAINS, Realization, convert_gains};
use hipso::core::sim::{SimSettings, simulate};
use hipso::core::verify::certify::{Certifier, CertifySettings, Verdict, certify};
use hipso::core::verify::point::combine;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant};

/// Cases per base configuration, per typed base and per random-plant generator.
const DEFAULT_CASES: usize = 300;
/// Wall time one case may take in a debug build (load, validation, an LQR seed, the check
/// set, a 2 s simulation: a few milliseconds normally).
const CASE_LIMIT: Duration = Duration::from_secs(20);
/// Boxes of the certificate each accepted case gets.
const CERTIFY_BOXES: usize = 40;
/// Longest message a rejection may print.
const MAX_MESSAGE: usize = 400;
/// Stack of the thread a case runs on: a main thread's.
const CASE_STACK: usize = 8 << 20;
/// Nesting beyond which a case runs in a child process.
const ISOLATE_NESTING: usize = 1500;
/// Cases still running past [`CASE_LIMIT`] after which a suite stops (each holds a core).
const MAX_HUNG: usize = 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    /// Accepted; the gains robustly stable on the check set.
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

const OUTCOMES: [Outcome; 5] = [
    Outcome::AcceptedStable,
    Outcome::AcceptedUnstable,
    Outcome::RejectedAtLoad,
    Outcome::RejectedByProblem,
    Outcome::RejectedBySimulation,
];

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
    if all.is_empty() {
        // Everything deleted: an unknown key at the top.
        if let toml::Value::Table(t) = doc {
            t.insert("bogus".into(), odd_value(r));
        }
        return;
    }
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

/// The gains a case evaluates.
#[derive(Debug, Clone)]
enum Gains {
    /// These gains in this realization (converted to the case's; zeros when the case's loop
    /// has another number of gains).
    Given(Vec<f64>, Realization),
    /// The LQR seed of the seeded design ([`lqr_seed`]); zeros where there is none.
    Seeded,
}

/// What one case runs.
#[derive(Debug, Clone)]
struct Spec {
    bytes: Vec<u8>,
    gains: Gains,
    /// Simulate the nonlinear model (the case changed `[plant.nonlinear]`).
    nonlinear: bool,
    /// The key an expression was put in: a parse error must name it.
    key: Option<String>,
}

/// One case: its spec, where it came from and its class of input.
struct Case {
    /// The base configuration or the generator.
    label: String,
    /// The class of input (a mutation's, an expression's, a random plant's).
    class: &'static str,
    spec: Spec,
    /// Run in a child process (deep nesting).
    isolated: bool,
    /// The base configuration as TOML writes it, where the case is one changed: a broken
    /// case is shown as its difference from it.
    base: Option<std::sync::Arc<str>>,
}

/// The result of a case that kept the contract.
#[derive(Debug, Clone)]
struct Done {
    outcome: Outcome,
    /// For [`Gains::Seeded`]: whether an LQR seed was found.
    seeded: Option<bool>,
    /// For an accepted case: the certificate's verdict on a small budget.
    verdict: Option<Verdict>,
    /// The message of a rejection.
    message: Option<String>,
}

/// A shipped configuration, and gains its loop accepts.
struct Base {
    name: String,
    text: String,
    /// `text` as TOML writes it (the form of a mutated case).
    normal: std::sync::Arc<str>,
    gains: Gains,
}

/// The LQR seed of the seeded design (`design::seeded`), with one box sample: the seed alone,
/// cheaply (the box about it is not needed here).
fn lqr_seed(problem: &mut Problem) -> Result<Vec<f64>, HipsoError> {
    let keep = problem.config.design.box_samples;
    problem.config.design.box_samples = 1;
    let checks = problem.check_set();
    let grid = problem.cases(problem.grid());
    let b = seeded_box(problem, &checks, &grid);
    problem.config.design.box_samples = keep;
    b.map(|b| b.seed)
}

/// Every shipped configuration: the embedded default, then `assets/{plants,examples,scenarios}`
/// in name order, each with gains its loop accepts (the plant's own, else the LQR seed).
fn bases() -> Vec<Base> {
    let mut out = vec![(String::from("paper (embedded)"), DEFAULT_TOML.to_string())];
    for dir in ["plants", "examples", "scenarios"] {
        let path = format!("{}/assets/{dir}", env!("CARGO_MANIFEST_DIR"));
        let mut files: Vec<_> = std::fs::read_dir(&path)
            .unwrap_or_else(|e| panic!("{path}: {e}"))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        for f in files {
            let stem = f.file_stem().unwrap().to_string_lossy().to_string();
            let text = std::fs::read_to_string(&f).unwrap_or_else(|e| panic!("{f:?}: {e}"));
            out.push((format!("{dir}/{stem}"), text));
        }
    }
    out.into_iter()
        .map(|(name, text)| {
            let cfg = Config::from_toml_str(&text, &name).unwrap_or_else(|e| panic!("{name}: {e}"));
            let mut p = Problem::new(cfg).unwrap_or_else(|e| panic!("{name}: {e}"));
            let n = p.gains_dim();
            let gains = match p.plant.default_gains(p.reference.order()) {
                // A given controller has no gains.
                _ if p.given.is_some() => Gains::Given(Vec::new(), Realization::Printed),
                Some(g) if g.len() == n => Gains::Given(g, Realization::Printed),
                _ => {
                    let seed = lqr_seed(&mut p).unwrap_or_else(|e| panic!("{name}: no seed: {e}"));
                    Gains::Given(seed, p.realization())
                }
            };
            if std::env::var_os("HIPSO_FUZZ_VERBOSE").is_some() {
                eprintln!("fuzz base {name}: gains {gains:?}");
            }
            let normal = toml::to_string(&text.parse::<toml::Table>().expect("parses"))
                .expect("writes")
                .into();
            Base {
                name,
                text,
                normal,
                gains,
            }
        })
        .collect()
}

/// True when the configuration's text writes its own plant.
fn is_typed(text: &str) -> bool {
    text.parse::<toml::Table>().is_ok_and(|t| {
        t.get("plant")
            .and_then(|p| p.get("model"))
            .and_then(|m| m.as_str())
            .is_some_and(|m| m == "state-space" || m == "transfer-function")
    })
}

/// The message must be one short line, in plain words.
fn check_line(e: &HipsoError) -> Result<(), String> {
    let msg = e.to_string();
    if msg.contains('\n') || msg.contains('\r') || msg.chars().count() > MAX_MESSAGE {
        return Err(format!(
            "not one short line ({} chars): {}",
            msg.chars().count(),
            shorten(&msg, 300)
        ));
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
    Ok(())
}

/// The message of a rejection must be one short line in plain words that names a key (or,
/// for malformed TOML and unreadable bytes, the file and the line or byte).
fn check_message(e: &HipsoError) -> Result<(), String> {
    check_line(e)?;
    let msg = e.to_string();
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

/// A parse error of the expression put in `key` must name that key.
fn check_key(e: &HipsoError, key: Option<&str>) -> Result<(), String> {
    if let (Some(key), HipsoError::Invalid { field, reason }) = (key, e)
        && reason.starts_with("column ")
        && field != key
    {
        return Err(format!("a parse error of {key} names `{field}`: {e}"));
    }
    Ok(())
}

/// `s` with each run of a short unit repeated more than 8 times written once with its count
/// (`((((…` as `[(]×17000`), so a case of deep nesting prints in a few lines.
fn squeeze(s: &str) -> String {
    let c: Vec<char> = s.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    'outer: while i < c.len() {
        for unit in 1..=4 {
            if i + unit > c.len() {
                break;
            }
            let mut reps = 1;
            while i + (reps + 1) * unit <= c.len()
                && c[i + reps * unit..i + (reps + 1) * unit] == c[i..i + unit]
            {
                reps += 1;
            }
            if reps > 8 {
                let u: String = c[i..i + unit].iter().collect();
                out += &format!("[{u}]×{reps}");
                i += reps * unit;
                continue 'outer;
            }
        }
        out.push(c[i]);
        i += 1;
    }
    out
}

/// At most `n` characters of `s`, on one line.
fn shorten(s: &str, n: usize) -> String {
    let one: String = s
        .chars()
        .map(|c| if c.is_control() { '⏎' } else { c })
        .collect();
    if one.chars().count() <= n {
        one
    } else {
        let cut: String = one.chars().take(n).collect();
        format!("{cut}… ({} characters)", s.chars().count())
    }
}

/// Load, validate and evaluate one case; `Err` describes a broken contract.
fn run_case(spec: &Spec) -> Result<Done, String> {
    let done = |outcome, e: &HipsoError| {
        Ok(Done {
            outcome,
            seeded: None,
            verdict: None,
            message: Some(e.to_string()),
        })
    };
    let cfg = match Config::from_toml_bytes(&spec.bytes, "fuzz.toml") {
        Ok(c) => c,
        Err(e) => {
            check_message(&e)?;
            check_key(&e, spec.key.as_deref())?;
            return done(Outcome::RejectedAtLoad, &e);
        }
    };
    let mut problem = match Problem::new(cfg) {
        Ok(p) => p,
        Err(e) => {
            check_message(&e)?;
            check_key(&e, spec.key.as_deref())?;
            if !e.is_bad_input() {
                return Err(format!("Problem::new failed as a computation: {e}"));
            }
            return done(Outcome::RejectedByProblem, &e);
        }
    };
    let n = problem.gains_dim();
    let mut seeded = None;
    let f = match &spec.gains {
        Gains::Given(g, from) if g.len() == n => {
            match convert_gains(g, *from, problem.realization(), &problem.reference) {
                Ok(f) => f,
                Err(e) if *from == Realization::Printed => {
                    return Err(format!("gain conversion: {e}"));
                }
                // Augmented gains for a reference the printed realization cannot hold.
                Err(_) => g.clone(),
            }
        }
        Gains::Given(..) => vec![0.0; n],
        Gains::Seeded => match lqr_seed(&mut problem) {
            Ok(f) if f.len() == n && f.iter().all(|x| x.is_finite()) => {
                seeded = Some(true);
                f
            }
            Ok(f) => return Err(format!("the LQR seed {f:?} for a loop of {n} gains")),
            Err(e) => {
                check_line(&e)?;
                if let HipsoError::Invalid { .. } = e {
                    check_message(&e)?;
                }
                seeded = Some(false);
                vec![0.0; n]
            }
        },
    };
    let checks = problem.check_set();
    let v = verify(&problem, &f, &checks).map_err(|e| format!("verify: {e}"))?;
    if v.max_real_part.is_nan() {
        return Err("max_real_part is NaN".into());
    }
    if v.robust_stable != (v.max_real_part < 0.0) {
        return Err(format!(
            "robust_stable = {} with max_real_part = {}",
            v.robust_stable, v.max_real_part
        ));
    }
    if v.decay_met != (v.max_real_part < -v.min_decay) {
        return Err(format!(
            "decay_met = {} with max_real_part = {} and min_decay = {}",
            v.decay_met, v.max_real_part, v.min_decay
        ));
    }
    if v.checked_points != checks.len() {
        return Err(format!(
            "{} points checked of {}",
            v.checked_points,
            checks.len()
        ));
    }
    if !checks.is_empty() {
        let outside = problem
            .qbox
            .params
            .iter()
            .zip(&v.worst_q)
            .find(|(u, x)| !(u.lo..=u.hi).contains(*x));
        if v.worst_q.len() != problem.qbox.dim() || outside.is_some() {
            return Err(format!(
                "worst_q {:?} is not a point of Q ({:?})",
                v.worst_q,
                problem
                    .qbox
                    .params
                    .iter()
                    .map(|u| (u.name.as_str(), u.lo, u.hi))
                    .collect::<Vec<_>>()
            ));
        }
    }
    let verdict = check_certificate(&problem, &f, v.robust_stable, v.max_real_part)?;
    let qn = problem.qbox.nominal_q();
    let pn = problem.qbox.point(&qn);
    let cost = problem.cost_at(&qn);
    let cl = problem
        .closed_loop(&pn, &f)
        .map_err(|e| format!("closed loop: {e}"))?;
    let nominal = combine(cost.is_hurwitz(&f), &cl.poles(), || {
        Certifier::point_coefficients(&problem, &f, &qn)
    });
    if nominal.max_real_part.is_nan() || nominal.stable != (nominal.max_real_part < 0.0) {
        return Err(format!(
            "nominal: stable = {} with max_real_part = {}",
            nominal.stable, nominal.max_real_part
        ));
    }
    let mc = &problem.config.montecarlo;
    let nonlinear = mc.nonlinear || (spec.nonlinear && problem.plant.nonlinear().is_some());
    // At most 2 s, and where the run integrates by RK4 (the nonlinear model, or a saturated
    // input: about 2ρ steps a second, ρ the loop's spectral radius) at most about 2e5 steps,
    // so a stiff loop stays a case of a fraction of a second (tests/verdicts.rs checks the
    // step limit).
    let rho = cl
        .poles()
        .iter()
        .map(|p| p.0.hypot(p.1))
        .fold(0.0, f64::max);
    let mut horizon = mc.horizon.min(2.0);
    if (nonlinear || problem.plant.limits().input.is_some()) && rho.is_finite() && rho > 0.0 {
        horizon = horizon.min(1e5 / rho);
    }
    let sim = SimSettings {
        horizon,
        dt: mc.dt.min(horizon),
        initial_angle_rad: mc.initial_angle_deg.to_radians(),
        nonlinear,
        plant_limits: true,
    };
    match problem
        .tracking_controller(&f)
        .and_then(|k| simulate(&problem, &pn, &k, &sim))
    {
        Ok(traj) => {
            let metrics = if nominal.stable && !traj.diverged {
                StepMetrics::from_trajectory(&traj, mc.settling_band)
            } else {
                None
            };
            if metrics.is_some() && !nominal.stable {
                return Err("step metrics for an unstable loop".into());
            }
            if let Some(m) = metrics
                && [m.steady_state_error, m.ise, m.peak]
                    .iter()
                    .any(|x| x.is_nan())
            {
                return Err(format!("NaN in the step metrics {m:?}"));
            }
            if !traj.diverged {
                let series = [&traj.y_ref, &traj.error, &traj.u];
                if let Some(k) = series.iter().position(|s| s.iter().any(|x| !x.is_finite())) {
                    return Err(format!(
                        "a run that did not diverge has non-finite {} samples",
                        ["y_r", "error", "u"][k]
                    ));
                }
                let end = traj.t.last().copied().unwrap_or(f64::NAN);
                let on_time = (end - horizon).abs() <= 1e-9 * horizon;
                if !on_time {
                    return Err(format!(
                        "a run that did not diverge ends at t = {end}, not {horizon}"
                    ));
                }
            }
        }
        Err(e) => {
            check_message(&e)?;
            if !e.is_bad_input() {
                return Err(format!("simulation failed as a computation: {e}"));
            }
            return Ok(Done {
                outcome: Outcome::RejectedBySimulation,
                seeded,
                verdict,
                message: Some(e.to_string()),
            });
        }
    }
    Ok(Done {
        outcome: if v.robust_stable {
            Outcome::AcceptedStable
        } else {
            Outcome::AcceptedUnstable
        },
        seeded,
        verdict,
        message: None,
    })
}

/// The certificate on a small budget agrees with the check set: `certified` only where every
/// check point is stable, `unstable` only with a proven counterexample inside Q; a refusal in
/// one short line.
fn check_certificate(
    problem: &Problem,
    f: &[f64],
    robust_stable: bool,
    max_real_part: f64,
) -> Result<Option<Verdict>, String> {
    let settings = CertifySettings {
        max_boxes: CERTIFY_BOXES,
    };
    let c = match certify(problem, f, &settings, None) {
        Ok(c) => c,
        Err(e) => {
            check_line(&e).map_err(|why| format!("certify: {why}"))?;
            return Ok(None);
        }
    };
    if !(0.0..=1.0).contains(&c.certified_fraction) {
        return Err(format!(
            "certified fraction {} outside [0, 1]",
            c.certified_fraction
        ));
    }
    match c.verdict {
        Verdict::Certified if !robust_stable => {
            return Err(format!(
                "certified over Q, yet a check point has max_real_part = {max_real_part}"
            ));
        }
        Verdict::Unstable => {
            let Some(x) = &c.counterexample else {
                return Err("unstable without a counterexample".into());
            };
            let inside = x.q.len() == problem.qbox.dim()
                && problem
                    .qbox
                    .params
                    .iter()
                    .zip(&x.q)
                    .all(|(u, v)| (u.lo..=u.hi).contains(v));
            if !x.proven || !inside || x.max_real_part.is_nan() {
                return Err(format!(
                    "unstable with the counterexample {x:?} (proven and inside Q?)"
                ));
            }
        }
        _ => {}
    }
    Ok(Some(c.verdict))
}

/// What a panic said.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into())
}

/// Whether a case ended: its result, or still running after [`CASE_LIMIT`].
enum Ended {
    Done(Result<Done, String>),
    Hung,
}

/// Run a case on its own thread (a main thread's stack) and wait at most [`CASE_LIMIT`]; a
/// thread still running is left behind.
fn run_guarded(spec: Spec) -> Ended {
    let (tx, rx) = std::sync::mpsc::channel();
    let spawned = std::thread::Builder::new()
        .name("fuzz-case".into())
        .stack_size(CASE_STACK)
        .spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| run_case(&spec)))
                .unwrap_or_else(|p| Err(format!("panicked: {}", panic_text(p.as_ref()))));
            let _ = tx.send(r);
        });
    if let Err(e) = spawned {
        return Ended::Done(Err(format!("no thread for the case: {e}")));
    }
    match rx.recv_timeout(CASE_LIMIT) {
        Ok(r) => Ended::Done(r),
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Ended::Hung,
        Err(e) => Ended::Done(Err(format!(
            "the case's thread ended without a result: {e}"
        ))),
    }
}

const CHILD_ENV: &str = "HIPSO_FUZZ_CHILD";
const RESULT_TAG: &str = "HIPSO-FUZZ-RESULT";

fn write_spec(spec: &Spec, path: &std::path::Path) -> std::io::Result<()> {
    std::fs::write(path.with_extension("toml"), &spec.bytes)?;
    let gains = match &spec.gains {
        Gains::Given(g, r) => format!(
            "given {} {}",
            r.as_str(),
            g.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(" ")
        ),
        Gains::Seeded => "seeded".into(),
    };
    let key = spec.key.clone().unwrap_or_default();
    std::fs::write(
        path.with_extension("spec"),
        format!("{gains}\n{}\n{key}\n", spec.nonlinear),
    )
}

fn read_spec(path: &std::path::Path) -> Spec {
    let bytes = std::fs::read(path.with_extension("toml")).expect("the case's bytes");
    let text = std::fs::read_to_string(path.with_extension("spec")).expect("the case's spec");
    let mut lines = text.lines();
    let mut g = lines.next().unwrap_or("").split(' ');
    let gains = match g.next() {
        Some("given") => {
            let r = match g.next() {
                Some("augmented") => Realization::Augmented,
                _ => Realization::Printed,
            };
            Gains::Given(g.filter_map(|x| x.parse().ok()).collect(), r)
        }
        _ => Gains::Seeded,
    };
    let nonlinear = lines.next() == Some("true");
    let key = lines.next().filter(|k| !k.is_empty()).map(str::to_string);
    Spec {
        bytes,
        gains,
        nonlinear,
        key,
    }
}

/// Run a case in a child process (this test binary, [`isolated_case`]), so a stack overflow
/// or an abort ends the child only.
fn run_isolated(spec: &Spec, id: &str) -> Ended {
    let path = std::env::temp_dir().join(format!(
        "hipso-fuzz-case-{}-{}",
        std::process::id(),
        id.replace(' ', "-")
    ));
    if let Err(e) = write_spec(spec, &path) {
        return Ended::Done(Err(format!("cannot write the case: {e}")));
    }
    // The running binary itself: cargo may relink the file while a long run is under way.
    let exe = if cfg!(target_os = "linux") && std::path::Path::new("/proc/self/exe").exists() {
        std::path::PathBuf::from("/proc/self/exe")
    } else {
        std::env::current_exe().expect("the test binary")
    };
    let child = std::process::Command::new(exe)
        .args([
            "isolated_case",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &path)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return Ended::Done(Err(format!("cannot start the child: {e}"))),
    };
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() > CASE_LIMIT => {
                let _ = child.kill();
                let _ = child.wait();
                let _ = std::fs::remove_file(path.with_extension("toml"));
                let _ = std::fs::remove_file(path.with_extension("spec"));
                return Ended::Hung;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => return Ended::Done(Err(format!("waiting for the child: {e}"))),
        }
    }
    let out = child.wait_with_output().expect("the child's output");
    let _ = std::fs::remove_file(path.with_extension("toml"));
    let _ = std::fs::remove_file(path.with_extension("spec"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.find(RESULT_TAG).map(|i| l[i + RESULT_TAG.len()..].trim()));
    Ended::Done(match line {
        Some(l) => match l.split_once(' ') {
            Some(("ok", rest)) => {
                let mut w = rest.split(' ');
                let name = w.next().unwrap_or("");
                let seeded = match w.next() {
                    Some("seed=found") => Some(true),
                    Some("seed=missed") => Some(false),
                    _ => None,
                };
                OUTCOMES
                    .iter()
                    .find(|o| format!("{o:?}") == name)
                    .map(|&outcome| Done {
                        outcome,
                        seeded,
                        verdict: None,
                        message: None,
                    })
                    .ok_or_else(|| format!("the child answered {l}"))
            }
            Some((_, why)) => Err(why.to_string()),
            None => Err(format!("the child answered {l}")),
        },
        None => {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let last = stderr.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("");
            Err(format!(
                "the process ended with {} and no result: {}",
                out.status,
                shorten(last, 200)
            ))
        }
    })
}

/// One case of the fuzzer, in a child process (see [`run_isolated`]); without the variable
/// that names the case, nothing.
#[test]
#[ignore = "run by the fuzzer in a child process"]
fn isolated_case() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let spec = read_spec(std::path::Path::new(&path));
    let line = match run_guarded(spec) {
        Ended::Done(Ok(d)) => format!(
            "ok {:?} {}",
            d.outcome,
            match d.seeded {
                Some(true) => "seed=found",
                Some(false) => "seed=missed",
                None => "-",
            }
        ),
        Ended::Done(Err(why)) => format!("broken {}", shorten(&why, 2000)),
        Ended::Hung => format!("broken took more than {CASE_LIMIT:?}"),
    };
    println!("\n{RESULT_TAG} {line}");
}

// ---------------------------------------------------------------------------------------------
// Mutations of the shipped configurations.

/// One mutated configuration (bytes): 1 to 3 structural mutations, sometimes byte damage.
fn mutated(text: &str, r: &mut ChaCha8Rng) -> Vec<u8> {
    let mut doc = toml::Value::Table(text.parse().expect("a shipped configuration parses"));
    for _ in 0..r.random_range(1..=3) {
        mutate(&mut doc, r);
    }
    let mut bytes = match toml::to_string(&doc) {
        Ok(s) => s.into_bytes(),
        // A document TOML cannot write (e.g. an empty key path): keep the text of a key.
        Err(_) => b"[pso]\nparticles = 3\n".to_vec(),
    };
    if r.random_bool(0.15) {
        damage(&mut bytes, r);
    }
    bytes
}

// ---------------------------------------------------------------------------------------------
// Expressions.

fn pick<'a, T>(r: &mut ChaCha8Rng, xs: &'a [T]) -> &'a T {
    &xs[r.random_range(0..xs.len())]
}

/// A number as the parser reads them.
fn number_text(r: &mut ChaCha8Rng) -> String {
    match r.random_range(0..8) {
        0 => r.random_range(0..10).to_string(),
        1 => format!("{:.3}", r.random::<f64>() * 10.0),
        2 => format!("{:e}", 10f64.powf(r.random_range(-8.0..8.0))),
        3 => ".5".into(),
        4 => "2E+3".into(),
        5 => "1.5e-3".into(),
        6 => "0".into(),
        _ => r.random_range(1..100).to_string(),
    }
}

/// A random expression tree over `names`, the parser's operators, functions and powers.
fn tree(r: &mut ChaCha8Rng, names: &[String], depth: u32) -> String {
    if depth == 0 || r.random_bool(0.25) {
        return match r.random_range(0..7) {
            0..=3 if !names.is_empty() => pick(r, names).clone(),
            4 => "pi".into(),
            _ => number_text(r),
        };
    }
    let d = depth - 1;
    match r.random_range(0..10) {
        0..=3 => {
            let op = *pick(r, &["+", "-", "*", "/"]);
            let (a, b) = (tree(r, names, d), tree(r, names, d));
            let sp = *pick(r, &["", " "]);
            if r.random_bool(0.5) {
                format!("({a}{sp}{op}{sp}{b})")
            } else {
                format!("{a}{sp}{op}{sp}{b}")
            }
        }
        4 => format!("{}{}", pick(r, &["-", "+", "- "]), tree(r, names, d)),
        5 => format!(
            "{}({})",
            pick(r, &["sqrt", "exp", "sin", "cos"]),
            tree(r, names, d)
        ),
        6 => format!(
            "({})^{}",
            tree(r, names, d),
            pick(
                r,
                &["2", "3", "-1", "-2", "0", "(1+1)", "64", "-64", "-(2)"]
            )
        ),
        7 => format!("{}^{}", tree(r, names, 0), pick(r, &["2", "-1", "3"])),
        _ => format!("({})", tree(r, names, d)),
    }
}

/// An expression of one class, whether it nests past [`ISOLATE_NESTING`], for an entry
/// over `names` (the symbols it may read).
fn expression(r: &mut ChaCha8Rng, names: &[String]) -> (&'static str, String, bool) {
    let name = if names.is_empty() {
        "k".to_string()
    } else {
        pick(r, names).clone()
    };
    let s = |x: &str| x.to_string();
    match r.random_range(0..100) {
        0..=39 => {
            let depth = r.random_range(1..=7);
            ("tree", tree(r, names, depth), false)
        }
        40..=47 => {
            let digits = |r: &mut ChaCha8Rng, n: usize| -> String {
                (0..n)
                    .map(|i| char::from(b'0' + r.random_range(u8::from(i == 0)..10)))
                    .collect()
            };
            let v = match r.random_range(0..16) {
                0 => s("1e308"),
                1 => s("-1e308"),
                2 => s("1.7976931348623157e308"),
                3 => s("1e309"),
                4 => s("4.9e-324"),
                5 => s("1e-400"),
                6 => digits(r, 300),
                7 => {
                    let n = r.random_range(309..2000);
                    digits(r, n)
                }
                8 => format!("0.{}1", "0".repeat(r.random_range(300..1000))),
                9 => s("1e99999999999999999999"),
                10 => s("1e-99999999999999999999"),
                11 => format!("{} * {name}", digits(r, 300)),
                12 => format!("{name} / {}", digits(r, 300)),
                13 => format!("1{}", "0".repeat(r.random_range(1000..100_000))),
                14 => format!("{name} * 1e308 * 1e308"),
                _ => format!("{name} + 1e308 - 1e308"),
            };
            ("huge literal", v, false)
        }
        48..=57 => {
            let v = match r.random_range(0..20) {
                0 => format!("{name}{name}"),
                1 => name.to_uppercase(),
                2 => format!("{name}_"),
                3 => s("µ"),
                4 => format!("{name}\u{303}"),
                5 => "a".repeat(r.random_range(100..20_000)),
                6 => s("u"),
                7 => s("x1"),
                8 => format!("log({name})"),
                9 => s("sqrt"),
                10 => s("sqrt()"),
                11 => format!("sin({name}, {name})"),
                12 => s("pi(1)"),
                13 => s("e"),
                14 => s("inf"),
                15 => s("NaN"),
                16 => format!("{name} + zz"),
                17 => format!("Sqrt({name})"),
                18 => format!("{name}.x"),
                _ => format!("{}({name})", "f".repeat(r.random_range(1..5000))),
            };
            ("unknown name", v, false)
        }
        58..=66 => {
            let v = *pick(
                r,
                &[
                    "k^",
                    "^k",
                    "k**2",
                    "k//2",
                    "k^^2",
                    "k^-",
                    "1e",
                    "1e+",
                    "1.2.3",
                    "..5",
                    "k)",
                    "(k",
                    "k()",
                    "2(k)",
                    "k k",
                    "1 2",
                    "()",
                    "+",
                    "-",
                    "*k",
                    "k*",
                    "(((k))",
                    ")(",
                    "k^(1/0)",
                    "k^(0/0)",
                    "k^0.5",
                    "k^65",
                    "k^(2^7)",
                    "k^(1e308)",
                    "k^k",
                    "k^-65",
                    "k^(-64)",
                    "k^(64)",
                    "2^2^2^2^2",
                    "k^(3-1)^2",
                    "k^+2",
                    "1.e3",
                    "1.",
                    ".e1",
                    "1e3.5",
                    "0x10",
                    "1_000",
                    "k;1",
                    "k,1",
                    "[k]",
                    "{k}",
                    "k = 1",
                    "k == 1",
                    "k < 1",
                    "k!",
                    "|k|",
                    "k%2",
                    "#k",
                    "k'",
                    "\"k\"",
                ],
            );
            ("malformed", v.replace('k', &name), false)
        }
        67..=71 => {
            let v = *pick(
                r,
                &[
                    "",
                    " ",
                    "\t",
                    "\n",
                    "  \u{3000} ",
                    "\u{0}",
                    "\u{feff}",
                    "\u{2028}",
                ],
            );
            ("empty", v.to_string(), false)
        }
        72..=79 => {
            let v = match r.random_range(0..16) {
                0 => format!("{name}\u{202e}"),
                1 => format!("{name}\u{3000}+1"),
                2 => s("１"),
                3 => format!("{name}٣"),
                4 => s("ǅ"),
                5 => format!("{name}\u{feff}"),
                6 => s("𝑘"),
                7 => format!("{name}\u{0}1"),
                8 => format!("{name}\r\n+1"),
                9 => format!("{name}\n+1"),
                10 => format!("{name}\u{7f}"),
                11 => format!("{name}\u{85}+1"),
                12 => format!("\u{2028}{name}"),
                13 => format!("{name} − 1"),
                14 => format!("{name} × 2"),
                _ => format!("{name}\u{1b}[31m"),
            };
            ("unicode", v, false)
        }
        80..=87 => {
            let v = *pick(
                r,
                &[
                    "1/0",
                    "0/0",
                    "-1/0",
                    "sqrt(-1)",
                    "sqrt(-k)",
                    "exp(1000)",
                    "exp(-1000)",
                    "k/(k-k)",
                    "1e308*1e308",
                    "sin(1e308)",
                    "cos(1e300)",
                    "exp(exp(exp(k)))",
                    "k^-64",
                    "(k-k)^-1",
                    "0^0",
                    "0^-1",
                    "k^64*1e300",
                    "1e-320/1e-320",
                    "exp(k*700)",
                    "k*1e-308*1e-308",
                    "1/(k - k + 1e-300)",
                    "sqrt(k - k)",
                    "(k*1e200)^2",
                ],
            );
            ("hazard", v.replace('k', &name), false)
        }
        88..=93 => {
            let n = 10f64.powf(r.random_range(2.0..4.7)) as usize;
            let v = match r.random_range(0..4) {
                0 => vec![name.as_str(); n].join("+"),
                1 => vec![name.as_str(); n].join("*"),
                2 => vec!["1"; n].join(" - "),
                _ => (0..n)
                    .map(|_| tree(r, names, 1))
                    .collect::<Vec<_>>()
                    .join(" + "),
            };
            ("long flat", v, false)
        }
        _ => {
            let n = 10f64.powf(r.random_range(1.0..5.2)) as usize;
            let v = match r.random_range(0..7) {
                0 => format!("{}{name}{}", "(".repeat(n), ")".repeat(n)),
                1 => format!("{}{name}", "-".repeat(n)),
                2 => format!("{name}{}", "^1".repeat(n)),
                3 => format!("{}{name}{}", "sqrt(".repeat(n), ")".repeat(n)),
                4 => format!("{}{name}{}", "-(".repeat(n), ")".repeat(n)),
                5 => format!("{}{name}{}", "(".repeat(n), ")".repeat(n - 1)),
                _ => format!("{}1{}", "(1+".repeat(n), ")".repeat(n)),
            };
            ("deep nesting", v, n > ISOLATE_NESTING)
        }
    }
}

/// The keys of a table, as strings.
fn keys(v: Option<&toml::Value>) -> Vec<String> {
    v.and_then(|v| v.as_table())
        .map(|t| t.keys().cloned().collect())
        .unwrap_or_default()
}

fn strings(v: Option<&toml::Value>) -> Vec<String> {
    v.and_then(|v| v.as_array())
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

/// A place for an expression in a typed plant: its path, its key as messages name it, and
/// whether it belongs to the nonlinear model.
struct Slot {
    path: Vec<Step>,
    key: String,
    nonlinear: bool,
}

fn k(s: &str) -> Step {
    Step::Key(s.to_string())
}

/// Every entry of a typed plant that takes an expression.
fn slots(doc: &toml::Value) -> Vec<Slot> {
    let mut out = Vec::new();
    let plant = doc.get("plant");
    let arr = |x: Option<&toml::Value>| x.and_then(|v| v.as_array()).map_or(0, |a| a.len());
    for m in ["A", "E"] {
        if let Some(rows) = plant.and_then(|p| p.get(m)).and_then(|v| v.as_array()) {
            for (i, row) in rows.iter().enumerate() {
                for j in 0..row.as_array().map_or(0, |a| a.len()) {
                    out.push(Slot {
                        path: vec![k("plant"), k(m), Step::Index(i), Step::Index(j)],
                        key: format!("plant.{m}[{i}][{j}]"),
                        nonlinear: false,
                    });
                }
            }
        }
    }
    for v in ["B", "C", "num", "den"] {
        for i in 0..arr(plant.and_then(|p| p.get(v))) {
            out.push(Slot {
                path: vec![k("plant"), k(v), Step::Index(i)],
                key: format!("plant.{v}[{i}]"),
                nonlinear: false,
            });
        }
    }
    for d in keys(plant.and_then(|p| p.get("define"))) {
        out.push(Slot {
            path: vec![k("plant"), k("define"), k(&d)],
            key: format!("plant.define.{d}"),
            nonlinear: false,
        });
    }
    let nl = plant.and_then(|p| p.get("nonlinear"));
    if nl.is_some() {
        for v in ["derivatives", "equilibrium"] {
            for i in 0..arr(nl.and_then(|t| t.get(v))) {
                out.push(Slot {
                    path: vec![k("plant"), k("nonlinear"), k(v), Step::Index(i)],
                    key: format!("plant.nonlinear.{v}[{i}]"),
                    nonlinear: true,
                });
            }
        }
        for d in keys(nl.and_then(|t| t.get("define"))) {
            out.push(Slot {
                path: vec![k("plant"), k("nonlinear"), k("define"), k(&d)],
                key: format!("plant.nonlinear.define.{d}"),
                nonlinear: true,
            });
        }
        if nl.and_then(|t| t.get("input")).is_some() {
            out.push(Slot {
                path: vec![k("plant"), k("nonlinear"), k("input")],
                key: "plant.nonlinear.input".into(),
                nonlinear: true,
            });
        }
        if let Some(sig) = plant
            .and_then(|p| p.get("signals"))
            .and_then(|v| v.as_array())
        {
            for (i, s) in sig.iter().enumerate() {
                if s.get("nonlinear").is_some() {
                    out.push(Slot {
                        path: vec![k("plant"), k("signals"), Step::Index(i), k("nonlinear")],
                        key: format!("plant.signals[{i}].nonlinear"),
                        nonlinear: true,
                    });
                }
            }
        }
    }
    out
}

/// A typed base with one entry replaced by an expression (sometimes a new definition, an E
/// added, or an input at the operating point added).
fn expression_case(base: &Base, r: &mut ChaCha8Rng) -> Case {
    let mut doc = toml::Value::Table(base.text.parse().expect("a shipped configuration parses"));
    let plant = doc.get("plant");
    let mut linear_names = keys(plant.and_then(|p| p.get("parameters")));
    linear_names.extend(keys(plant.and_then(|p| p.get("define"))));
    let nl = plant.and_then(|p| p.get("nonlinear"));
    let mut nl_names = linear_names.clone();
    nl_names.extend(strings(nl.and_then(|t| t.get("states"))));
    nl_names.extend(keys(nl.and_then(|t| t.get("define"))));
    nl_names.push("u".into());
    let n = plant
        .and_then(|p| p.get("A"))
        .and_then(|a| a.as_array())
        .map_or(0, |a| a.len());
    let plant_t = doc
        .get_mut("plant")
        .and_then(|p| p.as_table_mut())
        .expect("a typed plant");
    // Sometimes a place the file leaves out: an E (the identity), a new definition, an input
    // at the operating point.
    match r.random_range(0..10) {
        0 if n > 0 && !plant_t.contains_key("E") => {
            let rows: Vec<toml::Value> = (0..n)
                .map(|i| {
                    toml::Value::Array(
                        (0..n)
                            .map(|j| toml::Value::Integer(i64::from(i == j)))
                            .collect(),
                    )
                })
                .collect();
            plant_t.insert("E".into(), toml::Value::Array(rows));
        }
        1 => {
            let d = plant_t
                .entry("define")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(t) = d.as_table_mut() {
                t.insert("zz".into(), toml::Value::Integer(1));
            }
        }
        2 => {
            if let Some(t) = plant_t.get_mut("nonlinear").and_then(|v| v.as_table_mut())
                && !t.contains_key("input")
            {
                t.insert("input".into(), toml::Value::Integer(0));
            }
        }
        _ => {}
    }
    let all = slots(&doc);
    let slot = &all[r.random_range(0..all.len())];
    let names = if slot.nonlinear {
        &nl_names
    } else {
        &linear_names
    };
    let (class, text, isolated) = expression(r, names);
    if let Some(v) = get_mut(&mut doc, &slot.path) {
        *v = toml::Value::String(text);
    }
    let bytes = toml::to_string(&doc)
        .expect("a document of strings writes")
        .into_bytes();
    Case {
        label: base.name.clone(),
        class,
        spec: Spec {
            bytes,
            gains: base.gains.clone(),
            nonlinear: slot.nonlinear,
            key: Some(slot.key.clone()),
        },
        isolated,
        base: Some(base.normal.clone()),
    }
}

// ---------------------------------------------------------------------------------------------
// Random plants: transfer functions and descriptor-form state space.

/// The TOML of a parameter name for a random plant.
const PARAMS: [&str; 4] = ["a", "b", "c", "kk"];

/// A parameter set: names, nominal values, boxes (some left out, some inverted, some points).
struct Params {
    /// Only valid values and ranges, so the case reaches the analysis unless its plant is
    /// the reason to refuse it; otherwise some of each are wrong as well.
    clean: bool,
    names: Vec<String>,
    value: Vec<f64>,
    range: Vec<Option<[f64; 2]>>,
}

fn random_params(r: &mut ChaCha8Rng) -> Params {
    let clean = r.random_bool(0.75);
    let np = r.random_range(1..=3);
    let names: Vec<String> = PARAMS[..np].iter().map(|s| s.to_string()).collect();
    let value: Vec<f64> = (0..np)
        .map(|_| {
            let m = 10f64.powf(r.random_range(-2.0..2.0));
            if !clean && r.random_bool(0.3) { -m } else { m }
        })
        .collect();
    let range = value
        .iter()
        .map(|&v| {
            if r.random_bool(0.25) {
                return None;
            }
            let w = if clean {
                *pick(r, &[0.1, 0.5, 0.9])
            } else {
                *pick(r, &[0.1, 0.5, 0.9, 2.0])
            };
            let (lo, hi) = (v - w * v.abs(), v + w * v.abs());
            Some(match r.random_range(0..if clean { 3 } else { 6 }) {
                3 => [hi, lo],
                4 => [v, v],
                5 => [lo * 1e300, hi * 1e300],
                _ => [lo, hi],
            })
        })
        .collect();
    Params {
        clean,
        names,
        value,
        range,
    }
}

fn toml_float(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else if x.is_nan() {
        "nan".into()
    } else if x > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

/// A random coefficient: a number, a parameter, or an expression of the parameters (TOML).
fn coefficient(r: &mut ChaCha8Rng, p: &Params) -> String {
    let name = pick(r, &p.names).clone();
    match r.random_range(0..12) {
        0..=1 => "0".into(),
        2..=4 => {
            let m = 10f64.powf(r.random_range(-6.0..6.0));
            toml_float(if r.random_bool(0.3) { -m } else { m })
        }
        5 => r.random_range(-5..=5).to_string(),
        6..=7 => format!("\"{name}\""),
        8..=10 => {
            let d = r.random_range(1..=3);
            format!("\"{}\"", tree(r, &p.names, d))
        }
        _ => {
            let (class, text, _) = expression(r, &p.names);
            if p.clean || class == "deep nesting" || class == "long flat" {
                format!("\"{name}\"")
            } else {
                toml::Value::String(text).to_string()
            }
        }
    }
}

/// A leading coefficient that may vanish: at nominal, at a corner of Q, inside Q.
fn leading(r: &mut ChaCha8Rng, p: &Params) -> (&'static str, String) {
    let k = r.random_range(0..p.names.len());
    let (name, v) = (&p.names[k], p.value[k]);
    let inside = p.range[k].map_or(v, |[lo, hi]| 0.5 * (lo + hi) + 0.1 * (hi - lo));
    let corner = p.range[k].map_or(v, |[lo, _]| lo);
    match r.random_range(0..16) {
        0 => ("leading 0", "0".into()),
        1 => ("leading 0", "0.0".into()),
        2 => ("leading 0", "\"0*a\"".into()),
        3 => ("leading 0", format!("\"{name} - {name}\"")),
        4 => ("leading tiny", "1e-300".into()),
        5 => ("leading tiny", format!("\"{name}*1e-200\"")),
        6 => ("leading huge", "1e300".into()),
        7 => (
            "leading vanishes inside Q",
            format!("\"{name} - {}\"", toml_float(inside)),
        ),
        8 => (
            "leading vanishes at a corner",
            format!("\"{name} - {}\"", toml_float(corner)),
        ),
        9 => (
            "leading vanishes inside Q",
            format!("\"({name} - {})^2\"", toml_float(inside)),
        ),
        10 => ("leading parameter", format!("\"{name}\"")),
        11 => ("leading negative", format!("\"-{name}\"")),
        _ => ("leading number", coefficient(r, p)),
    }
}

fn list_text(xs: &[String]) -> String {
    format!("[{}]", xs.join(", "))
}

/// The sections every random plant shares: parameters, Q, the reference, small design and
/// simulation settings.
fn common_sections(r: &mut ChaCha8Rng, p: &Params) -> String {
    let mut s = String::from("[plant.parameters]\n");
    for (n, v) in p.names.iter().zip(&p.value) {
        match r.random_range(0..4) {
            0 => s += &format!("{n} = {}\n", toml_float(*v)),
            1 => {
                s += &format!(
                    "{n} = {{ value = {}, domain = \"positive\" }}\n",
                    toml_float(*v)
                )
            }
            2 => {
                s += &format!(
                    "{n} = {{ value = {}, domain = \"real\", unit = \"1\" }}\n",
                    toml_float(*v)
                )
            }
            _ => {
                s += &format!(
                    "{n} = {{ value = {}, domain = \"non-negative\" }}\n",
                    toml_float(*v)
                )
            }
        }
    }
    if r.random_bool(0.2) {
        let d = r.random_range(1..=3);
        s += &format!("[plant.define]\nzz = \"{}\"\n", tree(r, &p.names, d));
    }
    if r.random_bool(0.2) {
        s += &format!(
            "[plant.limits]\ninput = {}\n",
            if p.clean {
                pick(r, &["1.0", "[-0.5, 2.0]", "1e-6", "1e300"])
            } else {
                pick(r, &["1.0", "[-0.5, 2.0]", "1e-6", "1e300", "[0.0, 1.0]"])
            }
        );
    }
    s += "[uncertainty]\n";
    for (n, range) in p.names.iter().zip(&p.range) {
        if let Some([lo, hi]) = range {
            s += &format!("{n} = [{}, {}]\n", toml_float(*lo), toml_float(*hi));
        }
    }
    s += match r.random_range(0..5) {
        0 => {
            "[reference]\nd = [0.0, 0.0]\nx0 = [0.0, 0.1]\n[controller]\nrealization = \"augmented\"\n"
        }
        1 => "[reference]\nd = [0.0, 1.0]\nx0 = [0.0, 0.5]\n",
        2 => "[reference]\nd = [2.0, 1.0]\nx0 = [0.0, 1.0]\n",
        _ => "[reference]\nd = [0.0]\nx0 = [1.0]\n",
    };
    s += &format!(
        "[design]\ngrid_levels = 2\nsamples = 20\nmin_decay = {}\n",
        pick(r, &["0.0", "0.0", "0.0", "0.1", "10.0"])
    );
    s += "[montecarlo]\nsampling = \"uniform\"\nhorizon = 2.0\ndt = 0.002\n";
    s
}

/// A random transfer-function plant.
fn transfer_function_case(r: &mut ChaCha8Rng) -> Case {
    let p = random_params(r);
    let n = r.random_range(1..=6);
    let (class, lead) = leading(r, &p);
    let mut den = vec![lead];
    den.extend((0..n).map(|_| coefficient(r, &p)));
    let m = match r.random_range(0..if p.clean { 2 } else { 20 }) {
        18 => n + 1,
        19 => 0,
        _ => r.random_range(1..=n),
    };
    let mut num: Vec<String> = (0..m).map(|_| coefficient(r, &p)).collect();
    if r.random_bool(0.1) {
        num.insert(0, "0".into());
    }
    let form = match r.random_range(0..if p.clean { 9 } else { 10 }) {
        0..=3 => "",
        4..=6 => "form = \"controllable\"\n",
        7..=8 => "form = \"observable\"\n",
        _ => "form = \"balanced\"\n",
    };
    let text = format!(
        "[plant]\nmodel = \"transfer-function\"\nname = \"fuzz-tf\"\nnum = {}\nden = {}\n{form}{}",
        list_text(&num),
        list_text(&den),
        common_sections(r, &p)
    );
    Case {
        label: "random transfer function".into(),
        class,
        spec: Spec {
            bytes: text.into_bytes(),
            gains: Gains::Seeded,
            nonlinear: false,
            key: None,
        },
        isolated: false,
        base: None,
    }
}

/// A random descriptor-form plant E x' = A x + B u, y = C x.
fn descriptor_case(r: &mut ChaCha8Rng) -> Case {
    let p = random_params(r);
    let n = r.random_range(1..=4);
    let matrix = |r: &mut ChaCha8Rng,
                  f: &mut dyn FnMut(&mut ChaCha8Rng, usize, usize) -> String| {
        let rows: Vec<String> = (0..n)
            .map(|i| list_text(&(0..n).map(|j| f(r, i, j)).collect::<Vec<_>>()))
            .collect();
        list_text(&rows)
    };
    let a = matrix(r, &mut |r, _, _| coefficient(r, &p));
    let b = list_text(&(0..n).map(|_| coefficient(r, &p)).collect::<Vec<_>>());
    let c = list_text(
        &(0..n)
            .map(|i| {
                if i == 0 {
                    "1".into()
                } else {
                    coefficient(r, &p)
                }
            })
            .collect::<Vec<_>>(),
    );
    let sing = r.random_range(0..n);
    let (class, e) = match r.random_range(0..if p.clean { 7 } else { 8 }) {
        0 => (
            "E identity",
            matrix(r, &mut |_, i, j| u8::from(i == j).to_string()),
        ),
        1 => (
            "E diagonal of parameters",
            matrix(r, &mut |r, i, j| {
                if i == j {
                    format!("\"{}\"", pick(r, &p.names))
                } else {
                    "0".into()
                }
            }),
        ),
        2 => (
            "E mass matrix",
            matrix(r, &mut |_, i, j| {
                let (x, y) = (&p.names[0], &p.names[p.names.len() - 1]);
                if i == j {
                    format!("\"{x} + {y}^2 + 1\"")
                } else {
                    format!("\"{x}*{y}/4\"")
                }
            }),
        ),
        3 => (
            "E singular",
            matrix(r, &mut |_, i, j| {
                if i == sing {
                    "0".into()
                } else {
                    u8::from(i == j).to_string()
                }
            }),
        ),
        4 => {
            let (l, lead) = leading(r, &p);
            let class = match l {
                "leading 0" => "E singular",
                "leading vanishes inside Q" => "E singular inside Q",
                "leading vanishes at a corner" => "E singular at a corner",
                _ => "E random diagonal",
            };
            (
                class,
                matrix(r, &mut |_, i, j| {
                    if i == j && i == sing {
                        lead.clone()
                    } else {
                        u8::from(i == j).to_string()
                    }
                }),
            )
        }
        5 => ("E random", matrix(r, &mut |r, _, _| coefficient(r, &p))),
        6 => ("E absent", String::new()),
        _ => ("E wrong shape", "[[1, 0], [0]]".to_string()),
    };
    let e = if e.is_empty() {
        String::new()
    } else {
        format!("E = {e}\n")
    };
    let text = format!(
        "[plant]\nmodel = \"state-space\"\nname = \"fuzz-descriptor\"\nA = {a}\nB = {b}\nC = {c}\n{e}{}",
        common_sections(r, &p)
    );
    Case {
        label: "random descriptor plant".into(),
        class,
        spec: Spec {
            bytes: text.into_bytes(),
            gains: Gains::Seeded,
            nonlinear: false,
            key: None,
        },
        isolated: false,
        base: None,
    }
}

// ---------------------------------------------------------------------------------------------
// The suites.

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

type Counts = BTreeMap<Outcome, usize>;

/// What one suite found.
#[derive(Default)]
struct Tally {
    by_label: BTreeMap<String, Counts>,
    by_class: BTreeMap<String, Counts>,
    /// The first message of each class and outcome of rejection.
    samples: BTreeMap<(String, Outcome), Vec<String>>,
    seeds: [usize; 2],
    verdicts: BTreeMap<String, usize>,
    isolated: usize,
    /// A signature of each kind of broken contract, with its count and first case.
    failures: BTreeMap<String, (usize, String)>,
    broken: usize,
    hung: usize,
    cases: u64,
    slowest: (Duration, String),
}

/// A broken contract's kind: its text with the values masked
/// (numbers as `#`, what is quoted as `…`), cut short.
fn signature(why: &str) -> String {
    let mut s = String::new();
    let mut last_digit = false;
    let mut quote: Option<char> = None;
    for c in why.chars() {
        if let Some(q) = quote {
            if c == q {
                s.push('…');
                s.push(c);
                quote = None;
            }
            continue;
        }
        if c == '`' || c == '"' {
            quote = Some(c);
            s.push(c);
            continue;
        }
        let d = c.is_ascii_digit();
        if !(d && last_digit) {
            s.push(if d { '#' } else { c });
        }
        last_digit = d;
        if s.chars().count() >= 110 {
            break;
        }
    }
    shorten(&s, 110)
}

/// The lines of `text` that are not lines of `base`, as `+ line`, then those of `base` that
/// are not lines of `text`, as `- line`: a mutated case as its difference from its base.
fn difference(text: &str, base: &str) -> String {
    let a: std::collections::BTreeSet<&str> = base.lines().collect();
    let b: std::collections::BTreeSet<&str> = text.lines().collect();
    let mut out: Vec<String> = text
        .lines()
        .filter(|l| !a.contains(l))
        .map(|l| format!("+ {l}"))
        .collect();
    out.extend(
        base.lines()
            .filter(|l| !b.contains(l))
            .map(|l| format!("- {l}")),
    );
    out.join("\n")
}

/// With `HIPSO_FUZZ_DUMP` set to a directory, write a case's bytes there in full.
fn dump(id: &str, bytes: &[u8]) {
    if let Ok(dir) = std::env::var("HIPSO_FUZZ_DUMP") {
        let _ = std::fs::create_dir_all(&dir);
        let _ = std::fs::write(format!("{dir}/{id}.toml"), bytes);
    }
}

/// Run `cases` cases of a suite (`make` builds case i from its own ChaCha8 stream) and print
/// its classes and counts.
fn run_suite(suite: &str, salt: u64, cases: u64, make: &dyn Fn(&mut ChaCha8Rng) -> Case) -> Tally {
    let seed = env_number("HIPSO_FUZZ_SEED", 9);
    let mut t = Tally::default();
    let start = Instant::now();
    let only = std::env::var("HIPSO_FUZZ_ONLY")
        .ok()
        .and_then(|s| s.parse().ok());
    for i in 0..cases {
        if only.is_some_and(|k: u64| k != i) {
            continue;
        }
        let mut r = ChaCha8Rng::seed_from_u64(seed ^ salt);
        r.set_stream(i);
        let case = make(&mut r);
        let id = format!("{suite}-{i}");
        let began = Instant::now();
        let ended = if case.isolated {
            t.isolated += 1;
            run_isolated(&case.spec, &id)
        } else {
            run_guarded(case.spec.clone())
        };
        let took = began.elapsed();
        if took > t.slowest.0 {
            dump(&format!("slowest-{suite}"), &case.spec.bytes);
            t.slowest = (took, format!("{id} ({}, {})", case.label, case.class));
        }
        t.cases += 1;
        let result = match ended {
            Ended::Done(r) => r,
            Ended::Hung => {
                t.hung += 1;
                Err(format!("took more than {CASE_LIMIT:?}"))
            }
        };
        match result {
            Ok(d) => {
                *t.by_label
                    .entry(case.label.clone())
                    .or_default()
                    .entry(d.outcome)
                    .or_default() += 1;
                *t.by_class
                    .entry(case.class.to_string())
                    .or_default()
                    .entry(d.outcome)
                    .or_default() += 1;
                if let Some(m) = &d.message {
                    let v = t
                        .samples
                        .entry((case.class.to_string(), d.outcome))
                        .or_default();
                    let m = shorten(&squeeze(m), 300);
                    if v.len() < 4 && !v.contains(&m) {
                        v.push(m);
                    }
                }
                if let Some(s) = d.seeded {
                    t.seeds[usize::from(!s)] += 1;
                }
                if let Some(v) = d.verdict {
                    *t.verdicts.entry(format!("{v:?}")).or_default() += 1;
                }
            }
            Err(why) => {
                t.broken += 1;
                let raw = String::from_utf8_lossy(&case.spec.bytes);
                let text = squeeze(&match &case.base {
                    Some(b) => difference(&raw, b),
                    None => raw.to_string(),
                });
                dump(&id, &case.spec.bytes);
                let entry = t.failures.entry(signature(&why)).or_insert_with(|| {
                    (
                        0,
                        format!(
                            "case {id} (seed {seed}; {}, {}): {}\n{}",
                            case.label,
                            case.class,
                            shorten(&squeeze(&why), 600),
                            if text.len() > 3000 {
                                shorten(&text, 3000)
                            } else {
                                text.to_string()
                            }
                        ),
                    )
                });
                entry.0 += 1;
            }
        }
        if t.hung >= MAX_HUNG {
            break;
        }
    }
    eprintln!(
        "fuzz {suite}: {} cases (seed {seed}) in {:.1} s, {} in a child process, slowest {:.3} s ({}), {} broken{}",
        t.cases,
        start.elapsed().as_secs_f64(),
        t.isolated,
        t.slowest.0.as_secs_f64(),
        t.slowest.1,
        t.broken,
        if t.hung >= MAX_HUNG {
            format!(" (stopped after {} cases still running)", t.hung)
        } else {
            String::new()
        }
    );
    for (label, c) in &t.by_label {
        eprintln!("  {label}: {c:?}");
    }
    eprintln!("  by class:");
    for (class, c) in &t.by_class {
        eprintln!("    {class}: {c:?}");
    }
    if !t.verdicts.is_empty() {
        eprintln!("  certificates ({CERTIFY_BOXES} boxes): {:?}", t.verdicts);
    }
    if t.seeds != [0, 0] {
        eprintln!(
            "  LQR seeds: {} found, {} none (zero gains)",
            t.seeds[0], t.seeds[1]
        );
    }
    if std::env::var_os("HIPSO_FUZZ_VERBOSE").is_some() {
        eprintln!("  a message of each class:");
        for ((class, o), ms) in &t.samples {
            for m in ms {
                eprintln!("    {class}, {o:?}: {m}");
            }
        }
    }
    for (sig, (count, first)) in &t.failures {
        eprintln!(
            "  BROKEN ×{count}: {sig}\n    first: {}",
            first.replace('\n', "\n    ")
        );
    }
    t
}

fn total(t: &Tally, o: Outcome) -> usize {
    t.by_label
        .values()
        .map(|c| c.get(&o).copied().unwrap_or(0))
        .sum()
}

/// Every case kept the contract; with enough cases, some were accepted and some refused.
fn assert_kept(suite: &str, t: &Tally) {
    assert!(
        t.failures.is_empty(),
        "fuzz {suite}: {} of {} cases broke the contract, in {} kinds (the first case of each above):\n{}",
        t.broken,
        t.cases,
        t.failures.len(),
        t.failures
            .iter()
            .map(|(sig, (n, f))| format!("×{n} {sig}: {}", f.lines().next().unwrap_or("")))
            .collect::<Vec<_>>()
            .join("\n")
    );
    if t.cases >= 200 {
        let refused = total(t, Outcome::RejectedAtLoad) + total(t, Outcome::RejectedByProblem);
        let accepted = total(t, Outcome::AcceptedStable) + total(t, Outcome::AcceptedUnstable);
        assert!(
            refused > 0 && accepted > 0,
            "fuzz {suite}: {refused} refused, {accepted} accepted"
        );
    }
}

fn cases_per_source() -> u64 {
    env_number("HIPSO_FUZZ_CASES", DEFAULT_CASES as u64)
}

/// Every shipped configuration, mutated.
#[test]
fn mutated_configurations_keep_the_contract() {
    let bases = bases();
    let n = bases.len() as u64;
    let t = run_suite("mutations", 0, cases_per_source() * n, &|r| {
        let b = &bases[r.random_range(0..bases.len())];
        Case {
            label: b.name.clone(),
            class: "mutation",
            spec: Spec {
                bytes: mutated(&b.text, r),
                gains: b.gains.clone(),
                nonlinear: false,
                key: None,
            },
            isolated: false,
            base: Some(b.normal.clone()),
        }
    });
    assert_kept("mutations", &t);
    // The mutations reach every stage: some cases load, some do not.
    if t.cases >= 200 {
        assert!(total(&t, Outcome::RejectedAtLoad) > 0);
    }
}

/// One entry of a typed plant (every shipped one) replaced by an expression.
#[test]
fn random_expressions_in_typed_plants_keep_the_contract() {
    let typed: Vec<Base> = bases().into_iter().filter(|b| is_typed(&b.text)).collect();
    assert!(typed.len() >= 4, "{} typed bases", typed.len());
    let n = typed.len() as u64;
    let t = run_suite("expressions", 0x5eed_e4b2, cases_per_source() * n, &|r| {
        let b = &typed[r.random_range(0..typed.len())];
        expression_case(b, r)
    });
    assert_kept("expressions", &t);
}

/// Random transfer functions and descriptor-form plants, with LQR seeds for gains.
#[test]
fn random_transfer_function_and_descriptor_plants_keep_the_contract() {
    let t = run_suite("random plants", 0x7f_de5c, 2 * cases_per_source(), &|r| {
        if r.random_bool(0.5) {
            transfer_function_case(r)
        } else {
            descriptor_case(r)
        }
    });
    assert_kept("random plants", &t);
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
