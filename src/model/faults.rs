//! Faults of the gear set: what they are ([`Fault`]), what makes one valid
//! for a given gearbox ([`FaultError`]), and the tooth-index kinematics that
//! say which teeth are in contact at each mesh (ground truth for condition
//! monitoring, and what the tooth faults act through).
//!
//! Conventions (docs/MODEL.md, "Faults"):
//! - Mesh `e`: `2 j` is the sun mesh of planet `j`, `2 j + 1` its ring mesh.
//! - Tooth pair `k` of a mesh is in contact over mesh cycles
//!   `[phase + k, phase + k + c)` (`c` the contact ratio, `phase` the mesh's
//!   `phase_cycles`); pair `k = 0` is the first to enter after `t = 0`.
//! - Sun tooth 0 (ring tooth 0) is the tooth of pair 0 of planet 0's sun
//!   (ring) mesh. The index counts teeth in the order they enter a given
//!   mesh: it advances with the sun's rotation relative to the carrier
//!   (for the ring: the ring's, i.e. against the carrier's rotation).
//! - Planet tooth 0 of planet `j` is the planet tooth of pair 0 of its sun
//!   mesh; the index advances with the planet's spin. The same tooth meets
//!   the ring half a planet revolution (`Z_p / 2` tooth pitches) later,
//!   rounded to the nearest tooth.

use super::elements::Elements;
use super::params::GearboxParams;
use serde::Serialize;
use std::fmt;
use thiserror::Error;

/// A gear, for tooth faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GearRef {
    Sun,
    /// Planet `j`, 0-based.
    Planet(usize),
    Ring,
}

impl fmt::Display for GearRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GearRef::Sun => f.write_str("sun"),
            GearRef::Planet(j) => write!(f, "planet {j}"),
            GearRef::Ring => f.write_str("ring"),
        }
    }
}

/// A tooth mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshRef {
    /// The sun-planet mesh of planet `j` (0-based).
    Sun(usize),
    /// The ring-planet mesh of planet `j` (0-based).
    Ring(usize),
}

impl MeshRef {
    pub fn planet(self) -> usize {
        match self {
            MeshRef::Sun(j) | MeshRef::Ring(j) => j,
        }
    }
    /// Index into the model's meshes (`2 j` sun, `2 j + 1` ring).
    pub fn index(self) -> usize {
        match self {
            MeshRef::Sun(j) => 2 * j,
            MeshRef::Ring(j) => 2 * j + 1,
        }
    }
    /// The mesh of index `e`.
    pub fn from_index(e: usize) -> Self {
        if e.is_multiple_of(2) {
            MeshRef::Sun(e / 2)
        } else {
            MeshRef::Ring(e / 2)
        }
    }
}

impl fmt::Display for MeshRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshRef::Sun(j) => write!(f, "sun mesh of planet {j}"),
            MeshRef::Ring(j) => write!(f, "ring mesh of planet {j}"),
        }
    }
}

/// What is wrong, with its physical size (SI).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FaultKind {
    /// Root crack: every tooth pair this tooth is part of loses `severity`
    /// of its stiffness while in contact.
    Crack { gear: GearRef, tooth: usize },
    /// Spall: the crack's stiffness loss, plus a profile loss of `depth_m`
    /// (a deflection offset) over the middle `length_fraction` of the
    /// tooth's contact interval. On a planet tooth: the flank that meets the sun.
    Spall {
        gear: GearRef,
        tooth: usize,
        depth_m: f64,
        length_fraction: f64,
    },
    /// Planet `planet`'s bearing has radial clearance `clearance_m` (after wear).
    PlanetBearingWear { planet: usize, clearance_m: f64 },
    /// The carrier-ring bearing has radial clearance `clearance_m`.
    CarrierRingClearance { clearance_m: f64 },
    /// Planet `planet`'s pin sits off its nominal place in the carrier:
    /// `tangential_m` along the carrier rotation, `radial_m` outwards.
    PinError {
        planet: usize,
        tangential_m: f64,
        radial_m: f64,
    },
    /// The tooth radial gap of one mesh becomes `gap_m` (wedging threshold).
    RadialGap { mesh: MeshRef, gap_m: f64 },
}

