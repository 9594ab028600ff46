//! What each parameter means: description, unit, the bound that
//! [`super::validate`] checks, and whether it may change while running.
//! The one table behind the validation and the node's `describe_parameters`.

use std::sync::OnceLock;

/// The simple bound a value must meet (checks between parameters, such as
/// `teeth.ring = teeth.sun + 2 teeth.planet`, stay in `validate`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// A finite number.
    Finite,
    Positive,
    NonNegative,
    /// Inclusive.
    Range(f64, f64),
    /// `>= n` (an integer count, or a ratio).
    AtLeast(f64),
    /// One of these words.
    OneOf(&'static [&'static str]),
    /// A boolean, or a list whose entries `validate` checks.
    Any,
}

/// A per-body or per-mesh entry: key suffix, unit, bound, description with `{}` for the body.
type Template = (&'static str, &'static str, Bound, &'static str);
/// Templates and the `(key prefix, name)` of each body or mesh they apply to.
type Group = (&'static [Template], &'static [(&'static str, &'static str)]);

/// One parameter (dotted ROS 2 name).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: String,
    /// What it is, one sentence.
    pub description: String,
    /// SI or as written (`mm`, `deg`), empty if dimensionless.
    pub unit: &'static str,
    pub bound: Bound,
    /// Settable while running; all others are structural (read-only).
    pub runtime: bool,
}

impl Bound {
    /// Whether finite `v` meets the bound (words and `Any` are checked elsewhere).
    pub fn admits(&self, v: f64) -> bool {
        match *self {
            Bound::Finite | Bound::Any | Bound::OneOf(_) => true,
            Bound::Positive => v > 0.0,
            Bound::NonNegative => v >= 0.0,
            Bound::Range(lo, hi) => (lo..=hi).contains(&v),
            Bound::AtLeast(n) => v >= n,
        }
    }
}

impl ParamSpec {
    /// The description with its unit, as `describe_parameters` gives it.
    pub fn description_with_unit(&self) -> String {
        if self.unit.is_empty() {
            self.description.clone()
        } else {
            format!("{} Unit: {}.", self.description, self.unit)
        }
    }

    /// The bound in words (`""` for [`Bound::Any`]).
    pub fn constraint(&self) -> String {
        match self.bound {
            Bound::Finite => "must be a finite number".into(),
            Bound::Positive => "must be > 0".into(),
            Bound::NonNegative => "must be >= 0".into(),
            Bound::Range(lo, hi) => format!("must be in [{lo}, {hi}]"),
            Bound::AtLeast(n) => format!("must be >= {n}"),
            Bound::OneOf(words) => {
                let quoted: Vec<String> = words.iter().map(|w| format!("`{w}`")).collect();
                match quoted.split_last() {
                    Some((last, rest)) if !rest.is_empty() => format!("must be {} or {last}", rest.join(", ")),
                    _ => format!("must be {}", quoted.join("")),
                }
            }
            Bound::Any => String::new(),
        }
    }
}

const fn s(
    name: &'static str,
    unit: &'static str,
    bound: Bound,
    description: &'static str,
) -> (&'static str, &'static str, Bound, &'static str) {
    (name, unit, bound, description)
}

/// Fields of each central member (`carrier`, `ring`, `sun`).
const CENTRAL: [Template; 4] = [
    s("mass_kg", "kg", Bound::Positive, "Mass of the {}."),
    s(
        "equivalent_mass_kg",
        "kg",
        Bound::Positive,
        "Rotational inertia of the {} as I / r^2 (r: base radius; carrier: planet-centre radius).",
    ),
    s(
        "support_stiffness_n_per_m",
        "N/m",
        Bound::NonNegative,
        "Translational support (bearing) stiffness of the {}; 0 = floating.",
    ),
    s(
        "torsional_stiffness_n_per_m",
        "N/m",
        Bound::NonNegative,
        "Torsional stiffness of the {} as a stiffness on u = r * theta.",
    ),
];

