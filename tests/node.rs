//! Issue 3: `gearbox-sim run` started as a user would, talked to from a
//! separate RustDDS participant: every topic subscribed, commands sent
//! (good and bad), world-control services called, parameters read and set.
//! DDS traffic stays inside a private network namespace: each test re-runs
//! itself under `scripts/netns-run` (root only), never on the host network.

mod common;
use common::reexec_in_netns;
use gearbox_sim::ros::wire::*;
use ros2_client::log::Log;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParametersRequest, GetParametersResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Parameter, ParameterValue, QosProfile, ServiceMapping,
    ServiceTypeName,
};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Ends the process if the test hangs (DDS waits have no timeouts).
fn watchdog(secs: u64) {
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(secs));
        eprintln!("watchdog: test still running after {secs} s");
        std::process::exit(3);
    });
}

fn qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

fn best_effort() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

struct Client {
    node: Node,
}

impl Client {
    fn new() -> Self {
        let ctx = Context::new().unwrap();
        let mut node = ctx
            .new_node(NodeName::new("/test", "gearbox_client").unwrap(), NodeOptions::new())
            .unwrap();
        let spinner = node.spinner().unwrap();
        std::thread::spawn(move || futures::executor::block_on(spinner.spin()));
        Client { node }
    }

    fn sub<T: 'static + serde::de::DeserializeOwned>(
        &mut self,
        ns: &str,
        base: &str,
        pkg: &str,
        ty: &str,
        q: &QosProfile,
    ) -> ros2_client::Subscription<T> {
        let topic = self
            .node
            .create_topic(&Name::new(ns, base).unwrap(), MessageTypeName::new(pkg, ty), q)
            .unwrap();
        self.node.create_subscription::<T>(&topic, None).unwrap()
    }

    fn publisher<T: serde::Serialize>(
        &mut self,
        ns: &str,
        base: &str,
        pkg: &str,
        ty: &str,
    ) -> ros2_client::Publisher<T> {
        let topic = self
            .node
            .create_topic(&Name::new(ns, base).unwrap(), MessageTypeName::new(pkg, ty), &qos())
            .unwrap();
        self.node.create_publisher::<T>(&topic, None).unwrap()
    }

    /// Waits for the server, sends one request, waits for its response.
    fn call<Req, Resp>(&mut self, ns: &str, base: &str, pkg: &str, ty: &str, req: Req) -> Resp
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let q = QosProfile::publisher_default()
            .reliability_reliable(WhenFull::DEFAULT)
            .history(History::KeepLast { depth: 10 });
        let client = self
            .node
            .create_client::<Req, Resp>(
                ServiceMapping::Enhanced,
                &Name::new(ns, base).unwrap(),
                &ServiceTypeName::new(pkg, ty),
                q.clone(),
                q,
            )
            .unwrap();
        futures::executor::block_on(client.wait_for_service(&self.node));
        let id = client.send_request(req).unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some((rid, resp))) = client.receive_response() {
                if rid == id {
                    return resp;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!("no response from {ns}/{base}");
    }
}

fn start_node(args: &[&str]) -> Child {
    let record: &[&str] = if args.contains(&"--record") {
        &[]
    } else {
        &["--no-record"]
    };
    Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args(["run", "--quiet"])
        .args(record)
        .args(args)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap()
}

/// Takes everything available.
fn drain<T: 'static + serde::de::DeserializeOwned>(s: &ros2_client::Subscription<T>) -> Vec<T> {
    let mut v = Vec::new();
    while let Ok(Some((m, _))) = s.take() {
        v.push(m);
    }
    v
}

fn mean_sun_drive(msgs: &[ToothForces]) -> f64 {
    let all: Vec<f64> = msgs.iter().flat_map(|m| m.sun_drive_force_n.iter().copied()).collect();
    all.iter().sum::<f64>() / all.len().max(1) as f64
}

