//! Running the `hipso` binary from the integration tests.
#![allow(dead_code)]

/// `hipso ARGS`: exit code (−1 when killed), stdout and stderr.
pub fn hipso(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hipso"))
        .args(args)
        .output()
        .expect("the hipso binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `hipso CMD --config FILE REST…` with `text` written to a temporary file named by its hash.
pub fn with_config(text: &str, args: &[&str]) -> (i32, String, String) {
    let dir = std::env::temp_dir().join(format!("hipso-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let hash = text.bytes().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    });
    let path = dir.join(format!("{hash:x}.toml"));
    // Written aside and renamed, so that a test running the same text at the same time never
    // reads a half-written file.
    static COUNT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let aside = dir.join(format!("{hash:x}.{n}.part"));
    std::fs::write(&aside, text).expect("the configuration written");
    std::fs::rename(&aside, &path).expect("the configuration in place");
    let p = path.to_string_lossy().into_owned();
    let mut all = vec![args[0], "--config", &p];
    all.extend_from_slice(&args[1..]);
    hipso(&all)
}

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
