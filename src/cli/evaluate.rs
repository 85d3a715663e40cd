//! `hipso evaluate`.

use super::output::{fmt_q, named, num, nums, print_json};
use super::{CliResult, Common, Gains, gains_or_paper, load_config, parse_gains};
use crate::core::analysis::metrics::StepMetrics;
use crate::core::analysis::sim::{SimSettings, simulate};
use crate::core::design::modes::verify;
use crate::core::model::problem::Problem;
use clap::Args;
use serde_json::json;

#[derive(Args, Debug, Clone)]
pub struct EvaluateArgs {
    #[command(flatten)]
    pub common: Common,
    /// Gains f1,…,f(n+r) in the configured realization (default: the paper's).
    #[arg(long, value_parser = parse_gains, allow_hyphen_values = true)]
    pub gains: Option<Gains>,
}

pub fn run(args: &EvaluateArgs) -> CliResult<()> {
    let cfg = load_config(&args.common.config)?;
    let problem = Problem::new(cfg)?;
    let f = gains_or_paper(&problem, &args.gains)?;
    let checks = problem.check_set();
    let v = verify(&problem, &f, &checks)?;
    let qn = problem.qbox.nominal_q();
    let pn = problem.qbox.point(&qn);
    let poles = problem.closed_loop(&pn, &f)?.poles();
    let ise = problem.cost_at(&qn).ise(&f);
    let mc = &problem.config.montecarlo;
    let sim = SimSettings {
        horizon: mc.horizon,
        dt: mc.dt,
        initial_angle_rad: 0.0,
        nonlinear: false,
    };
    let traj = simulate(&problem, &pn, &f, &sim)?;
    let m = if traj.diverged {
        None
    } else {
        StepMetrics::from_trajectory(&traj, mc.settling_band)
    };
    let m = m.unwrap_or_else(StepMetrics::nan);
    let peak_input = traj.u.iter().fold(0.0f64, |a, u| a.max(u.abs()));
    let names = problem.qbox.names();
    if args.common.json {
        return print_json(&json!({
            "gains": nums(&f),
            "realization": problem.realization().as_str(),
            "robust_stable": v.robust_stable,
            "max_real_part": num(v.max_real_part),
            "worst_q": named(&names, &v.worst_q),
            "checked_points": v.checked_points,
            "nominal_poles": poles.iter().map(|p| nums(&[p.0, p.1])).collect::<Vec<_>>(),
            "nominal": {
                "ise": num(ise),
                "t0": num(problem.t0()),
                "time_to_peak": num(m.time_to_peak),
                "rise_time": num(m.rise_time),
                "settling_time": num(m.settling_time),
                "steady_state_error": num(m.steady_state_error),
                "peak_input": num(peak_input),
                "settling_band": mc.settling_band,
                "horizon": mc.horizon,
            },
        }));
    }
    println!(
        "hipso evaluate — gains ({}): {:?}",
        problem.realization().as_str(),
        f
    );
    println!(
        "  robustly stable on {} points (grid + samples): {}",
        v.checked_points,
        if v.robust_stable { "yes" } else { "NO" }
    );
    println!(
        "  worst pole real part {:.6e} at {}",
        v.max_real_part,
        fmt_q(&names, &v.worst_q)
    );
    println!("  nominal closed-loop poles:");
    for p in &poles {
        println!("    {:+.6e} {:+.6e}i", p.0, p.1);
    }
    println!(
        "  nominal response (linear, {} s, settling band {} %):",
        mc.horizon,
        mc.settling_band * 100.0
    );
    println!("    ISE over [0, {}]    {:.9e}", problem.t0(), ise);
    println!("    time to peak        {:.4} s", m.time_to_peak);
    println!("    rise time (10-90%)  {:.4} s", m.rise_time);
    println!("    settling time       {:.4} s", m.settling_time);
    println!(
        "    steady-state error  {:.3e} {}",
        m.steady_state_error,
        problem.output_unit()
    );
    println!("    peak |u|            {peak_input:.4e}");
    Ok(())
}
