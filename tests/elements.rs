//! Issue 2: the deflection identities of MODEL.md hold by construction.

mod common;
use gearbox_sim::model::{Gear, GearboxModel, MeshForce};

fn deflections(model: &GearboxModel, x: &[f64]) -> Vec<MeshForce> {
    let mut f = vec![MeshForce::default(); model.elements().meshes.len()];
    model.mesh_forces(0.0, x, &mut f);
    f
}

#[test]
fn pure_rotation_gives_back_deflection_minus_drive() {
    let model = GearboxModel::new(common::config_with(&[]).model);
    let n = model.dofs();
    for dof in [2usize, 5, 8, 11] {
        let mut x = vec![0.0; n];
        x[dof] = 1e-6;
        for m in deflections(&model, &x) {
            assert!(
                (m.back_deflection_m + m.drive_deflection_m).abs() < 1e-18,
                "rotation of dof {dof}: {m:?}"
            );
            assert!(m.radial_closure_m.abs() < 1e-18);
        }
    }
}

#[test]
fn radial_approach_adds_r_sin_a_to_both_flanks() {
    let p = common::config_with(&[]).model;
    let model = GearboxModel::new(p.clone());
    let n = model.dofs();
    let r = 1e-6;
    for (e, mesh) in model.elements().meshes.iter().enumerate() {
        let psi = p.planet_angles_rad[mesh.planet];
        let mut x = vec![0.0; n];
        // Sun moves towards the planet; the ring moves away from it (its
        // teeth at the planet then move towards the planet centre).
        let (base, sign, a) = match mesh.gear {
            Gear::Sun => (model.layout().sun(), 1.0, p.sun_mesh.pressure_angle_rad),
            Gear::Ring => (model.layout().ring(), -1.0, p.ring_mesh.pressure_angle_rad),
        };
        x[base] = sign * r * psi.cos();
        x[base + 1] = sign * r * psi.sin();
        let m = deflections(&model, &x)[e];
        assert!((m.radial_closure_m - r).abs() < 1e-18, "{m:?}");
        assert!((m.drive_deflection_m - r * a.sin()).abs() < 1e-18);
        assert!((m.back_deflection_m - r * a.sin()).abs() < 1e-18);
    }
}

#[test]
fn drive_plus_back_is_twice_sin_a_times_radial_for_any_displacement() {
    let p = common::config_with(&[]).model;
    let model = GearboxModel::new(p.clone());
    let n = model.dofs();
    let x: Vec<f64> = (0..n).map(|i| 1e-6 * ((i * 7 + 3) as f64).sin()).collect();
    for (m, mesh) in deflections(&model, &x).iter().zip(&model.elements().meshes) {
        let a = match mesh.gear {
            Gear::Sun => p.sun_mesh.pressure_angle_rad,
            Gear::Ring => p.ring_mesh.pressure_angle_rad,
        };
        assert!((m.drive_deflection_m + m.back_deflection_m - 2.0 * a.sin() * m.radial_closure_m).abs() < 1e-18);
    }
}
