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

/// RMS and largest difference of two force series, in % of `nominal_n`.
pub fn rms_and_max_percent(a: &[f64], b: &[f64], nominal_n: f64) -> (f64, f64) {
    let sq: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) / nominal_n).powi(2)).sum();
    let max = a
        .iter()
        .zip(b)
        .map(|(x, y)| ((x - y) / nominal_n).abs())
        .fold(0.0, f64::max);
    ((sq / a.len() as f64).sqrt() * 100.0, max * 100.0)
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

/// The venv `scripts/test` sets up (target/test-venv): every Python test
/// dependency, the ROS 2 Jazzy wheels included.
fn default_venv_python() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/test-venv/bin/python")
}

/// The Python interpreter of the tests: `GEARBOX_TEST_PYTHON` (set by
/// `scripts/test`), else the venv of an earlier `scripts/test` run, else
/// `python3`.
pub fn test_python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("GEARBOX_TEST_PYTHON") {
        return p.into();
    }
    let venv = default_venv_python();
    if venv.exists() {
        return venv;
    }
    "python3".into()
}

/// The install prefix of the ROS 2 workspace `scripts/test` colcon-builds
/// (target/ros2-ws/install: gearbox_msgs and the node): `GEARBOX_ROS2_WS`,
/// else that default. Panics, saying how to get it, when it is missing:
/// a test that needs ROS 2 never passes by skipping.
pub fn ros2_ws() -> std::path::PathBuf {
    let ws: std::path::PathBuf = std::env::var_os("GEARBOX_ROS2_WS")
        .map(Into::into)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ros2-ws/install"));
    assert!(
        ws.join("setup.bash").exists(),
        "no colcon install at {} (GEARBOX_ROS2_WS): run scripts/test, which builds it",
        ws.display()
    );
    ws
}

/// A command running `script` (with the caller's further args) under the
/// test Python with the ROS 2 workspace's environment, as a ROS 2 user's shell
/// has it after `source install/setup.bash`: rclpy, Fast DDS and
/// gearbox_msgs importable.
pub fn ros2_python_command(script: impl AsRef<std::ffi::OsStr>) -> std::process::Command {
    let python = test_python();
    let ws = ros2_ws();
    let mut c = std::process::Command::new("bash");
    c.args(["-c", r#"source "$1/setup.bash" && exec "$2" "${@:3}""#, "bash"])
        .arg(&ws)
        .arg(&python)
        .arg(script);
    // The venv itself is the prefix of the ROS 2 wheels (share/ament_index).
    if let Some(prefix) = python.parent().and_then(|bin| bin.parent()) {
        if prefix.join("share/ament_index").is_dir() {
            let mut path = std::ffi::OsString::from(prefix);
            if let Some(old) = std::env::var_os("AMENT_PREFIX_PATH") {
                path.push(":");
                path.push(old);
            }
            c.env("AMENT_PREFIX_PATH", path);
        }
    }
    c
}

/// Whether this is a CI run (`CI=true`): a missing reference then fails a
/// test instead of skipping it.
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// The colcon install of msg/ if it exists (`ros2_ws()` panics without it).
pub fn ros2_ws_if_built() -> Option<std::path::PathBuf> {
    let ws: std::path::PathBuf = std::env::var_os("GEARBOX_ROS2_WS")
        .map(Into::into)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ros2-ws/install"));
    ws.join("setup.bash").exists().then_some(ws)
}

/// Hann-windowed amplitude spectrum of `x` (mean removed); bin `k` is at
/// `k rate / len`.
pub fn hann_spectrum(x: &[f64]) -> Vec<f64> {
    use rustfft::num_complex::Complex;
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos();
            Complex::new((v - mean) * w, 0.0)
        })
        .collect();
    rustfft::FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    buf[..n / 2].iter().map(|c| c.norm() / n as f64).collect()
}
