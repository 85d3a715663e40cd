//! A plant written in the configuration: `[plant] model = "state-space"` (matrices of
//! expressions over named parameters) or `model = "transfer-function"` (coefficient
//! expressions, realised in a canonical form), with optional nonlinear dynamics, signals and
//! physical limits. The format is in `assets/plants/README.md`; the keys are:
//!
//! - `[plant.parameters]`: `name = value` or `name = { value, unit, domain, description }`,
//!   in the order of the parameter vector (`domain`: "positive", "non-negative" or "real", the
//!   default). Any of them may be made uncertain in `[uncertainty]` and overridden in
//!   `[nominal]`, as for the built-in plant.
//! - `[plant.define]`: optional named intermediate quantities, each an expression of the
//!   parameters and the definitions before it (`J = "I2 + L^2*m2"`).
//! - state space: `A` (n rows), `B` (n entries, the input column), `C` (n entries, the output
//!   row) and optionally `E` (n rows): E x' = A x + B u, y = C x, with E = I when absent.
//!   Writing a mechanical model with its mass matrix in E keeps every entry polynomial in the
//!   parameters, which the certificate encloses more tightly than A = E⁻¹F.
//! - transfer function: `num` and `den` (coefficients, highest power first, deg num < deg den)
//!   and `form` = "controllable" (the default) or "observable": the realisations of
//!   [`TransferFunction`], written in descriptor form so that no entry divides by den[0].
//! - `states`: optional names of the linear state's components (default `x1`, `x2`, …).
//! - `signals`: `[{ name, unit, row, integral, nonlinear }]`; `row` is a state's index (from
//!   0), its name, or "output"; `integral = true` records the time integral of that state;
//!   `nonlinear` is the signal as an expression of the nonlinear state (required for an
//!   integral when `[plant.nonlinear]` is given). Default: the output, then every state.
//! - `[plant.limits]`: `input = umax` or `[lo, hi]` (saturation of the controller's output) and
//!   `state = { row, max }` (|x_row| ≤ max, beyond which a run counts as diverged).
//! - `[plant.nonlinear]`: `states` (names of the full state), `derivatives` (one expression of
//!   the parameters, definitions, full-state names and the input `u` per state), `equilibrium`
//!   (the full state at the operating point), `linear` (for each linear state, the name of the
//!   full-state component whose deviation from the equilibrium it is) and `input` (the input
//!   at the operating point, default 0; the plant receives `input` + the controller's output).
//!   The equilibrium and `input` are evaluated at the nominal parameters. An optional
//!   `[plant.nonlinear.define]` names intermediate quantities of the state (`st =
//!   "sin(theta)"`), evaluated once per right-hand side, in order.
//! - `gains`: optional gains (printed realization) that `evaluate` and `certify` use when no
//!   `--gains` are given.
//!
//! Every expression is parsed once ([`Expr`]) and evaluated over `f64` for the design and the
//! simulations, and over [`Affine`] forms for the certificate
//! ([`Plant::descriptor_affine`]), so the certificate's soundness argument is the built-in
//! plant's: each entry of E, F and g encloses the exact entry over the box.

use crate::core::config::Config;
use crate::core::config::limits::{short_list, short_num, short_text};
use crate::core::error::{HipsoError, Result};
use crate::core::model::coords::Params;
use crate::core::model::plant::{
    DescriptorModel, Disturbance, DisturbanceSignal, Domain, Limits, NonlinearPlant, ParamSpec,
    Plant, Signal, SignalSource, StateBound,
};
use crate::core::model::state_space::{Label, StateSpace};
use crate::core::numerics::expr::{Expr, Scalar};
use crate::core::numerics::interval::Affine;
use crate::core::numerics::linalg::{MAX_DIM, SmallMat, solve};
use std::borrow::Cow;
use toml::Value;

/// Names of the built-in functions, which no symbol may take.
const RESERVED: [&str; 5] = ["sqrt", "exp", "sin", "cos", "pi"];

/// Keys of `[plant]` for either model, then those of each.
const COMMON_KEYS: [&str; 11] = [
    "model",
    "disturbance",
    "measured",
    "name",
    "parameters",
    "define",
    "states",
    "signals",
    "limits",
    "nonlinear",
    "gains",
];
const STATE_SPACE_KEYS: [&str; 4] = ["A", "B", "C", "E"];
const TRANSFER_FUNCTION_KEYS: [&str; 3] = ["num", "den", "form"];

/// The canonical forms of a transfer function b(s)/a(s), a(s) = a0 sⁿ + a1 sⁿ⁻¹ + … + an,
/// b(s) = β_{n−1} sⁿ⁻¹ + … + β0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransferFunction {
    /// x1 = w with a(d/dt) w = u: x_k' = x_{k+1}, a0 x_n' = −an x1 − … − a1 xn + u,
    /// y = β0 x1 + … + β_{n−1} xn.
    Controllable,
    /// a0 x' = F x + b u with F's first column −[a1, …, an], a0 on the superdiagonal, and
    /// y = x1.
    Observable,
}

/// The nonlinear model of a [`TypedPlant`].
#[derive(Debug, Clone)]
pub struct TypedNonlinear {
    /// Slots: parameters, definitions, full state, u, the nonlinear definitions.
    slots: usize,
    first_state: usize,
    /// `[plant.nonlinear.define]`: expressions over every slot before their own.
    nl_defs: Vec<Expr>,
    defs: Vec<Expr>,
    np: usize,
    rhs: Vec<Expr>,
    equilibrium: Vec<f64>,
    /// Full-state component of each linear state.
    linear: Vec<usize>,
    input: f64,
    /// Per signal: its expression over the full state, or None (a state's deviation).
    signal_exprs: Vec<Option<Expr>>,
    signal_sources: Vec<SignalSource>,
    /// The output row at the nominal parameters (for a signal of the output).
    c_nominal: Vec<f64>,
    nominal: Vec<f64>,
}

