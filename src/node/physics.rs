//! The physics thread: owns the simulation, paces it against the wall
//! clock on absolute deadlines, applies commands at tick boundaries and
//! hands samples to the I/O thread through bounded channels. It never
//! blocks on I/O: a sample that cannot be delivered is dropped and counted.

use super::warmer::Warmer;
use super::{rt, Control, Counters, Fault, TickOut};
use crate::config::Config;
use crate::model::Loads;
use crate::ros::faults;
use crate::scenario::{Player, Scenario, TIME_EPS_SECS};
use crate::sensors::Sensors;
use crate::sim::{SimError, Simulation};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Settings of the physics loop.
#[derive(Debug, Clone)]
pub struct PhysicsOptions {
    /// Simulated time after which the run ends (s); `None` = until shutdown.
    pub duration_secs: Option<f64>,
    /// 1.0 = real time, 0 = as fast as possible.
    pub real_time_factor: f64,
    /// Samples are published every this many ticks.
    pub publish_every_ticks: u64,
    /// Sample rate of the sensors (Hz): `config.sensors.sample_rate_hz`,
    /// for sizing the buffers.
    pub vibration_rate_hz: f64,
    /// Displacement beyond which the state counts as blown up (m).
    pub blowup_displacement_m: f64,
    /// Wait for resume or step before the first tick.
    pub start_paused: bool,
    /// Memory lock and CPU placement.
    pub realtime: rt::RealtimeOptions,
    /// Loads and faults over time; the commands act on top (see `apply_scenario`).
    pub scenario: Option<Arc<Scenario>>,
    /// A lossless sink (the recorder) takes every published tick: at
    /// real-time factor 0 the run then waits for it instead of dropping.
    pub lossless_sink: bool,
}

/// Runs until the duration is reached, shutdown is requested, or a fault
/// (recorded in `counters.fault` while the sample channel is still open, so
/// the I/O side can report it).
#[allow(clippy::too_many_arguments, reason = "a thread's channel ends, counters, flags")]
pub fn run(
    config: &Config,
    opts: PhysicsOptions,
    controls: Receiver<Control>,
    out: Sender<TickOut>,
    pool: Receiver<TickOut>,
    pool_return: Sender<TickOut>,
    counters: Arc<Counters>,
    shutdown: Arc<AtomicBool>,
) -> Result<(), Fault> {
    let r = run_inner(config, opts, controls, &out, pool, pool_return, &counters, shutdown);
    if let Err(f) = &r {
        if let Ok(mut slot) = counters.fault.lock() {
            *slot = Some(f.to_string());
        }
    }
    drop(out);
    r
}

