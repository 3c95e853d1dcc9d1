//! Exit codes: 0 success, 1 a failure of cams or the machine, 2 bad input (a user's
//! file or arguments; clap uses 2 for usage errors too).

use std::process::ExitCode;

/// Exit code for bad input.
pub const BAD_INPUT: u8 = 2;
/// Exit code for any other failure.
pub const FAILURE: u8 = 1;

/// The exit code for an error: 2 when anything in its chain is the user's input.
pub fn code_for(err: &anyhow::Error) -> ExitCode {
    let input = err.chain().any(|cause| {
        cause
            .downcast_ref::<cams_io::Error>()
            .is_some_and(cams_io::Error::is_input_error)
            || cause
                .downcast_ref::<cams_viewer::ViewerError>()
                .is_some_and(cams_viewer::ViewerError::is_input_error)
            || cause.is::<cams_core::hand::HandModelError>()
            // The task's object, states, stages or plan, all from the user's files.
            || cause.is::<cams_optim::SynthError>()
            || cause.is::<InputError>()
            || cause
                .downcast_ref::<std::io::Error>()
                .is_some_and(cams_io::is_users_io_error)
    });
    ExitCode::from(if input { BAD_INPUT } else { FAILURE })
}

/// A problem with the command line's values that clap cannot see.
#[derive(Debug)]
pub struct InputError(pub String);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// Whether the error is a closed stdout (`cams ... | head`), which is not a failure.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// clap's message for a bad command line (several lines: the error, its list or tip, the
/// usage) as one line: the error, its tip, the usage's first form and where to read more
/// (`cams <command> --help`, the command from the usage, else `command`).
pub fn usage_line(rendered: &str, command: Option<&str>) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut help = command.map(str::to_string);
    // clap's blocks are separated by blank lines; a usage block may hold more forms.
    for block in rendered.split("\n\n") {
        let mut lines = block.lines().map(str::trim).filter(|l| !l.is_empty());
        let Some(first) = lines.next() else { continue };
        if let Some(usage) = first.strip_prefix("Usage:") {
            let usage = usage.trim();
            // The words after the program's name up to its first option or argument: the
            // (sub)command, as `dataset import`.
            let path: Vec<&str> = usage
                .split_whitespace()
                .skip(1)
                .take_while(|w| !w.starts_with(['-', '<', '[']))
                .collect();
            help = (!path.is_empty()).then(|| path.join(" "));
            parts.push(format!("usage: {usage}"));
        } else if !first.starts_with("For more information") {
            parts.push(std::iter::once(first).chain(lines).collect::<Vec<_>>().join(" "));
        }
    }
    let help = help.map_or("cams --help".to_string(), |c| format!("cams {c} --help"));
    format!("{} (see `{help}`)", parts.join("; "))
}

#[cfg(test)]
mod tests {
    use super::usage_line;

    #[test]
    fn a_usage_error_becomes_one_line_with_its_tip_usage_and_where_to_read_more() {
        let rendered = "error: unexpected argument '--sed' found\n\n  tip: a similar argument exists: '--seed'\n\n\
                        Usage: cams synth --output <OUTPUT> --seed <SEED> <GOALS>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            usage_line(rendered, Some("synth")),
            "error: unexpected argument '--sed' found; tip: a similar argument exists: '--seed'; \
             usage: cams synth --output <OUTPUT> --seed <SEED> <GOALS> (see `cams synth --help`)"
        );
        let two_forms = "error: the following required arguments were not provided:\n  --count <COUNT>\n\n\
                         Usage: cams dataset --count <COUNT>\n       cams dataset <COMMAND>\n";
        assert_eq!(
            usage_line(two_forms, None),
            "error: the following required arguments were not provided: --count <COUNT>; \
             usage: cams dataset --count <COUNT> (see `cams dataset --help`)"
        );
        let nested = "error: unexpected argument '-x' found\n\nUsage: cams dataset import --out <OUT> <INPUT>\n";
        assert!(usage_line(nested, Some("dataset")).ends_with("(see `cams dataset import --help`)"));
        let top = "error: unrecognized subcommand 'frob'\n\nUsage: cams [OPTIONS] <COMMAND>\n";
        assert!(usage_line(top, None).ends_with("(see `cams --help`)"));
        let no_usage = "error: invalid value 'lap' for '--category <CATEGORY>'\n";
        assert!(usage_line(no_usage, Some("dataset")).ends_with("(see `cams dataset --help`)"));
    }
}
