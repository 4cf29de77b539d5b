//! mrflow's own trajectory dataset: `metadata.json` plus `trajectory.npz`, readable from
//! Python with numpy alone, written atomically (temporary file, then rename).
//!
//! Layout of a dataset directory:
//! - `metadata.json`: dimension, box, periodic axes, time between frames, particle count,
//!   connectivity radius, frame count, whether the run completed, and the resolved scene;
//! - `trajectory.npz`: `positions` and `velocities` `[T, N, dim]`, `times` `[T]`,
//!   `mass` `[N]`, `particle_type` `[N]` (int32, 0 = fluid);
//! - `checkpoint.npz`: the full state at the last frame, to resume an interrupted run.
//!
//! A dual-resolution run (`multi_resolution: true` in the metadata) writes its node slots:
//! `N` is the node capacity, `mass` and `particle_type` are `[T, N]` because particles
//! split and merge, with `particle_type` 0 = fine, 1 = coarse, -1 = an empty slot (zeros
//! in every array). Its `checkpoint.npz` holds the node slots with their densities and
//! the pass counters.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ndarray::{Array1, Array3};
use ndarray_npy::{NpzReader, NpzWriter};
use serde::{Deserialize, Serialize};

use mrflow_sph::dual::{DualSnapshot, DualState};
use mrflow_sph::{Particles, Scene};

/// Name of the metadata file.
pub const METADATA: &str = "metadata.json";
/// Name of the trajectory archive.
pub const TRAJECTORY: &str = "trajectory.npz";
/// Name of the checkpoint archive.
pub const CHECKPOINT: &str = "checkpoint.npz";
/// Format tag written into the metadata.
pub const FORMAT: &str = "mrflow-trajectory-v1";

/// Contents of `metadata.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    /// Always [`FORMAT`].
    pub format: String,
    /// Spatial dimension.
    pub dim: usize,
    /// Box lower corner.
    pub box_lo: Vec<f64>,
    /// Box upper corner.
    pub box_hi: Vec<f64>,
    /// Periodic axes.
    pub periodic: Vec<bool>,
    /// Time between frames with a fixed solver step (`dt * every`); with an automatic
    /// step the frames are not evenly spaced and `times` in the archive is authoritative.
    pub dt_frame: Option<f64>,
    /// Solver steps between frames.
    pub steps_per_frame: u64,
    /// Number of particles.
    pub n_particles: usize,
    /// Frames written so far.
    pub n_frames: usize,
    /// Connectivity radius for learned models.
    pub connectivity_radius: f64,
    /// Initial particle spacing.
    pub dx: f64,
    /// True once the run reached `t_end`.
    pub complete: bool,
    /// Dual resolution: `N` is the node capacity; masses and types are per frame.
    #[serde(default)]
    pub multi_resolution: bool,
    /// The scene that made the dataset (after overrides).
    pub scene: Scene,
}

/// Accumulates frames and writes the dataset directory.
pub struct DatasetWriter {
    dir: PathBuf,
    meta: Metadata,
    velocities: Vec<f64>,
    pos64: Vec<f64>,
    times: Vec<f64>,
    mass: Vec<f64>,
    /// Dual resolution: `[T * N]` masses and types of every frame.
    frame_mass: Vec<f64>,
    frame_type: Vec<i32>,
}

