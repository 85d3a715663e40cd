//! Linear MPC (Section 6's "Model Predictive Controller") on the plant discretised with a
//! zero-order hold, a QP solved exactly at every sample.
//!
//! - **Model:** z = [x; x_r], the plant state and the reference generator's state, with
//!   z_{k+1} = A_z z_k + B_z u_k (plant by ZOH at T_s, reference by e^{A_r T_s}). The
//!   controller measures x (full state, like the other designs) and knows x_r.
//! - **Reference tracking: reference preview.** The future reference over the horizon is
//!   predicted exactly from x_r (the reference generator of eq. 2 is part of the model), so
//!   there is no offset-free disturbance model. Nothing is lost in steady state: y_r → 0 and
//!   the plant's equilibrium for u = 0 is x = 0 at every q.
//! - **Cost:** Σ_{k=1}^{N−1} (q_e ε_k² + x_kᵀ Q_x x_k + r u_{k−1}²) + z_Nᵀ P z_N + r u_{N−1}²,
//!   with Bryson weights q_e = 1/ε_max², Q_x = diag(1/x_max²), r = 1/u_max²
//!   ([`super::CompareSettings`]) and P the discrete Riccati solution for the same stage cost
//!   ([`crate::core::numerics::riccati::dare`]), so the unconstrained law is the infinite-horizon LQ preview
//!   law and the nominal loop is stable.
//! - **Constraints:** |u_k| ≤ [`MpcSettings::input_limit`] (spool displacement) over the
//!   horizon.
//! - **QP:** condensed (the N inputs are the variables), scaled by [`super::Scaling`], set up
//!   once per design (H and the bounds never change); each sample only computes the linear
//!   term and solves by [`crate::core::numerics::boxqp`], an active-set method warm-started
//!   from the previous sample's active set shifted one step (usually one linear solve).

use super::{
    CompareSettings, Controller, ControllerKind, Design, Law, MpcSettings, SampledLaw, SampledRun,
    Scaling,
};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::state_space::StateSpace;
use crate::core::numerics::boxqp::{Bound, BoxQp};
use crate::core::numerics::linalg::{SmallMat, expm, expm_balanced};
use crate::core::numerics::riccati::dare;
use nalgebra::DMatrix;

/// The plant's ZOH discretisation (A_d, B_d) at step `ts`, from e^{[[A, B], [0, 0]] ts}.
pub fn discretize(model: &StateSpace, ts: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let n = model.n_states;
    let mut m = SmallMat::zeros(n + 1);
    for i in 0..n {
        for j in 0..n {
            m.set(i, j, model.a(i, j));
        }
        m.set(i, n, model.b[i]);
    }
    let e = expm_balanced(&m, ts).ok_or_else(|| HipsoError::Numerical {
        stage: "MPC".into(),
        reason: "discretisation failed".into(),
    })?;
    Ok((
        DMatrix::from_fn(n, n, |i, j| e.get(i, j)),
        DMatrix::from_fn(n, 1, |i, _| e.get(i, n)),
    ))
}

#[derive(Debug, Clone)]
pub struct Mpc {
    pub settings: MpcSettings,
    /// Scaled condensed QP: ½ Uᵀ H U + (F z̄)ᵀ U, |U| ≤ ū_max; H and the bounds are the
    /// same at every sample of every run, so they are checked and factored once.
    qp: BoxQp,
    f: DMatrix<f64>,
    /// z̄ = diag(zscale)⁻¹ z.
    zscale: Vec<f64>,
    uscale: f64,
    n: usize,
    /// Unconstrained law u = k_x·x + k_r·x_r (physical).
    kx: Vec<f64>,
    kr: Vec<f64>,
    /// The stage weights (q_e, diag Q_x, r) in physical units, and the terminal cost P in
    /// the scaled coordinates, for [`Controller::design`].
    weights: (f64, Vec<f64>, f64),
    terminal: DMatrix<f64>,
}

impl Mpc {
    pub fn design(problem: &Problem, settings: &CompareSettings) -> Result<Self> {
        let model = super::nominal_model(problem);
        Self::design_on(problem, &model, settings)
    }

