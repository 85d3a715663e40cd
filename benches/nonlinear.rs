//! One nonlinear Monte Carlo run (30 s at dt = 1 ms, the paper's design at nominal q): the
//! exponential integrator of `simulate_nonlinear` against RK4 at 0.5/ρ, the stepping it
//! replaces.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::core::config::Config;
use hipso::core::model::problem::Problem;
use hipso::core::sim::{
    initial_plant_state, simulate_nonlinear, simulate_nonlinear_rk4, spectral_radius,
};
use std::hint::black_box;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn benches(c: &mut Criterion) {
    let pb = Problem::new(Config::paper()).expect("paper config");
    let p = pb.qbox.point(&pb.qbox.nominal_q());
    let x0 = initial_plant_state(&pb.plant.linearize(&p), 0.0);
    let rho = spectral_radius(&pb.closed_loop(&p, &PAPER_GAINS).expect("loop"));
    let mc = &pb.config.montecarlo;
    let (horizon, dt) = (mc.horizon, mc.dt);
    let k = pb.tracking_controller(&PAPER_GAINS).expect("controller");
    let mut g = c.benchmark_group("nonlinear_run_30s");
    g.sample_size(10);
    g.bench_function("exponential", |b| {
        b.iter(|| simulate_nonlinear(&pb, black_box(&p), &k, &x0, horizon, dt))
    });
    g.bench_function("rk4_0.5_over_rho", |b| {
        b.iter(|| simulate_nonlinear_rk4(&pb, black_box(&p), &k, &x0, horizon, dt, 0.5 / rho))
    });
    g.finish();
}

criterion_group!(nonlinear, benches);
criterion_main!(nonlinear);
