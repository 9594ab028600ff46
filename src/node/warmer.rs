//! Builds the regime propagators of a fault that appears mid-run (or of
//! the elements a distributed fault's onset changed) on a helper thread,
//! so that the physics thread finds them ready instead of building them
//! between ticks. A sun-tooth crack injected into a running node meets
//! about 340 new regimes over its first 10 s, about 0.2 ms each with
//! 51.2 kHz sensors, and overran 97 ticks (max lateness 10.5 ms) before
//! this helper took them over.
//!
//! The helper runs a regime-less copy of the simulation ahead (as far as
//! the start-up prewarm goes, and 10 s past the latest tooth-fault onset
//! still to come; never past a distributed fault's onset) and hands back
//! what it built; the physics thread takes the regimes it still lacks at a
//! tick boundary, and the copy goes back to the helper to be freed there.
//! Results for an older fault list or older elements are discarded; one
//! for a change still to come (a growing fault's next update, a growth's
//! first one, a distributed fault's onset) is held until the run is there,
//! and taken only if the run's fault list is then the one it was for.

use crate::model::Fault;
use crate::scenario::TIME_EPS_SECS;
use crate::sim::Simulation;
use crossbeam_channel::{bounded, Receiver, Sender};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Requests queued while the helper works: only the newest is run.
const QUEUE: usize = 16;

/// Warm-ups held for changes to come: a growth's next update, another
/// growth's first, a distributed onset.
const HELD: usize = 4;

/// What a warm-up is for.
#[derive(Debug)]
enum Target {
    /// The run's fault list of this generation (bumped at every change).
    Current(u64),
    /// A change still to come, at `at_secs`, after which the run's fault
    /// list is `faults` (a growing fault's next update, a growth's first
    /// one, a distributed fault's onset).
    Ahead { at_secs: f64, faults: Vec<Fault> },
}

/// What a warm-up is for, how far ahead to run (s of simulated time) and
/// the copy that runs (or ran) there.
type Request = (Target, f64, Simulation);

/// A request, with the fault list the helper gives the copy first (the
/// compilation is its work, not the physics thread's).
type Order = (Request, Option<Vec<Fault>>);

pub struct Warmer {
    requests: Option<Sender<Order>>,
    results: Receiver<Request>,
    /// Finished warm-ups for changes still to come (at most `HELD`, the
    /// oldest dropped first), each held until the run gets there.
    held: Vec<Request>,
    leftovers: Option<Sender<Simulation>>,
    /// Set when the run ends: the helper stops at its next tick boundary
    /// (issue 32: joining it instead deadlocked the physics thread).
    cancel: Arc<AtomicBool>,
}

impl Warmer {
    /// Starts the helper. Call it before the physics thread pins itself
    /// and raises its priority: a thread inherits both from its creator.
    /// `sample_period_secs` is the exact samples' period (the propagators
    /// depend on it).
    pub fn spawn(sample_period_secs: Option<f64>) -> Self {
        let (req_tx, req_rx) = bounded::<Order>(QUEUE);
        let (res_tx, res_rx) = bounded::<Request>(1);
        let (left_tx, left_rx) = bounded::<Simulation>(QUEUE);
        let cancel = Arc::new(AtomicBool::new(false));
        let cancelled = cancel.clone();
        let handle = std::thread::Builder::new()
            .name("regime-warmer".into())
            .spawn(move || loop {
                crossbeam_channel::select! {
                    recv(req_rx) -> req => {
                        let Ok(mut req) = req else { return };
                        // Only the newest fault list matters.
                        while let Ok(newer) = req_rx.try_recv() {
                            req = newer;
                        }
                        // Requests still queued when the run ended are not run.
                        if cancelled.load(Ordering::Relaxed) {
                            return;
                        }
                        let ((target, secs, mut sim), faults) = req;
                        // A list the live run would refuse is its to report.
                        if faults.is_some_and(|f| sim.set_faults(&f).is_err()) {
                            continue;
                        }
                        // A failure ahead (a numerical fault) is the live run's
                        // to meet and report; here it only means no warm-up.
                        // A full result slot blocks here, never the physics
                        // thread: once the `Warmer` is gone, the send fails.
                        match sim.prewarm_unless(secs, sample_period_secs, &cancelled) {
                            Ok(false) => return,
                            Ok(true) if res_tx.send((target, secs, sim)).is_err() => return,
                            _ => {}
                        }
                    }
                    recv(left_rx) -> done => {
                        let Ok(done) = done else { return };
                        drop(done);
                    }
                }
            })
            .ok();
        Warmer {
            requests: handle.map(|_| req_tx),
            results: res_rx,
            held: Vec::with_capacity(HELD),
            leftovers: Some(left_tx),
            cancel,
        }
    }

    /// Asks for the regimes of the next `secs` from `sim`'s current state
    /// and faults, tagged `gen`. Cheap: the copy carries no regimes.
    /// Returns false when it could not be queued (the faults are then met
    /// unwarmed: count it).
    pub fn request(&mut self, gen: u64, secs: f64, sim: &Simulation) -> bool {
        self.order((Target::Current(gen), secs), sim, None)
    }

