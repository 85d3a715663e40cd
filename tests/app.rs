//! The app's state machine without a window: background jobs arrive over the channel, files
//! round-trip, a parameter made uncertain reaches the draws, and the swarm plane gets its
//! certified stability map.

use hipso::app::{Execution, HipsoApp, View};
use hipso::core::config::Config;
use std::time::{Duration, Instant};

fn wait_for(app: &mut HipsoApp, done: impl Fn(&HipsoApp) -> bool) {
    let start = Instant::now();
    while !done(app) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "background job did not arrive"
        );
        std::thread::sleep(Duration::from_millis(10));
        app.poll();
    }
}

#[test]
fn background_jobs_stream_back_to_the_ui() {
    let mut app = HipsoApp::new(Config::paper(), Execution::Background).expect("app");
    wait_for(&mut app, |a| {
        a.paper.is_some() && a.robustness.snapshot.is_some() && a.animation.trajectory.is_some()
    });
    // Every PSO iteration was streamed (initial swarm + 50 iterations).
    assert_eq!(app.swarm.history.len(), 51);
    let snap = app.robustness.snapshot.clone().expect("snapshot");
    assert_eq!(snap.report.runs.len(), 100);
    assert!(snap.max_real_part < 0.0);
    // Moving a slider brings a new snapshot for the new q.
    let before = app.robustness.version;
    app.q[0] = 1.7;
    app.q_changed();
    wait_for(&mut app, |a| {
        a.robustness.version > before
            && a.robustness
                .snapshot
                .as_ref()
                .is_some_and(|s| s.report.runs[0].q[0] != snap.report.runs[0].q[0])
    });
    wait_for(&mut app, |a| a.swarm.heatmap.is_some());
}

#[test]
fn design_and_config_files_round_trip() {
    let dir = std::env::temp_dir().join(format!("hipso-app-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut app = HipsoApp::new(Config::paper(), Execution::Blocking).expect("app");
    app.view = View::Robustness;
    let design = dir.join("d.toml").to_string_lossy().into_owned();
    let config = dir.join("c.toml").to_string_lossy().into_owned();
    app.gains[1] = 150.0;
    app.save_design(&design).unwrap();
    let mut cfg = app.problem.config.clone();
    cfg.pso.particles = 7;
    app.set_config(cfg).unwrap();
    app.save_config(&config).unwrap();
    let mut other = HipsoApp::new(Config::paper(), Execution::Blocking).expect("app");
    other.load_file(&design).unwrap();
    assert_eq!(other.gains[1], 150.0);
    other.load_file(&config).unwrap();
    assert_eq!(other.problem.config.pso.particles, 7);
    assert!(other.load_file("/nonexistent/x.toml").is_err());
    std::fs::write(dir.join("bad.toml"), "[pso]\nparticles = 0\n").unwrap();
    let err = other
        .load_file(&dir.join("bad.toml").to_string_lossy())
        .unwrap_err();
    assert!(err.contains("pso.particles"), "{err}");
    let csv = dir.join("t.csv").to_string_lossy().into_owned();
    app.export_traces(&csv).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("run,t,phi,phi_dot,cart_position,cart_velocity,P_L,y_ref"));
    assert!(text.lines().count() > 100 * 900);
}

#[test]
fn another_parameter_can_be_made_uncertain() {
    let mut app = HipsoApp::new(Config::paper(), Execution::Blocking).expect("app");
    let mut cfg = app.problem.config.clone();
    cfg.uncertainty.insert("m2".into(), vec![0.16, 0.24]);
    app.set_config(cfg).unwrap();
    assert_eq!(app.q.len(), 5);
    assert!(
        app.robustness
            .snapshot
            .as_ref()
            .is_some_and(|s| s.report.runs[0].q.len() == 5)
    );
}

#[test]
fn the_swarm_plane_gets_a_certified_stability_map() {
    let mut app = HipsoApp::new(Config::paper(), Execution::Blocking).expect("app");
    let map = app
        .swarm
        .map
        .clone()
        .unwrap_or_else(|| panic!("no stability map: {:?}", app.messages));
    assert_eq!((map.nx, map.ny), (24, 24));
    assert_eq!(map.stride, 1, "the blocking map is complete");
    use hipso::core::analysis::stability_map::CellClass;
    let stable = map
        .cells
        .iter()
        .filter(|c| c.class == CellClass::Stable)
        .count();
    let unstable = map
        .cells
        .iter()
        .filter(|c| c.class == CellClass::Unstable)
        .count();
    // The plane (ε2, ε3) at the global best crosses the stability boundary (see the heat map).
    assert!(
        stable > 0 && unstable > 0,
        "stable {stable}, unstable {unstable}"
    );
    app.swarm.axes = (3, 4);
    app.request_heatmap();
    assert_eq!(app.swarm.map_key, Some(((3, 4), app.swarm.iteration)));
}
