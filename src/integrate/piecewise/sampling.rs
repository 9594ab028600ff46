//! Samples inside steps: at every multiple of the handler's period, the
//! state and accelerations (from `exp(A p)`), or the system's outputs alone
//! from per-regime output stacks `C exp(A j p)`; collected during a step
//! into preallocated buffers and handed to the handler after it.

use super::expm::Propagator;
use super::{PiecewiseExact, PiecewiseLinear, SampleKind};
use crate::integrate::StepHandler;
use nalgebra::DMatrix;

/// `C exp(A j p)` for `j = 0..=J` (`J` sample periods per substep) stacked
/// by `j` (block `j` is rows `j no .. (j + 1) no`), column-major over the
/// augmented state: the outputs at every sample time of a window are one
/// product with the window's base state, not one call per sample.
pub(super) struct OutputStack {
    pub(super) m: Vec<f64>,
    /// Column stride: `(J + 1) no` rounded up to 8.
    pub(super) stride: usize,
    /// `J + 1`.
    pub(super) blocks: usize,
    /// The `u` columns times `u`, valid while `gen` is the stepper's `u_gen`.
    pub(super) forced: Vec<f64>,
    pub(super) gen: u64,
    /// The outputs' constants `d`.
    pub(super) offset: Vec<f64>,
}

impl OutputStack {
    pub(super) fn empty() -> Self {
        OutputStack {
            m: Vec::new(),
            stride: 0,
            blocks: 0,
            forced: Vec::new(),
            gen: 0,
            offset: Vec::new(),
        }
    }

    /// Appends the outputs of blocks `from..to` (`no` each) from base `z`
    /// to `dst`: `M z + forced` over the rows up to block `to` only, in
    /// `scratch` (the stack's stride long), plus `d`.
    #[allow(clippy::too_many_arguments, reason = "disjoint buffers of the stepper")]
    pub(super) fn push(
        &mut self,
        prop: &Propagator,
        z: &[f64],
        (from, to): (usize, usize),
        no: usize,
        scratch: &mut [f64],
        dst: &mut Vec<f64>,
    ) {
        let (stride, rows) = (self.stride, prop.rows);
        if self.gen != prop.u_gen {
            (prop.kernel)(&self.m[stride * rows..], &z[rows..], &mut self.forced);
            self.gen = prop.u_gen;
        }
        let out = &mut scratch[..(to * no).next_multiple_of(8)];
        (prop.kernel_prefix)(&self.m[..stride * rows], stride, &z[..rows], out);
        for (o, f) in out[from * no..to * no]
            .chunks_exact(no)
            .zip(self.forced[from * no..].chunks_exact(no))
        {
            dst.extend(o.iter().zip(f).zip(&self.offset).map(|((o, f), d)| o + f + d));
        }
    }
}

/// States at the multiples of a sample period inside steps, collected
/// into preallocated buffers during a step (handed over by
/// [`PiecewiseExact::deliver_samples`]).
pub(super) struct Sampling {
    pub(super) period_secs: f64,
    pub(super) kind: SampleKind,
    /// Outputs per sample time (output sampling).
    pub(super) n_out: usize,
    /// Blocks of the regimes' output stacks: `J + 1`.
    pub(super) blocks: usize,
    /// `n_out` values per sample time (output sampling).
    pub(super) outputs: Vec<f64>,
    /// The outputs of one window's stack, padded to its stride (with
    /// state sampling: the outputs of one state).
    pub(super) o_stack: Vec<f64>,
    /// Index `k` of the next sample time `k p` to produce.
    pub(super) next: u64,
    pub(super) times: Vec<f64>,
    /// `2n` values per sample time.
    pub(super) states: Vec<f64>,
    /// `n` accelerations per sample time.
    pub(super) accels: Vec<f64>,
    /// One acceleration vector, padded.
    pub(super) a_tmp: Vec<f64>,
    /// The fallback's right-hand side.
    pub(super) dy: Vec<f64>,
    /// The chain's state (augmented).
    pub(super) z: Vec<f64>,
}

