//! The exact stepper's settings, what it samples, and its own counters.

/// What the exact stepper produces at each sample time inside its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// The state and the accelerations (`2n + n` values).
    States,
    /// Only the system's outputs ([`PiecewiseLinear::output_count`] values),
    /// from per-regime output propagators `C exp(A j p)`: a product with a
    /// few rows per sample instead of the whole state's.
    Outputs,
}

/// Settings of the exact stepper.
#[derive(Debug, Clone)]
pub struct PiecewiseOptions {
    /// Longest step; regime changes are looked for at the end of each (s).
    pub substep_secs: f64,
    /// Precomputed powers `exp(A substep / 2^k)`, `k = 0..=levels`; shorter
    /// remainders take a 4th-order Taylor step of the exact ODE.
    pub levels: usize,
    /// Bisection depth of event location: events are placed to
    /// `substep / 2^event_bisections`.
    pub event_bisections: usize,
    /// At most this many events located per step; past it (chatter) the
    /// rest of the step goes to the DOPRI5 fallback.
    pub max_events_per_step: usize,
    /// Events are placed to within this much after the crossing (s).
    pub event_tolerance_secs: f64,
    /// Watch the guards between the ends of every substep (see
    /// [`first_dip`](super::first_dip)). Off, a contact that opens and closes within one
    /// substep goes unseen; kept as a switch for tests and benchmarks.
    pub watch_guards: bool,
    /// Safety factor on the estimated interpolation error of the guard
    /// check (see [`first_dip`](super::first_dip)).
    pub guard_safety: f64,
    /// Most regimes kept; the cache is cleared when full.
    pub max_cached_regimes: usize,
}

impl Default for PiecewiseOptions {
    fn default() -> Self {
        PiecewiseOptions {
            substep_secs: 1e-4,
            levels: 4,
            event_bisections: 8,
            max_events_per_step: 256,
            event_tolerance_secs: 1e-10,
            watch_guards: true,
            guard_safety: 4.0,
            max_cached_regimes: 4096,
        }
    }
}

/// Counters specific to the exact stepper (the common ones are in `Statistics`).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PiecewiseStatistics {
    pub regimes_built: u64,
    /// Regimes kept through a rebuild or adopted from another stepper and
    /// found, when first used, to be this system's (their systems
    /// unchanged by the change, e.g. the regimes without the cracked tooth
    /// when a crack grows).
    pub regimes_kept: u64,
    pub events_located: u64,
    pub fallback_steps: u64,
    pub matvecs: u64,
    /// Calls of the propagator (full substeps, shorter windows, aiming).
    pub propagations: u64,
    /// Windows re-propagated to aim at a guard's crossing.
    pub aims: u64,
    /// Windows shortened because a guard could dip to zero inside.
    pub window_splits: u64,
    /// Events found inside a substep whose ends share the regime (a contact
    /// that opens and closes within it): each one a miss before the guards.
    pub hidden_events: u64,
    /// Windows accepted at the finest length with a guard still flagged.
    pub unresolved_dips: u64,
    /// Steps handed to DOPRI5 after `max_events_per_step` events.
    pub event_cap_fallbacks: u64,
    /// States produced at sample times inside steps (see
    /// `PiecewiseExact::set_sampling`).
    pub samples: u64,
    /// Sample times whose window started off the sample grid (one extra
    /// propagation to the first sample).
    pub off_grid_samples: u64,
}

impl PiecewiseStatistics {
    /// Zeroed but for what stays learnt: the regimes built and kept (a
    /// prewarm's count as the run's own).
    pub(super) fn restarted(&self) -> Self {
        PiecewiseStatistics {
            regimes_built: self.regimes_built,
            regimes_kept: self.regimes_kept,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restart_keeps_only_the_regime_counts() {
        let s = PiecewiseStatistics {
            regimes_built: 7,
            regimes_kept: 3,
            events_located: 11,
            matvecs: 1000,
            samples: 5,
            ..Default::default()
        };
        let r = s.restarted();
        assert_eq!((r.regimes_built, r.regimes_kept), (7, 3));
        assert_eq!((r.events_located, r.matvecs, r.samples), (0, 0, 0));
    }
}
