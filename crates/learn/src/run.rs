//! A run directory, self-contained:
//! - `config.yaml`: the resolved run configuration (every default written out), written
//!   once when the run starts; the network settings live only here;
//! - `model.json`: features, normalisation, dataset metadata ([`crate::spec::ModelSpec`]);
//! - `checkpoint/weights-<step>.bpk`, `checkpoint/optimizer-<step>.bpk` and
//!   `checkpoint/state.json` (written last, atomically: the commit point of a checkpoint;
//!   only the newest checkpoint is kept);
//! - `checkpoint/weights-best.bpk` and `checkpoint/best.json` (written last: its step and
//!   validation MSE20, and its full-length end-energy error when it had one): the weights
//!   of the validation with the lowest MSE20 so far, as LagrangeBench keeps its `best`
//!   checkpoint, or with `schedule.keep_best: full_length` the lowest end-energy error
//!   (roll them out with `--weights`);
//! - `metrics.jsonl`: one JSON object per logged step and per validation ([`MetricLine`]).

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::Module;
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::error::LearnError;

/// The resolved configuration in a run directory.
pub const CONFIG_YAML: &str = "config.yaml";
/// The metrics log in a run directory.
pub const METRICS: &str = "metrics.jsonl";
/// The checkpoint folder.
const CHECKPOINT_DIR: &str = "checkpoint";
/// The commit point of a checkpoint.
const STATE: &str = "state.json";

/// Checkpoint bookkeeping (`checkpoint/state.json`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Steps done.
    pub step: u64,
    /// Training wall time so far, seconds.
    pub wall_s: f64,
}

/// The best validation so far (`checkpoint/best.json`, `schedule.keep_best`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// Step of the validation.
    pub step: u64,
    /// Its position MSE over the first 20 steps (or all, when shorter).
    pub mse20: f64,
    /// Its full-length validation's mean `|E_end / E_true,end - 1|`, when it had one
    /// (what `schedule.keep_best: full_length` keeps the lowest of).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ekin_end_abs_error: Option<f64>,
}

/// The best validation's bookkeeping file.
const BEST: &str = "best.json";

/// One line of `metrics.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MetricLine {
    /// Training loss over the last `log_every` steps.
    Train {
        /// Step (after the update).
        step: u64,
        /// Mean loss over the interval.
        loss: f64,
        /// Learning rate.
        lr: f64,
        /// Steps per second over the interval.
        steps_per_s: f64,
    },
    /// A validation rollout.
    Valid {
        /// Step.
        step: u64,
        /// Position MSE over the first 5 steps.
        mse5: f64,
        /// Position MSE over the first 20 steps (or all, when shorter).
        mse20: f64,
        /// Rollout steps.
        steps: usize,
        /// Windows the MSEs are the mean over (1 in runs written before windows).
        #[serde(default = "one")]
        windows: usize,
        /// Full-length rollouts of the validation trajectories
        /// (`schedule.validation_full_length`), if any.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        full_length: Option<FullLength>,
    },
}

/// What the full-length rollouts of a validation measured: means over the validation
/// trajectories, each rolled out from its first frames to its end.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FullLength {
    /// Trajectories rolled out.
    pub trajectories: usize,
    /// Rollout steps of the longest.
    pub steps: usize,
    /// Predicted over true kinetic energy at the last step, minus one, mean over the
    /// trajectories (signed: below 0, the rollout lost energy).
    pub ekin_end_error: f64,
    /// The mean of `|ekin_end_error|` over the trajectories.
    pub ekin_end_abs_error: f64,
    /// Position MSE over all steps, mean over the trajectories.
    pub mse_all: f64,
}

fn one() -> usize {
    1
}

impl MetricLine {
    /// The step the line belongs to.
    pub fn step(&self) -> u64 {
        match self {
            Self::Train { step, .. } | Self::Valid { step, .. } => *step,
        }
    }
}

/// A run directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    dir: PathBuf,
}

impl RunDir {
    /// The run directory `dir` (nothing is read or created).
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    fn format(&self, file: &Path, reason: impl ToString) -> LearnError {
        LearnError::Format {
            path: file.to_path_buf(),
            reason: reason.to_string(),
        }
    }

    /// Path of the weights saved at `step`.
    pub fn weights(&self, step: u64) -> PathBuf {
        self.dir
            .join(CHECKPOINT_DIR)
            .join(format!("weights-{step}.bpk"))
    }