#[allow(clippy::too_many_arguments, reason = "`run`'s arguments, borrowed")]
fn run_inner(
    config: &Config,
    opts: PhysicsOptions,
    controls: Receiver<Control>,
    out: &Sender<TickOut>,
    pool: Receiver<TickOut>,
    pool_return: Sender<TickOut>,
    counters: &Counters,
    shutdown: Arc<AtomicBool>,
) -> Result<(), Fault> {
    // The exact samples' period (a fraction of the output's with the anti-alias filter).
    let vib_period = Some(1.0 / (config.sensors.sample_rate_hz * config.sensors.anti_alias_oversampling as f64));
    // Before the pinning and the priority, which it would inherit.
    let mut warmer = Warmer::spawn(vib_period);
    // Bumped at every change of the fault list: the warmer's results for
    // an older one are stale.
    let mut fault_gen = 0u64;
    // The CPU `rt::prepare` chose and kept the other threads off.
    let pin = counters.realtime.lock().ok().and_then(|s| s.physics_cpu);
    if let Some(cpu) = pin {
        if let Err(e) = rt::pin_current_thread(cpu) {
            if let Ok(mut setup) = counters.realtime.lock() {
                setup.physics_cpu = None;
                setup.placement = format!("not pinned: {e}");
            }
        }
    }
    let tick_secs = 1.0 / config.simulation.tick_rate_hz;
    let mut player = opts
        .scenario
        .clone()
        .map(|s| Player::new(s, config.faults.clone(), tick_secs));
    let mut sim = start(config, player.as_ref(), vib_period, &shutdown)?;
    // What the prewarm built is not built between ticks.
    let mut built_before = sim.regimes_built();
    // Faults `inject_fault` added (and `clear_faults` has not removed): a
    // scenario's updates of its own faults keep them.
    let mut injected: Vec<crate::model::Fault> = Vec::new();
    // A scenario's fault change that starts later (a growth still to
    // begin) is warmed ahead of it; looked up again whenever the list is
    // handed over or changes.
    let mut lookahead = Lookahead::Due;
    // The distributed-fault onset last warmed ahead of (once each, unless
    // a change brings an earlier one).
    let mut onset_warmed = f64::NEG_INFINITY;
    // The faults at the start (a scenario's among them, pending until their
    // onsets) are the first ground truth the faults topic carries.
    share_faults(&sim, counters);
    warm_later_onsets(&mut warmer, fault_gen, config, &sim, counters);
    let mut vib = Sensors::new(
        &config.sensors,
        sim.model(),
        Sensors::batch_secs_for(tick_secs, opts.publish_every_ticks),
    );
    let mut rtf = opts.real_time_factor;
    let mut publish_every = opts.publish_every_ticks.max(1);
    let mut paused = opts.start_paused;
    let mut steps_pending = 0u64;
    // Pacing origin: wall instant at which the simulation was at `origin_sim`.
    let mut origin_wall = Instant::now();
    let mut origin_sim = 0.0;
    let mut loads = sim.model().loads().clone();
    // The last `carrier_torque` command (the configured torque until one comes).
    let configured_torque = loads.carrier_torque_n_m;
    let mut commanded_torque = configured_torque;
    let thread_counts = ThreadCountsSince::start(counters);
    // After the prewarm, which is no real-time work (seconds of it at
    // SCHED_FIFO would spend the kernel's budget).
    let mut fifo = rt::FifoWhileIdle::start(20, Instant::now());
    counters.realtime_priority.store(fifo.is_fifo(), Ordering::Relaxed);
    loop {
        if shutdown.load(Ordering::Relaxed) {
            return Ok(());
        }
        // Commands take effect at the next tick; all pending ones are applied.
        let mut loads_changed = false;
        loop {
            let c = match controls.try_recv() {
                Ok(c) => c,
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return Ok(()),
            };
            match c {
                Control::CarrierTorque(t) => {
                    commanded_torque = t;
                    loads.carrier_torque_n_m = t;
                    loads_changed = true;
                }
                Control::AeroWrench {
                    force_x_n,
                    force_y_n,
                    torque_n_m,
                } => {
                    loads.external_force_x_n = force_x_n;
                    loads.external_force_y_n = force_y_n;
                    loads.external_torque_n_m = torque_n_m;
                    loads_changed = true;
                }
                Control::Gravity(on) => {
                    loads.gravity_enabled = on;
                    loads_changed = true;
                }
                Control::Aero(a) => {
                    loads.aero = a;
                    loads_changed = true;
                }
                Control::RealTimeFactor(f) => {
                    rtf = f;
                    origin_wall = Instant::now();
                    origin_sim = sim.t_secs();
                }
                Control::PublishEveryTicks(k) => publish_every = k.max(1),
                Control::Pause => paused = true,
                Control::Resume => {
                    paused = false;
                    origin_wall = Instant::now();
                    origin_sim = sim.t_secs();
                }
                Control::Step => steps_pending += 1,
                Control::Reset => {
                    if let Some(p) = player.as_mut() {
                        p.reset();
                    }
                    sim = start(config, player.as_ref(), vib_period, &shutdown)?;
                    built_before = sim.regimes_built();
                    injected.clear();
                    loads = sim.model().loads().clone();
                    commanded_torque = configured_torque;
                    vib.restart(0.0);
                    origin_wall = Instant::now();
                    origin_sim = 0.0;
                    counters.resets.fetch_add(1, Ordering::Relaxed);
                    loads_changed = true;
                    fault_gen += 1;
                    lookahead = Lookahead::Due;
                    onset_warmed = f64::NEG_INFINITY;
                    // Back to the faults at the start.
                    share_faults(&sim, counters);
                    warm_later_onsets(&mut warmer, fault_gen, config, &sim, counters);
                }
                Control::InjectFault { fault, reply } => {
                    let r = faults::with_injected(sim.model().faults(), fault, sim.t_secs())
                        .and_then(|(all, f)| sim.set_faults(&all).map(|_| f).map_err(|e| e.to_string()));
                    if let Ok(f) = &r {
                        injected.push(f.clone());
                        share_faults(&sim, counters);
                        fault_gen += 1;
                        warm(&mut warmer, fault_gen, config, &sim, counters);
                    }
                    // A reply slot of one per request: never blocks.
                    let _ = reply.try_send(r);
                }
                Control::ClearFaults { names, reply } => {
                    let r = faults::without(sim.model().faults(), &names)
                        .and_then(|(rest, gone)| sim.set_faults(&rest).map(|_| gone).map_err(|e| e.to_string()));
                    if let Ok(gone) = &r {
                        injected.retain(|f| !gone.contains(&f.name));
                        share_faults(&sim, counters);
                        fault_gen += 1;
                        warm(&mut warmer, fault_gen, config, &sim, counters);
                    }
                    let _ = reply.try_send(r);
                }
            }
        }
        if loads_changed && player.is_none() {
            sim.set_loads(loads.clone());
        }
        if paused && steps_pending == 0 {
            // Idle without spinning; controls wake us within 5 ms.
            let asleep = Instant::now();
            std::thread::sleep(Duration::from_millis(5));
            fifo.slept(asleep.elapsed());
            check_fifo(&mut fifo, counters);
            continue;
        }
        let stepping = paused && steps_pending > 0;
        if stepping {
            steps_pending -= 1;
        }
        let compute_start = Instant::now();
        if let Some(p) = player.as_mut() {
            if apply_scenario(p, &injected, &mut sim, &mut loads, commanded_torque - configured_torque)? {
                // Ground truth: the faults topic follows the scenario (onsets, growth).
                share_faults(&sim, counters);
                fault_gen += 1;
                warm_after_change(&mut warmer, Some(p), &injected, fault_gen, config, &sim, counters);
                lookahead = Lookahead::Due;
            }
            if let Some((at, next)) = lookahead.poll(p, sim.t_secs()) {
                let next = next.into_iter().chain(injected.iter().cloned()).collect();
                warm_ahead(&mut warmer, at, next, None, warm_secs(config, &sim), &sim, counters);
            }
        }
        let onset = sim.model().next_structure_change_secs();
        if onset != onset_warmed && sim.t_secs() >= onset - LOOKAHEAD_LEAD_SECS {
            onset_warmed = onset;
            warm_onset(&mut warmer, onset, config, &sim, counters);
        }
        let warmed = warmer.adopt_into(fault_gen, &mut sim);
        if warmed > 0 {
            counters.warmed_regimes.fetch_add(warmed as u64, Ordering::Relaxed);
        }
        let structure = sim.structure_changes();
        if let Err(e) = sim.advance_tick(&mut vib) {
            return Err(blowup(&e, sim.t_secs()));
        }
        if sim.structure_changes() != structure {
            // A distributed fault's onset rebuilt the stepper: what the
            // warmer has or runs is of the elements before it.
            // With a growth updating every tick or two no copy is in time,
            // but one of this list still brings the regimes of the new
            // elements that the growth leaves alone.
            fault_gen += 1;
            let growth = player
                .as_ref()
                .filter(|p| in_time(p.next_fault_change_secs(sim.t_secs()), &sim));
            warm_after_change(&mut warmer, growth, &injected, fault_gen, config, &sim, counters);
        }
        counters
            .regimes_built
            .store(sim.regimes_built() - built_before, Ordering::Relaxed);
        counters
            .compute_ns
            .fetch_add(compute_start.elapsed().as_nanos() as u64, Ordering::Relaxed);
        let t = sim.t_secs();
        let x_max = sim.state()[..sim.model().dofs()]
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        if !x_max.is_finite() || x_max > opts.blowup_displacement_m {
            return Err(Fault::BlowUp {
                t_secs: t,
                detail: format!(
                    "largest displacement {x_max:.3e} m exceeds {} m",
                    opts.blowup_displacement_m
                ),
            });
        }
        counters.ticks.fetch_add(1, Ordering::Relaxed);
        if sim.tick() % 1024 == 0 {
            // A syscall of about a microsecond, about once a second.
            thread_counts.store();
        }
        let overflow = vib.take_overflow();
        if overflow > 0 {
            counters
                .dropped_vibration_samples
                .fetch_add(overflow, Ordering::Relaxed);
        }
        counters.sim_time_ns.store((t * 1e9) as u64, Ordering::Relaxed);

        // Pace: this tick's sample is due when the wall clock reaches its sim time.
        let mut lateness_ns = 0u64;
        if rtf > 0.0 && !stepping {
            let due = origin_wall + Duration::from_secs_f64((t - origin_sim) / rtf);
            if Instant::now() < due {
                fifo.slept(sleep_until(due));
            }
            lateness_ns = Instant::now().saturating_duration_since(due).as_nanos() as u64;
            if lateness_ns > (tick_secs / rtf * 1e9) as u64 {
                // Behind by more than a tick: caught up by not sleeping, counted.
                counters.overruns.fetch_add(1, Ordering::Relaxed);
            }
        }
        let publish = stepping || sim.tick() % publish_every == 0;
        if publish {
            // As fast as possible with a recorder: paced by the slowest
            // lossless sink (issue 32), whose buffers come back to the pool;
            // a shutdown ends the wait.
            let lossless = rtf == 0.0 && opts.lossless_sink;
            match take_buffer(&pool, lossless, &shutdown) {
                Some(mut buf) => {
                    sim.fill_sample(&mut buf.sample);
                    buf.lateness_ns = lateness_ns;
                    buf.due_wall = Instant::now();
                    buf.sensors.copy_from(vib.batch());
                    buf.integrator = sim.stats().clone();
                    buf.lossless = lossless;
                    vib.clear();
                    if let Err(b) = super::send_or_drop(out, buf, lossless, &shutdown) {
                        counters.dropped_samples.fetch_add(1, Ordering::Relaxed);
                        // Back to the pool, so no buffer is ever lost.
                        let _ = pool_return.try_send(b);
                    }
                }
                None => {
                    // No free buffer: the I/O side is behind.
                    counters.dropped_samples.fetch_add(1, Ordering::Relaxed);
                    vib.clear();
                }
            }
        }
        check_fifo(&mut fifo, counters);
        if rtf > 0.0 {
            let drift = (t - origin_sim) - origin_wall.elapsed().as_secs_f64() * rtf;
            counters.drift_ns.store((drift * 1e9) as i64, Ordering::Relaxed);
        }
        if let Some(d) = opts.duration_secs {
            if t >= d - 0.5 * tick_secs {
                return Ok(());
            }
        }
    }
}

