//! Reading bags back: [`info`] (a `ros2 bag info`-like summary with the
//! wedging events found) and [`repair`] (rewrites files cut by a killed
//! process into complete ones and regenerates `metadata.yaml`).
//!
//! Both read one file at a time into memory; split long recordings
//! (`max_file_size_bytes`) to bound that.

mod scan;

pub use scan::Damage;
pub(crate) use scan::OnDamage;

use super::metadata::{write_atomically, BagMetadata, FileEntry, TopicEntry};
use super::RecordError;
use crate::ros::wire::{MeshStates, Message};
use mcap::records::Record;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicInfo {
    pub name: String,
    pub type_name: String,
    pub message_count: u64,
    pub first_ns: u64,
    pub last_ns: u64,
    /// Mean message rate over the topic's span (0 with fewer than two messages).
    pub rate_hz: f64,
}

/// Transitions into the WEDGED state of one mesh, from the recorded
/// `mesh_states` samples (a sample that starts wedged counts as one).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WedgingEvents {
    /// `planet_<j>.sun` or `planet_<j>.ring`.
    pub mesh: String,
    pub events: u64,
    /// Fraction of the mesh_states samples that are wedged.
    pub wedged_fraction: f64,
}

/// One file of a bag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FileInfo {
    pub path: PathBuf,
    pub size_bytes: u64,
    pub message_count: u64,
    /// Footer and summary present; otherwise read up to its last complete record.
    pub complete: bool,
    /// Why reading stopped early (cut files).
    pub cut: Option<String>,
    /// A recorder (or the write helper of a killed one) holds the file's lock: it is still growing.
    pub being_written: bool,
    /// Damaged regions skipped (their messages are not counted).
    pub damage: Vec<Damage>,
    /// Messages read but skipped: they do not decode as their type.
    pub undecodable: Vec<String>,
}

/// What [`info`] reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BagInfo {
    pub dir: PathBuf,
    pub files: Vec<FileInfo>,
    pub has_metadata_yaml: bool,
    pub message_count: u64,
    pub start_ns: u64,
    pub end_ns: u64,
    pub topics: Vec<TopicInfo>,
    /// Per mesh, when a `gearbox_msgs/msg/MeshStates` topic was recorded.
    pub wedging: Vec<WedgingEvents>,
    /// From the `gearbox_sim` metadata record.
    pub program_version: Option<String>,
    pub seed: Option<String>,
    /// From `metadata.yaml` custom_data (written at finish).
    pub lost_messages: Option<u64>,
}

impl BagInfo {
    pub fn duration_ns(&self) -> u64 {
        self.end_ns - self.start_ns
    }
    pub fn is_complete(&self) -> bool {
        self.has_metadata_yaml && self.files.iter().all(|f| f.complete)
    }
}

