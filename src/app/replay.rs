//! `gearbox-sim replay`: a bag into Rerun (see `crate::viz`).

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

pub(super) fn replay(
    bag: &Path,
    save: Option<PathBuf>,
    spawn: bool,
    connect: Option<String>,
    exaggeration: f64,
    schematic_rate_hz: f64,
) -> Result<()> {
    use crate::viz::Sink;
    anyhow::ensure!(
        exaggeration.is_finite() && exaggeration > 0.0,
        "--exaggeration must be positive, got {exaggeration}"
    );
    anyhow::ensure!(
        schematic_rate_hz.is_finite() && schematic_rate_hz >= 0.0,
        "--schematic-rate-hz must be 0 or positive, got {schematic_rate_hz}"
    );
    let sink = match (save, spawn, connect) {
        (Some(p), _, _) => Sink::Save(p),
        (_, true, _) => Sink::Spawn,
        (_, _, Some(url)) => Sink::Connect(url),
        _ => anyhow::bail!("choose --save OUT.rrd, --spawn or --connect [URL]"),
    };
    // Check the input before starting a viewer or creating the output file.
    crate::viz::replay_files(bag)?;
    let name = bag.file_name().unwrap_or_default().to_string_lossy().into_owned();
    let rec = crate::viz::open_stream(&sink, &name)?;
    let opts = crate::viz::LoggerOptions {
        exaggeration,
        schematic_rate_hz,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let report = crate::viz::replay(bag, rec, &opts).with_context(|| format!("cannot replay {}", bag.display()))?;
    eprint!("{report}");
    eprintln!("in {:.2} s wall", start.elapsed().as_secs_f64());
    if let Sink::Save(p) = &sink {
        eprintln!("wrote {} (open with `rerun {}`)", p.display(), p.display());
    }
    Ok(())
}