const MESH: [Template; 6] = [
    s(
        "pressure_angle_deg",
        "deg",
        Bound::Range(5.0, 45.0),
        "Operating pressure angle of the {} mesh.",
    ),
    s(
        "mean_stiffness_n_per_m",
        "N/m",
        Bound::Positive,
        "Mean tooth-pair stiffness of the {} mesh.",
    ),
    s(
        "contact_ratio",
        "",
        Bound::Range(1.0, 2.0),
        "Contact ratio of the {} mesh.",
    ),
    s(
        "two_pair_stiffness_ratio",
        "",
        Bound::AtLeast(1.0),
        "Stiffness with two tooth pairs in contact over the mean, {} mesh (two pairs are stiffer than one).",
    ),
    s("backlash_mm", "mm", Bound::NonNegative, "Backlash of the {} mesh."),
    s(
        "radial_gap_mm",
        "mm",
        Bound::NonNegative,
        "Tooth radial gap of the {} mesh; wedging starts when the radial approach exceeds it.",
    ),
];

const BEARING: [(&str, &str, Bound, &str); 2] = [
    s(
        "stiffness_n_per_m",
        "N/m",
        Bound::NonNegative,
        "Stiffness of the {} bearing; 0 = none.",
    ),
    s(
        "clearance_mm",
        "mm",
        Bound::NonNegative,
        "Radial clearance of the {} bearing.",
    ),
];

