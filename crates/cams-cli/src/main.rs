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
            // (`args_os`: `args` panics on a word that is not UTF-8.)
            let command = std::env::args_os()
                .skip(1)
                .find(|a| !a.as_encoded_bytes().starts_with(b"-"))
                .and_then(|name| {
                    cli::Cli::command()
                        .get_subcommands()
                        .find(|c| name == c.get_name())
                        .map(|c| c.get_name().to_string())
                });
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
