//! Closed real intervals with outward rounding: the arithmetic behind the robust-stability
//! certificate ([`crate::core::certify`]).
//!
//! Why: the paper (Section 4) checks stability on the 81 grid points and 100 random draws of Q
//! and calls its stability box a guarantee. A proof over the *continuous* box needs every
//! quantity evaluated over a whole sub-box at once, with every rounding error accounted for.
//! An [`Interval`] `[lo, hi]` stands for every real number between its ends; each operation
//! returns an interval that contains the exact real result for every choice of operands in the
//! operand intervals (the inclusion property).
//!
//! Hand-written, because the rounding rule is the whole point and is short: IEEE 754 binary64
//! arithmetic rounds to nearest, so the computed endpoint `x̃ = fl(x)` is one of the two floats
//! that bracket the exact `x`; one step outward (`f64::next_down` for the lower end,
//! `f64::next_up` for the upper end) therefore bounds `x` from below and from above. This holds
//! at binade boundaries, for subnormals, and on overflow (`next_down(+∞) = f64::MAX ≤ x`). Rust
//! guarantees round-to-nearest, no flush-to-zero and no silent FMA contraction, so the rule is
//! sound on every target Rust supports. It costs one ulp per operation even when the operation
//! was exact, which is negligible here.
//!
//! Conventions:
//! - An endpoint may be ±∞ (an unbounded interval). A NaN never appears: any operation that
//!   would produce one returns [`Interval::ENTIRE`] instead.
//! - Division by an interval that contains 0 returns [`Interval::ENTIRE`]; callers treat an
//!   unbounded result as "undecided", never as a proof.
//! - In products, 0 × ±∞ is taken as 0: the infinite endpoint is a bound, not a member.

use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A closed interval `[lo, hi]` with `lo ≤ hi`, possibly unbounded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
}

impl Default for Interval {
    fn default() -> Self {
        Interval::ZERO
    }
}

#[inline]
fn down(x: f64) -> f64 {
    x.next_down()
}

#[inline]
fn up(x: f64) -> f64 {
    x.next_up()
}

/// x·y with 0·±∞ = 0 (see the module doc).
#[inline]
fn emul(x: f64, y: f64) -> f64 {
    if x == 0.0 || y == 0.0 { 0.0 } else { x * y }
}

impl Interval {
    pub const ZERO: Interval = Interval { lo: 0.0, hi: 0.0 };
    pub const ONE: Interval = Interval { lo: 1.0, hi: 1.0 };
    /// The whole real line: "nothing is known".
    pub const ENTIRE: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// `[lo, hi]`. A NaN end or `lo > hi` gives [`Interval::ENTIRE`] (never a false claim).
    pub fn new(lo: f64, hi: f64) -> Self {
        if lo.is_nan() || hi.is_nan() || lo > hi {
            Interval::ENTIRE
        } else {
            Interval { lo, hi }
        }
    }

    /// The degenerate interval `[x, x]`: the float `x` exactly.
    pub fn point(x: f64) -> Self {
        Interval::new(x, x)
    }

    /// The interval of a computed pair of bounds, one step outward, NaN-safe.
    #[inline]
    fn outward(lo: f64, hi: f64) -> Self {
        if lo.is_nan() || hi.is_nan() {
            Interval::ENTIRE
        } else {
            Interval {
                lo: down(lo),
                hi: up(hi),
            }
        }
    }

