//! The physical signal of a housing accelerometer: the ring's lumped
//! rigid-body acceleration along the sensor axis (fixed frame), plus each
//! planet's mesh-force fluctuation through a transmission path whose weight
//! follows the planet as it passes the sensor (docs/MODEL.md, Sensors).

use super::settings::{AccelerometerSettings, Direction};
use super::window::{wrap, Window};
use crate::model::outputs::{MESH0, RING_U, RING_X, RING_Y};
use crate::model::{GearboxModel, GearboxParams};
use std::f64::consts::{PI, TAU};

/// The ring's acceleration in the fixed housing frame (m/s^2); `u` is its
/// rotational acceleration as a length at the base circle (`r theta''`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RingAcceleration {
    pub x_m_per_s2: f64,
    pub y_m_per_s2: f64,
    pub u_m_per_s2: f64,
}

/// The ring's fixed-frame acceleration from the model's outputs `o` (see
/// `model::outputs`) at a carrier angle with sine and cosine `(s, c)`.
#[inline]
pub fn ring_acceleration(o: &[f64], (s, c): (f64, f64)) -> RingAcceleration {
    // The absolute acceleration on the carrier axes, rotated to the fixed frame.
    let (cx, cy) = (o[RING_X], o[RING_Y]);
    RingAcceleration {
        x_m_per_s2: c * cx - s * cy,
        y_m_per_s2: s * cx + c * cy,
        // A rotation about the axis is the same in both frames.
        u_m_per_s2: o[RING_U],
    }
}

/// The steady tooth force each mesh would carry under the current loads
/// with equal sharing (N): what an accelerometer, blind to static load,
/// does not see. `T / (N r_c (cos a_s + cos a_r))`, `T` the carrier torque
/// with the external and mean aerodynamic torque.
pub fn steady_mesh_load_n(model: &GearboxModel) -> f64 {
    let l = model.loads();
    let torque =
        l.carrier_torque_n_m + l.external_torque_n_m + if l.aero.enabled { l.aero.mean_torque_n_m } else { 0.0 };
    let p = model.params();
    torque
        / (p.planet_count() as f64
            * p.geometry.centre_distance_m
            * (p.sun_mesh.pressure_angle_rad.cos() + p.ring_mesh.pressure_angle_rad.cos()))
}

/// One accelerometer's model (no signal chain: see `conditioning`).
#[derive(Debug, Clone)]
pub struct Accelerometer {
    /// Unit axis in the fixed frame.
    axis: (f64, f64),
    tangential: bool,
    window: Window,
    rigid_body_gain: f64,
    ring_gain: f64,
    sun_gain: f64,
    /// `psi_j - angle`, wrapped: planet j's angle from the sensor is the
    /// carrier angle plus this (one wrap per sample, not one per planet).
    offsets_rad: Vec<f64>,
}

impl Accelerometer {
    pub fn new(s: &AccelerometerSettings, params: &GearboxParams) -> Self {
        let (sa, ca) = s.angle_rad.sin_cos();
        Accelerometer {
            axis: match s.direction {
                Direction::Radial => (ca, sa),
                Direction::Tangential => (-sa, ca),
            },
            tangential: s.direction == Direction::Tangential,
            window: Window::new(s.window, s.window_width_rad),
            rigid_body_gain: s.rigid_body_gain,
            ring_gain: s.ring_path_gain_m_per_s2_per_n,
            sun_gain: s.sun_path_gain_m_per_s2_per_n,
            offsets_rad: params.planet_angles_rad.iter().map(|p| wrap(p - s.angle_rad)).collect(),
        }
    }

    /// The true acceleration along the axis (m/s^2): `ring` the ring's
    /// acceleration, `o` the model's outputs (the net mesh forces in model
    /// order from `MESH0`; planet j: `2j` sun, `2j + 1` ring), `steady_n`
    /// the load removed from each.
    pub fn acceleration(&self, carrier_angle_rad: f64, ring: &RingAcceleration, o: &[f64], steady_n: f64) -> f64 {
        let mut rigid = ring.x_m_per_s2 * self.axis.0 + ring.y_m_per_s2 * self.axis.1;
        if self.tangential {
            rigid += ring.u_m_per_s2;
        }
        let mut paths = 0.0;
        let phi = wrap(carrier_angle_rad);
        for (j, off) in self.offsets_rad.iter().enumerate() {
            // Both in (-pi, pi]: one turn at most to take off.
            let mut d = phi + off;
            if d > PI {
                d -= TAU;
            } else if d <= -PI {
                d += TAU;
            }
            let w = self.window.weight_wrapped(d);
            if w == 0.0 {
                continue;
            }
            let f_sun = o[MESH0 + 2 * j] - steady_n;
            let f_ring = o[MESH0 + 2 * j + 1] - steady_n;
            paths += w * (self.ring_gain * f_ring + self.sun_gain * f_sun);
        }
        self.rigid_body_gain * rigid + paths
    }
}
