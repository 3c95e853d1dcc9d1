//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong in the planner.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// An input's size does not fit the planner.
    #[error("{what}: expected {expected}, found {found}")]
    Shape {
        /// What was counted.
        what: String,
        /// What the planner's configuration needs.
        expected: usize,
        /// What was given.
        found: usize,
    },
    /// Unusable data (empty, non-finite, an inconsistent plan).
    #[error("{0}")]
    Data(String),
    /// Weights that do not fit the configuration (another part or stage count, other widths).
    #[error("weights `{path}` do not fit the planner ({config}): {message}")]
    Weights {
        /// The weights file.
        path: PathBuf,
        /// The configuration they were loaded into, in short.
        config: String,
        /// burn's account (missing, unused or misshapen tensors).
        message: String,
    },
    /// A file could not be written or read (or is not burnpack).
    #[error("`{path}`: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}
