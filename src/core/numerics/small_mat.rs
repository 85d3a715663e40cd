//! [`SmallMat`]: the stack-allocated square matrix of the hot paths (4×4 to 16×16), shared by
//! the general routines ([`super::linalg`]) and the per-dimension exponential ([`super::fixed`]).

use nalgebra::DMatrix;

/// Largest state dimension the stack-allocated routines take (plant order + 2·reference order).
pub const MAX_DIM: usize = 16;

/// A square matrix of runtime size n ≤ [`MAX_DIM`], row-major on the stack.
#[derive(Clone, Copy)]
pub struct SmallMat {
    pub n: usize,
    pub a: [f64; MAX_DIM * MAX_DIM],
}

impl SmallMat {
    pub fn zeros(n: usize) -> Self {
        assert!(n <= MAX_DIM, "SmallMat: dimension {n} exceeds {MAX_DIM}");
        SmallMat {
            n,
            a: [0.0; MAX_DIM * MAX_DIM],
        }
    }
    pub fn identity(n: usize) -> Self {
        let mut m = Self::zeros(n);
        for i in 0..n {
            m.a[i * MAX_DIM + i] = 1.0;
        }
        m
    }
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.a[i * MAX_DIM + j]
    }
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.a[i * MAX_DIM + j] = v;
    }
    #[inline]
    pub fn add_to(&mut self, i: usize, j: usize, v: f64) {
        self.a[i * MAX_DIM + j] += v;
    }
    pub fn from_dmatrix(m: &DMatrix<f64>) -> Self {
        let mut s = Self::zeros(m.nrows());
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                s.set(i, j, m[(i, j)]);
            }
        }
        s
    }
    pub fn to_dmatrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }
    pub fn mul(&self, o: &SmallMat) -> SmallMat {
        let n = self.n;
        let mut r = SmallMat::zeros(n);
        for i in 0..n {
            let ri = i * MAX_DIM;
            for k in 0..n {
                let aik = self.a[ri + k];
                if aik == 0.0 {
                    continue;
                }
                let rk = k * MAX_DIM;
                for j in 0..n {
                    r.a[ri + j] += aik * o.a[rk + j];
                }
            }
        }
        r
    }
    pub fn mul_vec(&self, v: &[f64], out: &mut [f64]) {
        for i in 0..self.n {
            let mut s = 0.0;
            for j in 0..self.n {
                s += self.get(i, j) * v[j];
            }
            out[i] = s;
        }
    }
    pub fn scale(&mut self, c: f64) {
        for i in 0..self.n {
            for j in 0..self.n {
                self.a[i * MAX_DIM + j] *= c;
            }
        }
    }
    pub fn is_finite(&self) -> bool {
        (0..self.n).all(|i| (0..self.n).all(|j| self.get(i, j).is_finite()))
    }
}
