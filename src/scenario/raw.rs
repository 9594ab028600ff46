//! Stage one: the scenario file as written (times in seconds, torques in
//! N m, clearances in mm, like the configuration). Unknown keys are errors,
//! so a misspelt key never silently does nothing.

use serde::Deserialize;
use serde_yaml_ng::Mapping;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    /// Free text, recorded with the run.
    #[serde(default)]
    pub description: Option<String>,
    /// Seeds the turbulent torque; the same seed gives the same run.
    pub seed: u64,
    /// Simulated time when the command line gives no `--duration`.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// How often growing faults and clearances are updated (s).
    #[serde(default)]
    pub growth_update_s: Option<f64>,
    /// Entries as one-key mappings (serde_yaml_ng reads enums as `!tags` otherwise).
    #[serde(with = "serde_yaml_ng::with::singleton_map_recursive")]
    pub timeline: Vec<RawEntry>,
}

/// One timeline entry: a one-key mapping, e.g. `- torque_step: {at_s: 1, torque_n_m: 2e5}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RawEntry {
    TorqueStep(RawTorqueStep),
    TorqueRamp(RawTorqueRamp),
    TorqueSeries(RawTorqueSeries),
    Turbulence(RawTurbulence),
    Aero(RawAero),
    /// The fault's own keys are those of the configuration's `faults:`
    /// entries, checked when the fault is built (`super::faults`).
    Fault(Mapping),
    FaultGrowth(RawFaultGrowth),
    Clearance(RawClearance),
}

impl RawEntry {
    pub fn kind(&self) -> &'static str {
        match self {
            RawEntry::TorqueStep(_) => "torque_step",
            RawEntry::TorqueRamp(_) => "torque_ramp",
            RawEntry::TorqueSeries(_) => "torque_series",
            RawEntry::Turbulence(_) => "turbulence",
            RawEntry::Aero(_) => "aero",
            RawEntry::Fault(_) => "fault",
            RawEntry::FaultGrowth(_) => "fault_growth",
            RawEntry::Clearance(_) => "clearance",
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTorqueStep {
    pub at_s: f64,
    pub torque_n_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTorqueRamp {
    pub at_s: f64,
    pub duration_s: f64,
    pub to_n_m: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTorqueSeries {
    pub at_s: f64,
    /// CSV file, relative to the scenario file.
    pub file: String,
    #[serde(default = "default_time_column")]
    pub time_column: String,
    #[serde(default = "default_torque_column")]
    pub torque_column: String,
}

fn default_time_column() -> String {
    "t_s".into()
}
fn default_torque_column() -> String {
    "torque_n_m".into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTurbulence {
    pub at_s: f64,
    /// Standard deviation of the turbulent torque (N m) ...
    #[serde(default)]
    pub std_n_m: Option<f64>,
    /// ... or as a fraction of the deterministic torque (turbulence intensity).
    #[serde(default)]
    pub intensity: Option<f64>,
    /// Correlation time of the first-order (Ornstein-Uhlenbeck) process.
    pub time_scale_s: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawAero {
    pub at_s: f64,
    pub enabled: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFaultGrowth {
    pub at_s: f64,
    /// The `name` of an earlier `fault` entry.
    pub fault: String,
    pub duration_s: f64,
    pub to_severity: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawClearance {
    pub at_s: f64,
    /// `carrier_ring` or `planet` (a planet bearing: give `planet`).
    pub bearing: String,
    #[serde(default)]
    pub planet: Option<i64>,
    pub clearance_mm: f64,
    /// Linear change over this time; 0 (default) = a step.
    #[serde(default)]
    pub duration_s: f64,
    /// The label a detector is scored against (default 0).
    #[serde(default)]
    pub severity: f64,
}