/// The scenario's inputs of the next tick, with the commands on top: the
/// carrier torque is the scenario's plus `torque_offset_n_m` (the last
/// `carrier_torque` command minus the configured torque, so without a
/// command the scenario's torque holds and a command shifts it); the
/// `aero_load` wrench adds as always; an `aero` entry switches the aero
/// load as the `aero.enabled` parameter does (the later one holds).
/// Returns whether the fault list changed; it is the scenario's, then
/// `injected` (what `inject_fault` added during the run).
fn apply_scenario(
    p: &mut Player,
    injected: &[crate::model::Fault],
    sim: &mut Simulation,
    loads: &mut Loads,
    torque_offset_n_m: f64,
) -> Result<bool, Fault> {
    let inputs = p.next_tick(sim.t_secs());
    loads.carrier_torque_n_m = inputs.carrier_torque_n_m + torque_offset_n_m;
    if let Some(on) = inputs.aero_enabled {
        loads.aero.enabled = on;
    }
    if *loads != *sim.model().loads() {
        sim.set_loads(loads.clone());
    }
    if !inputs.faults_changed {
        return Ok(false);
    }
    // The first tick hands over the list `start` set: no change there.
    let all: Vec<_> = p.faults().iter().chain(injected).cloned().collect();
    sim.set_faults(&all).map_err(|e| Fault::Scenario {
        t_secs: sim.t_secs(),
        detail: e.to_string(),
    })
}

