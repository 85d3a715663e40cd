//! `hipso regions`, and with `--certified` the largest box proven robustly stable.

use super::output::{emit, fmt_q, num, nums, outln, print_json};
use super::{CliResult, Common, Gains, load_config, parse_gains, parse_max_boxes, warn_problem};
use crate::core::design::cost::CaseSet;
use crate::core::design::regions::{
    CertifiedBox, Coordinates, PAPER_BOX, PAPER_MODIFIED_BOX, RegionContext, certified_box,
    design_bounds, paper_gains, stable_fraction,
};
use crate::core::design::seeded::{seeded_box, uses_algorithm1};
use crate::core::error::HipsoError;
use crate::core::model::problem::Problem;
use crate::core::verify::certify::Verdict;
use crate::core::verify::gainbox::{GainBoxCertificate, GrowthSettings};
use clap::{Args, ValueEnum};
use serde_json::{Value, json};

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CoordinatesArg {
    /// Algorithm 1's eps (where the seed has eps coordinates).
    Eps,
    /// The gains themselves.
    Gains,
}

#[derive(Args, Debug, Clone)]
pub struct RegionsArgs {
    #[command(flatten)]
    pub common: Common,
    /// Grow the largest box about the seed gains that is proven robustly stable over all of Q
    /// (branch and bound over gains × Q), instead of Algorithm 1's box.
    #[arg(long)]
    pub certified: bool,
    /// With --certified: the seed gains f1,…,f(n+r) in the configured realization (default:
    /// the paper's).
    #[arg(long, requires = "certified", value_parser = parse_gains, allow_hyphen_values = true)]
    pub seed_gains: Option<Gains>,
    /// With --certified: the box's coordinates (default: eps where the seed has them).
    #[arg(long, requires = "certified", value_enum)]
    pub coordinates: Option<CoordinatesArg>,
    /// With --certified: the sub-box budget of each box tried.
    #[arg(long, requires = "certified", value_parser = parse_max_boxes, allow_negative_numbers = true)]
    pub max_boxes: Option<u64>,
}

