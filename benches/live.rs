//! Live under load: a slider drag answered within one 30 fps frame (33 ms) at p95.
//!
//! Drives the real app state and worker (background pools, headless): each sample changes one
//! slider, waits for the robustness draws of that q (100 draws: traces, poles, metrics) and
//! renders the frame that shows them (robustness view, 1280×800, one UI pass as the window
//! runs it, read back so the frame is complete). Meanwhile the heat map is asked for at every
//! q, the certified map is restarted every few drags, and the comparison table is recomputed
//! whenever it ends: the heavy lane always has work. Moves come one per 30 fps frame, as a
//! mouse drag gives them; the heavy lane runs in the time each leaves over, and the CPU time
//! its threads used is reported beside the latencies. Two cases: the paper's Q (the design
//! done), and L made uncertain ±40 % (its 3^5-case paper-mode design runs in the background
//! too). Prints p50 and p95 of the samples after criterion's own report.

use criterion::{Criterion, criterion_group, criterion_main};
use hipso::app::headless::Renderer;
use hipso::app::jobs::JobKind;
use hipso::app::{Command, Execution, HipsoApp, View};
use hipso::core::config::Config;
use std::collections::HashMap;
use std::time::{Duration, Instant};

const SIZE: [u32; 2] = [1280, 800];
/// One slider move per 30 fps frame.
const DRAG_PERIOD: Duration = Duration::from_micros(33_333);

fn wait(app: &mut HipsoApp, done: impl Fn(&HipsoApp) -> bool) {
    let start = Instant::now();
    while !done(app) && start.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(5));
        app.poll();
    }
}

/// CPU seconds used so far by each of this process's threads whose name starts with `prefix`,
/// by thread id (Linux's /proc; None elsewhere).
fn thread_cpu_s(prefix: &str) -> Option<HashMap<String, f64>> {
    let mut out = HashMap::new();
    for task in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if !comm.starts_with(prefix) {
            continue;
        }
        let stat = std::fs::read_to_string(task.path().join("stat")).unwrap_or_default();
        // The fields after the parenthesised name start at the state (field 3): utime and
        // stime are fields 14 and 15, in USER_HZ ticks (100 on every Linux in use).
        let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        out.insert(
            task.file_name().to_string_lossy().into_owned(),
            (ticks(11) + ticks(12)) as f64 / 100.0,
        );
    }
    Some(out)
}

/// CPU seconds the threads in `now` used since `before` (threads started since count whole;
/// threads that ended are not counted).
fn cpu_since(before: &HashMap<String, f64>, now: &HashMap<String, f64>) -> f64 {
    now.iter()
        .map(|(tid, s)| s - before.get(tid).copied().unwrap_or(0.0))
        .sum()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Keep the heavy lane busy: the comparison table when it is not running, the certified map
/// every eighth drag. Returns whether a table was started (the one before it had ended).
fn keep_heavy_busy(app: &mut HipsoApp, k: usize) -> bool {
    let start = !app.slot(JobKind::CompareTable).busy() && !app.comparison().table_wanted;
    if start {
        app.apply(Command::ComputeTable);
    }
    if k.is_multiple_of(8) {
        app.apply(Command::ShowMap(false));
        app.apply(Command::ShowMap(true));
    }
    start
}

fn drag(c: &mut Criterion) {
    let mut r = match Renderer::new() {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    let mut l_uncertain = Config::paper();
    l_uncertain.uncertainty.insert("L".into(), vec![0.18, 0.42]);
    let cases = [
        ("paper_q", Config::paper(), "Kq"),
        ("l_uncertain_40pct", l_uncertain, "L"),
    ];
    let mut g = c.benchmark_group("live_drag_1280x800");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(20));
    let mut report = Vec::new();
    for (name, config, param) in cases {
        let mut app = HipsoApp::new(config, Execution::Background).expect("app");
        app.set_show_timings(false);
        app.apply(Command::SetView(View::Robustness));
        app.apply(Command::SetPlaying(false));
        let index = app
            .problem()
            .qbox
            .params
            .iter()
            .position(|u| u.name == param)
            .expect("the dragged parameter is uncertain");
        let (lo, hi) = {
            let u = &app.problem().qbox.params[index];
            (u.lo, u.hi)
        };
        if name == "paper_q" {
            wait(&mut app, |a| a.design().paper.is_some());
        }
        wait(&mut app, |a| a.snapshot().is_some());
        r.frame_once(&mut app, SIZE, 0.0).expect("frame");
        let mut samples: Vec<f64> = Vec::new();
        let mut to_draws: Vec<f64> = Vec::new();
        let mut k = 0usize;
        let mut tables = 0usize;
        let heavy_start = Instant::now();
        let heavy_cpu0 = thread_cpu_s("hipso-heavy");
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    tables += usize::from(keep_heavy_busy(&mut app, k));
                    k += 1;
                    // A drag: small steps back and forth across Q.
                    let value = lo + (hi - lo) * (0.5 + 0.45 * (0.35 * k as f64).sin());
                    let start = Instant::now();
                    app.apply(Command::SetQ { index, value });
                    // The value is checked on the worker; its reply asks for the draws.
                    while app.slot(JobKind::PointCheck).busy() {
                        std::thread::sleep(Duration::from_micros(200));
                        app.poll();
                    }
                    app.request_heatmap();
                    let v = app.slot(JobKind::Robustness).version();
                    while app.slot(JobKind::Robustness).result_version() < v {
                        std::thread::sleep(Duration::from_micros(200));
                        app.poll();
                    }
                    to_draws.push(start.elapsed().as_secs_f64() * 1e3);
                    r.frame_once(&mut app, SIZE, k as f64 / 30.0)
                        .expect("frame");
                    let d = start.elapsed();
                    samples.push(d.as_secs_f64() * 1e3);
                    total += d;
                    // The next move comes a display frame later, as a mouse drag's do: the
                    // time left over is the heavy lane's.
                    std::thread::sleep(DRAG_PERIOD.saturating_sub(d));
                }
                total
            })
        });
        // The heavy lane's progress meanwhile: it runs only on idle cores, so it must not starve.
        let heavy_s = heavy_start.elapsed().as_secs_f64();
        let heavy_cpu = match (heavy_cpu0, thread_cpu_s("hipso-heavy")) {
            (Some(a), Some(b)) => format!("{:.1} CPU-s", cpu_since(&a, &b)),
            _ => "unknown CPU time".to_string(),
        };
        samples.sort_by(f64::total_cmp);
        to_draws.sort_by(f64::total_cmp);
        report.push(format!(
            "{name}: p50 {:.1} ms, p95 {:.1} ms over {} drags (the draws arrive after p50 {:.1} ms, p95 {:.1} ms); meanwhile the heavy lane used {heavy_cpu} and finished {} comparison tables in {:.0} s",
            percentile(&samples, 0.5),
            percentile(&samples, 0.95),
            samples.len(),
            percentile(&to_draws, 0.5),
            percentile(&to_draws, 0.95),
            tables.saturating_sub(1),
            heavy_s,
        ));
    }
    g.finish();
    for line in report {
        println!("live drag, q change to the frame that shows the new draws: {line}");
    }
}

criterion_group!(live, drag);
criterion_main!(live);
