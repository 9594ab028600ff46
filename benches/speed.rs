//! Speed/accuracy curve of the integrators on the paper's example with full
//! nonlinearity (gravity, rectangular mesh stiffness, exact contact,
//! clearance bearings), side by side in one run.
//!
//!     cargo bench --bench speed [-- --duration SECS]
//!
//! Error: RMS over every tick (1 kHz) and every tooth force (drive and back,
//! all meshes) of the difference to a tight-tolerance DOPRI5 reference run
//! of the same code, in % of the nominal mesh load.

use gearbox_sim::config::{Config, ConfigSource, IntegratorSettings};
use gearbox_sim::integrate::OdeSystem;
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;
use std::hint::black_box;
use std::time::Instant;

fn run(cfg: &Config, duration: f64) -> (Vec<f64>, f64, u64, u64) {
    let mut sim = Simulation::new(cfg).expect("initial state");
    let ticks = (duration * cfg.simulation.tick_rate_hz).round() as u64;
    let mut s = Sample::for_model(sim.model());
    let mut forces = Vec::with_capacity(ticks as usize * s.meshes.len() * 2);
    let start = Instant::now();
    for _ in 0..ticks {
        sim.advance_tick(&mut NoHandler).expect("integration");
        sim.fill_sample(&mut s);
        for m in &s.meshes {
            forces.push(m.drive_n);
            forces.push(m.back_n);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    (forces, wall, sim.stats().rhs_evaluations, sim.stats().accepted_steps)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let duration = args
        .iter()
        .position(|a| a == "--duration")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(10.0);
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
    reference.integrator = IntegratorSettings::Dopri5 {
        rel_tol: 1e-11,
        abs_tol_m: 1e-15,
        max_step_secs: 1e-3,
    };
    let (ref_f, ref_wall, ref_rhs, _) = run(&reference, duration);
    println!(
        "reference: dopri5 rel_tol 1e-11, abs_tol 1e-15 m: {:.1}x real time, {} rhs evaluations",
        duration / ref_wall,
        ref_rhs
    );
    println!();
    println!(
        "{:<8} {:>12} {:>12} {:>10} {:>10} {:>12} {:>12}",
        "method", "setting", "x_realtime", "steps", "rhs_evals", "rms_err_%", "max_err_%"
    );
    let mut cases: Vec<(String, IntegratorSettings)> = Vec::new();
    for tol in [1e-3, 1e-4, 1e-5, 3e-6, 2e-6, 1e-6, 1e-7, 1e-8] {
        cases.push((
            format!("rtol {tol:.0e}"),
            IntegratorSettings::Dopri5 {
                rel_tol: tol,
                abs_tol_m: tol * 1e-3,
                max_step_secs: 1e-3,
            },
        ));
    }
    // Extra DOPRI5 (rel_tol, abs_tol_m) pairs: GEARBOX_BENCH_DOPRI5="1e-4,1e-10;1e-3,3e-11".
    if let Ok(extra) = std::env::var("GEARBOX_BENCH_DOPRI5") {
        for pair in extra.split(';').filter(|p| !p.is_empty()) {
            let (r, a) = pair.split_once(',').expect("rel_tol,abs_tol_m");
            let (r, a): (f64, f64) = (r.parse().unwrap(), a.parse().unwrap());
            cases.push((
                format!("{r:.0e}/{a:.0e}"),
                IntegratorSettings::Dopri5 {
                    rel_tol: r,
                    abs_tol_m: a,
                    max_step_secs: 1e-3,
                },
            ));
        }
    }
    for sub_us in [31.25, 62.5, 100.0, 125.0, 250.0] {
        cases.push((
            format!("sub {sub_us} us"),
            IntegratorSettings::Exact {
                substep_secs: sub_us * 1e-6,
                rel_tol: 1e-6,
                abs_tol_m: 1e-9,
                max_step_secs: 1e-3,
            },
        ));
    }
    for h_us in [10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0] {
        cases.push((
            format!("h {h_us} us"),
            IntegratorSettings::Rk4 { step_secs: h_us * 1e-6 },
        ));
    }
    // GEARBOX_BENCH_ONLY=exact|dopri5|rk4 runs one family only.
    let only = std::env::var("GEARBOX_BENCH_ONLY").ok();
    for (label, integ) in cases {
        let family = match integ {
            IntegratorSettings::Rk4 { .. } => "rk4",
            IntegratorSettings::Dopri5 { .. } => "dopri5",
            IntegratorSettings::Exact { .. } => "exact",
        };
        if only.as_deref().is_some_and(|o| o != family) {
            continue;
        }
        let mut cfg = base.clone();
        cfg.integrator = integ.clone();
        // Best wall time of three identical runs.
        let mut best = f64::INFINITY;
        let mut out = None;
        for _ in 0..3 {
            let r = run(&cfg, duration);
            best = best.min(r.1);
            out = Some(r);
        }
        let (f, _, rhs, steps) = out.unwrap();
        let (mut sum, mut max) = (0.0, 0.0f64);
        let finite = f.iter().all(|v| v.is_finite());
        for (a, b) in f.iter().zip(&ref_f) {
            let d = (a - b) / nominal;
            sum += d * d;
            max = max.max(d.abs());
        }
        let rms = (sum / f.len() as f64).sqrt() * 100.0;
        let method = match integ {
            IntegratorSettings::Rk4 { .. } => "rk4",
            IntegratorSettings::Dopri5 { .. } => "dopri5",
            IntegratorSettings::Exact { .. } => "exact",
        };
        if finite {
            println!(
                "{method:<8} {label:>12} {:>12.1} {steps:>10} {rhs:>10} {rms:>12.4} {:>12.4}",
                duration / best,
                max * 100.0
            );
        } else {
            println!(
                "{method:<8} {label:>12} {:>12} {steps:>10} {rhs:>10} {:>12} {:>12}",
                "unstable", "-", "-"
            );
        }
    }
}
