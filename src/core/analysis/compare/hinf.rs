//! H∞ state feedback (Section 6's "H∞ state-feedback controller"), by an algebraic Riccati
//! equation and γ bisection.
//!
//! - **Plant:** the nominal linear model with the error integrator ξ' = −λ ξ + φ − y_r
//!   ([`super::augment_integrator`]), state x_a = [x; ξ], full state measured.
//! - **Channel (stated):** disturbance w = y_r, the reference, entering through ξ
//!   (B_w = [0; −1]); performance z = [Q^½ x_a; R^½ u] with the Bryson weights
//!   Q = diag(1/x_max², 1/ξ_max²), R = 1/u_max² ([`super::CompareSettings`]). So γ bounds the
//!   L2 gain from the reference to the weighted states, error integral and spool effort.
//! - **Riccati:** for the full-information problem with z ⟂ u, a state feedback with
//!   ‖T_zw‖∞ < γ exists iff Aᵀ X + X A − X (B R⁻¹ Bᵀ − γ⁻² B_w B_wᵀ) X + Q = 0 has a
//!   stabilising solution X ⪰ 0; then u = −R⁻¹ Bᵀ X x_a achieves it. γ_min is found by
//!   bisection on that test ([`crate::core::numerics::riccati::care_general`]), and the controller is built at
//!   γ = [`HinfSettings::gamma_margin`] · γ_min, because the gain grows without bound as
//!   γ → γ_min. Both are reported, with the closed loop's ‖T_zw‖∞ measured by a frequency
//!   sweep that includes ω = 0 and is refined about its peak.
//! - All of it in the coordinates of [`super::Scaling`], gains unscaled at the end.

use super::{
    CompareSettings, Controller, ControllerKind, Design, Law, augment_integrator,
    integral_state_feedback, nominal_model,
};
use crate::core::error::{HipsoError, Result};
use crate::core::model::problem::Problem;
use crate::core::model::state_space::StateSpace;
use crate::core::numerics::riccati::care_general;
use nalgebra::{Complex, DMatrix};

/// The scaled design problem: ẋ = A x + B u + B_w w, z = [Q^½ x; R^½ u].
#[derive(Debug, Clone)]
pub struct HinfProblem {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub bw: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: f64,
}

impl HinfProblem {
    fn g(&self, gamma: f64) -> DMatrix<f64> {
        &self.b * self.b.transpose() / self.r - &self.bw * self.bw.transpose() / (gamma * gamma)
    }

    /// The stabilising X ⪰ 0 at level γ, if one exists.
    pub fn riccati(&self, gamma: f64) -> Option<DMatrix<f64>> {
        let x = care_general(&self.a, &self.g(gamma), &self.q).ok()?;
        let ev = x.clone().symmetric_eigen().eigenvalues;
        let tol = 1e-9 * x.norm().max(1.0);
        (ev.iter().all(|&v| v >= -tol)).then_some(x)
    }

    /// G(γ) = B R⁻¹ Bᵀ − γ⁻² B_w B_wᵀ (for residual checks).
    pub fn quadratic_term(&self, gamma: f64) -> DMatrix<f64> {
        self.g(gamma)
    }

