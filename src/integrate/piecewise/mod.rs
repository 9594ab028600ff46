//! Exact integration of a piecewise-linear mechanical system.
//!
//! With the exact contact law, frozen mesh stiffness and every clearance
//! bearing either open or clearance-free, the gearbox is linear between
//! events: `M x'' + C x' + K_r x = c_r + F(t)`, where the regime `r` (which
//! flanks touch, which stiffness level each mesh has) fixes `K_r` and `c_r`,
//! and `F(t)` is a constant plus sinusoids of the carrier angle (gravity,
//! aerodynamic harmonics). Appending the forcing as states,
//! `z = [x, v, sin(m phi), cos(m phi)..., u]` with `u` the constant force,
//! makes the system autonomous, `z' = A_r z`, solved exactly by
//! `z(t + s) = exp(A_r s) z(t)`. Per regime the stepper precomputes
//! `exp(A_r h / 2^k)`, `k = 0..L`, by squaring from a tiny Taylor step; a
//! step of any length is then a few matrix-vector products, with no
//! truncation error and no stability limit, so the 2.8 kHz mesh modes cost
//! nothing to resolve. Regime changes (state events) are detected at the
//! end of every substep and located by bisection on the exact solution.
//! Where the system is not piecewise linear (smoothed contact, a clearance
//! bearing in contact), the stepper hands over to an embedded DOPRI5.
//!
//! One job per file: this one is the stepper (its state and the step
//! loop); `system` what it asks of a system; `options` its settings and
//! counters; `kernels` the matrix-vector products (AVX2 and portable);
//! `expm` the exponential and propagation; `regime` the regime cache;
//! `guards` the guards and root finding of events; `sampling` the samples
//! and output stacks inside steps; `fallback` the DOPRI5 hand-over;
//! `handoff` the copy that learns regimes on another thread and what this
//! one adopts from it.

mod expm;
mod fallback;
mod guards;
mod handoff;
mod kernels;
mod options;
mod regime;
mod sampling;
mod system;
#[cfg(test)]
mod testing;

pub use guards::{first_dip, Guard};
pub use options::{PiecewiseOptions, PiecewiseStatistics, SampleKind};
pub use system::{Harmonic, HarmonicForcing, PiecewiseLinear};

use super::{clip_step, Dopri5, IntegrateError, Statistics, StepHandler, Stepper, StopReason};
use expm::{ExpWork, Propagator};
use kernels::{select_kernel, MatVec, MatVec2, MatVecPrefix};
use regime::{lower_stride, mass_inputs, padded_probe, KeyMap, Regime};
use sampling::Sampling;

