//! The binary's contract for bad input: one line on stderr naming the field or flag, exit code
//! 2, never a panic; an unstabilisable design exits with 1.

use std::process::{Command, Stdio};

mod support;
use support::{hipso, with_config};

fn assert_bad_input(result: (i32, String, String), needle: &str) {
    let (code, _out, err) = result;
    assert_eq!(code, 2, "exit code for '{needle}': stderr = {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {err}");
    assert!(err.contains(needle), "'{needle}' not named in: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
}

#[test]
fn malformed_toml() {
    assert_bad_input(with_config("[pso\nparticles = 3\n", &["design"]), "line 1");
}

#[test]
fn unknown_keys() {
    assert_bad_input(
        with_config("[pso]\nparticle = 3\n", &["design"]),
        "pso.particle",
    );
    assert_bad_input(with_config("[solver]\nx = 1\n", &["design"]), "solver");
    assert_bad_input(
        with_config("[uncertainty]\nmass = [1.0, 2.0]\n", &["regions"]),
        "uncertainty.mass",
    );
}

#[test]
fn missing_file() {
    assert_bad_input(
        hipso(&["design", "--config", "/nonexistent/hipso.toml"]),
        "/nonexistent/hipso.toml",
    );
}

#[test]
fn bad_physical_values() {
    assert_bad_input(
        with_config("[plant]\nm1 = nan\n", &["evaluate"]),
        "plant.m1",
    );
    assert_bad_input(with_config("[plant]\nL = inf\n", &["evaluate"]), "plant.L");
    assert_bad_input(
        with_config("[plant]\nm2 = -0.2\n", &["evaluate"]),
        "plant.m2",
    );
    assert_bad_input(with_config("[plant]\nL = 0.0\n", &["evaluate"]), "plant.L");
    assert_bad_input(
        with_config("[nominal]\nbeta = 0.0\n", &["evaluate"]),
        "nominal.beta",
    );
}

#[test]
fn interval_with_lo_above_hi() {
    assert_bad_input(
        with_config("[uncertainty]\nKq = [1.76, 1.02]\n", &["design"]),
        "uncertainty.Kq",
    );
}

#[test]
fn bad_flags() {
    assert_bad_input(hipso(&["evaluate", "--gains", "1,2,3"]), "--gains");
    assert_bad_input(hipso(&["evaluate", "--gains", "1,2,x,4,5,6"]), "--gains");
    assert_bad_input(hipso(&["evaluate", "--gains", "1,2,nan,4,5,6"]), "--gains");
    assert_bad_input(hipso(&["design", "--particles", "0"]), "--particles");
    assert_bad_input(hipso(&["montecarlo", "--runs", "0"]), "--runs");
    assert_bad_input(hipso(&["montecarlo", "--variation", "-5"]), "--variation");
    assert_bad_input(hipso(&["design", "--mode", "fast"]), "--mode");
    // A missing required flag is named on the one line.
    assert_bad_input(hipso(&["design", "--max-boxes", "5"]), "--certify");
}

#[test]
fn unstabilisable_design_exits_with_one() {
    let (code, _out, err) = with_config(
        "[pso]\nparticles = 4\niterations = 3\n[design]\nsamples = 5\nbounds = [[0.0, 0.1], [0.0, 0.1], [0.0, 0.1], [-1.0, -0.5], [0.5, 1.0]]\n",
        &["design"],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("could not be stabilised"), "{err}");
}

#[test]
fn design_json_has_the_documented_fields() {
    let (code, out, err) = hipso(&["design", "--particles", "5", "--iterations", "5", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["gains"].as_array().unwrap().len(), 6);
    assert!(v["mean_ise"].as_f64().unwrap() > 0.0);
    assert_eq!(v["box"].as_array().unwrap().len(), 5);
    assert_eq!(v["evaluations"].as_u64().unwrap(), 81 * 5 * 6 + 81 * 81);
    assert!(v["elapsed_s"].as_f64().unwrap() >= 0.0);
    assert_eq!(v["robust_stable"], true);
}

#[test]
fn evaluate_json_has_the_documented_fields() {
    let (code, out, err) = hipso(&["evaluate", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["robust_stable"], true);
    assert!(v["max_real_part"].as_f64().unwrap() < 0.0);
    for k in ["Kq", "Cleak", "Kc", "beta"] {
        assert!(v["worst_q"][k].is_number(), "worst_q.{k}");
    }
    assert_eq!(v["nominal_poles"].as_array().unwrap().len(), 6);
    assert_eq!(v["min_decay"], 0.0);
    assert_eq!(v["decay_met"], true);
    assert_eq!(v["unresolved_points"], 0);
    assert_eq!(v["undecided_points"], 0);
    assert_eq!(v["nominal"]["poles_resolved"], true);
    for k in [
        "steady_state_error_resolution",
        "peak_output",
        "ise",
        "time_to_peak",
        "rise_time",
        "settling_time",
        "steady_state_error",
    ] {
        assert!(v["nominal"][k].is_number(), "nominal.{k}");
    }
    // The paper's Table 2 figures for the proposed controller (linear model, 2 % band).
    assert!((v["nominal"]["time_to_peak"].as_f64().unwrap() - 1.1604).abs() < 0.02);
    assert!((v["nominal"]["rise_time"].as_f64().unwrap() - 0.5602).abs() < 0.02);
}

#[test]
fn montecarlo_csv_and_json() {
    let dir = std::env::temp_dir().join(format!("hipso-mc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("runs.csv");
    let csv_s = csv.to_string_lossy().into_owned();
    let (code, out, err) = hipso(&[
        "montecarlo",
        "--runs",
        "5",
        "--horizon",
        "10",
        "--csv",
        &csv_s,
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["per_run"].as_array().unwrap().len(), 5);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 6);
    assert!(text.starts_with("run,Kq [m^2/s],Cleak [m^5/(N s)],Kc [m^5/(N s)],beta [Pa],stable"));
    // Writing into a missing directory is bad input, reported in one line.
    assert_bad_input(
        hipso(&[
            "montecarlo",
            "--runs",
            "2",
            "--csv",
            "/nonexistent/dir/x.csv",
        ]),
        "/nonexistent/dir/x.csv",
    );
}

/// Runs the binary with a time limit; a hang fails the test instead of stalling it.
fn hipso_timed(args: &[&str]) -> (i32, String, String) {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the hipso binary runs");
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > std::time::Duration::from_secs(120) {
            let _ = child.kill();
            panic!("hipso {args:?} did not end within 120 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut e = Vec::new();
    let _ = err.read_to_end(&mut e);
    let o = reader.join().unwrap();
    (
        status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o).into_owned(),
        String::from_utf8_lossy(&e).into_owned(),
    )
}

fn assert_no_panic(err: &str) {
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    assert!(err.lines().count() <= 2, "short stderr expected: {err}");
}

#[test]
fn extreme_gains_end_with_an_unstable_answer() {
    let g = "1e308,1e308,1e308,1e308,1e308,1e308";
    for cmd in ["evaluate", "montecarlo", "worstcase"] {
        let (code, out, err) = hipso_timed(&[cmd, "--gains", g, "--json"]);
        assert_eq!(code, 0, "{cmd}: {err}");
        assert_no_panic(&err);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        match cmd {
            "evaluate" => {
                assert_eq!(v["robust_stable"], false);
                assert!(v["nominal"]["rise_time"].is_null());
            }
            "montecarlo" => assert_eq!(v["unstable_runs"], v["runs"]),
            _ => assert_eq!(v["unstable_at_q"], true),
        }
    }
    let (code, out, err) = hipso_timed(&["certify", "--gains", g, "--max-boxes", "50", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_ne!(v["verdict"], "certified");
}

#[test]
fn an_unstable_loop_has_no_step_metrics() {
    let (code, out, err) = hipso_timed(&["evaluate", "--gains", "0,0,0,0,0,0", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["robust_stable"], false);
    assert!(v["max_real_part"].as_f64().unwrap() > 0.0);
    let n = &v["nominal"];
    assert_eq!(n["stable"], false);
    for k in [
        "rise_time",
        "settling_time",
        "time_to_peak",
        "steady_state_error",
    ] {
        assert!(n[k].is_null(), "{k}: {n}");
    }
    assert!(n["metrics_absent"].as_str().unwrap().contains("unstable"));
}

#[test]
fn negative_numbers_reach_the_flags_and_are_refused_by_name() {
    for (args, flag) in [
        (&["montecarlo", "--band", "-0.5"][..], "--band"),
        (&["montecarlo", "--seed", "-1"][..], "--seed"),
        (&["montecarlo", "--runs", "-1"][..], "--runs"),
        (&["montecarlo", "--variation", "-5"][..], "--variation"),
        (&["compare", "--horizon", "-3"][..], "--horizon"),
        (&["design", "--particles", "-2"][..], "--particles"),
        (&["compare", "--variation", "-5,5"][..], "--variation"),
        (&["montecarlo", "--horizon", "1e-320"][..], "--horizon"),
        (&["design", "--seed", "18446744073709551616"][..], "--seed"),
    ] {
        assert_bad_input(hipso(args), flag);
    }
    let (code, _, err) = hipso_timed(&["montecarlo", "--runs", "3", "--initial-angle", "-5"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn work_beyond_the_limits_is_refused_before_it_starts() {
    for (args, flag) in [
        (
            &["montecarlo", "--runs", "18446744073709551615"][..],
            "--runs",
        ),
        (&["montecarlo", "--variation", "1e308"][..], "--variation"),
        (&["montecarlo", "--horizon", "1e9"][..], "--horizon"),
        (&["montecarlo", "--horizon", "294038"][..], "--horizon"),
        (&["compare", "--horizon", "1e9"][..], "--horizon"),
        (
            &["montecarlo", "--initial-angle", "1e308"][..],
            "--initial-angle",
        ),
        (&["design", "--particles", "100000000"][..], "--particles"),
        (
            &["certify", "--max-boxes", "18446744073709551615"][..],
            "--max-boxes",
        ),
        (
            &[
                "regions",
                "--certified",
                "--max-boxes",
                "18446744073709551615",
            ][..],
            "--max-boxes",
        ),
    ] {
        assert_bad_input(hipso(args), flag);
    }
    assert_bad_input(
        with_config("[design]\ngrid_levels = 65536\n", &["evaluate"]),
        "design.grid_levels",
    );
    assert_bad_input(
        with_config("[montecarlo]\ndt = 1e-320\n", &["montecarlo"]),
        "montecarlo.dt",
    );
}

#[test]
fn a_closed_stdout_ends_quietly() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(["montecarlo", "--runs", "2000", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 10];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    // stdout is now closed (dropped) with most of the output unread.
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.trim().is_empty(), "{err}");
}

#[test]
fn a_full_stdout_or_file_is_an_error_not_a_panic() {
    if !std::path::Path::new("/dev/full").exists() {
        return;
    }
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    for sub in ["evaluate", "margins"] {
        let out = Command::new(env!("CARGO_BIN_EXE_hipso"))
            .args([sub])
            .stdout(full.try_clone().unwrap())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{sub}: {err}");
        assert_no_panic(&err);
        assert!(err.contains("stdout"), "{sub}: {err}");
    }
    let (code, out, err) = hipso_timed(&["montecarlo", "--runs", "3", "--csv", "/dev/full"]);
    assert_eq!(code, 2, "{err}");
    assert!(!out.contains("written"), "{out}");
    assert!(err.contains("/dev/full"), "{err}");
    assert_bad_input(hipso(&["montecarlo", "--runs", "3", "--csv", ""]), "--csv");
}

#[cfg(feature = "gui")]
#[test]
fn render_refuses_an_empty_output_directory() {
    assert_bad_input(hipso(&["render", "--view", "swarm", "--out", ""]), "--out");
}

#[test]
fn long_values_are_shortened_in_messages() {
    let long = "7".repeat(100_000);
    let (code, _, err) = hipso(&["montecarlo", "--runs", &long]);
    assert_eq!(code, 2);
    assert!(err.len() < 500, "{} characters", err.len());
    assert!(err.contains("--runs"), "{err}");
    let (code, _, err) = hipso(&["montecarlo", &format!("--{long}")]);
    assert_eq!(code, 2);
    assert!(err.len() < 500, "{} characters", err.len());
}

#[test]
fn a_type_error_names_the_key_and_its_line() {
    let (code, _, err) = with_config("[nominal]\nKq = [1.02, 1.02]\n", &["evaluate"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("nominal.Kq") && err.contains("line 2"),
        "{err}"
    );
    assert!(!err.contains("sequence") && !err.contains("f64"), "{err}");
}

#[test]
fn a_nominal_point_outside_q_is_warned_about() {
    let (code, out, err) = with_config("[nominal]\nKq = 1.0\n", &["evaluate", "--json"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning") && err.contains("Kq"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["nominal"]["ise"].as_f64().is_some(), "{v}");
}

#[test]
#[cfg(all(feature = "gui", target_os = "linux"))]
fn without_a_display_the_window_says_so_in_one_line() {
    let out = Command::new(env!("CARGO_BIN_EXE_hipso"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("the hipso binary runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {err}");
    assert!(err.contains("no display was found"), "{err}");
    assert!(
        err.contains("hipso render") && err.contains("hipso design"),
        "{err}"
    );
}
