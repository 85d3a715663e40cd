//! hipso: robust tracking control of uncertain SISO systems by stability regions and Particle
//! Swarm Optimization, after Skarpetis et al., Eng 2025, 6(7), 146.
//!
//! - [`core`]: the numeric engine (no GUI or GPU types).
//! - [`cli`]: the command-line front.

// Dense small-matrix code reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

pub mod app;
pub mod cli;
pub mod core;
pub mod render;