pub struct PiecewiseExact {
    opts: PiecewiseOptions,
    n: usize,
    /// Rows propagated: `2n + 2H`.
    rows: usize,
    /// Column stride of the stored matrices: `rows` rounded up to 8.
    stride: usize,
    /// Augmented size `2n + 2H + n`.
    na: usize,
    t: f64,
    y: Vec<f64>,
    z: Vec<f64>,
    z_tmp: Vec<f64>,
    z_lo: Vec<f64>,
    z_end: Vec<f64>,
    z_tay: Vec<f64>,
    /// Regimes built so far, found by key through `cache`; `cur` is the
    /// one of `key` (looked up once per regime change, not per window).
    regimes: Vec<Regime>,
    cache: KeyMap,
    cur: usize,
    /// Bumped whenever the constant force `u` changes.
    u_gen: u64,
    forcing: HarmonicForcing,
    fallback: Dopri5,
    stats: Statistics,
    pstats: PiecewiseStatistics,
    k_scratch: Vec<f64>,
    c_scratch: Vec<f64>,
    /// A regime's inputs, to check a kept one (grown once).
    inputs_scratch: Vec<f64>,
    /// Column-major matrix-vector products (one and two vectors), chosen
    /// once for this CPU.
    kernel: MatVec,
    kernel2: MatVec2,
    kernel_prefix: MatVecPrefix,
    /// `z` holds the state (and `key` its regime) between steps.
    z_valid: bool,
    key: Option<u128>,
    /// The system's parts are frozen for the current stretch between breakpoints.
    segment_ready: bool,
    /// Next breakpoint after `t`, cached (NaN: unknown).
    next_bp: f64,
    /// Probe rows `m` and their padded stride.
    m: usize,
    m_stride: usize,
    /// The probe `P`, column-major with stride `m_stride`.
    probe: Vec<f64>,
    /// `M^-1` and `M^-1 C` as the system gave them: shared by every regime.
    mass_inputs: Vec<f64>,
    /// Deflections, their rates and accelerations at a window's start (0)
    /// and end (1); `start_valid` says the start is current.
    d0: Vec<f64>,
    dv0: Vec<f64>,
    da0: Vec<f64>,
    d1: Vec<f64>,
    dv1: Vec<f64>,
    da1: Vec<f64>,
    start_valid: bool,
    guards: Vec<Guard>,
    /// `(g, g', g'')` of every guard at the window's start and end.
    jets0: Vec<[f64; 3]>,
    jets1: Vec<[f64; 3]>,
    /// Guards the quick test of a window could not clear.
    flagged: Vec<usize>,
    /// Every guard was still positive at the end of the last window (so
    /// the selection holds for the next one).
    guards_hold: bool,
    omega_bound: f64,
    /// The substep asked for; `opts.substep_secs` is it rounded down to a
    /// multiple of the sample period while sampling.
    base_substep: f64,
    sampling: Option<Sampling>,
    exp_work: ExpWork,
}

