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

/// A dense n×n matrix stored by columns, each padded to a multiple of four entries, so that a
/// product is a sum of columns that the compiler vectorizes.
#[derive(Clone)]
struct Dense {
    n: usize,
    /// Padded column length: 4, 8, 12 or 16.
    w: usize,
    a: Vec<f64>,
}

impl Dense {
    fn from_small(m: &SmallMat, c: f64) -> Self {
        let n = m.n;
        let w = n.div_ceil(4) * 4;
        let mut a = vec![0.0; w * n];
        for j in 0..n {
            for i in 0..n {
                a[j * w + i] = c * m.get(i, j);
            }
        }
        Dense { n, w, a }
    }

    #[inline(always)]
    fn acc<const W: usize>(&self, v: &[f64], cols: Option<&[usize]>, out: &mut [f64], add: bool) {
        #[inline(always)]
        fn axpy<const W: usize>(s: &mut [f64; W], c: &[f64], vj: f64) {
            let c: &[f64; W] = match c.try_into() {
                Ok(c) => c,
                Err(_) => return,
            };
            for i in 0..W {
                s[i] += c[i] * vj;
            }
        }
        let mut s = [0.0f64; W];
        match cols {
            Some(cs) => {
                for &j in cs {
                    axpy(&mut s, &self.a[j * W..(j + 1) * W], v[j]);
                }
            }
            None => {
                for (c, &vj) in self.a.chunks_exact(W).zip(&v[..self.n]) {
                    axpy(&mut s, c, vj);
                }
            }
        }
        let n = self.n;
        if add {
            for (o, x) in out[..n].iter_mut().zip(&s) {
                *o += x;
            }
        } else {
            out[..n].copy_from_slice(&s[..n]);
        }
    }

    #[inline(always)]
    fn product(&self, v: &[f64], cols: Option<&[usize]>, out: &mut [f64], add: bool) {
        match self.w {
            4 => self.acc::<4>(v, cols, out, add),
            8 => self.acc::<8>(v, cols, out, add),
            12 => self.acc::<12>(v, cols, out, add),
            _ => self.acc::<16>(v, cols, out, add),
        }
    }

    /// out = M v, with v zero outside the components `cols`.
    #[inline]
    fn mul_cols(&self, v: &[f64], cols: &[usize], out: &mut [f64]) {
        self.product(v, Some(cols), out, false);
    }

    /// out += M v, with v zero outside the components `cols`.
    #[inline]
    fn mul_cols_add(&self, v: &[f64], cols: &[usize], out: &mut [f64]) {
        self.product(v, Some(cols), out, true);
    }

    /// out = M v.
    #[inline]
    fn mul(&self, v: &[f64], out: &mut [f64]) {
        self.product(v, None, out, false);
    }

    /// out += M v.
    #[inline]
    fn mul_add(&self, v: &[f64], out: &mut [f64]) {
        self.product(v, None, out, true);
    }
}

/// The ETDRK4 scheme of Cox and Matthews for z' = F(z) = J (z − z*) + N(z − z*), at a fixed
/// step h.
#[derive(Clone)]
pub struct Etdrk4 {
    h: f64,
    z_eq: Vec<f64>,
    /// J, for N(w) = F(z* + w) − J w.
    j: Dense,
    /// Components where N may be non-zero; elsewhere F is J (z − z*) + F(z*) exactly.
    rows: Vec<usize>,
    /// N(0) = F(z*) in the other rows.
    n0: Vec<f64>,
    /// Components where N may be non-zero at all: `rows` and those where F(z*) ≠ 0.
    cols: Vec<usize>,
    e: Dense,
    e2: Dense,
    q: Dense,
    f1: Dense,
    f2: Dense,
    f3: Dense,
}

/// Scratch vectors of [`Etdrk4::step`].
#[derive(Debug, Clone)]
pub struct EtdWork {
    w: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    e2w: Vec<f64>,
    nw: Vec<f64>,
    na: Vec<f64>,
    nb: Vec<f64>,
    nc: Vec<f64>,
    tmp: Vec<f64>,
    z: Vec<f64>,
    fz: Vec<f64>,
}