/// Parameters that occur once: `(name, unit, bound, description, runtime)`.
const SINGLE: &[(&str, &str, Bound, &str, bool)] = &[
    ("planets.count", "", Bound::Range(2.0, 32.0), "Number of planets.", false),
    (
        "planets.angles_deg",
        "deg",
        Bound::Any,
        "Planet angles in the carrier frame, one per planet; omitted = equally spaced.",
        false,
    ),
    ("teeth.sun", "", Bound::AtLeast(3.0), "Sun tooth count.", false),
    ("teeth.planet", "", Bound::AtLeast(3.0), "Planet tooth count.", false),
    (
        "teeth.ring",
        "",
        Bound::AtLeast(3.0),
        "Ring tooth count; must equal teeth.sun + 2 teeth.planet.",
        false,
    ),
    ("geometry.module_mm", "mm", Bound::Positive, "Gear module.", false),
    ("geometry.face_width_mm", "mm", Bound::Positive, "Face width.", false),
    (
        "geometry.centre_distance_mm",
        "mm",
        Bound::Positive,
        "Sun-planet centre distance; within one module of the mean pitch diameter.",
        false,
    ),
    (
        "geometry.sun_pitch_diameter_mm",
        "mm",
        Bound::Positive,
        "Sun pitch diameter.",
        false,
    ),
    (
        "geometry.planet_pitch_diameter_mm",
        "mm",
        Bound::Positive,
        "Planet pitch diameter.",
        false,
    ),
    (
        "geometry.ring_pitch_diameter_mm",
        "mm",
        Bound::Positive,
        "Ring pitch diameter.",
        false,
    ),
    ("planet.mass_kg", "kg", Bound::Positive, "Mass of each planet.", false),
    (
        "planet.equivalent_mass_kg",
        "kg",
        Bound::Positive,
        "Rotational inertia of each planet as I / r^2 (r: base radius).",
        false,
    ),
    (
        "mesh_stiffness.variation",
        "",
        Bound::OneOf(&["rectangular", "constant"]),
        "Mesh stiffness over a mesh cycle: rectangular (one/two tooth pairs) or constant.",
        false,
    ),
    (
        "mesh_stiffness.ring_sun_phase_offset_cycles",
        "cycles",
        Bound::Finite,
        "Phase of the ring-mesh stiffness against the sun mesh, in mesh cycles.",
        false,
    ),
    (
        "contact.law",
        "",
        Bound::OneOf(&["exact", "smoothed"]),
        "Contact law: exact (max) or smoothed (tanh).",
        false,
    ),
    (
        "contact.smoothing_sigma",
        "",
        Bound::Positive,
        "Sharpness of the smoothed contact law (checked for `smoothed`).",
        false,
    ),
    (
        "contact.characteristic_length_m",
        "m",
        Bound::Positive,
        "Length scale of the smoothed contact law (checked for `smoothed`).",
        false,
    ),
    (
        "operating.mesh_frequency_hz",
        "Hz",
        Bound::Positive,
        "Mesh frequency at the operating speed.",
        false,
    ),
    (
        "operating.carrier_torque_n_m",
        "N m",
        Bound::Finite,
        "Initial carrier (input) torque; the carrier_torque topic changes it.",
        false,
    ),
    (
        "operating.initial_carrier_angle_deg",
        "deg",
        Bound::Finite,
        "Carrier angle at t = 0.",
        false,
    ),
    ("gravity_enabled", "", Bound::Any, "Gravity on the gear bodies.", true),
    (
        "gravity_m_per_s2",
        "m/s^2",
        Bound::NonNegative,
        "Gravitational acceleration.",
        false,
    ),
    (
        "aero.enabled",
        "",
        Bound::Any,
        "Aerodynamic rotor loads c + d sin(3 W_c t) on the carrier.",
        true,
    ),
    (
        "aero.mean_force_x_n",
        "N",
        Bound::Finite,
        "Mean aerodynamic force, carrier x.",
        false,
    ),
    (
        "aero.mean_force_y_n",
        "N",
        Bound::Finite,
        "Mean aerodynamic force, carrier y.",
        false,
    ),
    (
        "aero.mean_torque_n_m",
        "N m",
        Bound::Finite,
        "Mean aerodynamic torque.",
        false,
    ),
    (
        "aero.amplitude_force_x_n",
        "N",
        Bound::Range(-1e7, 1e7),
        "Amplitude of the aerodynamic force, carrier x.",
        true,
    ),
    (
        "aero.amplitude_force_y_n",
        "N",
        Bound::Range(-1e7, 1e7),
        "Amplitude of the aerodynamic force, carrier y.",
        true,
    ),
    (
        "aero.amplitude_torque_n_m",
        "N m",
        Bound::Range(-1e7, 1e7),
        "Amplitude of the aerodynamic torque.",
        true,
    ),
    (
        "damping.modal_damping_ratio",
        "",
        Bound::Range(0.0, 1.0),
        "Modal damping ratio of every mode.",
        false,
    ),
    (
        "integrator.method",
        "",
        Bound::OneOf(&["exact", "dopri5", "rk4"]),
        "Integrator: exact (piecewise-linear, exact between contact events), dopri5 (adaptive) or rk4 (fixed step).",
        false,
    ),
    (
        "integrator.exact_substep_s",
        "s",
        Bound::Range(1e-6, 1e-3),
        "exact: longest step; contact events are looked for at the end of each (checked for `exact`).",
        false,
    ),
    (
        "integrator.rk4_step_s",
        "s",
        Bound::Positive,
        "rk4: fixed step (checked for `rk4`).",
        false,
    ),
    (
        "integrator.rel_tol",
        "",
        Bound::Range(1e-14, 0.1),
        "dopri5 (and exact where it falls back to it): relative tolerance.",
        false,
    ),
    (
        "integrator.abs_tol_m",
        "m",
        Bound::Positive,
        "dopri5 (and exact's fallback): absolute tolerance.",
        false,
    ),
    (
        "integrator.max_step_s",
        "s",
        Bound::Positive,
        "dopri5 (and exact's fallback): longest step.",
        false,
    ),
    (
        "simulation.tick_rate_hz",
        "Hz",
        Bound::Range(1.0, 100_000.0),
        "Physics ticks per simulated second.",
        false,
    ),
    (
        "simulation.real_time_factor",
        "",
        Bound::Range(0.0, 1000.0),
        "Simulated over wall-clock time: 1 = real time, 0 = as fast as possible.",
        true,
    ),
    (
        "simulation.publish_rate_hz",
        "Hz",
        Bound::Positive,
        "Telemetry publish rate; must divide simulation.tick_rate_hz.",
        true,
    ),
    (
        "simulation.vibration_sample_rate_hz",
        "Hz",
        Bound::Range(1.0, 1e6),
        "Sample rate of the ring accelerometer (vibration topic) and of every sensors.accelerometers channel (published in batches); sensors.sample_rate_hz, if given, must equal it.",
        false,
    ),
    (
        "markers.enabled",
        "",
        Bound::Any,
        "Publish the gear-set visualization_msgs/MarkerArray (RViz, Foxglove).",
        true,
    ),
    (
        "markers.rate_hz",
        "Hz",
        Bound::Range(0.01, 1000.0),
        "Rate of the markers and of /tf, in simulation time.",
        true,
    ),
];

