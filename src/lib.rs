//! hipso: robust tracking control of uncertain SISO systems by stability regions and Particle
//! Swarm Optimization, after Skarpetis et al., Eng 2025, 6(7), 146.
//!
//! - [`core`]: the numeric engine (no GUI or GPU types).
//! - [`cli`]: the command-line front.
//! - `app` and `render` (feature `gui`, on by default): the interactive window, its panels
//!   and the wgpu renderer.

// Dense small-matrix code reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "gui")]
pub mod app;
pub mod cli;
pub mod core;
#[cfg(feature = "gui")]
pub mod render;
