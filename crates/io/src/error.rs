use std::path::PathBuf;

/// A configuration file that cannot be used, with the file, the key and the value.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Not valid YAML/JSON, an unknown key, a missing key or a value of the wrong type.
    #[error("{path}: key `{key}`: {message}")]
    Syntax {
        /// The file (or `<string>`).
        path: PathBuf,
        /// Dotted path of the offending key (`.` for the document root).
        key: String,
        /// What the parser said.
        message: String,
    },
    /// A value that is well typed but impossible.
    #[error("{path}: key `{key}` = {value}: {reason}")]
    Value {
        /// The file (or `<string>`).
        path: PathBuf,
        /// Dotted path of the offending key.
        key: String,
        /// The value as written.
        value: String,
        /// Why it is impossible.
        reason: String,
    },
    /// A `--set key=value` override that is malformed or goes through a non-mapping.
    #[error("override `{assignment}`: {reason}")]
    Override {
        /// The override as given.
        assignment: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl ConfigError {
    /// The dotted key the error is about, if it names one.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Syntax { key, .. } | Self::Value { key, .. } => Some(key),
            Self::Read { .. } | Self::Override { .. } => None,
        }
    }
}

/// A file that could not be written.
#[derive(Debug, thiserror::Error)]
#[error("writing {path}: {source}")]
pub struct WriteError {
    /// The file.
    pub path: PathBuf,
    /// The underlying error.
    pub source: std::io::Error,
}
