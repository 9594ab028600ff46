//! The subcommands, over the library modules. Errors go up as `anyhow`
//! with context; only `main` turns them into an exit code.

use crate::cli::{Cli, Command, ConfigArgs, RosArgs};
use crate::config::Config;
use crate::model::statics::{self, StaticOptions};
use crate::model::{ContactState, GearboxModel, MeshForce, StiffnessMode};
use crate::sim::summary::{RunSummary, SummaryAccumulator};
use crate::sim::vibration::VibrationSampler;
use crate::sim::{Simulation, StepHandler};
use crate::telemetry::Sample;
use anyhow::{Context, Result};
use serde::Serialize;
use std::io::Write;

pub fn run(cli: Cli, ros: RosArgs) -> Result<()> {
    match cli.command {
        Command::Modes { config, json } => modes(&load(&config, &ros)?, json),
        Command::Static { config, json, sweep } => static_cmd(&load(&config, &ros)?, json, sweep),
        Command::Config { config, json } => {
            let cfg = load(&config, &ros)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&cfg)?);
            } else {
                println!("{cfg:#?}");
            }
            Ok(())
        }
        Command::Run {
            config,
            duration,
            quiet,
            paused,
            report_json,
            record,
            no_record,
            recording,
            rerun,
            rerun_url,
            rerun_out,
        } => {
            let bag = if no_record {
                None
            } else {
                Some(record.unwrap_or_else(default_bag_dir))
            };
            let live = rerun.map(|m| match m {
                crate::cli::RerunMode::Spawn => crate::viz::Sink::Spawn,
                crate::cli::RerunMode::Connect => crate::viz::Sink::Connect(rerun_url),
                crate::cli::RerunMode::Save => crate::viz::Sink::Save(rerun_out),
            });
            run_node(
                &config,
                &ros,
                duration,
                quiet,
                paused,
                report_json.as_deref(),
                bag.as_deref(),
                &recording,
                live,
            )
        }
        Command::Simulate {
            config,
            duration,
            summary_json,
            csv,
            output,
            record,
        } => {
            anyhow::ensure!(
                duration.is_finite() && duration > 0.0,
                "--duration must be a positive number of seconds, got {duration}"
            );
            simulate(
                &load(&config, &ros)?,
                duration,
                summary_json.as_deref(),
                csv.as_deref(),
                output.as_deref().map(|o| (o, &record)),
            )
        }
        Command::Info { bag, json } => bag_info(&bag, json),
        Command::Repair { bag } => {
            print!("{}", crate::record::repair(&bag)?);
            Ok(())
        }
        Command::Replay {
            bag,
            save,
            spawn,
            connect,
            exaggeration,
            schematic_rate_hz,
        } => replay(&bag, save, spawn, connect, exaggeration, schematic_rate_hz),
    }
}

fn load(args: &ConfigArgs, ros: &RosArgs) -> Result<Config> {
    Ok(args.source(ros).load()?)
}

#[derive(Serialize)]
struct ModeRow {
    mode: usize,
    frequency_hz: f64,
    kind: &'static str,
}

fn modes(cfg: &Config, json: bool) -> Result<()> {
    let model = GearboxModel::new(cfg.model.clone());
    let m = model.modes();
    let rows: Vec<ModeRow> = m
        .frequencies_hz()
        .zip(&m.kinds)
        .enumerate()
        .map(|(i, (f, k))| ModeRow {
            mode: i + 1,
            frequency_hz: f,
            kind: k.as_str(),
        })
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!("{:>4}  {:>12}  kind", "mode", "frequency_hz");
        for r in rows {
            println!("{:>4}  {:>12.3}  {}", r.mode, r.frequency_hz, r.kind);
        }
    }
    Ok(())
}

#[derive(Serialize)]
struct StaticMesh {
    planet: usize,
    gear: &'static str,
    drive_force_n: f64,
    back_force_n: f64,
    state: &'static str,
    radial_closure_m: f64,
}

#[derive(Serialize)]
struct StaticReport {
    meshes: Vec<StaticMesh>,
    nominal_mesh_load_n: f64,
    load_sharing: Vec<f64>,
    iterations: usize,
    residual_n: f64,
    smoothed_fallback: bool,
}

#[derive(Serialize)]
struct SweepMesh {
    planet: usize,
    gear: &'static str,
    /// Wedged intervals as fractions of the carrier cycle.
    wedged_intervals: Vec<[f64; 2]>,
    max_drive_force_n: f64,
    max_back_force_n: f64,
}

