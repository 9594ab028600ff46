//! A small piecewise-linear system for the unit tests of this folder, with
//! closed forms: `x'' = -w^2 x - k_c <x - gap> + f + s sin(m W t)`, unit
//! mass, outputs `[x, a]`.

use super::{Guard, Harmonic, HarmonicForcing, PiecewiseExact, PiecewiseLinear, PiecewiseOptions};
use crate::integrate::{Dopri5, Dopri5Options, OdeSystem, StepHandler, Stepper};

pub(super) struct Oscillator {
    pub w_sq: f64,
    /// Stop stiffness (0: none) and where it starts.
    pub k_c: f64,
    pub gap_m: f64,
    /// No regime anywhere: the stepper falls back to DOPRI5 throughout.
    pub nonlinear: bool,
    pub forcing: HarmonicForcing,
}

impl Oscillator {
    /// Free, at `f` Hz, with a constant force `force` (no stop).
    pub fn free(f_hz: f64, force: f64) -> Self {
        Oscillator {
            w_sq: (std::f64::consts::TAU * f_hz).powi(2),
            k_c: 0.0,
            gap_m: f64::INFINITY,
            nonlinear: false,
            forcing: HarmonicForcing {
                constant: vec![force],
                ..Default::default()
            },
        }
    }

    /// With a harmonic force `amp sin(multiple rate t)`.
    pub fn forced(f_hz: f64, amp: f64, rate: f64, multiple: f64) -> Self {
        let mut o = Self::free(f_hz, 0.0);
        o.forcing.phase_rate_rad_per_s = rate;
        o.forcing.harmonics = vec![Harmonic {
            multiple,
            sin: vec![amp],
            cos: vec![0.0],
        }];
        o
    }

    /// `x(t)` of the free system with constant force from `(x0, v0)`.
    pub fn free_x(&self, (x0, v0): (f64, f64), t: f64) -> (f64, f64) {
        let w = self.w_sq.sqrt();
        let xs = self.forcing.constant[0] / self.w_sq;
        let (s, c) = (w * t).sin_cos();
        (xs + (x0 - xs) * c + v0 / w * s, -(x0 - xs) * w * s + v0 * c)
    }

    /// `x(t)` of the harmonically forced system (from rest at 0).
    pub fn forced_x(&self, t: f64) -> f64 {
        let w = self.w_sq.sqrt();
        let h = &self.forcing.harmonics[0];
        let wf = h.multiple * self.forcing.phase_rate_rad_per_s;
        let k = h.sin[0] / (self.w_sq - wf * wf);
        k * (wf * t).sin() - k * wf / w * (w * t).sin()
    }

    pub fn stepper(&self, opts: PiecewiseOptions, y0: &[f64]) -> PiecewiseExact {
        let fallback = Dopri5::new(
            Dopri5Options {
                rel_tol: 1e-12,
                abs_tol: vec![1e-16, 1e-13],
                initial_step_secs: 1e-6,
                max_step_secs: 1e-4,
                min_step_secs: 1e-15,
            },
            0.0,
            y0,
        );
        PiecewiseExact::new(self, opts, fallback, 0.0, y0)
    }
}

impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let mut f = [0.0];
        self.forcing.evaluate(t, &mut f);
        dy[0] = y[1];
        dy[1] = -self.w_sq * y[0] - self.k_c * (y[0] - self.gap_m).max(0.0) + f[0];
    }
    fn output_count(&self) -> usize {
        2
    }
    fn outputs(&self, y: &[f64], a: &[f64], out: &mut [f64]) {
        out[0] = y[0];
        out[1] = a[0];
    }
}

impl PiecewiseLinear for Oscillator {
    fn dofs(&self) -> usize {
        1
    }
    fn regime(&self, x: &[f64]) -> Option<u128> {
        self.regime_from_probe(x)
    }
    fn regime_system(&self, key: u128, k: &mut [f64], c: &mut [f64]) {
        let touching = key == 1;
        k[0] = self.w_sq + if touching { self.k_c } else { 0.0 };
        c[0] = if touching { self.k_c * self.gap_m } else { 0.0 };
    }
    fn inv_mass(&self) -> &[f64] {
        &[1.0]
    }
    fn damping_over_mass(&self) -> &[f64] {
        &[]
    }
    fn forcing(&self) -> &HarmonicForcing {
        &self.forcing
    }
    fn probe(&self) -> &[f64] {
        &[1.0]
    }
    fn probe_rows(&self) -> usize {
        1
    }
    fn regime_from_probe(&self, d: &[f64]) -> Option<u128> {
        (!self.nonlinear).then_some((d[0] > self.gap_m) as u128)
    }
    fn guards(&self, key: u128, _d: &[f64], out: &mut Vec<Guard>) {
        if self.k_c > 0.0 {
            out.push(Guard::Linear {
                row: 0,
                sign: if key == 1 { 1.0 } else { -1.0 },
                offset_m: self.gap_m,
            });
        }
    }
    fn frequency_bound_rad_per_s(&self) -> f64 {
        (self.w_sq + self.k_c).sqrt()
    }
    fn regime_outputs(&self, key: u128, cs: &mut [f64], ca: &mut [f64], _d: &mut [f64]) {
        let _ = key;
        // o0 = x, o1 = a.
        cs[0] = 1.0;
        ca[1] = 1.0;
    }
}

/// The largest of `|a - b| / scale`.
pub(super) fn max_rel(a: &[f64], b: &[f64], scale: f64) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / scale).fold(0.0, f64::max)
}

/// Records what a stepper reports.
#[derive(Default)]
pub(super) struct Recorder {
    pub period: Option<f64>,
    pub states: bool,
    pub steps: Vec<(f64, f64)>,
    /// `(t, x, v, a)`.
    pub samples: Vec<(f64, f64, f64, f64)>,
    /// `(t, [x, a])`.
    pub outputs: Vec<(f64, [f64; 2])>,
}

impl StepHandler<Oscillator> for Recorder {
    fn on_step(&mut self, _: &Oscillator, t_prev: f64, t: f64, _: &[f64]) {
        self.steps.push((t_prev, t));
    }
    fn sample_period_secs(&self) -> Option<f64> {
        self.period
    }
    fn sample_states(&self) -> bool {
        self.states
    }
    fn on_sample(&mut self, _: &Oscillator, t: f64, y: &[f64], a: &[f64]) {
        self.samples.push((t, y[0], y[1], a[0]));
    }
    fn on_outputs(&mut self, _: &Oscillator, t: f64, o: &[f64]) {
        self.outputs.push((t, [o[0], o[1]]));
    }
}

/// Steps `st` to `t_end` with `rec` watching.
pub(super) fn run(st: &mut PiecewiseExact, sys: &mut Oscillator, t_end: f64, rec: &mut Recorder) {
    st.advance_to(sys, t_end, rec).expect("steps");
    assert_eq!(st.t(), t_end);
}
