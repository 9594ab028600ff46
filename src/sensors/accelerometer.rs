//! The physical signal of a housing accelerometer: the ring's lumped
//! rigid-body acceleration along the sensor axis (fixed frame), plus each
//! planet's mesh-force fluctuation through a transmission path whose weight
//! follows the planet as it passes the sensor (docs/MODEL.md, Sensors).

use super::settings::{AccelerometerSettings, Direction};
use super::window::{wrap, Window};
use crate::model::outputs::{OutputSet, RING_X, RING_Y};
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
/// `model::outputs`; `u` the index of the ring's u among them, if there)
/// at a carrier angle with sine and cosine `(s, c)`.
#[inline]
pub fn ring_acceleration(o: &[f64], (s, c): (f64, f64), u: Option<usize>) -> RingAcceleration {
    // The absolute acceleration on the carrier axes, rotated to the fixed frame.
    let (cx, cy) = (o[RING_X], o[RING_Y]);
    RingAcceleration {
        x_m_per_s2: c * cx - s * cy,
        y_m_per_s2: s * cx + c * cy,
        // A rotation about the axis is the same in both frames.
        u_m_per_s2: u.map_or(0.0, |u| o[u]),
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
    /// Where the path forces are among the outputs: every mesh's, or one
    /// per planet already weighted by this sensor's gains.
    paths_start: usize,
    planet_paths: bool,
    /// `psi_j - angle`, wrapped: planet j's angle from the sensor is the
    /// carrier angle plus this (one wrap per sample, not one per planet).
    offsets_rad: Vec<f64>,
    /// For runs of consecutive samples (`acceleration_in_run`): the carrier
    /// turn per sample (rad), `(cos, sin)` of the Hann phase `pi d / w`
    /// turned by `m` samples for `m < RUN_TABLE`, and each planet's angle
    /// from the sensor with the `(cos, sin)` of its phase at the run's base.
    step_rad: f64,
    phase_steps: Vec<(f64, f64)>,
    base: Vec<(f64, f64, f64)>,
}

/// Samples a run's tables reach; a longer run starts again from a new base.
pub const RUN_TABLE: usize = 64;

/// `(cos m a, sin m a)` for `m < RUN_TABLE`.
pub fn turn_table(a: f64) -> Vec<(f64, f64)> {
    (0..RUN_TABLE)
        .map(|m| {
            let (s, c) = (m as f64 * a).sin_cos();
            (c, s)
        })
        .collect()
}

impl Accelerometer {
    /// `period_secs`: that of the exact samples (for runs of them);
    /// `outputs` the model's (the sensor settings' [`output_set`]).
    ///
    /// [`output_set`]: super::SensorSettings::output_set
    pub fn new(s: &AccelerometerSettings, params: &GearboxParams, period_secs: f64, outputs: OutputSet) -> Self {
        let planet_paths = match outputs {
            OutputSet::Meshes => false,
            OutputSet::PlanetPaths { gains, ring_u } => {
                assert!(
                    gains == Some((s.sun_path_gain_m_per_s2_per_n, s.ring_path_gain_m_per_s2_per_n))
                        && (ring_u || s.direction == Direction::Radial),
                    "outputs {outputs:?} do not hold what accelerometer {} reads",
                    s.name
                );
                true
            }
        };
        let (sa, ca) = s.angle_rad.sin_cos();
        let step_rad = params.carrier_speed_rad_per_s() * period_secs;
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
            paths_start: outputs.paths_start(),
            planet_paths,
            offsets_rad: params.planet_angles_rad.iter().map(|p| wrap(p - s.angle_rad)).collect(),
            step_rad,
            phase_steps: turn_table(PI * step_rad / s.window_width_rad),
            base: vec![(0.0, 1.0, 0.0); params.planet_angles_rad.len()],
        }
    }

    /// Planet `j`'s angle from the sensor, `d` in `(-pi, pi]`, for the
    /// carrier angle `phi` in `(-pi, pi]`.
    #[inline]
    fn planet_angle(&self, phi: f64, j: usize) -> f64 {
        // Both in (-pi, pi]: one turn at most to take off.
        let d = phi + self.offsets_rad[j];
        if d > PI {
            d - TAU
        } else if d <= -PI {
            d + TAU
        } else {
            d
        }
    }

    /// Starts a run of consecutive samples at the carrier angle `phi` (in
    /// `(-pi, pi]`): see [`acceleration_in_run`](Self::acceleration_in_run).
    pub fn start_run(&mut self, phi: f64) {
        let hann = self.window.is_hann();
        for j in 0..self.base.len() {
            let d = self.planet_angle(phi, j);
            let (s, c) = if hann {
                (PI * d / self.window.width_rad()).sin_cos()
            } else {
                (0.0, 1.0)
            };
            self.base[j] = (d, c, s);
        }
    }

    /// [`acceleration`](Self::acceleration) `m < RUN_TABLE` samples after
    /// the run's start, the Hann weights from the start's phases turned by
    /// the table (the same values to rounding, without a cosine or a wrap
    /// per planet and sample).
    #[inline]
    pub fn acceleration_in_run(&self, m: usize, ring: &RingAcceleration, o: &[f64], steady_n: f64) -> f64 {
        let (cm, sm) = self.phase_steps[m];
        let half = 0.5 * self.window.width_rad();
        let hann = self.window.is_hann();
        let turn = m as f64 * self.step_rad;
        self.signal(ring, o, steady_n, |j| {
            let (d0, c0, s0) = self.base[j];
            let d = d0 + turn;
            if d > PI || d <= -PI {
                // Past the wrap: the exact weight (once a turn).
                self.window.weight(d)
            } else if hann {
                if d.abs() >= half {
                    return 0.0;
                }
                let c = c0 * cm - s0 * sm;
                c * c
            } else {
                self.window.weight_wrapped(d)
            }
        })
    }

    /// The true acceleration along the axis (m/s^2): `ring` the ring's
    /// acceleration, `o` the model's outputs (the net mesh forces in model
    /// order, planet j: `2j` sun, `2j + 1` ring; or a path force per
    /// planet), `steady_n` the load removed from each mesh force.
    pub fn acceleration(&self, carrier_angle_rad: f64, ring: &RingAcceleration, o: &[f64], steady_n: f64) -> f64 {
        let phi = wrap(carrier_angle_rad);
        self.signal(ring, o, steady_n, |j| {
            self.window.weight_wrapped(self.planet_angle(phi, j))
        })
    }

    /// The rigid-body term plus each planet's paths, planet `j` weighted
    /// by `weight(j)`.
    #[inline(always)]
    fn signal(&self, ring: &RingAcceleration, o: &[f64], steady_n: f64, weight: impl Fn(usize) -> f64) -> f64 {
        let mut rigid = ring.x_m_per_s2 * self.axis.0 + ring.y_m_per_s2 * self.axis.1;
        if self.tangential {
            rigid += ring.u_m_per_s2;
        }
        let mut paths = 0.0;
        let p0 = self.paths_start;
        let steady = (self.ring_gain + self.sun_gain) * steady_n;
        // One loop, one call of `weight` (inlined).
        for j in 0..self.offsets_rad.len() {
            let w = weight(j);
            if w == 0.0 {
                continue;
            }
            paths += w * if self.planet_paths {
                o[p0 + j] - steady
            } else {
                // Planet j: sun mesh 2j, ring mesh 2j + 1.
                self.ring_gain * (o[p0 + 2 * j + 1] - steady_n) + self.sun_gain * (o[p0 + 2 * j] - steady_n)
            };
        }
        self.rigid_body_gain * rigid + paths
    }
}
