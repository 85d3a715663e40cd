//! Routh against eigenvalues, realization conversion, PSO on known functions, determinism
//! across thread counts, and the design's verification.

use hipso::core::config::Config;
use hipso::core::design::modes::{Hooks, Mode, design};
use hipso::core::design::pso::{HistoryObserver, PsoSettings, minimize};
use hipso::core::model::problem::{Problem, rng};
use hipso::core::model::tracking::{
    LoopPolys, Realization, ReferenceGenerator, closed_loop, convert_gains, tracking_controller,
};
use hipso::core::numerics::poly;
use rand::RngExt;
use std::sync::atomic::AtomicBool;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

#[test]
fn routh_agrees_with_eigenvalues_on_random_polynomials() {
    let mut r = rng(7, 99, 0);
    let (mut stable, mut unstable) = (0, 0);
    for _ in 0..3000 {
        let deg = 1 + (r.random::<f64>() * 8.0) as usize;
        // Roots drawn around the imaginary axis, so both verdicts are common.
        let mut p = vec![1.0];
        let mut k = 0;
        while k < deg {
            let re = 2.0 * r.random::<f64>() - 1.6;
            if k + 1 < deg && r.random::<f64>() < 0.5 {
                let im = 3.0 * r.random::<f64>();
                p = poly::mul(&p, &[1.0, -2.0 * re, re * re + im * im]);
                k += 2;
            } else {
                p = poly::mul(&p, &[1.0, -re]);
                k += 1;
            }
        }
        let scale = 0.1 + 10.0 * r.random::<f64>();
        let p: Vec<f64> = p.iter().map(|c| c * scale).collect();
        let roots = poly::roots(&p);
        let max_re = roots.iter().map(|z| z.0).fold(f64::NEG_INFINITY, f64::max);
        if max_re.abs() < 1e-6 {
            continue; // too close to call in floating point
        }
        assert_eq!(
            poly::is_hurwitz(&p),
            max_re < 0.0,
            "p = {p:?}, max Re = {max_re}"
        );
        if max_re < 0.0 {
            stable += 1;
        } else {
            unstable += 1;
        }
    }
    assert!(
        stable > 500 && unstable > 500,
        "{stable} stable, {unstable} unstable"
    );
}

#[test]
fn realizations_give_the_same_loop() {
    let p = Problem::new(Config::paper()).unwrap();
    let point = p.qbox.point(&p.qbox.nominal_q());
    let model = p.plant.linearize(&point);
    let aug = convert_gains(
        &PAPER_GAINS,
        Realization::Printed,
        Realization::Augmented,
        &p.reference,
    )
    .unwrap();
    // docs/conventions.md: f_aug = [d1 f1 − d2 f2, f1, f3..f6].
    assert!((aug[0] - (2.0 * 0.0 - 1.0 * 192.023)).abs() < 1e-12);
    assert!((aug[1] - 0.0).abs() < 1e-12);
    let back = convert_gains(
        &aug,
        Realization::Augmented,
        Realization::Printed,
        &p.reference,
    )
    .unwrap();
    for (a, b) in back.iter().zip(&PAPER_GAINS) {
        assert!((a - b).abs() < 1e-12);
    }
    // Same characteristic polynomial from both realizations' W*.
    let pa = LoopPolys::new(&model, &p.reference, Realization::Augmented).char_poly(&aug);
    let pp = LoopPolys::new(&model, &p.reference, Realization::Printed).char_poly(&PAPER_GAINS);
    for (a, b) in pa.iter().zip(&pp) {
        assert!(
            (a - b).abs() <= 1e-10 * a.abs().max(1.0),
            "{pa:?} vs {pp:?}"
        );
    }
    // Same poles, against the eigenvalues of the assembled loop.
    let controller = tracking_controller(&p.reference, Realization::Augmented, &aug);
    let poles = closed_loop(&model, &controller).unwrap().poles();
    let mut roots = poly::roots(&pp);
    roots.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    for (e, z) in poles.iter().zip(&roots) {
        assert!((e.0 - z.0).abs() < 1e-6 * e.0.abs().max(1.0));
    }
    // A third-order reference: the round trip holds for any r.
    let r3 = ReferenceGenerator {
        d: vec![3.0, 3.0, 1.0],
        x0: vec![0.0, 0.0, 1.0],
    };
    let f = [0.3, -1.2, 2.5, 1.0, 2.0, 3.0, 4.0];
    let a3 = convert_gains(&f, Realization::Printed, Realization::Augmented, &r3).unwrap();
    let b3 = convert_gains(&a3, Realization::Augmented, Realization::Printed, &r3).unwrap();
    for (a, b) in b3.iter().zip(&f) {
        assert!((a - b).abs() < 1e-12);
    }
}

fn settings(particles: usize, iterations: usize) -> PsoSettings {
    let c = Config::paper();
    let mut s = c.pso.clone();
    s.particles = particles;
    s.iterations = iterations;
    s
}

