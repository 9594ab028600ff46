//! The turbulent torque: a unit Ornstein-Uhlenbeck process (first-order
//! low-pass filtered white Gaussian noise), sampled once per tick with its
//! exact discretisation, so its statistics do not depend on the tick:
//! stationary, mean 0, variance 1, autocorrelation `exp(-lag / time_scale)`.
//! The caller scales it by the standard deviation in force at the time.

use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use rand_distr::{Distribution, StandardNormal};

/// The process state and its random stream. ChaCha20 is portable and
/// seed-stable (the same seed gives the same stream on every platform);
/// the normal deviates come from `rand_distr`'s ziggurat, stable for the
/// version locked in Cargo.lock.
#[derive(Debug, Clone)]
pub struct UnitOu {
    seed: u64,
    rng: ChaCha20Rng,
    z: f64,
}

impl UnitOu {
    /// Starts in the stationary distribution (`z ~ N(0, 1)`).
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let z = StandardNormal.sample(&mut rng);
        UnitOu { seed, rng, z }
    }

    /// Back to the state after `new`.
    pub fn reset(&mut self) {
        *self = Self::new(self.seed);
    }

    /// The current value.
    pub fn value(&self) -> f64 {
        self.z
    }

    /// Moves `dt_secs` ahead: `z <- a z + sqrt(1 - a^2) xi`, `a = exp(-dt / tau)`.
    pub fn advance(&mut self, dt_secs: f64, time_scale_secs: f64) {
        let a = (-dt_secs / time_scale_secs).exp();
        let xi: f64 = StandardNormal.sample(&mut self.rng);
        self.z = a * self.z + (1.0 - a * a).sqrt() * xi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let run = |seed| {
            let mut p = UnitOu::new(seed);
            (0..100)
                .map(|_| {
                    p.advance(1e-3, 0.1);
                    p.value()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        let mut p = UnitOu::new(7);
        let first = p.value();
        p.advance(1e-3, 0.1);
        p.reset();
        assert_eq!(p.value(), first);
    }
}
