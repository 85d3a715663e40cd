//! Linear MPC (Section 6's "Model Predictive Controller") on the plant discretised with a
//! zero-order hold, a QP solved at every sample by clarabel.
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
//!   once per run; each sample only updates the linear term and calls clarabel.

use super::{
    CompareSettings, Controller, ControllerKind, Law, MpcSettings, SampledLaw, SampledRun, Scaling,
};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::state_space::StateSpace;
use crate::core::numerics::linalg::{SmallMat, expm, expm_balanced};
use crate::core::numerics::riccati::dare;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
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

/// A dense matrix as clarabel CSC (its upper triangle only when `upper`).
pub(crate) fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..cols {
        for i in 0..rows {
            if upper && i > j {
                break;
            }
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

#[derive(Debug, Clone)]
pub struct Mpc {
    pub settings: MpcSettings,
    /// Scaled condensed QP: ½ Uᵀ H U + (F z̄)ᵀ U, |U| ≤ ū_max.
    h: DMatrix<f64>,
    f: DMatrix<f64>,
    /// z̄ = diag(zscale)⁻¹ z.
    zscale: Vec<f64>,
    uscale: f64,
    n: usize,
    /// Unconstrained law u = k_x·x + k_r·x_r (physical).
    kx: Vec<f64>,
    kr: Vec<f64>,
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
        Ok(Mpc {
            settings: ms,
            h,
            f,
            zscale,
            uscale,
            n,
            kx: kz[..n].to_vec(),
            kr: kz[n..].to_vec(),
        })
    }

    fn qp_settings() -> Result<DefaultSettings<f64>> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .chordal_decomposition_enable(false)
            .max_iter(100)
            .build()
            .map_err(|e| HipsoError::Numerical {
                stage: "MPC".into(),
                reason: format!("clarabel settings: {e}"),
            })
    }
}

/// One run: the clarabel solver, set up once, with its linear term updated each sample.
pub struct MpcRun<'a> {
    mpc: &'a Mpc,
    solver: DefaultSolver<f64>,
    q: Vec<f64>,
    zbar: Vec<f64>,
}

impl SampledLaw for Mpc {
    fn period(&self) -> f64 {
        self.settings.sample_time
    }

    fn start(&self) -> Result<Box<dyn SampledRun + '_>> {
        let nh = self.settings.horizon;
        let ulim = self.settings.input_limit / self.uscale;
        let mut g = DMatrix::zeros(2 * nh, nh);
        for k in 0..nh {
            g[(k, k)] = 1.0;
            g[(nh + k, k)] = -1.0;
        }
        let b = vec![ulim; 2 * nh];
        let q = vec![0.0; nh];
        let solver = DefaultSolver::new(
            &csc(&self.h, true),
            &q,
            &csc(&g, false),
            &b,
            &[NonnegativeConeT(2 * nh)],
            Self::qp_settings()?,
        )
        .map_err(|e| HipsoError::Numerical {
            stage: "MPC".into(),
            reason: format!("clarabel setup: {e:?}"),
        })?;
        Ok(Box::new(MpcRun {
            mpc: self,
            solver,
            q,
            zbar: vec![0.0; self.zscale.len()],
        }))
    }

    fn unconstrained_gain(&self) -> (Vec<f64>, Vec<f64>) {
        (self.kx.clone(), self.kr.clone())
    }
}

impl SampledRun for MpcRun<'_> {
    fn control(&mut self, x: &[f64], x_r: &[f64]) -> Result<f64> {
        let m = self.mpc;
        let n = m.n;
        for (i, v) in x.iter().chain(x_r).enumerate() {
            self.zbar[i] = v / m.zscale[i];
        }
        debug_assert_eq!(n + x_r.len(), self.zbar.len());
        for (k, qk) in self.q.iter_mut().enumerate() {
            *qk = (0..self.zbar.len())
                .map(|j| m.f[(k, j)] * self.zbar[j])
                .sum();
        }
        self.solver
            .update_q(&self.q)
            .map_err(|e| HipsoError::Numerical {
                stage: "MPC".into(),
                reason: format!("clarabel update: {e}"),
            })?;
        self.solver.solve();
        match self.solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                Ok(self.solver.solution.x[0] * m.uscale)
            }
            s => Err(HipsoError::Numerical {
                stage: "MPC".into(),
                reason: format!("QP not solved ({s:?})"),
            }),
        }
    }
}

impl Controller for Mpc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Mpc
    }
    fn summary(&self) -> String {
        format!(
            "mpc: reference preview, Ts = {} s, N = {} (horizon {} s), |x_v| <= {} m, DARE \
             terminal cost, QP by clarabel each sample; unconstrained law k_x = {:?}, k_r = {:?}",
            self.settings.sample_time,
            self.settings.horizon,
            self.settings.sample_time * self.settings.horizon as f64,
            self.settings.input_limit,
            self.kx,
            self.kr
        )
    }
    fn law(&self) -> Law<'_> {
        Law::Sampled(self)
    }
}