impl DatasetWriter {
    /// A writer for `scene` into `dir` (created if missing), starting with no frames.
    pub fn create(dir: &Path, scene: &Scene, mass: &[f64]) -> Result<Self> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating dataset directory {}", dir.display()))?;
        let meta = Metadata {
            format: FORMAT.into(),
            dim: scene.dim(),
            box_lo: vec![0.0; scene.dim()],
            box_hi: scene.box_size.clone(),
            periodic: scene.periodic.clone(),
            dt_frame: scene.dt.map(|dt| dt * scene.output.every as f64),
            steps_per_frame: scene.output.every,
            n_particles: mass.len(),
            n_frames: 0,
            connectivity_radius: scene.connectivity_radius(),
            dx: scene.dx,
            complete: false,
            multi_resolution: false,
            scene: scene.clone(),
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            meta,
            velocities: Vec::new(),
            pos64: Vec::new(),
            times: Vec::new(),
            mass: mass.to_vec(),
            frame_mass: Vec::new(),
            frame_type: Vec::new(),
        })
    }

    /// A writer for a dual-resolution run of `scene` with `capacity` node slots.
    pub fn create_dual(dir: &Path, scene: &Scene, capacity: usize) -> Result<Self> {
        let mut w = Self::create(dir, scene, &vec![0.0; capacity])?;
        w.meta.multi_resolution = true;
        Ok(w)
    }

    /// Appends a frame of a dual-resolution run: each live particle in its node slot,
    /// empty slots zero with type -1.
    pub fn push_dual(&mut self, time: f64, state: &DualState) -> Result<()> {
        let (n, d) = (self.meta.n_particles, self.meta.dim);
        let base = self.times.len();
        self.pos64.resize((base + 1) * n * d, 0.0);
        self.velocities.resize((base + 1) * n * d, 0.0);
        self.frame_mass.resize((base + 1) * n, 0.0);
        self.frame_type.resize((base + 1) * n, -1);
        let p = &state.particles;
        for (i, &slot) in state.slot.iter().enumerate() {
            let s = slot as usize;
            if s >= n {
                bail!("particle slot {s} outside the capacity {n}");
            }
            let (a, b) = ((base * n + s) * d, (base * n + s + 1) * d);
            self.pos64[a..b].copy_from_slice(&p.positions[i * d..(i + 1) * d]);
            self.velocities[a..b].copy_from_slice(&p.velocities[i * d..(i + 1) * d]);
            self.frame_mass[base * n + s] = p.mass[i];
            self.frame_type[base * n + s] = i32::from(state.coarse[i]);
        }
        self.times.push(time);
        self.meta.n_frames = self.times.len();
        Ok(())
    }

    /// Appends a frame.
    pub fn push(&mut self, time: f64, p: &Particles) {
        self.pos64.extend_from_slice(&p.positions);
        self.velocities.extend_from_slice(&p.velocities);
        self.times.push(time);
        self.meta.n_frames = self.times.len();
    }

    /// Frames so far.
    pub fn n_frames(&self) -> usize {
        self.times.len()
    }

    /// Times of the frames so far.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The state at the last frame, as a checkpoint (frames are `every` steps apart and
    /// frame 0 is step 0).
    pub fn last_checkpoint(&self, every: u64) -> Option<Checkpoint> {
        let t = self.times.len().checked_sub(1)?;
        let per = self.meta.n_particles * self.meta.dim;
        Some(Checkpoint {
            particles: Particles {
                dim: self.meta.dim,
                positions: self.pos64[t * per..(t + 1) * per].to_vec(),
                velocities: self.velocities[t * per..(t + 1) * per].to_vec(),
                mass: self.mass.clone(),
            },
            step: t as u64 * every,
            time: self.times[t],
            frames: t + 1,
        })
    }

    /// [`DatasetWriter::flush`] for a dual-resolution run: `state` is the snapshot at the
    /// last frame, the `frames`-th.
    pub fn flush_dual(
        &mut self,
        state: &DualSnapshot,
        frames: usize,
        complete: bool,
    ) -> Result<()> {
        self.write_frames(complete)?;
        write_dual_checkpoint(&self.dir.join(CHECKPOINT), state, frames)?;
        self.write_metadata()
    }

    /// Writes `trajectory.npz`, then `checkpoint.npz` holding `state` (the state at the
    /// last frame), then `metadata.json`; each atomically.
    pub fn flush(&mut self, state: Option<&Checkpoint>, complete: bool) -> Result<()> {
        self.write_frames(complete)?;
        if let Some(state) = state {
            state.write(&self.dir.join(CHECKPOINT))?;
        }
        self.write_metadata()
    }

    fn write_metadata(&self) -> Result<()> {
        let json = serde_json::to_vec_pretty(&self.meta)?;
        write_atomic(&self.dir.join(METADATA), |w| Ok(w.write_all(&json)?))
    }

    fn write_frames(&mut self, complete: bool) -> Result<()> {
        self.meta.complete = complete;
        let (t, n, d) = (self.times.len(), self.meta.n_particles, self.meta.dim);
        let pos = Array3::from_shape_vec((t, n, d), self.pos64.clone())?;
        let vel = Array3::from_shape_vec((t, n, d), self.velocities.clone())?;
        let path = self.dir.join(TRAJECTORY);
        write_atomic(&path, |w| {
            let mut npz = NpzWriter::new_compressed(w);
            npz.add_array("positions", &pos)?;
            npz.add_array("velocities", &vel)?;
            npz.add_array("times", &Array1::from(self.times.clone()))?;
            if self.meta.multi_resolution {
                npz.add_array(
                    "mass",
                    &ndarray::Array2::from_shape_vec((t, n), self.frame_mass.clone())?,
                )?;
                npz.add_array(
                    "particle_type",
                    &ndarray::Array2::from_shape_vec((t, n), self.frame_type.clone())?,
                )?;
            } else {
                npz.add_array("mass", &Array1::from(self.mass.clone()))?;
                npz.add_array("particle_type", &Array1::<i32>::zeros(n))?;
            }
            npz.finish()?;
            Ok(())
        })
    }

    /// Reopens a dual-resolution dataset to continue it (see [`DatasetWriter::resume`]):
    /// returns the writer, the snapshot at its last checkpointed frame and that frame's
    /// count.
    pub fn resume_dual(dir: &Path, scene: &Scene) -> Result<(Self, DualSnapshot, usize)> {
        let meta = read_metadata(dir, scene)?;
        let meta_path = dir.join(METADATA);
        if !meta.multi_resolution {
            bail!("{} is not a dual-resolution run", meta_path.display());
        }
        let (snap, keep) = read_dual_checkpoint(&dir.join(CHECKPOINT))?;
        let traj = read_trajectory(&dir.join(TRAJECTORY))?;
        let n = meta.n_particles;
        let (per_mass, per_type) = traj.per_frame.with_context(|| {
            format!("{} has no per-frame masses", dir.join(TRAJECTORY).display())
        })?;
        if traj.shape.1 != n || snap.kind.len() != n || traj.times.len() < keep {
            bail!(
                "{} ({} slots, {} frames) does not fit {} ({} slots) and its checkpoint ({} slots, {keep} frames)",
                dir.join(TRAJECTORY).display(),
                traj.shape.1,
                traj.times.len(),
                meta_path.display(),
                n,
                snap.kind.len()
            );
        }
        let per = n * meta.dim;
        let mut w = Self::create_dual(dir, scene, n)?;
        w.pos64 = traj.positions[..keep * per].to_vec();
        w.velocities = traj.velocities[..keep * per].to_vec();
        w.times = traj.times[..keep].to_vec();
        w.frame_mass = per_mass[..keep * n].to_vec();
        w.frame_type = per_type[..keep * n].to_vec();
        w.meta.n_frames = keep;
        Ok((w, snap, keep))
    }

    /// Reopens a dataset to continue it: reads its frames (dropping any written after the
    /// checkpoint) and returns the writer and the checkpoint. The scene must be the one
    /// that made the dataset.
    pub fn resume(dir: &Path, scene: &Scene) -> Result<(Self, Checkpoint)> {
        let meta = read_metadata(dir, scene)?;
        let meta_path = dir.join(METADATA);
        if meta.multi_resolution {
            bail!(
                "{} is a dual-resolution run: resume it as one (the sph binary does)",
                meta_path.display()
            );
        }
        let ckpt = Checkpoint::read(&dir.join(CHECKPOINT))?;
        let traj = read_trajectory(&dir.join(TRAJECTORY))?;
        if traj.shape.1 != meta.n_particles || traj.shape.2 != meta.dim {
            bail!(
                "{} holds {} particles in {}D but {} says {} in {}D",
                dir.join(TRAJECTORY).display(),
                traj.shape.1,
                traj.shape.2,
                meta_path.display(),
                meta.n_particles,
                meta.dim
            );
        }
        let keep = ckpt.frames;
        if traj.times.len() < keep {
            bail!(
                "{} holds {} frames but the checkpoint expects {keep}",
                dir.join(TRAJECTORY).display(),
                traj.times.len()
            );
        }
        let per = meta.n_particles * meta.dim;
        let mut w = Self::create(dir, scene, &traj.mass)?;
        w.pos64 = traj.positions[..keep * per].to_vec();
        w.velocities = traj.velocities[..keep * per].to_vec();
        w.times = traj.times[..keep].to_vec();
        w.meta.n_frames = keep;
        Ok((w, ckpt))
    }
}

