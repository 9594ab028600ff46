//! Dormand-Prince 5(4) with PI step-size control (Hairer, Norsett & Wanner,
//! Solving ODEs I, sec. II.4), first-same-as-last, landing exactly on stop
//! times and breakpoints.

use super::{step_end, IntegrateError, OdeSystem, Statistics, StepEndSampler, StepHandler, Stepper, StopReason};

/// Tolerances and step limits.
#[derive(Debug, Clone)]
pub struct Dopri5Options {
    pub rel_tol: f64,
    /// Absolute tolerance per component (length = system dimension).
    pub abs_tol: Vec<f64>,
    pub initial_step_secs: f64,
    pub max_step_secs: f64,
    pub min_step_secs: f64,
}

#[derive(Debug, Clone)]
pub struct Dopri5 {
    opts: Dopri5Options,
    t: f64,
    y: Vec<f64>,
    /// Proposed size of the next step.
    h: f64,
    k: [Vec<f64>; 7],
    y_new: Vec<f64>,
    tmp: Vec<f64>,
    fsal_valid: bool,
    fac_old: f64,
    last_rejected: bool,
    stats: Statistics,
    samples: StepEndSampler,
}

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

impl Dopri5 {
    pub fn new(opts: Dopri5Options, t0: f64, y0: &[f64]) -> Self {
        let n = y0.len();
        assert_eq!(opts.abs_tol.len(), n, "one absolute tolerance per component");
        Dopri5 {
            h: opts.initial_step_secs.min(opts.max_step_secs),
            opts,
            t: t0,
            y: y0.to_vec(),
            k: std::array::from_fn(|_| vec![0.0; n]),
            y_new: vec![0.0; n],
            tmp: vec![0.0; n],
            fsal_valid: false,
            fac_old: 1e-4,
            last_rejected: false,
            stats: Statistics::default(),
            samples: StepEndSampler::default(),
        }
    }
    pub fn options(&self) -> &Dopri5Options {
        &self.opts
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
        self.fsal_valid = false;
        self.samples.restart();
    }
    /// The right-hand side changed: the derivative kept for the next step
    /// (first same as last) is stale.
    pub fn drop_derivative(&mut self) {
        self.fsal_valid = false;
    }

    /// One step towards `t_stop` (see [`Stepper::step`]), telling no one
    /// (the exact stepper's fallback samples for itself).
    pub(crate) fn advance<S: OdeSystem>(&mut self, sys: &mut S, t_stop: f64) -> Result<StopReason, IntegrateError> {
        if t_stop < self.t {
            return Err(IntegrateError::StopTimeBehind {
                t_secs: self.t,
                stop_secs: t_stop,
            });
        }
        if t_stop == self.t {
            return Ok(StopReason::StopTimeReached);
        }
        let n = self.y.len();
        loop {
            let (t1, on_bp) = step_end(sys, self.t, self.h, t_stop);
            let h = t1 - self.t;
            let clamped = h < self.h;
            if h < self.opts.min_step_secs && !clamped {
                return Err(IntegrateError::StepSizeTooSmall {
                    t_secs: self.t,
                    h_secs: h,
                });
            }
            sys.prepare_interval(self.t, t1);
            let t = self.t;
            let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
            let (y, yn, tmp) = (&self.y, &mut self.y_new, &mut self.tmp);
            if !self.fsal_valid {
                sys.rhs(t, y, k1);
                self.stats.rhs_evaluations += 1;
            }
            for i in 0..n {
                tmp[i] = y[i] + h * A21 * k1[i];
            }
            sys.rhs(t + C2 * h, tmp, k2);
            for i in 0..n {
                tmp[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
            }
            sys.rhs(t + C3 * h, tmp, k3);
            for i in 0..n {
                tmp[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
            }
            sys.rhs(t + C4 * h, tmp, k4);
            for i in 0..n {
                tmp[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
            }
            sys.rhs(t + C5 * h, tmp, k5);
            for i in 0..n {
                tmp[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
            }
            sys.rhs(t1, tmp, k6);
            for i in 0..n {
                yn[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
            }
            sys.rhs(t1, yn, k7);
            self.stats.rhs_evaluations += 6;
            let mut sum = 0.0;
            for i in 0..n {
                let e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
                let sc = self.opts.abs_tol[i] + self.opts.rel_tol * y[i].abs().max(yn[i].abs());
                sum += (e / sc) * (e / sc);
            }
            let err = (sum / n as f64).sqrt();
            if !err.is_finite() {
                // Non-finite error: shrink hard and retry, unless already tiny.
                self.stats.rejected_steps += 1;
                self.fsal_valid = true;
                self.h = h * 0.1;
                self.last_rejected = true;
                if self.h < self.opts.min_step_secs {
                    return Err(IntegrateError::NonFinite { t_secs: t });
                }
                continue;
            }
            const SAFE: f64 = 0.9;
            const BETA: f64 = 0.04;
            let expo = 0.2 - BETA * 0.75;
            let fac11 = err.powf(expo);
            if err <= 1.0 {
                let fac = (fac11 / self.fac_old.powf(BETA) / SAFE).clamp(0.1, 5.0);
                let mut h_new = (h / fac).min(self.opts.max_step_secs);
                if self.last_rejected {
                    h_new = h_new.min(h);
                }
                // A step cut short by a stop time says nothing against the
                // size that was proposed before the cut.
                if clamped {
                    h_new = h_new.max(self.h);
                }
                self.fac_old = err.max(1e-4);
                self.last_rejected = false;
                std::mem::swap(&mut self.y, &mut self.y_new);
                std::mem::swap(k1, k7);
                // After a breakpoint the right-hand side changes: k7 is stale.
                self.fsal_valid = !on_bp;
                self.t = t1;
                self.h = h_new;
                self.stats.record_step(h);
                if on_bp {
                    self.stats.breakpoint_landings += 1;
                }
                return Ok(if t1 >= t_stop {
                    StopReason::StopTimeReached
                } else {
                    StopReason::InternalStep
                });
            }
            self.stats.rejected_steps += 1;
            self.last_rejected = true;
            // k1 is still valid for the same t and y (same interval side).
            self.fsal_valid = true;
            self.h = h / (fac11 / SAFE).min(5.0);
            if self.h < self.opts.min_step_secs {
                return Err(IntegrateError::StepSizeTooSmall {
                    t_secs: t,
                    h_secs: self.h,
                });
            }
        }
    }
}

impl<S: OdeSystem> Stepper<S> for Dopri5 {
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
        Dopri5::reset(self, t, y);
    }
    fn invalidate(&mut self, _: &S) {
        self.drop_derivative();
    }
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