impl FaultKind {
    /// The config spelling of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::Crack { .. } => "crack",
            FaultKind::Spall { .. } => "spall",
            FaultKind::PlanetBearingWear { .. } => "planet_bearing_wear",
            FaultKind::CarrierRingClearance { .. } => "carrier_ring_clearance",
            FaultKind::PinError { .. } => "pin_error",
            FaultKind::RadialGap { .. } => "radial_gap",
        }
    }
    /// Every kind's config spelling.
    pub const NAMES: [&'static str; 6] = [
        "crack",
        "spall",
        "planet_bearing_wear",
        "carrier_ring_clearance",
        "pin_error",
        "radial_gap",
    ];
    /// Crack and spall act through the mesh stiffness wave; the others
    /// change elements at their onset.
    pub fn is_tooth_fault(&self) -> bool {
        matches!(self, FaultKind::Crack { .. } | FaultKind::Spall { .. })
    }
}

/// One fault: a kind with its size, a severity and an onset time.
///
/// `severity` in `[0, 1)`: for crack and spall, the fractional stiffness
/// loss of every tooth pair the tooth is part of; for the distributed kinds,
/// a label a detector is scored against (the physical size is in the kind).
/// Several distributed faults on the same element (e.g. planet 1's bearing
/// wear at growing clearances and onsets) apply in onset order: the latest
/// one that has begun sets the element.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    pub name: String,
    pub kind: FaultKind,
    pub severity: f64,
    /// Simulation time at which it takes effect (s), >= 0.
    pub onset_secs: f64,
}

/// A fault that does not fit the gearbox; nothing was changed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FaultError {
    #[error("fault `{name}`: unknown kind `{kind}` (expected one of {})", FaultKind::NAMES.join(", "))]
    UnknownKind { name: String, kind: String },
    #[error("a fault needs a non-empty name")]
    EmptyName,
    #[error("fault `{name}` is given twice")]
    DuplicateName { name: String },
    #[error("fault `{name}`: tooth {tooth} of the {gear} does not exist (it has {teeth} teeth, numbered from 0)")]
    ToothOutOfRange {
        name: String,
        gear: GearRef,
        tooth: usize,
        teeth: u32,
    },
    #[error("fault `{name}`: planet {planet} does not exist (the gearbox has {planets}, numbered from 0)")]
    PlanetOutOfRange {
        name: String,
        planet: usize,
        planets: usize,
    },
    #[error("fault `{name}`: severity {severity} must be in [0, 1)")]
    SeverityOutOfRange { name: String, severity: f64 },
    #[error("fault `{name}`: {field} = {value} must be a finite number")]
    NonFinite {
        name: String,
        field: &'static str,
        value: f64,
    },
    #[error("fault `{name}`: {field} = {value_m} m must be >= 0")]
    NegativeLength {
        name: String,
        field: &'static str,
        value_m: f64,
    },
    #[error("fault `{name}`: onset {onset_secs} s must be >= 0")]
    NegativeOnset { name: String, onset_secs: f64 },
    #[error("fault `{name}`: length_fraction {value} must be in (0, 1]")]
    LengthFractionOutOfRange { name: String, value: f64 },
    #[error("fault `{name}`: the {bearing} bearing has zero stiffness (there is no such bearing)")]
    NoBearing { name: String, bearing: &'static str },
    #[error(
        "fault `{name}`: tooth faults need the rectangular mesh stiffness (mesh_stiffness.variation = rectangular)"
    )]
    NeedsStiffnessWave { name: String },
    #[error(
        "the tooth faults give the {mesh} {levels} distinct stiffness levels; at most {max} are supported (fewer faults on the gears of this mesh)"
    )]
    TooManyStiffnessLevels { mesh: MeshRef, levels: usize, max: usize },
}

impl FaultError {
    /// The fault field (config spelling) the error is about, if one.
    pub fn field(&self) -> Option<&'static str> {
        Some(match self {
            FaultError::UnknownKind { .. } => "kind",
            FaultError::ToothOutOfRange { .. } => "tooth",
            FaultError::PlanetOutOfRange { .. } => "planet",
            FaultError::SeverityOutOfRange { .. } => "severity",
            FaultError::NonFinite { field, .. } | FaultError::NegativeLength { field, .. } => field,
            FaultError::NegativeOnset { .. } => "onset_s",
            FaultError::LengthFractionOutOfRange { .. } => "length_fraction",
            FaultError::NoBearing { .. } | FaultError::NeedsStiffnessWave { .. } => "kind",
            FaultError::EmptyName | FaultError::DuplicateName { .. } | FaultError::TooManyStiffnessLevels { .. } => {
                return None
            }
        })
    }
}

