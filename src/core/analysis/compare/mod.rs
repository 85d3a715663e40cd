//! The comparison study of Section 6 (Tables 2–4): the proposed controller against an
//! auto-tuned PI, a linear MPC, an H∞ state feedback and an LMI state feedback with integral
//! action, under the same Monte Carlo draws.
//!
//! Why a module of its own: the paper ran these designs in MATLAB and printed only averages.
//! Here every design is computed (Riccati, QP and SDP solvers), every controller sees the same
//! seeded draws ([`crate::core::analysis::montecarlo::draw_points`], drawn once per variation), the
//! metrics are one definition ([`StepMetrics::from_samples`]), and unstable or diverging runs
//! are counted rather than hidden.
//!
//! - **One trait.** Each design is a type behind [`Controller`]. Its [`Law`] is either a
//!   continuous LTI system (proposed, PI, H∞, LMI) with input w = [x; ε] (the full plant
//!   state, as the paper's controllers measure it, and the tracking error ε = y − y_r):
//!   x_k' = A_k x_k + B_k w, u = C_k x_k + D_k w; or a sampled law (MPC) called every T_s with the plant state and the reference
//!   generator's state, its output held in between (zero-order hold).
//! - **Design at nominal.** Every controller is designed on the linear model at the nominal
//!   parameters (Section 6) and then tested unchanged at every draw.
//! - **Exact simulation.** The plant is stiff (with the paper's gains a pressure pole sits near
//!   −1.2e4 rad/s). A continuous loop [x, x_k, x_r] is propagated with e^{M dt}; a sampled one
//!   with the exponential of the plant, reference and held input [x, x_r, u]. No ODE steps.
//! - **Stability of a run.** A run counts as unstable when its linear loop at that draw is not
//!   asymptotically stable (continuous: an eigenvalue with Re ≥ 0; MPC: the loop of its
//!   unconstrained law has |z| ≥ 1), or when the simulation diverges
//!   ([`crate::core::analysis::sim::DIVERGENCE_BOUND`]).
//! - **Why the integrators leak.** The linear plant has a transmission zero at s = 0 from the
//!   spool x_v to φ: from eq. 23, x1'' − (J/(L m2)) φ'' = −g φ (J = I2 + L² m2), so ∫φ dt is a
//!   combination of x1' and φ' and the pendulum cannot be held tilted (DC gain 0). An exact
//!   integrator of ε is therefore an uncontrollable mode at s = 0: no feedback moves it, and
//!   the decay-rate LMI with it is infeasible (a test shows this). The PI, H∞ and LMI designs
//!   use the error integrator ξ' = −λ ξ + ε, λ = [`CompareSettings::leak`].
//! - **Scaling.** P_L is about 1e6 and b1 about 6e9: every design works in coordinates scaled
//!   by [`Scaling::bryson`] (each state and the input divided by its Bryson scale, so the
//!   weights become identities and the matrices are of order one) and unscales its gains.

pub mod hinf;
pub mod lmi;
pub mod mpc;
pub mod pi;
pub mod proposed;
pub mod scales;

pub use crate::core::config::compare::{
    CompareSettings, HinfSettings, LmiSettings, LmiVertices, MpcSettings, PiSettings,
};

use crate::core::analysis::metrics::{StepMetrics, average};
use crate::core::analysis::montecarlo::{MonteCarloSettings, draw_points};
use crate::core::analysis::sim::{DIVERGENCE_BOUND, SimSettings, Trajectory};
use crate::core::error::{HipsoError, Result};
use crate::core::model::plant::{LinearModel, SignalSource};
use crate::core::model::problem::Problem;
use crate::core::numerics::linalg::{SmallMat, eigenvalues, expm_balanced};
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The five controllers of the study, in table order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    Proposed,
    Pi,
    Mpc,
    Hinf,
    Lmi,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::Proposed,
        ControllerKind::Pi,
        ControllerKind::Mpc,
        ControllerKind::Hinf,
        ControllerKind::Lmi,
    ];

    /// The identifier used in JSON and on the command line.
    pub fn id(&self) -> &'static str {
        match self {
            ControllerKind::Proposed => "proposed",
            ControllerKind::Pi => "pi",
            ControllerKind::Mpc => "mpc",
            ControllerKind::Hinf => "hinf",
            ControllerKind::Lmi => "lmi",
        }
    }

    /// The row label of Tables 2–4.
    pub fn title(&self) -> &'static str {
        match self {
            ControllerKind::Proposed => "Proposed controller",
            ControllerKind::Pi => "PI (inner LQR, outer PI on the output)",
            ControllerKind::Mpc => "MPC",
            ControllerKind::Hinf => "H-infinity state feedback",
            ControllerKind::Lmi => "LMI state feedback + integral action",
        }
    }
}

