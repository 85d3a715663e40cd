//! Time responses of the closed loop (plant + tracking controller + reference generator) at one
//! full parameter vector `p` and one gain vector `f` (in the problem's configured realization).
//!
//! - **Linear plant:** the closed loop of [`ClosedLoop`] (state [x (n), x_c (r), x_r (r)]) is
//!   propagated exactly at the output step: x_{k+1} = e^{A dt} x_k, with a balanced
//!   scaling-and-squaring exponential. No ODE time stepping. Signals of kind
//!   [`SignalSource::Integral`] (the cart position) are integrated from the samples by the
//!   trapezoid rule.
//! - **Nonlinear plant:** the plant's full state ([`NonlinearPlant`]) is simulated with the same
//!   controller: x_c' = A_D x_c + e_r ε, x_r' = A_r x_r, u = f_x·x_lin + f_e·x_c, with
//!   x_lin = `to_linear(s)` and ε = c·x_lin − y_r. The pressure pole is fast (about 1e4
//!   rad/s) but nearly linear, so the loop is integrated by the exponential integrator ETDRK4
//!   ([`crate::core::numerics::etd`]; Cox and Matthews 2002, Hochbruck and Ostermann 2010) on
//!   the split z' = J (z − z*) + N, J the loop's Jacobian at the equilibrium z* by central
//!   differences, at a fixed step h = dt/m ≤ 16/ρ (ρ the spectral radius of the linear
//!   closed-loop matrix at the same `p`; m = 1 for the paper's loop at dt = 1 ms). The paper's
//!   draws are then within 1e-8 of RK4 at 0.125/ρ (tests/nonlinear_etd.rs). Classical RK4 at
//!   h = min(dt, 0.5/ρ) remains the fallback: for an output interval in which the input
//!   saturation clamps (N is not smooth there) or the exponential step leaves the divergence
//!   bound (far from z* the split can go unstable), the shortened last interval, a loop
//!   whose linear closed loop is not Hurwitz (its runs leave z*), and a loop whose
//!   Jacobian is not finite or whose input saturates at z*. Outputs every dt.
//!
//! Both stop and mark the trajectory `diverged` when a value becomes non-finite or exceeds
//! [`DIVERGENCE_BOUND`], or when the linear state leaves the plant's state bound
//! ([`Limits::state`]; for the pendulum |φ| ≤ π/2: it has fallen over). The sample that first
//! exceeds a bound is kept if it is finite. A plant with an input saturation
//! ([`Limits::input`]) receives the clamped input; its linear loop is then no longer linear
//! and is simulated by [`crate::core::analysis::saturated`].

use crate::core::config::limits;
use crate::core::error::{HipsoError, Result};
use crate::core::model::plant::{Limits, NonlinearPlant, SignalSource};
use crate::core::model::problem::Problem;
use crate::core::model::tracking::ClosedLoop;
use crate::core::numerics::etd::{EtdWork, Etdrk4, jacobian};
use crate::core::numerics::linalg::{
    MAX_DIM, SmallMat, eigenvalues, expm_balanced, spectral_abscissa,
};
use serde::Serialize;

/// |value| above which a simulation counts as diverged (any state component).
pub const DIVERGENCE_BOUND: f64 = 1e12;
/// |output| above which the nonlinear simulation counts as diverged (φ: fallen over).
pub const NONLINEAR_OUTPUT_LIMIT: f64 = std::f64::consts::FRAC_PI_2;
/// Most RK4 steps of one nonlinear simulation (a stiff loop needs h = 0.5/ρ).
pub const MAX_RK4_STEPS: f64 = 2e8;

/// Sampled time response.
#[derive(Debug, Clone, Serialize)]
pub struct Trajectory {
    /// Sample times, t[0] = 0, uniform step dt except possibly a shorter last one.
    pub t: Vec<f64>,
    /// Names of `signals`, from [`crate::core::model::plant::Signal::name`].
    pub names: Vec<String>,
    /// One series per [`crate::core::model::plant::Plant::signals`] entry (signal 0 is the output).
    pub signals: Vec<Vec<f64>>,
    /// Reference y_r(t).
    pub y_ref: Vec<f64>,
    /// Tracking error ε(t) = y(t) − y_r(t).
    pub error: Vec<f64>,
    /// Control input u(t).
    pub u: Vec<f64>,
    /// True when the run stopped early (non-finite or out-of-bounds values).
    pub diverged: bool,
}