    fn optimizer(&self, step: u64) -> PathBuf {
        self.dir
            .join(CHECKPOINT_DIR)
            .join(format!("optimizer-{step}.bpk"))
    }

    /// Whether a run was started here (a checkpoint exists).
    pub fn has_checkpoint(&self) -> bool {
        self.dir.join(CHECKPOINT_DIR).join(STATE).exists()
    }

    /// Creates the directory of a new run and writes its resolved configuration, once.
    ///
    /// # Errors
    /// When a run exists already, or a file cannot be written.
    pub fn create(&self, cfg: &RunConfig) -> Result<(), LearnError> {
        if self.has_checkpoint() {
            return Err(LearnError::Run {
                dir: self.dir.clone(),
                reason: "already holds a run; continue it with --resume or choose another --out"
                    .into(),
            });
        }
        let ckpt = self.dir.join(CHECKPOINT_DIR);
        std::fs::create_dir_all(&ckpt).map_err(|source| mrflow_io::WriteError {
            path: ckpt.clone(),
            source,
        })?;
        let yaml = serde_yaml_ng::to_string(cfg)
            .map_err(|e| self.format(&self.dir.join(CONFIG_YAML), e))?;
        mrflow_io::write_atomic_bytes(&self.dir.join(CONFIG_YAML), yaml.as_bytes())?;
        let _ = std::fs::remove_file(self.dir.join(METRICS));
        // a best validation left by an earlier run that never checkpointed is not this one's
        let _ = std::fs::remove_file(ckpt.join(BEST));
        let _ = std::fs::remove_file(self.best_weights());
        Ok(())
    }

    /// The run's resolved configuration.
    ///
    /// # Errors
    /// When `config.yaml` is missing or invalid, naming the file and the key.
    pub fn config(&self) -> Result<RunConfig, LearnError> {
        RunConfig::load(&self.dir.join(CONFIG_YAML), &[])
    }

    /// `checkpoint/state.json`, if a checkpoint exists.
    ///
    /// # Errors
    /// When the file exists but cannot be read.
    pub fn state(&self) -> Result<Option<State>, LearnError> {
        self.read_json(STATE)
    }

