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
use format::{
    Bool, Entry, List, MatrixRow, Num, Ordered, RawDisturbance, RawNonlinear, RawParam, RawPlant,
    Row, Str, number_of,
};
use std::borrow::Cow;
use toml::Value;

mod format;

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
        self.expr(&Entry::of(v).map_err(|why| invalid(field, why))?, field)
    }

    /// An entry of the file, its expression parsed.
    fn expr(&self, x: &Entry, field: &str) -> Result<Expr> {
        match x {
            Entry::Number(x) => Ok(Expr::constant(*x)),
            Entry::Text(s) => self.parse(s, field),
        }
    }

    /// The entries of a list, each parsed (`field[i]`).
    fn exprs(&self, l: &[Entry], field: &str) -> Result<Vec<Expr>> {
        l.iter()
            .enumerate()
            .map(|(i, x)| self.expr(x, &format!("{field}[{i}]")))
            .collect()
    }
}

/// `[plant.disturbance]`: `input` (one entry per state: numbers or expressions, as `B`),
/// `signal` ("impulse", the default, or "step"), `magnitude` (default 1) and `band` (the
/// |y| the response must settle within; required).
fn parse_disturbance(t: &RawDisturbance, symbols: &Symbols, n: usize) -> Result<TypedDisturbance> {
    let List(l) = t.input.as_ref().ok_or_else(|| {
        invalid(
            "plant.disturbance.input",
            "missing: the disturbance's column, one entry per state",
        )
    })?;
    if l.len() != n {
        return Err(invalid(
            "plant.disturbance.input",
            format!("has {} entries, the plant has {n} states", l.len()),
        ));
    }
    let column = symbols.exprs(l, "plant.disturbance.input")?;
    let signal = match t.signal.as_ref().map(|s| s.0.as_str()) {
        None | Some("impulse") => DisturbanceSignal::Impulse,
        Some("step") => DisturbanceSignal::Step,
        Some(other) => {
            return Err(invalid(
                "plant.disturbance.signal",
                format!(
                    "\"{}\" is neither \"impulse\" nor \"step\"",
                    short_text(other)
                ),
            ));
        }
    };
    let magnitude = t.magnitude.as_ref().map_or(1.0, |m| m.0);
    let Num(band) = t.band.as_ref().ok_or_else(|| {
        invalid(
            "plant.disturbance.band",
            "missing: the |y| the response must settle within",
        )
    })?;
    if *band <= 0.0 {
        return Err(invalid("plant.disturbance.band", "must be positive"));
    }
    Ok(TypedDisturbance {
        column,
        signal,
        magnitude,
        band: *band,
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

fn number(v: &Value, field: &str) -> Result<f64> {
    number_of(v).map_err(|why| invalid(field, why))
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

/// E, F, g and c of the file (E None for the identity) and the order n.
type LinearExprs = (usize, Option<Vec<Expr>>, Vec<Expr>, Vec<Expr>, Vec<Expr>);

impl TypedPlant {
    /// The plant of `[plant]`, checked: every key, name, shape and expression, and every
    /// entry finite at the nominal parameters (`[nominal]` over `[plant.parameters]`).
    pub fn from_config(config: &Config) -> Result<Self> {
        let model = config
            .plant
            .get("model")
            .and_then(|v| v.as_str())
            .unwrap_or("");
        let tf = model == "transfer-function";
        // The keys a model takes depend on `model`: checked first, then every value's type.
        let mut known: Vec<&str> = COMMON_KEYS.to_vec();
        known.extend(if tf {
            &TRANSFER_FUNCTION_KEYS[..]
        } else {
            &STATE_SPACE_KEYS[..]
        });
        for k in config.plant.keys() {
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
        let plant = format::read(&config.plant)?;
        let name = match &plant.name {
            Some(Str(s)) => s.clone(),
            None => model.to_string(),
        };

        // Parameters, in file order.
        let Some(Ordered(table)) = &plant.parameters else {
            return Err(invalid(
                "plant.parameters",
                "missing: a typed plant needs at least one parameter",
            ));
        };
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
            if let RawParam::Table(t) = v {
                if let Some(Str(u)) = &t.unit {
                    spec.unit = Cow::Owned(u.clone());
                }
                if let Some(Str(d)) = &t.description {
                    spec.description = Cow::Owned(d.clone());
                }
                if let Some(Str(d)) = &t.domain {
                    spec.domain = match d.as_str() {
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
            let value = match (config.nominal.get(pname.as_str()), v) {
                (Some(x), _) => *x,
                (None, RawParam::Value(x)) => number(x, &field)?,
                (None, RawParam::Table(t)) => match &t.value {
                    Some(x) => number(x, &format!("{field}.value"))?,
                    None => return Err(invalid(field, "needs `value`")),
                },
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
        for (dname, v) in plant.define.iter().flat_map(|d| &d.0) {
            let field = format!("plant.define.{dname}");
            check_name(dname, &field)?;
            if symbols.slot(dname).is_some() {
                return Err(invalid(&field, format!("`{dname}` is already a parameter")));
            }
            defs.push(symbols.expr(v, &field)?);
            symbols.names.push(dname.clone());
        }
        let nd = defs.len();

        // The linear model.
        let (n, e, f, g, c) = if tf {
            Self::transfer_function(&plant, &symbols)?
        } else {
            Self::state_space(&plant, &symbols)?
        };
        if n == 0 || n > MAX_DIM {
            return Err(invalid(
                if tf { "plant.den" } else { "plant.A" },
                format!("the plant order must lie in 1..={MAX_DIM}, got {n}"),
            ));
        }
        let state_names: Vec<String> = match &plant.states {
            Some(List(l)) => {
                if l.len() != n {
                    return Err(invalid(
                        "plant.states",
                        format!("has {} names, the plant order is {n}", l.len()),
                    ));
                }
                l.iter().map(|s| s.0.clone()).collect()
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

        let row_of = |v: &Row, field: &str| -> Result<SignalSource> {
            match v {
                Row::Index(i) if *i >= 0 && (*i as usize) < n => {
                    Ok(SignalSource::State(*i as usize))
                }
                Row::Name(s) if s == "output" => Ok(SignalSource::Output),
                Row::Name(s) => state_names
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
        match &plant.signals {
            Some(List(l)) => {
                for (i, t) in l.iter().enumerate() {
                    let field = format!("plant.signals[{i}]");
                    let Some(Str(sname)) = &t.name else {
                        return Err(invalid(format!("{field}.name"), "missing"));
                    };
                    let unit = t.unit.as_ref().map_or(String::new(), |u| u.0.clone());
                    let row = t
                        .row
                        .as_ref()
                        .ok_or_else(|| invalid(format!("{field}.row"), "missing"))?;
                    let mut source = row_of(row, &format!("{field}.row"))?;
                    if let Some(Bool(true)) = t.integral {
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
                    signal_nl.push(t.nonlinear.as_ref().map(|s| s.0.clone()));
                    out.signals.push(Signal {
                        name: Cow::Owned(sname.clone()),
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
        if let Some(t) = &plant.limits {
            if let Some(u) = &t.input {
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
            if let Some(st) = &t.state {
                let row = st
                    .row
                    .as_ref()
                    .ok_or_else(|| invalid("plant.limits.state.row", "missing"))?;
                let SignalSource::State(index) = row_of(row, "plant.limits.state.row")? else {
                    return Err(invalid("plant.limits.state.row", "must name a state"));
                };
                let Some(Num(max)) = st.max else {
                    return Err(invalid("plant.limits.state.max", "missing"));
                };
                if max <= 0.0 {
                    return Err(invalid("plant.limits.state.max", "must be positive"));
                }
                out.limits.state = Some(StateBound { index, max });
            }
        }

        if let Some(List(l)) = &plant.measured {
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

        if let Some(d) = &plant.disturbance {
            out.disturbance = Some(parse_disturbance(d, &symbols, out.n)?);
        }

        if let Some(List(l)) = &plant.gains {
            out.gains = Some(l.iter().map(|x| x.0).collect());
        }

        if let Some(t) = &plant.nonlinear {
            out.nonlinear = Some(out.parse_nonlinear(t, &symbols, np, nd, &nominal, &signal_nl)?);
        } else if let Some(i) = signal_nl.iter().position(Option::is_some) {
            return Err(invalid(
                format!("plant.signals[{i}].nonlinear"),
                "needs [plant.nonlinear]",
            ));
        }
        Ok(out)
    }

    fn state_space(plant: &RawPlant, symbols: &Symbols) -> Result<LinearExprs> {
        let matrix = |key: &str, rows: &[MatrixRow], n: usize| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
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
            for (i, MatrixRow(row)) in rows.iter().enumerate() {
                let rf = format!("{field}[{i}]");
                if row.len() != n {
                    return Err(invalid(
                        &rf,
                        format!("has {} entries, {key} must be {n}x{n}", row.len()),
                    ));
                }
                out.extend(symbols.exprs(row, &rf)?);
            }
            Ok(out)
        };
        let Some(List(a)) = &plant.a else {
            return Err(invalid("plant.A", "missing"));
        };
        let n = a.len();
        let f = matrix("A", a, n)?;
        let vector = |key: &str, v: &Option<List<Entry>>| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
            let Some(List(l)) = v else {
                return Err(invalid(field, "missing"));
            };
            if l.len() != n {
                return Err(invalid(
                    &field,
                    format!("has {} entries, A is {n}x{n}", l.len()),
                ));
            }
            symbols.exprs(l, &field)
        };
        let g = vector("B", &plant.b)?;
        let c = vector("C", &plant.c)?;
        let e = match &plant.e {
            Some(List(rows)) => Some(matrix("E", rows, n)?),
            None => None,
        };
        Ok((n, e, f, g, c))
    }

    fn transfer_function(plant: &RawPlant, symbols: &Symbols) -> Result<LinearExprs> {
        let coeffs = |key: &str, v: &Option<List<Entry>>| -> Result<Vec<Expr>> {
            let field = format!("plant.{key}");
            let Some(List(l)) = v else {
                return Err(invalid(field, "missing"));
            };
            symbols.exprs(l, &field)
        };
        let den = coeffs("den", &plant.den)?;
        let mut num = coeffs("num", &plant.num)?;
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
        let form = match plant.form.as_ref().map(|s| s.0.as_str()) {
            None | Some("controllable") => TransferFunction::Controllable,
            Some("observable") => TransferFunction::Observable,
            Some(other) => {
                return Err(invalid(
                    "plant.form",
                    format!(
                        "unknown form \"{}\" (known: controllable, observable)",
                        short_text(other)
                    ),
                ));
            }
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
        t: &RawNonlinear,
        symbols: &Symbols,
        np: usize,
        nd: usize,
        nominal: &[f64],
        signal_nl: &[Option<String>],
    ) -> Result<TypedNonlinear> {
        fn get<'a, T>(v: &'a Option<List<T>>, k: &str) -> Result<&'a [T]> {
            match v {
                Some(List(l)) => Ok(l),
                None => Err(invalid(format!("plant.nonlinear.{k}"), "missing")),
            }
        }
        let states: Vec<String> = get(&t.states, "states")?
            .iter()
            .enumerate()
            .map(|(i, Str(s))| {
                let field = format!("plant.nonlinear.states[{i}]");
                check_name(s, &field)?;
                if symbols.slot(s).is_some() || s == "u" {
                    return Err(invalid(
                        &field,
                        format!("`{s}` is already a parameter, a definition or the input u"),
                    ));
                }
                Ok(s.clone())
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
        for (dname, v) in t.define.iter().flat_map(|d| &d.0) {
            let field = format!("plant.nonlinear.define.{dname}");
            check_name(dname, &field)?;
            if full.slot(dname).is_some() {
                return Err(invalid(&field, format!("`{dname}` is already a symbol")));
            }
            nl_defs.push(full.expr(v, &field)?);
            full.names.push(dname.clone());
        }
        let rhs_list = get(&t.derivatives, "derivatives")?;
        if rhs_list.len() != ns {
            return Err(invalid(
                "plant.nonlinear.derivatives",
                format!("has {} entries, there are {ns} states", rhs_list.len()),
            ));
        }
        let rhs = full.exprs(rhs_list, "plant.nonlinear.derivatives")?;
        // Equilibrium and input: over the parameters and definitions, at nominal.
        let mut slots = vec![0.0; np + nd];
        slots[..np].copy_from_slice(nominal);
        eval_defs(&self.defs, np, &mut slots);
        let at_nominal = |x: &Entry, field: &str| -> Result<f64> {
            let v = symbols.expr(x, field)?.eval_f64(&slots);
            if v.is_finite() {
                Ok(v)
            } else {
                Err(invalid(field, format!("is {v} at the nominal parameters")))
            }
        };
        let eq_list = get(&t.equilibrium, "equilibrium")?;
        if eq_list.len() != ns {
            return Err(invalid(
                "plant.nonlinear.equilibrium",
                format!("has {} entries, there are {ns} states", eq_list.len()),
            ));
        }
        let equilibrium = eq_list
            .iter()
            .enumerate()
            .map(|(i, x)| at_nominal(x, &format!("plant.nonlinear.equilibrium[{i}]")))
            .collect::<Result<Vec<f64>>>()?;
        let input = match &t.input {
            Some(x) => at_nominal(x, "plant.nonlinear.input")?,
            None => 0.0,
        };
        let lin_list = get(&t.linear, "linear")?;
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
            .map(|(i, Str(s))| {
                states.iter().position(|n| n == s).ok_or_else(|| {
                    invalid(
                        format!("plant.nonlinear.linear[{i}]"),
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

#[cfg(test)]
mod tests {
    use super::*;

    const SPRING: &str = r#"
[plant]
model = "state-space"
A = [[0, 1], ["-k/m", "-c/m"]]
B = [0, "1/m"]
C = [1, 0]
[plant.parameters]
k = 2.0
m = { value = 1.0, unit = "kg" }
c = 0.5
[reference]
d = [0.0]
x0 = [1.0]
"#;

    /// `SPRING` with `extra` added to `[plant]` (before its parameters).
    fn read(extra: &str) -> Result<TypedPlant> {
        let text = SPRING.replace("C = [1, 0]\n", &format!("C = [1, 0]\n{extra}\n"));
        TypedPlant::from_config(&Config::from_toml_str(&text, "t")?)
    }

    fn refused(extra: &str) -> (String, String) {
        match read(extra) {
            Err(HipsoError::Invalid { field, reason }) => (field, reason),
            Err(e) => panic!("{extra}: another error: {e}"),
            Ok(_) => panic!("{extra}: accepted"),
        }
    }

    #[test]
    fn typed_values_of_the_wrong_shape_are_named_with_what_they_must_be() {
        for (extra, field, reason) in [
            ("name = 3", "plant.name", "must be a string"),
            ("limits = [1]", "plant.limits", "must be a table"),
            (
                "limits = { state = [0, 1] }",
                "plant.limits.state",
                "must be { row, max }",
            ),
            (
                "signals = [[\"y\"]]",
                "plant.signals[0]",
                "must be a table { name, unit, row }",
            ),
            (
                "signals = [{ name = \"y\", row = 0, integral = 1 }]",
                "plant.signals[0].integral",
                "must be true or false",
            ),
            (
                "E = [[1, 0], 3]",
                "plant.E[1]",
                "must be a row (a list of entries)",
            ),
            ("states = \"x\"", "plant.states", "must be a list"),
            (
                "disturbance = { input = [0, true], band = 0.1 }",
                "plant.disturbance.input[1]",
                "must be a number or an expression string",
            ),
            (
                "gains = [1, inf]",
                "plant.gains[1]",
                "must be finite, got inf",
            ),
            (
                "nonlinear = { define = 1 }",
                "plant.nonlinear.define",
                "must be a table",
            ),
        ] {
            assert_eq!(refused(extra), (field.into(), reason.into()), "{extra}");
        }
    }

    #[test]
    fn unknown_keys_are_named_with_the_known_ones() {
        let (field, reason) = refused("limits = { state = { row = 0, max = 1, maxx = 2 } }");
        assert_eq!(field, "plant.limits.state.maxx");
        assert_eq!(reason, "unknown key (known: row, max)");
        let (field, reason) = refused("signals = [{ name = \"y\", row = 0, units = \"m\" }]");
        assert_eq!(field, "plant.signals[0].units");
        assert_eq!(
            reason,
            "unknown key (known: name, unit, row, integral, nonlinear)"
        );
        let (field, reason) = refused("num = [1]");
        assert_eq!(field, "plant.num");
        assert!(
            reason.starts_with("unknown key for model \"state-space\" (known: model,"),
            "{reason}"
        );
        let text = SPRING.replace("unit = \"kg\"", "unit = \"kg\", units = 1");
        match TypedPlant::from_config(&Config::from_toml_str(&text, "t").unwrap()) {
            Err(HipsoError::Invalid { field, reason }) => {
                assert_eq!(field, "plant.parameters.m.units");
                assert_eq!(
                    reason,
                    "unknown key (known: value, unit, domain, description)"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn nominal_overrides_a_parameter_value_that_is_not_a_number() {
        let text = format!(
            "{}\n[nominal]\nc = 0.25\n",
            SPRING.replace("c = 0.5", "c = \"half\"")
        );
        let p = TypedPlant::from_config(&Config::from_toml_str(&text, "t").unwrap()).unwrap();
        assert_eq!(
            p.linearize(&Params::new(vec![2.0, 1.0, 0.25])).a,
            vec![0.0, 1.0, -2.0, -0.25]
        );
        let text = SPRING.replace("c = 0.5", "c = \"half\"");
        match TypedPlant::from_config(&Config::from_toml_str(&text, "t").unwrap()) {
            Err(HipsoError::Invalid { field, reason }) => {
                assert_eq!(
                    (field.as_str(), reason.as_str()),
                    ("plant.parameters.c", "must be a number")
                );
            }
            other => panic!("{other:?}"),
        }
    }
}