/// Reads `metadata.json` of `dir` and checks that `scene` made it.
fn read_metadata(dir: &Path, scene: &Scene) -> Result<Metadata> {
    let meta_path = dir.join(METADATA);
    let meta: Metadata = serde_json::from_slice(
        &std::fs::read(&meta_path).with_context(|| format!("reading {}", meta_path.display()))?,
    )
    .with_context(|| format!("parsing {}", meta_path.display()))?;
    if meta.scene != *scene {
        bail!(
            "{} was made by a different scene (name `{}`); resuming needs the same scene \
             and overrides",
            meta_path.display(),
            meta.scene.name
        );
    }
    Ok(meta)
}

/// Writes a dual-resolution snapshot taken at the `frames`-th frame, atomically.
pub fn write_dual_checkpoint(path: &Path, s: &DualSnapshot, frames: usize) -> Result<()> {
    let c = s.kind.len();
    let dim = s.positions.len() / c.max(1);
    let t = &s.totals;
    write_atomic(path, |w| {
        let mut npz = NpzWriter::new(w);
        npz.add_array(
            "positions",
            &ndarray::Array2::from_shape_vec((c, dim), s.positions.clone())?,
        )?;
        npz.add_array(
            "velocities",
            &ndarray::Array2::from_shape_vec((c, dim), s.velocities.clone())?,
        )?;
        npz.add_array("mass", &Array1::from(s.mass.clone()))?;
        npz.add_array("density", &Array1::from(s.density.clone()))?;
        npz.add_array("kind", &Array1::from(s.kind.clone()))?;
        npz.add_array(
            "counters",
            &Array1::from(vec![
                s.step,
                frames as u64,
                t.passes,
                t.merges,
                t.splits,
                t.deferred,
            ]),
        )?;
        npz.add_array(
            "reals",
            &Array1::from(vec![
                s.time,
                s.last.0,
                s.last.1,
                t.kinetic_energy_lost,
                t.max_mass_error,
                t.max_momentum_error,
            ]),
        )?;
        npz.finish()?;
        Ok(())
    })
}

