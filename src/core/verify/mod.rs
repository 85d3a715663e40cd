//! Proofs about a design: the certificate that the loop is Hurwitz for every q in the
//! continuous box Q (interval and affine arithmetic, Kharitonov, branch and bound), and the
//! floating-point verdict at one point ([`point`]). It sits below [`crate::core::design`] so
//! that a design can be certified before it is reported.

pub mod certify;
pub mod point;
