//! Command line: subcommands and flags (clap), plus ROS 2's `--ros-args`
//! section, which is split off first and parsed by ROS 2's rules.

use crate::config::ConfigSource;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(name = "gearbox-sim", version, about = "Real-time nonlinear planetary gearbox simulator for ROS 2")]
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
        /// Stop after this much simulated time (s); default: until SIGINT/SIGTERM.
        #[arg(long, value_name = "SECS")]
        duration: Option<f64>,
        /// No status line on the terminal.
        #[arg(long)]
        quiet: bool,
        /// Start paused (resume or step through the services).
        #[arg(long)]
        paused: bool,
        /// Write the end-of-run report (JSON) here.
        #[arg(long, value_name = "FILE")]
        report_json: Option<PathBuf>,
    },
    /// Simulate as fast as possible and summarise.
    Simulate {
        #[command(flatten)]
        config: ConfigArgs,
        /// Simulated time (s).
        #[arg(long, value_name = "SECS")]
        duration: f64,
        /// Write the summary as JSON here.
        #[arg(long, value_name = "FILE")]
        summary_json: Option<PathBuf>,
        /// Write the telemetry of every tick as CSV here.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
    },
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
        ConfigSource { file: self.config.clone(), params_files: ros.params_files.clone(), overrides: ros.params.clone() }
    }
}
