//! The recording thread of `run`: everything the node publishes and every
//! command it receives goes into a rosbag2 MCAP bag (`crate::record`). It is
//! fed by the I/O thread through a bounded channel; what does not fit is
//! dropped and counted, so a slow disk never stalls the node.

use super::TickOut;
use crate::record::{error_chain, ChannelId, Qos, RecordError, SensorTopics, TelemetryRecorder};
use crate::ros::faults::FaultState;
use crate::ros::wire::{DiagnosticArray, Float64, MarkerArray, SensorMessages, TFMessage, Wrench};
use crossbeam_channel::{Receiver, Sender};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// What the recording thread is given.
#[allow(clippy::large_enum_variant, reason = "boxing would allocate per tick")]
pub enum RecordItem {
    /// A published tick (its buffer goes back to the pool afterwards).
    Tick(TickOut),
    /// A received `carrier_torque` command, at simulation time (ns).
    Torque(u64, Float64),
    /// A received `aero_load` command.
    Aero(u64, Wrench),
    /// A published `/diagnostics` message.
    Diagnostics(u64, DiagnosticArray),
    /// A published `/tf` message, at its stamp (ns).
    Tf(u64, TFMessage),
    /// A published gear-set marker array, at its stamp (ns).
    Markers(u64, MarkerArray),
    /// A published faults message (on start and every change), at its stamp (ns).
    Faults(u64, FaultState),
}

/// Shared with the I/O thread (for /diagnostics).
#[derive(Debug, Default)]
pub struct RecordCounters {
    /// Items the channel could not take.
    pub dropped: AtomicU64,
    /// Messages the writer could not write (disk full and the like).
    pub lost: AtomicU64,
    pub failure: Mutex<Option<String>>,
}

struct Channels {
    sensors: SensorTopics,
    torque: Option<ChannelId>,
    aero: Option<ChannelId>,
    diagnostics: Option<ChannelId>,
    tf: Option<ChannelId>,
    markers: Option<ChannelId>,
    faults: Option<ChannelId>,
}

/// Runs until the channel closes, then finishes the bag. A write failure
/// under the `stop` policy raises `shutdown` (the run ends cleanly, with
/// what was written kept readable); under `continue` recording stops and
/// the run goes on.
#[allow(clippy::too_many_arguments)]
pub fn run(
    mut rec: TelemetryRecorder,
    items: Receiver<RecordItem>,
    pool: Sender<TickOut>,
    counters: Arc<RecordCounters>,
    shutdown: Arc<AtomicBool>,
    stop_on_error: bool,
    mut sensors: SensorMessages,
) -> Result<crate::record::BagSummary, RecordError> {
    let ch = Channels {
        sensors: SensorTopics::add(&mut rec, &sensors)?,
        torque: rec.add_topic::<Float64>("carrier_torque", Qos::DEFAULT)?,
        aero: rec.add_topic::<Wrench>("aero_load", Qos::DEFAULT)?,
        diagnostics: rec.add_topic::<DiagnosticArray>("/diagnostics", Qos::DEFAULT)?,
        tf: rec.add_topic::<TFMessage>("/tf", Qos::TF)?,
        markers: rec.add_topic::<MarkerArray>("gear_markers", Qos::DEFAULT)?,
        // Transient local in metadata.yaml too, so `ros2 bag play` latches it again.
        faults: rec.add_topic::<FaultState>("faults", Qos::LATCHED)?,
    };
    let loss = rec.loss_counter();
    let mut failed = false;
    for item in items.iter() {
        if failed {
            if let RecordItem::Tick(out) = item {
                let _ = pool.try_send(out);
            }
            continue;
        }
        let r = match item {
            RecordItem::Tick(out) => {
                let r = rec.record(&out.sample).and_then(|_| {
                    let s = &out.sample;
                    ch.sensors
                        .write(&mut rec, &mut sensors, s.t_secs, s.carrier_angle_rad, &out.sensors)
                });
                let _ = pool.try_send(out);
                r
            }
            RecordItem::Torque(t, m) => rec.write_message(ch.torque, t, &m),
            RecordItem::Aero(t, m) => rec.write_message(ch.aero, t, &m),
            RecordItem::Diagnostics(t, m) => rec.write_message(ch.diagnostics, t, &m),
            RecordItem::Tf(t, m) => rec.write_message(ch.tf, t, &m),
            RecordItem::Markers(t, m) => rec.write_message(ch.markers, t, &m),
            RecordItem::Faults(t, m) => rec.write_message(ch.faults, t, &m),
        };
        counters.lost.store(loss.get(), Ordering::Relaxed);
        // The first failure is what the user sees: the writer's own text
        // names the file and the OS cause (under `continue` it is the only trace).
        let first = match &r {
            Err(e) => Some(rec.writer().failure().map_or_else(|| error_chain(e), str::to_string)),
            Ok(()) => rec.writer().failure().map(str::to_string),
        };
        if let Some(first) = first {
            if let Ok(mut f) = counters.failure.lock() {
                f.get_or_insert(first);
            }
        }
        if r.is_err() {
            failed = true;
            if stop_on_error {
                shutdown.store(true, Ordering::Relaxed);
            }
        }
    }
    let summary = rec.finish();
    counters.lost.store(loss.get(), Ordering::Relaxed);
    summary
}
