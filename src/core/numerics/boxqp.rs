//! A strictly convex quadratic program with bounds on each variable,
//!
//!   minimise ½ xᵀ H x + qᵀ x   subject to   lo ≤ x ≤ hi,
//!
//! solved exactly by a primal active-set method (Nocedal and Wright, *Numerical Optimization*,
//! Algorithm 16.3, with bounds as the only constraints). Hand-written because the MPC's QP is
//! small (one variable per horizon step), dense and solved thousands of times with a Hessian
//! that never changes: an interior-point solver (clarabel, which the tests compare against)
//! spends most of its time on set-up and on iterates that approach the solution, while the
//! active set of consecutive samples is nearly the same, so a warm-started active-set method
//! usually finishes after one linear solve.
//!
//! - **Exact.** The answer solves the equality-constrained problem on its active set, and its
//!   multipliers are checked for sign, so it satisfies the KKT conditions to rounding: the
//!   gradient vanishes on the free variables, and at a lower (upper) bound it is ≥ 0 (≤ 0).
//! - **Warm start.** A guess of which variables sit at which bound (the previous sample's set,
//!   shifted by one step) gives a feasible starting point: the minimiser on that face, clipped
//!   to the box.
//! - **Finite.** Each step either adds a bound or reaches a face's minimiser, where one
//!   bound with a multiplier of the wrong sign is released; the cost falls strictly between
//!   visits to a face, so no face repeats. The iteration cap only guards against rounding
//!   cycles and returns an error instead of a wrong answer.

use crate::core::error::{HipsoError, Result};

/// Where a variable sits at the solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    Free,
    Lower,
    Upper,
}

/// The problem's fixed part: the Hessian and the bounds, checked once.
#[derive(Debug, Clone)]
pub struct BoxQp {
    n: usize,
    /// Row-major, symmetric positive definite.
    h: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Cholesky factor of the whole H (the case with no active bound, the most frequent).
    chol: Vec<f64>,
}

/// A solution and what certifies it.
#[derive(Debug, Clone)]
pub struct BoxQpSolution {
    pub x: Vec<f64>,
    /// The active set at x.
    pub active: Vec<Bound>,
    /// Hx + q: zero on the free variables, the bound's multiplier (with its sign) elsewhere.
    pub gradient: Vec<f64>,
    /// Linear solves done.
    pub iterations: usize,
}

fn err(reason: impl Into<String>) -> HipsoError {
    HipsoError::Numerical {
        stage: "box QP".into(),
        reason: reason.into(),
    }
}

/// In-place Cholesky factor (lower, row-major) of the `n`×`n` matrix `a`; false unless
/// positive definite.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
        for k in j + 1..n {
            a[j * n + k] = 0.0;
        }
    }
    true
}

/// Solve L Lᵀ x = b in place with the factor from [`cholesky`].
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

