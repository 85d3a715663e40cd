//! Exponential time differencing for z' = F(z) whose stiffness is linear.
//!
//! The nonlinear closed loop of the hydraulic pendulum has a pressure pole near −1.2e4 rad/s in
//! dynamics that are (nearly) linear, while the motion that matters is a thousand times slower.
//! An explicit method must resolve the fast pole (RK4 needs h ≈ 0.5/ρ ≈ 4e-5 s); an
//! exponential integrator treats the linear part exactly and steps at the scale of the slow
//! motion. Write z = z* + w about an equilibrium z*, with J the Jacobian of F there:
//!
//! ```text
//! w' = J w + N(w),    N(w) = F(z* + w) − J w
//! ```
//!
//! [`Etdrk4`] is the fourth-order scheme of Cox and Matthews (2002, "Exponential time
//! differencing for stiff systems", J. Comput. Phys. 176), with the coefficient matrices
//! φ_k(hJ) and φ_k(hJ/2) computed once ([`phi_functions`]) and applied as matrix–vector
//! products; see Hochbruck and Ostermann (2010, "Exponential integrators", Acta Numerica 19)
//! for the theory. With N = 0 the scheme is exact; its error is that of the quadrature of N
//! along the step, so the step is set by how fast N varies, not by the stiff poles.
//!
//! The scheme needs N smooth. A caller whose right-hand side is not (an input saturation that
//! clamps) is told so by [`Etdrk4::step`] and integrates that stretch by other means.
//!
//! The φ-functions, φ_0(z) = e^z and φ_{k+1}(z) = (φ_k(z) − 1/k!)/z, are evaluated by
//! balancing (an exact power-of-two similarity), a Taylor series of φ_3 on A/2^s with
//! ‖A/2^s‖ ≤ 1/2 and φ_k = I/k! + A φ_{k+1} below it, then s doublings
//! φ_k(2A) = 2^{−k} [φ_0(A) φ_k(A) + Σ_{j=1..k} φ_j(A)/(k−j)!] (Skaflestad and Wright 2009).

use crate::core::numerics::linalg::{MAX_DIM, SmallMat, balance};

/// Why an exponential integrator could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EtdError {
    #[error("state dimension {0} is outside 1..={MAX_DIM}")]
    Dimension(usize),
    #[error("step {0} is not positive and finite")]
    Step(f64),
    #[error("the Jacobian or the equilibrium is not finite")]
    NonFinite,
}

/// Terms of the Taylor series of φ_3 (the remainder is below 1e-20 for ‖A‖ ≤ 1/2).
const TAYLOR_TERMS: usize = 14;

/// [φ_0, φ_1, φ_2, φ_3] of a matrix.
pub type Phis = [SmallMat; 4];

fn lin_comb(terms: &[(f64, &SmallMat)]) -> SmallMat {
    let n = terms[0].1.n;
    let mut r = SmallMat::zeros(n);
    for &(c, m) in terms {
        for i in 0..n {
            for j in 0..n {
                r.add_to(i, j, c * m.get(i, j));
            }
        }
    }
    r
}

fn add_identity(m: &mut SmallMat, c: f64) {
    for i in 0..m.n {
        m.add_to(i, i, c);
    }
}

/// One doubling: φ_k(A) ↦ φ_k(2A).
fn double(p: &Phis) -> Phis {
    let [p0, p1, p2, p3] = p;
    [
        p0.mul(p0),
        lin_comb(&[(0.5, &p0.mul(p1)), (0.5, p1)]),
        lin_comb(&[(0.25, &p0.mul(p2)), (0.25, p1), (0.25, p2)]),
        lin_comb(&[(0.125, &p0.mul(p3)), (0.0625, p1), (0.125, p2), (0.125, p3)]),
    ]
}

