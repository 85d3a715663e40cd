//! Bryson scales sized to the plant: the comparison designs weigh each state and the input by
//! the inverse square of its largest acceptable value (`[compare]`). The paper's values are in
//! the embedded configuration; a plant written in the configuration may give its own, and any
//! it leaves out (an empty `state_max`, or 0 for `input_max`, `error_max`, `integral_max` and
//! `mpc.input_limit`, as the embedded values are replaced for another plant) are sized here
//! from the proposed controller's nominal response to the reference: the largest |x_i|, |u|,
//! |ε| and |∫ε| over `montecarlo.horizon` on the linear loop (3000 exact steps). So every
//! design is asked to stay within the excursions of the proposed one. MPC's input limit is
//! the plant's input saturation where it has one, else twice the input scale.

use crate::core::analysis::compare::CompareSettings;
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::tracking::initial_state;
use crate::core::sim::propagate;

/// Largest |x_i| (plant states), |u|, |ε| and |∫ε| of the nominal linear loop with gains `f`,
/// from the one propagator ([`propagate`]) at 3000 exact steps over the horizon.
fn excursions(problem: &Problem, f: &[f64]) -> Result<(Vec<f64>, f64, f64, f64)> {
    let system = problem.tracking_loop(&problem.qbox.nominal, f)?;
    let steps = 3000;
    let horizon = problem.config.montecarlo.horizon;
    let dt = horizon / steps as f64;
    let n = problem.plant.order();
    let z0 = initial_state(&system, &vec![0.0; n], &problem.reference);
    let (mut xs, mut u, mut e, mut ie) = (vec![0.0f64; n], 0.0f64, 0.0f64, 0.0f64);
    let mut integral = 0.0;
    let mut prev: Option<f64> = None;
    let diverged = propagate(&system, z0, None, horizon, dt, |_, h, z, [_, eps, uk]| {
        if let Some(p) = prev {
            integral += 0.5 * h * (p + eps);
        }
        prev = Some(eps);
        for i in 0..n {
            xs[i] = xs[i].max(z[i].abs());
        }
        u = u.max(uk.abs());
        e = e.max(eps.abs());
        ie = ie.max(integral.abs());
        true
    })?;
    if diverged && prev.is_none() {
        return Err(HipsoError::Numerical {
            stage: "compare scales".into(),
            reason: "the nominal loop's exponential failed".into(),
        });
    }
    if diverged || xs.iter().chain([&u, &e, &ie]).any(|v| !v.is_finite()) {
        return Err(HipsoError::NotStabilisable(
            "the proposed controller's nominal loop diverges; its response cannot size the Bryson scales".into(),
        ));
    }
    Ok((xs, u, e, ie))
}

/// A positive scale: `v`, or 1 where the response never moved.
fn scale(v: f64) -> f64 {
    if v > 0.0 { v } else { 1.0 }
}

impl CompareSettings {
    /// True when some scale is left to the plant, so that the comparison designs depend on the
    /// proposed controller's gains as well as on the configuration.
    pub fn sized_from_gains(&self) -> bool {
        self.state_max.is_empty()
            || self.input_max == 0.0
            || self.error_max == 0.0
            || self.integral_max == 0.0
            || self.mpc.input_limit == 0.0
    }

    /// The settings with every scale left to the plant (see the module doc) filled in from
    /// the response of the proposed controller with gains `f`.
    pub fn sized_to(&self, problem: &Problem, f: &[f64]) -> Result<CompareSettings> {
        let mut out = self.clone();
        if !self.sized_from_gains() {
            return Ok(out);
        }
        let (xs, u, e, ie) = excursions(problem, f)?;
        if out.state_max.is_empty() {
            out.state_max = xs.into_iter().map(scale).collect();
        }
        if out.input_max == 0.0 {
            out.input_max = scale(u);
        }
        if out.error_max == 0.0 {
            out.error_max = scale(e);
        }
        if out.integral_max == 0.0 {
            out.integral_max = scale(ie);
        }
        if out.mpc.input_limit == 0.0 {
            out.mpc.input_limit = match problem.plant.limits().input {
                Some([lo, hi]) => lo.abs().min(hi.abs()),
                None => 2.0 * out.input_max,
            };
        }
        Ok(out)
    }
}