fn secs(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let size: u64 = self.files.iter().map(|x| x.size_bytes).sum();
        let names: Vec<String> = self
            .files
            .iter()
            .map(|x| x.path.file_name().unwrap_or_default().to_string_lossy().into_owned())
            .collect();
        writeln!(f, "Files:             {}", names.join("\n                   "))?;
        writeln!(f, "Bag size:          {:.1} KiB", size as f64 / 1024.0)?;
        writeln!(f, "Storage id:        mcap")?;
        writeln!(f, "Duration:          {}s", secs(self.duration_ns()))?;
        writeln!(f, "Start:             {} s (simulation time)", secs(self.start_ns))?;
        writeln!(f, "End:               {} s (simulation time)", secs(self.end_ns))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        let w = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        let tw = self.topics.iter().map(|t| t.type_name.len()).max().unwrap_or(0);
        for (i, t) in self.topics.iter().enumerate() {
            let lead = if i == 0 {
                "Topic information: "
            } else {
                "                   "
            };
            writeln!(
                f,
                "{lead}Topic: {:<w$} | Type: {:<tw$} | Count: {:>7} | Rate: {:>8.1} Hz | Serialization Format: cdr",
                t.name, t.type_name, t.message_count, t.rate_hz
            )?;
        }
        if let Some(v) = &self.program_version {
            writeln!(
                f,
                "Recorded by:       {v}, seed {}",
                self.seed.as_deref().unwrap_or("?")
            )?;
        }
        if let Some(l) = self.lost_messages {
            writeln!(f, "Lost messages:     {l}")?;
        }
        if !self.wedging.is_empty() {
            let total: u64 = self.wedging.iter().map(|m| m.events).sum();
            writeln!(
                f,
                "Wedging events:    {total} (transitions into WEDGED in the recorded mesh states)"
            )?;
            for m in &self.wedging {
                writeln!(
                    f,
                    "                   {:<14} {:>5} events, wedged {:.1}% of samples",
                    m.mesh,
                    m.events,
                    100.0 * m.wedged_fraction
                )?;
            }
        }
        for x in self.files.iter().filter(|x| x.being_written) {
            writeln!(
                f,
                "Being written:     {} (a recorder holds its lock; {} messages on disk so far)",
                x.path.display(),
                x.message_count
            )?;
        }
        for x in self.files.iter().filter(|x| !x.complete && !x.being_written) {
            writeln!(
                f,
                "Incomplete:        {} (read up to its last complete chunk: {} messages; {}); run `gearbox-sim repair`",
                x.path.display(),
                x.message_count,
                x.cut.as_deref().unwrap_or("no footer")
            )?;
        }
        for x in &self.files {
            for d in &x.damage {
                writeln!(f, "Damaged:           {} {d} (skipped)", x.path.display())?;
            }
            for m in &x.undecodable {
                writeln!(f, "Undecodable:       {} {m} (skipped)", x.path.display())?;
            }
        }
        if !self.has_metadata_yaml {
            writeln!(
                f,
                "No metadata.yaml:  the recording did not finish; run `gearbox-sim repair`"
            )?;
        }
        Ok(())
    }
}

