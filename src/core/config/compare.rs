//! `[compare]`: the settings of the comparison study (Section 6). Every key is in the
//! embedded `assets/paper.toml`, which is their one source of defaults.

use super::{non_negative, positive};
use crate::core::error::{HipsoError, Result};
use serde::{Deserialize, Serialize};

/// Bryson-rule weights shared by the designs: Q = diag(1/x_max²), R = 1/u_max².
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompareSettings {
    /// Variations of the study [%] (Tables 2–4: 5, 20, 100).
    pub variations: Vec<f64>,
    /// λ [1/s] of the error integrator ξ' = −λ ξ + ε of the PI, H∞ and LMI designs
    /// (λ = 0 is uncontrollable on a plant with a zero at s = 0, as the paper's is).
    pub leak: f64,
    /// Bryson scales of the plant states, one per state, in the plant's units.
    pub state_max: Vec<f64>,
    /// Bryson scale of the input, in its unit.
    pub input_max: f64,
    /// Bryson scale of the tracking error ε (MPC, H∞).
    pub error_max: f64,
    /// Bryson scale of the error integral ξ (H∞; also its scaling in the LMI).
    pub integral_max: f64,
    pub pi: PiSettings,
    pub mpc: MpcSettings,
    pub hinf: HinfSettings,
    pub lmi: LmiSettings,
}

impl CompareSettings {
    pub fn validate(&self) -> Result<()> {
        if self.variations.is_empty() {
            return Err(HipsoError::invalid(
                "compare.variations",
                "needs at least one",
            ));
        }
        super::limits::check_count(
            "compare.variations",
            "variations",
            self.variations.len() as f64,
            super::limits::MAX_VARIATIONS as f64,
        )?;
        for v in &self.variations {
            if !(v.is_finite() && *v >= 0.0 && *v <= super::limits::MAX_VARIATION) {
                return Err(HipsoError::invalid(
                    "compare.variations",
                    format!(
                        "{} is not a percentage in [0, {}]",
                        super::limits::short_num(*v),
                        super::limits::MAX_VARIATION
                    ),
                ));
            }
        }
        non_negative("compare.leak", self.leak)?;
        // 0 (and an empty state_max): sized to the plant from the proposed design's response
        // (`crate::core::analysis::compare::scales`).
        non_negative("compare.input_max", self.input_max)?;
        non_negative("compare.error_max", self.error_max)?;
        non_negative("compare.integral_max", self.integral_max)?;
        for v in &self.state_max {
            positive("compare.state_max", *v)?;
        }
        self.pi.validate()?;
        self.mpc.validate()?;
        self.hinf.validate()?;
        self.lmi.validate()?;
        Ok(())
    }
}

/// `[compare.pi]`: the PI outer loop's tuning constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PiSettings {
    /// Smallest damping ratio allowed for any closed-loop pole while tuning.
    pub min_damping: f64,
    /// Smallest decay rate σ [1/s] allowed (every pole Re ≤ −σ) while tuning: without it the
    /// integrator's pole migrates onto the plant's zero at s = 0 and leaves a slow tail.
    pub min_decay: f64,
    /// Nelder–Mead iterations.
    pub iterations: usize,
}

impl PiSettings {
    pub fn validate(&self) -> Result<()> {
        if !(self.min_damping >= 0.0 && self.min_damping < 1.0) {
            return Err(HipsoError::invalid(
                "compare.pi.min_damping",
                "must lie in [0, 1)",
            ));
        }
        non_negative("compare.pi.min_decay", self.min_decay)?;
        if self.iterations == 0 || self.iterations > 100_000 {
            return Err(HipsoError::invalid(
                "compare.pi.iterations",
                "must lie in 1..=100000",
            ));
        }
        Ok(())
    }
}

/// `[compare.mpc]`: the linear MPC's sample time, horizon and input limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSettings {
    /// Sample time T_s [s]; a whole multiple of the simulation's output step.
    pub sample_time: f64,
    /// Prediction (= control) horizon N [samples].
    pub horizon: usize,
    /// |u| limit, in the input's unit.
    pub input_limit: f64,
}

impl MpcSettings {
    pub fn validate(&self) -> Result<()> {
        positive("compare.mpc.sample_time", self.sample_time)?;
        non_negative("compare.mpc.input_limit", self.input_limit)?;
        if self.horizon == 0 || self.horizon > 500 {
            return Err(HipsoError::invalid(
                "compare.mpc.horizon",
                "must lie in 1..=500",
            ));
        }
        Ok(())
    }
}

/// `[compare.hinf]`: the γ bisection of the H∞ state feedback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HinfSettings {
    /// The controller is built at γ = gamma_margin · γ_min (> 1).
    pub gamma_margin: f64,
    /// Relative tolerance of the γ bisection.
    pub tolerance: f64,
}

impl HinfSettings {
    pub fn validate(&self) -> Result<()> {
        if !(self.gamma_margin.is_finite() && self.gamma_margin > 1.0) {
            return Err(HipsoError::invalid(
                "compare.hinf.gamma_margin",
                "must be greater than 1",
            ));
        }
        if !(self.tolerance > 0.0 && self.tolerance < 0.1) {
            return Err(HipsoError::invalid(
                "compare.hinf.tolerance",
                "must lie in (0, 0.1)",
            ));
        }
        Ok(())
    }
}

/// Which models the LMI design is solved over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LmiVertices {
    /// The nominal model only (Section 6: every controller designed at nominal).
    Nominal,
    /// Every corner of the uncertainty box Q (a robust, polytopic design).
    Box,
}

/// `[compare.lmi]`: the pole-region constraints of the LMI design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LmiSettings {
    /// α [1/s]: every closed-loop pole has Re ≤ −α.
    pub decay_rate: f64,
    /// c [1/s]: the pole disk's centre is −c.
    pub disk_center: f64,
    /// ρ [1/s]: the pole disk's radius.
    pub disk_radius: f64,
    pub vertices: LmiVertices,
}

impl LmiSettings {
    pub fn validate(&self) -> Result<()> {
        non_negative("compare.lmi.decay_rate", self.decay_rate)?;
        non_negative("compare.lmi.disk_center", self.disk_center)?;
        positive("compare.lmi.disk_radius", self.disk_radius)
    }
}
