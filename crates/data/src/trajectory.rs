//! mrflow's own trajectory dataset: `metadata.json` plus `trajectory.npz`, readable from
//! Python with numpy alone, written atomically (temporary file, then rename).
//!
//! Layout of a dataset directory:
//! - `metadata.json` ([`Metadata`]): dimension, box, periodic axes, time between frames,
//!   node slots, connectivity radius, frame count, whether the run completed, the body
//!   force, and the resolved scene that made it;
//! - `trajectory.npz`: `positions` and `velocities` `[T, N, dim]`, `times` `[T]`, and
//!   `mass`, `particle_type` (int32): `[N]` for a single-resolution run, typed as
//!   LagrangeBench types them ([`FLUID`](crate::trajectory::FLUID) 0,
//!   [`SOLID_WALL`](crate::trajectory::SOLID_WALL) 1,
//!   [`MOVING_WALL`](crate::trajectory::MOVING_WALL) 2: a scene's
//!   wall particles follow its fluid, at rest, with their wall's velocity),
//!   `[T, N]` for a dual-resolution one (`multi_resolution: true`), whose `N` is the node
//!   capacity and then the wall particles: particles keep their slot until they split or
//!   merge, type 0 = fine fluid, [`COARSE_FLUID`](crate::trajectory::COARSE_FLUID) 4 =
//!   coarse fluid and -1 = an empty slot (zeros in every array), the walls typed 1 and 2
//!   as above;
//! - `checkpoint.npz`: the solver's restart file (written by the solver's crate, between
//!   the two files above, so `metadata.json` is the commit point of a flush).

use std::fs::File;
use std::path::{Path, PathBuf};

use mrflow_graphs::{BodyForce, SolidBody};
use ndarray::{Array1, Array2, Array3};
use ndarray_npy::{NpzReader, NpzWriter};
use serde::{Deserialize, Serialize};

use crate::error::DataError;

/// Name of the metadata file.
pub const METADATA: &str = "metadata.json";
/// Name of the trajectory archive.
pub const TRAJECTORY: &str = "trajectory.npz";
/// Name of the solver's checkpoint archive.
pub const CHECKPOINT: &str = "checkpoint.npz";
/// Format tag written into the metadata.
pub const FORMAT: &str = "mrflow-trajectory-v1";
/// The particle type of an empty node slot.
pub const EMPTY_SLOT: i32 = -1;
/// The type of a fluid particle in a single-resolution dataset (LagrangeBench's
/// `NodeType.FLUID`).
pub const FLUID: i32 = 0;
/// The type of a wall particle of a wall at rest (LagrangeBench's `NodeType.SOLID_WALL`).
pub const SOLID_WALL: i32 = 1;
/// The type of a wall particle of a moving wall, a lid (LagrangeBench's
/// `NodeType.MOVING_WALL`): it stays where it is, and its velocity is its wall's.
pub const MOVING_WALL: i32 = 2;
/// The type of a coarse fluid particle in a dual-resolution dataset (a fine one is
/// [`FLUID`]). LagrangeBench's `NodeType` gives 1 to 3 to walls and rigid bodies and
/// leaves 4 to 8 free (`SIZE = 9`), and its models treat any type but the walls' as
/// moving: a coarse particle is a fluid particle of its own kind there. (Datasets written
/// before this type existed, with no walls, typed coarse particles 1.)
pub const COARSE_FLUID: i32 = 4;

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
    /// Number of node slots `N` (the particle count in single resolution).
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
    /// The body force of the scene (also inside `scene`; datasets written before this key
    /// existed are read from there).
    #[serde(default)]
    pub body_force: Option<BodyForce>,
    /// Wall particles among the `N` slots (the last ones; 0 without walls).
    #[serde(default)]
    pub wall_particles: usize,
    /// The scene that made the dataset (after overrides), as the solver wrote it.
    pub scene: serde_json::Value,
}

impl Metadata {
    /// The body force: the key, or the scene's `body_force` for older datasets.
    ///
    /// # Errors
    /// When the scene's `body_force` is not a valid force.
    pub fn body_force(&self) -> Result<Option<BodyForce>, serde_json::Error> {
        match (&self.body_force, self.scene.get("body_force")) {
            (Some(f), _) => Ok(Some(f.clone())),
            (None, Some(v)) if !v.is_null() => serde_json::from_value(v.clone()).map(Some),
            (None, _) => Ok(None),
        }
    }

