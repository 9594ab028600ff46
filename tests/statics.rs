//! Issue 2: static mesh load, load sharing, symmetry, and the paper's
//! quasi-static finite-element comparison.

mod common;
use gearbox_sim::model::statics::{solve, StaticOptions};
use gearbox_sim::model::{ContactState, GearboxModel, GearboxParams, MeshForce, StiffnessMode};
use gearbox_sim::telemetry::load_sharing;

fn static_forces(p: GearboxParams, t: f64) -> (GearboxModel, Vec<MeshForce>) {
    let model = GearboxModel::new(p);
    let sol = solve(&model, t, &StaticOptions::default(), None).expect("static");
    assert!(!sol.smoothed_fallback);
    let mut f = vec![MeshForce::default(); model.elements().meshes.len()];
    model.mesh_forces_with_mode(t, &sol.x, StiffnessMode::Mean, &mut f);
    (model, f)
}

#[test]
fn without_gravity_every_mesh_carries_the_nominal_load() {
    let cfg = common::config_with(&["gravity_enabled:=false"]);
    let nominal = cfg.model.nominal_mesh_load_n();
    assert!(
        (nominal - 113.9e3).abs() < 50.0,
        "T / (N r_c (cos a_s + cos a_r)) = {nominal}"
    );
    let (_, f) = static_forces(cfg.model, 0.0);
    for m in &f {
        assert!(
            (m.drive_n - nominal).abs() < 1e-6 * nominal,
            "drive {} vs {nominal}",
            m.drive_n
        );
        assert_eq!(m.back_n, 0.0);
        assert_eq!(m.state, ContactState::Drive);
    }
}

#[test]
fn under_the_paper_torque_every_drive_force_is_positive_and_scales_with_torque() {
    let (_, f1) = static_forces(common::config_with(&["gravity_enabled:=false"]).model, 0.0);
    let (_, f2) = static_forces(
        common::config_with(&["gravity_enabled:=false", "operating.carrier_torque_n_m:=90000.0"]).model,
        0.0,
    );
    for (a, b) in f1.iter().zip(&f2) {
        assert!(a.drive_n > 0.0);
        assert!((a.drive_n / b.drive_n - 2.0).abs() < 1e-9);
    }
}

#[test]
fn with_gravity_load_sharing_differs_among_planets() {
    let (_, f) = static_forces(common::config_with(&[]).model, 0.0);
    let mut ls = vec![0.0; 3];
    load_sharing(&f, &mut ls);
    let spread = ls.iter().cloned().fold(f64::MIN, f64::max) - ls.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.1, "load sharing {ls:?}");
    assert!((ls.iter().sum::<f64>() - 3.0).abs() < 1e-9);
}

#[test]
fn without_gravity_planets_share_equally_for_any_equal_spacing() {
    for n in [2, 3, 4] {
        let cfg = common::config_with(&["gravity_enabled:=false", &format!("planets.count:={n}")]);
        let nominal = cfg.model.nominal_mesh_load_n();
        let (_, f) = static_forces(cfg.model, 0.0);
        for m in &f {
            assert!(
                (m.drive_n - nominal).abs() < 1e-6 * nominal,
                "N = {n}: {} vs {nominal}",
                m.drive_n
            );
        }
    }
}

#[test]
fn unequal_spacing_without_gravity_still_carries_the_torque() {
    // Unequally spaced planets need not share equally, but the net
    // tangential load balances the torque exactly.
    let cfg = common::config_with(&["gravity_enabled:=false", "planets.angles_deg:=[0.0, 115.0, 245.0]"]);
    let p = cfg.model.clone();
    let (_, f) = static_forces(cfg.model, 0.0);
    let (ca_s, ca_r) = (
        p.sun_mesh.pressure_angle_rad.cos(),
        p.ring_mesh.pressure_angle_rad.cos(),
    );
    let torque: f64 = (0..3)
        .map(|j| (f[2 * j].drive_n * ca_s + f[2 * j + 1].drive_n * ca_r) * p.geometry.centre_distance_m)
        .sum();
    assert!(
        (torque - p.carrier_torque_n_m).abs() < 1e-6 * p.carrier_torque_n_m,
        "{torque}"
    );
}

