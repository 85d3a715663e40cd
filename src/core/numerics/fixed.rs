//! The matrix exponential's action e^{M t} v on fixed-size stack matrices, monomorphised per
//! dimension so the compiler unrolls the small loops. This is the hot path of the finite-
//! horizon cost (the [t0, ∞) tail), evaluated once per particle and uncertainty point.

use crate::core::numerics::small_mat::SmallMat;

type Mat<const N: usize> = [[f64; N]; N];

#[inline(always)]
fn mul<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut r = [[0.0; N]; N];
    for i in 0..N {
        for k in 0..N {
            let aik = a[i][k];
            for j in 0..N {
                r[i][j] += aik * b[k][j];
            }
        }
    }
    r
}

#[inline(always)]
fn lincomb<const N: usize>(terms: &[(f64, &Mat<N>)], diag: f64) -> Mat<N> {
    let mut r = [[0.0; N]; N];
    for (c, m) in terms {
        for i in 0..N {
            for j in 0..N {
                r[i][j] += c * m[i][j];
            }
        }
    }
    for (i, row) in r.iter_mut().enumerate() {
        row[i] += diag;
    }
    r
}

/// Solve Q X = P in place (P becomes X) by partial pivoting. False when singular.
fn solve<const N: usize>(q: &mut Mat<N>, p: &mut Mat<N>) -> bool {
    for col in 0..N {
        let mut piv = col;
        for r in col + 1..N {
            if q[r][col].abs() > q[piv][col].abs() {
                piv = r;
            }
        }
        if q[piv][col] == 0.0 || !q[piv][col].is_finite() {
            return false;
        }
        q.swap(col, piv);
        p.swap(col, piv);
        let inv = 1.0 / q[col][col];
        for r in col + 1..N {
            let f = q[r][col] * inv;
            if f != 0.0 {
                for j in col..N {
                    q[r][j] -= f * q[col][j];
                }
                for j in 0..N {
                    p[r][j] -= f * p[col][j];
                }
            }
        }
    }
    for col in (0..N).rev() {
        let inv = 1.0 / q[col][col];
        for j in 0..N {
            let mut s = p[col][j];
            for k in col + 1..N {
                s -= q[col][k] * p[k][j];
            }
            p[col][j] = s * inv;
        }
    }
    true
}

/// e^{A} by scaling and squaring with the [13/13] Padé approximant (Higham 2005).
fn expm<const N: usize>(a: &Mat<N>) -> Option<Mat<N>> {
    const B: [f64; 14] = [
        64764752532480000.0,
        32382376266240000.0,
        7771770303897600.0,
        1187353796428800.0,
        129060195264000.0,
        10559470521600.0,
        670442572800.0,
        33522128640.0,
        1323241920.0,
        40840800.0,
        960960.0,
        16380.0,
        182.0,
        1.0,
    ];
    const THETA13: f64 = 5.371920351148152;
    let norm = (0..N)
        .map(|j| (0..N).map(|i| a[i][j].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    if !norm.is_finite() {
        return None;
    }
    let s = if norm > THETA13 {
        (norm / THETA13).log2().ceil() as i32
    } else {
        0
    };
    if s > 1100 {
        return None;
    }
    let scale = 0.5f64.powi(s);
    let mut x = *a;
    x.iter_mut().flatten().for_each(|v| *v *= scale);
    let x2 = mul(&x, &x);
    let x4 = mul(&x2, &x2);
    let x6 = mul(&x4, &x2);
    let t = lincomb(&[(B[13], &x6), (B[11], &x4), (B[9], &x2)], 0.0);
    let u = lincomb(
        &[(1.0, &mul(&x6, &t)), (B[7], &x6), (B[5], &x4), (B[3], &x2)],
        B[1],
    );
    let u = mul(&x, &u);
    let t = lincomb(&[(B[12], &x6), (B[10], &x4), (B[8], &x2)], 0.0);
    let v = lincomb(
        &[(1.0, &mul(&x6, &t)), (B[6], &x6), (B[4], &x4), (B[2], &x2)],
        B[0],
    );
    let mut p = lincomb(&[(1.0, &v), (1.0, &u)], 0.0);
    let mut q = lincomb(&[(1.0, &v), (-1.0, &u)], 0.0);
    if !solve(&mut q, &mut p) {
        return None;
    }
    let mut r = p;
    for _ in 0..s {
        r = mul(&r, &r);
    }
    Some(r)
}

fn apply<const N: usize>(m: &[f64], t: f64, d: &[f64], v: &[f64], out: &mut [f64]) -> bool {
    let mut a = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            // balanced: D⁻¹ M D
            a[i][j] = m[i * N + j] * d[j] / d[i] * t;
        }
    }
    let Some(e) = expm(&a) else { return false };
    // e^{Mt} v = D e^{Ã t} D⁻¹ v
    for i in 0..N {
        let mut s = 0.0;
        for j in 0..N {
            s += e[i][j] * v[j] / d[j];
        }
        out[i] = s * d[i];
        if !out[i].is_finite() {
            return false;
        }
    }
    true
}

fn exp_small<const N: usize>(m: &SmallMat) -> Option<SmallMat> {
    let mut a = [[0.0; N]; N];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m.get(i, j);
        }
    }
    let e = expm(&a)?;
    let mut out = SmallMat::zeros(N);
    for (i, row) in e.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            out.set(i, j, *v);
        }
    }
    out.is_finite().then_some(out)
}

/// Calls `$f::<N>($args)` for the runtime dimension `$n` in 1..=16 (`MAX_DIM`), else `$none`.
macro_rules! dispatch {
    ($n:expr, $f:ident, ($($arg:expr),*), $none:expr) => {
        match $n {
            1 => $f::<1>($($arg),*), 2 => $f::<2>($($arg),*), 3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*), 5 => $f::<5>($($arg),*), 6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*), 8 => $f::<8>($($arg),*), 9 => $f::<9>($($arg),*),
            10 => $f::<10>($($arg),*), 11 => $f::<11>($($arg),*), 12 => $f::<12>($($arg),*),
            13 => $f::<13>($($arg),*), 14 => $f::<14>($($arg),*), 15 => $f::<15>($($arg),*),
            16 => $f::<16>($($arg),*),
            _ => $none,
        }
    };
}

/// e^{A} of a [`SmallMat`] (the one scaling-and-squaring implementation in the crate).
pub fn expm_small(m: &SmallMat) -> Option<SmallMat> {
    dispatch!(m.n, exp_small, (m), None)
}

/// `out = e^{M t} v` for a compact row-major n×n `m`, with the diagonal balancing `d`
/// (D⁻¹ M D is the balanced matrix). False for n > 16 or on a numerical failure.
pub fn expm_apply(m: &[f64], n: usize, t: f64, d: &[f64], v: &[f64], out: &mut [f64]) -> bool {
    dispatch!(n, apply, (m, t, d, v, out), false)
}
