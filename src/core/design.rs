//! The two design modes and the robustness verification every reported design passes.
//!
//! - `paper`: eq. 16 as printed. One inner PSO per grid case (81 by default) minimising that
//!   case's ISE inside the stability box, then the 81×81 cross-evaluation of each case's best
//!   gains over all cases, then the candidate of least average cost. Section 4.4's variant is
//!   the same with `design.bounds = "modified"` (or the printed `"paper-modified"` box).
//! - `robust`: one PSO minimising the mean ISE over the grid directly; a candidate costs +∞
//!   unless it is robustly stable on the grid plus the random samples.
//!
//! Either way the reported design is the best candidate that is Hurwitz at every grid point
//! and every random sample of Q; if there is none, the design fails with `NotStabilisable`.

use crate::core::error::{HipsoError, Result};
use crate::core::problem::{CaseSet, Problem, rng, stream};
use crate::core::pso::{Observer, PsoSettings, minimize};
use crate::core::regions::{RegionContext, Regions, design_bounds};
use crate::core::tracking::Realization;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    Paper,
    Robust,
}

/// Optional hooks: progress (done, total), cancellation, and an observer of the PSO
/// iterations (robust mode: the one swarm; paper mode: the inner swarm of grid case 0).
#[derive(Default)]
pub struct Hooks<'a> {
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
    pub cancel: Option<&'a AtomicBool>,
    pub observer: Option<&'a mut (dyn Observer + Send)>,
}

/// Robust stability of one gain vector over a set of uncertainty points.
#[derive(Debug, Clone, Serialize)]
pub struct Verification {
    pub robust_stable: bool,
    /// Largest real part of any closed-loop pole over the points.
    pub max_real_part: f64,
    /// Box coordinates of the point where it occurs.
    pub worst_q: Vec<f64>,
    pub checked_points: usize,
}

