//! Issue 11 (gap 6): the repository builds inside a ROS 2 workspace. With
//! colcon-ros-cargo, `colcon build` (run by `scripts/test` in
//! target/ros2-ws, laid out as the README tells a ROS 2 user) builds
//! gearbox_msgs and the node; this checks what it installed, found the way
//! `ros2 run` finds it (the ament index), and that the installed node runs.

mod common;

#[test]
fn colcon_workspace_installs_gearbox_msgs_and_the_node() {
    let ws = common::ros2_ws();
    for pkg in ["gearbox_msgs", "gearbox-sim"] {
        let marker = ws.join(pkg).join("share/ament_index/resource_index/packages").join(pkg);
        assert!(
            marker.exists(),
            "{} missing: colcon did not install {pkg}",
            marker.display()
        );
    }
    assert!(ws.join("gearbox-sim/share/gearbox-sim/package.xml").exists());
    assert!(ws
        .join("gearbox-sim/share/gearbox-sim/launch_configs/paper_example.yaml")
        .exists());

    // `ros2 run gearbox-sim gearbox-sim ...`: the package prefix from the
    // ament index, then lib/<package>/<executable> (ros2run's lookup).
    let out = common::ros2_python_command("-c")
        .arg(
            "import os, sys\n\
             from ament_index_python.packages import get_package_prefix\n\
             exe = os.path.join(get_package_prefix('gearbox-sim'), 'lib', 'gearbox-sim', 'gearbox-sim')\n\
             os.execv(exe, [exe] + sys.argv[1:])",
        )
        .args(["static", "--json", "--ros-args", "-p", "gravity_enabled:=false"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON from the installed node");
    let got = v["meshes"][0]["drive_force_n"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (got / 113.87e3 - 1.0).abs() < 1e-4,
        "installed node: static mesh force {got} N ({v})"
    );

    // gearbox_msgs for Python: the generated module and its C type support.
    let out = common::ros2_python_command("-c")
        .arg("from gearbox_msgs.msg import ToothForces, Vibration; print(ToothForces().header.frame_id == '' and hasattr(Vibration(), 'accel_x_m_per_s2'))")
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "True",
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
