//! Training into a self-contained run directory ([`crate::run`]): Adam with an
//! exponentially decaying learning rate over batches from a loader thread, periodic
//! logging, validation and checkpoints, generic over the [`Objective`] it minimises.
//! [`train_gns`] sets up the GNS/LagrangeBench recipe (Sanchez-Gonzalez et al. 2020;
//! Toshev et al. 2023): MSE on the normalised acceleration with random-walk input noise.
//!
//! Interrupting (the `interrupt` flag, Ctrl-C in the binary) writes a checkpoint;
//! resuming continues the same run: batches depend only on the seed and the step, so the
//! continued run sees the batches the uninterrupted one would have (tested bit for bit).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::prelude::*;
use mrflow_data::loader::{BatchSource, Loader, TrainBatch, estimate_capacity};
use mrflow_data::{LearnDataset, SplitName};

use crate::config::{KeepBest, RunConfig, load_dataset};
use crate::error::LearnError;
use crate::objective::{NextAcceleration, Objective};
use crate::run::{Best, MetricLine, RunDir, State};
use crate::simulator::Engine;
use crate::spec::ModelSpec;

/// Edge capacities are estimated from up to this many training frames.
const CAPACITY_SAMPLE_FRAMES: usize = 512;

/// Options of a training invocation.
pub struct TrainOptions<'a> {
    /// Run directory.
    pub run: &'a Path,
    /// Continue the run in `run`.
    pub resume: bool,
    /// Training device (autodiff is turned on by the loop).
    pub device: &'a Device,
    /// Set to stop cleanly with a checkpoint (Ctrl-C).
    pub interrupt: Arc<AtomicBool>,
    /// Stop (as if interrupted) after this many steps of this invocation.
    pub max_steps: Option<u64>,
    /// How the network is differentiated: `fused` (and `auto` on the flex CPU device)
    /// runs the encoder and processor's forward and backward on the host
    /// ([`mrflow_layers::backprop`]), `burn` with Burn's autodiff.
    pub engine: Engine,
}

/// What a training invocation did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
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

/// Watches a training run: progress bars, pictures. Every method defaults to nothing.
pub trait Monitor {
    /// Training runs from step `start` to `end`.
    fn start(&mut self, start: u64, end: u64) {
        let _ = (start, end);
    }
    /// A step is done.
    fn step(&mut self, step: u64) {
        let _ = step;
    }
    /// A line was appended to `metrics.jsonl`.
    fn logged(&mut self, line: &MetricLine) {
        let _ = line;
    }
    /// A checkpoint of `run` was written at `step`.
    fn checkpoint(&mut self, run: &RunDir, step: u64) {
        let _ = (run, step);
    }
    /// The invocation ends.
    fn finish(&mut self) {}
}

/// A monitor that shows nothing.
pub struct Silent;

impl Monitor for Silent {}

/// Trains (or continues) the GNS run in `opts.run` with `cfg` (a resumed run reads its
/// `config.yaml`; pass it as `cfg`): loads the dataset, sizes the batches, writes
/// `config.yaml` and `model.json` for a new run, and calls [`fit`].
///
/// # Errors
/// Data, capacity and file errors, naming the file or the step; a non-finite loss stops
/// the run with the step.
pub fn train_gns(
    cfg: &RunConfig,
    opts: &TrainOptions,
    monitor: &mut dyn Monitor,
) -> Result<TrainSummary, LearnError> {
    let run = RunDir::new(opts.run);
    let ds = Arc::new(load_dataset(&cfg.data.source, cfg.data.input_frames)?);
    check_validation_windows(cfg, &ds)?;
    let d = &cfg.data;
    let capacity = estimate_capacity(
        &ds.meta,
        &ds.train,
        d.batch_size,
        d.edge_headroom,
        CAPACITY_SAMPLE_FRAMES,
    )?;
    let spec = if opts.resume {
        ModelSpec::read(opts.run)?
    } else {
        let nodes = ds
            .train
            .sequences
            .iter()
            .map(|s| s.n_particles)
            .max()
            .unwrap_or(1);
        let edges_per_node =
            capacity.edges as f64 / d.edge_headroom / (d.batch_size * nodes) as f64;
        let spec = ModelSpec::new(cfg, &ds, edges_per_node)?;
        run.create(cfg)?;
        spec.write(opts.run)?;
        spec
    };
    let source = BatchSource::new(
        ds.clone(),
        d.input_frames,
        d.batch_size,
        d.noise_std(&spec.stats),
        cfg.seed,
        capacity,
    )?
    .with_pushforward(d.pushforward.clone())?
    .with_position_correction(d.noise_position_correction.unwrap_or(0.0))
    .with_position_jitter(d.noise_position_jitter.unwrap_or(0.0))
    .with_noise_following_speed(d.noise_follows_speed)
    .with_noise_levels(d.noise_levels)
    .with_loss_speed_power(d.loss_speed_power);
    if let Some((lo, hi)) = source.loss_weight_range() {
        tracing::info!(
            power = d.loss_speed_power.unwrap_or(0.0),
            min = lo,
            max = hi,
            "loss weights by speed (mean 1 over the training windows)"
        );
    }
    if let Some(c) = spec.features.speed_reference {
        tracing::info!(
            reference = c,
            velocity_std = ?spec.stats.velocity.std,
            acceleration_std = ?spec.stats.acceleration.std,
            "inputs and accelerations in units of each graph's speed (statistics of the scaled data)"
        );
    }
    let objective = NextAcceleration::new(cfg.model, spec)
        .with_validation(
            ds,
            cfg.schedule.validation_steps,
            cfg.schedule.validation_windows,
        )
        .with_full_length_validation(cfg.schedule.validation_full_length)
        .with_host_backward(opts.engine.fused_on(opts.device)?);
    fit(&objective, cfg, Arc::new(source), opts, monitor)
}

