//! Issue 11: real ROS 2 on the wire. rclpy (ROS 2 Jazzy, the PyPI wheels) on
//! Fast DDS, with gearbox_msgs colcon-built from msg/, talks to `gearbox-sim
//! run` as a ROS 2 user's tools would (tests/rclpy_peer.py): every topic with
//! `ros2 topic echo`'s QoS at its rate, commands good and bad, the
//! world-control and parameter services (the "enhanced" RPC mapping), and the
//! ROS graph. Both run inside one private network namespace with default
//! transports. Needs the venv and workspace of `scripts/test`.

mod common;
use serde_json::Value;
use std::io::Read;
use std::time::{Duration, Instant};

const NS: &str = "/rclpy_test";

/// Runs the peer next to the node; returns its report.
fn run_peer() -> Value {
    let mut node = common::bin()
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--duration",
            "120",
            "--ros-args",
            "-r",
            &format!("__ns:={NS}"),
            "-p",
            "gravity_enabled:=false",
            "-p",
            "mesh_stiffness.variation:=constant",
        ])
        .env("ROS_DOMAIN_ID", "11")
        .spawn()
        .unwrap();
    let mut peer = common::ros2_python_command(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/rclpy_peer.py"))
        .env("ROS_DOMAIN_ID", "11")
        .env("GEARBOX_NS", NS)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("bash runs the rclpy peer");
    let mut stdout = peer.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    // The peer bounds each of its waits; this bounds the whole.
    let start = Instant::now();
    let status = loop {
        if let Some(s) = peer.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(180) {
            let _ = peer.kill();
            let _ = node.kill();
            panic!("the rclpy peer did not finish within 180 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let _ = node.kill();
    let _ = node.wait();
    let out = reader.join().unwrap();
    eprintln!("rclpy peer ({status}): {out}");
    let line = out
        .lines()
        .last()
        .unwrap_or_else(|| panic!("no report from the rclpy peer ({status})"));
    let report: Value = serde_json::from_str(line).expect("the peer's JSON report");
    assert_eq!(report["ok"], true, "the rclpy peer failed: {}", report["error"]);
    assert!(status.success());
    report
}

fn topic(base: &str) -> String {
    if base.starts_with('/') {
        base.to_string()
    } else {
        format!("{NS}/{base}")
    }
}

fn types(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| a.iter().map(|t| t.as_str().unwrap().to_string()).collect())
        .unwrap_or_default()
}

#[test]
fn rclpy_on_fast_dds_sees_topics_commands_services_parameters_and_graph() {
    if common::reexec_in_netns("rclpy_on_fast_dds_sees_topics_commands_services_parameters_and_graph") {
        return;
    }
    let r = run_peer();
    assert_eq!(r["rmw"], "rmw_fastrtps_cpp");

    let telemetry = [
        ("tooth_forces", "gearbox_msgs/msg/ToothForces"),
        ("bearing_loads", "gearbox_msgs/msg/BearingLoads"),
        ("mesh_states", "gearbox_msgs/msg/MeshStates"),
        ("state", "gearbox_msgs/msg/GearboxState"),
        ("vibration", "gearbox_msgs/msg/Vibration"),
    ];
    let others = [
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        ("/rosout", "rcl_interfaces/msg/Log"),
    ];

    // The graph: the node under its name and namespace, every topic with its
    // type, published (or subscribed) by that node; its services.
    let g = &r["graph"];
    assert_eq!(g["node_found"], true, "{}", g["nodes"]);
    for (base, ty) in telemetry.iter().chain(others.iter()) {
        let t = topic(base);
        assert!(
            types(&g["topic_types"][&t]).contains(&ty.to_string()),
            "{t}: {}",
            g["topic_types"][&t]
        );
        assert!(
            types(&g["publishers_by_node"][&t]).contains(&ty.to_string()),
            "{t} not published by {NS}/gearbox_sim: {}",
            g["publishers_by_node"]
        );
    }
    for (base, ty) in [
        ("carrier_torque", "std_msgs/msg/Float64"),
        ("aero_load", "geometry_msgs/msg/Wrench"),
    ] {
        assert_eq!(
            types(&g["subscriptions_by_node"][&topic(base)]),
            [ty],
            "{}",
            g["subscriptions_by_node"]
        );
    }
    for (name, ty) in [
        ("pause", "std_srvs/srv/Trigger"),
        ("step", "std_srvs/srv/Trigger"),
        ("resume", "std_srvs/srv/Trigger"),
        ("reset", "std_srvs/srv/Trigger"),
        ("gearbox_sim/list_parameters", "rcl_interfaces/srv/ListParameters"),
        ("gearbox_sim/get_parameters", "rcl_interfaces/srv/GetParameters"),
        ("gearbox_sim/set_parameters", "rcl_interfaces/srv/SetParameters"),
    ] {
        assert_eq!(
            types(&g["services_by_node"][&topic(name)]),
            [ty],
            "{}",
            g["services_by_node"]
        );
    }

    // `ros2 topic echo`'s QoS, matched to what the node offers.
    for (base, _) in telemetry {
        assert_eq!(r["echo_qos"][topic(base)]["reliability"], "RELIABLE", "{base}");
    }
    assert_eq!(r["echo_qos"]["/clock"]["reliability"], "BEST_EFFORT");

    // Over 3 s of wall time, each 1 kHz stream (telemetry and /clock) has its
    // stamps 1 ms apart, and the reader received at least 80% of what was
    // published in that span: the loss budget of a Python reader with depth
    // 10 on these shared 2-core machines (losses are its own; a reader in
    // C++ or Rust gets everything, tests/node.rs). The wall-clock bound is
    // loose on purpose: pacing under load is the realtime bench's business.
    let rates = &r["rates"];
    for (base, _) in telemetry.iter().chain(others[..1].iter()) {
        let e = &rates[topic(base)];
        assert_eq!(e["min_stamp_step_ns"], 1_000_000, "{base}: {e}");
        assert_eq!(e["stamps_increasing"], true, "{base}: {e}");
        let received = e["received"].as_f64().unwrap();
        let published = e["published_in_span"].as_f64().unwrap();
        // `/clock` is rclcpp's ClockQoS (best effort, keep last 1): a reader
        // that falls behind gets the newest stamp, not every one (CI on a
        // loaded 2-core machine: 1726 of 3013).
        let (share, min_hz) = if topic(base) == "/clock" {
            (0.3, 250.0)
        } else {
            (0.8, 500.0)
        };
        assert!(
            received >= share * published,
            "{base}: {received} of {published} received ({e})"
        );
        let hz = e["rate_hz"].as_f64().unwrap();
        assert!((min_hz..1100.0).contains(&hz), "{base}: {hz} Hz ({e})");
    }
    for (base, _) in telemetry {
        let frame = if base == "vibration" {
            "gearbox_housing"
        } else {
            "gearbox_carrier"
        };
        assert_eq!(rates[topic(base)]["frame_id"], frame, "{base}");
    }
    assert_eq!(rates[topic("vibration")]["sample_rate_hz"], 10_000.0);
    assert_eq!(rates[topic("vibration")]["samples_per_msg"], 10);
    assert_eq!(rates[topic("state")]["dofs"], 18);
    let diag = rates["/diagnostics"]["received"].as_u64().unwrap();
    assert!((2..=4).contains(&diag), "{diag} diagnostics in 3 s");

    // A torque step (1.5x) moves the mean drive-side sun-mesh force in
    // proportion; a NaN command is rejected, logged, counted and changes nothing.
    let c = &r["commands"];
    let base = c["base_mean_n"].as_f64().unwrap();
    assert!((base / 113.87e3 - 1.0).abs() < 0.01, "nominal mean force {base}");
    let after = c["after_step_mean_n"].as_f64().unwrap();
    assert!(
        (after / base - 1.5).abs() < 0.02,
        "after a 1.5x step: {after} vs {base}"
    );
    let still = c["after_nan_mean_n"].as_f64().unwrap();
    assert!((still / base - 1.5).abs() < 0.02, "after NaN: {still}");
    let warnings = types(&c["rosout_warnings"]);
    assert!(warnings.iter().any(|w| w.contains("rejected")), "{warnings:?}");
    let rejected: u64 = c["rejected_commands"]
        .as_str()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    assert!(
        rejected >= 1,
        "/diagnostics rejected_commands: {}",
        c["rejected_commands"]
    );

    // World control through std_srvs/Trigger.
    let w = &r["world_control"];
    assert_eq!(w["pause"], true);
    assert_eq!(w["while_paused"], 0, "paused, yet publishing");
    assert_eq!(w["step"], true);
    assert_eq!(w["after_step"], 1, "one step, one sample");
    assert_eq!(w["resume"], true);
    // Running again: the clock moves on (by 0.3 s in real time; a third of
    // that suffices on a loaded machine), and telemetry flows.
    assert!(w["after_resume_sim_advance_s"].as_f64().unwrap() > 0.1, "{w}");
    assert!(w["after_resume_300ms"].as_u64().unwrap() >= 10, "{w}");
    assert_eq!(w["reset"], true, "{w}");
    assert!(w["before_reset_stamp_s"].as_f64().unwrap() > 3.0, "{w}");
    assert!(
        w["after_reset_min_stamp_s"].as_f64().unwrap() < 0.1,
        "back to t = 0: {w}"
    );
    assert!(w["after_reset_last_stamp_s"].as_f64().unwrap() < 1.0, "{w}");

    // Parameters: list, get, set one run-time one, refuse a structural one.
    let p = &r["parameters"];
    assert!(p["list_count"].as_u64().unwrap() > 50, "{p}");
    for (name, has) in p["list_has"].as_object().unwrap() {
        assert_eq!(has, true, "{name} not listed");
    }
    assert_eq!(p["get"], serde_json::json!([1000.0, 51.0, false]));
    assert_eq!(p["set_settable"]["successful"], true, "{p}");
    assert_eq!(p["get_after_set"], serde_json::json!([true]));
    assert_eq!(p["set_structural"]["successful"], false, "{p}");
    assert!(
        p["set_structural"]["reason"].as_str().unwrap().contains("read-only"),
        "{p}"
    );
    assert_eq!(p["get_after_refused"], serde_json::json!([51.0]));
}
