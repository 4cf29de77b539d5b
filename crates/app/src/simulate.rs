//! Running a scene into a dataset: progress, interruption, resumption, and the stops that
//! keep what was written valid.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use burn::tensor::Device;
use indicatif::{ProgressBar, ProgressStyle};
use tracing::{info, warn};

use mrflow_sph::dual::DualSimulation;
use mrflow_sph::{Scene, Simulation, SphError};

use crate::dataset::{Checkpoint, DatasetWriter};

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Reached `t_end`.
    Complete,
    /// Stopped by the interrupt flag; resume with the same scene.
    Interrupted,
}

/// Summary of a run.
#[derive(Clone, Debug)]
pub struct RunSummary {
    /// How it ended.
    pub outcome: Outcome,
    /// Steps taken (in total, including a resumed part).
    pub steps: u64,
    /// Frames in the dataset.
    pub frames: usize,
    /// Wall time of this invocation.
    pub wall: Duration,
    /// Particle-steps per second of this invocation.
    pub particle_steps_per_second: f64,
    /// The engine that ran.
    pub engine: String,
    /// The dataset directory.
    pub dir: PathBuf,
}

/// Options of [`run_scene`].
pub struct RunOptions<'a> {
    /// Dataset directory.
    pub out: &'a Path,
    /// Continue an interrupted run in `out`.
    pub resume: bool,
    /// Device for the tensor engine.
    pub device: &'a Device,
    /// Set to stop the run cleanly (Ctrl-C).
    pub interrupt: Arc<AtomicBool>,
    /// Show a progress bar.
    pub progress: bool,
    /// Flush the dataset at least this often (wall time).
    pub flush_interval: Duration,
    /// Stop (as if interrupted) after this many steps of this invocation, e.g. to fit a
    /// job into a scheduler's time slot; `None` runs to `t_end`.
    pub max_steps: Option<u64>,
}

/// How often a run flushes its dataset by default (wall time).
pub const DEFAULT_FLUSH_INTERVAL: Duration = Duration::from_secs(30);

impl<'a> RunOptions<'a> {
    /// A fresh run into `out` on `device`: no resume, its own interrupt flag, no
    /// progress bar, flushes every [`DEFAULT_FLUSH_INTERVAL`], no step limit.
    pub fn new(out: &'a Path, device: &'a Device) -> Self {
        Self {
            out,
            resume: false,
            device,
            interrupt: Arc::new(AtomicBool::new(false)),
            progress: false,
            flush_interval: DEFAULT_FLUSH_INTERVAL,
            max_steps: None,
        }
    }
}

/// Simulates `scene` and writes its dataset. A NaN stops the run with the step and the
/// particle; the frames written before it stay valid on disk.
pub fn run_scene(scene: &Scene, opts: &RunOptions) -> Result<RunSummary> {
    let (mut sim, mut writer) = if opts.resume {
        let (writer, ckpt) = DatasetWriter::resume(opts.out, scene)?;
        info!(
            step = ckpt.step,
            time = ckpt.time,
            frames = ckpt.frames,
            "resuming"
        );
        let sim =
            Simulation::from_particles(scene, ckpt.particles, ckpt.step, ckpt.time, opts.device)?;
        (sim, writer)
    } else {
        let sim = Simulation::new(scene, opts.device)?;
        let p = sim.particles()?;
        let mut writer = DatasetWriter::create(opts.out, scene, &p.mass)?;
        writer.push(0.0, &p);
        writer.flush(Some(&checkpoint(&sim, writer.n_frames())?), false)?;
        (sim, writer)
    };
    let n = sim.particles()?.len();
    info!(particles = n, engine = %sim.describe(), scene = %scene.name, "simulating");
    let bar = progress_bar(&sim, opts.progress);
    let start = Instant::now();
    let start_step = sim.step;
    let mut last_flush = Instant::now();
    let mut unflushed = false;
    let outcome = loop {
        if sim.finished() {
            break Outcome::Complete;
        }
        if opts.interrupt.load(Ordering::SeqCst)
            || opts.max_steps.is_some_and(|m| sim.step - start_step >= m)
        {
            break Outcome::Interrupted;
        }
        match sim.advance() {
            Ok(_) => {}
            Err(e) => {
                if unflushed {
                    writer.flush(Some(&last_checkpoint(&writer, &sim)?), false)?;
                }
                bar.abandon();
                return Err(e).with_context(|| stopped(&writer, opts.out));
            }
        }
        if sim.step % scene.output.every == 0 || sim.finished() {
            writer.push(sim.time, &sim.particles()?);
            unflushed = true;
            if last_flush.elapsed() >= opts.flush_interval {
                writer.flush(Some(&checkpoint(&sim, writer.n_frames())?), false)?;
                last_flush = Instant::now();
                unflushed = false;
            }
        }
        bar.set_position(progress_position(&sim));
        if sim.step % 50 == 0 {
            bar.set_message(format!(
                "t = {:.4}  |v|max = {:.3}",
                sim.time, sim.last.max_speed
            ));
        }
    };
    let complete = outcome == Outcome::Complete;
    if unflushed || complete {
        // frames are pushed only at output steps, so the checkpoint is taken there too
        let ckpt = if sim.step % scene.output.every == 0 || complete {
            checkpoint(&sim, writer.n_frames())?
        } else {
            last_checkpoint(&writer, &sim)?
        };
        writer.flush(Some(&ckpt), complete)?;
    }
    bar.finish_and_clear();
    let wall = start.elapsed();
    let steps = sim.step - start_step;
    if outcome == Outcome::Interrupted {
        warn!(step = sim.step, "interrupted; continue with --resume");
    }
    Ok(RunSummary {
        outcome,
        steps: sim.step,
        frames: writer.n_frames(),
        wall,
        particle_steps_per_second: (steps as f64 * n as f64) / wall.as_secs_f64().max(1e-9),
        engine: sim.describe(),
        dir: opts.out.to_path_buf(),
    })
}