    pub fn design_on(
        problem: &Problem,
        model: &StateSpace,
        settings: &CompareSettings,
    ) -> Result<Self> {
        let ms = settings.mpc.clone();
        ms.validate()?;
        let n = model.n_states;
        let r = problem.reference.order();
        let nz = n + r;
        let ts = ms.sample_time;
        let (ad, bd) = discretize(model, ts)?;
        let mut arm = problem.reference.matrix();
        arm.scale(ts);
        let ard = expm(&arm).ok_or_else(|| HipsoError::Numerical {
            stage: "MPC".into(),
            reason: "reference discretisation failed".into(),
        })?;
        // Bryson scaling of the plant; x_r in units of the error scale.
        settings.state_weight(n)?;
        let sc = Scaling::bryson(&settings.state_max, settings.input_max);
        let mut zscale = sc.state.clone();
        zscale.extend(std::iter::repeat_n(settings.error_max, r));
        let uscale = sc.input;
        let mut az = DMatrix::zeros(nz, nz);
        for i in 0..n {
            for j in 0..n {
                az[(i, j)] = ad[(i, j)] * zscale[j] / zscale[i];
            }
        }
        for i in 0..r {
            for j in 0..r {
                az[(n + i, n + j)] = ard.get(i, j);
            }
        }
        let bz = DMatrix::from_fn(nz, 1, |i, _| {
            if i < n {
                bd[(i, 0)] * uscale / zscale[i]
            } else {
                0.0
            }
        });
        // Stage weight on z: q_e (c x − c_r x_r)² + xᵀ Q_x x, in scaled coordinates.
        let mut erow = vec![0.0; nz];
        erow[..n].copy_from_slice(&model.c);
        erow[n] = -1.0;
        let qe = 1.0 / (settings.error_max * settings.error_max);
        let qx = settings.state_weight(n)?;
        let qz = DMatrix::from_fn(nz, nz, |i, j| {
            let mut v = qe * erow[i] * erow[j];
            if i < n && j < n {
                v += qx[(i, j)];
            }
            v * zscale[i] * zscale[j]
        });
        let ru = (uscale / settings.input_max).powi(2);
        let rz = DMatrix::from_element(1, 1, ru);
        let p = dare(&az, &bz, &qz, &rz)?;
        let weights = (
            qe,
            (0..n).map(|i| qx[(i, i)]).collect(),
            1.0 / (settings.input_max * settings.input_max),
        );
        // Condensed prediction: Z = Φ z0 + Γ U.
        let nh = ms.horizon;
        let mut phi = DMatrix::zeros(nh * nz, nz);
        let mut gam = DMatrix::zeros(nh * nz, nh);
        let mut apow = DMatrix::<f64>::identity(nz, nz);
        let mut apb = Vec::with_capacity(nh); // A^k B
        let mut cur = bz.clone();
        for _ in 0..nh {
            apb.push(cur.clone());
            cur = &az * cur;
        }
        for k in 0..nh {
            apow = &az * apow;
            phi.view_mut((k * nz, 0), (nz, nz)).copy_from(&apow);
            for j in 0..=k {
                gam.view_mut((k * nz, j), (nz, 1)).copy_from(&apb[k - j]);
            }
        }
        let mut qbar = DMatrix::zeros(nh * nz, nh * nz);
        for k in 0..nh {
            let w = if k + 1 == nh { &p } else { &qz };
            qbar.view_mut((k * nz, k * nz), (nz, nz)).copy_from(w);
        }
        let gq = gam.transpose() * &qbar;
        let mut h = &gq * &gam + DMatrix::<f64>::identity(nh, nh) * ru;
        let ht = h.transpose();
        h = (&h + ht) * 0.5;
        let f = &gq * &phi;
        // Unconstrained law: U* = −H⁻¹ F z̄0, u0 = first row.
        let hinv_f =
            h.clone()
                .cholesky()
                .map(|c| c.solve(&f))
                .ok_or_else(|| HipsoError::Numerical {
                    stage: "MPC".into(),
                    reason: "the QP Hessian is not positive definite".into(),
                })?;
        let kz: Vec<f64> = (0..nz)
            .map(|j| -hinv_f[(0, j)] * uscale / zscale[j])
            .collect();
        let ulim = ms.input_limit / uscale;
        let hrow: Vec<f64> = (0..nh)
            .flat_map(|i| (0..nh).map(move |j| (i, j)))
            .map(|(i, j)| h[(i, j)])
            .collect();
        let qp = BoxQp::new(&hrow, &vec![-ulim; nh], &vec![ulim; nh])?;
        Ok(Mpc {
            settings: ms,
            qp,
            f,
            zscale,
            uscale,
            n,
            kx: kz[..n].to_vec(),
            kr: kz[n..].to_vec(),
            weights,
            terminal: p,
        })
    }
}

