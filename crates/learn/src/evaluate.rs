//! Rolling a trained model out on a dataset split and measuring it against the ground
//! truth and a constant-velocity baseline (LagrangeBench's metrics: position MSE averaged
//! over the first 1, 5, 10, 20 and all steps, kinetic-energy MSE, Sinkhorn divergence),
//! with the predicted trajectories written into an output directory.
//!
//! The protocol is LagrangeBench's (its `split_valid_traj_into_n`): every trajectory of the
//! split is cut into consecutive, non-overlapping windows of `input + steps` frames
//! ([`window_starts`]); each window is rolled out from its first `input` frames, and the
//! report gives the mean and spread over all windows, with the baseline measured on the
//! same windows. Without a step count one window per trajectory runs to its last frame
//! (the full-length mode).

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::*;
use mrflow_data::{LearnDataset, Sequence, Split, SplitName};
use mrflow_graphs::PeriodicBox;
use mrflow_metrics::{
    RolloutMetrics, RolloutMetricsConfig, horizon, lagrangebench_ekin_mass, rollout_metrics,
};
use ndarray::{Array1, Array3};
use ndarray_npy::NpzWriter;
use serde::Serialize;

use crate::config::{DataSource, load_dataset};
use crate::error::LearnError;
use crate::run::RunDir;
use crate::shifting::{ParticleShifting, VelocityFilter};
use crate::simulator::{Engine, LearnedSimulator};

/// Options of [`rollout_run`].
pub struct RolloutOptions<'a> {
    /// The run directory `train` wrote.
    pub run: &'a Path,
    /// The split to roll out on.
    pub split: SplitName,
    /// Steps per trajectory (`None`: as many as the ground truth has).
    pub steps: Option<usize>,
    /// Trajectories of the split to roll out (from the first; `None`: all).
    pub trajectories: Option<usize>,
    /// At most this many windows per trajectory, evenly spaced over it ([`evenly_spaced`];
    /// `None`: all).
    pub windows: Option<usize>,
    /// Output directory.
    pub out: &'a Path,
    /// Device.
    pub device: &'a Device,
    /// Weights to use (`None`: the run's last checkpoint).
    pub weights: Option<PathBuf>,
    /// How the network is evaluated.
    pub engine: Engine,
    /// Kinetic energy and Sinkhorn divergence every this many steps of a window
    /// (LagrangeBench's inference default is 1:
    /// [`LAGRANGEBENCH_INFER_METRICS_STRIDE`](mrflow_metrics::LAGRANGEBENCH_INFER_METRICS_STRIDE); a
    /// Sinkhorn divergence takes about 0.3 s at 3,200 particles on 2 cores).
    pub metrics_stride: usize,
    /// Particle shifting after each step (`None`: the network's positions as they are).
    pub shifting: Option<ParticleShifting>,
    /// A filter of the velocities after each step, after the shift (`None`: no filter).
    pub filter: Option<VelocityFilter>,
    /// Another dataset of the same scene to roll out on (`None`: the run's own, from its
    /// `config.yaml`), e.g. more test trajectories; it must match the model's dimension,
    /// box, spacing, frame interval and connectivity radius.
    pub data: Option<DataSource>,
}

