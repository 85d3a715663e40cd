//! The linear loop of a plant whose input saturates ([`Limits::input`]): the plant receives
//! u clamped to [lo, hi], so the loop is piecewise linear and is not propagated by one matrix
//! exponential.
//!
//! With z = [x, x_k, x_r] and the matrix M of the tracking loop (a
//! [`StateSpace`] with outputs [y_r, ε, u], which feeds back the unclamped u = k·z),
//! z' = M z + [b; 0; 0] (sat(u) − u). This is integrated by classical RK4 at an internal step
//! h = min(dt, 0.5/ρ), ρ the spectral radius of M (as the nonlinear simulation of
//! [`crate::core::sim`]), with outputs every dt; a loop that would take more than
//! [`MAX_RK4_STEPS`] steps is refused before the first one, naming `plant.limits.input`. Signals, divergence and the state
//! bound are handled as in the unsaturated simulation, through the same
//! [`crate::core::sim::Recorder`]; `u` records the input the plant received.
//!
//! [`Limits::input`]: crate::core::model::plant::Limits::input

use crate::core::config::limits;
use crate::core::error::Result;
use crate::core::model::plant::{Limits, Signal};
use crate::core::model::state_space::StateSpace;
use crate::core::numerics::rk4::Rk4;
use crate::core::sim::{
    DIVERGENCE_BOUND, MAX_RK4_STEPS, Recorder, Trajectory, dot, sample_times, spectral_radius,
};

/// The tracking loop `system` (no input, outputs [y_r, ε, u], the plant's state first) of
/// `plant`, from `z`, with the plant's input clamped by `limits`.
pub(crate) fn simulate_saturated(
    system: &StateSpace,
    plant: &StateSpace,
    mut z: Vec<f64>,
    specs: &[Signal],
    limits: Limits,
    horizon: f64,
    dt: f64,
) -> Result<Trajectory> {
    let n = plant.n_states;
    let dim = system.n_states;
    let a = system.a_small();
    let (eps_row, u_row) = (system.c_row(1), system.c_row(2));
    let y_r_at = system
        .c_row(0)
        .iter()
        .position(|&v| v != 0.0)
        .unwrap_or(dim - 1);
    let rho = spectral_radius(system);
    let h_max = if rho.is_finite() && rho > 0.0 {
        dt.min(0.5 / rho)
    } else {
        dt
    };
    let rhs = |z: &[f64], dz: &mut [f64]| {
        a.mul_vec(z, dz);
        let u = dot(u_row, z);
        let du = limits.saturate(u) - u;
        if du != 0.0 {
            for i in 0..n {
                dz[i] += plant.b[i] * du;
            }
        }
    };
    let times = sample_times(horizon, dt);
    // A stiff loop would take ρ·horizon steps: refuse it up front, as the nonlinear
    // simulation does, rather than run for minutes.
    let steps: f64 = times
        .iter()
        .skip(1)
        .map(|&(_, interval)| (interval / h_max).ceil().max(1.0))
        .sum();
    limits::check_count(
        "plant.limits.input",
        "RK4 steps of the saturated loop (horizon × 2ρ, ρ the loop's spectral radius)",
        steps,
        MAX_RK4_STEPS,
    )?;
    let mut rec = Recorder::new(specs, n, times.len());
    let mut rk4 = Rk4::new(dim);
    for (step, &(t, interval)) in times.iter().enumerate() {
        if step > 0 {
            let count = (interval / h_max).ceil().max(1.0) as usize;
            let h = interval / count as f64;
            for _ in 0..count {
                rk4.step(&mut z, h, rhs);
            }
        }
        if z.iter().any(|v| !v.is_finite()) {
            return Ok(rec.finish(true));
        }
        let u = limits.saturate(dot(u_row, &z));
        rec.linear(t, interval, &z[..n], z[y_r_at], dot(eps_row, &z), u);
        if z.iter().any(|v| v.abs() > DIVERGENCE_BOUND) || limits.out_of_bounds(&z[..n]) {
            return Ok(rec.finish(true));
        }
    }
    Ok(rec.finish(false))
}
