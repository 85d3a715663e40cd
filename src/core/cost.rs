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

use crate::core::linalg::{MAX_DIM, SmallMat, expm_balanced};
use crate::core::poly;
use crate::core::tracking::LoopPolys;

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
fn tail(b: &[f64], a: &[f64], t0: f64) -> Option<f64> {
    let n = a.len() - 1;
    let a0 = a[0];
    let mut m = SmallMat::zeros(n);
    for i in 0..n {
        m.set(i, 0, -a[i + 1] / a0);
        if i + 1 < n {
            m.set(i, i + 1, 1.0);
        }
    }
    let mut w0 = [0.0f64; MAX_DIM];
    let off = n - b.len();
    for (k, &c) in b.iter().enumerate() {
        w0[off + k] = c / a0;
    }
    let e = expm_balanced(&m, t0)?;
    let mut wt = [0.0f64; MAX_DIM];
    e.mul_vec(&w0[..n], &mut wt[..n]);
    let monic: Vec<f64> = a.iter().map(|c| c / a0).collect();
    poly::ise(&wt[..n], &monic)
}

/// The exact ISE at one uncertainty point, as a function of the gains.
#[derive(Debug, Clone)]
pub struct IseCost {
    pub polys: LoopPolys,
    pub t0: f64,
}

impl IseCost {
    pub fn new(polys: LoopPolys, t0: f64) -> Self {
        IseCost { polys, t0 }
    }

    /// ISE for gains `f` (in the realization the polynomials were built for).
    pub fn ise(&self, f: &[f64]) -> f64 {
        let n = self.polys.degree;
        let mut a = [0.0f64; MAX_DIM + 1];
        let mut b = [0.0f64; MAX_DIM];
        self.polys.char_poly_into(f, &mut a[..=n]);
        self.polys.err_numerator_into(f, &mut b[..n]);
        ise_of(&b[..n], &a[..=n], self.t0)
    }

    /// Routh–Hurwitz test of the closed loop for gains `f`.
    pub fn is_stable(&self, f: &[f64]) -> bool {
        let n = self.polys.degree;
        let mut a = [0.0f64; MAX_DIM + 1];
        self.polys.char_poly_into(f, &mut a[..=n]);
        poly::is_hurwitz(&a[..=n])
    }
}