#[test]
fn node_publishes_takes_commands_serves_world_control_and_parameters() {
    if reexec_in_netns("node_publishes_takes_commands_serves_world_control_and_parameters") {
        return;
    }
    watchdog(90);
    let mut c = Client::new();
    let ns = "/gearbox";
    let tooth = c.sub::<ToothForces>(ns, "tooth_forces", "gearbox_msgs", "ToothForces", &qos());
    let bearings = c.sub::<BearingLoads>(ns, "bearing_loads", "gearbox_msgs", "BearingLoads", &qos());
    let states = c.sub::<MeshStates>(ns, "mesh_states", "gearbox_msgs", "MeshStates", &qos());
    let state = c.sub::<GearboxState>(ns, "state", "gearbox_msgs", "GearboxState", &qos());
    let vib = c.sub::<Vibration>(ns, "vibration", "gearbox_msgs", "Vibration", &qos());
    let clock = c.sub::<Clock>("/", "clock", "rosgraph_msgs", "Clock", &best_effort());
    let diag = c.sub::<DiagnosticArray>("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray", &qos());
    let rosout = c.sub::<Log>("/", "rosout", "rcl_interfaces", "Log", &qos());
    let torque = c.publisher::<Float64>(ns, "carrier_torque", "std_msgs", "Float64");
    let aero = c.publisher::<Wrench>(ns, "aero_load", "geometry_msgs", "Wrench");

    // Constant stiffness, no gravity: the mean mesh force is the nominal one.
    let mut node = start_node(&[
        "--duration",
        "30",
        "--ros-args",
        "-p",
        "gravity_enabled:=false",
        "-p",
        "mesh_stiffness.variation:=constant",
    ]);

    // Discovery, then a first batch of telemetry.
    let start = Instant::now();
    let mut tf = Vec::new();
    while tf.len() < 200 {
        tf.extend(drain(&tooth));
        assert!(start.elapsed() < Duration::from_secs(20), "no tooth_forces within 20 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    let base = mean_sun_drive(&tf[tf.len() - 100..]);
    assert!((base - 113.87e3).abs() < 0.01 * 113.87e3, "mean drive force {base}");
    let t0 = tf.last().unwrap().header.stamp.as_nanos();
    for w in tf.windows(2) {
        assert_eq!(
            w[1].header.stamp.as_nanos() - w[0].header.stamp.as_nanos(),
            1_000_000,
            "1 kHz, no gaps"
        );
    }
    assert_eq!(tf[0].header.frame_id, "gearbox_carrier");

    // Every other topic arrives, with sane content.
    std::thread::sleep(Duration::from_millis(300));
    let b = drain(&bearings);
    let m = drain(&states);
    let s = drain(&state);
    let v = drain(&vib);
    let k = drain(&clock);
    assert!(!b.is_empty() && b[0].planet_magnitude_n.len() == 3 && b[0].planet_magnitude_n[0] > 1e5);
    assert!(!m.is_empty() && m[0].sun_state.iter().all(|s| *s == MeshStates::DRIVE));
    assert!(!s.is_empty() && s[0].names.len() == 18 && s[0].position_m.len() == 18);
    assert!(!v.is_empty() && v[0].sample_rate_hz == 10_000.0 && !v[0].accel_x_m_per_s2.is_empty());
    assert_eq!(
        v[0].header.frame_id, "gearbox_housing",
        "vibration is in the fixed frame"
    );
    assert!(!k.is_empty() && k.last().unwrap().clock.as_nanos() > t0);

    // A torque step: the mean drive force follows in proportion.
    torque.publish(Float64 { data: 270e3 }).unwrap();
    std::thread::sleep(Duration::from_millis(800));
    drain(&tooth);
    std::thread::sleep(Duration::from_millis(300));
    let after = mean_sun_drive(&drain(&tooth));
    assert!(
        (after / base - 1.5).abs() < 0.02,
        "after a 1.5x torque step: {after} vs {base}"
    );

    // A command flood far above the tick rate does not slow the physics:
    // the node's own clock (in /diagnostics, at 1 Hz) keeps pace with the
    // wall clock while 20 commands arrive per tick.
    // (node wall time of publication, sim time) of the newest diagnostics.
    let newest = |since: Instant| loop {
        let mut last = None;
        while let Ok(Some((d, info))) = diag.take() {
            let t: Option<f64> = d
                .status
                .iter()
                .flat_map(|s| s.values.iter())
                .find(|kv| kv.key == "sim_time_s")
                .and_then(|kv| kv.value.parse().ok());
            if let (Some(t), Some(src)) = (t, info.source_timestamp()) {
                last = Some((src.to_nanos() as f64 * 1e-9, t));
            }
        }
        if let Some(l) = last {
            break l;
        }
        assert!(since.elapsed() < Duration::from_secs(5), "no diagnostics");
        std::thread::sleep(Duration::from_millis(5));
    };
    drain(&diag);
    let (p0, s0) = newest(Instant::now());
    let w0 = Instant::now();
    let mut sent = 0;
    while w0.elapsed() < Duration::from_millis(1500) {
        for _ in 0..20 {
            let _ = torque.publish(Float64 { data: 270e3 });
            sent += 1;
        }
        std::thread::sleep(Duration::from_micros(900));
    }
    std::thread::sleep(Duration::from_millis(1100));
    let (p1, s1) = newest(Instant::now());
    let pace = (s1 - s0) / (p1 - p0);
    eprintln!(
        "flood: {sent} commands; the node simulated {:.3} s in {:.3} s of its wall time",
        s1 - s0,
        p1 - p0
    );
    assert!(sent > 10_000, "flood too slow to mean anything: {sent}");
    // Diagnostics are stamped by the node's loop (1 ms granularity).
    assert!((pace - 1.0).abs() < 0.1, "physics pace {pace} under a command flood");

    // Bad commands are rejected, logged and counted; the run goes on.
    torque.publish(Float64 { data: f64::NAN }).unwrap();
    aero.publish(Wrench {
        force: Vector3 {
            x: f64::INFINITY,
            y: 0.0,
            z: 0.0,
        },
        torque: Vector3::default(),
    })
    .unwrap();
    torque.publish(Float64 { data: 1e12 }).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let logs = drain(&rosout);
    assert!(
        logs.iter().any(|l| l.level == 30 && l.msg.contains("rejected")),
        "no rejection warning in /rosout: {:?}",
        logs.iter().map(|l| &l.msg).collect::<Vec<_>>()
    );
    // Issue 11 gap 4: rcl's logger name for /gearbox/gearbox_sim.
    assert!(
        logs.iter().all(|l| l.name == "gearbox.gearbox_sim"),
        "logger names {:?}",
        logs.iter().map(|l| &l.name).collect::<Vec<_>>()
    );
    let d = drain(&diag);
    let rejected: u64 = d
        .iter()
        .flat_map(|a| a.status.iter())
        .flat_map(|s| s.values.iter())
        .filter(|kv| kv.key == "rejected_commands")
        .filter_map(|kv| kv.value.parse().ok())
        .max()
        .unwrap_or(0);
    assert!(rejected >= 3, "diagnostics rejected_commands = {rejected}");
    let still = mean_sun_drive(&drain(&tooth));
    assert!((still / base - 1.5).abs() < 0.02, "last good command kept: {still}");

    // World control: pause, single step (exactly one tick), resume.
    let r: TriggerResponse = c.call(ns, "pause", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success, "{r:?}");
    std::thread::sleep(Duration::from_millis(200));
    drain(&tooth);
    std::thread::sleep(Duration::from_millis(200));
    assert!(drain(&tooth).is_empty(), "paused, yet publishing");
    let r: TriggerResponse = c.call(ns, "step", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success, "{r:?}");
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(drain(&tooth).len(), 1, "one step, one sample");
    let r: TriggerResponse = c.call(ns, "resume", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success);
    std::thread::sleep(Duration::from_millis(200));
    assert!(drain(&tooth).len() > 50, "running again");

    // Parameters: read one, set a run-time one, refuse a structural one.
    let node_ns = "/gearbox/gearbox_sim";
    let g: GetParametersResponse = c.call(
        node_ns,
        "get_parameters",
        "rcl_interfaces",
        "GetParameters",
        GetParametersRequest {
            names: vec!["simulation.tick_rate_hz".into(), "sun.mass_kg".into()],
        },
    );
    let vals: Vec<ParameterValue> = g.values.into_iter().map(ParameterValue::from).collect();
    assert_eq!(vals, vec![ParameterValue::Double(1000.0), ParameterValue::Double(51.0)]);
    let set = |name: &str, value: ParameterValue| SetParametersRequest {
        parameter: vec![Parameter {
            name: name.into(),
            value,
        }
        .into()],
    };
    let r: SetParametersResponse = c.call(
        node_ns,
        "set_parameters",
        "rcl_interfaces",
        "SetParameters",
        set("aero.enabled", ParameterValue::Boolean(true)),
    );
    assert!(r.results[0].successful, "{:?}", r.results[0]);
    let r: SetParametersResponse = c.call(
        node_ns,
        "set_parameters",
        "rcl_interfaces",
        "SetParameters",
        set("sun.mass_kg", ParameterValue::Double(60.0)),
    );
    assert!(
        !r.results[0].successful && r.results[0].reason.contains("read-only"),
        "{:?}",
        r.results[0]
    );
    // Aero loads now on: the drive force varies with the 3rd carrier harmonic.
    std::thread::sleep(Duration::from_millis(600));
    let tf = drain(&tooth);
    let (lo, hi) = tf
        .iter()
        .flat_map(|m| m.sun_drive_force_n.iter())
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
    assert!(hi - lo > 1e3, "aero on: spread {}", hi - lo);

    // Issue 11 gap 3: descriptors from the configuration's parameter table.
    let d: DescribeParametersResponse = c.call(
        node_ns,
        "describe_parameters",
        "rcl_interfaces",
        "DescribeParameters",
        DescribeParametersRequest {
            names: vec!["sun.mass_kg".into(), "simulation.real_time_factor".into()],
        },
    );
    assert!(
        d.values[0].read_only && d.values[0].description == "Mass of the sun. Unit: kg.",
        "{:?}",
        d.values[0]
    );
    assert!(!d.values[1].read_only, "{:?}", d.values[1]);
    let r = &d.values[1].floating_point_range;
    assert!(
        r.len() == 1 && r[0].from_value == 0.0 && r[0].to_value == 1000.0,
        "{:?}",
        d.values[1]
    );
    // Issue 11 gap 5: ~/get_type_description answers for the node's types.
    let hash = gearbox_sim::ros::type_description::type_hash("gearbox_msgs/ToothForces").unwrap();
    let t: GetTypeDescriptionResponse = c.call(
        node_ns,
        "get_type_description",
        "type_description_interfaces",
        "GetTypeDescription",
        GetTypeDescriptionRequest {
            type_name: "gearbox_msgs/msg/ToothForces".into(),
            type_hash: hash,
            include_type_sources: true,
        },
    );
    assert!(t.successful, "{}", t.failure_reason);
    assert_eq!(
        t.type_description,
        gearbox_sim::ros::type_description::describe("gearbox_msgs/ToothForces").unwrap()
    );
    assert!(t
        .type_sources
        .iter()
        .any(|s| s.raw_file_contents.contains("sun_drive_force_n")));

    // SIGTERM shuts down cleanly.
    unsafe {
        libc_kill(node.id() as i32, 15);
    }
    let status = node.wait().unwrap();
    assert!(status.success(), "exit after SIGTERM: {status:?}");
}

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

#[test]
fn numerical_blowup_stops_cleanly_with_an_error_diagnostic() {
    if reexec_in_netns("numerical_blowup_stops_cleanly_with_an_error_diagnostic") {
        return;
    }
    watchdog(60);
    let mut c = Client::new();
    let tooth = c.sub::<ToothForces>("/gearbox", "tooth_forces", "gearbox_msgs", "ToothForces", &qos());
    let diag = c.sub::<DiagnosticArray>("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray", &qos());
    // RK4 far beyond its stability limit (w_max h = 8.8): the state explodes
    // within a tick. Start paused, resume once discovery is done.
    let mut node = start_node(&[
        "--paused",
        "--duration",
        "20",
        "--ros-args",
        "-p",
        "integrator.method:=rk4",
        "-p",
        "integrator.rk4_step_s:=5.0e-4",
    ]);
    let start = Instant::now();
    while drain(&diag).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(20), "no diagnostics while paused");
        std::thread::sleep(Duration::from_millis(20));
    }
    let r: TriggerResponse = c.call("/gearbox", "resume", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success);
    let mut forces = Vec::new();
    let mut diags = Vec::new();
    let status = loop {
        forces.extend(drain(&tooth));
        diags.extend(drain(&diag));
        if let Some(s) = node.try_wait().unwrap() {
            std::thread::sleep(Duration::from_millis(300));
            forces.extend(drain(&tooth));
            diags.extend(drain(&diag));
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "node did not stop");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(!status.success(), "a blow-up must exit non-zero");
    for m in &forces {
        for v in m.sun_drive_force_n.iter().chain(&m.ring_drive_force_n) {
            assert!(v.is_finite() && v.abs() < 1e9, "garbage on the topic: {v}");
        }
    }
    let error = diags
        .iter()
        .flat_map(|d| d.status.iter())
        .find(|s| s.level == DiagnosticStatus::ERROR);
    assert!(error.is_some(), "no ERROR diagnostic: {diags:?}");
}

#[test]
fn run_records_everything_published_and_received_and_finalizes_on_sigint() {
    if reexec_in_netns("run_records_everything_published_and_received_and_finalizes_on_sigint") {
        return;
    }
    watchdog(60);
    let dir = std::env::temp_dir().join(format!("gearbox-run-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut c = Client::new();
    let tooth = c.sub::<ToothForces>("/gearbox", "tooth_forces", "gearbox_msgs", "ToothForces", &qos());
    let torque = c.publisher::<Float64>("/gearbox", "carrier_torque", "std_msgs", "Float64");
    let mut node = start_node(&[
        "--duration",
        "30",
        "--record",
        dir.to_str().unwrap(),
        "--flush-interval-ms",
        "200",
    ]);
    let start = Instant::now();
    while drain(&tooth).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(20), "no telemetry");
        std::thread::sleep(Duration::from_millis(10));
    }
    for v in [200e3, f64::NAN, 190e3] {
        torque.publish(Float64 { data: v }).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(1200));
    unsafe {
        libc_kill(node.id() as i32, 2);
    }
    assert!(node.wait().unwrap().success(), "SIGINT must end the run cleanly");
    let out = Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
        .args(["info", "--json", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // Finalized on SIGINT: metadata.yaml and every file's own summary (not the provisional ones).
    assert_eq!(info["has_metadata_yaml"].as_bool(), Some(true), "{info}");
    assert!(
        info["files"].as_array().unwrap().iter().all(|f| f["complete"] == true),
        "every file finalized on SIGINT: {info}"
    );
    let count = |topic: &str| {
        info["topics"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == topic)
            .map(|t| t["message_count"].as_u64().unwrap())
            .unwrap_or(0)
    };
    let ticks = count("/gearbox/tooth_forces");
    assert!(ticks > 1000, "{info}");
    for t in [
        "/gearbox/bearing_loads",
        "/gearbox/mesh_states",
        "/gearbox/state",
        "/clock",
        "/gearbox/vibration",
    ] {
        assert_eq!(count(t), ticks, "{t}");
    }
    // Every received command, the rejected NaN included.
    assert_eq!(count("/gearbox/carrier_torque"), 3, "{info}");
    assert!(count("/diagnostics") >= 1);
    // /tf and the markers at 30 Hz of the recorded simulation time, one each.
    let tf = count("/tf");
    assert!(
        tf > 0 && (tf as f64 - ticks as f64 * 30e-3).abs() <= 2.0,
        "{tf} /tf for {ticks} ticks"
    );
    assert_eq!(count("/gearbox/gear_markers"), tf, "{info}");
    // An independent reader decodes them from the schema text in the file.
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let out = Command::new("python3")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/record_decode.py"))
        .args(["scan", file.to_str().unwrap()])
        .output()
        .expect("python3 (with mcap, mcap-ros2-support)");
    let scan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert!(
        scan["error"].is_null(),
        "{scan} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(scan["per_topic"]["/tf"].as_u64(), Some(tf), "{scan}");
    assert_eq!(scan["per_topic"]["/gearbox/gear_markers"].as_u64(), Some(tf), "{scan}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The RViz/Foxglove topics: `/tf` turns the carrier frame by the carrier
/// angle of `state`, and the markers show each mesh in its state's colour
/// at the same stamp; both at `markers.rate_hz` of simulation time, and
/// the markers switch off while `/tf` goes on.
#[test]
fn gear_markers_and_tf_follow_the_telemetry_and_the_parameters() {
    use gearbox_sim::ros::markers::{NS_MESH_CONTACTS, NS_PLANETS};
    use gearbox_sim::schematic::{state_rgb, Geometry};
    if reexec_in_netns("gear_markers_and_tf_follow_the_telemetry_and_the_parameters") {
        return;
    }
    watchdog(60);
    let mut c = Client::new();
    let ns = "/gearbox";
    let markers = c.sub::<MarkerArray>(ns, "gear_markers", "visualization_msgs", "MarkerArray", &qos());
    let tf = c.sub::<TFMessage>("/", "tf", "tf2_msgs", "TFMessage", &qos());
    let state = c.sub::<GearboxState>(ns, "state", "gearbox_msgs", "GearboxState", &qos());
    let mesh = c.sub::<MeshStates>(ns, "mesh_states", "gearbox_msgs", "MeshStates", &qos());
    let torque = c.publisher::<Float64>(ns, "carrier_torque", "std_msgs", "Float64");
    let mut node = start_node(&["--duration", "30"]);
    // Drained often: the telemetry comes at 1 kHz into keep-last-100 queues.
    let collect = |ms: u64| {
        let (mut m, mut t, mut s, mut h) = (vec![], vec![], vec![], vec![]);
        let end = Instant::now() + Duration::from_millis(ms);
        while Instant::now() < end {
            m.extend(drain(&markers));
            t.extend(drain(&tf));
            s.extend(drain(&state));
            h.extend(drain(&mesh));
            std::thread::sleep(Duration::from_millis(5));
        }
        (m, t, s, h)
    };
    let start = Instant::now();
    while drain(&state).is_empty() {
        assert!(start.elapsed() < Duration::from_secs(20), "no telemetry");
        std::thread::sleep(Duration::from_millis(10));
    }
    let (m1, t1, s1, h1) = collect(1000);
    torque.publish(Float64 { data: -180e3 }).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let (m2, t2, s2, h2) = collect(1000);
    let geo = Geometry::default_config();
    let mut states_seen = std::collections::BTreeSet::new();
    let mut matched = 0;
    for (arrays, tfs, states, meshes) in [(&m1, &t1, &s1, &h1), (&m2, &t2, &s2, &h2)] {
        assert!(
            arrays.len() >= 20 && tfs.len() >= 20,
            "{} arrays, {} tf",
            arrays.len(),
            tfs.len()
        );
        let state_at = |t: i64| states.iter().find(|s| s.header.stamp.as_nanos() == t);
        for w in tfs.windows(2) {
            let dt = w[1].transforms[0].header.stamp.as_nanos() - w[0].transforms[0].header.stamp.as_nanos();
            assert!((33_000_000..=34_000_000).contains(&dt), "/tf every 1/30 s: {dt} ns");
        }
        for m in tfs.iter() {
            let ts = &m.transforms[0];
            assert_eq!(
                (ts.header.frame_id.as_str(), ts.child_frame_id.as_str()),
                ("gearbox_housing", "gearbox_carrier")
            );
            if let Some(s) = state_at(ts.header.stamp.as_nanos()) {
                let q = ts.transform.rotation;
                let phi = s.carrier_angle_rad;
                assert!((q.z - (phi / 2.0).sin()).abs() < 1e-12 && (q.w - (phi / 2.0).cos()).abs() < 1e-12);
                matched += 1;
            }
        }
        for a in arrays.iter() {
            let ms: Vec<&Marker> = a.markers.iter().filter(|m| m.action != Marker::DELETEALL).collect();
            assert_eq!(ms.len(), 4 + 10 * 3, "markers: 4 shared, 10 per planet");
            assert!(ms.iter().all(|m| m.header.frame_id == "gearbox_carrier"));
            let t = ms[0].header.stamp.as_nanos();
            let (Some(s), Some(h)) = (state_at(t), meshes.iter().find(|m| m.header.stamp.as_nanos() == t)) else {
                continue;
            };
            for j in 0..3 {
                for (k, st) in [h.sun_state[j], h.ring_state[j]].into_iter().enumerate() {
                    states_seen.insert(st);
                    let c = ms
                        .iter()
                        .find(|m| m.ns == NS_MESH_CONTACTS && m.id == (2 * j + k) as i32)
                        .unwrap();
                    let want = state_rgb(st).map(|v| v as f32 / 255.0);
                    assert_eq!([c.color.r, c.color.g, c.color.b], want, "mesh {j}/{k} in state {st}");
                }
                let p = ms.iter().find(|m| m.ns == NS_PLANETS && m.id == j as i32).unwrap();
                let i = s
                    .names
                    .iter()
                    .position(|n| *n == format!("planet_{}.zeta", j + 1))
                    .unwrap();
                let (zeta, eta) = (s.position_m[i], s.position_m[i + 1]);
                let (sp, cp) = geo.planet_angles_rad[j].sin_cos();
                let want = [
                    geo.centre_distance_m * cp + 100.0 * (zeta * cp - eta * sp),
                    geo.centre_distance_m * sp + 100.0 * (zeta * sp + eta * cp),
                ];
                assert!((p.pose.position.x - want[0]).abs() < 1e-12 && (p.pose.position.y - want[1]).abs() < 1e-12);
            }
        }
    }
    assert!(matched >= 20, "{matched} /tf matched a state stamp");
    assert!(
        states_seen.contains(&MeshStates::DRIVE) && states_seen.contains(&MeshStates::BACK),
        "{states_seen:?}"
    );
    // Markers off, /tf slower: both take effect while running.
    let node_ns = "/gearbox/gearbox_sim";
    for (name, value) in [
        ("markers.enabled", ParameterValue::Boolean(false)),
        ("markers.rate_hz", ParameterValue::Double(10.0)),
    ] {
        let r: SetParametersResponse = c.call(
            node_ns,
            "set_parameters",
            "rcl_interfaces",
            "SetParameters",
            SetParametersRequest {
                parameter: vec![Parameter {
                    name: name.into(),
                    value,
                }
                .into()],
            },
        );
        assert!(r.results[0].successful, "{name}: {:?}", r.results[0]);
    }
    std::thread::sleep(Duration::from_millis(300));
    let _ = collect(100);
    let (m3, t3, _, _) = collect(1000);
    assert!(m3.is_empty(), "markers off, yet {} arrays", m3.len());
    // 10 Hz of simulation time (wall time is not checked: ticks late on a busy machine are caught up).
    assert!(t3.len() >= 5, "/tf at 10 Hz: {} in 1 s", t3.len());
    for w in t3.windows(2) {
        let dt = w[1].transforms[0].header.stamp.as_nanos() - w[0].transforms[0].header.stamp.as_nanos();
        assert_eq!(dt, 100_000_000, "/tf every 0.1 s of simulation time");
    }
    unsafe {
        libc_kill(node.id() as i32, 15);
    }
    assert!(node.wait().unwrap().success());
}

/// Issue 9: the `/diagnostics` level reflects the last few seconds, not the
/// whole run: WARN while the ticks overrun (asked for 1000x real time, far
/// beyond any machine), OK again once a window has passed at real time,
/// while the cumulative counts stay.
#[test]
fn diagnostics_level_warns_while_ticks_overrun_and_clears_after_the_window() {
    if reexec_in_netns("diagnostics_level_warns_while_ticks_overrun_and_clears_after_the_window") {
        return;
    }
    watchdog(90);
    let mut c = Client::new();
    let diag = c.sub::<DiagnosticArray>("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray", &qos());
    // Publishing at 10 Hz keeps the I/O side idle while physics runs flat out.
    let mut node = start_node(&[
        "--ros-args",
        "-p",
        "simulation.real_time_factor:=1000.0",
        "-p",
        "simulation.publish_rate_hz:=10.0",
    ]);
    let value = |s: &DiagnosticStatus, key: &str| -> u64 {
        s.values
            .iter()
            .find(|kv| kv.key == key)
            .and_then(|kv| kv.value.parse().ok())
            .unwrap_or_else(|| panic!("no numeric {key} in {s:?}"))
    };
    let statuses = || drain(&diag).into_iter().flat_map(|d| d.status).collect::<Vec<_>>();

    let start = Instant::now();
    let warn = loop {
        if let Some(s) = statuses().into_iter().find(|s| s.level == DiagnosticStatus::WARN) {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no WARN while every tick overruns"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(warn.message.contains("ticks overran in the last"), "{}", warn.message);
    let window_overruns = value(&warn, "window_tick_overruns");
    let limit = value(&warn, "window_tick_overrun_limit");
    assert!(
        window_overruns > limit && window_overruns <= value(&warn, "window_ticks"),
        "{warn:?}"
    );
    let overruns_at_warn = value(&warn, "tick_overruns");

    // Back to real time.
    let r: SetParametersResponse = c.call(
        "/gearbox/gearbox_sim",
        "set_parameters",
        "rcl_interfaces",
        "SetParameters",
        SetParametersRequest {
            parameter: vec![Parameter {
                name: "simulation.real_time_factor".into(),
                value: ParameterValue::Double(1.0),
            }
            .into()],
        },
    );
    assert!(r.results[0].successful, "{:?}", r.results[0]);
    let set_at = Instant::now();
    let mut last = warn;
    let ok = loop {
        for s in statuses() {
            last = s;
            if last.level == DiagnosticStatus::OK {
                break;
            }
        }
        if last.level == DiagnosticStatus::OK {
            break last;
        }
        assert!(
            set_at.elapsed() < Duration::from_secs(20),
            "still not OK 20 s after real time was restored: {last:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let cleared_after = set_at.elapsed();
    eprintln!("OK again {cleared_after:?} after real time was restored: {ok:?}");
    // Not before the overruns have left the 5 s window, and not reset.
    assert!(
        cleared_after > Duration::from_secs(3),
        "cleared after {cleared_after:?}"
    );
    assert_eq!(ok.message, "running");
    assert!(
        value(&ok, "window_tick_overruns") <= value(&ok, "window_tick_overrun_limit"),
        "{ok:?}"
    );
    assert!(
        value(&ok, "tick_overruns") >= overruns_at_warn,
        "the cumulative count stays: {ok:?}"
    );
    assert!(value(&ok, "window_ticks") > 3000, "real time again: {ok:?}");

    unsafe {
        libc_kill(node.id() as i32, 15);
    }
    assert!(node.wait().unwrap().success());
}
