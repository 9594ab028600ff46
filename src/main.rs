//! Thin binary: parse the command line, run, map errors to an exit code.

use clap::Parser;
use gearbox_sim::cli::{split_ros_args, Cli};

fn main() -> std::process::ExitCode {
    // The recorder's write helper (not a user command: see gearbox_sim::record).
    let mut raw = std::env::args_os();
    if raw.nth(1).is_some_and(|a| a == gearbox_sim::record::BAG_IO_ARG) {
        return gearbox_sim::record::bag_io_main(raw.next().as_deref());
    }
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
