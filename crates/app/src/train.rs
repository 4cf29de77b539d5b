//! Training a learned simulator into a self-contained run directory (the GNS/LagrangeBench
//! recipe, REFERENCE.md section 4: MSE on the normalised acceleration, random-walk input
//! noise, Adam with an exponentially decaying learning rate).
//!
//! A run directory holds:
//! - `config.yaml`: the resolved run configuration (every default written out);
//! - `model.json`: features, normalisation statistics, dataset metadata (see
//!   [`crate::model::ModelSpec`]);
//! - `checkpoint/weights-<step>.bpk`, `checkpoint/optimizer-<step>.bpk` and
//!   `checkpoint/state.json` (written last, atomically: the commit point of a checkpoint);
//! - `metrics.jsonl`: one JSON object per logged step and per validation;
//! - `loss.png`: the loss curve and the validation MSE.
//!
//! Interrupting (Ctrl-C) writes a checkpoint; `train --resume RUN` continues the same run:
//! batches depend only on the seed and the step, so the continued run sees the batches the
//! uninterrupted one would have.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use mrflow_layers::GnsConfig;
use mrflow_layers::featurize::{Features, Normaliser};

use crate::data::loader::{BatchSource, Loader, estimate_capacity};
use crate::data::window::statistics;
use crate::data::{LearnDataset, SplitName};
use crate::dataset::write_atomic;
use crate::model::{LearnedSimulator, MODEL_FORMAT, ModelSpec};
use crate::plot::{LinePlot, Mark, Series, line_plot};
use crate::rollout::{horizon, measure};

/// Where the trajectories come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "format", rename_all = "snake_case", deny_unknown_fields)]
pub enum DataSource {
    /// An mrflow dataset directory (one trajectory, split in time).
    Mrflow {
        /// The directory `sph` wrote.
        path: PathBuf,
        /// Fractions of the frames for training and validation; the rest is the test
        /// part (default: `[0.5, 0.25]`, LagrangeBench's 2:1:1).
        #[serde(default = "default_split")]
        split: [f64; 2],
    },
    /// A LagrangeBench directory (`metadata.json`, `{train,valid,test}.h5`); needs the
    /// `hdf5` cargo feature.
    Lagrangebench {
        /// The directory.
        path: PathBuf,
    },
}

fn default_split() -> [f64; 2] {
    [0.5, 0.25]
}

/// The data section of a run configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// The dataset.
    pub source: DataSource,
    /// Input frames per sample (default: `6`, i.e. 5 velocities).
    #[serde(default = "default_input_frames")]
    pub input_frames: usize,
    /// Graphs per batch (default: `1`, LagrangeBench RPF-2D).
    #[serde(default = "default_batch")]
    pub batch_size: usize,
    /// Random-walk noise on the input velocities, frame units (default: `3e-4`,
    /// LagrangeBench RPF-2D).
    #[serde(default = "default_noise")]
    pub noise_std: f64,
    /// Edge capacity over the most edges seen in the training frames (default: `1.2`).
    #[serde(default = "default_headroom")]
    pub edge_headroom: f64,
    /// Batches the loader thread prepares ahead (default: `4`).
    #[serde(default = "default_prefetch")]
    pub prefetch: usize,
}

fn default_input_frames() -> usize {
    6
}
fn default_batch() -> usize {
    1
}
fn default_noise() -> f64 {
    3e-4
}
fn default_headroom() -> f64 {
    1.2
}
fn default_prefetch() -> usize {
    4
}

/// Adam with an exponentially decaying learning rate,
/// `lr(s) = lr_final + (lr - lr_final) * decay_rate^(s / decay_steps)`
/// (LagrangeBench: `lr` 5e-4, `lr_final` 1e-6, rate 0.1 per 1e5 steps).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Initial learning rate (default: `5e-4`).
    #[serde(default = "default_lr")]
    pub lr: f64,
    /// Final learning rate (default: `1e-6`).
    #[serde(default = "default_lr_final")]
    pub lr_final: f64,
    /// Decay factor per `decay_steps` (default: `0.1`).
    #[serde(default = "default_decay_rate")]
    pub decay_rate: f64,
    /// Steps over which the rate decays by `decay_rate` (default: `100000`).
    #[serde(default = "default_decay_steps")]
    pub decay_steps: u64,
    /// Clip the gradient norm to this value (default: none).
    #[serde(default)]
    pub grad_clip_norm: Option<f64>,
}

