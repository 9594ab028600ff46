//! The housing accelerometer: ring acceleration in the fixed frame at a
//! fixed sample rate, read at the sample times the simulation reports
//! (`StepHandler::on_sample`): exact with the exact stepper, the first step
//! end at or past each time with the generic ones. Used by the node and by
//! `simulate --output`, so both record the same signal.

use super::StepHandler;
use crate::model::GearboxModel;

/// Collects one batch of samples between [`clear`](Self::clear) calls into
/// preallocated buffers; samples beyond the capacity are counted, not kept.
pub struct VibrationSampler {
    period_secs: f64,
    ring: usize,
    /// Carrier speed (rad/s), for the frame change.
    omega: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    start_secs: f64,
    overflow: u64,
}

impl VibrationSampler {
    /// `capacity`: the most samples one batch holds.
    pub fn new(model: &GearboxModel, rate_hz: f64, capacity: usize) -> Self {
        VibrationSampler {
            period_secs: 1.0 / rate_hz,
            ring: model.layout().ring(),
            omega: model.params().carrier_speed_rad_per_s(),
            x: Vec::with_capacity(capacity),
            y: Vec::with_capacity(capacity),
            start_secs: 0.0,
            overflow: 0,
        }
    }

    /// Capacity for batches of `ticks` ticks of `tick_secs` at `rate_hz`.
    pub fn capacity_for(tick_secs: f64, rate_hz: f64, ticks: u64) -> usize {
        ((tick_secs * rate_hz).ceil() as usize).max(1) * ticks.max(1) as usize + 4
    }

    pub fn sample_rate_hz(&self) -> f64 {
        1.0 / self.period_secs
    }

    /// Starts over (after a reset), batch emptied.
    pub fn restart(&mut self, _t: f64) {
        self.clear();
    }

    /// Fixed-frame x and y acceleration of the ring (m/s^2) since the last clear.
    pub fn batch(&self) -> (&[f64], &[f64]) {
        (&self.x, &self.y)
    }

    /// Simulation time of the batch's first sample.
    pub fn batch_start_secs(&self) -> f64 {
        self.start_secs
    }

    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
    }

    /// Samples dropped for want of capacity since the last call.
    pub fn take_overflow(&mut self) -> u64 {
        std::mem::take(&mut self.overflow)
    }
}

impl StepHandler for VibrationSampler {
    fn on_step(&mut self, _: &GearboxModel, _: f64, _: f64, _: &[f64]) {}

    fn sample_period_secs(&self) -> Option<f64> {
        Some(self.period_secs)
    }

    fn on_sample(&mut self, model: &GearboxModel, t: f64, y: &[f64], a: &[f64]) {
        let n = model.dofs();
        let r = self.ring;
        let (x, yy) = (y[r], y[r + 1]);
        let (vx, vy) = (y[n + r], y[n + r + 1]);
        let (ax, ay) = (a[r], a[r + 1]);
        // Carrier-frame coordinates to the fixed frame: a = R(phi) (a_c + 2 W x v_c - W^2 r_c).
        let w = self.omega;
        let (cx, cy) = (ax - 2.0 * w * vy - w * w * x, ay + 2.0 * w * vx - w * w * yy);
        let (s, c) = model.carrier_angle_rad(t).sin_cos();
        if self.x.is_empty() {
            self.start_secs = t;
        }
        if self.x.len() < self.x.capacity() {
            self.x.push(c * cx - s * cy);
            self.y.push(s * cx + c * cy);
        } else {
            self.overflow += 1;
        }
    }
}
