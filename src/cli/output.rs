//! Shared output helpers: JSON on stdout, named-parameter objects, number formatting.

use super::{CliError, CliResult};
use serde_json::{Map, Value, json};

pub fn print_json(v: &Value) -> CliResult<()> {
    let s = serde_json::to_string_pretty(v).map_err(|e| CliError::Write {
        path: "stdout".into(),
        source: std::io::Error::other(e),
    })?;
    println!("{s}");
    Ok(())
}

/// A JSON number, or null for NaN/±∞ (JSON has no such numbers).
pub fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

pub fn nums(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|&x| num(x)).collect())
}

/// `{name: value}` for uncertainty coordinates.
pub fn named(names: &[&str], q: &[f64]) -> Value {
    let mut m = Map::new();
    for (n, v) in names.iter().zip(q) {
        m.insert((*n).to_string(), num(*v));
    }
    Value::Object(m)
}

pub fn fmt_gains(xs: &[f64]) -> String {
    xs.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(",")
}
