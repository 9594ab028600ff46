//! The subcommands, one module each, over the library modules. Errors go
//! up as `anyhow` with context; only `main` turns them into an exit code.

mod bag_thread;
mod config;
mod export;
mod info;
mod modes;
mod repair;
mod replay;
mod run;
mod simulate;
mod statics;
mod sweep;

pub use sweep::ShardArg;

use crate::cli::{Cli, Command, ConfigArgs, RecordArgs, RosArgs};
use crate::config::Config;
use crate::model::GearboxModel;
use crate::record::{RecordedScenario, RunInfo, TelemetryRecorder};
use crate::scenario::Scenario;
use anyhow::Result;
use std::path::Path;

pub fn run(cli: Cli, ros: RosArgs) -> Result<()> {
    match cli.command {
        Command::Modes { config, json } => modes::modes(&load(&config, &ros)?, json),
        Command::Static { config, json, sweep } => statics::static_cmd(&load(&config, &ros)?, json, sweep),
        Command::Config { config, json } => config::config(&load(&config, &ros)?, json),
        Command::Run {
            config,
            duration,
            scenario,
            quiet,
            paused,
            report_json,
            record,
            no_record,
            recording,
            rerun,
            rerun_url,
            rerun_out,
            realtime,
        } => {
            let bag = if no_record {
                None
            } else {
                Some(record.unwrap_or_else(run::default_bag_dir))
            };
            let live = rerun.map(|m| match m {
                crate::cli::RerunMode::Spawn => crate::viz::Sink::Spawn,
                crate::cli::RerunMode::Connect => crate::viz::Sink::Connect(rerun_url),
                crate::cli::RerunMode::Save => crate::viz::Sink::Save(rerun_out),
            });
            run::run_node(
                &config,
                &ros,
                duration,
                scenario.as_deref(),
                quiet,
                paused,
                report_json.as_deref(),
                bag.as_deref(),
                &recording,
                live,
                realtime.options(),
            )
        }
        Command::Simulate {
            config,
            duration,
            scenario,
            summary_json,
            csv,
            output,
            record,
        } => {
            if let Some(d) = duration {
                anyhow::ensure!(
                    d.is_finite() && d > 0.0,
                    "--duration must be a positive number of seconds, got {d}"
                );
            }
            let cfg = load(&config, &ros)?;
            let scenario = load_scenario(scenario.as_deref(), &cfg, record.seed)?;
            let duration = duration
                .or(scenario.as_ref().and_then(|s| s.duration_secs))
                .ok_or_else(|| anyhow::anyhow!("--duration is required (the scenario gives no duration_s)"))?;
            simulate::simulate(
                &cfg,
                scenario,
                duration,
                summary_json.as_deref(),
                csv.as_deref(),
                output.as_deref().map(|o| (o, &record)),
            )
        }
        Command::Sweep {
            file,
            output,
            jobs,
            shard,
            shards,
        } => {
            anyhow::ensure!(
                ros.params.is_empty() && ros.params_files.is_empty(),
                "sweep: put parameter overrides into the sweep file (`set:`), not --ros-args"
            );
            sweep::sweep(
                &file,
                &output,
                jobs.map(|j| j as usize),
                shard,
                shards.map(|n| n as usize),
            )
        }
        Command::SweepMerge { inputs, output } => sweep::sweep_merge(&inputs, output.as_deref()),
        Command::Export { bag, parquet } => export::export(&bag, &parquet),
        Command::Info { bag, json } => info::bag_info(&bag, json),
        Command::Repair { bag } => repair::repair(&bag),
        Command::Replay {
            bag,
            save,
            spawn,
            connect,
            exaggeration,
            schematic_rate_hz,
        } => replay::replay(&bag, save, spawn, connect, exaggeration, schematic_rate_hz),
    }
}

fn load(args: &ConfigArgs, ros: &RosArgs) -> Result<Config> {
    Ok(args.source(ros).load()?)
}

/// The scenario of `--scenario`, validated against the configuration;
/// `seed` (`--seed`) replaces its own.
fn load_scenario(path: Option<&Path>, cfg: &Config, seed: Option<u64>) -> Result<Option<Scenario>> {
    Ok(match path {
        Some(p) => {
            let mut s = Scenario::load(p, cfg)?;
            if let Some(seed) = seed {
                s.seed = seed;
            }
            Some(s)
        }
        None => None,
    })
}

/// A telemetry recorder into bag directory `dir` (`run` and `simulate
/// --output`); the scenario, if one, is recorded with the run.
fn start_recording(
    cfg: &Config,
    scenario: Option<&Scenario>,
    dir: &Path,
    args: &RecordArgs,
) -> Result<TelemetryRecorder> {
    let (sink, mut rec) = args.options(cfg.simulation.tick_rate_hz).map_err(anyhow::Error::msg)?;
    // The files are written by a helper process running this program (a SIGKILL cannot cut its writes
    // short). /proc/self/exe only where the program's file is gone (replaced by a rebuild): under a
    // wrapper such as valgrind it names the wrapper.
    rec.write_helper = Some(
        std::env::current_exe()
            .ok()
            .filter(|p| p.exists())
            .unwrap_or_else(|| "/proc/self/exe".into()),
    );
    let model = GearboxModel::new(cfg.model.clone());
    let mut run = RunInfo::for_config(cfg, run_seed(args, scenario));
    run.scenario = scenario.map(|s| RecordedScenario {
        file: s.path.display().to_string(),
        yaml: s.text.clone(),
        files: s.files.iter().map(|f| (f.name.clone(), f.bytes.clone())).collect(),
    });
    Ok(TelemetryRecorder::create(
        dir,
        crate::record::dof_names(&model),
        run,
        sink,
        rec,
    )?)
}

/// `--seed` if given, else the scenario's seed, else 0.
fn run_seed(args: &RecordArgs, scenario: Option<&Scenario>) -> u64 {
    args.seed.or(scenario.map(|s| s.seed)).unwrap_or(0)
}