impl Sampling {
    /// Forgets the last step's samples.
    pub(super) fn clear(&mut self) {
        self.times.clear();
        self.states.clear();
        self.accels.clear();
        self.outputs.clear();
    }

    /// The next sample time in the window `(t0, t1]`, moving past it;
    /// `None` past `t1`. Times before the window, or with no room left (which
    /// the capacity set for the substep rules out; the buffers never grow),
    /// are passed over.
    pub(super) fn next_in(&mut self, t0: f64, t1: f64) -> Option<f64> {
        let eps = 1e-9 * self.period_secs;
        loop {
            let tk = self.next as f64 * self.period_secs;
            if tk > t1 + eps {
                return None;
            }
            self.next += 1;
            if tk > t0 + eps && self.times.len() < self.times.capacity() {
                return Some(tk);
            }
        }
    }
}

impl PiecewiseExact {
    /// `kind` (states or the system's outputs, `outputs` of them: its
    /// [`output_count`](crate::integrate::OdeSystem::output_count)) at every multiple of
    /// `period_secs` inside later steps (`None`: off). Steps still end where
    /// they did; what lies inside comes from the exact solution of each
    /// window (the sample-period propagator `exp(A p)`, or the output
    /// propagators `C exp(A j p)`, from the window start), so a fast
    /// sampler costs a product per sample, not a step. While on, the
    /// substep is rounded down to a multiple of the period, so full
    /// windows start on sample times. Regimes are rebuilt on a change.
    pub(super) fn set_sampling(&mut self, period_secs: Option<f64>, kind: SampleKind, outputs: usize) {
        let p = period_secs.filter(|p| p.is_finite() && *p > 0.0);
        if p == self.sampling.as_ref().map(|s| s.period_secs)
            && self
                .sampling
                .as_ref()
                .is_none_or(|s| s.kind == kind && s.n_out == outputs)
        {
            return;
        }
        self.cache.clear();
        self.regimes.clear();
        self.opts.substep_secs = self.base_substep;
        self.sampling = p.map(|p| {
            let per = (self.base_substep / p).floor();
            if per >= 1.0 {
                self.opts.substep_secs = per * p;
            }
            let cap = (self.opts.substep_secs / p).ceil() as usize + 2;
            let states = kind == SampleKind::States;
            // J + 1: the sample periods per substep, and j = 0.
            let blocks = (self.opts.substep_secs / p + 1e-6).floor() as usize + 1;
            Sampling {
                period_secs: p,
                kind,
                n_out: outputs,
                blocks,
                outputs: Vec::with_capacity(if states { 0 } else { cap * outputs }),
                o_stack: vec![
                    0.0;
                    if states {
                        outputs
                    } else {
                        (blocks * outputs).next_multiple_of(8)
                    }
                ],
                next: 0,
                times: Vec::with_capacity(cap),
                states: Vec::with_capacity(if states { cap * 2 * self.n } else { 0 }),
                accels: Vec::with_capacity(if states { cap * self.n } else { 0 }),
                a_tmp: vec![0.0; self.n.next_multiple_of(8)],
                dy: vec![0.0; 2 * self.n],
                z: vec![0.0; self.na],
            }
        });
        self.z_valid = false;
        self.start_valid = false;
    }

    /// Hands the samples of the last step to `handler`, in order: with
    /// states, each state and its accelerations, then the outputs from
    /// them; else the outputs of all the step's sample times at once.
    pub(super) fn deliver_samples<S: PiecewiseLinear, H: StepHandler<S>>(&mut self, sys: &S, handler: &mut H) {
        let n = self.n;
        let Some(sp) = self.sampling.as_mut() else {
            return;
        };
        match sp.kind {
            SampleKind::States => {
                let out = &mut sp.o_stack[..sp.n_out];
                let states = sp.states.chunks_exact(2 * n).zip(sp.accels.chunks_exact(n));
                for (&t, (y, a)) in sp.times.iter().zip(states) {
                    handler.on_sample(sys, t, y, a);
                    sys.outputs(y, a, out);
                    handler.on_outputs(sys, t, out);
                }
            }
            SampleKind::Outputs if !sp.times.is_empty() => handler.on_output_batch(sys, &sp.times, &sp.outputs),
            SampleKind::Outputs => {}
        }
    }

