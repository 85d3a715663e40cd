//! The worst case of given gains over the continuous uncertainty box Q: the q that maximises
//! the largest real part of the closed-loop poles, or the ISE of eq. 16.
//!
//! Why: the paper (Section 6) judges robustness on the 81 grid points and 100 random draws of
//! Q. The worst point need not be one of them (it is often inside Q, or on an edge between grid
//! points), and when the certificate ([`crate::core::verify::certify`]) cannot decide, the worst case
//! is the next best evidence. The search is hand-written glue around the crate's own PSO:
//!
//! 1. the grid and the configured random samples are evaluated (the paper's check);
//! 2. a seeded PSO ([`crate::core::design::pso`], stream [`stream::WORST_CASE`]) maximises the
//!    objective over Q, with Clerc's constriction coefficients (w = 0.7298, c1 = c2 = 1.49618),
//!    a standard choice for a global search, since the paper's (0.5, 0.5, 2) are tuned for the
//!    design problem and not given for this one;
//! 3. a deterministic compass search (Torczon's pattern search: ± step along each axis, the
//!    step halved after a sweep with no gain) polishes the better of the PSO's best point and
//!    the best sampled point, so the reported value is never below the paper's check.
//!
//! Every step is deterministic for a seed, and the PSO evaluates its swarm in parallel with
//! results independent of the thread count.

use crate::core::config::BoundHandling;
use crate::core::design::pso::{PsoSettings, minimize};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::{Problem, rng, stream};
use crate::core::model::state_space::StateSpace;
use crate::core::model::tracking::closed_loop;
use crate::core::verify::certify::Certifier;
use crate::core::verify::point::combine;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// The largest real part of the closed-loop poles (plant and controller).
    Pole,
    /// The ISE of the tracking error over [0, t0] (+∞ where the loop is unstable).
    Ise,
}

impl Objective {
    pub fn as_str(&self) -> &'static str {
        match self {
            Objective::Pole => "pole",
            Objective::Ise => "ise",
        }
    }
}

#[derive(Debug, Clone)]
pub struct WorstCaseSettings {
    pub particles: usize,
    pub iterations: usize,
    pub seed: u64,
    /// Largest number of objective evaluations of the compass search.
    pub polish_evaluations: usize,
}