impl PiecewiseExact {
    pub fn new<S: PiecewiseLinear>(sys: &S, opts: PiecewiseOptions, fallback: Dopri5, t0: f64, y0: &[f64]) -> Self {
        let opts_substep = opts.substep_secs;
        let n = sys.dofs();
        let h = sys.forcing().harmonics.len();
        let rows = 2 * n + 2 * h;
        let na = rows + n;
        let stride = rows.next_multiple_of(8);
        let m = sys.probe_rows();
        let m_stride = m.next_multiple_of(8).max(8);
        let probe = padded_probe(sys, m_stride);
        PiecewiseExact {
            opts,
            n,
            rows,
            stride,
            na,
            t: t0,
            y: y0.to_vec(),
            z: vec![0.0; na],
            // Room for `Propagator::a_times`' padded product too.
            z_tmp: vec![0.0; na.max(stride).max(n + lower_stride(n, rows))],
            z_tay: vec![0.0; stride.max(n + lower_stride(n, rows))],
            z_lo: vec![0.0; na],
            z_end: vec![0.0; na],
            regimes: Vec::new(),
            cache: KeyMap::default(),
            cur: 0,
            u_gen: 1,
            forcing: sys.forcing().clone(),
            fallback,
            stats: Statistics::default(),
            pstats: PiecewiseStatistics::default(),
            k_scratch: vec![0.0; n * n],
            c_scratch: vec![0.0; n],
            inputs_scratch: Vec::new(),
            kernel: select_kernel().0,
            kernel2: select_kernel().1,
            kernel_prefix: select_kernel().2,
            z_valid: false,
            key: None,
            segment_ready: false,
            next_bp: f64::NAN,
            m,
            m_stride,
            probe,
            mass_inputs: mass_inputs(sys),
            d0: vec![0.0; m_stride],
            dv0: vec![0.0; m_stride],
            da0: vec![0.0; m_stride],
            d1: vec![0.0; m_stride],
            dv1: vec![0.0; m_stride],
            da1: vec![0.0; m_stride],
            start_valid: false,
            guards: Vec::with_capacity(m),
            jets0: Vec::with_capacity(m),
            jets1: Vec::with_capacity(m),
            flagged: Vec::with_capacity(m),
            guards_hold: false,
            omega_bound: sys.frequency_bound_rad_per_s().max(1.0),
            base_substep: opts_substep,
            sampling: None,
            exp_work: ExpWork::new(rows, stride, na),
        }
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
    pub fn piecewise_stats(&self) -> &PiecewiseStatistics {
        &self.pstats
    }
    /// Zeroes the counters (the regime cache stays).
    pub fn reset_statistics(&mut self) {
        self.stats = Statistics::default();
        self.pstats = self.pstats.restarted();
    }

    /// Replaces the state (what is cached of the old one is dropped).
    pub fn reset_state(&mut self, t: f64, y: &[f64]) {
        self.t = t;
        self.y.copy_from_slice(y);
        self.z_valid = false;
        self.segment_ready = false;
        self.next_bp = f64::NAN;
    }

    /// The system's loads changed: pick up the new forcing; regimes built
    /// with other harmonics are dropped.
    fn pick_up_forcing<S: PiecewiseLinear>(&mut self, sys: &S) {
        let f = sys.forcing();
        assert_eq!(
            f.harmonics.len(),
            self.forcing.harmonics.len(),
            "harmonic count is fixed per system"
        );
        if !f.same_harmonics(&self.forcing) {
            self.cache.clear();
            self.regimes.clear();
        }
        self.forcing = f.clone();
        self.fallback.drop_derivative();
        // New constant force: reload `z` (and `u`) at the next step.
        self.z_valid = false;
    }

    /// Loads `z` from `(t, y)` with the constant force of the current regime.
    fn load_z(&mut self, t: f64) {
        let n = self.n;
        self.z[..2 * n].copy_from_slice(&self.y);
        let phi = self.forcing.phase_rate_rad_per_s * t + self.forcing.phase0_rad;
        for (hi, h) in self.forcing.harmonics.iter().enumerate() {
            let (s, c) = (h.multiple * phi).sin_cos();
            self.z[2 * n + 2 * hi] = s;
            self.z[2 * n + 2 * hi + 1] = c;
        }
        self.set_u();
        self.z_valid = true;
    }

    /// The constant force of the current regime into `z`.
    fn set_u(&mut self) {
        let c = &self.regimes[self.cur].c;
        let rows = self.rows;
        let mut changed = false;
        let u_new = self.forcing.constant.iter().zip(c).map(|(k, c)| k + c);
        for (z, u) in self.z[rows..rows + self.n].iter_mut().zip(u_new) {
            changed |= *z != u;
            *z = u;
        }
        // Cached forced responses stay valid while `u` is unchanged.
        if changed {
            self.u_gen += 1;
        }
    }

    /// `z_end = exp(A s) src` for `0 < s <= substep` in regime `key`, with
    /// `src` = `z` or `z_lo`: the binary digits of `s / substep` pick the
    /// precomputed powers; what is left below the finest one is an Euler step.
    fn propagator(&self) -> Propagator {
        Propagator {
            kernel: self.kernel,
            kernel_prefix: self.kernel_prefix,
            u_gen: self.u_gen,
            n: self.n,
            rows: self.rows,
            stride: self.stride,
            lower_stride: lower_stride(self.n, self.rows),
            substep_secs: self.opts.substep_secs,
            levels: self.opts.levels,
        }
    }

    fn propagate(&mut self, s: f64, src_is_z: bool) {
        let src = if src_is_z { &self.z } else { &self.z_lo };
        self.pstats.propagations += 1;
        let p = self.propagator();
        p.run(
            &mut self.regimes[self.cur],
            s,
            src,
            &mut self.z_end,
            &mut self.z_tmp,
            &mut self.z_tay,
            &mut self.pstats.matvecs,
        );
    }

    /// One step towards `t_stop`, never past it nor past a breakpoint,
    /// collecting the samples inside it (see [`Stepper::step`]).
    fn advance<S: PiecewiseLinear>(&mut self, sys: &mut S, t_stop: f64) -> Result<StopReason, IntegrateError> {
        if t_stop < self.t {
            return Err(IntegrateError::StopTimeBehind {
                t_secs: self.t,
                stop_secs: t_stop,
            });
        }
        if let Some(sp) = self.sampling.as_mut() {
            sp.clear();
            // The first sample time after `t` (one at `t` was the last step's end).
            sp.next = (self.t / sp.period_secs + 1e-6).floor() as u64 + 1;
        }
        if t_stop == self.t {
            return Ok(StopReason::StopTimeReached);
        }
        // Substeps on a fixed grid of multiples of `substep` (so ticks and
        // full substeps coincide after a breakpoint), cut at breakpoints.
        let h = self.opts.substep_secs;
        let mut grid = ((self.t / h).floor() + 1.0) * h;
        if grid - self.t < 1e-3 * h {
            grid += h;
        }
        // Not ahead of `t`, or NaN (not known yet): find the next one.
        if self.next_bp.partial_cmp(&self.t) != Some(std::cmp::Ordering::Greater) {
            self.next_bp = sys.next_breakpoint(self.t);
        }
        let (end, on_bp) = clip_step(self.t, grid - self.t, t_stop, self.next_bp);
        if !self.segment_ready {
            // Entering a new stretch between breakpoints: freeze its parts.
            sys.prepare_interval(self.t, end);
            self.segment_ready = true;
        }
        let n = self.n;
        let mut key = match self.key {
            Some(k) if self.z_valid => k,
            _ => match sys.regime(&self.y[..n]) {
                Some(k) => {
                    self.ensure_regime(sys, k);
                    self.load_z(self.t);
                    self.key = Some(k);
                    self.start_valid = false;
                    k
                }
                None => return self.fallback_to(sys, end, on_bp, t_stop),
            },
        };
        // The shortest window the guard check refines to.
        let min_window = self.opts.substep_secs / (1u64 << self.opts.event_bisections) as f64;
        let tol_t = self.opts.event_tolerance_secs;
        let mut t = self.t;
        let mut events = 0;
        while end - t > 0.0 {
            if !self.start_valid && self.opts.watch_guards {
                self.measure_start(sys, key);
            }
            // Propagate over a window and shorten it until it is clean (no
            // guard can reach zero inside) or ends just past a regime change.
            let mut span = end - t;
            let mut split = false;
            let mut tries = 0;
            let changed = loop {
                tries += 1;
                self.propagate(span, true);
                if !self.opts.watch_guards {
                    let changed = self.regime_at_end(sys) != Some(key);
                    if changed {
                        span = self.bisect_event(sys, key, span);
                    }
                    break changed;
                }
                let changed = self.measure_end(sys) != Some(key);
                let (dip, cross) = self.scan_guards(span);
                // A possible dip before any crossing: look closer there.
                if let Some(d) = dip.filter(|&d| d < cross.unwrap_or(f64::INFINITY)) {
                    if span > min_window && tries < 64 {
                        self.pstats.window_splits += 1;
                        split = true;
                        span = d.max(min_window);
                        continue;
                    }
                    self.pstats.unresolved_dips += 1;
                }
                match cross {
                    // Aim just past the first crossing until the window ends
                    // within `tol_t` of it.
                    Some(r) if span - r > tol_t && tries < 64 => {
                        self.pstats.aims += 1;
                        span = (r + 0.5 * tol_t).min(span)
                    }
                    // The window ends just past a crossing: an event, or a
                    // guard change that left the regime as it was.
                    Some(_) => break changed,
                    None if changed => {
                        // A change no guard saw (guards cover the regime, so
                        // this is a safety net): bisection.
                        span = self.bisect_event(sys, key, span);
                        break true;
                    }
                    None => break false,
                }
            };
            self.emit_samples(t, t + span);
            if !changed {
                // A clean window: its end is the next window's start.
                std::mem::swap(&mut self.z, &mut self.z_end);
                std::mem::swap(&mut self.d0, &mut self.d1);
                std::mem::swap(&mut self.dv0, &mut self.dv1);
                std::mem::swap(&mut self.da0, &mut self.da1);
                std::mem::swap(&mut self.jets0, &mut self.jets1);
                if self.opts.watch_guards && !self.guards_hold {
                    self.select_guards(sys, key);
                }
                t += span;
                continue;
            }
            if events >= self.opts.max_events_per_step {
                // Chatter: the rest of the step goes to DOPRI5.
                self.pstats.event_cap_fallbacks += 1;
                self.y.copy_from_slice(&self.z[..2 * n]);
                self.t = t;
                return self.fallback_to(sys, end, on_bp, t_stop);
            }
            if split {
                self.pstats.hidden_events += 1;
            }
            // `z_end` is just past the change, `span` after `t`.
            std::mem::swap(&mut self.z, &mut self.z_end);
            t += span;
            events += 1;
            self.pstats.events_located += 1;
            self.start_valid = false;
            match sys.regime(&self.z[..n]) {
                Some(k) => {
                    key = k;
                    self.key = Some(k);
                    self.ensure_regime(sys, key);
                    self.set_u();
                }
                None => {
                    // Not linear from here: DOPRI5 for the rest of the step.
                    self.y.copy_from_slice(&self.z[..2 * n]);
                    self.t = t;
                    return self.fallback_to(sys, end, on_bp, t_stop);
                }
            }
        }
        self.y.copy_from_slice(&self.z[..2 * n]);
        if !self.y.iter().all(|v| v.is_finite()) {
            return Err(IntegrateError::NonFinite { t_secs: self.t });
        }
        self.stats.record_step(end - self.t);
        self.t = end;
        if on_bp {
            self.stats.breakpoint_landings += 1;
            self.segment_ready = false;
            // The stiffness pattern changes here: the regime is read afresh.
            self.z_valid = false;
            self.start_valid = false;
            self.next_bp = sys.next_breakpoint(end);
        }
        Ok(if end >= t_stop {
            StopReason::StopTimeReached
        } else {
            StopReason::InternalStep
        })
    }
}

/// The exact stepper for any piecewise-linear system; samples go to the
/// handler after each step, in order: the states and accelerations
/// ([`StepHandler::on_sample`]) and the outputs from them when the handler
/// wants states, else the outputs alone from the output stacks
/// ([`StepHandler::on_output_batch`]).
impl<S: PiecewiseLinear> Stepper<S> for PiecewiseExact {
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
        self.reset_state(t, y);
    }
    fn invalidate(&mut self, sys: &S) {
        self.pick_up_forcing(sys);
    }
    fn rebuild(&mut self, sys: &S) {
        self.rebuild_for(sys);
    }
    fn step<H: StepHandler<S>>(
        &mut self,
        sys: &mut S,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError> {
        let kind = if handler.sample_states() {
            SampleKind::States
        } else {
            SampleKind::Outputs
        };
        self.set_sampling(handler.sample_period_secs(), kind, sys.output_count());
        let t_prev = self.t;
        let reason = self.advance(sys, t_stop)?;
        handler.on_step(sys, t_prev, self.t, &self.y);
        self.deliver_samples(sys, handler);
        Ok(reason)
    }
}

#[cfg(test)]
mod tests {
    use super::testing::{run, Oscillator, Recorder};
    use super::*;

