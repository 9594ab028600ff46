//! Parameter sweeps for data sets (issue 13): the sweep file and its cases
//! ([`plan`]), and the manifest of what ran ([`manifest`]). The commands
//! that run a sweep and merge shards are `app::sweep`; docs/DATASETS.md
//! is the user's guide.

pub mod manifest;
pub mod plan;

pub use manifest::{merge, merge_inputs, read_manifest, MergeReport, Row, Status};
pub use plan::{Case, Draw, Parameter, Plan, Shard};

use std::path::PathBuf;
use thiserror::Error;

/// Errors of the sweep area.
#[derive(Debug, Error)]
pub enum SweepError {
    #[error("cannot read {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a valid sweep file: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: `{field}` {message}")]
    Field {
        path: PathBuf,
        field: String,
        message: String,
    },
    #[error("{0}")]
    Shard(String),
    #[error("cannot write {path}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error("{path}: {message}")]
    Csv { path: PathBuf, message: String },
    #[error(transparent)]
    Table(#[from] crate::columnar::TableError),
    #[error("{output} holds another sweep (sha256 {existing}; this one is {current}): use another --output")]
    OtherSweep {
        output: PathBuf,
        existing: String,
        current: String,
    },
    #[error("sweep-merge: {0}")]
    Merge(String),
}