/// Metrics of one rolled-out window.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WindowReport {
    /// Index of the trajectory in the split.
    pub trajectory: usize,
    /// First frame of the window (its `input` frames start here).
    pub start: usize,
    /// Steps rolled out.
    pub steps: usize,
    /// Position MSE per step (length^2).
    pub mse_per_step: Vec<f64>,
    /// Mean over the first step.
    pub mse1: f64,
    /// Mean over the first 5 steps.
    pub mse5: f64,
    /// Mean over the first 10 steps.
    pub mse10: f64,
    /// Mean over the first 20 steps.
    pub mse20: f64,
    /// Mean over all steps.
    pub mse_all: f64,
    /// Kinetic-energy MSE over the steps (see [`mrflow_metrics::kinetic_energy`]).
    pub ekin_mse: f64,
    /// `(step, Sinkhorn divergence)` every `metrics_stride` steps.
    pub sinkhorn: Vec<(usize, f64)>,
    /// `(step, predicted, true)` kinetic energy every `metrics_stride` steps (LagrangeBench's
    /// normalisation, see [`mrflow_metrics::kinetic_energy`]).
    pub kinetic_energy: Vec<(usize, f64, f64)>,
    /// Predicted over true kinetic energy at the last step, minus one, whatever the metrics
    /// stride (the stability measure of a full-length rollout; NaN when the truth has no
    /// energy).
    pub ekin_end_error: f64,
    /// Constant-velocity extrapolation of the same window, MSE over the first 5 steps: a
    /// baseline any model must beat.
    pub constant_velocity_mse5: f64,
    /// The same over the first 20 steps.
    pub constant_velocity_mse20: f64,
    /// The baseline's position MSE per step, over the whole window.
    pub constant_velocity_mse_per_step: Vec<f64>,
    /// Wall milliseconds per rollout step (graph build + forward + integration).
    pub ms_per_step: f64,
}

/// Mean and spread of one metric over the windows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (NaN everywhere when there are none).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.into_iter().collect();
        let m = mean(v.iter().copied());
        let var = mean(v.iter().map(|x| (x - m) * (x - m)));
        let (min, max) = v
            .iter()
            .fold((f64::NAN, f64::NAN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        Self {
            mean: m,
            std: var.sqrt(),
            min,
            max,
        }
    }
}

/// Metrics of a rollout invocation (`metrics.json`): per window, and their mean and
/// spread.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RolloutReport {
    /// The split.
    pub split: SplitName,
    /// Frames before each window's first predicted step.
    pub input_frames: usize,
    /// Windows rolled out.
    pub n_windows: usize,
    /// Trajectories they came from.
    pub n_trajectories: usize,
    /// Per window.
    pub windows: Vec<WindowReport>,
    /// Over the windows.
    pub mse1: Spread,
    /// See `mse1`.
    pub mse5: Spread,
    /// See `mse1`.
    pub mse10: Spread,
    /// See `mse1`.
    pub mse20: Spread,
    /// See `mse1`.
    pub mse_all: Spread,
    /// See `mse1`.
    pub ekin_mse: Spread,
    /// Over windows and sampled steps.
    pub sinkhorn: Spread,
    /// See `mse1`: the relative kinetic-energy error at each window's last sampled step.
    pub ekin_end_error: Spread,
    /// Constant velocity on the same windows.
    pub constant_velocity_mse5: Spread,
    /// See `constant_velocity_mse5`.
    pub constant_velocity_mse20: Spread,
    /// Mean milliseconds per step.
    pub ms_per_step: f64,
    /// The particle shifting the rollouts applied, if any.
    pub shifting: Option<ParticleShifting>,
    /// The velocity filter the rollouts applied, if any.
    pub filter: Option<VelocityFilter>,
}

impl RolloutReport {
    /// The report of `windows` rolled out on `split`.
    pub fn of(
        split: SplitName,
        input_frames: usize,
        windows: Vec<WindowReport>,
        shifting: Option<ParticleShifting>,
        filter: Option<VelocityFilter>,
    ) -> Self {
        let over = |f: fn(&WindowReport) -> f64| Spread::of(windows.iter().map(f));
        let mut trajectories: Vec<usize> = windows.iter().map(|w| w.trajectory).collect();
        trajectories.dedup();
        Self {
            split,
            input_frames,
            n_windows: windows.len(),
            n_trajectories: trajectories.len(),
            mse1: over(|w| w.mse1),
            mse5: over(|w| w.mse5),
            mse10: over(|w| w.mse10),
            mse20: over(|w| w.mse20),
            mse_all: over(|w| w.mse_all),
            ekin_mse: over(|w| w.ekin_mse),
            sinkhorn: Spread::of(windows.iter().flat_map(|w| w.sinkhorn.iter().map(|s| s.1))),
            ekin_end_error: over(|w| w.ekin_end_error),
            constant_velocity_mse5: over(|w| w.constant_velocity_mse5),
            constant_velocity_mse20: over(|w| w.constant_velocity_mse20),
            ms_per_step: mean(windows.iter().map(|w| w.ms_per_step)),
            shifting,
            filter,
            windows,
        }
    }
}