/// A free sample buffer: at once, or (`lossless`) when the sinks give one
/// back, unless shutdown is requested meanwhile.
fn take_buffer(pool: &Receiver<TickOut>, lossless: bool, shutdown: &AtomicBool) -> Option<TickOut> {
    if !lossless {
        return pool.try_recv().ok();
    }
    loop {
        match pool.recv_timeout(super::SHUTDOWN_POLL) {
            Ok(b) => return Some(b),
            Err(RecvTimeoutError::Timeout) if !shutdown.load(Ordering::Relaxed) => {}
            Err(_) => return None,
        }
    }
}

/// Publishes the physics thread's page faults and preemptions since the
/// pacing started (set-up and prewarm excluded), periodically and on exit.
struct ThreadCountsSince<'a> {
    counters: &'a Counters,
    base: rt::ThreadCounts,
}

impl<'a> ThreadCountsSince<'a> {
    fn start(counters: &'a Counters) -> Self {
        ThreadCountsSince {
            counters,
            base: rt::thread_counts(),
        }
    }

    fn store(&self) {
        let (c, b) = (rt::thread_counts(), self.base);
        let n = self.counters;
        n.physics_minor_faults
            .store(c.minor_faults.saturating_sub(b.minor_faults), Ordering::Relaxed);
        n.physics_major_faults
            .store(c.major_faults.saturating_sub(b.major_faults), Ordering::Relaxed);
        n.physics_preemptions.store(
            c.involuntary_switches.saturating_sub(b.involuntary_switches),
            Ordering::Relaxed,
        );
    }
}

