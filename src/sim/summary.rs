//! Run summary, accumulated at every integrator step (peaks between ticks
//! are not lost): per mesh the force extremes, means and time fractions of
//! each contact state; per planet bearing the load extremes and mean.

use super::StepHandler;
use crate::model::{ContactState, GearboxModel, MeshForce};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct MeshSummary {
    pub planet: usize,
    pub gear: &'static str,
    pub max_drive_force_n: f64,
    pub mean_drive_force_n: f64,
    pub max_back_force_n: f64,
    pub mean_back_force_n: f64,
    pub wedged_fraction: f64,
    pub separated_fraction: f64,
    pub back_contact_fraction: f64,
    pub drive_contact_fraction: f64,
    /// Number of separate wedging episodes.
    pub wedging_events: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BearingSummary {
    pub name: String,
    pub max_force_n: f64,
    pub mean_force_n: f64,
    pub max_radial_n: f64,
    pub max_tangential_n: f64,
}

/// Accumulates time-weighted statistics over integrator steps.
#[derive(Debug, Clone)]
pub struct SummaryAccumulator {
    duration: f64,
    meshes: Vec<MeshSummary>,
    mesh_time: Vec<[f64; 4]>,
    last_state: Vec<ContactState>,
    bearings: Vec<BearingSummary>,
    scratch_mesh: Vec<MeshForce>,
    scratch_after: Vec<MeshForce>,
    scratch_bearing: Vec<(f64, f64)>,
}

impl SummaryAccumulator {
    pub fn new(model: &GearboxModel) -> Self {
        let p = model.layout().planets();
        let meshes = model
            .elements()
            .meshes
            .iter()
            .map(|m| MeshSummary {
                planet: m.planet + 1,
                gear: m.gear.as_str(),
                max_drive_force_n: f64::NEG_INFINITY,
                mean_drive_force_n: 0.0,
                max_back_force_n: f64::NEG_INFINITY,
                mean_back_force_n: 0.0,
                wedged_fraction: 0.0,
                separated_fraction: 0.0,
                back_contact_fraction: 0.0,
                drive_contact_fraction: 0.0,
                wedging_events: 0,
            })
            .collect();
        let mut names: Vec<String> = (1..=p).map(|j| format!("planet_{j}")).collect();
        names.push("carrier_ring".into());
        names.push("sun_ring".into());
        let bearings = names
            .into_iter()
            .map(|name| BearingSummary {
                name,
                max_force_n: 0.0,
                mean_force_n: 0.0,
                max_radial_n: 0.0,
                max_tangential_n: 0.0,
            })
            .collect();
        SummaryAccumulator {
            duration: 0.0,
            meshes,
            mesh_time: vec![[0.0; 4]; 2 * p],
            last_state: vec![ContactState::Drive; 2 * p],
            bearings,
            scratch_mesh: vec![MeshForce::default(); 2 * p],
            scratch_after: vec![MeshForce::default(); 2 * p],
            scratch_bearing: vec![(0.0, 0.0); p + 2],
        }
    }

    pub fn finish(mut self) -> RunSummary {
        let d = self.duration.max(f64::MIN_POSITIVE);
        for (m, t) in self.meshes.iter_mut().zip(&self.mesh_time) {
            m.mean_drive_force_n /= d;
            m.mean_back_force_n /= d;
            m.separated_fraction = t[0] / d;
            m.drive_contact_fraction = t[1] / d;
            m.back_contact_fraction = t[2] / d;
            m.wedged_fraction = t[3] / d;
        }
        for b in &mut self.bearings {
            b.mean_force_n /= d;
        }
        RunSummary {
            duration_secs: self.duration,
            meshes: self.meshes,
            bearings: self.bearings,
        }
    }
}

impl StepHandler<GearboxModel> for SummaryAccumulator {
    fn on_step(&mut self, model: &GearboxModel, t_prev: f64, t: f64, y: &[f64]) {
        let dt = t - t_prev;
        let x = &y[..model.dofs()];
        // The stiffness the step used (frozen over its interval), and the
        // one that holds just after `t`: steps end on stiffness switches, and
        // the force jumps there (issue 9: the peak is the later level).
        model.mesh_forces_frozen(x, &mut self.scratch_mesh);
        if model.stiffness_holds_after(t) {
            self.scratch_after.copy_from_slice(&self.scratch_mesh);
        } else {
            model.mesh_forces_after(t, x, &mut self.scratch_after);
        }
        model.bearing_force_components(x, &mut self.scratch_bearing);
        self.duration += dt;
        for (i, (f, a)) in self.scratch_mesh.iter().zip(&self.scratch_after).enumerate() {
            let s = &mut self.meshes[i];
            s.max_drive_force_n = s.max_drive_force_n.max(f.drive_n).max(a.drive_n);
            s.max_back_force_n = s.max_back_force_n.max(f.back_n).max(a.back_n);
            s.mean_drive_force_n += f.drive_n * dt;
            s.mean_back_force_n += f.back_n * dt;
            self.mesh_time[i][f.state as usize] += dt;
            if f.state == ContactState::Wedged && self.last_state[i] != ContactState::Wedged {
                s.wedging_events += 1;
            }
            self.last_state[i] = f.state;
        }
        let p = self.meshes.len() / 2;
        for (i, &(first_n, second_n)) in self.scratch_bearing.iter().enumerate() {
            let b = &mut self.bearings[i];
            // As `BearingForce::magnitude_n`.
            let magnitude_n = (first_n * first_n + second_n * second_n).sqrt();
            b.max_force_n = b.max_force_n.max(magnitude_n);
            b.mean_force_n += magnitude_n * dt;
            if i < p {
                b.max_radial_n = b.max_radial_n.max(first_n.abs());
                b.max_tangential_n = b.max_tangential_n.max(second_n.abs());
            }
        }
    }
}

/// What `simulate` reports.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub duration_secs: f64,
    pub meshes: Vec<MeshSummary>,
    pub bearings: Vec<BearingSummary>,
}
