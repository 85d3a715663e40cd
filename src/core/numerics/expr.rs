//! Arithmetic expressions over named symbols, parsed once and evaluated over any number type
//! that implements [`Scalar`]: `f64` for the design and the simulations, [`Interval`] and
//! [`Affine`] for the certificate. A plant written in the configuration (`"-k/m1"`,
//! `"4*beta*Kq/Vt"`, `"g*L*m2^2/(I2 + L^2*m2)"`) is a matrix of these.
//!
//! Hand-written: no crate evaluates one expression tree over user-defined number types (the
//! expression crates evaluate to `f64` only), and the grammar is small enough to read whole:
//!
//! ```text
//! sum     = product (("+" | "-") product)*
//! product = unary (("*" | "/") unary)*
//! unary   = ("-" | "+") unary | power
//! power   = atom ("^" unary)?          right-associative; -x^2 is -(x^2)
//! atom    = number | name | name "(" sum ")" | "(" sum ")"
//! number  = digits ["." digits] [("e" | "E") ["+" | "-"] digits]   (or "." digits ...)
//! ```
//!
//! Functions: `sqrt`, `exp`, `sin`, `cos`. The name `pi` is π unless a symbol of that name is
//! given. An exponent must be a constant integer (`x^2`, `x^-1`, `x^(2*3)`); a root is `sqrt`.
//!
//! The parse is compiled to a postfix program ([`Expr`]), so evaluation is a loop over a small
//! stack with no allocation on the `f64` path. Every error carries the 1-based column in the
//! expression where it was found ([`ExprError`]).
//!
//! Soundness over [`Interval`] and [`Affine`]: each operation is an inclusion (see
//! [`crate::core::numerics::interval`]), so the value of the program over enclosures of the
//! symbols encloses its exact real value at every point they stand for. Numeric literals are
//! the floats they parse to; the model is that of those floats.

use crate::core::config::limits::{short_list, short_text};
use crate::core::numerics::interval::{Affine, Interval};
use std::fmt;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// What an expression can be evaluated over.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn from_f64(v: f64) -> Self;
    fn sqrt(self) -> Self;
    fn exp(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn powi(self, n: i32) -> Self;
}

impl Scalar for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn exp(self) -> Self {
        f64::exp(self)
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn powi(self, n: i32) -> Self {
        f64::powi(self, n)
    }
}

impl Scalar for Interval {
    fn from_f64(v: f64) -> Self {
        Interval::point(v)
    }
    /// √x, [`Interval::ENTIRE`] when a member is negative (no real root to enclose).
    fn sqrt(self) -> Self {
        if self.lo() < 0.0 {
            Interval::ENTIRE
        } else {
            Interval::sqrt(&self)
        }
    }
    fn exp(self) -> Self {
        Interval::exp(&self)
    }
    fn sin(self) -> Self {
        Interval::sin(&self)
    }
    fn cos(self) -> Self {
        Interval::cos(&self)
    }
    fn powi(self, n: i32) -> Self {
        Interval::powi(&self, n)
    }
}

impl Scalar for Affine {
    fn from_f64(v: f64) -> Self {
        Affine::constant(v)
    }
    fn sqrt(self) -> Self {
        Affine::sqrt(&self)
    }
    fn exp(self) -> Self {
        Affine::exp(&self)
    }
    fn sin(self) -> Self {
        Affine::sin(&self)
    }
    fn cos(self) -> Self {
        Affine::cos(&self)
    }
    fn powi(self, n: i32) -> Self {
        Affine::powi(&self, n)
    }
}

/// A parse error, with the 1-based column (in characters) where it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct ExprError {
    pub column: usize,
    pub message: String,
}

impl fmt::Display for ExprError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "column {}: {}", self.column, self.message)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Func {
    Sqrt,
    Exp,
    Sin,
    Cos,
}