fn mesh_rows(model: &GearboxModel, f: &[MeshForce]) -> Vec<StaticMesh> {
    model
        .elements()
        .meshes
        .iter()
        .zip(f)
        .map(|(m, f)| StaticMesh {
            planet: m.planet + 1,
            gear: m.gear.as_str(),
            drive_force_n: f.drive_n,
            back_force_n: f.back_n,
            state: f.state.as_str(),
            radial_closure_m: f.radial_closure_m,
        })
        .collect()
}

fn static_cmd(cfg: &Config, json: bool, sweep: Option<usize>) -> Result<()> {
    let model = GearboxModel::new(cfg.model.clone());
    let n_mesh = model.elements().meshes.len();
    if let Some(points) = sweep {
        anyhow::ensure!(points >= 2, "--sweep needs at least 2 points");
        let rows = static_sweep(&model, points)?;
        if json {
            println!("{}", serde_json::to_string_pretty(&rows)?);
        } else {
            println!("quasi-static carrier-cycle sweep, {points} points");
            for r in rows {
                let iv: Vec<String> = r
                    .wedged_intervals
                    .iter()
                    .map(|[a, b]| format!("[{a:.3}, {b:.3}]"))
                    .collect();
                println!(
                    "planet {} {:<4}  max drive {:>9.1} kN  max back {:>9.1} kN  wedged {}",
                    r.planet,
                    r.gear,
                    r.max_drive_force_n / 1e3,
                    r.max_back_force_n / 1e3,
                    if iv.is_empty() {
                        "never".to_string()
                    } else {
                        iv.join(" ")
                    }
                );
            }
        }
        return Ok(());
    }
    let sol = statics::solve(&model, 0.0, &StaticOptions::default(), None).context("static equilibrium")?;
    let mut f = vec![MeshForce::default(); n_mesh];
    model.mesh_forces_with_mode(0.0, &sol.x, StiffnessMode::Mean, &mut f);
    let mut ls = vec![0.0; model.layout().planets()];
    crate::telemetry::load_sharing(&f, &mut ls);
    let report = StaticReport {
        meshes: mesh_rows(&model, &f),
        nominal_mesh_load_n: cfg.model.nominal_mesh_load_n(),
        load_sharing: ls,
        iterations: sol.iterations,
        residual_n: sol.residual_n,
        smoothed_fallback: sol.smoothed_fallback,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "static equilibrium at t = 0 ({} Newton iterations, residual {:.2e} N)",
            report.iterations, report.residual_n
        );
        println!(
            "nominal mesh load T / (N r_c (cos a_s + cos a_r)) = {:.1} kN",
            report.nominal_mesh_load_n / 1e3
        );
        for m in &report.meshes {
            println!(
                "planet {} {:<4}  drive {:>9.2} kN  back {:>9.2} kN  {}",
                m.planet,
                m.gear,
                m.drive_force_n / 1e3,
                m.back_force_n / 1e3,
                m.state
            );
        }
        println!(
            "load sharing: {:?}",
            report
                .load_sharing
                .iter()
                .map(|v| (v * 1e4).round() / 1e4)
                .collect::<Vec<_>>()
        );
    }
    Ok(())
}

/// Equilibrium at `points` carrier angles over one cycle, warm-started.
fn static_sweep(model: &GearboxModel, points: usize) -> Result<Vec<SweepMesh>> {
    let n_mesh = model.elements().meshes.len();
    let period = model.params().carrier_period_secs();
    let opts = StaticOptions {
        stiffness: StiffnessMode::TimeVarying,
        ..Default::default()
    };
    let mut x: Option<Vec<f64>> = None;
    let mut f = vec![MeshForce::default(); n_mesh];
    let mut wedged = vec![vec![false; points]; n_mesh];
    let mut rows: Vec<SweepMesh> = model
        .elements()
        .meshes
        .iter()
        .map(|m| SweepMesh {
            planet: m.planet + 1,
            gear: m.gear.as_str(),
            wedged_intervals: vec![],
            max_drive_force_n: 0.0,
            max_back_force_n: 0.0,
        })
        .collect();
    for k in 0..points {
        let t = period * k as f64 / points as f64;
        let sol = statics::solve(model, t, &opts, x.as_deref()).with_context(|| {
            format!(
                "static equilibrium at {:.3} of the carrier cycle",
                k as f64 / points as f64
            )
        })?;
        model.mesh_forces(t, &sol.x, &mut f);
        for (e, mf) in f.iter().enumerate() {
            wedged[e][k] = mf.state == ContactState::Wedged;
            rows[e].max_drive_force_n = rows[e].max_drive_force_n.max(mf.drive_n);
            rows[e].max_back_force_n = rows[e].max_back_force_n.max(mf.back_n);
        }
        x = Some(sol.x);
    }
    for (e, w) in wedged.iter().enumerate() {
        rows[e].wedged_intervals = intervals(w);
    }
    Ok(rows)
}

