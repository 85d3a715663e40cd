//! Running the `hipso` binary from the integration tests.

/// `hipso ARGS` run to success, its stdout parsed as JSON; a failure shows the binary's stderr.
pub fn hipso_json(args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(args)
        .output()
        .expect("the hipso binary runs");
    assert!(
        out.status.success(),
        "hipso {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}