impl Func {
    const ALL: [(&'static str, Func); 4] = [
        ("sqrt", Func::Sqrt),
        ("exp", Func::Exp),
        ("sin", Func::Sin),
        ("cos", Func::Cos),
    ];
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Const(f64),
    Var(usize),
    Neg,
    Add,
    Sub,
    Mul,
    Div,
    Powi(i32),
    Call(Func),
    // The top of the stack combined with a slot or a constant as the right operand: the
    // same operation as `Var(k)` or `Const(v)` then the binary op, in one dispatch.
    AddVar(usize),
    SubVar(usize),
    MulVar(usize),
    DivVar(usize),
    AddConst(f64),
    SubConst(f64),
    MulConst(f64),
    DivConst(f64),
}

/// Fuse a binary operation with a right operand that is one slot or one constant. In a
/// postfix program the right operand's code ends just before the operation, and code that
/// ends in a push of a slot or a constant is that push alone.
fn fuse(ops: Vec<Op>) -> Vec<Op> {
    let mut out: Vec<Op> = Vec::with_capacity(ops.len());
    for op in ops {
        let fused = match (out.last(), op) {
            (Some(Op::Var(k)), Op::Add) => Some(Op::AddVar(*k)),
            (Some(Op::Var(k)), Op::Sub) => Some(Op::SubVar(*k)),
            (Some(Op::Var(k)), Op::Mul) => Some(Op::MulVar(*k)),
            (Some(Op::Var(k)), Op::Div) => Some(Op::DivVar(*k)),
            (Some(Op::Const(v)), Op::Add) => Some(Op::AddConst(*v)),
            (Some(Op::Const(v)), Op::Sub) => Some(Op::SubConst(*v)),
            (Some(Op::Const(v)), Op::Mul) => Some(Op::MulConst(*v)),
            (Some(Op::Const(v)), Op::Div) => Some(Op::DivConst(*v)),
            _ => None,
        };
        match fused {
            Some(f) => {
                out.pop();
                out.push(f);
            }
            None => out.push(op),
        }
    }
    out
}

/// A compiled expression: a postfix program over symbol slots.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    ops: Vec<Op>,
    /// Deepest stack the program needs.
    depth: usize,
    /// The slots it reads.
    vars: Vec<usize>,
}

/// Largest stack evaluated without allocation.
const STACK: usize = 32;
/// Largest |n| of an integer power.
const MAX_POWER: f64 = 64.0;

impl Expr {
    /// The constant `v`.
    pub fn constant(v: f64) -> Self {
        Expr {
            ops: vec![Op::Const(v)],
            depth: 1,
            vars: Vec::new(),
        }
    }

    /// Parse `text`; `symbol` maps a name to its slot (`None`: unknown), and `known` lists the
    /// names for the message of an unknown one.
    pub fn parse(
        text: &str,
        symbol: &dyn Fn(&str) -> Option<usize>,
        known: &dyn Fn() -> Vec<String>,
    ) -> Result<Self, ExprError> {
        let tokens = tokenize(text)?;
        let mut p = Parser {
            tokens: &tokens,
            at: 0,
            end: text.chars().count() + 1,
            symbol,
            known,
            ops: Vec::new(),
            depth: 0,
        };
        if tokens.is_empty() {
            return Err(ExprError {
                column: 1,
                message: "empty expression".into(),
            });
        }
        p.sum()?;
        if let Some(t) = tokens.get(p.at) {
            return Err(ExprError {
                column: t.column,
                message: format!("unexpected {}", t.kind.describe()),
            });
        }
        let ops = p.ops;
        let mut depth = 0usize;
        let mut d = 0usize;
        let mut vars = Vec::new();
        for op in &ops {
            match op {
                Op::Const(_) => d += 1,
                Op::Var(k) => {
                    d += 1;
                    if !vars.contains(k) {
                        vars.push(*k);
                    }
                }
                Op::Add | Op::Sub | Op::Mul | Op::Div => d -= 1,
                _ => {}
            }
            depth = depth.max(d);
        }
        Ok(Expr {
            ops: fuse(ops),
            depth,
            vars,
        })
    }

    /// −self.
    pub fn negated(&self) -> Self {
        let mut out = self.clone();
        out.ops.push(Op::Neg);
        out
    }

    /// True when the expression reads no symbol.
    pub fn is_constant(&self) -> bool {
        self.vars.is_empty()
    }

    /// True when the expression reads slot `k`.
    pub fn reads(&self, k: usize) -> bool {
        self.vars.contains(&k)
    }

    /// True when the expression is the literal 0.
    pub fn is_zero(&self) -> bool {
        matches!(self.ops.as_slice(), [Op::Const(v)] if *v == 0.0)
    }

    /// The value over `f64`, with `vars[k]` the value of slot k.
    pub fn eval_f64(&self, vars: &[f64]) -> f64 {
        if self.depth <= STACK {
            let mut stack = [0.0f64; STACK];
            run(&self.ops, vars, &mut stack)
        } else {
            let mut stack = vec![0.0f64; self.depth];
            run(&self.ops, vars, &mut stack)
        }
    }

