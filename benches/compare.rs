//! The comparison study of Section 6 (`hipso compare` with the defaults: 3 variations × 100
//! runs × 5 controllers, linear plant) and one MPC sample (the QP of the condensed MPC,
//! warm-started as in a run). The target: the whole study under 1 s on 2 cores.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::core::analysis::compare::mpc::Mpc;
use hipso::core::analysis::compare::proposed::PAPER_GAINS_PRINTED;
use hipso::core::analysis::compare::{SampledLaw, design_all, run_study};
use hipso::core::analysis::montecarlo::MonteCarloSettings;
use hipso::core::config::Config;
use hipso::core::model::problem::Problem;
use std::hint::black_box;
use std::time::Duration;

fn benches(c: &mut Criterion) {
    let problem = Problem::new(Config::paper()).expect("paper config");
    let settings = problem.config.compare.clone();
    let mut mc = MonteCarloSettings::from_config(&problem.config);
    mc.nonlinear = false;
    let controllers = design_all(&problem, &settings, &PAPER_GAINS_PRINTED).expect("designs");

    let mut g = c.benchmark_group("compare");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("study_3_variations_100_runs_5_controllers", |b| {
        b.iter(|| {
            run_study(&problem, &controllers, &mc, &settings.variations, None).expect("study")
        })
    });
    g.bench_function("designs_of_the_five_controllers", |b| {
        b.iter(|| {
            design_all(&problem, &settings, black_box(&PAPER_GAINS_PRINTED)).expect("designs")
        })
    });
    g.finish();

    let sized = settings
        .sized_to(&problem, &PAPER_GAINS_PRINTED)
        .expect("scales");
    let mpc = Mpc::design(&problem, &sized).expect("mpc");
    let n = problem.plant.order();
    let scales = mpc.state_scales().to_vec();
    // A state where the input limit binds on part of the horizon, and one where it does not.
    let far: Vec<f64> = scales.iter().map(|s| 2.0 * s).collect();
    let near: Vec<f64> = scales.iter().map(|s| 0.01 * s).collect();
    let mut run = mpc.start().expect("run");
    c.bench_function("mpc_sample_qp_active_bounds", |b| {
        b.iter(|| run.control(black_box(&far[..n]), &far[n..]).expect("qp"))
    });
    c.bench_function("mpc_sample_qp_interior", |b| {
        b.iter(|| run.control(black_box(&near[..n]), &near[n..]).expect("qp"))
    });
}

criterion_group!(compare, benches);
criterion_main!(compare);