impl Fault {
    /// Checks every constraint against `params`; the first violation.
    pub fn validate(&self, params: &GearboxParams) -> Result<(), FaultError> {
        let name = || self.name.clone();
        if self.name.is_empty() {
            return Err(FaultError::EmptyName);
        }
        let finite = |field: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(FaultError::NonFinite {
                    name: name(),
                    field,
                    value,
                })
            }
        };
        let length = |field: &'static str, value_m: f64| {
            finite(field, value_m)?;
            if value_m < 0.0 {
                return Err(FaultError::NegativeLength {
                    name: name(),
                    field,
                    value_m,
                });
            }
            Ok(())
        };
        let planets = params.planet_count();
        let planet = |planet: usize| {
            if planet >= planets {
                return Err(FaultError::PlanetOutOfRange {
                    name: name(),
                    planet,
                    planets,
                });
            }
            Ok(())
        };
        finite("severity", self.severity)?;
        if !(0.0..1.0).contains(&self.severity) {
            return Err(FaultError::SeverityOutOfRange {
                name: name(),
                severity: self.severity,
            });
        }
        finite("onset_s", self.onset_secs)?;
        if self.onset_secs < 0.0 {
            return Err(FaultError::NegativeOnset {
                name: name(),
                onset_secs: self.onset_secs,
            });
        }
        match self.kind {
            FaultKind::Crack { gear, tooth } | FaultKind::Spall { gear, tooth, .. } => {
                let teeth = match gear {
                    GearRef::Sun => params.geometry.sun_teeth,
                    GearRef::Planet(j) => {
                        planet(j)?;
                        params.geometry.planet_teeth
                    }
                    GearRef::Ring => params.geometry.ring_teeth,
                };
                if tooth >= teeth as usize {
                    return Err(FaultError::ToothOutOfRange {
                        name: name(),
                        gear,
                        tooth,
                        teeth,
                    });
                }
                if let FaultKind::Spall {
                    depth_m,
                    length_fraction,
                    ..
                } = self.kind
                {
                    length("depth_m", depth_m)?;
                    finite("length_fraction", length_fraction)?;
                    if !(length_fraction > 0.0 && length_fraction <= 1.0) {
                        return Err(FaultError::LengthFractionOutOfRange {
                            name: name(),
                            value: length_fraction,
                        });
                    }
                }
                if params.stiffness_variation != super::StiffnessVariation::Rectangular {
                    return Err(FaultError::NeedsStiffnessWave { name: name() });
                }
            }
            FaultKind::PlanetBearingWear { planet: j, clearance_m } => {
                planet(j)?;
                length("clearance_m", clearance_m)?;
            }
            FaultKind::CarrierRingClearance { clearance_m } => {
                length("clearance_m", clearance_m)?;
                if params.carrier_ring_bearing.stiffness_n_per_m == 0.0 {
                    return Err(FaultError::NoBearing {
                        name: name(),
                        bearing: "carrier-ring",
                    });
                }
            }
            FaultKind::PinError {
                planet: j,
                tangential_m,
                radial_m,
            } => {
                planet(j)?;
                finite("tangential_m", tangential_m)?;
                finite("radial_m", radial_m)?;
            }
            FaultKind::RadialGap { mesh, gap_m } => {
                planet(mesh.planet())?;
                length("gap_m", gap_m)?;
            }
        }
        Ok(())
    }

    /// Does this fault change anything? (A crack of severity 0 does not; it
    /// is then left out of the model entirely, so a run is bit-identical to
    /// the healthy one.)
    pub fn has_effect(&self) -> bool {
        match self.kind {
            FaultKind::Crack { .. } => self.severity > 0.0,
            FaultKind::Spall { depth_m, .. } => self.severity > 0.0 || depth_m > 0.0,
            _ => true,
        }
    }
}

