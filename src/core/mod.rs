//! The numeric core. It never imports egui, wgpu or winit: everything here is plain data and
//! functions, usable from the CLI, the GUI's worker pool and the tests alike.

pub mod certify;
pub mod compare;
pub mod config;
pub mod cost;
pub mod design;
pub mod error;
pub mod explore;
pub mod fixed;
pub mod interval;
pub mod linalg;
pub mod metrics;
pub mod montecarlo;
pub mod plant;
pub mod poly;
pub mod problem;
pub mod pso;
pub mod regions;
pub mod sim;
pub mod stability_map;
pub mod tracking;
pub mod worstcase;
