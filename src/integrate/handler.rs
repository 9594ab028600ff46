//! What a stepper tells about its steps: the one observer trait,
//! [`StepHandler`] (rapier's event-handler pattern), and the sampling of
//! the steppers that do not land on sample times ([`StepEndSampler`]).

use super::OdeSystem;

/// Side effects of integrator steps on a system `S`: peaks that fall
/// between ticks, time-weighted statistics, sensors sampled inside steps.
pub trait StepHandler<S: OdeSystem> {
    /// After every accepted integrator step; `y` is the state at `t`.
    fn on_step(&mut self, sys: &S, t_prev: f64, t: f64, y: &[f64]);
    /// A sampling period (s): [`on_sample`](Self::on_sample) is called at
    /// its multiples.
    fn sample_period_secs(&self) -> Option<f64> {
        None
    }
    /// Whether [`on_sample`](Self::on_sample) needs the whole state; else
    /// only [`on_outputs`](Self::on_outputs) is called, which the exact
    /// stepper produces at a fraction of the cost.
    fn sample_states(&self) -> bool {
        false
    }
    /// At every multiple `t` of the sampling period, in order, when
    /// [`sample_states`](Self::sample_states), with the state `y = [x, v]`
    /// and the accelerations `a` there. With the exact stepper these are
    /// the exact values at `t`; with the generic ones, those of the first
    /// step end at or past `t`.
    fn on_sample(&mut self, _sys: &S, _t: f64, _y: &[f64], _a: &[f64]) {}
    /// At the same times, the system's outputs there ([`OdeSystem::outputs`]).
    fn on_outputs(&mut self, _sys: &S, _t: f64, _o: &[f64]) {}
    /// Several sample times of one step at once, in order, with
    /// `sys.output_count()` outputs per time (what the exact stepper
    /// produces per window); by default, one
    /// [`on_outputs`](Self::on_outputs) per time.
    fn on_output_batch(&mut self, sys: &S, times: &[f64], outputs: &[f64]) {
        let k = sys.output_count();
        for (&t, o) in times.iter().zip(outputs.chunks_exact(k)) {
            self.on_outputs(sys, t, o);
        }
    }
}

/// Both handlers see every step, in order.
impl<S: OdeSystem, A: StepHandler<S>, B: StepHandler<S>> StepHandler<S> for (&mut A, &mut B) {
    fn on_step(&mut self, sys: &S, t_prev: f64, t: f64, y: &[f64]) {
        self.0.on_step(sys, t_prev, t, y);
        self.1.on_step(sys, t_prev, t, y);
    }
    fn sample_period_secs(&self) -> Option<f64> {
        // One sampling stream: the first handler's, else the second's.
        self.0.sample_period_secs().or(self.1.sample_period_secs())
    }
    fn sample_states(&self) -> bool {
        self.0.sample_states() || self.1.sample_states()
    }
    fn on_sample(&mut self, sys: &S, t: f64, y: &[f64], a: &[f64]) {
        self.0.on_sample(sys, t, y, a);
        self.1.on_sample(sys, t, y, a);
    }
    fn on_outputs(&mut self, sys: &S, t: f64, o: &[f64]) {
        self.0.on_outputs(sys, t, o);
        self.1.on_outputs(sys, t, o);
    }
    fn on_output_batch(&mut self, sys: &S, times: &[f64], outputs: &[f64]) {
        self.0.on_output_batch(sys, times, outputs);
        self.1.on_output_batch(sys, times, outputs);
    }
}

/// `None` ignores every step.
impl<S: OdeSystem, H: StepHandler<S>> StepHandler<S> for Option<H> {
    fn on_step(&mut self, sys: &S, t_prev: f64, t: f64, y: &[f64]) {
        if let Some(h) = self {
            h.on_step(sys, t_prev, t, y);
        }
    }
    fn sample_period_secs(&self) -> Option<f64> {
        self.as_ref().and_then(|h| h.sample_period_secs())
    }
    fn sample_states(&self) -> bool {
        self.as_ref().is_some_and(|h| h.sample_states())
    }
    fn on_sample(&mut self, sys: &S, t: f64, y: &[f64], a: &[f64]) {
        if let Some(h) = self {
            h.on_sample(sys, t, y, a);
        }
    }
    fn on_outputs(&mut self, sys: &S, t: f64, o: &[f64]) {
        if let Some(h) = self {
            h.on_outputs(sys, t, o);
        }
    }
    fn on_output_batch(&mut self, sys: &S, times: &[f64], outputs: &[f64]) {
        if let Some(h) = self {
            h.on_output_batch(sys, times, outputs);
        }
    }
}

/// Ignores every step.
pub struct NoHandler;
impl<S: OdeSystem> StepHandler<S> for NoHandler {
    fn on_step(&mut self, _: &S, _: f64, _: f64, _: &[f64]) {}
}

/// The samples of a stepper that keeps its own steps: at the first step
/// end at or past each multiple of the handler's period, the state there,
/// the accelerations (the second half of `f`, for `y = [x, v]`) and the
/// outputs from them. Its buffers are sized at the first sample.
#[derive(Debug, Clone, Default)]
pub(crate) struct StepEndSampler {
    /// Index `k` of the next sample time `k p`; `None`: from the next
    /// step's start.
    next: Option<u64>,
    dy: Vec<f64>,
    outputs: Vec<f64>,
}

impl StepEndSampler {
    /// The state was replaced: the sample index follows from the next step.
    pub(crate) fn restart(&mut self) {
        self.next = None;
    }

