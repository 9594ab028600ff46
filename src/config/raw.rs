//! Stage one: the user's input as written (units in the names, mm and
//! degrees where a person would use them). Every field is required and
//! unknown keys are errors, so a typo never silently falls back to a default.

use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    pub planets: RawPlanets,
    pub teeth: RawTeeth,
    pub geometry: RawGeometry,
    pub carrier: RawCentral,
    pub ring: RawCentral,
    pub sun: RawCentral,
    pub planet: RawPlanet,
    pub sun_mesh: RawMesh,
    pub ring_mesh: RawMesh,
    pub mesh_stiffness: RawMeshStiffness,
    pub planet_bearing: RawBearing,
    pub carrier_ring_bearing: RawBearing,
    pub sun_ring_bearing: RawBearing,
    pub contact: RawContact,
    pub operating: RawOperating,
    pub gravity_enabled: bool,
    pub gravity_m_per_s2: f64,
    pub aero: RawAero,
    pub damping: RawDamping,
    pub integrator: RawIntegrator,
    pub simulation: RawSimulation,
    pub markers: RawMarkers,
    /// Optional: absent = the ring accelerometer on `vibration` only.
    #[serde(default)]
    pub sensors: Option<RawSensors>,
    /// Named fault entries (ROS 2 params files hold no list of maps);
    /// absent = no faults.
    #[serde(default)]
    pub faults: BTreeMap<String, RawFault>,
}

/// One fault entry. Which fields apply depends on `kind`; `validate`
/// refuses a missing one and one that does not apply.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFault {
    /// `crack`, `spall`, `planet_bearing_wear`, `carrier_ring_clearance`,
    /// `pin_error` or `radial_gap`.
    pub kind: String,
    pub severity: f64,
    #[serde(default)]
    pub onset_s: Option<f64>,
    /// `sun`, `planet` or `ring` (tooth faults).
    #[serde(default)]
    pub gear: Option<String>,
    #[serde(default)]
    pub planet: Option<i64>,
    #[serde(default)]
    pub tooth: Option<i64>,
    #[serde(default)]
    pub depth_mm: Option<f64>,
    #[serde(default)]
    pub length_fraction: Option<f64>,
    #[serde(default)]
    pub clearance_mm: Option<f64>,
    #[serde(default)]
    pub tangential_mm: Option<f64>,
    #[serde(default)]
    pub radial_mm: Option<f64>,
    /// `sun` or `ring` (radial gap: which mesh of `planet`).
    #[serde(default)]
    pub mesh: Option<String>,
    #[serde(default)]
    pub gap_mm: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlanets {
    pub count: i64,
    /// Planet angles in the carrier frame; omitted = equally spaced.
    #[serde(default)]
    pub angles_deg: Option<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTeeth {
    pub sun: i64,
    pub planet: i64,
    pub ring: i64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGeometry {
    pub module_mm: f64,
    pub face_width_mm: f64,
    pub centre_distance_mm: f64,
    pub sun_pitch_diameter_mm: f64,
    pub planet_pitch_diameter_mm: f64,
    pub ring_pitch_diameter_mm: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCentral {
    pub mass_kg: f64,
    pub equivalent_mass_kg: f64,
    pub support_stiffness_n_per_m: f64,
    pub torsional_stiffness_n_per_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlanet {
    pub mass_kg: f64,
    pub equivalent_mass_kg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMesh {
    pub pressure_angle_deg: f64,
    pub mean_stiffness_n_per_m: f64,
    pub contact_ratio: f64,
    pub two_pair_stiffness_ratio: f64,
    pub backlash_mm: f64,
    pub radial_gap_mm: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMeshStiffness {
    /// `rectangular` or `constant`.
    pub variation: String,
    pub ring_sun_phase_offset_cycles: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBearing {
    pub stiffness_n_per_m: f64,
    pub clearance_mm: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawContact {
    /// `exact` or `smoothed`.
    pub law: String,
    pub smoothing_sigma: f64,
    pub characteristic_length_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOperating {
    pub mesh_frequency_hz: f64,
    pub carrier_torque_n_m: f64,
    pub initial_carrier_angle_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAero {
    pub enabled: bool,
    pub mean_force_x_n: f64,
    pub mean_force_y_n: f64,
    pub mean_torque_n_m: f64,
    pub amplitude_force_x_n: f64,
    pub amplitude_force_y_n: f64,
    pub amplitude_torque_n_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDamping {
    pub modal_damping_ratio: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawIntegrator {
    /// `exact`, `dopri5` or `rk4`.
    pub method: String,
    /// Longest step of the exact piecewise-linear stepper (regime changes
    /// are looked for at the end of each).
    pub exact_substep_s: f64,
    pub rk4_step_s: f64,
    pub rel_tol: f64,
    pub abs_tol_m: f64,
    pub max_step_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimulation {
    pub tick_rate_hz: f64,
    /// `run`: 1 = real time, 0 = as fast as possible.
    pub real_time_factor: f64,
    /// `run`: telemetry publish rate (a divisor of the tick rate).
    pub publish_rate_hz: f64,
    /// Housing accelerometer sample rate.
    pub vibration_sample_rate_hz: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMarkers {
    /// `run`: publish the gear-set markers.
    pub enabled: bool,
    /// `run`: markers and `/tf` per second of simulation time.
    pub rate_hz: f64,
}

/// `sensors:`. Unlike the rest, its keys may be left out (they have
/// documented defaults, src/config/spec.rs); unknown keys are still errors,
/// so a typo is never taken for a default.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSensors {
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    #[serde(default)]
    pub noise_seed: Option<i64>,
    /// Named entries (a ROS 2 parameters file holds no list of maps).
    #[serde(default)]
    pub accelerometers: BTreeMap<String, RawAccelerometer>,
    #[serde(default)]
    pub tacho: Option<RawTacho>,
    #[serde(default)]
    pub anti_alias_oversampling: Option<i64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAccelerometer {
    pub angle_deg: f64,
    #[serde(default)]
    pub direction: Option<String>,
    #[serde(default)]
    pub window: Option<String>,
    #[serde(default)]
    pub window_width_deg: Option<f64>,
    #[serde(default)]
    pub rigid_body_gain: Option<f64>,
    #[serde(default)]
    pub ring_path_gain_m_per_s2_per_n: Option<f64>,
    #[serde(default)]
    pub sun_path_gain_m_per_s2_per_n: Option<f64>,
    #[serde(default)]
    pub noise_rms_m_per_s2: Option<f64>,
    #[serde(default)]
    pub range_m_per_s2: Option<f64>,
    #[serde(default)]
    pub sensitivity_v_per_m_per_s2: Option<f64>,
    #[serde(default)]
    pub adc_bits: Option<i64>,
    #[serde(default)]
    pub adc_full_scale: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTacho {
    #[serde(default)]
    pub enabled: Option<bool>,
    #[serde(default)]
    pub carrier_mark_deg: Option<f64>,
    #[serde(default)]
    pub sun_pulses: Option<bool>,
}