impl BoxQp {
    /// `h` row-major `n`×`n`, symmetric positive definite; `lo ≤ hi`, finite.
    pub fn new(h: &[f64], lo: &[f64], hi: &[f64]) -> Result<Self> {
        let n = lo.len();
        if h.len() != n * n || hi.len() != n || n == 0 {
            return Err(err(format!(
                "shapes: H has {} entries, bounds {} and {}",
                h.len(),
                lo.len(),
                hi.len()
            )));
        }
        if lo
            .iter()
            .zip(hi)
            .any(|(l, u)| !l.is_finite() || !u.is_finite() || l > u)
        {
            return Err(err("the bounds must be finite with lo ≤ hi"));
        }
        let scale = h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..n {
            for j in 0..i {
                if (h[i * n + j] - h[j * n + i]).abs() > 1e-12 * scale {
                    return Err(err("the Hessian is not symmetric"));
                }
            }
        }
        let mut chol = h.to_vec();
        if !cholesky(&mut chol, n) {
            return Err(err("the Hessian is not positive definite"));
        }
        Ok(BoxQp {
            n,
            h: h.to_vec(),
            lo: lo.to_vec(),
            hi: hi.to_vec(),
            chol,
        })
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// H, row-major.
    pub fn hessian(&self) -> &[f64] {
        &self.h
    }

    pub fn lower(&self) -> &[f64] {
        &self.lo
    }

    pub fn upper(&self) -> &[f64] {
        &self.hi
    }

    fn gradient(&self, x: &[f64], q: &[f64]) -> Vec<f64> {
        let n = self.n;
        (0..n)
            .map(|i| q[i] + (0..n).map(|j| self.h[i * n + j] * x[j]).sum::<f64>())
            .collect()
    }

    /// The minimiser over the face where the variables of `active` are held at their bounds
    /// (the free ones solve H_FF x_F = −q_F − H_FA x_A); `x` gives the held values.
    fn face_minimiser(&self, q: &[f64], active: &[Bound], x: &[f64]) -> Result<Vec<f64>> {
        let n = self.n;
        let free: Vec<usize> = (0..n).filter(|&i| active[i] == Bound::Free).collect();
        let mut out = x.to_vec();
        if free.is_empty() {
            return Ok(out);
        }
        let mut rhs: Vec<f64> = free
            .iter()
            .map(|&i| {
                let held: f64 = (0..n)
                    .filter(|&j| active[j] != Bound::Free)
                    .map(|j| self.h[i * n + j] * x[j])
                    .sum();
                -q[i] - held
            })
            .collect();
        if free.len() == n {
            cholesky_solve(&self.chol, n, &mut rhs);
        } else {
            let m = free.len();
            let mut sub: Vec<f64> = free
                .iter()
                .flat_map(|&i| free.iter().map(move |&j| (i, j)))
                .map(|(i, j)| self.h[i * n + j])
                .collect();
            if !cholesky(&mut sub, m) {
                return Err(err("a principal block of the Hessian lost definiteness"));
            }
            cholesky_solve(&sub, m, &mut rhs);
        }
        for (k, &i) in free.iter().enumerate() {
            out[i] = rhs[k];
        }
        Ok(out)
    }

    /// Solve for linear term `q`, starting from the guess `warm` (any length: missing entries
    /// count as free).
    pub fn solve(&self, q: &[f64], warm: &[Bound]) -> Result<BoxQpSolution> {
        let n = self.n;
        if q.len() != n {
            return Err(err(format!("q has {} entries, the QP {n}", q.len())));
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(err("the linear term is not finite"));
        }
        let mut active: Vec<Bound> = (0..n)
            .map(|i| warm.get(i).copied().unwrap_or(Bound::Free))
            .collect();
        // A feasible start: the warm face's minimiser, clipped into the box; the clipped
        // variables join the active set.
        let mut x: Vec<f64> = (0..n)
            .map(|i| match active[i] {
                Bound::Lower => self.lo[i],
                Bound::Upper => self.hi[i],
                Bound::Free => 0.0,
            })
            .collect();
        x = self.face_minimiser(q, &active, &x)?;
        let mut iterations = 1;
        let mut clipped = false;
        for i in 0..n {
            if active[i] != Bound::Free {
                continue;
            }
            if x[i] <= self.lo[i] {
                x[i] = self.lo[i];
                active[i] = Bound::Lower;
                clipped = true;
            } else if x[i] >= self.hi[i] {
                x[i] = self.hi[i];
                active[i] = Bound::Upper;
                clipped = true;
            }
        }
        let cap = 8 * n + 20;
        // `at_minimiser`: x minimises the current face, so the multipliers decide; true at
        // once when nothing had to be clipped.
        let mut at_minimiser = !clipped;
        loop {
            if iterations > cap {
                return Err(err(format!("no solution after {cap} linear solves")));
            }
            if !at_minimiser {
                let target = self.face_minimiser(q, &active, &x)?;
                iterations += 1;
                // The longest step towards the face's minimiser that stays in the box.
                let mut alpha = 1.0f64;
                let mut blocking = None;
                for i in 0..n {
                    if active[i] != Bound::Free {
                        continue;
                    }
                    let d = target[i] - x[i];
                    if d < 0.0 && target[i] < self.lo[i] {
                        let a = (self.lo[i] - x[i]) / d;
                        if a < alpha {
                            alpha = a;
                            blocking = Some((i, Bound::Lower));
                        }
                    } else if d > 0.0 && target[i] > self.hi[i] {
                        let a = (self.hi[i] - x[i]) / d;
                        if a < alpha {
                            alpha = a;
                            blocking = Some((i, Bound::Upper));
                        }
                    }
                }
                match blocking {
                    // A full step: x is the face's minimiser, checked below.
                    None => x = target,
                    Some((b, side)) => {
                        let alpha = alpha.max(0.0);
                        for i in 0..n {
                            if active[i] == Bound::Free {
                                x[i] += alpha * (target[i] - x[i]);
                            }
                        }
                        active[b] = side;
                        x[b] = match side {
                            Bound::Lower => self.lo[b],
                            _ => self.hi[b],
                        };
                        continue;
                    }
                }
            }
            // At the face's minimiser: a held variable whose multiplier has the wrong sign
            // (the cost falls by leaving its bound) is released; the most negative goes first.
            let g = self.gradient(&x, q);
            let tol = 1e-13 * (1.0 + g.iter().fold(0.0f64, |m, v| m.max(v.abs())));
            let mut worst = None;
            let mut worst_val = -tol;
            for i in 0..n {
                let lambda = match active[i] {
                    Bound::Free => continue,
                    Bound::Lower => g[i],
                    Bound::Upper => -g[i],
                };
                if lambda < worst_val {
                    worst_val = lambda;
                    worst = Some(i);
                }
            }
            match worst {
                None => {
                    return Ok(BoxQpSolution {
                        x,
                        active,
                        gradient: g,
                        iterations,
                    });
                }
                Some(i) => {
                    active[i] = Bound::Free;
                    at_minimiser = false;
                }
            }
        }
    }

    /// The largest violation of the KKT conditions at `sol` for linear term `q`, relative to
    /// the gradient's scale: feasibility, stationarity on the free variables, and the sign of
    /// each bound's multiplier.
    pub fn kkt_residual(&self, q: &[f64], sol: &BoxQpSolution) -> f64 {
        let g = self.gradient(&sol.x, q);
        let scale = 1.0 + q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut worst = 0.0f64;
        for i in 0..self.n {
            let x = sol.x[i];
            worst = worst
                .max((self.lo[i] - x).max(0.0))
                .max((x - self.hi[i]).max(0.0));
            let at_lo = x <= self.lo[i];
            let at_hi = x >= self.hi[i];
            let r = if at_lo && at_hi {
                0.0
            } else if at_lo {
                (-g[i]).max(0.0)
            } else if at_hi {
                g[i].max(0.0)
            } else {
                g[i].abs()
            };
            worst = worst.max(r / scale);
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn qp(n: usize) -> BoxQp {
        // A tridiagonal, well-conditioned Hessian.
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            h[i * n + i] = 4.0;
            if i + 1 < n {
                h[i * n + i + 1] = -1.0;
                h[(i + 1) * n + i] = -1.0;
            }
        }
        BoxQp::new(&h, &vec![-1.0; n], &vec![1.0; n]).expect("valid")
    }

    #[test]
    fn interior_solution_is_the_unconstrained_one() {
        let p = qp(3);
        let s = p.solve(&[0.1, -0.2, 0.05], &[]).expect("solves");
        assert!(s.active.iter().all(|b| *b == Bound::Free));
        assert!(p.kkt_residual(&[0.1, -0.2, 0.05], &s) < 1e-15);
    }

    #[test]
    fn active_bounds_satisfy_kkt_from_any_warm_start() {
        let p = qp(6);
        let q = [9.0, -8.0, 0.5, 7.0, -0.1, -9.0];
        let guesses = [
            vec![],
            vec![Bound::Upper; 6],
            vec![Bound::Lower; 6],
            vec![
                Bound::Lower,
                Bound::Upper,
                Bound::Free,
                Bound::Lower,
                Bound::Upper,
                Bound::Free,
            ],
        ];
        let reference = p.solve(&q, &[]).expect("solves");
        for w in &guesses {
            let s = p.solve(&q, w).expect("solves");
            assert!(p.kkt_residual(&q, &s) < 1e-14, "{:?}", s);
            for (a, b) in s.x.iter().zip(&reference.x) {
                assert!((a - b).abs() < 1e-14);
            }
        }
        assert_eq!(reference.active[0], Bound::Lower);
        assert_eq!(reference.active[5], Bound::Upper);
    }

    #[test]
    fn bad_problems_are_refused() {
        assert!(BoxQp::new(&[1.0, 2.0, 2.0, 1.0], &[-1.0; 2], &[1.0; 2]).is_err());
        assert!(BoxQp::new(&[1.0, 0.5, 0.0, 1.0], &[-1.0; 2], &[1.0; 2]).is_err());
        assert!(BoxQp::new(&[1.0], &[1.0], &[0.0]).is_err());
        let p = qp(2);
        assert!(p.solve(&[f64::NAN, 0.0], &[]).is_err());
    }
}
