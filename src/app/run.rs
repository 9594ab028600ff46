//! `gearbox-sim run`: the ROS 2 node (see `crate::node`).

use super::start_recording;
use crate::cli::{ConfigArgs, RosArgs};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// `bags/gearbox_<UTC date-time>` under the working directory.
pub(super) fn default_bag_dir() -> PathBuf {
    PathBuf::from("bags").join(chrono::Utc::now().format("gearbox_%Y_%m_%d-%H_%M_%S").to_string())
}

#[allow(clippy::too_many_arguments, reason = "one per command-line flag of `run`")]
pub(super) fn run_node(
    args: &ConfigArgs,
    ros: &RosArgs,
    duration: Option<f64>,
    scenario: Option<&Path>,
    quiet: bool,
    paused: bool,
    report_json: Option<&Path>,
    bag: Option<&Path>,
    record_args: &crate::cli::RecordArgs,
    live: Option<crate::viz::Sink>,
    realtime: crate::node::rt::RealtimeOptions,
) -> Result<()> {
    if let Some(d) = duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    let (cfg, parameters) = args.source(ros).load_with_parameters()?;
    let scenario = super::load_scenario(scenario, &cfg, record_args.seed)?;
    let duration = duration.or(scenario.as_ref().and_then(|s| s.duration_secs));
    let mut settings = crate::node::NodeSettings {
        namespace: "/gearbox".into(),
        node_name: crate::config::DEFAULT_NODE_NAME.into(),
        remaps: Vec::new(),
        frame_id: crate::ros::wire::CARRIER_FRAME_ID.into(),
        // Commands beyond five times the rated torque are refused as absurd.
        max_torque_n_m: 5.0 * cfg.model.carrier_torque_n_m.abs().max(1.0),
        max_force_n: 1e7,
        status_line: !quiet,
        start_paused: paused,
        service_mapping: match std::env::var("GEARBOX_SERVICE_MAPPING").as_deref() {
            Ok("cyclone") => ros2_client::ServiceMapping::Cyclone,
            Ok("basic") => ros2_client::ServiceMapping::Basic,
            _ => ros2_client::ServiceMapping::Enhanced,
        },
    };
    for (from, to) in &ros.remaps {
        match from.as_str() {
            "__ns" => {
                settings.namespace = if to.starts_with('/') {
                    to.clone()
                } else {
                    format!("/{to}")
                }
            }
            "__node" | "__name" => settings.node_name = to.clone(),
            _ => settings.remaps.push((from.clone(), to.clone())),
        }
    }
    let s = &cfg.simulation;
    let opts = crate::node::PhysicsOptions {
        duration_secs: duration,
        real_time_factor: s.real_time_factor,
        publish_every_ticks: (s.tick_rate_hz / s.publish_rate_hz).round() as u64,
        vibration_rate_hz: s.vibration_sample_rate_hz,
        // A centimetre is far beyond any physical deflection here (mesh
        // deflections are tens of micrometres, the ring sags about a millimetre).
        blowup_displacement_m: 0.01,
        start_paused: paused,
        realtime,
        scenario: None,
        lossless_sink: false,
    };
    // Open the bag before anything starts: a bad directory is an error up front.
    let recording = match bag {
        None => None,
        Some(dir) => {
            let mut rec_args = record_args.clone();
            // The bag's topic names are the ones the node publishes.
            rec_args.namespace = settings.namespace.clone();
            let node_fqn = crate::ros::names::node_fqn(&settings.namespace, &settings.node_name);
            rec_args.remaps = crate::ros::names::resolve_remaps(&settings.remaps, &settings.namespace, &node_fqn);
            let stop_on_error = matches!(rec_args.on_write_error, crate::cli::OnWriteErrorArg::Stop);
            let recorder = start_recording(&cfg, scenario.as_ref(), dir, &rec_args)
                .with_context(|| format!("cannot record to {}", dir.display()))?;
            Some(crate::node::Recording {
                recorder,
                stop_on_error,
            })
        }
    };
    let opts = crate::node::PhysicsOptions {
        scenario: scenario.map(std::sync::Arc::new),
        lossless_sink: recording.is_some(),
        ..opts
    };
    let report = crate::node::run(cfg, parameters, settings, opts, recording, live)?;
    eprintln!(
        "gearbox-sim run: {:.3} s simulated in {:.3} s wall, {} ticks, {} overruns, {} dropped samples, {} rejected commands, {} wedging events, tick lateness p50 {:.0} us p99 {:.0} us max {:.0} us, drift {:.3} ms",
        report.sim_secs,
        report.wall_secs,
        report.ticks,
        report.overruns,
        report.dropped_samples,
        report.rejected_commands,
        report.wedging_events,
        report.lateness_p50_us,
        report.lateness_p99_us,
        report.lateness_max_us,
        report.final_drift_ms
    );
    if report.stopped_by_signal {
        eprintln!("gearbox-sim run: stopped by SIGINT/SIGTERM");
    }
    if let Some(dir) = &report.bag_dir {
        eprintln!(
            "recorded {} messages to {} ({} lost, {} dropped)",
            report.bag_messages,
            dir.display(),
            report.bag_lost_messages,
            report.bag_dropped
        );
    }
    if let Some(f) = &report.rerun_failure {
        eprintln!("warning: the live Rerun stream failed: {f}");
    }
    if let Some(p) = report_json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    if let Some(f) = report.fault {
        anyhow::bail!("{f}");
    }
    if let Some(f) = &report.bag_failure {
        if matches!(record_args.on_write_error, crate::cli::OnWriteErrorArg::Stop) {
            anyhow::bail!("recording failed, run stopped: {f}");
        }
        eprintln!("warning: recording stopped, the run went on: {f}");
    }
    Ok(())
}