/// The first frames of the consecutive, non-overlapping windows of `input + steps` frames
/// in a trajectory of `n_frames` (a trailing remainder shorter than a window is left out).
pub fn window_starts(n_frames: usize, input: usize, steps: usize) -> Vec<usize> {
    let len = input + steps;
    if len == 0 {
        return vec![];
    }
    (0..n_frames / len).map(|k| k * len).collect()
}

/// `max` of the indices `0..n`, evenly spaced and including 0 (all of them when `max >= n`).
pub fn evenly_spaced(n: usize, max: usize) -> Vec<usize> {
    if max >= n {
        return (0..n).collect();
    }
    (0..max).map(|k| k * n / max).collect()
}

fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v
        .into_iter()
        .fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Constant-velocity extrapolation of `history` (`[t, n, dim]`): `steps` frames.
pub fn constant_velocity(
    history: &[f32],
    n: usize,
    dim: usize,
    steps: usize,
    bx: &PeriodicBox,
) -> Vec<f32> {
    let len = n * dim;
    let t = history.len() / len;
    let last = &history[(t - 1) * len..];
    let prev = &history[(t - 2) * len..(t - 1) * len];
    let mut v = vec![0.0f64; len];
    let (mut a, mut b, mut d) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
    for i in 0..n {
        for k in 0..dim {
            a[k] = last[i * dim + k] as f64;
            b[k] = prev[i * dim + k] as f64;
        }
        bx.displacement(&a, &b, &mut d);
        v[i * dim..(i + 1) * dim].copy_from_slice(&d);
    }
    let mut out = Vec::with_capacity(steps * len);
    let mut x: Vec<f64> = last.iter().map(|&p| p as f64).collect();
    for _ in 0..steps {
        for i in 0..n {
            for k in 0..dim {
                x[i * dim + k] += v[i * dim + k];
            }
            bx.wrap(&mut x[i * dim..(i + 1) * dim]);
        }
        out.extend(x.iter().map(|&p| p as f32));
    }
    out
}

/// LagrangeBench's metrics of a predicted trajectory `[steps, n, dim]` against the truth,
/// kinetic energy with LagrangeBench's particle mass `2 dx^dim`; with `sinkhorn_stride`
/// `Some(s)`, kinetic energy and Sinkhorn every `s` steps, with `None` no Sinkhorn (and
/// kinetic energy at every step).
///
/// # Errors
/// When the arrays do not fit the dataset's dimension or the box is invalid.
pub fn measure(
    ds: &LearnDataset,
    pred: &[f32],
    truth: &[f32],
    n: usize,
    sinkhorn_stride: Option<usize>,
) -> Result<RolloutMetrics, LearnError> {
    let meta = &ds.meta;
    let bx = meta.periodic_box()?;
    let mut config = RolloutMetricsConfig::lagrangebench(meta.dt);
    match sinkhorn_stride {
        Some(stride) => config.stride = stride.max(1),
        None => config.sinkhorn = None,
    }
    let masses = vec![lagrangebench_ekin_mass(meta.dx, meta.dim); n];
    Ok(rollout_metrics(
        pred,
        truth,
        n,
        &bx,
        None,
        Some(&masses),
        &config,
    )?)
}

/// [`kinetic_energy_end_error`] of a rollout of `n` particles of `ds`, with its box, frame
/// interval and LagrangeBench's particle mass.
///
/// # Errors
/// As [`kinetic_energy_end_error`], and when the dataset's box is invalid.
pub(crate) fn dataset_ekin_end_error(
    ds: &LearnDataset,
    pred: &[f32],
    truth: &[f32],
    n: usize,
) -> Result<f64, LearnError> {
    let meta = &ds.meta;
    let mass = lagrangebench_ekin_mass(meta.dx, meta.dim);
    kinetic_energy_end_error(pred, truth, n, &meta.periodic_box()?, mass, meta.dt)
}

