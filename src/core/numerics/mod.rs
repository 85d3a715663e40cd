//! General numerics, hand-written where no crate fits our small fixed sizes or our soundness
//! needs: dense linear algebra on small matrices, the matrix exponential, polynomials (Routh,
//! Hurwitz, Åström's integral), interval/affine arithmetic, expressions over any of those number types, Riccati and Lyapunov equations, and a sin_cos that is fast near the pendulum's angles.

pub mod boxqp;
pub mod etd;
pub mod expr;
pub mod fixed;
pub mod interval;
pub mod linalg;
pub mod poly;
pub mod riccati;
pub mod rk4;
pub mod small_mat;
pub mod trig;
