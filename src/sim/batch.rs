//! Batch runs: a whole simulation as fast as possible, summarised
//! (`gearbox-sim simulate`, the dynamics tests).

use super::summary::{RunSummary, SummaryAccumulator};
use super::{SimError, Simulation, StepHandler};
use crate::config::Config;
use crate::integrate::piecewise::PiecewiseStatistics;
use crate::integrate::Statistics;
use crate::model::GearboxModel;
use crate::telemetry::Sample;
use serde::Serialize;

/// What a batch run reports (`simulate --summary-json` writes it).
#[derive(Debug, Serialize)]
pub struct SimulateReport {
    pub summary: RunSummary,
    pub integrator: Statistics,
    /// Counters of the exact piecewise-linear stepper, when it is used.
    pub exact_stepper: Option<PiecewiseStatistics>,
    pub ticks: u64,
    pub wall_secs: f64,
    pub real_time_factor: f64,
}

/// How often [`simulate_with`] reports progress, in ticks.
pub const PROGRESS_EVERY_TICKS: u64 = 1000;

/// Runs `duration_secs` of simulated time; `handler` sees every integrator
/// step and `on_tick` every tick's sample, with the handler. `progress`
/// gets `(ticks done, ticks in all)` every [`PROGRESS_EVERY_TICKS`] ticks
/// and once at the end.
pub fn simulate_with<H: StepHandler<GearboxModel>, E: From<SimError>>(
    cfg: &Config,
    duration_secs: f64,
    handler: &mut H,
    on_tick: impl FnMut(&Sample, &mut H) -> Result<(), E>,
    progress: impl FnMut(u64, u64),
) -> Result<SimulateReport, E> {
    simulate_with_inputs(cfg, duration_secs, |_| Ok(()), handler, on_tick, progress)
}

/// As [`simulate_with`], with `inputs` setting the loads (and faults) of
/// each tick on the simulation before it is advanced (a scenario).
pub fn simulate_with_inputs<H: StepHandler<GearboxModel>, E: From<SimError>>(
    cfg: &Config,
    duration_secs: f64,
    mut inputs: impl FnMut(&mut Simulation) -> Result<(), E>,
    handler: &mut H,
    mut on_tick: impl FnMut(&Sample, &mut H) -> Result<(), E>,
    mut progress: impl FnMut(u64, u64),
) -> Result<SimulateReport, E> {
    let mut sim = Simulation::new(cfg)?;
    let ticks = (duration_secs / sim.tick_secs()).round() as u64;
    let mut acc = SummaryAccumulator::new(sim.model());
    let mut sample = Sample::for_model(sim.model());
    let start = std::time::Instant::now();
    for k in 0..ticks {
        inputs(&mut sim)?;
        sim.advance_tick(&mut (&mut acc, &mut *handler))?;
        sim.fill_sample(&mut sample);
        on_tick(&sample, handler)?;
        if k % PROGRESS_EVERY_TICKS == 0 {
            progress(k, ticks);
        }
    }
    progress(ticks, ticks);
    let wall = start.elapsed().as_secs_f64();
    Ok(SimulateReport {
        summary: acc.finish(),
        integrator: sim.stats().clone(),
        exact_stepper: sim.engine().exact_stats().cloned(),
        ticks,
        wall_secs: wall,
        real_time_factor: sim.t_secs() / wall.max(1e-12),
    })
}
