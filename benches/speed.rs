//! Speed and accuracy of every integrator family on a matrix of
//! configurations (issue 9), side by side in one run.
//!
//!     cargo bench --bench speed [-- --duration SECS] [--rows paper,aero,...]
//!     cargo bench --bench speed -- --curve [--duration SECS]
//!     cargo bench --bench speed -- --speed [--duration SECS] [--reps N] [--rows paper,...]
//!
//! Matrix (default): for every row, a tight-tolerance DOPRI5 reference run of
//! the same code and a tighter one that says how long the reference holds,
//! then each family at its default settings (the embedded configuration's
//! `integrator.*` values, method switched), plus the exact stepper without
//! its guard check (what it costs, and what it misses).
//! `--curve`: the speed/accuracy curve of each family's step setting on the
//! paper example.
//! `--speed`: stepping speed only (no reference), the default against the
//! exact stepper without guards and the old default (100 us, no guards),
//! interleaved over `--reps` rounds so the three share the machine's state;
//! medians and ratios.
//!
//! Error: RMS and maximum over every tick (1 kHz) and every tooth force
//! (drive and back, all meshes) of the difference to the reference, in % of
//! the row's nominal mesh load.

use gearbox_sim::config::{Config, ConfigSource, IntegratorSettings};
use gearbox_sim::integrate::{OdeSystem, PiecewiseOptions};
use gearbox_sim::sensors::Sensors;
use gearbox_sim::sim::{build_engine_with, Engine, Simulation};
use gearbox_sim::telemetry::Sample;
use std::hint::black_box;
use std::time::Instant;

/// The accuracy every default must hold on every row (% of nominal, RMS).
const TARGET_RMS_PERCENT: f64 = 0.5;

/// The configurations of the matrix: name, what it exercises, overrides.
const ROWS: &[(&str, &str, &[&str])] = &[
    ("paper", "the paper example (gravity on)", &[]),
    ("aero", "aero loads and gravity together", &["aero.enabled:=true"]),
    ("planets4", "4 planets", &["planets.count:=4"]),
    (
        "unequal",
        "unequal planet spacing (0, 115, 245 deg)",
        &["planets.angles_deg:=[0.0, 115.0, 245.0]"],
    ),
    (
        "cr_clear",
        "carrier-ring clearance 0.05 mm: the bearing engages",
        &["carrier_ring_bearing.clearance_mm:=0.05"],
    ),
    (
        "pb_clear",
        "planet-bearing clearance 0.02 mm",
        &["planet_bearing.clearance_mm:=0.02"],
    ),
    (
        "constant",
        "constant mesh stiffness",
        &["mesh_stiffness.variation:=constant"],
    ),
    ("smoothed", "the smoothed contact law", &["contact.law:=smoothed"]),
    (
        "fm170",
        "mesh frequency 170 Hz (5x)",
        &["operating.mesh_frequency_hz:=170.0"],
    ),
    (
        "half_t",
        "half torque (90 kN m)",
        &["operating.carrier_torque_n_m:=90000.0"],
    ),
    (
        "double_t",
        "double torque (360 kN m)",
        &["operating.carrier_torque_n_m:=360000.0"],
    ),
    (
        "gap040",
        "tooth radial gap 0.40 mm (design 0.562)",
        &["sun_mesh.radial_gap_mm:=0.40", "ring_mesh.radial_gap_mm:=0.40"],
    ),
];

struct Run {
    forces: Vec<f64>,
    wall_secs: f64,
    steps: u64,
    rhs: u64,
    /// Exact stepper: events located and hidden events found.
    events: Option<(u64, u64)>,
    /// Exact stepper: its statistics, as JSON.
    pstats: String,
}

