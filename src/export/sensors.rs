//! The sensor tables: `accelerometers` (one row per sample, one column per
//! channel), `tacho` (one row per message: the true carrier angle and
//! speed) and `tacho_pulses` (one row per pulse).

use super::{f, DecodeFailed, ExportError, Sink, Table};
use crate::columnar::{Cell, Kind};
use crate::record::decode_cdr;
use crate::ros::wire::{Accelerometers, Message, Tacho};

/// Every channel of `gearbox_msgs/Accelerometers`, at each sample's due time.
pub(super) struct AccelerometersTable;

impl Table for AccelerometersTable {
    fn name(&self) -> &'static str {
        "accelerometers"
    }

    fn takes(&self, _topic: &str, ty: &str) -> bool {
        ty == Accelerometers::TYPE_NAME
    }

    fn message(&mut self, out: &mut Sink, _ty: &str, _time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        let m: Accelerometers = decode_cdr(data)?;
        let channels = m.channel_names.len();
        if channels == 0 {
            return Ok(());
        }
        // Where each channel is mounted, once, for the footer.
        let mounts: Vec<_> = (0..channels)
            .map(|c| {
                serde_json::json!({
                    "channel": m.channel_names[c],
                    "angle_rad": m.channel_angles_rad.get(c),
                    "direction": m.channel_directions.get(c),
                })
            })
            .collect();
        out.footer_once("gearbox_sim.accelerometers", || {
            serde_json::json!({ "sample_rate_hz": m.sample_rate_hz, "channels": mounts }).to_string()
        });
        let mut row = Vec::with_capacity(channels + 2);
        for (k, sample) in m.data.chunks_exact(channels).enumerate() {
            let index = m.first_sample_index + k as u64;
            row.clear();
            // The due time k / rate, exactly (the stamp is rounded to the ns).
            row.push(f("time_s".into(), index as f64 / m.sample_rate_hz));
            row.push(("sample_index".into(), Kind::U64, Some(Cell::U64(index))));
            for (name, v) in m.channel_names.iter().zip(sample) {
                row.push(f(name.clone(), *v));
            }
            out.row(&row);
        }
        Ok(())
    }
}

/// `gearbox_msgs/Tacho`: the true carrier angle and speed per message.
pub(super) struct TachoTable;

impl Table for TachoTable {
    fn name(&self) -> &'static str {
        "tacho"
    }

    fn takes(&self, _topic: &str, ty: &str) -> bool {
        ty == Tacho::TYPE_NAME
    }

    fn message(&mut self, out: &mut Sink, _ty: &str, _time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        let m: Tacho = decode_cdr(data)?;
        out.row(&[
            f("time_s".into(), m.header.stamp.as_nanos() as f64 * 1e-9),
            f("carrier_angle_rad".into(), m.carrier_angle_rad),
            f("carrier_speed_rad_per_s".into(), m.carrier_speed_rad_per_s),
            (
                "carrier_revolutions".into(),
                Kind::I64,
                Some(Cell::I64(m.carrier_revolutions as i64)),
            ),
        ]);
        Ok(())
    }
}

/// The pulses of `gearbox_msgs/Tacho`, one row each, in time order per shaft.
#[derive(Default)]
pub(super) struct TachoPulsesTable {
    seen: bool,
}

const PULSE_COLUMNS: [(&str, Kind); 2] = [("time_s", Kind::F64), ("shaft", Kind::Str)];

impl Table for TachoPulsesTable {
    fn name(&self) -> &'static str {
        "tacho_pulses"
    }

    fn takes(&self, _topic: &str, ty: &str) -> bool {
        ty == Tacho::TYPE_NAME
    }

    fn message(&mut self, out: &mut Sink, _ty: &str, _time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        let m: Tacho = decode_cdr(data)?;
        self.seen = true;
        let shafts = [("carrier", &m.carrier_pulse_times_s), ("sun", &m.sun_pulse_times_s)];
        for (shaft, times) in shafts {
            for &t in times {
                out.row(&[
                    f("time_s".into(), t),
                    ("shaft".into(), Kind::Str, Some(Cell::Str(shaft.into()))),
                ]);
            }
        }
        Ok(())
    }

    fn end(&mut self, out: &mut Sink) -> Result<(), ExportError> {
        // A run shorter than a revolution still gets its (empty) table.
        if self.seen {
            out.ensure(&PULSE_COLUMNS);
        }
        Ok(())
    }
}