/// Reads a dual-resolution checkpoint: the snapshot and its frame count.
pub fn read_dual_checkpoint(path: &Path) -> Result<(DualSnapshot, usize)> {
    let ctx = || format!("reading checkpoint {}", path.display());
    let mut npz = NpzReader::new(File::open(path).with_context(ctx)?).with_context(ctx)?;
    let pos: ndarray::Array2<f64> = npz.by_name("positions").with_context(ctx)?;
    let vel: ndarray::Array2<f64> = npz.by_name("velocities").with_context(ctx)?;
    let mass: Array1<f64> = npz.by_name("mass").with_context(ctx)?;
    let density: Array1<f64> = npz.by_name("density").with_context(ctx)?;
    let kind: Array1<i32> = npz.by_name("kind").with_context(ctx)?;
    let counters: Array1<u64> = npz.by_name("counters").with_context(ctx)?;
    let reals: Array1<f64> = npz.by_name("reals").with_context(ctx)?;
    let c = kind.len();
    if pos.dim().0 != c
        || vel.dim() != pos.dim()
        || mass.len() != c
        || density.len() != c
        || counters.len() != 6
        || reals.len() != 6
    {
        bail!("{}: inconsistent array shapes", path.display());
    }
    let snap = DualSnapshot {
        positions: pos.into_iter().collect(),
        velocities: vel.into_iter().collect(),
        mass: mass.to_vec(),
        density: density.to_vec(),
        kind: kind.to_vec(),
        step: counters[0],
        time: reals[0],
        last: (reals[1], reals[2]),
        totals: mrflow_sph::dual::PassTotals {
            passes: counters[2],
            merges: counters[3],
            splits: counters[4],
            deferred: counters[5],
            kinetic_energy_lost: reals[3],
            max_mass_error: reals[4],
            max_momentum_error: reals[5],
        },
    };
    Ok((snap, counters[1] as usize))
}

/// The arrays of a trajectory archive, flattened.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// `[T, N, dim]` row-major.
    pub positions: Vec<f64>,
    /// `[T, N, dim]` row-major.
    pub velocities: Vec<f64>,
    /// `[T]`.
    pub times: Vec<f64>,
    /// `[N]` (a dual-resolution run: the first frame's).
    pub mass: Vec<f64>,
    /// Dual resolution: `[T, N]` masses and types (0 fine, 1 coarse, -1 empty slot).
    pub per_frame: Option<(Vec<f64>, Vec<i32>)>,
    /// `(T, N, dim)`.
    pub shape: (usize, usize, usize),
}

impl Trajectory {
    /// Frame `t`: its live particles.
    pub fn frame(&self, t: usize) -> Particles {
        let (_, n, d) = self.shape;
        let pos = &self.positions[t * n * d..(t + 1) * n * d];
        let vel = &self.velocities[t * n * d..(t + 1) * n * d];
        match &self.per_frame {
            None => Particles {
                dim: d,
                positions: pos.to_vec(),
                velocities: vel.to_vec(),
                mass: self.mass.clone(),
            },
            Some((mass, kind)) => {
                let live: Vec<usize> = (0..n).filter(|&i| kind[t * n + i] >= 0).collect();
                Particles {
                    dim: d,
                    positions: live
                        .iter()
                        .flat_map(|&i| pos[i * d..(i + 1) * d].to_vec())
                        .collect(),
                    velocities: live
                        .iter()
                        .flat_map(|&i| vel[i * d..(i + 1) * d].to_vec())
                        .collect(),
                    mass: live.iter().map(|&i| mass[t * n + i]).collect(),
                }
            }
        }
    }
}

