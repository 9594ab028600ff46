//! `gearbox-sim static`: quasi-static equilibrium at t = 0, or over a
//! carrier cycle (`--sweep`, [`crate::model::statics::sweep`]).

use crate::config::Config;
use crate::model::statics::{self, StaticOptions};
use crate::model::{GearboxModel, MeshForce, StiffnessMode};
use anyhow::{Context, Result};
use serde::Serialize;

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

pub(super) fn static_cmd(cfg: &Config, json: bool, sweep: Option<usize>) -> Result<()> {
    let model = GearboxModel::new(cfg.model.clone());
    let n_mesh = model.elements().meshes.len();
    if let Some(points) = sweep {
        anyhow::ensure!(points >= 2, "--sweep needs at least 2 points");
        let rows = statics::sweep(&model, points)?;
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