/// A SISO plant read from `[plant]` (see the module doc).
#[derive(Debug, Clone)]
pub struct TypedPlant {
    name: String,
    params: Vec<ParamSpec>,
    defs: Vec<Expr>,
    def_names: Vec<String>,
    n: usize,
    /// n×n row-major, or None for E = I.
    e: Option<Vec<Expr>>,
    /// The model came from `plant.num` / `plant.den` (E then holds den[0]).
    from_transfer_function: bool,
    /// F (the A of E x' = A x + B u), n×n row-major.
    f: Vec<Expr>,
    g: Vec<Expr>,
    c: Vec<Expr>,
    /// Labels of the linear state (`plant.states`).
    states: Vec<Label>,
    signals: Vec<Signal>,
    limits: Limits,
    gains: Option<Vec<f64>>,
    nonlinear: Option<TypedNonlinear>,
    /// `[plant.disturbance]`: its column (the E x' = F x + g u + d w form), signal,
    /// magnitude and band.
    disturbance: Option<TypedDisturbance>,
    /// `plant.measured`: the measured states' indices.
    measured: Option<Vec<usize>>,
}

#[derive(Debug, Clone)]
struct TypedDisturbance {
    column: Vec<Expr>,
    signal: DisturbanceSignal,
    magnitude: f64,
    band: f64,
}

static TYPED_INPUT: [Label; 1] = [Label::new("u", "")];
static TYPED_OUTPUT: [Label; 1] = [Label::new("y", "")];

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> HipsoError {
    HipsoError::invalid(field, reason)
}

/// The symbols an expression may read: slot names in order.
pub(super) struct Symbols {
    pub(super) names: Vec<String>,
}

impl Symbols {
    fn slot(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    pub(super) fn parse(&self, text: &str, field: &str) -> Result<Expr> {
        Expr::parse(text, &|n| self.slot(n), &|| self.names.clone()).map_err(|e| {
            invalid(
                field,
                if text.chars().count() <= 60 {
                    format!(
                        "column {} of \"{}\": {}",
                        e.column,
                        short_text(text),
                        e.message
                    )
                } else {
                    // The message already echoes the culprit (cut short); a long expression
                    // is placed by its column alone.
                    format!(
                        "column {} of the expression ({} characters): {}",
                        e.column,
                        text.chars().count(),
                        e.message
                    )
                },
            )
        })
    }

    /// A number or an expression string.
    pub(super) fn entry(&self, v: &Value, field: &str) -> Result<Expr> {
        match v {
            Value::Integer(i) => Ok(Expr::constant(*i as f64)),
            Value::Float(x) if x.is_finite() => Ok(Expr::constant(*x)),
            Value::Float(x) => Err(invalid(field, format!("must be finite, got {x}"))),
            Value::String(s) => self.parse(s, field),
            _ => Err(invalid(field, "must be a number or an expression string")),
        }
    }
}

/// `[plant.disturbance]`: `input` (one entry per state: numbers or expressions, as `B`),
/// `signal` ("impulse", the default, or "step"), `magnitude` (default 1) and `band` (the
/// |y| the response must settle within; required).
fn parse_disturbance(v: &Value, symbols: &Symbols, n: usize) -> Result<TypedDisturbance> {
    let t = v
        .as_table()
        .ok_or_else(|| invalid("plant.disturbance", "must be a table"))?;
    check_keys(
        t,
        &["input", "signal", "magnitude", "band"],
        "plant.disturbance",
    )?;
    let input = t.get("input").ok_or_else(|| {
        invalid(
            "plant.disturbance.input",
            "missing: the disturbance's column, one entry per state",
        )
    })?;
    let l = list(input, "plant.disturbance.input")?;
    if l.len() != n {
        return Err(invalid(
            "plant.disturbance.input",
            format!("has {} entries, the plant has {n} states", l.len()),
        ));
    }
    let column = l
        .iter()
        .enumerate()
        .map(|(i, x)| symbols.entry(x, &format!("plant.disturbance.input[{i}]")))
        .collect::<Result<_>>()?;
    let signal = match t.get("signal") {
        None => DisturbanceSignal::Impulse,
        Some(s) => match string(s, "plant.disturbance.signal")? {
            "impulse" => DisturbanceSignal::Impulse,
            "step" => DisturbanceSignal::Step,
            other => {
                return Err(invalid(
                    "plant.disturbance.signal",
                    format!(
                        "\"{}\" is neither \"impulse\" nor \"step\"",
                        short_text(other)
                    ),
                ));
            }
        },
    };
    let magnitude = match t.get("magnitude") {
        None => 1.0,
        Some(m) => number(m, "plant.disturbance.magnitude")?,
    };
    let band = t.get("band").ok_or_else(|| {
        invalid(
            "plant.disturbance.band",
            "missing: the |y| the response must settle within",
        )
    })?;
    let band = number(band, "plant.disturbance.band")?;
    if band <= 0.0 {
        return Err(invalid("plant.disturbance.band", "must be positive"));
    }
    Ok(TypedDisturbance {
        column,
        signal,
        magnitude,
        band,
    })
}

fn check_name(name: &str, field: &str) -> Result<()> {
    let mut chars = name.chars();
    let ok = chars.next().is_some_and(|c| c.is_alphabetic() || c == '_')
        && chars.all(|c| c.is_alphanumeric() || c == '_');
    if !ok {
        return Err(invalid(
            field,
            format!("`{name}` is not a name (a letter or _, then letters, digits or _)"),
        ));
    }
    if RESERVED.contains(&name) {
        return Err(invalid(
            field,
            format!("`{name}` is a built-in function or constant"),
        ));
    }
    Ok(())
}

fn list<'a>(v: &'a Value, field: &str) -> Result<&'a Vec<Value>> {
    v.as_array().ok_or_else(|| invalid(field, "must be a list"))
}

fn string<'a>(v: &'a Value, field: &str) -> Result<&'a str> {
    v.as_str().ok_or_else(|| invalid(field, "must be a string"))
}

