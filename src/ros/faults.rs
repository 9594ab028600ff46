//! The ROS side of faults: wire types of `gearbox_msgs/Fault`,
//! `FaultState`, `MeshTeeth`, `ToothContacts` and the `InjectFault` /
//! `ClearFaults` services, and the conversion of a requested fault into a
//! model [`Fault`](crate::model::Fault), checked before it reaches the model.

use super::wire::{Header, Message, Time};
use crate::model::{Fault, FaultError, FaultKind, GearRef, GearboxParams, MeshRef, ToothContacts};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// `gearbox_msgs/Fault` (named so as not to shadow the model's `Fault`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "Fault")]
pub struct FaultMsg {
    pub name: String,
    pub kind: String,
    pub gear: String,
    pub mesh: String,
    pub planet: u32,
    pub tooth: u32,
    pub severity: f64,
    pub onset_s: f64,
    pub depth_m: f64,
    pub length_fraction: f64,
    pub clearance_m: f64,
    pub tangential_m: f64,
    pub radial_m: f64,
    pub gap_m: f64,
}

/// `gearbox_msgs/FaultState`: every fault of the model (the faults topic).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultState {
    pub header: Header,
    pub faults: Vec<FaultMsg>,
}

impl FaultState {
    /// The faults of the model as of simulation time `t_secs`.
    pub fn of(t_secs: f64, faults: &[Fault]) -> Self {
        FaultState {
            header: Header {
                stamp: Time::from_secs(t_secs),
                frame_id: String::new(),
            },
            faults: faults.iter().map(FaultMsg::from_model).collect(),
        }
    }
}

/// `gearbox_msgs/MeshTeeth`: the tooth pairs in contact at one mesh.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "MeshTeeth")]
pub struct MeshTeethMsg {
    pub mesh: u8,
    pub planet: u32,
    pub gear_tooth: Vec<u32>,
    pub planet_tooth: Vec<u32>,
}

impl MeshTeethMsg {
    pub const SUN_PLANET: u8 = 0;
    pub const RING_PLANET: u8 = 1;
}

/// `gearbox_msgs/ToothContacts`: the tooth pairs in contact at every mesh.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename = "ToothContacts")]
pub struct ToothContactsMsg {
    pub header: Header,
    pub meshes: Vec<MeshTeethMsg>,
}

impl ToothContactsMsg {
    /// Refills `self` (buffers reused) with the contacts of every mesh, in model order.
    pub fn fill(&mut self, contacts: &[ToothContacts]) {
        self.meshes.resize_with(contacts.len(), MeshTeethMsg::default);
        for (m, c) in self.meshes.iter_mut().zip(contacts) {
            m.mesh = if c.mesh.is_multiple_of(2) {
                MeshTeethMsg::SUN_PLANET
            } else {
                MeshTeethMsg::RING_PLANET
            };
            m.planet = (c.mesh / 2) as u32;
            m.gear_tooth.clear();
            m.gear_tooth.extend(c.as_slice().iter().map(|p| p.central_tooth as u32));
            m.planet_tooth.clear();
            m.planet_tooth
                .extend(c.as_slice().iter().map(|p| p.planet_tooth as u32));
        }
    }
}

/// `gearbox_msgs/srv/InjectFault` request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InjectFaultRequest {
    pub fault: FaultMsg,
}

/// `gearbox_msgs/srv/InjectFault` response.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InjectFaultResponse {
    pub accepted: bool,
    pub reason: String,
    pub fault: FaultMsg,
}

/// `gearbox_msgs/srv/ClearFaults` request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClearFaultsRequest {
    pub names: Vec<String>,
}

/// `gearbox_msgs/srv/ClearFaults` response.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ClearFaultsResponse {
    pub accepted: bool,
    pub reason: String,
    pub cleared: Vec<String>,
}

