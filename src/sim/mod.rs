//! The simulation loop: a model, a stepper and a tick clock. `advance_tick`
//! moves the state to the next tick time exactly; the stepper reports every
//! integrator step, and the sample times in it, to a [`StepHandler`] (for
//! peaks that fall between ticks, sensors sampled inside steps).

pub mod batch;
pub mod summary;

use crate::config::{Config, IntegratorSettings};
use crate::integrate::piecewise::PiecewiseStatistics;
use crate::integrate::{
    AnyStepper, Dopri5, Dopri5Options, IntegrateError, PiecewiseExact, PiecewiseOptions, Rk4, Statistics, Stepper,
    StopReason,
};
use crate::model::statics::{self, StaticOptions};
use crate::model::{Fault, FaultError, GearboxModel, Loads, ModelError};
use crate::telemetry::Sample;
use thiserror::Error;

/// Errors of the simulation area.
#[derive(Debug, Error)]
pub enum SimError {
    #[error("initial static equilibrium failed")]
    Initial(#[source] ModelError),
    #[error("the configured faults do not fit the gearbox")]
    Faults(#[source] FaultError),
    #[error("integration failed at tick {tick}")]
    Integrate {
        tick: u64,
        #[source]
        source: IntegrateError,
    },
}

/// Side effects of integrator steps on the gearbox (the integrators'
/// one observer trait, for the model).
pub use crate::integrate::{NoHandler, StepHandler};

/// Ignores every step but asks for a sampling period (prewarming).
struct PeriodOnly(Option<f64>);
impl StepHandler<GearboxModel> for PeriodOnly {
    fn on_step(&mut self, _: &GearboxModel, _: f64, _: f64, _: &[f64]) {}
    fn sample_period_secs(&self) -> Option<f64> {
        self.0
    }
}

/// What advances the model: a generic ODE stepper, or the exact
/// piecewise-linear stepper (which knows the model's structure).
#[allow(clippy::large_enum_variant, reason = "one per simulation, never moved per step")]
pub enum Engine {
    Generic(AnyStepper),
    Exact(Box<PiecewiseExact>),
}

impl Stepper<GearboxModel> for Engine {
    fn t(&self) -> f64 {
        match self {
            Engine::Generic(s) => Stepper::<GearboxModel>::t(s),
            Engine::Exact(s) => s.t(),
        }
    }
    fn y(&self) -> &[f64] {
        match self {
            Engine::Generic(s) => Stepper::<GearboxModel>::y(s),
            Engine::Exact(s) => s.y(),
        }
    }
    fn stats(&self) -> &Statistics {
        match self {
            Engine::Generic(s) => Stepper::<GearboxModel>::stats(s),
            Engine::Exact(s) => s.stats(),
        }
    }
    fn reset(&mut self, t: f64, y: &[f64]) {
        match self {
            Engine::Generic(s) => Stepper::<GearboxModel>::reset(s, t, y),
            Engine::Exact(s) => s.reset_state(t, y),
        }
    }
    /// The model's loads changed.
    fn invalidate(&mut self, model: &GearboxModel) {
        match self {
            Engine::Generic(s) => s.invalidate(model),
            Engine::Exact(s) => s.invalidate(model),
        }
    }
    /// The model's elements or faults changed: drop everything learnt
    /// about it (the exact stepper's probe and regimes), keep the state.
    fn rebuild(&mut self, model: &GearboxModel) {
        match self {
            Engine::Generic(s) => s.rebuild(model),
            Engine::Exact(s) => s.rebuild(model),
        }
    }
    fn step<H: StepHandler<GearboxModel>>(
        &mut self,
        model: &mut GearboxModel,
        t_stop: f64,
        handler: &mut H,
    ) -> Result<StopReason, IntegrateError> {
        match self {
            Engine::Generic(s) => s.step(model, t_stop, handler),
            Engine::Exact(s) => s.step(model, t_stop, handler),
        }
    }
}

/// Warm-up: what only the exact stepper learns (its regime propagators),
/// and how it is carried across threads (`integrate::piecewise::handoff`).
impl Engine {
    /// Whether stepping ahead leaves something worth keeping (a prewarm).
    pub fn learns(&self) -> bool {
        matches!(self, Engine::Exact(_))
    }
    /// The exact stepper's own counters.
    pub fn exact_stats(&self) -> Option<&PiecewiseStatistics> {
        match self {
            Engine::Exact(e) => Some(e.piecewise_stats()),
            Engine::Generic(_) => None,
        }
    }
    /// Zeroes the counters (what was learnt stays).
    pub fn reset_statistics(&mut self) {
        if let Engine::Exact(e) = self {
            e.reset_statistics();
        }
    }
    /// A copy at the same time and state that has learnt nothing, to run
    /// ahead on another thread; `None` when nothing would be learnt.
    pub fn fresh(&self, model: &GearboxModel) -> Option<Engine> {
        match self {
            Engine::Exact(e) => Some(Engine::Exact(Box::new(e.fresh(model)))),
            Engine::Generic(_) => None,
        }
    }
    /// Takes what `other` learnt that this one lacks; returns how many
    /// regimes.
    pub fn adopt(&mut self, other: &mut Engine) -> usize {
        match (self, other) {
            (Engine::Exact(a), Engine::Exact(b)) => a.adopt(b),
            _ => 0,
        }
    }
}

fn dopri5_for(model: &GearboxModel, rel_tol: f64, abs_tol_m: f64, max_step_secs: f64, t0: f64, y0: &[f64]) -> Dopri5 {
    let n = model.dofs();
    // Velocity tolerance: a displacement tolerance at the highest natural frequency.
    let w = model.max_omega_rad_per_s().max(1.0);
    let abs_tol = (0..2 * n)
        .map(|i| if i < n { abs_tol_m } else { abs_tol_m * w })
        .collect();
    Dopri5::new(
        Dopri5Options {
            rel_tol,
            abs_tol,
            initial_step_secs: 1e-5,
            max_step_secs,
            min_step_secs: 1e-13,
        },
        t0,
        y0,
    )
}

/// Builds the engine for `model` from the settings, starting at `(t0, y0)`.
pub fn build_engine(settings: &IntegratorSettings, model: &GearboxModel, t0: f64, y0: &[f64]) -> Engine {
    build_engine_with(settings, PiecewiseOptions::default(), model, t0, y0)
}

/// As `build_engine`, with the exact stepper's other options from `exact`
/// (its substep still comes from the settings).
pub fn build_engine_with(
    settings: &IntegratorSettings,
    exact: PiecewiseOptions,
    model: &GearboxModel,
    t0: f64,
    y0: &[f64],
) -> Engine {
    match *settings {
        IntegratorSettings::Rk4 { step_secs } => Engine::Generic(AnyStepper::Rk4(Rk4::new(step_secs, t0, y0))),
        IntegratorSettings::Dopri5 {
            rel_tol,
            abs_tol_m,
            max_step_secs,
        } => Engine::Generic(AnyStepper::Dopri5(dopri5_for(
            model,
            rel_tol,
            abs_tol_m,
            max_step_secs,
            t0,
            y0,
        ))),
        IntegratorSettings::Exact {
            substep_secs,
            rel_tol,
            abs_tol_m,
            max_step_secs,
        } => {
            let fallback = dopri5_for(model, rel_tol, abs_tol_m, max_step_secs.min(substep_secs), t0, y0);
            let opts = PiecewiseOptions { substep_secs, ..exact };
            Engine::Exact(Box::new(PiecewiseExact::new(model, opts, fallback, t0, y0)))
        }
    }
}

/// Static equilibrium at `t = 0` under the steady loads (mean stiffness,
/// zero velocity): the state every run starts from.
pub fn initial_state(model: &GearboxModel) -> Result<Vec<f64>, ModelError> {
    let s = statics::solve(model, 0.0, &StaticOptions::default(), None)?;
    let mut y = s.x;
    y.resize(2 * model.dofs(), 0.0);
    Ok(y)
}

/// A running simulation.
pub struct Simulation {
    model: GearboxModel,
    engine: Engine,
    tick_secs: f64,
    tick: u64,
    /// Distributed-fault onsets met (each rebuilt the stepper).
    structure_changes: u64,
}

impl Simulation {
    pub fn new(config: &Config) -> Result<Self, SimError> {
        Self::with_engine(config, |model, y0| build_engine(&config.integrator, model, 0.0, y0))
    }

    /// As `new`, with the engine built by `build` from the model and the
    /// initial state (benchmarks and tests that set stepper options the
    /// configuration does not expose).
    pub fn with_engine(config: &Config, build: impl FnOnce(&GearboxModel, &[f64]) -> Engine) -> Result<Self, SimError> {
        let mut model = GearboxModel::new(config.model.clone());
        // Only the outputs the configured sensors read (`model::outputs`).
        model.set_output_set(config.sensors.output_set());
        // Faults with onset 0 are part of the initial equilibrium.
        model.set_faults(&config.faults).map_err(SimError::Faults)?;
        let y0 = initial_state(&model).map_err(SimError::Initial)?;
        let engine = build(&model, &y0);
        Ok(Simulation {
            model,
            engine,
            tick_secs: 1.0 / config.simulation.tick_rate_hz,
            tick: 0,
            structure_changes: 0,
        })
    }

    /// A copy at the current time and state with the exact stepper's
    /// settings but none of its regimes (cheap to make), to run ahead on
    /// another thread and hand what it learns to
    /// [`adopt_regimes`](Self::adopt_regimes); `None` with a generic stepper.
    pub fn fresh_copy(&self) -> Option<Simulation> {
        Some(Simulation {
            model: self.model.clone(),
            engine: self.engine.fresh(&self.model)?,
            tick_secs: self.tick_secs,
            tick: self.tick,
            structure_changes: self.structure_changes,
        })
    }

    /// Takes the regime propagators `other` built that this run lacks (see
    /// `PiecewiseExact::adopt`); `other` must simulate the same model, which
    /// the caller vouches for. Returns how many.
    pub fn adopt_regimes(&mut self, other: &mut Simulation) -> usize {
        self.engine.adopt(&mut other.engine)
    }

    pub fn model(&self) -> &GearboxModel {
        &self.model
    }

    /// Distributed-fault onsets met so far: each changed the elements and
    /// rebuilt the stepper (its regimes are gone).
    pub fn structure_changes(&self) -> u64 {
        self.structure_changes
    }

    /// Regime propagators the exact stepper built (a prewarm's included;
    /// not those adopted); 0 with a generic stepper.
    pub fn regimes_built(&self) -> u64 {
        self.engine.exact_stats().map_or(0, |p| p.regimes_built)
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    pub fn tick_secs(&self) -> f64 {
        self.tick_secs
    }
    pub fn t_secs(&self) -> f64 {
        self.engine.t()
    }
    pub fn state(&self) -> &[f64] {
        self.engine.y()
    }
    pub fn stats(&self) -> &Statistics {
        self.engine.stats()
    }
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// New loads from the next step on.
    pub fn set_loads(&mut self, loads: Loads) {
        self.model.set_loads(loads);
        self.engine.invalidate(&self.model);
    }

    /// Replaces every fault from the current time on, all or nothing.
    /// Faults whose onset has passed act at once; later ones at their onset,
    /// exactly (the state is continuous across). Returns whether the list
    /// changed: the same list again keeps the exact stepper's regimes (a
    /// scenario hands its list over at its first tick, after the prewarm).
    pub fn set_faults(&mut self, faults: &[Fault]) -> Result<bool, FaultError> {
        if self.model.faults() == faults {
            return Ok(false);
        }
        self.model.set_faults(faults)?;
        self.model.set_structure_time(self.engine.t());
        self.engine.rebuild(&self.model);
        Ok(true)
    }

    /// Stops exactly at the next distributed-fault onset and applies it.
    fn structure_stop(&self, stop: f64) -> f64 {
        stop.min(self.model.next_structure_change_secs())
    }

    /// Advances to the next tick time `(tick + 1) / rate`, exactly.
    pub fn advance_tick<H: StepHandler<GearboxModel>>(&mut self, handler: &mut H) -> Result<(), SimError> {
        // Tick times by multiplication: no accumulated drift.
        let t_next = (self.tick + 1) as f64 * self.tick_secs;
        while self.engine.t() < t_next {
            // A distributed-fault onset before the tick: stop there exactly.
            let stop = self.structure_stop(t_next);
            loop {
                let reason =
                    self.engine
                        .step(&mut self.model, stop, handler)
                        .map_err(|source| SimError::Integrate {
                            tick: self.tick,
                            source,
                        })?;
                if reason == StopReason::StopTimeReached {
                    if self.model.set_structure_time(self.engine.t()) {
                        self.engine.rebuild(&self.model);
                        self.structure_changes += 1;
                    }
                    break;
                }
            }
        }
        self.tick += 1;
        Ok(())
    }

    /// Runs `secs` ahead and comes back to the current state, keeping only
    /// what the engine learnt (the exact stepper's regime propagators), so a
    /// real-time run does not pay for building them on its first cycle.
    /// Stops short of the next distributed-fault onset (its regimes are met
    /// as they come).
    /// A no-op for the generic steppers.
    /// `sample_period_secs`: that of the handler the run will use (the
    /// exact stepper's propagators depend on it).
    pub fn prewarm(&mut self, secs: f64, sample_period_secs: Option<f64>) -> Result<(), SimError> {
        self.prewarm_unless(secs, sample_period_secs, &std::sync::atomic::AtomicBool::new(false))
            .map(|_| ())
    }

    /// [`prewarm`](Self::prewarm), giving up (returning `Ok(false)`) at the
    /// first tick boundary at which `cancel` is set: a copy running ahead
    /// on another thread must stop within a tick of its run's end.
    pub fn prewarm_unless(
        &mut self,
        secs: f64,
        sample_period_secs: Option<f64>,
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Result<bool, SimError> {
        if !self.engine.learns() {
            return Ok(true);
        }
        let (t, y, tick) = (self.t_secs(), self.state().to_vec(), self.tick);
        // Not past a distributed-fault onset: the stepper is rebuilt there,
        // and again on the way back, which would leave it nothing.
        // (A tick ending at the onset applies it.)
        let before_onset = ((self.model.next_structure_change_secs() - t) / self.tick_secs).ceil() - 1.0;
        let ticks = (secs / self.tick_secs).round().min(before_onset).max(0.0) as u64;
        for _ in 0..ticks {
            if cancel.load(std::sync::atomic::Ordering::Relaxed) {
                return Ok(false);
            }
            self.advance_tick(&mut PeriodOnly(sample_period_secs))?;
        }
        self.engine.reset(t, &y);
        if self.model.set_structure_time(t) {
            self.engine.rebuild(&self.model);
        }
        self.engine.reset_statistics();
        self.tick = tick;
        Ok(true)
    }

    /// Writes the current state into a preallocated sample.
    pub fn fill_sample(&self, s: &mut Sample) {
        s.fill(&self.model, self.tick, self.engine.t(), self.engine.y());
    }
}