#[test]
fn gravity_solution_is_rotation_equivariant() {
    use std::f64::consts::PI;
    let base = common::config_with(&["mesh_stiffness.variation:=constant"]).model;
    let (_, f0) = static_forces(base.clone(), 0.0);
    let close =
        |a: &MeshForce, b: &MeshForce| (a.drive_n - b.drive_n).abs() < 1e-3 && (a.back_n - b.back_n).abs() < 1e-3;
    // (a) Planets shifted by 120 degrees, gravity kept: the same physical
    // set, relabelled, so planet j now behaves as planet j+1 did.
    let mut shifted = base.clone();
    shifted.planet_angles_rad = base.planet_angles_rad.iter().map(|a| a + 2.0 * PI / 3.0).collect();
    let (_, f1) = static_forces(shifted, 0.0);
    // (b) Planets and gravity rotated together by 50 degrees: a rigid
    // rotation of everything, so every planet keeps its forces.
    let mut rotated = base.clone();
    rotated.planet_angles_rad = base.planet_angles_rad.iter().map(|a| a + 50f64.to_radians()).collect();
    rotated.initial_carrier_angle_rad = base.initial_carrier_angle_rad - 50f64.to_radians();
    let (_, f2) = static_forces(rotated, 0.0);
    for j in 0..3 {
        for g in 0..2 {
            let a = &f0[2 * ((j + 1) % 3) + g];
            assert!(
                close(a, &f1[2 * j + g]),
                "shift: planet {j} gear {g}: {a:?} vs {:?}",
                f1[2 * j + g]
            );
            assert!(close(&f0[2 * j + g], &f2[2 * j + g]), "rotation: planet {j} gear {g}");
        }
    }
    // And the gravity case is not trivially symmetric.
    assert!((f0[0].drive_n - f0[2].drive_n).abs() > 1e3);
}

#[test]
fn jacobian_matches_finite_differences() {
    // At a wedged, gravity-loaded equilibrium, away from kinks.
    let cfg = common::config_with(&[
        "carrier_ring_bearing.clearance_mm:=0.01",
        "planet_bearing.clearance_mm:=0.002",
        "sun_ring_bearing.stiffness_n_per_m:=1.0e8",
        "sun_ring_bearing.clearance_mm:=0.001",
    ]);
    let model = GearboxModel::new(cfg.model);
    let sol = solve(&model, 0.0, &StaticOptions::default(), None).unwrap();
    let n = model.dofs();
    let mut k = vec![0.0; n * n];
    model.tangent_stiffness(&sol.x, 0.0, StiffnessMode::Mean, &mut k);
    let mut kd = vec![gearbox_sim::model::Drive::default(); model.elements().meshes.len()];
    let (mut rp, mut rm) = (vec![0.0; n], vec![0.0; n]);
    let h = 1e-10;
    for j in 0..n {
        let mut xp = sol.x.clone();
        let mut xm = sol.x.clone();
        xp[j] += h;
        xm[j] -= h;
        model.static_residual(&xp, 0.0, StiffnessMode::Mean, &mut kd, &mut rp);
        model.static_residual(&xm, 0.0, StiffnessMode::Mean, &mut kd, &mut rm);
        for i in 0..n {
            let fd = -(rp[i] - rm[i]) / (2.0 * h);
            let scale = k[i * n + i].abs().max(1e6);
            assert!(
                (fd - k[i * n + j]).abs() < 1e-5 * scale,
                "K[{i},{j}] = {} vs finite difference {fd}",
                k[i * n + j]
            );
        }
    }
}

