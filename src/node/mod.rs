//! `gearbox-sim run`: the real-time ROS 2 node.
//!
//! Threads: `physics` (owns the model, paces ticks, never blocks on I/O),
//! `regime-warmer` (started by it: builds the regimes of coming faults on a
//! copy of the run, `warmer`), `dds-io` (publishers, subscriptions,
//! services, parameters, `/diagnostics`; it hands each tick on to the
//! recorder and the viewer), the ros2-client spinner `ros2-spinner`
//! (parameter services, graph), and, when asked for, `recorder` (the bag,
//! written through the `__bag-io` helper process) and `rerun` (the live
//! view). They talk through bounded crossbeam channels; sample buffers
//! circulate through a fixed pool, so the physics thread does not allocate,
//! and anything that cannot be delivered is dropped and counted, never
//! silently.

mod dds;
pub mod env;
mod health;
mod live_viz;
mod markers;
mod physics;
mod recorder;
pub mod rt;
mod warmer;

pub use dds::NodeSettings;
pub use physics::PhysicsOptions;
pub use recorder::RecordCounters;

use crate::config::Config;
use crate::integrate::Statistics;
use crate::model::AeroLoads;
use crate::telemetry::Sample;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// Errors of the node area.
#[derive(Debug, Error)]
pub enum NodeError {
    #[error("ROS 2 environment: {0}")]
    Environment(String),
    #[error("cannot start DDS: {0}")]
    Dds(String),
    #[error("simulation fault: {0}")]
    Fault(#[from] Fault),
    #[error("a node thread panicked")]
    Panicked,
    /// Issue 32: the node ends within this bound of SIGINT/SIGTERM or a
    /// stop on a recording failure; a thread still running then is left
    /// behind (the bag as a killed run leaves it: readable, `repair` ends it).
    #[error("the {thread} thread did not stop within {bound_secs} s of the shutdown request")]
    StopTimeout { thread: &'static str, bound_secs: f64 },
}

/// How long the node may take to stop once shutdown is requested.
pub const STOP_BOUND: std::time::Duration = std::time::Duration::from_secs(2);

/// Joins `h`; once shutdown is requested, only within [`STOP_BOUND`] of
/// the moment `stop_seen` first saw it.
fn join_within<T>(
    h: std::thread::JoinHandle<T>,
    thread: &'static str,
    shutdown: &AtomicBool,
    stop_seen: &mut Option<Instant>,
) -> Result<T, NodeError> {
    loop {
        if h.is_finished() {
            return h.join().map_err(|_| NodeError::Panicked);
        }
        if shutdown.load(Ordering::Relaxed) && stop_seen.get_or_insert_with(Instant::now).elapsed() > STOP_BOUND {
            return Err(NodeError::StopTimeout {
                thread,
                bound_secs: STOP_BOUND.as_secs_f64(),
            });
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Why the physics thread stopped early.
#[derive(Debug, Error, Clone)]
pub enum Fault {
    #[error("cannot start the simulation: {0}")]
    Start(String),
    #[error("numerical blow-up at t = {t_secs:.6} s: {detail}; the model was stopped")]
    BlowUp { t_secs: f64, detail: String },
    #[error("at t = {t_secs:.6} s the scenario's faults were refused: {detail}")]
    Scenario { t_secs: f64, detail: String },
}

/// What the I/O side asks of the physics thread; applied at the next tick.
#[derive(Debug, Clone)]
pub enum Control {
    CarrierTorque(f64),
    AeroWrench {
        force_x_n: f64,
        force_y_n: f64,
        torque_n_m: f64,
    },
    Gravity(bool),
    Aero(AeroLoads),
    RealTimeFactor(f64),
    PublishEveryTicks(u64),
    Pause,
    Resume,
    Step,
    Reset,
    /// Adds a checked fault (`inject_fault`); the outcome, the fault as
    /// the model took it or why not, goes back on `reply`.
    InjectFault {
        fault: crate::model::Fault,
        reply: crossbeam_channel::Sender<Result<crate::model::Fault, String>>,
    },
    /// Removes the named faults, all if none (`clear_faults`); the names removed or why not.
    ClearFaults {
        names: Vec<String>,
        reply: crossbeam_channel::Sender<Result<Vec<String>, String>>,
    },
}

/// The model's faults as of their last change (ground truth for the faults topic).
#[derive(Debug, Clone, Default)]
pub struct FaultsSnapshot {
    /// Simulation time of the change (s).
    pub t_secs: f64,
    pub faults: Vec<crate::model::Fault>,
}

/// One published tick: the sample, the sensor batch since the last one,
/// and timing. Buffers are reused through the pool.
#[derive(Debug, Clone)]
pub struct TickOut {
    pub sample: Sample,
    /// Accelerometers, the ring's acceleration (`vibration`) and tacho pulses.
    pub sensors: crate::sensors::SensorBatch,
    pub integrator: Statistics,
    /// Wall-clock lateness of this tick against its deadline (ns).
    pub lateness_ns: u64,
    /// Wall instant the sample was handed to the I/O thread.
    pub due_wall: Instant,
    /// Recorded without loss (real-time factor 0 with a recorder): the
    /// I/O thread waits for room in the recorder's queue instead of dropping.
    pub lossless: bool,
}

/// Counters shared by the threads (lock-free).
#[derive(Debug, Default)]
pub struct Counters {
    pub ticks: AtomicU64,
    pub sim_time_ns: AtomicU64,
    pub overruns: AtomicU64,
    pub dropped_samples: AtomicU64,
    /// Sensor samples (and tacho pulses) beyond the preallocated batch
    /// (publish rate lowered at run time).
    pub dropped_vibration_samples: AtomicU64,
    pub rejected_commands: AtomicU64,
    pub accepted_commands: AtomicU64,
    pub wedging_events: AtomicU64,
    pub compute_ns: AtomicU64,
    pub resets: AtomicU64,
    /// Simulated minus paced wall time at the last tick (ns).
    pub drift_ns: std::sync::atomic::AtomicI64,
    /// Items the live Rerun stream could not keep up with: ticks (each with
    /// its vibration batch) and commands.
    pub viz_dropped: AtomicU64,
    /// The physics thread runs with SCHED_FIFO priority now.
    pub realtime_priority: AtomicBool,
    /// How often the physics thread gave SCHED_FIFO up, running behind
    /// with too little idle time (`rt::FifoWhileIdle`).
    pub realtime_priority_yields: AtomicU64,
    /// Memory lock and CPU placement applied.
    pub realtime: std::sync::Mutex<rt::RealtimeSetup>,
    /// Page faults and preemptions of the physics thread since its first
    /// tick (sampled about once a second).
    pub physics_minor_faults: AtomicU64,
    pub physics_major_faults: AtomicU64,
    pub physics_preemptions: AtomicU64,
    /// Regime propagators built ahead on the warmer's thread (for faults
    /// to come, a change of the fault list or a distributed fault's onset)
    /// and taken over by the physics thread, and warm-up requests it could
    /// not queue (`node::warmer`).
    pub warmed_regimes: AtomicU64,
    pub warm_requests_skipped: AtomicU64,
    /// Regime propagators the physics thread built itself, between ticks,
    /// since the start (or the last reset), prewarm excluded.
    pub regimes_built: AtomicU64,
    /// Set by the physics thread before it hangs up on a fault.
    pub fault: std::sync::Mutex<Option<String>>,
    /// The model's faults, set by the physics thread at start and on every
    /// change (a rare event: the lock is never held long), and how many
    /// changes there were, so the I/O thread republishes on a new one.
    pub faults: std::sync::Mutex<FaultsSnapshot>,
    pub faults_version: AtomicU64,
    /// `inject_fault` and `clear_faults` requests taken and refused.
    pub fault_requests_accepted: AtomicU64,
    pub fault_requests_refused: AtomicU64,
}

/// What a run reports at the end.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunReport {
    pub ticks: u64,
    pub sim_secs: f64,
    pub wall_secs: f64,
    pub overruns: u64,
    pub dropped_samples: u64,
    pub rejected_commands: u64,
    pub accepted_commands: u64,
    pub wedging_events: u64,
    /// Tick lateness percentiles (us): p50, p99, max.
    pub lateness_p50_us: f64,
    pub lateness_p99_us: f64,
    pub lateness_max_us: f64,
    /// Simulated time minus paced wall time (since the pacing origin, times
    /// the real-time factor) at the last tick (ms).
    pub final_drift_ms: f64,
    /// Memory lock and CPU placement applied.
    pub realtime: rt::RealtimeSetup,
    /// Of the physics thread since its first tick: page faults (minor,
    /// major) and involuntary context switches (another thread took its CPU).
    pub physics_minor_faults: u64,
    pub physics_major_faults: u64,
    pub physics_preemptions: u64,
    /// See `Counters::realtime_priority_yields`.
    pub realtime_priority_yields: u64,
    /// See `Counters::warmed_regimes`.
    pub warmed_regimes: u64,
    pub warm_requests_skipped: u64,
    /// See `Counters::regimes_built`.
    pub regimes_built: u64,
    pub fault: Option<String>,
    /// Ended by SIGINT or SIGTERM (else by `--duration`, or a fault).
    pub stopped_by_signal: bool,
    /// The bag, when recording.
    pub bag_dir: Option<std::path::PathBuf>,
    pub bag_messages: u64,
    pub bag_lost_messages: u64,
    /// Items the recorder could not keep up with.
    pub bag_dropped: u64,
    pub bag_failure: Option<String>,
    /// Items the live Rerun stream dropped, and why it failed, if it did.
    pub rerun_dropped: u64,
    pub rerun_failure: Option<String>,
}

/// Recording for a run: the opened bag and the write-failure policy.
pub struct Recording {
    pub recorder: crate::record::TelemetryRecorder,
    /// Stop the run on a write failure (else go on without recording).
    pub stop_on_error: bool,
}

/// Runs the node until the duration is reached or SIGINT/SIGTERM.
pub fn run(
    config: Config,
    parameters: Vec<(String, serde_yaml_ng::Value)>,
    settings: NodeSettings,
    opts: PhysicsOptions,
    recording: Option<Recording>,
    live: Option<crate::viz::Sink>,
) -> Result<RunReport, NodeError> {
    let shutdown = Arc::new(AtomicBool::new(false));
    let signalled = Arc::new(AtomicBool::new(false));
    {
        let (s, g) = (shutdown.clone(), signalled.clone());
        // SIGINT and SIGTERM (ctrlc's `termination` feature).
        ctrlc::set_handler(move || {
            g.store(true, Ordering::Relaxed);
            s.store(true, Ordering::Relaxed)
        })
        .map_err(|e| NodeError::Environment(format!("signal handler: {e}")))?;
    }
    // Before any thread starts: they inherit the CPU mask and locked memory.
    // The CPU claim is held until the run ends.
    let (setup, _cpu_claim) = rt::prepare(opts.realtime).map_err(NodeError::Environment)?;
    let counters = Arc::new(Counters {
        realtime: std::sync::Mutex::new(setup),
        ..Default::default()
    });
    let (control_tx, control_rx) = crossbeam_channel::bounded::<Control>(256);
    let (out_tx, out_rx) = crossbeam_channel::bounded::<TickOut>(64);
    let (pool_tx, pool_rx) = crossbeam_channel::bounded::<TickOut>(128);
    {
        let model = crate::model::GearboxModel::new(config.model.clone());
        let per_batch = ((opts.vibration_rate_hz / config.simulation.tick_rate_hz).ceil() as usize + 2)
            * opts.publish_every_ticks as usize
            * 4;
        let channels = config.sensors.accelerometers.len();
        let batch_secs = opts.publish_every_ticks as f64 / config.simulation.tick_rate_hz;
        let pulses = 4 * crate::sensors::Sensors::pulse_capacity_for(&config.model, batch_secs);
        for _ in 0..96 {
            let _ = pool_tx.try_send(TickOut {
                sample: Sample::for_model(&model),
                sensors: crate::sensors::SensorBatch::with_capacity(
                    opts.vibration_rate_hz,
                    channels,
                    per_batch,
                    pulses,
                ),
                integrator: Statistics::default(),
                lateness_ns: 0,
                due_wall: Instant::now(),
                lossless: false,
            });
        }
    }
    let start = Instant::now();
    let rec_counters = Arc::new(RecordCounters::default());
    let (rec_tx, rec_thread) = match recording {
        None => (None, None),
        Some(r) => {
            let (tx, rx) = crossbeam_channel::bounded::<recorder::RecordItem>(256);
            let (pool_tx, counters, shutdown) = (pool_tx.clone(), rec_counters.clone(), shutdown.clone());
            let sensors =
                crate::ros::wire::SensorMessages::new(&config.sensors, config.model.carrier_speed_rad_per_s());
            let handle = std::thread::Builder::new()
                .name("recorder".into())
                .spawn(move || recorder::run(r.recorder, rx, pool_tx, counters, shutdown, r.stop_on_error, sensors))
                .expect("spawn recorder thread");
            (Some(tx), Some(handle))
        }
    };
    let (viz_tx, viz_thread) = match live {
        None => (None, None),
        Some(sink) => {
            let (tx, rx) = crossbeam_channel::bounded::<live_viz::LiveItem>(1024);
            let json = serde_json::to_vec(&config).unwrap_or_default();
            let planets = config.model.planet_count();
            let sensors = !config.sensors.accelerometers.is_empty() || config.sensors.tacho.is_some();
            // Drops are counted by the sender (`offer`), in `counters.viz_dropped`.
            let handle = std::thread::Builder::new()
                .name("rerun".into())
                .spawn(move || live_viz::run(json, planets, sensors, sink, rx))
                .expect("spawn rerun thread");
            (Some(tx), Some(handle))
        }
    };
    let io = {
        let (config, counters, shutdown, pool_tx, rec_counters) = (
            config.clone(),
            counters.clone(),
            shutdown.clone(),
            pool_tx.clone(),
            rec_counters.clone(),
        );
        std::thread::Builder::new()
            .name("dds-io".into())
            .spawn(move || {
                dds::run(
                    &config,
                    parameters,
                    settings,
                    out_rx,
                    pool_tx,
                    control_tx,
                    counters,
                    shutdown,
                    rec_tx,
                    rec_counters,
                    viz_tx,
                )
            })
            .expect("spawn dds thread")
    };
    let physics = {
        let (config, counters, shutdown) = (config.clone(), counters.clone(), shutdown.clone());
        std::thread::Builder::new()
            .name("physics".into())
            .spawn(move || {
                physics::run(
                    &config,
                    opts,
                    control_rx,
                    out_tx,
                    pool_rx,
                    pool_tx,
                    counters,
                    shutdown.clone(),
                )
            })
            .expect("spawn physics thread")
    };
    // Once shutdown is requested every join below shares one bound.
    let mut stop_seen = None;
    let physics_result = join_within(physics, "physics", &shutdown, &mut stop_seen)?;
    let fault = physics_result.as_ref().err().map(|f| f.to_string());
    // The I/O thread publishes what is queued, an ERROR diagnostic on a
    // fault, then stops once the physics side has hung up.
    let io_result = join_within(io, "dds-io", &shutdown, &mut stop_seen)?;
    let viz_result = match viz_thread {
        Some(h) => Some(join_within(h, "rerun", &shutdown, &mut stop_seen)?),
        None => None,
    };
    // The I/O thread has hung up on the recorder: it finishes the bag.
    let bag = match rec_thread {
        Some(h) => Some(join_within(h, "recorder", &shutdown, &mut stop_seen)?),
        None => None,
    };
    let lateness = io_result?;
    let wall = start.elapsed().as_secs_f64();
    let sim = counters.sim_time_ns.load(Ordering::Relaxed) as f64 * 1e-9;
    let report = RunReport {
        ticks: counters.ticks.load(Ordering::Relaxed),
        sim_secs: sim,
        wall_secs: wall,
        overruns: counters.overruns.load(Ordering::Relaxed),
        dropped_samples: counters.dropped_samples.load(Ordering::Relaxed),
        rejected_commands: counters.rejected_commands.load(Ordering::Relaxed),
        accepted_commands: counters.accepted_commands.load(Ordering::Relaxed),
        wedging_events: counters.wedging_events.load(Ordering::Relaxed),
        lateness_p50_us: lateness.percentile(0.50),
        lateness_p99_us: lateness.percentile(0.99),
        lateness_max_us: lateness.max_us(),
        final_drift_ms: counters.drift_ns.load(Ordering::Relaxed) as f64 * 1e-6,
        realtime: counters.realtime.lock().map(|s| s.clone()).unwrap_or_default(),
        physics_minor_faults: counters.physics_minor_faults.load(Ordering::Relaxed),
        physics_major_faults: counters.physics_major_faults.load(Ordering::Relaxed),
        physics_preemptions: counters.physics_preemptions.load(Ordering::Relaxed),
        realtime_priority_yields: counters.realtime_priority_yields.load(Ordering::Relaxed),
        warmed_regimes: counters.warmed_regimes.load(Ordering::Relaxed),
        warm_requests_skipped: counters.warm_requests_skipped.load(Ordering::Relaxed),
        regimes_built: counters.regimes_built.load(Ordering::Relaxed),
        fault,
        stopped_by_signal: signalled.load(Ordering::Relaxed),
        bag_dir: None,
        bag_messages: 0,
        bag_lost_messages: rec_counters.lost.load(Ordering::Relaxed),
        bag_dropped: rec_counters.dropped.load(Ordering::Relaxed),
        bag_failure: rec_counters.failure.lock().ok().and_then(|f| f.clone()),
        rerun_dropped: counters.viz_dropped.load(Ordering::Relaxed),
        rerun_failure: viz_result.and_then(|r| r.err()).map(|e| format!("{e:#}")),
    };
    let mut report = report;
    match bag {
        Some(Ok(b)) => {
            report.bag_dir = Some(b.dir);
            report.bag_messages = b.message_count;
            report.bag_lost_messages = b.lost_messages;
            if report.bag_failure.is_none() {
                report.bag_failure = b.failure;
            }
        }
        Some(Err(e)) => {
            // Finishing failed too (metadata.yaml on a full disk): added to the first failure, never in its place.
            let later = crate::record::error_chain(&e);
            report.bag_failure = Some(match (report.bag_failure.take(), &e) {
                (Some(first), e) if !matches!(e, crate::record::RecordError::AfterFailure { .. }) => {
                    format!("{first}; then: {later}")
                }
                _ => later,
            });
        }
        None => {}
    }
    if let Err(f) = physics_result {
        if !matches!(f, Fault::BlowUp { .. }) {
            return Err(NodeError::Fault(f));
        }
    }
    Ok(report)
}

/// How long a lossless wait sleeps between looks at the shutdown flag.
const SHUTDOWN_POLL: std::time::Duration = std::time::Duration::from_millis(10);

/// Sends `item`: at once, or (`lossless`) as soon as there is room,
/// unless shutdown is requested meanwhile; the item back if not sent.
fn send_or_drop<T>(tx: &crossbeam_channel::Sender<T>, item: T, lossless: bool, shutdown: &AtomicBool) -> Result<(), T> {
    use crossbeam_channel::SendTimeoutError;
    if !lossless {
        return tx.try_send(item).map_err(crossbeam_channel::TrySendError::into_inner);
    }
    let mut item = item;
    loop {
        match tx.send_timeout(item, SHUTDOWN_POLL) {
            Ok(()) => return Ok(()),
            Err(SendTimeoutError::Timeout(i)) if !shutdown.load(Ordering::Relaxed) => item = i,
            Err(e) => return Err(e.into_inner()),
        }
    }
}

/// Histogram of tick lateness in 1 us bins (up to 100 ms).
#[derive(Debug, Clone)]
pub struct Lateness {
    bins: Vec<u64>,
    count: u64,
    max_ns: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Lateness {
            bins: vec![0; 100_001],
            count: 0,
            max_ns: 0,
        }
    }
}

impl Lateness {
    pub fn record(&mut self, ns: u64) {
        let b = ((ns / 1000) as usize).min(self.bins.len() - 1);
        self.bins[b] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }
    pub fn percentile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = (q * self.count as f64).ceil() as u64;
        let mut acc = 0;
        for (i, b) in self.bins.iter().enumerate() {
            acc += b;
            if acc >= target {
                return i as f64 + 1.0;
            }
        }
        self.bins.len() as f64
    }
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1e3
    }
}