/// Runs of `true` in `flags` as `[start, end]` fractions of the whole.
pub fn intervals(flags: &[bool]) -> Vec<[f64; 2]> {
    let n = flags.len() as f64;
    let mut out = Vec::new();
    let mut start = None;
    for (i, &f) in flags.iter().enumerate() {
        match (f, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push([s as f64 / n, i as f64 / n]);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push([s as f64 / n, 1.0]);
    }
    out
}

/// What `simulate --summary-json` writes.
#[derive(Serialize)]
pub struct SimulateReport {
    pub summary: RunSummary,
    pub integrator: crate::integrate::Statistics,
    /// Counters of the exact piecewise-linear stepper, when it is used.
    pub exact_stepper: Option<crate::integrate::piecewise::PiecewiseStatistics>,
    pub ticks: u64,
    pub wall_secs: f64,
    pub real_time_factor: f64,
}

/// Runs `duration` seconds; `handler` sees every integrator step and
/// `on_tick` every tick's sample, with the handler.
pub fn simulate_with<H: StepHandler>(
    cfg: &Config,
    duration: f64,
    handler: &mut H,
    mut on_tick: impl FnMut(&Sample, &mut H) -> Result<()>,
    progress: bool,
) -> Result<SimulateReport> {
    let mut sim = Simulation::new(cfg)?;
    let ticks = (duration / sim.tick_secs()).round() as u64;
    let mut acc = SummaryAccumulator::new(sim.model());
    let mut sample = Sample::for_model(sim.model());
    let bar = if progress && ticks > 10_000 {
        let b = indicatif::ProgressBar::new(ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} ticks, {elapsed} elapsed, {eta} left")
                .unwrap(),
        );
        Some(b)
    } else {
        None
    };
    let start = std::time::Instant::now();
    for k in 0..ticks {
        sim.advance_tick(&mut (&mut acc, &mut *handler))?;
        sim.fill_sample(&mut sample);
        on_tick(&sample, handler)?;
        if let Some(b) = &bar {
            if k % 1000 == 0 {
                b.set_position(k);
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall = start.elapsed().as_secs_f64();
    Ok(SimulateReport {
        summary: acc.finish(),
        integrator: sim.stats().clone(),
        exact_stepper: match sim.engine() {
            crate::sim::Engine::Exact(e) => Some(e.piecewise_stats().clone()),
            _ => None,
        },
        ticks,
        wall_secs: wall,
        real_time_factor: sim.t_secs() / wall.max(1e-12),
    })
}

fn simulate(
    cfg: &Config,
    duration: f64,
    summary_json: Option<&std::path::Path>,
    csv: Option<&std::path::Path>,
    record: Option<(&std::path::Path, &crate::cli::RecordArgs)>,
) -> Result<()> {
    let mut recorder = match record {
        Some((dir, args)) => Some(start_recording(cfg, dir, args)?),
        None => None,
    };
    let mut record_error = None;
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
    // The housing accelerometer, recorded in batches with each recorded tick.
    let every = recorder.as_ref().map_or(1, |r| r.options().every_ticks);
    let rate_hz = cfg.simulation.vibration_sample_rate_hz;
    let mut vib = recorder.as_ref().map(|_| {
        VibrationSampler::new(
            &GearboxModel::new(cfg.model.clone()),
            rate_hz,
            VibrationSampler::capacity_for(1.0 / cfg.simulation.tick_rate_hz, rate_hz, every),
        )
    });
    let vib_ch = match recorder.as_mut() {
        Some(r) => r.add_topic::<crate::ros::wire::Vibration>("vibration", crate::record::Qos::DEFAULT)?,
        None => None,
    };
    let mut vib_msg = crate::ros::wire::Vibration::default();
    let on_tick = |s: &Sample, vib: &mut Option<VibrationSampler>| -> Result<()> {
        if let Some(w) = writer.as_mut() {
            csv_row(w, s)?;
        }
        if let (Some(r), Some(v)) = (recorder.as_mut(), vib.as_mut()) {
            let recorded = match r.record(s) {
                Ok(recorded) => recorded,
                Err(e) => {
                    record_error = Some(e);
                    anyhow::bail!("recording failed");
                }
            };
            if recorded {
                let (x, y) = v.batch();
                if !x.is_empty() {
                    vib_msg.set_batch(v.batch_start_secs(), rate_hz, x, y);
                    if let Err(e) = r.write_message(vib_ch, (v.batch_start_secs() * 1e9).round() as u64, &vib_msg) {
                        record_error = Some(e);
                        anyhow::bail!("recording failed");
                    }
                }
                v.clear();
            }
        }
        Ok(())
    };
    let progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let report = simulate_with(cfg, duration, &mut vib, on_tick, progress);
    // Finalize the bag whatever happened, then report.
    let go_on = record.is_some_and(|(_, a)| matches!(a.on_write_error, crate::cli::OnWriteErrorArg::Continue));
    if let Some(r) = recorder {
        match r.finish() {
            Ok(bag) => {
                eprintln!(
                    "recorded {} messages to {} ({} lost)",
                    bag.message_count,
                    bag.dir.display(),
                    bag.lost_messages
                );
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
    print_summary(&report);
    if let Some(p) = summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

fn start_recording(
    cfg: &Config,
    dir: &std::path::Path,
    args: &crate::cli::RecordArgs,
) -> Result<crate::record::TelemetryRecorder> {
    let (sink, rec) = args.options(cfg.simulation.tick_rate_hz).map_err(anyhow::Error::msg)?;
    let model = GearboxModel::new(cfg.model.clone());
    let run = crate::record::RunInfo::for_config(cfg, args.seed);
    Ok(crate::record::TelemetryRecorder::create(
        dir,
        crate::record::dof_names(&model),
        run,
        sink,
        rec,
    )?)
}

fn bag_info(dir: &std::path::Path, json: bool) -> Result<()> {
    let info = crate::record::info(dir)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print!("{info}");
    }
    Ok(())
}

/// `gearbox-sim replay`: a bag into Rerun (see `crate::viz`).
fn replay(
    bag: &std::path::Path,
    save: Option<std::path::PathBuf>,
    spawn: bool,
    connect: Option<String>,
    exaggeration: f64,
    schematic_rate_hz: f64,
) -> Result<()> {
    use crate::viz::Sink;
    anyhow::ensure!(
        exaggeration.is_finite() && exaggeration > 0.0,
        "--exaggeration must be positive, got {exaggeration}"
    );
    anyhow::ensure!(
        schematic_rate_hz.is_finite() && schematic_rate_hz >= 0.0,
        "--schematic-rate-hz must be 0 or positive, got {schematic_rate_hz}"
    );
    let sink = match (save, spawn, connect) {
        (Some(p), _, _) => Sink::Save(p),
        (_, true, _) => Sink::Spawn,
        (_, _, Some(url)) => Sink::Connect(url),
        _ => anyhow::bail!("choose --save OUT.rrd, --spawn or --connect [URL]"),
    };
    // Check the input before starting a viewer or creating the output file.
    crate::viz::replay_files(bag)?;
    let name = bag.file_name().unwrap_or_default().to_string_lossy().into_owned();
    let rec = crate::viz::open_stream(&sink, &name)?;
    let opts = crate::viz::LoggerOptions {
        exaggeration,
        schematic_rate_hz,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let report = crate::viz::replay(bag, rec, &opts).with_context(|| format!("cannot replay {}", bag.display()))?;
    eprint!("{report}");
    eprintln!("in {:.2} s wall", start.elapsed().as_secs_f64());
    if let Sink::Save(p) = &sink {
        eprintln!("wrote {} (open with `rerun {}`)", p.display(), p.display());
    }
    Ok(())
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
    writeln!(w)?;
    Ok(())
}

/// `gearbox-sim run`: the ROS 2 node (see `crate::node`).
/// `bags/gearbox_<UTC date-time>` under the working directory.
fn default_bag_dir() -> std::path::PathBuf {
    std::path::PathBuf::from("bags").join(chrono::Utc::now().format("gearbox_%Y_%m_%d-%H_%M_%S").to_string())
}

#[allow(clippy::too_many_arguments)]
fn run_node(
    args: &ConfigArgs,
    ros: &RosArgs,
    duration: Option<f64>,
    quiet: bool,
    paused: bool,
    report_json: Option<&std::path::Path>,
    bag: Option<&std::path::Path>,
    record_args: &crate::cli::RecordArgs,
    live: Option<crate::viz::Sink>,
) -> Result<()> {
    if let Some(d) = duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    let (cfg, parameters) = args.source(ros).load_with_parameters()?;
    let mut settings = crate::node::NodeSettings {
        namespace: "/gearbox".into(),
        node_name: crate::config::DEFAULT_NODE_NAME.into(),
        remaps: Vec::new(),
        frame_id: crate::ros::wire::CARRIER_FRAME_ID.into(),
        // Commands beyond five times the rated torque are refused as absurd.
        max_torque_n_m: 5.0 * cfg.model.carrier_torque_n_m.abs().max(1.0),
        max_force_n: 1e7,
        status_line: !quiet,
        start_paused: paused,
        service_mapping: match std::env::var("GEARBOX_SERVICE_MAPPING").as_deref() {
            Ok("cyclone") => ros2_client::ServiceMapping::Cyclone,
            Ok("basic") => ros2_client::ServiceMapping::Basic,
            _ => ros2_client::ServiceMapping::Enhanced,
        },
    };
    for (from, to) in &ros.remaps {
        match from.as_str() {
            "__ns" => {
                settings.namespace = if to.starts_with('/') {
                    to.clone()
                } else {
                    format!("/{to}")
                }
            }
            "__node" | "__name" => settings.node_name = to.clone(),
            _ => settings.remaps.push((
                from.trim_start_matches('~').trim_start_matches('/').to_string(),
                to.clone(),
            )),
        }
    }
    let s = &cfg.simulation;
    let opts = crate::node::PhysicsOptions {
        duration_secs: duration,
        real_time_factor: s.real_time_factor,
        publish_every_ticks: (s.tick_rate_hz / s.publish_rate_hz).round() as u64,
        vibration_rate_hz: s.vibration_sample_rate_hz,
        // A centimetre is far beyond any physical deflection here (mesh
        // deflections are tens of micrometres, the ring sags about a millimetre).
        blowup_displacement_m: 0.01,
        start_paused: paused,
    };
    // Open the bag before anything starts: a bad directory is an error up front.
    let recording = match bag {
        None => None,
        Some(dir) => {
            let mut rec_args = record_args.clone();
            // The bag's topic names are the ones the node publishes.
            rec_args.namespace = settings.namespace.clone();
            let stop_on_error = matches!(rec_args.on_write_error, crate::cli::OnWriteErrorArg::Stop);
            let recorder =
                start_recording(&cfg, dir, &rec_args).with_context(|| format!("cannot record to {}", dir.display()))?;
            Some(crate::node::Recording {
                recorder,
                stop_on_error,
            })
        }
    };
    let report = crate::node::run(cfg, parameters, settings, opts, recording, live)?;
    eprintln!(
        "gearbox-sim run: {:.3} s simulated in {:.3} s wall, {} ticks, {} overruns, {} dropped samples, {} rejected commands, {} wedging events, tick lateness p50 {:.0} us p99 {:.0} us max {:.0} us, drift {:.3} ms",
        report.sim_secs,
        report.wall_secs,
        report.ticks,
        report.overruns,
        report.dropped_samples,
        report.rejected_commands,
        report.wedging_events,
        report.lateness_p50_us,
        report.lateness_p99_us,
        report.lateness_max_us,
        report.final_drift_ms
    );
    if let Some(dir) = &report.bag_dir {
        eprintln!(
            "recorded {} messages to {} ({} lost, {} dropped)",
            report.bag_messages,
            dir.display(),
            report.bag_lost_messages,
            report.bag_dropped
        );
    }
    if let Some(f) = &report.rerun_failure {
        eprintln!("warning: the live Rerun stream failed: {f}");
    }
    if let Some(p) = report_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    if let Some(f) = report.fault {
        anyhow::bail!("{f}");
    }
    if let Some(f) = &report.bag_failure {
        if matches!(record_args.on_write_error, crate::cli::OnWriteErrorArg::Stop) {
            anyhow::bail!("recording failed, run stopped: {f}");
        }
        eprintln!("warning: recording stopped, the run went on: {f}");
    }
    Ok(())
}
