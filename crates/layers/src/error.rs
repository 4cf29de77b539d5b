//! Errors of the network layers.

use thiserror::Error;

/// What can go wrong when a network is configured.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum LayersError {
    /// A configuration value is out of range.
    #[error("`{key}` = {value}: {reason}")]
    Config {
        /// Key path of the value (`processor.repeat`).
        key: &'static str,
        /// The offending value.
        value: usize,
        /// Why it is wrong.
        reason: &'static str,
    },
}
