//! The optional anti-alias filter of the accelerometer channels, as a DAQ
//! has before its ADC: the sensors sample the exact solution at `R` times
//! the output rate, and a linear-phase low-pass FIR decimates by `R`
//! (computed only at the output samples: a polyphase decimator's cost).
//!
//! Design (windowed sinc, Kaiser window), in fractions of the output rate
//! `f_s`: passband to `0.4 f_s`, stopband from `0.5 f_s` (nothing above the
//! output Nyquist frequency survives), at least 80 dB stopband attenuation
//! (designed for 85), DC gain 1. Kaiser's estimate gives `N - 1 = 53.7 R`
//! taps; `N - 1` is rounded up
//! to `2 D` with `D` a multiple of `R`, so the filter's centre tap falls on
//! an output sample: output `k` is the filtered signal *at* `k / f_s`
//! (zero phase), available `D / R` output samples later (the latency,
//! [`AntiAlias::latency_output_samples`]). Time stamps need no correction.

use std::f64::consts::PI;

/// Passband edge as a fraction of the output rate.
pub const PASSBAND_FRACTION: f64 = 0.4;
/// Stopband edge as a fraction of the output rate (its Nyquist frequency).
pub const STOPBAND_FRACTION: f64 = 0.5;
/// Stopband attenuation guaranteed (dB; tested).
pub const STOPBAND_ATTENUATION_DB: f64 = 80.0;
/// What the Kaiser formulas are given: their estimate falls short by up to
/// 1 dB at small factors.
const DESIGN_ATTENUATION_DB: f64 = 85.0;

/// Per-channel FIR state for decimation by `factor`.
#[derive(Debug, Clone)]
pub struct AntiAlias {
    factor: u64,
    /// Symmetric, `2 delay + 1` taps.
    taps: Vec<f64>,
    /// Centre of the taps, in input samples (a multiple of `factor`).
    delay: u64,
    channels: usize,
    /// Per channel `2 N` values: each input is written at `pos` and
    /// `pos + N`, so the last `N` are contiguous at `pos + 1 ..= pos + N`.
    history: Vec<f64>,
    pos: usize,
    primed: bool,
    /// The first input since new or reset: outputs start at it.
    first_input: u64,
}

impl AntiAlias {
    /// A decimator by `factor` (>= 2) for `channels` channels.
    pub fn new(factor: u32, channels: usize) -> Self {
        let r = factor.max(2) as f64;
        let transition = (STOPBAND_FRACTION - PASSBAND_FRACTION) / r;
        let order = (DESIGN_ATTENUATION_DB - 7.95) / (14.36 * transition);
        let delay = ((order / 2.0 / r).ceil() * r) as u64;
        let n = 2 * delay as usize + 1;
        let cutoff = 0.5 * (PASSBAND_FRACTION + STOPBAND_FRACTION) / r;
        let beta = 0.1102 * (DESIGN_ATTENUATION_DB - 8.7);
        let mut taps: Vec<f64> = (0..n)
            .map(|i| {
                let x = i as f64 - delay as f64;
                let sinc = if x == 0.0 {
                    2.0 * cutoff
                } else {
                    (2.0 * PI * cutoff * x).sin() / (PI * x)
                };
                let u = x / delay as f64;
                sinc * bessel_i0(beta * (1.0 - u * u).max(0.0).sqrt()) / bessel_i0(beta)
            })
            .collect();
        let sum: f64 = taps.iter().sum();
        taps.iter_mut().for_each(|t| *t /= sum);
        AntiAlias {
            factor: factor.max(2) as u64,
            taps,
            delay,
            channels,
            history: vec![0.0; channels * 2 * n],
            pos: 0,
            primed: false,
            first_input: 0,
        }
    }

    pub fn factor(&self) -> u32 {
        self.factor as u32
    }

    pub fn taps(&self) -> &[f64] {
        &self.taps
    }

    /// Output samples between an output's time and the input that completes it.
    pub fn latency_output_samples(&self) -> u64 {
        self.delay / self.factor
    }

