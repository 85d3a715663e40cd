//! The search space when Algorithm 1 has no T to run on: a box of gains about a robustly
//! stabilising seed, searched by the same PSO (`design.transform = "seeded"`, or `"auto"` for
//! a plant with no T of its own for the reference's order).
//!
//! **The seed** is an LQR design at the nominal q on the plant augmented with the controller's
//! internal model: z = [x; x_c], x_c' = A_D x_c + e_r ε (the augmented realization of
//! docs/conventions.md), u = f_x·x + f_e·x_c = K z, so the LQR gain is the augmented gain
//! vector [f_e, f_x]. The pair is first balanced (Parlett–Reinsch, powers of two: x = D z̄) and
//! the input scaled so that ‖B̄‖ = ‖Ā‖, which puts states of scale 1 and 1e6 (the hydraulic
//! pressure) on one footing; then Q = I and R = ρ, for ρ = 1, 10⁻², 10², … 10^±6. Each
//! candidate that is Hurwitz at every point of the check set (grid plus samples) is scored by
//! its mean exact ISE over the grid, and the best is the seed. Before that, a reference mode
//! that is a zero of the plant (n_y(λ) = 0 at a root λ of D) is reported as such: no
//! controller tracks it, since the internal model's mode is then uncontrollable.
//!
//! **The box** is f_i ± α·max(|f_i|, φ_i) per gain, φ_i one tenth of the largest balanced gain
//! taken back to gain i's units (so a zero gain of the seed still gets room). α starts at 1
//! (each gain between 0 and twice the seed's) and is halved while fewer than a quarter of
//! `design.box_samples` (at most 500) uniform points of the box are robustly stable on the
//! check set (at most 8 times), or doubled while more than nine tenths are (at most 4 times):
//! a box in which the PSO mostly meets infeasible points wastes its particles, and one that is
//! stable throughout is needlessly small. The centre, the seed, is robustly stable throughout.
//! An explicit `design.bounds` of n + r intervals replaces the box.

use crate::core::config::{BoundsSpec, Realization};
use crate::core::design::cost::CaseSet;
use crate::core::error::{HipsoError, Result};
use crate::core::model::plant::LinearModel;
use crate::core::model::problem::{Problem, rng, stream};
use crate::core::model::tracking::convert_gains;
use crate::core::numerics::linalg::balance_strided;
use crate::core::numerics::poly;
use crate::core::numerics::riccati::lqr;
use nalgebra::DMatrix;
use rand::RngExt;
use rayon::prelude::*;
use serde::Serialize;

/// The R weights tried for the seed, in order.
const WEIGHTS: [f64; 13] = [
    1.0, 1e-2, 1e2, 1e-4, 1e4, 1e-6, 1e6, 1e-1, 10.0, 1e-3, 1e3, 1e-5, 1e5,
];

/// The seeded box of gains.
#[derive(Debug, Clone, Serialize)]
pub struct GainBox {
    /// The LQR seed, in the configured realization.
    pub seed: Vec<f64>,
    /// The R weight of the seed (Q = I in balanced coordinates).
    pub weight: f64,
    /// The seed's mean ISE over the grid.
    pub seed_mean_ise: f64,
    /// The box searched: one interval per gain.
    pub bounds: Vec<[f64; 2]>,
    /// Its relative half-width α (NaN for an explicit box).
    pub alpha: f64,
    /// The sampled robustly stable fraction of the box.
    pub stable_fraction: f64,
}

/// True when the design runs Algorithm 1 (a T is configured, or the plant has its own T for
/// this reference order under `"auto"`), false when it searches a seeded box of gains.
pub fn uses_algorithm1(problem: &Problem) -> bool {
    problem.uses_algorithm1()
}

