//! The linear loop of a plant whose input saturates ([`Limits::input`]): the plant receives
//! u clamped to [lo, hi], so the loop is piecewise linear and is no longer propagated by one
//! matrix exponential.
//!
//! With z = [x, x_c, x_r] and the loop matrix M of [`ClosedLoop`] (which feeds back the
//! unclamped u = k·z), z' = M z + [b; 0; 0] (sat(u) − u). This is integrated by classical RK4
//! at an internal step h = min(dt, 0.5/ρ), ρ the spectral radius of M (as the nonlinear
//! simulation of [`crate::core::analysis::sim`]), with outputs every dt. Signals, divergence
//! and the state bound are handled as in the unsaturated simulation; `u` records the input the
//! plant received.
//!
//! [`Limits::input`]: crate::core::model::plant::Limits::input
//! [`ClosedLoop`]: crate::core::model::tracking::ClosedLoop

use crate::core::analysis::sim::{
    DIVERGENCE_BOUND, Trajectory, check_inputs, sample_times, spectral_radius,
};
use crate::core::error::Result;
use crate::core::model::plant::SignalSource;
use crate::core::model::problem::Problem;

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// As [`crate::core::analysis::sim::simulate_linear`], with the plant's input saturation.
pub fn simulate_linear_saturated(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0_plant: &[f64],
    horizon: f64,
    dt: f64,
) -> Result<Trajectory> {
    check_inputs(problem, p, f, x0_plant, horizon, dt)?;
    let model = problem.plant.linearize(p);
    let cl = problem.closed_loop(p, f)?;
    let limits = problem.plant.limits();
    let n = cl.n;
    let dim = cl.a.n;
    let rho = spectral_radius(&cl);
    let h_max = if rho.is_finite() && rho > 0.0 {
        dt.min(0.5 / rho)
    } else {
        dt
    };
    let rhs = |z: &[f64], dz: &mut [f64]| {
        cl.a.mul_vec(z, dz);
        let u = dot(&cl.u, z);
        let du = limits.saturate(u) - u;
        if du != 0.0 {
            for i in 0..n {
                dz[i] += model.b[i] * du;
            }
        }
    };
    let specs = problem.plant.signals();
    let names: Vec<String> = specs.iter().map(|s| s.name.to_string()).collect();
    let times = sample_times(horizon, dt);
    let cap = times.len();
    let mut traj = Trajectory {
        t: Vec::with_capacity(cap),
        signals: vec![Vec::with_capacity(cap); names.len()],
        names,
        y_ref: Vec::with_capacity(cap),
        error: Vec::with_capacity(cap),
        u: Vec::with_capacity(cap),
        diverged: false,
    };
    let mut z = cl.initial_state(x0_plant, &problem.reference);
    let mut prev = z.clone();
    let mut k = [
        vec![0.0; dim],
        vec![0.0; dim],
        vec![0.0; dim],
        vec![0.0; dim],
    ];
    let mut tmp = vec![0.0; dim];
    for (step, &(t, interval)) in times.iter().enumerate() {
        if step > 0 {
            prev.copy_from_slice(&z);
            let count = (interval / h_max).ceil().max(1.0) as usize;
            let h = interval / count as f64;
            for _ in 0..count {
                let [k1, k2, k3, k4] = &mut k;
                rhs(&z, k1);
                for i in 0..dim {
                    tmp[i] = z[i] + 0.5 * h * k1[i];
                }
                rhs(&tmp, k2);
                for i in 0..dim {
                    tmp[i] = z[i] + 0.5 * h * k2[i];
                }
                rhs(&tmp, k3);
                for i in 0..dim {
                    tmp[i] = z[i] + h * k3[i];
                }
                rhs(&tmp, k4);
                for i in 0..dim {
                    z[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
                }
            }
        }
        if z.iter().any(|v| !v.is_finite()) {
            traj.diverged = true;
            break;
        }
        traj.t.push(t);
        let (y_r, eps) = (z[n + cl.r], dot(&cl.eps, &z));
        for (s, spec) in traj.signals.iter_mut().zip(specs) {
            let v = match spec.source {
                SignalSource::State(i) => z[i],
                SignalSource::Integral(i) => match s.last() {
                    None => 0.0,
                    Some(&last) => last + 0.5 * interval * (prev[i] + z[i]),
                },
                SignalSource::Output => eps + y_r,
            };
            s.push(v);
        }
        traj.y_ref.push(y_r);
        traj.error.push(eps);
        traj.u.push(limits.saturate(dot(&cl.u, &z)));
        if z.iter().any(|v| v.abs() > DIVERGENCE_BOUND) || limits.out_of_bounds(&z[..n]) {
            traj.diverged = true;
            break;
        }
    }
    Ok(traj)
}