/// A continuous LTI controller with input w = [x (n); ε]:
/// x_k' = A_k x_k + B_k w, u = C_k x_k + D_k w. Dense row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// Plant order n (w has n + 1 entries).
    pub n: usize,
    /// Controller order m.
    pub m: usize,
    /// m × m.
    pub a: Vec<f64>,
    /// m × (n + 1).
    pub b: Vec<f64>,
    /// m.
    pub c: Vec<f64>,
    /// n + 1.
    pub d: Vec<f64>,
}

impl StateSpace {
    /// A static or dynamic state feedback with an error integrator ξ' = −λ ξ + ε:
    /// u = k_x·x + k_ξ ξ + k_e ε.
    pub fn with_integrator(kx: &[f64], k_xi: f64, k_e: f64, leak: f64) -> Self {
        let n = kx.len();
        let mut b = vec![0.0; n + 1];
        b[n] = 1.0;
        let mut d = kx.to_vec();
        d.push(k_e);
        StateSpace {
            n,
            m: 1,
            a: vec![-leak],
            b,
            c: vec![k_xi],
            d,
        }
    }

    fn check(&self) -> Result<()> {
        let (n, m) = (self.n, self.m);
        if self.a.len() != m * m
            || self.b.len() != m * (n + 1)
            || self.c.len() != m
            || self.d.len() != n + 1
        {
            return Err(HipsoError::Numerical {
                stage: "controller".into(),
                reason: "inconsistent state-space dimensions".into(),
            });
        }
        Ok(())
    }
}

/// A controller sampled every [`SampledLaw::period`] with a zero-order hold.
pub trait SampledLaw: Send + Sync {
    /// Sample time T_s [s].
    fn period(&self) -> f64;
    /// A fresh run of the law (internal state at rest).
    fn start(&self) -> Result<Box<dyn SampledRun + '_>>;
    /// The law when no constraint is active, u = k_x·x + k_r·x_r, for the stability check.
    fn unconstrained_gain(&self) -> (Vec<f64>, Vec<f64>);
}

/// One run of a sampled law.
pub trait SampledRun {
    /// The input to hold over the next period, from the plant state `x` and the reference
    /// generator's state `x_r`.
    fn control(&mut self, x: &[f64], x_r: &[f64]) -> Result<f64>;
}

