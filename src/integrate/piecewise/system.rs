//! What the exact stepper asks of a system: the regime structure
//! ([`PiecewiseLinear`]) and the external forcing it bakes into each
//! regime's matrices ([`HarmonicForcing`]).

use super::Guard;
use crate::integrate::OdeSystem;

/// External force as a constant plus sinusoids of `phi = rate t + phase`:
/// `F(t) = constant + sum_h (sin(m_h phi) S_h + cos(m_h phi) C_h)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HarmonicForcing {
    pub phase_rate_rad_per_s: f64,
    pub phase0_rad: f64,
    pub constant: Vec<f64>,
    pub harmonics: Vec<Harmonic>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Harmonic {
    /// Multiple `m` of the base angle.
    pub multiple: f64,
    pub sin: Vec<f64>,
    pub cos: Vec<f64>,
}

impl HarmonicForcing {
    /// Writes `F(t)` into `out`.
    #[inline]
    pub fn evaluate(&self, t: f64, out: &mut [f64]) {
        out.copy_from_slice(&self.constant);
        let phi = self.phase_rate_rad_per_s * t + self.phase0_rad;
        for h in &self.harmonics {
            let (s, c) = (h.multiple * phi).sin_cos();
            for ((o, a), b) in out.iter_mut().zip(&h.sin).zip(&h.cos) {
                *o += s * a + c * b;
            }
        }
    }

    /// Same harmonic content (the part baked into the regime matrices)?
    pub(super) fn same_harmonics(&self, other: &HarmonicForcing) -> bool {
        self.phase_rate_rad_per_s == other.phase_rate_rad_per_s
            && self.phase0_rad == other.phase0_rad
            && self.harmonics == other.harmonics
    }
}

/// A second-order system that is linear within regimes.
pub trait PiecewiseLinear: OdeSystem {
    /// Degrees of freedom `n`; the ODE state is `[x; v]`.
    fn dofs(&self) -> usize;
    /// Regime at displacement `x` under the current interval's frozen
    /// parts; `None` where the system is not linear (fallback to DOPRI5).
    fn regime(&self, x: &[f64]) -> Option<u128>;
    /// Internal force `K x - c` of a regime: writes `K` (row-major) and `c`.
    fn regime_system(&self, key: u128, k: &mut [f64], c: &mut [f64]);
    fn inv_mass(&self) -> &[f64];
    /// `M^-1 C`, row-major, or empty when undamped.
    fn damping_over_mass(&self) -> &[f64];
    fn forcing(&self) -> &HarmonicForcing;
    /// The probe `P`: the regime-deciding deflections are `d = P x`.
    /// Column-major, `probe_rows()` rows, `dofs()` columns.
    fn probe(&self) -> &[f64];
    fn probe_rows(&self) -> usize;
    /// The regime at deflections `d = P x` (as `regime(x)`).
    fn regime_from_probe(&self, d: &[f64]) -> Option<u128>;
    /// Appends to `out` the guards of regime `key` at deflections `d`:
    /// functions of `d` that are positive at `d` and stay positive for as
    /// long as the regime holds (at most `probe_rows()` of them).
    fn guards(&self, key: u128, d: &[f64], out: &mut Vec<Guard>);
    /// An upper bound on the natural frequency of every regime (rad/s): the
    /// fastest content a guard can have between events.
    fn frequency_bound_rad_per_s(&self) -> f64;
    /// The outputs ([`OdeSystem::outputs`]) in regime `key` as linear
    /// functions of the state: `o = Cs y + Ca a + d`, `y = [x; v]`, `a` the
    /// accelerations; `cs` row-major `output_count() x 2n`, `ca` row-major
    /// `output_count() x n` (both zeroed on entry), `d` the constants.
    fn regime_outputs(&self, _key: u128, _cs: &mut [f64], _ca: &mut [f64], _d: &mut [f64]) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forcing_is_the_constant_plus_its_harmonics_of_the_phase() {
        let f = HarmonicForcing {
            phase_rate_rad_per_s: 2.0,
            phase0_rad: 0.5,
            constant: vec![1.0, -2.0],
            harmonics: vec![
                Harmonic {
                    multiple: 3.0,
                    sin: vec![0.5, 0.0],
                    cos: vec![0.0, 4.0],
                },
                Harmonic {
                    multiple: 0.5,
                    sin: vec![1.0, 1.0],
                    cos: vec![1.0, -1.0],
                },
            ],
        };
        let mut out = [0.0; 2];
        // phi = 2 * 0.25 + 0.5 = 1.
        f.evaluate(0.25, &mut out);
        let want = [
            1.0 + 0.5 * 3f64.sin() + 0.5f64.sin() + 0.5f64.cos(),
            -2.0 + 4.0 * 3f64.cos() + 0.5f64.sin() - 0.5f64.cos(),
        ];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-15, "{o} vs {w}");
        }
        // The constant is not part of the regime matrices; the rest is.
        let mut g = f.clone();
        g.constant = vec![7.0, 7.0];
        assert!(f.same_harmonics(&g));
        g.harmonics[1].multiple = 0.25;
        assert!(!f.same_harmonics(&g));
        g = f.clone();
        g.phase0_rad = 0.0;
        assert!(!f.same_harmonics(&g));
    }
}
