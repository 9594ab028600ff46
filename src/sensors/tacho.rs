//! The tachometer: a pulse each time the carrier passes its mark (and,
//! optionally, each sun revolution), at the exact crossing time of the
//! angle law `phi(t) = W_c t + phi_0`, solved analytically rather than
//! read off step ends.

use super::settings::TachoSettings;
use crate::model::GearboxParams;
use std::f64::consts::TAU;

/// An angle `rate t + phase` (rad) whose crossings of multiples of 2 pi are pulses.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AngleLaw {
    rate_rad_per_s: f64,
    phase_rad: f64,
}

impl AngleLaw {
    /// Time of the `k`-th crossing.
    fn crossing_secs(&self, k: i64) -> f64 {
        (TAU * k as f64 - self.phase_rad) / self.rate_rad_per_s
    }

    /// Appends the crossing times in `(t0, t1]` to `out` within its
    /// capacity; returns how many did not fit. Each crossing time is
    /// computed one way only, so consecutive intervals neither repeat nor
    /// miss one.
    fn crossings(&self, t0: f64, t1: f64, out: &mut Vec<f64>) -> u64 {
        if self.rate_rad_per_s <= 0.0 || t1 <= t0 {
            return 0;
        }
        let first = ((self.rate_rad_per_s * t0 + self.phase_rad) / TAU).floor() as i64 - 1;
        let mut dropped = 0;
        let mut k = first;
        loop {
            let t = self.crossing_secs(k);
            if t > t1 {
                return dropped;
            }
            if t > t0 {
                if out.len() < out.capacity() {
                    out.push(t);
                } else {
                    dropped += 1;
                }
            }
            k += 1;
        }
    }
}

/// Pulse generation between calls to [`advance`](Tacho::advance).
#[derive(Debug, Clone)]
pub struct Tacho {
    carrier: AngleLaw,
    sun: Option<AngleLaw>,
    last_secs: f64,
    carrier_revolutions: u64,
}

impl Tacho {
    pub fn new(s: &TachoSettings, params: &GearboxParams) -> Self {
        let w = params.carrier_speed_rad_per_s();
        let phi0 = params.initial_carrier_angle_rad;
        let g = &params.geometry;
        // Fixed ring: the sun turns (1 + Z_r / Z_s) times as fast as the carrier.
        let ratio = 1.0 + g.ring_teeth as f64 / g.sun_teeth as f64;
        Tacho {
            carrier: AngleLaw {
                rate_rad_per_s: w,
                phase_rad: phi0 - s.carrier_mark_rad,
            },
            // Sun angle `ratio * phi`: its mark lines up with the carrier's at phi = 0.
            sun: s.sun_pulses.then_some(AngleLaw {
                rate_rad_per_s: ratio * w,
                phase_rad: ratio * phi0,
            }),
            last_secs: 0.0,
            carrier_revolutions: 0,
        }
    }

    /// Starts over at time `t` (after a reset): pulses from then on, counted from 0.
    pub fn restart(&mut self, t: f64) {
        self.last_secs = t;
        self.carrier_revolutions = 0;
    }

    /// Appends the pulses in `(last, t]` (carrier into `carrier`, sun into
    /// `sun`); returns the pulses that did not fit.
    pub fn advance(&mut self, t: f64, carrier: &mut Vec<f64>, sun: &mut Vec<f64>) -> u64 {
        let before = carrier.len();
        let mut dropped = self.carrier.crossings(self.last_secs, t, carrier);
        self.carrier_revolutions += (carrier.len() - before) as u64 + dropped;
        if let Some(s) = &self.sun {
            dropped += s.crossings(self.last_secs, t, sun);
        }
        self.last_secs = t.max(self.last_secs);
        dropped
    }

    /// Carrier pulses since the start (or the last restart).
    pub fn carrier_revolutions(&self) -> u64 {
        self.carrier_revolutions
    }

    pub fn sun_pulses(&self) -> bool {
        self.sun.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossings_split_across_intervals_exactly_once() {
        let law = AngleLaw {
            rate_rad_per_s: TAU * 0.5,
            phase_rad: 0.3,
        };
        let mut all = Vec::with_capacity(64);
        let mut t0 = 0.0;
        // Interval ends on crossings too.
        for t1 in [0.5, law.crossing_secs(1), 3.0, law.crossing_secs(3), 10.0] {
            assert_eq!(law.crossings(t0, t1, &mut all), 0);
            t0 = t1;
        }
        let want: Vec<f64> = (1..=5).map(|k| law.crossing_secs(k)).collect();
        assert_eq!(all, want);
        let mut small = Vec::with_capacity(2);
        assert_eq!(law.crossings(0.0, 10.0, &mut small), 3, "beyond capacity: counted");
    }
}