/// Predicted over true kinetic energy at the last step of a rollout (the velocity between
/// its last two frames), minus one; NaN when the truth has no energy. `m` of [`measure`]
/// samples the energy every `metrics_stride` steps only, so a full-length rollout's last
/// sampled step can lie many steps before its end: this reads the end itself (no Sinkhorn,
/// so it costs little).
///
/// # Errors
/// When the arrays do not fit the box or the particle count.
pub fn kinetic_energy_end_error(
    pred: &[f32],
    truth: &[f32],
    n: usize,
    bx: &PeriodicBox,
    mass: f64,
    frame_dt: f64,
) -> Result<f64, LearnError> {
    let frame = n * bx.dim();
    let steps = pred.len().checked_div(frame).unwrap_or(0);
    if steps < 2 {
        return Ok(f64::NAN);
    }
    let (start, end) = ((steps - 2) * frame, steps * frame);
    let config = RolloutMetricsConfig {
        frame_dt,
        stride: 1,
        sinkhorn: None,
    };
    let masses = vec![mass; n];
    let last = rollout_metrics(
        &pred[start..end],
        &truth[start.min(truth.len())..end.min(truth.len())],
        n,
        bx,
        None,
        Some(&masses),
        &config,
    )?;
    Ok(match (last.ekin_pred.last(), last.ekin_true.last()) {
        (Some(&p), Some(&t)) if t > 0.0 => p / t - 1.0,
        _ => f64::NAN,
    })
}

/// One rolled-out trajectory, for pictures.
#[derive(Clone, Debug, PartialEq)]
pub struct RolledOut {
    /// Index in the split.
    pub trajectory: usize,
    /// Particles.
    pub n: usize,
    /// `[steps, n, dim]` predicted positions.
    pub predicted: Vec<f32>,
    /// `[steps, n, dim]` true positions.
    pub truth: Vec<f32>,
    /// `[n, dim]` the last input frame.
    pub last_input: Vec<f32>,
}

/// What [`rollout_run`] measured and rolled out.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout {
    /// The metrics (also in `metrics.json`).
    pub report: RolloutReport,
    /// The dataset's metadata.
    pub meta: mrflow_data::DatasetMeta,
    /// Every rolled-out trajectory.
    pub trajectories: Vec<RolledOut>,
}

/// Errors unless `data` (the dataset `source` holds) is of the scene the model was trained
/// on (`model`, [`DatasetMeta::scene_difference`](mrflow_data::DatasetMeta::scene_difference)
/// to 1e-9 relative), naming the first key that differs.
fn check_same_scene(
    model: &mrflow_data::DatasetMeta,
    data: &mrflow_data::DatasetMeta,
    source: &DataSource,
) -> Result<(), LearnError> {
    match model.scene_difference(data, 1e-9) {
        Some((key, ours, theirs)) => Err(LearnError::Request(format!(
            "{}: {key} is {theirs}, the model was trained with {ours}",
            source.describe()
        ))),
        None => Ok(()),
    }
}

