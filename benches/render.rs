//! Speed targets of the app (issue "The interactive GPU app"), on 2 cores and lavapipe:
//! one headless 1280×800 frame of any view under 100 ms; the 256×256 cost surface for one q
//! under 50 ms; the 100-draw robustness snapshot within one 60 fps frame (16.7 ms).

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::app::View;
use hipso::app::headless::{Renderer, headless_app, set_frame};
use hipso::core::analysis::explore::{Plane, cost_surface, robustness_about};
use hipso::core::analysis::montecarlo::MonteCarloSettings;
use hipso::core::config::Config;
use hipso::core::design::regions::{PAPER_MODIFIED_BOX, RegionContext};
use hipso::core::model::problem::Problem;
use std::hint::black_box;

const PAPER_GAINS: [f64; 6] = [0.0, 192.023, 20.6716, -23.60723, -12.2377, -2.3109e-6];

fn compute(c: &mut Criterion) {
    let p = Problem::new(Config::paper()).expect("config");
    let checks = p.check_set();
    let ctx = RegionContext::new(&p, &checks).expect("regions");
    let q = p.qbox.nominal_q();
    let plane = Plane {
        axes: (1, 2),
        ranges: [PAPER_MODIFIED_BOX[1], PAPER_MODIFIED_BOX[2]],
        base: vec![0.0, 1.158, 0.323, 3e-6, 1.0],
        resolution: (256, 256),
    };
    let mut g = c.benchmark_group("app_compute");
    g.sample_size(20);
    g.bench_function("cost_surface_256x256_one_q", |b| {
        b.iter(|| cost_surface(&p, &ctx, black_box(&q), &plane))
    });
    let mut s = MonteCarloSettings::from_config(&p.config);
    s.runs = 100;
    s.variation = 20.0;
    s.horizon = 20.0;
    s.dt = 0.02;
    g.bench_function("robustness_100_draws", |b| {
        b.iter(|| robustness_about(&p, &PAPER_GAINS, black_box(&q), &s, None).expect("draws"))
    });
    g.finish();
}

fn frames(c: &mut Criterion) {
    let mut r = match Renderer::new() {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    let mut g = c.benchmark_group("headless_frame_1280x800");
    g.sample_size(10);
    for view in View::ALL {
        let mut app = headless_app(Config::paper(), view).expect("app");
        set_frame(&mut app, usize::MAX);
        g.bench_function(view.name(), |b| {
            b.iter(|| r.frame(&mut app, [1280, 800], 0.0).expect("frame"))
        });
    }
    g.finish();
}

criterion_group!(app, compute, frames);
criterion_main!(app);
