//! sin and cos together, fast near 0 and near ±π, where the pendulum's angle lives.
//!
//! The nonlinear simulation evaluates sin θ and cos θ four times per integrator step, and
//! libm's `sin_cos` (with its general range reduction) was a fifth of a run. Within π/4 of 0
//! or of ±π no range reduction is needed beyond subtracting π: the Taylor series to the
//! x¹⁷ and x¹⁸ terms is within 1e-19 there, summed by Estrin's scheme so that its few
//! multiplications do not form one long chain. Elsewhere this is libm's `sin_cos`. The result
//! agrees with libm to a few units in the last place.

use std::f64::consts::{FRAC_PI_4, PI};

/// 1/(2k+1)! and 1/(2k)!, k = 0..=9, with alternating signs.
const SIN: [f64; 9] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362880.0,
    -1.0 / 39916800.0,
    1.0 / 6227020800.0,
    -1.0 / 1307674368000.0,
    1.0 / 355687428096000.0,
];
const COS: [f64; 10] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40320.0,
    -1.0 / 3628800.0,
    1.0 / 479001600.0,
    -1.0 / 87178291200.0,
    1.0 / 20922789888000.0,
    -1.0 / 6402373705728000.0,
];

/// (sin x, cos x) for |x| ≤ π/4 by the series.
#[inline(always)]
fn kernel(x: f64) -> (f64, f64) {
    let y = x * x;
    let y2 = y * y;
    let y4 = y2 * y2;
    let y8 = y4 * y4;
    let pair = |c: &[f64], k: usize| c[k] + c[k + 1] * y;
    let s = (pair(&SIN, 0) + y2 * pair(&SIN, 2))
        + y4 * (pair(&SIN, 4) + y2 * pair(&SIN, 6))
        + y8 * SIN[8];
    let c = (pair(&COS, 0) + y2 * pair(&COS, 2))
        + y4 * (pair(&COS, 4) + y2 * pair(&COS, 6))
        + y8 * pair(&COS, 8);
    (x * s, c)
}

/// (sin x, cos x).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= FRAC_PI_4 {
        kernel(x)
    } else if (x.abs() - PI).abs() <= FRAC_PI_4 {
        // sin(±π + d) = −sin d, cos(±π + d) = −cos d.
        let d = x - PI.copysign(x);
        let (s, c) = kernel(d);
        (-s, -c)
    } else {
        x.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_everywhere() {
        let mut worst: f64 = 0.0;
        for k in -200_000..=200_000 {
            let x = k as f64 * 5e-5 + 1e-7;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst <= 4.0 * f64::EPSILON, "largest difference {worst:e}");
        for x in [0.0, -0.0, 1e-300, PI, -PI, FRAC_PI_4, 3.0 * FRAC_PI_4, 1e6] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!((s - s0).abs() <= 4.0 * f64::EPSILON && (c - c0).abs() <= 4.0 * f64::EPSILON);
        }
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
    }
}