impl Drop for ThreadCountsSince<'_> {
    fn drop(&mut self) {
        self.store();
    }
}

/// Hands the model's faults to the I/O thread (for the faults topic).
fn share_faults(sim: &Simulation, counters: &Counters) {
    if let Ok(mut f) = counters.faults.lock() {
        f.t_secs = sim.t_secs();
        f.faults.clear();
        f.faults.extend_from_slice(sim.model().faults());
    }
    counters.faults_version.fetch_add(1, Ordering::Release);
}

fn blowup(e: &SimError, t: f64) -> Fault {
    Fault::BlowUp {
        t_secs: t,
        detail: format!("{e:#}"),
    }
}

/// Sleeps to shortly before `due`, then spins: `thread::sleep` overshoots by
/// tens of microseconds, more than the lateness budget allows.
///
/// The margin was measured on a loaded 2-CPU VM (SCHED_FIFO, 20 s runs):
/// the wake-up overshoot of the sleep is 12-15 us at the median and 20-70 us
/// at p99; what exceeds 150 us (0.04-0.7% of sleeps) is mostly beyond 300 us
/// (the platform holding the CPU for milliseconds), which no margin short
/// of spinning the whole tick would cover.
/// Returns how long it slept (without the spin at the end).
fn sleep_until(due: Instant) -> Duration {
    const SPIN: Duration = Duration::from_micros(150);
    let now = Instant::now();
    let mut slept = Duration::ZERO;
    if due > now + SPIN {
        std::thread::sleep(due - now - SPIN);
        slept = now.elapsed();
    }
    while Instant::now() < due {
        std::hint::spin_loop();
    }
    slept
}

/// Gives up or retakes SCHED_FIFO by the last window's idle time (see
/// [`rt::FifoWhileIdle`]) and reports it once per window.
fn check_fifo(fifo: &mut rt::FifoWhileIdle, counters: &Counters) {
    if !fifo.check(Instant::now()) {
        return;
    }
    counters.realtime_priority.store(fifo.is_fifo(), Ordering::Relaxed);
    counters
        .realtime_priority_yields
        .store(fifo.yields(), Ordering::Relaxed);
}

