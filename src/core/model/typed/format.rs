//! The TOML of a typed plant as serde-derived structs, read with `serde_path_to_error` so that
//! a value of the wrong type or an unknown key is reported at its path (`plant.A[1][0]`,
//! `plant.signals[0].name`). Every key is optional here: what a plant needs, and every check
//! of names, shapes and expressions, is [`super::TypedPlant::from_config`]'s.
//!
//! The leaves ([`Num`], [`Str`], [`Bool`], [`Entry`], [`Row`]) and the containers ([`List`],
//! [`MatrixRow`], [`Ordered`], the structs of keys) say in their error what they must be
//! (`must be a number`, `must be a list`, …), which [`read`] gives as the reason.

use crate::core::config::limits::short_list;
use crate::core::error::{HipsoError, Result};
use serde::Deserialize;
use serde::de::{self, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use toml::Value;

/// `[plant]` of either model (the keys of the other model are refused before it is read).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlant {
    #[serde(rename = "model")]
    _model: Option<IgnoredAny>,
    pub disturbance: Option<RawDisturbance>,
    pub measured: Option<List<Row>>,
    pub name: Option<Str>,
    pub parameters: Option<Ordered<RawParam>>,
    pub define: Option<Ordered<Entry>>,
    pub states: Option<List<Str>>,
    pub signals: Option<List<RawSignal>>,
    pub limits: Option<RawLimits>,
    pub nonlinear: Option<RawNonlinear>,
    pub gains: Option<List<Num>>,
    #[serde(rename = "A")]
    pub a: Option<List<MatrixRow>>,
    #[serde(rename = "B")]
    pub b: Option<List<Entry>>,
    #[serde(rename = "C")]
    pub c: Option<List<Entry>>,
    #[serde(rename = "E")]
    pub e: Option<List<MatrixRow>>,
    pub num: Option<List<Entry>>,
    pub den: Option<List<Entry>>,
    pub form: Option<Str>,
}

/// `plant.parameters.NAME = { value, unit, domain, description }`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawParamTable {
    /// Checked only where `[nominal]` does not override it.
    pub value: Option<Value>,
    pub unit: Option<Str>,
    pub domain: Option<Str>,
    pub description: Option<Str>,
}

/// `plant.parameters.NAME`: a table, or the nominal value itself (checked only where
/// `[nominal]` does not override it).
pub(super) enum RawParam {
    Table(RawParamTable),
    Value(Value),
}

/// `plant.signals[i] = { name, unit, row, integral, nonlinear }`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawSignal {
    pub name: Option<Str>,
    pub unit: Option<Str>,
    pub row: Option<Row>,
    pub integral: Option<Bool>,
    pub nonlinear: Option<Str>,
}

/// `[plant.limits]`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawLimits {
    /// `umax` or `[lo, hi]`.
    pub input: Option<Value>,
    pub state: Option<RawStateBound>,
}

/// `plant.limits.state = { row, max }`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawStateBound {
    pub row: Option<Row>,
    pub max: Option<Num>,
}

/// `[plant.disturbance]`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawDisturbance {
    pub input: Option<List<Entry>>,
    pub signal: Option<Str>,
    pub magnitude: Option<Num>,
    pub band: Option<Num>,
}

/// `[plant.nonlinear]`.
#[derive(Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub(super) struct RawNonlinear {
    pub states: Option<List<Str>>,
    pub derivatives: Option<List<Entry>>,
    pub equilibrium: Option<List<Entry>>,
    pub linear: Option<List<Str>>,
    pub input: Option<Entry>,
    pub define: Option<Ordered<Entry>>,
}

/// A struct of keys (derived with `remote = "Self"`) read from a table only: serde's derive
/// would also take an array of its values in order. `$must` says what the value must be.
macro_rules! table {
    ($t:ident, $must:literal) => {
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $t;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        f.write_str($must)
                    }
                    fn visit_map<A: MapAccess<'de>>(
                        self,
                        map: A,
                    ) -> std::result::Result<$t, A::Error> {
                        $t::deserialize(de::value::MapAccessDeserializer::new(map))
                    }
                }
                d.deserialize_any(V)
            }
        }
    };
}

table!(RawParamTable, "must be a table");
table!(RawSignal, "must be a table { name, unit, row }");
table!(RawLimits, "must be a table");
table!(RawStateBound, "must be { row, max }");
table!(RawDisturbance, "must be a table");
table!(RawNonlinear, "must be a table");

/// A finite number (an integer or a float).
pub(super) struct Num(pub f64);

pub(super) struct Str(pub String);

pub(super) struct Bool(pub bool);

/// An entry of a matrix or a coefficient: a finite number or an expression string.
pub(super) enum Entry {
    Number(f64),
    Text(String),
}

/// A state named by its index, its name (or "output"); anything else is refused with the
/// plant's order, once it is known.
pub(super) enum Row {
    Index(i64),
    Name(String),
    Other,
}

/// The number `v` is, or why not.
pub(super) fn number_of(v: &Value) -> std::result::Result<f64, String> {
    let x = match v {
        Value::Integer(i) => *i as f64,
        Value::Float(x) => *x,
        _ => return Err("must be a number".into()),
    };
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("must be finite, got {x}"))
    }
}

