//! Step-wise ODE integrators. The problem ([`OdeSystem`]), the solver
//! ([`Stepper`]) and its state are separate; a stepper advances towards a
//! stop time one step at a time, says why it stopped, keeps statistics,
//! and tells a [`StepHandler`] about every step and the sample times in it.
//! No allocation happens after construction.

mod dopri5;
mod handler;
pub mod piecewise;
mod rk4;

pub use dopri5::{Dopri5, Dopri5Options};
pub use handler::{NoHandler, StepHandler};
pub use piecewise::{PiecewiseExact, PiecewiseOptions, SampleKind};
pub use rk4::Rk4;

pub(crate) use handler::StepEndSampler;

use serde::Serialize;
use thiserror::Error;

/// `y' = f(t, y)` with known time discontinuities.
pub trait OdeSystem {
    fn dim(&self) -> usize;
    /// Writes `f(t, y)` into `dydt`. Must not allocate.
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]);
    /// First instant strictly after `t` where `f` jumps in time (the
    /// steppers land on it instead of stepping across it).
    fn next_breakpoint(&self, _t: f64) -> f64 {
        f64::INFINITY
    }
    /// Called before each step over `[t0, t1]`, which holds no breakpoint
    /// inside: the system may freeze its piecewise-constant parts.
    fn prepare_interval(&mut self, _t0: f64, _t1: f64) {}
    /// How many outputs the system has (what a sampler reads instead of the
    /// state; see [`SampleKind::Outputs`]); 0: none.
    fn output_count(&self) -> usize {
        0
    }
    /// The outputs at state `y = [x, v]` with accelerations `a`.
    fn outputs(&self, _y: &[f64], _a: &[f64], _out: &mut [f64]) {}
}

/// Why `step` returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// One internal step was taken; the stop time is still ahead.
    InternalStep,
    /// The state is exactly at the stop time.
    StopTimeReached,
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum IntegrateError {
    #[error("step size {h_secs:.3e} s fell below the minimum at t = {t_secs:.6} s (tolerance unreachable or the solution blew up)")]
    StepSizeTooSmall { t_secs: f64, h_secs: f64 },
    #[error("the state became non-finite at t = {t_secs:.6} s")]
    NonFinite { t_secs: f64 },
    #[error("stop time {stop_secs} s is behind the current time {t_secs} s")]
    StopTimeBehind { t_secs: f64, stop_secs: f64 },
}

/// Counters kept by a stepper since construction or the last reset.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Statistics {
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub rhs_evaluations: u64,
    /// Steps shortened to land on a time discontinuity of the system.
    pub breakpoint_landings: u64,
    pub min_step_secs: f64,
    pub max_step_secs: f64,
}

impl Statistics {
    pub(crate) fn record_step(&mut self, h: f64) {
        if self.accepted_steps == 0 || h < self.min_step_secs {
            self.min_step_secs = h;
        }
        if h > self.max_step_secs {
            self.max_step_secs = h;
        }
        self.accepted_steps += 1;
    }
}

/// Common interface of the steppers of a system `S`.
pub trait Stepper<S: OdeSystem> {
    fn t(&self) -> f64;
    fn y(&self) -> &[f64];
    fn stats(&self) -> &Statistics;
    /// Replaces the state (and forgets any cached derivative).
    fn reset(&mut self, t: f64, y: &[f64]);
    /// The system's loads changed: drop what depends on them.
    fn invalidate(&mut self, sys: &S);
    /// The system's structure changed (its elements or faults): drop what
    /// was learnt about it, keep the state.
    fn rebuild(&mut self, sys: &S) {
        self.invalidate(sys);
    }
    /// One step towards `t_stop`, never past it nor past a breakpoint; then
    /// `handler` sees the step ([`StepHandler::on_step`]) and the sample
    /// times of its period in it.
    fn step<H: StepHandler<S>>(
        &mut self,
        sys: &mut S,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError>;

    /// Steps until exactly `t_stop`, telling `handler` about every step.
    fn advance_to<H: StepHandler<S>>(
        &mut self,
        sys: &mut S,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError> {
        if t_stop < self.t() {
            return Err(IntegrateError::StopTimeBehind {
                t_secs: self.t(),
                stop_secs: t_stop,
            });
        }
        while self.t() < t_stop {
            if self.step(sys, t_stop, handler)? == StopReason::StopTimeReached {
                break;
            }
        }
        Ok(StopReason::StopTimeReached)
    }
}

/// The end of the next step from `t`: `t + h`, cut at the stop time and at
/// the next breakpoint. Returns `(t_end, landed_on_breakpoint)`.
/// A step that would leave a sliver shorter than 1e-3 h before the stop
/// time is stretched to it, so no near-zero steps are taken.
pub(crate) fn step_end<S: OdeSystem>(sys: &S, t: f64, h: f64, t_stop: f64) -> (f64, bool) {
    clip_step(t, h, t_stop, sys.next_breakpoint(t))
}

/// `step_end` with the next breakpoint `bp` already known.
pub(crate) fn clip_step(t: f64, h: f64, t_stop: f64, bp: f64) -> (f64, bool) {
    let sliver = 1e-3 * h;
    let mut end = t + h;
    let mut on_bp = false;
    if t_stop - end < sliver {
        end = t_stop;
    }
    // Land on a breakpoint inside the step, or just beyond it (no sliver step).
    if bp < end || (bp - end < sliver && bp <= t_stop) {
        end = bp;
        on_bp = true;
        // A stop time a hair after the breakpoint: take both at once.
        if t_stop - end < sliver {
            end = t_stop;
        }
    }
    (end, on_bp)
}

/// Either stepper, chosen at run time.
#[derive(Debug, Clone)]
pub enum AnyStepper {
    Rk4(Rk4),
    Dopri5(Dopri5),
}

macro_rules! dispatch {
    ($s:expr, $v:ident => $e:expr) => {
        match $s {
            AnyStepper::Rk4($v) => $e,
            AnyStepper::Dopri5($v) => $e,
        }
    };
}

impl<S: OdeSystem> Stepper<S> for AnyStepper {
    fn t(&self) -> f64 {
        dispatch!(self, s => s.t())
    }
    fn y(&self) -> &[f64] {
        dispatch!(self, s => s.y())
    }
    fn stats(&self) -> &Statistics {
        dispatch!(self, s => s.stats())
    }
    fn reset(&mut self, t: f64, y: &[f64]) {
        dispatch!(self, s => s.reset(t, y))
    }
    fn invalidate(&mut self, sys: &S) {
        dispatch!(self, s => s.invalidate(sys))
    }
    fn step<H: StepHandler<S>>(
        &mut self,
        sys: &mut S,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError> {
        dispatch!(self, s => s.step(sys, t_stop, handler))
    }
}
