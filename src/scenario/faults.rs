//! Fault entries of a scenario: onsets (`fault`), severity growth
//! (`fault_growth`) and clearance changes (`clearance`, as the distributed
//! fault kinds `carrier_ring_clearance` and `planet_bearing_wear`), each
//! checked with `Fault::validate` against the model at every value it takes.

use super::raw::{RawClearance, RawFaultGrowth};
use super::{Check, Constraint, ScenarioError, TIME_EPS_SECS};
use crate::config::raw::RawFault;
use crate::config::Config;
use crate::model::{Fault, FaultError, FaultKind};
use serde_yaml_ng::Mapping;

/// A value over time: `initial`, then linear changes (a step when the
/// duration is 0), each from the value at its start, held after its end.
#[derive(Debug, Clone, PartialEq)]
pub struct Ramp {
    pub initial: f64,
    /// `(start_secs, duration_secs, from, to)`, in time order.
    pub segments: Vec<(f64, f64, f64, f64)>,
}

impl Ramp {
    pub fn constant(v: f64) -> Self {
        Ramp {
            initial: v,
            segments: Vec::new(),
        }
    }

    pub fn at(&self, t: f64) -> f64 {
        match self.segments.iter().rev().find(|s| s.0 <= t + TIME_EPS_SECS) {
            None => self.initial,
            Some(&(start, duration, from, to)) => {
                if t >= start + duration {
                    to
                } else {
                    from + (to - from) * ((t - start) / duration).max(0.0)
                }
            }
        }
    }

    /// From `start` on, linearly to `to` over `duration` (0: a step).
    pub fn push(&mut self, start: f64, duration: f64, to: f64) {
        let from = self.at(start);
        self.segments.push((start, duration, from, to));
    }

    /// The values it passes through (ends of its segments), for validation.
    fn extremes(&self) -> impl Iterator<Item = f64> + '_ {
        std::iter::once(self.initial).chain(self.segments.iter().map(|s| s.3))
    }
}

/// A fault the scenario introduces, with how it changes.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioFault {
    /// At its onset (the entry's `at_s`), with its initial severity and size.
    pub fault: Fault,
    pub severity: Ramp,
    /// The clearance (m) of a `clearance` entry's fault over time.
    pub clearance_m: Option<Ramp>,
}

impl ScenarioFault {
    /// The fault as it is at time `t` (severity and clearance then).
    pub fn at(&self, t: f64, out: &mut Fault) {
        out.clone_from(&self.fault);
        out.severity = self.severity.at(t);
        if let Some(c) = &self.clearance_m {
            set_clearance(&mut out.kind, c.at(t));
        }
    }
}

fn set_clearance(kind: &mut FaultKind, v: f64) {
    match kind {
        FaultKind::CarrierRingClearance { clearance_m } | FaultKind::PlanetBearingWear { clearance_m, .. } => {
            *clearance_m = v
        }
        _ => {}
    }
}

/// Collects the fault entries in timeline order.
pub(super) struct Builder<'a> {
    cfg: &'a Config,
    faults: Vec<ScenarioFault>,
}

impl<'a> Builder<'a> {
    pub(super) fn new(cfg: &'a Config) -> Self {
        Builder {
            cfg,
            faults: Vec::new(),
        }
    }

    fn name_taken(&self, name: &str) -> bool {
        self.faults.iter().any(|f| f.fault.name == name) || self.cfg.faults.iter().any(|f| f.name == name)
    }