fn number(v: &Value, field: &str) -> Result<f64> {
    let x = match v {
        Value::Integer(i) => *i as f64,
        Value::Float(x) => *x,
        _ => return Err(invalid(field, "must be a number")),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(invalid(field, format!("must be finite, got {x}")))
    }
}

fn check_keys(t: &toml::Table, known: &[&str], table: &str) -> Result<()> {
    for k in t.keys() {
        if !known.contains(&k.as_str()) {
            return Err(invalid(
                format!("{table}.{k}"),
                format!("unknown key (known: {})", short_list(known)),
            ));
        }
    }
    Ok(())
}

/// A parameter's nominal value in `[plant.parameters]` (a number, or a table's `value`).
pub fn parameter_value(v: &Value, field: &str) -> Result<f64> {
    match v {
        Value::Table(t) => {
            let Some(x) = t.get("value") else {
                return Err(invalid(field, "needs `value`"));
            };
            number(x, &format!("{field}.value"))
        }
        v => number(v, field),
    }
}

/// True when `plant.model` names a plant written in the configuration.
pub fn is_typed(config: &Config) -> bool {
    matches!(
        config.plant.get("model").and_then(|v| v.as_str()),
        Some("state-space" | "transfer-function")
    )
}

/// Evaluate the definitions over `T` into `slots[np..np + defs]`.
fn eval_defs<T: Scalar>(defs: &[Expr], np: usize, slots: &mut [T]) {
    for (k, d) in defs.iter().enumerate() {
        slots[np + k] = d.eval(&slots[..np + k]);
    }
}

