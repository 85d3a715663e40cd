//! The comparison study (Section 6, Tables 2–4): the Riccati, LMI and QP designs, their
//! equations and inequalities, infeasibility, nominal stability, and the study's draws.

mod support;

use hipso::core::analysis::compare::LmiVertices;
use hipso::core::analysis::compare::hinf::{HinfController, HinfProblem};
use hipso::core::analysis::compare::lmi::{LmiController, vertex_models};
use hipso::core::analysis::compare::mpc::{Mpc, discretize};
use hipso::core::analysis::compare::pi::{PiController, exact_ise};
use hipso::core::analysis::compare::proposed::{PAPER_GAINS_PRINTED, Proposed};
use hipso::core::analysis::compare::{
    CompareSettings, Controller, ControllerKind, Design, Law, SampledLaw, SampledRun,
    augment_integrator, design_all, nominal_model, run_points, run_variation, simulate,
};
use hipso::core::analysis::montecarlo::{MonteCarloSettings, draw_points};
use hipso::core::config::{Config, Sampling};
use hipso::core::error::HipsoError;
use hipso::core::model::plant::Limits;
use hipso::core::model::problem::Problem;
use hipso::core::numerics::riccati::{care_general, care_residual, dare, dare_residual, lqr};
use hipso::core::sim::{SimSettings, initial_plant_state, simulate_linear};
use nalgebra::DMatrix;

fn problem() -> Problem {
    Problem::new(Config::paper()).unwrap()
}

/// The `[compare]` section of the embedded configuration: the one source of its defaults.
fn paper_compare() -> CompareSettings {
    Config::paper().compare
}

fn short_mc(pb: &Problem, runs: usize, variation: f64) -> MonteCarloSettings {
    let mut s = MonteCarloSettings::from_config(&pb.config);
    s.runs = runs;
    s.variation = variation;
    s.sampling = Sampling::Paper;
    s.horizon = 6.0;
    s.dt = 0.01;
    s.seed = 11;
    s
}

#[test]
fn care_matches_closed_form_and_independent_solver() {
    // Double integrator, Q = I, R = 1: X = [[√3, 1], [1, √3]] (textbook closed form).
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let (x, k) = lqr(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap();
    let s3 = 3f64.sqrt();
    let exact = DMatrix::from_row_slice(2, 2, &[s3, 1.0, 1.0, s3]);
    assert!((&x - &exact).norm() < 1e-12, "{x}");
    assert!((k[(0, 0)] + 1.0).abs() < 1e-12 && (k[(0, 1)] + s3).abs() < 1e-12);
    // An unstable third-order system against SciPy's solve_continuous_are (Schur method).
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -2.0, -3.0, 1.5]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.5, 1.0]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![2.0, 1.0, 0.5]));
    let r = DMatrix::from_element(1, 1, 0.25);
    let (x, _) = lqr(&a, &b, &q, &r).unwrap();
    let scipy = DMatrix::from_row_slice(
        3,
        3,
        &[
            4.251347751204679,
            4.049552736971693,
            -0.8590103679666127,
            4.049552736971693,
            7.885567633115924,
            -1.7344984866205704,
            -0.8590103679666127,
            -1.7344984866205704,
            1.0213133042409956,
        ],
    );
    assert!((&x - &scipy).norm() < 1e-10 * scipy.norm(), "{x}");
    let g = &b * b.transpose() / 0.25;
    assert!(care_residual(&a, &g, &q, &x) < 1e-14);
}

#[test]
fn dare_matches_independent_solver() {
    let a = DMatrix::from_row_slice(3, 3, &[1.1, 0.2, 0.0, 0.0, 0.9, 0.3, 0.1, 0.0, 1.05]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.1, 0.5]);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![2.0, 1.0, 0.5]));
    let r = DMatrix::from_element(1, 1, 0.25);
    let x = dare(&a, &b, &q, &r).unwrap();
    let scipy = DMatrix::from_row_slice(
        3,
        3,
        &[
            30.241917518261275,
            12.897655584372696,
            2.4185837397735446,
            12.897655584372696,
            9.218660799798021,
            1.8308549675207677,
            2.4185837397735446,
            1.8308549675207677,
            1.5348777445792745,
        ],
    );
    assert!((&x - &scipy).norm() < 1e-10 * scipy.norm(), "{x}");
    assert!(dare_residual(&a, &b, &q, &r, &x) < 1e-13);
}

