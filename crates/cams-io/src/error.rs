use std::path::PathBuf;

/// What went wrong reading or writing a file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused (missing file, permissions, disk full).
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error. Not a `source()`: the message already says it, and error
        /// reporters that print the chain would say it twice.
        error: std::io::Error,
    },
    /// The file is not valid for its format; `place` says where (line and column, key,
    /// array, face).
    #[error("{path}: {place}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Where in the file, as a person would look for it.
        place: String,
        /// What was expected and what was found.
        message: String,
    },
    /// A goals file that cannot be used, at a line, column and key.
    #[error("{path}: line {line} column {column}: {}{message}", if key.is_empty() { String::new() } else { format!("`{key}`: ") })]
    Goals {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The key, as a path (`stage[1].duration_secs`); empty for syntax errors.
        key: String,
        /// What kind of mistake.
        kind: crate::GoalsErrorKind,
        /// What was expected and what was found.
        message: String,
    },
    /// Writing a format failed for a reason inside cams (a bug, not the user's input).
    #[error("{path}: could not encode: {message}")]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

impl Error {
    /// Whether the error is the fault of the input the user gave (exit code 2), rather
    /// than of the machine or of cams.
    pub fn is_input_error(&self) -> bool {
        match self {
            Error::Invalid { .. } | Error::Goals { .. } => true,
            Error::Io { error, .. } => error.kind() == std::io::ErrorKind::NotFound,
            Error::Encode { .. } => false,
        }
    }

    pub(crate) fn io(path: &std::path::Path, error: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            error,
        }
    }

    /// An invalid-input error; messages from other libraries can span lines, and only
    /// their first line is kept so that errors stay one line.
    pub(crate) fn invalid(path: &std::path::Path, place: impl Into<String>, message: impl Into<String>) -> Self {
        let message = message.into();
        Error::Invalid {
            path: path.to_path_buf(),
            place: place.into(),
            message: message.lines().next().unwrap_or_default().trim_end().to_string(),
        }
    }
}
