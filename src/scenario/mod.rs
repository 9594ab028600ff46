//! Scenarios: a timeline of operating conditions and faults read from a
//! YAML file (docs/SCENARIOS.md), shared by `run --scenario` and
//! `simulate --scenario`. Two stages like the configuration: the file as
//! written ([`raw`]), then a validated [`Scenario`] in SI, checked against
//! the model it will drive. A [`player::Player`] turns it into the inputs
//! of each tick.

pub mod faults;
pub mod player;
pub mod raw;
pub mod series;
pub mod turbulence;

use crate::config::Config;
use crate::model::FaultError;
use raw::{RawEntry, RawScenario};
use series::{Series, SeriesError};
use std::fmt;
use std::path::{Path, PathBuf};

pub use faults::{Ramp, ScenarioFault};
pub use player::{Player, TickInputs};

/// Times closer than this count as equal (tick times are `k / rate`).
pub const TIME_EPS_SECS: f64 = 1e-9;

/// Which entry an error is about: its index in `timeline`, kind and time.
#[derive(Debug, Clone, PartialEq)]
pub struct EntryRef {
    pub index: usize,
    pub kind: &'static str,
    pub at_secs: f64,
}

impl fmt::Display for EntryRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "timeline[{}] ({} at {} s)", self.index, self.kind, self.at_secs)
    }
}

/// A constraint an entry breaks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Constraint {
    #[error("at_s = {at_secs} is before the previous entry's {previous_secs} s (entries must be in time order)")]
    OutOfOrder { at_secs: f64, previous_secs: f64 },
    #[error("{field} = {value}: must be a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field} = {value}: must be >= 0")]
    Negative { field: &'static str, value: f64 },
    #[error("{field} = {value}: must be > 0")]
    NotPositive { field: &'static str, value: f64 },
    #[error("{field} = {value}: must be in [{min}, {max})")]
    OutOfRange {
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("give exactly one of std_n_m and intensity")]
    TurbulenceAmount,
    #[error("no fault named `{name}` before this entry (faults so far: {known})")]
    UnknownFault { name: String, known: String },
    #[error("a fault named `{name}` is already defined (names must be unique, the configuration's faults included)")]
    DuplicateFault { name: String },
    #[error("{field}: {message}")]
    Invalid { field: &'static str, message: String },
}

/// Errors of the scenario area.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not valid YAML, an unknown key, a missing or mistyped one.
    #[error("scenario {}: {location}{message}", path.display())]
    Syntax {
        path: PathBuf,
        /// Dotted path of the offending key, e.g. `timeline[2].torque_ramp: `.
        location: String,
        message: String,
    },
    #[error("scenario {}: {key}: {constraint}", path.display())]
    Top {
        path: PathBuf,
        key: &'static str,
        constraint: Constraint,
    },
    #[error("scenario {}: {entry}: {constraint}", path.display())]
    Entry {
        path: PathBuf,
        entry: EntryRef,
        constraint: Constraint,
    },
    #[error("scenario {}: {entry}", path.display())]
    Series {
        path: PathBuf,
        entry: EntryRef,
        #[source]
        source: Box<SeriesError>,
    },
    /// The scenario's faults together (with the configuration's) do not fit.
    #[error("scenario {}: its faults together", path.display())]
    Faults {
        path: PathBuf,
        #[source]
        source: Box<FaultError>,
    },
    /// The fault's own message names it.
    #[error("scenario {}: {entry}", path.display())]
    Fault {
        path: PathBuf,
        entry: EntryRef,
        name: String,
        #[source]
        source: Box<FaultError>,
    },
}

/// The deterministic carrier torque from `start_secs` on, until the next segment.
#[derive(Debug, Clone, PartialEq)]
pub enum TorqueProfile {
    Step {
        torque_n_m: f64,
    },
    /// Linear from the torque at the start to `to_n_m`, then held.
    Ramp {
        from_n_m: f64,
        to_n_m: f64,
        duration_secs: f64,
    },
    /// Interpolated, series time 0 at the segment's start, end values held.
    Series(Series),
}

#[derive(Debug, Clone, PartialEq)]
pub struct TorqueSegment {
    pub start_secs: f64,
    pub profile: TorqueProfile,
}

impl TorqueSegment {
    /// The torque at `t >= start_secs`; `cursor` is the series' search position.
    pub fn at(&self, t: f64, cursor: &mut usize) -> f64 {
        let dt = t - self.start_secs;
        match &self.profile {
            TorqueProfile::Step { torque_n_m } => *torque_n_m,
            TorqueProfile::Ramp {
                from_n_m,
                to_n_m,
                duration_secs,
            } => {
                if dt >= *duration_secs {
                    *to_n_m
                } else {
                    from_n_m + (to_n_m - from_n_m) * (dt / duration_secs).max(0.0)
                }
            }
            TorqueProfile::Series(s) => s.at(dt, cursor),
        }
    }
}

/// How strong the turbulent torque is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TurbulenceLevel {
    /// Standard deviation (N m).
    Std { n_m: f64 },
    /// Standard deviation as a fraction of the deterministic torque's magnitude.
    Intensity { fraction: f64 },
}