    #[inline]
    pub fn lo(&self) -> f64 {
        self.lo
    }
    #[inline]
    pub fn hi(&self) -> f64 {
        self.hi
    }
    /// A float inside the interval near its centre (0 for an unbounded one that contains 0).
    pub fn mid(&self) -> f64 {
        match (self.lo.is_finite(), self.hi.is_finite()) {
            (true, true) => {
                let m = 0.5 * self.lo + 0.5 * self.hi;
                m.clamp(self.lo, self.hi)
            }
            (false, true) => self.hi.min(0.0),
            (true, false) => self.lo.max(0.0),
            (false, false) => 0.0,
        }
    }
    /// hi − lo rounded up (+∞ when unbounded).
    pub fn width(&self) -> f64 {
        up(self.hi - self.lo)
    }
    /// max(|lo|, |hi|).
    pub fn mag(&self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }
    pub fn is_bounded(&self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
    pub fn contains_zero(&self) -> bool {
        self.lo <= 0.0 && 0.0 <= self.hi
    }
    /// True when every member is > 0.
    pub fn is_positive(&self) -> bool {
        self.lo > 0.0
    }
    /// True when every member is < 0.
    pub fn is_negative(&self) -> bool {
        self.hi < 0.0
    }
    /// The smallest interval containing both.
    pub fn hull(&self, o: &Interval) -> Interval {
        Interval {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }

    /// x² for every x in the interval (tighter than `self * self`, which forgets that both
    /// factors are the same number).
    pub fn sqr(&self) -> Interval {
        let (a, b) = (self.lo.abs(), self.hi.abs());
        let (small, big) = if a < b { (a, b) } else { (b, a) };
        if self.contains_zero() {
            Interval::outward(0.0, emul(big, big)).clamp_nonneg()
        } else {
            Interval::outward(emul(small, small), emul(big, big)).clamp_nonneg()
        }
    }

    /// 1/x; [`Interval::ENTIRE`] when the interval contains 0.
    pub fn recip(&self) -> Interval {
        Interval::ONE / *self
    }

    /// √x over the non-negative part; [`Interval::ENTIRE`] if no member is ≥ 0.
    /// `sqrt` is correctly rounded in IEEE 754, so one step outward bounds it.
    pub fn sqrt(&self) -> Interval {
        if self.hi < 0.0 {
            return Interval::ENTIRE;
        }
        let lo = self.lo.max(0.0);
        Interval::outward(lo.sqrt(), self.hi.sqrt()).clamp_nonneg()
    }

    fn clamp_nonneg(self) -> Interval {
        Interval {
            lo: self.lo.max(0.0),
            hi: self.hi,
        }
    }
}

impl Neg for Interval {
    type Output = Interval;
    /// Exact: negation never rounds.
    fn neg(self) -> Interval {
        Interval {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

impl Add for Interval {
    type Output = Interval;
    #[inline]
    fn add(self, o: Interval) -> Interval {
        Interval::outward(self.lo + o.lo, self.hi + o.hi)
    }
}

impl Sub for Interval {
    type Output = Interval;
    #[inline]
    fn sub(self, o: Interval) -> Interval {
        Interval::outward(self.lo - o.hi, self.hi - o.lo)
    }
}

impl Mul for Interval {
    type Output = Interval;
    #[inline]
    fn mul(self, o: Interval) -> Interval {
        let p = [
            emul(self.lo, o.lo),
            emul(self.lo, o.hi),
            emul(self.hi, o.lo),
            emul(self.hi, o.hi),
        ];
        // Rounding to nearest is monotone, so the min (max) of the rounded products is the
        // rounded min (max) of the exact ones.
        let lo = p[0].min(p[1]).min(p[2]).min(p[3]);
        let hi = p[0].max(p[1]).max(p[2]).max(p[3]);
        if p.iter().any(|x| x.is_nan()) {
            return Interval::ENTIRE;
        }
        Interval::outward(lo, hi)
    }
}

impl Div for Interval {
    type Output = Interval;
    fn div(self, o: Interval) -> Interval {
        if o.contains_zero() {
            return Interval::ENTIRE;
        }
        // o has one sign and no zero, so every quotient is defined (±∞/±∞ cannot occur for a
        // finite numerator; an infinite one gives an infinite bound, which is still sound).
        let q = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        if q.iter().any(|x| x.is_nan()) {
            return Interval::ENTIRE;
        }
        let lo = q[0].min(q[1]).min(q[2]).min(q[3]);
        let hi = q[0].max(q[1]).max(q[2]).max(q[3]);
        Interval::outward(lo, hi)
    }
}

impl Add<f64> for Interval {
    type Output = Interval;
    fn add(self, o: f64) -> Interval {
        self + Interval::point(o)
    }
}

impl Mul<f64> for Interval {
    type Output = Interval;
    fn mul(self, o: f64) -> Interval {
        self * Interval::point(o)
    }
}

impl AddAssign for Interval {
    fn add_assign(&mut self, o: Interval) {
        *self = *self + o;
    }
}

impl SubAssign for Interval {
    fn sub_assign(&mut self, o: Interval) {
        *self = *self - o;
    }
}

impl MulAssign for Interval {
    fn mul_assign(&mut self, o: Interval) {
        *self = *self * o;
    }
}

impl From<f64> for Interval {
    fn from(x: f64) -> Self {
        Interval::point(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_ops_bracket_the_rounded_result() {
        let a = Interval::point(0.1);
        let b = Interval::point(0.2);
        let s = a + b;
        // 0.1 + 0.2 is not exactly representable; the exact sum of the two floats lies inside.
        assert!(s.contains(0.1 + 0.2));
        assert!(s.lo() < s.hi());
        assert_eq!((-s).lo(), -s.hi());
    }

    #[test]
    fn division_by_zero_containing_interval_is_entire() {
        let a = Interval::new(1.0, 2.0);
        assert_eq!(a / Interval::new(-1.0, 1.0), Interval::ENTIRE);
        assert_eq!(a / Interval::ZERO, Interval::ENTIRE);
        assert!((a / Interval::new(2.0, 4.0)).contains(0.25));
    }

    #[test]
    fn nan_and_overflow_are_safe() {
        assert_eq!(Interval::new(f64::NAN, 1.0), Interval::ENTIRE);
        let big = Interval::point(f64::MAX);
        let s = big + big;
        assert_eq!(s.hi(), f64::INFINITY);
        assert!(s.lo() >= f64::MAX.next_down());
        let e = Interval::ENTIRE * Interval::ZERO;
        assert!(e.contains(0.0));
        assert!((Interval::ENTIRE + Interval::ENTIRE).contains(5.0));
    }

    #[test]
    fn sqr_and_sqrt() {
        let a = Interval::new(-2.0, 3.0);
        let s = a.sqr();
        assert_eq!(s.lo(), 0.0);
        assert!(s.hi() >= 9.0);
        let r = Interval::new(2.0, 2.0).sqrt();
        assert!(r.contains(std::f64::consts::SQRT_2));
    }
}
