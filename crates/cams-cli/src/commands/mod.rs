//! One module per command; each takes its parsed arguments and does the work.

mod hand;

use std::process::ExitCode;

use crate::cli::{Cli, Command};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Hand(args) => hand::run(&cli.global, &args),
    }
}