/// Rolls a run's model out on a split and writes `metrics.json` and `predictions.npz`
/// (`predicted_<k>`, `truth_<k>` `[T, N, dim]` per trajectory) into `opts.out`, and with
/// the `hdf5` feature the predicted trajectories as a LagrangeBench dataset in
/// `predicted/`. `on_step(window, windows, step, steps)` sees every step of every window.
///
/// # Errors
/// When the engine does not run on the device, the run directory or the dataset cannot be
/// read, the split has no trajectory long enough, or a rollout produces a non-finite
/// position (with the step).
pub fn rollout_run(
    opts: &RolloutOptions,
    on_step: &mut dyn FnMut(usize, usize, usize, usize),
) -> Result<Rollout, LearnError> {
    let run = RunDir::new(opts.run);
    let cfg = run.config()?;
    let weights = match &opts.weights {
        Some(w) => w.clone(),
        None => match run.last_checkpoint()? {
            Some((_, w)) => w,
            None => {
                return Err(LearnError::Run {
                    dir: opts.run.to_path_buf(),
                    reason: "holds no checkpoint yet".into(),
                });
            }
        },
    };
    // an engine the device does not have fails before the dataset is read
    opts.engine.fused_on(opts.device)?;
    let mut sim = LearnedSimulator::load(opts.run, &weights, opts.device)?;
    sim.engine = opts.engine;
    if let Some(s) = &opts.shifting {
        s.check()?;
    }
    sim.shifting = opts.shifting;
    if let Some(f) = &opts.filter {
        f.check()?;
    }
    sim.filter = opts.filter;
    let source = opts.data.as_ref().unwrap_or(&cfg.data.source);
    let ds = load_dataset(source, cfg.data.input_frames)?;
    if opts.data.is_some() {
        check_same_scene(&sim.spec.meta, &ds.meta, source)?;
    }
    let t = sim.input_frames();
    let plan = plan_windows(&ds, opts, t)?;
    std::fs::create_dir_all(opts.out).map_err(|source| mrflow_io::WriteError {
        path: opts.out.to_path_buf(),
        source,
    })?;
    let split = ds.split(opts.split);
    let mut reports = Vec::new();
    let mut rolled = Vec::new();
    for (i, w) in plan.iter().enumerate() {
        let seq = &split.sequences[w.trajectory];
        let (report, out) = roll_one(&sim, &ds, opts, w, seq, &mut |s| {
            on_step(i, plan.len(), s, w.steps)
        })?;
        reports.push(report);
        // pictures and predictions keep each trajectory's first window
        if rolled
            .last()
            .is_none_or(|r: &RolledOut| r.trajectory != w.trajectory)
        {
            rolled.push(out);
        }
    }
    let report = RolloutReport::of(opts.split, t, reports, opts.shifting, opts.filter);
    write_outputs(opts, &ds, &rolled, &report, t)?;
    Ok(Rollout {
        report,
        meta: ds.meta.clone(),
        trajectories: rolled,
    })
}

/// One window to roll out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Index of the trajectory in the split.
    pub trajectory: usize,
    /// First input frame.
    pub start: usize,
    /// Steps to predict.
    pub steps: usize,
}

impl Window {
    /// Every window of `input + steps` frames of trajectory `k` ([`window_starts`]).
    pub fn all_of(k: usize, seq: &Sequence, input: usize, steps: usize) -> Vec<Window> {
        window_starts(seq.n_frames, input, steps)
            .into_iter()
            .map(|start| Window {
                trajectory: k,
                start,
                steps,
            })
            .collect()
    }

    /// The window's `input` history frames and its `steps` true frames in `seq`
    /// (`[input, n, dim]`, `[steps, n, dim]`).
    pub fn frames<'a>(
        &self,
        seq: &'a Sequence,
        input: usize,
        dim: usize,
    ) -> (&'a [f32], &'a [f32]) {
        let len = seq.n_particles * dim;
        seq.positions[self.start * len..(self.start + input + self.steps) * len]
            .split_at(input * len)
    }
}

/// The windows of [`rollout_run`]: with a step count, every window of `t + steps` frames
/// of each chosen trajectory ([`window_starts`], thinned by [`evenly_spaced`]); without,
/// one window per trajectory from its first frame to its last.
fn plan_windows(
    ds: &LearnDataset,
    opts: &RolloutOptions,
    t: usize,
) -> Result<Vec<Window>, LearnError> {
    let sequences = &ds.split(opts.split).sequences;
    let n_traj = opts.trajectories.unwrap_or(usize::MAX).max(1);
    let mut plan = Vec::new();
    for (k, seq) in sequences.iter().enumerate().take(n_traj) {
        let windows: Vec<Window> = match opts.steps {
            Some(steps) => Window::all_of(k, seq, t, steps.max(1)),
            None if seq.n_frames > t => vec![Window {
                trajectory: k,
                start: 0,
                steps: seq.n_frames - t,
            }],
            None => vec![],
        };
        let keep = evenly_spaced(windows.len(), opts.windows.unwrap_or(usize::MAX));
        plan.extend(keep.into_iter().map(|i| windows[i]));
    }
    if plan.is_empty() {
        let need = t + opts.steps.unwrap_or(1).max(1);
        return Err(LearnError::Request(format!(
            "the {} split has no trajectory with {need} frames (input {t} + steps)",
            opts.split.as_str()
        )));
    }
    Ok(plan)
}

