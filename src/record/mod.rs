//! Recording: rosbag2-compatible MCAP bags (`ros2 bag record -s mcap`
//! layout), crash-safe, with `info` and `repair`.
//!
//! A bag is a directory `<dir>/` holding `metadata.yaml` (rosbag2 bag
//! metadata, version 8 as ROS 2 Jazzy writes it) and `<name>_0.mcap`,
//! `<name>_1.mcap`, ... where `<name>` is the directory's base name.
//!
//! Every MCAP file: profile `ros2`; one schema per type named
//! `pkg/msg/Type`, encoding `ros2msg`, data the full definition with its
//! dependencies ([`crate::msgdef::schema_text`]); channels with message
//! encoding `cdr` and metadata `offered_qos_profiles` and `topic_type_hash`
//! (the type's REP 2016 RIHS01 hash, as `metadata.yaml`'s
//! `type_description_hash`); payloads CDR little-endian with the
//! encapsulation header; chunks compressed as [`ChunkCompression`] says
//! (zstd level 1 by default, lz4, or none); message indexes, chunk indexes,
//! statistics and summary. Each file is self-contained: schemas, channels,
//! the `gearbox_sim/config.json` attachment and the `gearbox_sim` metadata
//! record (program version, seed, configuration) are written at its start,
//! so even a file cut by SIGKILL says how to reproduce it; the `rosbag2`
//! metadata record (`serialized_metadata`) is written when a file closes.
//!
//! **Time base**: a message's `log_time` and `publish_time` are the
//! simulation time of its sample in nanoseconds (the same value as its
//! header stamp and as `/clock`), not wall time. A bag therefore starts near
//! the epoch (1970-01-01T00:00:00.001 for the first 1 kHz tick).
//!
//! **Durability**: chunks are closed by uncompressed size and at least every
//! `flush_interval` of *wall* time (1 s by default) and written whole
//! (buffered chunk mode), so a killed process leaves a file that is
//! readable up to its last complete chunk; [`repair`] rewrites it into a
//! complete file and regenerates `metadata.yaml`. With
//! [`RecordOptions::write_helper`] (the program's own recordings) a helper
//! process makes the writes, so a SIGKILL cannot cut one short; a reader
//! that wants the last chunk of a killed recorder waits for a shared `flock`
//! on the file (`src/record/disk_io.rs`). [`BagWriter::finish`]
//! finalizes every file and `metadata.yaml`; `Drop` only tries it best-effort.
//!
//! **Write failures** (disk full, unwritable directory): see
//! [`OnWriteError`]; lost messages are counted ([`BagWriter::lost_messages`],
//! [`LossCounter`] for another thread, e.g. `/diagnostics`) and written into
//! `metadata.yaml` `custom_data` (`gearbox_sim.lost_messages`) at finish.

mod disk;
mod disk_io;
mod metadata;
pub(crate) mod read;
mod sensors;
mod sink;
mod writer;

pub use disk_io::{helper_main as bag_io_main, HELPER_ARG as BAG_IO_ARG};
pub use metadata::{Durability, History, Qos, Reliability};
pub use read::{
    bag_files, decode_cdr, info, repair, BagInfo, Damage, FileInfo, RepairReport, RepairedFile, TopicInfo,
    WedgingEvents,
};
pub use sensors::SensorTopics;
pub use sink::{dof_names, SinkOptions, TelemetryRecorder, TELEMETRY_TOPICS};
pub use writer::{
    BagSummary, BagWriter, ChannelId, ChunkCompression, LossCounter, OnWriteError, RecordOptions, RecordedScenario,
    RunInfo,
};

use std::path::PathBuf;
use thiserror::Error;

/// Errors of the recording area.
#[derive(Debug, Error)]
pub enum RecordError {
    #[error("cannot create bag directory {path}")]
    CreateDir { path: PathBuf, source: std::io::Error },
    #[error("bag directory {path} already exists and is not empty")]
    DirNotEmpty { path: PathBuf },
    #[error("cannot create {path}")]
    CreateFile { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path} ({lost} messages lost so far)")]
    Write {
        path: PathBuf,
        lost: u64,
        source: mcap::McapError,
    },
    #[error("recording to {path} stopped after an earlier write failure")]
    Stopped { path: PathBuf },
    #[error("cannot write {path}")]
    WriteMetadata { path: PathBuf, source: std::io::Error },
    #[error("cannot start the thread that writes {path}")]
    Thread { path: PathBuf, source: std::io::Error },
    /// A later failure (finishing the bag) after `first`, the cause.
    #[error("{first}; then")]
    AfterFailure { first: String, source: Box<RecordError> },
    #[error("{path} is still being written (a recorder holds its lock); refusing to rewrite it")]
    BeingWritten { path: PathBuf },
    #[error("{path} is not an MCAP file (it does not start with the MCAP magic); refusing to rewrite it")]
    NotMcap { path: PathBuf },
    #[error("topic {topic}: CDR encoding failed")]
    Encode { topic: String, source: cdr_encoding::Error },
    #[error("topic {topic}: no definition for type {type_name}")]
    UnknownType {
        topic: String,
        type_name: String,
        source: crate::msgdef::MsgDefError,
    },
    #[error("topic {topic} is already recorded with type {existing}, not {requested}")]
    TopicTypeConflict {
        topic: String,
        existing: String,
        requested: String,
    },
    #[error("too many topics for one MCAP file")]
    TooManyTopics,
    #[error("cannot read {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a readable MCAP file")]
    Mcap { path: PathBuf, source: mcap::McapError },
    /// A damaged region of a file (a reader that stops at damage: `replay`).
    #[error("{path}: damaged {damage}")]
    Damaged { path: PathBuf, damage: read::Damage },
    #[error("{path}: not a bag ({reason})")]
    NotABag { path: PathBuf, reason: String },
    #[error("{path}: message {index} on {topic} does not decode as {type_name}")]
    Decode {
        path: PathBuf,
        topic: String,
        type_name: String,
        index: u64,
        source: cdr_encoding::Error,
    },
    #[error("{path}: invalid option: {message}")]
    Options { path: PathBuf, message: String },
}

/// `e` and its sources, `: `-separated: what an error message shows
/// (for example "cannot write F: I/O error ...: No space left on device (os error 28)").
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s.push_str(": ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}

/// Serializes `msg` as CDR little-endian with the encapsulation header into
/// `buf` (cleared first), reusing its capacity; byte for byte what
/// [`crate::ros::wire::to_cdr`] returns.
pub fn encode_cdr<T: serde::Serialize>(msg: &T, buf: &mut Vec<u8>) -> Result<(), cdr_encoding::Error> {
    buf.clear();
    buf.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    // Alignment counts from the serializer's start, i.e. after the header, as CDR requires.
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *buf, msg)
}