impl Entry {
    pub(super) fn of(v: &Value) -> std::result::Result<Self, String> {
        match v {
            Value::Integer(i) => Ok(Entry::Number(*i as f64)),
            Value::Float(x) if x.is_finite() => Ok(Entry::Number(*x)),
            Value::Float(x) => Err(format!("must be finite, got {x}")),
            Value::String(s) => Ok(Entry::Text(s.clone())),
            _ => Err("must be a number or an expression string".into()),
        }
    }
}

/// A leaf read as a [`Value`], then classified by `f` (whose error is the reason).
macro_rules! leaf {
    ($t:ty, |$v:ident| $body:expr) => {
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                let $v = Value::deserialize(d)?;
                let out: std::result::Result<Self, String> = $body;
                out.map_err(de::Error::custom)
            }
        }
    };
}

leaf!(Num, |v| number_of(&v).map(Num));
leaf!(Str, |v| match v {
    Value::String(s) => Ok(Str(s)),
    _ => Err("must be a string".into()),
});
leaf!(Bool, |v| v
    .as_bool()
    .map(Bool)
    .ok_or("must be true or false".into()));
leaf!(Entry, |v| Entry::of(&v));
leaf!(Row, |v| Ok(match v {
    Value::Integer(i) => Row::Index(i),
    Value::String(s) => Row::Name(s),
    _ => Row::Other,
}));

/// A list of `T` ("must be a list" when the value is not one).
pub(super) struct List<T>(pub Vec<T>);

/// A row of a matrix: a list of entries.
pub(super) struct MatrixRow(pub Vec<Entry>);

struct SeqVisitor<T>(&'static str, PhantomData<T>);

impl<'de, T: Deserialize<'de>> Visitor<'de> for SeqVisitor<T> {
    type Value = Vec<T>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.0)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<Vec<T>, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1024));
        while let Some(x) = seq.next_element()? {
            out.push(x);
        }
        Ok(out)
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for List<T> {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_seq(SeqVisitor("must be a list", PhantomData))
            .map(List)
    }
}

impl<'de> Deserialize<'de> for MatrixRow {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_seq(SeqVisitor("must be a row (a list of entries)", PhantomData))
            .map(MatrixRow)
    }
}

/// A table whose keys are names, in file order.
pub(super) struct Ordered<T>(pub Vec<(String, T)>);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Ordered<T> {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for V<T> {
            type Value = Vec<(String, T)>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("must be a table")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(entry) = map.next_entry()? {
                    out.push(entry);
                }
                Ok(out)
            }
        }
        d.deserialize_map(V(PhantomData)).map(Ordered)
    }
}

impl<'de> Deserialize<'de> for RawParam {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawParam;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("must be a number")
            }
            fn visit_map<A: MapAccess<'de>>(
                self,
                map: A,
            ) -> std::result::Result<RawParam, A::Error> {
                RawParamTable::deserialize(de::value::MapAccessDeserializer::new(map))
                    .map(RawParam::Table)
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                seq: A,
            ) -> std::result::Result<RawParam, A::Error> {
                Value::deserialize(de::value::SeqAccessDeserializer::new(seq)).map(RawParam::Value)
            }
            fn visit_bool<E>(self, v: bool) -> std::result::Result<RawParam, E> {
                Ok(RawParam::Value(Value::Boolean(v)))
            }
            fn visit_i64<E>(self, v: i64) -> std::result::Result<RawParam, E> {
                Ok(RawParam::Value(Value::Integer(v)))
            }
            fn visit_f64<E>(self, v: f64) -> std::result::Result<RawParam, E> {
                Ok(RawParam::Value(Value::Float(v)))
            }
            fn visit_str<E>(self, v: &str) -> std::result::Result<RawParam, E> {
                Ok(RawParam::Value(Value::String(v.to_string())))
            }
        }
        d.deserialize_any(V)
    }
}

/// `[plant]` read into [`RawPlant`]; an error names the key (`plant.A[1][0]`) and says what
/// the value must be.
pub(super) fn read(plant: &BTreeMap<String, Value>) -> Result<RawPlant> {
    let table: toml::Table = plant.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." {
            "plant".to_string()
        } else {
            format!("plant.{path}")
        };
        HipsoError::invalid(field, reason(e.inner().message()))
    })
}

/// The reason of a serde message: ours as given; for a value of the wrong type, what it must
/// be (the visitor's or the struct's `expecting`); for an unknown key (whose path the key
/// ends), the known keys.
fn reason(msg: &str) -> String {
    if let Some(rest) = msg.strip_prefix("unknown field ") {
        let known = rest.rsplit_once(", expected ").map_or("", |(_, k)| k);
        let names: Vec<&str> = known
            .trim_start_matches("one of ")
            .split(", ")
            .flat_map(|s| s.split(" or "))
            .map(|s| s.trim_matches('`'))
            .collect();
        return format!("unknown key (known: {})", short_list(&names));
    }
    if (msg.starts_with("invalid type: ") || msg.starts_with("invalid value: "))
        && let Some((_, expected)) = msg.rsplit_once(", expected ")
    {
        return expected.to_string();
    }
    msg.to_string()
}