    /// After the step `(t_prev, t]` that ended at `y`.
    pub(crate) fn after_step<S: OdeSystem, H: StepHandler<S>>(
        &mut self,
        sys: &S,
        (t_prev, t): (f64, f64),
        y: &[f64],
        handler: &mut H,
    ) {
        let Some(p) = handler.sample_period_secs() else {
            return;
        };
        let index = |t: f64| (t / p + 1e-6).floor() as u64 + 1;
        let next = *self.next.get_or_insert_with(|| index(t_prev));
        if t + 1e-9 * p < next as f64 * p {
            return;
        }
        self.next = Some(index(t));
        let n = y.len() / 2;
        self.dy.resize(y.len(), 0.0);
        self.outputs.resize(sys.output_count(), 0.0);
        sys.rhs(t, y, &mut self.dy);
        handler.on_sample(sys, t, y, &self.dy[n..]);
        sys.outputs(y, &self.dy[n..], &mut self.outputs);
        handler.on_outputs(sys, t, &self.outputs);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x'' = -x`: the outputs are `[x, a]`.
    struct Unit;
    impl OdeSystem for Unit {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
            dydt[0] = y[1];
            dydt[1] = -y[0];
        }
        fn output_count(&self) -> usize {
            2
        }
        fn outputs(&self, y: &[f64], a: &[f64], out: &mut [f64]) {
            out[0] = y[0];
            out[1] = a[0];
        }
    }

    #[derive(Default)]
    struct Log {
        period: Option<f64>,
        steps: Vec<(f64, f64)>,
        samples: Vec<(f64, Vec<f64>, Vec<f64>)>,
        outputs: Vec<(f64, Vec<f64>)>,
    }
    impl StepHandler<Unit> for Log {
        fn on_step(&mut self, _: &Unit, t_prev: f64, t: f64, _: &[f64]) {
            self.steps.push((t_prev, t));
        }
        fn sample_period_secs(&self) -> Option<f64> {
            self.period
        }
        fn on_sample(&mut self, _: &Unit, t: f64, y: &[f64], a: &[f64]) {
            self.samples.push((t, y.to_vec(), a.to_vec()));
        }
        fn on_outputs(&mut self, _: &Unit, t: f64, o: &[f64]) {
            self.outputs.push((t, o.to_vec()));
        }
    }

    #[test]
    fn step_ends_sample_the_first_end_at_or_past_each_period() {
        let (mut s, mut log) = (StepEndSampler::default(), Log::default());
        log.period = Some(0.25);
        // Steps of 0.1 from 0: the ends at or past 0.25, 0.5, 0.75 are
        // 0.3, 0.5 (within 1e-9 p), 0.8; two periods in one step give one sample.
        let ends: [f64; 9] = [0.1, 0.2, 0.3, 0.4, 0.5 - 1e-12, 0.6, 0.7, 0.8, 1.3];
        let mut t_prev = 0.0;
        for &t in &ends {
            let y = [t.cos(), -t.sin()];
            s.after_step(&Unit, (t_prev, t), &y, &mut log);
            t_prev = t;
        }
        let times: Vec<f64> = log.samples.iter().map(|s| s.0).collect();
        assert_eq!(times, vec![0.3, 0.5 - 1e-12, 0.8, 1.3]);
        // The accelerations are the rhs' second half, the outputs from them.
        for ((t, y, a), (to, o)) in log.samples.iter().zip(&log.outputs) {
            assert_eq!(t, to);
            assert_eq!(a, &vec![-y[0]]);
            assert_eq!(o, &vec![y[0], -y[0]]);
        }
    }

    #[test]
    fn step_ends_restart_from_the_next_step_and_none_without_a_period() {
        let (mut s, mut log) = (StepEndSampler::default(), Log::default());
        s.after_step(&Unit, (0.0, 1.0), &[1.0, 0.0], &mut log);
        assert!(log.samples.is_empty());
        log.period = Some(1.0);
        // From a state at t = 5: the first sample time is 6.
        s.restart();
        s.after_step(&Unit, (5.0, 5.5), &[1.0, 0.0], &mut log);
        assert!(log.samples.is_empty());
        s.after_step(&Unit, (5.5, 6.0), &[1.0, 0.0], &mut log);
        assert_eq!(log.samples.len(), 1);
        assert_eq!(log.samples[0].0, 6.0);
    }

    #[test]
    fn pairs_and_options_forward_in_order() {
        let (mut a, mut b) = (Log::default(), Log::default());
        b.period = Some(0.5);
        {
            let mut pair = (&mut a, &mut b);
            assert_eq!(pair.sample_period_secs(), Some(0.5));
            pair.on_step(&Unit, 0.0, 1.0, &[0.0, 0.0]);
            pair.on_output_batch(&Unit, &[0.5, 1.0], &[1.0, 2.0, 3.0, 4.0]);
        }
        for log in [&a, &b] {
            assert_eq!(log.steps, vec![(0.0, 1.0)]);
            assert_eq!(log.outputs, vec![(0.5, vec![1.0, 2.0]), (1.0, vec![3.0, 4.0])]);
        }
        let mut none: Option<Log> = None;
        none.on_step(&Unit, 0.0, 1.0, &[0.0, 0.0]);
        assert_eq!(none.sample_period_secs(), None);
        let mut some = Some(Log::default());
        some.on_step(&Unit, 0.0, 1.0, &[0.0, 0.0]);
        assert_eq!(some.map(|l| l.steps.len()), Some(1));
    }
}