    /// The smallest γ (to relative `tol`) with a stabilising X ⪰ 0.
    pub fn gamma_min(&self, tol: f64) -> Result<f64> {
        let mut hi = 1.0;
        let mut found = false;
        for _ in 0..80 {
            if self.riccati(hi).is_some() {
                found = true;
                break;
            }
            hi *= 2.0;
        }
        if !found {
            return Err(HipsoError::NotStabilisable(
                "H-infinity: no stabilising Riccati solution at any gamma (LQR fails)".into(),
            ));
        }
        let mut lo = hi / 2.0;
        let mut k = 0;
        while self.riccati(lo).is_some() {
            hi = lo;
            lo /= 2.0;
            k += 1;
            if k > 80 {
                return Ok(0.0);
            }
        }
        while hi - lo > tol * hi {
            let mid = 0.5 * (lo + hi);
            if self.riccati(mid).is_some() {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(hi)
    }

    /// Peak over frequency of σ_max(T_zw(jω)) for the state feedback u = K x (scaled), or +∞
    /// where the loop is not stable: at ω = 0 (where a loop with integral action often has
    /// its peak), on a logarithmic grid from 1e-4 to 1e5 rad/s, and refined by golden-section
    /// search between the neighbours of the best grid point.
    pub fn closed_loop_peak(&self, k: &DMatrix<f64>) -> f64 {
        let n = self.a.nrows();
        let acl = &self.a + &self.b * k;
        if acl.complex_eigenvalues().iter().any(|z| z.re >= 0.0) {
            return f64::INFINITY;
        }
        let qh = self.q.clone().symmetric_eigen();
        let qsqrt = &qh.eigenvectors
            * DMatrix::from_diagonal(&qh.eigenvalues.map(|v| v.max(0.0).sqrt()))
            * qh.eigenvectors.transpose();
        let mut cz = DMatrix::zeros(n + 1, n);
        cz.view_mut((0, 0), (n, n)).copy_from(&qsqrt);
        cz.view_mut((n, 0), (1, n)).copy_from(&(k * self.r.sqrt()));
        let czc = cz.map(|v| Complex::new(v, 0.0));
        let bwc = self.bw.map(|v| Complex::new(v, 0.0));
        let sigma = |w: f64| -> Option<f64> {
            let m = DMatrix::from_fn(n, n, |r, c| {
                let diag = if r == c {
                    Complex::new(0.0, w)
                } else {
                    Complex::new(0.0, 0.0)
                };
                diag - Complex::new(acl[(r, c)], 0.0)
            });
            let sol = m.lu().solve(&bwc)?;
            let t = &czc * sol;
            Some(t.svd(false, false).singular_values.max())
        };
        let pts = 3000;
        let mut grid = vec![0.0];
        grid.extend((0..=pts).map(|i| 10f64.powf(-4.0 + 9.0 * i as f64 / pts as f64)));
        let mut values = Vec::with_capacity(grid.len());
        for &w in &grid {
            let Some(s) = sigma(w) else {
                return f64::INFINITY;
            };
            values.push(s);
        }
        let best = (0..values.len())
            .max_by(|&a, &b| values[a].total_cmp(&values[b]))
            .unwrap_or(0);
        let mut peak = values[best];
        // A peak between grid points: golden-section search on [ω_{i−1}, ω_{i+1}].
        let (mut lo, mut hi) = (grid[best.saturating_sub(1)], grid[(best + 1).min(pts + 1)]);
        let r = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            if hi - lo <= 1e-12 * hi {
                break;
            }
            let (x1, x2) = (hi - r * (hi - lo), lo + r * (hi - lo));
            let (Some(s1), Some(s2)) = (sigma(x1), sigma(x2)) else {
                break;
            };
            peak = peak.max(s1).max(s2);
            if s1 >= s2 {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        peak
    }
}

#[derive(Debug, Clone)]
pub struct HinfController {
    pub gamma_min: f64,
    pub gamma: f64,
    /// ‖T_zw‖∞ of the nominal closed loop, measured by a frequency sweep.
    pub achieved: f64,
    /// Gains on [x; ξ] in physical units.
    pub gain: Vec<f64>,
    pub leak: f64,
    /// The scaled design problem and its Riccati solution at γ (for checks).
    pub problem: HinfProblem,
    pub x: DMatrix<f64>,
    pub ss: StateSpace,
}

impl HinfController {
    pub fn design(problem: &Problem, settings: &CompareSettings) -> Result<Self> {
        let model = nominal_model(problem);
        let n = model.n_states;
        let (aa, ba) = augment_integrator(&model, settings.leak);
        let sc = settings.augmented_scaling(n)?;
        let (ab, bb) = sc.apply(&aa, &ba);
        let mut bw = DMatrix::zeros(n + 1, 1);
        bw[(n, 0)] = -1.0 / sc.state[n];
        let mut qphys = DMatrix::zeros(n + 1, n + 1);
        qphys
            .view_mut((0, 0), (n, n))
            .copy_from(&settings.state_weight(n)?);
        qphys[(n, n)] = 1.0 / (settings.integral_max * settings.integral_max);
        let hp = HinfProblem {
            a: ab,
            b: bb,
            bw,
            q: sc.state_weight(&qphys),
            r: (sc.input / settings.input_max).powi(2),
        };
        let gamma_min = hp.gamma_min(settings.hinf.tolerance)?;
        let gamma = settings.hinf.gamma_margin * gamma_min;
        let x = hp.riccati(gamma).ok_or_else(|| HipsoError::Numerical {
            stage: "H-infinity".into(),
            reason: format!("no Riccati solution at gamma = {gamma}"),
        })?;
        let kbar = -(hp.b.transpose() * &x) / hp.r;
        let achieved = hp.closed_loop_peak(&kbar);
        let kb: Vec<f64> = kbar.iter().copied().collect();
        let gain = sc.unscale_gain(&kb);
        let ss = integral_state_feedback(&gain[..n], gain[n], 0.0, settings.leak);
        Ok(HinfController {
            gamma_min,
            gamma,
            achieved,
            gain,
            leak: settings.leak,
            problem: hp,
            x,
            ss,
        })
    }
}

impl Design for HinfController {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Hinf
    }
    fn record(&self) -> super::DesignRecord {
        super::DesignRecord::new(
            ControllerKind::Hinf,
            "u = K [x; xi], xi' = -leak xi + e: the H-infinity state feedback of the channel y_r -> [Q^1/2 x_a; R^1/2 u] (Bryson weights), from the Riccati equation at gamma",
        )
        .vector("gain_on_x_xi", &self.gain)
        .scalar("leak", self.leak)
        .scalar("gamma_min", self.gamma_min)
        .scalar("gamma", self.gamma)
        .scalar("achieved_hinf_norm", self.achieved)
    }
}

impl Controller for HinfController {
    fn law(&self) -> Law<'_> {
        Law::Continuous(&self.ss)
    }
}
