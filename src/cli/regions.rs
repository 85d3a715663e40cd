//! `hipso regions`.

use super::output::{emit, outln};
use super::output::{num, nums, print_json};
use super::{CliResult, Common, load_config, warn_problem};
use crate::core::design::regions::{
    PAPER_BOX, PAPER_MODIFIED_BOX, RegionContext, design_bounds, stable_fraction,
};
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
    warn_problem(&problem);
    let checks = problem.check_set();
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
    let mut o = String::new();
    outln!(
        o,
        "hipso regions — Algorithm 1 in the {} realization, robust Hurwitz checks on {} points of Q (grid + samples)",
        problem.realization().as_str(),
        checks.len()
    );
    for i in &computed.intervals {
        outln!(
            o,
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
    outln!(
        o,
        "  W** zero pattern: largest relative entry where the augmentations need a zero = {:.2e}{}",
        computed.zero_pattern_residual,
        if computed.zero_pattern_residual < 1e-9 {
            " (holds)"
        } else {
            " (does NOT hold in this realization)"
        }
    );
    outln!(
        o,
        "  robustly stable fraction, by {samples} uniform samples of each box:"
    );
    outln!(
        o,
        "    Algorithm 1's box (above)      {:6.2} %",
        100.0 * computed_fraction
    );
    outln!(
        o,
        "    the design's bounds ({})  {:6.2} %",
        bounds_name(&problem),
        100.0 * design_fraction
    );
    if let Some((a, b)) = paper {
        outln!(o, "    the paper's printed box         {:6.2} %", 100.0 * a);
        outln!(o, "    the paper's modified box        {:6.2} %", 100.0 * b);
    }
    outln!(
        o,
        "  (a box is not a guarantee: each interval holds with the other eps fixed)"
    );
    emit(&o)
}

fn bounds_name(problem: &Problem) -> String {
    problem.config.design.bounds.as_str().to_string()
}
