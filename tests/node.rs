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
        let deadline = Instant::now() + PATIENCE;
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

/// The node under test; killed if the test ends early (a panic), so a failed
/// test does not hold the harness until the node's `--duration` runs out.
struct NodeProc(Child);

impl std::ops::Deref for NodeProc {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for NodeProc {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for NodeProc {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn start_node(args: &[&str]) -> NodeProc {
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
        .map(NodeProc)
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

/// Held by the tests that run a node flat out: one such CPU hog at a time
/// beside the other tests' nodes on a 2-CPU machine.
static FLAT_OUT: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// How long any wait for the node may take. Generous: the machine may be
/// loaded; the waits end as soon as their condition holds.
const PATIENCE: Duration = Duration::from_secs(60);

/// Takes messages until one satisfies `ok` (each is passed to `seen`
/// first); panics with `what` after `PATIENCE`.
fn wait_for<T: 'static + serde::de::DeserializeOwned>(
    s: &ros2_client::Subscription<T>,
    what: &str,
    mut ok: impl FnMut(&T, &ros2_client::MessageInfo) -> bool,
) -> T {
    let start = Instant::now();
    loop {
        while let Ok(Some((m, info))) = s.take() {
            if ok(&m, &info) {
                return m;
            }
        }
        assert!(start.elapsed() < PATIENCE, "{what}: not within {PATIENCE:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// One /diagnostics message: the node's wall time of publication (its
/// source timestamp, seconds since the epoch) and its key/value pairs.
struct Diag {
    wall_s: f64,
    values: Vec<KeyValue>,
}

impl Diag {
    fn num(&self, key: &str) -> f64 {
        self.values
            .iter()
            .find(|kv| kv.key == key)
            .and_then(|kv| kv.value.parse().ok())
            .unwrap_or_else(|| panic!("no numeric {key} in the diagnostics"))
    }

    fn get(&self, key: &str) -> &str {
        let kv = self.values.iter().find(|kv| kv.key == key);
        kv.map_or("", |kv| kv.value.as_str())
    }

    /// The sim time of publication in ticks (1 ms).
    fn tick(&self) -> i64 {
        (self.num("sim_time_s") * 1e3).round() as i64
    }
}

/// Waits for a /diagnostics message that satisfies `ok`.
fn wait_diag(diag: &ros2_client::Subscription<DiagnosticArray>, what: &str, mut ok: impl FnMut(&Diag) -> bool) -> Diag {
    let mut found = None;
    wait_for(diag, what, |d, info| {
        let Some(src) = info.source_timestamp() else {
            return false;
        };
        let values: Vec<KeyValue> = d.status.iter().flat_map(|s| s.values.iter().cloned()).collect();
        if !values.iter().any(|kv| kv.key == "sim_time_s") {
            return false;
        }
        let d = Diag {
            wall_s: src.to_nanos() as f64 * 1e-9,
            values,
        };
        let hit = ok(&d);
        if hit {
            found = Some(d);
        }
        hit
    });
    found.unwrap()
}

/// Seconds since the epoch, the clock the node stamps its messages with.
fn wall_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// The sim time of a telemetry sample in ticks (1 ms).
fn tick_of(m: &ToothForces) -> i64 {
    (m.header.stamp.as_nanos() as f64 * 1e-6).round() as i64
}

/// The next `n` tooth-force samples stamped after tick `after`, waiting as
/// long as the node needs (samples are matched by stamp, not arrival time).
fn tooth_after(tooth: &ros2_client::Subscription<ToothForces>, after: i64, n: usize) -> Vec<ToothForces> {
    let mut v = Vec::new();
    wait_for(
        tooth,
        &format!("{n} tooth_forces samples after tick {after}"),
        |m, _| {
            if tick_of(m) > after {
                v.push(m.clone());
            }
            v.len() >= n
        },
    );
    v
}

#[test]
fn node_publishes_takes_commands_serves_world_control_and_parameters() {
    if reexec_in_netns("node_publishes_takes_commands_serves_world_control_and_parameters") {
        return;
    }
    watchdog(300);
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
        "300",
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
        assert!(start.elapsed() < PATIENCE, "no tooth_forces within {PATIENCE:?}");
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
    let b = wait_for(&bearings, "bearing_loads", |_, _| true);
    let m = wait_for(&states, "mesh_states", |_, _| true);
    let s = wait_for(&state, "state", |_, _| true);
    let v = wait_for(&vib, "vibration", |_, _| true);
    let k = wait_for(&clock, "a /clock later than the first telemetry", |k, _| {
        k.clock.as_nanos() > t0
    });
    assert!(
        b.planet_magnitude_n.len() == 3 && b.planet_magnitude_n[0] > 1e5,
        "{b:?}"
    );
    assert!(m.sun_state.iter().all(|s| *s == MeshStates::DRIVE), "{m:?}");
    assert!(s.names.len() == 18 && s.position_m.len() == 18, "{s:?}");
    assert!(v.sample_rate_hz == 10_000.0 && !v.accel_x_m_per_s2.is_empty());
    assert_eq!(v.header.frame_id, "gearbox_housing", "vibration is in the fixed frame");
    assert!(k.clock.as_nanos() > t0);

    // A torque step: the mean drive force follows in proportion, once it
    // has taken effect (the node counts it accepted) and settled (0.8 s of
    // sim time later).
    torque.publish(Float64 { data: 270e3 }).unwrap();
    let d = wait_diag(&diag, "the torque step accepted", |d| d.num("accepted_commands") >= 1.0);
    let after = mean_sun_drive(&tooth_after(&tooth, d.tick() + 800, 300));
    assert!(
        (after / base - 1.5).abs() < 0.02,
        "after a 1.5x torque step: {after} vs {base}"
    );

    // A command flood far above the tick rate does not slow the physics and
    // is coalesced: the node's own clock (in /diagnostics, at 1 Hz, stamped
    // with the node's wall time) keeps pace with its wall clock while ~20
    // commands arrive per tick, and it forwards at most one a loop turn.
    // Count-based: the client sends FLOOD_N commands however long that
    // takes; it catches up in bursts when it is descheduled.
    const FLOOD_N: u64 = 20_000;
    const PER_TICK: u64 = 20;
    let now = wall_now_s();
    let d0 = wait_diag(&diag, "diagnostics before the flood", |d| d.wall_s >= now);
    let w0 = Instant::now();
    let (mut sent, mut failed) = (0u64, 0u64);
    while sent < FLOOD_N {
        let due = (w0.elapsed().as_secs_f64() * 1e3) as u64 * PER_TICK + PER_TICK;
        while sent < due.min(FLOOD_N) {
            match torque.publish(Float64 { data: 270e3 }) {
                Ok(()) => sent += 1,
                Err(_) => failed += 1,
            }
            assert!(failed < FLOOD_N, "publishing the flood fails: {failed} errors");
        }
        std::thread::sleep(Duration::from_micros(900));
    }
    let flood_secs = w0.elapsed().as_secs_f64();
    let flood_end = wall_now_s();
    let d1 = wait_diag(&diag, "diagnostics after the flood", |d| d.wall_s >= flood_end);
    let client_rate = sent as f64 / flood_secs;
    let pace = (d1.num("sim_time_s") - d0.num("sim_time_s")) / (d1.wall_s - d0.wall_s);
    let accepted = d1.num("accepted_commands") - d0.num("accepted_commands");
    let ticks = d1.num("ticks") - d0.num("ticks");
    eprintln!(
        "flood: {sent} commands in {flood_secs:.3} s ({client_rate:.0}/s, {failed} failed publishes); \
         the node simulated {:.3} s in {:.3} s of its wall time, {ticks} ticks, forwarded {accepted}",
        d1.num("sim_time_s") - d0.num("sim_time_s"),
        d1.wall_s - d0.wall_s,
    );
    let tick_rate_hz = 1000.0;
    // Aimed at 20 a tick; a client starved of CPU (2 cores, both busy) was
    // seen to reach 4.5 a tick. Two a tick still forces coalescing.
    assert!(
        client_rate > 2.0 * tick_rate_hz,
        "the flood ({client_rate:.0} commands/s) must be far above the tick rate"
    );
    // Diagnostics are stamped by the node's loop (1 ms granularity).
    assert!((pace - 1.0).abs() < 0.1, "physics pace {pace} under a command flood");
    // Counted, and coalesced: at most about one forwarded per loop turn
    // (the loop wakes with each tick or its 1 ms timeout), far fewer than sent.
    assert!(accepted >= 1.0, "the flood was not counted: {accepted}");
    assert!(
        accepted <= 2.0 * ticks + 100.0 && accepted < sent as f64 / 2.0,
        "not coalesced: {accepted} forwarded of {sent} in {ticks} ticks"
    );

    // Bad commands are rejected, logged and counted; the run goes on. They
    // queue behind what is left of the flood, so wait for the node to count
    // them (the rosout warning is rate-limited to one a second: expect one).
    let rejected_before = d1.num("rejected_commands");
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
    let d = wait_diag(&diag, "diagnostics counting the 3 bad commands", |d| {
        d.num("rejected_commands") >= rejected_before + 3.0
    });
    let mut logs = Vec::new();
    let start = Instant::now();
    while !logs.iter().any(|l: &Log| l.level == 30 && l.msg.contains("rejected")) {
        logs.extend(drain(&rosout));
        assert!(
            start.elapsed() < PATIENCE,
            "no rejection warning in /rosout: {:?}",
            logs.iter().map(|l| &l.msg).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Issue 11 gap 4: rcl's logger name for /gearbox/gearbox_sim.
    assert!(
        logs.iter().all(|l| l.name == "gearbox.gearbox_sim"),
        "logger names {:?}",
        logs.iter().map(|l| &l.name).collect::<Vec<_>>()
    );
    // Samples simulated after the node counted the rejections.
    let still = mean_sun_drive(&tooth_after(&tooth, d.tick(), 100));
    assert!((still / base - 1.5).abs() < 0.02, "last good command kept: {still}");

    // World control: pause, single step (exactly one tick), resume. Judged
    // on sim time, not on arrival times: paused means two diagnostics a
    // second apart report the same sim time and no sample is stamped later.
    let r: TriggerResponse = c.call(ns, "pause", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success, "{r:?}");
    let mut prev = None;
    let p = wait_diag(&diag, "the sim time standing still while paused", |d| {
        let still = d.get("paused") == "true" && prev == Some(d.tick());
        prev = (d.get("paused") == "true").then(|| d.tick());
        still
    });
    let paused_at = p.tick();
    let later: Vec<i64> = drain(&tooth).iter().map(tick_of).filter(|t| *t > paused_at).collect();
    assert!(later.is_empty(), "paused at tick {paused_at}, yet published {later:?}");
    let r: TriggerResponse = c.call(ns, "step", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success, "{r:?}");
    let stepped = tooth_after(&tooth, paused_at, 1);
    assert_eq!(tick_of(&stepped[0]), paused_at + 1, "one step, one tick");
    let now = wall_now_s();
    let d = wait_diag(&diag, "diagnostics after the step", |d| d.wall_s >= now + 1.0);
    assert_eq!(d.tick(), paused_at + 1, "one step, one tick");
    let later: Vec<i64> = drain(&tooth)
        .iter()
        .map(tick_of)
        .filter(|t| *t > paused_at + 1)
        .collect();
    assert!(later.is_empty(), "one step, one sample; also {later:?}");
    let r: TriggerResponse = c.call(ns, "resume", "std_srvs", "Trigger", TriggerRequest::default());
    assert!(r.success);
    let resumed = tooth_after(&tooth, paused_at + 1, 51);
    assert_eq!(
        tick_of(&resumed[0]),
        paused_at + 2,
        "running again, from where it stood"
    );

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
    // 600 ticks from the newest sample on, once the change has arrived.
    let newest = drain(&tooth).last().map_or(paused_at, tick_of);
    let tf = tooth_after(&tooth, newest, 600);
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
    watchdog(300);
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
        assert!(start.elapsed() < PATIENCE, "no diagnostics while paused");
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
            break s;
        }
        assert!(start.elapsed() < PATIENCE, "node did not stop");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(!status.success(), "a blow-up must exit non-zero");
    // What the node sent before it exited may still be on its way.
    let is_error = |d: &DiagnosticArray| d.status.iter().any(|s| s.level == DiagnosticStatus::ERROR);
    if !diags.iter().any(is_error) {
        diags.push(wait_for(&diag, "an ERROR diagnostic", |d, _| is_error(d)));
    }
    forces.extend(drain(&tooth));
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
    watchdog(300);
    let dir = std::env::temp_dir().join(format!("gearbox-run-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut c = Client::new();
    let tooth = c.sub::<ToothForces>("/gearbox", "tooth_forces", "gearbox_msgs", "ToothForces", &qos());
    let torque = c.publisher::<Float64>("/gearbox", "carrier_torque", "std_msgs", "Float64");
    let diag = c.sub::<DiagnosticArray>("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray", &qos());
    let mut node = start_node(&[
        "--duration",
        "120",
        "--record",
        dir.to_str().unwrap(),
        "--flush-interval-ms",
        "200",
        // Recorded under the name published (rcl's resolution: /gearbox/tf).
        "--ros-args",
        "-r",
        "/tf:=tf",
    ]);
    let start = Instant::now();
    while drain(&tooth).is_empty() {
        assert!(start.elapsed() < PATIENCE, "no telemetry");
        std::thread::sleep(Duration::from_millis(10));
    }
    // One at a time, each waited for until the node counts it, so all three
    // have been received (and recorded) before the SIGINT.
    for (v, key, n) in [
        (200e3, "accepted_commands", 1.0),
        (f64::NAN, "rejected_commands", 1.0),
        (190e3, "accepted_commands", 2.0),
    ] {
        torque.publish(Float64 { data: v }).unwrap();
        wait_diag(&diag, &format!("{key} reaching {n} after {v}"), |d| d.num(key) >= n);
    }
    // More than a second of ticks recorded.
    wait_diag(&diag, "1.5 s of sim time", |d| d.num("sim_time_s") > 1.5);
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
    // /tf and the markers at 30 Hz of simulation time, one each: at the first published tick of
    // every 1/30 s period (`node::markers`). Telemetry samples the I/O side had no room for are
    // dropped and counted (a loaded machine: 89 in one CI run), so the count is that of the
    // periods holding a recorded tick, not the recorded ticks times 30 Hz.
    let every_ns = (1e9_f64 / 30.0) as u64;
    let mut periods = std::collections::BTreeSet::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mcap") {
            let buf = std::fs::read(&p).unwrap();
            for m in mcap::MessageStream::new(&buf).unwrap() {
                let m = m.unwrap();
                if m.channel.topic == "/gearbox/tooth_forces" {
                    periods.insert(m.log_time / every_ns);
                }
            }
        }
    }
    let tf = count("/gearbox/tf");
    assert_eq!(count("/tf"), 0, "remapped: {info}");
    assert!(
        tf > 0 && (tf as i64 - periods.len() as i64).abs() <= 1,
        "{tf} /tf for {} periods holding one of the {ticks} recorded ticks",
        periods.len()
    );
    assert_eq!(count("/gearbox/gear_markers"), tf, "{info}");
    // An independent reader decodes them from the schema text in the file.
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let out = Command::new(common::test_python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/record_decode.py"))
        .args(["scan", file.to_str().unwrap()])
        .output()
        .expect("the test venv's python (with mcap, mcap-ros2-support)");
    let scan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    assert!(
        scan["error"].is_null(),
        "{scan} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(scan["per_topic"]["/gearbox/tf"].as_u64(), Some(tf), "{scan}");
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
    watchdog(300);
    let mut c = Client::new();
    let ns = "/gearbox";
    let markers = c.sub::<MarkerArray>(ns, "gear_markers", "visualization_msgs", "MarkerArray", &qos());
    let tf = c.sub::<TFMessage>("/", "tf", "tf2_msgs", "TFMessage", &qos());
    let state = c.sub::<GearboxState>(ns, "state", "gearbox_msgs", "GearboxState", &qos());
    let mesh = c.sub::<MeshStates>(ns, "mesh_states", "gearbox_msgs", "MeshStates", &qos());
    let torque = c.publisher::<Float64>(ns, "carrier_torque", "std_msgs", "Float64");
    let mut node = start_node(&["--duration", "300"]);
    // Drained often: the telemetry comes at 1 kHz into keep-last-100 queues.
    // Count-based (about 1 s of simulation at 30 Hz), however long the
    // machine takes; `back` also waits for a mesh in back-side contact.
    let collect = |back: bool| {
        let (mut m, mut t, mut s, mut h) = (vec![], vec![], vec![], vec![]);
        let start = Instant::now();
        let is_back = |x: &MeshStates| x.sun_state.iter().chain(&x.ring_state).any(|s| *s == MeshStates::BACK);
        while m.len() < 30 || t.len() < 30 || back && !h.iter().any(is_back) {
            m.extend(drain(&markers));
            t.extend(drain(&tf));
            s.extend(drain(&state));
            h.extend(drain(&mesh));
            assert!(
                start.elapsed() < PATIENCE,
                "{} arrays, {} tf in {PATIENCE:?}",
                m.len(),
                t.len()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        (m, t, s, h)
    };
    let start = Instant::now();
    while drain(&state).is_empty() {
        assert!(start.elapsed() < PATIENCE, "no telemetry");
        std::thread::sleep(Duration::from_millis(10));
    }
    let (m1, t1, s1, h1) = collect(false);
    torque.publish(Float64 { data: -180e3 }).unwrap();
    let (m2, t2, s2, h2) = collect(true);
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
        // One /tf per 1/30 s period, at the first tick of the period the
        // I/O thread publishes. A sample dropped under load (counted)
        // takes its /tf along, so the exact spacing is checked where every
        // tick between two /tf reached this subscriber.
        let ms = |ns: i64| (ns + 500_000).div_euclid(1_000_000);
        let ticks: std::collections::HashSet<i64> = states.iter().map(|s| ms(s.header.stamp.as_nanos())).collect();
        const PERIOD_NS: i64 = 1_000_000_000 / 30;
        let mut whole = 0;
        for w in tfs.windows(2) {
            let (a, b) = (
                w[0].transforms[0].header.stamp.as_nanos(),
                w[1].transforms[0].header.stamp.as_nanos(),
            );
            assert!(
                b / PERIOD_NS > a / PERIOD_NS,
                "two /tf in one 1/30 s period: {a} and {b} ns"
            );
            if (ms(a)..=ms(b)).all(|t| ticks.contains(&t)) {
                let due = (a / PERIOD_NS + 1) * PERIOD_NS;
                assert!(
                    (due..due + 1_000_000).contains(&b),
                    "/tf at {a} ns, then {b} ns, not at the first tick from {due} ns"
                );
                whole += 1;
            }
        }
        assert!(whole >= 10, "only {whole} /tf intervals with every tick received");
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
    // Both took effect when the second answer came: from the first /tf pair
    // 0.1 s apart on, no markers are stamped later, and /tf goes on at 10 Hz
    // of simulation time (wall time is not checked: ticks late on a busy
    // machine are caught up).
    let stamp = |m: &TFMessage| m.transforms[0].header.stamp.as_nanos();
    let mut prev = None;
    let since = wait_for(&tf, "/tf at 10 Hz", |m, _| {
        let hit = prev.is_some_and(|p| stamp(m) - p == 100_000_000);
        prev = Some(stamp(m));
        hit
    });
    let since = stamp(&since);
    let mut t3 = vec![];
    let mut m3 = vec![];
    let start = Instant::now();
    while t3.len() < 10 {
        t3.extend(drain(&tf));
        m3.extend(
            drain(&markers)
                .into_iter()
                .filter(|a| a.markers.iter().any(|m| m.header.stamp.as_nanos() > since)),
        );
        assert!(start.elapsed() < PATIENCE, "{} /tf at 10 Hz in {PATIENCE:?}", t3.len());
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(m3.is_empty(), "markers off, yet {} arrays", m3.len());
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
    let _one = FLAT_OUT.lock();
    if reexec_in_netns("diagnostics_level_warns_while_ticks_overrun_and_clears_after_the_window") {
        return;
    }
    watchdog(300);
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
        assert!(start.elapsed() < PATIENCE, "no WARN while every tick overruns");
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
            set_at.elapsed() < PATIENCE,
            "still not OK {PATIENCE:?} after real time was restored: {last:?}"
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

/// A node that cannot keep up (a real-time factor above what the machine
/// manages) never sleeps. With SCHED_FIFO kept, it used up the kernel's
/// real-time budget, and the throttling that followed stalled a second
/// node's DDS thread for 0.9 s (`/tf` of that node skipped 27 periods;
/// CI of the stop before, and 6 of 6 runs of the two tests together; this
/// test, with SCHED_FIFO kept, did not end in 10 minutes). It now gives
/// SCHED_FIFO up while it hardly sleeps, and retakes it after.
#[test]
fn a_node_that_cannot_keep_up_does_not_stall_another() {
    let _one = FLAT_OUT.lock();
    if reexec_in_netns("a_node_that_cannot_keep_up_does_not_stall_another") {
        return;
    }
    watchdog(300);
    let mut c = Client::new();
    let diag = c.sub::<DiagnosticArray>("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray", &qos());
    // The paced node's (the other's is remapped away).
    let tf = c.sub::<TFMessage>("/", "tf", "tf2_msgs", "TFMessage", &qos());
    let status_of = |node: &str| {
        let name = format!("{node}: simulation");
        move |d: &DiagnosticArray| d.status.iter().find(|s| s.name == name).cloned()
    };
    let get = |s: &DiagnosticStatus, key: &str| -> String {
        let kv = s.values.iter().find(|kv| kv.key == key);
        kv.map_or_else(|| panic!("no {key} in {s:?}"), |kv| kv.value.clone())
    };
    let mut flat_out = start_node(&[
        "--ros-args",
        "-r",
        "__ns:=/flat_out",
        "-r",
        "__node:=flat_out",
        "-p",
        "simulation.real_time_factor:=1000.0",
        "-p",
        "simulation.publish_rate_hz:=10.0",
        "-r",
        "/tf:=/flat_out/tf",
    ]);
    // Flat out for a while (every tick overran in its window) before the other starts.
    let behind = status_of("flat_out");
    let start = Instant::now();
    let warn = loop {
        if let Some(s) = drain(&diag)
            .iter()
            .filter_map(&behind)
            .find(|s| s.level == DiagnosticStatus::WARN)
        {
            break s;
        }
        assert!(start.elapsed() < PATIENCE, "the flat-out node never warned");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut paced = start_node(&[]);
    let (mut tfs, mut last_paced, mut last_behind) = (Vec::new(), None, warn);
    let paced_status = status_of("gearbox_sim");
    let start = Instant::now();
    // About 3 s of the paced node's time, while the other goes on flat out.
    while tfs.len() < 90 {
        tfs.extend(drain(&tf));
        for d in drain(&diag) {
            last_paced = paced_status(&d).or(last_paced);
            last_behind = behind(&d).unwrap_or(last_behind);
        }
        assert!(start.elapsed() < PATIENCE, "{} /tf in {PATIENCE:?}", tfs.len());
        std::thread::sleep(Duration::from_millis(5));
    }
    let still_behind = last_behind;
    let stamps: Vec<i64> = tfs.iter().map(|m| m.transforms[0].header.stamp.as_nanos()).collect();
    // A sample or two dropped under load (counted) may skip a period; the
    // stall was 27 of them.
    let gaps: Vec<i64> = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|dt| !(33_000_000..=34_000_000).contains(dt))
        .collect();
    assert!(
        gaps.iter().all(|dt| *dt < 200_000_000),
        "the paced node's /tf stalled: gaps {gaps:?} ns"
    );
    // Where SCHED_FIFO is granted (root), the flat-out node gave it up.
    if last_paced
        .as_ref()
        .is_some_and(|s| get(s, "realtime_priority") == "true")
    {
        assert_eq!(get(&still_behind, "realtime_priority"), "false", "{still_behind:?}");
        assert!(get(&still_behind, "realtime_priority_yields").parse::<u64>().unwrap() >= 1);
    }
    for n in [&mut paced, &mut flat_out] {
        unsafe {
            libc_kill(n.id() as i32, 15);
        }
        assert!(n.wait().unwrap().success());
    }
}