/// Why a requested fault is refused (the text is the service's `reason`).
#[derive(Debug, Error, PartialEq)]
pub enum FaultRequestError {
    #[error("{kind}: unknown {field} `{value}` (expected {expected})")]
    UnknownGear {
        kind: &'static str,
        field: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{kind}: `{field}` does not apply to this kind (it is {value}; leave it 0)")]
    NotApplicable {
        kind: &'static str,
        field: &'static str,
        value: String,
    },
    #[error("`{field}` is {value}, not a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{0}")]
    Invalid(#[from] FaultError),
}

const TOOTH_GEARS: &str = "sun, planet or ring";
const MESHES: &str = "sun (the sun-planet mesh) or ring (the ring-planet mesh)";

fn unknown(kind: &'static str, field: &'static str, value: &str, expected: &'static str) -> FaultRequestError {
    FaultRequestError::UnknownGear {
        kind,
        field,
        value: value.to_string(),
        expected,
    }
}

impl FaultMsg {
    /// The model's fault for this request, checked against `params`
    /// ([`Fault::validate`]): a kind, gear, index or size it cannot take is
    /// refused with the reason. An onset before `earliest_secs` becomes
    /// `earliest_secs` (the node passes 0: the physics thread then lifts an
    /// onset in the past to its current time, [`with_injected`]); an empty
    /// name stays empty (assigned there too).
    pub fn to_model(&self, params: &GearboxParams, earliest_secs: f64) -> Result<Fault, FaultRequestError> {
        let finite = [
            ("severity", self.severity),
            ("onset_s", self.onset_s),
            ("depth_m", self.depth_m),
            ("length_fraction", self.length_fraction),
            ("clearance_m", self.clearance_m),
            ("tangential_m", self.tangential_m),
            ("radial_m", self.radial_m),
            ("gap_m", self.gap_m),
        ];
        if let Some((field, value)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return Err(FaultRequestError::NotFinite { field, value: *value });
        }
        let kind_name = FaultKind::NAMES
            .iter()
            .copied()
            .find(|k| *k == self.kind)
            .ok_or_else(|| FaultError::UnknownKind {
                name: if self.name.is_empty() {
                    "(unnamed)".into()
                } else {
                    self.name.clone()
                },
                kind: self.kind.clone(),
            })?;
        // The fields this kind reads; any other must be left at 0.
        let (kind, used): (FaultKind, &[&str]) = match kind_name {
            "crack" | "spall" => {
                let gear = match self.gear.as_str() {
                    "sun" => GearRef::Sun,
                    "planet" => GearRef::Planet(self.planet as usize),
                    "ring" => GearRef::Ring,
                    _ => return Err(unknown(kind_name, "gear", &self.gear, TOOTH_GEARS)),
                };
                let planet: &[&str] = if matches!(gear, GearRef::Planet(_)) {
                    &["gear", "planet", "tooth"]
                } else {
                    &["gear", "tooth"]
                };
                let tooth = self.tooth as usize;
                if kind_name == "crack" {
                    (FaultKind::Crack { gear, tooth }, planet)
                } else {
                    let kind = FaultKind::Spall {
                        gear,
                        tooth,
                        depth_m: self.depth_m,
                        length_fraction: self.length_fraction,
                    };
                    let used: &[&str] = if planet.len() == 3 {
                        &["gear", "planet", "tooth", "depth_m", "length_fraction"]
                    } else {
                        &["gear", "tooth", "depth_m", "length_fraction"]
                    };
                    (kind, used)
                }
            }
            "planet_bearing_wear" => (
                FaultKind::PlanetBearingWear {
                    planet: self.planet as usize,
                    clearance_m: self.clearance_m,
                },
                &["planet", "clearance_m"],
            ),
            "carrier_ring_clearance" => (
                FaultKind::CarrierRingClearance {
                    clearance_m: self.clearance_m,
                },
                &["clearance_m"],
            ),
            "pin_error" => (
                FaultKind::PinError {
                    planet: self.planet as usize,
                    tangential_m: self.tangential_m,
                    radial_m: self.radial_m,
                },
                &["planet", "tangential_m", "radial_m"],
            ),
            _ => {
                let j = self.planet as usize;
                let mesh = match self.mesh.as_str() {
                    "sun" => MeshRef::Sun(j),
                    "ring" => MeshRef::Ring(j),
                    _ => return Err(unknown(kind_name, "mesh", &self.mesh, MESHES)),
                };
                (
                    FaultKind::RadialGap {
                        mesh,
                        gap_m: self.gap_m,
                    },
                    &["mesh", "planet", "gap_m"],
                )
            }
        };
        for (field, value) in self.location_and_sizes() {
            if !used.contains(&field) && !value.is_empty() {
                return Err(FaultRequestError::NotApplicable {
                    kind: kind_name,
                    field,
                    value,
                });
            }
        }
        let fault = Fault {
            name: self.name.clone(),
            kind,
            severity: self.severity,
            onset_secs: self.onset_s.max(earliest_secs),
        };
        if fault.name.is_empty() {
            // Checked under the kind's name; the real one comes with the model's list.
            Fault {
                name: kind_name.to_string(),
                ..fault.clone()
            }
            .validate(params)?;
        } else {
            fault.validate(params)?;
        }
        Ok(fault)
    }

    /// Every location and size field with its value as text, empty when unset (0 or "").
    fn location_and_sizes(&self) -> [(&'static str, String); 10] {
        let f = |v: f64| if v == 0.0 { String::new() } else { v.to_string() };
        let u = |v: u32| if v == 0 { String::new() } else { v.to_string() };
        [
            ("gear", self.gear.clone()),
            ("mesh", self.mesh.clone()),
            ("planet", u(self.planet)),
            ("tooth", u(self.tooth)),
            ("depth_m", f(self.depth_m)),
            ("length_fraction", f(self.length_fraction)),
            ("clearance_m", f(self.clearance_m)),
            ("tangential_m", f(self.tangential_m)),
            ("radial_m", f(self.radial_m)),
            ("gap_m", f(self.gap_m)),
        ]
    }

    /// The message of a model fault (fields that do not apply are 0 or empty).
    pub fn from_model(f: &Fault) -> Self {
        let mut m = FaultMsg {
            name: f.name.clone(),
            severity: f.severity,
            onset_s: f.onset_secs,
            ..Default::default()
        };
        let gear = |m: &mut FaultMsg, g: &GearRef| {
            let (name, planet) = match g {
                GearRef::Sun => ("sun", 0),
                GearRef::Planet(j) => ("planet", *j as u32),
                GearRef::Ring => ("ring", 0),
            };
            m.gear = name.into();
            m.planet = planet;
        };
        match &f.kind {
            FaultKind::Crack { gear: g, tooth } => {
                m.kind = "crack".into();
                gear(&mut m, g);
                m.tooth = *tooth as u32;
            }
            FaultKind::Spall {
                gear: g,
                tooth,
                depth_m,
                length_fraction,
            } => {
                m.kind = "spall".into();
                gear(&mut m, g);
                m.tooth = *tooth as u32;
                m.depth_m = *depth_m;
                m.length_fraction = *length_fraction;
            }
            FaultKind::PlanetBearingWear { planet, clearance_m } => {
                m.kind = "planet_bearing_wear".into();
                m.planet = *planet as u32;
                m.clearance_m = *clearance_m;
            }
            FaultKind::CarrierRingClearance { clearance_m } => {
                m.kind = "carrier_ring_clearance".into();
                m.clearance_m = *clearance_m;
            }
            FaultKind::PinError {
                planet,
                tangential_m,
                radial_m,
            } => {
                m.kind = "pin_error".into();
                m.planet = *planet as u32;
                m.tangential_m = *tangential_m;
                m.radial_m = *radial_m;
            }
            FaultKind::RadialGap { mesh, gap_m } => {
                m.kind = "radial_gap".into();
                let (g, j) = match mesh {
                    MeshRef::Sun(j) => ("sun", *j),
                    MeshRef::Ring(j) => ("ring", *j),
                };
                m.mesh = g.into();
                m.planet = j as u32;
                m.gap_m = *gap_m;
            }
        }
        m
    }
}

/// `faults` with `fault` added, as the model is to take it: an onset at or
/// before `now_secs` becomes `now_secs` (the fault starts at the next tick),
/// an empty name becomes `<kind>_<k>` (the smallest k >= 1 not in use); a
/// name already in use is refused. Returns the new set and the fault as added.
pub fn with_injected(faults: &[Fault], mut fault: Fault, now_secs: f64) -> Result<(Vec<Fault>, Fault), String> {
    if !fault.onset_secs.is_finite() {
        return Err(format!("`onset_s` is {}, not a finite number", fault.onset_secs));
    }
    if fault.onset_secs <= now_secs {
        fault.onset_secs = now_secs;
    }
    let taken = |n: &str| faults.iter().any(|f| f.name == n);
    if fault.name.is_empty() {
        let kind = fault.kind.name();
        fault.name = (1..)
            .map(|k| format!("{kind}_{k}"))
            .find(|n| !taken(n))
            .expect("a free name");
    } else if taken(&fault.name) {
        return Err(format!(
            "a fault named `{}` is already in the model (clear_faults it first, or pick another name)",
            fault.name
        ));
    }
    let mut all = faults.to_vec();
    all.push(fault.clone());
    Ok((all, fault))
}

/// `faults` without those named (all of them if `names` is empty); an
/// unknown name refuses the whole request. Returns the rest and the names removed.
pub fn without(faults: &[Fault], names: &[String]) -> Result<(Vec<Fault>, Vec<String>), String> {
    if let Some(n) = names.iter().find(|n| !faults.iter().any(|f| &f.name == *n)) {
        let known: Vec<&str> = faults.iter().map(|f| f.name.as_str()).collect();
        return Err(format!(
            "no fault named `{n}` in the model (it has: {})",
            known.join(", ")
        ));
    }
    let (gone, kept): (Vec<Fault>, Vec<Fault>) = faults
        .iter()
        .cloned()
        .partition(|f| names.is_empty() || names.contains(&f.name));
    Ok((kept, gone.into_iter().map(|f| f.name).collect()))
}

macro_rules! message {
    ($t:ty, $name:literal, $ex:expr) => {
        impl Message for $t {
            const TYPE_NAME: &'static str = $name;
            fn example() -> Self {
                $ex
            }
        }
        impl ros2_client::Message for $t {}
    };
}

message!(
    FaultMsg,
    "gearbox_msgs/msg/Fault",
    FaultMsg {
        name: "crack_1".into(),
        kind: "crack".into(),
        gear: "sun".into(),
        ..Default::default()
    }
);
message!(
    FaultState,
    "gearbox_msgs/msg/FaultState",
    FaultState {
        header: Header::at(1.5, ""),
        faults: vec![FaultMsg::example()],
    }
);
message!(
    MeshTeethMsg,
    "gearbox_msgs/msg/MeshTeeth",
    MeshTeethMsg {
        mesh: MeshTeethMsg::RING_PLANET,
        planet: 1,
        gear_tooth: vec![3],
        planet_tooth: vec![7],
    }
);
message!(
    ToothContactsMsg,
    "gearbox_msgs/msg/ToothContacts",
    ToothContactsMsg {
        header: Header::at(1.5, "carrier"),
        meshes: vec![MeshTeethMsg::example()],
    }
);

/// Service parts, for the field check against the `.srv` definitions.
impl ros2_client::Message for InjectFaultRequest {}
impl ros2_client::Message for InjectFaultResponse {}
impl ros2_client::Message for ClearFaultsRequest {}
impl ros2_client::Message for ClearFaultsResponse {}
