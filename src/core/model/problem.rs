//! A design problem: the validated configuration turned into the objects the algorithms use
//! (plant, uncertainty box Q, reference, realization) and the sets of uncertainty points on
//! which robustness is checked.

use crate::core::config::{Config, Realization};
use crate::core::error::{HipsoError, Result};
use crate::core::model::plant::Plant;
use crate::core::model::tracking::{ClosedLoop, LoopPolys, ReferenceGenerator, convert_gains};
use crate::core::model::uncertainty::{UncertainBox, plant_for};
use crate::core::numerics::linalg::MAX_DIM;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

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
}

impl Problem {
    pub fn new(config: Config) -> Result<Self> {
        config.validate()?;
        let plant = plant_for(&config)?;
        let qbox = UncertainBox::from_config(&config, plant.as_ref())?;
        let reference = ReferenceGenerator {
            d: config.reference.d.clone(),
            x0: config.reference.x0.clone(),
        };
        if plant.order() + 2 * reference.order() > MAX_DIM {
            return Err(HipsoError::invalid(
                "reference.d",
                format!(
                    "reference order {} too high for a plant of order {} (at most {MAX_DIM} loop states)",
                    reference.order(),
                    plant.order()
                ),
            ));
        }
        Ok(Problem {
            config,
            plant,
            qbox,
            reference,
        })
    }

    /// The realization the gains are written in (`controller.realization`).
    pub fn realization(&self) -> Realization {
        self.config.controller.realization
    }

    /// The horizon of the ISE (`design.t0`).
    pub fn t0(&self) -> f64 {
        self.config.design.t0
    }

    /// n + r: the number of controller parameters.
    pub fn gains_dim(&self) -> usize {
        self.plant.order() + self.reference.order()
    }

    pub fn polys_at(&self, q: &[f64]) -> LoopPolys {
        let model = self.plant.linearize(&self.qbox.point(q));
        LoopPolys::new(&model, &self.reference, self.realization())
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

    /// Error unless every point has one coordinate per uncertain parameter.
    pub fn check_points<Q: AsRef<[f64]>>(&self, qs: &[Q]) -> Result<()> {
        match qs
            .iter()
            .map(AsRef::as_ref)
            .find(|q| q.len() != self.qbox.dim())
        {
            Some(q) => Err(HipsoError::invalid(
                "q",
                format!("has {} entries, the box has {}", q.len(), self.qbox.dim()),
            )),
            None => Ok(()),
        }
    }

    /// Error unless `f` has one finite gain per controller parameter (n + r).
    pub fn check_gains(&self, f: &[f64]) -> Result<()> {
        let n = self.gains_dim();
        if f.len() != n {
            return Err(HipsoError::invalid(
                "gains",
                format!("expected {n} values (n + r), got {}", f.len()),
            ));
        }
        if let Some(x) = f.iter().find(|x| !x.is_finite()) {
            return Err(HipsoError::invalid(
                "gains",
                format!("must be finite, got {x}"),
            ));
        }
        Ok(())
    }

    /// Gains in the augmented realization.
    pub fn to_augmented(&self, f: &[f64]) -> Result<Vec<f64>> {
        convert_gains(
            f,
            self.realization(),
            Realization::Augmented,
            &self.reference,
        )
    }

    /// The closed loop at full parameter vector `p` with gains `f`; an error (not a panic)
    /// when `f` does not fit the loop.
    pub fn closed_loop(&self, p: &[f64], f: &[f64]) -> Result<ClosedLoop> {
        self.check_gains(f)?;
        let model = self.plant.linearize(p);
        Ok(ClosedLoop::new(
            &model,
            &self.reference,
            &self.to_augmented(f)?,
        ))
    }
}
