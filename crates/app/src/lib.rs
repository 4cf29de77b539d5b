//! mrflow's application layer: scene runs into datasets, validation against analytic
//! solutions, benchmarks, plots, and the binaries that call them.
//!
//! The binaries (`src/bin/*`) are argument parsing plus one call into this library.
#![warn(missing_docs)]

/// The allocator of every mrflow binary (and test) that links this crate. Burn's CPU
/// backend allocates a fresh 10-15 MB buffer per tensor operation of the learned simulator;
/// glibc serves those with mmap and returns them at free, so each op faults its pages in
/// anew (about a quarter of a training step). mimalloc keeps them for reuse.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Benchmarks.
pub mod bench;
/// Learning datasets: windows, statistics, LagrangeBench layout.
pub mod data;
/// Trajectory datasets (npz + JSON), checkpoints, atomic writes.
pub mod dataset;
/// The `--device` flag.
pub mod device;
/// Rollout metrics: position MSE over horizons, kinetic energy, Sinkhorn distance.
pub mod metrics;
/// The learned simulator: model description, loss, rollout step.
pub mod model;
/// Pictures of a dataset.
pub mod pictures;
/// PNG plots.
pub mod plot;
/// Rolling a trained model out and measuring it.
pub mod rollout;
/// Running a scene into a dataset.
pub mod simulate;
/// Accuracy against cost of dual resolution.
pub mod tradeoff;
/// Training a learned simulator into a run directory.
pub mod train;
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
