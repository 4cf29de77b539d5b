use std::path::PathBuf;

/// What can go wrong while training, rolling out or evaluating a learned simulator.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// A run configuration cannot be read, parsed or validated.
    #[error(transparent)]
    Config(#[from] mrflow_io::ConfigError),
    /// The dataset cannot be read or used.
    #[error(transparent)]
    Data(#[from] mrflow_data::DataError),
    /// A metric's inputs do not fit together.
    #[error(transparent)]
    Metrics(#[from] mrflow_metrics::MetricsError),
    /// The network configuration is invalid.
    #[error("model configuration: {0}")]
    Layers(#[from] mrflow_layers::LayersError),
    /// A graph cannot be built (capacity, non-finite positions).
    #[error(transparent)]
    Graphs(#[from] mrflow_graphs::GraphsError),
    /// A file cannot be written.
    #[error(transparent)]
    Write(#[from] mrflow_io::WriteError),
    /// A file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file of the run directory is not what it should be (model description, weights,
    /// optimizer state, checkpoint state, metrics log).
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The run directory does not allow what was asked (a new run where one exists, a
    /// rollout before the first checkpoint).
    #[error("{dir}: {reason}")]
    Run {
        /// The run directory.
        dir: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The training loss is NaN or infinite.
    #[error(
        "the training loss is not finite at step {step} ({value}); the last checkpoint is in {run}"
    )]
    Loss {
        /// Step of the loss.
        step: u64,
        /// The loss.
        value: f64,
        /// The run directory.
        run: PathBuf,
    },
    /// A rollout produced a non-finite position.
    #[error("the rollout produced a non-finite position at step {step} (particle {particle})")]
    NonFinite {
        /// Rollout step.
        step: usize,
        /// Particle.
        particle: usize,
    },
    /// A rollout was asked of an engine the device does not have.
    #[error("the fused engine runs on the flex CPU device, not on {device}")]
    Engine {
        /// The device.
        device: String,
    },
    /// A rollout or evaluation request that the data cannot satisfy.
    #[error("{0}")]
    Request(String),
    /// Reading a tensor back from the device failed.
    #[error("reading a tensor back from the device failed: {0}")]
    Readback(String),
}
