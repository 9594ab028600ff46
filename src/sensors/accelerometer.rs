//! The physical signal of a housing accelerometer: the ring's lumped
//! rigid-body acceleration along the sensor axis (fixed frame), plus each
//! planet's mesh-force fluctuation through a transmission path whose weight
//! follows the planet as it passes the sensor (docs/MODEL.md, Sensors).

use super::settings::{AccelerometerSettings, Direction};
use super::window::Window;
use crate::model::{GearboxModel, GearboxParams, MeshForce};

/// The ring's acceleration in the fixed housing frame (m/s^2); `u` is its
/// rotational acceleration as a length at the base circle (`r theta''`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RingAcceleration {
    pub x_m_per_s2: f64,
    pub y_m_per_s2: f64,
    pub u_m_per_s2: f64,
}

/// The ring's fixed-frame acceleration at time `t` from the state `y = [x, v]`
/// and its derivative `dy` (the model's right-hand side at `(t, y)`).
pub fn ring_acceleration(model: &GearboxModel, t: f64, y: &[f64], a: &[f64]) -> RingAcceleration {
    let n = model.dofs();
    let r = model.layout().ring();
    let (x, yy) = (y[r], y[r + 1]);
    let (vx, vy) = (y[n + r], y[n + r + 1]);
    let (ax, ay) = (a[r], a[r + 1]);
    // Carrier-frame coordinates to the fixed frame: a = R(phi) (a_c + 2 W x v_c - W^2 r_c).
    let w = model.params().carrier_speed_rad_per_s();
    let (cx, cy) = (ax - 2.0 * w * vy - w * w * x, ay + 2.0 * w * vx - w * w * yy);
    let (s, c) = model.carrier_angle_rad(t).sin_cos();
    RingAcceleration {
        x_m_per_s2: c * cx - s * cy,
        y_m_per_s2: s * cx + c * cy,
        // A rotation about the axis is the same in both frames.
        u_m_per_s2: a[r + 2],
    }
}

/// The steady tooth force each mesh would carry under the current loads
/// with equal sharing (N): what an accelerometer, blind to static load,
/// does not see. `T / (N r_c (cos a_s + cos a_r))`, `T` the carrier torque
/// with the external and mean aerodynamic torque.
pub fn steady_mesh_load_n(model: &GearboxModel) -> f64 {
    let p = model.params();
    let l = model.loads();
    let torque =
        l.carrier_torque_n_m + l.external_torque_n_m + if l.aero.enabled { l.aero.mean_torque_n_m } else { 0.0 };
    torque
        / (p.planet_count() as f64
            * p.geometry.centre_distance_m
            * (p.sun_mesh.pressure_angle_rad.cos() + p.ring_mesh.pressure_angle_rad.cos()))
}

/// One accelerometer's model (no signal chain: see `conditioning`).
#[derive(Debug, Clone)]
pub struct Accelerometer {
    angle_rad: f64,
    /// Unit axis in the fixed frame.
    axis: (f64, f64),
    tangential: bool,
    window: Window,
    rigid_body_gain: f64,
    ring_gain: f64,
    sun_gain: f64,
    /// Planet angles in the carrier frame.
    planet_angles_rad: Vec<f64>,
}

impl Accelerometer {
    pub fn new(s: &AccelerometerSettings, params: &GearboxParams) -> Self {
        let (sa, ca) = s.angle_rad.sin_cos();
        Accelerometer {
            angle_rad: s.angle_rad,
            axis: match s.direction {
                Direction::Radial => (ca, sa),
                Direction::Tangential => (-sa, ca),
            },
            tangential: s.direction == Direction::Tangential,
            window: Window::new(s.window, s.window_width_rad),
            rigid_body_gain: s.rigid_body_gain,
            ring_gain: s.ring_path_gain_m_per_s2_per_n,
            sun_gain: s.sun_path_gain_m_per_s2_per_n,
            planet_angles_rad: params.planet_angles_rad.clone(),
        }
    }

    /// Transmission-path weight of planet `j` at carrier angle `phi`: the
    /// planet is at `phi + psi_j` in the fixed frame.
    #[inline]
    pub fn path_weight(&self, j: usize, carrier_angle_rad: f64) -> f64 {
        self.window
            .weight(carrier_angle_rad + self.planet_angles_rad[j] - self.angle_rad)
    }

    /// The true acceleration along the axis (m/s^2): `ring` the ring's
    /// acceleration, `meshes` the mesh forces in model order (planet j:
    /// `2j` sun, `2j + 1` ring), `steady_n` the load removed from each.
    pub fn acceleration(
        &self,
        carrier_angle_rad: f64,
        ring: &RingAcceleration,
        meshes: &[MeshForce],
        steady_n: f64,
    ) -> f64 {
        let mut rigid = ring.x_m_per_s2 * self.axis.0 + ring.y_m_per_s2 * self.axis.1;
        if self.tangential {
            rigid += ring.u_m_per_s2;
        }
        let mut paths = 0.0;
        for j in 0..self.planet_angles_rad.len() {
            let w = self.path_weight(j, carrier_angle_rad);
            if w == 0.0 {
                continue;
            }
            let (sun, ring) = (&meshes[2 * j], &meshes[2 * j + 1]);
            let f_sun = sun.drive_n - sun.back_n - steady_n;
            let f_ring = ring.drive_n - ring.back_n - steady_n;
            paths += w * (self.ring_gain * f_ring + self.sun_gain * f_sun);
        }
        self.rigid_body_gain * rigid + paths
    }
}