    /// The solid bodies of the scene: its `walls` of kind `disc` (or `sphere`) and
    /// `block`, as geometry (their slip condition dropped; the box's sides are not bodies).
    ///
    /// # Errors
    /// When such a wall is not a valid shape (`walls[k]`, and why).
    pub fn bodies(&self) -> Result<Vec<SolidBody>, (String, String)> {
        let Some(walls) = self
            .scene
            .get("walls")
            .and_then(serde_json::Value::as_array)
        else {
            return Ok(Vec::new());
        };
        let mut bodies = Vec::new();
        for (k, w) in walls.iter().enumerate() {
            let kind = w.get("kind").and_then(serde_json::Value::as_str);
            if !matches!(kind, Some("disc" | "sphere" | "block")) {
                continue;
            }
            let mut shape = w.clone();
            if let Some(o) = shape.as_object_mut() {
                o.remove("slip");
            }
            let body = serde_json::from_value(shape)
                .map_err(|e| (format!("scene.walls[{k}]"), e.to_string()))?;
            bodies.push(body);
        }
        Ok(bodies)
    }

    /// Reads `dir/metadata.json`.
    ///
    /// # Errors
    /// When it is missing or not a metadata file, naming it.
    pub fn read(dir: &Path) -> Result<Self, DataError> {
        let path = dir.join(METADATA);
        let bytes = std::fs::read(&path).map_err(|source| DataError::Read {
            path: path.clone(),
            source,
        })?;
        let meta: Self = serde_json::from_slice(&bytes).map_err(|e| DataError::Format {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        if meta.format != FORMAT {
            return Err(DataError::Format {
                path,
                reason: format!("format {:?}, expected {FORMAT:?}", meta.format),
            });
        }
        Ok(meta)
    }
}

/// One frame for the writer: the node slots at one time.
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    /// Simulated time.
    pub time: f64,
    /// `[N * dim]` positions.
    pub positions: &'a [f64],
    /// `[N * dim]` velocities.
    pub velocities: &'a [f64],
    /// `[N]` masses.
    pub mass: &'a [f64],
    /// `[N]` particle types ([`EMPTY_SLOT`] for an empty slot).
    pub kind: &'a [i32],
}

/// Accumulates frames and writes the dataset directory.
pub struct TrajectoryWriter {
    dir: PathBuf,
    meta: Metadata,
    positions: Vec<f64>,
    velocities: Vec<f64>,
    times: Vec<f64>,
    /// `[T * N]` masses and types (single resolution writes the first frame's).
    mass: Vec<f64>,
    kind: Vec<i32>,
}

impl TrajectoryWriter {
    /// A writer into `dir` (created if missing) of a dataset described by `meta`, with no
    /// frames yet.
    ///
    /// # Errors
    /// When the directory cannot be created.
    pub fn create(dir: &Path, mut meta: Metadata) -> Result<Self, DataError> {
        std::fs::create_dir_all(dir).map_err(|source| {
            DataError::Write(mrflow_io::WriteError {
                path: dir.to_path_buf(),
                source,
            })
        })?;
        meta.n_frames = 0;
        meta.complete = false;
        Ok(Self {
            dir: dir.to_path_buf(),
            meta,
            positions: Vec::new(),
            velocities: Vec::new(),
            times: Vec::new(),
            mass: Vec::new(),
            kind: Vec::new(),
        })
    }

    /// Reopens the dataset in `dir` to continue it with its first `keep` frames (those a
    /// checkpoint belongs to; later ones are dropped).
    ///
    /// # Errors
    /// When a file is missing or malformed, or holds fewer than `keep` frames.
    pub fn resume(dir: &Path, keep: usize) -> Result<Self, DataError> {
        let meta = Metadata::read(dir)?;
        let path = dir.join(TRAJECTORY);
        let traj = read_trajectory(&path)?;
        let (t, n, d) = traj.shape;
        if n != meta.n_particles || d != meta.dim || t < keep {
            return Err(DataError::Format {
                path,
                reason: format!(
                    "holds [{t}, {n}, {d}] but {} says {} slots in {}D, and the checkpoint \
                     expects {keep} frames",
                    METADATA, meta.n_particles, meta.dim
                ),
            });
        }
        let per = n * d;
        let mut w = Self::create(dir, meta)?;
        w.positions = traj.positions[..keep * per].to_vec();
        w.velocities = traj.velocities[..keep * per].to_vec();
        w.times = traj.times[..keep].to_vec();
        match traj.per_frame {
            Some((mass, kind)) => {
                w.mass = mass[..keep * n].to_vec();
                w.kind = kind[..keep * n].to_vec();
            }
            None => {
                w.mass = traj.mass;
                w.kind = traj.particle_type;
            }
        }
        w.meta.n_frames = keep;
        Ok(w)
    }