/// A simulation at `t = 0` with the faults of the start (the scenario's,
/// if any, with theirs), prewarmed for them: set after the prewarm, the
/// list would throw the regimes it built away. A shutdown cuts the
/// prewarm short (the loop then ends at once).
fn start(
    config: &Config,
    player: Option<&Player>,
    vib_period: Option<f64>,
    shutdown: &AtomicBool,
) -> Result<Simulation, Fault> {
    let mut sim = Simulation::new(config).map_err(|e| Fault::Start(format!("{e:#}")))?;
    if let Some(p) = player {
        sim.set_faults(p.faults()).map_err(|e| Fault::Scenario {
            t_secs: 0.0,
            detail: e.to_string(),
        })?;
    }
    // Ahead and back (see `prewarm_secs`): the first real-time cycles then
    // find every regime propagator built.
    sim.prewarm_unless(prewarm_secs(config, &sim), vib_period, shutdown)
        .map_err(|e| Fault::Start(format!("{e:#}")))?;
    Ok(sim)
}

/// How far `prewarm` runs: one carrier cycle, at most 10 s; with a tooth
/// crack or spall [`TOOTH_FAULT_PREWARM_SECS`].
fn prewarm_secs(config: &Config, sim: &Simulation) -> f64 {
    if has_tooth_fault(sim) {
        TOOTH_FAULT_PREWARM_SECS
    } else {
        config.model.carrier_period_secs().min(10.0)
    }
}

/// A tooth crack or spall meets the other meshes' stiffness phases in new
/// combinations (new regimes) for about this long (the paper example with
/// a sun-tooth crack: 339 regimes by 10 s, none more by 60 s; one carrier
/// cycle there is 2 s).
const TOOTH_FAULT_PREWARM_SECS: f64 = 10.0;

fn has_tooth_fault(sim: &Simulation) -> bool {
    sim.model().faults().iter().any(|f| f.kind.is_tooth_fault())
}

/// After a change of the fault list or of the elements (generation
/// `gen`), which rebuilt the stepper: the regimes are built ahead on the
/// warmer's thread, as far as the prewarm goes and up to 10 s past the
/// latest tooth-fault onset still to come.
fn warm(warmer: &mut Warmer, gen: u64, config: &Config, sim: &Simulation, counters: &Counters) {
    if !warmer.request(gen, warm_secs(config, sim), sim) {
        counters.warm_requests_skipped.fetch_add(1, Ordering::Relaxed);
    }
}

/// After a change of the fault list or of the elements (generation
/// `gen`). With a scenario's fault growing, the list changes again at its
/// next update: a copy of this list would come back for a list gone by,
/// so the copy runs with the next one, up to the update after it. Past a
/// growth's last update it runs `LOOKAHEAD_LEAD_SECS` on, as long as the
/// warm-up started at that update takes to come back: before, the regimes
/// met in between were built between ticks. Else a warm-up of this list.
/// None for an update a tick or two away (see `warm_ahead`).
#[allow(clippy::too_many_arguments, reason = "the physics loop's parts")]
fn warm_after_change(
    warmer: &mut Warmer,
    player: Option<&Player>,
    injected: &[crate::model::Fault],
    gen: u64,
    config: &Config,
    sim: &Simulation,
    counters: &Counters,
) {
    let now = sim.t_secs();
    match player.and_then(|p| Some((p, p.next_fault_change(now)?))) {
        Some((p, (at, next))) => {
            let next = next.into_iter().chain(injected.iter().cloned()).collect();
            let on = if p.changes_after(at) {
                at - now
            } else {
                LOOKAHEAD_LEAD_SECS
            };
            let secs = (at - now + on).min(warm_secs(config, sim));
            warm_ahead(warmer, at, next, None, secs, sim, counters);
        }
        None => warm(warmer, gen, config, sim, counters),
    }
}

/// The regimes of a change at `at` to the fault list `faults` (a growing
/// fault's next update, a growth's first, a distributed onset), built by a
/// copy with `copy_faults` (`faults` if `None`) over the next `secs` and
/// held until the change. They differ from the live run's only in what the
/// change touches; each is checked when first used. None for a change a
/// tick or two away: no time for it.
fn warm_ahead(
    warmer: &mut Warmer,
    at: f64,
    faults: Vec<crate::model::Fault>,
    copy_faults: Option<Vec<crate::model::Fault>>,
    secs: f64,
    sim: &Simulation,
    counters: &Counters,
) {
    if in_time(at, sim) && !warmer.request_ahead(at, faults, copy_faults, secs, sim) {
        counters.warm_requests_skipped.fetch_add(1, Ordering::Relaxed);
    }
}

