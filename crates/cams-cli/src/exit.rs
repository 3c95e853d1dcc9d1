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