    /// The metadata as it will be written.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// Appends a frame.
    ///
    /// # Errors
    /// When its arrays do not have the dataset's `N` slots.
    pub fn push(&mut self, f: FrameRef<'_>) -> Result<(), DataError> {
        let (n, d) = (self.meta.n_particles, self.meta.dim);
        if f.positions.len() != n * d
            || f.velocities.len() != n * d
            || f.mass.len() != n
            || f.kind.len() != n
        {
            return Err(DataError::Shape {
                what: "frame",
                expected: format!("{n} slots in {d}D"),
                found: format!(
                    "{} positions, {} velocities, {} masses, {} types",
                    f.positions.len(),
                    f.velocities.len(),
                    f.mass.len(),
                    f.kind.len()
                ),
            });
        }
        self.positions.extend_from_slice(f.positions);
        self.velocities.extend_from_slice(f.velocities);
        if self.meta.multi_resolution || self.times.is_empty() {
            self.mass.extend_from_slice(f.mass);
            self.kind.extend_from_slice(f.kind);
        }
        self.times.push(f.time);
        self.meta.n_frames = self.times.len();
        Ok(())
    }

    /// Frames so far.
    pub fn n_frames(&self) -> usize {
        self.times.len()
    }

    /// Times of the frames so far.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes `trajectory.npz` (atomically) and records `complete` for the metadata.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn write_frames(&mut self, complete: bool) -> Result<(), DataError> {
        self.meta.complete = complete;
        let (t, n, d) = (self.times.len(), self.meta.n_particles, self.meta.dim);
        let shape_err = |e: ndarray::ShapeError| DataError::Shape {
            what: "trajectory",
            expected: format!("[{t}, {n}, {d}]"),
            found: e.to_string(),
        };
        let pos = Array3::from_shape_vec((t, n, d), self.positions.clone()).map_err(shape_err)?;
        let vel = Array3::from_shape_vec((t, n, d), self.velocities.clone()).map_err(shape_err)?;
        let per_frame = self.meta.multi_resolution;
        let (mass, kind) = if per_frame {
            (
                Some(Array2::from_shape_vec((t, n), self.mass.clone()).map_err(shape_err)?),
                Some(Array2::from_shape_vec((t, n), self.kind.clone()).map_err(shape_err)?),
            )
        } else {
            (None, None)
        };
        let times = Array1::from(self.times.clone());
        mrflow_io::write_atomic(&self.dir.join(TRAJECTORY), |w| {
            let io = std::io::Error::other;
            let mut npz = NpzWriter::new_compressed(w);
            npz.add_array("positions", &pos).map_err(io)?;
            npz.add_array("velocities", &vel).map_err(io)?;
            npz.add_array("times", &times).map_err(io)?;
            match (&mass, &kind) {
                (Some(m), Some(k)) => {
                    npz.add_array("mass", m).map_err(io)?;
                    npz.add_array("particle_type", k).map_err(io)?;
                }
                _ => {
                    npz.add_array("mass", &Array1::from(self.mass.clone()))
                        .map_err(io)?;
                    npz.add_array("particle_type", &Array1::from(self.kind.clone()))
                        .map_err(io)?;
                }
            }
            npz.finish().map_err(io)?;
            Ok(())
        })?;
        Ok(())
    }

    /// Writes `metadata.json` atomically: the commit point of a flush.
    ///
    /// # Errors
    /// When the file cannot be written.
    pub fn write_metadata(&self) -> Result<(), DataError> {
        let json = serde_json::to_vec_pretty(&self.meta).map_err(|e| DataError::Format {
            path: self.dir.join(METADATA),
            reason: e.to_string(),
        })?;
        Ok(mrflow_io::write_atomic_bytes(
            &self.dir.join(METADATA),
            &json,
        )?)
    }

    /// [`write_frames`](Self::write_frames) then [`write_metadata`](Self::write_metadata).
    ///
    /// # Errors
    /// When a file cannot be written.
    pub fn flush(&mut self, complete: bool) -> Result<(), DataError> {
        self.write_frames(complete)?;
        self.write_metadata()
    }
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
    /// `[N]` types ([`FLUID`], [`SOLID_WALL`], [`MOVING_WALL`]; a dual-resolution run:
    /// the first frame's).
    pub particle_type: Vec<i32>,
    /// Dual resolution: `[T, N]` masses and types ([`FLUID`] fine, [`COARSE_FLUID`],
    /// [`EMPTY_SLOT`], then the walls' [`SOLID_WALL`] or [`MOVING_WALL`]).
    pub per_frame: Option<(Vec<f64>, Vec<i32>)>,
    /// `(T, N, dim)`.
    pub shape: (usize, usize, usize),
}