#[test]
fn quasi_static_sweep_matches_the_papers_fe_wedging_intervals() {
    // Paper, Figs. 6-7 (FE and analytical, 34 Hz, gravity): wedging at the
    // 2nd sun-planet mesh over about [0.60, 0.92] of the carrier cycle and
    // at the 2nd ring-planet mesh over [0, 0.08] and [0.78, 1].
    let out = common::bin()
        .args(["static", "--sweep", "680", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let find = |planet: u64, gear: &str| {
        v.as_array()
            .unwrap()
            .iter()
            .find(|m| m["planet"] == planet && m["gear"] == gear)
            .unwrap()["wedged_intervals"]
            .as_array()
            .unwrap()
            .clone()
    };
    let covered = |iv: &[serde_json::Value], a: f64, b: f64| {
        iv.iter()
            .map(|w| (w[0].as_f64().unwrap(), w[1].as_f64().unwrap()))
            .map(|(s, e)| (e.min(b) - s.max(a)).max(0.0))
            .sum::<f64>()
    };
    let sun2 = find(2, "sun");
    // The main interval [0.60, 0.92] is covered to within 0.02 at each end.
    assert!(covered(&sun2, 0.62, 0.90) > 0.28 - 1e-9, "{sun2:?}");
    assert!(
        covered(&sun2, 0.0, 0.58) < 1e-9 && covered(&sun2, 0.94, 1.0) < 1e-9,
        "{sun2:?}"
    );
    let ring2 = find(2, "ring");
    assert!(
        covered(&ring2, 0.0, 0.07) > 0.07 - 1e-9 && covered(&ring2, 0.79, 1.0) > 0.21 - 1e-9,
        "{ring2:?}"
    );
    assert!(covered(&ring2, 0.10, 0.76) < 1e-9, "{ring2:?}");
}

#[test]
fn static_json_from_the_binary_has_every_mesh() {
    let out = common::bin()
        .args(["static", "--json", "--ros-args", "-p", "gravity_enabled:=false"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let meshes = v["meshes"].as_array().unwrap();
    assert_eq!(meshes.len(), 6);
    for m in meshes {
        assert!(m["planet"].as_u64().unwrap() >= 1);
        assert!(matches!(m["gear"].as_str().unwrap(), "sun" | "ring"));
        assert!((m["drive_force_n"].as_f64().unwrap() - 113.87e3).abs() < 10.0);
        assert_eq!(m["back_force_n"].as_f64().unwrap(), 0.0);
    }
}

#[test]
fn smoothed_contact_law_approaches_the_exact_one() {
    let exact = common::config_with(&["mesh_stiffness.variation:=constant"]).model;
    let smooth = common::config_with(&[
        "mesh_stiffness.variation:=constant",
        "contact.law:=smoothed",
        "contact.smoothing_sigma:=500.0",
    ])
    .model;
    let (_, fe) = static_forces(exact, 0.0);
    let (_, fs) = static_forces(smooth, 0.0);
    for (a, b) in fe.iter().zip(&fs) {
        assert!(
            (a.drive_n - b.drive_n).abs() < 1e-3 * a.drive_n.max(1.0),
            "{a:?} vs {b:?}"
        );
        assert!((a.back_n - b.back_n).abs() < 1e-3 * 113.9e3, "{a:?} vs {b:?}");
        assert_eq!(a.state, b.state);
    }
}

#[test]
fn external_carrier_force_moves_the_equilibrium() {
    use gearbox_sim::model::Loads;
    let mut model = GearboxModel::new(common::config_with(&["gravity_enabled:=false"]).model);
    let base = solve(&model, 0.0, &StaticOptions::default(), None).unwrap();
    let mut loads: Loads = model.loads().clone();
    loads.external_force_x_n = 50e3;
    loads.external_torque_n_m = 18e3;
    model.set_loads(loads);
    let moved = solve(&model, 0.0, &StaticOptions::default(), None).unwrap();
    // 10% more torque: 10% more load on every mesh in the mean.
    let mut f0 = vec![MeshForce::default(); 6];
    let mut f1 = vec![MeshForce::default(); 6];
    model.mesh_forces_with_mode(0.0, &base.x, StiffnessMode::Mean, &mut f0);
    model.mesh_forces_with_mode(0.0, &moved.x, StiffnessMode::Mean, &mut f1);
    let mean = |f: &[MeshForce]| f.iter().map(|m| m.drive_n - m.back_n).sum::<f64>() / 6.0;
    assert!(
        (mean(&f1) / mean(&f0) - 1.1).abs() < 1e-3,
        "{} {}",
        mean(&f1),
        mean(&f0)
    );
    assert!(moved.x[0] > base.x[0] + 1e-6, "carrier moved along +x");
}
