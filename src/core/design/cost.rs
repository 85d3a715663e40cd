//! The cost of eq. 16: the integral of the squared tracking error over [0, t0], computed
//! exactly from the loop's polynomials, with no time stepping.
//!
//! With the internal model, ε obeys autonomous linear dynamics and E(s) = B(s)/A(s), with A
//! and B affine in the gains ([`LoopPolys`]). Then
//! - ∫₀^∞ ε² dt is Åström's table on (B, A): O(N²) flops, and the same table is the Routh test;
//! - ∫₀^t0 ε² dt = ∫₀^∞ − J(w(t0)), where w is the state of the observer canonical
//!   realization of B/A (its initial state *is* B's coefficients, and J(w) is Åström's table on
//!   (w, A)), and w(t0) = e^{M t0} w(0) by a balanced scaling-and-squaring exponential.
//! - The tail is skipped only when a rigorous bound says it is below 1e-15 of the total:
//!   ∫_{t0}^∞ ε² ≤ e^{−2σ t0} ∫₀^∞ (e^{σt} ε)² dt, and the last integral is Åström's table on
//!   the shifted pair (B(s−σ), A(s−σ)), valid when A(s−σ) is Hurwitz.
//!
//! An unstable or marginal loop costs +∞, never NaN.

use crate::core::model::problem::{Problem, stream};
use crate::core::model::tracking::LoopPolys;
use crate::core::numerics::linalg::MAX_DIM;
use crate::core::numerics::poly;
use rayon::prelude::*;

/// Relative size under which the [t0, ∞) tail is dropped (it cannot change the f64 sum).
const TAIL_NEGLIGIBLE: f64 = 1e-15;

/// ISE of E = B/A over [0, t0] (`t0 = ∞` allowed). +∞ when A is not Hurwitz.
pub fn ise_of(b: &[f64], a: &[f64], t0: f64) -> f64 {
    let Some(total) = poly::ise(b, a) else {
        return f64::INFINITY;
    };
    if t0.is_infinite() {
        return total;
    }
    let n = a.len() - 1;
    // Rigorous skip: shift by σ = 20/t0 (e^{−2σ t0} = e^{−40} ≈ 4e-18).
    let sigma = 20.0 / t0;
    let mut ash = [0.0f64; MAX_DIM + 1];
    let mut bsh = [0.0f64; MAX_DIM];
    poly::shift_into(a, sigma, &mut ash[..=n]);
    let bl = b.len();
    poly::shift_into(b, sigma, &mut bsh[..bl]);
    if let Some(shifted) = poly::ise(&bsh[..bl], &ash[..=n])
        && (-2.0 * sigma * t0).exp() * shifted <= TAIL_NEGLIGIBLE * total
    {
        return total;
    }
    match tail(b, a, t0) {
        Some(t) => (total - t).max(0.0),
        None => f64::INFINITY,
    }
}

/// ∫_{t0}^∞ ε² dt through the observer canonical realization of B/A.
///
/// Fast real roots are split off first: with A = (s − λ) Ã and B/A = c/(s − λ) + B̃/Ã, the
/// term c e^{λt} is below e^{−40} of its size by t0 when λ t0 < −40, so the tail is that of
/// B̃/Ã, whose companion matrix has a far smaller norm (fewer squarings in the exponential).
/// The root is found by Newton from the root sum −a1 (to the left of every root, so Newton
/// converges to the leftmost one when it is real) and deflated backwards (from the constant
/// term), which is the stable direction for the largest root.
fn tail(b: &[f64], a: &[f64], t0: f64) -> Option<f64> {
    let n = a.len() - 1;
    let a0 = a[0];
    let mut am = [0.0f64; MAX_DIM + 1];
    let mut bm = [0.0f64; MAX_DIM];
    for k in 0..=n {
        am[k] = a[k] / a0;
    }
    let off = n - b.len();
    for (k, &c) in b.iter().enumerate() {
        bm[off + k] = c / a0;
    }
    let mut deg = n;
    let kappa = 40.0 / t0;
    while deg >= 2 {
        let s0 = -am[1];
        if s0 > -2.0 * kappa {
            break;
        }
        let Some(x) = newton_root(&am[..=deg], s0) else {
            break;
        };
        if x >= -kappa {
            break;
        }
        // Backward deflation (from the constant term): stable for the largest root.
        // a_k = q_k − x q_{k−1}, so q_{k−1} = (q_k − a_k)/x from q_deg = 0.
        let mut q = [0.0f64; MAX_DIM + 1];
        let mut next = 0.0;
        for k in (1..=deg).rev() {
            next = (next - am[k]) / x;
            q[k - 1] = next;
        }
        let qx = poly::eval(&q[..deg], x);
        if qx == 0.0 || !qx.is_finite() {
            break;
        }
        let c = poly::eval(&bm[..deg], x) / qx;
        // B̃ = (B − c Q)/(s − x), by the same backward recurrence.
        let mut nb = [0.0f64; MAX_DIM];
        let mut next = 0.0;
        for k in (1..deg).rev() {
            next = (next - (bm[k] - c * q[k])) / x;
            nb[k - 1] = next;
        }
        am[..deg].copy_from_slice(&q[..deg]);
        deg -= 1;
        bm[..deg].copy_from_slice(&nb[..deg]);
    }
    let m = deg;
    let mut comp = [0.0f64; MAX_DIM * MAX_DIM];
    for i in 0..m {
        comp[i * m] = -am[i + 1];
        if i + 1 < m {
            comp[i * m + i + 1] = 1.0;
        }
    }
    let mut bal = comp;
    let d = crate::core::numerics::linalg::balance_strided(&mut bal, m, m);
    let mut wt = [0.0f64; MAX_DIM];
    if !crate::core::numerics::fixed::expm_apply(
        &comp[..m * m],
        m,
        t0,
        &d[..m],
        &bm[..m],
        &mut wt[..m],
    ) {
        return None;
    }
    poly::ise(&wt[..m], &am[..=m])
}