impl Trajectory {
    fn with_capacity(names: Vec<String>, cap: usize) -> Self {
        let k = names.len();
        Trajectory {
            t: Vec::with_capacity(cap),
            names,
            signals: vec![Vec::with_capacity(cap); k],
            y_ref: Vec::with_capacity(cap),
            error: Vec::with_capacity(cap),
            u: Vec::with_capacity(cap),
            diverged: false,
        }
    }

    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The output y = ε + y_r.
    pub fn output(&self) -> Vec<f64> {
        self.error
            .iter()
            .zip(&self.y_ref)
            .map(|(e, r)| e + r)
            .collect()
    }

    /// The series of the signal called `name`.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.signals[i].as_slice())
    }
}

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimSettings {
    /// Simulated time [s].
    pub horizon: f64,
    /// Output sample step [s].
    pub dt: f64,
    /// Initial output offset (pendulum angle from upright) [rad].
    pub initial_angle_rad: f64,
    /// Simulate the nonlinear model instead of the linear one.
    pub nonlinear: bool,
}

impl SimSettings {
    pub fn validate(&self) -> Result<()> {
        if !(self.horizon > 0.0 && self.horizon.is_finite()) {
            return Err(HipsoError::invalid(
                "horizon",
                "must be positive and finite",
            ));
        }
        if !(self.dt > 0.0 && self.dt.is_finite() && self.dt <= self.horizon) {
            return Err(HipsoError::invalid(
                "dt",
                "must be positive and at most the horizon",
            ));
        }
        if !self.initial_angle_rad.is_finite() {
            return Err(HipsoError::invalid("initial_angle_deg", "must be finite"));
        }
        limits::check_count(
            "horizon",
            "samples (horizon / dt)",
            limits::sim_samples(self.horizon, self.dt),
            limits::MAX_SIM_SAMPLES,
        )
    }
}

/// Simulate per `settings`: linear or nonlinear, from the plant state whose output is the
/// initial angle (see [`initial_plant_state`]).
pub fn simulate(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    settings: &SimSettings,
) -> Result<Trajectory> {
    settings.validate()?;
    let x0 = initial_plant_state(problem, p, settings.initial_angle_rad);
    if settings.nonlinear {
        simulate_nonlinear(problem, p, f, &x0, settings.horizon, settings.dt)
    } else if problem.plant.limits().input.is_some() {
        crate::core::analysis::saturated::simulate_linear_saturated(
            problem,
            p,
            f,
            &x0,
            settings.horizon,
            settings.dt,
        )
    } else {
        simulate_linear(problem, p, f, &x0, settings.horizon, settings.dt)
    }
}

/// The linear plant state with output y0 and the least norm: x0 = y0·c/|c|². For the hydraulic
/// pendulum (c = [0, 1, 0, 0]) this is [0, φ0, 0, 0].
pub fn initial_plant_state(problem: &Problem, p: &[f64], y0: f64) -> Vec<f64> {
    let c = problem.plant.linearize(p).c;
    let c2: f64 = c.iter().map(|v| v * v).sum();
    if c2 == 0.0 || y0 == 0.0 {
        return vec![0.0; c.len()];
    }
    c.iter().map(|v| y0 * v / c2).collect()
}

/// Output-sample times k·dt up to the horizon, with the step that led to each (0 for the
/// first). The last step is shortened to land exactly on the horizon; every other step is
/// exactly `dt`.
pub fn sample_times(horizon: f64, dt: f64) -> Vec<(f64, f64)> {
    let full = (horizon / dt * (1.0 + 1e-12)).floor() as usize;
    let mut t: Vec<(f64, f64)> = (0..=full)
        .map(|k| (k as f64 * dt, if k == 0 { 0.0 } else { dt }))
        .collect();
    let rest = horizon - full as f64 * dt;
    if rest > 1e-9 * dt {
        t.push((horizon, rest));
    } else if let Some(l) = t.last_mut() {
        l.0 = horizon;
    }
    t
}

pub(crate) fn check_inputs(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0: &[f64],
    horizon: f64,
    dt: f64,
) -> Result<()> {
    if p.len() != problem.plant.parameters().len() {
        return Err(HipsoError::invalid(
            "p",
            format!(
                "has {} entries, the plant has {} parameters",
                p.len(),
                problem.plant.parameters().len()
            ),
        ));
    }
    if f.len() != problem.gains_dim() {
        return Err(HipsoError::invalid(
            "gains",
            format!("has {} entries, expected {}", f.len(), problem.gains_dim()),
        ));
    }
    if x0.len() != problem.plant.order() {
        return Err(HipsoError::invalid(
            "x0",
            format!(
                "has {} entries, the plant order is {}",
                x0.len(),
                problem.plant.order()
            ),
        ));
    }
    SimSettings {
        horizon,
        dt,
        initial_angle_rad: 0.0,
        nonlinear: false,
    }
    .validate()
}

