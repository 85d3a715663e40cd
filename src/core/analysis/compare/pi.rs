//! The auto-tuned PI of Section 6, in the structure the paper implies: a PI outer loop on φ
//! around a stabilising state-feedback inner loop.
//!
//! - **Why an inner loop.** A PI on the angle alone cannot stabilise this plant: the open loop
//!   has a pole at about +4.96 rad/s and, from x_v to φ, a zero at s = 0 (module doc of
//!   [`super`]), so no PI of φ moves the unstable pole far enough without the other states.
//! - **Inner loop:** u = K_in x + v, K_in the LQR gain at the nominal plant with Bryson weights
//!   Q = diag(1/x_max²), R = 1/u_max² ([`super::CompareSettings::state_max`],
//!   [`super::CompareSettings::input_max`]), from the Riccati solver of [`crate::core::numerics::riccati`].
//! - **Outer PI:** v = k_p ε + k_i ξ, ξ' = −λ ξ + ε. The integrator leaks (λ =
//!   [`super::CompareSettings::leak`]) because an exact one cancels the plant's zero at s = 0
//!   and leaves a closed-loop pole at the origin.
//! - **Tuning criterion (stated):** minimise the ISE ∫₀^∞ ε² dt of the nominal loop for the
//!   reference y_r = t e^{−t}, computed exactly from a Lyapunov equation, subject to every
//!   closed-loop pole having damping ratio ≥ [`PiSettings::min_damping`] and decay rate ≥
//!   [`PiSettings::min_decay`] (without them the ISE optimum drives the loop to lightly
//!   damped, fragile poles, and the integrator's pole onto the plant's zero at s = 0). The search is a deterministic
//!   Nelder–Mead over (k_p, k_i) from k_p = k_i = 0.

use super::{
    CompareSettings, Controller, ControllerKind, Design, Law, Scaling, integral_state_feedback,
    nominal_model,
};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::state_space::StateSpace;
use crate::core::model::tracking::{closed_loop, initial_state};
use crate::core::numerics::riccati::lqr;
use nalgebra::DMatrix;

#[derive(Debug, Clone)]
pub struct PiController {
    /// Inner LQR gain on x (physical units).
    pub inner: Vec<f64>,
    pub kp: f64,
    pub ki: f64,
    pub leak: f64,
    /// The nominal ISE at the tuned gains.
    pub ise: f64,
    pub ss: StateSpace,
}

/// Exact ISE ∫₀^∞ ε² dt of a continuous controller on `model` for the configured reference,
/// or +∞ when the loop is not asymptotically stable.
pub fn exact_ise(problem: &Problem, model: &StateSpace, ss: &StateSpace) -> Result<f64> {
    let feedback = closed_loop(model, ss)?;
    if feedback.poles().iter().any(|z| z.0 >= 0.0) {
        return Ok(f64::INFINITY);
    }
    let system = feedback.driven_by(&problem.reference.model());
    let dim = system.n_states;
    let m = DMatrix::from_row_slice(dim, dim, &system.a);
    // Output 1 of the driven loop is ε.
    let e = DMatrix::from_row_slice(1, dim, system.c_row(1));
    let q = e.transpose() * &e;
    let p = crate::core::numerics::riccati::lyapunov(&m, &q)?;
    let s0 = initial_state(&system, &vec![0.0; model.n_states], &problem.reference);
    let s0 = DMatrix::from_column_slice(dim, 1, &s0);
    let v = (s0.transpose() * p * s0)[(0, 0)];
    Ok(if v.is_finite() && v >= 0.0 {
        v
    } else {
        f64::INFINITY
    })
}

/// (smallest damping ratio, smallest decay rate −Re λ) over the closed-loop poles.
fn damping_and_decay(model: &StateSpace, ss: &StateSpace) -> Result<(f64, f64)> {
    let ev = closed_loop(model, ss)?.poles();
    let zeta = ev
        .iter()
        .map(|&(re, im)| -re / re.hypot(im).max(f64::MIN_POSITIVE))
        .fold(f64::INFINITY, f64::min);
    let sigma = ev.iter().map(|z| -z.0).fold(f64::INFINITY, f64::min);
    Ok((zeta, sigma))
}

