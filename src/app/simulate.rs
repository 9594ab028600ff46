//! `gearbox-sim simulate`: as fast as possible, with a summary, and
//! optionally every tick as CSV and a recorded bag.

use super::bag_thread::BagThread;
use super::start_recording;
use crate::cli::RecordArgs;
use crate::config::Config;
use crate::model::GearboxModel;
use crate::ros::faults::FaultState;
use crate::ros::wire::SensorMessages;
use crate::scenario::{Player, Scenario};
use crate::sensors::{SensorFeed, Sensors};
use crate::sim::batch::{simulate_with_inputs, SimulateReport};
use crate::sim::Simulation;
use crate::telemetry::Sample;
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

pub(super) fn simulate(
    cfg: &Config,
    scenario: Option<Scenario>,
    duration: f64,
    summary_json: Option<&Path>,
    csv: Option<&Path>,
    record: Option<(&Path, &RecordArgs)>,
) -> Result<()> {
    let report = execute(cfg, scenario, duration, csv, record, true)?;
    print_summary(&report);
    if let Some(p) = summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// Runs `duration` seconds into the optional CSV and bag (`sweep` runs its
/// cases here); `interactive`: a progress bar and the recording summary on
/// stderr.
pub(super) fn execute(
    cfg: &Config,
    scenario: Option<Scenario>,
    duration: f64,
    csv: Option<&Path>,
    record: Option<(&Path, &RecordArgs)>,
    interactive: bool,
) -> Result<SimulateReport> {
    let recorder = match record {
        Some((dir, args)) => Some(start_recording(cfg, scenario.as_ref(), dir, args)?),
        None => None,
    };
    let mut writer = match csv {
        Some(p) => {
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
            );
            csv_header(&mut w, cfg.model.planet_count())?;
            Some(w)
        }
        None => None,
    };
    // The sensors, recorded in batches with each recorded tick: they run
    // on the bag thread, from what the simulation's feed records.
    let every = recorder.as_ref().map_or(1, |r| r.options().every_ticks);
    let sensors = recorder.as_ref().map(|_| {
        let mut model = GearboxModel::new(cfg.model.clone());
        model.set_output_set(cfg.sensors.output_set());
        let batch_secs = Sensors::batch_secs_for(1.0 / cfg.simulation.tick_rate_hz, every);
        (Sensors::new(&cfg.sensors, &model, batch_secs), model)
    });
    let mut feed = sensors.as_ref().map(|(s, _)| SensorFeed::for_sensors(s));
    let mut player = scenario.map(|s| Player::new(Arc::new(s), cfg.faults.clone(), 1.0 / cfg.simulation.tick_rate_hz));
    // The faults topic as the node has it: latched, the faults at the start
    // (the scenario's among them, pending until their onsets), then each
    // change of the list (scenario growth), stamped with its tick's start.
    let first = FaultState::of(0.0, player.as_ref().map_or(&cfg.faults[..], |p| p.faults()));
    let sensor_msgs = SensorMessages::new(&cfg.sensors, cfg.model.carrier_speed_rad_per_s());
    let mut bag = match (recorder, sensors) {
        (Some(r), Some(sensors)) => Some(BagThread::spawn(r, sensor_msgs, first, sensors)?),
        _ => None,
    };
    let changed_faults: std::cell::Cell<Option<FaultState>> = Default::default();
    let on_tick = |s: &Sample, feed: &mut Option<SensorFeed>| -> Result<()> {
        if let Some(w) = writer.as_mut() {
            csv_row(w, s)?;
        }
        if let (Some(b), Some(f)) = (bag.as_mut(), feed.as_mut()) {
            // Stopped: the thread's error comes with its finish, below.
            b.send(s, f, changed_faults.take())
                .map_err(|_| anyhow::anyhow!("recording failed"))?;
        }
        Ok(())
    };
    let terminal = interactive && std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut bar = None;
    let progress = |done: u64, ticks: u64| {
        if !terminal || ticks <= 10_000 {
            return;
        }
        let b = bar.get_or_insert_with(|| progress_bar(ticks));
        if done < ticks {
            b.set_position(done);
        } else {
            b.finish_and_clear();
        }
    };
    let inputs = |sim: &mut Simulation| -> Result<()> {
        if let Some(p) = player.as_mut() {
            let t = sim.t_secs();
            if p.apply(sim)
                .context("scenario: the fault list was refused")?
                .faults_changed
            {
                changed_faults.set(Some(FaultState::of(t, p.faults())));
            }
        }
        Ok(())
    };
    let mut report = simulate_with_inputs(cfg, duration, inputs, &mut feed, on_tick, progress);
    // Finalize the bag whatever happened, then report. The wall time
    // includes waiting for the writer to catch up and finish the bag.
    let go_on = record.is_some_and(|(_, a)| matches!(a.on_write_error, crate::cli::OnWriteErrorArg::Continue));
    let mut record_error = None;
    if let Some(b) = bag {
        let waited = b.waited_secs();
        let drain = std::time::Instant::now();
        let (error, finished) = b.finish();
        let drain_secs = drain.elapsed().as_secs_f64();
        let waited = waited + drain_secs;
        if let Ok(r) = report.as_mut() {
            let wall = r.wall_secs + drain_secs;
            r.real_time_factor *= r.wall_secs / wall;
            r.wall_secs = wall;
        }
        record_error = error;
        match finished {
            Ok(bag) => {
                if interactive {
                    eprintln!(
                        "recorded {} messages to {} ({} lost; the simulation waited {:.3} s for the writer)",
                        bag.message_count,
                        bag.dir.display(),
                        bag.lost_messages,
                        waited
                    );
                }
                if let Some(f) = &bag.failure {
                    eprintln!("warning: recording stopped: {f}");
                }
            }
            // The error leads with the first failure (RecordError::AfterFailure).
            Err(e) if go_on => eprintln!("warning: recording stopped: {}", crate::record::error_chain(&e)),
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(e) = record_error {
        return Err(e.into());
    }
    let report = report?;
    if let Some(mut w) = writer {
        w.flush()?;
    }
    Ok(report)
}

fn progress_bar(ticks: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(ticks);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ticks, {elapsed} elapsed, {eta} left").unwrap(),
    );
    b
}

fn print_summary(r: &SimulateReport) {
    println!(
        "simulated {:.3} s in {:.3} s wall ({:.1}x real time), {} ticks",
        r.summary.duration_secs, r.wall_secs, r.real_time_factor, r.ticks
    );
    println!("meshes (forces in kN; fractions of the run):");
    println!(
        "  {:<14} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>7}",
        "mesh", "max_drv", "mean_drv", "max_back", "mean_bk", "wedged", "separ", "back", "events"
    );
    for m in &r.summary.meshes {
        println!(
            "  {:<14} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>8.4} {:>8.4} {:>8.4} {:>7}",
            format!("planet_{}.{}", m.planet, m.gear),
            m.max_drive_force_n / 1e3,
            m.mean_drive_force_n / 1e3,
            m.max_back_force_n / 1e3,
            m.mean_back_force_n / 1e3,
            m.wedged_fraction,
            m.separated_fraction,
            m.back_contact_fraction,
            m.wedging_events
        );
    }
    println!("bearings (kN):");
    for b in &r.summary.bearings {
        println!(
            "  {:<14} max {:>9.2}  mean {:>9.2}  max radial {:>9.2}  max tangential {:>9.2}",
            b.name,
            b.max_force_n / 1e3,
            b.mean_force_n / 1e3,
            b.max_radial_n / 1e3,
            b.max_tangential_n / 1e3
        );
    }
    let s = &r.integrator;
    println!(
        "integrator: {} steps ({} rejected), {} rhs evaluations, {} breakpoint landings, step {:.3e}..{:.3e} s",
        s.accepted_steps, s.rejected_steps, s.rhs_evaluations, s.breakpoint_landings, s.min_step_secs, s.max_step_secs
    );
    if let Some(e) = &r.exact_stepper {
        println!(
            "exact stepper: {} regimes built, {} events located, {} fallback (DOPRI5) steps, {} matrix-vector products",
            e.regimes_built, e.events_located, e.fallback_steps, e.matvecs
        );
    }
}

fn csv_header(w: &mut impl Write, planets: usize) -> Result<()> {
    write!(w, "t_secs,carrier_angle_rad")?;
    for j in 1..=planets {
        for g in ["sun", "ring"] {
            write!(w, ",planet_{j}.{g}.drive_n,planet_{j}.{g}.back_n,planet_{j}.{g}.state")?;
        }
    }
    for j in 1..=planets {
        write!(w, ",planet_{j}.bearing_radial_n,planet_{j}.bearing_tangential_n")?;
    }
    write!(w, ",carrier_ring.bearing_n,sun_ring.bearing_n")?;
    for j in 1..=planets {
        write!(w, ",planet_{j}.load_sharing")?;
    }
    write!(w, ",carrier_torque_n_m")?;
    writeln!(w)?;
    Ok(())
}

fn csv_row(w: &mut impl Write, s: &Sample) -> Result<()> {
    write!(w, "{:.6},{:.6}", s.t_secs, s.carrier_angle_rad)?;
    for m in &s.meshes {
        write!(w, ",{:.3},{:.3},{}", m.drive_n, m.back_n, m.state.as_str())?;
    }
    let p = s.load_sharing.len();
    for b in &s.bearings[..p] {
        write!(w, ",{:.3},{:.3}", b.first_n, b.second_n)?;
    }
    write!(
        w,
        ",{:.3},{:.3}",
        s.bearings[p].magnitude_n,
        s.bearings[p + 1].magnitude_n
    )?;
    for l in &s.load_sharing {
        write!(w, ",{l:.6}")?;
    }
    write!(w, ",{:.3}", s.carrier_torque_n_m)?;
    writeln!(w)?;
    Ok(())
}
