//! The DDS I/O thread: the ROS 2 node with its publishers, subscriptions,
//! world-control services and parameters. It validates every command before
//! it reaches the physics thread and counts what it rejects.

use super::env::DdsEnvironment;
use super::health::{self, RecentWindow};
use super::live_viz::{self, LiveItem};
use super::markers::{LiveMarkerSettings, SchematicTopics};
use super::recorder::{RecordCounters, RecordItem};
use super::{Control, Counters, Lateness, NodeError, TickOut};
use crate::config::spec::{self, Bound};
use crate::config::Config;
use crate::model::{AeroLoads, ContactState};
use crate::ros::faults::{
    ClearFaultsRequest, ClearFaultsResponse, FaultMsg, FaultState, InjectFaultRequest, InjectFaultResponse,
    ToothContactsMsg,
};
use crate::ros::type_description::TypeRegistry;
use crate::ros::wire::*;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use ros2_client::dds::{NodeLoggingHandle, Publisher, RosoutRaw, Server, ServiceMapping, Subscription};
use ros2_client::log::LogLevel;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, NodeName, NodeOptions, NumericRange, ParameterDescriptor, ParameterType,
    ParameterValue, QosProfile, ServiceTypeName,
};
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Names and limits of the node.
#[derive(Debug, Clone)]
pub struct NodeSettings {
    /// Node namespace (`-r __ns:=`), default `/gearbox`.
    pub namespace: String,
    /// Node name (`-r __node:=`), default `gearbox_sim`.
    pub node_name: String,
    /// Topic remaps `from:=to`, resolved as rcl does (relative names under
    /// the namespace, `~/` under the node).
    pub remaps: Vec<(String, String)>,
    /// `header.frame_id` of the telemetry.
    pub frame_id: String,
    /// Largest accepted |carrier torque| command (N m).
    pub max_torque_n_m: f64,
    /// Largest accepted |force| of an aero command (N).
    pub max_force_n: f64,
    pub status_line: bool,
    /// The physics thread starts paused.
    pub start_paused: bool,
    /// Service mapping for the world-control services.
    pub service_mapping: ServiceMapping,
}

/// The logger name rcl gives node `name` in `namespace`: the namespace
/// without its leading `/`, slashes as dots, then the name
/// (`/gearbox` + `gearbox_sim` -> `gearbox.gearbox_sim`).
pub fn logger_name(namespace: &str, name: &str) -> String {
    let ns = namespace.trim_matches('/');
    if ns.is_empty() {
        name.to_string()
    } else {
        format!("{}.{name}", ns.replace('/', "."))
    }
}

/// `/rosout` under the node's rcl logger name (ros2-client's own macro
/// would use the bare node name).
struct Logger {
    handle: NodeLoggingHandle,
    name: String,
}

impl Logger {
    fn write(&self, level: LogLevel, msg: &str, file: &str, line: u32) {
        self.handle.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            &self.name,
            msg,
            file,
            "gearbox_sim::node::dds",
            line,
        );
    }
}

macro_rules! log {
    ($logger:expr, $level:expr, $($arg:tt)+) => {
        $logger.write($level, &format!($($arg)+), file!(), line!())
    };
}

/// QoS of each topic (documented in docs/NODE.md).
fn telemetry_qos() -> QosProfile {
    // What `ros2 topic echo` and rosbag2 request by default.
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn clock_qos() -> QosProfile {
    // rclcpp's ClockQoS: best effort, keep last 1.
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

fn tf_qos() -> QosProfile {
    // tf2_ros::DynamicBroadcasterQoS: reliable, volatile, keep last 100.
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 100 })
}

fn faults_qos() -> QosProfile {
    // Latched ground truth: a late subscriber asking for transient local
    // gets the current set (one message: the whole set).
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

fn command_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// The `describe_parameters` answer for `name` (value `v`), from the
/// configuration's parameter table: description with unit, the bound in
/// words and as a range where it is one, read-only unless settable while
/// running.
fn descriptor(name: &str, v: &ParameterValue) -> Option<ParameterDescriptor> {
    let p = spec::spec(name)?;
    let range = match (p.bound, v) {
        (Bound::Range(lo, hi), ParameterValue::Integer(_)) if lo.fract() == 0.0 && hi.fract() == 0.0 => {
            NumericRange::IntegerRange {
                from_value: lo as i64,
                to_value: hi as i64,
                step: 1,
            }
        }
        (Bound::Range(lo, hi), ParameterValue::Double(_)) => NumericRange::FloatingPointRange {
            from_value: lo,
            to_value: hi,
            step: 0.0,
        },
        _ => NumericRange::NotSpecified,
    };
    let mut constraints = p.constraint();
    if !p.runtime {
        if !constraints.is_empty() {
            constraints.push_str("; ");
        }
        constraints.push_str(&format!(
            "structural: restart with --ros-args -p {name}:=<value> to change it"
        ));
    }
    Some(ParameterDescriptor {
        name: name.to_string(),
        // ros2-client fills in the type from the value.
        param_type: ParameterType::NotSet,
        description: p.description_with_unit(),
        additional_constraints: constraints,
        read_only: !p.runtime,
        dynamic_typing: false,
        range,
    })
}

fn to_parameter(v: &serde_yaml_ng::Value) -> Option<ParameterValue> {
    use serde_yaml_ng::Value as V;
    Some(match v {
        V::Bool(b) => ParameterValue::Boolean(*b),
        V::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64()?),
        V::Number(n) => ParameterValue::Double(n.as_f64()?),
        V::String(s) => ParameterValue::String(s.clone()),
        V::Sequence(items) if items.iter().all(|i| i.is_number()) => {
            ParameterValue::DoubleArray(items.iter().filter_map(|i| i.as_f64()).collect())
        }
        V::Sequence(items) => ParameterValue::StringArray(items.iter().map(|i| format!("{i:?}")).collect()),
        _ => return None,
    })
}