fn default_lr() -> f64 {
    5e-4
}
fn default_lr_final() -> f64 {
    1e-6
}
fn default_decay_rate() -> f64 {
    0.1
}
fn default_decay_steps() -> u64 {
    100_000
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            lr: default_lr(),
            lr_final: default_lr_final(),
            decay_rate: default_decay_rate(),
            decay_steps: default_decay_steps(),
            grad_clip_norm: None,
        }
    }
}

impl OptimizerConfig {
    /// The learning rate at step `s`.
    pub fn lr_at(&self, s: u64) -> f64 {
        self.lr_final
            + (self.lr - self.lr_final)
                * self
                    .decay_rate
                    .powf(s as f64 / self.decay_steps.max(1) as f64)
    }
}

/// How long to train and how often to log, save and validate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Training steps (default: `1000`).
    #[serde(default = "default_steps")]
    pub steps: u64,
    /// Steps between checkpoints (default: `200`).
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: u64,
    /// Steps between `metrics.jsonl` lines (default: `10`).
    #[serde(default = "default_log_every")]
    pub log_every: u64,
    /// Steps between validation rollouts; 0 turns them off (default: `500`).
    #[serde(default = "default_validate_every")]
    pub validate_every: u64,
    /// Steps of each validation rollout (default: `20`).
    #[serde(default = "default_validation_steps")]
    pub validation_steps: usize,
}

fn default_steps() -> u64 {
    1000
}
fn default_checkpoint_every() -> u64 {
    200
}
fn default_log_every() -> u64 {
    10
}
fn default_validate_every() -> u64 {
    500
}
fn default_validation_steps() -> usize {
    20
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            steps: default_steps(),
            checkpoint_every: default_checkpoint_every(),
            log_every: default_log_every(),
            validate_every: default_validate_every(),
            validation_steps: default_validation_steps(),
        }
    }
}

/// A training run (`configs/train/*.yaml`). Unknown keys are errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Data.
    pub data: DataConfig,
    /// The network (default: GNS-10-128).
    #[serde(default)]
    pub model: GnsConfig,
    /// The optimiser.
    #[serde(default)]
    pub optimizer: OptimizerConfig,
    /// The schedule.
    #[serde(default)]
    pub schedule: ScheduleConfig,
    /// Seed of the weights, the batch order and the noise (default: `0`).
    #[serde(default)]
    pub seed: u64,
}

impl RunConfig {
    /// Reads a run configuration; errors name the file and the key.
    ///
    /// # Errors
    /// When the file cannot be read, a key is unknown or a value has the wrong type.
    pub fn load(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::from_yaml(&text, path)
    }