#[test]
fn care_without_stabilising_solution_is_an_error() {
    // An unstable mode that B cannot reach: no stabilising solution exists.
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1.0]);
    let g = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0]);
    let q = DMatrix::identity(2, 2);
    assert!(care_general(&a, &g, &q).is_err());
}

#[test]
fn the_hinf_peak_is_found_at_zero_frequency_and_between_grid_points() {
    // T(s) = [1; 0]/(s + 1) (K = 0, Q = 1, R = 1): its peak, exactly 1, is at ω = 0, below the
    // sweep's first grid frequency of 1e-4 rad/s (where it is 1 − 5e-9).
    let lowpass = HinfProblem {
        a: DMatrix::from_row_slice(1, 1, &[-1.0]),
        b: DMatrix::from_row_slice(1, 1, &[1.0]),
        bw: DMatrix::from_row_slice(1, 1, &[1.0]),
        q: DMatrix::identity(1, 1),
        r: 1.0,
    };
    let peak = lowpass.closed_loop_peak(&DMatrix::zeros(1, 1));
    assert!((peak - 1.0).abs() < 1e-15, "{peak}");
    // A resonance with ζ = 0.001 (bandwidth 2e-3 rad/s, narrower than the grid's spacing of
    // 7e-3 at 1 rad/s): peak 1/(2ζ√(1 − ζ²)) of |1/(s² + 2ζ s + 1)|.
    let zeta = 1e-3;
    let resonance = HinfProblem {
        a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -2.0 * zeta]),
        b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        bw: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        q: DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]),
        r: 1.0,
    };
    let peak = resonance.closed_loop_peak(&DMatrix::zeros(1, 2));
    let exact = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt());
    assert!((peak - exact).abs() < 1e-9 * exact, "{peak} vs {exact}");
}

#[test]
fn hinf_gamma_is_the_bisected_optimum_and_is_achieved() {
    let pb = problem();
    let h = HinfController::design(&pb, &paper_compare()).unwrap();
    eprintln!("{}", h.summary());
    let hp = &h.problem;
    // The Riccati equation at the design γ holds to tolerance, with X ⪰ 0.
    let res = care_residual(&hp.a, &hp.quadratic_term(h.gamma), &hp.q, &h.x);
    assert!(res < 1e-10, "residual {res:.3e}");
    assert!(h.x.clone().symmetric_eigen().eigenvalues.min() > -1e-9 * h.x.norm());
    // Just below γ_min there is no stabilising solution, just above there is.
    assert!(hp.riccati(h.gamma_min * (1.0 - 1e-4)).is_none());
    assert!(hp.riccati(h.gamma_min * (1.0 + 1e-4)).is_some());
    // The loop's measured ‖T_zw‖∞ lies between the optimum and the design level.
    assert!(
        h.achieved <= h.gamma * (1.0 + 1e-9),
        "{} > {}",
        h.achieved,
        h.gamma
    );
    assert!(
        h.achieved >= h.gamma_min * (1.0 - 1e-3),
        "{} < {}",
        h.achieved,
        h.gamma_min
    );
}

fn check_lmi_region(c: &LmiController) {
    let min_eig = c.min_block_eigenvalue();
    assert!(min_eig > -1e-7, "an LMI block has eigenvalue {min_eig:.3e}");
    let k = &c.solution.k;
    for (a, b) in &c.problem.vertices {
        for z in (a + b * k).complex_eigenvalues().iter() {
            assert!(z.re <= -c.problem.alpha + 1e-6, "pole {z} right of -alpha");
            let dist = (z.re + c.problem.c).hypot(z.im);
            assert!(dist <= c.problem.rho + 1e-6, "pole {z} outside the disk");
        }
    }
}

