//! A controller designed elsewhere (`[controller] structure = "given"`): taken as it is, with
//! no internal model added, so that every analysis (evaluate, certify, worstcase, margins,
//! montecarlo, the app) answers for a loop someone else designed.
//!
//! Two forms, both with entries that are numbers or expressions of the plant's parameters
//! (evaluated at the nominal parameters: a controller is built from the values its designer
//! knew, not from the q the plant happens to have):
//! - `num`, `den`: a transfer function K(s) from the error e = r − y to u, highest power
//!   first, deg num ≤ deg den; realised in controllable canonical form (states `x_k1`, …).
//! - `A`, `B`, `C`, `D`, `inputs`: x_k' = A x_k + B v, u = C x_k + D v, where v lists the
//!   controller's inputs by name: `error` (e = r − y) and plant states.
//!
//! The loop itself takes every controller with input w = [x; ε], ε = y − y_r = −e
//! ([`crate::core::model::tracking::closed_loop`]); [`GivenController::loop_form`] is that
//! form, and [`GivenController::model`] the controller as given, for reports.

use crate::core::config::Config;
use crate::core::config::limits::short_num;
use crate::core::error::{HipsoError, Result};
use crate::core::model::coords::Params;
use crate::core::model::plant::Plant;
use crate::core::model::state_space::{Label, StateSpace};
use crate::core::model::tracking::controller_inputs;
use crate::core::model::typed::Symbols;
use crate::core::numerics::expr::Expr;
use crate::core::numerics::linalg::MAX_DIM;

/// The name of the error input, e = r − y.
pub const ERROR_INPUT: &str = "error";

/// How the controller was written.
#[derive(Debug, Clone, PartialEq)]
pub enum GivenForm {
    /// K(s) = num(s)/den(s) from e to u, coefficients at the nominal parameters, highest power
    /// first.
    TransferFunction { num: Vec<f64>, den: Vec<f64> },
    /// A, B, C, D with named inputs.
    StateSpace,
}

/// A controller given outright, at the nominal parameters.
#[derive(Debug, Clone)]
pub struct GivenController {
    /// As given: inputs named (`error`, plant states), output u.
    pub model: StateSpace,
    /// The same controller with input w = [x (n); ε] (ε = −e): the form the loop takes.
    pub loop_form: StateSpace,
    pub form: GivenForm,
}

fn invalid(field: &str, reason: impl Into<String>) -> HipsoError {
    HipsoError::invalid(format!("controller.{field}"), reason)
}

impl GivenController {
    /// The controller of `[controller]` for `plant`, its expressions evaluated at `nominal`
    /// (the full parameter vector). Errors name the key and the entry.
    pub fn from_config(config: &Config, plant: &dyn Plant, nominal: &Params) -> Result<Self> {
        let section = &config.controller;
        let symbols = Symbols {
            names: plant
                .parameters()
                .iter()
                .map(|p| p.name.to_string())
                .collect(),
        };
        let value = |v: &toml::Value, field: String| -> Result<f64> {
            let e: Expr = symbols.entry(v, &format!("controller.{field}"))?;
            let x = e.eval_f64(nominal.as_slice());
            if x.is_finite() {
                Ok(x)
            } else {
                Err(invalid(
                    &field,
                    format!("is {x} at the nominal parameters; it must be finite"),
                ))
            }
        };
        let (model, form) = match (&section.num, &section.den) {
            (Some(num), Some(den)) => {
                let num: Vec<f64> = num
                    .iter()
                    .enumerate()
                    .map(|(i, v)| value(v, format!("num[{i}]")))
                    .collect::<Result<_>>()?;
                let den: Vec<f64> = den
                    .iter()
                    .enumerate()
                    .map(|(i, v)| value(v, format!("den[{i}]")))
                    .collect::<Result<_>>()?;
                if num.is_empty() {
                    return Err(invalid("num", "is empty: give at least one coefficient"));
                }
                if den.len() > MAX_DIM + 1 {
                    return Err(invalid(
                        "den",
                        format!(
                            "has {} coefficients: a controller of order {} cannot be in a loop of at most {MAX_DIM} states",
                            den.len(),
                            den.len() - 1
                        ),
                    ));
                }
                let model = realise(&num, &den)?;
                (model, GivenForm::TransferFunction { num, den })
            }
            _ => (
                state_space(section, plant, nominal, &value)?,
                GivenForm::StateSpace,
            ),
        };

        let loop_form = loop_form(&model, plant, nominal)?;
        Ok(GivenController {
            model,
            loop_form,
            form,
        })
    }