    /// Parses a run configuration from YAML text; `source` names it in errors.
    ///
    /// # Errors
    /// When a key is unknown, a value has the wrong type or is out of range.
    pub fn from_yaml(text: &str, source: &Path) -> Result<Self> {
        let de = serde_yaml_ng::Deserializer::from_str(text);
        let cfg: Self = serde_path_to_error::deserialize(de).map_err(|e| {
            anyhow::anyhow!("{}: key `{}`: {}", source.display(), e.path(), e.inner())
        })?;
        cfg.validate()
            .with_context(|| format!("{}", source.display()))?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<()> {
        let d = &self.data;
        if d.input_frames < 2 {
            bail!(
                "data.input_frames must be at least 2, got {}",
                d.input_frames
            );
        }
        if d.batch_size == 0 {
            bail!("data.batch_size must be at least 1");
        }
        if !(d.noise_std >= 0.0 && d.noise_std.is_finite()) {
            bail!(
                "data.noise_std must be finite and >= 0, got {}",
                d.noise_std
            );
        }
        let o = &self.optimizer;
        if !(o.lr > 0.0 && o.lr_final >= 0.0 && o.decay_rate > 0.0 && o.decay_rate <= 1.0) {
            bail!(
                "optimizer needs lr > 0, lr_final >= 0, 0 < decay_rate <= 1, got {}, {}, {}",
                o.lr,
                o.lr_final,
                o.decay_rate
            );
        }
        let s = &self.schedule;
        if s.steps == 0 || s.checkpoint_every == 0 || s.log_every == 0 {
            bail!("schedule.steps, checkpoint_every and log_every must be at least 1");
        }
        self.model.validate().context("model")?;
        Ok(())
    }
}

/// Loads the dataset a run configuration names.
///
/// # Errors
/// File errors (naming the file), or an `hdf5` source in a build without the feature.
pub fn load_dataset(source: &DataSource, input_frames: usize) -> Result<LearnDataset> {
    match source {
        DataSource::Mrflow { path, split } => {
            crate::data::mrflow::read(path, *split, input_frames + 1)
        }
        DataSource::Lagrangebench { path } => read_lagrangebench(path),
    }
}

#[cfg(feature = "hdf5")]
fn read_lagrangebench(path: &Path) -> Result<LearnDataset> {
    crate::data::lagrangebench::read(path)
}

#[cfg(not(feature = "hdf5"))]
fn read_lagrangebench(path: &Path) -> Result<LearnDataset> {
    bail!(
        "{}: reading LagrangeBench HDF5 datasets needs the `hdf5` cargo feature \
         (apt-get install libhdf5-dev, then build with --features hdf5)",
        path.display()
    )
}

/// Checkpoint bookkeeping (`checkpoint/state.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct State {
    /// Steps done.
    step: u64,
    /// Training wall time so far, seconds.
    wall_s: f64,
}

const CHECKPOINT_DIR: &str = "checkpoint";
const STATE: &str = "state.json";
/// The resolved configuration in a run directory.
pub const CONFIG_YAML: &str = "config.yaml";
/// The metrics log in a run directory.
pub const METRICS: &str = "metrics.jsonl";

/// Path of the weights saved at `step` in a run directory.
pub fn weights_path(run: &Path, step: u64) -> PathBuf {
    run.join(CHECKPOINT_DIR).join(format!("weights-{step}.bpk"))
}

fn optimizer_path(run: &Path, step: u64) -> PathBuf {
    run.join(CHECKPOINT_DIR)
        .join(format!("optimizer-{step}.bpk"))
}

/// `checkpoint/state.json` of a run directory, if any.
fn read_state(run: &Path) -> Result<Option<State>> {
    let path = run.join(CHECKPOINT_DIR).join(STATE);
    if !path.exists() {
        return Ok(None);
    }
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let s = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Ok(Some(s))
}

/// The step and weights of a run directory's last checkpoint, if any.
///
/// # Errors
/// When `state.json` exists but cannot be read.
pub fn last_checkpoint(run: &Path) -> Result<Option<(u64, PathBuf)>> {
    Ok(read_state(run)?.map(|s| (s.step, weights_path(run, s.step))))
}

/// Options of [`train`].
pub struct TrainOptions<'a> {
    /// Run directory.
    pub run: &'a Path,
    /// Continue the run in `run`.
    pub resume: bool,
    /// Training device (autodiff is turned on by `train`).
    pub device: &'a Device,
    /// Set to stop cleanly with a checkpoint (Ctrl-C).
    pub interrupt: Arc<AtomicBool>,
    /// Show a progress bar.
    pub progress: bool,
    /// Stop (as if interrupted) after this many steps of this invocation.
    pub max_steps: Option<u64>,
}

/// What a training invocation did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    /// Steps done in total (over every invocation).
    pub step: u64,
    /// True when interrupted or stopped by `max_steps` before the schedule ended.
    pub interrupted: bool,
    /// Mean loss of the first and the last logged interval of this invocation.
    pub first_loss: f64,
    /// See `first_loss`.
    pub last_loss: f64,
    /// Training steps per second of this invocation.
    pub steps_per_second: f64,
}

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
    },
}

impl MetricLine {
    fn step(&self) -> u64 {
        match self {
            Self::Train { step, .. } | Self::Valid { step, .. } => *step,
        }
    }
}

