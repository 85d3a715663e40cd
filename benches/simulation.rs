//! Speed of the simulator: one linear response of the paper's loop over the Monte Carlo
//! horizon (30 s at dt = 0.01, 3001 exact steps), a loop with an input saturation (RK4), the
//! five comparison controllers at the nominal point (four continuous loops and the sampled
//! MPC), and a Monte Carlo table of 100 draws.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::core::analysis::compare::{design_all, responses_at};
use hipso::core::analysis::montecarlo::{MonteCarloSettings, run};
use hipso::core::config::Config;
use hipso::core::model::problem::Problem;
use hipso::core::sim::{SimSettings, simulate};
use std::hint::black_box;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn benches(c: &mut Criterion) {
    let p = Problem::new(Config::paper()).expect("paper config");
    let nominal = p.qbox.nominal.clone();
    let sim = SimSettings {
        horizon: 30.0,
        dt: 0.01,
        initial_angle_rad: 0.0,
        nonlinear: false,
        plant_limits: true,
    };
    let mut g = c.benchmark_group("simulation");
    let k = p.tracking_controller(&PAPER_GAINS).expect("controller");
    g.bench_function("linear_30s_dt_0.01", |b| {
        b.iter(|| simulate(&p, black_box(&nominal), &k, &sim).expect("simulate"))
    });
    // The ACC benchmark's input saturates at |u| = 1 (RK4), with gains of its robust design.
    let sat = Problem::new(Config::from_file("assets/plants/acc-benchmark.toml").expect("acc"))
        .expect("acc problem");
    let acc_gains = [
        -5.961440798187876,
        -8.57532457237595,
        -6.410595451487696,
        -4.468665543000672,
        -13.767606144219577,
    ];
    let acc_nominal = sat.qbox.nominal.clone();
    let acc_k = sat.tracking_controller(&acc_gains).expect("controller");
    g.bench_function("saturated_acc_30s_dt_0.01", |b| {
        b.iter(|| simulate(&sat, black_box(&acc_nominal), &acc_k, &sim).expect("simulate"))
    });
    let controllers = design_all(&p, &p.config.compare, &PAPER_GAINS).expect("designs");
    let q = p.qbox.nominal_q();
    g.bench_function("compare_five_at_nominal_30s", |b| {
        b.iter(|| responses_at(&p, &controllers, black_box(&q), &sim).expect("responses"))
    });
    g.sample_size(10);
    let mut mc = MonteCarloSettings::from_config(&p.config);
    mc.runs = 100;
    g.bench_function("montecarlo_100_draws", |b| {
        b.iter(|| run(&p, &PAPER_GAINS, black_box(&mc), None).expect("montecarlo"))
    });
    g.finish();
}

criterion_group!(simulation, benches);
criterion_main!(simulation);