fn checkpoint(sim: &Simulation, frames: usize) -> Result<Checkpoint, SphError> {
    Ok(Checkpoint {
        particles: sim.particles()?,
        step: sim.step,
        time: sim.time,
        frames,
    })
}

/// The state at the last written frame, rebuilt from the writer's arrays, for a flush
/// between output steps (after an interrupt or an error).
fn last_checkpoint(writer: &DatasetWriter, sim: &Simulation) -> Result<Checkpoint> {
    writer
        .last_checkpoint(sim.scene.output.every)
        .context("no frame to checkpoint")
}

fn progress_position(sim: &Simulation) -> u64 {
    match sim.total_steps() {
        Some(_) => sim.step,
        None => (1000.0 * sim.time / sim.scene.t_end) as u64,
    }
}

fn progress_bar(sim: &Simulation, show: bool) -> ProgressBar {
    let bar = match sim.total_steps() {
        Some(n) => styled_bar(show, n, "steps"),
        None => styled_bar(show, 1000, "permille of t_end"),
    };
    bar.set_position(progress_position(sim));
    bar
}

/// A progress bar of `len` `unit`s, hidden unless `show`.
pub(crate) fn styled_bar(show: bool, len: u64, unit: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {unit} {{per_sec}} eta {{eta}} {{msg}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// What a run that stopped on an error left on disk.
fn stopped(writer: &DatasetWriter, out: &Path) -> String {
    format!(
        "simulation stopped; {} frames up to t = {:.4} are in {}",
        writer.n_frames(),
        writer.times().last().copied().unwrap_or(0.0),
        out.display()
    )
}

/// Simulates a dual-resolution `scene` (one with `multi_resolution`) and writes its
/// dataset of node slots (see [`crate::dataset`]): progress, Ctrl-C and a step limit stop
/// it cleanly with the frames so far, and `resume` continues it from its last frame, bit
/// for bit as if it had not stopped.
pub fn run_dual_scene(scene: &Scene, opts: &RunOptions) -> Result<RunSummary> {
    let (mut sim, mut writer, mut snap) = if opts.resume {
        let (writer, snap, frames) = DatasetWriter::resume_dual(opts.out, scene)?;
        info!(step = snap.step, time = snap.time, frames, "resuming");
        let sim = DualSimulation::restore(scene, &snap, opts.device)?;
        (sim, writer, snap)
    } else {
        let sim = DualSimulation::new(scene, opts.device)?;
        let mut writer = DatasetWriter::create_dual(opts.out, scene, sim.capacity().nodes)?;
        writer.push_dual(0.0, &sim.state())?;
        let snap = sim.snapshot();
        writer.flush_dual(&snap, writer.n_frames(), false)?;
        (sim, writer, snap)
    };
    let capacity = sim.capacity().nodes;
    info!(
        particles = sim.len(),
        capacity,
        scene = %scene.name,
        "simulating (dual resolution, fused f64)"
    );
    let bar = styled_bar(opts.progress, 1000, "permille of t_end");
    bar.set_position((1000.0 * sim.time / scene.t_end) as u64);
    let start = Instant::now();
    let start_step = sim.step;
    let mut last_flush = Instant::now();
    let mut particle_steps = 0.0;
    // frames in the writer that `snap` (the state at the last frame) belongs to
    let mut snap_frames = writer.n_frames();
    let outcome = loop {
        if sim.finished() {
            break Outcome::Complete;
        }
        if opts.interrupt.load(Ordering::SeqCst)
            || opts.max_steps.is_some_and(|m| sim.step - start_step >= m)
        {
            break Outcome::Interrupted;
        }
        particle_steps += sim.len() as f64;
        if let Err(e) = sim.advance() {
            writer.flush_dual(&snap, snap_frames, false)?;
            bar.abandon();
            return Err(e).with_context(|| stopped(&writer, opts.out));
        }
        if sim.step % scene.output.every == 0 || sim.finished() {
            writer.push_dual(sim.time, &sim.state())?;
            snap = sim.snapshot();
            snap_frames = writer.n_frames();
            if last_flush.elapsed() >= opts.flush_interval {
                writer.flush_dual(&snap, snap_frames, false)?;
                last_flush = Instant::now();
            }
        }
        bar.set_position((1000.0 * sim.time / scene.t_end) as u64);
        if sim.step % 50 == 0 {
            let t = sim.totals;
            bar.set_message(format!(
                "t = {:.4}  {} particles  {} splits  {} merges",
                sim.time,
                sim.len(),
                t.splits,
                t.merges
            ));
        }
    };
    writer.flush_dual(&snap, snap_frames, outcome == Outcome::Complete)?;
    bar.finish_and_clear();
    let t = sim.totals;
    info!(
        splits = t.splits,
        merges = t.merges,
        kinetic_energy_removed = t.kinetic_energy_lost,
        worst_pass_mass_change = t.max_mass_error,
        worst_pass_momentum_change = t.max_momentum_error,
        "split/merge passes"
    );
    if outcome == Outcome::Interrupted {
        warn!(step = sim.step, "interrupted; continue with --resume");
    }
    let wall = start.elapsed();
    Ok(RunSummary {
        outcome,
        steps: sim.step,
        frames: writer.n_frames(),
        wall,
        particle_steps_per_second: particle_steps / wall.as_secs_f64().max(1e-9),
        engine: "dual resolution, fused f64 on the host".into(),
        dir: opts.out.to_path_buf(),
    })
}
