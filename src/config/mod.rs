//! Configuration in two stages: a ROS 2 parameter file (plus `-p name:=value`
//! overrides) is read into [`raw::RawConfig`] exactly as written, then
//! validated into typed parameters in SI ([`Config`]). Every error names the
//! parameter (dotted ROS 2 name) and the constraint it breaks.

pub mod raw;
mod sensors;
pub mod spec;

use crate::model::{
    AeroLoads, BearingParams, CentralMember, ContactLaw, Fault, FaultKind, GearRef, GearboxParams, Geometry,
    MeshParams, MeshRef, PlanetBody, StiffnessVariation,
};
use raw::*;
use serde::Serialize;
use serde_yaml_ng::{Mapping, Value};
use std::f64::consts::PI;
use std::fmt;
use std::path::Path;
use thiserror::Error;

/// The paper's example, shipped as `launch_configs/paper_example.yaml`
/// and embedded as the default configuration.
pub const PAPER_EXAMPLE_YAML: &str = include_str!("../../launch_configs/paper_example.yaml");

/// Every key of the `sensors:` section, as a file to layer on the paper
/// example (`--params-file launch_configs/sensors_example.yaml`).
pub const SENSORS_EXAMPLE_YAML: &str = include_str!("../../launch_configs/sensors_example.yaml");

/// The node name whose parameters are read from a params file.
pub const DEFAULT_NODE_NAME: &str = "gearbox_sim";

/// One violated constraint.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    /// Dotted ROS 2 parameter name, e.g. `sun_mesh.contact_ratio`.
    pub field: String,
    /// The offending value as written.
    pub value: String,
    pub constraint: String,
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.field, self.value, self.constraint)
    }
}

/// Errors of the configuration area.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}")]
    Read { path: String, source: std::io::Error },
    #[error("{origin}: not valid YAML: {message}")]
    Yaml { origin: String, message: String },
    #[error("{origin}: no `ros__parameters` for node `{node}` (top-level keys: {keys})")]
    NoParameters { origin: String, node: String, keys: String },
    #[error("{origin}: parameter `{field}`: {message}")]
    Field {
        origin: String,
        field: String,
        message: String,
    },
    #[error("bad override `{arg}`: {message}")]
    Override { arg: String, message: String },
    #[error("invalid configuration ({} problem{}):\n  {}", .0.len(), if .0.len() == 1 { "" } else { "s" }, .0.iter().map(|e| e.to_string()).collect::<Vec<_>>().join("\n  "))]
    Invalid(Vec<FieldError>),
}

/// Which integrator advances the model.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum IntegratorSettings {
    Rk4 {
        step_secs: f64,
    },
    Dopri5 {
        rel_tol: f64,
        abs_tol_m: f64,
        max_step_secs: f64,
    },
    /// Exact solution of the piecewise-linear system between events, with
    /// DOPRI5 (these tolerances) where the system is not piecewise linear.
    Exact {
        substep_secs: f64,
        rel_tol: f64,
        abs_tol_m: f64,
        max_step_secs: f64,
    },
}

/// Simulation settings outside the physics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationSettings {
    pub tick_rate_hz: f64,
    pub real_time_factor: f64,
    pub publish_rate_hz: f64,
    pub vibration_sample_rate_hz: f64,
}

/// `run`'s RViz/Foxglove output: the gear-set `MarkerArray` and `/tf`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerSettings {
    pub enabled: bool,
    /// Markers and `/tf` per second of simulation time (at most one per
    /// published tick).
    pub rate_hz: f64,
}

/// The validated configuration, SI throughout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    pub model: GearboxParams,
    pub integrator: IntegratorSettings,
    pub simulation: SimulationSettings,
    pub markers: MarkerSettings,
    /// Accelerometers and tacho (`sensors:`); its sample rate is also
    /// `simulation.vibration_sample_rate_hz`.
    pub sensors: crate::sensors::SensorSettings,
    /// Faults from the `faults:` section, in name order.
    pub faults: Vec<Fault>,
}