    /// The output propagators of regime `key` (`C exp(A j p)`, `j = 0..=J`,
    /// and the constants `d`): `C = [Cs, 0, 0] + Ca A_v` over the augmented
    /// state; `e_p` is `exp(A p)` (top block row, column-major, the levels'
    /// stride), unused when the period exceeds the substep (then `J = 0`).
    pub(super) fn output_propagators<S: PiecewiseLinear>(
        &self,
        sys: &S,
        key: u128,
        a: &DMatrix<f64>,
        e_p: Option<&Vec<f64>>,
    ) -> OutputStack {
        let (n, na, rows, stride) = (self.n, self.na, self.rows, self.stride);
        let sp = self.sampling.as_ref().expect("output sampling");
        let no = sp.n_out;
        let (mut cs, mut ca, mut d) = (vec![0.0; no * 2 * n], vec![0.0; no * n], vec![0.0; no]);
        sys.regime_outputs(key, &mut cs, &mut ca, &mut d);
        // C column-major, its column stride `no` rounded up to 8 (the kernel's).
        let cst = no.next_multiple_of(8);
        let mut c = vec![0.0; cst * na];
        for o in 0..no {
            for j in 0..2 * n {
                c[j * cst + o] = cs[o * 2 * n + j];
            }
            for k in 0..n {
                let w = ca[o * n + k];
                if w != 0.0 {
                    for j in 0..na {
                        c[j * cst + o] += w * a[(n + k, j)];
                    }
                }
            }
        }
        let blocks = sp.blocks;
        let os = sp.o_stack.len();
        let mut m = vec![0.0; os * na];
        let put = |m: &mut [f64], b: usize, c: &[f64]| {
            for (col, src) in m.chunks_exact_mut(os).zip(c.chunks_exact(cst)) {
                col[b * no..(b + 1) * no].copy_from_slice(&src[..no]);
            }
        };
        put(&mut m, 0, &c);
        if let (Some(e_p), true) = (e_p, blocks > 1) {
            // exp(A p) = [[E, F], [0, I]], and
            // [C1, C2] [[E, F], [0, I]] = [C1 E, C1 F + C2]: column `k` of the
            // product is C1 times column `k` of [E, F] (plus C2's own).
            let mut next = vec![0.0; cst * na];
            for b in 1..blocks {
                for (k, oc) in next.chunks_exact_mut(cst).enumerate() {
                    (self.kernel)(&c[..cst * rows], &e_p[k * stride..k * stride + rows], oc);
                }
                for (o, c2) in next[cst * rows..].iter_mut().zip(&c[cst * rows..]) {
                    *o += c2;
                }
                std::mem::swap(&mut c, &mut next);
                put(&mut m, b, &c);
            }
        }
        OutputStack {
            m,
            stride: os,
            blocks,
            forced: vec![0.0; os],
            gen: 0,
            offset: d,
        }
    }