/// The `.mcap` files of `dir`, in split order (`<name>_<N>.mcap` by N).
pub fn bag_files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let rd = std::fs::read_dir(dir).map_err(|source| RecordError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files: Vec<(u64, PathBuf)> = Vec::new();
    for e in rd {
        let p = e
            .map_err(|source| RecordError::Read {
                path: dir.to_path_buf(),
                source,
            })?
            .path();
        if p.extension().is_some_and(|x| x == "mcap") {
            let stem = p.file_stem().unwrap_or_default().to_string_lossy().into_owned();
            let n = stem.rsplit('_').next().and_then(|n| n.parse().ok()).unwrap_or(u64::MAX);
            files.push((n, p));
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(RecordError::NotABag {
            path: dir.to_path_buf(),
            reason: "no .mcap files".into(),
        });
    }
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

/// How a scan ended.
pub(crate) struct ScanEnd {
    pub complete: bool,
    pub cut: Option<String>,
    /// Damaged regions skipped ([`OnDamage::Skip`]).
    pub damage: Vec<Damage>,
}

/// Calls `on` for every data-section record of `buf` (chunks opened) up to
/// the data end, or up to the cut end of a file its writer did not finish.
/// Damage is skipped and listed, or (`OnDamage::Stop`) the error.
pub(crate) fn scan(
    path: &Path,
    buf: &[u8],
    on_damage: OnDamage,
    mut on: impl FnMut(Record<'_>) -> Result<(), RecordError>,
) -> Result<ScanEnd, RecordError> {
    let summary = scan::summary(buf);
    let finished = finalized_by(&summary);
    let w = scan::walk(buf, &summary, on_damage, &mut on).map_err(|e| match e {
        scan::Stopped::Caller(e) => e,
        scan::Stopped::Damage(damage) => RecordError::Damaged {
            path: path.into(),
            damage,
        },
    })?;
    let mut end = ScanEnd {
        complete: finished && w.data_end,
        cut: w.cut,
        damage: w.damage,
    };
    if w.data_end && !finished {
        end.cut = Some("not finalized: the recording did not finish".into());
    }
    // A finished file has a data end: a walk that does not reach it met damage.
    if finished && !w.data_end {
        let what = end.cut.take().unwrap_or_default();
        let d = Damage {
            offset: buf.len() as u64,
            what: format!("{what}, though its summary says it was finished"),
        };
        if on_damage == OnDamage::Stop {
            return Err(RecordError::Damaged {
                path: path.into(),
                damage: d,
            });
        }
        end.damage.push(d);
    }
    Ok(end)
}

/// Finished by its writer: a summary that indexes the `rosbag2` metadata
/// record. The provisional summary of a file still being written (or cut
/// by a kill) has no metadata index.
pub(crate) fn finalized(buf: &[u8]) -> bool {
    finalized_by(&scan::summary(buf))
}

fn finalized_by(s: &scan::SummaryView) -> bool {
    s.intact && s.metadata_names.iter().any(|m| m == "rosbag2")
}

/// Refuses a file that does not start with the MCAP magic.
fn check_mcap_magic(path: &Path) -> Result<(), RecordError> {
    let mut magic = [0u8; 8];
    let mut f = std::fs::File::open(path).map_err(|source| RecordError::Read {
        path: path.into(),
        source,
    })?;
    match std::io::Read::read_exact(&mut f, &mut magic) {
        Ok(()) if magic[..] == *mcap::MAGIC => Ok(()),
        Ok(()) => Err(RecordError::NotMcap { path: path.into() }),
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Err(RecordError::NotMcap { path: path.into() }),
        Err(source) => Err(RecordError::Read {
            path: path.into(),
            source,
        }),
    }
}

/// A live recorder (or the write helper of a killed one) holds its file's exclusive lock; rewriting the
/// file under it would lose what it writes next.
fn check_not_being_written(path: &Path) -> Result<(), RecordError> {
    let f = std::fs::File::open(path).map_err(|source| RecordError::Read {
        path: path.into(),
        source,
    })?;
    match f.try_lock_shared() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(RecordError::BeingWritten { path: path.into() }),
        Err(std::fs::TryLockError::Error(source)) => Err(RecordError::Read {
            path: path.into(),
            source,
        }),
    }
}

/// The file's bytes, memory-mapped: long recordings are gigabytes, and only
/// the pages being decoded need to be resident.
pub(crate) fn read(path: &Path) -> Result<memmap2::Mmap, RecordError> {
    let err = |source| RecordError::Read {
        path: path.into(),
        source,
    };
    let file = std::fs::File::open(path).map_err(err)?;
    // SAFETY: the map is read-only and lives while one file is read. Our
    // writer only appends and `repair` replaces files by rename, so the mapped
    // bytes never change under us; a third party truncating the file while
    // it is read would fault (SIGBUS), as with any mmap reader.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(err)?;
    // Read front to back: let the kernel read ahead and drop pages behind.
    let _ = map.advise(memmap2::Advice::Sequential);
    Ok(map)
}

/// Summarises the bag in `dir`, reading every message (complete or cut files).
pub fn info(dir: impl AsRef<Path>) -> Result<BagInfo, RecordError> {
    let dir = dir.as_ref();
    let mut out = BagInfo {
        dir: dir.into(),
        files: vec![],
        has_metadata_yaml: dir.join("metadata.yaml").is_file(),
        message_count: 0,
        start_ns: u64::MAX,
        end_ns: 0,
        topics: vec![],
        wedging: vec![],
        program_version: None,
        seed: None,
        lost_messages: None,
    };
    // Wedging counters per mesh: (last wedged, events, wedged samples, samples).
    let mut wedge: Vec<(bool, u64, u64, u64)> = Vec::new();
    for path in bag_files(dir)? {
        let buf = read(&path)?;
        // Per file: channel id -> topic index.
        let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
        let mut chans: BTreeMap<u16, usize> = BTreeMap::new();
        let mut count = 0u64;
        let mut undecodable = Vec::new();
        let end = scan(&path, &buf, OnDamage::Skip, |r| {
            match r {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let type_name = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    let i = match out.topics.iter().position(|t| t.name == c.topic) {
                        Some(i) => i,
                        None => {
                            out.topics.push(TopicInfo {
                                name: c.topic.clone(),
                                type_name,
                                message_count: 0,
                                first_ns: u64::MAX,
                                last_ns: 0,
                                rate_hz: 0.0,
                            });
                            out.topics.len() - 1
                        }
                    };
                    chans.insert(c.id, i);
                }
                Record::Metadata(m) if m.name == "gearbox_sim" => {
                    out.program_version = m.metadata.get("gearbox_sim.version").cloned();
                    out.seed = m.metadata.get("gearbox_sim.seed").cloned();
                }
                Record::Message { header, data } => {
                    let Some(&i) = chans.get(&header.channel_id) else {
                        return Err(RecordError::NotABag {
                            path: path.clone(),
                            reason: format!("message on unknown channel {}", header.channel_id),
                        });
                    };
                    let t = &mut out.topics[i];
                    t.message_count += 1;
                    t.first_ns = t.first_ns.min(header.log_time);
                    t.last_ns = t.last_ns.max(header.log_time);
                    count += 1;
                    if t.type_name == MeshStates::TYPE_NAME {
                        let m = match decode_cdr::<MeshStates>(&data) {
                            Ok(m) => m,
                            Err(e) => {
                                undecodable.push(format!(
                                    "message {} on {} does not decode as {}: {e}",
                                    t.message_count - 1,
                                    t.name,
                                    t.type_name
                                ));
                                return Ok(());
                            }
                        };
                        let states = m.sun_state.iter().zip(&m.ring_state).flat_map(|(s, r)| [*s, *r]);
                        for (k, s) in states.enumerate() {
                            if wedge.len() <= k {
                                wedge.resize(k + 1, (false, 0, 0, 0));
                            }
                            let w = &mut wedge[k];
                            let wedged = s == MeshStates::WEDGED;
                            if wedged && !w.0 {
                                w.1 += 1;
                            }
                            w.0 = wedged;
                            w.2 += wedged as u64;
                            w.3 += 1;
                        }
                    }
                }
                _ => {}
            }
            Ok(())
        })?;
        out.message_count += count;
        let being_written = matches!(check_not_being_written(&path), Err(RecordError::BeingWritten { .. }));
        out.files.push(FileInfo {
            path,
            size_bytes: buf.len() as u64,
            message_count: count,
            complete: end.complete,
            cut: end.cut,
            being_written,
            damage: end.damage,
            undecodable,
        });
    }
    for t in &mut out.topics {
        if t.message_count == 0 {
            t.first_ns = 0;
        }
        if t.message_count > 1 && t.last_ns > t.first_ns {
            t.rate_hz = (t.message_count - 1) as f64 / ((t.last_ns - t.first_ns) as f64 * 1e-9);
        }
        if t.message_count > 0 {
            out.start_ns = out.start_ns.min(t.first_ns);
            out.end_ns = out.end_ns.max(t.last_ns);
        }
    }
    if out.start_ns == u64::MAX {
        out.start_ns = 0;
    }
    out.wedging = wedge
        .iter()
        .enumerate()
        .map(|(k, w)| WedgingEvents {
            mesh: format!("planet_{}.{}", k / 2 + 1, if k % 2 == 0 { "sun" } else { "ring" }),
            events: w.1,
            wedged_fraction: w.2 as f64 / w.3.max(1) as f64,
        })
        .collect();
    if out.has_metadata_yaml {
        if let Ok(text) = std::fs::read_to_string(dir.join("metadata.yaml")) {
            if let Ok(v) = serde_yaml_ng::from_str::<serde_yaml_ng::Value>(&text) {
                out.lost_messages = v["rosbag2_bagfile_information"]["custom_data"]["gearbox_sim.lost_messages"]
                    .as_str()
                    .and_then(|s| s.parse().ok());
            }
        }
    }
    Ok(out)
}

/// Messages readable from one (possibly cut) file.
pub(crate) struct Readable {
    pub total: u64,
    pub per_topic: BTreeMap<String, u64>,
    pub bounds_ns: Option<(u64, u64)>,
}

pub(crate) fn readable(path: &Path) -> Result<Readable, RecordError> {
    let buf = read(path)?;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut r = Readable {
        total: 0,
        per_topic: BTreeMap::new(),
        bounds_ns: None,
    };
    scan(path, &buf, OnDamage::Skip, |rec| {
        match rec {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, .. } => {
                r.total += 1;
                *r.per_topic
                    .entry(topics.get(&header.channel_id).cloned().unwrap_or_default())
                    .or_default() += 1;
                let t = header.log_time;
                r.bounds_ns = Some(r.bounds_ns.map_or((t, t), |(s, e)| (s.min(t), e.max(t))));
            }
            _ => {}
        }
        Ok(())
    })?;
    Ok(r)
}