/// A copy for a change at `at` can be back by then (not a tick or two away).
fn in_time(at: f64, sim: &Simulation) -> bool {
    at - sim.t_secs() > 2.5 * sim.tick_secs()
}

/// A distributed fault's onset (at `onset`) changes the elements and so
/// every regime they enter: a copy on which the faults of that onset act
/// already builds the regimes of the new elements before it, held until
/// the onset (`LOOKAHEAD_LEAD_SECS` ahead, as far as a warm-up goes).
fn warm_onset(warmer: &mut Warmer, onset: f64, config: &Config, sim: &Simulation, counters: &Counters) {
    let faults = sim.model().faults().to_vec();
    let now: Vec<_> = faults
        .iter()
        .cloned()
        .map(|mut f| {
            if !f.kind.is_tooth_fault() && f.onset_secs == onset {
                f.onset_secs = sim.t_secs();
            }
            f
        })
        .collect();
    warm_ahead(warmer, onset, faults, Some(now), warm_secs(config, sim), sim, counters);
}

/// A scenario's next fault change that does not follow an update in
/// progress (the first update of a growth, `Player::later_fault_change`):
/// a copy with the list it brings runs as far as a warm-up does, from
/// `LOOKAHEAD_LEAD_SECS` (or one update interval, if longer) before it, so
/// that it is back by then; its result is held until the change.
#[derive(Debug, PartialEq)]
enum Lookahead {
    /// To be looked up at the next tick (the list was handed over or changed).
    Due,
    /// The change at `at` with the scenario's list then, warmed from `from`.
    At {
        from: f64,
        at: f64,
        faults: Vec<crate::model::Fault>,
    },
    None,
}

/// About four times what a 10 s warm-up with a tooth fault and 51.2 kHz
/// sensors takes (0.5 s of CPU).
const LOOKAHEAD_LEAD_SECS: f64 = 2.0;

impl Lookahead {
    /// After the tick's scenario inputs at `t_secs`: the change to warm now,
    /// if its time has come (once per change).
    fn poll(&mut self, p: &Player, t_secs: f64) -> Option<(f64, Vec<crate::model::Fault>)> {
        if let Lookahead::Due = self {
            *self = match (p.later_fault_change(t_secs), p.scenario().growth_update_secs) {
                (Some((at, faults)), Some(h)) => Lookahead::At {
                    from: at - h.max(LOOKAHEAD_LEAD_SECS),
                    at,
                    faults,
                },
                _ => Lookahead::None,
            };
        }
        if !matches!(self, Lookahead::At { from, .. } if t_secs >= *from - TIME_EPS_SECS) {
            return None;
        }
        match std::mem::replace(self, Lookahead::None) {
            Lookahead::At { at, faults, .. } => Some((at, faults)),
            _ => None,
        }
    }
}

/// At the start: a tooth fault whose onset is to come (a scenario's, or a
/// configured one with `onset_s`) has regimes the prewarm's 10 s from the
/// start may not reach; the warmer runs to 10 s past it in the background.
fn warm_later_onsets(warmer: &mut Warmer, gen: u64, config: &Config, sim: &Simulation, counters: &Counters) {
    if warm_secs(config, sim) > prewarm_secs(config, sim) {
        warm(warmer, gen, config, sim, counters);
    }
}

/// How far ahead a warm-up runs: as far as the prewarm, or 10 s past the
/// latest tooth-fault onset to come, at most `MAX_WARM_AHEAD_SECS`; the copy runs at simulation
/// speed on a thread of normal priority (about a second of CPU per 25 s
/// ahead with 51.2 kHz sensors) and stops short of a distributed fault's
/// onset (`Simulation::prewarm`).
fn warm_secs(config: &Config, sim: &Simulation) -> f64 {
    let t = sim.t_secs();
    let latest = sim
        .model()
        .faults()
        .iter()
        .filter(|f| f.kind.is_tooth_fault() && f.onset_secs > t)
        .map(|f| f.onset_secs - t)
        .fold(f64::NEG_INFINITY, f64::max);
    (latest + TOOTH_FAULT_PREWARM_SECS)
        .max(prewarm_secs(config, sim))
        .min(MAX_WARM_AHEAD_SECS)
}

