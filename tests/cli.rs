//! The binary's contract for bad input: one line on stderr naming the field or flag, exit code
//! 2, never a panic; an unstabilisable design exits with 1.

use std::process::Command;

fn hipso(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(args)
        .output()
        .expect("the hipso binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn with_config(text: &str, args: &[&str]) -> (i32, String, String) {
    let dir = std::env::temp_dir().join(format!("hipso-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{:x}.toml", fxhash(text)));
    std::fs::write(&path, text).unwrap();
    let p = path.to_string_lossy().into_owned();
    let mut all = vec![args[0], "--config", &p];
    all.extend_from_slice(&args[1..]);
    hipso(&all)
}

fn fxhash(s: &str) -> u64 {
    s.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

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
    for k in [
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
    assert!(text.starts_with("run,Kq,Cleak,Kc,beta,stable"));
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