fn run_sim(mut sim: Simulation, cfg: &Config, duration: f64, sensors: bool) -> Run {
    let ticks = (duration * cfg.simulation.tick_rate_hz).round() as u64;
    let mut s = Sample::for_model(sim.model());
    let mut forces = Vec::with_capacity(ticks as usize * s.meshes.len() * 2);
    let mut vib = sensors.then(|| {
        Sensors::new(
            &cfg.sensors,
            sim.model(),
            Sensors::batch_secs_for(1.0 / cfg.simulation.tick_rate_hz, 1),
        )
    });
    let start = Instant::now();
    for _ in 0..ticks {
        sim.advance_tick(&mut vib).expect("integration");
        if let Some(v) = vib.as_mut() {
            black_box(v.batch());
            v.clear();
        }
        sim.fill_sample(&mut s);
        for m in &s.meshes {
            forces.push(m.drive_n);
            forces.push(m.back_n);
        }
    }
    let wall_secs = start.elapsed().as_secs_f64();
    let events = match sim.engine() {
        Engine::Exact(e) => Some((e.piecewise_stats().events_located, e.piecewise_stats().hidden_events)),
        Engine::Generic(_) => None,
    };
    let pstats = match sim.engine() {
        Engine::Exact(e) => serde_json::to_string(e.piecewise_stats()).unwrap_or_default(),
        Engine::Generic(_) => String::new(),
    };
    Run {
        pstats,
        forces,
        wall_secs,
        steps: sim.stats().accepted_steps,
        rhs: sim.stats().rhs_evaluations,
        events,
    }
}

fn run(cfg: &Config, duration: f64, exact: PiecewiseOptions) -> Run {
    run_sampled(cfg, duration, exact, false)
}

/// As `run`, with the configuration's sensors sampling (`sensors`).
fn run_sampled(cfg: &Config, duration: f64, exact: PiecewiseOptions, sensors: bool) -> Run {
    let sim = Simulation::with_engine(cfg, |m, y0| build_engine_with(&cfg.integrator, exact, m, 0.0, y0))
        .expect("initial state");
    run_sim(sim, cfg, duration, sensors)
}

/// (RMS, max) of the difference in % of `nominal`.
fn errors(a: &[f64], reference: &[f64], nominal: f64) -> Option<(f64, f64)> {
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    let (mut sum, mut max) = (0.0, 0.0f64);
    for (x, y) in a.iter().zip(reference) {
        let d = (x - y) / nominal;
        sum += d * d;
        max = max.max(d.abs());
    }
    Some(((sum / a.len() as f64).sqrt() * 100.0, max * 100.0))
}

fn reference_settings() -> IntegratorSettings {
    IntegratorSettings::Dopri5 {
        rel_tol: 1e-11,
        abs_tol_m: 1e-15,
        max_step_secs: 1e-4,
    }
}

/// Each family at the configuration's defaults.
fn defaults() -> Vec<(&'static str, IntegratorSettings)> {
    let raw = |method: &str| {
        ConfigSource {
            overrides: vec![format!("integrator.method:={method}")],
            ..Default::default()
        }
        .load()
        .expect("embedded config")
        .integrator
    };
    vec![("exact", raw("exact")), ("dopri5", raw("dopri5")), ("rk4", raw("rk4"))]
}

fn setting_label(s: &IntegratorSettings) -> String {
    match *s {
        IntegratorSettings::Exact { substep_secs, .. } => format!("sub {:.0} us", substep_secs * 1e6),
        IntegratorSettings::Dopri5 { rel_tol, abs_tol_m, .. } => format!("{rel_tol:.0e}/{abs_tol_m:.0e} m"),
        IntegratorSettings::Rk4 { step_secs } => format!("h {:.0} us", step_secs * 1e6),
    }
}

