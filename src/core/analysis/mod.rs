//! What is done with a design: simulation (with input saturation where the plant has one),
//! step metrics (Table 2), Monte Carlo, the certified stability map, the worst-case search,
//! stability margins, the comparison
//! study (Section 6) and the app's computations.

pub mod compare;
pub mod explore;
pub mod margins;
pub mod metrics;
pub mod montecarlo;
pub mod saturated;
pub mod sim;
pub mod stability_map;
pub mod worstcase;
