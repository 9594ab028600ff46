//! Plays a scenario: once per tick, at the tick's start time, the inputs
//! of that tick. Values are the scenario's functions of time sampled at the
//! tick boundary and held over the tick (the resolution of every input is
//! one tick); growing faults and clearances change at most every
//! `growth_update_s`. Allocation-free per tick except when the fault list
//! changes.

use super::turbulence::UnitOu;
use super::{Scenario, TurbulenceLevel, TIME_EPS_SECS};
use crate::model::{Fault, FaultError};
use crate::sim::Simulation;
use std::sync::Arc;

/// The inputs of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInputs {
    /// Deterministic torque plus the turbulent torque (N m).
    pub carrier_torque_n_m: f64,
    /// The turbulent part alone (N m).
    pub turbulence_n_m: f64,
    /// `Some` at the tick where an `aero` entry takes effect.
    pub aero_enabled: Option<bool>,
    /// The fault list ([`Player::faults`]) changed at this tick.
    pub faults_changed: bool,
}

/// Where a run is in its scenario.
#[derive(Debug, Clone)]
pub struct Player {
    scenario: Arc<Scenario>,
    tick_secs: f64,
    /// The faults of the configuration, kept ahead of the scenario's.
    base_faults: Vec<Fault>,
    /// Base faults, then every scenario fault at its current value.
    faults: Vec<Fault>,
    ou: UnitOu,
    tick: u64,
    torque_segment: Option<usize>,
    series_cursor: usize,
    next_aero: usize,
    /// Growth update instant (index on the update grid) last applied.
    growth_slot: Option<u64>,
}