    /// With sampling on: the states at the sample times in the window
    /// `(t0, t1]` accepted in the current regime (`z` at its start, `z_end`
    /// at its end), after those of earlier windows.
    pub(super) fn emit_samples(&mut self, t0: f64, t1: f64) {
        let prop = self.propagator();
        let Some(sp) = self.sampling.as_mut() else {
            return;
        };
        if sp.kind == SampleKind::Outputs {
            return self.emit_outputs(t0, t1);
        }
        let (p, n) = (sp.period_secs, self.n);
        let eps = 1e-9 * p;
        let s_level = self.opts.levels + 1;
        let regime = &mut self.regimes[self.cur];
        let mut first = true;
        while let Some(tk) = sp.next_in(t0, t1) {
            let state: &[f64] = if tk >= t1 - eps {
                &self.z_end
            } else {
                if first {
                    let dt = tk - t0;
                    if (dt - p).abs() <= eps {
                        prop.apply_level(regime, s_level, &self.z, &mut sp.z, &mut self.z_tmp);
                    } else {
                        self.pstats.off_grid_samples += 1;
                        prop.run(
                            regime,
                            dt,
                            &self.z,
                            &mut sp.z,
                            &mut self.z_tmp,
                            &mut self.z_tay,
                            &mut self.pstats.matvecs,
                        );
                    }
                    first = false;
                } else {
                    prop.apply_level_in_place(regime, s_level, &mut sp.z, &mut self.z_tmp);
                }
                &sp.z
            };
            regime
                .accel
                .apply(self.kernel, self.rows, self.u_gen, state, &mut sp.a_tmp);
            sp.times.push(tk);
            sp.states.extend_from_slice(&state[..2 * n]);
            sp.accels.extend_from_slice(&sp.a_tmp[..n]);
            self.pstats.samples += 1;
        }
    }