    #[test]
    fn free_motion_is_the_closed_form_over_many_steps() {
        // 20 ms at 500 Hz under a constant force, stopped at odd times: no
        // stability limit. Measured: an error growing about linearly, 4e-11
        // relative at 1 ms and 1e-10 at 9 ms (about 1e-8 per second, well
        // above the exponential's truncation estimate: not explained yet;
        // the model-level accuracy bounds are tests/exact.rs'), so 1e-9.
        let mut sys = Oscillator::free(500.0, 5.0e3);
        let y0 = [2e-3, -3.0];
        let mut st = sys.stepper(PiecewiseOptions::default(), &y0);
        let w = sys.w_sq.sqrt();
        let mut rec = Recorder::default();
        for k in 1..=37 {
            let t = k as f64 * 20e-3 / 37.0;
            run(&mut st, &mut sys, t, &mut rec);
            let (x, v) = sys.free_x((y0[0], y0[1]), t);
            let (ex, ev) = ((st.y()[0] - x).abs() / 2e-3, (st.y()[1] - v).abs() / (2e-3 * w));
            assert!(ex < 1e-9 && ev < 1e-9, "t {t}: {:?} vs ({x}, {v})", st.y());
        }
        // Whole substeps plus the cuts at the stop times.
        assert!(
            st.stats().accepted_steps >= 200 && st.stats().accepted_steps <= 240,
            "{:?}",
            st.stats()
        );
        assert_eq!(st.piecewise_stats().regimes_built, 1);
    }

