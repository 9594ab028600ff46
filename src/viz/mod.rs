//! Rerun views of the gearbox (issue 5): [`replay`] turns a bag into a
//! Rerun recording; [`TelemetryLogger`] is the logging itself, shared with
//! live viewing (`log_sample` per tick).
//!
//! What is shown and where: [`paths`]; the layout: [`blueprint`]. Bags
//! are read with `record::read` (cut files up to their last complete
//! chunk), one file at a time, by message *type* so other bags with the
//! same types replay too. Geometry comes from the bag's
//! `gearbox_sim/config.json` attachment, else the embedded default.

pub mod blueprint;
pub mod logger;
pub mod paths;

pub use crate::schematic::{Geometry, GeometrySource};
pub use blueprint::LayoutHints;
pub use logger::{LoggedCounts, LoggerOptions, TelemetryLogger, TickParts};
pub use paths::{CARRIER_MILLIREV, SIM_TIME};

use crate::record::RecordError;
use crate::ros::faults::{FaultState, ToothContactsMsg};
use crate::ros::wire::{
    Accelerometers, BearingLoads, Clock, DiagnosticArray, Float64, GearboxState, MarkerArray, MeshStates, Message,
    TFMessage, Tacho, ToothForces, Vibration, Wrench,
};
use mcap::records::Record;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The Rerun application id of everything this program logs.
pub const APPLICATION_ID: &str = "gearbox_sim";

/// The viewer version matching the `rerun` crate this is built with.
pub const VIEWER_VERSION: &str = "0.36.3";

