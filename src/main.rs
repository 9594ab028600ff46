//! Thin binary: parse the command line, run, map errors to an exit code.

use clap::Parser;
use gearbox_sim::cli::{split_ros_args, Cli};

fn main() -> std::process::ExitCode {
    let (own, ros) = match split_ros_args(std::env::args().collect()) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let cli = Cli::parse_from(own);
    match gearbox_sim::app::run(cli, ros) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