    #[test]
    fn the_handler_sees_every_step_end_to_end_and_samples_inside() {
        let mut sys = Oscillator::forced(500.0, 1.0e3, 100.0, 3.0);
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        let p = 1.0 / 25_600.0;
        let mut rec = Recorder {
            period: Some(p),
            states: true,
            ..Default::default()
        };
        run(&mut st, &mut sys, 1e-3, &mut rec);
        assert_eq!(rec.steps.first().map(|s| s.0), Some(0.0));
        assert_eq!(rec.steps.last().map(|s| s.1), Some(1e-3));
        for pair in rec.steps.windows(2) {
            assert_eq!(pair[0].1, pair[1].0);
        }
        // 25.6 samples per ms: 25, each inside a step it was reported after.
        assert_eq!(rec.samples.len(), 25);
        assert_eq!(rec.samples.len(), rec.outputs.len());
        // The substep is two periods (100 us rounded down to whole periods).
        assert_eq!(st.opts.substep_secs, 2.0 * p);
        // Without a period, nothing is sampled (and the substep is back).
        let mut quiet = Recorder::default();
        run(&mut st, &mut sys, 2e-3, &mut quiet);
        assert!(quiet.samples.is_empty() && quiet.outputs.is_empty());
        assert_eq!(st.opts.substep_secs, 1e-4);
    }

