//! Typed, validated model parameters, SI units throughout.
//!
//! These structs are what the model is built from. They are produced by
//! [`crate::config`] from user input (which may use mm and degrees, with the
//! unit in the field name) and are plain data with `pub` fields, so library
//! users can also build them in code, starting from a preset such as
//! [`GearboxParams::paper_example`].

use serde::Serialize;
use std::f64::consts::PI;

/// A central member (sun, ring or carrier): rigid body with two
/// translations and one rotation, supported by linear springs to ground.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CentralMember {
    /// Mass for the translations.
    pub mass_kg: f64,
    /// Equivalent mass of the rotation, `I / r^2` (kg), with `r` the base
    /// radius (for the carrier: the radius of the planet centres).
    pub equivalent_mass_kg: f64,
    /// Translational support stiffness on x and y (N/m).
    pub support_stiffness_n_per_m: f64,
    /// Torsional support stiffness on `u = r theta`, as a force per length (N/m).
    pub torsional_stiffness_n_per_m: f64,
}

/// The planets (all identical).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanetBody {
    pub mass_kg: f64,
    /// `I / r^2` of one planet (kg).
    pub equivalent_mass_kg: f64,
}

/// How the drive-side mesh stiffness varies in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StiffnessVariation {
    /// Constant, at the mean value (the paper's "without mesh stiffness variation").
    Constant,
    /// Rectangular wave: two tooth pairs for `contact_ratio - 1` of each mesh
    /// cycle, one pair for the rest.
    Rectangular,
}

/// One kind of mesh (all sun-planet meshes share one, all ring-planet another).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshParams {
    /// Operating pressure angle (rad).
    pub pressure_angle_rad: f64,
    /// Mean drive-side mesh stiffness over a mesh cycle (N/m); also the
    /// back-side stiffness.
    pub mean_stiffness_n_per_m: f64,
    /// Contact ratio, in [1, 2].
    pub contact_ratio: f64,
    /// Ratio of the two-pair stiffness to the one-pair stiffness (>= 1).
    pub two_pair_stiffness_ratio: f64,
    /// Backlash along the line of action (m).
    pub backlash_m: f64,
    /// Tooth radial gap: radial approach at which the teeth wedge (m).
    pub radial_gap_m: f64,
}

/// A bearing with radial clearance (zero clearance: a linear spring).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BearingParams {
    /// Radial stiffness once the clearance is closed (N/m); 0 = no bearing.
    pub stiffness_n_per_m: f64,
    /// Radial clearance (m).
    pub clearance_m: f64,
}

/// Unilateral contact law `<z>`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ContactLaw {
    /// `<z> = max(z, 0)`.
    Exact,
    /// `<z> = z (1 + tanh(sigma z / L)) / 2`, `L` the characteristic length.
    Smoothed { sigma: f64, characteristic_length_m: f64 },
}

/// Aerodynamic loads on the carrier: `c + d sin(3 W_c t)` (three blades),
/// in the carrier frame.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct AeroLoads {
    pub enabled: bool,
    pub mean_force_x_n: f64,
    pub mean_force_y_n: f64,
    /// Mean aerodynamic torque (N m); positive drives like the input torque.
    pub mean_torque_n_m: f64,
    pub amplitude_force_x_n: f64,
    pub amplitude_force_y_n: f64,
    pub amplitude_torque_n_m: f64,
}

/// Gear geometry that the dynamics need, plus what displays need.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Geometry {
    pub sun_teeth: u32,
    pub planet_teeth: u32,
    pub ring_teeth: u32,
    pub module_m: f64,
    pub face_width_m: f64,
    /// Sun-planet centre distance = radius of the planet centres (m).
    pub centre_distance_m: f64,
    pub sun_pitch_diameter_m: f64,
    pub planet_pitch_diameter_m: f64,
    pub ring_pitch_diameter_m: f64,
}

/// Everything that defines the gearbox model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GearboxParams {
    /// Planet angles `psi_j` in the carrier frame (rad), N >= 2.
    pub planet_angles_rad: Vec<f64>,
    pub geometry: Geometry,
    pub carrier: CentralMember,
    pub ring: CentralMember,
    pub sun: CentralMember,
    pub planet: PlanetBody,
    pub sun_mesh: MeshParams,
    pub ring_mesh: MeshParams,
    pub stiffness_variation: StiffnessVariation,
    /// Extra lag of every ring-planet mesh behind the sun-planet phasing,
    /// in mesh cycles (`gamma_rs`).
    pub ring_sun_phase_offset_cycles: f64,
    /// Carrier to planet, one per planet.
    pub planet_bearing: BearingParams,
    pub carrier_ring_bearing: BearingParams,
    pub sun_ring_bearing: BearingParams,
    pub contact: ContactLaw,
    /// Mesh frequency `w_m = Z_r W_c` for a fixed ring (Hz).
    pub mesh_frequency_hz: f64,
    /// Steady input torque on the carrier (N m); positive loads the drive flanks.
    pub carrier_torque_n_m: f64,
    pub gravity_enabled: bool,
    pub gravity_m_per_s2: f64,
    /// Initial carrier angle relative to gravity at t = 0 (rad).
    pub initial_carrier_angle_rad: f64,
    pub aero: AeroLoads,
    /// Modal damping ratio, applied to every mode.
    pub modal_damping_ratio: f64,
}