/// Rolls window `w` of `seq` out and measures it and the baseline.
fn roll_one(
    sim: &LearnedSimulator,
    ds: &LearnDataset,
    opts: &RolloutOptions,
    w: &Window,
    seq: &Sequence,
    on_step: &mut dyn FnMut(usize),
) -> Result<(WindowReport, RolledOut), LearnError> {
    let (t, n, dim, steps) = (sim.input_frames(), seq.n_particles, ds.meta.dim, w.steps);
    let len = n * dim;
    let (history, truth) = w.frames(seq, t, dim);
    let start = Instant::now();
    let pred = sim
        .rollout_forced(
            history,
            &seq.particle_type,
            seq.force(&ds.meta),
            steps,
            opts.device,
            on_step,
        )
        .map_err(|e| {
            LearnError::Request(format!(
                "trajectory {} of the {} split, window at frame {}: {e}",
                w.trajectory,
                opts.split.as_str(),
                w.start
            ))
        })?;
    let ms = start.elapsed().as_secs_f64() * 1e3 / steps as f64;
    let m = measure(ds, &pred, truth, n, Some(opts.metrics_stride))?;
    let base = constant_velocity(history, n, dim, steps, sim.periodic_box());
    let b = measure(ds, &base, truth, n, None)?;
    let ekin_end_error = dataset_ekin_end_error(ds, &pred, truth, n)?;
    let report = WindowReport {
        trajectory: w.trajectory,
        start: w.start,
        steps,
        mse1: horizon(&m.mse_per_step, 1),
        mse5: horizon(&m.mse_per_step, 5),
        mse10: horizon(&m.mse_per_step, 10),
        mse20: horizon(&m.mse_per_step, 20),
        mse_all: m.mse_all,
        ekin_mse: m.ekin_mse.unwrap_or(f64::NAN),
        sinkhorn: m
            .metric_steps
            .iter()
            .copied()
            .zip(m.sinkhorn_per_step.iter().copied())
            .collect(),
        kinetic_energy: m
            .metric_steps
            .iter()
            .zip(m.ekin_pred.iter().zip(&m.ekin_true))
            .map(|(&s, (&p, &t))| (s, p, t))
            .collect(),
        ekin_end_error,
        mse_per_step: m.mse_per_step,
        constant_velocity_mse5: horizon(&b.mse_per_step, 5),
        constant_velocity_mse20: horizon(&b.mse_per_step, 20),
        constant_velocity_mse_per_step: b.mse_per_step,
        ms_per_step: ms,
    };
    let out = RolledOut {
        trajectory: w.trajectory,
        n,
        predicted: pred,
        truth: truth.to_vec(),
        last_input: history[(t - 1) * len..].to_vec(),
    };
    Ok((report, out))
}

/// `predictions.npz`, the predicted dataset and `metrics.json`.
fn write_outputs(
    opts: &RolloutOptions,
    ds: &LearnDataset,
    rolled: &[RolledOut],
    report: &RolloutReport,
    t: usize,
) -> Result<(), LearnError> {
    let dim = ds.meta.dim;
    let split = ds.split(opts.split);
    let mut arrays: Vec<(String, Array3<f32>)> = Vec::new();
    let mut predicted = Split::default();
    for r in rolled {
        let steps = r.predicted.len() / (r.n * dim);
        let shape = (steps, r.n, dim);
        let array = |v: &[f32]| {
            Array3::from_shape_vec(shape, v.to_vec())
                .map_err(|e| LearnError::Request(e.to_string()))
        };
        arrays.push((format!("predicted_{}", r.trajectory), array(&r.predicted)?));
        arrays.push((format!("truth_{}", r.trajectory), array(&r.truth)?));
        let seq = &split.sequences[r.trajectory];
        let mut positions = seq.positions[..t * r.n * dim].to_vec();
        positions.extend_from_slice(&r.predicted);
        predicted.sequences.push(Sequence {
            positions,
            particle_type: seq.particle_type.clone(),
            n_frames: t + steps,
            n_particles: r.n,
            external_force: None,
        });
    }
    let types = Array1::from(split.sequences[rolled[0].trajectory].particle_type.clone());
    mrflow_io::write_atomic(&opts.out.join("predictions.npz"), |w| {
        let io = std::io::Error::other;
        let mut z = NpzWriter::new_compressed(w);
        for (name, a) in &arrays {
            z.add_array(name.as_str(), a).map_err(io)?;
        }
        z.add_array("particle_type", &types).map_err(io)?;
        z.finish().map_err(io)?;
        Ok(())
    })?;
    write_predicted(opts.out, ds, opts.split, predicted)?;
    let json =
        serde_json::to_string_pretty(report).map_err(|e| LearnError::Request(e.to_string()))?;
    Ok(mrflow_io::write_atomic_bytes(
        &opts.out.join("metrics.json"),
        json.as_bytes(),
    )?)
}