/// One run: the warm start it carries from sample to sample.
pub struct MpcRun<'a> {
    mpc: &'a Mpc,
    q: Vec<f64>,
    zbar: Vec<f64>,
    /// The last solution's active set, shifted one sample: the guess for the next QP.
    warm: Vec<Bound>,
}

impl Mpc {
    /// The QP's linear term F z̄0 for plant state `x` and reference state `x_r` (scaled
    /// coordinates), into `q`.
    fn linear_term_into(&self, x: &[f64], x_r: &[f64], zbar: &mut [f64], q: &mut [f64]) {
        for (i, v) in x.iter().chain(x_r).enumerate() {
            zbar[i] = v / self.zscale[i];
        }
        for (k, qk) in q.iter_mut().enumerate() {
            *qk = (0..zbar.len()).map(|j| self.f[(k, j)] * zbar[j]).sum();
        }
    }

    /// The condensed QP of one sample, min ½ UᵀHU + qᵀU with |U_k| ≤ the scaled input limit:
    /// its fixed part and its linear term for (`x`, `x_r`). For checks against another solver.
    pub fn qp_at(&self, x: &[f64], x_r: &[f64]) -> (&BoxQp, Vec<f64>) {
        let mut zbar = vec![0.0; self.zscale.len()];
        let mut q = vec![0.0; self.settings.horizon];
        self.linear_term_into(x, x_r, &mut zbar, &mut q);
        (&self.qp, q)
    }

    /// The scale of the QP's variables: u = U_0 × this.
    pub fn input_scale(&self) -> f64 {
        self.uscale
    }

    /// The scales of z = [x; x_r] in the QP's coordinates (z̄ = z / scale).
    pub fn state_scales(&self) -> &[f64] {
        &self.zscale
    }
}

impl SampledLaw for Mpc {
    fn period(&self) -> f64 {
        self.settings.sample_time
    }

    fn start(&self) -> Result<Box<dyn SampledRun + '_>> {
        let nh = self.settings.horizon;
        Ok(Box::new(MpcRun {
            mpc: self,
            q: vec![0.0; nh],
            zbar: vec![0.0; self.zscale.len()],
            warm: Vec::new(),
        }))
    }

    fn unconstrained_gain(&self) -> (Vec<f64>, Vec<f64>) {
        (self.kx.clone(), self.kr.clone())
    }
}

impl SampledRun for MpcRun<'_> {
    fn control(&mut self, x: &[f64], x_r: &[f64]) -> Result<f64> {
        let m = self.mpc;
        debug_assert_eq!(m.n + x_r.len(), self.zbar.len());
        m.linear_term_into(x, x_r, &mut self.zbar, &mut self.q);
        let sol = m.qp.solve(&self.q, &self.warm)?;
        // Receding horizon: the next sample's plan is this one's, one step on.
        self.warm.clear();
        self.warm.extend_from_slice(&sol.active[1..]);
        if let Some(last) = sol.active.last() {
            self.warm.push(*last);
        }
        Ok(sol.x[0] * m.uscale)
    }
}

impl Design for Mpc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Mpc
    }
    fn record(&self) -> super::DesignRecord {
        super::DesignRecord::new(
            ControllerKind::Mpc,
            "condensed linear MPC with reference preview on the ZOH plant: minimise sum q_e e_k^2 + x_k' Q_x x_k + r u_k^2 over N samples plus the terminal cost z_N' P z_N (z = [x; x_r], P from the DARE, scaled coordinates z / z_scale), subject to |u_k| <= input_limit; u is the first input of the QP's solution",
        )
        .scalar("sample_time", self.settings.sample_time)
        .scalar("horizon_samples", self.settings.horizon as f64)
        .scalar("input_limit", self.settings.input_limit)
        .scalar("q_e", self.weights.0)
        .vector("q_x_diagonal", &self.weights.1)
        .scalar("r", self.weights.2)
        .vector("z_scale", &self.zscale)
        .matrix("terminal_cost_scaled", &self.terminal)
        .vector("unconstrained_gain_x", &self.kx)
        .vector("unconstrained_gain_x_r", &self.kr)
    }
}

impl Controller for Mpc {
    fn law(&self) -> Law<'_> {
        Law::Sampled(self)
    }
}