impl TypedPlant {
    /// The plant of `[plant]`, checked: every key, name, shape and expression, and every
    /// entry finite at the nominal parameters (`[nominal]` over `[plant.parameters]`).
    pub fn from_config(config: &Config) -> Result<Self> {
        let plant = &config.plant;
        let model = plant.get("model").and_then(|v| v.as_str()).unwrap_or("");
        let tf = model == "transfer-function";
        let mut known: Vec<&str> = COMMON_KEYS.to_vec();
        known.extend(if tf {
            &TRANSFER_FUNCTION_KEYS[..]
        } else {
            &STATE_SPACE_KEYS[..]
        });
        for k in plant.keys() {
            if !known.contains(&k.as_str()) {
                return Err(invalid(
                    format!("plant.{k}"),
                    format!(
                        "unknown key for model \"{}\" (known: {})",
                        short_text(model),
                        short_list(&known)
                    ),
                ));
            }
        }
        let name = match plant.get("name") {
            Some(v) => string(v, "plant.name")?.to_string(),
            None => model.to_string(),
        };

        // Parameters, in file order.
        let Some(table) = plant.get("parameters") else {
            return Err(invalid(
                "plant.parameters",
                "missing: a typed plant needs at least one parameter",
            ));
        };
        let table = table
            .as_table()
            .ok_or_else(|| invalid("plant.parameters", "must be a table"))?;
        if table.is_empty() {
            return Err(invalid(
                "plant.parameters",
                "a typed plant needs at least one parameter",
            ));
        }
        let mut params = Vec::new();
        let mut nominal = Vec::new();
        for (pname, v) in table {
            let field = format!("plant.parameters.{pname}");
            check_name(pname, &field)?;
            let mut spec = ParamSpec {
                name: Cow::Owned(pname.clone()),
                unit: Cow::Borrowed(""),
                domain: Domain::Real,
                description: Cow::Borrowed(""),
            };
            if let Value::Table(t) = v {
                check_keys(t, &["value", "unit", "domain", "description"], &field)?;
                if let Some(u) = t.get("unit") {
                    spec.unit = Cow::Owned(string(u, &format!("{field}.unit"))?.to_string());
                }
                if let Some(d) = t.get("description") {
                    spec.description =
                        Cow::Owned(string(d, &format!("{field}.description"))?.to_string());
                }
                if let Some(d) = t.get("domain") {
                    spec.domain = match string(d, &format!("{field}.domain"))? {
                        "positive" => Domain::Positive,
                        "non-negative" => Domain::NonNegative,
                        "real" => Domain::Real,
                        other => {
                            return Err(invalid(
                                format!("{field}.domain"),
                                format!(
                                    "unknown domain \"{}\" (known: positive, non-negative, real)",
                                    short_text(other)
                                ),
                            ));
                        }
                    };
                }
            }
            let value = match config.nominal.get(pname.as_str()) {
                Some(x) => *x,
                None => parameter_value(v, &field)?,
            };
            params.push(spec);
            nominal.push(value);
        }
        let np = params.len();
        let mut symbols = Symbols {
            names: params.iter().map(|p| p.name.to_string()).collect(),
        };

        // Definitions, in file order, each over the parameters and the ones before it.
        let mut defs = Vec::new();
        if let Some(d) = plant.get("define") {
            let d = d
                .as_table()
                .ok_or_else(|| invalid("plant.define", "must be a table"))?;
            for (dname, v) in d {
                let field = format!("plant.define.{dname}");
                check_name(dname, &field)?;
                if symbols.slot(dname).is_some() {
                    return Err(invalid(&field, format!("`{dname}` is already a parameter")));
                }
                defs.push(symbols.entry(v, &field)?);
                symbols.names.push(dname.clone());
            }
        }
        let nd = defs.len();

        // The linear model.
        let (n, e, f, g, c) = if tf {
            Self::transfer_function(plant, &symbols)?
        } else {
            Self::state_space(plant, &symbols)?
        };
        if n == 0 || n > MAX_DIM {
            return Err(invalid(
                if tf { "plant.den" } else { "plant.A" },
                format!("the plant order must lie in 1..={MAX_DIM}, got {n}"),
            ));
        }
        let state_names: Vec<String> = match plant.get("states") {
            Some(v) => {
                let l = list(v, "plant.states")?;
                if l.len() != n {
                    return Err(invalid(
                        "plant.states",
                        format!("has {} names, the plant order is {n}", l.len()),
                    ));
                }
                l.iter()
                    .enumerate()
                    .map(|(i, x)| string(x, &format!("plant.states[{i}]")).map(str::to_string))
                    .collect::<Result<_>>()?
            }
            None => (1..=n).map(|i| format!("x{i}")).collect(),
        };

        let mut out = TypedPlant {
            name,
            params,
            defs,
            def_names: symbols.names[np..].to_vec(),
            n,
            e,
            from_transfer_function: tf,
            f,
            g,
            c,
            states: state_names.iter().map(|s| Label::named(s, "")).collect(),
            signals: Vec::new(),
            limits: Limits::default(),
            disturbance: None,
            measured: None,
            gains: None,
            nonlinear: None,
        };
        out.check_nominal(&nominal, tf)?;

        let row_of = |v: &Value, field: &str| -> Result<SignalSource> {
            match v {
                Value::Integer(i) if *i >= 0 && (*i as usize) < n => {
                    Ok(SignalSource::State(*i as usize))
                }
                Value::String(s) if s == "output" => Ok(SignalSource::Output),
                Value::String(s) => state_names
                    .iter()
                    .position(|x| x == s)
                    .map(SignalSource::State)
                    .ok_or_else(|| {
                        invalid(
                            field,
                            format!(
                                "`{}` is not a state (states: {}; or \"output\")",
                                short_text(s),
                                short_list(&state_names)
                            ),
                        )
                    }),
                _ => Err(invalid(
                    field,
                    format!("must be a state index in 0..{n}, a state's name or \"output\""),
                )),
            }
        };

        // Signals.
        let mut signal_nl: Vec<Option<String>> = Vec::new();
        match plant.get("signals") {
            Some(v) => {
                for (i, s) in list(v, "plant.signals")?.iter().enumerate() {
                    let field = format!("plant.signals[{i}]");
                    let t = s
                        .as_table()
                        .ok_or_else(|| invalid(&field, "must be a table { name, unit, row }"))?;
                    check_keys(t, &["name", "unit", "row", "integral", "nonlinear"], &field)?;
                    let sname = t
                        .get("name")
                        .ok_or_else(|| invalid(format!("{field}.name"), "missing"))?;
                    let sname = string(sname, &format!("{field}.name"))?.to_string();
                    let unit = match t.get("unit") {
                        Some(u) => string(u, &format!("{field}.unit"))?.to_string(),
                        None => String::new(),
                    };
                    let row = t
                        .get("row")
                        .ok_or_else(|| invalid(format!("{field}.row"), "missing"))?;
                    let mut source = row_of(row, &format!("{field}.row"))?;
                    if let Some(b) = t.get("integral") {
                        let b = b.as_bool().ok_or_else(|| {
                            invalid(format!("{field}.integral"), "must be true or false")
                        })?;
                        if b {
                            source = match source {
                                SignalSource::State(k) => SignalSource::Integral(k),
                                _ => {
                                    return Err(invalid(
                                        format!("{field}.integral"),
                                        "only a state's integral can be recorded",
                                    ));
                                }
                            };
                        }
                    }
                    signal_nl.push(match t.get("nonlinear") {
                        Some(x) => Some(string(x, &format!("{field}.nonlinear"))?.to_string()),
                        None => None,
                    });
                    out.signals.push(Signal {
                        name: Cow::Owned(sname),
                        unit: Cow::Owned(unit),
                        source,
                    });
                }
            }
            None => {
                out.signals.push(Signal {
                    name: Cow::Borrowed("y"),
                    unit: Cow::Borrowed(""),
                    source: SignalSource::Output,
                });
                signal_nl.push(None);
                for (k, s) in state_names.iter().enumerate() {
                    out.signals.push(Signal {
                        name: Cow::Owned(s.clone()),
                        unit: Cow::Borrowed(""),
                        source: SignalSource::State(k),
                    });
                    signal_nl.push(None);
                }
            }
        }

        // Limits.
        if let Some(v) = plant.get("limits") {
            let t = v
                .as_table()
                .ok_or_else(|| invalid("plant.limits", "must be a table"))?;
            check_keys(t, &["input", "state"], "plant.limits")?;
            if let Some(u) = t.get("input") {
                let [lo, hi] = match u {
                    Value::Array(a) if a.len() == 2 => [
                        number(&a[0], "plant.limits.input[0]")?,
                        number(&a[1], "plant.limits.input[1]")?,
                    ],
                    Value::Array(_) => {
                        return Err(invalid("plant.limits.input", "must be umax or [lo, hi]"));
                    }
                    v => {
                        let m = number(v, "plant.limits.input")?;
                        [-m, m]
                    }
                };
                if !(lo < 0.0 && hi > 0.0) {
                    return Err(invalid(
                        "plant.limits.input",
                        format!(
                            "[{}, {}] must contain 0 inside (the operating point)",
                            short_num(lo),
                            short_num(hi)
                        ),
                    ));
                }
                out.limits.input = Some([lo, hi]);
            }
            if let Some(s) = t.get("state") {
                let st = s
                    .as_table()
                    .ok_or_else(|| invalid("plant.limits.state", "must be { row, max }"))?;
                check_keys(st, &["row", "max"], "plant.limits.state")?;
                let row = st
                    .get("row")
                    .ok_or_else(|| invalid("plant.limits.state.row", "missing"))?;
                let SignalSource::State(index) = row_of(row, "plant.limits.state.row")? else {
                    return Err(invalid("plant.limits.state.row", "must name a state"));
                };
                let max = st
                    .get("max")
                    .ok_or_else(|| invalid("plant.limits.state.max", "missing"))?;
                let max = number(max, "plant.limits.state.max")?;
                if max <= 0.0 {
                    return Err(invalid("plant.limits.state.max", "must be positive"));
                }
                out.limits.state = Some(StateBound { index, max });
            }
        }

        if let Some(v) = plant.get("measured") {
            let l = list(v, "plant.measured")?;
            if l.is_empty() {
                return Err(invalid(
                    "plant.measured",
                    "needs at least one measured state",
                ));
            }
            let mut idx = Vec::with_capacity(l.len());
            for (i, x) in l.iter().enumerate() {
                let field = format!("plant.measured[{i}]");
                let SignalSource::State(k) = row_of(x, &field)? else {
                    return Err(invalid(
                        field,
                        "must name a state: the output reaches the controller through the error already",
                    ));
                };
                if idx.contains(&k) {
                    return Err(invalid(field, "names a state twice"));
                }
                idx.push(k);
            }
            out.measured = Some(idx);
        }

        if let Some(v) = plant.get("disturbance") {
            out.disturbance = Some(parse_disturbance(v, &symbols, out.n)?);
        }

        if let Some(v) = plant.get("gains") {
            let l = list(v, "plant.gains")?;
            out.gains = Some(
                l.iter()
                    .enumerate()
                    .map(|(i, x)| number(x, &format!("plant.gains[{i}]")))
                    .collect::<Result<_>>()?,
            );
        }

        if let Some(v) = plant.get("nonlinear") {
            out.nonlinear = Some(out.parse_nonlinear(v, &symbols, np, nd, &nominal, &signal_nl)?);
        } else if let Some(i) = signal_nl.iter().position(Option::is_some) {
            return Err(invalid(
                format!("plant.signals[{i}].nonlinear"),
                "needs [plant.nonlinear]",
            ));
        }
        Ok(out)
    }

