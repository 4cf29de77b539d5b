//! Files in mrflow: configuration files read into typed serde structs, and files written
//! atomically.
//!
//! Every configuration of mrflow (SPH scenes, training runs, rollouts, LagrangeBench's
//! `metadata.json`) is a serde struct with `#[serde(deny_unknown_fields)]` where the file
//! is ours, defaults written once (a `Default` impl or one `default = "..."` function per
//! field), and a [`Validate`] impl for values that are well typed but impossible. [`load`]
//! reads one, applies `--set key=value` overrides (YAML files) and turns every failure into
//! a [`ConfigError`] that names the file, the dotted key and the value.
//!
//! Files that others read while we write them (datasets, checkpoints, run directories) go
//! through [`write_atomic`]: a temporary sibling, `fsync`, then a rename, so a reader never
//! sees half a file.
//!
//! ```
//! use mrflow_io::{Invalid, Validate, parse, Format};
//! use std::path::Path;
//!
//! #[derive(Debug, serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Run {
//!     steps: u64,
//!     #[serde(default)]
//!     seed: u64,
//! }
//! impl Validate for Run {
//!     fn validate(&self) -> Result<(), Invalid> {
//!         Invalid::check(self.steps > 0, "steps", self.steps, "must be at least 1")
//!     }
//! }
//!
//! let run: Run = parse("steps: 10\n", Path::new("run.yaml"), Format::Yaml, &["seed=3".into()])?;
//! assert_eq!((run.steps, run.seed), (10, 3));
//! let err = parse::<Run>("steps: 0\n", Path::new("run.yaml"), Format::Yaml, &[]).unwrap_err();
//! assert_eq!(err.to_string(), "run.yaml: key `steps` = 0: must be at least 1");
//! # Ok::<(), mrflow_io::ConfigError>(())
//! ```
#![warn(missing_docs)]

/// Atomic file writes.
pub mod atomic;
/// Typed configuration files: loading, overrides, validation.
pub mod config;
/// Errors of configuration files and file writes.
pub mod error;

pub use atomic::{write_atomic, write_atomic_bytes};
pub use config::{Format, Invalid, Validate, apply_override, load, parse};
pub use error::{ConfigError, WriteError};
