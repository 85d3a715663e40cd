//! The one linear model type: x' = A x + B u, y = C x + D u, dense row-major, with named
//! states, inputs and outputs. The plant's linearisation (eq. 23), the reference generator
//! (eq. 2), the tracking controller (eqs. 3–5), every comparison controller and the loops
//! built from them are all a [`StateSpace`].
//!
//! Why generic in the entry type: the certificate ([`crate::core::verify::certify`]) builds the
//! same tracking controller with gains that are enclosures (a box of gains), so the controller
//! is a `StateSpace<Affine>` there and a `StateSpace<f64>` everywhere else. Only the
//! numerical operations (exponential, eigenvalues, series connection) are for `f64`.

use crate::core::numerics::linalg::{SmallMat, eigenvalues};
use nalgebra::DMatrix;
use std::borrow::Cow;
use std::fmt;
use std::sync::Arc;

/// Text of a label: static for the built-in models, shared for names read from a file, so
/// that copying labels into a loop allocates no text.
#[derive(Debug, Clone, PartialEq)]
pub enum Text {
    Static(&'static str),
    Shared(Arc<str>),
}

impl Text {
    pub fn as_str(&self) -> &str {
        match self {
            Text::Static(s) => s,
            Text::Shared(s) => s,
        }
    }
}

impl From<&str> for Text {
    fn from(s: &str) -> Self {
        Text::Shared(Arc::from(s))
    }
}

/// The name and unit of one state, input or output. A numbered label keeps its stem and
/// index (`x_c` and 1 read `x_c1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub name: Text,
    pub index: Option<usize>,
    pub unit: Text,
}

impl Label {
    pub const fn new(name: &'static str, unit: &'static str) -> Self {
        Label {
            name: Text::Static(name),
            index: None,
            unit: Text::Static(unit),
        }
    }

    /// A label with a name and unit read at run time (a plant written in the configuration).
    pub fn named(name: &str, unit: &str) -> Self {
        Label {
            name: name.into(),
            index: None,
            unit: unit.into(),
        }
    }

    /// The labels of `first`, then those of `second`.
    pub fn concat(first: &[Label], second: &[Label]) -> Vec<Label> {
        first.iter().chain(second).cloned().collect()
    }

    /// `prefix1`, …, `prefixN`, all in `unit`.
    pub fn numbered(prefix: &'static str, count: usize, unit: &'static str) -> Vec<Label> {
        (1..=count)
            .map(|k| Label {
                name: Text::Static(prefix),
                index: Some(k),
                unit: Text::Static(unit),
            })
            .collect()
    }
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            Some(k) => write!(f, "{}{k}", self.name.as_str()),
            None => f.write_str(self.name.as_str()),
        }
    }
}

/// x' = A x + B u, y = C x + D u. Matrices dense and row-major: A n×n, B n×m, C p×n, D p×m
/// (n states, m inputs, p outputs).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace<T = f64> {
    pub n_states: usize,
    pub n_inputs: usize,
    pub n_outputs: usize,
    pub a: Vec<T>,
    pub b: Vec<T>,
    pub c: Vec<T>,
    pub d: Vec<T>,
    pub states: Cow<'static, [Label]>,
    pub inputs: Cow<'static, [Label]>,
    pub outputs: Cow<'static, [Label]>,
}

impl<T: Copy> StateSpace<T> {
    /// From matrices of consistent sizes, with numbered labels (x, u, y).
    ///
    /// # Panics
    /// When a matrix's size does not match the counts (a programming error: every caller
    /// builds its matrices from the counts).
    pub fn new(
        n_states: usize,
        n_inputs: usize,
        n_outputs: usize,
        a: Vec<T>,
        b: Vec<T>,
        c: Vec<T>,
        d: Vec<T>,
    ) -> Self {
        let (n, m, p) = (n_states, n_inputs, n_outputs);
        assert!(
            a.len() == n * n && b.len() == n * m && c.len() == p * n && d.len() == p * m,
            "state space: matrix sizes do not match {n} states, {m} inputs, {p} outputs"
        );
        StateSpace {
            n_states,
            n_inputs,
            n_outputs,
            a,
            b,
            c,
            d,
            states: Label::numbered("x", n, "").into(),
            inputs: Label::numbered("u", m, "").into(),
            outputs: Label::numbered("y", p, "").into(),
        }
    }

    /// The same system with other labels (one per state, input and output).
    ///
    /// # Panics
    /// When a count of labels does not match (a programming error).
    pub fn with_labels(
        mut self,
        states: impl Into<Cow<'static, [Label]>>,
        inputs: impl Into<Cow<'static, [Label]>>,
        outputs: impl Into<Cow<'static, [Label]>>,
    ) -> Self {
        self.states = states.into();
        self.inputs = inputs.into();
        self.outputs = outputs.into();
        assert!(
            self.states.len() == self.n_states
                && self.inputs.len() == self.n_inputs
                && self.outputs.len() == self.n_outputs,
            "state space: one label per state, input and output"
        );
        self
    }

    #[inline]
    pub fn a(&self, i: usize, j: usize) -> T {
        self.a[i * self.n_states + j]
    }
    #[inline]
    pub fn b(&self, i: usize, j: usize) -> T {
        self.b[i * self.n_inputs + j]
    }
    #[inline]
    pub fn c(&self, i: usize, j: usize) -> T {
        self.c[i * self.n_states + j]
    }
    #[inline]
    pub fn d(&self, i: usize, j: usize) -> T {
        self.d[i * self.n_inputs + j]
    }

    /// Row `i` of C.
    pub fn c_row(&self, i: usize) -> &[T] {
        &self.c[i * self.n_states..(i + 1) * self.n_states]
    }