/// Error unless no root of the reference's D(s) is a zero of the plant at nominal q:
/// |c (λI − A)⁻¹ b| ≤ 1e-8 ‖c‖ ‖(λI − A)⁻¹ b‖ in balanced coordinates.
fn check_reference_modes(problem: &Problem, model: &LinearModel) -> Result<()> {
    use nalgebra::{Complex, DVector};
    let n = model.n;
    let mut bal = model.a.clone();
    let d = balance_strided(&mut bal, n, n);
    let roots = poly::roots(&problem.reference.denominator());
    for (re, im) in roots {
        let lam = Complex::new(re, im);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let diag = if i == j { lam } else { Complex::new(0.0, 0.0) };
            diag - Complex::new(bal[i * n + j], 0.0)
        });
        let Some(inv) = m.try_inverse() else {
            continue; // λ is a pole of the plant
        };
        let bv = DVector::from_iterator(n, (0..n).map(|i| Complex::new(model.b[i] / d[i], 0.0)));
        let x = &inv * &bv;
        let cbar: Vec<f64> = (0..n).map(|i| model.c[i] * d[i]).collect();
        let g: Complex<f64> = cbar.iter().zip(x.iter()).map(|(ci, xi)| xi * *ci).sum();
        let cn = cbar.iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = cn * x.norm();
        if scale > 0.0 && g.norm() <= 1e-8 * scale {
            return Err(HipsoError::NotStabilisable(format!(
                "the reference mode s = {re}{im:+}j is a zero of the plant (from u to y at nominal q): the internal model's mode is then uncontrollable, so no controller of this structure tracks this reference"
            )));
        }
    }
    Ok(())
}

/// One LQR design: its R weight, its gains (augmented realization) and the floor φ of the box
/// in the same order.
type LqrCandidate = (f64, Vec<f64>, Vec<f64>);

/// LQR designs at the nominal q, one for each weight of [`WEIGHTS`] that has one.
fn lqr_candidates(problem: &Problem) -> Result<Vec<LqrCandidate>> {
    let model = problem.plant.linearize(&problem.qbox.nominal);
    let n = model.n;
    let r = problem.reference.order();
    let m = n + r;
    check_reference_modes(problem, &model)?;
    let ad = problem.reference.matrix();
    // z = [x; x_c]: x' = A x + b u, x_c' = A_D x_c + e_r c x.
    let mut aa = vec![0.0; m * m];
    for i in 0..n {
        for j in 0..n {
            aa[i * m + j] = model.a[i * n + j];
        }
    }
    for i in 0..r {
        for j in 0..r {
            aa[(n + i) * m + n + j] = ad.get(i, j);
        }
    }
    for j in 0..n {
        aa[(n + r - 1) * m + j] = model.c[j];
    }
    let mut bal = aa.clone();
    let d = balance_strided(&mut bal, m, m);
    let abar = DMatrix::from_row_slice(m, m, &bal);
    let bbar: Vec<f64> = (0..m)
        .map(|i| if i < n { model.b[i] / d[i] } else { 0.0 })
        .collect();
    let bnorm = bbar.iter().map(|x| x * x).sum::<f64>().sqrt();
    let anorm = abar.norm().max(1.0);
    if !(bnorm > 0.0 && bnorm.is_finite()) {
        return Err(HipsoError::NotStabilisable(
            "the plant's input column B is zero at nominal q".into(),
        ));
    }
    let su = anorm / bnorm;
    let bmat = DMatrix::from_iterator(m, 1, bbar.iter().map(|x| x * su));
    let q = DMatrix::identity(m, m);
    let mut out = Vec::new();
    for &w in &WEIGHTS {
        let rw = DMatrix::from_element(1, 1, w);
        let Ok((_, k)) = lqr(&abar, &bmat, &q, &rw) else {
            continue;
        };
        // u = su K̄ z̄, z = D z̄: gain on z_i is su K̄_i / d_i.
        let kz: Vec<f64> = (0..m).map(|i| su * k[(0, i)] / d[i]).collect();
        let kmax = (0..m).map(|i| k[(0, i)].abs()).fold(0.0, f64::max);
        let floor_z: Vec<f64> = (0..m).map(|i| 0.1 * su * kmax / d[i]).collect();
        // Augmented gains: [f_e (the x_c part), f_x].
        let mut f = kz[n..].to_vec();
        f.extend_from_slice(&kz[..n]);
        let mut floor = floor_z[n..].to_vec();
        floor.extend_from_slice(&floor_z[..n]);
        if f.iter().all(|x| x.is_finite()) {
            out.push((w, f, floor));
        }
    }
    if out.is_empty() {
        return Err(HipsoError::NotStabilisable(
            "no LQR design exists at nominal q (the plant with the internal model is not stabilisable)".into(),
        ));
    }
    Ok(out)
}

/// The floor of the box in the configured realization's gain coordinates: the printed
/// realization mixes the first r gains, so each gets the largest floor among them.
fn realization_floor(problem: &Problem, floor_aug: &[f64]) -> Vec<f64> {
    let r = problem.reference.order();
    let mut out = floor_aug.to_vec();
    if problem.realization() == Realization::Printed {
        let m = floor_aug[..r].iter().copied().fold(0.0, f64::max);
        out[..r].iter_mut().for_each(|x| *x = m);
    }
    out
}

