//! The bag writer: topics, splitting, wall-clock chunk flushing, the
//! write-failure policy and `metadata.yaml`.

use super::disk::{ChannelRecords, DiskFile};
use super::disk_io::FileIo;
use super::metadata::{write_atomically, BagMetadata, FileEntry, Qos, TopicEntry};
use super::{error_chain, RecordError};
use mcap::records::MessageHeader;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What happens when a write fails (disk full, file size limit, I/O error).
/// Either way the files keep what was flushed before (readable up to the
/// last complete chunk, repairable), `finish` still writes `metadata.yaml`
/// if it can, and every message not on disk is counted as lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnWriteError {
    /// `write` returns [`RecordError::Write`] once, then
    /// [`RecordError::Stopped`]: the caller should stop the simulation and
    /// call `finish`.
    #[default]
    Stop,
    /// `write` keeps returning `Ok`; recording is off from the failure on
    /// ([`BagWriter::failure`] says why) and the simulation goes on.
    Continue,
}

/// Chunk compression. Every MCAP reader we test (PyPI `mcap`, rosbags,
/// the mcap crate) and rosbag2's MCAP plugin read all three.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// zstd at this level (0: zstd's default, 3). Level 1, the default,
    /// compresses our float payloads as well as 3 does (1.752 against 1.756
    /// on a 51.2 kHz sensor bag) at 2.3 times the speed.
    Zstd { level: u32 },
    /// lz4 frames: the writing thread spends 22% fewer instructions than
    /// with zstd-1 (mcap's lz4 frames: a content checksum and per-write
    /// calls), files 9% larger.
    Lz4,
    /// No compression (as `ros2 bag record -s mcap` writes by default).
    None,
}

impl Default for ChunkCompression {
    fn default() -> Self {
        ChunkCompression::Zstd { level: 1 }
    }
}

impl ChunkCompression {
    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            ChunkCompression::Zstd { .. } => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::None => None,
        }
    }

    fn level(self) -> u32 {
        match self {
            ChunkCompression::Zstd { level } => level,
            _ => 0,
        }
    }
}

/// Recording settings.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// A chunk closes when its uncompressed content reaches this size.
    pub chunk_size_bytes: u64,
    /// A chunk closes at least this often (wall time), bounding what a
    /// killed process loses. `None`: by size only.
    pub flush_interval: Option<Duration>,
    /// `fsync` after each chunk flush (power-loss safety; costs a sync a second).
    pub sync_on_flush: bool,
    /// Start a new file before the current one would grow past this many
    /// bytes on disk, summary included. The compressed size of the open
    /// chunk is predicted from the bag's earlier chunks (with a 10% margin),
    /// so a file exceeds the limit only when one chunk alone does, or when a
    /// chunk compresses more than 10% worse than those before it. A file
    /// holds at least one message.
    pub max_file_size_bytes: Option<u64>,
    /// Start a new file when a message is this much (simulation time) past the file's first.
    pub max_file_duration_ns: Option<u64>,
    pub on_write_error: OnWriteError,
    /// How chunks are compressed.
    pub compression: ChunkCompression,
    /// `metadata.yaml` is written when the bag opens, at each split and at
    /// a chunk flush at least this long (wall time) after the last write, so
    /// a killed run leaves a bag that rosbag2 tools open without `repair`.
    pub metadata_interval: Duration,
    /// A program that runs `gearbox_sim::record::bag_io_main` as `PROGRAM __bag-io FILE`: it
    /// writes the files, so that a SIGKILL of this process cannot cut a write short (see
    /// `src/record/disk_io.rs`). `None`: written in this process. The binary sets itself.
    pub write_helper: Option<PathBuf>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            chunk_size_bytes: 1 << 20,
            flush_interval: Some(Duration::from_secs(1)),
            sync_on_flush: true,
            max_file_size_bytes: None,
            max_file_duration_ns: None,
            on_write_error: OnWriteError::Stop,
            compression: ChunkCompression::default(),
            metadata_interval: Duration::from_secs(5),
            write_helper: None,
        }
    }
}