fn expm_or_err(a: &SmallMat, t: f64) -> Result<SmallMat> {
    expm_balanced(a, t).ok_or_else(|| HipsoError::Numerical {
        stage: "simulation".into(),
        reason: "the closed-loop matrix exponential failed (non-finite matrix)".into(),
    })
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Linear closed loop from plant state `x0`, controller at rest and reference at its x_r(0),
/// propagated exactly with e^{A dt}.
pub fn simulate_linear(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0_plant: &[f64],
    horizon: f64,
    dt: f64,
) -> Result<Trajectory> {
    check_inputs(problem, p, f, x0_plant, horizon, dt)?;
    let cl = problem.closed_loop(p, f)?;
    let n = cl.n;
    let dim = cl.a.n;
    let specs = problem.plant.signals();
    let limits = problem.plant.limits();
    let names = specs.iter().map(|s| s.name.to_string()).collect();
    // A loop whose matrix or exponential overflows has diverged before the first step.
    let Some(phi) = expm_balanced(&cl.a, dt).filter(|_| cl.a.is_finite()) else {
        let mut traj = Trajectory::with_capacity(names, 0);
        traj.diverged = true;
        return Ok(traj);
    };
    let times = sample_times(horizon, dt);
    let mut traj = Trajectory::with_capacity(names, times.len());
    let mut x = cl.initial_state(x0_plant, &problem.reference);
    let mut next = vec![0.0; dim];
    let mut prev_state = x.clone();
    for (k, &(t, h)) in times.iter().enumerate() {
        if k > 0 {
            if h == dt {
                phi.mul_vec(&x, &mut next);
            } else {
                expm_or_err(&cl.a, h)?.mul_vec(&x, &mut next);
            }
            prev_state.copy_from_slice(&x);
            x.copy_from_slice(&next);
        }
        if x.iter().any(|v| !v.is_finite()) {
            traj.diverged = true;
            break;
        }
        traj.t.push(t);
        let (y_r, eps) = (x[n + cl.r], dot(&cl.eps, &x));
        for (s, spec) in traj.signals.iter_mut().zip(specs) {
            let v = match spec.source {
                SignalSource::State(i) => x[i],
                SignalSource::Integral(i) => match s.last() {
                    None => 0.0,
                    Some(&last) => last + 0.5 * h * (prev_state[i] + x[i]),
                },
                SignalSource::Output => eps + y_r,
            };
            s.push(v);
        }
        traj.y_ref.push(y_r);
        traj.error.push(eps);
        traj.u.push(dot(&cl.u, &x));
        if x.iter().any(|v| v.abs() > DIVERGENCE_BOUND) || limits.out_of_bounds(&x[..n]) {
            traj.diverged = true;
            break;
        }
    }
    Ok(traj)
}

/// Spectral radius max |λ| of the whole linear closed-loop matrix.
pub fn spectral_radius(cl: &ClosedLoop) -> f64 {
    eigenvalues(&cl.a.to_dmatrix())
        .iter()
        .map(|(re, im)| re.hypot(*im))
        .fold(0.0, f64::max)
}

/// The nonlinear plant with the tracking controller and reference generator. `x0_plant` is the
/// initial deviation in linear coordinates (mapped by `lift_linear`); the controller starts at
/// rest and the reference at its x_r(0).
pub fn simulate_nonlinear(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0_plant: &[f64],
    horizon: f64,
    dt: f64,
) -> Result<Trajectory> {
    nonlinear_run(problem, p, f, x0_plant, horizon, dt, None)
}

/// [`simulate_nonlinear`] by classical RK4 alone, at an internal step of at most `h` (and at
/// most today's 0.5/ρ): the reference the exponential integrator is checked against.
pub fn simulate_nonlinear_rk4(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0_plant: &[f64],
    horizon: f64,
    dt: f64,
    h: f64,
) -> Result<Trajectory> {
    if !(h > 0.0 && h.is_finite()) {
        return Err(HipsoError::invalid("h", "must be positive and finite"));
    }
    nonlinear_run(problem, p, f, x0_plant, horizon, dt, Some(h))
}

fn nonlinear_run(
    problem: &Problem,
    p: &[f64],
    f: &[f64],
    x0_plant: &[f64],
    horizon: f64,
    dt: f64,
    rk4_only: Option<f64>,
) -> Result<Trajectory> {
    check_inputs(problem, p, f, x0_plant, horizon, dt)?;
    let Some(nl) = problem.plant.nonlinear() else {
        return Err(HipsoError::invalid(
            "montecarlo.nonlinear",
            format!(
                "the plant \"{}\" has no nonlinear model",
                problem.plant.name()
            ),
        ));
    };
    let model = problem.plant.linearize(p);
    let cl = problem.closed_loop(p, f)?;
    let rho = spectral_radius(&cl);
    let h_max = if rho.is_finite() && rho > 0.0 {
        dt.min(0.5 / rho)
    } else {
        dt
    };
    let h_max = rk4_only.map_or(h_max, |h| h_max.min(h));
    limits::check_count(
        "montecarlo.nonlinear",
        "RK4 steps (horizon × 2ρ, ρ the loop's spectral radius)",
        (horizon / h_max).ceil(),
        MAX_RK4_STEPS,
    )?;
    let f_aug = problem.to_augmented(f)?;
    let r = problem.reference.order();
    let (fe, fx) = f_aug.split_at(r);
    let sys = NlLoop {
        nl,
        limits: problem.plant.limits(),
        p,
        c: &model.c,
        fx,
        fe,
        a_ref: problem.reference.matrix(),
        ds: nl.dim(),
        n: model.n,
        r,
    };
    let dim = sys.ds + 2 * r;
    let mut z = vec![0.0; dim];
    nl.lift_linear(x0_plant, &mut z[..sys.ds]);
    z[sys.ds + r..].copy_from_slice(&problem.reference.x0);

    let times = sample_times(horizon, dt);
    let specs = problem.plant.signals();
    let names = specs.iter().map(|s| s.name.to_string()).collect();
    let mut traj = Trajectory::with_capacity(names, times.len());
    let mut ws = Rk4Work::new(dim, sys.n);
    let mut sig = vec![0.0; specs.len()];
    // The split about z* is trusted only where the linear loop attracts to z*: a run of an
    // unstable loop leaves its neighbourhood (the pendulum falls over), and RK4 follows it.
    let attracting = spectral_abscissa(&eigenvalues(&cl.a.to_dmatrix())) < 0.0;
    let etd = match rk4_only {
        None if attracting => sys.exponential(&z, dt, h_max),
        _ => None,
    };
    let mut etd_ws = EtdWork::new(dim);
    let mut z_prev = z.clone();
    for (k, &(t, interval)) in times.iter().enumerate() {
        if k > 0 {
            let exp_done = match &etd {
                Some((e, steps)) if interval == dt => {
                    z_prev.copy_from_slice(&z);
                    let mut smooth = true;
                    for _ in 0..*steps {
                        smooth &= e.step(&mut z, &mut |z, dz| sys.smooth_rhs(z, dz), &mut etd_ws);
                    }
                    // Far from z* (a pendulum falling over) the split can go unstable: RK4
                    // decides whether the loop itself diverges.
                    let ok = smooth && z.iter().all(|v| v.abs() <= DIVERGENCE_BOUND);
                    if !ok {
                        z.copy_from_slice(&z_prev);
                    }
                    ok
                }
                _ => false,
            };
            if !exp_done {
                let steps = (interval / h_max).ceil().max(1.0) as usize;
                let h = interval / steps as f64;
                for _ in 0..steps {
                    sys.rk4_step(&mut z, h, &mut ws);
                }
            }
        }
        if z.iter().any(|v| !v.is_finite()) {
            traj.diverged = true;
            break;
        }
        let (y, yr, u) = sys.outputs(&z, &mut ws.xlin);
        nl.signal_values(&z[..sys.ds], &mut sig);
        traj.t.push(t);
        for (s, v) in traj.signals.iter_mut().zip(&sig) {
            s.push(*v);
        }
        traj.y_ref.push(yr);
        traj.error.push(y - yr);
        traj.u.push(u);
        if sys.limits.out_of_bounds(&ws.xlin) || z.iter().any(|v| v.abs() > DIVERGENCE_BOUND) {
            traj.diverged = true;
            break;
        }
    }
    Ok(traj)
}

/// Steps of the exponential integrator per output interval dt: h = dt/m ≤ 16/ρ, 32 times the
/// RK4 step `h_rk4` = min(dt, 0.5/ρ) (a fixed, conservative rule: at h = 1e-3 s the paper's
/// draws are within 3e-9 of RK4 at 0.125/ρ, and the error falls as h⁴).
fn etd_steps(dt: f64, h_rk4: f64) -> usize {
    (dt / (32.0 * h_rk4) * (1.0 - 1e-12)).ceil().max(1.0) as usize
}

/// The nonlinear closed loop's right-hand side, state z = [s (ds), x_c (r), x_r (r)].
struct NlLoop<'a> {
    nl: &'a dyn NonlinearPlant,
    limits: Limits,
    p: &'a [f64],
    c: &'a [f64],
    fx: &'a [f64],
    fe: &'a [f64],
    /// A_r; also A_D, the controller's companion matrix (as in [`ClosedLoop::new`]).
    a_ref: SmallMat,
    ds: usize,
    n: usize,
    r: usize,
}

