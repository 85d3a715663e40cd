//! Plants written in the configuration against the built-in one: one exact ISE evaluation at
//! the nominal q and the full robust-mode design, on the built-in hydraulic pendulum, its
//! typed twin (`assets/plants/hydraulic-pendulum.toml`, to be within 1.5× of the built-in)
//! and each shipped plant, plus the certificate of each shipped plant's design and the
//! nonlinear simulation of the two hydraulic pendulums.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::core::config::Config;
use hipso::core::design::modes::{Hooks, Mode, design};
use hipso::core::design::seeded::uses_algorithm1;
use hipso::core::model::problem::Problem;
use hipso::core::sim::{SimSettings, simulate};
use hipso::core::verify::certify::{CertifySettings, certify};
use std::hint::black_box;

fn plant(name: &str) -> Problem {
    let path = format!("{}/assets/plants/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Problem::new(Config::from_file(&path).expect("plant file")).expect("problem")
}

fn benches(c: &mut Criterion) {
    let cases: Vec<(&str, Problem)> = vec![
        (
            "builtin-hydraulic-pendulum",
            Problem::new(Config::paper()).expect("paper"),
        ),
        ("typed-hydraulic-pendulum", plant("hydraulic-pendulum")),
        ("acc-benchmark", plant("acc-benchmark")),
        ("dc-servo", plant("dc-servo")),
        ("maglev", plant("maglev")),
    ];
    let mut ise = c.benchmark_group("ise_evaluation");
    for (name, p) in &cases {
        let d = design(p, Mode::Robust, Hooks::default()).expect("design");
        let cost = p.cost_at(&p.qbox.nominal_q());
        ise.bench_function(*name, |b| b.iter(|| cost.ise(black_box(&d.gains))));
    }
    ise.finish();
    let mut g = c.benchmark_group("robust_design");
    g.sample_size(10);
    for (name, p) in &cases {
        g.bench_function(*name, |b| {
            b.iter(|| design(p, Mode::Robust, Hooks::default()).expect("design"))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("certify_design");
    g.sample_size(10);
    for (name, p) in &cases {
        let mode = if uses_algorithm1(p) {
            Mode::Paper
        } else {
            Mode::Robust
        };
        let d = design(p, mode, Hooks::default()).expect("design");
        let s = CertifySettings::default();
        g.bench_function(*name, |b| {
            b.iter(|| certify(p, black_box(&d.gains), &s, None))
        });
    }
    g.finish();
    // The nonlinear simulation (RK4 at about 4e-5 s) of the paper's design, 5 s.
    let mut g = c.benchmark_group("nonlinear_simulation_5s");
    g.sample_size(10);
    for (name, p) in &cases[..2] {
        let f = hipso::core::model::tracking::PAPER_GAINS;
        let s = SimSettings {
            horizon: 5.0,
            dt: 0.001,
            initial_angle_rad: 0.0,
            nonlinear: true,
            plant_limits: true,
        };
        let k = p.tracking_controller(&f).expect("controller");
        g.bench_function(*name, |b| {
            b.iter(|| simulate(p, &p.qbox.nominal, &k, &s).expect("simulation"))
        });
    }
    g.finish();
}

criterion_group!(typed, benches);
criterion_main!(typed);
