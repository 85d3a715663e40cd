//! The one branch and bound of the proofs: over Q for one gain vector
//! ([`crate::core::verify::certify`]), over gains × Q for a box of gains
//! ([`crate::core::verify::gainbox`]), and so for every cell of the stability map. Hand-written
//! (a loop of a few dozen lines); what differs between the proofs is behind [`BoxProblem`].
//!
//! Boxes are evaluated generation by generation, in parallel, and merged in box order, so a
//! result does not depend on the number of threads. Before the first box the given points are
//! checked for a counterexample. A box that is neither proven stable nor unstable has its
//! midpoint checked and is bisected ([`split`]) until every box is proven (`certified`), a
//! counterexample is proven (`unstable`), or the budget runs out (`undecided`). A
//! counterexample whose instability the eigenvalues show but no interval table proves (a loop
//! marginal within rounding) never makes the verdict `unstable`: it is kept, and reported with
//! an `undecided` verdict unless the whole box is proven stable.

use crate::core::error::{HipsoError, Result};
use crate::core::verify::certify::{BoxEval, BoxOutcome, QBox, Verdict, split};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What a proof's branch and bound asks of its problem.
pub trait BoxProblem: Sync {
    /// A point where the loop is unstable.
    type Witness: Send;
    /// Proven stable, proven unstable, or undecided over the box, with its sensitivities.
    fn evaluate(&self, b: &QBox) -> BoxEval;
    /// A counterexample at `x`, if the eigenvalues show one.
    fn check(&self, x: &[f64]) -> Option<Self::Witness>;
    /// Whether an interval table also proves the witness's instability.
    fn proven(w: &Self::Witness) -> bool;
}

/// The result of a branch and bound: the one result type of the proofs.
#[derive(Debug, Clone, Serialize)]
pub struct Search<W> {
    pub verdict: Verdict,
    /// Volume fraction of the root box proven stable (exactly 1 when certified).
    pub certified_fraction: f64,
    /// Sub-boxes evaluated.
    pub boxes: usize,
    /// Sub-boxes proven stable.
    pub certified_boxes: usize,
    /// Sub-boxes neither proven nor refuted when the search stopped (empty unless undecided).
    #[serde(skip)]
    pub undecided: Vec<QBox>,
    /// Their number (what a report serialises of them).
    pub undecided_boxes: usize,
    /// Proven for `unstable`; for `undecided`, an unproven one if one was seen.
    pub counterexample: Option<W>,
    /// Deepest bisection level reached.
    pub max_level: u32,
    /// Points checked for a counterexample.
    pub points_checked: usize,
    pub elapsed_s: f64,
}

/// Search `root` for a proof or a proven counterexample, within `max_boxes` box evaluations
/// (see the module doc); `first` are the points checked before any box.
pub fn branch_and_bound<P: BoxProblem>(
    problem: &P,
    root: QBox,
    first: &[Vec<f64>],
    max_boxes: usize,
    cancel: Option<&AtomicBool>,
) -> Result<Search<P::Witness>> {
    let start = Instant::now();
    if max_boxes == 0 {
        return Err(HipsoError::invalid("max_boxes", "must be at least 1"));
    }
    let widths: Vec<f64> = root.lo.iter().zip(&root.hi).map(|(a, b)| b - a).collect();
    let cancelled = || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
    let mut out = Search {
        verdict: Verdict::Undecided,
        certified_fraction: 0.0,
        boxes: 0,
        certified_boxes: 0,
        undecided: Vec::new(),
        undecided_boxes: 0,
        counterexample: None,
        max_level: 0,
        points_checked: 0,
        elapsed_s: 0.0,
    };
    let done = |mut s: Search<P::Witness>, verdict: Verdict| {
        s.verdict = verdict;
        if verdict == Verdict::Certified {
            s.certified_fraction = 1.0;
        }
        s.certified_fraction = s.certified_fraction.min(1.0);
        s.undecided_boxes = s.undecided.len();
        s.elapsed_s = start.elapsed().as_secs_f64();
        s
    };
    // A witness the eigenvalues show but no table proves.
    let mut suspect: Option<P::Witness> = None;
    out.points_checked += first.len();
    let found: Vec<Option<P::Witness>> = first.par_iter().map(|x| problem.check(x)).collect();
    for w in found.into_iter().flatten() {
        if P::proven(&w) {
            out.counterexample = Some(w);
            return Ok(done(out, Verdict::Unstable));
        }
        suspect.get_or_insert(w);
    }

    let mut pending = vec![root];
    while !pending.is_empty() {
        if cancelled() {
            return Err(HipsoError::Cancelled);
        }
        let take = pending.len().min(max_boxes - out.boxes);
        let rest = pending.split_off(take);
        let results: Vec<(BoxEval, Option<P::Witness>)> = pending
            .par_iter()
            .map(|b| {
                if cancelled() {
                    return (
                        BoxEval {
                            outcome: BoxOutcome::Undecided,
                            sensitivity: Vec::new(),
                        },
                        None,
                    );
                }
                let e = problem.evaluate(b);
                let w = match e.outcome {
                    BoxOutcome::Stable => None,
                    _ => problem.check(&b.midpoint()),
                };
                (e, w)
            })
            .collect();
        if cancelled() {
            return Err(HipsoError::Cancelled);
        }
        out.boxes += take;
        let mut next = Vec::new();
        for (b, (e, w)) in pending.into_iter().zip(results) {
            out.max_level = out.max_level.max(b.level);
            if e.outcome == BoxOutcome::Stable {
                out.certified_boxes += 1;
                out.certified_fraction += b.volume_fraction();
                continue;
            }
            out.points_checked += 1;
            match w {
                Some(w) if P::proven(&w) => {
                    out.counterexample = Some(w);
                    return Ok(done(out, Verdict::Unstable));
                }
                Some(w) => {
                    suspect.get_or_insert(w);
                }
                None => {}
            }
            match split(&b, &widths, &e.sensitivity) {
                Some((l, r)) => {
                    next.push(l);
                    next.push(r);
                }
                None => out.undecided.push(b),
            }
        }
        out.undecided.extend(rest);
        pending = next;
        if out.boxes >= max_boxes {
            out.undecided.append(&mut pending);
        }
    }
    let verdict = if out.undecided.is_empty() {
        Verdict::Certified
    } else {
        out.counterexample = suspect;
        Verdict::Undecided
    };
    Ok(done(out, verdict))
}
