//! The shipped plants and example configurations: each designs with no further settings, is
//! certified over its whole box, and its internal model drives the tracking error to zero;
//! and the paper's plant refuses a step in the ways the conventions say.

use hipso::core::config::Config;
use hipso::core::design::modes::{Design, Hooks, Mode, design};
use hipso::core::design::seeded::uses_algorithm1;
use hipso::core::error::HipsoError;
use hipso::core::model::problem::Problem;
use hipso::core::sim::{SimSettings, simulate};
use hipso::core::verify::certify::{CertifySettings, Verdict};

fn load(rel: &str) -> Problem {
    let path = format!("{}/assets/{rel}", env!("CARGO_MANIFEST_DIR"));
    Problem::new(Config::from_file(&path).unwrap_or_else(|e| panic!("{rel}: {e}")))
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The design `hipso design --certify` makes: paper mode where Algorithm 1 runs, robust
/// mode for the seeded box, certified over Q.
fn design_certified(p: &Problem, max_boxes: usize) -> Design {
    let mode = if uses_algorithm1(p) {
        Mode::Paper
    } else {
        Mode::Robust
    };
    let hooks = Hooks {
        certify: Some(CertifySettings { max_boxes }),
        ..Hooks::default()
    };
    design(p, mode, hooks).unwrap()
}

#[test]
fn every_shipped_plant_designs_and_is_certified_over_its_box() {
    for name in ["hydraulic-pendulum", "acc-benchmark", "dc-servo", "maglev"] {
        let p = load(&format!("plants/{name}.toml"));
        let d = design_certified(&p, 2000);
        assert!(d.verification.robust_stable, "{name}");
        let c = d.certificate.as_ref().unwrap();
        assert_eq!(c.verdict, Verdict::Certified, "{name}: {c:?}");
        assert_eq!(c.certified_fraction, 1.0);
        assert!(d.mean_ise.is_finite() && d.mean_ise > 0.0, "{name}");
        // The seeded search where the plant has no T of its own.
        assert_eq!(d.seeded.is_none(), name == "hydraulic-pendulum", "{name}");
    }
}

/// Largest |ε| over the last `window` seconds of the nominal linear response, relative to
/// the largest |y_r| over the whole run.
fn residual_error(p: &Problem, f: &[f64], window: f64) -> f64 {
    let mc = &p.config.montecarlo;
    let sim = SimSettings {
        horizon: mc.horizon,
        dt: 0.01,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let t = simulate(p, &p.qbox.nominal, &p.tracking_controller(f).unwrap(), &sim).unwrap();
    assert!(!t.diverged);
    let yr = t.y_ref.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let end = t.t.last().copied().unwrap_or(0.0);
    let tail =
        t.t.iter()
            .zip(&t.error)
            .filter(|(s, _)| **s >= end - window)
            .fold(0.0f64, |a, (_, e)| a.max(e.abs()));
    tail / yr
}

#[test]
fn every_example_designs_and_tracks_with_zero_steady_state_error() {
    for (name, window) in [
        ("paper-sine", 2.0 * std::f64::consts::PI),
        ("cart-step", 1.0),
        ("cart-ramp", 1.0),
        ("acc-step", 1.0),
        ("acc-ramp", 1.0),
        ("acc-sine", 4.0 * std::f64::consts::PI),
    ] {
        let p = load(&format!("examples/{name}.toml"));
        let d = design_certified(&p, 2000);
        assert_eq!(
            d.certificate.as_ref().map(|c| c.verdict),
            Some(Verdict::Certified),
            "{name}"
        );
        let e = residual_error(&p, &d.gains, window);
        println!("{name}: residual error {e:.3e} of the reference's size");
        assert!(e < 1e-3, "{name}: residual error {e:e}");
    }
}

fn step_on_the_paper_plant(design_keys: &str) -> HipsoError {
    let text = format!(
        "[reference]\nd = [0.0]\nx0 = [0.1]\n[design]\n{design_keys}\nbounds = \"algorithm1\"\n\
         core_rows = [4, 5]\naugmentations = [\"up\", \"up\", \"up\", \"up\"]\n"
    );
    let p = Problem::new(Config::from_toml_str(&text, "step").unwrap()).unwrap();
    let mode = if uses_algorithm1(&p) {
        Mode::Paper
    } else {
        Mode::Robust
    };
    design(&p, mode, Hooks::default()).unwrap_err()
}

#[test]
fn the_papers_plant_refuses_a_step_of_the_pendulum_angle() {
    match step_on_the_paper_plant("transform = \"paper\"") {
        HipsoError::Invalid { field, reason } => {
            assert_eq!(field, "design.transform");
            assert!(reason.contains("r = 1"), "{reason}");
        }
        e => panic!("{e}"),
    }
    match step_on_the_paper_plant("transform = \"identity\"") {
        HipsoError::NotStabilisable(m) => assert!(m.contains("no eps_1 > 0"), "{m}"),
        e => panic!("{e}"),
    }
    // The default search says why: φ cannot be held at a constant tilt (a zero at s = 0).
    match step_on_the_paper_plant("transform = \"auto\"") {
        HipsoError::NotStabilisable(m) => assert!(m.contains("zero of the plant"), "{m}"),
        e => panic!("{e}"),
    }
}