    /// A `fault` entry: the configuration's spelling of one fault, `at_s`
    /// for its onset, plus its `name`.
    pub(super) fn fault(&mut self, check: &Check, mut m: Mapping) -> Result<(), ScenarioError> {
        let name = match m.remove("name") {
            Some(serde_yaml_ng::Value::String(s)) => s,
            Some(v) => {
                return Err(check.fail(Constraint::Invalid {
                    field: "name",
                    message: format!("must be a string, got {}", yaml_inline(&v)),
                }))
            }
            None => {
                return Err(check.fail(Constraint::Invalid {
                    field: "name",
                    message: "missing (a fault entry needs a name, for fault_growth)".into(),
                }))
            }
        };
        if m.contains_key("onset_s") {
            return Err(check.fail(Constraint::Invalid {
                field: "onset_s",
                message: "not used in a scenario: the entry's at_s is the onset".into(),
            }));
        }
        match m.get("at_s") {
            Some(v) if v.as_f64().is_some() => {}
            _ => {
                return Err(check.fail(Constraint::Invalid {
                    field: "at_s",
                    message: "missing or not a number (the fault's onset, s)".into(),
                }))
            }
        }
        let at = m.remove("at_s").expect("checked");
        m.insert("onset_s".into(), at);
        if self.name_taken(&name) {
            return Err(check.fail(Constraint::DuplicateFault { name }));
        }
        let raw: RawFault = serde_path_to_error::deserialize(serde_yaml_ng::Value::Mapping(m)).map_err(|e| {
            check.fail(Constraint::Invalid {
                field: "fault",
                message: match e.path().to_string().as_str() {
                    "" | "." => e.into_inner().to_string(),
                    p => format!("{p}: {}", e.into_inner()),
                },
            })
        })?;
        let fault = crate::config::fault_from_raw(&name, &raw).map_err(|errors| {
            // The configuration's field names, without its `faults.<name>.` prefix.
            let prefix = format!("faults.{name}.");
            let message = errors
                .iter()
                .map(|e| {
                    let field = e.field.strip_prefix(&prefix).unwrap_or(&e.field);
                    format!("{field} = {}: {}", e.value, e.constraint)
                })
                .collect::<Vec<_>>()
                .join("; ");
            check.fail(Constraint::Invalid {
                field: "fault",
                message,
            })
        })?;
        fault.validate(&self.cfg.model).map_err(|e| check.fault_err(&name, e))?;
        self.faults.push(ScenarioFault {
            severity: Ramp::constant(fault.severity),
            fault,
            clearance_m: None,
        });
        Ok(())
    }

    pub(super) fn growth(&mut self, check: &Check, r: &RawFaultGrowth) -> Result<(), ScenarioError> {
        check.finite("duration_s", r.duration_s)?;
        check.non_negative("duration_s", r.duration_s)?;
        check.finite("to_severity", r.to_severity)?;
        if !(0.0..1.0).contains(&r.to_severity) {
            return Err(check.fail(Constraint::OutOfRange {
                field: "to_severity",
                value: r.to_severity,
                min: 0.0,
                max: 1.0,
            }));
        }
        let known = self.known();
        let Some(f) = self.faults.iter_mut().find(|f| f.fault.name == r.fault) else {
            let constraint = if self.cfg.faults.iter().any(|f| f.name == r.fault) {
                Constraint::Invalid {
                    field: "fault",
                    message: format!(
                        "`{}` is a fault of the configuration; only the scenario's own faults grow",
                        r.fault
                    ),
                }
            } else {
                Constraint::UnknownFault {
                    name: r.fault.clone(),
                    known,
                }
            };
            return Err(check.fail(constraint));
        };
        f.severity.push(check.entry.at_secs, r.duration_s, r.to_severity);
        Ok(())
    }