/// Where the configuration comes from and what overrides it.
#[derive(Debug, Clone, Default)]
pub struct ConfigSource {
    /// A params file; `None` = the embedded paper example.
    pub file: Option<std::path::PathBuf>,
    /// Further params files (`--params-file`), applied in order.
    pub params_files: Vec<std::path::PathBuf>,
    /// `name:=value` overrides (`-p`), applied last.
    pub overrides: Vec<String>,
}

impl ConfigSource {
    /// Reads, merges, overrides and validates.
    pub fn load(&self) -> Result<Config, ConfigError> {
        Ok(self.load_with_parameters()?.0)
    }

    /// As `load`, plus every parameter as a dotted ROS 2 name and its value
    /// as written (for declaring them on the node).
    pub fn load_with_parameters(&self) -> Result<(Config, Vec<(String, Value)>), ConfigError> {
        let (mut params, mut origin) = match &self.file {
            Some(p) => (read_params_file(p)?, p.display().to_string()),
            None => (
                params_of(PAPER_EXAMPLE_YAML, "embedded paper_example.yaml")?,
                "embedded paper_example.yaml".to_string(),
            ),
        };
        for f in &self.params_files {
            merge(&mut params, read_params_file(f)?);
            origin = format!("{origin} + {}", f.display());
        }
        for o in &self.overrides {
            apply_override(&mut params, o)?;
        }
        if !self.overrides.is_empty() {
            origin.push_str(" + overrides");
        }
        let mut flat = Vec::new();
        flatten("", &params, &mut flat);
        let raw = to_raw(params, &origin)?;
        Ok((validate(&raw)?, flat))
    }
}

fn read_params_file(path: &Path) -> Result<Value, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })?;
    params_of(&text, &path.display().to_string())
}

/// Extracts and merges the `ros__parameters` of every entry that applies to
/// our node: `/**`, `gearbox_sim`, `/gearbox_sim`, `/<ns>/gearbox_sim`.
pub fn params_of(text: &str, origin: &str) -> Result<Value, ConfigError> {
    let doc: Value = serde_yaml_ng::from_str(text).map_err(|e| ConfigError::Yaml {
        origin: origin.into(),
        message: e.to_string(),
    })?;
    let map = doc.as_mapping().ok_or_else(|| ConfigError::Yaml {
        origin: origin.into(),
        message: "top level is not a mapping of node names".into(),
    })?;
    let mut out = Value::Mapping(Mapping::new());
    let mut found = false;
    for (k, v) in map {
        let key = k.as_str().unwrap_or_default();
        let applies = key == "/**"
            || key == DEFAULT_NODE_NAME
            || key.trim_start_matches('/').rsplit('/').next() == Some(DEFAULT_NODE_NAME);
        if !applies {
            continue;
        }
        if let Some(p) = v.get("ros__parameters") {
            merge(&mut out, p.clone());
            found = true;
        }
    }
    if !found {
        let keys = map.keys().filter_map(|k| k.as_str()).collect::<Vec<_>>().join(", ");
        return Err(ConfigError::NoParameters {
            origin: origin.into(),
            node: DEFAULT_NODE_NAME.into(),
            keys,
        });
    }
    Ok(out)
}