/// A run that validates needs a validation window of `input_frames + validation_steps`
/// frames; without one it would train blind, so it stops before the first step.
fn check_validation_windows(cfg: &RunConfig, ds: &LearnDataset) -> Result<(), LearnError> {
    let s = &cfg.schedule;
    if s.validate_every == 0 {
        return Ok(());
    }
    let need = cfg.data.input_frames + s.validation_steps.max(1);
    let valid = &ds.split(SplitName::Valid).sequences;
    let longest = valid.iter().map(|q| q.n_frames).max().unwrap_or(0);
    if longest >= need {
        return Ok(());
    }
    Err(LearnError::Data(mrflow_data::DataError::unusable(
        format!("the valid split of {}", cfg.data.source.describe()),
        format!(
            "{} trajectories, the longest of {longest} frames: no validation window of \
             input_frames + schedule.validation_steps = {need} frames; lower \
             schedule.validation_steps or set schedule.validate_every: 0",
            valid.len()
        ),
    )))
}

/// The optimiser of `cfg`: Adam (epsilon 1e-8), with gradient-norm clipping if asked.
fn optimizer(cfg: &RunConfig) -> ModuleOptimizer {
    let mut adam = AdamConfig::new().with_epsilon(1e-8);
    if let Some(c) = cfg.optimizer.grad_clip_norm {
        adam = adam.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(
            c as f32,
        )));
    }
    adam.init()
}

/// The state a (resumed) run starts from: the model, the optimiser, the step and the wall
/// time so far.
fn start_state<O: Objective>(
    objective: &O,
    cfg: &RunConfig,
    run: &RunDir,
    device: &Device,
) -> Result<(O::Model, ModuleOptimizer, State), LearnError> {
    device.seed(cfg.seed);
    let model = objective.init(device)?;
    let optim = optimizer(cfg);
    let Some(state) = run.state()? else {
        return Ok((
            model,
            optim,
            State {
                step: 0,
                wall_s: 0.0,
            },
        ));
    };
    let model = RunDir::load_weights(&run.weights(state.step), model)?;
    let optim = run.load_optimizer(state.step, optim)?;
    // metrics after the checkpoint were not saved with it: drop them
    run.truncate_metrics(state.step)?;
    tracing::info!(step = state.step, "resumed");
    Ok((model, optim, state))
}

/// Running means of the loss over logging intervals.
struct Interval {
    sum: f64,
    steps: u64,
    since: Instant,
    first: f64,
    last: f64,
}

impl Interval {
    fn new() -> Self {
        Self {
            sum: 0.0,
            steps: 0,
            since: Instant::now(),
            first: f64::NAN,
            last: f64::NAN,
        }
    }

    /// The interval's line, and a new interval.
    fn close(&mut self, step: u64, lr: f64) -> MetricLine {
        let loss = self.sum / self.steps.max(1) as f64;
        let steps_per_s = self.steps as f64 / self.since.elapsed().as_secs_f64().max(1e-9);
        if self.first.is_nan() {
            self.first = loss;
        }
        self.last = loss;
        (self.sum, self.steps, self.since) = (0.0, 0, Instant::now());
        MetricLine::Train {
            step,
            loss,
            lr,
            steps_per_s,
        }
    }
}

/// The run directory and schedule of a training loop, for its bookkeeping.
struct Books<'a, O> {
    objective: &'a O,
    cfg: &'a RunConfig,
    run: RunDir,
    /// The device validation runs on (autodiff off).
    device: &'a Device,
    /// Wall time of earlier invocations, and the start of this one.
    wall: (f64, Instant),
    /// The best validation so far (`schedule.keep_best`), whose weights are kept.
    best: std::cell::Cell<Option<Best>>,
}

