//! Issue 2: the exact piecewise-linear stepper against converged DOPRI5,
//! exactness on a linear problem, and the DOPRI5 fallback.

mod common;
use gearbox_sim::config::Config;
use gearbox_sim::integrate::{Rk4, Stepper};
use gearbox_sim::model::GearboxModel;
use gearbox_sim::sim::{initial_state, Engine, NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;

fn tooth_forces(cfg: &Config, ticks: usize) -> (Vec<f64>, Simulation) {
    let mut sim = Simulation::new(cfg).unwrap();
    let mut s = Sample::for_model(sim.model());
    let mut out = Vec::new();
    for _ in 0..ticks {
        sim.advance_tick(&mut NoHandler).unwrap();
        sim.fill_sample(&mut s);
        out.extend(s.meshes.iter().flat_map(|m| [m.drive_n, m.back_n]));
    }
    (out, sim)
}

fn rms_error_percent(a: &[f64], b: &[f64]) -> (f64, f64) {
    common::rms_and_max_percent(a, b, 113.87e3)
}

fn tight() -> [&'static str; 4] {
    [
        "integrator.method:=dopri5",
        "integrator.rel_tol:=1.0e-10",
        "integrator.abs_tol_m:=1.0e-14",
        "integrator.max_step_s:=1.0e-4",
    ]
}

#[test]
fn exact_matches_converged_dopri5_on_the_paper_example() {
    // 0.6 s of the wedging case: gravity, stiffness switches, contact events.
    let (reference, _) = tooth_forces(&common::config_with(&tight()), 600);
    let (exact, sim) = tooth_forces(
        &common::config_with(&["integrator.method:=exact", "integrator.exact_substep_s:=5.0e-5"]),
        600,
    );
    let (rms, max) = rms_error_percent(&exact, &reference);
    eprintln!("exact (50 us substeps) vs DOPRI5 1e-10: RMS {rms:.4}% max {max:.4}% of nominal");
    assert!(rms < 0.01 && max < 1.0, "RMS {rms}% max {max}%");
    let Engine::Exact(e) = sim.engine() else {
        panic!("not the exact stepper")
    };
    let p = e.piecewise_stats();
    assert!(p.events_located > 10 && p.regimes_built > 10, "{p:?}");
    assert_eq!(p.fallback_steps, 0);
}

#[test]
fn default_settings_meet_the_accuracy_target() {
    // The accuracy half of the speed target (the speed half is the
    // `speed` benchmark): RMS tooth-force error below 0.5% of nominal.
    let (reference, _) = tooth_forces(&common::config_with(&tight()), 600);
    let (exact, _) = tooth_forces(&common::config_with(&[]), 600);
    let (rms, max) = rms_error_percent(&exact, &reference);
    eprintln!("default exact stepper vs DOPRI5 1e-10: RMS {rms:.4}% max {max:.4}% of nominal");
    assert!(rms < 0.5, "RMS {rms}%");
}

#[test]
fn exact_on_a_linear_problem_is_exact() {
    let cfg = common::config_with(&[
        "damping.modal_damping_ratio:=0.02",
        "mesh_stiffness.variation:=constant",
        "gravity_enabled:=false",
        "aero.enabled:=true",
        "carrier_ring_bearing.clearance_mm:=0.0",
        "sun_mesh.backlash_mm:=5.0",
        "ring_mesh.backlash_mm:=5.0",
        "sun_mesh.radial_gap_mm:=5.0",
        "ring_mesh.radial_gap_mm:=5.0",
        "integrator.method:=exact",
    ]);
    let mut model = GearboxModel::new(cfg.model.clone());
    let mut y0 = initial_state(&model).unwrap();
    let n = model.dofs();
    for i in 0..n {
        y0[n + i] = 1e-3 * ((i as f64) * 0.7).sin();
    }
    // Converged RK4 (error ~1e-16 m at 0.25 us) as the reference.
    let t_end = 0.0123;
    let mut rk = Rk4::new(0.25e-6, 0.0, &y0);
    rk.advance_to(&mut model, t_end, &mut NoHandler).unwrap();
    let mut engine = gearbox_sim::sim::build_engine(&cfg.integrator, &model, 0.0, &y0);
    while engine.t() < t_end {
        engine.step(&mut model, t_end, &mut NoHandler).unwrap();
    }
    assert_eq!(engine.t(), t_end);
    let err = (0..n).map(|i| (engine.y()[i] - rk.y()[i]).abs()).fold(0.0, f64::max);
    let scale = (0..n).map(|i| (rk.y()[i] - y0[i]).abs()).fold(0.0, f64::max);
    eprintln!("linear problem: exact vs RK4 0.25 us: {err:.3e} m (motion {scale:.3e} m)");
    assert!(err < 1e-9 * scale, "error {err:.3e} m against motion {scale:.3e} m");
}

#[test]
fn closed_clearance_bearing_falls_back_to_dopri5_and_stays_accurate() {
    // A 50 um carrier-ring clearance closes under gravity: not piecewise
    // linear there, so the stepper hands over to DOPRI5.
    let extra = "carrier_ring_bearing.clearance_mm:=0.05";
    let mut t = tight().to_vec();
    t.push(extra);
    let (reference, _) = tooth_forces(&common::config_with(&t), 300);
    let (exact, sim) = tooth_forces(&common::config_with(&[extra, "integrator.method:=exact"]), 300);
    let Engine::Exact(e) = sim.engine() else { panic!() };
    assert!(e.piecewise_stats().fallback_steps > 0, "{:?}", e.piecewise_stats());
    let (rms, _) = rms_error_percent(&exact, &reference);
    eprintln!("with fallback: RMS {rms:.4}% of nominal, {:?}", e.piecewise_stats());
    assert!(rms < 0.5, "RMS {rms}%");
}