    /// The controller's order (its number of states).
    pub fn order(&self) -> usize {
        self.model.n_states
    }
}

/// K(s) = num/den in controllable canonical form, input e, output u.
fn realise(num: &[f64], den: &[f64]) -> Result<StateSpace> {
    let Some(lead) = den.iter().position(|&c| c != 0.0) else {
        return Err(invalid("den", "is zero"));
    };
    let den = &den[lead..];
    let first = num.iter().position(|&c| c != 0.0).unwrap_or(num.len());
    let num = &num[first..];
    let m = den.len() - 1;
    if num.len() > den.len() {
        return Err(invalid(
            "num",
            format!(
                "has degree {} above the denominator's {m}: the controller must be proper",
                num.len() - 1
            ),
        ));
    }
    // Monic denominator a(s) = s^m + a1 s^(m−1) + … + am and numerator b padded to m + 1.
    let a: Vec<f64> = den.iter().map(|c| c / den[0]).collect();
    let mut b = vec![0.0; m + 1 - num.len()];
    b.extend(num.iter().map(|c| c / den[0]));
    let d = b[0];
    let mut am = vec![0.0; m * m];
    for i in 0..m.saturating_sub(1) {
        am[i * m + i + 1] = 1.0;
    }
    let mut bm = vec![0.0; m];
    let mut cm = vec![0.0; m];
    for i in 0..m {
        // Last row −[am, …, a1]; C holds the remainder b − d·a, lowest power first.
        am[(m - 1) * m + i] = -a[m - i];
        cm[i] = b[m - i] - d * a[m - i];
    }
    if m > 0 {
        bm[m - 1] = 1.0;
    }
    let all_finite = am.iter().chain(&cm).chain([&d]).all(|x| x.is_finite());
    if !all_finite {
        return Err(invalid(
            "den",
            "gives a realisation with entries that are not finite (the leading coefficient is too small)",
        ));
    }
    Ok(StateSpace::new(m, 1, 1, am, bm, cm, vec![d]).with_labels(
        Label::numbered("x_k", m, ""),
        vec![Label::new(ERROR_INPUT, "")],
        vec![Label::new("u", "")],
    ))
}

