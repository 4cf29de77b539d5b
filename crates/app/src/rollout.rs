//! Rolling a trained model out on a dataset split and measuring it against the ground
//! truth (LagrangeBench's metrics: position MSE averaged over the first 5, 20 and all
//! steps, kinetic-energy MSE, Sinkhorn distance), with the predicted trajectories and
//! pictures written into an output directory.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use ndarray::{Array1, Array3};
use ndarray_npy::NpzWriter;
use serde::Serialize;

use crate::data::{LearnDataset, Sequence, Split, SplitName};
use crate::dataset::write_atomic;
use crate::metrics::{
    RolloutMetrics, RolloutMetricsConfig, lagrangebench_ekin_mass, rollout_metrics,
};
use crate::model::{Engine, LearnedSimulator};
use crate::plot::{LinePlot, Mark, ParticlePlot, Series, line_plot, panels};
use crate::train::{CONFIG_YAML, RunConfig, last_checkpoint, load_dataset};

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
    /// Draw the pictures.
    pub pictures: bool,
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
    /// Kinetic-energy MSE over the steps (see [`crate::metrics::kinetic_energy`]).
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

/// Mean of the first `k` (or all, when fewer) per-step errors.
pub(crate) fn horizon(mse: &[f64], k: usize) -> f64 {
    mean(mse[..k.min(mse.len())].iter().copied())
}