/// Checks a whole fault list: each fault, and unique names.
pub fn validate_all(faults: &[Fault], params: &GearboxParams) -> Result<(), FaultError> {
    for (i, f) in faults.iter().enumerate() {
        f.validate(params)?;
        if faults[..i].iter().any(|g| g.name == f.name) {
            return Err(FaultError::DuplicateName { name: f.name.clone() });
        }
    }
    Ok(())
}

/// Checks that the tooth faults fit the regime key (the stiffness-level
/// count per mesh), as `GearboxModel::set_faults` would.
pub fn check_levels(faults: &[Fault], params: &GearboxParams) -> Result<(), FaultError> {
    if !faults.iter().any(|f| f.kind.is_tooth_fault()) {
        return Ok(());
    }
    let layout = super::Layout::new(params.planet_count());
    let elements = Elements::new(params, &layout);
    let teeth = MeshTeeth::for_model(params, &elements);
    ToothFaults::compile(faults, params, &elements, &teeth).map(|_| ())
}

/// One tooth pair in contact.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ToothPair {
    /// Pair index `k` (pairs enter one per mesh cycle; 0 is the first after t = 0).
    pub pair: i64,
    /// Tooth of the sun (sun mesh) or of the ring (ring mesh), 0-based.
    pub central_tooth: usize,
    /// Tooth of the planet, 0-based.
    pub planet_tooth: usize,
    /// Fraction of this pair's contact interval already elapsed, in [0, 1).
    pub progress: f64,
}

/// The tooth pairs in contact at one mesh at one instant (1 or 2),
/// the pair that entered first first.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ToothContacts {
    pub mesh: usize,
    pub count: usize,
    pub pairs: [ToothPair; 2],
}

impl ToothContacts {
    pub fn as_slice(&self) -> &[ToothPair] {
        &self.pairs[..self.count]
    }
    /// Is this central-gear (sun or ring) tooth in contact?
    pub fn has_central_tooth(&self, tooth: usize) -> bool {
        self.as_slice().iter().any(|p| p.central_tooth == tooth)
    }
    /// Is this planet tooth in contact?
    pub fn has_planet_tooth(&self, tooth: usize) -> bool {
        self.as_slice().iter().any(|p| p.planet_tooth == tooth)
    }
}

/// Tooth indices of one mesh: pair `k` has central tooth
/// `(k + central_offset) mod central_teeth` and planet tooth
/// `(k + planet_offset) mod planet_teeth`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshTeeth {
    pub central_teeth: u32,
    pub planet_teeth: u32,
    pub central_offset: i64,
    pub planet_offset: i64,
    /// Entry of pair 0, in mesh cycles (`phase_cycles` of the mesh).
    pub phase_cycles: f64,
    /// `c - 1`: the fraction of each mesh cycle with two pairs in contact.
    pub two_pair_fraction: f64,
}

impl MeshTeeth {
    /// Every mesh's tooth indexing, from the same phasing the elements use.
    pub fn for_model(p: &GearboxParams, elements: &Elements) -> Vec<MeshTeeth> {
        use std::f64::consts::TAU;
        let zs = p.geometry.sun_teeth as f64;
        let zr = p.geometry.ring_teeth as f64;
        let zp = p.geometry.planet_teeth;
        // Unwrapped lags, as in `Elements::new`; the whole part says how many
        // teeth the central gear has turned between planet 0 and planet j.
        let lag_s = |psi: f64| zs * psi / TAU;
        let lag_r = |psi: f64| -zr * psi / TAU + p.ring_sun_phase_offset_cycles;
        let psi0 = p.planet_angles_rad.first().copied().unwrap_or(0.0);
        let (s0, r0) = (lag_s(psi0).floor() as i64, lag_r(psi0).floor() as i64);
        let mut out = Vec::with_capacity(elements.meshes.len());
        for (j, &psi) in p.planet_angles_rad.iter().enumerate() {
            let sun = &elements.meshes[2 * j];
            let ring = &elements.meshes[2 * j + 1];
            out.push(MeshTeeth {
                central_teeth: p.geometry.sun_teeth,
                planet_teeth: zp,
                central_offset: s0 - lag_s(psi).floor() as i64,
                planet_offset: 0,
                phase_cycles: sun.phase_cycles,
                two_pair_fraction: sun.two_pair_fraction,
            });
            // The planet tooth entering the ring mesh at cycle phase_r + k
            // entered the sun mesh Z_p / 2 cycles earlier.
            let shift = (ring.phase_cycles - sun.phase_cycles - 0.5 * zp as f64).round() as i64;
            out.push(MeshTeeth {
                central_teeth: p.geometry.ring_teeth,
                planet_teeth: zp,
                central_offset: r0 - lag_r(psi).floor() as i64,
                planet_offset: shift,
                phase_cycles: ring.phase_cycles,
                two_pair_fraction: ring.two_pair_fraction,
            });
        }
        out
    }

