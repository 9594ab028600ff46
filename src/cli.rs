//! Command line: subcommands and flags (clap), plus ROS 2's `--ros-args`
//! section, which is split off first and parsed by ROS 2's rules.

use crate::config::ConfigSource;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "gearbox-sim",
    version,
    about = "Real-time nonlinear planetary gearbox simulator for ROS 2"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Args, Clone, Default)]
pub struct ConfigArgs {
    /// ROS 2 parameter YAML (default: the embedded paper example).
    #[arg(long, value_name = "FILE", global = true)]
    pub config: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Natural frequencies and mode types of the linearised system.
    Modes {
        #[command(flatten)]
        config: ConfigArgs,
        /// JSON: [{"mode", "frequency_hz", "kind"}] ascending.
        #[arg(long)]
        json: bool,
    },
    /// Quasi-static equilibrium and per-mesh forces.
    Static {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        json: bool,
        /// Carrier-cycle sweep with this many points (time-varying
        /// stiffness, gravity rotating): reports wedging intervals.
        #[arg(long, value_name = "POINTS")]
        sweep: Option<usize>,
    },
    /// The fully resolved configuration in SI.
    Config {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        json: bool,
    },
    /// The real-time ROS 2 node: publishes the gearbox, takes load commands.
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        /// Stop after this much simulated time (s); default: the scenario's
        /// `duration_s`, else until SIGINT/SIGTERM.
        #[arg(long, value_name = "SECS")]
        duration: Option<f64>,
        /// Drive the loads and faults from this scenario file (docs/SCENARIOS.md);
        /// commands received over ROS 2 act on top of it.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// No status line on the terminal.
        #[arg(long)]
        quiet: bool,
        /// Start paused (resume or step through the services).
        #[arg(long)]
        paused: bool,
        /// Write the end-of-run report (JSON) here.
        #[arg(long, value_name = "FILE")]
        report_json: Option<PathBuf>,
        /// Record to this bag directory (default: bags/gearbox_<UTC time>/).
        #[arg(long, value_name = "DIR", conflicts_with = "no_record")]
        record: Option<PathBuf>,
        /// Do not record.
        #[arg(long)]
        no_record: bool,
        /// Stream live to Rerun: spawn a viewer, connect to a running one, or save an .rrd.
        #[arg(long, value_enum, value_name = "MODE")]
        rerun: Option<RerunMode>,
        /// With `--rerun connect`: the viewer's URL.
        #[arg(long, value_name = "URL", default_value = "rerun+http://127.0.0.1:9876/proxy")]
        rerun_url: String,
        /// With `--rerun save`: the .rrd to write.
        #[arg(long, value_name = "OUT.rrd", default_value = "gearbox_live.rrd")]
        rerun_out: PathBuf,
        #[command(flatten)]
        recording: RecordArgs,
        #[command(flatten)]
        realtime: RealtimeArgs,
    },
    /// Simulate as fast as possible and summarise.
    Simulate {
        #[command(flatten)]
        config: ConfigArgs,
        /// Simulated time (s); may be left out when the scenario gives `duration_s`.
        #[arg(long, value_name = "SECS")]
        duration: Option<f64>,
        /// Drive the loads and faults from this scenario file (docs/SCENARIOS.md).
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Write the summary as JSON here.
        #[arg(long, value_name = "FILE")]
        summary_json: Option<PathBuf>,
        /// Write the telemetry of every tick as CSV here.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// Record a rosbag2 MCAP bag into this directory (must not exist or be empty).
        #[arg(long, value_name = "DIR")]
        output: Option<PathBuf>,
        #[command(flatten)]
        record: RecordArgs,
    },
    /// Runs a sweep file (grid or seeded random sample of parameters): one
    /// bag per case, a manifest (CSV and Parquet), resumable, shardable
    /// (docs/DATASETS.md).
    Sweep {
        /// The sweep file (YAML; launch_configs/sweeps/ has examples).
        file: PathBuf,
        /// Output directory (bags/, manifest); rerunning into it resumes.
        #[arg(long, value_name = "DIR")]
        output: PathBuf,
        /// Cases run at once, one worker thread each (default: every core).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        jobs: Option<u64>,
        /// Run only shard i of n (case k belongs to shard k mod n), or `auto`:
        /// from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX (Kubernetes).
        #[arg(long, value_name = "i/n|auto", value_parser = parse_shard)]
        shard: Option<crate::app::ShardArg>,
        /// With `--shard auto`: the number of shards (default: SLURM_ARRAY_TASK_COUNT).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
        shards: Option<u64>,
    },
    /// Merges the shard manifests of a sweep into one manifest (CSV and
    /// Parquet), checking they are of the same sweep and hold every case once.
    SweepMerge {
        /// Shard manifests (.csv), or directories holding `manifest.shard-*-of-*.csv`.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Where to write manifest.csv and manifest.parquet (default: the one input directory).
        #[arg(long, value_name = "DIR")]
        output: Option<PathBuf>,
    },
    /// Exports a bag's signals to Parquet: one table per rate (ticks,
    /// vibration), units in the column names (docs/DATASETS.md).
    Export {
        /// Bag directory.
        bag: PathBuf,
        /// Output directory for the tables.
        #[arg(long, value_name = "OUT")]
        parquet: PathBuf,
    },
    /// Summary of a bag like `ros2 bag info`: duration, topics, types,
    /// counts, rates, wedging events found.
    Info {
        /// Bag directory.
        bag: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Rewrites the files of a bag cut by a killed process into complete
    /// ones (every message up to the last complete chunk) and regenerates
    /// metadata.yaml.
    Repair {
        /// Bag directory.
        bag: PathBuf,
    },
    /// Replays a bag in Rerun: gear-set schematic in the carrier frame,
    /// tooth forces, bearing loads, load sharing, contact states, wedging
    /// events, vibration and commands, on a ready-made layout.
    #[command(group(clap::ArgGroup::new("sink").required(true).args(["save", "spawn", "connect"])))]
    Replay {
        /// Bag directory (or one .mcap file of a bag).
        bag: PathBuf,
        /// Write a Rerun recording here (open it with `rerun OUT.rrd`).
        #[arg(long, value_name = "OUT.rrd")]
        save: Option<PathBuf>,
        /// Start a Rerun viewer (`rerun` on PATH) and stream to it.
        #[arg(long)]
        spawn: bool,
        /// Stream to a running viewer (default URL: the viewer's default gRPC port).
        #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
        connect: Option<String>,
        /// Displacements are drawn this many times larger in the schematic.
        #[arg(long, value_name = "FACTOR", default_value_t = 100.0)]
        exaggeration: f64,
        /// Schematic frames per second of simulation time (0 = every tick).
        #[arg(long, value_name = "HZ", default_value_t = 200.0)]
        schematic_rate_hz: f64,
    },
}

