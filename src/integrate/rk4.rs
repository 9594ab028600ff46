//! Classical fixed-step fourth-order Runge-Kutta.

use super::{step_end, IntegrateError, OdeSystem, Statistics, StepEndSampler, StepHandler, Stepper, StopReason};

/// Fixed-step RK4. Steps are shortened only to land on stop times and
/// breakpoints.
#[derive(Debug, Clone)]
pub struct Rk4 {
    h: f64,
    t: f64,
    y: Vec<f64>,
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
    stats: Statistics,
    samples: StepEndSampler,
}

impl Rk4 {
    pub fn new(step_secs: f64, t0: f64, y0: &[f64]) -> Self {
        assert!(step_secs > 0.0 && step_secs.is_finite(), "RK4 step must be positive");
        let n = y0.len();
        Rk4 {
            h: step_secs,
            t: t0,
            y: y0.to_vec(),
            k: std::array::from_fn(|_| vec![0.0; n]),
            tmp: vec![0.0; n],
            stats: Statistics::default(),
            samples: StepEndSampler::default(),
        }
    }
    pub fn step_secs(&self) -> f64 {
        self.h
    }
    pub fn t(&self) -> f64 {
        self.t
    }
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    pub fn stats(&self) -> &Statistics {
        &self.stats
    }
    pub fn reset(&mut self, t: f64, y: &[f64]) {
        self.t = t;
        self.y.copy_from_slice(y);
        self.samples.restart();
    }

    /// One step towards `t_stop` (see [`Stepper::step`]), telling no one.
    fn advance<S: OdeSystem>(&mut self, sys: &mut S, t_stop: f64) -> Result<StopReason, IntegrateError> {
        if t_stop < self.t {
            return Err(IntegrateError::StopTimeBehind {
                t_secs: self.t,
                stop_secs: t_stop,
            });
        }
        if t_stop == self.t {
            return Ok(StopReason::StopTimeReached);
        }
        let (t1, on_bp) = step_end(sys, self.t, self.h, t_stop);
        let h = t1 - self.t;
        sys.prepare_interval(self.t, t1);
        let t = self.t;
        let [k1, k2, k3, k4] = &mut self.k;
        let (y, tmp) = (&mut self.y, &mut self.tmp);
        sys.rhs(t, y, k1);
        for i in 0..y.len() {
            tmp[i] = y[i] + 0.5 * h * k1[i];
        }
        sys.rhs(t + 0.5 * h, tmp, k2);
        for i in 0..y.len() {
            tmp[i] = y[i] + 0.5 * h * k2[i];
        }
        sys.rhs(t + 0.5 * h, tmp, k3);
        for i in 0..y.len() {
            tmp[i] = y[i] + h * k3[i];
        }
        sys.rhs(t1, tmp, k4);
        let mut finite = true;
        for i in 0..y.len() {
            y[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
            finite &= y[i].is_finite();
        }
        self.stats.rhs_evaluations += 4;
        if !finite {
            return Err(IntegrateError::NonFinite { t_secs: t });
        }
        self.t = t1;
        self.stats.record_step(h);
        if on_bp {
            self.stats.breakpoint_landings += 1;
        }
        Ok(if t1 >= t_stop {
            StopReason::StopTimeReached
        } else {
            StopReason::InternalStep
        })
    }
}

impl<S: OdeSystem> Stepper<S> for Rk4 {
    fn t(&self) -> f64 {
        self.t
    }
    fn y(&self) -> &[f64] {
        &self.y
    }
    fn stats(&self) -> &Statistics {
        &self.stats
    }
    fn reset(&mut self, t: f64, y: &[f64]) {
        Rk4::reset(self, t, y);
    }
    fn invalidate(&mut self, _: &S) {}
    fn step<H: StepHandler<S>>(
        &mut self,
        sys: &mut S,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError> {
        let t_prev = self.t;
        let reason = self.advance(sys, t_stop)?;
        handler.on_step(sys, t_prev, self.t, &self.y);
        self.samples.after_step(sys, (t_prev, self.t), &self.y, handler);
        Ok(reason)
    }
}
