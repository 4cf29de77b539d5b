//! Rolling a trained model out on a dataset split and measuring it against the ground
//! truth and a constant-velocity baseline (LagrangeBench's metrics: position MSE averaged
//! over the first 5, 20 and all steps, kinetic-energy MSE, Sinkhorn divergence), with the
//! predicted trajectories written into an output directory.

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

use crate::config::load_dataset;
use crate::error::LearnError;
use crate::run::RunDir;
use crate::simulator::{Engine, LearnedSimulator};

/// Kinetic energy and Sinkhorn distances are computed at about this many evenly spaced
/// steps of a rollout (a Sinkhorn divergence takes about 0.3 s at 3,200 particles).
pub const SINKHORN_SAMPLES: usize = 5;

/// Options of [`rollout_run`].
pub struct RolloutOptions<'a> {
    /// The run directory `train` wrote.
    pub run: &'a Path,
    /// The split to roll out on.
    pub split: SplitName,
    /// Steps per trajectory (`None`: as many as the ground truth has).
    pub steps: Option<usize>,
    /// Trajectories of the split to roll out (from the first).
    pub trajectories: usize,
    /// Output directory.
    pub out: &'a Path,
    /// Device.
    pub device: &'a Device,
    /// Weights to use (`None`: the run's last checkpoint).
    pub weights: Option<PathBuf>,
    /// How the network is evaluated.
    pub engine: Engine,
}

/// Metrics of one rolled-out trajectory.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrajectoryReport {
    /// Index in the split.
    pub trajectory: usize,
    /// Steps rolled out.
    pub steps: usize,
    /// Position MSE per step (length^2).
    pub mse_per_step: Vec<f64>,
    /// Mean over the first 5 steps.
    pub mse5: f64,
    /// Mean over the first 20 steps.
    pub mse20: f64,
    /// Mean over all steps.
    pub mse_all: f64,
    /// Kinetic-energy MSE over the steps (see [`mrflow_metrics::kinetic_energy`]).
    pub ekin_mse: f64,
    /// `(step, Sinkhorn divergence)` at evenly spaced steps.
    pub sinkhorn: Vec<(usize, f64)>,
    /// The same for a constant-velocity extrapolation: a baseline any model must beat.
    pub baseline_mse20: f64,
    /// Wall milliseconds per rollout step (graph build + forward + integration).
    pub ms_per_step: f64,
}

