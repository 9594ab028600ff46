//! Issue 12, the ROS side of faults: rclpy (ROS 2 Jazzy on Fast DDS, with
//! gearbox_msgs colcon-built from msg/) against `gearbox-sim run`, inside one
//! private network namespace (tests/rclpy_faults_peer.py does the ROS work).
//! - The faults topic is latched: a late transient-local subscriber gets the
//!   configured fault, later one the injected fault too.
//! - `inject_fault` refuses bad requests with a reason and leaves the model
//!   untouched (stepped tooth forces bit-identical to a run without them,
//!   faults topic silent); a good one is taken at the next tick boundary and
//!   changes the tooth forces first when the cracked tooth is in contact by
//!   the `tooth_contacts` ground truth; `clear_faults` clears.
//! - Refusals are counted in /diagnostics and logged to /rosout.
//! - The bag of the run holds the faults topic with its transient-local QoS
//!   (so `ros2 bag play` latches it again) and the tooth contacts of every tick.
//!
//! Needs the venv and workspace of `scripts/test`.

mod common;
use serde_json::{json, Value};
use std::io::Read;
use std::path::Path;
use std::time::{Duration, Instant};

const NS: &str = "/faults_test";
const STEPS: usize = 200;

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}

/// The `faults:` section of the run: one crack, pending until long after the test.
const PARAMS: &str = "/**:
  ros__parameters:
    faults:
      configured:
        kind: crack
        gear: ring
        tooth: 2
        severity: 0.2
        onset_s: 1000.0
";

