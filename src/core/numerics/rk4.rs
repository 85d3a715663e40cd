//! Classical fourth-order Runge–Kutta: one step of z' = F(z), with its stage buffers kept
//! between steps. Hand-written (a dozen lines): the simulations call it millions of times and
//! must not allocate per step. The one RK4 of the crate: the nonlinear simulation where its
//! exponential integrator does not apply, and the linear loop with a saturated input.

/// The stage buffers of RK4 for states of one dimension.
#[derive(Debug, Clone)]
pub struct Rk4 {
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
}

impl Rk4 {
    pub fn new(dim: usize) -> Self {
        Rk4 {
            k: std::array::from_fn(|_| vec![0.0; dim]),
            tmp: vec![0.0; dim],
        }
    }

    /// z ← z + h/6 (k1 + 2 k2 + 2 k3 + k4), with `rhs(z, dz)` writing F(z) into `dz`.
    pub fn step(&mut self, z: &mut [f64], h: f64, mut rhs: impl FnMut(&[f64], &mut [f64])) {
        let [k1, k2, k3, k4] = &mut self.k;
        let tmp = &mut self.tmp;
        let n = z.len();
        rhs(z, k1);
        for i in 0..n {
            tmp[i] = z[i] + 0.5 * h * k1[i];
        }
        rhs(tmp, k2);
        for i in 0..n {
            tmp[i] = z[i] + 0.5 * h * k2[i];
        }
        rhs(tmp, k3);
        for i in 0..n {
            tmp[i] = z[i] + h * k3[i];
        }
        rhs(tmp, k4);
        for i in 0..n {
            z[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourth_order_on_a_rotation() {
        // z' = [z2, −z1] from [1, 0]: z(t) = [cos t, −sin t]. Halving h cuts the error by 16.
        let err = |steps: usize| {
            let h = 1.0 / steps as f64;
            let mut z = [1.0, 0.0];
            let mut rk = Rk4::new(2);
            for _ in 0..steps {
                rk.step(&mut z, h, |z, dz| {
                    dz[0] = z[1];
                    dz[1] = -z[0];
                });
            }
            (z[0] - 1f64.cos()).hypot(z[1] + 1f64.sin())
        };
        let ratio = err(20) / err(40);
        assert!((ratio - 16.0).abs() < 0.5, "{ratio}");
    }
}
