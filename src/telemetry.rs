//! Plain data that crosses threads: one telemetry [`Sample`] per tick.

use crate::model::{BearingForce, GearboxModel, MeshForce, ToothContacts};

/// What the gearbox does at one tick. Buffers are sized once per model and
/// refilled in place, so producing a sample does not allocate.
#[derive(Debug, Clone, Default)]
pub struct Sample {
    pub tick: u64,
    /// Simulation time (s).
    pub t_secs: f64,
    pub carrier_angle_rad: f64,
    /// Meshes in model order: for planet j, `2j` is sun-planet, `2j + 1` ring-planet.
    pub meshes: Vec<MeshForce>,
    /// Planet bearings 1..N, then carrier-ring, then sun-ring.
    pub bearings: Vec<BearingForce>,
    /// Per planet: N times its share of the net sun-mesh force (1 = equal sharing).
    pub load_sharing: Vec<f64>,
    /// Displacements (m; rotations as `r theta`) and velocities (m/s).
    pub x_m: Vec<f64>,
    pub v_m_per_s: Vec<f64>,
    /// Applied carrier torque at this tick, incl. external command (N m).
    pub carrier_torque_n_m: f64,
    /// Ground truth: the tooth pairs in contact at each mesh (model order).
    pub tooth_contacts: Vec<ToothContacts>,
}

impl Sample {
    pub fn for_model(model: &GearboxModel) -> Self {
        let n = model.dofs();
        let p = model.layout().planets();
        Sample {
            meshes: vec![MeshForce::default(); 2 * p],
            bearings: vec![BearingForce::default(); p + 2],
            load_sharing: vec![0.0; p],
            x_m: vec![0.0; n],
            v_m_per_s: vec![0.0; n],
            tooth_contacts: vec![ToothContacts::default(); 2 * p],
            ..Default::default()
        }
    }

    /// Copies `other` into `self`, reusing the buffers (no allocation once
    /// they have the sizes).
    pub fn copy_from(&mut self, other: &Sample) {
        self.tick = other.tick;
        self.t_secs = other.t_secs;
        self.carrier_angle_rad = other.carrier_angle_rad;
        self.meshes.clone_from(&other.meshes);
        self.bearings.clone_from(&other.bearings);
        self.load_sharing.clone_from(&other.load_sharing);
        self.x_m.clone_from(&other.x_m);
        self.v_m_per_s.clone_from(&other.v_m_per_s);
        self.carrier_torque_n_m = other.carrier_torque_n_m;
        self.tooth_contacts.clone_from(&other.tooth_contacts);
    }

    /// Fills from the state `y = [x, v]` at time `t`.
    pub fn fill(&mut self, model: &GearboxModel, tick: u64, t: f64, y: &[f64]) {
        let n = model.dofs();
        self.tick = tick;
        self.t_secs = t;
        self.carrier_angle_rad = model.carrier_angle_rad(t);
        self.x_m.copy_from_slice(&y[..n]);
        self.v_m_per_s.copy_from_slice(&y[n..]);
        model.mesh_forces(t, &y[..n], &mut self.meshes);
        model.bearing_forces(&y[..n], &mut self.bearings);
        load_sharing(&self.meshes, &mut self.load_sharing);
        for (e, c) in self.tooth_contacts.iter_mut().enumerate() {
            *c = model.teeth_in_contact(e, t);
        }
        let l = model.loads();
        self.carrier_torque_n_m = l.carrier_torque_n_m + l.external_torque_n_m;
    }
}

/// Load-sharing factor per planet from the net sun-planet mesh forces.
pub fn load_sharing(meshes: &[MeshForce], out: &mut [f64]) {
    let total: f64 = out
        .iter()
        .enumerate()
        .map(|(j, _)| meshes[2 * j].drive_n - meshes[2 * j].back_n)
        .sum();
    let n = out.len() as f64;
    for (j, o) in out.iter_mut().enumerate() {
        let net = meshes[2 * j].drive_n - meshes[2 * j].back_n;
        *o = if total.abs() > 0.0 { n * net / total } else { 0.0 };
    }
}