    /// The JSON file `name` of the checkpoint folder, if it exists.
    fn read_json<T: serde::de::DeserializeOwned>(
        &self,
        name: &str,
    ) -> Result<Option<T>, LearnError> {
        let path = self.dir.join(CHECKPOINT_DIR).join(name);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|source| LearnError::Read {
            path: path.clone(),
            source,
        })?;
        let value = serde_json::from_str(&text).map_err(|e| self.format(&path, e))?;
        Ok(Some(value))
    }

    /// Writes `value` as the JSON file `name` of the checkpoint folder, atomically.
    fn write_json<T: Serialize>(&self, name: &str, value: &T) -> Result<(), LearnError> {
        let path = self.dir.join(CHECKPOINT_DIR).join(name);
        let text = serde_json::to_string_pretty(value).map_err(|e| self.format(&path, e))?;
        mrflow_io::write_atomic_bytes(&path, text.as_bytes())?;
        Ok(())
    }

    /// Writes `model`'s weights to `path`, atomically.
    fn write_weights<M: Module>(&self, model: &M, path: &Path) -> Result<(), LearnError> {
        let bytes = model
            .clone()
            .into_record()
            .into_bytes()
            .map_err(|e| self.format(path, format!("serialising the weights: {e:?}")))?;
        mrflow_io::write_atomic_bytes(path, &bytes)?;
        Ok(())
    }

    /// The step and weights of the last checkpoint, if any.
    ///
    /// # Errors
    /// When `state.json` exists but cannot be read.
    pub fn last_checkpoint(&self) -> Result<Option<(u64, PathBuf)>, LearnError> {
        Ok(self.state()?.map(|s| (s.step, self.weights(s.step))))
    }

    /// Saves `model` and `optim` at `state.step`, then `state.json`, and removes the
    /// previous checkpoint.
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn save_checkpoint<M: Module>(
        &self,
        model: &M,
        optim: &burn::optim::ModuleOptimizer,
        state: &State,
    ) -> Result<(), LearnError> {
        self.write_weights(model, &self.weights(state.step))?;
        let path = self.optimizer(state.step);
        let bytes = optim
            .into_bytes()
            .map_err(|e| self.format(&path, format!("serialising the optimizer state: {e:?}")))?;
        mrflow_io::write_atomic_bytes(&path, &bytes)?;
        let previous = self.last_checkpoint().ok().flatten();
        self.write_json(STATE, state)?;
        if let Some((old, _)) = previous.filter(|(s, _)| *s != state.step) {
            let _ = std::fs::remove_file(self.weights(old));
            let _ = std::fs::remove_file(self.optimizer(old));
        }
        Ok(())
    }

    /// Path of the best validation's weights.
    pub fn best_weights(&self) -> PathBuf {
        self.dir.join(CHECKPOINT_DIR).join("weights-best.bpk")
    }

    /// `checkpoint/best.json`, if a validation has been kept.
    ///
    /// # Errors
    /// When the file exists but cannot be read.
    pub fn best(&self) -> Result<Option<Best>, LearnError> {
        self.read_json(BEST)
    }

    /// Saves `model` as the best validation's weights, then `best.json`.
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn save_best<M: Module>(&self, model: &M, best: &Best) -> Result<(), LearnError> {
        self.write_weights(model, &self.best_weights())?;
        self.write_json(BEST, best)
    }

    /// Loads the weights file `path` into `model` (same architecture).
    ///
    /// # Errors
    /// When the file is missing, not a weights file, or does not fit the model.
    pub fn load_weights<M: Module>(path: &Path, model: M) -> Result<M, LearnError> {
        let bytes = std::fs::read(path).map_err(|source| LearnError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let fail = |reason: String| LearnError::Format {
            path: path.to_path_buf(),
            reason,
        };
        let record =
            burn::store::ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
                .map_err(|e| fail(format!("not a weights file: {e:?}")))?;
        model.try_load_record(record).map_err(|e| {
            fail(format!(
                "weights do not fit the model of config.yaml: {e:?}"
            ))
        })
    }

    /// The optimizer state saved at `step`, into `optim`.
    ///
    /// # Errors
    /// When the file is missing or not an optimizer state.
    pub fn load_optimizer(
        &self,
        step: u64,
        optim: burn::optim::ModuleOptimizer,
    ) -> Result<burn::optim::ModuleOptimizer, LearnError> {
        let path = self.optimizer(step);
        let bytes = std::fs::read(&path).map_err(|source| LearnError::Read {
            path: path.clone(),
            source,
        })?;
        // burn-optim puts the state on Device::default() (the train binary makes that the
        // training device); it moves to the parameters' device at the next step either way
        optim
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
            .map_err(|e| self.format(&path, format!("loading the optimizer state: {e:?}")))
    }

    /// Reads `metrics.jsonl` (a malformed line is an error with its number).
    ///
    /// # Errors
    /// When the file cannot be read or a line is malformed.
    pub fn metrics(&self) -> Result<Vec<MetricLine>, LearnError> {
        let path = self.dir.join(METRICS);
        if !path.exists() {
            return Ok(Vec::new());
        }
        let text = std::fs::read_to_string(&path).map_err(|source| LearnError::Read {
            path: path.clone(),
            source,
        })?;
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l)
                    .map_err(|e| self.format(&path, format!("line {}: {e}", i + 1)))
            })
            .collect()
    }

    /// Appends a line to `metrics.jsonl`.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn append_metric(&self, line: &MetricLine) -> Result<(), LearnError> {
        let path = self.dir.join(METRICS);
        let write = || -> std::io::Result<()> {
            let mut f = OpenOptions::new().create(true).append(true).open(&path)?;
            let text = serde_json::to_string(line).map_err(std::io::Error::other)?;
            writeln!(f, "{text}")
        };
        write().map_err(|source| {
            LearnError::Write(mrflow_io::WriteError {
                path: path.clone(),
                source,
            })
        })
    }

    /// Drops the metric lines after `step` (written after the checkpoint a resumed run
    /// continues from).
    ///
    /// # Errors
    /// When the file cannot be read or written.
    pub fn truncate_metrics(&self, step: u64) -> Result<(), LearnError> {
        let kept: String = self
            .metrics()?
            .into_iter()
            .filter(|l| l.step() <= step)
            .filter_map(|l| serde_json::to_string(&l).ok().map(|s| s + "\n"))
            .collect();
        Ok(mrflow_io::write_atomic_bytes(
            &self.dir.join(METRICS),
            kept.as_bytes(),
        )?)
    }
}