/// The controller of keys `A`, `B`, `C`, `D`, `inputs`.
fn state_space(
    section: &crate::core::config::ControllerSection,
    plant: &dyn Plant,
    nominal: &Params,
    value: &dyn Fn(&toml::Value, String) -> Result<f64>,
) -> Result<StateSpace> {
    let (Some(a), Some(b), Some(c), Some(d), Some(inputs)) = (
        &section.a,
        &section.b,
        &section.c,
        &section.d,
        &section.inputs,
    ) else {
        return Err(invalid(
            "A",
            "a state-space controller needs A, B, C, D and inputs",
        ));
    };
    let m = a.len();
    if m > MAX_DIM {
        return Err(invalid(
            "A",
            format!(
                "has {m} rows: a controller of order {m} cannot be in a loop of at most {MAX_DIM} states"
            ),
        ));
    }
    let k = inputs.len();
    if k == 0 {
        return Err(invalid("inputs", "needs at least one input"));
    }
    let states = plant_state_names(plant, nominal);
    for (i, name) in inputs.iter().enumerate() {
        if name != ERROR_INPUT && !states.iter().any(|s| s == name) {
            return Err(invalid(
                &format!("inputs[{i}]"),
                format!(
                    "\"{}\" is neither \"{ERROR_INPUT}\" (e = r − y) nor a plant state ({})",
                    crate::core::config::limits::short_text(name),
                    states.join(", ")
                ),
            ));
        }
        if inputs[..i].contains(name) {
            return Err(invalid(
                &format!("inputs[{i}]"),
                format!("\"{name}\" is named twice"),
            ));
        }
    }
    let row = |rows: &[toml::Value], key: &str, want: usize, what: &str| -> Result<Vec<f64>> {
        if rows.len() != want {
            return Err(invalid(
                key,
                format!("has {} entries, expected {want} ({what})", rows.len()),
            ));
        }
        rows.iter()
            .enumerate()
            .map(|(j, v)| value(v, format!("{key}[{j}]")))
            .collect()
    };
    let mut am = Vec::with_capacity(m * m);
    for (i, r) in a.iter().enumerate() {
        am.extend(row(r, &format!("A[{i}]"), m, "one per controller state")?);
    }
    if b.len() != m {
        return Err(invalid(
            "B",
            format!(
                "has {} rows, expected {m} (one per controller state)",
                b.len()
            ),
        ));
    }
    let mut bm = Vec::with_capacity(m * k);
    for (i, r) in b.iter().enumerate() {
        bm.extend(row(r, &format!("B[{i}]"), k, "one per input")?);
    }
    // C and D as flat lists, or as the one-row matrices that `--json` prints.
    let one_row = |v: &[toml::Value]| -> Vec<toml::Value> {
        match v {
            [toml::Value::Array(r)] => r.clone(),
            _ => v.to_vec(),
        }
    };
    let cm = row(&one_row(c), "C", m, "one per controller state")?;
    let dm = row(&one_row(d), "D", k, "one per input")?;
    let input_labels: Vec<Label> = inputs.iter().map(|s| Label::named(s, "")).collect();
    Ok(StateSpace::new(m, k, 1, am, bm, cm, dm).with_labels(
        Label::numbered("x_k", m, ""),
        input_labels,
        vec![Label::new("u", "")],
    ))
}

/// The names of the plant's linear states.
fn plant_state_names(plant: &dyn Plant, nominal: &Params) -> Vec<String> {
    plant
        .linearize(nominal)
        .states
        .iter()
        .map(|l| l.to_string())
        .collect()
}

/// `model` rewired to the loop's input w = [x (n); ε]: a state input to its column of x, the
/// error to ε with its sign changed (e = −ε).
fn loop_form(model: &StateSpace, plant: &dyn Plant, nominal: &Params) -> Result<StateSpace> {
    let n = plant.order();
    let m = model.n_states;
    let states = plant_state_names(plant, nominal);
    let mut column = Vec::with_capacity(model.n_inputs);
    for l in model.inputs.iter() {
        let name = l.to_string();
        let col = if name == ERROR_INPUT {
            (n, -1.0)
        } else {
            let j = states
                .iter()
                .position(|s| *s == name)
                .ok_or_else(|| invalid("inputs", format!("\"{name}\" is not a plant state")))?;
            (j, 1.0)
        };
        column.push(col);
    }
    let w = n + 1;
    let mut b = vec![0.0; m * w];
    let mut d = vec![0.0; w];
    for (k, &(j, sign)) in column.iter().enumerate() {
        for i in 0..m {
            b[i * w + j] += sign * model.b(i, k);
        }
        d[j] += sign * model.d(0, k);
    }
    Ok(
        StateSpace::new(m, w, 1, model.a.clone(), b, model.c.clone(), d).with_labels(
            model.states.to_vec(),
            controller_inputs(n),
            vec![Label::new("u", "")],
        ),
    )
}

/// One line on the given controller for reports.
pub fn describe(g: &GivenController) -> String {
    match &g.form {
        GivenForm::TransferFunction { num, den } => format!(
            "given K(s) from e = r − y to u: num [{}], den [{}] (order {})",
            num.iter()
                .map(|v| short_num(*v))
                .collect::<Vec<_>>()
                .join(", "),
            den.iter()
                .map(|v| short_num(*v))
                .collect::<Vec<_>>()
                .join(", "),
            g.order()
        ),
        GivenForm::StateSpace => format!(
            "given state-space controller of order {}, inputs [{}]",
            g.order(),
            g.model
                .inputs
                .iter()
                .map(|l| l.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}
