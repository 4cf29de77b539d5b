//! Running a scene into a dataset, for both solvers through [`mrflow_sph::Solver`]:
//! progress, interruption, resumption, and the stops that keep what was written valid.
//!
//! A flush writes `trajectory.npz`, then `checkpoint.npz` (the solver's state at the last
//! written frame), then `metadata.json`, each atomically; a resumed run continues from the
//! checkpoint and drops any frame written after it, so it gives bitwise the same dataset as
//! an uninterrupted run (tested for both solvers).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use indicatif::{ProgressBar, ProgressStyle};
use tracing::{info, warn};

use mrflow_data::trajectory::{
    CHECKPOINT, COARSE_FLUID, EMPTY_SLOT, FLUID, FORMAT, FrameRef, MOVING_WALL, Metadata,
    SOLID_WALL, TrajectoryWriter,
};
use mrflow_sph::solver::{Frame, Snapshot, Solver, total_steps};
use mrflow_sph::{Scene, checkpoint};

/// How a run ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Reached `t_end`.
    Complete,
    /// Stopped by the interrupt flag or the step limit; resume with the same scene.
    Interrupted,
}

/// Summary of a run.
#[derive(Clone, Debug, serde::Serialize)]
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
    /// Device for the tensor engine and the split/merge apply.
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

/// The dataset's metadata for `scene` on a solver with `slots` node slots (the scene's
/// wall particles come after them).
///
/// # Errors
/// When the scene cannot be serialised.
pub fn metadata(scene: &Scene, slots: usize) -> Result<Metadata> {
    let walls = mrflow_sph::walls::WallParticles::of(scene).len();
    Ok(Metadata {
        format: FORMAT.into(),
        dim: scene.dim(),
        box_lo: vec![0.0; scene.dim()],
        box_hi: scene.box_size.clone(),
        periodic: scene.periodic.clone(),
        dt_frame: scene.dt.map(|dt| dt * scene.output.every as f64),
        steps_per_frame: scene.output.every,
        n_particles: slots + walls,
        wall_particles: walls,
        n_frames: 0,
        connectivity_radius: scene.connectivity_radius(),
        dx: scene.dx,
        complete: false,
        multi_resolution: scene.multi_resolution.is_some(),
        body_force: scene.body_force.clone(),
        scene: serde_json::to_value(scene).context("serialising the scene")?,
    })
}

/// The wall particles every frame of a dataset carries after the fluid's slots, typed as
/// LagrangeBench types them: [`SOLID_WALL`], or [`MOVING_WALL`] with its wall's velocity.
#[derive(Clone, Debug, Default)]
pub struct WallFrame {
    /// `[n * dim]` positions.
    pub positions: Vec<f64>,
    /// `[n * dim]` their walls' velocities.
    pub velocities: Vec<f64>,
    /// `[n]` masses.
    pub mass: Vec<f64>,
    /// `[n]` types.
    pub kind: Vec<i32>,
}

impl WallFrame {
    /// The wall particles of `scene` (empty without walls).
    pub fn of(scene: &Scene) -> Self {
        let w = mrflow_sph::walls::WallParticles::of(scene);
        let kind = w
            .velocity
            .chunks_exact(w.dim.max(1))
            .map(|v| {
                if v.iter().any(|&c| c != 0.0) {
                    MOVING_WALL
                } else {
                    SOLID_WALL
                }
            })
            .collect();
        Self {
            mass: vec![w.mass; w.len()],
            positions: w.positions,
            velocities: w.velocity,
            kind,
        }
    }

    /// `frame` as the dataset types it, the wall particles appended: a dual-resolution
    /// solver's coarse particles become [`COARSE_FLUID`] (its fine ones are [`FLUID`] and
    /// its empty slots [`EMPTY_SLOT`] already); `frame` itself when it has neither walls
    /// nor coarse particles.
    pub fn append_to<'a>(&self, frame: &'a Frame) -> std::borrow::Cow<'a, Frame> {
        let coarse = frame.kind.contains(&mrflow_sph::solver::COARSE);
        if self.kind.is_empty() && !coarse {
            return std::borrow::Cow::Borrowed(frame);
        }
        let mut f = frame.clone();
        for k in f.kind.iter_mut() {
            debug_assert!([FLUID, mrflow_sph::solver::COARSE, EMPTY_SLOT].contains(k));
            if *k == mrflow_sph::solver::COARSE {
                *k = COARSE_FLUID;
            }
        }
        f.positions.extend_from_slice(&self.positions);
        f.velocities.extend_from_slice(&self.velocities);
        f.mass.extend_from_slice(&self.mass);
        f.kind.extend_from_slice(&self.kind);
        std::borrow::Cow::Owned(f)
    }
}

/// The dataset being written and the state its last frame belongs to.
struct Sink {
    writer: TrajectoryWriter,
    /// The scene's wall particles, written after the fluid's in every frame.
    walls: WallFrame,
    /// The solver's state at the last written frame, and the frame count it belongs to.
    at_frame: (Snapshot, usize),
    unflushed: bool,
    last_flush: Instant,
}

impl Sink {
    /// Appends the solver's current frame and remembers its state.
    fn push(&mut self, solver: &dyn Solver) -> Result<()> {
        let snap = solver.snapshot()?;
        self.writer
            .push(frame_ref(&self.walls.append_to(&snap.frame)))?;
        self.at_frame = (snap, self.writer.n_frames());
        self.unflushed = true;
        Ok(())
    }

    /// Writes the frames, the checkpoint of the last frame and the metadata.
    fn flush(&mut self, complete: bool) -> Result<()> {
        self.writer.write_frames(complete)?;
        let (snap, frames) = &self.at_frame;
        checkpoint::write(&self.writer.dir().join(CHECKPOINT), snap, *frames)?;
        self.writer.write_metadata()?;
        self.unflushed = false;
        self.last_flush = Instant::now();
        Ok(())
    }
}

