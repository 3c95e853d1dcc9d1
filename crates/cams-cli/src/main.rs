//! The `cams` command line: parses arguments, runs a command, maps errors to exit codes.

mod cli;
mod commands;
mod exit;

use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{CommandFactory, Parser};

fn main() -> ExitCode {
    let args = match cli::Cli::try_parse() {
        Ok(args) => args,
        // Help and version go to stdout, and `cams` alone shows the help, as clap does.
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) =>
        {
            e.exit()
        }
        Err(e) => {
            // The first word that is not an option (the global ones take no value).
            let command = std::env::args()
                .skip(1)
                .find(|a| !a.starts_with('-'))
                .filter(|name| cli::Cli::command().get_subcommands().any(|c| c.get_name() == name));
            eprintln!("{}", exit::usage_line(&e.to_string(), command.as_deref()));
            return ExitCode::from(exit::BAD_INPUT);
        }
    };
    match commands::run(args) {
        Ok(code) => code,
        Err(err) => {
            if exit::is_broken_pipe(&err) {
                return ExitCode::SUCCESS;
            }
            eprintln!("error: {err:#}");
            exit::code_for(&err)
        }
    }
}
