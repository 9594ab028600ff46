//! `gearbox-sim config`: the fully resolved configuration.

use crate::config::Config;
use anyhow::Result;

pub(super) fn config(cfg: &Config, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(cfg)?);
    } else {
        println!("{cfg:#?}");
    }
    Ok(())
}
