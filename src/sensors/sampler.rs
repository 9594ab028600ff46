//! The sensor set as a step handler: samples every accelerometer at its
//! exact sample times `k / rate` into a preallocated batch, and collects the
//! tacho pulses, between two calls to [`Sensors::clear`]. Shared by `run`
//! (the node's physics thread) and `simulate --output` (its bag thread,
//! replaying a [`SensorFeed`](super::SensorFeed)).
//!
//! A sample needs only the time, the model's outputs at that time (the
//! ring's acceleration and the net mesh forces, `model::outputs`) and the
//! model ([`Sensors::sample`]), which the simulation reports at every
//! multiple of the period (`StepHandler::on_outputs`): exactly there with
//! the exact stepper (which propagates the outputs alone inside its
//! steps), at the first step end at or past it with the generic steppers.

use super::accelerometer::{ring_acceleration, steady_mesh_load_n, turn_table, Accelerometer, RUN_TABLE};
use super::antialias::AntiAlias;
use super::batch::SensorBatch;
use super::conditioning::{NoiseStream, SignalChain};
use super::settings::SensorSettings;
use super::tacho::Tacho;
use super::window::wrap;
use crate::model::outputs::OutputSet;
use crate::model::GearboxModel;
use crate::sim::StepHandler;

/// Every sensor of a run, with its batch.
pub struct Sensors {
    /// Period of the exact samples: the output's, or a fraction of it with
    /// the anti-alias filter.
    period_secs: f64,
    /// Index of the next sample due (`next_index * period`).
    next_index: u64,
    seed: u64,
    accelerometers: Vec<Accelerometer>,
    chains: Vec<SignalChain>,
    noise: Vec<NoiseStream>,
    tacho: Option<Tacho>,
    /// The steady mesh load removed from each mesh force (N), as of the
    /// last step (the loads change between ticks only).
    steady_n: f64,
    batch: SensorBatch,
    sample_capacity: usize,
    overflow: u64,
    /// Raw values of one sample: ring x, ring y, then each accelerometer.
    raw: Vec<f64>,
    /// `(cos, sin)` of the carrier's turn over `m` exact samples, for runs
    /// of them (`on_output_batch`).
    carrier_steps: Vec<(f64, f64)>,
    /// The run the tables turn from: its first sample's index and the
    /// `(sin, cos)` of the carrier angle there (the accelerometers hold
    /// their planets' phases at it).
    run: Option<(u64, f64, f64)>,
    anti_alias: Option<AntiAlias>,
    /// The model outputs read (the simulation's model must give these).
    outputs: OutputSet,
}

impl Sensors {
    /// Sensors for `model` with batches of up to `batch_secs` of simulated
    /// time (more is counted as overflow, not kept).
    pub fn new(settings: &SensorSettings, model: &GearboxModel, batch_secs: f64) -> Self {
        let rate = settings.sample_rate_hz;
        let oversampling = settings.anti_alias_oversampling.max(1);
        let period_secs = 1.0 / (rate * oversampling as f64);
        let sample_capacity = (batch_secs * rate).ceil() as usize + 4;
        let params = model.params();
        let outputs = settings.output_set();
        let accelerometers: Vec<Accelerometer> = settings
            .accelerometers
            .iter()
            .map(|a| Accelerometer::new(a, params, period_secs, outputs))
            .collect();
        let pulse_capacity = Self::pulse_capacity_for(params, batch_secs);
        Sensors {
            period_secs,
            carrier_steps: turn_table(params.carrier_speed_rad_per_s() * period_secs),
            raw: vec![0.0; 2 + accelerometers.len()],
            run: None,
            anti_alias: (oversampling > 1).then(|| AntiAlias::new(oversampling, 2 + accelerometers.len())),
            next_index: 1,
            seed: settings.noise_seed,
            chains: settings.accelerometers.iter().map(SignalChain::new).collect(),
            noise: (0..accelerometers.len())
                .map(|c| NoiseStream::new(settings.noise_seed, c as u64))
                .collect(),
            tacho: settings.tacho.as_ref().map(|t| Tacho::new(t, params)),
            steady_n: steady_mesh_load_n(model),
            batch: SensorBatch::with_capacity(rate, accelerometers.len(), sample_capacity, pulse_capacity),
            accelerometers,
            sample_capacity,
            overflow: 0,
            outputs,
        }
    }