    pub(super) fn clearance(&mut self, check: &Check, r: &RawClearance) -> Result<(), ScenarioError> {
        check.finite("clearance_mm", r.clearance_mm)?;
        check.non_negative("clearance_mm", r.clearance_mm)?;
        check.finite("duration_s", r.duration_s)?;
        check.non_negative("duration_s", r.duration_s)?;
        check.finite("severity", r.severity)?;
        let at = check.entry.at_secs;
        let (name, kind, configured_m) = match (r.bearing.as_str(), r.planet) {
            ("carrier_ring", None) => (
                "clearance.carrier_ring".to_string(),
                FaultKind::CarrierRingClearance { clearance_m: 0.0 },
                self.cfg.model.carrier_ring_bearing.clearance_m,
            ),
            ("planet", Some(j)) if j >= 0 => (
                format!("clearance.planet_{j}"),
                FaultKind::PlanetBearingWear {
                    planet: j as usize,
                    clearance_m: 0.0,
                },
                self.cfg.model.planet_bearing.clearance_m,
            ),
            ("planet", Some(j)) => {
                return Err(check.fail(Constraint::Negative {
                    field: "planet",
                    value: j as f64,
                }))
            }
            ("carrier_ring", Some(_)) => {
                return Err(check.fail(Constraint::Invalid {
                    field: "planet",
                    message: "only for bearing: planet".into(),
                }))
            }
            ("planet", None) => {
                return Err(check.fail(Constraint::Invalid {
                    field: "planet",
                    message: "missing (which planet's bearing, from 0)".into(),
                }))
            }
            (other, _) => {
                return Err(check.fail(Constraint::Invalid {
                    field: "bearing",
                    message: format!("`{other}`: must be carrier_ring or planet"),
                }))
            }
        };
        let clearance_m = r.clearance_mm * 1e-3;
        // A configured fault on the same bearing that has begun by then sets the start.
        let configured_m = self
            .cfg
            .faults
            .iter()
            .filter(|f| f.onset_secs <= at + TIME_EPS_SECS)
            .filter_map(|f| match (&f.kind, &kind) {
                (FaultKind::CarrierRingClearance { clearance_m }, FaultKind::CarrierRingClearance { .. }) => {
                    Some(*clearance_m)
                }
                (
                    FaultKind::PlanetBearingWear { planet, clearance_m },
                    FaultKind::PlanetBearingWear { planet: p, .. },
                ) if planet == p => Some(*clearance_m),
                _ => None,
            })
            .next_back()
            .unwrap_or(configured_m);
        if !self.faults.iter().any(|f| f.fault.name == name) {
            if self.cfg.faults.iter().any(|f| f.name == name) {
                return Err(check.fail(Constraint::DuplicateFault { name }));
            }
            self.faults.push(ScenarioFault {
                fault: Fault {
                    name: name.clone(),
                    kind,
                    severity: 0.0,
                    onset_secs: at,
                },
                severity: Ramp::constant(0.0),
                clearance_m: Some(Ramp::constant(configured_m)),
            });
        }
        let f = self
            .faults
            .iter_mut()
            .find(|f| f.fault.name == name)
            .expect("just ensured");
        f.severity.push(at, r.duration_s, r.severity);
        f.clearance_m
            .as_mut()
            .expect("a clearance fault")
            .push(at, r.duration_s, clearance_m);
        // Every value it passes through must fit the model.
        let mut probe = f.fault.clone();
        let ramp = f.clearance_m.clone().expect("a clearance fault");
        for (s, c) in f.severity.extremes().zip(ramp.extremes()) {
            probe.severity = s;
            set_clearance(&mut probe.kind, c);
            probe.validate(&self.cfg.model).map_err(|e| check.fault_err(&name, e))?;
        }
        Ok(())
    }

    fn known(&self) -> String {
        let names: Vec<&str> = self.faults.iter().map(|f| f.fault.name.as_str()).collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(", ")
        }
    }

    /// The faults, checked together with the configuration's for what
    /// only a whole list can break (distinct stiffness levels per mesh), as
    /// they start and as they end.
    pub(super) fn finish(
        self,
        check_whole: impl Fn(FaultError) -> ScenarioError,
    ) -> Result<Vec<ScenarioFault>, ScenarioError> {
        for t in [0.0, f64::INFINITY] {
            let mut all = self.cfg.faults.clone();
            for f in &self.faults {
                let mut now = f.fault.clone();
                f.at(t, &mut now);
                all.push(now);
            }
            crate::model::faults::check_levels(&all, &self.cfg.model).map_err(&check_whole)?;
        }
        Ok(self.faults)
    }
}

fn yaml_inline(v: &serde_yaml_ng::Value) -> String {
    serde_yaml_ng::to_string(v).unwrap_or_default().trim().to_string()
}
