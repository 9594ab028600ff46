//! Bags to Parquet tables for analysis (pandas, polars, pyarrow): one table
//! per rate, units in the column names (docs/DATASETS.md, "Export").
//!
//! - `ticks.parquet`: one row per recorded tick, the telemetry topics
//!   (`tooth_forces`, `bearing_loads`, `mesh_states`, `state`) joined on
//!   their header stamp, plus the applied carrier torque.
//!   The tooth pairs in contact (`tooth_contacts`) and the fault labels
//!   (from the recorded `faults` topic) are columns of it too.
//! - `vibration.parquet`: one row per ring-accelerometer sample at its exact
//!   time (batch start + i / sample rate).
//! - `accelerometers.parquet`, `tacho.parquet`, `tacho_pulses.parquet`
//!   ([`sensors`]) and `faults.parquet` ([`faults`]).
//!
//! Every file's footer holds the bag's configuration JSON, program version
//! and seed. A new topic is one more [`Table`] in [`tables`].

mod faults;
mod sensors;

pub use faults::FaultTimeline;

use crate::columnar::{Cell, Column, Kind, TableError, TableWriter};
use crate::record::read::OnDamage;
use crate::record::{decode_cdr, RecordError};
use crate::ros::faults::{FaultState, ToothContactsMsg};
use crate::ros::wire::{BearingLoads, Float64, GearboxState, MeshStates, Message, ToothForces, Vibration};
use mcap::records::Record;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the export area.
#[derive(Debug, Error)]
pub enum ExportError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error("cannot create {path}")]
    CreateDir { path: PathBuf, source: std::io::Error },
    #[error("{path}: message {index} on {topic} does not decode as {type_name}")]
    Decode {
        path: PathBuf,
        topic: String,
        type_name: String,
        index: u64,
        source: cdr_encoding::Error,
    },
    #[error("{bag}: no topic to export (it has: {found})")]
    Nothing { bag: PathBuf, found: String },
}

/// What the bag says about itself, for every table's footer.
#[derive(Debug, Default, Clone)]
pub struct BagContext {
    pub config_json: Option<String>,
    pub program_version: Option<String>,
    pub seed: Option<String>,
    /// `model.carrier_torque_n_m` of the configuration; `None` when a
    /// recorded scenario drives the torque (its timeline is not a topic).
    pub carrier_torque_n_m: Option<f64>,
    /// The YAML of the scenario the run played, if one.
    pub scenario_yaml: Option<String>,
    /// Every message of the `faults` topic, for the per-tick labels.
    pub faults: FaultTimeline,
}

impl BagContext {
    fn footer(&self, bag: &Path) -> Vec<(String, String)> {
        let mut m = vec![("gearbox_sim.bag".to_string(), bag.display().to_string())];
        for (k, v) in [
            ("gearbox_sim.config_json", &self.config_json),
            ("gearbox_sim.version", &self.program_version),
            ("gearbox_sim.seed", &self.seed),
            ("gearbox_sim.scenario_yaml", &self.scenario_yaml),
        ] {
            if let Some(v) = v {
                m.push((k.to_string(), v.clone()));
            }
        }
        m
    }
}

