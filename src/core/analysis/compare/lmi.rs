//! LMI state feedback with integral action (Section 6's "LMI-based state-feedback controller
//! with integral action"), solved as an SDP by clarabel's PSD-cone interior-point solver.
//!
//! **Plant.** x_a = [x; ξ], ξ' = −λ ξ + ε (the integrator on the tracking error, leaking for
//! the reason in [`super`]'s module doc), ẋ_a = A_i x_a + B_i u for each vertex i:
//! the nominal model only ([`LmiVertices::Nominal`], Section 6's setting), or every corner of
//! the uncertainty box Q ([`LmiVertices::Box`]). A(q), B(q) are multi-affine in q (products
//! like Kq·β), so the box's image lies in the convex hull of the corners' and the corner
//! design holds over all of Q.
//!
//! **The LMI (stated).** In the Bryson-scaled coordinates of [`super::Scaling::bryson`]
//! (so ‖K‖ is measured in units of the acceptable sizes), with u = K x_a,
//! K = Y X⁻¹, find X = Xᵀ, Y and κ minimising κ subject to, for every vertex i:
//!
//! ```text
//! X ⪰ I
//! A_i X + X A_iᵀ + B_i Y + Yᵀ B_iᵀ + 2 α X ⪯ 0                  (decay rate α)
//! [[ ρ X, −M_i ], [ −M_iᵀ, ρ X ]] ⪰ 0,  M_i = (A_i + c I) X + B_i Y  (disk |s + c| ≤ ρ)
//! [[ κ, Y ], [ Yᵀ, X ]] ⪰ 0                                        (‖Y X^{-1/2}‖² ≤ κ)
//! ```
//!
//! (Chilali & Gahinet 1996): every closed-loop pole of A_i + B_i K then has Re ≤ −α and lies in
//! the disk of centre −c and radius ρ, and since X ⪰ I, ‖K‖ ≤ √κ: minimising κ gives the
//! smallest gain meeting the pole region. An infeasible problem (for instance λ = 0, whose
//! integrator mode is uncontrollable, or α ≥ c + ρ) is returned as
//! [`HipsoError::Infeasible`], never as a controller. A solution is checked by the
//! eigenvalues of every block ([`LmiController::min_block_eigenvalue`]).

use super::{
    CompareSettings, Controller, ControllerKind, Design, Law, LmiVertices, augment_integrator,
    integral_state_feedback,
};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::state_space::StateSpace;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, PSDTriangleConeT, SolverStatus, SupportedConeT,
};
use nalgebra::DMatrix;

// clarabel's PSD cone needs BLAS and LAPACK: the system's (Debian: liblapack-dev, libblas-dev).
#[link(name = "lapack")]
#[link(name = "blas")]
unsafe extern "C" {}

/// The SDP's data for one set of vertex models (scaled).
#[derive(Debug, Clone)]
pub struct LmiProblem {
    pub vertices: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    pub alpha: f64,
    pub c: f64,
    pub rho: f64,
}

/// A solution: X, Y, κ and the scaled gain K̄ = Y X⁻¹.
#[derive(Debug, Clone)]
pub struct LmiSolution {
    pub x: DMatrix<f64>,
    pub y: DMatrix<f64>,
    pub kappa: f64,
    pub k: DMatrix<f64>,
}

/// svec of a symmetric k×k matrix: upper triangle, column by column, off-diagonals × √2.
fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let k = m.nrows();
    let mut out = Vec::with_capacity(k * (k + 1) / 2);
    for j in 0..k {
        for i in 0..=j {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            out.push(if i == j {
                v
            } else {
                v * std::f64::consts::SQRT_2
            });
        }
    }
    out
}

impl LmiProblem {
    fn dim(&self) -> usize {
        self.vertices[0].0.nrows()
    }

    /// Number of decision variables: X (N(N+1)/2), Y (N), κ.
    fn nvars(&self) -> usize {
        let n = self.dim();
        n * (n + 1) / 2 + n + 1
    }

    /// (X, Y, κ) from the decision vector.
    fn unpack(&self, v: &[f64]) -> (DMatrix<f64>, DMatrix<f64>, f64) {
        let n = self.dim();
        let mut x = DMatrix::zeros(n, n);
        let mut k = 0;
        for j in 0..n {
            for i in 0..=j {
                x[(i, j)] = v[k];
                x[(j, i)] = v[k];
                k += 1;
            }
        }
        let y = DMatrix::from_row_slice(1, n, &v[k..k + n]);
        (x, y, v[k + n])
    }

