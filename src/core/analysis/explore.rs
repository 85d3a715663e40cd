//! Computations behind the interactive views, kept in the core so the UI only displays:
//! the cost surface over a plane of the stability box, and a robustness snapshot (seeded draws
//! about a point of Q with their responses, poles and metrics).

use crate::core::analysis::montecarlo::{
    MonteCarloReport, MonteCarloSettings, draw_points_about, run_points,
};
use crate::core::design::regions::RegionContext;
use crate::core::error::Result;
use crate::core::model::problem::Problem;
use rayon::prelude::*;
use std::time::Instant;

/// A plane through the box: two ε axes with their ranges, the others held at `base`.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    pub axes: (usize, usize),
    pub ranges: [[f64; 2]; 2],
    pub base: Vec<f64>,
    pub resolution: (usize, usize),
}

impl Plane {
    /// Box point at cell (i, j) centre (i along x, j along y).
    pub fn point(&self, i: usize, j: usize) -> Vec<f64> {
        let mut e = self.base.clone();
        let (nx, ny) = self.resolution;
        let fx = (i as f64 + 0.5) / nx as f64;
        let fy = (j as f64 + 0.5) / ny as f64;
        e[self.axes.0] = self.ranges[0][0] + fx * (self.ranges[0][1] - self.ranges[0][0]);
        e[self.axes.1] = self.ranges[1][0] + fy * (self.ranges[1][1] - self.ranges[1][0]);
        e
    }
}

/// ISE at box coordinates `q` over the plane, row-major from the bottom row; +∞ where the
/// loop is unstable or the point maps to no gains.
pub fn cost_surface(problem: &Problem, ctx: &RegionContext, q: &[f64], plane: &Plane) -> Vec<f64> {
    let cost = problem.cost_at(q);
    let (nx, ny) = plane.resolution;
    let nf = problem.gains_dim();
    (0..ny)
        .into_par_iter()
        .flat_map_iter(|j| {
            // One ε and one gain buffer per row: no allocation per cell.
            let mut e = plane.point(0, j);
            let mut f = vec![0.0; nf];
            let cost = &cost;
            (0..nx).map(move |i| {
                let fx = (i as f64 + 0.5) / nx as f64;
                e[plane.axes.0] =
                    plane.ranges[0][0] + fx * (plane.ranges[0][1] - plane.ranges[0][0]);
                if ctx.aug.gains_into(&ctx.transform, &e, &mut f) {
                    cost.ise(&f)
                } else {
                    f64::INFINITY
                }
            })
        })
        .collect()
}

/// Seeded draws about one point of Q, with everything the robustness view shows.
pub struct RobustnessSnapshot {
    pub report: MonteCarloReport,
    /// Closed-loop poles (plant + controller) of each draw.
    pub poles: Vec<Vec<(f64, f64)>>,
    /// Worst real part over the draws.
    pub max_real_part: f64,
    pub elapsed_s: f64,
}

/// `settings.runs` draws, ± `settings.variation` % about `center` (percent sampling), each
/// simulated and checked; trajectories kept for plotting.
pub fn robustness_about(
    problem: &Problem,
    f: &[f64],
    center: &[f64],
    settings: &MonteCarloSettings,
) -> Result<RobustnessSnapshot> {
    let start = Instant::now();
    let mut s = settings.clone();
    s.sampling = crate::core::config::Sampling::Percent;
    s.keep_trajectories = true;
    let qs = draw_points_about(problem, &s, center);
    let poles: Vec<Vec<(f64, f64)>> = qs
        .par_iter()
        .map(|q| {
            problem
                .closed_loop(&problem.qbox.point(q), f)
                .map(|cl| cl.poles())
                .unwrap_or_default()
        })
        .collect();
    let report = run_points(problem, f, qs, &s, None)?;
    let max_real_part = report
        .runs
        .iter()
        .map(|r| r.max_real_part)
        .fold(f64::NEG_INFINITY, f64::max);
    Ok(RobustnessSnapshot {
        report,
        poles,
        max_real_part,
        elapsed_s: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::config::Config;

    #[test]
    fn cost_surface_cells_are_the_exact_cost_at_their_centres() {
        let p = Problem::new(Config::paper()).unwrap();
        let checks = p.check_set();
        let ctx = RegionContext::new(&p, &checks).unwrap();
        let q = p.qbox.nominal_q();
        let plane = Plane {
            axes: (1, 2),
            ranges: [[0.0, 5.0], [0.0, 1.0]],
            base: vec![0.0, 1.0, 0.3, 3e-6, 1.0],
            resolution: (7, 5),
        };
        let values = cost_surface(&p, &ctx, &q, &plane);
        assert_eq!(values.len(), 35);
        let cost = p.cost_at(&q);
        for j in 0..5 {
            for i in 0..7 {
                let want = ctx
                    .aug
                    .gains(&ctx.transform, &plane.point(i, j))
                    .map_or(f64::INFINITY, |f| cost.ise(&f));
                assert_eq!(
                    values[j * 7 + i].to_bits(),
                    want.to_bits(),
                    "cell ({i}, {j})"
                );
            }
        }
        assert!(values.iter().any(|v| v.is_finite()) && values.iter().any(|v| v.is_infinite()));
    }
}