fn as_f64(v: &ParameterValue) -> Option<f64> {
    match v {
        ParameterValue::Double(d) => Some(*d),
        ParameterValue::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Checks a parameter change; the refusal text reaches `ros2 param set`.
fn validate_parameter(name: &str, value: &ParameterValue, tick_rate_hz: f64) -> Result<(), String> {
    let p = match spec::spec(name) {
        Some(p) if p.runtime => p,
        _ => {
            return Err(format!(
                "`{name}` is structural and read-only while running; restart with --ros-args -p {name}:=<value>"
            ))
        }
    };
    match name {
        "simulation.publish_rate_hz" => match as_f64(value) {
            Some(f)
                if f > 0.0 && f <= tick_rate_hz && ((tick_rate_hz / f) - (tick_rate_hz / f).round()).abs() < 1e-9 =>
            {
                Ok(())
            }
            _ => Err(format!("`{name}` must divide the tick rate {tick_rate_hz} Hz")),
        },
        _ if p.bound == Bound::Any => match value {
            ParameterValue::Boolean(_) => Ok(()),
            _ => Err(format!("`{name}` must be a boolean")),
        },
        _ => match as_f64(value) {
            Some(f) if f.is_finite() && p.bound.admits(f) => Ok(()),
            _ => Err(format!("`{name}` {}", p.constraint())),
        },
    }
}

struct Topics {
    tooth_forces: Publisher<ToothForces>,
    bearing_loads: Publisher<BearingLoads>,
    mesh_states: Publisher<MeshStates>,
    state: Publisher<GearboxState>,
    vibration: Publisher<Vibration>,
    /// Only with accelerometer channels, resp. a tacho, configured.
    accelerometers: Option<Publisher<Accelerometers>>,
    tacho: Option<Publisher<Tacho>>,
    clock: Publisher<Clock>,
    diagnostics: Publisher<DiagnosticArray>,
    markers: Publisher<MarkerArray>,
    tf: Publisher<TFMessage>,
    tooth_contacts: Publisher<ToothContactsMsg>,
    faults: Publisher<FaultState>,
}

struct Services {
    pause: Server<TriggerRequest, TriggerResponse>,
    resume: Server<TriggerRequest, TriggerResponse>,
    step: Server<TriggerRequest, TriggerResponse>,
    reset: Server<TriggerRequest, TriggerResponse>,
}

fn dds_err(e: impl std::fmt::Debug) -> NodeError {
    NodeError::Dds(format!("{e:?}"))
}

/// `pkg/msg/ty` with its REP 2016 hash, which its endpoints announce;
/// registered for `~/get_type_description`.
fn message_type(types: &mut TypeRegistry, pkg: &str, ty: &str) -> Result<MessageTypeName, NodeError> {
    let hash = types
        .add_message(&format!("{pkg}/{ty}"))
        .map_err(|e| NodeError::Dds(e.to_string()))?;
    Ok(MessageTypeName::new(pkg, ty).with_type_hash(&hash))
}

/// `pkg/srv/ty` with its REP 2016 hash, registered likewise.
fn service_type(types: &mut TypeRegistry, pkg: &str, ty: &str) -> Result<ServiceTypeName, NodeError> {
    let hash = types
        .add_service(&format!("{pkg}/{ty}"))
        .map_err(|e| NodeError::Dds(e.to_string()))?;
    Ok(ServiceTypeName::new(pkg, ty).with_type_hash(&hash))
}

#[allow(clippy::too_many_arguments, reason = "a thread's channel ends, counters, flags")]
pub(super) fn run(
    config: &Config,
    parameters: Vec<(String, serde_yaml_ng::Value)>,
    settings: NodeSettings,
    samples: Receiver<TickOut>,
    pool: Sender<TickOut>,
    controls: Sender<Control>,
    counters: Arc<Counters>,
    shutdown: Arc<AtomicBool>,
    recorder: Option<Sender<RecordItem>>,
    rec_counters: Arc<RecordCounters>,
    viz: Option<Sender<LiveItem>>,
) -> Result<Lateness, NodeError> {
    let env = DdsEnvironment::from_env()?;
    // Real-time priority below the physics thread's, set before the
    // participant exists so RustDDS's own event-loop thread inherits it:
    // publish-to-receive latency then holds on a busy machine too.
    super::rt::raise_priority(10);
    let ctx = Context::from_domain_participant(env.participant()?).map_err(dds_err)?;
    let tick_rate = config.simulation.tick_rate_hz;

    // Parameters: the whole configuration, dotted names as in the YAML.
    let aero = Arc::new(Mutex::new(config.model.aero.clone()));
    let mut options = NodeOptions::new().enable_rosout(true).start_parameter_services(true);
    for (name, value) in &parameters {
        if let Some(v) = to_parameter(value) {
            if let Some(d) = descriptor(name, &v) {
                options = options.describe_parameter(d);
            }
            options = options.declare_parameter(name, v);
        }
    }
    let validator_rate = tick_rate;
    // Declarations pass through the validator too: only changes after
    // start-up are checked.
    let started = Arc::new(AtomicBool::new(false));
    let validator_started = started.clone();
    let action_started = started.clone();
    let action_controls = controls.clone();
    let action_aero = aero.clone();
    let marker_settings = LiveMarkerSettings::new(&config.markers);
    let action_markers = marker_settings.clone();
    options = options
        .parameter_validator(Box::new(move |name, value| {
            if !validator_started.load(Ordering::Relaxed) {
                return Ok(());
            }
            validate_parameter(name, value, validator_rate)
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if !action_started.load(Ordering::Relaxed) {
                return Ok(());
            }
            let send = |c| {
                action_controls
                    .try_send(c)
                    .map_err(|_| "the simulation is not accepting changes".to_string())
            };
            match name {
                "simulation.real_time_factor" => send(Control::RealTimeFactor(as_f64(value).unwrap_or(1.0))),
                "simulation.publish_rate_hz" => send(Control::PublishEveryTicks(
                    (tick_rate / as_f64(value).unwrap_or(tick_rate)).round() as u64,
                )),
                "gravity_enabled" => send(Control::Gravity(matches!(value, ParameterValue::Boolean(true)))),
                "markers.enabled" => {
                    action_markers.set_enabled(matches!(value, ParameterValue::Boolean(true)));
                    Ok(())
                }
                "markers.rate_hz" => {
                    action_markers.set_rate_hz(as_f64(value).unwrap_or(30.0));
                    Ok(())
                }
                _ if name.starts_with("aero.") => {
                    let mut a = action_aero.lock().map_err(|_| "poisoned".to_string())?;
                    let f = as_f64(value);
                    match name {
                        "aero.enabled" => a.enabled = matches!(value, ParameterValue::Boolean(true)),
                        "aero.amplitude_force_x_n" => a.amplitude_force_x_n = f.unwrap_or(0.0),
                        "aero.amplitude_force_y_n" => a.amplitude_force_y_n = f.unwrap_or(0.0),
                        "aero.amplitude_torque_n_m" => a.amplitude_torque_n_m = f.unwrap_or(0.0),
                        _ => {}
                    }
                    send(Control::Aero(AeroLoads { ..a.clone() }))
                }
                // use_sim_time and other built-ins need nothing from us.
                _ => Ok(()),
            }
        }));
    let node_name = NodeName::new(&settings.namespace, &settings.node_name).map_err(|e| {
        NodeError::Environment(format!(
            "node name {}/{}: {e:?}",
            settings.namespace, settings.node_name
        ))
    })?;
    let mut node = ctx.new_node(node_name, options).map_err(dds_err)?;
    started.store(true, Ordering::Relaxed);
    let spinner = node.spinner().map_err(dds_err)?;
    std::thread::Builder::new()
        .name("ros2-spinner".into())
        .spawn(move || {
            let _ = futures::executor::block_on(spinner.spin());
        })
        .map_err(|e| NodeError::Dds(e.to_string()))?;

    let ns = settings.namespace.clone();
    // As the recording resolves them (`app::run`).
    let node_fqn = crate::ros::names::node_fqn(&ns, &settings.node_name);
    // As rcl resolves them: `-r /tf:=tf` moves /tf into the namespace.
    let remaps = crate::ros::names::resolve_remaps(&settings.remaps, &ns, &node_fqn);
    let name = |base: &str| -> Result<Name, NodeError> {
        let target = crate::ros::names::remapped(crate::ros::names::resolve(base, &ns, &node_fqn), &remaps);
        let (n, b) = target.rsplit_once('/').unwrap_or(("", &target));
        Name::new(if n.is_empty() { "/" } else { n }, b)
            .map_err(|e| NodeError::Environment(format!("topic name {target}: {e:?}")))
    };
    let mut types = TypeRegistry::default();
    macro_rules! publisher {
        ($t:ty, $base:expr, $pkg:expr, $ty:expr, $qos:expr) => {{
            let topic = node
                .create_topic(&name($base)?, message_type(&mut types, $pkg, $ty)?, &$qos)
                .map_err(dds_err)?;
            node.create_publisher::<$t>(&topic, None).map_err(dds_err)?
        }};
    }
    let q = telemetry_qos();
    let topics = Topics {
        tooth_forces: publisher!(ToothForces, "tooth_forces", "gearbox_msgs", "ToothForces", q),
        bearing_loads: publisher!(BearingLoads, "bearing_loads", "gearbox_msgs", "BearingLoads", q),
        mesh_states: publisher!(MeshStates, "mesh_states", "gearbox_msgs", "MeshStates", q),
        state: publisher!(GearboxState, "state", "gearbox_msgs", "GearboxState", q),
        vibration: publisher!(Vibration, "vibration", "gearbox_msgs", "Vibration", q),
        accelerometers: match config.sensors.accelerometers.is_empty() {
            true => None,
            false => Some(publisher!(
                Accelerometers,
                "accelerometers",
                "gearbox_msgs",
                "Accelerometers",
                q
            )),
        },
        tacho: match config.sensors.tacho {
            None => None,
            Some(_) => Some(publisher!(Tacho, "tacho", "gearbox_msgs", "Tacho", q)),
        },
        clock: publisher!(Clock, "/clock", "rosgraph_msgs", "Clock", clock_qos()),
        diagnostics: publisher!(DiagnosticArray, "/diagnostics", "diagnostic_msgs", "DiagnosticArray", q),
        markers: publisher!(MarkerArray, "gear_markers", "visualization_msgs", "MarkerArray", q),
        tf: publisher!(TFMessage, "/tf", "tf2_msgs", "TFMessage", tf_qos()),
        tooth_contacts: publisher!(ToothContactsMsg, "tooth_contacts", "gearbox_msgs", "ToothContacts", q),
        faults: publisher!(FaultState, "faults", "gearbox_msgs", "FaultState", faults_qos()),
    };
    let torque_topic = node
        .create_topic(
            &name("carrier_torque")?,
            message_type(&mut types, "std_msgs", "Float64")?,
            &command_qos(),
        )
        .map_err(dds_err)?;
    let torque_sub: Subscription<Float64> = node.create_subscription(&torque_topic, None).map_err(dds_err)?;
    let aero_topic = node
        .create_topic(
            &name("aero_load")?,
            message_type(&mut types, "geometry_msgs", "Wrench")?,
            &command_qos(),
        )
        .map_err(dds_err)?;
    let aero_sub: Subscription<Wrench> = node.create_subscription(&aero_topic, None).map_err(dds_err)?;
    let trigger = service_type(&mut types, "std_srvs", "Trigger")?;
    // rcl's `~/get_type_description`, for the types of this node's endpoints.
    let describe_type = service_type(&mut types, "type_description_interfaces", "GetTypeDescription")?;
    let type_server: Server<GetTypeDescriptionRequest, GetTypeDescriptionResponse> = node
        .create_server(
            ServiceMapping::Enhanced,
            &Name::new(&node.fully_qualified_name(), "get_type_description")
                .map_err(|e| NodeError::Environment(format!("service name: {e:?}")))?,
            &describe_type,
            service_qos(),
            service_qos(),
        )
        .map_err(dds_err)?;
    let mut server = |base: &str| -> Result<Server<TriggerRequest, TriggerResponse>, NodeError> {
        node.create_server(
            settings.service_mapping,
            &name(base)?,
            &trigger,
            service_qos(),
            service_qos(),
        )
        .map_err(dds_err)
    };
    let services = Services {
        pause: server("pause")?,
        resume: server("resume")?,
        step: server("step")?,
        reset: server("reset")?,
    };
    // Faults: named like the world-control services (`<ns>/inject_fault`).
    let inject_type = service_type(&mut types, "gearbox_msgs", "InjectFault")?;
    let inject_server: Server<InjectFaultRequest, InjectFaultResponse> = node
        .create_server(
            settings.service_mapping,
            &name("inject_fault")?,
            &inject_type,
            service_qos(),
            service_qos(),
        )
        .map_err(dds_err)?;
    let clear_type = service_type(&mut types, "gearbox_msgs", "ClearFaults")?;
    let clear_server: Server<ClearFaultsRequest, ClearFaultsResponse> = node
        .create_server(
            settings.service_mapping,
            &name("clear_faults")?,
            &clear_type,
            service_qos(),
            service_qos(),
        )
        .map_err(dds_err)?;
    let mut fault_requests = FaultRequests::default();
    let mut faults_version = 0u64;

    let names: Vec<String> = {
        let m = crate::model::GearboxModel::new(config.model.clone());
        (0..m.dofs()).map(|i| m.layout().dof_name(i)).collect()
    };
    let mut msgs = TickMessages::new(names);
    let mut schematic = SchematicTopics::new(&config.model, &settings.frame_id, marker_settings);
    let mut lateness = Lateness::default();
    let mut last_states: Vec<ContactState> = Vec::new();
    let mut last_diag = Instant::now();
    let mut recent = RecentWindow::new(last_diag, health::Totals::default());
    let mut last_status = Instant::now();
    let mut last_status_sim = 0.0f64;
    let mut last_warn: Option<Instant> = None;
    let mut suppressed_warnings = 0u64;
    let status_line = settings.status_line && std::io::stderr().is_terminal();
    let mut last_integrator = crate::integrate::Statistics::default();
    let mut sensor_msgs = SensorMessages::new(&config.sensors, config.model.carrier_speed_rad_per_s());
    let mut paused = settings.start_paused;
    let mut fault_sent = false;
    let logger = Logger {
        handle: node.logging_handle(),
        name: logger_name(&settings.namespace, &settings.node_name),
    };
    log!(
        logger,
        LogLevel::Info,
        "gearbox_sim started: domain {}, namespace {}, tick {} Hz",
        env.domain_id,
        settings.namespace,
        tick_rate
    );
    let mut rec = RecorderQueue {
        tx: recorder.as_ref(),
        counters: &rec_counters,
        shutdown: &shutdown,
        lossless: false,
    };

    loop {
        let mut disconnected = false;
        match samples.recv_timeout(Duration::from_millis(1)) {
            Ok(first) => {
                // Publish everything queued, oldest first, then hand each
                // buffer to the recorder (or straight back to the pool).
                let mut next = Some(first);
                while let Some(out) = next {
                    lateness.record(out.lateness_ns);
                    let sensors_due = publish_tick(
                        &topics,
                        &mut msgs,
                        &mut sensor_msgs,
                        &out,
                        &settings.frame_id,
                        &mut last_states,
                        &counters,
                    );
                    last_integrator = out.integrator.clone();
                    if let Some(due) = schematic.tick(&msgs) {
                        // Recorded as published (a full recorder queue drops them, counted).
                        if rec.is_some() {
                            let _ = rec.offer(RecordItem::Tf(due.t_ns, due.tf.clone()));
                        }
                        let _ = topics.tf.publish(due.tf);
                        if let Some(m) = due.markers {
                            if rec.is_some() {
                                let _ = rec.offer(RecordItem::Markers(due.t_ns, m.clone()));
                            }
                            let _ = topics.markers.publish(m);
                        }
                    }
                    if let Some(v) = &viz {
                        // A copy for the viewer (this thread may allocate; physics does not).
                        // The tick and its sensor batches go, or are dropped, together.
                        let tick = live_viz::LiveTick {
                            sample: out.sample.clone(),
                            vibration: sensors_due.vibration.then(|| sensor_msgs.vibration.clone()),
                            accelerometers: sensor_msgs
                                .accelerometers
                                .clone()
                                .filter(|_| sensors_due.accelerometers),
                            tacho: sensor_msgs.tacho.clone().filter(|_| sensors_due.tacho),
                        };
                        offer(Some(v), LiveItem::Tick(Box::new(tick)), &counters.viz_dropped);
                    }
                    rec.forward(out, &pool);
                    next = samples.try_recv().ok();
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => disconnected = true,
        }

        // Commands: drain, validate, keep the last good one of each kind.
        let now_ns = counters.sim_time_ns.load(Ordering::Relaxed);
        let mut torque_cmd = None;
        // A payload that does not decode is consumed by the reader and counted
        // here as a rejected command; the loop goes on to the next sample.
        while let Some(taken) = taken(torque_sub.take()) {
            let m = match taken {
                Ok((m, _)) => m,
                Err(why) => {
                    reject(
                        &logger,
                        &counters,
                        &mut last_warn,
                        &mut suppressed_warnings,
                        &format!("carrier_torque rejected: {why}"),
                    );
                    continue;
                }
            };
            // Every received command is recorded, accepted or not.
            let _ = rec.offer(RecordItem::Torque(now_ns, m));
            if m.data.is_finite() {
                offer(
                    viz.as_ref(),
                    LiveItem::Torque(now_ns as i64, m.data),
                    &counters.viz_dropped,
                );
            }
            match validate_torque(m.data, settings.max_torque_n_m) {
                Ok(t) => torque_cmd = Some(t),
                Err(why) => reject(
                    &logger,
                    &counters,
                    &mut last_warn,
                    &mut suppressed_warnings,
                    &format!("carrier_torque rejected: {why}"),
                ),
            }
        }
        if let Some(t) = torque_cmd {
            send_command(&controls, &counters, Control::CarrierTorque(t));
        }
        let mut aero_cmd = None;
        while let Some(taken) = taken(aero_sub.take()) {
            let w = match taken {
                Ok((w, _)) => w,
                Err(why) => {
                    reject(
                        &logger,
                        &counters,
                        &mut last_warn,
                        &mut suppressed_warnings,
                        &format!("aero_load rejected: {why}"),
                    );
                    continue;
                }
            };
            let _ = rec.offer(RecordItem::Aero(now_ns, w));
            offer(viz.as_ref(), LiveItem::Aero(now_ns as i64, w), &counters.viz_dropped);
            match validate_wrench(&w, settings.max_force_n, settings.max_torque_n_m) {
                Ok(c) => aero_cmd = Some(c),
                Err(why) => reject(
                    &logger,
                    &counters,
                    &mut last_warn,
                    &mut suppressed_warnings,
                    &format!("aero_load rejected: {why}"),
                ),
            }
        }
        if let Some(c) = aero_cmd {
            send_command(&controls, &counters, c);
        }

        // World control.
        for (srv, what) in [
            (&services.pause, "pause"),
            (&services.resume, "resume"),
            (&services.step, "step"),
            (&services.reset, "reset"),
        ] {
            while let Some(request) = taken(srv.receive_request()) {
                let id = match request {
                    Ok((id, _)) => id,
                    Err(why) => {
                        reject(
                            &logger,
                            &counters,
                            &mut last_warn,
                            &mut suppressed_warnings,
                            &format!("{what} request rejected: {why}"),
                        );
                        continue;
                    }
                };
                let (control, ok, message) = match what {
                    "pause" => {
                        paused = true;
                        (Some(Control::Pause), true, "paused".to_string())
                    }
                    "resume" => {
                        paused = false;
                        (Some(Control::Resume), true, "running".to_string())
                    }
                    "step" if paused => (Some(Control::Step), true, "stepped one tick".to_string()),
                    "step" => (
                        None,
                        false,
                        "step needs a paused simulation (call pause first)".to_string(),
                    ),
                    _ => (
                        Some(Control::Reset),
                        true,
                        "reset to the initial static state at t = 0".to_string(),
                    ),
                };
                let ok = match control {
                    Some(c) => ok && controls.try_send(c).is_ok(),
                    None => ok,
                };
                let _ = srv.send_response(id, TriggerResponse { success: ok, message });
            }
        }

        // The faults topic: on start and on every change of the model's faults.
        let v = counters.faults_version.load(Ordering::Acquire);
        if v != faults_version {
            faults_version = v;
            let msg = counters
                .faults
                .lock()
                .map(|f| FaultState::of(f.t_secs, &f.faults))
                .unwrap_or_default();
            let _ = rec.offer(RecordItem::Faults(
                msg.header.stamp.as_nanos().max(0) as u64,
                msg.clone(),
            ));
            offer(
                viz.as_ref(),
                LiveItem::Faults(Box::new(msg.clone())),
                &counters.viz_dropped,
            );
            let _ = topics.faults.publish(msg);
        }
        fault_requests.serve(
            &inject_server,
            &clear_server,
            &config.model,
            &controls,
            &counters,
            &logger,
        );

        while let Ok(Some((id, req))) = type_server.receive_request() {
            let _ = type_server.send_response(id, type_description_response(&types, &req));
        }

        let fault = disconnected && counters.fault.lock().map(|f| f.is_some()).unwrap_or(false);
        if fault && !fault_sent {
            let why = counters.fault.lock().ok().and_then(|f| f.clone()).unwrap_or_default();
            log!(logger, LogLevel::Error, "{why}");
        }
        if last_diag.elapsed() >= Duration::from_secs(1) || (disconnected && !fault_sent) {
            last_diag = Instant::now();
            let window = recent.update(last_diag, totals(&counters, &rec_counters));
            let d = diagnostics(
                &counters,
                &last_integrator,
                &rec_counters,
                recorder.is_some(),
                &lateness,
                &window,
                paused,
                disconnected,
                fault,
                &settings.node_name,
            );
            if rec.is_some() {
                let _ = rec.offer(RecordItem::Diagnostics(
                    counters.sim_time_ns.load(Ordering::Relaxed),
                    d.clone(),
                ));
            }
            let _ = topics.diagnostics.publish(d);
            if disconnected {
                fault_sent = true;
            }
        }
        if status_line && last_status.elapsed() >= Duration::from_millis(500) {
            let t = counters.sim_time_ns.load(Ordering::Relaxed) as f64 * 1e-9;
            // Real-time factor achieved over the last status interval.
            let rtf = (t - last_status_sim) / last_status.elapsed().as_secs_f64();
            last_status = Instant::now();
            last_status_sim = t;
            eprint!(
                "\r t = {t:10.3} s  x{rtf:5.2} real time  overruns {}  dropped {}  rejected {}  wedging events {}{}   ",
                counters.overruns.load(Ordering::Relaxed),
                counters.dropped_samples.load(Ordering::Relaxed),
                counters.rejected_commands.load(Ordering::Relaxed),
                counters.wedging_events.load(Ordering::Relaxed),
                if paused { "  [paused]" } else { "" }
            );
            let _ = std::io::stderr().flush();
        }
        if disconnected || shutdown.load(Ordering::Relaxed) && samples.is_empty() {
            if status_line {
                eprintln!();
            }
            log!(logger, LogLevel::Info, "gearbox_sim stopping");
            // Let reliable delivery of the last samples, the final
            // diagnostics and the log lines finish before the participant goes.
            std::thread::sleep(Duration::from_millis(300));
            return Ok(lateness);
        }
    }
}

/// Publishes a tick's messages; says which sensor messages it filled.
fn publish_tick(
    topics: &Topics,
    msgs: &mut TickMessages,
    sensors: &mut SensorMessages,
    out: &TickOut,
    frame_id: &str,
    last_states: &mut Vec<ContactState>,
    counters: &Counters,
) -> SensorsDue {
    let s = &out.sample;
    msgs.fill(s, frame_id);
    // Wedging onsets (for diagnostics and the status line).
    if last_states.len() != s.meshes.len() {
        *last_states = s.meshes.iter().map(|m| m.state).collect();
    }
    for (last, m) in last_states.iter_mut().zip(&s.meshes) {
        if m.state == ContactState::Wedged && *last != ContactState::Wedged {
            counters.wedging_events.fetch_add(1, Ordering::Relaxed);
        }
        *last = m.state;
    }
    let _ = topics.clock.publish(Clock {
        clock: Time::from_secs(s.t_secs),
    });
    let _ = topics.tooth_forces.publish(msgs.tooth_forces.clone());
    let _ = topics.bearing_loads.publish(msgs.bearing_loads.clone());
    let _ = topics.mesh_states.publish(msgs.mesh_states.clone());
    let _ = topics.state.publish(msgs.state.clone());
    let _ = topics.tooth_contacts.publish(msgs.tooth_contacts.clone());
    let due = sensors.fill(s.t_secs, s.carrier_angle_rad, &out.sensors);
    if due.vibration {
        let _ = topics.vibration.publish(sensors.vibration.clone());
    }
    if let (true, Some(p), Some(m)) = (due.accelerometers, &topics.accelerometers, &sensors.accelerometers) {
        let _ = p.publish(m.clone());
    }
    if let (true, Some(p), Some(m)) = (due.tacho, &topics.tacho, &sensors.tacho) {
        let _ = p.publish(m.clone());
    }
    due
}

type Reply<T> = crossbeam_channel::Receiver<Result<T, String>>;

/// `inject_fault` and `clear_faults` requests: checked here against the
/// model's parameters, then handed to the physics thread, which applies them
/// at its next tick boundary and answers on a one-slot channel; the response
/// goes out when that answer is in (this thread never waits for it).
#[derive(Default)]
struct FaultRequests {
    injects: Vec<(ros2_client::RmwRequestId, FaultMsg, Reply<crate::model::Fault>)>,
    clears: Vec<(ros2_client::RmwRequestId, Reply<Vec<String>>)>,
}

impl FaultRequests {
    fn serve(
        &mut self,
        inject: &Server<InjectFaultRequest, InjectFaultResponse>,
        clear: &Server<ClearFaultsRequest, ClearFaultsResponse>,
        params: &crate::model::GearboxParams,
        controls: &Sender<Control>,
        counters: &Counters,
        logger: &Logger,
    ) {
        let refused = |what: &str, why: &str| {
            counters.fault_requests_refused.fetch_add(1, Ordering::Relaxed);
            log!(logger, LogLevel::Warn, "{what} refused: {why}; the model is unchanged");
        };
        let queue_full = "the simulation is not accepting changes (its command queue is full)";
        while let Some(request) = taken(inject.receive_request()) {
            let (id, req) = match request {
                Ok(r) => r,
                Err(why) => {
                    refused("inject_fault", &why);
                    continue;
                }
            };
            // "Now" is the physics thread's to say (this thread's view of the
            // time lags, and a reset takes it back to 0): it lifts an onset
            // in the past to its current time.
            let checked = req.fault.to_model(params, 0.0).map_err(|e| e.to_string());
            let sent = checked.and_then(|fault| {
                let (tx, rx) = crossbeam_channel::bounded(1);
                controls
                    .try_send(Control::InjectFault { fault, reply: tx })
                    .map(|_| rx)
                    .map_err(|_| queue_full.to_string())
            });
            match sent {
                Ok(rx) => self.injects.push((id, req.fault, rx)),
                Err(reason) => {
                    refused("inject_fault", &reason);
                    let _ = inject.send_response(id, inject_response(Err(reason), req.fault));
                }
            }
        }
        while let Some(request) = taken(clear.receive_request()) {
            let (id, req) = match request {
                Ok(r) => r,
                Err(why) => {
                    refused("clear_faults", &why);
                    continue;
                }
            };
            let (tx, rx) = crossbeam_channel::bounded(1);
            match controls.try_send(Control::ClearFaults {
                names: req.names,
                reply: tx,
            }) {
                Ok(()) => self.clears.push((id, rx)),
                Err(_) => {
                    refused("clear_faults", queue_full);
                    let _ = clear.send_response(id, clear_response(Err(queue_full.to_string())));
                }
            }
        }
        fn stopped<T>() -> Result<T, String> {
            Err("the simulation has stopped".to_string())
        }
        self.injects.retain(|(id, requested, rx)| {
            let r = match rx.try_recv() {
                Ok(r) => r,
                Err(crossbeam_channel::TryRecvError::Empty) => return true,
                Err(crossbeam_channel::TryRecvError::Disconnected) => stopped(),
            };
            match &r {
                Ok(f) => {
                    counters.fault_requests_accepted.fetch_add(1, Ordering::Relaxed);
                    log!(
                        logger,
                        LogLevel::Info,
                        "inject_fault: `{}` ({}) from t = {} s",
                        f.name,
                        f.kind.name(),
                        f.onset_secs
                    );
                }
                Err(why) => refused("inject_fault", why),
            }
            let _ = inject.send_response(*id, inject_response(r, requested.clone()));
            false
        });
        self.clears.retain(|(id, rx)| {
            let r = match rx.try_recv() {
                Ok(r) => r,
                Err(crossbeam_channel::TryRecvError::Empty) => return true,
                Err(crossbeam_channel::TryRecvError::Disconnected) => stopped(),
            };
            match &r {
                Ok(gone) => {
                    counters.fault_requests_accepted.fetch_add(1, Ordering::Relaxed);
                    log!(logger, LogLevel::Info, "clear_faults: removed [{}]", gone.join(", "));
                }
                Err(why) => refused("clear_faults", why),
            }
            let _ = clear.send_response(*id, clear_response(r));
            false
        });
    }
}

/// The response: the fault as the model took it, or the request as it came with the reason.
fn inject_response(r: Result<crate::model::Fault, String>, requested: FaultMsg) -> InjectFaultResponse {
    match r {
        Ok(f) => InjectFaultResponse {
            accepted: true,
            reason: String::new(),
            fault: FaultMsg::from_model(&f),
        },
        Err(reason) => InjectFaultResponse {
            accepted: false,
            reason,
            fault: requested,
        },
    }
}

fn clear_response(r: Result<Vec<String>, String>) -> ClearFaultsResponse {
    match r {
        Ok(cleared) => ClearFaultsResponse {
            accepted: true,
            reason: String::new(),
            cleared,
        },
        Err(reason) => ClearFaultsResponse {
            accepted: false,
            reason,
            cleared: Vec::new(),
        },
    }
}

fn type_description_response(types: &TypeRegistry, req: &GetTypeDescriptionRequest) -> GetTypeDescriptionResponse {
    match types.lookup(&req.type_name, &req.type_hash, req.include_type_sources) {
        Ok((type_description, sources)) => GetTypeDescriptionResponse {
            successful: true,
            failure_reason: String::new(),
            type_description,
            type_sources: sources
                .into_iter()
                .map(|(type_name, encoding, raw_file_contents)| TypeSource {
                    type_name,
                    encoding: encoding.to_string(),
                    raw_file_contents,
                })
                .collect(),
            extra_information: Vec::new(),
        },
        Err(failure_reason) => GetTypeDescriptionResponse {
            successful: false,
            failure_reason,
            type_description: Default::default(),
            type_sources: Vec::new(),
            extra_information: Vec::new(),
        },
    }
}

fn validate_torque(t: f64, max: f64) -> Result<f64, String> {
    if !t.is_finite() {
        return Err(format!("{t} is not a finite number"));
    }
    if t.abs() > max {
        return Err(format!("|{t}| N m exceeds the limit {max} N m"));
    }
    Ok(t)
}

fn validate_wrench(w: &Wrench, max_force: f64, max_torque: f64) -> Result<Control, String> {
    let all = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z];
    if let Some(v) = all.iter().find(|v| !v.is_finite()) {
        return Err(format!("{v} is not a finite number"));
    }
    if w.force.x.hypot(w.force.y) > max_force {
        return Err(format!(
            "|force| {} N exceeds the limit {max_force} N",
            w.force.x.hypot(w.force.y)
        ));
    }
    if w.torque.z.abs() > max_torque {
        return Err(format!(
            "|torque.z| {} N m exceeds the limit {max_torque} N m",
            w.torque.z.abs()
        ));
    }
    if w.force.z != 0.0 || w.torque.x != 0.0 || w.torque.y != 0.0 {
        return Err("force.z, torque.x and torque.y must be 0 (the model is planar)".into());
    }
    Ok(Control::AeroWrench {
        force_x_n: w.force.x,
        force_y_n: w.force.y,
        torque_n_m: w.torque.z,
    })
}

fn send_command(controls: &Sender<Control>, counters: &Counters, c: Control) {
    if controls.try_send(c).is_ok() {
        counters.accepted_commands.fetch_add(1, Ordering::Relaxed);
    } else {
        counters.rejected_commands.fetch_add(1, Ordering::Relaxed);
    }
}

/// One sample from a reader's `take`: `None` when there is none, `Err` (the
/// reason) when its payload did not decode. The reader has consumed such a
/// sample, so the caller counts it and goes on.
fn taken<T, E: std::fmt::Display>(r: Result<Option<T>, E>) -> Option<Result<T, String>> {
    match r {
        Ok(None) => None,
        Ok(Some(v)) => Some(Ok(v)),
        Err(e) => Some(Err(format!("malformed payload ({e})"))),
    }
}

/// Counts a rejected command and logs it to rosout, at most one line a
/// second (a flood of bad commands must not flood the log).
fn reject(logger: &Logger, counters: &Counters, last: &mut Option<Instant>, suppressed: &mut u64, why: &str) {
    counters.rejected_commands.fetch_add(1, Ordering::Relaxed);
    if last.is_none_or(|l| l.elapsed() >= Duration::from_secs(1)) {
        let extra = if *suppressed > 0 {
            format!(" ({} more since the last warning)", suppressed)
        } else {
            String::new()
        };
        log!(logger, LogLevel::Warn, "{why}; keeping the last good command{extra}");
        *last = Some(Instant::now());
        *suppressed = 0;
    } else {
        *suppressed += 1;
    }
}

/// Offers `item` to an optional bounded queue; a full one drops it, counted.
fn offer<T>(queue: Option<&Sender<T>>, item: T, dropped: &std::sync::atomic::AtomicU64) {
    if let Some(q) = queue {
        if q.try_send(item).is_err() {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The recorder's queue: a full one drops (counted), except while the
/// ticks are lossless (real-time factor 0 with a recorder, issue 32),
/// when this thread waits for room, as the physics thread waits for it.
struct RecorderQueue<'a> {
    tx: Option<&'a Sender<RecordItem>>,
    counters: &'a RecordCounters,
    shutdown: &'a AtomicBool,
    /// As the last tick received.
    lossless: bool,
}

impl RecorderQueue<'_> {
    fn is_some(&self) -> bool {
        self.tx.is_some()
    }

    /// Queues `item`; the item back if it was dropped (counted).
    #[allow(
        clippy::result_large_err,
        reason = "the tick's buffer goes back to the pool, not to the heap"
    )]
    fn offer(&self, item: RecordItem) -> Result<(), RecordItem> {
        let Some(tx) = self.tx else { return Ok(()) };
        super::send_or_drop(tx, item, self.lossless, self.shutdown).inspect_err(|_| {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        })
    }

    /// Hands a published tick to the recorder, or its buffer back to the pool.
    fn forward(&mut self, out: TickOut, pool: &Sender<TickOut>) {
        self.lossless = out.lossless;
        let out = match self.tx {
            None => out,
            Some(_) => match self.offer(RecordItem::Tick(out)) {
                Ok(()) => return,
                Err(RecordItem::Tick(o)) => o,
                Err(_) => unreachable!("sent a tick"),
            },
        };
        let _ = pool.try_send(out);
    }
}

/// The cumulative counts the diagnostics level looks at over its window.
fn totals(counters: &Counters, rec: &RecordCounters) -> health::Totals {
    let c = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    health::Totals {
        ticks: c(&counters.ticks),
        overruns: c(&counters.overruns),
        dropped: c(&counters.dropped_samples) + c(&counters.dropped_vibration_samples) + c(&rec.dropped),
    }
}

#[allow(clippy::too_many_arguments, reason = "one per part of the message")]
fn diagnostics(
    counters: &Counters,
    integrator: &crate::integrate::Statistics,
    rec: &RecordCounters,
    recording: bool,
    lateness: &Lateness,
    recent: &health::Recent,
    paused: bool,
    stopped: bool,
    fault: bool,
    node_name: &str,
) -> DiagnosticArray {
    let c = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed).to_string();
    let t = counters.sim_time_ns.load(Ordering::Relaxed) as f64 * 1e-9;
    let mut values = vec![
        KeyValue {
            key: "sim_time_s".into(),
            value: format!("{t:.6}"),
        },
        KeyValue {
            key: "ticks".into(),
            value: c(&counters.ticks),
        },
        KeyValue {
            key: "tick_overruns".into(),
            value: c(&counters.overruns),
        },
        KeyValue {
            key: "dropped_samples".into(),
            value: c(&counters.dropped_samples),
        },
        KeyValue {
            key: "dropped_vibration_samples".into(),
            value: c(&counters.dropped_vibration_samples),
        },
        KeyValue {
            key: "rejected_commands".into(),
            value: c(&counters.rejected_commands),
        },
        KeyValue {
            key: "accepted_commands".into(),
            value: c(&counters.accepted_commands),
        },
        KeyValue {
            key: "wedging_events".into(),
            value: c(&counters.wedging_events),
        },
        KeyValue {
            key: "fault_requests_accepted".into(),
            value: c(&counters.fault_requests_accepted),
        },
        KeyValue {
            key: "fault_requests_refused".into(),
            value: c(&counters.fault_requests_refused),
        },
        KeyValue {
            key: "tick_lateness_p99_us".into(),
            value: format!("{:.0}", lateness.percentile(0.99)),
        },
        KeyValue {
            key: "paused".into(),
            value: paused.to_string(),
        },
        KeyValue {
            key: "realtime_priority".into(),
            value: counters.realtime_priority.load(Ordering::Relaxed).to_string(),
        },
        KeyValue {
            key: "realtime_priority_yields".into(),
            value: c(&counters.realtime_priority_yields),
        },
    ];
    // What the level is judged on (see `health`): the last few seconds.
    let kv = |key: &str, value: String| KeyValue { key: key.into(), value };
    values.extend([
        kv("window_s", format!("{:.1}", recent.span_secs)),
        kv("window_ticks", recent.ticks.to_string()),
        kv("window_tick_overruns", recent.overruns.to_string()),
        kv("window_tick_overrun_limit", recent.overrun_limit().to_string()),
        kv("window_dropped", recent.dropped.to_string()),
        kv("window_dropped_limit", health::DROP_LIMIT.to_string()),
    ]);
    if let Ok(setup) = counters.realtime.lock() {
        values.extend([
            kv(
                "physics_cpu",
                setup.physics_cpu.map_or("not pinned".into(), |c| c.to_string()),
            ),
            kv("cpu_placement", setup.placement.clone()),
            kv("memory_locked", setup.memory_locked.to_string()),
            kv("memory_lock", setup.memory.clone()),
        ]);
    }
    let n = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed).to_string();
    values.extend([
        kv("physics_page_faults", n(&counters.physics_minor_faults)),
        kv("physics_major_page_faults", n(&counters.physics_major_faults)),
        kv("physics_preemptions", n(&counters.physics_preemptions)),
        kv("warmed_regimes", n(&counters.warmed_regimes)),
        kv("warm_requests_skipped", n(&counters.warm_requests_skipped)),
        kv("regimes_built", n(&counters.regimes_built)),
    ]);
    let ticks = counters.ticks.load(Ordering::Relaxed).max(1);
    values.push(KeyValue {
        key: "compute_per_tick_us".into(),
        value: format!(
            "{:.1}",
            counters.compute_ns.load(Ordering::Relaxed) as f64 / ticks as f64 / 1e3
        ),
    });
    let s = integrator;
    values.push(KeyValue {
        key: "integrator_steps".into(),
        value: s.accepted_steps.to_string(),
    });
    values.push(KeyValue {
        key: "integrator_rejected_steps".into(),
        value: s.rejected_steps.to_string(),
    });
    values.push(KeyValue {
        key: "integrator_rhs_evaluations".into(),
        value: s.rhs_evaluations.to_string(),
    });
    values.push(KeyValue {
        key: "recording".into(),
        value: recording.to_string(),
    });
    if recording {
        values.push(KeyValue {
            key: "recording_dropped".into(),
            value: rec.dropped.load(Ordering::Relaxed).to_string(),
        });
        values.push(KeyValue {
            key: "recording_lost_messages".into(),
            value: rec.lost.load(Ordering::Relaxed).to_string(),
        });
    }
    let rec_failure = rec.failure.lock().ok().and_then(|f| f.clone());
    let (level, message) = if fault {
        (
            DiagnosticStatus::ERROR,
            "the simulation stopped on a fault (numerical blow-up); see /rosout".to_string(),
        )
    } else if stopped {
        (DiagnosticStatus::OK, "finished".to_string())
    } else if let Some(f) = rec_failure {
        (DiagnosticStatus::WARN, format!("running; recording failed: {f}"))
    } else if let Some(why) = recent.degraded() {
        (DiagnosticStatus::WARN, format!("running; {why}"))
    } else {
        (DiagnosticStatus::OK, "running".to_string())
    };
    DiagnosticArray {
        header: Header::at(t, ""),
        status: vec![DiagnosticStatus {
            level,
            // diagnostic_updater's "node: task", so that the nodes of a
            // multi-turbine set-up stay apart in the aggregator.
            name: format!("{node_name}: simulation"),
            message,
            hardware_id: "gearbox_sim".into(),
            values,
        }],
    }
}