/// How a controller acts.
pub enum Law<'a> {
    Continuous(&'a StateSpace),
    Sampled(&'a dyn SampledLaw),
}

/// One design of the study.
pub trait Controller: Send + Sync {
    fn kind(&self) -> ControllerKind;
    /// Structure, criterion and the design's key numbers, in a few lines.
    fn summary(&self) -> String;
    /// Every number needed to rebuild the design with another tool.
    fn design(&self) -> DesignRecord;
    fn law(&self) -> Law<'_>;
}

/// A design as a reader rebuilds it elsewhere (`hipso compare --designs`): the law in words
/// and its numbers, in physical units unless a name says otherwise.
#[derive(Debug, Clone, Serialize)]
pub struct DesignRecord {
    pub controller: ControllerKind,
    pub law: String,
    pub values: Vec<(String, DesignValue)>,
}

/// One number, vector or matrix (rows) of a [`DesignRecord`].
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum DesignValue {
    Scalar(f64),
    Vector(Vec<f64>),
    Matrix(Vec<Vec<f64>>),
    Text(String),
}

impl DesignRecord {
    pub fn new(controller: ControllerKind, law: impl Into<String>) -> Self {
        DesignRecord {
            controller,
            law: law.into(),
            values: Vec::new(),
        }
    }

    pub fn scalar(mut self, name: &str, v: f64) -> Self {
        self.values.push((name.into(), DesignValue::Scalar(v)));
        self
    }

    pub fn vector(mut self, name: &str, v: &[f64]) -> Self {
        self.values
            .push((name.into(), DesignValue::Vector(v.to_vec())));
        self
    }

    pub fn matrix(mut self, name: &str, m: &DMatrix<f64>) -> Self {
        let rows = (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect();
        self.values.push((name.into(), DesignValue::Matrix(rows)));
        self
    }

    pub fn text(mut self, name: &str, v: impl Into<String>) -> Self {
        self.values.push((name.into(), DesignValue::Text(v.into())));
        self
    }
}

/// Diagonal scaling x = S x̄, u = s_u ū that brings a model to order one: the Bryson scales
/// of the design ([`Scaling::bryson`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scaling {
    pub state: Vec<f64>,
    pub input: f64,
}

impl Scaling {
    /// Bryson scaling: x = diag(x_max) x̄, u = u_max ū, so that the Bryson weights become
    /// Q̄ = I, R̄ = 1 and every scaled state and input is of order one in normal operation.
    pub fn bryson(state_max: &[f64], input_max: f64) -> Self {
        Scaling {
            state: state_max.to_vec(),
            input: input_max,
        }
    }

    /// (Ā, B̄) = (S⁻¹ A S, S⁻¹ B s_u).
    pub fn apply(&self, a: &DMatrix<f64>, b: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let s = &self.state;
        let ab = DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * s[j] / s[i]);
        let bb = DMatrix::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)] * self.input / s[i]);
        (ab, bb)
    }

    /// A state weight in scaled coordinates: S Q S.
    pub fn state_weight(&self, q: &DMatrix<f64>) -> DMatrix<f64> {
        let s = &self.state;
        DMatrix::from_fn(q.nrows(), q.ncols(), |i, j| q[(i, j)] * s[i] * s[j])
    }

    /// A gain ū = K̄ x̄ in physical units: K_i = s_u K̄_i / S_i.
    pub fn unscale_gain(&self, kbar: &[f64]) -> Vec<f64> {
        kbar.iter()
            .zip(&self.state)
            .map(|(k, s)| self.input * k / s)
            .collect()
    }
}

/// The plant's linear model as dense matrices (A n×n, B n×1, C 1×n).
pub fn model_matrices(model: &LinearModel) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let n = model.n;
    (
        DMatrix::from_row_slice(n, n, &model.a),
        DMatrix::from_column_slice(n, 1, &model.b),
        DMatrix::from_row_slice(1, n, &model.c),
    )
}

/// The plant augmented with the error integrator ξ' = −λ ξ + c x (− y_r, exogenous):
/// state [x; ξ], A_a = [[A, 0], [c, −λ]], B_a = [B; 0].
pub fn augment_integrator(model: &LinearModel, leak: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = model.n;
    let (a, b, c) = model_matrices(model);
    let mut aa = DMatrix::zeros(n + 1, n + 1);
    aa.view_mut((0, 0), (n, n)).copy_from(&a);
    aa.view_mut((n, 0), (1, n)).copy_from(&c);
    aa[(n, n)] = -leak;
    let mut ba = DMatrix::zeros(n + 1, 1);
    ba.view_mut((0, 0), (n, 1)).copy_from(&b);
    (aa, ba)
}

/// The nominal linear model of the problem (Section 6).
pub fn nominal_model(problem: &Problem) -> LinearModel {
    problem.plant.linearize(&problem.qbox.nominal)
}

impl CompareSettings {
    /// Bryson state weight for the plant (order n); missing entries weigh nothing.
    pub fn state_weight(&self, n: usize) -> Result<DMatrix<f64>> {
        if self.state_max.len() != n {
            return Err(HipsoError::invalid(
                "compare.state_max",
                format!(
                    "has {} entries, the plant order is {n}",
                    self.state_max.len()
                ),
            ));
        }
        Ok(DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                1.0 / (self.state_max[i] * self.state_max[i])
            } else {
                0.0
            }
        }))
    }
}

impl CompareSettings {
    /// The Bryson scaling of the integrator-augmented plant [x; ξ].
    pub fn augmented_scaling(&self, n: usize) -> Result<Scaling> {
        self.state_weight(n)?;
        let mut s = self.state_max.clone();
        s.push(self.integral_max);
        Ok(Scaling::bryson(&s, self.input_max))
    }
}

