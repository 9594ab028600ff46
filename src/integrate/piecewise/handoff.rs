//! Learning regimes on another thread. Building a regime's propagators
//! costs far more than stepping through it, so a real-time run must not
//! meet many new ones at once (its first carrier cycle, a fault injected
//! or grown). The protocol, in three calls:
//!
//! 1. [`PiecewiseExact::fresh`] on the running thread: a copy at the same
//!    time, state, settings and sampling, with no regimes (cheap: buffers
//!    only). It is `Send` and goes to a helper thread with a copy of the
//!    system (as it is, or as it will be after a coming change).
//! 2. The helper steps the copy ahead; every regime it meets is built there.
//! 3. [`PiecewiseExact::adopt`] on the running thread takes the regimes it
//!    lacks from the copy. Each is marked unchecked: at first use it is
//!    compared, bit for bit, with what the running system gives for its
//!    key, and rebuilt if that differs, so a copy of the wrong system, or
//!    one warmed for a change that did not come, costs time, never results.
//!
//! What to warm, and when an old warm-up is stale, is the caller's policy
//! (`sim::Simulation::{fresh_copy, adopt_regimes}` and the node's warmer);
//! nothing here is shared between threads but the values moved.

use super::regime::same_bits;
use super::{PiecewiseExact, PiecewiseLinear, PiecewiseOptions};

impl PiecewiseExact {
    /// A stepper for `sys` at this one's time and state, with its settings
    /// and sampling but no regimes and no statistics.
    pub fn fresh<S: PiecewiseLinear>(&self, sys: &S) -> Self {
        let opts = PiecewiseOptions {
            substep_secs: self.base_substep,
            ..self.opts.clone()
        };
        let mut fresh = Self::new(sys, opts, self.fallback.clone(), self.t, &self.y);
        fresh.fallback.drop_derivative();
        // Sampling as before (the sample index comes from `t` at each step).
        if let Some(sp) = &self.sampling {
            fresh.set_sampling(Some(sp.period_secs), sp.kind, sp.n_out);
        }
        fresh
    }

    /// Takes from `other` (a stepper of the same system, or of the system
    /// after a coming change, e.g. one that ran ahead on another thread)
    /// every regime this one lacks or has only unchecked, up to the cache
    /// limit; returns how many. Nothing is taken unless both have the same
    /// shape, probe, masses, harmonics, substep and sampling. Each regime
    /// taken is checked against the system when first used (rebuilt if its
    /// system differs), and its cached forced responses are marked stale.
    /// What is not taken stays in `other`, and so does what a taken one
    /// replaces (outside `other`'s cache), to be dropped where it costs
    /// nothing.
    pub fn adopt(&mut self, other: &mut PiecewiseExact) -> usize {
        let sampling = |e: &PiecewiseExact| e.sampling.as_ref().map(|s| (s.period_secs, s.kind, s.n_out, s.blocks));
        if !self.forcing.same_harmonics(&other.forcing)
            || self.opts.substep_secs != other.opts.substep_secs
            || self.opts.levels != other.opts.levels
            || sampling(self) != sampling(other)
            || (self.n, self.na, self.m_stride) != (other.n, other.na, other.m_stride)
            || !same_bits(&self.probe, &other.probe)
            || !same_bits(&self.mass_inputs, &other.mass_inputs)
        {
            return 0;
        }
        let mut keys = vec![None; other.regimes.len()];
        for (&k, &i) in &other.cache {
            keys[i] = Some(k);
        }
        other.cache.clear();
        let mut taken = 0;
        for (mut r, k) in std::mem::take(&mut other.regimes).into_iter().zip(keys) {
            // One an earlier adoption displaced: not `other`'s to give.
            let Some(k) = k else {
                other.regimes.push(r);
                continue;
            };
            let own = self.cache.get(&k).copied();
            let full = own.is_none() && self.regimes.len() >= self.opts.max_cached_regimes;
            if own.is_some_and(|i| self.regimes[i].verified) || full {
                other.cache.insert(k, other.regimes.len());
                other.regimes.push(r);
                continue;
            }
            // Computed for the other stepper's `u`: never valid here. Built
            // for the other's system, which may differ (a warm-up for the
            // next step of a growing fault): checked at first use.
            r.mark_stale();
            r.verified = false;
            match own {
                // In place of one kept unchecked through a rebuild, which
                // goes with `other` (hundreds of propagators at a growth
                // update: about 1 ms to free on this thread).
                Some(i) => other.regimes.push(std::mem::replace(&mut self.regimes[i], r)),
                None => {
                    self.cache.insert(k, self.regimes.len());
                    self.regimes.push(r);
                }
            }
            taken += 1;
        }
        taken
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{run, Oscillator, Recorder};
    use super::super::PiecewiseOptions;

    fn bouncing() -> Oscillator {
        let mut o = Oscillator::free(500.0, 0.0);
        o.k_c = 625.0 * o.w_sq;
        o.gap_m = 0.9e-3;
        o
    }

    fn sampled() -> Recorder {
        Recorder {
            period: Some(1.0 / 51_200.0),
            ..Default::default()
        }
    }

    #[test]
    fn a_fresh_copy_has_the_state_and_settings_but_no_regimes() {
        let mut sys = bouncing();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[1e-3, 0.0]);
        run(&mut st, &mut sys, 1e-3, &mut sampled());
        let fresh = st.fresh(&sys);
        assert_eq!((fresh.t(), fresh.y()), (st.t(), st.y()));
        assert!(fresh.regimes.is_empty() && fresh.cache.is_empty());
        assert_eq!(fresh.pstats.regimes_built, 0);
        // The sampling's substep, not the rounded one, is what it starts from.
        assert_eq!(
            (fresh.base_substep, fresh.opts.substep_secs),
            (st.base_substep, st.opts.substep_secs)
        );
    }