fn parse_shard(s: &str) -> Result<crate::app::ShardArg, String> {
    if s == "auto" {
        return Ok(crate::app::ShardArg::Auto);
    }
    crate::sweep::Shard::parse(s)
        .map(crate::app::ShardArg::Fixed)
        .map_err(|e| e.to_string())
}

/// Where `run --rerun` streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RerunMode {
    Spawn,
    Connect,
    Save,
}

/// How to record (shared by the commands that record).
#[derive(Debug, Args, Clone)]
pub struct RecordArgs {
    /// Record every tick (default) or at this lower rate (must divide the tick rate).
    #[arg(long, value_name = "HZ")]
    pub record_rate_hz: Option<f64>,
    /// Close a chunk at least this often (wall time): what a killed process can lose.
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    pub flush_interval_ms: u64,
    /// Split: start a new file before the current one would pass this many
    /// MiB on disk, summary included (rosbag2's `-b` splits only after a
    /// file has passed its limit). The open chunk's compressed size is
    /// predicted from earlier chunks, so a file passes the limit only when
    /// a single chunk does, or compresses >10% worse than the ones before.
    #[arg(long, value_name = "MIB")]
    pub max_file_size_mib: Option<u64>,
    /// Start a new file after this much simulated time.
    #[arg(long, value_name = "SECS")]
    pub max_file_duration_secs: Option<f64>,
    /// On a write failure: stop the simulation, or continue without recording.
    #[arg(long, value_enum, default_value = "stop")]
    pub on_write_error: OnWriteErrorArg,
    /// Topic namespace of the telemetry topics.
    #[arg(long, value_name = "NS", default_value = "/gearbox")]
    pub namespace: String,
    /// `run`'s topic remaps, resolved (see `SinkOptions::remaps`).
    #[arg(skip)]
    pub remaps: Vec<(String, String)>,
    /// Record only topics matching these patterns (`*` wildcard; repeatable).
    #[arg(long = "include", value_name = "TOPIC")]
    pub include: Vec<String>,
    /// Do not record topics matching these patterns (repeatable).
    #[arg(long = "exclude", value_name = "TOPIC")]
    pub exclude: Vec<String>,
    /// Seed of the run's randomness (the scenario's turbulence), recorded
    /// with it; default: the scenario's `seed`, else 0.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Do not fsync after each chunk flush.
    #[arg(long)]
    pub no_sync: bool,
    /// Chunk compression: zstd (level 1), lz4 (22% less work for the
    /// writing thread, files 9% larger) or none.
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: CompressionArg,
}

/// `--compression`, and a sweep file's `compression`.
#[derive(Debug, Clone, Copy, Default, PartialEq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CompressionArg {
    #[default]
    Zstd,
    Lz4,
    None,
}