    /// Every LMI block at (X, Y, κ); each must be ⪰ 0.
    pub fn blocks(&self, x: &DMatrix<f64>, y: &DMatrix<f64>, kappa: f64) -> Vec<DMatrix<f64>> {
        let n = self.dim();
        let eye = DMatrix::<f64>::identity(n, n);
        let mut out = vec![x - &eye];
        for (a, b) in &self.vertices {
            let axby = a * x + b * y;
            let lyap = &axby + axby.transpose() + x * (2.0 * self.alpha);
            out.push(-lyap);
            let m = &axby + x * self.c;
            let mut disk = DMatrix::zeros(2 * n, 2 * n);
            disk.view_mut((0, 0), (n, n)).copy_from(&(x * self.rho));
            disk.view_mut((n, n), (n, n)).copy_from(&(x * self.rho));
            disk.view_mut((0, n), (n, n)).copy_from(&(-&m));
            disk.view_mut((n, 0), (n, n)).copy_from(&(-m.transpose()));
            out.push(disk);
        }
        let mut g = DMatrix::zeros(n + 1, n + 1);
        g[(0, 0)] = kappa;
        g.view_mut((0, 1), (1, n)).copy_from(y);
        g.view_mut((1, 0), (n, 1)).copy_from(&y.transpose());
        g.view_mut((1, 1), (n, n)).copy_from(x);
        out.push(g);
        out
    }

    /// Solve the SDP with clarabel. Infeasibility is an error ([`HipsoError::Infeasible`]).
    pub fn solve(&self) -> Result<LmiSolution> {
        let nv = self.nvars();
        let at = |v: &[f64]| {
            let (x, y, k) = self.unpack(v);
            self.blocks(&x, &y, k)
        };
        // Each block is affine in the variables: B(v) = B0 + Σ v_j B_j.
        let zero = vec![0.0; nv];
        let b0: Vec<Vec<f64>> = at(&zero).iter().map(svec).collect();
        let mut cols: Vec<Vec<Vec<f64>>> = Vec::with_capacity(nv);
        for j in 0..nv {
            let mut e = zero.clone();
            e[j] = 1.0;
            let bj: Vec<Vec<f64>> = at(&e)
                .iter()
                .map(svec)
                .zip(&b0)
                .map(|(s, s0)| s.iter().zip(s0).map(|(a, b)| a - b).collect())
                .collect();
            cols.push(bj);
        }
        // s = b − A x ∈ K with b = svec(B0), A[:, j] = −svec(B_j).
        let blocks0 = at(&zero);
        let sizes: Vec<usize> = blocks0.iter().map(|m| m.nrows()).collect();
        let rows: usize = b0.iter().map(|s| s.len()).sum();
        let b: Vec<f64> = b0.concat();
        let mut dense = DMatrix::zeros(rows, nv);
        for j in 0..nv {
            let col: Vec<f64> = cols[j].concat();
            for i in 0..rows {
                dense[(i, j)] = -col[i];
            }
        }
        let a = csc(&dense, false);
        let p = CscMatrix::<f64>::zeros((nv, nv));
        let mut q = vec![0.0; nv];
        q[nv - 1] = 1.0;
        let cones: Vec<SupportedConeT<f64>> = sizes.iter().map(|&k| PSDTriangleConeT(k)).collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(400)
            .build()
            .map_err(|e| numerical(format!("clarabel settings: {e}")))?;
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings)
            .map_err(|e| numerical(format!("clarabel setup: {e:?}")))?;
        solver.solve();
        let status = solver.solution.status;
        match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(HipsoError::Infeasible {
                    stage: "LMI".into(),
                    reason: format!(
                        "no X, Y meet the pole region (decay {}, disk centre -{}, radius {}) \
                         at {} vertex model(s) (clarabel: {status:?})",
                        self.alpha,
                        self.c,
                        self.rho,
                        self.vertices.len()
                    ),
                });
            }
            other => return Err(numerical(format!("clarabel ended with {other:?}"))),
        }
        let (x, y, kappa) = self.unpack(&solver.solution.x);
        let xinv = x
            .clone()
            .try_inverse()
            .ok_or_else(|| numerical("X is singular".into()))?;
        let k = &y * xinv;
        Ok(LmiSolution { x, y, kappa, k })
    }
}