/// Deterministic Nelder–Mead (standard coefficients) minimising `f` from simplex `x`.
pub(crate) fn nelder_mead(
    f: &dyn Fn(&[f64]) -> Result<f64>,
    mut simplex: Vec<Vec<f64>>,
    iterations: usize,
) -> Result<(Vec<f64>, f64)> {
    let dim = simplex[0].len();
    let mut vals: Vec<f64> = simplex.iter().map(|x| f(x)).collect::<Result<_>>()?;
    for _ in 0..iterations {
        let mut idx: Vec<usize> = (0..=dim).collect();
        idx.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        simplex = idx.iter().map(|&i| simplex[i].clone()).collect();
        vals = idx.iter().map(|&i| vals[i]).collect();
        let spread = (vals[dim] - vals[0]).abs();
        if vals[dim].is_finite() && spread <= 1e-14 * vals[0].abs().max(1e-300) {
            break;
        }
        let centroid: Vec<f64> = (0..dim)
            .map(|j| simplex[..dim].iter().map(|x| x[j]).sum::<f64>() / dim as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..dim)
                .map(|j| centroid[j] + t * (simplex[dim][j] - centroid[j]))
                .collect()
        };
        let xr = along(-1.0);
        let fr = f(&xr)?;
        if fr < vals[0] {
            let xe = along(-2.0);
            let fe = f(&xe)?;
            if fe < fr {
                simplex[dim] = xe;
                vals[dim] = fe;
            } else {
                simplex[dim] = xr;
                vals[dim] = fr;
            }
        } else if fr < vals[dim - 1] {
            simplex[dim] = xr;
            vals[dim] = fr;
        } else {
            let (xc, fc) = if fr < vals[dim] {
                let x = along(-0.5);
                let v = f(&x)?;
                (x, v)
            } else {
                let x = along(0.5);
                let v = f(&x)?;
                (x, v)
            };
            if fc < vals[dim].min(fr) {
                simplex[dim] = xc;
                vals[dim] = fc;
            } else {
                for i in 1..=dim {
                    for j in 0..dim {
                        simplex[i][j] = simplex[0][j] + 0.5 * (simplex[i][j] - simplex[0][j]);
                    }
                    vals[i] = f(&simplex[i])?;
                }
            }
        }
    }
    let best = (0..=dim)
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    Ok((simplex[best].clone(), vals[best]))
}

impl PiController {
    pub fn design(problem: &Problem, settings: &CompareSettings) -> Result<Self> {
        let model = nominal_model(problem);
        let n = model.n_states;
        let (a, b, _, _) = model.matrices();
        settings.state_weight(n)?;
        let sc = Scaling::bryson(&settings.state_max, settings.input_max);
        let (ab, bb) = sc.apply(&a, &b);
        let q = sc.state_weight(&settings.state_weight(n)?);
        let r = DMatrix::from_element(1, 1, (sc.input / settings.input_max).powi(2));
        let (_, kbar) = lqr(&ab, &bb, &q, &r)?;
        let kbar: Vec<f64> = kbar.iter().copied().collect();
        let inner = sc.unscale_gain(&kbar);
        let leak = settings.leak;
        let build = |kp: f64, ki: f64| integral_state_feedback(&inner, ki, kp, leak);
        let (zmin, smin) = (settings.pi.min_damping, settings.pi.min_decay);
        let cost = |g: &[f64]| -> Result<f64> {
            let ss = build(g[0], g[1]);
            let (zeta, sigma) = damping_and_decay(&model, &ss)?;
            if zeta < zmin || sigma < smin {
                return Ok(f64::INFINITY);
            }
            exact_ise(problem, &model, &ss)
        };
        // Step of the size of the inner loop's angle gain.
        let step = inner[model.c.iter().position(|&v| v != 0.0).unwrap_or(0)]
            .abs()
            .max(f64::MIN_POSITIVE);
        let simplex = vec![vec![0.0, 0.0], vec![step, 0.0], vec![0.0, step]];
        let (g, ise) = nelder_mead(&cost, simplex, settings.pi.iterations)?;
        if !ise.is_finite() {
            return Err(HipsoError::NotStabilisable(
                "PI tuning found no gains meeting the damping constraint".into(),
            ));
        }
        let ss = build(g[0], g[1]);
        Ok(PiController {
            inner,
            kp: g[0],
            ki: g[1],
            leak,
            ise,
            ss,
        })
    }
}

impl Design for PiController {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pi
    }
    fn record(&self) -> super::DesignRecord {
        super::DesignRecord::new(
            ControllerKind::Pi,
            "u = K_in x + kp e + ki xi, xi' = -leak xi + e; K_in the LQR gain for Q = diag(1/state_max^2), R = 1/input_max^2; kp, ki minimise the nominal ISE subject to the damping constraint",
        )
        .vector("inner_lqr_gain", &self.inner)
        .scalar("kp", self.kp)
        .scalar("ki", self.ki)
        .scalar("leak", self.leak)
        .scalar("nominal_ise", self.ise)
    }
}

impl Controller for PiController {
    fn law(&self) -> Law<'_> {
        Law::Continuous(&self.ss)
    }
}
