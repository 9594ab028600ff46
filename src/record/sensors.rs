//! The sensor topics of a bag: `vibration` (the ring's acceleration), and
//! `accelerometers` and `tacho` when configured; one batch per recorded
//! tick, each message at its header stamp. Used by `run` and `simulate`.

use super::{ChannelId, Qos, RecordError, TelemetryRecorder};
use crate::ros::wire::{Accelerometers, SensorMessages, Tacho, Vibration};
use crate::sensors::SensorBatch;

/// Channels of the sensor topics (`None` where not configured or filtered out).
#[derive(Debug, Clone, Copy)]
pub struct SensorTopics {
    vibration: Option<ChannelId>,
    accelerometers: Option<ChannelId>,
    tacho: Option<ChannelId>,
}

impl SensorTopics {
    /// Adds the topics `m` has messages for.
    pub fn add(r: &mut TelemetryRecorder, m: &SensorMessages) -> Result<Self, RecordError> {
        Ok(SensorTopics {
            vibration: r.add_topic::<Vibration>("vibration", Qos::DEFAULT)?,
            accelerometers: match m.accelerometers {
                Some(_) => r.add_topic::<Accelerometers>("accelerometers", Qos::DEFAULT)?,
                None => None,
            },
            tacho: match m.tacho {
                Some(_) => r.add_topic::<Tacho>("tacho", Qos::DEFAULT)?,
                None => None,
            },
        })
    }

    /// Writes batch `b`, which ends at the tick at `t_secs` (carrier angle
    /// `carrier_angle_rad`), through the messages `m` (refilled).
    pub fn write(
        &self,
        r: &mut TelemetryRecorder,
        m: &mut SensorMessages,
        t_secs: f64,
        carrier_angle_rad: f64,
        b: &SensorBatch,
    ) -> Result<(), RecordError> {
        let due = m.fill(t_secs, carrier_angle_rad, b);
        if due.vibration {
            r.write_message(self.vibration, m.samples_time_ns(), &m.vibration)?;
        }
        if let (true, Some(a)) = (due.accelerometers, &m.accelerometers) {
            r.write_message(self.accelerometers, stamp_ns(&a.header), a)?;
        }
        if let (true, Some(t)) = (due.tacho, &m.tacho) {
            r.write_message(self.tacho, stamp_ns(&t.header), t)?;
        }
        Ok(())
    }
}

fn stamp_ns(h: &crate::ros::wire::Header) -> u64 {
    h.stamp.as_nanos().max(0) as u64
}