    /// Row `i` of D.
    pub fn d_row(&self, i: usize) -> &[T] {
        &self.d[i * self.n_inputs..(i + 1) * self.n_inputs]
    }

    /// Column `j` of B.
    pub fn b_col(&self, j: usize) -> Vec<T> {
        (0..self.n_states).map(|i| self.b(i, j)).collect()
    }
}

impl StateSpace<f64> {
    /// A on the stack, for the exponential (at most [`crate::core::numerics::linalg::MAX_DIM`]
    /// states).
    pub fn a_small(&self) -> SmallMat {
        let n = self.n_states;
        let mut m = SmallMat::zeros(n);
        for i in 0..n {
            for j in 0..n {
                m.set(i, j, self.a(i, j));
            }
        }
        m
    }

    /// (A, B, C, D) as nalgebra matrices.
    pub fn matrices(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let (n, m, p) = (self.n_states, self.n_inputs, self.n_outputs);
        (
            DMatrix::from_row_slice(n, n, &self.a),
            DMatrix::from_row_slice(n, m, &self.b),
            DMatrix::from_row_slice(p, n, &self.c),
            DMatrix::from_row_slice(p, m, &self.d),
        )
    }

    /// Eigenvalues of A, sorted ([`eigenvalues`]).
    pub fn poles(&self) -> Vec<(f64, f64)> {
        let n = self.n_states;
        eigenvalues(&DMatrix::from_fn(n, n, |i, j| self.a(i, j)))
    }

    /// The largest real part of the poles (−∞ with no states).
    pub fn max_real_part(&self) -> f64 {
        self.poles()
            .iter()
            .map(|z| z.0)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The series connection `source` → `self`: the inputs of `self` are the outputs of
    /// `source`. State [x; x_s], inputs those of `source`, outputs [y_s; y].
    ///
    /// # Panics
    /// When the counts of connecting signals differ (a programming error).
    pub fn driven_by(&self, source: &StateSpace) -> StateSpace {
        assert_eq!(
            self.n_inputs, source.n_outputs,
            "series connection: inputs of the driven system and outputs of its source"
        );
        let (n, ns, k) = (self.n_states, source.n_states, self.n_inputs);
        let (m, p, ps) = (source.n_inputs, self.n_outputs, source.n_outputs);
        let dim = n + ns;
        // B·C_s, B·D_s, D·C_s and D·D_s: sums over the k connecting signals.
        let via = |left: &dyn Fn(usize) -> f64, right: &dyn Fn(usize) -> f64| -> f64 {
            (0..k).fold(0.0, |v, l| v + left(l) * right(l))
        };
        let mut a = vec![0.0; dim * dim];
        for i in 0..n {
            for j in 0..n {
                a[i * dim + j] = self.a(i, j);
            }
            for j in 0..ns {
                a[i * dim + n + j] = via(&|l| self.b(i, l), &|l| source.c(l, j));
            }
        }
        for i in 0..ns {
            for j in 0..ns {
                a[(n + i) * dim + n + j] = source.a(i, j);
            }
        }
        let mut b = vec![0.0; dim * m];
        for j in 0..m {
            for i in 0..n {
                b[i * m + j] = via(&|l| self.b(i, l), &|l| source.d(l, j));
            }
            for i in 0..ns {
                b[(n + i) * m + j] = source.b(i, j);
            }
        }
        let rows = ps + p;
        let mut c = vec![0.0; rows * dim];
        let mut d = vec![0.0; rows * m];
        for i in 0..ps {
            for j in 0..ns {
                c[i * dim + n + j] = source.c(i, j);
            }
            for j in 0..m {
                d[i * m + j] = source.d(i, j);
            }
        }
        for i in 0..p {
            let row = ps + i;
            for j in 0..n {
                c[row * dim + j] = self.c(i, j);
            }
            for j in 0..ns {
                c[row * dim + n + j] = via(&|l| self.d(i, l), &|l| source.c(l, j));
            }
            for j in 0..m {
                d[row * m + j] = via(&|l| self.d(i, l), &|l| source.d(l, j));
            }
        }
        let states = Label::concat(&self.states, &source.states);
        let outputs = Label::concat(&source.outputs, &self.outputs);
        StateSpace {
            n_states: dim,
            n_inputs: m,
            n_outputs: rows,
            a,
            b,
            c,
            d,
            states: states.into(),
            inputs: source.inputs.clone(),
            outputs: outputs.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_source_drives_a_system_in_series() {
        // x' = −2 x + 3 u, y = 5 x + 7 u, driven by x_s' = −x_s + v, y_s = 11 x_s + 13 v.
        let sys = StateSpace::new(1, 1, 1, vec![-2.0], vec![3.0], vec![5.0], vec![7.0]);
        let src = StateSpace::new(1, 1, 1, vec![-1.0], vec![1.0], vec![11.0], vec![13.0])
            .with_labels(
                vec![Label::new("s", "m")],
                vec![Label::new("v", "")],
                vec![Label::named("w", "")],
            );
        let series = sys.driven_by(&src);
        assert_eq!(series.a, vec![-2.0, 33.0, 0.0, -1.0]);
        assert_eq!(series.b, vec![39.0, 1.0]);
        assert_eq!(series.c, vec![0.0, 11.0, 5.0, 77.0]);
        assert_eq!(series.d, vec![13.0, 91.0]);
        let names: Vec<String> = series.states.iter().map(|l| l.to_string()).collect();
        assert_eq!(names, ["x1", "s"]);
        assert_eq!(series.inputs[0].name.as_str(), "v");
        assert_eq!(series.outputs[0].name.as_str(), "w");
        assert_eq!(series.poles(), vec![(-2.0, 0.0), (-1.0, 0.0)]);
    }
}