impl WorstCaseSettings {
    /// 30 particles × 60 iterations, the configured seed.
    pub fn from_problem(problem: &Problem) -> Self {
        WorstCaseSettings {
            particles: 30,
            iterations: 60,
            seed: problem.config.seed,
            polish_evaluations: 2000,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct WorstCase {
    pub objective: Objective,
    /// The worst point found (box coordinates).
    pub q: Vec<f64>,
    /// The objective there (+∞ for the ISE of an unstable loop).
    pub value: f64,
    /// The best of the PSO alone, before polishing.
    pub pso_value: f64,
    /// The worst of the grid and the random samples (the paper's check), and where.
    pub sampled_value: f64,
    pub sampled_q: Vec<f64>,
    pub sampled_points: usize,
    /// True when the loop is unstable at q (a pole with Re ≥ 0).
    pub unstable_at_q: bool,
    pub evaluations: usize,
    pub elapsed_s: f64,
}

/// The objective at one q, as a value to maximise (NaN mapped to +∞: a failed evaluation is
/// treated as the worst).
struct Evaluator<'a> {
    problem: &'a Problem,
    objective: Objective,
    gains: Vec<f64>,
    /// The tracking controller of `gains`.
    controller: StateSpace,
}

impl Evaluator<'_> {
    /// The largest real part at q as [`combine`] gives it: the eigenvalues' where the float
    /// Routh test agrees, an interval Routh table's proven bound where it does not, so an
    /// ill-conditioned loop's spurious +15 is never the worst case found.
    fn max_real_part(&self, q: &[f64]) -> f64 {
        let model = self.problem.plant.linearize(&self.problem.qbox.point(q));
        let Ok(cl) = closed_loop(&model, &self.controller) else {
            return f64::INFINITY;
        };
        let routh = self.problem.is_hurwitz_at(q, &self.gains);
        combine(routh, &cl.poles(), || {
            Certifier::point_coefficients(self.problem, &self.gains, q)
        })
        .max_real_part
    }

    fn value(&self, q: &[f64]) -> f64 {
        let v = match self.objective {
            Objective::Pole => self.max_real_part(q),
            Objective::Ise => self.problem.cost_at(q).ise(&self.gains),
        };
        if v.is_nan() { f64::INFINITY } else { v }
    }
}

/// Search Q for the worst case of gains `f` (configured realization).
pub fn worst_case(
    problem: &Problem,
    f: &[f64],
    objective: Objective,
    settings: &WorstCaseSettings,
    cancel: Option<&AtomicBool>,
) -> Result<WorstCase> {
    let start = Instant::now();
    problem.check_gains(f)?;
    if problem.qbox.dim() == 0 {
        return Err(HipsoError::invalid(
            "uncertainty",
            "Q is a single point: nothing to search",
        ));
    }
    let ev = Evaluator {
        problem,
        objective,
        gains: f.to_vec(),
        controller: problem.tracking_controller(f)?,
    };

    // 1. The paper's check: grid plus random samples.
    let mut sampled = problem.grid();
    sampled.extend(problem.random_points(
        problem.config.design.samples,
        problem.config.seed,
        stream::Q_SAMPLES,
    ));
    let values: Vec<f64> = sampled.par_iter().map(|q| ev.value(q)).collect();
    let (si, sv) = argmax(&values);
    let sampled_q = sampled[si].clone();
    let mut evaluations = sampled.len();

    // 2. PSO on −objective.
    let bounds: Vec<[f64; 2]> = problem.qbox.params.iter().map(|u| [u.lo, u.hi]).collect();
    let pso = PsoSettings {
        particles: settings.particles,
        iterations: settings.iterations,
        w: 0.7298,
        c1: 1.49618,
        c2: 1.49618,
        velocity_clamp: 0.5,
        bound_handling: BoundHandling::Absorb,
    };
    let cost = |q: &[f64]| -ev.value(q);
    let r = minimize(
        &cost,
        &bounds,
        &pso,
        rng(settings.seed, stream::WORST_CASE, 0),
        None,
        cancel,
        true,
    )?;
    evaluations += r.evaluations;
    let pso_value = -r.best_cost;

    // 3. Compass search from the better start.
    let (q, v) = if pso_value >= sv {
        (r.best.clone(), pso_value)
    } else {
        (sampled_q.clone(), sv)
    };
    let (q, v, used) = compass_search(
        &|q: &[f64]| ev.value(q),
        &bounds,
        q,
        v,
        settings.polish_evaluations,
        cancel,
    )?;
    evaluations += used;
    let unstable_at_q = ev.max_real_part(&q) >= 0.0;
    Ok(WorstCase {
        objective,
        q,
        value: v,
        pso_value,
        sampled_value: sv,
        sampled_q,
        sampled_points: sampled.len(),
        unstable_at_q,
        evaluations,
        elapsed_s: start.elapsed().as_secs_f64(),
    })
}

/// Torczon's compass search, maximising `value` inside `bounds` from the point `q` of value
/// `v`: ± a step along each axis (first gain taken), the steps halved after a sweep with no
/// gain, from 1/8 of each width down to 1e-9 of it, for at most `budget` evaluations. Stops at
/// once when `v` is not finite (+∞ is already the worst). Returns the point, its value and
/// the evaluations used.
pub fn compass_search(
    value: &(dyn Fn(&[f64]) -> f64 + Sync),
    bounds: &[[f64; 2]],
    mut q: Vec<f64>,
    mut v: f64,
    budget: usize,
    cancel: Option<&AtomicBool>,
) -> Result<(Vec<f64>, f64, usize)> {
    let cancelled = || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    let widths: Vec<f64> = bounds.iter().map(|b| b[1] - b[0]).collect();
    let mut step: Vec<f64> = widths.iter().map(|w| 0.125 * w).collect();
    let mut used = 0;
    while used < budget && v.is_finite() {
        if cancelled() {
            return Err(HipsoError::Cancelled);
        }
        let mut improved = false;
        for k in 0..q.len() {
            for dir in [1.0, -1.0] {
                if used >= budget {
                    break;
                }
                let mut t = q.clone();
                t[k] = (q[k] + dir * step[k]).clamp(bounds[k][0], bounds[k][1]);
                if t[k] == q[k] {
                    continue;
                }
                let tv = value(&t);
                used += 1;
                if tv > v {
                    q = t;
                    v = tv;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step.iter_mut().for_each(|s| *s *= 0.5);
            if step.iter().zip(&widths).all(|(s, w)| *s <= 1e-9 * w) {
                break;
            }
        }
    }
    Ok((q, v, used))
}

/// Index and value of the largest entry (the first on ties; +∞ counts as largest).
fn argmax(v: &[f64]) -> (usize, f64) {
    let mut best = (0, f64::NEG_INFINITY);
    for (i, &x) in v.iter().enumerate() {
        if x > best.1 {
            best = (i, x);
        }
    }
    best
}
