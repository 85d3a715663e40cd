//! The nonlinear simulation by the exponential integrator against RK4 at a quarter of the
//! RK4 step it replaces (h = 0.125/ρ): the output within 1e-6 of its peak at every sample,
//! and the step metrics within 1e-6 relative.

use hipso::core::analysis::metrics::StepMetrics;
use hipso::core::analysis::montecarlo::{MonteCarloSettings, draw_points};
use hipso::core::config::{Config, Sampling};
use hipso::core::model::problem::Problem;
use hipso::core::sim::{
    SimSettings, Trajectory, initial_plant_state, simulate_nonlinear, simulate_nonlinear_rk4,
    spectral_radius,
};

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];
const TOL: f64 = 1e-6;

struct Errors {
    output: f64,
    metrics: f64,
}

/// Max |y − y_ref| over the samples relative to max |y_ref|, and the largest relative error of
/// the step metrics.
fn compare(a: &Trajectory, b: &Trajectory, band: f64) -> Errors {
    assert_eq!(a.len(), b.len());
    assert!(!a.diverged && !b.diverged);
    let (ya, yb) = (a.output(), b.output());
    let peak = yb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let dy = ya
        .iter()
        .zip(&yb)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    let (ma, mb) = (
        StepMetrics::from_trajectory(a, band).unwrap(),
        StepMetrics::from_trajectory(b, band).unwrap(),
    );
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(f64::MIN_POSITIVE);
    let metrics = [
        rel(ma.steady_state_error, mb.steady_state_error),
        rel(ma.time_to_peak, mb.time_to_peak),
        rel(ma.settling_time, mb.settling_time),
        rel(ma.rise_time, mb.rise_time),
        rel(ma.ise, mb.ise),
    ]
    .into_iter()
    .fold(0.0, f64::max);
    Errors {
        output: dy / peak,
        metrics,
    }
}

/// The errors of `simulate_nonlinear` at `q` against RK4 at 0.125/ρ.
fn errors_at(pb: &Problem, q: &[f64], f: &[f64], sim: &SimSettings, band: f64) -> Errors {
    let p = pb.qbox.point(q);
    let x0 = initial_plant_state(&pb.plant.linearize(&p), sim.initial_angle_rad);
    let rho = spectral_radius(&pb.closed_loop(&p, f).unwrap());
    let k = pb.tracking_controller(f).unwrap();
    let fast = simulate_nonlinear(pb, &p, &k, &x0, sim.horizon, sim.dt).unwrap();
    let fine = simulate_nonlinear_rk4(pb, &p, &k, &x0, sim.horizon, sim.dt, 0.125 / rho).unwrap();
    compare(&fast, &fine, band)
}

fn check_draws(sampling: Sampling, variation: f64, runs: usize) {
    let pb = Problem::new(Config::paper()).unwrap();
    let mut mc = MonteCarloSettings::from_config(&pb.config);
    mc.runs = runs;
    mc.sampling = sampling;
    mc.variation = variation;
    mc.nonlinear = true;
    mc.seed = 3;
    let sim = mc.sim();
    for q in draw_points(&pb, &mc) {
        let e = errors_at(&pb, &q, &PAPER_GAINS, &sim, mc.settling_band);
        eprintln!(
            "{sampling:?} {variation} %: output {:.2e}, metrics {:.2e}",
            e.output, e.metrics
        );
        assert!(e.output <= TOL, "output error {:e} at {q:?}", e.output);
        assert!(e.metrics <= TOL, "metric error {:e} at {q:?}", e.metrics);
    }
}

#[test]
fn paper_draws_match_fine_rk4() {
    check_draws(Sampling::Paper, 100.0, 3);
}

#[test]
fn twenty_percent_draws_match_fine_rk4() {
    check_draws(Sampling::Percent, 20.0, 3);
}

#[test]
fn typed_hydraulic_pendulum_matches_fine_rk4() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/plants/hydraulic-pendulum.toml"
    );
    let pb = Problem::new(Config::from_file(path).unwrap()).unwrap();
    assert!(pb.plant.nonlinear().is_some());
    let mut mc = MonteCarloSettings::from_config(&pb.config);
    mc.nonlinear = true;
    let sim = mc.sim();
    let q = pb.qbox.nominal_q();
    let e = errors_at(&pb, &q, &PAPER_GAINS, &sim, mc.settling_band);
    eprintln!("typed: output {:.2e}, metrics {:.2e}", e.output, e.metrics);
    assert!(e.output <= TOL && e.metrics <= TOL);
}

/// The corners of the paper's Q with the largest and the smallest spectral radius: the step
/// rule takes one step per millisecond at both, so the stiffest loop is checked too.
#[test]
fn stiffest_and_least_stiff_corners_match_fine_rk4() {
    let pb = Problem::new(Config::paper()).unwrap();
    let mc = MonteCarloSettings::from_config(&pb.config);
    let sim = mc.sim();
    let k = pb.qbox.dim();
    let corners: Vec<Vec<f64>> = (0..1usize << k)
        .map(|bits| {
            pb.qbox
                .params
                .iter()
                .enumerate()
                .map(|(i, u)| if bits >> i & 1 == 1 { u.hi } else { u.lo })
                .collect()
        })
        .collect();
    let rho =
        |q: &[f64]| spectral_radius(&pb.closed_loop(&pb.qbox.point(q), &PAPER_GAINS).unwrap());
    let by_rho = |a: &&Vec<f64>, b: &&Vec<f64>| rho(a).total_cmp(&rho(b));
    let stiffest = corners.iter().max_by(by_rho).unwrap();
    let softest = corners.iter().min_by(by_rho).unwrap();
    for q in [stiffest, softest] {
        let e = errors_at(&pb, q, &PAPER_GAINS, &sim, mc.settling_band);
        eprintln!(
            "corner ρ = {:.0}: output {:.2e}, metrics {:.2e}",
            rho(q),
            e.output,
            e.metrics
        );
        assert!(e.output <= TOL, "output error {:e} at {q:?}", e.output);
        assert!(e.metrics <= TOL, "metric error {:e} at {q:?}", e.metrics);
    }
}

/// Far from the equilibrium (a pendulum started at 40°, nearly as far as it recovers from)
/// and at a coarse output step (the app's animation samples at 1/60 s): the step is held to
/// the one the tests above cover, so the answer does not depend on how often it is sampled.
#[test]
fn a_large_initial_angle_at_a_coarse_output_step_matches_fine_rk4() {
    let pb = Problem::new(Config::paper()).unwrap();
    let mc = MonteCarloSettings::from_config(&pb.config);
    let q = pb.qbox.nominal_q();
    let mut worst = 0.0f64;
    for dt in [1e-4, 1e-3, 1.0 / 60.0] {
        let sim = SimSettings {
            horizon: 10.0,
            dt,
            initial_angle_rad: 40f64.to_radians(),
            nonlinear: true,
            plant_limits: true,
        };
        let e = errors_at(&pb, &q, &PAPER_GAINS, &sim, mc.settling_band);
        eprintln!(
            "40°, dt = {dt}: output {:.2e}, metrics {:.2e}",
            e.output, e.metrics
        );
        worst = worst.max(e.output).max(e.metrics);
    }
    assert!(worst <= TOL, "error {worst:e}");
}
