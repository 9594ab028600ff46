//! `run --rerun`: a thread that streams what the node publishes to Rerun
//! (a viewer it spawns, a running viewer, or an .rrd file), through the same
//! logger as `replay`. Fed by the I/O thread over a bounded channel; what
//! does not fit is dropped and counted.

use crate::ros::faults::FaultState;
use crate::ros::wire::{Accelerometers, Tacho, Vibration, Wrench};
use crate::telemetry::Sample;
use crate::viz::{open_stream, Geometry, LayoutHints, LoggerOptions, Sink, TelemetryLogger, VizError};
use crossbeam_channel::Receiver;

/// What the live logger is given.
pub enum LiveItem {
    /// A published tick with the sensor batches since the previous one.
    Tick(Box<LiveTick>),
    /// The faults topic, as published (at start and on every change).
    Faults(Box<FaultState>),
    Torque(i64, f64),
    Aero(i64, Wrench),
}

/// One published tick and what was published with it.
pub struct LiveTick {
    pub sample: Sample,
    pub vibration: Option<Vibration>,
    pub accelerometers: Option<Accelerometers>,
    pub tacho: Option<Tacho>,
}

/// Runs until the channel closes, then flushes the stream; `sensors`:
/// accelerometers or a tacho are configured (the layout puts them first).
pub fn run(
    config_json: Vec<u8>,
    planets: usize,
    sensors: bool,
    sink: Sink,
    items: Receiver<LiveItem>,
) -> Result<(), VizError> {
    let rec = open_stream(&sink, "gearbox-sim run")?;
    let geo = Geometry::from_config_json(&config_json).unwrap_or_else(|_| Geometry::default_config());
    // Small batches: the viewer shows the last ~0.1 s within a tenth of a second.
    let opts = LoggerOptions {
        batch_rows: 100,
        layout: LayoutHints { sensors, faults: true },
        ..Default::default()
    };
    let mut log = TelemetryLogger::new(rec, geo, planets, opts)?;
    for item in items.iter() {
        match item {
            LiveItem::Tick(t) => {
                log.log_sample(&t.sample)?;
                if let Some(v) = &t.vibration {
                    log.log_vibration(v)?;
                }
                if let Some(a) = &t.accelerometers {
                    log.log_accelerometers(a)?;
                }
                if let Some(m) = &t.tacho {
                    log.log_tacho(m)?;
                }
            }
            LiveItem::Faults(f) => log.log_faults(&f)?,
            LiveItem::Torque(t, v) => log.log_torque_command(t, v)?,
            LiveItem::Aero(t, w) => log.log_aero_command(t, &w)?,
        }
    }
    log.finish()?;
    Ok(())
}