    /// [`Expr::eval_f64`] on a caller's scratch stack (reused across expressions in hot
    /// loops); one of at least [`Expr::depth`] entries, or a fresh one is made.
    pub fn eval_f64_in(&self, vars: &[f64], stack: &mut [f64]) -> f64 {
        if stack.len() >= self.depth {
            run(&self.ops, vars, stack)
        } else {
            self.eval_f64(vars)
        }
    }

    /// The deepest stack the program needs.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// The value over any [`Scalar`].
    pub fn eval<T: Scalar>(&self, vars: &[T]) -> T {
        let mut stack = vec![T::from_f64(0.0); self.depth.max(1)];
        run(&self.ops, vars, &mut stack)
    }
}

fn run<T: Scalar>(ops: &[Op], vars: &[T], stack: &mut [T]) -> T {
    let mut sp = 0usize;
    for op in ops {
        match *op {
            Op::Const(v) => {
                stack[sp] = T::from_f64(v);
                sp += 1;
            }
            Op::Var(k) => {
                stack[sp] = vars[k];
                sp += 1;
            }
            Op::Neg => stack[sp - 1] = -stack[sp - 1],
            Op::Powi(n) => stack[sp - 1] = stack[sp - 1].powi(n),
            Op::Call(f) => {
                let x = stack[sp - 1];
                stack[sp - 1] = match f {
                    Func::Sqrt => x.sqrt(),
                    Func::Exp => x.exp(),
                    Func::Sin => x.sin(),
                    Func::Cos => x.cos(),
                };
            }
            Op::Add => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1] + stack[sp];
            }
            Op::Sub => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1] - stack[sp];
            }
            Op::Mul => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1] * stack[sp];
            }
            Op::Div => {
                sp -= 1;
                stack[sp - 1] = stack[sp - 1] / stack[sp];
            }
            Op::AddVar(k) => stack[sp - 1] = stack[sp - 1] + vars[k],
            Op::SubVar(k) => stack[sp - 1] = stack[sp - 1] - vars[k],
            Op::MulVar(k) => stack[sp - 1] = stack[sp - 1] * vars[k],
            Op::DivVar(k) => stack[sp - 1] = stack[sp - 1] / vars[k],
            Op::AddConst(v) => stack[sp - 1] = stack[sp - 1] + T::from_f64(v),
            Op::SubConst(v) => stack[sp - 1] = stack[sp - 1] - T::from_f64(v),
            Op::MulConst(v) => stack[sp - 1] = stack[sp - 1] * T::from_f64(v),
            Op::DivConst(v) => stack[sp - 1] = stack[sp - 1] / T::from_f64(v),
        }
    }
    stack[0]
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(char),
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Num(v) => format!("number {v}"),
            Tok::Name(n) => format!("name `{n}`"),
            Tok::Sym(c) => format!("`{c}`"),
        }
    }
}

#[derive(Debug, Clone)]
struct Token {
    kind: Tok,
    column: usize,
}

fn tokenize(text: &str) -> Result<Vec<Token>, ExprError> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let column = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit()))
        {
            let start = i;
            while i < chars.len() && chars[i].is_ascii_digit() {
                i += 1;
            }
            if i < chars.len() && chars[i] == '.' {
                i += 1;
                while i < chars.len() && chars[i].is_ascii_digit() {
                    i += 1;
                }
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    while j < chars.len() && chars[j].is_ascii_digit() {
                        j += 1;
                    }
                    i = j;
                } else {
                    return Err(ExprError {
                        column: i + 1,
                        message: "exponent of a number needs digits".into(),
                    });
                }
            }
            let s: String = chars[start..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| ExprError {
                column,
                message: format!("bad number `{}`", short_text(&s)),
            })?;
            if !v.is_finite() {
                return Err(ExprError {
                    column,
                    message: format!("number `{}` is out of range", short_text(&s)),
                });
            }
            out.push(Token {
                kind: Tok::Num(v),
                column,
            });
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push(Token {
                kind: Tok::Name(chars[start..i].iter().collect()),
                column,
            });
        } else if "+-*/^()".contains(c) {
            out.push(Token {
                kind: Tok::Sym(c),
                column,
            });
            i += 1;
        } else {
            return Err(ExprError {
                column,
                message: format!("unexpected character `{c}`"),
            });
        }
    }
    Ok(out)
}

