//! `gearbox-sim sweep` and `sweep-merge`: runs the cases of a sweep file
//! (or one shard of them) on worker threads, one bag per case through
//! `simulate`'s machinery, resumably; merges shard manifests.
//!
//! Output directory: `bags/case_NNNNN/` (complete bags only: each is
//! recorded into `.partial/case_NNNNN/` and renamed when it is finished),
//! `rows/case_NNNNN.json` (one per finished case, written after its bag),
//! `manifest[.shard-i-of-n].{csv,parquet}` (assembled from the rows at the
//! end), `sweep.json` (the sweep's hash, so a rerun into the same directory
//! is checked to be the same sweep).

use super::simulate::execute;
use crate::cli::{OnWriteErrorArg, RecordArgs};
use crate::config::ConfigSource;
use crate::sweep::manifest::{self, failed_row, manifest_stem, read_row, write_row, Row, Status};
use crate::sweep::{Plan, Shard, SweepError};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// How `sweep` picks its shard.
#[derive(Debug, Clone)]
pub enum ShardArg {
    Fixed(Shard),
    Auto,
}

pub(super) fn sweep(
    file: &Path,
    out: &Path,
    jobs: Option<usize>,
    shard: Option<ShardArg>,
    shards: Option<usize>,
) -> Result<()> {
    let plan = Plan::load(file)?;
    let shard = match shard {
        None => Shard::ALL,
        Some(ShardArg::Fixed(s)) => s,
        Some(ShardArg::Auto) => Shard::auto(|k| std::env::var(k).ok(), shards)?,
    };
    for d in ["bags", "rows", ".partial"] {
        let p = out.join(d);
        std::fs::create_dir_all(&p).with_context(|| format!("cannot create {}", p.display()))?;
    }
    claim(out, &plan)?;
    let mine: Vec<usize> = plan.cases.iter().map(|c| c.index).filter(|&c| shard.owns(c)).collect();
    let todo: Vec<usize> = mine.iter().copied().filter(|&c| !complete(out, &plan, c)).collect();
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, todo.len().max(1));
    eprintln!(
        "sweep {}: {} cases{}, {} to run ({} done before), {jobs} worker thread{}",
        file.display(),
        mine.len(),
        if shard.count > 1 {
            format!(" in shard {shard} (of {} in all)", plan.cases.len())
        } else {
            String::new()
        },
        todo.len(),
        mine.len() - todo.len(),
        if jobs == 1 { "" } else { "s" }
    );
    let bar = progress_bar(mine.len() as u64, (mine.len() - todo.len()) as u64);
    let next = AtomicUsize::new(0);
    let (tx, rx) = crossbeam_channel::bounded::<Row>(jobs);
    let mut failed = 0usize;
    let mut written: Result<(), SweepError> = Ok(());
    std::thread::scope(|s| {
        for _ in 0..jobs {
            let tx = tx.clone();
            let (plan, todo, next) = (&plan, &todo, &next);
            s.spawn(move || {
                while let Some(&case) = todo.get(next.fetch_add(1, Ordering::Relaxed)) {
                    if tx.send(run_case(plan, case, out)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        // One writer of row files: the main thread, as cases finish.
        for row in rx {
            if row.status == Status::Failed {
                failed += 1;
                bar.suspend(|| eprintln!("{} failed: {}", crate::sweep::plan::case_id(row.case), row.error));
            }
            if let Err(e) = write_row(out, &row) {
                written = Err(e);
                // Stop handing out cases; the ones in flight finish.
                next.store(usize::MAX / 2, Ordering::Relaxed);
            }
            bar.inc(1);
            bar.set_message(format!("{failed} failed"));
        }
    });
    bar.finish_and_clear();
    written?;
    // The manifest of this shard: every case of it that has a row.
    let rows: Vec<Row> = mine.iter().filter_map(|&c| read_row(out, c)).collect();
    let (csv, pq) = manifest::write_manifest(out, &manifest_stem(shard), &plan.parameters, &rows)?;
    let failed_all = rows.iter().filter(|r| r.status == Status::Failed).count();
    eprintln!(
        "{} of {} cases ok, {failed_all} failed; manifest {} and {}",
        rows.len() - failed_all,
        mine.len(),
        csv.display(),
        pq.display()
    );
    anyhow::ensure!(
        failed_all == 0,
        "{failed_all} case{} failed (errors in the manifest; a rerun retries them)",
        if failed_all == 1 { "" } else { "s" }
    );
    Ok(())
}

/// Marks `out` as holding this sweep, or refuses if it holds another.
fn claim(out: &Path, plan: &Plan) -> Result<(), SweepError> {
    let path = out.join("sweep.json");
    if let Ok(text) = std::fs::read(&path) {
        let v: serde_json::Value = serde_json::from_slice(&text).unwrap_or_default();
        let existing = v["sweep_sha256"].as_str().unwrap_or_default();
        if existing != plan.sha256 {
            return Err(SweepError::OtherSweep {
                output: out.into(),
                existing: existing.into(),
                current: plan.sha256.clone(),
            });
        }
        return Ok(());
    }
    let v = serde_json::json!({
        "sweep_file": plan.file.display().to_string(),
        "sweep_sha256": plan.sha256,
        "scenario": plan.scenario_name,
        "cases": plan.cases.len(),
        "program_version": format!("gearbox-sim {}", env!("CARGO_PKG_VERSION")),
    });
    manifest::write_atomically(&path, serde_json::to_string_pretty(&v).expect("json").as_bytes())
}

/// Whether `case` finished before: an ok row of this sweep and its bag.
/// Anything else of it (a bag without a row, a half-written bag, a failed
/// row) is cleared so that it runs again.
fn complete(out: &Path, plan: &Plan, case: usize) -> bool {
    let id = crate::sweep::plan::case_id(case);
    let bag = out.join("bags").join(&id);
    if let Some(r) = read_row(out, case) {
        if r.status == Status::Ok && r.sweep_sha256 == plan.sha256 && bag.join("metadata.yaml").is_file() {
            return true;
        }
    }
    let _ = std::fs::remove_file(manifest::row_path(out, case));
    let _ = std::fs::remove_dir_all(&bag);
    let _ = std::fs::remove_dir_all(out.join(".partial").join(&id));
    false
}

/// Runs one case into its bag; a failure (or a panic) becomes a failed row.
fn run_case(plan: &Plan, case: usize, out: &Path) -> Row {
    let start = Instant::now();
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| record_case(plan, case, out)));
    let wall = start.elapsed().as_secs_f64();
    let error = match run {
        Ok(Ok(mut row)) => {
            row.wall_time_s = wall;
            return row;
        }
        Ok(Err(e)) => format!("{e:#}"),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            format!("panicked: {what}")
        }
    };
    let _ = std::fs::remove_dir_all(out.join(".partial").join(crate::sweep::plan::case_id(case)));
    failed_row(plan, case, error, wall)
}

fn record_case(plan: &Plan, case: usize, out: &Path) -> Result<Row> {
    let c = &plan.cases[case];
    let id = c.id();
    let cfg = ConfigSource {
        file: plan.base_config.clone(),
        params_files: vec![],
        overrides: plan.overrides(c),
    }
    .load()?;
    let partial = out.join(".partial").join(&id);
    let args = RecordArgs {
        record_rate_hz: plan.record_rate_hz,
        flush_interval_ms: 1000,
        max_file_size_mib: None,
        max_file_duration_secs: None,
        on_write_error: OnWriteErrorArg::Stop,
        namespace: "/gearbox".into(),
        remaps: vec![],
        include: vec![],
        exclude: vec![],
        seed: Some(c.seed),
        no_sync: false,
        compression: plan.compression,
    };
    // The case's seed drives the scenario's randomness (its turbulence).
    let scenario = match &plan.scenario {
        Some(p) => {
            let mut s = crate::scenario::Scenario::load(p, &cfg)?;
            s.seed = c.seed;
            Some(s)
        }
        None => None,
    };
    let report = execute(
        &cfg,
        scenario,
        plan.case_duration_secs(&cfg),
        None,
        Some((&partial, &args)),
        false,
    )?;
    let rel = PathBuf::from("bags").join(&id);
    let bag = out.join(&rel);
    std::fs::rename(&partial, &bag)
        .with_context(|| format!("cannot move {} to {}", partial.display(), bag.display()))?;
    let mut row = failed_row(plan, case, String::new(), 0.0);
    row.status = Status::Ok;
    row.bag = rel.display().to_string();
    row.wedging_events = Some(report.summary.meshes.iter().map(|m| m.wedging_events).sum());
    row.faults = serde_json::to_string(&cfg.faults)?;
    Ok(row)
}

/// Cases done, time left and failures; hidden when stderr is not a terminal.
fn progress_bar(len: u64, done: u64) -> indicatif::ProgressBar {
    let b = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new(len)
    } else {
        indicatif::ProgressBar::hidden()
    }
    // Cases done before count as done, not towards the rate behind the estimate.
    .with_position(done);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} cases, {msg}, {elapsed} elapsed, {eta} left")
            .expect("template"),
    );
    b.set_message("0 failed");
    b
}

pub(super) fn sweep_merge(inputs: &[PathBuf], out: Option<&Path>) -> Result<()> {
    let files = crate::sweep::merge_inputs(inputs)?;
    let out = match out {
        Some(o) => o.to_path_buf(),
        None => match inputs {
            [one] if one.is_dir() => one.clone(),
            _ => anyhow::bail!("sweep-merge: give --output DIR (more than one input, or a file)"),
        },
    };
    let r = crate::sweep::merge(&files, &out)?;
    println!(
        "merged {} manifests: {} cases ({} failed) into {} and {}",
        r.inputs,
        r.cases,
        r.failed,
        r.csv.display(),
        r.parquet.display()
    );
    Ok(())
}
