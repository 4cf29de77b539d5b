use std::path::PathBuf;

/// What can go wrong with a dataset: its files, its metadata, its shape, or what it is
/// asked to provide.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file is not in the layout expected.
    #[error("{path}: {reason}")]
    Format {
        /// The file (and, for HDF5, the group in `reason`).
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A metadata file cannot be parsed or holds an impossible value.
    #[error(transparent)]
    Config(#[from] mrflow_io::ConfigError),
    /// A file cannot be written.
    #[error(transparent)]
    Write(#[from] mrflow_io::WriteError),
    /// Arrays handed to the dataset code disagree.
    #[error("{what}: expected {expected}, found {found}")]
    Shape {
        /// Which input.
        what: &'static str,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// The dataset cannot provide what was asked (too few frames, no window, a batch
    /// larger than the data, a dual-resolution dataset for single-resolution training).
    #[error("{what}: {reason}")]
    Unusable {
        /// What was asked (`the training split`, `batch_size`, the dataset directory).
        what: String,
        /// Why it cannot be done.
        reason: String,
    },
    /// Building a graph or searching neighbours failed (capacity, non-finite positions).
    #[error(transparent)]
    Graphs(#[from] mrflow_graphs::GraphsError),
}

impl DataError {
    /// An [`DataError::Unusable`].
    pub fn unusable(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Unusable {
            what: what.into(),
            reason: reason.into(),
        }
    }
}