/// A real root by Newton's method from `x`, or None if it does not converge.
fn newton_root(p: &[f64], mut x: f64) -> Option<f64> {
    for _ in 0..60 {
        let (mut v, mut dv) = (0.0, 0.0);
        for &c in p {
            dv = dv * x + v;
            v = v * x + c;
        }
        if dv == 0.0 || !dv.is_finite() || !v.is_finite() {
            return None;
        }
        let dx = v / dv;
        x -= dx;
        if dx.abs() <= 1e-15 * x.abs() {
            return Some(x);
        }
    }
    None
}

/// The exact ISE at one uncertainty point, as a function of the gains.
#[derive(Debug, Clone)]
pub struct IseCost {
    pub polys: LoopPolys,
    pub t0: f64,
    /// The decay margin σ of [`IseCost::is_stable`] (`design.min_decay`).
    pub decay: f64,
}

impl IseCost {
    pub fn new(polys: LoopPolys, t0: f64) -> Self {
        IseCost {
            polys,
            t0,
            decay: 0.0,
        }
    }

    /// The same cost with a decay margin σ ≥ 0: [`IseCost::is_stable`] then asks for every
    /// pole to have Re < −σ, and [`IseCost::ise`] is +∞ where it does not.
    pub fn with_decay(mut self, decay: f64) -> Self {
        self.decay = decay;
        self
    }

    /// ISE for gains `f` (in the realization the polynomials were built for).
    pub fn ise(&self, f: &[f64]) -> f64 {
        let n = self.polys.degree;
        let mut a = [0.0f64; MAX_DIM + 1];
        let mut b = [0.0f64; MAX_DIM];
        self.polys.char_poly_into(f, &mut a[..=n]);
        if self.decay > 0.0 && !shifted_hurwitz(&a[..=n], self.decay) {
            return f64::INFINITY;
        }
        self.polys.err_numerator_into(f, &mut b[..n]);
        ise_of(&b[..n], &a[..=n], self.t0)
    }

    /// Routh–Hurwitz test of the closed loop for gains `f` (of A(s − σ) with a decay margin).
    pub fn is_stable(&self, f: &[f64]) -> bool {
        let n = self.polys.degree;
        let mut a = [0.0f64; MAX_DIM + 1];
        self.polys.char_poly_into(f, &mut a[..=n]);
        if self.decay > 0.0 {
            shifted_hurwitz(&a[..=n], self.decay)
        } else {
            poly::is_hurwitz(&a[..=n])
        }
    }
}

/// True when every root of `a` has Re < −σ: A(s − σ) is Hurwitz.
fn shifted_hurwitz(a: &[f64], sigma: f64) -> bool {
    let mut sh = [0.0f64; MAX_DIM + 1];
    poly::shift_into(a, sigma, &mut sh[..a.len()]);
    poly::is_hurwitz(&sh[..a.len()])
}

/// Uncertainty points with their precomputed costs.
pub struct CaseSet {
    pub qs: Vec<Vec<f64>>,
    pub costs: Vec<IseCost>,
}

impl CaseSet {
    pub fn len(&self) -> usize {
        self.qs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.qs.is_empty()
    }
    /// True when the loop is Hurwitz at every point.
    pub fn all_stable(&self, f: &[f64]) -> bool {
        self.costs.iter().all(|c| c.is_stable(f))
    }
    /// Mean ISE over the points (+∞ if any is unstable).
    pub fn mean_ise(&self, f: &[f64]) -> f64 {
        let mut s = 0.0;
        for c in &self.costs {
            let v = c.ise(f);
            if !v.is_finite() {
                return f64::INFINITY;
            }
            s += v;
        }
        s / self.costs.len() as f64
    }
    pub fn extend(&mut self, other: CaseSet) {
        self.qs.extend(other.qs);
        self.costs.extend(other.costs);
    }
}

impl Problem {
    pub fn cost_at(&self, q: &[f64]) -> IseCost {
        IseCost::new(self.polys_at(q), self.t0()).with_decay(self.config.design.min_decay)
    }

    pub fn cases(&self, qs: Vec<Vec<f64>>) -> CaseSet {
        let costs = qs.par_iter().map(|q| self.cost_at(q)).collect();
        CaseSet { qs, costs }
    }

    /// Grid plus the configured random samples: every robustness check runs on this set.
    pub fn check_set(&self) -> CaseSet {
        let mut qs = self.grid();
        qs.extend(self.random_points(
            self.config.design.samples,
            self.config.seed,
            stream::Q_SAMPLES,
        ));
        self.cases(qs)
    }
}
