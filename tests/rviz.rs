//! Issue 11 gap 7: what RViz and Foxglove see. An rclpy peer on Fast DDS
//! (tests/rviz_peer.py) decodes the gear-set `MarkerArray` and `/tf` and
//! checks them against the telemetry at the same stamps: frame ids, the
//! markers of every gear and mesh, contact-state colours, the exaggerated
//! planet positions and the carrier rotation. Inside a private network
//! namespace (scripts/netns-run).

mod common;
use std::process::Command;

#[test]
fn rclpy_decodes_gear_markers_and_tf_matching_the_telemetry() {
    if common::reexec_in_netns("rclpy_decodes_gear_markers_and_tf_matching_the_telemetry") {
        return;
    }
    let mut node = Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args(["run", "--quiet", "--no-record", "--duration", "60"])
        .spawn()
        .unwrap();
    let out = common::ros2_python_command(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/rviz_peer.py"))
        .env("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
        .output()
        .expect("the rclpy peer");
    let _ = node.kill();
    let _ = node.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("rclpy peer: {stdout}{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or("{}")).unwrap_or_default();
    assert_eq!(v["ok"], true, "the rclpy peer's checks failed: {stdout}");
    assert!(out.status.success());
}
