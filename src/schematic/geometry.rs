//! What the schematic needs from the configuration: from the model
//! parameters, or read from a bag's `gearbox_sim/config.json` attachment
//! (serde_json of `config::Config`). Only these fields are read, so a
//! config from another program version with extra or renamed unrelated
//! fields still works.

use crate::model::GearboxParams;
use serde::Deserialize;
use std::f64::consts::TAU;

#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    pub planet_angles_rad: Vec<f64>,
    pub centre_distance_m: f64,
    pub sun_pitch_radius_m: f64,
    pub planet_pitch_radius_m: f64,
    pub ring_pitch_radius_m: f64,
    pub sun_pressure_angle_rad: f64,
    pub ring_pressure_angle_rad: f64,
    /// Carrier speed (rad/s), for the revolutions timeline.
    pub carrier_speed_rad_per_s: f64,
    pub initial_carrier_angle_rad: f64,
    /// Mesh load with equal sharing and no gravity (N): the force arrow scale.
    pub nominal_mesh_load_n: f64,
    pub mesh_frequency_hz: f64,
    /// Tooth counts (0: unknown, a config without them), to place a tooth
    /// on its pitch circle (`schematic::teeth`).
    pub sun_teeth: u32,
    pub planet_teeth: u32,
    pub ring_teeth: u32,
    /// Where the geometry came from, for the legend.
    pub source: GeometrySource,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometrySource {
    /// The bag's `gearbox_sim/config.json` attachment.
    Bag,
    /// The configuration of the running node.
    Running,
    /// The embedded default (paper example): the bag has no configuration.
    Default,
}

#[derive(Deserialize)]
struct RawConfig {
    model: RawModel,
}
#[derive(Deserialize)]
struct RawModel {
    planet_angles_rad: Vec<f64>,
    geometry: RawGeometry,
    sun_mesh: RawMesh,
    ring_mesh: RawMesh,
    mesh_frequency_hz: f64,
    carrier_torque_n_m: f64,
    #[serde(default)]
    initial_carrier_angle_rad: f64,
}
#[derive(Deserialize)]
struct RawGeometry {
    ring_teeth: u32,
    #[serde(default)]
    sun_teeth: u32,
    #[serde(default)]
    planet_teeth: u32,
    centre_distance_m: f64,
    sun_pitch_diameter_m: f64,
    planet_pitch_diameter_m: f64,
    ring_pitch_diameter_m: f64,
}
#[derive(Deserialize)]
struct RawMesh {
    pressure_angle_rad: f64,
}

impl Geometry {
    /// From the JSON of a recorded `config::Config`.
    pub fn from_config_json(json: &[u8]) -> Result<Self, serde_json::Error> {
        let c: RawConfig = serde_json::from_slice(json)?;
        let m = c.model;
        let g = m.geometry;
        let n = m.planet_angles_rad.len().max(1) as f64;
        let (a_s, a_r) = (m.sun_mesh.pressure_angle_rad, m.ring_mesh.pressure_angle_rad);
        Ok(Geometry {
            planet_angles_rad: m.planet_angles_rad,
            centre_distance_m: g.centre_distance_m,
            sun_pitch_radius_m: g.sun_pitch_diameter_m / 2.0,
            planet_pitch_radius_m: g.planet_pitch_diameter_m / 2.0,
            ring_pitch_radius_m: g.ring_pitch_diameter_m / 2.0,
            sun_pressure_angle_rad: a_s,
            ring_pressure_angle_rad: a_r,
            carrier_speed_rad_per_s: TAU * m.mesh_frequency_hz / g.ring_teeth.max(1) as f64,
            initial_carrier_angle_rad: m.initial_carrier_angle_rad,
            nominal_mesh_load_n: (m.carrier_torque_n_m / (n * g.centre_distance_m * (a_s.cos() + a_r.cos()))).abs(),
            mesh_frequency_hz: m.mesh_frequency_hz,
            sun_teeth: g.sun_teeth,
            planet_teeth: g.planet_teeth,
            ring_teeth: g.ring_teeth,
            source: GeometrySource::Bag,
        })
    }

    /// The embedded default configuration (the paper example).
    pub fn default_config() -> Self {
        Self::from_params(&GearboxParams::paper_example(), GeometrySource::Default)
    }

    /// From the model parameters of a running configuration.
    pub fn from_params(p: &GearboxParams, source: GeometrySource) -> Self {
        let g = &p.geometry;
        Geometry {
            planet_angles_rad: p.planet_angles_rad.clone(),
            centre_distance_m: g.centre_distance_m,
            sun_pitch_radius_m: g.sun_pitch_diameter_m / 2.0,
            planet_pitch_radius_m: g.planet_pitch_diameter_m / 2.0,
            ring_pitch_radius_m: g.ring_pitch_diameter_m / 2.0,
            sun_pressure_angle_rad: p.sun_mesh.pressure_angle_rad,
            ring_pressure_angle_rad: p.ring_mesh.pressure_angle_rad,
            carrier_speed_rad_per_s: p.carrier_speed_rad_per_s(),
            initial_carrier_angle_rad: p.initial_carrier_angle_rad,
            nominal_mesh_load_n: p.nominal_mesh_load_n().abs(),
            mesh_frequency_hz: p.mesh_frequency_hz,
            sun_teeth: g.sun_teeth,
            planet_teeth: g.planet_teeth,
            ring_teeth: g.ring_teeth,
            source,
        }
    }

    /// Adapts to `planets` planets seen in the messages when the
    /// configuration disagrees (a bag from another setup): equally spaced.
    pub fn with_planets(mut self, planets: usize) -> Self {
        if planets != self.planet_angles_rad.len() && planets > 0 {
            self.planet_angles_rad = crate::model::params::equally_spaced(planets);
        }
        self
    }

    pub fn planets(&self) -> usize {
        self.planet_angles_rad.len()
    }

    /// Force arrow scale: 0.1 m of arrow at the nominal mesh load.
    pub fn metres_per_newton(&self) -> f64 {
        0.1 / self.nominal_mesh_load_n.max(1.0)
    }

    /// Carrier revolutions since t = 0.
    pub fn revolutions(&self, t_secs: f64) -> f64 {
        self.carrier_speed_rad_per_s * t_secs / TAU
    }
}
