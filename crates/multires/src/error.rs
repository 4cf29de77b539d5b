//! Errors of the multi-resolution kit.

use thiserror::Error;

/// What can go wrong when regions are built or a plan is made or applied.
#[derive(Debug, Error)]
pub enum MultiresError {
    /// A region does not fit the box it is used in.
    #[error("region `{key}`: {reason} (value {value})")]
    Region {
        /// Which field (`fine_region[1].radius`).
        key: String,
        /// The offending value.
        value: String,
        /// Why it is wrong.
        reason: String,
    },
    /// Inputs disagree in length or dimension.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A parameter is out of range.
    #[error("`{key}` = {value}: {reason}")]
    Parameter {
        /// Parameter name.
        key: &'static str,
        /// Its value.
        value: String,
        /// Why it is wrong.
        reason: String,
    },
    /// Real work needs more node slots than the capacity holds.
    #[error(
        "node capacity {capacity} is too small: {live} live particles and {wanted} splits \
         need {needed} slots ({short} more)"
    )]
    Capacity {
        /// Node capacity.
        capacity: usize,
        /// Live particles before the pass.
        live: usize,
        /// Splits that were wanted.
        wanted: usize,
        /// Slots needed.
        needed: usize,
        /// How many more are needed.
        short: usize,
    },
    /// A neighbour search failed.
    #[error(transparent)]
    Graphs(#[from] mrflow_graphs::GraphsError),
}