    /// Simulated time a batch spans when it holds `ticks` ticks of `tick_secs`.
    pub fn batch_secs_for(tick_secs: f64, ticks: u64) -> f64 {
        tick_secs * ticks.max(1) as f64
    }

    /// Tacho pulses of one kind a batch of `batch_secs` can hold (the sun
    /// turns fastest).
    pub fn pulse_capacity_for(params: &crate::model::GearboxParams, batch_secs: f64) -> usize {
        let g = &params.geometry;
        let sun_rev_per_s =
            params.carrier_speed_rad_per_s() / std::f64::consts::TAU * (1.0 + g.ring_teeth as f64 / g.sun_teeth as f64);
        (batch_secs * sun_rev_per_s).ceil() as usize + 4
    }

    /// The output rate (the samples' clock).
    pub fn sample_rate_hz(&self) -> f64 {
        self.batch.sample_rate_hz
    }

    /// How long after its time an output sample is complete (s): the
    /// anti-alias filter's half length, 0 without one. Time stamps are exact.
    pub fn latency_secs(&self) -> f64 {
        self.anti_alias
            .as_ref()
            .map_or(0.0, |f| f.latency_output_samples() as f64 / self.batch.sample_rate_hz)
    }

    /// Accelerometer channels.
    pub fn channels(&self) -> usize {
        self.accelerometers.len()
    }

    pub fn has_tacho(&self) -> bool {
        self.tacho.is_some()
    }

    /// Starts over at simulation time `t` (after a reset): batch emptied,
    /// noise streams and pulse count from the start, as in a new run.
    pub fn restart(&mut self, t: f64) {
        self.next_index = (t / self.period_secs).round() as u64 + 1;
        self.run = None;
        for (c, n) in self.noise.iter_mut().enumerate() {
            *n = NoiseStream::new(self.seed, c as u64);
        }
        if let Some(f) = &mut self.anti_alias {
            f.reset();
        }
        if let Some(tacho) = &mut self.tacho {
            tacho.restart(t);
        }
        self.clear();
    }

    /// The simulation's model must give the outputs these sensors read
    /// (`Simulation::new` sets them from the same settings).
    #[inline]
    fn check_outputs(&self, model: &GearboxModel) {
        assert!(
            model.output_set() == self.outputs,
            "the model gives outputs {:?}, the sensors read {:?}",
            model.output_set(),
            self.outputs
        );
    }

    /// A step ended at `t`, the steady mesh load then `steady_n` (N): the
    /// tacho's pulses up to `t` (`on_step`, or a replayed `SensorFeed`).
    pub fn step(&mut self, t: f64, steady_n: f64) {
        self.steady_n = steady_n;
        if let Some(tacho) = &mut self.tacho {
            let b = &mut self.batch;
            self.overflow += tacho.advance(t, &mut b.carrier_pulse_times_secs, &mut b.sun_pulse_times_secs);
            b.carrier_revolutions = tacho.carrier_revolutions();
        }
    }

    /// Period of the exact samples (s): what the stepper samples at.
    pub fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// Time of the next exact sample due (s).
    pub fn next_due_secs(&self) -> f64 {
        self.next_index as f64 * self.period_secs
    }

    /// Takes sample `index` from the model's outputs `o` at time `t` (the
    /// sample's time, for exact sampling) and moves the clock past it.
    ///
    /// With the anti-alias filter, `index` counts the exact samples, whose
    /// raw values feed the filter; an output is made at every `R`-th
    /// (docs/MODEL.md, Sensors).
    pub fn sample(&mut self, model: &GearboxModel, index: u64, t: f64, o: &[f64]) {
        // The true values at `t`: the ring's x and y, then each channel.
        let phi = model.carrier_angle_rad(t);
        let ring = ring_acceleration(o, phi.sin_cos(), self.outputs.ring_u());
        self.raw[0] = ring.x_m_per_s2;
        self.raw[1] = ring.y_m_per_s2;
        for (a, v) in self.accelerometers.iter().zip(&mut self.raw[2..]) {
            *v = a.acceleration(phi, &ring, o, self.steady_n);
        }
        self.take_raw(index, t);
    }

