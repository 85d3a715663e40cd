//! Configuration: the embedded default (`assets/paper.toml`, the paper's values) deep-merged
//! with an optional user file. A file may set only some keys; an unknown key is an error, and
//! every value is validated before any computation starts.

pub mod compare;

use crate::core::error::{HipsoError, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub use compare::CompareSettings;

/// The paper's configuration, built into the binary.
pub const DEFAULT_TOML: &str = include_str!("../../../assets/paper.toml");

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The seed of every random draw; each use has its own stream
    /// ([`crate::core::model::problem::stream`]).
    pub seed: u64,
    pub plant: BTreeMap<String, toml::Value>,
    pub nominal: BTreeMap<String, f64>,
    pub uncertainty: BTreeMap<String, Vec<f64>>,
    pub reference: ReferenceSection,
    pub controller: ControllerSection,
    pub pso: PsoSection,
    pub design: DesignSection,
    pub montecarlo: MonteCarloSection,
    /// The comparison study of Section 6 (`hipso compare`).
    pub compare: CompareSettings,
    /// Display settings of the app; no computation depends on them.
    pub app: AppSection,
}

/// `[app]`: how the app draws the model (display only).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AppSection {
    /// The hydraulic cylinder's stroke [m]: the piston, which moves with the cart, can travel
    /// half of it either side of its centre; the animation marks the limits.
    pub cylinder_stroke: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSection {
    pub d: Vec<f64>,
    pub x0: Vec<f64>,
}

/// How the controller's internal model is realised (see `docs/conventions.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Realization {
    /// c_c = [0, …, 0, 1]: the realization the paper's printed gains work in.
    #[default]
    Printed,
    /// u = f x̃ (eqs. 6–12).
    Augmented,
}

impl Realization {
    pub fn as_str(&self) -> &'static str {
        match self {
            Realization::Printed => "printed",
            Realization::Augmented => "augmented",
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    pub realization: Realization,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundHandling {
    /// Clamp the position to the bound and zero that velocity component.
    Absorb,
    /// Mirror the position into the box and reverse that velocity component.
    Reflect,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsoSection {
    pub particles: usize,
    pub iterations: usize,
    pub w: f64,
    pub c1: f64,
    pub c2: f64,
    pub velocity_clamp: f64,
    pub bound_handling: BoundHandling,
}

/// A PSO box of the design known by name (`design.bounds`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NamedBounds {
    /// Algorithm 1's intervals, computed here.
    Algorithm1,
    /// Section 4.4's recipe (a random ε1 in I1, the rest recomputed), computed here.
    Modified,
    /// The box printed in Section 4.3.
    Paper,
    /// The box printed in Section 4.4, where the paper's design lies.
    PaperModified,
}

impl NamedBounds {
    pub const ALL: [NamedBounds; 4] = [
        NamedBounds::Algorithm1,
        NamedBounds::Modified,
        NamedBounds::Paper,
        NamedBounds::PaperModified,
    ];

    pub fn as_str(&self) -> &'static str {
        match self {
            NamedBounds::Algorithm1 => "algorithm1",
            NamedBounds::Modified => "modified",
            NamedBounds::Paper => "paper",
            NamedBounds::PaperModified => "paper-modified",
        }
    }
}

/// `design.bounds`: a named box or an explicit `[[lo, hi], ...]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum BoundsSpec {
    Named(NamedBounds),
    Explicit(Vec<Vec<f64>>),
}

impl BoundsSpec {
    /// The name, or "explicit".
    pub fn as_str(&self) -> &'static str {
        match self {
            BoundsSpec::Named(n) => n.as_str(),
            BoundsSpec::Explicit(_) => "explicit",
        }
    }
}

/// A transform T of Algorithm 1 known by name (`design.transform`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NamedTransform {
    /// Section 4.2's T for the hydraulic pendulum with r = 2.
    Paper,
    /// T = I: the search runs on the gains' own coordinates.
    Identity,
}