/// One output table, fed the messages of the topics it takes (a topic may
/// feed several tables).
pub trait Table {
    /// File stem: `<out>/<name>.parquet`.
    fn name(&self) -> &'static str;
    /// Whether the messages of this topic go to this table.
    fn takes(&self, topic: &str, type_name: &str) -> bool;
    /// One message (CDR payload) at `time_ns`, in recording order.
    fn message(&mut self, out: &mut Sink, type_name: &str, time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed>;
    /// Writes what is still buffered.
    fn end(&mut self, _out: &mut Sink) -> Result<(), ExportError> {
        Ok(())
    }
}

/// A payload that did not decode (the caller adds where it was).
pub struct DecodeFailed(cdr_encoding::Error);

impl From<cdr_encoding::Error> for DecodeFailed {
    fn from(e: cdr_encoding::Error) -> Self {
        DecodeFailed(e)
    }
}

/// The Parquet file of one table, opened when its first row's columns are known.
pub struct Sink {
    path: PathBuf,
    footer: Vec<(String, String)>,
    writer: Option<TableWriter>,
    rows: u64,
    error: Option<TableError>,
}

impl Sink {
    /// Appends one row: the columns are fixed by the first row (by name);
    /// a later row lacking one gets a null there.
    fn row(&mut self, cells: &[(String, Kind, Option<Cell>)]) {
        if self.error.is_some() {
            return;
        }
        if self.writer.is_none() {
            let columns = cells.iter().map(|(n, k, _)| Column::new(n, *k)).collect();
            match TableWriter::create(&self.path, columns, self.footer.clone()) {
                Ok(w) => self.writer = Some(w),
                Err(e) => {
                    self.error = Some(e);
                    return;
                }
            }
        }
        let w = self.writer.as_mut().expect("created above");
        let same = cells.len() == w.columns.len() && cells.iter().zip(&w.columns).all(|(c, col)| c.0 == col.name);
        if same {
            for ((_, _, c), col) in cells.iter().zip(&mut w.columns) {
                col.push(c.clone());
            }
        } else {
            let by_name: BTreeMap<&str, &Option<Cell>> = cells.iter().map(|(n, _, c)| (n.as_str(), c)).collect();
            for col in &mut w.columns {
                col.push(by_name.get(col.name.as_str()).and_then(|c| (*c).clone()));
            }
        }
        self.rows += 1;
        if let Err(e) = w.maybe_flush() {
            self.error = Some(e);
        }
    }

    /// Adds a footer entry, if the file is not open yet and has none of that key.
    fn footer_once(&mut self, key: &str, value: impl FnOnce() -> String) {
        if self.writer.is_none() && !self.footer.iter().any(|(k, _)| k == key) {
            self.footer.push((key.into(), value()));
        }
    }

    /// Opens the file with these columns if no row did: a table whose topic
    /// is in the bag exists even without rows.
    fn ensure(&mut self, columns: &[(&str, Kind)]) {
        if self.writer.is_none() && self.error.is_none() {
            let columns = columns.iter().map(|(n, k)| Column::new(*n, *k)).collect();
            match TableWriter::create(&self.path, columns, self.footer.clone()) {
                Ok(w) => self.writer = Some(w),
                Err(e) => self.error = Some(e),
            }
        }
    }

    fn finish(self) -> Result<Option<(PathBuf, u64)>, TableError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        match self.writer {
            Some(w) => Ok(Some((w.finish()?, self.rows))),
            None => Ok(None),
        }
    }
}

/// The tables of an export. A new topic type: a `Table` here.
pub fn tables(ctx: &BagContext) -> Vec<Box<dyn Table>> {
    vec![
        Box::new(Ticks::new(ctx.carrier_torque_n_m, ctx.faults.clone())),
        Box::new(VibrationTable),
        Box::new(sensors::AccelerometersTable),
        Box::new(sensors::TachoTable),
        Box::<sensors::TachoPulsesTable>::default(),
        Box::<faults::FaultsTable>::default(),
    ]
}

/// What [`export_parquet`] wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExportReport {
    /// Each file and its rows.
    pub files: Vec<(PathBuf, u64)>,
    /// Topics without a table, with their types.
    pub skipped: BTreeMap<String, String>,
    /// A recorded scenario set the torque: `ticks` has no `carrier_torque_n_m`.
    pub torque_from_scenario: bool,
    /// Damaged regions skipped, per file (their messages are not exported).
    pub damaged: Vec<(PathBuf, crate::record::Damage)>,
}