#[test]
fn lmi_solution_satisfies_its_inequalities() {
    let pb = problem();
    let c = LmiController::design(&pb, &paper_compare()).unwrap();
    eprintln!("{}", c.summary());
    assert_eq!(c.problem.vertices.len(), 1);
    check_lmi_region(&c);
}

#[test]
fn lmi_over_the_box_vertices_holds_at_every_corner() {
    let pb = problem();
    let mut s = paper_compare();
    s.lmi.vertices = LmiVertices::Box;
    let c = LmiController::design(&pb, &s).unwrap();
    assert_eq!(c.problem.vertices.len(), 16);
    check_lmi_region(&c);
}

#[test]
fn exact_integrator_lmi_is_reported_infeasible() {
    // λ = 0: the integrator of ε is uncontrollable (the plant's zero at s = 0), so no
    // feedback gives it a decay rate.
    let pb = problem();
    let s = CompareSettings {
        leak: 0.0,
        ..paper_compare()
    };
    match LmiController::design(&pb, &s) {
        Err(HipsoError::Infeasible { stage, .. }) => assert_eq!(stage, "LMI"),
        Err(e) => panic!("expected infeasible, got {e}"),
        Ok(c) => panic!("an infeasible LMI returned a controller: {}", c.summary()),
    }
    // The structural reason: the augmented pair is rank-deficient at s = 0 (PBH test).
    let (aa, ba) = augment_integrator(&nominal_model(&pb), 0.0);
    let mut pbh = DMatrix::zeros(5, 6);
    pbh.view_mut((0, 0), (5, 5)).copy_from(&(-&aa));
    pbh.view_mut((0, 5), (5, 1)).copy_from(&ba);
    let sv = pbh.svd(false, false).singular_values;
    assert!(sv.min() < 1e-9 * sv.max(), "{sv}");
}

#[test]
fn disjoint_pole_region_is_reported_infeasible() {
    let pb = problem();
    let mut s = paper_compare();
    s.lmi.decay_rate = 10.0;
    s.lmi.disk_center = 0.0;
    s.lmi.disk_radius = 5.0;
    assert!(matches!(
        LmiController::design(&pb, &s),
        Err(HipsoError::Infeasible { .. })
    ));
}

#[test]
fn every_design_is_stable_at_nominal() {
    let pb = problem();
    let ctrls = design_all(&pb, &paper_compare(), &PAPER_GAINS_PRINTED).unwrap();
    let kinds: Vec<ControllerKind> = ctrls.iter().map(|c| c.kind()).collect();
    assert_eq!(kinds, ControllerKind::ALL);
    let sim = SimSettings {
        horizon: 30.0,
        dt: 0.01,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let p = pb.qbox.nominal.clone();
    for c in &ctrls {
        let run = simulate(&pb, &p, c.as_ref(), &sim).unwrap();
        eprintln!("{:?}: max growth {:.4}", c.kind(), run.max_growth);
        assert!(
            run.stable && run.max_growth < 0.0,
            "{:?} unstable at nominal",
            c.kind()
        );
        assert_eq!(run.trajectory.len(), 3001);
        // It tracks: the output moves and comes back.
        let y = run.trajectory.output();
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak > 0.01, "{:?} does not respond", c.kind());
        assert!(
            y.last().unwrap().abs() < 0.1 * peak,
            "{:?} did not settle",
            c.kind()
        );
    }
}

#[test]
fn mpc_unconstrained_law_is_schur_stable_at_nominal() {
    let pb = problem();
    let s = paper_compare();
    let m = Mpc::design(&pb, &s).unwrap();
    let (kx, _) = m.unconstrained_gain();
    let (ad, bd) = discretize(&nominal_model(&pb), m.period()).unwrap();
    let acl = &ad + &bd * DMatrix::from_row_slice(1, kx.len(), &kx);
    let rho = acl
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    assert!(rho < 1.0, "spectral radius {rho}");
}