/// Constant-velocity extrapolation of `history` (`[t, n, dim]`): `steps` frames.
pub fn constant_velocity(
    history: &[f32],
    n: usize,
    dim: usize,
    steps: usize,
    bx: &mrflow_graphs::PeriodicBox,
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
pub(crate) fn measure(
    ds: &LearnDataset,
    pred: &[f32],
    truth: &[f32],
    n: usize,
    sinkhorn: bool,
) -> Result<RolloutMetrics> {
    let meta = &ds.meta;
    let bx = crate::data::window::periodic_box(meta)?;
    let steps = pred.len() / (n * meta.dim).max(1);
    let mut config = RolloutMetricsConfig::lagrangebench(meta.dt);
    config.stride = steps.div_ceil(SINKHORN_SAMPLES).max(1);
    if !sinkhorn {
        config.sinkhorn = None;
    }
    let masses = vec![lagrangebench_ekin_mass(meta.dx, meta.dim); n];
    rollout_metrics(pred, truth, n, &bx, None, Some(&masses), &config)
}

/// Rolls a run's model out on a split and writes `metrics.json`, `predictions.npz`
/// (`predicted_<k>`, `truth_<k>` `[T, N, dim]` per trajectory), with the `hdf5` feature the
/// predicted trajectories as a LagrangeBench dataset in `predicted/`, and, when asked,
/// `error.png` and `snapshots_<k>.png` into `opts.out`.
///
/// # Errors
/// When the engine does not run on the device, the run directory or the dataset cannot be
/// read, the split has no trajectory long enough, or a rollout produces a non-finite
/// position (with the step).
pub fn rollout_run(opts: &RolloutOptions) -> Result<RolloutReport> {
    let cfg = RunConfig::load(&opts.run.join(CONFIG_YAML))?;
    let weights = match &opts.weights {
        Some(w) => w.clone(),
        None => match last_checkpoint(opts.run)? {
            Some((_, w)) => w,
            None => bail!("{} holds no checkpoint yet", opts.run.display()),
        },
    };
    // an engine the device does not have fails before the dataset is read
    opts.engine.fused_on(opts.device)?;
    let mut sim = LearnedSimulator::load(opts.run, &weights, opts.device)?;
    sim.engine = opts.engine;
    let ds = load_dataset(&cfg.data.source, cfg.data.input_frames)?;
    let split: &Split = ds.split(opts.split);
    let t = sim.spec.input_frames;
    let dim = ds.meta.dim;
    let chosen: Vec<(usize, &Sequence)> = split
        .sequences
        .iter()
        .enumerate()
        .filter(|(_, s)| s.n_frames > t)
        .take(opts.trajectories.max(1))
        .collect();
    if chosen.is_empty() {
        bail!(
            "the {} split has no trajectory with more than {t} frames",
            opts.split.as_str()
        );
    }
    std::fs::create_dir_all(opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let mut reports = Vec::new();
    let mut arrays: Vec<(String, Array3<f32>)> = Vec::new();
    let mut predicted = Split::default();
    for (k, seq) in chosen {
        let n = seq.n_particles;
        let len = n * dim;
        let steps = opts.steps.unwrap_or(usize::MAX).min(seq.n_frames - t);
        let history = &seq.positions[..t * len];
        let bar = crate::simulate::styled_bar(opts.pictures, steps as u64, "steps");
        let start = Instant::now();
        let pred = sim
            .rollout(history, &seq.particle_type, steps, opts.device, |s| {
                bar.set_position(s as u64 + 1)
            })
            .with_context(|| format!("trajectory {k} of the {} split", opts.split.as_str()))?;
        let ms = start.elapsed().as_secs_f64() * 1e3 / steps as f64;
        bar.finish_and_clear();
        let truth = &seq.positions[t * len..(t + steps) * len];
        let m = measure(&ds, &pred, truth, n, true)?;
        let base = constant_velocity(history, n, dim, steps.min(20), sim.periodic_box());
        let b = measure(&ds, &base, &truth[..steps.min(20) * len], n, false)?;
        reports.push(TrajectoryReport {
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
        });
        let mut positions = history.to_vec();
        positions.extend_from_slice(&pred);
        predicted.sequences.push(Sequence {
            positions,
            particle_type: seq.particle_type.clone(),
            n_frames: t + steps,
            n_particles: n,
        });
        let shape = (steps, n, dim);
        arrays.push((
            format!("predicted_{k}"),
            Array3::from_shape_vec(shape, pred.clone())?,
        ));
        arrays.push((
            format!("truth_{k}"),
            Array3::from_shape_vec(shape, truth.to_vec())?,
        ));
        if opts.pictures {
            snapshots(
                &opts.out.join(format!("snapshots_{k}.png")),
                &ds,
                &pred,
                truth,
                &history[(t - 1) * len..],
                n,
                steps,
            )?;
        }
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
    let npz = opts.out.join("predictions.npz");
    write_atomic(&npz, |w| {
        let mut z = NpzWriter::new_compressed(w);
        for (name, a) in &arrays {
            z.add_array(name.as_str(), a)?;
        }
        let types: Vec<i32> = split.sequences[0].particle_type.clone();
        z.add_array("particle_type", &Array1::from(types))?;
        z.finish()?;
        Ok(())
    })?;
    write_predicted(opts.out, &ds, opts.split, predicted)?;
    let json = serde_json::to_string_pretty(&report)?;
    write_atomic(&opts.out.join("metrics.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    if opts.pictures {
        error_plot(&opts.out.join("error.png"), &report)?;
    }
    Ok(report)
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
) -> Result<()> {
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
    crate::data::lagrangebench::write(&out.join("predicted"), &pred)
}

/// Without HDF5 the predictions are in `predictions.npz` only.
#[cfg(not(feature = "hdf5"))]
fn write_predicted(_: &Path, _: &LearnDataset, _: SplitName, _: Split) -> Result<()> {
    Ok(())
}

fn error_plot(path: &Path, report: &RolloutReport) -> Result<()> {
    let series: Vec<Series> = report
        .trajectories
        .iter()
        .map(|r| Series {
            label: format!("trajectory {}", r.trajectory),
            points: r
                .mse_per_step
                .iter()
                .enumerate()
                .map(|(s, &m)| ((s + 1) as f64, m))
                .collect(),
            mark: Mark::Line,
            colour: None,
        })
        .collect();
    line_plot(
        path,
        &LinePlot {
            title: "rollout position error",
            x_label: "rollout step",
            y_label: "position MSE [length^2]",
            log_y: true,
            series: &series,
        },
    )?;
    Ok(())
}

/// Ground truth and prediction side by side at three steps, coloured by speed (the first
/// step's from the last input frame).
#[allow(clippy::too_many_arguments)]
fn snapshots(
    path: &Path,
    ds: &LearnDataset,
    pred: &[f32],
    truth: &[f32],
    last_input: &[f32],
    n: usize,
    steps: usize,
) -> Result<()> {
    let meta = &ds.meta;
    if meta.dim != 2 {
        return Ok(());
    }
    let len = n * 2;
    let picks: Vec<usize> = [0, steps / 2, steps - 1].into_iter().collect();
    let mut data: Vec<(String, Vec<[f64; 2]>, Vec<f64>)> = Vec::new();
    for &k in &picks {
        for (name, v) in [("truth", truth), ("prediction", pred)] {
            let x = &v[k * len..(k + 1) * len];
            let prev = if k == 0 {
                last_input
            } else {
                &v[(k - 1) * len..k * len]
            };
            let pos: Vec<[f64; 2]> = x
                .chunks_exact(2)
                .map(|p| [p[0] as f64, p[1] as f64])
                .collect();
            let speed: Vec<f64> = x
                .chunks_exact(2)
                .zip(prev.chunks_exact(2))
                .map(|(a, b)| {
                    let mut d = [0.0; 2];
                    for ax in 0..2 {
                        let mut s = (a[ax] - b[ax]) as f64;
                        if meta.periodic[ax] {
                            let l = meta.bounds[ax][1] - meta.bounds[ax][0];
                            s -= l * (s / l).round();
                        }
                        d[ax] = s;
                    }
                    (d[0] * d[0] + d[1] * d[1]).sqrt() / meta.dt
                })
                .collect();
            data.push((format!("{name}, step {}", k + 1), pos, speed));
        }
    }
    let plots: Vec<ParticlePlot> = data
        .iter()
        .map(|(title, pos, speed)| ParticlePlot {
            title,
            positions: pos,
            values: speed,
            value_label: "speed [length/time]",
            x_range: (meta.bounds[0][0], meta.bounds[0][1]),
            y_range: (meta.bounds[1][0], meta.bounds[1][1]),
        })
        .collect();
    panels(
        path,
        "ground truth (left) and prediction (right)",
        &plots,
        None,
    )?;
    Ok(())
}
