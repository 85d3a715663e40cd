//! Shared output helpers: JSON on stdout, named-parameter objects, number formatting.

use super::{CliError, CliResult};
use crate::core::verify::certify::Certificate;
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

/// `name=value, …` for uncertainty coordinates in text output.
pub fn fmt_q(names: &[&str], q: &[f64]) -> String {
    names
        .iter()
        .zip(q)
        .map(|(n, v)| format!("{n}={v:.4e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The certificate as the JSON object shared by `certify` and `design --certify`.
pub fn certificate_json(names: &[&str], c: &Certificate) -> Value {
    json!({
        "verdict": c.verdict.as_str(),
        "certified_fraction": num(c.certified_fraction),
        "boxes": c.boxes,
        "certified_boxes": c.certified_boxes,
        "boxes_left": c.undecided.len(),
        "counterexample_q": c.counterexample.as_ref().map(|x| named(names, &x.q)),
        "counterexample_max_real_part": c.counterexample.as_ref().map(|x| num(x.max_real_part)),
        "counterexample_proven": c.counterexample.as_ref().map(|x| x.proven),
        "max_level": c.max_level,
        "points_checked": c.points_checked,
        "elapsed_s": c.elapsed_s,
    })
}
