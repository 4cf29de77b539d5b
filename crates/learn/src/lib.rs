//! The learned simulator of mrflow: a graph network simulator (Sanchez-Gonzalez et al.
//! 2020, "Learning to Simulate Complex Physics with Graph Networks") trained and evaluated
//! with LagrangeBench's recipe and metrics (Toshev et al. 2023).
//!
//! - [`config`]: run configurations (`configs/train/*.yaml`) with `--set` overrides;
//! - [`spec`]: `model.json`, the features and normalisation a rollout needs;
//! - [`simulator`]: the rollout step (predict the normalised acceleration, integrate
//!   `v' = v + a`, `x' = x + v'` in frame units) on Burn or on the fused CPU path;
//! - [`objective`]: what training minimises, and the GNS objective;
//! - [`train`]: the training loop, generic over its [`Objective`], with checkpoints,
//!   resume and validation, in a [`run`] directory;
//! - [`evaluate`]: rollouts against the ground truth and a constant-velocity baseline.
//!
//! Depends on `mrflow-layers` (the network), `mrflow-data` (datasets, batches),
//! `mrflow-metrics`, `mrflow-graphs` and `mrflow-io`; plots and progress bars are the
//! binaries' (`mrflow-app`), through [`train::Monitor`] and callbacks.
#![warn(missing_docs)]

/// Run configurations.
pub mod config;
/// Errors of training and rollout.
pub mod error;
/// Rollouts measured against the ground truth and baselines.
pub mod evaluate;
/// Training objectives.
pub mod objective;
/// The run directory.
pub mod run;
/// Particle shifting after each learned step.
pub mod shifting;
/// The learned simulator and its rollout step.
pub mod simulator;
/// `model.json`.
pub mod spec;
/// The training loop.
pub mod train;

pub use config::{
    DataConfig, DataSource, KeepBest, OptimizerConfig, RunConfig, ScheduleConfig, load_dataset,
};
pub use error::LearnError;
pub use evaluate::{
    Rollout, RolloutOptions, RolloutReport, Spread, Window, WindowReport, constant_velocity,
    evenly_spaced, rollout_run, window_starts,
};
pub use objective::{NextAcceleration, Objective};
pub use run::{Best, FullLength, MetricLine, RunDir};
pub use shifting::{ParticleShifting, ShiftVelocity, VelocityFilter};
pub use simulator::{Engine, LearnedSimulator, parameter_values};
pub use spec::ModelSpec;
pub use train::{Monitor, Silent, TrainOptions, TrainSummary, fit, train_gns};