/// How to reproduce the run: written into every file (attachment
/// `gearbox_sim/config.json`, metadata record `gearbox_sim`) and into
/// `metadata.yaml` `custom_data`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// `gearbox-sim <version>`.
    pub program_version: String,
    /// The resolved configuration, `serde_json` of [`crate::config::Config`].
    pub config_json: String,
    /// Seed of the run's randomness (a scenario's turbulent torque).
    pub seed: u64,
    /// The scenario that drove the run, if one.
    pub scenario: Option<RecordedScenario>,
}

/// A scenario as recorded: its file name and text in the `gearbox_sim`
/// metadata (`gearbox_sim.scenario_file`, `gearbox_sim.scenario_yaml`), and
/// attachments `gearbox_sim/scenario.yaml` plus `gearbox_sim/scenario/<name>`
/// for every file it reads (torque series), so the bag alone reproduces it.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedScenario {
    /// The scenario file as given.
    pub file: String,
    pub yaml: String,
    /// `(name as written in the scenario, bytes)` of the files it reads.
    pub files: Vec<(String, Vec<u8>)>,
}

impl RunInfo {
    pub fn for_config(cfg: &crate::config::Config, seed: u64) -> Self {
        RunInfo {
            program_version: format!("gearbox-sim {}", env!("CARGO_PKG_VERSION")),
            config_json: serde_json::to_string(cfg).expect("config serialises"),
            seed,
            scenario: None,
        }
    }

    fn entries(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::from([
            ("gearbox_sim.version".to_string(), self.program_version.clone()),
            ("gearbox_sim.seed".to_string(), self.seed.to_string()),
            ("gearbox_sim.config_json".to_string(), self.config_json.clone()),
            (
                "gearbox_sim.time_base".to_string(),
                "simulation time (log_time = publish_time = header stamp, ns)".to_string(),
            ),
        ]);
        if let Some(s) = &self.scenario {
            m.insert("gearbox_sim.scenario_file".to_string(), s.file.clone());
            m.insert("gearbox_sim.scenario_yaml".to_string(), s.yaml.clone());
        }
        m
    }
}

/// A topic of a [`BagWriter`] (the same in every file of the bag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(pub(crate) usize);

/// Lost-message count, readable from another thread (e.g. for `/diagnostics`).
#[derive(Debug, Clone, Default)]
pub struct LossCounter(Arc<AtomicU64>);

impl LossCounter {
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
    fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
}

/// What `finish` reports.
#[derive(Debug, Clone, PartialEq)]
pub struct BagSummary {
    pub dir: PathBuf,
    pub files: Vec<PathBuf>,
    /// Messages on disk.
    pub message_count: u64,
    pub lost_messages: u64,
    /// The write failure, if any.
    pub failure: Option<String>,
}

struct Topic {
    name: String,
    type_name: String,
    qos: Qos,
    schema: String,
    /// Committed (flushed) messages.
    count: u64,
    /// Committed in the open file.
    file_count: u64,
    /// In the open chunk.
    pending: u64,
    sequence: u32,
}

struct OpenFile {
    path: PathBuf,
    rel: String,
    mcap: mcap::Writer<DiskFile>,
    /// Bytes on disk (provisional summary included).
    size: Arc<AtomicU64>,
    /// What the provisional summary repeats.
    records: ChannelRecords,
    /// mcap channel id per topic.
    channels: Vec<u16>,
    /// Committed messages and their time bounds.
    count: u64,
    bounds_ns: Option<(u64, u64)>,
    /// Open chunk.
    pending: u64,
    pending_bounds_ns: Option<(u64, u64)>,
    chunk_bytes: u64,
    /// Bytes closing the file adds (see `BagWriter::close_reserve`).
    close_reserve: u64,
}