/// Design all five controllers at the nominal parameters. `proposed_gains` are the proposed
/// controller's gains in the problem's realization (e.g. the paper's).
pub fn design_all(
    problem: &Problem,
    settings: &CompareSettings,
    proposed_gains: &[f64],
) -> Result<Vec<Box<dyn Controller>>> {
    settings.validate()?;
    let sized = settings.sized_to(problem, proposed_gains)?;
    let settings = &sized;
    Ok(vec![
        Box::new(proposed::Proposed::new(problem, proposed_gains)?),
        Box::new(pi::PiController::design(problem, settings)?),
        Box::new(mpc::Mpc::design(problem, settings)?),
        Box::new(hinf::HinfController::design(problem, settings)?),
        Box::new(lmi::LmiController::design(problem, settings)?),
    ])
}

/// One simulated run of a controller.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerRun {
    pub trajectory: Trajectory,
    /// Largest growth rate of the linear loop [1/s]: max Re λ (continuous), ln|z|/T_s (MPC).
    pub max_growth: f64,
    /// The linear loop is asymptotically stable and the simulation did not diverge.
    pub stable: bool,
}

/// The continuous closed loop [x (n), x_k (m), x_r (r)] and the rows giving u and ε.
struct ContinuousLoop {
    a: SmallMat,
    u: Vec<f64>,
    eps: Vec<f64>,
    m: usize,
}

fn continuous_loop(
    model: &LinearModel,
    problem: &Problem,
    ss: &StateSpace,
) -> Result<ContinuousLoop> {
    ss.check()?;
    let (n, m, r) = (model.n, ss.m, problem.reference.order());
    if ss.n != n {
        return Err(HipsoError::invalid(
            "controller",
            format!("designed for order {}, the plant has {n}", ss.n),
        ));
    }
    let dim = n + m + r;
    if dim > crate::core::numerics::linalg::MAX_DIM {
        return Err(HipsoError::invalid("controller", "loop order too high"));
    }
    // w = E s with E the (n+1) × dim map: x, then ε = c x − c_r x_r.
    let mut eps = vec![0.0; dim];
    eps[..n].copy_from_slice(&model.c);
    eps[n + m] = -1.0;
    let w_row = |k: usize, j: usize| -> f64 {
        if k < n {
            if j == k { 1.0 } else { 0.0 }
        } else {
            eps[j]
        }
    };
    let mut u = vec![0.0; dim];
    for j in 0..dim {
        let mut v = 0.0;
        for k in 0..=n {
            v += ss.d[k] * w_row(k, j);
        }
        if j >= n && j < n + m {
            v += ss.c[j - n];
        }
        u[j] = v;
    }
    let mut a = SmallMat::zeros(dim);
    for i in 0..n {
        for j in 0..n {
            a.set(i, j, model.a(i, j));
        }
        for j in 0..dim {
            a.add_to(i, j, model.b[i] * u[j]);
        }
    }
    for i in 0..m {
        for j in 0..m {
            a.add_to(n + i, n + j, ss.a[i * m + j]);
        }
        for j in 0..dim {
            let mut v = 0.0;
            for k in 0..=n {
                v += ss.b[i * (n + 1) + k] * w_row(k, j);
            }
            a.add_to(n + i, j, v);
        }
    }
    let ar = problem.reference.matrix();
    for i in 0..r {
        for j in 0..r {
            a.set(n + m + i, n + m + j, ar.get(i, j));
        }
    }
    Ok(ContinuousLoop { a, u, eps, m })
}

fn expm_or_err(a: &SmallMat, t: f64) -> Result<SmallMat> {
    expm_balanced(a, t).ok_or_else(|| HipsoError::Numerical {
        stage: "comparison simulation".into(),
        reason: "matrix exponential failed (non-finite matrix)".into(),
    })
}