/// Reads `trajectory.npz`.
pub fn read_trajectory(path: &Path) -> Result<Trajectory> {
    let ctx = || format!("reading {}", path.display());
    let mut npz = NpzReader::new(File::open(path).with_context(ctx)?).with_context(ctx)?;
    let pos: Array3<f64> = npz.by_name("positions").with_context(ctx)?;
    let vel: Array3<f64> = npz.by_name("velocities").with_context(ctx)?;
    let times: Array1<f64> = npz.by_name("times").with_context(ctx)?;
    let shape = pos.dim();
    let (mass, per_frame) = match npz.by_name::<ndarray::OwnedRepr<f64>, ndarray::Ix1>("mass") {
        Ok(m) => (m.to_vec(), None),
        Err(_) => {
            let m: ndarray::Array2<f64> = npz.by_name("mass").with_context(ctx)?;
            let k: ndarray::Array2<i32> = npz.by_name("particle_type").with_context(ctx)?;
            if m.dim() != (shape.0, shape.1) || k.dim() != m.dim() {
                bail!(
                    "{}: inconsistent per-frame mass or type shapes",
                    path.display()
                );
            }
            let first = m.row(0).to_vec();
            (
                first,
                Some((m.into_iter().collect(), k.into_iter().collect())),
            )
        }
    };
    if vel.dim() != shape || times.len() != shape.0 || mass.len() != shape.1 {
        bail!("{}: inconsistent array shapes", path.display());
    }
    Ok(Trajectory {
        positions: pos.into_iter().collect(),
        velocities: vel.into_iter().collect(),
        times: times.to_vec(),
        mass,
        per_frame,
        shape,
    })
}

/// A resumable state: particles, step, time, and how many frames it corresponds to.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The particle state.
    pub particles: Particles,
    /// Solver steps taken.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
    /// Frames written up to and including this state.
    pub frames: usize,
}

impl Checkpoint {
    /// Writes the checkpoint atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let p = &self.particles;
        let n = p.len();
        write_atomic(path, |w| {
            let mut npz = NpzWriter::new(w);
            npz.add_array(
                "positions",
                &ndarray::Array2::from_shape_vec((n, p.dim), p.positions.clone())?,
            )?;
            npz.add_array(
                "velocities",
                &ndarray::Array2::from_shape_vec((n, p.dim), p.velocities.clone())?,
            )?;
            npz.add_array("mass", &Array1::from(p.mass.clone()))?;
            npz.add_array("step", &Array1::from(vec![self.step]))?;
            npz.add_array("time", &Array1::from(vec![self.time]))?;
            npz.add_array("frames", &Array1::from(vec![self.frames as u64]))?;
            npz.finish()?;
            Ok(())
        })
    }

    /// Reads a checkpoint.
    pub fn read(path: &Path) -> Result<Self> {
        let ctx = || format!("reading checkpoint {}", path.display());
        let mut npz = NpzReader::new(File::open(path).with_context(ctx)?).with_context(ctx)?;
        let pos: ndarray::Array2<f64> = npz.by_name("positions").with_context(ctx)?;
        let vel: ndarray::Array2<f64> = npz.by_name("velocities").with_context(ctx)?;
        let mass: Array1<f64> = npz.by_name("mass").with_context(ctx)?;
        let step: Array1<u64> = npz.by_name("step").with_context(ctx)?;
        let time: Array1<f64> = npz.by_name("time").with_context(ctx)?;
        let frames: Array1<u64> = npz.by_name("frames").with_context(ctx)?;
        let (n, dim) = pos.dim();
        if vel.dim() != (n, dim)
            || mass.len() != n
            || step.len() != 1
            || time.len() != 1
            || frames.len() != 1
        {
            bail!("{}: inconsistent array shapes", path.display());
        }
        Ok(Self {
            particles: Particles {
                dim,
                positions: pos.into_iter().collect(),
                velocities: vel.into_iter().collect(),
                mass: mass.to_vec(),
            },
            step: step[0],
            time: time[0],
            frames: frames[0] as usize,
        })
    }
}

/// Writes a file through a temporary sibling and a rename, so a reader (or an interrupted
/// run) never sees a half-written file.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let name = path
        .file_name()
        .with_context(|| format!("{} has no file name", path.display()))?;
    let tmp = path.with_file_name(format!(".{}.tmp", name.to_string_lossy()));
    let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = BufWriter::new(file);
    write(&mut w).with_context(|| format!("writing {}", tmp.display()))?;
    let file = w
        .into_inner()
        .map_err(|e| anyhow::anyhow!("flushing {}: {}", tmp.display(), e.error()))?;
    file.sync_all()
        .with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
