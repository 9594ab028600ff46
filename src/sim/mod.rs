//! The simulation loop: a model, a stepper and a tick clock. `advance_tick`
//! moves the state to the next tick time exactly, reporting every
//! integrator step to a [`StepHandler`] (for peaks that fall between ticks).

pub mod batch;
pub mod summary;

use crate::config::{Config, IntegratorSettings};
use crate::integrate::{
    AnyStepper, Dopri5, Dopri5Options, IntegrateError, OdeSystem, PiecewiseExact, PiecewiseOptions, Rk4, SampleKind,
    Statistics, Stepper, StopReason,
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

/// Side effects of integrator steps (rapier's event-handler pattern).
pub trait StepHandler {
    /// After every accepted integrator step; `y` is the state at `t`.
    fn on_step(&mut self, model: &GearboxModel, t_prev: f64, t: f64, y: &[f64]);
    /// A sampling period (s): [`on_sample`](Self::on_sample) is called at
    /// its multiples.
    fn sample_period_secs(&self) -> Option<f64> {
        None
    }
    /// Whether [`on_sample`](Self::on_sample) needs the whole state; else
    /// only [`on_outputs`](Self::on_outputs) is called, which the exact
    /// stepper produces at a fraction of the cost.
    fn sample_states(&self) -> bool {
        false
    }
    /// At every multiple `t` of the sampling period, in order, when
    /// [`sample_states`](Self::sample_states), with the state `y = [x, v]`
    /// and the accelerations `a` there. With the exact stepper these are
    /// the exact values at `t`; with the generic ones, those of the first
    /// step end at or past `t`.
    fn on_sample(&mut self, _model: &GearboxModel, _t: f64, _y: &[f64], _a: &[f64]) {}
    /// At the same times, the model's outputs there (`model::outputs`).
    fn on_outputs(&mut self, _model: &GearboxModel, _t: f64, _o: &[f64]) {}
    /// Several sample times of one step at once, in order, with
    /// `model.output_count()` outputs per time (what the exact stepper
    /// produces per window); by default, one
    /// [`on_outputs`](Self::on_outputs) per time.
    fn on_output_batch(&mut self, model: &GearboxModel, times: &[f64], outputs: &[f64]) {
        let k = model.output_count();
        for (&t, o) in times.iter().zip(outputs.chunks_exact(k)) {
            self.on_outputs(model, t, o);
        }
    }
}

/// Both handlers see every step, in order.
impl<A: StepHandler, B: StepHandler> StepHandler for (&mut A, &mut B) {
    fn on_step(&mut self, model: &GearboxModel, t_prev: f64, t: f64, y: &[f64]) {
        self.0.on_step(model, t_prev, t, y);
        self.1.on_step(model, t_prev, t, y);
    }
    fn sample_period_secs(&self) -> Option<f64> {
        // One sampling stream: the first handler's, else the second's.
        self.0.sample_period_secs().or(self.1.sample_period_secs())
    }
    fn sample_states(&self) -> bool {
        self.0.sample_states() || self.1.sample_states()
    }
    fn on_sample(&mut self, model: &GearboxModel, t: f64, y: &[f64], a: &[f64]) {
        self.0.on_sample(model, t, y, a);
        self.1.on_sample(model, t, y, a);
    }
    fn on_outputs(&mut self, model: &GearboxModel, t: f64, o: &[f64]) {
        self.0.on_outputs(model, t, o);
        self.1.on_outputs(model, t, o);
    }
    fn on_output_batch(&mut self, model: &GearboxModel, times: &[f64], outputs: &[f64]) {
        self.0.on_output_batch(model, times, outputs);
        self.1.on_output_batch(model, times, outputs);
    }
}

/// `None` ignores every step.
impl<H: StepHandler> StepHandler for Option<H> {
    fn on_step(&mut self, model: &GearboxModel, t_prev: f64, t: f64, y: &[f64]) {
        if let Some(h) = self {
            h.on_step(model, t_prev, t, y);
        }
    }
    fn sample_period_secs(&self) -> Option<f64> {
        self.as_ref().and_then(|h| h.sample_period_secs())
    }
    fn sample_states(&self) -> bool {
        self.as_ref().is_some_and(|h| h.sample_states())
    }
    fn on_sample(&mut self, model: &GearboxModel, t: f64, y: &[f64], a: &[f64]) {
        if let Some(h) = self {
            h.on_sample(model, t, y, a);
        }
    }
    fn on_outputs(&mut self, model: &GearboxModel, t: f64, o: &[f64]) {
        if let Some(h) = self {
            h.on_outputs(model, t, o);
        }
    }
    fn on_output_batch(&mut self, model: &GearboxModel, times: &[f64], outputs: &[f64]) {
        if let Some(h) = self {
            h.on_output_batch(model, times, outputs);
        }
    }
}

/// Ignores every step but asks for a sampling period (prewarming).
struct PeriodOnly(Option<f64>);
impl StepHandler for PeriodOnly {
    fn on_step(&mut self, _: &GearboxModel, _: f64, _: f64, _: &[f64]) {}
    fn sample_period_secs(&self) -> Option<f64> {
        self.0
    }
}

/// Ignores every step.
pub struct NoHandler;
impl StepHandler for NoHandler {
    fn on_step(&mut self, _: &GearboxModel, _: f64, _: f64, _: &[f64]) {}
}

/// What advances the model: a generic ODE stepper, or the exact
/// piecewise-linear stepper (which knows the model's structure).
#[allow(clippy::large_enum_variant, reason = "one per simulation, never moved per step")]
pub enum Engine {
    Generic(AnyStepper),
    Exact(Box<PiecewiseExact>),
}

impl Engine {
    pub fn t(&self) -> f64 {
        match self {
            Engine::Generic(s) => s.t(),
            Engine::Exact(s) => s.t(),
        }
    }
    pub fn y(&self) -> &[f64] {
        match self {
            Engine::Generic(s) => s.y(),
            Engine::Exact(s) => s.y(),
        }
    }
    pub fn stats(&self) -> &Statistics {
        match self {
            Engine::Generic(s) => s.stats(),
            Engine::Exact(s) => s.stats(),
        }
    }
    pub fn step(&mut self, model: &mut GearboxModel, t_stop: f64) -> Result<StopReason, IntegrateError> {
        match self {
            Engine::Generic(s) => s.step(model, t_stop),
            Engine::Exact(s) => s.step(model, t_stop),
        }
    }
    /// The model's loads changed.
    pub fn invalidate(&mut self, model: &GearboxModel) {
        match self {
            Engine::Generic(s) => s.invalidate(),
            Engine::Exact(s) => s.invalidate(model),
        }
    }
    /// The model's elements or faults changed: drop everything learnt
    /// about it (the exact stepper's probe and regimes), keep the state.
    pub fn rebuild(&mut self, model: &GearboxModel) {
        match self {
            Engine::Generic(s) => s.invalidate(),
            Engine::Exact(s) => s.rebuild(model),
        }
    }
    pub fn reset(&mut self, t: f64, y: &[f64]) {
        match self {
            Engine::Generic(s) => s.reset(t, y),
            Engine::Exact(s) => s.reset(t, y),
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
    /// Generic steppers: index of the next sample time, and a right-hand
    /// side buffer for the accelerations there.
    next_sample: u64,
    dy: Vec<f64>,
    /// The model's outputs at a sample time (from a state).
    outputs: Vec<f64>,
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
        let dy = vec![0.0; 2 * model.dofs()];
        let outputs = vec![0.0; model.output_count()];
        Ok(Simulation {
            model,
            engine,
            tick_secs: 1.0 / config.simulation.tick_rate_hz,
            tick: 0,
            next_sample: 1,
            dy,
            outputs,
            structure_changes: 0,
        })
    }

    /// A copy at the current time and state with the exact stepper's
    /// settings but none of its regimes (cheap to make), to run ahead on
    /// another thread and hand what it learns to
    /// [`adopt_regimes`](Self::adopt_regimes); `None` with a generic stepper.
    pub fn fresh_copy(&self) -> Option<Simulation> {
        let Engine::Exact(e) = &self.engine else {
            return None;
        };
        Some(Simulation {
            model: self.model.clone(),
            engine: Engine::Exact(Box::new(e.fresh(&self.model))),
            tick_secs: self.tick_secs,
            tick: self.tick,
            next_sample: self.next_sample,
            dy: self.dy.clone(),
            outputs: self.outputs.clone(),
            structure_changes: self.structure_changes,
        })
    }

    /// Takes the regime propagators `other` built that this run lacks (see
    /// `PiecewiseExact::adopt`); `other` must simulate the same model, which
    /// the caller vouches for. Returns how many.
    pub fn adopt_regimes(&mut self, other: &mut Simulation) -> usize {
        match (&mut self.engine, &mut other.engine) {
            (Engine::Exact(a), Engine::Exact(b)) => a.adopt(b),
            _ => 0,
        }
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
        match &self.engine {
            Engine::Exact(e) => e.piecewise_stats().regimes_built,
            Engine::Generic(_) => 0,
        }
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
    pub fn advance_tick<H: StepHandler>(&mut self, handler: &mut H) -> Result<(), SimError> {
        // Tick times by multiplication: no accumulated drift.
        let t_next = (self.tick + 1) as f64 * self.tick_secs;
        // The exact stepper gives the state at every sample time of the
        // handler inside its steps, from the exact solution; the generic
        // steppers keep their own steps (a sampler then reads the first
        // step end past each time).
        let period = handler.sample_period_secs();
        let states = handler.sample_states();
        if let Engine::Exact(e) = &mut self.engine {
            let kind = if states {
                SampleKind::States
            } else {
                SampleKind::Outputs
            };
            e.set_sampling(period, kind, self.outputs.len());
        }
        let n = self.model.dofs();
        while self.engine.t() < t_next {
            // A distributed-fault onset before the tick: stop there exactly.
            let stop = self.structure_stop(t_next);
            loop {
                let t_prev = self.engine.t();
                let reason = self
                    .engine
                    .step(&mut self.model, stop)
                    .map_err(|source| SimError::Integrate {
                        tick: self.tick,
                        source,
                    })?;
                handler.on_step(&self.model, t_prev, self.engine.t(), self.engine.y());
                match (&self.engine, period) {
                    (Engine::Exact(e), _) if states => {
                        let (times, states, accels) = e.samples();
                        for ((&t, y), a) in times.iter().zip(states.chunks_exact(2 * n)).zip(accels.chunks_exact(n)) {
                            handler.on_sample(&self.model, t, y, a);
                            self.model.outputs_from_state(y, a, &mut self.outputs);
                            handler.on_outputs(&self.model, t, &self.outputs);
                        }
                    }
                    (Engine::Exact(e), _) => {
                        let (times, outputs) = e.sample_outputs();
                        if !times.is_empty() {
                            handler.on_output_batch(&self.model, times, outputs);
                        }
                    }
                    (Engine::Generic(g), Some(p)) => {
                        // The first step end at or past each sample time.
                        let t = g.t();
                        if t + 1e-9 * p >= self.next_sample as f64 * p {
                            self.next_sample = (t / p + 1e-6).floor() as u64 + 1;
                            self.model.rhs(t, g.y(), &mut self.dy);
                            handler.on_sample(&self.model, t, g.y(), &self.dy[n..]);
                            self.model.outputs_from_state(g.y(), &self.dy[n..], &mut self.outputs);
                            handler.on_outputs(&self.model, t, &self.outputs);
                        }
                    }
                    (Engine::Generic(_), None) => {}
                }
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
        if !matches!(self.engine, Engine::Exact(_)) {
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
        if let Engine::Exact(e) = &mut self.engine {
            e.reset_statistics();
        }
        self.tick = tick;
        self.next_sample = sample_period_secs.map_or(1, |p| (t / p + 1e-6).floor() as u64 + 1);
        Ok(true)
    }

    /// Writes the current state into a preallocated sample.
    pub fn fill_sample(&self, s: &mut Sample) {
        s.fill(&self.model, self.tick, self.engine.t(), self.engine.y());
    }
}
