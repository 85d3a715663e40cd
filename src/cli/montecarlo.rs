//! `hipso montecarlo`.

use super::output::{emit, fmt_q, outln};
use super::output::{named, num, print_json};
use super::{
    CliError, CliResult, Common, Gains, SamplingArg, check_horizon, flags_set, gains_or_paper,
    load_config, parse_angle, parse_band, parse_gains, parse_horizon, parse_non_negative,
    parse_runs, parse_seed, progress_bar, set, warn_problem,
};
use crate::core::analysis::montecarlo::{MonteCarloSettings, run as run_mc, write_csv};
use crate::core::error::HipsoError;
use crate::core::model::problem::Problem;
use clap::Args;
use serde_json::json;

#[derive(Args, Debug, Clone)]
pub struct MonteCarloArgs {
    #[command(flatten)]
    pub common: Common,
    /// Gains f1,…,f(n+r) in the configured realization (default: the paper's).
    #[arg(long, value_parser = parse_gains, allow_hyphen_values = true)]
    pub gains: Option<Gains>,
    /// Number of draws.
    #[arg(long, value_parser = parse_runs, allow_negative_numbers = true)]
    pub runs: Option<u64>,
    /// Variation in percent (paper and percent sampling).
    #[arg(long, value_parser = parse_non_negative, allow_negative_numbers = true)]
    pub variation: Option<f64>,
    #[arg(long, value_enum)]
    pub sampling: Option<SamplingArg>,
    /// Simulate the full nonlinear plant.
    #[arg(long)]
    pub nonlinear: bool,
    /// Initial pendulum offset from upright, degrees.
    #[arg(long, value_parser = parse_angle, allow_negative_numbers = true)]
    pub initial_angle: Option<f64>,
    /// Settling band as a fraction of the peak (default 0.02).
    #[arg(long, value_parser = parse_band, allow_negative_numbers = true)]
    pub band: Option<f64>,
    /// Simulated time, seconds.
    #[arg(long, value_parser = parse_horizon, allow_negative_numbers = true)]
    pub horizon: Option<f64>,
    #[arg(long, value_parser = parse_seed, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Write per-run results as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<String>,
}