impl Player {
    /// `base_faults`: the configuration's faults, which the scenario's join.
    pub fn new(scenario: Arc<Scenario>, base_faults: Vec<Fault>, tick_secs: f64) -> Self {
        let mut faults = base_faults.clone();
        for f in &scenario.faults {
            let mut now = f.fault.clone();
            f.at(0.0, &mut now);
            faults.push(now);
        }
        Player {
            ou: UnitOu::new(scenario.seed),
            scenario,
            tick_secs,
            base_faults,
            faults,
            tick: 0,
            torque_segment: None,
            series_cursor: 0,
            next_aero: 0,
            growth_slot: None,
        }
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Back to `t = 0` (the world-control `reset`): the same run again.
    pub fn reset(&mut self) {
        *self = Player::new(
            self.scenario.clone(),
            std::mem::take(&mut self.base_faults),
            self.tick_secs,
        );
    }

    /// The faults as of the last tick: the configuration's, then the
    /// scenario's (every one, with its onset; the model applies each from it).
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// The inputs of the next tick, which starts at `t_secs`. Call once
    /// per tick, in order: the turbulence advances one tick per call.
    pub fn next_tick(&mut self, t_secs: f64) -> TickInputs {
        let s = &*self.scenario;
        let t = t_secs;
        // The torque segment in force: the last one started by now.
        loop {
            let next = self.torque_segment.map_or(0, |i| i + 1);
            if next >= s.torque.len() || s.torque[next].start_secs > t + TIME_EPS_SECS {
                break;
            }
            self.torque_segment = Some(next);
            self.series_cursor = 0;
        }
        let deterministic = match self.torque_segment {
            Some(i) => s.torque[i].at(t, &mut self.series_cursor),
            None => s.base_torque_n_m,
        };
        let turbulence = s.turbulence.iter().rev().find(|u| u.start_secs <= t + TIME_EPS_SECS);
        let (std_n_m, time_scale) = match turbulence {
            Some(u) => (
                match u.level {
                    TurbulenceLevel::Std { n_m } => n_m,
                    TurbulenceLevel::Intensity { fraction } => fraction * deterministic.abs(),
                },
                u.time_scale_secs,
            ),
            None => (0.0, 1.0),
        };
        let turbulence_n_m = std_n_m * self.ou.value();
        // The process runs from t = 0 whatever the level, so the stream of a
        // seed does not depend on when the turbulence starts.
        self.ou.advance(self.tick_secs, time_scale);
        let mut aero_enabled = None;
        while self.next_aero < s.aero.len() && s.aero[self.next_aero].at_secs <= t + TIME_EPS_SECS {
            aero_enabled = Some(s.aero[self.next_aero].enabled);
            self.next_aero += 1;
        }
        let faults_changed = self.update_faults(t);
        self.tick += 1;
        TickInputs {
            carrier_torque_n_m: deterministic + turbulence_n_m,
            turbulence_n_m,
            aero_enabled,
            faults_changed,
        }
    }

    /// When the fault list next changes after the tick at `t_secs` (just
    /// played): the next update slot if a fault grows into it, else
    /// infinity (no growth in progress; a later one is not looked for).
    pub fn next_fault_change_secs(&self, t_secs: f64) -> f64 {
        self.next_fault_change(t_secs).map_or(f64::INFINITY, |(t, _)| t)
    }

    /// [`next_fault_change_secs`](Self::next_fault_change_secs) and the
    /// scenario's fault list from then on (`None`: no change ahead).
    pub fn next_fault_change(&self, t_secs: f64) -> Option<(f64, Vec<Fault>)> {
        let s = &*self.scenario;
        if s.faults.is_empty() {
            return None;
        }
        let next = match s.growth_update_secs {
            Some(h) => (((t_secs + TIME_EPS_SECS) / h).floor() + 1.0) * h,
            None => t_secs + self.tick_secs,
        }
        .max(t_secs + self.tick_secs);
        let mut ahead = self.clone();
        ahead.update_faults(next).then_some((next, ahead.faults))
    }

    /// Whether the fault list changes again at the update slot after `at`,
    /// a change [`next_fault_change`](Self::next_fault_change) gave (false
    /// past a growth's last update).
    pub fn changes_after(&self, at: f64) -> bool {
        let mut ahead = self.clone();
        ahead.update_faults(at);
        // As `next_tick` leaves it (a growth without `growth_update_s`
        // updates by tick).
        ahead.tick += 1;
        ahead.next_fault_change(at).is_some()
    }

    /// The first change of the fault list that starts later than the next
    /// update slot after `t_secs`, which
    /// [`next_fault_change`](Self::next_fault_change) does not look for (a
    /// growth or clearance entry still to begin): its update slot and the
    /// scenario's list from then on. `None` without `growth_update_s`,
    /// where growth changes the list every tick.
    pub fn later_fault_change(&self, t_secs: f64) -> Option<(f64, Vec<Fault>)> {
        let s = &*self.scenario;
        let h = s.growth_update_secs?;
        let start = s
            .faults
            .iter()
            .flat_map(|f| {
                f.severity
                    .segments
                    .iter()
                    .chain(f.clearance_m.iter().flat_map(|c| &c.segments))
            })
            .map(|seg| seg.0)
            .filter(|&start| start > t_secs + TIME_EPS_SECS)
            .fold(f64::INFINITY, f64::min);
        if !start.is_finite() {
            return None;
        }
        // A step changes its value at its start, a ramp one slot later.
        let first = ((start - TIME_EPS_SECS) / h).ceil();
        [first, first + 1.0].into_iter().find_map(|k| {
            let mut ahead = self.clone();
            ahead.update_faults(k * h).then_some((k * h, ahead.faults))
        })
    }

    /// Re-evaluates the scenario's faults on the growth grid; true if any changed.
    fn update_faults(&mut self, t: f64) -> bool {
        let s = &*self.scenario;
        if s.faults.is_empty() {
            return false;
        }
        let slot = match s.growth_update_secs {
            Some(h) => ((t + TIME_EPS_SECS) / h).floor() as u64,
            None => self.tick,
        };
        // The first tick hands the whole list over.
        let first = self.growth_slot.is_none();
        if self.growth_slot == Some(slot) {
            return false;
        }
        self.growth_slot = Some(slot);
        let t_slot = match s.growth_update_secs {
            Some(h) => slot as f64 * h,
            None => t,
        };
        let base = self.base_faults.len();
        let mut changed = first;
        for (f, out) in s.faults.iter().zip(&mut self.faults[base..]) {
            let (severity, kind) = (out.severity, out.kind.clone());
            f.at(t_slot, out);
            changed |= out.severity != severity || out.kind != kind;
        }
        changed
    }

    /// `simulate`'s use: the next tick's inputs straight onto `sim`
    /// (`faults_changed` only where the list differs from the model's).
    pub fn apply(&mut self, sim: &mut Simulation) -> Result<TickInputs, FaultError> {
        let mut inputs = self.next_tick(sim.t_secs());
        let mut loads = sim.model().loads().clone();
        loads.carrier_torque_n_m = inputs.carrier_torque_n_m;
        if let Some(on) = inputs.aero_enabled {
            loads.aero.enabled = on;
        }
        if &loads != sim.model().loads() {
            sim.set_loads(loads);
        }
        if inputs.faults_changed {
            inputs.faults_changed = sim.set_faults(&self.faults)?;
        }
        Ok(inputs)
    }
}
