//! mrflow's application layer: scene runs into datasets, validation against analytic
//! solutions, benchmarks, plots, and the binaries that call them.
//!
//! The binaries (`src/bin/*`) are argument parsing plus one call into this library.
#![warn(missing_docs)]

/// Benchmarks.
pub mod bench;
/// Trajectory datasets (npz + JSON), checkpoints, atomic writes.
pub mod dataset;
/// The `--device` flag.
pub mod device;
/// Pictures of a dataset.
pub mod pictures;
/// PNG plots.
pub mod plot;
/// Running a scene into a dataset.
pub mod simulate;
/// Accuracy against cost of dual resolution.
pub mod tradeoff;
/// Validation against analytic solutions.
pub mod validate;

/// Installs the `tracing` subscriber (`RUST_LOG` filters, default `info`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