    #[allow(clippy::type_complexity)]
    fn state_space(
        plant: &std::collections::BTreeMap<String, Value>,
        symbols: &Symbols,
    ) -> Result<(usize, Option<Vec<Expr>>, Vec<Expr>, Vec<Expr>, Vec<Expr>)> {
        let get = |k: &str| {
            plant
                .get(k)
                .ok_or_else(|| invalid(format!("plant.{k}"), "missing"))
        };
        let matrix = |key: &str, v: &Value, n: Option<usize>| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
            let rows = list(v, &field)?;
            let n = n.unwrap_or(rows.len());
            if rows.len() != n {
                return Err(invalid(
                    &field,
                    format!(
                        "has {} rows, the plant order (rows of A) is {n}",
                        rows.len()
                    ),
                ));
            }
            let mut out = Vec::with_capacity(n * n);
            for (i, row) in rows.iter().enumerate() {
                let rf = format!("{field}[{i}]");
                let row = row
                    .as_array()
                    .ok_or_else(|| invalid(&rf, "must be a row (a list of entries)"))?;
                if row.len() != n {
                    return Err(invalid(
                        &rf,
                        format!("has {} entries, {key} must be {n}x{n}", row.len()),
                    ));
                }
                for (j, x) in row.iter().enumerate() {
                    out.push(symbols.entry(x, &format!("{field}[{i}][{j}]"))?);
                }
            }
            Ok(out)
        };
        let f = matrix("A", get("A")?, None)?;
        let n = list(get("A")?, "plant.A")?.len();
        let vector = |key: &str| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
            let l = list(get(key)?, &field)?;
            if l.len() != n {
                return Err(invalid(
                    &field,
                    format!("has {} entries, A is {n}x{n}", l.len()),
                ));
            }
            l.iter()
                .enumerate()
                .map(|(i, x)| symbols.entry(x, &format!("{field}[{i}]")))
                .collect()
        };
        let g = vector("B")?;
        let c = vector("C")?;
        let e = match plant.get("E") {
            Some(v) => Some(matrix("E", v, Some(n))?),
            None => None,
        };
        Ok((n, e, f, g, c))
    }

    #[allow(clippy::type_complexity)]
    fn transfer_function(
        plant: &std::collections::BTreeMap<String, Value>,
        symbols: &Symbols,
    ) -> Result<(usize, Option<Vec<Expr>>, Vec<Expr>, Vec<Expr>, Vec<Expr>)> {
        let coeffs = |key: &str| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
            let v = plant.get(key).ok_or_else(|| invalid(&field, "missing"))?;
            let l = list(v, &field)?;
            l.iter()
                .enumerate()
                .map(|(i, x)| symbols.entry(x, &format!("{field}[{i}]")))
                .collect()
        };
        let den = coeffs("den")?;
        let mut num = coeffs("num")?;
        if den.len() < 2 {
            return Err(invalid(
                "plant.den",
                "needs degree 1 or more (2+ coefficients)",
            ));
        }
        let n = den.len() - 1;
        // Leading literal zeros of the numerator do not raise its degree.
        while num.len() > 1 && num[0].is_zero() {
            num.remove(0);
        }
        if num.is_empty() || num.len() > n {
            return Err(invalid(
                "plant.num",
                format!(
                    "has {} coefficients; a strictly proper plant of order {n} has 1 to {n}",
                    num.len()
                ),
            ));
        }
        let form = match plant.get("form") {
            None => TransferFunction::Controllable,
            Some(v) => match string(v, "plant.form")? {
                "controllable" => TransferFunction::Controllable,
                "observable" => TransferFunction::Observable,
                other => {
                    return Err(invalid(
                        "plant.form",
                        format!(
                            "unknown form \"{}\" (known: controllable, observable)",
                            short_text(other)
                        ),
                    ));
                }
            },
        };
        let zero = Expr::constant(0.0);
        let one = Expr::constant(1.0);
        // β padded to n coefficients, highest power first.
        let mut beta = vec![zero.clone(); n - num.len()];
        beta.extend(num);
        let mut e = vec![zero.clone(); n * n];
        let mut f = vec![zero.clone(); n * n];
        let (g, c) = match form {
            TransferFunction::Controllable => {
                for i in 0..n {
                    e[i * n + i] = if i + 1 == n {
                        den[0].clone()
                    } else {
                        one.clone()
                    };
                    if i + 1 < n {
                        f[i * n + i + 1] = one.clone();
                    }
                }
                for j in 0..n {
                    f[(n - 1) * n + j] = den[n - j].negated();
                }
                let mut g = vec![zero.clone(); n];
                g[n - 1] = one.clone();
                let c: Vec<Expr> = beta.iter().rev().cloned().collect();
                (g, c)
            }
            TransferFunction::Observable => {
                for i in 0..n {
                    e[i * n + i] = den[0].clone();
                    f[i * n] = den[i + 1].negated();
                    if i + 1 < n {
                        f[i * n + i + 1] = den[0].clone();
                    }
                }
                let mut c = vec![zero.clone(); n];
                c[0] = one.clone();
                (beta, c)
            }
        };
        Ok((n, Some(e), f, g, c))
    }

    /// Every entry finite at the nominal parameters, and E invertible there.
    fn check_nominal(&self, nominal: &[f64], tf: bool) -> Result<()> {
        let np = self.params.len();
        let mut slots = vec![0.0; np + self.defs.len()];
        slots[..np].copy_from_slice(nominal);
        for (k, d) in self.defs.iter().enumerate() {
            let v = d.eval_f64(&slots[..np + k]);
            if !v.is_finite() {
                return Err(invalid(
                    format!("plant.define.{}", self.def_names[k]),
                    format!("is {v} at the nominal parameters"),
                ));
            }
            slots[np + k] = v;
        }
        let n = self.n;
        let not_finite =
            |field: String, v: f64| invalid(field, format!("is {v} at the nominal parameters"));
        if tf {
            // The entries are the coefficients themselves.
            let lin = self.linear_at(&slots);
            let ok = lin
                .a
                .iter()
                .chain(&lin.b)
                .chain(&lin.c)
                .all(|x| x.is_finite());
            if !ok {
                return Err(invalid(
                    "plant.den",
                    "a coefficient is not finite, or den[0] is 0, at the nominal parameters",
                ));
            }
            return Ok(());
        }
        for i in 0..n {
            for j in 0..n {
                let v = self.f[i * n + j].eval_f64(&slots);
                if !v.is_finite() {
                    return Err(not_finite(format!("plant.A[{i}][{j}]"), v));
                }
                if let Some(e) = &self.e {
                    let v = e[i * n + j].eval_f64(&slots);
                    if !v.is_finite() {
                        return Err(not_finite(format!("plant.E[{i}][{j}]"), v));
                    }
                }
            }
            let v = self.g[i].eval_f64(&slots);
            if !v.is_finite() {
                return Err(not_finite(format!("plant.B[{i}]"), v));
            }
            let v = self.c[i].eval_f64(&slots);
            if !v.is_finite() {
                return Err(not_finite(format!("plant.C[{i}]"), v));
            }
        }
        let lin = self.linear_at(&slots);
        if lin.a.iter().chain(&lin.b).any(|x| !x.is_finite()) {
            return Err(invalid("plant.E", "is singular at the nominal parameters"));
        }
        Ok(())
    }

    fn parse_nonlinear(
        &self,
        v: &Value,
        symbols: &Symbols,
        np: usize,
        nd: usize,
        nominal: &[f64],
        signal_nl: &[Option<String>],
    ) -> Result<TypedNonlinear> {
        let t = v
            .as_table()
            .ok_or_else(|| invalid("plant.nonlinear", "must be a table"))?;
        check_keys(
            t,
            &[
                "states",
                "derivatives",
                "equilibrium",
                "linear",
                "input",
                "define",
            ],
            "plant.nonlinear",
        )?;
        let get = |k: &str| {
            t.get(k)
                .ok_or_else(|| invalid(format!("plant.nonlinear.{k}"), "missing"))
        };
        let states: Vec<String> = list(get("states")?, "plant.nonlinear.states")?
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let field = format!("plant.nonlinear.states[{i}]");
                let s = string(x, &field)?;
                check_name(s, &field)?;
                if symbols.slot(s).is_some() || s == "u" {
                    return Err(invalid(
                        &field,
                        format!("`{s}` is already a parameter, a definition or the input u"),
                    ));
                }
                Ok(s.to_string())
            })
            .collect::<Result<_>>()?;
        let ns = states.len();
        if ns == 0 {
            return Err(invalid(
                "plant.nonlinear.states",
                "needs at least one state",
            ));
        }
        if symbols.slot("u").is_some() {
            return Err(invalid(
                "plant.parameters.u",
                "`u` is the input of [plant.nonlinear]; rename the parameter",
            ));
        }
        let mut full = Symbols {
            names: symbols.names.clone(),
        };
        full.names.extend(states.iter().cloned());
        full.names.push("u".into());
        let mut nl_defs = Vec::new();
        if let Some(d) = t.get("define") {
            let d = d
                .as_table()
                .ok_or_else(|| invalid("plant.nonlinear.define", "must be a table"))?;
            for (dname, v) in d {
                let field = format!("plant.nonlinear.define.{dname}");
                check_name(dname, &field)?;
                if full.slot(dname).is_some() {
                    return Err(invalid(&field, format!("`{dname}` is already a symbol")));
                }
                nl_defs.push(full.entry(v, &field)?);
                full.names.push(dname.clone());
            }
        }
        let rhs_list = list(get("derivatives")?, "plant.nonlinear.derivatives")?;
        if rhs_list.len() != ns {
            return Err(invalid(
                "plant.nonlinear.derivatives",
                format!("has {} entries, there are {ns} states", rhs_list.len()),
            ));
        }
        let rhs: Vec<Expr> = rhs_list
            .iter()
            .enumerate()
            .map(|(i, x)| full.entry(x, &format!("plant.nonlinear.derivatives[{i}]")))
            .collect::<Result<_>>()?;
        // Equilibrium and input: over the parameters and definitions, at nominal.
        let mut slots = vec![0.0; np + nd];
        slots[..np].copy_from_slice(nominal);
        eval_defs(&self.defs, np, &mut slots);
        let eq_list = list(get("equilibrium")?, "plant.nonlinear.equilibrium")?;
        if eq_list.len() != ns {
            return Err(invalid(
                "plant.nonlinear.equilibrium",
                format!("has {} entries, there are {ns} states", eq_list.len()),
            ));
        }
        let mut equilibrium = Vec::with_capacity(ns);
        for (i, x) in eq_list.iter().enumerate() {
            let field = format!("plant.nonlinear.equilibrium[{i}]");
            let v = symbols.entry(x, &field)?.eval_f64(&slots);
            if !v.is_finite() {
                return Err(invalid(field, format!("is {v} at the nominal parameters")));
            }
            equilibrium.push(v);
        }
        let input = match t.get("input") {
            Some(x) => {
                let v = symbols.entry(x, "plant.nonlinear.input")?.eval_f64(&slots);
                if !v.is_finite() {
                    return Err(invalid(
                        "plant.nonlinear.input",
                        format!("is {v} at the nominal parameters"),
                    ));
                }
                v
            }
            None => 0.0,
        };
        let lin_list = list(get("linear")?, "plant.nonlinear.linear")?;
        if lin_list.len() != self.n {
            return Err(invalid(
                "plant.nonlinear.linear",
                format!(
                    "has {} entries, the linear model has {} states",
                    lin_list.len(),
                    self.n
                ),
            ));
        }
        let linear: Vec<usize> = lin_list
            .iter()
            .enumerate()
            .map(|(i, x)| {
                let field = format!("plant.nonlinear.linear[{i}]");
                let s = string(x, &field)?;
                states.iter().position(|n| n == s).ok_or_else(|| {
                    invalid(
                        field,
                        format!(
                            "`{}` is not a nonlinear state ({})",
                            short_text(s),
                            short_list(&states)
                        ),
                    )
                })
            })
            .collect::<Result<_>>()?;
        let mut signal_exprs = Vec::new();
        for (i, (sig, text)) in self.signals.iter().zip(signal_nl).enumerate() {
            let field = format!("plant.signals[{i}].nonlinear");
            signal_exprs.push(match text {
                Some(s) => Some(full.parse(s, &field)?),
                None if matches!(sig.source, SignalSource::Integral(_)) => {
                    return Err(invalid(
                        field,
                        "an integral signal needs its expression of the nonlinear state",
                    ));
                }
                None => None,
            });
        }
        let c_nominal = {
            let mut s = vec![0.0; np + nd];
            s[..np].copy_from_slice(nominal);
            eval_defs(&self.defs, np, &mut s);
            self.linear_at(&s).c
        };
        let slots_total = np + nd + ns + 1 + nl_defs.len();
        Ok(TypedNonlinear {
            slots: slots_total,
            first_state: np + nd,
            nl_defs,
            defs: self.defs.clone(),
            np,
            rhs,
            equilibrium,
            linear,
            input,
            signal_exprs,
            signal_sources: self.signals.iter().map(|s| s.source).collect(),
            c_nominal,
            nominal: nominal.to_vec(),
        })
    }

    /// The linear model from the slot values (parameters, then definitions).
    fn linear_at(&self, slots: &[f64]) -> StateSpace {
        let n = self.n;
        let f: Vec<f64> = self.f.iter().map(|x| x.eval_f64(slots)).collect();
        let g: Vec<f64> = self.g.iter().map(|x| x.eval_f64(slots)).collect();
        let c: Vec<f64> = self.c.iter().map(|x| x.eval_f64(slots)).collect();
        let Some(e) = &self.e else {
            return self.model(f, g, c);
        };
        // A = E⁻¹F, b = E⁻¹g in one solve with the n + 1 right-hand sides [F g].
        let mut em = SmallMat::zeros(n);
        let mut rhs = SmallMat::zeros(n);
        for i in 0..n {
            for j in 0..n {
                em.set(i, j, e[i * n + j].eval_f64(slots));
            }
        }
        // SmallMat is square: solve the columns in blocks of n.
        let mut a = vec![f64::NAN; n * n];
        let mut b = vec![f64::NAN; n];
        for i in 0..n {
            for j in 0..n {
                rhs.set(i, j, f[i * n + j]);
            }
        }
        if let Some(x) = solve(&em, &rhs) {
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] = x.get(i, j);
                }
            }
        }
        let mut rb = SmallMat::zeros(n);
        for i in 0..n {
            rb.set(i, 0, g[i]);
        }
        if let Some(x) = solve(&em, &rb) {
            for i in 0..n {
                b[i] = x.get(i, 0);
            }
        }
        self.model(a, b, c)
    }

    /// The linear model of matrices A, b and c, with the plant's labels.
    fn model(&self, a: Vec<f64>, b: Vec<f64>, c: Vec<f64>) -> StateSpace {
        StateSpace::new(self.n, 1, 1, a, b, c, vec![0.0]).with_labels(
            self.states.clone(),
            Cow::Borrowed(&TYPED_INPUT[..]),
            Cow::Borrowed(&TYPED_OUTPUT[..]),
        )
    }

    fn slots<T: Scalar>(&self, p: &[T]) -> Vec<T> {
        let np = self.params.len();
        let mut slots = vec![T::from_f64(0.0); np + self.defs.len()];
        slots[..np].copy_from_slice(&p[..np]);
        eval_defs(&self.defs, np, &mut slots);
        slots
    }

    /// E⁻¹ d at `slots` (d itself when E = I).
    fn disturbance_column(&self, column: &[Expr], slots: &[f64]) -> Vec<f64> {
        let n = self.n;
        let d: Vec<f64> = column.iter().map(|x| x.eval_f64(slots)).collect();
        let Some(e) = &self.e else {
            return d;
        };
        let mut em = SmallMat::zeros(n);
        let mut rhs = SmallMat::zeros(n);
        for i in 0..n {
            for j in 0..n {
                em.set(i, j, e[i * n + j].eval_f64(slots));
            }
            rhs.set(i, 0, d[i]);
        }
        match solve(&em, &rhs) {
            Some(x) => (0..n).map(|i| x.get(i, 0)).collect(),
            None => vec![f64::NAN; n],
        }
    }

    /// Gains given in the file (`plant.gains`).
    pub fn gains(&self) -> Option<&[f64]> {
        self.gains.as_deref()
    }
}

