//! The hand-over to DOPRI5 where the system is not piecewise linear (or
//! chatters): the rest of the step, landing on the sample times inside.

use super::{PiecewiseExact, PiecewiseLinear, SampleKind};
use crate::integrate::{IntegrateError, StopReason};

impl PiecewiseExact {
    pub(super) fn fallback_to<S: PiecewiseLinear>(
        &mut self,
        sys: &mut S,
        end: f64,
        on_bp: bool,
        t_stop: f64,
    ) -> Result<StopReason, IntegrateError> {
        // DOPRI5 freezes the system's parts itself, step by step.
        self.z_valid = false;
        self.start_valid = false;
        self.segment_ready = false;
        self.fallback.reset(self.t, &self.y);
        while self.fallback.t() < end {
            // With sampling on, DOPRI5 lands on the sample times inside.
            let (stop, sample) = match &self.sampling {
                Some(sp) => {
                    let tk = sp.next as f64 * sp.period_secs;
                    if tk < end - 1e-9 * sp.period_secs {
                        (tk, true)
                    } else {
                        (end, (tk - end).abs() <= 1e-9 * sp.period_secs)
                    }
                }
                None => (end, false),
            };
            if stop <= self.fallback.t() {
                if let Some(sp) = self.sampling.as_mut() {
                    sp.next += 1;
                }
                continue;
            }
            let reason = self.fallback.advance(sys, stop)?;
            self.pstats.fallback_steps += 1;
            if let (Some(sp), StopReason::StopTimeReached, true) = (self.sampling.as_mut(), reason, sample) {
                if sp.times.len() < sp.times.capacity() {
                    let n = self.n;
                    sys.rhs(stop, self.fallback.y(), &mut sp.dy);
                    sp.times.push(stop);
                    if sp.kind == SampleKind::States {
                        sp.states.extend_from_slice(self.fallback.y());
                        sp.accels.extend_from_slice(&sp.dy[n..]);
                    } else {
                        sys.outputs(self.fallback.y(), &sp.dy[n..], &mut sp.o_stack[..sp.n_out]);
                        sp.outputs.extend_from_slice(&sp.o_stack[..sp.n_out]);
                    }
                    self.pstats.samples += 1;
                }
                sp.next += 1;
            }
        }
        let f = self.fallback.stats();
        self.stats.rhs_evaluations = f.rhs_evaluations;
        self.stats.rejected_steps = f.rejected_steps;
        self.y.copy_from_slice(self.fallback.y());
        self.stats.record_step(end - self.t);
        if on_bp {
            self.stats.breakpoint_landings += 1;
        }
        self.next_bp = sys.next_breakpoint(end);
        self.t = end;
        Ok(if end >= t_stop {
            StopReason::StopTimeReached
        } else {
            StopReason::InternalStep
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{run, Oscillator, Recorder};
    use super::super::PiecewiseOptions;

    #[test]
    fn without_regimes_dopri5_steps_and_lands_on_the_sample_times() {
        let mut sys = Oscillator::free(500.0, 2.0e3);
        sys.nonlinear = true;
        let y0 = [1e-3, 0.0];
        let mut st = sys.stepper(PiecewiseOptions::default(), &y0);
        let p = 1.0 / 10_000.0;
        let mut rec = Recorder {
            period: Some(p),
            states: true,
            ..Default::default()
        };
        run(&mut st, &mut sys, 5e-3, &mut rec);
        let ps = st.piecewise_stats();
        assert!(ps.fallback_steps > 0 && ps.regimes_built == 0, "{ps:?}");
        // Every period, on the dot, at the accuracy of rel_tol 1e-12.
        assert_eq!(rec.samples.len(), 50);
        for (k, &(t, x, v, _)) in rec.samples.iter().enumerate() {
            assert!((t - (k + 1) as f64 * p).abs() <= 1e-9 * p, "{t}");
            let (xe, ve) = sys.free_x((y0[0], y0[1]), t);
            let w = sys.w_sq.sqrt();
            assert!(
                (x - xe).abs() < 1e-9 * 1e-3 && (v - ve).abs() < 1e-9 * 1e-3 * w,
                "t {t}: {x} vs {xe}"
            );
        }
        // The steps seen are the exact stepper's, end to end.
        for pair in rec.steps.windows(2) {
            assert_eq!(pair[0].1, pair[1].0);
        }
    }

    #[test]
    fn without_regimes_outputs_come_from_the_state() {
        let mut sys = Oscillator::free(300.0, 0.0);
        sys.nonlinear = true;
        let mut st = sys.stepper(PiecewiseOptions::default(), &[1e-3, 0.0]);
        let mut rec = Recorder {
            period: Some(2.5e-5),
            ..Default::default()
        };
        run(&mut st, &mut sys, 1e-3, &mut rec);
        assert_eq!(rec.outputs.len(), 40);
        for &(_, [x, a]) in &rec.outputs {
            assert!((a + sys.w_sq * x).abs() <= 1e-12 * sys.w_sq * 1e-3);
        }
    }
}