impl GearboxParams {
    /// The example of the paper (Tables 1-2 as decoded in MODEL.md): a
    /// 3-planet wind-turbine stage at 34 Hz mesh frequency and 180 kN m.
    pub fn paper_example() -> Self {
        let deg = PI / 180.0;
        // Same conversions as the config stage, so the preset equals the parsed YAML bit for bit.
        const MM: f64 = 1e-3;
        let n = 3;
        GearboxParams {
            planet_angles_rad: equally_spaced(n),
            geometry: Geometry {
                sun_teeth: 16,
                planet_teeth: 26,
                ring_teeth: 68,
                module_m: 14.0 * MM,
                face_width_m: 180.0 * MM,
                centre_distance_m: 294.0 * MM,
                sun_pitch_diameter_m: 224.0 * MM,
                planet_pitch_diameter_m: 364.0 * MM,
                ring_pitch_diameter_m: 952.0 * MM,
            },
            carrier: CentralMember {
                mass_kg: 1330.0,
                equivalent_mass_kg: 314.7,
                support_stiffness_n_per_m: 3.95e9,
                torsional_stiffness_n_per_m: 0.0,
            },
            ring: CentralMember {
                mass_kg: 28125.0,
                equivalent_mass_kg: 2484.0,
                support_stiffness_n_per_m: 1.26e8,
                torsional_stiffness_n_per_m: 5.21e8,
            },
            sun: CentralMember {
                mass_kg: 51.0,
                equivalent_mass_kg: 61.1,
                support_stiffness_n_per_m: 0.0,
                torsional_stiffness_n_per_m: 1.19e9,
            },
            planet: PlanetBody {
                mass_kg: 114.0,
                equivalent_mass_kg: 51.9,
            },
            sun_mesh: MeshParams {
                pressure_angle_rad: 28.0 * deg,
                mean_stiffness_n_per_m: 3.55e9,
                contact_ratio: 1.6,
                two_pair_stiffness_ratio: 1.3,
                backlash_m: 0.482 * MM,
                radial_gap_m: 0.562 * MM,
            },
            ring_mesh: MeshParams {
                pressure_angle_rad: 24.6 * deg,
                mean_stiffness_n_per_m: 4.56e9,
                contact_ratio: 1.6,
                two_pair_stiffness_ratio: 1.3,
                backlash_m: 0.482 * MM,
                radial_gap_m: 0.562 * MM,
            },
            stiffness_variation: StiffnessVariation::Rectangular,
            ring_sun_phase_offset_cycles: 0.0,
            planet_bearing: BearingParams {
                stiffness_n_per_m: 5.29e9,
                clearance_m: 0.0,
            },
            carrier_ring_bearing: BearingParams {
                stiffness_n_per_m: 3.59e9,
                clearance_m: 1.0 * MM,
            },
            sun_ring_bearing: BearingParams {
                stiffness_n_per_m: 0.0,
                clearance_m: 0.0,
            },
            contact: ContactLaw::Exact,
            mesh_frequency_hz: 34.0,
            carrier_torque_n_m: 180e3,
            gravity_enabled: true,
            gravity_m_per_s2: 9.81,
            initial_carrier_angle_rad: 0.0,
            aero: AeroLoads {
                enabled: false,
                mean_force_x_n: 23859.0,
                mean_force_y_n: 34000.0,
                mean_torque_n_m: 0.0,
                amplitude_force_x_n: 51244.0,
                amplitude_force_y_n: 25488.0,
                amplitude_torque_n_m: 23221.0,
            },
            modal_damping_ratio: 0.02,
        }
    }

    /// Number of planets.
    pub fn planet_count(&self) -> usize {
        self.planet_angles_rad.len()
    }

    /// Carrier speed `W_c = w_m / Z_r` (rad/s), fixed ring.
    pub fn carrier_speed_rad_per_s(&self) -> f64 {
        2.0 * PI * self.mesh_frequency_hz / self.geometry.ring_teeth as f64
    }

    /// Duration of one carrier revolution (s).
    pub fn carrier_period_secs(&self) -> f64 {
        self.geometry.ring_teeth as f64 / self.mesh_frequency_hz
    }

    /// The mesh load each mesh carries with equal load sharing and no
    /// gravity: `T / (N r_c (cos a_s + cos a_r))` (N).
    pub fn nominal_mesh_load_n(&self) -> f64 {
        self.carrier_torque_n_m
            / (self.planet_count() as f64
                * self.geometry.centre_distance_m
                * (self.sun_mesh.pressure_angle_rad.cos() + self.ring_mesh.pressure_angle_rad.cos()))
    }
}

impl Default for GearboxParams {
    fn default() -> Self {
        Self::paper_example()
    }
}

/// `n` planet angles equally spaced from 0.
pub fn equally_spaced(n: usize) -> Vec<f64> {
    (0..n).map(|j| 2.0 * PI * j as f64 / n as f64).collect()
}