/// Decodes a CDR payload with its encapsulation header (little-endian only,
/// as this program writes).
pub fn decode_cdr<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, cdr_encoding::Error> {
    if data.len() < 4 || data[1] != 0x01 {
        return Err(cdr_encoding::Error::Message(
            "not CDR little-endian with an encapsulation header".into(),
        ));
    }
    cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(&data[4..]).map(|(v, _)| v)
}

/// What [`repair`] did to one file.
#[derive(Debug, Clone, PartialEq)]
pub struct RepairedFile {
    pub path: PathBuf,
    pub message_count: u64,
    /// It was cut or damaged and has been rewritten (otherwise it was complete and left as is).
    pub rewritten: bool,
    pub cut: Option<String>,
    /// Damaged regions left out of the rewritten file (a chunk whose CRC fails, ...).
    pub lost: Vec<Damage>,
}

/// What [`repair`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct RepairReport {
    pub files: Vec<RepairedFile>,
    pub metadata_yaml: PathBuf,
}

impl fmt::Display for RepairReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for x in &self.files {
            if x.rewritten {
                writeln!(
                    f,
                    "rewrote {}: {} messages recovered ({})",
                    x.path.display(),
                    x.message_count,
                    x.cut.as_deref().unwrap_or("cut")
                )?;
            } else {
                writeln!(f, "kept {}: complete, {} messages", x.path.display(), x.message_count)?;
            }
            for d in &x.lost {
                writeln!(
                    f,
                    "lost {} {d}: its messages are not in the rewritten file",
                    x.path.display()
                )?;
            }
        }
        writeln!(f, "wrote {}", self.metadata_yaml.display())
    }
}