    /// Consecutive exact samples `first + m` at `times` from the outputs
    /// (`k` per time): the carrier angle and the window phases come from
    /// a run's first sample turned by tables, not from a sine and a cosine
    /// per sample and planet; otherwise as [`sample`](Self::sample). A run
    /// goes on across calls (windows) while its tables reach.
    fn sample_run(&mut self, model: &GearboxModel, first: u64, times: &[f64], outputs: &[f64], k: usize) {
        let ring_u = self.outputs.ring_u();
        let mut j = 0;
        while j < times.len() {
            let index0 = first + j as u64;
            let (base, s0, c0) = match self.run {
                Some((base, s0, c0)) if index0 >= base && index0 - base < RUN_TABLE as u64 => (base, s0, c0),
                _ => {
                    let phi = wrap(model.carrier_angle_rad(times[j]));
                    let (s0, c0) = phi.sin_cos();
                    for a in &mut self.accelerometers {
                        a.start_run(phi);
                    }
                    self.run = Some((index0, s0, c0));
                    (index0, s0, c0)
                }
            };
            let m0 = (index0 - base) as usize;
            let len = (RUN_TABLE - m0).min(times.len() - j);
            let (times_run, outputs_run) = (&times[j..j + len], &outputs[j * k..(j + len) * k]);
            j += len;
            // Straight into the batch where nothing else can happen: no
            // filter, no noise, room for the whole run.
            let direct = self.anti_alias.is_none()
                && self.batch.samples() + len <= self.sample_capacity
                && !self.chains.iter().any(SignalChain::noisy);
            if direct {
                let b = &mut self.batch;
                if b.samples() == 0 {
                    b.first_sample_index = index0;
                    b.start_secs = times_run[0];
                }
                for (m, (o, &(cm, sm))) in outputs_run.chunks_exact(k).zip(&self.carrier_steps[m0..]).enumerate() {
                    let ring = ring_acceleration(o, (s0 * cm + c0 * sm, c0 * cm - s0 * sm), ring_u);
                    b.ring_x_m_per_s2.push(ring.x_m_per_s2);
                    b.ring_y_m_per_s2.push(ring.y_m_per_s2);
                    for (a, chain) in self.accelerometers.iter().zip(&self.chains) {
                        b.data
                            .push(chain.output(a.acceleration_in_run(m0 + m, &ring, o, self.steady_n), 0.0));
                    }
                }
                self.next_index = index0 + len as u64;
                continue;
            }
            // Through `raw` and `take_raw` (filter, noise, overflow).
            for (m, (&t, o)) in times_run.iter().zip(outputs_run.chunks_exact(k)).enumerate() {
                let (cm, sm) = self.carrier_steps[m0 + m];
                let ring = ring_acceleration(o, (s0 * cm + c0 * sm, c0 * cm - s0 * sm), ring_u);
                self.raw[0] = ring.x_m_per_s2;
                self.raw[1] = ring.y_m_per_s2;
                for (a, v) in self.accelerometers.iter().zip(&mut self.raw[2..]) {
                    *v = a.acceleration_in_run(m0 + m, &ring, o, self.steady_n);
                }
                self.take_raw(index0 + m as u64, t);
            }
        }
    }

    /// Sample `index` at `t` from its true values in `raw`: through the
    /// anti-alias filter (if any), the signal chain and into the batch.
    fn take_raw(&mut self, index: u64, t: f64) {
        self.next_index = index + 1;
        let (index, t) = match &mut self.anti_alias {
            None => (index, t),
            Some(f) => {
                for (c, v) in self.raw.iter().enumerate() {
                    f.push(c, *v);
                }
                let Some(k) = f.advance(index) else {
                    return;
                };
                for (c, v) in self.raw.iter_mut().enumerate() {
                    *v = f.output(c);
                }
                // The filter is zero-phase: output k is the signal at its time.
                (k, k as f64 / self.batch.sample_rate_hz)
            }
        };
        if self.batch.samples() == 0 {
            self.batch.first_sample_index = index;
            self.batch.start_secs = t;
        }
        if self.batch.samples() >= self.sample_capacity {
            // Keep each noise stream on its sample index.
            for (n, chain) in self.noise.iter_mut().zip(&self.chains) {
                if chain.noisy() {
                    n.next_standard_normal();
                }
            }
            self.overflow += 1;
            return;
        }
        self.batch.ring_x_m_per_s2.push(self.raw[0]);
        self.batch.ring_y_m_per_s2.push(self.raw[1]);
        for ((v, chain), noise) in self.raw[2..].iter().zip(&self.chains).zip(&mut self.noise) {
            // No draw without noise (the stream stays on its index all the same).
            let z = if chain.noisy() {
                noise.next_standard_normal()
            } else {
                0.0
            };
            self.batch.data.push(chain.output(*v, z));
        }
    }