/// Metrics of a rollout invocation (`metrics.json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RolloutReport {
    /// The split.
    pub split: SplitName,
    /// Per trajectory.
    pub trajectories: Vec<TrajectoryReport>,
    /// Means over trajectories.
    pub mse5: f64,
    /// See `mse5`.
    pub mse20: f64,
    /// See `mse5`.
    pub mse_all: f64,
    /// See `mse5`.
    pub ekin_mse: f64,
    /// Mean Sinkhorn divergence over trajectories and sampled steps.
    pub sinkhorn: f64,
    /// Constant-velocity baseline MSE20, mean over trajectories.
    pub baseline_mse20: f64,
    /// Mean milliseconds per step.
    pub ms_per_step: f64,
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
/// kinetic energy with LagrangeBench's particle mass `2 dx^dim`, kinetic energy and
/// Sinkhorn every `stride` steps.
///
/// # Errors
/// When the arrays do not fit the dataset's dimension or the box is invalid.
pub fn measure(
    ds: &LearnDataset,
    pred: &[f32],
    truth: &[f32],
    n: usize,
    sinkhorn: bool,
) -> Result<RolloutMetrics, LearnError> {
    let meta = &ds.meta;
    let bx = meta.periodic_box()?;
    let steps = pred.len() / (n * meta.dim).max(1);
    let mut config = RolloutMetricsConfig::lagrangebench(meta.dt);
    config.stride = steps.div_ceil(SINKHORN_SAMPLES).max(1);
    if !sinkhorn {
        config.sinkhorn = None;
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

/// Rolls a run's model out on a split and writes `metrics.json` and `predictions.npz`
/// (`predicted_<k>`, `truth_<k>` `[T, N, dim]` per trajectory) into `opts.out`, and with
/// the `hdf5` feature the predicted trajectories as a LagrangeBench dataset in
/// `predicted/`. `on_step(k, step, steps)` sees every step of trajectory `k`.
///
/// # Errors
/// When the engine does not run on the device, the run directory or the dataset cannot be
/// read, the split has no trajectory long enough, or a rollout produces a non-finite
/// position (with the step).
pub fn rollout_run(
    opts: &RolloutOptions,
    on_step: &mut dyn FnMut(usize, usize, usize),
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
    let ds = load_dataset(&cfg.data.source, cfg.data.input_frames)?;
    let t = sim.input_frames();
    let chosen: Vec<(usize, &Sequence)> = ds
        .split(opts.split)
        .sequences
        .iter()
        .enumerate()
        .filter(|(_, s)| s.n_frames > t)
        .take(opts.trajectories.max(1))
        .collect();
    if chosen.is_empty() {
        return Err(LearnError::Request(format!(
            "the {} split has no trajectory with more than {t} frames",
            opts.split.as_str()
        )));
    }
    std::fs::create_dir_all(opts.out).map_err(|source| mrflow_io::WriteError {
        path: opts.out.to_path_buf(),
        source,
    })?;
    let mut reports = Vec::new();
    let mut rolled = Vec::new();
    for (k, seq) in chosen {
        let steps = opts.steps.unwrap_or(usize::MAX).min(seq.n_frames - t);
        let (report, out) = roll_one(&sim, &ds, opts, k, seq, steps, &mut |s| {
            on_step(k, s, steps)
        })?;
        reports.push(report);
        rolled.push(out);
    }
    let report = RolloutReport {
        split: opts.split,
        mse5: mean(reports.iter().map(|r| r.mse5)),
        mse20: mean(reports.iter().map(|r| r.mse20)),
        mse_all: mean(reports.iter().map(|r| r.mse_all)),
        ekin_mse: mean(reports.iter().map(|r| r.ekin_mse)),
        sinkhorn: mean(reports.iter().flat_map(|r| r.sinkhorn.iter().map(|s| s.1))),
        baseline_mse20: mean(reports.iter().map(|r| r.baseline_mse20)),
        ms_per_step: mean(reports.iter().map(|r| r.ms_per_step)),
        trajectories: reports,
    };
    write_outputs(opts, &ds, &rolled, &report, t)?;
    Ok(Rollout {
        report,
        meta: ds.meta.clone(),
        trajectories: rolled,
    })
}

/// Rolls trajectory `k` out for `steps` steps and measures it and the baseline.
fn roll_one(
    sim: &LearnedSimulator,
    ds: &LearnDataset,
    opts: &RolloutOptions,
    k: usize,
    seq: &Sequence,
    steps: usize,
    on_step: &mut dyn FnMut(usize),
) -> Result<(TrajectoryReport, RolledOut), LearnError> {
    let (t, n, dim) = (sim.input_frames(), seq.n_particles, ds.meta.dim);
    let len = n * dim;
    let history = &seq.positions[..t * len];
    let start = Instant::now();
    let pred = sim
        .rollout(history, &seq.particle_type, steps, opts.device, |s| {
            on_step(s)
        })
        .map_err(|e| {
            LearnError::Request(format!(
                "trajectory {k} of the {} split: {e}",
                opts.split.as_str()
            ))
        })?;
    let ms = start.elapsed().as_secs_f64() * 1e3 / steps as f64;
    let truth = &seq.positions[t * len..(t + steps) * len];
    let m = measure(ds, &pred, truth, n, true)?;
    let base = constant_velocity(history, n, dim, steps.min(20), sim.periodic_box());
    let b = measure(ds, &base, &truth[..steps.min(20) * len], n, false)?;
    let report = TrajectoryReport {
        trajectory: k,
        steps,
        mse5: horizon(&m.mse_per_step, 5),
        mse20: horizon(&m.mse_per_step, 20),
        mse_all: m.mse_all,
        ekin_mse: m.ekin_mse.unwrap_or(f64::NAN),
        sinkhorn: m
            .metric_steps
            .iter()
            .copied()
            .zip(m.sinkhorn_per_step.iter().copied())
            .collect(),
        mse_per_step: m.mse_per_step,
        baseline_mse20: horizon(&b.mse_per_step, 20),
        ms_per_step: ms,
    };
    let out = RolledOut {
        trajectory: k,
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
/// under `out/predicted/`, in the slot of the rolled-out split, so every reader of the
/// dataset reads them.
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
    Ok(mrflow_data::lagrangebench::write(
        &out.join("predicted"),
        &pred,
    )?)
}

/// Without HDF5 the predictions are in `predictions.npz` only.
#[cfg(not(feature = "hdf5"))]
fn write_predicted(_: &Path, _: &LearnDataset, _: SplitName, _: Split) -> Result<(), LearnError> {
    Ok(())
}
