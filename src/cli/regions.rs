//! `hipso regions`.

use super::output::{num, nums, print_json};
use super::{CliResult, Common, load_config};
use crate::core::design::cost::CaseSet;
use crate::core::design::regions::{
    PAPER_BOX, PAPER_MODIFIED_BOX, RegionContext, design_bounds, stable_fraction,
};
use crate::core::design::seeded::{seeded_box, uses_algorithm1};
use crate::core::model::problem::Problem;
use clap::Args;
use serde_json::json;

#[derive(Args, Debug, Clone)]
pub struct RegionsArgs {
    #[command(flatten)]
    pub common: Common,
}

pub fn run(args: &RegionsArgs) -> CliResult<()> {
    let cfg = load_config(&args.common.config)?;
    let problem = Problem::new(cfg)?;
    let checks = problem.check_set();
    if !uses_algorithm1(&problem) {
        return seeded(&problem, &checks, args.common.json);
    }
    let ctx = RegionContext::new(&problem, &checks)?;
    let d = &problem.config.design;
    let computed = ctx.algorithm1(d.pick, None)?;
    let samples = d.box_samples;
    let frac = |b: &[[f64; 2]]| stable_fraction(&problem, &ctx, &checks, b, samples);
    let computed_fraction = frac(&computed.bounds());
    let (design_box, _) = design_bounds(&problem, &ctx)?;
    let design_fraction = frac(&design_box);
    let paper = if ctx.aug.dim() == 5 {
        Some((frac(&PAPER_BOX), frac(&PAPER_MODIFIED_BOX)))
    } else {
        None
    };
    if args.common.json {
        return print_json(&json!({
            "realization": problem.realization().as_str(),
            "intervals": computed.intervals.iter().map(|i| json!({
                "step": i.step, "lo": num(i.lo), "hi": num(i.hi), "unbounded": i.unbounded, "chosen": num(i.chosen),
            })).collect::<Vec<_>>(),
            "box": computed.bounds().iter().map(|b| nums(b)).collect::<Vec<_>>(),
            "stable_fraction": num(computed_fraction),
            "zero_pattern_residual": num(computed.zero_pattern_residual),
            "design_bounds": design_box.iter().map(|b| nums(b)).collect::<Vec<_>>(),
            "design_bounds_stable_fraction": num(design_fraction),
            "paper_box_stable_fraction": paper.map(|p| num(p.0)),
            "paper_modified_box_stable_fraction": paper.map(|p| num(p.1)),
            "box_samples": samples,
            "checked_points": checks.len(),
        }));
    }
    println!(
        "hipso regions — Algorithm 1 in the {} realization, robust Hurwitz checks on {} points of Q (grid + samples)",
        problem.realization().as_str(),
        checks.len()
    );
    for i in &computed.intervals {
        println!(
            "  I{} = [{:.6e}, {:.6e}]{}   fixed at eps{} = {:.6e}",
            i.step,
            i.lo,
            i.hi,
            if i.unbounded {
                " (open above: stable to the search limit)"
            } else {
                ""
            },
            i.step,
            i.chosen
        );
    }
    println!(
        "  W** zero pattern: largest relative entry where the augmentations need a zero = {:.2e}{}",
        computed.zero_pattern_residual,
        if computed.zero_pattern_residual < 1e-9 {
            " (holds)"
        } else {
            " (does NOT hold in this realization)"
        }
    );
    println!("  robustly stable fraction, by {samples} uniform samples of each box:");
    println!(
        "    Algorithm 1's box (above)      {:6.2} %",
        100.0 * computed_fraction
    );
    println!(
        "    the design's bounds ({})  {:6.2} %",
        bounds_name(&problem),
        100.0 * design_fraction
    );
    if let Some((a, b)) = paper {
        println!("    the paper's printed box         {:6.2} %", 100.0 * a);
        println!("    the paper's modified box        {:6.2} %", 100.0 * b);
    }
    println!("  (a box is not a guarantee: each interval holds with the other eps fixed)");
    Ok(())
}

/// With no T for Algorithm 1: the seed and the box of gains the design searches.
fn seeded(problem: &Problem, checks: &CaseSet, json: bool) -> CliResult<()> {
    let grid_len = problem.grid().len();
    let grid = CaseSet {
        qs: checks.qs[..grid_len].to_vec(),
        costs: checks.costs[..grid_len].to_vec(),
    };
    let b = seeded_box(problem, checks, &grid)?;
    if json {
        return print_json(&json!({
            "realization": problem.realization().as_str(),
            "search": "seeded",
            "seed": nums(&b.seed),
            "time_scale": num(b.weight[0]),
            "weight": num(b.weight[1]),
            "seed_mean_ise": num(b.seed_mean_ise),
            "seed_peak_input": num(b.seed_peak_input),
            "box": b.bounds.iter().map(|x| nums(x)).collect::<Vec<_>>(),
            "alpha": num(b.alpha),
            "stable_fraction": num(b.stable_fraction),
            "checked_points": checks.len(),
        }));
    }
    println!(
        "hipso regions — no T for Algorithm 1 on \"{}\" with r = {}: the design searches a box of gains about an LQR seed ({} realization, {} check points)",
        problem.plant.name(),
        problem.reference.order(),
        problem.realization().as_str(),
        checks.len()
    );
    println!(
        "  seed: T = {:e} s, R = {:e}; mean ISE over the grid {:.6e}, nominal peak |u| {:.4e}",
        b.weight[0], b.weight[1], b.seed_mean_ise, b.seed_peak_input
    );
    for (i, (iv, s)) in b.bounds.iter().zip(&b.seed).enumerate() {
        println!(
            "    f{} in [{:+.6e}, {:+.6e}]   seed {:+.6e}",
            i + 1,
            iv[0],
            iv[1],
            s
        );
    }
    println!(
        "  robustly stable fraction of the box (sampled): {:6.2} %",
        100.0 * b.stable_fraction
    );
    Ok(())
}

fn bounds_name(problem: &Problem) -> String {
    problem.config.design.bounds.as_str().to_string()
}