    /// The samples and pulses since the last clear.
    pub fn batch(&self) -> &SensorBatch {
        &self.batch
    }

    /// Empties the batch (the pulse count goes on).
    pub fn clear(&mut self) {
        self.batch.clear();
    }

    /// Samples and pulses dropped for want of capacity since the last call.
    pub fn take_overflow(&mut self) -> u64 {
        std::mem::take(&mut self.overflow)
    }
}

impl StepHandler<GearboxModel> for Sensors {
    fn sample_period_secs(&self) -> Option<f64> {
        Some(self.period_secs)
    }

    fn on_step(&mut self, model: &GearboxModel, _t_prev: f64, t: f64, _: &[f64]) {
        self.step(t, steady_mesh_load_n(model));
    }

    fn on_outputs(&mut self, model: &GearboxModel, t: f64, o: &[f64]) {
        self.check_outputs(model);
        // The latest sample due at or before `t`: the one at `t`, with the exact stepper.
        let index = (t / self.period_secs + 1e-6).floor() as u64;
        if index < self.next_index {
            return;
        }
        self.sample(model, index, t, o);
    }

    fn on_output_batch(&mut self, model: &GearboxModel, times: &[f64], outputs: &[f64]) {
        self.check_outputs(model);
        let k = model.output_count();
        // The exact stepper's times are consecutive multiples of the period;
        // anything else goes sample by sample.
        let p = self.period_secs;
        let first = (times[0] / p + 1e-6).floor() as u64;
        let consecutive = first >= self.next_index
            && times
                .iter()
                .enumerate()
                .all(|(i, &t)| (t - (first + i as u64) as f64 * p).abs() <= 1e-9 * p);
        if consecutive {
            self.sample_run(model, first, times, outputs, k);
        } else {
            for (&t, o) in times.iter().zip(outputs.chunks_exact(k)) {
                self.on_outputs(model, t, o);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::GearboxParams;
    use crate::sensors::settings::AccelerometerSettings;

    /// Runs of samples that go on from one window to the next give what
    /// sampling one at a time does (a sine and a cosine per sample), for
    /// windows of any length.
    #[test]
    fn runs_across_windows_match_samples_taken_one_at_a_time() {
        let params = GearboxParams::paper_example();
        let mut settings = SensorSettings::legacy(51_200.0);
        settings.accelerometers = vec![AccelerometerSettings::ideal("top", 1.3, &params)];
        let mut model = GearboxModel::new(params);
        model.set_output_set(settings.output_set());
        let k = model.output_count();
        let p = 1.0 / settings.sample_rate_hz;
        let total = 700;
        // Outputs that change from sample to sample (any numbers do).
        let outputs: Vec<f64> = (0..total * k).map(|i| ((i * 7919) % 1000) as f64 * 1e3 - 5e5).collect();
        let times: Vec<f64> = (1..=total).map(|i| i as f64 * p).collect();
        let mut one = Sensors::new(&settings, &model, 1.0);
        for (&t, o) in times.iter().zip(outputs.chunks_exact(k)) {
            one.on_outputs(&model, t, o);
        }
        let mut runs = Sensors::new(&settings, &model, 1.0);
        let (mut i, mut w) = (0, 1);
        while i < total {
            let n = w.min(total - i);
            runs.on_output_batch(&model, &times[i..i + n], &outputs[i * k..(i + n) * k]);
            i += n;
            w = w % 23 + 3;
        }
        let (a, b) = (one.batch(), runs.batch());
        assert_eq!(a.samples(), total);
        assert_eq!(b.samples(), total);
        for (x, y) in [
            (&a.ring_x_m_per_s2, &b.ring_x_m_per_s2),
            (&a.ring_y_m_per_s2, &b.ring_y_m_per_s2),
            (&a.data, &b.data),
        ] {
            let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0);
            for (m, (u, v)) in x.iter().zip(y).enumerate() {
                assert!((u - v).abs() <= 1e-12 * scale, "sample {m}: {u} against {v}");
            }
        }
    }
}
