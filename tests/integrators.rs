//! Issue 2: integrator convergence order, energy conservation, landing on
//! tick times and breakpoints.

mod common;
use gearbox_sim::integrate::{Dopri5, Dopri5Options, NoHandler, OdeSystem, Rk4, Stepper};
use gearbox_sim::model::GearboxModel;
use gearbox_sim::sim::initial_state;

/// A linear, conservative, time-invariant gearbox: no damping, constant
/// mesh stiffness, zero clearances, backlash too large to close, no gravity;
/// the torque keeps every drive flank in contact. Starts from equilibrium
/// with a velocity kick that rings every mode by well under a micrometre.
fn linear_problem() -> (GearboxModel, Vec<f64>) {
    let cfg = common::config_with(&[
        "damping.modal_damping_ratio:=0.0",
        "mesh_stiffness.variation:=constant",
        "gravity_enabled:=false",
        "carrier_ring_bearing.clearance_mm:=0.0",
        "sun_mesh.backlash_mm:=5.0",
        "ring_mesh.backlash_mm:=5.0",
        "sun_mesh.radial_gap_mm:=5.0",
        "ring_mesh.radial_gap_mm:=5.0",
    ]);
    let model = GearboxModel::new(cfg.model);
    let mut y = initial_state(&model).unwrap();
    let n = model.dofs();
    for i in 0..n {
        y[n + i] = 1e-3 * ((i as f64) * 0.7).sin();
    }
    (model, y)
}

fn rk4_final(model: &mut GearboxModel, y0: &[f64], h: f64, t_end: f64) -> Vec<f64> {
    let mut s = Rk4::new(h, 0.0, y0);
    s.advance_to(model, t_end, &mut NoHandler).unwrap();
    assert_eq!(s.t(), t_end);
    s.y().to_vec()
}

fn err(a: &[f64], b: &[f64], n: usize) -> f64 {
    // Displacement error only (m).
    a[..n]
        .iter()
        .zip(&b[..n])
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn rk4_error_falls_about_16x_per_halved_step() {
    let (mut model, y0) = linear_problem();
    let n = model.dofs();
    let t_end = 0.01;
    let reference = rk4_final(&mut model, &y0, 0.25e-6, t_end);
    let hs = [8e-6, 4e-6, 2e-6];
    let errs: Vec<f64> = hs
        .iter()
        .map(|&h| err(&rk4_final(&mut model, &y0, h, t_end), &reference, n))
        .collect();
    eprintln!("rk4 errors at h = {hs:?}: {errs:?}");
    for w in errs.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (12.0..20.0).contains(&ratio),
            "RK4 error ratio {ratio:.2} per halving (errors {errs:?})"
        );
    }
}

#[test]
fn dopri5_converges_with_tolerance_and_lands_on_the_stop_time() {
    let (mut model, y0) = linear_problem();
    let n = model.dofs();
    let reference = rk4_final(&mut model, &y0, 0.25e-6, 0.01);
    let mut last = f64::INFINITY;
    for tol in [1e-5, 1e-7, 1e-9] {
        let abs_tol = (0..2 * n)
            .map(|i| if i < n { tol * 1e-3 } else { tol * 1e-3 * 2e4 })
            .collect();
        let mut s = Dopri5::new(
            Dopri5Options {
                rel_tol: tol,
                abs_tol,
                initial_step_secs: 1e-6,
                max_step_secs: 1e-3,
                min_step_secs: 1e-14,
            },
            0.0,
            &y0,
        );
        // Stop at every 1 ms tick, as the simulation does.
        for k in 1..=10 {
            s.advance_to(&mut model, k as f64 * 1e-3, &mut NoHandler).unwrap();
            assert_eq!(s.t(), k as f64 * 1e-3);
        }
        let e = err(s.y(), &reference, n);
        eprintln!(
            "dopri5 rel_tol {tol:.0e}: error {e:.3e} m, {} steps",
            s.stats().accepted_steps
        );
        assert!(
            e < last / 5.0,
            "dopri5 tol {tol}: error {e:.3e} did not shrink (previous {last:.3e})"
        );
        last = e;
    }
    assert!(last < 1e-9, "tightest tolerance error {last:.3e} m");
}

#[test]
fn energy_drift_is_bounded_and_shrinks_with_the_order_of_rk4() {
    let (mut model, y0) = linear_problem();
    let n = model.dofs();
    let mut scratch = vec![0.0; n];
    let e0 = model.energy(0.0, &y0, &mut scratch);
    // Kinetic energy of the kick sets the scale of what is being conserved.
    let kick: f64 = (0..n).map(|i| 0.5 * model.mass_diag()[i] * y0[n + i].powi(2)).sum();
    let drift = |h: f64, model: &mut GearboxModel| {
        let mut s = Rk4::new(h, 0.0, &y0);
        let mut worst = 0.0f64;
        let mut scratch = vec![0.0; n];
        for k in 1..=50 {
            s.advance_to(model, k as f64 * 1e-3, &mut NoHandler).unwrap();
            worst = worst.max((model.energy(s.t(), s.y(), &mut scratch) - e0).abs());
        }
        worst / kick
    };
    let d1 = drift(8e-6, &mut model);
    let d2 = drift(4e-6, &mut model);
    assert!(d1 < 1e-3, "relative energy drift {d1:.3e} over 50 ms at h = 8 us");
    let ratio = d1 / d2;
    eprintln!("relative energy drift over 50 ms: {d1:.3e} (h = 8 us), {d2:.3e} (h = 4 us), ratio {ratio:.1}");
    // RK4's amplification factor on a linear oscillator is
    // |R(i w h)|^2 = 1 - (w h)^6 / 72 + ..., so the energy lost over a fixed
    // time scales as h^5: a ratio of 32 per halving.
    assert!(
        (24.0..40.0).contains(&ratio),
        "energy drift ratio {ratio:.1} per halving ({d1:.3e} -> {d2:.3e})"
    );
}

#[test]
fn steppers_land_on_every_mesh_stiffness_switch() {
    let cfg = common::config_with(&[]);
    let mut model = GearboxModel::new(cfg.model);
    let y0 = initial_state(&model).unwrap();
    let mut s = Rk4::new(50e-6, 0.0, &y0);
    let mut t = 0.0;
    let mut switches = 0;
    while t < 0.1 {
        let bp = model.next_breakpoint(t);
        if bp > 0.1 {
            break;
        }
        s.advance_to(&mut model, bp, &mut NoHandler).unwrap();
        assert_eq!(s.t(), bp);
        t = bp;
        switches += 1;
    }
    // 6 meshes, 2 switches per mesh cycle, 34 Hz, 0.1 s (phases coincide in pairs or more).
    assert!(
        (2 * 34 / 10..=6 * 2 * 34 / 10 + 6).contains(&switches),
        "{switches} switches"
    );
    assert!(s.stats().breakpoint_landings > 0);
}