/// φ_0..φ_3 of t·A/2 and of t·A (in that order).
pub fn phi_functions(a: &SmallMat, t: f64) -> Result<[Phis; 2], EtdError> {
    let n = a.n;
    if n == 0 || n > MAX_DIM {
        return Err(EtdError::Dimension(n));
    }
    if !(t > 0.0 && t.is_finite()) {
        return Err(EtdError::Step(t));
    }
    if !a.is_finite() {
        return Err(EtdError::NonFinite);
    }
    let mut b = *a;
    let d = balance(&mut b);
    b.scale(t);
    let norm = (0..n)
        .map(|i| (0..n).map(|j| b.get(i, j).abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // At least one doubling, so that the half step comes for free.
    let mut s = 1u32;
    while norm / 2f64.powi(s as i32) > 0.5 {
        s += 1;
        if s > 1100 {
            return Err(EtdError::NonFinite);
        }
    }
    b.scale(2f64.powi(-(s as i32)));
    // φ_3(B) = Σ_i B^i/(i+3)!, by Horner.
    let inv_fact = |k: usize| -> f64 { 1.0 / (1..=k).map(|i| i as f64).product::<f64>() };
    let mut p3 = SmallMat::identity(n);
    p3.scale(inv_fact(TAYLOR_TERMS + 3));
    for i in (0..TAYLOR_TERMS).rev() {
        p3 = b.mul(&p3);
        add_identity(&mut p3, inv_fact(i + 3));
    }
    let mut p2 = b.mul(&p3);
    add_identity(&mut p2, 0.5);
    let mut p1 = b.mul(&p2);
    add_identity(&mut p1, 1.0);
    let mut p0 = b.mul(&p1);
    add_identity(&mut p0, 1.0);
    let mut p = [p0, p1, p2, p3];
    for _ in 0..s - 1 {
        p = double(&p);
    }
    let half = p;
    let full = double(&p);
    let unbalance = |mut ps: Phis| -> Result<Phis, EtdError> {
        for m in ps.iter_mut() {
            for i in 0..n {
                for j in 0..n {
                    m.set(i, j, m.get(i, j) * d[i] / d[j]);
                }
            }
            if !m.is_finite() {
                return Err(EtdError::NonFinite);
            }
        }
        Ok(ps)
    };
    Ok([unbalance(half)?, unbalance(full)?])
}

/// The Jacobian of `f` at `z0` by central differences, step 1e-6·max(|z0_j|, 1) in
/// component j. Only the split of F into J z and N(z) depends on it, not the accuracy of
/// [`Etdrk4`] (N absorbs any difference), so that a moderate error is harmless.
pub fn jacobian(mut f: impl FnMut(&[f64], &mut [f64]), z0: &[f64]) -> Result<SmallMat, EtdError> {
    let n = z0.len();
    if n == 0 || n > MAX_DIM {
        return Err(EtdError::Dimension(n));
    }
    let mut j = SmallMat::zeros(n);
    let mut z = z0.to_vec();
    let (mut fp, mut fm) = (vec![0.0; n], vec![0.0; n]);
    for c in 0..n {
        let d = 1e-6 * z0[c].abs().max(1.0);
        z[c] = z0[c] + d;
        f(&z, &mut fp);
        z[c] = z0[c] - d;
        f(&z, &mut fm);
        z[c] = z0[c];
        let width = (z0[c] + d) - (z0[c] - d);
        for r in 0..n {
            j.set(r, c, (fp[r] - fm[r]) / width);
        }
    }
    if j.is_finite() {
        Ok(j)
    } else {
        Err(EtdError::NonFinite)
    }
}

/// A dense n×n matrix stored by columns, each padded to `W` ∈ {4, 8, 12, 16} entries, so that a
/// product is a sum of fixed-size columns that the compiler vectorizes.
#[derive(Clone)]
struct Dense {
    n: usize,
    a: Vec<f64>,
}

impl Dense {
    fn from_small(m: &SmallMat, c: f64, w: usize) -> Self {
        let n = m.n;
        let mut a = vec![0.0; w * n];
        for j in 0..n {
            for i in 0..n {
                a[j * w + i] = c * m.get(i, j);
            }
        }
        Dense { n, a }
    }

    #[inline(always)]
    fn column<const W: usize>(&self, j: usize) -> &[f64; W] {
        self.a[j * W..]
            .first_chunk::<W>()
            .expect("columns are padded to W")
    }

    /// M v.
    #[inline(always)]
    fn mul<const W: usize>(&self, v: &[f64; W]) -> [f64; W] {
        let mut s = [0.0; W];
        for j in 0..self.n {
            axpy(&mut s, self.column::<W>(j), v[j]);
        }
        s
    }

    /// s += M v, with v zero outside the components `cols`.
    #[inline(always)]
    fn mul_cols_add<const W: usize>(&self, v: &[f64; W], cols: &[usize], s: &mut [f64; W]) {
        for &j in cols {
            axpy(s, self.column::<W>(j), v[j]);
        }
    }
}

#[inline(always)]
fn axpy<const W: usize>(s: &mut [f64; W], c: &[f64; W], x: f64) {
    for i in 0..W {
        s[i] += c[i] * x;
    }
}

#[inline(always)]
fn head<const W: usize>(v: &[f64; MAX_DIM]) -> &[f64; W] {
    v.first_chunk::<W>().expect("W ≤ MAX_DIM")
}

/// The ETDRK4 scheme of Cox and Matthews for z' = F(z) = J (z − z*) + N(z − z*), at a fixed
/// step h.
#[derive(Clone)]
pub struct Etdrk4 {
    h: f64,
    n: usize,
    /// Padded width of the vectors and columns: 4, 8, 12 or 16.
    width: usize,
    z_eq: [f64; MAX_DIM],
    /// Components where N may be non-zero; elsewhere F is J (z − z*) + F(z*) exactly.
    rows: Vec<usize>,
    /// The rows of J listed in `rows`, each padded to `width`: N(w) = F(z* + w) − J w is
    /// needed only there.
    j_rows: Vec<f64>,
    /// N(0) = F(z*) in the other rows.
    n0: [f64; MAX_DIM],
    /// Components where N may be non-zero at all: `rows` and those where F(z*) ≠ 0. The
    /// products with N run over these columns only.
    cols: Vec<usize>,
    e: Dense,
    e2: Dense,
    q: Dense,
    /// e^{hJ/2} (h/2) φ1(hJ/2).
    e2q: Dense,
    f1: Dense,
    f2: Dense,
    f3: Dense,
    /// (h/4) φ2(hJ/2) and (h/2) φ3(hJ/2), for the midpoint of [`Etdrk4::step_with_midpoint`].
    m2: Dense,
    m3: Dense,
}

impl Etdrk4 {
    /// The scheme at step `h` for the split about `z_eq` with Jacobian `j`. `rows` lists the
    /// components of F that may be nonlinear (None: all); in the others F must be affine,
    /// F_i(z) = F_i(z*) + (J (z − z*))_i, and N is taken as the constant F_i(z*).
    pub fn new(
        j: &SmallMat,
        z_eq: &[f64],
        f_eq: &[f64],
        h: f64,
        rows: Option<&[usize]>,
    ) -> Result<Self, EtdError> {
        let n = j.n;
        if z_eq.len() != n || f_eq.len() != n {
            return Err(EtdError::Dimension(z_eq.len()));
        }
        if z_eq.iter().chain(f_eq).any(|v| !v.is_finite()) {
            return Err(EtdError::NonFinite);
        }
        let [half, full] = phi_functions(j, h)?;
        let rows: Vec<usize> = match rows {
            Some(r) if r.iter().all(|&i| i < n) => r.to_vec(),
            Some(_) => return Err(EtdError::Dimension(n)),
            None => (0..n).collect(),
        };
        let width = n.div_ceil(4) * 4;
        let mut n0 = [0.0; MAX_DIM];
        n0[..n].copy_from_slice(f_eq);
        for &i in &rows {
            n0[i] = 0.0;
        }
        let cols = (0..n)
            .filter(|i| rows.contains(i) || n0[*i] != 0.0)
            .collect();
        let mut j_rows = vec![0.0; rows.len() * width];
        for (k, &r) in rows.iter().enumerate() {
            for c in 0..n {
                j_rows[k * width + c] = j.get(r, c);
            }
        }
        let mut zs = [0.0; MAX_DIM];
        zs[..n].copy_from_slice(z_eq);
        let [p0, p1, p2, p3] = &full;
        let dense = |m: &SmallMat, c: f64| Dense::from_small(m, c, width);
        Ok(Etdrk4 {
            h,
            n,
            width,
            z_eq: zs,
            rows,
            j_rows,
            n0,
            cols,
            e: dense(p0, 1.0),
            e2: dense(&half[0], 1.0),
            q: dense(&half[1], 0.5 * h),
            e2q: dense(&half[0].mul(&half[1]), 0.5 * h),
            f1: dense(&lin_comb(&[(1.0, p1), (-3.0, p2), (4.0, p3)]), h),
            f2: dense(&lin_comb(&[(2.0, p2), (-4.0, p3)]), h),
            f3: dense(&lin_comb(&[(-1.0, p2), (4.0, p3)]), h),
            m2: dense(&half[2], 0.25 * h),
            m3: dense(&half[3], 0.5 * h),
        })
    }

    /// The step h.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// N(w), and whether `f` reports F smooth at z* + w.
    #[inline(always)]
    fn remainder<const W: usize>(
        &self,
        w: &[f64; W],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
    ) -> ([f64; W], bool) {
        let n = self.n;
        let zeq = head::<W>(&self.z_eq);
        let mut z = [0.0; W];
        for i in 0..W {
            z[i] = zeq[i] + w[i];
        }
        let mut fz = [0.0; W];
        let smooth = f(&z[..n], &mut fz[..n]);
        let mut out = *head::<W>(&self.n0);
        for (k, &r) in self.rows.iter().enumerate() {
            let jr = self.j_rows[k * W..]
                .first_chunk::<W>()
                .expect("rows of J are padded to W");
            // Four partial sums, so that the dot product is not one chain of dependent adds.
            let mut acc = [0.0; 4];
            for (jc, wc) in jr.chunks_exact(4).zip(w.chunks_exact(4)) {
                for i in 0..4 {
                    acc[i] += jc[i] * wc[i];
                }
            }
            out[r] = fz[r] - ((acc[0] + acc[1]) + (acc[2] + acc[3]));
        }
        (out, smooth)
    }

    /// Advance `z` by one step h of z' = F(z), with `f(z, out)` writing F(z) (at least in the
    /// rows that may be nonlinear, the only ones read) and returning false where F is not
    /// smooth at z. Returns false when any stage was not smooth (the
    /// step is then of low order and the caller should integrate it otherwise).
    pub fn step(&self, z: &mut [f64], f: &mut impl FnMut(&[f64], &mut [f64]) -> bool) -> bool {
        self.step_any(z, f, None)
    }

    /// [`Etdrk4::step`], also writing into `mid` the state at h/2 by the scheme's continuous
    /// extension (the linear part exact, N interpolated by the quadratic the weights
    /// integrate), at the cost of three products over the columns where N is non-zero.
    pub fn step_with_midpoint(
        &self,
        z: &mut [f64],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
        mid: &mut [f64],
    ) -> bool {
        self.step_any(z, f, Some(mid))
    }

    #[inline(always)]
    fn step_any(
        &self,
        z: &mut [f64],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
        mid: Option<&mut [f64]>,
    ) -> bool {
        match self.width {
            4 => self.step_fixed::<4>(z, f, mid),
            8 => self.step_fixed::<8>(z, f, mid),
            12 => self.step_fixed::<12>(z, f, mid),
            _ => self.step_fixed::<16>(z, f, mid),
        }
    }

    /// [`Etdrk4::step`] on vectors of `W` entries on the stack, zero-padded beyond n.
    #[inline(always)]
    fn step_fixed<const W: usize>(
        &self,
        z: &mut [f64],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
        mid: Option<&mut [f64]>,
    ) -> bool {
        let n = self.n;
        let cols: &[usize] = &self.cols;
        let zeq = head::<W>(&self.z_eq);
        let mut w = [0.0; W];
        for i in 0..n {
            w[i] = z[i] - zeq[i];
        }
        let (nw, mut smooth) = self.remainder(&w, f);
        let e2w = self.e2.mul(&w);
        // a = e^{hJ/2} w + (h/2) φ1(hJ/2) N(w)
        let mut a = e2w;
        self.q.mul_cols_add(&nw, cols, &mut a);
        let (na, ok) = self.remainder(&a, f);
        smooth &= ok;
        // b = e^{hJ/2} w + (h/2) φ1(hJ/2) N(a)
        let mut b = e2w;
        self.q.mul_cols_add(&na, cols, &mut b);
        let (nb, ok) = self.remainder(&b, f);
        smooth &= ok;
        // c = e^{hJ/2} a + (h/2) φ1(hJ/2) (2 N(b) − N(w)), with e^{hJ/2} a = e^{hJ} w +
        // e^{hJ/2} (h/2) φ1(hJ/2) N(w): N is non-zero in a few components only, so this costs
        // a product over those columns instead of a full one.
        let ew = self.e.mul(&w);
        let mut c = ew;
        self.e2q.mul_cols_add(&nw, cols, &mut c);
        let mut d = [0.0; W];
        for i in 0..W {
            d[i] = 2.0 * nb[i] - nw[i];
        }
        self.q.mul_cols_add(&d, cols, &mut c);
        let (nc, ok) = self.remainder(&c, f);
        smooth &= ok;
        // w+ = e^{hJ} w + h[f1 N(w) + 2 f2 (N(a) + N(b)) + f3 N(c)]
        let mut next = ew;
        self.f1.mul_cols_add(&nw, cols, &mut next);
        let mut nab = [0.0; W];
        for i in 0..W {
            nab[i] = na[i] + nb[i];
        }
        self.f2.mul_cols_add(&nab, cols, &mut next);
        self.f3.mul_cols_add(&nc, cols, &mut next);
        for i in 0..n {
            z[i] = zeq[i] + next[i];
        }
        if let Some(mid) = mid {
            // The scheme's continuous extension at θ = 1/2: N along the step is the quadratic
            // its weights integrate (N(w) + τ N' + τ² N''/2 with hN' = −3N(w) + 2N(a) + 2N(b)
            // − N(c) and h²N'' = 4(N(w) − N(a) − N(b) + N(c)); at θ = 1 these give f1, f2,
            // f3), and ∫₀^{θh} e^{(θh−τ)J} τ^k/k! dτ = (θh)^{k+1} φ_{k+1}(θhJ):
            // w(h/2) = e^{hJ/2} w + (h/2) φ1 N(w) + (h/4) φ2 hN' + (h/8) φ3 h²N'', φ_k at hJ/2.
            let mut m = e2w;
            self.q.mul_cols_add(&nw, cols, &mut m);
            let (mut d1, mut d2) = ([0.0; W], [0.0; W]);
            for i in 0..W {
                d1[i] = 2.0 * nab[i] - 3.0 * nw[i] - nc[i];
                d2[i] = nw[i] - nab[i] + nc[i];
            }
            self.m2.mul_cols_add(&d1, cols, &mut m);
            self.m3.mul_cols_add(&d2, cols, &mut m);
            for i in 0..n {
                mid[i] = zeq[i] + m[i];
            }
        }
        smooth
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar_phis(z: f64) -> [f64; 4] {
        let p0 = z.exp();
        let p1 = (p0 - 1.0) / z;
        let p2 = (p1 - 1.0) / z;
        let p3 = (p2 - 0.5) / z;
        [p0, p1, p2, p3]
    }

    #[test]
    fn phi_functions_of_a_diagonal_matrix_match_the_closed_forms() {
        let lam = [-1.2e4, -30.0, -1.0, 0.7];
        let mut a = SmallMat::zeros(4);
        for (i, &l) in lam.iter().enumerate() {
            a.set(i, i, l);
        }
        let t = 1e-3;
        let [half, full] = phi_functions(&a, t).unwrap();
        for (ps, tt) in [(half, 0.5 * t), (full, t)] {
            for (i, &l) in lam.iter().enumerate() {
                let z = l * tt;
                let want = if z.abs() > 0.1 {
                    scalar_phis(z)
                } else {
                    // Series, to avoid the cancellation of the closed forms.
                    let s = |k: usize| -> f64 {
                        (0..20)
                            .map(|m| {
                                z.powi(m as i32) / (1..=m + k).map(|x| x as f64).product::<f64>()
                            })
                            .sum()
                    };
                    [s(0), s(1), s(2), s(3)]
                };
                for k in 0..4 {
                    let got = ps[k].get(i, i);
                    assert!(
                        (got - want[k]).abs() <= 1e-13 * want[k].abs(),
                        "φ{k}({z}) = {got}, want {}",
                        want[k]
                    );
                }
            }
        }
    }

    #[test]
    fn phi_functions_of_a_jordan_block_and_of_zero() {
        // A = [[λ, 1], [0, λ]]: φ_k(tA) = [[φ_k(z), t φ_k'(z)], [0, φ_k(z)]], and at λ = 0
        // φ_k'(0) = 1/(k+1)!.
        let mut a = SmallMat::zeros(2);
        a.set(0, 1, 1.0);
        let [_, full] = phi_functions(&a, 2.0).unwrap();
        let fact = [1.0, 1.0, 2.0, 6.0, 24.0];
        for k in 0..4 {
            assert!((full[k].get(0, 0) - 1.0 / fact[k]).abs() < 1e-15);
            assert!((full[k].get(0, 1) - 2.0 / fact[k + 1]).abs() < 1e-15);
            assert_eq!(full[k].get(1, 0), 0.0);
        }
    }

    /// J of z' = J z + (0, N, 0): a slow oscillator (ω = 2) driving the stiff pole −1e4.
    fn stiff_oscillator() -> SmallMat {
        let mut j = SmallMat::zeros(3);
        j.set(0, 1, 1.0);
        j.set(1, 0, -4.0);
        j.set(2, 2, -1e4);
        j.set(2, 0, 1e4);
        j
    }

    #[test]
    fn etdrk4_is_exact_on_a_linear_system_and_fourth_order_on_a_nonlinear_one() {
        // z' = J z + (0, −z0³): the stiff pole −1e4, a nonlinear slow oscillator.
        let j = stiff_oscillator();
        let f_lin = |z: &[f64], d: &mut [f64]| {
            d[0] = z[1];
            d[1] = -4.0 * z[0];
            d[2] = 1e4 * (z[0] - z[2]);
            true
        };
        type Rhs = Box<dyn FnMut(&[f64], &mut [f64]) -> bool>;
        let run = |h: f64, mut f: Rhs| {
            let e = Etdrk4::new(&j, &[0.0; 3], &[0.0; 3], h, None).unwrap();
            let mut z = vec![1.0, 0.0, 0.0];
            let steps = (1.0 / h).round() as usize;
            for _ in 0..steps {
                assert!(e.step(&mut z, &mut f));
            }
            z
        };
        let z = run(0.01, Box::new(f_lin));
        assert!((z[0] - 2f64.cos()).abs() < 1e-12, "{z:?}");
        let f_nl = |z: &[f64], d: &mut [f64]| {
            d[0] = z[1];
            d[1] = -4.0 * z[0] - z[0] * z[0] * z[0];
            d[2] = 1e4 * (z[0] - z[2]);
            true
        };
        let reference = run(1e-4, Box::new(f_nl));
        let e1 = (run(0.02, Box::new(f_nl))[0] - reference[0]).abs();
        let e2 = (run(0.01, Box::new(f_nl))[0] - reference[0]).abs();
        let order = (e1 / e2).log2();
        assert!(order > 3.6 && order < 4.6, "order {order} ({e1}, {e2})");
    }

    #[test]
    fn the_midpoint_is_exact_on_a_linear_system_and_of_high_order_on_a_nonlinear_one() {
        // The stiff oscillator; the midpoints of steps h against ETDRK4 at 1e-4.
        let j = stiff_oscillator();
        let f_nl = |cubic: f64| {
            move |z: &[f64], d: &mut [f64]| {
                d[0] = z[1];
                d[1] = -4.0 * z[0] - cubic * z[0] * z[0] * z[0];
                d[2] = 1e4 * (z[0] - z[2]);
                true
            }
        };
        // The largest midpoint error in z0 over [0, 1], steps h.
        let mid_error = |h: f64, cubic: f64| {
            let e = Etdrk4::new(&j, &[0.0; 3], &[0.0; 3], h, None).unwrap();
            let fine = Etdrk4::new(&j, &[0.0; 3], &[0.0; 3], 1e-4, None).unwrap();
            let mut f = f_nl(cubic);
            let (mut z, mut zf, mut mid) = (vec![1.0, 0.0, 0.0], vec![1.0, 0.0, 0.0], [0.0; 3]);
            let per_half = (0.5 * h / 1e-4).round() as usize;
            let mut worst: f64 = 0.0;
            for _ in 0..(1.0 / h).round() as usize {
                assert!(e.step_with_midpoint(&mut z, &mut f, &mut mid));
                for _ in 0..per_half {
                    fine.step(&mut zf, &mut f);
                }
                worst = worst.max((mid[0] - zf[0]).abs());
                for _ in 0..per_half {
                    fine.step(&mut zf, &mut f);
                }
            }
            worst
        };
        assert!(mid_error(0.02, 0.0) < 1e-12);
        let (e1, e2) = (mid_error(0.04, 1.0), mid_error(0.02, 1.0));
        let order = (e1 / e2).log2();
        assert!(order > 2.6, "order {order} ({e1}, {e2})");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let j = SmallMat::zeros(2);
        assert_eq!(
            Etdrk4::new(&j, &[0.0; 2], &[0.0; 2], 0.0, None).err(),
            Some(EtdError::Step(0.0))
        );
        let mut jn = j;
        jn.set(0, 0, f64::NAN);
        assert_eq!(
            Etdrk4::new(&jn, &[0.0; 2], &[0.0; 2], 1e-3, None).err(),
            Some(EtdError::NonFinite)
        );
        assert_eq!(
            Etdrk4::new(&j, &[0.0; 3], &[0.0; 2], 1e-3, None).err(),
            Some(EtdError::Dimension(3))
        );
    }
}