struct Rk4Work {
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    xlin: Vec<f64>,
}

impl Rk4Work {
    fn new(dim: usize, n: usize) -> Self {
        Rk4Work {
            k: std::array::from_fn(|_| vec![0.0; dim]),
            tmp: vec![0.0; dim],
            xlin: vec![0.0; n],
        }
    }
}

impl NlLoop<'_> {
    /// (y, y_r, u) at state z.
    #[inline]
    fn outputs(&self, z: &[f64], xlin: &mut [f64]) -> (f64, f64, f64) {
        self.nl.to_linear(&z[..self.ds], xlin);
        let xc = &z[self.ds..self.ds + self.r];
        let y = dot(self.c, xlin);
        let yr = z[self.ds + self.r];
        let u = self.limits.saturate(dot(self.fx, xlin) + dot(self.fe, xc));
        (y, yr, u)
    }

    fn rhs(&self, z: &[f64], dz: &mut [f64], xlin: &mut [f64]) {
        let (ds, r) = (self.ds, self.r);
        let (y, yr, u) = self.outputs(z, xlin);
        let eps = y - yr;
        self.nl.rhs(self.p, &z[..ds], u, &mut dz[..ds]);
        let xc = &z[ds..ds + r];
        let xr = &z[ds + r..];
        for i in 0..r {
            let mut vc = 0.0;
            let mut vr = 0.0;
            for j in 0..r {
                let a = self.a_ref.get(i, j);
                vc += a * xc[j];
                vr += a * xr[j];
            }
            dz[ds + i] = vc;
            dz[ds + r + i] = vr;
        }
        dz[ds + r - 1] += eps;
    }

    /// F(z) into `dz`; false where the input saturation clamps (F is not smooth there).
    fn smooth_rhs(&self, z: &[f64], dz: &mut [f64]) -> bool {
        let mut xlin = [0.0; MAX_DIM];
        let xlin = &mut xlin[..self.n];
        self.rhs(z, dz, xlin);
        if self.limits.input.is_none() {
            return true;
        }
        let v = dot(self.fx, xlin) + dot(self.fe, &z[self.ds..self.ds + self.r]);
        self.limits.saturate(v) == v
    }

    /// The exponential integrator ([`Etdrk4`]) about the equilibrium z* = (lift_linear(0), 0,
    /// 0) with the steps per output interval `dt`, or None where the Jacobian is not finite
    /// or the input saturates at z* (the caller then integrates by RK4).
    fn exponential(&self, z0: &[f64], dt: f64, h_rk4: f64) -> Option<(Etdrk4, usize)> {
        let mut z_eq = vec![0.0; z0.len()];
        self.nl
            .lift_linear(&vec![0.0; self.n], &mut z_eq[..self.ds]);
        let mut f_eq = vec![0.0; z0.len()];
        if !self.smooth_rhs(&z_eq, &mut f_eq) {
            return None;
        }
        let j = jacobian(
            |z, dz| {
                self.smooth_rhs(z, dz);
            },
            &z_eq,
        )
        .ok()?;
        let steps = etd_steps(dt, h_rk4);
        // The controller and reference rows are linear in (x_lin, x_c, x_r), and x_lin is an
        // affine function of the plant state: only the plant rows can be nonlinear.
        let rows: Vec<usize> = (0..self.ds).collect();
        let e = Etdrk4::new(&j, &z_eq, &f_eq, dt / steps as f64, Some(&rows)).ok()?;
        Some((e, steps))
    }

    fn rk4_step(&self, z: &mut [f64], h: f64, w: &mut Rk4Work) {
        let Rk4Work { k, tmp, xlin } = w;
        let [k1, k2, k3, k4] = k;
        self.rhs(z, k1, xlin);
        for i in 0..z.len() {
            tmp[i] = z[i] + 0.5 * h * k1[i];
        }
        self.rhs(tmp, k2, xlin);
        for i in 0..z.len() {
            tmp[i] = z[i] + 0.5 * h * k2[i];
        }
        self.rhs(tmp, k3, xlin);
        for i in 0..z.len() {
            tmp[i] = z[i] + h * k3[i];
        }
        self.rhs(tmp, k4, xlin);
        for i in 0..z.len() {
            z[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
}