impl<O: Objective> Books<'_, O> {
    /// Logs the loss interval and validates when the schedule says so; `last` is the last
    /// step of this invocation.
    fn after_step(
        &self,
        model: &O::Model,
        (step, lr, last): (u64, f64, bool),
        interval: &mut Interval,
        monitor: &mut dyn Monitor,
    ) -> Result<(), LearnError> {
        let s = &self.cfg.schedule;
        if step.is_multiple_of(s.log_every) || last {
            let line = interval.close(step, lr);
            self.run.append_metric(&line)?;
            monitor.logged(&line);
        }
        if s.validate_every > 0
            && step.is_multiple_of(s.validate_every)
            && let Some(line) = self.objective.validate(model, step, self.device)?
        {
            self.run.append_metric(&line)?;
            monitor.logged(&line);
            if let MetricLine::Valid {
                mse20, full_length, ..
            } = line
            {
                let best = Best {
                    step,
                    mse20,
                    ekin_end_abs_error: full_length.map(|f| f.ekin_end_abs_error),
                };
                let score = |b: &Best| match s.keep_best {
                    KeepBest::Mse20 => b.mse20,
                    KeepBest::FullLength => b.ekin_end_abs_error.unwrap_or(f64::NAN),
                };
                if score(&best).is_finite()
                    && self.best.get().is_none_or(|b| {
                        let kept = score(&b);
                        kept.is_nan() || score(&best) < kept
                    })
                {
                    self.run.save_best(model, &best)?;
                    self.best.set(Some(best));
                }
            }
        }
        Ok(())
    }

    /// Saves the model and optimiser at `step`.
    fn checkpoint(
        &self,
        model: &O::Model,
        optim: &ModuleOptimizer,
        step: u64,
        monitor: &mut dyn Monitor,
    ) -> Result<(), LearnError> {
        let state = State {
            step,
            wall_s: self.wall.0 + self.wall.1.elapsed().as_secs_f64(),
        };
        self.run.save_checkpoint(model, optim, &state)?;
        monitor.checkpoint(&self.run, step);
        Ok(())
    }
}

/// Minimises `objective` over the batches of `source` with the optimiser and schedule of
/// `cfg`, in the run directory `opts.run` (created by the caller, with its
/// `config.yaml`), from its last checkpoint when there is one.
///
/// # Errors
/// Batch, file and validation errors; a non-finite loss stops the run with the step.
pub fn fit<O: Objective>(
    objective: &O,
    cfg: &RunConfig,
    source: Arc<BatchSource>,
    opts: &TrainOptions,
    monitor: &mut dyn Monitor,
) -> Result<TrainSummary, LearnError> {
    let device = opts.device.clone().autodiff();
    let run = RunDir::new(opts.run);
    let (mut model, mut optim, state) = start_state(objective, cfg, &run, &device)?;
    let best = std::cell::Cell::new(run.best()?);
    let books = Books {
        objective,
        cfg,
        run,
        device: opts.device,
        wall: (state.wall_s, Instant::now()),
        best,
    };
    let (start, end) = (state.step, cfg.schedule.steps);
    let stop_at = opts.max_steps.map_or(end, |m| (start + m).min(end));
    let capacity = source.capacity();
    let mut loader = Loader::spawn(source, start..stop_at, cfg.data.prefetch);
    monitor.start(start, end);
    let mut interval = Interval::new();
    let mut step = start;
    let mut interrupted = false;
    while step < stop_at {
        if opts.interrupt.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let Some(batch) = loader.next_batch() else {
            return Err(LearnError::Request(format!(
                "the loader stopped before step {step}"
            )));
        };
        let host = match batch?.1 {
            TrainBatch::Graph(g) => *g,
            TrainBatch::Unroll(windows) => {
                objective.pushforward(&model, &windows, capacity, &device)?
            }
        };
        let g = host.to_device(&device);
        let (value, grads) = objective.gradients(&model, &host, &g)?;
        if !value.is_finite() {
            let run = opts.run.to_path_buf();
            return Err(LearnError::Loss { step, value, run });
        }
        let lr = cfg.optimizer.lr_at(step);
        model = optim.step(lr, model, grads);
        step += 1;
        (interval.sum, interval.steps) = (interval.sum + value, interval.steps + 1);
        monitor.step(step);
        let last = step == stop_at;
        books.after_step(&model, (step, lr, last), &mut interval, monitor)?;
        if step.is_multiple_of(cfg.schedule.checkpoint_every) || last {
            books.checkpoint(&model, &optim, step, monitor)?;
        }
    }
    drop(loader);
    if interrupted && step > start {
        books.checkpoint(&model, &optim, step, monitor)?;
    }
    monitor.finish();
    Ok(TrainSummary {
        step,
        interrupted: interrupted || step < end,
        first_loss: interval.first,
        last_loss: interval.last,
        steps_per_second: (step - start) as f64 / books.wall.1.elapsed().as_secs_f64().max(1e-9),
    })
}