impl Plant for TypedPlant {
    fn name(&self) -> &str {
        &self.name
    }
    fn parameters(&self) -> &[ParamSpec] {
        &self.params
    }
    fn order(&self) -> usize {
        self.n
    }
    fn linearize(&self, p: &Params) -> StateSpace {
        self.linear_at(&self.slots(p.as_slice()))
    }
    /// E, F, g and c of the file, each entry evaluated over the affine parameters (E = I
    /// when the file gives none).
    fn descriptor_affine(&self, p: &[Affine]) -> Option<DescriptorModel> {
        if p.len() != self.params.len() {
            return None;
        }
        let slots = self.slots(p);
        let n = self.n;
        let ev = |v: &[Expr]| -> Vec<Affine> { v.iter().map(|x| x.eval(&slots)).collect() };
        let e = match &self.e {
            Some(e) => ev(e),
            None => (0..n * n)
                .map(|k| Affine::constant(if k / n == k % n { 1.0 } else { 0.0 }))
                .collect(),
        };
        Some(DescriptorModel {
            n,
            e,
            f: ev(&self.f),
            g: ev(&self.g),
            c: ev(&self.c),
        })
    }
    fn signals(&self) -> &[Signal] {
        &self.signals
    }
    fn nonlinear(&self) -> Option<&dyn NonlinearPlant> {
        self.nonlinear.as_ref().map(|x| x as &dyn NonlinearPlant)
    }
    fn limits(&self) -> Limits {
        self.limits
    }
    fn measured(&self) -> Option<&[usize]> {
        self.measured.as_deref()
    }
    fn disturbance(&self, p: &Params) -> Option<Disturbance> {
        let d = self.disturbance.as_ref()?;
        Some(Disturbance {
            column: self.disturbance_column(&d.column, &self.slots(p.as_slice())),
            signal: d.signal,
            magnitude: d.magnitude,
            band: d.band,
        })
    }
    fn default_gains(&self, _r: usize) -> Option<Vec<f64>> {
        self.gains.clone()
    }
    fn singularity(&self, p: &Params) -> Option<String> {
        let e = self.e.as_ref()?;
        let slots = self.slots(p.as_slice());
        let n = self.n;
        let m = nalgebra::DMatrix::from_fn(n, n, |i, j| e[i * n + j].eval_f64(&slots));
        let det = m.determinant();
        if det != 0.0 && det.is_finite() {
            return None;
        }
        Some(if self.from_transfer_function {
            "the denominator's leading coefficient (plant.den[0]) is 0 there".to_string()
        } else {
            "the descriptor matrix E (plant.E) is singular there".to_string()
        })
    }
}