/// The optional `sensors:` section (docs/MODEL.md, Sensors). `*` stands
/// for an accelerometer's name: the entries are named, as ROS 2 parameter
/// files hold maps, not lists of maps.
const SENSORS: &[(&str, &str, Bound, &str, bool)] = &[
    (
        "sensors.sample_rate_hz",
        "Hz",
        Bound::Range(1.0, 1e6),
        "Sample rate of every accelerometer channel and of the vibration topic; omitted = simulation.vibration_sample_rate_hz.",
        false,
    ),
    (
        "sensors.anti_alias_oversampling",
        "",
        Bound::Range(1.0, 16.0),
        "Anti-alias filter of every accelerometer channel and the vibration topic: sample at this multiple of the rate, low-pass (flat to 0.4 x rate, -80 dB from 0.5 x rate, zero phase) and decimate; output latency 27 samples. Omitted = 1: point samples of the exact solution, no filter (docs/MODEL.md, Sensors).",
        false,
    ),
    (
        "sensors.noise_seed",
        "",
        Bound::Range(0.0, 9.007_199_254_740_992e15),
        "Seed of the sensor noise (one stream per channel); omitted = 0.",
        false,
    ),
    (
        "sensors.accelerometers.*.angle_deg",
        "deg",
        Bound::Finite,
        "Mount angle on the housing, fixed frame, from +x counter-clockwise (+y up).",
        false,
    ),
    (
        "sensors.accelerometers.*.direction",
        "",
        Bound::OneOf(&["radial", "tangential"]),
        "Sensor axis; omitted = radial.",
        false,
    ),
    (
        "sensors.accelerometers.*.window",
        "",
        Bound::OneOf(&["hann", "gaussian"]),
        "Shape of the transmission-path weight as a planet passes; omitted = hann.",
        false,
    ),
    (
        "sensors.accelerometers.*.window_width_deg",
        "deg",
        Bound::Range(1.0, 360.0),
        "Full width of the window (hann: at zero, gaussian: at half maximum); omitted = 360 / planets.count.",
        false,
    ),
    (
        "sensors.accelerometers.*.rigid_body_gain",
        "",
        Bound::Finite,
        "Weight of the ring's rigid-body acceleration; omitted = 1, 0 = transmission paths only.",
        false,
    ),
    (
        "sensors.accelerometers.*.ring_path_gain_m_per_s2_per_n",
        "(m/s^2)/N",
        Bound::NonNegative,
        "Ring-planet mesh force fluctuation to acceleration with the planet under the sensor; omitted = 1 / ring.mass_kg.",
        false,
    ),
    (
        "sensors.accelerometers.*.sun_path_gain_m_per_s2_per_n",
        "(m/s^2)/N",
        Bound::NonNegative,
        "Sun-planet mesh force fluctuation to acceleration (via planet and ring); omitted = 0.25 x the ring path gain.",
        false,
    ),
    (
        "sensors.accelerometers.*.noise_rms_m_per_s2",
        "m/s^2",
        Bound::NonNegative,
        "Input-referred white noise, standard deviation; omitted = 0.",
        false,
    ),
    (
        "sensors.accelerometers.*.range_m_per_s2",
        "m/s^2",
        Bound::Positive,
        "The sensor saturates at plus or minus this acceleration; omitted = never.",
        false,
    ),
    (
        "sensors.accelerometers.*.sensitivity_v_per_m_per_s2",
        "V/(m/s^2)",
        Bound::Positive,
        "Output volts per m/s^2 (the channel is then in V); omitted = output in m/s^2.",
        false,
    ),
    (
        "sensors.accelerometers.*.adc_bits",
        "",
        Bound::Range(2.0, 32.0),
        "ADC resolution; omitted = no quantisation (needs adc_full_scale).",
        false,
    ),
    (
        "sensors.accelerometers.*.adc_full_scale",
        "",
        Bound::Positive,
        "ADC input range, plus or minus, in the channel's unit (m/s^2, or V with a sensitivity).",
        false,
    ),
    (
        "sensors.tacho.enabled",
        "",
        Bound::Any,
        "Publish the tacho (pulse times and carrier angle); omitted = true when sensors.tacho is given.",
        false,
    ),
    (
        "sensors.tacho.carrier_mark_deg",
        "deg",
        Bound::Finite,
        "Carrier angle at which the once-per-revolution pulse fires; omitted = 0.",
        false,
    ),
    (
        "sensors.tacho.sun_pulses",
        "",
        Bound::Any,
        "Also a pulse once per sun revolution (nominal kinematics, fixed ring); omitted = false.",
        false,
    ),
];