/// `a: {b: 1}` becomes `("a.b", 1)`, as ROS 2 names nested parameters.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Mapping(m) => {
            for (k, v) in m {
                let key = k.as_str().map(str::to_string).unwrap_or_else(|| format!("{k:?}"));
                let name = if prefix.is_empty() {
                    key
                } else {
                    format!("{prefix}.{key}")
                };
                flatten(&name, v, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

/// Deep merge: mappings merge key by key, anything else replaces.
fn merge(base: &mut Value, over: Value) {
    match (base, over) {
        (Value::Mapping(b), Value::Mapping(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// Applies `a.b.c:=value` (ROS 2 `-p` syntax; the value is read as YAML).
pub fn apply_override(params: &mut Value, arg: &str) -> Result<(), ConfigError> {
    let (name, value) = arg.split_once(":=").ok_or_else(|| ConfigError::Override {
        arg: arg.into(),
        message: "expected name:=value".into(),
    })?;
    if name.is_empty() || name.split('.').any(str::is_empty) {
        return Err(ConfigError::Override {
            arg: arg.into(),
            message: "empty parameter name".into(),
        });
    }
    let value: Value = serde_yaml_ng::from_str(value).map_err(|e| ConfigError::Override {
        arg: arg.into(),
        message: e.to_string(),
    })?;
    let mut slot = params;
    for part in name.split('.') {
        let map = match slot {
            Value::Mapping(m) => m,
            _ => {
                return Err(ConfigError::Override {
                    arg: arg.into(),
                    message: format!("`{part}` is inside a value that is not a group"),
                })
            }
        };
        let key = Value::String(part.to_string());
        if !map.contains_key(&key) {
            map.insert(key.clone(), Value::Mapping(Mapping::new()));
        }
        slot = map.get_mut(&key).expect("just inserted");
    }
    *slot = value;
    Ok(())
}

fn to_raw(params: Value, origin: &str) -> Result<RawConfig, ConfigError> {
    serde_path_to_error::deserialize(params).map_err(|e| {
        let field = e.path().to_string();
        ConfigError::Field {
            origin: origin.into(),
            field,
            message: e.into_inner().to_string(),
        }
    })
}

/// Collects violations; each check names the dotted parameter.
struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    fn fail(&mut self, field: &str, value: impl fmt::Display, constraint: &str) {
        self.errors.push(FieldError {
            field: field.into(),
            value: value.to_string(),
            constraint: constraint.into(),
        });
    }
    fn finite(&mut self, field: &str, v: f64) -> bool {
        if !v.is_finite() {
            self.fail(field, v, "must be a finite number");
            return false;
        }
        true
    }
    /// Checks `v` against the bound of `field` in the parameter table.
    fn check(&mut self, field: &str, v: f64) -> bool {
        self.finite(field, v) && self.within(field, v, v)
    }
    /// As `check`, for an integer (shown as written).
    fn check_count(&mut self, field: &str, v: i64) -> bool {
        self.within(field, v as f64, v)
    }
    fn within(&mut self, field: &str, v: f64, shown: impl fmt::Display) -> bool {
        let Some(p) = spec::spec(field) else {
            self.fail(field, shown, "has no entry in the parameter table (src/config/spec.rs)");
            return false;
        };
        let ok = p.bound.admits(v);
        if !ok {
            self.fail(field, shown, &p.constraint());
        }
        ok
    }
    /// A word that is none of those the table allows for `field`.
    fn not_one_of(&mut self, field: &str, v: &str) {
        let constraint = spec::spec(field).map(|p| p.constraint()).unwrap_or_default();
        self.fail(field, v, &constraint);
    }
}

const MM: f64 = 1e-3;
const DEG: f64 = PI / 180.0;

/// Stage two: checks every constraint and converts to SI.
pub fn validate(r: &RawConfig) -> Result<Config, ConfigError> {
    let mut c = Checker { errors: Vec::new() };

    // Only a count within its bound sizes anything (issue 31: 2^32 planets
    // allocated 32 GiB before the error could be reported).
    let n = if c.check_count("planets.count", r.planets.count) {
        r.planets.count as usize
    } else {
        r.planets.angles_deg.as_ref().map_or(0, Vec::len)
    };
    let angles_rad: Vec<f64> = match &r.planets.angles_deg {
        None => crate::model::equally_spaced(n.max(2)),
        Some(a) => {
            if a.len() != n {
                c.fail(
                    "planets.angles_deg",
                    format!("{a:?}"),
                    &format!("must list exactly planets.count = {n} angles"),
                );
            }
            for (i, v) in a.iter().enumerate() {
                c.finite(&format!("planets.angles_deg[{i}]"), *v);
            }
            a.iter().map(|d| d * DEG).collect()
        }
    };
    for (name, z) in [
        ("teeth.sun", r.teeth.sun),
        ("teeth.planet", r.teeth.planet),
        ("teeth.ring", r.teeth.ring),
    ] {
        c.check_count(name, z);
    }
    if r.teeth.ring > 0 && r.teeth.ring != r.teeth.sun + 2 * r.teeth.planet {
        c.fail(
            "teeth.ring",
            r.teeth.ring,
            &format!(
                "must equal teeth.sun + 2 teeth.planet = {} for a planetary stage",
                r.teeth.sun + 2 * r.teeth.planet
            ),
        );
    }

    let g = &r.geometry;
    for (name, v) in [
        ("geometry.module_mm", g.module_mm),
        ("geometry.face_width_mm", g.face_width_mm),
        ("geometry.centre_distance_mm", g.centre_distance_mm),
        ("geometry.sun_pitch_diameter_mm", g.sun_pitch_diameter_mm),
        ("geometry.planet_pitch_diameter_mm", g.planet_pitch_diameter_mm),
        ("geometry.ring_pitch_diameter_mm", g.ring_pitch_diameter_mm),
    ] {
        c.check(name, v);
    }
    let pitch_centre = 0.5 * (g.sun_pitch_diameter_mm + g.planet_pitch_diameter_mm);
    if g.centre_distance_mm.is_finite() && (g.centre_distance_mm - pitch_centre).abs() > g.module_mm.abs().max(1e-9) {
        c.fail(
            "geometry.centre_distance_mm",
            g.centre_distance_mm,
            &format!("must be within one module of (sun + planet pitch diameter) / 2 = {pitch_centre} mm"),
        );
    }
    // Planets must not overlap: neighbouring centres farther apart than a tip diameter.
    let tip_diameter_mm = g.planet_pitch_diameter_mm + 2.0 * g.module_mm;
    if n >= 2 && angles_rad.iter().all(|a| a.is_finite()) && g.centre_distance_mm.is_finite() {
        let mut sorted: Vec<f64> = angles_rad.iter().map(|a| a.rem_euclid(2.0 * PI)).collect();
        sorted.sort_by(f64::total_cmp);
        let min_gap = (0..sorted.len())
            .map(|i| {
                let next = if i + 1 < sorted.len() {
                    sorted[i + 1]
                } else {
                    sorted[0] + 2.0 * PI
                };
                next - sorted[i]
            })
            .fold(f64::INFINITY, f64::min);
        let chord_mm = 2.0 * g.centre_distance_mm * (0.5 * min_gap).sin();
        if chord_mm <= tip_diameter_mm {
            let field = if r.planets.angles_deg.is_some() {
                "planets.angles_deg"
            } else {
                "planets.count"
            };
            c.fail(
                field,
                match &r.planets.angles_deg {
                    Some(angles) => format!("{angles:?}"),
                    None => n.to_string(),
                },
                &format!(
                    "planets overlap: closest centres {chord_mm:.1} mm apart, must exceed the planet tip diameter {tip_diameter_mm:.1} mm (pitch diameter + 2 modules)"
                ),
            );
        }
    }

    let central = |c: &mut Checker, name: &str, m: &RawCentral| {
        c.check(&format!("{name}.mass_kg"), m.mass_kg);
        c.check(&format!("{name}.equivalent_mass_kg"), m.equivalent_mass_kg);
        c.check(
            &format!("{name}.support_stiffness_n_per_m"),
            m.support_stiffness_n_per_m,
        );
        c.check(
            &format!("{name}.torsional_stiffness_n_per_m"),
            m.torsional_stiffness_n_per_m,
        );
        CentralMember {
            mass_kg: m.mass_kg,
            equivalent_mass_kg: m.equivalent_mass_kg,
            support_stiffness_n_per_m: m.support_stiffness_n_per_m,
            torsional_stiffness_n_per_m: m.torsional_stiffness_n_per_m,
        }
    };
    let carrier = central(&mut c, "carrier", &r.carrier);
    let ring = central(&mut c, "ring", &r.ring);
    let sun = central(&mut c, "sun", &r.sun);
    c.check("planet.mass_kg", r.planet.mass_kg);
    c.check("planet.equivalent_mass_kg", r.planet.equivalent_mass_kg);

    let mesh = |c: &mut Checker, name: &str, m: &RawMesh| {
        c.check(&format!("{name}.pressure_angle_deg"), m.pressure_angle_deg);
        c.check(&format!("{name}.mean_stiffness_n_per_m"), m.mean_stiffness_n_per_m);
        c.check(&format!("{name}.contact_ratio"), m.contact_ratio);
        c.check(&format!("{name}.two_pair_stiffness_ratio"), m.two_pair_stiffness_ratio);
        c.check(&format!("{name}.backlash_mm"), m.backlash_mm);
        c.check(&format!("{name}.radial_gap_mm"), m.radial_gap_mm);
        MeshParams {
            pressure_angle_rad: m.pressure_angle_deg * DEG,
            mean_stiffness_n_per_m: m.mean_stiffness_n_per_m,
            contact_ratio: m.contact_ratio,
            two_pair_stiffness_ratio: m.two_pair_stiffness_ratio,
            backlash_m: m.backlash_mm * MM,
            radial_gap_m: m.radial_gap_mm * MM,
        }
    };
    let sun_mesh = mesh(&mut c, "sun_mesh", &r.sun_mesh);
    let ring_mesh = mesh(&mut c, "ring_mesh", &r.ring_mesh);

    let stiffness_variation = match r.mesh_stiffness.variation.as_str() {
        "rectangular" => StiffnessVariation::Rectangular,
        "constant" => StiffnessVariation::Constant,
        other => {
            c.not_one_of("mesh_stiffness.variation", other);
            StiffnessVariation::Constant
        }
    };
    c.check(
        "mesh_stiffness.ring_sun_phase_offset_cycles",
        r.mesh_stiffness.ring_sun_phase_offset_cycles,
    );

    let bearing = |c: &mut Checker, name: &str, b: &RawBearing| {
        c.check(&format!("{name}.stiffness_n_per_m"), b.stiffness_n_per_m);
        c.check(&format!("{name}.clearance_mm"), b.clearance_mm);
        BearingParams {
            stiffness_n_per_m: b.stiffness_n_per_m,
            clearance_m: b.clearance_mm * MM,
        }
    };
    let planet_bearing = bearing(&mut c, "planet_bearing", &r.planet_bearing);
    let carrier_ring_bearing = bearing(&mut c, "carrier_ring_bearing", &r.carrier_ring_bearing);
    let sun_ring_bearing = bearing(&mut c, "sun_ring_bearing", &r.sun_ring_bearing);
    if planet_bearing.stiffness_n_per_m == 0.0 {
        c.fail(
            "planet_bearing.stiffness_n_per_m",
            0,
            "must be > 0 (the planets are held by nothing else)",
        );
    }

    let contact = match r.contact.law.as_str() {
        "exact" => ContactLaw::Exact,
        "smoothed" => {
            c.check("contact.smoothing_sigma", r.contact.smoothing_sigma);
            c.check("contact.characteristic_length_m", r.contact.characteristic_length_m);
            ContactLaw::Smoothed {
                sigma: r.contact.smoothing_sigma,
                characteristic_length_m: r.contact.characteristic_length_m,
            }
        }
        other => {
            c.not_one_of("contact.law", other);
            ContactLaw::Exact
        }
    };

    c.check("operating.mesh_frequency_hz", r.operating.mesh_frequency_hz);
    c.check("operating.carrier_torque_n_m", r.operating.carrier_torque_n_m);
    c.check(
        "operating.initial_carrier_angle_deg",
        r.operating.initial_carrier_angle_deg,
    );
    c.check("gravity_m_per_s2", r.gravity_m_per_s2);
    let a = &r.aero;
    for (name, v) in [
        ("aero.mean_force_x_n", a.mean_force_x_n),
        ("aero.mean_force_y_n", a.mean_force_y_n),
        ("aero.mean_torque_n_m", a.mean_torque_n_m),
        ("aero.amplitude_force_x_n", a.amplitude_force_x_n),
        ("aero.amplitude_force_y_n", a.amplitude_force_y_n),
        ("aero.amplitude_torque_n_m", a.amplitude_torque_n_m),
    ] {
        c.check(name, v);
    }
    c.check("damping.modal_damping_ratio", r.damping.modal_damping_ratio);

    let i = &r.integrator;
    let integrator = match i.method.as_str() {
        "rk4" => {
            c.check("integrator.rk4_step_s", i.rk4_step_s);
            IntegratorSettings::Rk4 {
                step_secs: i.rk4_step_s,
            }
        }
        "dopri5" => {
            c.check("integrator.rel_tol", i.rel_tol);
            c.check("integrator.abs_tol_m", i.abs_tol_m);
            c.check("integrator.max_step_s", i.max_step_s);
            IntegratorSettings::Dopri5 {
                rel_tol: i.rel_tol,
                abs_tol_m: i.abs_tol_m,
                max_step_secs: i.max_step_s,
            }
        }
        "exact" => {
            c.check("integrator.exact_substep_s", i.exact_substep_s);
            c.check("integrator.rel_tol", i.rel_tol);
            c.check("integrator.abs_tol_m", i.abs_tol_m);
            c.check("integrator.max_step_s", i.max_step_s);
            IntegratorSettings::Exact {
                substep_secs: i.exact_substep_s,
                rel_tol: i.rel_tol,
                abs_tol_m: i.abs_tol_m,
                max_step_secs: i.max_step_s,
            }
        }
        other => {
            c.not_one_of("integrator.method", other);
            IntegratorSettings::Rk4 { step_secs: 1e-5 }
        }
    };
    let s = &r.simulation;
    c.check("simulation.tick_rate_hz", s.tick_rate_hz);
    c.check("simulation.real_time_factor", s.real_time_factor);
    if c.finite("simulation.publish_rate_hz", s.publish_rate_hz) && s.tick_rate_hz.is_finite() {
        let k = s.tick_rate_hz / s.publish_rate_hz;
        if !(s.publish_rate_hz > 0.0 && s.publish_rate_hz <= s.tick_rate_hz && (k - k.round()).abs() < 1e-9) {
            c.fail(
                "simulation.publish_rate_hz",
                s.publish_rate_hz,
                &format!("must divide simulation.tick_rate_hz = {}", s.tick_rate_hz),
            );
        }
    }
    c.check("simulation.vibration_sample_rate_hz", s.vibration_sample_rate_hz);
    c.check("markers.rate_hz", r.markers.rate_hz);
    let sensors = sensors::validate(
        &mut c,
        r.sensors.as_ref(),
        s.vibration_sample_rate_hz,
        &sensors::Defaults {
            planets: n,
            ring_mass_kg: r.ring.mass_kg,
        },
    );

    if !c.errors.is_empty() {
        return Err(ConfigError::Invalid(c.errors));
    }
    let model = GearboxParams {
        planet_angles_rad: angles_rad,
        geometry: Geometry {
            sun_teeth: r.teeth.sun as u32,
            planet_teeth: r.teeth.planet as u32,
            ring_teeth: r.teeth.ring as u32,
            module_m: g.module_mm * MM,
            face_width_m: g.face_width_mm * MM,
            centre_distance_m: g.centre_distance_mm * MM,
            sun_pitch_diameter_m: g.sun_pitch_diameter_mm * MM,
            planet_pitch_diameter_m: g.planet_pitch_diameter_mm * MM,
            ring_pitch_diameter_m: g.ring_pitch_diameter_mm * MM,
        },
        carrier,
        ring,
        sun,
        planet: PlanetBody {
            mass_kg: r.planet.mass_kg,
            equivalent_mass_kg: r.planet.equivalent_mass_kg,
        },
        sun_mesh,
        ring_mesh,
        stiffness_variation,
        ring_sun_phase_offset_cycles: r.mesh_stiffness.ring_sun_phase_offset_cycles,
        planet_bearing,
        carrier_ring_bearing,
        sun_ring_bearing,
        contact,
        mesh_frequency_hz: r.operating.mesh_frequency_hz,
        carrier_torque_n_m: r.operating.carrier_torque_n_m,
        gravity_enabled: r.gravity_enabled,
        gravity_m_per_s2: r.gravity_m_per_s2,
        initial_carrier_angle_rad: r.operating.initial_carrier_angle_deg * DEG,
        aero: AeroLoads {
            enabled: a.enabled,
            mean_force_x_n: a.mean_force_x_n,
            mean_force_y_n: a.mean_force_y_n,
            mean_torque_n_m: a.mean_torque_n_m,
            amplitude_force_x_n: a.amplitude_force_x_n,
            amplitude_force_y_n: a.amplitude_force_y_n,
            amplitude_torque_n_m: a.amplitude_torque_n_m,
        },
        modal_damping_ratio: r.damping.modal_damping_ratio,
    };
    let faults = faults_of(&mut c, &r.faults, &model);
    if !c.errors.is_empty() {
        return Err(ConfigError::Invalid(c.errors));
    }
    Ok(Config {
        faults,
        model,
        integrator,
        simulation: SimulationSettings {
            tick_rate_hz: s.tick_rate_hz,
            real_time_factor: s.real_time_factor,
            publish_rate_hz: s.publish_rate_hz,
            vibration_sample_rate_hz: s.vibration_sample_rate_hz,
        },
        markers: MarkerSettings {
            enabled: r.markers.enabled,
            rate_hz: r.markers.rate_hz,
        },
        sensors,
    })
}

/// The `faults:` entries as model faults, each checked against the model.
fn faults_of(c: &mut Checker, raw: &std::collections::BTreeMap<String, RawFault>, model: &GearboxParams) -> Vec<Fault> {
    let mut out = Vec::new();
    for (name, f) in raw {
        if let Some(fault) = fault_of(c, name, f) {
            match fault.validate(model) {
                Ok(()) => out.push(fault),
                Err(e) => {
                    let field = e.field().map(config_field).unwrap_or("kind");
                    c.fail(&format!("faults.{name}.{field}"), fault_value(f, field), &e.to_string());
                }
            }
        }
    }
    if let Err(e) = crate::model::faults::check_levels(&out, model) {
        c.fail("faults", format!("{} entries", out.len()), &e.to_string());
    }
    out
}

/// One fault entry in the `faults:` spelling as a model fault (the fields
/// its kind needs, none it does not); `Fault::validate` is the caller's.
/// Errors are named `faults.<name>.<field>` (scenarios reuse the spelling).
pub fn fault_from_raw(name: &str, raw: &RawFault) -> Result<Fault, Vec<FieldError>> {
    let mut c = Checker { errors: Vec::new() };
    match fault_of(&mut c, name, raw) {
        Some(f) if c.errors.is_empty() => Ok(f),
        _ => Err(c.errors),
    }
}

/// The config spelling of a fault field (lengths in mm).
fn config_field(model_field: &'static str) -> &'static str {
    match model_field {
        "depth_m" => "depth_mm",
        "clearance_m" => "clearance_mm",
        "tangential_m" => "tangential_mm",
        "radial_m" => "radial_mm",
        "gap_m" => "gap_mm",
        other => other,
    }
}

fn fault_value(f: &RawFault, field: &str) -> String {
    let opt = |v: Option<f64>| v.map_or("(absent)".to_string(), |v| v.to_string());
    match field {
        "severity" => f.severity.to_string(),
        "onset_s" => opt(f.onset_s),
        "tooth" => f.tooth.map_or("(absent)".into(), |v| v.to_string()),
        "planet" => f.planet.map_or("(absent)".into(), |v| v.to_string()),
        "depth_mm" => opt(f.depth_mm),
        "length_fraction" => opt(f.length_fraction),
        "clearance_mm" => opt(f.clearance_mm),
        "tangential_mm" => opt(f.tangential_mm),
        "radial_mm" => opt(f.radial_mm),
        "gap_mm" => opt(f.gap_mm),
        _ => f.kind.clone(),
    }
}

/// One entry as a model fault: the fields its kind needs, none it does not.
fn fault_of(c: &mut Checker, name: &str, f: &RawFault) -> Option<Fault> {
    let field = |k: &str| format!("faults.{name}.{k}");
    let before = c.errors.len();
    let kind = f.kind.as_str();
    let uses = |k: &str| -> bool {
        match k {
            "gear" | "tooth" => matches!(kind, "crack" | "spall"),
            "planet" => {
                matches!(kind, "planet_bearing_wear" | "pin_error" | "radial_gap")
                    || (matches!(kind, "crack" | "spall") && f.gear.as_deref() == Some("planet"))
            }
            "depth_mm" | "length_fraction" => kind == "spall",
            "clearance_mm" => matches!(kind, "planet_bearing_wear" | "carrier_ring_clearance"),
            "tangential_mm" | "radial_mm" => kind == "pin_error",
            "mesh" | "gap_mm" => kind == "radial_gap",
            _ => true,
        }
    };
    if !FaultKind::NAMES.contains(&kind) {
        c.fail(
            &field("kind"),
            kind,
            &format!("must be one of {}", FaultKind::NAMES.join(", ")),
        );
        return None;
    }
    let present = [
        ("gear", f.gear.is_some()),
        ("planet", f.planet.is_some()),
        ("tooth", f.tooth.is_some()),
        ("depth_mm", f.depth_mm.is_some()),
        ("length_fraction", f.length_fraction.is_some()),
        ("clearance_mm", f.clearance_mm.is_some()),
        ("tangential_mm", f.tangential_mm.is_some()),
        ("radial_mm", f.radial_mm.is_some()),
        ("mesh", f.mesh.is_some()),
        ("gap_mm", f.gap_mm.is_some()),
    ];
    for (k, is) in present {
        if is && !uses(k) {
            c.fail(
                &field(k),
                "(given)",
                &format!("does not apply to a fault of kind `{kind}`"),
            );
        } else if !is && uses(k) {
            c.fail(
                &field(k),
                "(absent)",
                &format!("is required for a fault of kind `{kind}`"),
            );
        }
    }
    let index = |c: &mut Checker, k: &str, v: Option<i64>| -> usize {
        match v {
            Some(v) if v >= 0 => v as usize,
            Some(v) => {
                c.fail(&field(k), v, "must be >= 0 (0-based index)");
                0
            }
            None => 0,
        }
    };
    let planet = index(c, "planet", f.planet);
    let tooth = index(c, "tooth", f.tooth);
    let mm = |v: Option<f64>| v.unwrap_or(0.0) * MM;
    let gear = match f.gear.as_deref() {
        Some("sun") | None => GearRef::Sun,
        Some("ring") => GearRef::Ring,
        Some("planet") => GearRef::Planet(planet),
        Some(other) => {
            c.fail(&field("gear"), other, "must be `sun`, `planet` or `ring`");
            GearRef::Sun
        }
    };
    let kind = match kind {
        "crack" => FaultKind::Crack { gear, tooth },
        "spall" => FaultKind::Spall {
            gear,
            tooth,
            depth_m: mm(f.depth_mm),
            length_fraction: f.length_fraction.unwrap_or(1.0),
        },
        "planet_bearing_wear" => FaultKind::PlanetBearingWear {
            planet,
            clearance_m: mm(f.clearance_mm),
        },
        "carrier_ring_clearance" => FaultKind::CarrierRingClearance {
            clearance_m: mm(f.clearance_mm),
        },
        "pin_error" => FaultKind::PinError {
            planet,
            tangential_m: mm(f.tangential_mm),
            radial_m: mm(f.radial_mm),
        },
        _ => FaultKind::RadialGap {
            mesh: match f.mesh.as_deref() {
                Some("ring") => MeshRef::Ring(planet),
                Some("sun") | None => MeshRef::Sun(planet),
                Some(other) => {
                    c.fail(&field("mesh"), other, "must be `sun` or `ring`");
                    MeshRef::Sun(planet)
                }
            },
            gap_m: mm(f.gap_mm),
        },
    };
    if c.errors.len() > before {
        return None;
    }
    Some(Fault {
        name: name.to_string(),
        kind,
        severity: f.severity,
        onset_secs: f.onset_s.unwrap_or(0.0),
    })
}