/// The live particles of one frame: `[n * dim]` positions and velocities, `[n]` masses.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveFrame {
    /// Positions.
    pub positions: Vec<f64>,
    /// Velocities.
    pub velocities: Vec<f64>,
    /// Masses.
    pub mass: Vec<f64>,
}

impl Trajectory {
    /// Frame `t`: its fluid particles (the live slots in dual resolution; in single
    /// resolution those of type [`FLUID`], without the walls).
    pub fn frame(&self, t: usize) -> LiveFrame {
        let (_, n, d) = self.shape;
        let pos = &self.positions[t * n * d..(t + 1) * n * d];
        let vel = &self.velocities[t * n * d..(t + 1) * n * d];
        let (live, mass): (Vec<usize>, &[f64]) = match &self.per_frame {
            None => (
                (0..n).filter(|&i| self.particle_type[i] == FLUID).collect(),
                &self.mass,
            ),
            Some((mass, kind)) => (
                (0..n).filter(|&i| kind[t * n + i] != EMPTY_SLOT).collect(),
                &mass[t * n..(t + 1) * n],
            ),
        };
        if live.len() == n {
            return LiveFrame {
                positions: pos.to_vec(),
                velocities: vel.to_vec(),
                mass: mass.to_vec(),
            };
        }
        LiveFrame {
            positions: live
                .iter()
                .flat_map(|&i| pos[i * d..(i + 1) * d].to_vec())
                .collect(),
            velocities: live
                .iter()
                .flat_map(|&i| vel[i * d..(i + 1) * d].to_vec())
                .collect(),
            mass: live.iter().map(|&i| mass[i]).collect(),
        }
    }
}

/// Reads `trajectory.npz`.
///
/// # Errors
/// When the file is missing, an array is missing or the shapes disagree, naming the file.
pub fn read_trajectory(path: &Path) -> Result<Trajectory, DataError> {
    let format = |reason: String| DataError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let file = File::open(path).map_err(|source| DataError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut npz = NpzReader::new(file).map_err(|e| format(e.to_string()))?;
    macro_rules! array {
        ($name:literal, $ty:ty, $dim:ty) => {
            npz.by_name::<ndarray::OwnedRepr<$ty>, $dim>($name)
                .map_err(|e| format(format!("array `{}`: {e}", $name)))
        };
    }
    let pos = array!("positions", f64, ndarray::Ix3)?;
    let vel = array!("velocities", f64, ndarray::Ix3)?;
    let times = array!("times", f64, ndarray::Ix1)?;
    let shape = pos.dim();
    let (mass, per_frame) = match array!("mass", f64, ndarray::Ix1) {
        Ok(m) => (m.to_vec(), None::<(Vec<f64>, Vec<i32>)>),
        Err(_) => {
            let m = array!("mass", f64, ndarray::Ix2)?;
            let k = array!("particle_type", i32, ndarray::Ix2)?;
            if m.dim() != (shape.0, shape.1) || k.dim() != m.dim() {
                return Err(format(format!(
                    "per-frame mass {:?} and type {:?} do not match positions {shape:?}",
                    m.dim(),
                    k.dim()
                )));
            }
            let first = m.row(0).to_vec();
            (
                first,
                Some((m.into_iter().collect(), k.into_iter().collect())),
            )
        }
    };
    let particle_type = match &per_frame {
        Some((_, kind)) => kind[..shape.1.min(kind.len())].to_vec(),
        None => array!("particle_type", i32, ndarray::Ix1)?.to_vec(),
    };
    if vel.dim() != shape
        || times.len() != shape.0
        || mass.len() != shape.1
        || particle_type.len() != shape.1
    {
        return Err(format(format!(
            "inconsistent array shapes: positions {shape:?}, velocities {:?}, times [{}], \
             mass [{}], particle_type [{}]",
            vel.dim(),
            times.len(),
            mass.len(),
            particle_type.len()
        )));
    }
    Ok(Trajectory {
        positions: pos.into_iter().collect(),
        velocities: vel.into_iter().collect(),
        times: times.to_vec(),
        mass,
        particle_type,
        per_frame,
        shape,
    })
}