/// Most slots evaluated on the stack in the nonlinear right-hand side.
const NL_STACK: usize = 64;

impl TypedNonlinear {
    /// Fill the slots (parameters, definitions, state, u, nonlinear definitions) and call `f`
    /// with them and a scratch stack for further expressions.
    fn with_slots<R>(
        &self,
        p: &[f64],
        s: &[f64],
        u: f64,
        f: impl FnOnce(&[f64], &mut [f64]) -> R,
    ) -> R {
        let mut buf = [0.0f64; NL_STACK];
        let mut heap;
        let slots: &mut [f64] = if self.slots <= NL_STACK {
            &mut buf[..self.slots]
        } else {
            heap = vec![0.0; self.slots];
            &mut heap
        };
        slots[..self.np].copy_from_slice(&p[..self.np]);
        let mut stack = [0.0f64; NL_STACK];
        for (k, d) in self.defs.iter().enumerate() {
            slots[self.np + k] = d.eval_f64_in(&slots[..self.np + k], &mut stack);
        }
        let ns = self.equilibrium.len();
        slots[self.first_state..self.first_state + ns].copy_from_slice(&s[..ns]);
        slots[self.first_state + ns] = u;
        let base = self.first_state + ns + 1;
        for (k, d) in self.nl_defs.iter().enumerate() {
            slots[base + k] = d.eval_f64_in(&slots[..base + k], &mut stack);
        }
        f(slots, &mut stack)
    }
}

