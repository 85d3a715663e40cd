//! `hipso compare`: the comparison study of Section 6 (Tables 2–4). Designs the five
//! controllers at nominal ([`crate::core::analysis::compare::design_available`]; one that has
//! no solution on this plant is named and left out), draws the Monte Carlo points
//! once per variation and runs every controller on them.

use super::output::{emit, outln};
use super::output::{num, print_json};
use super::{
    CliResult, Common, Gains, SamplingArg, check_horizon, flags_set, gains_or_paper, load_config,
    parse_band, parse_gains, parse_horizon, parse_non_negative, parse_runs, parse_seed,
    progress_bar, set, warn_problem,
};
use crate::core::analysis::compare::{
    CompareSettings, ControllerKind, ControllerSummary, Design, DesignRecord, DesignValue,
    VariationTable, design_available, run_study,
};
use crate::core::analysis::montecarlo::MonteCarloSettings;
use crate::core::config::limits;
use crate::core::error::HipsoError;
use crate::core::model::problem::Problem;
use clap::Args;
use serde_json::{Value, json};

#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    #[command(flatten)]
    pub common: Common,
    /// Variations in percent, comma-separated (default: compare.variations, 5,20,100).
    #[arg(long, value_delimiter = ',', value_parser = parse_non_negative, allow_hyphen_values = true)]
    pub variation: Option<Vec<f64>>,
    /// Draws per variation (the same draws for every controller).
    #[arg(long, value_parser = parse_runs, allow_negative_numbers = true)]
    pub runs: Option<u64>,
    #[arg(long, value_enum)]
    pub sampling: Option<SamplingArg>,
    #[arg(long, value_parser = parse_seed, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Settling band as a fraction of the peak (default montecarlo.settling_band).
    #[arg(long, value_parser = parse_band, allow_negative_numbers = true)]
    pub band: Option<f64>,
    /// Simulated time, seconds (default montecarlo.horizon).
    #[arg(long, value_parser = parse_horizon, allow_negative_numbers = true)]
    pub horizon: Option<f64>,
    /// Gains of the proposed controller in the configured realization (default: the paper's).
    #[arg(long, value_parser = parse_gains, allow_hyphen_values = true)]
    pub gains: Option<Gains>,
    /// Print the five designs (every number needed to rebuild each with another tool) and
    /// stop, without running the study.
    #[arg(long)]
    pub designs: bool,
}

/// A design as a JSON object: `law`, then each named value.
fn design_json(d: &DesignRecord) -> Value {
    let mut m = serde_json::Map::new();
    m.insert("law".into(), Value::String(d.law.clone()));
    for (name, v) in &d.values {
        let v = match v {
            DesignValue::Scalar(x) => num(*x),
            DesignValue::Vector(x) => Value::Array(x.iter().map(|v| num(*v)).collect()),
            DesignValue::Matrix(rows) => Value::Array(
                rows.iter()
                    .map(|r| Value::Array(r.iter().map(|v| num(*v)).collect()))
                    .collect(),
            ),
            DesignValue::Text(t) => Value::String(t.clone()),
        };
        m.insert(name.clone(), v);
    }
    Value::Object(m)
}

/// The `designs` object: one entry per controller, plus the Bryson scales they share.
fn designs_json(
    controllers: &[Box<dyn Design>],
    failed: &[(ControllerKind, HipsoError)],
    scales: &CompareSettings,
) -> Value {
    let mut m = serde_json::Map::new();
    for c in controllers {
        m.insert(c.kind().id().into(), design_json(&c.record()));
    }
    for (kind, e) in failed {
        m.insert(kind.id().into(), json!({ "error": e.to_string() }));
    }
    m.insert(
        "bryson_scales".into(),
        json!({
            "state_max": scales.state_max.iter().map(|v| num(*v)).collect::<Vec<_>>(),
            "input_max": num(scales.input_max),
            "error_max": num(scales.error_max),
            "integral_max": num(scales.integral_max),
        }),
    );
    Value::Object(m)
}