#[test]
fn pso_finds_the_minimum_of_known_functions() {
    let sphere = |x: &[f64]| x.iter().map(|v| (v - 0.3) * (v - 0.3)).sum::<f64>();
    let b = vec![[-5.0, 5.0]; 4];
    let r = minimize(
        &sphere,
        &b,
        &settings(30, 200),
        rng(1, 2, 0),
        None,
        None,
        true,
    )
    .unwrap();
    assert!(r.best_cost < 1e-8, "sphere: {}", r.best_cost);
    assert!(r.best.iter().all(|v| (v - 0.3).abs() < 1e-3));
    // Rosenbrock in 2-D, minimum 0 at (1, 1).
    let rosen = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
    let r = minimize(
        &rosen,
        &[[-2.0, 2.0], [-1.0, 3.0]],
        &settings(40, 400),
        rng(1, 2, 1),
        None,
        None,
        false,
    )
    .unwrap();
    assert!(
        r.best_cost < 1e-4,
        "rosenbrock: {} at {:?}",
        r.best_cost,
        r.best
    );
    // Best cost never increases.
    assert!(r.best_history.windows(2).all(|w| w[1] <= w[0]));
    assert_eq!(r.evaluations, 40 * 401);
}

#[test]
fn pso_streams_every_iteration_and_can_be_cancelled() {
    let f = |x: &[f64]| x[0] * x[0];
    let mut obs = HistoryObserver::default();
    minimize(
        &f,
        &[[-1.0, 1.0]],
        &settings(5, 7),
        rng(3, 2, 0),
        Some(&mut obs),
        None,
        false,
    )
    .unwrap();
    assert_eq!(obs.0.len(), 8);
    assert_eq!(obs.0[0].positions.len(), 5);
    assert!(
        obs.0
            .iter()
            .all(|r| r.positions.iter().all(|x| (-1.0..=1.0).contains(&x[0])))
    );
    let cancel = AtomicBool::new(true);
    let e = minimize(
        &f,
        &[[-1.0, 1.0]],
        &settings(5, 7),
        rng(3, 2, 0),
        None,
        Some(&cancel),
        false,
    );
    assert!(matches!(e, Err(hipso::core::error::HipsoError::Cancelled)));
    // NaN costs count as +∞, never as a best.
    let nan = |x: &[f64]| if x[0] > 0.0 { f64::NAN } else { -x[0] };
    let r = minimize(
        &nan,
        &[[-1.0, 1.0]],
        &settings(8, 20),
        rng(3, 2, 1),
        None,
        None,
        false,
    )
    .unwrap();
    assert!(r.best_cost.is_finite() && r.best[0] <= 0.0);
}

fn small_config() -> Config {
    Config::from_toml_str(
        "[pso]\nparticles = 6\niterations = 10\n[design]\nsamples = 20\n",
        "test",
    )
    .unwrap()
}

#[test]
fn designs_are_bit_identical_with_one_or_two_threads() {
    for mode in [Mode::Paper, Mode::Robust] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let p = Problem::new(small_config()).unwrap();
                design(&p, mode, Hooks::default()).unwrap()
            })
        };
        let (a, b) = (run(1), run(2));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.gains), bits(&b.gains), "{mode:?}");
        assert_eq!(a.mean_ise.to_bits(), b.mean_ise.to_bits());
        assert_eq!(bits(&a.case_best_costs), bits(&b.case_best_costs));
        assert_eq!(bits(&a.candidate_mean_costs), bits(&b.candidate_mean_costs));
    }
}

#[test]
fn paper_pipeline_counts_and_verifies() {
    let p = Problem::new(small_config()).unwrap();
    let d = design(&p, Mode::Paper, Hooks::default()).unwrap();
    // 81 inner runs of 6 × (10 + 1) evaluations, plus the 81 × 81 cross-evaluation.
    assert_eq!(d.evaluations, 81 * 6 * 11 + 81 * 81);
    assert_eq!(d.case_best_costs.len(), 81);
    assert!(d.verification.robust_stable && d.verification.max_real_part < 0.0);
    assert_eq!(d.verification.checked_points, 81 + 20);
    let chosen = d.chosen_case.unwrap();
    // The chosen candidate has the least finite average among the verified ones.
    assert!(
        d.candidate_mean_costs
            .iter()
            .all(|c| !c.is_finite() || *c >= d.candidate_mean_costs[chosen])
    );
    // The chosen gains are the inner best of their own case, and their reported mean is
    // their mean ISE over the grid.
    let grid = p.grid();
    assert_eq!(
        d.case_best_costs[chosen],
        p.cost_at(&grid[chosen]).ise(&d.gains)
    );
    let mean: f64 = grid.iter().map(|q| p.cost_at(q).ise(&d.gains)).sum::<f64>() / 81.0;
    assert!((mean - d.mean_ise).abs() <= 1e-14 * mean);
}

#[test]
fn unstable_candidates_cost_infinity_never_nan() {
    let p = Problem::new(Config::paper()).unwrap();
    let c = p.cost_at(&p.qbox.nominal_q());
    for f in [
        [0.0; 6],
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
        [f64::NAN; 6],
        [0.0, 192.023, 20.6716, 23.6, -12.2, -2.3e-6],
    ] {
        let v = c.ise(&f);
        assert!(v == f64::INFINITY, "{f:?} -> {v}");
    }
    assert!(c.ise(&PAPER_GAINS).is_finite());
}

#[test]
fn an_unstabilisable_problem_is_reported_as_such() {
    // Gains forced into a box where every candidate is unstable (positive P_L feedback).
    let cfg = Config::from_toml_str(
        "[pso]\nparticles = 4\niterations = 3\n[design]\nsamples = 5\nbounds = [[0.0, 0.1], [0.0, 0.1], [0.0, 0.1], [-1.0, -0.5], [0.5, 1.0]]\n",
        "test",
    )
    .unwrap();
    let p = Problem::new(cfg).unwrap();
    let e = design(&p, Mode::Paper, Hooks::default()).unwrap_err();
    assert!(
        matches!(e, hipso::core::error::HipsoError::NotStabilisable(_)),
        "{e}"
    );
}