fn widen(b: Option<(u64, u64)>, t: u64) -> Option<(u64, u64)> {
    Some(match b {
        None => (t, t),
        Some((s, e)) => (s.min(t), e.max(t)),
    })
}

/// Writes a bag directory. Call [`finish`](Self::finish) to finalize.
pub struct BagWriter {
    dir: PathBuf,
    name: String,
    opts: RecordOptions,
    run: RunInfo,
    topics: Vec<Topic>,
    file: Option<OpenFile>,
    next_index: usize,
    closed: Vec<FileEntry>,
    last_flush: Instant,
    lost: LossCounter,
    failure: Option<String>,
    finished: bool,
    /// When `metadata.yaml` was last written, and whether topics changed since.
    last_metadata: Instant,
    metadata_stale: bool,
    /// Compressed bytes on disk per uncompressed chunk byte, over the bag's chunks so far.
    compressed_bytes: u64,
    uncompressed_bytes: u64,
}

/// Per-message record overhead inside a chunk (opcode, length, header) plus its index entry.
const MESSAGE_OVERHEAD_BYTES: u64 = 1 + 8 + 22 + 16;

impl BagWriter {
    /// Creates `dir` (which must not exist or be empty) and its first file.
    pub fn create(dir: impl AsRef<Path>, run: RunInfo, opts: RecordOptions) -> Result<Self, RecordError> {
        let dir = dir.as_ref().to_path_buf();
        if opts.chunk_size_bytes == 0
            || opts.max_file_duration_ns == Some(0)
            || opts.flush_interval == Some(Duration::ZERO)
        {
            return Err(RecordError::Options {
                path: dir,
                message: "chunk size, flush interval and split duration must be positive".into(),
            });
        }
        match std::fs::read_dir(&dir) {
            Ok(mut entries) => {
                if entries.next().is_some() {
                    return Err(RecordError::DirNotEmpty { path: dir });
                }
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                std::fs::create_dir_all(&dir).map_err(|source| RecordError::CreateDir {
                    path: dir.clone(),
                    source,
                })?;
            }
            Err(source) => return Err(RecordError::CreateDir { path: dir, source }),
        }
        let name = dir
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "bag".to_string());
        let mut w = BagWriter {
            dir,
            name,
            opts,
            run,
            topics: Vec::new(),
            file: None,
            next_index: 0,
            closed: Vec::new(),
            last_flush: Instant::now(),
            lost: LossCounter::default(),
            failure: None,
            finished: false,
            last_metadata: Instant::now(),
            metadata_stale: false,
            compressed_bytes: 0,
            uncompressed_bytes: 0,
        };
        w.file = Some(w.open_file()?);
        w.write_metadata_yaml().map_err(|source| RecordError::WriteMetadata {
            path: w.dir.join("metadata.yaml"),
            source,
        })?;
        Ok(w)
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Adds a topic (any time; it is in every later file too). Adding the
    /// same topic and type again returns the same id.
    pub fn add_topic(&mut self, name: &str, type_name: &str, qos: Qos) -> Result<ChannelId, RecordError> {
        if let Some(i) = self.topics.iter().position(|t| t.name == name) {
            let t = &self.topics[i];
            if t.type_name != type_name {
                return Err(RecordError::TopicTypeConflict {
                    topic: name.into(),
                    existing: t.type_name.clone(),
                    requested: type_name.into(),
                });
            }
            return Ok(ChannelId(i));
        }
        let schema = crate::msgdef::schema_text(type_name).map_err(|source| RecordError::UnknownType {
            topic: name.into(),
            type_name: type_name.into(),
            source,
        })?;
        self.topics.push(Topic {
            name: name.into(),
            type_name: type_name.into(),
            qos,
            schema,
            count: 0,
            file_count: 0,
            pending: 0,
            sequence: 0,
        });
        let i = self.topics.len() - 1;
        self.metadata_stale = true;
        let reserve = self.close_reserve();
        if let Some(f) = self.file.as_mut() {
            f.close_reserve = reserve;
            match add_channel(&mut f.mcap, &f.records, &self.topics[i]) {
                Ok(id) => f.channels.push(id),
                Err(e) => return self.fail(e, 0).map(|_| ChannelId(i)),
            }
        }
        Ok(ChannelId(i))
    }