/// Errors of the visualisation area.
#[derive(Debug, Error)]
pub enum VizError {
    #[error("{path}: no such file or directory")]
    NotFound { path: PathBuf },
    #[error("{path}: not an MCAP file (no MCAP magic at its start)")]
    NotMcap { path: PathBuf },
    #[error(transparent)]
    Bag(#[from] RecordError),
    #[error("{path}: message {index} on {topic} does not decode as {type_name}")]
    Decode {
        path: PathBuf,
        topic: String,
        type_name: String,
        index: u64,
        source: cdr_encoding::Error,
    },
    #[error("{path}: nothing to replay: no topic has a type replay knows (found: {found})")]
    NothingToReplay { path: PathBuf, found: String },
    #[error("cannot start the Rerun viewer (is `rerun` on PATH? `pip install rerun-sdk=={VIEWER_VERSION}`)")]
    Spawn(#[source] rerun::RecordingStreamError),
    #[error("Rerun logging failed")]
    Log(#[from] rerun::RecordingStreamError),
    #[error("Rerun serialization failed")]
    Serialize(#[from] rerun::SerializationError),
    #[error("Rerun sink flush failed")]
    Flush(#[from] rerun::sink::SinkFlushError),
}

/// Where the Rerun data goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Sink {
    /// An .rrd file.
    Save(PathBuf),
    /// A new viewer process (`rerun` on PATH), over gRPC.
    Spawn,
    /// A running viewer, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

/// A recording stream to `sink` under [`APPLICATION_ID`].
pub fn open_stream(sink: &Sink, recording_name: &str) -> Result<rerun::RecordingStream, VizError> {
    let b = rerun::RecordingStreamBuilder::new(APPLICATION_ID).recording_name(recording_name);
    Ok(match sink {
        Sink::Save(p) => b.save(p)?,
        Sink::Spawn => b.spawn().map_err(VizError::Spawn)?,
        Sink::Connect(url) => b.connect_grpc_opts(url.clone())?,
    })
}

/// What [`replay`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayReport {
    pub files: usize,
    pub messages: u64,
    /// Messages shown, per topic.
    pub replayed: BTreeMap<String, u64>,
    /// Topics not shown, with their types.
    pub skipped: BTreeMap<String, String>,
    /// Files read only up to their last complete chunk, with the reason.
    pub cut_files: Vec<(PathBuf, String)>,
    pub geometry_from_bag: bool,
    pub planets: usize,
    pub counts: LoggedCounts,
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let shown: u64 = self.replayed.values().sum();
        writeln!(
            f,
            "replayed {shown} of {} messages from {} file(s): {} ticks, {} schematic frames, {} wedging onsets, {} vibration samples, {} commands",
            self.messages, self.files, self.counts.ticks, self.counts.schematic_frames, self.counts.wedging_onsets, self.counts.vibration_samples, self.counts.commands
        )?;
        let c = &self.counts;
        if c.accelerometer_samples + c.tacho_pulses + c.fault_messages + c.tooth_contact_ticks > 0 {
            writeln!(
                f,
                "ground truth and sensors: {} accelerometer samples ({} gaps), {} tacho pulses, {} fault messages, {} tooth-contact ticks",
                c.accelerometer_samples, c.accelerometer_gaps, c.tacho_pulses, c.fault_messages, c.tooth_contact_ticks
            )?;
        }
        writeln!(
            f,
            "geometry: {}",
            if self.geometry_from_bag {
                "from the bag's configuration"
            } else {
                "embedded default (the bag has no gearbox_sim/config.json)"
            }
        )?;
        for (t, ty) in &self.skipped {
            writeln!(f, "not shown: {t} ({ty})")?;
        }
        for (p, why) in &self.cut_files {
            writeln!(
                f,
                "warning: {} is incomplete ({why}): replayed up to its last complete chunk",
                p.display()
            )?;
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Tooth,
    Bearing,
    Mesh,
    State,
    Vibration,
    Accelerometers,
    Tacho,
    Faults,
    Contacts,
    Torque,
    Aero,
    /// Known but not shown: its content is elsewhere (`/clock`) or not telemetry.
    Ignored,
}

fn kind_of(topic: &str, type_name: &str) -> Option<Kind> {
    Some(match type_name {
        ToothForces::TYPE_NAME => Kind::Tooth,
        BearingLoads::TYPE_NAME => Kind::Bearing,
        MeshStates::TYPE_NAME => Kind::Mesh,
        GearboxState::TYPE_NAME => Kind::State,
        Vibration::TYPE_NAME => Kind::Vibration,
        Accelerometers::TYPE_NAME => Kind::Accelerometers,
        Tacho::TYPE_NAME => Kind::Tacho,
        FaultState::TYPE_NAME => Kind::Faults,
        ToothContactsMsg::TYPE_NAME => Kind::Contacts,
        Float64::TYPE_NAME if topic.ends_with("carrier_torque") => Kind::Torque,
        Wrench::TYPE_NAME if topic.ends_with("aero_load") => Kind::Aero,
        // The schematic is drawn from the telemetry itself.
        Clock::TYPE_NAME | DiagnosticArray::TYPE_NAME | MarkerArray::TYPE_NAME | TFMessage::TYPE_NAME => Kind::Ignored,
        _ => return None,
    })
}

/// One tick being assembled: the telemetry topics of a tick are written
/// one after another with the same stamp.
#[derive(Default)]
struct Pending {
    stamp: Option<i64>,
    tooth: Option<ToothForces>,
    bearing: Option<BearingLoads>,
    mesh: Option<MeshStates>,
    state: Option<GearboxState>,
    contacts: Option<ToothContactsMsg>,
}

impl Pending {
    fn parts(&self) -> TickParts<'_> {
        TickParts {
            tooth_forces: self.tooth.as_ref(),
            bearing_loads: self.bearing.as_ref(),
            mesh_states: self.mesh.as_ref(),
            state: self.state.as_ref(),
        }
    }
    fn is_empty(&self) -> bool {
        self.stamp.is_none()
    }
}

struct Replayer<'a> {
    rec: rerun::RecordingStream,
    opts: &'a LoggerOptions,
    geometry: Option<Geometry>,
    logger: Option<TelemetryLogger>,
    /// The layout, from the topics seen before the first tick.
    hints: LayoutHints,
    pending: Pending,
    /// Commands and vibration seen before the first telemetry message.
    early: Vec<(Kind, i64, Vec<u8>)>,
    report: ReplayReport,
}

impl Replayer<'_> {
    fn geometry(&self) -> Geometry {
        self.geometry.clone().unwrap_or_else(Geometry::default_config)
    }

    /// The logger, created at the first message that tells the planet count.
    fn logger(&mut self, planets: usize) -> Result<&mut TelemetryLogger, VizError> {
        if self.logger.is_none() {
            let geo = self.geometry();
            self.report.planets = planets;
            let opts = LoggerOptions {
                layout: self.hints,
                ..self.opts.clone()
            };
            self.logger = Some(TelemetryLogger::new(self.rec.clone(), geo, planets, opts)?);
            // What came before (the latched faults at t = 0, say), in order.
            for (kind, t, data) in std::mem::take(&mut self.early) {
                self.other(kind, t, &data)?;
            }
        }
        Ok(self.logger.as_mut().expect("created above"))
    }

    fn emit(&mut self) -> Result<(), VizError> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let p = std::mem::take(&mut self.pending);
        let planets = [
            p.tooth.as_ref().map(|m| m.sun_drive_force_n.len()),
            p.bearing.as_ref().map(|m| m.planet_radial_n.len()),
            p.mesh.as_ref().map(|m| m.sun_state.len()),
        ]
        .into_iter()
        .flatten()
        .next()
        .unwrap_or_else(|| self.geometry().planets());
        let lg = self.logger(planets)?;
        if let Some(c) = &p.contacts {
            lg.log_tooth_contacts(c)?;
        }
        lg.log_tick(p.parts())?;
        Ok(())
    }

    /// Starts the slot for a telemetry message at `stamp`: a new stamp, or
    /// a second message of the same type at the same stamp, ends the tick.
    fn begin(&mut self, stamp: i64, occupied: impl Fn(&Pending) -> bool) -> Result<(), VizError> {
        if self.pending.stamp != Some(stamp) || occupied(&self.pending) {
            self.emit()?;
        }
        self.pending.stamp = Some(stamp);
        Ok(())
    }

    fn other(&mut self, kind: Kind, log_time: i64, data: &[u8]) -> Result<(), VizError> {
        if self.logger.is_none() {
            // No planet count yet; keep it (commands are rare, vibration comes per tick).
            self.early.push((kind, log_time, data.to_vec()));
            return Ok(());
        }
        let lg = self.logger.as_mut().expect("checked");
        match kind {
            Kind::Vibration => {
                lg.log_vibration(&crate::record::decode_cdr::<Vibration>(data).map_err(|e| de(e, "vibration"))?)
            }
            Kind::Torque => lg.log_torque_command(
                log_time,
                crate::record::decode_cdr::<Float64>(data)
                    .map_err(|e| de(e, "carrier_torque"))?
                    .data,
            ),
            Kind::Aero => lg.log_aero_command(
                log_time,
                &crate::record::decode_cdr::<Wrench>(data).map_err(|e| de(e, "aero_load"))?,
            ),
            Kind::Accelerometers => lg.log_accelerometers(
                &crate::record::decode_cdr::<Accelerometers>(data).map_err(|e| de(e, "accelerometers"))?,
            ),
            Kind::Tacho => lg.log_tacho(&crate::record::decode_cdr::<Tacho>(data).map_err(|e| de(e, "tacho"))?),
            Kind::Faults => lg.log_faults(&crate::record::decode_cdr::<FaultState>(data).map_err(|e| de(e, "faults"))?),
            _ => Ok(()),
        }
    }
}

/// Placeholder decode error, filled in with path/topic/index by the caller.
fn de(source: cdr_encoding::Error, topic: &str) -> VizError {
    VizError::Decode {
        path: PathBuf::new(),
        topic: topic.into(),
        type_name: String::new(),
        index: 0,
        source,
    }
}

/// The `.mcap` files of a bag directory, or the one file given.
pub fn replay_files(bag: &Path) -> Result<Vec<PathBuf>, VizError> {
    if !bag.exists() {
        return Err(VizError::NotFound { path: bag.into() });
    }
    if bag.is_file() {
        return Ok(vec![bag.into()]);
    }
    Ok(crate::record::bag_files(bag)?)
}

/// Replays the bag (directory, or one .mcap file) at `bag` into `rec`.
pub fn replay(bag: &Path, rec: rerun::RecordingStream, opts: &LoggerOptions) -> Result<ReplayReport, VizError> {
    let files = replay_files(bag)?;
    let mut r = Replayer {
        rec,
        opts,
        geometry: None,
        logger: None,
        hints: LayoutHints::default(),
        pending: Pending::default(),
        early: vec![],
        report: ReplayReport {
            files: files.len(),
            ..Default::default()
        },
    };
    let mut found: BTreeSet<String> = BTreeSet::new();
    for path in &files {
        let buf = crate::record::read::read(path)?;
        // The reader treats a file without the magic as cut before its first record.
        if !buf.starts_with(mcap::MAGIC) {
            return Err(VizError::NotMcap { path: path.clone() });
        }
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        // Channel id -> (topic, type, kind, messages so far).
        let mut chans: BTreeMap<u16, (String, String, Option<Kind>, u64)> = BTreeMap::new();
        let mut failure: Option<VizError> = None;
        // A damaged region stops the replay: a view with a silent gap would mislead.
        let end = crate::record::read::scan(path, &buf, crate::record::read::OnDamage::Stop, |rec| {
            match rec {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let ty = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    let kind = kind_of(&c.topic, &ty);
                    found.insert(format!(
                        "{} ({})",
                        c.topic,
                        if ty.is_empty() { "no schema" } else { &ty }
                    ));
                    if kind.is_none() {
                        r.report.skipped.insert(c.topic.clone(), ty.clone());
                    }
                    match kind {
                        Some(Kind::Accelerometers | Kind::Tacho) => r.hints.sensors = true,
                        Some(Kind::Faults) => r.hints.faults = true,
                        _ => {}
                    }
                    chans.insert(c.id, (c.topic, ty, kind, 0));
                }
                Record::Attachment { header, data, .. }
                    if header.name == "gearbox_sim/config.json" && r.geometry.is_none() =>
                {
                    match Geometry::from_config_json(&data) {
                        Ok(g) => {
                            r.report.geometry_from_bag = true;
                            r.geometry = Some(g);
                        }
                        Err(e) => eprintln!(
                            "warning: {}: gearbox_sim/config.json unreadable ({e}); using the default geometry",
                            path.display()
                        ),
                    }
                }
                Record::Message { header, data } => {
                    r.report.messages += 1;
                    let Some((topic, ty, kind, count)) = chans.get_mut(&header.channel_id) else {
                        return Ok(());
                    };
                    *count += 1;
                    let Some(kind) = *kind else { return Ok(()) };
                    if kind == Kind::Ignored {
                        return Ok(());
                    }
                    let index = *count - 1;
                    let err = |source| VizError::Decode {
                        path: path.clone(),
                        topic: topic.clone(),
                        type_name: ty.clone(),
                        index,
                        source,
                    };
                    let res = (|| -> Result<(), VizError> {
                        use crate::record::decode_cdr;
                        match kind {
                            Kind::Tooth => {
                                let m: ToothForces = decode_cdr(&data).map_err(err)?;
                                r.begin(m.header.stamp.as_nanos(), |p| p.tooth.is_some())?;
                                r.pending.tooth = Some(m);
                                Ok(())
                            }
                            Kind::Bearing => {
                                let m: BearingLoads = decode_cdr(&data).map_err(err)?;
                                r.begin(m.header.stamp.as_nanos(), |p| p.bearing.is_some())?;
                                r.pending.bearing = Some(m);
                                Ok(())
                            }
                            Kind::Mesh => {
                                let m: MeshStates = decode_cdr(&data).map_err(err)?;
                                r.begin(m.header.stamp.as_nanos(), |p| p.mesh.is_some())?;
                                r.pending.mesh = Some(m);
                                Ok(())
                            }
                            Kind::State => {
                                let m: GearboxState = decode_cdr(&data).map_err(err)?;
                                r.begin(m.header.stamp.as_nanos(), |p| p.state.is_some())?;
                                r.pending.state = Some(m);
                                Ok(())
                            }
                            Kind::Contacts => {
                                let m: ToothContactsMsg = decode_cdr(&data).map_err(err)?;
                                r.begin(m.header.stamp.as_nanos(), |p| p.contacts.is_some())?;
                                r.pending.contacts = Some(m);
                                Ok(())
                            }
                            _ => r.other(kind, header.log_time as i64, &data).map_err(|e| match e {
                                VizError::Decode { source, .. } => err(source),
                                e => e,
                            }),
                        }
                    })();
                    if let Err(e) = res {
                        failure = Some(e);
                        return Err(RecordError::NotABag {
                            path: path.clone(),
                            reason: "replay failed".into(),
                        });
                    }
                    *r.report.replayed.entry(topic.clone()).or_default() += 1;
                }
                _ => {}
            }
            Ok(())
        });
        if let Some(e) = failure {
            return Err(e);
        }
        let end = end?;
        if let Some(cut) = end.cut.filter(|_| !end.complete) {
            r.report.cut_files.push((path.clone(), cut));
        }
    }
    r.emit()?;
    if r.logger.is_none() && !r.early.is_empty() {
        // Only commands, sensors or faults: the planet count comes from the
        // geometry (creating the logger logs what was kept).
        let n = r.geometry().planets();
        r.logger(n).map_err(|e| match e {
            VizError::Decode { source, topic, .. } => VizError::Decode {
                path: bag.into(),
                topic,
                type_name: String::new(),
                index: 0,
                source,
            },
            e => e,
        })?;
    }
    let Some(logger) = r.logger.take() else {
        return Err(VizError::NothingToReplay {
            path: bag.into(),
            found: if found.is_empty() {
                "no topics".into()
            } else {
                found.into_iter().collect::<Vec<_>>().join(", ")
            },
        });
    };
    r.report.counts = logger.finish()?;
    Ok(r.report)
}