/// Eigenvalue check at every point of `cases` (independent of the Routh test used in search).
pub fn verify(problem: &Problem, f: &[f64], cases: &CaseSet) -> Result<Verification> {
    let fa = problem.to_augmented(f)?;
    let worst: Vec<(f64, usize)> = cases
        .qs
        .par_iter()
        .enumerate()
        .map(|(i, q)| {
            let model = problem.plant.linearize(&problem.qbox.point(q));
            let cl = crate::core::tracking::ClosedLoop::new(&model, &problem.reference, &fa);
            let m = cl
                .poles()
                .iter()
                .map(|p| p.0)
                .fold(f64::NEG_INFINITY, f64::max);
            (if m.is_nan() { f64::INFINITY } else { m }, i)
        })
        .collect();
    let (max_re, idx) = worst
        .iter()
        .copied()
        .fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a });
    let routh_ok = cases.all_stable(f);
    Ok(Verification {
        robust_stable: routh_ok && max_re < 0.0,
        max_real_part: max_re,
        worst_q: cases.qs.get(idx).cloned().unwrap_or_default(),
        checked_points: cases.len(),
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct Design {
    pub mode: Mode,
    pub realization: Realization,
    /// Gains in the configured realization.
    pub gains: Vec<f64>,
    pub gains_augmented: Vec<f64>,
    /// The point of the stability box the gains come from.
    pub eps: Vec<f64>,
    /// Mean ISE over the grid cases.
    pub mean_ise: f64,
    /// ISE at the nominal point.
    pub nominal_ise: f64,
    pub bounds: Vec<[f64; 2]>,
    pub regions: Option<Regions>,
    pub evaluations: usize,
    pub elapsed_s: f64,
    pub verification: Verification,
    /// Paper mode: the inner PSO's best cost for each grid case (Figs. 3 and 6).
    pub case_best_costs: Vec<f64>,
    /// Paper mode: each candidate's average cost over all cases (Figs. 4 and 7).
    pub candidate_mean_costs: Vec<f64>,
    /// Paper mode: the case whose candidate was chosen.
    pub chosen_case: Option<usize>,
    /// Robust mode: best and mean cost per iteration.
    pub best_history: Vec<f64>,
    pub mean_history: Vec<f64>,
}

/// Run a design in the given mode with the problem's configuration.
pub fn design(problem: &Problem, mode: Mode, hooks: Hooks) -> Result<Design> {
    let start = Instant::now();
    let checks = problem.check_set();
    let grid_len = problem.grid().len();
    let ctx = RegionContext::new(problem, &checks)?;
    let (bounds, regions) = design_bounds(problem, &ctx)?;
    let settings = PsoSettings::from(&problem.config.pso);
    let seed = settings.seed;
    let grid = CaseSet {
        qs: checks.qs[..grid_len].to_vec(),
        costs: checks.costs[..grid_len].to_vec(),
    };
    let gains_of = |eps: &[f64]| ctx.aug.gains(&ctx.transform, eps);
    let Hooks {
        progress,
        cancel,
        mut observer,
    } = hooks;

    let mut out = match mode {
        Mode::Paper => {
            let done = std::sync::atomic::AtomicUsize::new(0);
            let obs0 = observer.take();
            // Case 0 runs first, on this thread, so it alone may stream to the observer.
            let run_case = |i: usize, obs: Option<&mut dyn Observer>| {
                let c = &grid.costs[i];
                let cost = |eps: &[f64]| gains_of(eps).map_or(f64::INFINITY, |f| c.ise(&f));
                let r = minimize(
                    &cost,
                    &bounds,
                    &settings,
                    rng(seed, stream::PSO, i as u64),
                    obs,
                    cancel,
                    false,
                );
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if let Some(p) = progress {
                    p(d, grid_len + 1);
                }
                r
            };
            let first = run_case(0, obs0.map(|o| o as &mut dyn Observer))?;
            let mut inner = vec![first];
            let rest: Result<Vec<_>> = (1..grid_len)
                .into_par_iter()
                .map(|i| run_case(i, None))
                .collect();
            inner.extend(rest?);
            let case_best_costs: Vec<f64> = inner.iter().map(|r| r.best_cost).collect();
            let mut evaluations: usize = inner.iter().map(|r| r.evaluations).sum();
            // 81×81 cross-evaluation: each case's best gains averaged over every case.
            let candidate_mean_costs: Vec<f64> = inner
                .par_iter()
                .map(|r| gains_of(&r.best).map_or(f64::INFINITY, |f| grid.mean_ise(&f)))
                .collect();
            evaluations += grid_len * grid_len;
            if let Some(p) = progress {
                p(grid_len + 1, grid_len + 1);
            }
            let mut order: Vec<usize> = (0..grid_len)
                .filter(|&i| candidate_mean_costs[i].is_finite())
                .collect();
            order.sort_by(|&a, &b| {
                candidate_mean_costs[a]
                    .total_cmp(&candidate_mean_costs[b])
                    .then(a.cmp(&b))
            });
            let chosen = order
                .into_iter()
                .find(|&i| gains_of(&inner[i].best).is_some_and(|f| checks.all_stable(&f)))
                .ok_or_else(|| {
                    HipsoError::NotStabilisable(
                        "no candidate of the 81 inner runs is stable on the grid and the random samples".into(),
                    )
                })?;
            let eps = inner[chosen].best.clone();
            Partial {
                gains: gains_of(&eps).unwrap_or_default(),
                eps,
                mean_ise: candidate_mean_costs[chosen],
                evaluations,
                case_best_costs,
                candidate_mean_costs,
                chosen_case: Some(chosen),
                best_history: Vec::new(),
                mean_history: Vec::new(),
            }
        }
        Mode::Robust => {
            let samples = CaseSet {
                qs: checks.qs[grid_len..].to_vec(),
                costs: checks.costs[grid_len..].to_vec(),
            };
            let cost = |eps: &[f64]| match gains_of(eps) {
                Some(f) if samples.all_stable(&f) => grid.mean_ise(&f),
                _ => f64::INFINITY,
            };
            let r = minimize(
                &cost,
                &bounds,
                &settings,
                rng(seed, stream::PSO, 0),
                observer.map(|o| o as &mut dyn Observer),
                cancel,
                true,
            )?;
            if !r.best_cost.is_finite() {
                return Err(HipsoError::NotStabilisable(
                    "no particle was robustly stable on the grid and the random samples".into(),
                ));
            }
            Partial {
                gains: gains_of(&r.best).unwrap_or_default(),
                eps: r.best.clone(),
                mean_ise: r.best_cost,
                evaluations: r.evaluations * grid_len,
                case_best_costs: Vec::new(),
                candidate_mean_costs: Vec::new(),
                chosen_case: None,
                best_history: r.best_history,
                mean_history: r.mean_history,
            }
        }
    };
    let verification = verify(problem, &out.gains, &checks)?;
    if !verification.robust_stable {
        return Err(HipsoError::NotStabilisable(format!(
            "the best candidate fails the eigenvalue check (max Re = {:e})",
            verification.max_real_part
        )));
    }
    let nominal_ise = problem.cost_at(&problem.qbox.nominal_q()).ise(&out.gains);
    let gains_augmented = problem.to_augmented(&out.gains)?;
    Ok(Design {
        mode,
        realization: problem.realization,
        gains: std::mem::take(&mut out.gains),
        gains_augmented,
        eps: out.eps,
        mean_ise: out.mean_ise,
        nominal_ise,
        bounds,
        regions,
        evaluations: out.evaluations,
        elapsed_s: start.elapsed().as_secs_f64(),
        verification,
        case_best_costs: out.case_best_costs,
        candidate_mean_costs: out.candidate_mean_costs,
        chosen_case: out.chosen_case,
        best_history: out.best_history,
        mean_history: out.mean_history,
    })
}

struct Partial {
    gains: Vec<f64>,
    eps: Vec<f64>,
    mean_ise: f64,
    evaluations: usize,
    case_best_costs: Vec<f64>,
    candidate_mean_costs: Vec<f64>,
    chosen_case: Option<usize>,
    best_history: Vec<f64>,
    mean_history: Vec<f64>,
}