impl EtdWork {
    pub fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        EtdWork {
            w: v(),
            a: v(),
            b: v(),
            c: v(),
            e2w: v(),
            nw: v(),
            na: v(),
            nb: v(),
            nc: v(),
            tmp: v(),
            z: v(),
            fz: v(),
        }
    }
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
        let mut n0 = f_eq.to_vec();
        for &i in &rows {
            n0[i] = 0.0;
        }
        let cols = (0..n)
            .filter(|i| rows.contains(i) || n0[*i] != 0.0)
            .collect();
        let [p0, p1, p2, p3] = &full;
        Ok(Etdrk4 {
            h,
            z_eq: z_eq.to_vec(),
            j: Dense::from_small(j, 1.0),
            rows,
            n0,
            cols,
            e: Dense::from_small(p0, 1.0),
            e2: Dense::from_small(&half[0], 1.0),
            q: Dense::from_small(&half[1], 0.5 * h),
            f1: Dense::from_small(&lin_comb(&[(1.0, p1), (-3.0, p2), (4.0, p3)]), h),
            f2: Dense::from_small(&lin_comb(&[(2.0, p2), (-4.0, p3)]), h),
            f3: Dense::from_small(&lin_comb(&[(-1.0, p2), (4.0, p3)]), h),
        })
    }

    /// The step h.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// N(w) into `out`, in the rows where it may be non-zero; false where `f` reports that F
    /// is not smooth at z* + w.
    #[inline]
    fn remainder(
        &self,
        w: &[f64],
        out: &mut [f64],
        z: &mut [f64],
        fz: &mut [f64],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
    ) -> bool {
        for ((zi, wi), ei) in z.iter_mut().zip(w).zip(&self.z_eq) {
            *zi = ei + wi;
        }
        let smooth = f(z, fz);
        self.j.mul(w, z);
        out.copy_from_slice(&self.n0);
        for &i in &self.rows {
            out[i] = fz[i] - z[i];
        }
        smooth
    }

    /// Advance `z` by one step h of z' = F(z), with `f(z, out)` writing F(z) and returning
    /// false where F is not smooth at z. Returns false when any stage was not smooth (the
    /// step is then of low order and the caller should integrate it otherwise).
    pub fn step(
        &self,
        z: &mut [f64],
        f: &mut impl FnMut(&[f64], &mut [f64]) -> bool,
        ws: &mut EtdWork,
    ) -> bool {
        let EtdWork {
            w,
            a,
            b,
            c,
            e2w,
            nw,
            na,
            nb,
            nc,
            tmp,
            z: zs,
            fz,
        } = ws;
        let cols: &[usize] = &self.cols;
        for ((wi, zi), ei) in w.iter_mut().zip(z.iter()).zip(&self.z_eq) {
            *wi = zi - ei;
        }
        let mut smooth = self.remainder(w, nw, zs, fz, f);
        self.e2.mul(w, e2w);
        // a = e^{hJ/2} w + (h/2) φ1(hJ/2) N(w)
        self.q.mul_cols(nw, cols, tmp);
        for i in 0..a.len() {
            a[i] = e2w[i] + tmp[i];
        }
        smooth &= self.remainder(a, na, zs, fz, f);
        // b = e^{hJ/2} w + (h/2) φ1(hJ/2) N(a)
        self.q.mul_cols(na, cols, tmp);
        for i in 0..b.len() {
            b[i] = e2w[i] + tmp[i];
        }
        smooth &= self.remainder(b, nb, zs, fz, f);
        // c = e^{hJ/2} a + (h/2) φ1(hJ/2) (2 N(b) − N(w))
        for i in 0..tmp.len() {
            tmp[i] = 2.0 * nb[i] - nw[i];
        }
        self.q.mul_cols(tmp, cols, c);
        self.e2.mul_add(a, c);
        smooth &= self.remainder(c, nc, zs, fz, f);
        // w+ = e^{hJ} w + h[f1 N(w) + 2 f2 (N(a) + N(b)) + f3 N(c)]
        self.e.mul(w, tmp);
        self.f1.mul_cols_add(nw, cols, tmp);
        for i in 0..na.len() {
            na[i] += nb[i];
        }
        self.f2.mul_cols_add(na, cols, tmp);
        self.f3.mul_cols_add(nc, cols, tmp);
        for ((zi, ti), ei) in z.iter_mut().zip(tmp.iter()).zip(&self.z_eq) {
            *zi = ei + ti;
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

    #[test]
    fn etdrk4_is_exact_on_a_linear_system_and_fourth_order_on_a_nonlinear_one() {
        // z' = J z + (0, −z0³): the stiff pole −1e4, a nonlinear slow oscillator.
        let mut j = SmallMat::zeros(3);
        j.set(0, 1, 1.0);
        j.set(1, 0, -4.0);
        j.set(2, 2, -1e4);
        j.set(2, 0, 1e4);
        let f_lin = |z: &[f64], d: &mut [f64]| {
            d[0] = z[1];
            d[1] = -4.0 * z[0];
            d[2] = 1e4 * (z[0] - z[2]);
            true
        };
        type Rhs = Box<dyn FnMut(&[f64], &mut [f64]) -> bool>;
        let run = |h: f64, mut f: Rhs| {
            let e = Etdrk4::new(&j, &[0.0; 3], &[0.0; 3], h, None).unwrap();
            let mut ws = EtdWork::new(3);
            let mut z = vec![1.0, 0.0, 0.0];
            let steps = (1.0 / h).round() as usize;
            for _ in 0..steps {
                assert!(e.step(&mut z, &mut f, &mut ws));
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