fn numerical(reason: String) -> HipsoError {
    HipsoError::Numerical {
        stage: "LMI".into(),
        reason,
    }
}

#[derive(Debug, Clone)]
pub struct LmiController {
    pub problem: LmiProblem,
    pub solution: LmiSolution,
    /// Gains on [x; ξ] in physical units.
    pub gain: Vec<f64>,
    pub leak: f64,
    pub vertices: LmiVertices,
    pub ss: StateSpace,
}

/// The vertex models: nominal, or the corners of Q.
pub fn vertex_models(problem: &Problem, vertices: LmiVertices) -> Vec<StateSpace> {
    match vertices {
        LmiVertices::Nominal => vec![super::nominal_model(problem)],
        LmiVertices::Box => {
            let d = problem.qbox.dim();
            (0..1usize << d)
                .map(|mask| {
                    let q = problem.qbox.corner(mask);
                    problem.plant.linearize(&problem.qbox.point(&q))
                })
                .collect()
        }
    }
}

impl LmiController {
    pub fn design(problem: &Problem, settings: &CompareSettings) -> Result<Self> {
        let models = vertex_models(problem, settings.lmi.vertices);
        Self::design_on(&models, settings)
    }

    /// The design on given vertex models (the first one sets the scaling).
    pub fn design_on(models: &[StateSpace], settings: &CompareSettings) -> Result<Self> {
        let Some(first) = models.first() else {
            return Err(HipsoError::invalid("compare.lmi.vertices", "no vertex"));
        };
        let n = first.n_states;
        let sc = settings.augmented_scaling(n)?;
        let vertices = models
            .iter()
            .map(|m| {
                let (a, b) = augment_integrator(m, settings.leak);
                sc.apply(&a, &b)
            })
            .collect();
        let lp = LmiProblem {
            vertices,
            alpha: settings.lmi.decay_rate,
            c: settings.lmi.disk_center,
            rho: settings.lmi.disk_radius,
        };
        let solution = lp.solve()?;
        let kb: Vec<f64> = solution.k.iter().copied().collect();
        let gain = sc.unscale_gain(&kb);
        let ss = integral_state_feedback(&gain[..n], gain[n], 0.0, settings.leak);
        Ok(LmiController {
            problem: lp,
            solution,
            gain,
            leak: settings.leak,
            vertices: settings.lmi.vertices,
            ss,
        })
    }

    /// Smallest eigenvalue over all LMI blocks at the solution, relative to each block's
    /// norm (≥ −tolerance when the LMIs hold).
    pub fn min_block_eigenvalue(&self) -> f64 {
        let s = &self.solution;
        self.problem
            .blocks(&s.x, &s.y, s.kappa)
            .into_iter()
            .map(|m| {
                let scale = m.norm().max(1.0);
                m.symmetric_eigen().eigenvalues.min() / scale
            })
            .fold(f64::INFINITY, f64::min)
    }
}

impl Design for LmiController {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Lmi
    }
    fn record(&self) -> super::DesignRecord {
        super::DesignRecord::new(
            ControllerKind::Lmi,
            "u = K [x; xi], xi' = -leak xi + e; K = Y X^-1 from: minimise kappa subject to the decay-rate and disk-region LMIs at every vertex model, with ||K|| bounded through kappa",
        )
        .vector("gain_on_x_xi", &self.gain)
        .scalar("leak", self.leak)
        .scalar("kappa_bound", self.solution.kappa)
        .scalar("decay_rate_alpha", self.problem.alpha)
        .scalar("disk_centre", 0.0 - self.problem.c)
        .scalar("disk_radius", self.problem.rho)
        .text(
            "vertices",
            format!("{:?}, {} vertex model(s)", self.vertices, self.problem.vertices.len()),
        )
    }
}

impl Controller for LmiController {
    fn law(&self) -> Law<'_> {
        Law::Continuous(&self.ss)
    }
}

/// A dense matrix as clarabel CSC (its upper triangle only when `upper`).
fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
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
