#![allow(dead_code)]
//! Shared helpers for the integration tests.

use gearbox_sim::config::{Config, ConfigSource};

/// The embedded paper example with `-p`-style overrides.
pub fn config_with(overrides: &[&str]) -> Config {
    ConfigSource { overrides: overrides.iter().map(|s| s.to_string()).collect(), ..Default::default() }.load().expect("config")
}

pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_gearbox-sim"))
}
