//! A design problem: the validated configuration turned into the objects the algorithms use
//! (plant, uncertainty box Q, reference, realization) and the sets of uncertainty points on
//! which robustness is checked.

use crate::core::config::{Config, UncertainBox};
use crate::core::cost::IseCost;
use crate::core::error::Result;
use crate::core::plant::Plant;
use crate::core::tracking::{
    ClosedLoop, LoopPolys, Realization, ReferenceGenerator, convert_gains,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Seed streams, so each use of the one configured seed draws independent numbers.
pub mod stream {
    pub const Q_SAMPLES: u64 = 1;
    pub const PSO: u64 = 2;
    pub const BOX_SAMPLES: u64 = 3;
    pub const MONTE_CARLO: u64 = 4;
    pub const MODIFIED_BOUNDS: u64 = 5;
    /// The worst-case search over Q (`worstcase`).
    pub const WORST_CASE: u64 = 6;
}

/// A ChaCha generator for one (seed, stream, index) triple: reproducible whatever the thread
/// that uses it.
pub fn rng(seed: u64, stream: u64, index: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream.wrapping_mul(0x1_0000_0000).wrapping_add(index));
    r
}

pub struct Problem {
    pub config: Config,
    pub plant: Box<dyn Plant>,
    pub qbox: UncertainBox,
    pub reference: ReferenceGenerator,
    pub realization: Realization,
    pub t0: f64,
}

/// Uncertainty points with their precomputed costs.
pub struct CaseSet {
    pub qs: Vec<Vec<f64>>,
    pub costs: Vec<IseCost>,
}

impl CaseSet {
    pub fn len(&self) -> usize {
        self.qs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.qs.is_empty()
    }
    /// True when the loop is Hurwitz at every point.
    pub fn all_stable(&self, f: &[f64]) -> bool {
        self.costs.iter().all(|c| c.is_stable(f))
    }
    /// Mean ISE over the points (+∞ if any is unstable).
    pub fn mean_ise(&self, f: &[f64]) -> f64 {
        let mut s = 0.0;
        for c in &self.costs {
            let v = c.ise(f);
            if !v.is_finite() {
                return f64::INFINITY;
            }
            s += v;
        }
        s / self.costs.len() as f64
    }
    pub fn extend(&mut self, other: CaseSet) {
        self.qs.extend(other.qs);
        self.costs.extend(other.costs);
    }
}

impl Problem {
    pub fn new(config: Config) -> Result<Self> {
        config.validate()?;
        let plant = config.plant();
        let qbox = config.uncertain_box()?;
        let reference = config.reference();
        let realization = config.controller.realization;
        let t0 = config.design.t0;
        Ok(Problem {
            config,
            plant,
            qbox,
            reference,
            realization,
            t0,
        })
    }

    /// n + r: the number of controller parameters.
    pub fn gains_dim(&self) -> usize {
        self.plant.order() + self.reference.order()
    }

    pub fn polys_at(&self, q: &[f64]) -> LoopPolys {
        let model = self.plant.linearize(&self.qbox.point(q));
        LoopPolys::new(&model, &self.reference, self.realization)
    }

    pub fn cost_at(&self, q: &[f64]) -> IseCost {
        IseCost::new(self.polys_at(q), self.t0)
    }

    pub fn cases(&self, qs: Vec<Vec<f64>>) -> CaseSet {
        let costs = qs.par_iter().map(|q| self.cost_at(q)).collect();
        CaseSet { qs, costs }
    }

    /// The configured grid over Q (the paper's 81 cases by default).
    pub fn grid(&self) -> Vec<Vec<f64>> {
        self.qbox.grid(self.config.design.grid_levels)
    }

    /// `count` points drawn uniformly in Q from the seeded stream.
    pub fn random_points(&self, count: usize, seed: u64, stream_id: u64) -> Vec<Vec<f64>> {
        let mut r = rng(seed, stream_id, 0);
        (0..count)
            .map(|_| {
                self.qbox
                    .params
                    .iter()
                    .map(|u| u.lo + (u.hi - u.lo) * r.random::<f64>())
                    .collect()
            })
            .collect()
    }

    /// Grid plus the configured random samples: every robustness check runs on this set.
    pub fn check_set(&self) -> CaseSet {
        let mut qs = self.grid();
        qs.extend(self.random_points(
            self.config.design.samples,
            self.config.pso.seed,
            stream::Q_SAMPLES,
        ));
        self.cases(qs)
    }

    /// Error unless every point has one coordinate per uncertain parameter.
    pub fn check_points<Q: AsRef<[f64]>>(&self, qs: &[Q]) -> Result<()> {
        match qs
            .iter()
            .map(AsRef::as_ref)
            .find(|q| q.len() != self.qbox.dim())
        {
            Some(q) => Err(crate::core::error::HipsoError::invalid(
                "q",
                format!("has {} entries, the box has {}", q.len(), self.qbox.dim()),
            )),
            None => Ok(()),
        }
    }

    /// Gains in the augmented realization.
    pub fn to_augmented(&self, f: &[f64]) -> Result<Vec<f64>> {
        convert_gains(f, self.realization, Realization::Augmented, &self.reference)
    }

    pub fn closed_loop(&self, p: &[f64], f: &[f64]) -> Result<ClosedLoop> {
        let model = self.plant.linearize(p);
        Ok(ClosedLoop::new(
            &model,
            &self.reference,
            &self.to_augmented(f)?,
        ))
    }
}
