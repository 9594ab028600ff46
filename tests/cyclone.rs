//! Issue 3: a peer that is not RustDDS (Eclipse Cyclone DDS from PyPI,
//! types built from msg/) receives the telemetry and commands the node: a
//! torque step changes the mean drive-side mesh force in proportion.
//! Runs inside a private network namespace (re-executed under
//! scripts/netns-run); `scripts/test` installs `cyclonedds` into its venv.

mod common;
use std::process::Command;
use std::time::Duration;

#[test]
fn cyclone_dds_peer_sees_a_torque_step_in_proportion() {
    if common::reexec_in_netns("cyclone_dds_peer_sees_a_torque_step_in_proportion") {
        return;
    }
    let mut node = Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        // A non-default domain and namespace: both must be honoured.
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--duration",
            "40",
            "--ros-args",
            "-r",
            "__ns:=/turbine_07",
            "-p",
            "gravity_enabled:=false",
            "-p",
            "mesh_stiffness.variation:=constant",
        ])
        .env("ROS_DOMAIN_ID", "7")
        .spawn()
        .unwrap();
    let out = Command::new(common::test_python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cyclone_peer.py"))
        .env("ROS_DOMAIN_ID", "7")
        .env("GEARBOX_NS", "/turbine_07")
        .output()
        .expect("the test Python (GEARBOX_TEST_PYTHON, set by scripts/test)");
    let _ = node.kill();
    let _ = node.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("cyclone peer: {stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the Cyclone DDS peer failed: {stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(v["ok"], true);
    std::thread::sleep(Duration::from_millis(10));
}
