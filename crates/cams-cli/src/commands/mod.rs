//! One module per command; each takes its parsed arguments and does the work.

mod check;
mod dataset;
mod eval;
mod example;
mod hand;
mod heldout;
mod import;
mod models;
mod replay;
mod shared;
mod synth;
mod train;
mod view;

use std::process::ExitCode;

use crate::cli::{Cli, Command};

/// Runs the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Hand(args) => hand::run(&cli.global, &args),
        Command::Check(args) => check::run(&cli.global, &args),
        Command::Example(args) => example::run(&cli.global, &args),
        Command::Replay(args) => replay::run(&cli.global, &args),
        Command::Eval(args) => eval::run(&cli.global, &args),
        Command::View(args) => view::run(&cli.global, &args),
        Command::Dataset(args) => dataset::run(&cli.global, &args),
        Command::Train(args) => train::run(&cli.global, &args),
        Command::Synth(args) => synth::run(&cli.global, &args),
        Command::Heldout(args) => heldout::run(&cli.global, &args),
    }
}