struct Parser<'a> {
    tokens: &'a [Token],
    at: usize,
    /// Column just past the end (for "unexpected end").
    end: usize,
    symbol: &'a dyn Fn(&str) -> Option<usize>,
    known: &'a dyn Fn() -> Vec<String>,
    ops: Vec<Op>,
    /// Levels of nesting (parentheses, signs, exponents) open now: the parser recurses on
    /// each, so it refuses more than [`MAX_NESTING`] rather than overflow the stack.
    depth: usize,
}

/// The deepest nesting an expression may have: far beyond any plant's, and a recursion depth
/// that fits the smallest thread stack the crate runs on (rayon's 2 MiB).
pub const MAX_NESTING: usize = 200;

impl Parser<'_> {
    fn peek_sym(&self) -> Option<char> {
        match self.tokens.get(self.at) {
            Some(Token {
                kind: Tok::Sym(c), ..
            }) => Some(*c),
            _ => None,
        }
    }

    fn column(&self) -> usize {
        self.tokens.get(self.at).map_or(self.end, |t| t.column)
    }

    fn error(&self, message: impl Into<String>) -> ExprError {
        ExprError {
            column: self.column(),
            message: message.into(),
        }
    }

    fn sum(&mut self) -> Result<(), ExprError> {
        self.product()?;
        while let Some(c @ ('+' | '-')) = self.peek_sym() {
            self.at += 1;
            self.product()?;
            self.ops.push(if c == '+' { Op::Add } else { Op::Sub });
        }
        Ok(())
    }

    fn product(&mut self) -> Result<(), ExprError> {
        self.unary()?;
        while let Some(c @ ('*' | '/')) = self.peek_sym() {
            self.at += 1;
            self.unary()?;
            self.ops.push(if c == '*' { Op::Mul } else { Op::Div });
        }
        Ok(())
    }

    fn unary(&mut self) -> Result<(), ExprError> {
        if self.depth >= MAX_NESTING {
            return Err(self.error(format!(
                "nested more than {MAX_NESTING} levels deep (parentheses, signs or exponents)"
            )));
        }
        self.depth += 1;
        let r = self.unary_inner();
        self.depth -= 1;
        r
    }

    fn unary_inner(&mut self) -> Result<(), ExprError> {
        match self.peek_sym() {
            Some('-') => {
                self.at += 1;
                self.unary()?;
                self.ops.push(Op::Neg);
                Ok(())
            }
            Some('+') => {
                self.at += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<(), ExprError> {
        self.atom()?;
        if self.peek_sym() == Some('^') {
            let column = self.column();
            self.at += 1;
            let start = self.ops.len();
            let exponent_column = self.column();
            self.unary()?;
            let exponent: Vec<Op> = self.ops.split_off(start);
            if exponent.iter().any(|op| matches!(op, Op::Var(_))) {
                return Err(ExprError {
                    column: exponent_column,
                    message: "an exponent must be a constant integer (use sqrt or exp for others)"
                        .into(),
                });
            }
            let mut stack = vec![0.0f64; exponent.len().max(1)];
            let n = run(&exponent, &[], &mut stack);
            if !(n.is_finite() && n.fract() == 0.0 && n.abs() <= MAX_POWER) {
                return Err(ExprError {
                    column,
                    message: format!(
                        "an exponent must be an integer in [-{MAX_POWER}, {MAX_POWER}], got {} (use sqrt or exp for others)",
                        crate::core::config::limits::short_num(n)
                    ),
                });
            }
            self.ops.push(Op::Powi(n as i32));
        }
        Ok(())
    }

    fn atom(&mut self) -> Result<(), ExprError> {
        let Some(tok) = self.tokens.get(self.at) else {
            return Err(self.error("unexpected end of the expression"));
        };
        let column = tok.column;
        match &tok.kind {
            Tok::Num(v) => {
                self.at += 1;
                self.ops.push(Op::Const(*v));
                Ok(())
            }
            Tok::Sym('(') => {
                self.at += 1;
                self.sum()?;
                self.expect_close(column)
            }
            Tok::Name(name) => {
                self.at += 1;
                if self.peek_sym() == Some('(') {
                    let Some(&(_, f)) = Func::ALL.iter().find(|(n, _)| n == name) else {
                        let names: Vec<&str> = Func::ALL.iter().map(|(n, _)| *n).collect();
                        return Err(ExprError {
                            column,
                            message: format!(
                                "unknown function `{}` (known: {})",
                                short_text(name),
                                short_list(&names)
                            ),
                        });
                    };
                    self.at += 1;
                    self.sum()?;
                    self.expect_close(column)?;
                    self.ops.push(Op::Call(f));
                    return Ok(());
                }
                if let Some(k) = (self.symbol)(name) {
                    self.ops.push(Op::Var(k));
                } else if name == "pi" {
                    self.ops.push(Op::Const(std::f64::consts::PI));
                } else {
                    return Err(ExprError {
                        column,
                        message: format!(
                            "unknown symbol `{}` (known: {})",
                            short_text(name),
                            short_list(&(self.known)())
                        ),
                    });
                }
                Ok(())
            }
            other => Err(ExprError {
                column,
                message: format!(
                    "expected a number, a name or `(`, found {}",
                    other.describe()
                ),
            }),
        }
    }

    fn expect_close(&mut self, open_column: usize) -> Result<(), ExprError> {
        if self.peek_sym() == Some(')') {
            self.at += 1;
            Ok(())
        } else {
            Err(self.error(format!(
                "expected `)` to close the `(` at column {open_column}"
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Expr, ExprError> {
        let names = ["k", "m1", "x"];
        Expr::parse(text, &|n| names.iter().position(|s| *s == n), &|| {
            names.iter().map(|s| s.to_string()).collect()
        })
    }

    #[test]
    fn precedence_and_associativity() {
        let v = [2.0, 4.0, 3.0];
        let e = |t: &str| parse(t).unwrap().eval_f64(&v);
        assert_eq!(e("-k/m1"), -0.5);
        assert_eq!(e("1 + 2*3"), 7.0);
        assert_eq!(e("-x^2"), -9.0);
        assert_eq!(e("2^3^2"), 512.0);
        assert_eq!(e("x^-1"), 1.0 / 3.0);
        assert_eq!(e("(1+2)*(3-1)/2"), 3.0);
        assert_eq!(e("1.5e3 + .5 + 2E-1"), 1500.7);
        assert_eq!(e("sqrt(m1) + exp(0) + cos(0) + sin(0)"), 4.0);
        assert_eq!(e("k^(1+1)"), 4.0);
        assert!((e("pi") - std::f64::consts::PI).abs() == 0.0);
    }

    #[test]
    fn errors_name_the_column() {
        let err = parse("k + kk").unwrap_err();
        assert_eq!(err.column, 5);
        assert!(err.message.contains("unknown symbol `kk`"), "{err}");
        assert!(err.message.contains("k, m1, x"), "{err}");
        assert_eq!(parse("k +").unwrap_err().column, 4);
        assert_eq!(parse("(k + 1").unwrap_err().column, 7);
        assert_eq!(parse("k ^ x").unwrap_err().column, 5);
        assert_eq!(parse("k ^ 0.5").unwrap_err().column, 3);
        assert_eq!(parse("k $ 1").unwrap_err().column, 3);
        assert_eq!(parse("log(k)").unwrap_err().column, 1);
        assert_eq!(parse("k 1").unwrap_err().column, 3);
        assert_eq!(parse("1e").unwrap_err().column, 2);
        assert_eq!(parse("").unwrap_err().column, 1);
        assert_eq!(parse("k*)").unwrap_err().column, 3);
    }

    #[test]
    fn interval_and_affine_enclose_points() {
        let e = parse("k*m1 - sqrt(x)/(k + 1)^2 + exp(-x)*sin(k)").unwrap();
        let lo = [1.0, 2.0, 0.5];
        let hi = [1.5, 2.5, 0.9];
        let iv: Vec<Interval> = lo
            .iter()
            .zip(&hi)
            .map(|(a, b)| Interval::new(*a, *b))
            .collect();
        let af: Vec<Affine> = lo
            .iter()
            .zip(&hi)
            .enumerate()
            .map(|(k, (a, b))| Affine::symbol(k, *a, *b).unwrap())
            .collect();
        let ri = e.eval(&iv);
        let ra = e.eval(&af).range();
        for t in 0..=10 {
            let s = t as f64 / 10.0;
            let p: Vec<f64> = lo.iter().zip(&hi).map(|(a, b)| a + s * (b - a)).collect();
            let v = e.eval_f64(&p);
            assert!(ri.contains(v) && ra.contains(v), "{v} {ri:?} {ra:?}");
        }
    }
}