#[derive(Debug, Clone, PartialEq)]
pub struct TurbulenceSegment {
    pub start_secs: f64,
    pub level: TurbulenceLevel,
    pub time_scale_secs: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AeroSwitch {
    pub at_secs: f64,
    pub enabled: bool,
}

/// A file the scenario reads, kept so a recording can carry it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioFile {
    /// As written in the scenario (relative to it).
    pub name: String,
    pub bytes: Vec<u8>,
}

/// A validated scenario, SI throughout.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The file as given on the command line.
    pub path: PathBuf,
    /// Its text, recorded with the run.
    pub text: String,
    pub description: Option<String>,
    pub seed: u64,
    pub duration_secs: Option<f64>,
    /// Growth update period (s); `None` = every tick.
    pub growth_update_secs: Option<f64>,
    /// The configured steady torque, before the first torque entry.
    pub base_torque_n_m: f64,
    pub torque: Vec<TorqueSegment>,
    pub turbulence: Vec<TurbulenceSegment>,
    pub aero: Vec<AeroSwitch>,
    pub faults: Vec<ScenarioFault>,
    pub files: Vec<ScenarioFile>,
}

impl Scenario {
    /// Reads and validates `path` for the model of `cfg`.
    pub fn load(path: &Path, cfg: &Config) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_text(path, text, cfg)
    }

    /// As `load`, from the text of `path` (CSV files are still read relative to it).
    pub fn from_text(path: &Path, text: String, cfg: &Config) -> Result<Self, ScenarioError> {
        let de = serde_yaml_ng::Deserializer::from_str(&text);
        let raw: RawScenario = serde_path_to_error::deserialize(de).map_err(|e| {
            let p = e.path().to_string();
            let message = e.into_inner().to_string();
            ScenarioError::Syntax {
                path: path.to_path_buf(),
                // serde_yaml_ng names the key itself in some messages.
                location: if p.is_empty() || p == "." || message.starts_with(&p) {
                    String::new()
                } else {
                    format!("{p}: ")
                },
                message,
            }
        })?;
        Validator::new(path, cfg).run(raw, text)
    }

    /// The deterministic torque at `t` (no turbulence), for checks and tests.
    pub fn torque_at(&self, t: f64) -> f64 {
        let mut cursor = 0;
        match self.torque.iter().rposition(|s| s.start_secs <= t + TIME_EPS_SECS) {
            Some(i) => self.torque[i].at(t, &mut cursor),
            None => self.base_torque_n_m,
        }
    }
}

struct Validator<'a> {
    path: &'a Path,
    cfg: &'a Config,
}

impl<'a> Validator<'a> {
    fn new(path: &'a Path, cfg: &'a Config) -> Self {
        Validator { path, cfg }
    }

    fn entry_err(&self, entry: &EntryRef, constraint: Constraint) -> ScenarioError {
        ScenarioError::Entry {
            path: self.path.to_path_buf(),
            entry: entry.clone(),
            constraint,
        }
    }

    fn top_err(&self, key: &'static str, constraint: Constraint) -> ScenarioError {
        ScenarioError::Top {
            path: self.path.to_path_buf(),
            key,
            constraint,
        }
    }

