//! Speed targets of the design engine, on 2 cores: one exact ISE evaluation under 2 µs, the
//! full `paper` pipeline (10 particles × 50 iterations: 81 × 510 + 6561 ≈ 48k evaluations)
//! under 100 ms, and under 10 ms with a stated `design.tail_tolerance`. Measured on 2 cores,
//! load 2, two threads (README "Speed"): exact 23.7 ms, τ = 1e-6 29 ms (most tails stay
//! exact: README "The tail tolerance"), τ = 1e-4 8.3 ms (16.0 ms on one thread), and the
//! floor with no tail (t0 = ∞) 5.8 ms: Åström's table, the gains' polynomials and the PSO's
//! moves.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::core::config::Config;
use hipso::core::design::cost::IseCost;
use hipso::core::design::modes::{Hooks, Mode, design};
use hipso::core::design::pso::minimize;
use hipso::core::design::regions::RegionContext;
use hipso::core::model::problem::{Problem, rng, stream};
use std::hint::black_box;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn benches(c: &mut Criterion) {
    let p = Problem::new(Config::paper()).expect("paper config");
    let q = p.qbox.nominal_q();
    let cost = p.cost_at(&q);
    c.bench_function("ise_evaluation_t0_20s", |b| {
        b.iter(|| cost.ise(black_box(&PAPER_GAINS)))
    });
    let tol = IseCost::new(cost.polys.clone(), 20.0).with_tail_tolerance(1e-6);
    c.bench_function("ise_evaluation_t0_20s_tail_tolerance_1e-6", |b| {
        b.iter(|| tol.ise(black_box(&PAPER_GAINS)))
    });
    let inf = IseCost::new(cost.polys.clone(), f64::INFINITY);
    c.bench_function("ise_evaluation_t0_inf", |b| {
        b.iter(|| inf.ise(black_box(&PAPER_GAINS)))
    });
    c.bench_function("loop_polynomials_one_q", |b| {
        b.iter(|| p.polys_at(black_box(&q)))
    });

    let checks = p.check_set();
    let ctx = RegionContext::new(&p, &checks).expect("regions");
    let bounds = hipso::core::design::regions::PAPER_MODIFIED_BOX.to_vec();
    let settings = p.config.pso.clone();
    let f = |eps: &[f64]| {
        ctx.aug
            .gains(&ctx.transform, eps)
            .map_or(f64::INFINITY, |g| cost.ise(&g))
    };
    c.bench_function("pso_10x50_one_q", |b| {
        b.iter(|| {
            minimize(
                &f,
                &bounds,
                &settings,
                rng(1, stream::PSO, 0),
                None,
                None,
                false,
            )
            .expect("pso")
        })
    });

    let mut g = c.benchmark_group("pipeline");
    g.sample_size(20);
    g.bench_function("paper_10x50_81_cases", |b| {
        b.iter(|| design(&p, Mode::Paper, Hooks::default()).expect("design"))
    });
    // The same pipeline with the ISE's tail dropped where its bound is below 1e-6 of the total.
    let mut cfg = Config::paper();
    cfg.design.tail_tolerance = 1e-6;
    let p_tol = Problem::new(cfg).expect("paper config with tail tolerance");
    g.bench_function("paper_10x50_81_cases_tail_tolerance_1e-6", |b| {
        b.iter(|| design(&p_tol, Mode::Paper, Hooks::default()).expect("design"))
    });
    let mut cfg = Config::paper();
    cfg.design.tail_tolerance = 1e-4;
    let p_tol4 = Problem::new(cfg).expect("paper config with tail tolerance");
    g.bench_function("paper_10x50_81_cases_tail_tolerance_1e-4", |b| {
        b.iter(|| design(&p_tol4, Mode::Paper, Hooks::default()).expect("design"))
    });
    // The floor: no tail at all (t0 = ∞), so what is left is the [0, ∞) integral and the
    // pipeline's own work.
    let mut cfg = Config::paper();
    cfg.design.t0 = f64::INFINITY;
    let p_inf = Problem::new(cfg).expect("paper config with t0 = inf");
    g.bench_function("paper_10x50_81_cases_t0_inf", |b| {
        b.iter(|| design(&p_inf, Mode::Paper, Hooks::default()).expect("design"))
    });
    g.bench_function("robust_10x50", |b| {
        b.iter(|| design(&p, Mode::Robust, Hooks::default()).expect("design"))
    });
    g.finish();
}

criterion_group!(engine, benches);
criterion_main!(engine);