    /// Records one message: `time_ns` (simulation time) is its log and
    /// publish time; `payload` is CDR with the encapsulation header.
    pub fn write(&mut self, ch: ChannelId, time_ns: u64, payload: &[u8]) -> Result<(), RecordError> {
        if self.file.is_none() {
            self.lost.add(1);
            return match self.opts.on_write_error {
                OnWriteError::Stop => Err(RecordError::Stopped { path: self.dir.clone() }),
                OnWriteError::Continue => Ok(()),
            };
        }
        let bytes = payload.len() as u64 + MESSAGE_OVERHEAD_BYTES;
        if self.over_size(bytes) && self.file.as_ref().is_some_and(|f| f.pending > 0) {
            // Commit the open chunk: the split decision is then made on bytes on disk.
            self.flush()?;
            if self.file.is_none() {
                return self.write(ch, time_ns, payload);
            }
        }
        if self.split_due(time_ns) || self.over_size(bytes) {
            self.split()?;
            if self.file.is_none() {
                return self.write(ch, time_ns, payload);
            }
        }
        let f = self.file.as_mut().expect("open file");
        let t = &mut self.topics[ch.0];
        let header = MessageHeader {
            channel_id: f.channels[ch.0],
            sequence: t.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        if let Err(e) = f.mcap.write_to_known_channel(&header, payload) {
            return self.fail(e, 1);
        }
        t.sequence = t.sequence.wrapping_add(1);
        t.pending += 1;
        f.pending += 1;
        f.pending_bounds_ns = widen(f.pending_bounds_ns, time_ns);
        f.chunk_bytes += bytes;
        if f.chunk_bytes >= self.opts.chunk_size_bytes
            || self.opts.flush_interval.is_some_and(|i| self.last_flush.elapsed() >= i)
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and flushes it to the file (and fsyncs, if
    /// set); refreshes `metadata.yaml` when it is due.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        let Some(f) = self.file.as_mut() else { return Ok(()) };
        self.last_flush = Instant::now();
        let before = f.size.load(Ordering::Relaxed);
        if let Err(e) = f.mcap.flush() {
            return self.fail(e, 0);
        }
        if f.chunk_bytes > 0 {
            self.compressed_bytes += f.size.load(Ordering::Relaxed).saturating_sub(before);
            self.uncompressed_bytes += f.chunk_bytes;
        }
        f.count += f.pending;
        f.pending = 0;
        if let Some((s, e)) = f.pending_bounds_ns.take() {
            f.bounds_ns = widen(widen(f.bounds_ns, s), e);
        }
        f.chunk_bytes = 0;
        for t in &mut self.topics {
            t.count += t.pending;
            t.file_count += t.pending;
            t.pending = 0;
        }
        if self.metadata_stale || self.last_metadata.elapsed() >= self.opts.metadata_interval {
            // A refresh that fails keeps the previous metadata.yaml, which still opens; finish writes it for good.
            let _ = self.write_metadata_yaml();
        }
        Ok(())
    }

    /// Messages not recorded so far.
    pub fn lost_messages(&self) -> u64 {
        self.lost.get()
    }

    /// A handle on the lost-message count for another thread.
    pub fn loss_counter(&self) -> LossCounter {
        self.lost.clone()
    }

    /// The first write failure (with its OS cause and file), if recording has stopped.
    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }

    /// Finalizes the open file (summary, indexes, statistics, `rosbag2`
    /// metadata record) and writes `metadata.yaml`. When that fails after an
    /// earlier write failure, the error leads with the earlier one
    /// ([`RecordError::AfterFailure`]).
    pub fn finish(mut self) -> Result<BagSummary, RecordError> {
        self.finish_impl()
    }

    fn finish_impl(&mut self) -> Result<BagSummary, RecordError> {
        self.finished = true;
        if self.file.is_some() {
            // A close failure is counted and reported in the summary; metadata.yaml is still written.
            let _ = self.close_file();
        }
        let meta = self.metadata(None);
        let path = self.dir.join("metadata.yaml");
        if let Err(source) = write_atomically(&path, meta.to_yaml().as_bytes()) {
            let e = RecordError::WriteMetadata { path, source };
            return Err(match &self.failure {
                None => e,
                Some(first) => RecordError::AfterFailure {
                    first: first.clone(),
                    source: Box::new(e),
                },
            });
        }
        Ok(BagSummary {
            dir: self.dir.clone(),
            files: self.closed.iter().map(|f| self.dir.join(&f.path)).collect(),
            message_count: meta.message_count(),
            lost_messages: self.lost.get(),
            failure: self.failure.clone(),
        })
    }

    /// The provisional `metadata.yaml`: what is on disk now, the open file included.
    fn write_metadata_yaml(&mut self) -> io::Result<()> {
        self.last_metadata = Instant::now();
        let current = self.file.as_ref().map(|f| {
            let (s, e) = f.bounds_ns.unwrap_or((0, 0));
            FileEntry {
                path: f.rel.clone(),
                starting_time_ns: s,
                duration_ns: e - s,
                message_count: f.count,
            }
        });
        let meta = self.metadata(current);
        write_atomically(&self.dir.join("metadata.yaml"), meta.to_yaml().as_bytes())?;
        self.metadata_stale = false;
        Ok(())
    }

    fn metadata(&self, current: Option<FileEntry>) -> BagMetadata {
        let mut custom_data = self.run.entries();
        custom_data.insert("gearbox_sim.lost_messages".into(), self.lost.get().to_string());
        if let Some(f) = &self.failure {
            custom_data.insert("gearbox_sim.write_failure".into(), f.clone());
        }
        BagMetadata {
            topics: self
                .topics
                .iter()
                .map(|t| TopicEntry {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    offered_qos_profiles: t.qos.profiles_yaml(),
                    message_count: t.count,
                })
                .collect(),
            files: self.closed.iter().cloned().chain(current).collect(),
            custom_data,
        }
    }

    fn split_due(&self, time_ns: u64) -> bool {
        let Some(f) = self.file.as_ref() else { return false };
        let start = f.bounds_ns.or(f.pending_bounds_ns).map(|b| b.0);
        matches!((self.opts.max_file_duration_ns, start), (Some(d), Some(s)) if time_ns >= s.saturating_add(d))
    }

    /// Would the open file, closed after one more message of `bytes`
    /// (uncompressed), exceed `max_file_size_bytes`? Never for an empty file.
    fn over_size(&self, bytes: u64) -> bool {
        let (Some(max), Some(f)) = (self.opts.max_file_size_bytes, self.file.as_ref()) else {
            return false;
        };
        if f.count + f.pending == 0 {
            return false;
        }
        let chunk = f.chunk_bytes + bytes;
        // Unknown before the first chunk: assume no compression.
        let compressed = if self.uncompressed_bytes == 0 {
            chunk
        } else {
            (chunk as f64 * 1.1 * self.compressed_bytes as f64 / self.uncompressed_bytes as f64) as u64
        };
        let chunk_records = 100 + 24 * self.topics.len() as u64;
        f.size.load(Ordering::Relaxed) + compressed + chunk_records + f.close_reserve > max
    }

    fn split(&mut self) -> Result<(), RecordError> {
        self.close_file()?;
        match self.open_file() {
            Ok(f) => {
                self.file = Some(f);
                // The new file is listed at once.
                let _ = self.write_metadata_yaml();
                Ok(())
            }
            Err(e) => {
                self.failure.get_or_insert_with(|| error_chain(&e));
                match self.opts.on_write_error {
                    OnWriteError::Stop => Err(e),
                    OnWriteError::Continue => Ok(()),
                }
            }
        }
    }

    fn close_file(&mut self) -> Result<(), RecordError> {
        self.flush()?;
        let Some(f) = self.file.as_ref() else { return Ok(()) };
        let (s, e) = f.bounds_ns.unwrap_or((0, 0));
        let entry = FileEntry {
            path: f.rel.clone(),
            starting_time_ns: s,
            duration_ns: e - s,
            message_count: f.count,
        };
        let serialized = self.metadata(Some(entry.clone())).yaml_body("");
        let mut f = self.file.take().expect("open file");
        let closed = (|| {
            f.mcap.write_metadata(&mcap::records::Metadata {
                name: "rosbag2".into(),
                metadata: BTreeMap::from([("serialized_metadata".to_string(), serialized)]),
            })?;
            f.mcap.finish()?;
            f.mcap.into_inner().finish().map_err(mcap::McapError::from)
        })();
        self.closed.push(entry);
        if let Err(source) = closed {
            let lost = self.lost.get();
            self.failure
                .get_or_insert_with(|| format!("cannot finalize {}: {}", f.path.display(), error_chain(&source)));
            return match self.opts.on_write_error {
                OnWriteError::Stop => Err(RecordError::Write {
                    path: f.path,
                    lost,
                    source,
                }),
                OnWriteError::Continue => Ok(()),
            };
        }
        Ok(())
    }

    fn open_file(&mut self) -> Result<OpenFile, RecordError> {
        let rel = format!("{}_{}.mcap", self.name, self.next_index);
        let path = self.dir.join(&rel);
        self.next_index += 1;
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|source| RecordError::CreateFile {
                path: path.clone(),
                source,
            })?;
        let io =
            FileIo::open(file, &path, self.opts.write_helper.as_deref()).map_err(|source| RecordError::CreateFile {
                path: path.clone(),
                source,
            })?;
        let size = Arc::new(AtomicU64::new(0));
        let records = ChannelRecords::default();
        let disk = DiskFile::new(io, size.clone(), self.opts.sync_on_flush, records.clone());
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("{} (mcap-rust {})", self.run.program_version, mcap::VERSION))
            .compression(self.opts.compression.mcap())
            .compression_level(self.opts.compression.level())
            // Compress in the recording thread: predictable cost, no worker threads to compete with the simulation.
            .compression_threads(0)
            // Chunks are closed by this writer (size and wall clock), so it knows which messages are on disk.
            .chunk_size(None)
            // Buffered chunks: a chunk reaches the file whole, in one write with its provisional summary.
            .disable_seeking(true);
        let write_err = |path: &Path, source| RecordError::Write {
            path: path.to_path_buf(),
            lost: self.lost.get(),
            source,
        };
        let mut mcap = mcap::Writer::with_options(disk, opts).map_err(|e| write_err(&path, e))?;
        let start = (|| {
            mcap.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: "gearbox_sim/config.json".into(),
                media_type: "application/json".into(),
                data: Cow::Borrowed(self.run.config_json.as_bytes()),
            })?;
            if let Some(s) = &self.run.scenario {
                mcap.attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: "gearbox_sim/scenario.yaml".into(),
                    media_type: "application/yaml".into(),
                    data: Cow::Borrowed(s.yaml.as_bytes()),
                })?;
                for (name, bytes) in &s.files {
                    mcap.attach(&mcap::Attachment {
                        log_time: 0,
                        create_time: 0,
                        name: format!("gearbox_sim/scenario/{name}"),
                        media_type: "text/csv".into(),
                        data: Cow::Borrowed(bytes),
                    })?;
                }
            }
            mcap.write_metadata(&mcap::records::Metadata {
                name: "gearbox_sim".into(),
                metadata: self.run.entries(),
            })?;
            // On disk at once: a valid (empty) MCAP file from the start.
            mcap.flush()?;
            // The channel records go into the first chunk (and at once into the provisional summary).
            let mut channels = Vec::with_capacity(self.topics.len());
            for t in &self.topics {
                channels.push(add_channel(&mut mcap, &records, t)?);
            }
            Ok::<_, mcap::McapError>(channels)
        })();
        let channels = start.map_err(|e| write_err(&path, e))?;
        for t in &mut self.topics {
            t.file_count = 0;
        }
        Ok(OpenFile {
            path,
            rel,
            mcap,
            size,
            records,
            channels,
            count: 0,
            bounds_ns: None,
            pending: 0,
            pending_bounds_ns: None,
            chunk_bytes: 0,
            close_reserve: self.close_reserve(),
        })
    }

    /// What closing a file adds besides its provisional summary: the
    /// `rosbag2` metadata record, attachment and metadata indexes, summary offsets.
    fn close_reserve(&self) -> u64 {
        self.metadata(None).yaml_body("").len() as u64 + 1024
    }

    /// Stops recording after `source`: messages of the open chunk (and
    /// `extra` more) are lost; what was flushed stays in the file.
    fn fail(&mut self, source: mcap::McapError, extra: u64) -> Result<(), RecordError> {
        let f = self.file.take().expect("open file");
        let attempted = f.count + f.pending + extra;
        let path = f.path.clone();
        let rel = f.rel.clone();
        let (mut count, mut bounds) = (f.count, f.bounds_ns);
        // Dropping a failed mcap writer writes nothing more (the file keeps its last provisional summary).
        drop(f);
        // What is readable now is what counts: read the file back once.
        if let Ok(r) = super::read::readable(&path) {
            count = r.total;
            bounds = r.bounds_ns;
            for t in &mut self.topics {
                t.count = t.count - t.file_count + r.per_topic.get(&t.name).copied().unwrap_or(0);
            }
        }
        for t in &mut self.topics {
            t.pending = 0;
            t.file_count = 0;
        }
        self.lost.add(attempted.saturating_sub(count));
        let (s, e) = bounds.unwrap_or((0, 0));
        self.closed.push(FileEntry {
            path: rel,
            starting_time_ns: s,
            duration_ns: e - s,
            message_count: count,
        });
        // The first failure is the cause; later ones (metadata.yaml on a full disk) are added at finish.
        self.failure
            .get_or_insert_with(|| format!("cannot write {}: {}", path.display(), error_chain(&source)));
        match self.opts.on_write_error {
            OnWriteError::Stop => Err(RecordError::Write {
                path,
                lost: self.lost.get(),
                source,
            }),
            OnWriteError::Continue => Ok(()),
        }
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish_impl();
        }
    }
}

fn add_channel(mcap: &mut mcap::Writer<DiskFile>, records: &ChannelRecords, t: &Topic) -> Result<u16, mcap::McapError> {
    let schema = mcap.add_schema(&t.type_name, "ros2msg", t.schema.as_bytes())?;
    let meta = BTreeMap::from([
        ("offered_qos_profiles".to_string(), t.qos.profiles_yaml()),
        ("topic_type_hash".to_string(), super::metadata::type_hash(&t.type_name)),
    ]);
    let id = mcap.add_channel(schema, &t.name, "cdr", &meta)?;
    records.add_schema(schema, &t.type_name, "ros2msg", t.schema.as_bytes());
    records.add_channel(&mcap::records::Channel {
        id,
        schema_id: schema,
        topic: t.name.clone(),
        message_encoding: "cdr".into(),
        metadata: meta,
    });
    Ok(id)
}