/// Makes the bag in `dir` complete: every file its writer did not finish
/// is rewritten with every message up to its last complete chunk, its
/// schemas, channels, attachments and metadata records, plus summary,
/// indexes and statistics; then `metadata.yaml` is regenerated from the
/// files. Its `custom_data` keeps what the recording wrote (the existing
/// `metadata.yaml`, else the files' `rosbag2` records, over the
/// `gearbox_sim` record), plus `gearbox_sim.repaired`. Finished files are
/// left as they are.
///
/// Nothing is touched unless every `.mcap` file starts with the MCAP magic
/// ([`RecordError::NotMcap`] names the first that does not). A file is
/// rewritten into `<file>.repairing`, read back and checked, and only then
/// renamed over the original; on any failure the original stays as it was
/// and the temporary file is removed.
pub fn repair(dir: impl AsRef<Path>) -> Result<RepairReport, RecordError> {
    let dir = dir.as_ref();
    let files = bag_files(dir)?;
    for path in &files {
        check_mcap_magic(path)?;
        check_not_being_written(path)?;
    }
    let mut meta = BagMetadata::default();
    let mut report = RepairReport {
        files: vec![],
        metadata_yaml: dir.join("metadata.yaml"),
    };
    let mut repaired = Vec::new();
    let mut recorded_custom = None;
    for path in files {
        let buf = read(&path)?;
        let rel = path.file_name().unwrap_or_default().to_string_lossy().into_owned();
        let file = if finalized(&buf) && undamaged(&path, &buf)? {
            let f = collect(&path, &buf, &mut meta, None)?;
            recorded_custom = f.rosbag2_custom_data.or(recorded_custom);
            RepairedFile {
                path: path.clone(),
                message_count: f.message_count,
                rewritten: false,
                cut: None,
                lost: vec![],
            }
        } else {
            let tmp = path.with_extension("mcap.repairing");
            let f = rewrite(&path, &buf, &tmp, &mut meta).inspect_err(|_| {
                let _ = std::fs::remove_file(&tmp);
            })?;
            drop(buf);
            std::fs::rename(&tmp, &path).map_err(|source| {
                let _ = std::fs::remove_file(&tmp);
                RecordError::CreateFile {
                    path: path.clone(),
                    source,
                }
            })?;
            repaired.push(rel.clone());
            RepairedFile {
                path: path.clone(),
                message_count: f.message_count,
                rewritten: true,
                cut: f.cut.clone(),
                lost: f.damage,
            }
        };
        report.files.push(file);
    }
    // What the recording knew (lost messages, write failures, an earlier repair) stays.
    let existing = std::fs::read_to_string(&report.metadata_yaml)
        .ok()
        .and_then(|t| serde_yaml_ng::from_str::<serde_yaml_ng::Value>(&t).ok())
        .map(|v| custom_data_of(&v["rosbag2_bagfile_information"]))
        .filter(|m| !m.is_empty());
    if let Some(recorded) = existing.or(recorded_custom) {
        meta.custom_data.extend(recorded);
    }
    if !repaired.is_empty() {
        meta.custom_data
            .insert("gearbox_sim.repaired".into(), repaired.join(" "));
    }
    write_atomically(&report.metadata_yaml, meta.to_yaml().as_bytes()).map_err(|source| {
        RecordError::WriteMetadata {
            path: report.metadata_yaml.clone(),
            source,
        }
    })?;
    Ok(report)
}