    pub fn central_tooth(&self, pair: i64) -> usize {
        (pair + self.central_offset).rem_euclid(self.central_teeth as i64) as usize
    }
    pub fn planet_tooth(&self, pair: i64) -> usize {
        (pair + self.planet_offset).rem_euclid(self.planet_teeth as i64) as usize
    }

    fn tooth_pair(&self, pair: i64, progress_cycles: f64) -> ToothPair {
        ToothPair {
            pair,
            central_tooth: self.central_tooth(pair),
            planet_tooth: self.planet_tooth(pair),
            progress: progress_cycles / (1.0 + self.two_pair_fraction),
        }
    }

    /// The pairs in contact at mesh phase `mesh_cycles = f_m t`.
    pub fn contacts(&self, mesh: usize, mesh_cycles: f64) -> ToothContacts {
        let rel = mesh_cycles - self.phase_cycles;
        let base = rel.floor();
        let f = rel - base;
        let k = base as i64;
        let mut out = ToothContacts {
            mesh,
            count: 1,
            pairs: [self.tooth_pair(k, f), ToothPair::default()],
        };
        // Same test as the stiffness wave: two pairs for the first c - 1.
        if f < self.two_pair_fraction {
            out.pairs = [self.tooth_pair(k - 1, f + 1.0), out.pairs[0]];
            out.count = 2;
        }
        out
    }
}

/// The spall window of a pair's contact interval, as fractions of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpallWindow {
    pub depth_m: f64,
    pub lo: f64,
    pub hi: f64,
}

/// A tooth fault as one mesh sees it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PairFault {
    pub onset_secs: f64,
    pub central_tooth: Option<usize>,
    pub planet_tooth: Option<usize>,
    /// `1 - severity`: what is left of the pair's stiffness.
    pub keep: f64,
    pub spall: Option<SpallWindow>,
}

impl PairFault {
    fn matches(&self, p: &ToothPair) -> bool {
        self.central_tooth == Some(p.central_tooth) || self.planet_tooth == Some(p.planet_tooth)
    }
    /// Tooth index residue and period of the pairs it acts on.
    fn residue(&self, teeth: &MeshTeeth) -> (i64, i64) {
        match (self.central_tooth, self.planet_tooth) {
            (Some(i), _) => {
                let z = teeth.central_teeth as i64;
                ((i as i64 - teeth.central_offset).rem_euclid(z), z)
            }
            (_, Some(i)) => {
                let z = teeth.planet_teeth as i64;
                ((i as i64 - teeth.planet_offset).rem_euclid(z), z)
            }
            _ => (0, 1),
        }
    }
}

/// Drive levels one mesh can take, at most this many (4 key bits).
pub(crate) const MAX_LEVELS: usize = 16;

/// The tooth faults of one mesh, and every drive level they can produce
/// (index 0 and 1: the healthy one- and two-pair levels).
#[derive(Debug, Clone, Default)]
pub(crate) struct MeshFaults {
    pub faults: Vec<PairFault>,
    pub levels: Vec<super::elements::Drive>,
    /// Some fault is a spall: the drive law may have two terms.
    pub has_spall: bool,
}

/// Tooth faults compiled per mesh.
#[derive(Debug, Clone, Default)]
pub(crate) struct ToothFaults {
    pub meshes: Vec<MeshFaults>,
}

