//! Issue 11 gaps 1-5 as rclpy on Fast DDS sees the node (tests/rclpy_graph.py):
//! one type per topic (`/clock` only `rosgraph_msgs/msg/Clock`, no reader of
//! an unknown node), every endpoint's REP 2016 hash equal to rosidl's,
//! describe_parameters (read_only, descriptions with units, ranges), the
//! rosout logger name, `~/get_type_description`. Inside a private network
//! namespace. Skipped only outside CI when the ROS 2 test venv is missing.

mod common;
use std::process::Command;

/// `share/` of the colcon install of msg/ and of the test venv.
fn shares() -> Option<Vec<std::path::PathBuf>> {
    // The venv's prefix (rclpy itself needs the colcon environment, which
    // `ros2_python_command` sets up for the peer).
    let out = Command::new(common::test_python())
        .args(["-c", "import sys; print(sys.prefix)"])
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let venv = std::path::PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("share");
    // A merged install has one `share/`; colcon's default isolated one has
    // one per package (gearbox_msgs, the test-only tf2_msgs, the node).
    let ws = common::ros2_ws_if_built()?;
    let mut shares: Vec<std::path::PathBuf> = std::fs::read_dir(&ws)
        .ok()?
        .filter_map(|e| Some(e.ok()?.path().join("share")))
        .filter(|p| p.is_dir())
        .collect();
    shares.push(ws.join("share"));
    shares.retain(|p| p.is_dir());
    let found = shares.iter().any(|p| p.join("gearbox_msgs").is_dir());
    shares.push(venv.clone());
    (found && venv.join("std_msgs").is_dir()).then_some(shares)
}

#[test]
fn rclpy_sees_one_type_per_topic_hashes_descriptors_and_logger_name() {
    if common::reexec_in_netns("rclpy_sees_one_type_per_topic_hashes_descriptors_and_logger_name") {
        return;
    }
    let Some(shares) = shares() else {
        let why = "rclpy (GEARBOX_TEST_PYTHON) or the colcon install of msg/ (GEARBOX_ROS2_WS) is missing";
        assert!(!common::under_ci(), "{why}; scripts/test provides both");
        eprintln!("skipped: {why}");
        return;
    };
    // A nested namespace: the logger name must be `farm.turbine_07.gearbox_sim`.
    let ns = "/farm/turbine_07";
    let mut node = Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args(["run", "--quiet", "--no-record", "--duration", "60", "--ros-args", "-r"])
        .arg(format!("__ns:={ns}"))
        .spawn()
        .unwrap();
    let share = std::env::join_paths(&shares).unwrap();
    let out = common::ros2_python_command(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/rclpy_graph.py"))
        .env("GEARBOX_NS", ns)
        .env("GEARBOX_SHARE", share)
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .output()
        .expect("python");
    let _ = node.kill();
    let _ = node.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("rclpy: {stdout}{}", String::from_utf8_lossy(&out.stderr));
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).unwrap_or_else(|_| panic!("no JSON from rclpy: {stdout}"));
    assert_eq!(v["ok"], true, "{}", v["failures"]);
}