pub fn run(args: &RegionsArgs) -> CliResult<()> {
    let cfg = load_config(&args.common.config)?;
    let problem = Problem::new(cfg)?;
    warn_problem(&problem);
    problem.designable("regions")?;
    let checks = problem.check_set();
    if !uses_algorithm1(&problem) {
        return seeded(&problem, &checks, args.common.json);
    }
    let ctx = RegionContext::new(&problem, &checks)?;
    if args.certified {
        return run_certified(args, &problem, &ctx, &checks);
    }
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
        "hipso regions — no T for Algorithm 1 on \"{}\" with r = {}: the design searches a box of gains about a seed ({} realization, {} check points)",
        problem.plant.name(),
        problem.reference.order(),
        problem.realization().as_str(),
        checks.len()
    );
    println!(
        "  seed: {}; mean ISE over the grid {:.6e}, nominal peak |u| {:.4e}",
        b.seed_source(),
        b.seed_mean_ise,
        b.seed_peak_input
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

fn certificate_json(c: &GainBoxCertificate) -> Value {
    json!({
        "verdict": c.verdict.as_str(),
        "proven_fraction": num(c.certified_fraction),
        "boxes": c.boxes,
        "undecided_boxes": c.undecided_boxes,
        "counterexample": c.counterexample.as_ref().map(|x| json!({
            "z": nums(&x.z),
            "gains": nums(&x.gains),
            "q": nums(&x.q),
            "max_real_part": num(x.max_real_part),
            "proven": x.proven,
        })),
        "elapsed_s": c.elapsed_s,
    })
}

fn run_certified(
    args: &RegionsArgs,
    problem: &Problem,
    ctx: &RegionContext,
    checks: &CaseSet,
) -> CliResult<()> {
    let seed = match &args.seed_gains {
        Some(g) => {
            problem.check_gains(&g.0).map_err(|e| match e {
                HipsoError::Invalid { reason, .. } => HipsoError::invalid("--seed-gains", reason),
                e => e,
            })?;
            g.0.clone()
        }
        None => paper_gains(problem).map_err(|e| match e {
            HipsoError::Invalid { reason, .. } => HipsoError::invalid("--seed-gains", reason),
            e => e,
        })?,
    };
    let coordinates = args.coordinates.map(|c| match c {
        CoordinatesArg::Eps => Coordinates::Eps,
        CoordinatesArg::Gains => Coordinates::Gains,
    });
    let mut settings = GrowthSettings::default();
    if let Some(m) = args.max_boxes {
        settings.max_boxes = usize::try_from(m).unwrap_or(usize::MAX);
    }
    let cb: CertifiedBox = certified_box(problem, ctx, &seed, coordinates, &settings)?;
    let g = &cb.grown;
    // An independent look: the fraction of sampled points of the box that pass the sampled
    // checks (1 for a certified box).
    let sampled = match cb.coordinates {
        Coordinates::Eps => stable_fraction(
            problem,
            ctx,
            checks,
            &g.bounds,
            problem.config.design.box_samples,
        ),
        Coordinates::Gains => f64::NAN,
    };
    let certified = cb.is_certified();
    if args.common.json {
        let mut v = json!({
            "coordinates": cb.coordinates.as_str(),
            "box": g.bounds.iter().map(|b| nums(b)).collect::<Vec<_>>(),
            "verdict": if certified { "certified" } else { "partial" },
            "boxes": g.certificate.boxes,
            "boxes_total": g.boxes_total,
            "elapsed_s": g.elapsed_s,
            "seed": nums(&g.seed),
            "seed_gains": nums(&cb.seed_gains),
            "realization": problem.realization().as_str(),
            "scale": num(g.scale),
            "volume": num(cb.volume),
            "volume_vs_paper_box": cb.volume_vs_paper.map(num),
            "volume_vs_paper_modified_box": cb.volume_vs_paper_modified.map(num),
            "sampled_stable_fraction": num(sampled),
            "beyond": g.beyond.as_ref().map(|c| {
                let mut v = certificate_json(c);
                if let Value::Object(m) = &mut v {
                    m.insert("scale".into(), num(g.beyond_scale.unwrap_or(f64::NAN)));
                }
                v
            }),
            "probes": g.probes.iter().map(|p| json!({
                "scale": num(p.scale), "verdict": p.verdict.as_str(),
                "proven_fraction": num(p.proven_fraction), "boxes": p.boxes,
            })).collect::<Vec<_>>(),
        });
        if !certified && let Value::Object(m) = &mut v {
            m.insert(
                "proven_fraction".into(),
                num(g.certificate.certified_fraction),
            );
        }
        return print_json(&v);
    }
    let names = problem.qbox.names();
    println!(
        "hipso regions --certified — the largest box B(s) = seed ± s·|seed| (per coordinate, in {}) \
         proven robustly stable over all of Q",
        cb.coordinates.as_str()
    );
    println!(
        "  seed gains ({}): {:?}",
        problem.realization().as_str(),
        cb.seed_gains
    );
    let label = match cb.coordinates {
        Coordinates::Eps => "eps",
        Coordinates::Gains => "f",
    };
    for (i, (b, z)) in g.bounds.iter().zip(&g.seed).enumerate() {
        println!(
            "  {label}{} in [{:.6e}, {:.6e}]   (seed {:.6e})",
            i + 1,
            b[0],
            b[1],
            z
        );
    }
    if certified {
        println!(
            "  CERTIFIED at s = {:.4}: every point of the box is Hurwitz for every q in Q \
             ({} sub-boxes of gains × Q, {:.3} s)",
            g.scale, g.certificate.boxes, g.certificate.elapsed_s
        );
    } else {
        println!(
            "  PARTIAL at s = {:.4e}: {:.4} of gains × Q proven, {} sub-boxes left undecided \
             (the budget ran out; raise --max-boxes)",
            g.scale, g.certificate.certified_fraction, g.certificate.undecided_boxes
        );
    }
    println!("  volume {:.6e}", cb.volume);
    if let (Some(a), Some(b)) = (cb.volume_vs_paper, cb.volume_vs_paper_modified) {
        println!("    = {a:.4e} of the paper's Section 4.3 box, {b:.4e} of its Section 4.4 box");
    }
    if sampled.is_finite() {
        println!(
            "  sampled check: {:.2} % of {} points of the box pass the grid + sample checks",
            100.0 * sampled,
            problem.config.design.box_samples
        );
    }
    if let (Some(s), Some(c)) = (g.beyond_scale, &g.beyond) {
        match (c.verdict, &c.counterexample) {
            (Verdict::Unstable, Some(x)) => println!(
                "  beyond: s = {s:.4} is refuted: gains {:?} are unstable at {} (Re = {:.3e})",
                x.gains,
                fmt_q(&names, &x.q),
                x.max_real_part
            ),
            _ => println!(
                "  beyond: s = {s:.4} is undecided ({:.4} proven in {} sub-boxes)",
                c.certified_fraction, c.boxes
            ),
        }
    }
    println!(
        "  {} boxes tried, {} sub-boxes in all, {:.3} s",
        g.probes.len() + 1,
        g.boxes_total,
        g.elapsed_s
    );
    Ok(())
}