/// A number with every digit (it reads back bit for bit), plain where that is short.
fn exact(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Numbers with every digit, comma-separated.
fn list(v: &[f64]) -> String {
    v.iter().map(|x| exact(*x)).collect::<Vec<_>>().join(", ")
}

/// The designs as text, a block per controller.
fn designs_text(
    controllers: &[Box<dyn Design>],
    failed: &[(ControllerKind, HipsoError)],
    scales: &CompareSettings,
    o: &mut String,
) {
    outln!(
        o,
        "Bryson scales (weights 1/scale^2): state_max = [{}], input_max = {}, error_max = {}, integral_max = {}",
        list(&scales.state_max),
        exact(scales.input_max),
        exact(scales.error_max),
        exact(scales.integral_max)
    );
    for c in controllers {
        let d = c.record();
        outln!(o);
        outln!(o, "{}: {}", c.kind().title(), d.law);
        for (name, v) in &d.values {
            match v {
                DesignValue::Scalar(x) => outln!(o, "  {name} = {}", exact(*x)),
                DesignValue::Vector(x) => outln!(o, "  {name} = [{}]", list(x)),
                DesignValue::Matrix(rows) => {
                    outln!(o, "  {name} =");
                    for r in rows {
                        outln!(o, "    [{}]", list(r));
                    }
                }
                DesignValue::Text(t) => outln!(o, "  {name} = {t}"),
            }
        }
    }
    for (kind, e) in failed {
        outln!(o);
        outln!(o, "{}: no design for this plant: {e}", kind.title());
    }
}

fn row_json(r: &ControllerSummary) -> Value {
    let a = &r.average;
    json!({
        "controller": r.controller.id(),
        "variation": r.variation,
        "runs": r.runs,
        "unstable_runs": r.unstable_runs,
        "steady_state_error": num(a.steady_state_error),
        "steady_state_error_resolution": num(a.steady_state_resolution()),
        "time_to_peak": num(a.time_to_peak),
        "settling_time": num(a.settling_time),
        "rise_time": num(a.rise_time),
        "mean_ise": num(a.ise),
    })
}

/// One table in the layout of Tables 2–4, plus the unstable count and the mean ISE; `unit` is
/// the plant output's.
pub fn format_table(t: &VariationTable, mc: &MonteCarloSettings, unit: &str) -> String {
    let mut s = format!(
        "Comparison study for {} % variation ({:?} sampling, {} runs, seed {}, horizon {} s, \
         settling band {} % of the peak)\n",
        t.variation,
        mc.sampling,
        t.runs,
        mc.seed,
        mc.horizon,
        mc.settling_band * 100.0
    );
    s.push_str(&format!(
        "  {:<38} {:>12} {:>10} {:>10} {:>10} {:>9} {:>11}\n",
        "Methodology",
        format!("SS err ({unit})"),
        "Peak t (s)",
        "Settle (s)",
        "Rise (s)",
        "Unstable",
        "Mean ISE"
    ));
    for r in &t.rows {
        let a = &r.average;
        // Below the simulation's resolution the figure is noise: its bound is printed.
        let ss = if a.steady_state_resolved() || !a.steady_state_error.is_finite() {
            format!("{:.3e}", a.steady_state_error)
        } else {
            format!("< {:.0e}", a.steady_state_resolution())
        };
        s.push_str(&format!(
            "  {:<38} {:>12} {:>10.4} {:>10.4} {:>10.4} {:>9} {:>11.4e}\n",
            r.controller.title(),
            ss,
            a.time_to_peak,
            a.settling_time,
            a.rise_time,
            format!("{}/{}", r.unstable_runs, r.runs),
            a.ise
        ));
        if !r.robust() {
            s.push_str(&format!(
                "  {:<38} not robust ({} of {} unstable); metrics over the {} stable runs\n",
                "",
                r.unstable_runs,
                r.runs,
                r.runs - r.unstable_runs
            ));
        }
    }
    s
}

pub fn run(args: &CompareArgs) -> CliResult<()> {
    let mut cfg = load_config(&args.common.config)?;
    flags_set(
        &mut cfg,
        &[
            ("montecarlo.runs", "--runs", args.runs.is_some()),
            ("montecarlo.horizon", "--horizon", args.horizon.is_some()),
            ("montecarlo.settling_band", "--band", args.band.is_some()),
            (
                "compare.variations",
                "--variation",
                args.variation.is_some(),
            ),
        ],
    );
    let problem = Problem::new(cfg)?;
    warn_problem(&problem);
    let f = gains_or_paper(&problem, &args.gains)?;
    check_horizon(args.horizon, problem.config.montecarlo.dt)?;
    let mut settings = problem.config.compare.clone();
    if let Some(v) = &args.variation {
        settings.variations = v.clone();
    }
    settings.validate().map_err(|e| problem.config.locate(e))?;
    let mut mc = MonteCarloSettings::from_config(&problem.config);
    mc.nonlinear = false;
    set(&mut mc.runs, args.runs.map(|r| r as usize));
    set(&mut mc.sampling, args.sampling.map(Into::into));
    set(&mut mc.horizon, args.horizon);
    set(&mut mc.settling_band, args.band);
    set(&mut mc.seed, args.seed);
    mc.validate().map_err(|e| problem.config.locate(e))?;
    limits::check_count(
        "--runs",
        "samples over the study (variations × 5 controllers × runs × horizon / dt)",
        settings.variations.len() as f64
            * 5.0
            * mc.runs as f64
            * limits::sim_samples(mc.horizon, mc.dt),
        limits::MAX_TOTAL_SAMPLES,
    )?;
    // The Bryson scales the configuration leaves out are sized once, here: the designs
    // then find nothing left to size.
    let scales = settings.sized_to(&problem, &f)?;
    let (controllers, failed) = design_available(&problem, &scales, &f)?;
    for (kind, e) in &failed {
        eprintln!(
            "hipso: warning: no {} design for this plant ({e}); the study runs without it",
            kind.title()
        );
    }
    if args.designs {
        if args.common.json {
            return print_json(&json!({ "designs": designs_json(&controllers, &failed, &scales) }));
        }
        let mut o = String::new();
        designs_text(&controllers, &failed, &scales, &mut o);
        return emit(&o);
    }
    let total = (settings.variations.len() * controllers.len() * mc.runs) as u64;
    let pb = progress_bar(total, "compare");
    let offset = std::sync::atomic::AtomicUsize::new(0);
    let progress = |done: usize| {
        pb.set_position((offset.load(std::sync::atomic::Ordering::Relaxed) + done) as u64)
    };
    let mut tables = Vec::with_capacity(settings.variations.len());
    for &v in &settings.variations {
        let t = run_study(&problem, &controllers, &mc, &[v], Some(&progress));
        offset.fetch_add(
            controllers.len() * mc.runs,
            std::sync::atomic::Ordering::Relaxed,
        );
        match t {
            Ok(mut t) => tables.append(&mut t),
            Err(e) => {
                pb.finish_and_clear();
                return Err(e.into());
            }
        }
    }
    pb.finish_and_clear();
    if args.common.json {
        let rows: Vec<Value> = tables
            .iter()
            .flat_map(|t| t.rows.iter().map(row_json))
            .collect();
        return print_json(&json!({
            "rows": rows,
            "designs": designs_json(&controllers, &failed, &scales),
        }));
    }
    let mut o = String::new();
    outln!(
        o,
        "hipso compare — every controller designed at nominal, tested unchanged on the same \
         seeded draws (linear plant)"
    );
    for c in &controllers {
        outln!(o, "  {}", c.summary());
    }
    for t in &tables {
        outln!(o);
        o.push_str(&format_table(t, &mc, problem.output_unit()));
    }
    emit(&o)
}
