//! `run --rerun`: a thread that streams what the node publishes to Rerun
//! (a viewer it spawns, a running viewer, or an .rrd file), through the same
//! logger as `replay`. Fed by the I/O thread over a bounded channel; what
//! does not fit is dropped and counted.

use crate::ros::wire::{Vibration, Wrench};
use crate::telemetry::Sample;
use crate::viz::{open_stream, Geometry, LoggerOptions, Sink, TelemetryLogger, VizError};
use crossbeam_channel::Receiver;

/// What the live logger is given.
pub enum LiveItem {
    /// A published tick with the vibration batch since the previous one.
    Tick(Box<Sample>, Option<Vibration>),
    Torque(i64, f64),
    Aero(i64, Wrench),
}

/// Runs until the channel closes, then flushes the stream.
pub fn run(config_json: Vec<u8>, planets: usize, sink: Sink, items: Receiver<LiveItem>) -> Result<(), VizError> {
    let rec = open_stream(&sink, "gearbox-sim run")?;
    let geo = Geometry::from_config_json(&config_json).unwrap_or_else(|_| Geometry::default_config());
    // Small batches: the viewer shows the last ~0.1 s within a tenth of a second.
    let opts = LoggerOptions {
        batch_rows: 100,
        ..Default::default()
    };
    let mut log = TelemetryLogger::new(rec, geo, planets, opts)?;
    for item in items.iter() {
        match item {
            LiveItem::Tick(s, vib) => {
                log.log_sample(&s)?;
                if let Some(v) = vib {
                    log.log_vibration(&v)?;
                }
            }
            LiveItem::Torque(t, v) => log.log_torque_command(t, v)?,
            LiveItem::Aero(t, w) => log.log_aero_command(t, &w)?,
        }
    }
    log.finish()?;
    Ok(())
}