    #[test]
    fn a_bounce_off_the_stop_conserves_energy() {
        // Elastic stop (1 kHz in contact), no damping: the energy
        // x'^2 + w^2 x^2 + k_c <x - gap>^2 is the same before and after each
        // contact, the events located to 0.1 ns (a penetration error of
        // 1e-10 m, 1e-11 of the energy).
        let mut sys = Oscillator::free(500.0, 0.0);
        sys.k_c = 3.0 * sys.w_sq;
        sys.gap_m = 0.9e-3;
        let (w_sq, k_c, gap) = (sys.w_sq, sys.k_c, sys.gap_m);
        let energy = |y: &[f64]| {
            let pen = (y[0] - gap).max(0.0);
            y[1] * y[1] + w_sq * y[0] * y[0] + k_c * pen * pen
        };
        let y0 = [-1e-3, 0.0];
        let e0 = energy(&y0);
        let mut st = sys.stepper(PiecewiseOptions::default(), &y0);
        let mut rec = Recorder::default();
        run(&mut st, &mut sys, 5e-3, &mut rec);
        let p = st.piecewise_stats();
        assert!(p.events_located >= 4 && p.fallback_steps == 0, "{p:?}");
        let drift = (energy(st.y()) - e0).abs() / e0;
        assert!(drift < 1e-6, "energy drift {drift:.1e}");
    }
}
