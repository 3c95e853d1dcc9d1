//! JSON files read into a type.

use std::path::Path;

use crate::Error;

/// Reads a JSON file (UTF-8 text) into `T`: errors name the key, the line and the column
/// where it is not a `T`, or why it cannot be read.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let text = Error::read_text(path)?;
    Error::json(path, "", &text)
}
