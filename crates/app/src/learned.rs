//! What the binaries show of learning: a progress bar and `loss.png` while training, and
//! `error.png`, `energy.png` and `snapshots_<k>.png` after a rollout.

use std::path::Path;

use anyhow::Result;
use indicatif::ProgressBar;

use mrflow_data::DatasetMeta;
use mrflow_learn::evaluate::WindowReport;
use mrflow_learn::run::{MetricLine, RunDir};
use mrflow_learn::train::Monitor;
use mrflow_learn::{Rollout, RolloutReport};

use crate::plot::{LinePlot, Mark, ParticlePlot, Series, line_plot, panels};
use crate::simulate::styled_bar;

/// A training monitor with a progress bar (loss, learning rate, steps per second) that
/// redraws `loss.png` at every checkpoint.
pub struct TrainProgress {
    bar: ProgressBar,
    show: bool,
}

impl TrainProgress {
    /// A monitor whose bar is shown when `show`.
    pub fn new(show: bool) -> Self {
        Self {
            bar: ProgressBar::hidden(),
            show,
        }
    }
}

impl Monitor for TrainProgress {
    fn start(&mut self, start: u64, end: u64) {
        self.bar = styled_bar(self.show, end, "steps");
        self.bar.set_position(start);
    }

    fn step(&mut self, step: u64) {
        self.bar.set_position(step);
    }

    fn logged(&mut self, line: &MetricLine) {
        match line {
            MetricLine::Train {
                loss,
                lr,
                steps_per_s,
                ..
            } => self.bar.set_message(format!(
                "loss {loss:.4e} lr {lr:.2e} {steps_per_s:.2} steps/s"
            )),
            MetricLine::Valid { step, .. } => self.bar.println(format!("step {step}: {line:?}")),
        }
    }

    fn checkpoint(&mut self, run: &RunDir, step: u64) {
        // a picture that cannot be drawn must not stop a training run
        if let Err(e) = plot_loss(run) {
            tracing::warn!(step, "loss.png not drawn: {e:#}");
        }
    }

    fn finish(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// `error.png` (position MSE against rollout step, the constant-velocity baseline's mean
/// beside it), `energy.png` (kinetic energy of prediction and truth) and
/// `snapshots_<k>.png` of a rollout into `out`.
///
/// # Errors
/// When a picture cannot be written.
pub fn rollout_pictures(out: &Path, rollout: &Rollout) -> Result<()> {
    for r in &rollout.trajectories {
        let steps = r.predicted.len() / (r.n * rollout.meta.dim).max(1);
        snapshots(
            &out.join(format!("snapshots_{}.png", r.trajectory)),
            &rollout.meta,
            &r.predicted,
            &r.truth,
            &r.last_input,
            r.n,
            steps,
        )?;
    }
    error_plot(&out.join("error.png"), &rollout.report)?;
    energy_plot(&out.join("energy.png"), &rollout.report)
}

/// Redraws `loss.png` from `metrics.jsonl`.
///
/// # Errors
/// When the metrics cannot be read or the picture cannot be written.
pub fn plot_loss(run: &RunDir) -> Result<()> {
    let lines = run.metrics()?;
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
    let full: Vec<(f64, f64)> = lines
        .iter()
        .filter_map(|l| match l {
            MetricLine::Valid {
                step,
                full_length: Some(f),
                ..
            } => Some((*step as f64, f.ekin_end_abs_error)),
            _ => None,
        })
        .collect();
    let mut series = vec![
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
    if !full.is_empty() {
        series.push(Series {
            label: "validation, full length: |E_end / E_true,end - 1|".into(),
            points: full,
            mark: Mark::LineDots,
            colour: Some(2),
        });
    }
    line_plot(
        &run.path().join("loss.png"),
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

/// Windows drawn one by one in `error.png`; beyond them only the mean over all windows.
const PLOTTED_WINDOWS: usize = 8;

fn error_plot(path: &Path, report: &RolloutReport) -> Result<()> {
    let curve = |mse: &[f64]| -> Vec<(f64, f64)> {
        mse.iter()
            .enumerate()
            .map(|(s, &m)| ((s + 1) as f64, m))
            .collect()
    };
    let shown = mrflow_learn::evenly_spaced(report.windows.len(), PLOTTED_WINDOWS);
    let mut series: Vec<Series> = shown
        .iter()
        .map(|&i| {
            let w = &report.windows[i];
            Series {
                label: format!("trajectory {}, frame {}", w.trajectory, w.start),
                points: curve(&w.mse_per_step),
                mark: Mark::Line,
                colour: None,
            }
        })
        .collect();
    if report.windows.len() > 1 {
        series.push(Series {
            label: format!("mean over {} windows", report.windows.len()),
            points: curve(&mean_curve(report, |w| &w.mse_per_step)),
            mark: Mark::LineDots,
            colour: Some(0),
        });
    }
    series.push(Series {
        label: "constant velocity, mean".into(),
        points: curve(&mean_curve(report, |w| &w.constant_velocity_mse_per_step)),
        mark: Mark::Line,
        colour: Some(3),
    });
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

/// The mean over the windows of a per-step curve, as long as the shortest window's.
fn mean_curve(report: &RolloutReport, curve: impl Fn(&WindowReport) -> &Vec<f64>) -> Vec<f64> {
    let w = &report.windows;
    let steps = w.iter().map(|w| curve(w).len()).min().unwrap_or(0);
    (0..steps)
        .map(|s| w.iter().map(|w| curve(w)[s]).sum::<f64>() / w.len() as f64)
        .collect()
}

/// The kinetic energy of prediction (solid) and truth (dots) of up to
/// [`PLOTTED_WINDOWS`] windows against the frame of their trajectory.
fn energy_plot(path: &Path, report: &RolloutReport) -> Result<()> {
    let shown = mrflow_learn::evenly_spaced(report.windows.len(), PLOTTED_WINDOWS);
    let mut series = Vec::new();
    for (c, &i) in shown.iter().enumerate() {
        let w = &report.windows[i];
        let at = |s: usize| (w.start + report.input_frames + s) as f64;
        let (pred, truth): (Vec<_>, Vec<_>) = w
            .kinetic_energy
            .iter()
            .map(|&(s, p, t)| ((at(s), p), (at(s), t)))
            .unzip();
        let name = format!("trajectory {}, frame {}", w.trajectory, w.start);
        series.push(Series {
            label: format!("{name}: prediction"),
            points: pred,
            mark: Mark::Line,
            colour: Some(c),
        });
        series.push(Series {
            label: format!("{name}: truth"),
            points: truth,
            mark: Mark::Dots,
            colour: Some(c),
        });
    }
    line_plot(
        path,
        &LinePlot {
            title: "kinetic energy",
            x_label: "frame",
            y_label: "kinetic energy (LagrangeBench normalisation)",
            log_y: true,
            series: &series,
        },
    )?;
    Ok(())
}

/// Ground truth and prediction side by side at three steps, coloured by speed (the first
/// step's from the last input frame).
fn snapshots(
    path: &Path,
    meta: &DatasetMeta,
    pred: &[f32],
    truth: &[f32],
    last_input: &[f32],
    n: usize,
    steps: usize,
) -> Result<()> {
    if meta.dim != 2 {
        return Ok(());
    }
    let bx = meta.periodic_box()?;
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
                    let (a, b) = ([a[0] as f64, a[1] as f64], [b[0] as f64, b[1] as f64]);
                    bx.displacement(&a, &b, &mut d);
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
