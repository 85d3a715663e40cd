//! The uncertainty box Q (the parameters whose range is not a point) and the plant's
//! parameter vector, read from `[plant]`, `[nominal]` and `[uncertainty]` and checked against
//! the plant's parameter list and domains.

use crate::core::config::limits::short_num;
use crate::core::config::{Config, finite, key_name};
use crate::core::error::{HipsoError, Result};
use crate::core::model::coords::{BoxPoint, Params};
use crate::core::model::plant::{Domain, HydraulicPendulum, Plant};
use crate::core::model::typed::{TypedPlant, is_typed, parameter_value};

/// One uncertain parameter: its index in the plant's parameter vector and its range.
#[derive(Debug, Clone, PartialEq)]
pub struct UncertainParam {
    pub index: usize,
    pub name: String,
    pub lo: f64,
    pub hi: f64,
}

impl UncertainParam {
    /// The point a fraction `t` ∈ [0, 1] of the way from lo to hi, always within [lo, hi]:
    /// lo + (hi − lo)·t where hi − lo is a float, and lo·(1 − t) + hi·t where it overflows
    /// (a range of ±1e308), which would otherwise put points at ±∞, outside Q.
    pub fn at(&self, t: f64) -> f64 {
        let width = self.hi - self.lo;
        let x = if width.is_finite() {
            self.lo + width * t
        } else {
            self.lo * (1.0 - t) + self.hi * t
        };
        x.clamp(self.lo, self.hi)
    }

    /// The midpoint, without overflow.
    pub fn midpoint(&self) -> f64 {
        (0.5 * self.lo + 0.5 * self.hi).clamp(self.lo, self.hi)
    }
}

/// The uncertainty box Q over the parameters whose range is not a point.
#[derive(Debug, Clone)]
pub struct UncertainBox {
    /// The nominal full parameter vector.
    pub nominal: Params,
    pub params: Vec<UncertainParam>,
}

impl UncertainBox {
    /// Corner `mask` of Q in box coordinates: bit k set takes parameter k's upper end.
    pub fn corner(&self, mask: usize) -> BoxPoint {
        BoxPoint::new(
            self.params
                .iter()
                .enumerate()
                .map(|(k, u)| if mask >> k & 1 == 1 { u.hi } else { u.lo })
                .collect(),
        )
    }

    pub fn dim(&self) -> usize {
        self.params.len()
    }
    /// The full parameter vector at box coordinates `q` (one value per uncertain parameter).
    pub fn point(&self, q: &[f64]) -> Params {
        let mut p = self.nominal.clone().into_vec();
        for (u, &v) in self.params.iter().zip(q) {
            p[u.index] = v;
        }
        Params::new(p)
    }
    /// The grid of `levels` values per parameter (lo..hi evenly; 1 level is the midpoint),
    /// first parameter slowest. levels = 3 over the paper's 4 parameters gives its 81 cases.
    /// The callers keep levels ^ dim within [`crate::core::config::limits::MAX_GRID_POINTS`]
    /// ([`crate::core::model::problem::Problem::new`] checks it); a count that overflows gives
    /// an empty grid.
    pub fn grid(&self, levels: usize) -> Vec<Vec<f64>> {
        let d = self.dim();
        let count = self.grid_len(levels).unwrap_or(0);
        let mut out = Vec::with_capacity(count);
        for mut k in 0..count {
            let mut q = vec![0.0; d];
            for i in (0..d).rev() {
                let l = k % levels;
                k /= levels;
                let u = &self.params[i];
                q[i] = if levels == 1 {
                    u.midpoint()
                } else {
                    u.at(l as f64 / (levels - 1) as f64)
                };
            }
            out.push(q);
        }
        out
    }
    /// levels ^ dim, the number of grid points, or None when it overflows.
    pub fn grid_len(&self, levels: usize) -> Option<usize> {
        u32::try_from(self.dim())
            .ok()
            .and_then(|d| levels.checked_pow(d))
    }
    /// Box coordinates of the nominal point.
    pub fn nominal_q(&self) -> BoxPoint {
        BoxPoint::new(self.params.iter().map(|u| self.nominal[u.index]).collect())
    }
    pub fn names(&self) -> Vec<&str> {
        self.params.iter().map(|u| u.name.as_str()).collect()
    }
}

/// The plant named by `plant.model`: the built-in one, or one written in the configuration
/// (`"state-space"`, `"transfer-function"`).
pub fn plant_for(config: &Config) -> Result<Box<dyn Plant>> {
    if is_typed(config) {
        return Ok(Box::new(TypedPlant::from_config(config)?));
    }
    match config.plant.get("model").map(|v| v.as_str()) {
        None | Some(Some("hydraulic-pendulum")) => Ok(Box::new(HydraulicPendulum)),
        _ => Err(HipsoError::invalid(
            "plant.model",
            "unknown model (known: \"hydraulic-pendulum\", \"state-space\", \"transfer-function\")",
        )),
    }
}

