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
//! for a later list (a growing fault's next update) is held until then.

use crate::model::Fault;
use crate::sim::Simulation;
use crossbeam_channel::{bounded, Receiver, Sender};
use std::thread::JoinHandle;

/// Requests queued while the helper works: only the newest is run.
const QUEUE: usize = 16;

/// A fault-list generation, how far ahead to run (s of simulated time) and
/// the copy that runs (or ran) there.
type Request = (u64, f64, Simulation);

/// A request, with the fault list the helper gives the copy first (the
/// compilation is its work, not the physics thread's).
type Order = (Request, Option<Vec<Fault>>);

pub struct Warmer {
    requests: Option<Sender<Order>>,
    results: Receiver<Request>,
    /// A finished request for a later generation (the next step of a
    /// growing fault), held until the run gets there.
    pending: Option<Request>,
    leftovers: Option<Sender<Simulation>>,
    handle: Option<JoinHandle<()>>,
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
                        let ((gen, secs, mut sim), faults) = req;
                        // A list the live run would refuse is its to report.
                        if faults.is_some_and(|f| sim.set_faults(&f).is_err()) {
                            continue;
                        }
                        // A failure ahead (a numerical fault) is the live run's
                        // to meet and report; here it only means no warm-up.
                        if sim.prewarm(secs, sample_period_secs).is_ok() && res_tx.send((gen, secs, sim)).is_err() {
                            return;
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
            requests: handle.as_ref().map(|_| req_tx),
            results: res_rx,
            pending: None,
            leftovers: Some(left_tx),
            handle,
        }
    }

    /// Asks for the regimes of the next `secs` from `sim`'s current state
    /// and faults, tagged `gen`. Cheap: the copy carries no regimes.
    /// Returns false when it could not be queued (the faults are then met
    /// unwarmed: count it).
    pub fn request(&mut self, gen: u64, secs: f64, sim: &Simulation) -> bool {
        // A generic stepper has nothing to warm.
        self.order(gen, secs, sim, None)
    }

    /// [`request`](Self::request) with `faults` in place of `sim`'s: e.g.
    /// the list a growing fault will have at its next update, tagged with
    /// the generation that update will have.
    pub fn request_with_faults(&mut self, gen: u64, secs: f64, sim: &Simulation, faults: Vec<Fault>) -> bool {
        self.order(gen, secs, sim, Some(faults))
    }

    fn order(&mut self, gen: u64, secs: f64, sim: &Simulation, faults: Option<Vec<Fault>>) -> bool {
        let Some(tx) = self.requests.as_ref() else {
            return false;
        };
        // A generic stepper has nothing to warm.
        sim.fresh_copy()
            .is_none_or(|copy| tx.try_send(((gen, secs, copy), faults)).is_ok())
    }

    /// Moves into `sim` the regimes of a finished request if it is of
    /// generation `gen` (the current fault list) and `sim` is still inside
    /// the stretch the copy ran (past it, a pending distributed fault may
    /// have changed the elements since); returns how many.
    pub fn adopt_into(&mut self, gen: u64, sim: &mut Simulation) -> usize {
        let Some((g, secs, mut warmed)) = self.pending.take().or_else(|| self.results.try_recv().ok()) else {
            return 0;
        };
        if g > gen {
            // For a change still to come: kept (the helper waits meanwhile).
            self.pending = Some((g, secs, warmed));
            return 0;
        }
        // The copy is back at its start after running ahead, which stopped
        // short of a distributed-fault onset: past that, the elements differ.
        let end = (warmed.t_secs() + secs).min(warmed.model().next_structure_change_secs());
        let inside = sim.t_secs() < end;
        let n = if g == gen && inside {
            sim.adopt_regimes(&mut warmed)
        } else {
            0
        };
        // Freed on the helper, not here (tens of MB of propagators).
        if let Some(tx) = self.leftovers.as_ref() {
            let _ = tx.try_send(warmed);
        }
        n
    }
}

impl Drop for Warmer {
    fn drop(&mut self) {
        drop(self.requests.take());
        drop(self.leftovers.take());
        // Unblock a helper waiting to hand over a result.
        while self.results.try_recv().is_ok() {}
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