fn matrix(duration: f64, only_rows: Option<Vec<String>>) {
    println!("matrix: {duration} s simulated per row; error in % of the row's nominal mesh load, against DOPRI5 rel 1e-11 / abs 1e-15 m");
    println!(
        "{:<9} {:<15} {:<16} {:>10} {:>9} {:>9} {:>10} {:>10} {:>14}",
        "row", "method", "setting", "x_realtime", "steps", "rhs", "rms_err_%", "max_err_%", "events(hidden)"
    );
    let mut worst: Vec<(&str, f64, &str)> = Vec::new();
    for (name, what, overrides) in ROWS {
        if only_rows.as_ref().is_some_and(|r| !r.iter().any(|x| x == name)) {
            continue;
        }
        let base = ConfigSource {
            overrides: overrides.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
        .load()
        .unwrap_or_else(|e| panic!("row {name}: {e}"));
        let nominal = base.model.nominal_mesh_load_n();
        let mut reference = base.clone();
        reference.integrator = reference_settings();
        let r = run(&reference, duration, PiecewiseOptions::default());
        println!(
            "{name:<9} {:<15} {:<16} {:>10.1} {:>9} {:>9} {:>10} {:>10} {:>14}   # {what}",
            "reference",
            "1e-11/1e-15 m",
            duration / r.wall_secs,
            r.steps,
            r.rhs,
            "-",
            "-",
            "-"
        );
        // How far the reference itself is from converged: a tighter run. The
        // comparison stops where the two part (by 0.01% of nominal), since
        // beyond it no reference is ground truth (sensitive rows, such as
        // rattling at half torque, part within seconds).
        let mut tighter = base.clone();
        tighter.integrator = IntegratorSettings::Dopri5 {
            rel_tol: 1e-12,
            abs_tol_m: 1e-16,
            max_step_secs: 5e-5,
        };
        let tight = run(&tighter, duration, PiecewiseOptions::default());
        let per_tick = 2 * base.model.planet_count() * 2;
        let parted = r
            .forces
            .iter()
            .zip(&tight.forces)
            .position(|(a, b)| (a - b).abs() > 1e-4 * nominal)
            .map_or(r.forces.len(), |i| i / per_tick * per_tick);
        let horizon = parted / per_tick;
        let (rms, max) = errors(&tight.forces[..parted], &r.forces[..parted], nominal).unwrap_or((f64::NAN, f64::NAN));
        println!(
            "{name:<9} {:<15} {:<16} {:>10.1} {:>9} {:>9} {rms:>10.4} {max:>10.3} {:>14}   # compared over {:.3} s",
            "ref-check",
            "1e-12/1e-16 m",
            duration / tight.wall_secs,
            tight.steps,
            tight.rhs,
            "-",
            horizon as f64 / base.simulation.tick_rate_hz
        );
        let reference_forces = &r.forces[..parted];
        let mut cases: Vec<(String, IntegratorSettings, PiecewiseOptions)> = defaults()
            .into_iter()
            .map(|(m, s)| (m.to_string(), s, PiecewiseOptions::default()))
            .collect();
        cases.insert(
            1,
            (
                "exact-noguard".into(),
                cases[0].1.clone(),
                PiecewiseOptions {
                    watch_guards: false,
                    ..Default::default()
                },
            ),
        );
        for (label, settings, opts) in cases {
            let mut cfg = base.clone();
            cfg.integrator = settings.clone();
            let out = run(&cfg, duration, opts);
            let ev = out.events.map_or("-".to_string(), |(e, h)| format!("{e}({h})"));
            match errors(&out.forces[..parted], reference_forces, nominal) {
                Some((rms, max)) => {
                    println!(
                        "{name:<9} {label:<15} {:<16} {:>10.1} {:>9} {:>9} {rms:>10.4} {max:>10.3} {ev:>14}",
                        setting_label(&settings),
                        duration / out.wall_secs,
                        out.steps,
                        out.rhs
                    );
                    if label != "exact-noguard" {
                        worst.push((
                            name,
                            rms,
                            match settings {
                                IntegratorSettings::Exact { .. } => "exact",
                                IntegratorSettings::Dopri5 { .. } => "dopri5",
                                IntegratorSettings::Rk4 { .. } => "rk4",
                            },
                        ));
                    }
                }
                None => {
                    println!("{name:<9} {label:<15} {:<16} unstable", setting_label(&settings));
                    worst.push((name, f64::INFINITY, "?"));
                }
            }
        }
    }
    println!();
    for family in ["exact", "dopri5", "rk4"] {
        let w = worst
            .iter()
            .filter(|(_, _, f)| *f == family)
            .fold(
                ("-", 0.0f64),
                |acc, &(row, rms, _)| if rms > acc.1 { (row, rms) } else { acc },
            );
        println!(
            "{family:<7} default: worst RMS {:.4}% (row {}), target {TARGET_RMS_PERCENT}%: {}",
            w.1,
            w.0,
            if w.1 <= TARGET_RMS_PERCENT { "met" } else { "NOT MET" }
        );
    }
}

fn curve(duration: f64) {
    let base = ConfigSource::default().load().expect("embedded config");
    let nominal = base.model.nominal_mesh_load_n();
    // ns per right-hand-side evaluation, at the initial state.
    let sim = Simulation::new(&base).unwrap();
    let model = sim.model().clone();
    let y = sim.state().to_vec();
    let mut dy = vec![0.0; y.len()];
    let reps = 2_000_000;
    let start = Instant::now();
    for i in 0..reps {
        model.rhs(black_box(i as f64 * 1e-7), black_box(&y), &mut dy);
        black_box(&dy);
    }
    let ns_rhs = start.elapsed().as_secs_f64() / reps as f64 * 1e9;
    println!(
        "paper example, {duration} s simulated (one carrier cycle = {:.2} s), {} DOF",
        base.model.carrier_period_secs(),
        model.dofs()
    );
    println!("right-hand side: {ns_rhs:.1} ns per evaluation");
    let mut reference = base.clone();
    reference.integrator = reference_settings();
    let r = run(&reference, duration, PiecewiseOptions::default());
    println!(
        "reference: {:.1}x real time, {} rhs evaluations",
        duration / r.wall_secs,
        r.rhs
    );
    println!();
    println!(
        "{:<14} {:>16} {:>12} {:>10} {:>10} {:>12} {:>12}",
        "method", "setting", "x_realtime", "steps", "rhs_evals", "rms_err_%", "max_err_%"
    );
    let mut cases: Vec<(&str, IntegratorSettings, bool)> = Vec::new();
    for tol in [1e-6, 1e-7, 1e-8] {
        for abs in [1e-9, 1e-11, 1e-12] {
            cases.push((
                "dopri5",
                IntegratorSettings::Dopri5 {
                    rel_tol: tol,
                    abs_tol_m: abs,
                    max_step_secs: 1e-3,
                },
                true,
            ));
        }
    }
    for sub_us in [25.0, 50.0, 100.0, 125.0, 200.0] {
        for guards in [true, false] {
            cases.push((
                if guards { "exact" } else { "exact-noguard" },
                IntegratorSettings::Exact {
                    substep_secs: sub_us * 1e-6,
                    rel_tol: 1e-6,
                    abs_tol_m: 1e-9,
                    max_step_secs: 1e-3,
                },
                guards,
            ));
        }
    }
    for h_us in [5.0, 10.0, 20.0, 40.0] {
        cases.push(("rk4", IntegratorSettings::Rk4 { step_secs: h_us * 1e-6 }, true));
    }
    for (method, integ, guards) in cases {
        let mut cfg = base.clone();
        cfg.integrator = integ.clone();
        let opts = PiecewiseOptions {
            watch_guards: guards,
            ..Default::default()
        };
        // Best wall time of three identical runs.
        let mut best = f64::INFINITY;
        let mut out = None;
        for _ in 0..3 {
            let o = run(&cfg, duration, opts.clone());
            best = best.min(o.wall_secs);
            out = Some(o);
        }
        let o = out.unwrap();
        match errors(&o.forces, &r.forces, nominal) {
            Some((rms, max)) => println!(
                "{method:<14} {:>16} {:>12.1} {:>10} {:>10} {rms:>12.4} {max:>12.4}",
                setting_label(&integ),
                duration / best,
                o.steps,
                o.rhs
            ),
            None => println!("{method:<14} {:>16} unstable", setting_label(&integ)),
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let duration = value("--duration").and_then(|v| v.parse().ok()).unwrap_or(4.0);
    if args.iter().any(|a| a == "--curve") {
        curve(duration);
    } else if args.iter().any(|a| a == "--speed") {
        let reps = value("--reps").and_then(|v| v.parse().ok()).unwrap_or(7);
        let rows = value("--rows").map_or(vec!["paper".to_string()], |v| {
            v.split(',').map(str::to_string).collect()
        });
        let only = value("--case").and_then(|v| v.parse().ok());
        speed(duration, reps, &rows, only);
    } else {
        let rows = value("--rows").map(|v| v.split(',').map(str::to_string).collect());
        matrix(duration, rows);
    }
}

fn speed(duration: f64, reps: usize, rows: &[String], only: Option<usize>) {
    println!("speed: {duration} s simulated, {reps} interleaved rounds, median x real time (stepping and per-tick samples; set-up excluded)");
    println!(
        "{:<9} {:<22} {:>10} {:>10} {:>14}",
        "row", "case", "x_realtime", "ratio", "events(hidden)"
    );
    for name in rows {
        let (_, _, overrides) = ROWS
            .iter()
            .find(|(n, _, _)| n == name)
            .unwrap_or_else(|| panic!("unknown row {name}"));
        let base = ConfigSource {
            overrides: overrides.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
        .load()
        .unwrap_or_else(|e| panic!("row {name}: {e}"));
        let IntegratorSettings::Exact {
            rel_tol,
            abs_tol_m,
            max_step_secs,
            ..
        } = base.integrator
        else {
            panic!("row {name}: the default method is not exact");
        };
        let noguard = PiecewiseOptions {
            watch_guards: false,
            ..Default::default()
        };
        let old = IntegratorSettings::Exact {
            substep_secs: 1e-4,
            rel_tol,
            abs_tol_m,
            max_step_secs,
        };
        // Sensors: one accelerometer and the tacho, on top of the row; and
        // a sun-tooth crack (issue 12's speed case), with and without them.
        let crack = [
            "faults.crack.kind:=crack",
            "faults.crack.gear:=sun",
            "faults.crack.tooth:=0",
            "faults.crack.severity:=0.3",
        ];
        let with = |rate: Option<&str>, cracked: bool| {
            let mut o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
            if let Some(rate) = rate {
                o.push(format!("simulation.vibration_sample_rate_hz:={rate}"));
                o.push("sensors.accelerometers.top.angle_deg:=90.0".into());
                o.push("sensors.tacho.enabled:=true".into());
            }
            if cracked {
                o.extend(crack.iter().map(|s| s.to_string()));
            }
            ConfigSource {
                overrides: o,
                ..Default::default()
            }
            .load()
            .unwrap_or_else(|e| panic!("row {name} with sensors or a crack: {e}"))
        };
        let cfgs = [
            base.clone(),
            base.clone(),
            base.clone(),
            with(Some("10000.0"), false),
            with(Some("51200.0"), false),
            with(None, true),
            with(Some("51200.0"), true),
        ];
        let cases: [(&str, IntegratorSettings, PiecewiseOptions, bool); 7] = [
            ("default", base.integrator.clone(), PiecewiseOptions::default(), false),
            ("no guards, same sub", base.integrator.clone(), noguard.clone(), false),
            ("old default 100us", old, noguard, false),
            (
                "default + 10 kHz accel+tacho",
                base.integrator.clone(),
                PiecewiseOptions::default(),
                true,
            ),
            (
                "default + 51.2 kHz accel+tacho",
                base.integrator.clone(),
                PiecewiseOptions::default(),
                true,
            ),
            (
                "default + sun crack",
                base.integrator.clone(),
                PiecewiseOptions::default(),
                false,
            ),
            (
                "+ crack + 51.2k accel+tacho",
                base.integrator.clone(),
                PiecewiseOptions::default(),
                true,
            ),
        ];
        let mut walls = vec![Vec::new(); cases.len()];
        let mut events = vec![None; cases.len()];
        let mut pstats = vec![String::new(); cases.len()];
        for _ in 0..reps {
            for (i, (_, settings, opts, sensors)) in cases.iter().enumerate() {
                if only.is_some_and(|o| o != i) {
                    continue;
                }
                let mut cfg = cfgs[i].clone();
                cfg.integrator = settings.clone();
                let r = run_sampled(&cfg, duration, opts.clone(), *sensors);
                walls[i].push(r.wall_secs);
                events[i] = r.events;
                pstats[i] = r.pstats.clone();
                black_box(&r.forces);
            }
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let m: Vec<f64> = walls
            .iter_mut()
            .map(|w| if w.is_empty() { f64::NAN } else { median(w) })
            .collect();
        for (i, (label, _, _, _)) in cases.iter().enumerate() {
            if only.is_some_and(|o| o != i) {
                continue;
            }
            let ev = events[i].map_or("-".to_string(), |(e, h)| format!("{e}({h})"));
            println!(
                "{name:<9} {label:<22} {:>10.1} {:>10.3} {ev:>14}",
                duration / m[i],
                m[i] / m[0]
            );
            if !pstats[i].is_empty() {
                println!("          {}", pstats[i]);
            }
        }
    }
}