/// Every parameter of the configuration, in file order of the groups.
pub fn parameters() -> &'static [ParamSpec] {
    static ALL: OnceLock<Vec<ParamSpec>> = OnceLock::new();
    ALL.get_or_init(|| {
        let mut all: Vec<ParamSpec> = SINGLE
            .iter()
            .chain(SENSORS)
            .map(|&(name, unit, bound, description, runtime)| ParamSpec {
                name: name.into(),
                description: description.into(),
                unit,
                bound,
                runtime,
            })
            .collect();
        let groups: [Group; 3] = [
            (&CENTRAL, &[("carrier", "carrier"), ("ring", "ring"), ("sun", "sun")]),
            (&MESH, &[("sun_mesh", "sun-planet"), ("ring_mesh", "ring-planet")]),
            (
                &BEARING,
                &[
                    ("planet_bearing", "planet"),
                    ("carrier_ring_bearing", "carrier-ring"),
                    ("sun_ring_bearing", "sun-ring"),
                ],
            ),
        ];
        for (fields, members) in groups {
            for (group, what) in members {
                for &(field, unit, bound, description) in fields {
                    all.push(ParamSpec {
                        name: format!("{group}.{field}"),
                        description: description.replace("{}", what),
                        unit,
                        bound,
                        runtime: false,
                    });
                }
            }
        }
        all
    })
}

/// Fields of a `faults.<name>` entry (which apply depends on `kind`).
const FAULT: &[(&str, &str, Bound, &str)] = &[
    s(
        "kind",
        "",
        Bound::OneOf(&crate::model::FaultKind::NAMES),
        "Fault kind.",
    ),
    s(
        "severity",
        "",
        Bound::Range(0.0, 1.0),
        "Tooth faults: fractional stiffness loss of the tooth's pairs, in [0, 1); others: the label a detector is scored against.",
    ),
    s("onset_s", "s", Bound::NonNegative, "Simulation time the fault begins; absent = 0."),
    s("gear", "", Bound::OneOf(&["sun", "planet", "ring"]), "Crack/spall: the gear of the faulted tooth."),
    s("planet", "", Bound::NonNegative, "The planet (0-based) of a planet tooth, bearing, pin or mesh."),
    s("tooth", "", Bound::NonNegative, "Crack/spall: tooth index, 0-based (docs/MODEL.md, Faults)."),
    s("depth_mm", "mm", Bound::NonNegative, "Spall: profile loss (a deflection offset)."),
    s(
        "length_fraction",
        "",
        Bound::Range(0.0, 1.0),
        "Spall: the middle fraction of the tooth's contact interval the spall spans.",
    ),
    s(
        "clearance_mm",
        "mm",
        Bound::NonNegative,
        "Planet-bearing wear / carrier-ring clearance: the radial clearance from onset on.",
    ),
    s("tangential_mm", "mm", Bound::Finite, "Pin error: offset of the pin along the carrier rotation."),
    s("radial_mm", "mm", Bound::Finite, "Pin error: offset of the pin outwards."),
    s("mesh", "", Bound::OneOf(&["sun", "ring"]), "Radial gap: the sun or ring mesh of `planet`."),
    s("gap_mm", "mm", Bound::NonNegative, "Radial gap: the tooth radial gap from onset on."),
];