/// The farthest a warm-up runs ahead (s of simulated time).
const MAX_WARM_AHEAD_SECS: f64 = 600.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigSource;
    use crate::model::{FaultKind, GearRef};

    /// The default configuration and a player of scenario `yaml`.
    fn player(yaml: &str) -> (Config, Player) {
        let config = ConfigSource::default().load().unwrap();
        let s = Scenario::from_text(std::path::Path::new("s.yaml"), yaml.into(), &config).unwrap();
        let p = Player::new(Arc::new(s), config.faults.clone(), 1e-3);
        (config, p)
    }

    /// Issue 12 (the first update of a growth): a growth that begins after
    /// its crack's onset is handed to the warmer once, with the grown
    /// list, `LOOKAHEAD_LEAD_SECS` before its first update; it was met
    /// unwarmed.
    #[test]
    fn a_growth_to_come_is_warmed_once_ahead_of_its_first_update() {
        let (_, mut p) = player("seed: 1\ngrowth_update_s: 0.1\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 3.0, fault: c, duration_s: 1.0, to_severity: 0.3 }\n");
        let mut lookahead = Lookahead::Due;
        let mut handed = Vec::new();
        for k in 0..4500 {
            let t = k as f64 * 1e-3;
            if p.next_tick(t).faults_changed {
                lookahead = Lookahead::Due;
            }
            if let Some((at, faults)) = lookahead.poll(&p, t) {
                handed.push((t, at, faults));
            }
        }
        assert_eq!(handed.len(), 1, "{handed:?}");
        let (t, at, faults) = &handed[0];
        // The ramp changes the list one update after its start.
        assert!(
            (at - 3.1).abs() < 1e-9 && (t - (3.1 - LOOKAHEAD_LEAD_SECS)).abs() < 1e-9,
            "{t} {at}"
        );
        assert!((faults[0].severity - (0.1 + 0.2 * 0.1)).abs() < 1e-12, "{faults:?}");
        assert_eq!(lookahead, Lookahead::None);
    }

    /// A fault `inject_fault` added stays through a scenario's growth
    /// updates (which set the whole list); the first tick's hand-over of
    /// the list `start` set changes nothing and keeps the prewarm.
    #[test]
    fn scenario_updates_keep_the_injected_faults_and_the_prewarm() {
        let (config, mut p) = player("seed: 1\ngrowth_update_s: 0.005\ntimeline:\n  - fault: { at_s: 0.0, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 0.0, fault: c, duration_s: 0.02, to_severity: 0.3 }\n");
        let mut sim = start(&config, Some(&p), None, &AtomicBool::new(false)).unwrap();
        let prewarmed = sim.regimes_built();
        assert!(prewarmed > 0);
        let mut loads = sim.model().loads().clone();
        assert!(!apply_scenario(&mut p, &[], &mut sim, &mut loads, 0.0).unwrap());
        sim.advance_tick(&mut crate::sim::NoHandler).unwrap();
        assert_eq!(sim.regimes_built(), prewarmed, "the hand-over threw the prewarm away");
        let planet = crate::model::Fault {
            name: "p".into(),
            kind: FaultKind::Crack {
                gear: GearRef::Planet(1),
                tooth: 2,
            },
            severity: 0.2,
            onset_secs: 0.0,
        };
        let (all, f) = faults::with_injected(sim.model().faults(), planet, sim.t_secs()).unwrap();
        sim.set_faults(&all).unwrap();
        let injected = vec![f];
        let mut updates = 0;
        for _ in 0..10 {
            if apply_scenario(&mut p, &injected, &mut sim, &mut loads, 0.0).unwrap() {
                updates += 1;
            }
            sim.advance_tick(&mut crate::sim::NoHandler).unwrap();
        }
        assert!(updates >= 1);
        let names: Vec<&str> = sim.model().faults().iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["c", "p"]);
        assert!(sim.model().faults()[0].severity > 0.1);
    }
}