    /// [`emit_samples`](Self::emit_samples) for output sampling: the
    /// outputs at the window's sample times are `C exp(A j p) z_b + d`, all
    /// from one product of the output stack with a base state `z_b`: the
    /// window start when it is on the sample grid (`j` from 1), else the
    /// state propagated to the first sample (`j` from 0). No state is formed
    /// per sample.
    pub(super) fn emit_outputs(&mut self, t0: f64, t1: f64) {
        let prop = self.propagator();
        let Some(sp) = self.sampling.as_mut() else {
            return;
        };
        let p = sp.period_secs;
        let eps = 1e-9 * p;
        let regime = &mut self.regimes[self.cur];
        let no = sp.n_out;
        let first = sp.times.len();
        while let Some(tk) = sp.next_in(t0, t1) {
            sp.times.push(tk);
        }
        // A sample at the window's end is the end state's (as the state
        // sampler has it), the others come from the base.
        let at_end = sp.times.len() > first && sp.times[sp.times.len() - 1] >= t1 - eps;
        let inner = sp.times.len() - usize::from(at_end);
        let mut k = first;
        while k < inner {
            let tk = sp.times[k];
            // Base and the block of its first sample.
            let (base_is_z, j0) = if k == first && regime.outputs.blocks > 1 && ((tk - t0) - p).abs() <= eps {
                (true, 1)
            } else {
                // Off the grid (or, by rounding, past the stored blocks):
                // propagate to this sample, the base from here.
                if k == first {
                    self.pstats.off_grid_samples += 1;
                }
                prop.run(
                    regime,
                    tk - t0,
                    &self.z,
                    &mut sp.z,
                    &mut self.z_tmp,
                    &mut self.z_tay,
                    &mut self.pstats.matvecs,
                );
                (false, 0)
            };
            let count = (inner - k).min(regime.outputs.blocks - j0);
            let base = if base_is_z { &self.z } else { &sp.z };
            let blocks = (j0, j0 + count);
            regime
                .outputs
                .push(&prop, base, blocks, no, &mut sp.o_stack, &mut sp.outputs);
            self.pstats.samples += count as u64;
            k += count;
        }
        if at_end {
            regime
                .outputs
                .push(&prop, &self.z_end, (0, 1), no, &mut sp.o_stack, &mut sp.outputs);
            self.pstats.samples += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{run, Oscillator, Recorder};
    use super::super::PiecewiseOptions;
    use super::*;
    use crate::integrate::OdeSystem;

    const P: f64 = 1.0 / 51_200.0;

    fn forced() -> Oscillator {
        Oscillator::forced(500.0, 4.0e3, 2.0 * std::f64::consts::PI * 7.0, 11.0)
    }

    #[test]
    fn next_in_walks_the_grid_inside_a_window_once() {
        let sys = forced();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        st.set_sampling(Some(0.1), SampleKind::States, 2);
        let sp = st.sampling.as_mut().expect("on");
        sp.next = 1;
        let mut got = Vec::new();
        while let Some(t) = sp.next_in(0.05, 0.35) {
            got.push(t);
            sp.times.push(t);
        }
        assert_eq!(got, vec![0.1, 0.2, 0.30000000000000004]);
        // The window's end counts (to 1e-9 p), the start does not.
        sp.times.clear();
        assert_eq!(sp.next_in(0.3, 0.4 - 1e-12), Some(0.4));
        assert_eq!(sp.next_in(0.4, 0.45), None);
    }

    #[test]
    fn substep_is_rounded_to_whole_periods_while_sampling() {
        let sys = forced();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        st.set_sampling(Some(P), SampleKind::Outputs, 2);
        // 100 us holds 5.12 periods: 5 of them.
        assert_eq!(st.opts.substep_secs, 5.0 * P);
        assert_eq!(st.sampling.as_ref().map(|s| s.blocks), Some(6));
        st.set_sampling(None, SampleKind::Outputs, 2);
        assert_eq!(st.opts.substep_secs, 1e-4);
    }

    #[test]
    fn samples_are_the_exact_solution_at_every_period() {
        let mut sys = forced();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        let mut rec = Recorder {
            period: Some(P),
            states: true,
            ..Default::default()
        };
        run(&mut st, &mut sys, 2e-3, &mut rec);
        let want_n = (2e-3 / P + 1e-6).floor() as usize;
        assert_eq!(rec.samples.len(), want_n);
        let scale = rec.samples.iter().map(|s| s.1.abs()).fold(0.0, f64::max);
        for (k, &(t, x, _, a)) in rec.samples.iter().enumerate() {
            assert_eq!(t, (k + 1) as f64 * P);
            let err = (x - sys.forced_x(t)).abs() / scale;
            assert!(err < 1e-9, "t {t}: {x} vs {} ({err:.1e})", sys.forced_x(t));
            // a is the right-hand side there.
            let mut dy = [0.0; 2];
            sys.rhs(t, &[x, rec.samples[k].2], &mut dy);
            assert!((a - dy[1]).abs() <= 1e-9 * dy[1].abs().max(sys.w_sq * scale));
        }
        // Each state's outputs follow it.
        for (s, o) in rec.samples.iter().zip(&rec.outputs) {
            assert_eq!((o.0, o.1), (s.0, [s.1, s.3]));
        }
    }

    #[test]
    fn output_stacks_equal_the_outputs_of_the_states() {
        // C exp(A j p) z from one product per window, against C applied to
        // each state the state sampler forms: the same numbers to rounding.
        let mut sys = forced();
        let (mut by_state, mut by_stack) = (
            Recorder {
                period: Some(P),
                states: true,
                ..Default::default()
            },
            Recorder {
                period: Some(P),
                ..Default::default()
            },
        );
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        run(&mut st, &mut sys, 3e-3, &mut by_state);
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        run(&mut st, &mut sys, 3e-3, &mut by_stack);
        assert!(by_stack.samples.is_empty());
        assert_eq!(by_stack.outputs.len(), by_state.outputs.len());
        let scale = |i: usize| by_state.outputs.iter().map(|o| o.1[i].abs()).fold(0.0, f64::max);
        let (sx, sa) = (scale(0), scale(1));
        for (a, b) in by_state.outputs.iter().zip(&by_stack.outputs) {
            assert_eq!(a.0, b.0);
            assert!((a.1[0] - b.1[0]).abs() <= 1e-12 * sx, "{a:?} vs {b:?}");
            assert!((a.1[1] - b.1[1]).abs() <= 1e-12 * sa, "{a:?} vs {b:?}");
        }
        assert_eq!(st.pstats.samples as usize, by_stack.outputs.len());
    }
}
