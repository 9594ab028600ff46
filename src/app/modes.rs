//! `gearbox-sim modes`: natural frequencies and mode types.

use crate::config::Config;
use crate::model::GearboxModel;
use anyhow::Result;
use serde::Serialize;

#[derive(Serialize)]
struct ModeRow {
    mode: usize,
    frequency_hz: f64,
    kind: &'static str,
}

pub(super) fn modes(cfg: &Config, json: bool) -> Result<()> {
    let model = GearboxModel::new(cfg.model.clone());
    let m = model.modes();
    let rows: Vec<ModeRow> = m
        .frequencies_hz()
        .zip(&m.kinds)
        .enumerate()
        .map(|(i, (f, k))| ModeRow {
            mode: i + 1,
            frequency_hz: f,
            kind: k.as_str(),
        })
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!("{:>4}  {:>12}  kind", "mode", "frequency_hz");
        for r in rows {
            println!("{:>4}  {:>12.3}  {}", r.mode, r.frequency_hz, r.kind);
        }
    }
    Ok(())
}