/// Exports the bag in `bag` into `<out>/*.parquet`.
pub fn export_parquet(bag: &Path, out: &Path) -> Result<ExportReport, ExportError> {
    let files = crate::record::bag_files(bag)?;
    let ctx = context(&files)?;
    std::fs::create_dir_all(out).map_err(|source| ExportError::CreateDir {
        path: out.into(),
        source,
    })?;
    let mut tables = tables(&ctx);
    let mut sinks: Vec<Sink> = tables
        .iter()
        .map(|t| Sink {
            path: out.join(format!("{}.parquet", t.name())),
            footer: ctx.footer(bag),
            writer: None,
            rows: 0,
            error: None,
        })
        .collect();
    let mut skipped = BTreeMap::new();
    let mut found = Vec::new();
    let mut failure = None;
    let mut damaged = Vec::new();
    for path in &files {
        let buf = crate::record::read::read(path)?;
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        // Channel id -> (topic, type, tables, messages so far).
        let mut chans: BTreeMap<u16, (String, String, Vec<usize>, u64)> = BTreeMap::new();
        let end = crate::record::read::scan(path, &buf, OnDamage::Skip, |rec| {
            match rec {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let ty = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    let takers: Vec<usize> = (0..tables.len()).filter(|&t| tables[t].takes(&c.topic, &ty)).collect();
                    if takers.is_empty() {
                        skipped.insert(c.topic.clone(), ty.clone());
                    }
                    found.push(format!("{} ({ty})", c.topic));
                    chans.insert(c.id, (c.topic, ty, takers, 0));
                }
                Record::Message { header, data } => {
                    let Some((topic, ty, takers, count)) = chans.get_mut(&header.channel_id) else {
                        return Ok(());
                    };
                    *count += 1;
                    let failed = takers
                        .iter()
                        .find_map(|&t| tables[t].message(&mut sinks[t], ty, header.log_time, &data).err());
                    if let Some(DecodeFailed(source)) = failed {
                        failure = Some(ExportError::Decode {
                            path: path.clone(),
                            topic: topic.clone(),
                            type_name: ty.clone(),
                            index: *count - 1,
                            source,
                        });
                        return Err(RecordError::NotABag {
                            path: path.clone(),
                            reason: "export failed".into(),
                        });
                    }
                }
                _ => {}
            }
            Ok(())
        })
        .map_err(|e| failure.take().unwrap_or(e.into()))?;
        damaged.extend(end.damage.into_iter().map(|d| (path.clone(), d)));
    }
    for (t, s) in tables.iter_mut().zip(&mut sinks) {
        t.end(s)?;
    }
    let mut written = Vec::new();
    for s in sinks {
        if let Some(f) = s.finish()? {
            written.push(f);
        }
    }
    if written.is_empty() {
        found.dedup();
        return Err(ExportError::Nothing {
            bag: bag.into(),
            found: if found.is_empty() {
                "no topics".into()
            } else {
                found.join(", ")
            },
        });
    }
    Ok(ExportReport {
        files: written,
        skipped,
        torque_from_scenario: ctx.scenario_yaml.as_deref().is_some_and(scenario_drives_torque),
        damaged,
    })
}

/// The configuration, version and seed, from the first file that has them,
/// and every `faults` message of every file.
fn context(files: &[PathBuf]) -> Result<BagContext, ExportError> {
    let mut ctx = BagContext::default();
    let mut failure = None;
    for path in files {
        let buf = crate::record::read::read(path)?;
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        // Channels of the faults topic: id -> (topic, messages so far).
        let mut faults: BTreeMap<u16, (String, u64)> = BTreeMap::new();
        // Damage is reported by the export pass, which reads the same files.
        crate::record::read::scan(path, &buf, OnDamage::Skip, |rec| {
            match rec {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) if schemas.get(&c.schema_id).map(String::as_str) == Some(FaultState::TYPE_NAME) => {
                    faults.insert(c.id, (c.topic, 0));
                }
                Record::Message { header, data } => {
                    if let Some((topic, count)) = faults.get_mut(&header.channel_id) {
                        *count += 1;
                        if let Err(source) = ctx.faults.push(&data) {
                            failure = Some(ExportError::Decode {
                                path: path.clone(),
                                topic: topic.clone(),
                                type_name: FaultState::TYPE_NAME.into(),
                                index: *count - 1,
                                source,
                            });
                            return Err(RecordError::NotABag {
                                path: path.clone(),
                                reason: "export failed".into(),
                            });
                        }
                    }
                }
                Record::Attachment { header, data, .. }
                    if header.name == "gearbox_sim/config.json" && ctx.config_json.is_none() =>
                {
                    let text = String::from_utf8_lossy(&data).into_owned();
                    ctx.carrier_torque_n_m = serde_json::from_str::<serde_json::Value>(&text)
                        .ok()
                        .and_then(|v| v["model"]["carrier_torque_n_m"].as_f64());
                    ctx.config_json = Some(text);
                }
                Record::Metadata(m) if m.name == "gearbox_sim" && ctx.program_version.is_none() => {
                    ctx.program_version = m.metadata.get("gearbox_sim.version").cloned();
                    ctx.seed = m.metadata.get("gearbox_sim.seed").cloned();
                    ctx.scenario_yaml = m.metadata.get("gearbox_sim.scenario_yaml").cloned();
                }
                _ => {}
            }
            Ok(())
        })
        .map_err(|e| failure.take().unwrap_or(e.into()))?;
    }
    if ctx.scenario_yaml.as_deref().is_some_and(scenario_drives_torque) {
        ctx.carrier_torque_n_m = None;
    }
    Ok(ctx)
}

