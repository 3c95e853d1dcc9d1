use std::path::PathBuf;

/// Largest text file read (goals, poses, metadata, manifests): far above any real one.
const MAX_TEXT_BYTES: u64 = 64 << 20;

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
            Error::Io { error, .. } => is_users_io_error(error),
            Error::Encode { .. } => false,
        }
    }

    /// The bytes of a file of at most `limit` bytes (`what` it is, for the error), read
    /// no further than that: a device or a runaway file (`/dev/zero`) is refused, not
    /// read until memory runs out. The size a file claims is not trusted.
    pub(crate) fn read_capped(path: &std::path::Path, limit: u64, what: &str) -> Result<Vec<u8>, Self> {
        use std::io::Read as _;
        let file = std::fs::File::open(path).map_err(|e| Self::io(path, e))?;
        let mut bytes = Vec::new();
        file.take(limit + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| Self::io(path, e))?;
        if bytes.len() as u64 > limit {
            return Err(Self::invalid(
                path,
                "file",
                format!("is larger than the {} MiB a {what} may be", limit >> 20),
            ));
        }
        Ok(bytes)
    }

    /// The text of a file that must be UTF-8 (goals, poses, metadata); other bytes are
    /// an invalid-input error at their line and column.
    pub(crate) fn read_text(path: &std::path::Path) -> Result<String, Self> {
        let bytes = Self::read_capped(path, MAX_TEXT_BYTES, "text file")?;
        String::from_utf8(bytes).map_err(|e| {
            let good = std::str::from_utf8(&e.as_bytes()[..e.utf8_error().valid_up_to()]).unwrap_or_default();
            let (line, column) = line_col(good, good.len());
            Self::invalid(
                path,
                format!("line {line} column {column}"),
                "is not UTF-8 text (save the file as UTF-8)",
            )
        })
    }

    /// A TOML file that does not parse into its type, at the line and column the parser
    /// names, with its message alone (its multi-line excerpt would hide the cause).
    pub(crate) fn toml(path: &std::path::Path, text: &str, error: &toml::de::Error) -> Self {
        let place = error.span().map_or_else(
            || "file".to_string(),
            |span| {
                let (line, column) = line_col(text, span.start);
                format!("line {line} column {column}")
            },
        );
        let message = toml_message(text, error);
        Self::invalid(path, place, message)
    }

    /// JSON `text` read into `T` (nothing but whitespace may follow it). A value of the
    /// wrong kind is named by its key (`root` and the path below it, as
    /// `scenes[0].extras.cams.frames[3]`), after the line and column for text of more than
    /// one line; a syntax error by its line and column.
    pub(crate) fn json<T: serde::de::DeserializeOwned>(
        path: &std::path::Path,
        root: &str,
        text: &str,
    ) -> Result<T, Self> {
        let mut de = serde_json::Deserializer::from_str(text);
        let value = match serde_path_to_error::deserialize(&mut de) {
            Ok(value) => value,
            Err(e) => {
                let below = e.path().to_string();
                let key = match below.as_str() {
                    "." => root.to_string(),
                    _ if root.is_empty() || below.starts_with('[') => format!("{root}{below}"),
                    _ => format!("{root}.{below}"),
                };
                return Err(Self::json_error(path, text, &key, &e.into_inner()));
            }
        };
        de.end().map_err(|e| Self::json_error(path, text, "", &e))?;
        Ok(value)
    }

    /// [`Error::json`]'s error at `key` (empty: none known).
    fn json_error(path: &std::path::Path, text: &str, key: &str, inner: &serde_json::Error) -> Self {
        let at = format!("line {} column {}", inner.line(), inner.column());
        // A syntax error's path is where the parser stopped (`?`): its line says it.
        let key = if inner.is_data() && !key.contains('?') { key } else { "" };
        let place = match (text.trim_end().contains('\n') || key.is_empty(), key.is_empty()) {
            (true, true) => at.clone(),
            (true, false) => format!("{at}, {key}"),
            (false, _) => key.to_string(),
        };
        // serde_json appends " at line L column C", which the place already says.
        let message = inner.to_string();
        let message = message.strip_suffix(&format!(" at {at}")).unwrap_or(&message);
        Self::invalid(path, place, message)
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

/// Whether an OS error is about the path a user gave rather than the machine: a path that
/// names nothing, a folder where a file belongs (or the other way round), a file where a
/// new folder was to be, or one the user may not read or write. A full disk or a failing
/// device is the machine's.
pub fn is_users_io_error(error: &std::io::Error) -> bool {
    matches!(
        error.kind(),
        std::io::ErrorKind::NotFound
            | std::io::ErrorKind::IsADirectory
            | std::io::ErrorKind::NotADirectory
            | std::io::ErrorKind::AlreadyExists
            | std::io::ErrorKind::PermissionDenied
    )
}

/// A number from a user's file, for a message: with `decimals` (or as short as it reads
/// back) when ordinary, in exponent form when huge, so that 1e300 is not 300 digits.
pub(crate) fn shown(x: f64, decimals: Option<usize>) -> String {
    match decimals {
        _ if x.is_finite() && x.abs() >= 1e9 => format!("{x:.3e}"),
        Some(d) => format!("{x:.d$}"),
        None => format!("{x}"),
    }
}

/// The 1-based line and column (in characters) of a byte offset into `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The first line of toml's message, naming the key of a "duplicate key" (toml's span
/// starts at it, but its message does not say it).
pub(crate) fn toml_message(text: &str, error: &toml::de::Error) -> String {
    let message = error.message().lines().next().unwrap_or_default().trim().to_string();
    let key = error
        .span()
        .and_then(|span| text.get(span.start..))
        .and_then(|rest| rest.split(['=', '\n', '.', ']']).next())
        .map(str::trim)
        .filter(|key| !key.is_empty() && key.len() <= 64);
    match key {
        Some(key) if message == "duplicate key" => format!("duplicate key `{key}`"),
        _ => message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endless_files_are_refused_after_the_cap_not_read_to_the_end() {
        let zero = std::path::Path::new("/dev/zero");
        if !zero.exists() {
            return;
        }
        let e = Error::read_capped(zero, 1 << 20, "text file").unwrap_err();
        assert!(e.is_input_error());
        assert!(
            e.to_string()
                .contains("/dev/zero: file: is larger than the 1 MiB a text file may be"),
            "{e}"
        );
        let dir = tempfile::tempdir().unwrap();
        let small = dir.path().join("small.toml");
        std::fs::write(&small, "x = 1\n").unwrap();
        assert_eq!(Error::read_capped(&small, 6, "text file").unwrap(), b"x = 1\n");
        assert!(Error::read_capped(&small, 5, "text file").is_err());
    }
}