    /// Forgets the past (the next input fills the history).
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Stores input `value` of channel `c` for the input sample being
    /// taken; call [`Self::advance`] after every channel's.
    #[inline]
    pub fn push(&mut self, c: usize, value: f64) {
        let n = self.taps.len();
        let h = &mut self.history[c * 2 * n..(c + 1) * 2 * n];
        if !self.primed {
            // The signal before the first input is taken as constant at it.
            h.fill(value);
        } else {
            h[self.pos] = value;
            h[self.pos + n] = value;
        }
    }

    /// Ends input sample `input_index` (every channel pushed); returns the
    /// index of the output sample it completes, if any.
    #[inline]
    pub fn advance(&mut self, input_index: u64) -> Option<u64> {
        if !self.primed {
            self.first_input = input_index;
            self.primed = true;
        }
        self.pos = (self.pos + 1) % self.taps.len();
        let centre = input_index.checked_sub(self.delay)?;
        (centre >= self.first_input && centre % self.factor == 0).then_some(centre / self.factor)
    }

    /// Channel `c` filtered at the output sample [`Self::advance`] just returned.
    #[inline]
    pub fn output(&self, c: usize) -> f64 {
        let n = self.taps.len();
        // `pos` has moved on: the last n inputs are at pos ..= pos + n - 1.
        let h = &self.history[c * 2 * n + self.pos..c * 2 * n + self.pos + n];
        h.iter().zip(&self.taps).map(|(x, t)| x * t).sum()
    }

    pub fn channels(&self) -> usize {
        self.channels
    }
}

/// Modified Bessel function of the first kind, order 0 (power series; the
/// Kaiser window's arguments here are below 10, where 40 terms converge).
fn bessel_i0(x: f64) -> f64 {
    let (mut sum, mut term) = (1.0, 1.0);
    for k in 1..40 {
        term *= (x / (2.0 * k as f64)).powi(2);
        sum += term;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// |H(f)| at `f` in cycles per input sample.
    fn gain(f: &AntiAlias, freq: f64) -> f64 {
        let (re, im) = f.taps().iter().enumerate().fold((0.0, 0.0), |(re, im), (i, t)| {
            let w = 2.0 * PI * freq * i as f64;
            (re + t * w.cos(), im - t * w.sin())
        });
        (re * re + im * im).sqrt()
    }

    #[test]
    fn meets_its_design_for_every_factor() {
        for r in [2u32, 3, 4, 8] {
            let f = AntiAlias::new(r, 1);
            let rf = r as f64;
            let pass = (0..=400)
                .map(|i| gain(&f, PASSBAND_FRACTION / rf * i as f64 / 400.0))
                .fold(0.0f64, |m, g| m.max((g - 1.0).abs()));
            let stop = (0..=4000)
                .map(|i| {
                    gain(
                        &f,
                        STOPBAND_FRACTION / rf + (0.5 - STOPBAND_FRACTION / rf) * i as f64 / 4000.0,
                    )
                })
                .fold(0.0f64, f64::max);
            assert!(pass < 2e-4, "R = {r}: passband ripple {pass:.2e}");
            let db = -20.0 * stop.log10();
            assert!(db >= STOPBAND_ATTENUATION_DB, "R = {r}: stopband {db:.1} dB");
            assert_eq!(f.taps().len() as u64 % (2 * r as u64), 1, "centre on an output sample");
        }
    }

    #[test]
    fn outputs_are_centred_on_their_time() {
        // A ramp passes a symmetric filter unchanged: output k is input k R.
        let r = 4;
        let mut f = AntiAlias::new(r, 2);
        let mut got = Vec::new();
        for i in 0..2000u64 {
            f.push(0, i as f64);
            f.push(1, -2.0);
            if let Some(k) = f.advance(i) {
                got.push((k, f.output(0), f.output(1)));
            }
        }
        assert_eq!(got[0].0, 0, "from the first input on");
        assert_eq!(
            got.len() as u64,
            (2000 - f.latency_output_samples() * r as u64).div_ceil(r as u64)
        );
        for (k, ramp, dc) in got.iter().skip(f.latency_output_samples() as usize) {
            assert!((ramp - (*k * r as u64) as f64).abs() < 1e-9, "output {k}: {ramp}");
            assert!((dc + 2.0).abs() < 1e-12);
        }
    }
}