/// Whether a scenario's timeline sets the carrier torque: then the
/// configured value is not the applied one, and no column beats a wrong one.
fn scenario_drives_torque(yaml: &str) -> bool {
    let Ok(v) = serde_yaml_ng::from_str::<serde_yaml_ng::Value>(yaml) else {
        return true;
    };
    let kinds = ["torque_step", "torque_ramp", "torque_series", "turbulence"];
    v.get("timeline")
        .and_then(|t| t.as_sequence())
        .is_some_and(|entries| entries.iter().any(|e| kinds.iter().any(|k| e.get(k).is_some())))
}

fn f(name: String, v: f64) -> (String, Kind, Option<Cell>) {
    (name, Kind::F64, Some(Cell::F64(v)))
}

/// One telemetry message of a tick.
enum Part {
    Tooth(ToothForces),
    Bearing(BearingLoads),
    Mesh(MeshStates),
    State(GearboxState),
    Teeth(ToothContactsMsg),
}

/// The four telemetry topics of a tick, joined on their stamp.
struct Ticks {
    stamp_ns: Option<u64>,
    tooth: Option<ToothForces>,
    bearing: Option<BearingLoads>,
    mesh: Option<MeshStates>,
    state: Option<GearboxState>,
    teeth: Option<ToothContactsMsg>,
    /// The configured carrier torque, then each recorded command from its time on.
    torque_n_m: Option<f64>,
    /// The label columns.
    faults: FaultTimeline,
}

impl Ticks {
    fn new(torque_n_m: Option<f64>, faults: FaultTimeline) -> Self {
        Ticks {
            stamp_ns: None,
            tooth: None,
            bearing: None,
            mesh: None,
            state: None,
            teeth: None,
            torque_n_m,
            faults,
        }
    }