/// Whether a finished file reads without damage (then `repair` keeps it as it is).
fn undamaged(path: &Path, buf: &[u8]) -> Result<bool, RecordError> {
    match scan(path, buf, OnDamage::Stop, |_| Ok(())) {
        Ok(_) => Ok(true),
        Err(RecordError::Damaged { .. }) => Ok(false),
        Err(e) => Err(e),
    }
}

/// `custom_data` of a BagMetadata mapping (string values only, as rosbag2 writes them).
fn custom_data_of(bag: &serde_yaml_ng::Value) -> BTreeMap<String, String> {
    bag["custom_data"]
        .as_mapping()
        .map(|m| {
            m.iter()
                .filter_map(|(k, v)| Some((k.as_str()?.to_string(), v.as_str()?.to_string())))
                .collect()
        })
        .unwrap_or_default()
}

/// Rewrites the cut file `path` (bytes `buf`) into `tmp` and checks it: a
/// finished MCAP file holding every message read from the original.
fn rewrite(path: &Path, buf: &[u8], tmp: &Path, meta: &mut BagMetadata) -> Result<Collected, RecordError> {
    let out = std::fs::File::create(tmp).map_err(|source| RecordError::CreateFile {
        path: tmp.into(),
        source,
    })?;
    let werr = |source| RecordError::Write {
        path: tmp.into(),
        lost: 0,
        source,
    };
    let w = mcap::Writer::with_options(
        std::io::BufWriter::new(out),
        mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0),
    )
    .map_err(werr)?;
    let mut w = Some(w);
    let f = collect(path, buf, meta, Some((&mut w, tmp)))?;
    let mut w = w.expect("writer");
    // As the writer does: the bag's metadata up to and including this file.
    let serialized = meta.yaml_body("");
    let done = (|| {
        w.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([("serialized_metadata".to_string(), serialized)]),
        })?;
        w.finish()?;
        let mut inner = w.into_inner();
        inner.flush()?;
        inner.get_ref().sync_data()?;
        Ok::<_, mcap::McapError>(())
    })();
    done.map_err(werr)?;
    let check = read(tmp)?;
    let verified = finalized(&check)
        && matches!(mcap::Summary::read(&check), Ok(Some(s)) if s.stats.as_ref().is_some_and(|st| st.message_count == f.message_count));
    if !verified {
        return Err(RecordError::NotABag {
            path: tmp.into(),
            reason: format!(
                "the rewritten file does not read back with {} messages; {} is left as it was",
                f.message_count,
                path.display()
            ),
        });
    }
    Ok(f)
}

/// One file as read by `collect`.
struct Collected {
    message_count: u64,
    bounds_ns: Option<(u64, u64)>,
    cut: Option<String>,
    damage: Vec<Damage>,
    /// `custom_data` of the file's `rosbag2` record (the bag as its writer last described it).
    rosbag2_custom_data: Option<BTreeMap<String, String>>,
}

type RepairWriter = mcap::Writer<std::io::BufWriter<std::fs::File>>;

