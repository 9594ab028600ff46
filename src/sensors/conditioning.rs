//! An accelerometer channel's signal chain: input-referred white noise,
//! saturation at the sensor's range, sensitivity (m/s^2 to V) and ADC
//! quantisation, in that order. Noise streams are seeded: the same seed
//! gives the same noise on every machine.

use super::settings::AccelerometerSettings;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A mid-tread quantiser: `2^bits` codes over `[-full_scale, full_scale)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Quantiser {
    step: f64,
    min_code: f64,
    max_code: f64,
}

/// What a channel does to the true acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalChain {
    noise_rms_m_per_s2: f64,
    range_m_per_s2: Option<f64>,
    /// Output units per m/s^2 (1 without a sensitivity).
    gain: f64,
    adc: Option<Quantiser>,
}

impl SignalChain {
    pub fn new(s: &AccelerometerSettings) -> Self {
        SignalChain {
            noise_rms_m_per_s2: s.noise_rms_m_per_s2,
            range_m_per_s2: s.range_m_per_s2,
            gain: s.sensitivity_v_per_m_per_s2.unwrap_or(1.0),
            adc: s.adc.map(|a| {
                let half = (1u64 << (a.bits - 1)) as f64;
                Quantiser {
                    step: a.full_scale / half,
                    min_code: -half,
                    max_code: half - 1.0,
                }
            }),
        }
    }

    /// Whether the channel adds noise (else its draws are not needed).
    pub fn noisy(&self) -> bool {
        self.noise_rms_m_per_s2 != 0.0
    }

    /// The channel's output for true acceleration `a` (m/s^2) and a
    /// standard-normal draw `z`.
    #[inline]
    pub fn output(&self, a: f64, z: f64) -> f64 {
        let mut v = a + self.noise_rms_m_per_s2 * z;
        if let Some(r) = self.range_m_per_s2 {
            v = v.clamp(-r, r);
        }
        v *= self.gain;
        if let Some(q) = self.adc {
            v = (v / q.step).round().clamp(q.min_code, q.max_code) * q.step;
        }
        v
    }
}

/// One channel's noise: a ChaCha8 stream (value-stable across platforms)
/// keyed by the run's seed and the channel index.
#[derive(Debug, Clone)]
pub struct NoiseStream {
    rng: ChaCha8Rng,
}

impl NoiseStream {
    pub fn new(seed: u64, channel: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(channel);
        NoiseStream { rng }
    }

    /// The next standard-normal draw.
    #[inline]
    pub fn next_standard_normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::settings::AdcSettings;

    fn chain(range: Option<f64>, sens: Option<f64>, adc: Option<(u32, f64)>) -> SignalChain {
        let mut s = AccelerometerSettings::ideal("a", 0.0, &crate::model::GearboxParams::paper_example());
        s.range_m_per_s2 = range;
        s.sensitivity_v_per_m_per_s2 = sens;
        s.adc = adc.map(|(bits, full_scale)| AdcSettings { bits, full_scale });
        SignalChain::new(&s)
    }

    #[test]
    fn saturates_scales_and_quantises() {
        assert_eq!(chain(None, None, None).output(1.25, 3.0), 1.25, "ideal: noise rms 0");
        let c = chain(Some(10.0), Some(0.01), None);
        assert_eq!(c.output(50.0, 0.0), 0.1, "clipped at the range, then 10 mV per m/s^2");
        assert_eq!(c.output(-50.0, 0.0), -0.1);
        assert!((c.output(2.0, 0.0) - 0.02).abs() < 1e-15);
        // 3 bits over +-1: step 0.25, codes -4..3.
        let q = chain(None, None, Some((3, 1.0)));
        assert_eq!(q.output(0.3, 0.0), 0.25);
        assert_eq!(q.output(0.4, 0.0), 0.5);
        assert_eq!(q.output(5.0, 0.0), 0.75, "top code is full scale minus a step");
        assert_eq!(q.output(-5.0, 0.0), -1.0);
    }

    #[test]
    fn noise_streams_depend_on_seed_and_channel() {
        let draw = |seed, ch| {
            let mut n = NoiseStream::new(seed, ch);
            (0..4).map(|_| n.next_standard_normal()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7, 0), draw(7, 0));
        assert_ne!(draw(7, 0), draw(8, 0));
        assert_ne!(draw(7, 0), draw(7, 1));
    }
}