    /// Writes the pending tick, if any.
    fn emit(&mut self, out: &mut Sink) {
        let Some(stamp) = self.stamp_ns.take() else { return };
        let mut row = vec![f("time_s".into(), stamp as f64 * 1e-9)];
        let state = self.state.take();
        if let Some(s) = &state {
            row.push(f("carrier_angle_rad".into(), s.carrier_angle_rad));
        }
        if let Some(t) = self.torque_n_m {
            row.push(f("carrier_torque_n_m".into(), t));
        }
        self.faults.labels(stamp, &mut row);
        let tooth = self.tooth.take();
        let mesh = self.mesh.take();
        let planets = tooth
            .as_ref()
            .map(|t| t.sun_drive_force_n.len())
            .or(mesh.as_ref().map(|m| m.sun_state.len()))
            .unwrap_or(0);
        for j in 0..planets {
            let p = j + 1;
            for (g, gear) in ["sun", "ring"].into_iter().enumerate() {
                if let Some(t) = &tooth {
                    let (drive, back) = if g == 0 {
                        (&t.sun_drive_force_n, &t.sun_back_force_n)
                    } else {
                        (&t.ring_drive_force_n, &t.ring_back_force_n)
                    };
                    row.push(f(
                        format!("planet_{p}.{gear}.drive_n"),
                        drive.get(j).copied().unwrap_or(f64::NAN),
                    ));
                    row.push(f(
                        format!("planet_{p}.{gear}.back_n"),
                        back.get(j).copied().unwrap_or(f64::NAN),
                    ));
                }
                if let Some(m) = &mesh {
                    let (state, closed, closure) = if g == 0 {
                        (&m.sun_state, &m.sun_radial_gap_closed, &m.sun_radial_closure_m)
                    } else {
                        (&m.ring_state, &m.ring_radial_gap_closed, &m.ring_radial_closure_m)
                    };
                    row.push((
                        format!("planet_{p}.{gear}.state"),
                        Kind::Str,
                        state.get(j).map(|&s| Cell::Str(state_name(s).into())),
                    ));
                    row.push((
                        format!("planet_{p}.{gear}.radial_gap_closed"),
                        Kind::Bool,
                        closed.get(j).map(|&b| Cell::Bool(b)),
                    ));
                    row.push(f(
                        format!("planet_{p}.{gear}.radial_closure_m"),
                        closure.get(j).copied().unwrap_or(f64::NAN),
                    ));
                }
            }
            if let Some(m) = &mesh {
                row.push(f(
                    format!("planet_{p}.load_sharing"),
                    m.load_sharing.get(j).copied().unwrap_or(f64::NAN),
                ));
            }
        }
        if let Some(t) = self.teeth.take() {
            tooth_pairs(&t, &mut row);
        }
        if let Some(b) = self.bearing.take() {
            for j in 0..b.planet_radial_n.len() {
                let p = j + 1;
                let at = |v: &Vec<f64>| v.get(j).copied().unwrap_or(f64::NAN);
                row.push(f(format!("planet_{p}.bearing_radial_n"), at(&b.planet_radial_n)));
                row.push(f(
                    format!("planet_{p}.bearing_tangential_n"),
                    at(&b.planet_tangential_n),
                ));
                row.push(f(format!("planet_{p}.bearing_magnitude_n"), at(&b.planet_magnitude_n)));
                row.push(f(
                    format!("planet_{p}.bearing_contact_angle_rad"),
                    at(&b.planet_contact_angle_rad),
                ));
            }
            row.push(f("carrier_ring.bearing_x_n".into(), b.carrier_ring_x_n));
            row.push(f("carrier_ring.bearing_y_n".into(), b.carrier_ring_y_n));
            row.push(f("carrier_ring.bearing_magnitude_n".into(), b.carrier_ring_magnitude_n));
            row.push(f("sun_ring.bearing_x_n".into(), b.sun_ring_x_n));
            row.push(f("sun_ring.bearing_y_n".into(), b.sun_ring_y_n));
            row.push(f("sun_ring.bearing_magnitude_n".into(), b.sun_ring_magnitude_n));
        }
        if let Some(s) = &state {
            // Coordinates as named in the bag (`carrier.x`, `planet_1.u`; rotations as r theta).
            for (i, n) in s.names.iter().enumerate() {
                row.push(f(
                    format!("{n}.position_m"),
                    s.position_m.get(i).copied().unwrap_or(f64::NAN),
                ));
                row.push(f(
                    format!("{n}.velocity_m_per_s"),
                    s.velocity_m_per_s.get(i).copied().unwrap_or(f64::NAN),
                ));
            }
        }
        out.row(&row);
    }
}

/// The tooth pairs in contact per mesh: `planet_<j>.<sun|ring>.pair_<k>.<sun|ring>_tooth`
/// and `.planet_tooth` (0-based tooth indices), k = 0, 1 (null when one pair).
fn tooth_pairs(t: &ToothContactsMsg, row: &mut Vec<(String, Kind, Option<Cell>)>) {
    for m in &t.meshes {
        let gear = if m.mesh == crate::ros::faults::MeshTeethMsg::SUN_PLANET {
            "sun"
        } else {
            "ring"
        };
        let p = m.planet + 1;
        for k in 0..2 {
            let cell = |v: Option<&u32>| v.map(|&i| Cell::I64(i as i64));
            row.push((
                format!("planet_{p}.{gear}.pair_{k}.{gear}_tooth"),
                Kind::I64,
                cell(m.gear_tooth.get(k)),
            ));
            row.push((
                format!("planet_{p}.{gear}.pair_{k}.planet_tooth"),
                Kind::I64,
                cell(m.planet_tooth.get(k)),
            ));
        }
    }
}

