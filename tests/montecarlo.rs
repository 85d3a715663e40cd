//! Simulation, step metrics and Monte Carlo validation of the paper's design.

use hipso::core::analysis::metrics::StepMetrics;
use hipso::core::analysis::montecarlo::{self, MonteCarloSettings, write_csv};
use hipso::core::config::{Config, Sampling};
use hipso::core::model::problem::Problem;
use hipso::core::sim::{SimSettings, simulate, simulate_nonlinear};

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn problem() -> Problem {
    Problem::new(Config::paper()).unwrap()
}

fn nominal_p(pb: &Problem) -> hipso::core::model::coords::Params {
    pb.qbox.point(&pb.qbox.nominal_q())
}

fn settings(runs: usize, sampling: Sampling, variation: f64) -> MonteCarloSettings {
    let mut s = MonteCarloSettings::from_config(&problem().config);
    s.runs = runs;
    s.sampling = sampling;
    s.variation = variation;
    s.dt = 1e-2;
    s.seed = 7;
    s
}

#[test]
fn nonlinear_model_agrees_with_linear_for_small_angles() {
    let pb = problem();
    let p = nominal_p(&pb);
    let mut s = SimSettings {
        horizon: 20.0,
        dt: 1e-2,
        initial_angle_rad: 0.5f64.to_radians(),
        nonlinear: false,
        plant_limits: true,
    };
    let lin = simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).unwrap();
    s.nonlinear = true;
    let nl = simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).unwrap();
    assert!(!lin.diverged && !nl.diverged);
    assert_eq!(lin.len(), nl.len());
    assert_eq!(lin.len(), 2001);
    assert!((lin.t[2000] - 20.0).abs() < 1e-12);
    let phi_l = lin.signal("phi").unwrap();
    let phi_n = nl.signal("phi").unwrap();
    assert!((phi_l[0] - 0.5f64.to_radians()).abs() < 1e-15);
    assert!((phi_n[0] - 0.5f64.to_radians()).abs() < 1e-15);
    let max_l = phi_l.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let max_d = phi_l
        .iter()
        .zip(phi_n)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!(
        "max |phi_lin| = {max_l:.6e}, max |phi_nl - phi_lin| = {max_d:.6e} ({:.4} %)",
        100.0 * max_d / max_l
    );
    // The paper's design lags y_r = t e^-t badly (peak about 0.1 rad against 1/e): check it
    // is the response expected, not a fallen or frozen pendulum.
    assert!(max_l > 0.08 && max_l < 0.12, "{max_l}");
    assert!(max_d < 0.01 * max_l, "{max_d} vs {max_l}");
    for tr in [&lin, &nl] {
        let e_end = tr.error.last().unwrap().abs();
        eprintln!("|e(20 s)| = {e_end:.3e}");
        assert!(e_end < 1e-3, "{e_end}");
    }
    // Cart position: the linear one integrates x1', the nonlinear one is the state x1.
    let x_l = lin.signal("cart_position").unwrap();
    let x_n = nl.signal("cart_position").unwrap();
    let xmax = x_l.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let xd = x_l
        .iter()
        .zip(x_n)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("max |x1_lin| = {xmax:.6e}, max |x1_nl - x1_lin| = {xd:.6e}");
    assert!(xd < 0.05 * xmax, "{xd} vs {xmax}");
}

#[test]
fn nonlinear_model_converges_to_linear_at_small_amplitude() {
    // With y_r scaled by 1e-3 the nonlinear terms vanish: what is left is the integration
    // error of RK4 at h = 0.5/rho, which must be far below the 1 % of the test above.
    let cfg = Config::from_toml_str("[reference]\nx0 = [0.0, 1e-3]\n", "test").unwrap();
    let pb = Problem::new(cfg).unwrap();
    let p = nominal_p(&pb);
    let mut s = SimSettings {
        horizon: 10.0,
        dt: 1e-2,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let lin = simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).unwrap();
    s.nonlinear = true;
    let nl = simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).unwrap();
    let (phi_l, phi_n) = (&lin.signals[0], &nl.signals[0]);
    let max_l = phi_l.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let max_d = phi_l
        .iter()
        .zip(phi_n)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(max_d < 1e-5 * max_l, "{max_d} vs {max_l}");
    let du = lin
        .u
        .iter()
        .zip(&nl.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    let umax = lin.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(du < 1e-4 * umax, "{du} vs {umax}");
}

#[test]
fn nonlinear_needs_a_nonlinear_model_and_valid_inputs() {
    let pb = problem();
    let p = nominal_p(&pb);
    assert!(
        pb.tracking_controller(&PAPER_GAINS[..5])
            .unwrap_err()
            .is_bad_input()
    );
    let k = pb.tracking_controller(&PAPER_GAINS).unwrap();
    let err = simulate_nonlinear(&pb, &p, &k, &[0.0; 3], 1.0, 0.1).unwrap_err();
    assert!(err.is_bad_input());
    let s = SimSettings {
        horizon: 1.0,
        dt: 0.0,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    assert!(simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).is_err());
}

