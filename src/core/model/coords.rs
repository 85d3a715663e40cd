//! The two coordinate vectors of a problem, as types the compiler tells apart:
//! - [`BoxPoint`] q: box coordinates, one value per uncertain parameter of Q (the order of
//!   [`crate::core::model::uncertainty::UncertainBox::params`]);
//! - [`Params`] p: a full parameter vector, one value per plant parameter
//!   ([`crate::core::model::plant::Plant::parameters`]), nominal where the value is certain.
//!
//! `UncertainBox::point` maps q to p. Functions of the plant and of the loop take `&Params`;
//! functions of Q take q as `&[f64]` (a `BoxPoint` dereferences to one). A `Params` does not
//! dereference to a slice, so a p passed where q is wanted, or a q where p is, does not
//! compile; `Params::as_slice` is the explicit way to hand p to the plant's own functions.
//!
//! A full parameter vector is not box coordinates:
//!
//! ```compile_fail
//! # use hipso::core::{config::Config, model::problem::Problem};
//! let problem = Problem::new(Config::paper()).unwrap();
//! let p = problem.qbox.point(&problem.qbox.nominal_q());
//! let _ = problem.qbox.point(&p); // p where q is wanted
//! ```
//!
//! and box coordinates are not a full parameter vector:
//!
//! ```compile_fail
//! # use hipso::core::{config::Config, model::problem::Problem};
//! let problem = Problem::new(Config::paper()).unwrap();
//! let q = problem.qbox.nominal_q();
//! let _ = problem.closed_loop(&q, &[0.0; 6]); // q where p is wanted
//! ```
//!
//! while the map between them compiles:
//!
//! ```
//! # use hipso::core::{config::Config, model::problem::Problem};
//! let problem = Problem::new(Config::paper()).unwrap();
//! let p = problem.qbox.point(&problem.qbox.nominal_q());
//! assert_eq!(p.len(), problem.plant.parameters().len());
//! ```

use serde::Serialize;
use std::ops::{Deref, DerefMut, Index};

/// A full parameter vector p (one value per plant parameter).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Params(Vec<f64>);

impl Params {
    pub fn new(p: Vec<f64>) -> Self {
        Params(p)
    }
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    pub fn iter(&self) -> std::slice::Iter<'_, f64> {
        self.0.iter()
    }
    /// Parameter `index` set to `value` (the rest kept).
    pub fn with(&self, index: usize, value: f64) -> Self {
        let mut p = self.0.clone();
        p[index] = value;
        Params(p)
    }
    pub fn into_vec(self) -> Vec<f64> {
        self.0
    }
}

impl Index<usize> for Params {
    type Output = f64;
    fn index(&self, i: usize) -> &f64 {
        &self.0[i]
    }
}

/// Box coordinates q (one value per uncertain parameter of Q).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct BoxPoint(Vec<f64>);

impl BoxPoint {
    pub fn new(q: Vec<f64>) -> Self {
        BoxPoint(q)
    }
    pub fn into_vec(self) -> Vec<f64> {
        self.0
    }
}

impl Deref for BoxPoint {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.0
    }
}

impl DerefMut for BoxPoint {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.0
    }
}

impl AsRef<[f64]> for BoxPoint {
    fn as_ref(&self) -> &[f64] {
        &self.0
    }
}

impl From<BoxPoint> for Vec<f64> {
    fn from(q: BoxPoint) -> Self {
        q.0
    }
}