fn state_name(s: u8) -> &'static str {
    match s {
        MeshStates::SEPARATED => "separated",
        MeshStates::DRIVE => "drive",
        MeshStates::BACK => "back",
        MeshStates::WEDGED => "wedged",
        _ => "unknown",
    }
}

impl Table for Ticks {
    fn name(&self) -> &'static str {
        "ticks"
    }

    fn takes(&self, topic: &str, ty: &str) -> bool {
        [
            ToothForces::TYPE_NAME,
            BearingLoads::TYPE_NAME,
            MeshStates::TYPE_NAME,
            GearboxState::TYPE_NAME,
            ToothContactsMsg::TYPE_NAME,
        ]
        .contains(&ty)
            || (ty == Float64::TYPE_NAME && topic.ends_with("/carrier_torque"))
    }

    fn message(&mut self, out: &mut Sink, ty: &str, time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        if ty == Float64::TYPE_NAME {
            // A torque command holds from its time on: the tick before it keeps the old value.
            let m: Float64 = decode_cdr(data)?;
            if self.stamp_ns.is_some_and(|s| s < time_ns) {
                self.emit(out);
            }
            self.torque_n_m = Some(m.data);
            return Ok(());
        }
        let part = if ty == ToothForces::TYPE_NAME {
            Part::Tooth(decode_cdr(data)?)
        } else if ty == BearingLoads::TYPE_NAME {
            Part::Bearing(decode_cdr(data)?)
        } else if ty == MeshStates::TYPE_NAME {
            Part::Mesh(decode_cdr(data)?)
        } else if ty == ToothContactsMsg::TYPE_NAME {
            Part::Teeth(decode_cdr(data)?)
        } else {
            Part::State(decode_cdr(data)?)
        };
        let header = match &part {
            Part::Tooth(m) => &m.header,
            Part::Bearing(m) => &m.header,
            Part::Mesh(m) => &m.header,
            Part::State(m) => &m.header,
            Part::Teeth(m) => &m.header,
        };
        let ns = header.stamp.as_nanos().max(0) as u64;
        if self.stamp_ns != Some(ns) {
            self.emit(out);
            self.stamp_ns = Some(ns);
        }
        match part {
            Part::Tooth(m) => self.tooth = Some(m),
            Part::Bearing(m) => self.bearing = Some(m),
            Part::Mesh(m) => self.mesh = Some(m),
            Part::State(m) => self.state = Some(m),
            Part::Teeth(m) => self.teeth = Some(m),
        }
        Ok(())
    }

    fn end(&mut self, out: &mut Sink) -> Result<(), ExportError> {
        self.emit(out);
        Ok(())
    }
}

/// The housing accelerometer: each batch's samples at their exact times.
struct VibrationTable;

impl Table for VibrationTable {
    fn name(&self) -> &'static str {
        "vibration"
    }

    fn takes(&self, _topic: &str, ty: &str) -> bool {
        ty == Vibration::TYPE_NAME
    }

    fn message(&mut self, out: &mut Sink, _ty: &str, _time_ns: u64, data: &[u8]) -> Result<(), DecodeFailed> {
        let m: Vibration = decode_cdr(data)?;
        let start = m.header.stamp.as_nanos() as f64 * 1e-9;
        for (i, (x, y)) in m.accel_x_m_per_s2.iter().zip(&m.accel_y_m_per_s2).enumerate() {
            out.row(&[
                f("time_s".into(), start + i as f64 / m.sample_rate_hz),
                f("accel_x_m_per_s2".into(), *x),
                f("accel_y_m_per_s2".into(), *y),
            ]);
        }
        Ok(())
    }
}
