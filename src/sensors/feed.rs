//! What the sensors read from a simulation, recorded to be replayed into
//! [`Sensors`] elsewhere: `simulate --output` takes the sensor model off
//! the simulation thread and runs it on the bag thread, which has time to
//! spare (about 14% of the simulation thread's work with a 51.2 kHz
//! accelerometer). The replay makes the same calls in the same order, so
//! its samples are those of the sensors run in place, bit for bit.

use super::accelerometer::steady_mesh_load_n;
use super::Sensors;
use crate::model::GearboxModel;
use crate::sim::StepHandler;

/// One call the sensors would have had.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Call {
    /// A step ended at `t`, with the loads' steady mesh load then.
    Step { t: f64, steady_n: f64 },
    /// One output sample (a generic stepper's).
    One,
    /// `n` output samples of one window (the exact stepper's).
    Batch(usize),
}

/// The calls since the last [`clear`](Self::clear), with their sample
/// times and outputs; its buffers keep their capacity.
#[derive(Debug, Clone, Default)]
pub struct SensorFeed {
    period_secs: f64,
    calls: Vec<Call>,
    times: Vec<f64>,
    outputs: Vec<f64>,
}

impl SensorFeed {
    /// A feed for `sensors`: the stepper samples at their period.
    pub fn for_sensors(sensors: &Sensors) -> Self {
        SensorFeed {
            period_secs: sensors.period_secs(),
            ..Default::default()
        }
    }

    /// Moves the calls into `to` (its buffers, emptied, come back here).
    pub fn move_to(&mut self, to: &mut SensorFeed) {
        std::mem::swap(&mut self.calls, &mut to.calls);
        std::mem::swap(&mut self.times, &mut to.times);
        std::mem::swap(&mut self.outputs, &mut to.outputs);
        self.clear();
    }

    pub fn clear(&mut self) {
        self.calls.clear();
        self.times.clear();
        self.outputs.clear();
    }

    /// Makes on `sensors` the calls recorded, in order; `model` has the
    /// simulation's parameters and output set (its loads do not matter:
    /// the steady mesh load was recorded with each step).
    pub fn replay(&self, model: &GearboxModel, sensors: &mut Sensors) {
        let k = model.output_count();
        let (mut i, mut o) = (0, 0);
        for call in &self.calls {
            match *call {
                Call::Step { t, steady_n } => sensors.step(t, steady_n),
                Call::One => {
                    sensors.on_outputs(model, self.times[i], &self.outputs[o..o + k]);
                    (i, o) = (i + 1, o + k);
                }
                Call::Batch(n) => {
                    sensors.on_output_batch(model, &self.times[i..i + n], &self.outputs[o..o + n * k]);
                    (i, o) = (i + n, o + n * k);
                }
            }
        }
    }
}

impl StepHandler<GearboxModel> for SensorFeed {
    fn sample_period_secs(&self) -> Option<f64> {
        Some(self.period_secs)
    }

    fn on_step(&mut self, model: &GearboxModel, _t_prev: f64, t: f64, _: &[f64]) {
        self.calls.push(Call::Step {
            t,
            steady_n: steady_mesh_load_n(model),
        });
    }

    fn on_outputs(&mut self, _model: &GearboxModel, t: f64, o: &[f64]) {
        self.calls.push(Call::One);
        self.times.push(t);
        self.outputs.extend_from_slice(o);
    }

    fn on_output_batch(&mut self, _model: &GearboxModel, times: &[f64], outputs: &[f64]) {
        self.calls.push(Call::Batch(times.len()));
        self.times.extend_from_slice(times);
        self.outputs.extend_from_slice(outputs);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, ConfigSource};
    use crate::sim::Simulation;

    /// Replayed, the feed gives the samples and pulses of the sensors run
    /// in place, bit for bit, with exact and generic steppers, a tick at a
    /// time through a slot as the bag thread's (the feed keeps sampling).
    #[test]
    fn a_replayed_feed_gives_what_the_sensors_run_in_place_give() {
        let p = [
            "simulation.vibration_sample_rate_hz:=51200.0",
            "sensors.accelerometers.top.angle_deg:=90.0",
            "sensors.accelerometers.side.angle_deg:=10.0",
            "sensors.accelerometers.side.direction:=tangential",
            "sensors.tacho.enabled:=true",
            "sensors.tacho.sun_pulses:=true",
        ];
        for integrator in ["exact", "dopri5"] {
            let mut overrides: Vec<String> = p.iter().map(|s| s.to_string()).collect();
            overrides.push(format!("integrator.method:={integrator}"));
            let cfg = ConfigSource {
                overrides,
                ..Default::default()
            }
            .load()
            .unwrap();
            let model = |c: &Config| {
                let mut m = GearboxModel::new(c.model.clone());
                m.set_output_set(c.sensors.output_set());
                m
            };
            let batch_secs = 1.0 / cfg.simulation.tick_rate_hz;
            let mut in_place = Sensors::new(&cfg.sensors, &model(&cfg), batch_secs);
            let mut replayed = Sensors::new(&cfg.sensors, &model(&cfg), batch_secs);
            let (mut feed, mut slot) = (SensorFeed::for_sensors(&in_place), SensorFeed::default());
            let (mut a, mut b) = (Simulation::new(&cfg).unwrap(), Simulation::new(&cfg).unwrap());
            let replay_model = model(&cfg);
            let mut samples = 0;
            for _ in 0..60 {
                a.advance_tick(&mut in_place).unwrap();
                b.advance_tick(&mut feed).unwrap();
                // As the bag thread's pooled slots take it.
                feed.move_to(&mut slot);
                slot.replay(&replay_model, &mut replayed);
                assert_eq!(in_place.batch(), replayed.batch(), "{integrator}");
                samples += in_place.batch().samples();
                in_place.clear();
                replayed.clear();
            }
            // The generic steppers sample at step ends only.
            let least = if integrator == "exact" { 60 * 51 } else { 600 };
            assert!(samples >= least, "{integrator}: {samples} samples");
        }
    }
}