    fn run(self, raw: RawScenario, text: String) -> Result<Scenario, ScenarioError> {
        let positive = |key: &'static str, v: Option<f64>| -> Result<(), ScenarioError> {
            match v {
                Some(v) if !v.is_finite() => Err(self.top_err(key, Constraint::NotFinite { field: key, value: v })),
                Some(v) if v <= 0.0 => Err(self.top_err(key, Constraint::NotPositive { field: key, value: v })),
                _ => Ok(()),
            }
        };
        positive("duration_s", raw.duration_s)?;
        positive("growth_update_s", raw.growth_update_s)?;
        let mut s = Scenario {
            path: self.path.to_path_buf(),
            text,
            description: raw.description,
            seed: raw.seed,
            duration_secs: raw.duration_s,
            growth_update_secs: raw.growth_update_s,
            base_torque_n_m: self.cfg.model.carrier_torque_n_m,
            torque: Vec::new(),
            turbulence: Vec::new(),
            aero: Vec::new(),
            faults: Vec::new(),
            files: Vec::new(),
        };
        let mut faults = faults::Builder::new(self.cfg);
        let mut previous = f64::NEG_INFINITY;
        for (index, e) in raw.timeline.into_iter().enumerate() {
            let at_secs = at_of(&e);
            let entry = EntryRef {
                index,
                kind: e.kind(),
                at_secs,
            };
            let check = Check {
                v: &self,
                entry: &entry,
            };
            check.finite("at_s", at_secs)?;
            check.non_negative("at_s", at_secs)?;
            if at_secs < previous {
                return Err(self.entry_err(
                    &entry,
                    Constraint::OutOfOrder {
                        at_secs,
                        previous_secs: previous,
                    },
                ));
            }
            previous = at_secs;
            match e {
                RawEntry::TorqueStep(r) => {
                    check.finite("torque_n_m", r.torque_n_m)?;
                    s.torque.push(TorqueSegment {
                        start_secs: at_secs,
                        profile: TorqueProfile::Step {
                            torque_n_m: r.torque_n_m,
                        },
                    });
                }
                RawEntry::TorqueRamp(r) => {
                    check.finite("duration_s", r.duration_s)?;
                    check.positive("duration_s", r.duration_s)?;
                    check.finite("to_n_m", r.to_n_m)?;
                    let from_n_m = s.torque_at(at_secs);
                    s.torque.push(TorqueSegment {
                        start_secs: at_secs,
                        profile: TorqueProfile::Ramp {
                            from_n_m,
                            to_n_m: r.to_n_m,
                            duration_secs: r.duration_s,
                        },
                    });
                }
                RawEntry::TorqueSeries(r) => {
                    let file = self.path.parent().unwrap_or(Path::new("")).join(&r.file);
                    let (series, bytes) = Series::read(&file, &r.time_column, &r.torque_column).map_err(|source| {
                        ScenarioError::Series {
                            path: self.path.to_path_buf(),
                            entry: entry.clone(),
                            source: Box::new(source),
                        }
                    })?;
                    s.files.push(ScenarioFile { name: r.file, bytes });
                    s.torque.push(TorqueSegment {
                        start_secs: at_secs,
                        profile: TorqueProfile::Series(series),
                    });
                }
                RawEntry::Turbulence(r) => {
                    check.finite("time_scale_s", r.time_scale_s)?;
                    check.positive("time_scale_s", r.time_scale_s)?;
                    let level = match (r.std_n_m, r.intensity) {
                        (Some(n_m), None) => {
                            check.finite("std_n_m", n_m)?;
                            check.non_negative("std_n_m", n_m)?;
                            TurbulenceLevel::Std { n_m }
                        }
                        (None, Some(fraction)) => {
                            check.finite("intensity", fraction)?;
                            check.non_negative("intensity", fraction)?;
                            TurbulenceLevel::Intensity { fraction }
                        }
                        _ => return Err(self.entry_err(&entry, Constraint::TurbulenceAmount)),
                    };
                    s.turbulence.push(TurbulenceSegment {
                        start_secs: at_secs,
                        level,
                        time_scale_secs: r.time_scale_s,
                    });
                }
                RawEntry::Aero(r) => s.aero.push(AeroSwitch {
                    at_secs,
                    enabled: r.enabled,
                }),
                RawEntry::Fault(m) => faults.fault(&check, m)?,
                RawEntry::FaultGrowth(r) => faults.growth(&check, &r)?,
                RawEntry::Clearance(r) => faults.clearance(&check, &r)?,
            }
        }
        s.faults = faults.finish(|source| ScenarioError::Faults {
            path: self.path.to_path_buf(),
            source: Box::new(source),
        })?;
        Ok(s)
    }
}

fn at_of(e: &RawEntry) -> f64 {
    match e {
        RawEntry::TorqueStep(r) => r.at_s,
        RawEntry::TorqueRamp(r) => r.at_s,
        RawEntry::TorqueSeries(r) => r.at_s,
        RawEntry::Turbulence(r) => r.at_s,
        RawEntry::Aero(r) => r.at_s,
        // A missing or mistyped `at_s` is reported when the fault is built.
        RawEntry::Fault(m) => m.get("at_s").and_then(|v| v.as_f64()).unwrap_or(0.0),
        RawEntry::FaultGrowth(r) => r.at_s,
        RawEntry::Clearance(r) => r.at_s,
    }
}

/// Checks on one entry's values; errors name the entry.
pub(crate) struct Check<'v, 'a> {
    v: &'v Validator<'a>,
    pub(crate) entry: &'v EntryRef,
}

impl Check<'_, '_> {
    pub(crate) fn fail(&self, constraint: Constraint) -> ScenarioError {
        self.v.entry_err(self.entry, constraint)
    }
    pub(crate) fn fault_err(&self, name: &str, source: FaultError) -> ScenarioError {
        ScenarioError::Fault {
            path: self.v.path.to_path_buf(),
            entry: self.entry.clone(),
            name: name.to_string(),
            source: Box::new(source),
        }
    }
    pub(crate) fn finite(&self, field: &'static str, value: f64) -> Result<(), ScenarioError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.fail(Constraint::NotFinite { field, value }))
        }
    }
    pub(crate) fn non_negative(&self, field: &'static str, value: f64) -> Result<(), ScenarioError> {
        if value >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(Constraint::Negative { field, value }))
        }
    }
    pub(crate) fn positive(&self, field: &'static str, value: f64) -> Result<(), ScenarioError> {
        if value > 0.0 {
            Ok(())
        } else {
            Err(self.fail(Constraint::NotPositive { field, value }))
        }
    }
}