/// Reads `metrics.jsonl` (lines that do not parse are reported).
///
/// # Errors
/// When the file cannot be read or a line is malformed (with its number).
pub fn read_metrics(run: &Path) -> Result<Vec<MetricLine>> {
    let path = run.join(METRICS);
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).with_context(|| format!("{} line {}", path.display(), i + 1))
        })
        .collect()
}

fn save_checkpoint(
    run: &Path,
    sim: &LearnedSimulator,
    optim: &burn::optim::ModuleOptimizer,
    state: &State,
) -> Result<()> {
    let bytes = sim
        .model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| anyhow::anyhow!("serialising the weights: {e:?}"))?;
    write_atomic(&weights_path(run, state.step), |w| Ok(w.write_all(&bytes)?))?;
    let bytes = optim
        .into_bytes()
        .map_err(|e| anyhow::anyhow!("serialising the optimizer state: {e:?}"))?;
    write_atomic(&optimizer_path(run, state.step), |w| {
        Ok(w.write_all(&bytes)?)
    })?;
    let previous = last_checkpoint(run).ok().flatten();
    let text = serde_json::to_string_pretty(state)?;
    write_atomic(&run.join(CHECKPOINT_DIR).join(STATE), |w| {
        Ok(w.write_all(text.as_bytes())?)
    })?;
    // only the newest checkpoint is kept
    if let Some((old, _)) = previous.filter(|(s, _)| *s != state.step) {
        let _ = std::fs::remove_file(weights_path(run, old));
        let _ = std::fs::remove_file(optimizer_path(run, old));
    }
    Ok(())
}