/// A static state feedback u = k·x, sampled every `period` and held in between.
struct SampledFeedback {
    k: Vec<f64>,
    period: f64,
}

impl SampledRun for &SampledFeedback {
    fn control(&mut self, x: &[f64], _x_r: &[f64]) -> Result<f64, HipsoError> {
        Ok(self.k.iter().zip(x).map(|(k, x)| k * x).sum())
    }
}

impl SampledLaw for SampledFeedback {
    fn period(&self) -> f64 {
        self.period
    }
    fn start(&self) -> Result<Box<dyn SampledRun + '_>, HipsoError> {
        Ok(Box::new(self))
    }
    fn unconstrained_gain(&self) -> (Vec<f64>, Vec<f64>) {
        (self.k.clone(), vec![0.0; 2])
    }
}

#[test]
fn a_sampled_law_is_held_between_its_samples() {
    // The PI's inner LQR gain sampled at 1 kHz, the output every 0.1 ms: at the sample
    // instants the simulation follows the discrete loop x_{k+1} = (A_d + B_d K) x_k, and the
    // input holds its value for the ten output steps in between.
    let pb = problem();
    let model = nominal_model(&pb);
    let pi = PiController::design(&pb, &paper_compare()).unwrap();
    let law = SampledFeedback {
        k: pi.inner.clone(),
        period: 1e-3,
    };
    let x0 = initial_plant_state(&model, 0.01);
    let sim = SimSettings {
        horizon: 0.2,
        dt: 1e-4,
        initial_angle_rad: 0.01,
        nonlinear: false,
        plant_limits: true,
    };
    let traj = simulate_linear(
        &pb,
        &model,
        Law::Sampled(&law),
        &x0,
        &sim,
        Limits::default(),
    )
    .unwrap();
    assert!(!traj.diverged);
    assert_eq!(traj.len(), 2001);
    let (ad, bd) = discretize(&model, law.period).unwrap();
    let k = DMatrix::from_row_slice(1, 4, &law.k);
    let acl = &ad + &bd * &k;
    let mut x = DMatrix::from_column_slice(4, 1, &x0);
    let phi = traj.signal("phi").unwrap();
    let scale = phi.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let u_scale = traj.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for step in 0..200 {
        let i = 10 * step;
        assert!(
            (phi[i] - x[1]).abs() <= 1e-9 * scale,
            "sample {step}: {} vs {}",
            phi[i],
            x[1]
        );
        let u = (&k * &x)[0];
        for j in i..i + 10 {
            assert!((traj.u[j] - traj.u[i]).abs() <= 1e-12 * traj.u[i].abs());
        }
        assert!(
            (traj.u[i] - u).abs() <= 1e-9 * u_scale,
            "{} vs {u}",
            traj.u[i]
        );
        x = &acl * x;
    }
}