    #[test]
    fn adopted_regimes_replace_building_and_give_the_same_bits() {
        // One run builds its own regimes; another adopts them from a copy
        // that ran ahead (as a warm-up thread would): the same trajectory
        // to the last bit, with nothing built. From below, clear of the stop
        // until 0.86 ms.
        let y0 = [-1e-3, 0.0];
        let mut sys = bouncing();
        let mut own = sys.stepper(PiecewiseOptions::default(), &y0);
        run(&mut own, &mut sys, 4e-3, &mut sampled());
        assert!(
            own.pstats.regimes_built == 2 && own.pstats.events_located > 0,
            "{:?}",
            own.pstats
        );

        // Stopped on a substep of the grid (5 sample periods) that `own`
        // also ends a step on.
        let mut main = sys.stepper(PiecewiseOptions::default(), &y0);
        run(&mut main, &mut sys, 2.0 * (5.0 / 51_200.0), &mut sampled());
        let built_before = main.pstats.regimes_built;
        let mut ahead = main.fresh(&sys);
        let mut warm_sys = bouncing();
        std::thread::scope(|s| {
            s.spawn(|| run(&mut ahead, &mut warm_sys, 4e-3, &mut sampled()));
        });
        let taken = main.adopt(&mut ahead);
        assert_eq!(taken, 2 - built_before as usize);
        let mut rec = sampled();
        run(&mut main, &mut sys, 4e-3, &mut rec);
        assert_eq!(main.pstats.regimes_built, built_before);
        assert_eq!(main.pstats.regimes_kept, taken as u64);
        let bits = |y: &[f64]| y.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(main.y()), bits(own.y()));
    }

    #[test]
    fn nothing_is_adopted_across_other_settings() {
        let y0 = [1e-3, 0.0];
        let mut sys = bouncing();
        let mut a = sys.stepper(PiecewiseOptions::default(), &y0);
        let mut b = sys.stepper(
            PiecewiseOptions {
                substep_secs: 2e-4,
                ..Default::default()
            },
            &y0,
        );
        run(&mut b, &mut sys, 2e-3, &mut Recorder::default());
        assert!(!b.regimes.is_empty());
        assert_eq!(a.adopt(&mut b), 0);
        // Nor from a copy sampled otherwise.
        let mut c = sys.stepper(PiecewiseOptions::default(), &y0);
        run(&mut c, &mut sys, 2e-3, &mut sampled());
        assert_eq!(a.adopt(&mut c), 0);
        assert!(!c.regimes.is_empty());
    }
}
