#![allow(dead_code, reason = "each test binary uses only some of the helpers")]
//! Shared helpers for the integration tests.

use gearbox_sim::config::{Config, ConfigSource};

/// The embedded paper example with `-p`-style overrides.
pub fn config_with(overrides: &[&str]) -> Config {
    ConfigSource {
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
    .load()
    .expect("config")
}

pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
}

/// Runs the named test of the current test binary again inside a fresh
/// private network namespace (`scripts/netns-run`, root only) and asserts
/// that it passed; returns false when already inside one, where the caller
/// does the real work. DDS traffic of tests never touches the host network.
pub fn reexec_in_netns(test: &str) -> bool {
    if std::env::var_os("GEARBOX_IN_NETNS").is_some() {
        return false;
    }
    let out = std::process::Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/netns-run"))
        .arg(std::env::current_exe().unwrap())
        .args([test, "--exact", "--nocapture", "--test-threads=1"])
        .env("GEARBOX_IN_NETNS", "1")
        .stderr(std::process::Stdio::inherit())
        .output()
        .expect("scripts/netns-run (needs root, unshare and ip)");
    // Prefixed, so the inner harness's summary is not read as a second run.
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        println!("  [netns] {line}");
    }
    assert!(out.status.success(), "{test} failed inside the network namespace");
    true
}

/// The test venv's Python (`GEARBOX_TEST_PYTHON`, set by `scripts/test`), else `python3`.
pub fn test_python() -> String {
    std::env::var("GEARBOX_TEST_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// The colcon install prefix of msg/ (`GEARBOX_ROS2_WS`, set by `scripts/test`).
pub fn ros2_ws() -> Option<std::path::PathBuf> {
    std::env::var_os("GEARBOX_ROS2_WS").map(Into::into)
}

/// `script` run by the test Python with the colcon install's environment
/// (its `local_setup.bash` sourced: gearbox_msgs and the other built types).
pub fn ros2_python_command(script: &str) -> std::process::Command {
    let ws =
        ros2_ws().expect("GEARBOX_ROS2_WS is unset: run the tests through scripts/test (it builds msg/ with colcon)");
    let mut c = std::process::Command::new("bash");
    c.args(["-c", r#"source "$0/local_setup.bash" && exec "$1" "$2""#])
        .arg(ws)
        .arg(test_python())
        .arg(script);
    c
}