#[test]
fn exact_ise_agrees_with_the_sampled_one() {
    let pb = problem();
    let model = nominal_model(&pb);
    let pi = PiController::design(&pb, &paper_compare()).unwrap();
    let exact = exact_ise(&pb, &model, &pi.ss).unwrap();
    assert!((exact - pi.ise).abs() <= 1e-12 * exact);
    let sim = SimSettings {
        horizon: 60.0,
        dt: 1e-3,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let traj = simulate(&pb, &pb.qbox.nominal, &pi, &sim)
        .unwrap()
        .trajectory;
    let m = hipso::core::analysis::metrics::StepMetrics::from_trajectory(&traj, 0.02).unwrap();
    assert!((m.ise - exact).abs() < 1e-4 * exact, "{} vs {exact}", m.ise);
    let Law::Continuous(_) = pi.law() else {
        panic!("the PI is continuous")
    };
}

#[test]
fn every_controller_sees_the_same_draws() {
    let pb = problem();
    let ctrls = design_all(&pb, &paper_compare(), &PAPER_GAINS_PRINTED).unwrap();
    let mc = short_mc(&pb, 3, 100.0);
    let qs = draw_points(&pb, &mc);
    let out = run_points(&pb, &ctrls, &qs, &mc, None).unwrap();
    assert_eq!(out.len(), 5);
    for runs in &out {
        let got: Vec<&Vec<f64>> = runs.iter().map(|r| &r.q).collect();
        let want: Vec<&Vec<f64>> = qs.iter().collect();
        assert_eq!(got, want);
    }
}

#[test]
fn study_is_identical_with_one_or_two_threads() {
    let pb = problem();
    let ctrls = design_all(&pb, &paper_compare(), &PAPER_GAINS_PRINTED).unwrap();
    let mc = short_mc(&pb, 3, 20.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run_variation(&pb, &ctrls, &mc, None).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.rows.len(), 5);
    for (ra, rb) in a.rows.iter().zip(&b.rows) {
        assert_eq!(ra.unstable_runs, rb.unstable_runs);
        let (x, y) = (&ra.average, &rb.average);
        for (u, v) in [
            (x.steady_state_error, y.steady_state_error),
            (x.time_to_peak, y.time_to_peak),
            (x.settling_time, y.settling_time),
            (x.rise_time, y.rise_time),
            (x.ise, y.ise),
        ] {
            assert_eq!(u.to_bits(), v.to_bits());
        }
    }
}

#[test]
fn unstable_runs_are_counted_not_averaged() {
    // An input limit far below what the unstable pendulum needs: the MPC loop saturates and
    // diverges. Such runs must be counted as unstable, and kept out of the averages.
    let pb = problem();
    let mut s = paper_compare();
    s.mpc.input_limit = 1e-5;
    let ctrls: Vec<Box<dyn Design>> = vec![
        Box::new(Proposed::new(&pb, &PAPER_GAINS_PRINTED).unwrap()),
        Box::new(Mpc::design(&pb, &s).unwrap()),
    ];
    let mut mc = short_mc(&pb, 2, 5.0);
    mc.horizon = 15.0;
    mc.initial_angle_deg = 2.0;
    let t = run_variation(&pb, &ctrls, &mc, None).unwrap();
    assert_eq!(t.rows[0].unstable_runs, 0);
    assert_eq!(t.rows[1].unstable_runs, 2, "{:?}", t.rows[1]);
    assert!(!t.rows[1].robust());
    assert!(t.rows[1].average.time_to_peak.is_nan());
}

#[test]
fn vertex_models_are_the_corners_of_q() {
    let pb = problem();
    let v = vertex_models(&pb, LmiVertices::Box);
    assert_eq!(v.len(), 16);
    let b1: Vec<f64> = v.iter().map(|m| m.b[3]).collect();
    let lo = b1.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = b1.iter().cloned().fold(0.0, f64::max);
    // b1 = 4 Kq β / Vt over Kq ∈ [1.02, 1.76], β ∈ [550e6, 895e6].
    assert!((lo - 4.0 * 1.02 * 550e6 / 0.468).abs() < 1e-6 * lo);
    assert!((hi - 4.0 * 1.76 * 895e6 / 0.468).abs() < 1e-6 * hi);
}

#[test]
fn embedded_compare_section_is_validated() {
    assert!(Config::paper().compare.validate().is_ok());
    let bad = Config::from_toml_str("[compare.mpc]\nhorizon = 0\n", "t");
    assert!(matches!(bad, Err(e) if e.is_bad_input()));
    let bad = Config::from_toml_str("[compare]\nbogus = 1\n", "t");
    assert!(bad.is_err());
}

#[test]
fn cli_compare_json_has_one_row_per_controller_and_variation() {
    let v = support::hipso_json(&[
        "compare",
        "--runs",
        "2",
        "--variation",
        "5,100",
        "--horizon",
        "4",
        "--seed",
        "3",
        "--json",
    ]);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 10);
    for id in ["proposed", "pi", "mpc", "hinf", "lmi"] {
        assert!(v["designs"][id]["law"].is_string(), "no design for {id}");
    }
    let ids: Vec<&str> = rows[..5]
        .iter()
        .map(|r| r["controller"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["proposed", "pi", "mpc", "hinf", "lmi"]);
    for r in rows {
        for key in [
            "variation",
            "unstable_runs",
            "steady_state_error",
            "time_to_peak",
            "settling_time",
            "rise_time",
            "mean_ise",
        ] {
            assert!(r.get(key).is_some(), "missing {key} in {r}");
        }
    }
    assert_eq!(rows[0]["variation"], 5.0);
    assert_eq!(rows[9]["variation"], 100.0);
}

#[test]
fn cli_compare_rejects_bad_input_with_exit_code_2() {
    for args in [
        vec!["compare", "--variation", "abc"],
        vec!["compare", "--runs", "0"],
        vec!["compare", "--sampling", "bogus"],
        vec!["compare", "--band", "2"],
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}

/// The MPC's QP, solved by the active-set method, against clarabel's interior point on random
/// states (many with active input limits). Ours satisfies the KKT conditions to 1e-12 and its
/// cost is never above clarabel's; the two agree to 1e-9 of the input limit, active bounds
/// included (9.4e-11 at most here, a margin of about 10). An interior point stops short of an
/// active bound by about its duality gap over the bound's multiplier, so clarabel runs with its
/// duality-gap tolerances at 1e-14 (at 1e-12 it halts up to 9.2e-9 inside a bound) and its
/// feasibility tolerance at 1e-12 (at 1e-13 some states end InsufficientProgress or
/// AlmostSolved), and only a `Solved` status is accepted.
#[test]
fn mpc_qp_is_exact_against_kkt_and_clarabel() {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    use hipso::core::numerics::boxqp::Bound;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    let pb = problem();
    let s = paper_compare();
    let m = Mpc::design(&pb, &s).unwrap();
    let nx = pb.plant.order();
    let scales = m.state_scales().to_vec();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut active_cases, mut warm_runs) = (0, 0);
    let mut worst_gap = 0.0f64;
    let mut warm: Vec<Bound> = Vec::new();
    for case in 0..300 {
        // Spread of the states: up to 4 Bryson scales, enough to saturate the input.
        let spread = 4.0 * (case as f64 / 300.0);
        let z: Vec<f64> = scales
            .iter()
            .map(|sc| sc * spread * rng.random_range(-1.0..1.0))
            .collect();
        let (qp, q) = m.qp_at(&z[..nx], &z[nx..]);
        let n = qp.dim();
        let cold = qp.solve(&q, &[]).unwrap();
        assert!(
            qp.kkt_residual(&q, &cold) < 1e-12,
            "KKT residual at case {case}"
        );
        // The warm start of a run (the last case's active set) gives the same answer.
        let warmed = qp.solve(&q, &warm).unwrap();
        warm_runs += 1;
        for (a, b) in cold.x.iter().zip(&warmed.x) {
            assert!(
                (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
                "warm start differs at {case}"
            );
        }
        warm = cold.active.clone();
        if cold.active.iter().any(|b| *b != Bound::Free) {
            active_cases += 1;
        }
        // Clarabel on the same QP: ½ UᵀHU + qᵀU, [I; −I] U ≤ [hi; −lo].
        let h = qp.hessian();
        let mut colptr = vec![0usize];
        let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
        for j in 0..n {
            for i in 0..=j {
                rowval.push(i);
                nzval.push(h[i * n + j]);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, nzval);
        let a = CscMatrix::new(
            2 * n,
            n,
            (0..=n).map(|j| 2 * j).collect(),
            (0..n).flat_map(|j| [j, n + j]).collect(),
            (0..n).flat_map(|_| [1.0, -1.0]).collect(),
        );
        let b: Vec<f64> = qp
            .upper()
            .iter()
            .copied()
            .chain(qp.lower().iter().map(|v| -v))
            .collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-14)
            .tol_gap_rel(1e-14)
            .tol_feas(1e-12)
            .max_iter(200)
            .build()
            .unwrap();
        let mut solver =
            DefaultSolver::new(&p, &q, &a, &b, &[NonnegativeConeT(2 * n)], settings).unwrap();
        solver.solve();
        assert!(
            solver.solution.status == SolverStatus::Solved,
            "clarabel at case {case}: {:?}",
            solver.solution.status
        );
        let ulim = qp.upper()[0];
        for (k, (ours, theirs)) in cold.x.iter().zip(&solver.solution.x).enumerate() {
            let d = (ours - theirs).abs() / ulim;
            worst_gap = worst_gap.max(d);
            assert!(
                d <= 1e-9,
                "case {case}, U_{k}: {ours} against clarabel's {theirs}"
            );
        }
        let cost = |x: &[f64]| {
            (0..n)
                .map(|i| x[i] * (q[i] + 0.5 * (0..n).map(|j| h[i * n + j] * x[j]).sum::<f64>()))
                .sum::<f64>()
        };
        let (ours, theirs) = (cost(&cold.x), cost(&solver.solution.x));
        assert!(
            ours <= theirs + 1e-12 * theirs.abs().max(1.0),
            "case {case}: cost {ours} above clarabel's {theirs}"
        );
    }
    assert!(
        active_cases > 100,
        "only {active_cases} of 300 cases had an active bound"
    );
    assert_eq!(warm_runs, 300);
    eprintln!("largest difference from clarabel: {worst_gap:.2e} of the input limit");
}

/// `compare --designs` gives what another tool needs to rebuild each design, and the numbers
/// are the ones the study runs.
#[test]
fn cli_compare_designs_lists_every_design() {
    let v = support::hipso_json(&["compare", "--designs", "--json"]);
    let keys = [
        ("proposed", &["gains_f"][..]),
        ("pi", &["inner_lqr_gain", "kp", "ki", "leak"][..]),
        ("hinf", &["gain_on_x_xi", "gamma_min", "gamma", "leak"][..]),
        (
            "lmi",
            &[
                "gain_on_x_xi",
                "kappa_bound",
                "decay_rate_alpha",
                "disk_radius",
            ][..],
        ),
        (
            "mpc",
            &[
                "sample_time",
                "horizon_samples",
                "input_limit",
                "q_e",
                "q_x_diagonal",
                "r",
                "terminal_cost_scaled",
            ][..],
        ),
    ];
    for (id, names) in keys {
        for n in names {
            assert!(
                !v["designs"][id][n].is_null(),
                "{id}.{n} missing in {}",
                v["designs"][id]
            );
        }
    }
    assert_eq!(
        v["designs"]["mpc"]["terminal_cost_scaled"]
            .as_array()
            .unwrap()
            .len(),
        6
    );
    // The same numbers as the designs the study uses.
    let pb = problem();
    let s = paper_compare();
    let pi = PiController::design(&pb, &s.sized_to(&pb, &PAPER_GAINS_PRINTED).unwrap()).unwrap();
    assert_eq!(v["designs"]["pi"]["kp"].as_f64().unwrap(), pi.kp);
    let text = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(["compare", "--designs"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("MPC:") && text.contains("terminal_cost_scaled ="),
        "{text}"
    );
}

/// On a plant the standard designs were not tuned for, the study runs with the designs that
/// exist and names each one left out (the ACC benchmark: the PI's damping constraint has no
/// solution there).
#[test]
fn cli_compare_on_a_typed_plant_names_the_designs_left_out() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/plants/acc-benchmark.toml"
    );
    let design = support::hipso_json(&["design", "--config", config, "--json"]);
    let gains: Vec<String> = design["gains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| format!("{:e}", g.as_f64().unwrap()))
        .collect();
    let gains = format!("--gains={}", gains.join(","));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args([
            "compare",
            "--config",
            config,
            "--runs",
            "2",
            "--horizon",
            "10",
            "--json",
        ])
        .arg(&gains)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("no PI") && stderr.contains("runs without it"),
        "{stderr}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["designs"]["pi"]["error"].is_string(), "{}", v["designs"]);
    let ids: Vec<&str> = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["controller"].as_str().unwrap())
        .collect();
    assert!(ids.contains(&"proposed") && !ids.contains(&"pi"), "{ids:?}");
}