fn run_peer(bag: &Path) -> Value {
    let params = std::env::temp_dir().join(format!("gearbox-faults-params-{}.yaml", std::process::id()));
    std::fs::write(&params, PARAMS).unwrap();
    let mut node = common::bin()
        .args([
            "run",
            "--quiet",
            "--duration",
            "600",
            "--flush-interval-ms",
            "200",
            "--record",
        ])
        .arg(bag)
        .args([
            "--ros-args",
            "-r",
            &format!("__ns:={NS}"),
            "-p",
            "gravity_enabled:=false",
            "--params-file",
        ])
        .arg(&params)
        .env("ROS_DOMAIN_ID", "12")
        .spawn()
        .unwrap();
    let mut peer = common::ros2_python_command(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/rclpy_faults_peer.py"))
        .env("ROS_DOMAIN_ID", "12")
        .env("GEARBOX_NS", NS)
        .env("GEARBOX_STEPS", STEPS.to_string())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("bash runs the rclpy peer");
    let mut stdout = peer.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(s) = peer.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(240) {
            let _ = peer.kill();
            let _ = node.kill();
            panic!("the rclpy peer did not finish within 240 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    // SIGINT: the node finishes the bag.
    unsafe {
        kill(node.id() as i32, 2);
    }
    let node_status = node.wait().unwrap();
    let _ = std::fs::remove_file(&params);
    let out = reader.join().unwrap();
    eprintln!("rclpy faults peer ({status}): {out}");
    let line = out
        .lines()
        .last()
        .unwrap_or_else(|| panic!("no report from the rclpy peer ({status})"));
    let report: Value = serde_json::from_str(line).expect("the peer's JSON report");
    assert_eq!(report["ok"], true, "the rclpy peer failed: {}", report["error"]);
    assert!(status.success());
    assert!(node_status.success(), "SIGINT must end the run cleanly: {node_status}");
    report
}

fn fault(r: &Value) -> &serde_json::Map<String, Value> {
    r.as_object().unwrap()
}

#[test]
fn rclpy_injects_and_clears_faults_sees_them_latched_and_bad_requests_change_nothing() {
    if common::reexec_in_netns("rclpy_injects_and_clears_faults_sees_them_latched_and_bad_requests_change_nothing") {
        return;
    }
    let bag = std::env::temp_dir().join(format!("gearbox-faults-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&bag);
    let r = run_peer(&bag);
    assert_eq!(r["rmw"], "rmw_fastrtps_cpp");

    // The services and the latched topic as the ROS graph shows them.
    let s = &r["service_types"];
    assert_eq!(
        s[format!("{NS}/inject_fault")],
        json!(["gearbox_msgs/srv/InjectFault"]),
        "{s}"
    );
    assert_eq!(
        s[format!("{NS}/clear_faults")],
        json!(["gearbox_msgs/srv/ClearFaults"]),
        "{s}"
    );
    assert_eq!(
        r["faults_offered_qos"],
        json!([{"durability": "TRANSIENT_LOCAL", "reliability": "RELIABLE", "type": "gearbox_msgs/msg/FaultState"}])
    );

    // The configured fault, to a subscriber that joined after it was published.
    let initial = &r["initial"];
    assert_eq!(initial.as_array().unwrap().len(), 1, "{initial}");
    let configured = fault(&initial[0][0]);
    assert_eq!(initial[0].as_array().unwrap().len(), 1, "{initial}");
    assert_eq!(configured["name"], "configured");
    assert_eq!(configured["kind"], "crack");
    assert_eq!(configured["gear"], "ring");
    assert_eq!(configured["tooth"], 2);
    assert_eq!(configured["severity"], 0.2);
    assert_eq!(configured["onset_s"], 1000.0);

    // Every bad request refused, with a reason that says what is wrong.
    let bad = r["bad"].as_object().unwrap();
    let expect = [
        ("sun_tooth_99", &["tooth 99", "16 teeth"][..]),
        ("severity_1", &["severity 1", "[0, 1)"]),
        ("negative_clearance", &["clearance_m", ">= 0"]),
        ("unknown_kind", &["unknown kind `dent`"]),
        ("nan_severity", &["severity", "NaN"]),
        ("nan_onset", &["onset_s", "NaN"]),
        ("planet_5", &["planet 5", "3"]),
        ("field_of_another_kind", &["gap_m", "does not apply"]),
        ("unknown_gear", &["carrier"]),
        ("name_in_use", &["configured", "already"]),
    ];
    assert_eq!(bad.len(), expect.len());
    for (case, words) in expect {
        let b = &bad[case];
        assert_eq!(b["accepted"], false, "{case}: {b}");
        let reason = b["reason"].as_str().unwrap();
        for w in words {
            assert!(reason.contains(w), "{case}: reason {reason:?} lacks {w:?}");
        }
    }
    // ... and the model untouched: no faults message, and the stepped
    // tooth forces from a reset bit-identical to a run without them.
    assert_eq!(r["faults_after_bad"], 0, "{r}");
    let c = &r["compare"];
    assert_eq!(c["ticks"], json!([STEPS, STEPS, STEPS, STEPS, STEPS]), "{c}");
    assert_eq!(c["a_equals_b"], true, "{c}");

    // The good request: accepted as asked, name assigned, a negative onset
    // resolved to the tick it started at (0 after the reset).
    let g = &r["good"];
    assert_eq!(g["accepted"], true, "{g}");
    assert_eq!(g["reason"], "");
    let gf = fault(&g["fault"]);
    assert_eq!(gf["name"], "crack_1");
    assert_eq!((gf["kind"].as_str(), gf["gear"].as_str()), (Some("crack"), Some("sun")));
    assert_eq!((gf["tooth"].as_u64(), gf["severity"].as_f64()), (Some(3), Some(0.5)));
    assert_eq!(gf["onset_s"], 0.0);
    // The faults topic now has both, and a subscriber joining later gets them.
    for key in ["faults_after_good", "late_joiner"] {
        let sets = r[key].as_array().unwrap();
        assert_eq!(sets.len(), 1, "{key}: {sets:?}");
        let names: Vec<&str> = sets[0]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["configured", "crack_1"], "{key}");
        assert_eq!(sets[0][1], g["fault"], "{key}");
    }
    // The crack changes the tooth forces, first at a tick where its tooth is
    // in contact at a sun mesh by the tooth-contact ground truth (and not
    // two ticks before: the effect starts with the contact).
    let first = c["first_difference"].as_u64().expect("the crack changed nothing");
    assert!(first > 0, "{c}");
    assert_eq!(c["cracked_tooth_in_contact"]["at"], true, "{c}");
    assert_eq!(c["cracked_tooth_in_contact"]["two_before"], false, "{c}");
    // Tooth contacts: every mesh in model order, 1 or 2 pairs, in range; the
    // sun tooth at planet 0 advances through the teeth (200 ms = 6.8 mesh cycles).
    assert_eq!(c["contacts_well_formed"], true, "{c}");
    assert_eq!(
        c["mesh_layout"],
        json!([[[0, 0], [1, 0], [0, 1], [1, 1], [0, 2], [1, 2]]]),
        "{c}"
    );
    let seen = c["sun_teeth_seen_planet_0"].as_array().unwrap().len();
    assert!((7..=9).contains(&seen), "{c}");

    // clear_faults: an unknown name refused, then all cleared.
    assert_eq!(r["clear_unknown"]["accepted"], false);
    assert!(r["clear_unknown"]["reason"].as_str().unwrap().contains("no_such_fault"));
    assert_eq!(r["clear_all"]["accepted"], true, "{}", r["clear_all"]);
    assert_eq!(r["clear_all"]["cleared"], json!(["configured", "crack_1"]));
    assert_eq!(r["after_clear"], json!([[]]));
    // The first subscriber saw every change: start, 3 resets, inject, clear.
    assert_eq!(r["changes"], 6);
    assert_eq!(r["faults_1_total"], 6, "{r}");

    // Counted and logged.
    let d = &r["diagnostics"];
    assert_eq!(d["fault_requests_refused"], "11", "{d}");
    assert_eq!(d["fault_requests_accepted"], "2", "{d}");
    let warnings: Vec<&str> = r["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("inject_fault refused") && w.contains("tooth 99")),
        "{warnings:?}"
    );

    // The bag: the faults topic with every change, offered transient local
    // as rosbag2 stores QoS; the tooth contacts with every tick.
    let meta: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(bag.join("metadata.yaml")).unwrap()).unwrap();
    let topics = meta["rosbag2_bagfile_information"]["topics_with_message_count"]
        .as_sequence()
        .unwrap();
    let topic = |name: &str| {
        topics
            .iter()
            .find(|t| t["topic_metadata"]["name"].as_str() == Some(name))
            .unwrap_or_else(|| panic!("{name} not in the bag"))
    };
    let f = topic(&format!("{NS}/faults"));
    assert_eq!(
        f["topic_metadata"]["type"].as_str(),
        Some("gearbox_msgs/msg/FaultState")
    );
    assert_eq!(f["message_count"].as_u64(), Some(6));
    let qos: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(f["topic_metadata"]["offered_qos_profiles"].as_str().unwrap()).unwrap();
    // rmw enums: durability 1 = transient local, reliability 1 = reliable, history 1 = keep last.
    assert_eq!(qos[0]["durability"].as_u64(), Some(1), "{qos:?}");
    assert_eq!(qos[0]["reliability"].as_u64(), Some(1), "{qos:?}");
    assert_eq!(
        (qos[0]["history"].as_u64(), qos[0]["depth"].as_u64()),
        (Some(1), Some(1))
    );
    let ticks = topic(&format!("{NS}/tooth_forces"))["message_count"].as_u64().unwrap();
    assert!(ticks > 0);
    assert_eq!(
        topic(&format!("{NS}/tooth_contacts"))["message_count"].as_u64(),
        Some(ticks)
    );
    // rosbags opens it and deserializes every message with the bag's own types.
    let out = std::process::Command::new(common::test_python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/record_decode.py"))
        .arg("rosbags")
        .arg(&bag)
        .output()
        .unwrap();
    let scan: Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(scan["per_topic"][format!("{NS}/faults")], 6, "{scan}");
    assert_eq!(scan["per_topic"][format!("{NS}/tooth_contacts")], ticks, "{scan}");
    let _ = std::fs::remove_dir_all(&bag);
}