impl ToothFaults {
    /// Which mesh each tooth fault acts at, and the levels it produces.
    pub fn compile(
        faults: &[Fault],
        params: &GearboxParams,
        elements: &Elements,
        teeth: &[MeshTeeth],
    ) -> Result<Self, FaultError> {
        use super::elements::{Drive, Gear};
        let mut meshes: Vec<MeshFaults> = elements
            .meshes
            .iter()
            .map(|m| MeshFaults {
                faults: Vec::new(),
                levels: match params.stiffness_variation {
                    super::StiffnessVariation::Rectangular => {
                        vec![Drive::healthy(m.k_one_pair), Drive::healthy(m.k_two_pair)]
                    }
                    super::StiffnessVariation::Constant => vec![Drive::healthy(m.mean_stiffness_n_per_m)],
                },
                has_spall: false,
            })
            .collect();
        for f in faults.iter().filter(|f| f.kind.is_tooth_fault() && f.has_effect()) {
            let (gear, tooth, spall) = match f.kind {
                FaultKind::Crack { gear, tooth } => (gear, tooth, None),
                FaultKind::Spall {
                    gear,
                    tooth,
                    depth_m,
                    length_fraction,
                } => (
                    gear,
                    tooth,
                    Some(SpallWindow {
                        depth_m,
                        lo: 0.5 * (1.0 - length_fraction),
                        hi: 0.5 * (1.0 + length_fraction),
                    }),
                ),
                _ => unreachable!("filtered to tooth faults"),
            };
            for (e, m) in elements.meshes.iter().enumerate() {
                let (central, planet) = match (gear, m.gear) {
                    (GearRef::Sun, Gear::Sun) | (GearRef::Ring, Gear::Ring) => (Some(tooth), None),
                    // A crack weakens the whole planet tooth (both meshes);
                    // a spall is on the flank that meets the sun.
                    (GearRef::Planet(j), g) if j == m.planet && (g == Gear::Sun || spall.is_none()) => {
                        (None, Some(tooth))
                    }
                    _ => continue,
                };
                meshes[e].has_spall |= spall.is_some();
                meshes[e].faults.push(PairFault {
                    onset_secs: f.onset_secs,
                    central_tooth: central,
                    planet_tooth: planet,
                    keep: 1.0 - f.severity,
                    spall,
                });
            }
        }
        let mut out = ToothFaults { meshes };
        if params.stiffness_variation == super::StiffnessVariation::Rectangular {
            for (e, (mesh, mt)) in elements.meshes.iter().zip(teeth).enumerate() {
                out.enumerate_levels(e, mesh, mt)?;
            }
        }
        Ok(out)
    }

    /// Every drive law mesh `e` can take: each onset epoch, each pair of one
    /// hunting period, each stretch between switches of a mesh cycle.
    fn enumerate_levels(
        &mut self,
        e: usize,
        mesh: &super::elements::ToothMesh,
        teeth: &MeshTeeth,
    ) -> Result<(), FaultError> {
        if self.meshes[e].faults.is_empty() {
            return Ok(());
        }
        let c = 1.0 + mesh.two_pair_fraction;
        let mut edges = vec![0.0, mesh.two_pair_fraction, 1.0];
        for f in &self.meshes[e].faults {
            if let Some(w) = f.spall {
                for p in [w.lo, w.hi] {
                    // The new pair at progress p, and the old one.
                    edges.extend([p * c, p * c - 1.0]);
                }
            }
        }
        edges.retain(|&x| (0.0..=1.0).contains(&x));
        edges.sort_by(f64::total_cmp);
        edges.dedup();
        let mut epochs: Vec<f64> = self.meshes[e].faults.iter().map(|f| f.onset_secs).collect();
        epochs.sort_by(f64::total_cmp);
        epochs.dedup();
        let period = lcm(teeth.central_teeth as i64, teeth.planet_teeth as i64);
        let mut levels = self.meshes[e].levels.clone();
        for &t in &epochs {
            for k in 0..period {
                for w in edges.windows(2) {
                    if w[1] - w[0] < 1e-12 {
                        continue;
                    }
                    let s = teeth.phase_cycles + k as f64 + 0.5 * (w[0] + w[1]);
                    let level = mesh.stiffness_at(s);
                    let d = self.drive_at(e, level, teeth, t, s);
                    if !levels.iter().any(|l| l.same(&d)) {
                        levels.push(d);
                    }
                }
            }
        }
        if levels.len() > MAX_LEVELS {
            return Err(FaultError::TooManyStiffnessLevels {
                mesh: MeshRef::from_index(e),
                levels: levels.len(),
                max: MAX_LEVELS,
            });
        }
        self.meshes[e].levels = levels;
        Ok(())
    }

