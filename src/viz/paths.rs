//! Entity paths and timelines of the Rerun recording; units are in the
//! leaf names (`_N`, `_N_m`, `_mm`, `_deg`, `_m_per_s2`).

/// Simulation time from the message stamps (duration timeline).
pub const SIM_TIME: &str = "sim_time";
/// Carrier revolutions since t = 0, in thousandths (Rerun timelines are
/// integers): 1000 = one revolution.
pub const CARRIER_MILLIREV: &str = "carrier_millirev";

pub const SCHEMATIC: &str = "schematic";
pub const RING: &str = "schematic/ring";
/// An invisible square around the ring: the view's default zoom fits the
/// scene's bounds, and force arrows alone would pull it off centre.
pub const FRAME: &str = "schematic/frame";
pub const SUN: &str = "schematic/sun";
pub const CARRIER: &str = "schematic/carrier";
pub const MESH_FORCES: &str = "schematic/mesh_forces_N";
pub const MESH_CONTACTS: &str = "schematic/mesh_contacts";
pub const GRAVITY: &str = "schematic/gravity";
pub const LEGEND: &str = "legend";
pub const EVENTS: &str = "events";
pub const CARRIER_RING_BEARING: &str = "bearing/carrier_ring/magnitude_N";
pub const SUN_RING_BEARING: &str = "bearing/sun_ring/magnitude_N";
pub const CARRIER_ANGLE: &str = "carrier/angle_deg";
pub const VIBRATION_X: &str = "vibration/accel_x_m_per_s2";
pub const VIBRATION_Y: &str = "vibration/accel_y_m_per_s2";
pub const CMD_TORQUE: &str = "commands/carrier_torque_N_m";
pub const CMD_AERO_FX: &str = "commands/aero_force_x_N";
pub const CMD_AERO_FY: &str = "commands/aero_force_y_N";
pub const CMD_AERO_TZ: &str = "commands/aero_torque_z_N_m";

/// Planet `j` (1-based) in the schematic: its pitch circle, translated.
pub fn planet(j: usize) -> String {
    format!("schematic/planet_{j}")
}
pub fn planet_bearing_outline(j: usize) -> String {
    format!("schematic/planet_{j}/bearing")
}
pub fn planet_bearing_load(j: usize) -> String {
    format!("schematic/planet_{j}/bearing_load_N")
}
/// `gear` is `sun` or `ring`, `flank` `drive` or `back`.
pub fn tooth_force(j: usize, gear: &str, flank: &str) -> String {
    format!("tooth_force/planet_{j}/{gear}/{flank}_N")
}
/// `component`: `radial`, `tangential` or `magnitude`.
pub fn planet_bearing(j: usize, component: &str) -> String {
    format!("bearing/planet_{j}/{component}_N")
}
/// Dimensionless: N times the planet's share of the sun-mesh force.
pub fn load_sharing(j: usize) -> String {
    format!("load_sharing/planet_{j}/factor")
}
pub fn radial_closure(j: usize, gear: &str) -> String {
    format!("radial_closure/planet_{j}/{gear}_mm")
}
pub fn contact_state(j: usize, gear: &str) -> String {
    format!("contact_state/planet_{j}/{gear}")
}

/// Accelerometer channel `channel` (its name carries the unit:
/// `<name>_m_per_s2`, or `<name>_v` after a sensitivity).
pub fn accelerometer(channel: &str) -> String {
    format!("{ACCELEROMETERS}/{channel}")
}
pub const ACCELEROMETERS: &str = "sensors/accelerometers";
pub const TACHO: &str = "sensors/tacho";
/// The tacho's true carrier angle, wrapped to [0, 360).
pub const TACHO_ANGLE: &str = "sensors/tacho/carrier_angle_deg";
/// One point per pulse, at its time; the value is the revolution number.
pub const TACHO_CARRIER_PULSE: &str = "sensors/tacho/carrier_pulse_n";
pub const TACHO_SUN_PULSE: &str = "sensors/tacho/sun_pulse_n";

/// The faults in force (markdown), from the faults topic.
pub const FAULTS_ACTIVE: &str = "faults/active";
/// Fault added, changed, cleared, onset.
pub const FAULTS_EVENTS: &str = "faults/events";
pub const FAULTS_SEVERITY: &str = "faults/severity";
pub fn fault_severity(name: &str) -> String {
    format!("{FAULTS_SEVERITY}/{name}")
}
/// Tooth-contact ground truth of planet `j`'s `gear` mesh: `leaf` is
/// `sun_tooth`/`ring_tooth`, `planet_tooth` (newest pair in contact) or
/// `faulted` (severity of a faulted tooth in contact, else 0).
pub fn tooth_contact(j: usize, gear: &str, leaf: &str) -> String {
    format!("tooth_contacts/planet_{j}/{gear}/{leaf}")
}
/// Tooth pairs in contact, labelled at each mesh of the schematic.
pub const TOOTH_LABELS: &str = "schematic/tooth_contacts";
/// The damaged teeth (crack, spall) on their pitch circles.
pub const FAULTED_TEETH: &str = "schematic/faulted_teeth";