#[test]
fn paper_design_metrics_at_nominal_match_table_2() {
    let pb = problem();
    let p = nominal_p(&pb);
    let s = SimSettings {
        horizon: 30.0,
        dt: 1e-3,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let tr = simulate(&pb, &p, &pb.tracking_controller(&PAPER_GAINS).unwrap(), &s).unwrap();
    assert!(!tr.diverged);
    let m2 = StepMetrics::from_trajectory(&tr, 0.02).unwrap();
    let m1 = StepMetrics::from_trajectory(&tr, 0.01).unwrap();
    eprintln!("band 2 %: {m2:?}");
    eprintln!("band 1 %: {m1:?}");
    assert!(
        (m2.time_to_peak / 1.1604 - 1.0).abs() < 0.02,
        "{}",
        m2.time_to_peak
    );
    assert!(
        (m2.rise_time / 0.5602 - 1.0).abs() < 0.02,
        "{}",
        m2.rise_time
    );
    assert!(m1.settling_time > m2.settling_time);
    assert!(m2.steady_state_error < 1e-3);
    // The sampled ISE agrees with the exact cost over the same horizon.
    let exact = hipso::core::design::cost::IseCost::new(pb.polys_at(&pb.qbox.nominal_q()), 30.0)
        .ise(&PAPER_GAINS);
    assert!((m2.ise / exact - 1.0).abs() < 1e-4, "{} vs {exact}", m2.ise);
}

#[test]
fn monte_carlo_is_identical_for_any_thread_count() {
    let pb = problem();
    let run = |threads: usize, s: &MonteCarloSettings| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| montecarlo::run(&pb, &PAPER_GAINS, s, None).unwrap())
    };
    let mut lin = settings(10, Sampling::Uniform, 100.0);
    lin.keep_trajectories = true;
    let mut nl = settings(4, Sampling::Percent, 20.0);
    nl.nonlinear = true;
    nl.horizon = 2.0;
    nl.initial_angle_deg = 0.5;
    for s in [&lin, &nl] {
        let a = run(1, s);
        let b = run(2, s);
        assert_eq!(a.runs.len(), s.runs);
        assert_eq!(a.unstable_runs, 0, "the paper's design is stable on Q");
        let ja = serde_json::to_string(&a).unwrap();
        let jb = serde_json::to_string(&b).unwrap();
        assert!(ja == jb, "reports differ between 1 and 2 threads");
        let mut ca = Vec::new();
        let mut cb = Vec::new();
        write_csv(&a, &mut ca).unwrap();
        write_csv(&b, &mut cb).unwrap();
        assert_eq!(ca, cb);
        let csv = String::from_utf8(ca).unwrap();
        assert_eq!(csv.lines().count(), s.runs + 1);
        assert!(
            csv.starts_with(
                "run,Kq [m^2/s],Cleak [m^5/(N s)],Kc [m^5/(N s)],beta [Pa],stable,diverged,max_real_part [1/s],steady_state_error [rad],"
            ),
            "{}",
            csv.lines().next().unwrap_or_default()
        );
    }
}

#[test]
fn progress_reports_every_run() {
    let pb = problem();
    let s = settings(10, Sampling::Paper, 5.0);
    let calls = std::sync::Mutex::new(Vec::new());
    let cb = |k: usize| calls.lock().unwrap().push(k);
    let rep = montecarlo::run(&pb, &PAPER_GAINS, &s, Some(&cb)).unwrap();
    let mut c = calls.into_inner().unwrap();
    c.sort_unstable();
    assert_eq!(c, (1..=10).collect::<Vec<_>>());
    assert!(rep.average.time_to_peak.is_finite());
    assert!(rep.runs.iter().all(|r| r.trajectory.is_none()));
}

#[test]
fn sampling_modes_stay_in_their_ranges() {
    let pb = problem();
    let s = settings(200, Sampling::Paper, 5.0);
    let qs = montecarlo::draw_points(&pb, &s);
    assert_eq!(qs.len(), 200);
    for q in &qs {
        for (v, u) in q.iter().zip(&pb.qbox.params) {
            assert!(
                *v >= u.lo && *v <= u.lo + 0.05 * (u.hi - u.lo),
                "{}: {v}",
                u.name
            );
        }
    }
    // Same seed, same points; another seed, other points.
    assert_eq!(qs, montecarlo::draw_points(&pb, &s));
    let mut s2 = s.clone();
    s2.seed += 1;
    assert_ne!(qs, montecarlo::draw_points(&pb, &s2));

    let s = settings(200, Sampling::Percent, 20.0);
    for q in montecarlo::draw_points(&pb, &s) {
        for (v, u) in q.iter().zip(&pb.qbox.params) {
            let nom = pb.qbox.nominal[u.index];
            let half = if nom != 0.0 {
                0.2 * nom
            } else {
                0.2 * (u.hi - u.lo)
            };
            assert!(
                *v >= (nom - half).max(0.0) && *v <= nom + half,
                "{}: {v}",
                u.name
            );
        }
    }
    let s = settings(200, Sampling::Uniform, 5.0);
    let qs = montecarlo::draw_points(&pb, &s);
    for q in &qs {
        for (v, u) in q.iter().zip(&pb.qbox.params) {
            assert!(*v >= u.lo && *v <= u.hi);
        }
    }
    // Uniform really covers the range, not only the lower 5 %.
    let k = &pb.qbox.params[0];
    assert!(qs.iter().any(|q| q[0] > k.lo + 0.5 * (k.hi - k.lo)));
}