/// `design.transform`: a named T or an explicit square matrix.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum TransformSpec {
    Named(NamedTransform),
    Matrix(Vec<Vec<f64>>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Augmentation {
    Up,
    Down,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignSection {
    pub t0: f64,
    pub grid_levels: usize,
    pub samples: usize,
    pub bounds: BoundsSpec,
    pub transform: TransformSpec,
    pub core_rows: Vec<usize>,
    pub augmentations: Vec<Augmentation>,
    pub pick: f64,
    pub box_samples: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// Section 6: q_i = q_min + (q_max − q_min)·rand()·variation.
    Paper,
    /// Uniform in nominal·(1 ± variation), clipped to the parameter's domain.
    Percent,
    /// Uniform in Q.
    Uniform,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloSection {
    pub runs: usize,
    pub sampling: Sampling,
    pub variation: f64,
    pub horizon: f64,
    pub dt: f64,
    pub settling_band: f64,
    pub initial_angle_deg: f64,
    pub nonlinear: bool,
}

impl Config {
    /// The embedded paper configuration.
    pub fn paper() -> Self {
        match Self::from_toml_str(DEFAULT_TOML, "the embedded default") {
            Ok(c) => c,
            // The embedded file is checked by a test; reaching this is a build defect.
            Err(e) => panic!("embedded default configuration is invalid: {e}"),
        }
    }

    /// The default with the keys of `text` laid over it, validated.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let base: toml::Table = DEFAULT_TOML
            .parse()
            .map_err(|e| toml_error(DEFAULT_TOML, "the embedded default", e))?;
        let user: toml::Table = text.parse().map_err(|e| toml_error(text, origin, e))?;
        check_known_keys(&user, &base)?;
        let mut merged = base;
        merge(&mut merged, user);
        let cfg: Config = toml::Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| HipsoError::Toml {
                origin: origin.to_string(),
                message: one_line(e.message()),
            })?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn from_file(path: &str) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| HipsoError::Io {
            path: path.to_string(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    pub fn validate(&self) -> Result<()> {
        positive("app.cylinder_stroke", self.app.cylinder_stroke)?;
        let r = self.reference.d.len();
        if r == 0 {
            return Err(HipsoError::invalid(
                "reference.d",
                "needs at least one coefficient",
            ));
        }
        finite_all("reference.d", &self.reference.d)?;
        finite_all("reference.x0", &self.reference.x0)?;
        if self.reference.x0.len() != r {
            return Err(HipsoError::invalid(
                "reference.x0",
                format!(
                    "has {} entries, reference.d has {r}",
                    self.reference.x0.len()
                ),
            ));
        }
        let p = &self.pso;
        if p.particles == 0 {
            return Err(HipsoError::invalid("pso.particles", "must be at least 1"));
        }
        if p.iterations == 0 {
            return Err(HipsoError::invalid("pso.iterations", "must be at least 1"));
        }
        for (name, v) in [("pso.w", p.w), ("pso.c1", p.c1), ("pso.c2", p.c2)] {
            finite(name, v)?;
        }
        if p.c1 < 0.0 || p.c2 < 0.0 {
            return Err(HipsoError::invalid("pso.c1/c2", "must be non-negative"));
        }
        if !(p.velocity_clamp.is_finite() && p.velocity_clamp > 0.0) {
            return Err(HipsoError::invalid(
                "pso.velocity_clamp",
                "must be a positive number",
            ));
        }
        let d = &self.design;
        if d.t0.is_nan() || d.t0 <= 0.0 {
            return Err(HipsoError::invalid(
                "design.t0",
                "must be positive (inf for [0, inf))",
            ));
        }
        if d.grid_levels == 0 {
            return Err(HipsoError::invalid(
                "design.grid_levels",
                "must be at least 1",
            ));
        }
        if !(d.pick > 0.0 && d.pick < 1.0) {
            return Err(HipsoError::invalid("design.pick", "must lie in (0, 1)"));
        }
        match &d.bounds {
            BoundsSpec::Named(_) => {}
            BoundsSpec::Explicit(b) => {
                for (i, iv) in b.iter().enumerate() {
                    let field = format!("design.bounds[{i}]");
                    if iv.len() != 2 {
                        return Err(HipsoError::invalid(field, "must be [lo, hi]"));
                    }
                    finite_all(&field, iv)?;
                    if iv[0] > iv[1] {
                        return Err(HipsoError::invalid(
                            field,
                            format!("lo = {} > hi = {}", iv[0], iv[1]),
                        ));
                    }
                }
            }
        }
        match &d.transform {
            TransformSpec::Named(_) => {}
            TransformSpec::Matrix(m) => {
                let size = m.len();
                if m.iter().any(|row| row.len() != size) {
                    return Err(HipsoError::invalid("design.transform", "must be square"));
                }
                for row in m {
                    finite_all("design.transform", row)?;
                }
            }
        }
        let mc = &self.montecarlo;
        if mc.runs == 0 {
            return Err(HipsoError::invalid("montecarlo.runs", "must be at least 1"));
        }
        if mc.variation.is_nan() || mc.variation < 0.0 || !mc.variation.is_finite() {
            return Err(HipsoError::invalid(
                "montecarlo.variation",
                "must be a non-negative percentage",
            ));
        }
        if !(mc.horizon > 0.0 && mc.horizon.is_finite()) {
            return Err(HipsoError::invalid(
                "montecarlo.horizon",
                "must be positive",
            ));
        }
        if !(mc.dt > 0.0 && mc.dt.is_finite() && mc.dt < mc.horizon) {
            return Err(HipsoError::invalid(
                "montecarlo.dt",
                "must be positive and below the horizon",
            ));
        }
        if !(mc.settling_band > 0.0 && mc.settling_band < 1.0) {
            return Err(HipsoError::invalid(
                "montecarlo.settling_band",
                "must lie in (0, 1)",
            ));
        }
        finite("montecarlo.initial_angle_deg", mc.initial_angle_deg)?;
        self.compare.validate()?;
        Ok(())
    }

    /// The configuration as TOML (for saving a design's settings alongside it).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

pub(crate) fn finite(field: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(HipsoError::invalid(
            field,
            format!("must be finite, got {v}"),
        ))
    }
}

pub(crate) fn finite_all(field: &str, v: &[f64]) -> Result<()> {
    v.iter().try_for_each(|&x| finite(field, x))
}

pub(crate) fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(HipsoError::invalid(
            field,
            format!("must be positive, got {v}"),
        ))
    }
}

pub(crate) fn non_negative(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(HipsoError::invalid(
            field,
            format!("must be non-negative, got {v}"),
        ))
    }
}

/// Tables whose keys are free (parameter names), checked against the plant later.
const FREE_TABLES: [&str; 3] = ["plant", "nominal", "uncertainty"];

fn check_known_keys(user: &toml::Table, base: &toml::Table) -> Result<()> {
    for (key, value) in user {
        let Some(bv) = base.get(key) else {
            return Err(HipsoError::invalid(key.clone(), "unknown key"));
        };
        if FREE_TABLES.contains(&key.as_str()) {
            continue;
        }
        if let (toml::Value::Table(ut), toml::Value::Table(bt)) = (value, bv) {
            for k in ut.keys() {
                if !bt.contains_key(k) {
                    let known: Vec<&str> = bt.keys().map(|s| s.as_str()).collect();
                    return Err(HipsoError::invalid(
                        format!("{key}.{k}"),
                        format!("unknown key (known: {})", known.join(", ")),
                    ));
                }
            }
        } else if value.is_table() != bv.is_table() {
            return Err(HipsoError::invalid(key.clone(), "must be a table"));
        }
    }
    Ok(())
}

fn merge(base: &mut toml::Table, user: toml::Table) {
    for (k, v) in user {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(bt)), toml::Value::Table(ut)) => merge(bt, ut),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn toml_error(text: &str, origin: &str, e: toml::de::Error) -> HipsoError {
    let line = e
        .span()
        .map(|sp| text[..sp.start.min(text.len())].matches('\n').count() + 1);
    let message = match line {
        Some(l) => format!("line {l}: {}", one_line(e.message())),
        None => one_line(e.message()),
    };
    HipsoError::Toml {
        origin: origin.to_string(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_valid_and_is_the_papers() {
        let c = Config::paper();
        assert_eq!(c.design.grid_levels, 3);
        assert_eq!(c.uncertainty.len(), 4);
        assert_eq!(c.pso.particles, 10);
    }

    #[test]
    fn partial_file_keeps_defaults() {
        let c = Config::from_toml_str(
            "[pso]\nparticles = 30\n[uncertainty]\nm2 = [0.15, 0.25]\n",
            "t",
        )
        .unwrap();
        assert_eq!(c.pso.particles, 30);
        assert_eq!(c.pso.iterations, 50);
        assert_eq!(c.uncertainty.len(), 5);
    }
}