/// Real-time placement of `run` (what was applied is in `/diagnostics`).
#[derive(Debug, Args, Clone, Copy)]
pub struct RealtimeArgs {
    /// CPU of the physics thread: `auto` (the last one, every other thread of
    /// the process kept off it, when two or more are available), `off`, or a number.
    #[arg(long, value_name = "auto|off|N", env = "GEARBOX_PHYSICS_CPU", default_value = "auto")]
    pub physics_cpu: crate::node::rt::PhysicsCpu,
    /// Lock the process's memory against page faults: `auto` (when permitted) or `off`.
    #[arg(long, value_name = "auto|off", env = "GEARBOX_MEMORY_LOCK", default_value = "auto")]
    pub memory_lock: crate::node::rt::MemoryLock,
}

impl RealtimeArgs {
    pub fn options(&self) -> crate::node::rt::RealtimeOptions {
        crate::node::rt::RealtimeOptions {
            physics_cpu: self.physics_cpu,
            memory_lock: self.memory_lock,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum OnWriteErrorArg {
    Stop,
    Continue,
}

impl RecordArgs {
    /// The recorder settings for a run ticking at `tick_rate_hz`.
    pub fn options(
        &self,
        tick_rate_hz: f64,
    ) -> Result<(crate::record::SinkOptions, crate::record::RecordOptions), String> {
        use crate::record::{ChunkCompression, OnWriteError, RecordOptions, SinkOptions};
        let every_ticks = match self.record_rate_hz {
            None => 1,
            Some(r) => SinkOptions::every_ticks_for(tick_rate_hz, r)
                .ok_or_else(|| format!("--record-rate-hz {r} must divide the tick rate {tick_rate_hz} Hz"))?,
        };
        if self.flush_interval_ms == 0 {
            return Err("--flush-interval-ms must be positive".into());
        }
        let sink = SinkOptions {
            namespace: self.namespace.clone(),
            remaps: self.remaps.clone(),
            every_ticks,
            include: self.include.clone(),
            exclude: self.exclude.clone(),
            ..Default::default()
        };
        let rec = RecordOptions {
            flush_interval: Some(std::time::Duration::from_millis(self.flush_interval_ms)),
            sync_on_flush: !self.no_sync,
            max_file_size_bytes: self.max_file_size_mib.map(|m| m << 20),
            max_file_duration_ns: self.max_file_duration_secs.map(|s| (s * 1e9).round() as u64),
            on_write_error: match self.on_write_error {
                OnWriteErrorArg::Stop => OnWriteError::Stop,
                OnWriteErrorArg::Continue => OnWriteError::Continue,
            },
            compression: match self.compression {
                CompressionArg::Zstd => ChunkCompression::default(),
                CompressionArg::Lz4 => ChunkCompression::Lz4,
                CompressionArg::None => ChunkCompression::None,
            },
            ..Default::default()
        };
        Ok((sink, rec))
    }
}

/// What followed `--ros-args` (up to `--` or the end).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value` in order.
    pub params: Vec<String>,
    /// `--params-file F` in order.
    pub params_files: Vec<PathBuf>,
    /// `-r from:=to` remappings (`__ns`, `__node` and topic remaps).
    pub remaps: Vec<(String, String)>,
    /// `--log-level LEVEL`.
    pub log_level: Option<String>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RosArgsError {
    #[error("--ros-args: `{0}` needs a value")]
    MissingValue(String),
    #[error("--ros-args: remap `{0}` is not from:=to")]
    BadRemap(String),
    #[error("--ros-args: unsupported argument `{0}` (supported: -p/--param, --params-file, -r/--remap, --log-level)")]
    Unsupported(String),
}

/// Splits `argv` into the program's own arguments and the ROS 2 section(s).
pub fn split_ros_args(argv: Vec<String>) -> Result<(Vec<String>, RosArgs), RosArgsError> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut it = argv.into_iter();
    while let Some(a) = it.next() {
        if a != "--ros-args" {
            own.push(a);
            continue;
        }
        while let Some(r) = it.next() {
            let mut value = |name: &str| it.next().ok_or_else(|| RosArgsError::MissingValue(name.to_string()));
            match r.as_str() {
                "--" => break,
                "--ros-args" => {}
                "-p" | "--param" => ros.params.push(value(&r)?),
                "--params-file" => ros.params_files.push(PathBuf::from(value(&r)?)),
                "-r" | "--remap" => {
                    let v = value(&r)?;
                    let (from, to) = v.split_once(":=").ok_or_else(|| RosArgsError::BadRemap(v.clone()))?;
                    ros.remaps.push((from.to_string(), to.to_string()));
                }
                "--log-level" => ros.log_level = Some(value(&r)?),
                other => return Err(RosArgsError::Unsupported(other.to_string())),
            }
        }
    }
    Ok((own, ros))
}

impl ConfigArgs {
    pub fn source(&self, ros: &RosArgs) -> ConfigSource {
        ConfigSource {
            file: self.config.clone(),
            params_files: ros.params_files.clone(),
            overrides: ros.params.clone(),
        }
    }
}