    /// The drive law of mesh `e` at time `t` and mesh phase `s`, given the
    /// healthy wave's level there. Healthy pairs keep the level exactly.
    pub fn drive_at(&self, e: usize, level: f64, teeth: &MeshTeeth, t: f64, s: f64) -> super::elements::Drive {
        use super::elements::Drive;
        let Some(mf) = self.meshes.get(e).filter(|m| !m.faults.is_empty()) else {
            return Drive::healthy(level);
        };
        let contacts = teeth.contacts(e, s);
        let mut parts = [(1.0f64, 0.0f64); 2];
        let mut any = false;
        for (i, p) in contacts.as_slice().iter().enumerate() {
            let (mut keep, mut depth) = (1.0, 0.0f64);
            for f in mf.faults.iter().filter(|f| f.onset_secs <= t && f.matches(p)) {
                keep *= f.keep;
                if let Some(w) = f.spall {
                    if p.progress >= w.lo && p.progress < w.hi {
                        depth = depth.max(w.depth_m);
                    }
                }
            }
            parts[i] = (keep, depth);
            any |= keep != 1.0 || depth != 0.0;
        }
        if !any {
            return Drive::healthy(level);
        }
        // Each pair in contact carries an equal share of the level.
        let share = if contacts.count == 2 { 0.5 } else { 1.0 };
        let mut plain = 0.0;
        let mut offset: [(f64, f64); 2] = [(0.0, 0.0); 2];
        let mut n_off = 0;
        for &(keep, depth) in &parts[..contacts.count] {
            let k = level * share * keep;
            if depth == 0.0 {
                plain += k;
            } else {
                offset[n_off] = (k, depth);
                n_off += 1;
            }
        }
        match n_off {
            0 => Drive::healthy(plain),
            1 if plain == 0.0 => Drive {
                k_n_per_m: offset[0].0,
                offset_m: offset[0].1,
                k2_n_per_m: 0.0,
                offset2_m: 0.0,
            },
            1 => Drive {
                k_n_per_m: plain,
                offset_m: 0.0,
                k2_n_per_m: offset[0].0,
                offset2_m: offset[0].1,
            },
            _ => {
                if offset[1].1 < offset[0].1 {
                    offset.swap(0, 1);
                }
                Drive {
                    k_n_per_m: offset[0].0,
                    offset_m: offset[0].1,
                    k2_n_per_m: offset[1].0,
                    offset2_m: offset[1].1,
                }
            }
        }
    }

    /// First instant strictly after `t` where a tooth fault switches the
    /// drive law that the healthy wave does not: spall window edges and
    /// onsets (s). Entry and exit of a cracked pair are wave switches.
    pub fn next_switch_secs(&self, t: f64, mesh_frequency_hz: f64, teeth: &[MeshTeeth]) -> f64 {
        const EPS: f64 = 1e-9;
        let s = mesh_frequency_hz * t;
        let mut best = f64::INFINITY;
        for (mf, mt) in self.meshes.iter().zip(teeth) {
            let c = 1.0 + mt.two_pair_fraction;
            let rel = s - mt.phase_cycles;
            for f in &mf.faults {
                if f.onset_secs > t {
                    best = best.min(f.onset_secs);
                }
                let Some(w) = f.spall else { continue };
                let (r, z) = f.residue(mt);
                for o in [w.lo * c, w.hi * c] {
                    // Smallest pair k = r (mod z) with k + o > rel + EPS.
                    let k_min = (rel + EPS - o).floor() as i64 + 1;
                    let k = k_min + (r - k_min).rem_euclid(z);
                    best = best.min((mt.phase_cycles + k as f64 + o) / mesh_frequency_hz);
                }
            }
        }
        best
    }
}

fn lcm(a: i64, b: i64) -> i64 {
    fn gcd(a: i64, b: i64) -> i64 {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }
    a / gcd(a, b) * b
}
