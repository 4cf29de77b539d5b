//! Datasets for learning: trajectories of particle positions in memory, read from mrflow's
//! own format or from the public LagrangeBench layout, cut into training windows.
//!
//! A [`LearnDataset`](crate::data::LearnDataset) holds three [`Split`](crate::data::Split)s of [`Sequence`](crate::data::Sequence)s, each `positions [T, N, dim]`
//! (f32, as LagrangeBench stores them) and `particle_type [N]`, plus the [`DatasetMeta`](crate::data::DatasetMeta)
//! every stage needs (box, periodicity, time between frames, connectivity radius, the
//! external force and, where the source carries them, its normalisation statistics).

#[cfg(feature = "hdf5")]
/// The LagrangeBench layout (`metadata.json`, `{train,valid,test}.h5`).
pub mod lagrangebench;

/// Batches made by a worker thread.
pub mod loader;
/// mrflow's own trajectory datasets as learning datasets.
pub mod mrflow;
/// Training windows, normalisation statistics, GNS noise.
pub mod window;

use serde::{Deserialize, Serialize};

/// An external body force per unit mass, as a function of position (LagrangeBench keeps it
/// in a separate `force.py`; mrflow takes it from the scene).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ExternalForce {
    /// The same acceleration everywhere.
    Constant {
        /// One component per axis.
        acceleration: Vec<f64>,
    },
    /// Reverse Poiseuille: `f_x = +magnitude` where `y` is below the box's mid-height,
    /// `-magnitude` above it.
    ReversePoiseuille {
        /// Magnitude (length / time^2).
        magnitude: f64,
    },
}

impl ExternalForce {
    /// The force at `position` (length `dim`) in a box with lower corner `lo` and upper
    /// corner `hi`, written into `out`.
    pub fn at(&self, position: &[f32], lo: &[f64], hi: &[f64], out: &mut [f32]) {
        match self {
            Self::Constant { acceleration } => {
                for (o, a) in out.iter_mut().zip(acceleration) {
                    *o = *a as f32;
                }
            }
            Self::ReversePoiseuille { magnitude } => {
                out.fill(0.0);
                let mid = 0.5 * (lo[1] + hi[1]);
                out[0] = if (position[1] as f64) <= mid {
                    *magnitude as f32
                } else {
                    -*magnitude as f32
                };
            }
        }
    }
}

/// Per-axis mean and standard deviation of a vector quantity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisStats {
    /// Mean per axis.
    pub mean: Vec<f64>,
    /// Standard deviation per axis.
    pub std: Vec<f64>,
}

/// Normalisation statistics of finite-difference velocities and accelerations, in frame
/// units (length per frame, length per frame^2), from the training split.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Velocity `x_t - x_{t-1}` (minimum image in periodic boxes).
    pub velocity: AxisStats,
    /// Acceleration `x_{t+1} - 2 x_t + x_{t-1}`.
    pub acceleration: AxisStats,
}

/// What every stage needs to know about a dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetMeta {
    /// Spatial dimension.
    pub dim: usize,
    /// `[lo, hi]` per axis.
    pub bounds: Vec<[f64; 2]>,
    /// Periodic axes (length `dim`).
    pub periodic: Vec<bool>,
    /// Time between frames.
    pub dt: f64,
    /// Initial particle spacing.
    pub dx: f64,
    /// Connectivity radius of the graph (length units).
    pub connectivity_radius: f64,
    /// External force, if the scene has one.
    pub external_force: Option<ExternalForce>,
    /// Statistics the source shipped (LagrangeBench's `vel_*`/`acc_*`), if any.
    pub stats: Option<Normalisation>,
}

/// One trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// `[T, N, dim]` row-major.
    pub positions: Vec<f32>,
    /// `[N]`.
    pub particle_type: Vec<i32>,
    /// Frames `T`.
    pub n_frames: usize,
    /// Particles `N`.
    pub n_particles: usize,
}

impl Sequence {
    /// Positions of frame `t`, `[N * dim]`.
    pub fn frame(&self, t: usize, dim: usize) -> &[f32] {
        let len = self.n_particles * dim;
        &self.positions[t * len..(t + 1) * len]
    }
}

/// The trajectories of one split.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Split {
    /// Trajectories in file order.
    pub sequences: Vec<Sequence>,
}

/// The three splits of a learning dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnDataset {
    /// Metadata.
    pub meta: DatasetMeta,
    /// Training trajectories.
    pub train: Split,
    /// Validation trajectories.
    pub valid: Split,
    /// Test trajectories.
    pub test: Split,
}

/// Names of the three splits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitName {
    /// Training.
    Train,
    /// Validation.
    Valid,
    /// Test.
    Test,
}

impl SplitName {
    /// `train`, `valid` or `test`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Train => "train",
            Self::Valid => "valid",
            Self::Test => "test",
        }
    }
}

impl LearnDataset {
    /// One split by name.
    pub fn split(&self, name: SplitName) -> &Split {
        match name {
            SplitName::Train => &self.train,
            SplitName::Valid => &self.valid,
            SplitName::Test => &self.test,
        }
    }
}