/// Reads one file into `meta` (topics, counts, file entry, custom data),
/// copying its records into `copy` if given.
fn collect(
    path: &Path,
    buf: &[u8],
    meta: &mut BagMetadata,
    mut copy: Option<(&mut Option<RepairWriter>, &Path)>,
) -> Result<Collected, RecordError> {
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    // Channel id -> (topic index in meta, id in the copy).
    let mut chans: BTreeMap<u16, (usize, u16)> = BTreeMap::new();
    let mut c = Collected {
        message_count: 0,
        bounds_ns: None,
        cut: None,
        damage: vec![],
        rosbag2_custom_data: None,
    };
    let werr = |tmp: &Path, source| RecordError::Write {
        path: tmp.to_path_buf(),
        lost: 0,
        source,
    };
    let end = scan(path, buf, OnDamage::Skip, |r| {
        match r {
            Record::Schema { header, data } => {
                schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(ch) => {
                let (type_name, encoding, data) = schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                let i = match meta.topics.iter().position(|t| t.name == ch.topic) {
                    Some(i) => i,
                    None => {
                        meta.topics.push(TopicEntry {
                            name: ch.topic.clone(),
                            type_name: type_name.clone(),
                            offered_qos_profiles: ch.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                            message_count: 0,
                        });
                        meta.topics.len() - 1
                    }
                };
                let mut id = ch.id;
                if let Some((w, tmp)) = copy.as_mut() {
                    let w = w.as_mut().expect("writer");
                    let s = if encoding.is_empty() && data.is_empty() && type_name.is_empty() {
                        0
                    } else {
                        w.add_schema(&type_name, &encoding, &data).map_err(|e| werr(tmp, e))?
                    };
                    id = w
                        .add_channel(s, &ch.topic, &ch.message_encoding, &ch.metadata)
                        .map_err(|e| werr(tmp, e))?;
                }
                chans.insert(ch.id, (i, id));
            }
            Record::Message { header, data } => {
                let Some(&(i, id)) = chans.get(&header.channel_id) else {
                    return Err(RecordError::NotABag {
                        path: path.into(),
                        reason: format!("message on unknown channel {}", header.channel_id),
                    });
                };
                meta.topics[i].message_count += 1;
                c.message_count += 1;
                c.bounds_ns = Some(match c.bounds_ns {
                    None => (header.log_time, header.log_time),
                    Some((s, e)) => (s.min(header.log_time), e.max(header.log_time)),
                });
                if let Some((w, tmp)) = copy.as_mut() {
                    let h = mcap::records::MessageHeader {
                        channel_id: id,
                        ..header
                    };
                    w.as_mut()
                        .expect("writer")
                        .write_to_known_channel(&h, &data)
                        .map_err(|e| werr(tmp, e))?;
                }
            }
            Record::Attachment { header, data, .. } => {
                if let Some((w, tmp)) = copy.as_mut() {
                    let a = mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data: Cow::Borrowed(&data),
                    };
                    w.as_mut().expect("writer").attach(&a).map_err(|e| werr(tmp, e))?;
                }
            }
            Record::Metadata(m) => {
                if m.name == "gearbox_sim" && meta.custom_data.is_empty() {
                    meta.custom_data = m.metadata.clone();
                }
                if m.name == "rosbag2" {
                    c.rosbag2_custom_data = m
                        .metadata
                        .get("serialized_metadata")
                        .and_then(|y| serde_yaml_ng::from_str::<serde_yaml_ng::Value>(y).ok())
                        .map(|v| custom_data_of(&v));
                }
                // The rosbag2 record is regenerated for the rewritten file.
                if m.name != "rosbag2" {
                    if let Some((w, tmp)) = copy.as_mut() {
                        w.as_mut()
                            .expect("writer")
                            .write_metadata(&m)
                            .map_err(|e| werr(tmp, e))?;
                    }
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    c.cut = end.cut;
    c.damage = end.damage;
    let (s, e) = c.bounds_ns.unwrap_or((0, 0));
    let rel = path.file_name().unwrap_or_default().to_string_lossy().into_owned();
    meta.files.push(FileEntry {
        path: rel,
        starting_time_ns: s,
        duration_ns: e - s,
        message_count: c.message_count,
    });
    Ok(c)
}