    /// Asks for the regimes of a change still to come: at `at_secs` the
    /// run's fault list becomes `faults`. A copy with `copy_faults` (the
    /// list to run ahead with; `faults` itself when `None`) runs `secs`
    /// from `sim`'s state now, and its regimes are taken once the run is
    /// at the change, if its list is then `faults` (each checked when first
    /// used). [`request`](Self::request)'s return.
    pub fn request_ahead(
        &mut self,
        at_secs: f64,
        faults: Vec<Fault>,
        copy_faults: Option<Vec<Fault>>,
        secs: f64,
        sim: &Simulation,
    ) -> bool {
        let copy_faults = copy_faults.unwrap_or_else(|| faults.clone());
        self.order((Target::Ahead { at_secs, faults }, secs), sim, Some(copy_faults))
    }

    fn order(&mut self, (target, secs): (Target, f64), sim: &Simulation, faults: Option<Vec<Fault>>) -> bool {
        let Some(tx) = self.requests.as_ref() else {
            return false;
        };
        // A generic stepper has nothing to warm.
        sim.fresh_copy()
            .is_none_or(|copy| tx.try_send(((target, secs, copy), faults)).is_ok())
    }

    /// Moves into `sim` the regimes of finished warm-ups, returning how
    /// many: one for generation `gen` (the current fault list) while `sim`
    /// is inside the stretch the copy ran (past it, a pending distributed
    /// fault may have changed the elements since), and those held for a
    /// change once the run is at it with the fault list they were for.
    pub fn adopt_into(&mut self, gen: u64, sim: &mut Simulation) -> usize {
        let mut n = 0;
        while let Some(i) = self
            .held
            .iter()
            .position(|r| matches!(&r.0, Target::Ahead { at_secs, .. } if sim.t_secs() >= at_secs - TIME_EPS_SECS))
        {
            let (target, _, warmed) = self.held.remove(i);
            let expected = matches!(&target, Target::Ahead { faults, .. } if faults[..] == *sim.model().faults());
            // Its elements are the run's until the next onset after the
            // copy's start (how far it ran does not matter).
            let end = warmed.model().next_structure_change_secs();
            n += self.take(expected, end, warmed, sim);
        }
        if let Ok((target, secs, warmed)) = self.results.try_recv() {
            match target {
                Target::Current(g) => {
                    // The copy is back at its start after running ahead,
                    // which stopped short of a distributed-fault onset:
                    // past that, the elements differ.
                    let end = (warmed.t_secs() + secs).min(warmed.model().next_structure_change_secs());
                    n += self.take(g == gen, end, warmed, sim)
                }
                // Looked at from the next tick.
                ahead => {
                    if self.held.len() == HELD {
                        let (_, _, oldest) = self.held.remove(0);
                        self.free(oldest);
                    }
                    self.held.push((ahead, secs, warmed));
                }
            }
        }
        n
    }

    /// `warmed`'s regimes into `sim` if `wanted` and `sim` is before `end`
    /// (where their elements may stop being the run's); then it is freed.
    fn take(&self, wanted: bool, end: f64, mut warmed: Simulation, sim: &mut Simulation) -> usize {
        let n = if wanted && sim.t_secs() < end {
            sim.adopt_regimes(&mut warmed)
        } else {
            0
        };
        self.free(warmed);
        n
    }

    /// Freed on the helper, not here (tens of MB of propagators).
    fn free(&self, copy: Simulation) {
        if let Some(tx) = self.leftovers.as_ref() {
            let _ = tx.try_send(copy);
        }
    }
}

/// The helper is not joined: the physics thread never waits on it. It
/// stops within a tick of the copy it runs (the cancel flag), or at once
/// if it is waiting (its channels close with this).
impl Drop for Warmer {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigSource;
    use crate::model::{FaultKind, GearRef};

    fn crack(severity: f64) -> Fault {
        Fault {
            name: "c".into(),
            kind: FaultKind::Crack {
                gear: GearRef::Sun,
                tooth: 0,
            },
            severity,
            onset_secs: 0.0,
        }
    }

    /// Waits for the helper's result (held, being for a change to come).
    fn wait_held(w: &mut Warmer, gen: u64, sim: &mut Simulation) {
        for _ in 0..2000 {
            assert_eq!(w.adopt_into(gen, sim), 0, "taken before its change");
            if !w.held.is_empty() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        panic!("no warm-up came back");
    }

    /// Issue 12 (warm-ups ahead): a warm-up for a change to come is held
    /// while the run is before the change, whatever the generation does
    /// meanwhile, and taken at the change only if the run's fault list is
    /// then the one it was for.
    #[test]
    fn a_warm_up_ahead_is_taken_at_its_change_with_its_list_only() {
        let config = ConfigSource::default().load().unwrap();
        for (then, taken) in [(crack(0.4), true), (crack(0.35), false)] {
            let mut sim = Simulation::new(&config).unwrap();
            sim.set_faults(&[crack(0.3)]).unwrap();
            let mut w = Warmer::spawn(None);
            let at = 0.02;
            assert!(w.request_ahead(at, vec![crack(0.4)], None, 0.2, &sim));
            // Another change bumps the generation before it: not taken.
            wait_held(&mut w, 7, &mut sim);
            while sim.t_secs() < at - 1e-9 {
                assert_eq!(w.adopt_into(8, &mut sim), 0);
                sim.advance_tick(&mut crate::sim::NoHandler).unwrap();
            }
            sim.set_faults(std::slice::from_ref(&then)).unwrap();
            let n = w.adopt_into(8, &mut sim);
            assert_eq!(n > 0, taken, "{then:?}: {n} regimes taken");
            assert!(w.held.is_empty());
        }
    }
}