pub fn run(args: &MonteCarloArgs) -> CliResult<()> {
    if args.csv.as_deref() == Some("") {
        return Err(HipsoError::invalid("--csv", "must name a file").into());
    }
    let mut cfg = load_config(&args.common.config)?;
    flags_set(
        &mut cfg,
        &[
            ("montecarlo.runs", "--runs", args.runs.is_some()),
            (
                "montecarlo.variation",
                "--variation",
                args.variation.is_some(),
            ),
            ("montecarlo.horizon", "--horizon", args.horizon.is_some()),
            ("montecarlo.settling_band", "--band", args.band.is_some()),
            (
                "montecarlo.initial_angle_deg",
                "--initial-angle",
                args.initial_angle.is_some(),
            ),
        ],
    );
    let problem = Problem::new(cfg)?;
    warn_problem(&problem);
    let f = gains_or_paper(&problem, &args.gains)?;
    check_horizon(args.horizon, problem.config.montecarlo.dt)?;
    let mut settings = MonteCarloSettings::from_config(&problem.config);
    set(&mut settings.runs, args.runs.map(|r| r as usize));
    set(&mut settings.sampling, args.sampling.map(Into::into));
    set(&mut settings.variation, args.variation);
    set(&mut settings.horizon, args.horizon);
    set(&mut settings.settling_band, args.band);
    set(&mut settings.initial_angle_deg, args.initial_angle);
    settings.nonlinear |= args.nonlinear;
    set(&mut settings.seed, args.seed);
    settings.validate().map_err(|e| problem.config.locate(e))?;
    let pb = progress_bar(settings.runs as u64, "Monte Carlo");
    let progress = |done: usize| pb.set_position(done as u64);
    let report = run_mc(&problem, &f, &settings, Some(&progress));
    pb.finish_and_clear();
    let report = report?;
    if let Some(path) = &args.csv {
        let mut bytes = Vec::new();
        write_csv(&report, &mut bytes)
            .and_then(|()| crate::core::files::write_atomic(std::path::Path::new(path), &bytes))
            .map_err(|source| CliError::Write {
                path: path.clone(),
                source,
            })?;
    }
    let names = problem.qbox.names();
    let a = &report.average;
    if args.common.json {
        let runs: Vec<_> = report
            .runs
            .iter()
            .map(|r| {
                json!({
                    "q": named(&names, &r.q),
                    "stable": r.stable,
                    "diverged": r.diverged,
                    "max_real_part": num(r.max_real_part),
                    "metrics": r.metrics.as_ref().map(|m| json!({
                        "steady_state_error": num(m.steady_state_error),
                        "time_to_peak": num(m.time_to_peak),
                        "settling_time": num(m.settling_time),
                        "rise_time": num(m.rise_time),
                        "ise": num(m.ise),
                    })),
                })
            })
            .collect();
        return print_json(&json!({
            "gains": f,
            "runs": settings.runs,
            "sampling": settings.sampling,
            "variation": settings.variation,
            "nonlinear": settings.nonlinear,
            "initial_angle_deg": settings.initial_angle_deg,
            "settling_band": settings.settling_band,
            "horizon": settings.horizon,
            "seed": settings.seed,
            "unstable_runs": report.unstable_runs,
            "diverged_runs": report.diverged_runs,
            "average": {
                "steady_state_error": num(a.steady_state_error),
                "steady_state_error_resolution": num(a.steady_state_resolution()),
                "time_to_peak": num(a.time_to_peak),
                "settling_time": num(a.settling_time),
                "rise_time": num(a.rise_time),
                "ise": num(a.ise),
            },
            "worst_disturbance": report.worst_disturbance.as_ref().map(|w| json!({
                "band": num(w.band),
                "peak_output": num(w.peak_output.0),
                "peak_output_q": named(&names, &report.runs[w.peak_output.1].q),
                "settling_time": num(w.settling_time.0),
                "settling_time_q": named(&names, &report.runs[w.settling_time.1].q),
                "peak_input": num(w.peak_input.0),
                "peak_input_q": named(&names, &report.runs[w.peak_input.1].q),
            })),
            "worst_peak_input": report.worst_peak_input.map(|(v, i)| json!({
                "value": num(v),
                "q": named(&names, &report.runs[i].q),
            })),
            "worst_peak_signal": report.worst_peak_signal.as_ref().map(|(name, v, i)| json!({
                "signal": name,
                "value": num(*v),
                "q": named(&names, &report.runs[*i].q),
            })),
            "per_run": runs,
        }));
    }
    let mut o = String::new();
    outln!(
        o,
        "hipso montecarlo — {} runs, {:?} sampling at {} %, {} plant, initial angle {}°, seed {}",
        settings.runs,
        settings.sampling,
        settings.variation,
        if settings.nonlinear {
            "nonlinear"
        } else {
            "linear"
        },
        settings.initial_angle_deg,
        settings.seed
    );
    outln!(
        o,
        "  unstable runs (linear loop not Hurwitz): {} of {}",
        report.unstable_runs,
        settings.runs
    );
    outln!(
        o,
        "  diverged runs (Hurwitz, but the simulation left its bounds): {} of {}",
        report.diverged_runs,
        settings.runs
    );
    if problem.reference.is_at_rest() {
        outln!(
            o,
            "  no step metrics: the reference is at rest (reference.x0 = 0): there is no step to measure"
        );
    } else if report.failed_runs() == settings.runs
        || report.runs.iter().all(|r| r.metrics.is_none())
    {
        // Averages over no run would print as NaN.
        outln!(o, "  no run settled: no averages");
    } else {
        outln!(
            o,
            "  averages over the runs that are stable and did not diverge (horizon {} s, settling band {} %):",
            settings.horizon,
            settings.settling_band * 100.0
        );
        outln!(
            o,
            "    steady-state error  {}",
            a.steady_state_text(problem.output_unit())
        );
        outln!(o, "    time to peak        {:.4} s", a.time_to_peak);
        outln!(o, "    settling time       {:.4} s", a.settling_time);
        outln!(o, "    rise time (10-90%)  {:.4} s", a.rise_time);
        outln!(o, "    ISE (sampled)       {:.6e}", a.ise);
    }
    for line in crate::cli::output::worst_peak_lines(&problem, &report) {
        outln!(o, "{line}");
    }
    if let Some(w) = &report.worst_disturbance {
        let unit = problem.output_unit();
        let at = |i: usize| fmt_q(&names, &report.runs[i].q);
        outln!(
            o,
            "  disturbance response, worst over the stable runs (linear plant under its limits, reference at rest):"
        );
        outln!(
            o,
            "    peak |y|            {:.4e} {unit} at {}",
            w.peak_output.0,
            at(w.peak_output.1)
        );
        if w.settling_time.0.is_finite() {
            outln!(
                o,
                "    within |y| <= {} {unit} from {:.4} s on, at {}",
                crate::core::config::limits::short_num(w.band),
                w.settling_time.0,
                at(w.settling_time.1)
            );
        } else {
            outln!(
                o,
                "    not within |y| <= {} {unit} by the end of a run ({} s), at {}",
                crate::core::config::limits::short_num(w.band),
                settings.horizon,
                at(w.settling_time.1)
            );
        }
        outln!(
            o,
            "    peak |u|            {:.4e} at {}",
            w.peak_input.0,
            at(w.peak_input.1)
        );
    }
    if let Some(p) = &args.csv {
        outln!(o, "  per-run results written to {p}");
    }
    emit(&o)
}
