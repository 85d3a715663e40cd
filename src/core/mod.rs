//! The numeric core. It never imports egui, wgpu or winit: everything here is plain data and
//! functions, usable from the CLI, the GUI's worker pool and the tests alike.
//!
//! The groups, from the bottom up (each imports only from groups listed before it):
//! - [`error`], [`config`] and [`files`]: leaves; the error enum, the typed configuration
//!   sections with the limits on the work they may ask for, and atomic file writes.
//! - [`numerics`]: small dense linear algebra, one exponential, polynomials (Routh/Hurwitz,
//!   Åström), sound interval/affine arithmetic, Riccati and Lyapunov solvers.
//! - [`model`]: the plant, the reference generator and tracking loop, the uncertainty box, and
//!   the [`model::problem::Problem`] that ties a configuration to them.
//! - [`verify`]: the certificate of robust stability over the whole of Q, and the verdict at
//!   one point.
//! - [`sim`]: the one simulator: the linear loop propagated exactly, the nonlinear plant by
//!   ETDRK4 (RK4 where it does not apply), the input-saturated linear loop by RK4.
//! - [`design`]: the exact ISE cost, Algorithm 1's regions, the PSO (Algorithm 2) and the two
//!   design modes.
//! - [`analysis`]: step metrics, Monte Carlo, the certified stability map,
//!   the worst case, the comparison study and the app's computations.

pub mod analysis;
pub mod config;
pub mod design;
pub mod error;
pub mod files;
pub mod model;
pub mod numerics;
pub mod sim;
pub mod verify;