/// The table that holds the plant's parameter values and the prefix of its fields:
/// `[plant.parameters]` for a typed plant, `[plant]` itself for the built-in one.
fn parameter_table<'a>(config: &'a Config, name: &str) -> (Option<&'a toml::Value>, String) {
    if is_typed(config) {
        (
            config.plant.get("parameters").and_then(|t| t.get(name)),
            format!("plant.parameters.{name}"),
        )
    } else {
        (config.plant.get(name), format!("plant.{name}"))
    }
}

/// Nominal values for every plant parameter: `[nominal]` overrides `[plant]` (or
/// `[plant.parameters]`).
pub fn nominal_vector(config: &Config, plant: &dyn Plant) -> Result<Vec<f64>> {
    let mut p = Vec::new();
    for spec in plant.parameters() {
        let (value, field) = parameter_table(config, &spec.name);
        let v = if let Some(v) = config.nominal.get(spec.name.as_ref()) {
            *v
        } else if let Some(v) = value {
            if is_typed(config) {
                parameter_value(v, &field)?
            } else {
                value_f64(v, &field)?
            }
        } else {
            return Err(HipsoError::invalid(
                field,
                "missing: set it in [plant] or [nominal]",
            ));
        };
        p.push(v);
    }
    Ok(p)
}

impl UncertainBox {
    /// Q from the configuration, after checking every parameter key against the plant.
    pub fn from_config(config: &Config, plant: &dyn Plant) -> Result<Self> {
        validate_parameters(config, plant)?;
        let nominal = Params::new(nominal_vector(config, plant)?);
        let mut params = Vec::new();
        for (i, spec) in plant.parameters().iter().enumerate() {
            if let Some(r) = config.uncertainty.get(spec.name.as_ref())
                && r[1] > r[0]
            {
                params.push(UncertainParam {
                    index: i,
                    name: spec.name.to_string(),
                    lo: r[0],
                    hi: r[1],
                });
            }
        }
        Ok(UncertainBox { nominal, params })
    }
}

fn validate_parameters(config: &Config, plant: &dyn Plant) -> Result<()> {
    let specs = plant.parameters();
    // A typed plant checked its own keys when it was read.
    if !is_typed(config) {
        for key in config.plant.keys() {
            if key != "model" && !specs.iter().any(|s| s.name == key.as_str()) {
                return Err(unknown_param("plant", key, plant));
            }
        }
    }
    for key in config.nominal.keys() {
        if !specs.iter().any(|s| s.name == key.as_str()) {
            return Err(unknown_param("nominal", key, plant));
        }
    }
    let nominal = nominal_vector(config, plant)?;
    for (spec, &v) in specs.iter().zip(&nominal) {
        let field = if config.nominal.contains_key(spec.name.as_ref()) {
            format!("nominal.{}", spec.name)
        } else {
            parameter_table(config, &spec.name).1
        };
        check_domain(&field, v, spec.domain)?;
    }
    for (key, r) in &config.uncertainty {
        let field = format!("uncertainty.{key}");
        let Some(spec) = specs.iter().find(|s| s.name == key.as_str()) else {
            return Err(unknown_param("uncertainty", key, plant));
        };
        if r.len() != 2 {
            return Err(HipsoError::invalid(field, "must be [lo, hi]"));
        }
        check_domain(&field, r[0], spec.domain)?;
        check_domain(&field, r[1], spec.domain)?;
        if r[0] > r[1] {
            return Err(HipsoError::invalid(
                field,
                format!("lo = {} > hi = {}", short_num(r[0]), short_num(r[1])),
            ));
        }
    }
    Ok(())
}

fn unknown_param(table: &str, key: &str, plant: &dyn Plant) -> HipsoError {
    let names: Vec<&str> = plant.parameters().iter().map(|s| s.name.as_ref()).collect();
    HipsoError::invalid(
        format!("{table}.{}", key_name(key)),
        format!("unknown parameter (known: {})", names.join(", ")),
    )
}

fn value_f64(v: &toml::Value, field: &str) -> Result<f64> {
    match v {
        toml::Value::Float(x) => Ok(*x),
        toml::Value::Integer(i) => Ok(*i as f64),
        _ => Err(HipsoError::invalid(field, "must be a number")),
    }
}

fn check_domain(field: &str, v: f64, domain: Domain) -> Result<()> {
    finite(field, v)?;
    match domain {
        Domain::Positive if v <= 0.0 => Err(HipsoError::invalid(
            field,
            format!("must be positive, got {}", short_num(v)),
        )),
        Domain::NonNegative if v < 0.0 => Err(HipsoError::invalid(
            field,
            format!("must be non-negative, got {}", short_num(v)),
        )),
        _ => Ok(()),
    }
}