/// The predicted trajectories (input frames, then predictions) in the LagrangeBench layout
/// under `out/predicted/`: `metadata.json` and the rolled-out split's file alone, which
/// LagrangeBench's `H5Dataset` opens for that split.
#[cfg(feature = "hdf5")]
fn write_predicted(
    out: &Path,
    ds: &LearnDataset,
    split: SplitName,
    predicted: Split,
) -> Result<(), LearnError> {
    let mut pred = LearnDataset {
        meta: ds.meta.clone(),
        train: Split::default(),
        valid: Split::default(),
        test: Split::default(),
    };
    match split {
        SplitName::Train => pred.train = predicted,
        SplitName::Valid => pred.valid = predicted,
        SplitName::Test => pred.test = predicted,
    }
    Ok(mrflow_data::lagrangebench::write_splits(
        &out.join("predicted"),
        &pred,
        &[split],
    )?)
}

/// Without HDF5 the predictions are in `predictions.npz` only.
#[cfg(not(feature = "hdf5"))]
fn write_predicted(_: &Path, _: &LearnDataset, _: SplitName, _: Split) -> Result<(), LearnError> {
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trajectory_is_cut_into_consecutive_whole_windows() {
        // LagrangeBench's RPF-2D test trajectory: 20,001 frames... here 126 frames (TGV 2D),
        // input 6 + 20 steps: windows at 0, 26, 52, 78; frames 104..125 are too few
        assert_eq!(window_starts(126, 6, 20), vec![0, 26, 52, 78]);
        assert_eq!(window_starts(26, 6, 20), vec![0]);
        assert_eq!(window_starts(25, 6, 20), Vec::<usize>::new());
        assert_eq!(window_starts(10, 0, 0), Vec::<usize>::new());
        // every window fits and none overlaps
        for (n, t, s) in [(4001, 6, 20), (127, 6, 1), (1000, 6, 994)] {
            let w = window_starts(n, t, s);
            assert_eq!(w.len(), n / (t + s));
            assert!(w.windows(2).all(|p| p[1] - p[0] == t + s));
            assert!(w.last().is_none_or(|&l| l + t + s <= n));
        }
    }

    #[test]
    fn a_subset_of_windows_is_evenly_spaced_from_the_first() {
        assert_eq!(evenly_spaced(10, 3), vec![0, 3, 6]);
        assert_eq!(evenly_spaced(4, 4), vec![0, 1, 2, 3]);
        assert_eq!(evenly_spaced(4, 9), vec![0, 1, 2, 3]);
        assert_eq!(evenly_spaced(5, 1), vec![0]);
        assert_eq!(evenly_spaced(0, 3), Vec::<usize>::new());
    }

    #[test]
    fn spread_is_the_mean_population_std_and_range() {
        let s = Spread::of([1.0, 2.0, 3.0, 6.0]);
        assert_eq!((s.mean, s.min, s.max), (3.0, 1.0, 6.0));
        assert!((s.std - 3.5f64.sqrt()).abs() < 1e-15);
        let one = Spread::of([2.5]);
        assert_eq!((one.mean, one.std, one.min, one.max), (2.5, 0.0, 2.5, 2.5));
        assert!(Spread::of([]).mean.is_nan());
    }

    #[test]
    fn the_end_energy_error_is_read_at_the_last_step_whatever_the_stride() {
        // 2 particles, 7 frames: the prediction moves at the truth's speed for 5 frames and
        // at twice it over the last step, so the energy error is 0 at every sampled step of
        // stride 4 (frames 0 and 4) and (2² − 1) = 3 at the end; across the periodic seam.
        let bx = PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![true, true]).unwrap();
        let (n, v) = (2, [0.03, -0.01]);
        let frame = |x0: [f64; 2], k: f64| -> [f32; 2] {
            let mut x = [x0[0] + v[0] * k, x0[1] + v[1] * k];
            bx.wrap(&mut x);
            [x[0] as f32, x[1] as f32]
        };
        let starts = [[0.9, 0.02], [0.3, 0.5]];
        let (mut truth, mut pred) = (vec![], vec![]);
        for t in 0..7 {
            let k_pred = if t < 6 { t as f64 } else { 7.0 };
            for x0 in starts {
                truth.extend(frame(x0, t as f64));
                pred.extend(frame(x0, k_pred));
            }
        }
        let end = kinetic_energy_end_error(&pred, &truth, n, &bx, 0.5, 0.1).unwrap();
        assert!((end - 3.0).abs() < 1e-3, "end error {end}");
        let config = RolloutMetricsConfig {
            frame_dt: 0.1,
            stride: 4,
            sinkhorn: None,
        };
        let sampled = rollout_metrics(&pred, &truth, n, &bx, None, None, &config).unwrap();
        assert_eq!(sampled.metric_steps, vec![0, 4]);
        let last = sampled.ekin_pred.last().unwrap() / sampled.ekin_true.last().unwrap() - 1.0;
        assert!(
            last.abs() < 1e-3,
            "the last sampled step is not the end: {last}"
        );
        // exact rollouts: 0; no energy in the truth: NaN; one frame: NaN
        assert!(
            kinetic_energy_end_error(&truth, &truth, n, &bx, 0.5, 0.1)
                .unwrap()
                .abs()
                < 1e-12
        );
        let still: Vec<f32> = truth[..4].repeat(7);
        assert!(
            kinetic_energy_end_error(&pred, &still, n, &bx, 0.5, 0.1)
                .unwrap()
                .is_nan()
        );
        assert!(
            kinetic_energy_end_error(&pred[..4], &truth[..4], n, &bx, 0.5, 0.1)
                .unwrap()
                .is_nan()
        );
    }

    #[test]
    fn constant_velocity_is_exact_for_uniform_motion_across_the_periodic_seam() {
        // 3 particles moving at (0.07, -0.03) per frame in a periodic [0, 1) x [0, 2) box,
        // crossing x = 1 and y = 0 during the history and the extrapolation
        let bx = PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 2.0], vec![true, true]).unwrap();
        let (n, dim, v) = (3, 2, [0.07, -0.03]);
        let start = [[0.8, 0.05], [0.95, 0.1], [0.5, 1.99]];
        let at = |frame: usize| -> Vec<f32> {
            let mut out = vec![];
            for p in start {
                let mut x = [p[0] + v[0] * frame as f64, p[1] + v[1] * frame as f64];
                bx.wrap(&mut x);
                out.extend(x.iter().map(|&c| c as f32));
            }
            out
        };
        let history: Vec<f32> = (0..6).flat_map(at).collect();
        let steps = 20;
        let pred = constant_velocity(&history, n, dim, steps, &bx);
        let truth: Vec<f32> = (6..6 + steps).flat_map(at).collect();
        let mut worst = 0.0f64;
        for (p, q) in pred.chunks(dim).zip(truth.chunks(dim)) {
            let (a, b) = ([p[0] as f64, p[1] as f64], [q[0] as f64, q[1] as f64]);
            worst = worst.max(bx.distance_squared(&a, &b).sqrt());
        }
        // f32 frames: the velocity carries the rounding of two f32 positions
        assert!(worst < 1e-5, "baseline off by {worst}");
    }
}