fn append_metric(run: &Path, line: &MetricLine) -> Result<()> {
    let path = run.join(METRICS);
    let mut f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{}", serde_json::to_string(line)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Redraws `loss.png` from `metrics.jsonl`.
///
/// # Errors
/// When the metrics cannot be read or the picture cannot be written.
pub fn plot_loss(run: &Path) -> Result<()> {
    let lines = read_metrics(run)?;
    let train: Vec<(f64, f64)> = lines
        .iter()
        .filter_map(|l| match l {
            MetricLine::Train { step, loss, .. } => Some((*step as f64, *loss)),
            _ => None,
        })
        .collect();
    let valid: Vec<(f64, f64)> = lines
        .iter()
        .filter_map(|l| match l {
            MetricLine::Valid { step, mse20, .. } => Some((*step as f64, *mse20)),
            _ => None,
        })
        .collect();
    let series = [
        Series {
            label: "training loss (normalised acceleration MSE)".into(),
            points: train,
            mark: Mark::Line,
            colour: Some(0),
        },
        Series {
            label: "validation position MSE20 (length^2)".into(),
            points: valid,
            mark: Mark::LineDots,
            colour: Some(3),
        },
    ];
    line_plot(
        &run.join("loss.png"),
        &LinePlot {
            title: "training",
            x_label: "step",
            y_label: "loss / MSE",
            log_y: true,
            series: &series,
        },
    )?;
    Ok(())
}

/// Builds the model description of a run from its configuration and training data.
///
/// # Errors
/// When the statistics or the capacity cannot be computed.
pub fn model_spec(cfg: &RunConfig, ds: &LearnDataset, edges_per_node: f64) -> Result<ModelSpec> {
    let stats = statistics(&ds.meta, &ds.train).context("training statistics")?;
    let meta = &ds.meta;
    let n_types = ds
        .train
        .sequences
        .iter()
        .flat_map(|s| s.particle_type.iter())
        .copied()
        .max()
        .map_or(1, |m| (m.max(0) + 1) as usize);
    let features = Features {
        dim: meta.dim,
        n_velocities: cfg.data.input_frames - 1,
        n_particle_types: n_types,
        resolution: false,
        external_force: meta.external_force.is_some(),
        bounds: meta.bounds.clone(),
        periodic: meta.periodic.clone(),
        radius: meta.connectivity_radius,
    };
    let normaliser = Normaliser::new(
        (&stats.velocity.mean, &stats.velocity.std),
        (&stats.acceleration.mean, &stats.acceleration.std),
        cfg.data.noise_std,
    );
    Ok(ModelSpec {
        format: MODEL_FORMAT.into(),
        gns: cfg.model,
        features,
        normaliser,
        stats,
        noise_std: cfg.data.noise_std,
        input_frames: cfg.data.input_frames,
        meta: meta.clone(),
        edges_per_node,
    })
}

/// Trains (or continues) the run in `opts.run` with `cfg` (a resumed run reads its
/// `config.yaml` instead; pass it as `cfg`).
///
/// # Errors
/// Data, capacity and file errors, naming the file or the step; a non-finite loss stops
/// the run with the step.
pub fn train(cfg: &RunConfig, opts: &TrainOptions) -> Result<TrainSummary> {
    let run = opts.run;
    let ds = Arc::new(load_dataset(&cfg.data.source, cfg.data.input_frames)?);
    let capacity = estimate_capacity(
        &ds.meta,
        &ds.train,
        cfg.data.batch_size,
        cfg.data.edge_headroom,
        512,
    )?;
    let n_per_graph = ds
        .train
        .sequences
        .iter()
        .map(|s| s.n_particles)
        .max()
        .unwrap_or(1);
    let edges_per_node =
        capacity.edges as f64 / cfg.data.edge_headroom / (cfg.data.batch_size * n_per_graph) as f64;
    let device = opts.device.clone().autodiff();
    let (spec, start, wall0) = if opts.resume {
        let spec = ModelSpec::read(run)?;
        match read_state(run)? {
            Some(st) => (spec, st.step, st.wall_s),
            None => (spec, 0, 0.0),
        }
    } else {
        if run.join(CHECKPOINT_DIR).join(STATE).exists() {
            bail!(
                "{} already holds a run; continue it with --resume or choose another --out",
                run.display()
            );
        }
        std::fs::create_dir_all(run.join(CHECKPOINT_DIR))
            .with_context(|| format!("creating {}", run.display()))?;
        let spec = model_spec(cfg, &ds, edges_per_node)?;
        spec.write(run)?;
        let yaml = serde_yaml_ng::to_string(cfg)?;
        write_atomic(
            &run.join(CONFIG_YAML),
            |w| Ok(w.write_all(yaml.as_bytes())?),
        )?;
        let _ = std::fs::remove_file(run.join(METRICS));
        (spec, 0, 0.0)
    };
    device.seed(cfg.seed);
    let mut sim = LearnedSimulator::new(spec, &device)?;
    let mut adam = AdamConfig::new().with_epsilon(1e-8);
    if let Some(c) = cfg.optimizer.grad_clip_norm {
        adam = adam.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(
            c as f32,
        )));
    }
    let mut optim = adam.init();
    if start > 0 {
        sim = LearnedSimulator::load(run, &weights_path(run, start), &device)?;
        let bytes = std::fs::read(optimizer_path(run, start))
            .with_context(|| format!("reading {}", optimizer_path(run, start).display()))?;
        // burn-optim puts the state on Device::default() (the train binary makes that the
        // training device, DeviceArg::make_default); it moves to the parameters' device at the
        // next step either way
        optim = optim
            .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
            .map_err(|e| anyhow::anyhow!("loading the optimizer state: {e:?}"))?;
        // metrics after the checkpoint were not saved with it: drop them
        let kept: Vec<MetricLine> = read_metrics(run)?
            .into_iter()
            .filter(|l| l.step() <= start)
            .collect();
        let text: String = kept
            .iter()
            .map(|l| serde_json::to_string(l).map(|s| s + "\n"))
            .collect::<Result<_, _>>()?;
        write_atomic(&run.join(METRICS), |w| Ok(w.write_all(text.as_bytes())?))?;
        tracing::info!(step = start, "resumed");
    }
    let source = Arc::new(BatchSource::new(
        ds.clone(),
        cfg.data.input_frames,
        cfg.data.batch_size,
        cfg.data.noise_std,
        cfg.seed,
        capacity,
    )?);
    let end = cfg.schedule.steps;
    let stop_at = opts.max_steps.map_or(end, |m| (start + m).min(end));
    let mut loader = Loader::spawn(source, start..stop_at, cfg.data.prefetch);
    let bar = crate::simulate::styled_bar(opts.progress, end, "steps");
    bar.set_position(start);
    let t0 = Instant::now();
    let mut interval = (0.0f64, 0u64, Instant::now());
    let (mut first_loss, mut last_loss) = (f64::NAN, f64::NAN);
    let mut step = start;
    let mut interrupted = false;
    while step < stop_at {
        if opts.interrupt.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let Some(batch) = loader.next_batch() else {
            bail!("the loader stopped before step {step}");
        };
        let (_, host) = batch?;
        let g = host.to_device(&device);
        let loss = sim.loss(&g);
        let value: f64 = loss.clone().into_scalar::<f32>() as f64;
        if !value.is_finite() {
            bail!(
                "the training loss is not finite at step {step} ({value}); the last checkpoint is in {}",
                run.display()
            );
        }
        let grads = GradientsParams::from_grads(loss.backward(), &sim.model);
        let lr = cfg.optimizer.lr_at(step);
        sim.model = optim.step(lr, sim.model, grads);
        step += 1;
        interval.0 += value;
        interval.1 += 1;
        bar.set_position(step);
        if step.is_multiple_of(cfg.schedule.log_every) || step == stop_at {
            let mean = interval.0 / interval.1 as f64;
            let rate = interval.1 as f64 / interval.2.elapsed().as_secs_f64().max(1e-9);
            if first_loss.is_nan() {
                first_loss = mean;
            }
            last_loss = mean;
            bar.set_message(format!("loss {mean:.4e} lr {lr:.2e} {rate:.2} steps/s"));
            append_metric(
                run,
                &MetricLine::Train {
                    step,
                    loss: mean,
                    lr,
                    steps_per_s: rate,
                },
            )?;
            interval = (0.0, 0, Instant::now());
        }
        if cfg.schedule.validate_every > 0
            && step.is_multiple_of(cfg.schedule.validate_every)
            && let Some(line) = validate(&sim, &ds, cfg, step, opts.device)?
        {
            bar.println(format!("step {step}: {line:?}"));
            append_metric(run, &line)?;
        }
        if step.is_multiple_of(cfg.schedule.checkpoint_every) || step == stop_at {
            let wall = wall0 + t0.elapsed().as_secs_f64();
            save_checkpoint(run, &sim, &optim, &State { step, wall_s: wall })?;
            plot_loss(run)?;
        }
    }
    drop(loader);
    if interrupted && step > start {
        let wall = wall0 + t0.elapsed().as_secs_f64();
        save_checkpoint(run, &sim, &optim, &State { step, wall_s: wall })?;
        plot_loss(run)?;
    }
    bar.finish_and_clear();
    let done = step - start;
    Ok(TrainSummary {
        step,
        interrupted: interrupted || step < end,
        first_loss,
        last_loss,
        steps_per_second: done as f64 / t0.elapsed().as_secs_f64().max(1e-9),
    })
}

/// A validation rollout on the first validation trajectory: MSE5 and MSE20.
fn validate(
    sim: &LearnedSimulator,
    ds: &LearnDataset,
    cfg: &RunConfig,
    step: u64,
    device: &Device,
) -> Result<Option<MetricLine>> {
    let Some(seq) = ds.split(SplitName::Valid).sequences.first() else {
        return Ok(None);
    };
    let t = cfg.data.input_frames;
    let steps = cfg
        .schedule
        .validation_steps
        .min(seq.n_frames.saturating_sub(t));
    if steps == 0 {
        return Ok(None);
    }
    let dim = ds.meta.dim;
    let len = seq.n_particles * dim;
    let history = &seq.positions[..t * len];
    let pred = sim.rollout(history, &seq.particle_type, steps, device, |_| ())?;
    let truth = &seq.positions[t * len..(t + steps) * len];
    let mse = measure(ds, &pred, truth, seq.n_particles, false)?.mse_per_step;
    Ok(Some(MetricLine::Valid {
        step,
        mse5: horizon(&mse, 5),
        mse20: horizon(&mse, 20),
        steps,
    }))
}