impl NonlinearPlant for TypedNonlinear {
    fn dim(&self) -> usize {
        self.equilibrium.len()
    }
    fn rhs(&self, p: &[f64], s: &[f64], u: f64, ds: &mut [f64]) {
        self.with_slots(p, s, self.input + u, |slots, stack| {
            for (d, e) in ds.iter_mut().zip(&self.rhs) {
                *d = e.eval_f64_in(slots, stack);
            }
        });
    }
    fn to_linear(&self, s: &[f64], x: &mut [f64]) {
        for (xi, &j) in x.iter_mut().zip(&self.linear) {
            *xi = s[j] - self.equilibrium[j];
        }
    }
    fn lift_linear(&self, x: &[f64], s: &mut [f64]) {
        s[..self.equilibrium.len()].copy_from_slice(&self.equilibrium);
        for (xi, &j) in x.iter().zip(&self.linear) {
            s[j] = self.equilibrium[j] + xi;
        }
    }
    fn signal_values(&self, s: &[f64], out: &mut [f64]) {
        let mut x = vec![0.0; self.linear.len()];
        self.to_linear(s, &mut x);
        for (k, o) in out.iter_mut().enumerate() {
            *o = match (&self.signal_exprs[k], self.signal_sources[k]) {
                (Some(e), _) => self.with_slots(&self.nominal, s, self.input, |slots, stack| {
                    e.eval_f64_in(slots, stack)
                }),
                (None, SignalSource::State(i)) => x[i],
                (None, SignalSource::Output) => {
                    self.c_nominal.iter().zip(&x).map(|(a, b)| a * b).sum()
                }
                // Rejected when the plant is read.
                (None, SignalSource::Integral(_)) => f64::NAN,
            };
        }
    }
}
