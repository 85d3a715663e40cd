//! Shared output helpers: JSON on stdout, named-parameter objects, number formatting.

use super::{CliError, CliResult};
use crate::core::verify::certify::Certificate;
use serde_json::{Map, Value, json};
use std::io::Write;

/// Append a line to a text report (a `String`); the report goes to stdout through [`emit`].
macro_rules! outln {
    ($o:expr) => {
        $o.push('\n')
    };
    ($o:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        // Writing to a String cannot fail.
        let _ = writeln!($o, $($arg)*);
    }};
}
pub(crate) use outln;

/// A failed write to stdout: a closed pipe ends the program quietly (exit 0), any other
/// error is reported (exit 1).
fn stdout_error(e: std::io::Error) -> CliError {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        CliError::ClosedPipe
    } else {
        CliError::Stdout(e)
    }
}

/// Write a text report to stdout, flushed and checked.
pub fn emit(text: &str) -> CliResult<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(stdout_error)
}

/// Write a JSON value to stdout (pretty, one trailing newline), streamed, flushed and checked.
pub fn print_json(v: &Value) -> CliResult<()> {
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    serde_json::to_writer_pretty(&mut out, v)
        .map_err(std::io::Error::from)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(stdout_error)
}

/// A JSON number. JSON has no infinities: ±∞ is written as the string `"inf"` or `"-inf"`
/// (Python's `float()` reads both), and NaN, a number that was not computed, as null. The
/// README ("JSON") gives the rule and what each infinity means.
pub fn num(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else if x == f64::INFINITY {
        Value::String("inf".into())
    } else if x == f64::NEG_INFINITY {
        Value::String("-inf".into())
    } else {
        Value::Null
    }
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