#[test]
fn settings_are_validated() {
    let pb = problem();
    let mut s = settings(0, Sampling::Paper, 5.0);
    let e = montecarlo::run(&pb, &PAPER_GAINS, &s, None).unwrap_err();
    assert!(e.to_string().contains("`montecarlo.runs`"), "{e}");
    s.runs = 1;
    s.variation = -1.0;
    let e = montecarlo::run(&pb, &PAPER_GAINS, &s, None).unwrap_err();
    assert!(e.to_string().contains("`montecarlo.variation`"), "{e}");
    s.runs = 3;
    s.variation = 20.0;
    s.validate().unwrap();
}

#[test]
fn unstable_runs_are_counted_and_skipped() {
    let pb = problem();
    // Without the φ feedback the loop has a slow unstable pole (about +0.44 at nominal): the
    // nonlinear pendulum falls over within the horizon.
    let mut slow = PAPER_GAINS;
    slow[3] = 0.0;
    // A sign error in the φ' gain gives a fast one (about +6e3): non-finite within one step.
    let mut fast = PAPER_GAINS;
    fast[4] = -fast[4];
    let mut s = settings(3, Sampling::Uniform, 100.0);
    s.nonlinear = true;
    s.horizon = 20.0;
    s.initial_angle_deg = 0.5;
    s.keep_trajectories = true;
    for (f, falls) in [(slow, true), (fast, false)] {
        let rep = montecarlo::run(&pb, &f, &s, None).unwrap();
        assert_eq!(rep.unstable_runs, 3);
        assert!(rep.average.time_to_peak.is_nan());
        for r in &rep.runs {
            assert!(!r.stable && r.metrics.is_none() && r.max_real_part > 0.0);
            let tr = r.trajectory.as_ref().unwrap();
            assert!(r.diverged && tr.diverged && tr.len() < 2001);
            let phi_end = tr.signals[0].last().unwrap().abs();
            if falls {
                // Stopped at |φ| > π/2 or when the pressure ran past the bound on the way.
                assert!(phi_end > 0.5, "{phi_end}");
            } else {
                assert!(tr.len() <= 2, "{}", tr.len());
            }
            assert!(tr.signals.iter().flatten().all(|v| v.is_finite()));
        }
        let mut csv = Vec::new();
        write_csv(&rep, &mut csv).unwrap();
        let csv = String::from_utf8(csv).unwrap();
        let row = csv.lines().nth(1).unwrap();
        assert!(row.contains(",false,") && row.ends_with(",,,,"), "{row}");
    }
    // Without trajectories an unstable run is not simulated at all.
    s.keep_trajectories = false;
    let rep = montecarlo::run(&pb, &fast, &s, None).unwrap();
    assert!(
        rep.runs
            .iter()
            .all(|r| !r.stable && !r.diverged && r.trajectory.is_none())
    );
}

#[test]
fn each_runs_peaks_and_their_worst_are_reported_for_the_constraints() {
    // The paper's loop with a (loose) stroke constraint: every run carries its peak |u| and
    // its peak |cart_position|, and the report's worst is the largest over the stable runs,
    // the same as a look at the kept trajectories.
    let text = "[design.constraints]\npeak_signal = { name = \"cart_position\", max = 100.0 }\n";
    let pb = Problem::new(Config::from_toml_str(text, "t").unwrap()).unwrap();
    let mut s = settings(6, Sampling::Uniform, 0.0);
    s.keep_trajectories = true;
    let r = hipso::core::analysis::montecarlo::run(&pb, &PAPER_GAINS, &s, None).unwrap();
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut worst = (0.0f64, 0.0f64);
    for run in &r.runs {
        let t = run.trajectory.as_ref().unwrap();
        assert_eq!(run.peak_input, peak(&t.u));
        let cart = peak(t.signal("cart_position").unwrap());
        assert_eq!(run.peak_signal, Some(cart));
        worst = (worst.0.max(run.peak_input), worst.1.max(cart));
    }
    assert_eq!(r.worst_peak_input.unwrap().0, worst.0);
    let (name, v, _) = r.worst_peak_signal.clone().unwrap();
    assert_eq!((name.as_str(), v), ("cart_position", worst.1));
    // The paper's cart runs off: metres, not the 0.25 m stroke.
    assert!(v > 1.0, "{v}");
    // Without a constraint no signal is watched.
    let plain = hipso::core::analysis::montecarlo::run(&problem(), &PAPER_GAINS, &s, None).unwrap();
    assert!(plain.worst_peak_signal.is_none());
    assert!(plain.runs.iter().all(|r| r.peak_signal.is_none()));
}