/// The fields of fault entries, as `faults.<name>.<field>` specs.
pub fn fault_parameters() -> &'static [ParamSpec] {
    static ALL: OnceLock<Vec<ParamSpec>> = OnceLock::new();
    ALL.get_or_init(|| {
        FAULT
            .iter()
            .map(|&(field, unit, bound, description)| ParamSpec {
                name: format!("faults.<name>.{field}"),
                description: description.into(),
                unit,
                bound,
                runtime: false,
            })
            .collect()
    })
}

/// The spec of dotted parameter `name`: `faults.<any name>.<field>` for
/// fault entries; a `*` segment of a table entry matches any one segment
/// (a named entry).
pub fn spec(name: &str) -> Option<&'static ParamSpec> {
    if let Some(rest) = name.strip_prefix("faults.") {
        let (entry, field) = rest.rsplit_once('.')?;
        if entry.is_empty() || entry.contains('.') {
            return None;
        }
        return fault_parameters()
            .iter()
            .find(|p| p.name.rsplit('.').next() == Some(field));
    }
    let all = parameters();
    all.iter().find(|p| p.name == name).or_else(|| {
        all.iter().find(|p| {
            p.name.contains('*')
                && p.name.split('.').count() == name.split('.').count()
                && p.name.split('.').zip(name.split('.')).all(|(a, b)| a == "*" || a == b)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table covers exactly the parameters of a configuration (the paper
    /// example has every key but the optional `planets.angles_deg`).
    #[test]
    fn table_matches_the_configuration() {
        let params = super::super::params_of(super::super::PAPER_EXAMPLE_YAML, "paper_example").unwrap();
        let mut flat = Vec::new();
        super::super::flatten("", &params, &mut flat);
        let mut from_file: Vec<&str> = flat.iter().map(|(n, _)| n.as_str()).collect();
        from_file.push("planets.angles_deg");
        // The optional sensors section, every key of it in the sensors example.
        let sensors = super::super::params_of(super::super::SENSORS_EXAMPLE_YAML, "sensors_example").unwrap();
        let mut sensor_flat = Vec::new();
        super::super::flatten("", &sensors, &mut sensor_flat);
        let mut sensor_keys: Vec<String> = sensor_flat
            .iter()
            .filter(|(n, _)| n.starts_with("sensors."))
            .map(|(n, _)| match n.strip_prefix("sensors.accelerometers.") {
                Some(rest) => format!("sensors.accelerometers.*.{}", rest.split_once('.').unwrap().1),
                None => n.clone(),
            })
            .collect();
        sensor_keys.sort();
        sensor_keys.dedup();
        from_file.retain(|n| !n.starts_with("sensors."));
        from_file.extend(sensor_keys.iter().map(String::as_str));
        from_file.sort();
        let mut table: Vec<&str> = parameters().iter().map(|p| p.name.as_str()).collect();
        table.sort();
        assert_eq!(table, from_file);
        for p in parameters() {
            assert!(
                p.description.ends_with('.') && !p.description.contains("{}"),
                "{}",
                p.name
            );
        }
    }

    #[test]
    fn constraints_read_as_before() {
        assert_eq!(
            spec("integrator.method").unwrap().constraint(),
            "must be `exact`, `dopri5` or `rk4`"
        );
        assert_eq!(
            spec("contact.law").unwrap().constraint(),
            "must be `exact` or `smoothed`"
        );
        assert_eq!(
            spec("sun_mesh.contact_ratio").unwrap().constraint(),
            "must be in [1, 2]"
        );
        assert_eq!(
            spec("ring.mass_kg").unwrap().description_with_unit(),
            "Mass of the ring. Unit: kg."
        );
    }
}