fn empty_trajectory(problem: &Problem, cap: usize) -> Trajectory {
    let names: Vec<String> = problem
        .plant
        .signals()
        .iter()
        .map(|s| s.name.to_string())
        .collect();
    Trajectory {
        t: Vec::with_capacity(cap),
        signals: vec![Vec::with_capacity(cap); names.len()],
        names,
        y_ref: Vec::with_capacity(cap),
        error: Vec::with_capacity(cap),
        u: Vec::with_capacity(cap),
        diverged: false,
    }
}

/// Record one sample; `prev` is the plant state of the previous sample (for integrals).
#[allow(clippy::too_many_arguments)]
fn record(
    traj: &mut Trajectory,
    problem: &Problem,
    t: f64,
    h: f64,
    x: &[f64],
    prev: &[f64],
    y_r: f64,
    eps: f64,
    u: f64,
) {
    traj.t.push(t);
    for (s, spec) in traj.signals.iter_mut().zip(problem.plant.signals()) {
        let v = match spec.source {
            SignalSource::State(i) => x[i],
            SignalSource::Integral(i) => match s.last() {
                None => 0.0,
                Some(&last) => last + 0.5 * h * (prev[i] + x[i]),
            },
            SignalSource::Output => eps + y_r,
        };
        s.push(v);
    }
    traj.y_ref.push(y_r);
    traj.error.push(eps);
    traj.u.push(u);
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Simulate controller `ctrl` on the linear plant at parameters `p` (a full parameter
/// vector) from the initial angle of `sim`, the controller at rest and the reference at its
/// x_r(0).
pub fn simulate(
    problem: &Problem,
    p: &[f64],
    ctrl: &dyn Controller,
    sim: &SimSettings,
) -> Result<ControllerRun> {
    sim.validate()?;
    if sim.nonlinear {
        return Err(HipsoError::invalid(
            "nonlinear",
            "the comparison study runs on the linear plant (Section 6)",
        ));
    }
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
    let model = problem.plant.linearize(p);
    let x0 = crate::core::analysis::sim::initial_plant_state(problem, p, sim.initial_angle_rad);
    match ctrl.law() {
        Law::Continuous(ss) => simulate_continuous(problem, &model, ss, &x0, sim),
        Law::Sampled(law) => simulate_sampled(problem, &model, law, &x0, sim),
    }
}

fn simulate_continuous(
    problem: &Problem,
    model: &LinearModel,
    ss: &StateSpace,
    x0: &[f64],
    sim: &SimSettings,
) -> Result<ControllerRun> {
    let cl = continuous_loop(model, problem, ss)?;
    let n = model.n;
    let pm = n + cl.m;
    let dm = DMatrix::from_fn(pm, pm, |i, j| cl.a.get(i, j));
    let max_growth = eigenvalues(&dm)
        .iter()
        .map(|z| z.0)
        .fold(f64::NEG_INFINITY, f64::max);
    let dim = cl.a.n;
    let times = crate::core::analysis::sim::sample_times(sim.horizon, sim.dt);
    let phi = expm_or_err(&cl.a, sim.dt)?;
    let mut traj = empty_trajectory(problem, times.len());
    let mut s = vec![0.0; dim];
    s[..n].copy_from_slice(x0);
    s[pm..].copy_from_slice(&problem.reference.x0);
    let mut next = vec![0.0; dim];
    let mut prev = s[..n].to_vec();
    for (k, &(t, h)) in times.iter().enumerate() {
        if k > 0 {
            prev.copy_from_slice(&s[..n]);
            if h == sim.dt {
                phi.mul_vec(&s, &mut next);
            } else {
                expm_or_err(&cl.a, h)?.mul_vec(&s, &mut next);
            }
            s.copy_from_slice(&next);
        }
        if s.iter().any(|v| !v.is_finite()) {
            traj.diverged = true;
            break;
        }
        let (yr, e, u) = (s[pm], dot(&cl.eps, &s), dot(&cl.u, &s));
        record(&mut traj, problem, t, h, &s[..n], &prev, yr, e, u);
        if s.iter().any(|v| v.abs() > DIVERGENCE_BOUND) {
            traj.diverged = true;
            break;
        }
    }
    Ok(ControllerRun {
        stable: max_growth < 0.0 && !traj.diverged,
        max_growth,
        trajectory: traj,
    })
}

fn simulate_sampled(
    problem: &Problem,
    model: &LinearModel,
    law: &dyn SampledLaw,
    x0: &[f64],
    sim: &SimSettings,
) -> Result<ControllerRun> {
    let n = model.n;
    let r = problem.reference.order();
    let ts = law.period();
    let ratio = ts / sim.dt;
    let per = ratio.round();
    if !(per >= 1.0 && (ratio - per).abs() < 1e-9 * ratio) {
        return Err(HipsoError::invalid(
            "compare.mpc.sample_time",
            format!(
                "{ts} s must be a whole multiple of the output step {} s",
                sim.dt
            ),
        ));
    }
    let per = per as usize;
    // Growth rate of the unconstrained law's discrete loop at this plant.
    let (kx, _) = law.unconstrained_gain();
    let (ad, bd) = mpc::discretize(model, ts)?;
    let acl = DMatrix::from_fn(n, n, |i, j| ad[(i, j)] + bd[(i, 0)] * kx[j]);
    let rho = eigenvalues(&acl)
        .iter()
        .map(|z| z.0.hypot(z.1))
        .fold(0.0, f64::max);
    let max_growth = rho.ln() / ts;
    // [x, x_r, u] with u held.
    let dim = n + r + 1;
    let mut m = SmallMat::zeros(dim);
    for i in 0..n {
        for j in 0..n {
            m.set(i, j, model.a(i, j));
        }
        m.set(i, n + r, model.b[i]);
    }
    let ar = problem.reference.matrix();
    for i in 0..r {
        for j in 0..r {
            m.set(n + i, n + j, ar.get(i, j));
        }
    }
    let phi = expm_or_err(&m, sim.dt)?;
    let times = crate::core::analysis::sim::sample_times(sim.horizon, sim.dt);
    let mut traj = empty_trajectory(problem, times.len());
    let mut z = vec![0.0; dim];
    z[..n].copy_from_slice(x0);
    z[n..n + r].copy_from_slice(&problem.reference.x0);
    let mut next = vec![0.0; dim];
    let mut prev = z[..n].to_vec();
    let mut run = law.start()?;
    for (k, &(t, h)) in times.iter().enumerate() {
        if k > 0 {
            prev.copy_from_slice(&z[..n]);
            if h == sim.dt {
                phi.mul_vec(&z, &mut next);
            } else {
                expm_or_err(&m, h)?.mul_vec(&z, &mut next);
            }
            z.copy_from_slice(&next);
        }
        if z.iter().any(|v| !v.is_finite()) {
            traj.diverged = true;
            break;
        }
        if k % per == 0 && k + 1 < times.len() {
            z[n + r] = run.control(&z[..n], &z[n..n + r])?;
        }
        let yr = z[n];
        let e = dot(&model.c, &z[..n]) - yr;
        record(&mut traj, problem, t, h, &z[..n], &prev, yr, e, z[n + r]);
        if z.iter().any(|v| v.abs() > DIVERGENCE_BOUND) {
            traj.diverged = true;
            break;
        }
    }
    Ok(ControllerRun {
        stable: max_growth < 0.0 && !traj.diverged,
        max_growth,
        trajectory: traj,
    })
}

/// One row of Tables 2–4.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerSummary {
    pub controller: ControllerKind,
    pub variation: f64,
    pub runs: usize,
    pub unstable_runs: usize,
    /// Averages over the stable runs (NaN when none is stable); `ise` is the mean ISE.
    pub average: StepMetrics,
}

impl ControllerSummary {
    /// "not robust (k of N unstable)" when some run is unstable.
    pub fn robust(&self) -> bool {
        self.unstable_runs == 0
    }
}

/// One table: every controller at one variation, on the same draws.
#[derive(Debug, Clone, Serialize)]
pub struct VariationTable {
    pub variation: f64,
    pub runs: usize,
    pub rows: Vec<ControllerSummary>,
}

/// Outcome of one (controller, draw) pair.
#[derive(Debug, Clone, Serialize)]
pub struct RunOutcome {
    pub q: Vec<f64>,
    pub stable: bool,
    pub max_growth: f64,
    pub metrics: Option<StepMetrics>,
    /// Why the run failed inside the loop (a solver error), if it did.
    pub failure: Option<String>,
}

fn run_one(
    problem: &Problem,
    ctrl: &dyn Controller,
    q: &[f64],
    mc: &MonteCarloSettings,
) -> Result<RunOutcome> {
    let p = problem.qbox.point(q);
    let run = match simulate(problem, &p, ctrl, &mc.sim()) {
        Ok(r) => r,
        // A solver failing inside the loop (e.g. an MPC QP) is a failed run, counted.
        Err(HipsoError::Numerical { stage, reason }) => {
            return Ok(RunOutcome {
                q: q.to_vec(),
                stable: false,
                max_growth: f64::NAN,
                metrics: None,
                failure: Some(format!("{stage}: {reason}")),
            });
        }
        Err(e) => return Err(e),
    };
    let metrics = if run.stable {
        StepMetrics::from_trajectory(&run.trajectory, mc.settling_band)
    } else {
        None
    };
    Ok(RunOutcome {
        q: q.to_vec(),
        stable: run.stable && metrics.is_some(),
        max_growth: run.max_growth,
        metrics,
        failure: None,
    })
}

/// Every controller on the given draws; outcomes per controller, in draw order. Runs in
/// parallel and collects in order, so the result does not depend on the thread count.
pub fn run_points(
    problem: &Problem,
    controllers: &[Box<dyn Controller>],
    qs: &[Vec<f64>],
    mc: &MonteCarloSettings,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<Vec<Vec<RunOutcome>>> {
    mc.sim().validate()?;
    problem.check_points(qs)?;
    let jobs: Vec<(usize, usize)> = (0..controllers.len())
        .flat_map(|c| (0..qs.len()).map(move |i| (c, i)))
        .collect();
    let done = AtomicUsize::new(0);
    let flat: Vec<RunOutcome> = jobs
        .par_iter()
        .map(|&(c, i)| {
            let r = run_one(problem, controllers[c].as_ref(), &qs[i], mc);
            if let Some(cb) = progress {
                cb(done.fetch_add(1, Ordering::Relaxed) + 1);
            }
            r
        })
        .collect::<Result<_>>()?;
    let mut out: Vec<Vec<RunOutcome>> = Vec::with_capacity(controllers.len());
    let mut it = flat.into_iter();
    for _ in controllers {
        out.push(it.by_ref().take(qs.len()).collect());
    }
    Ok(out)
}

/// One table of the study: the draws of `mc` (its variation, sampling, runs and seed),
/// drawn once and given to every controller.
pub fn run_variation(
    problem: &Problem,
    controllers: &[Box<dyn Controller>],
    mc: &MonteCarloSettings,
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<VariationTable> {
    mc.validate()?;
    let qs = draw_points(problem, mc);
    let outcomes = run_points(problem, controllers, &qs, mc, progress)?;
    let rows = controllers
        .iter()
        .zip(&outcomes)
        .map(|(c, runs)| {
            let (avg, unstable) = average(runs.iter().map(|r| r.metrics.as_ref()));
            ControllerSummary {
                controller: c.kind(),
                variation: mc.variation,
                runs: runs.len(),
                unstable_runs: unstable,
                average: avg,
            }
        })
        .collect();
    Ok(VariationTable {
        variation: mc.variation,
        runs: qs.len(),
        rows,
    })
}

/// The whole study: one table per variation of `variations`, `mc` giving the rest.
pub fn run_study(
    problem: &Problem,
    controllers: &[Box<dyn Controller>],
    mc: &MonteCarloSettings,
    variations: &[f64],
    progress: Option<&(dyn Fn(usize) + Sync)>,
) -> Result<Vec<VariationTable>> {
    variations
        .iter()
        .map(|&v| {
            let mut s = mc.clone();
            s.variation = v;
            run_variation(problem, controllers, &s, progress)
        })
        .collect()
}

/// The five responses at one point q of the box (for the GUI's comparison panel).
pub fn responses_at(
    problem: &Problem,
    controllers: &[Box<dyn Controller>],
    q: &[f64],
    sim: &SimSettings,
) -> Result<Vec<(ControllerKind, ControllerRun)>> {
    problem.check_points(&[q])?;
    let p = problem.qbox.point(q);
    controllers
        .par_iter()
        .map(|c| Ok((c.kind(), simulate(problem, &p, c.as_ref(), sim)?)))
        .collect()
}