fn frame_ref(f: &Frame) -> FrameRef<'_> {
    FrameRef {
        time: f.time,
        positions: &f.positions,
        velocities: &f.velocities,
        mass: &f.mass,
        kind: &f.kind,
    }
}

/// The solver and the dataset of a fresh or a resumed run.
fn open(scene: &Scene, opts: &RunOptions) -> Result<(Box<dyn Solver>, Sink)> {
    if opts.resume {
        let meta = Metadata::read(opts.out)?;
        if meta.scene != serde_json::to_value(scene)? {
            bail!(
                "{} was made by a different scene (name `{}`); resuming needs the same scene \
                 and overrides",
                opts.out.join(mrflow_data::trajectory::METADATA).display(),
                meta.scene
                    .get("name")
                    .and_then(|n| n.as_str())
                    .unwrap_or("?")
            );
        }
        let (snap, frames) = checkpoint::read(&opts.out.join(CHECKPOINT))?;
        let writer = TrajectoryWriter::resume(opts.out, frames)?;
        info!(
            step = snap.counters.step,
            time = snap.frame.time,
            frames,
            "resuming"
        );
        let solver = mrflow_sph::restore(scene, &snap, opts.device)?;
        let sink = Sink {
            writer,
            walls: WallFrame::of(scene),
            at_frame: (snap, frames),
            unflushed: false,
            last_flush: Instant::now(),
        };
        return Ok((solver, sink));
    }
    let solver = mrflow_sph::start(scene, opts.device)?;
    let writer = TrajectoryWriter::create(opts.out, metadata(scene, solver.n_slots())?)?;
    let mut sink = Sink {
        writer,
        walls: WallFrame::of(scene),
        at_frame: (solver.snapshot()?, 0),
        unflushed: false,
        last_flush: Instant::now(),
    };
    sink.push(solver.as_ref())?;
    sink.flush(false)?;
    Ok((solver, sink))
}

/// Simulates `scene` (single or dual resolution) and writes its dataset. A NaN stops the
/// run with the step and the particle; the frames written before it stay valid on disk.
///
/// # Errors
/// Scene, solver and file errors, with what was left on disk.
pub fn run_scene(scene: &Scene, opts: &RunOptions) -> Result<RunSummary> {
    let (mut solver, mut sink) = open(scene, opts)?;
    info!(
        particles = solver.n_particles(),
        slots = solver.n_slots(),
        engine = %solver.describe(),
        scene = %scene.name,
        "simulating"
    );
    let bar = progress_bar(solver.as_ref(), opts.progress);
    let start = Instant::now();
    let start_step = solver.step();
    let mut particle_steps = 0.0;
    let outcome = loop {
        if solver.finished() {
            break Outcome::Complete;
        }
        if opts.interrupt.load(Ordering::SeqCst)
            || opts
                .max_steps
                .is_some_and(|m| solver.step() - start_step >= m)
        {
            break Outcome::Interrupted;
        }
        particle_steps += solver.n_particles() as f64;
        if let Err(e) = solver.advance() {
            if sink.unflushed {
                sink.flush(false)?;
            }
            bar.abandon();
            return Err(e).with_context(|| stopped(&sink.writer, opts.out));
        }
        if solver.step().is_multiple_of(scene.output.every) || solver.finished() {
            sink.push(solver.as_ref())?;
            if sink.last_flush.elapsed() >= opts.flush_interval {
                sink.flush(false)?;
            }
        }
        bar.set_position(progress_position(solver.as_ref()));
        if solver.step().is_multiple_of(50) {
            bar.set_message(solver.status());
        }
    };
    sink.flush(outcome == Outcome::Complete)?;
    bar.finish_and_clear();
    let totals = sink.at_frame.0.counters.totals;
    if totals.passes > 0 {
        info!(
            splits = totals.splits,
            merges = totals.merges,
            kinetic_energy_removed = totals.kinetic_energy_lost,
            worst_pass_mass_change = totals.max_mass_error,
            worst_pass_momentum_change = totals.max_momentum_error,
            "split/merge passes"
        );
    }
    if outcome == Outcome::Interrupted {
        warn!(step = solver.step(), "interrupted; continue with --resume");
    }
    let wall = start.elapsed();
    Ok(RunSummary {
        outcome,
        steps: solver.step(),
        frames: sink.writer.n_frames(),
        wall,
        particle_steps_per_second: particle_steps / wall.as_secs_f64().max(1e-9),
        engine: solver.describe(),
        dir: opts.out.to_path_buf(),
    })
}

fn progress_position(solver: &dyn Solver) -> u64 {
    match total_steps(solver.scene()) {
        Some(_) => solver.step(),
        None => (1000.0 * solver.time() / solver.scene().t_end) as u64,
    }
}

fn progress_bar(solver: &dyn Solver, show: bool) -> ProgressBar {
    let bar = match total_steps(solver.scene()) {
        Some(n) => styled_bar(show, n, "steps"),
        None => styled_bar(show, 1000, "permille of t_end"),
    };
    bar.set_position(progress_position(solver));
    bar
}

/// A progress bar of `len` `unit`s, hidden unless `show`.
pub fn styled_bar(show: bool, len: u64, unit: &str) -> ProgressBar {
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
fn stopped(writer: &TrajectoryWriter, out: &Path) -> String {
    format!(
        "simulation stopped; {} frames up to t = {:.4} are in {}",
        writer.n_frames(),
        writer.times().last().copied().unwrap_or(0.0),
        out.display()
    )
}