/// Fraction of `samples` uniform points of `bounds` robustly stable on `checks`.
fn box_fraction(problem: &Problem, checks: &CaseSet, bounds: &[[f64; 2]], samples: usize) -> f64 {
    let mut r = rng(problem.config.seed, stream::BOX_SAMPLES, 1);
    let pts: Vec<Vec<f64>> = (0..samples)
        .map(|_| {
            bounds
                .iter()
                .map(|b| b[0] + (b[1] - b[0]) * r.random::<f64>())
                .collect()
        })
        .collect();
    let ok = pts.par_iter().filter(|f| checks.all_stable(f)).count();
    ok as f64 / samples.max(1) as f64
}

fn make_box(seed: &[f64], floor: &[f64], alpha: f64) -> Vec<[f64; 2]> {
    seed.iter()
        .zip(floor)
        .map(|(&f, &fl)| {
            let w = alpha * f.abs().max(fl);
            [f - w, f + w]
        })
        .collect()
}

/// The seed and the box (see the module doc). `grid` is the part of `checks` the cost is
/// averaged over.
pub fn seeded_box(problem: &Problem, checks: &CaseSet, grid: &CaseSet) -> Result<GainBox> {
    let candidates = lqr_candidates(problem)?;
    let mut best: Option<(f64, f64, Vec<f64>, Vec<f64>)> = None;
    for (w, f_aug, floor_aug) in candidates {
        let f = match convert_gains(
            &f_aug,
            Realization::Augmented,
            problem.realization(),
            &problem.reference,
        ) {
            Ok(f) => f,
            Err(_) => {
                return Err(HipsoError::invalid(
                    "controller.realization",
                    "the printed realization cannot hold this reference's controller (d_r = 0): set controller.realization = \"augmented\"",
                ));
            }
        };
        if !checks.all_stable(&f) {
            continue;
        }
        let cost = grid.mean_ise(&f);
        if !cost.is_finite() {
            continue;
        }
        if best.as_ref().is_none_or(|b| cost < b.1) {
            best = Some((w, cost, f, realization_floor(problem, &floor_aug)));
        }
    }
    let Some((weight, seed_mean_ise, seed, floor)) = best else {
        return Err(HipsoError::NotStabilisable(format!(
            "no LQR seed (R = 1e-6 … 1e6 at nominal q) is robustly stable on the {} check points of Q",
            checks.len()
        )));
    };
    let samples = problem.config.design.box_samples.clamp(1, 500);
    if let BoundsSpec::Explicit(b) = &problem.config.design.bounds {
        if b.len() != seed.len() {
            return Err(HipsoError::invalid(
                "design.bounds",
                format!(
                    "the seeded search takes one interval per gain (n + r = {}), got {}",
                    seed.len(),
                    b.len()
                ),
            ));
        }
        let bounds: Vec<[f64; 2]> = b.iter().map(|iv| [iv[0], iv[1]]).collect();
        let stable_fraction = box_fraction(problem, checks, &bounds, samples);
        return Ok(GainBox {
            seed,
            weight,
            seed_mean_ise,
            bounds,
            alpha: f64::NAN,
            stable_fraction,
        });
    }
    let mut alpha = 1.0;
    let mut bounds = make_box(&seed, &floor, alpha);
    let mut fraction = box_fraction(problem, checks, &bounds, samples);
    let mut shrinks = 0;
    while fraction < 0.25 && shrinks < 8 {
        alpha *= 0.5;
        bounds = make_box(&seed, &floor, alpha);
        fraction = box_fraction(problem, checks, &bounds, samples);
        shrinks += 1;
    }
    let mut widens = 0;
    while shrinks == 0 && fraction > 0.9 && widens < 4 {
        let wider = make_box(&seed, &floor, 2.0 * alpha);
        let f2 = box_fraction(problem, checks, &wider, samples);
        if f2 < 0.25 {
            break;
        }
        alpha *= 2.0;
        bounds = wider;
        fraction = f2;
        widens += 1;
    }
    Ok(GainBox {
        seed,
        weight,
        seed_mean_ise,
        bounds,
        alpha,
        stable_fraction: fraction,
    })
}
