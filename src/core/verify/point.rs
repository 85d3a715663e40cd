//! Stability at one point of Q, from the two floating-point tests the checks use: the Routh
//! table of the loop polynomial and the eigenvalues of the loop matrix. One verdict and one
//! number come out, and they always agree: `stable` exactly when `max_real_part < 0`.

use crate::core::numerics::linalg::spectral_abscissa;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PointStability {
    /// Both tests say Hurwitz.
    pub stable: bool,
    /// The largest real part of the poles; 0 where the tests disagree (no margin is proven),
    /// +∞ where the eigenvalues could not be computed.
    pub max_real_part: f64,
    /// The Routh test fails while every eigenvalue has a negative real part: the loop is
    /// marginal within rounding (or its polynomial overflows), and counts as not stable.
    pub marginal: bool,
}

/// Combine the Routh verdict and the poles at one point.
pub fn combine(routh_stable: bool, poles: &[(f64, f64)]) -> PointStability {
    let m = spectral_abscissa(poles);
    match (routh_stable, m < 0.0) {
        (true, true) => PointStability {
            stable: true,
            max_real_part: m,
            marginal: false,
        },
        (false, true) => PointStability {
            stable: false,
            max_real_part: 0.0,
            marginal: true,
        },
        _ => PointStability {
            stable: false,
            max_real_part: m,
            marginal: false,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdict_and_number_agree() {
        for (routh, poles) in [
            (true, vec![(-1.0, 0.0)]),
            (false, vec![(-1.0, 0.0)]),
            (true, vec![(1e-12, 0.0)]),
            (false, vec![(f64::NAN, 0.0)]),
            (true, vec![]),
        ] {
            let p = combine(routh, &poles);
            assert_eq!(p.stable, p.max_real_part < 0.0, "{routh} {poles:?}");
        }
    }
}
